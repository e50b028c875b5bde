//! `ipercept live` with no sensor attached: a one-line error naming the device and exit code 2,
//! with and without each sensor's cargo feature (CI runs this with `--features webcam,openni2`
//! and without); with `openni2`, the RGB-D path on OpenNI2's software `Dummy` device.

use std::process::{Command, Output};

/// Exit code for bad usage or bad input.
const EXIT_BAD_INPUT: i32 = 2;

fn live(args: &[&str]) -> Output {
    let out_dir = std::env::temp_dir().join(format!("ipercept-cli-live-{}", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_ipercept"))
        .arg("live")
        .args(args)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap_or_else(|e| panic!("cannot run ipercept: {e}"));
    let _ = std::fs::remove_dir_all(&out_dir);
    out
}

/// The single stderr line of a failed run, checked for exit code 2 and no output.
fn one_line_error(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT), "stderr: {stderr}");
    let lines: Vec<_> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    lines[0].to_owned()
}

#[test]
fn a_missing_webcam_is_named() {
    let line = one_line_error(&live(&["--webcam", "/dev/video99"]));
    assert!(line.starts_with("error: /dev/video99: "), "{line}");
    if cfg!(feature = "webcam") {
        assert!(line.contains("cannot open the camera"), "{line}");
        assert!(line.contains("No such file or directory"), "{line}");
    } else {
        assert!(line.contains("no V4L2 support"), "{line}");
    }
}

#[test]
fn a_device_that_is_not_a_camera_is_named() {
    let line = one_line_error(&live(&["--webcam", "/dev/null"]));
    assert!(line.starts_with("error: /dev/null: "), "{line}");
    if cfg!(feature = "webcam") {
        assert!(line.contains("not a video capture device"), "{line}");
    }
}

#[test]
fn openni2_with_no_sensor_is_named() {
    let out = live(&["--openni2", "--frames", "1"]);
    if cfg!(feature = "openni2") && out.status.success() {
        eprintln!("skipped: an OpenNI2 sensor is attached");
        return;
    }
    let line = one_line_error(&out);
    assert!(line.starts_with("error: OpenNI2 device (any): "), "{line}");
    if cfg!(feature = "openni2") {
        assert!(line.contains("no device found"), "{line}");
    } else {
        assert!(line.contains("built without OpenNI2 support"), "{line}");
    }
    let line = one_line_error(&live(&["--openni2", "no-such-uri"]));
    assert!(
        line.starts_with("error: OpenNI2 device no-such-uri: "),
        "{line}"
    );
}

#[test]
fn realsense_with_no_camera_is_named() {
    // The realsense feature needs librealsense2 to link; without it the build says so.
    if cfg!(feature = "realsense") {
        eprintln!("skipped: built with realsense (needs a camera to say more)");
        return;
    }
    let line = one_line_error(&live(&["--realsense"]));
    assert!(line.starts_with("error: RealSense (any): "), "{line}");
    assert!(line.contains("built without RealSense support"), "{line}");
}

#[test]
fn one_device_is_required() {
    let out = live(&[]);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--webcam"), "{stderr}");
    let out = live(&["--webcam", "/dev/video0", "--openni2"]);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
}

/// The RGB-D path end to end on OpenNI2's software `Dummy` device (shipped with libopenni2-0):
/// the online pipeline runs over the requested frames and model.json records them.
#[cfg(feature = "openni2")]
#[test]
fn openni2_dummy_device_runs_the_online_pipeline() {
    let dir = std::env::temp_dir().join(format!("ipercept-cli-live-dummy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(env!("CARGO_BIN_EXE_ipercept"))
        .args(["live", "--openni2", "Dummy", "--frames", "35"])
        .args(["--intrinsics", "262.5,262.5,159.5,119.5", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stderr: {stderr}");
    assert!(
        stdout.starts_with("OpenNI2 device Dummy: 35 frames, "),
        "stdout: {stdout}"
    );
    assert!(stderr.contains("intrinsics fx 262.5 fy 262.5"), "{stderr}");
    let text = std::fs::read_to_string(dir.join("model.json")).unwrap();
    let model: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(model["format"], "ipercept.model/1");
    assert_eq!(model["frames"], 35);
    assert_eq!(model["timing"]["frames"], 35);
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(feature = "openni2")]
#[path = "../../arm/tests/support/mock_ur.rs"]
mod mock_ur;

/// `live --ur` end to end without hardware (issue 10: the loop's code drives a real arm):
/// OpenNI2's `Dummy` sensor as the camera and a mock UR controller on loopback as the arm. Every
/// frame the controller reads the tool pose over RTDE and commands a `speedl` through the
/// driver's envelope; the dummy scene shows no moving part, so exploration never ends and the
/// run stops at `--frames` with the arm stopped and `interaction.json` written (no truth).
#[cfg(feature = "openni2")]
#[test]
fn openni2_dummy_device_drives_a_mock_ur_arm_through_the_envelope() {
    let mock = mock_ur::MockUr::start(mock_ur::Handshake::Normal);
    let dir = std::env::temp_dir().join(format!("ipercept-cli-live-ur-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let ports = format!("{},{}", mock.rtde_addr.port(), mock.script_addr.port());
    // The mock's tool is at (0.1, 0.2, 0.3) m; the camera 1 m in front of it, looking along
    // the base's +y.
    let out = Command::new(env!("CARGO_BIN_EXE_ipercept"))
        .args(["live", "--openni2", "Dummy", "--frames", "20"])
        .args(["--intrinsics", "262.5,262.5,159.5,119.5", "--no-rrd"])
        .args(["--ur", "127.0.0.1", "--ur-ports", &ports])
        .args([
            "--base-from-camera",
            "0.1,-0.8,0.3,-0.7071068,0,0,0.7071068",
        ])
        .args(["--workspace", "-0.4,-0.3,0.0,0.6,0.7,0.8", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {stderr}");
    let text = std::fs::read_to_string(dir.join("interaction.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["frames"], 20, "{report}");
    assert_eq!(report["policy"], "active");
    assert_eq!(report["stopped_on"], "limit", "{report}");
    assert!(report["final_true"].is_null(), "{report}");
    assert!(dir.join("model.json").exists());
    let mut lines = Vec::new();
    while let Some(line) = mock.no_line_for(std::time::Duration::from_millis(300)) {
        lines.push(line);
    }
    let speeds: Vec<f64> = lines
        .iter()
        .filter_map(|l| l.strip_prefix("speedl(["))
        .map(|l| {
            let v: Vec<f64> = l
                .split(']')
                .next()
                .unwrap()
                .split(',')
                .map(|x| x.parse().unwrap())
                .collect();
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
        })
        .collect();
    eprintln!(
        "{} URScript lines: {} speedl (fastest {:.4} m/s), last {:?}",
        lines.len(),
        speeds.len(),
        speeds.iter().copied().fold(0.0, f64::max),
        lines.last()
    );
    assert!(!speeds.is_empty(), "no speedl: {lines:?}");
    // The controller explores at 5 cm/s; the envelope (0.25 m/s) never needs to cut it.
    assert!(speeds.iter().all(|&s| s <= 0.05 + 1e-6), "{speeds:?}");
    assert!(speeds.iter().any(|&s| s > 0.0), "{speeds:?}");
    assert!(
        lines.last().is_some_and(|l| l.starts_with("stopl(")),
        "the arm is stopped at the end: {lines:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ur_options_are_checked_before_anything_moves() {
    let line = one_line_error(&live(&[
        "--webcam",
        "/dev/video99",
        "--ur",
        "127.0.0.1",
        "--base-from-camera",
        "0,0,0,0,0,0,1",
        "--workspace",
        "-1,-1,-1,1,1,1",
    ]));
    assert!(line.contains("--ur needs an RGB-D sensor"), "{line}");
    let line = one_line_error(&live(&[
        "--openni2",
        "--ur",
        "127.0.0.1",
        "--base-from-camera",
        "1,2,3",
        "--workspace",
        "-1,-1,-1,1,1,1",
    ]));
    assert!(
        line.starts_with("error: --base-from-camera 1,2,3: "),
        "{line}"
    );
    let line = one_line_error(&live(&[
        "--openni2",
        "--ur",
        "127.0.0.1",
        "--base-from-camera",
        "0,0,0,0,0,0,1",
        "--workspace",
        "1,1,1,-1,-1,-1",
    ]));
    assert!(
        line.starts_with("error: --workspace 1,1,1,-1,-1,-1: "),
        "{line}"
    );
    // --ur needs both.
    let out = live(&["--openni2", "--ur", "127.0.0.1"]);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
}
