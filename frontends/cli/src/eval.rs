//! `ipercept eval`: the metrics of DESIGN.md for a `model.json` against a `groundtruth.json`.
//!
//! The metric formulas are those of `ipercept_sim::harness`, so `eval`, `demo` and the simulation
//! trials agree.

use ipercept_sim::harness::{axis_error_deg, point_error_m, CONVERGED_FRACTION};
use nalgebra::Vector3;
use serde::Serialize;

use crate::formats::{GroundTruth, JointType, Model, ModelJoint, TrueJoint};

/// Two timestamps within this many seconds are the same frame.
pub const TIME_MATCH_TOL_SECS: f64 = 1e-6;

/// What `eval` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// One entry per ground-truth joint, in ground-truth order.
    pub joints: Vec<JointMetrics>,
}

/// Metrics of one ground-truth joint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointMetrics {
    /// Parent body id.
    pub parent: usize,
    /// Child body id.
    pub child: usize,
    /// Ground-truth type.
    pub true_type: JointType,
    /// Type of the model's joint for the same `(parent, child)`; `disconnected` when the model
    /// has no joint for the pair.
    pub estimated_type: JointType,
    /// `true_type == estimated_type`.
    pub type_correct: bool,
    /// Sign-agnostic angle between the axes (deg), when both have one.
    pub axis_error_deg: Option<f64>,
    /// Revolute position error (m), when both are revolute.
    pub point_error_m: Option<f64>,
    /// RMS joint-value error after convergence (rad or m), when both types agree and have a value.
    pub value_rms: Option<f64>,
    /// Frames in the RMS.
    pub value_frames: usize,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn unit(a: [f64; 3]) -> Vector3<f64> {
    let v = v3(a);
    v / v.norm()
}

/// `+1` when the estimated axis points the same way as the true one, `-1` otherwise: joint values
/// are measured along the axis, so an opposite axis flips their sign.
#[must_use]
pub fn axis_sign(estimated: [f64; 3], truth: [f64; 3]) -> f64 {
    if v3(estimated).dot(&v3(truth)) < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// The revolute reference point: the true axis point closest to the child's centroid when the
/// ground truth gives the centroid, else the true axis point itself.
fn reference_point(gt: &GroundTruth, joint: &TrueJoint, point: [f64; 3]) -> Vector3<f64> {
    gt.bodies
        .iter()
        .find(|b| b.id == joint.child)
        .and_then(|b| b.centroid)
        .map_or_else(|| v3(point), v3)
}

/// RMS of `sign·q_est − q_true` over the ground-truth frames that the trajectory also has (matched
/// by timestamp) and that are "after convergence" as in the harness: `|q_true|` at least
/// [`CONVERGED_FRACTION`] of its largest value over the recording.
fn value_rms(
    gt: &GroundTruth,
    j: usize,
    trajectory: &[(f64, f64)],
    sign: f64,
) -> (Option<f64>, usize) {
    let range = gt
        .frames
        .iter()
        .map(|f| f.joint_values[j].abs())
        .fold(0.0, f64::max);
    if range <= 0.0 {
        return (None, 0);
    }
    let mut traj: Vec<(f64, f64)> = trajectory.to_vec();
    traj.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut sum, mut n) = (0.0, 0usize);
    for f in &gt.frames {
        let q_true = f.joint_values[j];
        if q_true.abs() < CONVERGED_FRACTION * range {
            continue;
        }
        let k = traj.partition_point(|(t, _)| *t < f.t - TIME_MATCH_TOL_SECS);
        let Some(&(t, q)) = traj.get(k) else {
            continue;
        };
        if (t - f.t).abs() <= TIME_MATCH_TOL_SECS {
            let e = sign * q - q_true;
            sum += e * e;
            n += 1;
        }
    }
    ((n > 0).then(|| (sum / n as f64).sqrt()), n)
}

fn joint_metrics(
    gt: &GroundTruth,
    j: usize,
    truth: &TrueJoint,
    est: Option<&ModelJoint>,
) -> JointMetrics {
    let estimated_type = est.map_or(JointType::Disconnected, |e| e.kind);
    let axes = est.and_then(|e| Some((e.axis?, truth.axis?)));
    let axis_error = axes.map(|(a, b)| axis_error_deg(&v3(a), &v3(b)));
    let point_error = match (est, truth.kind) {
        (Some(e), JointType::Revolute) if e.kind == JointType::Revolute => {
            match (e.point, e.axis, truth.point, truth.axis) {
                (Some(p), Some(o), Some(tp), Some(to)) => {
                    let centroid = reference_point(gt, truth, tp);
                    Some(point_error_m(
                        &v3(p),
                        &unit(o),
                        &v3(tp),
                        &unit(to),
                        &centroid,
                    ))
                }
                _ => None,
            }
        }
        _ => None,
    };
    let (value_rms, value_frames) = match est {
        Some(e) if e.kind == truth.kind && truth.kind.has_axis() => {
            let sign = axes.map_or(1.0, |(a, b)| axis_sign(a, b));
            value_rms(gt, j, &e.trajectory, sign)
        }
        _ => (None, 0),
    };
    JointMetrics {
        parent: truth.parent,
        child: truth.child,
        true_type: truth.kind,
        estimated_type,
        type_correct: estimated_type == truth.kind,
        axis_error_deg: axis_error,
        point_error_m: point_error,
        value_rms,
        value_frames,
    }
}

/// The metrics of `model` against `gt`; both must have been validated (see
/// [`crate::formats::read_model`]).
#[must_use]
pub fn evaluate(model: &Model, gt: &GroundTruth) -> Metrics {
    let joints = gt
        .joints
        .iter()
        .enumerate()
        .map(|(j, truth)| {
            let est = model
                .joints
                .iter()
                .find(|m| m.parent == truth.parent && m.child == truth.child);
            joint_metrics(gt, j, truth, est)
        })
        .collect();
    Metrics { joints }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::{Probabilities, TrueBody, TrueFrame, GROUNDTRUTH_FORMAT, MODEL_FORMAT};

    const TOL: f64 = 1e-12;
    const FRAMES: usize = 11;

    /// A revolute joint about the z axis through the origin turning to 1 rad over 10 frames.
    fn truth(centroid: Option<[f64; 3]>) -> GroundTruth {
        GroundTruth {
            format: GROUNDTRUTH_FORMAT.to_owned(),
            camera: None,
            bodies: vec![TrueBody {
                id: 1,
                name: "child".to_owned(),
                centroid,
            }],
            joints: vec![TrueJoint {
                parent: 0,
                child: 1,
                kind: JointType::Revolute,
                axis: Some([0.0, 0.0, 1.0]),
                point: Some([0.0, 0.0, 0.0]),
            }],
            frames: (0..FRAMES)
                .map(|k| TrueFrame {
                    t: k as f64 * 0.1,
                    rgb: None,
                    depth: None,
                    mask: None,
                    joint_values: vec![k as f64 * 0.1],
                    cam_from_body: Default::default(),
                })
                .collect(),
        }
    }

    fn model(axis: [f64; 3], trajectory: Vec<(f64, f64)>) -> Model {
        Model {
            format: MODEL_FORMAT.to_owned(),
            frames: trajectory.len(),
            bodies: Vec::new(),
            joints: vec![ModelJoint {
                parent: 0,
                child: 1,
                kind: JointType::Revolute,
                axis: Some(axis),
                point: Some([0.0, 0.0, 0.0]),
                axis_std_deg: None,
                point_std_m: None,
                probabilities: Probabilities::from_core([0.0, 0.0, 1.0, 0.0]),
                value: 1.0,
                value_std: 0.0,
                trajectory,
            }],
        }
    }

    #[test]
    fn an_opposite_axis_flips_the_values_and_costs_nothing() {
        let gt = truth(None);
        let traj = (0..FRAMES)
            .map(|k| (k as f64 * 0.1, -(k as f64) * 0.1))
            .collect();
        let m = evaluate(&model([0.0, 0.0, -1.0], traj), &gt);
        let j = &m.joints[0];
        assert!(j.type_correct);
        assert!(j.axis_error_deg.unwrap() < 1e-6);
        assert!(j.point_error_m.unwrap() < TOL);
        assert!(j.value_rms.unwrap() < TOL);
        // Frames with |q| >= 25 % of 1 rad: q = 0.3 ... 1.0.
        assert_eq!(j.value_frames, 8);
    }

    #[test]
    fn values_are_matched_by_timestamp() {
        let gt = truth(None);
        // Every other frame, with a constant error of 0.1 rad and a timestamp jitter below 1 µs.
        let traj = (0..FRAMES)
            .step_by(2)
            .map(|k| (k as f64 * 0.1 + 1e-7, k as f64 * 0.1 + 0.1))
            .collect();
        let j = &evaluate(&model([0.0, 0.0, 1.0], traj), &gt).joints[0];
        assert_eq!(j.value_frames, 4);
        assert!((j.value_rms.unwrap() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn the_point_error_is_taken_near_the_centroid_when_known() {
        let axis = [0.5f64.sqrt(), 0.0, 0.5f64.sqrt()];
        let without = evaluate(&model(axis, Vec::new()), &truth(None));
        assert!(without.joints[0].point_error_m.unwrap() < TOL);
        let with = evaluate(&model(axis, Vec::new()), &truth(Some([0.0, 0.0, 1.0])));
        let e = with.joints[0].point_error_m.unwrap();
        assert!((e - 0.5f64.sqrt()).abs() < 1e-9, "{e}");
        assert!((with.joints[0].axis_error_deg.unwrap() - 45.0).abs() < 1e-9);
        assert_eq!(with.joints[0].value_rms, None);
    }

    #[test]
    fn a_pair_missing_from_the_model_counts_as_disconnected() {
        let mut m = model([0.0, 0.0, 1.0], Vec::new());
        m.joints[0].child = 2;
        let j = &evaluate(&m, &truth(None)).joints[0];
        assert_eq!(j.estimated_type, JointType::Disconnected);
        assert!(!j.type_correct);
        assert_eq!(
            (j.axis_error_deg, j.point_error_m, j.value_rms),
            (None, None, None)
        );
    }
}
