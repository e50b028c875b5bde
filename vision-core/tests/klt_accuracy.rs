//! KLT accuracy against ground truth on textured images warped by known transforms.
// Test helpers outside #[test] functions unwrap too: a failure is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{
    cubic_kernel, median_p95, texture, to_u8, warp_image, ValueNoise, Warp, OPENCV_CUBIC_A,
};
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::ImageView;
use vision_core::klt::{KltParams, KltTracker, Track, TrackStatus};

const W: usize = 640;
const H: usize = 480;
/// Issue 4 targets on subpixel rigid warps.
const MEDIAN_MAX_PX: f64 = 0.06;
const P95_MAX_PX: f64 = 0.15;
const TRACKED_MIN: f64 = 0.99;
/// Integer shifts must be recovered to this (px).
const INTEGER_SHIFT_TOL_PX: f64 = 1e-3;
/// Points whose true position is closer than this to the border are not counted: their window
/// leaves the image, where the warped image is made up.
const MARGIN_PX: f64 = 12.0;
/// Pure subpixel shifts of the peer texture, which the translation model fits exactly: the
/// tracker's own error is about 0.011 px median and 0.025 px p95 there (OpenCV's the same), so
/// these bounds (about twice that) catch any systematic loss of subpixel accuracy.
const SHIFT_MEDIAN_MAX_PX: f64 = 0.025;
const SHIFT_P95_MAX_PX: f64 = 0.05;
/// Largest mean signed error per axis on pure shifts (px).
const SHIFT_BIAS_MAX_PX: f64 = 0.01;

fn detect(img: &[u8], n: usize) -> Vec<[f32; 2]> {
    let mut det = CornerDetector::new(CornerParams {
        quality_level: 0.01,
        min_distance_px: 8.0,
        ..CornerParams::default()
    });
    let mut out = vec![[0.0f32; 2]; n];
    let k = det
        .detect(ImageView::new(W, H, W, img).unwrap(), None, &mut out)
        .unwrap();
    out.truncate(k);
    out
}

fn track(a: &[u8], b: &[u8], pts: &[[f32; 2]], params: KltParams) -> Vec<Track> {
    let mut t = KltTracker::new(params).unwrap();
    t.push_frame(ImageView::new(W, H, W, a).unwrap()).unwrap();
    t.push_frame(ImageView::new(W, H, W, b).unwrap()).unwrap();
    let mut out = vec![Track::default(); pts.len()];
    t.track(pts, None, &mut out).unwrap();
    out
}

/// Tracking accuracy of one pair against its true warp.
struct Accuracy {
    median: f64,
    p95: f64,
    /// Fraction of the counted points that were tracked.
    tracked: f64,
    /// Points counted (true position inside the margin).
    counted: usize,
    /// Mean signed error `tracked − true` per axis (px).
    bias: [f64; 2],
}

/// Detects corners in `a`, tracks them into `b` and compares with `warp`.
fn accuracy(a: &[f64], b: &[f64], warp: &Warp, params: KltParams) -> Accuracy {
    let (a8, b8) = (to_u8(a), to_u8(b));
    let pts = detect(&a8, 500);
    assert!(pts.len() >= 400, "only {} corners", pts.len());
    let tracks = track(&a8, &b8, &pts, params);
    let mut errs = Vec::new();
    let mut bias = [0.0f64; 2];
    let (mut counted, mut tracked) = (0usize, 0usize);
    for (p, t) in pts.iter().zip(&tracks) {
        let gt = warp.apply([f64::from(p[0]), f64::from(p[1])]);
        let inside = gt[0] >= MARGIN_PX
            && gt[1] >= MARGIN_PX
            && gt[0] < W as f64 - MARGIN_PX
            && gt[1] < H as f64 - MARGIN_PX;
        if !inside {
            continue;
        }
        counted += 1;
        if t.is_tracked() {
            tracked += 1;
            let d = [f64::from(t.pos[0]) - gt[0], f64::from(t.pos[1]) - gt[1]];
            bias[0] += d[0];
            bias[1] += d[1];
            errs.push(d[0].hypot(d[1]));
        }
    }
    let (median, p95) = median_p95(&mut errs);
    Accuracy {
        median,
        p95,
        tracked: tracked as f64 / counted as f64,
        counted,
        bias: [bias[0] / tracked as f64, bias[1] / tracked as f64],
    }
}

/// (median, p95, tracked fraction, counted points) of tracking A → warp(A).
fn rigid_case(seed: u64, deg: f64, shift: [f64; 2], params: KltParams) -> (f64, f64, f64, usize) {
    let a = texture(W, H, seed);
    let warp = Warp::rigid(deg, shift, W as f64 / 2.0, H as f64 / 2.0);
    let b = warp_image(&a, W, H, &warp);
    let r = accuracy(&a, &b, &warp, params);
    (r.median, r.p95, r.tracked, r.counted)
}

#[test]
fn subpixel_rigid_warps_meet_the_issue_targets() {
    let cases = [
        (1u64, 1.0, [2.3, 1.7]),
        (2, -1.0, [-1.6, 2.9]),
        (3, 0.5, [4.4, -3.2]),
        (4, 0.75, [0.7, 0.4]),
    ];
    for (seed, deg, shift) in cases {
        let (med, p95, frac, n) = rigid_case(seed, deg, shift, KltParams::default());
        eprintln!("seed {seed} rot {deg}° shift {shift:?}: median {med:.4} px, p95 {p95:.4} px, tracked {:.2} % of {n}", frac * 100.0);
        assert!(med <= MEDIAN_MAX_PX, "median {med}");
        assert!(p95 <= P95_MAX_PX, "p95 {p95}");
        assert!(frac >= TRACKED_MIN, "tracked {frac}");
    }
}

/// The issue's warp and its mirror image on the peer script's texture (`benches/peers/
/// klt_opencv.py`), both frames rendered from the continuous noise, so that the ground truth is
/// exact. (The script used to resample A with OpenCV's `INTER_CUBIC`, whose kernel moves a ramp
/// by up to 0.047 px per axis: that bias, not the tracker, put its median at 0.06.)
#[test]
fn peer_texture_rigid_warps_meet_the_issue_targets() {
    for seed in 1..=4u64 {
        let noise = ValueNoise::new(W, H, seed);
        for (deg, shift) in [(1.0, [2.3, 1.7]), (-1.0, [-1.7, 2.3])] {
            let warp = Warp::rigid(deg, shift, W as f64 / 2.0, H as f64 / 2.0);
            let (a, b) = noise.render_pair(W, H, &warp);
            let r = accuracy(&a, &b, &warp, KltParams::default());
            eprintln!(
                "peer texture seed {seed} rot {deg}° shift {shift:?}: median {:.4} px, p95 {:.4} px, tracked {:.2} % of {}, bias {:.4?}",
                r.median, r.p95, r.tracked * 100.0, r.counted, r.bias
            );
            assert!(r.median <= MEDIAN_MAX_PX, "median {}", r.median);
            assert!(r.p95 <= P95_MAX_PX, "p95 {}", r.p95);
            assert!(r.tracked >= TRACKED_MIN, "tracked {}", r.tracked);
        }
    }
}

/// Without rotation the translation model is exact, so what is left is the tracker's own error
/// (bilinear interpolation, 8-bit frames): on the peer texture it has no systematic part
/// (fraction-dependent bias, as an interpolation kernel that does not reproduce ramps has).
#[test]
fn peer_texture_subpixel_shifts_are_unbiased() {
    for seed in 1..=4u64 {
        let noise = ValueNoise::new(W, H, seed);
        for shift in [[2.3, 1.7], [-0.25, 3.75], [1.5, -0.1]] {
            let warp = Warp::rigid(0.0, shift, W as f64 / 2.0, H as f64 / 2.0);
            let (a, b) = noise.render_pair(W, H, &warp);
            let r = accuracy(&a, &b, &warp, KltParams::default());
            eprintln!(
                "peer texture seed {seed} shift {shift:?}: median {:.4} px, p95 {:.4} px, tracked {:.2} % of {}, bias {:.4?}",
                r.median, r.p95, r.tracked * 100.0, r.counted, r.bias
            );
            assert!(r.median <= SHIFT_MEDIAN_MAX_PX, "median {}", r.median);
            assert!(r.p95 <= SHIFT_P95_MAX_PX, "p95 {}", r.p95);
            assert!(r.tracked >= TRACKED_MIN, "tracked {}", r.tracked);
            for b in r.bias {
                assert!(b.abs() <= SHIFT_BIAS_MAX_PX, "bias {:?}", r.bias);
            }
        }
    }
}

/// The warps of these tests resample with Catmull-Rom (`a = -0.5`), which reproduces a ramp at
/// every fraction, so their ground truth has no first-order bias; OpenCV's `a = -0.75` does not
/// (0.042 px at fraction 0.3, the x fraction of the issue's shift).
#[test]
fn catmull_rom_reproduces_ramps_opencv_cubic_does_not() {
    let ramp_at = |t: f64, a: f64| {
        (-1..=2i64)
            .map(|k| cubic_kernel(t - k as f64, a) * k as f64)
            .sum::<f64>()
    };
    for i in 0..=20 {
        let t = f64::from(i) / 20.0;
        assert!((ramp_at(t, -0.5) - t).abs() < 1e-12, "fraction {t}");
    }
    let bias = ramp_at(0.3, OPENCV_CUBIC_A) - 0.3;
    assert!(
        (bias - 0.042).abs() < 1e-9,
        "OpenCV cubic moves a ramp by {bias}"
    );
}

#[test]
fn integer_shifts_are_exact() {
    let a = to_u8(&texture(W, H, 7));
    for (sx, sy) in [(3isize, -2isize), (-7, 5), (0, 1), (12, 9)] {
        let mut b = vec![0u8; W * H];
        for y in 0..H as isize {
            for x in 0..W as isize {
                let (x0, y0) = (
                    (x - sx).clamp(0, W as isize - 1),
                    (y - sy).clamp(0, H as isize - 1),
                );
                b[(y * W as isize + x) as usize] = a[(y0 * W as isize + x0) as usize];
            }
        }
        let pts = detect(&a, 300);
        let tracks = track(&a, &b, &pts, KltParams::default());
        let mut n = 0;
        for (p, t) in pts.iter().zip(&tracks) {
            let gt = [f64::from(p[0]) + sx as f64, f64::from(p[1]) + sy as f64];
            let margin = 2.0 * MARGIN_PX + sx.abs().max(sy.abs()) as f64;
            if gt[0] < margin
                || gt[1] < margin
                || gt[0] > W as f64 - margin
                || gt[1] > H as f64 - margin
            {
                continue;
            }
            n += 1;
            assert_eq!(t.status, TrackStatus::Tracked, "{p:?}");
            let e = (f64::from(t.pos[0]) - gt[0])
                .abs()
                .max((f64::from(t.pos[1]) - gt[1]).abs());
            assert!(
                e <= INTEGER_SHIFT_TOL_PX,
                "shift ({sx},{sy}) point {p:?}: error {e}"
            );
        }
        assert!(n > 100);
    }
}

#[test]
fn forward_backward_check_keeps_good_tracks_and_rejects_occlusions() {
    let a = texture(W, H, 11);
    let warp = Warp::rigid(0.5, [1.3, -0.8], W as f64 / 2.0, H as f64 / 2.0);
    let mut b = warp_image(&a, W, H, &warp);
    // Paste unrelated texture over the right half of B: features there cannot be found.
    let other = texture(W, H, 99);
    for y in 0..H {
        for x in W / 2..W {
            b[y * W + x] = other[y * W + x];
        }
    }
    let (a8, b8) = (to_u8(&a), to_u8(&b));
    let pts = detect(&a8, 400);
    let params = KltParams {
        fb_max_px: Some(0.5),
        ..KltParams::default()
    };
    let tracks = track(&a8, &b8, &pts, params);
    let (mut left_ok, mut left, mut right_ok, mut right) = (0, 0, 0, 0);
    for (p, t) in pts.iter().zip(&tracks) {
        let gt = warp.apply([f64::from(p[0]), f64::from(p[1])]);
        if gt[0] < W as f64 / 2.0 - 2.0 * MARGIN_PX
            && gt[0] > MARGIN_PX
            && gt[1] > MARGIN_PX
            && gt[1] < H as f64 - MARGIN_PX
        {
            left += 1;
            left_ok += usize::from(t.is_tracked());
        } else if gt[0] > W as f64 / 2.0 + 2.0 * MARGIN_PX {
            right += 1;
            right_ok += usize::from(t.is_tracked());
        }
    }
    eprintln!("fb: left {left_ok}/{left} kept, right {right_ok}/{right} kept");
    assert!(left_ok as f64 >= 0.99 * left as f64);
    assert!((right_ok as f64) < 0.2 * right as f64);
}

/// A door seen at a steep angle squeezes by ~7 % per frame: translation-only windows err by
/// much more than affine ones there (issue 4); the affine tracker also recovers the squeeze.
#[test]
fn affine_windows_follow_a_squeezing_surface() {
    let a = texture(W, H, 13);
    let (cx, cy) = (W as f64 / 2.0, H as f64 / 2.0);
    // 7 % squeeze along x about the centre, a slight shear and a sub-pixel shift.
    let lin = [[0.93, 0.0], [0.02, 1.0]];
    let warp = Warp {
        a: lin,
        t: [
            cx - (lin[0][0] * cx + lin[0][1] * cy) + 1.3,
            cy - (lin[1][0] * cx + lin[1][1] * cy) + 0.6,
        ],
    };
    let b = warp_image(&a, W, H, &warp);
    let (a8, b8) = (to_u8(&a), to_u8(&b));
    let pts = detect(&a8, 400);
    let mut t = KltTracker::new(KltParams::default()).unwrap();
    t.push_frame(ImageView::new(W, H, W, &a8).unwrap()).unwrap();
    t.push_frame(ImageView::new(W, H, W, &b8).unwrap()).unwrap();
    let mut plain = vec![Track::default(); pts.len()];
    t.track(&pts, None, &mut plain).unwrap();
    let mut affine = vec![vision_core::klt::AffineTrack::default(); pts.len()];
    t.track_affine(&pts, None, &mut affine).unwrap();
    let (mut e_plain, mut e_affine, mut lin_err) = (Vec::new(), Vec::new(), 0.0f64);
    let (mut counted, mut tracked) = (0, 0);
    for ((p, tp), ta) in pts.iter().zip(&plain).zip(&affine) {
        let gt = warp.apply([f64::from(p[0]), f64::from(p[1])]);
        if gt[0] < 2.0 * MARGIN_PX
            || gt[1] < 2.0 * MARGIN_PX
            || gt[0] > W as f64 - 2.0 * MARGIN_PX
            || gt[1] > H as f64 - 2.0 * MARGIN_PX
        {
            continue;
        }
        counted += 1;
        let err = |q: [f32; 2]| {
            ((f64::from(q[0]) - gt[0]).powi(2) + (f64::from(q[1]) - gt[1]).powi(2)).sqrt()
        };
        if tp.is_tracked() {
            e_plain.push(err(tp.pos));
        }
        if ta.track.is_tracked() {
            tracked += 1;
            e_affine.push(err(ta.track.pos));
            for (row, truth) in ta.linear.iter().zip(&lin) {
                for (v, t) in row.iter().zip(truth) {
                    lin_err = lin_err.max((f64::from(*v) - t).abs());
                }
            }
        }
    }
    let (mp, pp) = median_p95(&mut e_plain);
    let (ma, pa) = median_p95(&mut e_affine);
    eprintln!("squeeze 7 %: translation median {mp:.4} p95 {pp:.4}; affine median {ma:.4} p95 {pa:.4}, tracked {tracked}/{counted}, max linear error {lin_err:.4}");
    assert!(ma <= MEDIAN_MAX_PX && pa <= P95_MAX_PX);
    assert!(
        pa < 0.5 * pp,
        "affine p95 {pa} not clearly better than translation {pp}"
    );
    assert!(tracked as f64 >= TRACKED_MIN * counted as f64);
    assert!(lin_err < 0.03, "linear part off by {lin_err}");
}
