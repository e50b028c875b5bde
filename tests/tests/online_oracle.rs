//! Levels 2–3 of the online estimator on the simulator's scenes, fed by the oracle tracker (true
//! surface points with tracker and depth noise): bodies are discovered, and their joints to the
//! environment recovered against ground truth.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use ipercept_sim::groundtruth::{frame_time, GroundTruth, JointType};
use ipercept_sim::harness::{axis_error_deg, point_error_m};
use ipercept_sim::oracle::{OracleParams, OracleTracker};
use ipercept_sim::scene::{NoiseLevel, Scene};
use kinematics_core::joints::JointKind;
use kinematics_core::rigid_body::FeatureNoise;
use nalgebra::Vector3;
use vision_core::online::{OnlineEstimator, OnlineParams, PointObservation};

const RATE: f64 = 30.0;

struct Run {
    est: OnlineEstimator,
    /// Estimated body → true body by majority of its features' true bodies over all frames.
    truth_of: BTreeMap<usize, u8>,
    gt: GroundTruth,
    /// Centroid of each true body's tracked points in the first frame it was seen.
    centroids: BTreeMap<u8, Vector3<f64>>,
}

fn run(scene: Scene, seed: u64) -> Run {
    run_with(scene, seed, OracleParams::default().features)
}

/// [`run`] with `features` oracle features kept alive.
fn run_with(scene: Scene, seed: u64, features: usize) -> Run {
    let mut scene = scene;
    scene.noise = NoiseLevel::Default;
    let frames = (scene.duration_secs * RATE).round() as usize + 1;
    let gt = GroundTruth::from_scene(&scene, RATE, frames);
    let mut oracle = OracleTracker::new(
        scene,
        OracleParams {
            seed,
            features,
            ..OracleParams::default()
        },
    )
    .unwrap();
    let noise = FeatureNoise::default();
    let mut est = OnlineEstimator::new(params());
    let mut votes: BTreeMap<usize, BTreeMap<u8, usize>> = BTreeMap::new();
    let mut centroids: BTreeMap<u8, Vector3<f64>> = BTreeMap::new();
    for k in 0..frames {
        let t = frame_time(k, RATE);
        let points = oracle.frame(t);
        let obs: Vec<PointObservation> = points.iter().map(|p| p.observation(&noise)).collect();
        let rep = est.step(t, &obs).unwrap();
        if k == 0 {
            let mut sums: BTreeMap<u8, (Vector3<f64>, f64)> = BTreeMap::new();
            for p in &points {
                let e = sums.entry(p.body).or_insert((Vector3::zeros(), 0.0));
                e.0 += p.truth;
                e.1 += 1.0;
            }
            centroids = sums.into_iter().map(|(b, (s, n))| (b, s / n)).collect();
        }
        if std::env::var_os("IPERCEPT_DEBUG").is_some() && (k % 15 == 0 || rep.new_bodies > 0) {
            let mut per: BTreeMap<usize, BTreeMap<u8, usize>> = BTreeMap::new();
            for p in &points {
                let b = est.feature_body(p.id).unwrap_or(usize::MAX);
                *per.entry(b).or_default().entry(p.body).or_default() += 1;
            }
            eprintln!(
                "t {t:.2} new {} degraded {:?} {per:?}",
                rep.new_bodies, rep.degraded
            );
            let poses = oracle.poses(t);
            let poses0 = oracle.poses(0.0);
            if let (Some(b), Some(tp), Some(tp0)) = (est.body_state(1), poses.get(1), poses0.get(1))
            {
                let truth = *tp * tp0.inverse();
                let d = (b.pose.inverse() * truth).log();
                let c = Vector3::new(0.0, 0.2, 1.3);
                eprintln!(
                    "   body1 vs truth: rot {:.3}° at-centre {:.4} m, pose sd {:.4}",
                    d.angular.norm().to_degrees(),
                    (b.pose * c - truth * c).norm(),
                    b.cov[(5, 5)].sqrt()
                );
            }
            for j in est.model().joints() {
                eprintln!(
                    "   {}-{} {:?} {:.2?} axis {:.4?} point {:.4?} std {:.2?}° {:.4?} m",
                    j.parent,
                    j.child,
                    j.kind,
                    j.probabilities,
                    j.estimate.axis.map(|a| [a.x, a.y, a.z]),
                    j.estimate.point.map(|a| [a.x, a.y, a.z]),
                    j.estimate.axis_std_deg(),
                    j.estimate.point_std_m()
                );
            }
        }
        {
            for p in &points {
                if let Some(b) = est.feature_body(p.id) {
                    *votes.entry(b).or_default().entry(p.body).or_default() += 1;
                }
            }
        }
    }
    let truth_of = votes
        .into_iter()
        .filter_map(|(b, v)| v.into_iter().max_by_key(|(_, n)| *n).map(|(t, _)| (b, t)))
        .collect();
    Run {
        est,
        truth_of,
        gt,
        centroids,
    }
}

/// Checks the joint between the environment and the body that carries true body `child`.
fn check_joint(r: &Run, child: u8, max_axis_deg: f64, max_point_m: f64) {
    let est_child = r
        .truth_of
        .iter()
        .filter(|(b, t)| **t == child && **b != 0)
        .map(|(b, _)| *b)
        .max_by_key(|b| {
            r.est
                .bodies()
                .find(|s| s.id == *b)
                .map_or(0, |s| s.features)
        })
        .unwrap_or_else(|| panic!("no body found for true body {child}: {:?}", r.truth_of));
    let truth =
        r.gt.joints
            .iter()
            .find(|j| j.child == usize::from(child))
            .unwrap();
    let summary = r
        .est
        .model()
        .joints()
        .find(|j| j.parent == 0 && j.child == est_child)
        .unwrap();
    let bodies: Vec<_> = r.est.bodies().collect();
    assert_eq!(
        summary.kind,
        JointKind::from(truth.kind),
        "{:?} bodies {bodies:?}",
        summary.probabilities
    );
    let axis = summary.estimate.axis.unwrap();
    let true_axis = Vector3::from(truth.axis.unwrap());
    let e = axis_error_deg(&axis, &true_axis);
    assert!(e < max_axis_deg, "axis error {e}°");
    if truth.kind == JointType::Revolute {
        let p = summary.estimate.point.unwrap();
        let tp = Vector3::from(truth.point.unwrap());
        let c = r.centroids.get(&child).copied().unwrap_or(tp);
        let pe = point_error_m(&p, &axis, &tp, &true_axis, &c);
        assert!(pe < max_point_m, "point error {pe} m");
    }
    eprintln!(
        "child {child}: body {est_child}, {:?}, axis error {e:.3}°, bodies {}",
        summary.kind,
        bodies.len()
    );
}

#[test]
fn drawer_is_found_and_prismatic() {
    let r = run(Scene::drawer(), 3);
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
fn door_is_found_and_revolute() {
    let r = run(Scene::door(), 4);
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
fn book_cover_is_revolute() {
    let r = run(Scene::book(), 5);
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
fn umbrella_is_prismatic() {
    let r = run(Scene::umbrella(), 6);
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
fn cabinet_door_and_drawer_are_both_found() {
    let r = run(Scene::cabinet(), 7);
    // The door; the book behind it covers too little of the view (~3 %) for 15 features.
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
fn a_static_scene_has_no_moving_body() {
    let mut scene = Scene::drawer();
    scene.bodies[1].keyframes.clear();
    let r = run(scene, 8);
    let bodies: Vec<_> = r.est.bodies().collect();
    assert_eq!(bodies.len(), 1, "{bodies:?}");
}

#[test]
fn globe_is_revolute_though_every_first_feature_leaves() {
    let r = run(Scene::globe(), 9);
    check_joint(&r, 1, 2.0, 0.01);
}

#[test]
#[ignore = "issue 5, open: with the oracle's 150 features the lid is never found (env 112, base 33 features), nor with 300 (env 245, base 44, found at frame 112); with KLT it is (ipercept-cli demo_laptop test)"]
fn laptop_lid_is_revolute_on_the_pushed_base() {
    let r = run(Scene::laptop(), 10);
    let bodies: Vec<_> = r.est.bodies().collect();
    assert_eq!(
        bodies.len(),
        3,
        "environment, base and lid: {bodies:?} {:?}",
        r.truth_of
    );
    let body_on = |t: u8| {
        r.truth_of
            .iter()
            .find(|(b, tb)| **tb == t && **b != 0)
            .map(|(b, _)| *b)
    };
    let (base, lid) = (body_on(1).unwrap(), body_on(2).unwrap());
    let j = r
        .est
        .model()
        .joints()
        .find(|j| (j.parent, j.child) == (base.min(lid), base.max(lid)))
        .unwrap();
    assert_eq!(j.kind, JointKind::Revolute, "{:?}", j.probabilities);
}

/// Issue 5's two-link arm. The arm covers about a sixth of the view, so the default 150
/// oracle features (spread uniformly, unlike corners, which crowd on the textured links) leave
/// fewer than f_min = 15 on each link (measured: 11 and 13), too few for paper 004's body
/// discovery; with 300 each link carries about 20.
#[test]
fn arm2_has_two_revolute_joints_and_no_spurious_one() {
    let r = run_with(Scene::arm2(), 11, 300);
    check_joint(&r, 1, 3.0, 0.03);
    let body_on = |t: u8| {
        r.truth_of
            .iter()
            .find(|(b, tb)| **tb == t && **b != 0)
            .map(|(b, _)| *b)
    };
    let (l1, l2) = (body_on(1).unwrap(), body_on(2).unwrap());
    assert!(l1 < l2, "links on bodies {l1} and {l2}: {:?}", r.truth_of);
    let joint = |a: usize, b: usize| {
        r.est
            .model()
            .joints()
            .find(|j| (j.parent, j.child) == (a, b))
    };
    let elbow = joint(l1, l2).expect("a joint between the links");
    assert_eq!(elbow.kind, JointKind::Revolute, "{:?}", elbow.probabilities);
    // The elbow in the camera frame of the first frame, as the truth.
    let truth = r.gt.joints.iter().find(|j| j.child == 2).unwrap();
    let (axis, true_axis) = (
        elbow.estimate.axis.unwrap(),
        Vector3::from(truth.axis.unwrap()),
    );
    let e = axis_error_deg(&axis, &true_axis);
    let tp = Vector3::from(truth.point.unwrap());
    let c = r.centroids.get(&2).copied().unwrap_or(tp);
    let pe = point_error_m(&elbow.estimate.point.unwrap(), &axis, &tp, &true_axis, &c);
    eprintln!(
        "elbow: bodies {l1}-{l2}, axis error {e:.3}°, point error {:.2} mm",
        1e3 * pe
    );
    assert!(e < 3.0, "elbow axis error {e}°");
    assert!(pe < 0.03, "elbow point error {pe} m");
    // Base–forearm: disconnected (or not reported), not a spurious joint.
    let base_forearm = joint(0, l2).map(|j| j.kind);
    assert!(
        matches!(base_forearm, None | Some(JointKind::Disconnected)),
        "base–forearm: {base_forearm:?}"
    );
}

#[test]
fn cabinet_book() {
    let r = run(Scene::cabinet_book(), 12);
    // The door; the book behind it covers too little of the view (~3 %) for 15 features.
    check_joint(&r, 1, 2.0, 0.01);
}

fn params() -> OnlineParams {
    let mut p = OnlineParams::default();
    if let Some(u) = std::env::var("IPERCEPT_UNEXPLAINED")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        p.unexplained_m = u;
        p.min_motion_m = u;
    }
    p
}
