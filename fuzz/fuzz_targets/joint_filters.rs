//! `JointPair::step` (the four joint filters and the evidence-based selection) over arbitrary
//! sequences of time steps and relative motions: poses from arbitrary twists through `Se3::exp`,
//! from simulated joints, or from `RelativeMotion::between`, with covariances `A·Aᵀ` of arbitrary
//! `A` or raw arbitrary values.
//!
//! Invariants after construction and after every step:
//! - `probabilities()` are finite, in `[0, 1]` and sum to 1 within 1e-9;
//! - the estimates of all four kinds are finite: axis (unit length), axis covariance, point, point
//!   covariance, value, rate, `value_std` and the std accessors;
//! - a successful step returns `probabilities()` and counts one frame;
//! - a failed step leaves the pair unchanged (compared with a clone taken before);
//! - an invalid `dt` is reported as such, by `step` and by `predict`.

#![no_main]

use ipercept_fuzz::{all_finite, Bytes};
use kinematics_core::joints::{
    JointError, JointKind, JointPair, JointParams, RelativeMotion, SelectionParams,
};
use kinematics_core::se3::{Se3, Twist};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix6, Vector3};
use std::fmt;

const MAX_STEPS: usize = 48;
const PROBABILITY_SUM_TOL: f64 = 1e-9;
const UNIT_TOL: f64 = 1e-6;

fuzz_target!(|data: &[u8]| run(data));

fn joint_params(b: &mut Bytes<'_>) -> JointParams {
    if b.bool() {
        return JointParams::default();
    }
    JointParams {
        revolute_accel_psd: b.tame(0.0, 20.0),
        prismatic_accel_psd: b.tame(0.0, 5.0),
        free_accel_psd: [b.tame(0.0, 20.0), b.tame(0.0, 5.0)],
        axis_walk_psd: b.tame(0.0, 1e-3),
        point_walk_psd: b.tame(0.0, 1e-3),
        rigid_walk_psd: [b.tame(0.0, 1e-3), b.tame(0.0, 1e-3)],
        rigid_prior_std: [b.tame(0.0, 0.1), b.tame(0.0, 0.05)],
        slack_std: [b.tame(0.0, 0.01), b.tame(0.0, 0.005)],
        init_sigmas: b.tame(0.0, 20.0),
        init_min_angle_rad: b.tame(0.0, 0.5),
        init_min_translation_m: b.tame(0.0, 0.1),
        init_inflation: b.tame(0.0, 10.0),
        rate_prior_std: b.tame(0.0, 5.0),
        point_along_axis_std_m: b.tame(0.0, 5.0),
    }
}

fn selection_params(b: &mut Bytes<'_>) -> SelectionParams {
    if b.bool() {
        return SelectionParams::default();
    }
    SelectionParams {
        prior: [
            b.tame(0.0, 1.0),
            b.tame(0.0, 1.0),
            b.tame(0.0, 1.0),
            b.tame(0.0, 1.0),
        ],
        outlier_nats: b.tame(0.0, 100.0),
        forgetting: b.tame(0.0, 1.0),
    }
}

/// The simulated mechanism the tame measurements follow.
enum Truth {
    Rigid,
    Prismatic(Vector3<f64>),
    Revolute(Vector3<f64>, Vector3<f64>),
    Free,
}

fn unit(b: &mut Bytes<'_>) -> Vector3<f64> {
    let v = b.vec3(1.0);
    let n = v.norm();
    if n.is_finite() && n > 1e-3 {
        v / n
    } else {
        Vector3::y()
    }
}

/// Everything one step was given, printed only when a check fails: a ready-made reproducer.
struct Step<'a> {
    index: usize,
    before: &'a JointPair,
    dt: f64,
    motion: &'a RelativeMotion,
}

impl fmt::Display for Step<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "step {}\npair before: {:?}\ndt_secs: {:?}\nmotion: {:?}\n",
            self.index, self.before, self.dt, self.motion
        )
    }
}

fn check_pair(pair: &JointPair, context: &dyn fmt::Display) {
    let p = pair.probabilities();
    assert!(
        p.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)),
        "{context}: probabilities {p:?}, evidence {:?}",
        pair.log_evidence()
    );
    let sum: f64 = p.iter().sum();
    assert!(
        (sum - 1.0).abs() <= PROBABILITY_SUM_TOL,
        "{context}: probabilities sum to {sum}: {p:?}"
    );
    let _ = pair.most_likely();
    for kind in JointKind::ALL {
        let e = pair.estimate(kind);
        assert_eq!(e.kind, kind, "{context}");
        let bad = |what: &str| -> ! { panic!("{context}: {kind} {what} not finite: {e:?}") };
        if let Some(o) = e.axis {
            if !all_finite(&o) {
                bad("axis");
            }
            assert!(
                (o.norm() - 1.0).abs() <= UNIT_TOL,
                "{context}: {kind} axis not unit: {e:?}"
            );
            match e.azimuth_elevation() {
                Some((a, el)) if a.is_finite() && el.is_finite() => {}
                _ => bad("azimuth/elevation"),
            }
        }
        if let Some((c, basis)) = e.axis_cov {
            if !(all_finite(&c) && basis.iter().all(all_finite)) {
                bad("axis covariance");
            }
            if !e.axis_std_deg().is_some_and(f64::is_finite) {
                bad("axis_std_deg");
            }
        }
        if let Some(q) = e.point {
            if !all_finite(&q) {
                bad("point");
            }
        }
        if let Some(c) = e.point_cov {
            if !all_finite(&c) {
                bad("point covariance");
            }
            // Only with a finite matrix: the eigen-solver behind it has no iteration cap.
            if !e.point_std_m().is_some_and(f64::is_finite) {
                bad("point_std_m");
            }
        }
        if !e.value.is_finite() {
            bad("value");
        }
        if !(e.value_std.is_finite() && e.value_std >= 0.0) {
            bad("value_std");
        }
        if !e.rate.is_finite() {
            bad("rate");
        }
    }
}

fn measurement(b: &mut Bytes<'_>, truth: &Truth, q: f64) -> RelativeMotion {
    let cov: Matrix6<f64> = match b.u8() % 4 {
        0 => b.covariance_or_garbage(0.01),
        _ => {
            let s = b.tame(0.0, 0.01);
            b.psd(s)
        }
    };
    let pose = match b.u8() % 8 {
        0 => b.pose(1.0),
        _ => {
            let exact = match truth {
                Truth::Rigid => Se3::IDENTITY,
                Truth::Prismatic(o) => Se3::from_translation(o * q),
                Truth::Revolute(o, p) => {
                    let w = o * q;
                    Se3::exp(&Twist::new(w, p.cross(&w)))
                }
                Truth::Free => Se3::exp(&b.twist(1.0, 0.5)),
            };
            Se3::exp(&b.twist(0.002, 0.001)) * exact
        }
    };
    if b.u8().is_multiple_of(4) {
        // Through `between`, with a moving parent.
        let parent = b.pose(1.0);
        let parent_cov: Matrix6<f64> = b.psd(0.01);
        RelativeMotion::between(&parent, &parent_cov, &(parent * pose), &cov)
    } else {
        RelativeMotion { pose, cov }
    }
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let params = joint_params(&mut b);
    let selection = selection_params(&mut b);
    let reference = b.vec3(2.0);
    let mut pair = JointPair::new(params, selection, reference);
    check_pair(
        &pair,
        &format_args!("new({params:?}, {selection:?}, {reference:?})"),
    );

    let truth = match b.u8() % 4 {
        0 => Truth::Rigid,
        1 => Truth::Prismatic(unit(&mut b)),
        2 => Truth::Revolute(unit(&mut b), b.vec3(1.0)),
        _ => Truth::Free,
    };
    let mut q = 0.0;
    for step in 0..MAX_STEPS {
        if !b.has_more() {
            break;
        }
        let dt = match b.u8() % 8 {
            0 => 0.0,
            1 => b.raw_f64(),
            _ => b.f64_in(0.0, 0.1),
        };
        q += b.f64_in(-0.02, 0.08);
        let m = measurement(&mut b, &truth, q);
        let before = pair;
        let context = Step {
            index: step,
            before: &before,
            dt,
            motion: &m,
        };
        match pair.step(dt, &m) {
            Ok(p) => {
                assert!(
                    dt.is_finite() && dt >= 0.0,
                    "{context}: invalid dt accepted"
                );
                assert!(m.is_finite(), "{context}: non-finite measurement accepted");
                assert_eq!(p, pair.probabilities(), "{context}");
                assert_eq!(pair.frames(), before.frames() + 1, "{context}");
            }
            Err(e) => {
                // `==` fails on a NaN inside an unchanged state; the Debug text does not.
                assert!(
                    pair == before || format!("{pair:?}") == format!("{before:?}"),
                    "{context}: error {e:?} changed the pair"
                );
                if !(dt.is_finite() && dt >= 0.0) {
                    assert!(
                        matches!(e, JointError::InvalidDt { .. }),
                        "{context}: {e:?}"
                    );
                }
            }
        }
        check_pair(&pair, &format_args!("{context}pair after: {pair:?}\n"));
        let horizon = b.f64_in(0.0, 0.1);
        for kind in JointKind::ALL {
            let r = pair.predict(kind, horizon);
            assert_eq!(
                r.is_ok(),
                horizon.is_finite() && horizon >= 0.0,
                "{context}: predict({kind}, {horizon:e}) = {r:?}"
            );
        }
    }
}
