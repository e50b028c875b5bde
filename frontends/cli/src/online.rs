//! `ipercept demo SCENE`: a simulated articulated scene rendered frame by frame, level 1 (features
//! with depth) and the online estimator of `vision_core::online`, written as `model.json` and
//! `groundtruth.json` and summarised against the ground truth.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, bail, Context};
use ipercept_sim::groundtruth::{frame_time, GroundTruth};
use ipercept_sim::oracle::{OracleParams, OracleTracker};
use ipercept_sim::render::{Renderer, NO_BODY};
use ipercept_sim::scene::{NoiseLevel, Scene};
use kinematics_core::joints::{JointEstimate, JointKind};
use kinematics_core::rigid_body::FeatureNoise;
use vision_core::camera::Pinhole;
use vision_core::image::{gray_from_rgb_pixel, ImageView};
use vision_core::online::{OnlineError, OnlineEstimator, OnlineParams, PointObservation};
use vision_core::pipeline::{Pipeline, PipelineError, PipelineParams};

use crate::demo::{model_joint, summarise_errors, write_joint};
use crate::eval::{evaluate_with, match_bodies_in, BodyMatch};
use crate::events::{checkpoint_due, online_event, EventLog};
use crate::formats::{write_json_atomic, Model, ModelBody, Timing, MODEL_FORMAT};

/// How level 1 gets its features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Tracker {
    /// Shi–Tomasi corners tracked by pyramidal KLT in the rendered images, seeded with the
    /// positions the estimator predicts, with depth from the rendered depth image.
    Klt,
    /// True surface points with tracker and depth-sensor noise (isolates levels 2–3).
    Oracle,
}

/// Options of [`run_scene`].
#[derive(Debug, Clone)]
pub struct SceneOptions {
    /// Seed (default: the scene's).
    pub seed: Option<u64>,
    /// Sensor noise (default: the scene's).
    pub noise: Option<NoiseLevel>,
    /// Frames (default: the whole scene).
    pub frames: Option<usize>,
    /// Frame rate (Hz).
    pub rate: f64,
    /// Level 1.
    pub tracker: Tracker,
    /// Features kept alive.
    pub features: usize,
    /// Estimator parameters.
    pub params: OnlineParams,
    /// The Rerun recording.
    pub rrd: crate::rrd::RrdArgs,
}

/// Level 1 with levels 2–3 behind it: the KLT pipeline of `vision_core`, or the sim's oracle
/// tracker feeding the estimator directly.
pub(crate) enum Level {
    Klt {
        pipeline: Box<Pipeline>,
        gray: Vec<u8>,
    },
    Oracle {
        oracle: Box<OracleTracker>,
        noise: FeatureNoise,
        est: Box<OnlineEstimator>,
        last: Vec<PointObservation>,
        /// A body the robot knows is itself (the sim arm's hand): its points are not features.
        hidden: Option<u8>,
    },
}

impl Level {
    pub(crate) fn estimator(&self) -> &OnlineEstimator {
        match self {
            Self::Klt { pipeline, .. } => pipeline.estimator(),
            Self::Oracle { est, .. } => est,
        }
    }

    pub(crate) fn observations(&self) -> &[PointObservation] {
        match self {
            Self::Klt { pipeline, .. } => pipeline.observations(),
            Self::Oracle { last, .. } => last,
        }
    }

    /// The oracle follows the motion written into `scene` since (an interaction's arm moves the
    /// scene as the run goes); the KLT pipeline sees it in the rendered images instead.
    pub(crate) fn follow_scene(&mut self, scene: &Scene) -> anyhow::Result<()> {
        if let Self::Oracle { oracle, .. } = self {
            oracle.update_motion(|s| s.clone_from(scene))?;
        }
        Ok(())
    }

    /// One rendered frame of the sim at `t`: its gray image and depth, with the pixels of body
    /// `hand` (the robot's own hand, known to it) masked out of level 1 through `arm_mask` (a
    /// reused buffer).
    pub(crate) fn process_rendered(
        &mut self,
        t: f64,
        frame: &ipercept_sim::render::RenderedFrame,
        hand: Option<u8>,
        arm_mask: &mut Vec<u8>,
    ) -> anyhow::Result<()> {
        let size = (frame.width as usize, frame.height as usize);
        let rgb = &frame.rgb;
        let arm = hand.map(|hand| {
            arm_mask.clear();
            arm_mask.extend(frame.mask.iter().map(|&m| u8::from(m == hand)));
            arm_mask.as_slice()
        });
        self.process(
            t,
            size,
            |g| {
                g.extend(
                    rgb.chunks_exact(3)
                        .map(|c| gray_from_rgb_pixel([c[0], c[1], c[2]])),
                );
            },
            &frame.depth_m,
            arm,
        )
    }

    /// One frame: `fill_gray` writes the gray image (KLT only); `depth` is the depth image;
    /// `arm` is nonzero where the robot's arm is (KLT only: the oracle tracks scene points).
    pub(crate) fn process(
        &mut self,
        t: f64,
        (w, h): (usize, usize),
        fill_gray: impl FnOnce(&mut Vec<u8>),
        depth_m: &[f32],
        arm: Option<&[u8]>,
    ) -> anyhow::Result<()> {
        match self {
            Self::Klt { pipeline, gray } => {
                gray.clear();
                fill_gray(gray);
                let g = ImageView::new(w, h, w, gray)?;
                let d = ImageView::new(w, h, w, depth_m)?;
                let a = arm.map(|a| ImageView::new(w, h, w, a)).transpose()?;
                pipeline.process_with_arm(t, g, d, a)?;
            }
            Self::Oracle {
                oracle,
                noise,
                est,
                last,
                hidden,
            } => {
                *last = oracle
                    .frame(t)
                    .iter()
                    .filter(|p| Some(p.body) != *hidden)
                    .map(|p| p.observation(noise))
                    .collect();
                est.step(t, last)?;
            }
        }
        Ok(())
    }
}

/// The sim's oracle tracker on `scene` feeding the online estimator; `hidden`: a body whose
/// points are not features (the robot's own hand).
///
/// # Errors
/// An invalid scene.
pub(crate) fn oracle_level(
    scene: &Scene,
    opts: &SceneOptions,
    hidden: Option<u8>,
) -> anyhow::Result<Level> {
    Ok(Level::Oracle {
        oracle: Box::new(OracleTracker::new(
            scene.clone(),
            OracleParams {
                features: opts.features,
                seed: scene.seed,
                ..OracleParams::default()
            },
        )?),
        noise: FeatureNoise::default(),
        est: Box::new(OnlineEstimator::new(opts.params)),
        last: Vec::new(),
        hidden,
    })
}

/// Level 1 of the KLT pipeline.
pub(crate) fn klt_level(
    features: usize,
    params: OnlineParams,
    camera: Pinhole,
) -> anyhow::Result<Level> {
    let p = PipelineParams {
        features,
        online: params,
        ..PipelineParams::default()
    };
    Ok(Level::Klt {
        pipeline: Box::new(Pipeline::new(&p, camera).map_err(|e| anyhow!("{e}"))?),
        gray: Vec::new(),
    })
}

/// The frame a pair appeared in and its estimates of every joint type from then on.
type PairHistory = (usize, Vec<[JointEstimate; 4]>);

/// Every pair's estimates of every joint type, frame by frame, for the trajectories.
#[derive(Default)]
pub(crate) struct Recorder {
    timestamps: Vec<f64>,
    /// `(parent, child)` → `(first frame, estimates per frame)`.
    pairs: BTreeMap<(usize, usize), PairHistory>,
}

impl Recorder {
    pub(crate) fn record(&mut self, t: f64, est: &OnlineEstimator) {
        let k = self.timestamps.len();
        self.timestamps.push(t);
        for j in est.model().joints() {
            let Some(pair) = est.model().pair(j.parent, j.child) else {
                continue;
            };
            let e = self
                .pairs
                .entry((j.parent, j.child))
                .or_insert_with(|| (k, Vec::new()));
            e.1.push(JointKind::ALL.map(|kind| pair.estimate(kind)));
        }
    }
}

pub(crate) fn model_from(est: &OnlineEstimator, rec: &Recorder, timing: Timing) -> Model {
    let bodies = est
        .bodies()
        .map(|b| ModelBody {
            id: b.id,
            is_static: b.id == 0,
            features: b.features,
            pixels: est.pixel_samples(b.id),
        })
        .collect();
    let joints = est
        .model()
        .joints()
        .filter_map(|j| {
            let pair = est.model().pair(j.parent, j.child)?;
            let (first, per_frame) = rec
                .pairs
                .get(&(j.parent, j.child))
                .map_or((0, &[][..]), |(first, f)| (*first, f.as_slice()));
            Some(model_joint(
                j.parent,
                j.child,
                pair,
                &rec.timestamps[first.min(rec.timestamps.len())..],
                per_frame,
            ))
        })
        .collect();
    Model {
        format: MODEL_FORMAT.to_owned(),
        frames: rec.timestamps.len(),
        bodies,
        joints,
        timing: Some(timing),
    }
}

/// The rates of a run from its per-frame times (ms).
pub(crate) fn timing(frames: usize, mut pipeline_ms: Vec<f64>, mut io_ms: Vec<f64>) -> Timing {
    Timing {
        frames,
        pipeline_ms_median: percentile(&mut pipeline_ms, 0.5),
        pipeline_ms_p95: percentile(&mut pipeline_ms, 0.95),
        io_ms_median: percentile(&mut io_ms, 0.5),
    }
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    values[i.min(values.len() - 1)]
}

/// The scene `scene_arg` with `opts`'s seed and noise, after checking `opts`'s rate.
///
/// # Errors
/// An unknown scene or a rate that is not a positive number.
pub(crate) fn load_scene_with(scene_arg: &str, opts: &SceneOptions) -> anyhow::Result<Scene> {
    let mut scene = crate::sim::load_scene(scene_arg)?;
    if let Some(seed) = opts.seed {
        scene.seed = seed;
    }
    if let Some(noise) = opts.noise {
        scene.noise = noise;
    }
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        bail!(
            "--rate {}: must be a positive number of frames per second",
            opts.rate
        );
    }
    Ok(scene)
}

/// Renders `scene_arg`, runs level 1 and the online estimator frame by frame, writes
/// `OUT/model.json` and `OUT/groundtruth.json` and prints the bodies and joints with their
/// errors against the ground truth.
///
/// # Errors
/// An unknown scene, bad options, or an output that cannot be written.
pub fn run_scene(scene_arg: &str, opts: &SceneOptions, out: &Path) -> anyhow::Result<()> {
    let scene = load_scene_with(scene_arg, opts)?;
    let frames = opts
        .frames
        .unwrap_or_else(|| (scene.duration_secs * opts.rate).floor() as usize + 1);
    if frames < 2 {
        bail!("--frames {frames}: at least 2 frames are needed");
    }
    let mut renderer =
        Renderer::new(scene.clone()).with_context(|| format!("{scene_arg}: invalid scene"))?;
    // The demo writes the true masks (for `eval`'s body matching), not the images.
    let mut gt = GroundTruth::from_scene(&scene, opts.rate, frames);
    for f in &mut gt.frames {
        f.rgb = None;
        f.depth = None;
    }
    let mask_dir = out.join("mask");
    std::fs::create_dir_all(&mask_dir)
        .map_err(|e| anyhow!("cannot write {}: {e}", mask_dir.display()))?;
    let c = scene.camera;
    let camera = Pinhole::new(c.fx, c.fy, c.cx, c.cy).map_err(|e| anyhow!("camera: {e}"))?;
    // The sim arm's hand is known to the robot (its model at the pose of its joints): its
    // pixels are masked out of level 1 (its points out of the oracle's), as a real arm's rendered model would be.
    let hand = scene
        .bodies
        .iter()
        .position(|b| b.name == ipercept_sim::arm::HAND_NAME)
        .and_then(|i| u8::try_from(i).ok());
    let mut level = match opts.tracker {
        Tracker::Klt => klt_level(opts.features, opts.params, camera)?,
        Tracker::Oracle => oracle_level(&scene, opts, hand)?,
    };
    let mut arm_mask = Vec::new();
    let mut rec = Recorder::default();
    let mut events = EventLog::create(out)?;
    let mut rrd = crate::rrd::Rrd::open(&opts.rrd, out, &scene.name, Some(camera))?;
    let mut frame = renderer.new_frame();
    let (mut pipeline_ms, mut io_ms) = (Vec::new(), Vec::new());
    let tty = std::io::stderr().is_terminal();
    let debug = std::env::var_os("IPERCEPT_DEBUG").is_some();
    for k in 0..frames {
        let t = frame_time(k, opts.rate);
        let start = Instant::now();
        renderer.render_into(&mut frame, t);
        io_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let mask = vision_core::image::ImageView::new(
            frame.width as usize,
            frame.height as usize,
            frame.width as usize,
            &frame.mask,
        )
        .map_err(|e| anyhow!("mask of frame {k}: {e}"))?;
        ipercept_rgbd::png_io::write_mask_png(&mask_dir.join(format!("{k:06}.png")), mask)?;
        let start = Instant::now();
        level.process_rendered(t, &frame, hand, &mut arm_mask)?;
        let est = level.estimator();
        let obs = level.observations();
        pipeline_ms.push(start.elapsed().as_secs_f64() * 1e3);
        rec.record(t, est);
        events.write(&online_event(k, t, est))?;
        if checkpoint_due(k) {
            let partial = model_from(est, &rec, timing(k + 1, pipeline_ms.clone(), io_ms.clone()));
            write_json_atomic(&out.join("model.json"), &partial)?;
        }
        rrd.sim_frame(k, t, &frame, est, obs);
        if debug && k % 15 == 0 {
            // Per estimated body: the true bodies under its observed features.
            let mut per: BTreeMap<usize, BTreeMap<u8, usize>> = BTreeMap::new();
            let w = frame.width as usize;
            for o in obs {
                let b = est.feature_body(o.id).unwrap_or(usize::MAX);
                let i = o.pixel[1].round() as usize * w + o.pixel[0].round() as usize;
                let m = frame.mask.get(i).copied().unwrap_or(NO_BODY);
                *per.entry(b).or_default().entry(m).or_default() += 1;
            }
            eprintln!(
                "t {t:.2}: {} observations {per:?} body0 moved {:.4} m",
                obs.len(),
                est.body_state(0).map_or(0.0, |s| s.pose.translation.norm())
            );
            let (now, then) = (scene.cam_from_bodies(t), scene.cam_from_bodies(0.0));
            for b in est.bodies().filter(|b| b.id > 0) {
                // Compared with the true body that most of its features are on.
                let Some(true_id) = per.get(&b.id).and_then(|m| m.iter().max_by_key(|x| x.1))
                else {
                    continue;
                };
                let tb = usize::from(*true_id.0);
                if let (Some(n), Some(z), Some(s)) =
                    (now.get(tb), then.get(tb), est.body_state(b.id))
                {
                    let truth = *n * z.inverse();
                    // The body was born at rest positions, its pose is its displacement from rest.
                    let d = (s.pose.inverse() * truth).log();
                    eprintln!(
                        "   body {} vs true {tb}: {:.2}° {:.4} m, procs {:?}",
                        b.id,
                        d.angular.norm().to_degrees(),
                        d.linear.norm(),
                        est.model()
                            .joints()
                            .find(|j| j.parent == 0 && j.child == b.id)
                            .map(|j| j.probabilities)
                    );
                }
            }
        }
        if tty && (k % 10 == 0 || k + 1 == frames) {
            eprint!("\rframe {}/{frames}", k + 1);
        }
    }
    if tty {
        eprintln!();
    }
    let timing = timing(frames, pipeline_ms, io_ms);
    let model = model_from(level.estimator(), &rec, timing);
    // Estimated bodies to true ones through the true masks under their pixel samples, as
    // `ipercept eval` does.
    let matches = match_bodies_in(&model, &gt, out)?;
    let model_path = out.join("model.json");
    write_json_atomic(&model_path, &model)?;
    let urdf_path = out.join("model.urdf");
    crate::urdf::write_urdf(&urdf_path, &model, &scene.name)?;
    let gt_path = out.join("groundtruth.json");
    write_json_atomic(&gt_path, &gt)?;
    print!("{}", summary(&scene, opts, &model, &gt, &matches));
    println!(
        "wrote {}, {} and {}",
        model_path.display(),
        urdf_path.display(),
        gt_path.display()
    );
    if let Some(rrd) = rrd.finish()? {
        println!("wrote {rrd}");
    }
    Ok(())
}

fn summary(
    scene: &Scene,
    opts: &SceneOptions,
    model: &Model,
    gt: &GroundTruth,
    matches: &BodyMatch,
) -> String {
    let metrics = evaluate_with(model, gt, matches, None);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "scene {} (seed {}, noise {:?}): {} frames at {} Hz, {} features ({:?} tracker)",
        scene.name, scene.seed, scene.noise, model.frames, opts.rate, opts.features, opts.tracker
    );
    if let Some(t) = model.timing {
        let _ = writeln!(
            s,
            "pipeline {:.2} ms/frame median ({:.2} ms p95), rendering {:.2} ms/frame",
            t.pipeline_ms_median, t.pipeline_ms_p95, t.io_ms_median
        );
    }
    for b in &model.bodies {
        let truth = matches
            .map
            .get(&b.id)
            .map_or(String::from("unmatched"), |m| {
                let name = gt
                    .bodies
                    .iter()
                    .find(|g| g.id == m.0)
                    .map_or("?", |g| &g.name);
                format!(
                    "true body {} ({name}, {:.0} % of its samples)",
                    m.0,
                    100.0 * m.1 as f64 / m.2.max(1) as f64
                )
            });
        let _ = writeln!(s, "body {}: {} features, {truth}", b.id, b.features);
    }
    for j in &model.joints {
        write_joint(&mut s, j);
    }
    for m in &metrics.joints {
        let est = model.joints.iter().find(|j| {
            let (p, c) = (matches.truth_of(j.parent), matches.truth_of(j.child));
            (p, c) == (m.parent, m.child) || (c, p) == (m.parent, m.child)
        });
        let _ = writeln!(
            s,
            "true joint {} -> {} ({}): estimated {}",
            m.parent, m.child, m.true_type, m.estimated_type
        );
        if let Some(j) = est {
            summarise_errors(&mut s, m, j, gt);
        }
    }
    s
}

/// Options of [`run_recording`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Features kept alive.
    pub features: usize,
    /// Estimator parameters.
    pub params: OnlineParams,
    /// Arm masks, `DIR/<frame index, 6 digits>.png` (8-bit, nonzero = arm): features keep off
    /// the arm.
    pub arm_masks: Option<std::path::PathBuf>,
    /// The Rerun recording.
    pub rrd: crate::rrd::RrdArgs,
}

/// `ipercept run`: the online estimator over a TUM RGB-D recording with KLT features; writes
/// `OUT/model.json`. A frame that cannot be read ends the run with an error naming it, after the
/// model estimated so far has been written.
///
/// # Errors
/// The recording or the camera cannot be read, a frame is bad, or the output cannot be written.
pub fn run_recording(
    input: &Path,
    camera: Pinhole,
    opts: &RunOptions,
    out: &Path,
) -> anyhow::Result<()> {
    let mut reader = ipercept_rgbd::TumReader::open(input, camera)?;
    for w in reader.warnings() {
        eprintln!("warning: {w}");
    }
    let total = reader.len();
    if total == 0 {
        bail!("{}: the recording has no frames", input.display());
    }
    let robot = input
        .file_name()
        .map_or_else(|| "recording".into(), |n| n.to_string_lossy().into_owned());
    let run = SourceRun {
        name: &input.display().to_string(),
        what: "recording",
        robot: &robot,
        frames: Some(total),
    };
    run_source(&mut reader, &run, opts, out)
}

/// What [`run_source`] calls its source and when it stops.
#[derive(Debug, Clone)]
pub(crate) struct SourceRun<'a> {
    /// The source in messages: a recording's folder, a live device's name.
    pub name: &'a str,
    /// What it is in messages: `recording`, `stream`.
    pub what: &'a str,
    /// The robot name of `model.urdf`.
    pub robot: &'a str,
    /// Frames to process (also the progress total); `None`: until the source ends or fails.
    pub frames: Option<usize>,
}

/// The online estimator over any RGB-D [`FrameSource`](vision_core::source::FrameSource)
/// (a recording or a live sensor, whose intrinsics it uses) with KLT features; writes
/// `OUT/model.json`. A frame that cannot be read ends the run with an error naming it, after the
/// model estimated so far has been written.
///
/// # Errors
/// A frame is bad or the output cannot be written.
pub(crate) fn run_source<S: vision_core::source::FrameSource>(
    source: &mut S,
    run: &SourceRun<'_>,
    opts: &RunOptions,
    out: &Path,
) -> anyhow::Result<()> {
    run_source_with(source, run, opts, out, &mut |_, _, _| Ok(true))
}

/// [`run_source`] with `on_frame(k, t, estimator)` called after each frame `k` at time `t`
/// (e.g. a controller that commands an arm from the model): `false` ends the run there, an
/// error ends it as a bad frame does (the model so far is written first).
///
/// # Errors
/// As [`run_source`], and `on_frame`'s.
pub(crate) fn run_source_with<S: vision_core::source::FrameSource>(
    source: &mut S,
    run: &SourceRun<'_>,
    opts: &RunOptions,
    out: &Path,
    on_frame: &mut dyn FnMut(usize, f64, &OnlineEstimator) -> anyhow::Result<bool>,
) -> anyhow::Result<()> {
    let (name, what) = (run.name, run.what);
    std::fs::create_dir_all(out).map_err(|e| anyhow!("cannot write {}: {e}", out.display()))?;
    let mut level = klt_level(opts.features, opts.params, source.intrinsics())?;
    let mut rec = Recorder::default();
    let mut events = EventLog::create(out)?;
    let mut rrd = crate::rrd::Rrd::open(&opts.rrd, out, run.robot, Some(source.intrinsics()))?;
    let (mut pipeline_ms, mut io_ms) = (Vec::new(), Vec::new());
    let tty = std::io::stderr().is_terminal();
    let mut failure = None;
    let model_path = out.join("model.json");
    let mut k = 0;
    while run.frames.is_none_or(|n| k < n) {
        let start = Instant::now();
        let Some(next) = source.next_frame() else {
            break;
        };
        io_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let frame = match next {
            Ok(f) => f,
            Err(e) => {
                failure = Some(anyhow!("frame {k}: {e}"));
                break;
            }
        };
        let start = Instant::now();
        let size = (frame.rgb.width(), frame.rgb.height());
        let rgb = frame.rgb.data();
        let fill = |g: &mut Vec<u8>| g.extend(rgb.iter().map(|&p| gray_from_rgb_pixel(p)));
        let arm = match &opts.arm_masks {
            None => None,
            Some(dir) => match read_arm_mask(dir, k, size) {
                Ok(m) => Some(m),
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            },
        };
        let arm = arm.as_ref().map(|m| m.data());
        let mut skipped = None;
        if let Err(e) = level.process(frame.t_secs, size, fill, frame.depth_m.data(), arm) {
            // A timestamp out of order is skipped, as the reader skips bad list lines (the
            // estimator is unchanged then); other failures end the run.
            let out_of_order = matches!(
                e.downcast_ref::<PipelineError>(),
                Some(PipelineError::Online(OnlineError::TimeBackwards { .. }))
            );
            if out_of_order {
                eprintln!("warning: frame {k} skipped: {e}");
                skipped = Some(format!("{e:#}"));
            } else {
                failure = Some(e.context(format!("frame {k}")));
                break;
            }
        }
        pipeline_ms.push(start.elapsed().as_secs_f64() * 1e3);
        rec.record(frame.t_secs, level.estimator());
        let mut event = online_event(k, frame.t_secs, level.estimator());
        event.skipped = skipped;
        events.write(&event)?;
        if checkpoint_due(k) {
            let partial = model_from(
                level.estimator(),
                &rec,
                timing(k + 1, pipeline_ms.clone(), io_ms.clone()),
            );
            write_json_atomic(&model_path, &partial)?;
        }
        rrd.rgbd_frame(k, &frame, level.estimator(), level.observations());
        let go_on = on_frame(k, frame.t_secs, level.estimator());
        k += 1;
        match go_on {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                failure = Some(e.context(format!("frame {}", k - 1)));
                break;
            }
        }
        if tty && (k % 10 == 0 || Some(k) == run.frames) {
            match run.frames {
                Some(total) => eprint!("\rframe {k}/{total}"),
                None => eprint!("\rframe {k}"),
            }
        }
    }
    if tty {
        eprintln!();
    }
    let timing = timing(k, pipeline_ms, io_ms);
    let model = model_from(level.estimator(), &rec, timing);
    write_json_atomic(&model_path, &model)?;
    // A model without bodies (nothing seen with depth, e.g. a live sensor pointed at nothing)
    // has no URDF; its model.json is still the run's result.
    let urdf_path = (!model.bodies.is_empty()).then(|| out.join("model.urdf"));
    if let Some(path) = &urdf_path {
        crate::urdf::write_urdf(path, &model, run.robot)?;
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{name}: {k} frames, {} bodies; pipeline {:.2} ms/frame median",
        model.bodies.len(),
        timing.pipeline_ms_median
    );
    for j in &model.joints {
        write_joint(&mut s, j);
    }
    print!("{s}");
    match &urdf_path {
        Some(urdf) => println!("wrote {} and {}", model_path.display(), urdf.display()),
        None => println!(
            "wrote {} (no bodies, so no model.urdf)",
            model_path.display()
        ),
    }
    let rrd = rrd.finish();
    if let Ok(Some(rrd)) = &rrd {
        println!("wrote {rrd}");
    }
    failure.map_or(rrd.map(|_| ()), |e| {
        Err(e.context(format!(
            "{name}: the {what} went bad; the model of the {k} frames before was written to {}",
            model_path.display()
        )))
    })
}

/// The arm mask of frame `k` from `dir`, checked against the frame's size.
fn read_arm_mask(
    dir: &Path,
    k: usize,
    (w, h): (usize, usize),
) -> anyhow::Result<vision_core::image::Image<u8>> {
    let path = dir.join(format!("{k:06}.png"));
    let mask = ipercept_rgbd::png_io::read_mask_png(&path)
        .map_err(|e| anyhow!("frame {k}: arm mask {}: {e}", path.display()))?;
    if (mask.width(), mask.height()) != (w, h) {
        bail!(
            "frame {k}: arm mask {} is {}x{} but the frame is {w}x{h}",
            path.display(),
            mask.width(),
            mask.height()
        );
    }
    Ok(mask)
}
