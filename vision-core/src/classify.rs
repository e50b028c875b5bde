//! Paper 002's interaction side (Willimon et al.): what the pushes teach about an object's
//! skeleton. The shape tools it builds on are in [`crate::shape`].
//!
//! - [`interior_region`]: the largest region of a graph-based segmentation
//!   ([`crate::felzenszwalb`]) that does not touch the image border, dilated by one pixel: where
//!   the features are detected ("to ensure that features along the boundary of the object are
//!   included").
//! - [`cluster_features`]: features grouped by image distance and motion (single linkage: two
//!   features are linked when they lie within [`ClusterParams::distance_px`] of each other and
//!   their motion vectors differ by less than [`ClusterParams::motion_px`], and both or neither
//!   move by more than [`ClusterParams::moving_px`], so that a chain of slower and slower
//!   features toward a joint does not link a turning part to the still one); groups of two or
//!   more are kept, a single feature joins the group of its nearest feature.
//! - [`PushObserver`]: the features of one push, clustered every [`ClusterParams::window_frames`]
//!   frames on the motion over that window. A group whose mean motion exceeds
//!   [`ClusterParams::moving_px`] moves; a feature is *moving* when it was in a moving group in at
//!   least half of the windows in which anything moved and it was tracked. [`PushObserver::finish`]
//!   groups the moving features by position and motion over the whole push.
//! - [`revolute_joint`]: a moving group's joint, the end of its PCA ellipse's major axis toward
//!   the object's interior (the still features' centroid). When every feature moved there is no
//!   joint: the object moved as one rigid piece.
//! - [`SkeletonModel`]: end points and junctions of the skeleton, each end point's nearest
//!   junction along the skeleton and its branch (the path to it); a joint estimate merges with a
//!   known joint nearby or is a new one, and makes the nearest junction revolute
//!   ([`SkeletonModel::mark_revolute`]); [`SkeletonModel::extremities`] counts the branches whose
//!   junction is a revolute joint or that carry one (the paper's pruned skeleton: a chain's
//!   joints often lie between junctions).
//!
//! All distances are in pixels; the defaults are for objects about 300 px across (640×480, the
//! object filling half the width) moved a few pixels per frame, and scale with the image.

use alloc::collections::VecDeque;
use alloc::vec;
use alloc::vec::Vec;

use crate::image::ImageView;
use crate::math::sqrt;
use crate::shape::{end_points, junctions, pca_ellipse, Junction};

/// The largest region of `labels` (a `width × height` label image, e.g. from
/// [`crate::felzenszwalb::Felzenszwalb::segment_rgb`]) that touches no image border, dilated by
/// one pixel (8-neighbourhood), as a 0/1 mask; `None` when every region touches the border or
/// `labels` is not `width × height`.
#[must_use]
pub fn interior_region(labels: &[u32], width: usize, height: usize) -> Option<Vec<u8>> {
    if width == 0 || height == 0 || labels.len() != width * height {
        return None;
    }
    let n = labels.iter().copied().max()? as usize + 1;
    let mut size = vec![0usize; n];
    let mut border = vec![false; n];
    for y in 0..height {
        for x in 0..width {
            let l = labels[y * width + x] as usize;
            size[l] += 1;
            if x == 0 || y == 0 || x + 1 == width || y + 1 == height {
                border[l] = true;
            }
        }
    }
    let best = (0..n)
        .filter(|&l| !border[l] && size[l] > 0)
        .max_by_key(|&l| (size[l], core::cmp::Reverse(l)))?;
    let mut mask = vec![0u8; width * height];
    for y in 0..height {
        for x in 0..width {
            if labels[y * width + x] as usize != best {
                continue;
            }
            for ny in y.saturating_sub(1)..=(y + 1).min(height - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(width - 1) {
                    mask[ny * width + nx] = 1;
                }
            }
        }
    }
    Some(mask)
}

/// Parameters of the feature clustering ([`cluster_features`], [`PushObserver`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterParams {
    /// Frames between two clusterings (paper: 5, "to allow sufficient motion to accumulate").
    pub window_frames: usize,
    /// Two features farther apart than this are not linked directly (px, default 30: a few
    /// times the features' spacing on a textured part).
    pub distance_px: f64,
    /// Two features whose motion vectors differ by more than this are not linked (px over the
    /// clustered motion, default 1.5: above the tracking noise of a window, below a part's
    /// motion relative to its neighbour).
    pub motion_px: f64,
    /// A group moves when its mean motion over a window exceeds this (px, default 2).
    pub moving_px: f64,
    /// Fewest moving features a joint is inferred from (default 3: two features are the
    /// paper's smallest group, a third guards against a feature dragged by the pusher).
    pub min_moving_group: usize,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            window_frames: 5,
            distance_px: 30.0,
            motion_px: 1.5,
            moving_px: 2.0,
            min_moving_group: 3,
        }
    }
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// Groups features by distance and motion ([module docs](self)): `points[i]` is feature `i`'s
/// position, `motion[i]` its motion vector. Returns one group label per feature, dense `0..g`
/// in order of each group's first feature. Non-finite entries, or `motion` of another length
/// than `points`, put every feature in group 0.
#[must_use]
pub fn cluster_features(
    points: &[[f64; 2]],
    motion: &[[f64; 2]],
    params: &ClusterParams,
) -> Vec<usize> {
    let n = points.len();
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    if motion.len() != n || !points.iter().chain(motion).all(finite) {
        return vec![0; n];
    }
    let mut parent: Vec<usize> = (0..n).collect();
    let moves = |m: [f64; 2]| dist2(m, [0.0, 0.0]) > params.moving_px * params.moving_px;
    let (d2, m2) = (
        params.distance_px * params.distance_px,
        params.motion_px * params.motion_px,
    );
    for i in 0..n {
        for j in i + 1..n {
            if dist2(points[i], points[j]) <= d2
                && dist2(motion[i], motion[j]) <= m2
                && moves(motion[i]) == moves(motion[j])
            {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
    let mut count = vec![0usize; n];
    for &r in &roots {
        count[r] += 1;
    }
    // Singletons join their nearest feature's group when some group has two or more.
    let grouped: Vec<usize> = (0..n).filter(|&i| count[roots[i]] >= 2).collect();
    let mut root_of = roots.clone();
    if !grouped.is_empty() {
        for i in 0..n {
            if count[roots[i]] < 2 {
                let nearest = grouped
                    .iter()
                    .copied()
                    .min_by(|&a, &b| {
                        dist2(points[i], points[a]).total_cmp(&dist2(points[i], points[b]))
                    })
                    .unwrap_or(i);
                root_of[i] = roots[nearest];
            }
        }
    }
    let mut dense = vec![usize::MAX; n];
    let mut next = 0;
    root_of
        .iter()
        .map(|&r| {
            if dense[r] == usize::MAX {
                dense[r] = next;
                next += 1;
            }
            dense[r]
        })
        .collect()
}

/// What one push showed ([`PushObserver::finish`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PushMotion {
    /// Groups of moving features (indices into the observer's features), each with at least
    /// [`ClusterParams::min_moving_group`] members.
    pub moving_groups: Vec<Vec<usize>>,
    /// Features tracked to the end that did not move.
    pub still: Vec<usize>,
    /// Windows in which some group moved.
    pub active_windows: usize,
    /// Features found moving (before grouping).
    pub moving_features: usize,
}

/// Follows the features of one push and finds what moved ([module docs](self)).
#[derive(Debug, Clone)]
pub struct PushObserver {
    params: ClusterParams,
    start: Vec<Option<[f64; 2]>>,
    checkpoint: Vec<Option<[f64; 2]>>,
    latest: Vec<Option<[f64; 2]>>,
    /// Windows in which the feature was tracked during an active window / in a moving group.
    seen: Vec<u32>,
    votes: Vec<u32>,
    frames: usize,
    active_windows: usize,
}

impl PushObserver {
    /// Starts a push with the features' positions in its first frame (`None`: not tracked).
    #[must_use]
    pub fn new(first: &[Option<[f64; 2]>], params: ClusterParams) -> Self {
        let n = first.len();
        Self {
            params,
            start: first.to_vec(),
            checkpoint: first.to_vec(),
            latest: first.to_vec(),
            seen: vec![0; n],
            votes: vec![0; n],
            frames: 0,
            active_windows: 0,
        }
    }

    /// The features' positions in the next frame (the same features, in order; `None`: lost).
    /// Extra entries are ignored and missing ones count as lost.
    pub fn push(&mut self, now: &[Option<[f64; 2]>]) {
        for (i, l) in self.latest.iter_mut().enumerate() {
            *l = now.get(i).copied().flatten();
        }
        self.frames += 1;
        if self.frames.is_multiple_of(self.params.window_frames.max(1)) {
            self.close_window();
        }
    }

    fn close_window(&mut self) {
        let alive: Vec<usize> = (0..self.latest.len())
            .filter(|&i| self.latest[i].is_some() && self.checkpoint[i].is_some())
            .collect();
        let points: Vec<[f64; 2]> = alive.iter().filter_map(|&i| self.latest[i]).collect();
        let motion: Vec<[f64; 2]> = alive
            .iter()
            .filter_map(|&i| Some(sub(self.latest[i]?, self.checkpoint[i]?)))
            .collect();
        let labels = cluster_features(&points, &motion, &self.params);
        let groups = labels.iter().copied().max().map_or(0, |g| g + 1);
        let mut sum = vec![[0.0f64; 2]; groups];
        let mut count = vec![0usize; groups];
        for (k, &g) in labels.iter().enumerate() {
            sum[g][0] += motion[k][0];
            sum[g][1] += motion[k][1];
            count[g] += 1;
        }
        let moving: Vec<bool> = (0..groups)
            .map(|g| {
                let c = count[g].max(1) as f64;
                sqrt(dist2([sum[g][0] / c, sum[g][1] / c], [0.0, 0.0])) > self.params.moving_px
            })
            .collect();
        if moving.iter().any(|&m| m) {
            self.active_windows += 1;
            for (k, &i) in alive.iter().enumerate() {
                self.seen[i] += 1;
                self.votes[i] += u32::from(moving[labels[k]]);
            }
        }
        self.checkpoint.clone_from(&self.latest);
    }

    /// What moved over the push.
    #[must_use]
    pub fn finish(&self) -> PushMotion {
        if self.frames.is_multiple_of(self.params.window_frames.max(1)) {
            return self.summarize();
        }
        // The last, shorter window.
        let mut closed = self.clone();
        closed.close_window();
        closed.summarize()
    }

    /// [`finish`](Self::finish) once every window is closed.
    fn summarize(&self) -> PushMotion {
        let n = self.latest.len();
        let tracked = |i: usize| self.start[i].is_some() && self.latest[i].is_some();
        let (moving, still): (Vec<usize>, Vec<usize>) = (0..n)
            .filter(|&i| tracked(i))
            .partition(|&i| self.seen[i] > 0 && 2 * self.votes[i] >= self.seen[i]);
        let points: Vec<[f64; 2]> = moving.iter().filter_map(|&i| self.start[i]).collect();
        let motion: Vec<[f64; 2]> = moving
            .iter()
            .filter_map(|&i| Some(sub(self.latest[i]?, self.start[i]?)))
            .collect();
        // Over a whole push a turning part's features move by different amounts (more at its
        // far end): link them by distance, and by motion with a tolerance of the push's size.
        let span = motion
            .iter()
            .map(|m| sqrt(m[0] * m[0] + m[1] * m[1]))
            .fold(0.0, f64::max);
        let whole = ClusterParams {
            motion_px: self.params.motion_px.max(span),
            ..self.params
        };
        let labels = cluster_features(&points, &motion, &whole);
        let groups = labels.iter().copied().max().map_or(0, |g| g + 1);
        let mut moving_groups: Vec<Vec<usize>> = vec![Vec::new(); groups];
        for (k, &g) in labels.iter().enumerate() {
            moving_groups[g].push(moving[k]);
        }
        moving_groups.retain(|g| g.len() >= self.params.min_moving_group.max(2));
        PushMotion {
            moving_groups,
            still,
            active_windows: self.active_windows,
            moving_features: moving.len(),
        }
    }

    /// The features' positions in the push's first frame.
    #[must_use]
    pub fn start(&self) -> &[Option<[f64; 2]>] {
        &self.start
    }
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// The revolute joint of a moving group ([module docs](self)): the end of the major axis of the
/// PCA ellipse of `group` nearer to `interior` (e.g. the still features' centroid); `None` for
/// fewer than two points or non-finite input.
#[must_use]
pub fn revolute_joint(group: &[[f64; 2]], interior: [f64; 2]) -> Option<[f64; 2]> {
    if !(interior[0].is_finite() && interior[1].is_finite()) {
        return None;
    }
    let e = pca_ellipse(group)?;
    let [a, b] = e.major_ends();
    Some(if dist2(a, interior) <= dist2(b, interior) {
        a
    } else {
        b
    })
}

/// The centroid of `points`, `None` when empty.
#[must_use]
pub fn centroid(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    Some([
        points.iter().map(|p| p[0]).sum::<f64>() / n,
        points.iter().map(|p| p[1]).sum::<f64>() / n,
    ])
}

/// A skeleton's end points and junctions and what interaction has learned about them
/// ([module docs](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonModel {
    /// End points `[x, y]` ([`end_points`]).
    pub ends: Vec<[usize; 2]>,
    /// Junctions ([`junctions`]).
    pub junctions: Vec<Junction>,
    /// Each end point's nearest junction along the skeleton (`None`: its branch reaches none).
    pub end_junction: Vec<Option<usize>>,
    /// Each end point's branch: the skeleton pixels from the end point to its nearest junction
    /// (both included, in that order), or every pixel reached when there is none (the end point
    /// first).
    pub branches: Vec<Vec<[usize; 2]>>,
    /// Junctions found to be revolute joints (a joint within [`JOINT_SNAP_PX`]).
    pub revolute: Vec<bool>,
    /// Revolute joints found (px), each the mean of the estimates merged into it.
    pub joints: Vec<[f64; 2]>,
    /// Each end point's outward direction: from the skeleton pixel
    /// [`DIRECTION_STEPS`] steps in, to the end (unit; `[0, 0]` for a branch that short).
    pub end_direction: Vec<[f64; 2]>,
    /// Estimates merged into each of `joints`.
    merged: Vec<usize>,
}

/// Skeleton steps over which an end point's direction is measured.
pub const DIRECTION_STEPS: usize = 8;
/// A joint within this distance (px) of a junction makes it revolute, and of a branch makes
/// the branch a movable one; about a link's half-width at 640×480.
pub const JOINT_SNAP_PX: f64 = 20.0;
/// Two joint estimates closer than this (px) are one joint (e.g. pushes from the two end points
/// of one forked tip).
pub const JOINT_MERGE_PX: f64 = 20.0;

impl SkeletonModel {
    /// The model of `skeleton` (non-zero pixels), nothing learned yet.
    #[must_use]
    pub fn new(skeleton: ImageView<'_, u8>) -> Self {
        let (w, h) = (skeleton.width(), skeleton.height());
        let ends = end_points(skeleton);
        let junctions = junctions(skeleton);
        let mut junction_of = vec![u32::MAX; w * h];
        for (k, j) in junctions.iter().enumerate() {
            for p in &j.pixels {
                junction_of[p[1] * w + p[0]] = k as u32;
            }
        }
        let on = |x: usize, y: usize| skeleton.get(x, y).is_some_and(|v| v != 0);
        let mut end_junction = Vec::with_capacity(ends.len());
        let mut end_direction = Vec::with_capacity(ends.len());
        let mut branches = Vec::with_capacity(ends.len());
        // Breadth-first along the skeleton from each end point: the first junction pixel
        // reached (the branch is the path back from it), and the pixel DIRECTION_STEPS steps in
        // for the branch's direction.
        let mut from = vec![usize::MAX; w * h];
        let mut depth = vec![u32::MAX; w * h];
        let mut touched: Vec<usize> = Vec::new();
        let mut queue = VecDeque::new();
        for &[ex, ey] in &ends {
            for &i in &touched {
                depth[i] = u32::MAX;
                from[i] = usize::MAX;
            }
            touched.clear();
            queue.clear();
            let e = ey * w + ex;
            depth[e] = 0;
            touched.push(e);
            queue.push_back((ex, ey));
            let mut found = None;
            let mut inner = None;
            while let Some((x, y)) = queue.pop_front() {
                let i = y * w + x;
                let d = depth[i];
                if junction_of[i] != u32::MAX {
                    found = Some((junction_of[i] as usize, i));
                    break;
                }
                if d as usize == DIRECTION_STEPS && inner.is_none() {
                    inner = Some((x, y));
                }
                for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        let n = ny * w + nx;
                        if on(nx, ny) && depth[n] == u32::MAX {
                            depth[n] = d + 1;
                            from[n] = i;
                            touched.push(n);
                            queue.push_back((nx, ny));
                        }
                    }
                }
            }
            let branch = match found {
                Some((_, mut i)) => {
                    let mut path = vec![[i % w, i / w]];
                    while from[i] != usize::MAX {
                        i = from[i];
                        path.push([i % w, i / w]);
                    }
                    path.reverse();
                    path
                }
                None => touched.iter().map(|&i| [i % w, i / w]).collect(),
            };
            branches.push(branch);
            end_junction.push(found.map(|(k, _)| k));
            end_direction.push(inner.map_or([0.0, 0.0], |(x, y)| {
                let v = [ex as f64 - x as f64, ey as f64 - y as f64];
                let n = sqrt(v[0] * v[0] + v[1] * v[1]);
                [v[0] / n, v[1] / n]
            }));
        }
        let revolute = vec![false; junctions.len()];
        Self {
            ends,
            junctions,
            end_junction,
            branches,
            revolute,
            joints: Vec::new(),
            end_direction,
            merged: Vec::new(),
        }
    }

    /// Records a revolute joint estimated at `joint` (px): merged with a known joint within
    /// [`JOINT_MERGE_PX`], else a new one; the nearest junction within [`JOINT_SNAP_PX`] becomes
    /// revolute. Returns the joint's index, `None` for a non-finite `joint`.
    pub fn mark_revolute(&mut self, joint: [f64; 2]) -> Option<usize> {
        if !(joint[0].is_finite() && joint[1].is_finite()) {
            return None;
        }
        let near = (0..self.joints.len())
            .filter(|&k| dist2(self.joints[k], joint) <= JOINT_MERGE_PX * JOINT_MERGE_PX)
            .min_by(|&a, &b| dist2(self.joints[a], joint).total_cmp(&dist2(self.joints[b], joint)));
        let k = match near {
            Some(k) => {
                let m = self.merged[k] as f64;
                let j = &mut self.joints[k];
                *j = [
                    (j[0] * m + joint[0]) / (m + 1.0),
                    (j[1] * m + joint[1]) / (m + 1.0),
                ];
                self.merged[k] += 1;
                k
            }
            None => {
                self.joints.push(joint);
                self.merged.push(1);
                self.joints.len() - 1
            }
        };
        let snap = (0..self.junctions.len())
            .map(|i| {
                let c = self.junctions[i].center;
                (i, dist2([f64::from(c[0]), f64::from(c[1])], joint))
            })
            .filter(|&(_, d)| d <= JOINT_SNAP_PX * JOINT_SNAP_PX)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, _)) = snap {
            self.revolute[i] = true;
        }
        Some(k)
    }

    /// Revolute joints found.
    #[must_use]
    pub fn revolute_joints(&self) -> usize {
        self.joints.len()
    }

    /// Whether end point `e`'s branch is kept in the pruned skeleton: its junction is a
    /// revolute joint, or a joint lies on the branch (within [`JOINT_SNAP_PX`]; a chain's joints
    /// are often between junctions).
    #[must_use]
    pub fn is_extremity(&self, e: usize) -> bool {
        if self
            .end_junction
            .get(e)
            .copied()
            .flatten()
            .is_some_and(|k| self.revolute[k])
        {
            return true;
        }
        let r2 = JOINT_SNAP_PX * JOINT_SNAP_PX;
        self.branches.get(e).is_some_and(|b| {
            b.iter().any(|p| {
                let p = [p[0] as f64, p[1] as f64];
                self.joints.iter().any(|&j| dist2(p, j) <= r2)
            })
        })
    }

    /// End points whose branch is kept ([`is_extremity`](Self::is_extremity)): the extremities
    /// of the pruned skeleton.
    #[must_use]
    pub fn extremities(&self) -> usize {
        (0..self.ends.len())
            .filter(|&e| self.is_extremity(e))
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape::Skeletonizer;
    use proptest::prelude::*;

    #[test]
    fn the_interior_region_is_the_largest_off_the_border_dilated() {
        // 10×8: label 0 the background (touches the border), 1 a 3×3 block, 2 a 2×2 block.
        let (w, h) = (10, 8);
        let labels: Vec<u32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (2..5).contains(&x) && (2..5).contains(&y) {
                    1
                } else if (7..9).contains(&x) && (5..7).contains(&y) {
                    2
                } else {
                    0
                }
            })
            .collect();
        let m = interior_region(&labels, w, h).unwrap();
        let on: usize = m.iter().map(|&v| usize::from(v)).sum();
        assert_eq!(on, 25, "the 3×3 block grown by one pixel");
        assert_eq!(m[w + 1], 1);
        assert_eq!(m[6 * w + 7], 0, "the smaller block is not taken");
        // Every region on the border: none.
        assert_eq!(interior_region(&[0; 12], 4, 3), None);
        assert_eq!(interior_region(&[0; 11], 4, 3), None);
        assert_eq!(interior_region(&[], 0, 0), None);
    }

    #[test]
    fn clustering_splits_by_motion_and_attaches_singletons() {
        // Two rows of features 10 px apart, the lower one moving; a lone feature far right.
        let mut points = Vec::new();
        let mut motion = Vec::new();
        for k in 0..5 {
            points.push([10.0 * f64::from(k), 0.0]);
            motion.push([0.0, 0.0]);
            points.push([10.0 * f64::from(k), 10.0]);
            motion.push([4.0, 0.0]);
        }
        points.push([200.0, 0.0]);
        motion.push([0.0, 0.0]);
        let labels = cluster_features(&points, &motion, &ClusterParams::default());
        assert_eq!(labels[0], 0);
        assert_eq!(labels[1], 1);
        for k in 0..5 {
            assert_eq!(labels[2 * k], 0);
            assert_eq!(labels[2 * k + 1], 1);
        }
        // The singleton joins its nearest feature's group (the upper row's last, at (40, 0)).
        assert_eq!(labels[10], 0);
        // Degenerate input: one group.
        assert_eq!(
            cluster_features(
                &[[f64::NAN, 0.0], [1.0, 1.0]],
                &[[0.0; 2]; 2],
                &ClusterParams::default()
            ),
            vec![0, 0]
        );
        assert!(cluster_features(&[], &[], &ClusterParams::default()).is_empty());
    }

    /// Features on a bar `[0, 60] × [-5, 5]` turning about the origin (its joint) by `deg`, and
    /// still features on a block at x < 0.
    fn turning_bar(deg: f64) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let mut bar = Vec::new();
        for i in 1..=12 {
            for j in [-4.0, 0.0, 4.0] {
                bar.push([5.0 * f64::from(i), j]);
            }
        }
        let (s, c) = deg.to_radians().sin_cos();
        let moved = bar
            .iter()
            .map(|p| [c * p[0] - s * p[1], s * p[0] + c * p[1]])
            .collect();
        (bar, moved)
    }

    #[test]
    fn a_turned_bar_is_one_moving_group_with_its_joint_at_the_inner_end() {
        let (bar, _) = turning_bar(0.0);
        let block: Vec<[f64; 2]> = (0..20)
            .map(|k| {
                [
                    -10.0 - 5.0 * f64::from(k % 5),
                    -8.0 + 4.0 * f64::from(k / 5),
                ]
            })
            .collect();
        let first: Vec<Option<[f64; 2]>> = bar.iter().chain(&block).copied().map(Some).collect();
        let mut obs = PushObserver::new(&first, ClusterParams::default());
        // 10 still frames (the pusher approaching), then 20 frames turning 1° each.
        for k in 0..30 {
            let deg = f64::from((k - 9).max(0));
            let (_, moved) = turning_bar(deg);
            let now: Vec<Option<[f64; 2]>> =
                moved.iter().chain(&block).copied().map(Some).collect();
            obs.push(&now);
        }
        let m = obs.finish();
        assert_eq!(m.moving_groups.len(), 1, "{m:?}");
        let group = &m.moving_groups[0];
        assert!(group.iter().all(|&i| i < bar.len()));
        assert!(
            group.len() >= bar.len() * 2 / 3,
            "{} of {}",
            group.len(),
            bar.len()
        );
        assert!(m
            .still
            .iter()
            .all(|&i| i >= bar.len() || !group.contains(&i)));
        let pts: Vec<[f64; 2]> = group.iter().map(|&i| first[i].unwrap()).collect();
        let still: Vec<[f64; 2]> = m.still.iter().map(|&i| first[i].unwrap()).collect();
        let joint = revolute_joint(&pts, centroid(&still).unwrap()).unwrap();
        assert!(joint[0] < 25.0 && joint[1].abs() < 3.0, "{joint:?}");
    }

    #[test]
    fn nothing_moving_gives_no_group_and_a_lost_feature_is_left_out() {
        let first = vec![Some([0.0, 0.0]), Some([5.0, 0.0]), Some([10.0, 0.0])];
        let mut obs = PushObserver::new(&first, ClusterParams::default());
        for _ in 0..12 {
            obs.push(&[Some([0.0, 0.0]), None, Some([10.0, 0.0])]);
        }
        let m = obs.finish();
        assert!(m.moving_groups.is_empty());
        assert_eq!(m.still, vec![0, 2]);
        assert_eq!(m.active_windows, 0);
    }

    /// A `w × h` mask from a predicate.
    fn mask_from(w: usize, h: usize, f: impl Fn(usize, usize) -> bool) -> Vec<u8> {
        (0..w * h).map(|i| u8::from(f(i % w, i / w))).collect()
    }

    #[test]
    fn a_cross_prunes_to_the_branches_of_its_revolute_joint() {
        // A plus sign: arms 9 px thick meeting at (50, 40).
        let (w, h) = (100, 80);
        let m = mask_from(w, h, |x, y| {
            ((10..91).contains(&x) && (36..45).contains(&y))
                || ((46..55).contains(&x) && (5..76).contains(&y))
        });
        let skel = Skeletonizer::new()
            .skeletonize(ImageView::new(w, h, w, &m).unwrap())
            .unwrap();
        let mut model = SkeletonModel::new(skel.view());
        assert_eq!(model.ends.len(), 4, "{:?}", model.ends);
        assert!(!model.junctions.is_empty());
        assert!(model.end_junction.iter().all(Option::is_some));
        for (e, branch) in model.branches.iter().enumerate() {
            assert_eq!(branch.first(), Some(&model.ends[e]), "from the end point");
            let k = model.end_junction[e].unwrap();
            assert!(
                model.junctions[k].pixels.contains(branch.last().unwrap()),
                "to its junction"
            );
            // An arm of the cross is about 40 px long.
            assert!((25..60).contains(&branch.len()), "{}", branch.len());
        }
        assert_eq!(model.extremities(), 0, "nothing learned: no branch is kept");
        // The right arm's end points right.
        let right = model.ends.iter().position(|e| e[0] > 80).unwrap();
        assert!(
            model.end_direction[right][0] > 0.9,
            "{:?}",
            model.end_direction[right]
        );
        // A joint near the centre: the junction is revolute and every branch is kept.
        let k = model.mark_revolute([52.0, 41.0]).unwrap();
        assert_eq!(k, 0);
        assert!(model.revolute.iter().any(|&r| r));
        assert_eq!(model.revolute_joints(), 1);
        assert_eq!(model.extremities(), 4);
        // A second estimate of the same joint merges; one on the right arm is another joint.
        assert_eq!(model.mark_revolute([48.0, 39.0]), Some(0));
        assert_eq!(model.mark_revolute([75.0, 40.0]), Some(1));
        assert_eq!(model.revolute_joints(), 2);
        assert_eq!(model.mark_revolute([f64::NAN, 0.0]), None);
        // Only the right arm's joint: only the right branch is kept.
        let mut right_only = SkeletonModel::new(skel.view());
        right_only.mark_revolute([75.0, 40.0]);
        assert_eq!(right_only.extremities(), 1);
        assert!(right_only.is_extremity(right));
        // A bar has no junction: a joint on it keeps the branches through it.
        let bar = mask_from(w, h, |x, y| (10..91).contains(&x) && (36..45).contains(&y));
        let skel = Skeletonizer::new()
            .skeletonize(ImageView::new(w, h, w, &bar).unwrap())
            .unwrap();
        let mut model = SkeletonModel::new(skel.view());
        assert!(model.junctions.is_empty());
        assert_eq!(model.extremities(), 0);
        assert_eq!(model.mark_revolute([50.0, 40.0]), Some(0));
        assert_eq!(model.extremities(), model.ends.len());
    }

    proptest! {
        #[test]
        fn clustering_labels_are_dense_and_every_group_has_two_or_more_when_any_does(
            pts in proptest::collection::vec((-100.0f64..100.0, -100.0f64..100.0, -5.0f64..5.0, -5.0f64..5.0), 0..40)
        ) {
            let points: Vec<[f64; 2]> = pts.iter().map(|p| [p.0, p.1]).collect();
            let motion: Vec<[f64; 2]> = pts.iter().map(|p| [p.2, p.3]).collect();
            let labels = cluster_features(&points, &motion, &ClusterParams::default());
            prop_assert_eq!(labels.len(), points.len());
            let g = labels.iter().copied().max().map_or(0, |g| g + 1);
            let mut count = vec![0usize; g];
            for &l in &labels { count[l] += 1; }
            prop_assert!(count.iter().all(|&c| c > 0), "dense labels");
            if count.iter().any(|&c| c >= 2) {
                prop_assert!(count.iter().all(|&c| c >= 2), "singletons were attached: {count:?}");
            }
        }
    }
}
