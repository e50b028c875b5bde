//! Rigid transforms between point sets: the closed-form least-squares fit (Horn's quaternion
//! method) and RANSAC around it for sets with outliers.
//!
//! Paper 004 gives features that no body explains to RANSAC: a rigid transform that enough of
//! them agree on is a new body. Both functions are heap-free; RANSAC's inlier mask is the
//! caller's buffer and its random numbers come from a seeded generator, so the same input gives
//! the same output on every platform.

use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3};

use crate::ekf::symmetric_eigen;
use crate::math::{self, SplitMix64};
use crate::se3::Se3;

/// Why a fit failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FitError {
    /// The two sets (or the mask) differ in length.
    LengthMismatch {
        /// Points in the first set.
        a: usize,
        /// Points in the second set (or mask entries).
        b: usize,
    },
    /// Fewer than three usable (finite) point pairs.
    TooFewPoints {
        /// Usable pairs.
        usable: usize,
    },
    /// The points are (nearly) collinear or coincident: the rotation is not determined.
    Degenerate,
}

impl core::fmt::Display for FitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::LengthMismatch { a, b } => write!(f, "point sets of {a} and {b} entries"),
            Self::TooFewPoints { usable } => {
                write!(f, "{usable} usable point pairs, at least 3 needed")
            }
            Self::Degenerate => f.write_str("collinear or coincident points"),
        }
    }
}

impl core::error::Error for FitError {}

/// Relative eigenvalue gap below which a fit is declared degenerate.
const DEGENERATE_GAP: f64 = 1e-9;

fn finite(p: &Vector3<f64>) -> bool {
    p.iter().all(|x| x.is_finite())
}

/// The rigid transform `T` minimising `Σ wᵢ |T aᵢ − bᵢ|²` over the pairs with `use_pair(i)` and
/// finite coordinates (Horn 1987, unit quaternions). Weights default to 1.
///
/// # Errors
/// [`FitError::LengthMismatch`], [`FitError::TooFewPoints`], [`FitError::Degenerate`].
pub fn fit_rigid(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    weights: Option<&[f64]>,
    use_pair: impl Fn(usize) -> bool,
) -> Result<Se3, FitError> {
    if a.len() != b.len() {
        return Err(FitError::LengthMismatch {
            a: a.len(),
            b: b.len(),
        });
    }
    if let Some(w) = weights {
        if w.len() != a.len() {
            return Err(FitError::LengthMismatch {
                a: a.len(),
                b: w.len(),
            });
        }
    }
    let weight = |i: usize| {
        let w = weights.map_or(1.0, |w| w[i]);
        if use_pair(i) && finite(&a[i]) && finite(&b[i]) && w.is_finite() && w > 0.0 {
            w
        } else {
            0.0
        }
    };
    let (mut sw, mut ca, mut cb, mut usable) = (0.0, Vector3::zeros(), Vector3::zeros(), 0);
    for i in 0..a.len() {
        let w = weight(i);
        if w > 0.0 {
            sw += w;
            ca += a[i] * w;
            cb += b[i] * w;
            usable += 1;
        }
    }
    if usable < 3 {
        return Err(FitError::TooFewPoints { usable });
    }
    ca /= sw;
    cb /= sw;
    let mut s = Matrix3::zeros();
    let mut spread = 0.0;
    for i in 0..a.len() {
        let w = weight(i);
        if w > 0.0 {
            let (da, db) = (a[i] - ca, b[i] - cb);
            s += da * db.transpose() * w;
            spread += w * (da.norm_squared() + db.norm_squared());
        }
    }
    let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
    let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
    let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
    #[rustfmt::skip]
    let n = Matrix4::new(
        sxx + syy + szz, syz - szy,       szx - sxz,       sxy - syx,
        syz - szy,       sxx - syy - szz, sxy + syx,       szx + sxz,
        szx - sxz,       sxy + syx,       -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,       syz + szy,       -sxx - syy + szz,
    );
    let (values, vectors) = symmetric_eigen(n);
    let mut order = [0usize, 1, 2, 3];
    order.sort_unstable_by(|&i, &j| values[j].total_cmp(&values[i]));
    // Collinear or coincident points leave the two largest eigenvalues equal.
    if spread.is_nan()
        || spread <= 0.0
        || values[order[0]] - values[order[1]] <= DEGENERATE_GAP * spread
    {
        return Err(FitError::Degenerate);
    }
    let q = vectors.column(order[0]);
    let rotation = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
        .to_rotation_matrix();
    let pose = Se3::new(rotation, cb - rotation * ca);
    if pose.is_finite() {
        Ok(pose)
    } else {
        Err(FitError::Degenerate)
    }
}

/// Parameters of [`ransac_rigid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// A pair is an inlier when `|T a − b|` is below this (m). Default 0.01.
    pub threshold_m: f64,
    /// Most hypotheses tried (default 300); fewer when the inlier ratio found so far makes a
    /// better one unlikely (`confidence`).
    pub max_iterations: usize,
    /// Probability of having drawn one all-inlier sample before stopping early (default 0.999).
    pub confidence: f64,
    /// A sample's triangle must have sides and height above this (m), else it is redrawn
    /// (default 0.01): thin triangles give wild rotations.
    pub min_sample_spread_m: f64,
    /// Seed of the sample generator.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            threshold_m: 0.01,
            max_iterations: 300,
            confidence: 0.999,
            min_sample_spread_m: 0.01,
            seed: 0x5eed,
        }
    }
}

/// The result of [`ransac_rigid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    /// `b ≈ pose · a` for the inliers.
    pub pose: Se3,
    /// Number of inliers.
    pub inliers: usize,
    /// RMS of `|pose · a − b|` over the inliers (m).
    pub rms_m: f64,
    /// Hypotheses tried.
    pub iterations: usize,
}

fn count_inliers(
    pose: &Se3,
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    usable: &impl Fn(usize) -> bool,
    threshold_sq: f64,
    mask: &mut [bool],
) -> (usize, f64) {
    let (mut n, mut sum) = (0, 0.0);
    for i in 0..a.len() {
        let e = if usable(i) {
            (*pose * a[i] - b[i]).norm_squared()
        } else {
            f64::INFINITY
        };
        mask[i] = e < threshold_sq;
        if mask[i] {
            n += 1;
            sum += e;
        }
    }
    (n, sum)
}

fn well_spread(p: [&Vector3<f64>; 3], spread: f64) -> bool {
    let (u, v) = (p[1] - p[0], p[2] - p[0]);
    let w = p[2] - p[1];
    let longest = u.norm().max(v.norm()).max(w.norm());
    // Twice the area over the longest side is the smallest height.
    longest > spread && u.cross(&v).norm() > spread * longest
}

/// RANSAC for the rigid transform that most pairs `(aᵢ, bᵢ)` agree on: minimal samples of three
/// well-spread pairs fitted in closed form, the best hypothesis (most inliers, then smallest
/// residual) refitted by least squares on its inliers until they no longer change (at most three
/// times). `inliers[i]` is set to whether pair `i` agrees with
/// the result. Pairs with non-finite coordinates are outliers.
///
/// # Errors
/// [`FitError::LengthMismatch`] (also for `inliers`), [`FitError::TooFewPoints`],
/// [`FitError::Degenerate`] when no well-spread sample exists.
pub fn ransac_rigid(
    a: &[Vector3<f64>],
    b: &[Vector3<f64>],
    params: &RansacParams,
    inliers: &mut [bool],
) -> Result<RigidFit, FitError> {
    if a.len() != b.len() || inliers.len() != a.len() {
        return Err(FitError::LengthMismatch {
            a: a.len(),
            b: if a.len() == b.len() {
                inliers.len()
            } else {
                b.len()
            },
        });
    }
    inliers.fill(false);
    let usable = |i: usize| finite(&a[i]) && finite(&b[i]);
    let n_usable = (0..a.len()).filter(|&i| usable(i)).count();
    if n_usable < 3 {
        return Err(FitError::TooFewPoints { usable: n_usable });
    }
    let threshold_sq = params.threshold_m * params.threshold_m;
    let mut rng = SplitMix64::new(params.seed);
    let mut best: Option<(usize, f64, Se3)> = None;
    let mut budget = params.max_iterations.max(1);
    let mut iterations = 0;
    // Draws that fail the spread test count too, so a degenerate set cannot loop for ever.
    let mut draws = 0;
    let max_draws = 20 * budget;
    while iterations < budget && draws < max_draws {
        draws += 1;
        let (i, j, k) = (rng.below(a.len()), rng.below(a.len()), rng.below(a.len()));
        if i == j || j == k || i == k || !usable(i) || !usable(j) || !usable(k) {
            continue;
        }
        if !well_spread([&a[i], &a[j], &a[k]], params.min_sample_spread_m) {
            continue;
        }
        iterations += 1;
        let Ok(pose) = fit_rigid(a, b, None, |m| m == i || m == j || m == k) else {
            continue;
        };
        let (n, sum) = count_inliers(&pose, a, b, &usable, threshold_sq, inliers);
        if best.is_none_or(|(bn, bs, _)| n > bn || (n == bn && sum < bs)) {
            best = Some((n, sum, pose));
            // Adaptive stopping: enough draws to see one all-inlier sample with `confidence`.
            let w = n as f64 / n_usable as f64;
            let miss = 1.0 - w * w * w;
            if miss <= 0.0 {
                budget = iterations;
            } else if miss < 1.0 {
                let needed = math::ln(1.0 - params.confidence) / math::ln(miss);
                if needed.is_finite() && needed >= 0.0 {
                    budget = budget.min(needed as usize + 1);
                }
            }
        }
    }
    let Some((_, _, mut pose)) = best else {
        return Err(FitError::Degenerate);
    };
    let (mut n, mut sum) = count_inliers(&pose, a, b, &usable, threshold_sq, inliers);
    // Local optimisation: the least-squares fit on the inliers, recounted, twice. A minimal
    // sample fits its three pairs exactly and the rest only roughly; the refit is the estimate.
    for _ in 0..3 {
        let mask: &[bool] = inliers;
        let Ok(refit) = fit_rigid(a, b, None, |m| mask[m]) else {
            break;
        };
        pose = refit;
        let before = n;
        (n, sum) = count_inliers(&pose, a, b, &usable, threshold_sq, inliers);
        if n == before {
            break;
        }
    }
    Ok(RigidFit {
        pose,
        inliers: n,
        rms_m: if n > 0 {
            math::sqrt(sum / n as f64)
        } else {
            0.0
        },
        iterations,
    })
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec;
    use std::vec::Vec;

    use super::*;
    use crate::se3::Twist;
    use proptest::prelude::*;

    fn pose_from(w: [f64; 3], v: [f64; 3]) -> Se3 {
        Se3::exp(&Twist::new(Vector3::from(w), Vector3::from(v)))
    }

    fn close(a: &Se3, b: &Se3, tol: f64) -> bool {
        (a.inverse() * *b).log().to_vector().norm() < tol
    }

    proptest! {
        #[test]
        fn exact_points_give_the_exact_transform(
            w in prop::array::uniform3(-3.0f64..3.0),
            v in prop::array::uniform3(-1.0f64..1.0),
            pts in prop::collection::vec(prop::array::uniform3(-0.5f64..0.5), 3..40),
        ) {
            let a: Vec<Vector3<f64>> = pts.iter().map(|p| Vector3::from(*p)).collect();
            // Skip sets that are degenerate by chance.
            prop_assume!(well_spread([&a[0], &a[1], &a[2]], 0.05));
            let t = pose_from(w, v);
            let b: Vec<Vector3<f64>> = a.iter().map(|p| t * *p).collect();
            let fit = fit_rigid(&a, &b, None, |_| true).unwrap();
            prop_assert!(close(&fit, &t, 1e-8), "{fit:?} vs {t:?}");
        }

        #[test]
        fn ransac_recovers_the_motion_of_a_body_among_outliers(
            w in prop::array::uniform3(-0.5f64..0.5),
            v in prop::array::uniform3(-0.2f64..0.2),
            seed in 0u64..1000,
        ) {
            let mut rng = SplitMix64::new(seed);
            let mut unit = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let t = pose_from(w, v);
            let n = 60;
            let mut a = Vec::new();
            let mut b = Vec::new();
            let mut truth = Vec::new();
            for i in 0..n {
                let p = Vector3::new(unit() * 0.4, unit() * 0.3, 1.0 + unit() * 0.2);
                a.push(p);
                // 40 % outliers: other bodies or tracking failures, moved at random.
                if i % 5 < 2 {
                    b.push(p + Vector3::new(unit(), unit(), unit()) * 0.3);
                    truth.push(false);
                } else {
                    b.push(t * p + Vector3::new(unit(), unit(), unit()) * 0.004);
                    truth.push(true);
                }
            }
            let mut mask = vec![false; n];
            let params = RansacParams { seed, ..RansacParams::default() };
            let fit = ransac_rigid(&a, &b, &params, &mut mask).unwrap();
            let agree = mask.iter().zip(&truth).filter(|(m, t)| m == t).count();
            prop_assert!(agree >= n - 2, "{agree}/{n}");
            // The body's points move as the truth says, to well within the noise (±2 mm).
            let worst = a
                .iter()
                .map(|p| (fit.pose * *p - t * *p).norm())
                .fold(0.0, f64::max);
            prop_assert!(worst < 0.003, "{worst}");
            prop_assert!(fit.rms_m < 0.01);
            // Deterministic for a seed.
            let mut again = vec![false; n];
            prop_assert_eq!(ransac_rigid(&a, &b, &params, &mut again).unwrap(), fit);
            prop_assert_eq!(again, mask);
        }
    }

    #[test]
    fn weights_pull_the_fit_towards_heavy_pairs() {
        let a = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.1, 0.0, 1.0),
            Vector3::new(0.0, 0.1, 1.0),
            Vector3::new(0.1, 0.1, 1.2),
        ];
        let t = pose_from([0.0, 0.1, 0.0], [0.01, 0.0, 0.0]);
        let mut b: Vec<Vector3<f64>> = a.iter().map(|p| t * *p).collect();
        b[3] += Vector3::new(0.05, 0.0, 0.0);
        let light = fit_rigid(&a, &b, Some(&[1.0, 1.0, 1.0, 1e-9]), |_| true).unwrap();
        let even = fit_rigid(&a, &b, None, |_| true).unwrap();
        assert!(close(&light, &t, 1e-6));
        assert!(!close(&even, &t, 1e-3));
    }

    #[test]
    fn degenerate_and_bad_input_is_an_error() {
        let line: Vec<Vector3<f64>> = (0..5)
            .map(|i| Vector3::new(f64::from(i), 0.0, 1.0))
            .collect();
        assert_eq!(
            fit_rigid(&line, &line, None, |_| true),
            Err(FitError::Degenerate)
        );
        let same = [Vector3::new(0.0, 0.0, 1.0); 4];
        assert_eq!(
            fit_rigid(&same, &same, None, |_| true),
            Err(FitError::Degenerate)
        );
        let two = [Vector3::zeros(), Vector3::x()];
        assert_eq!(
            fit_rigid(&two, &two, None, |_| true),
            Err(FitError::TooFewPoints { usable: 2 })
        );
        assert!(matches!(
            fit_rigid(&two, &line, None, |_| true),
            Err(FitError::LengthMismatch { .. })
        ));
        let mut nan = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.1, 0.0, 1.0),
            Vector3::new(0.0, 0.1, 1.0),
            Vector3::new(0.1, 0.1, 1.2),
        ];
        nan[1].x = f64::NAN;
        // The NaN pair is left out; the other three determine the (identity) transform.
        let fit = fit_rigid(&nan, &nan, None, |_| true).unwrap();
        assert!(close(&fit, &Se3::IDENTITY, 1e-9));
        let mut mask = [false; 5];
        assert_eq!(
            ransac_rigid(&line, &line, &RansacParams::default(), &mut mask),
            Err(FitError::Degenerate)
        );
        let mut short = [false; 2];
        assert!(matches!(
            ransac_rigid(&line, &line, &RansacParams::default(), &mut short),
            Err(FitError::LengthMismatch { .. })
        ));
        let nans = [Vector3::new(f64::NAN, 0.0, 0.0); 6];
        let mut mask = [true; 6];
        assert_eq!(
            ransac_rigid(&nans, &nans, &RansacParams::default(), &mut mask),
            Err(FitError::TooFewPoints { usable: 0 })
        );
        assert!(mask.iter().all(|m| !m));
    }
}
