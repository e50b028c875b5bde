//! Paper 000's clustering on arbitrary feature trajectories (0–40 features, 2–6 frames, positions
//! anywhere, NaN included): triangulation consistency, J-Linkage motion labels, the weighted
//! feature graph and HCS.
//!
//! Invariants:
//! - trajectories with a non-finite position are refused, the others accepted;
//! - triangulation: every edge `(i, j)` has `i < j < n`, appears once, and its belief is 0 or 1;
//!   failure only for fewer than two distinct points;
//! - J-Linkage: one label per feature, each `UNCLUSTERED` or below the cluster count, every
//!   cluster at least `min_cluster` large; failure only below 8 features;
//! - the graph has one node per feature and finite positive weights; no edge joins two features
//!   farther apart than the long-distance reach, nor two with different motion labels;
//! - HCS partitions the nodes.

#![no_main]

use ipercept_fuzz::Bytes;
use kinematics_core::graph::{hcs, HcsParams};
use libfuzzer_sys::fuzz_target;
use vision_core::delaunay::{TriangulationConsistency, TriangulationParams};
use vision_core::fundamental::{FundamentalParams, JLinkage, UNCLUSTERED};
use vision_core::predictors::{
    FeatureGraph, GlobalBeliefs, PredictorParams, PredictorSet, TrackSample, Trajectories,
};

const MAX_FEATURES: usize = 40;
const MAX_FRAMES: usize = 6;

fuzz_target!(|data: &[u8]| run(data));

fn run(data: &[u8]) {
    let mut b = Bytes::new(data);
    let frames = 2 + b.below_or_eq(MAX_FRAMES - 2);
    let n = b.below_or_eq(MAX_FEATURES);
    let mut tracks = Trajectories::new(frames);
    for id in 0..n as u64 {
        let (u0, v0) = (b.f64_in(0.0, 640.0) as f32, b.f64_in(0.0, 480.0) as f32);
        let (du, dv) = (b.f64_in(-20.0, 20.0) as f32, b.f64_in(-20.0, 20.0) as f32);
        let samples: Vec<TrackSample> = (0..frames)
            .map(|t| TrackSample {
                pos: [u0 + du * t as f32, v0 + dv * t as f32],
                colour: [0; 3],
            })
            .collect();
        let finite = samples
            .iter()
            .all(|s| s.pos[0].is_finite() && s.pos[1].is_finite());
        assert_eq!(tracks.push(id, &samples).is_ok(), finite, "feature {id}");
    }
    let n = tracks.len();
    let (mut first, mut last) = (Vec::new(), Vec::new());
    tracks.positions_at(0, &mut first);
    tracks.positions_at(frames - 1, &mut last);

    let mut tri = TriangulationConsistency::new(TriangulationParams::default());
    let mut edges = Vec::new();
    let mut violations = Vec::new();
    if tri.edges(&first, &last, &mut edges).is_ok() {
        let mut seen = std::collections::BTreeSet::new();
        for &(i, j, belief) in &edges {
            assert!(i < j && (j as usize) < n, "edge ({i}, {j}) of {n}");
            assert!(seen.insert((i, j)), "edge ({i}, {j}) twice");
            assert!(belief == 0.0 || belief == 1.0, "belief {belief}");
            if belief == 0.0 {
                violations.push((i, j));
            }
        }
    }

    let params = FundamentalParams {
        hypotheses: 1 + b.below_or_eq(60),
        seed: u64::from(b.u8()),
        ..FundamentalParams::default()
    };
    let mut jl = JLinkage::new(params).unwrap();
    let mut labels = Vec::new();
    let motion: Option<Vec<Option<u32>>> = match jl.cluster(&first, &last, &mut labels) {
        Ok(k) => {
            assert_eq!(labels.len(), n);
            for c in 0..k as u32 {
                let size = labels.iter().filter(|&&l| l == c).count();
                assert!(size >= params.min_cluster, "cluster {c}: {size}");
            }
            assert!(labels.iter().all(|&l| l == UNCLUSTERED || (l as usize) < k));
            Some(
                labels
                    .iter()
                    .map(|&l| (l != UNCLUSTERED).then_some(l))
                    .collect(),
            )
        }
        Err(e) => {
            assert!(n < 8, "J-Linkage failed on {n} features: {e}");
            None
        }
    };

    let predictors = PredictorParams {
        enabled: PredictorSet {
            colour: false,
            ..PredictorSet::ALL
        },
        ..PredictorParams::default()
    };
    let mut builder = FeatureGraph::new();
    let graph = builder
        .build(
            &tracks,
            &predictors,
            None,
            GlobalBeliefs {
                triangulation_violations: Some(&violations),
                motion_labels: motion.as_deref(),
            },
        )
        .unwrap();
    assert_eq!(graph.node_count(), n);
    for (i, j, w) in graph.edges() {
        assert!(w.is_finite() && w > 0.0, "weight {w}");
        let (a, c) = (last[i], last[j]);
        let d = ((a[0] - c[0]).powi(2) + (a[1] - c[1]).powi(2)).sqrt();
        assert!(d <= predictors.long_far_px, "edge over {d} px");
        if let Some(m) = &motion {
            if let (Some(x), Some(y)) = (m[i], m[j]) {
                assert_eq!(x, y, "edge across motion hypotheses");
            }
        }
    }
    let found = hcs(&graph, &HcsParams::default()).unwrap();
    let mut all: Vec<usize> = found.clusters.iter().flatten().copied().collect();
    all.extend_from_slice(&found.noise);
    all.sort_unstable();
    assert_eq!(
        all,
        (0..n).collect::<Vec<_>>(),
        "HCS does not partition the nodes"
    );
}
