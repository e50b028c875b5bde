//! Benches of vision-core's tracking front end at 640×480 (the issue 4 peer setup): pyramid
//! building, Shi–Tomasi corners and pyramidal KLT (window 21, max level 3) for 150, 500 and
//! 1000 features, on a photo-like value-noise texture and its warp by 1° + (2.3, 1.7) px.
//! `benches/peers/klt_opencv.py` times OpenCV on the same kind of pair.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::ImageView;
use vision_core::klt::{track_points, AffineTrack, KltParams, KltTracker, Track};
use vision_core::pyramid::Pyramid;

const W: usize = 640;
const H: usize = 480;
const COUNTS: [usize; 3] = [150, 500, 1000];
const SEED: u64 = 4;

/// Value noise over four octaves, bilinear, sampled through the inverse of a rotation about the
/// centre plus a shift (so the second frame is the first one warped).
fn frame(grids: &[(f64, usize, Vec<f64>)], deg: f64, shift: [f64; 2]) -> Vec<u8> {
    let (s, c) = deg.to_radians().sin_cos();
    let (cx, cy) = (W as f64 / 2.0, H as f64 / 2.0);
    let mut out = vec![0u8; W * H];
    for y in 0..H {
        for x in 0..W {
            let (dx, dy) = (x as f64 - shift[0] - cx, y as f64 - shift[1] - cy);
            let (sx, sy) = (c * dx + s * dy + cx, -s * dx + c * dy + cy);
            let mut v = 0.0;
            let mut amp = 1.0;
            for (cell, gw, g) in grids {
                let (u, w) = (sx / cell + 1.0, sy / cell + 1.0);
                let (i, j) = (u.floor().max(0.0) as usize, w.floor().max(0.0) as usize);
                let (fu, fw) = (u - u.floor(), w - w.floor());
                let at = |a: usize, b: usize| g[(b.min(g.len() / gw - 1)) * gw + a.min(gw - 1)];
                let top = at(i, j) * (1.0 - fu) + at(i + 1, j) * fu;
                let bottom = at(i, j + 1) * (1.0 - fu) + at(i + 1, j + 1) * fu;
                v += amp * (top * (1.0 - fw) + bottom * fw);
                amp *= 0.6;
            }
            out[y * W + x] = (128.0 + 60.0 * v).clamp(0.0, 255.0) as u8;
        }
    }
    out
}

fn pair() -> (Vec<u8>, Vec<u8>) {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let grids: Vec<(f64, usize, Vec<f64>)> = [48.0, 24.0, 12.0, 6.0]
        .iter()
        .map(|&cell: &f64| {
            let gw = (W as f64 / cell) as usize + 4;
            let gh = (H as f64 / cell) as usize + 4;
            (
                cell,
                gw,
                (0..gw * gh).map(|_| rng.random_range(-1.0..1.0)).collect(),
            )
        })
        .collect();
    (
        frame(&grids, 0.0, [0.0, 0.0]),
        frame(&grids, 1.0, [2.3, 1.7]),
    )
}

fn view(img: &[u8]) -> ImageView<'_, u8> {
    match ImageView::new(W, H, W, img) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn bench_klt(c: &mut Criterion) {
    let (a, b) = pair();
    let params = KltParams::default();
    let mut group = c.benchmark_group("pyramid");
    let mut pyr = Pyramid::new();
    group.bench_function("build_640x480_4_levels", |bench| {
        bench.iter(|| {
            black_box(pyr.build(
                view(black_box(&a)),
                params.max_level,
                params.pyramid_border(),
                params.win_size,
            ))
        });
    });
    group.finish();

    let mut group = c.benchmark_group("corners");
    let mut detector = CornerDetector::new(CornerParams::default());
    let mut corners = vec![[0.0f32; 2]; 1000];
    for n in COUNTS {
        group.bench_with_input(
            BenchmarkId::new("shi_tomasi_640x480", n),
            &n,
            |bench, &n| {
                bench.iter(|| black_box(detector.detect(view(&a), None, &mut corners[..n])));
            },
        );
    }
    group.finish();

    let Ok(count) = detector.detect(view(&a), None, &mut corners) else {
        return;
    };
    let mut prev = Pyramid::new();
    let mut next = Pyramid::new();
    let build = |p: &mut Pyramid, img: &[u8]| {
        let _ = p.build(
            view(img),
            params.max_level,
            params.pyramid_border(),
            params.win_size,
        );
    };
    build(&mut prev, &a);
    build(&mut next, &b);
    let mut tracks = vec![Track::default(); 1000];
    let mut group = c.benchmark_group("klt");
    for n in COUNTS {
        let n = n.min(count);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(
            BenchmarkId::new("track_prebuilt_pyramids", n),
            &n,
            |bench, &n| {
                let (pv, pn) = prev.views();
                let (nv, nn) = next.views();
                bench.iter(|| {
                    black_box(track_points(
                        &pv[..pn],
                        &nv[..nn],
                        &params,
                        &corners[..n],
                        None,
                        &mut tracks[..n],
                    ))
                });
            },
        );
        // What `ipercept bench klt` and the OpenCV peer time: both pyramids built, then KLT.
        let Ok(mut tracker) = KltTracker::new(params) else {
            return;
        };
        group.bench_with_input(
            BenchmarkId::new("with_both_pyramids", n),
            &n,
            |bench, &n| {
                bench.iter(|| {
                    let _ = tracker.push_frame(view(&a));
                    let _ = tracker.push_frame(view(&b));
                    black_box(tracker.track(&corners[..n], None, &mut tracks[..n]))
                });
            },
        );
    }
    let Ok(mut tracker) = KltTracker::new(params) else {
        return;
    };
    let _ = tracker.push_frame(view(&a));
    let _ = tracker.push_frame(view(&b));
    let mut affine = vec![AffineTrack::default(); 150];
    let n = 150.min(count);
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function(BenchmarkId::new("affine_prebuilt_pyramids", n), |bench| {
        bench.iter(|| black_box(tracker.track_affine(&corners[..n], None, &mut affine[..n])));
    });
    group.finish();
}

criterion_group!(benches, bench_klt);
criterion_main!(benches);
