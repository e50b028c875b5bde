//! Level 1's last step: a tracked pixel and the depth image give a 3-D feature with a covariance,
//! or a reason to reject it (paper 004: no depth, a depth discontinuity, a jump in depth).

use kinematics_core::rigid_body::FeatureNoise;
use nalgebra::{Matrix3, Vector3};

use crate::camera::Pinhole;
use crate::image::ImageView;

/// Parameters of [`feature_from_depth`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthParams {
    /// 3-D noise model (depth² growth, tracking quality).
    pub noise: FeatureNoise,
    /// Half side of the window checked for discontinuities (px; default 2, a 5×5 window).
    pub window: usize,
    /// A window whose depths differ by more than `discontinuity_m + discontinuity_per_m2 · z²`
    /// straddles an edge (defaults 0.02 m and 0.01 /m: a few sensor σ).
    pub discontinuity_m: f64,
    /// See [`DepthParams::discontinuity_m`].
    pub discontinuity_per_m2: f64,
    /// Depths outside this range are rejected (m; default 0.2–8).
    pub range_m: [f64; 2],
}

impl Default for DepthParams {
    fn default() -> Self {
        Self {
            noise: FeatureNoise::default(),
            window: 2,
            discontinuity_m: 0.02,
            discontinuity_per_m2: 0.01,
            range_m: [0.2, 8.0],
        }
    }
}

/// Why a pixel gave no 3-D feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DepthReject {
    /// The pixel (with its window) is outside the image, or not finite.
    OutOfImage,
    /// No valid depth in the window's centre.
    NoDepth,
    /// The window straddles a depth discontinuity (an object's edge).
    Discontinuity,
    /// The depth is outside [`DepthParams::range_m`].
    OutOfRange,
}

impl core::fmt::Display for DepthReject {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::OutOfImage => "outside the image",
            Self::NoDepth => "no depth",
            Self::Discontinuity => "on a depth discontinuity",
            Self::OutOfRange => "depth out of range",
        })
    }
}

/// The 3-D feature (camera frame, m) at sub-pixel `(u, v)` with tracking `quality ∈ (0, 1]`:
/// depth interpolated bilinearly from the four pixels around `(u, v)`, the window around it
/// free of discontinuities, covariance from [`FeatureNoise::covariance_along`] (isotropic unless
/// the noise model has a lateral σ).
///
/// # Errors
/// [`DepthReject`].
pub fn feature_from_depth(
    u: f64,
    v: f64,
    quality: f64,
    depth: &ImageView<'_, f32>,
    camera: &Pinhole,
    params: &DepthParams,
) -> Result<(Vector3<f64>, Matrix3<f64>), DepthReject> {
    if !(u.is_finite() && v.is_finite()) {
        return Err(DepthReject::OutOfImage);
    }
    let r = params.window.max(1) as f64;
    let (w, h) = (depth.width() as f64, depth.height() as f64);
    if u < r || v < r || u > w - 1.0 - r || v > h - 1.0 - r {
        return Err(DepthReject::OutOfImage);
    }
    // Both are positive here, so truncation is floor (no libm call in no_std).
    let (x0, y0) = (u as usize, v as usize);
    let (fx, fy) = (u - x0 as f64, v - y0 as f64);
    let at = |x: usize, y: usize| {
        depth
            .get(x, y)
            .map(f64::from)
            .filter(|z| z.is_finite() && *z > 0.0)
    };
    let (Some(z00), Some(z10), Some(z01), Some(z11)) = (
        at(x0, y0),
        at(x0 + 1, y0),
        at(x0, y0 + 1),
        at(x0 + 1, y0 + 1),
    ) else {
        return Err(DepthReject::NoDepth);
    };
    let z = (z00 * (1.0 - fx) + z10 * fx) * (1.0 - fy) + (z01 * (1.0 - fx) + z11 * fx) * fy;
    if !(params.range_m[0]..=params.range_m[1]).contains(&z) {
        return Err(DepthReject::OutOfRange);
    }
    let limit = params.discontinuity_m + params.discontinuity_per_m2 * z * z;
    let k = params.window.max(1);
    let (cx, cy) = ((u + 0.5) as usize, (v + 0.5) as usize);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for y in cy - k..=cy + k {
        for x in cx - k..=cx + k {
            // A hole next to the feature is an edge too (sensors drop depth at edges).
            let Some(d) = at(x, y) else {
                return Err(DepthReject::Discontinuity);
            };
            lo = lo.min(d);
            hi = hi.max(d);
        }
    }
    if hi - lo > limit {
        return Err(DepthReject::Discontinuity);
    }
    let p = camera
        .unproject(u, v, z)
        .map_err(|_| DepthReject::OutOfRange)?;
    let p = Vector3::from(p);
    let [fx, fy, _, _] = camera.intrinsics();
    let cov = params.noise.covariance_along(&p, quality, 0.5 * (fx + fy));
    Ok((p, cov))
}

/// Marks in `out` (resized to the image, row-major) where features may be: 1 = at least
/// `margin` pixels (Chebyshev, to within one pixel) from every depth edge or hole, 0 = not.
/// `scratch` is reused between calls, so steady-state calls allocate nothing.
///
/// The test runs on 2×2 blocks, sampling depth every second pixel: a block is an edge when its
/// sample has no valid depth, or differs from the next sample right or below by more than the
/// discontinuity limit of [`DepthParams`] (once and a half, for the double spacing); edge
/// blocks are dilated by `margin / 2` blocks (rounded up) and every pixel takes its block's
/// value. That is a quarter of the work of a full-resolution test, for a margin of a pixel
/// more at worst.
///
/// New features go only where this allows, and tracked features that come this close to an
/// edge are dropped: a tracking window that straddles an object's silhouette follows the
/// silhouette, which barely moves, not the surface, which does (a turning globe).
#[cfg(feature = "alloc")]
pub fn edge_free_mask(
    depth: &ImageView<'_, f32>,
    params: &DepthParams,
    margin: usize,
    out: &mut alloc::vec::Vec<u8>,
    scratch: &mut alloc::vec::Vec<u16>,
) {
    let (w, h) = (depth.width(), depth.height());
    let (bw, bh) = (w.div_ceil(2), h.div_ceil(2));
    out.clear();
    out.resize(w * h, 0);
    // scratch = [edge blocks | horizontal dilation | running column distances]
    scratch.clear();
    scratch.resize(2 * bw * bh + bw, 0);
    let (edges, rest) = scratch.split_at_mut(bw * bh);
    let (horizontal, dist) = rest.split_at_mut(bw * bh);
    let (c0, c1) = (
        1.5 * params.discontinuity_m as f32,
        1.5 * params.discontinuity_per_m2 as f32,
    );
    // Both valid and no jump apart (NaN compares false).
    let smooth = |a: f32, b: f32| {
        let z = a.max(b);
        a > 0.0 && b > 0.0 && z < f32::INFINITY && (a - b).abs() <= c0 + c1 * z * z
    };
    for by in 0..bh {
        let Some(row) = depth.row(2 * by) else {
            continue;
        };
        let below = depth.row(2 * by + 2);
        for bx in 0..bw {
            let z = row[2 * bx];
            let i = by * bw + bx;
            if !(z > 0.0 && z < f32::INFINITY) {
                edges[i] = 1;
                continue;
            }
            if let Some(&r) = row.get(2 * bx + 2) {
                if !smooth(z, r) {
                    edges[i] = 1;
                    edges[i + 1] = 1;
                }
            }
            if let Some(b) = below {
                if !smooth(z, b[2 * bx]) {
                    edges[i] = 1;
                    edges[i + bw] = 1;
                }
            }
        }
    }
    let m = margin.div_ceil(2).min(u16::MAX as usize - 1) as u16;
    let far = u16::MAX;
    // Along rows: a running distance to the last edge, right then left.
    for by in 0..bh {
        let (src, dst) = (
            &edges[by * bw..by * bw + bw],
            &mut horizontal[by * bw..by * bw + bw],
        );
        let mut d = far;
        for (s, o) in src.iter().zip(dst.iter_mut()) {
            d = if *s != 0 { 0 } else { d.saturating_add(1) };
            *o = u16::from(d <= m);
        }
        d = far;
        for (s, o) in src.iter().zip(dst.iter_mut()).rev() {
            d = if *s != 0 { 0 } else { d.saturating_add(1) };
            *o |= u16::from(d <= m);
        }
    }
    // Along columns, row by row (one running distance per column), down then up; the result
    // goes back into `edges`, now meaning "within the margin".
    dist.fill(far);
    for by in 0..bh {
        let (src, dst) = (
            &horizontal[by * bw..by * bw + bw],
            &mut edges[by * bw..by * bw + bw],
        );
        for ((d, &s), o) in dist.iter_mut().zip(src).zip(dst.iter_mut()) {
            *d = if s != 0 { 0 } else { d.saturating_add(1) };
            *o = u16::from(*d <= m);
        }
    }
    dist.fill(far);
    for by in (0..bh).rev() {
        let (src, dst) = (
            &horizontal[by * bw..by * bw + bw],
            &mut edges[by * bw..by * bw + bw],
        );
        for ((d, &s), o) in dist.iter_mut().zip(src).zip(dst.iter_mut()) {
            *d = if s != 0 { 0 } else { d.saturating_add(1) };
            *o |= u16::from(*d <= m);
        }
    }
    // Every pixel takes its block's value, inverted: 1 = allowed.
    for y in 0..h {
        let blocks = &edges[(y / 2) * bw..(y / 2) * bw + bw];
        for (x, o) in out[y * w..y * w + w].iter_mut().enumerate() {
            *o = u8::from(blocks[x / 2] == 0);
        }
    }
}

/// Clears in `allowed` (row-major, the size of `mask`) every pixel within `margin` pixels
/// (Chebyshev) of a nonzero pixel of `mask`: features keep off what the mask marks, e.g. the
/// robot's arm rendered from its model. `scratch` is reused between calls, so steady-state
/// calls allocate nothing.
///
/// # Errors
/// [`MaskSizeError`] when `allowed` does not have one entry per pixel of `mask`; `allowed` is
/// then unchanged.
#[cfg(feature = "alloc")]
pub fn clear_near_mask(
    mask: &ImageView<'_, u8>,
    margin: usize,
    allowed: &mut [u8],
    scratch: &mut alloc::vec::Vec<u16>,
) -> Result<(), MaskSizeError> {
    let (w, h) = (mask.width(), mask.height());
    if allowed.len() != w * h {
        return Err(MaskSizeError {
            mask: (w, h),
            allowed: allowed.len(),
        });
    }
    let m = margin.min(u16::MAX as usize - 1) as u16;
    let far = u16::MAX;
    // scratch = [horizontal dilation | running column distances]
    scratch.clear();
    scratch.resize(w * h + w, 0);
    let (horizontal, dist) = scratch.split_at_mut(w * h);
    // Along rows: a running distance to the last marked pixel, right then left.
    for (y, dst) in horizontal.chunks_exact_mut(w.max(1)).enumerate().take(h) {
        let Some(src) = mask.row(y) else {
            continue;
        };
        let mut d = far;
        for (s, o) in src.iter().zip(dst.iter_mut()) {
            d = if *s != 0 { 0 } else { d.saturating_add(1) };
            *o = u16::from(d <= m);
        }
        d = far;
        for (s, o) in src.iter().zip(dst.iter_mut()).rev() {
            d = if *s != 0 { 0 } else { d.saturating_add(1) };
            *o |= u16::from(d <= m);
        }
    }
    // Along columns, row by row, down then up.
    for pass in 0..2 {
        dist.fill(far);
        for k in 0..h {
            let y = if pass == 0 { k } else { h - 1 - k };
            let src = &horizontal[y * w..y * w + w];
            let dst = &mut allowed[y * w..y * w + w];
            for ((d, &s), o) in dist.iter_mut().zip(src).zip(dst.iter_mut()) {
                *d = if s != 0 { 0 } else { d.saturating_add(1) };
                if *d <= m {
                    *o = 0;
                }
            }
        }
    }
    Ok(())
}

/// [`clear_near_mask`] was given an `allowed` buffer that is not the mask's size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaskSizeError {
    /// The mask's size.
    pub mask: (usize, usize),
    /// Entries of `allowed`.
    pub allowed: usize,
}

impl core::fmt::Display for MaskSizeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "the mask is {}x{} but the buffer has {} entries",
            self.mask.0, self.mask.1, self.allowed
        )
    }
}

impl core::error::Error for MaskSizeError {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    /// Brute force: cleared iff a marked pixel lies within `margin` (Chebyshev).
    fn near_oracle(mask: &Image<u8>, margin: usize, x: usize, y: usize) -> bool {
        let (w, h) = (mask.width(), mask.height());
        (y.saturating_sub(margin)..(y + margin + 1).min(h)).any(|yy| {
            (x.saturating_sub(margin)..(x + margin + 1).min(w))
                .any(|xx| mask.get(xx, yy).unwrap() != 0)
        })
    }

    proptest::proptest! {
        #[test]
        fn clear_near_mask_matches_brute_force(
            w in 1usize..20,
            h in 1usize..16,
            margin in 0usize..5,
            marks in proptest::collection::vec((0usize..20, 0usize..16), 0..6),
        ) {
            let mut mask = Image::new(w, h, 0u8).unwrap();
            for (x, y) in marks {
                if x < w && y < h {
                    mask.data_mut()[y * w + x] = 200;
                }
            }
            let mut allowed = alloc::vec![1u8; w * h];
            // A pixel already disallowed stays so.
            allowed[0] = 0;
            let mut scratch = alloc::vec::Vec::new();
            clear_near_mask(&mask.view(), margin, &mut allowed, &mut scratch).unwrap();
            for y in 0..h {
                for x in 0..w {
                    let origin = x == 0 && y == 0;
                    let expect = !origin && !near_oracle(&mask, margin, x, y);
                    proptest::prop_assert_eq!(allowed[y * w + x] != 0, expect, "({}, {})", x, y);
                }
            }
        }
    }

    #[test]
    fn clear_near_mask_rejects_a_wrong_buffer() {
        let mask = Image::new(4, 3, 1u8).unwrap();
        let mut allowed = alloc::vec![1u8; 11];
        let e = clear_near_mask(&mask.view(), 1, &mut allowed, &mut alloc::vec::Vec::new());
        let e = e.unwrap_err();
        assert_eq!(
            e,
            MaskSizeError {
                mask: (4, 3),
                allowed: 11
            }
        );
        assert_eq!(
            alloc::format!("{e}"),
            "the mask is 4x3 but the buffer has 11 entries"
        );
        assert!(allowed.iter().all(|&a| a == 1));
    }

    fn cam() -> Pinhole {
        Pinhole::new(525.0, 525.0, 319.5, 239.5).unwrap()
    }

    /// A plane at 1 m on the left half, 1.5 m on the right (edge between x = 19 and 20).
    fn step_depth() -> Image<f32> {
        let mut img = Image::new(40, 30, 1.0f32).unwrap();
        for y in 0..30 {
            for x in 20..40 {
                img.data_mut()[y * 40 + x] = 1.5;
            }
        }
        img
    }

    #[test]
    fn a_flat_patch_gives_the_back_projected_point() {
        let d = step_depth();
        let (p, cov) =
            feature_from_depth(8.25, 10.5, 1.0, &d.view(), &cam(), &DepthParams::default())
                .unwrap();
        assert!((p.z - 1.0).abs() < 1e-12);
        assert!((p.x - (8.25 - 319.5) / 525.0).abs() < 1e-12);
        let sigma = 0.001 + 0.0029;
        assert!((cov[(0, 0)] - sigma * sigma).abs() < 1e-12);
    }

    #[test]
    fn edges_holes_borders_and_bad_numbers_are_rejected() {
        let mut d = step_depth();
        let p = DepthParams::default();
        let c = cam();
        let f = |d: &Image<f32>, u, v| feature_from_depth(u, v, 1.0, &d.view(), &c, &p);
        assert_eq!(f(&d, 18.6, 10.0), Err(DepthReject::Discontinuity));
        assert_eq!(f(&d, 1.0, 10.0), Err(DepthReject::OutOfImage));
        assert_eq!(f(&d, 38.5, 10.0), Err(DepthReject::OutOfImage));
        assert_eq!(f(&d, f64::NAN, 10.0), Err(DepthReject::OutOfImage));
        d.data_mut()[10 * 40 + 8] = f32::NAN;
        assert_eq!(f(&d, 8.2, 10.2), Err(DepthReject::NoDepth));
        assert_eq!(f(&d, 9.6, 10.4), Err(DepthReject::Discontinuity));
        d.data_mut()[10 * 40 + 8] = 0.0;
        assert_eq!(f(&d, 8.2, 10.2), Err(DepthReject::NoDepth));
        let far = Image::new(40, 30, 20.0f32).unwrap();
        assert_eq!(f(&far, 10.0, 10.0), Err(DepthReject::OutOfRange));
        // Sub-pixel depth is interpolated: half-way across a gentle slope.
        let mut slope = Image::new(40, 30, 1.0f32).unwrap();
        for y in 0..30 {
            for x in 0..40 {
                slope.data_mut()[y * 40 + x] = 1.0 + 0.001 * x as f32;
            }
        }
        let (q, _) = f(&slope, 10.5, 10.0).unwrap();
        assert!((q.z - 1.0105).abs() < 1e-6, "{}", q.z);
    }

    #[test]
    fn the_edge_free_mask_keeps_a_margin_from_edges_and_holes() {
        let mut d = step_depth();
        d.data_mut()[10 * 40 + 10] = f32::NAN;
        let (mut out, mut scratch) = (alloc::vec::Vec::new(), alloc::vec::Vec::new());
        edge_free_mask(
            &d.view(),
            &DepthParams::default(),
            4,
            &mut out,
            &mut scratch,
        );
        assert_eq!(out.len(), 40 * 30);
        let at = |x: usize, y: usize| out[y * 40 + x];
        // The step is between x = 19 and 20: at least 4 pixels either side are kept free, at
        // most 6 (block rounding).
        for y in 0..30 {
            for x in 15..=24 {
                assert_eq!(at(x, y), 0, "({x}, {y}) is within the margin");
            }
            assert_eq!(at(27, y), 1, "(27, {y})");
        }
        assert_eq!(at(12, 25), 1);
        // The hole at (10, 10) clears at least the square of margin 4 around it.
        for (x, y) in [(6, 6), (14, 14), (10, 14), (6, 10)] {
            assert_eq!(at(x, y), 0, "({x}, {y}) near the hole");
        }
        assert_eq!(at(2, 10), 1);
        assert_eq!(at(10, 2), 1);
        assert_eq!(at(10, 18), 1);
        // A gentle slope has no edges; a second call reuses the buffers.
        let slope = Image::new(40, 30, 1.0f32).unwrap();
        edge_free_mask(
            &slope.view(),
            &DepthParams::default(),
            4,
            &mut out,
            &mut scratch,
        );
        assert!(out.iter().all(|&v| v == 1));
    }
}
