//! Benches of `kinematics_core::planar::extract` (paper 003): on the KLT tracks of the rendered
//! `scissors` and `pliers2` scenes (15 Hz, the features of the first frame that lasted), and the
//! constant-distance graph alone. Tracks are made once, outside the timing.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::Scene;
use kinematics_core::planar::{constant_distance_graph, extract, PlanarParams, Tracks};
use vision_core::planar_tracks::{PlanarTrackParams, PlanarTracker, PlanarTracks};

/// Frame rate of the rendered interactions (as the integration tests).
const RATE: f64 = 15.0;

fn scene_tracks(name: &str) -> PlanarTracks {
    let Some(scene) = Scene::builtin(name) else {
        panic!("no built-in scene {name}");
    };
    let frames = (scene.duration_secs * RATE).round() as usize + 1;
    let mut renderer = Renderer::new(scene).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut frame = renderer.new_frame();
    let mut tracker =
        PlanarTracker::new(PlanarTrackParams::default()).unwrap_or_else(|e| panic!("tracker: {e}"));
    for k in 0..frames {
        renderer.render_into(&mut frame, frame_time(k, RATE));
        tracker
            .push_frame(frame.rgb_view())
            .unwrap_or_else(|e| panic!("{name} frame {k}: {e}"));
    }
    tracker.tracks()
}

fn bench_planar(c: &mut Criterion) {
    let params = PlanarParams::default();
    for name in ["scissors", "pliers2"] {
        let tracks = scene_tracks(name);
        let view =
            Tracks::new(&tracks.positions, tracks.frames).unwrap_or_else(|e| panic!("{name}: {e}"));
        let label = format!("{name}/{}x{}", view.len(), view.frames());
        c.bench_function(&format!("planar_extract/{label}"), |b| {
            b.iter(|| extract(black_box(&view), &params));
        });
        c.bench_function(&format!("planar_graph/{label}"), |b| {
            b.iter(|| constant_distance_graph(black_box(&view), &params));
        });
    }
}

criterion_group! {
    name = benches;
    // One extraction takes seconds: ten samples.
    config = Criterion::default().sample_size(10);
    targets = bench_planar
}
criterion_main!(benches);
