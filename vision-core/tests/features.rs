//! The feature set keeps its target size with stable, never reused ids, and replenishes away
//! from live features and outside the caller's mask.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::HashSet;

use vision_core::corners::CornerParams;
use vision_core::features::FeatureSet;
use vision_core::image::ImageView;
use vision_core::klt::{KltParams, KltTracker};

#[test]
fn ids_are_stable_and_replenishment_respects_distance_and_mask() {
    let (w, h) = (320, 240);
    let base = common::texture(w, h, 31);
    let params = CornerParams {
        quality_level: 0.01,
        min_distance_px: 9.0,
        ..CornerParams::default()
    };
    let mut set = FeatureSet::new(150, params);
    let mut tracker = KltTracker::new(KltParams::default()).unwrap();
    // The left quarter is never allowed.
    let mask: Vec<u8> = (0..w * h).map(|i| u8::from(i % w >= w / 4)).collect();
    let mask_view = ImageView::new(w, h, w, &mask).unwrap();
    let mut seen: HashSet<u64> = HashSet::new();
    let mut max_id = None;
    for i in 0..6 {
        // Drift right by 3 px per frame; from frame 3 on the top half goes flat (features die).
        let warp = common::Warp::rigid(0.0, [3.0 * i as f64, 0.0], 160.0, 120.0);
        let mut img = common::to_u8(&common::warp_image(&base, w, h, &warp));
        if i >= 3 {
            img[..w * h / 2].fill(90);
        }
        let view = ImageView::new(w, h, w, &img).unwrap();
        tracker.push_frame(view).unwrap();
        let before: Vec<(u64, [f32; 2])> = set.features().iter().map(|f| (f.id, f.pos)).collect();
        if i > 0 {
            set.track(&tracker, None).unwrap();
            // Survivors keep their id and moved by about the drift (except where the image just
            // went flat: KLT cannot know, its template is from the textured frame).
            for f in set.features() {
                let (_, p) = before
                    .iter()
                    .find(|(id, _)| *id == f.id)
                    .expect("survivor was there");
                if i == 3 && p[1] < (h / 2) as f32 + 12.0 {
                    continue;
                }
                // Windows over the border see made-up (clamped) pixels of the warped image.
                let inside =
                    p[0] > 20.0 && p[1] > 20.0 && p[0] < w as f32 - 20.0 && p[1] < h as f32 - 20.0;
                if !inside {
                    continue;
                }
                assert!(
                    (f.pos[0] - p[0] - 3.0).abs() < 0.2 && (f.pos[1] - p[1]).abs() < 0.2,
                    "{f:?}"
                );
            }
        }
        let survivors: Vec<[f32; 2]> = set.features().iter().map(|f| f.pos).collect();
        let added = set.replenish(view, Some(mask_view)).unwrap();
        assert!(set.features().len() <= set.target());
        let new = &set.features()[set.features().len() - added..];
        for f in new {
            assert!(seen.insert(f.id), "id {} reused", f.id);
            assert!(max_id.is_none_or(|m| f.id > m), "ids not increasing");
            max_id = Some(f.id);
            assert_eq!(f.age, 0);
            assert!(
                f.pos[0] >= (w / 4) as f32,
                "new feature {f:?} inside the masked-out area"
            );
            for s in &survivors {
                let d2 = (s[0] - f.pos[0]).powi(2) + (s[1] - f.pos[1]).powi(2);
                assert!(
                    d2 >= 81.0,
                    "new feature {f:?} too close to a live one at {s:?}"
                );
            }
        }
        if i == 0 {
            assert_eq!(set.features().len(), 150);
        }
        if i >= 4 {
            // The flat top half holds no features; the set refilled from the bottom half.
            assert!(set
                .features()
                .iter()
                .all(|f| f.pos[1] >= (h / 2) as f32 - 12.0));
            assert!(set.features().len() > 100);
        }
    }
}
