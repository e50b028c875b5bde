//! Benches of fixation-based segmentation at 640×480: the edge map (once per frame, at half
//! resolution by default), one segmentation (alone and keeping 300 outside points out), and
//! the union over 20 and 30 fixation points (paper
//! 000 segments each rigid-body cluster as the union over its features). The scene: a noisy
//! background with five objects (discs and rectangles, two with a checker texture); the fixation
//! points are drawn inside the objects with a fixed seed.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use vision_core::fixation::{EdgeMap, EdgeParams, FixationParams, FixationSegmenter};
use vision_core::image::{ImageView, ImageViewMut, Rgb8};

const W: usize = 640;
const H: usize = 480;
const SEED: u64 = 11;

/// An object: inside test, colour at a pixel.
struct Object {
    inside: fn(f32, f32) -> bool,
    colour: fn(f32, f32) -> Rgb8,
}

fn checker(x: f32, y: f32) -> Rgb8 {
    if ((x / 16.0) as i32 + (y / 16.0) as i32) % 2 == 0 {
        [220, 200, 60]
    } else {
        [60, 40, 140]
    }
}

const OBJECTS: [Object; 5] = [
    Object {
        inside: |x, y| (x - 150.0).powi(2) + (y - 140.0).powi(2) < 90.0 * 90.0,
        colour: |_, _| [200, 70, 60],
    },
    Object {
        inside: |x, y| (300.0..440.0).contains(&x) && (60.0..200.0).contains(&y),
        colour: checker,
    },
    Object {
        inside: |x, y| (x - 530.0).powi(2) + (y - 330.0).powi(2) < 70.0 * 70.0,
        colour: |_, _| [60, 180, 90],
    },
    Object {
        inside: |x, y| (80.0..260.0).contains(&x) && (300.0..430.0).contains(&y),
        colour: checker,
    },
    Object {
        inside: |x, y| (x - 370.0).powi(2) + (y - 360.0).powi(2) < 60.0 * 60.0,
        colour: |_, _| [230, 230, 240],
    },
];

fn scene(rng: &mut Pcg64) -> Vec<Rgb8> {
    (0..W * H)
        .map(|i| {
            let (x, y) = ((i % W) as f32, (i / W) as f32);
            let c = OBJECTS
                .iter()
                .find(|o| (o.inside)(x, y))
                .map_or([90, 110 + (y / 8.0) as u8, 130], |o| (o.colour)(x, y));
            c.map(|v| (i32::from(v) + rng.random_range(-10..=10)).clamp(0, 255) as u8)
        })
        .collect()
}

/// `n` fixation points inside the objects, round robin.
fn fixations(rng: &mut Pcg64, n: usize) -> Vec<[f32; 2]> {
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    while out.len() < n {
        let p = [
            rng.random_range(0.0..W as f32 - 1.0),
            rng.random_range(0.0..H as f32 - 1.0),
        ];
        if (OBJECTS[k % OBJECTS.len()].inside)(p[0], p[1]) {
            out.push(p);
            k += 1;
        }
    }
    out
}

fn mask_view(mask: &mut [u8]) -> ImageViewMut<'_, u8> {
    match ImageViewMut::new(W, H, W, mask) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn bench_fixation(c: &mut Criterion) {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let rgb = scene(&mut rng);
    let points = fixations(&mut rng, 30);
    let view = match ImageView::new(W, H, W, &rgb) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    };
    let params = EdgeParams::default();
    let mut group = c.benchmark_group("fixation");
    let mut edges = match EdgeMap::compute(view, &params) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    };
    group.bench_function("edge_map_640x480_half_res", |b| {
        b.iter(|| black_box(edges.update(black_box(view), &params)))
    });
    let mut segmenter = match FixationSegmenter::new(FixationParams::default()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut mask = vec![0u8; W * H];
    group.bench_function("segment_one_640x480", |b| {
        b.iter(|| black_box(segmenter.segment(&edges, points[0], mask_view(&mut mask))))
    });
    // Paper 000's masks keep the other bodies' features out: 300 outside points, anywhere.
    let outside: Vec<[f32; 2]> = (0..300)
        .map(|_| {
            [
                rng.random_range(0.0..W as f32 - 1.0),
                rng.random_range(0.0..H as f32 - 1.0),
            ]
        })
        .collect();
    group.bench_function("segment_one_excluding_300_640x480", |b| {
        b.iter(|| {
            black_box(segmenter.segment_excluding(
                &edges,
                points[0],
                &outside,
                mask_view(&mut mask),
            ))
        })
    });
    for n in [20, 30] {
        group.bench_with_input(BenchmarkId::new("union_640x480", n), &n, |b, &n| {
            b.iter(|| {
                black_box(segmenter.segment_union(&edges, &points[..n], mask_view(&mut mask)))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_fixation);
criterion_main!(benches);
