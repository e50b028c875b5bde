//! The simulated arm through the `Arm` trait: a closed loop at camera rate pulls the drawer
//! and opens the door, the watchdog stops a command that is not renewed, pose commands reach
//! their target, and what the hand cannot do is an error naming it.

// Test helpers outside #[test] functions unwrap too: a failure is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_arm::sim::ANGULAR_TOL_RAD_S;
use ipercept_arm::{Arm, CartesianVelocity, EnvelopeLimits, Guarded, SimArm, SimArmError};
use ipercept_sim::arm::SimArm as SimHand;
use ipercept_sim::groundtruth::GroundTruth;
use ipercept_sim::scene::Scene;
use kinematics_core::se3::Se3;
use nalgebra::Vector3;

const RATE: f64 = 30.0;

fn at_handle(mut scene: Scene, body: usize) -> SimArm {
    scene.bodies[body].keyframes.clear();
    let h = SimHand::handle_position(&scene, body, 0.0).unwrap();
    let mut arm = SimArm::attach(scene, h.into(), 0.0).unwrap();
    arm.grasp(body).unwrap();
    arm
}

/// One closed-loop step, generic over the arm: read the state, command, advance.
fn pull<A: Arm>(arm: &mut A, v: Vector3<f64>) -> Result<(), A::Error> {
    let _ = arm.state()?;
    arm.move_velocity(CartesianVelocity::linear(v))
}

#[test]
fn a_closed_loop_pulls_the_drawer_open_and_the_state_follows_the_hand() {
    let mut arm = at_handle(Scene::drawer(), 1);
    let start = arm.state().unwrap().base_from_tool.translation;
    for _ in 0..60 {
        pull(&mut arm, Vector3::new(0.0, -0.1, 0.0)).unwrap();
        arm.advance(1.0 / RATE).unwrap();
    }
    let s = arm.state().unwrap();
    assert!((s.time_secs - 2.0).abs() < 1e-9);
    assert!((s.base_from_tool.translation - start - Vector3::new(0.0, -0.2, 0.0)).norm() < 1e-9);
    assert!((s.velocity.linear - Vector3::new(0.0, -0.1, 0.0)).norm() < 1e-9);
    assert_eq!(s.wrench, None);
    // The interaction is in the scene: ground truth at 30 Hz has the drawer 0.2 m out.
    let gt = GroundTruth::from_scene(arm.scene(), RATE, 61);
    assert!((gt.frames[60].joint_values[0] - 0.2).abs() < 1e-9);
}

#[test]
fn the_door_opens_behind_the_envelope_and_the_hand_turns_with_it() {
    let sim = at_handle(Scene::door(), 1);
    let mut arm = Guarded::new(sim, EnvelopeLimits::with_box([-5.0; 3], [5.0; 3])).unwrap();
    for _ in 0..45 {
        // Pull towards the camera side; the hinge turns it into an arc.
        assert!(arm.state().unwrap().fault.is_none());
        arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.0, -0.1, 0.0)))
            .unwrap();
        arm.inner_mut().advance(1.0 / RATE).unwrap();
    }
    let q = arm.inner().scene().bodies[1].joint_value(1.5);
    assert!(q > 0.05, "door opened by {q} rad");
    // The hand turned with the door: its measured angular velocity is about the hinge.
    let w = arm.state().unwrap().velocity.angular;
    assert!(w.norm() > 1e-3, "{w}");
}

#[test]
fn the_watchdog_stops_the_hand_when_commands_stop() {
    let mut arm = SimArm::attach(Scene::cabinet(), [0.5, -0.3, 0.5], 0.0).unwrap();
    arm.set_watchdog_secs(0.11);
    arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.1, 0.0, 0.0)))
        .unwrap();
    let x0 = arm.state().unwrap().base_from_tool.translation.x;
    for _ in 0..10 {
        arm.advance(1.0 / RATE).unwrap();
    }
    let x = arm.state().unwrap().base_from_tool.translation.x;
    // Three steps (0.1 s <= 0.11 s) at 0.1 m/s, then stopped.
    assert!((x - x0 - 0.1 * 3.0 / RATE).abs() < 1e-9, "{}", x - x0);
    assert_eq!(arm.watchdog_stops(), 1);
    assert_eq!(arm.state().unwrap().velocity, CartesianVelocity::ZERO);
}

#[test]
fn a_pose_command_moves_the_hand_to_the_target_and_stops_there() {
    let mut arm = SimArm::attach(Scene::cabinet(), [0.5, -0.3, 0.5], 0.0).unwrap();
    let target = Vector3::new(0.55, -0.3, 0.45);
    arm.move_to(Se3::from_translation(target), 0.1, 1.0)
        .unwrap();
    for _ in 0..30 {
        arm.advance(1.0 / RATE).unwrap();
    }
    let p = arm.state().unwrap().base_from_tool.translation;
    assert!((p - target).norm() < 1e-9, "{p}");
    assert_eq!(arm.watchdog_stops(), 0);
}

#[test]
fn what_the_simulated_hand_cannot_do_is_an_error_naming_it() {
    let mut arm = SimArm::attach(Scene::cabinet(), [0.5, -0.3, 0.5], 0.0).unwrap();
    let spin = CartesianVelocity {
        linear: Vector3::zeros(),
        angular: Vector3::new(0.0, 0.0, 0.5),
    };
    let e = arm.move_velocity(spin).unwrap_err();
    assert_eq!(e, SimArmError::AngularVelocity { rad_s: 0.5 });
    assert!(e.to_string().contains("cannot rotate"));
    let tiny = CartesianVelocity {
        linear: Vector3::zeros(),
        angular: Vector3::new(0.0, 0.0, ANGULAR_TOL_RAD_S / 2.0),
    };
    arm.move_velocity(tiny).unwrap();
    assert!(matches!(
        arm.advance(0.0),
        Err(SimArmError::Invalid("dt_secs"))
    ));
    assert!(matches!(arm.grasp(1), Err(SimArmError::Sim(_))));
    let nan = CartesianVelocity::linear(Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(matches!(
        arm.move_velocity(nan),
        Err(SimArmError::Invalid("velocity"))
    ));
}

#[test]
fn a_finger_touching_a_body_pushes_it_through_the_arm_trait() {
    // The drawer's front, touched by a finger where the handle is (no grasp of the handle).
    let mut scene = Scene::drawer();
    scene.bodies[1].keyframes.clear();
    let h = SimHand::handle_position(&scene, 1, 0.0).unwrap();
    let mut arm =
        SimArm::attach_hand(scene, h.into(), 0.0, ipercept_sim::arm::Hand::Finger).unwrap();
    assert!(arm.touch(0).is_err(), "the scenery cannot be touched");
    arm.touch(1).unwrap();
    arm.set_max_speed(0.05);
    for _ in 0..30 {
        // Pulling out at 0.1 m/s: the finger's own top speed caps it at 0.05.
        pull(&mut arm, Vector3::new(0.0, -0.1, 0.0)).unwrap();
        let step = arm.advance(1.0 / RATE).unwrap();
        assert!(step.limited);
    }
    let q = arm.scene().bodies[1].joint_value(1.0);
    assert!((q - 0.05).abs() < 1e-9, "drawer out by {q} m");
    arm.release();
    pull(&mut arm, Vector3::new(0.0, 0.1, 0.0)).unwrap();
    arm.advance(1.0 / RATE).unwrap();
    let later = arm.scene().bodies[1].joint_value(31.0 / RATE);
    assert!((later - q).abs() < 1e-12, "released: the drawer stays");
}
