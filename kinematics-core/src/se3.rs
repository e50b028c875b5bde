//! SE(3) and SO(3): rigid transforms, twists, exponential and logarithm maps, adjoints and Jacobians.
//!
//! # Conventions
//!
//! * Scalars are `f64`; angles in radians, lengths in metres.
//! * A transform is named by its frames: `cam_from_body` maps body coordinates to camera
//!   coordinates, `p_cam = cam_from_body * p_body`; composition reads right to left,
//!   `a_from_c = a_from_b * b_from_c`.
//! * A twist has named parts, [`Twist { angular, linear }`](Twist). Wherever a twist becomes a
//!   6-vector (Jacobians, covariances, EKF states) the order is **angular first**:
//!
//!   ```text
//!   ξ = [ω; v] = [ωx, ωy, ωz, vx, vy, vz]ᵀ
//!                 ⎡ ω^  v ⎤          ⎡  0  −ωz  ωy ⎤
//!   hat(ξ) =      ⎣ 0   0 ⎦,   ω^ =  ⎢  ωz  0  −ωx ⎥
//!                                    ⎣ −ωy  ωx  0  ⎦
//!   exp(ξ) = (R, t),  R = exp(ω^),  t = J_l(ω) v
//!   Ad(R, t) = ⎡ R    0 ⎤     so that  T exp(ξ) T⁻¹ = exp(Ad(T) ξ)
//!              ⎣ t^R  R ⎦
//!   ```
//!   (kornia and Barfoot order the other way; the `tests` module pins this order.)
//! * Perturbations: *left* means `exp(δ) · T`, *right* means `T · exp(δ)`. The left Jacobian
//!   satisfies `exp(ξ + δ) ≈ exp(J_l(ξ) δ) · exp(ξ)` and the right one
//!   `exp(ξ + δ) ≈ exp(ξ) · exp(J_r(ξ) δ)`, with `J_r(ξ) = J_l(−ξ)`.
//! * `log` returns rotation angles in `[0, π]`; at exactly π the axis sign is chosen
//!   deterministically (the larger diagonal of `R + I`). Near 0 every formula switches to a Taylor
//!   series, so nothing divides by a tiny angle.
//!
//! Everything here is heap-free and `no_std`.

use core::ops::Mul;

use nalgebra::{Matrix3, Matrix4, Matrix6, Rotation3, Vector3, Vector6};

use crate::math;

/// Below this rotation angle (rad) the SO(3) closed forms switch to Taylor series (to θ⁴, whose
/// truncation error there is ~1e-23; the closed forms would lose ~ε/θ² to cancellation).
const SMALL_ANGLE: f64 = 1e-3;
/// The same switch for the coefficients of the SE(3) Jacobian block `Q`, whose closed forms
/// divide by up to θ⁵ and lose ~ε/θ⁴: series to θ⁴ below 0.05 rad err by < 1e-14.
const SMALL_ANGLE_Q: f64 = 0.05;
/// Within this distance of π (rad) the SO(3) log uses the symmetric part of `R` for the axis.
const NEAR_PI: f64 = 1e-3;

/// A 6-D rigid-body velocity or displacement in exponential coordinates: `[ω; v]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Angular part ω (rad, or rad/s for a velocity).
    pub angular: Vector3<f64>,
    /// Linear part v (m, or m/s for a velocity).
    pub linear: Vector3<f64>,
}

impl Twist {
    /// The zero twist.
    pub const ZERO: Self = Self {
        angular: Vector3::new(0.0, 0.0, 0.0),
        linear: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a twist from its angular and linear parts.
    #[inline]
    #[must_use]
    pub fn new(angular: Vector3<f64>, linear: Vector3<f64>) -> Self {
        Self { angular, linear }
    }

    /// The 6-vector `[ω; v]`.
    #[inline]
    #[must_use]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.angular.x,
            self.angular.y,
            self.angular.z,
            self.linear.x,
            self.linear.y,
            self.linear.z,
        )
    }

    /// The twist of the 6-vector `[ω; v]`.
    #[inline]
    #[must_use]
    pub fn from_vector(x: &Vector6<f64>) -> Self {
        Self {
            angular: Vector3::new(x[0], x[1], x[2]),
            linear: Vector3::new(x[3], x[4], x[5]),
        }
    }

    /// The twist scaled by `s` (e.g. a velocity times `dt_secs`).
    #[inline]
    #[must_use]
    pub fn scaled(&self, s: f64) -> Self {
        Self {
            angular: self.angular * s,
            linear: self.linear * s,
        }
    }

    /// `true` when all six components are finite.
    #[inline]
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.angular
            .iter()
            .chain(self.linear.iter())
            .all(|x| x.is_finite())
    }

    /// The 4×4 matrix `hat(ξ)`.
    #[inline]
    #[must_use]
    pub fn hat(&self) -> Matrix4<f64> {
        let w = hat(&self.angular);
        let v = self.linear;
        Matrix4::new(
            w[(0, 0)],
            w[(0, 1)],
            w[(0, 2)],
            v.x,
            w[(1, 0)],
            w[(1, 1)],
            w[(1, 2)],
            v.y,
            w[(2, 0)],
            w[(2, 1)],
            w[(2, 2)],
            v.z,
            0.0,
            0.0,
            0.0,
            0.0,
        )
    }

    /// The twist of a 4×4 `hat(ξ)` matrix (the skew part of its rotation block is used).
    #[inline]
    #[must_use]
    pub fn vee(m: &Matrix4<f64>) -> Self {
        let w = m.fixed_view::<3, 3>(0, 0).into_owned();
        Self {
            angular: vee(&w),
            linear: Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        }
    }

    /// The 6×6 matrix `ad(ξ)` of the Lie bracket, `ad(a) b = [a, b]`:
    /// `⎡ω^ 0; v^ ω^⎤` in the `[ω; v]` order.
    #[inline]
    #[must_use]
    pub fn ad(&self) -> Matrix6<f64> {
        let w = hat(&self.angular);
        let v = hat(&self.linear);
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&v);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
        m
    }
}

/// The skew-symmetric matrix `ω^` with `ω^ x = ω × x`.
#[inline]
#[must_use]
pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The vector of the skew-symmetric part of `m`, inverse of [`hat`] on skew matrices.
#[inline]
#[must_use]
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Coefficients `a = sin θ / θ`, `b = (1 − cos θ)/θ²`, `c = (θ − sin θ)/θ³` of θ = |ω|.
#[inline]
fn so3_coefficients(theta_sq: f64) -> (f64, f64, f64) {
    let theta = math::sqrt(theta_sq);
    if theta < SMALL_ANGLE {
        let t2 = theta_sq;
        (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        let (s, c) = (math::sin(theta), math::cos(theta));
        (
            s / theta,
            (1.0 - c) / theta_sq,
            (theta - s) / (theta_sq * theta),
        )
    }
}

/// SO(3) exponential: the rotation by `|ω|` radians about `ω / |ω|` (Rodrigues).
#[inline]
#[must_use]
pub fn so3_exp(w: &Vector3<f64>) -> Rotation3<f64> {
    let (a, b, _) = so3_coefficients(w.norm_squared());
    let k = hat(w);
    Rotation3::from_matrix_unchecked(Matrix3::identity() + k * a + k * k * b)
}

/// SO(3) logarithm: the rotation vector `ω` with `|ω| ∈ [0, π]` and `so3_exp(ω) = r`.
///
/// Accurate near 0 (series) and near π (axis from the symmetric part of `R`).
#[must_use]
pub fn so3_log(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let cos_theta = 0.5 * (m.trace() - 1.0);
    let skew = vee(m); // = sin θ · axis
    let sin_theta = skew.norm();
    let theta = math::atan2(sin_theta, cos_theta);
    if theta < SMALL_ANGLE {
        // θ / sin θ ≈ 1 + θ²/6
        return skew * (1.0 + theta * theta / 6.0);
    }
    if core::f64::consts::PI - theta > NEAR_PI {
        return skew * (theta / sin_theta);
    }
    // Near π: R + Rᵀ = 2 cos θ I + 2 (1 − cos θ) a aᵀ, so a aᵀ = (sym(R) − cos θ I)/(1 − cos θ).
    let one_minus_cos = 1.0 - cos_theta;
    let sym = (m + m.transpose()) * 0.5;
    let mut best = 0;
    for i in 1..3 {
        if sym[(i, i)] > sym[(best, best)] {
            best = i;
        }
    }
    let aa = (sym - Matrix3::identity() * cos_theta) / one_minus_cos;
    let a_best = math::sqrt(aa[(best, best)].max(0.0));
    let mut axis = Vector3::zeros();
    if a_best > 0.0 {
        for i in 0..3 {
            axis[i] = if i == best {
                a_best
            } else {
                aa[(best, i)] / a_best
            };
        }
    }
    // The skew part gives sin θ · a: use it for the sign where it is informative.
    if axis.dot(&skew) < 0.0 {
        axis = -axis;
    }
    let n = axis.norm();
    if n > 0.0 {
        axis /= n;
    }
    axis * theta
}

/// Left Jacobian of SO(3): `so3_exp(ω + δ) ≈ so3_exp(J_l(ω) δ) · so3_exp(ω)`.
#[inline]
#[must_use]
pub fn so3_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let (_, b, c) = so3_coefficients(w.norm_squared());
    let k = hat(w);
    Matrix3::identity() + k * b + k * k * c
}

/// Inverse of [`so3_left_jacobian`]; finite for `|ω| < 2π`.
#[inline]
#[must_use]
pub fn so3_left_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta_sq = w.norm_squared();
    let theta = math::sqrt(theta_sq);
    let d = if theta < SMALL_ANGLE {
        1.0 / 12.0 + theta_sq / 720.0 + theta_sq * theta_sq / 30240.0
    } else {
        // (1 + cos θ) / sin θ = cot(θ/2): the half-angle form keeps its precision near π, where
        // 1 + cos θ cancels.
        let half = 0.5 * theta;
        1.0 / theta_sq - math::cos(half) / (2.0 * theta * math::sin(half))
    };
    let k = hat(w);
    Matrix3::identity() - k * 0.5 + k * k * d
}

/// Right Jacobian of SO(3), `J_r(ω) = J_l(−ω)`.
#[inline]
#[must_use]
pub fn so3_right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian(&-w)
}

/// Inverse of [`so3_right_jacobian`].
#[inline]
#[must_use]
pub fn so3_right_jacobian_inverse(w: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian_inverse(&-w)
}

/// The coupling block `Q(ω, v)` of the SE(3) left Jacobian (Barfoot, *State Estimation for
/// Robotics*, eq. 7.86, with ρ = v and φ = ω).
fn se3_q(xi: &Twist) -> Matrix3<f64> {
    let p = hat(&xi.angular);
    let r = hat(&xi.linear);
    let t2 = xi.angular.norm_squared();
    let theta = math::sqrt(t2);
    let (c1, c2, c3) = if theta < SMALL_ANGLE_Q {
        let t4 = t2 * t2;
        (
            1.0 / 6.0 - t2 / 120.0 + t4 / 5040.0,
            1.0 / 24.0 - t2 / 720.0 + t4 / 40320.0,
            1.0 / 120.0 - t2 / 2520.0 + t4 / 120_960.0,
        )
    } else {
        let (s, c) = (math::sin(theta), math::cos(theta));
        let t3 = t2 * theta;
        let t4 = t2 * t2;
        let t5 = t4 * theta;
        let k = (1.0 - 0.5 * t2 - c) / t4;
        (
            (theta - s) / t3,
            -k,
            -0.5 * (k - 3.0 * (theta - s - t3 / 6.0) / t5),
        )
    };
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    r * 0.5 + (pr + rp + prp) * c1 + (p * pr + rp * p - prp * 3.0) * c2 + (prp * p + p * prp) * c3
}

/// Left Jacobian of SE(3): `exp(ξ + δ) ≈ exp(J_l(ξ) δ) · exp(ξ)`, `[ω; v]` order:
/// `⎡J_l(ω) 0; Q(ω, v) J_l(ω)⎤`.
#[must_use]
pub fn se3_left_jacobian(xi: &Twist) -> Matrix6<f64> {
    let j = so3_left_jacobian(&xi.angular);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&j);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&se3_q(xi));
    m
}

/// Inverse of [`se3_left_jacobian`]: `⎡J⁻¹ 0; −J⁻¹ Q J⁻¹  J⁻¹⎤`; finite for `|ω| < 2π`.
#[must_use]
pub fn se3_left_jacobian_inverse(xi: &Twist) -> Matrix6<f64> {
    let ji = so3_left_jacobian_inverse(&xi.angular);
    let q = se3_q(xi);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&ji);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&ji);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-(ji * q * ji)));
    m
}

/// Right Jacobian of SE(3), `J_r(ξ) = J_l(−ξ)`.
#[must_use]
pub fn se3_right_jacobian(xi: &Twist) -> Matrix6<f64> {
    se3_left_jacobian(&xi.scaled(-1.0))
}

/// Inverse of [`se3_right_jacobian`].
#[must_use]
pub fn se3_right_jacobian_inverse(xi: &Twist) -> Matrix6<f64> {
    se3_left_jacobian_inverse(&xi.scaled(-1.0))
}

/// A rigid transform `(R, t)`: `p ↦ R p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    /// Rotation part.
    pub rotation: Rotation3<f64>,
    /// Translation part (m).
    pub translation: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Se3 {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        rotation: Rotation3::from_matrix_unchecked(Matrix3::new(
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
        )),
        translation: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a transform from a rotation and a translation.
    #[inline]
    #[must_use]
    pub fn new(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation.
    #[inline]
    #[must_use]
    pub fn from_translation(t: Vector3<f64>) -> Self {
        Self::new(Rotation3::identity(), t)
    }

    /// A transform from a 3×3 matrix that should be a rotation, re-orthonormalised; `None` when it
    /// is not within `tol` (Frobenius norm of `MᵀM − I`) of a rotation or is a reflection, or when
    /// anything is non-finite.
    #[must_use]
    pub fn try_from_parts_eps(m: &Matrix3<f64>, t: Vector3<f64>, tol: f64) -> Option<Self> {
        if !m.iter().chain(t.iter()).all(|x| x.is_finite()) {
            return None;
        }
        if (m.transpose() * m - Matrix3::identity()).norm() > tol || m.determinant() <= 0.0 {
            return None;
        }
        let r = Rotation3::from_matrix_eps(m, 1e-12, 50, Rotation3::identity());
        Some(Self::new(r, t))
    }

    /// A transform from a row-major 4×4 homogeneous matrix (as in `groundtruth.json`); `None` when
    /// the last row is not `[0 0 0 1]` or the rotation block is not a rotation within `tol`.
    #[must_use]
    pub fn try_from_row_major_eps(m: &[f64; 16], tol: f64) -> Option<Self> {
        let last_ok = m[12].abs() <= tol
            && m[13].abs() <= tol
            && m[14].abs() <= tol
            && (m[15] - 1.0).abs() <= tol;
        if !last_ok {
            return None;
        }
        let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        Self::try_from_parts_eps(&r, Vector3::new(m[3], m[7], m[11]), tol)
    }

    /// The row-major 4×4 homogeneous matrix.
    #[must_use]
    pub fn to_row_major(&self) -> [f64; 16] {
        let r = self.rotation.matrix();
        let t = self.translation;
        [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            t.x,
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            t.y,
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
            t.z,
            0.0,
            0.0,
            0.0,
            1.0,
        ]
    }

    /// The 4×4 homogeneous matrix.
    #[must_use]
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// The inverse transform `(Rᵀ, −Rᵀ t)`.
    #[inline]
    #[must_use]
    pub fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Self::new(r, -(r * self.translation))
    }

    /// Applies the transform to a point: `R p + t`.
    #[inline]
    #[must_use]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Applies the rotation only (for directions).
    #[inline]
    #[must_use]
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// SE(3) exponential of a twist.
    #[must_use]
    pub fn exp(xi: &Twist) -> Self {
        Self::new(
            so3_exp(&xi.angular),
            so3_left_jacobian(&xi.angular) * xi.linear,
        )
    }

    /// SE(3) logarithm, the inverse of [`Se3::exp`] with rotation angle in `[0, π]`.
    #[must_use]
    pub fn log(&self) -> Twist {
        let w = so3_log(&self.rotation);
        Twist::new(w, so3_left_jacobian_inverse(&w) * self.translation)
    }

    /// The adjoint `Ad(T) = ⎡R 0; t^R R⎤`, with `T exp(ξ) T⁻¹ = exp(Ad(T) ξ)`.
    #[must_use]
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = *self.rotation.matrix();
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(hat(&self.translation) * r));
        m
    }

    /// Applies the adjoint to a twist without forming the 6×6 matrix.
    #[inline]
    #[must_use]
    pub fn adjoint_twist(&self, xi: &Twist) -> Twist {
        let w = self.rotation * xi.angular;
        Twist::new(w, self.translation.cross(&w) + self.rotation * xi.linear)
    }

    /// Geodesic interpolation: `self` at `s = 0`, `other` at `s = 1`, `self · exp(s log(self⁻¹ other))`.
    #[must_use]
    pub fn interpolate(&self, other: &Self, s: f64) -> Self {
        let d = (self.inverse() * *other).log();
        *self * Self::exp(&d.scaled(s))
    }

    /// Rotation angle (rad, in `[0, π]`) and translation length (m): the size of a displacement.
    #[must_use]
    pub fn magnitude(&self) -> (f64, f64) {
        (so3_log(&self.rotation).norm(), self.translation.norm())
    }

    /// `true` when every entry is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        self.rotation
            .matrix()
            .iter()
            .chain(self.translation.iter())
            .all(|x| x.is_finite())
    }
}

impl Mul for Se3 {
    type Output = Se3;

    #[inline]
    fn mul(self, rhs: Se3) -> Se3 {
        Se3::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation + self.translation,
        )
    }
}

impl Mul<Vector3<f64>> for Se3 {
    type Output = Vector3<f64>;

    #[inline]
    fn mul(self, rhs: Vector3<f64>) -> Vector3<f64> {
        self.transform_point(&rhs)
    }
}

/// Jacobian of `exp(δ) · T · p` with respect to the left perturbation δ at δ = 0, where `q = T p`:
/// `⎡−q^  I⎤` (3×6, `[ω; v]` order).
#[inline]
#[must_use]
pub fn point_left_jacobian(q: &Vector3<f64>) -> nalgebra::SMatrix<f64, 3, 6> {
    let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-hat(q)));
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;
    use proptest::prelude::*;

    const ROUND_TRIP_TOL: f64 = 1e-9;
    const JAC_TOL: f64 = 1e-6;
    const FD_STEP: f64 = 1e-6;

    fn twist(a: [f64; 3], v: [f64; 3]) -> Twist {
        Twist::new(Vector3::from(a), Vector3::from(v))
    }

    /// Rotation vectors with angles from tiny to just below π, plus exact small/near-π cases.
    fn rotvec() -> impl Strategy<Value = Vector3<f64>> {
        let dir = (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
            .prop_filter("non-zero direction", |(x, y, z)| {
                x * x + y * y + z * z > 1e-4
            })
            .prop_map(|(x, y, z)| {
                let d = Vector3::new(x, y, z);
                d / d.norm()
            });
        let angle = prop_oneof![
            0.0..1e-7f64,
            1e-7..1e-3f64,
            1e-3..3.0f64,
            (PI - 1e-3)..(PI - 1e-9),
        ];
        (dir, angle).prop_map(|(d, a)| d * a)
    }

    fn twist_strategy() -> impl Strategy<Value = Twist> {
        (rotvec(), -2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64)
            .prop_map(|(w, x, y, z)| Twist::new(w, Vector3::new(x, y, z)))
    }

    fn pose_strategy() -> impl Strategy<Value = Se3> {
        twist_strategy().prop_map(|t| Se3::exp(&t))
    }

    fn pose_distance(a: &Se3, b: &Se3) -> f64 {
        (a.to_matrix() - b.to_matrix()).norm()
    }

    /// Numeric Jacobian of `f` at 0 by central differences.
    fn numeric_jacobian6(f: impl Fn(&Vector6<f64>) -> Vector6<f64>) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for k in 0..6 {
            let mut d = Vector6::zeros();
            d[k] = FD_STEP;
            let col = (f(&d) - f(&-d)) / (2.0 * FD_STEP);
            j.set_column(k, &col);
        }
        j
    }

    #[test]
    fn twist_vector_order_is_angular_first() {
        let t = twist([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        let v = t.to_vector();
        assert_eq!(v.as_slice(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(Twist::from_vector(&v), t);
        // A pure linear twist is a pure translation.
        let p = Se3::exp(&twist([0.0; 3], [4.0, 5.0, 6.0]));
        assert!((p.translation - Vector3::new(4.0, 5.0, 6.0)).norm() < 1e-15);
    }

    #[test]
    fn hat_vee_are_inverse() {
        let w = Vector3::new(0.3, -1.2, 2.0);
        assert_eq!(vee(&hat(&w)), w);
        assert!(
            (hat(&w) * Vector3::new(1.0, 2.0, 3.0) - w.cross(&Vector3::new(1.0, 2.0, 3.0))).norm()
                < 1e-15
        );
        let t = twist([0.1, 0.2, 0.3], [1.0, 2.0, 3.0]);
        assert_eq!(Twist::vee(&t.hat()), t);
    }

    #[test]
    fn log_at_exactly_pi_and_zero() {
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, 1.0, 0.0) / 2f64.sqrt(),
        ] {
            let r = so3_exp(&(axis * PI));
            let w = so3_log(&r);
            assert!((w.norm() - PI).abs() < 1e-9);
            assert!((so3_exp(&w).matrix() - r.matrix()).norm() < 1e-9);
        }
        assert_eq!(so3_log(&Rotation3::identity()), Vector3::zeros());
        assert_eq!(Se3::IDENTITY.log(), Twist::ZERO);
    }

    #[test]
    fn rotation_about_a_line_has_the_expected_twist() {
        // Rotating by q about axis a through point p: ω = q a, v = −ω × p.
        let a = Vector3::new(0.0, 0.0, 1.0);
        let p = Vector3::new(1.0, 0.0, 0.0);
        let q = 0.7;
        let w = a * q;
        let t = Se3::exp(&Twist::new(w, -w.cross(&p)));
        assert!(
            (t.transform_point(&p) - p).norm() < 1e-12,
            "points on the axis stay fixed"
        );
    }

    #[test]
    fn from_row_major_round_trip_and_rejects_non_rotations() {
        let t = Se3::exp(&twist([0.3, -0.2, 0.9], [0.1, 0.2, -0.3]));
        let back = Se3::try_from_row_major_eps(&t.to_row_major(), 1e-9).unwrap();
        assert!(pose_distance(&t, &back) < 1e-12);
        let mut bad = t.to_row_major();
        bad[0] = 2.0;
        assert!(Se3::try_from_row_major_eps(&bad, 1e-6).is_none());
        let mut nan = t.to_row_major();
        nan[5] = f64::NAN;
        assert!(Se3::try_from_row_major_eps(&nan, 1e-6).is_none());
        let mirror = [
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        assert!(Se3::try_from_row_major_eps(&mirror, 1e-6).is_none());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn so3_log_exp_round_trip(w in rotvec()) {
            let r = so3_exp(&w);
            let w2 = so3_log(&r);
            prop_assert!((w - w2).norm() < ROUND_TRIP_TOL, "{w:?} vs {w2:?}");
        }

        #[test]
        fn so3_exp_log_round_trip(w in rotvec()) {
            let r = so3_exp(&w);
            let r2 = so3_exp(&so3_log(&r));
            prop_assert!((r.matrix() - r2.matrix()).norm() < ROUND_TRIP_TOL);
        }

        #[test]
        fn se3_log_exp_round_trip(xi in twist_strategy()) {
            let back = Se3::exp(&xi).log();
            prop_assert!((xi.to_vector() - back.to_vector()).norm() < 1e-8, "{xi:?} vs {back:?}");
        }

        #[test]
        fn se3_exp_log_round_trip(t in pose_strategy()) {
            let t2 = Se3::exp(&t.log());
            prop_assert!(pose_distance(&t, &t2) < ROUND_TRIP_TOL);
        }

        #[test]
        fn inverse_and_composition(a in pose_strategy(), b in pose_strategy(), p in (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64)) {
            let p = Vector3::new(p.0, p.1, p.2);
            prop_assert!(pose_distance(&(a * a.inverse()), &Se3::IDENTITY) < 1e-12);
            prop_assert!(((a * b) * p - a * (b * p)).norm() < 1e-12);
            let m = a.to_matrix() * b.to_matrix();
            prop_assert!(((a * b).to_matrix() - m).norm() < 1e-12);
        }

        #[test]
        fn adjoint_identity(t in pose_strategy(), xi in twist_strategy()) {
            let lhs = t * Se3::exp(&xi) * t.inverse();
            let ad_xi = Twist::from_vector(&(t.adjoint() * xi.to_vector()));
            let rhs = Se3::exp(&ad_xi);
            prop_assert!(pose_distance(&lhs, &rhs) < 1e-9);
            prop_assert!((t.adjoint_twist(&xi).to_vector() - ad_xi.to_vector()).norm() < 1e-12);
            // Ad(T) hat(ξ) Ad(T)⁻¹ form: T hat(ξ) T⁻¹ = hat(Ad ξ)
            let m = t.to_matrix() * xi.hat() * t.inverse().to_matrix();
            prop_assert!((m - ad_xi.hat()).norm() < 1e-9);
        }

        #[test]
        fn so3_jacobians_match_central_differences(w in rotvec().prop_filter("below π", |w| w.norm() < PI - 1e-2)) {
            // J_l: log(exp(ω + δ) exp(ω)⁻¹) ≈ J_l δ
            let r0 = so3_exp(&w);
            let mut jl = Matrix3::zeros();
            let mut jr = Matrix3::zeros();
            for k in 0..3 {
                let mut d = Vector3::zeros();
                d[k] = FD_STEP;
                let f = |d: Vector3<f64>| so3_log(&(so3_exp(&(w + d)) * r0.inverse()));
                let g = |d: Vector3<f64>| so3_log(&(r0.inverse() * so3_exp(&(w + d))));
                jl.set_column(k, &((f(d) - f(-d)) / (2.0 * FD_STEP)));
                jr.set_column(k, &((g(d) - g(-d)) / (2.0 * FD_STEP)));
            }
            prop_assert!((jl - so3_left_jacobian(&w)).norm() < JAC_TOL, "{jl} vs {}", so3_left_jacobian(&w));
            prop_assert!((jr - so3_right_jacobian(&w)).norm() < JAC_TOL);
            prop_assert!((so3_left_jacobian(&w) * so3_left_jacobian_inverse(&w) - Matrix3::identity()).norm() < 1e-9);
            prop_assert!((so3_right_jacobian(&w) * so3_right_jacobian_inverse(&w) - Matrix3::identity()).norm() < 1e-9);
        }

        #[test]
        fn se3_jacobians_match_central_differences(xi in twist_strategy().prop_filter("below π", |x| x.angular.norm() < PI - 1e-2)) {
            let t0 = Se3::exp(&xi);
            let x0 = xi.to_vector();
            let jl_num = numeric_jacobian6(|d| (Se3::exp(&Twist::from_vector(&(x0 + d))) * t0.inverse()).log().to_vector());
            let jr_num = numeric_jacobian6(|d| (t0.inverse() * Se3::exp(&Twist::from_vector(&(x0 + d)))).log().to_vector());
            let jl = se3_left_jacobian(&xi);
            let jr = se3_right_jacobian(&xi);
            prop_assert!((jl_num - jl).norm() < JAC_TOL, "{jl_num} vs {jl}");
            prop_assert!((jr_num - jr).norm() < JAC_TOL);
            prop_assert!((jl * se3_left_jacobian_inverse(&xi) - Matrix6::identity()).norm() < 1e-9);
            prop_assert!((jr * se3_right_jacobian_inverse(&xi) - Matrix6::identity()).norm() < 1e-9);
            // log(exp(δ) T) ≈ log T + J_l⁻¹(log T) δ
            let jlog = numeric_jacobian6(|d| (Se3::exp(&Twist::from_vector(d)) * t0).log().to_vector());
            prop_assert!((jlog - se3_left_jacobian_inverse(&xi)).norm() < JAC_TOL);
        }

        #[test]
        fn point_jacobian_matches_central_differences(t in pose_strategy(), p in (-2.0..2.0f64, -2.0..2.0f64, 0.5..3.0f64)) {
            let p = Vector3::new(p.0, p.1, p.2);
            let q = t * p;
            let mut num = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            for k in 0..6 {
                let mut d = Vector6::zeros();
                d[k] = FD_STEP;
                let f = |d: Vector6<f64>| Se3::exp(&Twist::from_vector(&d)) * q;
                num.set_column(k, &((f(d) - f(-d)) / (2.0 * FD_STEP)));
            }
            prop_assert!((num - point_left_jacobian(&q)).norm() < JAC_TOL);
        }

        #[test]
        fn interpolation_hits_ends_and_is_geodesic(a in pose_strategy(), xi in twist_strategy().prop_filter("below π", |x| x.angular.norm() < 3.0)) {
            let b = a * Se3::exp(&xi);
            prop_assert!(pose_distance(&a.interpolate(&b, 0.0), &a) < 1e-9);
            prop_assert!(pose_distance(&a.interpolate(&b, 1.0), &b) < 1e-9);
            let mid = a.interpolate(&b, 0.5);
            let expected = a * Se3::exp(&xi.scaled(0.5));
            prop_assert!(pose_distance(&mid, &expected) < 1e-9);
        }
    }
}
