//! Ground truth of a rendered recording in the DESIGN.md `groundtruth.json` format
//! (`"format":"ipercept.groundtruth/1"`).
//!
//! Axes and points are in the camera frame at t = 0 (metres); `cam_from_body` is row-major 4×4
//! per body id; `joint_values[j]` belongs to `joints[j]` (rad for revolute, m for prismatic, 0 for
//! rigid, and for disconnected (free) joints the rotation angle of the keyframed twist ξ in rad).
//! File names follow the TUM RGB-D conventions: `rgb/<t with 6 decimals>.png`,
//! `depth/<t>.png`, and `mask/<6-digit frame index>.png`.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use kinematics_core::joints::JointKind;

use crate::scene::{Joint, Scene};

/// The format tag.
pub const FORMAT: &str = "ipercept.groundtruth/1";

/// A joint type as written in `groundtruth.json` and `model.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointType {
    /// Rotation about an axis.
    Revolute,
    /// Translation along an axis.
    Prismatic,
    /// No relative motion.
    Rigid,
    /// No constraint.
    Disconnected,
}

impl JointType {
    /// The name used in the files.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Revolute => "revolute",
            Self::Prismatic => "prismatic",
            Self::Rigid => "rigid",
            Self::Disconnected => "disconnected",
        }
    }

    /// `true` for the types with an axis.
    #[must_use]
    pub fn has_axis(self) -> bool {
        matches!(self, Self::Revolute | Self::Prismatic)
    }
}

impl From<JointKind> for JointType {
    fn from(k: JointKind) -> Self {
        match k {
            JointKind::Revolute => Self::Revolute,
            JointKind::Prismatic => Self::Prismatic,
            JointKind::Rigid => Self::Rigid,
            JointKind::Disconnected => Self::Disconnected,
        }
    }
}

impl From<JointType> for JointKind {
    fn from(t: JointType) -> Self {
        match t {
            JointType::Revolute => Self::Revolute,
            JointType::Prismatic => Self::Prismatic,
            JointType::Rigid => Self::Rigid,
            JointType::Disconnected => Self::Disconnected,
        }
    }
}

impl core::fmt::Display for JointType {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Camera intrinsics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GtCamera {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
}

/// A body: its id is its mask value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtBody {
    /// Body id and mask value (0 = static scenery).
    pub id: usize,
    /// Name (`static` for the scenery).
    pub name: String,
    /// Centroid of the body's points at t = 0, camera frame (point scenes without images give
    /// it; the revolute position error of a joint without a true point needs it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centroid: Option<[f64; 3]>,
}

/// A joint between a parent and a child body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtJoint {
    /// Parent body id.
    pub parent: usize,
    /// Child body id.
    pub child: usize,
    /// The type.
    #[serde(rename = "type")]
    pub kind: JointType,
    /// Unit axis in the t = 0 camera frame (revolute, prismatic).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f64; 3]>,
    /// A point on the axis (revolute) or the child's origin (other types), t = 0 camera frame (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<[f64; 3]>,
}

/// One frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtFrame {
    /// Timestamp (s), as in `rgb.txt`.
    pub t: f64,
    /// RGB file, relative to the recording folder (absent for point scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rgb: Option<String>,
    /// Depth file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
    /// Mask file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<String>,
    /// Joint values, one per joint.
    pub joint_values: Vec<f64>,
    /// `cam_from_body` (row-major 4×4) by body id.
    #[serde(default)]
    pub cam_from_body: BTreeMap<String, [f64; 16]>,
}

/// A whole `groundtruth.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Always [`FORMAT`].
    pub format: String,
    /// Intrinsics (absent for point scenes without images).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<GtCamera>,
    /// Bodies.
    pub bodies: Vec<GtBody>,
    /// Joints.
    pub joints: Vec<GtJoint>,
    /// Frames.
    pub frames: Vec<GtFrame>,
}

fn axis_ok(a: &[f64; 3]) -> bool {
    let n2: f64 = a.iter().map(|x| x * x).sum();
    n2.is_finite() && n2 > 0.0
}

/// TUM-style file name of a timestamp: `<t with 6 decimals>.png`.
#[must_use]
pub fn tum_file_name(t: f64) -> String {
    format!("{t:.6}.png")
}

/// Timestamp of frame `index` at `rate_hz`, rounded to the microseconds the file names keep.
#[must_use]
pub fn frame_time(index: usize, rate_hz: f64) -> f64 {
    ((index as f64 / rate_hz) * 1e6).round() / 1e6
}

impl GroundTruth {
    /// Ground truth of `frame_count` frames of `scene` at `rate_hz`, frame `i` at
    /// [`frame_time`]`(i, rate_hz)`.
    #[must_use]
    pub fn from_scene(scene: &Scene, rate_hz: f64, frame_count: usize) -> Self {
        let c = &scene.camera;
        let camera = Some(GtCamera {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
        });
        let bodies = scene
            .bodies
            .iter()
            .enumerate()
            .map(|(i, b)| GtBody {
                id: i,
                name: b.name.clone(),
                centroid: None,
            })
            .collect();
        let cam0 = scene.cam_from_bodies(0.0);
        let mut joints = Vec::new();
        let mut joint_bodies = Vec::new();
        for (i, b) in scene.bodies.iter().enumerate() {
            let Some(parent) = b.parent else { continue };
            let cam_from_parent = cam0[parent];
            let unit = |a: [f64; 3]| {
                cam_from_parent
                    .transform_vector(&Vector3::from(a))
                    .try_normalize(1e-12)
                    .map_or([0.0; 3], Into::into)
            };
            let origin: [f64; 3] = cam0[i].translation.into();
            let (kind, axis, point) = match b.joint {
                Joint::Revolute { axis, point } => (
                    JointType::Revolute,
                    Some(unit(axis)),
                    (cam_from_parent * Vector3::from(point)).into(),
                ),
                Joint::Prismatic { axis } => (JointType::Prismatic, Some(unit(axis)), origin),
                Joint::Fixed => (JointType::Rigid, None, origin),
                Joint::Free => (JointType::Disconnected, None, origin),
            };
            joints.push(GtJoint {
                parent,
                child: i,
                kind,
                axis,
                point: Some(point),
            });
            joint_bodies.push(i);
        }
        let frames = (0..frame_count)
            .map(|k| {
                let t = frame_time(k, rate_hz);
                let poses = scene.cam_from_bodies(t);
                let joint_values = joint_bodies
                    .iter()
                    .map(|&i| {
                        let b = &scene.bodies[i];
                        match b.joint {
                            Joint::Free => b.free_twist(t).angular.norm(),
                            _ => b.joint_value(t),
                        }
                    })
                    .collect();
                GtFrame {
                    t,
                    rgb: Some(format!("rgb/{}", tum_file_name(t))),
                    depth: Some(format!("depth/{}", tum_file_name(t))),
                    mask: Some(format!("mask/{k:06}.png")),
                    joint_values,
                    cam_from_body: poses
                        .iter()
                        .enumerate()
                        .map(|(i, p)| (i.to_string(), p.to_row_major()))
                        .collect(),
                }
            })
            .collect();
        Self {
            format: FORMAT.into(),
            camera,
            bodies,
            joints,
            frames,
        }
    }

    /// The JSON text of `groundtruth.json`.
    ///
    /// # Errors
    /// A [`serde_json::Error`] if a number is not finite (JSON has no NaN).
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }

    /// Parses `groundtruth.json` (no semantic checks: see [`GroundTruth::validate`]).
    ///
    /// # Errors
    /// A [`serde_json::Error`] naming the line and the problem.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Checks what serde cannot: the format tag, axes present and non-zero where the type needs
    /// them, a point on every revolute axis, one joint value per joint in every frame.
    ///
    /// # Errors
    /// One line naming the offending joint or frame.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "format is \"{}\", expected \"{FORMAT}\"",
                self.format
            ));
        }
        for j in &self.joints {
            let name = format!("joint {}->{} ({})", j.parent, j.child, j.kind);
            if j.kind.has_axis() && !j.axis.is_some_and(|a| axis_ok(&a)) {
                return Err(format!("{name} has no usable axis"));
            }
            if j.kind == JointType::Revolute && j.point.is_none() {
                return Err(format!("{name} has no point"));
            }
        }
        for (k, f) in self.frames.iter().enumerate() {
            if f.joint_values.len() != self.joints.len() {
                return Err(format!(
                    "frame {k} has {} joint values for {} joints",
                    f.joint_values.len(),
                    self.joints.len()
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kinematics_core::se3::Se3;

    #[test]
    fn cabinet_ground_truth_has_the_design_format() {
        let scene = Scene::cabinet();
        let gt = GroundTruth::from_scene(&scene, 30.0, 271);
        let json = gt.to_json().unwrap();
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v["format"], "ipercept.groundtruth/1");
        assert_eq!(v["camera"]["width"], 640);
        assert_eq!(v["camera"]["fx"], 525.0);
        assert_eq!(v["bodies"][0]["name"], "static");
        assert_eq!(v["bodies"][2]["id"], 2);
        assert_eq!(v["joints"][0]["type"], "revolute");
        assert_eq!(v["joints"][1]["type"], "prismatic");
        assert_eq!(v["joints"][1]["child"], 2);
        let f = &v["frames"][30];
        assert_eq!(f["t"], 1.0);
        assert_eq!(f["rgb"], "rgb/1.000000.png");
        assert_eq!(f["depth"], "depth/1.000000.png");
        assert_eq!(f["mask"], "mask/000030.png");
        assert_eq!(f["cam_from_body"]["1"].as_array().unwrap().len(), 16);
        assert_eq!(f["joint_values"].as_array().unwrap().len(), 2);
        // serde_json parses floats to within an ulp (exact round trips need its
        // `float_roundtrip` feature), so compare numbers with a tolerance.
        let back = GroundTruth::from_json(&json).unwrap();
        assert!(back.bodies == gt.bodies && back.frames.len() == gt.frames.len());
        for (a, b) in back.frames.iter().zip(&gt.frames) {
            assert!(a.rgb == b.rgb && a.mask == b.mask && (a.t - b.t).abs() < 1e-12);
            for (k, m) in &a.cam_from_body {
                assert!(m
                    .iter()
                    .zip(&b.cam_from_body[k])
                    .all(|(x, y)| (x - y).abs() < 1e-12));
            }
        }
        assert_eq!(gt.frames[270].t, 9.0);
        assert!((gt.frames[270].joint_values[0] - 45f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn joints_are_in_the_first_camera_frame_and_match_the_poses() {
        let scene = Scene::door();
        let gt = GroundTruth::from_scene(&scene, 10.0, 71);
        let j = &gt.joints[0];
        let axis = Vector3::from(j.axis.unwrap());
        let point = Vector3::from(j.point.unwrap());
        let pose = |k: usize, id: &str| {
            Se3::try_from_row_major_eps(&gt.frames[k].cam_from_body[id], 1e-9).unwrap()
        };
        // The child's displacement since t = 0 is a rotation by q about the axis line.
        let d = pose(70, "1") * pose(0, "1").inverse();
        let q = gt.frames[70].joint_values[0];
        assert!((q - 80f64.to_radians()).abs() < 1e-12);
        for s in [-0.3, 0.0, 0.5] {
            let p = point + axis * s;
            assert!((d * p - p).norm() < 1e-9);
        }
        let off = point + axis.cross(&Vector3::x()).try_normalize(1e-12).unwrap() * 0.1;
        let moved = d * off - point;
        let cos = moved.dot(&(off - point)) / (0.1 * moved.norm());
        assert!((cos - q.cos()).abs() < 1e-9);
        // The static body does not move.
        assert_eq!(pose(0, "0"), pose(70, "0"));
    }
}
