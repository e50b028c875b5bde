//! Images: borrowed views with a row stride, an owned image behind `alloc`, and pixel conversions.
//!
//! Layout: row-major, pixel `(x, y)` of a view is `data[y * stride + x]`, `x < width <= stride`.
//! A view needs `data.len() >= (height - 1) * stride + width` elements (the last row may be short), so a
//! window of a larger image is a view too. Views hold no heap memory and work without `alloc`.
//!
//! Pixel types: gray `u8`, colour [`Rgb8`], TUM depth `u16` (value / 5000 m) and depth in metres `f32`
//! with `NaN` meaning "no depth".
//!
//! # Example
//! ```
//! use vision_core::image::{gray_from_rgb, ImageView, ImageViewMut};
//! let rgb = [[255u8, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]];
//! let mut gray = [0u8; 4];
//! let src = ImageView::new(2, 2, 2, &rgb).unwrap();
//! let dst = ImageViewMut::new(2, 2, 2, &mut gray).unwrap();
//! gray_from_rgb(src, dst).unwrap();
//! assert_eq!(gray, [77, 149, 29, 255]);
//! ```

use core::fmt;

#[cfg(feature = "alloc")]
use alloc::{vec, vec::Vec};

/// An 8-bit RGB pixel `[r, g, b]`.
pub type Rgb8 = [u8; 3];

/// TUM RGB-D depth scale: a 16-bit depth value `d` means `d / TUM_DEPTH_PER_M` metres.
pub const TUM_DEPTH_PER_M: f32 = 5000.0;

/// ITU-R BT.601 luma weights in 1/256 units (`0.299, 0.587, 0.114` rounded, summing to 256).
const BT601_WEIGHTS_256: [u32; 3] = [77, 150, 29];

/// Why an image or an image operation is not valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ImageError {
    /// The stride is smaller than the width.
    StrideTooSmall {
        /// Image width in pixels.
        width: usize,
        /// Given stride in pixels.
        stride: usize,
    },
    /// The buffer holds fewer pixels than the size needs.
    BufferTooSmall {
        /// Pixels needed.
        needed: usize,
        /// Pixels given.
        len: usize,
    },
    /// `from_vec` got a buffer whose length is not exactly `width * height`.
    WrongLength {
        /// `width * height`.
        expected: usize,
        /// Buffer length.
        len: usize,
    },
    /// `width * height` (or the buffer extent) overflows `usize`.
    SizeOverflow,
    /// Source and destination sizes differ.
    SizeMismatch {
        /// Source `(width, height)`.
        src: (usize, usize),
        /// Destination `(width, height)`.
        dst: (usize, usize),
    },
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::StrideTooSmall { width, stride } => {
                write!(f, "image stride {stride} is smaller than the width {width}")
            }
            Self::BufferTooSmall { needed, len } => {
                write!(f, "image buffer has {len} pixels, the size needs {needed}")
            }
            Self::WrongLength { expected, len } => {
                write!(
                    f,
                    "image buffer has {len} pixels, width * height is {expected}"
                )
            }
            Self::SizeOverflow => write!(f, "image size overflows usize"),
            Self::SizeMismatch { src, dst } => write!(
                f,
                "image sizes differ: source {}x{}, destination {}x{}",
                src.0, src.1, dst.0, dst.1
            ),
        }
    }
}

impl core::error::Error for ImageError {}

/// Checks `width <= stride` and that `len` pixels cover the image; returns the pixels needed.
fn check_layout(width: usize, height: usize, stride: usize, len: usize) -> Result<(), ImageError> {
    if stride < width {
        return Err(ImageError::StrideTooSmall { width, stride });
    }
    let needed = if width == 0 || height == 0 {
        0
    } else {
        (height - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(width))
            .ok_or(ImageError::SizeOverflow)?
    };
    if len < needed {
        return Err(ImageError::BufferTooSmall { needed, len });
    }
    Ok(())
}

/// A borrowed, read-only image with a row stride (in pixels).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageView<'a, T> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a [T],
}

impl<'a, T: Copy> ImageView<'a, T> {
    /// Wraps `data` as a `width` × `height` image whose rows start `stride` pixels apart.
    ///
    /// # Errors
    /// [`ImageError::StrideTooSmall`], [`ImageError::BufferTooSmall`] or [`ImageError::SizeOverflow`].
    pub fn new(
        width: usize,
        height: usize,
        stride: usize,
        data: &'a [T],
    ) -> Result<Self, ImageError> {
        check_layout(width, height, stride, data.len())?;
        Ok(Self {
            width,
            height,
            stride,
            data,
        })
    }

    /// Width in pixels.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Distance between row starts, in pixels.
    #[inline]
    #[must_use]
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// The underlying buffer (including any padding between rows).
    #[inline]
    #[must_use]
    pub fn data(&self) -> &'a [T] {
        self.data
    }

    /// The pixel at `(x, y)`, or `None` outside the image.
    #[inline]
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        if x < self.width && y < self.height {
            self.data.get(y * self.stride + x).copied()
        } else {
            None
        }
    }

    /// Row `y` (exactly `width` pixels), or `None` when `y >= height`.
    #[inline]
    #[must_use]
    pub fn row(&self, y: usize) -> Option<&'a [T]> {
        if y < self.height {
            let start = y * self.stride;
            self.data.get(start..start + self.width)
        } else {
            None
        }
    }

    /// The rows from top to bottom, each `width` pixels.
    pub fn rows(&self) -> impl Iterator<Item = &'a [T]> + 'a {
        let (data, width, stride) = (self.data, self.width, self.stride);
        (0..self.height).filter_map(move |y| data.get(y * stride..y * stride + width))
    }
}

/// A borrowed, writable image with a row stride (in pixels).
#[derive(Debug, PartialEq, Eq)]
pub struct ImageViewMut<'a, T> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a mut [T],
}

impl<'a, T: Copy> ImageViewMut<'a, T> {
    /// Wraps `data` as a writable `width` × `height` image whose rows start `stride` pixels apart.
    ///
    /// # Errors
    /// As [`ImageView::new`].
    pub fn new(
        width: usize,
        height: usize,
        stride: usize,
        data: &'a mut [T],
    ) -> Result<Self, ImageError> {
        check_layout(width, height, stride, data.len())?;
        Ok(Self {
            width,
            height,
            stride,
            data,
        })
    }

    /// Width in pixels.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Distance between row starts, in pixels.
    #[inline]
    #[must_use]
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// A read-only view of the same pixels.
    #[inline]
    #[must_use]
    pub fn as_view(&self) -> ImageView<'_, T> {
        ImageView {
            width: self.width,
            height: self.height,
            stride: self.stride,
            data: self.data,
        }
    }

    /// The pixel at `(x, y)`, or `None` outside the image.
    #[inline]
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        self.as_view().get(x, y)
    }

    /// A mutable reference to the pixel at `(x, y)`, or `None` outside the image.
    #[inline]
    pub fn get_mut(&mut self, x: usize, y: usize) -> Option<&mut T> {
        if x < self.width && y < self.height {
            self.data.get_mut(y * self.stride + x)
        } else {
            None
        }
    }

    /// Row `y` (exactly `width` pixels), or `None` when `y >= height`.
    #[inline]
    #[must_use]
    pub fn row(&self, y: usize) -> Option<&[T]> {
        if y < self.height {
            let start = y * self.stride;
            self.data.get(start..start + self.width)
        } else {
            None
        }
    }

    /// Mutable row `y` (exactly `width` pixels), or `None` when `y >= height`.
    #[inline]
    pub fn row_mut(&mut self, y: usize) -> Option<&mut [T]> {
        if y < self.height {
            let start = y * self.stride;
            self.data.get_mut(start..start + self.width)
        } else {
            None
        }
    }

    /// Sets every pixel to `value` (padding between rows is left alone).
    pub fn fill(&mut self, value: T) {
        for y in 0..self.height {
            if let Some(row) = self.row_mut(y) {
                row.fill(value);
            }
        }
    }
}

/// An owned, tightly packed image (`stride == width`).
#[cfg(feature = "alloc")]
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    width: usize,
    height: usize,
    data: Vec<T>,
}

#[cfg(feature = "alloc")]
impl<T: Copy> Image<T> {
    /// A `width` × `height` image with every pixel set to `fill`.
    ///
    /// # Errors
    /// [`ImageError::SizeOverflow`] when `width * height` overflows.
    pub fn new(width: usize, height: usize, fill: T) -> Result<Self, ImageError> {
        let len = width.checked_mul(height).ok_or(ImageError::SizeOverflow)?;
        Ok(Self {
            width,
            height,
            data: vec![fill; len],
        })
    }

    /// Takes `data` (row-major, `width * height` pixels) as an image.
    ///
    /// # Errors
    /// [`ImageError::WrongLength`] when the length is not `width * height`;
    /// [`ImageError::SizeOverflow`] when that product overflows.
    pub fn from_vec(width: usize, height: usize, data: Vec<T>) -> Result<Self, ImageError> {
        let expected = width.checked_mul(height).ok_or(ImageError::SizeOverflow)?;
        if data.len() != expected {
            return Err(ImageError::WrongLength {
                expected,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row-major.
    #[inline]
    #[must_use]
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The pixels, row-major, writable.
    #[inline]
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// The pixel buffer, row-major.
    #[inline]
    #[must_use]
    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// The pixel at `(x, y)`, or `None` outside the image.
    #[inline]
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        self.view().get(x, y)
    }

    /// A borrowed view of the whole image.
    #[inline]
    #[must_use]
    pub fn view(&self) -> ImageView<'_, T> {
        ImageView {
            width: self.width,
            height: self.height,
            stride: self.width,
            data: &self.data,
        }
    }

    /// A borrowed writable view of the whole image.
    #[inline]
    pub fn view_mut(&mut self) -> ImageViewMut<'_, T> {
        ImageViewMut {
            width: self.width,
            height: self.height,
            stride: self.width,
            data: &mut self.data,
        }
    }
}

/// Checks that `src` and `dst` have the same size.
fn check_same_size<S: Copy, D: Copy>(
    src: &ImageView<'_, S>,
    dst: &ImageViewMut<'_, D>,
) -> Result<(), ImageError> {
    if src.width() != dst.width() || src.height() != dst.height() {
        return Err(ImageError::SizeMismatch {
            src: (src.width(), src.height()),
            dst: (dst.width(), dst.height()),
        });
    }
    Ok(())
}

/// Applies `f` to every pixel of `src`, writing into `dst` of the same size.
fn map_pixels<S: Copy, D: Copy>(
    src: ImageView<'_, S>,
    mut dst: ImageViewMut<'_, D>,
    f: impl Fn(S) -> D,
) -> Result<(), ImageError> {
    check_same_size(&src, &dst)?;
    for (y, src_row) in src.rows().enumerate() {
        if let Some(dst_row) = dst.row_mut(y) {
            for (d, &s) in dst_row.iter_mut().zip(src_row) {
                *d = f(s);
            }
        }
    }
    Ok(())
}

/// Gray value of one RGB pixel: ITU-R BT.601 luma `0.299 R + 0.587 G + 0.114 B`, integer, rounded.
#[inline]
#[must_use]
pub fn gray_from_rgb_pixel(p: Rgb8) -> u8 {
    let [wr, wg, wb] = BT601_WEIGHTS_256;
    let sum = wr * u32::from(p[0]) + wg * u32::from(p[1]) + wb * u32::from(p[2]);
    // The weights sum to 256, so (sum + 128) >> 8 <= 255.
    ((sum + 128) >> 8) as u8
}

/// Converts RGB to gray with ITU-R BT.601 integer weights `(77, 150, 29) / 256`, rounded.
///
/// # Errors
/// [`ImageError::SizeMismatch`] when `src` and `dst` differ in size.
pub fn gray_from_rgb(
    src: ImageView<'_, Rgb8>,
    dst: ImageViewMut<'_, u8>,
) -> Result<(), ImageError> {
    map_pixels(src, dst, gray_from_rgb_pixel)
}

/// Depth in metres of one TUM 16-bit depth value: `value / 5000`, and `0` (no depth) becomes `NaN`.
#[inline]
#[must_use]
pub fn depth_m_from_tum_pixel(value: u16) -> f32 {
    if value == 0 {
        f32::NAN
    } else {
        f32::from(value) / TUM_DEPTH_PER_M
    }
}

/// Converts TUM 16-bit depth to metres: `value / 5000` ([`TUM_DEPTH_PER_M`]); `0` means "no depth" and
/// becomes `NaN`, so later arithmetic cannot mistake it for a point on the image plane.
///
/// # Errors
/// [`ImageError::SizeMismatch`] when `src` and `dst` differ in size.
pub fn depth_m_from_tum_u16(
    src: ImageView<'_, u16>,
    dst: ImageViewMut<'_, f32>,
) -> Result<(), ImageError> {
    map_pixels(src, dst, depth_m_from_tum_pixel)
}

/// TUM 16-bit depth value of a depth in metres: `depth_m * 5000` rounded half up; `NaN`, `<= 0` and
/// depths beyond `65535 / 5000` m (about 13.1 m) become `0` = no depth.
#[inline]
#[must_use]
pub fn tum_from_depth_m_pixel(depth_m: f32) -> u16 {
    // f64 keeps the product exact enough that every u16 value survives a round trip through f32.
    let scaled = f64::from(depth_m) * f64::from(TUM_DEPTH_PER_M) + 0.5;
    if scaled >= 1.0 && scaled < f64::from(u16::MAX) + 1.0 {
        // In range and positive, so the truncating cast is a floor, i.e. rounding half up.
        scaled as u16
    } else {
        0
    }
}

/// Converts depth in metres to TUM 16-bit depth ([`tum_from_depth_m_pixel`] per pixel), the inverse
/// of [`depth_m_from_tum_u16`] up to the 1/5000 m quantum.
///
/// # Errors
/// [`ImageError::SizeMismatch`] when `src` and `dst` differ in size.
pub fn tum_u16_from_depth_m(
    src: ImageView<'_, f32>,
    dst: ImageViewMut<'_, u16>,
) -> Result<(), ImageError> {
    map_pixels(src, dst, tum_from_depth_m_pixel)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::string::ToString;
    #[cfg(feature = "alloc")]
    use std::vec;

    #[test]
    fn view_layout_is_validated() {
        let data = [0u8; 10];
        assert_eq!(
            ImageView::new(4, 2, 3, &data),
            Err(ImageError::StrideTooSmall {
                width: 4,
                stride: 3
            })
        );
        // 3 rows of stride 4, last row 3 wide: needs 2 * 4 + 3 = 11.
        assert_eq!(
            ImageView::new(3, 3, 4, &data),
            Err(ImageError::BufferTooSmall {
                needed: 11,
                len: 10
            })
        );
        assert!(ImageView::new(3, 3, 4, &data[..]).is_err());
        assert!(ImageView::new(2, 3, 4, &data).is_ok());
        assert!(ImageView::new(0, 0, 0, &data[..0]).is_ok());
        assert_eq!(
            ImageView::new(2, usize::MAX, usize::MAX, &data),
            Err(ImageError::SizeOverflow)
        );
    }

    #[test]
    fn get_and_rows_respect_stride() {
        // 3x2 image in a stride-4 buffer; the padding holds 99.
        let data = [1u8, 2, 3, 99, 4, 5, 6];
        let v = ImageView::new(3, 2, 4, &data).unwrap();
        assert_eq!(v.get(2, 1), Some(6));
        assert_eq!(v.get(3, 0), None);
        assert_eq!(v.get(0, 2), None);
        assert_eq!(v.row(1), Some(&[4u8, 5, 6][..]));
        assert_eq!(v.row(2), None);
        let rows: [&[u8]; 2] = [&[1, 2, 3], &[4, 5, 6]];
        assert!(v.rows().eq(rows.iter().copied()));
    }

    #[test]
    fn view_mut_writes_inside_only() {
        let mut data = [0u8; 7];
        let mut v = ImageViewMut::new(3, 2, 4, &mut data).unwrap();
        v.fill(7);
        *v.get_mut(1, 1).unwrap() = 9;
        assert!(v.get_mut(3, 0).is_none());
        assert_eq!(v.get(1, 1), Some(9));
        assert_eq!(v.row(0), Some(&[7u8, 7, 7][..]));
        assert_eq!(data, [7, 7, 7, 0, 7, 9, 7]);
    }

    #[test]
    fn gray_uses_bt601_weights() {
        assert_eq!(gray_from_rgb_pixel([0, 0, 0]), 0);
        assert_eq!(gray_from_rgb_pixel([255, 255, 255]), 255);
        assert_eq!(gray_from_rgb_pixel([255, 0, 0]), 77);
        assert_eq!(gray_from_rgb_pixel([0, 255, 0]), 149);
        assert_eq!(gray_from_rgb_pixel([0, 0, 255]), 29);
        // Within one level of the floating-point formula everywhere on a coarse grid.
        for r in (0..=255u8).step_by(15) {
            for g in (0..=255u8).step_by(15) {
                for b in (0..=255u8).step_by(15) {
                    let exact = 0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b);
                    let got = f64::from(gray_from_rgb_pixel([r, g, b]));
                    assert!((got - exact).abs() <= 1.0, "{r} {g} {b}: {got} vs {exact}");
                }
            }
        }
    }

    #[test]
    fn gray_from_rgb_checks_sizes_and_strides() {
        let rgb = [[10u8, 20, 30]; 6];
        let mut gray = [0u8; 4];
        let src = ImageView::new(2, 2, 3, &rgb).unwrap();
        let dst = ImageViewMut::new(2, 2, 2, &mut gray).unwrap();
        gray_from_rgb(src, dst).unwrap();
        assert_eq!(gray, [gray_from_rgb_pixel([10, 20, 30]); 4]);
        let mut small = [0u8; 2];
        let dst = ImageViewMut::new(2, 1, 2, &mut small).unwrap();
        assert_eq!(
            gray_from_rgb(src, dst),
            Err(ImageError::SizeMismatch {
                src: (2, 2),
                dst: (2, 1)
            })
        );
    }

    #[test]
    fn tum_depth_zero_is_nan() {
        let raw = [0u16, 5000, 1, 65535];
        let mut m = [0f32; 4];
        depth_m_from_tum_u16(
            ImageView::new(4, 1, 4, &raw).unwrap(),
            ImageViewMut::new(4, 1, 4, &mut m).unwrap(),
        )
        .unwrap();
        assert!(m[0].is_nan());
        assert_eq!(m[1], 1.0);
        assert_eq!(m[2], 1.0 / 5000.0);
        assert_eq!(m[3], 65535.0 / 5000.0);
    }

    #[test]
    fn tum_depth_encoding_round_trips_and_rejects() {
        for v in [1u16, 2, 4999, 5000, 12345, 65534, 65535] {
            assert_eq!(tum_from_depth_m_pixel(depth_m_from_tum_pixel(v)), v);
        }
        for bad in [
            f32::NAN,
            0.0,
            -1.0,
            13.2,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.00009,
        ] {
            assert_eq!(tum_from_depth_m_pixel(bad), 0, "{bad}");
        }
        assert_eq!(tum_from_depth_m_pixel(1.00011), 5001);
        let src = [1.0f32, f32::NAN];
        let mut dst = [7u16; 2];
        tum_u16_from_depth_m(
            ImageView::new(2, 1, 2, &src).unwrap(),
            ImageViewMut::new(2, 1, 2, &mut dst).unwrap(),
        )
        .unwrap();
        assert_eq!(dst, [5000, 0]);
    }

    #[test]
    fn errors_display() {
        let e = ImageError::SizeMismatch {
            src: (2, 3),
            dst: (4, 5),
        };
        assert_eq!(
            e.to_string(),
            "image sizes differ: source 2x3, destination 4x5"
        );
    }

    #[cfg(feature = "alloc")]
    #[test]
    fn owned_image() {
        let mut img = Image::new(3, 2, 0u8).unwrap();
        *img.view_mut().get_mut(2, 1).unwrap() = 5;
        assert_eq!(img.get(2, 1), Some(5));
        assert_eq!(img.view().stride(), 3);
        assert_eq!(img.data()[5], 5);
        assert_eq!(
            Image::from_vec(2, 2, vec![0u8; 3]),
            Err(ImageError::WrongLength {
                expected: 4,
                len: 3
            })
        );
        assert!(Image::new(usize::MAX, 2, 0u8).is_err());
        let img = Image::from_vec(2, 1, vec![1u8, 2]).unwrap();
        assert_eq!(img.into_vec(), vec![1, 2]);
    }
}
