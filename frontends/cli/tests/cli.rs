//! The `ipercept` binary end to end: `--version`/`--help`, `demo` on simulated scenes checked
//! against the ground truth it writes, `eval` on the demo's output, and the exit code 2 with a
//! one-line cause on bad usage and bad input.

// As clippy.toml says, tests may unwrap; `allow-unwrap-in-tests` covers `#[test]` functions only,
// not the helpers of an integration-test crate.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::Path;
use std::process::Output;

use serde_json::Value;

mod common;
use common::{ipercept, scratch, EXIT_BAD_INPUT};

/// Scratch directories of this suite are named after it.
const SUITE: &str = "cli";

/// Largest acceptable axis error of the demo scenes (deg).
const AXIS_TOL_DEG: f64 = 1.0;

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn read_json(path: &Path) -> Value {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().expect("a 3-vector");
    assert_eq!(a.len(), 3, "{v}");
    [0, 1, 2].map(|i| a[i].as_f64().expect("a number"))
}

/// Sign-agnostic angle between two axes (deg), computed here independently of the binary.
fn axis_error_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot: f64 = (0..3).map(|i| a[i] * b[i]).sum();
    let na = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    (dot / (na * nb)).abs().min(1.0).acos().to_degrees()
}

/// Runs `ipercept demo ARGS --out DIR` and returns `(model, groundtruth)`.
fn demo(dir: &Path, args: &[&str]) -> (Value, Value) {
    let out = ipercept()
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "demo {args:?}: {}", stderr(&out));
    (
        read_json(&dir.join("model.json")),
        read_json(&dir.join("groundtruth.json")),
    )
}

/// Checks the single joint of a demo's model against its ground truth: type and axis.
fn check_single_joint(model: &Value, gt: &Value, expected: &str) {
    assert_eq!(model["format"], "ipercept.model/1");
    assert_eq!(gt["format"], "ipercept.groundtruth/1");
    let frames = gt["frames"].as_array().unwrap();
    assert_eq!(model["frames"].as_u64(), Some(frames.len() as u64));
    let joints = model["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 1, "{joints:?}");
    let j = &joints[0];
    assert_eq!(j["type"], expected);
    assert_eq!(
        (j["parent"].as_u64(), j["child"].as_u64()),
        (Some(0), Some(1))
    );
    let p = &j["probabilities"];
    let sum: f64 = ["revolute", "prismatic", "rigid", "disconnected"]
        .iter()
        .map(|k| p[*k].as_f64().unwrap())
        .sum();
    assert!((sum - 1.0).abs() < 1e-9, "{p}");
    // The trajectory runs from the frame the filter got its axis (soon after the motion starts
    // at 0.5 s) to the last frame, one sample per frame.
    let traj = j["trajectory"].as_array().unwrap();
    let skipped = frames.len() - traj.len();
    assert!(
        !traj.is_empty() && skipped < frames.len() / 4,
        "{skipped} frames"
    );
    for (sample, frame) in traj.iter().zip(&frames[skipped..]) {
        assert_eq!(sample[0], frame["t"]);
    }
    let truth = &gt["joints"][0];
    assert_eq!(truth["type"], expected);
    let err = axis_error_deg(vec3(&j["axis"]), vec3(&truth["axis"]));
    assert!(err < AXIS_TOL_DEG, "axis error {err}°");
    assert_eq!(j.get("point").is_some(), expected == "revolute", "{j}");
    let bodies = model["bodies"].as_array().unwrap();
    assert_eq!(bodies.len(), 2);
    assert_eq!(bodies[0]["static"], true);
    assert_eq!(bodies[1]["static"], false);
    assert_eq!(bodies[1]["features"], 50);
    assert_eq!(bodies[1]["pixels"], Value::Array(vec![]));
    // Body 1's pose at the end is a proper row-major rigid transform.
    let pose = frames.last().unwrap()["cam_from_body"]["1"]
        .as_array()
        .unwrap();
    assert_eq!(pose.len(), 16);
    assert_eq!(pose[15].as_f64(), Some(1.0));
}

#[test]
fn version_and_help() {
    let out = ipercept().arg("--version").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("ipercept "), "{text}");
    let out = ipercept().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("Usage"));
    assert!(text.contains("demo") && text.contains("eval"), "{text}");
}

#[test]
fn demo_points_revolute_is_accurate_and_leaves_no_temporary_file() {
    let dir = scratch(SUITE, "demo-revolute");
    let out = ipercept()
        .args(["demo", "--points", "revolute", "--out", "out/demo"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("revolute") && text.contains("axis error"),
        "{text}"
    );
    let out_dir = dir.join("out").join("demo");
    let model = read_json(&out_dir.join("model.json"));
    let gt = read_json(&out_dir.join("groundtruth.json"));
    check_single_joint(&model, &gt, "revolute");
    // No temporary file is left behind by the atomic write: the two files and the event log.
    let mut names: Vec<_> = fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let mut expected = vec![
        "events.jsonl",
        "groundtruth.json",
        "model.json",
        "model.urdf",
    ];
    // With the default `rerun` feature, the Rerun recording too.
    if cfg!(feature = "rerun") {
        expected.push("run.rrd");
    }
    assert_eq!(names, expected, "{names:?}");
    // One event line per frame.
    let events = fs::read_to_string(out_dir.join("events.jsonl")).unwrap();
    assert_eq!(
        events.lines().count() as u64,
        model["frames"].as_u64().unwrap()
    );
    let _ = fs::remove_dir_all(&dir);
}

/// `ipercept demo` with no arguments: the cabinet scene online with KLT features, into
/// `./ipercept-out`, with timing; `eval` of what it wrote matches an estimated body to the drawer
/// through its pixel samples and finds it prismatic within 2° and 5 mm. (The door's smooth
/// texture gets too few corners for it to be found yet: see the issue notes.)
#[test]
fn demo_defaults_to_the_cabinet_with_klt() {
    let dir = scratch(SUITE, "demo-cabinet");
    let out = ipercept().arg("demo").current_dir(&dir).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("scene cabinet") && text.contains("Klt"),
        "{text}"
    );
    let out_dir = dir.join("ipercept-out");
    let model = read_json(&out_dir.join("model.json"));
    assert!(model["timing"]["pipeline_ms_median"].as_f64().unwrap() > 0.0);
    let m = eval(&out_dir, &[]);
    let drawer = &m["bodies"][2];
    assert!(!drawer["matched"].as_array().unwrap().is_empty(), "{m}");
    assert!(drawer["pixel_agreement"].as_f64().unwrap() > 0.9, "{m}");
    let joint = &m["joints"][1];
    assert_eq!(joint["estimated_type"], "prismatic", "{m}");
    assert!(joint["axis_error_deg"].as_f64().unwrap() < 2.0, "{m}");
    assert!(joint["value_rms"].as_f64().unwrap() < 0.005, "{m}");
    let _ = fs::remove_dir_all(&dir);
}

/// Levels 2–3 alone (the oracle tracker) on the cabinet: the door revolute and the drawer
/// prismatic within the 2°.
#[test]
fn demo_cabinet_with_the_oracle_tracker_finds_both_joints() {
    let dir = scratch(SUITE, "demo-cabinet-oracle");
    let (_, _) = demo(&dir, &["cabinet", "--tracker", "oracle"]);
    let m = eval(&dir, &[]);
    for (j, kind) in [(0, "revolute"), (1, "prismatic")] {
        let joint = &m["joints"][j];
        assert_eq!(joint["estimated_type"], kind, "{m}");
        assert!(joint["axis_error_deg"].as_f64().unwrap() < 2.0, "{m}");
    }
    let _ = fs::remove_dir_all(&dir);
}

/// The whole pipeline (rendered images, KLT, depth, levels 2–3) on the drawer: prismatic within
/// the 2°, joint value RMS within 5 mm after convergence.
#[test]
fn demo_drawer_with_klt_is_prismatic_and_accurate() {
    let dir = scratch(SUITE, "demo-drawer-klt");
    let (_, _) = demo(&dir, &["drawer"]);
    let m = eval(&dir, &[]);
    let joint = &m["joints"][0];
    assert_eq!(joint["estimated_type"], "prismatic", "{m}");
    assert!(joint["axis_error_deg"].as_f64().unwrap() < 2.0, "{m}");
    assert!(joint["value_rms"].as_f64().unwrap() < 0.005, "{m}");
    let _ = fs::remove_dir_all(&dir);
}

/// The laptop (issue 5): the base pushed across the table (slid, then turned) is disconnected
/// from the environment, and the lid, which opened from 30° before and while the base moved,
/// is revolute on the base within the 2° and 1 cm. Measured: axis 1.62°, point 3.1 mm.
/// Its value is not checked: the lid is found late (4.4 s, when it had turned 46° of its 80°)
/// and its first relative measurement is not the displacement since rest (value RMS 0.76 rad,
/// an open item of the issue).
#[test]
fn demo_laptop_lid_is_revolute_on_the_pushed_base() {
    let dir = scratch(SUITE, "demo-laptop");
    let (_, _) = demo(&dir, &["laptop"]);
    let m = eval(&dir, &[]);
    let (base, lid) = (&m["joints"][0], &m["joints"][1]);
    assert_eq!(base["true_type"], "disconnected", "{m}");
    assert_eq!(base["estimated_type"], "disconnected", "{m}");
    assert_eq!(lid["estimated_type"], "revolute", "{m}");
    assert!(lid["axis_error_deg"].as_f64().unwrap() < 2.0, "{m}");
    assert!(lid["point_error_m"].as_f64().unwrap() < 0.01, "{m}");
    let _ = fs::remove_dir_all(&dir);
}

/// `ipercept eval` of DIR/model.json against DIR/groundtruth.json.
fn eval(dir: &Path, extra: &[&str]) -> Value {
    let out = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(dir.join("model.json"))
        .arg("--groundtruth")
        .arg(dir.join("groundtruth.json"))
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn demo_prismatic_is_accurate() {
    let dir = scratch(SUITE, "demo-prismatic");
    let (model, gt) = demo(&dir, &["--points", "prismatic", "--seed", "1"]);
    check_single_joint(&model, &gt, "prismatic");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn eval_scores_the_demo_output() {
    let dir = scratch(SUITE, "eval");
    demo(&dir, &["--points", "revolute", "--seed", "2"]);
    let out = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(dir.join("model.json"))
        .arg("--groundtruth")
        .arg(dir.join("groundtruth.json"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let metrics: Value = serde_json::from_slice(&out.stdout).unwrap();
    let joints = metrics["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 1);
    let j = &joints[0];
    assert_eq!(j["true_type"], "revolute");
    assert_eq!(j["estimated_type"], "revolute");
    assert_eq!(j["type_correct"], true);
    let axis = j["axis_error_deg"].as_f64().unwrap();
    assert!(axis < AXIS_TOL_DEG, "{j}");
    assert!(j["point_error_m"].as_f64().unwrap() < 0.01, "{j}");
    let rms = j["value_rms"].as_f64().unwrap();
    assert!(rms < 2f64.to_radians(), "{j}");
    assert!(j["value_frames"].as_u64().unwrap() > 0, "{j}");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn eval_with_a_missing_file_exits_2_and_names_it() {
    let dir = scratch(SUITE, "eval-missing");
    let missing = dir.join("no-such-model.json");
    let gt = dir.join("groundtruth.json");
    fs::write(&gt, "{}").unwrap();
    let out = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(&missing)
        .arg("--groundtruth")
        .arg(&gt)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = stderr(&out);
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(&*missing.to_string_lossy()), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn eval_with_corrupt_json_exits_2() {
    let dir = scratch(SUITE, "eval-corrupt");
    let (model, gt) = (dir.join("model.json"), dir.join("groundtruth.json"));
    fs::write(&model, "{\"format\": \"ipercept.model/1\", \"frames\": ").unwrap();
    fs::write(&gt, "{}").unwrap();
    let run = |m: &Path, g: &Path| {
        ipercept()
            .arg("eval")
            .arg("--model")
            .arg(m)
            .arg("--groundtruth")
            .arg(g)
            .output()
            .unwrap()
    };
    let out = run(&model, &gt);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = stderr(&out);
    assert!(
        err.contains(&*model.to_string_lossy()) && err.contains("JSON"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // Valid JSON of the wrong format is bad input too.
    fs::write(&model, "{\"format\": \"ipercept.groundtruth/1\"}").unwrap();
    let out = run(&model, &gt);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    assert!(stderr(&out).contains("format"), "{}", stderr(&out));
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn demo_with_an_unknown_scene_exits_2() {
    let out = ipercept().args(["demo", "trebuchet"]).output().unwrap();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    assert!(stderr(&out).contains("trebuchet"), "{}", stderr(&out));
}

#[test]
fn demo_with_an_unwritable_out_exits_2() {
    let dir = scratch(SUITE, "demo-unwritable");
    // A regular file where the output directory should be: even root cannot write there.
    let blocker = dir.join("file");
    fs::write(&blocker, "").unwrap();
    let out = ipercept()
        .arg("demo")
        .arg("--out")
        .arg(blocker.join("sub"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = stderr(&out);
    assert!(err.starts_with("error: cannot write "), "{err}");
    assert!(err.contains("file/sub"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let _ = fs::remove_dir_all(&dir);
}

/// `eval` on a model made from the ground truth itself reports no error; with the axis turned by
/// 10° it reports 10°.
#[test]
fn eval_of_the_truth_is_exact_and_a_rotated_axis_is_measured() {
    let dir = scratch(SUITE, "eval-truth");
    let (mut model, gt) = demo(&dir, &["--points", "revolute", "--seed", "4"]);
    let tj = &gt["joints"][0];
    let axis = vec3(&tj["axis"]);
    let joint = &mut model["joints"][0];
    joint["type"] = tj["type"].clone();
    joint["axis"] = tj["axis"].clone();
    joint["point"] = tj["point"].clone();
    let trajectory: Vec<Value> = gt["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| serde_json::json!([f["t"], f["joint_values"][0]]))
        .collect();
    joint["trajectory"] = Value::Array(trajectory);
    let eval = |model: &Value| -> Value {
        let path = dir.join("exact-model.json");
        fs::write(&path, serde_json::to_string(model).unwrap()).unwrap();
        let out = ipercept()
            .arg("eval")
            .arg("--model")
            .arg(&path)
            .arg("--groundtruth")
            .arg(dir.join("groundtruth.json"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        let m: Value = serde_json::from_slice(&out.stdout).unwrap();
        m["joints"][0].clone()
    };
    let exact = eval(&model);
    assert_eq!(exact["type_correct"], true, "{exact}");
    assert!(exact["axis_error_deg"].as_f64().unwrap() < 1e-6, "{exact}");
    assert!(exact["point_error_m"].as_f64().unwrap() < 1e-9, "{exact}");
    assert!(exact["value_rms"].as_f64().unwrap() < 1e-9, "{exact}");
    // Turn the axis by 10° about a direction orthogonal to it.
    let a = rotate_orthogonally(axis, 10f64.to_radians());
    model["joints"][0]["axis"] = serde_json::json!(a);
    let turned = eval(&model);
    let err = turned["axis_error_deg"].as_f64().unwrap();
    assert!((err - 10.0).abs() < 1e-6, "{turned}");
    let _ = fs::remove_dir_all(&dir);
}

/// `axis` rotated by `angle` about a unit vector orthogonal to it (Rodrigues, no dependencies).
fn rotate_orthogonally(axis: [f64; 3], angle: f64) -> [f64; 3] {
    let [x, y, z] = axis;
    // Any vector not parallel to the axis, made orthogonal and unit.
    let h = if x.abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let c = [
        y * h[2] - z * h[1],
        z * h[0] - x * h[2],
        x * h[1] - y * h[0],
    ];
    let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let k = [c[0] / n, c[1] / n, c[2] / n];
    // k ⊥ axis, so the rotated axis is axis cos θ + (k × axis) sin θ.
    let kxa = [
        k[1] * z - k[2] * y,
        k[2] * x - k[0] * z,
        k[0] * y - k[1] * x,
    ];
    let (s, co) = angle.sin_cos();
    [
        x * co + kxa[0] * s,
        y * co + kxa[1] * s,
        z * co + kxa[2] * s,
    ]
}

/// Static scenes and sensor noise alone never produce a moving body: the cabinet with its door
/// and drawer held shut, at high noise, through the whole KLT pipeline.
#[test]
fn a_static_cabinet_at_high_noise_has_only_the_environment() {
    let dir = scratch(SUITE, "demo-static");
    fs::create_dir_all(&dir).unwrap();
    let mut scene = ipercept_sim::scene::Scene::cabinet();
    for b in &mut scene.bodies {
        b.keyframes.clear();
    }
    let file = dir.join("still.toml");
    fs::write(&file, scene.to_toml_string().unwrap()).unwrap();
    let out = ipercept()
        .arg("demo")
        .arg(&file)
        .args(["--noise", "high", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let model = read_json(&dir.join("model.json"));
    assert_eq!(model["bodies"].as_array().unwrap().len(), 1, "{model}");
    let _ = fs::remove_dir_all(&dir);
}
