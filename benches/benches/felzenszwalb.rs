//! Benches of `vision_core::felzenszwalb` at 640×480 RGB with scikit-image's usual parameters
//! (scale 100, σ 0.8, min size 50), on a textured scene built from integers only: five octaves of
//! colour value noise, flat-coloured rectangles and discs on top, and per-pixel grain.
//! `benches/peers/felzenszwalb_skimage.py` builds the same image bit for bit (it checks the
//! FNV-1a hash this bench prints) and times scikit-image's `felzenszwalb` on it.
//!
//! With `FELZENSZWALB_LABELS=PATH` set, the labels are also written to `PATH` (row-major `u32`
//! little-endian) for the peer script's `--ours-labels`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use vision_core::felzenszwalb::{felzenszwalb_rgb, Felzenszwalb, FelzenszwalbParams};
use vision_core::image::{ImageView, Rgb8};

const W: usize = 640;
const H: usize = 480;
/// Seed of the scene (mixed into every hash).
const SEED: u32 = 0x5eed_f7e1;
/// Noise octaves: log2 of the lattice cell in px, and amplitude.
const OCTAVES: [(u32, i32); 5] = [(6, 8), (5, 4), (4, 4), (3, 3), (2, 2)];
/// Noise channel shared by the three colour channels (luminance).
const LUMINANCE: u32 = 3;
/// Flat rectangles and discs laid over the noise.
const RECTS: u32 = 14;
const DISCS: u32 = 8;
/// Per-pixel grain in `-GRAIN..GRAIN`, over everything, from its own seed.
const GRAIN: i32 = 8;
const GRAIN_SEED: u32 = 0x9a41_0c3d;

/// Chris Wellons' `lowbias32` integer hash.
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Lattice value in `-128..128` of octave `o`, channel `c` at lattice point `(i, j)`.
fn lattice(o: u32, c: u32, i: u32, j: u32) -> i32 {
    (hash(SEED ^ (i | j << 12 | c << 24 | o << 26)) >> 24) as i32 - 128
}

/// Value noise of channel `c` at `(x, y)`: each octave bilinear on its lattice in exact integer
/// arithmetic (arithmetic shifts), summed with its amplitude.
fn noise(c: u32, x: u32, y: u32) -> i32 {
    let mut sum = 0;
    for (o, &(l, amp)) in OCTAVES.iter().enumerate() {
        let s = 1i32 << l;
        let (i, j) = (x >> l, y >> l);
        let (fx, fy) = ((x as i32) & (s - 1), (y as i32) & (s - 1));
        let v = |di: u32, dj: u32| lattice(o as u32, c, i + di, j + dj);
        let top = v(0, 0) * (s - fx) + v(1, 0) * fx;
        let bottom = v(0, 1) * (s - fx) + v(1, 1) * fx;
        sum += amp * ((top * (s - fy) + bottom * fy) >> (2 * l));
    }
    sum
}

/// The scene: colour value noise (luminance plus chroma), flat shapes with hashed colours over
/// it, and per-pixel grain over everything.
fn scene() -> Vec<Rgb8> {
    let mut base = vec![[0i32; 3]; W * H];
    for y in 0..H as u32 {
        for x in 0..W as u32 {
            let lum = noise(LUMINANCE, x, y);
            for (c, v) in base[y as usize * W + x as usize].iter_mut().enumerate() {
                *v = 128 + (((2 * lum + noise(c as u32, x, y)) * 3) >> 5);
            }
        }
    }
    for r in 0..RECTS + DISCS {
        let h = |k: u32| hash(SEED.wrapping_add(0x9e37_79b9u32.wrapping_mul(r * 8 + k)));
        let (cx, cy) = (h(0) % W as u32, h(1) % H as u32);
        let (rx, ry) = (16 + h(2) % 80, 16 + h(3) % 60);
        let colour = [h(4) >> 24, h(5) >> 24, h(6) >> 24].map(|v| v as i32);
        for y in cy.saturating_sub(ry)..(cy + ry).min(H as u32) {
            for x in cx.saturating_sub(rx)..(cx + rx).min(W as u32) {
                let (dx, dy) = (x.abs_diff(cx), y.abs_diff(cy));
                if r < RECTS || dx * dx + dy * dy < rx * rx {
                    base[y as usize * W + x as usize] = colour;
                }
            }
        }
    }
    let mut img = vec![[0u8; 3]; W * H];
    for (p, (out, b)) in img.iter_mut().zip(&base).enumerate() {
        for (c, (o, &v)) in out.iter_mut().zip(b).enumerate() {
            let grain = (hash(GRAIN_SEED ^ (p as u32 * 4 + c as u32)) >> 28) as i32 - GRAIN;
            *o = (v + grain).clamp(0, 255) as u8;
        }
    }
    img
}

/// FNV-1a (64 bit) of the pixel bytes, to check that the peer built the same image.
fn fnv1a(img: &[Rgb8]) -> u64 {
    img.as_flattened()
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        })
}

fn bench_felzenszwalb(c: &mut Criterion) {
    let img = scene();
    let view = match ImageView::new(W, H, W, &img) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    };
    let params = FelzenszwalbParams::default();
    let mut seg = Felzenszwalb::new(params);
    let mut labels = Vec::new();
    match seg.segment_rgb(view, &mut labels) {
        Ok(n) => println!(
            "felzenszwalb {W}x{H}: image fnv1a {:016x}, {n} segments (scale {}, sigma {}, min_size {})",
            fnv1a(&img),
            params.scale,
            params.sigma,
            params.min_size
        ),
        Err(e) => panic!("{e}"),
    }
    if let Some(path) = std::env::var_os("FELZENSZWALB_LABELS") {
        let bytes: Vec<u8> = labels.iter().flat_map(|l| l.to_le_bytes()).collect();
        if let Err(e) = std::fs::write(&path, bytes) {
            panic!("writing {}: {e}", path.to_string_lossy());
        }
    }

    let mut group = c.benchmark_group("felzenszwalb");
    group.bench_function("rgb_640x480_reused", |b| {
        b.iter(|| black_box(seg.segment_rgb(black_box(view), &mut labels)));
    });
    group.bench_function("rgb_640x480_one_shot", |b| {
        b.iter(|| {
            let mut labels = Vec::new();
            black_box(felzenszwalb_rgb(black_box(view), &params, &mut labels))
        });
    });
    group.finish();
}

criterion_group!(benches, bench_felzenszwalb);
criterion_main!(benches);
