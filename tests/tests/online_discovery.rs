//! Body discovery of the online estimator when a part's features are first seen while it already
//! moves, at different times (a part that comes into view turning, new corners detected on it
//! frame after frame): the rest-to-now test cannot group them (their first positions belong to
//! different configurations), the windowed motion test must.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_sim::harness::axis_error_deg;
use kinematics_core::joints::JointKind;
use kinematics_core::se3::{Se3, Twist};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use vision_core::online::{OnlineEstimator, OnlineParams, PointObservation};

const RATE: f64 = 30.0;
const NOISE_M: f64 = 0.002;

/// A lid turning about a hinge along x through `hinge` at 0.6 rad/s from t = 0; its points
/// appear one by one (each first seen at a random time in the first 2 s, then always).
#[test]
fn a_part_first_seen_while_turning_is_found_and_revolute() {
    let mut rng = Pcg64::seed_from_u64(17);
    let noise = Normal::new(0.0, NOISE_M).unwrap();
    let environment: Vec<Vector3<f64>> = (0..80)
        .map(|_| {
            Vector3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.4..0.4),
                rng.random_range(1.0..1.6),
            )
        })
        .collect();
    let hinge = Vector3::new(0.0, 0.1, 1.1);
    let axis = Vector3::x();
    let lid: Vec<(Vector3<f64>, f64)> = (0..40)
        .map(|_| {
            (
                hinge
                    + Vector3::new(
                        rng.random_range(-0.15..0.15),
                        rng.random_range(-0.25..-0.05),
                        rng.random_range(-0.01..0.01),
                    ),
                rng.random_range(0.0..2.0),
            )
        })
        .collect();
    let rate_rad_s = 0.6;
    let cov = Matrix3::identity() * NOISE_M * NOISE_M;
    let mut est = OnlineEstimator::new(OnlineParams::default());
    let frames = (4.0 * RATE) as usize;
    for k in 0..frames {
        let t = k as f64 / RATE;
        let w = axis * (rate_rad_s * t);
        let pose = Se3::exp(&Twist::new(w, hinge.cross(&w)));
        let mut obs = Vec::new();
        for (i, p) in environment.iter().enumerate() {
            let n = Vector3::from_fn(|_, _| noise.sample(&mut rng));
            obs.push(PointObservation {
                id: i as u64,
                position: p + n,
                cov,
                pixel: [0.0, 0.0],
            });
        }
        for (i, (p, seen_from)) in lid.iter().enumerate() {
            if t < *seen_from {
                continue;
            }
            let n = Vector3::from_fn(|_, _| noise.sample(&mut rng));
            obs.push(PointObservation {
                id: 1000 + i as u64,
                position: pose * *p + n,
                cov,
                pixel: [0.0, 0.0],
            });
        }
        est.step(t, &obs).unwrap();
    }
    let bodies: Vec<_> = est.bodies().collect();
    assert_eq!(bodies.len(), 2, "{bodies:?}");
    let lid_body = bodies[1].id;
    let on_lid = (0..40)
        .filter(|i| est.feature_body(1000 + i) == Some(lid_body))
        .count();
    assert!(on_lid >= 30, "{on_lid} of 40 lid features on the lid body");
    let j = est
        .model()
        .joints()
        .find(|j| j.parent == 0 && j.child == lid_body)
        .unwrap();
    assert_eq!(j.kind, JointKind::Revolute, "{:?}", j.probabilities);
    let e = axis_error_deg(&j.estimate.axis.unwrap(), &axis);
    assert!(e < 2.0, "axis error {e}°");
}
