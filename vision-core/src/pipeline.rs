//! The whole online pipeline of paper 004 for one RGB-D stream: level 1 (Shi–Tomasi corners
//! kept alive by pyramidal KLT, seeded with the positions the estimator predicts, made 3-D with
//! the depth image) feeding levels 2–3 ([`crate::online`]).
//!
//! Frontends give it a gray image and a depth image per frame; everything else is here, so the
//! CLI, a robot's firmware and the benches run the same code.

use alloc::vec::Vec;
use core::fmt;

use crate::camera::Pinhole;
use crate::corners::CornerParams;
use crate::depth_features::{clear_near_mask, edge_free_mask, feature_from_depth, DepthParams};
use crate::features::{DriftParams, FeatureError, FeatureSet};
use crate::image::{ImageError, ImageView};
use crate::klt::{affine_guess_from_motion, KltError, KltParams, KltTracker, Linear2, RigidMotion};
use crate::online::{FrameReport, OnlineError, OnlineEstimator, OnlineParams, PointObservation};

/// Parameters of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineParams {
    /// Features kept alive (paper: 150).
    pub features: usize,
    /// KLT.
    pub klt: KltParams,
    /// Corner detection for new features.
    pub corners: CornerParams,
    /// New features are spread over this grid `(columns, rows)` ([`FeatureSet::set_grid`];
    /// default 16×12, `(0, 0)` = strongest first anywhere, as OpenCV).
    pub grid: (usize, usize),
    /// Depth sampling and rejection.
    pub depth: DepthParams,
    /// Features stay at least this far from depth edges and holes (px, default 6;
    /// [`edge_free_mask`]): new ones are not placed closer, tracked ones that come closer are
    /// dropped.
    pub edge_margin_px: usize,
    /// Features stay at least this far from the arm when its mask is given
    /// ([`Pipeline::process_with_arm`]; px, default 8): new ones are not placed closer,
    /// tracked ones that come closer are dropped.
    pub arm_margin_px: usize,
    /// The appearance-drift test ([`FeatureSet::check_drift`]); `None` turns it off.
    pub drift: Option<DriftParams>,
    /// Features on moving parts whose window is predicted to deform (by more than 1 % per
    /// entry of its linear part) are tracked with affine windows warped by the part's motion
    /// and the surface's plane (default false). Measured on the built-in scenes: the turning
    /// globe's value RMS falls from 7.5° to 2.2° and arm2's links' from 0.71° and 0.43° to
    /// 0.58° and 0.37° (translation windows slide on turning surfaces), the other scenes stay
    /// within their tolerances, but the pipeline takes 1.5–2.3 times as long (an affine step
    /// costs several translation steps per feature), so it is off until that step is faster.
    pub affine_moving: bool,
    /// Levels 2–3.
    pub online: OnlineParams,
}

impl Default for PipelineParams {
    fn default() -> Self {
        Self {
            features: 150,
            klt: KltParams::default(),
            corners: CornerParams::default(),
            grid: (16, 12),
            depth: DepthParams::default(),
            edge_margin_px: 6,
            arm_margin_px: 8,
            drift: Some(DriftParams::default()),
            affine_moving: false,
            online: OnlineParams::default(),
        }
    }
}

/// Why a frame could not be processed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum PipelineError {
    /// The gray and depth images differ in size.
    SizeMismatch {
        /// Gray image size.
        gray: (usize, usize),
        /// Depth image size.
        depth: (usize, usize),
    },
    /// The arm mask differs in size from the images.
    ArmMaskSize {
        /// Image size.
        image: (usize, usize),
        /// Arm mask size.
        mask: (usize, usize),
    },
    /// Tracking failed (e.g. invalid parameters).
    Klt(KltError),
    /// Feature upkeep failed.
    Features(FeatureError),
    /// A scratch image could not be formed.
    Image(ImageError),
    /// The estimator refused the frame (a timestamp out of order); nothing changed.
    Online(OnlineError),
}

impl fmt::Display for PipelineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SizeMismatch { gray, depth } => write!(
                f,
                "gray image is {}x{} but depth is {}x{}",
                gray.0, gray.1, depth.0, depth.1
            ),
            Self::ArmMaskSize { image, mask } => write!(
                f,
                "the images are {}x{} but the arm mask is {}x{}",
                image.0, image.1, mask.0, mask.1
            ),
            Self::Klt(e) => write!(f, "{e}"),
            Self::Features(e) => write!(f, "{e}"),
            Self::Image(e) => write!(f, "{e}"),
            Self::Online(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for PipelineError {}

/// Levels 1–3 for one camera; see the module docs.
#[derive(Debug, Clone)]
pub struct Pipeline {
    tracker: KltTracker,
    set: FeatureSet,
    camera: Pinhole,
    depth: DepthParams,
    edge_margin: usize,
    arm_margin: usize,
    drift: Option<DriftParams>,
    est: OnlineEstimator,
    valid: Vec<u8>,
    edge_scratch: Vec<u16>,
    hot: Vec<u8>,
    quotas: Vec<u16>,
    guesses: Vec<[f32; 2]>,
    warps: Vec<Option<Linear2>>,
    affine_moving: bool,
    /// The surface under each observed feature of the last frame, by id.
    surfaces: Vec<Surface>,
    observations: Vec<PointObservation>,
    last_t: Option<f64>,
}

impl Pipeline {
    /// A pipeline for `camera`.
    ///
    /// # Errors
    /// [`PipelineError::Klt`] for invalid KLT parameters.
    pub fn new(params: &PipelineParams, camera: Pinhole) -> Result<Self, PipelineError> {
        let mut set = FeatureSet::new(params.features, params.corners);
        set.set_grid(params.grid.0, params.grid.1);
        let mut est = OnlineEstimator::new(params.online);
        // The target, the extra features where parts move, and those lost but not yet
        // forgotten by the estimator.
        est.reserve(3 * params.features);
        Ok(Self {
            tracker: KltTracker::new(params.klt).map_err(PipelineError::Klt)?,
            set,
            camera,
            depth: params.depth,
            edge_margin: params.edge_margin_px,
            arm_margin: params.arm_margin_px,
            drift: params.drift,
            est,
            valid: Vec::new(),
            edge_scratch: Vec::new(),
            hot: Vec::new(),
            quotas: Vec::new(),
            guesses: Vec::with_capacity(2 * params.features),
            warps: Vec::with_capacity(2 * params.features),
            affine_moving: params.affine_moving,
            surfaces: Vec::with_capacity(2 * params.features),
            observations: Vec::with_capacity(params.features),
            last_t: None,
        })
    }

    /// Levels 2–3.
    #[must_use]
    pub fn estimator(&self) -> &OnlineEstimator {
        &self.est
    }

    /// The 3-D observations of the last frame.
    #[must_use]
    pub fn observations(&self) -> &[PointObservation] {
        &self.observations
    }

    /// One frame at time `t`: track, drop features near depth edges, replenish (only where there
    /// is depth, away from edges), make 3-D, estimate.
    ///
    /// # Errors
    /// [`PipelineError`]; after a tracking or estimator error the estimator is unchanged.
    pub fn process(
        &mut self,
        t: f64,
        gray: ImageView<'_, u8>,
        depth_m: ImageView<'_, f32>,
    ) -> Result<FrameReport, PipelineError> {
        self.process_with_arm(t, gray, depth_m, None)
    }

    /// [`Pipeline::process`] with the robot's arm masked out: `arm` (the images' size) is
    /// nonzero where the arm is, e.g. its model rendered at the pose its joint encoders give.
    /// Features within [`PipelineParams::arm_margin_px`] of it are dropped and no new ones are
    /// placed there, so the arm never becomes a body of the scene nor drags one along.
    ///
    /// # Errors
    /// As [`Pipeline::process`], and [`PipelineError::ArmMaskSize`]; the estimator is then
    /// unchanged.
    pub fn process_with_arm(
        &mut self,
        t: f64,
        gray: ImageView<'_, u8>,
        depth_m: ImageView<'_, f32>,
        arm: Option<ImageView<'_, u8>>,
    ) -> Result<FrameReport, PipelineError> {
        let (w, h) = (gray.width(), gray.height());
        if (depth_m.width(), depth_m.height()) != (w, h) {
            return Err(PipelineError::SizeMismatch {
                gray: (w, h),
                depth: (depth_m.width(), depth_m.height()),
            });
        }
        if let Some(a) = &arm {
            if (a.width(), a.height()) != (w, h) {
                return Err(PipelineError::ArmMaskSize {
                    image: (w, h),
                    mask: (a.width(), a.height()),
                });
            }
        }
        self.tracker.push_frame(gray).map_err(PipelineError::Klt)?;
        if let Some(last) = self.last_t {
            let dt = t - last;
            self.guesses.clear();
            self.warps.clear();
            for f in self.set.features() {
                // On a moving part whose window deforms noticeably, its predicted motion and
                // the surface's plane give the window's warp too.
                let warp = if self.affine_moving {
                    warp_guess(&self.est, &self.camera, &self.surfaces, f.id, f.pos, dt)
                } else {
                    None
                };
                match warp {
                    Some((pos, linear)) => {
                        self.guesses.push(pos);
                        self.warps.push(Some(linear));
                    }
                    None => {
                        let g = predicted_pixel(&self.est, &self.camera, f.id, dt).unwrap_or(f.pos);
                        self.guesses.push(g);
                        self.warps.push(None);
                    }
                }
            }
            self.set
                .track_with_warps(&self.tracker, &self.guesses, &self.warps)
                .map_err(PipelineError::Features)?;
        }
        self.last_t = Some(t);
        edge_free_mask(
            &depth_m,
            &self.depth,
            self.edge_margin,
            &mut self.valid,
            &mut self.edge_scratch,
        );
        if let Some(a) = &arm {
            // Sizes checked above.
            clear_near_mask(a, self.arm_margin, &mut self.valid, &mut self.edge_scratch).map_err(
                |_| PipelineError::ArmMaskSize {
                    image: (w, h),
                    mask: (a.width(), a.height()),
                },
            )?;
        }
        // Features that came too close to a depth edge (they follow the silhouette) or to the
        // arm go.
        let allowed = &self.valid;
        self.set.retain(|f| {
            // Non-negative here, so truncation after +0.5 rounds.
            let (x, y) = (f.pos[0] + 0.5, f.pos[1] + 0.5);
            x >= 0.0
                && y >= 0.0
                && (x as usize) < w
                && (y as usize) < h
                && allowed[y as usize * w + x as usize] != 0
        });
        self.attend(w, h);
        let valid = ImageView::new(w, h, w, &self.valid).map_err(PipelineError::Image)?;
        self.set
            .replenish(gray, Some(valid))
            .map_err(PipelineError::Features)?;
        if let Some(drift) = &self.drift {
            self.set.check_drift(gray, drift);
        }
        self.observations.clear();
        self.surfaces.clear();
        for f in self.set.features() {
            let (u, v) = (f64::from(f.pos[0]), f64::from(f.pos[1]));
            if let Ok((position, cov)) =
                feature_from_depth(u, v, 1.0, &depth_m, &self.camera, &self.depth)
            {
                self.observations.push(PointObservation {
                    id: f.id,
                    position,
                    cov,
                    pixel: [u, v],
                });
                if self.affine_moving {
                    if let Some(normal) = surface_normal(&depth_m, &self.camera, u, v) {
                        self.surfaces.push(Surface {
                            id: f.id,
                            depth_m: position.z,
                            normal,
                        });
                    }
                }
            }
        }
        // Ids are increasing in the set's order, but keep the search honest regardless.
        self.surfaces.sort_unstable_by_key(|s| s.id);
        self.est
            .step(t, &self.observations)
            .map_err(PipelineError::Online)
    }
}

impl Pipeline {
    /// Attention: features go where parts move. Grid cells holding a feature of a moving body
    /// get [`HOT_QUOTA`] features and their neighbours [`NEAR_HOT_QUOTA`], filled first, with
    /// up to half the target as extra features beyond it. A small part (a link of an arm) then gets enough
    /// features to split off and to be tracked well, without taking them from the rest of the
    /// view (parts that have not moved yet keep theirs).
    fn attend(&mut self, w: usize, h: usize) {
        let (cols, rows) = self.set.grid();
        let cells = cols * rows;
        if cells == 0 {
            return;
        }
        self.hot.clear();
        self.hot.resize(cells, 0);
        for f in self.set.features() {
            let Some(c) = self.set.cell_of(f.pos, w, h) else {
                continue;
            };
            if self.est.feature_body(f.id).is_some_and(|b| b != 0) {
                self.hot[c] = 1;
            }
        }
        // Dilate by one cell.
        for c in 0..cells {
            if self.hot[c] != 1 {
                continue;
            }
            let (cx, cy) = (c % cols, c / cols);
            for y in cy.saturating_sub(1)..(cy + 2).min(rows) {
                for x in cx.saturating_sub(1)..(cx + 2).min(cols) {
                    if self.hot[y * cols + x] == 0 {
                        self.hot[y * cols + x] = 2;
                    }
                }
            }
        }
        let base = self.set.target().div_ceil(cells) as u16;
        self.quotas.clear();
        self.quotas.extend(self.hot.iter().map(|&hot| match hot {
            1 => HOT_QUOTA.max(base),
            2 => NEAR_HOT_QUOTA.max(base),
            _ => base,
        }));
        self.set
            .set_cell_quotas(&self.quotas, self.set.target() / 2);
    }
}

/// Features per grid cell where parts move ([`Pipeline::attend`]).
const HOT_QUOTA: u16 = 10;
/// Features per grid cell next to one where parts move (where they move next).
const NEAR_HOT_QUOTA: u16 = 2;

/// The affine guess of feature `id` at `pos`, on a moving part with a known surface under it
/// (`surfaces`, sorted by id), when the predicted warp deforms the window by more than
/// [`MIN_WARP_DEFORMATION`] (elsewhere translation is as good, and cheaper).
fn warp_guess(
    est: &OnlineEstimator,
    camera: &Pinhole,
    surfaces: &[Surface],
    id: u64,
    pos: [f32; 2],
    dt: f64,
) -> Option<([f32; 2], Linear2)> {
    let s = &surfaces[surfaces.binary_search_by_key(&id, |s| s.id).ok()?];
    let m = est.predict_motion(id, dt)?;
    let r = m.rotation.matrix();
    let motion = RigidMotion {
        rotation: [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ],
        translation: [m.translation.x, m.translation.y, m.translation.z],
    };
    let pixel = [f64::from(pos[0]), f64::from(pos[1])];
    let (guess, a) = affine_guess_from_motion(camera, pixel, s.depth_m, s.normal, &motion)?;
    let d = [a[0][0] - 1.0, a[0][1], a[1][0], a[1][1] - 1.0];
    d.iter()
        .any(|x| crate::math::absf(*x) > MIN_WARP_DEFORMATION)
        .then_some((guess, a))
}

/// Where the estimator predicts feature `id` `dt` seconds after its last frame, in pixels.
fn predicted_pixel(est: &OnlineEstimator, camera: &Pinhole, id: u64, dt: f64) -> Option<[f32; 2]> {
    let p = est.predict_feature(id, dt)?;
    let (u, v) = camera.project([p.x, p.y, p.z]).ok()?;
    (u.is_finite() && v.is_finite()).then_some([u as f32, v as f32])
}

/// The surface under an observed feature: its depth and unit normal (camera frame, towards the
/// camera).
#[derive(Debug, Clone, Copy)]
struct Surface {
    id: u64,
    depth_m: f64,
    normal: [f64; 3],
}

/// A predicted window warp whose linear part differs from the identity by less than this (per
/// entry) is tracked by translation.
const MIN_WARP_DEFORMATION: f32 = 0.01;

/// Pixels between the depth samples a surface normal is taken from.
const NORMAL_STEP_PX: f64 = 3.0;

/// The unit normal of the depth surface at `(u, v)`, from the points `NORMAL_STEP_PX` left,
/// right, above and below; `None` without valid depth there or on a degenerate patch.
fn surface_normal(
    depth: &ImageView<'_, f32>,
    camera: &Pinhole,
    u: f64,
    v: f64,
) -> Option<[f64; 3]> {
    let at = |du: f64, dv: f64| {
        let (x, y) = (u + du + 0.5, v + dv + 0.5);
        if x < 0.0 || y < 0.0 {
            return None;
        }
        let z = f64::from(depth.get(x as usize, y as usize)?);
        if !(z.is_finite() && z > 0.0) {
            return None;
        }
        camera.unproject(u + du, v + dv, z).ok()
    };
    let d = NORMAL_STEP_PX;
    let (l, r, up, down) = (at(-d, 0.0)?, at(d, 0.0)?, at(0.0, -d)?, at(0.0, d)?);
    let a = [r[0] - l[0], r[1] - l[1], r[2] - l[2]];
    let b = [down[0] - up[0], down[1] - up[1], down[2] - up[2]];
    let n = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let len = kinematics_core::math::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if !(len.is_finite() && len > 1e-12) {
        return None;
    }
    // Towards the camera: the normal and the point have opposite directions.
    let c = at(0.0, 0.0)?;
    let sign = if n[0] * c[0] + n[1] * c[1] + n[2] * c[2] > 0.0 {
        -1.0
    } else {
        1.0
    };
    Some([sign * n[0] / len, sign * n[1] / len, sign * n[2] / len])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    #[test]
    fn the_normal_of_a_tilted_plane_faces_the_camera() {
        let cam = Pinhole::new(525.0, 525.0, 319.5, 239.5).unwrap();
        let (w, h) = (640, 480);
        // The plane z = 1 + 0.5 x (camera frame): normal ∝ (−0.5, 0, 1), towards the camera
        // (−z side) it is (0.5, 0, −1)/|·|.
        let mut depth = Image::new(w, h, 0.0f32).unwrap();
        for y in 0..h {
            for x in 0..w {
                let rx = (x as f64 - 319.5) / 525.0;
                // z = 1 + 0.5 · rx · z  ⇒  z = 1 / (1 − 0.5 rx)
                depth.data_mut()[y * w + x] = (1.0 / (1.0 - 0.5 * rx)) as f32;
            }
        }
        let n = surface_normal(&depth.view(), &cam, 300.0, 200.0).unwrap();
        let len = (0.25f64 + 1.0).sqrt();
        let expected = [0.5 / len, 0.0, -1.0 / len];
        for i in 0..3 {
            assert!((n[i] - expected[i]).abs() < 1e-3, "{n:?} vs {expected:?}");
        }
        // No depth: no normal.
        let holes = Image::new(w, h, f32::NAN).unwrap();
        assert!(surface_normal(&holes.view(), &cam, 300.0, 200.0).is_none());
        assert!(surface_normal(&depth.view(), &cam, 1.0, 200.0).is_none());
    }
}
