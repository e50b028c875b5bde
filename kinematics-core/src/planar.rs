//! Planar kinematic chains from 2-D feature tracks (Katz & Brock, paper 003).
//!
//! A tool lies on a table under a camera; something pushes it, and features selected *before*
//! the push are tracked through it. Two features on one rigid link keep their distance; two
//! features on links that turn relative to each other do not. [`extract`] turns that into a
//! model of the planar chain:
//!
//! 1. **Graph.** One node per feature track; an edge joins two features when their distance
//!    varies over the interaction by at most
//!    `distance_tolerance_px + relative_tolerance · d₀` (`d₀`: their distance in the first
//!    frame); [`constant_distance_graph`]. The absolute term is the tracker's noise, the small
//!    relative one the change of image scale when a part moves towards or away from a tilted
//!    camera. Both are in [`PlanarParams`], scaled to the image by [`PlanarParams::for_image`].
//! 2. **Links.** HCS (recursive Stoer–Wagner minimum cuts, [`crate::graph::hcs`]) splits the
//!    graph into highly connected pieces. Two departures from the paper's unit-weight graph make
//!    the cuts fall between links: each edge is weighted by the overlap of its ends'
//!    neighbourhoods ([`neighbourhood_weights`]), so that a joint feature, which keeps its
//!    distance to two links, is held to each by half-weight edges and cutting the links apart is
//!    cheaper than peeling features off one by one; and pieces whose fitted image motion
//!    ([`fit_motion`]) explains both are merged, because a link seen by a tilted camera changes
//!    the image length of its long segments as it turns (by up to ~8 % for 40° at 30° tilt) and
//!    its graph falls apart into local pieces. Each link's motion is affine per frame (the image
//!    of a rigid motion on a plane seen by a tilted camera, to first order; rigid when the link's
//!    features are nearly collinear); features it misses by more than `outlier_px` are dropped,
//!    features in no piece join the link whose motion explains them, and links smaller than
//!    `min_link_features` are dropped (the paper's small components: a feature that jumped keeps
//!    no edges).
//! 3. **Joints.** As in the paper, joint features are features that belong to two links: here,
//!    tracks that both links' motions explain to `distance_tolerance_px` (for rigid motions, the
//!    features whose distances to both links' features stay constant). The joint is refined as
//!    the point whose distance to the features of both links stays constant: a point keeps its
//!    distances to a rigid link only if it moves with it, so it is the point that both links'
//!    motions carry to the same place in every frame, found by linear least squares
//!    ([`fixed_point`]). A link pair with no shared feature (none happened to sit on the pivot)
//!    is still joined when that point lies within `joint_reach_px` of both links. A pair is
//!    joined only when it turned relative to itself by `min_joint_rotation_deg` and the point
//!    explains its relative motion to `max_joint_residual_px`, so links that are not neighbours
//!    in a chain (their relative motion turns about two pivots) are not.
//! 4. **Geometry.** The convex hull of each link's features ([`convex_hull`]), the link length
//!    (the farthest feature from the joint, the paper's definition), and the angle between two
//!    joined links in every frame: between the directions from the joint to each link's farthest
//!    feature, both carried by the links' fitted motions.
//!
//! Positions are image pixels, `u` right and `v` down; hulls, joints and lengths are given in the
//! first frame, the pose before the interaction.
//!
//! # Example
//!
//! ```
//! use kinematics_core::planar::{extract, PlanarParams, Tracks};
//!
//! // A fixed bar and a bar turning 40° about the pivot (100, 100): features in two rows 6 px
//! // apart and one at each tip, on the centre line.
//! let frames = 20;
//! let mut positions = Vec::new();
//! for k in 0..9 {
//!     let r = 10.0 + 15.0 * k as f64;
//!     let sides: &[f64] = if k < 8 { &[-3.0, 3.0] } else { &[0.0] };
//!     for &side in sides {
//!         positions.extend((0..frames).map(|_| [100.0 - r, 100.0 + side]));
//!         positions.extend((0..frames).map(|t| {
//!             let a = (40.0f64 * t as f64 / (frames - 1) as f64).to_radians();
//!             [100.0 + r * a.cos() - side * a.sin(), 100.0 + r * a.sin() + side * a.cos()]
//!         }));
//!     }
//! }
//! let tracks = Tracks::new(&positions, frames)?;
//! let model = extract(&tracks, &PlanarParams::default())?;
//! assert_eq!(model.links.len(), 2);
//! let joint = &model.joints[0];
//! assert!((joint.position[0] - 100.0).abs() < 1e-6 && (joint.position[1] - 100.0).abs() < 1e-6);
//! assert!((joint.lengths_px[0] - 130.0).abs() < 1e-6);
//! // Straight at first; the links close by the 40° the second one turned.
//! assert!((joint.angle_deg(0) - 180.0).abs() < 1e-6);
//! assert!((joint.angle_deg(frames - 1) - 140.0).abs() < 1e-6);
//! # Ok::<(), kinematics_core::planar::PlanarError>(())
//! ```

use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

use crate::graph::{hcs, Graph, GraphError, HcsParams};
use crate::math;
use crate::math::SplitMix64;

/// Image diagonal (px) at which the defaults of [`PlanarParams`] hold: 640×480, the paper's
/// camera. [`PlanarParams::for_image`] scales the pixel thresholds from it.
pub const REFERENCE_DIAGONAL_PX: f64 = 800.0;

/// Parameters of [`extract`]. Pixel values hold at [`REFERENCE_DIAGONAL_PX`]; use
/// [`PlanarParams::for_image`] for another image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarParams {
    /// Absolute part of the edge threshold: how much the distance between two features of one
    /// link may vary over the interaction, px (default 2.0: several times KLT's drift over a few
    /// hundred frames on a textured tool).
    pub distance_tolerance_px: f64,
    /// Relative part of the edge threshold, a fraction of the features' first-frame distance
    /// (default 0.02: a part moving 3 cm along the view of a camera 0.6 m away tilted 30°
    /// changes its image scale by ~2.5 %). Larger values join features near a pivot to the far
    /// features of the other link, whose distance changes little in proportion.
    pub relative_tolerance: f64,
    /// Smallest link, in features; smaller highly connected parts are dropped as tracking errors
    /// (default 6).
    pub min_link_features: usize,
    /// HCS connectivity factor on the weighted graph ([`HcsParams::connectivity`]; default 1.0,
    /// Hartuv & Shamir's rule).
    pub connectivity: f64,
    /// Smallest HCS piece, in features (default 3, [`HcsParams::min_cluster_size`]); pieces are
    /// merged into links by their motion.
    pub min_piece_features: usize,
    /// The interaction must move some feature at least this far from its first position, px
    /// (default 3.0); otherwise [`PlanarError::NoMotion`]. A link whose features all moved less
    /// is reported as static.
    pub min_motion_px: f64,
    /// Two links are candidates for a joint when they turn relative to each other by at least
    /// this much in some frame, degrees (default 5).
    pub min_joint_rotation_deg: f64,
    /// A joint must explain the two links' relative motion: the RMS distance between where the
    /// two links carry the joint point, over the frames in which they turned relative to each
    /// other, is at most this, px (default 2.0).
    pub max_joint_residual_px: f64,
    /// A joint without a shared feature must lie within this distance of a feature of each link,
    /// px (default 20).
    pub joint_reach_px: f64,
    /// A link's feature is dropped when its link's fitted motion misses it by more than this in
    /// some frame, px (default 4.0): a corner formed by two overlapping links' edges slides as
    /// they turn and belongs to neither.
    pub outlier_px: f64,
}

impl Default for PlanarParams {
    fn default() -> Self {
        Self {
            distance_tolerance_px: 2.0,
            relative_tolerance: 0.02,
            min_link_features: 6,
            connectivity: 1.0,
            min_piece_features: 3,
            min_motion_px: 3.0,
            min_joint_rotation_deg: 5.0,
            max_joint_residual_px: 2.0,
            joint_reach_px: 20.0,
            outlier_px: 4.0,
        }
    }
}

impl PlanarParams {
    /// The defaults with every pixel threshold scaled by the image diagonal over
    /// [`REFERENCE_DIAGONAL_PX`] (a 1280×960 image doubles them).
    #[must_use]
    pub fn for_image(width: usize, height: usize) -> Self {
        let (w, h) = (width as f64, height as f64);
        let s = math::sqrt(w * w + h * h) / REFERENCE_DIAGONAL_PX;
        let d = Self::default();
        Self {
            distance_tolerance_px: d.distance_tolerance_px * s,
            min_motion_px: d.min_motion_px * s,
            max_joint_residual_px: d.max_joint_residual_px * s,
            joint_reach_px: d.joint_reach_px * s,
            outlier_px: d.outlier_px * s,
            ..d
        }
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`PlanarError::InvalidParam`] naming the first field that is NaN, infinite or negative
    /// (or, for `min_link_features` and `min_piece_features`, below 2).
    pub fn validate(&self) -> Result<(), PlanarError> {
        let fields = [
            ("distance_tolerance_px", self.distance_tolerance_px),
            ("relative_tolerance", self.relative_tolerance),
            ("connectivity", self.connectivity),
            ("min_motion_px", self.min_motion_px),
            ("min_joint_rotation_deg", self.min_joint_rotation_deg),
            ("max_joint_residual_px", self.max_joint_residual_px),
            ("joint_reach_px", self.joint_reach_px),
            ("outlier_px", self.outlier_px),
        ];
        for (name, value) in fields {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PlanarError::InvalidParam { name });
            }
        }
        if self.min_link_features < 2 {
            return Err(PlanarError::InvalidParam {
                name: "min_link_features",
            });
        }
        if self.min_piece_features < 2 {
            return Err(PlanarError::InvalidParam {
                name: "min_piece_features",
            });
        }
        Ok(())
    }
}

/// Errors of [`Tracks::new`] and [`extract`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PlanarError {
    /// Fewer than two frames: there is no interaction to learn from.
    TooFewFrames {
        /// Frames given.
        frames: usize,
    },
    /// The position buffer is not a whole number of tracks of `frames` positions.
    LengthMismatch {
        /// Positions given.
        len: usize,
        /// Frames per track.
        frames: usize,
    },
    /// A position is NaN or infinite (a lost feature must be left out, not passed as NaN).
    NonFinite {
        /// Track index.
        feature: usize,
        /// Frame index.
        frame: usize,
    },
    /// Fewer features than the smallest link.
    TooFewFeatures {
        /// Tracks given (or left in links).
        features: usize,
        /// Features needed.
        needed: usize,
    },
    /// No feature moved `min_motion_px`: everything is static.
    NoMotion {
        /// Largest displacement of any feature from its first position, px.
        largest_px: f64,
    },
    /// No highly connected part reached `min_link_features` (the tracks are noise).
    NoLinks {
        /// Tracks given.
        features: usize,
    },
    /// A parameter is out of range.
    InvalidParam {
        /// The field of [`PlanarParams`].
        name: &'static str,
    },
    /// The graph step failed.
    Graph(GraphError),
}

impl fmt::Display for PlanarError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::TooFewFrames { frames } => {
                write!(f, "{frames} frames: an interaction needs at least 2")
            }
            Self::LengthMismatch { len, frames } => write!(
                f,
                "{len} positions are not a whole number of tracks of {frames} frames"
            ),
            Self::NonFinite { feature, frame } => {
                write!(f, "track {feature} is not finite in frame {frame}")
            }
            Self::TooFewFeatures { features, needed } => write!(
                f,
                "{features} feature tracks; at least {needed} are needed for a link"
            ),
            Self::NoMotion { largest_px } => write!(
                f,
                "nothing moved: the largest feature displacement is {largest_px:.2} px"
            ),
            Self::NoLinks { features } => write!(
                f,
                "no rigid link among {features} feature tracks (their distances never stay constant)"
            ),
            Self::InvalidParam { name } => write!(f, "planar parameter {name} is out of range"),
            Self::Graph(e) => write!(f, "graph: {e}"),
        }
    }
}

impl core::error::Error for PlanarError {}

impl From<GraphError> for PlanarError {
    fn from(e: GraphError) -> Self {
        Self::Graph(e)
    }
}

/// Feature tracks over an interaction: `features × frames` image positions, track-major (track
/// `i`'s position in frame `t` is `positions[i * frames + t]`), all finite.
#[derive(Debug, Clone, Copy)]
pub struct Tracks<'a> {
    positions: &'a [[f64; 2]],
    frames: usize,
}

impl<'a> Tracks<'a> {
    /// Checks and wraps the buffer.
    ///
    /// # Errors
    /// [`PlanarError::TooFewFrames`], [`PlanarError::LengthMismatch`],
    /// [`PlanarError::NonFinite`].
    pub fn new(positions: &'a [[f64; 2]], frames: usize) -> Result<Self, PlanarError> {
        if frames < 2 {
            return Err(PlanarError::TooFewFrames { frames });
        }
        if !positions.len().is_multiple_of(frames) {
            return Err(PlanarError::LengthMismatch {
                len: positions.len(),
                frames,
            });
        }
        if let Some(k) = positions
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(PlanarError::NonFinite {
                feature: k / frames,
                frame: k % frames,
            });
        }
        Ok(Self { positions, frames })
    }

    /// Frames per track.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of tracks.
    #[must_use]
    pub fn len(&self) -> usize {
        self.positions.len() / self.frames
    }

    /// Whether there is no track.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Track `i`, one position per frame.
    ///
    /// # Panics
    /// If `i >= self.len()`.
    #[must_use]
    pub fn track(&self, i: usize) -> &'a [[f64; 2]] {
        &self.positions[i * self.frames..(i + 1) * self.frames]
    }
}

/// A 2-D affine map `x ↦ m x + t` (`m` row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine2 {
    /// Linear part, row-major.
    pub m: [[f64; 2]; 2],
    /// Translation.
    pub t: [f64; 2],
}

impl Affine2 {
    /// The identity.
    pub const IDENTITY: Self = Self {
        m: [[1.0, 0.0], [0.0, 1.0]],
        t: [0.0, 0.0],
    };

    /// The rotation by `angle_rad` about `centre`.
    #[must_use]
    pub fn rotation_about(centre: [f64; 2], angle_rad: f64) -> Self {
        let (s, c) = (math::sin(angle_rad), math::cos(angle_rad));
        let m = [[c, -s], [s, c]];
        let t = [
            centre[0] - (c * centre[0] - s * centre[1]),
            centre[1] - (s * centre[0] + c * centre[1]),
        ];
        Self { m, t }
    }

    /// `self · other` (apply `other` first).
    #[must_use]
    pub fn compose(&self, other: &Self) -> Self {
        let a = &self.m;
        let b = &other.m;
        Self {
            m: [
                [
                    a[0][0] * b[0][0] + a[0][1] * b[1][0],
                    a[0][0] * b[0][1] + a[0][1] * b[1][1],
                ],
                [
                    a[1][0] * b[0][0] + a[1][1] * b[1][0],
                    a[1][0] * b[0][1] + a[1][1] * b[1][1],
                ],
            ],
            t: self.apply(other.t),
        }
    }

    /// The image of `p`.
    #[inline]
    #[must_use]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.m[0][0] * p[0] + self.m[0][1] * p[1] + self.t[0],
            self.m[1][0] * p[0] + self.m[1][1] * p[1] + self.t[1],
        ]
    }

    /// The rotation angle of the linear part (that of its closest rotation), radians in
    /// `(-π, π]`; positive turns `u` towards `v`.
    #[inline]
    #[must_use]
    pub fn angle_rad(&self) -> f64 {
        math::atan2(self.m[1][0] - self.m[0][1], self.m[0][0] + self.m[1][1])
    }
}

/// Point sets whose second moment has its smallest eigenvalue below this, px², get a rigid fit in
/// [`fit_affine`] instead of an affine one: an affine map is not determined by nearly collinear
/// points.
pub const MIN_AFFINE_SPREAD_PX2: f64 = 4.0;

/// Least-squares motion carrying `from[i]` to `to[i]`: affine, or rigid (rotation and
/// translation, Procrustes) when the points' spread across their main direction is below
/// [`MIN_AFFINE_SPREAD_PX2`]. `None` for fewer than two points, different lengths or points that
/// all coincide.
#[must_use]
pub fn fit_affine(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Affine2> {
    let n = from.len();
    if n < 2 || to.len() != n {
        return None;
    }
    let inv_n = 1.0 / n as f64;
    let mean = |pts: &[[f64; 2]]| {
        let s = pts
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] * inv_n, s[1] * inv_n]
    };
    let (cf, ct) = (mean(from), mean(to));
    // s = Σ x xᵀ, c = Σ y xᵀ over centred points.
    let (mut s, mut c) = ([[0.0f64; 2]; 2], [[0.0f64; 2]; 2]);
    for (p, q) in from.iter().zip(to) {
        let x = [p[0] - cf[0], p[1] - cf[1]];
        let y = [q[0] - ct[0], q[1] - ct[1]];
        for r in 0..2 {
            for k in 0..2 {
                s[r][k] += x[r] * x[k];
                c[r][k] += y[r] * x[k];
            }
        }
    }
    let trace = s[0][0] + s[1][1];
    if trace <= 0.0 {
        return None;
    }
    let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
    let half = 0.5 * trace;
    let min_eig = half - math::sqrt((half * half - det).max(0.0));
    let m = if min_eig * inv_n >= MIN_AFFINE_SPREAD_PX2 {
        // m = c s⁻¹.
        let inv = [
            [s[1][1] / det, -s[0][1] / det],
            [-s[1][0] / det, s[0][0] / det],
        ];
        [
            [
                c[0][0] * inv[0][0] + c[0][1] * inv[1][0],
                c[0][0] * inv[0][1] + c[0][1] * inv[1][1],
            ],
            [
                c[1][0] * inv[0][0] + c[1][1] * inv[1][0],
                c[1][0] * inv[0][1] + c[1][1] * inv[1][1],
            ],
        ]
    } else {
        // Procrustes: Σ dot and Σ cross of the centred pairs give the angle.
        let dot = c[0][0] + c[1][1];
        let cross = c[1][0] - c[0][1];
        let a = math::atan2(cross, dot);
        let (sn, cs) = (math::sin(a), math::cos(a));
        [[cs, -sn], [sn, cs]]
    };
    let t = [
        ct[0] - (m[0][0] * cf[0] + m[0][1] * cf[1]),
        ct[1] - (m[1][0] * cf[0] + m[1][1] * cf[1]),
    ];
    Some(Affine2 { m, t })
}

/// A plane projective map `x ↦ π(h · [x, 1])` (`h` row-major, `π` the division by the third
/// coordinate): the image motion of a rigid link on a plane seen by a pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homography {
    /// The 3×3 matrix, row-major, scaled so that `h[2][2] = 1` when it is not 0.
    pub h: [[f64; 3]; 3],
}

impl From<Affine2> for Homography {
    fn from(a: Affine2) -> Self {
        Self {
            h: [
                [a.m[0][0], a.m[0][1], a.t[0]],
                [a.m[1][0], a.m[1][1], a.t[1]],
                [0.0, 0.0, 1.0],
            ],
        }
    }
}

impl Homography {
    /// The image of `p`; infinite where `p` maps to the line at infinity.
    #[inline]
    #[must_use]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let h = &self.h;
        let w = h[2][0] * p[0] + h[2][1] * p[1] + h[2][2];
        if math::abs(w) <= f64::EPSILON || w.is_nan() {
            return [f64::INFINITY; 2];
        }
        [
            (h[0][0] * p[0] + h[0][1] * p[1] + h[0][2]) / w,
            (h[1][0] * p[0] + h[1][1] * p[1] + h[1][2]) / w,
        ]
    }

    /// The affine map that agrees with this one to first order at `p`.
    #[must_use]
    pub fn affine_at(&self, p: [f64; 2]) -> Affine2 {
        let h = &self.h;
        let w = h[2][0] * p[0] + h[2][1] * p[1] + h[2][2];
        let q = self.apply(p);
        // d π(h x) = (h₂ₓ − q h₃ₓ) / w for the first two rows.
        let m = [
            [
                (h[0][0] - q[0] * h[2][0]) / w,
                (h[0][1] - q[0] * h[2][1]) / w,
            ],
            [
                (h[1][0] - q[1] * h[2][0]) / w,
                (h[1][1] - q[1] * h[2][1]) / w,
            ],
        ];
        let t = [
            q[0] - (m[0][0] * p[0] + m[0][1] * p[1]),
            q[1] - (m[1][0] * p[0] + m[1][1] * p[1]),
        ];
        Affine2 { m, t }
    }
}

/// Point sets whose second moment has its smallest eigenvalue below this, px², or with fewer than
/// [`MIN_HOMOGRAPHY_POINTS`] points, get an affine (or rigid) fit in [`fit_motion`]: the
/// perspective part of a homography is not determined by a thin strip of points.
pub const MIN_HOMOGRAPHY_SPREAD_PX2: f64 = 25.0;
/// Fewest points for a homography fit in [`fit_motion`] (four determine one; more average noise).
pub const MIN_HOMOGRAPHY_POINTS: usize = 6;

/// Least-squares image motion carrying `from[i]` to `to[i]`: a homography (normalised DLT,
/// Hartley & Zisserman alg. 4.2) when the points allow ([`MIN_HOMOGRAPHY_POINTS`],
/// [`MIN_HOMOGRAPHY_SPREAD_PX2`]), else [`fit_affine`]'s affine or rigid map. A rigid link on
/// the table moves in the image by a homography for any camera, by a rotation and translation
/// for one looking straight down. `None` as for [`fit_affine`].
#[must_use]
pub fn fit_motion(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Homography> {
    let affine = Homography::from(fit_affine(from, to)?);
    let n = from.len();
    if n < MIN_HOMOGRAPHY_POINTS || min_spread(from) < MIN_HOMOGRAPHY_SPREAD_PX2 {
        return Some(affine);
    }
    Some(fit_homography(from, to).unwrap_or(affine))
}

/// Smallest eigenvalue of the points' covariance, px².
fn min_spread(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len() as f64;
    let c = pts
        .iter()
        .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    let c = [c[0] / n, c[1] / n];
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (x, y) = (p[0] - c[0], p[1] - c[1]);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    let (sxx, sxy, syy) = (sxx / n, sxy / n, syy / n);
    let half = 0.5 * (sxx + syy);
    half - math::sqrt((half * half - (sxx * syy - sxy * sxy)).max(0.0))
}

/// Similarity `[s, 0, −s cx; 0, s, −s cy; 0, 0, 1]` taking the points' centroid to 0 and their
/// mean distance from it to √2.
fn normalising(pts: &[[f64; 2]]) -> Option<[[f64; 3]; 3]> {
    let n = pts.len() as f64;
    let c = pts
        .iter()
        .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
    let c = [c[0] / n, c[1] / n];
    let mean = pts.iter().map(|p| dist(*p, c)).sum::<f64>() / n;
    if !(mean > 0.0 && mean.is_finite()) {
        return None;
    }
    let s = core::f64::consts::SQRT_2 / mean;
    Some([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    out
}

/// Normalised DLT; `None` when the null space is not one-dimensional or the result degenerate.
fn fit_homography(from: &[[f64; 2]], to: &[[f64; 2]]) -> Option<Homography> {
    let tf = normalising(from)?;
    let tt = normalising(to)?;
    let norm =
        |t: &[[f64; 3]; 3], p: [f64; 2]| [t[0][0] * p[0] + t[0][2], t[1][1] * p[1] + t[1][2]];
    let mut ata = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    for (p, q) in from.iter().zip(to) {
        let (x, y) = {
            let a = norm(&tf, *p);
            (a[0], a[1])
        };
        let (u, v) = {
            let b = norm(&tt, *q);
            (b[0], b[1])
        };
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for r in &rows {
            for i in 0..9 {
                for j in 0..9 {
                    ata[(i, j)] += r[i] * r[j];
                }
            }
        }
    }
    let eig = nalgebra::SymmetricEigen::new(ata);
    let mut order = [0usize, 1, 2, 3, 4, 5, 6, 7, 8];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // A second (near-)zero eigenvalue: the points do not determine the map.
    let scale = eig.eigenvalues[order[8]].max(f64::MIN_POSITIVE);
    if eig.eigenvalues[order[1]] <= 1e-12 * scale {
        return None;
    }
    let v = eig.eigenvectors.column(order[0]);
    let hn = [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]];
    // h = tt⁻¹ · hn · tf.
    let s = tt[0][0];
    let tt_inv = [
        [1.0 / s, 0.0, -tt[0][2] / s],
        [0.0, 1.0 / s, -tt[1][2] / s],
        [0.0, 0.0, 1.0],
    ];
    let mut h = mul3(&tt_inv, &mul3(&hn, &tf));
    let w = h[2][2];
    if !(math::abs(w) > f64::EPSILON && h.iter().flatten().all(|x| x.is_finite())) {
        return None;
    }
    h.iter_mut().flatten().for_each(|x| *x /= w);
    Some(Homography { h })
}

/// Gauss–Newton iterations of [`fixed_point`] at most.
const FIXED_POINT_ITERATIONS: usize = 20;
/// [`fixed_point`] stops when a step is shorter than this, px.
const FIXED_POINT_STEP_PX: f64 = 1e-9;
/// Central-difference step of [`fixed_point`]'s Jacobian, px.
const FIXED_POINT_DIFF_PX: f64 = 1e-3;

/// The joint point of two links: the point `p` (first-frame coordinates) that the two links'
/// motions carry to the same place in every frame, `a[t](p) = b[t](p)`, in the least-squares
/// sense over the frames (linear least squares on the motions' affine parts, then Gauss–Newton on
/// the homographies), with the RMS distance `|a[t](p) − b[t](p)|` over the frames in which the
/// links turned relative to each other by at least `min_rotation_rad` (px).
///
/// For rigid motions this is the point at constant distance to the features of both links (a
/// point keeps its distances to two or more features of a rigid link only if it moves with it),
/// the paper's refinement of a joint. `None` when the slices differ in length or the links never
/// turned relative to each other by `min_rotation_rad`: then there is no such point, or every
/// point is one.
#[must_use]
pub fn fixed_point(
    a: &[Homography],
    b: &[Homography],
    min_rotation_rad: f64,
) -> Option<([f64; 2], f64)> {
    if a.len() != b.len() {
        return None;
    }
    let affine = |h: &Homography| h.affine_at([0.0, 0.0]);
    // Linear start: normal equations Σ dᵀd p = Σ dᵀe with d = a.m − b.m, e = b.t − a.t, for
    // the affine parts (exact when the motions are affine).
    let mut n = [[0.0f64; 2]; 2];
    let mut r = [0.0f64; 2];
    let mut turned = 0usize;
    for (ha, hb) in a.iter().zip(b) {
        let (ma, mb) = (affine(ha), affine(hb));
        if math::abs(relative_angle(&ma, &mb)) >= min_rotation_rad {
            turned += 1;
        }
        let d = [
            [ma.m[0][0] - mb.m[0][0], ma.m[0][1] - mb.m[0][1]],
            [ma.m[1][0] - mb.m[1][0], ma.m[1][1] - mb.m[1][1]],
        ];
        let e = [mb.t[0] - ma.t[0], mb.t[1] - ma.t[1]];
        for i in 0..2 {
            for j in 0..2 {
                n[i][j] += d[0][i] * d[0][j] + d[1][i] * d[1][j];
            }
            r[i] += d[0][i] * e[0] + d[1][i] * e[1];
        }
    }
    if turned == 0 {
        return None;
    }
    let solve = |n: &[[f64; 2]; 2], r: &[f64; 2]| -> Option<[f64; 2]> {
        let det = n[0][0] * n[1][1] - n[0][1] * n[1][0];
        let trace = n[0][0] + n[1][1];
        // The frames that turned give `n` at least (2 − 2 cos θ) I each (rigid case): far from 0.
        (det.is_finite() && det > f64::EPSILON * trace * trace).then(|| {
            [
                (n[1][1] * r[0] - n[0][1] * r[1]) / det,
                (n[0][0] * r[1] - n[1][0] * r[0]) / det,
            ]
        })
    };
    let mut p = solve(&n, &r)?;
    let gap = |p: [f64; 2], ha: &Homography, hb: &Homography| {
        let (qa, qb) = (ha.apply(p), hb.apply(p));
        [qa[0] - qb[0], qa[1] - qb[1]]
    };
    for _ in 0..FIXED_POINT_ITERATIONS {
        let mut jtj = [[0.0f64; 2]; 2];
        let mut jte = [0.0f64; 2];
        for (ha, hb) in a.iter().zip(b) {
            let e = gap(p, ha, hb);
            let mut jac = [[0.0f64; 2]; 2];
            for k in 0..2 {
                let (mut lo, mut hi) = (p, p);
                lo[k] -= FIXED_POINT_DIFF_PX;
                hi[k] += FIXED_POINT_DIFF_PX;
                let (el, eh) = (gap(lo, ha, hb), gap(hi, ha, hb));
                for i in 0..2 {
                    jac[i][k] = (eh[i] - el[i]) / (2.0 * FIXED_POINT_DIFF_PX);
                }
            }
            for i in 0..2 {
                for j in 0..2 {
                    jtj[i][j] += jac[0][i] * jac[0][j] + jac[1][i] * jac[1][j];
                }
                jte[i] -= jac[0][i] * e[0] + jac[1][i] * e[1];
            }
        }
        let Some(step) = solve(&jtj, &jte) else { break };
        if !(step[0].is_finite() && step[1].is_finite()) {
            break;
        }
        p = [p[0] + step[0], p[1] + step[1]];
        if math::abs(step[0]) + math::abs(step[1]) < FIXED_POINT_STEP_PX {
            break;
        }
    }
    let mut sum = 0.0;
    for (ha, hb) in a.iter().zip(b) {
        if math::abs(relative_angle(&affine(ha), &affine(hb))) >= min_rotation_rad {
            let e = gap(p, ha, hb);
            sum += e[0] * e[0] + e[1] * e[1];
        }
    }
    let rms = math::sqrt(sum / turned as f64);
    (p[0].is_finite() && p[1].is_finite() && rms.is_finite()).then_some((p, rms))
}

/// Angle of `b`'s linear part relative to `a`'s, radians in `(-π, π]`.
fn relative_angle(a: &Affine2, b: &Affine2) -> f64 {
    wrap_angle(b.angle_rad() - a.angle_rad())
}

fn wrap_angle(x: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let mut y = x % two_pi;
    if y <= -core::f64::consts::PI {
        y += two_pi;
    } else if y > core::f64::consts::PI {
        y -= two_pi;
    }
    y
}

#[inline]
fn sq_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

#[inline]
fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    math::sqrt(sq_dist(a, b))
}

/// `(b − a) × (c − a)`: positive when `a, b, c` turn counter-clockwise in `u`-right, `v`-up axes.
#[inline]
fn cross(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Convex hull of `points` (Andrew's monotone chain): its vertices in order, positive
/// orientation (`cross > 0` for every three consecutive ones), starting from the smallest
/// `(u, v)`; points on an edge and duplicates are left out. One or two distinct points give
/// themselves; no points give none. Non-finite points are ignored.
#[must_use]
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .collect();
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    // Lower chain, then upper chain; the last point of each is the first of the other.
    for pass in 0..2 {
        let start = hull.len();
        let iter: &mut dyn Iterator<Item = &[f64; 2]> = if pass == 0 {
            &mut pts.iter()
        } else {
            &mut pts.iter().rev()
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        // All collinear: the two extremes.
        hull.truncate(2);
    }
    hull
}

/// One rigid link.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Its features (track indices), ascending.
    pub features: Vec<usize>,
    /// Convex hull of its features in the first frame ([`convex_hull`]).
    pub hull: Vec<[f64; 2]>,
    /// Its fitted image motion from the first frame, one per frame ([`fit_motion`]).
    pub motion: Vec<Homography>,
    /// Largest displacement of one of its features from its first position, px.
    pub moved_px: f64,
    /// Whether it moved less than `min_motion_px` (e.g. the part a push held still).
    pub is_static: bool,
    /// Distance from the link's first joint ([`PlanarModel::joints`] order) to its farthest
    /// feature in the first frame, px; `None` for a link without a joint.
    pub length_px: Option<f64>,
}

/// A revolute joint between two links.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarJoint {
    /// The two links (indices into [`PlanarModel::links`]), ascending.
    pub links: [usize; 2],
    /// Position in the first frame, px.
    pub position: [f64; 2],
    /// Position in every frame (the mean of where the two links carry it), px.
    pub positions: Vec<[f64; 2]>,
    /// Features that belong to both links (the paper's joint features); may be empty.
    pub shared_features: Vec<usize>,
    /// RMS of the least-squares fit ([`fixed_point`]), px.
    pub residual_px: f64,
    /// For each link, its farthest feature from the joint in the first frame (track index).
    pub tips: [usize; 2],
    /// For each link, the distance of that feature from the joint in the first frame, px.
    pub lengths_px: [f64; 2],
    /// Signed angle from link `links[0]`'s direction to `links[1]`'s in every frame, degrees in
    /// `(-180, 180]` (positive turns `u` towards `v`); a direction runs from the joint to the
    /// link's tip, both carried by the link's motion.
    pub signed_angles_deg: Vec<f64>,
}

impl PlanarJoint {
    /// The (unsigned) angle between the two links in `frame`, degrees in `[0, 180]`; 0 past the
    /// last frame.
    #[must_use]
    pub fn angle_deg(&self, frame: usize) -> f64 {
        self.signed_angles_deg
            .get(frame)
            .map_or(0.0, |a| math::abs(*a))
    }

    /// The joint in a frame after the interaction the model was made from (e.g. while a push
    /// plan is executed): each link's motion from the first frame is fitted ([`fit_motion`]) to
    /// where its features are `now` (`now[i]`: track `i`'s position, `None` once lost) and the
    /// joint and tip directions are carried as in [`PlanarJoint::signed_angles_deg`]. Returns
    /// the joint's position (px) and the signed angle (degrees, `(-180, 180]`). `first[i]` is
    /// track `i`'s position in the first frame.
    ///
    /// `None` when a link keeps fewer than `min_features` (at least 3) tracked features or no
    /// motion fits them.
    #[must_use]
    pub fn measure_now(
        &self,
        links: &[Link],
        first: &[[f64; 2]],
        now: &[Option<[f64; 2]>],
        min_features: usize,
    ) -> Option<([f64; 2], f64)> {
        let motion = |link: usize| -> Option<Homography> {
            let (mut from, mut to) = (Vec::new(), Vec::new());
            for &f in &links.get(link)?.features {
                if let (Some(a), Some(Some(b))) = (first.get(f), now.get(f)) {
                    if b.iter().all(|x| x.is_finite()) {
                        from.push(*a);
                        to.push(*b);
                    }
                }
            }
            if from.len() < min_features.max(3) {
                return None;
            }
            fit_motion(&from, &to)
        };
        let (ma, mb) = (motion(self.links[0])?, motion(self.links[1])?);
        let p = self.position;
        let (tip_a, tip_b) = (*first.get(self.tips[0])?, *first.get(self.tips[1])?);
        let (ja, jb) = (ma.apply(p), mb.apply(p));
        let j = [(ja[0] + jb[0]) * 0.5, (ja[1] + jb[1]) * 0.5];
        let (ea, eb) = (ma.apply(tip_a), mb.apply(tip_b));
        let (va, vb) = ([ea[0] - j[0], ea[1] - j[1]], [eb[0] - j[0], eb[1] - j[1]]);
        let angle = math::atan2(va[0] * vb[1] - va[1] * vb[0], va[0] * vb[0] + va[1] * vb[1]);
        let deg = wrap_angle(angle).to_degrees();
        (deg.is_finite() && j.iter().all(|x| x.is_finite())).then_some((j, deg))
    }
}

/// How [`turn_rate_deg_s`] drives a joint to a target angle (paper 003's use of the model: push
/// one link until the two links are at the target, 90° in the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnParams {
    /// Commanded rate per degree of error (1/s).
    pub gain_per_s: f64,
    /// Fastest commanded turn (°/s).
    pub max_rate_deg_s: f64,
    /// Slowest commanded turn outside the tolerance (°/s), so the last degrees are not
    /// approached forever.
    pub min_rate_deg_s: f64,
    /// Done when the measured angle is this close to the goal (°).
    pub tolerance_deg: f64,
}

impl Default for TurnParams {
    fn default() -> Self {
        Self {
            gain_per_s: 1.5,
            max_rate_deg_s: 30.0,
            min_rate_deg_s: 2.0,
            tolerance_deg: 0.5,
        }
    }
}

/// The signed goal for a joint at `now_deg` (signed, [`PlanarJoint::signed_angles_deg`]) and an
/// unsigned target: the target on the side the second link is on now.
#[must_use]
pub fn turn_goal_deg(now_deg: f64, target_deg: f64) -> f64 {
    if now_deg < 0.0 {
        -target_deg
    } else {
        target_deg
    }
}

/// The turn rate (°/s, signed as [`PlanarJoint::signed_angles_deg`]: positive turns the second
/// link from `u` towards `v`) that brings the measured `now_deg` to `goal_deg`: proportional
/// to the wrapped error, clamped to `[min, max]` in magnitude; `None` once within the
/// tolerance (or for a non-finite input).
#[must_use]
pub fn turn_rate_deg_s(now_deg: f64, goal_deg: f64, p: &TurnParams) -> Option<f64> {
    let e = wrap_angle((goal_deg - now_deg).to_radians()).to_degrees();
    if !e.is_finite() || math::abs(e) <= p.tolerance_deg {
        return None;
    }
    let rate = (p.gain_per_s * math::abs(e)).clamp(p.min_rate_deg_s, p.max_rate_deg_s);
    Some(if e < 0.0 { -rate } else { rate })
}

/// The planar kinematic model found by [`extract`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarModel {
    /// Frames of the interaction.
    pub frames: usize,
    /// The links, ordered by their first feature.
    pub links: Vec<Link>,
    /// The joints, ordered by their links.
    pub joints: Vec<PlanarJoint>,
    /// Tracks in no link (small components, tracking errors, sliding corners), ascending.
    pub dropped: Vec<usize>,
    /// Edges of the constant-distance graph.
    pub edges: usize,
}

impl PlanarModel {
    /// The link of each track (`None`: dropped).
    #[must_use]
    pub fn link_of_features(&self, tracks: usize) -> Vec<Option<usize>> {
        let mut out = vec![None; tracks];
        for (l, link) in self.links.iter().enumerate() {
            for &f in &link.features {
                if let Some(slot) = out.get_mut(f) {
                    *slot = Some(l);
                }
            }
        }
        out
    }

    /// The links in order along the chain when the joints form one simple path (every link with
    /// a joint on it, no link on more than two joints, no cycle); `None` otherwise (no joint, a
    /// branch, a cycle, or several separate chains).
    #[must_use]
    pub fn chain(&self) -> Option<Vec<usize>> {
        if self.joints.is_empty() {
            return None;
        }
        let n = self.links.len();
        let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
        for j in &self.joints {
            neighbours[j.links[0]].push(j.links[1]);
            neighbours[j.links[1]].push(j.links[0]);
        }
        if neighbours.iter().any(|v| v.len() > 2) {
            return None;
        }
        let on_chain = neighbours.iter().filter(|v| !v.is_empty()).count();
        let start = neighbours.iter().position(|v| v.len() == 1)?;
        let mut order = vec![start];
        let mut prev = usize::MAX;
        let mut at = start;
        loop {
            let next = neighbours[at].iter().copied().find(|&x| x != prev);
            match next {
                Some(x) if order.len() < on_chain => {
                    order.push(x);
                    prev = at;
                    at = x;
                }
                _ => break,
            }
        }
        (order.len() == on_chain && self.joints.len() + 1 == on_chain).then_some(order)
    }
}

/// Largest distance variation of two tracks over the frames, stopping early once it exceeds
/// `bound` (then some value above `bound` is returned).
fn distance_variation(a: &[[f64; 2]], b: &[[f64; 2]], bound: f64) -> f64 {
    let d0 = dist(a[0], b[0]);
    let (mut lo, mut hi) = (d0, d0);
    for (p, q) in a.iter().zip(b).skip(1) {
        let d = dist(*p, *q);
        lo = lo.min(d);
        hi = hi.max(d);
        if hi - lo > bound {
            break;
        }
    }
    hi - lo
}

/// The constant-distance graph of step 1 (unit weights).
///
/// # Errors
/// [`PlanarError::Graph`] (cannot happen for unit weights below [`crate::graph::MAX_TOTAL_WEIGHT`]).
pub fn constant_distance_graph(
    tracks: &Tracks<'_>,
    params: &PlanarParams,
) -> Result<Graph, PlanarError> {
    let n = tracks.len();
    let mut g = Graph::new(n);
    for i in 0..n {
        let a = tracks.track(i);
        for j in i + 1..n {
            let b = tracks.track(j);
            let bound = params.distance_tolerance_px + params.relative_tolerance * dist(a[0], b[0]);
            if distance_variation(a, b, bound) <= bound {
                g.add_edge(i, j, 1.0)?;
            }
        }
    }
    Ok(g)
}

/// Fits a link's motion per frame; `None` when some frame cannot be fitted.
fn link_motion(
    tracks: &Tracks<'_>,
    features: &[usize],
    scratch: &mut Scratch,
) -> Option<Vec<Homography>> {
    let frames = tracks.frames();
    scratch.from.clear();
    scratch
        .from
        .extend(features.iter().map(|&f| tracks.track(f)[0]));
    let mut out = Vec::with_capacity(frames);
    for t in 0..frames {
        scratch.to.clear();
        scratch
            .to
            .extend(features.iter().map(|&f| tracks.track(f)[t]));
        out.push(fit_motion(&scratch.from, &scratch.to)?);
    }
    Some(out)
}

#[derive(Default)]
struct Scratch {
    from: Vec<[f64; 2]>,
    to: Vec<[f64; 2]>,
}

/// Largest miss of `motion` on track `f` over the frames, px.
fn worst_miss(tracks: &Tracks<'_>, f: usize, motion: &[Homography]) -> f64 {
    let tr = tracks.track(f);
    tr.iter()
        .zip(motion)
        .map(|(p, m)| {
            let d = dist(m.apply(tr[0]), *p);
            if d.is_finite() {
                d
            } else {
                f64::INFINITY
            }
        })
        .fold(0.0, f64::max)
}

/// Edge weights of step 2: each edge `(i, j)` of `graph` weighted by the Jaccard overlap of the
/// closed neighbourhoods `N[i] = N(i) ∪ {i}` and `N[j]`, in `(0, 1]`. Two features of one link
/// share nearly all neighbours (weight near 1); a feature that keeps its distance to two links
/// shares about half of its neighbours with each (≈ ½); a chance edge between two links' features
/// shares little.
///
/// # Errors
/// [`PlanarError::Graph`] (cannot happen: weights are in `(0, 1]`).
pub fn neighbourhood_weights(graph: &Graph) -> Result<Graph, PlanarError> {
    let n = graph.node_count();
    let words = n.div_ceil(64);
    let mut bits = vec![0u64; n * words];
    for i in 0..n {
        let row = &mut bits[i * words..(i + 1) * words];
        row[i / 64] |= 1 << (i % 64);
        for (j, _) in graph.neighbours(i) {
            row[j / 64] |= 1 << (j % 64);
        }
    }
    let mut out = Graph::new(n);
    for (i, j, _) in graph.edges() {
        let (ri, rj) = (
            &bits[i * words..(i + 1) * words],
            &bits[j * words..(j + 1) * words],
        );
        let (mut both, mut either) = (0u32, 0u32);
        for (x, y) in ri.iter().zip(rj) {
            both += (x & y).count_ones();
            either += (x | y).count_ones();
        }
        // `either >= 2`: both ends are in it.
        out.add_edge(i, j, f64::from(both) / f64::from(either))?;
    }
    Ok(out)
}

/// Seed of the motion sampling in [`extract`] (fixed: results are deterministic).
const MOTION_SEED: u64 = 0x5eed_0003;
/// Share of a piece's features a link's motion must explain for the two to merge, and of each
/// that their common motion must explain (a piece may hold a feature or two that slid, e.g. on
/// the outline of another link).
const MERGE_SHARE: f64 = 0.9;
/// Rounds of "each feature to the link that explains it best, then refit" in [`extract`].
const ASSIGNMENT_ROUNDS: usize = 2;
/// Motion hypotheses sampled per piece that one motion does not explain.
const MOTION_SAMPLES: usize = 64;
/// Smallest area of a sampled feature triangle, px² (smaller ones extrapolate noise).
const MIN_SAMPLE_AREA_PX2: f64 = 100.0;

/// Splits `piece` into the features one motion explains to `outlier_px` and the rest: the
/// least-squares motion of the whole piece when it explains every feature, else the best of
/// [`MOTION_SAMPLES`] motions of three sampled features (most features explained), refitted to
/// those it explains. `None` when no motion can be fitted.
fn split_by_motion(
    tracks: &Tracks<'_>,
    piece: &[usize],
    outlier_px: f64,
    rng: &mut SplitMix64,
    scratch: &mut Scratch,
) -> Option<(Vec<usize>, Vec<usize>)> {
    let inliers_of = |motion: &[Homography]| -> Vec<usize> {
        piece
            .iter()
            .copied()
            .filter(|&f| worst_miss(tracks, f, motion) <= outlier_px)
            .collect()
    };
    let all = link_motion(tracks, piece, scratch)?;
    let mut best = inliers_of(&all);
    if best.len() < piece.len() && piece.len() >= 3 {
        for _ in 0..MOTION_SAMPLES {
            let s = [
                piece[rng.below(piece.len())],
                piece[rng.below(piece.len())],
                piece[rng.below(piece.len())],
            ];
            let p = s.map(|f| tracks.track(f)[0]);
            if math::abs(cross(p[0], p[1], p[2])) < 2.0 * MIN_SAMPLE_AREA_PX2 {
                continue;
            }
            let Some(motion) = link_motion(tracks, &s, scratch) else {
                continue;
            };
            let found = inliers_of(&motion);
            if found.len() > best.len() {
                best = found;
            }
        }
        // Refit on the inliers, once.
        if best.len() >= 3 {
            if let Some(motion) = link_motion(tracks, &best, scratch) {
                let refit = inliers_of(&motion);
                if refit.len() >= best.len() {
                    best = refit;
                }
            }
        }
    }
    if best.is_empty() {
        return None;
    }
    let rest = piece
        .iter()
        .copied()
        .filter(|f| best.binary_search(f).is_err())
        .collect();
    Some((best, rest))
}

/// Extracts the planar kinematic model (module docs) from feature tracks.
///
/// # Errors
/// [`PlanarError::InvalidParam`]; [`PlanarError::TooFewFeatures`] for fewer tracks than
/// `min_link_features`; [`PlanarError::NoMotion`] when nothing moved; [`PlanarError::NoLinks`]
/// when no part of the graph is a link.
pub fn extract(tracks: &Tracks<'_>, params: &PlanarParams) -> Result<PlanarModel, PlanarError> {
    params.validate()?;
    let n = tracks.len();
    let frames = tracks.frames();
    if n < params.min_link_features {
        return Err(PlanarError::TooFewFeatures {
            features: n,
            needed: params.min_link_features,
        });
    }
    let moved: Vec<f64> = (0..n)
        .map(|i| {
            let tr = tracks.track(i);
            tr.iter().map(|p| dist(*p, tr[0])).fold(0.0, f64::max)
        })
        .collect();
    let largest = moved.iter().copied().fold(0.0, f64::max);
    if largest < params.min_motion_px {
        return Err(PlanarError::NoMotion {
            largest_px: largest,
        });
    }

    // 1–2: graph, pieces, links.
    let graph = constant_distance_graph(tracks, params)?;
    let weighted = neighbourhood_weights(&graph)?;
    let found = hcs(
        &weighted,
        &HcsParams {
            min_cluster_size: params.min_piece_features.max(2),
            connectivity: params.connectivity,
            ..HcsParams::default()
        },
    )?;
    let mut dropped = found.noise;
    let mut scratch = Scratch::default();
    // Each piece split by motion until one motion explains each part.
    let min_piece = params.min_piece_features.max(2);
    let mut rng = SplitMix64::new(MOTION_SEED);
    let mut queue = found.clusters;
    // What HCS left as noise gets a chance as a motion group too: a link whose graph the
    // geometry of its neighbour blurred (second-order distance changes) can end up there.
    if !dropped.is_empty() {
        queue.insert(0, core::mem::take(&mut dropped));
    }
    let mut pieces: Vec<Vec<usize>> = Vec::new();
    while let Some(piece) = queue.pop() {
        if piece.len() < min_piece {
            dropped.extend_from_slice(&piece);
            continue;
        }
        let Some((inliers, outliers)) =
            split_by_motion(tracks, &piece, params.outlier_px, &mut rng, &mut scratch)
        else {
            dropped.extend_from_slice(&piece);
            continue;
        };
        if inliers.len() >= min_piece {
            pieces.push(inliers);
        } else {
            dropped.extend_from_slice(&inliers);
        }
        if !outliers.is_empty() {
            queue.push(outliers);
        }
    }
    // Largest first; a piece joins a link when the link's motion explains at least MERGE_SHARE of
    // the piece's features and the motion refitted to both explains that share of each (the
    // first test keeps merges from drifting: a piece of another link near the pivot may pass
    // it, the rest of that link does not).
    pieces.sort_by_key(|p| core::cmp::Reverse(p.len()));
    let mut groups: Vec<(Vec<usize>, Vec<Homography>)> = Vec::new();
    let explained = |set: &[usize], motion: &[Homography]| {
        set.iter()
            .filter(|&&f| worst_miss(tracks, f, motion) <= params.outlier_px)
            .count() as f64
            / set.len() as f64
    };
    for piece in pieces {
        let mut best: Option<(usize, f64, Vec<Homography>)> = None;
        for (g, (features, motion)) in groups.iter().enumerate() {
            if explained(&piece, motion) < MERGE_SHARE {
                continue;
            }
            let mut union = features.clone();
            union.extend_from_slice(&piece);
            let Some(refit) = link_motion(tracks, &union, &mut scratch) else {
                continue;
            };
            let share = explained(features, &refit).min(explained(&piece, &refit));
            if share >= MERGE_SHARE && best.as_ref().is_none_or(|b| share > b.1) {
                best = Some((g, share, refit));
            }
        }
        match best {
            Some((g, _, motion)) => {
                groups[g].0.extend_from_slice(&piece);
                groups[g].1 = motion;
            }
            None => match link_motion(tracks, &piece, &mut scratch) {
                Some(motion) => groups.push((piece, motion)),
                None => dropped.extend_from_slice(&piece),
            },
        }
    }
    let (kept, small): (Vec<_>, Vec<_>) = groups
        .into_iter()
        .partition(|(f, _)| f.len() >= params.min_link_features);
    for (f, _) in small {
        dropped.extend_from_slice(&f);
    }
    let mut groups = kept;
    if groups.is_empty() {
        return Err(PlanarError::NoLinks { features: n });
    }
    // Every feature goes to the link whose motion explains it best (to `outlier_px`), and the
    // motions are refitted to their features, twice: a feature near a pivot that a piece took
    // from the other link goes back to its own.
    let mut assigned: Vec<Option<usize>> = vec![None; n];
    for _ in 0..ASSIGNMENT_ROUNDS {
        for (f, slot) in assigned.iter_mut().enumerate() {
            *slot = groups
                .iter()
                .enumerate()
                .map(|(g, (_, m))| (g, worst_miss(tracks, f, m)))
                .filter(|&(_, miss)| miss <= params.outlier_px)
                .fold(None, |b: Option<(usize, f64)>, x| match b {
                    Some(b) if b.1 <= x.1 => Some(b),
                    _ => Some(x),
                })
                .map(|(g, _)| g);
        }
        for (g, (features, motion)) in groups.iter_mut().enumerate() {
            let mine: Vec<usize> = (0..n).filter(|&f| assigned[f] == Some(g)).collect();
            if mine.len() >= params.min_link_features {
                if let Some(m) = link_motion(tracks, &mine, &mut scratch) {
                    *motion = m;
                    *features = mine;
                }
            }
        }
    }
    groups.retain(|(features, _)| features.len() >= params.min_link_features);
    let mut dropped: Vec<usize> = (0..n)
        .filter(|f| !groups.iter().any(|(features, _)| features.contains(f)))
        .collect();
    dropped.sort_unstable();
    if groups.is_empty() {
        return Err(PlanarError::NoLinks { features: n });
    }
    let mut links: Vec<Link> = groups
        .into_iter()
        .map(|(mut features, motion)| {
            features.sort_unstable();
            let first: Vec<[f64; 2]> = features.iter().map(|&f| tracks.track(f)[0]).collect();
            let moved_px = features.iter().map(|&f| moved[f]).fold(0.0, f64::max);
            Link {
                hull: convex_hull(&first),
                features,
                motion,
                moved_px,
                is_static: moved_px < params.min_motion_px,
                length_px: None,
            }
        })
        .collect();
    links.sort_by_key(|l| l.features.first().copied());

    // 3: joints.
    let min_rotation = params.min_joint_rotation_deg.to_radians();
    let mut joints = Vec::new();
    for a in 0..links.len() {
        for b in a + 1..links.len() {
            let Some((p, residual)) = fixed_point(&links[a].motion, &links[b].motion, min_rotation)
            else {
                continue;
            };
            if residual > params.max_joint_residual_px {
                continue;
            }
            // The paper's joint features: tracks both links' motions explain.
            let shared: Vec<usize> = (0..n)
                .filter(|&f| {
                    worst_miss(tracks, f, &links[a].motion) <= params.distance_tolerance_px
                        && worst_miss(tracks, f, &links[b].motion) <= params.distance_tolerance_px
                })
                .collect();
            let near = |l: &Link| {
                l.features
                    .iter()
                    .any(|&f| dist(tracks.track(f)[0], p) <= params.joint_reach_px)
            };
            if shared.is_empty() && !(near(&links[a]) && near(&links[b])) {
                continue;
            }
            joints.push(make_joint(tracks, &links, [a, b], p, residual, shared));
        }
    }
    for (l, link) in links.iter_mut().enumerate() {
        if let Some(j) = joints.iter().find(|j| j.links.contains(&l)) {
            let side = usize::from(j.links[1] == l);
            link.length_px = Some(j.lengths_px[side]);
        }
    }
    Ok(PlanarModel {
        frames,
        links,
        joints,
        dropped,
        edges: graph.edge_count(),
    })
}

fn make_joint(
    tracks: &Tracks<'_>,
    links: &[Link],
    pair: [usize; 2],
    p: [f64; 2],
    residual_px: f64,
    shared_features: Vec<usize>,
) -> PlanarJoint {
    let (la, lb) = (&links[pair[0]], &links[pair[1]]);
    let farthest = |l: &Link| {
        l.features
            .iter()
            .map(|&f| (f, dist(tracks.track(f)[0], p)))
            .fold(
                (usize::MAX, -1.0),
                |best, x| if x.1 > best.1 { x } else { best },
            )
    };
    let (ta, da) = farthest(la);
    let (tb, db) = farthest(lb);
    let (tip_a, tip_b) = (tracks.track(ta)[0], tracks.track(tb)[0]);
    let mut positions = Vec::with_capacity(la.motion.len());
    let mut signed = Vec::with_capacity(la.motion.len());
    for (ma, mb) in la.motion.iter().zip(&lb.motion) {
        let (ja, jb) = (ma.apply(p), mb.apply(p));
        let j = [(ja[0] + jb[0]) * 0.5, (ja[1] + jb[1]) * 0.5];
        let (ea, eb) = (ma.apply(tip_a), mb.apply(tip_b));
        let (va, vb) = ([ea[0] - j[0], ea[1] - j[1]], [eb[0] - j[0], eb[1] - j[1]]);
        let angle = math::atan2(va[0] * vb[1] - va[1] * vb[0], va[0] * vb[0] + va[1] * vb[1]);
        positions.push(j);
        signed.push(wrap_angle(angle).to_degrees());
    }
    PlanarJoint {
        links: pair,
        position: p,
        positions,
        shared_features,
        residual_px,
        tips: [ta, tb],
        lengths_px: [da, db],
        signed_angles_deg: signed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    /// Exact-arithmetic tolerance.
    const EXACT_TOL: f64 = 1e-9;

    /// Features of a bar from `pivot` along `dir_deg`, `count` pairs across it.
    fn bar(pivot: [f64; 2], dir_deg: f64, from: f64, to: f64, count: usize) -> Vec<[f64; 2]> {
        let (s, c) = (dir_deg.to_radians().sin(), dir_deg.to_radians().cos());
        let mut out = Vec::new();
        for k in 0..count {
            let r = from + (to - from) * k as f64 / (count - 1).max(1) as f64;
            for side in [-4.0, 4.0] {
                out.push([pivot[0] + r * c - side * s, pivot[1] + r * s + side * c]);
            }
        }
        out
    }

    /// Tracks of point sets moved by per-frame maps, with Gaussian noise `sigma`.
    fn tracks_of(
        sets: &[(Vec<[f64; 2]>, Vec<Affine2>)],
        sigma: f64,
        seed: u64,
    ) -> (Vec<[f64; 2]>, usize) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma.max(1e-300)).unwrap();
        let frames = sets[0].1.len();
        let mut out = Vec::new();
        for (points, maps) in sets {
            for p in points {
                for m in maps {
                    let q = m.apply(*p);
                    let (nx, ny) = if sigma > 0.0 {
                        (noise.sample(&mut rng), noise.sample(&mut rng))
                    } else {
                        (0.0, 0.0)
                    };
                    out.push([q[0] + nx, q[1] + ny]);
                }
            }
        }
        (out, frames)
    }

    /// A whole-tool motion: turn `base_deg` about `centre` and shift, interpolated over frames.
    fn tool_motion(
        frames: usize,
        centre: [f64; 2],
        base_deg: f64,
        shift: [f64; 2],
    ) -> Vec<Affine2> {
        (0..frames)
            .map(|t| {
                let s = t as f64 / (frames - 1) as f64;
                let mut m = Affine2::rotation_about(centre, (base_deg * s).to_radians());
                m.t[0] += shift[0] * s;
                m.t[1] += shift[1] * s;
                m
            })
            .collect()
    }

    fn opening(frames: usize, pivot: [f64; 2], deg: f64) -> Vec<Affine2> {
        (0..frames)
            .map(|t| {
                let s = t as f64 / (frames - 1) as f64;
                Affine2::rotation_about(pivot, (deg * s).to_radians())
            })
            .collect()
    }

    fn compose_all(outer: &[Affine2], inner: &[Affine2]) -> Vec<Affine2> {
        outer.iter().zip(inner).map(|(o, i)| o.compose(i)).collect()
    }

    #[test]
    fn two_links_one_joint_exact() {
        let frames = 30;
        let pivot = [320.0, 240.0];
        let base = tool_motion(frames, [300.0, 250.0], 10.0, [15.0, -8.0]);
        let a = bar(pivot, 180.0, 10.0, 150.0, 12);
        let b = bar(pivot, 20.0, 10.0, 120.0, 10);
        let mb = compose_all(&base, &opening(frames, pivot, 35.0));
        let (pos, frames) = tracks_of(&[(a, base.clone()), (b, mb)], 0.0, 1);
        let tracks = Tracks::new(&pos, frames).unwrap();
        let model = extract(&tracks, &PlanarParams::default()).unwrap();
        assert_eq!(model.links.len(), 2, "{:?}", model.dropped);
        assert_eq!(model.joints.len(), 1);
        let j = &model.joints[0];
        assert!(dist(j.position, pivot) < 1e-6, "{:?}", j.position);
        assert!(j.residual_px < 1e-6);
        // Farthest features: 150 and 120 px out, 4 px to the side.
        let expect = [
            (150f64.powi(2) + 16.0).sqrt(),
            (120f64.powi(2) + 16.0).sqrt(),
        ];
        assert!((j.lengths_px[0] - expect[0]).abs() < 1e-6);
        assert!((j.lengths_px[1] - expect[1]).abs() < 1e-6);
        // The angle at the pivot between the two tips, in the first and the last frame.
        for t in [0, frames - 1] {
            let pv = base[t].apply(pivot);
            assert!(dist(j.positions[t], pv) < 1e-6);
            let (ea, eb) = (tracks.track(j.tips[0])[t], tracks.track(j.tips[1])[t]);
            let (va, vb) = (
                [ea[0] - pv[0], ea[1] - pv[1]],
                [eb[0] - pv[0], eb[1] - pv[1]],
            );
            let expect = (va[0] * vb[1] - va[1] * vb[0]).atan2(va[0] * vb[0] + va[1] * vb[1]);
            assert!(
                (j.angle_deg(t) - expect.to_degrees().abs()).abs() < 1e-6,
                "{t}"
            );
        }
        assert!((j.angle_deg(0) - j.angle_deg(frames - 1) - 35.0).abs() < 1e-6);
        assert_eq!(model.links[0].length_px, Some(j.lengths_px[0]));
        assert_eq!(model.chain(), Some(vec![0, 1]));
    }

    #[test]
    fn turning_is_proportional_clamped_and_stops_within_the_tolerance() {
        let p = TurnParams::default();
        let rate =
            |now: f64, goal: f64| turn_rate_deg_s(now, goal, &p).map(|r| (r * 1e9).round() / 1e9);
        assert_eq!(turn_goal_deg(-30.0, 90.0), -90.0);
        assert_eq!(turn_goal_deg(30.0, 90.0), 90.0);
        assert_eq!(rate(80.0, 90.0), Some(15.0));
        assert_eq!(rate(100.0, 90.0), Some(-15.0));
        assert_eq!(rate(10.0, 90.0), Some(30.0));
        assert_eq!(rate(89.0, 90.0), Some(2.0));
        assert_eq!(rate(89.6, 90.0), None);
        // The error wraps: from 170° to -170° is 20° forward, not 340° back.
        assert_eq!(rate(170.0, -170.0), Some(30.0));
        assert_eq!(turn_rate_deg_s(f64::NAN, 90.0, &p), None);
    }

    #[test]
    fn a_joint_is_measured_in_frames_after_the_model() {
        let frames = 30;
        let pivot = [320.0, 240.0];
        let base = tool_motion(frames, [300.0, 250.0], 10.0, [15.0, -8.0]);
        let a = bar(pivot, 180.0, 10.0, 150.0, 12);
        let b = bar(pivot, 20.0, 10.0, 120.0, 10);
        let mb = compose_all(&base, &opening(frames, pivot, 35.0));
        let (pos, frames) = tracks_of(&[(a.clone(), base.clone()), (b, mb.clone())], 0.0, 1);
        let tracks = Tracks::new(&pos, frames).unwrap();
        let model = extract(&tracks, &PlanarParams::default()).unwrap();
        let j = &model.joints[0];
        let last = frames - 1;
        // A push after the interaction turns link b 20° further about the (moved) pivot; one
        // feature of each link is lost.
        let pv = base[last].apply(pivot);
        let push = Affine2::rotation_about(pv, 20f64.to_radians());
        let first: Vec<[f64; 2]> = (0..tracks.len()).map(|i| tracks.track(i)[0]).collect();
        let mut now: Vec<Option<[f64; 2]>> = (0..tracks.len())
            .map(|i| {
                let p = tracks.track(i)[last];
                Some(if i < a.len() { p } else { push.apply(p) })
            })
            .collect();
        now[3] = None;
        now[a.len() + 2] = None;
        let (at, deg) = j.measure_now(&model.links, &first, &now, 4).unwrap();
        assert!(dist(at, pv) < 1e-6, "{at:?} vs {pv:?}");
        let expect = wrap_angle((j.signed_angles_deg[last] + 20.0).to_radians()).to_degrees();
        assert!((deg - expect).abs() < 1e-6, "{deg} vs {expect}");
        // Unchanged tracks measure the last frame's angle; too few features measure nothing.
        let same: Vec<Option<[f64; 2]>> = (0..tracks.len())
            .map(|i| Some(tracks.track(i)[last]))
            .collect();
        let (_, deg) = j.measure_now(&model.links, &first, &same, 4).unwrap();
        assert!((deg - j.signed_angles_deg[last]).abs() < 1e-6);
        let lost = vec![None; tracks.len()];
        assert!(j.measure_now(&model.links, &first, &lost, 4).is_none());
    }

    #[test]
    fn three_link_chain_has_two_joints_and_no_shortcut() {
        let frames = 40;
        let (p1, p2) = ([200.0, 200.0], [330.0, 200.0]);
        // Link a still; b turns 30° about p1 in the first half; c turns 45° about p2 after.
        let a = bar(p1, 180.0, 8.0, 120.0, 10);
        let b = bar(p1, 0.0, 12.0, 118.0, 10);
        let c = bar(p2, 0.0, 12.0, 100.0, 10);
        let still = vec![Affine2::IDENTITY; frames];
        let half = |deg: f64, pivot: [f64; 2], second: bool| -> Vec<Affine2> {
            (0..frames)
                .map(|t| {
                    let s = (t as f64 / (frames / 2) as f64).min(1.0);
                    let s2 = ((t as f64 - (frames / 2) as f64) / (frames / 2 - 1) as f64)
                        .clamp(0.0, 1.0);
                    let s = if second { s2 } else { s };
                    Affine2::rotation_about(pivot, (deg * s).to_radians())
                })
                .collect()
        };
        let mb = half(30.0, p1, false);
        let mc = compose_all(&mb, &half(45.0, p2, true));
        let (pos, frames) = tracks_of(&[(a, still), (b, mb), (c, mc)], 0.05, 3);
        let tracks = Tracks::new(&pos, frames).unwrap();
        let model = extract(&tracks, &PlanarParams::default()).unwrap();
        assert_eq!(model.links.len(), 3);
        assert!(model.links[0].is_static && !model.links[1].is_static);
        assert_eq!(model.joints.len(), 2, "{:?}", model.joints);
        assert_eq!(model.joints[0].links, [0, 1]);
        assert_eq!(model.joints[1].links, [1, 2]);
        assert!(dist(model.joints[0].position, p1) < 0.5);
        assert!(dist(model.joints[1].position, p2) < 0.5);
        assert_eq!(model.chain(), Some(vec![0, 1, 2]));
    }

    #[test]
    fn degenerate_input_gives_errors() {
        let p = PlanarParams::default();
        assert_eq!(
            Tracks::new(&[[0.0, 0.0]; 3], 1).unwrap_err(),
            PlanarError::TooFewFrames { frames: 1 }
        );
        assert_eq!(
            Tracks::new(&[[0.0, 0.0]; 3], 2).unwrap_err(),
            PlanarError::LengthMismatch { len: 3, frames: 2 }
        );
        let mut bad = vec![[1.0, 2.0]; 8];
        bad[5] = [f64::NAN, 0.0];
        assert_eq!(
            Tracks::new(&bad, 4).unwrap_err(),
            PlanarError::NonFinite {
                feature: 1,
                frame: 1
            }
        );
        let few = vec![[1.0, 2.0]; 4 * 3];
        assert!(matches!(
            extract(&Tracks::new(&few, 3).unwrap(), &p),
            Err(PlanarError::TooFewFeatures { features: 4, .. })
        ));
        // All static: 20 distinct features that never move.
        let still: Vec<[f64; 2]> = (0..20)
            .flat_map(|i| core::iter::repeat_n([i as f64 * 7.0, (i % 3) as f64 * 11.0], 5))
            .collect();
        assert!(matches!(
            extract(&Tracks::new(&still, 5).unwrap(), &p),
            Err(PlanarError::NoMotion { .. })
        ));
        // Independent random walks: no two keep their distance.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let walks: Vec<[f64; 2]> = (0..20)
            .flat_map(|_| {
                let mut q = [rng.random_range(0.0..600.0), rng.random_range(0.0..400.0)];
                (0..10)
                    .map(|_| {
                        q[0] += rng.random_range(-30.0..30.0);
                        q[1] += rng.random_range(-30.0..30.0);
                        q
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        assert!(matches!(
            extract(&Tracks::new(&walks, 10).unwrap(), &p),
            Err(PlanarError::NoLinks { features: 20 })
        ));
        let bad_params = PlanarParams {
            relative_tolerance: f64::NAN,
            ..p
        };
        assert_eq!(
            extract(&Tracks::new(&walks, 10).unwrap(), &bad_params).unwrap_err(),
            PlanarError::InvalidParam {
                name: "relative_tolerance"
            }
        );
        assert!(PlanarParams {
            min_link_features: 1,
            ..p
        }
        .validate()
        .is_err());
    }

    #[test]
    fn a_rigid_tool_is_one_link_without_joint() {
        let frames = 20;
        let pts = bar([100.0, 100.0], 30.0, 0.0, 150.0, 12);
        let m = tool_motion(frames, [150.0, 130.0], 25.0, [20.0, 5.0]);
        let (pos, frames) = tracks_of(&[(pts, m)], 0.1, 5);
        let model = extract(
            &Tracks::new(&pos, frames).unwrap(),
            &PlanarParams::default(),
        )
        .unwrap();
        assert_eq!(model.links.len(), 1);
        assert!(model.joints.is_empty());
        assert_eq!(model.links[0].length_px, None);
        assert_eq!(model.chain(), None);
    }

    #[test]
    fn a_jumping_feature_is_dropped() {
        let frames = 20;
        let pivot = [300.0, 200.0];
        let a = bar(pivot, 180.0, 10.0, 140.0, 10);
        let b = bar(pivot, 40.0, 10.0, 140.0, 10);
        let still = vec![Affine2::IDENTITY; frames];
        let (mut pos, frames) = tracks_of(
            &[(a, still.clone()), (b, opening(frames, pivot, 30.0))],
            0.1,
            7,
        );
        // Feature 3 of link a jumps 15 px half way.
        for t in frames / 2..frames {
            pos[3 * frames + t][0] += 15.0;
        }
        let model = extract(
            &Tracks::new(&pos, frames).unwrap(),
            &PlanarParams::default(),
        )
        .unwrap();
        assert!(model.dropped.contains(&3), "{:?}", model.dropped);
        assert_eq!(model.links.len(), 2);
        assert!(dist(model.joints[0].position, pivot) < 0.5);
    }

    #[test]
    fn hull_of_a_square_with_inner_and_edge_points() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0],
            [0.0, 0.0],
        ];
        assert_eq!(
            convex_hull(&pts),
            [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
        );
        assert_eq!(
            convex_hull(&[[1.0, 1.0], [3.0, 3.0], [2.0, 2.0]]),
            [[1.0, 1.0], [3.0, 3.0]]
        );
        assert_eq!(convex_hull(&[[1.0, 1.0]; 3]), [[1.0, 1.0]]);
        assert!(convex_hull(&[]).is_empty());
    }

    /// Brute-force hull vertices: distinct points that lie in no closed triangle or segment of
    /// three or two other points (Carathéodory in the plane).
    fn brute_hull_vertices(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let mut pts = points.to_vec();
        pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        pts.dedup();
        let on_segment = |p: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            cross(a, b, p) == 0.0
                && p[0] >= a[0].min(b[0])
                && p[0] <= a[0].max(b[0])
                && p[1] >= a[1].min(b[1])
                && p[1] <= a[1].max(b[1])
        };
        let in_triangle = |p: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
            let (d1, d2, d3) = (cross(a, b, p), cross(b, c, p), cross(c, a, p));
            let neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0;
            let pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
            !(neg && pos)
        };
        let n = pts.len();
        let mut out = Vec::new();
        'points: for i in 0..n {
            for a in 0..n {
                for b in 0..n {
                    if a == i || b == i || a == b {
                        continue;
                    }
                    if on_segment(pts[i], pts[a], pts[b]) {
                        continue 'points;
                    }
                    for c in 0..n {
                        if c == i || c == a || c == b || cross(pts[a], pts[b], pts[c]) == 0.0 {
                            continue;
                        }
                        if in_triangle(pts[i], pts[a], pts[b], pts[c]) {
                            continue 'points;
                        }
                    }
                }
            }
            out.push(pts[i]);
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Small integer coordinates force duplicates and collinear points; the products are exact.
        #[test]
        fn hull_matches_brute_force(raw in proptest::collection::vec((0i32..8, 0i32..8), 0..12)) {
            let pts: Vec<[f64; 2]> = raw.iter().map(|&(x, y)| [f64::from(x), f64::from(y)]).collect();
            let hull = convex_hull(&pts);
            let mut got = hull.clone();
            got.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
            let expected = brute_hull_vertices(&pts);
            prop_assert_eq!(&got, &expected);
            if hull.len() >= 3 {
                for k in 0..hull.len() {
                    let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
                    // Strictly convex, and every point on the inner side or on the edge.
                    prop_assert!(cross(a, b, hull[(k + 2) % hull.len()]) > 0.0);
                    for p in &pts {
                        prop_assert!(cross(a, b, *p) >= 0.0);
                    }
                }
            }
        }

        /// The least-squares joint recovers a planted rotation centre: two links under a common
        /// random planar motion (and a random affine "tilted camera" squeeze), one turning about
        /// the centre relative to the other, with Gaussian pixel noise.
        #[test]
        fn fixed_point_recovers_planted_centre(
            cx in 100.0f64..540.0, cy in 100.0f64..380.0,
            open_deg in 20.0f64..60.0, base_deg in -30.0f64..30.0,
            shift_u in -40.0f64..40.0, shift_v in -40.0f64..40.0,
            squeeze in 0.85f64..1.0, sigma in 0.0f64..0.3, seed in 0u64..1000,
        ) {
            let frames = 25;
            let centre = [cx, cy];
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let noise = Normal::new(0.0, sigma.max(1e-12)).unwrap();
            // Link features: random points in two bars out of the centre.
            let dir_a: f64 = rng.random_range(0.0..360.0);
            let dir_b = dir_a + rng.random_range(60.0..300.0);
            let a = bar(centre, dir_a, 15.0, 120.0, 10);
            let b = bar(centre, dir_b, 15.0, 100.0, 10);
            let base = tool_motion(frames, [cx + 20.0, cy - 10.0], base_deg, [shift_u, shift_v]);
            let rel = opening(frames, centre, open_deg);
            // Squeeze along v (a camera tilted about u): the image of the planar motions.
            let s = Affine2 { m: [[1.0, 0.0], [0.0, squeeze]], t: [0.0, 0.0] };
            let s_inv = Affine2 { m: [[1.0, 0.0], [0.0, 1.0 / squeeze]], t: [0.0, 0.0] };
            let img = |m: &Affine2| s.compose(m).compose(&s_inv);
            let ma: Vec<Affine2> = base.iter().map(img).collect();
            let mb: Vec<Affine2> = base.iter().zip(&rel).map(|(o, r)| img(&o.compose(r))).collect();
            let centre_img = s.apply(centre);
            let observe = |pts: &[[f64; 2]], maps: &[Affine2], rng: &mut rand_pcg::Pcg64| -> Vec<Homography> {
                let from: Vec<[f64; 2]> = pts.iter().map(|p| s.apply(*p)).collect();
                maps.iter().map(|m| {
                    let to: Vec<[f64; 2]> = from.iter().map(|p| {
                        let q = m.apply(*p);
                        [q[0] + noise.sample(rng), q[1] + noise.sample(rng)]
                    }).collect();
                    fit_motion(&from, &to).unwrap()
                }).collect()
            };
            let fa = observe(&a, &ma, &mut rng);
            let fb = observe(&b, &mb, &mut rng);
            let (p, residual) = fixed_point(&fa, &fb, 2f64.to_radians()).unwrap();
            // Noise-free: exact. With noise, the per-frame error of the two fitted motions is
            // divided by the chord 2 sin(θ/2) of the relative turn θ.
            let tol = 1e-6 + 1.5 * sigma / (open_deg.to_radians() / 2.0).sin();
            prop_assert!(dist(p, centre_img) < tol, "{:?} vs {:?}", p, centre_img);
            prop_assert!(residual < 1e-6 + 3.0 * sigma);
        }

        /// `fit_affine` reproduces an exact affine map (and a rigid one for collinear points).
        #[test]
        fn fit_motion_is_exact_without_noise(
            m00 in 0.5f64..1.5, m01 in -0.5f64..0.5, m10 in -0.5f64..0.5, m11 in 0.5f64..1.5,
            tu in -50.0f64..50.0, tv in -50.0f64..50.0, angle in -3.0f64..3.0,
        ) {
            let map = Affine2 { m: [[m00, m01], [m10, m11]], t: [tu, tv] };
            let from: Vec<[f64; 2]> = (0..12).map(|k| [f64::from(k) * 9.0, f64::from(k * k % 7) * 6.0]).collect();
            let to: Vec<[f64; 2]> = from.iter().map(|p| map.apply(*p)).collect();
            let fit = fit_affine(&from, &to).unwrap();
            for p in &from {
                prop_assert!(dist(fit.apply(*p), map.apply(*p)) < EXACT_TOL);
            }
            let line: Vec<[f64; 2]> = (0..6).map(|k| [f64::from(k) * 10.0, f64::from(k) * 5.0]).collect();
            let rot = Affine2::rotation_about([7.0, -3.0], angle);
            let to: Vec<[f64; 2]> = line.iter().map(|p| rot.apply(*p)).collect();
            let fit = fit_affine(&line, &to).unwrap();
            prop_assert!((wrap_angle(fit.angle_rad() - angle)).abs() < EXACT_TOL);
            for p in &line {
                prop_assert!(dist(fit.apply(*p), rot.apply(*p)) < EXACT_TOL);
            }
        }

        /// `fit_motion` reproduces an exact homography (a rigid motion on a plane seen by a tilted
        /// camera), and `fixed_point` the exact image of a pivot under two such motions.
        #[test]
        fn homography_fit_and_fixed_point_are_exact(
            tilt_deg in 0.0f64..35.0, open_deg in 10.0f64..60.0, base_deg in -30.0f64..30.0,
            cx in -0.1f64..0.1, cy in -0.08f64..0.08,
        ) {
            // Camera 0.55 m above the table, turned by `tilt` about its x axis, f = 525 px.
            let (st, ct) = (tilt_deg.to_radians().sin(), tilt_deg.to_radians().cos());
            let project = |p: [f64; 2]| {
                // Table point (x, y, 0) in the camera frame: rotate about x, then 0.55 m ahead.
                let (x, y) = (p[0], p[1]);
                let (yc, zc) = (ct * y, 0.55 + st * y);
                [525.0 * x / zc + 320.0, 525.0 * yc / zc + 240.0]
            };
            let pivot = [cx, cy];
            // Two bars 3 cm wide, 15 and 12 cm long, out of the pivot (metres on the table).
            let strip = |dir_deg: f64, len: f64| -> Vec<[f64; 2]> {
                let (sn, cs) = (dir_deg.to_radians().sin(), dir_deg.to_radians().cos());
                (0..8).flat_map(|k| [-0.015, 0.0, 0.015].map(|side| {
                    let r = 0.01 + len * f64::from(k) / 7.0;
                    [pivot[0] + r * cs - side * sn, pivot[1] + r * sn + side * cs]
                })).collect()
            };
            let links = [strip(190.0, 0.14), strip(30.0, 0.11)];
            let frames = 12;
            let base = tool_motion(frames, [0.02, 0.01], base_deg, [0.03, -0.02]);
            let rel = opening(frames, pivot, open_deg);
            let maps = [base.clone(), compose_all(&base, &rel)];
            let fits: Vec<Vec<Homography>> = (0..2).map(|l| {
                let from: Vec<[f64; 2]> = links[l].iter().map(|p| project(*p)).collect();
                maps[l].iter().map(|m| {
                    let to: Vec<[f64; 2]> = links[l].iter().map(|p| project(m.apply(*p))).collect();
                    let h = fit_motion(&from, &to).unwrap();
                    for (a, b) in from.iter().zip(&to) {
                        assert!(dist(h.apply(*a), *b) < 1e-6, "{:?} {:?}", h.apply(*a), b);
                    }
                    h
                }).collect()
            }).collect();
            let (p, residual) = fixed_point(&fits[0], &fits[1], 2f64.to_radians()).unwrap();
            prop_assert!(dist(p, project(pivot)) < 1e-5, "{:?} vs {:?}", p, project(pivot));
            prop_assert!(residual < 1e-5);
        }

        /// The graph has exactly the brute-force edge set (the early exit changes nothing).
        #[test]
        fn graph_matches_brute_force(seed in 0u64..500) {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
            let (n, frames) = (12, 6);
            let pos: Vec<[f64; 2]> = (0..n * frames)
                .map(|_| [rng.random_range(0.0..50.0), rng.random_range(0.0..50.0)])
                .collect();
            let tracks = Tracks::new(&pos, frames).unwrap();
            let params = PlanarParams { distance_tolerance_px: 15.0, relative_tolerance: 0.2, ..PlanarParams::default() };
            let g = constant_distance_graph(&tracks, &params).unwrap();
            for i in 0..n {
                for j in i + 1..n {
                    let d: Vec<f64> = (0..frames).map(|t| dist(tracks.track(i)[t], tracks.track(j)[t])).collect();
                    let spread = d.iter().copied().fold(f64::MIN, f64::max) - d.iter().copied().fold(f64::MAX, f64::min);
                    let expected = spread <= params.distance_tolerance_px + params.relative_tolerance * d[0];
                    prop_assert_eq!(g.edge_weight(i, j).is_some(), expected);
                }
            }
        }
    }

    #[test]
    fn fixed_point_needs_relative_rotation() {
        let same = vec![Homography::from(Affine2::rotation_about([3.0, 4.0], 0.3)); 5];
        assert!(fixed_point(&same, &same, 0.01).is_none());
        assert!(fixed_point(&same, &same[..4], 0.01).is_none());
    }

    #[test]
    fn for_image_scales_pixel_thresholds() {
        let p = PlanarParams::for_image(1280, 960);
        let d = PlanarParams::default();
        assert!((p.distance_tolerance_px - 2.0 * d.distance_tolerance_px).abs() < EXACT_TOL);
        assert!((p.joint_reach_px - 2.0 * d.joint_reach_px).abs() < EXACT_TOL);
        assert_eq!(p.relative_tolerance, d.relative_tolerance);
        assert_eq!(PlanarParams::for_image(640, 480), d);
    }
}
