#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod arm;
pub mod groundtruth;
pub mod harness;
pub mod oracle;
pub mod points;
pub mod render;
pub mod scene;
pub mod texture;
