//! The UR driver against a local server on loopback (ephemeral ports) that plays the robot
//! (`support/mock_ur.rs`): RTDE framing and handshake as UR's RTDE guide documents them (written
//! independently of the driver's code), a stream of data packages, and a URScript port that
//! records the lines.

// Test helpers outside #[test] functions unwrap too: a failure is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::TcpListener;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ipercept_arm::rtde::RtdeError;
use ipercept_arm::{
    Arm, CartesianVelocity, Command, EnvelopeLimits, Fault, Link, UrArm, UrConfig, UrError,
};
use kinematics_core::se3::{so3_exp, Se3};
use nalgebra::Vector3;

#[path = "support/mock_ur.rs"]
mod mock_ur;
use mock_ur::{Handshake, MockUr, STATE, WAIT};

fn limits() -> EnvelopeLimits {
    let mut l = EnvelopeLimits::with_box([-0.5, -0.5, 0.0], [0.5, 0.5, 0.8]);
    l.max_accel_m_s2 = 3.0;
    // At least the watchdog timeout (0.2 s here), as the driver requires.
    l.horizon_secs = 0.2;
    l
}

fn wait_for_fault(arm: &mut UrArm) -> Fault {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some(f) = arm.state().unwrap().fault {
            return f;
        }
        assert!(Instant::now() < deadline, "no fault reported");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn state_is_parsed_and_commands_arrive_as_urscript() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    assert_eq!(arm.controller_version(), [5, 12, 0, 1234]);
    let (frequency, names) = mock.control.setup.lock().unwrap().clone().unwrap();
    assert_eq!(frequency, 125.0);
    assert_eq!(
        names,
        "actual_TCP_pose,actual_TCP_speed,actual_TCP_force,timestamp,robot_mode,safety_status"
    );

    let s = arm.state().unwrap();
    assert_eq!(s.fault, None);
    assert!(s.time_secs >= 100.0);
    assert_eq!(s.base_from_tool.translation, Vector3::new(0.1, 0.2, 0.3));
    let expected_rotation = so3_exp(&Vector3::new(0.0, 0.0, 0.5));
    assert!((s.base_from_tool.rotation.matrix() - expected_rotation.matrix()).norm() < 1e-12);
    assert_eq!(s.velocity, CartesianVelocity::ZERO);
    let w = s.wrench.unwrap();
    assert_eq!(w.force, Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(w.torque, Vector3::new(0.1, 0.2, 0.3));

    // Inside the envelope: sent as asked, `a` the acceleration limit, `t` the watchdog timeout.
    let v = CartesianVelocity {
        linear: Vector3::new(0.05, -0.02, 0.0),
        angular: Vector3::new(0.0, 0.0, 0.05),
    };
    arm.move_velocity(v).unwrap();
    assert_eq!(
        mock.line(),
        "speedl([0.050000,-0.020000,0.000000,0.000000,0.000000,0.050000],3.000000,0.200000)\n"
    );
    // Outside (10 m/s): the envelope's closest command, here the acceleration step from the
    // previous command along x (3 m/s² over 1/30 s) and the same y.
    arm.move_velocity(CartesianVelocity::linear(Vector3::new(10.0, -0.02, 0.0)))
        .unwrap();
    let line = mock.line();
    assert!(line.starts_with("speedl([0.1"), "{line}");
    let x: f64 = line["speedl([".len()..]
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((x - (0.05 + 0.1)).abs() < 2e-3, "{line}");

    let target = Se3::new(
        so3_exp(&Vector3::new(0.0, 3.0, 0.0)),
        Vector3::new(0.2, -0.1, 0.4),
    );
    arm.move_to(target, 0.1, 0.5).unwrap();
    assert_eq!(
        mock.line(),
        "movel(p[0.200000,-0.100000,0.400000,0.000000,3.000000,0.000000],a=0.500000,v=0.100000)\n"
    );
    arm.stop().unwrap();
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    // A NaN request is refused and a stop sent instead.
    let r = arm.move_velocity(CartesianVelocity::linear(Vector3::new(f64::NAN, 0.0, 0.0)));
    assert!(matches!(r, Err(UrError::Refused(_))), "{r:?}");
    assert!(r.unwrap_err().to_string().contains("linear velocity"));
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    assert_eq!(arm.watchdog_stops(), 0);
    drop(arm);
    // Dropping the driver stops the arm.
    assert_eq!(mock.line(), "stopl(2.000000)\n");
}

#[test]
fn the_watchdog_stops_a_velocity_command_that_is_not_renewed() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    let v = CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0));
    // Renewed every 20 ms for 0.4 s (twice the watchdog timeout): no stop in between.
    let until = Instant::now() + Duration::from_millis(400);
    let mut sent = 0;
    while Instant::now() < until {
        arm.move_velocity(v).unwrap();
        sent += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    for _ in 0..sent {
        assert!(mock.line().starts_with("speedl("));
    }
    assert_eq!(arm.watchdog_stops(), 0);
    // Then silence: the watchdog sends a stop after its timeout, once.
    let t0 = Instant::now();
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    assert!(
        t0.elapsed() >= Duration::from_millis(100),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(arm.watchdog_stops(), 1);
    assert_eq!(mock.no_line_for(Duration::from_millis(400)), None);
    // A pose command is not the watchdog's business (the controller finishes the move).
    arm.move_to(
        Se3::from_translation(Vector3::new(0.1, 0.2, 0.35)),
        0.05,
        0.5,
    )
    .unwrap();
    assert!(mock.line().starts_with("movel("));
    assert_eq!(mock.no_line_for(Duration::from_millis(400)), None);
    assert_eq!(arm.watchdog_stops(), 1);
}

#[test]
fn a_robot_that_drops_the_state_link_mid_motion_is_a_fault_and_the_driver_stops() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)))
        .unwrap();
    assert!(mock.line().starts_with("speedl("));
    mock.control.drop_rtde.store(true, Ordering::Relaxed);
    let fault = wait_for_fault(&mut arm);
    assert!(
        matches!(
            fault,
            Fault::Disconnected {
                link: Link::State,
                ..
            }
        ),
        "{fault:?}"
    );
    assert!(fault.to_string().contains("RTDE"), "{fault}");
    // The driver stopped the arm on its own.
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    // Further motion is refused, with a stop sent instead; the fault latches.
    let r = arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)));
    assert!(
        matches!(r, Err(UrError::Faulted(Fault::Disconnected { .. }))),
        "{r:?}"
    );
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    let t0 = Instant::now();
    drop(arm);
    assert!(t0.elapsed() < WAIT);
}

#[test]
fn a_robot_that_drops_the_command_link_mid_motion_is_a_fault() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)))
        .unwrap();
    assert!(mock.line().starts_with("speedl("));
    mock.control.drop_script.store(true, Ordering::Relaxed);
    let fault = wait_for_fault(&mut arm);
    assert!(
        matches!(
            fault,
            Fault::Disconnected {
                link: Link::Command,
                ..
            }
        ),
        "{fault:?}"
    );
    let r = arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)));
    assert!(matches!(r, Err(UrError::Faulted(_))), "{r:?}");
    let t0 = Instant::now();
    drop(arm);
    assert!(t0.elapsed() < WAIT);
}

#[test]
fn a_robot_that_falls_silent_goes_stale_then_disconnected_and_the_arm_is_stopped() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    // Renew the command so that only the silence can stop it.
    let v = CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0));
    arm.move_velocity(v).unwrap();
    assert!(mock.line().starts_with("speedl("));
    mock.control.silent.store(true, Ordering::Relaxed);
    let t0 = Instant::now();
    let fault = wait_for_fault(&mut arm);
    assert!(matches!(fault, Fault::StaleState { .. }), "{fault:?}");
    assert!(fault.to_string().contains("no state received"), "{fault}");
    // The watchdog stops an arm that moves on stale state.
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    // After the I/O timeout (1 s) the state link counts as lost, and stays so.
    let deadline = t0 + WAIT;
    loop {
        let f = arm.state().unwrap().fault.unwrap();
        if let Fault::Disconnected { link, reason } = f {
            assert_eq!(link, Link::State);
            assert!(reason.contains("no data package"), "{reason}");
            break;
        }
        assert!(Instant::now() < deadline, "still {f:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    mock.control.silent.store(false, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(50));
    assert!(matches!(
        arm.move_velocity(v),
        Err(UrError::Faulted(Fault::Disconnected { .. }))
    ));
}

#[test]
fn a_malformed_data_package_is_a_fault_naming_it() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    mock.control.garble.store(true, Ordering::Relaxed);
    let fault = wait_for_fault(&mut arm);
    let Fault::Disconnected { link, reason } = &fault else {
        panic!("{fault:?}")
    };
    assert_eq!(*link, Link::State);
    assert!(
        reason.contains("data package: payload of 153 bytes, expected 161"),
        "{reason}"
    );
    // The driver stopped the arm.
    assert_eq!(mock.line(), "stopl(2.000000)\n");
}

#[test]
fn a_protective_stop_reported_by_the_robot_blocks_motion() {
    let mock = MockUr::start(Handshake::Normal);
    let mut arm = UrArm::connect(mock.config(), limits()).unwrap();
    let mut st = STATE;
    st.safety_status = 3;
    *mock.control.state.lock().unwrap() = Some(st);
    assert_eq!(wait_for_fault(&mut arm), Fault::Safety(3));
    let r = arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)));
    assert!(
        matches!(r, Err(UrError::Faulted(Fault::Safety(3)))),
        "{r:?}"
    );
    assert_eq!(mock.line(), "stopl(2.000000)\n");
    // Cleared by the robot: motion again.
    *mock.control.state.lock().unwrap() = Some(STATE);
    let deadline = Instant::now() + WAIT;
    while arm.state().unwrap().fault.is_some() {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(5));
    }
    arm.move_velocity(CartesianVelocity::linear(Vector3::new(0.02, 0.0, 0.0)))
        .unwrap();
    assert!(mock.line().starts_with("speedl("));
}

#[test]
fn handshake_failures_name_what_is_wrong() {
    let mock = MockUr::start(Handshake::RefuseVersion);
    let e = UrArm::connect(mock.config(), limits()).unwrap_err();
    assert!(
        matches!(
            e,
            UrError::Rtde {
                source: RtdeError::VersionRefused(2),
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("protocol version 2"), "{e}");

    let mock = MockUr::start(Handshake::NotFound(2));
    let e = UrArm::connect(mock.config(), limits()).unwrap_err();
    assert!(e.to_string().contains("actual_TCP_force not found"), "{e}");

    // Nothing listening: the error names the address.
    let free = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let mut c = UrConfig::new("127.0.0.1");
    c.rtde_port = free.port();
    let e = UrArm::connect(c, limits()).unwrap_err();
    assert!(e.to_string().contains(&free.to_string()), "{e}");

    let mut short = limits();
    short.horizon_secs = 0.1;
    let e = UrArm::connect(mock.config(), short).unwrap_err();
    assert!(e.to_string().contains("horizon_secs"), "{e}");

    let mut c = UrConfig::new("127.0.0.1");
    c.frequency_hz = f64::NAN;
    let e = UrArm::connect(c, limits()).unwrap_err();
    assert!(e.to_string().contains("frequency_hz"), "{e}");
}

#[test]
fn the_driver_serves_as_a_trait_object() {
    let mock = MockUr::start(Handshake::Normal);
    let mut ur = UrArm::connect(mock.config(), limits()).unwrap();
    let arm: &mut dyn Arm<Error = UrError> = &mut ur;
    assert!(arm.state().unwrap().fault.is_none());
    arm.send(&Command::Stop).unwrap();
    assert_eq!(mock.line(), "stopl(2.000000)\n");
}
