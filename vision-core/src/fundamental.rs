//! The fundamental-matrix predictor of paper 000 (section III-B, "Fundamental Matrix"): the
//! normalised 8-point algorithm, the Sampson distance, RANSAC, and J-Linkage clustering of
//! feature correspondences by the motion hypotheses they agree with.
//!
//! # Conventions
//!
//! A correspondence is a feature's image position at `t` (`x₀`) and at `t + 1` (`x₁`), pixels.
//! `F` maps the first view to epipolar lines in the second: `x₁ᵀ F x₀ = 0` with `x = (u, v, 1)`.
//! Every returned `F` has rank 2 and unit Frobenius norm, its largest-magnitude entry positive.
//!
//! # The predictor
//!
//! The paper draws sets of eight features, fits a fundamental matrix to each (a rigid motion of
//! those features relative to the camera, whether the camera, the object or both moved), scores
//! every feature against every hypothesis and clusters the features with J-Linkage (Toldo and
//! Fusiello, ECCV 2008); two features get belief 1 when they fall in one cluster, else 0
//! ([`same_motion`]). [`JLinkage::cluster`] does this:
//!
//! 1. `hypotheses` minimal samples with J-Linkage's local sampling: the first feature uniformly,
//!    the other seven near it, with probability `∝ exp(-d²/σ²)` (`σ = sample_sigma_px`, drawn
//!    from the 3 × 3 grid cells of side `σ` around the first feature); each sample gives a
//!    hypothesis by the normalised 8-point algorithm (samples with no unique solution are
//!    skipped, and drawn again up to [`SAMPLE_ATTEMPTS_PER_HYPOTHESIS`] times);
//! 2. the preference set of each feature: the hypotheses whose Sampson distance to it is at most
//!    `inlier_px`;
//! 3. agglomerative clustering: every feature starts as its own cluster, whose preference set is
//!    the intersection of its members'; the two clusters at the smallest Jaccard distance merge,
//!    until every pair is at distance 1 (no shared hypothesis);
//! 4. clusters of fewer than `min_cluster` features are outliers: label [`UNCLUSTERED`], belief 0
//!    with every feature, as the paper's noisy features that fit no hypothesis.
//!
//! # Static scenery (deviation from the paper)
//!
//! When a set of features does not move between the frames, `x₁ = x₀`, every skew-symmetric
//! matrix satisfies the epipolar constraint: `F` is undefined, and [`fundamental_8point`] and
//! [`ransac_fundamental`] return [`FundamentalError::NoMotion`] (all correspondences exactly
//! static) or [`FundamentalError::Degenerate`]. But static scenery is one rigid body, and in the
//! paper's setting (a robot pushing objects in front of a still camera) most features are on it.
//! So J-Linkage adds one more hypothesis by default, "no motion" (a feature is its inlier when it
//! moved at most `inlier_px`), so that static features share a hypothesis and cluster together;
//! with all features static the result is one cluster. `static_hypothesis: false` gives the
//! paper's hypotheses only (and [`FundamentalError::NoMotion`] for an all-static input).
//! Samples from noisy static features are not rejected: their `F` is close to skew-symmetric,
//! which explains static features too. Likewise the `F` of a noisy planar patch (a homography
//! scene, for which `F` is a whole family) still explains that plane.
//!
//! # Example
//! ```
//! use vision_core::fundamental::{same_motion, FundamentalParams, JLinkage, UNCLUSTERED};
//! let project = |x: f64, y: f64, z: f64| [(320.0 + 500.0 * x / z) as f32, (240.0 + 500.0 * y / z) as f32];
//! let (mut at_t, mut at_t1) = (Vec::new(), Vec::new());
//! // A still background (the camera does not move either).
//! for i in 0..120 {
//!     let p = [15.0 + 52.0 * (i % 12) as f32, 15.0 + 45.0 * (i / 12) as f32];
//!     at_t.push(p);
//!     at_t1.push(p);
//! }
//! // A box about 2 m away turning 0.05 rad about the optical axis and moving 5 cm right.
//! let (s, c) = 0.05f64.sin_cos();
//! for i in 0..120 {
//!     let (x, y) = (-0.3 + 0.06 * (i % 10) as f64, -0.2 + 0.04 * (i / 10) as f64);
//!     let z = 1.8 + 0.4 * ((i * 7) % 11) as f64 / 11.0;
//!     at_t.push(project(x, y, z));
//!     at_t1.push(project(c * x - s * y + 0.05, s * x + c * y, z));
//! }
//! let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
//! let mut labels = Vec::new();
//! let clusters = jl.cluster(&at_t, &at_t1, &mut labels).unwrap();
//! assert_eq!(clusters, 2);
//! assert_eq!(same_motion(&labels, 0, 119), 1.0); // both on the background
//! assert_eq!(same_motion(&labels, 120, 239), 1.0); // both on the box
//! assert_eq!(same_motion(&labels, 0, 120), 0.0);
//! assert!(labels.iter().all(|&l| l != UNCLUSTERED));
//! ```

use core::fmt;

use kinematics_core::math::SplitMix64;

use alloc::vec::Vec;
use nalgebra::{Matrix3, SMatrix, SymmetricEigen};

use crate::math::{exp, ln, sqrt};

/// Correspondences a fundamental matrix needs (the 8-point algorithm).
pub const MIN_POINTS: usize = 8;
/// Label of a feature in no cluster of at least `min_cluster` features.
pub const UNCLUSTERED: u32 = u32::MAX;
/// Samples drawn per wanted hypothesis at most (a sample can be degenerate or fail to find
/// seven neighbours), for RANSAC and J-Linkage.
pub const SAMPLE_ATTEMPTS_PER_HYPOTHESIS: usize = 4;
/// The least-squares system is degenerate when its second-smallest eigenvalue is at most this
/// fraction of the largest: the solution is not unique (coincident or collinear points, exactly
/// static or exactly planar configurations), far below the `f32` quantisation of pixel inputs.
const DEGENERATE_EIG_REL: f64 = 1e-12;
/// A minimal sample is degenerate when elimination meets a pivot at most this large (its
/// normalised rows have entries of order 1).
const DEGENERATE_PIVOT: f64 = 1e-9;
/// Tries per neighbour draw of the local sampling before the sample is given up.
const DRAW_TRIES: usize = 64;
/// The sampling grid has at most this many cells per feature (a tiny `σ` over a large image).
const SAMPLING_CELLS_PER_FEATURE: f64 = 4.0;

/// Parameters of RANSAC and J-Linkage (one struct: the two share most of them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FundamentalParams {
    /// RANSAC: the most iterations (fewer when `confidence` is reached). J-Linkage: the number
    /// of hypotheses sampled (default 500, about one per feature for a few hundred features).
    pub hypotheses: usize,
    /// A correspondence is an inlier of `F` when its Sampson distance is at most this, px
    /// (default 1.0: a few times the noise of sub-pixel KLT tracks; OpenCV's RANSAC default is
    /// 3 px for detector-matched points).
    pub inlier_px: f64,
    /// Seed of the deterministic sampler (default 0): equal input and seed, equal output.
    pub seed: u64,
    /// J-Linkage: clusters with fewer features are outliers (default 8 = [`MIN_POINTS`], the
    /// fewest that determine a motion hypothesis of their own).
    pub min_cluster: usize,
    /// RANSAC: stop once a sample of inliers only has been drawn with this probability, in
    /// `(0, 1)` (default 0.99, as OpenCV).
    pub confidence: f64,
    /// J-Linkage: σ of the local sampling, px (default 100: at 640 × 480 a neighbourhood that
    /// mostly lies on one object, yet wide enough that its F extrapolates over the object; with
    /// 50 px, objects of ~200 px split into several clusters in the tests).
    pub sample_sigma_px: f64,
    /// J-Linkage: add the "no motion" hypothesis for static scenery (default `true`; see the
    /// module docs).
    pub static_hypothesis: bool,
}

impl Default for FundamentalParams {
    fn default() -> Self {
        Self {
            hypotheses: 500,
            inlier_px: 1.0,
            seed: 0,
            min_cluster: MIN_POINTS,
            confidence: 0.99,
            sample_sigma_px: 100.0,
            static_hypothesis: true,
        }
    }
}

impl FundamentalParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`FundamentalError::BadParams`].
    pub fn validate(&self) -> Result<(), FundamentalError> {
        let bad = |field| Err(FundamentalError::BadParams { field });
        if self.hypotheses == 0 || self.hypotheses > MAX_HYPOTHESES {
            return bad("hypotheses");
        }
        if !(self.inlier_px > 0.0 && self.inlier_px.is_finite()) {
            return bad("inlier_px");
        }
        if self.min_cluster == 0 {
            return bad("min_cluster");
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return bad("confidence");
        }
        if !(self.sample_sigma_px > 0.0 && self.sample_sigma_px.is_finite()) {
            return bad("sample_sigma_px");
        }
        Ok(())
    }
}

/// Most hypotheses (the preference sets take `features × hypotheses / 8` bytes).
const MAX_HYPOTHESES: usize = 1 << 16;

/// Why a fundamental matrix or a clustering could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FundamentalError {
    /// A parameter is out of range.
    BadParams {
        /// The field.
        field: &'static str,
    },
    /// The two position slices have different lengths.
    LengthMismatch {
        /// Length of the positions at `t`.
        at_t: usize,
        /// Length of the positions at `t + 1`.
        at_t1: usize,
    },
    /// Fewer correspondences than needed.
    NotEnoughPoints {
        /// How many are needed.
        needed: usize,
        /// How many were given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    NonFinite {
        /// Correspondence index.
        index: usize,
        /// `0` for the positions at `t`, `1` for `t + 1`.
        frame: u8,
    },
    /// More correspondences than `u32` indices.
    TooMany {
        /// Number of correspondences.
        len: usize,
    },
    /// No correspondence moved: `F` is undefined (any skew-symmetric matrix fits).
    NoMotion,
    /// The correspondences do not determine a unique `F` (coincident or collinear points, an
    /// exactly planar scene, too little motion).
    Degenerate,
    /// Every sample was degenerate: no hypothesis.
    NoHypothesis,
}

impl fmt::Display for FundamentalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams { field } => {
                write!(f, "fundamental matrix: parameter `{field}` is out of range")
            }
            Self::LengthMismatch { at_t, at_t1 } => write!(
                f,
                "fundamental matrix: {at_t} positions at t but {at_t1} at t+1"
            ),
            Self::NotEnoughPoints { needed, got } => write!(
                f,
                "fundamental matrix: {got} correspondences, at least {needed} needed"
            ),
            Self::NonFinite { index, frame } => write!(
                f,
                "fundamental matrix: correspondence {index} has a non-finite position at t+{frame}"
            ),
            Self::TooMany { len } => {
                write!(
                    f,
                    "fundamental matrix: {len} correspondences exceed u32 indices"
                )
            }
            Self::NoMotion => write!(
                f,
                "fundamental matrix: no correspondence moved, F is undefined"
            ),
            Self::Degenerate => write!(
                f,
                "fundamental matrix: degenerate correspondences (coincident, collinear or planar)"
            ),
            Self::NoHypothesis => {
                write!(f, "fundamental matrix: every sample was degenerate")
            }
        }
    }
}

impl core::error::Error for FundamentalError {}

/// Checks that `pts_t` and `pts_t1` are at least [`MIN_POINTS`] finite correspondences.
///
/// # Errors
/// [`FundamentalError::LengthMismatch`], [`FundamentalError::NotEnoughPoints`],
/// [`FundamentalError::TooMany`], [`FundamentalError::NonFinite`].
pub fn validate_correspondences(
    pts_t: &[[f32; 2]],
    pts_t1: &[[f32; 2]],
) -> Result<(), FundamentalError> {
    if pts_t.len() != pts_t1.len() {
        return Err(FundamentalError::LengthMismatch {
            at_t: pts_t.len(),
            at_t1: pts_t1.len(),
        });
    }
    if pts_t.len() < MIN_POINTS {
        return Err(FundamentalError::NotEnoughPoints {
            needed: MIN_POINTS,
            got: pts_t.len(),
        });
    }
    if u32::try_from(pts_t.len()).is_err() {
        return Err(FundamentalError::TooMany { len: pts_t.len() });
    }
    for (frame, pts) in [(0u8, pts_t), (1, pts_t1)] {
        if let Some(index) = pts
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(FundamentalError::NonFinite { index, frame });
        }
    }
    Ok(())
}

/// The normalised 8-point algorithm (Hartley 1997) on all correspondences: each view translated
/// to its centroid and scaled to a mean distance of √2, the least-squares null vector of the
/// epipolar constraints (smallest eigenvector of `AᵀA`), rank 2 enforced by zeroing the smallest
/// singular value, and the normalisation undone.
///
/// # Errors
/// Those of [`validate_correspondences`]; [`FundamentalError::NoMotion`] when every
/// correspondence is exactly static; [`FundamentalError::Degenerate`] when `F` is not unique.
pub fn fundamental_8point(
    pts_t: &[[f32; 2]],
    pts_t1: &[[f32; 2]],
) -> Result<Matrix3<f64>, FundamentalError> {
    validate_correspondences(pts_t, pts_t1)?;
    if is_static(pts_t, pts_t1) {
        return Err(FundamentalError::NoMotion);
    }
    fit_least_squares(pts_t, pts_t1, 0..pts_t.len())
}

/// Squared Sampson distance of a correspondence to `F`, px²: the first-order approximation of
/// the squared distance to the nearest pair of positions that satisfy `x₁ᵀ F x₀ = 0`,
/// `(x₁ᵀ F x₀)² / ((F x₀)₁² + (F x₀)₂² + (Fᵀ x₁)₁² + (Fᵀ x₁)₂²)`. A correspondence at both
/// epipoles (zero gradient) gives 0 when it satisfies the constraint and `+∞` otherwise.
#[inline]
#[must_use]
pub fn sampson_distance_sq(f: &Matrix3<f64>, p_t: [f32; 2], p_t1: [f32; 2]) -> f64 {
    sampson_sq(
        f,
        [f64::from(p_t[0]), f64::from(p_t[1])],
        [f64::from(p_t1[0]), f64::from(p_t1[1])],
    )
}

/// [`sampson_distance_sq`] on `f64` positions, branch-free enough to vectorise when inlined
/// into a loop over points.
#[inline]
fn sampson_sq(f: &Matrix3<f64>, [x0, y0]: [f64; 2], [x1, y1]: [f64; 2]) -> f64 {
    // F x₀ and Fᵀ x₁ (first two components), and x₁ᵀ F x₀.
    let l1 = [
        f[(0, 0)] * x0 + f[(0, 1)] * y0 + f[(0, 2)],
        f[(1, 0)] * x0 + f[(1, 1)] * y0 + f[(1, 2)],
        f[(2, 0)] * x0 + f[(2, 1)] * y0 + f[(2, 2)],
    ];
    let l0 = [
        f[(0, 0)] * x1 + f[(1, 0)] * y1 + f[(2, 0)],
        f[(0, 1)] * x1 + f[(1, 1)] * y1 + f[(2, 1)],
    ];
    let e = x1 * l1[0] + y1 * l1[1] + l1[2];
    let g = l1[0] * l1[0] + l1[1] * l1[1] + l0[0] * l0[0] + l0[1] * l0[1];
    if g > 0.0 {
        e * e / g
    } else if e == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

/// RANSAC for `F`: uniform minimal samples of [`MIN_POINTS`], each fitted by the normalised
/// 8-point algorithm and scored by its inliers (Sampson distance at most `inlier_px`), until
/// `hypotheses` samples or until an all-inlier sample has been drawn with probability
/// `confidence`; the best hypothesis is then refitted to all its inliers (kept when the refit
/// has at least as many). `inliers` receives one flag per correspondence.
///
/// # Errors
/// [`FundamentalError::BadParams`], those of [`validate_correspondences`],
/// [`FundamentalError::NoMotion`] (every correspondence static), and
/// [`FundamentalError::NoHypothesis`] (every sample degenerate); `inliers` is then empty.
pub fn ransac_fundamental(
    pts_t: &[[f32; 2]],
    pts_t1: &[[f32; 2]],
    params: &FundamentalParams,
    inliers: &mut Vec<bool>,
) -> Result<Matrix3<f64>, FundamentalError> {
    inliers.clear();
    params.validate()?;
    validate_correspondences(pts_t, pts_t1)?;
    if is_static(pts_t, pts_t1) {
        return Err(FundamentalError::NoMotion);
    }
    let n = pts_t.len();
    let thr_sq = params.inlier_px * params.inlier_px;
    let count = |f: &Matrix3<f64>| {
        pts_t
            .iter()
            .zip(pts_t1)
            .filter(|&(&a, &b)| sampson_distance_sq(f, a, b) <= thr_sq)
            .count()
    };
    let mut rng = SplitMix64::new(params.seed);
    let mut best: Option<(Matrix3<f64>, usize)> = None;
    let mut wanted = params.hypotheses;
    let (mut fitted, mut attempts) = (0usize, 0usize);
    let max_attempts = params
        .hypotheses
        .saturating_mul(SAMPLE_ATTEMPTS_PER_HYPOTHESIS);
    let mut sample = [0usize; MIN_POINTS];
    while fitted < wanted && attempts < max_attempts {
        attempts += 1;
        for k in 0..MIN_POINTS {
            sample[k] = loop {
                let i = rng.below(n);
                if !sample[..k].contains(&i) {
                    break i;
                }
            };
        }
        let Ok(f) = fit_minimal(pts_t, pts_t1, &sample) else {
            continue;
        };
        fitted += 1;
        let c = count(&f);
        if best.is_none_or(|(_, b)| c > b) {
            best = Some((f, c));
            wanted = wanted.min(iterations_for(c as f64 / n as f64, params.confidence));
        }
    }
    let Some((mut f, mut best_count)) = best else {
        return Err(FundamentalError::NoHypothesis);
    };
    let is_inlier =
        |f: &Matrix3<f64>, i: usize| sampson_distance_sq(f, pts_t[i], pts_t1[i]) <= thr_sq;
    if best_count >= MIN_POINTS {
        let support = (0..n).filter(|&i| is_inlier(&f, i));
        if let Ok(refit) = fit_least_squares(pts_t, pts_t1, support) {
            let c = count(&refit);
            if c >= best_count {
                (f, best_count) = (refit, c);
            }
        }
    }
    debug_assert!(best_count <= n);
    inliers.extend((0..n).map(|i| is_inlier(&f, i)));
    Ok(f)
}

/// RANSAC iterations after which an all-inlier minimal sample has been drawn with probability
/// `confidence`, for inlier ratio `w`.
fn iterations_for(w: f64, confidence: f64) -> usize {
    let all_inliers = (0..MIN_POINTS).fold(1.0, |p, _| p * w);
    if all_inliers >= 1.0 {
        return 1;
    }
    if all_inliers <= 0.0 {
        return usize::MAX;
    }
    let n = ln(1.0 - confidence) / ln(1.0 - all_inliers);
    if n.is_finite() && n < usize::MAX as f64 {
        // Round up (no `ceil` without std): `n > 0` here.
        let k = n as usize;
        if (k as f64) < n {
            k + 1
        } else {
            k.max(1)
        }
    } else {
        usize::MAX
    }
}

/// The pairwise belief of the predictor: 1 when features `i` and `j` are in one cluster of
/// [`JLinkage::cluster`]'s `labels`, else 0 (also for [`UNCLUSTERED`] features and indices out
/// of range).
#[inline]
#[must_use]
pub fn same_motion(labels: &[u32], i: usize, j: usize) -> f32 {
    match (labels.get(i), labels.get(j)) {
        (Some(&a), Some(&b)) if a == b && a != UNCLUSTERED => 1.0,
        _ => 0.0,
    }
}

/// Reusable J-Linkage clusterer (see the module docs): owns the hypotheses, preference sets,
/// sampling grid and clustering state, so calls at a feature count seen before allocate
/// nothing. Memory: the `n × n` `f32` distance matrix (1 MB for 500 features, 4 MB for 1000)
/// plus `n × hypotheses / 8` bytes of preference sets; time `O(n² · hypotheses / 64)`.
#[derive(Debug, Clone)]
pub struct JLinkage {
    params: FundamentalParams,
    hypotheses: Vec<Matrix3<f64>>,
    /// Bit sets, `words` `u64`s per feature: bit `h` = inlier of hypothesis `h` (the static
    /// hypothesis, when on, is the last bit).
    prefs: Vec<u64>,
    words: usize,
    /// The correspondences as `f64` columns `x₀, y₀, x₁, y₁` (for the preference loop).
    columns: [Vec<f64>; 4],
    grid: SamplingGrid,
    // Clustering state, per cluster (a cluster is named by its first feature).
    active: Vec<bool>,
    size: Vec<u32>,
    /// Size of each cluster's preference set.
    pref_count: Vec<u32>,
    /// Jaccard distances between clusters, `n × n` (`+∞` on the diagonal and for merged ones).
    dist: Vec<f32>,
    nn: Vec<u32>,
    nn_dist: Vec<f32>,
    next_member: Vec<u32>,
    last_member: Vec<u32>,
    order: Vec<u32>,
}

/// End of a member list, or no cluster.
const NIL: u32 = u32::MAX;
/// Clusters merge while their Jaccard distance is below this: they share a hypothesis.
const MERGE_BELOW: f32 = 1.0;

impl JLinkage {
    /// A clusterer (buffers are sized at the first call).
    ///
    /// # Errors
    /// [`FundamentalError::BadParams`].
    pub fn new(params: FundamentalParams) -> Result<Self, FundamentalError> {
        params.validate()?;
        Ok(Self {
            params,
            hypotheses: Vec::new(),
            prefs: Vec::new(),
            words: 0,
            columns: Default::default(),
            grid: SamplingGrid::default(),
            active: Vec::new(),
            size: Vec::new(),
            pref_count: Vec::new(),
            dist: Vec::new(),
            nn: Vec::new(),
            nn_dist: Vec::new(),
            next_member: Vec::new(),
            last_member: Vec::new(),
            order: Vec::new(),
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &FundamentalParams {
        &self.params
    }

    /// The fundamental-matrix hypotheses of the last call (without the static one).
    #[must_use]
    pub fn hypotheses(&self) -> &[Matrix3<f64>] {
        &self.hypotheses
    }

    /// Clusters the correspondences: `labels` receives one label per feature, `0..k` for the
    /// `k` clusters of at least `min_cluster` features (largest first, ties by smallest feature
    /// index), [`UNCLUSTERED`] for the rest; returns `k`. Deterministic for equal input and seed.
    ///
    /// # Errors
    /// Those of [`validate_correspondences`]; [`FundamentalError::NoMotion`] when every
    /// correspondence is static and the static hypothesis is off;
    /// [`FundamentalError::NoHypothesis`] when no sample gave a hypothesis and the static
    /// hypothesis is off. `labels` is then empty.
    pub fn cluster(
        &mut self,
        pts_t: &[[f32; 2]],
        pts_t1: &[[f32; 2]],
        labels: &mut Vec<u32>,
    ) -> Result<usize, FundamentalError> {
        labels.clear();
        validate_correspondences(pts_t, pts_t1)?;
        if !self.params.static_hypothesis && is_static(pts_t, pts_t1) {
            return Err(FundamentalError::NoMotion);
        }
        self.sample_hypotheses(pts_t, pts_t1);
        if self.hypotheses.is_empty() && !self.params.static_hypothesis {
            return Err(FundamentalError::NoHypothesis);
        }
        self.preferences(pts_t, pts_t1);
        self.agglomerate(pts_t.len());
        Ok(self.label(pts_t.len(), labels))
    }

    /// Step 1: hypotheses from locally sampled minimal sets.
    fn sample_hypotheses(&mut self, pts_t: &[[f32; 2]], pts_t1: &[[f32; 2]]) {
        let sigma = self.params.sample_sigma_px;
        self.grid.build(pts_t, sigma);
        self.hypotheses.clear();
        let mut rng = SplitMix64::new(self.params.seed);
        let mut sample = [0usize; MIN_POINTS];
        let max_attempts = self
            .params
            .hypotheses
            .saturating_mul(SAMPLE_ATTEMPTS_PER_HYPOTHESIS);
        let mut attempts = 0;
        while self.hypotheses.len() < self.params.hypotheses && attempts < max_attempts {
            attempts += 1;
            if !self.grid.draw(pts_t, sigma, &mut rng, &mut sample) {
                continue;
            }
            if let Ok(f) = fit_minimal(pts_t, pts_t1, &sample) {
                self.hypotheses.push(f);
            }
        }
    }

    /// Step 2: preference sets.
    fn preferences(&mut self, pts_t: &[[f32; 2]], pts_t1: &[[f32; 2]]) {
        let n = pts_t.len();
        let models = self.hypotheses.len() + usize::from(self.params.static_hypothesis);
        self.words = models.div_ceil(64).max(1);
        self.prefs.clear();
        self.prefs.resize(n * self.words, 0);
        let thr_sq = self.params.inlier_px * self.params.inlier_px;
        // Sampson distances over `f64` columns: a loop the compiler vectorises.
        let [x0, y0, x1, y1] = &mut self.columns;
        for (col, src, k) in [
            (&mut *x0, pts_t, 0),
            (&mut *y0, pts_t, 1),
            (&mut *x1, pts_t1, 0),
            (&mut *y1, pts_t1, 1),
        ] {
            col.clear();
            col.extend(src.iter().map(|p| f64::from(p[k])));
        }
        for (h, f) in self.hypotheses.iter().enumerate() {
            let (w, shift) = (h / 64, h % 64);
            let words = self.words;
            let prefs = &mut self.prefs;
            let rows = x0.iter().zip(y0.iter()).zip(x1.iter().zip(y1.iter()));
            for (i, ((&x0, &y0), (&x1, &y1))) in rows.enumerate() {
                let d = sampson_sq(f, [x0, y0], [x1, y1]);
                prefs[i * words + w] |= u64::from(d <= thr_sq) << shift;
            }
        }
        if self.params.static_hypothesis {
            let h = self.hypotheses.len();
            let (w, bit) = (h / 64, 1u64 << (h % 64));
            for (i, (&a, &b)) in pts_t.iter().zip(pts_t1).enumerate() {
                let (dx, dy) = (f64::from(b[0] - a[0]), f64::from(b[1] - a[1]));
                if dx * dx + dy * dy <= thr_sq {
                    self.prefs[i * self.words + w] |= bit;
                }
            }
        }
    }

    /// Jaccard distance of the preference sets of clusters `a` and `b` (1 when disjoint), with
    /// `|A ∪ B| = |A| + |B| − |A ∩ B|` from the cached set sizes (one popcount per word).
    #[inline]
    fn distance(&self, a: usize, b: usize) -> f32 {
        let pa = &self.prefs[a * self.words..(a + 1) * self.words];
        let pb = &self.prefs[b * self.words..(b + 1) * self.words];
        let inter: u32 = pa.iter().zip(pb).map(|(x, y)| (x & y).count_ones()).sum();
        if inter == 0 {
            return 1.0;
        }
        let union = self.pref_count[a] + self.pref_count[b] - inter;
        (f64::from(union - inter) / f64::from(union)) as f32
    }

    /// Size of the preference set of cluster `a`.
    fn count_prefs(&self, a: usize) -> u32 {
        self.prefs[a * self.words..(a + 1) * self.words]
            .iter()
            .map(|x| x.count_ones())
            .sum()
    }

    /// Nearest cluster of `c` by its distance row (inactive clusters are at `+∞`; smallest
    /// index on ties; after merges, ties may also resolve to the merged cluster, which keeps
    /// the result deterministic).
    fn rescan(&mut self, c: usize, n: usize) {
        let row = &self.dist[c * n..(c + 1) * n];
        let mut best = (NIL, f32::INFINITY);
        for (k, &d) in row.iter().enumerate() {
            if d < best.1 {
                best = (k as u32, d);
            }
        }
        (self.nn[c], self.nn_dist[c]) = best;
    }

    /// Step 3: agglomerative clustering by Jaccard distance, over a distance matrix with each
    /// cluster's nearest neighbour (cluster preference sets overwrite the features' in place).
    fn agglomerate(&mut self, n: usize) {
        self.active.clear();
        self.active.resize(n, true);
        self.size.clear();
        self.size.resize(n, 1);
        self.next_member.clear();
        self.next_member.resize(n, NIL);
        self.last_member.clear();
        self.last_member.extend(0..n as u32);
        self.pref_count.clear();
        for c in 0..n {
            let k = self.count_prefs(c);
            self.pref_count.push(k);
        }
        self.dist.clear();
        self.dist.resize(n * n, f32::INFINITY);
        for a in 0..n {
            for b in a + 1..n {
                let d = self.distance(a, b);
                self.dist[a * n + b] = d;
                self.dist[b * n + a] = d;
            }
        }
        self.nn.clear();
        self.nn.resize(n, NIL);
        self.nn_dist.clear();
        self.nn_dist.resize(n, f32::INFINITY);
        for c in 0..n {
            self.rescan(c, n);
        }
        loop {
            let mut a = NIL as usize;
            let mut best = MERGE_BELOW;
            for c in 0..n {
                if self.active[c] && self.nn_dist[c] < best {
                    (a, best) = (c, self.nn_dist[c]);
                }
            }
            if a == NIL as usize {
                break;
            }
            let b = self.nn[a] as usize;
            let (a, b) = (a.min(b), a.max(b));
            // Merge b into a.
            for w in 0..self.words {
                let pb = self.prefs[b * self.words + w];
                self.prefs[a * self.words + w] &= pb;
            }
            self.pref_count[a] = self.count_prefs(a);
            self.active[b] = false;
            self.size[a] += self.size[b];
            let tail = self.last_member[a] as usize;
            self.next_member[tail] = b as u32;
            self.last_member[a] = self.last_member[b];
            // One pass over the other clusters: the merged cluster's distances (A ∩ B shares
            // nothing with C when A or B did not), b's column retired, and each cluster's
            // nearest neighbour kept. Only a's distances changed, so a cluster whose nearest was
            // a or b keeps a when its distance to the merged cluster did not grow (all its other
            // distances are at least the old minimum); otherwise it rescans its row.
            for c in 0..n {
                if !self.active[c] || c == a {
                    continue;
                }
                let shared =
                    self.dist[a * n + c] < MERGE_BELOW && self.dist[b * n + c] < MERGE_BELOW;
                let d = if shared { self.distance(a, c) } else { 1.0 };
                self.dist[a * n + c] = d;
                self.dist[c * n + a] = d;
                self.dist[c * n + b] = f32::INFINITY;
                let nc = self.nn[c] as usize;
                if nc == a || nc == b {
                    if d <= self.nn_dist[c] {
                        (self.nn[c], self.nn_dist[c]) = (a as u32, d);
                    } else {
                        self.rescan(c, n);
                    }
                } else if d < self.nn_dist[c] || (d == self.nn_dist[c] && a < nc) {
                    (self.nn[c], self.nn_dist[c]) = (a as u32, d);
                }
            }
            self.dist[a * n + b] = f32::INFINITY;
            self.rescan(a, n);
        }
    }

    /// Step 4: labels of the clusters of at least `min_cluster` features.
    fn label(&mut self, n: usize, labels: &mut Vec<u32>) -> usize {
        self.order.clear();
        let min = self.params.min_cluster;
        self.order.extend(
            (0..n as u32)
                .filter(|&c| self.active[c as usize] && self.size[c as usize] as usize >= min),
        );
        // A cluster is named by its smallest feature, so ties go to the smaller index.
        let size = &self.size;
        self.order
            .sort_unstable_by_key(|&c| (core::cmp::Reverse(size[c as usize]), c));
        labels.resize(n, UNCLUSTERED);
        for (label, &c) in self.order.iter().enumerate() {
            let mut m = c;
            while m != NIL {
                labels[m as usize] = label as u32;
                m = self.next_member[m as usize];
            }
        }
        self.order.len()
    }
}

/// Whether every correspondence has exactly the same position in both frames.
fn is_static(pts_t: &[[f32; 2]], pts_t1: &[[f32; 2]]) -> bool {
    pts_t.iter().zip(pts_t1).all(|(a, b)| a == b)
}

/// Hartley normalisation of one view: `x ↦ s (x − c)`.
#[derive(Debug, Clone, Copy)]
struct Normaliser {
    centre: [f64; 2],
    scale: f64,
}

impl Normaliser {
    /// Centroid to the origin and mean distance √2 over the points `idx`.
    fn new(
        pts: &[[f32; 2]],
        idx: impl Iterator<Item = usize> + Clone,
    ) -> Result<Self, FundamentalError> {
        let (mut sx, mut sy, mut count) = (0.0, 0.0, 0usize);
        for i in idx.clone() {
            sx += f64::from(pts[i][0]);
            sy += f64::from(pts[i][1]);
            count += 1;
        }
        let centre = [sx / count as f64, sy / count as f64];
        let mut dist = 0.0;
        for i in idx {
            let (dx, dy) = (
                f64::from(pts[i][0]) - centre[0],
                f64::from(pts[i][1]) - centre[1],
            );
            dist += sqrt(dx * dx + dy * dy);
        }
        let mean = dist / count as f64;
        if !(mean > 0.0 && mean.is_finite()) {
            return Err(FundamentalError::Degenerate);
        }
        Ok(Self {
            centre,
            scale: core::f64::consts::SQRT_2 / mean,
        })
    }

    #[inline]
    fn apply(&self, p: [f32; 2]) -> [f64; 2] {
        [
            (f64::from(p[0]) - self.centre[0]) * self.scale,
            (f64::from(p[1]) - self.centre[1]) * self.scale,
        ]
    }

    /// The matrix `T` with `T (u, v, 1)ᵀ = (apply(u, v), 1)ᵀ`.
    fn matrix(&self) -> Matrix3<f64> {
        let s = self.scale;
        Matrix3::new(
            s,
            0.0,
            -s * self.centre[0],
            0.0,
            s,
            -s * self.centre[1],
            0.0,
            0.0,
            1.0,
        )
    }
}

/// One epipolar constraint row `kron(x₁, x₀)` in normalised coordinates (row-major `F`).
#[inline]
fn constraint_row(x0: [f64; 2], x1: [f64; 2]) -> [f64; 9] {
    [
        x1[0] * x0[0],
        x1[0] * x0[1],
        x1[0],
        x1[1] * x0[0],
        x1[1] * x0[1],
        x1[1],
        x0[0],
        x0[1],
        1.0,
    ]
}

/// Least-squares normalised 8-point fit over the correspondences `idx` (at least 8).
fn fit_least_squares(
    pts_t: &[[f32; 2]],
    pts_t1: &[[f32; 2]],
    idx: impl Iterator<Item = usize> + Clone,
) -> Result<Matrix3<f64>, FundamentalError> {
    let n0 = Normaliser::new(pts_t, idx.clone())?;
    let n1 = Normaliser::new(pts_t1, idx.clone())?;
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for i in idx {
        let r = constraint_row(n0.apply(pts_t[i]), n1.apply(pts_t1[i]));
        for j in 0..9 {
            for k in j..9 {
                ata[(j, k)] += r[j] * r[k];
            }
        }
    }
    for j in 0..9 {
        for k in 0..j {
            ata[(j, k)] = ata[(k, j)];
        }
    }
    let eig = SymmetricEigen::new(ata);
    let mut order = [0usize, 1, 2, 3, 4, 5, 6, 7, 8];
    order.sort_unstable_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let largest = eig.eigenvalues[order[8]];
    let unique = eig.eigenvalues[order[1]] > DEGENERATE_EIG_REL * largest;
    if !unique {
        return Err(FundamentalError::Degenerate);
    }
    let v = eig.eigenvectors.column(order[0]);
    let f = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    finish(f, &n0, &n1)
}

/// Normalised 8-point fit of exactly eight correspondences: the null vector of the 8 × 9
/// system by Gaussian elimination with complete pivoting (a fraction of the eigen-solver's cost,
/// which matters for hundreds of hypotheses).
fn fit_minimal(
    pts_t: &[[f32; 2]],
    pts_t1: &[[f32; 2]],
    sample: &[usize; MIN_POINTS],
) -> Result<Matrix3<f64>, FundamentalError> {
    let n0 = Normaliser::new(pts_t, sample.iter().copied())?;
    let n1 = Normaliser::new(pts_t1, sample.iter().copied())?;
    let mut a = [[0.0f64; 9]; MIN_POINTS];
    for (row, &i) in a.iter_mut().zip(sample) {
        *row = constraint_row(n0.apply(pts_t[i]), n1.apply(pts_t1[i]));
    }
    let mut col = [0usize, 1, 2, 3, 4, 5, 6, 7, 8];
    for k in 0..MIN_POINTS {
        let (mut pr, mut pc, mut pv) = (k, k, 0.0f64);
        for (r, row) in a.iter().enumerate().skip(k) {
            for (c, &x) in row.iter().enumerate().skip(k) {
                if x.abs() > pv {
                    (pr, pc, pv) = (r, c, x.abs());
                }
            }
        }
        let independent = pv > DEGENERATE_PIVOT;
        if !independent {
            return Err(FundamentalError::Degenerate);
        }
        a.swap(k, pr);
        for row in &mut a {
            row.swap(k, pc);
        }
        col.swap(k, pc);
        let pivot_row = a[k];
        for row in a.iter_mut().skip(k + 1) {
            let m = row[k] / pivot_row[k];
            for c in k..9 {
                row[c] -= m * pivot_row[c];
            }
        }
    }
    // Back substitution with the free (last) unknown set to 1.
    let mut x = [0.0f64; 9];
    x[8] = 1.0;
    for k in (0..MIN_POINTS).rev() {
        let s: f64 = (k + 1..9).map(|c| a[k][c] * x[c]).sum();
        x[k] = -s / a[k][k];
    }
    let mut v = [0.0f64; 9];
    for (k, &c) in col.iter().enumerate() {
        v[c] = x[k];
    }
    let f = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    finish(f, &n0, &n1)
}

/// Rank-2 projection, denormalisation `T₁ᵀ F T₀`, unit Frobenius norm, sign.
fn finish(
    f: Matrix3<f64>,
    n0: &Normaliser,
    n1: &Normaliser,
) -> Result<Matrix3<f64>, FundamentalError> {
    let svd = f.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(FundamentalError::Degenerate);
    };
    let mut s = svd.singular_values;
    let smallest = (0..3).min_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap_or(2);
    s[smallest] = 0.0;
    let f = u * Matrix3::from_diagonal(&s) * v_t;
    let f = n1.matrix().transpose() * f * n0.matrix();
    let norm = f.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(FundamentalError::Degenerate);
    }
    let largest = f
        .iter()
        .copied()
        .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
    let sign = if largest < 0.0 { -1.0 } else { 1.0 };
    Ok(f * (sign / norm))
}

/// Grid of the features at `t` with cells of side about σ, for J-Linkage's local sampling.
#[derive(Debug, Clone, Default)]
struct SamplingGrid {
    origin: [f64; 2],
    inv_cell: f64,
    cols: usize,
    rows: usize,
    cell_start: Vec<u32>,
    items: Vec<u32>,
}

impl SamplingGrid {
    fn build(&mut self, pts: &[[f32; 2]], sigma: f64) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in pts {
            let p = [f64::from(p[0]), f64::from(p[1])];
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
            hi = [hi[0].max(p[0]), hi[1].max(p[1])];
        }
        let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
        let max_cells = (pts.len() as f64 * SAMPLING_CELLS_PER_FEATURE).max(1.0);
        let cell = sigma.max(sqrt(w * h / max_cells)).max(w.max(h) / max_cells);
        self.origin = lo;
        self.inv_cell = 1.0 / cell;
        self.cols = (w * self.inv_cell) as usize + 1;
        self.rows = (h * self.inv_cell) as usize + 1;
        let cells = self.cols * self.rows;
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        for p in pts {
            let c = self.cell_of(*p);
            self.cell_start[c + 1] += 1;
        }
        for c in 0..cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.items.clear();
        self.items.resize(pts.len(), 0);
        for (i, p) in pts.iter().enumerate().rev() {
            let c = self.cell_of(*p);
            let slot = &mut self.cell_start[c + 1];
            *slot -= 1;
            self.items[*slot as usize] = i as u32;
        }
        self.cell_start.rotate_left(1);
        self.cell_start[cells] = pts.len() as u32;
    }

    #[inline]
    fn coords(&self, p: [f32; 2]) -> (usize, usize) {
        // Non-negative by construction, so truncation is the floor; `min` guards the far edge.
        let c = ((f64::from(p[0]) - self.origin[0]) * self.inv_cell) as usize;
        let r = ((f64::from(p[1]) - self.origin[1]) * self.inv_cell) as usize;
        (c.min(self.cols - 1), r.min(self.rows - 1))
    }

    #[inline]
    fn cell_of(&self, p: [f32; 2]) -> usize {
        let (c, r) = self.coords(p);
        r * self.cols + c
    }

    /// Draws a minimal sample: a uniform first feature, then seven distinct features of the
    /// 3 × 3 cells around it, each accepted with probability `exp(-d²/σ²)`. `false` when the
    /// neighbourhood has fewer than eight features or the draws keep being rejected.
    fn draw(
        &self,
        pts: &[[f32; 2]],
        sigma: f64,
        rng: &mut SplitMix64,
        sample: &mut [usize; MIN_POINTS],
    ) -> bool {
        let first = rng.below(pts.len());
        sample[0] = first;
        let (c, r) = self.coords(pts[first]);
        // The block's cells as item ranges (row-contiguous: one range per row).
        let mut ranges = [(0usize, 0usize); 3];
        let mut total = 0;
        let (c0, c1) = (c.saturating_sub(1), (c + 1).min(self.cols - 1));
        for (k, row) in (r.saturating_sub(1)..=(r + 1).min(self.rows - 1)).enumerate() {
            let lo = self.cell_start[row * self.cols + c0] as usize;
            let hi = self.cell_start[row * self.cols + c1 + 1] as usize;
            ranges[k] = (lo, hi);
            total += hi - lo;
        }
        if total < MIN_POINTS {
            return false;
        }
        let p0 = pts[first];
        let inv_sigma_sq = 1.0 / (sigma * sigma);
        for k in 1..MIN_POINTS {
            let mut found = false;
            for _ in 0..DRAW_TRIES {
                let mut pick = rng.below(total);
                let mut j = 0;
                for &(lo, hi) in &ranges {
                    if pick < hi - lo {
                        j = self.items[lo + pick] as usize;
                        break;
                    }
                    pick -= hi - lo;
                }
                if sample[..k].contains(&j) {
                    continue;
                }
                let (dx, dy) = (f64::from(pts[j][0] - p0[0]), f64::from(pts[j][1] - p0[1]));
                if rng.unit() < exp(-(dx * dx + dy * dy) * inv_sigma_sq) {
                    sample[k] = j;
                    found = true;
                    break;
                }
            }
            if !found {
                return false;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use alloc::vec;
    use nalgebra::{Rotation3, Vector3};
    use proptest::prelude::*;

    /// Tolerance on the Sampson distance of noise-free correspondences, px (their positions are
    /// `f32`: quantisation ~1e-5 px at 640 px).
    const NOISE_FREE_PX: f64 = 1e-3;
    /// The Sampson tolerance for random clouds of fewer than [`NEAR_MINIMAL_N`] points: the
    /// least-squares null vector of a near-minimal system amplifies the `f32` quantisation. Over 20 000 random cases the
    /// largest seen was 1.1e-3 px for 9–11 points (1.6e-4 px from 12 on; median 1.8e-5 px);
    /// still well below any inlier threshold.
    const NEAR_MINIMAL_PX: f64 = 0.1;
    /// Clouds of fewer points than this count as near-minimal.
    const NEAR_MINIMAL_N: usize = 12;
    /// Tolerance on `‖F − F_true‖` (both of unit norm, sign-aligned) from noise-free input: the
    /// `f32` quantisation amplified by the conditioning of a random cloud of at least
    /// [`NEAR_MINIMAL_N`] points (up to 1.4e-3 seen, ~5e-4 from 20 on).
    const F_TOL: f64 = 1e-2;

    /// Pinhole intrinsics of the synthetic camera.
    fn k() -> Matrix3<f64> {
        Matrix3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0)
    }

    fn skew(t: Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
    }

    /// A rigid motion `X ↦ R X + t` (camera frame).
    #[derive(Debug, Clone, Copy)]
    struct Motion {
        r: Rotation3<f64>,
        t: Vector3<f64>,
    }

    impl Motion {
        fn new(axis_angle: [f64; 3], t: [f64; 3]) -> Self {
            Self {
                r: Rotation3::new(Vector3::from(axis_angle)),
                t: Vector3::from(t),
            }
        }

        /// `F = K⁻ᵀ [t]ₓ R K⁻¹`, unit norm.
        fn fundamental(&self) -> Matrix3<f64> {
            let k_inv = k().try_inverse().unwrap();
            let f = k_inv.transpose() * skew(self.t) * self.r.matrix() * k_inv;
            f / f.norm()
        }
    }

    fn project(p: Vector3<f64>) -> [f32; 2] {
        let q = k() * p;
        [(q.x / q.z) as f32, (q.y / q.z) as f32]
    }

    /// Gaussian sample (Box–Muller).
    fn gauss(rng: &mut SplitMix64) -> f64 {
        let u = rng.unit().max(1e-300);
        let v = rng.unit();
        (-2.0 * u.ln()).sqrt() * (2.0 * core::f64::consts::PI * v).cos()
    }

    /// `n` points of a box-shaped cloud (`centre ± half`) seen before and after `motion`, with
    /// `noise_px` Gaussian noise at `t + 1`.
    #[expect(
        clippy::too_many_arguments,
        reason = "a test scene helper: the cloud, its motion, its noise and the two outputs"
    )]
    fn body(
        rng: &mut SplitMix64,
        n: usize,
        centre: [f64; 3],
        half: [f64; 3],
        motion: &Motion,
        noise_px: f64,
        at_t: &mut Vec<[f32; 2]>,
        at_t1: &mut Vec<[f32; 2]>,
    ) {
        let mut count = 0;
        while count < n {
            let p = Vector3::new(
                centre[0] + half[0] * (2.0 * rng.unit() - 1.0),
                centre[1] + half[1] * (2.0 * rng.unit() - 1.0),
                centre[2] + half[2] * (2.0 * rng.unit() - 1.0),
            );
            let q = motion.r * p + motion.t;
            if p.z < 0.5 || q.z < 0.5 {
                continue;
            }
            let b = project(q);
            at_t.push(project(p));
            at_t1.push([
                b[0] + (noise_px * gauss(rng)) as f32,
                b[1] + (noise_px * gauss(rng)) as f32,
            ]);
            count += 1;
        }
    }

    fn sign_aligned_diff(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
        (a - b).norm().min((a + b).norm())
    }

    /// One view's image positions.
    type Points = Vec<[f32; 2]>;

    /// Noise-free views at t and t + 1 of `n` random points (seed `seed`) under a proptest
    /// case's motion: rotation `axis_angle`, translation of length `len` along `dir`; `None`
    /// when `dir` is too short to give a direction.
    fn random_cloud(
        seed: u64,
        n: usize,
        axis_angle: [f64; 3],
        dir: [f64; 3],
        len: f64,
    ) -> Option<(Motion, Points, Points)> {
        let d = Vector3::from(dir);
        let t = (d.norm() > 0.1).then(|| d / d.norm() * len)?;
        let motion = Motion::new(axis_angle, [t.x, t.y, t.z]);
        let (a, b) = cloud(seed, n, &motion);
        Some((motion, a, b))
    }

    /// Noise-free views at t and t + 1 of `n` random points (seed `seed`) of a 3 × 2 × 3 box
    /// 4 m in front of the camera under `motion`.
    fn cloud(seed: u64, n: usize, motion: &Motion) -> (Points, Points) {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut rng = SplitMix64::new(seed);
        body(
            &mut rng,
            n,
            [0.0, 0.0, 4.0],
            [1.5, 1.0, 1.5],
            motion,
            0.0,
            &mut a,
            &mut b,
        );
        (a, b)
    }

    fn max_sampson_px(f: &Matrix3<f64>, at_t: &[[f32; 2]], at_t1: &[[f32; 2]]) -> f64 {
        at_t.iter()
            .zip(at_t1)
            .map(|(&a, &b)| sampson_distance_sq(f, a, b).sqrt())
            .fold(0.0, f64::max)
    }

    #[test]
    fn eight_point_recovers_a_known_f() {
        let motion = Motion::new([0.02, -0.05, 0.01], [0.3, 0.05, -0.1]);
        let (a, b) = cloud(1, 40, &motion);
        let f = fundamental_8point(&a, &b).unwrap();
        assert!(max_sampson_px(&f, &a, &b) < NOISE_FREE_PX);
        assert!(sign_aligned_diff(&f, &motion.fundamental()) < F_TOL);
        assert!((f.norm() - 1.0).abs() < 1e-12);
        assert!(f.determinant().abs() < 1e-12);
        // Exactly eight: the minimal solver agrees with the least-squares one.
        let g = fit_minimal(&a, &b, &[0, 1, 2, 3, 4, 5, 6, 7]).unwrap();
        let h = fundamental_8point(&a[..8], &b[..8]).unwrap();
        assert!(sign_aligned_diff(&g, &h) < 1e-6);
        assert!(sign_aligned_diff(&g, &motion.fundamental()) < F_TOL);
    }

    #[test]
    fn sampson_distance_of_a_pure_sideways_motion() {
        // K = I and t along x: epipolar lines are the image rows.
        let f = skew(Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(sampson_distance_sq(&f, [3.0, 2.0], [7.0, 2.0]), 0.0);
        // Off by 0.5 px vertically: the nearest consistent pair moves each point by 0.25 px.
        let d = sampson_distance_sq(&f, [3.0, 2.0], [7.0, 2.5]);
        assert!((d - 0.125).abs() < 1e-12);
        // Zero gradient: on the constraint 0, off it infinite.
        let zero = Matrix3::zeros();
        assert_eq!(sampson_distance_sq(&zero, [1.0, 1.0], [2.0, 2.0]), 0.0);
    }

    #[test]
    fn ransac_finds_f_among_30_percent_outliers() {
        let motion = Motion::new([0.01, 0.04, -0.02], [-0.2, 0.1, 0.05]);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut rng = SplitMix64::new(7);
        body(
            &mut rng,
            210,
            [0.0, 0.0, 4.0],
            [1.5, 1.0, 1.0],
            &motion,
            0.3,
            &mut a,
            &mut b,
        );
        let outliers = 90;
        for _ in 0..outliers {
            a.push([(640.0 * rng.unit()) as f32, (480.0 * rng.unit()) as f32]);
            b.push([(640.0 * rng.unit()) as f32, (480.0 * rng.unit()) as f32]);
        }
        let params = FundamentalParams::default();
        let mut inliers = Vec::new();
        let f = ransac_fundamental(&a, &b, &params, &mut inliers).unwrap();
        assert_eq!(inliers.len(), 300);
        let found = inliers[..210].iter().filter(|&&x| x).count();
        let false_alarms = inliers[210..].iter().filter(|&&x| x).count();
        assert!(found >= 200, "found {found} of 210 inliers");
        assert!(
            false_alarms <= 6,
            "{false_alarms} outliers taken as inliers"
        );
        // Against the truth: the noise-free correspondences fit within a fraction of a pixel.
        let (mut a0, mut b0) = (Vec::new(), Vec::new());
        body(
            &mut rng,
            100,
            [0.0, 0.0, 4.0],
            [1.5, 1.0, 1.0],
            &motion,
            0.0,
            &mut a0,
            &mut b0,
        );
        let mean = a0
            .iter()
            .zip(&b0)
            .map(|(&p, &q)| sampson_distance_sq(&f, p, q).sqrt())
            .sum::<f64>()
            / 100.0;
        assert!(
            mean < 0.3,
            "mean Sampson distance of true matches {mean} px"
        );
        // Deterministic.
        let mut again = Vec::new();
        assert_eq!(ransac_fundamental(&a, &b, &params, &mut again).unwrap(), f);
        assert_eq!(again, inliers);
    }

    /// Two rigid boxes side by side at 2 m, camera still, turning opposite ways about the
    /// optical axis while shifting right and down respectively (~11 px mean image motion): no
    /// single F explains both (the F of a motion constrains the direction of image motion, so
    /// two bodies moving along one pencil of epipolar lines would be indistinguishable).
    fn two_bodies(seed: u64, per_body: usize, gap_m: f64) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
        let mut rng = SplitMix64::new(seed);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let left = Motion::new([0.0, 0.0, 0.05], [0.05, 0.0, 0.0]);
        let right = Motion::new([0.0, 0.0, -0.05], [0.0, 0.05, 0.0]);
        let half = [0.4 - gap_m / 2.0, 0.5, 0.4];
        body(
            &mut rng,
            per_body,
            [-0.4, 0.0, 2.0],
            half,
            &left,
            0.2,
            &mut a,
            &mut b,
        );
        body(
            &mut rng,
            per_body,
            [0.4, 0.0, 2.0],
            half,
            &right,
            0.2,
            &mut a,
            &mut b,
        );
        (a, b)
    }

    /// Fraction of clustered features in their cluster's majority body, and fraction clustered.
    fn purity(labels: &[u32], truth: impl Fn(usize) -> usize, bodies: usize) -> (f64, f64) {
        let clusters = labels
            .iter()
            .filter(|&&l| l != UNCLUSTERED)
            .map(|&l| l as usize + 1)
            .max()
            .unwrap_or(0);
        let mut counts = vec![vec![0usize; bodies]; clusters];
        for (i, &l) in labels.iter().enumerate() {
            if l != UNCLUSTERED {
                counts[l as usize][truth(i)] += 1;
            }
        }
        let clustered: usize = counts.iter().flatten().sum();
        let majority: usize = counts
            .iter()
            .map(|c| c.iter().copied().max().unwrap_or(0))
            .sum();
        (
            majority as f64 / clustered.max(1) as f64,
            clustered as f64 / labels.len() as f64,
        )
    }

    #[test]
    fn jlinkage_separates_two_moving_bodies() {
        let (a, b) = two_bodies(11, 250, 0.1);
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        let mut labels = Vec::new();
        let k = jl.cluster(&a, &b, &mut labels).unwrap();
        let (pure, covered) = purity(&labels, |i| i / 250, 2);
        assert!(k >= 2);
        assert_eq!(jl.hypotheses().len(), 500);
        assert!(pure >= 0.95, "purity {pure}");
        // The two largest clusters are the two bodies, each most of its features.
        let in_label = |l: u32, body: usize| {
            labels[body * 250..(body + 1) * 250]
                .iter()
                .filter(|&&x| x == l)
                .count()
        };
        assert!(in_label(0, 0).max(in_label(0, 1)) >= 200);
        assert!(in_label(1, 0).max(in_label(1, 1)) >= 200);
        assert_ne!(
            labels[0..250].iter().filter(|&&x| x == 0).count() > 125,
            labels[250..].iter().filter(|&&x| x == 0).count() > 125
        );
        assert_eq!(
            same_motion(&labels, 0, 1) * same_motion(&labels, 0, 260),
            0.0
        );
        // The scene is a real test: the best single F leaves much of one body out.
        let mut inliers = Vec::new();
        ransac_fundamental(&a, &b, &FundamentalParams::default(), &mut inliers).unwrap();
        let explained = inliers.iter().filter(|&&x| x).count();
        assert!(explained <= 375, "one F explains {explained} of 500");
        assert!(covered >= 0.95, "clustered {covered}");
    }

    #[test]
    fn jlinkage_with_touching_bodies_and_outliers() {
        let (mut a, mut b) = two_bodies(5, 240, 0.0);
        let mut rng = SplitMix64::new(99);
        for _ in 0..20 {
            let p = [(640.0 * rng.unit()) as f32, (480.0 * rng.unit()) as f32];
            a.push(p);
            b.push([
                p[0] + (40.0 * rng.unit() - 20.0) as f32,
                p[1] + (40.0 * rng.unit() - 20.0) as f32,
            ]);
        }
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        let mut labels = Vec::new();
        jl.cluster(&a, &b, &mut labels).unwrap();
        // Outliers are their own "body" 2: clustering them with a body counts against purity.
        let (pure, covered) = purity(&labels, |i| (i / 240).min(2), 3);
        assert!(pure >= 0.95, "purity {pure}");
        assert!(covered >= 0.85, "clustered {covered}");
    }

    #[test]
    fn static_background_and_a_pushed_object() {
        // The paper's setting: the camera and the background still, one object moved.
        let mut rng = SplitMix64::new(3);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let still = Motion::new([0.0; 3], [0.0; 3]);
        body(
            &mut rng,
            300,
            [0.0, 0.0, 5.0],
            [3.0, 2.2, 1.0],
            &still,
            0.15,
            &mut a,
            &mut b,
        );
        let (background, object) = (a.len(), 150);
        let push = Motion::new([0.0, 0.0, 0.08], [0.04, 0.01, 0.0]);
        body(
            &mut rng,
            object,
            [0.2, 0.1, 3.0],
            [0.3, 0.25, 0.2],
            &push,
            0.15,
            &mut a,
            &mut b,
        );
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        let mut labels = Vec::new();
        jl.cluster(&a, &b, &mut labels).unwrap();
        let (pure, covered) = purity(&labels, |i| usize::from(i >= background), 2);
        assert!(
            pure >= 0.95 && covered >= 0.9,
            "purity {pure}, clustered {covered}"
        );
        // Without the static hypothesis, the noisy background still clusters: the F of its own
        // samples is close to skew-symmetric, which every static feature satisfies.
        let mut paper = JLinkage::new(FundamentalParams {
            static_hypothesis: false,
            ..FundamentalParams::default()
        })
        .unwrap();
        paper.cluster(&a, &b, &mut labels).unwrap();
        let (pure, covered) = purity(&labels, |i| usize::from(i >= background), 2);
        assert!(
            pure >= 0.95 && covered >= 0.9,
            "purity {pure}, clustered {covered}"
        );
    }

    #[test]
    fn exactly_static_background_needs_the_static_hypothesis() {
        // Rendered sequences track static features exactly: every background sample is
        // degenerate, so without the static hypothesis the background fits nothing. (Samples
        // that mix six or more static features with moving ones give a skew-symmetric F, which
        // the static features fit: here the object is away from the background, so none mix.)
        let mut rng = SplitMix64::new(8);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let still = Motion::new([0.0; 3], [0.0; 3]);
        body(
            &mut rng,
            200,
            [2.0, 0.0, 5.0],
            [1.0, 2.2, 1.0],
            &still,
            0.0,
            &mut a,
            &mut b,
        );
        assert!(a.iter().all(|p| p[0] > 400.0));
        let push = Motion::new([0.0, 0.03, 0.05], [0.04, 0.01, 0.0]);
        body(
            &mut rng,
            100,
            [-0.9, 0.1, 3.0],
            [0.3, 0.25, 0.2],
            &push,
            0.1,
            &mut a,
            &mut b,
        );
        assert!(a[200..].iter().all(|p| p[0] < 250.0));
        let mut labels = Vec::new();
        let mut paper = JLinkage::new(FundamentalParams {
            static_hypothesis: false,
            ..FundamentalParams::default()
        })
        .unwrap();
        paper.cluster(&a, &b, &mut labels).unwrap();
        // The background splits into many small groups (by the object hypotheses that some of
        // its features happen to fit), so most background pairs get belief 0.
        let largest = (0..200u32)
            .map(|l| labels[..200].iter().filter(|&&x| x == l).count())
            .max()
            .unwrap_or(0);
        assert!(
            largest < 100,
            "{largest} of 200 background features in one cluster"
        );
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        jl.cluster(&a, &b, &mut labels).unwrap();
        let (pure, covered) = purity(&labels, |i| usize::from(i >= 200), 2);
        assert!(
            pure >= 0.95 && covered >= 0.9,
            "purity {pure}, clustered {covered}"
        );
        // A static feature also fits any F of a translation (its own epipolar line passes
        // through it), so a few may join a slowly turning object.
        let with_first = labels[..200].iter().filter(|&&l| l == labels[0]).count();
        assert!(
            with_first >= 190,
            "{with_first} of 200 background features together"
        );
    }

    #[test]
    fn all_static_is_one_cluster_or_no_motion() {
        let pts: Vec<[f32; 2]> = (0..50)
            .map(|i| {
                [
                    (i % 10) as f32 * 30.0,
                    (i / 10) as f32 * 25.0 + (i % 3) as f32,
                ]
            })
            .collect();
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        let mut labels = Vec::new();
        assert_eq!(jl.cluster(&pts, &pts, &mut labels).unwrap(), 1);
        assert!(labels.iter().all(|&l| l == 0));
        assert_eq!(
            fundamental_8point(&pts, &pts),
            Err(FundamentalError::NoMotion)
        );
        let mut inliers = vec![true];
        assert_eq!(
            ransac_fundamental(&pts, &pts, &FundamentalParams::default(), &mut inliers),
            Err(FundamentalError::NoMotion)
        );
        assert!(inliers.is_empty());
        let mut paper = JLinkage::new(FundamentalParams {
            static_hypothesis: false,
            ..FundamentalParams::default()
        })
        .unwrap();
        assert_eq!(
            paper.cluster(&pts, &pts, &mut labels),
            Err(FundamentalError::NoMotion)
        );
        assert!(labels.is_empty());
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let seven = [[1.0f32, 2.0]; 7];
        assert_eq!(
            fundamental_8point(&seven, &seven),
            Err(FundamentalError::NotEnoughPoints { needed: 8, got: 7 })
        );
        let ten: Vec<[f32; 2]> = (0..10).map(|i| [i as f32 * 7.0, (i * i) as f32]).collect();
        let moved: Vec<[f32; 2]> = ten
            .iter()
            .map(|p| [p[0] + 1.0, p[1] * 1.01 + 2.0])
            .collect();
        assert_eq!(
            fundamental_8point(&ten, &moved[..9]),
            Err(FundamentalError::LengthMismatch { at_t: 10, at_t1: 9 })
        );
        let mut nan = moved.clone();
        nan[4][0] = f32::NAN;
        assert_eq!(
            fundamental_8point(&ten, &nan),
            Err(FundamentalError::NonFinite { index: 4, frame: 1 })
        );
        // All at one spot at t.
        let spot = [[5.0f32, 5.0]; 10];
        assert_eq!(
            fundamental_8point(&spot, &moved),
            Err(FundamentalError::Degenerate)
        );
        // Collinear in both views.
        let line: Vec<[f32; 2]> = (0..12)
            .map(|i| [i as f32 * 10.0, i as f32 * 5.0 + 3.0])
            .collect();
        let line1: Vec<[f32; 2]> = line
            .iter()
            .map(|p| [p[0] * 1.1 + 4.0, p[1] * 1.1 + 2.0])
            .collect();
        assert_eq!(
            fundamental_8point(&line, &line1),
            Err(FundamentalError::Degenerate)
        );
        let mut inliers = Vec::new();
        assert_eq!(
            ransac_fundamental(&line, &line1, &FundamentalParams::default(), &mut inliers),
            Err(FundamentalError::NoHypothesis)
        );
        let mut jl = JLinkage::new(FundamentalParams {
            static_hypothesis: false,
            ..FundamentalParams::default()
        })
        .unwrap();
        let mut labels = Vec::new();
        assert_eq!(
            jl.cluster(&line, &line1, &mut labels),
            Err(FundamentalError::NoHypothesis)
        );
        // With the static hypothesis, nothing is static here: every feature is unclustered.
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        assert_eq!(jl.cluster(&line, &line1, &mut labels), Ok(0));
        assert!(labels.iter().all(|&l| l == UNCLUSTERED));
        assert_eq!(same_motion(&labels, 0, 1), 0.0);
        assert_eq!(
            jl.cluster(&seven, &seven, &mut labels),
            Err(FundamentalError::NotEnoughPoints { needed: 8, got: 7 })
        );
    }

    #[test]
    fn bad_params_are_rejected() {
        let ok = FundamentalParams::default();
        for (params, field) in [
            (
                FundamentalParams {
                    hypotheses: 0,
                    ..ok
                },
                "hypotheses",
            ),
            (
                FundamentalParams {
                    inlier_px: 0.0,
                    ..ok
                },
                "inlier_px",
            ),
            (
                FundamentalParams {
                    inlier_px: f64::NAN,
                    ..ok
                },
                "inlier_px",
            ),
            (
                FundamentalParams {
                    min_cluster: 0,
                    ..ok
                },
                "min_cluster",
            ),
            (
                FundamentalParams {
                    confidence: 1.0,
                    ..ok
                },
                "confidence",
            ),
            (
                FundamentalParams {
                    sample_sigma_px: -1.0,
                    ..ok
                },
                "sample_sigma_px",
            ),
        ] {
            assert_eq!(
                JLinkage::new(params).err(),
                Some(FundamentalError::BadParams { field })
            );
        }
    }

    #[test]
    fn jlinkage_is_deterministic_and_reusable() {
        let (a, b) = two_bodies(21, 120, 0.1);
        let mut jl = JLinkage::new(FundamentalParams::default()).unwrap();
        let (mut first, mut second) = (Vec::new(), Vec::new());
        let k = jl.cluster(&a, &b, &mut first).unwrap();
        // A different input in between, then the first again.
        jl.cluster(&a[..60], &b[..60], &mut second).unwrap();
        assert_eq!(jl.cluster(&a, &b, &mut second).unwrap(), k);
        assert_eq!(first, second);
    }

    #[test]
    fn same_motion_beliefs() {
        let labels = [0, 0, 1, UNCLUSTERED, UNCLUSTERED];
        assert_eq!(same_motion(&labels, 0, 1), 1.0);
        assert_eq!(same_motion(&labels, 0, 2), 0.0);
        assert_eq!(same_motion(&labels, 3, 4), 0.0);
        assert_eq!(same_motion(&labels, 3, 3), 0.0);
        assert_eq!(same_motion(&labels, 0, 9), 0.0);
    }

    #[test]
    fn rng_is_uniform_enough() {
        let mut rng = SplitMix64::new(0);
        let mut counts = [0usize; 10];
        for _ in 0..10_000 {
            counts[rng.below(10)] += 1;
        }
        assert!(
            counts.iter().all(|&c| (900..1100).contains(&c)),
            "{counts:?}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Noise-free views of a random cloud under a random pose: 8-point recovers the true F.
        #[test]
        fn eight_point_recovers_random_poses(
            seed in any::<u64>(),
            n in NEAR_MINIMAL_N..80,
            axis_angle in prop::array::uniform3(-0.2f64..0.2),
            dir in prop::array::uniform3(-1.0f64..1.0),
            len in 0.1f64..0.5,
        ) {
            let cloud = random_cloud(seed, n, axis_angle, dir, len);
            prop_assume!(cloud.is_some());
            let (motion, a, b) = cloud.unwrap();
            let f = fundamental_8point(&a, &b).unwrap();
            prop_assert!(max_sampson_px(&f, &a, &b) < NOISE_FREE_PX,
                "sampson {} px (true F: {} px)", max_sampson_px(&f, &a, &b),
                max_sampson_px(&motion.fundamental(), &a, &b));
            prop_assert!(sign_aligned_diff(&f, &motion.fundamental()) < F_TOL,
                "diff {}", sign_aligned_diff(&f, &motion.fundamental()));
        }

        /// Near-minimal noise-free clouds (9 to 11 points): the F found passes through every
        /// correspondence, or the system is called degenerate. Not that it is the true F, and
        /// not for exactly 8 points: an ill-conditioned 8-point cloud leaves a near
        /// one-parameter family of F through its points (one 0.28 from the true F fitted them
        /// all), and the rank-2 projection then moves the answer off them (0.21 px seen) —
        /// harmless inside RANSAC, where such a hypothesis just scores few inliers.
        #[test]
        fn eight_point_fits_near_minimal_clouds(
            seed in any::<u64>(),
            n in MIN_POINTS + 1..NEAR_MINIMAL_N,
            axis_angle in prop::array::uniform3(-0.2f64..0.2),
            dir in prop::array::uniform3(-1.0f64..1.0),
            len in 0.1f64..0.5,
        ) {
            let cloud = random_cloud(seed, n, axis_angle, dir, len);
            prop_assume!(cloud.is_some());
            let (motion, a, b) = cloud.unwrap();
            match fundamental_8point(&a, &b) {
                Ok(f) => prop_assert!(max_sampson_px(&f, &a, &b) < NEAR_MINIMAL_PX,
                    "sampson {} px (true F: {} px)", max_sampson_px(&f, &a, &b),
                    max_sampson_px(&motion.fundamental(), &a, &b)),
                Err(FundamentalError::Degenerate) => {}
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }
}
