//! `ekf::Gaussian<6>` through arbitrary sequences of `predict`, `update_joseph` (1-, 3- and 6-D
//! measurements) and `update_information` (batches of 0–8 point measurements).
//!
//! Inputs respect each method's documented preconditions where the method leaves them to the
//! caller (process noise `Q` and measurement noise `R` positive semi-definite, built as `A·Aᵀ` of
//! arbitrary `A`), and are arbitrary where the method promises to check them (the initial
//! covariance in `Gaussian::new`, the point covariances of `update_information`, every
//! non-finite value).
//!
//! Invariants: after every success the mean is finite and the covariance symmetric (relative
//! tolerance) and positive semi-definite (smallest eigenvalue ≥ −1e-6·trace), and the report's
//! NIS and log-likelihood are finite with NIS ≥ 0; after every error the state is bit-for-bit
//! unchanged.

#![no_main]

use ipercept_fuzz::{check_covariance_from, matrix_bits, Bytes};
use kinematics_core::ekf::{EkfError, Gaussian, PointMeasurement};
use libfuzzer_sys::fuzz_target;
use nalgebra::{SMatrix, SVector};
use std::fmt;

const N: usize = 6;
const MAX_OPS: usize = 32;
const MAX_POINTS: usize = 8;

fuzz_target!(|data: &[u8]| run(data));

/// One operation and its inputs, so that a failure prints a complete reproducer.
#[derive(Debug)]
enum Op {
    Predict {
        predicted_mean: SVector<f64, N>,
        f: SMatrix<f64, N, N>,
        q: SMatrix<f64, N, N>,
    },
    Joseph1(Joseph<1>),
    Joseph3(Joseph<3>),
    Joseph6(Joseph<6>),
    Information(Vec<PointMeasurement<N>>),
}

#[derive(Debug)]
struct Joseph<const M: usize> {
    innovation: SVector<f64, M>,
    h: SMatrix<f64, M, N>,
    r: SMatrix<f64, M, M>,
}

impl<const M: usize> Joseph<M> {
    fn decode(b: &mut Bytes<'_>) -> Self {
        let innovation = b.matrix(1.0);
        let h = b.matrix(2.0);
        let s = b.tame(0.0, 1.0);
        Self {
            innovation,
            h,
            r: b.psd(s),
        }
    }

    fn apply(&self, g: &mut Gaussian<N>) -> Result<(f64, f64), EkfError> {
        g.update_joseph(&self.innovation, &self.h, &self.r)
            .map(|rep| (rep.nis, rep.log_likelihood))
    }
}

impl Op {
    fn decode(b: &mut Bytes<'_>, g: &Gaussian<N>) -> Self {
        match b.u8() % 5 {
            0 => {
                let f: SMatrix<f64, N, N> = if b.bool() {
                    SMatrix::identity() + b.matrix::<N, N>(0.2)
                } else {
                    b.matrix(3.0)
                };
                let predicted_mean = if b.bool() { f * g.mean } else { b.matrix(5.0) };
                let s = b.tame(0.0, 0.5);
                Op::Predict {
                    predicted_mean,
                    f,
                    q: b.psd(s),
                }
            }
            1 => Op::Joseph1(Joseph::decode(b)),
            2 => Op::Joseph3(Joseph::decode(b)),
            3 => Op::Joseph6(Joseph::decode(b)),
            _ => {
                let count = b.below_or_eq(MAX_POINTS);
                Op::Information(
                    (0..count)
                        .map(|_| {
                            let s = b.tame(0.0, 0.5);
                            PointMeasurement {
                                innovation: b.vec3(1.0),
                                jacobian: b.matrix(2.0),
                                cov: b.covariance_or_garbage(s),
                            }
                        })
                        .collect(),
                )
            }
        }
    }

    /// Applies the operation; on success returns the report's NIS and log-likelihood (zeros for
    /// a prediction).
    fn apply(&self, g: &mut Gaussian<N>) -> Result<(f64, f64), EkfError> {
        match self {
            Op::Predict {
                predicted_mean,
                f,
                q,
            } => g.predict(*predicted_mean, f, q).map(|()| (0.0, 0.0)),
            Op::Joseph1(j) => j.apply(g),
            Op::Joseph3(j) => j.apply(g),
            Op::Joseph6(j) => j.apply(g),
            Op::Information(points) => g.update_information(points.iter().copied()).map(|rep| {
                assert_eq!(rep.count, points.len(), "count of {points:?}");
                (rep.nis, rep.log_likelihood)
            }),
        }
    }
}

fn state_bits(g: &Gaussian<N>) -> Vec<u64> {
    let mut v = matrix_bits(&g.mean);
    v.extend(matrix_bits(&g.cov));
    v
}

fn check_state(g: &Gaussian<N>, input_trace: f64, context: &dyn fmt::Display) {
    assert!(
        g.mean.iter().all(|x| x.is_finite()),
        "{context}: mean not finite: {g:?}"
    );
    if let Err(v) = check_covariance_from(&g.cov, input_trace) {
        panic!("{context}\nresult: covariance violates {v:?}: {g:?}");
    }
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let mean: SVector<f64, N> = b.matrix(5.0);
    let scale = b.tame(0.0, 2.0);
    let cov: SMatrix<f64, N, N> = b.covariance_or_garbage(scale);
    let Ok(mut g) = Gaussian::new(mean, cov) else {
        return;
    };
    check_state(&g, 0.0, &format_args!("Gaussian::new({mean:?}, {cov:?})"));

    // Rounding is relative to the largest covariance the run has seen: noise left by a large
    // state stays when the state shrinks.
    let mut max_trace = g.cov.trace();
    for index in 0..MAX_OPS {
        if !b.has_more() {
            break;
        }
        let op = Op::decode(&mut b, &g);
        let before = g;
        let before_bits = state_bits(&g);
        let context = format_args!("op {index}: {op:?}\nstate before: {before:?}");
        match op.apply(&mut g) {
            Ok((nis, log_likelihood)) => {
                max_trace = max_trace.max(g.cov.trace()).max(before.cov.trace());
                check_state(&g, max_trace, &context);
                assert!(nis.is_finite() && nis >= 0.0, "{context}\nNIS {nis}");
                assert!(
                    log_likelihood.is_finite(),
                    "{context}\nlog-likelihood {log_likelihood}"
                );
                if matches!(&op, Op::Information(p) if p.is_empty()) {
                    assert_eq!(state_bits(&g), before_bits, "{context}\nempty batch moved");
                }
            }
            Err(e) => assert_eq!(
                state_bits(&g),
                before_bits,
                "{context}\nerror {e:?} changed the state"
            ),
        }
    }
}
