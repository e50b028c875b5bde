//! Example firmware for a Cortex-M4F (`thumbv7em-none-eabihf`, no heap, no `std`): every frame,
//! the fixed-point pixel model of paper 001 on an 80×60 gray image, the rigid-body filter of
//! paper 004 on the 24 tracked 3-D features of one moving part, and the joint filters with model
//! selection between the part and the static scene.
//!
//! Built, not run: it exists so that CI proves the filters link for the target within a stated
//! memory budget, and so that their code size and stack use can be measured
//! (`examples/firmware/README.md`). The sensor is simulated (a lid turning about a hinge, a
//! bright square crossing the image) so that nothing is optimised away.
//!
//! # Memory budget
//! - state (pixel model buffers, the motion image, the frame, the features, both filters):
//!   at most [`STATE_BUDGET_BYTES`], checked at compile time; it lives in `reset`'s frame, the
//!   main loop's, which never returns;
//! - the whole program, `reset`'s frame (the state) plus the deepest update (pixel model,
//!   rigid-body step, joint step): at most [`RAM_BUDGET_BYTES`], the part's RAM;
//! - one update: [`STACK_AIM_BYTES`], an aim not yet met (35 KiB measured, README.md);
//! - flash: at most 256 KiB.
//!
//! `measure.sh --check` enforces the RAM and flash budgets on the built ELF (CI runs it).

#![no_std]
#![no_main]
// The only unsafe-flagged code is the two linker-facing attributes of the entry point
// (`no_mangle` on `reset`, `link_section` on the vector table): the board must find them.
#![deny(unsafe_code)]

use core::hint::black_box;
use core::mem::size_of;
use core::panic::PanicInfo;

use kinematics_core::joints::{JointPair, JointParams, RelativeMotion, SelectionParams};
use kinematics_core::rigid_body::{
    BodyState, FeatureObservation, RigidBodyFilter, RigidBodyParams,
};
use kinematics_core::se3::{Se3, Twist};
use nalgebra::{Matrix3, Matrix6, Vector3};
use vision_core::image::{ImageView, ImageViewMut};
use vision_core::pixel_model::{Channels, Phase, PixelModel, PixelModelParams};

/// Image width (px).
pub const WIDTH: usize = 80;
/// Image height (px).
pub const HEIGHT: usize = 60;
/// Pixels (gray: one sample each).
pub const SAMPLES: usize = WIDTH * HEIGHT;
/// Tracked features of the moving part.
pub const FEATURES: usize = 24;
/// Frame period (s).
pub const DT_SECS: f64 = 1.0 / 30.0;
/// Most bytes of state: 48 KiB.
pub const STATE_BUDGET_BYTES: usize = 48 * 1024;
/// Most bytes of RAM the program may use, state and stack: 128 KiB (checked by `measure.sh`).
pub const RAM_BUDGET_BYTES: usize = 128 * 1024;
/// The stack one update should use beyond the state: 16 KiB (not yet met).
pub const STACK_AIM_BYTES: usize = 16 * 1024;
/// Variance of a feature's position (m², 1 mm standard deviation).
const FEATURE_VAR_M2: f64 = 1e-6;
/// Initial velocity standard deviations of the part `[rad/s, m/s]`.
const BIRTH_VELOCITY_STD: [f64; 2] = [0.5, 0.2];
/// Covariance of the static scene's pose (the camera is fixed).
const SCENE_POSE_VAR: f64 = 1e-10;
/// The simulated lid's turning rate (rad per frame).
const LID_RATE_RAD: f64 = 0.01;

/// The filters and features the firmware keeps between frames; the image buffers are the main
/// loop's locals (built in place: a struct holding them would be moved, and copied, on its way
/// there).
struct Firmware<'buf> {
    pixels: PixelModel<&'buf mut [u8], &'buf mut [u32]>,
    features: [FeatureObservation; FEATURES],
    inliers: [bool; FEATURES],
    body: RigidBodyFilter,
    joint: JointPair,
}

/// The image buffers: the pixel model's mean (`u8`) and model (`u32`), the frame and the motion
/// image, one sample a pixel each.
const BUFFER_BYTES: usize = SAMPLES * (1 + 4 + 1 + 1);

const _: () = assert!(size_of::<Firmware<'static>>() + BUFFER_BYTES <= STATE_BUDGET_BYTES);

/// What went wrong in an update (the firmware counts it and goes on).
#[derive(Debug, Clone, Copy)]
enum Fault {
    Pixels,
    Body,
    Joint,
}

/// What an update produced.
#[derive(Debug, Clone, Copy)]
struct Report {
    moving_pixels: u32,
    inliers: usize,
    probabilities: [f64; 4],
}

/// The lid's features at rest: a 6×4 grid on a plate 1 m in front of the camera, hinged along x
/// at y = 0.1 m.
fn lid_at_rest(i: usize) -> Vector3<f64> {
    let (col, row) = ((i % 6) as f64, (i / 6) as f64);
    Vector3::new(-0.15 + 0.06 * col, 0.1 - 0.05 * row, 1.0)
}

/// The simulated sensor: frame `k`'s image and features.
#[inline(never)]
fn sense(k: u32, frame: &mut [u8; SAMPLES], features: &mut [FeatureObservation; FEATURES]) {
    let k = black_box(k);
    let square = (k as usize * 2) % WIDTH;
    for (i, p) in frame.iter_mut().enumerate() {
        let (x, y) = (i % WIDTH, i / WIDTH);
        let inside = x.abs_diff(square) < 6 && y.abs_diff(HEIGHT / 2) < 6;
        *p = if inside {
            230
        } else {
            ((x * 7 + y * 13) % 64) as u8 + 40
        };
    }
    let hinge = Vector3::new(0.0, 0.1, 1.0);
    let w = Vector3::x() * (LID_RATE_RAD * f64::from(k));
    let lid = Se3::exp(&Twist::new(w, hinge.cross(&w)));
    let cov = Matrix3::identity() * FEATURE_VAR_M2;
    for (i, f) in features.iter_mut().enumerate() {
        let birth = lid_at_rest(i);
        *f = FeatureObservation {
            birth,
            birth_cov: cov,
            current: lid * birth,
            cov,
        };
    }
}

impl<'buf> Firmware<'buf> {
    /// Not inlined: the filters' construction temporaries stay out of `reset`'s frame, which
    /// holds the state for good.
    #[inline(never)]
    fn new(mean: &'buf mut [u8], model: &'buf mut [u32]) -> Option<Self> {
        let pixels = PixelModel::new(
            WIDTH,
            HEIGHT,
            Channels::Gray,
            PixelModelParams::default(),
            mean,
            model,
        )
        .ok()?;
        let pivot = (0..FEATURES).map(lid_at_rest).sum::<Vector3<f64>>() / FEATURES as f64;
        let body = RigidBodyFilter::new(
            RigidBodyParams::default(),
            BodyState::at_rest(&pivot, BIRTH_VELOCITY_STD),
            pivot,
        )
        .ok()?;
        let cov = Matrix3::identity() * FEATURE_VAR_M2;
        let rest = FeatureObservation {
            birth: Vector3::zeros(),
            birth_cov: cov,
            current: Vector3::zeros(),
            cov,
        };
        Some(Self {
            pixels,
            features: [rest; FEATURES],
            inliers: [false; FEATURES],
            body,
            joint: JointPair::new(JointParams::default(), SelectionParams::default(), pivot),
        })
    }

    /// One frame: the pixel model, the part's rigid-body filter, the scene–part joint filters.
    #[inline(never)]
    fn update(
        &mut self,
        frame: &[u8; SAMPLES],
        motion: &mut [u8; SAMPLES],
        dt_secs: f64,
    ) -> Result<Report, Fault> {
        let frame = ImageView::new(WIDTH, HEIGHT, WIDTH, &frame[..]).map_err(|_| Fault::Pixels)?;
        let out =
            ImageViewMut::new(WIDTH, HEIGHT, WIDTH, &mut motion[..]).map_err(|_| Fault::Pixels)?;
        let moving_pixels = match self.pixels.update(frame, out).map_err(|_| Fault::Pixels)? {
            Phase::Detecting { moving_pixels } => moving_pixels,
            _ => 0,
        };
        let step = self
            .body
            .step(dt_secs, None, &self.features, &mut self.inliers)
            .map_err(|_| Fault::Body)?;
        let s = self.body.state();
        let m = RelativeMotion::between(
            &Se3::IDENTITY,
            &(Matrix6::identity() * SCENE_POSE_VAR),
            &s.pose,
            &s.pose_cov(),
        );
        let probabilities = self.joint.step(dt_secs, &m).map_err(|_| Fault::Joint)?;
        Ok(Report {
            moving_pixels,
            inliers: step.inliers,
            probabilities,
        })
    }
}

/// The reset handler: builds the state and runs the main loop forever.
#[allow(unsafe_code)] // `no_mangle`: the linker script's ENTRY and the vector table name it.
#[no_mangle]
pub extern "C" fn reset() -> ! {
    let mut mean = [0u8; SAMPLES];
    let mut model = [0u32; SAMPLES];
    let mut frame = [0u8; SAMPLES];
    let mut motion = [0u8; SAMPLES];
    let Some(mut fw) = Firmware::new(&mut mean, &mut model) else {
        halt()
    };
    let mut faults = 0u32;
    let mut k = 0u32;
    loop {
        sense(k, &mut frame, &mut fw.features);
        match fw.update(&frame, &mut motion, DT_SECS) {
            Ok(r) => {
                black_box((r.moving_pixels, r.inliers, r.probabilities));
            }
            Err(fault) => {
                faults = faults.wrapping_add(1);
                black_box((fault, faults));
            }
        }
        k = k.wrapping_add(1);
    }
}

/// The reset vector, after the initial stack pointer that `link.x` writes first.
#[allow(unsafe_code)] // `link_section`: the vector table must sit where the core reads it.
#[link_section = ".vector_table.reset"]
#[used]
static RESET_VECTOR: extern "C" fn() -> ! = reset;

fn halt() -> ! {
    loop {
        core::hint::spin_loop();
    }
}

#[panic_handler]
fn panic(_: &PanicInfo<'_>) -> ! {
    halt()
}
