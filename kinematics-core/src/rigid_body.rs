//! The rigid-body motion filter of paper 004 (§IV-B): pose and velocity of one rigid body from the
//! 3-D positions of its features.
//!
//! # State
//!
//! * `pose`: the body's displacement since its birth, in the camera frame: a feature first seen at
//!   `birth` (camera frame, at body birth) is now at `pose * birth`.
//! * `velocity`: a spatial twist (camera frame) so that over a short `dt` the pose moves as
//!   `pose(t + dt) = exp(velocity · dt) · pose(t)`. Unlike OMIP the velocity is filtered, not a
//!   finite difference of poses.
//! * `cov`: 12×12 covariance of the error state `[δpose; δvelocity]`, with the pose error a *left*
//!   perturbation (`pose_true = exp(δpose) · pose`) and both parts in the `[ω; v]` order of
//!   [`crate::se3`].
//!
//! # Step
//!
//! Each step runs the three process models of the paper in parallel — constant velocity, sudden
//! stop and an external prediction supplied by the kinematic level — gates every feature by its
//! Mahalanobis distance under each prediction, scores each prediction by a robust measurement
//! likelihood (a Gaussian truncated at the gate, so outliers cost a bounded amount instead of
//! deciding by feature counts as OMIP does), keeps the likeliest and folds its inliers in with the
//! information-form update of [`crate::ekf`]. Nothing is allocated: the caller passes the feature
//! slice and an inlier mask of the same length.
//!
//! Besides the filtered state, each step reports the pose supported by *this frame's* features
//! alone (a few Gauss–Newton iterations from the prediction). Those single-frame poses have
//! independent errors from frame to frame, which is what the joint filters need as measurements:
//! feeding them the filtered state would count every frame's information many times over.

use core::fmt;

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::ekf::{information_correction, EkfError, PointMeasurement};
use crate::math;
use crate::se3::{point_left_jacobian, se3_left_jacobian, Se3, Twist};

/// 12×12 matrix.
pub type Matrix12 = SMatrix<f64, 12, 12>;
/// 12-vector.
pub type Vector12 = SMatrix<f64, 12, 1>;

/// χ² quantile with 3 degrees of freedom at 99.9 %: the default feature gate.
pub const CHI2_3DOF_999: f64 = 16.266;
/// Gauss–Newton iterations for the single-frame pose.
const FRAME_POSE_ITERATIONS: usize = 3;

/// Why a rigid-body step failed. The filter state is unchanged when an error is returned.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RigidBodyError {
    /// `dt_secs` is negative or not finite (time must come from frame timestamps and not go back).
    InvalidDt {
        /// The offending time step.
        dt_secs: f64,
    },
    /// The feature slice and the inlier mask have different lengths.
    MaskLength {
        /// Number of features.
        features: usize,
        /// Length of the mask.
        mask: usize,
    },
    /// A supplied prediction or initial state is not finite.
    NonFiniteState,
    /// Fewer gated inliers than [`RigidBodyParams::min_inliers`] under every process model.
    TooFewInliers {
        /// Inliers of the best process model.
        inliers: usize,
    },
    /// The numerical update failed.
    Ekf(EkfError),
}

impl fmt::Display for RigidBodyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidDt { dt_secs } => {
                write!(f, "invalid time step {dt_secs} s: must be finite and >= 0")
            }
            Self::MaskLength { features, mask } => write!(
                f,
                "inlier mask has length {mask} but there are {features} features"
            ),
            Self::NonFiniteState => write!(f, "rigid-body state or prediction is not finite"),
            Self::TooFewInliers { inliers } => {
                write!(f, "only {inliers} features agree with the body's motion")
            }
            Self::Ekf(e) => write!(f, "rigid-body update failed: {e}"),
        }
    }
}

impl core::error::Error for RigidBodyError {}

impl From<EkfError> for RigidBodyError {
    fn from(e: EkfError) -> Self {
        Self::Ekf(e)
    }
}

/// Parameters of the rigid-body filter, with defaults for hand- or robot-moved household objects
/// seen by an RGB-D camera at 15–30 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyParams {
    /// Spectral density of the angular acceleration white noise about the body's pivot,
    /// `(rad/s²)²·s` (default 4.0: an object can start or stop rotating within a fraction of a
    /// second).
    pub angular_accel_psd: f64,
    /// Spectral density of the linear acceleration white noise, `(m/s²)²·s` (default 0.5).
    pub linear_accel_psd: f64,
    /// Velocity standard deviations about the pivot after a sudden stop, `[rad/s, m/s]` (default
    /// `[0.05, 0.01]`).
    pub stop_velocity_std: [f64; 2],
    /// Mahalanobis gate (squared, 3 dof) for a feature to count as explained (default 99.9 %).
    pub gate_chi2: f64,
    /// Minimum number of inliers for an update (default 3: three non-collinear points fix a pose).
    pub min_inliers: usize,
    /// The body counts as moving, and the sudden-stop model is tried, when its velocity differs
    /// from zero by more than this squared Mahalanobis distance (6 dof; default 16.8, 99 %).
    pub moving_chi2: f64,
}

impl Default for RigidBodyParams {
    fn default() -> Self {
        Self {
            angular_accel_psd: 4.0,
            linear_accel_psd: 0.5,
            stop_velocity_std: [0.05, 0.01],
            gate_chi2: CHI2_3DOF_999,
            min_inliers: 3,
            moving_chi2: 16.81,
        }
    }
}

/// Noise model of a 3-D feature measured by an RGB-D camera.
///
/// The paper sets the covariance proportional to depth² and inversely proportional to the tracking
/// score. This model is isotropic: `σ = (sigma_floor_m + sigma_per_m2 · z²) / quality`, with the
/// quality clamped to `[min_quality, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureNoise {
    /// Depth-independent part of σ (m), from pixel tracking noise (default 0.001).
    pub sigma_floor_m: f64,
    /// σ per squared metre of depth (Kinect-class sensors: default 0.0029 m/m²).
    pub sigma_per_m2: f64,
    /// Lower clamp on the tracking quality (default 0.1).
    pub min_quality: f64,
}

impl Default for FeatureNoise {
    fn default() -> Self {
        Self {
            sigma_floor_m: 0.001,
            sigma_per_m2: 0.0029,
            min_quality: 0.1,
        }
    }
}

impl FeatureNoise {
    /// Covariance of a feature at depth `depth_m` tracked with `quality ∈ (0, 1]` (1 = perfect).
    #[must_use]
    pub fn covariance(&self, depth_m: f64, quality: f64) -> Matrix3<f64> {
        let q = if quality.is_finite() {
            quality.clamp(self.min_quality, 1.0)
        } else {
            self.min_quality
        };
        let z = if depth_m.is_finite() {
            depth_m.abs()
        } else {
            0.0
        };
        let sigma = (self.sigma_floor_m + self.sigma_per_m2 * z * z) / q;
        Matrix3::identity() * (sigma * sigma)
    }
}

/// One feature of a body in the current frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureObservation {
    /// Position when the body was born (camera frame, m).
    pub birth: Vector3<f64>,
    /// Covariance of `birth`.
    pub birth_cov: Matrix3<f64>,
    /// Position now (camera frame, m).
    pub current: Vector3<f64>,
    /// Covariance of `current`.
    pub cov: Matrix3<f64>,
}

impl FeatureObservation {
    fn is_finite(&self) -> bool {
        self.birth
            .iter()
            .chain(self.current.iter())
            .chain(self.birth_cov.iter())
            .chain(self.cov.iter())
            .all(|x| x.is_finite())
    }
}

/// Pose, velocity and their joint covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Displacement since birth: `current = pose * birth`.
    pub pose: Se3,
    /// Spatial velocity twist (camera frame).
    pub velocity: Twist,
    /// Covariance of `[δpose; δvelocity]` (left perturbation, `[ω; v]` order).
    pub cov: Matrix12,
}

impl BodyState {
    /// A body at rest at its birth pose, with the standard deviations `[rad/s, m/s]` of the
    /// initial velocity about `pivot` (camera frame, typically the centroid of its features) and
    /// a tiny pose uncertainty.
    #[must_use]
    pub fn at_rest(pivot: &Vector3<f64>, velocity_std: [f64; 2]) -> Self {
        let mut cov = Matrix12::zeros();
        for i in 0..6 {
            cov[(i, i)] = 1e-10;
        }
        cov.fixed_view_mut::<6, 6>(6, 6).copy_from(&twist_cov_about(
            pivot,
            velocity_std[0] * velocity_std[0],
            velocity_std[1] * velocity_std[1],
        ));
        Self {
            pose: Se3::IDENTITY,
            velocity: Twist::ZERO,
            cov,
        }
    }

    /// `true` when pose, velocity and covariance are finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.pose.is_finite() && self.velocity.is_finite() && self.cov.iter().all(|x| x.is_finite())
    }

    /// The 6×6 covariance of the pose part.
    #[must_use]
    pub fn pose_cov(&self) -> Matrix6<f64> {
        self.cov.fixed_view::<6, 6>(0, 0).into_owned()
    }
}

/// The process model that won a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessKind {
    /// Constant velocity.
    ConstantVelocity,
    /// Sudden stop (velocity reset to zero).
    Stop,
    /// The prediction supplied by the kinematic level.
    External,
}

/// The outcome of one filter step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The process model whose prediction explained the features best.
    pub process: ProcessKind,
    /// Number of gated inliers used in the update.
    pub inliers: usize,
    /// Robust (gate-truncated) log-likelihood of all features under the winning prediction.
    pub score: f64,
    /// Normalised innovation squared of the inliers' stacked measurement.
    pub nis: f64,
    /// The pose supported by this frame's inliers alone, with its 6×6 covariance (left
    /// perturbation) from this frame's noise only, without the birth noise shared by all frames
    /// ([`fit_pose`] with `include_birth_noise = false`). `None` when the inliers do not fix a
    /// pose (e.g. collinear).
    pub frame_pose: Option<(Se3, Matrix6<f64>)>,
}

/// One rigid body's motion filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyFilter {
    params: RigidBodyParams,
    state: BodyState,
    /// The point of the body (at birth, camera frame) about which accelerations are modelled.
    pivot_birth: Vector3<f64>,
}

impl RigidBodyFilter {
    /// A filter starting from `initial`; `pivot_birth` is a point of the body at its birth
    /// (camera frame, typically the centroid of its features) about which accelerations and
    /// sudden stops are modelled.
    ///
    /// # Errors
    /// [`RigidBodyError::NonFiniteState`] when `initial` or `pivot_birth` is not finite.
    pub fn new(
        params: RigidBodyParams,
        initial: BodyState,
        pivot_birth: Vector3<f64>,
    ) -> Result<Self, RigidBodyError> {
        if !initial.is_finite() || !pivot_birth.iter().all(|x| x.is_finite()) {
            return Err(RigidBodyError::NonFiniteState);
        }
        Ok(Self {
            params,
            state: initial,
            pivot_birth,
        })
    }

    /// The pivot point now (camera frame).
    #[must_use]
    pub fn pivot(&self) -> Vector3<f64> {
        self.state.pose.transform_point(&self.pivot_birth)
    }

    /// The current estimate.
    #[must_use]
    pub fn state(&self) -> &BodyState {
        &self.state
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &RigidBodyParams {
        &self.params
    }

    /// Constant-velocity prediction of the state `dt_secs` ahead (used for KLT guesses too).
    ///
    /// # Errors
    /// [`RigidBodyError::InvalidDt`] for negative or non-finite `dt_secs`.
    pub fn predict_constant_velocity(&self, dt_secs: f64) -> Result<BodyState, RigidBodyError> {
        check_dt(dt_secs)?;
        Ok(predict_constant_velocity(
            &self.state,
            [self.params.angular_accel_psd, self.params.linear_accel_psd],
            &self.pivot(),
            dt_secs,
        ))
    }

    /// Sudden-stop prediction: pose kept, velocity reset to zero with
    /// [`RigidBodyParams::stop_velocity_std`].
    ///
    /// # Errors
    /// [`RigidBodyError::InvalidDt`] for negative or non-finite `dt_secs`.
    pub fn predict_stop(&self, dt_secs: f64) -> Result<BodyState, RigidBodyError> {
        check_dt(dt_secs)?;
        let s = &self.state;
        let mut cov = Matrix12::zeros();
        let pivot = self.pivot();
        let q = white_accel_noise(
            [self.params.angular_accel_psd, self.params.linear_accel_psd],
            &pivot,
            dt_secs,
        );
        cov.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&(s.cov.fixed_view::<6, 6>(0, 0) + q.fixed_view::<6, 6>(0, 0)));
        let [sw, sv] = self.params.stop_velocity_std;
        cov.fixed_view_mut::<6, 6>(6, 6)
            .copy_from(&twist_cov_about(&pivot, sw * sw, sv * sv));
        Ok(BodyState {
            pose: s.pose,
            velocity: Twist::ZERO,
            cov,
        })
    }

    /// `true` when the velocity differs from zero by more than
    /// [`RigidBodyParams::moving_chi2`] (squared Mahalanobis distance, 6 dof).
    #[must_use]
    pub fn is_moving(&self) -> bool {
        let v = self.state.velocity.to_vector();
        let p = symmetrize6(&self.state.cov.fixed_view::<6, 6>(6, 6).into_owned());
        nalgebra::Cholesky::new(p).is_some_and(|c| v.dot(&c.solve(&v)) > self.params.moving_chi2)
    }

    /// Squared Mahalanobis distance of a feature under the current state (for assigning features
    /// to the body that predicts them best).
    #[must_use]
    pub fn mahalanobis_sq(&self, feature: &FeatureObservation) -> Option<f64> {
        let g = gate_feature(&self.state, feature)?;
        Some(g.d2)
    }

    /// One filter step: predict with every process model, keep the likeliest given `features`,
    /// update with its gated inliers. `inliers[i]` is set to whether `features[i]` was used.
    /// `dt_secs = 0` (a repeated timestamp) is allowed and predicts nothing.
    ///
    /// # Errors
    /// Invalid `dt`, mask length, non-finite external prediction, too few inliers or a numerical
    /// failure; the state is unchanged then (and `inliers` is all `false`).
    pub fn step(
        &mut self,
        dt_secs: f64,
        external: Option<&BodyState>,
        features: &[FeatureObservation],
        inliers: &mut [bool],
    ) -> Result<StepReport, RigidBodyError> {
        if inliers.len() != features.len() {
            return Err(RigidBodyError::MaskLength {
                features: features.len(),
                mask: inliers.len(),
            });
        }
        inliers.iter_mut().for_each(|m| *m = false);
        let cv = self.predict_constant_velocity(dt_secs)?;
        // "Sudden stop" is a hypothesis about a body in motion: while the velocity is not
        // significantly different from zero it only duplicates constant velocity with a tighter
        // covariance, and letting it win would keep resetting the velocity the filter is learning.
        let stop = if self.is_moving() {
            Some(self.predict_stop(dt_secs)?)
        } else {
            None
        };
        if let Some(e) = external {
            if !e.is_finite() {
                return Err(RigidBodyError::NonFiniteState);
            }
        }
        let mut best: Option<(ProcessKind, BodyState, f64, usize)> = None;
        let candidates = [
            (ProcessKind::ConstantVelocity, Some(cv)),
            (ProcessKind::Stop, stop),
            (ProcessKind::External, external.copied()),
        ];
        for (kind, pred) in candidates {
            let Some(pred) = pred else { continue };
            let (score, count) = self.score(&pred, features);
            if best.is_none_or(|b| score > b.2) {
                best = Some((kind, pred, score, count));
            }
        }
        let Some((process, pred, score, count)) = best else {
            return Err(RigidBodyError::NonFiniteState);
        };
        if count < self.params.min_inliers {
            return Err(RigidBodyError::TooFewInliers { inliers: count });
        }
        for (f, m) in features.iter().zip(inliers.iter_mut()) {
            *m = gate_feature(&pred, f).is_some_and(|g| g.d2 <= self.params.gate_chi2);
        }
        let measurements = features
            .iter()
            .zip(inliers.iter())
            .filter(|(_, &m)| m)
            .map(|(f, _)| point_measurement(&pred, f));
        let correction = match information_correction(&pred.cov, measurements) {
            Ok(c) => c,
            Err(e) => {
                inliers.iter_mut().for_each(|m| *m = false);
                return Err(e.into());
            }
        };
        let dx = correction.dx;
        let new_state = BodyState {
            pose: Se3::exp(&Twist::from_vector(&dx.fixed_rows::<6>(0).into_owned())) * pred.pose,
            velocity: Twist::from_vector(
                &(pred.velocity.to_vector() + dx.fixed_rows::<6>(6).into_owned()),
            ),
            cov: symmetrize(&correction.cov),
        };
        if !new_state.is_finite() {
            inliers.iter_mut().for_each(|m| *m = false);
            return Err(RigidBodyError::NonFiniteState);
        }
        let frame_pose = fit_pose(&pred.pose, features, inliers, false);
        self.state = new_state;
        Ok(StepReport {
            process,
            inliers: count,
            score,
            nis: correction.report.nis,
            frame_pose,
        })
    }

    /// Robust log-likelihood of all features under a prediction, and the number of inliers.
    fn score(&self, pred: &BodyState, features: &[FeatureObservation]) -> (f64, usize) {
        let mut total = 0.0;
        let mut count = 0;
        for f in features {
            match gate_feature(pred, f) {
                Some(g) => {
                    let d2 = g.d2.min(self.params.gate_chi2);
                    if g.d2 <= self.params.gate_chi2 {
                        count += 1;
                    }
                    total += -0.5 * (d2 + g.ln_det_s + 3.0 * math::LN_2PI);
                }
                // A feature that cannot be evaluated (degenerate covariance) scores like an
                // outlier with unit covariance; it does not favour any model.
                None => total += -0.5 * (self.params.gate_chi2 + 3.0 * math::LN_2PI),
            }
        }
        (total, count)
    }
}

/// Constant-velocity prediction of a pose + velocity state `dt` ahead with white-acceleration
/// noise of spectral densities `accel_psd = [angular, linear]` about the point `pivot` (camera
/// frame, e.g. the body's centroid now): `pose ← exp(v dt) pose`, `v ← v`, and the error-state
/// Jacobian `⎡Ad(exp(v dt))  J_l(v dt) dt; 0 I⎤`.
///
/// The noise is defined about a point of the body because an angular acceleration about the
/// camera origin, metres away, would also be a large linear acceleration of the body.
#[must_use]
pub fn predict_constant_velocity(
    state: &BodyState,
    accel_psd: [f64; 2],
    pivot: &Vector3<f64>,
    dt: f64,
) -> BodyState {
    let step = state.velocity.scaled(dt);
    let delta = Se3::exp(&step);
    let mut f = Matrix12::identity();
    f.fixed_view_mut::<6, 6>(0, 0).copy_from(&delta.adjoint());
    f.fixed_view_mut::<6, 6>(0, 6)
        .copy_from(&(se3_left_jacobian(&step) * dt));
    let cov = f * state.cov * f.transpose() + white_accel_noise(accel_psd, pivot, dt);
    BodyState {
        pose: delta * state.pose,
        velocity: state.velocity,
        cov: symmetrize(&cov),
    }
}

/// A diagonal twist covariance (`angular_var`·I, `linear_var`·I) about `pivot`, expressed in the
/// camera frame: `Ad(T_pivot) diag Ad(T_pivot)ᵀ`.
#[must_use]
pub fn twist_cov_about(pivot: &Vector3<f64>, angular_var: f64, linear_var: f64) -> Matrix6<f64> {
    let d = Matrix6::from_diagonal(&Vector6::new(
        angular_var,
        angular_var,
        angular_var,
        linear_var,
        linear_var,
        linear_var,
    ));
    let ad = Se3::from_translation(*pivot).adjoint();
    ad * d * ad.transpose()
}

/// Discretised white-acceleration noise over `dt` for a `[pose; velocity]` error state, with the
/// accelerations about `pivot`.
fn white_accel_noise(accel_psd: [f64; 2], pivot: &Vector3<f64>, dt: f64) -> Matrix12 {
    let d = twist_cov_about(pivot, accel_psd[0], accel_psd[1]);
    let mut q = Matrix12::zeros();
    q.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&(d * (dt * dt * dt / 3.0)));
    q.fixed_view_mut::<6, 6>(0, 6)
        .copy_from(&(d * (dt * dt / 2.0)));
    q.fixed_view_mut::<6, 6>(6, 0)
        .copy_from(&(d * (dt * dt / 2.0)));
    q.fixed_view_mut::<6, 6>(6, 6).copy_from(&(d * dt));
    q
}

fn check_dt(dt_secs: f64) -> Result<(), RigidBodyError> {
    if dt_secs.is_finite() && dt_secs >= 0.0 {
        Ok(())
    } else {
        Err(RigidBodyError::InvalidDt { dt_secs })
    }
}

/// Effective covariance of `current − pose·birth`: the current noise plus the rotated birth noise.
fn effective_cov(pose: &Se3, f: &FeatureObservation) -> Matrix3<f64> {
    let r = pose.rotation.matrix();
    f.cov + r * f.birth_cov * r.transpose()
}

fn point_measurement(pred: &BodyState, f: &FeatureObservation) -> PointMeasurement<12> {
    let q = pred.pose * f.birth;
    let mut h = SMatrix::<f64, 3, 12>::zeros();
    h.fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&point_left_jacobian(&q));
    PointMeasurement {
        innovation: f.current - q,
        jacobian: h,
        cov: effective_cov(&pred.pose, f),
    }
}

struct Gate {
    d2: f64,
    ln_det_s: f64,
}

fn gate_feature(state: &BodyState, f: &FeatureObservation) -> Option<Gate> {
    if !f.is_finite() {
        return None;
    }
    let q = state.pose * f.birth;
    let j = point_left_jacobian(&q);
    let p = state.cov.fixed_view::<6, 6>(0, 0);
    let s = j * p * j.transpose() + effective_cov(&state.pose, f);
    let chol = nalgebra::Cholesky::new(symmetrize3(&s))?;
    let y = f.current - q;
    let d2 = y.dot(&chol.solve(&y));
    let l = chol.l();
    let ln_det_s = 2.0 * (math::ln(l[(0, 0)]) + math::ln(l[(1, 1)]) + math::ln(l[(2, 2)]));
    (d2.is_finite() && ln_det_s.is_finite()).then_some(Gate { d2, ln_det_s })
}

/// Gauss–Newton pose `T` minimising `Σ |current − T·birth|²` weighted by each feature's effective
/// covariance, over the features with `inliers[i]`, started at `start`; with its 6×6 covariance
/// (left perturbation). `None` when the features do not determine a pose (fewer than three,
/// collinear, non-finite).
///
/// With `include_birth_noise = false` the weights use the current covariances only: the error
/// of the birth positions is the same in every frame, a constant offset of the body's frame that
/// the joint level models as such (see
/// [`JointPair::with_reference_cov`](crate::joints::JointPair::with_reference_cov)), so it must
/// not be counted again as per-frame noise.
#[must_use]
pub fn fit_pose(
    start: &Se3,
    features: &[FeatureObservation],
    inliers: &[bool],
    include_birth_noise: bool,
) -> Option<(Se3, Matrix6<f64>)> {
    let mut pose = *start;
    let mut info = Matrix6::zeros();
    for _ in 0..FRAME_POSE_ITERATIONS {
        info = Matrix6::zeros();
        let mut b = Vector6::zeros();
        for (f, _) in features.iter().zip(inliers).filter(|(_, &m)| m) {
            let q = pose * f.birth;
            let j = point_left_jacobian(&q);
            let r = if include_birth_noise {
                effective_cov(&pose, f)
            } else {
                f.cov
            };
            let r_inv = nalgebra::Cholesky::new(r)?.inverse();
            let jt_rinv = j.transpose() * r_inv;
            info += jt_rinv * j;
            b += jt_rinv * (f.current - q);
        }
        let chol = nalgebra::Cholesky::new(symmetrize6(&info))?;
        let delta = chol.solve(&b);
        if !delta.iter().all(|x| x.is_finite()) {
            return None;
        }
        pose = Se3::exp(&Twist::from_vector(&delta)) * pose;
    }
    // Reject poses that the points barely determine (collinear or coincident points).
    let cov = nalgebra::Cholesky::new(symmetrize6(&info))?.inverse();
    (cov.iter().all(|x| x.is_finite()) && pose.is_finite()).then_some((pose, cov))
}

fn symmetrize(m: &Matrix12) -> Matrix12 {
    (m + m.transpose()) * 0.5
}

fn symmetrize6(m: &Matrix6<f64>) -> Matrix6<f64> {
    (m + m.transpose()) * 0.5
}

fn symmetrize3(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    const DT: f64 = 1.0 / 30.0;
    const SIGMA_M: f64 = 0.003;
    /// Centre of the test clouds.
    const CENTRE: Vector3<f64> = Vector3::new(0.0, 0.0, 1.2);

    fn cloud(rng: &mut Pcg64, n: usize) -> [Vector3<f64>; 64] {
        let mut pts = [Vector3::zeros(); 64];
        for p in pts.iter_mut().take(n) {
            *p = Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(1.0..1.4),
            );
        }
        pts
    }

    fn observe(
        rng: &mut Pcg64,
        pose: &Se3,
        birth: &[Vector3<f64>],
        out: &mut [FeatureObservation],
    ) {
        let noise = Normal::new(0.0, SIGMA_M).unwrap();
        let cov = Matrix3::identity() * (SIGMA_M * SIGMA_M);
        for (b, o) in birth.iter().zip(out.iter_mut()) {
            let truth = pose.transform_point(b);
            *o = FeatureObservation {
                birth: *b,
                birth_cov: Matrix3::zeros(),
                current: truth
                    + Vector3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng)),
                cov,
            };
        }
    }

    #[test]
    fn tracks_a_constant_twist_and_filters_velocity() {
        let mut rng = Pcg64::seed_from_u64(7);
        let birth = cloud(&mut rng, 50);
        let v_true = Twist::new(Vector3::new(0.0, 0.4, 0.1), Vector3::new(0.05, 0.0, -0.02));
        let mut f = RigidBodyFilter::new(
            RigidBodyParams::default(),
            BodyState::at_rest(&CENTRE, [1.0, 0.3]),
            CENTRE,
        )
        .unwrap();
        let mut obs = [FeatureObservation {
            birth: Vector3::zeros(),
            birth_cov: Matrix3::zeros(),
            current: Vector3::zeros(),
            cov: Matrix3::identity(),
        }; 50];
        let mut mask = [false; 50];
        let mut truth = Se3::IDENTITY;
        for _ in 0..60 {
            truth = Se3::exp(&v_true.scaled(DT)) * truth;
            observe(&mut rng, &truth, &birth[..50], &mut obs);
            let rep = f.step(DT, None, &obs, &mut mask).unwrap();
            assert!(rep.inliers >= 48, "{rep:?}");
        }
        let s = f.state();
        let err = (truth.inverse() * s.pose).log().to_vector().norm();
        assert!(err < 5e-3, "pose error {err}");
        // The velocity error is consistent with the filter's own covariance (99.9 % χ²₆).
        let e = s.velocity.to_vector() - v_true.to_vector();
        let pv = s.cov.fixed_view::<6, 6>(6, 6).into_owned();
        let nees = e.dot(&(pv.try_inverse().unwrap() * e));
        assert!(nees < 22.5, "velocity NEES {nees}: {:?}", s.velocity);
        assert!(e.norm() < 0.2, "velocity error {}", e.norm());
    }

    #[test]
    fn outliers_are_gated_and_stop_is_detected() {
        let mut rng = Pcg64::seed_from_u64(3);
        let birth = cloud(&mut rng, 40);
        let v = Twist::new(Vector3::new(0.0, 0.0, 0.8), Vector3::new(0.2, 0.0, 0.0));
        let mut f = RigidBodyFilter::new(
            RigidBodyParams::default(),
            BodyState::at_rest(&CENTRE, [1.0, 0.3]),
            CENTRE,
        )
        .unwrap();
        let mut obs = [FeatureObservation {
            birth: Vector3::zeros(),
            birth_cov: Matrix3::zeros(),
            current: Vector3::zeros(),
            cov: Matrix3::identity(),
        }; 40];
        let mut mask = [false; 40];
        let mut truth = Se3::IDENTITY;
        for _ in 0..30 {
            truth = Se3::exp(&v.scaled(DT)) * truth;
            observe(&mut rng, &truth, &birth[..40], &mut obs);
            // Five features jump by 10 cm: they must not be used.
            for o in obs.iter_mut().take(5) {
                o.current += Vector3::new(0.1, 0.0, 0.0);
            }
            f.step(DT, None, &obs, &mut mask).unwrap();
            assert!(mask[..5].iter().all(|m| !m), "outliers used");
        }
        // The body stops dead: the stop model must win within a frame or two.
        let mut stops = 0;
        for _ in 0..5 {
            observe(&mut rng, &truth, &birth[..40], &mut obs);
            let rep = f.step(DT, None, &obs, &mut mask).unwrap();
            stops += usize::from(rep.process == ProcessKind::Stop);
        }
        assert!(stops >= 1);
        assert!(f.state().velocity.to_vector().norm() < 0.2);
    }

    #[test]
    fn frame_pose_is_unbiased_single_frame_estimate() {
        let mut rng = Pcg64::seed_from_u64(11);
        let birth = cloud(&mut rng, 50);
        let truth = Se3::exp(&Twist::new(
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(0.02, 0.01, 0.0),
        ));
        let mut obs = [FeatureObservation {
            birth: Vector3::zeros(),
            birth_cov: Matrix3::zeros(),
            current: Vector3::zeros(),
            cov: Matrix3::identity(),
        }; 50];
        observe(&mut rng, &truth, &birth[..50], &mut obs);
        let mask = [true; 50];
        let (pose, cov) = fit_pose(&Se3::IDENTITY, &obs, &mask, true).unwrap();
        let err = (pose * truth.inverse()).log().to_vector();
        // NEES of one 6-D estimate is below the 99.9 % χ²₆ quantile.
        let nees = err.dot(&(cov.try_inverse().unwrap() * err));
        assert!(nees < 22.5, "nees {nees}");
    }

    #[test]
    fn bad_input_is_an_error_and_leaves_state_unchanged() {
        let mut f = RigidBodyFilter::new(
            RigidBodyParams::default(),
            BodyState::at_rest(&CENTRE, [1.0, 0.3]),
            CENTRE,
        )
        .unwrap();
        let before = *f.state();
        let obs = [FeatureObservation {
            birth: Vector3::new(0.0, 0.0, 1.0),
            birth_cov: Matrix3::zeros(),
            current: Vector3::new(f64::NAN, 0.0, 1.0),
            cov: Matrix3::identity() * 1e-6,
        }; 4];
        let mut mask = [true; 4];
        assert!(matches!(
            f.step(-1.0, None, &obs, &mut mask),
            Err(RigidBodyError::InvalidDt { .. })
        ));
        assert!(matches!(
            f.step(DT, None, &obs, &mut mask[..2]),
            Err(RigidBodyError::MaskLength { .. })
        ));
        assert!(matches!(
            f.step(DT, None, &obs, &mut mask),
            Err(RigidBodyError::TooFewInliers { inliers: 0 })
        ));
        assert!(mask.iter().all(|m| !m));
        let mut bad = before;
        bad.cov[(0, 0)] = f64::INFINITY;
        assert!(f.step(DT, Some(&bad), &obs, &mut mask).is_err());
        assert_eq!(*f.state(), before);
        assert!(RigidBodyFilter::new(RigidBodyParams::default(), bad, CENTRE).is_err());
    }
}
