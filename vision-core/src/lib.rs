#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod camera;
pub mod corners;
#[cfg(feature = "alloc")]
pub mod features;
pub mod image;
pub mod klt;
mod math;
pub mod pyramid;
pub mod source;
