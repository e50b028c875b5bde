//! `graph::Graph` built from bytes (0–12 nodes, arbitrary edges and weights), checked against a
//! brute-force oracle.
//!
//! Invariants:
//! - `add_edge` accepts exactly the valid edges and leaves the graph unchanged on error;
//! - `stoer_wagner` answers `None` exactly below two nodes; otherwise its side contains node 0, is
//!   sorted, non-empty and not all nodes, its weight is the weight of the edges crossing that
//!   side, and equals the minimum over all `2^(n−1) − 1` bipartitions (relative tolerance);
//! - `hcs` fails exactly for an invalid connectivity; otherwise its clusters and noise partition
//!   the nodes, every cluster is sorted, connected and at least `max(min_cluster_size, 2)` large,
//!   and the clusters are ordered by their first node.

#![no_main]

use ipercept_fuzz::Bytes;
use kinematics_core::graph::{
    hcs, stoer_wagner, Graph, GraphError, HcsParams, HcsRule, MAX_TOTAL_WEIGHT,
};
use libfuzzer_sys::fuzz_target;

const MAX_NODES: usize = 12;
const MAX_EDGE_OPS: usize = 80;
/// Cut weights are sums of at most 66 weights; rounding stays far below this relative error.
const CUT_REL_TOL: f64 = 1e-9;

fuzz_target!(|data: &[u8]| run(data));

/// Weight of the edges with exactly one end in the set `inside` (bit mask over the nodes).
fn cut_weight(edges: &[(usize, usize, f64)], inside: u32) -> f64 {
    edges
        .iter()
        .filter(|&&(a, b, _)| (inside >> a) & 1 != (inside >> b) & 1)
        .map(|&(_, _, w)| w)
        .sum()
}

fn mask_of(nodes: &[usize]) -> u32 {
    nodes.iter().fold(0, |m, &v| m | (1 << v))
}

fn is_connected(g: &Graph, nodes: &[usize]) -> bool {
    let Ok(sub) = g.induced_subgraph(nodes) else {
        return false;
    };
    sub.graph.connected_components().len() == 1
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let n = b.below_or_eq(MAX_NODES);
    let mut g = Graph::new(n);
    assert_eq!(g.node_count(), n);
    let ops = b.below_or_eq(MAX_EDGE_OPS);
    for _ in 0..ops {
        // Node ids up to n + 1, so that out-of-range ids and self-loops occur.
        let a = b.below_or_eq(n + 1);
        let c = b.below_or_eq(n + 1);
        let w = match b.u8() % 8 {
            0 => 0.0,
            1 => b.raw_f64(),
            2 => b.f64_in(0.0, 1e-6),
            _ => b.f64_in(0.0, 10.0),
        };
        let (count, total) = (g.edge_count(), g.total_weight());
        let old = g.edge_weight(a, c);
        let valid = a < n && c < n && a != c && w.is_finite() && w >= 0.0;
        match g.add_edge(a, c, w) {
            Ok(()) => {
                assert!(valid, "add_edge({a}, {c}, {w:e}) accepted");
                if w > 0.0 {
                    let now = g.edge_weight(a, c);
                    assert_eq!(now, Some(old.unwrap_or(0.0) + w), "edge ({a}, {c})");
                    assert_eq!(g.edge_weight(c, a), now, "edge ({c}, {a}) asymmetric");
                }
            }
            Err(e) => {
                assert!(
                    !valid || matches!(e, GraphError::TotalWeightOverflow { .. }),
                    "add_edge({a}, {c}, {w:e}) rejected: {e:?}"
                );
                assert_eq!((g.edge_count(), g.total_weight()), (count, total), "{e:?}");
                assert_eq!(g.edge_weight(a, c), old, "{e:?}");
            }
        }
    }
    let edges: Vec<(usize, usize, f64)> = g.edges().collect();
    assert_eq!(edges.len(), g.edge_count());
    let total: f64 = edges.iter().map(|e| e.2).sum();
    assert!(total <= MAX_TOTAL_WEIGHT, "total weight {total:e}");
    let tol = CUT_REL_TOL * total;

    match stoer_wagner(&g) {
        None => assert!(n < 2, "no cut for {n} nodes"),
        Some(cut) => {
            assert!(n >= 2);
            let side = &cut.side;
            assert!(
                side.windows(2).all(|w| w[0] < w[1]),
                "side not sorted: {side:?}"
            );
            assert_eq!(side.first(), Some(&0), "side must contain node 0: {side:?}");
            assert!(
                side.len() < n && side.iter().all(|&v| v < n),
                "side {side:?} of {n}"
            );
            let mut other = cut.other_side(n);
            other.extend_from_slice(side);
            other.sort_unstable();
            assert_eq!(other, (0..n).collect::<Vec<_>>(), "sides do not partition");
            let own = cut_weight(&edges, mask_of(side));
            assert!(
                (own - cut.weight).abs() <= tol,
                "reported weight {} but the side cuts {own}: {edges:?}",
                cut.weight
            );
            // Node 0 stays outside the mask: each bipartition once.
            let brute = (1u32..(1 << (n - 1)))
                .map(|m| cut_weight(&edges, m << 1))
                .fold(f64::INFINITY, f64::min);
            assert!(
                (brute - cut.weight).abs() <= tol,
                "Stoer–Wagner {} vs brute force {brute}: {edges:?}",
                cut.weight
            );
        }
    }

    let params = HcsParams {
        min_cluster_size: b.below_or_eq(MAX_NODES + 1),
        connectivity: match b.u8() % 8 {
            0 => b.raw_f64(),
            1 => 1.0,
            _ => b.f64_in(0.0, 3.0),
        },
        rule: if b.u8() % 2 == 0 {
            HcsRule::HalfNodes
        } else {
            HcsRule::HalfMeanDegree
        },
        peel_low_degree: b.u8() % 2 == 0,
    };
    let valid = params.connectivity.is_finite() && params.connectivity >= 0.0;
    match hcs(&g, &params) {
        Err(e) => assert!(!valid, "hcs({params:?}) failed: {e:?}"),
        Ok(found) => {
            assert!(valid, "hcs accepted {params:?}");
            let min_size = params.min_cluster_size.max(2);
            let mut all: Vec<usize> = found.noise.clone();
            assert!(found.noise.windows(2).all(|w| w[0] < w[1]), "{found:?}");
            for c in &found.clusters {
                assert!(
                    c.windows(2).all(|w| w[0] < w[1]),
                    "cluster not sorted: {found:?}"
                );
                assert!(c.len() >= min_size, "cluster below {min_size}: {found:?}");
                assert!(
                    is_connected(&g, c),
                    "cluster {c:?} not connected: {edges:?}"
                );
                // Every cluster passes the rule (Stoer–Wagner is checked against brute force
                // above).
                let sub = g.induced_subgraph(c).unwrap();
                let threshold = params.rule.threshold(
                    params.connectivity,
                    c.len(),
                    sub.graph.edge_count(),
                    sub.graph.total_weight(),
                );
                let cut = stoer_wagner(&sub.graph).map_or(0.0, |cut| cut.weight);
                assert!(
                    threshold.is_some_and(|t| cut >= t * (1.0 - CUT_REL_TOL)),
                    "cluster {c:?} cut {cut} under the threshold {threshold:?}: {params:?}"
                );
                all.extend_from_slice(c);
            }
            assert!(
                found.clusters.windows(2).all(|w| w[0][0] < w[1][0]),
                "clusters not ordered: {found:?}"
            );
            all.sort_unstable();
            assert_eq!(
                all,
                (0..n).collect::<Vec<_>>(),
                "not a partition: {found:?}"
            );
        }
    }
}
