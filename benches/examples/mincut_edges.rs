//! Times `kinematics_core::graph::stoer_wagner` on a graph read from an edge-list file, for the
//! networkx peer (`benches/peers/mincut_networkx.py`), which writes the file and runs this on it.
//!
//! ```sh
//! cargo run --release -p ipercept-benches --example mincut_edges -- GRAPH.txt [REPEAT]
//! ```
//!
//! The file: the node count on the first line, then one `a b weight` line per edge. Prints one
//! JSON line: `{"nodes", "edges", "cut", "side", "ms"}` (`ms`: the median of REPEAT runs, default
//! 20; `side`: the size of node 0's side).

use std::process::ExitCode;
use std::time::Instant;

use kinematics_core::graph::{Graph, StoerWagner};

fn read_graph(path: &str) -> Result<(Graph, usize), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut lines = text.lines().enumerate();
    let n: usize = lines
        .next()
        .and_then(|(_, l)| l.trim().parse().ok())
        .ok_or_else(|| format!("{path}: line 1: expected the node count"))?;
    let mut g = Graph::new(n);
    let mut edges = 0;
    for (i, line) in lines {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.is_empty() {
            continue;
        }
        let bad = || format!("{path}: line {}: expected `a b weight`", i + 1);
        let [a, b, w] = f[..] else {
            return Err(bad());
        };
        let (a, b, w) = (
            a.parse().map_err(|_| bad())?,
            b.parse().map_err(|_| bad())?,
            w.parse().map_err(|_| bad())?,
        );
        g.add_edge(a, b, w)
            .map_err(|e| format!("{path}: line {}: {e}", i + 1))?;
        edges += 1;
    }
    Ok((g, edges))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.first() else {
        eprintln!("usage: mincut_edges GRAPH.txt [REPEAT]");
        return ExitCode::from(2);
    };
    let repeat: usize = match args.get(1).map(|r| r.parse()) {
        None => 20,
        Some(Ok(r)) if r > 0 => r,
        Some(_) => {
            eprintln!("REPEAT: expected a positive count");
            return ExitCode::from(2);
        }
    };
    let (g, edges) = match read_graph(path) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let mut sw = StoerWagner::new();
    let mut times = Vec::with_capacity(repeat);
    let mut cut = None;
    for _ in 0..repeat {
        let start = Instant::now();
        cut = sw.min_cut(&g);
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let Some(cut) = cut else {
        eprintln!("{path}: fewer than two nodes");
        return ExitCode::from(2);
    };
    println!(
        "{{\"nodes\": {}, \"edges\": {edges}, \"cut\": {}, \"side\": {}, \"ms\": {}}}",
        g.node_count(),
        cut.weight,
        cut.side.len(),
        times[times.len() / 2]
    );
    ExitCode::SUCCESS
}
