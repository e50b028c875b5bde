//! Per-pixel Gaussian motion model of paper 001 (Kenney, Buckley & Brock, section III-A), in
//! integer arithmetic only: no floats, no heap, the caller owns the buffers.
//!
//! # The model
//! The first `n` frames ([`PixelModelParams::n_learn`], 10 in the paper) give every pixel a
//! Gaussian `N(μ, σ)`, whose σ is the sensor's noise at that pixel. Afterwards the motion
//! probability of a pixel value `p` is
//!
//! ```text
//! t = clamp((|p − μ| − T_in·σ) / ((T_out − T_in)·σ), 0, 1),    output = 255·t as a level 0..=255
//! ```
//!
//! so 0 within `T_in·σ` of the mean, 255 beyond `T_out·σ`, linear between (`T_in = 5`,
//! `T_out = 15` in the paper). After each frame the mean follows the pixel, `μ := p`; σ stays as
//! learned. [`Phase::Detecting`] counts the pixels with a non-zero output: the paper's new-object
//! tests compare that count with `T_motion` and `T_manip`.
//!
//! σ is the sample standard deviation (Bessel's `n − 1`) of the `n` learning values, floored at
//! [`PixelModelParams::sigma_min_q8`]: a noise-free pixel (a synthetic stream, a saturated
//! region) would otherwise get σ = 0 and report every one-level change as certain motion. The
//! floor is not in the paper; its default, one gray level, is the smallest σ a u8 camera can
//! meaningfully claim (the quantisation noise alone is 0.29 levels).
//!
//! Colour: every channel has its own σ, and a pixel's output is the **maximum over the three
//! channels** of the per-channel output, i.e. the probability of the channel with the largest
//! normalised deviation `|p_c − μ_c| / σ_c` (the per-channel map is monotone in it). A pixel
//! moves when any channel leaves its noise band.
//!
//! # Fixed point and rounding
//! Everything is an integer; `_q8` values are Q8.8, i.e. 1/256 gray level.
//!
//! - Learning adds `p·2²⁰ + p²` to one `u32` per sample (a sample is one channel of one pixel):
//!   `Σp` in the top 12 bits, `Σp²` in the low 20. This is exact for up to [`MAX_N_LEARN`] = 16
//!   frames (`16·255² < 2²⁰`, `16·255·2²⁰ + 16·255² < 2³²`).
//! - After the last learning frame, `σ_q8 = round(256·√((nΣp² − (Σp)²) / (n(n − 1))))`, exactly
//!   rounded (integer square root, then a comparison decides the rounding, half up), then
//!   `σ_q8 := max(σ_q8, sigma_min_q8)`. The same `u32` then holds the two per-sample constants of
//!   the detection pass: `lo = T_in·σ_q8` (the noise band, Q8.8, exact) in the top half and the
//!   reciprocal `r = ⌈255·2¹⁶ / span⌉`, `span = (T_out − T_in)·σ_q8`, in the low half. A σ above
//!   `65535 / (256·T_in)` gray levels (51 at `T_in = 5`) is stored clamped to that, which changes
//!   no output: the band `T_in·σ` then exceeds 255 levels and the pixel never reports motion.
//! - Per frame and sample: `e = max(256·|p − μ| − lo, 0)` (16 bits), `out = min(255, ⌈e·r / 2¹⁶⌉)`:
//!   one compare-subtract, one 16×16-bit multiply, a shift and a clamp, no division and no branch.
//!
//! Rounding: with σ = `σ_q8 / 256`, the exact level `q = min(255, ⌈255·t⌉)` is the smallest
//! level not below the probability, and the output is `q` or `q + 1`, never less: `r` is rounded
//! up, so `e·r / 2¹⁶` overestimates `255·e / span` by less than `e / 2¹⁶ ≤ span / 2¹⁶` levels
//! (0.04 levels at σ = 1, 0.12 at σ = 3). The zero set is exact: the output is 0 if and only if
//! `|p − μ| ≤ T_in·σ`, because `e > 0` gives `e·r ≥ 1`; a deviation of `T_out·σ` or more gives
//! 255.
//!
//! # Memory
//! Two caller buffers of [`buffer_len`]`(width, height, channels)` elements each: `mean` (`u8`,
//! the previous frame) and `model` (`u32`: the learning sums, then the thresholds), so 5 bytes a
//! sample (1.5 MB for 640×480 gray, 384 kB for 320×240 gray). Any storage that is
//! `AsRef + AsMut` of the element slice works: `&mut [u8]` or a static array on a
//! microcontroller, a `Vec` with `std`.
//!
//! # Example
//! ```
//! use vision_core::image::{ImageView, ImageViewMut};
//! use vision_core::pixel_model::{buffer_len, Channels, Phase, PixelModel, PixelModelParams};
//! const W: usize = 8;
//! const H: usize = 4;
//! const N: usize = match buffer_len(W, H, Channels::Gray) {
//!     Some(n) => n,
//!     None => panic!(),
//! };
//! let (mut mean, mut model) = ([0u8; N], [0u32; N]);
//! let params = PixelModelParams::default(); // n = 10, T_in = 5, T_out = 15, σ_min = 1 level
//! let mut pm = PixelModel::new(W, H, Channels::Gray, params, &mut mean, &mut model).unwrap();
//! let mut out = [0u8; N];
//! let still = [100u8; N];
//! for i in 0..10 {
//!     let phase = pm
//!         .update(ImageView::new(W, H, W, &still).unwrap(), ImageViewMut::new(W, H, W, &mut out).unwrap())
//!         .unwrap();
//!     assert_eq!(phase, Phase::Learning { frames_left: 9 - i });
//! }
//! // A noise-free stream has σ = σ_min = 1: 5 levels are noise, 10 are half, 15 certain motion.
//! let mut moved = still;
//! moved[..3].copy_from_slice(&[105, 110, 115]);
//! let phase = pm
//!     .update(ImageView::new(W, H, W, &moved).unwrap(), ImageViewMut::new(W, H, W, &mut out).unwrap())
//!     .unwrap();
//! assert_eq!(phase, Phase::Detecting { moving_pixels: 2 });
//! assert_eq!(out[..4], [0, 128, 255, 0]);
//! ```

use core::fmt;

use crate::image::{ImageView, ImageViewMut, Rgb8};

/// Most learning frames the packed `u32` sums hold exactly (`n·255² < 2²⁰`).
pub const MAX_N_LEARN: u8 = 16;
/// One gray level in Q8.8.
pub const ONE_LEVEL_Q8: u16 = 1 << Q8_SHIFT;
/// The largest output level, probability 1.
pub const PROB_MAX: u8 = 255;

/// Fractional bits of the `_q8` values.
const Q8_SHIFT: u32 = 8;
/// Fractional bits of the reciprocal `r`.
const RECIP_SHIFT: u32 = 16;
/// Added before the shift to round the product up (`2¹⁶ − 1`).
const RECIP_CEIL: u32 = (1 << RECIP_SHIFT) - 1;
/// Learning: `Σp` sits above this bit, `Σp²` below.
const SUM_SHIFT: u32 = 20;
/// Mask of `Σp²` in a learning accumulator.
const SUM_SQ_MASK: u32 = (1 << SUM_SHIFT) - 1;
/// Detection: `lo` sits in the top half of a model word, `r` in the bottom half.
const LO_SHIFT: u32 = 16;
/// Smallest noise band width `(T_out − T_in)·σ` in Q8.8 (one level): keeps `r < 2¹⁶`.
const MIN_SPAN_Q8: u32 = ONE_LEVEL_Q8 as u32;

/// Parameters of the model; the defaults are the paper's (section IV: `n = 10`, `T_in = 5`,
/// `T_out = 15`) plus a σ floor of one gray level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelModelParams {
    /// Frames that build the noise model, `2..=MAX_N_LEARN` (default 10, the paper's `n`).
    pub n_learn: u8,
    /// Deviation, in σ, up to which a pixel is noise: probability 0. `>= 1` (default 5).
    pub t_in: u8,
    /// Deviation, in σ, beyond which a pixel surely moved: probability 1. `> t_in` (default 15).
    pub t_out: u8,
    /// Floor of the learned σ, Q8.8 gray levels (default 256 = one level; not in the paper).
    /// `(t_out − t_in)·sigma_min_q8` must be at least one level (256).
    pub sigma_min_q8: u16,
}

impl Default for PixelModelParams {
    fn default() -> Self {
        Self {
            n_learn: 10,
            t_in: 5,
            t_out: 15,
            sigma_min_q8: ONE_LEVEL_Q8,
        }
    }
}

impl PixelModelParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`PixelModelError::LearnFrames`], [`PixelModelError::ZeroInnerThreshold`],
    /// [`PixelModelError::ThresholdsInverted`] or [`PixelModelError::SigmaFloorTooSmall`].
    pub fn validate(&self) -> Result<(), PixelModelError> {
        if !(2..=MAX_N_LEARN).contains(&self.n_learn) {
            return Err(PixelModelError::LearnFrames {
                n_learn: self.n_learn,
            });
        }
        if self.t_in == 0 {
            return Err(PixelModelError::ZeroInnerThreshold);
        }
        if self.t_out <= self.t_in {
            return Err(PixelModelError::ThresholdsInverted {
                t_in: self.t_in,
                t_out: self.t_out,
            });
        }
        let width = u32::from(self.t_out - self.t_in);
        if width * u32::from(self.sigma_min_q8) < MIN_SPAN_Q8 {
            return Err(PixelModelError::SigmaFloorTooSmall {
                sigma_min_q8: self.sigma_min_q8,
                // ⌈256 / width⌉ <= 256, fits.
                needed_q8: MIN_SPAN_Q8.div_ceil(width) as u16,
            });
        }
        Ok(())
    }
}

/// Gray (one channel) or RGB (three).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channels {
    /// One `u8` channel.
    Gray,
    /// Three `u8` channels, [`Rgb8`].
    Rgb,
}

impl Channels {
    /// Channels per pixel: 1 or 3.
    #[inline]
    #[must_use]
    pub const fn count(self) -> usize {
        match self {
            Self::Gray => 1,
            Self::Rgb => 3,
        }
    }
}

impl fmt::Display for Channels {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Gray => "gray",
            Self::Rgb => "RGB",
        })
    }
}

/// Elements of each buffer (`mean: [u8]`, `model: [u32]`) for a `width` × `height` model:
/// `width·height·channels`, or `None` when that overflows `usize` or the pixel count exceeds
/// `u32` (the moving-pixel count is a `u32`).
#[must_use]
pub const fn buffer_len(width: usize, height: usize, channels: Channels) -> Option<usize> {
    let Some(pixels) = width.checked_mul(height) else {
        return None;
    };
    if pixels > u32::MAX as usize {
        return None;
    }
    pixels.checked_mul(channels.count())
}

/// What [`PixelModel::update`] did with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// The frame went into the noise model; the output is all zeros. `frames_left` more frames
    /// are learned (0: the model is complete and the next frame is detected).
    Learning {
        /// Learning frames still to come.
        frames_left: u8,
    },
    /// The frame was compared with the model.
    Detecting {
        /// Pixels with a non-zero output (motion probability above 0).
        moving_pixels: u32,
    },
}

/// Why a model cannot be built or a frame not processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PixelModelError {
    /// `n_learn` is outside `2..=MAX_N_LEARN` (a variance needs two frames; the packed sums
    /// hold 16).
    LearnFrames {
        /// The given `n_learn`.
        n_learn: u8,
    },
    /// `t_in` is 0: every deviation would be motion.
    ZeroInnerThreshold,
    /// `t_out <= t_in`.
    ThresholdsInverted {
        /// The given `t_in`.
        t_in: u8,
        /// The given `t_out`.
        t_out: u8,
    },
    /// `(t_out − t_in)·sigma_min_q8` is below one gray level.
    SigmaFloorTooSmall {
        /// The given floor, Q8.8.
        sigma_min_q8: u16,
        /// The smallest floor the thresholds allow, Q8.8.
        needed_q8: u16,
    },
    /// A caller buffer holds fewer elements than [`buffer_len`].
    BufferTooSmall {
        /// `"mean"` or `"model"`.
        buffer: &'static str,
        /// Elements needed.
        needed: usize,
        /// Elements given.
        len: usize,
    },
    /// `width·height·channels` overflows `usize`, or the pixel count `u32`.
    SizeOverflow,
    /// A frame or output image has another size than the model.
    SizeMismatch {
        /// `"frame"` or `"output"`.
        image: &'static str,
        /// The model's `(width, height)`.
        expected: (usize, usize),
        /// The image's `(width, height)`.
        got: (usize, usize),
    },
    /// A gray frame for an RGB model, or the other way round.
    ChannelMismatch {
        /// The model's channels.
        model: Channels,
        /// The frame's channels.
        frame: Channels,
    },
}

impl fmt::Display for PixelModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LearnFrames { n_learn } => write!(
                f,
                "pixel model: n_learn {n_learn} is outside 2..={MAX_N_LEARN}"
            ),
            Self::ZeroInnerThreshold => write!(f, "pixel model: t_in is 0"),
            Self::ThresholdsInverted { t_in, t_out } => {
                write!(f, "pixel model: t_out {t_out} is not above t_in {t_in}")
            }
            Self::SigmaFloorTooSmall {
                sigma_min_q8,
                needed_q8,
            } => write!(
                f,
                "pixel model: sigma_min_q8 {sigma_min_q8} is below {needed_q8}, \
                 (t_out - t_in) * sigma_min must be at least one gray level"
            ),
            Self::BufferTooSmall {
                buffer,
                needed,
                len,
            } => write!(
                f,
                "pixel model: {buffer} buffer has {len} elements, the size needs {needed}"
            ),
            Self::SizeOverflow => write!(f, "pixel model: image size overflows"),
            Self::SizeMismatch {
                image,
                expected,
                got,
            } => write!(
                f,
                "pixel model: {image} is {}x{}, the model {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            Self::ChannelMismatch { model, frame } => {
                write!(f, "pixel model: {frame} frame, the model is {model}")
            }
        }
    }
}

impl core::error::Error for PixelModelError {}

/// The motion model of a fixed-size image stream, over caller storage.
///
/// `Mean` holds `u8`s and `Model` `u32`s, [`buffer_len`] of each: `&mut [T]`, `&mut [T; N]`,
/// `Vec<T>` or anything else that is `AsRef<[T]> + AsMut<[T]>`. Longer buffers are fine (only the
/// front is used).
#[derive(Debug)]
pub struct PixelModel<Mean, Model> {
    params: PixelModelParams,
    width: usize,
    height: usize,
    channels: Channels,
    /// Samples, `width·height·channels`.
    len: usize,
    /// Learning frames seen so far, up to `n_learn`.
    learned: u8,
    mean: Mean,
    model: Model,
}

/// A model over borrowed slices, as firmware passes them.
pub type PixelModelRef<'buf> = PixelModel<&'buf mut [u8], &'buf mut [u32]>;

impl<Mean, Model> PixelModel<Mean, Model>
where
    Mean: AsRef<[u8]> + AsMut<[u8]>,
    Model: AsRef<[u32]> + AsMut<[u32]>,
{
    /// A model for `width` × `height` frames of `channels`, learning from the next
    /// `params.n_learn` frames. Clears the front of `model`.
    ///
    /// # Errors
    /// The errors of [`PixelModelParams::validate`], [`PixelModelError::SizeOverflow`], or
    /// [`PixelModelError::BufferTooSmall`] naming the short buffer.
    pub fn new(
        width: usize,
        height: usize,
        channels: Channels,
        params: PixelModelParams,
        mean: Mean,
        model: Model,
    ) -> Result<Self, PixelModelError> {
        params.validate()?;
        let len = buffer_len(width, height, channels).ok_or(PixelModelError::SizeOverflow)?;
        for (buffer, have) in [
            ("mean", mean.as_ref().len()),
            ("model", model.as_ref().len()),
        ] {
            if have < len {
                return Err(PixelModelError::BufferTooSmall {
                    buffer,
                    needed: len,
                    len: have,
                });
            }
        }
        let mut pm = Self {
            params,
            width,
            height,
            channels,
            len,
            learned: 0,
            mean,
            model,
        };
        pm.reset();
        Ok(pm)
    }

    /// Forgets the noise model: the next `n_learn` frames learn it again (after the camera
    /// moved, say).
    pub fn reset(&mut self) {
        self.learned = 0;
        let len = self.len;
        self.model.as_mut()[..len].fill(0);
    }

    /// The parameters.
    #[inline]
    #[must_use]
    pub fn params(&self) -> &PixelModelParams {
        &self.params
    }

    /// Frame width in pixels.
    #[inline]
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Frame height in pixels.
    #[inline]
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Gray or RGB.
    #[inline]
    #[must_use]
    pub fn channels(&self) -> Channels {
        self.channels
    }

    /// Learning frames still to come (0 once the model detects).
    #[inline]
    #[must_use]
    pub fn frames_left(&self) -> u8 {
        self.params.n_learn - self.learned
    }

    /// The current means (the last frame), row-major, `channels` interleaved.
    #[inline]
    #[must_use]
    pub fn mean(&self) -> &[u8] {
        &self.mean.as_ref()[..self.len]
    }

    /// The learned σ of channel `channel` of pixel `(x, y)`, Q8.8 gray levels, after the floor
    /// and the clamp at `65535 / T_in` (module docs); `None` while learning or outside the image.
    #[must_use]
    pub fn sigma_q8(&self, x: usize, y: usize, channel: usize) -> Option<u16> {
        let c = self.channels.count();
        if self.frames_left() > 0 || x >= self.width || y >= self.height || channel >= c {
            return None;
        }
        let word = self.model.as_ref()[(y * self.width + x) * c + channel];
        // lo = t_in·σ exactly (the clamp keeps it below 2¹⁶).
        Some(((word >> LO_SHIFT) / u32::from(self.params.t_in)) as u16)
    }

    /// The buffers back.
    #[must_use]
    pub fn into_buffers(self) -> (Mean, Model) {
        (self.mean, self.model)
    }

    /// Processes a gray frame: learns from it during the first `n_learn` frames (`out` all
    /// zeros), then writes the motion level `0..=255` of every pixel to `out`. Either way the
    /// means become the frame. Padding between the rows of `out` is left alone.
    ///
    /// # Errors
    /// [`PixelModelError::ChannelMismatch`] for an RGB model, [`PixelModelError::SizeMismatch`]
    /// when `frame` or `out` differ in size from the model; nothing changes then.
    pub fn update(
        &mut self,
        frame: ImageView<'_, u8>,
        out: ImageViewMut<'_, u8>,
    ) -> Result<Phase, PixelModelError> {
        self.check(Channels::Gray, (frame.width(), frame.height()), &out)?;
        Ok(self.run(frame.rows(), out, |src| src, detect_gray_row))
    }

    /// Processes an RGB frame as [`PixelModel::update`] does a gray one; a pixel's level is the
    /// largest of its three channels' levels (module docs).
    ///
    /// # Errors
    /// [`PixelModelError::ChannelMismatch`] for a gray model, [`PixelModelError::SizeMismatch`]
    /// when `frame` or `out` differ in size from the model; nothing changes then.
    pub fn update_rgb(
        &mut self,
        frame: ImageView<'_, Rgb8>,
        out: ImageViewMut<'_, u8>,
    ) -> Result<Phase, PixelModelError> {
        self.check(Channels::Rgb, (frame.width(), frame.height()), &out)?;
        Ok(self.run(frame.rows(), out, <[Rgb8]>::as_flattened, detect_rgb_row))
    }

    fn check(
        &self,
        channels: Channels,
        frame: (usize, usize),
        out: &ImageViewMut<'_, u8>,
    ) -> Result<(), PixelModelError> {
        if channels != self.channels {
            return Err(PixelModelError::ChannelMismatch {
                model: self.channels,
                frame: channels,
            });
        }
        let expected = (self.width, self.height);
        for (image, got) in [("frame", frame), ("output", (out.width(), out.height()))] {
            if got != expected {
                return Err(PixelModelError::SizeMismatch {
                    image,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    /// The frame loop shared by gray and RGB; sizes are checked.
    fn run<'a, P: Copy + 'a>(
        &mut self,
        rows: impl Iterator<Item = &'a [P]>,
        mut out: ImageViewMut<'_, u8>,
        flat: fn(&'a [P]) -> &'a [u8],
        detect_row: DetectRow,
    ) -> Phase {
        let row_len = self.width * self.channels.count();
        let len = self.len;
        if row_len == 0 || self.height == 0 {
            return self.advance_empty();
        }
        let mean = &mut self.mean.as_mut()[..len];
        let model = &mut self.model.as_mut()[..len];
        let rows = rows
            .zip(mean.chunks_exact_mut(row_len))
            .zip(model.chunks_exact_mut(row_len))
            .enumerate();
        if self.learned < self.params.n_learn {
            for (y, ((src, mean_row), model_row)) in rows {
                let src = flat(src);
                learn_row(src, model_row);
                mean_row.copy_from_slice(src);
                if let Some(o) = out.row_mut(y) {
                    o.fill(0);
                }
            }
            self.learned += 1;
            let frames_left = self.params.n_learn - self.learned;
            if frames_left == 0 {
                let params = self.params;
                for word in model.iter_mut() {
                    *word = thresholds_from_sums(*word, &params);
                }
            }
            Phase::Learning { frames_left }
        } else {
            let mut moving_pixels = 0;
            for (y, ((src, mean_row), model_row)) in rows {
                if let Some(o) = out.row_mut(y) {
                    moving_pixels += detect_row(flat(src), mean_row, model_row, o);
                }
            }
            Phase::Detecting { moving_pixels }
        }
    }

    /// [`PixelModel::run`] for an image without pixels: only the frame count moves.
    fn advance_empty(&mut self) -> Phase {
        if self.learned < self.params.n_learn {
            self.learned += 1;
            Phase::Learning {
                frames_left: self.params.n_learn - self.learned,
            }
        } else {
            Phase::Detecting { moving_pixels: 0 }
        }
    }
}

/// A detection row kernel: `(frame, mean, model, out) -> moving pixels`.
type DetectRow = fn(&[u8], &mut [u8], &[u32], &mut [u8]) -> u32;

/// Adds one row of samples to the packed learning sums `Σp·2²⁰ + Σp²`.
#[inline]
fn learn_row(src: &[u8], acc: &mut [u32]) {
    for (a, &p) in acc.iter_mut().zip(src) {
        let p = u32::from(p);
        // No carry into Σp: at most MAX_N_LEARN frames, 16·255² < 2²⁰.
        *a += (p << SUM_SHIFT) | (p * p);
    }
}

/// The detection word `lo << 16 | r` of one sample from its learning sums (module docs).
fn thresholds_from_sums(acc: u32, params: &PixelModelParams) -> u32 {
    let n = u64::from(params.n_learn);
    let sum = u64::from(acc >> SUM_SHIFT);
    let sum_sq = u64::from(acc & SUM_SQ_MASK);
    // n·Σp² − (Σp)² = n(n − 1)·s² >= 0 (Cauchy–Schwarz); saturating only guards the invariant.
    let num = (n * sum_sq).saturating_sub(sum * sum);
    let m = n * (n - 1);
    // σ_q8² = 2¹⁶·num / m; floor of the root, then round half up: √(x/m) >= s + ½ ⟺
    // 4x >= (4s² + 4s + 1)·m.
    let x = num << (2 * Q8_SHIFT);
    let s = (x / m).isqrt();
    let sigma = s + u64::from(4 * x >= (4 * s * s + 4 * s + 1) * m);
    sigma_word(sigma, params)
}

/// The detection word `lo << 16 | r` of a sample with standard deviation `sigma_q8` (before the
/// floor and the clamp).
fn sigma_word(sigma_q8: u64, params: &PixelModelParams) -> u32 {
    let t_in = u32::from(params.t_in);
    // Clamp so that lo = t_in·σ fits 16 bits; with t_in <= 255 the clamped lo is > 255·256,
    // beyond any deviation, so the clamp changes no output.
    let sigma_max = u32::from(u16::MAX) / t_in;
    // <= sigma_max < 2¹⁶ after the min, so the cast is exact.
    let sigma = sigma_q8
        .max(u64::from(params.sigma_min_q8))
        .min(u64::from(sigma_max)) as u32;
    let lo = t_in * sigma;
    // >= MIN_SPAN_Q8 by validate (or, clamped, >= 65535 / 255 > 256), so r <= 255·256 < 2¹⁶.
    let span = u32::from(params.t_out - params.t_in) * sigma;
    let r = (u32::from(PROB_MAX) << RECIP_SHIFT).div_ceil(span);
    (lo << LO_SHIFT) | r
}

/// The motion level of one sample `p` with mean `mu` and detection word `word`: branchless,
/// 16-bit operands.
#[inline(always)]
fn level(p: u8, mu: u8, word: u32) -> u8 {
    let lo = (word >> LO_SHIFT) as u16;
    let r = word as u16;
    let e = (u16::from(p.abs_diff(mu)) << Q8_SHIFT).saturating_sub(lo);
    // e, r <= 65280: the product and the rounding constant fit 32 bits.
    let up = (u32::from(e) * u32::from(r) + RECIP_CEIL) >> RECIP_SHIFT;
    up.min(u32::from(PROB_MAX)) as u8
}

/// Detects one gray row, the means following; returns the moving pixels.
fn detect_gray_row(src: &[u8], mean: &mut [u8], model: &[u32], out: &mut [u8]) -> u32 {
    let mut moving = 0u32;
    for (((o, &p), mu), &w) in out.iter_mut().zip(src).zip(mean.iter_mut()).zip(model) {
        let l = level(p, *mu, w);
        *mu = p;
        *o = l;
        moving += u32::from(l != 0);
    }
    moving
}

/// Pixels per block of [`detect_rgb_row`]: its per-sample levels sit in a stack array of three
/// times this many bytes.
const RGB_BLOCK_PX: usize = 64;

/// Detects one RGB row (`src`, `mean`, `model` channel-interleaved), the means following; a
/// pixel's level is the largest of its channels'. The samples go through the gray kernel in
/// blocks (so it vectorises as for gray), then each pixel takes the maximum of its three.
fn detect_rgb_row(src: &[u8], mean: &mut [u8], model: &[u32], out: &mut [u8]) -> u32 {
    let mut levels = [0u8; 3 * RGB_BLOCK_PX];
    let mut moving = 0u32;
    for (((o, s), mu), w) in out
        .chunks_mut(RGB_BLOCK_PX)
        .zip(src.chunks(3 * RGB_BLOCK_PX))
        .zip(mean.chunks_mut(3 * RGB_BLOCK_PX))
        .zip(model.chunks(3 * RGB_BLOCK_PX))
    {
        let lv = &mut levels[..s.len()];
        for (((l, &p), mu), &w) in lv.iter_mut().zip(s).zip(mu.iter_mut()).zip(w) {
            *l = level(p, *mu, w);
            *mu = p;
        }
        let (lv, _) = lv.as_chunks::<3>();
        for (o, l) in o.iter_mut().zip(lv) {
            let v = l[0].max(l[1]).max(l[2]);
            *o = v;
            moving += u32::from(v != 0);
        }
    }
    moving
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use proptest::prelude::*;
    use std::string::ToString;
    use std::vec;
    use std::vec::Vec;

    /// The fixed-point level exceeds the exact ceiling by at most this (module docs).
    const LEVEL_TOL: i32 = 1;
    /// Subtracted before the reference's ceiling (see `reference_level`).
    const CEIL_SLACK: f64 = 1e-9;

    /// The exact level `min(255, ⌈255·t⌉)` for deviation `d` and σ = `sigma_q8 / 256`, in `f64`.
    fn reference_level(d: u8, sigma_q8: u16, params: &PixelModelParams) -> u8 {
        let sigma = f64::from(sigma_q8) / 256.0;
        let (t_in, t_out) = (f64::from(params.t_in), f64::from(params.t_out));
        let t = (f64::from(d) - t_in * sigma) / ((t_out - t_in) * sigma);
        if t <= 0.0 {
            0
        } else {
            // 255·t is a fraction with denominator < 2²⁵, so an exact non-integer is more than
            // 1e-8 above the integer below: the slack only absorbs f64 error at integers.
            (255.0 * t.min(1.0) - CEIL_SLACK).ceil() as u8
        }
    }

    /// The floored, clamped σ that `sigma_word` stores.
    fn effective_sigma(sigma_q8: u16, params: &PixelModelParams) -> u16 {
        sigma_q8
            .max(params.sigma_min_q8)
            .min(u16::MAX / u16::from(params.t_in))
    }

    /// A model of `w`×`h` gray pixels over Vecs.
    fn gray_model(w: usize, h: usize, params: PixelModelParams) -> PixelModel<Vec<u8>, Vec<u32>> {
        let n = buffer_len(w, h, Channels::Gray).unwrap();
        PixelModel::new(w, h, Channels::Gray, params, vec![0; n], vec![0; n]).unwrap()
    }

    fn feed(pm: &mut PixelModel<Vec<u8>, Vec<u32>>, frame: &[u8], out: &mut [u8]) -> Phase {
        let (w, h) = (pm.width(), pm.height());
        pm.update(
            ImageView::new(w, h, w, frame).unwrap(),
            ImageViewMut::new(w, h, w, out).unwrap(),
        )
        .unwrap()
    }

    /// Learning values with mean 100 and sample σ exactly 2: deviations ±3 twice, six zeros
    /// (Σd² = 36 = 9·2²).
    const SIGMA2_FRAMES: [u8; 10] = [103, 103, 97, 97, 100, 100, 100, 100, 100, 100];

    #[test]
    fn known_sigma_gives_the_hand_computed_levels() {
        let mut pm = gray_model(1, 1, PixelModelParams::default());
        let mut out = [7u8];
        for (i, &v) in SIGMA2_FRAMES.iter().enumerate() {
            let phase = feed(&mut pm, &[v], &mut out);
            assert_eq!(
                phase,
                Phase::Learning {
                    frames_left: 9 - i as u8
                }
            );
            assert_eq!(out, [0]);
        }
        assert_eq!(pm.sigma_q8(0, 0, 0), Some(512));
        // The mean is the last frame, 100. σ = 2: lo = 10 levels, span = 20 levels,
        // r = 255·2¹⁶ / 5120 = 3264 exactly.
        let cases = [
            (110, 0),   // 5σ: noise
            (111, 13),  // 5.5σ: 255·1/20 = 12.75
            (120, 128), // 10σ: 127.5
            (130, 255), // 15σ
            (131, 255),
            (90, 0),
            (89, 13),
            (80, 128),
            (70, 255),
            (0, 255),
        ];
        for (v, want) in cases {
            // The mean follows the pixel: go back to 100 first (a 0..=255 jump itself).
            feed(&mut pm, &[100], &mut out);
            let phase = feed(&mut pm, &[v], &mut out);
            assert_eq!(out, [want], "pixel {v}");
            assert_eq!(
                phase,
                Phase::Detecting {
                    moving_pixels: u32::from(want != 0)
                }
            );
        }
    }

    #[test]
    fn the_mean_follows_the_current_pixel() {
        let mut pm = gray_model(2, 1, PixelModelParams::default());
        let mut out = [0u8; 2];
        for _ in 0..10 {
            feed(&mut pm, &[50, 200], &mut out);
        }
        assert_eq!(
            feed(&mut pm, &[90, 200], &mut out),
            Phase::Detecting { moving_pixels: 1 }
        );
        assert_eq!(out, [255, 0]);
        assert_eq!(pm.mean(), &[90, 200]);
        // Same frame again: no change from the new mean, no motion.
        assert_eq!(
            feed(&mut pm, &[90, 200], &mut out),
            Phase::Detecting { moving_pixels: 0 }
        );
        assert_eq!(out, [0, 0]);
        // σ is unchanged by detection.
        assert_eq!(pm.sigma_q8(0, 0, 0), Some(ONE_LEVEL_Q8));
    }

    #[test]
    fn constant_frames_learn_the_sigma_floor() {
        for sigma_min_q8 in [26u16, 256, 300, 1000] {
            let params = PixelModelParams {
                sigma_min_q8,
                ..PixelModelParams::default()
            };
            let mut pm = gray_model(3, 2, params);
            let mut out = [0u8; 6];
            for _ in 0..10 {
                feed(&mut pm, &[0, 1, 77, 128, 254, 255], &mut out);
            }
            for y in 0..2 {
                for x in 0..3 {
                    assert_eq!(pm.sigma_q8(x, y, 0), Some(sigma_min_q8));
                }
            }
        }
    }

    #[test]
    fn learned_sigma_is_the_rounded_sample_deviation() {
        // Each pixel gets its own sequence; compare with f64 statistics.
        let (w, n) = (64usize, 10usize);
        let params = PixelModelParams {
            sigma_min_q8: 26,
            ..PixelModelParams::default()
        };
        // Pixel x spreads over 60..=60 + 3x.
        let frames: Vec<Vec<u8>> = (0..n as u32)
            .map(|f| {
                (0..w as u32)
                    .map(|x| {
                        let hash = x.wrapping_mul(2_654_435_761) ^ f.wrapping_mul(40_503);
                        (60 + hash % (3 * x + 1)) as u8
                    })
                    .collect()
            })
            .collect();
        let mut pm = gray_model(w, 1, params);
        let mut out = vec![0u8; w];
        for f in &frames {
            feed(&mut pm, f, &mut out);
        }
        for x in 0..w {
            let vals: Vec<f64> = frames.iter().map(|f| f64::from(f[x])).collect();
            let mean = vals.iter().sum::<f64>() / n as f64;
            let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            let want = effective_sigma((256.0 * var.sqrt()).round() as u16, &params);
            let got = pm.sigma_q8(x, 0, 0).unwrap();
            assert_eq!(got, want, "x {x}");
        }
    }

    #[test]
    fn sigma_rounding_is_exact() {
        // Against f64 on all (Σp, Σp²) of two-value sequences, whose σ is easy to tie.
        let params = PixelModelParams {
            n_learn: 2,
            sigma_min_q8: 26,
            ..PixelModelParams::default()
        };
        for a in 0..=255u32 {
            for b in (0..=255u32).step_by(7) {
                let acc = ((a + b) << SUM_SHIFT) | (a * a + b * b);
                let word = thresholds_from_sums(acc, &params);
                let got = (word >> LO_SHIFT) / 5;
                // n = 2: s = |a − b| / √2.
                let exact = 256.0 * f64::from(a.abs_diff(b)) / 2f64.sqrt();
                let want = effective_sigma(exact.round() as u16, &params);
                assert_eq!(got, u32::from(want), "{a} {b}");
            }
        }
    }

    #[test]
    fn huge_sigma_never_moves() {
        // 0/255 alternating: σ ≈ 134 levels, T_in·σ > 255.
        let mut pm = gray_model(1, 1, PixelModelParams::default());
        let mut out = [0u8];
        for i in 0..10 {
            feed(&mut pm, &[if i % 2 == 0 { 0 } else { 255 }], &mut out);
        }
        assert_eq!(pm.sigma_q8(0, 0, 0), Some(u16::MAX / 5));
        for v in [0u8, 255, 0, 128] {
            assert_eq!(
                feed(&mut pm, &[v], &mut out),
                Phase::Detecting { moving_pixels: 0 }
            );
            assert_eq!(out, [0]);
        }
    }

    #[test]
    fn rgb_takes_the_channel_with_the_largest_normalised_deviation() {
        let params = PixelModelParams::default();
        let n = buffer_len(2, 1, Channels::Rgb).unwrap();
        let mut mean = vec![0u8; n];
        let mut model = vec![0u32; n];
        let mut pm: PixelModelRef<'_> =
            PixelModel::new(2, 1, Channels::Rgb, params, &mut mean[..], &mut model[..]).unwrap();
        let mut out = [0u8; 2];
        // Pixel 0: R has σ = 2 (the SIGMA2 sequence), G and B σ_min = 1. Pixel 1 constant.
        for &v in &SIGMA2_FRAMES {
            let frame = [[v, 100, 100], [10, 20, 30]];
            pm.update_rgb(
                ImageView::new(2, 1, 2, &frame).unwrap(),
                ImageViewMut::new(2, 1, 2, &mut out).unwrap(),
            )
            .unwrap();
        }
        assert_eq!(pm.sigma_q8(0, 0, 0), Some(512));
        assert_eq!(pm.sigma_q8(0, 0, 1), Some(256));
        assert_eq!(pm.sigma_q8(0, 0, 3), None);
        let mut run = |frame: [Rgb8; 2], out: &mut [u8; 2]| {
            pm.update_rgb(
                ImageView::new(2, 1, 2, &frame).unwrap(),
                ImageViewMut::new(2, 1, 2, &mut out[..]).unwrap(),
            )
            .unwrap()
        };
        // R +20 = 10σ_R (128), G +8 = 8σ_G (ceil(255·3/10) = 77), B 0: R wins.
        assert_eq!(
            run([[120, 108, 100], [10, 20, 30]], &mut out),
            Phase::Detecting { moving_pixels: 1 }
        );
        assert_eq!(out, [128, 0]);
        // From the new mean: R +6 (3σ_R, noise), B −12 = 12σ_B (ceil(255·7/10) = 179).
        assert_eq!(
            run([[126, 108, 88], [10, 20, 31]], &mut out),
            Phase::Detecting { moving_pixels: 1 }
        );
        assert_eq!(out, [179, 0]);
        // A gray frame for the RGB model is an error.
        let gray = [0u8; 2];
        assert_eq!(
            pm.update(
                ImageView::new(2, 1, 2, &gray).unwrap(),
                ImageViewMut::new(2, 1, 2, &mut out).unwrap()
            ),
            Err(PixelModelError::ChannelMismatch {
                model: Channels::Rgb,
                frame: Channels::Gray
            })
        );
    }

    #[test]
    fn strided_views_leave_padding_alone() {
        let params = PixelModelParams {
            n_learn: 2,
            ..PixelModelParams::default()
        };
        let mut pm = gray_model(2, 2, params);
        // 2×2 frames in stride-3 buffers; padding 99 in the frame, 42 in the output.
        let mut out = [42u8; 5];
        let still = [10u8, 20, 99, 30, 40];
        for _ in 0..2 {
            pm.update(
                ImageView::new(2, 2, 3, &still).unwrap(),
                ImageViewMut::new(2, 2, 3, &mut out).unwrap(),
            )
            .unwrap();
        }
        assert_eq!(out, [0, 0, 42, 0, 0]);
        let moved = [10u8, 20, 99, 30, 60];
        let phase = pm
            .update(
                ImageView::new(2, 2, 3, &moved).unwrap(),
                ImageViewMut::new(2, 2, 3, &mut out).unwrap(),
            )
            .unwrap();
        assert_eq!(phase, Phase::Detecting { moving_pixels: 1 });
        assert_eq!(out, [0, 0, 42, 0, 255]);
        assert_eq!(pm.mean(), &[10, 20, 30, 60]);
    }

    #[test]
    fn reset_learns_again() {
        let params = PixelModelParams {
            n_learn: 3,
            ..PixelModelParams::default()
        };
        let mut pm = gray_model(1, 1, params);
        let mut out = [0u8];
        for _ in 0..3 {
            feed(&mut pm, &[0], &mut out);
        }
        assert_eq!(pm.frames_left(), 0);
        pm.reset();
        assert_eq!(pm.frames_left(), 3);
        assert_eq!(pm.sigma_q8(0, 0, 0), None);
        assert_eq!(
            feed(&mut pm, &[255], &mut out),
            Phase::Learning { frames_left: 2 }
        );
        assert_eq!(out, [0]);
        feed(&mut pm, &[255], &mut out);
        feed(&mut pm, &[255], &mut out);
        assert_eq!(pm.sigma_q8(0, 0, 0), Some(256));
        assert_eq!(
            feed(&mut pm, &[255], &mut out),
            Phase::Detecting { moving_pixels: 0 }
        );
    }

    #[test]
    fn empty_images_count_frames() {
        let mut pm = gray_model(0, 3, PixelModelParams::default());
        let mut out: [u8; 0] = [];
        for i in 0..10 {
            assert_eq!(
                feed(&mut pm, &[], &mut out),
                Phase::Learning { frames_left: 9 - i }
            );
        }
        assert_eq!(
            feed(&mut pm, &[], &mut out),
            Phase::Detecting { moving_pixels: 0 }
        );
    }

    #[test]
    fn invalid_params_are_errors() {
        let d = PixelModelParams::default();
        let bad = |p: PixelModelParams| {
            PixelModel::new(1, 1, Channels::Gray, p, [0u8; 1], [0u32; 1]).map(|_| ())
        };
        assert_eq!(
            bad(PixelModelParams { n_learn: 1, ..d }),
            Err(PixelModelError::LearnFrames { n_learn: 1 })
        );
        assert_eq!(
            bad(PixelModelParams { n_learn: 17, ..d }),
            Err(PixelModelError::LearnFrames { n_learn: 17 })
        );
        assert_eq!(
            bad(PixelModelParams { t_in: 0, ..d }),
            Err(PixelModelError::ZeroInnerThreshold)
        );
        assert_eq!(
            bad(PixelModelParams { t_out: 5, ..d }),
            Err(PixelModelError::ThresholdsInverted { t_in: 5, t_out: 5 })
        );
        assert_eq!(
            bad(PixelModelParams {
                t_in: 9,
                t_out: 3,
                ..d
            }),
            Err(PixelModelError::ThresholdsInverted { t_in: 9, t_out: 3 })
        );
        assert_eq!(
            bad(PixelModelParams {
                sigma_min_q8: 25,
                ..d
            }),
            Err(PixelModelError::SigmaFloorTooSmall {
                sigma_min_q8: 25,
                needed_q8: 26
            })
        );
        assert_eq!(
            bad(PixelModelParams {
                sigma_min_q8: 0,
                ..d
            }),
            Err(PixelModelError::SigmaFloorTooSmall {
                sigma_min_q8: 0,
                needed_q8: 26
            })
        );
        assert_eq!(bad(PixelModelParams { n_learn: 16, ..d }), Ok(()));
        assert_eq!(
            bad(PixelModelParams {
                t_in: 254,
                t_out: 255,
                sigma_min_q8: 256,
                n_learn: 2
            }),
            Ok(())
        );
    }

    #[test]
    fn size_errors_name_what_is_wrong() {
        let p = PixelModelParams::default();
        assert_eq!(
            PixelModel::new(4, 3, Channels::Rgb, p, [0u8; 36], [0u32; 35]).map(|_| ()),
            Err(PixelModelError::BufferTooSmall {
                buffer: "model",
                needed: 36,
                len: 35
            })
        );
        assert_eq!(
            PixelModel::new(4, 3, Channels::Gray, p, [0u8; 11], [0u32; 12]).map(|_| ()),
            Err(PixelModelError::BufferTooSmall {
                buffer: "mean",
                needed: 12,
                len: 11
            })
        );
        assert_eq!(
            PixelModel::new(usize::MAX, 2, Channels::Gray, p, [0u8; 1], [0u32; 1]).map(|_| ()),
            Err(PixelModelError::SizeOverflow)
        );
        assert_eq!(buffer_len(1 << 16, 1 << 16, Channels::Gray), None);
        assert_eq!(buffer_len(640, 480, Channels::Rgb), Some(921_600));
        // Longer buffers are fine.
        assert!(PixelModel::new(4, 3, Channels::Gray, p, [0u8; 20], [0u32; 13]).is_ok());

        let mut pm = gray_model(4, 3, p);
        let (frame, mut out) = ([0u8; 12], [0u8; 12]);
        assert_eq!(
            pm.update(
                ImageView::new(3, 4, 3, &frame).unwrap(),
                ImageViewMut::new(4, 3, 4, &mut out).unwrap()
            ),
            Err(PixelModelError::SizeMismatch {
                image: "frame",
                expected: (4, 3),
                got: (3, 4)
            })
        );
        assert_eq!(
            pm.update(
                ImageView::new(4, 3, 4, &frame).unwrap(),
                ImageViewMut::new(4, 2, 4, &mut out).unwrap()
            ),
            Err(PixelModelError::SizeMismatch {
                image: "output",
                expected: (4, 3),
                got: (4, 2)
            })
        );
        let rgb = [[0u8; 3]; 12];
        assert_eq!(
            pm.update_rgb(
                ImageView::new(4, 3, 4, &rgb).unwrap(),
                ImageViewMut::new(4, 3, 4, &mut out).unwrap()
            ),
            Err(PixelModelError::ChannelMismatch {
                model: Channels::Gray,
                frame: Channels::Rgb
            })
        );
        // Nothing was learned from the rejected frames.
        assert_eq!(pm.frames_left(), 10);
    }

    #[test]
    fn errors_display() {
        assert_eq!(
            PixelModelError::SizeMismatch {
                image: "output",
                expected: (4, 3),
                got: (4, 2)
            }
            .to_string(),
            "pixel model: output is 4x2, the model 4x3"
        );
        assert_eq!(
            PixelModelError::ChannelMismatch {
                model: Channels::Rgb,
                frame: Channels::Gray
            }
            .to_string(),
            "pixel model: gray frame, the model is RGB"
        );
        assert_eq!(
            PixelModelError::LearnFrames { n_learn: 0 }.to_string(),
            "pixel model: n_learn 0 is outside 2..=16"
        );
    }

    /// Valid parameters (t_in < t_out, floor wide enough).
    fn params_strategy() -> impl Strategy<Value = PixelModelParams> {
        (2..=MAX_N_LEARN, 1u8..=254, 1u8..=255, 0u16..=2048).prop_map(|(n, t_in, dt, s)| {
            let t_out = t_in.saturating_add(dt).max(t_in + 1);
            let width = u16::from(t_out - t_in);
            PixelModelParams {
                n_learn: n,
                t_in,
                t_out,
                sigma_min_q8: s.max(256u16.div_ceil(width)),
            }
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// Against the f64 reference: the output is the exact ceiling or one more, the zero set
        /// is exact, and the output grows with the deviation.
        #[test]
        fn level_matches_the_float_reference(
            params in params_strategy(),
            sigma_q8 in 0u16..=46_200,
            mu in 0u8..=255,
        ) {
            let word = sigma_word(u64::from(sigma_q8), &params);
            let sigma = effective_sigma(sigma_q8, &params);
            let lo = u32::from(params.t_in) * u32::from(sigma);
            prop_assert_eq!(word >> LO_SHIFT, lo);
            // Every pixel value, on both sides of the mean.
            let mut last = [0u8; 2];
            for d in 0..=255u8 {
                let want = reference_level(d, sigma, &params);
                for (side, p) in [mu.checked_add(d), mu.checked_sub(d)].into_iter().enumerate() {
                    let Some(p) = p else { continue };
                    let l = level(p, mu, word);
                    prop_assert!(
                        (0..=LEVEL_TOL).contains(&(i32::from(l) - i32::from(want))),
                        "d {} sigma {} params {:?}: {} vs {}", d, sigma, params, l, want
                    );
                    prop_assert_eq!(l == 0, u32::from(d) * 256 <= lo);
                    prop_assert!(l >= last[side], "not monotone at d {}", d);
                    last[side] = l;
                }
            }
        }

        /// End to end: random learning frames and a random frame; the count is the non-zero
        /// outputs, the output stays 0 while learning, and each output matches the reference of
        /// its learned σ.
        #[test]
        fn update_counts_and_matches_the_reference(
            params in params_strategy(),
            // Wider than one RGB block (64 px) at times.
            w in 1usize..80,
            h in 1usize..4,
            seed in any::<u64>(),
            rgb in any::<bool>(),
        ) {
            let channels = if rgb { Channels::Rgb } else { Channels::Gray };
            let c = channels.count();
            let n = buffer_len(w, h, channels).unwrap();
            let mut pm = PixelModel::new(w, h, channels, params, vec![0u8; n], vec![0u32; n]).unwrap();
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state
            };
            let base: Vec<u8> = (0..n).map(|_| next() as u8).collect();
            let spread: Vec<u8> = (0..n).map(|_| (next() % 40) as u8).collect();
            let mut frame = vec![0u8; n];
            let mut out = vec![9u8; w * h];
            for k in 0..=usize::from(params.n_learn) {
                for i in 0..n {
                    let noise = (next() % (u64::from(spread[i]) + 1)) as u8;
                    frame[i] = if k == usize::from(params.n_learn) && next() % 4 == 0 {
                        next() as u8
                    } else {
                        base[i].saturating_add(noise)
                    };
                }
                let prev: Vec<u8> = pm.mean().to_vec();
                let out_view = ImageViewMut::new(w, h, w, &mut out).unwrap();
                let phase = if rgb {
                    let px: Vec<Rgb8> = frame.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
                    pm.update_rgb(ImageView::new(w, h, w, &px).unwrap(), out_view).unwrap()
                } else {
                    pm.update(ImageView::new(w, h, w, &frame).unwrap(), out_view).unwrap()
                };
                prop_assert_eq!(pm.mean(), &frame[..]);
                match phase {
                    Phase::Learning { frames_left } => {
                        prop_assert_eq!(usize::from(frames_left), usize::from(params.n_learn) - 1 - k);
                        prop_assert!(out.iter().all(|&o| o == 0));
                    }
                    Phase::Detecting { moving_pixels } => {
                        prop_assert_eq!(k, usize::from(params.n_learn));
                        let nonzero = out.iter().filter(|&&o| o != 0).count();
                        prop_assert_eq!(moving_pixels as usize, nonzero);
                        for (j, &o) in out.iter().enumerate() {
                            let want = (0..c)
                                .map(|ch| {
                                    let i = j * c + ch;
                                    let s = pm.sigma_q8(j % w, j / w, ch).unwrap();
                                    reference_level(frame[i].abs_diff(prev[i]), s, &params)
                                })
                                .max()
                                .unwrap();
                            prop_assert!(
                                (0..=LEVEL_TOL).contains(&(i32::from(o) - i32::from(want))),
                                "pixel {}: {} vs {}", j, o, want
                            );
                            prop_assert_eq!(o == 0, want == 0);
                        }
                    }
                }
            }
        }
    }
}
