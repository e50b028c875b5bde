//! The safety envelope: unit cases, and property tests that no input sequence (NaN, ±∞ and
//! huge values included) makes it emit a command outside the envelope, and that a command
//! inside passes unchanged.

// Test helpers outside #[test] functions unwrap too: a failure is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_arm::envelope::{Envelope, EnvelopeError, EnvelopeLimits, Refusal, SPEED_TOL};
use ipercept_arm::{ArmState, CartesianVelocity, Command, Wrench};
use kinematics_core::se3::{so3_exp, Se3};
use nalgebra::Vector3;
use proptest::prelude::*;

/// The check below allows the envelope's own tolerance plus float noise.
const TOL: f64 = SPEED_TOL * 1.01 + 1e-15;

fn limits() -> EnvelopeLimits {
    EnvelopeLimits::with_box([-0.5, -0.5, 0.0], [0.5, 0.5, 0.8])
}

fn state_at(p: [f64; 3], v: CartesianVelocity, force: Option<[f64; 3]>) -> ArmState {
    ArmState {
        time_secs: 0.0,
        base_from_tool: Se3::from_translation(Vector3::from(p)),
        velocity: v,
        wrench: force.map(|f| Wrench {
            force: Vector3::from(f),
            torque: Vector3::zeros(),
        }),
        fault: None,
    }
}

fn lin(x: f64, y: f64, z: f64) -> CartesianVelocity {
    CartesianVelocity::linear(Vector3::new(x, y, z))
}

fn velocity_of(c: Command) -> CartesianVelocity {
    match c {
        Command::Velocity(v) => v,
        other => panic!("expected a velocity command, got {other:?}"),
    }
}

/// The fastest speed towards a wall `d` ahead that can be held for the horizon `h` and then
/// braked to rest before the wall at `b` per axis: the positive root of `v h + v²/(2b) = d`.
fn stopping_speed(d: f64, h: f64, b: f64) -> f64 {
    b * (-h + (h * h + 2.0 * d / b).sqrt())
}

/// The envelope's per-axis braking: its acceleration limit shared by three axes.
fn braking(l: &EnvelopeLimits) -> f64 {
    l.max_accel_m_s2 / 3f64.sqrt()
}

#[test]
fn a_request_towards_a_wall_is_cut_at_the_wall_and_the_rest_kept() {
    let l = limits();
    let mut e = Envelope::new(l).unwrap();
    // 1 mm from the +x wall: held for the 0.1 s horizon and braked at 1/√3 m/s², about
    // 0.0093 m/s towards it.
    let s = state_at([0.499, 0.0, 0.4], CartesianVelocity::ZERO, None);
    let v = velocity_of(
        e.filter(&s, &Command::Velocity(lin(0.02, 0.01, 0.0)))
            .unwrap(),
    );
    let cut = stopping_speed(0.001, l.horizon_secs, braking(&l));
    assert!((cut - 0.00926).abs() < 1e-5, "{cut}");
    assert!((v.linear.x - cut).abs() < 1e-6, "{v:?}");
    assert!((v.linear.y - 0.01).abs() < 1e-6, "{v:?}");
    assert!(v.linear.z.abs() < 1e-6);
}

#[test]
fn a_request_over_the_speed_limit_keeps_its_direction() {
    let mut e = Envelope::new(limits()).unwrap();
    // Previous command already at the limit along x (measured velocity), so the acceleration
    // limit does not bind.
    let s = state_at([0.0, 0.0, 0.4], lin(0.25, 0.0, 0.0), None);
    let v = velocity_of(
        e.filter(&s, &Command::Velocity(lin(1e300, 0.0, 0.0)))
            .unwrap(),
    );
    assert_eq!(v.linear, Vector3::new(0.25, 0.0, 0.0));
}

#[test]
fn the_acceleration_limit_binds_relative_to_the_previous_command() {
    let l = limits();
    let mut e = Envelope::new(l).unwrap();
    let s = state_at([0.0, 0.0, 0.4], CartesianVelocity::ZERO, None);
    let step = l.max_accel_m_s2 * l.period_secs;
    let mut expected = 0.0;
    for _ in 0..3 {
        let v = velocity_of(
            e.filter(&s, &Command::Velocity(lin(0.2, 0.0, 0.0)))
                .unwrap(),
        );
        expected += step;
        assert!(
            (v.linear.x - expected).abs() < 1e-6,
            "{} vs {expected}",
            v.linear.x
        );
    }
    // A stop resets the reference to rest.
    assert_eq!(e.filter(&s, &Command::Stop).unwrap(), Command::Stop);
    let v = velocity_of(
        e.filter(&s, &Command::Velocity(lin(0.2, 0.0, 0.0)))
            .unwrap(),
    );
    assert!((v.linear.x - step).abs() < 1e-6);
}

#[test]
fn above_the_force_limit_only_motion_away_from_the_contact_is_allowed() {
    let mut e = Envelope::new(limits()).unwrap();
    // A contact on the +x side pushes the tool towards -x with 50 N (limit 30 N).
    let s = state_at(
        [0.0, 0.0, 0.4],
        CartesianVelocity::ZERO,
        Some([-50.0, 0.0, 0.0]),
    );
    let v = velocity_of(
        e.filter(&s, &Command::Velocity(lin(0.02, 0.02, 0.0)))
            .unwrap(),
    );
    assert!(v.linear.x <= 1e-9 && v.linear.x > -1e-6, "{v:?}");
    assert!((v.linear.y - 0.02).abs() < 1e-6);
    // Backing off is allowed as asked.
    let away = lin(-0.02, 0.0, 0.0);
    assert_eq!(
        e.filter(&s, &Command::Velocity(away)).unwrap(),
        Command::Velocity(away)
    );
    // Below the limit, pushing is allowed.
    let soft = state_at(
        [0.0, 0.0, 0.4],
        CartesianVelocity::ZERO,
        Some([-10.0, 0.0, 0.0]),
    );
    let mut e = Envelope::new(limits()).unwrap();
    let push = lin(0.02, 0.0, 0.0);
    assert_eq!(
        e.filter(&soft, &Command::Velocity(push)).unwrap(),
        Command::Velocity(push)
    );
}

#[test]
fn an_arm_that_cannot_slow_down_in_time_is_refused_and_the_reference_becomes_rest() {
    let mut e = Envelope::new(limits()).unwrap();
    // At the +x wall while moving towards it at 0.25 m/s: it cannot stop within one period.
    let s = state_at([0.5, 0.0, 0.4], lin(0.25, 0.0, 0.0), None);
    let r = e.filter(&s, &Command::Velocity(lin(0.25, 0.0, 0.0)));
    assert!(matches!(r, Err(Refusal::Infeasible(_))), "{r:?}");
    let rest = state_at([0.5, 0.0, 0.4], CartesianVelocity::ZERO, None);
    let back = lin(-0.01, 0.0, 0.0);
    assert_eq!(
        e.filter(&rest, &Command::Velocity(back)).unwrap(),
        Command::Velocity(back)
    );
}

#[test]
fn non_finite_requests_and_states_are_refused_naming_what() {
    let mut e = Envelope::new(limits()).unwrap();
    let s = state_at([0.0, 0.0, 0.4], CartesianVelocity::ZERO, None);
    assert_eq!(
        e.filter(&s, &Command::Velocity(lin(f64::NAN, 0.0, 0.0))),
        Err(Refusal::NonFiniteCommand("linear velocity"))
    );
    let bad = state_at([f64::INFINITY, 0.0, 0.4], CartesianVelocity::ZERO, None);
    assert_eq!(
        e.filter(&bad, &Command::Velocity(lin(0.0, 0.0, 0.0))),
        Err(Refusal::NonFiniteState("tool position"))
    );
    let nan_force = state_at(
        [0.0, 0.0, 0.4],
        CartesianVelocity::ZERO,
        Some([f64::NAN, 0.0, 0.0]),
    );
    assert_eq!(
        e.filter(&nan_force, &Command::Velocity(lin(0.0, 0.0, 0.0))),
        Err(Refusal::NonFiniteState("force"))
    );
    let pose = Command::Pose {
        base_from_tool: Se3::from_translation(Vector3::new(0.1, 0.0, 0.4)),
        speed_m_s: -1.0,
        accel_m_s2: 1.0,
    };
    assert_eq!(
        e.filter(&s, &pose),
        Err(Refusal::NotPositive {
            field: "speed_m_s",
            value: -1.0
        })
    );
    assert!(e
        .filter(&s, &pose)
        .unwrap_err()
        .to_string()
        .contains("speed_m_s"));
}

#[test]
fn a_pose_target_outside_the_box_is_clamped_and_its_speed_limited() {
    let mut e = Envelope::new(limits()).unwrap();
    let s = state_at([0.0, 0.0, 0.4], CartesianVelocity::ZERO, None);
    let rotation = so3_exp(&Vector3::new(0.0, 0.3, 0.0));
    let out = e
        .filter(
            &s,
            &Command::Pose {
                base_from_tool: Se3::new(rotation, Vector3::new(2.0, -0.1, -1.0)),
                speed_m_s: 5.0,
                accel_m_s2: 0.5,
            },
        )
        .unwrap();
    let Command::Pose {
        base_from_tool,
        speed_m_s,
        accel_m_s2,
    } = out
    else {
        panic!("{out:?}")
    };
    assert_eq!(base_from_tool.translation, Vector3::new(0.5, -0.1, 0.0));
    assert_eq!(base_from_tool.rotation, rotation);
    assert_eq!((speed_m_s, accel_m_s2), (0.25, 0.5));
}

#[test]
fn invalid_limits_name_the_field() {
    let mut l = limits();
    l.max_speed_m_s = f64::NAN;
    let err = Envelope::new(l).unwrap_err();
    assert!(matches!(
        err,
        EnvelopeError::InvalidLimit {
            field: "max_speed_m_s",
            ..
        }
    ));
    assert!(err.to_string().contains("max_speed_m_s"));
    let mut l = limits();
    l.box_max_m[1] = l.box_min_m[1];
    assert!(matches!(
        Envelope::new(l),
        Err(EnvelopeError::EmptyBox { axis: 1, .. })
    ));
}

// ------------------------------------------------------------------------------------------
// Property tests, with a checker written independently of the envelope's code.

fn norm(v: &Vector3<f64>) -> f64 {
    v.norm()
}

/// Unit direction of a force above the limit (scaled first: a huge finite force overflows a
/// plain norm).
fn force_dir(l: &EnvelopeLimits, s: &ArmState) -> Option<Vector3<f64>> {
    let f = s.wrench?.force;
    let m = f.amax();
    if m == 0.0 {
        return None;
    }
    let u = f / m;
    (m * u.norm() > l.max_force_n).then(|| u / u.norm())
}

/// Whether an emitted command is inside the envelope; `reference` is the previous command
/// when known.
fn check(
    l: &EnvelopeLimits,
    s: &ArmState,
    reference: Option<&CartesianVelocity>,
    requested: &Command,
    emitted: &Command,
) -> Result<(), String> {
    let p = s.base_from_tool.translation;
    match emitted {
        Command::Stop => Ok(()),
        Command::Velocity(v) => {
            if !v.is_finite() {
                return Err("not finite".into());
            }
            for i in 0..3 {
                let (h, b) = (l.horizon_secs, braking(l));
                let ahead = if v.linear[i] > 0.0 {
                    l.box_max_m[i] - p[i]
                } else {
                    p[i] - l.box_min_m[i]
                };
                let limit = stopping_speed(ahead.max(0.0), h, b);
                if v.linear[i].abs() > limit * (1.0 + 1e-9) + TOL {
                    return Err(format!(
                        "axis {i}: {} m/s cannot stop within {ahead} m",
                        v.linear[i]
                    ));
                }
            }
            if norm(&v.linear) > l.max_speed_m_s + TOL {
                return Err(format!("speed {}", norm(&v.linear)));
            }
            if norm(&v.angular) > l.max_angular_speed_rad_s + TOL {
                return Err(format!("angular speed {}", norm(&v.angular)));
            }
            if let Some(r) = reference {
                let dv = norm(&(v.linear - r.linear));
                if dv > l.max_accel_m_s2 * l.period_secs + TOL {
                    return Err(format!("velocity step {dv}"));
                }
                let dw = norm(&(v.angular - r.angular));
                if dw > l.max_angular_accel_rad_s2 * l.period_secs + TOL {
                    return Err(format!("angular velocity step {dw}"));
                }
            }
            if let Some(n) = force_dir(l, s) {
                if n.dot(&v.linear) < -TOL {
                    return Err(format!("pushes into the force: {}", n.dot(&v.linear)));
                }
            }
            Ok(())
        }
        Command::Pose {
            base_from_tool,
            speed_m_s,
            accel_m_s2,
        } => {
            let Command::Pose {
                base_from_tool: asked,
                ..
            } = requested
            else {
                return Err("a pose for a non-pose request".into());
            };
            if base_from_tool.rotation != asked.rotation {
                return Err("orientation changed".into());
            }
            let x = base_from_tool.translation;
            if !x.iter().all(|c| c.is_finite()) {
                return Err("not finite".into());
            }
            for i in 0..3 {
                if x[i] < l.box_min_m[i] - TOL || x[i] > l.box_max_m[i] + TOL {
                    return Err(format!("target axis {i} outside the box: {}", x[i]));
                }
            }
            if !(*speed_m_s > 0.0 && *speed_m_s <= l.max_speed_m_s) {
                return Err(format!("speed {speed_m_s}"));
            }
            if !(*accel_m_s2 > 0.0 && *accel_m_s2 <= l.max_accel_m_s2) {
                return Err(format!("acceleration {accel_m_s2}"));
            }
            if let Some(n) = force_dir(l, s) {
                if n.dot(&(x - p)) < -TOL {
                    return Err("target further into the force".into());
                }
            }
            Ok(())
        }
    }
}

/// Mostly tame values, often NaN, ±∞, huge, or any bit pattern.
fn wild(scale: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        60 => -scale..scale,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop::num::f64::ANY,
        1 => -1e300..1e300f64,
        1 => Just(0.0),
    ]
}

fn vec3(scale: f64) -> impl Strategy<Value = Vector3<f64>> {
    [wild(scale), wild(scale), wild(scale)].prop_map(Vector3::from)
}

fn limits_strategy() -> impl Strategy<Value = EnvelopeLimits> {
    (
        [-1.0..0.0f64, -1.0..0.0, -1.0..0.0],
        [0.01..1.5f64, 0.01..1.5, 0.01..1.5],
        (0.01..2.0f64, 0.01..3.0f64),
        (0.1..10.0f64, 0.1..10.0f64),
        1.0..100.0f64,
        (0.001..0.1f64, 1.0..5.0f64),
    )
        .prop_map(|(lo, ext, (v, w), (a, alpha), f, (dt, k))| {
            let mut l =
                EnvelopeLimits::with_box(lo, [lo[0] + ext[0], lo[1] + ext[1], lo[2] + ext[2]]);
            l.max_speed_m_s = v;
            l.max_angular_speed_rad_s = w;
            l.max_accel_m_s2 = a;
            l.max_angular_accel_rad_s2 = alpha;
            l.max_force_n = f;
            l.period_secs = dt;
            l.horizon_secs = dt * k;
            l
        })
}

fn state_strategy() -> impl Strategy<Value = ArmState> {
    (
        vec3(1.5),
        vec3(0.5),
        vec3(0.5),
        prop::option::of(vec3(100.0)),
    )
        .prop_map(|(p, v, w, f)| ArmState {
            time_secs: 0.0,
            base_from_tool: Se3::from_translation(p),
            velocity: CartesianVelocity {
                linear: v,
                angular: w,
            },
            wrench: f.map(|force| Wrench {
                force,
                torque: Vector3::zeros(),
            }),
            fault: None,
        })
}

fn command_strategy() -> impl Strategy<Value = Command> {
    prop_oneof![
        6 => (vec3(1.0), vec3(1.0)).prop_map(|(linear, angular)| {
            Command::Velocity(CartesianVelocity { linear, angular })
        }),
        2 => (vec3(1.5), [-3.0..3.0f64, -3.0..3.0, -3.0..3.0], wild(1.0), wild(5.0)).prop_map(
            |(t, r, speed_m_s, accel_m_s2)| Command::Pose {
                base_from_tool: Se3::new(so3_exp(&Vector3::from(r)), t),
                speed_m_s,
                accel_m_s2,
            }
        ),
        1 => Just(Command::Stop),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn no_input_sequence_makes_it_emit_a_command_outside_the_envelope(
        l in limits_strategy(),
        steps in prop::collection::vec((state_strategy(), command_strategy()), 1..16),
    ) {
        let mut e = Envelope::new(l).unwrap();
        // The previous emitted velocity (`None` at start and after a pose: the measured
        // velocity is the reference then, checked when it is within the speed limits).
        let mut previous: Option<CartesianVelocity> = None;
        for (k, (state, request)) in steps.iter().enumerate() {
            let reference = previous.or_else(|| {
                let v = state.velocity;
                (v.is_finite()
                    && v.linear.norm() <= l.max_speed_m_s
                    && v.angular.norm() <= l.max_angular_speed_rad_s)
                    .then_some(v)
            });
            let out = e.filter(state, request);
            match &out {
                Ok(emitted) => {
                    if let Err(why) = check(&l, state, reference.as_ref(), request, emitted) {
                        return Err(TestCaseError::fail(format!(
                            "step {k}: {why}\nlimits {l:?}\nstate {state:?}\nrequest {request:?}\nemitted {emitted:?}"
                        )));
                    }
                    if *request == Command::Stop {
                        prop_assert_eq!(emitted, &Command::Stop);
                    }
                }
                Err(refusal) => {
                    prop_assert!(*request != Command::Stop, "a stop was refused: {}", refusal);
                    prop_assert!(!refusal.to_string().is_empty());
                }
            }
            previous = match out {
                Ok(Command::Velocity(v)) => Some(v),
                Ok(Command::Pose { .. }) => None,
                Ok(Command::Stop) | Err(_) => Some(CartesianVelocity::ZERO),
            };
        }
    }

    #[test]
    fn a_velocity_inside_the_envelope_passes_unchanged(
        l in limits_strategy(),
        at in [0.05..0.95f64, 0.05..0.95, 0.05..0.95],
        prev in [-1.0..1.0f64, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0],
        delta in [-1.0..1.0f64, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0, -1.0..1.0],
        contact in prop::option::of(0.0..1.0f64),
    ) {
        let p = Vector3::from_fn(|i, _| l.box_min_m[i] + at[i] * (l.box_max_m[i] - l.box_min_m[i]));
        let prev = CartesianVelocity {
            linear: Vector3::new(prev[0], prev[1], prev[2]) * (0.5 * l.max_speed_m_s / 3f64.sqrt()),
            angular: Vector3::new(prev[3], prev[4], prev[5]) * (0.5 * l.max_angular_speed_rad_s / 3f64.sqrt()),
        };
        let dv = l.max_accel_m_s2 * l.period_secs * 0.9 / 3f64.sqrt();
        let dw = l.max_angular_accel_rad_s2 * l.period_secs * 0.9 / 3f64.sqrt();
        let v = CartesianVelocity {
            linear: prev.linear + Vector3::new(delta[0], delta[1], delta[2]) * dv,
            angular: prev.angular + Vector3::new(delta[3], delta[4], delta[5]) * dw,
        };
        prop_assume!(v.linear.norm() < l.max_speed_m_s && v.angular.norm() < l.max_angular_speed_rad_s);
        // Every axis slow enough to stop before the wall it heads for.
        prop_assume!((0..3).all(|i| {
            let ahead = if v.linear[i] > 0.0 { l.box_max_m[i] - p[i] } else { p[i] - l.box_min_m[i] };
            v.linear[i].abs() < 0.999 * stopping_speed(ahead, l.horizon_secs, braking(&l))
        }));
        // A contact above the limit on the far side of the motion (the request backs off), or
        // a contact below the limit anywhere.
        let force = contact.map(|c| {
            if c < 0.5 {
                v.linear.try_normalize(1e-9).unwrap_or_else(Vector3::x) * (2.0 * l.max_force_n)
            } else {
                Vector3::new(-1.0, 0.5, 0.2) * (0.5 * l.max_force_n / 1.2)
            }
        });
        let state = ArmState {
            time_secs: 0.0,
            base_from_tool: Se3::from_translation(p),
            velocity: prev,
            wrench: force.map(|force| Wrench { force, torque: Vector3::zeros() }),
            fault: None,
        };
        let mut e = Envelope::new(l).unwrap();
        prop_assert_eq!(e.filter(&state, &Command::Velocity(v)), Ok(Command::Velocity(v)));
        // And the next command from there, within the limits again, passes too.
        let same = Command::Velocity(v);
        prop_assert_eq!(e.filter(&state, &same), Ok(same));
    }

    /// A tool commanded at a constant velocity, whatever its direction and size, is slowed
    /// down before the walls and stopped inside the box, without a single refusal: the arm
    /// follows every emitted command for a period (its measured velocity is the command).
    #[test]
    fn closing_in_on_the_walls_slows_down_and_is_never_refused(
        l in limits_strategy(),
        at in [0.05..0.95f64, 0.05..0.95, 0.05..0.95],
        dir in [-1.0..1.0f64, -1.0..1.0, -1.0..1.0],
        speed in 0.1..3.0f64,
    ) {
        let mut p = Vector3::from_fn(|i, _| l.box_min_m[i] + at[i] * (l.box_max_m[i] - l.box_min_m[i]));
        let request = Command::Velocity(lin(dir[0] * speed, dir[1] * speed, dir[2] * speed));
        let mut e = Envelope::new(l).unwrap();
        let mut v = CartesianVelocity::ZERO;
        let steps = (3.0 / l.period_secs).ceil() as usize;
        for k in 0..steps {
            let state = state_at(p.into(), v, None);
            let emitted = e.filter(&state, &request);
            prop_assert!(emitted.is_ok(), "step {}: {:?} at {} moving {:?}", k, emitted, p, v);
            let emitted = emitted.unwrap();
            prop_assert_eq!(check(&l, &state, Some(&v), &request, &emitted), Ok(()));
            v = velocity_of(emitted);
            p += v.linear * l.period_secs;
            for i in 0..3 {
                prop_assert!(
                    p[i] >= l.box_min_m[i] - 1e-9 && p[i] <= l.box_max_m[i] + 1e-9,
                    "step {}: left the box at {}", k, p
                );
            }
        }
    }

    #[test]
    fn a_pose_inside_the_envelope_passes_unchanged(
        l in limits_strategy(),
        at in [0.0..=1.0f64, 0.0..=1.0, 0.0..=1.0],
        r in [-3.0..3.0f64, -3.0..3.0, -3.0..3.0],
        speed in 0.01..1.0f64,
        accel in 0.01..1.0f64,
    ) {
        let x = Vector3::from_fn(|i, _| l.box_min_m[i] + at[i] * (l.box_max_m[i] - l.box_min_m[i]));
        let request = Command::Pose {
            base_from_tool: Se3::new(so3_exp(&Vector3::from(r)), x),
            speed_m_s: speed * l.max_speed_m_s,
            accel_m_s2: accel * l.max_accel_m_s2,
        };
        let state = state_at([0.0, 0.0, 0.0], CartesianVelocity::ZERO, None);
        let mut e = Envelope::new(l).unwrap();
        prop_assert_eq!(e.filter(&state, &request), Ok(request));
    }
}
