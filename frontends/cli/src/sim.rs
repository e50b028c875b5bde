//! `ipercept sim render`: a simulated scene to a TUM RGB-D folder with ground truth.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use ipercept_rgbd::{CameraInfo, TumWriter};
use ipercept_sim::groundtruth::{frame_time, GroundTruth};
use ipercept_sim::render::{RenderedFrame, Renderer, SensorNoise};
use ipercept_sim::scene::{NoiseLevel, Scene};
use vision_core::camera::Pinhole;
use vision_core::image::{Image, ImageView};
use vision_core::source::RgbdFrame;

/// The options of `ipercept sim render`.
pub struct RenderArgs {
    pub scene: String,
    pub out: PathBuf,
    pub seed: Option<u64>,
    pub noise: Option<String>,
    pub frames: Option<usize>,
    pub rate: f64,
}

/// A built-in scene by name, else a TOML file.
pub(crate) fn load_scene(arg: &str) -> anyhow::Result<Scene> {
    if let Some(scene) = Scene::builtin(arg) {
        return Ok(scene);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!(
            "{arg}: no such scene file, and not a built-in scene ({})",
            ipercept_sim::scene::BUILTIN_NAMES.join(", ")
        );
    }
    Scene::from_toml_file(path).with_context(|| format!("{arg}: invalid scene"))
}

/// Renders the scene frame by frame into `out`; each frame is on disk before the next is
/// rendered, so an interrupted run leaves a valid shorter recording.
pub fn render(args: &RenderArgs) -> anyhow::Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!(
            "--rate {}: must be a positive number of frames per second",
            args.rate
        );
    }
    let mut scene = load_scene(&args.scene)?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    if let Some(name) = &args.noise {
        scene.noise = NoiseLevel::from_name(name)
            .with_context(|| format!("--noise {name}: expected none, low, default or high"))?;
    }
    let frames = args
        .frames
        .unwrap_or_else(|| (scene.duration_secs * args.rate).round() as usize + 1);
    if frames == 0 {
        bail!("--frames 0: nothing to render");
    }
    let cam = &scene.camera;
    let pinhole = Pinhole::new(cam.fx, cam.fy, cam.cx, cam.cy)
        .with_context(|| format!("{}: invalid camera", args.scene))?;
    let (width, height) = (cam.width, cam.height);
    let truth = GroundTruth::from_scene(&scene, args.rate, frames);
    let noise = SensorNoise::from_level(scene.noise);
    let mut renderer =
        Renderer::new(scene).with_context(|| format!("{}: invalid scene", args.scene))?;
    renderer.set_noise(noise);

    let mut writer = TumWriter::create(&args.out)
        .with_context(|| format!("{}: cannot create the recording", args.out.display()))?;
    CameraInfo::new(width, height, pinhole)
        .write(args.out.join("camera.yaml"))
        .with_context(|| format!("{}: cannot write camera.yaml", args.out.display()))?;
    let mut frame: RenderedFrame = renderer.new_frame();
    // One frame's buffers, refilled in place for every frame.
    let (w, h) = (width as usize, height as usize);
    let mut rgbd = RgbdFrame {
        t_secs: 0.0,
        rgb: Image::new(w, h, [0u8; 3])?,
        depth_m: Image::new(w, h, f32::NAN)?,
    };
    for index in 0..frames {
        let t = frame_time(index, args.rate);
        renderer.render_into(&mut frame, t);
        fill_rgbd(&frame, t, &mut rgbd)?;
        let mask = ImageView::new(
            frame.width as usize,
            frame.height as usize,
            frame.width as usize,
            &frame.mask,
        )?;
        writer
            .write_frame(&rgbd, Some(mask))
            .with_context(|| format!("{}: cannot write frame {index}", args.out.display()))?;
    }
    let json = truth.to_json()?;
    write_atomically(&args.out.join("groundtruth.json"), json.as_bytes())?;
    println!(
        "wrote {frames} frames ({width}x{height}) to {}",
        args.out.display()
    );
    Ok(())
}

/// Copies a rendered frame into the writer's frame buffers.
fn fill_rgbd(frame: &RenderedFrame, t: f64, rgbd: &mut RgbdFrame) -> anyhow::Result<()> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let (ew, eh) = (rgbd.rgb.view().width(), rgbd.rgb.view().height());
    if (ew, eh) != (w, h) || frame.depth_m.len() != w * h || frame.rgb.len() != 3 * w * h {
        bail!("rendered frame is {w}x{h}, expected the camera's {ew}x{eh}");
    }
    for (dst, src) in rgbd
        .rgb
        .data_mut()
        .iter_mut()
        .zip(frame.rgb.chunks_exact(3))
    {
        *dst = [src[0], src[1], src[2]];
    }
    rgbd.depth_m.data_mut().copy_from_slice(&frame.depth_m);
    rgbd.t_secs = t;
    Ok(())
}

/// Writes `bytes` to a temporary file beside `path` and renames it into place.
fn write_atomically(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}
