//! Body discovery of the online estimator when a part's features are first seen while it already
//! moves, at different times (a part that comes into view turning, new corners detected on it
//! frame after frame): the rest-to-now test cannot group them (their first positions belong to
//! different configurations), the windowed motion test must. And a part of a moving body (a
//! forearm that turns once the upper arm has stopped) must split from the body it moved with.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_sim::harness::{axis_error_deg, point_error_m};
use kinematics_core::joints::JointKind;
use kinematics_core::se3::{Se3, Twist};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use vision_core::online::{OnlineEstimator, OnlineParams, PointObservation};

const RATE: f64 = 30.0;
const NOISE_M: f64 = 0.002;

/// `n` points uniform in the box `centre ± half`.
fn cloud(rng: &mut Pcg64, n: usize, centre: Vector3<f64>, half: [f64; 3]) -> Vec<Vector3<f64>> {
    (0..n)
        .map(|_| centre + Vector3::from_fn(|i, _| rng.random_range(-half[i]..half[i])))
        .collect()
}

/// Smooth 0 → 1 between `start` and `end`.
fn smooth(t: f64, start: f64, end: f64) -> f64 {
    let u = ((t - start) / (end - start)).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// A rotation by `angle` about the line through `point` along `axis`.
fn about(axis: Vector3<f64>, point: Vector3<f64>, angle: f64) -> Se3 {
    let w = axis * angle;
    Se3::exp(&Twist::new(w, point.cross(&w)))
}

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

/// A two-link arm seen from above: the upper arm turns 60° about its shoulder (0.5–2.5 s) with
/// the forearm rigidly on it, stops, then the forearm turns 90° about the elbow (3–5 s). The
/// forearm must split from the upper arm's body, with a revolute elbow in the camera frame of
/// the first frame, and the base–forearm pair must not be a joint.
#[test]
fn a_forearm_turning_after_its_upper_arm_splits_from_it() {
    let mut rng = Pcg64::seed_from_u64(23);
    let noise = Normal::new(0.0, NOISE_M).unwrap();
    let axis = Vector3::new(0.0, -0.6, -0.8);
    let shoulder = Vector3::new(-0.2, 0.0, 1.2);
    let elbow = Vector3::new(0.1, 0.0, 1.2);
    let environment = cloud(&mut rng, 80, Vector3::new(0.0, 0.0, 1.5), [0.6, 0.4, 0.1]);
    let upper = cloud(
        &mut rng,
        30,
        Vector3::new(-0.05, 0.0, 1.15),
        [0.14, 0.04, 0.01],
    );
    let fore = cloud(
        &mut rng,
        30,
        Vector3::new(0.25, 0.0, 1.1),
        [0.14, 0.04, 0.01],
    );
    let cov = Matrix3::identity() * NOISE_M * NOISE_M;
    let mut est = OnlineEstimator::new(OnlineParams::default());
    let frames = (6.0 * RATE) as usize;
    for k in 0..frames {
        let t = k as f64 / RATE;
        let shoulder_pose = about(axis, shoulder, 60f64.to_radians() * smooth(t, 0.5, 2.5));
        let elbow_pose = about(axis, elbow, 90f64.to_radians() * smooth(t, 3.0, 5.0));
        let fore_pose = shoulder_pose * elbow_pose;
        let mut obs = Vec::new();
        let mut observe = |id: u64, p: Vector3<f64>| {
            let n = Vector3::from_fn(|_, _| noise.sample(&mut rng));
            obs.push(PointObservation {
                id,
                position: p + n,
                cov,
                pixel: [0.0, 0.0],
            });
        };
        for (i, p) in environment.iter().enumerate() {
            observe(i as u64, *p);
        }
        for (i, p) in upper.iter().enumerate() {
            observe(1000 + i as u64, shoulder_pose * *p);
        }
        for (i, p) in fore.iter().enumerate() {
            observe(2000 + i as u64, fore_pose * *p);
        }
        est.step(t, &obs).unwrap();
    }
    let majority = |first: u64| {
        let mut counts = std::collections::BTreeMap::new();
        for i in 0..30 {
            if let Some(b) = est.feature_body(first + i) {
                *counts.entry(b).or_insert(0) += 1;
            }
        }
        counts.into_iter().max_by_key(|(_, n)| *n).unwrap()
    };
    let (l1, n1) = majority(1000);
    let (l2, n2) = majority(2000);
    let bodies: Vec<_> = est.bodies().collect();
    assert!(
        l1 != 0 && l2 != 0 && l1 < l2,
        "upper arm {l1}, forearm {l2}: {bodies:?}"
    );
    assert!(n1 >= 25 && n2 >= 25, "{n1} and {n2} of 30 on their bodies");
    let joint = |a: usize, b: usize| est.model().joints().find(|j| (j.parent, j.child) == (a, b));
    let centroid = |c: &[Vector3<f64>]| c.iter().sum::<Vector3<f64>>() / c.len() as f64;
    for (parent, child, point, points) in [(0, l1, shoulder, &upper), (l1, l2, elbow, &fore)] {
        let j = joint(parent, child).unwrap();
        assert_eq!(
            j.kind,
            JointKind::Revolute,
            "{parent}-{child}: {:?}",
            j.probabilities
        );
        let (a, p) = (j.estimate.axis.unwrap(), j.estimate.point.unwrap());
        let e = axis_error_deg(&a, &axis);
        let pe = point_error_m(&p, &a, &point, &axis, &centroid(points));
        assert!(e < 2.0, "{parent}-{child}: axis error {e}°");
        assert!(pe < 0.01, "{parent}-{child}: point error {pe} m");
        let q = if parent == 0 { 60f64 } else { 90f64 }.to_radians();
        let qe = (j.estimate.value.abs() - q).abs();
        assert!(
            qe < 1f64.to_radians(),
            "{parent}-{child}: value error {qe} rad"
        );
    }
    let base_forearm = joint(0, l2).map(|j| j.kind);
    assert!(
        matches!(base_forearm, None | Some(JointKind::Disconnected)),
        "base–forearm: {base_forearm:?}"
    );
}
