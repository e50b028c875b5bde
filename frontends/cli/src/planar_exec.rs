//! `ipercept planar --execute`: the push plan carried out by the simulated arm in closed loop,
//! and verified against the ground truth (paper 003's use of the model: "bring the two links
//! to 90°").
//!
//! After the interaction the model was made from, for each joint in turn: the arm (a finger,
//! [`Hand::Finger`]) grasps the handle of one of the joint's two links (the body under that link's features in the first
//! frame; the sim grasps bodies by their handles) and turns it about the joint. Each frame the
//! scene is rendered with the arm's motion, the model's features are tracked on
//! ([`vision_core::planar_tracks::PlanarTracker`]), the joint's angle is measured from where the
//! two links' features are now ([`kinematics_core::planar::PlanarJoint::measure_now`]) and the
//! turn rate is set from the error to the goal ([`kinematics_core::planar::turn_rate_deg_s`]).
//! The rate becomes a hand velocity about the joint: the joint's pixel is cast onto the table
//! plane at the hand's height (the calibrated camera and the table normal, world z, as a robot
//! knows them). The loop stops when the model says the target is reached, when the links'
//! features are lost, at the joint's limit, or after [`MAX_SECONDS`].
//!
//! The true final angle uses the same definition as the model's: the angle at the true joint
//! between the two links' tip features, where the tips are the true surface points under the
//! tip features in the first frame, carried by the true body motion and projected.

use anyhow::{anyhow, bail};
use kinematics_core::planar::{turn_goal_deg, turn_rate_deg_s, PlanarModel, TurnParams};
use kinematics_core::se3::Se3;
use nalgebra::Vector3;
use serde::Serialize;
use vision_core::planar_tracks::{PlanarTracker, PlanarTracks};

use ipercept_sim::arm::{Hand, SimArm};
use ipercept_sim::groundtruth::frame_time;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::{Joint, Scene};

use crate::robot::{Robot, SceneView};

/// Longest execution of one joint's push (s).
pub const MAX_SECONDS: f64 = 12.0;
/// Fewest tracked features per link for a measurement.
const MIN_LINK_FEATURES: usize = 4;
/// Consecutive in-tolerance measurements that end a push.
const SETTLE_FRAMES: usize = 3;
/// Half the side of the arm's workspace box around the handle (m).
const WORKSPACE_HALF_M: f64 = 0.5;

/// What one joint's push did.
#[derive(Debug, Clone, Serialize)]
pub struct Execution {
    /// Joint index in the model.
    pub joint: usize,
    /// The model link the arm turned (`None`: not pushed).
    pub link: Option<usize>,
    /// The scene body it grasped.
    pub body: Option<usize>,
    /// Unsigned target angle (deg).
    pub target_deg: f64,
    /// The angle the model measured when the push ended (deg, unsigned; `None`: never
    /// measured).
    pub final_angle_deg: Option<f64>,
    /// The true angle then (deg, unsigned).
    pub true_final_angle_deg: Option<f64>,
    /// Frames rendered during the push.
    pub frames: usize,
    /// Length of the push (s).
    pub seconds: f64,
    /// `target`, `limit` (the joint or the arm stopped the motion), `lost` (too few features),
    /// `timeout`, `no handle` (neither link's body can be grasped: not pushed).
    pub stopped_on: &'static str,
}

/// The majority body (true mask) under `pixels` in `mask` (row-major, `width` wide).
fn body_under(mask: &[u8], width: usize, pixels: impl Iterator<Item = [f64; 2]>) -> Option<usize> {
    let mut votes = [0usize; 256];
    for p in pixels {
        let (u, v) = (p[0].round(), p[1].round());
        if u >= 0.0 && v >= 0.0 {
            if let Some(&b) = mask.get(v as usize * width + u as usize) {
                votes[usize::from(b)] += 1;
            }
        }
    }
    let (b, n) = votes
        .iter()
        .enumerate()
        .take(255)
        .skip(1)
        .max_by_key(|(_, n)| **n)?;
    (*n > 0).then_some(b)
}

/// The point of the horizontal plane `z = height` (world) seen at pixel `p`.
pub(crate) fn on_plane(scene: &Scene, p: [f64; 2], height: f64) -> Option<Vector3<f64>> {
    let c = scene.camera;
    let world_from_cam = scene.world_from_cam();
    let d = world_from_cam.transform_vector(&c.back_project(p[0], p[1], 1.0));
    let o = world_from_cam.translation;
    let s = (height - o.z) / d.z;
    (s.is_finite() && s > 0.0).then(|| o + d * s)
}

/// The pixel a world point projects to (`None` behind the camera).
pub(crate) fn project(scene: &Scene, world: &Vector3<f64>) -> Option<[f64; 2]> {
    scene
        .camera
        .project(&(scene.world_from_cam().inverse() * *world))
}

fn signed_angle(j: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (va, vb) = ([a[0] - j[0], a[1] - j[1]], [b[0] - j[0], b[1] - j[1]]);
    (va[0] * vb[1] - va[1] * vb[0])
        .atan2(va[0] * vb[0] + va[1] * vb[1])
        .to_degrees()
}

/// The true tips of joint `k`: the body and body-frame point under each tip feature's first
/// position (noise-free rays at the first frame).
fn true_tips(
    original: &mut Renderer,
    model: &PlanarModel,
    tracks: &PlanarTracks,
    k: usize,
) -> anyhow::Result<[(usize, Vector3<f64>); 2]> {
    let j = &model.joints[k];
    let scene = original.scene().clone();
    let mut poses = Vec::new();
    scene.world_from_bodies_into(0.0, &mut poses);
    let mut out = [(0, Vector3::zeros()); 2];
    for (side, &tip) in j.tips.iter().enumerate() {
        let p = tracks.positions[tip * tracks.frames];
        let hit = original
            .cast_ray(0.0, p[0], p[1])
            .ok_or_else(|| anyhow!("joint {k}: no surface under tip feature {tip}"))?;
        let body = usize::from(hit.body);
        let cam = scene
            .camera
            .back_project(p[0], p[1], f64::from(hit.depth_m));
        let world = scene.world_from_cam() * cam;
        let pose = poses
            .get(body)
            .ok_or_else(|| anyhow!("joint {k}: tip on unknown body {body}"))?;
        out[side] = (body, pose.inverse() * world);
    }
    Ok(out)
}

/// The true angle at `t` as the model defines it (see the module docs).
fn true_angle_deg(
    scene: &Scene,
    grasped: usize,
    tips: &[(usize, Vector3<f64>); 2],
    t: f64,
) -> Option<f64> {
    let mut poses = Vec::new();
    scene.world_from_bodies_into(t, &mut poses);
    let body = scene.bodies.get(grasped)?;
    let Joint::Revolute { axis, point } = body.joint else {
        return None;
    };
    let world_from_parent = body.parent.map_or(Se3::IDENTITY, |p| poses[p]);
    let a = world_from_parent
        .transform_vector(&Vector3::from(axis))
        .try_normalize(1e-12)?;
    let c = world_from_parent * Vector3::from(point);
    let ta = *poses.get(tips[0].0)? * tips[0].1;
    let tb = *poses.get(tips[1].0)? * tips[1].1;
    // The axis point at the tool's height (level with tip a).
    let jw = c + a * a.dot(&(ta - c));
    let (j, pa, pb) = (
        project(scene, &jw)?,
        project(scene, &ta)?,
        project(scene, &tb)?,
    );
    Some(signed_angle(j, pa, pb).abs())
}

/// Carries out the push plan of every joint of `model` on `scene` (the scene the model was
/// made from, `frames` frames at `rate`), tracking on with `tracker`.
///
/// # Errors
/// A joint whose links' bodies cannot be grasped, an arm or scene error, or a frame that cannot
/// be tracked.
pub fn execute(
    scene: &Scene,
    rate: f64,
    frames: usize,
    tracker: &mut PlanarTracker,
    model: &PlanarModel,
    tracks: &PlanarTracks,
    target_deg: f64,
) -> anyhow::Result<Vec<Execution>> {
    if model.joints.is_empty() {
        bail!("--execute: the model has no joint to turn");
    }
    let turn = TurnParams::default();
    let debug = std::env::var_os("IPERCEPT_DEBUG").is_some();
    let mut original =
        Renderer::new(scene.clone()).map_err(|e| anyhow!("{}: invalid scene: {e}", scene.name))?;
    let mask0 = original.render(0.0).mask;
    let width = scene.camera.width as usize;
    let first: Vec<[f64; 2]> = (0..tracks.ids.len())
        .map(|i| tracks.positions[i * tracks.frames])
        .collect();
    let mut t = frame_time(frames.saturating_sub(1), rate);
    let mut k_frame = frames;
    let mut acting = scene.clone();
    let mut out = Vec::new();
    for (k, joint) in model.joints.iter().enumerate() {
        let tips = true_tips(&mut original, model, tracks, k)?;
        // The body of each link; the arm turns the one on a revolute joint with a handle.
        let bodies = joint.links.map(|l| {
            body_under(
                &mask0,
                width,
                model.links[l].features.iter().map(|&f| first[f]),
            )
        });
        let graspable = |b: Option<usize>| {
            b.filter(|&b| {
                acting.bodies.get(b).is_some_and(|body| {
                    body.handle.is_some() && matches!(body.joint, Joint::Revolute { .. })
                })
            })
        };
        let (side, body) = match (graspable(bodies[1]), graspable(bodies[0])) {
            (Some(b), _) => (1, b),
            (None, Some(b)) => (0, b),
            _ => {
                // E.g. two links on one body (a joint the model should not have): nothing to
                // push here; the other joints still are.
                eprintln!(
                    "warning: joint {k}: neither link's body ({bodies:?}) has a handle on a \
                     revolute joint; not pushed"
                );
                out.push(Execution {
                    joint: k,
                    link: None,
                    body: None,
                    target_deg,
                    final_angle_deg: None,
                    true_final_angle_deg: None,
                    frames: 0,
                    seconds: 0.0,
                    stopped_on: "no handle",
                });
                continue;
            }
        };
        // Turning the first link by +x turns the angle from it to the second by -x.
        let turn_sign = if side == 1 { 1.0 } else { -1.0 };
        let handle = SimArm::handle_position(&acting, body, t).map_err(|e| anyhow!("{e}"))?;
        let mut sim = ipercept_arm::SimArm::attach_hand(acting, handle.into(), t, Hand::Finger)
            .map_err(|e| anyhow!("{e}"))?;
        sim.grasp(body).map_err(|e| anyhow!("{e}"))?;
        let mut robot = Robot::new(sim, rate, WORKSPACE_HALF_M, None)?;
        let mut view = SceneView::new(robot.scene())?;
        let start = t;
        let mut now = tracker.positions_now(&tracks.ids);
        let mut settled = 0;
        let mut measured = None;
        let mut pushed = 0;
        let stopped_on = loop {
            if debug {
                let alive = joint.links.map(|l| {
                    model.links[l]
                        .features
                        .iter()
                        .filter(|&&f| now[f].is_some())
                        .count()
                });
                eprintln!("t {t:.3}: alive per link {alive:?}");
            }
            let Some((j_px, angle)) =
                joint.measure_now(&model.links, &first, &now, MIN_LINK_FEATURES)
            else {
                break "lost";
            };
            measured = Some(angle);
            let goal = turn_goal_deg(
                joint.signed_angles_deg.last().copied().unwrap_or(angle),
                target_deg,
            );
            let Some(rate_deg) = turn_rate_deg_s(angle, goal, &turn) else {
                settled += 1;
                if settled >= SETTLE_FRAMES {
                    break "target";
                }
                // Hold still while the measurement settles.
                robot.hold()?;
                (t, k_frame) = (robot.time(), k_frame + 1);
                let frame = view.render(robot.scene(), t)?;
                tracker
                    .push_frame(frame.rgb_view())
                    .map_err(|e| anyhow!("frame {k_frame}: {e}"))?;
                now = tracker.positions_now(&tracks.ids);
                continue;
            };
            settled = 0;
            if t - start > MAX_SECONDS {
                break "timeout";
            }
            let h = robot.hand()?;
            let c = on_plane(robot.scene(), j_px, h.z)
                .ok_or_else(|| anyhow!("joint {k}: its pixel does not meet the table plane"))?;
            let r = Vector3::new(h.x - c.x, h.y - c.y, 0.0);
            // Which way a turn about world +z turns the image, seen at the joint.
            let probe = c + nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.05) * r;
            let image_sign = match (
                project(robot.scene(), &c),
                project(robot.scene(), &h),
                project(robot.scene(), &probe),
            ) {
                (Some(cj), Some(p0), Some(p1)) => signed_angle(cj, p0, p1).signum(),
                _ => bail!("joint {k}: the hand is out of view"),
            };
            let omega = turn_sign * image_sign * rate_deg.to_radians();
            let velocity = Vector3::z() * omega;
            let velocity = velocity.cross(&r);
            let step = robot.act(velocity)?;
            (t, k_frame) = (robot.time(), k_frame + 1);
            pushed += 1;
            let frame = view.render(robot.scene(), t)?;
            tracker
                .push_frame(frame.rgb_view())
                .map_err(|e| anyhow!("frame {k_frame}: {e}"))?;
            now = tracker.positions_now(&tracks.ids);
            if step.limited && pushed > 1 {
                break "limit";
            }
        };
        robot.sim().release();
        // The finger stays where it let go.
        acting = robot.into_scene();
        let final_angle_deg = measured.map(f64::abs);
        let true_final_angle_deg = true_angle_deg(&acting, body, &tips, t);
        out.push(Execution {
            joint: k,
            link: Some(joint.links[side]),
            body: Some(body),
            target_deg,
            final_angle_deg,
            true_final_angle_deg,
            frames: k_frame - frames,
            seconds: t - start,
            stopped_on,
        });
    }
    Ok(out)
}
