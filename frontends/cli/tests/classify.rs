//! `ipercept classify` end to end (issue 8, paper 002): learn a simulated object set, push every
//! object from its skeleton's end points, and match a shuffled second presentation. With
//! interaction every object of both sets must be matched; the revolute joints found are checked
//! against the sim's truth; bad input exits 2.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;

use serde_json::Value;

mod common;
use common::{ipercept, scratch, EXIT_BAD_INPUT};

/// Scratch directories of this suite are named after it.
const SUITE: &str = "classify";

fn classify(set: &str) -> Value {
    let dir = scratch(SUITE, set);
    let out = ipercept()
        .args(["classify", "--set", set, "--seed", "7", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("vision only") && stdout.contains("vision + interaction"));
    println!("{stdout}");
    let file: Value =
        serde_json::from_str(&fs::read_to_string(dir.join("classify.json")).unwrap()).unwrap();
    let _ = fs::remove_dir_all(&dir);
    let n = file["objects"].as_u64().unwrap() as usize;
    assert_eq!(file["format"], "ipercept.classify/1");
    let mut truth: Vec<usize> = file["query_truth"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    truth.sort_unstable();
    assert_eq!(
        truth,
        (0..n).collect::<Vec<_>>(),
        "the queries are a shuffle"
    );
    for key in ["vision_only", "with_interaction"] {
        let m = file[key].as_array().unwrap();
        assert_eq!(m.len(), n);
        for row in m {
            let row = row.as_array().unwrap();
            assert_eq!(row.len(), n);
            assert!(row
                .iter()
                .all(|p| (0.0..=1.0).contains(&p.as_f64().unwrap())));
        }
    }
    // Issue 8: with interaction every object is matched.
    assert_eq!(
        file["correct_with_interaction"].as_u64().unwrap() as usize,
        n,
        "{}",
        file["best_with_interaction"]
    );
    file
}

fn reports(file: &Value) -> Vec<&Value> {
    file["learned"]
        .as_array()
        .unwrap()
        .iter()
        .chain(file["queried"].as_array().unwrap())
        .collect()
}

#[test]
fn every_stuffed_animal_is_matched_and_its_pushed_limbs_are_revolute() {
    let file = classify("stuffed");
    assert_eq!(file["objects"], 8);
    for r in reports(&file) {
        let found = r["interaction"]["revolute_joints"].as_u64().unwrap();
        let truth = r["true_revolute_joints"].as_u64().unwrap();
        // Every animal has a limb that turns when pushed at its end; no more joints are found
        // than it has (a push from a limb's end reveals that limb's outermost joint).
        assert!(
            found >= 1 && found <= truth,
            "{}: {found} of {truth}",
            r["name"]
        );
        assert_eq!(
            r["vision"]["revolute_joints"], 0,
            "vision alone finds no joint"
        );
        assert!(r["pushes_turned"].as_u64().unwrap() >= 1);
        assert_eq!(
            r["pushes_whole"], 0,
            "the torso is held by the table: {}",
            r["name"]
        );
    }
}

#[test]
fn every_sock_is_matched_and_each_moves_as_one_piece() {
    let file = classify("socks");
    assert_eq!(file["objects"], 5);
    let mut whole = 0;
    for r in reports(&file) {
        assert_eq!(r["interaction"]["revolute_joints"], 0, "{}", r["name"]);
        assert_eq!(r["pushes_turned"], 0, "{}", r["name"]);
        whole += r["pushes_whole"].as_u64().unwrap();
    }
    assert!(whole >= 5, "pushes moved the whole sock {whole} times");
}

#[test]
fn an_unknown_set_exits_2_naming_it() {
    let dir = scratch(SUITE, "bad");
    let out = ipercept()
        .args(["classify", "--set", "teapots", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("teapots") && err.lines().count() <= 2, "{err}");
    assert!(!dir.join("classify.json").exists());
    let _ = fs::remove_dir_all(&dir);
}
