//! [`SimArm`]: the [`Arm`] trait over the simulator's hand ([`ipercept_sim::arm::SimArm`]) and
//! its scene.
//!
//! The simulation has no clock of its own: a control loop reads [`Arm::state`], sends a
//! command, and calls [`SimArm::advance`] once per frame; the hand then moves (and drags what
//! it holds) under the current command for that time, keyframing the scene, so the scene
//! rendered at the new time shows the motion. The base frame is the scene's world frame.
//!
//! The simulated hand translates: it turns only with a revolute body it holds. A velocity
//! command with an angular part (beyond [`ANGULAR_TOL_RAD_S`]) is an error; a pose command's
//! orientation is not followed (its position is). There is no force sensor:
//! [`ArmState::wrench`] is `None`. A watchdog stops a velocity command that is not renewed
//! within [`SimArm::set_watchdog_secs`] of simulated time, as the real driver's does.

use ipercept_sim::arm::{ArmError, ArmStep, Hand, SimArm as SimHand};
use ipercept_sim::scene::Scene;
use kinematics_core::se3::{so3_log, Se3};
use nalgebra::Vector3;

use crate::{Arm, ArmState, CartesianVelocity, Command};

/// Largest angular velocity (rad/s) a velocity command may ask of the simulated hand.
pub const ANGULAR_TOL_RAD_S: f64 = 1e-6;
/// Default watchdog timeout of the simulated arm (s of simulated time).
pub const DEFAULT_WATCHDOG_SECS: f64 = 0.1;

/// Errors of the simulated arm.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimArmError {
    /// The simulator refused (no such body, too far to grasp, time not increasing, ...).
    #[error("simulated arm: {0}")]
    Sim(#[from] ArmError),
    /// The simulated hand cannot rotate by itself.
    #[error("the simulated hand cannot rotate: angular velocity {rad_s} rad/s requested")]
    AngularVelocity {
        /// The norm of the requested angular velocity.
        rad_s: f64,
    },
    /// A command field is NaN or infinite, or a speed or time step is not positive.
    #[error("simulated arm: {0} must be finite and positive")]
    Invalid(&'static str),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    Idle,
    Velocity(Vector3<f64>),
    MoveTo { target: Vector3<f64>, speed: f64 },
}

/// The simulated arm: a hand attached to a scene, driven through the [`Arm`] trait.
#[derive(Debug, Clone, PartialEq)]
pub struct SimArm {
    scene: Scene,
    hand: SimHand,
    motion: Motion,
    /// Simulated time of the last command (s).
    last_command_secs: f64,
    watchdog_secs: f64,
    watchdog_stops: usize,
    velocity: CartesianVelocity,
    /// `world_from_hand` at the hand's last step.
    pose: Se3,
}

fn hand_pose(scene: &Scene, hand: &SimHand) -> Se3 {
    let mut poses = Vec::with_capacity(scene.bodies.len());
    scene.world_from_bodies_into(hand.time(), &mut poses);
    poses
        .get(hand.hand_body())
        .copied()
        .unwrap_or_else(|| Se3::from_translation(hand.hand_position()))
}

impl SimArm {
    /// Attaches a hand to `scene` at `position` (world, m) at time `t0` (s).
    ///
    /// # Errors
    /// As [`ipercept_sim::arm::SimArm::attach`].
    pub fn attach(scene: Scene, position: [f64; 3], t0: f64) -> Result<Self, SimArmError> {
        Self::attach_hand(scene, position, t0, Hand::Gripper)
    }

    /// [`SimArm::attach`] with the hand's look: [`Hand::Finger`] for pushes on a table.
    ///
    /// # Errors
    /// As [`ipercept_sim::arm::SimArm::attach_hand`].
    pub fn attach_hand(
        mut scene: Scene,
        position: [f64; 3],
        t0: f64,
        hand: Hand,
    ) -> Result<Self, SimArmError> {
        let hand = SimHand::attach_hand(&mut scene, position, t0, hand)?;
        Ok(Self::from_parts(scene, hand))
    }

    /// Wraps a hand already attached to `scene`.
    #[must_use]
    pub fn from_parts(scene: Scene, hand: SimHand) -> Self {
        let pose = hand_pose(&scene, &hand);
        Self {
            last_command_secs: hand.time(),
            scene,
            hand,
            motion: Motion::Idle,
            watchdog_secs: DEFAULT_WATCHDOG_SECS,
            watchdog_stops: 0,
            velocity: CartesianVelocity::ZERO,
            pose,
        }
    }

    /// Sets the watchdog timeout (s of simulated time; non-positive or NaN values are ignored).
    pub fn set_watchdog_secs(&mut self, secs: f64) {
        if secs.is_finite() && secs > 0.0 {
            self.watchdog_secs = secs;
        }
    }

    /// How many times the watchdog stopped the hand.
    #[must_use]
    pub fn watchdog_stops(&self) -> usize {
        self.watchdog_stops
    }

    /// Grasps `body` at its handle (the hand must be at it).
    ///
    /// # Errors
    /// As [`ipercept_sim::arm::SimArm::grasp`].
    pub fn grasp(&mut self, body: usize) -> Result<(), SimArmError> {
        Ok(self.hand.grasp(&self.scene, body)?)
    }

    /// Takes hold of `body` where the hand is, with no handle: a push's contact (see
    /// [`ipercept_sim::arm::SimArm::touch`]).
    ///
    /// # Errors
    /// As [`ipercept_sim::arm::SimArm::touch`].
    pub fn touch(&mut self, body: usize) -> Result<(), SimArmError> {
        Ok(self.hand.touch(&self.scene, body)?)
    }

    /// Lets go of the body held.
    pub fn release(&mut self) {
        self.hand.release();
    }

    /// Sets the simulated hand's own top speed (m/s; see
    /// [`ipercept_sim::arm::SimArm::set_max_speed`]). The envelope's speed limit acts before it.
    pub fn set_max_speed(&mut self, speed: f64) {
        self.hand.set_max_speed(speed);
    }

    /// The scene, with the hand's motion keyframed so far.
    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The simulator's hand.
    #[must_use]
    pub fn hand(&self) -> &SimHand {
        &self.hand
    }

    /// Gives the scene (and the hand) back.
    #[must_use]
    pub fn into_parts(self) -> (Scene, SimHand) {
        (self.scene, self.hand)
    }

    /// Moves the hand for `dt_secs` under the current command and keyframes the scene at the
    /// new time. The watchdog first stops a velocity command older than its timeout.
    ///
    /// # Errors
    /// [`SimArmError::Invalid`] for a non-positive or non-finite step; the simulator's errors.
    pub fn advance(&mut self, dt_secs: f64) -> Result<ArmStep, SimArmError> {
        if !(dt_secs.is_finite() && dt_secs > 0.0) {
            return Err(SimArmError::Invalid("dt_secs"));
        }
        let t0 = self.hand.time();
        let t = t0 + dt_secs;
        if matches!(self.motion, Motion::Velocity(_))
            && t - self.last_command_secs > self.watchdog_secs
        {
            self.motion = Motion::Idle;
            self.watchdog_stops += 1;
        }
        let v = match self.motion {
            Motion::Idle => Vector3::zeros(),
            Motion::Velocity(v) => v,
            Motion::MoveTo { target, speed } => {
                let d = target - self.hand.hand_position();
                let dist = d.norm();
                if dist <= f64::EPSILON {
                    self.motion = Motion::Idle;
                    Vector3::zeros()
                } else {
                    d * (speed.min(dist / dt_secs) / dist)
                }
            }
        };
        let step = self.hand.step(&mut self.scene, t, v)?;
        let pose = hand_pose(&self.scene, &self.hand);
        self.velocity = CartesianVelocity {
            linear: step.hand_moved / dt_secs,
            angular: so3_log(&(pose.rotation * self.pose.rotation.inverse())) / dt_secs,
        };
        self.pose = pose;
        Ok(step)
    }
}

impl Arm for SimArm {
    type Error = SimArmError;

    fn state(&mut self) -> Result<ArmState, SimArmError> {
        Ok(ArmState {
            time_secs: self.hand.time(),
            base_from_tool: self.pose,
            velocity: self.velocity,
            wrench: None,
            fault: None,
        })
    }

    fn send(&mut self, command: &Command) -> Result<(), SimArmError> {
        self.motion = match *command {
            Command::Stop => Motion::Idle,
            Command::Velocity(v) => {
                if !v.is_finite() {
                    return Err(SimArmError::Invalid("velocity"));
                }
                let rad_s = v.angular.norm();
                if rad_s > ANGULAR_TOL_RAD_S {
                    return Err(SimArmError::AngularVelocity { rad_s });
                }
                Motion::Velocity(v.linear)
            }
            Command::Pose {
                base_from_tool,
                speed_m_s,
                ..
            } => {
                if !base_from_tool.translation.iter().all(|x| x.is_finite()) {
                    return Err(SimArmError::Invalid("target position"));
                }
                if !(speed_m_s.is_finite() && speed_m_s > 0.0) {
                    return Err(SimArmError::Invalid("speed_m_s"));
                }
                Motion::MoveTo {
                    target: base_from_tool.translation,
                    speed: speed_m_s,
                }
            }
        };
        self.last_command_secs = self.hand.time();
        Ok(())
    }
}
