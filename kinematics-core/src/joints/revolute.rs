//! Revolute joint filter: state `[δa (2, axis tangent), δp (3, axis point), q, q̇, ε (6, reference
//! offset)]`.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector2, Vector3, Vector6};

use super::predict_one_dof;
use super::prismatic::carry_tangent;
use super::{
    check_dt, finite_or_origin, innovation, offset_jacobian, retract_axis, tangent_basis,
    JointError, JointEstimate, JointKind, JointParams, RelativeMotion, RestOffset,
    OFFSET_PRIOR_FLOOR,
};
use crate::ekf::joseph_correction;
use crate::math;
use crate::se3::{hat, se3_left_jacobian, Se3, Twist};

const N: usize = 13;
type Mn = SMatrix<f64, N, N>;

/// Revolute joint filter (paper 004, eq. 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RevoluteFilter {
    params: JointParams,
    reference: Vector3<f64>,
    axis: Vector3<f64>,
    point: Vector3<f64>,
    q: f64,
    rate: f64,
    cov: Mn,
    offset: Vector6<f64>,
    offset_prior: Matrix6<f64>,
    initialized: bool,
    elapsed_secs: f64,
}

impl RevoluteFilter {
    /// A filter with no motion seen yet: axis guess the camera's y axis through `reference`.
    #[must_use]
    pub fn new(params: JointParams, reference: Vector3<f64>) -> Self {
        let mut cov = Mn::zeros();
        cov[(0, 0)] = 1.0;
        cov[(1, 1)] = 1.0;
        for i in 2..5 {
            cov[(i, i)] = params.point_along_axis_std_m * params.point_along_axis_std_m;
        }
        cov[(5, 5)] = 1e-8;
        cov[(6, 6)] = params.rate_prior_std * params.rate_prior_std;
        for i in 7..N {
            cov[(i, i)] = OFFSET_PRIOR_FLOOR;
        }
        let reference = finite_or_origin(reference);
        Self {
            params,
            reference,
            axis: Vector3::y(),
            point: reference,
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
        self.cov.fixed_view_mut::<6, 6>(7, 7).copy_from(cov);
        self.offset_prior = *cov;
    }

    fn joint_pose(&self, q: f64) -> Se3 {
        Se3::exp(&Self::twist(&self.axis, &self.point, q))
    }

    fn predicted_pose(&self, q: f64) -> Se3 {
        self.joint_pose(q) * Se3::exp(&Twist::from_vector(&self.offset))
    }

    fn twist(axis: &Vector3<f64>, point: &Vector3<f64>, q: f64) -> Twist {
        let w = axis * q;
        Twist::new(w, point.cross(&w))
    }

    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn predict_state(&self, dt: f64) -> (f64, f64, Mn) {
        let walk = self.params.point_walk_psd * dt;
        let cov = predict_one_dof(
            &self.cov,
            &self.params,
            self.params.revolute_accel_psd,
            5,
            dt,
            |qn, _| {
                for i in 2..5 {
                    qn[(i, i)] = walk;
                }
            },
        );
        (self.q + self.rate * dt, self.rate, cov)
    }

    /// ∂ log(D(x ⊞ dx) D(x)⁻¹) / ∂dx = J_l(η) ∂η/∂x with η = [q o; q p × o].
    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn jacobian(&self, q: f64) -> SMatrix<f64, 6, N> {
        let o = self.axis;
        let p = self.point;
        let [b1, b2] = tangent_basis(&o);
        let mut g = SMatrix::<f64, 6, 7>::zeros();
        let pb1 = p.cross(&b1);
        let pb2 = p.cross(&b2);
        let ho = hat(&o) * (-q);
        let po = p.cross(&o);
        for i in 0..3 {
            g[(i, 0)] = q * b1[i];
            g[(i, 1)] = q * b2[i];
            g[(3 + i, 0)] = q * pb1[i];
            g[(3 + i, 1)] = q * pb2[i];
            for j in 0..3 {
                g[(3 + i, 2 + j)] = ho[(i, j)];
            }
            g[(i, 5)] = o[i];
            g[(3 + i, 5)] = po[i];
        }
        let mut h = SMatrix::<f64, 6, N>::zeros();
        h.fixed_view_mut::<6, 7>(0, 0)
            .copy_from(&(se3_left_jacobian(&Self::twist(&o, &p, q)) * g));
        h.fixed_view_mut::<6, 6>(0, 7)
            .copy_from(&offset_jacobian(&self.joint_pose(q), &self.offset));
        h
    }

    /// Predict `dt_secs`, score `m`, update (or initialise from `m` once the rotation is
    /// significant). Returns the predictive log density.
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
            let xi = m.pose.log();
            let sigma_w = math::sqrt((m.cov[(0, 0)] + m.cov[(1, 1)] + m.cov[(2, 2)]) / 3.0);
            let sigma_v = math::sqrt((m.cov[(3, 3)] + m.cov[(4, 4)] + m.cov[(5, 5)]) / 3.0);
            let angle = xi.angular.norm();
            if angle > self.params.init_min_angle_rad && angle > self.params.init_sigmas * sigma_w {
                self.initialize(&xi, sigma_w, sigma_v, rest_offset);
                return Ok(ll);
            }
        }
        let (axis, carry) = retract_axis(&self.axis, &Vector2::new(c.dx[0], c.dx[1]));
        let mut new_cov = c.cov;
        carry_tangent(&mut new_cov, &carry);
        self.axis = axis;
        self.point += Vector3::new(c.dx[2], c.dx[3], c.dx[4]);
        self.q = q + c.dx[5];
        self.rate = rate + c.dx[6];
        self.offset += c.dx.fixed_rows::<6>(7);
        self.cov = new_cov;
        Ok(ll)
    }

    #[inline(never)] // its temporaries off the step\'s frame (stack on a microcontroller)
    fn initialize(&mut self, xi: &Twist, sigma_w: f64, sigma_v: f64, rest: Option<&RestOffset>) {
        let w = xi.angular;
        let angle = w.norm();
        let o = w / angle;
        // For a rotation about the line (p, o): v = −ω × p, so the part of p orthogonal to ω is
        // ω × v / |ω|².
        let p_perp = w.cross(&xi.linear) / (angle * angle);
        let point = p_perp + o * (self.reference - p_perp).dot(&o);
        let k = self.params.init_inflation;
        let sa = (k * sigma_w / angle).min(1.0);
        let sp = k * (sigma_v + p_perp.norm() * sigma_w) / angle;
        let along = self.params.point_along_axis_std_m;
        let oo = o * o.transpose();
        let pcov = (Matrix3::identity() - oo) * (sp * sp) + oo * (along * along);
        self.axis = o;
        self.point = point;
        self.q = angle;
        self.rate = self.params.initial_rate(angle, self.elapsed_secs);
        // Before initialisation the model was mis-specified and its offset may have absorbed
        // motion: take the offset the frames at rest support (the rigid model's), or the prior.
        let (offset, offset_cov) =
            rest.map_or((Vector6::zeros(), self.offset_prior), |r| (r.mean, r.cov));
        self.offset = offset;
        self.cov = Mn::zeros();
        self.cov.fixed_view_mut::<6, 6>(7, 7).copy_from(&offset_cov);
        self.cov[(0, 0)] = sa * sa;
        self.cov[(1, 1)] = sa * sa;
        self.cov.fixed_view_mut::<3, 3>(2, 2).copy_from(&pcov);
        self.cov[(5, 5)] = (k * sigma_w) * (k * sigma_w);
        self.cov[(6, 6)] = self.params.rate_prior_std * self.params.rate_prior_std;
        self.initialized = true;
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

    /// The current estimate; the point is the one on the axis closest to the reference point.
    #[must_use]
    pub fn estimate(&self) -> JointEstimate {
        let o = self.axis;
        let point = self.point + o * (self.reference - self.point).dot(&o);
        let proj = Matrix3::identity() - o * o.transpose();
        let pcov = proj * self.cov.fixed_view::<3, 3>(2, 2) * proj;
        JointEstimate {
            kind: JointKind::Revolute,
            axis: Some(o),
            axis_cov: Some((
                self.cov.fixed_view::<2, 2>(0, 0).into_owned(),
                tangent_basis(&o),
            )),
            point: Some(point),
            point_cov: Some(pcov),
            value: self.q,
            value_std: math::sqrt(self.cov[(5, 5)].max(0.0)),
            rate: self.rate,
            initialized: self.initialized,
        }
    }

    /// Twist of the predicted displacement per unit `q`: `[o; p × o]`.
    #[must_use]
    pub fn unit_twist(&self) -> Twist {
        let v: Vector6<f64> = Self::twist(&self.axis, &self.point, 1.0).to_vector();
        Twist::from_vector(&v)
    }
}
