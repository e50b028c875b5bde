//! Steady state allocates nothing: after the first frames, tracking, detection, the feature set
//! and fixation-based segmentation run without a single heap allocation, and so does
//! Felzenszwalb segmentation and grid or graph max-flow once their buffers have seen the size (a
//! counting global allocator proves it). The pixel motion model never allocates at all: its
//! buffers are the caller's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};
use std::alloc::System;

use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::features::FeatureSet;
use vision_core::felzenszwalb::{Felzenszwalb, FelzenszwalbParams};
use vision_core::fixation::{EdgeMap, EdgeParams, FixationParams, FixationSegmenter};
use vision_core::image::{ImageView, ImageViewMut};
use vision_core::klt::{KltParams, KltTracker, Track};
use vision_core::maxflow::{Connectivity, Grid, GridMaxFlow, MaxFlow, Pairwise};
use vision_core::pixel_model::{buffer_len, Channels, Phase, PixelModel, PixelModelParams};
use vision_core::templates::{MotionParams, MotionSegmenter};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn main() {
    tracking_detection_and_feature_set_allocate_nothing_per_frame();
    felzenszwalb_allocates_nothing_once_sized();
    fixation_segmentation_allocates_nothing_per_frame();
    pixel_model_allocates_nothing();
    maxflow_allocates_nothing_once_sized();
    motion_segmentation_allocates_nothing_per_frame();
    println!("alloc_free: ok");
}

fn tracking_detection_and_feature_set_allocate_nothing_per_frame() {
    let (w, h) = (320, 240);
    let base = common::texture(w, h, 21);
    // A slowly drifting, rotating sequence so that features move, get lost and are replenished.
    let frames: Vec<Vec<u8>> = (0..8)
        .map(|i| {
            let warp = common::Warp::rigid(
                0.4 * i as f64,
                [1.7 * i as f64, -0.9 * i as f64],
                160.0,
                120.0,
            );
            common::to_u8(&common::warp_image(&base, w, h, &warp))
        })
        .collect();
    let params = KltParams {
        fb_max_px: Some(1.0),
        ..KltParams::default()
    };
    let mut tracker = KltTracker::new(params).unwrap();
    let mut set = FeatureSet::new(300, CornerParams::default());
    let mut detector = CornerDetector::new(CornerParams {
        min_distance_px: 5.0,
        ..CornerParams::default()
    });
    let mut corners = vec![[0.0f32; 2]; 500];
    let mut tracks = vec![Track::default(); 500];
    let mut guesses = vec![[0.0f32; 2]; 300];
    let mut per_frame = Vec::with_capacity(frames.len());
    for (i, f) in frames.iter().enumerate() {
        let view = ImageView::new(w, h, w, f).unwrap();
        let region = Region::new(GLOBAL);
        tracker.push_frame(view).unwrap();
        if i > 0 {
            let n = set.features().len();
            for (g, f) in guesses.iter_mut().zip(set.features()) {
                *g = [f.pos[0] + 1.7, f.pos[1] - 0.9];
            }
            set.track(&tracker, Some(&guesses[..n])).unwrap();
            let k = detector.detect(view, None, &mut corners).unwrap();
            tracker
                .track(&corners[..k], None, &mut tracks[..k])
                .unwrap();
        }
        set.replenish(view, None).unwrap();
        let stats = region.change();
        per_frame.push(stats.allocations + stats.reallocations);
    }
    // Frames 0 and 1 size the buffers (two pyramids, detector scratch); after that: nothing.
    assert!(per_frame[0] > 0, "the counter counts: {per_frame:?}");
    assert!(
        per_frame[2..].iter().all(|&n| n == 0),
        "allocations per frame: {per_frame:?}"
    );
    assert!(set.features().len() > 200);
    println!("allocations per frame: {per_frame:?}");
}

fn felzenszwalb_allocates_nothing_once_sized() {
    let (w, h) = (160, 120);
    let frames: Vec<Vec<[u8; 3]>> = (0..4)
        .map(|i| {
            let g = common::to_u8(&common::texture(w, h, 30 + i));
            g.iter().map(|&v| [v, v / 2, 255 - v]).collect()
        })
        .collect();
    let mut seg = Felzenszwalb::new(FelzenszwalbParams::default());
    let mut labels = Vec::new();
    let mut per_frame = Vec::with_capacity(frames.len() + 1);
    for f in &frames {
        let region = Region::new(GLOBAL);
        seg.segment_rgb(ImageView::new(w, h, w, f).unwrap(), &mut labels)
            .unwrap();
        let stats = region.change();
        per_frame.push(stats.allocations + stats.reallocations);
    }
    // A smaller window of the last frame fits the buffers too.
    let region = Region::new(GLOBAL);
    let n = seg
        .segment_rgb(
            ImageView::new(w / 2, h / 2, w, &frames[3]).unwrap(),
            &mut labels,
        )
        .unwrap();
    let stats = region.change();
    per_frame.push(stats.allocations + stats.reallocations);
    assert!(per_frame[0] > 0, "the counter counts: {per_frame:?}");
    assert!(
        per_frame[1..].iter().all(|&n| n == 0),
        "felzenszwalb allocations per call: {per_frame:?}"
    );
    assert!(n > 1);
    println!("felzenszwalb allocations per call: {per_frame:?}");
}

fn fixation_segmentation_allocates_nothing_per_frame() {
    let (w, h) = (200, 150);
    // A disc moving across a textured background, 20 fixation points on and around it.
    let texture = common::to_u8(&common::texture(w, h, 5));
    let frames: Vec<Vec<[u8; 3]>> = (0..5)
        .map(|i| {
            let cx = 70.0 + 8.0 * i as f32;
            (0..w * h)
                .map(|j| {
                    let (x, y) = ((j % w) as f32, (j / w) as f32);
                    if (x - cx).powi(2) + (y - 75.0).powi(2) < 40.0 * 40.0 {
                        [200, 60, 50]
                    } else {
                        let t = texture[j];
                        [t, t / 2 + 60, 120]
                    }
                })
                .collect()
        })
        .collect();
    let fixations: Vec<[f32; 2]> = (0..20)
        .map(|k| {
            let a = k as f32 * 0.9;
            [100.0 + 30.0 * a.cos(), 75.0 + 30.0 * a.sin()]
        })
        .collect();
    let params = EdgeParams::default();
    let mut edges = EdgeMap::new();
    let mut segmenter = FixationSegmenter::new(FixationParams::default()).unwrap();
    let mut mask = vec![0u8; w * h];
    let mut per_frame = Vec::with_capacity(frames.len());
    for f in &frames {
        let region = Region::new(GLOBAL);
        edges
            .update(ImageView::new(w, h, w, f).unwrap(), &params)
            .unwrap();
        segmenter
            .segment_union(
                &edges,
                &fixations,
                ImageViewMut::new(w, h, w, &mut mask).unwrap(),
            )
            .unwrap();
        segmenter
            .segment(
                &edges,
                fixations[0],
                ImageViewMut::new(w, h, w, &mut mask).unwrap(),
            )
            .unwrap();
        let stats = region.change();
        per_frame.push(stats.allocations + stats.reallocations);
    }
    // The first frame sizes the edge map and the polar buffers; after that: nothing.
    assert!(per_frame[0] > 0, "the counter counts: {per_frame:?}");
    assert!(
        per_frame[1..].iter().all(|&n| n == 0),
        "allocations per frame: {per_frame:?}"
    );
    assert!(mask.contains(&1));
    println!("fixation allocations per frame: {per_frame:?}");
}

fn pixel_model_allocates_nothing() {
    let (w, h) = (160, 120);
    let params = PixelModelParams::default();
    let n_learn = usize::from(params.n_learn);
    // Noise frames, then a block moving right by 6 px a frame.
    let frames: Vec<Vec<u8>> = (0..n_learn + 4)
        .map(|i| {
            let noise = common::to_u8(&common::texture(w, h, 40 + i as u64));
            (0..w * h)
                .map(|j| {
                    let (x, y) = (j % w, j / w);
                    let bx = 20 + 6 * i.saturating_sub(n_learn);
                    if i >= n_learn && (bx..bx + 30).contains(&x) && (40..80).contains(&y) {
                        250
                    } else {
                        100 + noise[j] / 32
                    }
                })
                .collect()
        })
        .collect();
    let rgb: Vec<Vec<[u8; 3]>> = frames
        .iter()
        .map(|f| f.iter().map(|&v| [v, v / 2, 255 - v]).collect())
        .collect();
    let mut out = vec![0u8; w * h];
    let mut per_frame = Vec::with_capacity(2 * frames.len());
    for channels in [Channels::Gray, Channels::Rgb] {
        let n = buffer_len(w, h, channels).unwrap();
        let (mut mean, mut model) = (vec![0u8; n], vec![0u32; n]);
        let mut pm =
            PixelModel::new(w, h, channels, params, &mut mean[..], &mut model[..]).unwrap();
        let mut detected = 0;
        for (f, c) in frames.iter().zip(&rgb) {
            let dst = ImageViewMut::new(w, h, w, &mut out).unwrap();
            let region = Region::new(GLOBAL);
            let phase = match channels {
                Channels::Gray => pm.update(ImageView::new(w, h, w, f).unwrap(), dst),
                Channels::Rgb => pm.update_rgb(ImageView::new(w, h, w, c).unwrap(), dst),
            }
            .unwrap();
            let stats = region.change();
            per_frame.push(stats.allocations + stats.reallocations);
            if let Phase::Detecting { moving_pixels } = phase {
                assert!(moving_pixels > 0, "{channels}: the block moves");
                detected += 1;
            }
        }
        assert_eq!(detected, 4, "{channels}");
    }
    assert!(
        per_frame.iter().all(|&n| n == 0),
        "pixel model allocations per frame: {per_frame:?}"
    );
    println!("pixel model allocations per frame: {per_frame:?}");
}

fn maxflow_allocates_nothing_once_sized() {
    let (w, h) = (96, 64);
    let n = w * h;
    let frames: Vec<(Vec<i32>, Vec<i32>)> = (0..4u64)
        .map(|f| {
            let g = common::to_u8(&common::texture(w, h, 40 + f));
            let source = g.iter().map(|&v| i32::from(v) / 4).collect();
            let sink = g.iter().map(|&v| i32::from(255 - v) / 4).collect();
            (source, sink)
        })
        .collect();
    let mut grid_solver = GridMaxFlow::new();
    let mut graph = MaxFlow::new();
    let mut labels = vec![0u8; n];
    let mut per_frame = Vec::with_capacity(frames.len());
    for (i, (source, sink)) in frames.iter().enumerate() {
        let connectivity = if i % 2 == 0 {
            Connectivity::Four
        } else {
            Connectivity::Eight
        };
        let region = Region::new(GLOBAL);
        let grid = Grid {
            width: w,
            height: h,
            connectivity,
            source,
            sink,
            pairwise: Pairwise::Constant(12),
        };
        let flow = grid_solver.solve_grid(&grid, &mut labels).unwrap();
        // The same 4-connected graph edge by edge, into a reused MaxFlow.
        graph.reset(n).unwrap();
        for p in 0..n {
            graph.add_tweights(p, source[p], sink[p]).unwrap();
            if p % w + 1 < w {
                graph.add_edge(p, p + 1, 12, 12).unwrap();
            }
            if p + w < n {
                graph.add_edge(p, p + w, 12, 12).unwrap();
            }
        }
        let graph_flow = graph.solve();
        graph.labels(&mut labels).unwrap();
        let stats = region.change();
        if connectivity == Connectivity::Four {
            assert_eq!(graph_flow, flow);
        }
        per_frame.push(stats.allocations + stats.reallocations);
    }
    assert!(per_frame[0] > 0, "the counter counts: {per_frame:?}");
    // Frame 1 is the first 8-connected one: the arc buffer grows once.
    assert!(
        per_frame[2..].iter().all(|&n| n == 0),
        "maxflow allocates once sized: {per_frame:?}"
    );
}

/// Paper 001's segmenter: once its template exists, a frame (motion, tracking, accumulation,
/// max-flow) allocates nothing. Creating a template allocates its buffers, once.
fn motion_segmentation_allocates_nothing_per_frame() {
    let (w, h, side) = (96usize, 72usize, 20usize);
    let background = common::to_u8(&common::texture(w, h, 7));
    let frames: Vec<Vec<[u8; 3]>> = (0..40usize)
        .map(|k| {
            // Still while the noise is learned, then 2 px a frame to the right.
            let x0 = 10 + 2 * k.saturating_sub(12);
            (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    let v = if (x0..x0 + side).contains(&x) && (26..26 + side).contains(&y) {
                        if ((x - x0) / 4 + (y - 26) / 4) % 2 == 0 {
                            60
                        } else {
                            200
                        }
                    } else {
                        90 + background[i] / 8
                    };
                    let v = v + ((i * 7 + k * 13) % 3) as u8;
                    [v, v / 2 + 40, 255 - v]
                })
                .collect()
        })
        .collect();
    let params = MotionParams {
        t_manip: 100,
        t_motion: 40,
        ..MotionParams::for_image(w, h)
    };
    let mut seg = MotionSegmenter::new(params).unwrap();
    let mut measured = 0;
    for (k, f) in frames.iter().enumerate() {
        let view = ImageView::new(w, h, w, f).unwrap();
        if k < 20 {
            seg.push(view).unwrap();
            continue;
        }
        let region = Region::new(GLOBAL);
        let report = seg.push(view).unwrap();
        let stats = region.change();
        assert!(report.created.is_none(), "frame {k}: {report:?}");
        assert_eq!(
            stats.allocations + stats.reallocations,
            0,
            "motion segmentation frame {k}: {stats:?}"
        );
        measured += 1;
    }
    assert_eq!(seg.template_count(), 1);
    assert!(measured >= 15);
}
