#!/usr/bin/env python3
"""Peer comparison of grid max-flow: PyMaxflow vs vision_core::maxflow::GridMaxFlow, same instance.

    pip install PyMaxflow numpy
    python3 benches/peers/maxflow_pymaxflow.py [--no-ours] [--repeat 7] [--rounds 3]

Builds, bit for bit, the 640x480 noisy disk of issue 7 (vision-core/examples/maxflow_grid.rs,
benches/benches/maxflow.rs and the maxflow module's exactness test): background 80, a disk of
radius 120 at the centre of 170, plus the centred sum of the four bytes of a lowbias32 hash of
the pixel index times 3/8; unaries round((I - mu)^2 / (2 sigma^2) * 10) with sigma 60, mu 170
for label 1 (source capacity) and 80 for label 0 (sink capacity); Potts weight 10 on each
neighbour pair, one symmetric edge per pair, 4- and 8-connected.

Times PyMaxflow's grid build (add_grid_nodes, add_grid_edges, add_grid_tedges) plus maxflow, and
maxflow alone (the best of --rounds medians of --repeat runs, against load from other
processes). Unless --no-ours, it then runs `cargo run --release -p vision-core --example
maxflow_grid` (CARGO_TARGET_DIR is honoured), checks that the unary hash and the flows agree,
and prints both times and the ratio ours / PyMaxflow.
"""
import argparse
import re
import statistics
import subprocess
import sys
import time

import maxflow
import numpy as np

W, H = 640, 480
SEED = 0x6D617866
RADIUS, BACKGROUND, FOREGROUND = 120, 80, 170
UNARY_DIV = 720  # 2 sigma^2 / 10, sigma = 60
POTTS = 10
# Forward half of each neighbourhood, so that symmetric=True adds every pair once.
STRUCTURES = {
    4: np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0]]),
    8: np.array([[0, 0, 0], [0, 0, 1], [1, 1, 1]]),
}


def hash32(x):
    """lowbias32 on a uint32 array (wrapping arithmetic)."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    return x ^ (x >> np.uint32(16))


def noisy_disk():
    y, x = np.mgrid[0:H, 0:W].astype(np.int64)
    inside = (x - W // 2) ** 2 + (y - H // 2) ** 2 < RADIUS * RADIUS
    base = np.where(inside, FOREGROUND, BACKGROUND).astype(np.int32)
    r = hash32(np.uint32(SEED) ^ np.arange(W * H, dtype=np.uint32)).reshape(H, W)
    s = sum(((r >> np.uint32(8 * k)) & np.uint32(255)).astype(np.int32) for k in range(4))
    img = np.clip(base + (((s - 510) * 3) >> 3), 0, 255)
    unary = lambda mu: (((img - mu) ** 2 + UNARY_DIV // 2) // UNARY_DIV).astype(np.int32)
    return unary(FOREGROUND), unary(BACKGROUND)


def fnv1a(data):
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def build(source, sink, k):
    g = maxflow.Graph[int](W * H, 2 * k * W * H)
    nodes = g.add_grid_nodes((H, W))
    g.add_grid_edges(nodes, weights=POTTS, structure=STRUCTURES[k], symmetric=True)
    g.add_grid_tedges(nodes, source, sink)
    return g


def best_median(f, repeat, rounds):
    medians = []
    for _ in range(rounds):
        times = [f() for _ in range(repeat)]
        medians.append(statistics.median(times))
    return min(medians)


def run_ours():
    out = subprocess.run(
        ["cargo", "run", "--quiet", "--release", "-p", "vision-core", "--example", "maxflow_grid"],
        check=True, capture_output=True, text=True).stdout
    hash_ = re.search(r"fnv1a ([0-9a-f]{16})", out).group(1)
    ours = {}
    for m in re.finditer(r"maxflow (\d)-connected: flow (\d+), build\+solve ([\d.]+) ms, solve ([\d.]+) ms", out):
        ours[int(m.group(1))] = (int(m.group(2)), float(m.group(3)), float(m.group(4)))
    return int(hash_, 16), ours


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per round (median)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds (best median kept)")
    ap.add_argument("--no-ours", action="store_true", help="time PyMaxflow only")
    args = ap.parse_args()

    source, sink = noisy_disk()
    digest = fnv1a(np.concatenate([source.ravel(), sink.ravel()]).astype("<i4").tobytes())
    print(f"PyMaxflow {maxflow.__version__}, noisy disk {W}x{H}: unaries fnv1a {digest:016x}, Potts {POTTS}")
    ours = None
    if not args.no_ours:
        their_hash, ours = run_ours()
        if their_hash != digest:
            sys.exit(f"instances differ: ours fnv1a {their_hash:016x}")
    for k in (4, 8):
        def both():
            t0 = time.perf_counter()
            build(source, sink, k).maxflow()
            return (time.perf_counter() - t0) * 1e3

        def solve():
            g = build(source, sink, k)
            t0 = time.perf_counter()
            g.maxflow()
            return (time.perf_counter() - t0) * 1e3

        flow = build(source, sink, k).maxflow()
        t_both = best_median(both, args.repeat, args.rounds)
        t_solve = best_median(solve, args.repeat, args.rounds)
        print(f"PyMaxflow {k}-connected: flow {flow}, build+solve {t_both:.1f} ms, solve {t_solve:.1f} ms")
        if ours:
            o_flow, o_both, o_solve = ours[k]
            if o_flow != flow:
                sys.exit(f"flows differ: ours {o_flow}, PyMaxflow {flow}")
            print(f"ours      {k}-connected: flow {o_flow}, build+solve {o_both:.1f} ms, solve {o_solve:.1f} ms; "
                  f"ratio ours / PyMaxflow: build+solve {o_both / t_both:.3f}, solve {o_solve / t_solve:.3f}")


if __name__ == "__main__":
    sys.exit(main())
