//! The Rerun recordings of `ipercept demo`, checked with the real Rerun tooling: Python
//! `rerun-sdk` of the same version as the Rust crate (pip-installed when missing) verifies each
//! file (`rerun rrd verify`) and its own reader lists what it holds (`rrd_summary.py`). Skipped,
//! with the reason printed, only when Python or pip is absent.

#![cfg(feature = "rerun")]
// As clippy.toml says, tests may unwrap; `allow-unwrap-in-tests` covers `#[test]` functions only,
// not the helpers of an integration-test crate.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

mod common;
use common::{ipercept, scratch, EXIT_BAD_INPUT};

/// Scratch directories of this suite are named after it.
const SUITE: &str = "rrd";

/// The Python SDK matching the `rerun` crate of the workspace.
const RERUN_SDK: &str = "rerun-sdk==0.36.3";
const RERUN_VERSION: &str = "0.36.3";

/// A Python with `rerun-sdk` of the right version (installed with pip if needed), or `None`
/// (with the reason printed) when there is no Python or no pip.
fn python_with_rerun() -> Option<String> {
    let python = std::env::var("IPERCEPT_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let version_check =
        format!("import rerun, sys; sys.exit(0 if rerun.__version__ == '{RERUN_VERSION}' else 1)");
    let has_sdk = |py: &str| {
        Command::new(py)
            .args(["-c", &version_check])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    match Command::new(&python).arg("--version").output() {
        Ok(o) if o.status.success() => {}
        _ => {
            eprintln!("SKIPPED: no Python ({python}) to run {RERUN_SDK}'s checks");
            return None;
        }
    }
    if has_sdk(&python) {
        return Some(python);
    }
    let pip_ok = Command::new(&python)
        .args(["-m", "pip", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !pip_ok {
        eprintln!("SKIPPED: {python} has no pip to install {RERUN_SDK}");
        return None;
    }
    let install = Command::new(&python)
        .args(["-m", "pip", "install", "-q", RERUN_SDK])
        .output()
        .unwrap();
    assert!(
        install.status.success(),
        "pip install {RERUN_SDK} failed: {}",
        String::from_utf8_lossy(&install.stderr)
    );
    assert!(has_sdk(&python), "{RERUN_SDK} installed but not importable");
    Some(python)
}

/// `rerun rrd verify FILE` must pass, then the summary of the SDK's reader:
/// `{entity: {component: {"rows", "static_rows"}}}` (rows that hold the component).
fn verify_and_summarise(python: &str, rrd: &Path) -> Value {
    let verify = Command::new(python)
        .args(["-m", "rerun", "rrd", "verify"])
        .arg(rrd)
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify {}: {}{}",
        rrd.display(),
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/rrd_summary.py");
    let out = Command::new(python).arg(&script).arg(rrd).output().unwrap();
    assert!(
        out.status.success(),
        "rrd_summary.py {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Entity `path` holds `component` (e.g. `Points3D:positions`) in at least `min_rows` rows
/// logged on the timelines (or statically, with `is_static`).
#[track_caller]
fn assert_entity(summary: &Value, path: &str, component: &str, min_rows: u64, is_static: bool) {
    let e = summary
        .get(path)
        .unwrap_or_else(|| panic!("no entity {path}; entities: {:?}", keys(summary)));
    let c = e
        .get(component)
        .unwrap_or_else(|| panic!("{path} has no {component}: {:?}", keys(e)));
    let rows = c[if is_static { "static_rows" } else { "rows" }]
        .as_u64()
        .unwrap();
    assert!(
        rows >= min_rows,
        "{path} {component}: {rows} rows, expected >= {min_rows}"
    );
}

fn keys(v: &Value) -> Vec<&String> {
    v.as_object().unwrap().keys().collect()
}

fn run_demo(dir: &Path, args: &[&str]) -> String {
    let out = ipercept()
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ipercept demo {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn demo_scene_recording_has_images_features_and_bodies() {
    // Check the binary's side first, so it is tested even without Python.
    let dir = scratch(SUITE, "scene");
    const FRAMES: u64 = 16;
    let stdout = run_demo(
        &dir,
        &["drawer", "--frames", "16", "--rrd-image-every", "4"],
    );
    let rrd = dir.join("run.rrd");
    assert!(
        stdout.contains(&format!("wrote {}", rrd.display())),
        "{stdout}"
    );
    let size = fs::metadata(&rrd).unwrap().len();
    assert!(size > 0);
    eprintln!("drawer, {FRAMES} frames: run.rrd {size} bytes");
    let Some(python) = python_with_rerun() else {
        return;
    };
    let s = verify_and_summarise(&python, &rrd);
    // Images every 4th frame: frames 0, 4, 8, 12.
    let images = FRAMES.div_ceil(4);
    assert_entity(&s, "/world/camera", "Pinhole:image_from_camera", 1, true);
    assert_entity(&s, "/world/camera/rgb", "EncodedImage:blob", images, false);
    assert_entity(
        &s,
        "/world/camera/depth",
        "EncodedDepthImage:blob",
        images,
        false,
    );
    assert_entity(
        &s,
        "/world/camera/labels",
        "SegmentationImage:buffer",
        images,
        false,
    );
    assert_entity(&s, "/world/features", "Points3D:positions", FRAMES, false);
    assert_entity(&s, "/world/features", "Points3D:class_ids", FRAMES, false);
    assert_entity(
        &s,
        "/world/camera/features",
        "Points2D:positions",
        FRAMES,
        false,
    );
    // The environment (body 0) is a body from the first frame.
    assert_entity(
        &s,
        "/world/bodies/0",
        "Transform3D:translation",
        FRAMES,
        false,
    );
    assert_entity(&s, "/world", "AnnotationContext:context", 1, true);
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn demo_points_recording_has_joint_axes_uncertainty_and_series() {
    let dir = scratch(SUITE, "points");
    let rrd = dir.join("elsewhere").join("door.rrd");
    let stdout = run_demo(
        &dir,
        &["--points", "revolute", "--rrd", rrd.to_str().unwrap()],
    );
    assert!(
        stdout.contains(&format!("wrote {}", rrd.display())),
        "{stdout}"
    );
    assert!(
        !dir.join("run.rrd").exists(),
        "--rrd FILE replaces OUT/run.rrd"
    );
    let model: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("model.json")).unwrap()).unwrap();
    let frames = model["frames"].as_u64().unwrap();
    assert!(frames > 100, "{frames}");
    let Some(python) = python_with_rerun() else {
        return;
    };
    let s = verify_and_summarise(&python, &rrd);
    for body in ["/world/bodies/0", "/world/bodies/1"] {
        assert_entity(&s, body, "Transform3D:translation", frames, false);
        assert_entity(&s, body, "Transform3D:quaternion", frames, false);
        assert_entity(&s, body, "TransformAxes3D:axis_length", 1, true);
    }
    assert_entity(&s, "/world/features", "Points3D:positions", frames, false);
    // The door is revolute once it has moved: its axis, cone and point are drawn from then on.
    let moving = frames / 4;
    assert_entity(
        &s,
        "/world/joints/0-1/axis",
        "Arrows3D:vectors",
        moving,
        false,
    );
    assert_entity(
        &s,
        "/world/joints/0-1/axis",
        "Arrows3D:origins",
        moving,
        false,
    );
    assert_entity(
        &s,
        "/world/joints/0-1/axis_cone",
        "LineStrips3D:strips",
        moving,
        false,
    );
    assert_entity(
        &s,
        "/world/joints/0-1/point",
        "Ellipsoids3D:half_sizes",
        moving,
        false,
    );
    assert_entity(&s, "/joints/0-1/value", "Scalars:scalars", frames, false);
    assert_entity(
        &s,
        "/joints/0-1/probabilities",
        "Scalars:scalars",
        frames,
        false,
    );
    assert_entity(
        &s,
        "/joints/0-1/probabilities",
        "SeriesLines:names",
        1,
        true,
    );
    // No images without a camera.
    assert!(s.get("/world/camera/rgb").is_none(), "{:?}", keys(&s));
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn no_rrd_writes_none_and_bad_options_exit_2() {
    let dir = scratch(SUITE, "options");
    run_demo(&dir, &["--points", "prismatic", "--no-rrd"]);
    assert!(dir.join("model.json").exists());
    assert!(!dir.join("run.rrd").exists(), "--no-rrd");

    let bad = ipercept()
        .args([
            "demo",
            "--points",
            "rigid",
            "--connect",
            "not a url://",
            "--no-rrd",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--connect not a url://"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    // A directory where the file should go.
    let blocked = dir.join("blocked.rrd");
    fs::create_dir_all(&blocked).unwrap();
    let bad = ipercept()
        .args(["demo", "--points", "rigid", "--rrd"])
        .arg(&blocked)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("blocked.rrd"), "{err}");

    // No viewer executable to spawn.
    let bad = ipercept()
        .env("PATH", "")
        .args(["demo", "--points", "rigid", "--spawn", "--no-rrd", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--spawn: cannot start the Rerun viewer"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");

    let bad = ipercept()
        .args([
            "demo",
            "--points",
            "rigid",
            "--rrd-image-every",
            "0",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(EXIT_BAD_INPUT));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--rrd-image-every 0"));
    let _ = fs::remove_dir_all(&dir);
}
