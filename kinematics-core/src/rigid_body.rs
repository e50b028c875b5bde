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

use crate::ekf::EkfError;
use crate::math;
use crate::se3::{hat, se3_left_jacobian, Se3, Twist};

/// 12×12 matrix.
pub type Matrix12 = SMatrix<f64, 12, 12>;
/// 12-vector.
pub type Vector12 = SMatrix<f64, 12, 1>;

/// χ² quantile with 3 degrees of freedom at 99.9 %: the default feature gate.
pub const CHI2_3DOF_999: f64 = 16.266;
/// Largest variance (m², rad², or per second squared) a tracked body may have: beyond a
/// kilometre or a thousand radians of standard deviation it is lost, and floating point can no
/// longer keep such a covariance positive definite next to millimetre-level entries.
pub const MAX_VARIANCE: f64 = 1e6;
/// A running product of determinants is folded into its logarithm once it leaves this range.
const DET_PRODUCT_RANGE: (f64, f64) = (1e-150, 1e150);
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
    /// A supplied prediction or initial state is not finite, or its covariance is not symmetric
    /// positive semi-definite.
    NonFiniteState,
    /// Fewer gated inliers than [`RigidBodyParams::min_inliers`] under every process model.
    TooFewInliers {
        /// Inliers of the best process model.
        inliers: usize,
    },
    /// The state's uncertainty exceeded [`MAX_VARIANCE`]: the body is lost and should be
    /// re-detected rather than tracked on.
    Diverged,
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
            Self::Diverged => write!(f, "rigid-body filter diverged: the body is lost"),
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
    /// Process models are compared on about this many features spread over the set (default
    /// 24, i.e. 72 measured coordinates: ample to tell a stopped body from a moving one); 0 uses
    /// all. The winner is then updated with every feature.
    pub selection_features: usize,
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
            selection_features: 24,
            moving_chi2: 16.81,
        }
    }
}

/// Noise model of a 3-D feature measured by an RGB-D camera.
///
/// The paper sets the covariance proportional to depth² and inversely proportional to the tracking
/// score, isotropic: `σ = (sigma_floor_m + sigma_per_m2 · z²) / quality`, with the quality clamped
/// to `[min_quality, 1]` ([`FeatureNoise::covariance`]).
///
/// An RGB-D feature is not isotropic, though: its depth error moves it along the viewing ray,
/// while across the ray it is only as uncertain as the tracked pixel, `z · σ_px / f` — at half a
/// metre a tenth of a pixel is a tenth of a millimetre, against a millimetre or more of depth
/// noise. With [`FeatureNoise::lateral_sigma_px`] set, [`FeatureNoise::covariance_along`] gives
/// that ray-aligned covariance: the paper's σ along the ray, the pixel's across it. Bodies then
/// see the precise image motion for what it is, and small motions stand out of the noise sooner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureNoise {
    /// Depth-independent part of σ (m), from pixel tracking noise (default 0.001).
    pub sigma_floor_m: f64,
    /// σ per squared metre of depth (Kinect-class sensors: default 0.0029 m/m²).
    pub sigma_per_m2: f64,
    /// Lower clamp on the tracking quality (default 0.1).
    pub min_quality: f64,
    /// Standard deviation (px) of a tracked position across the viewing ray, tracking drift
    /// included, for the ray-aligned model of [`FeatureNoise::covariance_along`]; `None` (the
    /// default) keeps the paper's isotropic model there too.
    ///
    /// Experimental, hence off: with `Some(0.7)` the whole KLT pipeline finds the book's cover
    /// sooner and the door, drawer, umbrella and cabinet axes and values come out tighter, but a
    /// door turning away from the camera loses its features (their drift no longer fits the
    /// tight lateral σ) and arm2's first link is mistaken; the rigid-body gates need to learn
    /// that drift first.
    pub lateral_sigma_px: Option<f64>,
}

impl Default for FeatureNoise {
    fn default() -> Self {
        Self {
            sigma_floor_m: 0.001,
            sigma_per_m2: 0.0029,
            min_quality: 0.1,
            lateral_sigma_px: None,
        }
    }
}

impl FeatureNoise {
    fn quality(&self, quality: f64) -> f64 {
        if quality.is_finite() {
            quality.clamp(self.min_quality, 1.0)
        } else {
            self.min_quality
        }
    }

    fn depth_sigma(&self, depth_m: f64) -> f64 {
        let z = if depth_m.is_finite() {
            depth_m.abs()
        } else {
            0.0
        };
        self.sigma_floor_m + self.sigma_per_m2 * z * z
    }

    /// Isotropic covariance of a feature at depth `depth_m` tracked with `quality ∈ (0, 1]`
    /// (1 = perfect): the paper's model.
    #[must_use]
    pub fn covariance(&self, depth_m: f64, quality: f64) -> Matrix3<f64> {
        let sigma = self.depth_sigma(depth_m) / self.quality(quality);
        Matrix3::identity() * (sigma * sigma)
    }

    /// Covariance of a feature at `point` (camera frame, m; the camera centre at the origin)
    /// tracked with `quality` by a camera of focal length `focal_px`: along the viewing ray the
    /// isotropic model's σ, across it `z · lateral_sigma_px / focal_px / quality`, never more than
    /// along it. Without [`FeatureNoise::lateral_sigma_px`], a degenerate point (at the origin,
    /// not finite) or a focal length that is not positive, the isotropic
    /// [`FeatureNoise::covariance`] at the point's depth.
    #[must_use]
    pub fn covariance_along(
        &self,
        point: &Vector3<f64>,
        quality: f64,
        focal_px: f64,
    ) -> Matrix3<f64> {
        let iso = || self.covariance(point.z, quality);
        let Some(px) = self.lateral_sigma_px else {
            return iso();
        };
        let range = point.norm();
        let usable = range.is_finite()
            && range > 0.0
            && focal_px.is_finite()
            && focal_px > 0.0
            && px.is_finite()
            && px >= 0.0;
        if !usable {
            return iso();
        }
        let q = self.quality(quality);
        let along = self.depth_sigma(point.z) / q;
        let across = (point.z.abs() * px / focal_px / q).min(along);
        let ray = point / range;
        let rr = ray * ray.transpose();
        rr * (along * along) + (Matrix3::identity() - rr) * (across * across)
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
        // NaN and ±∞ survive a sum (∞ − ∞ is NaN), so one check covers all 24 numbers; values
        // so large that their sum overflows are rejected too, which is what they deserve.
        let sum = self.birth.sum() + self.current.sum() + self.birth_cov.sum() + self.cov.sum();
        sum.is_finite()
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

    /// Replaces the parameters (e.g. a near-zero process noise for the static environment of
    /// a fixed camera).
    pub fn set_params(&mut self, params: RigidBodyParams) {
        self.params = params;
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

    /// Replaces the state: for a body re-fitted once features that moved with another part, and
    /// pulled the filter along, have been taken from it.
    ///
    /// # Errors
    /// [`RigidBodyError::NonFiniteState`] for a non-finite state or a covariance that is not
    /// symmetric positive semi-definite; the state is unchanged then.
    pub fn set_state(&mut self, state: BodyState) -> Result<(), RigidBodyError> {
        if !state.is_finite() || crate::ekf::validate_covariance(&state.cov).is_err() {
            return Err(RigidBodyError::NonFiniteState);
        }
        self.state = state;
        Ok(())
    }

    /// Advances the state without measurements, for a body none of whose features is seen: to
    /// `external` (the kinematic level's prediction) when given, else by the sudden-stop model
    /// (a body lost from view is assumed to stay where it was last seen, ever less certainly).
    ///
    /// # Errors
    /// [`RigidBodyError::InvalidDt`]; [`RigidBodyError::NonFiniteState`] for a non-finite external
    /// state. The state is unchanged then.
    pub fn coast(
        &mut self,
        dt_secs: f64,
        external: Option<&BodyState>,
    ) -> Result<(), RigidBodyError> {
        check_dt(dt_secs)?;
        let next = match external {
            Some(e) if e.is_finite() => *e,
            Some(_) => return Err(RigidBodyError::NonFiniteState),
            None => self.predict_stop(dt_secs)?,
        };
        self.state = next;
        Ok(())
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
        let s = &self.state;
        let p = PoseCovBlocks::new(&s.cov);
        let g = gate_feature(&s.pose, s.pose.rotation.matrix(), &p, feature)?;
        Some(g.d2)
    }

    /// One filter step: predict with every process model, keep the likeliest given `features`,
    /// update with its gated inliers. `inliers[i]` is set to whether `features[i]` was used.
    /// `dt_secs = 0` (a repeated timestamp) is allowed and predicts nothing.
    ///
    /// # Errors
    /// Invalid `dt`, mask length, non-finite external prediction, too few inliers or a numerical
    /// failure; the state is unchanged then (and `inliers` is all `false`).
    // Not inlined into callers: its temporaries stay in its own frame (the stack of one update
    // on a microcontroller, examples/firmware).
    #[inline(never)]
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
            // A prediction from elsewhere must be a valid state before it can win.
            if !e.is_finite() || crate::ekf::validate_covariance(&e.cov).is_err() {
                return Err(RigidBodyError::NonFiniteState);
            }
        }
        let candidates = [
            (ProcessKind::ConstantVelocity, Some(&cv)),
            (ProcessKind::Stop, stop.as_ref()),
            (ProcessKind::External, external),
        ];
        let n_candidates = candidates.iter().filter(|c| c.1.is_some()).count();
        let mut best: Option<(ProcessKind, &BodyState, f64)> = None;
        if n_candidates > 1 {
            // Spread the subsample over the whole feature set.
            let n = features.len();
            let k = self.params.selection_features;
            let stride = if k == 0 || n <= k { 1 } else { n / k };
            for (kind, pred) in candidates {
                let Some(pred) = pred else { continue };
                let (score, _) = self.score(pred, features, stride, None);
                if best.is_none_or(|b| score > b.2) {
                    best = Some((kind, pred, score));
                }
            }
        } else {
            best = candidates
                .into_iter()
                .find_map(|(kind, pred)| pred.map(|p| (kind, p, 0.0)));
        }
        let Some((process, pred, _)) = best else {
            return Err(RigidBodyError::NonFiniteState);
        };
        // One pass over the winner: gate, flag and accumulate the inliers' information.
        let mut acc = PoseInformation::ZERO;
        let (score, count) = self.score(pred, features, 1, Some((&mut *inliers, &mut acc)));
        let fail = |inliers: &mut [bool], e: RigidBodyError| {
            inliers.iter_mut().for_each(|m| *m = false);
            Err(e)
        };
        if count < self.params.min_inliers {
            return fail(inliers, RigidBodyError::TooFewInliers { inliers: count });
        }
        if !acc.info.iter().all(|x| x.is_finite()) {
            return fail(inliers, RigidBodyError::NonFiniteState);
        }
        // All features constrain the pose only, so the stacked 3M-dimensional update equals one
        // 6-D "pose measurement" with the inliers' information Λ and mean Λ⁻¹b: no 12×12 work
        // per feature.
        let Some(update) = pose_information_update(&pred.cov, &acc) else {
            return fail(
                inliers,
                RigidBodyError::Ekf(EkfError::NotPositiveDefinite { dim: 6 }),
            );
        };
        let dx = update.dx;
        let new_state = BodyState {
            pose: Se3::exp(&Twist::from_vector(&dx.fixed_rows::<6>(0).into_owned())) * pred.pose,
            velocity: Twist::from_vector(
                &(pred.velocity.to_vector() + dx.fixed_rows::<6>(6).into_owned()),
            ),
            cov: symmetrize(&update.cov),
        };
        if !new_state.is_finite() {
            return fail(inliers, RigidBodyError::NonFiniteState);
        }
        let mut new_state = new_state;
        if (0..12).any(|i| new_state.cov[(i, i)] > MAX_VARIANCE) {
            return fail(inliers, RigidBodyError::Diverged);
        }
        // A full definiteness check is cheap next to the feature passes; rounding in an
        // ill-conditioned update is repaired by projection, anything worse is an error.
        if crate::ekf::validate_covariance(&new_state.cov).is_err() {
            match crate::ekf::project_psd(new_state.cov) {
                Ok(c) if crate::ekf::validate_covariance(&c).is_ok() => new_state.cov = c,
                _ => {
                    return fail(
                        inliers,
                        RigidBodyError::Ekf(EkfError::NotPositiveDefinite { dim: 12 }),
                    )
                }
            }
        }
        // The single-frame pose: one Gauss–Newton step from the posterior, which is already within
        // the noise of the frame's optimum, so the step is exact to second order.
        let frame_pose = accumulate(&new_state.pose, features, inliers, false).and_then(|a| {
            let chol = nalgebra::Cholesky::new(symmetrize6(&a.info))?;
            let delta = chol.solve(&a.b);
            let cov = chol.inverse();
            let pose = Se3::exp(&Twist::from_vector(&delta)) * new_state.pose;
            (pose.is_finite() && cov.iter().all(|x| x.is_finite())).then_some((pose, cov))
        });
        self.state = new_state;
        Ok(StepReport {
            process,
            inliers: count,
            score,
            nis: update.nis,
            frame_pose,
        })
    }

    /// Robust log-likelihood of every `stride`-th feature under a prediction and the number of
    /// inliers among them. With `out` (use `stride = 1`), also writes the inlier flags and
    /// accumulates the inliers' information (effective covariances, birth noise included) at the
    /// predicted pose.
    fn score(
        &self,
        pred: &BodyState,
        features: &[FeatureObservation],
        stride: usize,
        mut out: Option<(&mut [bool], &mut PoseInformation)>,
    ) -> (f64, usize) {
        let mut total = 0.0;
        // Σ ln det Sᵢ as the logarithm of a running product, folded before it leaves range.
        let mut det_product = 1.0;
        let mut count = 0;
        let gate = self.params.gate_chi2;
        let p = PoseCovBlocks::new(&pred.cov);
        let rot = *pred.pose.rotation.matrix();
        for (i, f) in features.iter().enumerate().step_by(stride.max(1)) {
            let mut inlier = false;
            match gate_feature(&pred.pose, &rot, &p, f) {
                Some(g) => {
                    inlier = g.d2 <= gate;
                    total += -0.5 * (g.d2.min(gate) + 3.0 * math::LN_2PI);
                    det_product *= g.det_s;
                    if !(DET_PRODUCT_RANGE.0..DET_PRODUCT_RANGE.1).contains(&det_product) {
                        total -= 0.5 * math::ln(det_product);
                        det_product = 1.0;
                    }
                    if let (true, Some((_, acc))) = (inlier, out.as_mut()) {
                        match Chol3::new(&symmetrize3(&effective_cov(&rot, f))) {
                            Some(c) => acc.add(&g.q, &c.inverse(), &g.y),
                            None => inlier = false,
                        }
                    }
                }
                // A feature that cannot be evaluated (degenerate covariance) scores like an
                // outlier with unit covariance; it does not favour any model.
                None => total += -0.5 * (gate + 3.0 * math::LN_2PI),
            }
            count += usize::from(inlier);
            if let Some((mask, _)) = out.as_mut() {
                mask[i] = inlier;
            }
        }
        total -= 0.5 * math::ln(det_product);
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
    // F = ⎡A B; 0 I⎤ with A = Ad(exp(v dt)), B = J_l(v dt) dt; F P Fᵀ by 6×6 blocks.
    let a = delta.adjoint();
    let b = se3_left_jacobian(&step) * dt;
    let p = &state.cov;
    let p11 = p.fixed_view::<6, 6>(0, 0);
    let p12 = p.fixed_view::<6, 6>(0, 6);
    let p21 = p.fixed_view::<6, 6>(6, 0);
    let p22 = p.fixed_view::<6, 6>(6, 6).into_owned();
    let x11 = a * p11 + b * p21;
    let x12 = a * p12 + b * p22;
    let mut fpf = Matrix12::zeros();
    fpf.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&(x11 * a.transpose() + x12 * b.transpose()));
    fpf.fixed_view_mut::<6, 6>(0, 6).copy_from(&x12);
    fpf.fixed_view_mut::<6, 6>(6, 0).copy_from(&x12.transpose());
    fpf.fixed_view_mut::<6, 6>(6, 6).copy_from(&p22);
    let cov = fpf + white_accel_noise(accel_psd, pivot, dt);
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
    // Ad(T_c) = ⎡I 0; c^ I⎤, so Ad D Adᵀ = ⎡aI  a c^ᵀ; a c^  a c^ c^ᵀ + lI⎤ in closed form.
    let c = hat(pivot);
    let a = angular_var;
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(Matrix3::identity() * a));
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(c * a));
    m.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(c.transpose() * a));
    m.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(c * c.transpose() * a + Matrix3::identity() * linear_var));
    m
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
fn effective_cov(rot: &Matrix3<f64>, f: &FeatureObservation) -> Matrix3<f64> {
    let b = &f.birth_cov;
    // An isotropic birth covariance (the common case) is the same in every orientation.
    let isotropic = b[(0, 1)] == 0.0
        && b[(0, 2)] == 0.0
        && b[(1, 2)] == 0.0
        && b[(1, 0)] == 0.0
        && b[(2, 0)] == 0.0
        && b[(2, 1)] == 0.0
        && b[(0, 0)] == b[(1, 1)]
        && b[(1, 1)] == b[(2, 2)];
    if isotropic {
        f.cov + b
    } else {
        f.cov + rot * b * rot.transpose()
    }
}

/// `L D Lᵀ` factorisation of a symmetric positive definite 3×3 matrix (unit lower-triangular
/// `L`, diagonal `D`), unrolled and without square roots: this runs for every feature in every
/// pass, where nalgebra's generic Cholesky dominated the profile.
struct Chol3 {
    /// `l21, l31, l32`.
    l: [f64; 3],
    /// `1/d1, 1/d2, 1/d3`.
    d_inv: [f64; 3],
    /// `d1 d2 d3 = det M`.
    det: f64,
}

impl Chol3 {
    /// `None` unless `m` (its lower triangle is used) is positive definite and finite.
    #[inline]
    fn new(m: &Matrix3<f64>) -> Option<Self> {
        let d1 = m[(0, 0)];
        if d1.is_nan() || d1 <= 0.0 {
            return None;
        }
        let i1 = 1.0 / d1;
        let l21 = m[(1, 0)] * i1;
        let l31 = m[(2, 0)] * i1;
        let d2 = m[(1, 1)] - l21 * m[(1, 0)];
        if d2.is_nan() || d2 <= 0.0 {
            return None;
        }
        let i2 = 1.0 / d2;
        let l32 = (m[(2, 1)] - l31 * m[(1, 0)]) * i2;
        let d3 = m[(2, 2)] - l31 * m[(2, 0)] - l32 * l32 * d2;
        if !(d3 > 0.0 && d3.is_finite()) {
            return None;
        }
        Some(Self {
            l: [l21, l31, l32],
            d_inv: [i1, i2, 1.0 / d3],
            det: d1 * d2 * d3,
        })
    }

    /// `L⁻¹ y`.
    #[inline]
    fn forward(&self, y: &Vector3<f64>) -> Vector3<f64> {
        let [l21, l31, l32] = self.l;
        let z1 = y.x;
        let z2 = y.y - l21 * z1;
        let z3 = y.z - l31 * z1 - l32 * z2;
        Vector3::new(z1, z2, z3)
    }

    /// `yᵀ M⁻¹ y = Σ zᵢ² / dᵢ` with `z = L⁻¹ y`.
    #[inline]
    fn mahalanobis_sq(&self, y: &Vector3<f64>) -> f64 {
        let z = self.forward(y);
        z.x * z.x * self.d_inv[0] + z.y * z.y * self.d_inv[1] + z.z * z.z * self.d_inv[2]
    }

    /// `M⁻¹ = L⁻ᵀ D⁻¹ L⁻¹`.
    #[inline]
    fn inverse(&self) -> Matrix3<f64> {
        let [l21, l31, l32] = self.l;
        // L⁻¹ is unit lower-triangular with these entries.
        let i21 = -l21;
        let i32 = -l32;
        let i31 = l21 * l32 - l31;
        let li = Matrix3::new(1.0, 0.0, 0.0, i21, 1.0, 0.0, i31, i32, 1.0);
        let d = Matrix3::from_diagonal(&Vector3::new(self.d_inv[0], self.d_inv[1], self.d_inv[2]));
        li.transpose() * d * li
    }
}

struct Gate {
    d2: f64,
    /// `det S` (its logarithm is taken in batches by the caller: `ln` per feature was a third
    /// of the gating cost).
    det_s: f64,
    /// The predicted position `pose · birth`.
    q: Vector3<f64>,
    /// The innovation `current − q`.
    y: Vector3<f64>,
}

/// The 3×3 blocks of a 6×6 pose covariance, extracted once per pass.
struct PoseCovBlocks {
    rr: Matrix3<f64>,
    rt: Matrix3<f64>,
    tr: Matrix3<f64>,
    tt: Matrix3<f64>,
}

impl PoseCovBlocks {
    fn new(cov: &Matrix12) -> Self {
        Self {
            rr: cov.fixed_view::<3, 3>(0, 0).into_owned(),
            rt: cov.fixed_view::<3, 3>(0, 3).into_owned(),
            tr: cov.fixed_view::<3, 3>(3, 0).into_owned(),
            tt: cov.fixed_view::<3, 3>(3, 3).into_owned(),
        }
    }
}

/// Mahalanobis distance and log-determinant of a feature's innovation under a pose prediction
/// with pose covariance blocks `p`. With `J = [−q^ I]`, `J P Jᵀ = A q^ + B` where `[A B] = J P`,
/// computed with 3×3 blocks only.
fn gate_feature(
    pose: &Se3,
    rot: &Matrix3<f64>,
    p: &PoseCovBlocks,
    f: &FeatureObservation,
) -> Option<Gate> {
    if !f.is_finite() {
        return None;
    }
    let q = pose.transform_point(&f.birth);
    let qh = hat(&q);
    let a = p.tr - qh * p.rr;
    let b = p.tt - qh * p.rt;
    let s = a * qh + b + effective_cov(rot, f);
    let chol = Chol3::new(&symmetrize3(&s))?;
    let y = f.current - q;
    let d2 = chol.mahalanobis_sq(&y);
    let det_s = chol.det;
    (d2.is_finite() && det_s.is_finite() && det_s > 0.0).then_some(Gate { d2, det_s, q, y })
}

/// The inliers' information about a left perturbation of `pose`: `Λ = Σ Jᵢᵀ Wᵢ Jᵢ`,
/// `b = Σ Jᵢᵀ Wᵢ yᵢ` and `Σ yᵢᵀ Wᵢ yᵢ`, with `Wᵢ = Rᵢ⁻¹`.
struct PoseInformation {
    info: Matrix6<f64>,
    b: Vector6<f64>,
    y_w_y: f64,
}

impl PoseInformation {
    const ZERO: Self = Self {
        info: Matrix6::new(
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0,
        ),
        b: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        y_w_y: 0.0,
    };

    /// Adds a point now at `q` with weight `w = R⁻¹` and residual `y`; `J = [−q^ I]` and
    /// `(−q^)ᵀ = q^`, so everything is 3×3 blocks.
    fn add(&mut self, q: &Vector3<f64>, w: &Matrix3<f64>, y: &Vector3<f64>) {
        let qh = hat(q);
        let wqh = w * qh;
        let wy = w * y;
        let mut info_rr = self.info.fixed_view_mut::<3, 3>(0, 0);
        info_rr -= qh * wqh;
        let mut info_rt = self.info.fixed_view_mut::<3, 3>(0, 3);
        info_rt += qh * w;
        let mut info_tr = self.info.fixed_view_mut::<3, 3>(3, 0);
        info_tr -= wqh;
        let mut info_tt = self.info.fixed_view_mut::<3, 3>(3, 3);
        info_tt += w;
        let br = q.cross(&wy);
        for k in 0..3 {
            self.b[k] += br[k];
            self.b[k + 3] += wy[k];
        }
        self.y_w_y += y.dot(&wy);
    }
}

fn accumulate(
    pose: &Se3,
    features: &[FeatureObservation],
    inliers: &[bool],
    include_birth_noise: bool,
) -> Option<PoseInformation> {
    let rot = *pose.rotation.matrix();
    let mut acc = PoseInformation::ZERO;
    for (f, _) in features.iter().zip(inliers).filter(|(_, &m)| m) {
        let q = pose.transform_point(&f.birth);
        let r = if include_birth_noise {
            effective_cov(&rot, f)
        } else {
            f.cov
        };
        let w = Chol3::new(&symmetrize3(&r))?.inverse();
        acc.add(&q, &w, &(f.current - q));
    }
    acc.info.iter().all(|x| x.is_finite()).then_some(acc)
}

struct PoseUpdate {
    dx: Vector12,
    cov: Matrix12,
    nis: f64,
}

/// The stacked point update: all points constrain only the pose block, through their summed
/// information `Λ = Σ JᵢᵀWᵢJᵢ` and `b = Σ JᵢᵀWᵢyᵢ`. With `Z = I + Λ P_pp` (6×6, never
/// inverting `Λ`, which may be singular for collinear points, nor `P`):
///
/// ```text
/// dx = P Hᵀ Z⁻¹ b,   G = P Hᵀ Z⁻¹,   P⁺ = (I − G Λ H) P (I − G Λ H)ᵀ + G Λ Gᵀ   (Joseph)
/// NIS = Σ yᵢᵀWᵢyᵢ − bᵀ P_pp Z⁻¹ b
/// ```
///
/// which equals the stacked 3M-dimensional Kalman update (`H = [I 0]` selects the pose).
/// `None` when `Z` is singular or the result is not finite.
fn pose_information_update(cov: &Matrix12, acc: &PoseInformation) -> Option<PoseUpdate> {
    let lambda = symmetrize6(&acc.info);
    let p_pp = cov.fixed_view::<6, 6>(0, 0).into_owned();
    let p_h: SMatrix<f64, 12, 6> = cov.fixed_view::<12, 6>(0, 0).into_owned();
    let z = Matrix6::identity() + lambda * p_pp;
    let lu = z.lu();
    let w = lu.solve(&acc.b)?;
    let dx = p_h * w;
    // Gᵀ = Z⁻ᵀ (P Hᵀ)ᵀ: one solve with Zᵀ.
    let g_t: SMatrix<f64, 6, 12> = z.transpose().lu().solve(&p_h.transpose())?;
    let g = g_t.transpose();
    let g_lambda = g * lambda;
    let mut a = Matrix12::identity();
    let mut a_block = a.fixed_view_mut::<12, 6>(0, 0);
    a_block -= g_lambda;
    let posterior =
        crate::ekf::nearest_psd(symmetrize(&(a * cov * a.transpose() + g_lambda * g_t))).ok()?;
    let nis = (acc.y_w_y - acc.b.dot(&(p_pp * w))).max(0.0);
    (dx.iter().all(|x| x.is_finite()) && posterior.iter().all(|x| x.is_finite()) && nis.is_finite())
        .then_some(PoseUpdate {
            dx,
            cov: posterior,
            nis,
        })
}

/// Gauss–Newton pose `T` minimising `Σ |current − T·birth|²` weighted by each feature's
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
    for _ in 0..FRAME_POSE_ITERATIONS {
        let acc = accumulate(&pose, features, inliers, include_birth_noise)?;
        let delta = nalgebra::Cholesky::new(symmetrize6(&acc.info))?.solve(&acc.b);
        if !delta.iter().all(|x| x.is_finite()) {
            return None;
        }
        pose = Se3::exp(&Twist::from_vector(&delta)) * pose;
    }
    let acc = accumulate(&pose, features, inliers, include_birth_noise)?;
    let cov = nalgebra::Cholesky::new(symmetrize6(&acc.info))?.inverse();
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
    fn pose_information_update_equals_the_generic_point_update() {
        use crate::ekf::{information_correction, PointMeasurement};
        use crate::se3::point_left_jacobian;
        let mut rng = Pcg64::seed_from_u64(5);
        let birth = cloud(&mut rng, 40);
        let pose = Se3::exp(&Twist::new(
            Vector3::new(0.05, -0.1, 0.2),
            Vector3::new(0.01, 0.02, 0.0),
        ));
        let mut obs = [FeatureObservation {
            birth: Vector3::zeros(),
            birth_cov: Matrix3::zeros(),
            current: Vector3::zeros(),
            cov: Matrix3::identity(),
        }; 40];
        observe(&mut rng, &pose, &birth[..40], &mut obs);
        for (k, o) in obs.iter_mut().enumerate() {
            // Anisotropic, different per feature, with birth noise.
            let a = Matrix3::new(
                1.0,
                0.2,
                0.0,
                0.0,
                1.5 + 0.01 * k as f64,
                0.1,
                0.0,
                0.0,
                2.0,
            ) * SIGMA_M;
            o.cov = a * a.transpose();
            o.birth_cov = o.cov * 0.5;
        }
        let mut cov = Matrix12::identity() * 1e-4;
        cov[(0, 6)] = 2e-5;
        cov[(6, 0)] = 2e-5;
        // Predict slightly off the truth so the update does something.
        let pred = Se3::exp(&Twist::new(
            Vector3::new(0.002, 0.0, -0.001),
            Vector3::new(0.003, -0.002, 0.001),
        )) * pose;
        let mask = [true; 40];
        let acc = accumulate(&pred, &obs, &mask, true).unwrap();
        let fast = pose_information_update(&cov, &acc).unwrap();
        let rot = *pred.rotation.matrix();
        let generic = information_correction(
            &cov,
            obs.iter().map(|f| {
                let q = pred.transform_point(&f.birth);
                let mut h = SMatrix::<f64, 3, 12>::zeros();
                h.fixed_view_mut::<3, 6>(0, 0)
                    .copy_from(&point_left_jacobian(&q));
                PointMeasurement {
                    innovation: f.current - q,
                    jacobian: h,
                    cov: effective_cov(&rot, f),
                }
            }),
        )
        .unwrap();
        assert!((fast.dx - generic.dx).norm() < 1e-9 * (1.0 + generic.dx.norm()));
        assert!((fast.cov - generic.cov).norm() < 1e-9 * generic.cov.norm());
        assert!((fast.nis - generic.report.nis).abs() < 1e-6 * (1.0 + generic.report.nis));
    }

    #[test]
    fn feature_noise_grows_with_depth_squared_and_shrinks_with_quality() {
        let n = FeatureNoise::default();
        let s = |z: f64, q: f64| n.covariance(z, q)[(0, 0)].sqrt();
        assert!(s(2.0, 1.0) > s(1.0, 1.0));
        let (near, far) = (s(1.0, 1.0) - n.sigma_floor_m, s(3.0, 1.0) - n.sigma_floor_m);
        assert!((far / near - 9.0).abs() < 1e-9, "depth² law");
        assert!(
            (s(1.5, 0.5) - 2.0 * s(1.5, 1.0)).abs() < 1e-12,
            "1/quality law"
        );
        // Bad inputs give a finite, conservative covariance instead of NaN.
        assert!(s(f64::NAN, f64::NAN).is_finite());
        assert_eq!(s(1.0, 0.0), s(1.0, n.min_quality));
    }

    #[test]
    fn ray_aligned_noise_is_the_depth_sigma_along_the_ray_and_the_pixel_across_it() {
        let iso = FeatureNoise::default();
        let p = Vector3::new(0.2, -0.1, 0.8);
        // Without a lateral σ the model stays the paper's isotropic one.
        assert_eq!(
            iso.covariance_along(&p, 0.7, 525.0),
            iso.covariance(0.8, 0.7)
        );
        let n = FeatureNoise {
            lateral_sigma_px: Some(0.25),
            ..iso
        };
        let (q, f) = (0.5, 525.0);
        let c = n.covariance_along(&p, q, f);
        let ray = p / p.norm();
        let along = (ray.transpose() * c * ray)[(0, 0)].sqrt();
        assert!((along - iso.covariance(0.8, q)[(0, 0)].sqrt()).abs() < 1e-12);
        let across_dir = ray.cross(&Vector3::x()).try_normalize(1e-12).unwrap();
        let across = (across_dir.transpose() * c * across_dir)[(0, 0)].sqrt();
        assert!((across - 0.8 * 0.25 / f / q).abs() < 1e-12, "{across}");
        assert!((c - c.transpose()).norm() < 1e-18);
        assert!(c.cholesky().is_some());
        // Degenerate inputs fall back to the isotropic model, never NaN.
        for bad in [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 1.0)] {
            assert!(n.covariance_along(&bad, q, f).iter().all(|x| x.is_finite()));
        }
        assert_eq!(n.covariance_along(&p, q, 0.0), n.covariance(0.8, q));
    }

    #[test]
    fn blockwise_prediction_equals_the_dense_one() {
        let mut rng = Pcg64::seed_from_u64(21);
        let a = Matrix12::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let state = BodyState {
            pose: Se3::exp(&Twist::new(
                Vector3::new(0.3, -0.1, 0.2),
                Vector3::new(0.1, 0.0, 1.0),
            )),
            velocity: Twist::new(Vector3::new(0.5, 0.2, -0.4), Vector3::new(0.1, -0.3, 0.2)),
            cov: a * a.transpose(),
        };
        let dt = 0.04;
        let pivot = Vector3::new(0.1, 0.2, 1.3);
        let fast = predict_constant_velocity(&state, [2.0, 0.3], &pivot, dt);
        let step = state.velocity.scaled(dt);
        let mut f = Matrix12::identity();
        f.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&Se3::exp(&step).adjoint());
        f.fixed_view_mut::<6, 6>(0, 6)
            .copy_from(&(se3_left_jacobian(&step) * dt));
        let dense = f * state.cov * f.transpose() + white_accel_noise([2.0, 0.3], &pivot, dt);
        assert!((fast.cov - dense).norm() < 1e-12 * dense.norm());
    }

    #[test]
    fn twist_cov_about_is_the_adjoint_transform() {
        let c = Vector3::new(0.3, -0.2, 1.4);
        let d = Matrix6::from_diagonal(&Vector6::new(2.0, 2.0, 2.0, 0.5, 0.5, 0.5));
        let ad = Se3::from_translation(c).adjoint();
        assert!((twist_cov_about(&c, 2.0, 0.5) - ad * d * ad.transpose()).norm() < 1e-12);
    }

    /// Fuzz finding: an indefinite external prediction could win and become the state.
    #[test]
    fn invalid_external_prediction_is_rejected() {
        let mut f = RigidBodyFilter::new(
            RigidBodyParams {
                min_inliers: 0,
                ..RigidBodyParams::default()
            },
            BodyState::at_rest(&CENTRE, [1.0, 0.3]),
            CENTRE,
        )
        .unwrap();
        let before = *f.state();
        let mut external = before;
        external.cov = -Matrix12::identity() * 1e-3;
        let mut mask = [false; 0];
        assert!(matches!(
            f.step(100.0, Some(&external), &[], &mut mask),
            Err(RigidBodyError::NonFiniteState)
        ));
        assert_eq!(*f.state(), before);
    }

    #[test]
    fn chol3_matches_nalgebra() {
        let mut rng = Pcg64::seed_from_u64(9);
        for _ in 0..200 {
            let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let m = a * a.transpose() + Matrix3::identity() * 1e-3;
            let y = Vector3::new(rng.random_range(-1.0..1.0), 0.5, -0.2);
            let c = Chol3::new(&m).unwrap();
            let inv = m.try_inverse().unwrap();
            assert!((c.inverse() - inv).norm() < 1e-9 * inv.norm());
            assert!(
                (c.mahalanobis_sq(&y) - y.dot(&(inv * y))).abs() < 1e-9 * (1.0 + y.dot(&(inv * y)))
            );
            assert!((c.det - m.determinant()).abs() < 1e-9 * m.determinant().abs());
        }
        assert!(Chol3::new(&Matrix3::zeros()).is_none());
        assert!(Chol3::new(&-Matrix3::identity()).is_none());
        assert!(Chol3::new(&(Matrix3::identity() * f64::NAN)).is_none());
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
