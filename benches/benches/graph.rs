//! Benches of `kinematics_core::graph`: minimum cut (the default choice, and the dense
//! Stoer–Wagner scan for comparison) and HCS clustering on planted-cluster graphs with fixed seeds.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics_core::graph::{
    hcs, stoer_wagner, Graph, GraphError, HcsParams, MinCutAlgorithm, StoerWagner,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Seed of every bench graph.
const SEED: u64 = 0x1_9e3c;
/// Probability of an edge inside a cluster.
const P_INTRA: f64 = 0.5;
/// Probability of an edge between two nodes of different clusters.
const P_INTER: f64 = 0.01;

/// `clusters` clusters of `size` nodes: intra-cluster weights in `[0.5, 1.5)`, sparse inter-cluster
/// weights in `[0.01, 0.2)`.
fn planted(clusters: usize, size: usize) -> Result<Graph, GraphError> {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let n = clusters * size;
    let mut g = Graph::new(n);
    for a in 0..n {
        for b in a + 1..n {
            if a / size == b / size {
                if rng.random_bool(P_INTRA) {
                    g.add_edge(a, b, rng.random_range(0.5..1.5))?;
                }
            } else if rng.random_bool(P_INTER) {
                g.add_edge(a, b, rng.random_range(0.01..0.2))?;
            }
        }
    }
    Ok(g)
}

fn bench_graph(clusters: usize, size: usize) -> Graph {
    match planted(clusters, size) {
        Ok(g) => g,
        Err(e) => panic!("bench graph: {e}"),
    }
}

fn bench_stoer_wagner(c: &mut Criterion) {
    let g500 = bench_graph(5, 100);
    let g150 = bench_graph(5, 30);
    c.bench_function("stoer_wagner/500", |b| {
        b.iter(|| stoer_wagner(black_box(&g500)))
    });
    let mut sw = StoerWagner::new();
    c.bench_function("stoer_wagner_reused/500", |b| {
        b.iter(|| sw.min_cut(black_box(&g500)))
    });
    let mut dense = StoerWagner::with_algorithm(MinCutAlgorithm::Dense);
    c.bench_function("stoer_wagner_dense/500", |b| {
        b.iter(|| dense.min_cut(black_box(&g500)))
    });
    c.bench_function("stoer_wagner/150", |b| {
        b.iter(|| stoer_wagner(black_box(&g150)))
    });
}

fn bench_hcs(c: &mut Criterion) {
    let g150 = bench_graph(5, 30);
    let params = HcsParams::default();
    c.bench_function("hcs/150", |b| b.iter(|| hcs(black_box(&g150), &params)));
    let g500 = bench_graph(5, 100);
    c.bench_function("hcs/500", |b| b.iter(|| hcs(black_box(&g500), &params)));
}

criterion_group!(benches, bench_stoer_wagner, bench_hcs);
criterion_main!(benches);
