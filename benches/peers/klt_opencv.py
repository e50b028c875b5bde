#!/usr/bin/env python3
"""Peer comparison of corners + pyramidal KLT: OpenCV vs `ipercept bench klt`, same frames, one run.

    pip install opencv-python-headless
    cargo build --release -p ipercept-cli
    python3 benches/peers/klt_opencv.py [--frames A.png B.png] [--repeat 50]

Without --frames it writes a synthetic 640x480 pair (photo-like value-noise texture and its warp by
1 deg + (2.3, 1.7) px about the centre) and also reports tracking errors against that warp. Both
frames sample the same continuous texture (--warp exact, the default), so the true warp is exact.
--warp opencv instead resamples A with cv2.warpAffine(INTER_CUBIC), as this script used to: its
kernel (Keys a = -0.75) does not reproduce linear ramps and moves the content by up to 0.047 px per
axis (0.042 px at the fractions 0.3 / 0.7 of this shift), which adds about 0.04 px to the medians of
both trackers.
Both sides run single-threaded with the same parameters (quality 0.01, min distance 10 px,
window 21, maxLevel 3, 30 iterations / eps 0.01) and OpenCV tracks exactly the points ipercept
detected. KLT times include building both pyramids (OpenCV builds them inside calcOpticalFlowPyrLK).
Prints per feature count the median times (best of alternating rounds, against load from other
processes) and the ratio ipercept / OpenCV.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

WIN = 21
MAX_LEVEL = 3
QUALITY = 0.01
MIN_DISTANCE = 10
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
ROT_DEG, SHIFT = 1.0, (2.3, 1.7)


def cubic_kernel(t, a=-0.75):
    """Keys' cubic convolution kernel; a = -0.75 is OpenCV's INTER_CUBIC."""
    t = np.abs(t)
    near = (a + 2) * t ** 3 - (a + 3) * t ** 2 + 1
    far = a * t ** 3 - 5 * a * t ** 2 + 8 * a * t - 4 * a
    return np.where(t <= 1, near, np.where(t < 2, far, 0.0))


def upsampled(grid, cell, x, y):
    """cv2.resize(grid, cell x, INTER_CUBIC) as a function of continuous destination coordinates."""
    gh, gw = grid.shape
    sx, sy = (x + 0.5) / cell - 0.5, (y + 0.5) / cell - 0.5
    x0, y0 = np.floor(sx), np.floor(sy)
    out = np.zeros_like(sx)
    for j in range(-1, 3):
        wy = cubic_kernel(sy - y0 - j)
        yy = np.clip(y0 + j, 0, gh - 1).astype(int)
        for i in range(-1, 3):
            xx = np.clip(x0 + i, 0, gw - 1).astype(int)
            out += cubic_kernel(sx - x0 - i) * wy * grid[yy, xx]
    return out


def synthetic_pair(path_a, path_b, seed=1, w=640, h=480, warp="exact"):
    rng = np.random.default_rng(seed)
    grids = [(cell, rng.random((h // cell + 4, w // cell + 4)).astype(np.float32) * 2 - 1)
             for cell in (48, 24, 12, 6)]

    def texture(x, y):
        img, amp = np.zeros_like(x), 1.0
        for cell, grid in grids:
            img += amp * upsampled(grid.astype(np.float64), cell, x + cell, y + cell)
            amp *= 0.6
        return img

    m = cv2.getRotationMatrix2D((w / 2, h / 2), -ROT_DEG, 1.0)  # -: cv2 angles are counter-clockwise
    m[0, 2] += SHIFT[0]
    m[1, 2] += SHIFT[1]
    # A as cv2.resize makes it (what `texture` evaluates at the pixel centres, to ~1e-5).
    img = np.zeros((h, w), np.float64)
    amp = 1.0
    for cell, grid in grids:
        up = cv2.resize(grid, (grid.shape[1] * cell, grid.shape[0] * cell), interpolation=cv2.INTER_CUBIC)
        img += amp * up[cell:cell + h, cell:cell + w]
        amp *= 0.6
    lo, hi = img.min(), img.max()
    if warp == "exact":
        y, x = np.mgrid[0:h, 0:w].astype(np.float64)
        inv = cv2.invertAffineTransform(m)
        b = texture(inv[0, 0] * x + inv[0, 1] * y + inv[0, 2], inv[1, 0] * x + inv[1, 1] * y + inv[1, 2])
        b = 20 + 215 * (b - lo) / (hi - lo)
    img = 20 + 215 * (img - lo) / (hi - lo)
    if warp == "opencv":
        b = cv2.warpAffine(img.astype(np.float32), m, (w, h), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
    a = np.clip(np.round(img), 0, 255).astype(np.uint8)
    b = np.clip(np.round(b), 0, 255).astype(np.uint8)
    cv2.imwrite(path_a, a)
    cv2.imwrite(path_b, b)
    return m


def errors(p0, p1, status, m, w, h, margin=12):
    gt = p0 @ m[:, :2].T + m[:, 2]
    inside = (gt[:, 0] >= margin) & (gt[:, 1] >= margin) & (gt[:, 0] < w - margin) & (gt[:, 1] < h - margin)
    ok = inside & (status > 0)
    e = np.linalg.norm(p1 - gt, axis=1)[ok]
    return np.median(e), np.percentile(e, 95), ok.sum() / max(inside.sum(), 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", nargs=2, metavar=("A", "B"))
    ap.add_argument("--repeat", type=int, default=30, help="timed runs per round (median)")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds (best median kept)")
    ap.add_argument("--counts", type=int, nargs="+", default=[150, 500, 1000])
    ap.add_argument("--warp", choices=["exact", "opencv"], default="exact",
                    help="synthetic B: sampled from the texture (exact truth) or cv2.warpAffine of A")
    here = os.path.dirname(os.path.abspath(__file__))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(here, "..", "..", "target"))
    ap.add_argument("--ipercept", default=os.path.join(target, "release", "ipercept"))
    args = ap.parse_args()
    cv2.setNumThreads(1)

    warp = None
    tmp = tempfile.mkdtemp(prefix="klt_peer_")
    if args.frames:
        path_a, path_b = args.frames
    else:
        path_a, path_b = os.path.join(tmp, "a.png"), os.path.join(tmp, "b.png")
        warp = synthetic_pair(path_a, path_b, warp=args.warp)
    a = cv2.imread(path_a, cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(path_b, cv2.IMREAD_GRAYSCALE)
    h, w = a.shape
    print(f"OpenCV {cv2.__version__}, {w}x{h}, window {WIN}, maxLevel {MAX_LEVEL}, single thread, "
          f"best of {args.rounds} alternating rounds of the median of {args.repeat}")
    print(f"{'N':>5} | {'corners ms':>22} {'ratio':>6} | {'KLT ms':>22} {'ratio':>6}"
          + (" | accuracy median / p95 px, tracked (ipercept ; OpenCV)" if warp is not None else ""))
    for n in args.counts:
        # Rounds alternate between the two, and each side keeps its best round's median, so that a
        # burst of load from another process on the machine does not decide the ratio.
        ip_c, ip_k, cv_c, cv_k = [], [], [], []
        for _ in range(args.rounds):
            out = subprocess.run([args.ipercept, "bench", "klt", "--frames", path_a, path_b, "--features", str(n),
                                  "--repeat", str(args.repeat), "--quality", str(QUALITY),
                                  "--min-distance", str(MIN_DISTANCE), "--win", str(WIN),
                                  "--max-level", str(MAX_LEVEL)], check=True, capture_output=True, text=True)
            ip = json.loads(out.stdout)
            ip_c.append(ip["corners_ms"])
            ip_k.append(ip["klt_ms"])
            pts = np.array([[p[0], p[1]] for p in ip["points"]], np.float32).reshape(-1, 1, 2)
            tc, tk = [], []
            cv2.goodFeaturesToTrack(a, n, QUALITY, MIN_DISTANCE)
            cv2.calcOpticalFlowPyrLK(a, b, pts, None, winSize=(WIN, WIN), maxLevel=MAX_LEVEL, criteria=CRITERIA)
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                cv_pts = cv2.goodFeaturesToTrack(a, n, QUALITY, MIN_DISTANCE)
                t1 = time.perf_counter()
                p1, st, _ = cv2.calcOpticalFlowPyrLK(a, b, pts, None, winSize=(WIN, WIN), maxLevel=MAX_LEVEL,
                                                     criteria=CRITERIA)
                t2 = time.perf_counter()
                tc.append((t1 - t0) * 1e3)
                tk.append((t2 - t1) * 1e3)
            cv_c.append(statistics.median(tc))
            cv_k.append(statistics.median(tk))
        ipc, ipk, cvc, cvk = min(ip_c), min(ip_k), min(cv_c), min(cv_k)
        line = (f"{n:>5} | {ipc:7.3f} vs {cvc:7.3f} ({len(cv_pts):4d}) {ipc / cvc:6.2f} | "
                f"{ipk:7.3f} vs {cvk:7.3f} ({ip['features']:4d}) {ipk / cvk:6.2f}")
        if warp is not None:
            p = np.array(ip["points"], np.float64)
            mi, pi, fi = errors(p[:, :2], p[:, 2:4], p[:, 4], warp, w, h)
            mc, pc, fc = errors(pts.reshape(-1, 2).astype(np.float64), p1.reshape(-1, 2), st.ravel(), warp, w, h)
            line += f" | {mi:.4f} / {pi:.4f}, {100 * fi:.1f} % ; {mc:.4f} / {pc:.4f}, {100 * fc:.1f} %"
        print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
