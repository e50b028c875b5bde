//! Pyramidal Lucas–Kanade point tracking (OpenCV `calcOpticalFlowPyrLK` semantics).
//!
//! For each point of the previous frame the tracker finds the position in the next frame whose
//! `win_size × win_size` window matches best, coarse to fine over the pyramid levels, starting
//! from a per-point initial guess (the estimator's prediction) or from the point itself.
//!
//! The parameters mean what OpenCV's mean: Scharr gradients (`[-3 0 3; -10 0 10; -3 0 3]`) of
//! the interpolated template, the 2×2 normal equations in OpenCV's scale (`2⁻²⁰`, Scharr units)
//! with the minimum-eigenvalue test `λ_min / win² < min_eig_threshold`, the stopping rules (step
//! shorter than `epsilon_px`, oscillation), and the mean absolute residual (intensity units) as
//! the error score.
//!
//! The arithmetic is fixed point in 16-bit lanes, written so that the compiler vectorises it
//! without `unsafe` (checked on baseline x86-64, i.e. SSE2): bilinear interpolation with Q15
//! fractions and 6 fractional bits of intensity, each product the high half of an `i16`
//! product; residual × gradient sums as `i16` pairs into `i32` per row (which cannot overflow)
//! and `i64` per window. After the last level one more Gauss–Newton step is taken in `f32`
//! without rounding, which removes the dead zone of the 16-bit rounding: integer shifts come
//! out exact to ~1e-4 px.
//!
//! Unlike OpenCV the gradients are not computed over whole pyramid levels: they are taken from
//! the interpolated template window of each point (the same numbers up to rounding, because
//! bilinear interpolation commutes with convolution), so no per-level derivative image is needed.
//! Window rows are padded to a multiple of 8 pixels with zero gradients, so that the inner loops
//! have a compile-time length and vectorise without remainders; each source row is interpolated
//! along x once per window.
//!
//! [`track_points_affine`] refines a full affine warp per point (inverse compositional), for
//! surfaces whose image shrinks or shears between frames (a steeply viewed door turning).
//!
//! # Example
//! ```
//! use vision_core::image::ImageView;
//! use vision_core::klt::{KltParams, KltTracker, Track};
//! // A smooth blob pattern, shifted by (2, 1) pixels.
//! let (w, h) = (96, 80);
//! let f = |x: f32, y: f32| (128.0 + 60.0 * (x * 0.21).sin() * (y * 0.17).cos()) as u8;
//! let a: Vec<u8> = (0..w * h).map(|i| f((i % w) as f32, (i / w) as f32)).collect();
//! let b: Vec<u8> = (0..w * h).map(|i| f((i % w) as f32 - 2.0, (i / w) as f32 - 1.0)).collect();
//! let mut tracker = KltTracker::new(KltParams::default()).unwrap();
//! tracker.push_frame(ImageView::new(w, h, w, &a).unwrap()).unwrap();
//! tracker.push_frame(ImageView::new(w, h, w, &b).unwrap()).unwrap();
//! let mut out = [Track::default(); 1];
//! tracker.track(&[[40.0, 40.0]], None, &mut out).unwrap();
//! assert!(out[0].is_tracked());
//! assert!((out[0].pos[0] - 42.0).abs() < 0.01 && (out[0].pos[1] - 41.0).abs() < 0.01);
//! ```

use core::fmt;

use crate::math::{absf, sqrtf};
use crate::pyramid::{PaddedView, PyramidError};

#[cfg(feature = "alloc")]
use crate::image::ImageView;
#[cfg(feature = "alloc")]
use crate::pyramid::{Pyramid, MAX_LEVEL};

/// Fractional bits of interpolated intensities (OpenCV: 5). 6 is the most that keeps the
/// 16-bit interpolation of [`lerp_h`] and [`lerp_v`] in range.
const I_BITS: u32 = 6;
/// `2⁻²⁰`: scale of the normal equations (OpenCV's `FLT_SCALE`), which fixes what
/// `min_eig_threshold` means.
const FLT_SCALE: f32 = 1.0 / (1u32 << 20) as f32;
/// Template gradients are Scharr responses (intensity units) divided by this, so that the
/// per-row `i32` sums of residual × gradient cannot overflow (`2^14 · 2^11 · 32 < 2^31`).
const GRAD_DIV: i16 = 2;
/// Factor from our normal matrix to OpenCV's (Scharr units): `GRAD_DIV²`.
const NORMAL_TO_OPENCV: f32 = (GRAD_DIV * GRAD_DIV) as f32;
/// Factor from our right-hand side (`I_BITS` residuals × gradients) to OpenCV's (5-bit residuals
/// × Scharr): `2^5 · GRAD_DIV / 2^I_BITS`.
const RHS_TO_OPENCV: f32 = (32 * GRAD_DIV as i32) as f32 / (1u32 << I_BITS) as f32;
/// Largest supported window side.
pub const MAX_WIN: usize = 31;
/// Rows of the template are padded to a multiple of this many pixels.
const ROW_ALIGN: usize = 8;
/// Largest padded row.
const MAX_PW: usize = 32;
/// A step that undoes the previous one to within this (px, per axis) means oscillation: take half
/// of it and stop (as OpenCV).
const OSCILLATION_PX: f32 = 0.01;
/// Determinants below this are singular (OpenCV uses `FLT_EPSILON`).
const MIN_DET: f32 = f32::EPSILON;

/// Parameters of the tracker; the defaults are OpenCV's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KltParams {
    /// Side of the square window in pixels, `3..=MAX_WIN` (default 21).
    pub win_size: usize,
    /// Index of the coarsest pyramid level (default 3, i.e. four levels); clamped so that no
    /// level is smaller than the window.
    pub max_level: usize,
    /// Iterations per level at most (default 30).
    pub max_iter: u32,
    /// Stop iterating at a level when the update is shorter than this, px (default 0.01).
    pub epsilon_px: f32,
    /// A point is lost when the smallest eigenvalue of its normal matrix divided by the window
    /// area is below this (default 1e-4, OpenCV's `minEigThreshold`).
    pub min_eig_threshold: f32,
    /// Forward–backward check: when set, each tracked point is tracked back and lost if it does
    /// not land within this many pixels of where it started (default off).
    pub fb_max_px: Option<f32>,
}

impl Default for KltParams {
    fn default() -> Self {
        Self {
            win_size: 21,
            max_level: 3,
            max_iter: 30,
            epsilon_px: 0.01,
            min_eig_threshold: 1e-4,
            fb_max_px: None,
        }
    }
}

impl KltParams {
    /// Padded row length of the window.
    #[inline]
    fn padded_width(&self) -> usize {
        self.win_size.div_ceil(ROW_ALIGN) * ROW_ALIGN
    }

    /// Border a pyramid needs so that any point inside the image can be tracked.
    #[must_use]
    pub fn pyramid_border(&self) -> usize {
        self.padded_width() + 3
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`KltError::BadParams`] naming the first invalid field.
    pub fn validate(&self) -> Result<(), KltError> {
        if !(3..=MAX_WIN).contains(&self.win_size) {
            return Err(KltError::BadParams { field: "win_size" });
        }
        if !(self.epsilon_px.is_finite() && self.epsilon_px >= 0.0) {
            return Err(KltError::BadParams {
                field: "epsilon_px",
            });
        }
        if !(self.min_eig_threshold.is_finite() && self.min_eig_threshold >= 0.0) {
            return Err(KltError::BadParams {
                field: "min_eig_threshold",
            });
        }
        if let Some(fb) = self.fb_max_px {
            if !(fb.is_finite() && fb >= 0.0) {
                return Err(KltError::BadParams { field: "fb_max_px" });
            }
        }
        Ok(())
    }
}

/// Why tracking could not run at all (per-point failures are a [`TrackStatus`] instead).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum KltError {
    /// A parameter is out of range.
    BadParams {
        /// The field.
        field: &'static str,
    },
    /// Output, guess and point slices differ in length.
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Length of the other slice.
        other: usize,
    },
    /// The two pyramids have no level or differ in size.
    PyramidMismatch,
    /// `track` was called before two frames were pushed.
    NoPreviousFrame,
    /// The pyramid of a frame could not be built.
    Pyramid(PyramidError),
}

impl fmt::Display for KltError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams { field } => write!(f, "KLT parameter `{field}` is out of range"),
            Self::LengthMismatch { points, other } => write!(
                f,
                "KLT got {points} points but a slice of length {other} for guesses or output"
            ),
            Self::PyramidMismatch => write!(f, "KLT pyramids are empty or differ in size"),
            Self::NoPreviousFrame => write!(f, "KLT needs two frames before tracking"),
            Self::Pyramid(e) => write!(f, "KLT: {e}"),
        }
    }
}

impl core::error::Error for KltError {}

impl From<PyramidError> for KltError {
    fn from(e: PyramidError) -> Self {
        Self::Pyramid(e)
    }
}

/// Outcome of tracking one point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TrackStatus {
    /// Tracked.
    #[default]
    Tracked,
    /// The window left the image (or its padded border), or the result lies outside the image.
    OutOfImage,
    /// Too little texture: the normal matrix is (nearly) singular at full resolution.
    LowTexture,
    /// The point or its initial guess is not finite.
    NotFinite,
    /// The forward–backward check failed.
    ForwardBackward,
    /// The affine warp degenerated (its linear part shrank, grew or flipped beyond
    /// [`AFFINE_MAX_SCALE`]).
    Diverged,
}

/// One tracked point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    /// Position in the next frame (px). Finite even when lost (then the last estimate, or the
    /// starting point when that was not finite; `[0, 0]` when neither is).
    pub pos: [f32; 2],
    /// Whether and why not the point was tracked.
    pub status: TrackStatus,
    /// Mean absolute intensity difference over the window at the result (0–255; 0 when lost
    /// before it could be computed).
    pub error: f32,
}

impl Track {
    /// Whether the point was tracked.
    #[inline]
    #[must_use]
    pub fn is_tracked(&self) -> bool {
        self.status == TrackStatus::Tracked
    }
}

/// Per-point scratch: the interpolated template, its gradients and the padded patch.
struct Template {
    patch: [i16; (MAX_PW + 2) * (MAX_WIN + 2)],
    t: [i16; MAX_PW * MAX_WIN],
    gx: [i16; MAX_PW * MAX_WIN],
    gy: [i16; MAX_PW * MAX_WIN],
    /// Horizontal differences of the patch rows (Q3), the separable half of Scharr x.
    hdiff: [i16; MAX_PW * (MAX_WIN + 2)],
    /// Vertical differences of the patch columns (Q3), the separable half of Scharr y.
    vdiff: [i16; (MAX_PW + 2) * MAX_WIN],
    /// Residuals of the current iteration over the padded window.
    resid: [i16; MAX_PW * MAX_WIN],
    /// Scaled normal matrix `[A11, A12, A22]` of the last level prepared, when it passed the
    /// eigenvalue test.
    normal: Option<[f32; 3]>,
}

impl Template {
    fn new() -> Self {
        Self {
            patch: [0; (MAX_PW + 2) * (MAX_WIN + 2)],
            t: [0; MAX_PW * MAX_WIN],
            gx: [0; MAX_PW * MAX_WIN],
            gy: [0; MAX_PW * MAX_WIN],
            hdiff: [0; MAX_PW * (MAX_WIN + 2)],
            vdiff: [0; (MAX_PW + 2) * MAX_WIN],
            resid: [0; MAX_PW * MAX_WIN],
            normal: None,
        }
    }
}

/// Coordinates beyond this (px) are outside any image; clamping keeps integer maths in range.
const COORD_LIMIT: f32 = 1.0e9;

/// Integer corner and fractional part of a window's top-left corner `p - half`.
#[inline]
fn split(p: f32) -> (isize, f32) {
    let p = p.clamp(-COORD_LIMIT, COORD_LIMIT);
    // Truncation then a correction: `floor` without a libm call on baseline x86-64.
    let t = p as isize;
    let f = if (t as f32) > p { t - 1 } else { t };
    (f, p - f as f32)
}

/// A fraction in `[0, 1)` as Q15 (`0..=32767`).
#[inline]
fn frac_q15(a: f32) -> i16 {
    ((a * 32768.0 + 0.5) as i32).clamp(0, i32::from(i16::MAX)) as i16
}

/// `(a · b) >> 16`: the high half of a 16-bit product (one SIMD instruction per 8 lanes).
#[inline(always)]
fn mulhi(a: i16, b: i16) -> i16 {
    ((i32::from(a) * i32::from(b)) >> 16) as i16
}

// Bilinear interpolation in 16-bit lanes, in two halves: along x, `h = a0 + (a1 − a0)·fx`
// ([`lerp_h`]), then along y between two such rows ([`lerp_v`]); fractions are Q15 and results
// have `I_BITS` fractional bits. Each product is the high half of an `i16` product, so every
// step is one SSE2 instruction on 8 pixels. Rounding is toward −∞ by less than 2 LSB (2⁻⁵
// intensity); the final exact step of [`track_one`] removes its effect on the result.

/// The fractions as arrays, hidden from the optimiser: multiplied with a broadcast scalar LLVM
/// forgets that the factor fits 16 bits and emulates 32-bit products (SSE2 has none), while
/// elementwise products of two `i16` arrays become one `pmulhw` per 8 pixels.
#[inline(always)]
fn splats<const N: usize>(fx: i16, fy: i16) -> ([i16; N], [i16; N]) {
    core::hint::black_box(([fx; N], [fy; N]))
}

/// The horizontal half of the 16-bit bilinear interpolation.
#[inline(always)]
fn lerp_h(a0: u8, a1: u8, fx: i16) -> i16 {
    let (a0, a1) = (i16::from(a0), i16::from(a1));
    (a0 << I_BITS) + mulhi((a1 - a0) << (I_BITS + 1), fx)
}

/// The vertical half of the 16-bit bilinear interpolation.
#[inline(always)]
fn lerp_v(h0: i16, h1: i16, fy: i16) -> i16 {
    h0 + mulhi((h1 - h0) << 1, fy)
}

/// Interpolates `rows` rows of `PW + 2` pixels starting at `base` into `out` (`I_BITS` units).
#[inline(always)]
fn interpolate_patch<const PW: usize>(
    data: &[u8],
    base: usize,
    stride: usize,
    rows: usize,
    fx: i16,
    fy: i16,
    out: &mut [i16],
) {
    let n = PW + 2;
    let (fxs, fys) = splats::<{ MAX_PW + 2 }>(fx, fy);
    // Each source row is interpolated along x once and used for two output rows.
    let mut h0 = [0i16; MAX_PW + 2];
    let Some(row) = data.get(base..base + n + 1) else {
        return;
    };
    let (a0, a1) = (&row[..n], &row[1..n + 1]);
    for k in 0..n {
        h0[k] = lerp_h(a0[k], a1[k], fxs[k]);
    }
    for r in 0..rows {
        let o = base + (r + 1) * stride;
        let (Some(row1), Some(dst)) = (data.get(o..o + n + 1), out.get_mut(r * n..r * n + n))
        else {
            return;
        };
        let (b0, b1) = (&row1[..n], &row1[1..n + 1]);
        let mut h1 = [0i16; MAX_PW + 2];
        for k in 0..n {
            h1[k] = lerp_h(b0[k], b1[k], fxs[k]);
        }
        for k in 0..n {
            dst[k] = lerp_v(h0[k], h1[k], fys[k]);
        }
        h0 = h1;
    }
}

/// `(x + 4) >> 3`: a Q6 difference to Q3, rounded.
#[inline(always)]
fn q3(x: i16) -> i16 {
    (x + 4) >> 3
}

/// Template, Scharr gradients and the normal matrix `[A11, A12, A22]` (unscaled) from the patch.
///
/// Gradients are computed in 16-bit lanes and separably (a difference, then `[3 10 3]`):
/// differences of the `I_BITS` = 6 patch are rounded to 3 fractional bits, so that the Scharr
/// sum (≤ 16 · 255 · 8) fits `i16`, then divided by `2^(3 + log2 GRAD_DIV)` to units of
/// Scharr / [`GRAD_DIV`].
#[inline(always)]
fn template_from_patch<const PW: usize>(tpl: &mut Template, win: usize) -> [i64; 3] {
    let n = PW + 2;
    let shift = 3 + GRAD_DIV.trailing_zeros();
    let half = 1i16 << (shift - 1);
    // Horizontal differences of every patch row.
    for r in 0..win + 2 {
        let (Some(p), Some(h)) = (
            tpl.patch.get(r * n..r * n + n),
            tpl.hdiff.get_mut(r * PW..r * PW + PW),
        ) else {
            break;
        };
        let (pl, pr) = (&p[..PW], &p[2..PW + 2]);
        for k in 0..PW {
            h[k] = q3(pr[k] - pl[k]);
        }
    }
    // Vertical differences of every window row, in a pass of their own: read back right after
    // being written at a 2- or 4-byte offset, they would stall on store forwarding.
    for r in 0..win {
        let (Some(p0), Some(p2), Some(v)) = (
            tpl.patch.get(r * n..r * n + n),
            tpl.patch.get((r + 2) * n..(r + 2) * n + n),
            tpl.vdiff.get_mut(r * n..r * n + n),
        ) else {
            break;
        };
        for k in 0..n {
            v[k] = q3(p2[k] - p0[k]);
        }
    }
    for r in 0..win {
        let Some(p1) = tpl.patch.get((r + 1) * n..(r + 1) * n + n) else {
            break;
        };
        let (Some(h0), Some(h1), Some(h2)) = (
            tpl.hdiff.get(r * PW..r * PW + PW),
            tpl.hdiff.get((r + 1) * PW..(r + 1) * PW + PW),
            tpl.hdiff.get((r + 2) * PW..(r + 2) * PW + PW),
        ) else {
            break;
        };
        let (Some(t), Some(gx), Some(gy)) = (
            tpl.t.get_mut(r * PW..r * PW + PW),
            tpl.gx.get_mut(r * PW..r * PW + PW),
            tpl.gy.get_mut(r * PW..r * PW + PW),
        ) else {
            break;
        };
        let Some(vd) = tpl.vdiff.get(r * n..r * n + n) else {
            break;
        };
        let (v0, v1, v2) = (&vd[..PW], &vd[1..PW + 1], &vd[2..PW + 2]);
        let (h0, h1, h2) = (&h0[..PW], &h1[..PW], &h2[..PW]);
        let pc = &p1[1..PW + 1];
        for k in 0..PW {
            let sx = 3 * (h0[k] + h2[k]) + 10 * h1[k];
            let sy = 3 * (v0[k] + v2[k]) + 10 * v1[k];
            gx[k] = (sx + half) >> shift;
            gy[k] = (sy + half) >> shift;
            t[k] = pc[k];
        }
        // Columns past the window carry zero gradient, so they never contribute.
        gx[win.min(PW)..].fill(0);
        gy[win.min(PW)..].fill(0);
    }
    let n = win * PW;
    dot3_rows(&tpl.gx[..n], &tpl.gy[..n], PW)
}

/// `[Σ gx², Σ gx·gy, Σ gy²]` by rows of `pw` (out of line for the reason given at [`dot2_rows`]).
#[inline(never)]
fn dot3_rows(gx: &[i16], gy: &[i16], pw: usize) -> [i64; 3] {
    let (mut a11, mut a12, mut a22) = (0i64, 0i64, 0i64);
    let n = gx.len().min(gy.len());
    let mut start = 0;
    while start + pw <= n {
        let (gx, gy) = (&gx[start..start + pw], &gy[start..start + pw]);
        start += pw;
        let (mut s11, mut s12, mut s22) = (0i32, 0i32, 0i32);
        for k in 0..pw {
            let (x, y) = (i32::from(gx[k]), i32::from(gy[k]));
            s11 += x * x;
            s12 += x * y;
            s22 += y * y;
        }
        a11 += i64::from(s11);
        a12 += i64::from(s12);
        a22 += i64::from(s22);
    }
    [a11, a12, a22]
}

/// `[Σ d·gx, Σ d·gy]` over the window, rows of `pw` elements summed in `i32` (which cannot
/// overflow within a row) and added in `i64`.
///
/// Kept out of line with a run-time row length: inlined with a constant length, LLVM unrolls the
/// loops fully and then fails to vectorise them (scalar multiplies); as loops they become SSE2's
/// `pmaddwd` (8 products of `i16` pairs added pairwise into 4 `i32`).
#[inline(never)]
fn dot2_rows(d: &[i16], gx: &[i16], gy: &[i16], pw: usize) -> [i64; 2] {
    let (mut bx, mut by) = (0i64, 0i64);
    let n = d.len().min(gx.len()).min(gy.len());
    let mut start = 0;
    // Row by row without `chunks_exact`, whose length division costs more than a short row.
    while start + pw <= n {
        let (d, gx, gy) = (
            &d[start..start + pw],
            &gx[start..start + pw],
            &gy[start..start + pw],
        );
        start += pw;
        let (mut sx, mut sy) = (0i32, 0i32);
        for k in 0..pw {
            sx += i32::from(d[k]) * i32::from(gx[k]);
            sy += i32::from(d[k]) * i32::from(gy[k]);
        }
        bx += i64::from(sx);
        by += i64::from(sy);
    }
    [bx, by]
}

/// `Σ (J(x + d) − T) ∇T` over the window: the right-hand side of one Gauss–Newton step.
#[inline(always)]
fn residual_dot<const PW: usize>(
    data: &[u8],
    base: usize,
    stride: usize,
    tpl: &mut Template,
    win: usize,
    fx: i16,
    fy: i16,
) -> [i64; 2] {
    let (fxs, fys) = splats::<MAX_PW>(fx, fy);
    // Each source row is interpolated along x once and used for two window rows.
    let mut h0 = [0i16; PW];
    let Some(row) = data.get(base..base + PW + 1) else {
        return [0; 2];
    };
    let (a0, a1) = (&row[..PW], &row[1..PW + 1]);
    for k in 0..PW {
        h0[k] = lerp_h(a0[k], a1[k], fxs[k]);
    }
    let mut rows = 0;
    for r in 0..win {
        let o = base + (r + 1) * stride;
        let (Some(row1), Some(t), Some(d)) = (
            data.get(o..o + PW + 1),
            tpl.t.get(r * PW..r * PW + PW),
            tpl.resid.get_mut(r * PW..r * PW + PW),
        ) else {
            break;
        };
        let (b0, b1) = (&row1[..PW], &row1[1..PW + 1]);
        let mut h1 = [0i16; PW];
        for k in 0..PW {
            h1[k] = lerp_h(b0[k], b1[k], fxs[k]);
        }
        for k in 0..PW {
            // Both terms lie in −1..=255·2^I_BITS, so the difference fits i16.
            d[k] = lerp_v(h0[k], h1[k], fys[k]) - t[k];
        }
        h0 = h1;
        rows = r + 1;
    }
    let n = rows * PW;
    dot2_rows(&tpl.resid[..n], &tpl.gx[..n], &tpl.gy[..n], PW)
}

/// [`residual_dot`] in `f32` without rounding the interpolated intensities, in the same units
/// (`I_BITS` residuals × gradients), plus the sum of absolute residuals over the unpadded window
/// (intensity units). Used once per point for the final step, where the 16-bit rounding would
/// leave a dead zone of about `2^-I_BITS / |∇I|` px.
///
/// Sums are kept per column (lanes) and added at the end, so that the loops vectorise without
/// reassociating a floating-point reduction.
#[inline(always)]
fn residual_dot_exact<const PW: usize>(
    data: &[u8],
    base: usize,
    stride: usize,
    tpl: &Template,
    win: usize,
    ax: f32,
    ay: f32,
) -> [f32; 3] {
    let t_scale = 1.0 / (1u32 << I_BITS) as f32;
    let mut inside = [0.0f32; PW];
    for (k, m) in inside.iter_mut().enumerate() {
        *m = if k < win { 1.0 } else { 0.0 };
    }
    let lerp_row = |row: &[u8], out: &mut [f32; PW]| {
        let (a0, a1) = (&row[..PW], &row[1..PW + 1]);
        for k in 0..PW {
            let (p0, p1) = (f32::from(a0[k]), f32::from(a1[k]));
            out[k] = p0 + (p1 - p0) * ax;
        }
    };
    let (mut sx, mut sy, mut sa) = ([0.0f32; PW], [0.0f32; PW], [0.0f32; PW]);
    let mut h0 = [0.0f32; PW];
    let Some(row) = data.get(base..base + PW + 1) else {
        return [0.0; 3];
    };
    lerp_row(row, &mut h0);
    for r in 0..win {
        let o = base + (r + 1) * stride;
        let (Some(row1), Some(t), Some(gx), Some(gy)) = (
            data.get(o..o + PW + 1),
            tpl.t.get(r * PW..r * PW + PW),
            tpl.gx.get(r * PW..r * PW + PW),
            tpl.gy.get(r * PW..r * PW + PW),
        ) else {
            break;
        };
        let mut h1 = [0.0f32; PW];
        lerp_row(row1, &mut h1);
        for k in 0..PW {
            let v = h0[k] + (h1[k] - h0[k]) * ay;
            let d = v - f32::from(t[k]) * t_scale;
            sx[k] += d * f32::from(gx[k]);
            sy[k] += d * f32::from(gy[k]);
            sa[k] += absf(d) * inside[k];
        }
        h0 = h1;
    }
    let q = (1u32 << I_BITS) as f32;
    [
        sx.iter().sum::<f32>() * q,
        sy.iter().sum::<f32>() * q,
        sa.iter().sum::<f32>(),
    ]
}

/// Base index of the window whose top-left pixel is `(x, y)` when the `cols × rows` block
/// starting there lies inside the padded level.
#[inline]
fn block_base(
    level: &PaddedView<'_>,
    x: isize,
    y: isize,
    cols: usize,
    rows: usize,
) -> Option<usize> {
    let base = level.index(x, y)?;
    level.index(x + cols as isize - 1, y + rows as isize - 1)?;
    Some(base)
}

/// What a level's refinement ended with.
enum LevelOutcome {
    Done,
    Lost(TrackStatus),
}

fn prepare_template(
    tpl: &mut Template,
    level: &PaddedView<'_>,
    corner: [f32; 2],
    win: usize,
    pw: usize,
) -> Option<[i64; 3]> {
    let (ix, ax) = split(corner[0]);
    let (iy, ay) = split(corner[1]);
    // Patch of (pw + 2) × (win + 2) pixels from (ix - 1, iy - 1), plus one for bilinear.
    let base = block_base(level, ix - 1, iy - 1, pw + 3, win + 3)?;
    let (fx, fy) = (frac_q15(ax), frac_q15(ay));
    let data = level.data();
    let stride = level.stride();
    let rows = win + 2;
    Some(match pw {
        8 => {
            interpolate_patch::<8>(data, base, stride, rows, fx, fy, &mut tpl.patch);
            template_from_patch::<8>(tpl, win)
        }
        16 => {
            interpolate_patch::<16>(data, base, stride, rows, fx, fy, &mut tpl.patch);
            template_from_patch::<16>(tpl, win)
        }
        24 => {
            interpolate_patch::<24>(data, base, stride, rows, fx, fy, &mut tpl.patch);
            template_from_patch::<24>(tpl, win)
        }
        _ => {
            interpolate_patch::<32>(data, base, stride, rows, fx, fy, &mut tpl.patch);
            template_from_patch::<32>(tpl, win)
        }
    })
}

#[inline]
fn residual_at(
    tpl: &mut Template,
    level: &PaddedView<'_>,
    corner: [f32; 2],
    win: usize,
    pw: usize,
) -> Option<[i64; 2]> {
    let (ix, ax) = split(corner[0]);
    let (iy, ay) = split(corner[1]);
    let base = block_base(level, ix, iy, pw + 1, win + 1)?;
    let (fx, fy) = (frac_q15(ax), frac_q15(ay));
    let (data, stride) = (level.data(), level.stride());
    Some(match pw {
        8 => residual_dot::<8>(data, base, stride, tpl, win, fx, fy),
        16 => residual_dot::<16>(data, base, stride, tpl, win, fx, fy),
        24 => residual_dot::<24>(data, base, stride, tpl, win, fx, fy),
        _ => residual_dot::<32>(data, base, stride, tpl, win, fx, fy),
    })
}

/// Refines `next_pt` (level coordinates) at one level.
#[allow(clippy::too_many_arguments)]
fn refine_level(
    tpl: &mut Template,
    prev: &PaddedView<'_>,
    next: &PaddedView<'_>,
    params: &KltParams,
    prev_pt: [f32; 2],
    next_pt: &mut [f32; 2],
    is_finest: bool,
) -> LevelOutcome {
    let win = params.win_size;
    let pw = params.padded_width();
    let half = (win as f32 - 1.0) * 0.5;
    tpl.normal = None;
    let Some([a11, a12, a22]) =
        prepare_template(tpl, prev, [prev_pt[0] - half, prev_pt[1] - half], win, pw)
    else {
        return if is_finest {
            LevelOutcome::Lost(TrackStatus::OutOfImage)
        } else {
            LevelOutcome::Done
        };
    };
    let scale = FLT_SCALE * NORMAL_TO_OPENCV;
    let (a11, a12, a22) = (a11 as f32 * scale, a12 as f32 * scale, a22 as f32 * scale);
    let det = a11 * a22 - a12 * a12;
    let min_eig = (a22 + a11 - sqrtf((a11 - a22) * (a11 - a22) + 4.0 * a12 * a12))
        / (2.0 * (win * win) as f32);
    if !(min_eig >= params.min_eig_threshold && det >= MIN_DET) {
        return if is_finest {
            LevelOutcome::Lost(TrackStatus::LowTexture)
        } else {
            LevelOutcome::Done
        };
    }
    tpl.normal = Some([a11, a12, a22]);
    let inv_det = 1.0 / det;
    let eps2 = params.epsilon_px * params.epsilon_px;
    let mut prev_delta = [0.0f32; 2];
    for j in 0..params.max_iter {
        let Some([bx, by]) =
            residual_at(tpl, next, [next_pt[0] - half, next_pt[1] - half], win, pw)
        else {
            return if is_finest {
                LevelOutcome::Lost(TrackStatus::OutOfImage)
            } else {
                LevelOutcome::Done
            };
        };
        let (b1, b2) = (
            bx as f32 * (FLT_SCALE * RHS_TO_OPENCV),
            by as f32 * (FLT_SCALE * RHS_TO_OPENCV),
        );
        let delta = [
            (a12 * b2 - a22 * b1) * inv_det,
            (a12 * b1 - a11 * b2) * inv_det,
        ];
        next_pt[0] += delta[0];
        next_pt[1] += delta[1];
        if delta[0] * delta[0] + delta[1] * delta[1] <= eps2 {
            break;
        }
        if j > 0
            && absf(delta[0] + prev_delta[0]) < OSCILLATION_PX
            && absf(delta[1] + prev_delta[1]) < OSCILLATION_PX
        {
            next_pt[0] -= delta[0] * 0.5;
            next_pt[1] -= delta[1] * 0.5;
            break;
        }
        prev_delta = delta;
    }
    LevelOutcome::Done
}

#[inline]
fn finite2(p: [f32; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Tracks one point from `prev` to `next` (full-resolution coordinates).
fn track_one(
    tpl: &mut Template,
    prev: &[PaddedView<'_>],
    next: &[PaddedView<'_>],
    params: &KltParams,
    p0: [f32; 2],
    guess: [f32; 2],
) -> Track {
    let lost = |pos: [f32; 2], status| Track {
        pos: if finite2(pos) { pos } else { [0.0; 2] },
        status,
        error: 0.0,
    };
    if !finite2(p0) || !finite2(guess) {
        return lost(
            if finite2(guess) { guess } else { p0 },
            TrackStatus::NotFinite,
        );
    }
    let levels = prev.len().min(next.len());
    if levels == 0 {
        return lost(guess, TrackStatus::OutOfImage);
    }
    let top = levels - 1;
    let top_scale = 1.0 / (1u32 << top) as f32;
    let mut next_pt = [guess[0] * top_scale, guess[1] * top_scale];
    for level in (0..levels).rev() {
        let scale = 1.0 / (1u32 << level) as f32;
        let prev_pt = [p0[0] * scale, p0[1] * scale];
        if level != top {
            next_pt = [next_pt[0] * 2.0, next_pt[1] * 2.0];
        }
        if let LevelOutcome::Lost(status) = refine_level(
            tpl,
            &prev[level],
            &next[level],
            params,
            prev_pt,
            &mut next_pt,
            level == 0,
        ) {
            let full = [next_pt[0] * scale, next_pt[1] * scale];
            return lost(full, status);
        }
        if !finite2(next_pt) {
            return lost(guess, TrackStatus::NotFinite);
        }
    }
    let finest = &next[0];
    let (img_w, img_h) = (finest.width() as f32, finest.height() as f32);
    // One more Gauss–Newton step at full resolution, with the error score taken on the way.
    // The step-length stopping rule leaves up to about c/(1 - c)·ε of error (c ≈ 0.1 is the
    // contraction of bilinear LK); this step removes most of it, for the price of one iteration.
    let win = params.win_size;
    let pw = params.padded_width();
    let half = (win as f32 - 1.0) * 0.5;
    let (ix, ax) = split(next_pt[0] - half);
    let (iy, ay) = split(next_pt[1] - half);
    let Some(base) = block_base(finest, ix, iy, pw + 1, win + 1) else {
        return lost(next_pt, TrackStatus::OutOfImage);
    };
    let (data, stride) = (finest.data(), finest.stride());
    let [bx, by, l1] = match pw {
        8 => residual_dot_exact::<8>(data, base, stride, tpl, win, ax, ay),
        16 => residual_dot_exact::<16>(data, base, stride, tpl, win, ax, ay),
        24 => residual_dot_exact::<24>(data, base, stride, tpl, win, ax, ay),
        _ => residual_dot_exact::<32>(data, base, stride, tpl, win, ax, ay),
    };
    let error = l1 / (win * win) as f32;
    if let Some([a11, a12, a22]) = tpl.normal {
        let det = a11 * a22 - a12 * a12;
        let (b1, b2) = (
            bx * (FLT_SCALE * RHS_TO_OPENCV),
            by * (FLT_SCALE * RHS_TO_OPENCV),
        );
        let delta = [(a12 * b2 - a22 * b1) / det, (a12 * b1 - a11 * b2) / det];
        if finite2(delta) {
            next_pt[0] += delta[0];
            next_pt[1] += delta[1];
        }
    }
    if !(next_pt[0] >= 0.0 && next_pt[1] >= 0.0 && next_pt[0] < img_w && next_pt[1] < img_h) {
        return lost(next_pt, TrackStatus::OutOfImage);
    }
    Track {
        pos: next_pt,
        status: TrackStatus::Tracked,
        error,
    }
}

fn check_levels(prev: &[PaddedView<'_>], next: &[PaddedView<'_>]) -> Result<(), KltError> {
    match (prev.first(), next.first()) {
        (Some(a), Some(b)) if a.width() == b.width() && a.height() == b.height() => Ok(()),
        _ => Err(KltError::PyramidMismatch),
    }
}

/// Tracks `points` of the frame whose pyramid is `prev` into the frame whose pyramid is `next`.
///
/// `guesses[i]`, when given, is where point `i` is expected in the next frame (full resolution);
/// otherwise the search starts at the point itself. At most `params.max_level + 1` levels of the
/// pyramids are used. Writes one [`Track`] per point into `out`; allocates nothing.
///
/// # Errors
/// [`KltError::BadParams`], [`KltError::LengthMismatch`], [`KltError::PyramidMismatch`].
pub fn track_points(
    prev: &[PaddedView<'_>],
    next: &[PaddedView<'_>],
    params: &KltParams,
    points: &[[f32; 2]],
    guesses: Option<&[[f32; 2]]>,
    out: &mut [Track],
) -> Result<(), KltError> {
    params.validate()?;
    check_lengths(points.len(), guesses.map(<[_]>::len), out.len())?;
    check_levels(prev, next)?;
    let levels = prev.len().min(next.len()).min(params.max_level + 1);
    let (prev, next) = (&prev[..levels], &next[..levels]);
    let mut tpl = Template::new();
    for (i, (&p0, o)) in points.iter().zip(out.iter_mut()).enumerate() {
        let guess = guesses.and_then(|g| g.get(i).copied()).unwrap_or(p0);
        let mut t = track_one(&mut tpl, prev, next, params, p0, guess);
        if let (Some(fb), true) = (params.fb_max_px, t.is_tracked()) {
            let back = track_one(&mut tpl, next, prev, params, t.pos, p0);
            let (dx, dy) = (back.pos[0] - p0[0], back.pos[1] - p0[1]);
            let d2 = dx * dx + dy * dy;
            if !back.is_tracked() || d2.is_nan() || d2 > fb * fb {
                t.status = TrackStatus::ForwardBackward;
            }
        }
        *o = t;
    }
    Ok(())
}

/// Largest change of scale (either way) the affine tracker accepts between two frames; beyond it
/// the warp has degenerated.
pub const AFFINE_MAX_SCALE: f32 = 2.0;
/// The affine update stops when the linear part changes by less than this (per entry) and the
/// translation by less than `epsilon_px`.
const AFFINE_EPS_LINEAR: f32 = 1e-4;

/// Linear part of a local warp `x_next = pos + A (x_prev − p)`, row-major `[[a11, a12], [a21, a22]]`.
pub type Linear2 = [[f32; 2]; 2];

/// The identity linear part.
pub const IDENTITY2: Linear2 = [[1.0, 0.0], [0.0, 1.0]];

/// A point tracked with an affine window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffineTrack {
    /// Position and score, as for [`track_points`].
    pub track: Track,
    /// Linear part of the window's warp from the previous to the next frame.
    pub linear: Linear2,
}

impl Default for AffineTrack {
    fn default() -> Self {
        Self {
            track: Track::default(),
            linear: IDENTITY2,
        }
    }
}

/// Solves the symmetric positive definite `h x = b` (6×6) by Cholesky; `None` when not PD.
// Index loops: the textbook form of the factorisation reads better than iterator chains.
#[allow(clippy::needless_range_loop)]
fn solve6(h: &[[f32; 6]; 6], b: &[f32; 6]) -> Option<[f32; 6]> {
    let mut l = [[0.0f32; 6]; 6];
    for i in 0..6 {
        for j in 0..=i {
            let mut sum = h[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if sum.is_nan() || sum <= 0.0 {
                    return None;
                }
                l[i][i] = sqrtf(sum);
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    let mut y = [0.0f32; 6];
    for i in 0..6 {
        let mut sum = b[i];
        for k in 0..i {
            sum -= l[i][k] * y[k];
        }
        y[i] = sum / l[i][i];
    }
    let mut x = [0.0f32; 6];
    for i in (0..6).rev() {
        let mut sum = y[i];
        for k in i + 1..6 {
            sum -= l[k][i] * x[k];
        }
        x[i] = sum / l[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Bilinear sample (intensity units) of a padded level at `(x, y)`, `None` outside.
#[inline]
fn sample(level: &PaddedView<'_>, x: f32, y: f32) -> Option<f32> {
    let (ix, ax) = split(x);
    let (iy, ay) = split(y);
    let i = block_base(level, ix, iy, 2, 2)?;
    let d = level.data();
    let s = level.stride();
    let (p00, p01, p10, p11) = (
        f32::from(*d.get(i)?),
        f32::from(*d.get(i + 1)?),
        f32::from(*d.get(i + s)?),
        f32::from(*d.get(i + s + 1)?),
    );
    let top = p00 + (p01 - p00) * ax;
    let bottom = p10 + (p11 - p10) * ax;
    Some(top + (bottom - top) * ay)
}

/// Most iterations of the affine refinement (fewer when `max_iter` is smaller).
const AFFINE_MAX_ITER: u32 = 8;

/// Per-pixel buffers of [`refine_affine`], reused for every point of a call.
struct AffineScratch {
    sd: [[f32; 6]; MAX_WIN * MAX_WIN],
    t: [f32; MAX_WIN * MAX_WIN],
}

impl AffineScratch {
    fn new() -> Self {
        Self {
            sd: [[0.0; 6]; MAX_WIN * MAX_WIN],
            t: [0.0; MAX_WIN * MAX_WIN],
        }
    }
}

// Index loops over the 6×6 matrix read like the maths.
#[allow(clippy::needless_range_loop)]
/// Inverse-compositional affine refinement at full resolution, from the translation-only result.
///
/// Warp `W(u) = c + A u` of window offsets `u` (relative to the previous point); steepest-descent
/// images `[gx·ux, gx·uy, gy·ux, gy·uy, gx, gy]` of the template, a 6×6 Gauss–Newton matrix
/// formed once, and the update `W ← W ∘ ΔW⁻¹`.
fn refine_affine(
    tpl: &Template,
    scratch: &mut AffineScratch,
    next: &PaddedView<'_>,
    params: &KltParams,
    c: &mut [f32; 2],
    a: &mut Linear2,
) -> Result<f32, TrackStatus> {
    let win = params.win_size;
    let pw = params.padded_width();
    let half = (win as f32 - 1.0) * 0.5;
    // Template and gradients in intensity units.
    let t_scale = 1.0 / (1u32 << I_BITS) as f32;
    let g_scale = f32::from(GRAD_DIV) / 32.0;
    let mut h = [[0.0f32; 6]; 6];
    // Steepest-descent images and template values, formed once for all iterations.
    let (sds, ts) = (&mut scratch.sd, &mut scratch.t);
    if win > MAX_WIN {
        return Err(TrackStatus::LowTexture);
    }
    for r in 0..win {
        for k in 0..win {
            let i = r * pw + k;
            let (gx, gy) = (
                f32::from(tpl.gx[i]) * g_scale,
                f32::from(tpl.gy[i]) * g_scale,
            );
            let (ux, uy) = (k as f32 - half, r as f32 - half);
            let sd = [gx * ux, gx * uy, gy * ux, gy * uy, gx, gy];
            sds[r * win + k] = sd;
            ts[r * win + k] = f32::from(tpl.t[i]) * t_scale;
            for (p, hp) in h.iter_mut().enumerate() {
                for (q, hpq) in hp.iter_mut().enumerate().take(p + 1) {
                    *hpq += sd[p] * sd[q];
                }
            }
        }
    }
    for p in 0..6 {
        for q in p + 1..6 {
            let lower = h[q][p];
            h[p][q] = lower;
        }
    }
    let eps2 = params.epsilon_px * params.epsilon_px;
    let mut error = 0.0;
    // It starts from the translation result, so a few Gauss–Newton steps are enough.
    for _ in 0..params.max_iter.clamp(1, AFFINE_MAX_ITER) {
        let mut b = [0.0f32; 6];
        let mut l1 = 0.0f32;
        for r in 0..win {
            let uy = r as f32 - half;
            for k in 0..win {
                let ux = k as f32 - half;
                let x = c[0] + a[0][0] * ux + a[0][1] * uy;
                let y = c[1] + a[1][0] * ux + a[1][1] * uy;
                let Some(j) = sample(next, x, y) else {
                    return Err(TrackStatus::OutOfImage);
                };
                let e = j - ts[r * win + k];
                for (bp, sp) in b.iter_mut().zip(sds[r * win + k]) {
                    *bp += sp * e;
                }
                l1 += absf(e);
            }
        }
        error = l1 / (win * win) as f32;
        let Some(d) = solve6(&h, &b) else {
            return Err(TrackStatus::LowTexture);
        };
        // ΔW(u) = Δt + (I + ΔA) u; W ← W ∘ ΔW⁻¹: A ← A (I + ΔA)⁻¹, c ← c − A Δt.
        let m = [[1.0 + d[0], d[1]], [d[2], 1.0 + d[3]]];
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if det.is_nan() || absf(det) <= f32::EPSILON {
            return Err(TrackStatus::Diverged);
        }
        let inv = [
            [m[1][1] / det, -m[0][1] / det],
            [-m[1][0] / det, m[0][0] / det],
        ];
        let na = [
            [
                a[0][0] * inv[0][0] + a[0][1] * inv[1][0],
                a[0][0] * inv[0][1] + a[0][1] * inv[1][1],
            ],
            [
                a[1][0] * inv[0][0] + a[1][1] * inv[1][0],
                a[1][0] * inv[0][1] + a[1][1] * inv[1][1],
            ],
        ];
        let dc = [
            na[0][0] * d[4] + na[0][1] * d[5],
            na[1][0] * d[4] + na[1][1] * d[5],
        ];
        *a = na;
        c[0] -= dc[0];
        c[1] -= dc[1];
        let det_a = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let sane = det_a > 1.0 / (AFFINE_MAX_SCALE * AFFINE_MAX_SCALE)
            && det_a < AFFINE_MAX_SCALE * AFFINE_MAX_SCALE
            && finite2(*c);
        if !sane {
            return Err(TrackStatus::Diverged);
        }
        let small_linear = d[..4].iter().all(|v| absf(*v) < AFFINE_EPS_LINEAR);
        if dc[0] * dc[0] + dc[1] * dc[1] <= eps2 && small_linear {
            break;
        }
    }
    Ok(error)
}

/// A rigid motion `p_next = rotation · p_prev + translation` (camera frames, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidMotion {
    /// Row-major rotation matrix.
    pub rotation: [[f64; 3]; 3],
    /// Translation (m).
    pub translation: [f64; 3],
}

/// Smallest `|n·X|` (m) for which a surface plane is not taken to pass through the camera centre.
const MIN_PLANE_DISTANCE_M: f64 = 1e-6;

/// The guess for [`track_points_affine`] of a point on a locally planar surface that moves
/// rigidly: where pixel `pixel` (seen at depth `depth_m` on a surface with normal `normal`, both
/// in the previous camera frame) goes, and the linear part of the image warp there.
///
/// The surface's plane `n·X = n·X₀` maps between the frames by the homography
/// `H = K (R + t nᵀ / (n·X₀)) K⁻¹`; the linear part is its Jacobian at the pixel. This is how
/// the estimator turns a body's predicted 3-D motion into the squeeze of a steeply viewed door.
/// `None` when the depth is not positive, the plane passes through the camera centre, or the
/// point ends behind the camera.
#[must_use]
pub fn affine_guess_from_motion(
    camera: &crate::camera::Pinhole,
    pixel: [f64; 2],
    depth_m: f64,
    normal: [f64; 3],
    motion: &RigidMotion,
) -> Option<([f32; 2], Linear2)> {
    let [fx, fy, cx, cy] = camera.intrinsics();
    let x0 = camera.unproject(pixel[0], pixel[1], depth_m).ok()?;
    let d = normal[0] * x0[0] + normal[1] * x0[1] + normal[2] * x0[2];
    if d.is_nan() || d.abs() <= MIN_PLANE_DISTANCE_M {
        return None;
    }
    // M = R + t nᵀ / d maps points of the plane; H = K M K⁻¹.
    let (r, t) = (motion.rotation, motion.translation);
    let mut m = [[0.0f64; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = r[i][j] + t[i] * normal[j] / d;
        }
    }
    let k = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]];
    let k_inv = [
        [1.0 / fx, 0.0, -cx / fx],
        [0.0, 1.0 / fy, -cy / fy],
        [0.0, 0.0, 1.0],
    ];
    let mul = |a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]| {
        let mut c = [[0.0f64; 3]; 3];
        for (i, row) in c.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|l| a[i][l] * b[l][j]).sum();
            }
        }
        c
    };
    let h = mul(&mul(&k, &m), &k_inv);
    let xh = [pixel[0], pixel[1], 1.0];
    let y: [f64; 3] = core::array::from_fn(|i| (0..3).map(|j| h[i][j] * xh[j]).sum());
    if y[2].is_nan() || y[2] <= 0.0 {
        return None;
    }
    let f = [y[0] / y[2], y[1] / y[2]];
    let lin: Linear2 = core::array::from_fn(|i| {
        core::array::from_fn(|j| ((h[i][j] - f[i] * h[2][j]) / y[2]) as f32)
    });
    let pos = [f[0] as f32, f[1] as f32];
    (finite2(pos) && lin.iter().flatten().all(|v| v.is_finite())).then_some((pos, lin))
}

/// Tracks `points` like [`track_points`], then refines an affine window per point at full
/// resolution (inverse compositional), for surfaces whose image shrinks, grows or shears
/// between frames — a steeply viewed door squeezes ~7 % per frame, and a translation-only window
/// then errs by pixels. `guesses[i]`, when given, is the predicted position and linear part of
/// point `i` (e.g. from the body's 3-D motion); coarse levels use translation only. Costs about
/// five times [`track_points`] per point (the window is resampled per pixel in `f32`); allocates nothing.
///
/// # Errors
/// As [`track_points`].
pub fn track_points_affine(
    prev: &[PaddedView<'_>],
    next: &[PaddedView<'_>],
    params: &KltParams,
    points: &[[f32; 2]],
    guesses: Option<&[([f32; 2], Linear2)]>,
    out: &mut [AffineTrack],
) -> Result<(), KltError> {
    params.validate()?;
    check_lengths(points.len(), guesses.map(<[_]>::len), out.len())?;
    check_levels(prev, next)?;
    let levels = prev.len().min(next.len()).min(params.max_level + 1);
    let (prev, next) = (&prev[..levels], &next[..levels]);
    let mut tpl = Template::new();
    let mut scratch = AffineScratch::new();
    for (i, (&p0, o)) in points.iter().zip(out.iter_mut()).enumerate() {
        let (guess, linear) = guesses
            .and_then(|g| g.get(i).copied())
            .unwrap_or((p0, IDENTITY2));
        let mut a = linear;
        if !a.iter().flatten().all(|v| v.is_finite()) {
            *o = AffineTrack {
                track: Track {
                    pos: if finite2(p0) { p0 } else { [0.0; 2] },
                    status: TrackStatus::NotFinite,
                    error: 0.0,
                },
                linear: IDENTITY2,
            };
            continue;
        }
        let mut t = track_one(&mut tpl, prev, next, params, p0, guess);
        if t.is_tracked() {
            // `tpl` holds the full-resolution template of `p0` after `track_one`.
            let mut c = t.pos;
            match refine_affine(&tpl, &mut scratch, &next[0], params, &mut c, &mut a) {
                Ok(error) => {
                    let (w, h) = (next[0].width() as f32, next[0].height() as f32);
                    if c[0] >= 0.0 && c[1] >= 0.0 && c[0] < w && c[1] < h {
                        t.pos = c;
                        t.error = error;
                    } else {
                        t.status = TrackStatus::OutOfImage;
                    }
                }
                Err(status) => t.status = status,
            }
        }
        *o = AffineTrack {
            track: t,
            linear: if a.iter().flatten().all(|v| v.is_finite()) {
                a
            } else {
                IDENTITY2
            },
        };
    }
    Ok(())
}

fn check_lengths(points: usize, guesses: Option<usize>, out: usize) -> Result<(), KltError> {
    if out != points {
        return Err(KltError::LengthMismatch { points, other: out });
    }
    if let Some(g) = guesses {
        if g != points {
            return Err(KltError::LengthMismatch { points, other: g });
        }
    }
    Ok(())
}

/// A reusable tracker: owns the pyramids of the previous and the current frame.
///
/// [`push_frame`](Self::push_frame) builds the new frame's pyramid into the buffer of the frame
/// before last, so that after the first two frames of a size nothing is allocated.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone)]
pub struct KltTracker {
    params: KltParams,
    prev: Pyramid,
    next: Pyramid,
    frames: usize,
}

#[cfg(feature = "alloc")]
impl KltTracker {
    /// A tracker with no frame yet.
    ///
    /// # Errors
    /// [`KltError::BadParams`].
    pub fn new(params: KltParams) -> Result<Self, KltError> {
        params.validate()?;
        Ok(Self {
            params,
            prev: Pyramid::new(),
            next: Pyramid::new(),
            frames: 0,
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &KltParams {
        &self.params
    }

    /// Makes the current frame the previous one and builds the pyramid of `image`.
    ///
    /// # Errors
    /// [`KltError::Pyramid`] for an empty image (the tracker then needs two new frames).
    pub fn push_frame(&mut self, image: ImageView<'_, u8>) -> Result<(), KltError> {
        core::mem::swap(&mut self.prev, &mut self.next);
        match self.next.build(
            image,
            self.params.max_level.min(MAX_LEVEL),
            self.params.pyramid_border(),
            self.params.win_size,
        ) {
            Ok(_) => {
                self.frames = (self.frames + 1).min(2);
                Ok(())
            }
            Err(e) => {
                self.frames = 0;
                Err(e.into())
            }
        }
    }

    /// Pyramid of the current (latest) frame.
    #[must_use]
    pub fn current_pyramid(&self) -> &Pyramid {
        &self.next
    }

    /// Tracks `points` of the previous frame into the current one; see [`track_points`].
    ///
    /// # Errors
    /// [`KltError::NoPreviousFrame`] before two frames, and those of [`track_points`].
    pub fn track(
        &self,
        points: &[[f32; 2]],
        guesses: Option<&[[f32; 2]]>,
        out: &mut [Track],
    ) -> Result<(), KltError> {
        if self.frames < 2 {
            return Err(KltError::NoPreviousFrame);
        }
        let (pv, pn) = self.prev.views();
        let (nv, nn) = self.next.views();
        track_points(&pv[..pn], &nv[..nn], &self.params, points, guesses, out)
    }

    /// Tracks `points` of the previous frame into the current one with affine windows; see
    /// [`track_points_affine`].
    ///
    /// # Errors
    /// [`KltError::NoPreviousFrame`] before two frames, and those of [`track_points`].
    pub fn track_affine(
        &self,
        points: &[[f32; 2]],
        guesses: Option<&[([f32; 2], Linear2)]>,
        out: &mut [AffineTrack],
    ) -> Result<(), KltError> {
        if self.frames < 2 {
            return Err(KltError::NoPreviousFrame);
        }
        let (pv, pn) = self.prev.views();
        let (nv, nn) = self.next.views();
        track_points_affine(&pv[..pn], &nv[..nn], &self.params, points, guesses, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pinhole;

    /// Finite-difference tolerance of the warp Jacobian check.
    const JAC_TOL: f32 = 1e-4;

    #[test]
    fn affine_guess_matches_projected_plane_points() {
        let cam = Pinhole::new(525.0, 525.0, 319.5, 239.5).unwrap();
        // A door-like plane seen obliquely, turning by 2° about a vertical axis through a hinge.
        let n = [0.8f64, 0.0, -0.6];
        let (s, c) = 2.0f64.to_radians().sin_cos();
        let rot = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]];
        let hinge = [-0.3f64, 0.0, 1.5];
        // p' = R (p - h) + h.
        let t: [f64; 3] =
            core::array::from_fn(|i| hinge[i] - (0..3).map(|j| rot[i][j] * hinge[j]).sum::<f64>());
        let motion = RigidMotion {
            rotation: rot,
            translation: t,
        };
        let (u, v, z) = (400.0, 260.0, 1.6);
        let (pos, lin) = affine_guess_from_motion(&cam, [u, v], z, n, &motion).unwrap();
        let x0 = cam.unproject(u, v, z).unwrap();
        let d: f64 = (0..3).map(|i| n[i] * x0[i]).sum();
        // Where pixel (u', v') of the plane goes, by intersecting its ray with the plane.
        let map = |u: f64, v: f64| {
            let ray = [(u - 319.5) / 525.0, (v - 239.5) / 525.0, 1.0];
            let s = d / (0..3).map(|i| n[i] * ray[i]).sum::<f64>();
            let p: [f64; 3] = core::array::from_fn(|i| ray[i] * s);
            let q: [f64; 3] =
                core::array::from_fn(|i| (0..3).map(|j| rot[i][j] * p[j]).sum::<f64>() + t[i]);
            cam.project(q).unwrap()
        };
        let (pu, pv) = map(u, v);
        assert!((f64::from(pos[0]) - pu).abs() < 1e-3 && (f64::from(pos[1]) - pv).abs() < 1e-3);
        let e = 1e-3;
        let (a, b) = (map(u + e, v), map(u - e, v));
        let (c2, d2) = (map(u, v + e), map(u, v - e));
        let num = [
            [(a.0 - b.0) / (2.0 * e), (c2.0 - d2.0) / (2.0 * e)],
            [(a.1 - b.1) / (2.0 * e), (c2.1 - d2.1) / (2.0 * e)],
        ];
        for i in 0..2 {
            for j in 0..2 {
                assert!(
                    (lin[i][j] - num[i][j] as f32).abs() < JAC_TOL,
                    "{lin:?} vs {num:?}"
                );
            }
        }
        // The plane through the camera centre, or a point behind it: no guess.
        assert!(affine_guess_from_motion(&cam, [u, v], z, [0.0, 0.0, 0.0], &motion).is_none());
        assert!(affine_guess_from_motion(&cam, [u, v], -1.0, n, &motion).is_none());
    }
}
