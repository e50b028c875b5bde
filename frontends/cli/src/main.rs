//! `ipercept`: interactive perception of articulated objects from the command line.

mod bench;
mod classify;
mod config;
mod demo;
mod eval;
mod events;
mod interact;
mod live;
mod online;
mod planar;
mod planar_exec;
mod robot;
mod rrd;
mod segment;
mod sim;
mod urdf;

// The file formats live in the library target, where the fuzz targets reach them.
use ipercept_cli::formats;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{ArgGroup, CommandFactory, Parser, Subcommand};

/// Exit code for bad usage or bad input (clap uses the same for usage errors).
const EXIT_BAD_INPUT: u8 = 2;

/// Interactive perception of articulated objects: rigid bodies, their motion and the joints between them.
#[derive(Debug, Parser)]
#[command(name = "ipercept", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Find the bodies and joints of a simulated articulated scene online and compare them with
    /// the ground truth.
    #[command(long_about = DEMO_HELP)]
    Demo {
        /// A built-in scene (cabinet, drawer, door, book, umbrella, arm2, laptop, globe,
        /// cabinet-book, ...) or a scene TOML file.
        #[arg(default_value = "cabinet", conflicts_with = "points")]
        scene: String,
        /// Instead: a two-body 3-D point scene of this joint type, straight into levels 2-3.
        #[arg(long, value_enum, value_name = "KIND")]
        points: Option<demo::Scene>,
        /// Seed of the scene's textures, motion and noise (default: the scene's; 0 for points).
        #[arg(long)]
        seed: Option<u64>,
        /// Sensor noise: none, low, default or high (default: the scene's).
        #[arg(long)]
        noise: Option<String>,
        /// Frames (default: the whole scene).
        #[arg(long)]
        frames: Option<usize>,
        /// Frame rate (Hz).
        #[arg(long, default_value_t = 30.0)]
        rate: f64,
        /// Level 1: how features are tracked.
        #[arg(long, value_enum, default_value_t = online::Tracker::Klt)]
        tracker: online::Tracker,
        /// Features kept alive [default: 150; 300 with --interact, where the arm moves one part
        /// slowly and part discovery needs f_min = 15 agreeing features on it].
        #[arg(long)]
        features: Option<usize>,
        /// Estimator parameters from a TOML file (keys: see `ipercept_cli` config docs).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Directory for model.json, model.urdf and groundtruth.json (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
        #[command(flatten)]
        rrd: rrd::RrdArgs,
        /// Close the loop: the sim arm takes the handle and moves it as the online model
        /// decides (explore until the axis is known, then drive to the target); writes
        /// interaction.json too. The scene's scripted motion is removed.
        #[arg(long, conflicts_with = "points")]
        interact: bool,
        /// --interact: how exploration chooses its directions.
        #[arg(long, value_enum, default_value_t = interact::PolicyArg::Active, requires = "interact")]
        policy: interact::PolicyArg,
        /// --interact: let go of the handle at this time (s), a slipping grasp (the run must
        /// report the fault).
        #[arg(long, value_name = "SECS", requires = "interact")]
        slip_at: Option<f64>,
        /// --interact: the longest run (s of simulated time).
        #[arg(
            long,
            value_name = "SECS",
            default_value_t = 40.0,
            requires = "interact"
        )]
        max_secs: f64,
        /// --interact: the revolute target (deg from rest).
        #[arg(
            long,
            value_name = "DEG",
            default_value_t = 45.0,
            requires = "interact"
        )]
        target_deg: f64,
        /// --interact: the prismatic target (m from rest).
        #[arg(long, value_name = "M", default_value_t = 0.15, requires = "interact")]
        target_m: f64,
    },
    /// Run the online estimator over a TUM RGB-D recording and write model.json and model.urdf.
    Run {
        /// The recording folder (rgb.txt, depth.txt or associations.txt, rgb/, depth/).
        #[arg(long, value_name = "DIR")]
        input: PathBuf,
        /// ROS camera_info YAML (default: INPUT/camera.yaml).
        #[arg(long, value_name = "FILE", conflicts_with = "intrinsics")]
        camera: Option<PathBuf>,
        /// Pinhole intrinsics instead of a camera file: fx,fy,cx,cy (px).
        #[arg(long, value_name = "FX,FY,CX,CY")]
        intrinsics: Option<String>,
        /// Features kept alive.
        #[arg(long, default_value_t = 150)]
        features: usize,
        /// Estimator parameters from a TOML file.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Masks of the robot's arm, DIR/<frame index, 6 digits>.png (8-bit, nonzero = arm),
        /// one per frame: features keep off the arm.
        #[arg(long, value_name = "DIR")]
        arm_mask: Option<PathBuf>,
        /// Directory for model.json and model.urdf (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
        #[command(flatten)]
        rrd: rrd::RrdArgs,
    },
    /// Segment the moving rigid bodies of a colour recording into per-frame label masks.
    Segment {
        /// The method: `graph` (paper 000: feature trajectories, six predictors, min-cut
        /// clusters, fixation-based segmentation) or `motion` (paper 001: pixel motion model,
        /// motion templates, accumulation, max-flow).
        #[arg(long, value_enum, default_value_t = segment::Method::Graph)]
        method: segment::Method,
        /// A recording folder (rgb.txt and rgb/; depth is not used), or a built-in scene name
        /// or scene TOML file rendered in process.
        #[arg(long, value_name = "DIR|SCENE")]
        input: String,
        /// Features kept alive.
        #[arg(long, default_value_t = 300)]
        features: usize,
        /// Frames of the sliding interaction window.
        #[arg(long, default_value_t = 30)]
        window: usize,
        /// Segment only the first N frames (default: all).
        #[arg(long)]
        frames: Option<usize>,
        /// Frame rate at which a scene is rendered (paper 001's camera: 12).
        #[arg(long, default_value_t = 30.0)]
        rate: f64,
        /// `motion`: unexplained moving pixels that make a new object (default: the paper's 400
        /// scaled from 640x480 to the image).
        #[arg(long, value_name = "PIXELS")]
        t_motion: Option<u32>,
        /// `motion`: moving pixels that make the manipulator's template, the first one
        /// (default: the paper's 7000 scaled from 640x480; set it from the arm's image size).
        #[arg(long, value_name = "PIXELS")]
        t_manip: Option<u32>,
        /// `motion`: no accumulation of motion into the templates (for comparison).
        #[arg(long)]
        no_accumulation: bool,
        /// `graph`: cluster with the fast HCS for local graphs (half-mean-degree rule with
        /// low-degree peeling; ~10x faster on 500 features) instead of exact HCS.
        #[arg(long)]
        fast_hcs: bool,
        /// Directory for mask/ and clusters.json (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
    },
    /// Paper 002: classification of unknown objects by interaction. Learns every object of a
    /// simulated set, pushes each from its skeleton's end points to find its revolute joints,
    /// then matches a shuffled second presentation by colour histogram, revolute joints and
    /// extremities, vision only and vision + interaction; prints both match matrices and writes
    /// OUT/classify.json.
    Classify {
        /// The object set: stuffed (eight stuffed animals), socks (five socks and shoes) or
        /// pliers (rigid, articulated).
        #[arg(long, value_name = "SET")]
        set: String,
        /// Seed of the queries' shuffled order.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Directory for classify.json (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
    },
    /// Paper 003: the planar kinematic model (links, joints, lengths, angles) of a tool pushed on
    /// a table, seen from above; writes OUT/planar.json.
    Planar {
        /// A recording folder (rgb.txt and rgb/; depth is not used), or a built-in scene name
        /// (scissors, shears, pliers, stapler, pliers2, ...) or scene TOML file rendered in
        /// process. Features are selected in the first frame, before the interaction.
        #[arg(long, value_name = "DIR|SCENE")]
        input: String,
        /// Frame rate at which a scene is rendered.
        #[arg(long, default_value_t = 15.0)]
        rate: f64,
        /// Angle between two links that the push plan aims at (degrees; the paper's 90).
        #[arg(long, default_value_t = 90.0)]
        target_deg: f64,
        /// After the model is made, the sim arm carries out the push plan in closed loop (a
        /// simulated scene only); planar.json then also holds final_angle_deg (the model's)
        /// and true_final_angle_deg.
        #[arg(long)]
        execute: bool,
        /// Directory for planar.json (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
    },
    /// Run on a live sensor: a webcam through paper 001's motion segmentation, or an RGB-D
    /// sensor through the online pipeline of `run`.
    #[command(long_about = LIVE_HELP)]
    #[command(group(ArgGroup::new("device").required(true).args(["webcam", "openni2", "realsense"])))]
    Live {
        /// A V4L2 webcam, e.g. /dev/video0 (build feature `webcam`).
        #[arg(long, value_name = "DEVICE")]
        webcam: Option<PathBuf>,
        /// An OpenNI2 RGB-D sensor (Xtion, Carmine, Astra) by URI; the first one without URI
        /// (build feature `openni2`).
        #[arg(long, value_name = "URI", num_args = 0..=1, default_missing_value = "")]
        openni2: Option<String>,
        /// An Intel RealSense camera by serial number; the first one without (build feature
        /// `realsense`).
        #[arg(long, value_name = "SERIAL", num_args = 0..=1, default_missing_value = "")]
        realsense: Option<String>,
        /// Stop after N frames (default: run until stopped with Ctrl-C).
        #[arg(long, value_name = "N")]
        frames: Option<usize>,
        /// RGB-D: ROS camera_info YAML that overrides the device's intrinsics.
        #[arg(long, value_name = "FILE", conflicts_with = "intrinsics")]
        camera: Option<PathBuf>,
        /// RGB-D: pinhole intrinsics fx,fy,cx,cy (px) that override the device's.
        #[arg(long, value_name = "FX,FY,CX,CY")]
        intrinsics: Option<String>,
        /// RGB-D: features kept alive.
        #[arg(long, default_value_t = 150)]
        features: usize,
        /// RGB-D: estimator parameters from a TOML file.
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Webcam: unexplained moving pixels that make a new object (default: paper 001's 400
        /// scaled from 640x480 to the image).
        #[arg(long, value_name = "PIXELS")]
        t_motion: Option<u32>,
        /// Webcam: moving pixels that make the manipulator's template (default: paper 001's
        /// 7000 scaled from 640x480).
        #[arg(long, value_name = "PIXELS")]
        t_manip: Option<u32>,
        /// RGB-D: close the loop of `demo --interact` on the Universal Robots arm at HOST, whose
        /// gripper holds the handle of the part to explore (needs --base-from-camera and
        /// --workspace).
        #[arg(long, value_name = "HOST", requires_all = ["base_from_camera", "workspace"])]
        ur: Option<String>,
        /// --ur: the robot's RTDE and URScript ports.
        #[arg(
            long,
            value_name = "RTDE,SCRIPT",
            default_value = "30004,30002",
            requires = "ur"
        )]
        ur_ports: String,
        /// --ur: the camera's pose in the arm's base frame (hand-eye calibration): position (m)
        /// and unit quaternion.
        #[arg(
            long,
            value_name = "X,Y,Z,QX,QY,QZ,QW",
            requires = "ur",
            allow_hyphen_values = true
        )]
        base_from_camera: Option<String>,
        /// --ur: the safety envelope's workspace box for the tool (m, base frame).
        #[arg(
            long,
            value_name = "MINX,MINY,MINZ,MAXX,MAXY,MAXZ",
            requires = "ur",
            allow_hyphen_values = true
        )]
        workspace: Option<String>,
        /// --ur: how exploration chooses its directions.
        #[arg(long, value_enum, default_value_t = interact::PolicyArg::Active, requires = "ur")]
        policy: interact::PolicyArg,
        /// --ur: the revolute target (deg from rest).
        #[arg(long, value_name = "DEG", default_value_t = 45.0, requires = "ur")]
        target_deg: f64,
        /// --ur: the prismatic target (m from rest).
        #[arg(long, value_name = "M", default_value_t = 0.15, requires = "ur")]
        target_m: f64,
        /// --ur: the longest interaction (s).
        #[arg(long, value_name = "SECS", default_value_t = 60.0, requires = "ur")]
        max_secs: f64,
        /// Directory for mask/ (webcam) or model.json (RGB-D) (created if missing).
        #[arg(long, value_name = "DIR", default_value = "ipercept-out")]
        out: PathBuf,
        #[command(flatten)]
        rrd: rrd::RrdArgs,
    },
    /// Score a model.json against a groundtruth.json; prints the metrics as JSON.
    #[command(long_about = EVAL_HELP)]
    Eval {
        /// The estimated model (model.json); without it, only the masks are scored.
        #[arg(long, value_name = "FILE", required_unless_present = "masks")]
        model: Option<PathBuf>,
        /// The ground truth (groundtruth.json).
        #[arg(long, value_name = "FILE")]
        groundtruth: PathBuf,
        /// Estimated per-frame body-label masks, DIR/<frame index, 6 digits>.png (8-bit), e.g.
        /// from `ipercept segment`.
        #[arg(long, value_name = "DIR")]
        masks: Option<PathBuf>,
    },
    /// Time the hot paths on your own data (compare with `benches/peers/`).
    Bench {
        #[command(subcommand)]
        action: BenchAction,
    },
    /// Simulated articulated RGB-D scenes.
    Sim {
        #[command(subcommand)]
        action: SimAction,
    },
}

#[derive(Debug, Subcommand)]
enum BenchAction {
    /// Shi–Tomasi corners in A, KLT from A to B; prints one JSON object
    /// `{"features":N,"corners_ms":median,"klt_ms":median,"points":[[x0,y0,x1,y1,status],...]}`
    /// (KLT time includes building both pyramids; status 1 = tracked).
    Klt {
        /// The frame pair: two 8-bit PNG files (colour is converted to gray).
        #[arg(long, num_args = 2, value_names = ["A", "B"], required = true)]
        frames: Vec<PathBuf>,
        /// Maximum number of corners.
        #[arg(long, default_value_t = 500)]
        features: usize,
        /// Timed repetitions (medians are printed).
        #[arg(long, default_value_t = 20)]
        repeat: usize,
        /// Corner quality level relative to the best corner.
        #[arg(long, default_value_t = 0.01)]
        quality: f32,
        /// Minimum distance between corners (px).
        #[arg(long, default_value_t = 10.0)]
        min_distance: f32,
        /// KLT window side (px).
        #[arg(long, default_value_t = 21)]
        win: usize,
        /// Coarsest pyramid level (3 = four levels, as OpenCV's maxLevel).
        #[arg(long, default_value_t = 3)]
        max_level: usize,
    },
}

#[derive(Debug, Subcommand)]
enum SimAction {
    /// Render a scene to a TUM RGB-D folder with masks, camera.yaml and groundtruth.json.
    Render {
        /// A built-in scene (cabinet, drawer, door, book, umbrella, arm2, laptop, globe, cabinet-book,
        /// pusher, strike, train, scissors, pliers2, flapbox, shears, pliers, stapler) or a scene
        /// TOML file.
        scene: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Seed of textures and sensor noise (default: the scene's).
        #[arg(long)]
        seed: Option<u64>,
        /// Sensor noise level: none, low, default or high (default: the scene's).
        #[arg(long)]
        noise: Option<String>,
        /// Number of frames (default: the scene's duration at the frame rate, both ends included).
        #[arg(long)]
        frames: Option<usize>,
        /// Frame rate (Hz).
        #[arg(long, default_value_t = 30.0)]
        rate: f64,
    },
}

const DEMO_HELP: &str = "\
Estimate the joint of a simulated two-body scene and compare it with the ground truth.

Two rigid bodies of 50 points each (a static \"cabinet\" and a door or drawer in front of it) are
observed at 30 Hz with 3 mm Gaussian noise for 4 s: 0.5 s at rest, 3 s of motion, 0.5 s at rest.
revolute: the child turns 60° about a hinge; prismatic: it slides 20 cm; rigid: both bodies move
together; disconnected: the child moves freely. The rigid-body filters and the joint filters run
frame by frame, as an online estimator would.

Prints, per body pair, the selected joint type, the type probabilities, the axis, the axis point,
the joint value with their standard deviations, and the errors against the ground truth. Writes
OUT/model.json (the estimated model), OUT/model.urdf (the same as a URDF tree: see below) and
OUT/groundtruth.json (the scene's truth) in the formats of DESIGN.md; `ipercept eval` scores one
against the other.

model.urdf: one link per body (body_0, the static one, is the root), a maximum spanning tree of
the revolute, prismatic and rigid pairs weighted by their type probability, floating joints for
bodies connected to none; link frames camera-aligned, a revolute child's origin on its axis,
limits the observed range of motion.

Frames: everything is in the camera frame at t = 0 (metres, radians). Body frames coincide with the
camera frame at t = 0, so `cam_from_body` in groundtruth.json is each moving body's displacement
since t = 0. There are no images: model.json has empty `pixels`, groundtruth.json has no `camera`
and no rgb/depth/mask paths, and its bodies carry their `centroid` at t = 0.";

const LIVE_HELP: &str = "\
Run on a live sensor until --frames N frames are processed or Ctrl-C.

--webcam DEVICE: paper 001's motion segmentation frame by frame on the colour images (YUYV or
  RGB24 from V4L2, with the driver's timestamps); prints one line per frame and writes each
  frame's template masks to OUT/mask/<frame, 6 digits>.png (label 1 = the manipulator).
--openni2 [URI], --realsense [SERIAL]: the online RGB-D pipeline of `ipercept run` on the
  sensor's registered colour and depth, with its own intrinsics (or --intrinsics / --camera);
  writes OUT/model.json every 30 frames and at the end, OUT/model.urdf at the end.
--ur HOST (with --openni2 or --realsense): also the loop of `demo --interact` on a Universal
  Robots arm whose gripper already holds the handle of the part to explore: every frame the
  controller reads the tool pose over RTDE, steps on the model and sends a speedl through the
  driver's safety envelope (--workspace, the tool's box in the base frame); --base-from-camera
  is the hand-eye calibration. Ends when the controller is done, after --max-secs, or at
  --frames; the arm is stopped whatever ended the run, and OUT/interaction.json is written
  (final_true null: the truth is not known on hardware).

Each sensor needs its cargo feature of ipercept-cli (webcam, openni2, realsense; off by
default). A sensor that is not connected, or a build without its feature, is a one-line error
naming the device, exit code 2.";

const EVAL_HELP: &str = "\
Score a model.json against a groundtruth.json; prints the metrics as JSON on stdout:

  {\"joints\":[{\"parent\",\"child\",\"true_type\",\"estimated_type\",\"type_correct\",
    \"axis_error_deg\",\"point_error_m\",\"value_rms\",\"value_frames\"}],
   \"bodies\":[{\"id\",\"name\",\"matched\",\"pixel_agreement\",\"iou\",\"iou_label\"}]}

Bodies: each model body is matched to the ground-truth body that its `pixels` samples
([frame, u, v]) fall on most often in the ground-truth masks (mask/ beside groundtruth.json);
a body without samples, or ground truth without masks, matches the body with its own id.
pixel_agreement is the fraction of the matched bodies' samples on that body.

Joints: one entry per ground-truth joint (p, c). The model joint whose bodies match (p, c) is
used; one matching (c, p) counts with its joint values negated. A pair the model does not
list counts as estimated \"disconnected\". Metrics that do not apply are null.

--masks DIR: estimated label masks DIR/000000.png ... (8-bit, any labels). iou is the pooled
  IoU over all frames present in both of the best estimated label against each true body.
  Without --model (e.g. on the masks of `ipercept segment`), only the masks are scored.

axis_error_deg: angle between estimated and true axis, sign-agnostic (min(a, 180° - a)), when both
  joints have an axis.
point_error_m: for revolute joints, the distance from the estimated axis line to the true axis
  point closest to the child body's centroid (the `centroid` of the ground-truth body; when the
  file does not give one, the true axis `point` itself is used).
value_rms: RMS of the joint-value error (rad or m) over the frames present in both the ground
  truth and the model's trajectory (matched by timestamp within 1 µs) after convergence, i.e.
  where the true value has reached 25 % of its largest magnitude; true values count from the
  first frame's (an estimator measures from where it first saw the joint); the estimated
  value's sign follows its axis. Only when the estimated type equals the true type and is revolute or
  prismatic; value_frames counts the frames used.

Exit code 2 with a one-line cause when a file is missing or not valid.";

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Demo {
            scene,
            points,
            seed,
            noise,
            frames,
            rate,
            tracker,
            features,
            config,
            out,
            rrd,
            interact,
            policy,
            slip_at,
            max_secs,
            target_deg,
            target_m,
        } => match points {
            Some(kind) => demo::run(kind, seed.unwrap_or(0), &out, &rrd),
            None => {
                let noise = noise
                    .map(|n| {
                        ipercept_sim::scene::NoiseLevel::from_name(&n).ok_or_else(|| {
                            anyhow::anyhow!("--noise {n}: expected none, low, default or high")
                        })
                    })
                    .transpose()?;
                let opts = online::SceneOptions {
                    seed,
                    noise,
                    frames,
                    rate,
                    tracker,
                    features: features.unwrap_or(if interact { 300 } else { 150 }),
                    params: config::online_params(config.as_deref())?,
                    rrd,
                };
                if interact {
                    let target = kinematics_core::interact::Target {
                        revolute_rad: target_deg.to_radians(),
                        prismatic_m: target_m,
                    };
                    if !(target.revolute_rad.is_finite() && target.prismatic_m.is_finite()) {
                        anyhow::bail!("--target-deg and --target-m must be finite");
                    }
                    let iopts = interact::InteractOptions {
                        policy,
                        slip_at_secs: slip_at,
                        max_secs,
                        params: kinematics_core::interact::InteractParams::default(),
                        target,
                    };
                    interact::run(&scene, &opts, &iopts, &out)
                } else {
                    online::run_scene(&scene, &opts, &out)
                }
            }
        },
        Command::Run {
            input,
            camera,
            intrinsics,
            features,
            config,
            arm_mask,
            out,
            rrd,
        } => {
            let pinhole = match (intrinsics, camera) {
                (Some(text), _) => ipercept_rgbd::parse_intrinsics(&text)
                    .map_err(|e| anyhow::anyhow!("--intrinsics {text}: {e}"))?,
                (None, Some(file)) => ipercept_rgbd::CameraInfo::read(&file)?.camera,
                (None, None) => {
                    ipercept_rgbd::CameraInfo::read(input.join("camera.yaml"))
                        .map_err(|e| {
                            anyhow::anyhow!("{e} (give --camera FILE or --intrinsics fx,fy,cx,cy)")
                        })?
                        .camera
                }
            };
            let params = config::online_params(config.as_deref())?;
            online::run_recording(
                &input,
                pinhole,
                &online::RunOptions {
                    features,
                    params,
                    arm_masks: arm_mask,
                    rrd,
                },
                &out,
            )
        }
        Command::Segment {
            method,
            input,
            features,
            window,
            frames,
            rate,
            t_motion,
            t_manip,
            no_accumulation,
            fast_hcs,
            out,
        } => segment::run(
            &input,
            method,
            frames,
            rate,
            vision_core::segment::GraphSegmentParams {
                features,
                window_frames: window,
                hcs: if fast_hcs {
                    vision_core::segment::GraphSegmentParams::FAST_HCS
                } else {
                    vision_core::segment::GraphSegmentParams::default().hcs
                },
                ..vision_core::segment::GraphSegmentParams::default()
            },
            segment::MotionOptions {
                t_motion,
                t_manip,
                no_accumulation,
            },
            &out,
        ),
        Command::Classify { set, seed, out } => classify::run(&set, seed, &out),
        Command::Planar {
            input,
            rate,
            target_deg,
            execute,
            out,
        } => planar::run(&input, rate, target_deg, execute, &out),
        Command::Live {
            webcam,
            openni2,
            realsense,
            frames,
            camera,
            intrinsics,
            features,
            config,
            t_motion,
            t_manip,
            ur,
            ur_ports,
            base_from_camera,
            workspace,
            policy,
            target_deg,
            target_m,
            max_secs,
            out,
            rrd,
        } => {
            let ur = match ur {
                None => None,
                Some(host) => {
                    // clap requires both with --ur.
                    let pose = base_from_camera.unwrap_or_default();
                    let base_from_cam = interact::parse_pose(&pose)
                        .map_err(|e| anyhow::anyhow!("--base-from-camera {pose}: {e}"))?;
                    let space = workspace.unwrap_or_default();
                    let workspace = interact::parse_workspace(&space)
                        .map_err(|e| anyhow::anyhow!("--workspace {space}: {e}"))?;
                    if !(max_secs.is_finite() && max_secs > 0.0) {
                        anyhow::bail!("--max-secs {max_secs}: must be positive");
                    }
                    let ports = interact::parse_ports(&ur_ports)
                        .map_err(|e| anyhow::anyhow!("--ur-ports {ur_ports}: {e}"))?;
                    Some(interact::UrInteract {
                        host,
                        ports,
                        base_from_cam,
                        workspace,
                        opts: interact::InteractOptions {
                            policy,
                            slip_at_secs: None,
                            max_secs,
                            params: kinematics_core::interact::InteractParams::default(),
                            target: kinematics_core::interact::Target {
                                revolute_rad: target_deg.to_radians(),
                                prismatic_m: target_m,
                            },
                        },
                    })
                }
            };
            let intrinsics = match (intrinsics, camera) {
                (Some(text), _) => Some(
                    ipercept_rgbd::parse_intrinsics(&text)
                        .map_err(|e| anyhow::anyhow!("--intrinsics {text}: {e}"))?,
                ),
                (None, Some(file)) => Some(ipercept_rgbd::CameraInfo::read(&file)?.camera),
                (None, None) => None,
            };
            let named = |s: String| (!s.is_empty()).then_some(s);
            let device = match (webcam, openni2, realsense) {
                (Some(path), _, _) => live::Device::Webcam(path),
                (None, Some(uri), _) => live::Device::OpenNi2(named(uri)),
                (None, None, Some(serial)) => live::Device::RealSense(named(serial)),
                // clap requires one of the three.
                (None, None, None) => anyhow::bail!("give --webcam, --openni2 or --realsense"),
            };
            let opts = live::LiveOptions {
                frames,
                features,
                params: config::online_params(config.as_deref())?,
                intrinsics,
                motion: segment::MotionOptions {
                    t_motion,
                    t_manip,
                    no_accumulation: false,
                },
                rrd,
                ur,
            };
            live::run(&device, &opts, &out)
        }
        Command::Eval {
            model,
            groundtruth,
            masks,
        } => {
            let m = match &model {
                Some(path) => formats::read_model(path)?,
                // Masks alone: a model with no bodies or joints.
                None => formats::Model {
                    format: formats::MODEL_FORMAT.to_string(),
                    frames: 0,
                    bodies: Vec::new(),
                    joints: Vec::new(),
                    timing: None,
                },
            };
            let g = formats::read_groundtruth(&groundtruth)?;
            let gt_dir = groundtruth.parent().unwrap_or(std::path::Path::new("."));
            let estimated = masks
                .as_deref()
                .map(|dir| eval::read_estimated_masks(&g, dir))
                .transpose()?;
            // Masks are read one frame at a time for matching; for IoU, the frames with an
            // estimated mask.
            let matches = eval::match_bodies_in(&m, &g, gt_dir)?;
            let iou = estimated
                .map(|estimated| {
                    let truth = eval::read_truth_masks(&g, gt_dir, estimated.keys().copied())?;
                    eval::segmentation_iou(&eval::MaskInputs { truth, estimated })
                })
                .transpose()?;
            let metrics = eval::evaluate_with(&m, &g, &matches, iou.as_ref());
            println!("{}", serde_json::to_string_pretty(&metrics)?);
            Ok(())
        }
        Command::Bench {
            action:
                BenchAction::Klt {
                    frames,
                    features,
                    repeat,
                    quality,
                    min_distance,
                    win,
                    max_level,
                },
        } => bench::klt(&bench::KltBenchArgs {
            frames,
            features,
            repeat,
            quality,
            min_distance,
            win,
            max_level,
        }),
        Command::Sim {
            action:
                SimAction::Render {
                    scene,
                    out,
                    seed,
                    noise,
                    frames,
                    rate,
                },
        } => sim::render(&sim::RenderArgs {
            scene,
            out,
            seed,
            noise,
            frames,
            rate,
        }),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => Cli::command().print_help().map_err(anyhow::Error::from),
        Some(command) => run(command),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
