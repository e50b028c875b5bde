//! Steady state allocates nothing: after its first frames, the whole pipeline (KLT, feature
//! upkeep, depth, levels 2–3) runs a moving scene without a heap allocation per frame (a
//! counting global allocator proves it), though features are lost and renewed all the time.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};
use std::alloc::System;

use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::Scene;
use vision_core::camera::Pinhole;
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::pipeline::{Pipeline, PipelineParams};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn main() {
    // The door while it opens (a body is found, features leave the environment and join it);
    // the globe while every feature on it is renewed.
    measure(Scene::door(), 120, 60);
    measure(Scene::globe(), 300, 60);
}

/// Runs `warm_up` frames of `scene`, then asserts that the next `measured` allocate nothing.
fn measure(scene: Scene, warm_up: usize, measured: usize) {
    let name = scene.name.clone();
    let c = scene.camera;
    let camera = Pinhole::new(c.fx, c.fy, c.cx, c.cy).unwrap();
    let (w, h) = (c.width as usize, c.height as usize);
    let mut renderer = Renderer::new(scene).unwrap();
    let mut frame = renderer.new_frame();
    let frames: Vec<(f64, Vec<u8>, Vec<f32>)> = (0..warm_up + measured)
        .map(|k| {
            let t = frame_time(k, 30.0);
            renderer.render_into(&mut frame, t);
            let gray = frame
                .rgb
                .chunks_exact(3)
                .map(|p| gray_from_rgb_pixel([p[0], p[1], p[2]]))
                .collect();
            (t, gray, frame.depth_m.clone())
        })
        .collect();
    let mut pipeline = Pipeline::new(&PipelineParams::default(), camera).unwrap();
    let mut step = |k: usize| {
        let (t, gray, depth) = &frames[k];
        pipeline
            .process(
                *t,
                ImageView::new(w, h, w, gray).unwrap(),
                ImageView::new(w, h, w, depth).unwrap(),
            )
            .unwrap()
    };
    for k in 0..warm_up {
        step(k);
    }
    let mut worst = (0, 0);
    let mut total = 0;
    for k in warm_up..warm_up + measured {
        let region = Region::new(GLOBAL);
        let report = step(k);
        let stats = region.change();
        let n = stats.allocations + stats.reallocations;
        total += n;
        if n > worst.1 {
            worst = (k, n);
        }
        assert!(report.bodies >= 1);
    }
    println!(
        "pipeline_alloc {name}: {total} allocations over {measured} frames (worst frame {} with {})",
        worst.0, worst.1
    );
    assert_eq!(total, 0, "{name}: the pipeline allocated in steady state");
}
