//! Object appearance and shape from a top view (Willimon et al., paper 002): 8×8×8 RGB colour
//! histograms compared by normalised histogram intersection, the object's mask against a uniform
//! table, Zhang–Suen thinning to a skeleton, the skeleton's end points and junctions, and the PCA
//! ellipse of a point set.
//!
//! - [`ColorHistogram`]: each channel quantised to 8 levels (`value >> 5`), 512 bins, normalised to
//!   sum 1, so [`ColorHistogram::intersection`] (Swain & Ballard's `Σ min(a, b)`) lies in `[0, 1]`
//!   and is 1 only for equal colour distributions.
//! - [`object_mask`]: the table's colour is the per-channel median of a ring of
//!   [`MaskParams::border_px`] pixels along the image border (a median, so an object reaching into
//!   the ring does not move it); a pixel is object when its RGB distance from that colour exceeds
//!   [`MaskParams::min_color_distance`]; the largest 8-connected component is kept and its holes
//!   (background not 4-connected to the image border) are filled.
//! - [`Skeletonizer`]: Zhang & Suen's parallel thinning (CACM 1984): two sub-iterations, each
//!   deleting, at once, every foreground pixel `P1` with `2 ≤ B(P1) ≤ 6` foreground neighbours,
//!   exactly one `0 → 1` transition `A(P1) = 1` around the ring `P2..P9` (N, NE, E, SE, S, SW, W,
//!   NW), and `P2·P4·P6 = P4·P6·P8 = 0` (first) or `P2·P4·P8 = P2·P6·P8 = 0` (second). One change:
//!   the pixels a sub-iteration marks are deleted one after another, each only if it is still a
//!   simple point (Yokoi's 8-connectivity number is 1) after the deletions before it, so the 2×2
//!   squares and 2-pixel-wide diagonals the original erases completely keep a pixel. Deleting a
//!   simple point keeps the number of 8-connected components and of holes, which the proptests
//!   check.
//!   (Re-testing the whole Zhang–Suen condition instead would keep pixels whose `B` fell below 2
//!   mid-pass, and those grow into spurious branches.) The one-after-another order can leave a
//!   2×2 block where the parallel pass would have thinned it; a last pass deletes simple points of
//!   such blocks. Pixels outside the image count as background.
//! - [`end_points`] (skeleton pixels with one neighbour, or two adjacent ones) are the paper's
//!   extremities and push candidates; [`junctions`] (pixels where three or more branches meet,
//!   grouped when they touch) are its candidate revolute joints.
//! - [`pca_ellipse`]: mean and covariance of a point set, axes along the covariance's
//!   eigenvectors with half-lengths of `ELLIPSE_SIGMAS` standard deviations.
//! - [`ObjectDescriptor`], [`match_matrix`], [`best_matches`]: the object database's match of a
//!   query against learned objects by histogram, revolute joints and extremities.
//!
//! # Example
//! ```
//! use vision_core::image::ImageView;
//! use vision_core::shape::{end_points, Skeletonizer};
//! // A 30×7 bar, 5 px thick, inside a 40×11 image.
//! let (w, h) = (40, 11);
//! let mask: Vec<u8> = (0..w * h)
//!     .map(|i| u8::from((5..35).contains(&(i % w)) && (3..8).contains(&(i / w))))
//!     .collect();
//! let skeleton = Skeletonizer::new()
//!     .skeletonize(ImageView::new(w, h, w, &mask).unwrap())
//!     .unwrap();
//! let ends = end_points(skeleton.view());
//! assert_eq!(ends.len(), 2);
//! assert!(ends.iter().all(|&[_, y]| y == 5)); // on the bar's middle row
//! ```

use core::fmt;

use alloc::vec;
use alloc::vec::Vec;

use crate::image::{Image, ImageError, ImageView, Rgb8};
use crate::math::sqrt;

/// Quantisation levels per colour channel of [`ColorHistogram`] (the paper's 8).
pub const HIST_LEVELS: usize = 8;
/// Bins of a [`ColorHistogram`]: `HIST_LEVELS³`.
pub const HIST_BINS: usize = HIST_LEVELS * HIST_LEVELS * HIST_LEVELS;
/// Right shift from a `u8` channel value to its level (`256 / 8 = 2⁵`).
const LEVEL_SHIFT: u32 = 5;
/// Half-axis of a [`pca_ellipse`] in standard deviations along that axis.
pub const ELLIPSE_SIGMAS: f64 = 2.0;

/// Why a shape operation cannot run on its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ShapeError {
    /// An image argument is not valid (size, stride, buffer).
    Image(ImageError),
    /// The mask (or the masked part of the image) has no pixel.
    EmptyMask,
    /// The image is too small for the border ring the table colour is estimated from.
    ImageTooSmall {
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
        /// Smallest width and height the parameters allow.
        min: usize,
    },
    /// The object touches all four image borders: the border ring is not table, so the table
    /// colour (and the object's outline) cannot be told.
    FillsView,
    /// The largest object component has fewer pixels than [`MaskParams::min_area_px`].
    TooSmall {
        /// Pixels of the largest component.
        area: usize,
        /// The required minimum.
        min: usize,
    },
    /// A parameter is out of its documented range.
    BadParam {
        /// The parameter's name.
        name: &'static str,
    },
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Image(e) => write!(f, "{e}"),
            Self::EmptyMask => write!(f, "the mask has no object pixel"),
            Self::ImageTooSmall { width, height, min } => write!(
                f,
                "image {width}x{height} is too small for the table border ring (needs at least {min}x{min})"
            ),
            Self::FillsView => write!(
                f,
                "the object touches all four image borders, so the table around it is not visible"
            ),
            Self::TooSmall { area, min } => write!(
                f,
                "the largest object component has {area} pixels, fewer than the minimum {min}"
            ),
            Self::BadParam { name } => write!(f, "shape parameter `{name}` is out of range"),
        }
    }
}

impl core::error::Error for ShapeError {}

impl From<ImageError> for ShapeError {
    fn from(e: ImageError) -> Self {
        Self::Image(e)
    }
}

/// Checks that two views have the same size.
fn check_same_size<A: Copy, B: Copy>(
    a: &ImageView<'_, A>,
    b: &ImageView<'_, B>,
) -> Result<(), ShapeError> {
    if a.width() != b.width() || a.height() != b.height() {
        return Err(ShapeError::Image(ImageError::SizeMismatch {
            src: (a.width(), a.height()),
            dst: (b.width(), b.height()),
        }));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Colour histograms

/// A normalised 8×8×8 RGB histogram: bin `(r >> 5)·64 + (g >> 5)·8 + (b >> 5)` holds the fraction
/// of the counted pixels with that colour.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorHistogram {
    bins: [f32; HIST_BINS],
}

impl ColorHistogram {
    /// The bin of one colour.
    #[inline]
    #[must_use]
    pub fn bin_of(c: Rgb8) -> usize {
        let l = |v: u8| usize::from(v >> LEVEL_SHIFT);
        (l(c[0]) * HIST_LEVELS + l(c[1])) * HIST_LEVELS + l(c[2])
    }

    /// The histogram of the pixels of `rgb` where `mask` is non-zero.
    ///
    /// # Errors
    /// [`ShapeError::Image`] when the sizes differ, [`ShapeError::EmptyMask`] when no pixel is
    /// masked.
    pub fn from_masked(
        rgb: ImageView<'_, Rgb8>,
        mask: ImageView<'_, u8>,
    ) -> Result<Self, ShapeError> {
        check_same_size(&rgb, &mask)?;
        let mut counts = [0u32; HIST_BINS];
        let mut n = 0u64;
        for (rgb_row, mask_row) in rgb.rows().zip(mask.rows()) {
            for (&c, &m) in rgb_row.iter().zip(mask_row) {
                if m != 0 {
                    counts[Self::bin_of(c)] += 1;
                    n += 1;
                }
            }
        }
        if n == 0 {
            return Err(ShapeError::EmptyMask);
        }
        let mut bins = [0.0f32; HIST_BINS];
        for (b, &c) in bins.iter_mut().zip(&counts) {
            *b = (f64::from(c) / n as f64) as f32;
        }
        Ok(Self { bins })
    }

    /// The bins, each the fraction of pixels in it (they sum to 1).
    #[inline]
    #[must_use]
    pub fn bins(&self) -> &[f32; HIST_BINS] {
        &self.bins
    }

    /// Normalised histogram intersection `Σ min(aᵢ, bᵢ)`, in `[0, 1]`; symmetric, 1 for equal
    /// histograms, 0 for histograms sharing no bin.
    #[must_use]
    pub fn intersection(&self, other: &Self) -> f32 {
        let s: f64 = self
            .bins
            .iter()
            .zip(&other.bins)
            .map(|(&a, &b)| f64::from(a.min(b)))
            .sum();
        (s.clamp(0.0, 1.0)) as f32
    }
}

// ---------------------------------------------------------------------------------------------
// Connected components

/// Labels the 8-connected components of the non-zero pixels of `mask`: `labels[y·w + x]` is
/// `0` for background and `1..=n` for the components (numbered in raster order of their first
/// pixel); returns `n`. `labels` is resized to `w·h`.
pub fn label_components_8(mask: ImageView<'_, u8>, labels: &mut Vec<u32>) -> usize {
    label_components(mask, labels, true, |m| m != 0)
}

/// Component labelling over the pixels where `inside(value)`, 8- or 4-connected.
fn label_components(
    mask: ImageView<'_, u8>,
    labels: &mut Vec<u32>,
    eight: bool,
    inside: impl Fn(u8) -> bool,
) -> usize {
    let (w, h) = (mask.width(), mask.height());
    labels.clear();
    labels.resize(w * h, 0);
    let is_in = |x: usize, y: usize| mask.get(x, y).is_some_and(&inside);
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut n = 0u32;
    for y in 0..h {
        for x in 0..w {
            if labels[y * w + x] != 0 || !is_in(x, y) {
                continue;
            }
            n += 1;
            labels[y * w + x] = n;
            stack.push((x, y));
            while let Some((cx, cy)) = stack.pop() {
                for (dx, dy) in NEIGHBOURS_8 {
                    if !eight && dx != 0 && dy != 0 {
                        continue;
                    }
                    let (Some(nx), Some(ny)) =
                        (cx.checked_add_signed(dx), cy.checked_add_signed(dy))
                    else {
                        continue;
                    };
                    if nx < w && ny < h && labels[ny * w + nx] == 0 && is_in(nx, ny) {
                        labels[ny * w + nx] = n;
                        stack.push((nx, ny));
                    }
                }
            }
        }
    }
    n as usize
}

/// The ring `P2..P9` of Zhang & Suen as `(dx, dy)`: N, NE, E, SE, S, SW, W, NW.
const NEIGHBOURS_8: [(isize, isize); 8] = [
    (0, -1),
    (1, -1),
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
];

// ---------------------------------------------------------------------------------------------
// Object mask

/// Parameters of [`object_mask`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskParams {
    /// Width of the border ring the table colour is estimated from, px; `>= 1` (default 4).
    pub border_px: usize,
    /// A pixel is object when its Euclidean RGB distance (channels `0..=255`) from the table colour
    /// exceeds this; finite, `> 0` (default 45: above the shading of a plain table under one light
    /// and the rendering noise, below the contrast of coloured or dark objects).
    pub min_color_distance: f32,
    /// Fewest pixels the largest component may have (default 20: a one-pixel speck is not an object).
    pub min_area_px: usize,
    /// Fill the holes of the kept component (default true: a skeleton of a solid outline has no
    /// loops from texture or highlights).
    pub fill_holes: bool,
}

impl Default for MaskParams {
    fn default() -> Self {
        Self {
            border_px: 4,
            min_color_distance: 45.0,
            min_area_px: 20,
            fill_holes: true,
        }
    }
}

/// An object's mask on the table: `mask` is 1 on the object, 0 elsewhere.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectMask {
    /// 1 on the object, 0 on the table, same size as the image.
    pub mask: Image<u8>,
    /// The table colour the object was told from.
    pub table_color: Rgb8,
    /// Object pixels.
    pub area: usize,
}

/// Per-channel median of the border ring of width `b`.
fn border_median(rgb: ImageView<'_, Rgb8>, b: usize) -> Rgb8 {
    let (w, h) = (rgb.width(), rgb.height());
    let mut hist = [[0u32; 256]; 3];
    let mut n = 0u32;
    for (y, row) in rgb.rows().enumerate() {
        for (x, c) in row.iter().enumerate() {
            if x < b || y < b || x + b >= w || y + b >= h {
                for ch in 0..3 {
                    hist[ch][usize::from(c[ch])] += 1;
                }
                n += 1;
            }
        }
    }
    let mut out = [0u8; 3];
    for ch in 0..3 {
        let mut acc = 0u32;
        for (v, &k) in hist[ch].iter().enumerate() {
            acc += k;
            if 2 * acc >= n {
                out[ch] = v as u8;
                break;
            }
        }
    }
    out
}

/// The object on a uniform table in `rgb` (see the module docs).
///
/// # Errors
/// [`ShapeError::BadParam`]; [`ShapeError::ImageTooSmall`] when the image is not larger than
/// twice the border ring; [`ShapeError::EmptyMask`] when no pixel differs from the table;
/// [`ShapeError::TooSmall`] when the largest component is below `min_area_px`;
/// [`ShapeError::FillsView`] when it touches all four borders.
pub fn object_mask(
    rgb: ImageView<'_, Rgb8>,
    params: &MaskParams,
) -> Result<ObjectMask, ShapeError> {
    if params.border_px == 0 {
        return Err(ShapeError::BadParam { name: "border_px" });
    }
    if !(params.min_color_distance.is_finite() && params.min_color_distance > 0.0) {
        return Err(ShapeError::BadParam {
            name: "min_color_distance",
        });
    }
    let (w, h) = (rgb.width(), rgb.height());
    let min = 2 * params.border_px + 1;
    if w < min || h < min {
        return Err(ShapeError::ImageTooSmall {
            width: w,
            height: h,
            min,
        });
    }
    let table = border_median(rgb, params.border_px);
    let t2 = f64::from(params.min_color_distance) * f64::from(params.min_color_distance);
    let mut raw = vec![0u8; w * h];
    for (y, row) in rgb.rows().enumerate() {
        for (x, c) in row.iter().enumerate() {
            let d2: f64 = (0..3)
                .map(|ch| {
                    let d = f64::from(c[ch]) - f64::from(table[ch]);
                    d * d
                })
                .sum();
            raw[y * w + x] = u8::from(d2 > t2);
        }
    }
    let raw_view = ImageView::new(w, h, w, &raw)?;
    let mut labels = Vec::new();
    let n = label_components_8(raw_view, &mut labels);
    if n == 0 {
        return Err(ShapeError::EmptyMask);
    }
    let mut sizes = vec![0usize; n + 1];
    for &l in &labels {
        sizes[l as usize] += 1;
    }
    sizes[0] = 0;
    let (best, &area) = sizes
        .iter()
        .enumerate()
        .max_by_key(|&(i, &s)| (s, core::cmp::Reverse(i)))
        .ok_or(ShapeError::EmptyMask)?;
    if area < params.min_area_px {
        return Err(ShapeError::TooSmall {
            area,
            min: params.min_area_px,
        });
    }
    let mut mask: Vec<u8> = labels
        .iter()
        .map(|&l| u8::from(l as usize == best))
        .collect();
    let (mut top, mut bottom, mut left, mut right) = (false, false, false, false);
    for x in 0..w {
        top |= mask[x] != 0;
        bottom |= mask[(h - 1) * w + x] != 0;
    }
    for y in 0..h {
        left |= mask[y * w] != 0;
        right |= mask[y * w + w - 1] != 0;
    }
    if top && bottom && left && right {
        return Err(ShapeError::FillsView);
    }
    if params.fill_holes {
        let view = ImageView::new(w, h, w, &mask)?;
        let mut bg = Vec::new();
        let nb = label_components(view, &mut bg, false, |m| m == 0);
        let mut outside = vec![false; nb + 1];
        for x in 0..w {
            outside[bg[x] as usize] = true;
            outside[bg[(h - 1) * w + x] as usize] = true;
        }
        for y in 0..h {
            outside[bg[y * w] as usize] = true;
            outside[bg[y * w + w - 1] as usize] = true;
        }
        for (m, &l) in mask.iter_mut().zip(&bg) {
            if l != 0 && !outside[l as usize] {
                *m = 1;
            }
        }
    }
    let area = mask.iter().filter(|&&m| m != 0).count();
    Ok(ObjectMask {
        mask: Image::from_vec(w, h, mask)?,
        table_color: table,
        area,
    })
}

// ---------------------------------------------------------------------------------------------
// Zhang–Suen thinning

/// Bit `k` of a neighbourhood code is ring pixel `P(k+2)` (see [`NEIGHBOURS_8`]).
const fn ring(code: u32, k: u32) -> u32 {
    (code >> (k % 8)) & 1
}

/// `A(P1)`: `0 → 1` transitions around the ring `P2, P3, ..., P9, P2`.
const fn transitions(code: u32) -> u32 {
    let mut a = 0;
    let mut k = 0;
    while k < 8 {
        if ring(code, k) == 0 && ring(code, k + 1) == 1 {
            a += 1;
        }
        k += 1;
    }
    a
}

/// Deletion tables of the two sub-iterations, indexed by the neighbourhood code.
const fn zhang_suen_lut(second: bool) -> [bool; 256] {
    let mut lut = [false; 256];
    let mut code = 0u32;
    while code < 256 {
        let b = code.count_ones();
        let (p2, p4, p6, p8) = (ring(code, 0), ring(code, 2), ring(code, 4), ring(code, 6));
        let (c, d) = if second {
            (p2 * p4 * p8, p2 * p6 * p8)
        } else {
            (p2 * p4 * p6, p4 * p6 * p8)
        };
        lut[code as usize] = b >= 2 && b <= 6 && transitions(code) == 1 && c == 0 && d == 0;
        code += 1;
    }
    lut
}

/// Deletion tables of the first and second sub-iteration.
const ZS_LUT: [[bool; 256]; 2] = [zhang_suen_lut(false), zhang_suen_lut(true)];
/// Yokoi's 8-connectivity number of a neighbourhood, `Σ over the edge neighbours k of
/// x̄ₖ − x̄ₖ·x̄ₖ₊₁·x̄ₖ₊₂` (`x̄ = 1 − x`, ring order): 1 exactly when deleting the centre changes
/// neither the 8-connected foreground nor the 4-connected background (a simple point).
const fn yokoi8(code: u32) -> u32 {
    let mut n = 0;
    let mut k = 0;
    while k < 8 {
        let (a, b, c) = (
            1 - ring(code, k),
            1 - ring(code, k + 1),
            1 - ring(code, k + 2),
        );
        n += a - a * b * c;
        k += 2;
    }
    n
}

/// Whether the centre of each neighbourhood code is a simple point.
const SIMPLE: [bool; 256] = {
    let mut t = [false; 256];
    let mut c = 0;
    while c < 256 {
        t[c] = yokoi8(c as u32) == 1;
        c += 1;
    }
    t
};

/// `A(P)` for every neighbourhood code.
const TRANSITIONS: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut c = 0;
    while c < 256 {
        t[c] = transitions(c as u32) as u8;
        c += 1;
    }
    t
};

/// Zhang–Suen thinning with its scratch buffers; skeletonizing again at a size it has seen
/// allocates nothing but the output.
#[derive(Debug, Clone, Default)]
pub struct Skeletonizer {
    /// The mask with a one-pixel background frame, `(w + 2) × (h + 2)`.
    padded: Vec<u8>,
    /// Pixels that may still be deleted (foreground with a background neighbour).
    candidates: Vec<u32>,
    /// Pixels marked in the current sub-iteration.
    marked: Vec<u32>,
    /// Whether a pixel is in `candidates`.
    queued: Vec<bool>,
}

impl Skeletonizer {
    /// A thinning state with no buffers yet.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The neighbourhood code of padded index `i` (stride `pw`).
    #[inline]
    fn code(p: &[u8], i: usize, pw: usize) -> usize {
        let n = [
            i - pw,
            i - pw + 1,
            i + 1,
            i + pw + 1,
            i + pw,
            i + pw - 1,
            i - 1,
            i - pw - 1,
        ];
        let mut c = 0usize;
        for (k, &j) in n.iter().enumerate() {
            c |= usize::from(p[j] != 0) << k;
        }
        c
    }

    /// Thins the non-zero pixels of `mask` into `out` (1 on the skeleton, 0 elsewhere; resized
    /// to `w·h`); returns the number of skeleton pixels. An empty mask gives an empty skeleton.
    ///
    /// # Errors
    /// [`ShapeError::Image`] when `w·h` (with the frame) overflows `u32` indexing.
    pub fn skeletonize_into(
        &mut self,
        mask: ImageView<'_, u8>,
        out: &mut Vec<u8>,
    ) -> Result<usize, ShapeError> {
        let (w, h) = (mask.width(), mask.height());
        let pw = w + 2;
        let len = pw.checked_mul(h + 2).ok_or(ImageError::SizeOverflow)?;
        if u32::try_from(len).is_err() {
            return Err(ImageError::SizeOverflow.into());
        }
        self.padded.clear();
        self.padded.resize(len, 0);
        for (y, row) in mask.rows().enumerate() {
            let dst = &mut self.padded[(y + 1) * pw + 1..(y + 1) * pw + 1 + w];
            for (d, &m) in dst.iter_mut().zip(row) {
                *d = u8::from(m != 0);
            }
        }
        self.queued.clear();
        self.queued.resize(len, false);
        self.candidates.clear();
        for y in 1..=h {
            for x in 1..=w {
                let i = y * pw + x;
                if self.padded[i] != 0 && Self::code(&self.padded, i, pw) != 0xff {
                    self.candidates.push(i as u32);
                    self.queued[i] = true;
                }
            }
        }
        loop {
            let mut changed = false;
            for lut in &ZS_LUT {
                let p = &mut self.padded;
                self.marked.clear();
                for &i in &self.candidates {
                    let i = i as usize;
                    if p[i] != 0 && lut[Self::code(p, i, pw)] {
                        self.marked.push(i as u32);
                    }
                }
                for &i in &self.marked {
                    let i = i as usize;
                    // Still a simple point after the deletions already made (see the module docs).
                    if !SIMPLE[Self::code(p, i, pw)] {
                        continue;
                    }
                    p[i] = 0;
                    changed = true;
                    for j in [
                        i - pw - 1,
                        i - pw,
                        i - pw + 1,
                        i - 1,
                        i + 1,
                        i + pw - 1,
                        i + pw,
                        i + pw + 1,
                    ] {
                        if p[j] != 0 && !self.queued[j] {
                            self.queued[j] = true;
                            self.candidates.push(j as u32);
                        }
                    }
                }
                self.candidates.retain(|&i| p[i as usize] != 0);
            }
            if !changed {
                break;
            }
        }
        self.thin_blocks(pw);
        out.clear();
        out.resize(w * h, 0);
        let mut n = 0;
        for y in 0..h {
            let src = &self.padded[(y + 1) * pw + 1..(y + 1) * pw + 1 + w];
            for (d, &s) in out[y * w..(y + 1) * w].iter_mut().zip(src) {
                *d = s;
                n += usize::from(s);
            }
        }
        Ok(n)
    }

    /// Deletes simple points of 2×2 blocks left by the one-after-another deletions, until no
    /// block has one (the skeleton is then one pixel wide wherever topology allows).
    fn thin_blocks(&mut self, pw: usize) {
        let p = &mut self.padded;
        let full =
            |p: &[u8], i: usize| p[i] != 0 && p[i + 1] != 0 && p[i + pw] != 0 && p[i + pw + 1] != 0;
        loop {
            let mut changed = false;
            for &i in &self.candidates {
                let i = i as usize;
                if p[i] == 0 {
                    continue;
                }
                let in_block =
                    full(p, i) || full(p, i - 1) || full(p, i - pw) || full(p, i - pw - 1);
                if in_block && SIMPLE[Self::code(p, i, pw)] {
                    p[i] = 0;
                    changed = true;
                }
            }
            self.candidates.retain(|&i| p[i as usize] != 0);
            if !changed {
                break;
            }
        }
    }

    /// Thins `mask` into a new image (see [`Skeletonizer::skeletonize_into`]).
    ///
    /// # Errors
    /// As [`Skeletonizer::skeletonize_into`].
    pub fn skeletonize(&mut self, mask: ImageView<'_, u8>) -> Result<Image<u8>, ShapeError> {
        let mut out = Vec::new();
        self.skeletonize_into(mask, &mut out)?;
        Ok(Image::from_vec(mask.width(), mask.height(), out)?)
    }
}

/// Neighbourhood code of `(x, y)` in `img` (outside = background).
fn code_at(img: ImageView<'_, u8>, x: usize, y: usize) -> usize {
    let mut c = 0;
    for (k, (dx, dy)) in NEIGHBOURS_8.iter().enumerate() {
        let on = match (x.checked_add_signed(*dx), y.checked_add_signed(*dy)) {
            (Some(nx), Some(ny)) => img.get(nx, ny).is_some_and(|v| v != 0),
            _ => false,
        };
        c |= usize::from(on) << k;
    }
    c
}

/// End points of a skeleton: pixels with one 8-neighbour, or two that touch each other (a
/// one-pixel spur's tip), as `[x, y]` in raster order. An isolated pixel is not an end point.
#[must_use]
pub fn end_points(skeleton: ImageView<'_, u8>) -> Vec<[usize; 2]> {
    let mut out = Vec::new();
    for y in 0..skeleton.height() {
        for x in 0..skeleton.width() {
            if skeleton.get(x, y).is_some_and(|v| v != 0) {
                let c = code_at(skeleton, x, y);
                let b = c.count_ones();
                if (b == 1 || b == 2) && TRANSITIONS[c] == 1 {
                    out.push([x, y]);
                }
            }
        }
    }
    out
}

/// A junction of skeleton branches: touching pixels where three or more branches meet.
#[derive(Debug, Clone, PartialEq)]
pub struct Junction {
    /// Mean of the junction's pixels, `[x, y]`.
    pub center: [f32; 2],
    /// The pixels, `[x, y]`.
    pub pixels: Vec<[usize; 2]>,
}

/// Junctions of a skeleton: pixels whose ring `P2..P9` has three or more separate runs of
/// skeleton pixels (`A(P) ≥ 3`), grouped into one junction when 8-connected, in raster order
/// of their first pixel.
#[must_use]
pub fn junctions(skeleton: ImageView<'_, u8>) -> Vec<Junction> {
    let (w, h) = (skeleton.width(), skeleton.height());
    let mut flag = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            if skeleton.get(x, y).is_some_and(|v| v != 0)
                && TRANSITIONS[code_at(skeleton, x, y)] >= 3
            {
                flag[y * w + x] = 1;
            }
        }
    }
    let Ok(view) = ImageView::new(w, h, w, &flag) else {
        return Vec::new();
    };
    let mut labels = Vec::new();
    let n = label_components_8(view, &mut labels);
    let mut out: Vec<Junction> = (0..n)
        .map(|_| Junction {
            center: [0.0; 2],
            pixels: Vec::new(),
        })
        .collect();
    for (i, &l) in labels.iter().enumerate() {
        if l != 0 {
            out[l as usize - 1].pixels.push([i % w, i / w]);
        }
    }
    for j in &mut out {
        let k = j.pixels.len() as f64;
        let sx: f64 = j.pixels.iter().map(|p| p[0] as f64).sum();
        let sy: f64 = j.pixels.iter().map(|p| p[1] as f64).sum();
        j.center = [(sx / k) as f32, (sy / k) as f32];
    }
    out
}

// ---------------------------------------------------------------------------------------------
// PCA ellipse

/// The PCA ellipse of a point set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Mean of the points.
    pub center: [f64; 2],
    /// Unit vector along the major axis (the covariance's larger eigenvalue), sign fixed so that
    /// its first non-zero component is positive.
    pub major_axis: [f64; 2],
    /// Half-length along the major axis: `ELLIPSE_SIGMAS` standard deviations.
    pub semi_major: f64,
    /// Half-length along the minor axis (perpendicular): `ELLIPSE_SIGMAS` standard deviations.
    pub semi_minor: f64,
}

impl Ellipse {
    /// The two ends of the major axis, `center ∓ semi_major · major_axis`.
    #[must_use]
    pub fn major_ends(&self) -> [[f64; 2]; 2] {
        let [cx, cy] = self.center;
        let [ax, ay] = self.major_axis;
        let s = self.semi_major;
        [[cx - s * ax, cy - s * ay], [cx + s * ax, cy + s * ay]]
    }
}

/// The PCA ellipse of `points` (population covariance); `None` for fewer than two points or a
/// non-finite coordinate.
#[must_use]
pub fn pca_ellipse(points: &[[f64; 2]]) -> Option<Ellipse> {
    if points.len() < 2
        || points
            .iter()
            .any(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return None;
    }
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        a += dx * dx;
        b += dx * dy;
        c += dy * dy;
    }
    let (a, b, c) = (a / n, b / n, c / n);
    let half_diff = 0.5 * (a - c);
    let r = sqrt(half_diff * half_diff + b * b);
    let mean = 0.5 * (a + c);
    let (l1, l2) = (mean + r, (mean - r).max(0.0));
    // Eigenvector of l1: (b, l1 - a) or (l1 - c, b), whichever is longer (the other can vanish).
    let (v1, v2) = ([b, l1 - a], [l1 - c, b]);
    let n1 = v1[0] * v1[0] + v1[1] * v1[1];
    let n2 = v2[0] * v2[0] + v2[1] * v2[1];
    let (v, nv) = if n1 >= n2 { (v1, n1) } else { (v2, n2) };
    let mut axis = if nv > 0.0 {
        let s = sqrt(nv);
        [v[0] / s, v[1] / s]
    } else {
        [1.0, 0.0] // isotropic: any direction is an eigenvector
    };
    if axis[0] < 0.0 || (axis[0] == 0.0 && axis[1] < 0.0) {
        axis = [-axis[0], -axis[1]];
    }
    Some(Ellipse {
        center: [mx, my],
        major_axis: axis,
        semi_major: ELLIPSE_SIGMAS * sqrt(l1),
        semi_minor: ELLIPSE_SIGMAS * sqrt(l2),
    })
}

// ---------------------------------------------------------------------------------------------
// Object database

/// Factor a match probability is multiplied by for each revolute joint or extremity the two
/// objects differ by. The paper combines histogram, joints and extremities into one probability
/// without giving the formula; this one keeps the histogram intersection's `[0, 1]` scale and
/// lets one structural difference outweigh a histogram that is only a little better.
pub const STRUCTURE_MISMATCH_FACTOR: f32 = 0.5;

/// What the object database keeps of an object (paper 002): its colour histogram, its revolute
/// joints and its extremities (the end points of its skeleton, pruned after interaction).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDescriptor {
    /// Colour histogram of the object's mask.
    pub histogram: ColorHistogram,
    /// Revolute joints found (0 from vision alone).
    pub revolute_joints: usize,
    /// Extremities: end points of the skeleton.
    pub extremities: usize,
    /// Pixels of the object's mask (`0`: unknown). Beyond the paper: a normalised histogram and
    /// the counts cannot tell a long sock from a short one of the same cloth; with the camera
    /// where it was when the database was learned, the area can.
    pub area_px: usize,
}

impl ObjectDescriptor {
    /// Probability that `self` and `other` are the same object: the histogram intersection times
    /// [`STRUCTURE_MISMATCH_FACTOR`] to the number of revolute joints and extremities they differ
    /// by, times the ratio of the smaller area to the larger (left out when either is unknown);
    /// in `[0, 1]`, symmetric.
    #[must_use]
    pub fn match_probability(&self, other: &Self) -> f32 {
        let diff = self.revolute_joints.abs_diff(other.revolute_joints)
            + self.extremities.abs_diff(other.extremities);
        let mut p = self.histogram.intersection(&other.histogram);
        let (a, b) = (
            self.area_px.min(other.area_px),
            self.area_px.max(other.area_px),
        );
        if a > 0 {
            p *= (a as f64 / b as f64) as f32;
        }
        for _ in 0..diff.min(64) {
            p *= STRUCTURE_MISMATCH_FACTOR;
        }
        p
    }
}

/// The match matrix of paper 002's Tables I–IV: row `q` holds the probability of query `q`
/// matching each database entry.
#[must_use]
pub fn match_matrix(queries: &[ObjectDescriptor], database: &[ObjectDescriptor]) -> Vec<Vec<f32>> {
    queries
        .iter()
        .map(|q| database.iter().map(|d| q.match_probability(d)).collect())
        .collect()
}

/// For each row of a match matrix, the column with the highest probability (the first of
/// equals), or `None` for an empty row.
#[must_use]
pub fn best_matches(matrix: &[Vec<f32>]) -> Vec<Option<usize>> {
    matrix
        .iter()
        .map(|row| {
            row.iter()
                .enumerate()
                .fold(None, |best: Option<(usize, f32)>, (j, &p)| match best {
                    Some((_, bp)) if bp >= p => best,
                    _ => Some((j, p)),
                })
                .map(|(j, _)| j)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;
    use proptest::prelude::*;

    /// A `w × h` mask from a predicate on `(x, y)`.
    fn mask_from(w: usize, h: usize, f: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        (0..w * h).map(|i| u8::from(f(i % w, i / w))).collect()
    }

    fn skel(w: usize, h: usize, m: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        Skeletonizer::new()
            .skeletonize_into(ImageView::new(w, h, w, m).unwrap(), &mut out)
            .unwrap();
        out
    }

    fn count_components(w: usize, h: usize, m: &[u8]) -> usize {
        let mut labels = Vec::new();
        label_components_8(ImageView::new(w, h, w, m).unwrap(), &mut labels)
    }

    /// No 2×2 block of skeleton pixels, except where every pixel of the block is needed (its
    /// neighbourhood code is not deletable in either sub-iteration and it is not a plain end).
    fn two_by_two_blocks(w: usize, h: usize, s: &[u8]) -> usize {
        let mut n = 0;
        for y in 0..h.saturating_sub(1) {
            for x in 0..w.saturating_sub(1) {
                if s[y * w + x] != 0
                    && s[y * w + x + 1] != 0
                    && s[(y + 1) * w + x] != 0
                    && s[(y + 1) * w + x + 1] != 0
                {
                    n += 1;
                }
            }
        }
        n
    }

    fn descriptor(colors: &[Rgb8], revolute_joints: usize, extremities: usize) -> ObjectDescriptor {
        let ones = vec![1u8; colors.len()];
        let n = colors.len();
        ObjectDescriptor {
            histogram: ColorHistogram::from_masked(
                ImageView::new(n, 1, n, colors).unwrap(),
                ImageView::new(n, 1, n, &ones).unwrap(),
            )
            .unwrap(),
            revolute_joints,
            extremities,
            area_px: 0,
        }
    }

    #[test]
    fn structure_tells_apart_objects_of_one_colour() {
        let brown = [[130u8, 85, 50]; 10];
        let (bear, dog) = (descriptor(&brown, 4, 5), descriptor(&brown, 5, 6));
        assert_eq!(bear.match_probability(&bear), 1.0);
        let p = bear.match_probability(&dog);
        assert_eq!(p, dog.match_probability(&bear));
        assert!((p - STRUCTURE_MISMATCH_FACTOR * STRUCTURE_MISMATCH_FACTOR).abs() < 1e-6);
        // A query of the bear, its colours a little off: still the bear, not the dog.
        let mut query_colors = brown.to_vec();
        query_colors[0] = [200, 160, 110];
        let q = descriptor(&query_colors, 4, 5);
        let green = descriptor(&[[60, 140, 60]; 10], 4, 5);
        let m = match_matrix(&[q.clone(), dog.clone()], &[bear, dog, green]);
        assert_eq!(m.len(), 2);
        assert!((m[0][0] - 0.9).abs() < 1e-6 && m[0][2] == 0.0);
        assert_eq!(best_matches(&m), vec![Some(0), Some(1)]);
        assert_eq!(best_matches(&match_matrix(&[q], &[])), vec![None]);
        assert_eq!(best_matches(&[vec![0.5, 0.5]]), vec![Some(0)]);
    }

    #[test]
    fn area_tells_apart_a_long_and_a_short_sock_of_one_cloth() {
        let grey = [[70u8, 70, 80]; 10];
        let long = ObjectDescriptor {
            area_px: 12_000,
            ..descriptor(&grey, 0, 2)
        };
        let short = ObjectDescriptor {
            area_px: 7_000,
            ..descriptor(&grey, 0, 2)
        };
        let query = ObjectDescriptor {
            area_px: 11_500,
            ..descriptor(&grey, 0, 2)
        };
        let p = query.match_probability(&long);
        assert!((p - 11_500.0 / 12_000.0).abs() < 1e-6, "{p}");
        assert!(query.match_probability(&short) < p);
        assert_eq!(p, long.match_probability(&query));
        // Unknown area: left out.
        let unknown = descriptor(&grey, 0, 2);
        assert_eq!(unknown.match_probability(&long), 1.0);
    }

    #[test]
    fn simple_point_table_matches_the_definition() {
        // Brute force on the 3×3 window: one 8-component of foreground ring pixels, and one
        // 4-component of background ring pixels touching the centre's 4-neighbours.
        for (code, &simple) in SIMPLE.iter().enumerate() {
            let mut win = [0u8; 9];
            for (k, (dx, dy)) in NEIGHBOURS_8.iter().enumerate() {
                win[((1 + dy) * 3 + 1 + dx) as usize] = u8::from(code >> k & 1 == 1);
            }
            let mut labels = Vec::new();
            let fg = label_components_8(ImageView::new(3, 3, 3, &win).unwrap(), &mut labels);
            win[4] = 1;
            label_components(
                ImageView::new(3, 3, 3, &win).unwrap(),
                &mut labels,
                false,
                |m| m == 0,
            );
            let mut bg: Vec<u32> = [1, 3, 5, 7]
                .iter()
                .map(|&i| labels[i])
                .filter(|&l| l != 0)
                .collect();
            bg.sort_unstable();
            bg.dedup();
            assert_eq!(simple, fg == 1 && bg.len() == 1, "code {code:08b}");
        }
    }

    #[test]
    fn histogram_is_normalised_and_intersection_is_symmetric() {
        let (w, h) = (10, 10);
        let rgb: Vec<Rgb8> = (0..w * h)
            .map(|i| {
                if i % w < 5 {
                    [250, 10, 10]
                } else {
                    [10, 10, 250]
                }
            })
            .collect();
        let all = vec![1u8; w * h];
        let left = mask_from(w, h, |x, _| x < 5);
        let v = ImageView::new(w, h, w, &rgb).unwrap();
        let ha = ColorHistogram::from_masked(v, ImageView::new(w, h, w, &all).unwrap()).unwrap();
        let hl = ColorHistogram::from_masked(v, ImageView::new(w, h, w, &left).unwrap()).unwrap();
        let sum: f32 = ha.bins().iter().sum();
        assert!((sum - 1.0).abs() < 1e-6);
        assert_eq!(ha.bins()[ColorHistogram::bin_of([250, 10, 10])], 0.5);
        assert_eq!(hl.bins()[ColorHistogram::bin_of([250, 10, 10])], 1.0);
        assert!((ha.intersection(&hl) - 0.5).abs() < 1e-6);
        assert!((hl.intersection(&ha) - 0.5).abs() < 1e-6);
        assert!((ha.intersection(&ha) - 1.0).abs() < 1e-6);
        let right = mask_from(w, h, |x, _| x >= 5);
        let hr = ColorHistogram::from_masked(v, ImageView::new(w, h, w, &right).unwrap()).unwrap();
        assert_eq!(hl.intersection(&hr), 0.0);
    }

    #[test]
    fn histogram_of_empty_mask_or_mismatched_size_is_an_error() {
        let rgb = vec![[0u8; 3]; 12];
        let none = vec![0u8; 12];
        let v = ImageView::new(4, 3, 4, &rgb).unwrap();
        assert_eq!(
            ColorHistogram::from_masked(v, ImageView::new(4, 3, 4, &none).unwrap()),
            Err(ShapeError::EmptyMask)
        );
        assert!(matches!(
            ColorHistogram::from_masked(v, ImageView::new(3, 4, 3, &none).unwrap()),
            Err(ShapeError::Image(ImageError::SizeMismatch { .. }))
        ));
    }

    /// A table of `table` colour with mild shading, an object drawn by `obj`.
    fn scene(
        w: usize,
        h: usize,
        table: Rgb8,
        obj: impl Fn(usize, usize) -> Option<Rgb8>,
    ) -> Vec<Rgb8> {
        (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                obj(x, y).unwrap_or_else(|| {
                    let s = ((x * 7 + y * 13) % 11) as u8; // +-10 of shading/noise
                    [table[0] - s, table[1] - s, table[2] - s]
                })
            })
            .collect()
    }

    #[test]
    fn object_mask_keeps_the_largest_component_and_fills_holes() {
        let (w, h) = (60, 40);
        let rgb = scene(w, h, [236, 236, 230], |x, y| {
            let ring = (10..40).contains(&x)
                && (8..30).contains(&y)
                && !((20..30).contains(&x) && (15..22).contains(&y));
            let speck = (50..53).contains(&x) && (5..8).contains(&y);
            // The hole shows a highlight of the object colour's complement: still a hole.
            (ring || speck).then_some([200, 40, 40])
        });
        let m = object_mask(
            ImageView::new(w, h, w, &rgb).unwrap(),
            &MaskParams::default(),
        )
        .unwrap();
        assert_eq!(m.area, 30 * 22);
        assert!(m
            .table_color
            .iter()
            .zip([236u8, 236, 230])
            .all(|(&a, b)| a.abs_diff(b) <= 10));
        for y in 0..h {
            for x in 0..w {
                let inside = (10..40).contains(&x) && (8..30).contains(&y);
                assert_eq!(m.mask.get(x, y), Some(u8::from(inside)), "({x}, {y})");
            }
        }
        let no_fill = MaskParams {
            fill_holes: false,
            ..MaskParams::default()
        };
        let m2 = object_mask(ImageView::new(w, h, w, &rgb).unwrap(), &no_fill).unwrap();
        assert_eq!(m2.area, 30 * 22 - 10 * 7);
    }

    #[test]
    fn object_mask_bad_inputs_give_errors() {
        let p = MaskParams::default();
        let (w, h) = (30, 20);
        let plain = scene(w, h, [236, 236, 230], |_, _| None);
        assert_eq!(
            object_mask(ImageView::new(w, h, w, &plain).unwrap(), &p),
            Err(ShapeError::EmptyMask)
        );
        let one_px = scene(w, h, [236, 236, 230], |x, y| {
            (x == 15 && y == 10).then_some([0, 0, 0])
        });
        assert_eq!(
            object_mask(ImageView::new(w, h, w, &one_px).unwrap(), &p),
            Err(ShapeError::TooSmall { area: 1, min: 20 })
        );
        // A cross reaching every border: the ring's median is still the table, but the object
        // touches all four borders.
        let cross = scene(w, h, [236, 236, 230], |x, y| {
            ((13..17).contains(&x) || (8..12).contains(&y)).then_some([20, 20, 200])
        });
        assert_eq!(
            object_mask(ImageView::new(w, h, w, &cross).unwrap(), &p),
            Err(ShapeError::FillsView)
        );
        let tiny = vec![[0u8; 3]; 8 * 8];
        assert_eq!(
            object_mask(ImageView::new(8, 8, 8, &tiny).unwrap(), &p),
            Err(ShapeError::ImageTooSmall {
                width: 8,
                height: 8,
                min: 9
            })
        );
        let bad = MaskParams {
            min_color_distance: f32::NAN,
            ..p
        };
        assert_eq!(
            object_mask(ImageView::new(w, h, w, &plain).unwrap(), &bad),
            Err(ShapeError::BadParam {
                name: "min_color_distance"
            })
        );
        assert!(ShapeError::FillsView
            .to_string()
            .contains("four image borders"));
    }

    #[test]
    fn bar_skeleton_is_its_middle_line_with_two_ends() {
        let (w, h) = (50, 15);
        let m = mask_from(w, h, |x, y| (5..45).contains(&x) && (4..11).contains(&y));
        let s = skel(w, h, &m);
        let v = ImageView::new(w, h, w, &s).unwrap();
        let px: Vec<[usize; 2]> = (0..w * h)
            .filter(|&i| s[i] != 0)
            .map(|i| [i % w, i / w])
            .collect();
        assert!(px.iter().all(|p| p[1] == 7), "{px:?}");
        assert!(px.len() >= 30, "{} pixels", px.len());
        let ends = end_points(v);
        assert_eq!(ends.len(), 2, "{ends:?}");
        assert!(ends[0][0] <= 9 && ends[1][0] >= 40, "{ends:?}");
        assert!(junctions(v).is_empty());
    }

    #[test]
    fn t_shape_has_three_ends_and_one_junction() {
        let (w, h) = (60, 50);
        let m = mask_from(w, h, |x, y| {
            ((5..55).contains(&x) && (5..12).contains(&y))
                || ((27..34).contains(&x) && (5..45).contains(&y))
        });
        let s = skel(w, h, &m);
        let v = ImageView::new(w, h, w, &s).unwrap();
        assert_eq!(end_points(v).len(), 3, "{:?}", end_points(v));
        let j = junctions(v);
        assert_eq!(j.len(), 1, "{j:?}");
        assert!(
            (j[0].center[0] - 30.0).abs() <= 2.0 && (j[0].center[1] - 8.0).abs() <= 3.0,
            "{j:?}"
        );
    }

    #[test]
    fn degenerate_masks_give_clear_skeletons() {
        // Empty mask, empty image, one pixel, 2×2 square (which plain Zhang–Suen erases), full image.
        assert!(skel(7, 5, &[0; 35]).iter().all(|&v| v == 0));
        assert!(skel(0, 0, &[]).is_empty());
        let mut one = vec![0u8; 25];
        one[12] = 1;
        assert_eq!(skel(5, 5, &one), one);
        assert!(end_points(ImageView::new(5, 5, 5, &one).unwrap()).is_empty());
        let sq = mask_from(4, 4, |x, y| (1..3).contains(&x) && (1..3).contains(&y));
        let s = skel(4, 4, &sq);
        assert!(s.iter().filter(|&&v| v != 0).count() >= 1);
        assert_eq!(count_components(4, 4, &s), 1);
        let full = vec![255u8; 20 * 10];
        let s = skel(20, 10, &full);
        assert_eq!(count_components(20, 10, &s), 1);
        assert_eq!(two_by_two_blocks(20, 10, &s), 0);
    }

    #[test]
    fn skeletonizer_reuse_gives_the_same_result() {
        let (w, h) = (40, 30);
        let a = mask_from(w, h, |x, y| {
            (x as i32 - 20).pow(2) + (y as i32 - 15).pow(2) < 120
        });
        let b = mask_from(w, h, |x, y| x > y);
        let mut sk = Skeletonizer::new();
        let mut out_a = Vec::new();
        let mut out_b = Vec::new();
        sk.skeletonize_into(ImageView::new(w, h, w, &a).unwrap(), &mut out_a)
            .unwrap();
        sk.skeletonize_into(ImageView::new(w, h, w, &b).unwrap(), &mut out_b)
            .unwrap();
        sk.skeletonize_into(ImageView::new(w, h, w, &a).unwrap(), &mut out_b)
            .unwrap();
        assert_eq!(out_a, out_b);
    }

    #[test]
    fn pca_ellipse_of_a_tilted_segment_and_degenerate_sets() {
        // Points on the line y = x, from (0, 0) to (10, 10): major axis (1, 1)/√2, minor 0.
        let pts: Vec<[f64; 2]> = (0..=10).map(|i| [f64::from(i), f64::from(i)]).collect();
        let e = pca_ellipse(&pts).unwrap();
        assert!((e.center[0] - 5.0).abs() < 1e-12 && (e.center[1] - 5.0).abs() < 1e-12);
        let s = core::f64::consts::FRAC_1_SQRT_2;
        assert!((e.major_axis[0] - s).abs() < 1e-12 && (e.major_axis[1] - s).abs() < 1e-12);
        assert!(e.semi_minor < 1e-6);
        // Population std along the line: sqrt(2 * var(0..=10)) = sqrt(2 * 10).
        assert!((e.semi_major - ELLIPSE_SIGMAS * 20f64.sqrt()).abs() < 1e-9);
        let [a, b] = e.major_ends();
        assert!((a[0] + b[0] - 10.0).abs() < 1e-9 && a[0] < b[0]);
        // Axis-aligned rectangle of points, wider in y: the major axis is (0, 1).
        let grid: Vec<[f64; 2]> = (0..5)
            .flat_map(|x| (0..20).map(move |y| [f64::from(x), f64::from(y)]))
            .collect();
        let e = pca_ellipse(&grid).unwrap();
        assert!(e.major_axis[0].abs() < 1e-12 && (e.major_axis[1] - 1.0).abs() < 1e-12);
        assert!(pca_ellipse(&[[1.0, 2.0]]).is_none());
        assert!(pca_ellipse(&[[1.0, 2.0], [f64::NAN, 0.0]]).is_none());
        let same = pca_ellipse(&[[1.0, 2.0], [1.0, 2.0]]).unwrap();
        assert_eq!((same.semi_major, same.semi_minor), (0.0, 0.0));
    }

    /// Random masks: unions of a few rectangles and discs, plus a little salt, in a small image.
    fn arb_mask() -> impl Strategy<Value = (usize, usize, Vec<u8>)> {
        (8usize..40, 8usize..40).prop_flat_map(|(w, h)| {
            let shapes = proptest::collection::vec(
                (0..w, 0..h, 1usize..12, 1usize..12, any::<bool>()),
                1..5,
            );
            let salt = proptest::collection::vec(proptest::bool::weighted(0.03), w * h);
            (Just(w), Just(h), shapes, salt).prop_map(|(w, h, shapes, salt)| {
                let m = (0..w * h)
                    .map(|i| {
                        let (x, y) = (i % w, i / w);
                        let hit = shapes.iter().any(|&(cx, cy, a, b, disc)| {
                            if disc {
                                let (dx, dy) = (x as i64 - cx as i64, y as i64 - cy as i64);
                                dx * dx + dy * dy <= (a * a) as i64
                            } else {
                                x >= cx && x < cx + a && y >= cy && y < cy + b
                            }
                        });
                        u8::from(hit || salt[i])
                    })
                    .collect();
                (w, h, m)
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn skeleton_is_thin_connected_subset((w, h, m) in arb_mask()) {
            let s = skel(w, h, &m);
            for i in 0..w * h {
                prop_assert!(s[i] == 0 || m[i] != 0, "skeleton pixel {i} outside the mask");
            }
            prop_assert_eq!(count_components(w, h, &s), count_components(w, h, &m));
            prop_assert_eq!(two_by_two_blocks(w, h, &s), 0);
            // Thinning twice changes nothing.
            prop_assert_eq!(skel(w, h, &s), s);
        }

        #[test]
        fn straight_bar_ends_are_its_two_ends(x0 in 2usize..10, len in 12usize..60, y0 in 2usize..10, t in 1usize..8, vertical in any::<bool>()) {
            let (long, w_other) = (x0 + len + 3, y0 + t + 3);
            let (w, h) = if vertical { (w_other, long) } else { (long, w_other) };
            let m = mask_from(w, h, |x, y| {
                let (a, b) = if vertical { (y, x) } else { (x, y) };
                (x0..x0 + len).contains(&a) && (y0..y0 + t).contains(&b)
            });
            let s = skel(w, h, &m);
            let ends = end_points(ImageView::new(w, h, w, &s).unwrap());
            prop_assert_eq!(ends.len(), 2, "{:?}", ends);
            let along: Vec<usize> = ends.iter().map(|p| if vertical { p[1] } else { p[0] }).collect();
            let (lo, hi) = (along[0].min(along[1]), along[0].max(along[1]));
            // Zhang–Suen erodes a bar's ends by about half its thickness.
            prop_assert!(lo <= x0 + t && hi + 1 + t >= x0 + len, "ends {:?}, bar {}..{}", ends, x0, x0 + len);
        }

        #[test]
        fn histogram_intersection_is_a_similarity(pix in proptest::collection::vec(any::<[u8; 3]>(), 1..200), pix2 in proptest::collection::vec(any::<[u8; 3]>(), 1..200)) {
            let ones = vec![1u8; pix.len()];
            let ones2 = vec![1u8; pix2.len()];
            let a = ColorHistogram::from_masked(ImageView::new(pix.len(), 1, pix.len(), &pix).unwrap(), ImageView::new(pix.len(), 1, pix.len(), &ones).unwrap()).unwrap();
            let b = ColorHistogram::from_masked(ImageView::new(pix2.len(), 1, pix2.len(), &pix2).unwrap(), ImageView::new(pix2.len(), 1, pix2.len(), &ones2).unwrap()).unwrap();
            let ab = a.intersection(&b);
            prop_assert!((0.0..=1.0).contains(&ab));
            prop_assert!((ab - b.intersection(&a)).abs() < 1e-6);
            prop_assert!((a.intersection(&a) - 1.0).abs() < 1e-5);
        }
    }
}
