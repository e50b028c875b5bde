//! Benches of `vision_core::maxflow::GridMaxFlow` on the 640×480 noisy disk of issue 7: a disk of
//! 170 on 80 plus hashed noise, unaries `round((I − μ)² / (2 σ²) · 10)` (σ 60, μ 170 / 80), Potts
//! weight 10, 4- and 8-connected. The instance is the one of the module's exactness test,
//! `vision-core/examples/maxflow_grid.rs` and `benches/peers/maxflow_pymaxflow.py` (which times
//! PyMaxflow on it and checks the FNV-1a hash printed here).
//!
//! `build+solve` builds into a reused solver and solves; `solve` times the solve alone, the build
//! before each one untimed.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use vision_core::maxflow::{Connectivity, Grid, GridMaxFlow, Pairwise};

const W: usize = 640;
const H: usize = 480;
/// Seed of the noise hash.
const SEED: u32 = 0x6d61_7866;
const DISK_RADIUS: i64 = 120;
const BACKGROUND: i32 = 80;
const FOREGROUND: i32 = 170;
/// `2 σ² / 10` with σ = 60: unaries are `round((I − μ)² / UNARY_DIV)`.
const UNARY_DIV: i32 = 720;
const POTTS: i32 = 10;

/// Chris Wellons' `lowbias32` integer hash.
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// Unaries `(source, sink)` = costs of the foreground and background labels.
fn noisy_disk() -> (Vec<i32>, Vec<i32>) {
    let mut source = vec![0; W * H];
    let mut sink = vec![0; W * H];
    for y in 0..H {
        for x in 0..W {
            let p = y * W + x;
            let (dx, dy) = (x as i64 - (W / 2) as i64, y as i64 - (H / 2) as i64);
            let inside = dx * dx + dy * dy < DISK_RADIUS * DISK_RADIUS;
            let base = if inside { FOREGROUND } else { BACKGROUND };
            let sum: i32 = hash(SEED ^ p as u32)
                .to_le_bytes()
                .iter()
                .map(|&b| i32::from(b))
                .sum();
            let i = (base + (((sum - 510) * 3) >> 3)).clamp(0, 255);
            let unary = |mu: i32| ((i - mu) * (i - mu) + UNARY_DIV / 2) / UNARY_DIV;
            source[p] = unary(FOREGROUND);
            sink[p] = unary(BACKGROUND);
        }
    }
    (source, sink)
}

/// FNV-1a (64 bit) of the unaries as little-endian `i32`, source then sink.
fn fnv1a(source: &[i32], sink: &[i32]) -> u64 {
    source
        .iter()
        .chain(sink)
        .flat_map(|v| v.to_le_bytes())
        .fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
}

fn bench_maxflow(c: &mut Criterion) {
    let (source, sink) = noisy_disk();
    println!(
        "maxflow noisy disk {W}x{H}: unaries fnv1a {:016x}",
        fnv1a(&source, &sink)
    );
    let mut group = c.benchmark_group("maxflow");
    for connectivity in [Connectivity::Four, Connectivity::Eight] {
        let k = connectivity.neighbours();
        let grid = Grid {
            width: W,
            height: H,
            connectivity,
            source: &source,
            sink: &sink,
            pairwise: Pairwise::Constant(POTTS),
        };
        let mut solver = GridMaxFlow::new();
        let mut labels = vec![0u8; W * H];
        match solver.solve_grid(&grid, &mut labels) {
            Ok(flow) => println!("maxflow {k}-connected: flow {flow}"),
            Err(e) => panic!("{e}"),
        }
        group.bench_function(format!("grid_640x480_{k}conn_build+solve"), |b| {
            b.iter(|| {
                if let Err(e) = solver.build(black_box(&grid)) {
                    panic!("{e}");
                }
                black_box(solver.solve())
            });
        });
        group.bench_function(format!("grid_640x480_{k}conn_solve"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    if let Err(e) = solver.build(black_box(&grid)) {
                        panic!("{e}");
                    }
                    let t0 = Instant::now();
                    black_box(solver.solve());
                    total += t0.elapsed();
                }
                total
            });
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_maxflow
}
criterion_main!(benches);
