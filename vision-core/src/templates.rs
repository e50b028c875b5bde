//! Paper 001 (Kenney, Buckley & Brock, section III): interactive segmentation from motion —
//! motion templates tracked over the pixel model's motion image, new objects from unexplained
//! motion, accumulation, and max-flow segmentation per template.
//!
//! Per frame ([`MotionSegmenter::push`]):
//!
//! 1. **Motion**: the [`pixel_model`](crate::pixel_model) turns the colour frame into a motion
//!    level 0–255 per pixel (after learning the noise from the first frames).
//! 2. **Template tracking**: each template keeps `n_f` features ([`MotionParams::features`], 50
//!    in the paper), drawn at random from its high-motion pixels with their colour. Every rigid
//!    image motion within `±search_px` and `±search_deg` of the template's last pose is scored by
//!    `½ · (share of features on motion) + ½ · (colour similarity of the features)`, and the best
//!    becomes the new pose.
//! 3. **New objects**: the motion the templates explain (their support, grown by
//!    [`MotionParams::grow_px`]) is removed. Before any template exists, more than `T_manip`
//!    moving pixels make the first template, the manipulator, from the whole motion image (it
//!    enters the view gradually); afterwards more than `T_motion` unexplained moving pixels make a
//!    new template from the unexplained motion minus the previous frame's motion (an object's
//!    pixels all start moving at once; the manipulator's were moving already).
//! 4. **Accumulation**: the motion of each moving template's area (its support grown by
//!    `grow_px`, other templates removed) is blended into the template in the template's own
//!    frame, `p_acc = (1 − α) p_acc + α p_n`. A template that does not move this frame (its pose
//!    unchanged) keeps its evidence: a still object shows no motion, which says nothing about its
//!    extent.
//! 5. **Segmentation**: per template, a 4-connected grid over its support's bounding box (plus a
//!    margin) with pairwise weight `w`, pixels whose accumulated level exceeds `T_seg` tied to the
//!    source with `w_f`, the others to the sink with `w_b`; Boykov–Kolmogorov max-flow
//!    ([`GridMaxFlow`]) gives the mask. Where masks overlap, the template with the higher
//!    accumulated level wins. Two things make the cut cheaper without changing the mask: it runs
//!    only in the box of the pixels tied to the source (nothing outside can be foreground, see
//!    `cut_box`), and it starts from the flows of the template's previous cut, shifted with its
//!    motion ([`GridMaxFlow::solve_grid_warm`]), so it needs a few hundred augmentations instead
//!    of thousands.
//!
//! # Thresholds and resolution
//! `T_motion = 400` and `T_manip = 7000` pixels are the paper's, for its 640×480 camera; they are
//! areas, so [`MotionParams::for_image`] scales them by `width · height / (640 · 480)`.
//! `search_px` and `grow_px` are lengths: they scale with `width / 640` (and with the frame rate:
//! the search must cover the largest motion between two frames).
//!
//! Steady state allocates nothing: every buffer is sized on the first frame.

use alloc::vec;
use alloc::vec::Vec;
use core::fmt;

use crate::image::{ImageView, Rgb8};
use crate::math;
use crate::maxflow::{Connectivity, Grid, GridFlows, GridMaxFlow, MaxFlowError, Pairwise};
use crate::pixel_model::{
    buffer_len, Channels, Phase, PixelModel, PixelModelError, PixelModelParams,
};

/// Motion level from which a pixel counts as "high motion" when features are drawn.
pub const FEATURE_LEVEL: u8 = 128;

/// Features whose colour similarities (at most `3 · 255` each) a `u16` sum holds.
const U16_FEATURES: usize = u16::MAX as usize / (3 * 255);

/// Most features per template [`MotionParams::validate`] accepts.
pub const MAX_FEATURES: usize = 4096;

/// Most rotation steps either side of the last pose [`MotionParams::validate`] accepts
/// (`search_deg / step_deg`).
pub const MAX_ROTATION_STEPS: u32 = 64;

/// Parameters of [`MotionSegmenter`]; defaults from paper 001 where it gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionParams {
    /// The pixel model (n = 10, T_in = 5, T_out = 15).
    pub pixel: PixelModelParams,
    /// Features per template, `n_f` (paper: 50).
    pub features: usize,
    /// Translations searched per frame, ±pixels (default 16: the paper does not give its `x`;
    /// it must cover the fastest image motion between two frames).
    pub search_px: i32,
    /// Rotations searched per frame, ±degrees (default 6).
    pub search_deg: f32,
    /// Step of the rotation search, degrees (default 2).
    pub step_deg: f32,
    /// More unexplained moving pixels than this make a new object (paper: 400 at 640×480).
    pub t_motion: u32,
    /// More moving pixels than this, before any template exists, make the manipulator's template
    /// (paper: 7000 at 640×480).
    pub t_manip: u32,
    /// Accumulation weight α of the current frame (paper: 0.2); 0 disables accumulation (a
    /// template is then its creation frame's motion).
    pub alpha: f32,
    /// Growth of a template's area around its support, pixels: the motion it explains and where
    /// it accumulates (default 4).
    pub grow_px: usize,
    /// Accumulated level above which a pixel is tied to the foreground (default 24).
    pub t_seg: u8,
    /// Pairwise weight `w` between 4-neighbours (default 20). Motion evidence of an untextured
    /// object is its outline; the cut fills a closed outline of area `A` and perimeter `P` when
    /// `A · w_b < P · w`, so `w / w_b` bounds the `A / P` of the objects filled (20: a square of
    /// up to 80 px).
    pub w: i32,
    /// Foreground tie `w_f` (default 20): blobs of evidence with fewer pixels than their
    /// perimeter are dropped as noise.
    pub w_f: i32,
    /// Background tie `w_b` (default 1).
    pub w_b: i32,
    /// Most templates (labels 1..=max_templates; at most 255).
    pub max_templates: usize,
    /// A moving pixel with fewer moving 8-neighbours than this is sensor noise and is cleared
    /// (default 2; 0 keeps every pixel). Not in the paper: its model compares each pixel with
    /// the previous frame's value, so the difference carries the noise of two frames, and with σ
    /// learned from 10 frames a fraction of a percent of still pixels pass `T_in·σ` in every
    /// frame — thousands at 640×480, far above `T_motion`. Real motion comes in connected
    /// regions and survives.
    pub min_neighbours: u8,
    /// Share of a template's features that must land on motion for it to count as moving this
    /// frame, and so to accumulate (default 0.25).
    pub min_motion_share: f32,
    /// A template this many frames old or younger takes in new motion next to it instead of
    /// letting it make another template (default 3; see [`MotionSegmenter`]'s `absorb`).
    pub young_frames: u64,
    /// A new template keeps only the connected pieces of motion with at least this many pixels
    /// (default 16; scales with the image area like `T_motion`).
    pub min_blob: usize,
    /// Seed of the feature draws.
    pub seed: u64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            pixel: PixelModelParams::default(),
            features: 50,
            search_px: 16,
            search_deg: 6.0,
            step_deg: 2.0,
            t_motion: 400,
            t_manip: 7000,
            alpha: 0.2,
            grow_px: 4,
            t_seg: 24,
            w: 20,
            w_f: 20,
            w_b: 1,
            max_templates: 32,
            min_neighbours: 2,
            min_motion_share: 0.25,
            young_frames: 3,
            min_blob: 16,
            seed: 0x5eed,
        }
    }
}

impl MotionParams {
    /// The defaults with the paper's area thresholds and the lengths scaled from 640×480 to
    /// `width × height` (module docs).
    #[must_use]
    pub fn for_image(width: usize, height: usize) -> Self {
        let d = Self::default();
        let area = (width * height) as f32 / (640.0 * 480.0);
        let length = width as f32 / 640.0;
        Self {
            t_motion: math::roundf(d.t_motion as f32 * area).max(1.0) as u32,
            t_manip: math::roundf(d.t_manip as f32 * area).max(1.0) as u32,
            search_px: math::roundf(d.search_px as f32 * length).max(1.0) as i32,
            grow_px: math::roundf(d.grow_px as f32 * length).max(1.0) as usize,
            min_blob: math::roundf(d.min_blob as f32 * area).max(1.0) as usize,
            ..d
        }
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`MotionError::InvalidParams`] naming the first bad field, or the pixel model's error.
    pub fn validate(&self) -> Result<(), MotionError> {
        self.pixel.validate().map_err(MotionError::PixelModel)?;
        let bad = |field: &'static str| Err(MotionError::InvalidParams { field });
        if !(1..=MAX_FEATURES).contains(&self.features) {
            return bad("features");
        }
        if !(0..=64).contains(&self.search_px) {
            return bad("search_px");
        }
        if !(self.search_deg.is_finite() && (0.0..=45.0).contains(&self.search_deg)) {
            return bad("search_deg");
        }
        // At most MAX_ROTATION_STEPS rotations either side: the search stays bounded.
        if !(self.step_deg.is_finite()
            && self.step_deg > 0.0
            && self.search_deg <= self.step_deg * MAX_ROTATION_STEPS as f32)
        {
            return bad("step_deg");
        }
        if !(self.alpha.is_finite() && (0.0..=1.0).contains(&self.alpha)) {
            return bad("alpha");
        }
        if self.grow_px > 64 {
            return bad("grow_px");
        }
        // Sink ties reach w_b + 4 w; keep every capacity far from i32's range.
        let weight_ok = |w: i32| (0..=crate::maxflow::MAX_PAIRWISE / 16).contains(&w);
        if !weight_ok(self.w) {
            return bad("w");
        }
        if !weight_ok(self.w_f) {
            return bad("w_f");
        }
        if !weight_ok(self.w_b) {
            return bad("w_b");
        }
        if !(1..=255).contains(&self.max_templates) {
            return bad("max_templates");
        }
        if !(self.min_motion_share.is_finite() && (0.0..=1.0).contains(&self.min_motion_share)) {
            return bad("min_motion_share");
        }
        if self.min_neighbours > 8 {
            return bad("min_neighbours");
        }
        Ok(())
    }
}

/// Errors of [`MotionSegmenter`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum MotionError {
    /// A parameter is out of range.
    InvalidParams {
        /// The field.
        field: &'static str,
    },
    /// The frame differs in size from the first one.
    SizeMismatch {
        /// Size of the first frame.
        expected: (usize, usize),
        /// Size of this frame.
        got: (usize, usize),
    },
    /// The image is empty or too large to model.
    BadSize {
        /// Its size.
        size: (usize, usize),
    },
    /// The pixel model refused.
    PixelModel(PixelModelError),
    /// Max-flow refused (a bug: the grids are built from checked sizes).
    MaxFlow(MaxFlowError),
}

impl fmt::Display for MotionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParams { field } => write!(f, "motion segmentation: invalid {field}"),
            Self::SizeMismatch { expected, got } => write!(
                f,
                "motion segmentation: frame is {}x{}, the stream started at {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            Self::BadSize { size } => {
                write!(
                    f,
                    "motion segmentation: cannot model a {}x{} image",
                    size.0, size.1
                )
            }
            Self::PixelModel(e) => write!(f, "motion segmentation: {e}"),
            Self::MaxFlow(e) => write!(f, "motion segmentation: {e}"),
        }
    }
}

impl core::error::Error for MotionError {}

/// A rigid image motion: rotation `theta_rad` about `origin`, then translation `t`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// Translation, pixels.
    pub t: [f32; 2],
    /// Rotation, radians (image axes: x right, y down).
    pub theta_rad: f32,
}

/// One tracked object.
#[derive(Debug, Clone)]
struct Template {
    label: u8,
    /// Rotation centre, in the template's (creation) frame.
    origin: [f32; 2],
    /// Template frame → current frame.
    pose: Pose2,
    /// Accumulated motion level per pixel, in the template frame.
    acc: Vec<u8>,
    /// Bounding box of `acc`'s non-zero pixels.
    acc_box: [usize; 4],
    /// Features in the template frame with their colour.
    features: Vec<([f32; 2], Rgb8)>,
    /// Pose changed in the last frame.
    moved: bool,
    /// Current-frame bounding box of the support `[x0, y0, x1, y1)`, empty when none.
    bbox: [usize; 4],
    /// Frame (count of detecting frames) it was made in.
    created_frame: u64,
    /// Its accumulated levels warped to the current frame, kept while pose and levels stay.
    warp: Warp,
    /// Flows of its last cut, to warm-start the next one (the same labels, fewer augmentations:
    /// see [`GridMaxFlow::solve_grid_warm`]).
    flows: GridFlows,
    /// Top-left corner of the last cut's box, and the pose translation then.
    cut_origin: [usize; 2],
    cut_t: [f32; 2],
}

/// A template's levels in the current frame ([`warp_to_current`]), valid until its pose or its
/// levels change.
#[derive(Debug, Clone, Default)]
struct Warp {
    levels: Vec<u8>,
    /// Where `levels` may be non-zero.
    dirty: [usize; 4],
    /// Bounding box of the non-zero levels.
    support: [usize; 4],
    valid: bool,
}

/// Report of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MotionReport {
    /// Still learning the noise model: no motion, no templates.
    pub learning: bool,
    /// Pixels with a non-zero motion level.
    pub moving_pixels: u32,
    /// Of those, the pixels no template explains.
    pub unexplained_pixels: u32,
    /// Label of the template created this frame.
    pub created: Option<u8>,
    /// Templates now.
    pub templates: usize,
}

/// The segmenter of paper 001 (module docs).
#[derive(Debug)]
pub struct MotionSegmenter {
    params: MotionParams,
    size: Option<(usize, usize)>,
    model: Option<PixelModel<Vec<u8>, Vec<u32>>>,
    /// The pixel model's output, before [`denoise`].
    raw: Vec<u8>,
    /// Horizontal 3-sums of the moving flags, plus a zero row, for [`denoise`].
    counts: Vec<u8>,
    motion: Vec<u8>,
    previous_motion: Vec<u8>,
    /// 1 where a template explains the motion.
    explained: Vec<u8>,
    /// Where `explained` may be non-zero.
    explained_box: [usize; 4],
    scratch: Vec<u8>,
    /// Horizontal pass of [`dilate_into`].
    dilated_rows: Vec<u8>,
    owner_level: Vec<u8>,
    labels: Vec<u8>,
    templates: Vec<Template>,
    rng: u64,
    /// Detecting frames so far.
    frame: u64,
    flow: GridMaxFlow,
    source: Vec<i32>,
    sink: Vec<i32>,
    cut: Vec<u8>,
    candidates: Vec<u32>,
    /// Rounded rotated feature positions plus the last translation of the template being
    /// tracked, for every rotation searched (rotation-major).
    rotated: Vec<(i32, i32)>,
    /// Per translation of the search window: features on motion, colour similarity, features
    /// inside the image.
    score_motion: Vec<u32>,
    score_colour: Vec<u32>,
    score_seen: Vec<u32>,
    /// The same sums over one chunk of at most [`U16_FEATURES`] features.
    part_motion: Vec<u16>,
    part_colour: Vec<u16>,
    part_seen: Vec<u16>,
    /// Red, green and blue planes of the pixels a template's search reaches.
    planes: Vec<u8>,
    /// Flood-fill scratch of [`Self::drop_small_blobs`].
    visited: Vec<bool>,
    component: Vec<u32>,
}

impl MotionSegmenter {
    /// A segmenter; buffers are sized on the first frame.
    ///
    /// # Errors
    /// [`MotionParams::validate`]'s.
    pub fn new(params: MotionParams) -> Result<Self, MotionError> {
        params.validate()?;
        Ok(Self {
            params,
            size: None,
            model: None,
            raw: Vec::new(),
            counts: Vec::new(),
            motion: Vec::new(),
            previous_motion: Vec::new(),
            explained: Vec::new(),
            explained_box: [0; 4],
            scratch: Vec::new(),
            dilated_rows: Vec::new(),
            owner_level: Vec::new(),
            labels: Vec::new(),
            templates: Vec::new(),
            rng: params.seed ^ 0x9e37_79b9_7f4a_7c15,
            frame: 0,
            flow: GridMaxFlow::new(),
            source: Vec::new(),
            sink: Vec::new(),
            cut: Vec::new(),
            candidates: Vec::new(),
            rotated: Vec::new(),
            score_motion: Vec::new(),
            score_colour: Vec::new(),
            score_seen: Vec::new(),
            part_motion: Vec::new(),
            part_colour: Vec::new(),
            part_seen: Vec::new(),
            planes: Vec::new(),
            visited: Vec::new(),
            component: Vec::new(),
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &MotionParams {
        &self.params
    }

    /// Labels of the last frame, row-major: 0 background, 1.. templates in order of creation
    /// (1 is the manipulator). Empty before the first frame.
    #[must_use]
    pub fn labels(&self) -> &[u8] {
        &self.labels
    }

    /// The last motion image (levels 0–255, row-major).
    #[must_use]
    pub fn motion(&self) -> &[u8] {
        &self.motion
    }

    /// Number of templates.
    #[must_use]
    pub fn template_count(&self) -> usize {
        self.templates.len()
    }

    /// Pose of template `label` (template frame → current frame).
    #[must_use]
    pub fn pose(&self, label: u8) -> Option<Pose2> {
        self.templates
            .iter()
            .find(|t| t.label == label)
            .map(|t| t.pose)
    }

    /// Processes one colour frame (module docs); [`labels`](Self::labels) then holds its
    /// segmentation.
    ///
    /// # Errors
    /// [`MotionError::SizeMismatch`] for a frame of another size than the first, and
    /// [`MotionError::BadSize`] for an empty first frame; nothing changes then.
    pub fn push(&mut self, rgb: ImageView<'_, Rgb8>) -> Result<MotionReport, MotionError> {
        let (w, h) = (rgb.width(), rgb.height());
        match self.size {
            Some(size) if size != (w, h) => {
                return Err(MotionError::SizeMismatch {
                    expected: size,
                    got: (w, h),
                })
            }
            Some(_) => {}
            None => self.init(w, h)?,
        }
        let Some(model) = self.model.as_mut() else {
            return Err(MotionError::BadSize { size: (w, h) });
        };
        core::mem::swap(&mut self.motion, &mut self.previous_motion);
        let out = crate::image::ImageViewMut::new(w, h, w, &mut self.raw)
            .map_err(|_| MotionError::BadSize { size: (w, h) })?;
        let phase = model
            .update_rgb(rgb, out)
            .map_err(MotionError::PixelModel)?;
        let mut report = MotionReport {
            templates: self.templates.len(),
            ..MotionReport::default()
        };
        let moving = match phase {
            Phase::Learning { .. } => {
                report.learning = true;
                self.labels.fill(0);
                return Ok(report);
            }
            Phase::Detecting { .. } => denoise(
                &self.raw,
                w,
                h,
                self.params.min_neighbours,
                &mut self.counts,
                &mut self.motion,
            ),
        };
        report.moving_pixels = moving;
        self.frame += 1;

        for k in 0..self.templates.len() {
            self.track(k, rgb);
        }
        self.explain(None);
        let unexplained = self
            .motion
            .iter()
            .zip(&self.explained)
            .map(|(&m, &e)| u32::from((m > 0) & (e == 0)))
            .sum();
        report.unexplained_pixels = unexplained;

        if self.templates.len() < self.params.max_templates {
            let create = if self.templates.is_empty() {
                moving > self.params.t_manip
            } else {
                unexplained > self.params.t_motion
            };
            if create {
                report.created = self.create(rgb);
            }
        }
        if self.params.alpha > 0.0 {
            for k in 0..self.templates.len() {
                if self.templates[k].moved {
                    self.accumulate(k);
                }
            }
        }
        self.segment()?;
        report.templates = self.templates.len();
        Ok(report)
    }

    fn init(&mut self, w: usize, h: usize) -> Result<(), MotionError> {
        let n = buffer_len(w, h, Channels::Rgb)
            .filter(|&n| n > 0)
            .ok_or(MotionError::BadSize { size: (w, h) })?;
        let model = PixelModel::new(
            w,
            h,
            Channels::Rgb,
            self.params.pixel,
            vec![0u8; n],
            vec![0u32; n],
        )
        .map_err(MotionError::PixelModel)?;
        let pixels = w * h;
        self.model = Some(model);
        self.size = Some((w, h));
        self.raw = vec![0; pixels];
        self.counts = vec![0; pixels + w];
        self.motion = vec![0; pixels];
        self.previous_motion = vec![0; pixels];
        self.explained = vec![0; pixels];
        self.scratch = vec![0; pixels];
        self.dilated_rows = vec![0; pixels];
        self.owner_level = vec![0; pixels];
        self.labels = vec![0; pixels];
        self.source = vec![0; pixels];
        self.sink = vec![0; pixels];
        self.cut = vec![0; pixels];
        self.candidates = Vec::with_capacity(pixels);
        let rotations = 2 * (self.params.search_deg / self.params.step_deg) as usize + 1;
        self.rotated = Vec::with_capacity(self.params.features * rotations);
        self.planes = vec![0; 3 * pixels];
        let side = (2 * self.params.search_px + 1) as usize;
        self.score_motion = Vec::with_capacity(side * side);
        self.score_colour = Vec::with_capacity(side * side);
        self.score_seen = Vec::with_capacity(side * side);
        self.part_motion = Vec::with_capacity(side * side);
        self.part_colour = Vec::with_capacity(side * side);
        self.part_seen = Vec::with_capacity(side * side);
        self.visited = vec![false; pixels];
        // Size the max-flow buffers for the largest box (the whole image) once, so that the
        // boxes of later frames, whatever their size, allocate nothing.
        let grid = Grid {
            width: w,
            height: h,
            connectivity: Connectivity::Four,
            source: &self.source,
            sink: &self.sink,
            pairwise: Pairwise::Constant(0),
        };
        self.flow.build(&grid).map_err(MotionError::MaxFlow)?;
        self.component = Vec::with_capacity(pixels);
        Ok(())
    }

    fn dims(&self) -> (usize, usize) {
        self.size.unwrap_or((0, 0))
    }

    fn next_random(&mut self) -> u64 {
        // SplitMix64: deterministic, tiny, good enough to draw features.
        self.rng = self.rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Best pose of template `k` near its last one (step 2 of the module docs).
    fn track(&mut self, k: usize, rgb: ImageView<'_, Rgb8>) {
        let (w, h) = self.dims();
        let p = self.params;
        let t = &self.templates[k];
        let steps = (p.search_deg / p.step_deg) as i32;
        let mut best = (f32::NEG_INFINITY, t.pose, true, 0u32);
        // Translations are whole pixels (the pose starts at 0 and moves by whole steps), so the
        // rounded position of a feature under rotation plus translation is its rounded rotated
        // position plus the translation: rotate and round once per rotation.
        let (tx0, ty0) = (t.pose.t[0] as i32, t.pose.t[1] as i32);
        let n = t.features.len().max(1) as f32;
        // Rotation `i` of the search order 0, +1, −1, +2, … (so that ties keep the smallest
        // change) and its angle.
        let rotation = |r: i32| {
            let i = if r % 2 == 1 { r / 2 + 1 } else { -(r / 2) };
            let theta =
                t.pose.theta_rad + (i as f32 * p.step_deg) * (core::f32::consts::PI / 180.0);
            (i, theta)
        };
        self.rotated.clear();
        for r in 0..=2 * steps {
            let (s, c) = math::sin_cosf(rotation(r).1);
            self.rotated.extend(t.features.iter().map(|&(f, _)| {
                let (x0, y0) = (f[0] - t.origin[0], f[1] - t.origin[1]);
                (
                    nearest(c * x0 - s * y0 + t.origin[0]) as i32 + tx0,
                    nearest(s * x0 + c * y0 + t.origin[1]) as i32 + ty0,
                )
            }));
        }
        // The pixels any translation of any rotation can reach, as colour planes: the colour
        // sums then read three contiguous rows instead of interleaved RGB.
        let r = p.search_px;
        let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
        for &(x, y) in &self.rotated {
            lo = [lo[0].min(x), lo[1].min(y)];
            hi = [hi[0].max(x), hi[1].max(y)];
        }
        let clamp = |v: i32, max: usize| v.clamp(0, max as i32) as usize;
        let (wx0, wy0) = (
            clamp(lo[0].saturating_sub(r), w),
            clamp(lo[1].saturating_sub(r), h),
        );
        let (wx1, wy1) = (
            clamp(hi[0].saturating_add(r + 1), w),
            clamp(hi[1].saturating_add(r + 1), h),
        );
        let (ww, wh) = (wx1.saturating_sub(wx0), wy1.saturating_sub(wy0));
        let plane = ww * wh;
        {
            let (data, stride) = (rgb.data(), rgb.stride());
            let (red, rest) = self.planes[..3 * plane].split_at_mut(plane);
            let (green, blue) = rest.split_at_mut(plane);
            for y in 0..wh {
                let src = &data[(y + wy0) * stride + wx0..(y + wy0) * stride + wx0 + ww];
                let at = y * ww..(y + 1) * ww;
                for (((q, r), g), b) in src
                    .iter()
                    .zip(&mut red[at.clone()])
                    .zip(&mut green[at.clone()])
                    .zip(&mut blue[at])
                {
                    [*r, *g, *b] = *q;
                }
            }
        }
        let (red, rest) = self.planes[..3 * plane].split_at(plane);
        let (green, blue) = rest.split_at(plane);
        let side = (2 * r + 1) as usize;
        let features = t.features.len();
        for (ri, rotated) in self.rotated.chunks_exact(features.max(1)).enumerate() {
            let (i, theta) = rotation(ri as i32);
            // Scores of every translation at once: each feature adds its row of the search
            // window (contiguous pixels, so the sums vectorise), then the translations are
            // ranked in the search order. The sums run in u16 over chunks of features small
            // enough not to overflow, then go to the u32 totals.
            for v in [
                &mut self.score_motion,
                &mut self.score_colour,
                &mut self.score_seen,
            ] {
                v.clear();
                v.resize(side * side, 0);
            }
            // When one feature stays in the image under every translation, every translation
            // sees a feature, and `seen` need not be counted.
            let mut all_seen = false;
            for (chunk, colours) in rotated
                .chunks(U16_FEATURES)
                .zip(t.features.chunks(U16_FEATURES))
            {
                for v in [
                    &mut self.part_motion,
                    &mut self.part_colour,
                    &mut self.part_seen,
                ] {
                    v.clear();
                    v.resize(side * side, 0);
                }
                for (&(fx, fy), &(_, col)) in chunk.iter().zip(colours) {
                    // Offsets that keep the feature inside the image.
                    let dx0 = (-r).max(-fx);
                    let dx1 = r.min(w as i32 - 1 - fx);
                    let dy0 = (-r).max(-fy);
                    let dy1 = r.min(h as i32 - 1 - fy);
                    if dx0 > dx1 || dy0 > dy1 {
                        continue;
                    }
                    let full = dx0 == -r && dx1 == r && dy0 == -r && dy1 == r;
                    all_seen |= full;
                    let len = (dx1 - dx0 + 1) as usize;
                    for dy in dy0..=dy1 {
                        let (yi, x0) = ((fy + dy) as usize, (fx + dx0) as usize);
                        let at = (dy + r) as usize * side + (dx0 + r) as usize;
                        let motion = &self.motion[yi * w + x0..yi * w + x0 + len];
                        let m = &mut self.part_motion[at..at + len];
                        for (acc, &v) in m.iter_mut().zip(motion) {
                            *acc += u16::from(v > 0);
                        }
                        let q = (yi - wy0) * ww + x0 - wx0;
                        let c = &mut self.part_colour[at..at + len];
                        let planes = red[q..q + len]
                            .iter()
                            .zip(&green[q..q + len])
                            .zip(&blue[q..q + len]);
                        for (acc, ((&r, &g), &b)) in c.iter_mut().zip(planes) {
                            let d = u16::from(col[0].abs_diff(r))
                                + u16::from(col[1].abs_diff(g))
                                + u16::from(col[2].abs_diff(b));
                            *acc += 3 * 255 - d;
                        }
                        if !all_seen {
                            for acc in &mut self.part_seen[at..at + len] {
                                *acc += 1;
                            }
                        }
                    }
                }
                for (total, part) in [
                    (&mut self.score_motion, &self.part_motion),
                    (&mut self.score_colour, &self.part_colour),
                    (&mut self.score_seen, &self.part_seen),
                ] {
                    for (t, &v) in total.iter_mut().zip(part.iter()) {
                        *t += u32::from(v);
                    }
                }
            }
            for dy in order(r) {
                for dx in order(r) {
                    let (ox, oy) = (tx0 + dx, ty0 + dy);
                    let j = (dy + r) as usize * side + (dx + r) as usize;
                    let (on_motion, colour, seen) = (
                        self.score_motion[j],
                        self.score_colour[j],
                        all_seen || self.score_seen[j] > 0,
                    );
                    // Features that left the image count as neither.
                    let quality = 0.5 * on_motion as f32 / n
                        + 0.5 * colour as f32 / (3.0 * 255.0 * n)
                        - if seen { 0.0 } else { 1.0 };
                    if quality > best.0 {
                        let unchanged = dx == 0 && dy == 0 && i == 0;
                        best = (
                            quality,
                            Pose2 {
                                t: [ox as f32, oy as f32],
                                theta_rad: theta,
                            },
                            unchanged,
                            on_motion,
                        );
                    }
                }
            }
        }
        let t = &mut self.templates[k];
        // A still template's pose may wander by a pixel on colour alone; it moved when it also
        // lands on motion.
        let on_motion = best.3 as f32 / t.features.len().max(1) as f32;
        t.moved = !best.2 && on_motion >= p.min_motion_share;
        if t.pose != best.1 {
            t.pose = best.1;
            t.warp.valid = false;
        }
    }

    /// Warps template `k` to the current frame unless its warp is still valid, and refreshes its
    /// box.
    fn refresh_warp(&mut self, k: usize) {
        let (w, h) = self.dims();
        let t = &mut self.templates[k];
        if t.warp.valid {
            return;
        }
        // Taken out for the call (an empty `Warp` allocates nothing).
        let mut warp = core::mem::take(&mut t.warp);
        warp_to_current(t, w, h, &mut warp.levels, &mut warp.dirty);
        warp.support = support_box_in(&warp.levels, w, warp.dirty);
        warp.valid = true;
        t.bbox = warp.support;
        t.warp = warp;
    }

    /// Marks in `explained` the pixels within `grow_px` of the supports of all templates but
    /// `except` in the current frame (and refreshes their boxes).
    fn explain(&mut self, except: Option<usize>) {
        let (w, h) = self.dims();
        let g = self.params.grow_px;
        let b = self.explained_box;
        for y in b[1]..b[3] {
            self.explained[y * w + b[0]..y * w + b[2]].fill(0);
        }
        self.explained_box = [0; 4];
        for k in 0..self.templates.len() {
            if Some(k) == except {
                continue;
            }
            self.refresh_warp(k);
            let warp = &self.templates[k].warp;
            if warp.support[0] >= warp.support[2] {
                continue;
            }
            dilate_into(
                &warp.levels,
                w,
                h,
                warp.support,
                g,
                &mut self.dilated_rows,
                &mut self.explained,
            );
            self.explained_box = union_box(self.explained_box, grow_box(warp.support, g, w, h));
        }
    }

    /// A new template from the unexplained motion (step 3).
    fn create(&mut self, rgb: ImageView<'_, Rgb8>) -> Option<u8> {
        let (w, h) = self.dims();
        let first = self.templates.is_empty();
        // The source image: all motion for the manipulator, else the unexplained motion that was
        // not moving in the previous frame.
        for i in 0..w * h {
            let m = self.motion[i];
            self.scratch[i] = if first || (self.explained[i] == 0 && self.previous_motion[i] == 0) {
                m
            } else {
                0
            };
        }
        self.drop_small_blobs();
        self.candidates.clear();
        let (mut sx, mut sy, mut count) = (0.0f64, 0.0f64, 0usize);
        for (i, &m) in self.scratch.iter().enumerate() {
            if m > 0 {
                sx += (i % w) as f64;
                sy += (i / w) as f64;
                count += 1;
            }
            if m >= FEATURE_LEVEL {
                self.candidates.push(i as u32);
            }
        }
        if count == 0 || self.candidates.is_empty() {
            return None;
        }
        if self.absorb(count) {
            return None;
        }
        let label = u8::try_from(self.templates.len() + 1).ok()?;
        let mut features = Vec::with_capacity(self.params.features);
        for _ in 0..self.params.features {
            let j = (self.next_random() % self.candidates.len() as u64) as usize;
            let i = self.candidates[j] as usize;
            let (x, y) = (i % w, i / w);
            let colour = rgb.get(x, y).unwrap_or([0; 3]);
            features.push(([x as f32, y as f32], colour));
        }
        let acc = self.scratch.clone();
        let acc_box = support_box(&acc, w, h);
        self.templates.push(Template {
            label,
            origin: [(sx / count as f64) as f32, (sy / count as f64) as f32],
            pose: Pose2::default(),
            acc,
            acc_box,
            features,
            moved: false,
            bbox: support_box(&self.scratch, w, h),
            created_frame: self.frame,
            warp: Warp {
                levels: vec![0; w * h],
                ..Warp::default()
            },
            flows: GridFlows::with_capacity(w * h, Connectivity::Four),
            cut_origin: [0; 2],
            cut_t: [0.0; 2],
        });
        Some(label)
    }

    /// Clears the connected pieces (8-neighbours) of `scratch` smaller than
    /// [`MotionParams::min_blob`]: what survived [`denoise`] by chance, which would otherwise
    /// widen the new template's box to the whole image.
    fn drop_small_blobs(&mut self) {
        let (w, h) = self.dims();
        let min = self.params.min_blob;
        if min <= 1 {
            return;
        }
        self.visited.fill(false);
        for start in 0..w * h {
            if self.scratch[start] == 0 || self.visited[start] {
                continue;
            }
            self.visited[start] = true;
            self.component.clear();
            self.component.push(start as u32);
            let mut head = 0;
            while head < self.component.len() {
                let i = self.component[head] as usize;
                head += 1;
                let (x, y) = (i % w, i / w);
                for yy in y.saturating_sub(1)..(y + 2).min(h) {
                    for xx in x.saturating_sub(1)..(x + 2).min(w) {
                        let j = yy * w + xx;
                        if self.scratch[j] > 0 && !self.visited[j] {
                            self.visited[j] = true;
                            self.component.push(j as u32);
                        }
                    }
                }
            }
            if self.component.len() < min {
                for &i in &self.component {
                    self.scratch[i as usize] = 0;
                }
            }
        }
    }

    /// An object whose motion starts gradually shows part of itself in its first frame and the
    /// rest in the next ones: new motion (in `scratch`, `count` pixels) of which at least half
    /// lies within `search_px` of the box of a template at most [`MotionParams::young_frames`]
    /// old is added to that template instead of making another.
    fn absorb(&mut self, count: usize) -> bool {
        let (w, h) = self.dims();
        let r = self.params.search_px.unsigned_abs() as usize;
        let now = self.frame;
        let young = self.params.young_frames;
        let Some(k) = self.templates.iter().position(|t| {
            now.saturating_sub(t.created_frame) <= young && t.bbox[0] < t.bbox[2] && {
                let b = grow_box(t.bbox, r, w, h);
                let inside: usize = (b[1]..b[3])
                    .map(|y| {
                        self.scratch[y * w + b[0]..y * w + b[2]]
                            .iter()
                            .filter(|&&m| m > 0)
                            .count()
                    })
                    .sum();
                2 * inside >= count
            }
        }) else {
            return false;
        };
        let t = &mut self.templates[k];
        let b = grow_box(t.bbox, r, w, h);
        let (s, c) = math::sin_cosf(-t.pose.theta_rad);
        for y in b[1]..b[3] {
            for x in b[0]..b[2] {
                let m = self.scratch[y * w + x];
                if m == 0 {
                    continue;
                }
                let Some(j) = to_template(t, (s, c), x, y, w, h) else {
                    continue;
                };
                t.acc[j] = t.acc[j].max(m);
            }
        }
        t.acc_box = support_box(&t.acc, w, h);
        t.warp.valid = false;
        true
    }

    /// Blends the template's share of the current motion into it (step 4).
    fn accumulate(&mut self, k: usize) {
        let (w, h) = self.dims();
        // The other templates' motion is not this one's.
        self.explain(Some(k));
        self.refresh_warp(k);
        let bbox = self.templates[k].warp.support;
        let g = self.params.grow_px;
        if bbox[0] >= bbox[2] {
            return;
        }
        // Area = support grown by grow_px: scratch marks it (the loop below reads only the box).
        let [x0, y0, x1, y1] = grow_box(bbox, g, w, h);
        for y in y0..y1 {
            self.scratch[y * w + x0..y * w + x1].fill(0);
        }
        dilate_into(
            &self.templates[k].warp.levels,
            w,
            h,
            bbox,
            g,
            &mut self.dilated_rows,
            &mut self.scratch,
        );
        let alpha = self.params.alpha;
        let t = &mut self.templates[k];
        let (s, c) = math::sin_cosf(-t.pose.theta_rad);
        let mut written = [0; 4];
        for y in y0..y1 {
            for x in x0..x1 {
                let i = y * w + x;
                if self.scratch[i] == 0 || self.explained[i] != 0 {
                    continue;
                }
                let Some((xr, yr)) = to_template_xy(t, (s, c), x, y, w, h) else {
                    continue;
                };
                let j = yr * w + xr;
                let old = f32::from(t.acc[j]);
                let new = f32::from(self.motion[i]);
                // Rounded down, so that evidence no longer seen decays to nothing and the
                // template's support does not creep.
                t.acc[j] = ((1.0 - alpha) * old + alpha * new) as u8;
                if t.acc[j] > 0 {
                    written = union_box(written, [xr, yr, xr + 1, yr + 1]);
                }
            }
        }
        // Zero outside the old support and the pixels made non-zero.
        t.acc_box = support_box_in(&t.acc, w, union_box(t.acc_box, written));
        t.warp.valid = false;
    }

    /// Max-flow segmentation of every template (step 5).
    fn segment(&mut self) -> Result<(), MotionError> {
        let (w, h) = self.dims();
        self.labels.fill(0);
        self.owner_level.fill(0);
        let p = self.params;
        let margin = p.grow_px + 2;
        for k in 0..self.templates.len() {
            self.refresh_warp(k);
            let bbox = self.templates[k].warp.support;
            if bbox[0] >= bbox[2] {
                continue;
            }
            let levels = &self.templates[k].warp.levels;
            let outer = grow_box(bbox, margin, w, h);
            let Some(b) = cut_box(levels, w, h, outer, &p) else {
                continue;
            };
            let [x0, y0, x1, y1] = b;
            let (bw, bh) = (x1 - x0, y1 - y0);
            let n = bw * bh;
            cut_unaries(levels, w, h, b, &p, &mut self.source, &mut self.sink);
            let grid = Grid {
                width: bw,
                height: bh,
                connectivity: Connectivity::Four,
                source: &self.source[..n],
                sink: &self.sink[..n],
                pairwise: Pairwise::Constant(p.w),
            };
            // The last cut's pixel under this one's: the box moved with the template.
            let t = &mut self.templates[k];
            let offset = [0, 1].map(|a| {
                let moved = (t.pose.t[a] - t.cut_t[a]) as isize;
                [x0, y0][a] as isize - moved - t.cut_origin[a] as isize
            });
            self.flow
                .solve_grid_warm(&grid, &mut self.cut[..n], &mut t.flows, offset)
                .map_err(MotionError::MaxFlow)?;
            t.cut_origin = [x0, y0];
            t.cut_t = t.pose.t;
            let label = t.label;
            for y in 0..bh {
                for x in 0..bw {
                    // Label 0 = source side = foreground.
                    if self.cut[y * bw + x] != 0 {
                        continue;
                    }
                    let i = (y + y0) * w + x + x0;
                    let level = t.warp.levels[i].max(1);
                    if self.labels[i] == 0 || level > self.owner_level[i] {
                        self.labels[i] = label;
                        self.owner_level[i] = level;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The box a template's cut needs within `outer`, its support's box plus the margin, or `None`
/// when its mask is empty; `levels` are its levels in the current frame.
///
/// Outside the box of the pixels tied to the foreground (level above `T_seg`) the mask is empty:
/// clipping any mask to that box keeps or cuts its edges (4-connected, a rectangle) and drops
/// pixels that each cost `w_b > 0`. One exception: a mask reaching the image border beyond the
/// box pays no edge there but one of `w` at the box; the dropped pixels pay for it only when more
/// than `w / w_b` of each row (column) lie between box and border, else that side stays at the
/// border. So the cut in the box has the same minimisers as in `outer`, and the same mask
/// (Boykov–Kolmogorov's is the largest minimiser). With `w_b = 0` it is `outer`.
fn cut_box(
    levels: &[u8],
    w: usize,
    h: usize,
    outer: [usize; 4],
    p: &MotionParams,
) -> Option<[usize; 4]> {
    if p.w_b <= 0 {
        return Some(outer);
    }
    let mut seeds = [usize::MAX, usize::MAX, 0, 0];
    for y in outer[1]..outer[3] {
        let row = &levels[y * w + outer[0]..y * w + outer[2]];
        let Some(first) = row.iter().position(|&v| v > p.t_seg) else {
            continue;
        };
        let last = row.iter().rposition(|&v| v > p.t_seg).unwrap_or(first);
        seeds[0] = seeds[0].min(outer[0] + first);
        seeds[2] = seeds[2].max(outer[0] + last + 1);
        seeds[1] = seeds[1].min(y);
        seeds[3] = y + 1;
    }
    if seeds[0] == usize::MAX {
        return None;
    }
    // The pixels between the box and the image border pay for the edge a clipped mask adds.
    let pays = |between: usize| between as i64 * i64::from(p.w_b) > i64::from(p.w);
    let [x0, y0, x1, y1] = seeds;
    let at_border =
        |outer_side: usize, border: usize, between: usize| outer_side == border && !pays(between);
    Some([
        if at_border(outer[0], 0, x0) { 0 } else { x0 },
        if at_border(outer[1], 0, y0) { 0 } else { y0 },
        if at_border(outer[2], w, w - x1) {
            w
        } else {
            x1
        },
        if at_border(outer[3], h, h - y1) {
            h
        } else {
            y1
        },
    ])
}

/// Terminal capacities of the cut of `levels` in box `b` (row-major in the box): above `T_seg`
/// from the source with `w_f`, else to the sink with `w_b`.
fn cut_unaries(
    levels: &[u8],
    w: usize,
    h: usize,
    b: [usize; 4],
    p: &MotionParams,
    source: &mut [i32],
    sink: &mut [i32],
) {
    let [x0, y0, x1, y1] = b;
    let (bw, bh) = (x1 - x0, y1 - y0);
    for y in 0..bh {
        for x in 0..bw {
            let level = levels[(y + y0) * w + x + x0];
            let j = y * bw + x;
            // Pixels outside the box are background: a pixel on the box's edge pays `w` for
            // each of its 4-neighbours there when it is foreground.
            let outside = usize::from(x == 0 && x0 > 0)
                + usize::from(x + 1 == bw && x1 < w)
                + usize::from(y == 0 && y0 > 0)
                + usize::from(y + 1 == bh && y1 < h);
            let edge = p.w * outside as i32;
            if level > p.t_seg {
                source[j] = p.w_f;
                sink[j] = edge;
            } else {
                source[j] = 0;
                sink[j] = p.w_b + edge;
            }
        }
    }
}

/// Copies the moving pixels of `raw` with at least `min_neighbours` moving 8-neighbours into
/// `out` (the others become 0); returns how many there are. `counts` is scratch of `w · (h + 1)`
/// entries whose last row stays zero.
fn denoise(
    raw: &[u8],
    w: usize,
    h: usize,
    min_neighbours: u8,
    counts: &mut [u8],
    out: &mut [u8],
) -> u32 {
    if min_neighbours == 0 {
        out.copy_from_slice(raw);
        return raw.iter().filter(|&&v| v > 0).count() as u32;
    }
    // Horizontal 3-sums of the moving flags, then vertical ones; branch-free, so that both
    // vectorise.
    let moving = |v: u8| u8::from(v > 0);
    for (row, sums) in raw.chunks_exact(w).zip(counts[..w * h].chunks_exact_mut(w)) {
        if w == 1 {
            sums[0] = moving(row[0]);
            continue;
        }
        sums[0] = moving(row[0]) + moving(row[1]);
        sums[w - 1] = moving(row[w - 2]) + moving(row[w - 1]);
        let triples = row[..w - 2].iter().zip(&row[1..w - 1]).zip(&row[2..]);
        for (sum, ((&a, &b), &c)) in sums[1..w - 1].iter_mut().zip(triples) {
            *sum = moving(a) + moving(b) + moving(c);
        }
    }
    let counts = &counts[..];
    let mut kept = 0;
    for y in 0..h {
        // Row `h` of `counts` is zero: the rows beyond the image.
        let row = |r: usize| &counts[r * w..(r + 1) * w];
        let (up, mid, down) = (
            row(if y > 0 { y - 1 } else { h }),
            row(y),
            row(if y + 1 < h { y + 1 } else { h }),
        );
        let sums = up.iter().zip(mid).zip(down);
        let mut kept_row = 0u32;
        for ((o, &v), ((&a, &b), &c)) in out[y * w..(y + 1) * w]
            .iter_mut()
            .zip(&raw[y * w..(y + 1) * w])
            .zip(sums)
        {
            // The 3×3 count includes the pixel itself.
            let keep = (v > 0) & (a + b + c > min_neighbours);
            *o = if keep { v } else { 0 };
            kept_row += u32::from(keep);
        }
        kept += kept_row;
    }
    kept
}

/// Search offsets `0, 1, −1, 2, −2, …` up to `±r`.
fn order(r: i32) -> impl Iterator<Item = i32> {
    (0..=2 * r).map(|k| if k % 2 == 1 { k / 2 + 1 } else { -(k / 2) })
}

/// The template's accumulated levels warped into the current frame (nearest neighbour).
/// `out` must be zero outside `dirty`, the box the previous warp wrote; on return it holds the
/// warp, zero outside the new `dirty`.
fn warp_to_current(t: &Template, w: usize, h: usize, out: &mut [u8], dirty: &mut [usize; 4]) {
    for y in dirty[1]..dirty[3] {
        out[y * w + dirty[0]..y * w + dirty[2]].fill(0);
    }
    *dirty = [0; 4];
    let (s, c) = math::sin_cosf(-t.pose.theta_rad);
    // Only the current-frame box of the template-frame support (rotated) needs visiting.
    let src = t.acc_box;
    if src[0] >= src[2] {
        return;
    }
    let (st, ct) = math::sin_cosf(t.pose.theta_rad);
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for (x, y) in [
        (src[0], src[1]),
        (src[2], src[1]),
        (src[0], src[3]),
        (src[2], src[3]),
    ] {
        let (u, v) = (x as f32 - t.origin[0], y as f32 - t.origin[1]);
        let p = [
            ct * u - st * v + t.origin[0] + t.pose.t[0],
            st * u + ct * v + t.origin[1] + t.pose.t[1],
        ];
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let clamp = |v: f32, max: usize| -> usize { v.max(0.0).min(max as f32) as usize };
    let (x0, y0) = (clamp(lo[0] - 1.0, w), clamp(lo[1] - 1.0, h));
    let (x1, y1) = (clamp(hi[0] + 2.0, w), clamp(hi[1] + 2.0, h));
    if x0 < x1 && y0 < y1 {
        *dirty = [x0, y0, x1, y1];
    }
    for y in y0..y1 {
        for x in x0..x1 {
            if let Some(j) = to_template(t, (s, c), x, y, w, h) {
                out[y * w + x] = t.acc[j];
            }
        }
    }
}

/// Index in the template frame of current-frame pixel `(x, y)`, if inside the image; `sc` is
/// `sin_cos(−θ)` of the template's pose.
#[inline]
fn to_template(
    t: &Template,
    sc: (f32, f32),
    x: usize,
    y: usize,
    w: usize,
    h: usize,
) -> Option<usize> {
    to_template_xy(t, sc, x, y, w, h).map(|(xr, yr)| yr * w + xr)
}

/// [`to_template`]'s pixel as `(x, y)`.
#[inline]
fn to_template_xy(
    t: &Template,
    sc: (f32, f32),
    x: usize,
    y: usize,
    w: usize,
    h: usize,
) -> Option<(usize, usize)> {
    let (s, c) = sc;
    let (u, v) = (
        x as f32 - t.pose.t[0] - t.origin[0],
        y as f32 - t.pose.t[1] - t.origin[1],
    );
    let xr = usize::try_from(nearest_i32(c * u - s * v + t.origin[0])).ok()?;
    let yr = usize::try_from(nearest_i32(s * u + c * v + t.origin[1])).ok()?;
    (xr < w && yr < h).then_some((xr, yr))
}

/// [`nearest`] as an integer (saturating), without the float round trip.
#[inline]
fn nearest_i32(x: f32) -> i32 {
    let t = x + 0.5;
    let i = t as i32;
    i.saturating_sub(i32::from(i as f32 > t))
}

/// `x` rounded to the nearest integer (halves up), as `f32`; without a libm call, so the inner
/// loops stay inlined. Exact for `|x| < 2²³`; callers bound-check the result.
#[inline]
fn nearest(x: f32) -> f32 {
    let t = x + 0.5;
    // Truncation, corrected to floor for negative values.
    let i = t as i32;
    let f = i as f32;
    if f > t {
        f - 1.0
    } else {
        f
    }
}

/// `b` grown by `r` on every side, within the image.
fn grow_box(b: [usize; 4], r: usize, w: usize, h: usize) -> [usize; 4] {
    [
        b[0].saturating_sub(r),
        b[1].saturating_sub(r),
        (b[2] + r).min(w),
        (b[3] + r).min(h),
    ]
}

/// Bounding box `[x0, y0, x1, y1)` of the non-zero pixels; `[0, 0, 0, 0]` when none.
fn support_box(img: &[u8], w: usize, h: usize) -> [usize; 4] {
    support_box_in(img, w, [0, 0, w, h])
}

/// [`support_box`] of the part of `img` inside `region` (nothing is non-zero outside it).
fn support_box_in(img: &[u8], w: usize, region: [usize; 4]) -> [usize; 4] {
    let mut b = [usize::MAX, usize::MAX, 0, 0];
    for y in region[1]..region[3] {
        let row = &img[y * w + region[0]..y * w + region[2]];
        let Some(first) = first_non_zero(row) else {
            continue;
        };
        let last = last_non_zero(row).unwrap_or(first);
        b[0] = b[0].min(first + region[0]);
        b[2] = b[2].max(last + 1 + region[0]);
        b[1] = b[1].min(y);
        b[3] = y + 1;
    }
    if b[0] == usize::MAX {
        [0; 4]
    } else {
        b
    }
}

/// Bytes tested at once by [`first_non_zero`] and [`last_non_zero`].
const SCAN_CHUNK: usize = 16;

/// Index of the first non-zero byte; whole chunks are tested with one OR each.
fn first_non_zero(row: &[u8]) -> Option<usize> {
    let chunks = row.chunks_exact(SCAN_CHUNK);
    let tail = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        if chunk.iter().fold(0, |a, &v| a | v) != 0 {
            return chunk
                .iter()
                .position(|&v| v != 0)
                .map(|i| c * SCAN_CHUNK + i);
        }
    }
    let start = row.len() - tail.len();
    tail.iter().position(|&v| v != 0).map(|i| start + i)
}

/// Index of the last non-zero byte (as [`first_non_zero`]).
fn last_non_zero(row: &[u8]) -> Option<usize> {
    let chunks = row.rchunks_exact(SCAN_CHUNK);
    let head = chunks.remainder();
    for (c, chunk) in chunks.enumerate() {
        if chunk.iter().fold(0, |a, &v| a | v) != 0 {
            let end = row.len() - c * SCAN_CHUNK;
            return chunk
                .iter()
                .rposition(|&v| v != 0)
                .map(|i| end - SCAN_CHUNK + i);
        }
    }
    head.iter().rposition(|&v| v != 0)
}

/// Sets to 1 every pixel of `out` within Chebyshev distance `g` of a non-zero pixel of `img`,
/// which is zero outside `bbox` (within the image). Separable: rows first (into `rows`, scratch
/// of the image's size), then columns, each an OR of shifted slices.
fn dilate_into(
    img: &[u8],
    w: usize,
    h: usize,
    bbox: [usize; 4],
    g: usize,
    rows: &mut [u8],
    out: &mut [u8],
) {
    let [bx0, by0, bx1, by1] = bbox;
    if bx0 >= bx1 || by0 >= by1 {
        return;
    }
    let [ox0, oy0, ox1, oy1] = grow_box(bbox, g, w, h);
    for y in by0..by1 {
        let src = &img[y * w..(y + 1) * w];
        let dst = &mut rows[y * w..(y + 1) * w];
        dst[ox0..ox1].fill(0);
        // dst[x] |= src[x + d − g] != 0 over the x where x + d − g falls in the box.
        for d in 0..=2 * g {
            let lo = (bx0 + g).saturating_sub(d).max(ox0);
            let hi = (bx1 + g).saturating_sub(d).min(ox1);
            if lo >= hi {
                continue;
            }
            let from = lo + d - g;
            for (o, &v) in dst[lo..hi].iter_mut().zip(&src[from..from + hi - lo]) {
                *o |= u8::from(v != 0);
            }
        }
    }
    for yy in oy0..oy1 {
        let dst = &mut out[yy * w + ox0..yy * w + ox1];
        for y in yy.saturating_sub(g).max(by0)..(yy + g + 1).min(by1) {
            for (o, &v) in dst.iter_mut().zip(&rows[y * w + ox0..y * w + ox1]) {
                *o |= v;
            }
        }
    }
}

/// Smallest box holding `a` and `b` (empty boxes hold nothing).
fn union_box(a: [usize; 4], b: [usize; 4]) -> [usize; 4] {
    if a[0] >= a[2] || a[1] >= a[3] {
        return b;
    }
    if b[0] >= b[2] || b[1] >= b[3] {
        return a;
    }
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    const W: usize = 96;
    const H: usize = 72;
    /// Side of the sliding square, pixels.
    const SIDE: usize = 20;

    /// Hash noise in 0..=255.
    fn hash(x: usize, y: usize, seed: usize) -> u8 {
        let mut v = (x as u64).wrapping_mul(0x9e37_79b9) ^ (y as u64).wrapping_mul(0x85eb_ca6b);
        v ^= seed as u64;
        v = v.wrapping_mul(0xc2b2_ae35);
        (v >> 24) as u8
    }

    /// A textured square at `(x0, y0)` on a dimmer textured background, with ±1 level of noise
    /// that changes every frame.
    fn frame(x0: usize, y0: usize, k: usize) -> Image<Rgb8> {
        let mut img = Image::new(W, H, [0u8; 3]).unwrap();
        for y in 0..H {
            for x in 0..W {
                let inside = (x0..x0 + SIDE).contains(&x) && (y0..y0 + SIDE).contains(&y);
                let base = if inside {
                    // Coarse 4-px checks that move with the square.
                    let c = ((x - x0) / 4 + (y - y0) / 4) % 2;
                    if c == 0 {
                        60
                    } else {
                        200
                    }
                } else {
                    90 + hash(x / 6, y / 6, 1) / 8
                };
                let n = hash(x, y, k) % 3;
                let v = base.saturating_add(n);
                img.data_mut()[y * W + x] = [v, v / 2 + 40, 255 - v];
            }
        }
        img
    }

    fn square_at(k: usize) -> (usize, usize) {
        // Still while the noise is learned, then 2 px a frame to the right.
        (10 + 2 * k.saturating_sub(12), 26)
    }

    #[test]
    fn a_sliding_square_becomes_the_first_template_with_its_mask() {
        let params = MotionParams {
            t_manip: 100,
            t_motion: 40,
            ..MotionParams::for_image(W, H)
        };
        let mut seg = MotionSegmenter::new(params).unwrap();
        let mut created = None;
        for k in 0..40 {
            let (x0, y0) = square_at(k);
            let report = seg.push(frame(x0, y0, k).view()).unwrap();
            assert_eq!(report.learning, k < 10, "frame {k}");
            created = created.or(report.created);
        }
        assert_eq!(created, Some(1));
        assert_eq!(seg.template_count(), 1, "one object, one template");
        let (x0, y0) = square_at(39);
        let (mut both, mut union) = (0, 0);
        for (i, &l) in seg.labels().iter().enumerate() {
            let (x, y) = (i % W, i / W);
            let truth = (x0..x0 + SIDE).contains(&x) && (y0..y0 + SIDE).contains(&y);
            both += usize::from(truth && l == 1);
            union += usize::from(truth || l == 1);
        }
        let iou = both as f64 / union as f64;
        let pose = seg.pose(1).unwrap();
        extern crate std;
        std::println!(
            "IoU {iou:.3}, recall {:.3}, pose {pose:?}",
            both as f64 / (SIDE * SIDE) as f64
        );
        assert!(iou >= 0.85, "IoU {iou:.3}");
        // The pose followed the square: 2 px a frame since the template was made.
        assert!(pose.t[0] > 10.0 && pose.t[1].abs() <= 1.0, "{pose:?}");
    }

    #[test]
    fn denoise_keeps_the_pixels_with_enough_moving_neighbours() {
        for (w, h) in [(1, 1), (1, 5), (6, 1), (2, 2), (9, 7)] {
            let raw: Vec<u8> = (0..w * h)
                .map(|i| {
                    if hash(i, w, h).is_multiple_of(3) {
                        0
                    } else {
                        hash(i, 7, 1)
                    }
                })
                .collect();
            for min in 0..=8 {
                let (mut counts, mut out) = (vec![0; w * (h + 1)], vec![0; w * h]);
                let kept = denoise(&raw, w, h, min, &mut counts, &mut out);
                let mut expected = 0;
                for i in 0..w * h {
                    let (x, y) = ((i % w) as isize, (i / w) as isize);
                    let around = (-1..=1)
                        .flat_map(|dy| (-1..=1).map(move |dx| (x + dx, y + dy)))
                        .filter(|&(xx, yy)| (xx, yy) != (x, y))
                        .filter(|&(xx, yy)| {
                            (0..w as isize).contains(&xx)
                                && (0..h as isize).contains(&yy)
                                && raw[yy as usize * w + xx as usize] > 0
                        })
                        .count();
                    let keep = raw[i] > 0 && around >= usize::from(min);
                    assert_eq!(out[i], if keep { raw[i] } else { 0 }, "{w}x{h} {min} {i}");
                    expected += u32::from(keep);
                }
                assert_eq!(kept, expected, "{w}x{h} min {min}");
            }
        }
    }

    #[test]
    fn dilation_marks_the_chebyshev_ball_of_the_support() {
        for (w, h) in [(1, 1), (7, 1), (1, 6), (12, 9)] {
            let img: Vec<u8> = (0..w * h)
                .map(|i| u8::from(hash(i, w, 3).is_multiple_of(7)))
                .collect();
            let bbox = support_box(&img, w, h);
            for g in 0..4 {
                let (mut rows, mut out) = (vec![0; w * h], vec![0; w * h]);
                dilate_into(&img, w, h, bbox, g, &mut rows, &mut out);
                for (i, &marked) in out.iter().enumerate() {
                    let (x, y) = (i % w, i / w);
                    let near = (0..w * h).any(|j| {
                        img[j] != 0 && (j % w).abs_diff(x) <= g && (j / w).abs_diff(y) <= g
                    });
                    assert_eq!(marked, u8::from(near), "{w}x{h} g {g} ({x}, {y})");
                }
            }
        }
    }

    /// The pose search written plainly (every rotation, translation and feature, `u32` sums,
    /// interleaved RGB): the pose `track` must choose, whether it is the last one, and its
    /// features on motion.
    fn reference_track(
        seg: &MotionSegmenter,
        k: usize,
        rgb: ImageView<'_, Rgb8>,
    ) -> (Pose2, bool, u32) {
        let (w, h) = seg.dims();
        let p = seg.params;
        let t = &seg.templates[k];
        let steps = (p.search_deg / p.step_deg) as i32;
        let r = p.search_px;
        let n = t.features.len().max(1) as f32;
        let mut best = (f32::NEG_INFINITY, t.pose, true, 0);
        for ri in 0..=2 * steps {
            let i = if ri % 2 == 1 { ri / 2 + 1 } else { -(ri / 2) };
            let theta =
                t.pose.theta_rad + (i as f32 * p.step_deg) * (core::f32::consts::PI / 180.0);
            let (s, c) = math::sin_cosf(theta);
            for dy in order(r) {
                for dx in order(r) {
                    let (ox, oy) = (t.pose.t[0] as i32 + dx, t.pose.t[1] as i32 + dy);
                    let (mut on_motion, mut colour, mut seen) = (0u32, 0u32, 0u32);
                    for &(f, col) in &t.features {
                        let (u, v) = (f[0] - t.origin[0], f[1] - t.origin[1]);
                        let x = nearest(c * u - s * v + t.origin[0]) as i32 + ox;
                        let y = nearest(s * u + c * v + t.origin[1]) as i32 + oy;
                        if x < 0 || y < 0 || x >= w as i32 || y >= h as i32 {
                            continue;
                        }
                        let (x, y) = (x as usize, y as usize);
                        seen += 1;
                        on_motion += u32::from(seg.motion[y * w + x] > 0);
                        let q = rgb.get(x, y).unwrap();
                        let d: u32 = (0..3).map(|a| u32::from(col[a].abs_diff(q[a]))).sum();
                        colour += 3 * 255 - d;
                    }
                    let quality = 0.5 * on_motion as f32 / n
                        + 0.5 * colour as f32 / (3.0 * 255.0 * n)
                        - if seen == 0 { 1.0 } else { 0.0 };
                    if quality > best.0 {
                        let pose = Pose2 {
                            t: [ox as f32, oy as f32],
                            theta_rad: theta,
                        };
                        best = (quality, pose, dx == 0 && dy == 0 && i == 0, on_motion);
                    }
                }
            }
        }
        (best.1, best.2, best.3)
    }

    #[test]
    fn tracking_matches_the_plain_search() {
        // 200 features: three u16 chunks; poses that put features outside the image, so that
        // `seen` is counted, or all of them, so that nothing is seen.
        for features in [50, 200] {
            let params = MotionParams {
                t_manip: 100,
                t_motion: 40,
                features,
                search_px: 5,
                ..MotionParams::for_image(W, H)
            };
            let mut seg = MotionSegmenter::new(params).unwrap();
            let mut checked = 0;
            for k in 0..30 {
                let (x0, y0) = square_at(k);
                let f = frame(x0, y0, k);
                seg.push(f.view()).unwrap();
                if seg.template_count() == 0 {
                    continue;
                }
                let kept = seg.templates[0].pose;
                let shifts = [
                    [0.0, 0.0],
                    [-40.0, 3.0],
                    [30.0, -30.0],
                    [0.0, 60.0],
                    [-500.0, 0.0],
                ];
                // The square's top edge (y 26) near the bottom of the image (72): some
                // translations see features, others none.
                let edges = (40..52).map(|d| [0.0, d as f32]);
                for shift in shifts.into_iter().chain(edges) {
                    seg.templates[0].pose.t = [kept.t[0] + shift[0], kept.t[1] + shift[1]];
                    let expected = reference_track(&seg, 0, f.view());
                    seg.track(0, f.view());
                    let t = &seg.templates[0];
                    assert_eq!(
                        t.pose, expected.0,
                        "{features} features, frame {k}, {shift:?}"
                    );
                    let share = expected.2 as f32 / features as f32;
                    let moved = !expected.1 && share >= params.min_motion_share;
                    assert_eq!(t.moved, moved, "{features} features, frame {k}, {shift:?}");
                    checked += 1;
                }
                seg.templates[0].pose = kept;
                seg.templates[0].warp.valid = false;
            }
            assert!(checked >= 50, "{checked}");
            // Ties at quality 0, where only the penalty of seeing no feature decides: white
            // features on a black, still image score 0 wherever one is seen. At the last pose
            // (the first candidate) they all lie just below the image.
            let black = Image::new(W, H, [0u8; 3]).unwrap();
            seg.motion.fill(0);
            let t = &mut seg.templates[0];
            for f in &mut t.features {
                f.1 = [255; 3];
            }
            let top = t
                .features
                .iter()
                .map(|f| f.0[1])
                .fold(f32::INFINITY, f32::min);
            t.pose = Pose2 {
                t: [0.0, H as f32 - top],
                theta_rad: 0.0,
            };
            let expected = reference_track(&seg, 0, black.view());
            seg.track(0, black.view());
            assert_eq!(seg.templates[0].pose, expected.0, "{features} features");
            assert!(
                seg.templates[0].pose.t[1] < H as f32 - top,
                "a pose that sees"
            );
        }
    }

    #[test]
    fn chunked_scans_find_the_first_and_last_non_zero_bytes() {
        for len in [0, 1, 15, 16, 17, 40, 64, 70] {
            for seed in 0..40 {
                let row: Vec<u8> = (0..len)
                    .map(|i| u8::from(hash(i, seed, len).is_multiple_of(23)) * 3)
                    .collect();
                assert_eq!(first_non_zero(&row), row.iter().position(|&v| v != 0));
                assert_eq!(last_non_zero(&row), row.iter().rposition(|&v| v != 0));
            }
        }
        assert_eq!(nearest_i32(-0.5), 0);
        assert_eq!(nearest_i32(-0.51), -1);
        assert_eq!(nearest_i32(2.5), 3);
        assert_eq!(nearest_i32(-3e10), i32::MIN);
    }

    /// The mask of the cut of `levels` in box `b`, as image pixels.
    fn mask_in(levels: &[u8], w: usize, h: usize, b: [usize; 4], p: &MotionParams) -> Vec<bool> {
        let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
        let (mut source, mut sink) = (vec![0; bw * bh], vec![0; bw * bh]);
        cut_unaries(levels, w, h, b, p, &mut source, &mut sink);
        let grid = Grid {
            width: bw,
            height: bh,
            connectivity: Connectivity::Four,
            source: &source,
            sink: &sink,
            pairwise: Pairwise::Constant(p.w),
        };
        let mut cut = vec![0; bw * bh];
        GridMaxFlow::new().solve_grid(&grid, &mut cut).unwrap();
        let mut mask = vec![false; w * h];
        for (j, &l) in cut.iter().enumerate() {
            mask[(b[1] + j / bw) * w + b[0] + j % bw] = l == 0;
        }
        mask
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]

        /// The cut in `cut_box` gives the mask of the cut in the whole outer box, whether the
        /// outer box reaches the image border or not, for weights either side of `w / w_b`.
        #[test]
        fn the_tight_cut_box_gives_the_same_mask(
            seeds in proptest::collection::vec(proptest::bool::weighted(0.3), 10 * 8),
            outer in (0usize..4, 0usize..3, 6usize..11, 5usize..9),
            weights in [1i32..12, 0i32..25, 0i32..4],
        ) {
            let (w, h) = (10, 8);
            let outer = [outer.0, outer.1, outer.2, outer.3];
            let levels: Vec<u8> = seeds.iter().map(|&s| if s { 200 } else { 10 }).collect();
            let p = MotionParams {
                w: weights[0],
                w_f: weights[1],
                w_b: weights[2],
                t_seg: 24,
                ..MotionParams::default()
            };
            let expected = mask_in(&levels, w, h, outer, &p);
            match cut_box(&levels, w, h, outer, &p) {
                Some(b) => {
                    proptest::prop_assert!(
                        outer[0] <= b[0] && outer[1] <= b[1] && b[2] <= outer[2] && b[3] <= outer[3]
                    );
                    proptest::prop_assert_eq!(mask_in(&levels, w, h, b, &p), expected);
                }
                None => proptest::prop_assert!(expected.iter().all(|&m| !m)),
            }
        }
    }

    #[test]
    fn bad_input_is_refused() {
        for (params, field) in [
            (
                MotionParams {
                    features: 0,
                    ..MotionParams::default()
                },
                "features",
            ),
            (
                MotionParams {
                    alpha: f32::NAN,
                    ..MotionParams::default()
                },
                "alpha",
            ),
            (
                MotionParams {
                    max_templates: 0,
                    ..MotionParams::default()
                },
                "max_templates",
            ),
            (
                MotionParams {
                    min_neighbours: 9,
                    ..MotionParams::default()
                },
                "min_neighbours",
            ),
        ] {
            assert_eq!(
                MotionSegmenter::new(params).err(),
                Some(MotionError::InvalidParams { field })
            );
        }
        let mut seg = MotionSegmenter::new(MotionParams::default()).unwrap();
        seg.push(frame(0, 0, 0).view()).unwrap();
        let small = Image::new(8, 8, [0u8; 3]).unwrap();
        assert_eq!(
            seg.push(small.view()),
            Err(MotionError::SizeMismatch {
                expected: (W, H),
                got: (8, 8)
            })
        );
        assert_eq!(seg.labels().len(), W * H);
        let empty = Image::new(0, 0, [0u8; 3]);
        if let Ok(empty) = empty {
            let mut fresh = MotionSegmenter::new(MotionParams::default()).unwrap();
            assert!(matches!(
                fresh.push(empty.view()),
                Err(MotionError::BadSize { .. })
            ));
        }
    }
}
