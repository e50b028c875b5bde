//! The `--intrinsics fx,fy,cx,cy` command-line form of a pinhole camera.

use vision_core::camera::{CameraError, Pinhole};

/// Names of the four values, in order.
const NAMES: [&str; 4] = ["fx", "fy", "cx", "cy"];

/// Why an `fx,fy,cx,cy` string is not a camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IntrinsicsError {
    /// Not exactly four comma-separated values.
    #[error("intrinsics `{text}`: expected 4 comma-separated values fx,fy,cx,cy, found {found}")]
    WrongCount {
        /// The input.
        text: String,
        /// Number of values found.
        found: usize,
    },
    /// A value is not a number.
    #[error("intrinsics `{text}`: {name} = `{value}` is not a number")]
    NotANumber {
        /// The input.
        text: String,
        /// Which value (`fx`, `fy`, `cx`, `cy`).
        name: &'static str,
        /// The offending text.
        value: String,
    },
    /// The numbers do not make a camera (non-finite, zero or negative focal length, ...).
    #[error("intrinsics `{text}`: {source}")]
    Invalid {
        /// The input.
        text: String,
        /// Why the camera model rejects them.
        source: CameraError,
    },
}

/// Parses `"fx,fy,cx,cy"` (pixels; spaces around values allowed) into a [`Pinhole`].
///
/// # Example
/// ```
/// let cam = ipercept_rgbd::parse_intrinsics("525, 525, 319.5, 239.5").unwrap();
/// assert_eq!(cam.intrinsics(), [525.0, 525.0, 319.5, 239.5]);
/// assert!(ipercept_rgbd::parse_intrinsics("0,525,319.5,239.5").is_err());
/// ```
///
/// # Errors
/// [`IntrinsicsError::WrongCount`], [`IntrinsicsError::NotANumber`], [`IntrinsicsError::Invalid`].
pub fn parse_intrinsics(text: &str) -> Result<Pinhole, IntrinsicsError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != NAMES.len() {
        return Err(IntrinsicsError::WrongCount {
            text: text.into(),
            found: parts.len(),
        });
    }
    let mut v = [0.0; 4];
    for ((slot, part), name) in v.iter_mut().zip(&parts).zip(NAMES) {
        *slot = part.parse().map_err(|_| IntrinsicsError::NotANumber {
            text: text.into(),
            name,
            value: (*part).into(),
        })?;
    }
    Pinhole::new(v[0], v[1], v[2], v[3]).map_err(|source| IntrinsicsError::Invalid {
        text: text.into(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_and_bad_intrinsics() {
        let cam = parse_intrinsics("500,510,320,240").unwrap();
        assert_eq!(cam.intrinsics(), [500.0, 510.0, 320.0, 240.0]);
        assert!(matches!(
            parse_intrinsics("500,510,320"),
            Err(IntrinsicsError::WrongCount { found: 3, .. })
        ));
        assert!(matches!(
            parse_intrinsics("500,510,320,240,1"),
            Err(IntrinsicsError::WrongCount { found: 5, .. })
        ));
        let e = parse_intrinsics("500,abc,320,240").unwrap_err();
        assert!(matches!(e, IntrinsicsError::NotANumber { name: "fy", .. }));
        assert!(e.to_string().contains("fy = `abc`"), "{e}");
        for bad in [
            "0,510,320,240",
            "-1,510,320,240",
            "NaN,510,320,240",
            "500,inf,320,240",
            "500,510,nan,240",
        ] {
            assert!(
                matches!(parse_intrinsics(bad), Err(IntrinsicsError::Invalid { .. })),
                "{bad}"
            );
        }
        assert!(matches!(
            parse_intrinsics(""),
            Err(IntrinsicsError::WrongCount { found: 1, .. })
        ));
    }
}
