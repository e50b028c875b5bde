//! Bench of the whole online pipeline (`vision_core::pipeline`: Shi–Tomasi + KLT seeded by the
//! estimator, depth, levels 2–3) on 90 rendered 640×480 frames of the `drawer` scene at default
//! noise (3 s: at rest, then opening), with 150 and 500 features. Throughput is in frames, so
//! criterion's "elem/s" is frames per second of the pipeline (rendering excluded).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::Scene;
use vision_core::camera::Pinhole;
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::pipeline::{Pipeline, PipelineParams};

const FRAMES: usize = 90;

struct Frame {
    t: f64,
    gray: Vec<u8>,
    depth: Vec<f32>,
}

fn frames() -> Option<(Vec<Frame>, Pinhole, usize, usize)> {
    let scene = Scene::drawer();
    let c = scene.camera;
    let camera = Pinhole::new(c.fx, c.fy, c.cx, c.cy).ok()?;
    let mut r = Renderer::new(scene).ok()?;
    let mut f = r.new_frame();
    let out = (0..FRAMES)
        .map(|k| {
            let t = frame_time(k, 30.0);
            r.render_into(&mut f, t);
            Frame {
                t,
                gray: f
                    .rgb
                    .chunks_exact(3)
                    .map(|p| gray_from_rgb_pixel([p[0], p[1], p[2]]))
                    .collect(),
                depth: f.depth_m.clone(),
            }
        })
        .collect();
    Some((out, camera, c.width as usize, c.height as usize))
}

fn bench_pipeline(c: &mut Criterion) {
    let Some((frames, camera, w, h)) = frames() else {
        return;
    };
    let mut group = c.benchmark_group("pipeline");
    group.sample_size(10);
    group.throughput(Throughput::Elements(FRAMES as u64));
    for features in [150, 500] {
        let params = PipelineParams {
            features,
            ..PipelineParams::default()
        };
        group.bench_function(format!("drawer_640x480_{features}_features"), |b| {
            b.iter_batched(
                || Pipeline::new(&params, camera).ok(),
                |p| {
                    let mut p = p?;
                    for f in &frames {
                        let gray = ImageView::new(w, h, w, &f.gray).ok()?;
                        let depth = ImageView::new(w, h, w, &f.depth).ok()?;
                        let _ = black_box(p.process(f.t, gray, depth));
                    }
                    Some(p)
                },
                BatchSize::LargeInput,
            );
        });
    }
    group.finish();
}

criterion_group!(benches, bench_pipeline);
criterion_main!(benches);
