//! Shapes that draw an estimate's uncertainty: the cone of a joint axis's direction and the
//! ellipsoid of a revolute axis point (display only; the estimates come from the cores).

use nalgebra::{Matrix2, Matrix3, Rotation3, SymmetricEigen, UnitQuaternion, Vector2, Vector3};

/// The 95 % radius of a 2-D Gaussian in standard deviations, `sqrt(χ²₂(0.95))`: the axis
/// direction and the axis point each have two degrees of freedom.
pub const K95_2D: f64 = 2.447_746_830_680_816;
/// Points on the rim of an axis cone.
pub const CONE_RIM_POINTS: usize = 32;
/// Generator lines from the apex to the rim of an axis cone.
const CONE_GENERATORS: usize = 4;
/// The widest drawn cone (rad): a direction uncertain by more than a quarter turn is drawn as a
/// flat disc.
const MAX_CONE_HALF_ANGLE_RAD: f64 = core::f64::consts::FRAC_PI_2;
/// The smallest half size of a drawn ellipsoid (m), so that the flat one of a point known only
/// in a plane (and a nearly certain one) stays visible.
const MIN_HALF_SIZE_M: f64 = 0.0005;

/// An ellipsoid: half sizes along its own axes, and the rotation from its axes to the camera
/// frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    /// Half sizes (m) along the rotated x, y, z axes.
    pub half_sizes: [f64; 3],
    /// Camera frame from ellipsoid axes.
    pub rotation: UnitQuaternion<f64>,
}

/// The 95 % cone of an axis direction as line strips: the rim (closed) at `length_m` from `apex`,
/// then a few lines from the apex to the rim. `cov` is the 2×2 covariance of the direction in
/// the tangent plane spanned by `basis` (rad², as `JointEstimate::axis_cov`); a rim point is the
/// axis turned by `K95_2D · L u` (with `L Lᵀ = cov`, `u` on the unit circle) towards the basis.
/// `None` when a number is not finite or the axis is zero.
#[must_use]
pub fn axis_cone(
    apex: [f64; 3],
    axis: [f64; 3],
    length_m: f64,
    cov: &Matrix2<f64>,
    basis: &[Vector3<f64>; 2],
) -> Option<Vec<Vec<[f64; 3]>>> {
    let axis = Vector3::from(axis).try_normalize(f64::EPSILON)?;
    if !(cov.iter().all(|x| x.is_finite())
        && basis.iter().all(|b| b.iter().all(|x| x.is_finite()))
        && length_m.is_finite())
    {
        return None;
    }
    let eig = SymmetricEigen::new(*cov);
    let sqrt_cov =
        eig.eigenvectors * Matrix2::from_diagonal(&eig.eigenvalues.map(|l| l.max(0.0).sqrt()));
    let apex = Vector3::from(apex);
    let rim: Vec<[f64; 3]> = (0..=CONE_RIM_POINTS)
        .map(|i| {
            let theta = core::f64::consts::TAU * i as f64 / CONE_RIM_POINTS as f64;
            let delta = sqrt_cov * Vector2::new(theta.cos(), theta.sin()) * K95_2D;
            let tangent = basis[0] * delta.x + basis[1] * delta.y;
            let angle = delta.norm().min(MAX_CONE_HALF_ANGLE_RAD);
            let dir = match tangent.try_normalize(f64::EPSILON) {
                Some(t) => axis * angle.cos() + t * angle.sin(),
                None => axis,
            };
            let p = apex + dir * length_m;
            [p.x, p.y, p.z]
        })
        .collect();
    let mut strips = Vec::with_capacity(1 + CONE_GENERATORS);
    for g in 0..CONE_GENERATORS {
        strips.push(vec![
            [apex.x, apex.y, apex.z],
            rim[g * CONE_RIM_POINTS / CONE_GENERATORS],
        ]);
    }
    strips.insert(0, rim);
    Some(strips)
}

/// The 95 % ellipsoid of a point with covariance `cov` (m², as `JointEstimate::point_cov`, which
/// is flat along the axis): half sizes `K95_2D · sqrt(eigenvalue)`, at least
/// 0.5 mm. `None` when a number is not finite.
#[must_use]
pub fn point_ellipsoid(cov: &Matrix3<f64>) -> Option<Ellipsoid> {
    if !cov.iter().all(|x| x.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::new(*cov);
    let mut axes = eig.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    let half = |l: f64| (K95_2D * l.max(0.0).sqrt()).max(MIN_HALF_SIZE_M);
    Some(Ellipsoid {
        half_sizes: [
            half(eig.eigenvalues[0]),
            half(eig.eigenvalues[1]),
            half(eig.eigenvalues[2]),
        ],
        rotation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-9;

    fn angle(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
        let (a, b) = (a.try_normalize(0.0).unwrap(), b.try_normalize(0.0).unwrap());
        a.dot(&b).clamp(-1.0, 1.0).acos()
    }

    #[test]
    fn cone_rim_is_k95_sigma_from_the_axis_along_each_basis_vector() {
        let (s0, s1) = (0.02_f64, 0.05_f64);
        let cov = Matrix2::new(s0 * s0, 0.0, 0.0, s1 * s1);
        let basis = [Vector3::x(), Vector3::y()];
        let apex = [0.1, -0.2, 1.0];
        let strips = axis_cone(apex, [0.0, 0.0, 2.0], 0.3, &cov, &basis).unwrap();
        assert_eq!(strips.len(), 1 + CONE_GENERATORS);
        let rim = &strips[0];
        assert_eq!(rim.len(), CONE_RIM_POINTS + 1);
        assert_eq!(rim.first(), rim.last(), "the rim is closed");
        let apex = Vector3::from(apex);
        for p in rim {
            assert!(((Vector3::from(*p) - apex).norm() - 0.3).abs() < TOL);
        }
        // θ = 0 turns towards basis[0] by K σ0, θ = 90° towards basis[1] by K σ1 (the
        // eigenvectors may be either sign: compare unsigned).
        let d0 = Vector3::from(rim[0]) - apex;
        let d1 = Vector3::from(rim[CONE_RIM_POINTS / 4]) - apex;
        let (a0, a1) = (angle(d0, Vector3::z()), angle(d1, Vector3::z()));
        let (lo, hi) = (K95_2D * s0, K95_2D * s1);
        assert!(
            ((a0 - lo).abs() < TOL && (a1 - hi).abs() < TOL)
                || ((a0 - hi).abs() < TOL && (a1 - lo).abs() < TOL),
            "{a0} {a1}"
        );
        assert!(d0.x.abs() < TOL || d0.y.abs() < TOL);
        // Generators run from the apex to rim points.
        for g in &strips[1..] {
            assert_eq!(Vector3::from(g[0]), apex);
            assert!(rim.contains(&g[1]));
        }
    }

    #[test]
    fn cone_is_capped_at_a_quarter_turn_and_rejects_bad_input() {
        let cov = Matrix2::identity() * 100.0;
        let basis = [Vector3::y(), Vector3::z()];
        let strips = axis_cone([0.0; 3], [1.0, 0.0, 0.0], 1.0, &cov, &basis).unwrap();
        for p in &strips[0] {
            assert!(p[0].abs() < TOL, "flat disc: {p:?}");
        }
        assert!(axis_cone([0.0; 3], [0.0; 3], 1.0, &cov, &basis).is_none());
        let nan = Matrix2::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(axis_cone([0.0; 3], [1.0, 0.0, 0.0], 1.0, &nan, &basis).is_none());
    }

    #[test]
    fn ellipsoid_axes_are_the_covariance_eigenvectors() {
        // σ = 3 mm along (1, 1, 0)/√2, 1 mm along (1, -1, 0)/√2, flat along z (the axis).
        let u = Vector3::new(1.0, 1.0, 0.0).try_normalize(0.0).unwrap();
        let v = Vector3::new(1.0, -1.0, 0.0).try_normalize(0.0).unwrap();
        let cov = u * u.transpose() * 9e-6 + v * v.transpose() * 1e-6;
        let e = point_ellipsoid(&cov).unwrap();
        let r = e.rotation.to_rotation_matrix();
        let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
        let mut found = [false; 3];
        for (i, h) in e.half_sizes.iter().enumerate() {
            let dir = r * axes[i];
            if (h - K95_2D * 3e-3).abs() < 1e-9 {
                assert!(dir.cross(&u).norm() < 1e-6);
                found[0] = true;
            } else if (h - K95_2D * 1e-3).abs() < 1e-9 {
                assert!(dir.cross(&v).norm() < 1e-6);
                found[1] = true;
            } else {
                assert!((h - MIN_HALF_SIZE_M).abs() < 1e-12);
                assert!(dir.cross(&Vector3::z()).norm() < 1e-6);
                found[2] = true;
            }
        }
        assert_eq!(found, [true; 3]);
        assert!(point_ellipsoid(&Matrix3::from_element(f64::INFINITY)).is_none());
    }
}
