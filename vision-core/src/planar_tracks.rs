//! Paper 003's image side: features selected before the interaction and tracked through it, as
//! the tracks [`kinematics_core::planar::extract`] reads.
//!
//! Shi–Tomasi corners are detected in the first frame only (the paper selects its features
//! before the arm appears, so none lies on the arm); pyramidal KLT with the forward–backward
//! check follows them frame to frame, and the appearance-drift test drops a feature whose window
//! slid off what it tracked (e.g. under the pusher). A feature lost in any frame is left out of
//! the tracks: the paper discards the noisy tracks of occluded features.
//!
//! # Example
//!
//! ```
//! use vision_core::image::{ImageView, Rgb8};
//! use vision_core::planar_tracks::{PlanarTrackParams, PlanarTracker};
//!
//! // A checkerboard shifting one pixel per frame.
//! let (w, h) = (96, 72);
//! let frame = |shift: usize| -> Vec<Rgb8> {
//!     (0..w * h)
//!         .map(|i| {
//!             let (x, y) = ((i % w + shift) / 12, i / w / 12);
//!             if (x + y) % 2 == 0 { [230; 3] } else { [20; 3] }
//!         })
//!         .collect()
//! };
//! let mut tracker = PlanarTracker::new(PlanarTrackParams::default())?;
//! for k in 0..3 {
//!     let pixels = frame(k);
//!     tracker.push_frame(ImageView::new(w, h, w, &pixels).unwrap())?;
//! }
//! let tracks = tracker.tracks();
//! assert!(tracks.ids.len() > 5);
//! // Each corner moved 2 px to the left.
//! let p = &tracks.positions[..3];
//! assert!((p[0][0] - p[2][0] - 2.0).abs() < 0.1 && (p[0][1] - p[2][1]).abs() < 0.1);
//! # Ok::<(), vision_core::planar_tracks::PlanarTrackError>(())
//! ```

use alloc::vec::Vec;
use core::fmt;

use crate::corners::CornerParams;
use crate::features::{DriftParams, FeatureError, FeatureSet};
use crate::image::{gray_from_rgb_pixel, ImageError, ImageView, Rgb8};
use crate::klt::{KltError, KltParams, KltTracker};

/// Parameters of [`PlanarTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarTrackParams {
    /// Corners detected in the first frame at most (default 500: the paper tracks "enough
    /// features" for the hulls to match the links).
    pub features: usize,
    /// Corner detection (default: OpenCV's quality 0.01 and a 5 px minimum distance, so that
    /// thin parts and the tips that give a link its length get features).
    pub corners: CornerParams,
    /// Tracking (default: OpenCV's, with a 1 px forward–backward check).
    pub klt: KltParams,
    /// Appearance-drift test (default: [`DriftParams::default`]); `None` turns it off.
    pub drift: Option<DriftParams>,
}

impl Default for PlanarTrackParams {
    fn default() -> Self {
        Self {
            features: 500,
            corners: CornerParams {
                min_distance_px: 5.0,
                ..CornerParams::default()
            },
            klt: KltParams {
                fb_max_px: Some(1.0),
                ..KltParams::default()
            },
            drift: Some(DriftParams::default()),
        }
    }
}

/// Errors of [`PlanarTracker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PlanarTrackError {
    /// A frame's size differs from the first frame's.
    SizeChanged {
        /// The first frame's size.
        expected: (usize, usize),
        /// This frame's.
        got: (usize, usize),
    },
    /// The image could not be viewed.
    Image(ImageError),
    /// Tracking failed.
    Klt(KltError),
    /// Detection or tracking of the feature set failed.
    Features(FeatureError),
}

impl fmt::Display for PlanarTrackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SizeChanged { expected, got } => write!(
                f,
                "frame size {}x{} differs from the first frame's {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            Self::Image(e) => write!(f, "image: {e}"),
            Self::Klt(e) => write!(f, "tracking: {e}"),
            Self::Features(e) => write!(f, "features: {e}"),
        }
    }
}

impl core::error::Error for PlanarTrackError {}

/// The tracks of the features that survived every frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanarTracks {
    /// Frames tracked.
    pub frames: usize,
    /// The features' ids (ascending), one per track.
    pub ids: Vec<u64>,
    /// Track-major positions, px: track `i` in frame `t` is `positions[i * frames + t]`, as
    /// [`kinematics_core::planar::Tracks::new`] takes them.
    pub positions: Vec<[f64; 2]>,
}

/// Tracks the first frame's corners through the following frames ([module docs](self)).
#[derive(Debug, Clone)]
pub struct PlanarTracker {
    params: PlanarTrackParams,
    klt: KltTracker,
    set: FeatureSet,
    gray: Vec<u8>,
    size: Option<(usize, usize)>,
    /// Ids of the first frame's features.
    ids: Vec<u64>,
    /// Frame-major positions of those features; NaN once lost.
    history: Vec<[f32; 2]>,
    frames: usize,
}

impl PlanarTracker {
    /// A tracker with no frame yet.
    ///
    /// # Errors
    /// [`PlanarTrackError::Klt`] for invalid KLT parameters.
    pub fn new(params: PlanarTrackParams) -> Result<Self, PlanarTrackError> {
        Ok(Self {
            klt: KltTracker::new(params.klt).map_err(PlanarTrackError::Klt)?,
            set: FeatureSet::new(params.features, params.corners),
            params,
            gray: Vec::new(),
            size: None,
            ids: Vec::new(),
            history: Vec::new(),
            frames: 0,
        })
    }

    /// Frames pushed.
    #[must_use]
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Features still tracked.
    #[must_use]
    pub fn alive(&self) -> usize {
        self.set.features().len()
    }

    /// Detects (first frame) or tracks (later frames) the features in `rgb`.
    ///
    /// # Errors
    /// [`PlanarTrackError::SizeChanged`], and those of the steps; after an error the tracker
    /// should be dropped.
    pub fn push_frame(&mut self, rgb: ImageView<'_, Rgb8>) -> Result<(), PlanarTrackError> {
        self.push_frame_masked(rgb, None)
    }

    /// [`push_frame`](Self::push_frame) with the first frame's corners detected only where
    /// `mask` (the frame's size) is non-zero, e.g. inside an object's region (paper 002); later
    /// frames ignore `mask`.
    ///
    /// # Errors
    /// As [`push_frame`](Self::push_frame); [`PlanarTrackError::Features`] for a mask of another
    /// size.
    pub fn push_frame_masked(
        &mut self,
        rgb: ImageView<'_, Rgb8>,
        mask: Option<ImageView<'_, u8>>,
    ) -> Result<(), PlanarTrackError> {
        let (w, h) = (rgb.width(), rgb.height());
        if let Some(size) = self.size {
            if size != (w, h) {
                return Err(PlanarTrackError::SizeChanged {
                    expected: size,
                    got: (w, h),
                });
            }
        }
        self.gray.clear();
        for row in rgb.rows() {
            self.gray
                .extend(row.iter().map(|&p| gray_from_rgb_pixel(p)));
        }
        let gray = ImageView::new(w, h, w, &self.gray).map_err(PlanarTrackError::Image)?;
        self.klt.push_frame(gray).map_err(PlanarTrackError::Klt)?;
        if self.size.is_none() {
            self.set
                .replenish(gray, mask)
                .map_err(PlanarTrackError::Features)?;
            self.ids = self.set.features().iter().map(|f| f.id).collect();
            self.ids.sort_unstable();
            self.size = Some((w, h));
        } else {
            self.set
                .track(&self.klt, None)
                .map_err(PlanarTrackError::Features)?;
        }
        // On the first frame this takes the reference patches.
        if let Some(drift) = &self.params.drift {
            self.set.check_drift(gray, drift);
        }
        let start = self.history.len();
        self.history.resize(start + self.ids.len(), [f32::NAN; 2]);
        for f in self.set.features() {
            if let Ok(k) = self.ids.binary_search(&f.id) {
                self.history[start + k] = f.pos;
            }
        }
        self.frames += 1;
        Ok(())
    }

    /// Where the features `ids` are in the latest frame (`None`: lost, or not a first-frame
    /// feature), e.g. to follow a model's links after the interaction it was made from.
    #[must_use]
    pub fn positions_now(&self, ids: &[u64]) -> Vec<Option<[f64; 2]>> {
        let n = self.ids.len();
        let Some(row) = self.frames.checked_sub(1).map(|t| t * n) else {
            return alloc::vec![None; ids.len()];
        };
        ids.iter()
            .map(|id| {
                let k = self.ids.binary_search(id).ok()?;
                let p = self.history.get(row + k)?;
                p[0].is_finite().then(|| [f64::from(p[0]), f64::from(p[1])])
            })
            .collect()
    }

    /// The tracks of the features tracked through every frame so far.
    #[must_use]
    pub fn tracks(&self) -> PlanarTracks {
        let (n, frames) = (self.ids.len(), self.frames);
        let mut out = PlanarTracks {
            frames,
            ..PlanarTracks::default()
        };
        for (k, &id) in self.ids.iter().enumerate() {
            let alive = (0..frames).all(|t| self.history[t * n + k][0].is_finite());
            if !alive {
                continue;
            }
            out.ids.push(id);
            out.positions.extend((0..frames).map(|t| {
                let p = self.history[t * n + k];
                [f64::from(p[0]), f64::from(p[1])]
            }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    #[test]
    fn a_frame_of_another_size_is_refused() {
        let mut t = PlanarTracker::new(PlanarTrackParams::default()).unwrap();
        let a = vec![[128u8; 3]; 40 * 30];
        t.push_frame(ImageView::new(40, 30, 40, &a).unwrap())
            .unwrap();
        let b = vec![[128u8; 3]; 30 * 40];
        assert_eq!(
            t.push_frame(ImageView::new(30, 40, 30, &b).unwrap()),
            Err(PlanarTrackError::SizeChanged {
                expected: (40, 30),
                got: (30, 40)
            })
        );
        // A flat frame has no corners: no tracks, no panic.
        assert!(t.tracks().ids.is_empty());
    }

    /// Blocks of pseudo-random gray, shifted by `(dx, dy)` px.
    fn blocks(w: usize, h: usize, dx: usize, dy: usize) -> Vec<Rgb8> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w + 64 - dx) / 6, (i / w + 64 - dy) / 6);
                let g = ((x * 73 + y * 151 + x * y * 17) % 200 + 30) as u8;
                [g; 3]
            })
            .collect()
    }

    #[test]
    fn positions_now_are_the_latest_frames_column_of_the_tracks() {
        let mut t = PlanarTracker::new(PlanarTrackParams::default()).unwrap();
        let (w, h) = (96, 72);
        for (dx, dy) in [(0, 0), (1, 0), (2, 1)] {
            let img = blocks(w, h, dx, dy);
            t.push_frame(ImageView::new(w, h, w, &img).unwrap())
                .unwrap();
        }
        let tracks = t.tracks();
        assert!(!tracks.ids.is_empty());
        let mut ids = tracks.ids.clone();
        ids.push(u64::MAX);
        let now = t.positions_now(&ids);
        for (i, p) in now.iter().take(tracks.ids.len()).enumerate() {
            let last = tracks.positions[i * tracks.frames + tracks.frames - 1];
            assert_eq!(*p, Some(last), "track {i}");
        }
        assert_eq!(now.last(), Some(&None));
        assert_eq!(
            PlanarTracker::new(PlanarTrackParams::default())
                .unwrap()
                .positions_now(&[1]),
            vec![None]
        );
    }
}
