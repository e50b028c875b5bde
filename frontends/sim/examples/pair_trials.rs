//! Prints accuracy, type selection and calibration of the joint filters over seeded trials:
//! `cargo run --release -p ipercept-sim --example pair_trials [TRIALS] [FIRST_SEED] [REST_SECS] [NOISE_M]`
//! (defaults: 20 trials from seed 0, the scene's own rest and noise).

use ipercept_sim::harness::{expected_kind, run_default};
use ipercept_sim::points::{PairScene, SceneKind};

fn main() {
    let trials: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let arg = |i: usize| std::env::args().nth(i).and_then(|s| s.parse::<f64>().ok());
    let first = arg(2).map_or(0, |s| s as u64);
    let rest = arg(3);
    let noise = arg(4);
    for kind in SceneKind::ALL {
        let (mut correct, mut inside, mut frames) = (0, 0, 0);
        let (mut worst_axis, mut worst_point, mut worst_value) = (0.0f64, 0.0f64, 0.0f64);
        for seed in first..first + trials {
            let mut scene = PairScene::random(kind, seed);
            if let Some(r) = rest {
                scene.rest_secs = r;
            }
            if let Some(n) = noise {
                scene.noise_std_m = n;
            }
            let r = run_default(&scene);
            if r.final_kind == expected_kind(kind) {
                correct += 1;
            } else {
                println!(
                    "  {kind:?} seed {seed}: got {} p={:?}",
                    r.final_kind, r.final_probabilities
                );
            }
            inside += r.axis_inside_95;
            frames += r.axis_frames;
            worst_axis = worst_axis.max(r.final_axis_error_deg.unwrap_or(0.0));
            worst_point = worst_point.max(r.final_point_error_m.unwrap_or(0.0));
            worst_value = worst_value.max(r.value_rms.unwrap_or(0.0));
        }
        println!(
            "{kind:?}: correct {correct}/{trials}, worst final axis {worst_axis:.3} deg, worst point {:.2} mm, worst value rms {worst_value:.5}, calibration {:.1} % of {frames} frames",
            worst_point * 1000.0,
            100.0 * inside as f64 / frames.max(1) as f64
        );
    }
}
