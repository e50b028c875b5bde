//! Benches of `kinematics_core::rigid_body`: one filter step and one single-frame pose fit, each on
//! 50 features of a body moving with a constant twist, seen with 3 mm noise at 30 Hz.
//!
//! The filter is warmed up on the same motion first, so the bench runs a step with a converged
//! velocity and realistic covariances; every iteration steps a fresh copy of that filter.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use kinematics_core::rigid_body::{
    fit_pose, BodyState, FeatureObservation, RigidBodyFilter, RigidBodyParams,
};
use kinematics_core::se3::{Se3, Twist};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;

/// Seed of the point cloud and of the noise.
const SEED: u64 = 0x00b0_d1e5;
/// Features on the body.
const FEATURES: usize = 50;
/// Isotropic noise of every observed point (m).
const NOISE_STD_M: f64 = 0.003;
/// Frame interval (s): 30 Hz.
const DT_SECS: f64 = 1.0 / 30.0;
/// Frames the filter runs before the benched step.
const WARM_UP_FRAMES: usize = 30;
/// Initial velocity uncertainty `[rad/s, m/s]`, as the multi-body estimator gives new bodies.
const BIRTH_VELOCITY_STD: [f64; 2] = [0.5, 0.2];

/// A body's features, its filter after the warm-up, and the next frame's observations.
struct Scene {
    filter: RigidBodyFilter,
    next: [FeatureObservation; FEATURES],
    predicted_pose: Se3,
}

fn scene() -> Scene {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let noise = match Normal::new(0.0, NOISE_STD_M) {
        Ok(n) => n,
        Err(e) => panic!("noise: {e}"),
    };
    let noisy = |p: Vector3<f64>, rng: &mut Pcg64| {
        p + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng))
    };
    // A 40 cm × 40 cm × 40 cm cloud about 1.2 m in front of the camera.
    let truth: Vec<Vector3<f64>> = (0..FEATURES)
        .map(|_| {
            Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(1.0..1.4),
            )
        })
        .collect();
    let cov = Matrix3::identity() * (NOISE_STD_M * NOISE_STD_M);
    // Birth positions are noisy observations too, as in the multi-body estimator.
    let mut features: Vec<FeatureObservation> = truth
        .iter()
        .map(|p| {
            let birth = noisy(*p, &mut rng);
            FeatureObservation {
                birth,
                birth_cov: cov,
                current: birth,
                cov,
            }
        })
        .collect();
    // About 23 °/s and 6 cm/s: a door or drawer pulled by hand.
    let twist = Twist::new(Vector3::new(0.1, 0.4, 0.05), Vector3::new(0.05, 0.0, -0.03));
    let centroid = truth.iter().sum::<Vector3<f64>>() / truth.len() as f64;
    let mut filter = match RigidBodyFilter::new(
        RigidBodyParams::default(),
        BodyState::at_rest(&centroid, BIRTH_VELOCITY_STD),
        centroid,
    ) {
        Ok(f) => f,
        Err(e) => panic!("filter: {e}"),
    };
    let mut mask = [false; FEATURES];
    let mut pose = Se3::IDENTITY;
    let observe = |pose: &Se3, features: &mut [FeatureObservation], rng: &mut Pcg64| {
        for (f, p) in features.iter_mut().zip(&truth) {
            f.current = noisy(pose.transform_point(p), rng);
        }
    };
    for _ in 0..WARM_UP_FRAMES {
        pose = Se3::exp(&twist.scaled(DT_SECS)) * pose;
        observe(&pose, &mut features, &mut rng);
        if let Err(e) = filter.step(DT_SECS, None, &features, &mut mask) {
            panic!("warm-up step: {e}");
        }
    }
    pose = Se3::exp(&twist.scaled(DT_SECS)) * pose;
    observe(&pose, &mut features, &mut rng);
    let next: [FeatureObservation; FEATURES] = match features.try_into() {
        Ok(a) => a,
        Err(_) => panic!("feature count"),
    };
    let predicted_pose = match filter.predict_constant_velocity(DT_SECS) {
        Ok(s) => s.pose,
        Err(e) => panic!("prediction: {e}"),
    };
    Scene {
        filter,
        next,
        predicted_pose,
    }
}

fn bench_rigid_body(c: &mut Criterion) {
    let s = scene();
    c.bench_function("rigid_body/step_50_features", |b| {
        b.iter_batched_ref(
            || (s.filter, [false; FEATURES]),
            |(filter, mask)| {
                let report = filter.step(black_box(DT_SECS), None, black_box(&s.next), mask);
                black_box(report.ok())
            },
            BatchSize::SmallInput,
        )
    });
    let all = [true; FEATURES];
    c.bench_function("rigid_body/fit_pose_50_features", |b| {
        b.iter(|| {
            fit_pose(
                black_box(&s.predicted_pose),
                black_box(&s.next),
                black_box(&all),
                false,
            )
        })
    });
}

criterion_group!(benches, bench_rigid_body);
criterion_main!(benches);
