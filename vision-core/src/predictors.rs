//! Feature trajectories and the pairwise predictors of paper 000 (Katz, Orthey & Brock): each
//! predictor gives a belief that two tracked features lie on the same rigid body, the edge
//! weight between them is the product of the beliefs, and clustering the weighted graph (HCS,
//! [`kinematics_core::graph::hcs`]) finds the rigid bodies.
//!
//! The four pairwise predictors here follow the paper's definitions, thresholds as named
//! parameters ([`PredictorParams`]); `δ` is the image distance of two features (px):
//!
//! ```text
//! relative motion   1    if max_t δ(t) − min_t δ(t) < 5 px over the window, else ½
//! short distance    1    if δ < 10 px, else ½
//! long distance     ½    if δ < 30 px,  0 if δ > 160 px,  else 1 − (½ + (δ − 30) / (2 · (160 − 30)))
//! colour regions    1 − (n − 2) / 4  for n ≤ 5 regions between the features, else ½
//! ```
//!
//! Distances are taken in the window's last frame, the one being segmented. For the colour
//! predictor, `n` counts the colour regions (of a segmentation such as
//! Felzenszwalb–Huttenlocher's) that the straight segment between the two features passes
//! through, the features' own regions included: `n = 1` in one region. The paper's formula then
//! gives 1.25 in one region and 1 for neighbouring regions, falling by ¼ per region; it is kept
//! as written (weights above 1 strengthen an edge, which is all a product of beliefs needs).
//!
//! The two global predictors, triangulation consistency and fundamental-matrix motion
//! hypotheses, see all features at once; [`FeatureGraph::build`] takes their results as a set
//! of violated pairs (belief 0, others 1) and a motion label per feature (1 when two features
//! share a label, 0 when they differ, ½ when either has none).

use alloc::collections::BTreeMap;
use alloc::vec::Vec;
use core::fmt;

use kinematics_core::graph::{Graph, GraphError};

use crate::image::{ImageView, Rgb8};
use crate::math::sqrtf;

/// One feature's sample in a frame: its position (px) and colour there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackSample {
    /// Position `[u, v]` (px).
    pub pos: [f32; 2],
    /// Colour under the feature.
    pub colour: Rgb8,
}

/// Trajectories of the features tracked through a whole window of frames: feature `k` has one
/// sample per frame, `f_k(t) = (u, v, colour)` for `t` in `0..frames`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectories {
    frames: usize,
    ids: Vec<u64>,
    /// Row `k` = the `frames` samples of feature `k`.
    samples: Vec<TrackSample>,
}

impl Trajectories {
    /// Empty trajectories over windows of `frames` frames.
    #[must_use]
    pub fn new(frames: usize) -> Self {
        Self {
            frames,
            ids: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// Removes all features, keeping the window length and the buffers.
    pub fn clear(&mut self) {
        self.ids.clear();
        self.samples.clear();
    }

    /// Adds feature `id` with its samples, one per frame of the window.
    ///
    /// # Errors
    /// [`PredictorError::WrongLength`] when `samples` does not have one entry per frame,
    /// [`PredictorError::NotFinite`] for a non-finite position.
    pub fn push(&mut self, id: u64, samples: &[TrackSample]) -> Result<(), PredictorError> {
        if samples.len() != self.frames {
            return Err(PredictorError::WrongLength {
                expected: self.frames,
                got: samples.len(),
            });
        }
        if samples
            .iter()
            .any(|s| !(s.pos[0].is_finite() && s.pos[1].is_finite()))
        {
            return Err(PredictorError::NotFinite { id });
        }
        self.ids.push(id);
        self.samples.extend_from_slice(samples);
        Ok(())
    }

    /// Frames per trajectory.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of features.
    #[must_use]
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there are no features.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The id of feature `k`.
    #[must_use]
    pub fn id(&self, k: usize) -> u64 {
        self.ids[k]
    }

    /// The ids, in feature order.
    #[must_use]
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// The samples of feature `k`, one per frame.
    #[must_use]
    pub fn trajectory(&self, k: usize) -> &[TrackSample] {
        &self.samples[k * self.frames..(k + 1) * self.frames]
    }

    /// Feature `k`'s position in frame `t`.
    #[must_use]
    pub fn position(&self, k: usize, t: usize) -> [f32; 2] {
        self.samples[k * self.frames + t].pos
    }

    /// All features' positions in frame `t`, in feature order, into `out`.
    pub fn positions_at(&self, t: usize, out: &mut Vec<[f32; 2]>) {
        out.clear();
        out.extend((0..self.len()).map(|k| self.position(k, t)));
    }
}

/// A sliding window over a stream of tracked features: push each frame's features, then take
/// the trajectories of those seen in every one of the last `frames` frames.
#[derive(Debug, Clone, Default)]
pub struct TrajectoryWindow {
    frames: usize,
    /// Frames pushed so far.
    pushed: u64,
    /// Per feature id: the frame index of its first sample in `samples` and its recent samples,
    /// oldest first, at most `frames`.
    tracks: BTreeMap<u64, (u64, Vec<TrackSample>)>,
}

impl TrajectoryWindow {
    /// A window of `frames` frames (at least 2 for any motion to show).
    #[must_use]
    pub fn new(frames: usize) -> Self {
        Self {
            frames,
            pushed: 0,
            tracks: BTreeMap::new(),
        }
    }

    /// The window length.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Frames pushed so far.
    #[must_use]
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// One frame's features, `(id, sample)`. Features not in it are lost: a feature must be
    /// seen in consecutive frames to have a trajectory.
    pub fn push_frame(&mut self, features: impl IntoIterator<Item = (u64, TrackSample)>) {
        let frame = self.pushed;
        for (id, s) in features {
            let track = self
                .tracks
                .entry(id)
                .or_insert_with(|| (frame, Vec::with_capacity(self.frames)));
            // A gap restarts the track.
            if track.0 + track.1.len() as u64 != frame {
                *track = (frame, Vec::with_capacity(self.frames));
            }
            if track.1.len() == self.frames {
                track.1.remove(0);
                track.0 += 1;
            }
            track.1.push(s);
        }
        self.pushed += 1;
        // Tracks that did not get this frame are gone.
        self.tracks
            .retain(|_, (first, samples)| *first + samples.len() as u64 == frame + 1);
    }

    /// The trajectories of the features seen in each of the last `frames` frames (all of
    /// them: nothing while fewer frames have been pushed), in id order.
    pub fn trajectories(&self, out: &mut Trajectories) {
        out.frames = self.frames;
        out.clear();
        for (&id, (_, samples)) in &self.tracks {
            if samples.len() == self.frames {
                out.ids.push(id);
                out.samples.extend_from_slice(samples);
            }
        }
    }
}

/// Which predictors enter the edge weight (for ablations like the paper's Fig. 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(clippy::struct_excessive_bools)]
pub struct PredictorSet {
    /// Relative motion.
    pub relative_motion: bool,
    /// Short distance.
    pub short_distance: bool,
    /// Long distance.
    pub long_distance: bool,
    /// Colour segmentation regions.
    pub colour: bool,
    /// Triangulation consistency.
    pub triangulation: bool,
    /// Fundamental-matrix motion hypotheses.
    pub fundamental: bool,
}

impl PredictorSet {
    /// All six, as in the paper.
    pub const ALL: Self = Self {
        relative_motion: true,
        short_distance: true,
        long_distance: true,
        colour: true,
        triangulation: true,
        fundamental: true,
    };
}

impl Default for PredictorSet {
    fn default() -> Self {
        Self::ALL
    }
}

/// Thresholds of the pairwise predictors, the paper's values as defaults (at 640×480; they
/// scale with the image width).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictorParams {
    /// Relative motion: the largest change of distance over the window of two features on one
    /// body (px, default 5; the tracking noise).
    pub relative_motion_px: f32,
    /// Short distance: features closer than this are on one body (px, default 10).
    pub short_px: f32,
    /// Long distance: below this, no decision (px, default 30).
    pub long_near_px: f32,
    /// Long distance: beyond this, different bodies (px, default 160).
    pub long_far_px: f32,
    /// Colour: more regions than this between two features is no evidence (default 5).
    pub colour_max_regions: u32,
    /// Which predictors are used.
    pub enabled: PredictorSet,
}

impl Default for PredictorParams {
    fn default() -> Self {
        Self {
            relative_motion_px: 5.0,
            short_px: 10.0,
            long_near_px: 30.0,
            long_far_px: 160.0,
            colour_max_regions: 5,
            enabled: PredictorSet::ALL,
        }
    }
}

impl PredictorParams {
    /// Checks that the thresholds are finite, positive and ordered.
    ///
    /// # Errors
    /// [`PredictorError::InvalidParams`] naming the field.
    pub fn validate(&self) -> Result<(), PredictorError> {
        let positive = |x: f32| x.is_finite() && x > 0.0;
        if !positive(self.relative_motion_px) {
            return Err(PredictorError::InvalidParams("relative_motion_px"));
        }
        if !positive(self.short_px) {
            return Err(PredictorError::InvalidParams("short_px"));
        }
        if !positive(self.long_near_px) {
            return Err(PredictorError::InvalidParams("long_near_px"));
        }
        if !(positive(self.long_far_px) && self.long_far_px > self.long_near_px) {
            return Err(PredictorError::InvalidParams(
                "long_far_px (must exceed long_near_px)",
            ));
        }
        if self.colour_max_regions == 0 {
            return Err(PredictorError::InvalidParams("colour_max_regions"));
        }
        Ok(())
    }
}

/// Errors of the predictors and the feature graph.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PredictorError {
    /// A trajectory does not have one sample per frame.
    WrongLength {
        /// Frames of the window.
        expected: usize,
        /// Samples given.
        got: usize,
    },
    /// A position is NaN or infinite.
    NotFinite {
        /// The feature.
        id: u64,
    },
    /// A parameter is out of range (the field).
    InvalidParams(&'static str),
    /// The colour label image is not the size the features live in, or a feature is outside it.
    LabelsSize {
        /// The label image size.
        labels: (usize, usize),
    },
    /// A global predictor's result does not match the features (the predictor).
    GlobalMismatch(&'static str),
    /// The graph refused an edge.
    Graph(GraphError),
}

impl fmt::Display for PredictorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongLength { expected, got } => write!(
                f,
                "a trajectory has {got} samples but the window has {expected} frames"
            ),
            Self::NotFinite { id } => write!(f, "feature {id} has a non-finite position"),
            Self::InvalidParams(field) => write!(f, "invalid predictor parameter {field}"),
            Self::LabelsSize { labels } => write!(
                f,
                "a feature lies outside the {}x{} colour label image",
                labels.0, labels.1
            ),
            Self::GlobalMismatch(what) => {
                write!(f, "the {what} result does not match the features")
            }
            Self::Graph(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for PredictorError {}

#[inline]
fn distance_sq(a: [f32; 2], b: [f32; 2]) -> f32 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// Relative motion: 1 when the distance of `a` and `b` (same length, one sample per frame)
/// varies by less than [`PredictorParams::relative_motion_px`] over the window, else ½ (a
/// changing image distance does not imply different bodies: the motion may leave the image
/// plane).
#[must_use]
pub fn relative_motion(a: &[TrackSample], b: &[TrackSample], params: &PredictorParams) -> f32 {
    // Extremes of the squared distance, then two square roots: the same extremes of the
    // distance, bit for bit (a correctly rounded square root is monotone).
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for (sa, sb) in a.iter().zip(b) {
        let d2 = distance_sq(sa.pos, sb.pos);
        lo = lo.min(d2);
        hi = hi.max(d2);
    }
    if sqrtf(hi) - sqrtf(lo) < params.relative_motion_px {
        1.0
    } else {
        0.5
    }
}

/// Short distance: 1 when the features are closer than [`PredictorParams::short_px`], else ½.
#[inline]
#[must_use]
pub fn short_distance(distance_px: f32, params: &PredictorParams) -> f32 {
    if distance_px < params.short_px {
        1.0
    } else {
        0.5
    }
}

/// Long distance: ½ below [`PredictorParams::long_near_px`], 0 beyond
/// [`PredictorParams::long_far_px`], linear in between.
#[inline]
#[must_use]
pub fn long_distance(distance_px: f32, params: &PredictorParams) -> f32 {
    let (near, far) = (params.long_near_px, params.long_far_px);
    if distance_px > far {
        0.0
    } else if distance_px < near {
        0.5
    } else {
        1.0 - (0.5 + (distance_px - near) / (2.0 * (far - near)))
    }
}

/// The number of colour regions of `labels` that the straight segment from `a` to `b` passes
/// through (both ends' regions included; consecutive pixels of one label count once), sampled
/// once per pixel step.
///
/// # Errors
/// [`PredictorError::LabelsSize`] when an end lies outside the label image.
pub fn regions_between(
    labels: &ImageView<'_, u32>,
    a: [f32; 2],
    b: [f32; 2],
) -> Result<u32, PredictorError> {
    let (w, h) = (labels.width(), labels.height());
    let inside = |p: [f32; 2]| {
        p[0] >= 0.0 && p[1] >= 0.0 && (p[0] + 0.5) < w as f32 && (p[1] + 0.5) < h as f32
    };
    if !(inside(a) && inside(b)) {
        return Err(PredictorError::LabelsSize { labels: (w, h) });
    }
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    // One sample per pixel step at least (the longer extent, rounded up).
    let extent = dx.abs().max(dy.abs());
    let mut steps = (extent as usize).max(1);
    if (steps as f32) < extent {
        steps += 1;
    }
    let mut count = 0;
    let mut last = None;
    for s in 0..=steps {
        let f = s as f32 / steps as f32;
        // Non-negative and inside, so truncation after +0.5 rounds.
        let (x, y) = (
            (a[0] + f * dx + 0.5) as usize,
            (a[1] + f * dy + 0.5) as usize,
        );
        let l = labels.get(x.min(w - 1), y.min(h - 1));
        if l != last {
            count += 1;
            last = l;
        }
    }
    Ok(count)
}

/// Colour segmentation: `1 − (n − 2) / 4` for `n ≤` [`PredictorParams::colour_max_regions`]
/// regions between the features ([`regions_between`]), else ½.
#[inline]
#[must_use]
pub fn colour_regions(regions: u32, params: &PredictorParams) -> f32 {
    if regions > params.colour_max_regions {
        0.5
    } else {
        1.0 - (regions as f32 - 2.0) / 4.0
    }
}

/// The results of the global predictors for [`FeatureGraph::build`], indexed by feature (the
/// order of the [`Trajectories`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct GlobalBeliefs<'a> {
    /// Pairs `(i, j)` that violate the triangulation (belief 0); all other pairs get 1.
    pub triangulation_violations: Option<&'a [(u32, u32)]>,
    /// Per feature its motion hypothesis (`None` = explained by none).
    pub motion_labels: Option<&'a [Option<u32>]>,
}

/// The weighted feature graph of paper 000: nodes are the features of a [`Trajectories`], an
/// edge's weight is the product of the enabled predictors' beliefs, zero edges are left out.
/// Owns its scratch, so rebuilding every frame reuses the buffers.
#[derive(Debug, Clone, Default)]
pub struct FeatureGraph {
    last: Vec<[f32; 2]>,
    /// Sorted violated pairs `(min, max)`.
    violations: Vec<(u32, u32)>,
}

impl FeatureGraph {
    /// An empty builder.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The graph over `tracks` with `params`; `labels` (the colour segmentation of the last
    /// frame) is needed when the colour predictor is enabled, `global` the results of the
    /// enabled global predictors (a disabled or missing one counts as neutral 1).
    ///
    /// Pairs farther apart than [`PredictorParams::long_far_px`] get no edge when the long
    /// distance predictor is enabled (its belief is 0 there).
    ///
    /// # Errors
    /// [`PredictorError::InvalidParams`], [`PredictorError::LabelsSize`] (a feature outside
    /// the label image), [`PredictorError::GlobalMismatch`] (a label per feature is needed; a
    /// violation must name existing features).
    pub fn build(
        &mut self,
        tracks: &Trajectories,
        params: &PredictorParams,
        labels: Option<&ImageView<'_, u32>>,
        global: GlobalBeliefs<'_>,
    ) -> Result<Graph, PredictorError> {
        params.validate()?;
        let n = tracks.len();
        let on = params.enabled;
        let mut graph = Graph::new(n);
        if n < 2 || tracks.frames() == 0 {
            return Ok(graph);
        }
        tracks.positions_at(tracks.frames() - 1, &mut self.last);
        self.violations.clear();
        if on.triangulation {
            if let Some(v) = global.triangulation_violations {
                for &(i, j) in v {
                    if i as usize >= n || j as usize >= n {
                        return Err(PredictorError::GlobalMismatch("triangulation"));
                    }
                    self.violations.push((i.min(j), i.max(j)));
                }
                self.violations.sort_unstable();
            }
        }
        let motion = if on.fundamental {
            match global.motion_labels {
                Some(m) if m.len() != n => {
                    return Err(PredictorError::GlobalMismatch("fundamental matrix"))
                }
                m => m,
            }
        } else {
            None
        };
        let labels = if on.colour {
            Some(labels.ok_or(PredictorError::InvalidParams(
                "colour predictor enabled without a label image",
            ))?)
        } else {
            None
        };
        // Pairs whose squared distance is clearly beyond the long-distance reach are skipped
        // without a square root (the margin dwarfs the rounding, so no pair the exact test
        // keeps is skipped).
        let far_sq = params.long_far_px * params.long_far_px * 1.001;
        for i in 0..n {
            for j in i + 1..n {
                let d2 = distance_sq(self.last[i], self.last[j]);
                if on.long_distance && d2 > far_sq {
                    continue;
                }
                let d = sqrtf(d2);
                if on.long_distance && d > params.long_far_px {
                    continue;
                }
                let mut w = 1.0;
                if on.long_distance {
                    w *= long_distance(d, params);
                }
                if on.short_distance {
                    w *= short_distance(d, params);
                }
                if on.triangulation && self.violations.binary_search(&(i as u32, j as u32)).is_ok()
                {
                    continue;
                }
                if let Some(m) = motion {
                    w *= match (m[i], m[j]) {
                        (Some(a), Some(b)) if a == b => 1.0,
                        (Some(_), Some(_)) => 0.0,
                        _ => 0.5,
                    };
                }
                if w == 0.0 {
                    continue;
                }
                if on.relative_motion {
                    w *= relative_motion(tracks.trajectory(i), tracks.trajectory(j), params);
                }
                if let Some(l) = labels {
                    w *= colour_regions(regions_between(l, self.last[i], self.last[j])?, params);
                }
                if w > 0.0 {
                    graph
                        .add_edge(i, j, f64::from(w))
                        .map_err(PredictorError::Graph)?;
                }
            }
        }
        Ok(graph)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    const P: PredictorParams = PredictorParams {
        relative_motion_px: 5.0,
        short_px: 10.0,
        long_near_px: 30.0,
        long_far_px: 160.0,
        colour_max_regions: 5,
        enabled: PredictorSet::ALL,
    };

    fn s(u: f32, v: f32) -> TrackSample {
        TrackSample {
            pos: [u, v],
            colour: [0; 3],
        }
    }

    #[test]
    fn the_paper_s_piecewise_beliefs() {
        assert_eq!(short_distance(9.9, &P), 1.0);
        assert_eq!(short_distance(10.0, &P), 0.5);
        assert_eq!(long_distance(29.0, &P), 0.5);
        assert_eq!(long_distance(30.0, &P), 0.5);
        assert!((long_distance(95.0, &P) - 0.25).abs() < 1e-6);
        assert!(long_distance(160.0, &P).abs() < 1e-6);
        assert_eq!(long_distance(160.5, &P), 0.0);
        assert_eq!(colour_regions(1, &P), 1.25);
        assert_eq!(colour_regions(2, &P), 1.0);
        assert_eq!(colour_regions(5, &P), 0.25);
        assert_eq!(colour_regions(6, &P), 0.5);
    }

    #[test]
    fn relative_motion_tells_a_rigid_pair_from_a_stretching_one() {
        // Both translate: the distance stays 20 px.
        let a: Vec<_> = (0..10).map(|t| s(t as f32, 0.0)).collect();
        let b: Vec<_> = (0..10).map(|t| s(20.0 + t as f32, 0.0)).collect();
        assert_eq!(relative_motion(&a, &b, &P), 1.0);
        // One stays while the other approaches: the distance falls from 20 to 11 px.
        let c: Vec<_> = (0..10).map(|_| s(20.0, 0.0)).collect();
        assert_eq!(relative_motion(&a, &c, &P), 0.5);
    }

    #[test]
    fn regions_are_counted_along_the_segment() {
        // Three vertical stripes of labels 0, 1, 2, 10 px wide.
        let labels = Image::from_vec(30, 5, (0..150).map(|i| (i % 30) / 10).collect()).unwrap();
        let l = labels.view();
        assert_eq!(regions_between(&l, [1.0, 2.0], [8.0, 2.0]).unwrap(), 1);
        assert_eq!(regions_between(&l, [1.0, 2.0], [12.0, 2.0]).unwrap(), 2);
        assert_eq!(regions_between(&l, [1.0, 0.0], [28.0, 4.0]).unwrap(), 3);
        assert_eq!(regions_between(&l, [3.0, 3.0], [3.0, 3.0]).unwrap(), 1);
        assert_eq!(
            regions_between(&l, [1.0, 2.0], [30.0, 2.0]),
            Err(PredictorError::LabelsSize { labels: (30, 5) })
        );
    }

    #[test]
    fn the_window_keeps_only_features_seen_in_every_frame() {
        let mut w = TrajectoryWindow::new(3);
        let mut t = Trajectories::default();
        w.push_frame([(1, s(0.0, 0.0)), (2, s(5.0, 0.0))]);
        w.push_frame([(1, s(1.0, 0.0)), (2, s(6.0, 0.0))]);
        w.trajectories(&mut t);
        assert!(t.is_empty(), "only 2 of 3 frames");
        // Feature 2 is lost in frame 2 and comes back in frame 3: its track restarts.
        w.push_frame([(1, s(2.0, 0.0)), (3, s(9.0, 9.0))]);
        w.push_frame([(1, s(3.0, 0.0)), (2, s(8.0, 0.0)), (3, s(9.0, 8.0))]);
        w.trajectories(&mut t);
        assert_eq!(t.ids(), [1]);
        assert_eq!(t.frames(), 3);
        let u: Vec<f32> = t.trajectory(0).iter().map(|s| s.pos[0]).collect();
        assert_eq!(u, [1.0, 2.0, 3.0]);
        w.push_frame([(1, s(4.0, 0.0)), (2, s(9.0, 0.0)), (3, s(9.0, 7.0))]);
        w.trajectories(&mut t);
        assert_eq!(t.ids(), [1, 3]);
        assert_eq!(t.position(1, 2), [9.0, 7.0]);
    }

    #[test]
    fn trajectories_reject_bad_samples() {
        let mut t = Trajectories::new(2);
        assert_eq!(
            t.push(1, &[s(0.0, 0.0)]),
            Err(PredictorError::WrongLength {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(
            t.push(4, &[s(0.0, 0.0), s(f32::NAN, 0.0)]),
            Err(PredictorError::NotFinite { id: 4 })
        );
        assert!(t.is_empty());
    }

    /// Two groups 60 px apart: one static, one moving right 2 px per frame; a colour label per
    /// group.
    fn two_groups() -> (Trajectories, Image<u32>) {
        let mut t = Trajectories::new(10);
        let mut id = 0;
        for g in 0..2 {
            for k in 0..4 {
                let (x0, y0) = (
                    20.0 + 60.0 * g as f32 + 8.0 * (k % 2) as f32,
                    20.0 + 8.0 * (k / 2) as f32,
                );
                let samples: Vec<_> = (0..10)
                    .map(|f| s(x0 + if g == 1 { 2.0 * f as f32 } else { 0.0 }, y0))
                    .collect();
                t.push(id, &samples).unwrap();
                id += 1;
            }
        }
        let labels = Image::from_vec(
            200,
            60,
            (0..12000).map(|i| u32::from(i % 200 >= 60)).collect(),
        )
        .unwrap();
        (t, labels)
    }

    #[test]
    fn the_graph_weights_are_the_product_of_the_beliefs() {
        let (t, labels) = two_groups();
        let mut g = FeatureGraph::new();
        let motion = [
            Some(0),
            Some(0),
            Some(0),
            Some(0),
            Some(1),
            Some(1),
            Some(1),
            None,
        ];
        let graph = g
            .build(
                &t,
                &P,
                Some(&labels.view()),
                GlobalBeliefs {
                    triangulation_violations: Some(&[(5, 4)]),
                    motion_labels: Some(&motion),
                },
            )
            .unwrap();
        // Within the static group, 8 px apart: short 1, long ½, rigid 1, one region 1.25,
        // same motion 1.
        assert!((graph.edge_weight(0, 1).unwrap() - 0.625).abs() < 1e-6);
        // Violated triangulation: no edge.
        assert_eq!(graph.edge_weight(4, 5), None);
        // Different motion labels: no edge.
        assert_eq!(graph.edge_weight(0, 4), None);
        // No motion label (feature 7): ½. 7 and 4: 8·√2 px apart → short ½; long ½; rigid 1;
        // colour 1.25.
        assert!((graph.edge_weight(4, 7).unwrap() - 0.5 * 0.5 * 1.25 * 0.5).abs() < 1e-6);
        // Only distances and colour (the paper's Fig. 8 top): the groups join.
        let few = PredictorParams {
            enabled: PredictorSet {
                relative_motion: true,
                short_distance: true,
                long_distance: false,
                colour: true,
                triangulation: false,
                fundamental: false,
            },
            ..P
        };
        let graph = g
            .build(&t, &few, Some(&labels.view()), GlobalBeliefs::default())
            .unwrap();
        assert!(graph.edge_weight(0, 4).is_some());
        assert_eq!(graph.edge_count(), 28);
    }

    #[test]
    fn the_graph_checks_its_inputs() {
        let (t, labels) = two_groups();
        let mut g = FeatureGraph::new();
        let e = g.build(&t, &P, None, GlobalBeliefs::default());
        assert!(matches!(e, Err(PredictorError::InvalidParams(_))));
        let e = g.build(
            &t,
            &P,
            Some(&labels.view()),
            GlobalBeliefs {
                motion_labels: Some(&[Some(1)]),
                ..GlobalBeliefs::default()
            },
        );
        assert_eq!(
            e.unwrap_err(),
            PredictorError::GlobalMismatch("fundamental matrix")
        );
        let e = g.build(
            &t,
            &P,
            Some(&labels.view()),
            GlobalBeliefs {
                triangulation_violations: Some(&[(0, 99)]),
                ..GlobalBeliefs::default()
            },
        );
        assert_eq!(
            e.unwrap_err(),
            PredictorError::GlobalMismatch("triangulation")
        );
        let small = Image::new(10, 10, 0u32).unwrap();
        let e = g.build(&t, &P, Some(&small.view()), GlobalBeliefs::default());
        assert_eq!(
            e.unwrap_err(),
            PredictorError::LabelsSize { labels: (10, 10) }
        );
        let bad = PredictorParams {
            long_far_px: 20.0,
            ..P
        };
        assert!(matches!(
            g.build(&t, &bad, Some(&labels.view()), GlobalBeliefs::default()),
            Err(PredictorError::InvalidParams(_))
        ));
        // Fewer than two features: an empty graph.
        let mut one = Trajectories::new(10);
        one.push(0, &[s(1.0, 1.0); 10]).unwrap();
        let graph = g
            .build(&one, &P, Some(&labels.view()), GlobalBeliefs::default())
            .unwrap();
        assert_eq!((graph.node_count(), graph.edge_count()), (1, 0));
    }
}
