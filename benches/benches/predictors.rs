//! Benches of the pairwise predictors of paper 000: the triangulation-consistency predictor
//! (spade Delaunay at t plus the crossing test at t + 1) for 150, 500 and 1000 features, and
//! J-Linkage clustering (500 hypotheses) and RANSAC on 500 correspondences from two
//! independently moving bodies.
//! `ANCHORS.md` has scipy's Delaunay alone at 0.27 / 0.98 / 2.1 ms for 150 / 500 / 1000 points.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use vision_core::delaunay::{TriangulationConsistency, TriangulationParams};
use vision_core::fundamental::{ransac_fundamental, FundamentalParams, JLinkage};

const COUNTS: [usize; 3] = [150, 500, 1000];
const SEED: u64 = 17;

/// Features over 640×480 at t; at t + 1 the background moves by (1, 0.5) px, the features in a
/// 200×150 box (a pushed object) by (12, -4) px, every feature gets 0.3 px of tracking noise, and
/// 2 % jump anywhere (lost tracks).
fn scene(n: usize) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let mut rng = Pcg64::seed_from_u64(SEED + n as u64);
    let noise = Normal::new(0.0f32, 0.3).unwrap_or_else(|e| panic!("{e}"));
    let at_t: Vec<[f32; 2]> = (0..n)
        .map(|_| [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)])
        .collect();
    let at_t1 = at_t
        .iter()
        .map(|p| {
            if rng.random_bool(0.02) {
                return [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
            }
            let inside = (200.0..400.0).contains(&p[0]) && (150.0..300.0).contains(&p[1]);
            let d = if inside { [12.0, -4.0] } else { [1.0, 0.5] };
            [
                p[0] + d[0] + noise.sample(&mut rng),
                p[1] + d[1] + noise.sample(&mut rng),
            ]
        })
        .collect();
    (at_t, at_t1)
}

fn bench_delaunay(c: &mut Criterion) {
    let mut group = c.benchmark_group("triangulation_consistency");
    let mut predictor = TriangulationConsistency::new(TriangulationParams::default());
    let mut edges = Vec::new();
    for n in COUNTS {
        let (at_t, at_t1) = scene(n);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::new("edges", n), &n, |bench, _| {
            bench.iter(|| black_box(predictor.edges(&at_t, &at_t1, &mut edges)));
        });
    }
    group.finish();
}

/// Features on two rigid boxes side by side (250 each) at 2 m, seen by a still 500 px camera
/// before and after turning opposite ways about the optical axis while shifting right and down
/// (~11 px image motion, the scene of the J-Linkage unit tests), with 0.2 px noise at t + 1.
fn two_bodies() -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let noise = Normal::new(0.0f64, 0.2).unwrap_or_else(|e| panic!("{e}"));
    let k = Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
    let project = |p: Vector3<f64>| {
        let q = k * p;
        [q.x / q.z, q.y / q.z]
    };
    let (mut at_t, mut at_t1) = (Vec::new(), Vec::new());
    let bodies = [
        (
            -0.4,
            Rotation3::new(Vector3::new(0.0, 0.0, 0.05)),
            Vector3::new(0.05, 0.0, 0.0),
        ),
        (
            0.4,
            Rotation3::new(Vector3::new(0.0, 0.0, -0.05)),
            Vector3::new(0.0, 0.05, 0.0),
        ),
    ];
    for (x, r, t) in bodies {
        for _ in 0..250 {
            let p = Vector3::new(
                x + rng.random_range(-0.35..0.35),
                rng.random_range(-0.5..0.5),
                2.0 + rng.random_range(-0.4..0.4),
            );
            let (a, b) = (project(p), project(r * p + t));
            at_t.push([a[0] as f32, a[1] as f32]);
            at_t1.push([
                (b[0] + noise.sample(&mut rng)) as f32,
                (b[1] + noise.sample(&mut rng)) as f32,
            ]);
        }
    }
    (at_t, at_t1)
}

fn bench_fundamental(c: &mut Criterion) {
    let (at_t, at_t1) = two_bodies();
    let mut group = c.benchmark_group("fundamental");
    let params = FundamentalParams::default();
    let Ok(mut jl) = JLinkage::new(params) else {
        return;
    };
    let mut labels = Vec::new();
    group.throughput(Throughput::Elements(at_t.len() as u64));
    group.bench_function(
        BenchmarkId::new("jlinkage_two_bodies", at_t.len()),
        |bench| {
            bench.iter(|| black_box(jl.cluster(&at_t, &at_t1, &mut labels)));
        },
    );
    // One body's 250 features plus the other's as 50 % outliers.
    let mut inliers = Vec::new();
    group.bench_function(
        BenchmarkId::new("ransac_half_outliers", at_t.len()),
        |bench| {
            bench.iter(|| black_box(ransac_fundamental(&at_t, &at_t1, &params, &mut inliers)));
        },
    );
    group.finish();
}

/// Issue 6's graph step: 500 features over a 30-frame window (the pushed box of [`scene`]
/// moving linearly through the window), the triangulation and J-Linkage results between the
/// window's ends, the feature graph of all predictors but colour (which needs an image; its
/// cost is one walk along each edge's segment) and HCS, with the segmenter's default (exact)
/// HCS and with its `FAST_HCS`. Target: under 20 ms.
fn bench_graph(c: &mut Criterion) {
    use kinematics_core::graph::hcs;
    use vision_core::predictors::{
        FeatureGraph, GlobalBeliefs, PredictorParams, PredictorSet, TrackSample, Trajectories,
    };
    const FRAMES: usize = 30;
    let (at_t, at_t1) = scene(500);
    let mut tracks = Trajectories::new(FRAMES);
    let mut samples = Vec::with_capacity(FRAMES);
    for (id, (a, b)) in at_t.iter().zip(&at_t1).enumerate() {
        samples.clear();
        samples.extend((0..FRAMES).map(|t| {
            let f = t as f32 / (FRAMES - 1) as f32;
            TrackSample {
                pos: [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])],
                colour: [0; 3],
            }
        }));
        tracks
            .push(id as u64, &samples)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let params = PredictorParams {
        enabled: PredictorSet {
            colour: false,
            ..PredictorSet::ALL
        },
        ..PredictorParams::default()
    };
    // The segmenter's own HCS parameters.
    let hcs_params = vision_core::segment::GraphSegmentParams::default().hcs;
    let mut predictor = TriangulationConsistency::new(TriangulationParams::default());
    let mut jl = JLinkage::new(FundamentalParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut builder = FeatureGraph::new();
    let (mut edges, mut labels, mut violations) = (Vec::new(), Vec::new(), Vec::new());
    let mut group = c.benchmark_group("feature_graph");
    group.sample_size(10);
    for (name, hcs_params) in [
        ("500_features_30_frames", hcs_params),
        (
            "500_features_30_frames_fast_hcs",
            vision_core::segment::GraphSegmentParams::FAST_HCS,
        ),
    ] {
        group.bench_function(name, |bench| {
            bench.iter(|| {
                predictor
                    .edges(&at_t, &at_t1, &mut edges)
                    .unwrap_or_else(|e| panic!("{e}"));
                violations.clear();
                violations.extend(edges.iter().filter(|e| e.2 == 0.0).map(|e| (e.0, e.1)));
                jl.cluster(&at_t, &at_t1, &mut labels)
                    .unwrap_or_else(|e| panic!("{e}"));
                let motion: Vec<Option<u32>> = labels
                    .iter()
                    .map(|&l| (l != vision_core::fundamental::UNCLUSTERED).then_some(l))
                    .collect();
                let graph = builder
                    .build(
                        &tracks,
                        &params,
                        None,
                        GlobalBeliefs {
                            triangulation_violations: Some(&violations),
                            motion_labels: Some(&motion),
                        },
                    )
                    .unwrap_or_else(|e| panic!("{e}"));
                black_box(hcs(&graph, &hcs_params).unwrap_or_else(|e| panic!("{e}")))
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench_delaunay, bench_fundamental, bench_graph);
criterion_main!(benches);
