//! `templates::MotionSegmenter` (paper 001's whole pipeline) on small colour frame sequences
//! (1..=40 px a side, up to 30 frames: moving rectangles over a noisy background, or raw bytes)
//! with arbitrary parameters, interleaved with frames of another size.
//!
//! Invariants (`sanity_check` after every accepted frame):
//! - invalid parameters are errors of `MotionSegmenter::new`, exactly `MotionParams::validate`'s,
//!   never a panic; valid ones are accepted;
//! - an empty first frame is `BadSize` and leaves the segmenter unstarted;
//! - a frame of another size than the first is `SizeMismatch` naming both sizes and changes
//!   nothing (labels, motion, templates, poses);
//! - after the first frame `labels()` and `motion()` have `w·h` entries and every label is at
//!   most `template_count()`;
//! - the report: `unexplained_pixels ≤ moving_pixels ≤ w·h`, `moving_pixels` is the number of
//!   non-zero motion levels, `templates == template_count() ≤ max_templates`, templates are never
//!   dropped and `created` is the new last label; while learning there is no motion and every
//!   label is 0; every template's pose is finite.

#![no_main]

use ipercept_fuzz::{Bytes, Mode};
use libfuzzer_sys::fuzz_target;
use vision_core::image::{ImageView, Rgb8};
use vision_core::pixel_model::PixelModelParams;
use vision_core::templates::{MotionError, MotionParams, MotionReport, MotionSegmenter};

const MAX_SIDE: usize = 40;
/// Accepted frames per run, at most.
const MAX_FRAMES: usize = 30;
/// Operations (frames of either size), at most.
const MAX_OPS: usize = 60;
/// Moving rectangles in a generated scene, at most.
const MAX_RECTS: usize = 3;
/// Largest weight `MotionParams::validate` accepts (`maxflow::MAX_PAIRWISE / 8`).
const MAX_WEIGHT: i32 = vision_core::maxflow::MAX_PAIRWISE / 16;
/// Feature look-ups per template and frame (translations × rotations × features) above which a
/// valid parameter set is not run: `validate` bounds `search_px` and `search_deg` but not the
/// rotation step or the feature count, and a search of hours per frame tells libFuzzer nothing.
const WORK_BUDGET: f64 = 2.0e6;

fuzz_target!(|data: &[u8]| run(data));

fn raw_f32(b: &mut Bytes<'_>) -> f32 {
    f32::from_bits(u32::from_le_bytes([b.u8(), b.u8(), b.u8(), b.u8()]))
}

fn raw_u64(b: &mut Bytes<'_>) -> u64 {
    (0..4).fold(0, |acc, _| (acc << 16) | u64::from(b.u16()))
}

/// A float in `[lo, hi]`, or (raw or mixed mode) any bit pattern.
fn f32_in(b: &mut Bytes<'_>, lo: f32, hi: f32) -> f32 {
    b.f64_in(f64::from(lo), f64::from(hi)) as f32
}

/// Parameters: raw fields, or values near the valid domain of a small image (about one in
/// eight of each is out of it) so that templates are created and tracked.
fn params(b: &mut Bytes<'_>) -> MotionParams {
    if b.mode() == Mode::Raw {
        return MotionParams {
            pixel: PixelModelParams {
                n_learn: b.u8(),
                t_in: b.u8(),
                t_out: b.u8(),
                sigma_min_q8: b.u16(),
            },
            features: usize::from(b.u16()),
            search_px: i32::from(b.u8() as i8),
            search_deg: raw_f32(b),
            step_deg: raw_f32(b),
            t_motion: u32::from(b.u16()),
            t_manip: u32::from(b.u16()),
            alpha: raw_f32(b),
            grow_px: usize::from(b.u8()),
            t_seg: b.u8(),
            w: i32::from(b.u16() as i16) << (b.u8() % 16),
            w_f: i32::from(b.u16() as i16) << (b.u8() % 16),
            w_b: i32::from(b.u16() as i16) << (b.u8() % 16),
            max_templates: usize::from(b.u16() % 512),
            min_neighbours: b.u8(),
            min_motion_share: raw_f32(b),
            young_frames: u64::from(b.u8()),
            min_blob: usize::from(b.u16()),
            seed: raw_u64(b),
        };
    }
    let t_in = b.below_or_eq(8) as u8;
    let weight = |b: &mut Bytes<'_>| match b.u8() {
        0..=7 => MAX_WEIGHT + i32::from(b.u8() % 2),
        8..=15 => -1,
        _ => b.below_or_eq(40) as i32,
    };
    MotionParams {
        pixel: PixelModelParams {
            n_learn: 1 + b.below_or_eq(6) as u8,
            t_in,
            t_out: t_in.saturating_add(b.below_or_eq(16) as u8),
            sigma_min_q8: 16 + b.below_or_eq(255) as u16 * 2,
        },
        features: b.below_or_eq(64),
        search_px: b.below_or_eq(9) as i32 - 1,
        search_deg: f32_in(b, -1.0, 20.0),
        step_deg: f32_in(b, -0.5, 10.0),
        t_motion: b.below_or_eq(255) as u32,
        t_manip: u32::from(b.u16() % 1024),
        alpha: f32_in(b, -0.1, 1.1),
        grow_px: if b.u8() < 16 {
            60 + b.below_or_eq(8)
        } else {
            b.below_or_eq(6)
        },
        t_seg: b.u8(),
        w: weight(b),
        w_f: weight(b),
        w_b: weight(b),
        max_templates: if b.u8() < 16 {
            255 + b.below_or_eq(1)
        } else {
            b.below_or_eq(8)
        },
        min_neighbours: b.below_or_eq(9) as u8,
        min_motion_share: f32_in(b, -0.1, 1.1),
        young_frames: b.below_or_eq(4) as u64,
        min_blob: b.below_or_eq(24),
        seed: raw_u64(b),
    }
}

/// Feature look-ups per template and frame of valid parameters (see [`WORK_BUDGET`]).
fn work(p: &MotionParams) -> f64 {
    let side = 2.0 * f64::from(p.search_px) + 1.0;
    let steps = (f64::from(p.search_deg) / f64::from(p.step_deg)).floor();
    side * side * (2.0 * steps + 1.0) * p.features as f64
}

/// A rectangle that starts moving at frame `start` with `velocity` pixels per frame.
#[derive(Debug, Clone, Copy)]
struct Rect {
    origin: [i32; 2],
    size: [i32; 2],
    velocity: [i32; 2],
    start: usize,
    colour: Rgb8,
    /// A 2×2 checker of `colour` and its complement, so that motion inside is visible.
    checker: bool,
}

impl Rect {
    fn decode(b: &mut Bytes<'_>, w: usize, h: usize) -> Self {
        let (wi, hi) = (w as i32, h as i32);
        Self {
            origin: [b.below_or_eq(w) as i32 - 2, b.below_or_eq(h) as i32 - 2],
            size: [
                1 + b.below_or_eq((w / 2).max(1)) as i32,
                1 + b.below_or_eq((h / 2).max(1)) as i32,
            ],
            velocity: [b.below_or_eq(6) as i32 - 3, b.below_or_eq(6) as i32 - 3],
            start: b.below_or_eq(MAX_FRAMES),
            colour: [b.u8(), b.u8(), b.u8()],
            checker: b.bool() && wi > 1 && hi > 1,
        }
    }

    /// The rectangle's colour at `(x, y)` in frame `k`, if it covers the pixel.
    fn colour_at(&self, x: i32, y: i32, k: usize) -> Option<Rgb8> {
        let moved = k.saturating_sub(self.start) as i32;
        let x0 = self.origin[0] + self.velocity[0] * moved;
        let y0 = self.origin[1] + self.velocity[1] * moved;
        let inside = (x0..x0 + self.size[0]).contains(&x) && (y0..y0 + self.size[1]).contains(&y);
        if !inside {
            return None;
        }
        let odd = ((x - x0) / 2 + (y - y0) / 2) % 2 == 1;
        Some(if self.checker && odd {
            self.colour.map(|c| 255 - c)
        } else {
            self.colour
        })
    }
}

/// Everything a rejected frame must leave unchanged.
#[derive(Debug, PartialEq)]
struct Snapshot {
    labels: Vec<u8>,
    motion: Vec<u8>,
    templates: usize,
    poses: Vec<Option<[u32; 3]>>,
}

fn snapshot(seg: &MotionSegmenter) -> Snapshot {
    let poses = (1..=seg.template_count())
        .map(|l| {
            let label = u8::try_from(l).unwrap_or(u8::MAX);
            seg.pose(label)
                .map(|p| [p.t[0].to_bits(), p.t[1].to_bits(), p.theta_rad.to_bits()])
        })
        .collect();
    Snapshot {
        labels: seg.labels().to_vec(),
        motion: seg.motion().to_vec(),
        templates: seg.template_count(),
        poses,
    }
}

/// The invariants of an accepted frame (module docs).
fn sanity_check(
    seg: &MotionSegmenter,
    r: &MotionReport,
    before: usize,
    (w, h): (usize, usize),
    ctx: &str,
) {
    let n = w * h;
    let count = seg.template_count();
    assert_eq!(seg.labels().len(), n, "{ctx}");
    assert_eq!(seg.motion().len(), n, "{ctx}");
    assert!(
        seg.labels().iter().all(|&l| usize::from(l) <= count),
        "label above {count}: {ctx}"
    );
    assert!(r.unexplained_pixels <= r.moving_pixels, "{r:?}: {ctx}");
    assert!(r.moving_pixels as usize <= n, "{r:?}: {ctx}");
    assert_eq!(r.templates, count, "{r:?}: {ctx}");
    assert!(count <= seg.params().max_templates, "{r:?}: {ctx}");
    match r.created {
        Some(label) => {
            assert_eq!(count, before + 1, "{r:?}: {ctx}");
            assert_eq!(usize::from(label), count, "{r:?}: {ctx}");
        }
        None => assert_eq!(count, before, "{r:?}: {ctx}"),
    }
    if r.learning {
        assert_eq!(r.moving_pixels, 0, "{ctx}");
        assert_eq!(r.created, None, "{ctx}");
        assert!(
            seg.labels().iter().all(|&l| l == 0),
            "labels while learning: {ctx}"
        );
    } else {
        let moving = seg.motion().iter().filter(|&&m| m > 0).count();
        assert_eq!(r.moving_pixels as usize, moving, "{r:?}: {ctx}");
    }
    for l in 1..=count {
        let label = u8::try_from(l).unwrap_or(u8::MAX);
        let pose = seg
            .pose(label)
            .unwrap_or_else(|| panic!("no pose of {l}: {ctx}"));
        assert!(
            pose.t.iter().all(|v| v.is_finite()) && pose.theta_rad.is_finite(),
            "{pose:?}: {ctx}"
        );
    }
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let w = 1 + b.below_or_eq(MAX_SIDE - 1);
    let h = 1 + b.below_or_eq(MAX_SIDE - 1);
    let p = params(&mut b);
    let ctx = format!("{w}x{h} {p:?}");
    let mut seg = match MotionSegmenter::new(p) {
        Ok(seg) => {
            assert_eq!(p.validate(), Ok(()), "{ctx}");
            seg
        }
        Err(e) => {
            assert_eq!(p.validate(), Err(e), "{ctx}");
            assert!(
                matches!(
                    e,
                    MotionError::InvalidParams { .. } | MotionError::PixelModel(_)
                ),
                "{e}: {ctx}"
            );
            return;
        }
    };
    if work(&p) > WORK_BUDGET {
        return;
    }
    assert!(seg.labels().is_empty(), "{ctx}");
    if b.u8() < 16 {
        let empty: [Rgb8; 0] = [];
        let (ew, eh) = if b.bool() { (0, h) } else { (w, 0) };
        let view = ImageView::new(ew, eh, ew, &empty).expect("an empty view");
        let e = seg.push(view).expect_err("an empty first frame");
        assert!(matches!(e, MotionError::BadSize { .. }), "{e}: {ctx}");
        assert!(
            seg.labels().is_empty() && seg.template_count() == 0,
            "{ctx}"
        );
    }

    let background: Rgb8 = [b.u8(), b.u8(), b.u8()];
    let rects: Vec<Rect> = (0..b.below_or_eq(MAX_RECTS))
        .map(|_| Rect::decode(&mut b, w, h))
        .collect();
    let spread = 1 + b.below_or_eq(7) as u8;
    let mut accepted = 0;
    for _ in 0..MAX_OPS {
        if accepted == MAX_FRAMES {
            break;
        }
        // Past the end of the input every operation is a generated frame, so that a short input
        // still learns and detects.
        let kind = if b.has_more() { b.u8() } else { u8::MAX };
        let (fw, fh) = match kind {
            _ if accepted == 0 => (w, h),
            0..=7 => (w + 1, h),
            8..=15 => (w, h + 1),
            16..=19 => (w.saturating_sub(1), h),
            20..=23 => (w, h.saturating_sub(1)),
            _ => (w, h),
        };
        let raw = (24..40).contains(&kind);
        let k = accepted;
        let px: Vec<Rgb8> = (0..fw * fh)
            .map(|i| {
                if raw {
                    return [b.u8(), b.u8(), b.u8()];
                }
                let (x, y) = ((i % fw) as i32, (i / fw) as i32);
                let c = rects
                    .iter()
                    .rev()
                    .find_map(|r| r.colour_at(x, y, k))
                    .unwrap_or(background);
                c.map(|v| v.saturating_add(b.u8() % spread))
            })
            .collect();
        let view = ImageView::new(fw, fh, fw, &px).expect("a frame view");
        let before = snapshot(&seg);
        match seg.push(view) {
            Ok(r) => {
                assert_eq!((fw, fh), (w, h), "{ctx}");
                sanity_check(&seg, &r, before.templates, (w, h), &ctx);
                accepted += 1;
            }
            Err(MotionError::SizeMismatch { expected, got }) => {
                assert_eq!((expected, got), ((w, h), (fw, fh)), "{ctx}");
                assert_eq!(
                    snapshot(&seg),
                    before,
                    "a rejected frame changed the state: {ctx}"
                );
            }
            Err(MotionError::BadSize { size }) => {
                // Only an empty first frame; the first frame here is w×h ≥ 1×1.
                panic!("BadSize {size:?} for a {fw}x{fh} frame: {ctx}");
            }
            Err(e) => panic!("{e} for valid parameters: {ctx}"),
        }
    }
}
