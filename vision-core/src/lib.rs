#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod camera;
pub mod depth_features;
pub mod image;
#[cfg(feature = "alloc")]
pub mod online;
pub mod source;
