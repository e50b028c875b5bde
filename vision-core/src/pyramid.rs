//! Gaussian image pyramids (OpenCV `pyrDown` semantics) with replicated borders for tracking.
//!
//! [`pyr_down`] blurs with the 5×5 binomial kernel `[1 4 6 4 1]ᵀ[1 4 6 4 1] / 256` (reflect-101
//! border, rounded) and keeps every second pixel: a `w × h` image becomes `⌈w/2⌉ × ⌈h/2⌉`, as
//! OpenCV's `pyrDown`. It works on borrowed views and allocates nothing.
//!
//! A tracking pyramid level is a [`PaddedView`]: the image plus a border of replicated pixels on
//! every side, so that a tracking window that overlaps the image border reads valid pixels without
//! a branch in the inner loop. [`Pyramid`] (behind `alloc`) owns such levels and refills them in
//! place for each new frame of the same size.
//!
//! # Example
//! ```
//! use vision_core::image::{ImageView, ImageViewMut};
//! use vision_core::pyramid::pyr_down;
//! let src = [10u8; 8 * 6];
//! let mut dst = [0u8; 4 * 3];
//! pyr_down(
//!     ImageView::new(8, 6, 8, &src).unwrap(),
//!     ImageViewMut::new(4, 3, 4, &mut dst).unwrap(),
//! )
//! .unwrap();
//! assert_eq!(dst, [10u8; 12]);
//! ```

use crate::image::{ImageError, ImageView, ImageViewMut};

#[cfg(feature = "alloc")]
use alloc::{vec, vec::Vec};

/// Largest pyramid level index supported ([`Pyramid`] holds levels `0..=MAX_LEVEL`).
pub const MAX_LEVEL: usize = 7;

/// Output pixels per tile of [`pyr_down`]: the vertical sums of one tile live on the stack.
const PYR_TILE: usize = 128;

/// Reflect-101 index (`-1 → 1`, `n → n - 2`), clamped for images narrower than 2 pixels.
#[inline]
fn reflect101(i: isize, n: usize) -> usize {
    let n = n as isize;
    if n <= 1 {
        return 0;
    }
    let mut i = i;
    if i < 0 {
        i = -i;
    }
    if i >= n {
        i = 2 * n - 2 - i;
    }
    i.clamp(0, n - 1) as usize
}

/// Size of the next pyramid level: `⌈w/2⌉ × ⌈h/2⌉` (as OpenCV's `pyrDown`).
#[inline]
#[must_use]
pub fn pyr_down_size(width: usize, height: usize) -> (usize, usize) {
    (width.div_ceil(2), height.div_ceil(2))
}

/// Blurs `src` with the 5×5 binomial kernel and subsamples by two into `dst`.
///
/// # Errors
/// [`ImageError::SizeMismatch`] when `dst` is not [`pyr_down_size`] of `src`.
pub fn pyr_down(src: ImageView<'_, u8>, mut dst: ImageViewMut<'_, u8>) -> Result<(), ImageError> {
    let (w, h) = (src.width(), src.height());
    let (dw, dh) = pyr_down_size(w, h);
    if dst.width() != dw || dst.height() != dh {
        return Err(ImageError::SizeMismatch {
            src: (dw, dh),
            dst: (dst.width(), dst.height()),
        });
    }
    if w == 0 || h == 0 {
        return Ok(());
    }
    let mut vbuf = [0u16; 2 * PYR_TILE + 4];
    let mut even = [0u16; PYR_TILE + 2];
    let mut odd = [0u16; PYR_TILE + 1];
    for dy in 0..dh {
        let mut rows: [&[u8]; 5] = [&[]; 5];
        for (k, r) in rows.iter_mut().enumerate() {
            let y = reflect101(2 * dy as isize + k as isize - 2, h);
            *r = src.row(y).unwrap_or(&[]);
        }
        let Some(out) = dst.row_mut(dy) else {
            continue;
        };
        let mut x0 = 0;
        while x0 < dw {
            let x1 = (x0 + PYR_TILE).min(dw);
            let c0 = 2 * x0 as isize - 2;
            let n = 2 * (x1 - x0) + 3;
            let vb = &mut vbuf[..n];
            // Columns inside the image in one vectorised pass; the (at most two per side)
            // reflected ones outside it one by one.
            let lo = (-c0).clamp(0, n as isize) as usize;
            let hi = (w as isize - c0).clamp(lo as isize, n as isize) as usize;
            if hi > lo {
                let s0 = (c0 + lo as isize) as usize;
                let m = hi - lo;
                let (r0, r1, r2, r3, r4) = (
                    &rows[0][s0..s0 + m],
                    &rows[1][s0..s0 + m],
                    &rows[2][s0..s0 + m],
                    &rows[3][s0..s0 + m],
                    &rows[4][s0..s0 + m],
                );
                let vbm = &mut vb[lo..hi];
                for i in 0..m {
                    vbm[i] = u16::from(r0[i])
                        + u16::from(r4[i])
                        + 4 * (u16::from(r1[i]) + u16::from(r3[i]))
                        + 6 * u16::from(r2[i]);
                }
            }
            for i in (0..lo).chain(hi..n) {
                let c = reflect101(c0 + i as isize, w);
                let px = |k: usize| u16::from(rows[k].get(c).copied().unwrap_or(0));
                vb[i] = px(0) + px(4) + 4 * (px(1) + px(3)) + 6 * px(2);
            }
            // Even and odd columns apart, so that the horizontal pass reads contiguous lanes:
            // out[i] = e[i] + 4 o[i] + 6 e[i+1] + 4 o[i+1] + e[i+2] (sums ≤ 65408 fit u16).
            let m = x1 - x0;
            let (ev, od) = (&mut even[..m + 2], &mut odd[..m + 1]);
            for (j, e) in ev.iter_mut().enumerate() {
                *e = vb[2 * j];
            }
            for (j, o) in od.iter_mut().enumerate() {
                *o = vb[2 * j + 1];
            }
            let (e0, e1, e2, o0, o1) = (
                &ev[..m],
                &ev[1..m + 1],
                &ev[2..m + 2],
                &od[..m],
                &od[1..m + 1],
            );
            for (i, o) in out[x0..x1].iter_mut().enumerate() {
                let s = e0[i] + e2[i] + 4 * (o0[i] + o1[i]) + 6 * e1[i] + 128;
                *o = (s >> 8) as u8;
            }
            x0 = x1;
        }
    }
    Ok(())
}

/// A borrowed gray image surrounded by `border` replicated pixels on every side.
///
/// Pixel `(x, y)` of the image, for `-border <= x < width + border` (same for `y`), is
/// `data[(y + border) * stride + x + border]`.
#[derive(Debug, Clone, Copy)]
pub struct PaddedView<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
    border: usize,
}

impl<'a> PaddedView<'a> {
    /// Wraps a padded buffer (`stride >= width + 2 * border`, `height + 2 * border` rows).
    ///
    /// # Errors
    /// [`ImageError::StrideTooSmall`], [`ImageError::BufferTooSmall`] or [`ImageError::SizeOverflow`].
    pub fn new(
        data: &'a [u8],
        width: usize,
        height: usize,
        stride: usize,
        border: usize,
    ) -> Result<Self, ImageError> {
        let padded_w = width
            .checked_add(2 * border)
            .ok_or(ImageError::SizeOverflow)?;
        let padded_h = height
            .checked_add(2 * border)
            .ok_or(ImageError::SizeOverflow)?;
        ImageView::new(padded_w, padded_h, stride, data)?;
        Ok(Self {
            data,
            width,
            height,
            stride,
            border,
        })
    }

    /// Image width (without the border).
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height (without the border).
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Distance between row starts.
    #[inline]
    #[must_use]
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Width of the replicated border on each side.
    #[inline]
    #[must_use]
    pub fn border(&self) -> usize {
        self.border
    }

    /// The whole padded buffer.
    #[inline]
    #[must_use]
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// The image without its border (`None` only for an inconsistent view, which `new` rejects).
    #[must_use]
    pub fn interior(&self) -> Option<ImageView<'a, u8>> {
        let start = self.border * self.stride + self.border;
        ImageView::new(
            self.width,
            self.height,
            self.stride,
            self.data.get(start..)?,
        )
        .ok()
    }

    /// Index into [`data`](Self::data) of pixel `(x, y)`, `None` outside the padded area.
    #[inline]
    #[must_use]
    pub fn index(&self, x: isize, y: isize) -> Option<usize> {
        let xb = x.checked_add(self.border as isize)?;
        let yb = y.checked_add(self.border as isize)?;
        if xb < 0
            || yb < 0
            || xb as usize >= self.width + 2 * self.border
            || yb as usize >= self.height + 2 * self.border
        {
            return None;
        }
        Some(yb as usize * self.stride + xb as usize)
    }
}

/// Fills the `border` pixels around a `width × height` image stored at `(border, border)` of a
/// padded buffer by replicating the nearest image pixel.
pub fn replicate_border(
    data: &mut [u8],
    width: usize,
    height: usize,
    stride: usize,
    border: usize,
) -> Result<(), ImageError> {
    let pw = width + 2 * border;
    let ph = height + 2 * border;
    ImageView::new(pw, ph, stride, &*data)?;
    if width == 0 || height == 0 {
        return Ok(());
    }
    for y in border..border + height {
        let row = &mut data[y * stride..y * stride + pw];
        let left = row[border];
        let right = row[border + width - 1];
        row[..border].fill(left);
        row[border + width..].fill(right);
    }
    for y in 0..border {
        data.copy_within(border * stride..border * stride + pw, y * stride);
        let last = (border + height - 1) * stride;
        data.copy_within(last..last + pw, (border + height + y) * stride);
    }
    Ok(())
}

/// Why a pyramid could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PyramidError {
    /// The input image is empty.
    EmptyImage,
    /// An image operation failed (size overflow).
    Image(ImageError),
}

impl core::fmt::Display for PyramidError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::EmptyImage => write!(f, "cannot build a pyramid of an empty image"),
            Self::Image(e) => write!(f, "pyramid: {e}"),
        }
    }
}

impl core::error::Error for PyramidError {}

impl From<ImageError> for PyramidError {
    fn from(e: ImageError) -> Self {
        Self::Image(e)
    }
}

/// One owned level: the padded buffer and its geometry.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone, Default)]
struct Level {
    data: Vec<u8>,
    width: usize,
    height: usize,
    stride: usize,
}

/// An owned Gaussian pyramid with replicated borders, refilled in place frame after frame.
///
/// Level 0 is a padded copy of the input; level `l` is [`pyr_down`] of level `l - 1`. Building
/// again with the same image size, level count and border allocates nothing.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone, Default)]
pub struct Pyramid {
    levels: Vec<Level>,
    count: usize,
    border: usize,
}

#[cfg(feature = "alloc")]
impl Pyramid {
    /// An empty pyramid (no level until [`build`](Self::build)).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds levels `0..=max_level` of `image` with `border` replicated pixels around each.
    ///
    /// Levels whose width or height would be smaller than `min_size` are not built (OpenCV
    /// clamps the same way), so the level count may be smaller than `max_level + 1`; it is
    /// returned. `max_level` is clamped to [`MAX_LEVEL`].
    ///
    /// # Errors
    /// [`PyramidError::EmptyImage`] for a 0-pixel image; [`PyramidError::Image`] on overflow.
    pub fn build(
        &mut self,
        image: ImageView<'_, u8>,
        max_level: usize,
        border: usize,
        min_size: usize,
    ) -> Result<usize, PyramidError> {
        let (mut w, mut h) = (image.width(), image.height());
        if w == 0 || h == 0 {
            self.count = 0;
            return Err(PyramidError::EmptyImage);
        }
        let max_level = max_level.min(MAX_LEVEL);
        let mut count = 1;
        for _ in 0..max_level {
            let (nw, nh) = pyr_down_size(w, h);
            if nw < min_size.max(1) || nh < min_size.max(1) {
                break;
            }
            (w, h) = (nw, nh);
            count += 1;
        }
        if self.levels.len() < count {
            self.levels.resize_with(count, Level::default);
        }
        self.border = border;
        let (mut w, mut h) = (image.width(), image.height());
        for l in 0..count {
            let stride = w.checked_add(2 * border).ok_or(ImageError::SizeOverflow)?;
            let rows = h.checked_add(2 * border).ok_or(ImageError::SizeOverflow)?;
            let len = stride.checked_mul(rows).ok_or(ImageError::SizeOverflow)?;
            let level = &mut self.levels[l];
            if level.data.len() != len {
                level.data = vec![0; len];
            }
            level.width = w;
            level.height = h;
            level.stride = stride;
            (w, h) = pyr_down_size(w, h);
        }
        // Level 0: padded copy.
        {
            let level = &mut self.levels[0];
            for (y, row) in image.rows().enumerate() {
                let start = (y + border) * level.stride + border;
                level.data[start..start + row.len()].copy_from_slice(row);
            }
        }
        for l in 1..count {
            let (done, rest) = self.levels.split_at_mut(l);
            let src = &done[l - 1];
            let dst = &mut rest[0];
            let src_start = border * src.stride + border;
            let dst_start = border * dst.stride + border;
            pyr_down(
                ImageView::new(src.width, src.height, src.stride, &src.data[src_start..])?,
                ImageViewMut::new(
                    dst.width,
                    dst.height,
                    dst.stride,
                    &mut dst.data[dst_start..],
                )?,
            )?;
        }
        for level in &mut self.levels[..count] {
            replicate_border(
                &mut level.data,
                level.width,
                level.height,
                level.stride,
                border,
            )?;
        }
        self.count = count;
        Ok(count)
    }

    /// Number of built levels.
    #[inline]
    #[must_use]
    pub fn len(&self) -> usize {
        self.count
    }

    /// Whether no level is built.
    #[inline]
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Border width of every level.
    #[inline]
    #[must_use]
    pub fn border(&self) -> usize {
        self.border
    }

    /// Level `l` (0 = full resolution), or `None` when not built.
    #[must_use]
    pub fn level(&self, l: usize) -> Option<PaddedView<'_>> {
        if l >= self.count {
            return None;
        }
        let lv = self.levels.get(l)?;
        PaddedView::new(&lv.data, lv.width, lv.height, lv.stride, self.border).ok()
    }

    /// All built levels as views, finest first, in a fixed-size array (unused slots are empty).
    #[must_use]
    pub fn views(&self) -> ([PaddedView<'_>; MAX_LEVEL + 1], usize) {
        let empty = PaddedView {
            data: &[],
            width: 0,
            height: 0,
            stride: 0,
            border: 0,
        };
        let mut out = [empty; MAX_LEVEL + 1];
        for (l, slot) in out.iter_mut().enumerate().take(self.count) {
            if let Some(v) = self.level(l) {
                *slot = v;
            }
        }
        (out, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect101_matches_opencv() {
        assert_eq!(reflect101(-1, 5), 1);
        assert_eq!(reflect101(-2, 5), 2);
        assert_eq!(reflect101(5, 5), 3);
        assert_eq!(reflect101(6, 5), 2);
        assert_eq!(reflect101(3, 1), 0);
    }

    /// Direct 5×5 evaluation as the reference.
    fn pyr_down_reference(src: &[u8], w: usize, h: usize) -> alloc::vec::Vec<u8> {
        let k = [1u32, 4, 6, 4, 1];
        let (dw, dh) = pyr_down_size(w, h);
        let mut out = alloc::vec![0u8; dw * dh];
        for dy in 0..dh {
            for dx in 0..dw {
                let mut s = 0;
                for (j, kj) in k.iter().enumerate() {
                    for (i, ki) in k.iter().enumerate() {
                        let y = reflect101(2 * dy as isize + j as isize - 2, h);
                        let x = reflect101(2 * dx as isize + i as isize - 2, w);
                        s += kj * ki * u32::from(src[y * w + x]);
                    }
                }
                out[dy * dw + dx] = ((s + 128) >> 8) as u8;
            }
        }
        out
    }

    #[test]
    fn pyr_down_matches_reference_on_odd_and_tiled_sizes() {
        for (w, h) in [(1, 1), (2, 3), (7, 5), (300, 9), (517, 4)] {
            let src: alloc::vec::Vec<u8> = (0..w * h)
                .map(|i| ((i * 7919 + (i / w) * 31) % 251) as u8)
                .collect();
            let (dw, dh) = pyr_down_size(w, h);
            let mut dst = alloc::vec![0u8; dw * dh];
            pyr_down(
                ImageView::new(w, h, w, &src).unwrap(),
                ImageViewMut::new(dw, dh, dw, &mut dst).unwrap(),
            )
            .unwrap();
            assert_eq!(dst, pyr_down_reference(&src, w, h), "{w}x{h}");
        }
    }

    #[test]
    fn pyramid_clamps_levels_and_replicates_borders() {
        let img = alloc::vec![7u8; 64 * 48];
        let mut p = Pyramid::new();
        let n = p
            .build(ImageView::new(64, 48, 64, &img).unwrap(), 5, 4, 21)
            .unwrap();
        assert_eq!(n, 2); // 64x48, 32x24; 16x12 is below 21
        let l1 = p.level(1).unwrap();
        assert_eq!((l1.width(), l1.height()), (32, 24));
        assert!(l1.data().iter().all(|&v| v == 7));
        assert!(p
            .build(ImageView::new(0, 0, 0, &[]).unwrap(), 3, 4, 1)
            .is_err());
    }
}
