//! Test helpers shared by the integration tests.
#![allow(dead_code, missing_docs, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use ipercept_rgbd::TumWriter;
use vision_core::camera::Pinhole;
use vision_core::image::{Image, Rgb8};
use vision_core::source::RgbdFrame;

/// A fresh folder under the system temp dir, removed when dropped.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!(
            "ipercept-rgbd-test-{name}-{}-{n}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn camera() -> Pinhole {
    Pinhole::new(525.0, 525.0, 3.5, 2.5).unwrap()
}

pub const W: usize = 8;
pub const H: usize = 6;

/// Deterministic pseudo-random bytes (xorshift).
pub fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 24) as u8
        })
        .collect()
}

/// Frame `i` at time `t`: noisy colours, depth from 0.3 m to ~3.4 m with a few invalid pixels.
pub fn frame(i: u64, t_secs: f64) -> RgbdFrame {
    let bytes = noise(i + 1, W * H * 3);
    let rgb: Vec<Rgb8> = bytes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let d = noise(i + 100, W * H);
    let mut depth: Vec<f32> = d.iter().map(|&b| 0.3 + f32::from(b) * 0.0123).collect();
    depth[0] = f32::NAN;
    depth[1] = 0.0;
    depth[2] = -1.0;
    depth[3] = 20.0; // beyond 65535 / 5000 m
    depth[4] = 13.107; // the largest representable depth
    RgbdFrame {
        t_secs,
        rgb: Image::from_vec(W, H, rgb).unwrap(),
        depth_m: Image::from_vec(W, H, depth).unwrap(),
    }
}

/// Writes `n` frames at 30 Hz from `t0`, returning them.
pub fn write_folder(dir: &Path, n: u64, t0: f64) -> Vec<RgbdFrame> {
    let mut w = TumWriter::create(dir).unwrap();
    (0..n)
        .map(|i| {
            let f = frame(i, t0 + i as f64 / 30.0);
            w.write_frame(&f, None).unwrap();
            f
        })
        .collect()
}
