//! Pinhole camera model.
//!
//! Convention: camera frame x right, y down, z forward (optical axis); pixel (u, v) with the origin
//! at the centre of the top-left pixel, as in OpenCV and the TUM RGB-D benchmark.

use core::fmt;

/// Why a camera or a point cannot be used.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum CameraError {
    /// A focal length is not finite and positive, or a principal point coordinate is not finite.
    InvalidIntrinsics {
        /// Offending values `[fx, fy, cx, cy]`.
        values: [f64; 4],
    },
    /// Depth is not finite and positive (0 is the TUM code for "no depth").
    InvalidDepth {
        /// The offending depth in metres.
        depth_m: f64,
    },
    /// The point is behind the camera, on the image plane, or not finite.
    NotInFront,
}

impl fmt::Display for CameraError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidIntrinsics { values } => write!(
                f,
                "invalid pinhole intrinsics fx={}, fy={}, cx={}, cy={}: focal lengths must be finite and positive",
                values[0], values[1], values[2], values[3]
            ),
            Self::InvalidDepth { depth_m } => {
                write!(f, "invalid depth {depth_m} m: must be finite and positive")
            }
            Self::NotInFront => write!(f, "point is not in front of the camera"),
        }
    }
}

impl core::error::Error for CameraError {}

/// Pinhole intrinsics without distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

impl Pinhole {
    /// Builds a camera, checking that the focal lengths are finite and positive.
    ///
    /// # Errors
    /// [`CameraError::InvalidIntrinsics`] when they are not.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, CameraError> {
        let ok = fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0;
        if !ok || !cx.is_finite() || !cy.is_finite() {
            return Err(CameraError::InvalidIntrinsics {
                values: [fx, fy, cx, cy],
            });
        }
        Ok(Self { fx, fy, cx, cy })
    }

    /// Intrinsics as `[fx, fy, cx, cy]`.
    #[inline]
    #[must_use]
    pub fn intrinsics(&self) -> [f64; 4] {
        [self.fx, self.fy, self.cx, self.cy]
    }

    /// The 3-D point (camera frame, metres) seen at pixel `(u, v)` with depth `depth_m` along z.
    ///
    /// # Errors
    /// [`CameraError::InvalidDepth`] for zero, negative or non-finite depth;
    /// [`CameraError::NotInFront`] for non-finite pixel coordinates.
    pub fn unproject(&self, u: f64, v: f64, depth_m: f64) -> Result<[f64; 3], CameraError> {
        if !(depth_m.is_finite() && depth_m > 0.0) {
            return Err(CameraError::InvalidDepth { depth_m });
        }
        if !(u.is_finite() && v.is_finite()) {
            return Err(CameraError::NotInFront);
        }
        Ok([
            (u - self.cx) / self.fx * depth_m,
            (v - self.cy) / self.fy * depth_m,
            depth_m,
        ])
    }

    /// The pixel where the camera-frame point `p` is seen.
    ///
    /// # Errors
    /// [`CameraError::NotInFront`] when `p` is not finite or has `z <= 0`.
    pub fn project(&self, p: [f64; 3]) -> Result<(f64, f64), CameraError> {
        let [x, y, z] = p;
        if !(x.is_finite() && y.is_finite() && z.is_finite() && z > 0.0) {
            return Err(CameraError::NotInFront);
        }
        Ok((self.fx * x / z + self.cx, self.fy * y / z + self.cy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ROUND_TRIP_TOL_PX: f64 = 1e-9;

    #[test]
    fn rejects_bad_intrinsics_and_depth() {
        assert!(Pinhole::new(0.0, 500.0, 320.0, 240.0).is_err());
        assert!(Pinhole::new(f64::NAN, 500.0, 320.0, 240.0).is_err());
        let cam = Pinhole::new(500.0, 500.0, 320.0, 240.0).unwrap();
        assert_eq!(
            cam.unproject(1.0, 2.0, 0.0),
            Err(CameraError::InvalidDepth { depth_m: 0.0 })
        );
        assert!(cam.unproject(1.0, 2.0, f64::NAN).is_err());
        assert_eq!(cam.project([0.0, 0.0, -1.0]), Err(CameraError::NotInFront));
    }

    proptest! {
        #[test]
        fn unproject_then_project_is_identity(u in -100.0..740.0f64, v in -100.0..580.0f64, z in 0.1..10.0f64) {
            let cam = Pinhole::new(525.0, 520.0, 319.5, 239.5).unwrap();
            let p = cam.unproject(u, v, z).unwrap();
            prop_assert!((p[2] - z).abs() < 1e-12);
            let (u2, v2) = cam.project(p).unwrap();
            prop_assert!((u - u2).abs() < ROUND_TRIP_TOL_PX && (v - v2).abs() < ROUND_TRIP_TOL_PX);
        }
    }
}
