//! Times `vision_core::maxflow::GridMaxFlow` on the 640×480 noisy disk of issue 7 (the instance
//! of the module's exactness test, `benches/benches/maxflow.rs` and
//! `benches/peers/maxflow_pymaxflow.py`), 4- and 8-connected, Potts weight 10.
//!
//! ```text
//! cargo run --release -p vision-core --example maxflow_grid [-- ROUNDS]
//! ```
//!
//! Prints the FNV-1a hash of the unaries (the peer script checks it against its own), then per
//! connectivity one line `maxflow N-connected: flow F, build+solve B ms, solve S ms` (medians
//! over `ROUNDS` runs, default 21; build+solve is one `build` then one `solve` on a reused solver).

use std::time::Instant;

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
const DEFAULT_ROUNDS: usize = 21;

/// Chris Wellons' `lowbias32` integer hash.
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// Unaries `(source, sink)` = costs of the foreground and background labels: a disk of 170 on
/// 80, plus the centred sum of the four bytes of a hash of the pixel index times 3/8.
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

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rounds = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => DEFAULT_ROUNDS,
    };
    let (source, sink) = noisy_disk();
    println!(
        "noisy disk {W}x{H}: unaries fnv1a {:016x}, Potts {POTTS}",
        fnv1a(&source, &sink)
    );
    for connectivity in [Connectivity::Four, Connectivity::Eight] {
        let grid = Grid {
            width: W,
            height: H,
            connectivity,
            source: &source,
            sink: &sink,
            pairwise: Pairwise::Constant(POTTS),
        };
        let mut solver = GridMaxFlow::new();
        let mut both = Vec::with_capacity(rounds);
        let mut solve = Vec::with_capacity(rounds);
        let mut flow = 0;
        for _ in 0..rounds.max(1) {
            let t0 = Instant::now();
            solver.build(&grid)?;
            let t1 = Instant::now();
            flow = solver.solve();
            let t2 = Instant::now();
            both.push((t2 - t0).as_secs_f64() * 1e3);
            solve.push((t2 - t1).as_secs_f64() * 1e3);
        }
        println!(
            "maxflow {}-connected: flow {flow}, build+solve {:.2} ms, solve {:.2} ms",
            connectivity.neighbours(),
            median(&mut both),
            median(&mut solve)
        );
    }
    Ok(())
}
