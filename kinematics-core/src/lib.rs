#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod ekf;
#[cfg(feature = "alloc")]
pub mod graph;
pub mod interact;
pub mod joints;
#[cfg(feature = "alloc")]
pub mod kinematic_model;
pub mod math;
#[cfg(feature = "alloc")]
pub mod multi_body;
#[cfg(feature = "alloc")]
pub mod planar;
pub mod rigid_body;
pub mod rigid_fit;
pub mod se3;
