//! `ipercept bench klt`: time corner detection and KLT tracking on a frame pair, so that anyone
//! can compare with OpenCV on their own machine (`benches/peers/klt_opencv.py` does it).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use ipercept_rgbd::png_io::read_rgb_png;
use vision_core::corners::{CornerDetector, CornerParams};
use vision_core::image::{gray_from_rgb, Image};
use vision_core::klt::{KltParams, KltTracker, Track};

/// The options of `ipercept bench klt`.
pub struct KltBenchArgs {
    pub frames: Vec<PathBuf>,
    pub features: usize,
    pub repeat: usize,
    pub quality: f32,
    pub min_distance: f32,
    pub win: usize,
    pub max_level: usize,
}

fn read_gray(path: &Path) -> anyhow::Result<Image<u8>> {
    let rgb = read_rgb_png(path)?;
    let mut gray = Image::new(rgb.width(), rgb.height(), 0u8)?;
    gray_from_rgb(rgb.view(), gray.view_mut())?;
    Ok(gray)
}

fn median_ms(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Runs the benchmark and prints one JSON object on stdout.
pub fn klt(args: &KltBenchArgs) -> anyhow::Result<()> {
    let [a_path, b_path] = args.frames.as_slice() else {
        bail!("--frames needs exactly two PNG files (A B)");
    };
    if args.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let a = read_gray(a_path)?;
    let b = read_gray(b_path)?;
    if (a.width(), a.height()) != (b.width(), b.height()) {
        bail!(
            "{} is {}x{} but {} is {}x{}",
            a_path.display(),
            a.width(),
            a.height(),
            b_path.display(),
            b.width(),
            b.height()
        );
    }
    let corner_params = CornerParams {
        quality_level: args.quality,
        min_distance_px: args.min_distance,
    };
    corner_params.validate()?;
    let klt_params = KltParams {
        win_size: args.win,
        max_level: args.max_level,
        ..KltParams::default()
    };
    let mut detector = CornerDetector::new(corner_params);
    let mut tracker = KltTracker::new(klt_params)?;
    let mut corners = vec![[0.0f32; 2]; args.features];
    let mut tracks = vec![Track::default(); args.features];
    let (mut corner_ms, mut klt_ms) = (Vec::new(), Vec::new());
    let mut n = 0;
    // One untimed round first: sizes the buffers (steady state is what a tracker sees).
    for round in 0..=args.repeat {
        let t0 = Instant::now();
        n = detector
            .detect(a.view(), None, &mut corners)
            .context("corner detection")?;
        let t1 = Instant::now();
        tracker.push_frame(a.view())?;
        tracker.push_frame(b.view())?;
        tracker.track(&corners[..n], None, &mut tracks[..n])?;
        let t2 = Instant::now();
        if round > 0 {
            corner_ms.push((t1 - t0).as_secs_f64() * 1e3);
            klt_ms.push((t2 - t1).as_secs_f64() * 1e3);
        }
    }
    let points: Vec<[f64; 5]> = corners[..n]
        .iter()
        .zip(&tracks[..n])
        .map(|(p, t)| {
            [
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(t.pos[0]),
                f64::from(t.pos[1]),
                f64::from(u8::from(t.is_tracked())),
            ]
        })
        .collect();
    let out = serde_json::json!({
        "features": n,
        "corners_ms": median_ms(&mut corner_ms),
        "klt_ms": median_ms(&mut klt_ms),
        "points": points,
    });
    println!("{out}");
    Ok(())
}
