//! `ipercept classify --set stuffed|socks|pliers`: paper 002's classification of unknown
//! objects by interaction, on a simulated object set, written as `OUT/classify.json`.
//!
//! Each object is examined alone on the table ([`examine`]): from the first top view, its mask
//! against the table ([`vision_core::shape::object_mask`]), its 8×8×8 colour histogram and its
//! Zhang–Suen skeleton with end points and junctions. Vision alone describes it by the histogram
//! and the number of end points (no revolute joint). Then the sim arm's finger pushes it once
//! from every end point ([`push_from_end`]): it starts 2 inches (the paper's distance) beside the
//! end point, on the side of the image axis most across the branch (the paper pushes along the
//! vertical or horizontal image axis; we take the one that turns the branch, and the other side
//! when the first start lies on the object, 1 inch when both do), moves to the object and
//! pushes on for [`PUSH_LENGTH_M`]. KLT features are detected in the largest graph-based region off the image
//! border, dilated by one pixel, and clustered every 5 frames by distance and motion
//! ([`vision_core::classify::PushObserver`]); a moving group with still features beside it is a
//! part on a revolute joint, placed at the inner end of the group's PCA ellipse and snapped to the
//! nearest skeleton junction. With interaction an object is described by the histogram, the
//! revolute joints found and the branches of the pruned skeleton (those ending at a revolute
//! junction).
//!
//! The database learns presentation 0 of every object; the queries are presentation 1 (each
//! object turned, shifted and its joints bent) in a seeded shuffled order. The match matrices
//! ([`vision_core::shape::match_matrix`]) are printed like the paper's Tables I–IV.

use std::path::Path;

use anyhow::{anyhow, bail, Context as _};
use kinematics_core::math::SplitMix64;
use nalgebra::Vector3;
use serde::Serialize;
use vision_core::classify::{
    centroid, interior_region, revolute_joint, ClusterParams, PushObserver, SkeletonModel,
};
use vision_core::felzenszwalb::{Felzenszwalb, FelzenszwalbParams};
use vision_core::image::ImageView;
use vision_core::planar_tracks::{PlanarTrackParams, PlanarTracker};
use vision_core::shape::{
    best_matches, match_matrix, object_mask, ColorHistogram, MaskParams, ObjectDescriptor,
    Skeletonizer,
};

use ipercept_arm::SimArm;
use ipercept_sim::arm::Hand;
use ipercept_sim::render::Renderer;
use ipercept_sim::scene::{ObjectSet, Scene, SetObject};

use crate::formats::write_json_atomic;
use crate::planar_exec::{on_plane, project};
use crate::robot::{Robot, SceneView};

/// Version tag of `classify.json`.
pub const CLASSIFY_FORMAT: &str = "ipercept.classify/1";
/// Frame rate of the pushes (Hz).
pub const RATE_HZ: f64 = 30.0;
/// The finger starts this far from the end point (m; the paper's 2 inches).
pub const APPROACH_M: f64 = 0.0508;
/// Push length after contact (m).
pub const PUSH_LENGTH_M: f64 = 0.04;
/// Finger speed (m/s).
pub const PUSH_SPEED_M_S: f64 = 0.08;
/// The safety envelope's acceleration limit for the finger (m/s²): a push starts and stops
/// within a frame (8 cm/s in 1/30 s is 2.4 m/s²), as the paper's arm does; the envelope's
/// default of 1 m/s² would smear the contact over three frames.
const FINGER_ACCEL_M_S2: f64 = 3.0;
/// The finger is at the contact point within this (m).
const CONTACT_TOL_M: f64 = 1e-6;
/// Half the side of the arm's workspace box around the start (m).
const WORKSPACE_HALF_M: f64 = 0.5;
/// The presentation the database learns, and the one queried.
const LEARNED: u32 = 0;
const QUERIED: u32 = 1;

/// The graph-based segmentation the features' region comes from: a coarse one (`k` = 800), so a
/// spotted fabric stays one region while the plain table around it is another.
fn region_params() -> FelzenszwalbParams {
    FelzenszwalbParams {
        scale: 800.0,
        sigma: 0.8,
        min_size: 200,
    }
}

/// What one object's examination found.
#[derive(Debug, Clone)]
pub struct Examined {
    /// The object's name in its set.
    pub name: String,
    /// Histogram + end points, no joint: what vision alone knows.
    pub vision: ObjectDescriptor,
    /// Histogram + revolute joints + pruned extremities: after the pushes.
    pub interaction: ObjectDescriptor,
    /// Pushes made (end points with a reachable start), and those in which a part turned.
    pub pushes: usize,
    /// Pushes that moved a part against the rest (a revolute joint).
    pub pushes_turned: usize,
    /// Pushes that moved the whole object.
    pub pushes_whole: usize,
    /// The truth: revolute joints and extremities of the object.
    pub true_revolute_joints: usize,
    /// See `true_revolute_joints`.
    pub true_extremities: usize,
}

#[derive(Debug, Serialize)]
struct Counts {
    revolute_joints: usize,
    extremities: usize,
}

#[derive(Debug, Serialize)]
struct ObjectReport {
    name: String,
    presentation: u32,
    vision: Counts,
    interaction: Counts,
    pushes: usize,
    pushes_turned: usize,
    pushes_whole: usize,
    true_revolute_joints: usize,
    true_extremities: usize,
}

#[derive(Debug, Serialize)]
struct ClassifyFile {
    format: &'static str,
    set: String,
    seed: u64,
    objects: usize,
    /// Database entries (columns), by name.
    database: Vec<String>,
    /// The database entry each query (row) truly is.
    query_truth: Vec<usize>,
    vision_only: Vec<Vec<f32>>,
    with_interaction: Vec<Vec<f32>>,
    best_vision_only: Vec<Option<usize>>,
    best_with_interaction: Vec<Option<usize>>,
    correct_vision_only: usize,
    correct_with_interaction: usize,
    learned: Vec<ObjectReport>,
    queried: Vec<ObjectReport>,
}

fn report(e: &Examined, presentation: u32) -> ObjectReport {
    ObjectReport {
        name: e.name.clone(),
        presentation,
        vision: Counts {
            revolute_joints: e.vision.revolute_joints,
            extremities: e.vision.extremities,
        },
        interaction: Counts {
            revolute_joints: e.interaction.revolute_joints,
            extremities: e.interaction.extremities,
        },
        pushes: e.pushes,
        pushes_turned: e.pushes_turned,
        pushes_whole: e.pushes_whole,
        true_revolute_joints: e.true_revolute_joints,
        true_extremities: e.true_extremities,
    }
}

/// `0..n` shuffled (Fisher–Yates) with `seed`.
fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut rng = SplitMix64::new(seed);
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.below(i + 1));
    }
    order
}

/// `ipercept classify`: learns every object of `set`, queries the shuffled second presentation,
/// prints the match matrices and writes `OUT/classify.json`.
///
/// # Errors
/// An unknown set, an object that cannot be rendered or examined (no object on the table), or
/// an unwritable output.
pub fn run(set: &str, seed: u64, out: &Path) -> anyhow::Result<()> {
    let kind = ObjectSet::from_name(set)
        .ok_or_else(|| anyhow!("--set {set}: unknown object set (stuffed, socks, pliers)"))?;
    let n = kind.len();
    let object = |i: usize, p: u32| {
        Scene::set_object(kind, i, p).ok_or_else(|| anyhow!("{set}: no object {i}"))
    };
    let mut learned = Vec::with_capacity(n);
    for i in 0..n {
        let o = object(i, LEARNED)?;
        eprintln!("learning {set} {}/{n}: {}", i + 1, o.name);
        learned.push(examine(o).with_context(|| format!("{set} object {i}"))?);
    }
    let truth = shuffled(n, seed);
    let mut queried = Vec::with_capacity(n);
    for (q, &i) in truth.iter().enumerate() {
        let o = object(i, QUERIED)?;
        eprintln!("query {}/{n}", q + 1);
        queried.push(examine(o).with_context(|| format!("{set} query {q}"))?);
    }
    let descriptors = |v: &[Examined], f: fn(&Examined) -> &ObjectDescriptor| {
        v.iter().map(|e| f(e).clone()).collect::<Vec<_>>()
    };
    let vision_only = match_matrix(
        &descriptors(&queried, |e| &e.vision),
        &descriptors(&learned, |e| &e.vision),
    );
    let with_interaction = match_matrix(
        &descriptors(&queried, |e| &e.interaction),
        &descriptors(&learned, |e| &e.interaction),
    );
    let (best_v, best_i) = (best_matches(&vision_only), best_matches(&with_interaction));
    let correct = |best: &[Option<usize>]| {
        best.iter()
            .zip(&truth)
            .filter(|(b, t)| **b == Some(**t))
            .count()
    };
    let (correct_v, correct_i) = (correct(&best_v), correct(&best_i));
    let names: Vec<String> = learned.iter().map(|e| e.name.clone()).collect();
    print_table("vision only", &names, &truth, &vision_only, &best_v);
    print_table(
        "vision + interaction",
        &names,
        &truth,
        &with_interaction,
        &best_i,
    );
    for (q, (&t, b)) in truth.iter().zip(&best_v).enumerate() {
        if *b != Some(t) {
            let got = b.map_or("nothing", |b| names[b].as_str());
            println!(
                "vision alone fails on query {q} ({}): matched {got}",
                names[t]
            );
        }
    }
    println!("correct: vision only {correct_v}/{n}, with interaction {correct_i}/{n}");
    let file = ClassifyFile {
        format: CLASSIFY_FORMAT,
        set: set.into(),
        seed,
        objects: n,
        database: names,
        query_truth: truth,
        vision_only,
        with_interaction,
        best_vision_only: best_v,
        best_with_interaction: best_i,
        correct_vision_only: correct_v,
        correct_with_interaction: correct_i,
        learned: learned.iter().map(|e| report(e, LEARNED)).collect(),
        queried: queried.iter().map(|e| report(e, QUERIED)).collect(),
    };
    std::fs::create_dir_all(out).map_err(|e| anyhow!("cannot write {}: {e}", out.display()))?;
    let path = out.join("classify.json");
    write_json_atomic(&path, &file)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Prints a match matrix like the paper's tables: rows = queries (with the object each truly
/// is), columns = database entries, the best match of a row marked `*`.
fn print_table(
    title: &str,
    names: &[String],
    truth: &[usize],
    m: &[Vec<f32>],
    best: &[Option<usize>],
) {
    println!("\n{title}: query (row) vs database (column), * = best match");
    print!("{:>14}", "");
    for name in names {
        print!(" {:>9.9}", name);
    }
    println!();
    for (q, row) in m.iter().enumerate() {
        print!("{:>3} {:>10.10}", q, names[truth[q]]);
        for (j, p) in row.iter().enumerate() {
            let mark = if best[q] == Some(j) { '*' } else { ' ' };
            print!(" {p:>8.3}{mark}");
        }
        println!();
    }
}

/// Examines one object alone on the table ([module docs](self)).
///
/// # Errors
/// A scene that cannot be rendered, no object on the table, or an arm or tracking error.
pub fn examine(object: SetObject) -> anyhow::Result<Examined> {
    let SetObject {
        name,
        mut scene,
        revolute_joints,
        extremities,
    } = object;
    let mut renderer =
        Renderer::new(scene.clone()).map_err(|e| anyhow!("{name}: invalid scene: {e}"))?;
    let frame = renderer.render(0.0);
    let rgb = frame.rgb_view();
    let (w, h) = (rgb.width(), rgb.height());
    let om = object_mask(rgb, &MaskParams::default()).map_err(|e| anyhow!("{name}: {e}"))?;
    let histogram =
        ColorHistogram::from_masked(rgb, om.mask.view()).map_err(|e| anyhow!("{name}: {e}"))?;
    let skeleton = Skeletonizer::new()
        .skeletonize(om.mask.view())
        .map_err(|e| anyhow!("{name}: {e}"))?;
    let mut model = SkeletonModel::new(skeleton.view());
    let vision = ObjectDescriptor {
        histogram: histogram.clone(),
        revolute_joints: 0,
        extremities: model.ends.len(),
        area_px: om.area,
    };
    let mut t = 0.0;
    let (mut pushes, mut turned, mut whole) = (0, 0, 0);
    let params = ClusterParams::default();
    let debug = std::env::var_os("IPERCEPT_DEBUG").is_some();
    for e in 0..model.ends.len() {
        // The paper's side first; when the part does not give way (e.g. a closed tool at its
        // limit), the other side.
        let mut push = None;
        for sides in [[1.0, -1.0], [-1.0, 1.0]] {
            let p = push_from_end(
                &mut scene,
                &mut t,
                model.ends[e],
                model.end_direction[e],
                sides,
                (w, h),
                params,
            )
            .with_context(|| format!("{name}: push from end point {e}"))?;
            let blocked = p.as_ref().is_some_and(|p| p.blocked);
            push = p.or(push);
            if !blocked {
                break;
            }
        }
        let Some(push) = push else {
            continue;
        };
        pushes += 1;
        let motion = push.observer.finish();
        let start = push.observer.start();
        if debug {
            eprintln!(
                "{name}: end {e} at {:?} dir {:?}: body {} groups {:?} of {} still {} active {}",
                model.ends[e],
                model.end_direction[e],
                push.body,
                motion
                    .moving_groups
                    .iter()
                    .map(Vec::len)
                    .collect::<Vec<_>>(),
                motion.moving_features,
                motion.still.len(),
                motion.active_windows
            );
        }
        let pts = |idx: &[usize]| idx.iter().filter_map(|&i| start[i]).collect::<Vec<_>>();
        if motion.moving_groups.is_empty() {
            continue;
        }
        // Parts that moved against still ones turned on a joint; with (almost) nothing still
        // the whole object moved.
        let still = pts(&motion.still);
        let moving: usize = motion.moving_groups.iter().map(Vec::len).sum();
        if still.len() < params.min_moving_group || still.len() * 10 < moving {
            whole += 1;
            continue;
        }
        let Some(interior) = centroid(&still) else {
            continue;
        };
        let mut any = false;
        for g in &motion.moving_groups {
            if let Some(j) = revolute_joint(&pts(g), interior) {
                if debug {
                    eprintln!("  joint at {j:?}");
                }
                any |= model.mark_revolute(j).is_some();
            }
        }
        turned += usize::from(any);
    }
    let interaction = ObjectDescriptor {
        histogram,
        revolute_joints: model.revolute_joints(),
        extremities: model.extremities(),
        area_px: om.area,
    };
    Ok(Examined {
        name,
        vision,
        interaction,
        pushes,
        pushes_turned: turned,
        pushes_whole: whole,
        true_revolute_joints: revolute_joints,
        true_extremities: extremities,
    })
}

/// One push's features, followed to its end.
pub struct Push {
    /// What the features did.
    pub observer: PushObserver,
    /// The scene body the finger touched.
    pub body: usize,
    /// The part did not give way: the finger could not move on after touching it.
    pub blocked: bool,
}

/// Height of the sim finger's rod above the hand point (m).
const FINGER_HEIGHT_M: f64 = 0.2;
/// Features within this distance (px) of the finger's image (its axis from the hand point to the
/// rod's top) are taken as occluded: the 6 mm radius seen from 0.5–0.75 m (5–7 px) and a little.
const FINGER_MARGIN_PX: f64 = 10.0;

/// Distance (px) from `p` to the segment `a`–`b`.
fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let s = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p[0] - a[0] - s * dx).powi(2) + (p[1] - a[1] - s * dy).powi(2)).sqrt()
}

/// Pushes `scene`'s object from end point `end` (px) whose branch points along `outward`
/// ([module docs](self)), trying the approach sides in the order of `sides` (`1`: from the top
/// or the left, `-1`: from the bottom or the right); `t` is the scene's time, advanced by the
/// push. `None` when no start beside the end point is free or the finger's path meets no
/// object.
///
/// # Errors
/// An arm, render or tracking error.
pub fn push_from_end(
    scene: &mut Scene,
    t: &mut f64,
    end: [usize; 2],
    outward: [f64; 2],
    sides: [f64; 2],
    (w, h): (usize, usize),
    params: ClusterParams,
) -> anyhow::Result<Option<Push>> {
    let mut renderer = Renderer::new(scene.clone()).map_err(|e| anyhow!("invalid scene: {e}"))?;
    let before = renderer.render(*t);
    let e = [end[0] as f64, end[1] as f64];
    let Some(hit) = renderer.cast_ray(*t, e[0], e[1]) else {
        return Ok(None);
    };
    let at_end = scene.world_from_cam()
        * scene
            .camera
            .back_project(e[0], e[1], f64::from(hit.depth_m));
    let height = at_end.z;
    // Pixels per metre at the object (a top view: about the same along both image axes).
    let px_per_m = {
        let Some(p) = on_plane(scene, [e[0] + 10.0, e[1]], height) else {
            return Ok(None);
        };
        10.0 / (p - at_end).norm()
    };
    // The image axis most across the branch; the paper's side first (from the top or the left).
    let axis = if outward[0].abs() >= outward[1].abs() {
        [0.0, 1.0]
    } else {
        [1.0, 0.0]
    };
    let inside = |p: [f64; 2]| p[0] >= 0.0 && p[1] >= 0.0 && p[0] < w as f64 && p[1] < h as f64;
    let mut plan = None;
    // The paper's 2 inches; when both starts lie on the object (a limb between two others), 1.
    let candidates = [APPROACH_M, APPROACH_M / 2.0]
        .into_iter()
        .flat_map(|m| sides.map(|side| (m * px_per_m, side)));
    for (approach_px, side) in candidates {
        let dir = [axis[0] * side, axis[1] * side];
        let start = [e[0] - dir[0] * approach_px, e[1] - dir[1] * approach_px];
        if !inside(start) {
            continue;
        }
        let on_object =
            |p: [f64; 2], r: &mut Renderer| r.cast_ray(*t, p[0], p[1]).filter(|hit| hit.body != 0);
        if on_object(start, &mut renderer).is_some() {
            continue;
        }
        // The first object pixel along the finger's path (up to a little past the end point).
        let steps = approach_px.ceil() as usize + 10;
        let contact = (1..=steps).find_map(|k| {
            let p = [start[0] + dir[0] * k as f64, start[1] + dir[1] * k as f64];
            on_object(p, &mut renderer).map(|hit| (p, hit))
        });
        if let Some((p, hit)) = contact {
            plan = Some((start, dir, p, hit));
            break;
        }
    }
    let Some((start, dir, contact_px, contact_hit)) = plan else {
        return Ok(None);
    };
    let body = usize::from(contact_hit.body);
    let contact = scene.world_from_cam()
        * scene
            .camera
            .back_project(contact_px[0], contact_px[1], f64::from(contact_hit.depth_m));
    let start_w =
        on_plane(scene, start, contact.z).ok_or_else(|| anyhow!("start off the table plane"))?;
    let ahead = on_plane(
        scene,
        [contact_px[0] + dir[0] * 10.0, contact_px[1] + dir[1] * 10.0],
        contact.z,
    )
    .ok_or_else(|| anyhow!("push direction off the table plane"))?;
    let push_dir = {
        let d = ahead - contact;
        Vector3::new(d.x, d.y, 0.0)
            .try_normalize(1e-12)
            .ok_or_else(|| anyhow!("degenerate push direction"))?
    };
    let t0 = *t;
    let mut sim = SimArm::attach_hand(scene.clone(), start_w.into(), *t, Hand::Finger)
        .map_err(|e| anyhow!("{e}"))?;
    sim.set_max_speed(2.0 * PUSH_SPEED_M_S);
    let hand_body = sim.hand().hand_body();
    let mut robot = Robot::new(sim, RATE_HZ, WORKSPACE_HALF_M, Some(FINGER_ACCEL_M_S2))?;
    let mut view = SceneView::new(robot.scene())?;
    let frame = view.render(robot.scene(), *t)?;
    // The region comes from the view before the finger is in it (the finger's own region could
    // be larger than a dark object's).
    let mut labels = Vec::new();
    Felzenszwalb::new(region_params())
        .segment_rgb(before.rgb_view(), &mut labels)
        .map_err(|e| anyhow!("{e}"))?;
    let region = interior_region(&labels, w, h)
        .ok_or_else(|| anyhow!("no image region off the border to track features in"))?;
    // No appearance-drift test: a turning part's patches turn away from their first look.
    let mut tracker = PlanarTracker::new(PlanarTrackParams {
        features: 300,
        drift: None,
        ..PlanarTrackParams::default()
    })
    .map_err(|e| anyhow!("{e}"))?;
    tracker
        .push_frame_masked(
            frame.rgb_view(),
            Some(ImageView::new(w, h, w, &region).map_err(|e| anyhow!("{e}"))?),
        )
        .map_err(|e| anyhow!("{e}"))?;
    let ids = tracker.tracks().ids;
    let mut observer = PushObserver::new(&tracker.positions_now(&ids), params);
    let mut occluded = vec![false; ids.len()];
    let dt = 1.0 / RATE_HZ;
    let step_m = PUSH_SPEED_M_S * dt;
    let mut pushed_m = 0.0;
    let mut touching = false;
    // Whether the touched part moved with the finger at some step.
    let mut gave_way = false;
    let max_frames = ((APPROACH_M * 2.0 + PUSH_LENGTH_M) / step_m).ceil() as usize + 10;
    for _ in 0..max_frames {
        if pushed_m >= PUSH_LENGTH_M {
            break;
        }
        let velocity = if touching {
            pushed_m += step_m;
            push_dir * PUSH_SPEED_M_S
        } else {
            let to_contact = contact - robot.hand()?;
            let d = to_contact.norm();
            if d <= step_m {
                to_contact / dt
            } else {
                to_contact * (PUSH_SPEED_M_S / d)
            }
        };
        let was_touching = touching;
        let step = robot.act(velocity)?;
        *t = robot.time();
        if was_touching && step.hand_moved.norm() > 0.25 * step_m {
            gave_way = true;
        }
        let hand = robot.hand()?;
        if !touching && (contact - hand).norm() < CONTACT_TOL_M {
            robot.sim().touch(body).map_err(|e| anyhow!("{e}"))?;
            touching = true;
        }
        let frame = view.render(robot.scene(), *t)?;
        tracker
            .push_frame(frame.rgb_view())
            .map_err(|e| anyhow!("{e}"))?;
        // The robot knows where its finger is: features it passes over are occluded or dragged
        // by it, not the object's motion; they count as lost from then on.
        let finger = [hand, hand + Vector3::new(0.0, 0.0, FINGER_HEIGHT_M)]
            .map(|p| project(robot.scene(), &p));
        let mut now = tracker.positions_now(&ids);
        for (i, p) in now.iter_mut().enumerate() {
            if let (Some(q), [Some(a), Some(b)]) = (*p, finger) {
                occluded[i] |= distance_to_segment(q, a, b) <= FINGER_MARGIN_PX;
            }
            if occluded[i] {
                *p = None;
            }
        }
        observer.push(&now);
    }
    if !touching {
        bail!("the finger did not reach the object");
    }
    robot.sim().release();
    if std::env::var_os("IPERCEPT_DEBUG").is_some() {
        let b = &robot.scene().bodies[body];
        eprintln!(
            "  body {body} joint {:?}: value {:.3} -> {:.3}, contact {contact_px:?} start {start:?}",
            b.joint,
            b.joint_value(t0),
            b.joint_value(*t)
        );
    }
    let mut after = robot.into_scene();
    after.bodies.truncate(hand_body);
    *scene = after;
    Ok(Some(Push {
        observer,
        body,
        blocked: !gave_way,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_a_segment() {
        assert!((distance_to_segment([0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((distance_to_segment([3.0, 4.0], [0.0, 0.0], [0.0, 0.0]) - 5.0).abs() < 1e-12);
        assert!((distance_to_segment([4.0, 0.0], [0.0, 0.0], [1.0, 0.0]) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn shuffling_is_a_seeded_permutation() {
        let a = shuffled(8, 1);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..8).collect::<Vec<_>>());
        assert_eq!(a, shuffled(8, 1));
        assert_ne!(a, shuffled(8, 2));
        assert!(shuffled(0, 1).is_empty());
    }
}
