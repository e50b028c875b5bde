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
    println!("{}", klt_json(args)?);
    Ok(())
}

/// The benchmark's JSON object.
fn klt_json(args: &KltBenchArgs) -> anyhow::Result<serde_json::Value> {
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
        ..CornerParams::default()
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
    Ok(serde_json::json!({
        "features": n,
        "corners_ms": median_ms(&mut corner_ms),
        "klt_ms": median_ms(&mut klt_ms),
        "points": points,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipercept_rgbd::png_io::write_rgb_png;
    use vision_core::image::Rgb8;

    #[test]
    fn tracks_a_shifted_pair_and_reports_json() {
        let dir = std::env::temp_dir().join(format!("ipercept_bench_klt_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (w, h) = (160usize, 120usize);
        let f = |x: f32, y: f32| (128.0 + 60.0 * (x * 0.23).sin() * (y * 0.19).cos()) as u8;
        let mut paths = Vec::new();
        for (name, dx) in [("a.png", 0.0), ("b.png", 2.0)] {
            let px: Vec<Rgb8> = (0..w * h)
                .map(|i| [f((i % w) as f32 - dx, (i / w) as f32); 3])
                .collect();
            let img = Image::from_vec(w, h, px).unwrap();
            let path = dir.join(name);
            write_rgb_png(&path, img.view()).unwrap();
            paths.push(path);
        }
        let args = KltBenchArgs {
            frames: paths,
            features: 30,
            repeat: 2,
            quality: 0.01,
            min_distance: 10.0,
            win: 21,
            max_level: 3,
        };
        let v = klt_json(&args).unwrap();
        let n = v["features"].as_u64().unwrap();
        assert!(n > 5);
        assert!(v["corners_ms"].as_f64().unwrap() >= 0.0 && v["klt_ms"].as_f64().unwrap() >= 0.0);
        let points = v["points"].as_array().unwrap();
        assert_eq!(points.len() as u64, n);
        let moved = points
            .iter()
            .filter(|p| p[4].as_f64() == Some(1.0))
            .filter(|p| {
                let (x0, x1) = (p[0].as_f64().unwrap(), p[2].as_f64().unwrap());
                x0 > 15.0 && x0 < 140.0 && (x1 - x0 - 2.0).abs() < 0.05
            })
            .count();
        assert!(moved * 2 > points.len(), "{v}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
