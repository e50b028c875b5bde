//! `RigidBodyFilter::step` over arbitrary sequences of time steps, feature sets (0–64 features
//! with arbitrary births, current positions and covariances) and optional external predictions.
//!
//! Invariants after every step:
//! - on success: pose, velocity and covariance are finite, the rotation is orthonormal, the
//!   12×12 covariance is symmetric (relative tolerance) and positive semi-definite (smallest
//!   eigenvalue ≥ −1e-6·trace), the inlier mask holds exactly `report.inliers` entries, and the
//!   report's numbers are finite;
//! - on error: the state is bit-for-bit unchanged and the inlier mask is all `false` (except for a
//!   mask of the wrong length, which is not touched); an invalid `dt` is reported as such.

#![no_main]

use ipercept_fuzz::{
    all_finite, check_covariance, check_covariance_from, matrix_bits, pose_bits, rotation_error,
    Bytes, Mode, ROTATION_TOL,
};
use kinematics_core::rigid_body::{
    BodyState, FeatureNoise, FeatureObservation, RigidBodyError, RigidBodyFilter, RigidBodyParams,
};
use kinematics_core::se3::{Se3, Twist};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Vector3};
use std::fmt;

const MAX_STEPS: usize = 24;
const MAX_FEATURES: usize = 64;

fuzz_target!(|data: &[u8]| run(data));

fn params(b: &mut Bytes<'_>) -> RigidBodyParams {
    if b.bool() {
        return RigidBodyParams::default();
    }
    RigidBodyParams {
        angular_accel_psd: b.tame(0.0, 20.0),
        linear_accel_psd: b.tame(0.0, 5.0),
        stop_velocity_std: [b.tame(0.0, 1.0), b.tame(0.0, 0.5)],
        gate_chi2: b.tame(0.0, 100.0),
        min_inliers: b.below_or_eq(8),
        selection_features: b.below_or_eq(64),
        moving_chi2: b.tame(0.0, 50.0),
    }
}

fn initial_state(b: &mut Bytes<'_>, pivot: &Vector3<f64>) -> BodyState {
    if b.bool() {
        return BodyState::at_rest(pivot, [b.f64_in(0.0, 2.0), b.f64_in(0.0, 1.0)]);
    }
    let scale = b.tame(0.0, 0.3);
    BodyState {
        pose: b.pose(1.0),
        velocity: b.twist(2.0, 1.0),
        cov: b.psd(scale),
    }
}

fn state_bits(s: &BodyState) -> Vec<u64> {
    let mut v = pose_bits(&s.pose);
    v.extend(matrix_bits(&s.velocity.to_vector()));
    v.extend(matrix_bits(&s.cov));
    v
}

/// Everything one step was given, printed only when a check fails: a ready-made reproducer.
struct Step<'a> {
    index: usize,
    params: &'a RigidBodyParams,
    before: &'a BodyState,
    dt: f64,
    external: Option<&'a BodyState>,
    features: &'a [FeatureObservation],
    mask_len: usize,
}

impl fmt::Display for Step<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "step {} with {:?}\nstate before: {:?}\ndt_secs: {:?}\nexternal: {:?}\nmask length: {}\nfeatures ({}): {:?}\n",
            self.index,
            self.params,
            self.before,
            self.dt,
            self.external,
            self.mask_len,
            self.features.len(),
            self.features
        )
    }
}

fn check_state(s: &BodyState, input_trace: f64, context: &dyn fmt::Display) {
    assert!(s.is_finite(), "{context}: non-finite state {s:?}");
    let r = rotation_error(&s.pose);
    assert!(r <= ROTATION_TOL, "{context}: rotation off by {r:e}: {s:?}");
    if let Err(v) = check_covariance_from(&s.cov, input_trace) {
        panic!("{context}: covariance violates {v:?}: {s:?}");
    }
}

fn feature_cov(b: &mut Bytes<'_>, depth_m: f64) -> Matrix3<f64> {
    match b.u8() % 4 {
        0 => Matrix3::zeros(),
        1 => b.covariance_or_garbage(0.02),
        _ => FeatureNoise::default().covariance(depth_m, b.f64_in(0.0, 1.0)),
    }
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let params = params(&mut b);
    let pivot = Vector3::new(b.tame(-1.0, 1.0), b.tame(-1.0, 1.0), b.tame(0.2, 4.0));
    let initial = initial_state(&mut b, &pivot);
    let filter = RigidBodyFilter::new(params, initial, pivot);
    assert_eq!(
        filter.is_ok(),
        initial.is_finite() && pivot.iter().all(|x| x.is_finite()),
        "new() must reject exactly the non-finite states"
    );
    let Ok(mut filter) = filter else { return };
    // The invariants are about keeping a valid state valid.
    if check_covariance(&initial.cov).is_err() || rotation_error(&initial.pose) > ROTATION_TOL {
        return;
    }

    let birth_count = b.below_or_eq(MAX_FEATURES);
    let births: Vec<Vector3<f64>> = (0..birth_count)
        .map(|_| Vector3::new(b.f64_in(-0.5, 0.5), b.f64_in(-0.5, 0.5), b.f64_in(0.3, 3.0)))
        .collect();
    // The ground truth the tame features follow, so that updates actually happen.
    let mut truth = Se3::IDENTITY;
    let mut features = Vec::with_capacity(MAX_FEATURES);
    let mut mask = Vec::with_capacity(MAX_FEATURES + 1);

    let mut max_trace = initial.cov.trace();
    for step in 0..MAX_STEPS {
        if !b.has_more() {
            break;
        }
        let dt = match b.u8() % 8 {
            0 => 0.0,
            1 => b.raw_f64(),
            _ => b.f64_in(0.0, 0.1),
        };
        truth = Se3::exp(&b.twist(0.3, 0.05)) * truth;

        features.clear();
        let count = b.below_or_eq(birth_count);
        for birth in births.iter().take(count) {
            let birth_cov = match b.u8() % 4 {
                0 => feature_cov(&mut b, birth.z),
                _ => Matrix3::zeros(),
            };
            let mut current = truth.transform_point(birth) + b.vec3(0.003);
            if b.u8() < 24 {
                current += b.vec3(0.5); // outlier
            }
            features.push(FeatureObservation {
                birth: *birth,
                birth_cov,
                current,
                cov: feature_cov(&mut b, current.z),
            });
        }

        let external = match b.u8() % 4 {
            0 => Some(BodyState {
                pose: if b.bool() { truth } else { b.pose(1.0) },
                velocity: b.twist(2.0, 1.0),
                cov: b.covariance_or_garbage(0.05),
            }),
            1 if b.mode() != Mode::Raw => Some(BodyState {
                pose: Se3::exp(&Twist::new(b.vec3(0.01), b.vec3(0.005))) * truth,
                velocity: b.twist(0.5, 0.2),
                cov: b.psd(0.01),
            }),
            _ => None,
        };

        let bad_mask = b.u8() == 255;
        mask.clear();
        mask.resize(features.len() + usize::from(bad_mask), true);

        let before = *filter.state();
        max_trace = max_trace.max(before.cov.trace());
        let before_bits = state_bits(&before);
        let mask_len = mask.len();
        let result = filter.step(dt, external.as_ref(), &features, &mut mask);
        let context = Step {
            index: step,
            params: &params,
            before: &before,
            dt,
            external: external.as_ref(),
            features: &features,
            mask_len,
        };
        match result {
            Ok(report) => {
                assert!(!bad_mask, "{context}: wrong mask length accepted");
                assert!(
                    dt.is_finite() && dt >= 0.0,
                    "{context}: invalid dt accepted"
                );
                // Rounding is relative to the largest covariance the run has seen.
                max_trace = max_trace
                    .max(external.as_ref().map_or(0.0, |e| e.cov.trace()))
                    .max(before.cov.trace())
                    .max(filter.state().cov.trace());
                check_state(filter.state(), max_trace, &context);
                let used = mask.iter().filter(|&&m| m).count();
                assert_eq!(
                    used, report.inliers,
                    "{context}: mask disagrees with report"
                );
                assert!(
                    report.inliers >= params.min_inliers,
                    "{context}: {report:?}"
                );
                assert!(
                    report.nis.is_finite() && report.nis >= 0.0,
                    "{context}: NIS {report:?}"
                );
                assert!(report.score.is_finite(), "{context}: score {report:?}");
                if let Some((pose, cov)) = report.frame_pose {
                    assert!(
                        pose.is_finite() && all_finite(&cov),
                        "{context}: frame pose {report:?}"
                    );
                }
            }
            Err(e) => {
                assert_eq!(
                    state_bits(filter.state()),
                    before_bits,
                    "{context}: error {e:?} changed the state"
                );
                match e {
                    RigidBodyError::MaskLength { .. } => assert!(bad_mask, "{context}: {e:?}"),
                    _ => assert!(mask.iter().all(|&m| !m), "{context}: mask set on {e:?}"),
                }
                if !bad_mask && !(dt.is_finite() && dt >= 0.0) {
                    assert!(
                        matches!(e, RigidBodyError::InvalidDt { .. }),
                        "{context}: {e:?}"
                    );
                }
            }
        }
        // Read-only queries must not panic and give finite answers where they answer.
        if let Some(f) = features.first() {
            if let Some(d2) = filter.mahalanobis_sq(f) {
                assert!(d2.is_finite(), "{context}: Mahalanobis {d2}");
            }
        }
    }
}
