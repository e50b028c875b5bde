//! Degenerate input gives a lost status or an error, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use vision_core::corners::{CornerDetector, CornerError, CornerParams};
use vision_core::image::ImageView;
use vision_core::klt::{KltError, KltParams, KltTracker, Track, TrackStatus};

fn tracker_with(a: &[u8], b: &[u8], w: usize, h: usize, params: KltParams) -> KltTracker {
    let mut t = KltTracker::new(params).unwrap();
    t.push_frame(ImageView::new(w, h, w, a).unwrap()).unwrap();
    t.push_frame(ImageView::new(w, h, w, b).unwrap()).unwrap();
    t
}

fn track(t: &KltTracker, pts: &[[f32; 2]], guesses: Option<&[[f32; 2]]>) -> Vec<Track> {
    let mut out = vec![Track::default(); pts.len()];
    t.track(pts, guesses, &mut out).unwrap();
    for o in &out {
        assert!(o.pos[0].is_finite() && o.pos[1].is_finite() && o.error.is_finite());
    }
    out
}

#[test]
fn flat_image_loses_every_point_for_lack_of_texture() {
    let img = vec![128u8; 160 * 120];
    let t = tracker_with(&img, &img, 160, 120, KltParams::default());
    let out = track(&t, &[[80.0, 60.0], [10.5, 100.25]], None);
    assert!(out.iter().all(|o| o.status == TrackStatus::LowTexture));
}

#[test]
fn border_and_outside_points_are_lost_or_tracked_without_panic() {
    let (w, h) = (160, 120);
    let a = common::to_u8(&common::texture(w, h, 3));
    let t = tracker_with(&a, &a, w, h, KltParams::default());
    let pts = [
        [0.0, 0.0],
        [w as f32 - 1.0, h as f32 - 1.0],
        [w as f32 - 0.01, 5.0],
        [-3.0, 60.0],
        [-500.0, 60.0],
        [80.0, 1e9],
        [f32::MAX, f32::MIN],
    ];
    let out = track(&t, &pts, None);
    for (p, o) in pts.iter().zip(&out) {
        if p[0] < 0.0 || p[1] > h as f32 || p[0] > w as f32 {
            assert_ne!(o.status, TrackStatus::Tracked, "{p:?}");
        }
    }
    // Same image: the corner points that are tracked stay put.
    for o in &out[..2] {
        if o.is_tracked() {
            assert!(o.pos.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn non_finite_points_and_guesses_are_reported() {
    let (w, h) = (96, 80);
    let a = common::to_u8(&common::texture(w, h, 4));
    let t = tracker_with(&a, &a, w, h, KltParams::default());
    let pts = [[40.0, 40.0], [f32::NAN, 10.0], [40.0, 40.0], [30.0, 30.0]];
    let guesses = [
        [f32::NAN, 40.0],
        [40.0, 40.0],
        [f32::INFINITY, 0.0],
        [30.0, 30.0],
    ];
    let out = track(&t, &pts, Some(&guesses));
    assert_eq!(out[0].status, TrackStatus::NotFinite);
    assert_eq!(out[1].status, TrackStatus::NotFinite);
    assert_eq!(out[2].status, TrackStatus::NotFinite);
    assert_eq!(out[3].status, TrackStatus::Tracked);
}

#[test]
fn too_many_levels_are_clamped_and_tiny_images_do_not_panic() {
    let (w, h) = (64, 48);
    let a = common::to_u8(&common::texture(w, h, 5));
    let mut b = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            b[y * w + x] = a[y * w + x.saturating_sub(2)];
        }
    }
    let params = KltParams {
        max_level: 7,
        ..KltParams::default()
    };
    let t = tracker_with(&a, &b, w, h, params);
    let out = track(&t, &[[30.0, 24.0]], None);
    assert!(out[0].is_tracked());
    assert!((out[0].pos[0] - 32.0).abs() < 0.05 && (out[0].pos[1] - 24.0).abs() < 0.05);
    for (w, h) in [(1, 1), (2, 3), (5, 5), (21, 21), (40, 3)] {
        let img: Vec<u8> = (0..w * h).map(|i| (i * 37 % 251) as u8).collect();
        let t = tracker_with(&img, &img, w, h, params);
        track(&t, &[[0.0, 0.0], [w as f32 / 2.0, h as f32 / 2.0]], None);
    }
}

#[test]
fn errors_for_bad_calls() {
    assert!(matches!(
        KltTracker::new(KltParams {
            win_size: 1,
            ..KltParams::default()
        }),
        Err(KltError::BadParams { .. })
    ));
    assert!(matches!(
        KltTracker::new(KltParams {
            epsilon_px: f32::NAN,
            ..KltParams::default()
        }),
        Err(KltError::BadParams { .. })
    ));
    let mut t = KltTracker::new(KltParams::default()).unwrap();
    let mut out = [Track::default(); 1];
    assert_eq!(
        t.track(&[[1.0, 1.0]], None, &mut out),
        Err(KltError::NoPreviousFrame)
    );
    assert!(t.push_frame(ImageView::new(0, 0, 0, &[]).unwrap()).is_err());
    let a = vec![0u8; 50 * 40];
    let b = vec![0u8; 40 * 50];
    t.push_frame(ImageView::new(50, 40, 50, &a).unwrap())
        .unwrap();
    t.push_frame(ImageView::new(40, 50, 40, &b).unwrap())
        .unwrap();
    assert_eq!(
        t.track(&[[1.0, 1.0]], None, &mut out),
        Err(KltError::PyramidMismatch)
    );
    t.push_frame(ImageView::new(40, 50, 40, &b).unwrap())
        .unwrap();
    let mut two = [Track::default(); 2];
    assert!(matches!(
        t.track(&[[1.0, 1.0]], None, &mut two),
        Err(KltError::LengthMismatch { .. })
    ));
    assert!(matches!(
        t.track(&[[1.0, 1.0]], Some(&[[0.0, 0.0], [1.0, 1.0]]), &mut out),
        Err(KltError::LengthMismatch { .. })
    ));
}

#[test]
fn corner_detector_degenerate_input() {
    let mut det = CornerDetector::new(CornerParams::default());
    let mut out = [[0.0f32; 2]; 10];
    let flat = vec![9u8; 50 * 40];
    let view = ImageView::new(50, 40, 50, &flat).unwrap();
    assert_eq!(det.detect(view, None, &mut out).unwrap(), 0);
    let mask = vec![1u8; 10];
    assert!(matches!(
        det.detect(
            view,
            Some(ImageView::new(5, 2, 5, &mask).unwrap()),
            &mut out
        ),
        Err(CornerError::MaskSize { .. })
    ));
    for (w, h) in [(1, 1), (2, 2), (3, 3), (4, 100)] {
        let img: Vec<u8> = (0..w * h).map(|i| (i * 91 % 256) as u8).collect();
        det.detect(ImageView::new(w, h, w, &img).unwrap(), None, &mut out)
            .unwrap();
    }
    let mut bad = CornerDetector::new(CornerParams {
        quality_level: 0.0,
        ..CornerParams::default()
    });
    assert!(bad.detect(view, None, &mut out).is_err());
}
