//! Benches of `vision_core::pixel_model` at 640×480, gray and RGB: the model learns from ten
//! noise frames (a fixed scene plus per-pixel grain of ±`GRAIN` levels from a seeded hash),
//! then each iteration detects one frame of a cycle in which a flat block moves `BLOCK_STEP` px
//! to the right per frame over the same kind of noise. Issue 7's target: ≤ 1 ms per gray frame
//! on one core (≥ 1000 frames/s).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use vision_core::image::{ImageView, ImageViewMut, Rgb8};
use vision_core::pixel_model::{buffer_len, Channels, Phase, PixelModel, PixelModelParams};

const W: usize = 640;
const H: usize = 480;
/// Seed of the scene and the grain.
const SEED: u32 = 0x9e1c_0d17;
/// Per-pixel grain in `-GRAIN..=GRAIN` levels.
const GRAIN: u32 = 3;
/// The moving block: side in px, step per frame in px, level.
const BLOCK: usize = 96;
const BLOCK_STEP: usize = 8;
const BLOCK_LEVEL: u8 = 230;
/// Detection frames in the cycle.
const CYCLE: usize = 16;

/// Chris Wellons' `lowbias32` integer hash.
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Frame `f` (channel `c` of an `nc`-channel image, interleaved): a diagonal gradient with
/// hashed tiles, grain, and, from `block_x` on (if any), the block.
fn frame(f: u32, nc: usize, block_x: Option<usize>) -> Vec<u8> {
    let mut img = vec![0u8; W * H * nc];
    for y in 0..H {
        for x in 0..W {
            for c in 0..nc {
                let i = (y * W + x) * nc + c;
                let tile =
                    hash(SEED ^ ((x / 32) as u32 | ((y / 32) as u32) << 8) ^ (c as u32) << 16);
                let base = 40 + (x + y) as u32 / 8 + (tile >> 27);
                let grain = hash(SEED.wrapping_add(f.wrapping_mul(0x9e37_79b9)) ^ i as u32)
                    % (2 * GRAIN + 1);
                let v = match block_x {
                    Some(bx)
                        if (bx..bx + BLOCK).contains(&x) && (160..160 + BLOCK).contains(&y) =>
                    {
                        u32::from(BLOCK_LEVEL) - 20 * c as u32
                    }
                    _ => base,
                };
                img[i] = (v + grain).saturating_sub(GRAIN).min(255) as u8;
            }
        }
    }
    img
}

/// A frame in both layouts: `nc` interleaved channels as bytes, and as RGB pixels when `nc = 3`.
struct Frame {
    bytes: Vec<u8>,
    rgb: Vec<Rgb8>,
}

impl Frame {
    fn new(bytes: Vec<u8>) -> Self {
        let rgb = bytes.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        Self { bytes, rgb }
    }
}

type Model<'a> = PixelModel<&'a mut [u8], &'a mut [u32]>;

/// One update of `pm` with `f`, gray or RGB as the model is.
fn update(pm: &mut Model<'_>, f: &Frame, out: &mut [u8]) -> Phase {
    let dst = match ImageViewMut::new(W, H, W, out) {
        Ok(d) => d,
        Err(e) => panic!("{e}"),
    };
    let phase = match pm.channels() {
        Channels::Gray => ImageView::new(W, H, W, &f.bytes[..]).map(|v| pm.update(v, dst)),
        Channels::Rgb => ImageView::new(W, H, W, &f.rgb[..]).map(|v| pm.update_rgb(v, dst)),
    };
    match phase {
        Ok(Ok(p)) => p,
        Ok(Err(e)) => panic!("{e}"),
        Err(e) => panic!("{e}"),
    }
}

fn bench_channels(c: &mut Criterion, channels: Channels) {
    let nc = channels.count();
    let params = PixelModelParams::default();
    let n = buffer_len(W, H, channels).unwrap_or_else(|| panic!("size"));
    let (mut mean, mut model) = (vec![0u8; n], vec![0u32; n]);
    let mut pm = match PixelModel::new(W, H, channels, params, &mut mean[..], &mut model[..]) {
        Ok(pm) => pm,
        Err(e) => panic!("{e}"),
    };
    let mut out = vec![0u8; W * H];
    for f in 0..u32::from(params.n_learn) {
        let phase = update(&mut pm, &Frame::new(frame(f, nc, None)), &mut out);
        assert!(matches!(phase, Phase::Learning { .. }), "{phase:?}");
    }
    let cycle: Vec<Frame> = (0..CYCLE)
        .map(|k| Frame::new(frame(100 + k as u32, nc, Some(64 + BLOCK_STEP * k))))
        .collect();
    let counts: Vec<u32> = cycle
        .iter()
        .map(|f| match update(&mut pm, f, &mut out) {
            Phase::Detecting { moving_pixels } => moving_pixels,
            p => panic!("{p:?}"),
        })
        .collect();
    println!(
        "pixel_model {channels} {W}x{H}: moving pixels per frame {counts:?} \
         (block {BLOCK}x{BLOCK}, step {BLOCK_STEP} px)"
    );

    let mut k = 0;
    c.bench_function(&format!("pixel_model/{channels}_640x480"), |b| {
        b.iter(|| {
            k = (k + 1) % CYCLE;
            black_box(update(&mut pm, black_box(&cycle[k]), &mut out))
        });
    });
}

fn bench_pixel_model(c: &mut Criterion) {
    bench_channels(c, Channels::Gray);
    bench_channels(c, Channels::Rgb);
}

criterion_group!(benches, bench_pixel_model);
criterion_main!(benches);
