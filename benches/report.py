#!/usr/bin/env python3
"""Regenerates benches/README.md: every criterion bench's median and every peer ratio, measured
side by side on this machine.

    python3 benches/report.py                 # all benches, then all peers (about 30 min)
    python3 benches/report.py --quick         # shorter criterion runs (1 s warm-up, 2 s measuring)
    python3 benches/report.py --no-bench      # peers only; bench medians from target/criterion

Needs the peers' Python packages (`pip install opencv-python-headless PyMaxflow scikit-image
networkx numpy`); a peer whose package is missing is reported as such, not skipped silently.
CARGO_TARGET_DIR is honoured (criterion's results are under it).
"""
import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TARGET = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
CRITERION = os.path.join(TARGET, "criterion")


def bench_names():
    """The [[bench]] names of benches/Cargo.toml, in file order."""
    text = open(os.path.join(ROOT, "benches", "Cargo.toml")).read()
    return re.findall(r'\[\[bench\]\]\s*\nname\s*=\s*"([^"]+)"', text)


def criterion_results(since=0.0):
    """{full id: (median ns, low ns, high ns, mtime)} of criterion's latest results."""
    out = {}
    for dirpath, _, files in os.walk(CRITERION):
        if os.path.basename(dirpath) != "new" or "estimates.json" not in files:
            continue
        est_path = os.path.join(dirpath, "estimates.json")
        mtime = os.path.getmtime(est_path)
        if mtime < since:
            continue
        try:
            bench = json.load(open(os.path.join(dirpath, "benchmark.json")))
            est = json.load(open(est_path))["median"]
        except (OSError, ValueError, KeyError):
            continue
        ci = est["confidence_interval"]
        out[bench["full_id"]] = (est["point_estimate"], ci["lower_bound"], ci["upper_bound"], mtime)
    return out


def fmt_ns(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def peer_rows(key, out):
    """(what, ours ms, peer ms, ours / peer) rows parsed from a peer script's output."""
    rows = []
    num = r"([0-9.]+)"
    if key == "klt":
        pat = rf"^\s*(\d+) \| +{num} vs +{num} \(\s*\d+\)\s+{num} \| +{num} vs +{num} \(\s*\d+\)\s+{num}"
        for m in re.finditer(pat, out, re.M):
            n = m.group(1)
            rows.append((f"Shi–Tomasi corners, {n} features", *map(float, m.group(2, 3, 4))))
            rows.append((f"pyramidal KLT, {n} features", *map(float, m.group(5, 6, 7))))
    elif key == "maxflow":
        peer = {m.group(1): (float(m.group(2)), float(m.group(3))) for m in re.finditer(
            rf"PyMaxflow (\d)-connected: flow \d+, build\+solve {num} ms, solve {num} ms", out)}
        for m in re.finditer(rf"ours +(\d)-connected: flow \d+, build\+solve {num} ms, solve {num} ms", out):
            k, both, solve = m.group(1), float(m.group(2)), float(m.group(3))
            if k in peer:
                rows.append((f"max-flow {k}-connected, build + solve", both, peer[k][0], both / peer[k][0]))
                rows.append((f"max-flow {k}-connected, solve", solve, peer[k][1], solve / peer[k][1]))
    elif key in ("felzenszwalb", "shape"):
        label = {"felzenszwalb": ("Felzenszwalb segmentation", r"scikit-image: "),
                 "shape": ("skeleton", r"skimage\.morphology\.skeletonize: ")}[key]
        m = re.search(label[1] + num + " ms", out)
        r = re.search(r"ours / (?:scikit-image time|skimage) *[:=] *" + num, out)
        if m and r:
            peer_ms, ratio = float(m.group(1)), float(r.group(1))
            rows.append((label[0], peer_ms * ratio, peer_ms, ratio))
    elif key == "mincut":
        for m in re.finditer(rf"n (\d+), \d+ edges: networkx cut \S+ in {num} ms; ours cut \S+ in {num} ms; "
                             rf"ours / networkx = {num}", out):
            rows.append((f"Stoer–Wagner, {m.group(1)} nodes", float(m.group(3)), float(m.group(2)),
                         float(m.group(4))))
    return rows


def run(cmd, env=None):
    """(exit code, stdout + stderr) of `cmd` run from the repository root."""
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    return p.returncode, (p.stdout + p.stderr).strip()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="criterion: 1 s warm-up, 2 s measuring")
    ap.add_argument("--no-bench", action="store_true", help="use criterion's stored results")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--out", default=os.path.join(ROOT, "benches", "README.md"))
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="ipercept-report-")
    labels = os.path.join(tmp, "felzenszwalb.u32")
    skeleton = os.path.join(tmp, "skeleton.u8")
    env = dict(os.environ, FELZENSZWALB_LABELS=labels, SHAPE_SKELETON=skeleton)
    per_bench = {}
    failures = []
    for name in bench_names():
        if args.no_bench:
            break
        start = time.time()
        cmd = ["cargo", "bench", "-p", "ipercept-benches", "--bench", name, "--"]
        if args.quick:
            cmd += ["--warm-up-time", "1", "--measurement-time", "2"]
        print("running", " ".join(cmd), flush=True)
        code, text = run(cmd, env)
        if code != 0:
            failures.append(f"`cargo bench --bench {name}` failed:\n\n```\n{text[-2000:]}\n```")
        per_bench[name] = sorted(criterion_results(since=start))
    results = criterion_results()
    if args.no_bench:
        # Without a run, the bench a result came from is unknown: one table, by id.
        per_bench = {"(stored results)": sorted(results)}

    peers = []  # (what, ours, peer, ratio, output)
    if not args.no_peers:
        def median_ms(full_id):
            r = results.get(full_id)
            return None if r is None else r[0] / 1e6

        code, text = run(["cargo", "build", "--quiet", "--release", "-p", "ipercept-cli", "--no-default-features"])
        klt = ["python3", "benches/peers/klt_opencv.py"] if code == 0 else None
        peer_cmds = [
            ("klt", "corners + pyramidal KLT vs OpenCV (150 / 500 / 1000 features, 640×480)", klt),
            ("maxflow", "grid max-flow vs PyMaxflow (640×480 noisy disk)",
             ["python3", "benches/peers/maxflow_pymaxflow.py"]),
            ("felzenszwalb", "Felzenszwalb segmentation vs scikit-image (640×480 RGB)",
             ["python3", "benches/peers/felzenszwalb_skimage.py", "--ours-labels", labels]
             + (["--ours-ms", str(median_ms("felzenszwalb/rgb_640x480_one_shot"))]
                if median_ms("felzenszwalb/rgb_640x480_one_shot") else [])),
            ("shape", "skeleton (Zhang–Suen) vs scikit-image's skeletonize (640×480 mask)",
             ["python3", "benches/peers/shape_skimage.py", "--ours-skeleton", skeleton]
             + (["--ours-ms", str(median_ms("shape/skeletonize_640x480_reused"))]
                if median_ms("shape/skeletonize_640x480_reused") else [])),
            ("mincut", "Stoer–Wagner global min-cut vs networkx (planted clusters, 150 / 500 nodes)",
             ["python3", "benches/peers/mincut_networkx.py"]),
        ]
        for key, what, cmd in peer_cmds:
            if cmd is None:
                peers.append((key, what, "", f"`cargo build --release -p ipercept-cli --no-default-features` failed:\n{text[-1000:]}"))
                continue
            print("running", " ".join(cmd), flush=True)
            code, out = run(cmd)
            if code != 0:
                out += f"\n(exit code {code})"
                failures.append(f"peer `{' '.join(cmd)}` failed (its output below)")
            peers.append((key, what, " ".join(cmd), out))

    rustc = run(["rustc", "--version"])[1]
    cpu = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# Benchmark report",
        "",
        "Generated by `python3 benches/report.py"
        + (" --quick" if args.quick else "") + (" --no-bench" if args.no_bench else "")
        + "` (do not edit by hand; rerun it). Medians of criterion's samples with their 95 %",
        "confidence interval; peers timed side by side by the scripts in `benches/peers/` on the",
        "same inputs (each checks that both sides computed the same answer).",
        "",
        f"- machine: {cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()};"
        f" load average before the run {os.getloadavg()[0]:.2f}",
        f"- {rustc}; {now}",
        "",
        "## Hot paths (criterion)",
        "",
    ]
    for name, ids in per_bench.items():
        if not ids:
            continue
        lines += [f"### `{name}`", "", "| bench | median | 95 % CI |", "|---|---:|---|"]
        for full_id in ids:
            med, lo, hi, _ = results[full_id]
            lines.append(f"| `{full_id}` | {fmt_ns(med)} | {fmt_ns(lo)} – {fmt_ns(hi)} |")
        lines.append("")
    if peers:
        lines += ["## Peers", "", "Below 1 is faster than the peer.", "",
                  "| what | ours (ms) | peer (ms) | ours / peer |", "|---|---:|---:|---:|"]
        for key, what, cmd, out in peers:
            rows = peer_rows(key, out)
            if not rows:
                lines.append(f"| {what} | — | — | no result (output below) |")
            peer_name = what.split(" vs ")[-1].split(" (")[0]
            for name, ours_ms, peer_ms, ratio in rows:
                lines.append(f"| {name} vs {peer_name} | {ours_ms:.4g} | {peer_ms:.4g} | {ratio:.3g} |")
        lines.append("")
        for key, what, cmd, out in peers:
            shown = cmd.replace(tmp, "$TMP")
            lines += [f"### {what}", "", f"`{shown}`", "", "```", out, "```", ""]
    if failures:
        lines += ["## Failures", ""] + failures + [""]
    with open(args.out, "w") as f:
        f.write("\n".join(lines))
    print("wrote", args.out)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
