//! Joint recovery from synthetic 3-D point trajectories (issue 2): 50 points per body, 3 mm
//! Gaussian noise, 30 Hz, 100 seeded trials per joint type, through the whole chain
//! points → rigid-body filters → single-frame poses → joint filters → model selection.

use ipercept_sim::harness::{expected_kind, run_default, TrialResult};
use ipercept_sim::points::{PairScene, SceneKind};

const TRIALS: u64 = 100;
/// At least this many trials of each type must select the right type.
const MIN_CORRECT: usize = 95;
const MAX_AXIS_ERROR_DEG: f64 = 1.0;
const MAX_POINT_ERROR_M: f64 = 0.005;
const MAX_REVOLUTE_VALUE_RMS_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
const MAX_PRISMATIC_VALUE_RMS_M: f64 = 0.002;
/// The true axis must lie inside the reported 95 % region in this fraction of post-convergence
/// frames: not less (overconfident) and not more (uselessly wide).
const CALIBRATION_RANGE: (f64, f64) = (0.85, 0.99);

fn trials(kind: SceneKind) -> Vec<TrialResult> {
    (0..TRIALS)
        .map(|seed| run_default(&PairScene::random(kind, seed)))
        .collect()
}

fn correct(kind: SceneKind, results: &[TrialResult]) -> usize {
    results
        .iter()
        .filter(|r| r.final_kind == expected_kind(kind))
        .count()
}

fn calibration(results: &[TrialResult]) -> f64 {
    let inside: usize = results.iter().map(|r| r.axis_inside_95).sum();
    let frames: usize = results.iter().map(|r| r.axis_frames).sum();
    assert!(frames > 0, "no post-convergence frames were evaluated");
    inside as f64 / frames as f64
}

fn worst(results: &[TrialResult], f: impl Fn(&TrialResult) -> Option<f64>) -> f64 {
    results
        .iter()
        // A missing metric counts as infinitely bad, so the assertion below fails.
        .map(|r| f(r).unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

#[test]
fn revolute_60_degrees() {
    let r = trials(SceneKind::Revolute);
    let n = correct(SceneKind::Revolute, &r);
    let axis = worst(&r, |t| t.final_axis_error_deg);
    let point = worst(&r, |t| t.final_point_error_m);
    let value = worst(&r, |t| t.value_rms);
    let cal = calibration(&r);
    eprintln!(
        "revolute: {n}/{TRIALS} correct, worst axis {axis:.3} deg, worst point {:.2} mm, worst value RMS {:.3} deg, calibration {:.1} %",
        point * 1e3,
        value.to_degrees(),
        cal * 100.0
    );
    assert!(
        n >= MIN_CORRECT,
        "only {n} of {TRIALS} revolute trials correct"
    );
    assert!(axis < MAX_AXIS_ERROR_DEG, "axis error {axis} deg");
    assert!(point < MAX_POINT_ERROR_M, "point error {point} m");
    assert!(value < MAX_REVOLUTE_VALUE_RMS_RAD, "value RMS {value} rad");
    assert!(
        (CALIBRATION_RANGE.0..=CALIBRATION_RANGE.1).contains(&cal),
        "calibration {cal}"
    );
    assert!(r.iter().all(|t| t.errors == 0));
}

#[test]
fn prismatic_20_cm() {
    let r = trials(SceneKind::Prismatic);
    let n = correct(SceneKind::Prismatic, &r);
    let axis = worst(&r, |t| t.final_axis_error_deg);
    let value = worst(&r, |t| t.value_rms);
    let cal = calibration(&r);
    eprintln!(
        "prismatic: {n}/{TRIALS} correct, worst axis {axis:.3} deg, worst value RMS {:.2} mm, calibration {:.1} %",
        value * 1e3,
        cal * 100.0
    );
    assert!(
        n >= MIN_CORRECT,
        "only {n} of {TRIALS} prismatic trials correct"
    );
    assert!(axis < MAX_AXIS_ERROR_DEG, "axis error {axis} deg");
    assert!(value < MAX_PRISMATIC_VALUE_RMS_M, "value RMS {value} m");
    assert!(
        (CALIBRATION_RANGE.0..=CALIBRATION_RANGE.1).contains(&cal),
        "calibration {cal}"
    );
    assert!(r.iter().all(|t| t.errors == 0));
}

#[test]
fn rigid_pairs_moving_together() {
    let r = trials(SceneKind::Rigid);
    let n = correct(SceneKind::Rigid, &r);
    eprintln!("rigid: {n}/{TRIALS} correct");
    assert!(
        n >= MIN_CORRECT,
        "only {n} of {TRIALS} rigid trials correct"
    );
}

#[test]
fn disconnected_free_6dof_motion() {
    let r = trials(SceneKind::Disconnected);
    let n = correct(SceneKind::Disconnected, &r);
    eprintln!("disconnected: {n}/{TRIALS} correct");
    assert!(
        n >= MIN_CORRECT,
        "only {n} of {TRIALS} disconnected trials correct"
    );
}
