//! `ipercept demo`: a simulated two-body point scene through the multi-body estimator, frame by
//! frame as `ipercept_sim::harness::run_trial` runs it, written out as `model.json` and
//! `groundtruth.json` and summarised against the ground truth.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::anyhow;
use clap::ValueEnum;
use ipercept_sim::harness::{CHILD, PARENT};
use ipercept_sim::points::{PairScene, PointFrame, SceneKind, Trajectory};
use kinematics_core::joints::{JointEstimate, JointKind, JointPair, JointParams, SelectionParams};
use kinematics_core::multi_body::{FeatureSample, MultiBodyError, MultiBodyEstimator};
use kinematics_core::rigid_body::RigidBodyParams;
use kinematics_core::se3::Se3;
use nalgebra::{Matrix3, Vector3};

use crate::eval::{axis_sign, evaluate, JointMetrics};
use crate::events::EventLog;
use crate::formats::{
    write_json_atomic, GroundTruth, GtBody, GtFrame, GtJoint, JointType, Model, ModelBody,
    ModelJoint, Probabilities, GROUNDTRUTH_FORMAT, MODEL_FORMAT,
};

/// Initial velocity uncertainty `[rad/s, m/s]` of a new body: the value `run_trial` uses.
const BIRTH_VELOCITY_STD: [f64; 2] = [0.5, 0.2];
/// A body is reported static when its filtered displacement since the first frame never exceeds
/// this rotation (rad, 1°) ...
const STATIC_MAX_ANGLE_RAD: f64 = 1.0_f64.to_radians();
/// ... and never moves its centroid by more than this (m, 5 mm: a few times the filtered pose noise
/// of the demo scenes). Measured at the centroid, not at the camera origin a metre or more away,
/// where rotation noise alone would move it by millimetres.
const STATIC_MAX_TRANSLATION_M: f64 = 0.005;

/// The built-in scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scene {
    /// A door: the child rotates 60° about a hinge.
    Revolute,
    /// A drawer: the child slides 20 cm.
    Prismatic,
    /// Both bodies move together.
    Rigid,
    /// The child moves freely.
    Disconnected,
}

impl Scene {
    fn kind(self) -> SceneKind {
        match self {
            Self::Revolute => SceneKind::Revolute,
            Self::Prismatic => SceneKind::Prismatic,
            Self::Rigid => SceneKind::Rigid,
            Self::Disconnected => SceneKind::Disconnected,
        }
    }
}

/// The estimator of the demo, built in one place so a constructor change touches one line.
fn new_estimator() -> MultiBodyEstimator {
    MultiBodyEstimator::new(
        RigidBodyParams::default(),
        JointParams::default(),
        SelectionParams::default(),
    )
}

/// One body pair's estimates of every joint type, per frame.
struct PairTrack {
    parent: usize,
    child: usize,
    per_frame: Vec<[JointEstimate; 4]>,
}

/// One body's size and largest filtered displacement.
struct BodyTrack {
    id: usize,
    features: usize,
    centroid: Vector3<f64>,
    max_angle_rad: f64,
    max_centroid_shift_m: f64,
}

/// What the run produced.
struct Run {
    estimator: MultiBodyEstimator,
    timestamps: Vec<f64>,
    pairs: Vec<PairTrack>,
    bodies: Vec<BodyTrack>,
    errors: usize,
    first_error: Option<MultiBodyError>,
}

impl Run {
    fn record(&mut self, t: f64) {
        self.timestamps.push(t);
        for p in &mut self.pairs {
            if let Some(pair) = self.estimator.model().pair(p.parent, p.child) {
                p.per_frame.push(JointKind::ALL.map(|k| pair.estimate(k)));
            }
        }
        for b in &mut self.bodies {
            if let Some(s) = self.estimator.body_state(b.id) {
                let (angle, _) = s.pose.magnitude();
                let shift = (s.pose.transform_point(&b.centroid) - b.centroid).norm();
                b.max_angle_rad = b.max_angle_rad.max(angle);
                b.max_centroid_shift_m = b.max_centroid_shift_m.max(shift);
            }
        }
    }

    fn event(&self, k: usize, t: f64) -> crate::events::FrameEvent {
        let bodies = self.bodies.iter().map(|b| (b.id, b.features));
        crate::events::multi_body_event(k, t, &self.estimator, bodies)
    }

    fn note(&mut self, result: Result<(), MultiBodyError>) {
        if let Err(e) = result {
            self.errors += 1;
            self.first_error.get_or_insert(e);
        }
    }
}

/// Runs the estimator over the recording as `run_trial` does: both bodies born in the first
/// frame with the noise covariance of the scene, then one step per frame. Errors are counted and
/// the estimator carries on, as in the harness.
fn track(
    scene: &PairScene,
    traj: &Trajectory,
    events: &mut EventLog,
    rrd: &mut crate::rrd::Rrd,
) -> anyhow::Result<Run> {
    let first = traj
        .frames
        .first()
        .ok_or_else(|| anyhow!("the scene has no frames"))?;
    let var = scene.noise_std_m * scene.noise_std_m;
    let cov = Matrix3::identity() * var;
    let mut run = Run {
        estimator: new_estimator(),
        timestamps: Vec::with_capacity(traj.frames.len()),
        pairs: Vec::new(),
        bodies: Vec::new(),
        errors: 0,
        first_error: None,
    };
    for (id, pts) in [(PARENT, &first.parent_obs), (CHILD, &first.child_obs)] {
        let result = run.estimator.add_body(id, pts, cov, BIRTH_VELOCITY_STD);
        run.note(result);
        run.bodies.push(BodyTrack {
            id,
            features: pts.len(),
            centroid: centroid(pts),
            max_angle_rad: 0.0,
            max_centroid_shift_m: 0.0,
        });
    }
    run.pairs = run
        .estimator
        .model()
        .joints()
        .map(|j| PairTrack {
            parent: j.parent,
            child: j.child,
            per_frame: Vec::with_capacity(traj.frames.len()),
        })
        .collect();
    run.record(first.t);
    events.write(&run.event(0, first.t))?;
    rrd.points_frame(0, first.t, &observed(first), &run.estimator);
    let mut last_t = first.t;
    let mut parent: Vec<FeatureSample> = Vec::new();
    let mut child: Vec<FeatureSample> = Vec::new();
    for (k, frame) in traj.frames.iter().enumerate().skip(1) {
        parent.clear();
        parent.extend(frame.parent_obs.iter().map(|p| Some((*p, cov))));
        child.clear();
        child.extend(frame.child_obs.iter().map(|p| Some((*p, cov))));
        let result = run.estimator.step(
            frame.t - last_t,
            &[(PARENT, &parent[..]), (CHILD, &child[..])],
        );
        run.note(result);
        last_t = frame.t;
        run.record(frame.t);
        events.write(&run.event(k, frame.t))?;
        rrd.points_frame(
            run.timestamps.len() - 1,
            frame.t,
            &observed(frame),
            &run.estimator,
        );
    }
    Ok(run)
}

/// A frame's observed points per body, for the Rerun recording.
fn observed(f: &PointFrame) -> [(usize, &[Vector3<f64>]); 2] {
    [(PARENT, &f.parent_obs[..]), (CHILD, &f.child_obs[..])]
}

pub(crate) fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A pair's `model.json` joint: its most likely type's estimate, and the trajectory of that type's
/// values at `timestamps` (with `per_frame[k]` the estimates of every type at `timestamps[k]`),
/// all measured along the final axis, from the first frame at which that type's filter was
/// initialised.
pub(crate) fn model_joint(
    parent: usize,
    child: usize,
    pair: &JointPair,
    timestamps: &[f64],
    per_frame: &[[JointEstimate; 4]],
) -> ModelJoint {
    let kind = pair.most_likely();
    let e = pair.estimate(kind);
    let trajectory = timestamps
        .iter()
        .zip(per_frame)
        // Before its filter has seen enough motion to set its axis, a type has no joint value
        // (its `q` is the prior's 0 and the updates of a guessed axis): e.g. the first frame of
        // a pair found moving, whose joint had already turned.
        .filter(|(_, per_kind)| per_kind[kind.index()].initialized)
        .map(|(t, per_kind)| {
            let f = &per_kind[kind.index()];
            let sign = match (f.axis, e.axis) {
                (Some(a), Some(b)) => axis_sign(arr(&a), arr(&b)),
                _ => 1.0,
            };
            // `+ 0.0` turns the -0.0 of a flipped zero into 0.0 in the file.
            (*t, sign * f.value + 0.0)
        })
        .collect();
    ModelJoint {
        parent,
        child,
        kind: kind.into(),
        axis: e.axis.map(|a| arr(&a)),
        point: e.point.map(|p| arr(&p)),
        axis_std_deg: e.axis_std_deg(),
        point_std_m: e.point_std_m(),
        probabilities: Probabilities::from_core(pair.probabilities()),
        value: e.value,
        value_std: e.value_std,
        trajectory,
    }
}

fn model_from_run(run: &Run) -> Model {
    let bodies = run
        .bodies
        .iter()
        .map(|b| ModelBody {
            id: b.id,
            is_static: b.max_angle_rad <= STATIC_MAX_ANGLE_RAD
                && b.max_centroid_shift_m <= STATIC_MAX_TRANSLATION_M,
            features: b.features,
            pixels: Vec::new(),
        })
        .collect();
    let joints = run
        .pairs
        .iter()
        .filter_map(|track| {
            let pair = run.estimator.model().pair(track.parent, track.child)?;
            Some(model_joint(
                track.parent,
                track.child,
                pair,
                &run.timestamps,
                &track.per_frame,
            ))
        })
        .collect();
    Model {
        format: MODEL_FORMAT.to_owned(),
        frames: run.timestamps.len(),
        bodies,
        joints,
        timing: None,
    }
}

fn centroid(points: &[Vector3<f64>]) -> Vector3<f64> {
    points.iter().sum::<Vector3<f64>>() / points.len().max(1) as f64
}

fn groundtruth(scene: &PairScene, traj: &Trajectory) -> GroundTruth {
    let parent_moves = traj.frames.iter().any(|f| f.parent_pose != Se3::IDENTITY);
    let kind: JointType = ipercept_sim::harness::expected_kind(scene.kind).into();
    let frames = traj
        .frames
        .iter()
        .map(|f| {
            let mut cam_from_body = BTreeMap::new();
            if parent_moves {
                cam_from_body.insert(PARENT.to_string(), f.parent_pose.to_row_major());
            }
            cam_from_body.insert(CHILD.to_string(), f.child_pose.to_row_major());
            GtFrame {
                t: f.t,
                rgb: None,
                depth: None,
                mask: None,
                joint_values: vec![f.joint_value],
                cam_from_body,
            }
        })
        .collect();
    GroundTruth {
        format: GROUNDTRUTH_FORMAT.to_owned(),
        camera: None,
        bodies: vec![
            GtBody {
                id: PARENT,
                name: if parent_moves { "parent" } else { "static" }.to_owned(),
                centroid: Some(arr(&centroid(&scene.parent_points))),
            },
            GtBody {
                id: CHILD,
                name: "child".to_owned(),
                centroid: Some(arr(&scene.child_centroid())),
            },
        ],
        joints: vec![GtJoint {
            parent: PARENT,
            child: CHILD,
            kind,
            axis: kind.has_axis().then(|| arr(&scene.axis)),
            point: (kind == JointType::Revolute).then(|| arr(&scene.axis_point)),
        }],
        frames,
    }
}

pub(crate) fn fmt_vec(v: [f64; 3]) -> String {
    format!("[{:+.4}, {:+.4}, {:+.4}]", v[0], v[1], v[2])
}

/// A joint value with its unit: radians (and degrees) or metres.
pub(crate) fn fmt_value(kind: JointType, q: f64) -> String {
    match kind {
        JointType::Revolute => format!("{q:+.4} rad ({:+.2}°)", q.to_degrees()),
        _ => format!("{q:+.4} m"),
    }
}

fn summary(scene: &PairScene, run: &Run, model: &Model, gt: &GroundTruth) -> String {
    let metrics = evaluate(model, gt);
    let mut s = String::new();
    let secs = run.timestamps.last().copied().unwrap_or(0.0);
    let _ = writeln!(
        s,
        "{} scene, seed {}: {} frames over {secs:.2} s at {} Hz, noise {} mm",
        JointType::from(ipercept_sim::harness::expected_kind(scene.kind)),
        scene.seed,
        model.frames,
        scene.rate_hz,
        scene.noise_std_m * 1000.0,
    );
    for b in &model.bodies {
        let _ = writeln!(
            s,
            "body {}: {} features, {}",
            b.id,
            b.features,
            if b.is_static { "static" } else { "moving" }
        );
    }
    for j in &model.joints {
        write_joint(&mut s, j);
        if let Some(m) = metrics
            .joints
            .iter()
            .find(|m| m.parent == j.parent && m.child == j.child)
        {
            summarise_errors(&mut s, m, j, gt);
        }
    }
    if run.errors > 0 {
        let first = run
            .first_error
            .map_or(String::new(), |e| format!(" (first: {e})"));
        let _ = writeln!(
            s,
            "the estimator reported {} errors and carried on{first}",
            run.errors
        );
    }
    s
}

/// A model joint's type, probabilities, axis, point and value with their standard deviations.
pub(crate) fn write_joint(s: &mut String, j: &ModelJoint) {
    let p = &j.probabilities;
    let _ = writeln!(
        s,
        "joint {} -> {}: {}  (p revolute {:.3}, prismatic {:.3}, rigid {:.3}, disconnected {:.3})",
        j.parent, j.child, j.kind, p.revolute, p.prismatic, p.rigid, p.disconnected
    );
    if let Some(a) = j.axis {
        let std = j
            .axis_std_deg
            .map_or(String::new(), |d| format!("  ± {d:.3}°"));
        let _ = writeln!(s, "  axis   {}{std}", fmt_vec(a));
    }
    if let Some(pt) = j.point {
        let std = j
            .point_std_m
            .map_or(String::new(), |d| format!("  ± {:.2} mm", d * 1000.0));
        let _ = writeln!(s, "  point  {} m{std}", fmt_vec(pt));
    }
    if j.kind.has_axis() {
        let _ = writeln!(
            s,
            "  value  {}  ± {:.4}",
            fmt_value(j.kind, j.value),
            j.value_std
        );
    }
}

pub(crate) fn summarise_errors(s: &mut String, m: &JointMetrics, j: &ModelJoint, gt: &GroundTruth) {
    let truth = gt
        .joints
        .iter()
        .position(|t| t.parent == m.parent && t.child == m.child);
    let mut line = format!(
        "  truth  {}, type {}",
        m.true_type,
        if m.type_correct { "correct" } else { "WRONG" }
    );
    if let Some(e) = m.axis_error_deg {
        let _ = write!(line, ", axis error {e:.3}°");
    }
    if let Some(e) = m.point_error_m {
        let _ = write!(line, ", point error {:.2} mm", e * 1000.0);
    }
    let _ = writeln!(s, "{line}");
    let (Some(ti), true) = (truth, m.type_correct && m.true_type.has_axis()) else {
        return;
    };
    let t = &gt.joints[ti];
    let Some(q_true) = gt.frames.last().map(|f| f.joint_values[ti]) else {
        return;
    };
    let sign = match (j.axis, t.axis) {
        (Some(a), Some(b)) => axis_sign(a, b),
        _ => 1.0,
    };
    let mut line = format!(
        "  value error  final {}",
        fmt_value(m.true_type, sign * j.value - q_true)
    );
    if let Some(rms) = m.value_rms {
        let _ = write!(
            line,
            ", rms {} over {} frames after convergence",
            fmt_value(m.true_type, rms),
            m.value_frames
        );
    }
    let _ = writeln!(s, "{line}");
}

/// Runs the demo and writes `OUT/model.json` and `OUT/groundtruth.json`.
///
/// # Errors
/// The output directory or a file cannot be written.
pub fn run(scene: Scene, seed: u64, out: &Path, rrd: &crate::rrd::RrdArgs) -> anyhow::Result<()> {
    let name = format!("points-{scene:?}").to_lowercase();
    let scene = PairScene::random(scene.kind(), seed);
    let traj = scene.simulate();
    let model_path = out.join("model.json");
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow!("cannot write {}: {e}", model_path.display()))?;
    let mut rrd = crate::rrd::Rrd::open(rrd, out, &name, None)?;
    let run = track(&scene, &traj, &mut EventLog::create(out)?, &mut rrd)?;
    let model = model_from_run(&run);
    let gt = groundtruth(&scene, &traj);
    write_json_atomic(&model_path, &model)?;
    let urdf_path = out.join("model.urdf");
    crate::urdf::write_urdf(&urdf_path, &model, "points")?;
    let gt_path = out.join("groundtruth.json");
    write_json_atomic(&gt_path, &gt)?;
    print!("{}", summary(&scene, &run, &model, &gt));
    println!(
        "wrote {}, {} and {}",
        model_path.display(),
        urdf_path.display(),
        gt_path.display()
    );
    if let Some(rrd) = rrd.finish()? {
        println!("wrote {rrd}");
    }
    Ok(())
}
