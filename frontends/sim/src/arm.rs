//! A simulated arm: a hand that moves through the scene, grasps a body at its handle and drives
//! it kinematically along what the body's joint allows.
//!
//! The arm writes what it does into the scene as keyframes, one per step at the step's time: the
//! hand is a body on a free joint, the driven body's joint value is keyframed. Rendering and
//! [`crate::groundtruth::GroundTruth`] at the step times are therefore exact, and a recording of
//! an interaction is an ordinary scene (saved as TOML, rendered again bit for bit). Between step
//! times the keyframes are interpolated as any others.
//!
//! A grasped body follows the hand as far as its joint allows: a prismatic joint takes the
//! component of the hand's displacement along its axis, a revolute joint the rotation about its
//! axis that brings the handle closest to the hand's target, a free joint the whole translation;
//! a fixed joint does not move. Joint limits ([`crate::scene::Body::limits`]) stop the motion and
//! the step reports it. The hand stays rigidly on the handle while it holds it.

use nalgebra::Vector3;

use kinematics_core::se3::Se3;

use crate::scene::{free_keyframe, Body, Joint, Pose, Primitive, Scene, Shape, Texture};

/// Largest distance (m) between the hand and a handle for [`SimArm::grasp`] to succeed.
pub const GRASP_TOL_M: f64 = 0.01;

/// Name of the hand's body in the scene ([`SimArm::attach`]): frontends that know the arm (its
/// model, as a robot knows its own) find its pixels in the mask by this name.
pub const HAND_NAME: &str = "hand";

/// Default top speed of the hand (m/s).
pub const DEFAULT_MAX_SPEED: f64 = 0.5;

/// Errors of arm commands.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// The body index does not exist, is the scenery or is the hand itself.
    #[error("body {0}: not a body the arm can grasp")]
    NoSuchBody(usize),
    /// The body has no handle.
    #[error("body {0} has no handle")]
    NoHandle(usize),
    /// The hand is too far from the handle.
    #[error(
        "the hand is {distance_m:.3} m from the handle of body {body} (at most {GRASP_TOL_M} m)"
    )]
    TooFar {
        /// The body.
        body: usize,
        /// Hand–handle distance (m).
        distance_m: f64,
    },
    /// Step times must increase.
    #[error("step time {t} s is not after the previous one, {previous} s")]
    TimeNotIncreasing {
        /// The requested time.
        t: f64,
        /// The last step's time.
        previous: f64,
    },
    /// A command component is NaN or infinite.
    #[error("the velocity command is not finite")]
    NotFinite,
    /// The scene already has as many bodies as masks can name.
    #[error("the scene has no room for the hand body")]
    TooManyBodies,
}

/// What one [`SimArm::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStep {
    /// Displacement of the hand (m, world frame).
    pub hand_moved: Vector3<f64>,
    /// The grasped body's joint value after the step (rad or m; `None` when holding nothing or a
    /// body on a free or fixed joint).
    pub joint_value: Option<f64>,
    /// The command was cut short: by the top speed, a joint limit, or a joint that does not allow
    /// the motion (less than half of the commanded displacement was achieved).
    pub limited: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Grasp {
    body: usize,
    /// The hand in the grasped body's frame, fixed while holding.
    body_from_hand: Se3,
}

/// The simulated arm's hand in one scene. Create it with [`SimArm::attach`], then command it
/// with [`SimArm::step`] at increasing times.
#[derive(Debug, Clone, PartialEq)]
pub struct SimArm {
    hand: usize,
    /// `world_from_hand` at the last step.
    world_from_hand: Se3,
    /// `world_from_hand` at attachment: the free joint's rest pose.
    rest: Se3,
    t: f64,
    grasp: Option<Grasp>,
    max_speed: f64,
}

/// What the hand looks like to the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Hand {
    /// A 5 cm gripper with a forearm rising from it (the RGB-D scenes' hand).
    #[default]
    Gripper,
    /// A 12 mm finger, a rod rising 20 cm: what pushes small tools on a table (paper 003) and
    /// hides little of them from a camera above.
    Finger,
}

fn finger_shapes() -> Vec<Shape> {
    vec![Shape {
        primitive: Primitive::Cylinder {
            radius: 0.006,
            height: 0.2,
        },
        pose: Pose::from_translation([0.0, 0.0, 0.1]),
        texture: Texture::Checker {
            a: [40, 40, 45],
            b: [230, 140, 40],
            cell_m: 0.01,
        },
    }]
}

fn hand_shapes() -> Vec<Shape> {
    let skin = Texture::Checker {
        a: [40, 40, 45],
        b: [230, 140, 40],
        cell_m: 0.02,
    };
    vec![
        // The gripper around the hand origin and the forearm rising from it.
        Shape {
            primitive: Primitive::Box {
                size: [0.05, 0.05, 0.04],
            },
            pose: Pose::from_translation([0.0, 0.0, 0.02]),
            texture: skin.clone(),
        },
        Shape {
            primitive: Primitive::Cylinder {
                radius: 0.025,
                height: 0.25,
            },
            pose: Pose::from_translation([0.0, 0.0, 0.165]),
            texture: skin,
        },
    ]
}

impl SimArm {
    /// Adds the hand to `scene` as a new body named `hand` (on a free joint to the scenery, axes
    /// along the world's) at `position` (world, m) from time `t0`, and returns the arm.
    ///
    /// # Errors
    /// [`ArmError::NotFinite`], [`ArmError::TooManyBodies`].
    pub fn attach(scene: &mut Scene, position: [f64; 3], t0: f64) -> Result<Self, ArmError> {
        Self::attach_hand(scene, position, t0, Hand::Gripper)
    }

    /// [`SimArm::attach`] with the hand's look.
    ///
    /// # Errors
    /// As [`SimArm::attach`].
    pub fn attach_hand(
        scene: &mut Scene,
        position: [f64; 3],
        t0: f64,
        hand: Hand,
    ) -> Result<Self, ArmError> {
        if position.iter().any(|x| !x.is_finite()) || !t0.is_finite() {
            return Err(ArmError::NotFinite);
        }
        if scene.bodies.len() >= crate::scene::MAX_BODIES {
            return Err(ArmError::TooManyBodies);
        }
        let rest = Se3::from_translation(Vector3::from(position));
        scene.bodies.push(Body {
            name: HAND_NAME.into(),
            parent: Some(0),
            joint: Joint::Free,
            pose: Pose::from_translation(position),
            keyframes: vec![],
            free_keyframes: vec![[t0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
            handle: None,
            limits: None,
            shapes: match hand {
                Hand::Gripper => hand_shapes(),
                Hand::Finger => finger_shapes(),
            },
        });
        Ok(Self {
            hand: scene.bodies.len() - 1,
            world_from_hand: rest,
            rest,
            t: t0,
            grasp: None,
            max_speed: DEFAULT_MAX_SPEED,
        })
    }

    /// Sets the hand's top speed (m/s; non-positive or NaN values are ignored).
    pub fn set_max_speed(&mut self, speed: f64) {
        if speed.is_finite() && speed > 0.0 {
            self.max_speed = speed;
        }
    }

    /// The hand's body index in the scene.
    #[must_use]
    pub fn hand_body(&self) -> usize {
        self.hand
    }

    /// The hand's position (world, m) at the last step.
    #[must_use]
    pub fn hand_position(&self) -> Vector3<f64> {
        self.world_from_hand.translation
    }

    /// The body held, if any.
    #[must_use]
    pub fn holding(&self) -> Option<usize> {
        self.grasp.map(|g| g.body)
    }

    /// Time of the last step (s).
    #[must_use]
    pub fn time(&self) -> f64 {
        self.t
    }

    /// World position of `body`'s handle at time `t`.
    ///
    /// # Errors
    /// [`ArmError::NoSuchBody`], [`ArmError::NoHandle`].
    pub fn handle_position(scene: &Scene, body: usize, t: f64) -> Result<Vector3<f64>, ArmError> {
        let handle = scene
            .bodies
            .get(body)
            .ok_or(ArmError::NoSuchBody(body))?
            .handle
            .ok_or(ArmError::NoHandle(body))?;
        let mut poses = Vec::with_capacity(scene.bodies.len());
        scene.world_from_bodies_into(t, &mut poses);
        Ok(poses[body] * Vector3::from(handle))
    }

    /// Grasps `body` at its handle; the hand must be within [`GRASP_TOL_M`] of it. The hand
    /// snaps onto the handle at the next step.
    ///
    /// # Errors
    /// [`ArmError::NoSuchBody`] (also for the scenery and the hand), [`ArmError::NoHandle`],
    /// [`ArmError::TooFar`].
    pub fn grasp(&mut self, scene: &Scene, body: usize) -> Result<(), ArmError> {
        if body == 0 || body == self.hand || body >= scene.bodies.len() {
            return Err(ArmError::NoSuchBody(body));
        }
        let handle = Self::handle_position(scene, body, self.t)?;
        let distance_m = (handle - self.hand_position()).norm();
        if distance_m > GRASP_TOL_M {
            return Err(ArmError::TooFar { body, distance_m });
        }
        self.hold(scene, body, Se3::new(self.world_from_hand.rotation, handle));
        Ok(())
    }

    /// Holds `body` (a valid, graspable index) with the hand at `world_from_hand` from now on.
    fn hold(&mut self, scene: &Scene, body: usize, world_from_hand: Se3) {
        let mut poses = Vec::with_capacity(scene.bodies.len());
        scene.world_from_bodies_into(self.t, &mut poses);
        self.grasp = Some(Grasp {
            body,
            body_from_hand: poses[body].inverse() * world_from_hand,
        });
    }

    /// Takes hold of `body` where the hand is, with no handle: a push's contact. The sim has no
    /// contact physics; from the next step the finger drags the point it touches as far as the
    /// body's joint lets it (a fixed body does not move, a free one slides with the hand).
    ///
    /// # Errors
    /// [`ArmError::NoSuchBody`] (also for the scenery and the hand).
    pub fn touch(&mut self, scene: &Scene, body: usize) -> Result<(), ArmError> {
        if body == 0 || body == self.hand || body >= scene.bodies.len() {
            return Err(ArmError::NoSuchBody(body));
        }
        self.hold(scene, body, self.world_from_hand);
        Ok(())
    }

    /// Lets go of the body held.
    pub fn release(&mut self) {
        self.grasp = None;
    }

    /// Moves the hand at `velocity` (m/s, world frame, capped at the top speed) from the last
    /// step's time to `t`, dragging the body held as far as its joint allows, and keyframes the
    /// result into `scene` at `t`.
    ///
    /// # Errors
    /// [`ArmError::TimeNotIncreasing`], [`ArmError::NotFinite`]; the scene is unchanged then.
    pub fn step(
        &mut self,
        scene: &mut Scene,
        t: f64,
        velocity: Vector3<f64>,
    ) -> Result<ArmStep, ArmError> {
        if !t.is_finite() || velocity.iter().any(|x| !x.is_finite()) {
            return Err(ArmError::NotFinite);
        }
        if t <= self.t {
            return Err(ArmError::TimeNotIncreasing {
                t,
                previous: self.t,
            });
        }
        let dt = t - self.t;
        let speed = velocity.norm();
        let capped = speed > self.max_speed;
        let wanted = if capped {
            velocity * (self.max_speed / speed * dt)
        } else {
            velocity * dt
        };
        let before = self.world_from_hand.translation;
        let mut limited = capped;
        let mut joint_value = None;
        match self.grasp {
            None => {
                self.world_from_hand = Se3::new(self.world_from_hand.rotation, before + wanted);
            }
            Some(grasp) => {
                let (pose, q, cut) = drive(scene, grasp, self.t, t, wanted);
                self.world_from_hand = pose * grasp.body_from_hand;
                joint_value = q;
                limited |= cut;
            }
        }
        let moved = self.world_from_hand.translation - before;
        limited |= moved.norm() < 0.5 * wanted.norm();
        let xi = (self.world_from_hand * self.rest.inverse()).log();
        if let Some(hand) = scene.bodies.get_mut(self.hand) {
            hand.free_keyframes.retain(|k| k[0] < t);
            hand.free_keyframes.push(free_keyframe(t, &xi));
        }
        self.t = t;
        Ok(ArmStep {
            hand_moved: moved,
            joint_value,
            limited,
        })
    }
}

/// Drives the grasped body from `t0` to `t` so its handle follows `wanted`; returns the body's
/// new `world_from_body`, its joint value and whether a limit or the joint cut the motion short.
fn drive(
    scene: &mut Scene,
    grasp: Grasp,
    t0: f64,
    t: f64,
    wanted: Vector3<f64>,
) -> (Se3, Option<f64>, bool) {
    let mut poses = Vec::with_capacity(scene.bodies.len());
    scene.world_from_bodies_into(t0, &mut poses);
    let b = grasp.body;
    let body = &scene.bodies[b];
    let world_from_parent = body.parent.map_or(Se3::IDENTITY, |p| poses[p]);
    let handle = poses[b] * grasp.body_from_hand.translation;
    let target = handle + wanted;
    let q0 = body.joint_value(t0);
    let dq = match body.joint {
        Joint::Prismatic { axis } => {
            let a = world_from_parent.transform_vector(&Vector3::from(axis));
            a.try_normalize(1e-12).map(|a| a.dot(&wanted))
        }
        Joint::Revolute { axis, point } => {
            let a = world_from_parent.transform_vector(&Vector3::from(axis));
            a.try_normalize(1e-12).map(|a| {
                let c = world_from_parent * Vector3::from(point);
                let flat = |p: Vector3<f64>| {
                    let r = p - c;
                    r - a * a.dot(&r)
                };
                let (r0, r1) = (flat(handle), flat(target));
                a.dot(&r0.cross(&r1)).atan2(r0.dot(&r1))
            })
        }
        Joint::Free => {
            // Pushed: the body translates with the hand (the displacement in the parent frame).
            let shift = world_from_parent.inverse().transform_vector(&wanted);
            let body = &mut scene.bodies[b];
            let d = Se3::from_translation(shift) * body.parent_from_body(t0);
            let xi = (d * body.pose.to_se3().inverse()).log();
            body.free_keyframes.retain(|k| k[0] < t0);
            let now = body.free_twist(t0);
            body.free_keyframes.push(free_keyframe(t0, &now));
            body.free_keyframes.push(free_keyframe(t, &xi));
            return (world_from_parent * d, None, false);
        }
        Joint::Fixed => None,
    };
    let Some(dq) = dq else {
        return (poses[b], None, true);
    };
    let (lo, hi) = body
        .limits
        .map_or((f64::NEG_INFINITY, f64::INFINITY), |[lo, hi]| (lo, hi));
    let q = (q0 + dq).clamp(lo, hi);
    let cut = q != q0 + dq;
    let body = &mut scene.bodies[b];
    body.keyframes.retain(|k| k[0] < t0);
    body.keyframes.push([t0, q0]);
    body.keyframes.push([t, q]);
    let pose = world_from_parent * body.parent_from_body(t);
    (pose, Some(q), cut)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::groundtruth::{frame_time, GroundTruth};

    const RATE: f64 = 30.0;

    fn arm_at_handle(scene: &mut Scene, body: usize) -> SimArm {
        let h = SimArm::handle_position(scene, body, 0.0).unwrap();
        let mut arm = SimArm::attach(scene, h.into(), 0.0).unwrap();
        arm.grasp(scene, body).unwrap();
        arm
    }

    #[test]
    fn a_pulled_drawer_follows_its_axis_and_stops_at_its_limit() {
        let mut scene = Scene::drawer();
        scene.bodies[1].keyframes.clear();
        let mut arm = arm_at_handle(&mut scene, 1);
        // Pull towards the camera (the drawer's axis, −y) with a sideways component that the
        // joint does not allow: 0.1 m/s along the axis for 2 s.
        let v = Vector3::new(0.05, -0.1, 0.0);
        for k in 1..=60 {
            let s = arm.step(&mut scene, frame_time(k, RATE), v).unwrap();
            assert!(s.joint_value.is_some());
        }
        assert!((scene.bodies[1].joint_value(2.0) - 0.2).abs() < 1e-9);
        // The hand stays on the handle at every step time.
        for k in 0..=60 {
            let t = frame_time(k, RATE);
            let h = SimArm::handle_position(&scene, 1, t).unwrap();
            let poses = scene.cam_from_bodies(t);
            let world = scene.world_from_cam_at(t);
            let hand = (world * poses[arm.hand_body()]).translation;
            assert!((hand - h).norm() < 1e-9, "t {t}: {}", (hand - h).norm());
        }
        // Pull on: the limit (0.3 m) stops it, and the step says so.
        let mut last = None;
        for k in 61..=120 {
            last = Some(arm.step(&mut scene, frame_time(k, RATE), v).unwrap());
        }
        let last = last.unwrap();
        assert!(last.limited);
        assert_eq!(last.joint_value, Some(0.3));
        // The ground truth of the interaction lists the hand and the keyframed values.
        let gt = GroundTruth::from_scene(&scene, RATE, 121);
        assert_eq!(gt.bodies.last().unwrap().name, "hand");
        assert!((gt.frames[60].joint_values[0] - 0.2).abs() < 1e-9);
        assert!((gt.frames[120].joint_values[0] - 0.3).abs() < 1e-12);
        scene.validate().unwrap();
        let back = Scene::from_toml_str(&scene.to_toml_string().unwrap()).unwrap();
        assert_eq!(back, scene);
    }

    #[test]
    fn a_door_turns_by_the_arc_the_hand_pulls_along() {
        let mut scene = Scene::door();
        scene.bodies[1].keyframes.clear();
        let mut arm = arm_at_handle(&mut scene, 1);
        arm.set_max_speed(1.0);
        let Joint::Revolute { point, .. } = scene.bodies[1].joint else {
            unreachable!()
        };
        let axis_point = Vector3::from(point);
        let radius = |p: Vector3<f64>| (p - axis_point).xy().norm();
        let r0 = radius(arm.hand_position());
        let speed = 0.2;
        let mut arc = 0.0;
        for k in 1..=90 {
            // Pull along the tangent of the handle's circle, opening direction (towards −y).
            let h = arm.hand_position() - axis_point;
            let tangent = Vector3::new(h.y, -h.x, 0.0).try_normalize(1e-12).unwrap();
            let s = arm
                .step(&mut scene, frame_time(k, RATE), tangent * speed)
                .unwrap();
            assert!(!s.limited, "step {k}");
            arc += speed / RATE;
            assert!((radius(arm.hand_position()) - r0).abs() < 1e-9);
        }
        let q = scene.bodies[1].joint_value(3.0);
        // Each step moves the handle along a chord of its circle: first-order agreement.
        assert!(
            q > 0.0 && (q - arc / r0).abs() < 0.02 * arc / r0,
            "{q} vs {}",
            arc / r0
        );
    }

    #[test]
    fn a_free_hand_moves_at_most_at_its_top_speed_and_bad_commands_are_refused() {
        let mut scene = Scene::cabinet();
        let mut arm = SimArm::attach(&mut scene, [0.5, -0.3, 0.5], 0.0).unwrap();
        let s = arm
            .step(&mut scene, 0.1, Vector3::new(10.0, 0.0, 0.0))
            .unwrap();
        assert!(s.limited && (s.hand_moved.norm() - DEFAULT_MAX_SPEED * 0.1).abs() < 1e-12);
        assert!(matches!(
            arm.step(&mut scene, 0.1, Vector3::zeros()),
            Err(ArmError::TimeNotIncreasing { .. })
        ));
        assert_eq!(
            arm.step(&mut scene, 0.2, Vector3::new(f64::NAN, 0.0, 0.0)),
            Err(ArmError::NotFinite)
        );
        assert!(matches!(arm.grasp(&scene, 1), Err(ArmError::TooFar { .. })));
        assert_eq!(arm.grasp(&scene, 0), Err(ArmError::NoSuchBody(0)));
        assert_eq!(arm.grasp(&scene, 99), Err(ArmError::NoSuchBody(99)));
        assert_eq!(
            arm.grasp(&scene, arm.hand_body()),
            Err(ArmError::NoSuchBody(arm.hand_body()))
        );
        assert_eq!(arm.holding(), None);
    }

    #[test]
    fn a_pushed_free_body_translates_with_the_hand() {
        let mut scene = Scene::pusher();
        for b in &mut scene.bodies[1..] {
            b.free_keyframes.clear();
        }
        scene.bodies[2].handle = Some([0.0, -0.05, 0.0]);
        let mut arm = arm_at_handle(&mut scene, 2);
        for k in 1..=30 {
            arm.step(&mut scene, frame_time(k, RATE), Vector3::new(0.0, 0.1, 0.0))
                .unwrap();
        }
        let moved = scene.bodies[2].parent_from_body(1.0).translation
            - scene.bodies[2].parent_from_body(0.0).translation;
        assert!(
            (moved - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-9,
            "{moved}"
        );
    }

    #[test]
    fn a_touched_body_is_dragged_where_touched_and_a_fixed_one_stays() {
        let mut scene = Scene::pusher();
        for b in &mut scene.bodies[1..] {
            b.free_keyframes.clear();
        }
        let at = [0.01, 0.02, 0.03];
        let mut arm = SimArm::attach(&mut scene, at, 0.0).unwrap();
        assert!(matches!(arm.touch(&scene, 0), Err(ArmError::NoSuchBody(0))));
        let hand = arm.hand_body();
        assert!(matches!(
            arm.touch(&scene, hand),
            Err(ArmError::NoSuchBody(_))
        ));
        // No handle needed: the body is held at the hand's point.
        scene.bodies[2].handle = None;
        arm.touch(&scene, 2).unwrap();
        assert_eq!(arm.holding(), Some(2));
        for k in 1..=30 {
            arm.step(&mut scene, frame_time(k, RATE), Vector3::new(0.1, 0.0, 0.0))
                .unwrap();
        }
        let moved = scene.bodies[2].parent_from_body(1.0).translation
            - scene.bodies[2].parent_from_body(0.0).translation;
        assert!(
            (moved - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-9,
            "{moved}"
        );
        assert!((arm.hand_position() - Vector3::new(0.11, 0.02, 0.03)).norm() < 1e-9);
        // A body on a fixed joint does not follow: the step is limited.
        let mut scene = Scene::set_object(crate::scene::ObjectSet::Stuffed, 0, 0)
            .unwrap()
            .scene;
        assert!(matches!(scene.bodies[1].joint, Joint::Fixed));
        let mut arm = SimArm::attach(&mut scene, at, 0.0).unwrap();
        arm.touch(&scene, 1).unwrap();
        let s = arm
            .step(&mut scene, 0.1, Vector3::new(0.1, 0.0, 0.0))
            .unwrap();
        assert!(s.limited && s.hand_moved.norm() < 1e-12);
    }
}
