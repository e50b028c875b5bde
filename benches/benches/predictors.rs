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

criterion_group!(benches, bench_delaunay, bench_fundamental);
criterion_main!(benches);
