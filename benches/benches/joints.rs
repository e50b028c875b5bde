//! Benches of `kinematics_core::joints` and of the levels above: one `JointPair::step` (the four
//! joint filters and the selection) and one whole `MultiBodyEstimator::step` (two rigid-body
//! filters of 50 features each, the kinematic model and its feedback), both on a simulated revolute
//! scene from `ipercept_sim` (3 mm noise, 30 Hz) after the filters have run on it for a while.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use ipercept_sim::points::{PairScene, PointFrame, SceneKind};
use kinematics_core::joints::{JointKind, JointPair, JointParams, RelativeMotion, SelectionParams};
use kinematics_core::multi_body::{FeatureSample, MultiBodyEstimator};
use kinematics_core::rigid_body::{fit_pose, FeatureObservation, RigidBodyParams};
use kinematics_core::se3::Se3;
use nalgebra::{Matrix3, Vector3};

/// Seed of the simulated scene.
const SEED: u64 = 3;
/// Frames fed before the benched step: 2 s, half-way through the door's opening, so every filter
/// has been initialised from data and the selection has settled.
const WARM_UP_FRAMES: usize = 60;
/// Initial velocity uncertainty `[rad/s, m/s]` of a new body, as in `ipercept_sim::harness`.
const BIRTH_VELOCITY_STD: [f64; 2] = [0.5, 0.2];
const PARENT: usize = 0;
const CHILD: usize = 1;

/// The joint filters of one pair, built in one place so a constructor change touches one line.
fn new_pair(reference_point: Vector3<f64>) -> JointPair {
    JointPair::new(
        JointParams::default(),
        SelectionParams::default(),
        reference_point,
    )
}

/// The multi-body estimator, built in one place for the same reason.
fn new_estimator() -> MultiBodyEstimator {
    MultiBodyEstimator::new(
        RigidBodyParams::default(),
        JointParams::default(),
        SelectionParams::default(),
    )
}

fn feature_cov(scene: &PairScene) -> Matrix3<f64> {
    Matrix3::identity() * (scene.noise_std_m * scene.noise_std_m)
}

/// The single-frame pose of a body from its noisy points, as the rigid-body level reports it.
fn frame_pose(
    start: &Se3,
    birth: &[Vector3<f64>],
    now: &[Vector3<f64>],
    cov: Matrix3<f64>,
) -> (Se3, nalgebra::Matrix6<f64>) {
    let features: Vec<FeatureObservation> = birth
        .iter()
        .zip(now)
        .map(|(b, c)| FeatureObservation {
            birth: *b,
            birth_cov: cov,
            current: *c,
            cov,
        })
        .collect();
    let all = vec![true; features.len()];
    match fit_pose(start, &features, &all, false) {
        Some(p) => p,
        None => panic!("the simulated points do not fix a pose"),
    }
}

/// Relative motions of the child with respect to the parent since frame 0, one per later frame.
fn relative_motions(scene: &PairScene, frames: &[PointFrame]) -> Vec<RelativeMotion> {
    let cov = feature_cov(scene);
    let first = &frames[0];
    let (mut parent, mut child) = (Se3::IDENTITY, Se3::IDENTITY);
    frames[1..]
        .iter()
        .map(|f| {
            let (p, pc) = frame_pose(&parent, &first.parent_obs, &f.parent_obs, cov);
            let (c, cc) = frame_pose(&child, &first.child_obs, &f.child_obs, cov);
            (parent, child) = (p, c);
            RelativeMotion::between(&p, &pc, &c, &cc)
        })
        .collect()
}

fn bench_joint_pair(c: &mut Criterion) {
    let scene = PairScene::random(SceneKind::Revolute, SEED);
    let traj = scene.simulate();
    let dt = 1.0 / scene.rate_hz;
    let motions = relative_motions(&scene, &traj.frames[..=WARM_UP_FRAMES + 1]);
    let mut pair = new_pair(scene.child_centroid());
    for m in &motions[..WARM_UP_FRAMES] {
        if let Err(e) = pair.step(dt, m) {
            panic!("warm-up step: {e}");
        }
    }
    if !pair.estimate(JointKind::Revolute).initialized || pair.most_likely() != JointKind::Revolute
    {
        panic!("the warm-up did not reach a revolute selection: the bench would be unrealistic");
    }
    let next = motions[WARM_UP_FRAMES];
    c.bench_function("joints/pair_step_revolute", |b| {
        // By reference: moving the ~5 kB pair in and out of the timed routine would be measured.
        b.iter_batched_ref(
            || pair,
            |p| black_box(p.step(black_box(dt), black_box(&next)).ok()),
            BatchSize::SmallInput,
        )
    });
    // The same step on one pair kept warm in cache (the measurement repeats, so the state stays
    // in the same regime): the arithmetic alone, without the cold-memory cost of fresh copies.
    let mut warm = pair;
    c.bench_function("joints/pair_step_revolute_warm", |b| {
        b.iter(|| black_box(warm.step(black_box(dt), black_box(&next)).ok()))
    });
}

fn samples(points: &[Vector3<f64>], cov: Matrix3<f64>) -> Vec<FeatureSample> {
    points.iter().map(|p| Some((*p, cov))).collect()
}

fn bench_multi_body(c: &mut Criterion) {
    let scene = PairScene::random(SceneKind::Revolute, SEED);
    let traj = scene.simulate();
    let cov = feature_cov(&scene);
    let mut est = new_estimator();
    let first = &traj.frames[0];
    for (id, pts) in [(PARENT, &first.parent_obs), (CHILD, &first.child_obs)] {
        if let Err(e) = est.add_body(id, pts, cov, BIRTH_VELOCITY_STD) {
            panic!("add body {id}: {e}");
        }
    }
    let mut last_t = first.t;
    for f in &traj.frames[1..=WARM_UP_FRAMES] {
        let (p, c) = (samples(&f.parent_obs, cov), samples(&f.child_obs, cov));
        if let Err(e) = est.step(f.t - last_t, &[(PARENT, &p[..]), (CHILD, &c[..])]) {
            panic!("warm-up step: {e}");
        }
        last_t = f.t;
    }
    let next = &traj.frames[WARM_UP_FRAMES + 1];
    let dt = next.t - last_t;
    let (parent, child) = (
        samples(&next.parent_obs, cov),
        samples(&next.child_obs, cov),
    );
    let observations = [(PARENT, &parent[..]), (CHILD, &child[..])];
    // The clone allocates; it is made in the untimed setup.
    c.bench_function("multi_body/step_2x50_revolute", |b| {
        b.iter_batched_ref(
            || est.clone(),
            |e| black_box(e.step(black_box(dt), black_box(&observations)).ok()),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench_joint_pair, bench_multi_body);
criterion_main!(benches);
