//! Joint filters between two rigid bodies and the selection of the joint type (paper 004, §IV-C).
//!
//! # Measurement
//!
//! Every filter is fed the same [`RelativeMotion`]: the displacement of the *child* body relative
//! to the *parent* body since a reference time (when the pair was formed), expressed in the
//! parent's frame at that time (for a static parent: the camera frame), with its 6×6 covariance as
//! a left perturbation in the `[ω; v]` order of [`crate::se3`]. Innovations are taken on the group,
//! `y = log(D_measured · D_predicted⁻¹)`, so large motions are no problem.
//!
//! # Filters
//!
//! * [`PrismaticFilter`]: axis `o` on the unit sphere, joint value `q` (m) and rate `q̇`;
//!   predicts `D = (I, q·o)` (eq. 2).
//! * [`RevoluteFilter`]: axis `o`, a point `p` on the axis, `q` (rad) and `q̇`; predicts the
//!   rotation by `q` about the line `(p, o)`, whose twist is `[q·o; −q·o × p]` (eq. 3).
//! * [`RigidFilter`]: a constant relative displacement near identity (no motion).
//! * [`DisconnectedFilter`]: free 6-DoF relative motion with constant velocity and white
//!   acceleration: the model for "none of the above".
//!
//! The paper and OMIP parametrise axes by azimuth and elevation, which is singular at the poles
//! (an axis along the camera's y axis is common: a door hinge). Here the axis lives on the sphere
//! with a 2-D error in its tangent plane; [`JointEstimate`] still reports azimuth/elevation.
//!
//! # Model selection
//!
//! Each filter scores every frame by its *predictive* density of the measurement,
//! `log N(y; 0, S)` before the update. The running sum of those terms is the model's log marginal
//! likelihood (prequential evidence): a model with more free parameters spreads its predictions
//! wider and pays for it automatically — a Bayesian Occam factor, where OMIP averages densities with
//! hard-coded σ and scores "disconnected" by a constant. Two guards make the evidence usable online:
//! a per-frame floor ([`SelectionParams::outlier_nats`] below the best model, a Gaussian + outlier
//! mixture in effect, so one bad frame cannot bury a model) and exponential forgetting
//! ([`SelectionParams::forgetting`]) so a model can win back when the mechanism changes.
//! Probabilities are the softmax of the evidence plus the log prior.

mod free;
mod prismatic;
mod revolute;

pub use free::{DisconnectedFilter, RigidFilter};
pub use prismatic::PrismaticFilter;
pub use revolute::RevoluteFilter;

use core::fmt;

use nalgebra::{Matrix2, Matrix3, Matrix6, Vector3};

use crate::ekf::EkfError;
use crate::math;
use crate::se3::Se3;

/// The four joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum JointKind {
    /// Rigidly connected: no relative motion.
    Rigid,
    /// Translation along an axis.
    Prismatic,
    /// Rotation about an axis.
    Revolute,
    /// No constraint between the bodies.
    Disconnected,
}

impl JointKind {
    /// All kinds, in the index order used by probability arrays.
    pub const ALL: [JointKind; 4] = [
        JointKind::Rigid,
        JointKind::Prismatic,
        JointKind::Revolute,
        JointKind::Disconnected,
    ];

    /// Index into probability arrays.
    #[inline]
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            JointKind::Rigid => 0,
            JointKind::Prismatic => 1,
            JointKind::Revolute => 2,
            JointKind::Disconnected => 3,
        }
    }

    /// Lower-case name as in `model.json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Rigid => "rigid",
            JointKind::Prismatic => "prismatic",
            JointKind::Revolute => "revolute",
            JointKind::Disconnected => "disconnected",
        }
    }
}

impl fmt::Display for JointKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a joint-filter step failed. The filter is unchanged when an error is returned.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum JointError {
    /// `dt_secs` is negative or not finite.
    InvalidDt {
        /// The offending time step.
        dt_secs: f64,
    },
    /// The relative motion or its covariance is not finite.
    NonFiniteMeasurement,
    /// The numerical update failed.
    Ekf(EkfError),
}

impl fmt::Display for JointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidDt { dt_secs } => {
                write!(f, "invalid time step {dt_secs} s: must be finite and >= 0")
            }
            Self::NonFiniteMeasurement => write!(f, "relative motion is not finite"),
            Self::Ekf(e) => write!(f, "joint update failed: {e}"),
        }
    }
}

impl core::error::Error for JointError {}

impl From<EkfError> for JointError {
    fn from(e: EkfError) -> Self {
        Self::Ekf(e)
    }
}

/// Displacement of the child relative to the parent since the reference time, with covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeMotion {
    /// `D = parent_displacement⁻¹ · child_displacement`.
    pub pose: Se3,
    /// 6×6 covariance of `D` (left perturbation, `[ω; v]`).
    pub cov: Matrix6<f64>,
}

impl RelativeMotion {
    /// The relative motion of `child` with respect to `parent`, both displacements since the
    /// reference time in the same frame, with independent covariances (left perturbations):
    /// `D = P⁻¹ C`, `Σ_D = Ad(P⁻¹) (Σ_P + Σ_C) Ad(P⁻¹)ᵀ`.
    #[must_use]
    pub fn between(
        parent: &Se3,
        parent_cov: &Matrix6<f64>,
        child: &Se3,
        child_cov: &Matrix6<f64>,
    ) -> Self {
        let p_inv = parent.inverse();
        let ad = p_inv.adjoint();
        let cov = ad * (parent_cov + child_cov) * ad.transpose();
        Self {
            pose: p_inv * *child,
            cov: (cov + cov.transpose()) * 0.5,
        }
    }

    /// `true` when pose and covariance are finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.pose.is_finite() && self.cov.iter().all(|x| x.is_finite())
    }
}

/// What a joint filter reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointEstimate {
    /// The joint type of the filter.
    pub kind: JointKind,
    /// Unit axis (prismatic, revolute), parent frame at the reference time.
    pub axis: Option<Vector3<f64>>,
    /// 2×2 covariance of the axis in its tangent plane (rad²), with the basis vectors used.
    pub axis_cov: Option<(Matrix2<f64>, [Vector3<f64>; 2])>,
    /// Point on the axis (revolute): the one closest to the filter's reference point.
    pub point: Option<Vector3<f64>>,
    /// 3×3 covariance of the point, restricted to the plane orthogonal to the axis.
    pub point_cov: Option<Matrix3<f64>>,
    /// Joint value `q` since the reference (m or rad).
    pub value: f64,
    /// Standard deviation of `q`.
    pub value_std: f64,
    /// Joint rate `q̇`.
    pub rate: f64,
    /// `true` once the filter has seen enough motion to set its axis from data.
    pub initialized: bool,
}

impl JointEstimate {
    /// `true` when every number of the estimate (axis, point, their covariances, value, its
    /// standard deviation and rate) is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        let v3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        self.axis.as_ref().is_none_or(v3)
            && self
                .axis_cov
                .as_ref()
                .is_none_or(|(c, b)| c.iter().all(|x| x.is_finite()) && b.iter().all(v3))
            && self.point.as_ref().is_none_or(v3)
            && self
                .point_cov
                .as_ref()
                .is_none_or(|c| c.iter().all(|x| x.is_finite()))
            && self.value.is_finite()
            && self.value_std.is_finite()
            && self.rate.is_finite()
    }

    /// Largest axis standard deviation (degrees), from the tangent covariance.
    #[must_use]
    pub fn axis_std_deg(&self) -> Option<f64> {
        self.axis_cov
            .map(|(c, _)| math::sqrt(max_eig2(&c)).to_degrees())
    }

    /// Largest standard deviation of the axis point orthogonal to the axis (m).
    #[must_use]
    pub fn point_std_m(&self) -> Option<f64> {
        self.point_cov.map(|c| {
            let e = nalgebra::SymmetricEigen::new(c).eigenvalues;
            math::sqrt(e.max().max(0.0))
        })
    }

    /// Azimuth and elevation (rad) of the axis: `o = (cos e cos a, cos e sin a, sin e)`.
    #[must_use]
    pub fn azimuth_elevation(&self) -> Option<(f64, f64)> {
        self.axis
            .map(|o| (math::atan2(o.y, o.x), math::asin_clamped(o.z)))
    }

    /// Squared Mahalanobis distance (2 dof) of a true axis from the estimate, sign-agnostic; for
    /// calibration checks (inside the 95 % region iff below 5.991).
    #[must_use]
    pub fn axis_mahalanobis_sq(&self, truth: &Vector3<f64>) -> Option<f64> {
        let o = self.axis?;
        let (c, [b1, b2]) = self.axis_cov?;
        let t = if truth.dot(&o) < 0.0 { -truth } else { *truth };
        let e = nalgebra::Vector2::new(t.dot(&b1), t.dot(&b2));
        let chol = nalgebra::Cholesky::new(c)?;
        Some(e.dot(&chol.solve(&e)))
    }
}

/// Largest eigenvalue of a symmetric 2×2 matrix.
fn max_eig2(c: &Matrix2<f64>) -> f64 {
    let m = 0.5 * (c[(0, 0)] + c[(1, 1)]);
    let d = 0.5 * (c[(0, 0)] - c[(1, 1)]);
    let off = 0.5 * (c[(0, 1)] + c[(1, 0)]);
    (m + math::sqrt(d * d + off * off)).max(0.0)
}

/// Orthonormal basis of the plane orthogonal to the unit vector `o`, chosen deterministically.
#[must_use]
pub(crate) fn tangent_basis(o: &Vector3<f64>) -> [Vector3<f64>; 2] {
    let a = o.map(math::abs);
    let e = if a.x <= a.y && a.x <= a.z {
        Vector3::x()
    } else if a.y <= a.z {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let b1 = o.cross(&e);
    let b1 = b1 / b1.norm();
    [b1, o.cross(&b1)]
}

/// Moves the unit axis `o` by the tangent step `d` and returns the new axis and the 2×2 matrix
/// that carries tangent coordinates from the old basis to the new one.
pub(crate) fn retract_axis(
    o: &Vector3<f64>,
    d: &nalgebra::Vector2<f64>,
) -> (Vector3<f64>, Matrix2<f64>) {
    let [b1, b2] = tangent_basis(o);
    let moved = o + b1 * d.x + b2 * d.y;
    let n = moved.norm();
    let new = if n.is_finite() && n > 0.0 {
        moved / n
    } else {
        *o
    };
    let [c1, c2] = tangent_basis(&new);
    let t = Matrix2::new(c1.dot(&b1), c1.dot(&b2), c2.dot(&b1), c2.dot(&b2));
    (new, t)
}

/// Noise and initialisation parameters shared by the joint filters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointParams {
    /// Spectral density of the joint acceleration for revolute joints, `(rad/s²)²·s` (default 4).
    pub revolute_accel_psd: f64,
    /// Spectral density of the joint acceleration for prismatic joints, `(m/s²)²·s` (default 0.5).
    pub prismatic_accel_psd: f64,
    /// Spectral densities `[angular, linear]` of the free relative acceleration of the
    /// disconnected model (default `[4, 0.5]`, the same prior as a rigid body's motion).
    pub free_accel_psd: [f64; 2],
    /// Random-walk density of the axis direction, rad²/s (default 1e-6: axes are fixed).
    pub axis_walk_psd: f64,
    /// Random-walk density of the revolute axis point, m²/s (default 1e-6).
    pub point_walk_psd: f64,
    /// Random-walk density `[rad²/s, m²/s]` of a rigid connection's offset, about the pair's
    /// reference point (default `[1e-8, 1e-9]`: a rigid connection does not creep, and a walk that
    /// could follow slow motion would hide the onset of motion).
    pub rigid_walk_psd: [f64; 2],
    /// Prior standard deviations `[rad, m]` of a rigid connection's offset (default `[0.01, 0.003]`).
    pub rigid_prior_std: [f64; 2],
    /// Extra measurement noise `[rad, m]` for what the models leave out, about the pair's
    /// reference point (default `[1e-3, 5e-4]`).
    pub slack_std: [f64; 2],
    /// A motion initialises a filter's axis once it exceeds this many standard deviations of the
    /// measurement (default 8).
    pub init_sigmas: f64,
    /// ... and at least this much rotation, rad (default 3°).
    pub init_min_angle_rad: f64,
    /// ... or translation, m (default 1 cm).
    pub init_min_translation_m: f64,
    /// Factor applied to the standard deviations derived from the initialising measurement
    /// (default 3: an axis from one noisy displacement is a prior, not a measurement).
    pub init_inflation: f64,
    /// Prior standard deviation of the joint rate before it is observed (default 1 rad/s or m/s).
    pub rate_prior_std: f64,
    /// Prior standard deviation of the axis point along the axis, m (unobservable; default 1).
    pub point_along_axis_std_m: f64,
}

impl Default for JointParams {
    fn default() -> Self {
        Self {
            revolute_accel_psd: 4.0,
            prismatic_accel_psd: 0.5,
            free_accel_psd: [4.0, 0.5],
            axis_walk_psd: 1e-6,
            point_walk_psd: 1e-6,
            rigid_walk_psd: [1e-8, 1e-9],
            rigid_prior_std: [0.01, 0.003],
            slack_std: [1e-3, 5e-4],
            init_sigmas: 8.0,
            init_min_angle_rad: 3f64.to_radians(),
            init_min_translation_m: 0.01,
            init_inflation: 3.0,
            rate_prior_std: 1.0,
            point_along_axis_std_m: 1.0,
        }
    }
}

impl JointParams {
    /// The joint rate a filter starts from when motion reveals its axis: the mean rate since the
    /// reference, `q / elapsed`, kept within three prior standard deviations (a tiny or zero
    /// elapsed time, e.g. repeated timestamps, would otherwise make it arbitrarily large).
    #[must_use]
    pub fn initial_rate(&self, q: f64, elapsed_secs: f64) -> f64 {
        let limit = 3.0 * self.rate_prior_std;
        let rate = q / elapsed_secs;
        if elapsed_secs > 0.0 && rate.is_finite() {
            rate.clamp(-limit, limit)
        } else {
            0.0
        }
    }

    /// The slack covariance [`JointParams::slack_std`] about `reference` (camera frame): angular
    /// slack is a rotation about the reference point, not about the camera origin, where it would
    /// move the object by the angle times its distance.
    #[must_use]
    pub fn slack_cov(&self, reference: &Vector3<f64>) -> Matrix6<f64> {
        let [sa, sl] = self.slack_std;
        cov_about(reference, sa * sa, sl * sl)
    }
}

pub(crate) use crate::rigid_body::twist_cov_about as cov_about;

/// The constant offset of the relative motion learnt while the pair was at rest: what the
/// one-degree-of-freedom filters start from when motion reveals their axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RestOffset {
    /// Offset as a twist `[ω; v]`.
    pub(crate) mean: nalgebra::Vector6<f64>,
    /// Its covariance.
    pub(crate) cov: Matrix6<f64>,
}

/// Variance given to the reference offset when no reference uncertainty is known: tiny, so the
/// covariance stays positive definite without letting the offset absorb anything.
pub(crate) const OFFSET_PRIOR_FLOOR: f64 = 1e-14;

/// Jacobian of `log(J(q) exp(ε̂ + dε) (J(q) exp(ε̂))⁻¹)` with respect to `dε`: `Ad(J(q)) J_l(ε̂)`.
pub(crate) fn offset_jacobian(joint_pose: &Se3, offset: &nalgebra::Vector6<f64>) -> Matrix6<f64> {
    joint_pose.adjoint() * crate::se3::se3_left_jacobian(&crate::se3::Twist::from_vector(offset))
}

/// `p` when finite, else the origin: a reference point only chooses what is reported and where
/// noise is modelled, so a bad one must not poison a filter.
pub(crate) fn finite_or_origin(p: Vector3<f64>) -> Vector3<f64> {
    if p.iter().all(|x| x.is_finite()) {
        p
    } else {
        Vector3::zeros()
    }
}

pub(crate) fn check_dt(dt_secs: f64) -> Result<(), JointError> {
    if dt_secs.is_finite() && dt_secs >= 0.0 {
        Ok(())
    } else {
        Err(JointError::InvalidDt { dt_secs })
    }
}

/// Parameters of the model selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionParams {
    /// Prior probabilities `[rigid, prismatic, revolute, disconnected]` (default uniform, as the
    /// paper's 1/4).
    pub prior: [f64; 4],
    /// A model's per-frame log-likelihood is floored at this many nats below the best model's
    /// (default 25).
    pub outlier_nats: f64,
    /// Per-frame exponential forgetting of the accumulated evidence, in `(0, 1]` (default 0.995:
    /// a memory of ~200 frames).
    pub forgetting: f64,
}

impl Default for SelectionParams {
    fn default() -> Self {
        Self {
            prior: [0.25; 4],
            outlier_nats: 25.0,
            forgetting: 0.995,
        }
    }
}

/// The four joint filters of one body pair and the selection among them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointPair {
    rigid: RigidFilter,
    prismatic: PrismaticFilter,
    revolute: RevoluteFilter,
    disconnected: DisconnectedFilter,
    selection: SelectionParams,
    log_evidence: [f64; 4],
    frames: usize,
    parent_reference_cov: Matrix6<f64>,
    rest_offset: Option<RestOffset>,
    rest_frozen: bool,
    born_moving: bool,
    slack: Matrix6<f64>,
}

impl JointPair {
    /// A pair whose relative motion starts now. `reference_point` (parent frame, m), typically the
    /// child's centroid, fixes which point on a revolute axis is reported and is the point whose
    /// motion decides when a prismatic axis is initialised.
    #[must_use]
    pub fn new(
        params: JointParams,
        selection: SelectionParams,
        reference_point: Vector3<f64>,
    ) -> Self {
        Self {
            rigid: RigidFilter::new(params, reference_point),
            prismatic: PrismaticFilter::new(params, reference_point),
            revolute: RevoluteFilter::new(params, reference_point),
            disconnected: DisconnectedFilter::new(params, reference_point),
            selection,
            log_evidence: [0.0; 4],
            frames: 0,
            parent_reference_cov: Matrix6::zeros(),
            rest_offset: None,
            rest_frozen: false,
            born_moving: false,
            slack: params.slack_cov(&finite_or_origin(reference_point)),
        }
    }

    /// Declares how uncertain the two bodies' frames were when the pair was formed (6×6, left
    /// perturbations in the reference frame). Every later relative motion is measured against
    /// those frames, so their errors are one constant offset shared by all measurements — not
    /// noise that averages out. Each filter estimates that offset with this prior, and reported
    /// axes and points include the parent's part (the frame they are expressed in). Call before
    /// the first step.
    #[must_use]
    pub fn with_reference_cov(mut self, parent: Matrix6<f64>, child: Matrix6<f64>) -> Self {
        let finite = parent.iter().chain(child.iter()).all(|x| x.is_finite());
        if !finite {
            return self;
        }
        let sum = parent + child;
        let mut offset = (sum + sum.transpose()) * 0.5;
        for i in 0..6 {
            offset[(i, i)] += OFFSET_PRIOR_FLOOR;
        }
        self.rigid.set_offset_prior(&offset);
        self.prismatic.set_offset_prior(&offset);
        self.revolute.set_offset_prior(&offset);
        self.disconnected.set_offset_prior(&offset);
        self.parent_reference_cov = (parent + parent.transpose()) * 0.5;
        self
    }

    /// For a pair whose relative motion has already begun at its first measurement (a body
    /// found once it moved): no rest offset is learnt from the first frames, which are not at
    /// rest, and the first measurement sets the models up without scoring them. Call before
    /// the first step.
    #[must_use]
    pub fn moving_from_start(mut self) -> Self {
        self.rest_frozen = true;
        self.born_moving = true;
        self
    }

    /// Predicts every filter `dt_secs` ahead and updates it with `m`; returns the new type
    /// probabilities `[rigid, prismatic, revolute, disconnected]`.
    ///
    /// # Errors
    /// Invalid `dt`, a non-finite measurement or a numerical failure; nothing changes then.
    pub fn step(&mut self, dt_secs: f64, m: &RelativeMotion) -> Result<[f64; 4], JointError> {
        check_dt(dt_secs)?;
        if !m.is_finite() {
            return Err(JointError::NonFiniteMeasurement);
        }
        let m = &RelativeMotion {
            pose: m.pose,
            cov: m.cov + self.slack,
        };
        // All or nothing: each filter leaves itself unchanged when it fails, so only the filters
        // already stepped need restoring (cheaper than stepping a copy of the whole pair).
        let rigid_before = self.rigid;
        let rigid_ll = self.rigid.step(dt_secs, m)?;
        // Learn the offset while the pair is at rest, and stop for good at the first frame that
        // contradicts rest: afterwards the rigid offset would creep along with slow motion.
        let (mut rest_offset, mut rest_frozen) = (self.rest_offset, self.rest_frozen);
        if !rest_frozen {
            match self.rigid.rest_offset() {
                Some(rest) => rest_offset = Some(rest),
                None => rest_frozen = true,
            }
        }
        let rest = rest_offset.as_ref();
        let prismatic_before = self.prismatic;
        let prismatic_ll = match self.prismatic.step(dt_secs, m, rest) {
            Ok(l) => l,
            Err(e) => {
                self.rigid = rigid_before;
                return Err(e);
            }
        };
        let revolute_before = self.revolute;
        let revolute_ll = match self.revolute.step(dt_secs, m, rest) {
            Ok(l) => l,
            Err(e) => {
                self.rigid = rigid_before;
                self.prismatic = prismatic_before;
                return Err(e);
            }
        };
        let disconnected_before = self.disconnected;
        let disconnected_ll = match self.disconnected.step(dt_secs, m) {
            Ok(l) => l,
            Err(e) => {
                self.rigid = rigid_before;
                self.prismatic = prismatic_before;
                self.revolute = revolute_before;
                return Err(e);
            }
        };
        // A measurement of extreme magnitude can leave a filter (an initialisation from it, say)
        // with an overflowed state although each update succeeded: all or nothing here too.
        let finite = JointKind::ALL.iter().all(|&k| self.estimate(k).is_finite())
            && [rigid_ll, prismatic_ll, revolute_ll, disconnected_ll]
                .iter()
                .all(|l| !l.is_nan());
        if !finite {
            self.rigid = rigid_before;
            self.prismatic = prismatic_before;
            self.revolute = revolute_before;
            self.disconnected = disconnected_before;
            return Err(JointError::Ekf(EkfError::NonFinite {
                what: "joint filter state",
            }));
        }
        let ll = [rigid_ll, prismatic_ll, revolute_ll, disconnected_ll];
        self.rest_offset = rest_offset;
        self.rest_frozen = rest_frozen;
        // A pair found once it had moved sets every model up from its first measurement (the
        // displacement since rest) and scores none: it already refutes "rigid since rest", but
        // scoring it would weigh the rigid model's tight prior against the joints' broad axis
        // priors — a head start for rigid that the motion then needs many frames to undo.
        let scored = !(self.frames == 0 && self.born_moving);
        if scored {
            let best = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lambda = self.selection.forgetting.clamp(0.0, 1.0);
            for (e, l) in self.log_evidence.iter_mut().zip(ll) {
                *e = lambda * *e + l.max(best - self.selection.outlier_nats);
            }
        }
        self.frames += 1;
        Ok(self.probabilities())
    }

    /// Type probabilities `[rigid, prismatic, revolute, disconnected]`.
    #[must_use]
    pub fn probabilities(&self) -> [f64; 4] {
        let mut logp = [0.0; 4];
        for ((l, e), prior) in logp
            .iter_mut()
            .zip(self.log_evidence)
            .zip(self.selection.prior)
        {
            *l = e + if prior > 0.0 {
                math::ln(prior)
            } else {
                f64::NEG_INFINITY
            };
        }
        let max = logp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            return [0.25; 4];
        }
        let mut p = logp.map(|l| math::exp(l - max));
        let sum: f64 = p.iter().sum();
        p.iter_mut().for_each(|x| *x /= sum);
        p
    }

    /// Accumulated log evidence `[rigid, prismatic, revolute, disconnected]`.
    #[must_use]
    pub fn log_evidence(&self) -> [f64; 4] {
        self.log_evidence
    }

    /// Number of frames fed.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The most probable type.
    #[must_use]
    pub fn most_likely(&self) -> JointKind {
        let p = self.probabilities();
        let mut best = 0;
        for i in 1..4 {
            if p[i] > p[best] {
                best = i;
            }
        }
        JointKind::ALL[best]
    }

    /// The estimate of the filter of `kind`.
    #[must_use]
    pub fn estimate(&self, kind: JointKind) -> JointEstimate {
        self.estimate_ahead(kind, 0.0)
    }

    /// The estimate of the filter of `kind` predicted `dt_secs` past the pair's last step (a
    /// pair whose bodies went unobserved): the joint value moves on at its rate and its
    /// uncertainty grows, instead of standing still with the confidence it had when last seen.
    #[must_use]
    pub fn estimate_ahead(&self, kind: JointKind, dt_secs: f64) -> JointEstimate {
        let mut e = match kind {
            JointKind::Rigid => self.rigid.estimate(),
            JointKind::Prismatic => self.prismatic.estimate_ahead(dt_secs),
            JointKind::Revolute => self.revolute.estimate_ahead(dt_secs),
            JointKind::Disconnected => self.disconnected.estimate(),
        };
        // The axis is expressed in the parent's frame at the reference time, itself uncertain.
        let frame = &self.parent_reference_cov;
        if let Some((c, [b1, b2])) = e.axis_cov.as_mut() {
            let w = frame.fixed_view::<3, 3>(0, 0);
            let b = nalgebra::Matrix3x2::from_columns(&[*b1, *b2]);
            *c += b.transpose() * w * b;
        }
        if let (Some(pc), Some(p), Some(o)) = (e.point_cov.as_mut(), e.point, e.axis) {
            let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-crate::se3::hat(&p)));
            j.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            let proj = Matrix3::identity() - o * o.transpose();
            *pc += proj * j * frame * j.transpose() * proj;
        }
        e
    }

    /// The relative motion the filter of `kind` predicts `dt_secs` ahead (mean and covariance):
    /// the kinematic level's prediction for the rigid-body level.
    ///
    /// # Errors
    /// [`JointError::InvalidDt`].
    pub fn predict(&self, kind: JointKind, dt_secs: f64) -> Result<RelativeMotion, JointError> {
        match kind {
            JointKind::Rigid => self.rigid.predict_motion(dt_secs),
            JointKind::Prismatic => self.prismatic.predict_motion(dt_secs),
            JointKind::Revolute => self.revolute.predict_motion(dt_secs),
            JointKind::Disconnected => self.disconnected.predict_motion(dt_secs),
        }
    }
}

/// Predicted covariance of a one-degree-of-freedom joint state `[δa (2), …, q, q̇, …]` with the
/// joint value at index `q` and its rate at `q + 1`: constant rate, white joint acceleration of
/// density `accel_psd`, a random walk of the axis, and whatever else `extra` adds to the noise.
pub(crate) fn predict_one_dof<const N: usize>(
    cov: &nalgebra::SMatrix<f64, N, N>,
    params: &JointParams,
    accel_psd: f64,
    q: usize,
    dt: f64,
    extra: impl Fn(&mut nalgebra::SMatrix<f64, N, N>, f64),
) -> nalgebra::SMatrix<f64, N, N> {
    let mut qn = nalgebra::SMatrix::<f64, N, N>::zeros();
    let wa = params.axis_walk_psd * dt;
    qn[(0, 0)] = wa;
    qn[(1, 1)] = wa;
    qn[(q, q)] = accel_psd * dt * dt * dt / 3.0;
    qn[(q, q + 1)] = accel_psd * dt * dt / 2.0;
    qn[(q + 1, q)] = qn[(q, q + 1)];
    qn[(q + 1, q + 1)] = accel_psd * dt;
    extra(&mut qn, dt);
    let c = constant_rate_transition(cov, q, q + 1, dt) + qn;
    (c + c.transpose()) * 0.5
}

/// `F P Fᵀ` for the transition `q ← q + q̇ dt` (identity elsewhere), in O(N) instead of O(N³):
/// row `q` gains `dt` times row `q̇`, then column `q` gains `dt` times column `q̇`.
pub(crate) fn constant_rate_transition<const N: usize>(
    cov: &nalgebra::SMatrix<f64, N, N>,
    q: usize,
    rate: usize,
    dt: f64,
) -> nalgebra::SMatrix<f64, N, N> {
    let mut c = *cov;
    for j in 0..N {
        c[(q, j)] += dt * c[(rate, j)];
    }
    for i in 0..N {
        c[(i, q)] += dt * c[(i, rate)];
    }
    c
}

/// The innovation on the group, `log(D_measured · D_predicted⁻¹)`.
pub(crate) fn innovation(m: &RelativeMotion, predicted: &Se3) -> nalgebra::Vector6<f64> {
    (m.pose * predicted.inverse()).log().to_vector()
}

#[cfg(test)]
mod tests {
    use super::prismatic::carry_tangent;
    use super::*;
    use nalgebra::{Matrix2, SMatrix, Vector2};
    use proptest::prelude::*;

    fn unit(x: f64, y: f64, z: f64) -> Vector3<f64> {
        let v = Vector3::new(x, y, z);
        v / v.norm()
    }

    fn some_motion() -> RelativeMotion {
        RelativeMotion {
            pose: Se3::exp(&crate::se3::Twist::new(
                Vector3::new(0.0, 0.1, 0.0),
                Vector3::new(0.01, 0.0, 0.0),
            )),
            cov: Matrix6::identity() * 1e-6,
        }
    }

    proptest! {
        #[test]
        fn tangent_basis_is_orthonormal(x in -1.0..1.0f64, y in -1.0..1.0f64, z in -1.0..1.0f64) {
            prop_assume!(x * x + y * y + z * z > 1e-6);
            let o = unit(x, y, z);
            let [b1, b2] = tangent_basis(&o);
            for (a, b) in [(b1, b2), (b1, o), (b2, o)] {
                prop_assert!(a.dot(&b).abs() < 1e-12);
            }
            prop_assert!((b1.norm() - 1.0).abs() < 1e-12 && (b2.norm() - 1.0).abs() < 1e-12);
            // A zero step keeps the axis and carries tangent coordinates by the identity.
            let (same, carry) = retract_axis(&o, &Vector2::zeros());
            prop_assert!((same - o).norm() < 1e-12);
            prop_assert!((carry - Matrix2::identity()).norm() < 1e-12);
        }

        #[test]
        fn structured_covariance_updates_equal_the_dense_products(
            seed in proptest::collection::vec(-1.0..1.0f64, 49),
            dt in 0.0..0.1f64,
            angle in -3.0..3.0f64,
        ) {
            let a = SMatrix::<f64, 7, 7>::from_iterator(seed);
            let p = a * a.transpose();
            let mut f = SMatrix::<f64, 7, 7>::identity();
            f[(5, 6)] = dt;
            let dense = f * p * f.transpose();
            prop_assert!((constant_rate_transition(&p, 5, 6, dt) - dense).norm() < 1e-12 * (1.0 + p.norm()));
            let (s, c) = angle.sin_cos();
            let carry = Matrix2::new(c, -s, s, c);
            let mut t = SMatrix::<f64, 7, 7>::identity();
            t.fixed_view_mut::<2, 2>(0, 0).copy_from(&carry);
            let mut carried = p;
            carry_tangent(&mut carried, &carry);
            prop_assert!((carried - t * p * t.transpose()).norm() < 1e-12 * (1.0 + p.norm()));
        }
    }

    #[test]
    fn kinds_index_and_name() {
        for (i, k) in JointKind::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
        assert_eq!(alloc::format!("{}", JointKind::Revolute), "revolute");
        assert_eq!(JointKind::Disconnected.name(), "disconnected");
    }

    /// Regression (fuzz `joint_filters`): a reference point and a measurement of extreme
    /// magnitude initialised the revolute filter with an overflowed covariance while every update
    /// "succeeded". The step must fail and leave every estimate finite.
    #[test]
    fn an_overflowing_initialisation_is_refused_and_changes_nothing() {
        let reference = Vector3::new(1.4e-309, -1.46e144, 2.0);
        let mut pair = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            reference,
        );
        let rotation = crate::se3::so3_exp(&Vector3::new(0.0, 1.727, 0.0));
        let mut cov = Matrix6::identity() * 3e-4;
        cov[(5, 5)] = 1.4e222;
        let m = RelativeMotion {
            pose: Se3::new(rotation, Vector3::new(-3.4e192, 0.078, 4.8e84)),
            cov,
        };
        let before = pair;
        if pair.step(0.066, &m).is_err() {
            assert_eq!(pair, before);
        }
        for kind in JointKind::ALL {
            assert!(
                pair.estimate(kind).is_finite(),
                "{kind}: {:?}",
                pair.estimate(kind)
            );
        }
        let p = pair.probabilities();
        assert!(p.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn probabilities_are_a_distribution_and_errors_change_nothing() {
        let mut pair = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            Vector3::new(0.0, 0.0, 1.5),
        )
        .with_reference_cov(Matrix6::identity() * 1e-8, Matrix6::identity() * 1e-8);
        let p = pair.probabilities();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(
            p.iter().all(|x| (x - 0.25).abs() < 1e-12),
            "uniform prior: {p:?}"
        );
        for _ in 0..5 {
            let p = pair.step(1.0 / 30.0, &some_motion()).unwrap();
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(p.iter().all(|x| (0.0..=1.0).contains(x)));
        }
        let before = pair;
        assert_eq!(
            pair.step(-1.0, &some_motion()),
            Err(JointError::InvalidDt { dt_secs: -1.0 })
        );
        let mut bad = some_motion();
        bad.cov[(2, 2)] = f64::INFINITY;
        assert_eq!(pair.step(0.03, &bad), Err(JointError::NonFiniteMeasurement));
        let mut singular = some_motion();
        singular.cov = -Matrix6::identity();
        assert!(pair.step(0.03, &singular).is_err());
        assert_eq!(pair, before);
        assert_eq!(pair.frames(), 5);
    }

    /// Fuzz finding: a first motion after a vanishing time step gave an infinite rate.
    #[test]
    fn tiny_time_steps_give_a_bounded_rate() {
        let mut pair = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            Vector3::zeros(),
        );
        let m = RelativeMotion {
            pose: Se3::from_translation(Vector3::new(0.1, 0.0, 0.0)),
            cov: Matrix6::identity() * 1e-8,
        };
        pair.step(1e-320, &m).unwrap();
        for kind in JointKind::ALL {
            let e = pair.estimate(kind);
            assert!(
                e.rate.is_finite() && e.rate.abs() <= 3.0,
                "{kind}: {}",
                e.rate
            );
        }
        assert!(pair.step(1.0 / 30.0, &m).is_ok());
    }

    /// A pair found moving: its first measurement (the displacement since rest) sets the models
    /// up but scores none, so a revolute motion that goes on is revolute within a few frames
    /// instead of first losing to a rigid model that absorbed the displacement.
    #[test]
    fn a_pair_found_moving_scores_from_its_second_measurement() {
        let axis = Vector3::new(0.0, 0.0, 1.0);
        let point = Vector3::new(0.1, 0.0, 0.5);
        let at = |q: f64| {
            let r = Se3::exp(&crate::se3::Twist::new(axis * q, Vector3::zeros()));
            RelativeMotion {
                pose: Se3::from_translation(point) * r * Se3::from_translation(-point),
                cov: Matrix6::identity() * 1e-6,
            }
        };
        let mut pair = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            point + Vector3::new(0.1, 0.0, 0.0),
        )
        .moving_from_start();
        let p = pair.step(1.0, &at(0.1)).unwrap();
        assert_eq!(p, [0.25; 4], "the first measurement scores no model");
        assert_eq!(pair.log_evidence(), [0.0; 4]);
        for k in 1..=5 {
            pair.step(1.0 / 30.0, &at(0.1 + 0.01 * f64::from(k)))
                .unwrap();
        }
        assert_eq!(
            pair.most_likely(),
            JointKind::Revolute,
            "{:?}",
            pair.probabilities()
        );
        // A pair formed at rest scores its first measurement as usual.
        let mut rest = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            Vector3::zeros(),
        );
        rest.step(1.0 / 30.0, &at(0.0)).unwrap();
        assert_ne!(rest.log_evidence(), [0.0; 4]);
    }

    /// Fuzz finding: an absurd but finite motion left NaN in the pair.
    #[test]
    fn absurd_motion_is_rejected_without_damage() {
        let mut pair = JointPair::new(
            JointParams::default(),
            SelectionParams::default(),
            Vector3::zeros(),
        );
        let before = pair;
        let m = RelativeMotion {
            pose: Se3::from_translation(Vector3::new(1.87e185, 2.26e169, 7.5e168)),
            cov: Matrix6::identity() * 1e-6,
        };
        let _ = pair.step(0.0, &m);
        for kind in JointKind::ALL {
            let e = pair.estimate(kind);
            assert!(e.value.is_finite() && e.rate.is_finite());
            assert!(e.axis.is_none_or(|a| (a.norm() - 1.0).abs() < 1e-9));
        }
        if pair != before {
            assert!(pair.step(1.0 / 30.0, &some_motion()).is_ok());
        }
    }

    #[test]
    fn axis_mahalanobis_is_sign_agnostic() {
        let o = unit(0.2, 1.0, -0.1);
        let basis = tangent_basis(&o);
        let e = JointEstimate {
            kind: JointKind::Prismatic,
            axis: Some(o),
            axis_cov: Some((Matrix2::identity() * 1e-4, basis)),
            point: None,
            point_cov: None,
            value: 0.0,
            value_std: 0.0,
            rate: 0.0,
            initialized: true,
        };
        let tilted = unit(0.2 + 0.01, 1.0, -0.1);
        let d = e.axis_mahalanobis_sq(&tilted).unwrap();
        assert!((e.axis_mahalanobis_sq(&-tilted).unwrap() - d).abs() < 1e-12);
        assert!(e.axis_mahalanobis_sq(&o).unwrap() < 1e-20);
        assert!((e.axis_std_deg().unwrap() - 0.01f64.to_degrees()).abs() < 1e-9);
        let (az, el) = e.azimuth_elevation().unwrap();
        let back = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        assert!((back - o).norm() < 1e-12);
    }
}
