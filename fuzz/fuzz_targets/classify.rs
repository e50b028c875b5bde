//! Paper 002's interaction side on arbitrary input: masks (up to 40×40) thinned to skeletons
//! and modelled, joint estimates anywhere (NaN included), feature tracks of one push (up to 30
//! features over up to 25 frames, lost at random) observed and grouped, and label images for the
//! interior region.
//!
//! Invariants:
//! - `SkeletonModel`: one junction, branch and direction per end point; each branch starts at
//!   its end point and lies on the skeleton; directions are unit or zero; revolute joints never
//!   exceed the finite estimates marked, extremities never exceed the end points;
//! - `cluster_features`: one dense label per feature; when some group has two or more members,
//!   every group does;
//! - `PushObserver::finish`: moving groups are disjoint, within the features, each at least
//!   `min_moving_group` large, and share no feature with the still ones;
//! - `interior_region`: `None` or a `w × h` 0/1 mask.

#![no_main]

use ipercept_fuzz::Bytes;
use libfuzzer_sys::fuzz_target;
use vision_core::classify::{
    cluster_features, interior_region, ClusterParams, PushObserver, SkeletonModel,
};
use vision_core::image::ImageView;
use vision_core::shape::Skeletonizer;

const MAX_SIDE: usize = 40;
const MAX_FEATURES: usize = 30;
const MAX_FRAMES: usize = 25;

fuzz_target!(|data: &[u8]| run(data));

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    skeleton_model(&mut b);
    push_observer(&mut b);
    region(&mut b);
}

fn skeleton_model(b: &mut Bytes<'_>) {
    let (w, h) = (
        1 + b.below_or_eq(MAX_SIDE - 1),
        1 + b.below_or_eq(MAX_SIDE - 1),
    );
    // Blocks of random rectangles: shapes with branches, holes and one-pixel parts.
    let mut mask = vec![0u8; w * h];
    for _ in 0..b.below_or_eq(6) {
        let (x0, y0) = (b.below_or_eq(w - 1), b.below_or_eq(h - 1));
        let (x1, y1) = (
            (x0 + b.below_or_eq(w)).min(w),
            (y0 + b.below_or_eq(h)).min(h),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                mask[y * w + x] = 1;
            }
        }
    }
    let Ok(skel) = Skeletonizer::new().skeletonize(ImageView::new(w, h, w, &mask).unwrap()) else {
        return;
    };
    let mut model = SkeletonModel::new(skel.view());
    let n = model.ends.len();
    assert_eq!(model.end_junction.len(), n);
    assert_eq!(model.branches.len(), n);
    assert_eq!(model.end_direction.len(), n);
    for (e, branch) in model.branches.iter().enumerate() {
        assert_eq!(
            branch.first(),
            Some(&model.ends[e]),
            "a branch starts at its end point"
        );
        assert!(branch
            .iter()
            .all(|p| skel.get(p[0], p[1]).is_some_and(|v| v != 0)));
        let d = model.end_direction[e];
        let norm = d[0].hypot(d[1]);
        assert!(norm == 0.0 || (norm - 1.0).abs() < 1e-9, "{d:?}");
        if let Some(k) = model.end_junction[e] {
            assert!(k < model.junctions.len());
        }
    }
    let mut marked = 0;
    for _ in 0..b.below_or_eq(8) {
        let j = [b.f64_in(-10.0, 50.0), b.f64_in(-10.0, 50.0)];
        let finite = j[0].is_finite() && j[1].is_finite();
        assert_eq!(model.mark_revolute(j).is_some(), finite);
        marked += usize::from(finite);
    }
    assert!(model.revolute_joints() <= marked);
    assert!(model.extremities() <= n);
}

fn push_observer(b: &mut Bytes<'_>) {
    let n = b.below_or_eq(MAX_FEATURES);
    let frames = b.below_or_eq(MAX_FRAMES);
    let params = ClusterParams {
        window_frames: 1 + b.below_or_eq(6),
        distance_px: b.tame(0.0, 60.0),
        motion_px: b.tame(0.0, 5.0),
        moving_px: b.tame(0.0, 5.0),
        min_moving_group: b.below_or_eq(5),
    };
    let mut pos: Vec<Option<[f64; 2]>> = (0..n)
        .map(|_| Some([b.f64_in(0.0, 640.0), b.f64_in(0.0, 480.0)]))
        .collect();
    let velocity: Vec<[f64; 2]> = (0..n)
        .map(|_| [b.f64_in(-8.0, 8.0), b.f64_in(-8.0, 8.0)])
        .collect();
    let mut obs = PushObserver::new(&pos, params);
    for _ in 0..frames {
        for (p, v) in pos.iter_mut().zip(&velocity) {
            if b.u8() < 8 {
                *p = None;
            }
            if let Some(q) = p {
                *q = [q[0] + v[0], q[1] + v[1]];
            }
        }
        obs.push(&pos);
    }
    let m = obs.finish();
    let mut seen = vec![false; n];
    for g in &m.moving_groups {
        assert!(g.len() >= params.min_moving_group.max(2));
        for &i in g {
            assert!(i < n && !seen[i], "groups are disjoint");
            seen[i] = true;
        }
    }
    assert!(m.still.iter().all(|&i| i < n && !seen[i]));

    let points: Vec<[f64; 2]> = (0..n)
        .map(|_| [b.f64_in(0.0, 99.0), b.f64_in(0.0, 99.0)])
        .collect();
    let labels = cluster_features(&points, &velocity, &params);
    assert_eq!(labels.len(), n);
    let g = labels.iter().copied().max().map_or(0, |g| g + 1);
    let mut count = vec![0usize; g];
    for &l in &labels {
        count[l] += 1;
    }
    assert!(count.iter().all(|&c| c > 0), "dense labels");
    if count.iter().any(|&c| c >= 2) {
        assert!(count.iter().all(|&c| c >= 2), "{count:?}");
    }
}

fn region(b: &mut Bytes<'_>) {
    let (w, h) = (b.below_or_eq(MAX_SIDE), b.below_or_eq(MAX_SIDE));
    let labels: Vec<u32> = (0..w * h).map(|_| u32::from(b.u8() % 5)).collect();
    if let Some(m) = interior_region(&labels, w, h) {
        assert_eq!(m.len(), w * h);
        assert!(m.iter().all(|&v| v <= 1) && m.contains(&1));
    }
}
