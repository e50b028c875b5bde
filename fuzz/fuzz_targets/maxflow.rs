//! `maxflow::MaxFlow` and `maxflow::GridMaxFlow` built from bytes (0–12 nodes, arbitrary terminal
//! capacities and edges, raw `i32` capacities now and then), checked against a brute-force oracle.
//!
//! Invariants:
//! - `add_tweights` / `add_edge` accept exactly the valid calls (nodes in range, no self-loop,
//!   capacities `>= 0`, no `i32` overflow of a node's accumulated terminal capacities or of an
//!   edge's `cap + rev_cap`);
//! - the flow equals the cut value of the returned labels, is at most the sum of the source
//!   capacities, equals the minimum over all `2^n` cuts, and `is_source_side` agrees with the
//!   labels; solving again gives the same flow and labels;
//! - a grid (up to 4×3, 4- or 8-connected, Potts or per-pixel weights) gives the flow of the same
//!   graph built by hand, and the cut value of its labels.

#![no_main]

use ipercept_fuzz::Bytes;
use libfuzzer_sys::fuzz_target;
use vision_core::maxflow::{Connectivity, Grid, GridMaxFlow, MaxFlow, Pairwise, MAX_PAIRWISE};

const MAX_NODES: usize = 12;
const MAX_OPS: usize = 60;
const MAX_GRID: (usize, usize) = (4, 3);

fuzz_target!(|data: &[u8]| run(data));

/// A capacity: mostly small, sometimes raw (negative, huge).
fn capacity(b: &mut Bytes<'_>) -> i32 {
    match b.u8() % 8 {
        0 => i32::from_le_bytes([b.u8(), b.u8(), b.u8(), b.u8()]),
        1 => i32::MAX - i32::from(b.u8()),
        _ => i32::from(b.u8() % 32),
    }
}

/// Cut value of `labels` (1 = sink side) over the accumulated terminal capacities and edges.
fn cut(source: &[i64], sink: &[i64], edges: &[(usize, usize, i32, i32)], labels: &[u8]) -> i64 {
    let t: i64 = (0..labels.len())
        .map(|i| if labels[i] == 1 { source[i] } else { sink[i] })
        .sum();
    let e: i64 = edges
        .iter()
        .map(|&(a, b, c, r)| match (labels[a], labels[b]) {
            (0, 1) => i64::from(c),
            (1, 0) => i64::from(r),
            _ => 0,
        })
        .sum();
    t + e
}

fn brute_force(source: &[i64], sink: &[i64], edges: &[(usize, usize, i32, i32)]) -> i64 {
    let n = source.len();
    (0u32..1 << n)
        .map(|m| {
            let labels: Vec<u8> = (0..n).map(|i| ((m >> i) & 1) as u8).collect();
            cut(source, sink, edges, &labels)
        })
        .min()
        .unwrap_or(0)
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let n = b.below_or_eq(MAX_NODES);
    let mut g = MaxFlow::new();
    assert_eq!(g.add_nodes(n), Ok(0));
    let (mut source, mut sink) = (vec![0i64; n], vec![0i64; n]);
    let mut edges = Vec::new();
    for _ in 0..b.below_or_eq(MAX_OPS) {
        let a = b.below_or_eq(n + 1);
        if b.bool() {
            let (cs, ct) = (capacity(&mut b), capacity(&mut b));
            // The reference netting: only the larger side keeps the difference.
            let net = source.get(a).map(|&s| s - sink[a]).unwrap_or(0);
            let fits = i64::from(cs) + net.max(0) <= i64::from(i32::MAX)
                && i64::from(ct) + (-net).max(0) <= i64::from(i32::MAX);
            let valid = a < n && cs >= 0 && ct >= 0 && fits;
            let r = g.add_tweights(a, cs, ct);
            assert_eq!(r.is_ok(), valid, "add_tweights({a}, {cs}, {ct}): {r:?}");
            if valid {
                source[a] += i64::from(cs);
                sink[a] += i64::from(ct);
            }
        } else {
            let c = b.below_or_eq(n + 1);
            let (cap, rev) = (capacity(&mut b), capacity(&mut b));
            let valid = a < n
                && c < n
                && a != c
                && cap >= 0
                && rev >= 0
                && i64::from(cap) + i64::from(rev) <= i64::from(i32::MAX);
            let r = g.add_edge(a, c, cap, rev);
            assert_eq!(r.is_ok(), valid, "add_edge({a}, {c}, {cap}, {rev}): {r:?}");
            if valid {
                edges.push((a, c, cap, rev));
            }
        }
    }
    assert_eq!(g.edge_count(), edges.len());

    let flow = g.solve();
    let mut labels = vec![0u8; n];
    assert_eq!(g.labels(&mut labels), Ok(()));
    for (i, &l) in labels.iter().enumerate() {
        assert!(l <= 1);
        assert_eq!(g.is_source_side(i), Ok(l == 0));
    }
    assert_eq!(cut(&source, &sink, &edges, &labels), flow, "{edges:?}");
    assert!(flow <= source.iter().sum::<i64>());
    assert_eq!(brute_force(&source, &sink, &edges), flow, "{edges:?}");
    g.add_nodes(0).ok();
    assert_eq!(g.solve(), flow);
    let mut again = vec![0u8; n];
    assert_eq!(g.labels(&mut again), Ok(()));
    assert_eq!(again, labels);

    grid(&mut b);
}

/// A small grid against the same graph built edge by edge.
fn grid(b: &mut Bytes<'_>) {
    let (w, h) = (b.below_or_eq(MAX_GRID.0), b.below_or_eq(MAX_GRID.1));
    let n = w * h;
    let connectivity = if b.bool() {
        Connectivity::Eight
    } else {
        Connectivity::Four
    };
    let small = |b: &mut Bytes<'_>| i32::from(b.u8() % 64);
    let src: Vec<i32> = (0..n).map(|_| small(b)).collect();
    let snk: Vec<i32> = (0..n).map(|_| small(b)).collect();
    let per_pixel = b.bool();
    let weights: Vec<Vec<i32>> = (0..4).map(|_| (0..n).map(|_| small(b)).collect()).collect();
    let constant = match b.u8() % 8 {
        0 => MAX_PAIRWISE,
        _ => small(b),
    };
    let pairwise = if per_pixel {
        Pairwise::PerPixel {
            right: &weights[0],
            down: &weights[1],
            down_right: &weights[2],
            down_left: &weights[3],
        }
    } else {
        Pairwise::Constant(constant)
    };
    let grid = Grid {
        width: w,
        height: h,
        connectivity,
        source: &src,
        sink: &snk,
        pairwise,
    };
    let mut solver = GridMaxFlow::new();
    let mut labels = vec![0u8; n];
    let flow = match solver.solve_grid(&grid, &mut labels) {
        Ok(flow) => flow,
        Err(e) => panic!("{grid:?}: {e}"),
    };

    let mut g = MaxFlow::new();
    assert_eq!(g.add_nodes(n), Ok(0));
    let mut edges = Vec::new();
    for p in 0..n {
        assert_eq!(g.add_tweights(p, src[p], snk[p]), Ok(()));
    }
    let dirs: &[(usize, isize, usize)] = match connectivity {
        Connectivity::Four => &[(0, 1, 0), (1, 0, 1)],
        _ => &[(0, 1, 0), (1, 0, 1), (2, 1, 1), (3, -1, 1)],
    };
    for y in 0..h {
        for x in 0..w {
            for &(d, dx, dy) in dirs {
                let (nx, ny) = (x.wrapping_add_signed(dx), y + dy);
                if nx < w && ny < h {
                    let p = y * w + x;
                    let c = if per_pixel { weights[d][p] } else { constant };
                    assert_eq!(g.add_edge(p, ny * w + nx, c, c), Ok(()));
                    edges.push((p, ny * w + nx, c, c));
                }
            }
        }
    }
    assert_eq!(g.solve(), flow, "{grid:?}");
    let (source, sink): (Vec<i64>, Vec<i64>) = (
        src.iter().map(|&v| i64::from(v)).collect(),
        snk.iter().map(|&v| i64::from(v)).collect(),
    );
    assert_eq!(cut(&source, &sink, &edges, &labels), flow, "{grid:?}");
}
