//! Frame sources: the device trait that recordings, simulators and live cameras implement.
//!
//! In the embedded-hal style the trait lives in the core and each frontend implements it: the TUM
//! reader of `ipercept-rgbd`, the simulator of `ipercept-sim`, and live drivers behind features.

use crate::camera::Pinhole;
#[cfg(feature = "alloc")]
use crate::image::{Image, Rgb8};

/// One registered RGB-D frame.
#[cfg(feature = "alloc")]
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdFrame {
    /// Timestamp in seconds (the RGB timestamp for recordings, as in TUM `rgb.txt`).
    pub t_secs: f64,
    /// Colour image.
    pub rgb: Image<Rgb8>,
    /// Depth along the optical axis in metres, `NaN` where there is no depth; same size as `rgb`.
    pub depth_m: Image<f32>,
}

/// A source of RGB-D frames: a recording, a simulator or a live camera.
///
/// `next_frame` returns `None` when the source is exhausted, `Some(Err(_))` for a frame that could not
/// be produced; a caller may stop there or call again, and each implementation documents whether
/// it can go on after an error.
///
/// Frames are owned images, so `next_frame` exists only with the `alloc` feature; without it the
/// trait still describes the camera. (A variant that fills caller-owned views, for boards without a
/// heap, can be added next to it when a driver needs it.)
pub trait FrameSource {
    /// Why a frame could not be produced.
    type Error: core::fmt::Debug + core::fmt::Display;

    /// The next frame, `None` at the end of the stream.
    #[cfg(feature = "alloc")]
    fn next_frame(&mut self) -> Option<Result<RgbdFrame, Self::Error>>;

    /// The camera intrinsics of every frame of this source.
    fn intrinsics(&self) -> Pinhole;
}
