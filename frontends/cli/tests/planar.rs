//! `ipercept planar` end to end: a built-in tool scene rendered in process gives a
//! `planar.json` whose joint lies where the scene's true pivot projects, and bad input exits 2
//! with a one-line cause.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;

use serde_json::Value;

mod common;
use common::{ipercept, scratch, EXIT_BAD_INPUT};

/// Scratch directories of this suite are named after it.
const SUITE: &str = "planar";

/// Issue 8: joint location error at 640×480, px.
const MAX_JOINT_ERROR_PX: f64 = 3.0;
/// Issue 8: final angle after the push, within this of the target (deg).
const MAX_FINAL_ANGLE_ERROR_DEG: f64 = 3.0;

#[test]
fn planar_on_the_pliers_finds_the_pivot() {
    let dir = scratch(SUITE, "pliers");
    let out = ipercept()
        .args(["planar", "--input", "pliers", "--target-deg", "90", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("planar.json")).unwrap()).unwrap();
    assert_eq!(file["format"], "ipercept.planar/1");
    let links = file["links"].as_array().unwrap();
    assert_eq!(links.len(), 2, "{}", file["links"]);
    for l in links {
        assert!(l["features"].as_u64().unwrap() >= 6);
        assert!(l["length_px"].as_f64().unwrap() > 100.0);
        assert!(l["hull"].as_array().unwrap().len() >= 3);
    }
    let joints = file["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 1);
    // The pivot: the scene's table point (0.02, 0) m at the links' top faces (z = 9 mm), seen
    // from 0.4 m straight above (0, 0) with f = 525 px, centre (319.5, 239.5), image v along −y.
    let z = 0.4 - 0.009;
    let truth = [319.5 + 525.0 * 0.02 / z, 239.5];
    let (u, v) = (
        joints[0]["u"].as_f64().unwrap(),
        joints[0]["v"].as_f64().unwrap(),
    );
    let error = ((u - truth[0]).powi(2) + (v - truth[1]).powi(2)).sqrt();
    assert!(
        error <= MAX_JOINT_ERROR_PX,
        "joint at ({u}, {v}), truth {truth:?}"
    );
    // The scene opens the pliers 30° from their 18° start: 48° apart at the end (image angle of
    // the directions to the farthest features, within a few degrees).
    let angle = joints[0]["angle_deg"].as_f64().unwrap();
    let start = joints[0]["initial_angle_deg"].as_f64().unwrap();
    assert!(
        ((angle - start).abs() - 30.0).abs() < 1.0,
        "{start} -> {angle}"
    );
    let plan = &file["plan"][0];
    assert!((plan["rotate_deg"].as_f64().unwrap().abs() - (90.0 - angle)).abs() < 1e-6);
    let pixels = file["pixels"].as_array().unwrap();
    assert!(!pixels.is_empty() && pixels[0].as_array().unwrap().len() == 4);
}

#[test]
fn planar_with_bad_input_exits_2_with_one_line() {
    let dir = scratch(SUITE, "bad");
    let cases: [(&[&str], &str); 3] = [
        (&["--input", "no-such-scene"], "no-such-scene"),
        (
            &["--input", "pliers", "--target-deg", "200"],
            "--target-deg",
        ),
        // A recording folder without rgb.txt.
        (&["--input", dir.to_str().unwrap()], "rgb.txt"),
    ];
    for (args, needle) in cases {
        let out = ipercept()
            .arg("planar")
            .args(args)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// `--execute` (issue 8): on each one-joint tool, the sim arm turns the tool to 90° in closed
/// loop on the model's measurements, and the true angle between the links (the model's tip
/// features, carried by the true motion, at the true pivot) ends within 3° of 90°. pliers2 (two
/// joints) is not in the list: its model misses the tolerances already (see the issue
/// notes).
#[test]
fn execute_turns_every_one_joint_tool_to_the_target() {
    let mut report = Vec::new();
    for scene in ["scissors", "shears", "pliers", "stapler"] {
        let dir = scratch(SUITE, &format!("execute-{scene}"));
        let out = ipercept()
            .args(["planar", "--input", scene, "--execute", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{scene}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let file: Value =
            serde_json::from_str(&fs::read_to_string(dir.join("planar.json")).unwrap()).unwrap();
        let measured = file["final_angle_deg"].as_f64().unwrap();
        let truth = file["true_final_angle_deg"].as_f64().unwrap();
        let pushed = file["execution"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| !e["link"].is_null())
            .unwrap()
            .clone();
        assert_eq!(pushed["stopped_on"], "target", "{scene}: {pushed}");
        report.push(format!("{scene}: measured {measured:.2}, true {truth:.2}"));
        assert!(
            (measured - 90.0).abs() <= MAX_FINAL_ANGLE_ERROR_DEG,
            "{scene}: measured {measured}"
        );
        assert!(
            (truth - 90.0).abs() <= MAX_FINAL_ANGLE_ERROR_DEG,
            "{scene}: true final angle {truth}"
        );
        let _ = fs::remove_dir_all(&dir);
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn execute_on_a_recording_exits_2() {
    let dir = scratch(SUITE, "execute-recording");
    fs::write(dir.join("rgb.txt"), "# no frames\n").unwrap();
    let out = ipercept()
        .args(["planar", "--execute", "--input"])
        .arg(&dir)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("--execute") || err.contains("no frames"),
        "{err}"
    );
}
