//! Fixed-size extended Kalman filter: Gaussian state, Joseph-form and information-form updates.
//!
//! # Conventions
//!
//! - Scalars are `f64` throughout. Covariances of articulated-object states mix metres, radians
//!   and their rates, and the information form squares condition numbers; `f32` runs out of
//!   digits long before the geometry does.
//! - Sizes are const generics (`SVector<f64, N>`, `SMatrix<f64, N, N>`): nothing in this module
//!   allocates, so it builds for `thumbv7em-none-eabihf` without `alloc`.
//! - Every covariance this module produces is exactly symmetric: results go through
//!   [`symmetrize`], `(P + Pᵀ) / 2`, which is bit-exact symmetric because floating-point
//!   addition commutes. Inputs are assumed symmetric; [`Gaussian::new`] and
//!   [`validate_covariance`] check that.
//! - Prediction: `x' = f(x)`, `P' = F P Fᵀ + Q`, with the process noise `Q` evaluated at the
//!   prior mean.
//! - Innovation `y = z − h(x)` (a [`MeasurementModel`] may override the subtraction, e.g. to
//!   wrap angles), innovation covariance `S = H P Hᵀ + R`, gain `K = P Hᵀ S⁻¹`, correction
//!   `dx = K y`. `K` comes from a Cholesky solve with `S`, never from an explicit inverse, and a
//!   non-positive-definite `S` is reported, not patched.
//! - The covariance update is the Joseph form `P' = (I − K H) P (I − K H)ᵀ + K R Kᵀ`. The short
//!   form `(I − K H) P` subtracts two nearly equal matrices and, under rounding or with a gain
//!   that is not exactly optimal (linearisation, a clamped `S`), drifts to asymmetric or
//!   indefinite matrices that later break Cholesky; the Joseph form is a sum of two congruences
//!   of positive semi-definite matrices and stays positive semi-definite up to rounding.
//! - Statistics of one update: NIS `= yᵀ S⁻¹ y` and log-likelihood
//!   `ln N(y; 0, S) = −½ (NIS + ln det S + M ln 2π)`.
//! - Vector states add `dx` to the mean ([`Gaussian::update_joseph`]). Manifold states (poses)
//!   call [`joseph_correction`] / [`information_correction`] and apply `dx` through their own
//!   retraction, e.g. `world_from_body = exp(dx) * world_from_body`; [`propagate_covariance`]
//!   does the prediction half for them.
//! - Many independent 3-D point measurements (each with its own 3×3 covariance) are fused in
//!   information form without building the stacked `3K`-dimensional system, see
//!   [`information_correction`].
//! - Errors leave the state untouched: every method computes into temporaries and assigns only
//!   after all results are checked finite, so a filter never holds NaN because of bad input.
//!
//! # Example
//!
//! A 1-D constant-velocity filter, state `[position, velocity]`, measuring position:
//!
//! ```
//! use kinematics_core::ekf::Gaussian;
//! use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
//!
//! let mut g = Gaussian::new(Vector2::new(0.0, 1.0), Matrix2::identity())?;
//! let dt_secs = 1.0;
//! let f = Matrix2::new(1.0, dt_secs, 0.0, 1.0);
//! let q = Matrix2::new(1.0, 1.5, 1.5, 3.0);
//! g.predict(f * g.mean, &f, &q)?;
//!
//! let h = Matrix1x2::new(1.0, 0.0);
//! let z = Vector1::new(2.0);
//! let report = g.update_joseph(&(z - h * g.mean), &h, &Matrix1::new(1.0))?;
//! assert!((g.mean[0] - 1.75).abs() < 1e-12);
//! assert!((report.nis - 0.25).abs() < 1e-12);
//! # Ok::<(), kinematics_core::ekf::EkfError>(())
//! ```

use core::fmt;

use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};

use crate::math;

/// Relative tolerance of the symmetry check in [`validate_covariance`]: entries `(i, j)` and
/// `(j, i)` may differ by `SYMMETRY_REL_TOL · √|Pᵢᵢ| · √|Pⱼⱼ|`, i.e. by `1e-9` in correlation
/// units. Products like `F P Fᵀ` computed elsewhere are asymmetric at the `1e-16` level; a
/// larger difference means a bug, not rounding.
pub const SYMMETRY_REL_TOL: f64 = 1e-9;

/// Tolerance of the positive semi-definiteness check in [`validate_covariance`]: the
/// correlation matrix `D^{-1/2} P D^{-1/2}` (`D = diag P`) plus `PSD_REL_TOL · I` must have a
/// Cholesky factor. Working in correlation units makes the check independent of the units of
/// each state component (metres next to radians); the jitter admits singular covariances
/// (a component known exactly) and rounding, but rejects eigenvalues below about `−1e-9` in
/// correlation units.
pub const PSD_REL_TOL: f64 = 1e-9;

/// Largest 1-norm condition number of the prior's correlation matrix
/// `C = D^{-1/2} P D^{-1/2}` (`D = diag P`), `‖C‖₁ ‖C⁻¹‖₁`, for which [`information_correction`]
/// uses the information form. The form goes through `P⁻¹` and back; Cholesky-based inversion is
/// insensitive to the scaling of the components (metres next to millimetres), so what costs
/// accuracy is the conditioning of `C`, about `cond(C) · ε` relative: `1e8` keeps results good
/// to roughly `1e-8`. Above it (or for a singular `P`) the batch is fused by exact sequential
/// Joseph updates instead: slower (`O(N³)` per point instead of `O(N²)`), same result.
pub const INFORMATION_MAX_CONDITION: f64 = 1e8;

/// Errors of the filter operations. Every operation that returns one left its state unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EkfError {
    /// An input or an intermediate result contains NaN or ±∞ (overflow counts).
    NonFinite {
        /// Which quantity, e.g. `"innovation"`, `"measurement Jacobian"`, `"dt_secs"`.
        what: &'static str,
    },
    /// A covariance is not symmetric within [`SYMMETRY_REL_TOL`].
    NotSymmetric {
        /// Row of the offending entry (the larger index).
        row: usize,
        /// Column of the offending entry.
        col: usize,
    },
    /// A matrix that must be positive definite is not: the innovation covariance `S` (`dim = M`),
    /// a point covariance (`dim = 3`), the prior covariance or information matrix of
    /// [`information_correction`] (`dim = N`), or a covariance that fails the positive
    /// semi-definiteness check of [`validate_covariance`] (`dim = N`).
    NotPositiveDefinite {
        /// Dimension of the offending matrix.
        dim: usize,
    },
}

impl fmt::Display for EkfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { what } => write!(f, "non-finite value in {what}"),
            Self::NotSymmetric { row, col } => {
                write!(f, "covariance is not symmetric at ({row}, {col})")
            }
            Self::NotPositiveDefinite { dim } => {
                write!(f, "{dim}x{dim} matrix is not positive definite")
            }
        }
    }
}

impl core::error::Error for EkfError {}

/// A Gaussian belief over an `N`-dimensional vector state: mean and covariance.
///
/// The fields are public so that filters can be built around it; construct with
/// [`Gaussian::new`] to get the checks. The methods assume `cov` is symmetric positive
/// semi-definite and keep it so.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian<const N: usize> {
    /// Mean.
    pub mean: SVector<f64, N>,
    /// Covariance, symmetric positive semi-definite.
    pub cov: SMatrix<f64, N, N>,
}

/// A process (motion) model `x' = f(x, dt)` for [`Gaussian::predict_with`].
pub trait ProcessModel<const N: usize> {
    /// Predicted mean `f(mean, dt_secs)` and the Jacobian `F = ∂f/∂x` at `mean`.
    fn predict(
        &self,
        mean: &SVector<f64, N>,
        dt_secs: f64,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>);

    /// Process noise covariance `Q` accumulated over `dt_secs`, evaluated at the prior `mean`.
    fn noise(&self, mean: &SVector<f64, N>, dt_secs: f64) -> SMatrix<f64, N, N>;
}

/// A measurement model `z = h(x) + v`, `v ~ N(0, R)`, for [`Gaussian::update_with`].
pub trait MeasurementModel<const N: usize, const M: usize> {
    /// Predicted measurement `h(mean)` and the Jacobian `H = ∂h/∂x` at `mean`.
    fn predict(&self, mean: &SVector<f64, N>) -> (SVector<f64, M>, SMatrix<f64, M, N>);

    /// Measurement noise covariance `R` (symmetric positive definite), evaluated at `mean`.
    fn noise(&self, mean: &SVector<f64, N>) -> SMatrix<f64, M, M>;

    /// Innovation `z ⊖ z_pred`. Override for measurements on a manifold (angles, bearings).
    fn innovation(&self, z: &SVector<f64, M>, z_pred: &SVector<f64, M>) -> SVector<f64, M> {
        z - z_pred
    }
}

/// Statistics of one `M`-dimensional update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport<const M: usize> {
    /// The innovation `y` that was applied.
    pub innovation: SVector<f64, M>,
    /// Normalised innovation squared `yᵀ S⁻¹ y`, `S = H P Hᵀ + R`; χ²(M) for a consistent filter.
    pub nis: f64,
    /// `ln N(y; 0, S) = −½ (NIS + ln det S + M ln 2π)`.
    pub log_likelihood: f64,
}

/// One 3-D point measurement for [`information_correction`]: `y = H dx + v`, `v ~ N(0, R)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMeasurement<const N: usize> {
    /// Innovation `y = z − h(x)` at the current linearisation point.
    pub innovation: Vector3<f64>,
    /// Jacobian `H = ∂h/∂x` (3×N).
    pub jacobian: SMatrix<f64, 3, N>,
    /// Measurement covariance `R` (symmetric positive definite).
    pub cov: Matrix3<f64>,
}

/// Statistics of a batch of point measurements, those of the equivalent stacked
/// `3·count`-dimensional measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatchReport {
    /// Number of points fused.
    pub count: usize,
    /// Stacked NIS `yᵀ S⁻¹ y`; χ²(3·count) for a consistent filter. `0` for an empty batch.
    pub nis: f64,
    /// Stacked `ln N(y; 0, S)`. `0` for an empty batch.
    pub log_likelihood: f64,
}

/// The result of a measurement update, not yet applied to a mean: for states on a manifold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction<const N: usize, R> {
    /// State correction `dx` in the tangent space at the current estimate.
    pub dx: SVector<f64, N>,
    /// Posterior covariance, in the same tangent space as the prior (symmetric).
    pub cov: SMatrix<f64, N, N>,
    /// Update statistics.
    pub report: R,
}

impl<const N: usize> Gaussian<N> {
    /// A checked Gaussian: `mean` finite, `cov` finite, symmetric and positive semi-definite
    /// (see [`validate_covariance`]). The stored covariance is [`symmetrize`]d.
    ///
    /// # Errors
    ///
    /// [`EkfError::NonFinite`], [`EkfError::NotSymmetric`], [`EkfError::NotPositiveDefinite`].
    pub fn new(mean: SVector<f64, N>, cov: SMatrix<f64, N, N>) -> Result<Self, EkfError> {
        ensure_finite(&mean, "mean")?;
        validate_covariance(&cov)?;
        Ok(Self {
            mean,
            cov: symmetrize(&cov),
        })
    }

    /// Whether mean and covariance are free of NaN and ±∞.
    #[inline]
    #[must_use]
    pub fn is_finite(&self) -> bool {
        all_finite(&self.mean) && all_finite(&self.cov)
    }

    /// Prediction with a precomputed mean: `mean = predicted_mean`, `cov = F P Fᵀ + Q`
    /// (symmetrised). `q` should be symmetric positive semi-definite.
    ///
    /// # Errors
    ///
    /// [`EkfError::NonFinite`] if any input or the predicted covariance is not finite; the state
    /// is unchanged.
    pub fn predict(
        &mut self,
        predicted_mean: SVector<f64, N>,
        f: &SMatrix<f64, N, N>,
        q: &SMatrix<f64, N, N>,
    ) -> Result<(), EkfError> {
        ensure_finite(&predicted_mean, "predicted mean")?;
        let cov = guard_definite(propagate_covariance(&self.cov, f, q)?)?;
        self.mean = predicted_mean;
        self.cov = cov;
        Ok(())
    }

    /// Prediction through a [`ProcessModel`] over `dt_secs`.
    ///
    /// # Errors
    ///
    /// [`EkfError::NonFinite`] if `dt_secs`, the state, or the model's outputs are not finite;
    /// the state is unchanged.
    pub fn predict_with<P: ProcessModel<N>>(
        &mut self,
        model: &P,
        dt_secs: f64,
    ) -> Result<(), EkfError> {
        if !dt_secs.is_finite() {
            return Err(EkfError::NonFinite { what: "dt_secs" });
        }
        ensure_finite(&self.mean, "mean")?;
        let (mean, f) = model.predict(&self.mean, dt_secs);
        ensure_finite(&f, "transition Jacobian")?;
        let q = model.noise(&self.mean, dt_secs);
        self.predict(mean, &f, &q)
    }

    /// Joseph-form update with an innovation `y = z − h(mean)`, Jacobian `H` and noise `R`;
    /// adds `dx = K y` to the mean. See [`joseph_correction`].
    ///
    /// # Errors
    ///
    /// As [`joseph_correction`], plus [`EkfError::NonFinite`] for a non-finite mean; the state
    /// is unchanged.
    pub fn update_joseph<const M: usize>(
        &mut self,
        innovation: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
    ) -> Result<UpdateReport<M>, EkfError> {
        ensure_finite(&self.mean, "mean")?;
        let c = joseph_correction(&self.cov, innovation, h, r)?;
        self.apply(c.dx, c.cov)?;
        Ok(c.report)
    }

    /// Joseph-form update through a [`MeasurementModel`] with measurement `z`, linearised at the
    /// current mean.
    ///
    /// # Errors
    ///
    /// As [`Gaussian::update_joseph`], plus [`EkfError::NonFinite`] for a non-finite `z` or
    /// model output; the state is unchanged.
    pub fn update_with<const M: usize, Mm: MeasurementModel<N, M>>(
        &mut self,
        model: &Mm,
        z: &SVector<f64, M>,
    ) -> Result<UpdateReport<M>, EkfError> {
        ensure_finite(z, "measurement")?;
        ensure_finite(&self.mean, "mean")?;
        let (z_pred, h) = model.predict(&self.mean);
        ensure_finite(&z_pred, "predicted measurement")?;
        let r = model.noise(&self.mean);
        let innovation = model.innovation(z, &z_pred);
        self.update_joseph(&innovation, &h, &r)
    }

    /// Batch update with independent 3-D point measurements, all linearised at the current
    /// mean; adds `dx` to the mean. See [`information_correction`]. An empty batch changes
    /// nothing and reports `count = 0`.
    ///
    /// # Errors
    ///
    /// As [`information_correction`], plus [`EkfError::NonFinite`] for a non-finite mean; the
    /// state is unchanged.
    pub fn update_information(
        &mut self,
        measurements: impl IntoIterator<Item = PointMeasurement<N>>,
    ) -> Result<BatchReport, EkfError> {
        ensure_finite(&self.mean, "mean")?;
        let c = information_correction(&self.cov, measurements)?;
        if c.report.count == 0 {
            // Nothing to fold in: leave the state bit for bit as it was (even `-0.0 + 0.0`
            // would change a sign).
            return Ok(c.report);
        }
        self.apply(c.dx, c.cov)?;
        Ok(c.report)
    }

    /// Normalised estimation error squared of a known true state, `(x − μ)ᵀ P⁻¹ (x − μ)`;
    /// χ²(N) for a consistent filter. Same as [`Gaussian::mahalanobis_sq`].
    #[inline]
    #[must_use]
    pub fn nees(&self, truth: &SVector<f64, N>) -> Option<f64> {
        self.mahalanobis_sq(truth)
    }

    /// Squared Mahalanobis distance `(x − μ)ᵀ P⁻¹ (x − μ)`, via Cholesky. `None` if `P` is not
    /// positive definite (singular covariances included) or anything is non-finite.
    #[must_use]
    pub fn mahalanobis_sq(&self, x: &SVector<f64, N>) -> Option<f64> {
        let d = x - self.mean;
        if !(all_finite(&d) && all_finite(&self.cov)) {
            return None;
        }
        let chol = Cholesky::new(self.cov)?;
        let m = d.dot(&chol.solve(&d));
        m.is_finite().then_some(m.max(0.0))
    }

    /// Adds `dx` to the mean and replaces the covariance, only if the new mean is finite.
    fn apply(&mut self, dx: SVector<f64, N>, cov: SMatrix<f64, N, N>) -> Result<(), EkfError> {
        let mean = self.mean + dx;
        ensure_finite(&mean, "updated mean")?;
        let cov = guard_definite(cov)?;
        self.mean = mean;
        self.cov = cov;
        Ok(())
    }
}

/// The invariant of a [`Gaussian`]: its covariance is symmetric positive semi-definite. Checked
/// in full after every predict and update (O(N³), small next to the update itself); rounding in
/// an ill-conditioned step is repaired by [`project_psd`], anything beyond repair (eigenvalues
/// spread past what `f64` resolves) is [`EkfError::NotPositiveDefinite`] and the state stays.
fn guard_definite<const N: usize>(cov: SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, EkfError> {
    if validate_covariance(&cov).is_ok() {
        return Ok(cov);
    }
    let repaired = project_psd(cov)?;
    validate_covariance(&repaired)
        .map(|()| repaired)
        .map_err(|_| EkfError::NotPositiveDefinite { dim: N })
}

/// `(m + mᵀ) / 2`: the symmetric part, bit-exact symmetric.
#[inline]
#[must_use]
pub fn symmetrize<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (m + m.transpose()) * 0.5
}

/// `m ← (m + mᵀ) / 2` without a temporary; the same values as [`symmetrize`] (but a diagonal
/// entry too large to double stays itself).
fn symmetrize_in_place<const N: usize>(m: &mut SMatrix<f64, N, N>) {
    for i in 0..N {
        for j in i + 1..N {
            let v = (m[(i, j)] + m[(j, i)]) * 0.5;
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Checks that `cov` is a valid covariance: finite, symmetric within [`SYMMETRY_REL_TOL`] and
/// positive semi-definite within [`PSD_REL_TOL`] (both in correlation units). Singular
/// covariances pass.
///
/// # Errors
///
/// [`EkfError::NonFinite`], [`EkfError::NotSymmetric`] or [`EkfError::NotPositiveDefinite`]
/// (`dim = N`).
pub fn validate_covariance<const N: usize>(cov: &SMatrix<f64, N, N>) -> Result<(), EkfError> {
    ensure_finite(cov, "covariance")?;
    for col in 0..N {
        for row in (col + 1)..N {
            let scale =
                math::sqrt(math::abs(cov[(row, row)])) * math::sqrt(math::abs(cov[(col, col)]));
            if math::abs(cov[(row, col)] - cov[(col, row)]) > SYMMETRY_REL_TOL * scale {
                return Err(EkfError::NotSymmetric { row, col });
            }
        }
    }
    if is_psd(&symmetrize(cov)) {
        Ok(())
    } else {
        Err(EkfError::NotPositiveDefinite { dim: N })
    }
}

/// Covariance prediction `F P Fᵀ + Q`, symmetrised: the covariance half of
/// [`Gaussian::predict`], for states that propagate their mean themselves (poses).
///
/// # Errors
///
/// [`EkfError::NonFinite`] if an input or the result is not finite.
pub fn propagate_covariance<const N: usize>(
    cov: &SMatrix<f64, N, N>,
    f: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, EkfError> {
    ensure_finite(cov, "covariance")?;
    ensure_finite(f, "transition Jacobian")?;
    ensure_finite(q, "process noise")?;
    let predicted = symmetrize(&(f * cov * f.transpose() + q));
    ensure_finite(&predicted, "predicted covariance")?;
    nearest_psd(predicted)
}

/// `ln N(x; 0, cov) = −½ (xᵀ cov⁻¹ x + ln det cov + M ln 2π)`, via Cholesky. `None` if `cov` is
/// not positive definite or anything is non-finite.
#[must_use]
pub fn log_gaussian_density<const M: usize>(
    x: &SVector<f64, M>,
    cov: &SMatrix<f64, M, M>,
) -> Option<f64> {
    if !(all_finite(x) && all_finite(cov)) {
        return None;
    }
    let chol = Cholesky::new(symmetrize(cov))?;
    let m = finite_nis(x.dot(&chol.solve(x))).ok()?;
    let l = log_likelihood(m, chol.ln_determinant(), M);
    l.is_finite().then_some(l)
}

/// Joseph-form measurement update of covariance `cov` with innovation `y`, Jacobian `H` and
/// noise `R`, without touching a mean:
///
/// ```text
/// S  = H P Hᵀ + R            (Cholesky-factored; no inverse is formed)
/// K  = P Hᵀ S⁻¹
/// dx = K y
/// P' = (I − K H) P (I − K H)ᵀ + K R Kᵀ   (symmetrised)
/// ```
///
/// `cov` must be symmetric positive semi-definite and `r` symmetric; `S` must come out
/// positive definite (it does whenever `R` is).
///
/// # Errors
///
/// [`EkfError::NonFinite`] for a non-finite input or result, [`EkfError::NotPositiveDefinite`]
/// (`dim = M`) if `S` is not positive definite.
pub fn joseph_correction<const N: usize, const M: usize>(
    cov: &SMatrix<f64, N, N>,
    innovation: &SVector<f64, M>,
    h: &SMatrix<f64, M, N>,
    r: &SMatrix<f64, M, M>,
) -> Result<Correction<N, UpdateReport<M>>, EkfError> {
    ensure_finite(h, "measurement Jacobian")?;
    check_update_inputs(cov, innovation, r)?;
    let p_ht = cov * h.transpose();
    let s = h * p_ht + r;
    joseph_finish(cov, innovation, r, &p_ht, &s, |b| b * h.transpose())
}

/// Checks shared by the Joseph updates.
fn check_update_inputs<const N: usize, const M: usize>(
    cov: &SMatrix<f64, N, N>,
    innovation: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
) -> Result<(), EkfError> {
    ensure_finite(cov, "covariance")?;
    ensure_finite(innovation, "innovation")?;
    ensure_finite(r, "measurement noise")?;
    // Noise-free or negative measurement noise is a broken model, not an update to attempt.
    // (The diagonal is the cheap test on this hot path; an indefinite R with a positive
    // diagonal still has to pass the checks on S and on the posterior.)
    if (0..M).any(|i| r[(i, i)].is_nan() || r[(i, i)] <= 0.0) {
        return Err(EkfError::NotPositiveDefinite { dim: M });
    }
    Ok(())
}

/// The Joseph update from `P Hᵀ` and `S = H P Hᵀ + R`; `b_ht` computes `B Hᵀ` for an `N×N`
/// matrix `B` (a product in general, a column block for a selection matrix). Not inlined: its
/// `N×N` temporaries stay in its own frame (the stack of a filter step on a microcontroller).
#[inline(never)]
fn joseph_finish<const N: usize, const M: usize>(
    cov: &SMatrix<f64, N, N>,
    innovation: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    p_ht: &SMatrix<f64, N, M>,
    s: &SMatrix<f64, M, M>,
    b_ht: impl Fn(&SMatrix<f64, N, N>) -> SMatrix<f64, N, M>,
) -> Result<Correction<N, UpdateReport<M>>, EkfError> {
    let s = symmetrize(s);
    ensure_finite(&s, "innovation covariance")?;
    // K = P Hᵀ S⁻¹ through the explicit inverse of the small S: cheaper than solving against
    // the N columns of (P Hᵀ)ᵀ.
    let (s_inv, ln_det_s) = spd_inverse(&s).ok_or(EkfError::NotPositiveDefinite { dim: M })?;
    let gain: SMatrix<f64, N, M> = p_ht * s_inv;
    let s_inv_y = s_inv * innovation;
    let nis = finite_nis(innovation.dot(&s_inv_y))?;
    let dx = p_ht * s_inv_y;
    // Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ, associated so that no N×N×N product appears:
    // B = (I − KH) P = P − K (H P), then B (I − KH)ᵀ = B − (B Hᵀ) Kᵀ. O(N²M) instead of O(N³).
    // In place, one N×N matrix (the stack of a filter step on a microcontroller): B, then
    // B + (K R − B Hᵀ) Kᵀ.
    let mut posterior = *cov;
    posterior.gemm(-1.0, &gain, &p_ht.transpose(), 1.0);
    let mut d = gain * r;
    d -= b_ht(&posterior);
    posterior.gemm(1.0, &d, &gain.transpose(), 1.0);
    symmetrize_in_place(&mut posterior);
    let posterior = nearest_psd(posterior)?;
    let log_likelihood = log_likelihood(nis, ln_det_s, M);
    checked_correction(
        dx,
        posterior,
        log_likelihood,
        UpdateReport {
            innovation: *innovation,
            nis,
            log_likelihood,
        },
    )
}

/// A correction whose parts are all finite, or the error naming the first part that is not.
fn checked_correction<const N: usize, R>(
    dx: SVector<f64, N>,
    cov: SMatrix<f64, N, N>,
    log_likelihood: f64,
    report: R,
) -> Result<Correction<N, R>, EkfError> {
    ensure_finite(&dx, "state correction")?;
    ensure_finite(&cov, "updated covariance")?;
    if !log_likelihood.is_finite() {
        return Err(EkfError::NonFinite {
            what: "log-likelihood",
        });
    }
    Ok(Correction { dx, cov, report })
}

/// [`joseph_correction`] for a measurement of the leading `M` state components,
/// `H = [I_M 0]`, without multiplying by the selection matrix: `P Hᵀ` and `H P Hᵀ` are blocks of
/// `P`. Same result, a third less work for the joint and free-motion filters.
///
/// # Errors
/// As [`joseph_correction`]; `M > N` is rejected as [`EkfError::NonFinite`] with
/// `what = "measurement dimension"`.
pub fn joseph_correction_leading<const N: usize, const M: usize>(
    cov: &SMatrix<f64, N, N>,
    innovation: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
) -> Result<Correction<N, UpdateReport<M>>, EkfError> {
    if M > N {
        return Err(EkfError::NonFinite {
            what: "measurement dimension",
        });
    }
    check_update_inputs(cov, innovation, r)?;
    let p_ht: SMatrix<f64, N, M> = cov.fixed_view::<N, M>(0, 0).into_owned();
    let s = cov.fixed_view::<M, M>(0, 0) + r;
    joseph_finish(cov, innovation, r, &p_ht, &s, |b| {
        b.fixed_view::<N, M>(0, 0).into_owned()
    })
}

/// Batch update of covariance `cov` with independent 3-D point measurements (each with its own
/// 3×3 covariance), all linearised at the same estimate, in information form, without building
/// the stacked `3K × N` system:
///
/// ```text
/// Λ  = P⁻¹ + Σ Hᵢᵀ Rᵢ⁻¹ Hᵢ        b = Σ Hᵢᵀ Rᵢ⁻¹ yᵢ
/// dx = Λ⁻¹ b                      P' = Λ⁻¹   (Cholesky of Λ, symmetrised)
/// ```
///
/// The statistics are those of the stacked measurement `y ~ N(0, S)`, `S = H P Hᵀ + R`,
/// through the Woodbury identity and the matrix determinant lemma:
///
/// ```text
/// yᵀ S⁻¹ y = Σ yᵢᵀ Rᵢ⁻¹ yᵢ − bᵀ Λ⁻¹ b
/// ln det S = Σ ln det Rᵢ + ln det P + ln det Λ
/// ```
///
/// `Rᵢ⁻¹` enters through whitening with the Cholesky factor of `Rᵢ` (`Hᵢᵀ Rᵢ⁻¹ Hᵢ = WᵢᵀWᵢ`),
/// so each point costs `O(N²)` and the final solve `O(N³)`. The NIS is a difference of two
/// positive terms and loses relative accuracy when the points are far more informative than
/// the prior; it is clamped at zero.
///
/// If `P` is singular or worse conditioned than [`INFORMATION_MAX_CONDITION`], `P⁻¹` is not
/// usable; then `P` must pass the positive semi-definiteness check of [`validate_covariance`]
/// and the points are fused by sequential Joseph updates (each innovation re-linearised with
/// the correction so far, `yᵢ − Hᵢ dx`), which is the same linear update and whose summed
/// statistics are the stacked ones by the chain rule.
///
/// An empty batch returns `dx = 0`, the covariance unchanged and `count = 0`.
///
/// # Errors
///
/// [`EkfError::NonFinite`] for a non-finite input or result, [`EkfError::NotPositiveDefinite`]
/// with `dim = 3` for a point covariance that is not positive definite, `dim = N` for a prior
/// covariance that is not positive semi-definite. The iterator may have been partly consumed.
pub fn information_correction<const N: usize>(
    cov: &SMatrix<f64, N, N>,
    measurements: impl IntoIterator<Item = PointMeasurement<N>>,
) -> Result<Correction<N, BatchReport>, EkfError> {
    ensure_finite(cov, "covariance")?;
    let mut points = measurements.into_iter().peekable();
    if points.peek().is_none() {
        return Ok(Correction {
            dx: SVector::zeros(),
            cov: *cov,
            report: BatchReport::default(),
        });
    }
    match information_prior(cov) {
        Some((info_prior, ln_det_prior)) => information_form(&info_prior, ln_det_prior, points),
        None if is_psd(cov) => sequential_joseph(cov, points),
        None => Err(EkfError::NotPositiveDefinite { dim: N }),
    }
}

/// `(P⁻¹, ln det P)` if `P` is positive definite and conditioned well enough for the
/// information form.
fn information_prior<const N: usize>(
    cov: &SMatrix<f64, N, N>,
) -> Option<(SMatrix<f64, N, N>, f64)> {
    let chol = Cholesky::new(*cov)?;
    // Cholesky's inverse is two triangular solves against I, not `Matrix::inverse`.
    let info = symmetrize(&chol.inverse());
    let condition = correlation_condition(cov, &info);
    let ln_det = chol.ln_determinant();
    (all_finite(&info) && ln_det.is_finite() && condition <= INFORMATION_MAX_CONDITION)
        .then_some((info, ln_det))
}

fn information_form<const N: usize>(
    info_prior: &SMatrix<f64, N, N>,
    ln_det_prior: f64,
    points: impl Iterator<Item = PointMeasurement<N>>,
) -> Result<Correction<N, BatchReport>, EkfError> {
    let mut info_meas = SMatrix::<f64, N, N>::zeros();
    let mut b = SVector::<f64, N>::zeros();
    let mut y_rinv_y = 0.0;
    let mut ln_det_r = 0.0;
    let mut count = 0_usize;
    for point in points {
        let Whitened {
            ln_det_r: ln_det,
            w,
            v,
        } = whiten(&point)?;
        info_meas += w.tr_mul(&w);
        b += w.tr_mul(&v);
        y_rinv_y += v.norm_squared();
        ln_det_r += ln_det;
        count += 1;
    }

    let lambda = symmetrize(&(info_prior + info_meas));
    ensure_finite(&lambda, "information matrix")?;
    let chol_l = Cholesky::new(lambda).ok_or(EkfError::NotPositiveDefinite { dim: N })?;
    let dx = chol_l.solve(&b);
    let posterior = symmetrize(&chol_l.inverse());
    let nis = finite_nis(y_rinv_y - b.dot(&dx))?;
    let ln_det_s = ln_det_r + ln_det_prior + chol_l.ln_determinant();
    let log_likelihood = log_likelihood(nis, ln_det_s, 3 * count);
    checked_correction(
        dx,
        posterior,
        log_likelihood,
        BatchReport {
            count,
            nis,
            log_likelihood,
        },
    )
}

/// One point whitened with its noise `R = L Lᵀ`: `W = L⁻¹ H`, `v = L⁻¹ y`, so that
/// `Hᵀ R⁻¹ H = WᵀW` (positive semi-definite by construction) and `Hᵀ R⁻¹ y = Wᵀ v`.
struct Whitened<const N: usize> {
    ln_det_r: f64,
    w: SMatrix<f64, 3, N>,
    v: Vector3<f64>,
}

fn whiten<const N: usize>(point: &PointMeasurement<N>) -> Result<Whitened<N>, EkfError> {
    validate_point(point)?;
    let chol_r =
        Cholesky::new(symmetrize(&point.cov)).ok_or(EkfError::NotPositiveDefinite { dim: 3 })?;
    let l = chol_r.l_dirty();
    match (
        l.solve_lower_triangular(&point.jacobian),
        l.solve_lower_triangular(&point.innovation),
    ) {
        (Some(w), Some(v)) if all_finite(&w) && all_finite(&v) => Ok(Whitened {
            ln_det_r: chol_r.ln_determinant(),
            w,
            v,
        }),
        _ => Err(EkfError::NonFinite {
            what: "whitened point measurement",
        }),
    }
}

fn sequential_joseph<const N: usize>(
    cov: &SMatrix<f64, N, N>,
    points: impl Iterator<Item = PointMeasurement<N>>,
) -> Result<Correction<N, BatchReport>, EkfError> {
    let mut posterior = *cov;
    let mut dx = SVector::<f64, N>::zeros();
    let mut report = BatchReport::default();
    for point in points {
        validate_point(&point)?;
        // The innovations were taken at the original estimate; move them to the current one.
        let innovation = point.innovation - point.jacobian * dx;
        let c = joseph_correction(&posterior, &innovation, &point.jacobian, &point.cov)?;
        dx += c.dx;
        posterior = c.cov;
        report.count += 1;
        report.nis += c.report.nis;
        report.log_likelihood += c.report.log_likelihood;
    }
    ensure_finite(&dx, "state correction")?;
    if !(report.nis.is_finite() && report.log_likelihood.is_finite()) {
        return Err(EkfError::NonFinite {
            what: "log-likelihood",
        });
    }
    Ok(Correction {
        dx,
        cov: posterior,
        report,
    })
}

fn validate_point<const N: usize>(point: &PointMeasurement<N>) -> Result<(), EkfError> {
    ensure_finite(&point.innovation, "innovation")?;
    ensure_finite(&point.jacobian, "measurement Jacobian")?;
    ensure_finite(&point.cov, "measurement noise")
}

/// Positive semi-definiteness within [`PSD_REL_TOL`] in correlation units.
fn is_psd<const N: usize>(cov: &SMatrix<f64, N, N>) -> bool {
    let mut inv_std = SVector::<f64, N>::zeros();
    let mut largest = 0.0_f64;
    for i in 0..N {
        let d = cov[(i, i)];
        if d.is_nan() || d < 0.0 {
            return false;
        }
        largest = largest.max(d);
    }
    // With all variances zero, PSD means the zero matrix: |c_ij| ≤ √(c_ii c_jj) = 0, and there
    // is no scale on which another entry would be negligible.
    if largest == 0.0 {
        return cov.iter().all(|&v| v == 0.0);
    }
    // Entries are divided by the largest variance first (no underflow with subnormal ones),
    // and a zero variance is scaled as if it were the tolerance: PSD then needs its covariances
    // to be negligible on the scale of the others (a covariance of 5e-324 beside variances of
    // 1e-321 is not).
    let unit = largest;
    for i in 0..N {
        let d = cov[(i, i)] / unit;
        inv_std[i] = if d > 0.0 {
            1.0 / math::sqrt(d)
        } else {
            1.0 / math::sqrt(PSD_REL_TOL)
        };
    }
    let mut corr = SMatrix::<f64, N, N>::identity() * PSD_REL_TOL;
    for j in 0..N {
        for i in 0..N {
            corr[(i, j)] += cov[(i, j)] / unit * inv_std[i] * inv_std[j];
        }
    }
    all_finite(&corr) && Cholesky::new(corr).is_some()
}

/// `‖C‖₁ ‖C⁻¹‖₁` for the correlation matrix `C = D^{-1/2} P D^{-1/2}`, given `P` (positive
/// definite) and `P⁻¹`: `C⁻¹ = D^{1/2} P⁻¹ D^{1/2}`.
fn correlation_condition<const N: usize>(
    cov: &SMatrix<f64, N, N>,
    info: &SMatrix<f64, N, N>,
) -> f64 {
    let std = SVector::<f64, N>::from_fn(|i, _| math::sqrt(cov[(i, i)]));
    let mut norm_c = 0.0_f64;
    let mut norm_c_inv = 0.0_f64;
    for j in 0..N {
        let mut sum_c = 0.0;
        let mut sum_c_inv = 0.0;
        for i in 0..N {
            sum_c += math::abs(cov[(i, j)] / (std[i] * std[j]));
            sum_c_inv += math::abs(info[(i, j)] * std[i] * std[j]);
        }
        norm_c = norm_c.max(sum_c);
        norm_c_inv = norm_c_inv.max(sum_c_inv);
    }
    norm_c * norm_c_inv
}

#[inline]
/// Inverse and log-determinant of a symmetric positive definite matrix by an in-place Cholesky
/// factorisation and the inverse of its factor, `S⁻¹ = L⁻ᵀ L⁻¹`: plain loops over a small fixed
/// size that the compiler unrolls (nalgebra's generic triangular solves dominated the profile of
/// the joint filters). `None` unless `s` is positive definite.
fn spd_inverse<const M: usize>(s: &SMatrix<f64, M, M>) -> Option<(SMatrix<f64, M, M>, f64)> {
    let mut l = SMatrix::<f64, M, M>::zeros();
    let mut ln_det = 0.0;
    for j in 0..M {
        let mut d = s[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let ljj = crate::math::sqrt(d);
        l[(j, j)] = ljj;
        ln_det += 2.0 * crate::math::ln(ljj);
        for i in j + 1..M {
            let mut v = s[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / ljj;
        }
    }
    // Inverse of the lower-triangular factor, column by column.
    let mut li = SMatrix::<f64, M, M>::zeros();
    for j in 0..M {
        li[(j, j)] = 1.0 / l[(j, j)];
        for i in j + 1..M {
            let mut v = 0.0;
            for k in j..i {
                v -= l[(i, k)] * li[(k, j)];
            }
            li[(i, j)] = v / l[(i, i)];
        }
    }
    let inv = li.transpose() * li;
    (all_finite(&inv) && ln_det.is_finite()).then_some((symmetrize(&inv), ln_det))
}

/// A NIS that is not finite (overflow, NaN) is an error, not a zero; rounding below zero is.
fn finite_nis(nis: f64) -> Result<f64, EkfError> {
    if nis.is_finite() {
        Ok(nis.max(0.0))
    } else {
        Err(EkfError::NonFinite { what: "NIS" })
    }
}

/// Guards a freshly computed covariance: the posterior of a near-singular update can come out
/// of rounding with slightly negative variances. A negative diagonal (cheap to see) triggers the
/// projection onto the positive semi-definite cone: eigenvalues below zero are set to zero (the
/// nearest PSD matrix in the Frobenius norm). Filters with their own update algebra call it too.
///
/// # Errors
/// [`EkfError::NonFinite`] when `p` or the repair is not finite.
pub fn nearest_psd<const N: usize>(p: SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, EkfError> {
    if (0..N).all(|i| p[(i, i)] >= 0.0) {
        return Ok(p);
    }
    project_psd(p)
}

/// The nearest positive semi-definite matrix to symmetric `p` in the Frobenius norm: its
/// eigen-decomposition with negative eigenvalues set to zero. For callers that check definiteness
/// fully (e.g. with [`validate_covariance`]) and need the repair whatever the diagonal says.
///
/// # Errors
/// [`EkfError::NonFinite`] when `p` or the repair is not finite.
#[inline(never)] // the rare repair path's temporaries in their own frame
pub fn project_psd<const N: usize>(p: SMatrix<f64, N, N>) -> Result<SMatrix<f64, N, N>, EkfError> {
    ensure_finite(&p, "updated covariance")?;
    let mut p = p;
    symmetrize_in_place(&mut p);
    let (values, vectors) = jacobi_eigen(p);
    // V diag(max(λ, 0)) Vᵀ, its upper triangle mirrored (exactly symmetric), into `p`: no more
    // N×N temporaries than the decomposition's.
    for i in 0..N {
        for j in i..N {
            let mut acc = 0.0;
            for k in 0..N {
                acc += vectors[(i, k)] * values[k].max(0.0) * vectors[(j, k)];
            }
            p[(i, j)] = acc;
            p[(j, i)] = acc;
        }
    }
    ensure_finite(&p, "updated covariance")?;
    Ok(p)
}

/// Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations, `A = V diag(λ) Vᵀ`
/// (eigenvalues unsorted, eigenvectors in the columns of `V`). Any `N` without the type-level
/// bounds nalgebra's solver needs; used on the rare covariance repair path and for small
/// matrices (Horn's 4×4 in [`crate::rigid_fit`]), so simplicity beats speed.
#[must_use]
pub fn symmetric_eigen<const N: usize>(
    a: SMatrix<f64, N, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    jacobi_eigen(a)
}

fn jacobi_eigen<const N: usize>(
    mut a: SMatrix<f64, N, N>,
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    const SWEEPS: usize = 64;
    let mut v = SMatrix::<f64, N, N>::identity();
    for _ in 0..SWEEPS {
        let mut off = 0.0;
        for p in 0..N {
            for q in p + 1..N {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off <= f64::EPSILON * f64::EPSILON * a.norm_squared() {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum()
                    / (crate::math::abs(theta) + crate::math::sqrt(theta * theta + 1.0));
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / crate::math::sqrt(t * t + 1.0);
                let s = t * c;
                for k in 0..N {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..N {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
                for k in 0..N {
                    let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                    v[(k, p)] = c * vkp - s * vkq;
                    v[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    (SVector::from_fn(|i, _| a[(i, i)]), v)
}

fn log_likelihood(nis: f64, ln_det: f64, dim: usize) -> f64 {
    -0.5 * (nis + ln_det + dim as f64 * math::LN_2PI)
}

#[inline]
fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

#[inline]
fn ensure_finite<const R: usize, const C: usize>(
    m: &SMatrix<f64, R, C>,
    what: &'static str,
) -> Result<(), EkfError> {
    if all_finite(m) {
        Ok(())
    } else {
        Err(EkfError::NonFinite { what })
    }
}

#[cfg(test)]
mod tests {
    /// Fuzz finding (ekf_update): a covariance of subnormal entries whose third variance is zero
    /// while its covariances with the others are not (5e-324 beside variances of 1.156e-321) is
    /// indefinite, and was accepted.
    #[test]
    fn a_zero_variance_with_covariances_is_not_psd() {
        let (a, b) = (1.156e-321, 5e-324);
        let mut cov = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        for i in [0, 3, 4, 5] {
            for j in [0, 3, 4, 5] {
                cov[(i, j)] = a;
            }
        }
        for i in [0, 3, 4, 5] {
            cov[(i, 2)] = b;
            cov[(2, i)] = b;
        }
        assert_eq!(
            super::validate_covariance(&cov),
            Err(super::EkfError::NotPositiveDefinite { dim: 6 })
        );
        // Without those covariances it is PSD (rank one, and a zero variance).
        for i in [0, 3, 4, 5] {
            cov[(i, 2)] = 0.0;
            cov[(2, i)] = 0.0;
        }
        assert_eq!(super::validate_covariance(&cov), Ok(()));
    }

    /// Fuzz finding (ekf_update): all variances zero but a covariance of 3.6e-308 between two
    /// states is indefinite (eigenvalue −3.6e-308), and was accepted because with no variance to
    /// scale by, the covariance looked negligible next to the tolerance.
    #[test]
    fn zero_variances_with_a_covariance_are_not_psd() {
        let mut cov = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        assert_eq!(super::validate_covariance(&cov), Ok(()));
        cov[(1, 4)] = 3.615_745_020_074_202e-308;
        cov[(4, 1)] = cov[(1, 4)];
        assert_eq!(
            super::validate_covariance(&cov),
            Err(super::EkfError::NotPositiveDefinite { dim: 6 })
        );
    }

    extern crate std;

    use super::*;

    #[test]
    fn spd_inverse_matches_nalgebra() {
        let mut rng = Pcg64::seed_from_u64(12);
        for _ in 0..100 {
            let a = SMatrix::<f64, 6, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let s = a * a.transpose() + SMatrix::<f64, 6, 6>::identity() * 1e-2;
            let (inv, ln_det) = spd_inverse(&s).unwrap();
            let chol = Cholesky::new(s).unwrap();
            assert!((inv - chol.inverse()).norm() < 1e-9 * chol.inverse().norm());
            assert!((ln_det - chol.ln_determinant()).abs() < 1e-9);
        }
        assert!(spd_inverse(&-SMatrix::<f64, 3, 3>::identity()).is_none());
        assert!(spd_inverse(&(SMatrix::<f64, 2, 2>::identity() * f64::NAN)).is_none());
    }

    #[test]
    fn jacobi_eigen_reconstructs() {
        let mut rng = Pcg64::seed_from_u64(8);
        for _ in 0..20 {
            let a = SMatrix::<f64, 7, 7>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let m = symmetrize(&(a + a.transpose()));
            let (l, v) = jacobi_eigen(m);
            let back = v * SMatrix::<f64, 7, 7>::from_diagonal(&l) * v.transpose();
            assert!((back - m).norm() < 1e-10 * (1.0 + m.norm()));
            assert!((v.transpose() * v - SMatrix::<f64, 7, 7>::identity()).norm() < 1e-10);
        }
    }

    /// Fuzz finding: an overflowing innovation made a NaN NIS that was clamped to 0.
    #[test]
    fn overflowing_innovation_is_an_error() {
        let mut g = Gaussian::new(Vector2::zeros(), Matrix2::identity() * 1e-3).unwrap();
        let before = g;
        let r = Matrix2::new(1.0, 0.99, 0.99, 1.0);
        let y = Vector2::new(1e200, 5e199);
        assert!(g.update_joseph(&y, &Matrix2::identity(), &r).is_err());
        assert_eq!(g, before);
    }

    /// Fuzz finding: zero or negative measurement noise, and near-singular priors.
    #[test]
    fn degenerate_noise_is_rejected_and_singular_priors_stay_psd() {
        let c = SVector::<f64, 6>::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
        let p = c * c.transpose();
        let h = SMatrix::<f64, 1, 6>::from_element(1.0);
        let y = SVector::<f64, 1>::new(0.5);
        assert_eq!(
            joseph_correction(&p, &y, &h, &SMatrix::<f64, 1, 1>::zeros()).map(|_| ()),
            Err(EkfError::NotPositiveDefinite { dim: 1 })
        );
        // Nearly noise-free: the Gaussian either stays a valid Gaussian or refuses the update.
        let mut g = Gaussian::new(SVector::<f64, 6>::zeros(), p).unwrap();
        let before = g;
        match g.update_joseph(&y, &h, &SMatrix::<f64, 1, 1>::new(1e-20)) {
            Ok(_) => assert!(validate_covariance(&g.cov).is_ok(), "{}", g.cov),
            Err(_) => assert_eq!(g, before),
        }
        // A negative point covariance in the sequential fallback (singular prior).
        let prior = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::new(
            1.0, 1.0, 1.0, 1.0, 1.0, 0.0,
        ));
        let mut jac = SMatrix::<f64, 3, 6>::zeros();
        jac.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&nalgebra::Matrix3::identity());
        let point = PointMeasurement {
            innovation: Vector3::new(0.1, 0.0, 0.0),
            jacobian: jac,
            cov: -nalgebra::Matrix3::identity() * 0.5,
        };
        assert!(information_correction(&prior, [point]).is_err());
    }

    #[test]
    fn leading_selection_update_equals_the_generic_one() {
        let mut rng = Pcg64::seed_from_u64(33);
        for _ in 0..50 {
            let a = SMatrix::<f64, 12, 12>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let p = a * a.transpose() + SMatrix::<f64, 12, 12>::identity() * 0.1;
            let b = SMatrix::<f64, 6, 6>::from_fn(|_, _| rng.random_range(-0.3..0.3));
            let r = b * b.transpose() + SMatrix::<f64, 6, 6>::identity() * 0.01;
            let y = SVector::<f64, 6>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let mut h = SMatrix::<f64, 6, 12>::zeros();
            h.fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&SMatrix::<f64, 6, 6>::identity());
            let g = joseph_correction(&p, &y, &h, &r).unwrap();
            let l = joseph_correction_leading(&p, &y, &r).unwrap();
            assert!((g.dx - l.dx).norm() < 1e-10 * (1.0 + g.dx.norm()));
            assert!((g.cov - l.cov).norm() < 1e-10 * g.cov.norm());
            assert!((g.report.nis - l.report.nis).abs() < 1e-9 * (1.0 + g.report.nis));
            assert!((g.report.log_likelihood - l.report.log_likelihood).abs() < 1e-9);
        }
    }
    use nalgebra::{DMatrix, DVector, Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_pcg::Pcg64;
    use std::string::ToString;
    use std::vec::Vec;

    /// Agreement of two exact formulations of the same update (information vs stacked).
    const EQUIV_TOL: f64 = 1e-9;
    /// Allowed negative eigenvalue of a propagated covariance, relative to its trace.
    const PSD_EIG_TOL: f64 = 1e-9;

    fn rel_close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1.0)
    }

    fn mat_close<const R: usize, const C: usize>(
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
        tol: f64,
    ) -> bool {
        let scale = a.amax().max(b.amax()).max(1.0);
        (a - b).amax() <= tol * scale
    }

    fn random_mat<const R: usize, const C: usize>(rng: &mut Pcg64, amp: f64) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|_, _| rng.random_range(-amp..amp))
    }

    /// Random symmetric positive definite matrix `B Bᵀ + floor I`.
    fn random_spd<const N: usize>(rng: &mut Pcg64, amp: f64, floor: f64) -> SMatrix<f64, N, N> {
        let b: SMatrix<f64, N, N> = random_mat(rng, amp);
        symmetrize(&(b * b.transpose() + SMatrix::identity() * floor))
    }

    fn sample_normal<const N: usize>(
        rng: &mut Pcg64,
        mean: &SVector<f64, N>,
        cov: &SMatrix<f64, N, N>,
    ) -> SVector<f64, N> {
        let l = Cholesky::new(*cov).unwrap().l();
        let e = SVector::<f64, N>::from_fn(|_, _| rng.sample(StandardNormal));
        mean + l * e
    }

    fn min_eigenvalue<const N: usize>(m: &SMatrix<f64, N, N>) -> f64 {
        let d = DMatrix::from_column_slice(N, N, m.as_slice());
        d.symmetric_eigenvalues().min()
    }

    fn random_points<const N: usize>(rng: &mut Pcg64, count: usize) -> Vec<PointMeasurement<N>> {
        (0..count)
            .map(|_| PointMeasurement {
                innovation: random_mat(rng, 1.0),
                jacobian: random_mat(rng, 1.0),
                cov: random_spd(rng, 0.5, 0.01),
            })
            .collect()
    }

    struct Stacked {
        dx: DVector<f64>,
        cov: DMatrix<f64>,
        nis: f64,
        log_likelihood: f64,
    }

    /// Oracle: the stacked 3K-dimensional Joseph update with dynamic matrices.
    fn stacked_update<const N: usize>(
        cov: &SMatrix<f64, N, N>,
        points: &[PointMeasurement<N>],
    ) -> Stacked {
        let m = 3 * points.len();
        let p = DMatrix::from_column_slice(N, N, cov.as_slice());
        let mut h = DMatrix::zeros(m, N);
        let mut r = DMatrix::zeros(m, m);
        let mut y = DVector::zeros(m);
        for (k, pt) in points.iter().enumerate() {
            h.view_mut((3 * k, 0), (3, N)).copy_from(&pt.jacobian);
            r.view_mut((3 * k, 3 * k), (3, 3)).copy_from(&pt.cov);
            y.rows_mut(3 * k, 3).copy_from(&pt.innovation);
        }
        let s = &h * &p * h.transpose() + &r;
        let chol = s.clone().cholesky().unwrap();
        let gain = (chol.solve(&(&h * &p))).transpose();
        let dx = &gain * &y;
        let a = DMatrix::identity(N, N) - &gain * &h;
        let post = &a * &p * a.transpose() + &gain * &r * gain.transpose();
        let nis = y.dot(&chol.solve(&y));
        let log_likelihood = -0.5 * (nis + chol.ln_determinant() + m as f64 * math::LN_2PI);
        Stacked {
            dx,
            cov: post,
            nis,
            log_likelihood,
        }
    }

    fn assert_matches_stacked<const N: usize>(
        cov: &SMatrix<f64, N, N>,
        points: &[PointMeasurement<N>],
        tol: f64,
    ) {
        let c = information_correction(cov, points.iter().copied()).unwrap();
        let oracle = stacked_update(cov, points);
        let dx_oracle = SVector::<f64, N>::from_column_slice(oracle.dx.as_slice());
        let cov_oracle = SMatrix::<f64, N, N>::from_column_slice(oracle.cov.as_slice());
        assert_eq!(c.report.count, points.len());
        assert!(
            mat_close(&c.dx, &dx_oracle, tol),
            "dx {} vs {}",
            c.dx,
            dx_oracle
        );
        assert!(
            mat_close(&c.cov, &cov_oracle, tol),
            "cov {} vs {}",
            c.cov,
            cov_oracle
        );
        assert!(
            rel_close(c.report.nis, oracle.nis, tol),
            "nis {} vs {}",
            c.report.nis,
            oracle.nis
        );
        assert!(
            rel_close(c.report.log_likelihood, oracle.log_likelihood, tol),
            "ll {} vs {}",
            c.report.log_likelihood,
            oracle.log_likelihood
        );
        assert_eq!(c.cov, c.cov.transpose());
    }

    // (a) Covariance stays symmetric PSD over random predict/update sequences.

    // Test data only; boxing the matrices would just add noise.
    #[allow(clippy::large_enum_variant)]
    #[derive(Debug, Clone)]
    enum Op {
        Predict {
            f: SMatrix<f64, 6, 6>,
            q: SMatrix<f64, 6, 6>,
        },
        Update {
            h: SMatrix<f64, 3, 6>,
            r: Matrix3<f64>,
            y: Vector3<f64>,
        },
    }

    fn mat_strategy<const R: usize, const C: usize>(
        amp: f64,
    ) -> impl Strategy<Value = SMatrix<f64, R, C>> {
        prop::collection::vec(-amp..amp, R * C).prop_map(SMatrix::from_iterator)
    }

    fn op_strategy() -> impl Strategy<Value = Op> {
        let scale = prop::sample::select(&[1e-3, 1.0, 1e3][..]);
        prop_oneof![
            (
                mat_strategy::<6, 6>(0.8),
                mat_strategy::<6, 6>(0.5),
                scale.clone()
            )
                .prop_map(|(f, l, s)| Op::Predict {
                    f,
                    q: l * l.transpose() * s,
                }),
            (
                mat_strategy::<3, 6>(2.0),
                mat_strategy::<3, 3>(1.0),
                mat_strategy::<3, 1>(3.0),
                scale
            )
                .prop_map(|(h, l, y, s)| Op::Update {
                    h,
                    r: (l * l.transpose() + Matrix3::identity() * 1e-3) * s,
                    y,
                }),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn ekf_covariance_stays_symmetric_psd(
            p0 in mat_strategy::<6, 6>(1.0),
            ops in prop::collection::vec(op_strategy(), 1..40),
        ) {
            let mut g = Gaussian::new(SVector::zeros(), p0 * p0.transpose()).unwrap();
            for op in &ops {
                match op {
                    Op::Predict { f, q } => g.predict(f * g.mean, f, q).unwrap(),
                    Op::Update { h, r, y } => {
                        let report = g.update_joseph(y, h, r).unwrap();
                        prop_assert!(report.nis >= 0.0);
                    }
                }
                prop_assert!(g.is_finite());
                prop_assert_eq!(g.cov, g.cov.transpose());
                let scale = g.cov.trace().max(f64::MIN_POSITIVE);
                let min_eig = min_eigenvalue(&g.cov);
                prop_assert!(min_eig >= -PSD_EIG_TOL * scale, "min eig {} trace {}", min_eig, scale);
                prop_assert_eq!(validate_covariance(&g.cov), Ok(()));
            }
        }

        /// (b) as a property, N = 6: information form equals the stacked update.
        #[test]
        fn ekf_information_equals_stacked_prop(seed in any::<u64>(), count in 1_usize..60) {
            let mut rng = Pcg64::seed_from_u64(seed);
            let cov = random_spd::<6>(&mut rng, 1.0, 0.1);
            let points = random_points::<6>(&mut rng, count);
            assert_matches_stacked(&cov, &points, EQUIV_TOL);
        }
    }

    // (b) Information form equals the stacked Joseph update.

    fn check_information_vs_stacked<const N: usize>(seed: u64, trials: usize) {
        let mut rng = Pcg64::seed_from_u64(seed);
        for _ in 0..trials {
            let count = rng.random_range(1..=60);
            let cov = random_spd::<N>(&mut rng, 1.0, 0.1);
            let points = random_points::<N>(&mut rng, count);
            assert_matches_stacked(&cov, &points, EQUIV_TOL);
        }
    }

    #[test]
    fn ekf_information_equals_stacked_n6() {
        check_information_vs_stacked::<6>(1, 200);
    }

    #[test]
    fn ekf_information_equals_stacked_n12() {
        check_information_vs_stacked::<12>(2, 200);
    }

    #[test]
    fn ekf_information_singular_prior_uses_exact_fallback() {
        let mut rng = Pcg64::seed_from_u64(3);
        for _ in 0..50 {
            // Rank-9 prior: P⁻¹ does not exist.
            let b: SMatrix<f64, 12, 9> = random_mat(&mut rng, 1.0);
            let cov = symmetrize(&(b * b.transpose()));
            assert!(information_prior(&cov).is_none());
            let count = rng.random_range(1..=60);
            let points = random_points::<12>(&mut rng, count);
            assert_matches_stacked(&cov, &points, EQUIV_TOL);
        }
    }

    #[test]
    fn ekf_information_ill_conditioned_prior_uses_fallback() {
        let mut rng = Pcg64::seed_from_u64(4);
        for _ in 0..20 {
            // Nearly rank-5 prior: correlation condition far above the threshold.
            let b: SMatrix<f64, 6, 5> = random_mat(&mut rng, 1.0);
            let cov = symmetrize(&(b * b.transpose() + SMatrix::identity() * 1e-12));
            assert!(Cholesky::new(cov).is_some());
            assert!(information_prior(&cov).is_none());
            let points = random_points::<6>(&mut rng, 20);
            assert_matches_stacked(&cov, &points, EQUIV_TOL);
        }
    }

    #[test]
    fn ekf_information_is_unit_invariant() {
        // Badly scaled but well correlated prior (one component in other units): stays in
        // information form, and the result transforms exactly with the units.
        let mut rng = Pcg64::seed_from_u64(12);
        for _ in 0..20 {
            let cov = random_spd::<6>(&mut rng, 1.0, 0.1);
            let points = random_points::<6>(&mut rng, 30);
            let d = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::from_fn(|i, _| {
                10f64.powi(3 * i as i32 - 6)
            }));
            let cov_scaled = symmetrize(&(d * cov * d));
            assert!(information_prior(&cov_scaled).is_some());
            let scaled_points: Vec<_> = points
                .iter()
                .map(|p| PointMeasurement {
                    jacobian: p.jacobian * d.try_inverse().unwrap(),
                    ..*p
                })
                .collect();
            let a = information_correction(&cov, points).unwrap();
            let b = information_correction(&cov_scaled, scaled_points).unwrap();
            let d_inv = d.try_inverse().unwrap();
            assert!(mat_close(&a.dx, &(d_inv * b.dx), EQUIV_TOL));
            assert!(mat_close(&a.cov, &(d_inv * b.cov * d_inv), EQUIV_TOL));
            assert!(rel_close(a.report.nis, b.report.nis, EQUIV_TOL));
            assert!(rel_close(
                a.report.log_likelihood,
                b.report.log_likelihood,
                EQUIV_TOL
            ));
        }
    }

    #[test]
    fn ekf_information_rejects_indefinite_prior() {
        let cov = SMatrix::<f64, 4, 4>::from_diagonal(&nalgebra::Vector4::new(1.0, -1.0, 1.0, 1.0));
        let mut rng = Pcg64::seed_from_u64(5);
        let points = random_points::<4>(&mut rng, 2);
        assert_eq!(
            information_correction(&cov, points),
            Err(EkfError::NotPositiveDefinite { dim: 4 })
        );
    }

    #[test]
    fn ekf_information_empty_batch_changes_nothing() {
        let mut rng = Pcg64::seed_from_u64(6);
        let mut g = Gaussian::new(
            random_mat(&mut rng, 1.0),
            random_spd::<12>(&mut rng, 1.0, 0.1),
        )
        .unwrap();
        let before = g;
        let report = g.update_information(core::iter::empty()).unwrap();
        assert_eq!(
            report,
            BatchReport {
                count: 0,
                nis: 0.0,
                log_likelihood: 0.0
            }
        );
        assert_eq!(g, before);
    }

    #[test]
    fn ekf_information_rejects_bad_point_cov() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut g =
            Gaussian::new(SVector::<f64, 6>::zeros(), random_spd(&mut rng, 1.0, 0.1)).unwrap();
        let before = g;
        let mut points = random_points::<6>(&mut rng, 5);
        points[3].cov = Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 1.0));
        assert_eq!(
            g.update_information(points),
            Err(EkfError::NotPositiveDefinite { dim: 3 })
        );
        assert_eq!(g, before);
    }

    // (c) Sequential updates equal the batch (linear case).

    #[test]
    fn ekf_point_by_point_equals_batch() {
        let mut rng = Pcg64::seed_from_u64(8);
        for _ in 0..50 {
            let truth: SVector<f64, 12> = random_mat(&mut rng, 2.0);
            let prior =
                Gaussian::new(SVector::zeros(), random_spd::<12>(&mut rng, 1.0, 0.1)).unwrap();
            // Linear measurements z = H x + v; innovations are taken at each filter's own mean.
            let count = rng.random_range(1..=30);
            let meas: Vec<(SMatrix<f64, 3, 12>, Matrix3<f64>, Vector3<f64>)> = (0..count)
                .map(|_| {
                    let h: SMatrix<f64, 3, 12> = random_mat(&mut rng, 1.0);
                    let r = random_spd::<3>(&mut rng, 0.5, 0.01);
                    let z = sample_normal(&mut rng, &(h * truth), &r);
                    (h, r, z)
                })
                .collect();

            let mut batch = prior;
            let points: Vec<_> = meas
                .iter()
                .map(|(h, r, z)| PointMeasurement {
                    innovation: z - h * prior.mean,
                    jacobian: *h,
                    cov: *r,
                })
                .collect();
            let batch_report = batch.update_information(points).unwrap();

            let mut seq = prior;
            let (mut nis, mut ll) = (0.0, 0.0);
            for (h, r, z) in &meas {
                let rep = seq.update_joseph(&(z - h * seq.mean), h, r).unwrap();
                nis += rep.nis;
                ll += rep.log_likelihood;
            }
            assert!(mat_close(&batch.mean, &seq.mean, EQUIV_TOL));
            assert!(mat_close(&batch.cov, &seq.cov, EQUIV_TOL));
            assert!(rel_close(batch_report.nis, nis, EQUIV_TOL));
            assert!(rel_close(batch_report.log_likelihood, ll, EQUIV_TOL));
        }
    }

    #[test]
    fn ekf_scalar_by_scalar_equals_batch() {
        let mut rng = Pcg64::seed_from_u64(9);
        for _ in 0..50 {
            let prior = Gaussian::new(
                random_mat(&mut rng, 1.0),
                random_spd::<6>(&mut rng, 1.0, 0.1),
            )
            .unwrap();
            let count = rng.random_range(1..=20);
            let points: Vec<PointMeasurement<6>> = (0..count)
                .map(|_| PointMeasurement {
                    innovation: random_mat(&mut rng, 1.0),
                    jacobian: random_mat(&mut rng, 1.0),
                    cov: Matrix3::from_fn(|i, j| {
                        if i == j {
                            rng.random_range(0.01..1.0)
                        } else {
                            0.0
                        }
                    }),
                })
                .collect();

            let mut batch = prior;
            let batch_report = batch.update_information(points.iter().copied()).unwrap();

            let mut seq = prior;
            let (mut nis, mut ll) = (0.0, 0.0);
            for p in &points {
                for k in 0..3 {
                    let h = p.jacobian.fixed_rows::<1>(k).into_owned();
                    // Innovation at the original mean, moved to the current one (linear model).
                    let y = Vector1::new(p.innovation[k]) - h * (seq.mean - prior.mean);
                    let rep = seq
                        .update_joseph(&y, &h, &Matrix1::new(p.cov[(k, k)]))
                        .unwrap();
                    nis += rep.nis;
                    ll += rep.log_likelihood;
                }
            }
            assert!(mat_close(&batch.mean, &seq.mean, EQUIV_TOL));
            assert!(mat_close(&batch.cov, &seq.cov, EQUIV_TOL));
            assert!(rel_close(batch_report.nis, nis, EQUIV_TOL));
            assert!(rel_close(batch_report.log_likelihood, ll, EQUIV_TOL));
        }
    }

    // (d) Non-finite inputs are rejected and leave the state unchanged.

    struct BadProcess {
        mean_nan: bool,
        jac_nan: bool,
        noise_nan: bool,
    }

    impl ProcessModel<2> for BadProcess {
        fn predict(&self, mean: &Vector2<f64>, _dt_secs: f64) -> (Vector2<f64>, Matrix2<f64>) {
            let mut m = *mean;
            let mut f = Matrix2::identity();
            if self.mean_nan {
                m[1] = f64::NAN;
            }
            if self.jac_nan {
                f[(0, 1)] = f64::INFINITY;
            }
            (m, f)
        }
        fn noise(&self, _mean: &Vector2<f64>, _dt_secs: f64) -> Matrix2<f64> {
            let mut q = Matrix2::identity();
            if self.noise_nan {
                q[(1, 1)] = f64::NAN;
            }
            q
        }
    }

    struct BadMeasurement {
        pred_nan: bool,
        jac_nan: bool,
        noise_nan: bool,
    }

    impl MeasurementModel<2, 1> for BadMeasurement {
        fn predict(&self, mean: &Vector2<f64>) -> (Vector1<f64>, Matrix1x2<f64>) {
            let z = if self.pred_nan {
                Vector1::new(f64::NAN)
            } else {
                Vector1::new(mean[0])
            };
            let h = if self.jac_nan {
                Matrix1x2::new(f64::NAN, 0.0)
            } else {
                Matrix1x2::new(1.0, 0.0)
            };
            (z, h)
        }
        fn noise(&self, _mean: &Vector2<f64>) -> Matrix1<f64> {
            Matrix1::new(if self.noise_nan { f64::INFINITY } else { 1.0 })
        }
    }

    fn assert_non_finite<T: core::fmt::Debug>(r: Result<T, EkfError>) {
        assert!(matches!(r, Err(EkfError::NonFinite { .. })), "{r:?}");
    }

    #[test]
    fn ekf_non_finite_inputs_leave_state_unchanged() {
        let g0 = Gaussian::new(Vector2::new(1.0, 2.0), Matrix2::new(2.0, 0.5, 0.5, 1.0)).unwrap();
        let nan = f64::NAN;
        let f = Matrix2::new(1.0, 0.1, 0.0, 1.0);
        let q = Matrix2::identity() * 0.01;
        let h = Matrix1x2::new(1.0, 0.0);
        let r = Matrix1::new(0.5);
        let y = Vector1::new(0.3);
        let mut g = g0;

        assert_non_finite(g.predict(Vector2::new(nan, 0.0), &f, &q));
        assert_non_finite(g.predict(g0.mean, &Matrix2::new(1.0, nan, 0.0, 1.0), &q));
        assert_non_finite(g.predict(g0.mean, &f, &Matrix2::new(1.0, 0.0, 0.0, f64::INFINITY)));
        // Overflow of F P Fᵀ.
        assert_non_finite(g.predict(g0.mean, &(f * 1e200), &q));
        for dt in [nan, f64::INFINITY, f64::NEG_INFINITY] {
            let ok = BadProcess {
                mean_nan: false,
                jac_nan: false,
                noise_nan: false,
            };
            assert_non_finite(g.predict_with(&ok, dt));
        }
        for (mean_nan, jac_nan, noise_nan) in [
            (true, false, false),
            (false, true, false),
            (false, false, true),
        ] {
            assert_non_finite(g.predict_with(
                &BadProcess {
                    mean_nan,
                    jac_nan,
                    noise_nan,
                },
                0.1,
            ));
        }
        assert_eq!(g, g0);

        assert_non_finite(g.update_joseph(&Vector1::new(nan), &h, &r));
        assert_non_finite(g.update_joseph(&y, &Matrix1x2::new(f64::INFINITY, 0.0), &r));
        assert_non_finite(g.update_joseph(&y, &h, &Matrix1::new(nan)));
        assert_non_finite(g.update_with(
            &BadMeasurement {
                pred_nan: false,
                jac_nan: false,
                noise_nan: false,
            },
            &Vector1::new(nan),
        ));
        for (pred_nan, jac_nan, noise_nan) in [
            (true, false, false),
            (false, true, false),
            (false, false, true),
        ] {
            assert_non_finite(g.update_with(
                &BadMeasurement {
                    pred_nan,
                    jac_nan,
                    noise_nan,
                },
                &Vector1::new(1.0),
            ));
        }
        assert_eq!(g, g0);

        let good = PointMeasurement {
            innovation: Vector3::new(0.1, 0.2, 0.3),
            jacobian: SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 1.0, 1.0, 1.0),
            cov: Matrix3::identity(),
        };
        let mut bad_y = good;
        bad_y.innovation[2] = nan;
        let mut bad_h = good;
        bad_h.jacobian[(1, 1)] = f64::INFINITY;
        let mut bad_r = good;
        bad_r.cov[(0, 0)] = nan;
        for bad in [bad_y, bad_h, bad_r] {
            assert_non_finite(g.update_information([good, bad, good]));
            assert_eq!(g, g0);
        }

        // Non-PD innovation covariance, and a state that already holds NaN.
        assert_eq!(
            g.update_joseph(&y, &h, &Matrix1::new(-10.0)),
            Err(EkfError::NotPositiveDefinite { dim: 1 })
        );
        assert_eq!(g, g0);
        let mut poisoned = g0;
        poisoned.cov[(0, 1)] = nan;
        let before = poisoned;
        assert_non_finite(poisoned.update_joseph(&y, &h, &r));
        assert_non_finite(poisoned.predict(g0.mean, &f, &q));
        assert_non_finite(poisoned.update_information([good]));
        let bits = |g: &Gaussian<2>| {
            g.mean
                .iter()
                .chain(g.cov.iter())
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&poisoned), bits(&before));
    }

    #[test]
    fn ekf_new_validates() {
        let nan = f64::NAN;
        assert_non_finite(Gaussian::new(Vector2::new(nan, 0.0), Matrix2::identity()));
        assert_non_finite(Gaussian::new(
            Vector2::zeros(),
            Matrix2::new(1.0, nan, nan, 1.0),
        ));
        assert_eq!(
            Gaussian::new(Vector2::zeros(), Matrix2::new(1.0, 0.5, 0.4, 1.0)),
            Err(EkfError::NotSymmetric { row: 1, col: 0 })
        );
        assert_eq!(
            Gaussian::new(Vector2::zeros(), Matrix2::new(1.0, 2.0, 2.0, 1.0)),
            Err(EkfError::NotPositiveDefinite { dim: 2 })
        );
        assert_eq!(
            Gaussian::new(Vector2::zeros(), Matrix2::new(-1e-3, 0.0, 0.0, 1.0)),
            Err(EkfError::NotPositiveDefinite { dim: 2 })
        );
        // Singular, zero and mixed-unit covariances are valid.
        assert!(Gaussian::new(Vector2::zeros(), Matrix2::new(1.0, 1.0, 1.0, 1.0)).is_ok());
        assert!(Gaussian::new(Vector2::zeros(), Matrix2::zeros()).is_ok());
        assert!(Gaussian::new(Vector2::zeros(), Matrix2::new(1e-12, 0.9e-3, 0.9e-3, 1e6)).is_ok());
        assert!(Gaussian::new(Vector2::zeros(), Matrix2::new(1e-12, 1.1e-3, 1.1e-3, 1e6)).is_err());
        // Rounding-level asymmetry is accepted and removed.
        let g = Gaussian::new(Vector2::zeros(), Matrix2::new(2.0, 0.5, 0.5 + 1e-15, 1.0)).unwrap();
        assert_eq!(g.cov, g.cov.transpose());
    }

    #[test]
    fn ekf_error_display() {
        assert_eq!(
            EkfError::NonFinite { what: "innovation" }.to_string(),
            "non-finite value in innovation"
        );
        assert_eq!(
            EkfError::NotPositiveDefinite { dim: 3 }.to_string(),
            "3x3 matrix is not positive definite"
        );
        assert_eq!(
            EkfError::NotSymmetric { row: 2, col: 1 }.to_string(),
            "covariance is not symmetric at (2, 1)"
        );
        let e: &dyn core::error::Error = &EkfError::NotPositiveDefinite { dim: 1 };
        assert!(e.source().is_none());
    }

    // (e) 1-D constant-velocity filter against hand-computed numbers.

    struct ConstantVelocity {
        accel_psd: f64,
    }

    impl ProcessModel<2> for ConstantVelocity {
        fn predict(&self, mean: &Vector2<f64>, dt_secs: f64) -> (Vector2<f64>, Matrix2<f64>) {
            let f = Matrix2::new(1.0, dt_secs, 0.0, 1.0);
            (f * mean, f)
        }
        fn noise(&self, _mean: &Vector2<f64>, dt_secs: f64) -> Matrix2<f64> {
            let (t, q) = (dt_secs, self.accel_psd);
            Matrix2::new(t * t * t / 3.0, t * t / 2.0, t * t / 2.0, t) * q
        }
    }

    struct Position {
        var_m2: f64,
    }

    impl MeasurementModel<2, 1> for Position {
        fn predict(&self, mean: &Vector2<f64>) -> (Vector1<f64>, Matrix1x2<f64>) {
            (Vector1::new(mean[0]), Matrix1x2::new(1.0, 0.0))
        }
        fn noise(&self, _mean: &Vector2<f64>) -> Matrix1<f64> {
            Matrix1::new(self.var_m2)
        }
    }

    #[test]
    fn ekf_constant_velocity_by_hand() {
        const HAND_TOL: f64 = 1e-12;
        let mut g = Gaussian::new(Vector2::new(0.0, 1.0), Matrix2::identity()).unwrap();
        g.predict_with(&ConstantVelocity { accel_psd: 3.0 }, 1.0)
            .unwrap();
        // x = [1, 1]; F P Fᵀ = [[2, 1], [1, 1]]; Q = 3 [[1/3, 1/2], [1/2, 1]].
        assert!(mat_close(&g.mean, &Vector2::new(1.0, 1.0), HAND_TOL));
        assert!(mat_close(
            &g.cov,
            &Matrix2::new(3.0, 2.5, 2.5, 4.0),
            HAND_TOL
        ));

        let report = g
            .update_with(&Position { var_m2: 1.0 }, &Vector1::new(2.0))
            .unwrap();
        // y = 1, S = 4, K = [0.75, 0.625], P' = P − K S Kᵀ.
        assert!(mat_close(&g.mean, &Vector2::new(1.75, 1.625), HAND_TOL));
        assert!(mat_close(
            &g.cov,
            &Matrix2::new(0.75, 0.625, 0.625, 2.4375),
            HAND_TOL
        ));
        assert_eq!(report.innovation, Vector1::new(1.0));
        assert!(rel_close(report.nis, 0.25, HAND_TOL));
        let ll = -0.5 * (0.25 + 4.0_f64.ln() + (2.0 * core::f64::consts::PI).ln());
        assert!(rel_close(report.log_likelihood, ll, HAND_TOL));
        assert!(rel_close(
            log_gaussian_density(&Vector1::new(1.0), &Matrix1::new(4.0)).unwrap(),
            ll,
            HAND_TOL
        ));
        // NEES of the truth [2, 1]: d = [0.25, −0.625].
        let d = Vector2::new(0.25, -0.625);
        let expected = d.dot(
            &(Matrix2::new(0.75, 0.625, 0.625, 2.4375)
                .try_inverse()
                .unwrap()
                * d),
        );
        assert!(rel_close(
            g.nees(&Vector2::new(2.0, 1.0)).unwrap(),
            expected,
            HAND_TOL
        ));
        assert_eq!(
            Gaussian::new(Vector2::zeros(), Matrix2::zeros())
                .unwrap()
                .mahalanobis_sq(&Vector2::zeros()),
            None
        );
    }

    #[test]
    fn ekf_propagate_and_joseph_pure_functions_match_methods() {
        let mut rng = Pcg64::seed_from_u64(10);
        let g0 = Gaussian::new(
            random_mat(&mut rng, 1.0),
            random_spd::<6>(&mut rng, 1.0, 0.1),
        )
        .unwrap();
        let f: SMatrix<f64, 6, 6> = random_mat(&mut rng, 0.5);
        let q = random_spd::<6>(&mut rng, 0.2, 0.0);
        let mut g = g0;
        g.predict(f * g.mean, &f, &q).unwrap();
        assert_eq!(g.cov, propagate_covariance(&g0.cov, &f, &q).unwrap());
        let h: SMatrix<f64, 3, 6> = random_mat(&mut rng, 1.0);
        let r = random_spd::<3>(&mut rng, 0.5, 0.01);
        let y: Vector3<f64> = random_mat(&mut rng, 1.0);
        let c = joseph_correction(&g.cov, &y, &h, &r).unwrap();
        let before = g;
        let rep = g.update_joseph(&y, &h, &r).unwrap();
        assert_eq!(g.mean, before.mean + c.dx);
        assert_eq!(g.cov, c.cov);
        assert_eq!(rep, c.report);
    }

    // (f) NIS of a correct filter averages M; NEES averages N.

    #[test]
    fn ekf_nis_and_nees_are_chi_square_on_average() {
        const TRIALS: usize = 4000;
        let mut rng = Pcg64::seed_from_u64(11);
        let (mut nis_sum, mut nees_sum, mut batch_nis_sum) = (0.0, 0.0, 0.0);
        let mut batch_dims = 0;
        for _ in 0..TRIALS {
            let prior = Gaussian::new(
                random_mat::<6, 1>(&mut rng, 1.0),
                random_spd::<6>(&mut rng, 1.0, 0.1),
            )
            .unwrap();
            let truth = sample_normal(&mut rng, &prior.mean, &prior.cov);

            let h: SMatrix<f64, 3, 6> = random_mat(&mut rng, 1.0);
            let r = random_spd::<3>(&mut rng, 0.5, 0.01);
            let z = sample_normal(&mut rng, &(h * truth), &r);
            let mut g = prior;
            nis_sum += g.update_joseph(&(z - h * g.mean), &h, &r).unwrap().nis;
            nees_sum += g.nees(&truth).unwrap();

            let count = rng.random_range(1..=5);
            let points: Vec<PointMeasurement<6>> = (0..count)
                .map(|_| {
                    let jacobian: SMatrix<f64, 3, 6> = random_mat(&mut rng, 1.0);
                    let cov = random_spd::<3>(&mut rng, 0.5, 0.01);
                    let z = sample_normal(&mut rng, &(jacobian * truth), &cov);
                    PointMeasurement {
                        innovation: z - jacobian * prior.mean,
                        jacobian,
                        cov,
                    }
                })
                .collect();
            batch_nis_sum += prior.clone().update_information(points).unwrap().nis;
            batch_dims += 3 * count;
        }
        // Means of χ²(k) over T trials have standard deviation √(2k/T): 0.055 for k = 3.
        let nis_mean = nis_sum / TRIALS as f64;
        let nees_mean = nees_sum / TRIALS as f64;
        let batch_ratio = batch_nis_sum / batch_dims as f64;
        assert!((nis_mean - 3.0).abs() < 0.3, "mean NIS {nis_mean}");
        assert!((nees_mean - 6.0).abs() < 0.5, "mean NEES {nees_mean}");
        assert!(
            (batch_ratio - 1.0).abs() < 0.1,
            "batch NIS / dim {batch_ratio}"
        );
    }
}
