//! ROS camera_info YAML: round trip through a file and bad values naming the file and key.

// Helpers outside #[test] functions unwrap too: a failing unwrap is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::fs;

use common::TempDir;
use ipercept_rgbd::{CameraInfo, CameraInfoError};
use vision_core::camera::Pinhole;

#[test]
fn camera_yaml_round_trip() {
    let tmp = TempDir::new("camyaml");
    let path = tmp.path().join("camera.yaml");
    let mut info = CameraInfo::new(
        640,
        480,
        Pinhole::new(525.123456789, 524.5, 319.5, 239.25).unwrap(),
    );
    for name in [None, Some("kinect"), Some("my camera: \"left\" #1")] {
        info.camera_name = name.map(Into::into);
        info.distortion_coefficients = vec![0.1, -0.25, 1e-7, 0.0, 3.5];
        info.write(&path).unwrap();
        assert_eq!(CameraInfo::read(&path).unwrap(), info);
    }
    info.distortion_model = None;
    info.distortion_coefficients.clear();
    info.write(&path).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.contains("image_width: 640\n"));
    assert!(
        text.contains("data: [525.123456789, 0, 319.5, 0, 524.5, 239.25, 0, 0, 1]"),
        "{text}"
    );
    assert_eq!(CameraInfo::read(&path).unwrap(), info);
}

fn write_and_read(name: &str, text: &str) -> (TempDir, CameraInfoError) {
    let tmp = TempDir::new(name);
    let path = tmp.path().join("camera.yaml");
    fs::write(&path, text).unwrap();
    let e = CameraInfo::read(&path).unwrap_err();
    assert!(e.to_string().contains("camera.yaml"), "{e}");
    (tmp, e)
}

const GOOD: &str = "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0]\n";

#[test]
fn nan_in_yaml() {
    for nan in ["nan", ".nan", "NaN", ".inf", "-inf"] {
        let (_tmp, e) = write_and_read("nan", &GOOD.replacen("319.5", nan, 1));
        match &e {
            CameraInfoError::InvalidValue { key, .. } => assert_eq!(key, "camera_matrix.data"),
            _ => panic!("{nan}: {e}"),
        }
        assert!(
            e.to_string().contains("camera_matrix.data") && e.to_string().contains("not finite"),
            "{e}"
        );
    }
}

#[test]
fn zero_focal_length() {
    let (_tmp, e) = write_and_read("zerofocal", &GOOD.replacen("525.0", "0", 1));
    assert!(matches!(e, CameraInfoError::InvalidValue { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("camera_matrix.data") && msg.contains("fx"),
        "{msg}"
    );
    let (_tmp, e) = write_and_read("negfocal", &GOOD.replace("0.0, 525.0,", "0.0, -525.0,"));
    assert!(e.to_string().contains("fy"), "{e}");
}

#[test]
fn missing_key_and_syntax_error_name_the_file() {
    let (_tmp, e) = write_and_read("nowidth", &GOOD.replace("image_width: 640\n", ""));
    assert!(
        matches!(e, CameraInfoError::MissingKey { ref key, .. } if key == "image_width"),
        "{e}"
    );
    let (_tmp, e) = write_and_read("syntax", &format!("{GOOD}camera_name [x\n"));
    assert!(matches!(e, CameraInfoError::Syntax { line: 7, .. }), "{e}");
    assert!(e.to_string().contains("camera.yaml:7"), "{e}");
    let tmp = TempDir::new("nofile");
    let e = CameraInfo::read(tmp.path().join("absent.yaml")).unwrap_err();
    assert!(
        matches!(e, CameraInfoError::Io { .. }) && e.to_string().contains("absent.yaml"),
        "{e}"
    );
}
