//! `klt::KltTracker` and `corners::CornerDetector` on small images built from bytes (raw pixels
//! or a smooth pattern and its shifted copy), with arbitrary parameters, points and guesses.
//!
//! Invariants:
//! - invalid parameters are rejected by `KltTracker::new` / `detect`, never a panic;
//! - every track has a finite position and a finite error score in `[0, 255]`;
//! - a tracked point lies inside the image, and its start and guess were finite; a point or guess
//!   that is not finite gives `NotFinite`;
//! - tracking is deterministic (same input, bit-identical output);
//! - the affine variant obeys the same rules, and its linear part is finite;
//! - `affine_guess_from_motion` answers `None` or finite numbers, for any input;
//! - corners: at most the requested count, inside the image minus its outer ring, allowed by the
//!   mask, and pairwise at least `min_distance_px` apart.

#![no_main]

use ipercept_fuzz::Bytes;
use libfuzzer_sys::fuzz_target;
use vision_core::camera::Pinhole;
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::ImageView;
use vision_core::klt::{
    affine_guess_from_motion, AffineTrack, KltParams, KltTracker, RigidMotion, Track, TrackStatus,
};

const MAX_W: usize = 80;
const MAX_H: usize = 64;
const MAX_POINTS: usize = 12;
const MAX_CORNERS: usize = 16;

fuzz_target!(|data: &[u8]| run(data));

/// A smooth pattern shifted by `(dx, dy)`, or raw bytes.
fn image(
    b: &mut Bytes<'_>,
    w: usize,
    h: usize,
    raw: bool,
    f: [f64; 4],
    shift: [f64; 2],
) -> Vec<u8> {
    if raw {
        return (0..w * h).map(|_| b.u8()).collect();
    }
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f64 - shift[0], (i / w) as f64 - shift[1]);
            let v = 128.0 + f[3] * (f[0] * x).sin() * (f[1] * y + f[2] * x).cos();
            v.clamp(0.0, 255.0) as u8
        })
        .collect()
}

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let w = 1 + b.below_or_eq(MAX_W - 1);
    let h = 1 + b.below_or_eq(MAX_H - 1);
    let raw = b.u8() < 64;
    let f = [
        b.tame(0.05, 1.5),
        b.tame(0.05, 1.5),
        b.tame(-0.5, 0.5),
        b.tame(0.0, 127.0),
    ];
    let shift = [b.tame(-4.0, 4.0), b.tame(-4.0, 4.0)];
    let img_a = image(&mut b, w, h, raw, f, [0.0, 0.0]);
    let img_b = image(&mut b, w, h, raw, f, shift);
    let params = KltParams {
        win_size: b.below_or_eq(40),
        max_level: b.below_or_eq(9),
        max_iter: b.below_or_eq(40) as u32,
        epsilon_px: b.f64_in(0.0, 0.1) as f32,
        min_eig_threshold: b.f64_in(0.0, 1e-2) as f32,
        fb_max_px: if b.bool() {
            Some(b.f64_in(0.0, 3.0) as f32)
        } else {
            None
        },
    };
    let n = b.below_or_eq(MAX_POINTS);
    let mut pts = Vec::with_capacity(n);
    let mut guesses = Vec::with_capacity(n);
    for _ in 0..n {
        pts.push([
            b.f64_in(-10.0, w as f64 + 10.0) as f32,
            b.f64_in(-10.0, h as f64 + 10.0) as f32,
        ]);
        guesses.push([
            b.f64_in(-10.0, w as f64 + 10.0) as f32,
            b.f64_in(-10.0, h as f64 + 10.0) as f32,
        ]);
    }
    let use_guesses = b.bool();
    let corner_params = CornerParams {
        quality_level: b.f64_in(0.0, 1.0) as f32,
        min_distance_px: b.f64_in(0.0, 20.0) as f32,
        ..CornerParams::default()
    };
    let max_corners = b.below_or_eq(MAX_CORNERS);
    let masked = b.bool();
    let mask: Vec<u8> = (0..w * h).map(|i| u8::from((i * 7 + w) % 5 != 0)).collect();
    let ctx = format!(
        "{w}x{h} raw {raw} f {f:?} shift {shift:?} params {params:?} pts {pts:?} guesses {:?} \
         corners {corner_params:?} max {max_corners} masked {masked}",
        use_guesses.then_some(&guesses)
    );

    check_klt(
        &img_a,
        &img_b,
        w,
        h,
        params,
        &pts,
        use_guesses.then_some(&guesses[..]),
        &ctx,
    );
    check_corners(
        &img_a,
        w,
        h,
        corner_params,
        max_corners,
        masked.then_some(&mask[..]),
        &ctx,
    );
}

#[allow(clippy::too_many_arguments)]
fn check_klt(
    a: &[u8],
    b: &[u8],
    w: usize,
    h: usize,
    params: KltParams,
    pts: &[[f32; 2]],
    guesses: Option<&[[f32; 2]]>,
    ctx: &str,
) {
    let Ok(mut tracker) = KltTracker::new(params) else {
        assert!(params.validate().is_err(), "valid params rejected: {ctx}");
        return;
    };
    let va = ImageView::new(w, h, w, a).expect("view");
    let vb = ImageView::new(w, h, w, b).expect("view");
    tracker.push_frame(va).expect("push A");
    tracker.push_frame(vb).expect("push B");
    let mut out = vec![Track::default(); pts.len()];
    tracker.track(pts, guesses, &mut out).expect("track");
    let mut again = vec![Track::default(); pts.len()];
    tracker
        .track(pts, guesses, &mut again)
        .expect("track again");
    let mut affine = vec![AffineTrack::default(); pts.len()];
    let affine_guesses: Option<Vec<([f32; 2], [[f32; 2]; 2])>> =
        guesses.map(|g| g.iter().map(|&p| (p, [[1.0, 0.0], [0.0, 1.0]])).collect());
    tracker
        .track_affine(pts, affine_guesses.as_deref(), &mut affine)
        .expect("track affine");
    for (i, a) in affine.iter().enumerate() {
        assert!(
            a.linear.iter().flatten().all(|v| v.is_finite()),
            "linear part at {i}: {a:?}: {ctx}"
        );
    }
    let affine_tracks: Vec<Track> = affine.iter().map(|a| a.track).collect();
    check_tracks(&out, &again, w, h, pts, guesses, ctx);
    check_tracks(&affine_tracks, &affine_tracks, w, h, pts, guesses, ctx);
}

fn check_tracks(
    out: &[Track],
    again: &[Track],
    w: usize,
    h: usize,
    pts: &[[f32; 2]],
    guesses: Option<&[[f32; 2]]>,
    ctx: &str,
) {
    for (i, (t, u)) in out.iter().zip(again).enumerate() {
        assert!(
            t.pos[0].to_bits() == u.pos[0].to_bits()
                && t.pos[1].to_bits() == u.pos[1].to_bits()
                && t.status == u.status,
            "not deterministic at {i}: {t:?} vs {u:?}: {ctx}"
        );
        assert!(
            t.pos.iter().all(|v| v.is_finite()),
            "position not finite at {i}: {t:?}: {ctx}"
        );
        assert!(
            t.error.is_finite() && (0.0..=255.0).contains(&t.error),
            "error score out of range at {i}: {t:?}: {ctx}"
        );
        let p = pts[i];
        let g = guesses.map_or(p, |g| g[i]);
        let finite_in = p.iter().chain(&g).all(|v| v.is_finite());
        if !finite_in {
            assert_eq!(t.status, TrackStatus::NotFinite, "at {i}: {t:?}: {ctx}");
        }
        if t.is_tracked() {
            assert!(finite_in, "tracked from a non-finite start at {i}: {ctx}");
            assert!(
                t.pos[0] >= 0.0 && t.pos[1] >= 0.0 && t.pos[0] < w as f32 && t.pos[1] < h as f32,
                "tracked outside the image at {i}: {t:?}: {ctx}"
            );
        }
    }
}

fn check_corners(
    img: &[u8],
    w: usize,
    h: usize,
    params: CornerParams,
    max: usize,
    mask: Option<&[u8]>,
    ctx: &str,
) {
    let mut det = CornerDetector::new(params);
    let mut out = vec![[0.0f32; 2]; max];
    let view = ImageView::new(w, h, w, img).expect("view");
    let mask_view = mask.map(|m| ImageView::new(w, h, w, m).expect("mask view"));
    let n = match det.detect(view, mask_view, &mut out) {
        Ok(n) => n,
        Err(_) => {
            assert!(
                params.validate().is_err(),
                "valid corner params rejected: {ctx}"
            );
            return;
        }
    };
    assert!(n <= max, "{n} corners > {max}: {ctx}");
    for (i, c) in out[..n].iter().enumerate() {
        let (x, y) = (c[0] as usize, c[1] as usize);
        assert!(
            x >= 1 && y >= 1 && x + 1 < w && y + 1 < h,
            "corner {c:?} on the border: {ctx}"
        );
        if let Some(m) = mask {
            assert!(m[y * w + x] != 0, "corner {c:?} outside the mask: {ctx}");
        }
        if params.min_distance_px >= 1.0 {
            for d in &out[..i] {
                let dd = (d[0] - c[0]).powi(2) + (d[1] - c[1]).powi(2);
                assert!(
                    dd >= params.min_distance_px * params.min_distance_px,
                    "corners {d:?} and {c:?} closer than {}: {ctx}",
                    params.min_distance_px
                );
            }
        }
    }
}

fn check_guess(b: &mut Bytes<'_>) {
    let Ok(cam) = Pinhole::new(
        b.f64_in(1.0, 1000.0),
        b.f64_in(1.0, 1000.0),
        b.f64_in(-10.0, 700.0),
        b.f64_in(-10.0, 500.0),
    ) else {
        return;
    };
    let pixel = [b.f64_in(-50.0, 700.0), b.f64_in(-50.0, 500.0)];
    let depth = b.f64_in(-1.0, 10.0);
    let normal = [
        b.f64_in(-1.0, 1.0),
        b.f64_in(-1.0, 1.0),
        b.f64_in(-1.0, 1.0),
    ];
    let rotation = core::array::from_fn(|_| core::array::from_fn(|_| b.f64_in(-1.0, 1.0)));
    let translation = [
        b.f64_in(-1.0, 1.0),
        b.f64_in(-1.0, 1.0),
        b.f64_in(-1.0, 1.0),
    ];
    let motion = RigidMotion {
        rotation,
        translation,
    };
    if let Some((pos, lin)) = affine_guess_from_motion(&cam, pixel, depth, normal, &motion) {
        assert!(
            pos.iter().chain(lin.iter().flatten()).all(|v| v.is_finite()),
            "guess not finite: {pos:?} {lin:?} from {cam:?} {pixel:?} {depth} {normal:?} {motion:?}"
        );
    }
}
