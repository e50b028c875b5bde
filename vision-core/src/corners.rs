//! Shi–Tomasi corners with OpenCV `goodFeaturesToTrack` semantics.
//!
//! Score: the smaller eigenvalue of the 3×3 box sum of `[Ix², IxIy; IxIy, Iy²]`, with 3×3 Sobel
//! gradients and reflect-101 borders (OpenCV's `cornerMinEigenVal`, block size 3, aperture 3).
//! A pixel is a corner when its score exceeds `quality_level` times the best score (inside the
//! mask), it is a maximum of its 3×3 neighbourhood, it is not on the outermost pixel ring, and the
//! mask (when given) is non-zero there. Corners are taken strongest first; a corner closer than
//! `min_distance_px` to one already taken is skipped; at most `out.len()` are returned.
//!
//! Beyond OpenCV, [`CornerParams::cells`] makes the quality level local: each pixel is compared
//! with the best score of its grid cell (and ranked by that ratio), above a global floor, so
//! weakly textured surfaces get corners beside strongly textured ones.
//!
//! Gradients, products and box sums are exact integers; only the eigenvalue is `f32` (exact up
//! to its rounding, since box sums stay below 2²⁴).
//!
//! # Example
//! ```
//! use vision_core::corners::{CornerDetector, CornerParams};
//! use vision_core::image::ImageView;
//! // One bright square on black: four corners.
//! let (w, h) = (40, 40);
//! let img: Vec<u8> = (0..w * h)
//!     .map(|i| if (10..30).contains(&(i % w)) && (10..30).contains(&(i / w)) { 200 } else { 0 })
//!     .collect();
//! let mut det = CornerDetector::new(CornerParams::default());
//! let mut out = [[0.0f32; 2]; 10];
//! let n = det.detect(ImageView::new(w, h, w, &img).unwrap(), None, &mut out).unwrap();
//! assert_eq!(n, 4);
//! ```

use core::fmt;

use crate::image::ImageError;
#[cfg(feature = "alloc")]
use crate::image::ImageView;
#[cfg(feature = "alloc")]
use crate::math::sqrtf;
#[cfg(feature = "alloc")]
use alloc::vec::Vec;

/// Parameters of the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerParams {
    /// Minimum score relative to the best score, in `(0, 1]` (default 0.01, a common choice with
    /// OpenCV; OMIP uses 0.005).
    pub quality_level: f32,
    /// Minimum Euclidean distance between returned corners, px (default 10; values below 1 turn
    /// the check off, as OpenCV).
    pub min_distance_px: f32,
    /// Local quality `(columns, rows)`: with a grid, the image is cut into these cells and a
    /// corner's score is compared with the best score *of its cell* (and corners are ranked by
    /// that relative score), so a weakly textured surface next to a checkerboard still gets
    /// corners. Default `(0, 0)`: one global best, exactly OpenCV's semantics.
    pub cells: (usize, usize),
    /// With cells, a corner must also score at least this fraction of the global best, so flat
    /// cells (sensor noise only) give none (default 0.0005; ignored without cells).
    pub floor_level: f32,
}

impl Default for CornerParams {
    fn default() -> Self {
        Self {
            quality_level: 0.01,
            min_distance_px: 10.0,
            cells: (0, 0),
            floor_level: 0.0005,
        }
    }
}

/// Why corners could not be detected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CornerError {
    /// A parameter is out of range.
    BadParams {
        /// The field.
        field: &'static str,
    },
    /// The mask's size differs from the image's.
    MaskSize {
        /// Image `(width, height)`.
        image: (usize, usize),
        /// Mask `(width, height)`.
        mask: (usize, usize),
    },
    /// The image is too large to index with `u32`.
    TooLarge,
    /// [`CornerDetector::detect_again`] before any image was scored.
    NotScored,
    /// An image error.
    Image(ImageError),
}

impl fmt::Display for CornerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams { field } => write!(f, "corner parameter `{field}` is out of range"),
            Self::MaskSize { image, mask } => write!(
                f,
                "corner mask is {}x{} but the image is {}x{}",
                mask.0, mask.1, image.0, image.1
            ),
            Self::TooLarge => write!(f, "image too large for the corner detector"),
            Self::NotScored => write!(f, "corners: no image scored yet"),
            Self::Image(e) => write!(f, "corners: {e}"),
        }
    }
}

impl core::error::Error for CornerError {}

impl CornerParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`CornerError::BadParams`].
    pub fn validate(&self) -> Result<(), CornerError> {
        if !(self.quality_level > 0.0 && self.quality_level <= 1.0) {
            return Err(CornerError::BadParams {
                field: "quality_level",
            });
        }
        if !(self.min_distance_px.is_finite() && self.min_distance_px >= 0.0) {
            return Err(CornerError::BadParams {
                field: "min_distance_px",
            });
        }
        if !(self.floor_level >= 0.0 && self.floor_level <= 1.0) {
            return Err(CornerError::BadParams {
                field: "floor_level",
            });
        }
        if self.cells.0.saturating_mul(self.cells.1) > MAX_CELLS {
            return Err(CornerError::BadParams { field: "cells" });
        }
        Ok(())
    }
}

/// Most quality cells (a grid finer than this is no longer "local quality" but noise).
const MAX_CELLS: usize = 1 << 16;

/// Candidates sorted per round: a multiple of the requested count, so that most calls sort only
/// a small part of all local maxima.
#[cfg(feature = "alloc")]
const SORT_BATCH_PER_CORNER: usize = 4;
/// Lower bound of a sorting round.
#[cfg(feature = "alloc")]
const SORT_BATCH_MIN: usize = 1024;
/// End of a per-cell list of accepted corners.
#[cfg(feature = "alloc")]
const NIL: u32 = u32::MAX;

/// Reusable Shi–Tomasi detector: owns the score image and scratch rows; once it has seen an image
/// size, detecting again at that size allocates nothing.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone, Default)]
pub struct CornerDetector {
    params: CornerParams,
    width: usize,
    dx: Vec<i16>,
    dy: Vec<i16>,
    prod: [Vec<i32>; 3],
    hbox: [[Vec<i32>; 3]; 3],
    eig: Vec<f32>,
    candidates: Vec<u64>,
    cell_head: Vec<u32>,
    cell_next: Vec<u32>,
    quality_best: Vec<f32>,
    col_cell: Vec<u32>,
    /// Non-maximum suppression: three rows of horizontal 3-maxima, their 3×3 maxima, and the
    /// per-column score thresholds of the current row.
    nms_rows: Vec<f32>,
    nms_max: Vec<f32>,
    thresholds: Vec<f32>,
    /// Size of the image the scores are of (`(0, 0)` before the first detection).
    scored: (usize, usize),
}

/// Reflect-101 row/column index for `i ∈ [-1, n]`.
#[cfg(feature = "alloc")]
#[inline]
fn reflect1(i: isize, n: usize) -> usize {
    if n <= 1 {
        0
    } else if i < 0 {
        1
    } else if i as usize >= n {
        n - 2
    } else {
        i as usize
    }
}

#[cfg(feature = "alloc")]
impl CornerDetector {
    /// A detector (scratch is sized at the first image).
    #[must_use]
    pub fn new(params: CornerParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &CornerParams {
        &self.params
    }

    /// Replaces the parameters.
    pub fn set_params(&mut self, params: CornerParams) {
        self.params = params;
    }

    /// The min-eigenvalue score image of the last [`detect`](Self::detect) (row-major).
    #[must_use]
    pub fn scores(&self) -> &[f32] {
        &self.eig
    }

    fn resize(&mut self, w: usize, h: usize) {
        self.width = w;
        self.dx.resize(w, 0);
        self.dy.resize(w, 0);
        for p in &mut self.prod {
            p.resize(w + 2, 0);
        }
        for slot in &mut self.hbox {
            for c in slot {
                c.resize(w, 0);
            }
        }
        self.eig.resize(w * h, 0.0);
        if self.candidates.capacity() < w * h {
            self.candidates.reserve(w * h - self.candidates.len());
        }
    }

    /// Sobel gradients, products and horizontal box sums of row `y` into ring slot `y % 3`.
    fn box_row(&mut self, img: &ImageView<'_, u8>, y: usize) {
        let (w, h) = (img.width(), img.height());
        let up = img.row(reflect1(y as isize - 1, h)).unwrap_or(&[]);
        let mid = img.row(y).unwrap_or(&[]);
        let down = img.row(reflect1(y as isize + 1, h)).unwrap_or(&[]);
        if up.len() < w || mid.len() < w || down.len() < w {
            return;
        }
        let (dx, dy) = (&mut self.dx[..w], &mut self.dy[..w]);
        if w >= 3 {
            let n = w - 2;
            let (ul, ur, ml, mr, dl, dr) = (
                &up[..n],
                &up[2..n + 2],
                &mid[..n],
                &mid[2..n + 2],
                &down[..n],
                &down[2..n + 2],
            );
            let (uc, dc) = (&up[1..n + 1], &down[1..n + 1]);
            let (ox, oy) = (&mut dx[1..n + 1], &mut dy[1..n + 1]);
            for k in 0..n {
                let gx = i16::from(ur[k]) - i16::from(ul[k])
                    + 2 * (i16::from(mr[k]) - i16::from(ml[k]))
                    + i16::from(dr[k])
                    - i16::from(dl[k]);
                let gy = i16::from(dl[k]) - i16::from(ul[k])
                    + 2 * (i16::from(dc[k]) - i16::from(uc[k]))
                    + i16::from(dr[k])
                    - i16::from(ur[k]);
                ox[k] = gx;
                oy[k] = gy;
            }
        }
        for x in [0, w - 1] {
            let l = reflect1(x as isize - 1, w);
            let r = reflect1(x as isize + 1, w);
            let p = |row: &[u8], i: usize| i16::from(row[i]);
            dx[x] = p(up, r) - p(up, l) + 2 * (p(mid, r) - p(mid, l)) + p(down, r) - p(down, l);
            dy[x] = p(down, l) - p(up, l) + 2 * (p(down, x) - p(up, x)) + p(down, r) - p(up, r);
        }
        // Products with one reflected pixel on each side.
        let [pxx, pxy, pyy] = &mut self.prod;
        let (pxx, pxy, pyy) = (&mut pxx[1..w + 1], &mut pxy[1..w + 1], &mut pyy[1..w + 1]);
        for k in 0..w {
            let (a, b) = (i32::from(dx[k]), i32::from(dy[k]));
            pxx[k] = a * a;
            pxy[k] = a * b;
            pyy[k] = b * b;
        }
        let [pxx, pxy, pyy] = &mut self.prod;
        let l = reflect1(-1, w) + 1;
        let r = reflect1(w as isize, w) + 1;
        for p in [&mut *pxx, &mut *pxy, &mut *pyy] {
            p[0] = p[l];
            p[w + 1] = p[r];
        }
        let slot = &mut self.hbox[y % 3];
        for (c, p) in slot.iter_mut().zip([&*pxx, &*pxy, &*pyy]) {
            let (a, b, cc) = (&p[..w], &p[1..w + 1], &p[2..w + 2]);
            let c = &mut c[..w];
            for k in 0..w {
                c[k] = a[k] + b[k] + cc[k];
            }
        }
    }

    /// Min-eigenvalue row `y` from box rows `y - 1, y, y + 1` (reflected).
    fn eig_row(&mut self, y: usize, h: usize) {
        let w = self.width;
        let (s0, s1, s2) = (
            reflect1(y as isize - 1, h) % 3,
            y % 3,
            reflect1(y as isize + 1, h) % 3,
        );
        let out = &mut self.eig[y * w..y * w + w];
        let [a0, b0, c0] = &self.hbox[s0];
        let [a1, b1, c1] = &self.hbox[s1];
        let [a2, b2, c2] = &self.hbox[s2];
        let (a0, a1, a2) = (&a0[..w], &a1[..w], &a2[..w]);
        let (b0, b1, b2) = (&b0[..w], &b1[..w], &b2[..w]);
        let (c0, c1, c2) = (&c0[..w], &c1[..w], &c2[..w]);
        for k in 0..w {
            let a = (a0[k] + a1[k] + a2[k]) as f32 * 0.5;
            let b = (b0[k] + b1[k] + b2[k]) as f32;
            let c = (c0[k] + c1[k] + c2[k]) as f32 * 0.5;
            out[k] = (a + c) - sqrtf((a - c) * (a - c) + b * b);
        }
    }

    /// Detects up to `out.len()` corners of `img` (outside `mask == 0` when a mask is given),
    /// strongest first; returns how many were written.
    ///
    /// # Errors
    /// [`CornerError::BadParams`], [`CornerError::MaskSize`], [`CornerError::TooLarge`].
    pub fn detect(
        &mut self,
        img: ImageView<'_, u8>,
        mask: Option<ImageView<'_, u8>>,
        out: &mut [[f32; 2]],
    ) -> Result<usize, CornerError> {
        self.params.validate()?;
        let (w, h) = (img.width(), img.height());
        if let Some(m) = &mask {
            if m.width() != w || m.height() != h {
                return Err(CornerError::MaskSize {
                    image: (w, h),
                    mask: (m.width(), m.height()),
                });
            }
        }
        if w.checked_mul(h).is_none_or(|n| n >= u32::MAX as usize) {
            return Err(CornerError::TooLarge);
        }
        if w < 3 || h < 3 || out.is_empty() {
            return Ok(0);
        }
        self.resize(w, h);
        self.box_row(&img, 0);
        self.box_row(&img, 1);
        self.eig_row(0, h);
        for y in 1..h {
            if y + 1 < h {
                self.box_row(&img, y + 1);
            }
            self.eig_row(y, h);
        }
        self.scored = (w, h);
        self.pick(w, h, mask, out)
    }

    /// Detects again in the image of the last [`detect`](Self::detect), with another mask
    /// (say, after taking some corners), without recomputing the scores.
    ///
    /// # Errors
    /// [`CornerError::BadParams`], [`CornerError::MaskSize`]; [`CornerError::NotScored`] when
    /// no image has been scored yet.
    pub fn detect_again(
        &mut self,
        mask: Option<ImageView<'_, u8>>,
        out: &mut [[f32; 2]],
    ) -> Result<usize, CornerError> {
        self.params.validate()?;
        let (w, h) = self.scored;
        if w < 3 || h < 3 {
            return Err(CornerError::NotScored);
        }
        if let Some(m) = &mask {
            if m.width() != w || m.height() != h {
                return Err(CornerError::MaskSize {
                    image: (w, h),
                    mask: (m.width(), m.height()),
                });
            }
        }
        if out.is_empty() {
            return Ok(0);
        }
        self.pick(w, h, mask, out)
    }

    /// Selection from the score image: thresholds, local maxima, minimum distance.
    fn pick(
        &mut self,
        w: usize,
        h: usize,
        mask: Option<ImageView<'_, u8>>,
        out: &mut [[f32; 2]],
    ) -> Result<usize, CornerError> {
        // Best score inside the mask.
        let mut max = 0.0f32;
        for y in 0..h {
            let row = &self.eig[y * w..y * w + w];
            match mask.as_ref().and_then(|m| m.row(y)) {
                Some(mrow) => {
                    for (&v, &m) in row.iter().zip(mrow) {
                        if m != 0 && v > max {
                            max = v;
                        }
                    }
                }
                None => {
                    for &v in row {
                        max = max.max(v);
                    }
                }
            }
        }
        if max <= 0.0 {
            return Ok(0);
        }
        let (cols, rows) = self.params.cells;
        let local = cols > 0 && rows > 0;
        let (cols, rows) = if local { (cols, rows) } else { (1, 1) };
        // Cell of (x, y) = row base + column cell, with no division per pixel.
        self.col_cell.clear();
        if local {
            self.col_cell.extend((0..w).map(|x| (x * cols / w) as u32));
        } else {
            self.col_cell.resize(w, 0);
        }
        let row_base = |y: usize| if local { (y * rows / h) * cols } else { 0 };
        // Best score per quality cell (one cell = the global best without local quality).
        self.quality_best.clear();
        self.quality_best.resize(cols * rows, 0.0);
        if local {
            for y in 0..h {
                let row = &self.eig[y * w..y * w + w];
                let mrow = mask.as_ref().and_then(|m| m.row(y));
                let best = &mut self.quality_best[row_base(y)..row_base(y) + cols];
                for (x, (&v, &c)) in row.iter().zip(&self.col_cell).enumerate() {
                    if mrow.is_some_and(|m| m[x] == 0) {
                        continue;
                    }
                    let b = &mut best[c as usize];
                    if v > *b {
                        *b = v;
                    }
                }
            }
        } else {
            self.quality_best[0] = max;
        }
        let floor = if local {
            max * self.params.floor_level
        } else {
            0.0
        };
        // Local maxima above the threshold, keyed by score relative to their cell's best
        // (positive f32 bits sort as integers) and index, so that sorting keys sorts by score.
        self.candidates.clear();
        // Row y's 3-tap horizontal maxima in slot y % 3; a pixel is a local maximum when it is at
        // least the largest of the three slots (the 3×3 maximum, itself included), which the
        // loops below test without a branch per neighbour.
        let hmax = |row: &[f32], out: &mut [f32]| {
            for x in 1..w - 1 {
                out[x] = row[x - 1].max(row[x]).max(row[x + 1]);
            }
        };
        self.nms_rows.resize(3 * w, 0.0);
        self.nms_max.resize(w, 0.0);
        self.thresholds.resize(w, 0.0);
        for y in 0..2.min(h) {
            let (row, slot) = (
                &self.eig[y * w..(y + 1) * w],
                &mut self.nms_rows[(y % 3) * w..(y % 3 + 1) * w],
            );
            hmax(row, slot);
        }
        let mut threshold_base = usize::MAX;
        for y in 1..h - 1 {
            {
                let slot = ((y + 1) % 3) * w;
                let row = &self.eig[(y + 1) * w..(y + 2) * w];
                hmax(row, &mut self.nms_rows[slot..slot + w]);
            }
            let base = row_base(y);
            if base != threshold_base {
                // Per column: above the cell's quality level and the global floor.
                let bests = &self.quality_best[base..];
                for (t, &c) in self.thresholds.iter_mut().zip(&self.col_cell) {
                    *t = (bests[c as usize] * self.params.quality_level).max(floor);
                }
                threshold_base = base;
            }
            let (a, rest) = self.nms_rows.split_at(w);
            let (b, c) = rest.split_at(w);
            for x in 1..w - 1 {
                self.nms_max[x] = a[x].max(b[x]).max(c[x]);
            }
            let r1 = &self.eig[y * w..(y + 1) * w];
            let mrow = mask.as_ref().and_then(|m| m.row(y));
            let bests = &self.quality_best[base..];
            for x in 1..w - 1 {
                let v = r1[x];
                // Scores come from integers and are never NaN.
                if !((v > self.thresholds[x]) & (v >= self.nms_max[x])) {
                    continue;
                }
                if mrow.is_some_and(|m| m[x] == 0) {
                    continue;
                }
                let idx = (y * w + x) as u32;
                let key = if local {
                    v / bests[self.col_cell[x] as usize]
                } else {
                    v
                };
                // Ties: the lower index first (the inverted index sorts descending with the score).
                self.candidates
                    .push((u64::from(key.to_bits()) << 32) | u64::from(!idx));
            }
        }
        Ok(self.select(w, h, out))
    }

    /// Takes candidates strongest first, enforcing the minimum distance.
    fn select(&mut self, w: usize, h: usize, out: &mut [[f32; 2]]) -> usize {
        let min_d = self.params.min_distance_px;
        let use_grid = min_d >= 1.0;
        let cell = if use_grid { (min_d + 0.5) as usize } else { 1 }.max(1);
        let (gw, gh) = (w.div_ceil(cell), h.div_ceil(cell));
        if use_grid {
            self.cell_head.clear();
            self.cell_head.resize(gw * gh, NIL);
            self.cell_next.clear();
            self.cell_next.resize(out.len(), NIL);
        }
        let min_d2 = min_d * min_d;
        let batch = (out.len() * SORT_BATCH_PER_CORNER).max(SORT_BATCH_MIN);
        let mut n = 0;
        let mut start = 0;
        while start < self.candidates.len() && n < out.len() {
            let rest = &mut self.candidates[start..];
            let take = batch.min(rest.len());
            if take < rest.len() {
                rest.select_nth_unstable_by(take - 1, |a, b| b.cmp(a));
            }
            rest[..take].sort_unstable_by(|a, b| b.cmp(a));
            for &key in &rest[..take] {
                let idx = !(key as u32) as usize;
                let (x, y) = (idx % w, idx / w);
                if use_grid {
                    let (cx, cy) = (x / cell, y / cell);
                    let mut good = true;
                    'cells: for yy in cy.saturating_sub(1)..(cy + 2).min(gh) {
                        for xx in cx.saturating_sub(1)..(cx + 2).min(gw) {
                            let mut j = self.cell_head[yy * gw + xx];
                            while j != NIL {
                                let [px, py] = out[j as usize];
                                let (ddx, ddy) = (px - x as f32, py - y as f32);
                                if ddx * ddx + ddy * ddy < min_d2 {
                                    good = false;
                                    break 'cells;
                                }
                                j = self.cell_next[j as usize];
                            }
                        }
                    }
                    if !good {
                        continue;
                    }
                    let c = cy * gw + cx;
                    self.cell_next[n] = self.cell_head[c];
                    self.cell_head[c] = n as u32;
                }
                out[n] = [x as f32, y as f32];
                n += 1;
                if n == out.len() {
                    break;
                }
            }
            start += take;
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    /// 240×80: a strong checker (contrast 200) left, a faint one (contrast 12, below 1 % of the
    /// strong score) in the middle, and flat gray with ±1 dither right; 10 px squares.
    fn three_surfaces() -> Vec<u8> {
        (0..240 * 80)
            .map(|i| {
                let (x, y) = (i % 240, i / 240);
                let on = ((x / 10) + (y / 10)) % 2 == 0;
                match (x / 80, on) {
                    (0, true) => 228,
                    (0, false) => 28,
                    (1, true) => 134,
                    (1, false) => 122,
                    _ => 128 + ((x * 7 + y * 13) % 3) as u8 - 1,
                }
            })
            .collect()
    }

    fn count(params: CornerParams, img: &[u8]) -> [usize; 3] {
        let mut det = CornerDetector::new(params);
        let mut out = vec![[0.0f32; 2]; 200];
        let n = det
            .detect(ImageView::new(240, 80, 240, img).unwrap(), None, &mut out)
            .unwrap();
        let mut per = [0; 3];
        for p in &out[..n] {
            per[(p[0] as usize / 80).min(2)] += 1;
        }
        per
    }

    #[test]
    fn local_quality_finds_faint_texture_but_not_flat_noise() {
        let img = three_surfaces();
        let global = count(CornerParams::default(), &img);
        assert!(global[0] > 0);
        assert_eq!(global[1], 0, "globally the faint checker is below 1 %");
        let local = count(
            CornerParams {
                cells: (3, 1),
                ..CornerParams::default()
            },
            &img,
        );
        assert!(local[0] > 0);
        assert!(
            local[1] >= 10,
            "local quality: {} on the faint checker",
            local[1]
        );
        assert_eq!(local[2], 0, "the floor keeps dithered flat gray out");
        let no_floor = count(
            CornerParams {
                cells: (3, 1),
                floor_level: 0.0,
                ..CornerParams::default()
            },
            &img,
        );
        assert!(
            no_floor[2] > 0,
            "without the floor the dither makes corners"
        );
    }

    #[test]
    fn too_many_cells_or_a_bad_floor_are_refused() {
        for p in [
            CornerParams {
                cells: (1 << 9, 1 << 9),
                ..CornerParams::default()
            },
            CornerParams {
                floor_level: f32::NAN,
                ..CornerParams::default()
            },
        ] {
            assert!(matches!(p.validate(), Err(CornerError::BadParams { .. })));
        }
    }

    #[test]
    fn detecting_again_with_another_mask_equals_detecting_afresh() {
        let img = three_surfaces();
        let view = ImageView::new(240, 80, 240, &img).unwrap();
        let mut det = CornerDetector::new(CornerParams::default());
        let mut out = vec![[0.0f32; 2]; 50];
        assert_eq!(
            det.detect_again(None, &mut out),
            Err(CornerError::NotScored)
        );
        det.detect(view, None, &mut out).unwrap();
        let mask: Vec<u8> = (0..240 * 80).map(|i| u8::from(i % 240 >= 40)).collect();
        let mask_view = ImageView::new(240, 80, 240, &mask).unwrap();
        let mut again = vec![[0.0f32; 2]; 50];
        let n = det.detect_again(Some(mask_view), &mut again).unwrap();
        let mut fresh = vec![[0.0f32; 2]; 50];
        let m = CornerDetector::new(CornerParams::default())
            .detect(view, Some(mask_view), &mut fresh)
            .unwrap();
        assert!(n > 0);
        assert_eq!(&again[..n], &fresh[..m]);
        let small = vec![1u8; 10 * 10];
        assert!(matches!(
            det.detect_again(
                Some(ImageView::new(10, 10, 10, &small).unwrap()),
                &mut again
            ),
            Err(CornerError::MaskSize { .. })
        ));
    }
}
