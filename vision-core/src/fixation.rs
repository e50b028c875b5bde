//! Fixation-based segmentation: the closed contour around a fixation point, after Mishra,
//! Aloimonos & Fah, "Active segmentation with fixation" (ICCV 2009), as paper 000 (section III-C)
//! uses it: every feature of a rigid-body cluster is a fixation point, and the body's mask in a
//! frame is the union of the regions found around its fixation points.
//!
//! Two steps, so that the per-frame work is done once for all fixation points of a frame:
//!
//! 1. [`EdgeMap::compute`] (or [`EdgeMap::update`] in place): the RGB image is averaged over
//!    `2^level × 2^level` blocks ([`EdgeParams::level`], default 1 = half resolution), smoothed
//!    with a Gaussian, and its colour gradient taken as the largest eigenvalue `λ₁` of the Di
//!    Zenzo tensor `S = Σ_c ∇I_c ∇I_cᵀ` (central differences over the three channels). The edge
//!    probability is the soft threshold `p = m² / (m² + m½²)` of the gradient magnitude
//!    `m = √λ₁` (RGB distance per pixel), optionally thinned by non-maximum suppression across
//!    the edge. The map stores `p² P` per pixel (16 bits per component), with
//!    `P = (S − λ₂)/(λ₁ − λ₂)` the projector on the gradient direction `n` (`I/2` where the
//!    gradient has no direction).
//! 2. [`FixationSegmenter::segment`] for each fixation point: the edge map is sampled in polar
//!    coordinates around the fixation (bilinear, one radial bin per working pixel, `angles`
//!    directions). Each sample is `e = √(rᵀ(p² P)r) = p |cos φ|`, with `r` the radial direction
//!    and `φ` its angle to the gradient: edges tangent to circles around the fixation count fully,
//!    radial ones not at all, as in Mishra et al. (`|cos φ|` rather than `cos² φ` keeps more of an
//!    oblique boundary, such as a rectangle's sides near its corners). The contour is the closed
//!    path `r(θ)` of least cost (dynamic programming, below), and the mask is its inside
//!    (scanline fill at the input's resolution).
//!
//! # The contour
//!
//! The cost of radius bin `j` at angle `θ` is `1 − e · (1 − λ (1 − j / j_max))`; a path pays a
//! further `μ` per bin its radius changes between neighbouring angles and may change it by at most
//! `K` bins per angle ([`FixationParams::radius_prior`] `λ`, [`step_cost`](FixationParams::step_cost)
//! `μ`, [`max_step_bins`](FixationParams::max_step_bins) `K`).
//!
//! In polar space every closed contour has the same length, so — unlike a Cartesian cut — small
//! contours are not favoured by their length; but a textured inside offers small closed contours
//! of strong edges (a checker cell around the fixation), which win on edges alone. The radius
//! prior `λ` discounts an edge by its closeness to the fixation — at the fixation it counts
//! `1 − λ`, at `max_radius_px` fully — so of two closed contours of equal edge support the outer
//! one wins. The prior multiplies the edge term instead of being added per bin, so that where
//! there are no edges every radius costs the same `1`: it never pulls the contour out into
//! featureless background (an added `λ (1 − j / j_max)` did at `λ = 1`, from a fixation 6 px
//! inside a disc). It is a trade-off, measured in the tests: at the default `λ = 0.3` nothing leaks, and a
//! textured object is covered by the union over several fixation points; from `λ ≈ 0.4` a
//! fixation 5 px inside an object can take in a touching neighbour whose far side is a closed
//! contour too, while single fixations on the textured object reach its outer boundary more often.
//!
//! Closure (`r(0)` and `r(2π)` at most `K` bins apart) is enforced exactly for one anchor radius
//! at `θ = 0`: a first pass runs the dynamic programme 1.5 turns around with a free start, and the
//! optimal path's radius when it passes `θ = 0` the second time (a full turn of history behind it,
//! half a turn ahead) is the anchor; a second pass finds the best closed path from that anchor.
//! This costs 2.5 sweeps instead of one sweep per start radius, and finds the optimal closed
//! contour whenever the unrolled optimum passes `θ = 0` where the closed one does (a test compares
//! it with the exhaustive search over all anchors). The chosen radius of each angle is refined to
//! sub-bin precision by a parabola through the costs of its neighbouring bins.
//!
//! # Differences from Mishra et al.
//!
//! - The edge map is a smoothed colour gradient, not the Berkeley `Pb` detector (texture
//!   gradients, learned cue combination), and there are no depth or motion cues.
//! - The labelling in polar space is a dynamic programme over the contour radius, not a binary
//!   graph cut: it finds one star-shaped contour (every ray from the fixation leaves the region
//!   once), where a cut can also return regions with holes or pockets along a ray.
//! - The radius prior is ours; Mishra et al. have no size term (they rely on the union over
//!   fixation points, as paper 000 does, and on better edges).
//! - Samples outside the image have no edge, so a contour around an object cut by the image
//!   border leaves the image there (the mask is clipped).
//!
//! # Pixel convention
//!
//! Fixation points are `[x, y]` in pixels of the input image with pixel centres at integers (as
//! corners and tracks): a point is inside the image when `-0.5 < x < width - 0.5` and likewise
//! for `y`, and its pixel is `(⌊x + 0.5⌋, ⌊y + 0.5⌋)`. The contour never comes closer than
//! [`FixationParams::min_radius_px`] (at least 1 px) to the fixation, so that pixel is always in
//! the mask. A mask pixel is inside when its centre is.
//!
//! # Example
//! ```
//! use vision_core::fixation::{EdgeMap, EdgeParams, FixationParams, FixationSegmenter};
//! use vision_core::image::{ImageView, ImageViewMut};
//! // A red disc of radius 20 on a blue background.
//! let (w, h) = (80, 64);
//! let rgb: Vec<[u8; 3]> = (0..w * h)
//!     .map(|i| {
//!         let (dx, dy) = ((i % w) as f32 - 40.0, (i / w) as f32 - 30.0);
//!         if dx * dx + dy * dy < 400.0 { [200, 40, 40] } else { [40, 60, 160] }
//!     })
//!     .collect();
//! let edges = EdgeMap::compute(ImageView::new(w, h, w, &rgb).unwrap(), &EdgeParams::default()).unwrap();
//! let mut segmenter = FixationSegmenter::new(FixationParams::default()).unwrap();
//! let mut mask = vec![0u8; w * h];
//! segmenter
//!     .segment(&edges, [43.0, 28.0], ImageViewMut::new(w, h, w, &mut mask).unwrap())
//!     .unwrap();
//! let area = mask.iter().filter(|&&m| m == 1).count() as f32;
//! assert!((area / (core::f32::consts::PI * 400.0) - 1.0).abs() < 0.1);
//! assert_eq!(mask[30 * w + 40], 1);
//! assert_eq!(mask[5 * w + 5], 0);
//! ```
#![forbid(unsafe_code)]

use core::fmt;

use alloc::vec::Vec;

use crate::image::{ImageView, ImageViewMut, Rgb8};
use crate::math::{atan2f, ceilf, expf, sin_cosf, sqrtf};

/// Largest [`EdgeParams::level`] (working resolution `1/16`).
pub const MAX_EDGE_LEVEL: usize = 4;
/// Largest [`EdgeParams::sigma_px`]: the kernel has at most `2 ⌈3σ⌉ + 1` taps.
pub const MAX_SIGMA_PX: f32 = 8.0;
/// Fewest [`FixationParams::angles`].
pub const MIN_ANGLES: usize = 16;
/// Most [`FixationParams::angles`].
pub const MAX_ANGLES: usize = 4096;
/// Largest [`FixationParams::max_step_bins`] (the step penalties live in a fixed array).
pub const MAX_STEP_BINS: usize = 8;
/// Largest [`FixationParams::max_radius_px`] (bins are stored as `u16`).
pub const MAX_RADIUS_PX: f32 = 4096.0;

/// Gaussian kernel half-width in units of σ.
const KERNEL_SIGMAS: f32 = 3.0;
/// Below this σ the image is not smoothed.
const MIN_SIGMA_PX: f32 = 0.1;
/// A tensor whose eigenvalues differ by less than this fraction of their mean has no gradient
/// direction (its projector is `I/2`).
const ISOTROPY_EPS: f32 = 1e-4;
/// `tan²(22.5°)`: the gradient direction is quantised to 0°, 45°, 90° or 135° for non-maximum
/// suppression.
const TAN2_22_5: f32 = 0.171_572_87;
/// The value 1 of the stored edge tensor.
const TENSOR_ONE: f32 = 32767.0;
/// Turns of the unrolled first pass (see the module docs): one full turn of history before the
/// anchor at `θ = 0`, half a turn after it.
const UNROLLED_TURNS_HALVES: usize = 3;

/// Parameters of the edge map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeParams {
    /// Working resolution `1 / 2^level` of the input (block means); default 1 (half resolution:
    /// at 640×480 a 30-fixation union stays well under 100 ms, and boundaries are still placed to
    /// sub-pixel precision of the working grid). At most [`MAX_EDGE_LEVEL`].
    pub level: usize,
    /// Gaussian smoothing σ in working pixels before the gradient (default 1.0, light smoothing
    /// against sensor noise; 0 turns it off). At most [`MAX_SIGMA_PX`].
    pub sigma_px: f32,
    /// Gradient magnitude (RGB distance per working pixel, after smoothing) at which the edge
    /// probability is 1/2 (default 10: a grey step of about 20 levels; sensor noise of a few
    /// levels stays below 0.05). Must be positive and finite.
    pub contrast_half: f32,
    /// Thin edges to one pixel across by non-maximum suppression along the gradient (default
    /// `false`: the smooth profile across an edge lets the contour be placed to sub-bin precision,
    /// and the contour search already follows ridges).
    pub non_max_suppression: bool,
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self {
            level: 1,
            sigma_px: 1.0,
            contrast_half: 10.0,
            non_max_suppression: false,
        }
    }
}

impl EdgeParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`FixationError::BadParams`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), FixationError> {
        if self.level > MAX_EDGE_LEVEL {
            return Err(FixationError::BadParams { field: "level" });
        }
        if !(self.sigma_px >= 0.0 && self.sigma_px <= MAX_SIGMA_PX) {
            return Err(FixationError::BadParams { field: "sigma_px" });
        }
        if !(self.contrast_half > 0.0 && self.contrast_half.is_finite()) {
            return Err(FixationError::BadParams {
                field: "contrast_half",
            });
        }
        Ok(())
    }
}

/// Parameters of the contour search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixationParams {
    /// Largest contour radius, px of the input image (default 200: objects up to about 400 px
    /// across in a 640×480 frame). At most [`MAX_RADIUS_PX`].
    pub max_radius_px: f32,
    /// Smallest contour radius, px of the input image (default 2; at least 1, so the fixation's
    /// pixel is always inside). Rounded up to whole working pixels; a fixation closer than this to
    /// its object's boundary makes the contour cut into the neighbour there.
    pub min_radius_px: f32,
    /// Angular samples of the polar transform (default 360, one per degree: at 200 px the
    /// contour's vertices are 3.5 px apart). [`MIN_ANGLES`]..=[`MAX_ANGLES`].
    pub angles: usize,
    /// Largest change of the contour radius between neighbouring angles, in radial bins
    /// (working pixels; default 2, i.e. at half resolution and 360 angles `|dr/dθ| ≤ 230 px/rad`,
    /// enough for a fixation 4 px inside a disc of radius 36, as tested). 1..=[`MAX_STEP_BINS`];
    /// the search time grows with `2K + 1`.
    pub max_step_bins: usize,
    /// Cost per radial bin the contour moves between neighbouring angles (default 0.02: a weak
    /// smoothness term that keeps the contour straight where there are no edges).
    pub step_cost: f32,
    /// Weight `λ` of the radius prior: an edge at bin `j` of `j_max` counts `1 − λ (1 − j / j_max)`
    /// of its strength (default 0.3; see the module docs for the trade-off). 0 turns it off
    /// (Mishra et al.); at most 1.
    pub radius_prior: f32,
    /// Radius of the disc around each outside point of
    /// [`segment_excluding`](FixationSegmenter::segment_excluding) that the contour keeps out
    /// (px of the input image, default 1: from 1 on, the point's own pixel is always out).
    /// Finite, at least 0.
    pub exclusion_px: f32,
}

impl Default for FixationParams {
    fn default() -> Self {
        Self {
            max_radius_px: 200.0,
            min_radius_px: 2.0,
            angles: 360,
            max_step_bins: 2,
            step_cost: 0.02,
            radius_prior: 0.3,
            exclusion_px: 1.0,
        }
    }
}

impl FixationParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`FixationError::BadParams`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), FixationError> {
        if !(self.min_radius_px >= 1.0 && self.min_radius_px.is_finite()) {
            return Err(FixationError::BadParams {
                field: "min_radius_px",
            });
        }
        if !(self.max_radius_px > self.min_radius_px && self.max_radius_px <= MAX_RADIUS_PX) {
            return Err(FixationError::BadParams {
                field: "max_radius_px",
            });
        }
        if !(MIN_ANGLES..=MAX_ANGLES).contains(&self.angles) {
            return Err(FixationError::BadParams { field: "angles" });
        }
        if !(1..=MAX_STEP_BINS).contains(&self.max_step_bins) {
            return Err(FixationError::BadParams {
                field: "max_step_bins",
            });
        }
        if !(self.step_cost >= 0.0 && self.step_cost.is_finite()) {
            return Err(FixationError::BadParams { field: "step_cost" });
        }
        if !(self.radius_prior >= 0.0 && self.radius_prior <= 1.0) {
            return Err(FixationError::BadParams {
                field: "radius_prior",
            });
        }
        if !(self.exclusion_px >= 0.0 && self.exclusion_px.is_finite()) {
            return Err(FixationError::BadParams {
                field: "exclusion_px",
            });
        }
        Ok(())
    }
}

/// Why an edge map or a segmentation could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum FixationError {
    /// A parameter is out of range or not finite.
    BadParams {
        /// The field.
        field: &'static str,
    },
    /// The image has no pixels (or no edge map was computed yet).
    EmptyImage,
    /// A fixation point is not finite or not inside the image.
    FixationOutside {
        /// Its index in the fixations given (0 for a single one).
        index: usize,
        /// The point, px.
        fixation: [f32; 2],
        /// The image `(width, height)`.
        image: (usize, usize),
    },
    /// The mask's size differs from the image's.
    MaskSize {
        /// Image `(width, height)`.
        image: (usize, usize),
        /// Mask `(width, height)`.
        mask: (usize, usize),
    },
}

impl fmt::Display for FixationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams { field } => {
                write!(
                    f,
                    "fixation segmentation parameter `{field}` is out of range"
                )
            }
            Self::EmptyImage => write!(f, "fixation segmentation of an empty image"),
            Self::FixationOutside {
                index,
                fixation,
                image,
            } => write!(
                f,
                "fixation point {index} at ({}, {}) is not inside the {}x{} image",
                fixation[0], fixation[1], image.0, image.1
            ),
            Self::MaskSize { image, mask } => write!(
                f,
                "segmentation mask is {}x{} but the image is {}x{}",
                mask.0, mask.1, image.0, image.1
            ),
        }
    }
}

impl core::error::Error for FixationError {}

/// The orientation-aware edge map of one frame, computed once and shared by all of that frame's
/// fixation points. It owns its buffers: [`update`](Self::update) with a frame of the same size
/// allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct EdgeMap {
    /// Input `(width, height)`.
    size: (usize, usize),
    level: usize,
    /// Working `(width, height)`.
    work: (usize, usize),
    /// `p² P` (`[xx, 2·xy, yy]`, each in `[-1, 1]`, times [`TENSOR_ONE`]) per working pixel, with
    /// a ring of zeros around it: `(work.0 + 2) × (work.1 + 2)`. 16 bits per component keep the
    /// map small enough for the cache that the polar sampling of every fixation reads it through.
    tensor: Vec<[i16; 3]>,
    /// Edge probability `p` per working pixel.
    strength: Vec<f32>,
    /// Scratch: block means, then the smoothed image.
    rgb: Vec<[f32; 3]>,
    /// Scratch: the horizontally smoothed image.
    tmp: Vec<[f32; 3]>,
    /// Scratch: gradient magnitude.
    mag: Vec<f32>,
    /// Scratch: the Gaussian kernel `w[0..=radius]`.
    kernel: Vec<f32>,
}

impl EdgeMap {
    /// An empty edge map (segmenting with it fails with [`FixationError::EmptyImage`] until it is
    /// [`update`](Self::update)d).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The edge map of `rgb`.
    ///
    /// # Errors
    /// As [`update`](Self::update).
    pub fn compute(rgb: ImageView<'_, Rgb8>, params: &EdgeParams) -> Result<Self, FixationError> {
        let mut map = Self::new();
        map.update(rgb, params)?;
        Ok(map)
    }

    /// Recomputes the map for a new frame in place, reusing the buffers.
    ///
    /// # Errors
    /// [`FixationError::BadParams`]; [`FixationError::EmptyImage`] when `rgb` has no pixels (the
    /// map is then left empty).
    pub fn update(
        &mut self,
        rgb: ImageView<'_, Rgb8>,
        params: &EdgeParams,
    ) -> Result<(), FixationError> {
        params.validate()?;
        let (w, h) = (rgb.width(), rgb.height());
        if w == 0 || h == 0 {
            self.size = (0, 0);
            self.work = (0, 0);
            return Err(FixationError::EmptyImage);
        }
        let level = params.level;
        let (ww, wh) = (w.div_ceil(1 << level), h.div_ceil(1 << level));
        let n = ww * wh;
        self.size = (w, h);
        self.level = level;
        self.work = (ww, wh);
        self.rgb.clear();
        self.rgb.resize(n, [0.0; 3]);
        self.tmp.resize(n, [0.0; 3]);
        self.mag.resize(n, 0.0);
        self.strength.resize(n, 0.0);
        self.tensor.clear();
        self.tensor.resize((ww + 2) * (wh + 2), [0; 3]);

        self.block_means(rgb);
        self.smooth(params.sigma_px);
        self.gradients();
        self.probabilities(params);
        Ok(())
    }

    /// Width and height of the input image.
    #[inline]
    #[must_use]
    pub fn image_size(&self) -> (usize, usize) {
        self.size
    }

    /// The level the edges were computed at (working resolution `1 / 2^level`).
    #[inline]
    #[must_use]
    pub fn level(&self) -> usize {
        self.level
    }

    /// Width and height of the working resolution: `⌈width / 2^level⌉ × ⌈height / 2^level⌉`.
    #[inline]
    #[must_use]
    pub fn working_size(&self) -> (usize, usize) {
        self.work
    }

    /// The edge probability `p ∈ [0, 1)` per working pixel, row-major over
    /// [`working_size`](Self::working_size) (for inspection); empty before the first update.
    #[must_use]
    pub fn strength(&self) -> &[f32] {
        &self.strength[..self.work.0 * self.work.1]
    }

    /// Means over `2^level` blocks (the last row and column of blocks may be partial).
    fn block_means(&mut self, rgb: ImageView<'_, Rgb8>) {
        let (w, h) = self.size;
        let (ww, wh) = self.work;
        let level = self.level;
        for (y, row) in rgb.rows().enumerate() {
            let by = y >> level;
            let acc = &mut self.rgb[by * ww..(by + 1) * ww];
            for (x, p) in row.iter().enumerate() {
                let a = &mut acc[x >> level];
                a[0] += f32::from(p[0]);
                a[1] += f32::from(p[1]);
                a[2] += f32::from(p[2]);
            }
        }
        let side = 1usize << level;
        for by in 0..wh {
            let bh = ((by + 1) * side).min(h) - by * side;
            for bx in 0..ww {
                let bw = ((bx + 1) * side).min(w) - bx * side;
                let inv = 1.0 / (bw * bh) as f32;
                let a = &mut self.rgb[by * ww + bx];
                for c in a.iter_mut() {
                    *c *= inv;
                }
            }
        }
    }

    /// Separable Gaussian smoothing of `rgb` in place (via `tmp`), replicated borders.
    fn smooth(&mut self, sigma_px: f32) {
        if sigma_px < MIN_SIGMA_PX {
            return;
        }
        let radius = ceilf(KERNEL_SIGMAS * sigma_px) as usize;
        self.kernel.clear();
        let k = -0.5 / (sigma_px * sigma_px);
        self.kernel
            .extend((0..=radius).map(|i| expf(k * (i * i) as f32)));
        let sum: f32 = self.kernel[0] + 2.0 * self.kernel[1..].iter().sum::<f32>();
        for v in &mut self.kernel {
            *v /= sum;
        }
        let (ww, wh) = self.work;
        let kernel = &self.kernel;
        let tap = |acc: &mut [f32; 3], p: &[f32; 3], wgt: f32| {
            acc[0] += wgt * p[0];
            acc[1] += wgt * p[1];
            acc[2] += wgt * p[2];
        };
        for y in 0..wh {
            let src = &self.rgb[y * ww..(y + 1) * ww];
            let dst = &mut self.tmp[y * ww..(y + 1) * ww];
            for (x, d) in dst.iter_mut().enumerate() {
                let mut acc = [0.0f32; 3];
                tap(&mut acc, &src[x], kernel[0]);
                for (i, &wgt) in kernel.iter().enumerate().skip(1) {
                    tap(&mut acc, &src[x.saturating_sub(i)], wgt);
                    tap(&mut acc, &src[(x + i).min(ww - 1)], wgt);
                }
                *d = acc;
            }
        }
        for y in 0..wh {
            let dst = &mut self.rgb[y * ww..(y + 1) * ww];
            for (x, d) in dst.iter_mut().enumerate() {
                let mut acc = [0.0f32; 3];
                tap(&mut acc, &self.tmp[y * ww + x], kernel[0]);
                for (i, &wgt) in kernel.iter().enumerate().skip(1) {
                    tap(&mut acc, &self.tmp[y.saturating_sub(i) * ww + x], wgt);
                    tap(&mut acc, &self.tmp[(y + i).min(wh - 1) * ww + x], wgt);
                }
                *d = acc;
            }
        }
    }

    /// The Di Zenzo tensor `[Sxx, Sxy, Syy]` (into `tmp`, free after smoothing) and its gradient
    /// magnitude `√λ₁` (into `mag`), central differences with replicated borders.
    fn gradients(&mut self) {
        let (ww, wh) = self.work;
        for y in 0..wh {
            let (ya, yb) = (y.saturating_sub(1), (y + 1).min(wh - 1));
            for x in 0..ww {
                let (xa, xb) = (x.saturating_sub(1), (x + 1).min(ww - 1));
                let (l, r) = (&self.rgb[y * ww + xa], &self.rgb[y * ww + xb]);
                let (u, d) = (&self.rgb[ya * ww + x], &self.rgb[yb * ww + x]);
                let mut s = [0.0f32; 3];
                for c in 0..3 {
                    let gx = 0.5 * (r[c] - l[c]);
                    let gy = 0.5 * (d[c] - u[c]);
                    s[0] += gx * gx;
                    s[1] += gx * gy;
                    s[2] += gy * gy;
                }
                let (half_tr, disc) = half_trace_disc(&s);
                self.mag[y * ww + x] = sqrtf(half_tr + disc);
                self.tmp[y * ww + x] = s;
            }
        }
    }

    /// The edge probability `p` into `strength` and `p² P` into `tensor` (both zero where
    /// non-maximum suppression removes the pixel).
    fn probabilities(&mut self, params: &EdgeParams) {
        let (ww, wh) = self.work;
        let pw = ww + 2;
        let c2 = params.contrast_half * params.contrast_half;
        for y in 0..wh {
            for x in 0..ww {
                let s = self.tmp[y * ww + x];
                let m = self.mag[y * ww + x];
                let (half_tr, disc) = half_trace_disc(&s);
                let l2 = half_tr - disc;
                // The projector on the major eigenvector: (S − λ₂ I) / (λ₁ − λ₂).
                let (pxx, pxy, pyy) = if disc > ISOTROPY_EPS * half_tr {
                    let inv = 0.5 / disc;
                    ((s[0] - l2) * inv, s[1] * inv, (s[2] - l2) * inv)
                } else {
                    (0.5, 0.0, 0.5)
                };
                let keep = !params.non_max_suppression || self.is_ridge(x, y, m, pxx, pxy, pyy);
                let p = if keep && m > 0.0 {
                    let m2 = m * m;
                    m2 / (m2 + c2)
                } else {
                    0.0
                };
                self.strength[y * ww + x] = p;
                let p2 = p * p;
                self.tensor[(y + 1) * pw + x + 1] = [
                    quantise(p2 * pxx),
                    quantise(2.0 * p2 * pxy),
                    quantise(p2 * pyy),
                ];
            }
        }
    }

    /// Whether the magnitude `m` at `(x, y)` is a maximum across the edge (gradient direction
    /// quantised to 45°; of two equal neighbours along it the one before wins).
    fn is_ridge(&self, x: usize, y: usize, m: f32, pxx: f32, pxy: f32, pyy: f32) -> bool {
        let (ww, wh) = self.work;
        let (dx, dy): (isize, isize) = if pyy <= TAN2_22_5 * pxx {
            (1, 0)
        } else if pxx <= TAN2_22_5 * pyy {
            (0, 1)
        } else if pxy > 0.0 {
            (1, 1)
        } else {
            (1, -1)
        };
        let at = |sx: isize, sy: isize| {
            let xx = (x as isize + sx).clamp(0, ww as isize - 1) as usize;
            let yy = (y as isize + sy).clamp(0, wh as isize - 1) as usize;
            self.mag[yy * ww + xx]
        };
        m > at(-dx, -dy) && m >= at(dx, dy)
    }
}

/// `v ∈ [-1, 1]` in units of `1 / TENSOR_ONE`, rounded.
#[inline]
fn quantise(v: f32) -> i16 {
    let v = v * TENSOR_ONE;
    // Within ±TENSOR_ONE, so the cast cannot saturate; the offset makes truncation round.
    (v + if v >= 0.0 { 0.5 } else { -0.5 }) as i16
}

/// `((Sxx + Syy) / 2, √(((Sxx − Syy) / 2)² + Sxy²))`: the eigenvalues are their sum and difference.
#[inline]
fn half_trace_disc(s: &[f32; 3]) -> (f32, f32) {
    let half_tr = 0.5 * (s[0] + s[2]);
    let half_diff = 0.5 * (s[0] - s[2]);
    (half_tr, sqrtf(half_diff * half_diff + s[1] * s[1]))
}

/// Sizes of the polar grid for one edge-map level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Grid {
    /// Input pixels per working pixel.
    scale: usize,
    /// Smallest contour bin.
    j_min: usize,
    /// Largest contour bin.
    j_max: usize,
}

impl Grid {
    /// Contour states per angle.
    fn states(&self) -> usize {
        self.j_max - self.j_min + 1
    }
    /// Cost samples per angle: the states plus one bin on each side for the sub-bin refinement.
    fn stride(&self) -> usize {
        self.states() + 2
    }
}

/// Reusable fixation-based segmenter: owns the polar cost image, the dynamic-programming tables
/// and the contour, so that once it has seen an edge-map level, segmenting allocates nothing.
#[derive(Debug, Clone)]
pub struct FixationSegmenter {
    params: FixationParams,
    /// `(cos θᵢ, sin θᵢ)`.
    dirs: Vec<[f32; 2]>,
    grid: Option<Grid>,
    /// Edge sample `p |cos φ|` of bin `j_min − 1 + q` at angle `i`: `edge[i * stride + q]`.
    edge: Vec<f32>,
    /// The cost of each edge sample.
    cost: Vec<f32>,
    /// Path costs per unrolled angle (rows of `states + 2K`, `K` infinite pads on each side):
    /// the backpointers are recomputed from them when tracing back, so that the forward sweep is
    /// a plain vectorisable minimum.
    table: Vec<f32>,
    /// Contour state per angle.
    path: Vec<u16>,
    /// Contour radius per angle, px of the input image.
    contour: Vec<f32>,
    /// Contour polygon, px of the input image.
    vertices: Vec<[f32; 2]>,
    /// Scanline crossings `(row, x)` of the contour polygon.
    crossings: Vec<(u32, f32)>,
}

impl FixationSegmenter {
    /// A segmenter (the polar buffers are sized at the first edge map).
    ///
    /// # Errors
    /// [`FixationError::BadParams`].
    pub fn new(params: FixationParams) -> Result<Self, FixationError> {
        params.validate()?;
        let n = params.angles;
        let step = core::f32::consts::TAU / n as f32;
        let dirs = (0..n)
            .map(|i| {
                let (s, c) = sin_cosf(step * i as f32);
                [c, s]
            })
            .collect();
        Ok(Self {
            params,
            dirs,
            grid: None,
            edge: Vec::new(),
            cost: Vec::new(),
            table: Vec::new(),
            path: Vec::with_capacity(n),
            contour: Vec::with_capacity(n),
            vertices: Vec::with_capacity(n),
            crossings: Vec::with_capacity(n),
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &FixationParams {
        &self.params
    }

    /// The contour of the last segmentation: its radius in px of the input image at angle
    /// `2π i / angles` (angles measured from +x towards +y, i.e. clockwise on screen); empty
    /// before the first one.
    #[must_use]
    pub fn contour_px(&self) -> &[f32] {
        &self.contour
    }

    /// Segments around `fixation`: `mask` (the input image's size) becomes 1 inside the contour
    /// and 0 elsewhere.
    ///
    /// # Errors
    /// [`FixationError::EmptyImage`], [`FixationError::MaskSize`],
    /// [`FixationError::FixationOutside`]; the mask is not touched then.
    pub fn segment(
        &mut self,
        edges: &EdgeMap,
        fixation: [f32; 2],
        mask: ImageViewMut<'_, u8>,
    ) -> Result<(), FixationError> {
        self.segment_excluding(edges, fixation, &[], mask)
    }

    /// As [`segment`](Self::segment), with points known to lie outside the region (features of
    /// other bodies): the contour passes between the fixation and each of them, at least
    /// [`FixationParams::exclusion_px`] short of it along the rays that pass within that
    /// distance of it. Mishra et al. take the image border as the only known outside; where
    /// the edges between two bodies are weak (alike textures), the contour otherwise runs on
    /// into the neighbour. Points within `exclusion_px` plus half a working pixel of the
    /// smallest contour radius (`min_radius_px` rounded up to whole working pixels) cannot be
    /// kept out and do not constrain it, nor do points that are not finite.
    ///
    /// # Errors
    /// As [`segment`](Self::segment).
    pub fn segment_excluding(
        &mut self,
        edges: &EdgeMap,
        fixation: [f32; 2],
        outside: &[[f32; 2]],
        mut mask: ImageViewMut<'_, u8>,
    ) -> Result<(), FixationError> {
        check_inputs(edges, core::slice::from_ref(&fixation), &mask)?;
        mask.fill(0);
        self.contour_into(edges, fixation, outside);
        self.fill(&mut mask);
        Ok(())
    }

    /// Segments around `fixation` and sets the pixels inside the contour to 1 in `mask`, leaving
    /// the others as they are (to accumulate regions).
    ///
    /// # Errors
    /// As [`segment`](Self::segment).
    pub fn segment_or(
        &mut self,
        edges: &EdgeMap,
        fixation: [f32; 2],
        mut mask: ImageViewMut<'_, u8>,
    ) -> Result<(), FixationError> {
        check_inputs(edges, core::slice::from_ref(&fixation), &mask)?;
        self.contour_into(edges, fixation, &[]);
        self.fill(&mut mask);
        Ok(())
    }

    /// The union of the segmentations around all `fixations` (paper 000: the fixation points are
    /// the features of one rigid-body cluster): `mask` becomes 1 inside any of the contours, 0
    /// elsewhere. [`contour_px`](Self::contour_px) is then the last fixation's contour.
    ///
    /// # Errors
    /// As [`segment`](Self::segment), with the index of the first fixation outside the image;
    /// the mask is not touched then.
    pub fn segment_union(
        &mut self,
        edges: &EdgeMap,
        fixations: &[[f32; 2]],
        mut mask: ImageViewMut<'_, u8>,
    ) -> Result<(), FixationError> {
        check_inputs(edges, fixations, &mask)?;
        mask.fill(0);
        for &f in fixations {
            self.contour_into(edges, f, &[]);
            self.fill(&mut mask);
        }
        Ok(())
    }

    /// Sizes the buffers for `edges`' level (allocating only when they grow).
    fn prepare(&mut self, edges: &EdgeMap) -> Grid {
        let scale = 1usize << edges.level;
        let s = scale as f32;
        let grid = Grid {
            scale,
            j_min: (ceilf(self.params.min_radius_px / s) as usize).max(1),
            j_max: (ceilf(self.params.max_radius_px / s) as usize).max(1),
        };
        // `max_radius_px > min_radius_px` makes `j_max >= j_min`.
        let grid = Grid {
            j_max: grid.j_max.max(grid.j_min),
            ..grid
        };
        if self.grid != Some(grid) {
            let n = self.params.angles;
            let k = self.params.max_step_bins;
            self.cost.resize(n * grid.stride(), 0.0);
            self.edge.resize(n * grid.stride(), 0.0);
            // Pads stay infinite: sweeps write only the states.
            self.table.clear();
            self.table.resize(
                n * UNROLLED_TURNS_HALVES / 2 * (grid.states() + 2 * k),
                f32::INFINITY,
            );
            // Each polygon edge crosses at most its height + 1 rows; between neighbouring angles
            // the radius moves at most K + 1 bins (K, and the sub-bin refinement), so the heights
            // sum to at most N (K + 1) scale plus the circumference at the largest radius.
            let r_most = self.params.max_radius_px + 2.0 * s;
            let most = n * ((k + 1) * scale + 1) + ceilf(core::f32::consts::TAU * r_most) as usize;
            self.crossings
                .reserve(most.saturating_sub(self.crossings.len()));
            self.grid = Some(grid);
        }
        grid
    }

    /// The contour around a (checked) fixation into `contour` and `vertices`, keeping the
    /// `outside` points out.
    fn contour_into(&mut self, edges: &EdgeMap, fixation: [f32; 2], outside: &[[f32; 2]]) {
        let grid = self.prepare(edges);
        self.polar_edges(edges, &grid, fixation);
        self.costs(&grid, self.params.radius_prior);
        self.keep_out(&grid, fixation, outside);
        self.search(&grid);
        self.contour_from_path(&grid, fixation);
    }

    /// The closed path of least cost into `path` (see the module docs).
    fn search(&mut self, grid: &Grid) {
        let n = self.params.angles;
        let k = self.params.max_step_bins;
        let states = grid.states();
        let width = states + 2 * k;
        let unrolled = n * UNROLLED_TURNS_HALVES / 2;
        // Pass 1: free start, 1.5 turns; the anchor is the state where the path passes θ = 0
        // the second time.
        self.sweep(grid, None, unrolled);
        let last = &self.table[(unrolled - 1) * width + k..][..states];
        let mut state = argmin(last);
        for t in (n + 1..unrolled).rev() {
            state = self.step_back(grid, t, state);
        }
        let anchor = state;
        // Pass 2: closed, from the anchor back to it.
        self.sweep(grid, Some(anchor), n);
        let pen = self.penalties();
        let last = &self.table[(n - 1) * width..][..width];
        // State anchor + q − K at the last angle, stepping to the anchor at angle 0 (pads are
        // infinite, and staying wins ties).
        let mut best = (last[anchor + k], anchor);
        for (q, &p) in pen.iter().enumerate().take(2 * k + 1) {
            let v = last[anchor + q] + p;
            if v < best.0 {
                best = (v, (anchor + q).saturating_sub(k));
            }
        }
        self.path.clear();
        self.path.resize(n, 0);
        let mut state = best.1;
        for t in (0..n).rev() {
            self.path[t] = state as u16;
            if t > 0 {
                state = self.step_back(grid, t, state);
            }
        }
    }

    /// Costs `1 − e (1 − λ (1 − j / j_max))` of the polar edge samples.
    fn costs(&mut self, grid: &Grid, prior: f32) {
        let stride = grid.stride();
        let inv_jmax = 1.0 / grid.j_max as f32;
        for (erow, crow) in self
            .edge
            .chunks_exact(stride)
            .zip(self.cost.chunks_exact_mut(stride))
        {
            for (q, (&e, c)) in erow.iter().zip(crow.iter_mut()).enumerate() {
                let j = (grid.j_min + q - 1) as f32;
                *c = 1.0 - e * (1.0 - prior * (1.0 - j * inv_jmax));
            }
        }
    }

    /// Adds [`BLOCKED`] to the cost of every radius bin that could put the contour at or beyond
    /// `r − ρ` (half a bin of sub-bin refinement included) along the rays within `ρ / r`
    /// (`ρ` = `exclusion_px`) of the direction of an outside point at distance `r`, widened to
    /// the angles that bracket that range. Between two such rays the polygon's edge is a
    /// chord inside the circle of radius `r − ρ`, so no point within `ρ` of the outside point
    /// is inside (for `ρ < r`, the rays through such a point lie within `asin(ρ / r)`, hence
    /// within the bracket, of its direction only up to `ρ / r ≈ asin(ρ / r)`; the tests hold
    /// the point's own pixel out).
    fn keep_out(&mut self, grid: &Grid, fixation: [f32; 2], outside: &[[f32; 2]]) {
        let n = self.params.angles;
        let stride = grid.stride();
        let s = grid.scale as f32;
        let rho = self.params.exclusion_px;
        let step = core::f32::consts::TAU / n as f32;
        // The contour never reaches beyond `(j_max + ½) s`.
        let reach = (grid.j_max as f32 + 0.5) * s + rho;
        for p in outside {
            let (dx, dy) = (p[0] - fixation[0], p[1] - fixation[1]);
            let r = sqrtf(dx * dx + dy * dy);
            if r.is_nan() || r > reach {
                continue;
            }
            // The first bin whose refined radius (`(j ± ½) s`) can reach `r − ρ`. The smallest
            // bin must stay free, else every radius of these angles costs the same.
            let j = ceilf((r - rho) / s - 0.5);
            if j <= grid.j_min as f32 {
                continue;
            }
            // `r > ρ + 1.5 s` now, so `half < 1` and the casts below are exact.
            let theta = atan2f(dy, dx) / step;
            let half = rho / r / step;
            let (lo, hi) = (floorf(theta - half) as i64, ceilf(theta + half) as i64);
            // Bin j sits at `q = j − j_min + 1`.
            let q0 = (j as usize + 1 - grid.j_min).min(stride);
            let n_i = n as i64;
            for i in lo..=hi {
                let col = i.rem_euclid(n_i) as usize;
                for c in &mut self.cost[col * stride + q0..(col + 1) * stride] {
                    *c += BLOCKED;
                }
            }
        }
    }

    /// `pen[q] = μ |q − K|` for the `2K + 1` steps.
    fn penalties(&self) -> [f32; 2 * MAX_STEP_BINS + 1] {
        let k = self.params.max_step_bins;
        let mut pen = [f32::INFINITY; 2 * MAX_STEP_BINS + 1];
        for (q, p) in pen.iter_mut().enumerate().take(2 * k + 1) {
            *p = self.params.step_cost * q.abs_diff(k) as f32;
        }
        pen
    }

    /// Polar edge samples `p |cos φ|` of bins `j_min − 1 ..= j_max + 1` at every angle, bilinear
    /// in the edge tensor (zero outside the working image).
    fn polar_edges(&mut self, edges: &EdgeMap, grid: &Grid, fixation: [f32; 2]) {
        let (ww, wh) = edges.work;
        let pw = ww + 2;
        let s = grid.scale as f32;
        // Working coordinates of the fixation, then shifted by the zero ring of the tensor.
        let fx = (fixation[0] + 0.5) / s - 0.5 + 1.0;
        let fy = (fixation[1] + 0.5) / s - 0.5 + 1.0;
        let (x_end, y_end) = ((ww + 1) as f32, (wh + 1) as f32);
        let stride = grid.stride();
        let tensor = &edges.tensor;
        let inv_one = 1.0 / TENSOR_ONE;
        for (dir, row) in self.dirs.iter().zip(self.edge.chunks_exact_mut(stride)) {
            let [c, sn] = *dir;
            let (wxx, wxy, wyy) = (c * c, c * sn, sn * sn);
            for (q, out) in row.iter_mut().enumerate() {
                let j = (grid.j_min + q - 1) as f32;
                let (x, y) = (fx + j * c, fy + j * sn);
                let e = if x >= 0.0 && y >= 0.0 && x < x_end && y < y_end {
                    // Non-negative, so truncation is the floor.
                    let (x0, y0) = (x as usize, y as usize);
                    let (ax, ay) = (x - x0 as f32, y - y0 as f32);
                    let i00 = y0 * pw + x0;
                    let (t00, t01, t10, t11) = (
                        &tensor[i00],
                        &tensor[i00 + 1],
                        &tensor[i00 + pw],
                        &tensor[i00 + pw + 1],
                    );
                    let (w00, w01, w10, w11) = (
                        (1.0 - ax) * (1.0 - ay),
                        ax * (1.0 - ay),
                        (1.0 - ax) * ay,
                        ax * ay,
                    );
                    let mut t = [0.0f32; 3];
                    for (k, v) in t.iter_mut().enumerate() {
                        *v = w00 * f32::from(t00[k])
                            + w01 * f32::from(t01[k])
                            + w10 * f32::from(t10[k])
                            + w11 * f32::from(t11[k]);
                    }
                    t[0] * wxx + t[1] * wxy + t[2] * wyy
                } else {
                    0.0
                };
                *out = e;
            }
            // `rᵀ(p² P)r = p² cos²φ`; its root in a separate loop, which vectorises.
            for v in row.iter_mut() {
                *v = sqrtf(if *v > 0.0 { *v * inv_one } else { 0.0 });
            }
        }
    }

    /// One forward sweep over `columns` angles (angle `t mod angles`) from angle 0, starting free
    /// (`anchor = None`) or at one state, into rows `0..columns` of `table`.
    fn sweep(&mut self, grid: &Grid, anchor: Option<usize>, columns: usize) {
        let k = self.params.max_step_bins;
        let n = self.params.angles;
        let states = grid.states();
        let width = states + 2 * k;
        let stride = grid.stride();
        let pen = self.penalties();
        let pen = &pen[..2 * k + 1];
        let first = &self.cost[1..1 + states];
        let row0 = &mut self.table[k..k + states];
        match anchor {
            None => row0.copy_from_slice(first),
            Some(a) => {
                row0.fill(f32::INFINITY);
                row0[a] = first[a];
            }
        }
        for t in 1..columns {
            let col = t % n;
            let c = &self.cost[col * stride + 1..col * stride + 1 + states];
            let (done, rest) = self.table.split_at_mut(t * width);
            let prev = &done[(t - 1) * width..];
            let cur = &mut rest[k..k + states];
            // Staying first, then the other steps, a whole row at a time (branch-free minima that
            // the compiler vectorises).
            cur.copy_from_slice(&prev[k..k + states]);
            for (q, &p) in pen.iter().enumerate() {
                if q == k {
                    continue;
                }
                for (best, &v) in cur.iter_mut().zip(&prev[q..q + states]) {
                    let v = v + p;
                    *best = if v < *best { v } else { *best };
                }
            }
            for (out, &cs) in cur.iter_mut().zip(c) {
                *out += cs;
            }
        }
    }

    /// The state at angle `t − 1` the optimal path to `state` at `t` came from (the forward
    /// sweep's choice: staying unless a step is strictly cheaper, the first such step in order).
    fn step_back(&self, grid: &Grid, t: usize, state: usize) -> usize {
        let k = self.params.max_step_bins;
        let width = grid.states() + 2 * k;
        let pen = self.penalties();
        let prev = &self.table[(t - 1) * width + state..][..2 * k + 1];
        let mut best = (prev[k], k);
        for (q, (&v, &p)) in prev.iter().zip(&pen).enumerate() {
            let v = v + p;
            if q != k && v < best.0 {
                best = (v, q);
            }
        }
        // Infinite pads are never cheaper, so the step stays in range.
        (state + best.1).saturating_sub(k).min(grid.states() - 1)
    }

    /// Radii (sub-bin parabola refinement) and polygon of the contour in input pixels.
    fn contour_from_path(&mut self, grid: &Grid, fixation: [f32; 2]) {
        let stride = grid.stride();
        let s = grid.scale as f32;
        let min_r = self.params.min_radius_px;
        self.contour.clear();
        self.vertices.clear();
        for (i, (&state, dir)) in self.path.iter().zip(&self.dirs).enumerate() {
            let state = usize::from(state);
            let row = &self.cost[i * stride..(i + 1) * stride];
            // Bin j_min + state sits at q = state + 1.
            let (cm, c0, cp) = (row[state], row[state + 1], row[state + 2]);
            let curv = cm - 2.0 * c0 + cp;
            let delta = if curv > 0.0 {
                (0.5 * (cm - cp) / curv).clamp(-0.5, 0.5)
            } else {
                0.0
            };
            let r = (((grid.j_min + state) as f32 + delta) * s).max(min_r);
            self.contour.push(r);
            self.vertices
                .push([fixation[0] + r * dir[0], fixation[1] + r * dir[1]]);
        }
    }

    /// Sets the pixels whose centres are inside the contour polygon to 1 (even–odd scanlines
    /// from an edge table; the polygon is star-shaped around the fixation, hence simple).
    fn fill(&mut self, mask: &mut ImageViewMut<'_, u8>) {
        let (w, h) = (mask.width(), mask.height());
        let n = self.vertices.len();
        self.crossings.clear();
        for i in 0..n {
            let a = self.vertices[i];
            let b = self.vertices[if i + 1 == n { 0 } else { i + 1 }];
            // Rows y with min <= y < max cross this edge (half-open, so a vertex on a row counts
            // once).
            let (lo, hi) = if a[1] <= b[1] {
                (a[1], b[1])
            } else {
                (b[1], a[1])
            };
            let y0 = ceilf(lo).max(0.0);
            let y1 = ceilf(hi).min(h as f32);
            if y0 >= y1 {
                continue;
            }
            let slope = (b[0] - a[0]) / (b[1] - a[1]);
            for y in y0 as u32..y1 as u32 {
                let x = a[0] + (y as f32 - a[1]) * slope;
                self.crossings.push((y, x));
            }
        }
        self.crossings
            .sort_unstable_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));
        let mut rest = &self.crossings[..];
        while let Some(&(y, _)) = rest.first() {
            let len = rest.iter().take_while(|c| c.0 == y).count();
            let (on_row, next) = rest.split_at(len);
            rest = next;
            let Some(row) = mask.row_mut(y as usize) else {
                continue;
            };
            // Rows have an even number of crossings (the half-open rule counts a vertex once).
            for pair in on_row.chunks_exact(2) {
                let xs = ceilf(pair[0].1).clamp(0.0, w as f32) as usize;
                let xe = ceilf(pair[1].1).clamp(0.0, w as f32) as usize;
                if xs < xe {
                    row[xs..xe].fill(1);
                }
            }
        }
    }
}

/// The cost added to a radius bin that would take an outside point in: more than any contour
/// of unblocked bins costs (at most `angles · (1 + μ K)`).
const BLOCKED: f32 = 1.0e5;

/// `⌊x⌋` from [`ceilf`].
fn floorf(x: f32) -> f32 {
    -ceilf(-x)
}

/// Index of the smallest value (the first of equal ones).
fn argmin(v: &[f32]) -> usize {
    let mut best = (f32::INFINITY, 0);
    for (i, &x) in v.iter().enumerate() {
        if x < best.0 {
            best = (x, i);
        }
    }
    best.1
}

/// Checks the edge map, the mask size and that every fixation is finite and inside the image.
fn check_inputs(
    edges: &EdgeMap,
    fixations: &[[f32; 2]],
    mask: &ImageViewMut<'_, u8>,
) -> Result<(), FixationError> {
    let (w, h) = edges.size;
    if w == 0 || h == 0 {
        return Err(FixationError::EmptyImage);
    }
    if (mask.width(), mask.height()) != (w, h) {
        return Err(FixationError::MaskSize {
            image: (w, h),
            mask: (mask.width(), mask.height()),
        });
    }
    for (index, f) in fixations.iter().enumerate() {
        let inside = |v: f32, n: usize| v > -0.5 && v < n as f32 - 0.5;
        if !(inside(f[0], w) && inside(f[1], h)) {
            return Err(FixationError::FixationOutside {
                index,
                fixation: *f,
                image: (w, h),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use alloc::vec;
    use std::println;

    /// xorshift64*: deterministic noise without a dependency.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        /// Uniform in `[-a, a]`.
        fn noise(&mut self, a: i32) -> i32 {
            (self.next() % (2 * a as u64 + 1)) as i32 - a
        }
    }

    /// A `w × h` scene: `paint(x, y)` colours the objects (`None` is background `bg`), plus
    /// uniform noise of ± `noise` per channel.
    fn render(
        w: usize,
        h: usize,
        bg: Rgb8,
        noise: i32,
        seed: u64,
        paint: impl Fn(f32, f32) -> Option<Rgb8>,
    ) -> Vec<Rgb8> {
        let mut rng = Rng(seed | 1);
        (0..w * h)
            .map(|i| {
                let c = paint((i % w) as f32, (i / w) as f32).unwrap_or(bg);
                c.map(|v| (i32::from(v) + rng.noise(noise)).clamp(0, 255) as u8)
            })
            .collect()
    }

    fn truth(w: usize, h: usize, inside: impl Fn(f32, f32) -> bool) -> Vec<u8> {
        (0..w * h)
            .map(|i| u8::from(inside((i % w) as f32, (i / w) as f32)))
            .collect()
    }

    fn iou(mask: &[u8], truth: &[u8]) -> f32 {
        let inter = mask
            .iter()
            .zip(truth)
            .filter(|(&m, &t)| m != 0 && t != 0)
            .count();
        let union = mask
            .iter()
            .zip(truth)
            .filter(|(&m, &t)| m != 0 || t != 0)
            .count();
        inter as f32 / union.max(1) as f32
    }

    fn disc(cx: f32, cy: f32, r: f32) -> impl Fn(f32, f32) -> bool {
        move |x, y| (x - cx) * (x - cx) + (y - cy) * (y - cy) < r * r
    }

    fn rect(x0: f32, y0: f32, x1: f32, y1: f32) -> impl Fn(f32, f32) -> bool {
        move |x, y| x >= x0 && x < x1 && y >= y0 && y < y1
    }

    /// The mask of the union of the segmentations around `fixations`.
    fn segment_with(
        rgb: &[Rgb8],
        w: usize,
        h: usize,
        ep: &EdgeParams,
        fp: &FixationParams,
        fixations: &[[f32; 2]],
    ) -> Vec<u8> {
        let edges = EdgeMap::compute(ImageView::new(w, h, w, rgb).unwrap(), ep).unwrap();
        let mut seg = FixationSegmenter::new(*fp).unwrap();
        let mut mask = vec![7u8; w * h];
        seg.segment_union(
            &edges,
            fixations,
            ImageViewMut::new(w, h, w, &mut mask).unwrap(),
        )
        .unwrap();
        mask
    }

    fn segment_default(rgb: &[Rgb8], w: usize, h: usize, fixations: &[[f32; 2]]) -> Vec<u8> {
        segment_with(
            rgb,
            w,
            h,
            &EdgeParams::default(),
            &FixationParams::default(),
            fixations,
        )
    }

    /// Fraction of `region`'s pixels that are in the mask.
    fn covered(mask: &[u8], region: &[u8]) -> f32 {
        let n = region.iter().filter(|&&r| r != 0).count();
        let hit = mask
            .iter()
            .zip(region)
            .filter(|(&m, &r)| m != 0 && r != 0)
            .count();
        hit as f32 / n.max(1) as f32
    }

    /// 160×120: a red disc of radius 36 on blue, ±12 noise per channel.
    fn disc_scene() -> (usize, usize, Vec<Rgb8>, Vec<u8>) {
        let (w, h) = (160, 120);
        let inside = disc(78.3, 61.7, 36.0);
        let rgb = render(w, h, [70, 110, 170], 12, 7, |x, y| {
            inside(x, y).then_some([190, 70, 60])
        });
        (w, h, rgb, truth(w, h, &inside))
    }

    /// 160×120: a 90×60 rectangle (corners seen at 34° from its centre) on a horizontal ramp.
    fn rect_scene() -> (usize, usize, Vec<Rgb8>, Vec<u8>) {
        let (w, h) = (160, 120);
        let inside = rect(35.0, 30.0, 125.0, 90.0);
        let rgb = render(w, h, [0, 0, 0], 10, 9, |x, y| {
            Some(if inside(x, y) {
                [230, 180, 40]
            } else {
                [60 + (x / 4.0) as u8, 80, 120]
            })
        });
        (w, h, rgb, truth(w, h, &inside))
    }

    /// 200×120: a 60×60 square A and a disc B of radius 28, `gap` px apart, on grey.
    fn two_objects(gap: f32) -> (usize, usize, Vec<Rgb8>, Vec<u8>, Vec<u8>) {
        let (w, h) = (200, 120);
        let a = rect(30.0, 30.0, 90.0, 90.0);
        let b = disc(90.0 + gap + 28.0, 60.0, 28.0);
        let rgb = render(w, h, [90, 90, 90], 10, 5, |x, y| {
            if a(x, y) {
                Some([200, 80, 60])
            } else if b(x, y) {
                Some([60, 180, 90])
            } else {
                None
            }
        });
        (w, h, rgb, truth(w, h, &a), truth(w, h, &b))
    }

    /// 200×160: a 120×120 square with a 20 px checker of two colours on plain green.
    fn checker_scene() -> (usize, usize, Vec<Rgb8>, Vec<u8>) {
        let (w, h) = (200, 160);
        let sq = rect(40.0, 20.0, 160.0, 140.0);
        let rgb = render(w, h, [100, 160, 100], 8, 3, |x, y| {
            sq(x, y).then(|| {
                if ((x as usize - 40) / 20 + (y as usize - 20) / 20).is_multiple_of(2) {
                    [220, 200, 60]
                } else {
                    [60, 40, 140]
                }
            })
        });
        (w, h, rgb, truth(w, h, &sq))
    }

    #[test]
    fn disc_and_rectangle_are_found_from_inside() {
        let (w, h, rgb, t) = disc_scene();
        for f in [[84.0, 55.0], [78.0, 62.0], [66.0, 75.0]] {
            let got = iou(&segment_default(&rgb, w, h, &[f]), &t);
            println!("disc from {f:?}: IoU {got:.3}");
            assert!(got >= 0.9, "disc from {f:?}: IoU {got}");
        }
        let (w, h, rgb, t) = rect_scene();
        for f in [[80.0, 60.0], [50.0, 45.0], [110.0, 80.0]] {
            let got = iou(&segment_default(&rgb, w, h, &[f]), &t);
            println!("rectangle from {f:?}: IoU {got:.3}");
            assert!(got >= 0.9, "rectangle from {f:?}: IoU {got}");
        }
    }

    #[test]
    fn full_resolution_and_non_maximum_suppression_work_too() {
        let (w, h, rgb, t) = disc_scene();
        for (level, nms) in [(0, false), (0, true), (1, true), (2, false)] {
            let ep = EdgeParams {
                level,
                non_max_suppression: nms,
                ..EdgeParams::default()
            };
            let got = iou(
                &segment_with(&rgb, w, h, &ep, &FixationParams::default(), &[[84.0, 55.0]]),
                &t,
            );
            println!("disc, level {level}, nms {nms}: IoU {got:.3}");
            assert!(got >= 0.9, "level {level}, nms {nms}: IoU {got}");
        }
    }

    #[test]
    fn fixation_near_the_border_still_works() {
        let (w, h, rgb, t) = disc_scene();
        // 6 and 4 px inside the boundary (centre (78.3, 61.7), radius 36).
        for f in [[108.3, 61.7], [78.3, 29.7], [53.0, 86.0]] {
            let got = iou(&segment_default(&rgb, w, h, &[f]), &t);
            println!("disc near the border from {f:?}: IoU {got:.3}");
            assert!(got >= 0.9, "disc near the border from {f:?}: IoU {got}");
        }
        let (w, h, rgb, t) = rect_scene();
        // 5 px from a side, and 5 px from both sides at a corner.
        for f in [[120.0, 60.0], [80.0, 35.0], [40.0, 35.0]] {
            let got = iou(&segment_default(&rgb, w, h, &[f]), &t);
            println!("rectangle near the border from {f:?}: IoU {got:.3}");
            assert!(
                got >= 0.9,
                "rectangle near the border from {f:?}: IoU {got}"
            );
        }
    }

    #[test]
    fn neighbouring_objects_do_not_leak_into_each_other() {
        for gap in [12.0, 0.0] {
            let (w, h, rgb, ta, tb) = two_objects(gap);
            // The centre of A, 5 px from its side facing B, and A's corner next to B.
            for f in [[62.0, 57.0], [85.0, 40.0], [86.0, 60.0], [35.0, 35.0]] {
                let mask = segment_default(&rgb, w, h, &[f]);
                let (got, leak) = (iou(&mask, &ta), covered(&mask, &tb));
                println!("gap {gap}, from {f:?}: IoU with A {got:.3}, share of B {leak:.3}");
                assert!(got >= 0.85, "gap {gap}, from {f:?}: IoU {got}");
                assert!(leak < 0.02, "gap {gap}, from {f:?}: {leak} of B");
            }
            // And from inside B.
            let mask = segment_default(&rgb, w, h, &[[90.0 + gap + 30.0, 62.0]]);
            let (got, leak) = (iou(&mask, &tb), covered(&mask, &ta));
            println!("gap {gap}, from B: IoU with B {got:.3}, share of A {leak:.3}");
            assert!(got >= 0.85 && leak < 0.02, "gap {gap}: B {got}, A {leak}");
        }
    }

    #[test]
    fn textured_object_from_single_fixations_and_their_union() {
        let (w, h, rgb, t) = checker_scene();
        // Cell centres, cell corners and a point next to the square's corner, as tracked features
        // would be.
        let fixations = [
            [95.0, 75.0],
            [52.0, 128.0],
            [140.0, 35.0],
            [70.0, 60.0],
            [100.0, 80.0],
            [120.0, 120.0],
        ];
        let outside: Vec<u8> = t.iter().map(|&v| u8::from(v == 0)).collect();
        for f in fixations {
            let mask = segment_default(&rgb, w, h, &[f]);
            let (got, leak) = (iou(&mask, &t), covered(&mask, &outside));
            println!("checker from {f:?}: IoU {got:.3}, share of the background {leak:.4}");
            // A single fixation may stop at checker lines inside, but never leaks out.
            assert!(leak < 0.01, "checker from {f:?}: {leak} of the background");
        }
        let mask = segment_default(&rgb, w, h, &fixations);
        let got = iou(&mask, &t);
        println!(
            "checker, union of {} fixations: IoU {got:.3}",
            fixations.len()
        );
        assert!(got >= 0.8, "union: IoU {got}");
    }

    #[test]
    fn radius_prior_trades_texture_against_neighbours() {
        let strong = FixationParams {
            radius_prior: 0.6,
            ..FixationParams::default()
        };
        let ep = EdgeParams::default();
        let (w, h, rgb, t) = checker_scene();
        let got = iou(&segment_with(&rgb, w, h, &ep, &strong, &[[95.0, 75.0]]), &t);
        println!("checker from one fixation, prior 0.6: IoU {got:.3}");
        assert!(got >= 0.9, "checker, prior 0.6: IoU {got}");
        let (w, h, rgb, ta, tb) = two_objects(0.0);
        let mask = segment_with(&rgb, w, h, &ep, &strong, &[[85.0, 40.0]]);
        let (got, leak) = (iou(&mask, &ta), covered(&mask, &tb));
        println!(
            "touching neighbour 5 px away, prior 0.6: IoU with A {got:.3}, share of B {leak:.3}"
        );
        assert!(
            leak > 0.5,
            "the stronger prior takes in the neighbour: {leak}"
        );
    }

    /// Cost of the segmenter's closed path (edge costs, steps and the step back to angle 0).
    fn path_cost(seg: &FixationSegmenter, grid: &Grid) -> f32 {
        let stride = grid.stride();
        let n = seg.path.len();
        let mut total = 0.0;
        for i in 0..n {
            let s = usize::from(seg.path[i]);
            let next = usize::from(seg.path[(i + 1) % n]);
            assert!(s.abs_diff(next) <= seg.params.max_step_bins, "slope at {i}");
            total += seg.cost[i * stride + s + 1] + seg.params.step_cost * s.abs_diff(next) as f32;
        }
        total
    }

    #[test]
    fn anchored_search_matches_the_search_over_all_anchors() {
        let scenes = [disc_scene(), rect_scene(), checker_scene()];
        let fixations = [
            [84.0, 55.0],
            [108.3, 61.7],
            [40.0, 35.0],
            [95.0, 75.0],
            [52.0, 128.0],
            [5.0, 5.0],
        ];
        let (mut exact, mut worst) = (0, 0.0f32);
        let mut runs = 0;
        for (w, h, rgb, _) in &scenes {
            let edges = EdgeMap::compute(
                ImageView::new(*w, *h, *w, rgb).unwrap(),
                &EdgeParams::default(),
            )
            .unwrap();
            let mut seg = FixationSegmenter::new(FixationParams::default()).unwrap();
            for &f in &fixations {
                if f[0] >= *w as f32 - 0.5 || f[1] >= *h as f32 - 0.5 {
                    continue;
                }
                let grid = seg.prepare(&edges);
                seg.polar_edges(&edges, &grid, f);
                seg.costs(&grid, seg.params.radius_prior);
                seg.search(&grid);
                let found = path_cost(&seg, &grid);
                // Every anchor: the closed sweep from it, closed back to it.
                let (k, states, n) = (seg.params.max_step_bins, grid.states(), seg.params.angles);
                let width = states + 2 * k;
                let mut best = f32::INFINITY;
                for a in 0..states {
                    seg.sweep(&grid, Some(a), n);
                    let last = &seg.table[(n - 1) * width..][..width];
                    for q in 0..=2 * k {
                        let v = last[a + q] + seg.params.step_cost * q.abs_diff(k) as f32;
                        best = best.min(v);
                    }
                }
                let rel = (found - best) / best;
                assert!(rel >= -1e-5, "the oracle is exhaustive: {found} < {best}");
                worst = worst.max(rel);
                exact += usize::from(rel <= 1e-5);
                runs += 1;
            }
        }
        println!(
            "anchored search optimal in {exact} of {runs} runs, worst excess {:.4} %",
            100.0 * worst
        );
        assert!(worst < 0.01, "anchored search {worst} above the optimum");
    }

    #[test]
    fn union_is_the_or_of_single_segmentations() {
        let (w, h, rgb, _) = checker_scene();
        let edges = EdgeMap::compute(
            ImageView::new(w, h, w, &rgb).unwrap(),
            &EdgeParams::default(),
        )
        .unwrap();
        let mut seg = FixationSegmenter::new(FixationParams::default()).unwrap();
        let fixations = [[95.0, 75.0], [52.0, 128.0], [10.0, 10.0]];
        let mut expect = vec![0u8; w * h];
        let mut one = vec![0u8; w * h];
        for &f in &fixations {
            seg.segment(&edges, f, ImageViewMut::new(w, h, w, &mut one).unwrap())
                .unwrap();
            for (e, &o) in expect.iter_mut().zip(&one) {
                *e |= o;
            }
        }
        let mut union = vec![5u8; w * h];
        seg.segment_union(
            &edges,
            &fixations,
            ImageViewMut::new(w, h, w, &mut union).unwrap(),
        )
        .unwrap();
        assert_eq!(union, expect);
        // `segment_or` sets the inside to 1 and leaves the rest alone.
        let mut acc = vec![0u8; w * h];
        acc[0] = 9;
        seg.segment_or(
            &edges,
            fixations[0],
            ImageViewMut::new(w, h, w, &mut acc).unwrap(),
        )
        .unwrap();
        seg.segment(
            &edges,
            fixations[0],
            ImageViewMut::new(w, h, w, &mut one).unwrap(),
        )
        .unwrap();
        assert_eq!(acc[0], 9);
        assert!(acc[1..].iter().zip(&one[1..]).all(|(&a, &o)| a == o));
        assert_eq!(seg.contour_px().len(), FixationParams::default().angles);
    }

    #[test]
    fn edge_map_strength_is_a_probability_on_edges() {
        let (w, h, rgb, _) = disc_scene();
        let edges = EdgeMap::compute(
            ImageView::new(w, h, w, &rgb).unwrap(),
            &EdgeParams::default(),
        )
        .unwrap();
        assert_eq!(edges.image_size(), (160, 120));
        assert_eq!(edges.working_size(), (80, 60));
        assert_eq!(edges.level(), 1);
        let p = edges.strength();
        assert!(p.iter().all(|&v| (0.0..1.0).contains(&v)));
        // On the boundary (radius 36 px = 18 working px) and far from it.
        let at = |x: usize, y: usize| p[y * 80 + x];
        let (cx, cy) = ((78.3f32 + 0.5) / 2.0 - 0.5, (61.7f32 + 0.5) / 2.0 - 0.5);
        let on = at((cx + 18.0).round() as usize, cy.round() as usize);
        assert!(on > 0.9, "edge probability on the boundary: {on}");
        assert!(at(cx as usize, cy as usize) < 0.2);
        assert!(at(5, 5) < 0.2);
        // Odd sizes round up; updating in place equals computing afresh; a strided view works.
        let mut padded = vec![[0u8; 3]; 161 * 120];
        for y in 0..120 {
            padded[y * 161..y * 161 + 160].copy_from_slice(&rgb[y * 160..(y + 1) * 160]);
        }
        let mut map = EdgeMap::compute(
            ImageView::new(9, 7, 9, &rgb[..63]).unwrap(),
            &EdgeParams {
                level: 2,
                ..EdgeParams::default()
            },
        )
        .unwrap();
        assert_eq!(map.working_size(), (3, 2));
        map.update(
            ImageView::new(160, 120, 161, &padded).unwrap(),
            &EdgeParams::default(),
        )
        .unwrap();
        assert_eq!(map.strength(), edges.strength());
    }

    #[test]
    fn errors_are_reported_and_leave_the_mask_alone() {
        let (w, h, rgb, _) = disc_scene();
        let view = ImageView::new(w, h, w, &rgb).unwrap();
        let edges = EdgeMap::compute(view, &EdgeParams::default()).unwrap();
        let mut seg = FixationSegmenter::new(FixationParams::default()).unwrap();
        let mut mask = vec![3u8; w * h];
        for f in [
            [-0.5, 10.0],
            [10.0, -0.6],
            [159.5, 10.0],
            [10.0, 119.5],
            [f32::NAN, 10.0],
            [10.0, f32::INFINITY],
        ] {
            let got = seg.segment(&edges, f, ImageViewMut::new(w, h, w, &mut mask).unwrap());
            assert!(
                matches!(got, Err(FixationError::FixationOutside { index: 0, .. })),
                "{f:?}: {got:?}"
            );
        }
        let got = seg.segment_union(
            &edges,
            &[[10.0, 10.0], [10.0, 10.0], [200.0, 10.0]],
            ImageViewMut::new(w, h, w, &mut mask).unwrap(),
        );
        assert!(matches!(
            got,
            Err(FixationError::FixationOutside { index: 2, .. })
        ));
        // The pixel-area limits themselves are inside.
        let mut ok = vec![0u8; w * h];
        seg.segment_union(
            &edges,
            &[[-0.49, -0.49], [159.49, 119.49]],
            ImageViewMut::new(w, h, w, &mut ok).unwrap(),
        )
        .unwrap();
        assert!(ok[0] == 1 && ok[w * h - 1] == 1);
        // Outside points that are not finite, or on the fixation, constrain nothing.
        let mut plain = vec![0u8; w * h];
        seg.segment(
            &edges,
            [78.0, 62.0],
            ImageViewMut::new(w, h, w, &mut plain).unwrap(),
        )
        .unwrap();
        seg.segment_excluding(
            &edges,
            [78.0, 62.0],
            &[
                [f32::NAN, 10.0],
                [10.0, f32::INFINITY],
                [f32::NEG_INFINITY, f32::NAN],
                [78.0, 62.0],
            ],
            ImageViewMut::new(w, h, w, &mut ok).unwrap(),
        )
        .unwrap();
        assert_eq!(ok, plain);
        let mut small = vec![3u8; 10 * 10];
        assert_eq!(
            seg.segment(
                &edges,
                [5.0, 5.0],
                ImageViewMut::new(10, 10, 10, &mut small).unwrap()
            ),
            Err(FixationError::MaskSize {
                image: (160, 120),
                mask: (10, 10)
            })
        );
        assert_eq!(
            seg.segment(
                &EdgeMap::new(),
                [5.0, 5.0],
                ImageViewMut::new(10, 10, 10, &mut small).unwrap()
            ),
            Err(FixationError::EmptyImage)
        );
        assert!(mask.iter().all(|&m| m == 3) && small.iter().all(|&m| m == 3));
        assert_eq!(
            EdgeMap::compute(
                ImageView::new(0, 5, 0, &rgb[..0]).unwrap(),
                &EdgeParams::default()
            )
            .err(),
            Some(FixationError::EmptyImage)
        );
        let mut map = edges.clone();
        assert_eq!(
            map.update(
                ImageView::new(5, 0, 5, &rgb[..0]).unwrap(),
                &EdgeParams::default()
            ),
            Err(FixationError::EmptyImage)
        );
        assert_eq!(map.strength().len(), 0);
        let d = EdgeParams::default();
        for (bad, field) in [
            (
                EdgeParams {
                    level: MAX_EDGE_LEVEL + 1,
                    ..d
                },
                "level",
            ),
            (
                EdgeParams {
                    sigma_px: f32::NAN,
                    ..d
                },
                "sigma_px",
            ),
            (
                EdgeParams {
                    sigma_px: -1.0,
                    ..d
                },
                "sigma_px",
            ),
            (
                EdgeParams {
                    sigma_px: 100.0,
                    ..d
                },
                "sigma_px",
            ),
            (
                EdgeParams {
                    contrast_half: 0.0,
                    ..d
                },
                "contrast_half",
            ),
            (
                EdgeParams {
                    contrast_half: f32::INFINITY,
                    ..d
                },
                "contrast_half",
            ),
        ] {
            assert_eq!(
                EdgeMap::compute(view, &bad).err(),
                Some(FixationError::BadParams { field }),
                "{bad:?}"
            );
        }
        let d = FixationParams::default();
        for (bad, field) in [
            (
                FixationParams {
                    max_radius_px: f32::NAN,
                    ..d
                },
                "max_radius_px",
            ),
            (
                FixationParams {
                    max_radius_px: 1.5,
                    ..d
                },
                "max_radius_px",
            ),
            (
                FixationParams {
                    max_radius_px: 1e6,
                    ..d
                },
                "max_radius_px",
            ),
            (
                FixationParams {
                    min_radius_px: 0.5,
                    ..d
                },
                "min_radius_px",
            ),
            (
                FixationParams {
                    min_radius_px: f32::INFINITY,
                    ..d
                },
                "min_radius_px",
            ),
            (
                FixationParams {
                    angles: MIN_ANGLES - 1,
                    ..d
                },
                "angles",
            ),
            (
                FixationParams {
                    angles: MAX_ANGLES + 1,
                    ..d
                },
                "angles",
            ),
            (
                FixationParams {
                    max_step_bins: 0,
                    ..d
                },
                "max_step_bins",
            ),
            (
                FixationParams {
                    max_step_bins: MAX_STEP_BINS + 1,
                    ..d
                },
                "max_step_bins",
            ),
            (
                FixationParams {
                    step_cost: -0.1,
                    ..d
                },
                "step_cost",
            ),
            (
                FixationParams {
                    step_cost: f32::NAN,
                    ..d
                },
                "step_cost",
            ),
            (
                FixationParams {
                    radius_prior: -1.0,
                    ..d
                },
                "radius_prior",
            ),
            (
                FixationParams {
                    radius_prior: 1.5,
                    ..d
                },
                "radius_prior",
            ),
            (
                FixationParams {
                    exclusion_px: -1.0,
                    ..d
                },
                "exclusion_px",
            ),
            (
                FixationParams {
                    exclusion_px: f32::INFINITY,
                    ..d
                },
                "exclusion_px",
            ),
            (
                FixationParams {
                    radius_prior: f32::NAN,
                    ..d
                },
                "radius_prior",
            ),
        ] {
            assert_eq!(
                FixationSegmenter::new(bad).err(),
                Some(FixationError::BadParams { field }),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn errors_display() {
        use std::string::ToString;
        let e = FixationError::FixationOutside {
            index: 3,
            fixation: [-2.0, 5.5],
            image: (64, 48),
        };
        assert_eq!(
            e.to_string(),
            "fixation point 3 at (-2, 5.5) is not inside the 64x48 image"
        );
        assert_eq!(
            FixationError::BadParams { field: "angles" }.to_string(),
            "fixation segmentation parameter `angles` is out of range"
        );
    }

    /// Two touching rectangles of one colour: a fixation in the left one takes in the right one
    /// too; with features of the right one given as outside points, the contour keeps off it.
    #[test]
    fn outside_points_keep_the_contour_off_a_like_neighbour() {
        let (w, h) = (200, 120);
        let a = rect(30.0, 30.0, 90.0, 90.0);
        let b = rect(90.0, 30.0, 150.0, 90.0);
        let rgb = render(w, h, [90, 90, 90], 8, 11, |x, y| {
            (a(x, y) || b(x, y)).then_some([200, 80, 60])
        });
        let (ta, tb) = (truth(w, h, &a), truth(w, h, &b));
        let edges = EdgeMap::compute(
            ImageView::new(w, h, w, &rgb).unwrap(),
            &EdgeParams::default(),
        )
        .unwrap();
        let mut seg = FixationSegmenter::new(FixationParams::default()).unwrap();
        let f = [60.0, 60.0];
        let mut mask = vec![0u8; w * h];
        seg.segment(&edges, f, ImageViewMut::new(w, h, w, &mut mask).unwrap())
            .unwrap();
        let (in_a, in_b) = (covered(&mask, &ta), covered(&mask, &tb));
        println!("alone: A {in_a:.3}, B {in_b:.3}");
        assert!(in_a > 0.9 && in_b > 0.8, "A {in_a}, B {in_b}");
        let outside: Vec<[f32; 2]> = (0..4)
            .flat_map(|i| (0..4).map(move |j| [100.0 + 12.0 * i as f32, 38.0 + 14.0 * j as f32]))
            .collect();
        seg.segment_excluding(
            &edges,
            f,
            &outside,
            ImageViewMut::new(w, h, w, &mut mask).unwrap(),
        )
        .unwrap();
        let (in_a, in_b) = (covered(&mask, &ta), covered(&mask, &tb));
        println!("with B's points outside: A {in_a:.3}, B {in_b:.3}");
        assert!(in_a > 0.9 && in_b < 0.25, "A {in_a}, B {in_b}");
        for p in &outside {
            assert_eq!(mask[p[1] as usize * w + p[0] as usize], 0, "{p:?}");
        }
        // No outside points: the same as `segment`.
        let mut plain = vec![0u8; w * h];
        seg.segment(&edges, f, ImageViewMut::new(w, h, w, &mut plain).unwrap())
            .unwrap();
        seg.segment_excluding(
            &edges,
            f,
            &[],
            ImageViewMut::new(w, h, w, &mut mask).unwrap(),
        )
        .unwrap();
        assert_eq!(mask, plain);
    }

    /// The proptests' scene: a red disc somewhere on the left of a blue `w × h` image, ±`noise`,
    /// and its edge map at `level`.
    fn disc_edges(w: usize, h: usize, seed: u64, noise: i32, level: usize) -> EdgeMap {
        let obj = disc(seed as f32 % 40.0, 20.0, 12.0);
        let rgb = render(w, h, [40, 90, 200], noise, seed, |x, y| {
            obj(x, y).then_some([250, 60, 30])
        });
        EdgeMap::compute(
            ImageView::new(w, h, w, &rgb).unwrap(),
            &EdgeParams {
                level,
                ..EdgeParams::default()
            },
        )
        .unwrap()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Whatever the scene, the fixation and the outside points: the fixation's pixel is in
        /// the mask and the pixel of every outside point that can be kept out (beyond the
        /// smallest contour radius plus `exclusion_px` and half a working pixel) is not.
        #[test]
        fn outside_points_stay_outside(
            w in 8usize..90,
            h in 8usize..70,
            fx in 0.0f32..1.0,
            fy in 0.0f32..1.0,
            seed in 0u64..1000,
            level in 0usize..3,
            max_radius in 3.0f32..60.0,
            rho in 1.0f32..6.0,
            noise in 0i32..60,
            points in proptest::collection::vec((0.0f32..1.0, 0.0f32..1.0), 0..10),
        ) {
            let edges = disc_edges(w, h, seed, noise, level);
            let params = FixationParams {
                max_radius_px: max_radius,
                exclusion_px: rho,
                ..FixationParams::default()
            };
            let mut seg = FixationSegmenter::new(params).unwrap();
            let at = |u: f32, v: f32| [u * (w as f32 - 0.002) - 0.499, v * (h as f32 - 0.002) - 0.499];
            let f = at(fx, fy);
            let outside: Vec<[f32; 2]> = points.iter().map(|&(u, v)| at(u, v)).collect();
            let mut mask = vec![9u8; w * h];
            seg.segment_excluding(&edges, f, &outside, ImageViewMut::new(w, h, w, &mut mask).unwrap()).unwrap();
            let pixel = |p: [f32; 2]| libm::floorf(p[1] + 0.5) as usize * w + libm::floorf(p[0] + 0.5) as usize;
            proptest::prop_assert_eq!(mask[pixel(f)], 1);
            let s = (1usize << level) as f32;
            let smallest = (libm::ceilf(params.min_radius_px / s).max(1.0) + 0.5) * s;
            for p in &outside {
                let r = ((p[0] - f[0]).powi(2) + (p[1] - f[1]).powi(2)).sqrt();
                if r - rho > smallest {
                    proptest::prop_assert_eq!(mask[pixel(*p)], 0, "{:?} at {} px", p, r);
                }
            }
        }

        /// Whatever the scene and the fixation: the fixation's pixel is in the mask, the mask is 0
        /// or 1, nothing is set farther than the largest radius, and the padding of a strided mask
        /// is untouched.
        #[test]
        fn mask_holds_the_fixation_and_stays_in_bounds(
            w in 1usize..70,
            h in 1usize..50,
            fx in 0.0f32..1.0,
            fy in 0.0f32..1.0,
            seed in 0u64..1000,
            level in 0usize..3,
            max_radius in 3.0f32..60.0,
            noise in 0i32..60,
        ) {
            let edges = disc_edges(w, h, seed, noise, level);
            let params = FixationParams { max_radius_px: max_radius, ..FixationParams::default() };
            let mut seg = FixationSegmenter::new(params).unwrap();
            // Anywhere in the pixel area (-0.5, n - 0.5): from -0.499 to n - 0.501 (not
            // `fx * n - 0.499`, which reaches n - 0.499 as `fx` nears 1).
            let f = [
                fx * (w as f32 - 0.002) - 0.499,
                fy * (h as f32 - 0.002) - 0.499,
            ];
            let stride = w + 3;
            let mut mask = vec![9u8; (h - 1) * stride + w + 2];
            seg.segment(&edges, f, ImageViewMut::new(w, h, stride, &mut mask).unwrap()).unwrap();
            let (px, py) = (libm::floorf(f[0] + 0.5) as usize, libm::floorf(f[1] + 0.5) as usize);
            proptest::prop_assert_eq!(mask[py * stride + px], 1);
            for (i, &m) in mask.iter().enumerate() {
                let (x, y) = (i % stride, i / stride);
                if x >= w || y >= h {
                    proptest::prop_assert_eq!(m, 9, "padding at {}", i);
                } else {
                    proptest::prop_assert!(m <= 1);
                    let d2 = (x as f32 - f[0]).powi(2) + (y as f32 - f[1]).powi(2);
                    let r = max_radius + 2.0 * (1 << level) as f32;
                    proptest::prop_assert!(m == 0 || d2 <= r * r, "({}, {}) set, {} from the fixation", x, y, d2.sqrt());
                }
            }
            for &r in seg.contour_px() {
                proptest::prop_assert!(r >= params.min_radius_px && r.is_finite());
            }
        }
    }
}
