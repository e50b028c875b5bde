//! ROS camera_info YAML and `--intrinsics` parsing: arbitrary text never panics; whatever parses
//! is a valid camera and survives a write → read round trip unchanged.

#![no_main]

use std::path::Path;

use ipercept_rgbd::{parse_intrinsics, CameraInfo};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(info) = CameraInfo::from_yaml_str(text, Path::new("fuzz.yaml")) {
        let [fx, fy, cx, cy] = info.camera.intrinsics();
        assert!(
            fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0,
            "{info:?}"
        );
        assert!(cx.is_finite() && cy.is_finite(), "{info:?}");
        let again = CameraInfo::from_yaml_str(&info.to_yaml(), Path::new("again.yaml"))
            .unwrap_or_else(|e| {
                panic!("written YAML does not parse back: {e}\n{}", info.to_yaml())
            });
        assert_eq!(again, info, "round trip changed the camera");
    }
    if let Ok(cam) = parse_intrinsics(text) {
        let [fx, fy, cx, cy] = cam.intrinsics();
        assert!(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite());
        assert!(cx.is_finite() && cy.is_finite());
    }
});
