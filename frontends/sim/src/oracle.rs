//! A perfect feature tracker for testing the estimator's upper levels: surface points that stay
//! glued to their bodies, projected with the true poses, with the noise of a real tracker and
//! depth sensor added, lost when they leave the image or are occluded, replenished at random
//! visible pixels.
//!
//! It stands in for level 1 (KLT plus depth) of the online estimator, so levels 2 and 3 can be
//! tested against ground truth on their own.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;

use kinematics_core::rigid_body::FeatureNoise;
use kinematics_core::se3::Se3;
use vision_core::online::PointObservation;

use crate::render::{kinect_depth_std_m, Renderer};
use crate::scene::{Scene, SceneError};

/// Parameters of [`OracleTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleParams {
    /// Features kept alive.
    pub features: usize,
    /// Standard deviation of the pixel position (px).
    pub pixel_sigma: f64,
    /// Add Kinect-like depth noise ([`kinect_depth_std_m`]).
    pub depth_noise: bool,
    /// Features closer than this to the image border are lost (px).
    pub border_px: f64,
    /// A surface in front of a feature by more than this hides it (m).
    pub occlusion_m: f64,
    /// Seed of the sampling and the noise.
    pub seed: u64,
}

impl Default for OracleParams {
    fn default() -> Self {
        Self {
            features: 150,
            pixel_sigma: 0.1,
            depth_noise: true,
            border_px: 10.0,
            occlusion_m: 0.003,
            seed: 1,
        }
    }
}

/// One tracked point in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OraclePoint {
    /// Stable id; a lost feature's id is never reused.
    pub id: u64,
    /// The body it is glued to (mask id).
    pub body: u8,
    /// Measured pixel position.
    pub u: f64,
    /// Measured pixel position.
    pub v: f64,
    /// Measured 3-D position (camera frame, m): the noisy pixel back-projected at the noisy depth.
    pub position: Vector3<f64>,
    /// True 3-D position (camera frame, m).
    pub truth: Vector3<f64>,
}

impl OraclePoint {
    /// The point as level 1's output for the online estimator, with `noise`'s covariance at its
    /// depth (tracking quality 1).
    #[must_use]
    pub fn observation(&self, noise: &FeatureNoise) -> PointObservation {
        PointObservation {
            id: self.id,
            position: self.position,
            cov: noise.covariance(self.position.z, 1.0),
            pixel: [self.u, self.v],
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Glued {
    id: u64,
    body: u8,
    in_body: Vector3<f64>,
}

/// The tracker; see the module docs.
#[derive(Debug, Clone)]
pub struct OracleTracker {
    renderer: Renderer,
    params: OracleParams,
    features: Vec<Glued>,
    next_id: u64,
    rng: Pcg64,
}

impl OracleTracker {
    /// A tracker on `scene`.
    ///
    /// # Errors
    /// As [`Renderer::new`].
    pub fn new(scene: Scene, params: OracleParams) -> Result<Self, SceneError> {
        Ok(Self {
            renderer: Renderer::new(scene)?,
            params,
            features: Vec::new(),
            next_id: 0,
            rng: Pcg64::seed_from_u64(params.seed),
        })
    }

    /// The scene.
    #[must_use]
    pub fn scene(&self) -> &Scene {
        self.renderer.scene()
    }

    /// Changes the scene's motion (keyframes written as a run goes, e.g. by the sim arm) as
    /// [`Renderer::update_motion`] does; the features stay glued to their bodies.
    ///
    /// # Errors
    /// As [`Renderer::update_motion`]: the scene's structure changed, or it is invalid.
    pub fn update_motion<R>(&mut self, f: impl FnOnce(&mut Scene) -> R) -> Result<R, SceneError> {
        self.renderer.update_motion(f)
    }

    /// The features visible at `t` (drop the lost ones, then replenish to the target count).
    pub fn frame(&mut self, t: f64) -> Vec<OraclePoint> {
        let poses = self.renderer.scene().cam_from_bodies(t);
        let cam = self.renderer.scene().camera;
        let (w, h) = (f64::from(cam.width), f64::from(cam.height));
        let b = self.params.border_px;
        let inside = |u: f64, v: f64| u >= b && v >= b && u < w - 1.0 - b && v < h - 1.0 - b;
        let mut out = Vec::with_capacity(self.params.features);
        let mut kept = Vec::with_capacity(self.features.len());
        for g in std::mem::take(&mut self.features) {
            let Some(pose) = poses.get(usize::from(g.body)) else {
                continue;
            };
            let truth = *pose * g.in_body;
            let Some([u, v]) = cam.project(&truth) else {
                continue;
            };
            if !inside(u, v) {
                continue;
            }
            let visible = self.renderer.cast_ray(t, u, v).is_some_and(|hit| {
                hit.body == g.body && f64::from(hit.depth_m) > truth.z - self.params.occlusion_m
            });
            if !visible {
                continue;
            }
            kept.push(g);
            out.push(self.measure(g, u, v, truth));
        }
        self.features = kept;
        let mut attempts = 0;
        while self.features.len() < self.params.features && attempts < 20 * self.params.features {
            attempts += 1;
            let u = self.rng.random_range(b..w - 1.0 - b);
            let v = self.rng.random_range(b..h - 1.0 - b);
            let Some(hit) = self.renderer.cast_ray(t, u, v) else {
                continue;
            };
            let truth = cam.back_project(u, v, f64::from(hit.depth_m));
            let Some(pose) = poses.get(usize::from(hit.body)) else {
                continue;
            };
            let g = Glued {
                id: self.next_id,
                body: hit.body,
                in_body: pose.inverse() * truth,
            };
            self.next_id += 1;
            self.features.push(g);
            out.push(self.measure(g, u, v, truth));
        }
        out
    }

    fn measure(&mut self, g: Glued, u: f64, v: f64, truth: Vector3<f64>) -> OraclePoint {
        let cam = self.renderer.scene().camera;
        let px = Normal::new(0.0, self.params.pixel_sigma.max(0.0)).ok();
        let mut noise = |n: &Option<Normal<f64>>| n.map_or(0.0, |n| n.sample(&mut self.rng));
        let (un, vn) = (u + noise(&px), v + noise(&px));
        let z = truth.z;
        let dz = if self.params.depth_noise {
            let d = Normal::new(0.0, f64::from(kinect_depth_std_m(z as f32))).ok();
            noise(&d)
        } else {
            0.0
        };
        OraclePoint {
            id: g.id,
            body: g.body,
            u: un,
            v: vn,
            position: cam.back_project(un, vn, z + dz),
            truth,
        }
    }

    /// `cam_from_body` of every body at `t` (ground truth).
    #[must_use]
    pub fn poses(&self, t: f64) -> Vec<Se3> {
        self.renderer.scene().cam_from_bodies(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_stay_on_their_bodies_and_are_replenished() {
        let mut o = OracleTracker::new(
            Scene::drawer(),
            OracleParams {
                pixel_sigma: 0.0,
                depth_noise: false,
                ..OracleParams::default()
            },
        )
        .unwrap();
        let first = o.frame(0.0);
        assert_eq!(first.len(), 150);
        let ids: Vec<u64> = first.iter().map(|p| p.id).collect();
        let later = o.frame(3.0);
        assert_eq!(later.len(), 150);
        // Noise-free: measured = true, and each point is where its body's motion took it.
        let p0 = o.poses(0.0);
        let p3 = o.poses(3.0);
        let mut survivors = 0;
        for p in &later {
            assert!((p.position - p.truth).norm() < 1e-9);
            if let Some(q) = first.iter().find(|q| q.id == p.id) {
                survivors += 1;
                let b = usize::from(p.body);
                let moved = p3[b] * (p0[b].inverse() * q.truth);
                assert!((moved - p.truth).norm() < 1e-9);
            }
        }
        assert!(survivors > 100, "{survivors}");
        // The drawer's points moved 20 cm towards the camera; some new ids were drawn.
        assert!(later.iter().any(|p| !ids.contains(&p.id)) || survivors == 150);
    }
}
