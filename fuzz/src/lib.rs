//! Shared pieces of the ipercept fuzz targets: a byte decoder that yields raw or bounded
//! ("tame") numbers, builders for rotations and covariances, and the invariant checks.
//!
//! Every target follows the same rule (STYLE.md): decode an input, drive one estimator through a
//! sequence of operations, and after every operation call a checker that panics on a violated
//! invariant. A panic is what libFuzzer reports as a crash.

use kinematics_core::se3::{Se3, Twist};
use nalgebra::{DMatrix, SMatrix, SymmetricEigen, Vector3};

/// Relative tolerance of the symmetry invariant: `|Pᵢⱼ − Pⱼᵢ| ≤ SYM_REL_TOL · √(|Pᵢᵢ| |Pⱼⱼ|)`.
pub const SYM_REL_TOL: f64 = 1e-9;
/// Positive semi-definiteness invariant: smallest eigenvalue `≥ −PSD_REL_TOL · trace`.
pub const PSD_REL_TOL: f64 = 1e-6;
/// Iteration cap of the eigen-solver used by the checks (it converges in a few dozen sweeps).
const EIGEN_MAX_ITER: usize = 10_000;

/// How the decoder turns bytes into numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Every `f64` is 8 raw bytes: any bit pattern, NaN and ±∞ included.
    Raw,
    /// Every `f64` is 2 bytes mapped into the range the caller asks for, so the estimators see
    /// plausible data and actually run their updates.
    Tame,
    /// Tame, but one value in sixteen is raw.
    Mixed,
}

/// A cursor over the fuzz input. Past the end it yields zeros, so every input decodes.
#[derive(Debug, Clone)]
pub struct Bytes<'a> {
    data: &'a [u8],
    mode: Mode,
}

impl<'a> Bytes<'a> {
    /// A decoder whose mode is taken from the first byte.
    #[must_use]
    pub fn new(data: &'a [u8]) -> Self {
        let mut b = Self {
            data,
            mode: Mode::Tame,
        };
        b.mode = match b.u8() % 4 {
            0 => Mode::Raw,
            1 => Mode::Mixed,
            _ => Mode::Tame,
        };
        b
    }

    /// The decoding mode.
    #[must_use]
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// `true` while unread bytes remain.
    #[must_use]
    pub fn has_more(&self) -> bool {
        !self.data.is_empty()
    }

    /// Next byte (0 past the end).
    pub fn u8(&mut self) -> u8 {
        match self.data.split_first() {
            Some((&b, rest)) => {
                self.data = rest;
                b
            }
            None => 0,
        }
    }

    /// Next two bytes, little-endian.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    /// A boolean from one byte.
    pub fn bool(&mut self) -> bool {
        self.u8() & 1 == 1
    }

    /// An integer in `0..=max`.
    pub fn below_or_eq(&mut self, max: usize) -> usize {
        usize::from(self.u8()) % (max + 1)
    }

    /// Eight raw bytes as an `f64`: any bit pattern.
    pub fn raw_f64(&mut self) -> f64 {
        let mut b = [0u8; 8];
        for x in &mut b {
            *x = self.u8();
        }
        f64::from_le_bytes(b)
    }

    /// A number in `[lo, hi]` whatever the mode: for parameters, which are configuration with a
    /// documented valid domain, not data.
    pub fn tame(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * f64::from(self.u16()) / f64::from(u16::MAX)
    }

    /// A number in `[lo, hi]` (tame), or any `f64` (raw); in mixed mode one in sixteen is raw.
    pub fn f64_in(&mut self, lo: f64, hi: f64) -> f64 {
        let raw = match self.mode {
            Mode::Raw => true,
            Mode::Tame => false,
            Mode::Mixed => self.u8() < 16,
        };
        if raw {
            self.raw_f64()
        } else {
            self.tame(lo, hi)
        }
    }

    /// A vector with components in `[-s, s]` (tame) or arbitrary (raw).
    pub fn vec3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(self.f64_in(-s, s), self.f64_in(-s, s), self.f64_in(-s, s))
    }

    /// A matrix with entries in `[-s, s]` (tame) or arbitrary (raw).
    pub fn matrix<const R: usize, const C: usize>(&mut self, s: f64) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|_, _| self.f64_in(-s, s))
    }

    /// A twist with angular part in `[-w, w]³` and linear part in `[-v, v]³` (tame).
    pub fn twist(&mut self, w: f64, v: f64) -> Twist {
        Twist::new(self.vec3(w), self.vec3(v))
    }

    /// A pose `exp(ξ)` of an arbitrary twist (tame: rotations up to ~π, translations up to `v`).
    pub fn pose(&mut self, v: f64) -> Se3 {
        Se3::exp(&self.twist(3.2, v))
    }

    /// A covariance built as `A·Aᵀ` from `A` with entries of size up to `s` (tame), plus, by
    /// choice, a scaled identity or a rank-deficient `A`: symmetric positive semi-definite by
    /// construction, up to rounding.
    pub fn psd<const N: usize>(&mut self, s: f64) -> SMatrix<f64, N, N> {
        let a: SMatrix<f64, N, N> = self.matrix(s);
        match self.u8() % 4 {
            // Rank one: a singular covariance.
            0 => {
                let c = a.column(0).into_owned();
                c * c.transpose()
            }
            1 => SMatrix::identity() * (s * self.f64_in(0.0, 1.0)).powi(2),
            _ => a * a.transpose(),
        }
    }

    /// Mostly [`Bytes::psd`]; when the byte says so, a matrix of arbitrary bit patterns (not
    /// necessarily finite), or of plausible size but neither symmetric nor definite, to test
    /// input validation.
    pub fn covariance_or_garbage<const N: usize>(&mut self, s: f64) -> SMatrix<f64, N, N> {
        match self.u8() {
            0..32 => SMatrix::from_fn(|_, _| self.raw_f64()),
            32..64 => SMatrix::from_fn(|_, _| self.f64_in(-s, s)),
            _ => self.psd(s),
        }
    }
}

/// Whether every entry is finite.
#[must_use]
pub fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|x| x.is_finite())
}

/// Why a covariance fails the invariants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CovViolation {
    /// An entry is NaN or infinite.
    NonFinite,
    /// Entries `(i, j)` and `(j, i)` differ by more than the relative tolerance.
    Asymmetric {
        /// Row.
        i: usize,
        /// Column.
        j: usize,
    },
    /// Smallest eigenvalue below `−PSD_REL_TOL · trace`.
    Indefinite {
        /// Smallest eigenvalue.
        min_eigenvalue: f64,
        /// Trace.
        trace: f64,
    },
}

/// Checks that `p` is finite, symmetric within [`SYM_REL_TOL`] (relative to the diagonal) and
/// positive semi-definite within [`PSD_REL_TOL`] (relative to the trace).
///
/// # Errors
///
/// The first violation found.
pub fn check_covariance<const N: usize>(p: &SMatrix<f64, N, N>) -> Result<(), CovViolation> {
    check_covariance_from(p, 0.0)
}

/// [`check_covariance`] for the result of an operation on a covariance whose trace was
/// `input_trace`: rounding in the operation is relative to the input's size, so negative
/// eigenvalues down to `−PSD_REL_TOL · max(trace, input_trace)` are rounding, not a violation
/// (a singular prior collapsed to ~1e-10 by an update keeps ~1e-16 of the prior's noise).
pub fn check_covariance_from<const N: usize>(
    p: &SMatrix<f64, N, N>,
    input_trace: f64,
) -> Result<(), CovViolation> {
    if !all_finite(p) {
        return Err(CovViolation::NonFinite);
    }
    for i in 0..N {
        for j in (i + 1)..N {
            let scale = (p[(i, i)].abs() * p[(j, j)].abs()).sqrt();
            if (p[(i, j)] - p[(j, i)]).abs() > SYM_REL_TOL * scale {
                return Err(CovViolation::Asymmetric { i, j });
            }
        }
    }
    let trace = p.trace();
    if trace < 0.0 {
        return Err(CovViolation::Indefinite {
            min_eigenvalue: f64::NAN,
            trace,
        });
    }
    // Scale to unit size first so that nothing over- or underflows.
    let norm = p.amax();
    if norm == 0.0 {
        return Ok(());
    }
    // λ_min ≥ −tol  ⟺  P + tol·I is positive semi-definite: test that with a Cholesky
    // factorisation (a positive margin keeps it strictly definite), which unlike an iterative
    // eigen-solver cannot fail to converge on subnormal or wildly scaled entries.
    // Divide before multiplying: with subnormal entries the product would underflow to zero.
    let tol = PSD_REL_TOL * (trace.abs().max(input_trace.abs()) / norm);
    let shifted = DMatrix::from_fn(N, N, |i, j| {
        0.5 * (p[(i, j)] + p[(j, i)]) / norm + if i == j { tol } else { 0.0 }
    });
    if shifted.clone().cholesky().is_some() {
        return Ok(());
    }
    // Report the smallest eigenvalue when it can be computed.
    let min_eigenvalue = SymmetricEigen::try_new(shifted, f64::EPSILON, EIGEN_MAX_ITER)
        .map_or(f64::NAN, |e| (e.eigenvalues.min() - tol) * norm);
    Err(CovViolation::Indefinite {
        min_eigenvalue,
        trace,
    })
}

/// Bit patterns of a sequence of floats, for "unchanged" checks that also see NaN and `-0.0`.
#[must_use]
pub fn bits(values: impl IntoIterator<Item = f64>) -> Vec<u64> {
    values.into_iter().map(f64::to_bits).collect()
}

/// Bit patterns of a matrix.
#[must_use]
pub fn matrix_bits<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<u64> {
    bits(m.iter().copied())
}

/// Bit patterns of a pose.
#[must_use]
pub fn pose_bits(p: &Se3) -> Vec<u64> {
    let mut b = matrix_bits(p.rotation.matrix());
    b.extend(matrix_bits(&p.translation));
    b
}

/// Largest deviation of a pose's rotation from orthonormality, `max |RᵀR − I|`.
#[must_use]
pub fn rotation_error(p: &Se3) -> f64 {
    let r = p.rotation.matrix();
    (r.transpose() * r - nalgebra::Matrix3::identity()).amax()
}

/// Tolerance of [`rotation_error`] after a filter step: poses are products of exponentials and
/// drift from orthonormality only by rounding.
pub const ROTATION_TOL: f64 = 1e-6;
