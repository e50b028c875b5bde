//! Runs the rigid-body and joint filters of `kinematics-core` on a simulated [`PairScene`] and
//! scores the result against its ground truth with the metrics of DESIGN.md.

use nalgebra::{Matrix3, Vector3};

use kinematics_core::joints::{JointKind, JointParams, SelectionParams};
use kinematics_core::multi_body::{MultiBodyError, MultiBodyEstimator};
use kinematics_core::rigid_body::RigidBodyParams;

use crate::points::{PairScene, SceneKind};

/// Parent body id (the static environment in most scenes).
pub const PARENT: usize = 0;
/// Child body id.
pub const CHILD: usize = 1;
/// χ² quantile with 2 degrees of freedom at 95 %: the axis calibration test.
pub const CHI2_2DOF_95: f64 = 5.991;
/// Frames count as "after convergence" once the joint has covered this fraction of its range.
pub const CONVERGED_FRACTION: f64 = 0.25;

/// The joint type a scene should produce.
#[must_use]
pub fn expected_kind(kind: SceneKind) -> JointKind {
    match kind {
        SceneKind::Revolute => JointKind::Revolute,
        SceneKind::Prismatic => JointKind::Prismatic,
        SceneKind::Rigid => JointKind::Rigid,
        SceneKind::Disconnected => JointKind::Disconnected,
    }
}

/// Scores of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    /// Most likely type at the end.
    pub final_kind: JointKind,
    /// Probabilities at the end.
    pub final_probabilities: [f64; 4],
    /// Axis error (deg, sign-agnostic) at the end, for revolute/prismatic scenes.
    pub final_axis_error_deg: Option<f64>,
    /// Revolute position error (m) at the end.
    pub final_point_error_m: Option<f64>,
    /// Reported axis standard deviation (deg) at the end.
    pub final_axis_std_deg: Option<f64>,
    /// Reported point standard deviation (m) at the end.
    pub final_point_std_m: Option<f64>,
    /// RMS joint-value error over post-convergence frames (rad or m).
    pub value_rms: Option<f64>,
    /// Post-convergence frames with the true axis inside the reported 95 % region.
    pub axis_inside_95: usize,
    /// Post-convergence frames evaluated for calibration.
    pub axis_frames: usize,
    /// Errors reported by the estimator (it carries on after each).
    pub errors: usize,
}

/// Angle between two axes, sign-agnostic (deg).
#[must_use]
pub fn axis_error_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let c = (a.dot(b) / (a.norm() * b.norm())).abs().min(1.0);
    c.acos().to_degrees()
}

/// Distance from the estimated axis line `(p, o)` to the true axis point closest to `centroid`.
#[must_use]
pub fn point_error_m(
    est_point: &Vector3<f64>,
    est_axis: &Vector3<f64>,
    true_point: &Vector3<f64>,
    true_axis: &Vector3<f64>,
    centroid: &Vector3<f64>,
) -> f64 {
    let a0 = true_point + true_axis * (centroid - true_point).dot(true_axis);
    let d = a0 - est_point;
    (d - est_axis * d.dot(est_axis)).norm()
}

/// Runs the filters on `scene` with the given parameters and scores them.
#[must_use]
pub fn run_trial(
    scene: &PairScene,
    rigid: RigidBodyParams,
    joints: JointParams,
    selection: SelectionParams,
) -> TrialResult {
    let traj = scene.simulate();
    let var = scene.noise_std_m * scene.noise_std_m;
    let cov = Matrix3::identity() * var;
    let mut est = MultiBodyEstimator::new(rigid, joints, selection);
    let first = &traj.frames[0];
    let mut errors = 0;
    let add = |id, pts: &[Vector3<f64>], est: &mut MultiBodyEstimator| {
        est.add_body(id, pts, cov, [0.5, 0.2]).is_err()
    };
    errors += usize::from(add(PARENT, &first.parent_obs, &mut est));
    errors += usize::from(add(CHILD, &first.child_obs, &mut est));
    let expected = expected_kind(scene.kind);
    let range = match scene.kind {
        SceneKind::Revolute => scene.revolute_range_rad,
        SceneKind::Prismatic => scene.prismatic_range_m,
        _ => 0.0,
    };
    let centroid = scene.child_centroid();
    let (mut sq_sum, mut sq_n) = (0.0, 0usize);
    let (mut inside, mut evaluated) = (0usize, 0usize);
    let mut last_t = first.t;
    for frame in traj.frames.iter().skip(1) {
        let parent: Vec<_> = frame.parent_obs.iter().map(|p| Some((*p, cov))).collect();
        let child: Vec<_> = frame.child_obs.iter().map(|p| Some((*p, cov))).collect();
        let result: Result<(), MultiBodyError> = est.step(
            frame.t - last_t,
            &[(PARENT, &parent[..]), (CHILD, &child[..])],
        );
        errors += usize::from(result.is_err());
        last_t = frame.t;
        if range <= 0.0 || frame.joint_value.abs() < CONVERGED_FRACTION * range {
            continue;
        }
        let Some(pair) = est.model().pair(PARENT, CHILD) else {
            continue;
        };
        let e = pair.estimate(expected);
        if let Some(axis) = e.axis {
            let sign = if axis.dot(&scene.axis) < 0.0 {
                -1.0
            } else {
                1.0
            };
            let err = sign * e.value - frame.joint_value;
            sq_sum += err * err;
            sq_n += 1;
            if let Some(d2) = e.axis_mahalanobis_sq(&scene.axis) {
                evaluated += 1;
                inside += usize::from(d2 <= CHI2_2DOF_95);
            }
        }
    }
    let pair = est.model().pair(PARENT, CHILD);
    let final_kind = pair.map_or(JointKind::Disconnected, |p| p.most_likely());
    let final_probabilities = pair.map_or([0.25; 4], |p| p.probabilities());
    let e = pair.map(|p| p.estimate(expected));
    let axis = e.and_then(|e| e.axis);
    TrialResult {
        final_kind,
        final_probabilities,
        final_axis_error_deg: axis.map(|a| axis_error_deg(&a, &scene.axis)),
        final_point_error_m: e.and_then(|e| {
            let (p, o) = (e.point?, e.axis?);
            Some(point_error_m(
                &p,
                &o,
                &scene.axis_point,
                &scene.axis,
                &centroid,
            ))
        }),
        final_axis_std_deg: e.and_then(|e| e.axis_std_deg()),
        final_point_std_m: e.and_then(|e| e.point_std_m()),
        value_rms: (sq_n > 0).then(|| (sq_sum / sq_n as f64).sqrt()),
        axis_inside_95: inside,
        axis_frames: evaluated,
        errors,
    }
}

/// [`run_trial`] with default parameters.
#[must_use]
pub fn run_default(scene: &PairScene) -> TrialResult {
    run_trial(
        scene,
        RigidBodyParams::default(),
        JointParams::default(),
        SelectionParams::default(),
    )
}
