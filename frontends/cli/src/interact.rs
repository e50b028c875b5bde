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
use ipercept_arm::{Arm, CartesianVelocity, Command, EnvelopeLimits, SimArm};
use ipercept_sim::groundtruth::{frame_time, GroundTruth};
use ipercept_sim::scene::{Joint, Scene};
use kinematics_core::interact::{
    held_body, Input, InteractParams, Interaction, JointBelief, Phase, Policy, StopReason, Target,
};
use kinematics_core::joints::JointKind;
use kinematics_core::se3::Se3;
use nalgebra::Vector3;
use serde::Serialize;
use vision_core::camera::Pinhole;
use vision_core::online::OnlineEstimator;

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
    /// run's when it never ended). On hardware, where the truth is not known, the estimated
    /// joint value's.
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
    /// The true value at the end (rad or m; `None` on hardware, where it is not known).
    pub final_true: Option<f64>,
    /// When exploration ended (s).
    pub explore_secs: Option<f64>,
    /// Frames processed.
    pub frames: usize,
}

/// The controller side of the loop, for any arm: each frame it reads the hand from
/// [`Arm::state`], finds the held body and its joint belief in the estimator's model, steps
/// [`Interaction`] and sends the velocity it asks for (a stop once it is done) through
/// [`Arm::send`]. The sim run (below) drives `ipercept_arm::SimArm` with it and `live
/// --ur` a Universal Robots arm ([`ipercept_arm::UrArm`], behind its own envelope).
/// Everything the controller sees is in the camera frame; `base_from_cam` (the camera in the
/// arm's base frame: the sim's world, or a hand-eye calibration) turns its velocity into the
/// arm's command.
pub(crate) struct InteractLoop {
    ctl: Interaction,
    base_from_cam: Se3,
    cam_from_base: Se3,
    /// Where the hand took hold of the handle (camera frame).
    grasped_at: Vector3<f64>,
}

/// What one frame of [`InteractLoop::step`] did.
pub(crate) struct Stepped {
    /// The phase before the step.
    pub before: Phase,
    /// The belief about the held body's joint, when the held body is found.
    pub belief: Option<JointBelief>,
}

impl InteractLoop {
    /// The loop for an arm that holds the handle now; the first pull is horizontal in the base
    /// frame (its z up), toward the camera.
    ///
    /// # Errors
    /// When the arm reports no state.
    pub(crate) fn new<A: Arm>(
        arm: &mut A,
        base_from_cam: Se3,
        params: InteractParams,
        policy: Policy,
        target: Target,
    ) -> anyhow::Result<Self>
    where
        A::Error: Send + Sync + 'static,
    {
        let hand = arm.state().context("arm state")?.base_from_tool.translation;
        let pull = {
            let mut d = base_from_cam.translation - hand;
            d.z = 0.0;
            d.try_normalize(1e-9).unwrap_or_else(|| -Vector3::y())
        };
        let cam_from_base = base_from_cam.inverse();
        let grasped_at = cam_from_base * hand;
        Ok(Self {
            ctl: Interaction::new(
                params,
                policy,
                target,
                cam_from_base.rotation * pull,
                grasped_at,
            ),
            base_from_cam,
            cam_from_base,
            grasped_at,
        })
    }

    /// The controller.
    pub(crate) fn controller(&self) -> &Interaction {
        &self.ctl
    }

    /// One frame at `t` (s) with the estimator's state after it.
    ///
    /// # Errors
    /// When the arm reports no state or refuses the command.
    pub(crate) fn step<A: Arm>(
        &mut self,
        arm: &mut A,
        est: &OnlineEstimator,
        t: f64,
    ) -> anyhow::Result<Stepped>
    where
        A::Error: Send + Sync + 'static,
    {
        let hand_base = arm.state().context("arm state")?.base_from_tool.translation;
        let hand = self.cam_from_base * hand_base;
        let held = held_body(
            &self.grasped_at,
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
        let before = self.ctl.phase();
        let v_cam = self.ctl.step(&Input {
            t_secs: t,
            hand,
            held_point: held.map(|(_, p)| p),
            belief: belief.as_ref(),
        });
        let command = if matches!(self.ctl.phase(), Phase::Done(_)) {
            Command::Stop
        } else {
            Command::Velocity(CartesianVelocity::linear(
                self.base_from_cam.rotation * v_cam,
            ))
        };
        arm.send(&command).context("arm")?;
        Ok(Stepped { before, belief })
    }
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

    let policy = match iopts.policy {
        PolicyArg::Active => Policy::Active,
        PolicyArg::Random => Policy::Random { seed: scene.seed },
    };
    let mut control = InteractLoop::new(
        robot.arm(),
        world_from_cam,
        iopts.params,
        policy,
        iopts.target,
    )?;
    let true_value = |robot: &Robot, t: f64| Some(robot.scene().bodies[body].joint_value(t));
    let frames = (iopts.max_secs * opts.rate).floor() as usize + 1;
    let mut progress = Progress::new(true_value(&robot, 0.0));
    let mut slipped = false;
    let mut k = 0;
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

        // The controller, through the envelope, in the arm's base (the world) frame.
        let stepped = control
            .step(robot.arm(), est, t)
            .with_context(|| format!("frame {k}"))?;
        let ctl = control.controller();
        progress.update(&stepped, ctl, t, true_value(&robot, t), truth.as_ref());
        if let Phase::Done(_) = ctl.phase() {
            // The step sent the stop.
            k += 1;
            break;
        }
        if iopts.slip_at_secs.is_some_and(|s| t >= s) && !slipped {
            robot.sim().release();
            slipped = true;
        }
        robot.advance().with_context(|| format!("frame {k}"))?;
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
    let report = InteractionReport::new(
        (&scene.name, scene.seed),
        iopts,
        control.controller(),
        &progress,
        final_true,
        k,
    );
    let path = out.join("interaction.json");
    write_json_atomic(&path, &report)?;
    print!("{}", summary(&report));
    println!("wrote {}", path.display());
    if let Some(rrd) = rrd.finish()? {
        println!("wrote {rrd}");
    }
    Ok(())
}

impl InteractionReport {
    /// The report of a run named `scene` (with its seed) that ended with `ctl` after
    /// `progress`; `final_true` is the true joint value at the end, when known.
    fn new(
        (scene, seed): (&str, u64),
        iopts: &InteractOptions,
        ctl: &Interaction,
        progress: &Progress,
        final_true: Option<f64>,
        frames: usize,
    ) -> Self {
        let belief = progress.last_belief.as_ref();
        let explored = progress.explored.as_ref();
        let explore_motion = progress.explore_motion.unwrap_or(progress.path);
        let stopped = match ctl.phase() {
            Phase::Done(r) => r,
            // The time budget ran out.
            _ => StopReason::Limit,
        };
        let selected = belief.map(|(k, _)| *k);
        let final_estimated = belief.and_then(|(kind, b)| joint_value(*kind, b));
        Self {
            scene: scene.to_owned(),
            seed,
            policy: match iopts.policy {
                PolicyArg::Active => "active",
                PolicyArg::Random => "random",
            }
            .to_owned(),
            explore_motion,
            reexplorations: ctl.reexplorations(),
            explore_hand_travel_m: ctl.explore_travel_m(),
            stopped_on: stopped.name().to_owned(),
            fault: match stopped {
                StopReason::Fault(kinematics_core::interact::Fault::Slip) => {
                    Some("slip".to_owned())
                }
                StopReason::Fault(_) => Some("non-finite input".to_owned()),
                _ => None,
            },
            joint_type: selected.map(|k| k.name().to_owned()),
            axis_std_deg: explored.and_then(|e| e.axis_std_deg),
            point_std_m: explored.and_then(|e| e.point_std_m),
            axis_error_deg: explored.and_then(|e| e.axis_error_deg),
            point_error_m: explored.and_then(|e| e.point_error_m),
            target: selected.and_then(|k| match k {
                JointKind::Prismatic => Some(iopts.target.prismatic_m),
                JointKind::Revolute => Some(iopts.target.revolute_rad),
                _ => None,
            }),
            final_estimated,
            final_true,
            explore_secs: explored.map(|e| e.t),
            frames,
        }
    }
}

/// What a run has seen so far, for its report: the last belief, the model when exploration
/// ended, and the joint motion until then (the true value's path in simulation, the estimated
/// one's on hardware).
struct Progress {
    last_belief: Option<(JointKind, JointBelief)>,
    explored: Option<ExploreEnd>,
    explore_motion: Option<f64>,
    path: f64,
    last_value: Option<f64>,
}

impl Progress {
    fn new(value: Option<f64>) -> Self {
        Self {
            last_belief: None,
            explored: None,
            explore_motion: None,
            path: 0.0,
            last_value: value,
        }
    }

    /// After a frame at `t` whose step was `stepped`, with the joint `value` then (`None`: not
    /// known yet) and the `truth` the model is compared with.
    fn update(
        &mut self,
        stepped: &Stepped,
        ctl: &Interaction,
        t: f64,
        value: Option<f64>,
        truth: Option<&ipercept_sim::groundtruth::GtJoint>,
    ) {
        if let Some(b) = &stepped.belief {
            self.last_belief = Some((b.selected().0, b.clone()));
        }
        if let (Some(now), Some(last)) = (value, self.last_value) {
            self.path += (now - last).abs();
        }
        if value.is_some() {
            self.last_value = value;
        }
        // Exploration ends at the last switch to the drive (a drive that went back to exploring
        // counts as exploration).
        if matches!(stepped.before, Phase::Explore) && matches!(ctl.phase(), Phase::Drive { .. }) {
            self.explore_motion = Some(self.path);
            self.explored = Some(ExploreEnd::new(t, stepped.belief.as_ref(), truth));
        }
    }

    /// The estimated value of the selected joint type (on hardware, the only one known).
    #[cfg_attr(not(any(feature = "openni2", feature = "realsense")), allow(dead_code))]
    fn estimated_value(belief: Option<&JointBelief>) -> Option<f64> {
        let b = belief?;
        joint_value(b.selected().0, b)
    }
}

/// The estimated value of `b`'s `kind` hypothesis (rad or m; none for the others).
fn joint_value(kind: JointKind, b: &JointBelief) -> Option<f64> {
    match kind {
        JointKind::Prismatic => Some(b.prismatic.value),
        JointKind::Revolute => Some(b.revolute.value),
        _ => None,
    }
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
        opt(r.final_true, &|v| unit(v)),
    )
}

/// `live --ur HOST`: the loop of [`run`] on hardware, a Universal Robots arm whose gripper holds
/// the handle of the part to explore, seen by a live RGB-D sensor.
#[derive(Debug, Clone)]
pub struct UrInteract {
    /// The robot's host name or address.
    pub host: String,
    /// Its RTDE and URScript ports (UR: 30004 and 30002).
    pub ports: (u16, u16),
    /// The camera's pose in the arm's base frame (a hand-eye calibration).
    pub base_from_cam: Se3,
    /// The workspace box of the arm's safety envelope (m, base frame): lower and upper corner.
    pub workspace: ([f64; 3], [f64; 3]),
    /// The controller's options (`slip_at_secs` is not used; `max_secs` bounds the run, in the
    /// sensor's time).
    pub opts: InteractOptions,
}

/// Parses `X,Y,Z,QX,QY,QZ,QW` (m; a unit quaternion, normalised here).
///
/// # Errors
/// Not seven finite numbers, or a zero quaternion.
pub fn parse_pose(text: &str) -> anyhow::Result<Se3> {
    let v = parse_numbers::<7>(text)?;
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    let q = nalgebra::UnitQuaternion::try_new(q, 1e-9)
        .ok_or_else(|| anyhow!("the quaternion QX,QY,QZ,QW is zero"))?;
    Ok(Se3::new(
        q.to_rotation_matrix(),
        Vector3::new(v[0], v[1], v[2]),
    ))
}

/// Parses `MINX,MINY,MINZ,MAXX,MAXY,MAXZ` (m).
///
/// # Errors
/// Not six finite numbers, or a box the envelope refuses (a corner not below the other).
pub fn parse_workspace(text: &str) -> anyhow::Result<([f64; 3], [f64; 3])> {
    let v = parse_numbers::<6>(text)?;
    let (lo, hi) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    EnvelopeLimits::with_box(lo, hi)
        .validate()
        .map_err(|e| anyhow!("{e}"))?;
    Ok((lo, hi))
}

/// Parses `RTDE,SCRIPT` (two TCP ports).
///
/// # Errors
/// Not two port numbers (1–65535).
pub fn parse_ports(text: &str) -> anyhow::Result<(u16, u16)> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let port = |p: &str| {
        p.parse::<u16>()
            .ok()
            .filter(|&p| p > 0)
            .ok_or_else(|| anyhow!("{p:?} is not a port (1-65535)"))
    };
    match parts[..] {
        [a, b] => Ok((port(a)?, port(b)?)),
        _ => bail!("expected two comma-separated ports, got {}", parts.len()),
    }
}

fn parse_numbers<const N: usize>(text: &str) -> anyhow::Result<[f64; N]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        bail!("expected {N} comma-separated numbers, got {}", parts.len());
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| anyhow!("{p:?} is not a finite number"))?;
    }
    Ok(out)
}

/// The online pipeline on `source` with the arm at `ur.host` driven by [`InteractLoop`] every
/// frame, through the driver's safety envelope; writes `interaction.json` (no truth: `final_true`
/// is null, `explore_motion` the estimated joint value's path) beside what
/// [`crate::online::run_source`] writes. The arm is stopped at the end, whatever ended the run.
///
/// # Errors
/// The arm cannot be connected or refuses, a frame is bad, or an output cannot be written.
#[cfg_attr(not(any(feature = "openni2", feature = "realsense")), allow(dead_code))]
pub(crate) fn run_on_ur<S: vision_core::source::FrameSource>(
    source: &mut S,
    run: &crate::online::SourceRun<'_>,
    ropts: &crate::online::RunOptions,
    ur: &UrInteract,
    out: &Path,
) -> anyhow::Result<()> {
    let mut config = ipercept_arm::UrConfig::new(ur.host.clone());
    (config.rtde_port, config.script_port) = ur.ports;
    let limits = EnvelopeLimits {
        // A speedl holds until the driver's watchdog: the box must hold that long.
        horizon_secs: config.watchdog_timeout.as_secs_f64(),
        ..EnvelopeLimits::with_box(ur.workspace.0, ur.workspace.1)
    };
    let mut arm = ipercept_arm::UrArm::connect(config, limits)
        .with_context(|| format!("UR arm at {}", ur.host))?;
    let policy = match ur.opts.policy {
        PolicyArg::Active => Policy::Active,
        PolicyArg::Random => Policy::Random { seed: 0 },
    };
    let mut control = InteractLoop::new(
        &mut arm,
        ur.base_from_cam,
        ur.opts.params,
        policy,
        ur.opts.target,
    )?;
    let mut progress = Progress::new(None);
    let (mut t0, mut frames) = (None, 0);
    let result = crate::online::run_source_with(source, run, ropts, out, &mut |_, t, est| {
        let start = *t0.get_or_insert(t);
        let stepped = control.step(&mut arm, est, t)?;
        frames += 1;
        let value = Progress::estimated_value(stepped.belief.as_ref());
        progress.update(&stepped, control.controller(), t, value, None);
        Ok(!matches!(control.controller().phase(), Phase::Done(_)) && t - start < ur.opts.max_secs)
    });
    // Whatever ended the run, the arm stops.
    let stopped = arm.stop().context("UR arm: stop");
    let report = InteractionReport::new(
        (run.name, 0),
        &ur.opts,
        control.controller(),
        &progress,
        None,
        frames,
    );
    let path = out.join("interaction.json");
    write_json_atomic(&path, &report)?;
    print!("{}", summary(&report));
    println!("wrote {}", path.display());
    result?;
    stopped
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_boxes_and_ports_parse_or_name_what_is_wrong() {
        let p = parse_pose("0.1, -0.8, 0.6, 0, 0, 0.7071068, 0.7071068").unwrap();
        assert!((p.translation - Vector3::new(0.1, -0.8, 0.6)).norm() < 1e-12);
        // A quarter turn about z, normalised from the rounded quaternion.
        let x = p.rotation * Vector3::x();
        assert!((x - Vector3::y()).norm() < 1e-6, "{x}");
        assert!((p.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        let e = parse_pose("1,2,3").unwrap_err().to_string();
        assert!(e.contains("expected 7"), "{e}");
        let e = parse_pose("1,2,3,0,0,0,0").unwrap_err().to_string();
        assert!(e.contains("quaternion"), "{e}");
        let e = parse_pose("1,2,NaN,0,0,0,1").unwrap_err().to_string();
        assert!(e.contains("\"NaN\""), "{e}");

        assert_eq!(
            parse_workspace("-0.5,-0.5,0,0.5,0.5,0.8").unwrap(),
            ([-0.5, -0.5, 0.0], [0.5, 0.5, 0.8])
        );
        let e = parse_workspace("0.5,-0.5,0,-0.5,0.5,0.8")
            .unwrap_err()
            .to_string();
        assert!(!e.is_empty());
        assert!(parse_workspace("1,2,3,4,5").is_err());

        assert_eq!(parse_ports("30004,30002").unwrap(), (30004, 30002));
        assert!(parse_ports("30004").is_err());
        assert!(parse_ports("0,30002").is_err());
        assert!(parse_ports("30004,70000").is_err());
    }
}
