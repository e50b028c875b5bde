//! `ipercept sim render`: a built-in scene becomes a TUM folder that the reader reads back, with a
//! camera.yaml, per-frame masks and a groundtruth.json whose file names all exist.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::PathBuf;
use std::process::Command;

use ipercept_rgbd::{CameraInfo, TumReader};
use vision_core::source::FrameSource;

const FRAMES: usize = 6;

fn ipercept() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ipercept"))
}

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ipercept-sim-{test}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    dir
}

#[test]
fn drawer_renders_to_a_readable_recording_with_ground_truth() {
    let out = scratch("drawer");
    let status = ipercept()
        .args([
            "sim",
            "render",
            "drawer",
            "--frames",
            &FRAMES.to_string(),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let info = CameraInfo::read(out.join("camera.yaml")).unwrap();
    assert_eq!((info.width, info.height), (640, 480));
    let mut reader = TumReader::open(&out, info.camera).unwrap();
    assert!(reader.warnings().is_empty(), "{:?}", reader.warnings());
    let mut n = 0;
    while let Some(frame) = reader.next_frame() {
        let frame = frame.unwrap();
        assert_eq!(frame.rgb.view().width(), 640);
        // The drawer scene has geometry everywhere it looks: most pixels have depth.
        let valid = frame
            .depth_m
            .data()
            .iter()
            .filter(|d| d.is_finite())
            .count();
        assert!(valid > 640 * 480 / 2, "only {valid} pixels with depth");
        n += 1;
    }
    assert_eq!(n, FRAMES);
    let gt: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("groundtruth.json")).unwrap()).unwrap();
    assert_eq!(gt["format"], "ipercept.groundtruth/1");
    let frames = gt["frames"].as_array().unwrap();
    assert_eq!(frames.len(), FRAMES);
    for f in frames {
        for key in ["rgb", "depth", "mask"] {
            let file = out.join(f[key].as_str().unwrap());
            assert!(file.exists(), "{} listed but missing", file.display());
        }
    }
    assert_eq!(gt["joints"][0]["type"], "prismatic");
}

#[test]
fn bad_scene_arguments_exit_2_with_a_cause() {
    let out = scratch("bad");
    for (args, needle) in [
        (vec!["sim", "render", "no-such-scene"], "no-such-scene"),
        (
            vec!["sim", "render", "drawer", "--noise", "loud"],
            "--noise loud",
        ),
        (
            vec!["sim", "render", "drawer", "--frames", "0"],
            "--frames 0",
        ),
        (vec!["sim", "render", "drawer", "--rate=-1"], "--rate"),
    ] {
        let o = ipercept()
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // A scene file that is not valid TOML names the file.
    let bad = std::env::temp_dir().join(format!("ipercept-bad-scene-{}.toml", std::process::id()));
    fs::write(&bad, "this is = = not toml").unwrap();
    let o = ipercept()
        .args(["sim", "render"])
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains(bad.to_str().unwrap()));
}
