//! Prismatic joint filter: state `[δa (2, axis tangent), q, q̇, ε (6, reference offset)]`.

use nalgebra::{Matrix2, Matrix6, SMatrix, Vector2, Vector3, Vector6};

use super::predict_one_dof;
use super::{
    check_dt, finite_or_origin, innovation, offset_jacobian, retract_axis, tangent_basis,
    JointError, JointEstimate, JointKind, JointParams, RelativeMotion, RestOffset,
    OFFSET_PRIOR_FLOOR,
};
use crate::ekf::joseph_correction;
use crate::math;
use crate::se3::{Se3, Twist};

const N: usize = 10;
type Mn = SMatrix<f64, N, N>;

/// Prismatic joint filter (paper 004, eq. 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrismaticFilter {
    params: JointParams,
    reference: Vector3<f64>,
    axis: Vector3<f64>,
    q: f64,
    rate: f64,
    cov: Mn,
    offset: Vector6<f64>,
    offset_prior: Matrix6<f64>,
    initialized: bool,
    elapsed_secs: f64,
}

impl PrismaticFilter {
    /// A filter with no motion seen yet (axis guess: the camera's z axis, q = 0). The motion of
    /// `reference` (typically the child's centroid) decides when the axis is initialised: the
    /// camera origin is far from the object, where rotation noise looks like translation.
    #[must_use]
    pub fn new(params: JointParams, reference: Vector3<f64>) -> Self {
        let mut cov = Mn::zeros();
        cov[(0, 0)] = 1.0;
        cov[(1, 1)] = 1.0;
        cov[(2, 2)] = 1e-8;
        cov[(3, 3)] = params.rate_prior_std * params.rate_prior_std;
        for i in 4..N {
            cov[(i, i)] = OFFSET_PRIOR_FLOOR;
        }
        Self {
            params,
            reference: finite_or_origin(reference),
            axis: Vector3::z(),
            q: 0.0,
            rate: 0.0,
            cov,
            offset: Vector6::zeros(),
            offset_prior: Matrix6::identity() * OFFSET_PRIOR_FLOOR,
            initialized: false,
            elapsed_secs: 0.0,
        }
    }

    /// Sets the prior covariance of the constant reference offset (before any step).
    pub(crate) fn set_offset_prior(&mut self, cov: &Matrix6<f64>) {
        self.cov.fixed_view_mut::<6, 6>(4, 4).copy_from(cov);
        self.offset_prior = *cov;
    }

    fn joint_pose(&self, q: f64) -> Se3 {
        Se3::from_translation(self.axis * q)
    }

    fn predicted_pose(&self, q: f64) -> Se3 {
        self.joint_pose(q) * Se3::exp(&Twist::from_vector(&self.offset))
    }

    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn predict_state(&self, dt: f64) -> (f64, f64, Mn) {
        let cov = predict_one_dof(
            &self.cov,
            &self.params,
            self.params.prismatic_accel_psd,
            2,
            dt,
            |_, _| {},
        );
        (self.q + self.rate * dt, self.rate, cov)
    }

    /// Predict `dt_secs`, score `m` by its predictive log density, update (or initialise the axis
    /// from `m` once the translation is significant). Returns the predictive log density.
    // Not inlined into `JointPair::step`: each filter's temporaries then live in its own frame,
    // one at a time, instead of all four in the caller's (the stack of one update on a
    // microcontroller, examples/firmware).
    #[inline(never)]
    pub(crate) fn step(
        &mut self,
        dt_secs: f64,
        m: &RelativeMotion,
        rest_offset: Option<&RestOffset>,
    ) -> Result<f64, JointError> {
        check_dt(dt_secs)?;
        let (q, rate, cov) = self.predict_state(dt_secs);
        let pred = self.predicted_pose(q);
        let y = innovation(m, &pred);
        let h = self.jacobian(q);
        let r = m.cov;
        let c = joseph_correction(&cov, &y, &h, &r)?;
        let ll = c.report.log_likelihood;
        self.elapsed_secs += dt_secs;
        if !self.initialized {
            // Displacement of the reference point and its covariance, J Σ Jᵀ with J = [−(Dc)^ I].
            let moved = m.pose.transform_point(&self.reference);
            let t = moved - self.reference;
            let j = crate::se3::point_left_jacobian(&moved);
            let ct = j * m.cov * j.transpose();
            let sigma_t = math::sqrt((ct[(0, 0)] + ct[(1, 1)] + ct[(2, 2)]) / 3.0);
            let norm = t.norm();
            if norm > self.params.init_min_translation_m && norm > self.params.init_sigmas * sigma_t
            {
                self.initialize(t, sigma_t, rest_offset);
                return Ok(ll);
            }
        }
        let (axis, carry) = retract_axis(&self.axis, &Vector2::new(c.dx[0], c.dx[1]));
        let mut new_cov = c.cov;
        carry_tangent(&mut new_cov, &carry);
        self.axis = axis;
        self.q = q + c.dx[2];
        self.rate = rate + c.dx[3];
        self.offset += c.dx.fixed_rows::<6>(4);
        self.cov = new_cov;
        Ok(ll)
    }

    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn initialize(&mut self, t: Vector3<f64>, sigma_t: f64, rest: Option<&RestOffset>) {
        let norm = t.norm();
        let inflate = self.params.init_inflation;
        let sa = (sigma_t / norm * inflate).min(1.0);
        self.axis = t / norm;
        self.q = norm;
        // The mean rate since the reference is the best guess of the current rate.
        self.rate = self.params.initial_rate(norm, self.elapsed_secs);
        // Before initialisation the model was mis-specified and its offset may have absorbed
        // motion: take the offset the frames at rest support (the rigid model's), or the prior.
        let (offset, offset_cov) =
            rest.map_or((Vector6::zeros(), self.offset_prior), |r| (r.mean, r.cov));
        self.offset = offset;
        self.cov = Mn::zeros();
        self.cov.fixed_view_mut::<6, 6>(4, 4).copy_from(&offset_cov);
        self.cov[(0, 0)] = sa * sa;
        self.cov[(1, 1)] = sa * sa;
        self.cov[(2, 2)] = (sigma_t * inflate) * (sigma_t * inflate);
        self.cov[(3, 3)] = self.params.rate_prior_std * self.params.rate_prior_std;
        self.initialized = true;
    }

    /// ∂ log(D(x ⊞ dx) D(x)⁻¹) / ∂dx: the joint part acts on translation only.
    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn jacobian(&self, q: f64) -> SMatrix<f64, 6, N> {
        let [b1, b2] = tangent_basis(&self.axis);
        let mut h = SMatrix::<f64, 6, N>::zeros();
        h.fixed_view_mut::<6, 6>(0, 4)
            .copy_from(&offset_jacobian(&self.joint_pose(q), &self.offset));
        for i in 0..3 {
            h[(3 + i, 0)] = q * b1[i];
            h[(3 + i, 1)] = q * b2[i];
            h[(3 + i, 2)] = self.axis[i];
        }
        h
    }

    /// The relative motion predicted `dt_secs` ahead.
    pub(crate) fn predict_motion(&self, dt_secs: f64) -> Result<RelativeMotion, JointError> {
        check_dt(dt_secs)?;
        let (q, _, cov) = self.predict_state(dt_secs);
        let h = self.jacobian(q);
        Ok(RelativeMotion {
            pose: self.predicted_pose(q),
            cov: h * cov * h.transpose(),
        })
    }
    /// The estimate predicted `dt_secs` past the last measurement (constant rate, the value's
    /// variance grown by the joint's acceleration noise): what the filter knows now of a joint
    /// whose bodies went unobserved. [`Self::estimate`] for `dt_secs ≤ 0`, a `dt_secs` that is
    /// not finite, or an uninitialised axis.
    #[must_use]
    pub fn estimate_ahead(&self, dt_secs: f64) -> JointEstimate {
        if !(dt_secs.is_finite() && dt_secs > 0.0 && self.initialized) {
            return self.estimate();
        }
        let (q, rate, cov) = self.predict_state(dt_secs);
        Self {
            q,
            rate,
            cov,
            ..*self
        }
        .estimate()
    }

    /// The current estimate.
    #[must_use]
    pub fn estimate(&self) -> JointEstimate {
        JointEstimate {
            kind: JointKind::Prismatic,
            axis: Some(self.axis),
            axis_cov: Some((
                self.cov.fixed_view::<2, 2>(0, 0).into_owned(),
                tangent_basis(&self.axis),
            )),
            point: None,
            point_cov: None,
            value: self.q,
            value_std: math::sqrt(self.cov[(2, 2)].max(0.0)),
            rate: self.rate,
            initialized: self.initialized,
        }
    }

    /// Twist of the predicted displacement per unit `q` (for feedback users): `[0; o]`.
    #[must_use]
    pub fn unit_twist(&self) -> Twist {
        Twist::from_vector(&Vector6::new(
            0.0,
            0.0,
            0.0,
            self.axis.x,
            self.axis.y,
            self.axis.z,
        ))
    }
}

/// Re-expresses the first two (tangent) coordinates of a covariance in a new tangent basis:
/// `T P Tᵀ` with `T = diag(carry, I)`, touching only the first two rows and columns.
pub(crate) fn carry_tangent<const N: usize>(cov: &mut SMatrix<f64, N, N>, carry: &Matrix2<f64>) {
    for j in 0..N {
        let (a, b) = (cov[(0, j)], cov[(1, j)]);
        cov[(0, j)] = carry[(0, 0)] * a + carry[(0, 1)] * b;
        cov[(1, j)] = carry[(1, 0)] * a + carry[(1, 1)] * b;
    }
    for i in 0..N {
        let (a, b) = (cov[(i, 0)], cov[(i, 1)]);
        cov[(i, 0)] = carry[(0, 0)] * a + carry[(0, 1)] * b;
        cov[(i, 1)] = carry[(1, 0)] * a + carry[(1, 1)] * b;
    }
    let c = *cov;
    *cov = (c + c.transpose()) * 0.5;
}
