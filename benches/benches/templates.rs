//! Benches of `vision_core::templates` (paper 001's whole pipeline per frame: pixel model with 3×3
//! noise suppression, template tracking, new-object detection, accumulation, max-flow
//! segmentation per template) on the built-in `pusher` scene rendered at 640×480 and the paper's
//! 12 Hz. The segmenter runs from the first frame until it holds two templates (the finger and
//! the block, near 2.5 s); each iteration then pushes one of the next `CYCLE` frames, played
//! forwards and backwards so that the motion between consecutive frames stays the scene's.
//! Issue 7's target: two templates at ≥ 100 frames/s (≤ 10 ms per frame). For comparison, the
//! pixel model alone on the same frames.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::Scene;
use vision_core::image::{ImageView, ImageViewMut, Rgb8};
use vision_core::pixel_model::{buffer_len, Channels, PixelModel};
use vision_core::templates::{MotionParams, MotionSegmenter};

/// The paper's frame rate.
const RATE_HZ: f64 = 12.0;
/// `T_manip` for the pusher's finger at 640×480 (about half its image area, as the robot would
/// know from its own model; the paper's 7000 is for its larger manipulator).
const T_MANIP: u32 = 1450;
/// Templates the bench runs with.
const TEMPLATES: usize = 2;
/// Frames after which the segmenter must hold `TEMPLATES` templates (5 s: the block moves from
/// 2 s on).
const MAX_WARMUP_FRAMES: usize = 60;
/// Frames pushed in a cycle once the templates exist (1 s of the push).
const CYCLE: usize = 12;

struct Frame {
    width: usize,
    height: usize,
    rgb: Vec<Rgb8>,
}

impl Frame {
    fn view(&self) -> ImageView<'_, Rgb8> {
        ImageView::new(self.width, self.height, self.width, &self.rgb)
            .unwrap_or_else(|e| panic!("frame view: {e}"))
    }
}

/// Renders `pusher` frame by frame, pushing into `seg`, until it holds `TEMPLATES` templates;
/// returns the index of that frame and the next `CYCLE` frames.
fn warm_up(seg: &mut MotionSegmenter) -> (usize, Vec<Frame>) {
    let scene = Scene::pusher();
    let mut r = Renderer::new(scene).unwrap_or_else(|e| panic!("pusher: {e}"));
    let mut f = r.new_frame();
    let mut k = 0;
    while seg.template_count() < TEMPLATES {
        assert!(
            k < MAX_WARMUP_FRAMES,
            "{} templates after {k} frames",
            seg.template_count()
        );
        r.render_into(&mut f, frame_time(k, RATE_HZ));
        let report = seg
            .push(f.rgb_view())
            .unwrap_or_else(|e| panic!("frame {k}: {e}"));
        if let Some(label) = report.created {
            println!("templates: template {label} created at frame {k} ({report:?})");
        }
        k += 1;
    }
    let frames = (k..k + CYCLE)
        .map(|j| {
            r.render_into(&mut f, frame_time(j, RATE_HZ));
            Frame {
                width: f.width as usize,
                height: f.height as usize,
                rgb: f.rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
            }
        })
        .collect();
    (k - 1, frames)
}

/// `0, 1, …, n−1, n−2, …, 1, 0, 1, …`: frame `i` of the forwards-and-backwards cycle.
fn ping_pong(i: usize, n: usize) -> usize {
    let period = 2 * (n - 1);
    let j = i % period;
    if j < n {
        j
    } else {
        period - j
    }
}

fn bench_templates(c: &mut Criterion) {
    // At most `TEMPLATES`: played backwards the cycle's motion can look new and make a third
    // template; at the cap the unexplained motion is still counted, only creation is skipped.
    let params = MotionParams {
        t_manip: T_MANIP,
        max_templates: TEMPLATES,
        ..MotionParams::default()
    };
    let mut seg = MotionSegmenter::new(params).unwrap_or_else(|e| panic!("{e}"));
    let (at, frames) = warm_up(&mut seg);
    println!(
        "templates: {TEMPLATES} templates at frame {at} ({:.2} s), cycling over frames {}..{}",
        frame_time(at, RATE_HZ),
        at + 1,
        at + CYCLE
    );

    let mut group = c.benchmark_group("templates");
    group.throughput(Throughput::Elements(1));
    group.sample_size(30);
    let mut i = 0;
    let mut most = 0u32;
    group.bench_function("pusher_640x480_two_templates", |b| {
        b.iter(|| {
            i += 1;
            let f = &frames[ping_pong(i, CYCLE)];
            let report = seg
                .push(black_box(f.view()))
                .unwrap_or_else(|e| panic!("{e}"));
            most = most.max(report.moving_pixels);
            black_box(report)
        });
    });
    let area = |l: u8| seg.labels().iter().filter(|&&v| v == l).count();
    println!(
        "templates: {} templates after {i} benched frames, at most {most} moving pixels; \
         last labels: finger {} px, block {} px",
        seg.template_count(),
        area(1),
        area(2)
    );

    // The pixel model alone (no noise suppression: that is private to the segmenter).
    let (w, h) = (frames[0].width, frames[0].height);
    let n = buffer_len(w, h, Channels::Rgb).unwrap_or_else(|| panic!("size"));
    let mut pm = PixelModel::new(
        w,
        h,
        Channels::Rgb,
        params.pixel,
        vec![0u8; n],
        vec![0u32; n],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut out = vec![0u8; w * h];
    let mut update = |f: &Frame, out: &mut [u8]| {
        let dst = ImageViewMut::new(w, h, w, out).unwrap_or_else(|e| panic!("{e}"));
        pm.update_rgb(f.view(), dst)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    for k in 0..usize::from(params.pixel.n_learn) {
        update(&frames[ping_pong(k, CYCLE)], &mut out);
    }
    let mut k = 0;
    group.bench_function("pixel_model_rgb_pusher_640x480", |b| {
        b.iter(|| {
            k += 1;
            black_box(update(black_box(&frames[ping_pong(k, CYCLE)]), &mut out))
        });
    });
    group.finish();
}

criterion_group!(benches, bench_templates);
criterion_main!(benches);
