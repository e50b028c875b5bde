//! `ipercept live`: the pipelines on live sensors.
//!
//! - `--webcam DEVICE` (feature `webcam`, V4L2): paper 001's motion segmentation
//!   ([`MotionSegmenter`]) frame by frame on the colour images, one line per frame on stdout
//!   (`frame K t T s: N templates, M moving px[, new template L]`) and each frame's template
//!   masks in `OUT/mask/<frame, 6 digits>.png` (label 1 = the manipulator), as
//!   `ipercept segment --method motion` writes them.
//! - `--openni2 [URI]` (feature `openni2`) and `--realsense [SERIAL]` (feature `realsense`):
//!   the online RGB-D pipeline of `ipercept run` (the same code path,
//!   [`crate::online::run_source`]) with the device's intrinsics; `OUT/model.json` is written
//!   every [`crate::events::CHECKPOINT_FRAMES`] frames and at the end, `OUT/model.urdf` at the end.
//!
//! - `--ur HOST` with an RGB-D sensor: also the loop of `demo --interact` on a Universal Robots
//!   arm whose gripper holds a handle ([`crate::interact::run_on_ur`]), `OUT/interaction.json`
//!   at the end.
//!
//! Runs until `--frames N` frames are processed, the sensor fails or the user stops it (Ctrl-C;
//! the masks and the last checkpoint stay). A sensor that is not there, or a build without its
//! feature, is a one-line error naming the device (exit code 2).

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use vision_core::image::{Image, ImageView};
use vision_core::online::OnlineParams;
use vision_core::templates::MotionSegmenter;

use ipercept_webcam::RgbFrame;

use crate::segment::MotionOptions;

/// The sensor of a live run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Device {
    /// A V4L2 camera, e.g. `/dev/video0`.
    Webcam(PathBuf),
    /// An OpenNI2 sensor by URI, or the first one.
    OpenNi2(Option<String>),
    /// A RealSense camera by serial number, or the first one.
    RealSense(Option<String>),
}

/// Options of [`run`].
#[derive(Debug, Clone)]
// The RGB-D fields are unused in a build without an RGB-D sensor feature.
#[cfg_attr(not(any(feature = "openni2", feature = "realsense")), allow(dead_code))]
pub struct LiveOptions {
    /// Stop after this many frames (default: run until stopped).
    pub frames: Option<usize>,
    /// RGB-D: features kept alive.
    pub features: usize,
    /// RGB-D: estimator parameters.
    pub params: OnlineParams,
    /// RGB-D: intrinsics that override the device's.
    pub intrinsics: Option<vision_core::camera::Pinhole>,
    /// Webcam: the motion segmenter's thresholds.
    pub motion: MotionOptions,
    /// RGB-D: the Rerun recording (`OUT/run.rrd` by default).
    pub rrd: crate::rrd::RrdArgs,
    /// RGB-D: close the loop of `demo --interact` on this Universal Robots arm.
    pub ur: Option<crate::interact::UrInteract>,
}

/// `ipercept live`.
///
/// # Errors
/// The device cannot be opened (or this build lacks its feature), a frame fails, or the output
/// cannot be written.
pub fn run(device: &Device, opts: &LiveOptions, out: &Path) -> anyhow::Result<()> {
    if let (Device::Webcam(path), Some(_)) = (device, &opts.ur) {
        anyhow::bail!(
            "{}: --ur needs an RGB-D sensor (--openni2 or --realsense): the model's joints are \
             metric only with depth",
            path.display()
        );
    }
    match device {
        Device::Webcam(path) => run_webcam(path, opts, out),
        Device::OpenNi2(uri) => run_openni2(uri.as_deref(), opts, out),
        Device::RealSense(serial) => run_realsense(serial.as_deref(), opts, out),
    }
}

fn run_webcam(path: &Path, opts: &LiveOptions, out: &Path) -> anyhow::Result<()> {
    let mut cam = ipercept_webcam::Webcam::open(path)?;
    let (w, h) = cam.size();
    let device = path.display().to_string();
    eprintln!(
        "{device}: {w}x{h} {:?}, paper 001 motion segmentation",
        cam.pixel_format()
    );
    let capture = |frame: &mut RgbFrame| cam.capture_into(frame).map_err(anyhow::Error::from);
    let k = segment_stream(&device, (w, h), capture, opts, out)?;
    println!("{device}: {k} frames; wrote {}", out.join("mask").display());
    Ok(())
}

/// Paper 001's motion segmentation over the `w` × `h` frames `capture` fills, one at a time, as
/// they come: a line per frame on stdout and the template masks in `OUT/mask/`. Returns the
/// frames segmented (`opts.frames`, or until `capture` fails, which ends the run with its error).
fn segment_stream(
    device: &str,
    (w, h): (usize, usize),
    mut capture: impl FnMut(&mut RgbFrame) -> anyhow::Result<()>,
    opts: &LiveOptions,
    out: &Path,
) -> anyhow::Result<usize> {
    let mask_dir = out.join("mask");
    std::fs::create_dir_all(&mask_dir)
        .map_err(|e| anyhow!("cannot write {}: {e}", mask_dir.display()))?;
    let mut seg: MotionSegmenter = crate::segment::motion_segmenter(opts.motion, w, h)?;
    let mut frame = RgbFrame {
        t_secs: 0.0,
        sequence: 0,
        rgb: Image::new(w.max(1), h.max(1), [0u8; 3])?,
    };
    let mut k = 0;
    while opts.frames.is_none_or(|n| k < n) {
        capture(&mut frame).map_err(|e| e.context(format!("frame {k}")))?;
        let report = seg
            .push(frame.rgb.view())
            .map_err(|e| anyhow!("{device}: frame {k}: {e}"))?;
        let (fw, fh) = (frame.rgb.width(), frame.rgb.height());
        let mask = ImageView::new(fw, fh, fw, seg.labels()).map_err(|e| anyhow!("{e}"))?;
        ipercept_rgbd::png_io::write_mask_png(&mask_dir.join(format!("{k:06}.png")), mask)?;
        let created = report
            .created
            .map_or(String::new(), |l| format!(", new template {l}"));
        let state = if report.learning {
            String::from("learning the background")
        } else {
            format!(
                "{} templates, {} moving px",
                report.templates, report.moving_pixels
            )
        };
        println!("frame {k} t {:.3} s: {state}{created}", frame.t_secs);
        k += 1;
    }
    Ok(k)
}

/// The RGB-D pipeline of `ipercept run` on a live source.
#[cfg(any(feature = "openni2", feature = "realsense"))]
fn run_rgbd<S: vision_core::source::FrameSource>(
    source: &mut S,
    name: &str,
    opts: &LiveOptions,
    out: &Path,
) -> anyhow::Result<()> {
    let [fx, fy, cx, cy] = source.intrinsics().intrinsics();
    eprintln!("{name}: intrinsics fx {fx:.1} fy {fy:.1} cx {cx:.1} cy {cy:.1}");
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!(
            "{name}: Ctrl-C stops; model.json is written every {} frames",
            crate::events::CHECKPOINT_FRAMES
        );
    }
    let run = crate::online::SourceRun {
        name,
        what: "stream",
        robot: "live",
        frames: opts.frames,
    };
    let ropts = crate::online::RunOptions {
        features: opts.features,
        params: opts.params,
        arm_masks: None,
        rrd: opts.rrd.clone(),
    };
    match &opts.ur {
        Some(ur) => crate::interact::run_on_ur(source, &run, &ropts, ur, out),
        None => crate::online::run_source(source, &run, &ropts, out),
    }
}

#[cfg(feature = "openni2")]
fn run_openni2(uri: Option<&str>, opts: &LiveOptions, out: &Path) -> anyhow::Result<()> {
    let mut source = ipercept_rgbd::OpenNi2Source::open(uri, opts.intrinsics)?;
    for w in source.warnings() {
        eprintln!("warning: {w}");
    }
    let name = source.name().to_owned();
    run_rgbd(&mut source, &name, opts, out)
}

#[cfg(not(feature = "openni2"))]
fn run_openni2(uri: Option<&str>, _opts: &LiveOptions, _out: &Path) -> anyhow::Result<()> {
    Err(not_built(
        &uri.map_or_else(
            || String::from("OpenNI2 device (any)"),
            |u| format!("OpenNI2 device {u}"),
        ),
        "OpenNI2",
        "openni2",
    ))
}

#[cfg(feature = "realsense")]
fn run_realsense(serial: Option<&str>, opts: &LiveOptions, out: &Path) -> anyhow::Result<()> {
    let mut source = ipercept_rgbd::RealSenseSource::open(
        serial,
        ipercept_rgbd::realsense::RealSenseParams {
            intrinsics: opts.intrinsics,
            ..ipercept_rgbd::realsense::RealSenseParams::default()
        },
    )?;
    let name = source.name().to_owned();
    run_rgbd(&mut source, &name, opts, out)
}

#[cfg(not(feature = "realsense"))]
fn run_realsense(serial: Option<&str>, _opts: &LiveOptions, _out: &Path) -> anyhow::Result<()> {
    Err(not_built(
        &serial.map_or_else(
            || String::from("RealSense (any)"),
            |s| format!("RealSense {s}"),
        ),
        "RealSense",
        "realsense",
    ))
}

#[cfg(not(all(feature = "openni2", feature = "realsense")))]
fn not_built(device: &str, what: &str, feature: &str) -> anyhow::Error {
    anyhow!(
        "{device}: this ipercept was built without {what} support (build ipercept-cli with --features {feature})"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The webcam path on frames rendered as a camera would deliver them: its masks are the
    /// ones `ipercept segment --method motion` writes for the same frames (the paper 001
    /// pipeline, frame by frame either way), and the pusher's finger becomes a template.
    #[test]
    fn segment_stream_matches_offline_motion_segmentation() {
        const FRAMES: usize = 36;
        const RATE_HZ: f64 = 12.0;
        let dir = std::env::temp_dir().join(format!("ipercept-live-stream-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let motion = MotionOptions {
            // The finger's image size, as in the CLI test of `segment --method motion`.
            t_manip: Some(1450),
            ..MotionOptions::default()
        };
        let opts = LiveOptions {
            frames: Some(FRAMES),
            features: 150,
            params: OnlineParams::default(),
            intrinsics: None,
            motion,
            rrd: crate::rrd::RrdArgs {
                no_rrd: true,
                rrd_image_every: 5,
                ..crate::rrd::RrdArgs::default()
            },
            ur: None,
        };
        let scene = crate::sim::load_scene("pusher").unwrap();
        let mut renderer = ipercept_sim::render::Renderer::new(scene).unwrap();
        let mut rendered = renderer.new_frame();
        let size = (rendered.width as usize, rendered.height as usize);
        let mut k = 0;
        let capture = |frame: &mut RgbFrame| {
            let t = ipercept_sim::groundtruth::frame_time(k, RATE_HZ);
            renderer.render_into(&mut rendered, t);
            let view = rendered.rgb_view();
            for (dst, src) in frame.rgb.data_mut().iter_mut().zip(view.data()) {
                *dst = *src;
            }
            frame.t_secs = t;
            k += 1;
            Ok(())
        };
        let live_dir = dir.join("live");
        let done = segment_stream("pusher", size, capture, &opts, &live_dir).unwrap();
        assert_eq!(done, FRAMES);

        let offline_dir = dir.join("offline");
        crate::segment::run(
            "pusher",
            crate::segment::Method::Motion,
            Some(FRAMES),
            RATE_HZ,
            vision_core::segment::GraphSegmentParams::default(),
            motion,
            &offline_dir,
        )
        .unwrap();
        let mut labelled = 0;
        for f in 0..FRAMES {
            let name = format!("mask/{f:06}.png");
            let live = ipercept_rgbd::png_io::read_mask_png(&live_dir.join(&name)).unwrap();
            let offline = ipercept_rgbd::png_io::read_mask_png(&offline_dir.join(&name)).unwrap();
            assert_eq!(live, offline, "frame {f}");
            labelled += live.data().iter().filter(|&&l| l == 1).count();
        }
        assert!(labelled > 0, "the manipulator's template never appears");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
