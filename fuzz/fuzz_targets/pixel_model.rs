//! `pixel_model::PixelModel` on small frame sequences (1..=32 px a side, gray or RGB, strided
//! views) with arbitrary parameters and buffer sizes, interleaved with wrong-size and
//! wrong-channel frames and resets.
//!
//! Invariants:
//! - invalid parameters and short buffers are errors of `PixelModel::new`, never a panic, and
//!   valid ones are accepted;
//! - a frame of another size or channel count is an error and changes nothing;
//! - while learning the output is all zeros and `frames_left` counts down to 0;
//! - detecting, `moving_pixels` is the number of non-zero outputs, and every output is the
//!   exact level `min(255, ⌈255·e / span⌉)` of its largest channel (integer oracle from the
//!   learned σ) or one more; it is 0 exactly when no channel leaves `T_in·σ`;
//! - the means are the last accepted frame; padding between output rows is never written.

#![no_main]

use ipercept_fuzz::{Bytes, Mode};
use libfuzzer_sys::fuzz_target;
use vision_core::image::{ImageView, ImageViewMut, Rgb8};
use vision_core::pixel_model::{
    buffer_len, Channels, Phase, PixelModel, PixelModelError, PixelModelParams,
};

const MAX_SIDE: usize = 32;
const MAX_STRIDE_PAD: usize = 3;
/// Operations after the model is built, at most.
const MAX_OPS: usize = 40;
/// Written into output padding; must survive.
const PAD: u8 = 0xa5;

fuzz_target!(|data: &[u8]| run(data));

fn params(b: &mut Bytes<'_>) -> PixelModelParams {
    if b.mode() == Mode::Raw {
        return PixelModelParams {
            n_learn: b.u8(),
            t_in: b.u8(),
            t_out: b.u8(),
            sigma_min_q8: b.u16(),
        };
    }
    let t_in = b.below_or_eq(20) as u8;
    PixelModelParams {
        n_learn: b.below_or_eq(17) as u8,
        t_in,
        t_out: t_in.saturating_add(b.below_or_eq(30) as u8),
        sigma_min_q8: 1 + b.below_or_eq(255) as u16 * 4,
    }
}

/// The exact level of one sample: deviation `d`, learned `sigma_q8` (integer oracle).
fn exact_level(d: u8, sigma_q8: u16, p: &PixelModelParams) -> u32 {
    let lo = u64::from(p.t_in) * u64::from(sigma_q8);
    let span = u64::from(p.t_out - p.t_in) * u64::from(sigma_q8);
    let e = (u64::from(d) * 256).saturating_sub(lo);
    (255 * e).div_ceil(span).min(255) as u32
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let w = 1 + b.below_or_eq(MAX_SIDE - 1);
    let h = 1 + b.below_or_eq(MAX_SIDE - 1);
    let channels = if b.bool() {
        Channels::Rgb
    } else {
        Channels::Gray
    };
    let nc = channels.count();
    let p = params(&mut b);
    let n = buffer_len(w, h, channels).expect("small sizes fit");
    let short = b.u8() < 16;
    let (mean_len, model_len) = if short {
        (n - usize::from(b.bool()), n - 1 + usize::from(b.bool()))
    } else {
        (n + b.below_or_eq(2), n + b.below_or_eq(2))
    };
    let ctx = format!("{w}x{h} {channels} {p:?} buffers {mean_len}/{model_len} of {n}");
    let mut pm = match PixelModel::new(
        w,
        h,
        channels,
        p,
        vec![0u8; mean_len],
        vec![0u32; model_len],
    ) {
        Ok(pm) => {
            assert!(
                p.validate().is_ok() && mean_len >= n && model_len >= n,
                "{ctx}"
            );
            pm
        }
        Err(e) => {
            match e {
                PixelModelError::BufferTooSmall { .. } => {
                    assert!(mean_len < n || model_len < n, "{e}: {ctx}")
                }
                _ => assert_eq!(p.validate(), Err(e), "{ctx}"),
            }
            return;
        }
    };
    assert_eq!(pm.frames_left(), p.n_learn, "{ctx}");

    let stride_in = w + b.below_or_eq(MAX_STRIDE_PAD);
    let stride_out = w + b.below_or_eq(MAX_STRIDE_PAD);
    let base: Vec<u8> = (0..n).map(|_| b.u8()).collect();
    let mut out = vec![PAD; (h - 1) * stride_out + w];
    // Past the end of the input every operation is a valid frame (the base), so that a short
    // input still learns and detects; stop a few frames after detection surely began.
    let mut after_end = 0;
    for _ in 0..MAX_OPS {
        if !b.has_more() {
            after_end += 1;
            if after_end > usize::from(p.n_learn) + 2 {
                break;
            }
        }
        let kind = if b.has_more() { b.u8() } else { u8::MAX };
        if kind < 8 {
            pm.reset();
            assert_eq!(pm.frames_left(), p.n_learn, "{ctx}");
            continue;
        }
        // Frame samples: the base plus small noise, or raw bytes.
        let raw = kind < 48;
        let spread = 1 + b.below_or_eq(15) as u8;
        let samples: Vec<u8> = base
            .iter()
            .map(|&v| {
                if raw {
                    b.u8()
                } else {
                    v.wrapping_add(b.u8() % spread)
                }
            })
            .collect();
        let (fw, fh) = match kind {
            8..=15 => (w + 1, h),
            16..=23 => (w, h + 1),
            _ => (w, h),
        };
        let wrong_channels = (24..28).contains(&kind);
        let before_mean = pm.mean().to_vec();
        let before_left = pm.frames_left();
        let result = {
            let stride = stride_in.max(fw);
            let dst = ImageViewMut::new(w, h, stride_out, &mut out).expect("out view");
            let len = (fh - 1) * stride + fw;
            let sample = |i: usize| samples.get(i).copied().unwrap_or(0);
            let at = |j: usize| {
                let (x, y) = (j % stride, j / stride);
                if x < w && y < h {
                    (y * w + x) * nc
                } else {
                    usize::MAX / 4
                }
            };
            if (channels == Channels::Gray) != wrong_channels {
                let px: Vec<u8> = (0..len).map(|j| sample(at(j))).collect();
                pm.update(ImageView::new(fw, fh, stride, &px).expect("view"), dst)
            } else {
                let px: Vec<Rgb8> = (0..len)
                    .map(|j| {
                        let i = at(j);
                        [sample(i), sample(i + 1), sample(i + 2)]
                    })
                    .collect();
                pm.update_rgb(ImageView::new(fw, fh, stride, &px).expect("view"), dst)
            }
        };
        for y in 0..h.saturating_sub(1) {
            assert!(
                out[y * stride_out + w..(y + 1) * stride_out]
                    .iter()
                    .all(|&v| v == PAD),
                "padding written: {ctx}"
            );
        }
        let phase = match result {
            Err(e) => {
                assert!((fw, fh) != (w, h) || wrong_channels, "{e}: {ctx}");
                assert_eq!(
                    pm.mean(),
                    &before_mean[..],
                    "rejected frame changed the mean: {ctx}"
                );
                assert_eq!(pm.frames_left(), before_left, "{ctx}");
                continue;
            }
            Ok(phase) => phase,
        };
        assert!((fw, fh) == (w, h) && !wrong_channels, "{ctx}");
        assert_eq!(pm.mean(), &samples[..], "the mean is the frame: {ctx}");
        let outs = (0..h).flat_map(|y| out[y * stride_out..y * stride_out + w].iter().copied());
        match phase {
            Phase::Learning { frames_left } => {
                assert_eq!(frames_left + 1, before_left, "{ctx}");
                assert_eq!(pm.frames_left(), frames_left, "{ctx}");
                assert!(
                    outs.clone().all(|v| v == 0),
                    "learning output not zero: {ctx}"
                );
            }
            Phase::Detecting { moving_pixels } => {
                assert_eq!(before_left, 0, "{ctx}");
                let nonzero = outs.clone().filter(|&v| v != 0).count();
                assert_eq!(moving_pixels as usize, nonzero, "{ctx}");
                for (j, o) in outs.enumerate() {
                    let (x, y) = (j % w, j / w);
                    let want = (0..nc)
                        .map(|c| {
                            let i = j * nc + c;
                            let s = pm.sigma_q8(x, y, c).expect("sigma while detecting");
                            assert!(
                                s >= p.sigma_min_q8.min(u16::MAX / u16::from(p.t_in)),
                                "sigma {s} below the floor: {ctx}"
                            );
                            exact_level(samples[i].abs_diff(before_mean[i]), s, &p)
                        })
                        .max()
                        .unwrap_or(0);
                    let o = u32::from(o);
                    assert!(
                        o == want || (o == want + 1 && want < 255),
                        "pixel ({x}, {y}): {o} vs exact {want}: {ctx}"
                    );
                    assert_eq!(o == 0, want == 0, "zero set at ({x}, {y}): {ctx}");
                }
            }
        }
    }
}
