//! Benches of `ipercept_sim::render`: one 640×480 RGB-D + mask frame of the built-in `cabinet`
//! scene (18 primitives), noise-free and with the default Kinect-like sensor noise, with the
//! cached static layer (the default: only the door and drawer are re-rendered) and without; and
//! of `cabinet-book` (20 primitives) with a static and with a moving camera (no cache possible).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ipercept_sim::render::{Renderer, SensorNoise};
use ipercept_sim::scene::{NoiseLevel, Scene};

/// Label, scene, noise, static layer on.
type Case = (&'static str, fn() -> Scene, NoiseLevel, bool);

fn bench_render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render");
    group.throughput(Throughput::Elements(1));
    let panning = || {
        let mut s = Scene::cabinet_book();
        s.camera_motion = vec![
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [9.0, 0.3, 0.05, -0.1, 0.0, -12.0, 2.0],
        ];
        s
    };
    let cases: [Case; 5] = [
        (
            "cabinet_640x480_clean",
            Scene::cabinet,
            NoiseLevel::None,
            true,
        ),
        (
            "cabinet_640x480_noisy",
            Scene::cabinet,
            NoiseLevel::Default,
            true,
        ),
        // Every primitive re-rendered every frame: the cost of a first frame or a moving scene.
        (
            "cabinet_640x480_clean_no_static_layer",
            Scene::cabinet,
            NoiseLevel::None,
            false,
        ),
        (
            "cabinet_book_20_prims_noisy",
            Scene::cabinet_book,
            NoiseLevel::Default,
            true,
        ),
        (
            "cabinet_book_20_prims_noisy_moving_camera",
            panning,
            NoiseLevel::Default,
            true,
        ),
    ];
    for (label, make, level, static_layer) in cases {
        let Ok(mut renderer) = Renderer::new(make()) else {
            return;
        };
        renderer.set_noise(SensorNoise::from_level(level));
        renderer.set_static_layer(static_layer);
        let mut frame = renderer.new_frame();
        let mut t = 0.0;
        group.bench_function(label, |b| {
            b.iter(|| {
                // Advance time so every iteration re-poses the bodies (door and drawer move).
                t = (t + 1.0 / 30.0) % 9.0;
                renderer.render_into(&mut frame, black_box(t));
                black_box(frame.rgb[0]);
            });
        });
    }
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
