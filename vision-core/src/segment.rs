//! Paper 000's interactive segmentation of articulated objects from a monocular RGB stream:
//! tracked features → trajectories over a sliding window → the weighted feature graph of the six
//! predictors ([`crate::predictors`]) → HCS clusters → rigid bodies → per-frame masks by
//! fixation-based segmentation around each body's features ([`crate::fixation`]).
//!
//! [`GraphSegmenter::push_frame`] tracks one frame and, every
//! [`GraphSegmentParams::cluster_every`] frames once the window is full, clusters the features
//! seen through the whole window. A cluster whose features moved (median displacement over the
//! window above [`GraphSegmentParams::static_px`]) is a moving body; the others are the static
//! scene (label 0). Clusters of one window that moved and share a fundamental-matrix motion
//! hypothesis are one body (the paper's Fig. 8: the fundamental-matrix predictor "recognises
//! that clusters on the fridge's door move together"; HCS alone splits a body larger than the
//! long-distance predictor's reach). Bodies keep their labels from window to window through the
//! features they share, so a feature's label ([`GraphSegmenter::label_of`]) is stable: a body
//! label, once given to a feature, is kept when the body stops moving.
//!
//! [`GraphSegmenter::mask`] then segments a frame: every labelled feature seen there is a
//! fixation point of its body, and the body's mask is the union of the regions around them.
//! With all frames' feature positions kept, a recording can be segmented a second time with the
//! final labels (the whole-recording mode of `ipercept segment`), so frames before a body moved
//! get its mask too.

use alloc::collections::BTreeMap;
use alloc::vec::Vec;
use core::fmt;

use kinematics_core::graph::{hcs, GraphError, HcsParams, HcsRule};

use crate::corners::CornerParams;
use crate::delaunay::{DelaunayError, TriangulationConsistency, TriangulationParams, VIOLATED};
use crate::features::{DriftParams, FeatureError, FeatureSet};
use crate::felzenszwalb::{Felzenszwalb, FelzenszwalbError, FelzenszwalbParams};
use crate::fixation::{EdgeMap, EdgeParams, FixationError, FixationParams, FixationSegmenter};
use crate::fundamental::{
    ransac_fundamental, sampson_distance_sq, FundamentalError, FundamentalParams, JLinkage,
    UNCLUSTERED,
};
use crate::image::{gray_from_rgb_pixel, ImageError, ImageView, ImageViewMut, Rgb8};
use crate::klt::{KltError, KltParams, KltTracker};
use crate::predictors::{
    FeatureGraph, GlobalBeliefs, PredictorError, PredictorParams, TrackSample, Trajectories,
    TrajectoryWindow,
};

/// Static scene label of masks and features.
pub const STATIC_LABEL: u8 = 0;

/// RANSAC samples of the test whether two moving clusters move as one.
const MERGE_HYPOTHESES: usize = 200;

/// A feature's label votes over the windows that clustered it: the moving body it was found on
/// most often (ties: the lower label) among those it was found on more often than it
/// contradicted their motion, else static.
#[derive(Debug, Clone, Default, PartialEq)]
struct Votes {
    /// Whether a window clustered it.
    clustered: bool,
    /// `(label, windows)`, moving labels only.
    moving: Vec<(u8, u32)>,
    /// `(label, windows)`: windows in which the body moved while the feature, not yet found on
    /// it, stood still off the body's epipolar geometry. A background feature that the body's
    /// edge drags along as it occludes it moves with the body for a few frames before the
    /// drift test drops it; these windows outweigh that one vote.
    against: Vec<(u8, u32)>,
}

impl Votes {
    fn add(&mut self, label: u8) {
        self.clustered = true;
        if label == STATIC_LABEL {
            return;
        }
        match self.moving.iter_mut().find(|(l, _)| *l == label) {
            Some(v) => v.1 += 1,
            None => self.moving.push((label, 1)),
        }
    }

    /// A window in which body `label` moved and this feature stood still off its motion;
    /// counted only while the feature has no vote for `label`.
    fn contradict(&mut self, label: u8) {
        if self.moving.iter().any(|v| v.0 == label) {
            return;
        }
        match self.against.iter_mut().find(|(l, _)| *l == label) {
            Some(v) => v.1 += 1,
            None => self.against.push((label, 1)),
        }
    }

    /// Whether this feature is known to be off body `label`: on another moving body, or
    /// static and seen standing still against `label`'s motion.
    fn keeps_out(&self, label: u8) -> bool {
        match self.label() {
            STATIC_LABEL => self.against.iter().any(|v| v.0 == label),
            l => l != label,
        }
    }

    /// Moves the votes for `from` to `to`.
    fn relabel(&mut self, from: u8, to: u8) {
        let n: u32 = self
            .moving
            .iter()
            .filter(|v| v.0 == from)
            .map(|v| v.1)
            .sum();
        self.moving.retain(|v| v.0 != from && v.0 != to);
        if n > 0 {
            self.moving.push((to, n));
        }
    }

    fn moving(&self) -> Option<u8> {
        let against = |l: u8| self.against.iter().find(|v| v.0 == l).map_or(0, |v| v.1);
        self.moving
            .iter()
            .filter(|v| v.1 > against(v.0))
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
            .map(|v| v.0)
    }

    fn label(&self) -> u8 {
        self.moving().unwrap_or(STATIC_LABEL)
    }
}

/// Parameters of [`GraphSegmenter`]; paper values where the paper gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraphSegmentParams {
    /// Features kept alive (default 300).
    pub features: usize,
    /// KLT.
    pub klt: KltParams,
    /// New features.
    pub corners: CornerParams,
    /// The appearance-drift test of tracked features (`None`: off). Without depth, a feature
    /// caught on an occluding edge (a door's, sweeping over the background) is only found by
    /// its changed appearance.
    pub drift: Option<DriftParams>,
    /// Frames of the interaction window (default 30: one second at 30 Hz).
    pub window_frames: usize,
    /// Cluster every this many frames once the window is full (default 5).
    pub cluster_every: usize,
    /// The pairwise predictors.
    pub predictors: PredictorParams,
    /// Colour segmentation for the colour predictor.
    pub colour: FelzenszwalbParams,
    /// Triangulation consistency.
    pub triangulation: TriangulationParams,
    /// Fundamental-matrix hypotheses and J-Linkage.
    pub fundamental: FundamentalParams,
    /// HCS (default: clusters of 5 features or more; connectivity 0.5, since the long-distance
    /// predictor joins only features within 160 px, so a body's graph is local and its min cut
    /// grows with a feature's neighbourhood, not with the body's size).
    ///
    /// The default is exact HCS with Hartuv & Shamir's `n / 2` rule, which on such a local
    /// graph peels the static background node by node, a minimum cut each (500 features: 259
    /// cuts, half the features noise, ~200 ms). [`GraphSegmentParams::FAST_HCS`] is the
    /// alternative for local graphs, ~40× faster on 500 features.
    pub hcs: HcsParams,
    /// A cluster whose median feature displacement over the window is below this is static
    /// (px, default 3).
    pub static_px: f32,
    /// Two moving clusters of a window are one body when one fundamental matrix (RANSAC) has
    /// at least this share of each as inliers (default 0.9).
    pub merge_inliers: f32,
    /// The inlier distance of that test (px, default 2: the window's first and last frames
    /// are a second apart, and tracks drift by a pixel or so over it).
    pub merge_inlier_px: f64,
    /// Fixation edge map.
    pub edges: EdgeParams,
    /// Fixation contour.
    pub fixation: FixationParams,
    /// Most fixation points per body and frame, spread over its features (default 48).
    pub max_fixations: usize,
    /// A pixel is on a body when at least this share of its fixation regions hold it (default
    /// 0.3; the paper's union is any share above 0).
    pub fixation_share: f32,
    /// Whether a body's fixation contours keep out the frame's features of other labels,
    /// static ones included ([`FixationSegmenter::segment_excluding`]; default true). The
    /// paper's contours know only the fixation; a cabinet's door and its carcass, alike in
    /// colour, have too weak an edge between them to stop a contour.
    pub exclude_other_features: bool,
    /// Colour completion of the masks: a segment of the frame's colour segmentation
    /// ([`colour`](Self::colour), Felzenszwalb–Huttenlocher) of which at least this share is
    /// in a body's mask joins the mask whole (default `Some(0.5)`; `None`: off). Fixation
    /// contours stop at strong edges inside a body (a drawer front's rim, a door's
    /// blotches) that no fixation lies beyond; the segment they cut through is most often the
    /// body's own. Costs one colour segmentation per masked frame.
    pub colour_completion: Option<f32>,
    /// Re-identification of lost bodies: a new moving cluster whose features' bounding box
    /// meets, within this margin, that of a body none of whose features are left (px,
    /// default 10) is that body again (the one of largest overlap). A flap turning edge-on
    /// loses every feature and shows its other face a second later. `f32::NEG_INFINITY`
    /// turns it off.
    pub reidentify_px: f32,
}

impl GraphSegmentParams {
    /// HCS for the local feature graph: the half-mean-degree rule at connectivity 0.75 with
    /// low-degree peeling ([`kinematics_core::graph`]'s module docs). On issue 6's 500-feature
    /// graph bench it clusters in ~6 ms instead of ~250 ms (box 61 of its 62 features kept,
    /// background 420 features, 19 noise; the exact default: 62, 182 and 256). On the rendered
    /// scenes (purity; IoU per moving body), exact default → this: drawer 0.988; 0.860 →
    /// 0.988; 0.857, door 0.966; 0.765 → 0.953; 0.755, flapbox 0.946; 0.868 → 0.922; 0.871,
    /// train 0.934; 0.900, 0.672 → 0.946; 0.885, 0.814, laptop 0.747; 0.371, 0.503 → 0.728;
    /// 0.365, 0.497. Not the default: the paper's rule is `n / 2`, and neither is better on
    /// every scene.
    pub const FAST_HCS: HcsParams = HcsParams {
        min_cluster_size: 5,
        connectivity: 0.75,
        rule: HcsRule::HalfMeanDegree,
        peel_low_degree: true,
    };
}

impl Default for GraphSegmentParams {
    fn default() -> Self {
        Self {
            features: 300,
            klt: KltParams::default(),
            corners: CornerParams::default(),
            drift: Some(DriftParams::default()),
            window_frames: 30,
            cluster_every: 5,
            predictors: PredictorParams::default(),
            colour: FelzenszwalbParams::default(),
            triangulation: TriangulationParams::default(),
            fundamental: FundamentalParams::default(),
            hcs: HcsParams {
                min_cluster_size: 5,
                connectivity: 0.5,
                ..HcsParams::default()
            },
            static_px: 3.0,
            merge_inliers: 0.9,
            merge_inlier_px: 2.0,
            edges: EdgeParams::default(),
            fixation: FixationParams::default(),
            max_fixations: 48,
            fixation_share: 0.3,
            exclude_other_features: true,
            colour_completion: Some(0.5),
            reidentify_px: 10.0,
        }
    }
}

/// Why a frame could not be segmented.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum SegmentError {
    /// Invalid parameters (the field).
    InvalidParams(&'static str),
    /// The frame differs in size from the first.
    SizeChanged {
        /// The first frame's size.
        expected: (usize, usize),
        /// This frame's.
        got: (usize, usize),
    },
    /// A scratch image could not be formed.
    Image(ImageError),
    /// Tracking.
    Klt(KltError),
    /// Feature upkeep.
    Features(FeatureError),
    /// The predictors.
    Predictors(PredictorError),
    /// Colour segmentation.
    Colour(FelzenszwalbError),
    /// Triangulation consistency.
    Triangulation(DelaunayError),
    /// Fundamental-matrix clustering.
    Fundamental(FundamentalError),
    /// Clustering.
    Graph(GraphError),
    /// Fixation-based segmentation.
    Fixation(FixationError),
}

impl fmt::Display for SegmentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParams(field) => write!(f, "invalid segmentation parameter {field}"),
            Self::SizeChanged { expected, got } => write!(
                f,
                "the frame is {}x{} but the stream started at {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            Self::Image(e) => write!(f, "{e}"),
            Self::Klt(e) => write!(f, "tracking: {e}"),
            Self::Features(e) => write!(f, "features: {e}"),
            Self::Predictors(e) => write!(f, "predictors: {e}"),
            Self::Colour(e) => write!(f, "colour segmentation: {e}"),
            Self::Triangulation(e) => write!(f, "triangulation: {e}"),
            Self::Fundamental(e) => write!(f, "fundamental matrix: {e}"),
            Self::Graph(e) => write!(f, "clustering: {e}"),
            Self::Fixation(e) => write!(f, "fixation segmentation: {e}"),
        }
    }
}

impl core::error::Error for SegmentError {}

/// One cluster of a window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowCluster {
    /// Its feature ids.
    pub features: Vec<u64>,
    /// Median displacement of its features over the window (px).
    pub median_motion_px: f32,
    /// The label it was given ([`STATIC_LABEL`] when static).
    pub label: u8,
}

/// What one clustering found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WindowReport {
    /// The frame index that ended the window.
    pub end_frame: usize,
    /// Features seen through the whole window.
    pub features: usize,
    /// Clusters, static ones included.
    pub clusters: Vec<WindowCluster>,
    /// Features in no cluster (tracking noise).
    pub noise: usize,
}

/// Paper 000's segmenter; see the module docs.
#[derive(Debug, Clone)]
pub struct GraphSegmenter {
    params: GraphSegmentParams,
    tracker: KltTracker,
    set: FeatureSet,
    gray: Vec<u8>,
    size: Option<(usize, usize)>,
    frames: usize,
    window: TrajectoryWindow,
    tracks: Trajectories,
    fh: Felzenszwalb,
    colour_labels: Vec<u32>,
    triangulation: TriangulationConsistency,
    tri_edges: Vec<(u32, u32, f32)>,
    violations: Vec<(u32, u32)>,
    jlinkage: JLinkage,
    jl_labels: Vec<u32>,
    motion: Vec<Option<u32>>,
    first: Vec<[f32; 2]>,
    last: Vec<[f32; 2]>,
    graph: FeatureGraph,
    votes: BTreeMap<u64, Votes>,
    /// Body → the body its left-behind features became.
    split_into: BTreeMap<u8, u8>,
    /// Moving body → the bounding box `[x0, y0, x1, y1]` of its features at the end of the last
    /// window that had any.
    last_seen: BTreeMap<u8, [f32; 4]>,
    displacement: Vec<f32>,
    union_first: Vec<[f32; 2]>,
    union_last: Vec<[f32; 2]>,
    inliers: Vec<bool>,
    next_label: u8,
    edge_map: EdgeMap,
    fixation: FixationSegmenter,
    points: Vec<[f32; 2]>,
    /// A body's outside points in [`mask`](Self::mask).
    outside: Vec<[f32; 2]>,
    /// Per colour segment: its pixels, and those inside the body (colour completion).
    segment_pixels: Vec<u32>,
    segment_inside: Vec<u32>,
    body_mask: Vec<u8>,
    coverage: Vec<u16>,
}

impl GraphSegmenter {
    /// A segmenter.
    ///
    /// # Errors
    /// [`SegmentError::InvalidParams`], [`SegmentError::Klt`], [`SegmentError::Fixation`] for
    /// parameters out of range.
    pub fn new(params: GraphSegmentParams) -> Result<Self, SegmentError> {
        if params.window_frames < 2 {
            return Err(SegmentError::InvalidParams("window_frames (at least 2)"));
        }
        if params.cluster_every == 0 {
            return Err(SegmentError::InvalidParams("cluster_every (at least 1)"));
        }
        if !(params.static_px.is_finite() && params.static_px >= 0.0) {
            return Err(SegmentError::InvalidParams("static_px"));
        }
        if params.reidentify_px.is_nan() {
            return Err(SegmentError::InvalidParams("reidentify_px (not NaN)"));
        }
        if !(0.0..=1.0).contains(&params.fixation_share) {
            return Err(SegmentError::InvalidParams("fixation_share (0 to 1)"));
        }
        if params
            .colour_completion
            .is_some_and(|c| !(c > 0.0 && c <= 1.0))
        {
            return Err(SegmentError::InvalidParams(
                "colour_completion (above 0, at most 1)",
            ));
        }
        params
            .predictors
            .validate()
            .map_err(SegmentError::Predictors)?;
        params.hcs.validate().map_err(SegmentError::Graph)?;
        params.colour.validate().map_err(SegmentError::Colour)?;
        params.edges.validate().map_err(SegmentError::Fixation)?;
        Ok(Self {
            params,
            tracker: KltTracker::new(params.klt).map_err(SegmentError::Klt)?,
            set: FeatureSet::new(params.features, params.corners),
            gray: Vec::new(),
            size: None,
            frames: 0,
            window: TrajectoryWindow::new(params.window_frames),
            tracks: Trajectories::new(params.window_frames),
            fh: Felzenszwalb::new(params.colour),
            colour_labels: Vec::new(),
            triangulation: TriangulationConsistency::new(params.triangulation),
            tri_edges: Vec::new(),
            violations: Vec::new(),
            jlinkage: JLinkage::new(params.fundamental).map_err(SegmentError::Fundamental)?,
            jl_labels: Vec::new(),
            motion: Vec::new(),
            first: Vec::new(),
            last: Vec::new(),
            graph: FeatureGraph::new(),
            votes: BTreeMap::new(),
            split_into: BTreeMap::new(),
            last_seen: BTreeMap::new(),
            displacement: Vec::new(),
            union_first: Vec::new(),
            union_last: Vec::new(),
            inliers: Vec::new(),
            next_label: 1,
            edge_map: EdgeMap::new(),
            fixation: FixationSegmenter::new(params.fixation).map_err(SegmentError::Fixation)?,
            points: Vec::new(),
            outside: Vec::new(),
            segment_pixels: Vec::new(),
            segment_inside: Vec::new(),
            body_mask: Vec::new(),
            coverage: Vec::new(),
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &GraphSegmentParams {
        &self.params
    }

    /// Frames pushed.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The features tracked in the last frame.
    #[must_use]
    pub fn features(&self) -> &[crate::features::Feature] {
        self.set.features()
    }

    /// The body label of feature `id` (`Some(STATIC_LABEL)` on the static scene), `None` while
    /// it has not been clustered.
    #[must_use]
    pub fn label_of(&self, id: u64) -> Option<u8> {
        self.votes
            .get(&id)
            .filter(|v| v.clustered)
            .map(Votes::label)
    }

    /// Every labelled feature with its label, in id order.
    pub fn labels(&self) -> impl Iterator<Item = (u64, u8)> + '_ {
        self.votes
            .iter()
            .filter(|(_, v)| v.clustered)
            .map(|(&id, v)| (id, v.label()))
    }

    /// The features of the last clustered window (ids) with their motion hypotheses (J-Linkage
    /// labels; empty when the fundamental-matrix predictor is off or had too few features).
    #[must_use]
    pub fn last_motion_labels(&self) -> (&[u64], &[Option<u32>]) {
        (self.tracks.ids(), &self.motion)
    }

    /// Moving body labels given so far: `1..=bodies()`.
    #[must_use]
    pub fn bodies(&self) -> u8 {
        self.next_label - 1
    }

    /// One frame: tracks the features, keeps their number up, and clusters when a window is
    /// due (then returns what it found).
    ///
    /// # Errors
    /// [`SegmentError::SizeChanged`] and the errors of the steps; the segmenter is unchanged
    /// when the frame is refused for its size.
    pub fn push_frame(
        &mut self,
        rgb: ImageView<'_, Rgb8>,
    ) -> Result<Option<WindowReport>, SegmentError> {
        let (w, h) = (rgb.width(), rgb.height());
        if let Some(size) = self.size {
            if size != (w, h) {
                return Err(SegmentError::SizeChanged {
                    expected: size,
                    got: (w, h),
                });
            }
        }
        self.gray.clear();
        for row in rgb.rows() {
            self.gray
                .extend(row.iter().map(|&p| gray_from_rgb_pixel(p)));
        }
        let gray = ImageView::new(w, h, w, &self.gray).map_err(SegmentError::Image)?;
        self.tracker.push_frame(gray).map_err(SegmentError::Klt)?;
        if self.size.is_some() {
            self.set
                .track(&self.tracker, None)
                .map_err(SegmentError::Features)?;
        }
        self.size = Some((w, h));
        self.set
            .replenish(gray, None)
            .map_err(SegmentError::Features)?;
        if let Some(drift) = &self.params.drift {
            self.set.check_drift(gray, drift);
        }
        let colour_at = |p: [f32; 2]| {
            let (x, y) = (
                (p[0] + 0.5).max(0.0) as usize,
                (p[1] + 0.5).max(0.0) as usize,
            );
            rgb.get(x.min(w - 1), y.min(h - 1)).unwrap_or([0; 3])
        };
        self.window.push_frame(self.set.features().iter().map(|f| {
            (
                f.id,
                TrackSample {
                    pos: f.pos,
                    colour: colour_at(f.pos),
                },
            )
        }));
        self.frames += 1;
        let due = self.frames >= self.params.window_frames
            && (self.frames - self.params.window_frames).is_multiple_of(self.params.cluster_every);
        if due {
            self.cluster(rgb).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Clusters the features seen through the window that ends with `rgb`.
    fn cluster(&mut self, rgb: ImageView<'_, Rgb8>) -> Result<WindowReport, SegmentError> {
        self.window.trajectories(&mut self.tracks);
        let n = self.tracks.len();
        let mut report = WindowReport {
            end_frame: self.frames - 1,
            features: n,
            ..WindowReport::default()
        };
        if n < 2 {
            return Ok(report);
        }
        let (w, h) = (rgb.width(), rgb.height());
        let on = self.params.predictors.enabled;
        self.tracks.positions_at(0, &mut self.first);
        self.tracks
            .positions_at(self.tracks.frames() - 1, &mut self.last);
        if on.colour {
            self.fh
                .segment_rgb(rgb, &mut self.colour_labels)
                .map_err(SegmentError::Colour)?;
        }
        self.violations.clear();
        if on.triangulation {
            match self
                .triangulation
                .edges(&self.first, &self.last, &mut self.tri_edges)
            {
                Ok(()) => self.violations.extend(
                    self.tri_edges
                        .iter()
                        .filter(|e| e.2 == VIOLATED)
                        .map(|e| (e.0, e.1)),
                ),
                // Too few distinct points to triangulate: no evidence either way.
                Err(DelaunayError::TooSmall { .. }) => {}
                Err(e) => return Err(SegmentError::Triangulation(e)),
            }
        }
        self.motion.clear();
        if on.fundamental {
            match self
                .jlinkage
                .cluster(&self.first, &self.last, &mut self.jl_labels)
            {
                Ok(_) => self.motion.extend(
                    self.jl_labels
                        .iter()
                        .map(|&l| (l != UNCLUSTERED).then_some(l)),
                ),
                // Fewer than 8 features: no hypothesis, no evidence either way.
                Err(FundamentalError::NotEnoughPoints { .. }) => {}
                Err(e) => return Err(SegmentError::Fundamental(e)),
            }
        }
        let labels = if on.colour {
            Some(ImageView::new(w, h, w, &self.colour_labels).map_err(SegmentError::Image)?)
        } else {
            None
        };
        let graph = self
            .graph
            .build(
                &self.tracks,
                &self.params.predictors,
                labels.as_ref(),
                GlobalBeliefs {
                    triangulation_violations: on.triangulation.then_some(&self.violations[..]),
                    motion_labels: (on.fundamental && self.motion.len() == n)
                        .then_some(&self.motion[..]),
                },
            )
            .map_err(SegmentError::Predictors)?;
        let found = hcs(&graph, &self.params.hcs).map_err(SegmentError::Graph)?;
        report.noise = found.noise.len();
        self.displacement.clear();
        self.displacement
            .extend(self.first.iter().zip(&self.last).map(|(a, b)| {
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                crate::math::sqrtf(dx * dx + dy * dy)
            }));
        // Moving clusters that one fundamental matrix explains are one body (HCS splits a body
        // wider than the long-distance reach); static ones stay apart, they are all label 0.
        let mut groups: Vec<(Vec<usize>, f32)> = Vec::new();
        for c in &found.clusters {
            let motion = median(c.iter().map(|&k| self.displacement[k]));
            let moving = motion > self.params.static_px;
            let mut merged = false;
            if moving && on.fundamental {
                let static_px = self.params.static_px;
                for g in groups.iter_mut().filter(|g| g.1 > static_px) {
                    if self.one_motion(&g.0, c) {
                        g.0.extend_from_slice(c);
                        g.1 = g.1.max(motion);
                        merged = true;
                        break;
                    }
                }
            }
            if !merged {
                groups.push((c.clone(), motion));
            }
        }
        let mut moved_of: Vec<(u8, Vec<usize>)> = Vec::new();
        for (members, motion) in groups {
            let ids: Vec<u64> = members.iter().map(|&k| self.tracks.id(k)).collect();
            let label = if motion > self.params.static_px {
                // Only the features that moved themselves vote for the body: a static feature
                // that HCS left in a moving cluster is not taken along.
                let moved_k: Vec<usize> = members
                    .iter()
                    .copied()
                    .filter(|&k| self.displacement[k] > self.params.static_px)
                    .collect();
                let moved: Vec<u64> = moved_k.iter().map(|&k| self.tracks.id(k)).collect();
                let label = self.moving_label(&moved, &members);
                for id in moved {
                    self.votes.entry(id).or_default().add(label);
                }
                moved_of.push((label, moved_k));
                label
            } else {
                for id in &ids {
                    self.votes.entry(*id).or_default().add(STATIC_LABEL);
                }
                STATIC_LABEL
            };
            report.clusters.push(WindowCluster {
                features: ids,
                median_motion_px: motion,
                label,
            });
        }
        if on.fundamental {
            for (label, moved) in &moved_of {
                self.contradict(*label, moved);
            }
            let moving: Vec<u8> = report
                .clusters
                .iter()
                .map(|c| c.label)
                .filter(|&l| l != STATIC_LABEL)
                .collect();
            for label in moving {
                self.split_left_behind(label, &report);
            }
        }
        self.note_last_seen();
        Ok(report)
    }

    /// The window's features that stood still while body `label` moved (its features `moved`)
    /// and that its epipolar geometry does not explain get a vote against it.
    fn contradict(&mut self, label: u8, moved: &[usize]) {
        if moved.len() < crate::fundamental::MIN_POINTS {
            return;
        }
        let Some(f) = self.fit_motion(moved, &[]) else {
            return;
        };
        let limit = self.params.merge_inlier_px * self.params.merge_inlier_px;
        for k in 0..self.tracks.len() {
            if self.displacement[k] <= self.params.static_px
                && sampson_distance_sq(&f, self.first[k], self.last[k]) > limit
            {
                self.votes
                    .entry(self.tracks.id(k))
                    .or_default()
                    .contradict(label);
            }
        }
    }

    /// A body some of whose features moved in this window while others, clustered as static,
    /// did not and break the epipolar constraint of the moving ones (a car left behind by its
    /// engine, not the slow features by a door's hinge): those others become a body of their
    /// own from now on.
    fn split_left_behind(&mut self, label: u8, report: &WindowReport) {
        let static_px = self.params.static_px;
        let index: BTreeMap<u64, usize> = self
            .tracks
            .ids()
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        let of_label = |id: &u64| self.votes.get(id).and_then(Votes::moving) == Some(label);
        let mut moved = Vec::new();
        let mut still = Vec::new();
        for c in &report.clusters {
            for id in c.features.iter().filter(|id| of_label(id)) {
                let k = index[id];
                if c.label == label && self.displacement[k] > static_px {
                    moved.push(k);
                } else if c.label == STATIC_LABEL {
                    still.push(k);
                }
            }
        }
        let min = crate::fundamental::MIN_POINTS.max(self.params.hcs.min_cluster_size);
        if moved.len() < crate::fundamental::MIN_POINTS || still.len() < min {
            return;
        }
        let Some(f) = self.fit_motion(&moved, &[]) else {
            return;
        };
        let limit = self.params.merge_inlier_px * self.params.merge_inlier_px;
        let left: Vec<usize> = still
            .into_iter()
            .filter(|&k| sampson_distance_sq(&f, self.first[k], self.last[k]) > limit)
            .collect();
        if left.len() < min {
            return;
        }
        // The body it split into before, if any, else a new one.
        let new = match self.split_into.get(&label) {
            Some(&l) => l,
            None if self.next_label < u8::MAX => {
                self.next_label += 1;
                self.split_into.insert(label, self.next_label - 1);
                self.next_label - 1
            }
            None => return,
        };
        for k in left {
            if let Some(v) = self.votes.get_mut(&self.tracks.id(k)) {
                v.relabel(label, new);
            }
        }
    }

    /// The fundamental matrix (RANSAC, [`GraphSegmentParams::merge_inlier_px`]) of the window's
    /// motion of features `a` and `b` together; `self.inliers` flags its inliers, `a` first.
    fn fit_motion(&mut self, a: &[usize], b: &[usize]) -> Option<nalgebra::Matrix3<f64>> {
        self.union_first.clear();
        self.union_last.clear();
        for &k in a.iter().chain(b) {
            self.union_first.push(self.first[k]);
            self.union_last.push(self.last[k]);
        }
        let params = FundamentalParams {
            hypotheses: MERGE_HYPOTHESES,
            inlier_px: self.params.merge_inlier_px,
            ..self.params.fundamental
        };
        ransac_fundamental(
            &self.union_first,
            &self.union_last,
            &params,
            &mut self.inliers,
        )
        .ok()
    }

    /// Whether one fundamental matrix explains the motion of the union of clusters `a` and `b`
    /// (RANSAC, at least [`GraphSegmentParams::merge_inliers`] of each as inliers).
    fn one_motion(&mut self, a: &[usize], b: &[usize]) -> bool {
        if self.fit_motion(a, b).is_none() {
            return false;
        }
        let share = |r: core::ops::Range<usize>| {
            let n = r.len().max(1) as f32;
            self.inliers[r].iter().filter(|&&i| i).count() as f32 / n
        };
        share(0..a.len()) >= self.params.merge_inliers
            && share(a.len()..a.len() + b.len()) >= self.params.merge_inliers
    }

    /// A lost body (none of its features in this window) that the new cluster `members`
    /// appears where it was last seen.
    fn reidentify(&self, members: &[usize]) -> Option<u8> {
        let mut here = EMPTY_BOX;
        for &k in members {
            grow(&mut here, self.first[k]);
        }
        // Bodies with at least a cluster's worth of features in this window are alive (a few
        // background tracks that a body's edge dragged along may keep its label).
        let alive = self.body_boxes();
        let m = self.params.reidentify_px;
        let mut best: Option<(f32, u8)> = None;
        for (&l, b) in self
            .last_seen
            .iter()
            .filter(|(l, _)| !alive.contains_key(l))
        {
            let w = here[2].min(b[2] + m) - here[0].max(b[0] - m);
            let h = here[3].min(b[3] + m) - here[1].max(b[1] - m);
            if w >= 0.0 && h >= 0.0 && best.is_none_or(|(a, _)| w * h > a) {
                best = Some((w * h, l));
            }
        }
        best.map(|(_, l)| l)
    }

    /// Records where each moving body with at least a cluster's worth of features in this
    /// window has them at its end.
    fn note_last_seen(&mut self) {
        let boxes = self.body_boxes();
        self.last_seen.extend(boxes);
    }

    /// Per moving body with at least a cluster's worth of features in this window: the
    /// bounding box `[x0, y0, x1, y1]` of their positions at its end.
    fn body_boxes(&self) -> BTreeMap<u8, [f32; 4]> {
        let mut boxes: BTreeMap<u8, ([f32; 4], usize)> = BTreeMap::new();
        for (k, id) in self.tracks.ids().iter().enumerate() {
            if let Some(l) = self.votes.get(id).and_then(Votes::moving) {
                let (b, n) = boxes.entry(l).or_insert((EMPTY_BOX, 0));
                grow(b, self.last[k]);
                *n += 1;
            }
        }
        let min = self.params.hcs.min_cluster_size;
        boxes
            .into_iter()
            .filter(|(_, (_, n))| *n >= min)
            .map(|(l, (b, _))| (l, b))
            .collect()
    }

    /// The label of a moving cluster from its features that moved: the body most of them have
    /// voted for, else a new one.
    fn moving_label(&mut self, moved: &[u64], members: &[usize]) -> u8 {
        let known = majority(
            moved
                .iter()
                .filter_map(|id| self.votes.get(id).and_then(Votes::moving)),
        );
        if let Some(l) = known {
            return l;
        }
        // A part of a known body that HCS cut off with none of its known features: the body
        // whose moving features of this window one fundamental matrix explains with it.
        if self.params.predictors.enabled.fundamental {
            for label in 1..self.next_label {
                let body: Vec<usize> = (0..self.tracks.len())
                    .filter(|&k| {
                        self.displacement[k] > self.params.static_px
                            && self.votes.get(&self.tracks.id(k)).and_then(Votes::moving)
                                == Some(label)
                    })
                    .collect();
                if body.len() >= crate::fundamental::MIN_POINTS && self.one_motion(&body, members) {
                    return label;
                }
            }
        }
        if let Some(l) = self.reidentify(members) {
            return l;
        }
        if self.next_label < u8::MAX {
            self.next_label += 1;
            self.next_label - 1
        } else {
            // Out of labels: the last one takes the rest.
            u8::MAX - 1
        }
    }

    /// The body masks of a frame: `mask` (the frame's size) gets each body's label where the
    /// union of the fixation segmentations around its features `(id, position)` lies (the
    /// lower label where two bodies overlap), 0 elsewhere. `features` are the frame's tracked
    /// features; those without a moving label are not fixation points.
    ///
    /// # Errors
    /// [`SegmentError::Fixation`] (a mask of the wrong size, a position outside the frame).
    pub fn mask(
        &mut self,
        rgb: ImageView<'_, Rgb8>,
        features: &[(u64, [f32; 2])],
        mut mask: ImageViewMut<'_, u8>,
    ) -> Result<(), SegmentError> {
        let (w, h) = (rgb.width(), rgb.height());
        if (mask.width(), mask.height()) != (w, h) {
            return Err(SegmentError::SizeChanged {
                expected: (w, h),
                got: (mask.width(), mask.height()),
            });
        }
        mask.fill(0);
        let mut bodies: Vec<u8> = features
            .iter()
            .filter_map(|(id, _)| self.label_of(*id))
            .filter(|&l| l != STATIC_LABEL)
            .collect();
        bodies.sort_unstable();
        bodies.dedup();
        if bodies.is_empty() {
            return Ok(());
        }
        self.edge_map
            .update(rgb, &self.params.edges)
            .map_err(SegmentError::Fixation)?;
        let segments = if self.params.colour_completion.is_some() {
            self.fh
                .segment_rgb(rgb, &mut self.colour_labels)
                .map_err(SegmentError::Colour)?
        } else {
            0
        };
        self.segment_pixels.clear();
        self.segment_pixels.resize(segments, 0);
        if segments > 0 {
            for &l in &self.colour_labels {
                self.segment_pixels[l as usize] += 1;
            }
        }
        let inside = |p: [f32; 2]| {
            p[0] > -0.5 && p[1] > -0.5 && p[0] < w as f32 - 0.5 && p[1] < h as f32 - 0.5
        };
        for &body in bodies.iter().rev() {
            let votes = &self.votes;
            self.outside.clear();
            if self.params.exclude_other_features {
                self.outside.extend(
                    features
                        .iter()
                        .filter(|(id, p)| {
                            votes
                                .get(id)
                                .filter(|v| v.clustered)
                                .is_some_and(|v| v.keeps_out(body))
                                && inside(*p)
                        })
                        .map(|(_, p)| *p),
                );
            }
            self.points.clear();
            self.points.extend(
                features
                    .iter()
                    .filter(|(id, p)| votes.get(id).map(Votes::label) == Some(body) && inside(*p))
                    .map(|(_, p)| *p),
            );
            spread(&mut self.points, self.params.max_fixations);
            if self.points.is_empty() {
                continue;
            }
            // Per pixel: how many fixation regions hold it.
            self.coverage.clear();
            self.coverage.resize(w * h, 0);
            for &p in &self.points {
                self.body_mask.clear();
                self.body_mask.resize(w * h, 0);
                let out =
                    ImageViewMut::new(w, h, w, &mut self.body_mask).map_err(SegmentError::Image)?;
                self.fixation
                    .segment_excluding(&self.edge_map, p, &self.outside, out)
                    .map_err(SegmentError::Fixation)?;
                for (c, &m) in self.coverage.iter_mut().zip(&self.body_mask) {
                    *c += u16::from(m);
                }
            }
            // The paper takes the union; a contour that escapes along background texture then
            // spills over the whole scene, so a pixel needs a share of the regions.
            let need = (crate::math::ceilf(self.params.fixation_share * self.points.len() as f32)
                as u16)
                .max(1);
            if let Some(share) = self.params.colour_completion {
                self.complete_by_colour(need, share);
            }
            for y in 0..h {
                let (Some(row), src) = (mask.row_mut(y), &self.coverage[y * w..y * w + w]) else {
                    continue;
                };
                for (o, &c) in row.iter_mut().zip(src) {
                    if c >= need {
                        *o = body;
                    }
                }
            }
        }
        Ok(())
    }
}

impl GraphSegmenter {
    /// Colour completion of one body's coverage: every colour segment (`colour_labels`, with
    /// `segment_pixels` counted) of which at least `share` has `need` fixation regions or more
    /// gets `need` everywhere.
    fn complete_by_colour(&mut self, need: u16, share: f32) {
        self.segment_inside.clear();
        self.segment_inside.resize(self.segment_pixels.len(), 0);
        for (&l, &c) in self.colour_labels.iter().zip(&self.coverage) {
            if c >= need {
                self.segment_inside[l as usize] += 1;
            }
        }
        for (c, &l) in self.coverage.iter_mut().zip(&self.colour_labels) {
            let l = l as usize;
            if self.segment_inside[l] as f32 >= share * self.segment_pixels[l] as f32 {
                *c = (*c).max(need);
            }
        }
    }
}

/// The bounding box `[x0, y0, x1, y1]` of no point.
const EMPTY_BOX: [f32; 4] = [
    f32::INFINITY,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NEG_INFINITY,
];

/// Grows bounding box `b` to hold `p`.
fn grow(b: &mut [f32; 4], p: [f32; 2]) {
    *b = [
        b[0].min(p[0]),
        b[1].min(p[1]),
        b[2].max(p[0]),
        b[3].max(p[1]),
    ];
}

/// Keeps at most `max` of `points`, evenly spaced in their order.
fn spread(points: &mut Vec<[f32; 2]>, max: usize) {
    let n = points.len();
    if n <= max || max == 0 {
        return;
    }
    for k in 0..max {
        points[k] = points[k * n / max];
    }
    points.truncate(max);
}

/// The most frequent value (the smallest among ties), `None` when there is none.
fn majority<T: Ord + Copy>(values: impl Iterator<Item = T>) -> Option<T> {
    let mut counts: BTreeMap<T, usize> = BTreeMap::new();
    for v in values {
        *counts.entry(v).or_default() += 1;
    }
    let best = counts.values().copied().max()?;
    counts.into_iter().find(|(_, c)| *c == best).map(|(v, _)| v)
}

/// The median of `values` (0 when empty).
fn median(values: impl Iterator<Item = f32>) -> f32 {
    let mut v: Vec<f32> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    /// A smooth pseudo-random texture value at `(x, y)`.
    fn texture(x: f32, y: f32, seed: f32) -> u8 {
        let v = (x * 0.31 + seed).sin() * (y * 0.23 - seed).cos()
            + (x * 0.07 + y * 0.11 + 2.0 * seed).sin();
        (128.0 + 60.0 * v) as u8
    }

    /// A textured background and a textured 120×100 square sliding right 2 px per frame from
    /// frame 10 on.
    fn frame(k: usize) -> Image<Rgb8> {
        square_frame(Some(2.0 * k.saturating_sub(10) as f32), 7.0, true)
    }

    /// The background (textured or plain), with the square (texture `seed`) `shift` px right
    /// of its start.
    fn square_frame(shift: Option<f32>, seed: f32, textured: bool) -> Image<Rgb8> {
        let (w, h) = (320, 240);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let (sx, sy) = (x - 80.0 - shift.unwrap_or(f32::NAN), y - 70.0);
                if (0.0..120.0).contains(&sx) && (0.0..100.0).contains(&sy) {
                    let t = texture(1.5 * sx, 1.5 * sy, seed);
                    [t, 255 - t, 60]
                } else if textured {
                    let t = texture(x, y, 1.0);
                    [t, t, t / 2]
                } else {
                    [120, 120, 60]
                }
            })
            .collect();
        Image::from_vec(w, h, data).unwrap()
    }

    #[test]
    fn a_sliding_square_is_one_moving_body_with_its_mask() {
        let params = GraphSegmentParams {
            features: 200,
            window_frames: 15,
            // Bilinear 9×9 patches of this synthetic high-frequency texture decorrelate at
            // sub-pixel shifts; the drift test has its own tests.
            drift: None,
            ..GraphSegmentParams::default()
        };
        let mut seg = GraphSegmenter::new(params).unwrap();
        let mut reports = Vec::new();
        for k in 0..40 {
            if let Some(r) = seg.push_frame(frame(k).view()).unwrap() {
                reports.push((
                    r.end_frame,
                    r.features,
                    r.noise,
                    r.clusters
                        .iter()
                        .map(|c| (c.label, c.features.len(), c.median_motion_px))
                        .collect::<Vec<_>>(),
                ));
            }
        }
        assert_eq!(seg.bodies(), 1, "{reports:?}");
        let (mut on_square, mut off_square) = (0, 0);
        let shift = 2.0 * 29.0;
        for f in seg.features() {
            // On the square or its border (features on its top and bottom edges slide along).
            let inside = (76.0 + shift..204.0 + shift).contains(&f.pos[0])
                && (66.0..174.0).contains(&f.pos[1]);
            match (seg.label_of(f.id), inside) {
                (Some(1), true) => on_square += 1,
                (Some(1), false) => off_square += 1,
                _ => {}
            }
        }
        let labels: Vec<_> = seg
            .features()
            .iter()
            .map(|f| (f.pos, seg.label_of(f.id)))
            .collect();
        // Most of the body's features are on the square (a few on the background by its edges
        // were dragged along by their windows).
        assert!(
            on_square >= 10 && 4 * off_square <= on_square,
            "{on_square} {off_square} {labels:?}"
        );
        let features: Vec<(u64, [f32; 2])> = seg.features().iter().map(|f| (f.id, f.pos)).collect();
        let mut mask = Image::new(320, 240, 0u8).unwrap();
        seg.mask(frame(39).view(), &features, mask.view_mut())
            .unwrap();
        // The square's centre is on the body, a far corner of the background is not.
        assert_eq!(mask.get(140 + 58, 120), Some(1));
        assert_eq!(mask.get(5, 5), Some(0));
    }

    /// The square slides over a plain background, vanishes (its features lost) and comes back
    /// where it was with its other face: the same body again, unless re-identification is
    /// off.
    #[test]
    fn a_body_that_comes_back_where_it_was_lost_is_the_same_body() {
        let run = |reidentify_px: f32| {
            let params = GraphSegmentParams {
                features: 200,
                window_frames: 15,
                reidentify_px,
                ..GraphSegmentParams::default()
            };
            let mut seg = GraphSegmenter::new(params).unwrap();
            let mut left = usize::MAX;
            for k in 0..85usize {
                let img = match k {
                    0..30 => square_frame(Some(2.0 * k.saturating_sub(5) as f32), 7.0, false),
                    30..45 => square_frame(None, 7.0, false),
                    _ => square_frame(Some(50.0 + 2.0 * (k - 45) as f32), 3.0, false),
                };
                seg.push_frame(img.view()).unwrap();
                if k == 44 {
                    left = seg
                        .features()
                        .iter()
                        .filter(|f| seg.label_of(f.id) == Some(1))
                        .count();
                }
            }
            (left, seg.bodies())
        };
        let (left, bodies) = run(10.0);
        assert_eq!(left, 0, "features of the body left while it is gone");
        assert_eq!(bodies, 1);
        assert_eq!(run(f32::NEG_INFINITY).1, 2);
    }

    #[test]
    fn bad_input_is_refused() {
        let d = GraphSegmentParams::default();
        for bad in [
            GraphSegmentParams {
                window_frames: 1,
                ..d
            },
            GraphSegmentParams {
                fixation_share: 1.5,
                ..d
            },
            GraphSegmentParams {
                colour_completion: Some(0.0),
                ..d
            },
            GraphSegmentParams {
                colour_completion: Some(f32::NAN),
                ..d
            },
            GraphSegmentParams {
                reidentify_px: f32::NAN,
                ..d
            },
        ] {
            assert!(
                matches!(
                    GraphSegmenter::new(bad),
                    Err(SegmentError::InvalidParams(_))
                ),
                "{bad:?}"
            );
        }
        let mut seg = GraphSegmenter::new(GraphSegmentParams::default()).unwrap();
        seg.push_frame(frame(0).view()).unwrap();
        let small = Image::new(10, 10, [0u8; 3]).unwrap();
        assert_eq!(
            seg.push_frame(small.view()),
            Err(SegmentError::SizeChanged {
                expected: (320, 240),
                got: (10, 10)
            })
        );
        assert_eq!(seg.frames(), 1);
        let mut mask = Image::new(5, 5, 0u8).unwrap();
        assert!(seg.mask(frame(0).view(), &[], mask.view_mut()).is_err());
    }

    #[test]
    fn votes_majority_and_spread() {
        let mut v = Votes::default();
        assert_eq!(v.label(), STATIC_LABEL);
        v.add(STATIC_LABEL);
        v.add(2);
        v.add(3);
        v.add(3);
        assert_eq!(v.label(), 3);
        v.relabel(3, 4);
        assert_eq!(v.label(), 4);
        // Windows against a body outweigh as many votes for it; counted only before the first.
        let mut v = Votes::default();
        for _ in 0..3 {
            v.contradict(1);
        }
        v.add(1);
        assert_eq!(v.label(), STATIC_LABEL);
        assert!(v.keeps_out(1) && !v.keeps_out(2));
        for _ in 0..2 {
            v.add(1);
            v.contradict(1);
        }
        assert_eq!(v.label(), STATIC_LABEL);
        v.add(1);
        assert_eq!(v.label(), 1);
        assert!(!v.keeps_out(1) && v.keeps_out(2));
        assert_eq!(majority([5, 1, 5, 1].into_iter()), Some(1));
        assert_eq!(majority(core::iter::empty::<u8>()), None);
        assert_eq!(median([3.0, f32::NAN, 1.0, 2.0].into_iter()), 2.0);
        let mut p: Vec<[f32; 2]> = (0..10).map(|i| [i as f32, 0.0]).collect();
        spread(&mut p, 3);
        assert_eq!(p, [[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]]);
    }
}
