//! KLT on rendered scenes against the ground truth: static scenery stays put, features on the
//! moving door follow the flow derived from depth and the true body poses (issue 4).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_sim::render::{Renderer, SensorNoise, NO_BODY};
use ipercept_sim::scene::{NoiseLevel, Scene};
use kinematics_core::se3::Se3;
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::klt::{AffineTrack, KltParams, KltTracker, Track};

/// Issue 4: static features stay within this of where they were (px).
const STATIC_MAX_PX: f64 = 0.05;
/// Moving features: median and 95th percentile of the distance to the true flow (px) with
/// affine windows; the same targets as on warped photos.
const MOVING_MEDIAN_MAX_PX: f64 = 0.06;
const MOVING_P95_MAX_PX: f64 = 0.15;
/// A feature counts as on one body when every pixel within this radius shows that body: windows
/// that straddle two bodies have no single true flow.
const PURE_RADIUS_PX: i64 = 12;
/// ... and when depth within the radius varies by less than this (no self-occlusion edge).
const DEPTH_JUMP_M: f32 = 0.05;
const RATE_HZ: f64 = 30.0;

struct Frame {
    gray: Vec<u8>,
    depth_m: Vec<f32>,
    mask: Vec<u8>,
    cam_from_body: Vec<Se3>,
}

fn render(renderer: &mut Renderer, scene: &Scene, t: f64) -> Frame {
    let f = renderer.render(t);
    Frame {
        gray: f
            .rgb
            .chunks_exact(3)
            .map(|c| gray_from_rgb_pixel([c[0], c[1], c[2]]))
            .collect(),
        depth_m: f.depth_m,
        mask: f.mask,
        cam_from_body: scene.cam_from_bodies(t),
    }
}

/// The body under `(x, y)` when the neighbourhood is one body with no depth edge.
fn pure_body(f: &Frame, w: usize, h: usize, x: usize, y: usize) -> Option<u8> {
    let b = f.mask[y * w + x];
    let z = f.depth_m[y * w + x];
    if b == NO_BODY || !z.is_finite() {
        return None;
    }
    let r = PURE_RADIUS_PX;
    for yy in (y as i64 - r).max(0)..=(y as i64 + r).min(h as i64 - 1) {
        for xx in (x as i64 - r).max(0)..=(x as i64 + r).min(w as i64 - 1) {
            let i = yy as usize * w + xx as usize;
            if f.mask[i] != b || !(f.depth_m[i] - z).abs().lt(&DEPTH_JUMP_M) {
                return None;
            }
        }
    }
    Some(b)
}

fn median_p95_max(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    (q(0.5), q(0.95), q(1.0))
}

#[test]
fn static_scenery_stays_and_the_door_follows_the_true_flow() {
    let scene = Scene::door();
    let cam = scene.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut renderer = Renderer::new(scene.clone()).unwrap();
    renderer.set_noise(SensorNoise::from_level(NoiseLevel::None));
    let mut detector = CornerDetector::new(CornerParams {
        quality_level: 0.005,
        min_distance_px: 8.0,
    });
    let mut tracker = KltTracker::new(KltParams::default()).unwrap();
    let (mut static_err, mut plain_err, mut affine_err) = (Vec::new(), Vec::new(), Vec::new());
    let (mut moving, mut moving_tracked) = (0usize, 0usize);
    // Three pairs while the door swings (it opens 80° over 0.5–6.5 s).
    for t0 in [1.5, 3.0, 4.5] {
        let t1 = t0 + 1.0 / RATE_HZ;
        let f0 = render(&mut renderer, &scene, t0);
        let f1 = render(&mut renderer, &scene, t1);
        tracker
            .push_frame(ImageView::new(w, h, w, &f0.gray).unwrap())
            .unwrap();
        tracker
            .push_frame(ImageView::new(w, h, w, &f1.gray).unwrap())
            .unwrap();
        let mut corners = vec![[0.0f32; 2]; 1500];
        let n = detector
            .detect(
                ImageView::new(w, h, w, &f0.gray).unwrap(),
                None,
                &mut corners,
            )
            .unwrap();
        corners.truncate(n);
        let mut plain = vec![Track::default(); n];
        tracker.track(&corners, None, &mut plain).unwrap();
        let mut affine = vec![AffineTrack::default(); n];
        tracker.track_affine(&corners, None, &mut affine).unwrap();
        for ((c, p), a) in corners.iter().zip(&plain).zip(&affine) {
            let (x, y) = (c[0] as usize, c[1] as usize);
            let Some(body) = pure_body(&f0, w, h, x, y) else {
                continue;
            };
            let z = f64::from(f0.depth_m[y * w + x]);
            let p_cam0 = cam.back_project(f64::from(c[0]), f64::from(c[1]), z);
            let b = usize::from(body);
            let p_cam1 = f1.cam_from_body[b] * (f0.cam_from_body[b].inverse() * p_cam0);
            let Some(gt) = cam.project(&p_cam1) else {
                continue;
            };
            let (gx, gy) = (gt[0].round() as i64, gt[1].round() as i64);
            if gx < 0 || gy < 0 || gx >= w as i64 || gy >= h as i64 {
                continue;
            }
            // Still visible, on the same body, in the next frame.
            if pure_body(&f1, w, h, gx as usize, gy as usize) != Some(body) {
                continue;
            }
            let err = |q: [f32; 2]| {
                ((f64::from(q[0]) - gt[0]).powi(2) + (f64::from(q[1]) - gt[1]).powi(2)).sqrt()
            };
            if body == 0 {
                assert!(p.is_tracked(), "static feature {c:?} lost: {p:?}");
                static_err.push(err(p.pos));
            } else {
                moving += 1;
                if a.track.is_tracked() {
                    moving_tracked += 1;
                    affine_err.push(err(a.track.pos));
                }
                if p.is_tracked() {
                    plain_err.push(err(p.pos));
                }
            }
        }
    }
    let (sm, sp, sx) = median_p95_max(&mut static_err);
    let (pm, pp, _) = median_p95_max(&mut plain_err);
    let (am, ap, ax) = median_p95_max(&mut affine_err);
    eprintln!(
        "static: {} features, median {sm:.4} p95 {sp:.4} max {sx:.4} px; door: {moving} features, \
         translation median {pm:.4} p95 {pp:.4}; affine median {am:.4} p95 {ap:.4} max {ax:.4}, tracked {moving_tracked}",
        static_err.len()
    );
    assert!(
        static_err.len() >= 100 && moving >= 30,
        "too few features to judge"
    );
    assert!(sx <= STATIC_MAX_PX, "a static feature moved by {sx} px");
    assert!(am <= MOVING_MEDIAN_MAX_PX && ap <= MOVING_P95_MAX_PX);
    assert!(moving_tracked as f64 >= 0.95 * moving as f64);
}
