//! Level 1 with the robot's arm masked out (issue 5: "reject features on the arm when an arm
//! model/mask is given"): the sim arm pulls the drawer open, lets go and rises out of the way.
//! The arm's mask (what a robot renders from its own model) keeps every feature off the hand,
//! so the hand never becomes a body and the drawer is found prismatic as without an arm.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use ipercept_sim::arm::{SimArm, HAND_NAME};
use ipercept_sim::groundtruth::{frame_time, GroundTruth, JointType};
use ipercept_sim::harness::axis_error_deg;
use ipercept_sim::render::{Renderer, NO_BODY};
use ipercept_sim::scene::{NoiseLevel, Scene};
use kinematics_core::joints::{JointEstimate, JointKind};
use nalgebra::Vector3;
use vision_core::camera::Pinhole;
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::pipeline::{Pipeline, PipelineParams};

const RATE: f64 = 30.0;
/// Issue 5's prismatic axis tolerance.
const AXIS_TOL_DEG: f64 = 2.0;

/// The drawer pulled 20 cm by the arm over 2 s; the hand then lets go and rises for 1 s.
fn pulled_drawer() -> Scene {
    let mut scene = Scene::drawer();
    scene.bodies[1].keyframes.clear();
    scene.duration_secs = 3.0;
    scene.noise = NoiseLevel::Default;
    let h = SimArm::handle_position(&scene, 1, 0.0).unwrap();
    let mut arm = SimArm::attach(&mut scene, h.into(), 0.0).unwrap();
    arm.grasp(&scene, 1).unwrap();
    for k in 1..=90 {
        if k == 61 {
            arm.release();
        }
        let v = if k <= 60 {
            Vector3::new(0.0, -0.1, 0.0)
        } else {
            Vector3::new(0.0, -0.05, 0.2)
        };
        arm.step(&mut scene, f64::from(k) / RATE, v).unwrap();
    }
    scene
}

struct Run {
    /// Observations that lay on the hand, over all frames.
    on_hand: usize,
    /// Estimated body → true body (majority of its observed features, over all frames).
    truth_of: BTreeMap<usize, u8>,
    /// The model's joints at the end.
    joints: Vec<(usize, usize, JointKind, JointEstimate)>,
}

fn run(scene: &Scene, hand: u8, mask_arm: bool) -> Run {
    let frames = (scene.duration_secs * RATE).round() as usize + 1;
    let c = scene.camera;
    let camera = Pinhole::new(c.fx, c.fy, c.cx, c.cy).unwrap();
    let (w, h) = (c.width as usize, c.height as usize);
    let mut renderer = Renderer::new(scene.clone()).unwrap();
    let mut frame = renderer.new_frame();
    let mut pipeline = Pipeline::new(&PipelineParams::default(), camera).unwrap();
    let mut gray = vec![0u8; w * h];
    let mut arm = vec![0u8; w * h];
    let mut on_hand = 0;
    let mut votes: BTreeMap<usize, BTreeMap<u8, usize>> = BTreeMap::new();
    for k in 0..frames {
        let t = frame_time(k, RATE);
        renderer.render_into(&mut frame, t);
        for (g, p) in gray.iter_mut().zip(frame.rgb.chunks_exact(3)) {
            *g = gray_from_rgb_pixel([p[0], p[1], p[2]]);
        }
        for (a, &m) in arm.iter_mut().zip(&frame.mask) {
            *a = u8::from(m == hand);
        }
        pipeline
            .process_with_arm(
                t,
                ImageView::new(w, h, w, &gray).unwrap(),
                ImageView::new(w, h, w, &frame.depth_m).unwrap(),
                mask_arm.then(|| ImageView::new(w, h, w, &arm).unwrap()),
            )
            .unwrap();
        let est = pipeline.estimator();
        for o in pipeline.observations() {
            let i = o.pixel[1].round() as usize * w + o.pixel[0].round() as usize;
            let m = frame.mask.get(i).copied().unwrap_or(NO_BODY);
            on_hand += usize::from(m == hand);
            if let Some(b) = est.feature_body(o.id) {
                *votes.entry(b).or_default().entry(m).or_default() += 1;
            }
        }
    }
    let truth_of = votes
        .into_iter()
        .filter_map(|(b, v)| v.into_iter().max_by_key(|(_, n)| *n).map(|(t, _)| (b, t)))
        .collect();
    let joints = pipeline
        .estimator()
        .model()
        .joints()
        .map(|j| (j.parent, j.child, j.kind, j.estimate))
        .collect();
    Run {
        on_hand,
        truth_of,
        joints,
    }
}

#[test]
fn the_arm_mask_keeps_features_off_the_hand_and_the_drawer_is_found() {
    let scene = pulled_drawer();
    let hand = scene
        .bodies
        .iter()
        .position(|b| b.name == HAND_NAME)
        .map(|i| u8::try_from(i).unwrap())
        .unwrap();
    let frames = (scene.duration_secs * RATE).round() as usize + 1;
    let gt = GroundTruth::from_scene(&scene, RATE, frames);
    let truth = gt.joints.iter().find(|j| j.child == 1).unwrap();
    assert_eq!(truth.kind, JointType::Prismatic);

    // The scene exercises the mask: without it, features land on the hand.
    let unmasked = run(&scene, hand, false);
    println!(
        "without the arm mask: {} observations on the hand, bodies {:?}",
        unmasked.on_hand, unmasked.truth_of
    );
    assert!(unmasked.on_hand > 0, "the hand is not in view");

    let masked = run(&scene, hand, true);
    println!(
        "with the arm mask: {} observations on the hand, bodies {:?}",
        masked.on_hand, masked.truth_of
    );
    assert_eq!(masked.on_hand, 0, "features on the hand despite its mask");
    assert!(
        masked.truth_of.values().all(|&t| t != hand),
        "a body on the hand: {:?}",
        masked.truth_of
    );
    let moving: Vec<_> = masked.truth_of.iter().filter(|(b, _)| **b != 0).collect();
    assert_eq!(moving.len(), 1, "moving bodies: {moving:?}");
    let (&drawer, &on) = moving[0];
    assert_eq!(on, 1, "the moving body is not on the drawer");
    let (_, _, kind, estimate) = masked
        .joints
        .iter()
        .find(|j| j.0 == 0 && j.1 == drawer)
        .unwrap();
    assert_eq!(*kind, JointKind::Prismatic, "{estimate:?}");
    let err = axis_error_deg(&estimate.axis.unwrap(), &Vector3::from(truth.axis.unwrap()));
    println!("drawer axis error {err:.2}° (tolerance {AXIS_TOL_DEG}°)");
    assert!(err < AXIS_TOL_DEG, "axis error {err:.2}°");
}
