//! `--config FILE`: the online estimator's parameters from a TOML file. Every key is optional
//! and defaults to [`OnlineParams::default`] (paper 004's values where it gives them); unknown
//! keys are errors.
//!
//! ```toml
//! unexplained_m = 0.01          # a feature further than this (and 4σ) from its body's prediction ...
//! miss_frames = 3               # ... for this many frames leaves the body
//! min_new_body_features = 15    # f_min: agreeing features for a new body
//! min_motion_m = 0.01           # a new body must have moved its features this far
//! ransac_threshold_m = 0.01     # RANSAC inlier distance
//! assign_frames = 5             # frames a new feature is tracked before it is assigned
//! lost_frames = 5               # frames unseen before a feature is forgotten
//! static_camera = true          # the environment (body 0) is held still
//! joint_slack_std = [0.003, 0.0015]   # per-frame joint model slack [rad, m]
//! ```

use std::path::Path;

use anyhow::anyhow;
use serde::Deserialize;
use vision_core::online::OnlineParams;

/// The file's keys; see the module docs.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    unexplained_m: Option<f64>,
    miss_frames: Option<usize>,
    min_new_body_features: Option<usize>,
    min_motion_m: Option<f64>,
    ransac_threshold_m: Option<f64>,
    assign_frames: Option<usize>,
    lost_frames: Option<usize>,
    static_camera: Option<bool>,
    joint_slack_std: Option<[f64; 2]>,
}

fn positive(path: &Path, key: &str, x: Option<f64>) -> anyhow::Result<()> {
    match x {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(anyhow!(
            "{}: `{key}` must be a positive number, not {v}",
            path.display()
        )),
        _ => Ok(()),
    }
}

/// The parameters of `path`, or the defaults when `path` is `None`.
///
/// # Errors
/// The file cannot be read, is not valid TOML for the keys above, or a value is out of range
/// (the message names the file and the key).
pub fn online_params(path: Option<&Path>) -> anyhow::Result<OnlineParams> {
    let mut p = OnlineParams::default();
    let Some(path) = path else {
        return Ok(p);
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow!("{}: cannot read: {e}", path.display()))?;
    let c: Config =
        toml::from_str(&text).map_err(|e| anyhow!("{}: {}", path.display(), e.message()))?;
    positive(path, "unexplained_m", c.unexplained_m)?;
    positive(path, "min_motion_m", c.min_motion_m)?;
    positive(path, "ransac_threshold_m", c.ransac_threshold_m)?;
    if let Some(s) = c.joint_slack_std {
        positive(path, "joint_slack_std", Some(s[0]))?;
        positive(path, "joint_slack_std", Some(s[1]))?;
        p.joints.slack_std = s;
    }
    if c.min_new_body_features.is_some_and(|n| n < 3) {
        return Err(anyhow!(
            "{}: `min_new_body_features` must be at least 3",
            path.display()
        ));
    }
    if c.miss_frames == Some(0) || c.assign_frames == Some(0) {
        return Err(anyhow!(
            "{}: `miss_frames` and `assign_frames` must be at least 1",
            path.display()
        ));
    }
    p.unexplained_m = c.unexplained_m.unwrap_or(p.unexplained_m);
    p.miss_frames = c.miss_frames.unwrap_or(p.miss_frames);
    p.min_new_body_features = c.min_new_body_features.unwrap_or(p.min_new_body_features);
    p.min_motion_m = c.min_motion_m.unwrap_or(p.min_motion_m);
    p.ransac.threshold_m = c.ransac_threshold_m.unwrap_or(p.ransac.threshold_m);
    p.assign_frames = c.assign_frames.unwrap_or(p.assign_frames);
    p.lost_frames = c.lost_frames.unwrap_or(p.lost_frames);
    if c.static_camera == Some(false) {
        p.environment_accel_psd = None;
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> std::path::PathBuf {
        let path = std::env::temp_dir().join(format!(
            "ipercept-config-{name}-{}.toml",
            std::process::id()
        ));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn keys_override_the_defaults_and_bad_ones_are_named() {
        let p = online_params(None).unwrap();
        assert_eq!(p, OnlineParams::default());
        let f = write(
            "ok",
            "min_new_body_features = 10\nstatic_camera = false\njoint_slack_std = [0.01, 0.002]\n",
        );
        let p = online_params(Some(&f)).unwrap();
        assert_eq!(p.min_new_body_features, 10);
        assert_eq!(p.environment_accel_psd, None);
        assert_eq!(p.joints.slack_std, [0.01, 0.002]);
        assert_eq!(p.unexplained_m, OnlineParams::default().unexplained_m);
        let f = write("unknown", "f_min = 3\n");
        let e = online_params(Some(&f)).unwrap_err().to_string();
        assert!(e.contains("f_min"), "{e}");
        let f = write("neg", "unexplained_m = -1.0\n");
        let e = online_params(Some(&f)).unwrap_err().to_string();
        assert!(e.contains("unexplained_m"), "{e}");
        let e = online_params(Some(Path::new("/nonexistent/x.toml")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
    }
}
