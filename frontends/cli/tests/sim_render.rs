//! `ipercept sim render`: a built-in scene becomes a TUM folder that the reader reads back, with a
//! camera.yaml, per-frame masks and a groundtruth.json whose file names all exist.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::Path;

use ipercept_rgbd::{CameraInfo, TumReader};
use vision_core::source::FrameSource;

mod common;
use common::{fresh_path, ipercept};

/// Scratch directories of this suite are named after it.
const SUITE: &str = "sim";

const FRAMES: usize = 6;

#[test]
fn drawer_renders_to_a_readable_recording_with_ground_truth() {
    let out = fresh_path(SUITE, "drawer");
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
    let out = fresh_path(SUITE, "bad");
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

/// `ipercept eval` on a rendered recording: a model whose bodies carry other ids than the ground
/// truth is matched through the masks under its pixel samples, a joint listed child-first is
/// scored with its values negated, and relabelled true masks score IoU 1.
#[test]
fn eval_matches_bodies_through_pixels_and_scores_masks() {
    use ipercept_rgbd::png_io::{read_mask_png, write_mask_png};
    use serde_json::{json, Value};

    const N: usize = 60;
    let out = fresh_path(SUITE, "eval");
    let status = ipercept()
        .args([
            "sim",
            "render",
            "drawer",
            "--frames",
            &N.to_string(),
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success());
    let gt: Value =
        serde_json::from_str(&fs::read_to_string(out.join("groundtruth.json")).unwrap()).unwrap();
    let est_dir = out.join("est");
    fs::create_dir_all(&est_dir).unwrap();
    // Estimated ids: 3 for the static scenery (true 0), 8 for the drawer (true 1).
    let (mut on_static, mut on_drawer) = (vec![], vec![]);
    for (k, f) in gt["frames"].as_array().unwrap().iter().enumerate() {
        let mask = read_mask_png(&out.join(f["mask"].as_str().unwrap())).unwrap();
        for (i, &id) in mask.data().iter().enumerate().step_by(997) {
            let p = json!([k, (i % 640) as f64, (i / 640) as f64]);
            match id {
                0 => on_static.push(p),
                1 => on_drawer.push(p),
                _ => {}
            }
        }
        let relabelled: Vec<u8> = mask
            .data()
            .iter()
            .map(|&l| l.wrapping_mul(10).wrapping_add(10))
            .collect();
        let img = vision_core::image::Image::from_vec(640, 480, relabelled).unwrap();
        write_mask_png(&est_dir.join(format!("{k:06}.png")), img.view()).unwrap();
    }
    assert!(on_drawer.len() > 100, "{} drawer samples", on_drawer.len());
    let j = &gt["joints"][0];
    let trajectory: Vec<Value> = gt["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| json!([f["t"], -f["joint_values"][0].as_f64().unwrap()]))
        .collect();
    let model = json!({
        "format": "ipercept.model/1",
        "frames": N,
        "bodies": [
            {"id": 3, "static": true, "features": on_static.len(), "pixels": on_static},
            {"id": 8, "static": false, "features": on_drawer.len(), "pixels": on_drawer},
        ],
        "joints": [{
            "parent": 8, "child": 3, "type": "prismatic", "axis": j["axis"],
            "probabilities": {"revolute": 0.0, "prismatic": 1.0, "rigid": 0.0, "disconnected": 0.0},
            "value": 0.0, "value_std": 0.0, "trajectory": trajectory,
        }],
    });
    fs::write(out.join("model.json"), model.to_string()).unwrap();
    let run = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(out.join("model.json"))
        .arg("--groundtruth")
        .arg(out.join("groundtruth.json"))
        .arg("--masks")
        .arg(&est_dir)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let m: Value = serde_json::from_slice(&run.stdout).unwrap();
    let joint = &m["joints"][0];
    assert_eq!(joint["type_correct"], true, "{m}");
    assert!(joint["axis_error_deg"].as_f64().unwrap() < 1e-9);
    assert!(joint["value_rms"].as_f64().unwrap() < 1e-9);
    assert!(joint["value_frames"].as_u64().unwrap() > 10);
    for (b, id, label) in [(0, 3, 10), (1, 8, 20)] {
        let body = &m["bodies"][b];
        assert_eq!(body["matched"], json!([id]), "{m}");
        assert_eq!(body["pixel_agreement"], 1.0);
        assert_eq!(body["iou"], 1.0);
        assert_eq!(body["iou_label"], label);
    }
    // A masks folder with none of the frames is named in a clear error, exit 2.
    let empty = out.join("empty");
    fs::create_dir_all(&empty).unwrap();
    let run = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(out.join("model.json"))
        .arg("--groundtruth")
        .arg(out.join("groundtruth.json"))
        .arg("--masks")
        .arg(&empty)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("none of the 60 frames"));
    let _ = fs::remove_dir_all(&out);
}

/// `ipercept run` on a rendered drawer recording finds the prismatic joint that `eval` scores
/// against the recording's ground truth; a frame that goes bad midway ends the run with exit 2
/// naming it, after the model of the frames before has been written.
#[test]
fn run_on_a_recording_finds_the_drawer_and_keeps_its_model_when_a_frame_is_corrupt() {
    use serde_json::Value;

    let rec = fresh_path(SUITE, "run-rec");
    let status = ipercept()
        .args(["sim", "render", "drawer", "--out"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(status.status.success());
    let out = rec.join("est");
    let run = ipercept()
        .arg("run")
        .arg("--input")
        .arg(&rec)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let eval = ipercept()
        .arg("eval")
        .arg("--model")
        .arg(out.join("model.json"))
        .arg("--groundtruth")
        .arg(rec.join("groundtruth.json"))
        .output()
        .unwrap();
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let m: Value = serde_json::from_slice(&eval.stdout).unwrap();
    assert_eq!(m["joints"][0]["estimated_type"], "prismatic", "{m}");
    // events.jsonl beside model.json: one line per frame, numbered from 0.
    let model: Value =
        serde_json::from_str(&fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    let events = fs::read_to_string(out.join("events.jsonl")).unwrap();
    assert_eq!(
        events.lines().count() as u64,
        model["frames"].as_u64().unwrap()
    );
    for (k, line) in events.lines().enumerate() {
        let e: Value = serde_json::from_str(line).unwrap();
        assert_eq!(e["frame"], k, "{line}");
    }
    assert!(
        m["joints"][0]["axis_error_deg"].as_f64().unwrap() < 2.0,
        "{m}"
    );
    // Arm masks: empty ones (no arm in view) for frames 0–39 and none for frame 40, then one
    // of the wrong size: each ends the run naming the mask, with the model of the frames
    // before written.
    let arm = rec.join("arm");
    fs::create_dir_all(&arm).unwrap();
    let empty = vision_core::image::Image::new(640, 480, 0u8).unwrap();
    for k in 0..40 {
        ipercept_rgbd::png_io::write_mask_png(&arm.join(format!("{k:06}.png")), empty.view())
            .unwrap();
    }
    let small = vision_core::image::Image::new(320, 240, 0u8).unwrap();
    for (case, expect) in [
        ("missing", "000040.png"),
        ("wrong size", "is 320x240 but the frame is 640x480"),
    ] {
        if case == "wrong size" {
            ipercept_rgbd::png_io::write_mask_png(&arm.join("000040.png"), small.view()).unwrap();
        }
        let out_arm = rec.join("est-arm");
        let run = ipercept()
            .arg("run")
            .arg("--input")
            .arg(&rec)
            .arg("--arm-mask")
            .arg(&arm)
            .arg("--out")
            .arg(&out_arm)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(2), "{case}");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(
            err.contains("frame 40: arm mask")
                && err.contains(expect)
                && err.contains("was written"),
            "{case}: {err}"
        );
        let model: Value =
            serde_json::from_str(&fs::read_to_string(out_arm.join("model.json")).unwrap()).unwrap();
        assert_eq!(model["frames"], 40, "{case}");
    }
    // Frame 100's colour image truncated: the run stops there with a clear error.
    let gt: Value =
        serde_json::from_str(&fs::read_to_string(rec.join("groundtruth.json")).unwrap()).unwrap();
    let bad = rec.join(gt["frames"][100]["rgb"].as_str().unwrap());
    fs::write(&bad, b"\x89PNG\r\n\x1a\n truncated").unwrap();
    let out2 = rec.join("est2");
    let run = ipercept()
        .arg("run")
        .arg("--input")
        .arg(&rec)
        .arg("--out")
        .arg(&out2)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("frame 100") && err.contains("was written"),
        "{err}"
    );
    let model: Value =
        serde_json::from_str(&fs::read_to_string(out2.join("model.json")).unwrap()).unwrap();
    assert_eq!(model["frames"], 100);
    let events = fs::read_to_string(out2.join("events.jsonl")).unwrap();
    assert_eq!(events.lines().count(), 100);
    // No camera: a clear error.
    fs::remove_file(rec.join("camera.yaml")).unwrap();
    let run = ipercept()
        .arg("run")
        .arg("--input")
        .arg(&rec)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--intrinsics"));
    let _ = fs::remove_dir_all(&rec);
}

/// Runs `ipercept segment ARGS --input REC --out OUT`, which must succeed and write a 640×480
/// mask for each of the first `frames` frames.
fn segment_into(rec: &Path, out: &Path, args: &[&str], frames: usize) {
    let run = ipercept()
        .arg("segment")
        .args(args)
        .arg("--input")
        .arg(rec)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for k in 0..frames {
        let m =
            ipercept_rgbd::png_io::read_mask_png(&out.join(format!("mask/{k:06}.png"))).unwrap();
        assert_eq!((m.width(), m.height()), (640, 480));
    }
}

/// `ipercept eval --masks OUT/mask --groundtruth REC/groundtruth.json`, which must succeed: its
/// JSON.
fn eval_masks(out: &Path, rec: &Path) -> serde_json::Value {
    let eval = ipercept()
        .arg("eval")
        .arg("--masks")
        .arg(out.join("mask"))
        .arg("--groundtruth")
        .arg(rec.join("groundtruth.json"))
        .output()
        .unwrap();
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    serde_json::from_slice(&eval.stdout).unwrap()
}

/// `ipercept segment --method graph` on a rendered recording writes one 8-bit mask per frame
/// and `clusters.json`, which `eval --masks` scores without a model; a missing input exits 2
/// naming it.
#[test]
fn segment_writes_masks_that_eval_scores() {
    use serde_json::Value;

    let rec = fresh_path(SUITE, "segment-rec");
    let status = ipercept()
        .args(["sim", "render", "drawer", "--frames", "50", "--out"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(status.status.success());
    // Colour alone: depth is not needed.
    fs::remove_dir_all(rec.join("depth")).unwrap();
    // The default and the fast HCS write the same layout.
    for (dir, hcs) in [("seg-fast", "--fast-hcs"), ("seg", "--method=graph")] {
        segment_into(&rec, &rec.join(dir), &[hcs, "--window", "20"], 50);
    }
    let out = rec.join("seg");
    let clusters: Value =
        serde_json::from_str(&fs::read_to_string(out.join("clusters.json")).unwrap()).unwrap();
    assert_eq!(clusters["format"], "ipercept.clusters/1");
    assert_eq!(clusters["frames"], 50);
    assert!(
        !clusters["windows"].as_array().unwrap().is_empty(),
        "{clusters}"
    );
    let m = eval_masks(&out, &rec);
    let drawer = &m["bodies"][1];
    assert_eq!(drawer["name"], "drawer", "{m}");
    let iou = drawer["iou"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&iou), "{m}");
    let missing = ipercept()
        .args(["segment", "--input"])
        .arg(rec.join("nowhere"))
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nowhere"));
    let _ = fs::remove_dir_all(&rec);
}

/// `ipercept segment --method motion` (paper 001) on a rendered top-view recording at the paper's
/// 12 Hz: the manipulator's template comes first, the pushed block gets its own, every frame
/// has an 8-bit mask, and `eval --masks` scores them.
#[test]
fn motion_segment_writes_template_masks() {
    use serde_json::Value;

    let rec = fresh_path(SUITE, "motion-rec");
    let status = ipercept()
        .args([
            "sim", "render", "pusher", "--rate", "12", "--frames", "48", "--out",
        ])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    fs::remove_dir_all(rec.join("depth")).unwrap();
    let out = rec.join("seg");
    // T_manip from the finger's size (proprioception): about 2900 px of image.
    segment_into(&rec, &out, &["--method", "motion", "--t-manip", "1450"], 48);
    let clusters: Value =
        serde_json::from_str(&fs::read_to_string(out.join("clusters.json")).unwrap()).unwrap();
    assert_eq!(clusters["format"], "ipercept.clusters/1");
    assert_eq!(clusters["method"], "motion");
    assert_eq!(clusters["frames"], 48);
    let templates = clusters["templates"].as_array().unwrap();
    assert!(templates.len() >= 2, "{clusters}");
    let m = eval_masks(&out, &rec);
    // The finger (body 1) is template 1 and is found.
    let finger = &m["bodies"][1];
    assert_eq!(finger["name"], "finger", "{m}");
    assert!(finger["iou"].as_f64().unwrap() > 0.3, "{m}");
    let _ = fs::remove_dir_all(&rec);
}
