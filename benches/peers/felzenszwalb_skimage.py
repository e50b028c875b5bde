#!/usr/bin/env python3
"""Peer comparison of Felzenszwalb segmentation: scikit-image vs vision_core::felzenszwalb, same image.

    pip install scikit-image
    FELZENSZWALB_LABELS=/tmp/ours.u32 cargo bench -p ipercept-benches --bench felzenszwalb
    python3 benches/peers/felzenszwalb_skimage.py [--ours-labels /tmp/ours.u32] [--ours-ms 25]

Builds, bit for bit, the 640x480 RGB scene of benches/benches/felzenszwalb.rs (integer value noise,
flat shapes and grain; the FNV-1a hash printed here must equal the bench's), times
skimage.segmentation.felzenszwalb(image, scale=100, sigma=0.8, min_size=50) on it (the best of
--rounds medians of --repeat runs, against load from other processes) and prints its segment
count. Run it right after the bench, so both see the same machine load. With --ours-labels (the bench's label dump) it compares the two segmentations:
segment counts, segments identical in both, and the adjusted Rand index. With --ours-ms (the
bench's time) it prints the ratio ours / scikit-image. --save-npy writes the image.
"""
import argparse
import statistics
import sys
import time

import numpy as np
import skimage
from skimage.segmentation import felzenszwalb

W, H = 640, 480
SEED = 0x5EEDF7E1
OCTAVES = [(6, 8), (5, 4), (4, 4), (3, 3), (2, 2)]
RECTS, DISCS = 14, 8
GRAIN_SEED, GRAIN = 0x9A41_0C3D, 8
SCALE, SIGMA, MIN_SIZE = 100, 0.8, 50
M32 = 0xFFFFFFFF


def hash32(x):
    """lowbias32 on a uint32 array (wrapping arithmetic)."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    return x ^ (x >> np.uint32(16))


def hash_scalar(x):
    return int(hash32(np.array([x & M32], np.uint32))[0])


def lattice(o, c, i, j):
    key = i | (j << np.uint32(12)) | np.uint32(c << 24) | np.uint32(o << 26)
    return (hash32(np.uint32(SEED) ^ key) >> np.uint32(24)).astype(np.int32) - 128


def noise(x, y, c):
    """Value noise of channel c (3: luminance): the octaves' bilinear lattice values, summed."""
    total = np.zeros((H, W), np.int32)
    for o, (l, amp) in enumerate(OCTAVES):
        s = 1 << l
        i, j = x >> np.uint32(l), y >> np.uint32(l)
        fx, fy = (x & np.uint32(s - 1)).astype(np.int32), (y & np.uint32(s - 1)).astype(np.int32)
        v = lambda di, dj: lattice(o, c, i + np.uint32(di), j + np.uint32(dj))
        top = v(0, 0) * (s - fx) + v(1, 0) * fx
        bottom = v(0, 1) * (s - fx) + v(1, 1) * fx
        total += amp * ((top * (s - fy) + bottom * fy) >> (2 * l))
    return total


def scene():
    y, x = np.mgrid[0:H, 0:W].astype(np.uint32)
    base = np.zeros((H, W, 3), np.int32)
    lum = noise(x, y, 3)
    for c in range(3):
        base[:, :, c] = 128 + ((2 * lum + noise(x, y, c)) * 3 >> 5)
    for r in range(RECTS + DISCS):
        h = [hash_scalar(SEED + 0x9E3779B9 * (r * 8 + k)) for k in range(7)]
        cx, cy = h[0] % W, h[1] % H
        rx, ry = 16 + h[2] % 80, 16 + h[3] % 60
        colour = [h[4] >> 24, h[5] >> 24, h[6] >> 24]
        y0, y1, x0, x1 = max(cy - ry, 0), min(cy + ry, H), max(cx - rx, 0), min(cx + rx, W)
        if r < RECTS:
            base[y0:y1, x0:x1] = colour
        else:
            yy, xx = np.mgrid[y0:y1, x0:x1]
            inside = (xx - cx) ** 2 + (yy - cy) ** 2 < rx * rx
            base[y0:y1, x0:x1][inside] = colour
    index = (y * np.uint32(W) + x)[:, :, None] * np.uint32(4) + np.arange(3, dtype=np.uint32)
    grain = (hash32(np.uint32(GRAIN_SEED) ^ index) >> np.uint32(28)).astype(np.int32) - GRAIN
    return np.clip(base + grain, 0, 255).astype(np.uint8)


def fnv1a(data):
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def adjusted_rand(a, b):
    """Adjusted Rand index of two label arrays (Hubert and Arabie)."""
    n = a.size
    pair = a.astype(np.int64) * (int(b.max()) + 1) + b
    comb = lambda c: (c * (c - 1) / 2).sum()
    sum_ij = comb(np.unique(pair, return_counts=True)[1].astype(np.float64))
    sum_a = comb(np.bincount(a).astype(np.float64))
    sum_b = comb(np.bincount(b).astype(np.float64))
    expected = sum_a * sum_b / (n * (n - 1) / 2)
    return (sum_ij - expected) / ((sum_a + sum_b) / 2 - expected)


def identical_segments(a, b):
    """Segments with exactly the same pixels in both, and the pixels they cover."""
    size_a, size_b = np.bincount(a), np.bincount(b)
    pairs, counts = np.unique(a.astype(np.int64) * (int(b.max()) + 1) + b, return_counts=True)
    la, lb = pairs // (int(b.max()) + 1), pairs % (int(b.max()) + 1)
    same = (counts == size_a[la]) & (counts == size_b[lb])
    return int(same.sum()), int(counts[same].sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per round (median)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds (best median kept)")
    ap.add_argument("--ours-labels", help="label dump of the Rust bench (FELZENSZWALB_LABELS)")
    ap.add_argument("--ours-ms", type=float, help="the Rust bench's time, ms")
    ap.add_argument("--save-npy", help="write the image (H x W x 3 uint8) here")
    args = ap.parse_args()

    img = scene()
    if args.save_npy:
        np.save(args.save_npy, img)
    print(f"scikit-image {skimage.__version__}, {W}x{H} RGB, image fnv1a {fnv1a(img.tobytes()):016x}, "
          f"scale {SCALE}, sigma {SIGMA}, min_size {MIN_SIZE}")
    labels = felzenszwalb(img, scale=SCALE, sigma=SIGMA, min_size=MIN_SIZE)
    medians = []
    for _ in range(args.rounds):
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            felzenszwalb(img, scale=SCALE, sigma=SIGMA, min_size=MIN_SIZE)
            times.append((time.perf_counter() - t0) * 1e3)
        medians.append(statistics.median(times))
    ms = min(medians)
    n_sk = int(labels.max()) + 1
    print(f"scikit-image: {ms:.1f} ms, {n_sk} segments")
    if args.ours_ms:
        print(f"ours / scikit-image time: {args.ours_ms / ms:.3f}")
    if args.ours_labels:
        ours = np.fromfile(args.ours_labels, dtype="<u4").astype(np.int64)
        if ours.size != W * H:
            sys.exit(f"{args.ours_labels}: {ours.size} labels, expected {W * H}")
        theirs = labels.ravel().astype(np.int64)
        same, pixels = identical_segments(ours, theirs)
        print(f"ours: {int(ours.max()) + 1} segments; identical in both: {same} segments, "
              f"{100 * pixels / ours.size:.1f} % of the pixels; adjusted Rand index {adjusted_rand(ours, theirs):.4f}")


if __name__ == "__main__":
    sys.exit(main())
