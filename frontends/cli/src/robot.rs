//! The robot the CLI's interactive loops drive, one for all of them: `demo --interact` (paper 004
//! §V-C), `planar --execute` (paper 003's push to a target angle) and `classify`'s pushes
//! (paper 002).
//!
//! Every loop has the same shape, once per camera frame: perception gives the controller what
//! it needs, the controller gives a hand velocity, [`Robot::act`] commands it and lets one frame
//! period pass, and [`SceneView::render`] shows the scene as the arm has left it. The robot is
//! the arm front-end's [`SimArm`] behind its safety envelope ([`Guarded`]): every command is a
//! [`Command`] through [`Arm::send`], filtered by the envelope (workspace box, speed and
//! acceleration limits), and the hand is read from [`Arm::state`], as a real arm's driver is
//! driven. Only the passing of time ([`SimArm::advance`]) and the rendering are the
//! simulator's.

use anyhow::{anyhow, Context};
use ipercept_arm::envelope::EnvelopeLimits;
use ipercept_arm::{Arm, CartesianVelocity, Command, Guarded, SimArm};
use ipercept_sim::arm::ArmStep;
use ipercept_sim::render::{RenderedFrame, Renderer};
use ipercept_sim::scene::Scene;
use nalgebra::Vector3;

/// A simulated arm behind the safety envelope, stepped at camera rate.
#[derive(Debug)]
pub(crate) struct Robot {
    arm: Guarded<SimArm>,
    period_secs: f64,
}

impl Robot {
    /// Puts `arm` behind an envelope whose workspace is the box `half_m` around where the hand
    /// is now, commanded every `1 / rate_hz` seconds, with the acceleration limit
    /// `max_accel_m_s2` (`None`: the envelope's default) and the envelope's other defaults.
    ///
    /// # Errors
    /// A rate, box or limit the envelope refuses.
    pub(crate) fn new(
        arm: SimArm,
        rate_hz: f64,
        half_m: f64,
        max_accel_m_s2: Option<f64>,
    ) -> anyhow::Result<Self> {
        let h = arm.hand().hand_position();
        let period_secs = 1.0 / rate_hz;
        let mut limits = EnvelopeLimits {
            period_secs,
            // The envelope's horizon covers the arm's watchdog.
            horizon_secs: (2.0 * period_secs).max(ipercept_arm::sim::DEFAULT_WATCHDOG_SECS),
            ..EnvelopeLimits::with_box(
                [h.x - half_m, h.y - half_m, h.z - half_m],
                [h.x + half_m, h.y + half_m, h.z + half_m],
            )
        };
        if let Some(a) = max_accel_m_s2 {
            limits.max_accel_m_s2 = a;
        }
        let arm = Guarded::new(arm, limits).map_err(|e| anyhow!("safety envelope: {e}"))?;
        Ok(Self { arm, period_secs })
    }

    /// The hand's position (world, the arm's base frame), from the arm's state.
    ///
    /// # Errors
    /// When the arm reports no state.
    pub(crate) fn hand(&mut self) -> anyhow::Result<Vector3<f64>> {
        Ok(self
            .arm
            .state()
            .context("arm state")?
            .base_from_tool
            .translation)
    }

    /// The arm's clock (s).
    pub(crate) fn time(&self) -> f64 {
        self.arm.inner().hand().time()
    }

    /// The scene as the arm has moved it.
    pub(crate) fn scene(&self) -> &Scene {
        self.arm.inner().scene()
    }

    /// The arm behind the envelope, as any [`Arm`]: what a controller written for hardware
    /// drives (then [`Robot::advance`] lets the period pass).
    pub(crate) fn arm(&mut self) -> &mut Guarded<SimArm> {
        &mut self.arm
    }

    /// The simulated arm, for what a gripper does beyond moving (grasp, touch, release).
    pub(crate) fn sim(&mut self) -> &mut SimArm {
        self.arm.inner_mut()
    }

    /// Commands the hand velocity `v` (m/s, world) through the envelope and lets one period
    /// pass.
    ///
    /// # Errors
    /// A refused command (the envelope stopped the arm instead) or a simulator error.
    pub(crate) fn act(&mut self, v: Vector3<f64>) -> anyhow::Result<ArmStep> {
        self.arm
            .send(&Command::Velocity(CartesianVelocity::linear(v)))
            .map_err(|e| anyhow!("arm: {e}"))?;
        self.advance()
    }

    /// Stops the hand and lets one period pass.
    ///
    /// # Errors
    /// As [`Robot::act`].
    pub(crate) fn hold(&mut self) -> anyhow::Result<ArmStep> {
        self.stop()?;
        self.advance()
    }

    /// Stops the hand.
    ///
    /// # Errors
    /// When the arm cannot be sent the stop.
    pub(crate) fn stop(&mut self) -> anyhow::Result<()> {
        self.arm
            .send(&Command::Stop)
            .map_err(|e| anyhow!("arm: {e}"))
    }

    /// Lets one period pass under the last command.
    ///
    /// # Errors
    /// A simulator error.
    pub(crate) fn advance(&mut self) -> anyhow::Result<ArmStep> {
        self.arm
            .inner_mut()
            .advance(self.period_secs)
            .map_err(|e| anyhow!("arm: {e}"))
    }

    /// Gives the scene back, with the hand's body in it.
    pub(crate) fn into_scene(self) -> Scene {
        self.arm.into_inner().into_parts().0
    }
}

/// The camera's view of a scene that a [`Robot`] moves.
pub(crate) struct SceneView {
    renderer: Box<Renderer>,
    frame: Box<RenderedFrame>,
}

impl SceneView {
    /// A view of `scene` (the scene the robot acts in, with its hand).
    ///
    /// # Errors
    /// An invalid scene.
    pub(crate) fn new(scene: &Scene) -> anyhow::Result<Self> {
        let renderer = Renderer::new(scene.clone())
            .with_context(|| format!("{}: invalid scene", scene.name))?;
        let frame = renderer.new_frame();
        Ok(Self {
            renderer: Box::new(renderer),
            frame: Box::new(frame),
        })
    }

    /// Renders `scene` (the view's scene as moved since) at `t`.
    ///
    /// # Errors
    /// A scene whose bodies or camera changed (only the motion may).
    pub(crate) fn render(&mut self, scene: &Scene, t: f64) -> anyhow::Result<&RenderedFrame> {
        self.renderer
            .update_motion(|s| s.clone_from(scene))
            .map_err(|e| anyhow!("{e}"))?;
        self.renderer.render_into(&mut self.frame, t);
        Ok(&self.frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipercept_sim::arm::Hand;

    const RATE: f64 = 30.0;

    /// A finger in free space above the cabinet scene's floor.
    fn robot(accel: Option<f64>) -> Robot {
        let sim =
            SimArm::attach_hand(Scene::cabinet(), [0.5, -0.3, 0.5], 0.0, Hand::Finger).unwrap();
        Robot::new(sim, RATE, 0.1, accel).unwrap()
    }

    #[test]
    fn every_command_passes_the_envelope_and_the_hand_is_read_from_the_state() {
        let mut r = robot(None);
        let start = r.hand().unwrap();
        assert!((start - Vector3::new(0.5, -0.3, 0.5)).norm() < 1e-12);
        // 1 m/s asked from rest: the envelope's 1 m/s² lets 1/30 m/s through in the first
        // period, and its 0.25 m/s speed limit caps what follows.
        let step = r.act(Vector3::new(1.0, 0.0, 0.0)).unwrap();
        assert!(
            (step.hand_moved.x - 1.0 / RATE / RATE).abs() < 1e-9,
            "{step:?}"
        );
        assert!((r.time() - 1.0 / RATE).abs() < 1e-12);
        for _ in 0..10 {
            let step = r.act(Vector3::new(1.0, 0.0, 0.0)).unwrap();
            assert!(step.hand_moved.norm() <= 0.25 / RATE + 1e-9, "{step:?}");
        }
        for _ in 0..10 {
            r.act(Vector3::new(-0.25, 0.0, 0.0)).unwrap();
        }
        // The workspace box (0.1 m around the start) holds however long the command lasts.
        for _ in 0..120 {
            r.act(Vector3::new(0.05, 0.0, 0.0)).unwrap();
        }
        let h = r.hand().unwrap();
        assert!(h.x <= start.x + 0.1 + 1e-9, "hand at {h}");
        assert!(h.x > start.x + 0.05, "hand at {h}");
        // A hold stops the hand within the period.
        let step = r.hold().unwrap();
        assert!(step.hand_moved.norm() < 1e-12, "{step:?}");
        assert!((r.hand().unwrap() - h).norm() < 1e-12);
    }

    #[test]
    fn a_raised_acceleration_limit_starts_a_push_within_a_frame() {
        let mut r = robot(Some(3.0));
        let step = r.act(Vector3::new(0.08, 0.0, 0.0)).unwrap();
        assert!((step.hand_moved.x - 0.08 / RATE).abs() < 1e-9, "{step:?}");
        assert!(Robot::new(
            SimArm::attach_hand(Scene::cabinet(), [0.5, -0.3, 0.5], 0.0, Hand::Finger).unwrap(),
            RATE,
            0.1,
            Some(-1.0)
        )
        .is_err());
    }

    #[test]
    fn the_view_shows_the_scene_as_the_robot_moved_it() {
        let mut r = robot(None);
        let mut view = SceneView::new(r.scene()).unwrap();
        let hand = u8::try_from(r.sim().hand().hand_body()).unwrap();
        let count = |f: &RenderedFrame| f.mask.iter().filter(|&&m| m == hand).count();
        let before = count(view.render(r.scene(), 0.0).unwrap());
        for _ in 0..30 {
            r.act(Vector3::new(0.0, 0.0, 0.05)).unwrap();
        }
        let t = r.time();
        let after = count(view.render(r.scene(), t).unwrap());
        assert_ne!(before, after, "the finger rose: its image changed");
        let scene = r.into_scene();
        assert_eq!(usize::from(hand) + 1, scene.bodies.len());
    }
}
