//! `model.urdf` from `ipercept demo`, read by a real URDF parser: urdfdom's `check_urdf` (Debian
//! `liburdfdom-tools`, which `.ci/run` installs), and its joints checked against the scene's
//! ground truth.
//!
//! Without `check_urdf` the parser half is skipped with a printed reason, unless
//! `IPERCEPT_REQUIRE_TOOLS` is set (as `.ci/run` sets it), where a missing tool fails the test.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::Path;
use std::process::Command;

use serde_json::Value;

mod common;
use common::scratch;

/// Scratch directories of this suite are named after it.
const SUITE: &str = "urdf";

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// The value of attribute `name` in the first element `<tag ...>` after `from` in `text`.
fn attribute<'a>(text: &'a str, tag: &str, name: &str) -> &'a str {
    let start = text
        .find(&format!("<{tag} "))
        .unwrap_or_else(|| panic!("no <{tag}> in {text}"));
    let element = &text[start..start + text[start..].find('>').unwrap()];
    let key = format!("{name}=\"");
    let at = element
        .find(&key)
        .unwrap_or_else(|| panic!("no {name} in {element}"))
        + key.len();
    &element[at..at + element[at..].find('"').unwrap()]
}

fn vec3(text: &str) -> [f64; 3] {
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Runs `check_urdf` on `path`; `None` when the tool is absent (and allowed to be).
fn check_urdf(path: &Path) -> Option<String> {
    match Command::new("check_urdf").arg(path).output() {
        Ok(out) => {
            let text = String::from_utf8_lossy(&out.stdout).into_owned()
                + &String::from_utf8_lossy(&out.stderr);
            assert!(
                out.status.success(),
                "check_urdf {}: {text}",
                path.display()
            );
            Some(text)
        }
        Err(e) => {
            assert!(
                std::env::var_os("IPERCEPT_REQUIRE_TOOLS").is_none(),
                "check_urdf is required (IPERCEPT_REQUIRE_TOOLS) but cannot run: {e}"
            );
            eprintln!("skipping the urdfdom check: check_urdf cannot run ({e}); apt-get install liburdfdom-tools");
            None
        }
    }
}

/// The cabinet with the oracle tracker: `model.urdf` parses, its tree is the static body with
/// the door (revolute) and the drawer (prismatic) as children, and the URDF axes and the
/// revolute origin agree with the ground truth (axis within 2°, axis line within 2 cm of the
/// true hinge point).
#[test]
fn the_cabinets_urdf_parses_and_matches_the_ground_truth() {
    let dir = scratch(SUITE, "cabinet");
    let out = Command::new(env!("CARGO_BIN_EXE_ipercept"))
        .args(["demo", "cabinet", "--tracker", "oracle", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join("model.urdf");
    let urdf = fs::read_to_string(&path).unwrap();
    if let Some(parsed) = check_urdf(&path) {
        assert!(parsed.contains("robot name is: cabinet"), "{parsed}");
        assert!(
            parsed.contains("root Link: body_0 has 2 child(ren)"),
            "{parsed}"
        );
    }
    let gt = read_json(&dir.join("groundtruth.json"));
    for (kind, gt_joint) in [("revolute", 0), ("prismatic", 1)] {
        let at = urdf
            .find(&format!("type=\"{kind}\""))
            .unwrap_or_else(|| panic!("no {kind} joint in {urdf}"));
        let joint = &urdf[at..at + urdf[at..].find("</joint>").unwrap()];
        let axis = unit(vec3(attribute(joint, "axis", "xyz")));
        let truth = &gt["joints"][gt_joint];
        let true_axis: Vec<f64> = truth["axis"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let true_axis = unit([true_axis[0], true_axis[1], true_axis[2]]);
        let err_deg = dot(axis, true_axis).abs().min(1.0).acos().to_degrees();
        assert!(err_deg < 2.0, "{kind}: axis error {err_deg:.2} deg\n{urdf}");
        let lower: f64 = attribute(joint, "limit", "lower").parse().unwrap();
        let upper: f64 = attribute(joint, "limit", "upper").parse().unwrap();
        assert!(
            lower <= 0.0 && upper > lower,
            "{kind}: limits {lower}..{upper}"
        );
        if kind == "revolute" {
            // The door hangs from the root: its origin is the hinge point in the camera frame.
            let o = vec3(attribute(joint, "origin", "xyz"));
            let p: Vec<f64> = truth["point"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let d = [o[0] - p[0], o[1] - p[1], o[2] - p[2]];
            let along = dot(d, true_axis);
            let off = (dot(d, d) - along * along).max(0.0).sqrt();
            assert!(off < 0.02, "hinge origin {off:.4} m off the true axis");
        }
    }
    let _ = fs::remove_dir_all(&dir);
}
