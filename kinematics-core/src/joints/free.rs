//! The two joint models without an axis: rigid (no relative motion) and disconnected (free
//! relative motion).

use nalgebra::{Matrix6, Vector3, Vector6};

use super::{
    check_dt, cov_about, finite_or_origin, innovation, JointError, JointEstimate, JointKind,
    JointParams, RelativeMotion, RestOffset,
};

/// χ² quantile with 6 degrees of freedom at 99.9 %.
const CHI2_6DOF_999: f64 = 22.458;
use crate::ekf::joseph_correction_leading;
use crate::rigid_body::{predict_constant_velocity, BodyState, Matrix12};
use crate::se3::{Se3, Twist};

/// Rigid connection: a constant relative displacement, a priori the identity within
/// [`JointParams::rigid_prior_std`], allowed to creep by [`JointParams::rigid_walk_psd`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFilter {
    params: JointParams,
    offset: Se3,
    cov: Matrix6<f64>,
    walk: Matrix6<f64>,
    last_nis: f64,
}

impl RigidFilter {
    /// A rigid connection at the identity; its offset creeps (if at all) about `reference`.
    #[must_use]
    pub fn new(params: JointParams, reference: Vector3<f64>) -> Self {
        let [sa, sl] = params.rigid_prior_std;
        let cov = Matrix6::from_diagonal(&Vector6::new(
            sa * sa,
            sa * sa,
            sa * sa,
            sl * sl,
            sl * sl,
            sl * sl,
        ));
        let [wa, wl] = params.rigid_walk_psd;
        let reference = finite_or_origin(reference);
        Self {
            params,
            offset: Se3::IDENTITY,
            cov,
            walk: cov_about(&reference, wa, wl),
            last_nis: 0.0,
        }
    }

    /// Adds the reference offset's prior to the rigid offset's (before any step).
    pub(crate) fn set_offset_prior(&mut self, cov: &Matrix6<f64>) {
        let [sa, sl] = self.params.rigid_prior_std;
        let prior = Matrix6::from_diagonal(&Vector6::new(
            sa * sa,
            sa * sa,
            sa * sa,
            sl * sl,
            sl * sl,
            sl * sl,
        ));
        self.cov = prior + cov;
    }

    fn predicted_cov(&self, dt: f64) -> Matrix6<f64> {
        self.cov + self.walk * dt
    }

    // Not inlined into `JointPair::step`: each filter's temporaries then live in its own frame,
    // one at a time, instead of all four in the caller's (the stack of one update on a
    // microcontroller, examples/firmware).
    #[inline(never)]
    pub(crate) fn step(&mut self, dt_secs: f64, m: &RelativeMotion) -> Result<f64, JointError> {
        check_dt(dt_secs)?;
        let cov = self.predicted_cov(dt_secs);
        let y = innovation(m, &self.offset);
        let c = joseph_correction_leading(&cov, &y, &m.cov)?;
        self.offset = Se3::exp(&Twist::from_vector(&c.dx)) * self.offset;
        self.cov = c.cov;
        self.last_nis = c.report.nis;
        Ok(c.report.log_likelihood)
    }

    /// The offset as a twist with its covariance, while the last measurement agreed with "no
    /// motion" (NIS below the 99.9 % χ²₆ quantile); `None` once the pair moves.
    pub(crate) fn rest_offset(&self) -> Option<RestOffset> {
        (self.last_nis <= CHI2_6DOF_999).then(|| RestOffset {
            mean: self.offset.log().to_vector(),
            cov: self.cov,
        })
    }

    pub(crate) fn predict_motion(&self, dt_secs: f64) -> Result<RelativeMotion, JointError> {
        check_dt(dt_secs)?;
        Ok(RelativeMotion {
            pose: self.offset,
            cov: self.predicted_cov(dt_secs),
        })
    }

    /// The current estimate (no axis; value 0).
    #[must_use]
    pub fn estimate(&self) -> JointEstimate {
        JointEstimate {
            kind: JointKind::Rigid,
            axis: None,
            axis_cov: None,
            point: None,
            point_cov: None,
            value: 0.0,
            value_std: 0.0,
            rate: 0.0,
            initialized: true,
        }
    }

    /// The estimated constant relative displacement.
    #[must_use]
    pub fn offset(&self) -> &Se3 {
        &self.offset
    }
}

/// Disconnected bodies: free 6-DoF relative motion with constant velocity and white acceleration
/// of density [`JointParams::free_accel_psd`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisconnectedFilter {
    params: JointParams,
    state: BodyState,
    reference: Vector3<f64>,
}

impl DisconnectedFilter {
    /// Free motion starting at the identity, at rest within [`JointParams::rate_prior_std`], with
    /// accelerations about `reference` (the child's centroid).
    #[must_use]
    pub fn new(params: JointParams, reference: Vector3<f64>) -> Self {
        let s = params.rate_prior_std;
        let reference = finite_or_origin(reference);
        Self {
            params,
            state: BodyState::at_rest(&reference, [s, s]),
            reference,
        }
    }

    fn pivot(&self) -> Vector3<f64> {
        self.state.pose.transform_point(&self.reference)
    }

    /// The free relative pose starts at the reference offset's prior (before any step).
    pub(crate) fn set_offset_prior(&mut self, cov: &Matrix6<f64>) {
        self.state.cov.fixed_view_mut::<6, 6>(0, 0).copy_from(cov);
    }

    // Not inlined into `JointPair::step`: each filter's temporaries then live in its own frame,
    // one at a time, instead of all four in the caller's (the stack of one update on a
    // microcontroller, examples/firmware).
    #[inline(never)]
    pub(crate) fn step(&mut self, dt_secs: f64, m: &RelativeMotion) -> Result<f64, JointError> {
        check_dt(dt_secs)?;
        let pred = predict_constant_velocity(
            &self.state,
            self.params.free_accel_psd,
            &self.pivot(),
            dt_secs,
        );
        let y = innovation(m, &pred.pose);
        // The pose is measured directly: H = [I 0].
        let c = joseph_correction_leading(&pred.cov, &y, &m.cov)?;
        let dpose: Vector6<f64> = c.dx.fixed_rows::<6>(0).into_owned();
        let dvel: Vector6<f64> = c.dx.fixed_rows::<6>(6).into_owned();
        let cov: Matrix12 = c.cov;
        self.state = BodyState {
            pose: Se3::exp(&Twist::from_vector(&dpose)) * pred.pose,
            velocity: Twist::from_vector(&(pred.velocity.to_vector() + dvel)),
            cov,
        };
        Ok(c.report.log_likelihood)
    }

    pub(crate) fn predict_motion(&self, dt_secs: f64) -> Result<RelativeMotion, JointError> {
        check_dt(dt_secs)?;
        let pred = predict_constant_velocity(
            &self.state,
            self.params.free_accel_psd,
            &self.pivot(),
            dt_secs,
        );
        Ok(RelativeMotion {
            pose: pred.pose,
            cov: pred.pose_cov(),
        })
    }

    /// The current estimate (no axis; value = rotation angle of the relative displacement).
    #[must_use]
    pub fn estimate(&self) -> JointEstimate {
        JointEstimate {
            kind: JointKind::Disconnected,
            axis: None,
            axis_cov: None,
            point: None,
            point_cov: None,
            value: self.state.pose.magnitude().0,
            value_std: 0.0,
            rate: self.state.velocity.angular.norm(),
            initialized: true,
        }
    }

    /// The filtered relative pose and velocity.
    #[must_use]
    pub fn state(&self) -> &BodyState {
        &self.state
    }
}
