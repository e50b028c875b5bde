#!/usr/bin/env python3
"""Peer comparison of the global minimum cut: networkx's stoer_wagner vs
kinematics_core::graph::StoerWagner, on the same planted-cluster graphs.

    pip install networkx numpy
    python3 benches/peers/mincut_networkx.py [--sizes 150 500] [--rounds 3] [--no-ours]

The graphs are those of benches/benches/graph.rs in kind (5 clusters of n/5 nodes, an edge inside
a cluster with probability 0.5 and weight in [0.5, 1.5), between clusters with probability 0.01
and weight in [0.01, 0.2)), drawn here with numpy's PCG64 (seed 0x19e3c) and written as an edge
list, so both sides cut the identical graph. networkx is timed as the best of --rounds runs;
ours with `cargo run --release -p ipercept-benches --example mincut_edges` (median of 20 runs;
CARGO_TARGET_DIR is honoured). The cut weights must agree (relative 1e-9); prints both times and
the ratio ours / networkx.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import networkx as nx
import numpy as np

SEED = 0x19E3C
P_INTRA, P_INTER = 0.5, 0.01


def planted(n, clusters=5):
    size = n // clusters
    rng = np.random.Generator(np.random.PCG64(SEED + n))
    edges = []
    for a in range(n):
        for b in range(a + 1, n):
            if a // size == b // size:
                if rng.random() < P_INTRA:
                    edges.append((a, b, rng.uniform(0.5, 1.5)))
            elif rng.random() < P_INTER:
                edges.append((a, b, rng.uniform(0.01, 0.2)))
    return edges


def ours(path):
    out = subprocess.run(
        ["cargo", "run", "--quiet", "--release", "-p", "ipercept-benches", "--example",
         "mincut_edges", "--", path],
        capture_output=True, text=True, check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[150, 500])
    ap.add_argument("--rounds", type=int, default=3, help="networkx runs (best kept)")
    ap.add_argument("--no-ours", action="store_true", help="time networkx only")
    args = ap.parse_args()
    print(f"networkx {nx.__version__}, planted clusters (5), stoer_wagner, single thread")
    status = 0
    for n in args.sizes:
        edges = planted(n)
        g = nx.Graph()
        g.add_nodes_from(range(n))
        g.add_weighted_edges_from(edges)
        if not nx.is_connected(g):
            print(f"n {n}: the planted graph is disconnected; networkx's stoer_wagner needs it connected")
            status = 1
            continue
        best = float("inf")
        for _ in range(args.rounds):
            start = time.perf_counter()
            cut, _ = nx.stoer_wagner(g)
            best = min(best, (time.perf_counter() - start) * 1e3)
        line = f"n {n}, {len(edges)} edges: networkx cut {cut:.9f} in {best:.1f} ms"
        if not args.no_ours:
            with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
                f.write(f"{n}\n")
                f.writelines(f"{a} {b} {w!r}\n" for a, b, w in edges)
                path = f.name
            try:
                o = ours(path)
            finally:
                os.unlink(path)
            if abs(o["cut"] - cut) > 1e-9 * max(1.0, abs(cut)):
                print(f"n {n}: cut weights differ: ours {o['cut']}, networkx {cut}")
                status = 1
            line += f"; ours cut {o['cut']:.9f} in {o['ms']:.3f} ms; ours / networkx = {o['ms'] / best:.5f}"
        print(line, flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
