//! `ipercept demo --interact [SCENE]`: the loop of paper 004 §V-C closed in simulation. The sim
//! arm takes the handle of the scene's first body with one and moves it as
//! [`kinematics_core::interact::Interaction`] decides from the online estimator's model, through
//! the arm front-end's safety envelope ([`ipercept_arm::Guarded`]); writes `interaction.json`
//! beside `model.json`, `model.urdf`, `groundtruth.json` and the Rerun recording.
//!
//! The scene's scripted motion is removed (the arm makes the motion). The first pull is
//! horizontal, toward the camera: away from the face the handle is on, as a robot that sees the
//! handle pulls (it opens both a drawer and a door at rest). `--slip-at SECS` lets go of the
//! handle at that time while the hand keeps moving: the controller must report the fault.

use std::path::Path;

use anyhow::{anyhow, bail, Context};
use ipercept_arm::SimArm;
use ipercept_sim::groundtruth::{frame_time, GroundTruth};
use ipercept_sim::scene::{Joint, Scene};
use kinematics_core::interact::{
    held_body, Input, InteractParams, Interaction, JointBelief, Phase, Policy, StopReason, Target,
};
use kinematics_core::joints::JointKind;
use nalgebra::Vector3;
use serde::Serialize;
use vision_core::camera::Pinhole;

use crate::events::{online_event, EventLog};
use crate::formats::write_json_atomic;
use crate::online::{klt_level, model_from, oracle_level, timing, Recorder, SceneOptions, Tracker};
use crate::robot::{Robot, SceneView};

/// The exploration policy of `--policy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyArg {
    /// The direction with the largest expected joint motion under the current model.
    Active,
    /// A random direction every centimetre of hand travel (the baseline).
    Random,
}

/// Half the side of the workspace box around the handle (m).
const WORKSPACE_HALF_M: f64 = 0.5;

/// Options of [`run`] beyond the scene's.
#[derive(Debug, Clone)]
pub struct InteractOptions {
    /// The exploration policy.
    pub policy: PolicyArg,
    /// Let go of the handle at this time (s): a slipping grasp.
    pub slip_at_secs: Option<f64>,
    /// Longest run (s of simulated time).
    pub max_secs: f64,
    /// The controller's parameters.
    pub params: InteractParams,
    /// The joint targets.
    pub target: Target,
}

/// `interaction.json`.
#[derive(Debug, Clone, Serialize)]
pub struct InteractionReport {
    /// The scene's name.
    pub scene: String,
    /// The scene's seed.
    pub seed: u64,
    /// `active` or `random`.
    pub policy: String,
    /// The true joint motion until exploration last ended (path length: rad or m; the whole
    /// run's when it never ended).
    pub explore_motion: f64,
    /// The hand's travel while exploring (m).
    pub explore_hand_travel_m: f64,
    /// Drives that went back to exploring because the model changed the joint type.
    pub reexplorations: usize,
    /// `uncertainty`, `limit` or `fault`.
    pub stopped_on: String,
    /// `slip` when the handle slipped.
    pub fault: Option<String>,
    /// The joint type the model selected (at the end).
    pub joint_type: Option<String>,
    /// Axis orientation standard deviation when exploration ended (deg).
    pub axis_std_deg: Option<f64>,
    /// Axis position standard deviation when exploration ended (m; revolute).
    pub point_std_m: Option<f64>,
    /// Angle between the estimated and the true axis when exploration ended (deg).
    pub axis_error_deg: Option<f64>,
    /// Distance of the estimated axis point from the true axis when exploration ended (m;
    /// revolute).
    pub point_error_m: Option<f64>,
    /// The target value of the selected type (rad or m).
    pub target: Option<f64>,
    /// The model's value at the end (rad or m).
    pub final_estimated: Option<f64>,
    /// The true value at the end (rad or m).
    pub final_true: f64,
    /// When exploration ended (s).
    pub explore_secs: Option<f64>,
    /// Frames processed.
    pub frames: usize,
}

/// Runs the interaction on `scene_arg`.
///
/// # Errors
/// An unknown scene or one without a handle, bad options, an arm or estimator failure, or an
/// output that cannot be written (what was computed is written first).
pub fn run(
    scene_arg: &str,
    opts: &SceneOptions,
    iopts: &InteractOptions,
    out: &Path,
) -> anyhow::Result<()> {
    let mut scene = crate::online::load_scene_with(scene_arg, opts)?;
    if !(iopts.max_secs.is_finite() && iopts.max_secs > 0.0) {
        bail!("--max-secs {}: must be positive", iopts.max_secs);
    }
    let body = scene
        .bodies
        .iter()
        .position(|b| {
            b.handle.is_some()
                && matches!(b.joint, Joint::Revolute { .. } | Joint::Prismatic { .. })
        })
        .ok_or_else(|| anyhow!("{scene_arg}: no body with a handle to interact with"))?;
    // The arm makes the motion: every joint rests at its value at t = 0.
    for b in &mut scene.bodies {
        if !b.keyframes.is_empty() {
            let rest = b.joint_value(0.0);
            b.keyframes = vec![[0.0, rest]];
        }
    }
    let handle = ipercept_sim::arm::SimArm::handle_position(&scene, body, 0.0)
        .map_err(|e| anyhow!("{scene_arg}: {e}"))?;
    let mut sim = SimArm::attach(scene, handle.into(), 0.0).map_err(|e| anyhow!("{e}"))?;
    sim.grasp(body).map_err(|e| anyhow!("{e}"))?;
    let scene = sim.scene().clone();
    let hand_body = sim.hand().hand_body();
    let world_from_cam = scene.world_from_cam();
    let cam_from_world = world_from_cam.inverse();
    // The workspace: half a metre around the handle.
    let mut robot = Robot::new(sim, opts.rate, WORKSPACE_HALF_M, None)?;

    std::fs::create_dir_all(out).map_err(|e| anyhow!("cannot write {}: {e}", out.display()))?;
    let c = scene.camera;
    let camera = Pinhole::new(c.fx, c.fy, c.cx, c.cy).map_err(|e| anyhow!("camera: {e}"))?;
    let hidden = u8::try_from(hand_body).ok();
    // Level 1's rendered view with the KLT tracker (the oracle level follows the scene itself),
    // and the arm's pixels in it.
    let (mut level, mut view) = match opts.tracker {
        Tracker::Klt => (
            klt_level(opts.features, opts.params, camera)?,
            Some((
                SceneView::new(&scene).with_context(|| scene_arg.to_owned())?,
                Vec::new(),
            )),
        ),
        Tracker::Oracle => (oracle_level(&scene, opts, hidden)?, None),
    };
    let mut rrd = crate::rrd::Rrd::open(
        &opts.rrd,
        out,
        &format!("{}-interact", scene.name),
        Some(camera),
    )?;
    let mut events = EventLog::create(out)?;
    let mut rec = Recorder::default();
    let (mut pipeline_ms, io_ms) = (Vec::new(), Vec::new());

    let pull = {
        let cam_pos = world_from_cam.translation;
        let mut d = cam_pos - handle;
        d.z = 0.0;
        d.try_normalize(1e-9).unwrap_or_else(|| -Vector3::y())
    };
    let grasped_at = cam_from_world * robot.hand()?;
    let policy = match iopts.policy {
        PolicyArg::Active => Policy::Active,
        PolicyArg::Random => Policy::Random { seed: scene.seed },
    };
    let mut ctl = Interaction::new(
        iopts.params,
        policy,
        iopts.target,
        cam_from_world.rotation * pull,
        grasped_at,
    );
    let true_value = |robot: &Robot, t: f64| robot.scene().bodies[body].joint_value(t);
    let frames = (iopts.max_secs * opts.rate).floor() as usize + 1;
    let mut explore_motion = None;
    let mut path = 0.0;
    let mut explored: Option<ExploreEnd> = None;
    let mut last_true = true_value(&robot, 0.0);
    let mut slipped = false;
    let mut k = 0;
    let mut last_belief: Option<(JointKind, JointBelief)> = None;
    let truth = gt_joint(&scene, body, opts.rate);
    while k < frames {
        let t = frame_time(k, opts.rate);
        let start = std::time::Instant::now();
        // Level 1 on the scene as the arm has moved it up to t.
        match &mut view {
            Some((view, arm_mask)) => {
                let frame = view
                    .render(robot.scene(), t)
                    .with_context(|| format!("frame {k}"))?;
                level.process_rendered(t, frame, hidden, arm_mask)?;
                rrd.sim_frame(k, t, frame, level.estimator(), level.observations());
            }
            None => {
                level
                    .follow_scene(robot.scene())
                    .map_err(|e| anyhow!("frame {k}: {e}"))?;
                level.process(t, (0, 0), |_| {}, &[], None)?;
                rrd.online_frame(k, t, level.estimator(), level.observations());
            }
        }
        pipeline_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let est = level.estimator();
        rec.record(t, est);
        events.write(&online_event(k, t, est))?;

        // The controller: the hand, the held body and its joint, in the camera frame.
        let hand = cam_from_world * robot.hand().with_context(|| format!("frame {k}"))?;
        let held = held_body(
            &grasped_at,
            &hand,
            est.bodies()
                .filter(|b| b.id > 0)
                .filter_map(|b| est.body_state(b.id).map(|s| (b.id, s.pose))),
        );
        let belief = held.and_then(|(id, _)| {
            let pair = est.model().pair(0, id)?;
            Some(JointBelief {
                probabilities: pair.probabilities(),
                prismatic: pair.estimate(JointKind::Prismatic),
                revolute: pair.estimate(JointKind::Revolute),
            })
        });
        let phase_before = ctl.phase();
        let v_cam = ctl.step(&Input {
            t_secs: t,
            hand,
            held_point: held.map(|(_, p)| p),
            belief: belief.as_ref(),
        });
        if let Some(b) = &belief {
            last_belief = Some((b.selected().0, b.clone()));
        }
        let now_true = true_value(&robot, t);
        path += (now_true - last_true).abs();
        last_true = now_true;
        // Exploration ends at the last switch to the drive (a drive that went back to exploring
        // counts as exploration).
        if matches!(phase_before, Phase::Explore) && matches!(ctl.phase(), Phase::Drive { .. }) {
            explore_motion = Some(path);
            explored = Some(ExploreEnd::new(t, belief.as_ref(), truth.as_ref()));
        }
        if let Phase::Done(_) = ctl.phase() {
            robot.stop().with_context(|| format!("frame {k}"))?;
            k += 1;
            break;
        }
        if iopts.slip_at_secs.is_some_and(|s| t >= s) && !slipped {
            robot.sim().release();
            slipped = true;
        }
        // The command, through the envelope, in the arm's base (the world) frame.
        robot
            .act(world_from_cam.rotation * v_cam)
            .with_context(|| format!("frame {k}"))?;
        k += 1;
    }
    let t_end = frame_time(k.saturating_sub(1), opts.rate);
    let final_true = true_value(&robot, t_end);
    let model = model_from(level.estimator(), &rec, timing(k, pipeline_ms, io_ms));
    write_json_atomic(&out.join("model.json"), &model)?;
    if !model.bodies.is_empty() {
        crate::urdf::write_urdf(&out.join("model.urdf"), &model, &scene.name)?;
    }
    let gt = GroundTruth::from_scene(robot.scene(), opts.rate, k.max(1));
    let mut gt_light = gt;
    for f in &mut gt_light.frames {
        f.rgb = None;
        f.depth = None;
        f.mask = None;
    }
    write_json_atomic(&out.join("groundtruth.json"), &gt_light)?;
    let stopped = match ctl.phase() {
        Phase::Done(r) => r,
        // The time budget ran out.
        _ => StopReason::Limit,
    };
    let selected = last_belief.as_ref().map(|(k, _)| *k);
    let final_estimated = last_belief.as_ref().and_then(|(kind, b)| match kind {
        JointKind::Prismatic => Some(b.prismatic.value),
        JointKind::Revolute => Some(b.revolute.value),
        _ => None,
    });
    let report = InteractionReport {
        scene: scene.name.clone(),
        seed: scene.seed,
        policy: match iopts.policy {
            PolicyArg::Active => "active",
            PolicyArg::Random => "random",
        }
        .to_owned(),
        explore_motion: explore_motion.unwrap_or(path),
        reexplorations: ctl.reexplorations(),
        explore_hand_travel_m: ctl.explore_travel_m(),
        stopped_on: stopped.name().to_owned(),
        fault: match stopped {
            StopReason::Fault(kinematics_core::interact::Fault::Slip) => Some("slip".to_owned()),
            StopReason::Fault(_) => Some("non-finite input".to_owned()),
            _ => None,
        },
        joint_type: selected.map(|k| k.name().to_owned()),
        axis_std_deg: explored.as_ref().and_then(|e| e.axis_std_deg),
        point_std_m: explored.as_ref().and_then(|e| e.point_std_m),
        axis_error_deg: explored.as_ref().and_then(|e| e.axis_error_deg),
        point_error_m: explored.as_ref().and_then(|e| e.point_error_m),
        target: selected.and_then(|k| match k {
            JointKind::Prismatic => Some(iopts.target.prismatic_m),
            JointKind::Revolute => Some(iopts.target.revolute_rad),
            _ => None,
        }),
        final_estimated,
        final_true,
        explore_secs: explored.as_ref().map(|e| e.t),
        frames: k,
    };
    let path = out.join("interaction.json");
    write_json_atomic(&path, &report)?;
    print!("{}", summary(&report));
    println!("wrote {}", path.display());
    if let Some(rrd) = rrd.finish()? {
        println!("wrote {rrd}");
    }
    Ok(())
}

/// The true joint of `body` (axis and point in the camera frame at t = 0).
fn gt_joint(scene: &Scene, body: usize, rate: f64) -> Option<ipercept_sim::groundtruth::GtJoint> {
    GroundTruth::from_scene(scene, rate, 1)
        .joints
        .into_iter()
        .find(|j| j.child == body)
}

/// The model when exploration ended, against the truth.
struct ExploreEnd {
    t: f64,
    axis_std_deg: Option<f64>,
    point_std_m: Option<f64>,
    axis_error_deg: Option<f64>,
    point_error_m: Option<f64>,
}

impl ExploreEnd {
    fn new(
        t: f64,
        belief: Option<&JointBelief>,
        truth: Option<&ipercept_sim::groundtruth::GtJoint>,
    ) -> Self {
        let e = belief.map(|b| match b.selected().0 {
            JointKind::Revolute => &b.revolute,
            _ => &b.prismatic,
        });
        let true_axis = truth.and_then(|j| j.axis).map(Vector3::from);
        let true_point = truth.and_then(|j| j.point).map(Vector3::from);
        let axis_error_deg = match (e.and_then(|e| e.axis), true_axis) {
            (Some(a), Some(b)) => Some(a.dot(&b).abs().min(1.0).acos().to_degrees()),
            _ => None,
        };
        let point_error_m = match (e.and_then(|e| e.point), true_axis, true_point) {
            (Some(p), Some(a), Some(q)) => {
                let d = p - q;
                Some((d - a * a.dot(&d)).norm())
            }
            _ => None,
        };
        Self {
            t,
            axis_std_deg: e.and_then(|e| e.axis_std_deg()),
            point_std_m: e.and_then(|e| e.point_std_m()),
            axis_error_deg,
            point_error_m,
        }
    }
}

fn summary(r: &InteractionReport) -> String {
    let unit = |v: f64| match r.joint_type.as_deref() {
        Some("revolute") => format!("{:.2}°", v.to_degrees()),
        _ => format!("{:.1} mm", v * 1e3),
    };
    let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".to_owned(), f);
    format!(
        "{} ({} policy, seed {}): stopped on {}{}; joint {}\n  explored {} of joint motion ({:.1} cm of hand travel) in {} s: axis std {}, point std {}, axis error {}, point error {}\n  target {}, model {}, true {}\n",
        r.scene,
        r.policy,
        r.seed,
        r.stopped_on,
        r.fault.as_ref().map_or(String::new(), |f| format!(" ({f})")),
        r.joint_type.as_deref().unwrap_or("none found"),
        unit(r.explore_motion),
        r.explore_hand_travel_m * 100.0,
        opt(r.explore_secs, &|v| format!("{v:.2}")),
        opt(r.axis_std_deg, &|v| format!("{v:.2}°")),
        opt(r.point_std_m, &|v| format!("{:.1} mm", v * 1e3)),
        opt(r.axis_error_deg, &|v| format!("{v:.2}°")),
        opt(r.point_error_m, &|v| format!("{:.1} mm", v * 1e3)),
        opt(r.target, &|v| unit(v)),
        opt(r.final_estimated, &|v| unit(v)),
        unit(r.final_true),
    )
}
