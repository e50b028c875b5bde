//! KLT on rendered scenes against the ground truth: static scenery stays put, features on the
//! moving door follow the flow derived from depth and the true body poses (issue 4).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_sim::render::{Renderer, SensorNoise, NO_BODY};
use ipercept_sim::scene::{CameraPose, LookAt, NoiseLevel, Scene};
use kinematics_core::se3::Se3;
use vision_core::camera::Pinhole;
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::klt::{
    affine_guess_from_motion, AffineTrack, KltParams, KltTracker, RigidMotion, Track,
};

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

/// Errors against the true flow over the frame pairs `(t0, t0 + dt)`.
#[derive(Default)]
struct Errors {
    static_px: Vec<f64>,
    plain_px: Vec<f64>,
    affine_px: Vec<f64>,
    /// `det` of the affine tracker's linear part on the door (area change per frame).
    affine_det: Vec<f64>,
    /// Affine windows started from the warp predicted by the true 3-D motion of the door
    /// (`affine_guess_from_motion` with the door's plane), as the estimator would.
    guided_px: Vec<f64>,
    /// Distance of those predicted positions themselves to the true flow.
    guess_px: Vec<f64>,
    moving: usize,
    moving_tracked: usize,
}

/// `next_from_prev = cam_from_body(t1) · cam_from_body(t0)⁻¹` from row-major 4×4 matrices.
fn relative_motion(m0: &[f64; 16], m1: &[f64; 16]) -> RigidMotion {
    let r0 = |i: usize, j: usize| m0[4 * i + j];
    let r1 = |i: usize, j: usize| m1[4 * i + j];
    // inv(m0) = [R0ᵀ, −R0ᵀ t0]; product R1 R0ᵀ, t1 − R1 R0ᵀ t0.
    let rotation: [[f64; 3]; 3] = core::array::from_fn(|i| {
        core::array::from_fn(|j| (0..3).map(|k| r1(i, k) * r0(j, k)).sum())
    });
    let t0 = [m0[3], m0[7], m0[11]];
    let translation = core::array::from_fn(|i| {
        m1[4 * i + 3] - (0..3).map(|j| rotation[i][j] * t0[j]).sum::<f64>()
    });
    RigidMotion {
        rotation,
        translation,
    }
}

fn evaluate(scene: &Scene, times: &[f64], dt: f64) -> Errors {
    let cam = scene.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut renderer = Renderer::new(scene.clone()).unwrap();
    renderer.set_noise(SensorNoise::from_level(NoiseLevel::None));
    let mut detector = CornerDetector::new(CornerParams {
        quality_level: 0.005,
        min_distance_px: 8.0,
        ..CornerParams::default()
    });
    let mut tracker = KltTracker::new(KltParams::default()).unwrap();
    let mut e = Errors::default();
    for &t0 in times {
        let f0 = render(&mut renderer, scene, t0);
        let f1 = render(&mut renderer, scene, t0 + dt);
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
        // Door plane (its thin axis is the body's y) and motion between the two frames.
        let pinhole = Pinhole::new(cam.fx, cam.fy, cam.cx, cam.cy).unwrap();
        let door_from = |f: &Frame| f.cam_from_body[1].to_row_major();
        let (m0, m1) = (door_from(&f0), door_from(&f1));
        let normal = [m0[1], m0[5], m0[9]];
        let motion = relative_motion(&m0, &m1);
        let guesses: Vec<([f32; 2], [[f32; 2]; 2])> = corners
            .iter()
            .map(|c| {
                let (x, y) = (c[0] as usize, c[1] as usize);
                let z = f64::from(f0.depth_m[y * w + x]);
                affine_guess_from_motion(
                    &pinhole,
                    [f64::from(c[0]), f64::from(c[1])],
                    z,
                    normal,
                    &motion,
                )
                .filter(|_| f0.mask[y * w + x] == 1)
                .unwrap_or((*c, [[1.0, 0.0], [0.0, 1.0]]))
            })
            .collect();
        let mut guided = vec![AffineTrack::default(); n];
        tracker
            .track_affine(&corners, Some(&guesses), &mut guided)
            .unwrap();
        for ((((c, p), a), g), q) in corners
            .iter()
            .zip(&plain)
            .zip(&affine)
            .zip(&guided)
            .zip(&guesses)
        {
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
                e.static_px.push(err(p.pos));
            } else {
                e.moving += 1;
                if a.track.is_tracked() {
                    e.moving_tracked += 1;
                    e.affine_px.push(err(a.track.pos));
                    let l = a.linear;
                    e.affine_det
                        .push(f64::from(l[0][0] * l[1][1] - l[0][1] * l[1][0]));
                }
                if p.is_tracked() {
                    e.plain_px.push(err(p.pos));
                }
                if g.track.is_tracked() {
                    e.guided_px.push(err(g.track.pos));
                }
                e.guess_px.push(err(q.0));
            }
        }
    }
    e
}

#[test]
fn static_scenery_stays_and_the_door_follows_the_true_flow() {
    // Three pairs while the door swings (it opens 80° over 0.5–6.5 s).
    let mut e = evaluate(&Scene::door(), &[1.5, 3.0, 4.5], 1.0 / RATE_HZ);
    let (sm, sp, sx) = median_p95_max(&mut e.static_px);
    let (pm, pp, _) = median_p95_max(&mut e.plain_px);
    let (am, ap, ax) = median_p95_max(&mut e.affine_px);
    eprintln!(
        "static: {} features, median {sm:.4} p95 {sp:.4} max {sx:.4} px; door: {} features, \
         translation median {pm:.4} p95 {pp:.4}; affine median {am:.4} p95 {ap:.4} max {ax:.4}, tracked {}",
        e.static_px.len(),
        e.moving,
        e.moving_tracked
    );
    assert!(
        e.static_px.len() >= 100 && e.moving >= 30,
        "too few features to judge"
    );
    assert!(sx <= STATIC_MAX_PX, "a static feature moved by {sx} px");
    assert!(am <= MOVING_MEDIAN_MAX_PX && ap <= MOVING_P95_MAX_PX);
    assert!(e.moving_tracked as f64 >= 0.95 * e.moving as f64);
}

/// The door seen from the side, sampled at 3.75 Hz (8 frames of the 30 Hz recording apart):
/// its image changes area by ~9 % per pair, where translation-only windows lose accuracy and
/// affine windows keep it (issue 4).
#[test]
fn steeply_viewed_door_needs_affine_windows() {
    let mut scene = Scene::door();
    scene.camera.pose = CameraPose::LookAt(LookAt {
        eye: [-1.6, -0.3, 0.7],
        target: [0.0, -0.1, 0.55],
        up: [0.0, 0.0, 1.0],
    });
    let mut e = evaluate(&scene, &[3.0, 3.5, 4.0, 4.5], 8.0 / RATE_HZ);
    let (pm, pp, _) = median_p95_max(&mut e.plain_px);
    let (am, ap, ax) = median_p95_max(&mut e.affine_px);
    let (dm, _, _) = median_p95_max(&mut e.affine_det);
    let (gm, gp, _) = median_p95_max(&mut e.guided_px);
    let (qm, _, _) = median_p95_max(&mut e.guess_px);
    eprintln!(
        "steep door: {} features, area change per pair median {dm:.3}; translation median {pm:.4} \
         p95 {pp:.4}; affine median {am:.4} p95 {ap:.4} max {ax:.4}, tracked {}; affine from the \
         predicted warp median {gm:.4} p95 {gp:.4} ({} tracked; the prediction alone: median {qm:.4})",
        e.moving,
        e.moving_tracked,
        e.guided_px.len()
    );
    assert!(gm <= MOVING_MEDIAN_MAX_PX && gp <= MOVING_P95_MAX_PX);
    // From the true motion and depth, the predicted position is the true flow (planar door).
    assert!(
        qm <= MOVING_MEDIAN_MAX_PX,
        "predicted positions off by {qm} px"
    );
    assert!(e.guided_px.len() as f64 >= 0.95 * e.moving as f64);
    assert!(e.moving >= 100, "too few door features to judge");
    assert!(
        (dm - 1.0).abs() > 0.05,
        "the door does not squeeze enough to test ({dm})"
    );
    assert!(am <= MOVING_MEDIAN_MAX_PX && ap <= MOVING_P95_MAX_PX);
    assert!(
        ap < 0.5 * pp,
        "affine p95 {ap} not clearly better than translation {pp}"
    );
    assert!(e.moving_tracked as f64 >= 0.95 * e.moving as f64);
}
