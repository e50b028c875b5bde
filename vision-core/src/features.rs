//! A set of tracked features with stable ids that keeps itself at a target size.
//!
//! Each frame: [`FeatureSet::track`] moves every feature with the KLT tracker (optionally from
//! predicted positions) and drops the lost ones; [`FeatureSet::replenish`] detects Shi–Tomasi
//! corners where features are missing — only where the caller's mask allows and at least the
//! corner minimum distance away from every surviving feature — and gives them new ids. Ids are
//! never reused. After the first frames of a size nothing is allocated.
//!
//! # Example
//! ```
//! use vision_core::corners::CornerParams;
//! use vision_core::features::FeatureSet;
//! use vision_core::image::ImageView;
//! use vision_core::klt::{KltParams, KltTracker};
//! let (w, h) = (120, 100);
//! let f = |x: f32, y: f32| (128.0 + 60.0 * (x * 0.3).sin() * (y * 0.23).cos()) as u8;
//! let a: Vec<u8> = (0..w * h).map(|i| f((i % w) as f32, (i / w) as f32)).collect();
//! let view = ImageView::new(w, h, w, &a).unwrap();
//! let mut tracker = KltTracker::new(KltParams::default()).unwrap();
//! let mut set = FeatureSet::new(20, CornerParams::default());
//! tracker.push_frame(view).unwrap();
//! set.replenish(view, None).unwrap();
//! let ids: Vec<u64> = set.features().iter().map(|f| f.id).collect();
//! tracker.push_frame(view).unwrap();
//! set.track(&tracker, None).unwrap();
//! set.replenish(view, None).unwrap();
//! // Same image: every feature survives with its id.
//! assert!(ids.iter().all(|id| set.features().iter().any(|f| f.id == *id)));
//! ```

use alloc::vec::Vec;
use core::fmt;

use crate::corners::{CornerDetector, CornerError, CornerParams};
use crate::image::ImageView;
use crate::klt::{AffineTrack, KltError, KltTracker, Linear2, Track};

/// One live feature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// Stable id (never reused within a set).
    pub id: u64,
    /// Position in the latest frame, px.
    pub pos: [f32; 2],
    /// Frames it has been tracked through (0 when just detected).
    pub age: u32,
    /// KLT error score of the last tracking step (0 when just detected).
    pub error: f32,
    /// Appearance at the last drift checkpoint ([`FeatureSet::check_drift`]).
    reference: Patch,
}

/// Side of the patch compared by the drift check (px).
const PATCH_SIDE: usize = 9;
/// In-plane rotations `(sin, cos)` tried by the drift check besides none: ±12° and ±24°, so a
/// part turning in the image at up to ~50°/s keeps its features over 15 frames at 30 Hz.
const DRIFT_ROTATIONS: [(f32, f32); 4] = [
    (0.207_912, 0.978_148),
    (-0.207_912, 0.978_148),
    (0.406_737, 0.913_545),
    (-0.406_737, 0.913_545),
];
/// Pixels of a drift-check patch.
const PATCH_LEN: usize = PATCH_SIDE * PATCH_SIDE;

/// A gray patch around a feature, bilinearly sampled (u8 after rounding).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Patch([u8; PATCH_LEN]);

impl Default for Patch {
    fn default() -> Self {
        Self([0; PATCH_LEN])
    }
}

impl Patch {
    /// The patch centred on `pos` rotated by the angle of `(sin, cos)` (sampling along the
    /// rotated axes), or `None` when it does not fit in `image`.
    fn sample_rotated(
        image: &ImageView<'_, u8>,
        pos: [f32; 2],
        (sin, cos): (f32, f32),
    ) -> Option<Self> {
        let half = (PATCH_SIDE / 2) as f32;
        // The rotated patch fits in a square of half side `half · √2`.
        let reach = half * core::f32::consts::SQRT_2 + 1.0;
        let (w, h) = (image.width() as f32, image.height() as f32);
        if !(pos[0] - reach >= 0.0
            && pos[1] - reach >= 0.0
            && pos[0] + reach < w - 1.0
            && pos[1] + reach < h - 1.0)
        {
            return None;
        }
        let mut out = [0u8; PATCH_LEN];
        for r in 0..PATCH_SIDE {
            for c in 0..PATCH_SIDE {
                let (dx, dy) = (c as f32 - half, r as f32 - half);
                let x = pos[0] + cos * dx - sin * dy;
                let y = pos[1] + sin * dx + cos * dy;
                // Inside by the check above, so truncation is floor.
                let (ix, iy) = (x as usize, y as usize);
                out[r * PATCH_SIDE + c] = bilinear_u8(image, ix, iy, x - ix as f32, y - iy as f32)?;
            }
        }
        Some(Self(out))
    }

    /// The patch centred on `pos`, or `None` when it does not fit in `image`.
    fn sample(image: &ImageView<'_, u8>, pos: [f32; 2]) -> Option<Self> {
        let half = (PATCH_SIDE / 2) as f32;
        let (x0, y0) = (pos[0] - half, pos[1] - half);
        if !(x0.is_finite() && y0.is_finite()) || x0 < 0.0 || y0 < 0.0 {
            return None;
        }
        let (w, h) = (image.width() as f32, image.height() as f32);
        if x0 + PATCH_SIDE as f32 >= w || y0 + PATCH_SIDE as f32 >= h {
            return None;
        }
        // Non-negative here, so truncation is floor.
        let (ix, iy) = (x0 as usize, y0 as usize);
        let (fx, fy) = (x0 - ix as f32, y0 - iy as f32);
        let mut out = [0u8; PATCH_LEN];
        for r in 0..PATCH_SIDE {
            for c in 0..PATCH_SIDE {
                out[r * PATCH_SIDE + c] = bilinear_u8(image, ix + c, iy + r, fx, fy)?;
            }
        }
        Some(Self(out))
    }

    /// Zero-mean normalised cross-correlation in `[-1, 1]`; 0 when either patch is flat.
    fn zncc(&self, other: &Self) -> f32 {
        let n = PATCH_LEN as f32;
        let (mut sa, mut sb) = (0.0f32, 0.0f32);
        for (a, b) in self.0.iter().zip(&other.0) {
            sa += f32::from(*a);
            sb += f32::from(*b);
        }
        let (ma, mb) = (sa / n, sb / n);
        let (mut ab, mut aa, mut bb) = (0.0f32, 0.0f32, 0.0f32);
        for (a, b) in self.0.iter().zip(&other.0) {
            let (da, db) = (f32::from(*a) - ma, f32::from(*b) - mb);
            ab += da * db;
            aa += da * da;
            bb += db * db;
        }
        if aa <= f32::EPSILON || bb <= f32::EPSILON {
            return 0.0;
        }
        ab / crate::math::sqrtf(aa * bb)
    }
}

/// The appearance-drift test (paper 004 compares SURF descriptors over 15 frames and drops a
/// feature whose descriptor changed by more than 0.1; ipercept compares 9×9 gray patches by
/// zero-mean normalised cross-correlation, which is cheaper and as blind to brightness and
/// contrast changes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftParams {
    /// Frames between checkpoints (paper: 15).
    pub frames: u32,
    /// A feature whose patch correlates less than this with its patch at the previous
    /// checkpoint has drifted off what it was tracking (default 0.7).
    pub min_zncc: f32,
}

impl Default for DriftParams {
    fn default() -> Self {
        Self {
            frames: 15,
            min_zncc: 0.7,
        }
    }
}

/// Why the feature set could not be updated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FeatureError {
    /// Tracking failed.
    Klt(KltError),
    /// Detection failed.
    Corners(CornerError),
    /// The guesses do not match the features.
    GuessCount {
        /// Live features.
        features: usize,
        /// Guesses given.
        guesses: usize,
    },
}

impl fmt::Display for FeatureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Klt(e) => write!(f, "feature tracking: {e}"),
            Self::Corners(e) => write!(f, "feature detection: {e}"),
            Self::GuessCount { features, guesses } => {
                write!(f, "{guesses} guesses for {features} features")
            }
        }
    }
}

impl core::error::Error for FeatureError {}

impl From<KltError> for FeatureError {
    fn from(e: KltError) -> Self {
        Self::Klt(e)
    }
}

impl From<CornerError> for FeatureError {
    fn from(e: CornerError) -> Self {
        Self::Corners(e)
    }
}

/// Keeps up to `target` features alive; see the module docs.
#[derive(Debug, Clone)]
pub struct FeatureSet {
    target: usize,
    features: Vec<Feature>,
    next_id: u64,
    detector: CornerDetector,
    mask: Vec<u8>,
    points: Vec<[f32; 2]>,
    tracks: Vec<Track>,
    new_corners: Vec<[f32; 2]>,
    pass_mask: Vec<u8>,
    warp_points: Vec<[f32; 2]>,
    warp_guesses: Vec<([f32; 2], Linear2)>,
    warp_tracks: Vec<AffineTrack>,
    plain_points: Vec<[f32; 2]>,
    plain_guesses: Vec<[f32; 2]>,
    plain_tracks: Vec<Track>,
    /// Buckets `(columns, rows)` for [`FeatureSet::set_grid`]; `(0, 0)` = off.
    grid: (usize, usize),
    cell_counts: Vec<usize>,
    cell_quota: Vec<u16>,
    /// Features allowed beyond the target in cells above the even share.
    extra: usize,
}

impl FeatureSet {
    /// An empty set that aims at `target` features, detecting with `corner_params`.
    #[must_use]
    pub fn new(target: usize, corner_params: CornerParams) -> Self {
        Self {
            target,
            features: Vec::with_capacity(target),
            next_id: 0,
            detector: CornerDetector::new(corner_params),
            mask: Vec::new(),
            points: Vec::with_capacity(target),
            tracks: Vec::with_capacity(target),
            new_corners: Vec::with_capacity(target),
            pass_mask: Vec::new(),
            warp_points: Vec::new(),
            warp_guesses: Vec::new(),
            warp_tracks: Vec::new(),
            plain_points: Vec::new(),
            plain_guesses: Vec::new(),
            plain_tracks: Vec::new(),
            grid: (0, 0),
            cell_counts: Vec::new(),
            cell_quota: Vec::new(),
            extra: 0,
        }
    }

    /// Spreads new features over a `columns × rows` grid: [`FeatureSet::replenish`] first fills
    /// each cell up to its share of the target (strongest corners first), and only then takes
    /// the remaining strongest corners anywhere. Without it (the default, or `(0, 0)`) corners
    /// are taken strongest first over the whole image, as OpenCV does, and crowd onto the most
    /// textured surfaces.
    ///
    /// The grid also makes the detector's quality level local to each cell
    /// ([`CornerParams::cells`]), so a cell of weak texture has candidates of its own.
    pub fn set_grid(&mut self, columns: usize, rows: usize) {
        self.grid = if columns == 0 || rows == 0 {
            (0, 0)
        } else {
            (columns, rows)
        };
        let mut p = *self.detector.params();
        p.cells = self.grid;
        self.detector.set_params(p);
    }

    /// The live features.
    #[must_use]
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// Target size.
    #[must_use]
    pub fn target(&self) -> usize {
        self.target
    }

    /// The appearance-drift test of paper 004: every `params.frames` frames of its age, a
    /// feature's patch in `image` (the frame it was last tracked into) is compared with its
    /// patch at the previous checkpoint (its first frame at first), and the feature is dropped
    /// when they correlate less than `params.min_zncc`, or the patch leaves the image. Returns
    /// how many were dropped. A tracker window that slid off its surface (onto a silhouette, a
    /// specular highlight, a texture streaming past a grazing view) is caught this way.
    pub fn check_drift(&mut self, image: ImageView<'_, u8>, params: &DriftParams) -> usize {
        let before = self.features.len();
        let every = params.frames.max(1);
        self.features.retain_mut(|f| {
            if f.age % every != 0 {
                return true;
            }
            let Some(now) = Patch::sample(&image, f.pos) else {
                return false;
            };
            // A part turning in the image plane turns its patches too (SURF, the paper's
            // descriptor, is rotation invariant): the best of a few rotations counts.
            let keep = f.age == 0
                || f.reference.zncc(&now) >= params.min_zncc
                || DRIFT_ROTATIONS.iter().any(|&a| {
                    Patch::sample_rotated(&image, f.pos, a)
                        .is_some_and(|p| f.reference.zncc(&p) >= params.min_zncc)
                });
            f.reference = now;
            keep
        });
        before - self.features.len()
    }

    /// Drops the features for which `keep` is false (the survivors keep their order and ids;
    /// [`FeatureSet::replenish`] refills).
    pub fn retain(&mut self, keep: impl FnMut(&Feature) -> bool) {
        self.features.retain(keep);
    }

    /// Tracks every feature from the tracker's previous frame into its current one and drops the
    /// lost ones (the order of the survivors is kept). `guesses[i]` predicts `features()[i]`.
    ///
    /// # Errors
    /// [`FeatureError::GuessCount`]; [`FeatureError::Klt`] (the set is then unchanged).
    pub fn track(
        &mut self,
        tracker: &KltTracker,
        guesses: Option<&[[f32; 2]]>,
    ) -> Result<(), FeatureError> {
        if let Some(g) = guesses {
            if g.len() != self.features.len() {
                return Err(FeatureError::GuessCount {
                    features: self.features.len(),
                    guesses: g.len(),
                });
            }
        }
        self.points.clear();
        self.points.extend(self.features.iter().map(|f| f.pos));
        self.tracks.clear();
        self.tracks.resize(self.features.len(), Track::default());
        tracker.track(&self.points, guesses, &mut self.tracks)?;
        self.keep_tracked();
        Ok(())
    }

    /// As [`FeatureSet::track`], with the features whose `warps[i]` is given tracked by affine
    /// windows from that predicted position and linear part ([`KltTracker::track_affine`]; a
    /// part's 3-D motion predicts how its surface squeezes or turns in the image), the others
    /// by translation from `guesses`.
    ///
    /// # Errors
    /// [`FeatureError::GuessCount`] when `guesses` or `warps` do not match the features;
    /// [`FeatureError::Klt`] (the set is then unchanged).
    pub fn track_with_warps(
        &mut self,
        tracker: &KltTracker,
        guesses: &[[f32; 2]],
        warps: &[Option<Linear2>],
    ) -> Result<(), FeatureError> {
        let n = self.features.len();
        for len in [guesses.len(), warps.len()] {
            if len != n {
                return Err(FeatureError::GuessCount {
                    features: n,
                    guesses: len,
                });
            }
        }
        self.points.clear();
        self.points.extend(self.features.iter().map(|f| f.pos));
        self.tracks.clear();
        self.tracks.resize(n, Track::default());
        if warps.iter().all(Option::is_none) {
            tracker.track(&self.points, Some(guesses), &mut self.tracks)?;
            self.keep_tracked();
            return Ok(());
        }
        // The translation subset, gathered, tracked and scattered back.
        self.plain_points.clear();
        self.plain_guesses.clear();
        for ((p, g), w) in self.points.iter().zip(guesses).zip(warps) {
            if w.is_none() {
                self.plain_points.push(*p);
                self.plain_guesses.push(*g);
            }
        }
        self.plain_tracks.clear();
        self.plain_tracks
            .resize(self.plain_points.len(), Track::default());
        tracker.track(
            &self.plain_points,
            Some(&self.plain_guesses),
            &mut self.plain_tracks,
        )?;
        let plain = self
            .tracks
            .iter_mut()
            .zip(warps)
            .filter(|(_, w)| w.is_none());
        for ((t, _), p) in plain.zip(&self.plain_tracks) {
            *t = *p;
        }
        // The warped subset, gathered.
        self.warp_points.clear();
        self.warp_guesses.clear();
        for ((p, g), w) in self.points.iter().zip(guesses).zip(warps) {
            if let Some(linear) = w {
                self.warp_points.push(*p);
                self.warp_guesses.push((*g, *linear));
            }
        }
        if !self.warp_points.is_empty() {
            self.warp_tracks.clear();
            self.warp_tracks
                .resize(self.warp_points.len(), AffineTrack::default());
            tracker.track_affine(
                &self.warp_points,
                Some(&self.warp_guesses),
                &mut self.warp_tracks,
            )?;
            let warped = self
                .tracks
                .iter_mut()
                .zip(warps)
                .filter(|(_, w)| w.is_some());
            for ((t, _), a) in warped.zip(&self.warp_tracks) {
                *t = a.track;
            }
        }
        self.keep_tracked();
        Ok(())
    }

    /// Moves the features to their tracks and drops the lost ones.
    fn keep_tracked(&mut self) {
        let mut i = 0;
        let tracks = &self.tracks;
        self.features.retain_mut(|f| {
            let t = tracks[i];
            i += 1;
            if t.is_tracked() {
                f.pos = t.pos;
                f.age = f.age.saturating_add(1);
                f.error = t.error;
                true
            } else {
                false
            }
        });
    }

    /// Detects corners in `image` to bring the set back to its target: only where `mask` (same
    /// size, non-zero = allowed) allows and at least the corner minimum distance from every live
    /// feature. Returns how many were added.
    ///
    /// # Errors
    /// [`FeatureError::Corners`] (for example a mask of the wrong size).
    pub fn replenish(
        &mut self,
        image: ImageView<'_, u8>,
        mask: Option<ImageView<'_, u8>>,
    ) -> Result<usize, FeatureError> {
        let missing = self.target.saturating_sub(self.features.len());
        let extra = if self.grid.0 > 0 && self.cell_quota.len() == self.grid.0 * self.grid.1 {
            self.extra
        } else {
            0
        };
        if missing == 0 && self.features.len() >= self.target + extra {
            return Ok(0);
        }
        let (w, h) = (image.width(), image.height());
        self.mask.clear();
        self.mask.resize(w * h, 1);
        if let Some(m) = &mask {
            if m.width() != w || m.height() != h {
                return Err(CornerError::MaskSize {
                    image: (w, h),
                    mask: (m.width(), m.height()),
                }
                .into());
            }
            for (y, row) in m.rows().enumerate() {
                for (d, &s) in self.mask[y * w..y * w + w].iter_mut().zip(row) {
                    *d = u8::from(s != 0);
                }
            }
        }
        // Clear a disc of the minimum distance around each live feature.
        let r = self.detector.params().min_distance_px.max(0.0);
        for f in &self.features {
            clear_disc(&mut self.mask, w, h, f.pos, r);
        }
        let (cols, rows) = self.grid;
        if cols == 0 {
            self.new_corners.clear();
            self.new_corners.resize(missing, [0.0; 2]);
            let mask_view = ImageView::new(w, h, w, &self.mask).map_err(CornerError::Image)?;
            let n = self
                .detector
                .detect(image, Some(mask_view), &mut self.new_corners)?;
            for i in 0..n {
                let pos = self.new_corners[i];
                self.push_new(pos);
            }
            return Ok(n);
        }
        let cell_of = |p: [f32; 2]| grid_cell((cols, rows), w, h, p);
        self.cell_counts.clear();
        self.cell_counts.resize(cols * rows, 0);
        for f in &self.features {
            self.cell_counts[cell_of(f.pos)] += 1;
        }
        let cells = cols * rows;
        let base = self.target.div_ceil(cells);
        if self.cell_quota.len() != cells {
            self.cell_quota.clear();
            self.cell_quota.resize(cells, base as u16);
        }
        let r = self.detector.params().min_distance_px.max(0.0);
        let mut added = 0;
        let mut scored = false;
        // Pass 0: the cells given more than the even share (where parts move), up to their
        // quota; pass 1: every cell below its quota (the detector's quality is local to the
        // same cells, so a weakly textured cell competes on equal terms); pass 2: the strongest
        // anywhere.
        for pass in 0..3 {
            // Pass 0 may use the extra features; the others fill up to the target.
            let budget = if pass == 0 {
                self.target + extra
            } else {
                self.target
            };
            let rest = budget.saturating_sub(self.features.len());
            if rest == 0 {
                continue;
            }
            let quota = &self.cell_quota;
            let counts = &self.cell_counts;
            let wanted = |c: usize| {
                let q = usize::from(quota[c]);
                match pass {
                    0 => q > base && counts[c] < q,
                    1 => counts[c] < q,
                    _ => true,
                }
            };
            if pass == 0 && !(0..cells).any(wanted) {
                continue;
            }
            self.pass_mask.clear();
            self.pass_mask.resize(w * h, 0);
            for y in 0..h {
                let row_cells = (y * rows / h).min(rows - 1) * cols;
                let (src, dst) = (
                    &self.mask[y * w..y * w + w],
                    &mut self.pass_mask[y * w..y * w + w],
                );
                // Cell columns are contiguous runs of x.
                for cx in 0..cols {
                    if !wanted(row_cells + cx) {
                        continue;
                    }
                    let (x0, x1) = ((cx * w).div_ceil(cols), ((cx + 1) * w).div_ceil(cols));
                    let (x0, x1) = (x0.min(w), x1.min(w));
                    dst[x0..x1].copy_from_slice(&src[x0..x1]);
                }
            }
            let candidates = if pass < 2 { 10 * rest } else { rest };
            self.new_corners.clear();
            self.new_corners.resize(candidates, [0.0; 2]);
            let view = ImageView::new(w, h, w, &self.pass_mask).map_err(CornerError::Image)?;
            let n = if scored {
                self.detector
                    .detect_again(Some(view), &mut self.new_corners)?
            } else {
                scored = true;
                self.detector
                    .detect(image, Some(view), &mut self.new_corners)?
            };
            let first_new = self.features.len();
            for i in 0..n {
                if self.features.len() - first_new == rest {
                    break;
                }
                let pos = self.new_corners[i];
                let c = cell_of(pos);
                if pass == 2 || self.cell_counts[c] < usize::from(self.cell_quota[c]) {
                    self.cell_counts[c] += 1;
                    self.push_new(pos);
                    added += 1;
                }
            }
            // Later passes keep the minimum distance to the features just added too.
            for k in first_new..self.features.len() {
                let p = self.features[k].pos;
                clear_disc(&mut self.mask, w, h, p, r);
            }
        }
        Ok(added)
    }

    /// The grid cell of pixel `pos` in a `width × height` image (`None` without a grid).
    #[must_use]
    pub fn cell_of(&self, pos: [f32; 2], width: usize, height: usize) -> Option<usize> {
        let (cols, _) = self.grid;
        (cols > 0 && width > 0 && height > 0).then(|| grid_cell(self.grid, width, height, pos))
    }

    /// The grid `(columns, rows)` (`(0, 0)` without one).
    #[must_use]
    pub fn grid(&self) -> (usize, usize) {
        self.grid
    }

    /// Per-cell quotas for the next [`FeatureSet::replenish`] (row-major, one per grid cell):
    /// cells given more than the even share `target / cells` are filled first. Quotas of the
    /// wrong length are ignored (every cell gets the even share).
    ///
    /// Up to `extra` features beyond the target may be added to those cells (so a small moving
    /// part gets enough features without taking them from the rest of the view).
    pub fn set_cell_quotas(&mut self, quotas: &[u16], extra: usize) {
        self.cell_quota.clear();
        self.cell_quota.extend_from_slice(quotas);
        self.extra = extra;
        // Room for the extra features once, not when they first come.
        let most = self.target + extra;
        self.features
            .reserve(most.saturating_sub(self.features.len()));
        self.points.reserve(most.saturating_sub(self.points.len()));
        self.tracks.reserve(most.saturating_sub(self.tracks.len()));
        self.warp_points
            .reserve(most.saturating_sub(self.warp_points.len()));
        self.warp_guesses
            .reserve(most.saturating_sub(self.warp_guesses.len()));
        self.warp_tracks
            .reserve(most.saturating_sub(self.warp_tracks.len()));
    }

    fn push_new(&mut self, pos: [f32; 2]) {
        self.features.push(Feature {
            id: self.next_id,
            pos,
            age: 0,
            error: 0.0,
            reference: Patch::default(),
        });
        self.next_id += 1;
    }
}

/// `image` bilinearly at `(x + fx, y + fy)` (`fx, fy ∈ [0, 1)`), rounded; `None` when the
/// 2×2 neighbourhood leaves the image.
fn bilinear_u8(image: &ImageView<'_, u8>, x: usize, y: usize, fx: f32, fy: f32) -> Option<u8> {
    let (a, b) = (image.row(y)?, image.row(y + 1)?);
    let (a0, a1, b0, b1) = (a.get(x)?, a.get(x + 1)?, b.get(x)?, b.get(x + 1)?);
    let top = f32::from(*a0) * (1.0 - fx) + f32::from(*a1) * fx;
    let bottom = f32::from(*b0) * (1.0 - fx) + f32::from(*b1) * fx;
    Some((top * (1.0 - fy) + bottom * fy + 0.5) as u8)
}

/// The cell (row-major) of pixel `pos` in a `w × h` image cut into a `(columns, rows)` grid
/// (both non-zero); positions outside fall into the nearest cell.
fn grid_cell((cols, rows): (usize, usize), w: usize, h: usize, pos: [f32; 2]) -> usize {
    let (x, y) = (pos[0].max(0.0) as usize, pos[1].max(0.0) as usize);
    (y * rows / h.max(1)).min(rows - 1) * cols + (x * cols / w.max(1)).min(cols - 1)
}

/// Zeroes `mask` (`w × h`) within distance `r` of `pos`.
fn clear_disc(mask: &mut [u8], w: usize, h: usize, pos: [f32; 2], r: f32) {
    let r2 = r * r;
    let ri = r as isize + 1;
    let (cx, cy) = (pos[0] as isize, pos[1] as isize);
    for y in (cy - ri).max(0)..(cy + ri + 1).min(h as isize) {
        for x in (cx - ri).max(0)..(cx + ri + 1).min(w as isize) {
            let (dx, dy) = (x as f32 - pos[0], y as f32 - pos[1]);
            if dx * dx + dy * dy < r2 {
                mask[y as usize * w + x as usize] = 0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec::Vec;

    /// 320×80: a strong checker (contrast 200) on the left half, a weak one (contrast 30) on the
    /// right; 10 px cells.
    fn two_textures() -> Vec<u8> {
        (0..320 * 80)
            .map(|i| {
                let (x, y) = (i % 320, i / 320);
                let on = ((x / 10) + (y / 10)) % 2 == 0;
                match (x < 160, on) {
                    (true, true) => 228,
                    (true, false) => 28,
                    (false, true) => 143,
                    (false, false) => 113,
                }
            })
            .collect()
    }

    #[test]
    fn a_grid_spreads_new_features_over_weak_texture_too() {
        let img = two_textures();
        let view = ImageView::new(320, 80, 320, &img).unwrap();
        let right = |set: &FeatureSet| set.features().iter().filter(|f| f.pos[0] > 165.0).count();
        let mut plain = FeatureSet::new(40, CornerParams::default());
        plain.replenish(view, None).unwrap();
        assert_eq!(plain.features().len(), 40);
        assert_eq!(
            right(&plain),
            0,
            "strongest first: all on the strong texture"
        );
        let mut spread = FeatureSet::new(40, CornerParams::default());
        spread.set_grid(4, 2);
        assert_eq!(spread.replenish(view, None).unwrap(), 40);
        assert!(
            right(&spread) >= 15,
            "{} on the weak texture",
            right(&spread)
        );
        // Ids stay unique and the minimum distance holds between the new features.
        let min_d = CornerParams::default().min_distance_px;
        let f = spread.features();
        for (i, a) in f.iter().enumerate() {
            for b in &f[i + 1..] {
                assert_ne!(a.id, b.id);
                let d = ((a.pos[0] - b.pos[0]).powi(2) + (a.pos[1] - b.pos[1]).powi(2)).sqrt();
                assert!(d >= min_d - 1e-3, "{d}");
            }
        }
    }

    /// 320×80 of smoothed random texture (a 3×3 box over hashed noise).
    fn random_texture(seed: u32) -> Vec<u8> {
        let hash = |x: u32, y: u32| {
            let mut v = x.wrapping_mul(0x9e37_79b9) ^ y.wrapping_mul(0x85eb_ca6b) ^ seed;
            v ^= v >> 15;
            v = v.wrapping_mul(0x2c1b_3c6d);
            v ^= v >> 12;
            (v & 0xff) as i32
        };
        (0..320i32 * 80)
            .map(|i| {
                let (x, y) = (i % 320, i / 320);
                let mut sum = 0;
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        sum += hash((x + dx + 8) as u32, (y + dy + 8) as u32);
                    }
                }
                (sum / 9) as u8
            })
            .collect()
    }

    #[test]
    fn the_drift_check_drops_features_whose_patch_changed_and_keeps_the_rest() {
        let img = random_texture(5);
        let view = ImageView::new(320, 80, 320, &img).unwrap();
        let mut set = FeatureSet::new(30, CornerParams::default());
        set.set_grid(4, 2);
        set.replenish(view, None).unwrap();
        let params = DriftParams {
            frames: 2,
            min_zncc: 0.7,
        };
        // Age 0: the reference is taken; only features whose patch leaves the image go.
        let at_border = set
            .features()
            .iter()
            .filter(|f| {
                f.pos
                    .iter()
                    .zip([320.0, 80.0])
                    .any(|(p, m)| *p < 5.0 || *p > m - 6.0)
            })
            .count();
        assert_eq!(set.check_drift(view, &params), at_border);
        let n = set.features().len();
        // Two frames later the left half's texture has slid by 4 px under features that stayed
        // put (a tracker stuck on a silhouette); the right half is unchanged but for a turn of
        // 20° about each feature (a part turning in the image keeps its features).
        let turned = |x: usize, y: usize, c: [f32; 2]| {
            let (s, co) = (0.342_020f32, 0.939_693f32);
            let (dx, dy) = (x as f32 - c[0], y as f32 - c[1]);
            let (sx, sy) = (c[0] + co * dx + s * dy, c[1] - s * dx + co * dy);
            img[(sy.round().clamp(0.0, 79.0) as usize) * 320
                + sx.round().clamp(0.0, 319.0) as usize]
        };
        let mut moved = img.clone();
        for y in 0..80 {
            for x in 0..160 {
                moved[y * 320 + x] = img[y * 320 + (x + 4) % 320];
            }
        }
        for f in set.features().iter().filter(|f| f.pos[0] >= 170.0) {
            let (cx, cy) = (f.pos[0] as usize, f.pos[1] as usize);
            for y in cy.saturating_sub(6)..(cy + 7).min(80) {
                for x in cx.saturating_sub(6)..(cx + 7).min(320) {
                    moved[y * 320 + x] = turned(x, y, f.pos);
                }
            }
        }
        for f in &mut set.features {
            f.age = 2;
        }
        let left = set.features().iter().filter(|f| f.pos[0] < 150.0).count();
        let right = set.features().iter().filter(|f| f.pos[0] >= 170.0).count();
        let slid = moved;
        let dropped = set.check_drift(ImageView::new(320, 80, 320, &slid).unwrap(), &params);
        assert!(left > 0 && right > 0);
        assert!(
            dropped >= left,
            "{dropped} dropped of {left} on the slid half"
        );
        assert_eq!(set.features().len(), n - dropped);
        assert!(set.features().iter().all(|f| f.pos[0] >= 150.0));
        let kept = set.features().iter().filter(|f| f.pos[0] >= 170.0).count();
        assert!(kept + 1 >= right, "{kept} of {right} turned features kept");
        // Off-checkpoint frames check nothing.
        for f in &mut set.features {
            f.age = 3;
        }
        assert_eq!(
            set.check_drift(ImageView::new(320, 80, 320, &slid).unwrap(), &params),
            0
        );
    }

    #[test]
    fn cells_with_a_larger_quota_fill_first_and_may_use_the_extra_features() {
        let img = random_texture(11);
        let view = ImageView::new(320, 80, 320, &img).unwrap();
        let mut set = FeatureSet::new(16, CornerParams::default());
        set.set_grid(8, 2);
        assert_eq!(set.replenish(view, None).unwrap(), 16);
        let cell = |set: &FeatureSet, c: usize| {
            set.features()
                .iter()
                .filter(|f| set.cell_of(f.pos, 320, 80) == Some(c))
                .count()
        };
        assert!((0..16).all(|c| cell(&set, c) == 1), "one per cell first");
        // Cell 5 (top row, x 200..240) gets 6 features, 5 of them beyond the target.
        let mut quotas = [1u16; 16];
        quotas[5] = 6;
        set.set_cell_quotas(&quotas, 5);
        assert_eq!(set.replenish(view, None).unwrap(), 5);
        assert_eq!(cell(&set, 5), 6);
        assert_eq!(set.features().len(), 21);
        // Without extra features, nothing is added beyond the target.
        set.set_cell_quotas(&[2u16; 16], 0);
        assert_eq!(set.replenish(view, None).unwrap(), 0);
        // Quotas of the wrong length are ignored.
        set.set_cell_quotas(&[9u16; 3], 50);
        assert_eq!(set.replenish(view, None).unwrap(), 0);
    }

    #[test]
    fn tracking_with_no_warps_is_tracking_and_warps_must_match() {
        let img = random_texture(3);
        let shifted: Vec<u8> = (0..320 * 80)
            .map(|i| img[(i / 320) * 320 + (i % 320 + 318) % 320])
            .collect();
        let mut tracker = KltTracker::new(crate::klt::KltParams::default()).unwrap();
        tracker
            .push_frame(ImageView::new(320, 80, 320, &img).unwrap())
            .unwrap();
        tracker
            .push_frame(ImageView::new(320, 80, 320, &shifted).unwrap())
            .unwrap();
        let mut a = FeatureSet::new(20, CornerParams::default());
        a.replenish(ImageView::new(320, 80, 320, &img).unwrap(), None)
            .unwrap();
        let mut b = a.clone();
        let guesses: Vec<[f32; 2]> = a.features().iter().map(|f| f.pos).collect();
        a.track(&tracker, Some(&guesses)).unwrap();
        let none = alloc::vec![None; guesses.len()];
        b.track_with_warps(&tracker, &guesses, &none).unwrap();
        assert_eq!(a.features(), b.features());
        // With identity warps the features follow the 2 px shift too.
        let mut c = FeatureSet::new(20, CornerParams::default());
        c.replenish(ImageView::new(320, 80, 320, &img).unwrap(), None)
            .unwrap();
        let before: Vec<[f32; 2]> = c.features().iter().map(|f| f.pos).collect();
        let warps = alloc::vec![Some(crate::klt::IDENTITY2); before.len()];
        c.track_with_warps(&tracker, &before, &warps).unwrap();
        let moved: Vec<f32> = c
            .features()
            .iter()
            .filter_map(|f| {
                let i = before.iter().position(|p| {
                    (p[1] - f.pos[1]).abs() < 0.5 && (p[0] + 2.0 - f.pos[0]).abs() < 0.5
                })?;
                Some(before[i][0])
            })
            .collect();
        assert!(
            moved.len() + 3 >= c.features().len(),
            "{} of {}",
            moved.len(),
            c.features().len()
        );
        assert!(matches!(
            c.track_with_warps(&tracker, &before[..1], &warps[..1]),
            Err(FeatureError::GuessCount { .. })
        ));
    }
}
