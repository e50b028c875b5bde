//! Why the book of `cabinet-book` is not found (issue 5, `online_klt::cabinet_book_book_is_found`
//! is ignored): measured against the renderer's ground truth, its cover cannot carry tracked
//! 3-D features through the opening, whatever level 1 does with its feature budget.
//!
//! The camera looks into the compartment from the front right, down about 20°; the book lies flat
//! and its cover opens 30° away from the camera. Measured here (default noise):
//!
//! - the cover is seen at a grazing angle: 3.1 % of the view closed, 1.5 % at 30°;
//! - the part of it level 1 may use (at least 6 px from depth edges and holes) shrinks from
//!   about 8200 px to about 2000 px, where the detector finds 13–16 corners 10 px apart;
//! - its blob texture is drawn 1–2 px tall at that angle and the renderer samples it once per
//!   pixel, so a patch followed exactly (by ground truth) changes over the drift test's 15
//!   frames: median ZNCC 0.56–0.81 while it opens, against the test's 0.7; on `book`'s cover
//!   (the same kind of texture, seen from about 45° above and opening towards the camera) the
//!   same measure stays at 0.93–0.95.
//!
//! With the default pipeline no feature ever lands on the cover: it comes into view while the
//! door's attention holds the set at its target plus the extra features, and cells below their
//! even share are filled only below the target. A probe that gave the cover every feature it
//! could take (its cells forced to the largest quota, taking features from elsewhere, new ones
//! only on its pixels) found the book 0.9 s after it starts to open, then lost every cover
//! feature by 6.3 s to the drift test and the depth-edge margin (70 and 55 rejections from 5.3
//! to 7.5 s), and the joint stopped at 7° of the 30°. With a smooth cover texture instead the
//! patches keep a median ZNCC of 0.86–0.97, but the same probe still lost every cover feature
//! by 6.3 s, to the depth-edge margin (42 rejections): the grazing, noisy depth is enough.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipercept_sim::groundtruth::{frame_time, GroundTruth};
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::{NoiseLevel, Scene};
use nalgebra::{Matrix4, Vector4};
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::depth_features::edge_free_mask;
use vision_core::features::DriftParams;
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::pipeline::PipelineParams;

const RATE: f64 = 30.0;
/// Side of the drift test's patch (`vision_core::features`, 9×9).
const PATCH: i32 = 9;
/// Pixels between the cover points whose patches are compared.
const STEP: usize = 7;

/// A rendered frame: gray (as the pipeline sees it), depth, body mask.
struct View {
    gray: Vec<f32>,
    depth: Vec<f32>,
    mask: Vec<u8>,
}

fn render(r: &mut Renderer, k: usize) -> View {
    let mut f = r.new_frame();
    r.render_into(&mut f, frame_time(k, RATE));
    View {
        gray: f
            .rgb
            .chunks_exact(3)
            .map(|p| f32::from(gray_from_rgb_pixel([p[0], p[1], p[2]])))
            .collect(),
        depth: f.depth_m,
        mask: f.mask,
    }
}

fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<f32> {
    if !(x >= 0.0 && y >= 0.0 && x < (w - 1) as f64 && y < (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x as usize, y as usize);
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let at = |x: usize, y: usize| img[y * w + x];
    let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
    let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

fn patch(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<Vec<f32>> {
    let r = PATCH / 2;
    let mut p = Vec::with_capacity((PATCH * PATCH) as usize);
    for dy in -r..=r {
        for dx in -r..=r {
            p.push(bilinear(img, w, h, x + f64::from(dx), y + f64::from(dy))?);
        }
    }
    Some(p)
}

fn zncc(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len() as f32;
    let (ma, mb) = (a.iter().sum::<f32>() / n, b.iter().sum::<f32>() / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        ab += (x - ma) * (y - mb);
        aa += (x - ma) * (x - ma);
        bb += (y - mb) * (y - mb);
    }
    ab / (aa * bb).sqrt()
}

/// Median ZNCC between the patches of body `body`'s points at frame `k` and at the same body
/// points `DriftParams::frames` later, placed there by ground truth (noise-free images).
fn exact_patch_zncc(scene: &Scene, body: u8, k: usize) -> f32 {
    let mut scene = scene.clone();
    scene.noise = NoiseLevel::None;
    let frames = (scene.duration_secs * RATE).round() as usize + 1;
    let gt = GroundTruth::from_scene(&scene, RATE, frames);
    let c = scene.camera;
    let (w, h) = (c.width as usize, c.height as usize);
    let later = k + DriftParams::default().frames as usize;
    let cam_from_body =
        |k: usize| Matrix4::from_row_slice(&gt.frames[k].cam_from_body[&body.to_string()]);
    let moved = cam_from_body(later) * cam_from_body(k).try_inverse().unwrap();
    let mut r = Renderer::new(scene).unwrap();
    let (a, b) = (render(&mut r, k), render(&mut r, later));
    let mut z = Vec::new();
    for y in (0..h).step_by(STEP) {
        for x in (0..w).step_by(STEP) {
            let i = y * w + x;
            if a.mask[i] != body {
                continue;
            }
            let d = f64::from(a.depth[i]);
            let p = Vector4::new(
                (x as f64 - c.cx) / c.fx * d,
                (y as f64 - c.cy) / c.fy * d,
                d,
                1.0,
            );
            let q = moved * p;
            let (u, v) = (c.fx * q.x / q.z + c.cx, c.fy * q.y / q.z + c.cy);
            let (Some(pa), Some(pb)) = (
                patch(&a.gray, w, h, x as f64, y as f64),
                patch(&b.gray, w, h, u, v),
            ) else {
                continue;
            };
            let s = zncc(&pa, &pb);
            if s.is_finite() {
                z.push(s);
            }
        }
    }
    assert!(z.len() > 50, "only {} cover points", z.len());
    z.sort_by(f32::total_cmp);
    z[z.len() / 2]
}

/// The cover in frame `k` at default noise: its share of the view, its pixels level 1 may use
/// (away from depth edges and holes) and the corners the detector finds there.
fn usable_cover(k: usize) -> (f64, usize, usize) {
    let mut scene = Scene::cabinet_book();
    scene.noise = NoiseLevel::Default;
    let c = scene.camera;
    let (w, h) = (c.width as usize, c.height as usize);
    let mut r = Renderer::new(scene).unwrap();
    let v = render(&mut r, k);
    let params = PipelineParams::default();
    let (mut valid, mut scratch) = (Vec::new(), Vec::new());
    edge_free_mask(
        &ImageView::new(w, h, w, &v.depth).unwrap(),
        &params.depth,
        params.edge_margin_px,
        &mut valid,
        &mut scratch,
    );
    let usable: Vec<u8> = (0..w * h)
        .map(|i| u8::from(valid[i] != 0 && v.mask[i] == 2))
        .collect();
    let gray: Vec<u8> = v.gray.iter().map(|g| *g as u8).collect();
    let mut detector = CornerDetector::new(CornerParams {
        cells: params.grid,
        ..params.corners
    });
    let mut corners = vec![[0.0f32; 2]; 1000];
    let n = detector
        .detect(
            ImageView::new(w, h, w, &gray).unwrap(),
            Some(ImageView::new(w, h, w, &usable).unwrap()),
            &mut corners,
        )
        .unwrap();
    let share = v.mask.iter().filter(|m| **m == 2).count() as f64 / (w * h) as f64;
    (share, usable.iter().filter(|u| **u != 0).count(), n)
}

#[test]
fn the_cabinet_book_cover_is_seen_grazing_and_shrinks_as_it_opens() {
    // Closed (4 s, before the cover moves at 4.5 s) and open 30° (from 7.5 s).
    let (closed_share, closed_px, closed_corners) = usable_cover(120);
    let (open_share, open_px, open_corners) = usable_cover(255);
    eprintln!(
        "cabinet-book cover: {:.1} % of the view, {closed_px} usable px, {closed_corners} corners \
         closed; {:.1} %, {open_px} px, {open_corners} corners at 30°",
        100.0 * closed_share,
        100.0 * open_share
    );
    assert!(closed_share < 0.04 && open_share < 0.02);
    assert!(
        open_px * 3 < closed_px,
        "usable cover {closed_px} → {open_px} px"
    );
    // Barely more corners than a new body needs (f_min = 15), with none to spare for the ones
    // the drift test and the depth edges take.
    let f_min = PipelineParams::default().online.min_new_body_features;
    assert!(open_corners < 2 * f_min, "{open_corners} corners at 30°");
}

#[test]
fn exactly_tracked_patches_of_the_cabinet_book_cover_fail_the_drift_test() {
    let min = DriftParams::default().min_zncc;
    let book = Scene::cabinet_book();
    // While the cover opens (4.5–7.5 s): from 6 s and from 6.5 s.
    let opening: Vec<f32> = [180, 195]
        .iter()
        .map(|&k| exact_patch_zncc(&book, 2, k))
        .collect();
    // The `book` scene's cover (opening 1–6 s, seen from about 45° above), early and late in
    // its opening.
    let reference: Vec<f32> = [60, 120]
        .iter()
        .map(|&k| exact_patch_zncc(&Scene::book(), 1, k))
        .collect();
    eprintln!(
        "median ZNCC of exactly tracked patches over {} frames: cabinet-book cover {opening:?}, \
         book cover {reference:?} (drift test keeps ≥ {min})",
        DriftParams::default().frames
    );
    assert!(opening.iter().all(|z| *z < min), "{opening:?}");
    assert!(reference.iter().all(|z| *z > 0.9), "{reference:?}");
}
