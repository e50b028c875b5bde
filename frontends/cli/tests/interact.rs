//! `ipercept demo --interact` (issue 10): the sim arm explores the door and the drawer of the
//! cabinet until the online model knows the joint's axis within paper 004's bound (5°, 5 cm),
//! then drives the joint to the target (45°, 15 cm) with the model, over 10 seeded trials each,
//! against the simulator's ground truth; the active policy against the random one; a slipping
//! grasp detected. Levels 2–3 are fed by the sim's oracle tracker here (true surface points with
//! tracker and depth noise), which keeps 40 closed-loop runs within the test budget; one run per
//! scene goes through the whole KLT pipeline.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

mod common;
use common::scratch;

/// Scratch directories of this suite are named after it.
const SUITE: &str = "interact";

/// Seeds of the trials.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=10;
/// Paper 004's bound on the axis (deg) and axis position (m): the true axis must be within it.
const AXIS_TOL_DEG: f64 = 5.0;
const POINT_TOL_M: f64 = 0.05;
/// Issue 10: mean exploration motion at most 10° (door) and 5 cm (drawer).
const DOOR_MEAN_MOTION_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;
const DRAWER_MEAN_MOTION_M: f64 = 0.05;
/// Issue 10: the final value within ±1° of 45° and ±5 mm of 15 cm in every trial.
const DOOR_FINAL_TOL_RAD: f64 = std::f64::consts::PI / 180.0;
const DRAWER_FINAL_TOL_M: f64 = 0.005;

fn read_json(path: &Path) -> Value {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().expect("a 3-vector");
    [0, 1, 2].map(|i| a[i].as_f64().expect("a number"))
}

/// Sign-agnostic angle between two axes (deg).
fn axis_error_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot: f64 = (0..3).map(|i| a[i] * b[i]).sum();
    let n = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    (dot / (n(a) * n(b))).abs().min(1.0).acos().to_degrees()
}

/// One interaction: `(interaction.json, model.json, groundtruth.json)`.
fn interact(dir: &Path, scene: &str, seed: u64, extra: &[&str]) -> (Value, Value, Value) {
    let out_dir = dir.join(format!("{scene}-{seed}-{}", extra.join("")));
    let out = Command::new(env!("CARGO_BIN_EXE_ipercept"))
        .args([
            "demo",
            scene,
            "--interact",
            "--no-rrd",
            "--seed",
            &seed.to_string(),
        ])
        .args(extra)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{scene} seed {seed}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        read_json(&out_dir.join("interaction.json")),
        read_json(&out_dir.join("model.json")),
        read_json(&out_dir.join("groundtruth.json")),
    )
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// Checks one trial against the ground truth (independently of the binary's own error fields
/// where groundtruth.json allows) and returns its exploration motion.
fn check_trial(scene: &str, kind: &str, (report, model, gt): &(Value, Value, Value)) -> f64 {
    let what = format!("{scene} seed {}: {report}", report["seed"]);
    assert_eq!(report["stopped_on"], "uncertainty", "{what}");
    assert_eq!(report["joint_type"], kind, "{what}");
    // The bound was met when exploration stopped, and the true axis was within it.
    assert!(num(report, "axis_std_deg") <= AXIS_TOL_DEG, "{what}");
    assert!(num(report, "axis_error_deg") <= AXIS_TOL_DEG, "{what}");
    if kind == "revolute" {
        assert!(num(report, "point_std_m") <= POINT_TOL_M, "{what}");
        assert!(num(report, "point_error_m") <= POINT_TOL_M, "{what}");
    }
    // The final model against groundtruth.json (read here, not taken from the report).
    let truth = gt["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["type"] == kind)
        .unwrap_or_else(|| panic!("{what}: no true {kind} joint"));
    let joint = model["joints"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["type"] == kind && j["parent"] == 0)
        .max_by(|a, b| {
            let p = |j: &Value| j["probabilities"][kind].as_f64().unwrap_or(0.0);
            p(a).total_cmp(&p(b))
        })
        .unwrap_or_else(|| panic!("{what}: no estimated {kind} joint"));
    let err = axis_error_deg(vec3(&joint["axis"]), vec3(&truth["axis"]));
    assert!(err <= AXIS_TOL_DEG, "{what}: final axis error {err:.2}°");
    // The final true value is the last frame's in groundtruth.json.
    let frames = gt["frames"].as_array().unwrap();
    let column = gt["joints"]
        .as_array()
        .unwrap()
        .iter()
        .position(|j| j["type"] == kind)
        .unwrap();
    let last_true = frames.last().unwrap()["joint_values"][column]
        .as_f64()
        .unwrap();
    assert!(
        (last_true - num(report, "final_true")).abs() < 1e-6,
        "{what}: groundtruth.json ends at {last_true}"
    );
    let (target, tol) = match kind {
        "revolute" => (45f64.to_radians(), DOOR_FINAL_TOL_RAD),
        _ => (0.15, DRAWER_FINAL_TOL_M),
    };
    assert!(
        (last_true - target).abs() <= tol,
        "{what}: final true value {last_true}, target {target}"
    );
    num(report, "explore_motion")
}

fn trials(scene: &str, kind: &str, mean_bound: f64) {
    let dir = scratch(SUITE, scene);
    let mut active = Vec::new();
    let mut random = Vec::new();
    for seed in SEEDS {
        active.push(check_trial(
            scene,
            kind,
            &interact(&dir, scene, seed, &["--tracker", "oracle"]),
        ));
        let (r, _, _) = interact(
            &dir,
            scene,
            seed,
            &["--tracker", "oracle", "--policy", "random"],
        );
        // A random trial that runs out of budget explored at least what it moved.
        random.push(num(&r, "explore_motion"));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (a, r) = (mean(&active), mean(&random));
    eprintln!("{scene}: mean exploration motion active {a:.4}, random {r:.4} (per trial: {active:?} / {random:?})");
    assert!(
        a <= mean_bound,
        "{scene}: mean exploration motion {a} > {mean_bound}"
    );
    assert!(a < r, "{scene}: active {a} is not below random {r}");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn door_ten_trials_meet_the_bound_and_reach_45_degrees() {
    trials("door", "revolute", DOOR_MEAN_MOTION_RAD);
}

#[test]
fn drawer_ten_trials_meet_the_bound_and_reach_15_cm() {
    trials("drawer", "prismatic", DRAWER_MEAN_MOTION_M);
}

/// The whole pipeline (rendered images, KLT, depth) closes the loop too.
#[test]
fn klt_pipeline_closes_the_loop_on_door_and_drawer() {
    let dir = scratch(SUITE, "klt");
    for (scene, kind) in [("door", "revolute"), ("drawer", "prismatic")] {
        check_trial(scene, kind, &interact(&dir, scene, 1, &[]));
    }
    let _ = fs::remove_dir_all(&dir);
}

/// The hand lets go of the handle early and keeps moving: the run ends on a fault named slip
/// before any drive (the model never met the bound, so nothing was driven blindly), within a
/// few centimetres of hand travel after the slip.
#[test]
fn a_slipping_grasp_is_reported_and_stops_the_run() {
    let dir = scratch(SUITE, "slip");
    for scene in ["door", "drawer"] {
        let (report, _, _) = interact(&dir, scene, 1, &["--tracker", "oracle", "--slip-at", "0.5"]);
        assert_eq!(report["stopped_on"], "fault", "{scene}: {report}");
        assert_eq!(report["fault"], "slip", "{scene}: {report}");
        assert!(
            report["explore_secs"].is_null(),
            "{scene}: it drove: {report}"
        );
        // No part was found yet when the hand let go (0.5 s, 2.5 cm): the fault comes when the
        // hand is 15 cm from the grasp with nothing seen following (InteractParams's
        // discovery_travel_m), within a frame or two.
        let travel = num(&report, "explore_hand_travel_m");
        assert!(travel <= 0.15 + 0.01, "{scene}: {travel} m of hand travel");
    }
    let _ = fs::remove_dir_all(&dir);
}
