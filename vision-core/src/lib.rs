#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod camera;
#[cfg(feature = "alloc")]
pub mod classify;
pub mod corners;
#[cfg(feature = "delaunay")]
pub mod delaunay;
pub mod depth_features;
#[cfg(feature = "alloc")]
pub mod features;
#[cfg(feature = "alloc")]
pub mod felzenszwalb;
#[cfg(feature = "alloc")]
pub mod fixation;
#[cfg(feature = "alloc")]
pub mod fundamental;
pub mod image;
pub mod klt;
mod math;
#[cfg(feature = "alloc")]
pub mod maxflow;
#[cfg(feature = "alloc")]
pub mod online;
#[cfg(feature = "alloc")]
pub mod pipeline;
pub mod pixel_model;
#[cfg(feature = "alloc")]
pub mod planar_tracks;
#[cfg(feature = "alloc")]
pub mod predictors;
pub mod pyramid;
#[cfg(feature = "delaunay")]
pub mod segment;
#[cfg(feature = "alloc")]
pub mod shape;
pub mod source;
#[cfg(feature = "alloc")]
pub mod templates;
