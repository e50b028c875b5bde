//! Bench of levels 2–3 of the online estimator (`vision_core::online`): the whole `cabinet`
//! scene (271 frames at 30 Hz: a door, then a drawer) from observations precomputed by the
//! simulator's oracle tracker, with 150 and 500 features. Throughput is in frames, so criterion's
//! "elem/s" is frames per second of levels 2–3 alone (level 1, tracking and depth, is benched
//! separately).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::oracle::{OracleParams, OracleTracker};
use ipercept_sim::scene::Scene;
use kinematics_core::rigid_body::FeatureNoise;
use vision_core::online::{OnlineEstimator, OnlineParams, PointObservation};

const RATE: f64 = 30.0;

fn recording(features: usize) -> Option<Vec<(f64, Vec<PointObservation>)>> {
    let scene = Scene::cabinet();
    let frames = (scene.duration_secs * RATE) as usize + 1;
    let mut oracle = OracleTracker::new(
        scene,
        OracleParams {
            features,
            ..OracleParams::default()
        },
    )
    .ok()?;
    let noise = FeatureNoise::default();
    Some(
        (0..frames)
            .map(|k| {
                let t = frame_time(k, RATE);
                let obs = oracle
                    .frame(t)
                    .iter()
                    .map(|p| p.observation(&noise))
                    .collect();
                (t, obs)
            })
            .collect(),
    )
}

fn bench_online(c: &mut Criterion) {
    let mut group = c.benchmark_group("online");
    group.sample_size(10);
    for features in [150, 500] {
        let Some(rec) = recording(features) else {
            return;
        };
        group.throughput(Throughput::Elements(rec.len() as u64));
        group.bench_function(format!("cabinet_levels_2_3_{features}_features"), |b| {
            b.iter_batched(
                || OnlineEstimator::new(OnlineParams::default()),
                |mut est| {
                    for (t, obs) in &rec {
                        let _ = black_box(est.step(*t, obs));
                    }
                    est
                },
                BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, bench_online);
criterion_main!(benches);
