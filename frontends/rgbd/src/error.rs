//! Errors of the TUM reader and writer. Every variant names the file it is about.

use std::path::PathBuf;

/// Why a TUM RGB-D folder cannot be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TumError {
    /// The folder does not exist or is not a folder.
    #[error("{}: no such folder", path.display())]
    MissingFolder {
        /// The folder.
        path: PathBuf,
    },
    /// A required list file (`rgb.txt`, `depth.txt`) is missing.
    #[error("{}: missing (a TUM RGB-D folder lists its frames in rgb.txt and depth.txt)", path.display())]
    MissingList {
        /// The missing file.
        path: PathBuf,
    },
    /// A line of a list file is not `timestamp filename` (or, in `associations.txt`,
    /// `t_rgb rgb_file t_depth depth_file`).
    #[error("{}:{line}: {reason}", path.display())]
    MalformedLine {
        /// The list file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A list file names a frame file that does not exist.
    #[error("{}: listed in {}:{line} but does not exist", path.display(), list.display())]
    MissingFrameFile {
        /// The missing frame file.
        path: PathBuf,
        /// The list that names it.
        list: PathBuf,
        /// 1-based line number in `list`.
        line: usize,
    },
    /// A PNG file is corrupt or truncated.
    #[error("{}: corrupt or truncated PNG: {reason}", path.display())]
    CorruptPng {
        /// The PNG file.
        path: PathBuf,
        /// The decoder's message.
        reason: String,
    },
    /// An RGB image is not 8-bit RGB, RGBA or gray.
    #[error("{}: RGB image must be 8-bit RGB, RGBA or gray, found {color} with {bit_depth} bits per sample", path.display())]
    UnsupportedRgbFormat {
        /// The PNG file.
        path: PathBuf,
        /// PNG colour type found.
        color: String,
        /// Bits per sample found.
        bit_depth: u8,
    },
    /// A depth image is not 16-bit single channel (TUM depth: value / 5000 m).
    #[error("{}: depth image must be 16-bit single channel (TUM: value / 5000 m), found {color} with {bit_depth} bits per sample", path.display())]
    UnsupportedDepthFormat {
        /// The PNG file.
        path: PathBuf,
        /// PNG colour type found.
        color: String,
        /// Bits per sample found.
        bit_depth: u8,
    },
    /// RGB and depth images of one frame differ in size.
    #[error("{}: depth image is {}x{}, its RGB image {} is {}x{}", depth.display(), depth_size.0, depth_size.1, rgb.display(), rgb_size.0, rgb_size.1)]
    SizeMismatch {
        /// The RGB file.
        rgb: PathBuf,
        /// Its `(width, height)`.
        rgb_size: (usize, usize),
        /// The depth file.
        depth: PathBuf,
        /// Its `(width, height)`.
        depth_size: (usize, usize),
    },
    /// Reader settings that cannot be used.
    #[error("{}: invalid reader settings: {reason}", path.display())]
    InvalidParams {
        /// The folder being opened.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The writer was given a frame it cannot store.
    #[error("{}: cannot write frame at t = {t_secs} s: {reason}", path.display())]
    InvalidFrame {
        /// The file that would have been written.
        path: PathBuf,
        /// The frame timestamp.
        t_secs: f64,
        /// What is wrong.
        reason: String,
    },
    /// A PNG could not be encoded.
    #[error("{}: cannot encode PNG: {reason}", path.display())]
    PngEncode {
        /// The PNG file being written.
        path: PathBuf,
        /// The encoder's message.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system error.
        source: std::io::Error,
    },
}

impl TumError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
