#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod geometry;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use kinematics_core::kinematic_model::JointSummary;
use kinematics_core::se3::Se3;
use nalgebra::{UnitQuaternion, Vector3};
use rerun::{RecordingStream, RecordingStreamBuilder};
use vision_core::camera::Pinhole;
use vision_core::image::{ImageView, Rgb8};
use vision_core::online::{OnlineEstimator, PointObservation};

pub use geometry::{axis_cone, point_ellipsoid, Ellipsoid, CONE_RIM_POINTS, K95_2D};

/// The timeline of every logged value: the frame timestamp in seconds (a duration).
pub const TIMELINE: &str = "time";
/// A second timeline: the 0-based index of the processed frame.
pub const FRAME_TIMELINE: &str = "frame";
/// The default address of a Rerun viewer's gRPC proxy (`rerun` listens there).
pub const DEFAULT_VIEWER_URL: &str = "rerun+http://127.0.0.1:9876/proxy";
/// The class id of a feature that no body explains (grey).
pub const UNASSIGNED_CLASS: u16 = u16::MAX;
/// Length of a joint's axis arrow (m).
pub const AXIS_ARROW_M: f64 = 0.3;
/// Length of the axes drawn at a body's frame (m).
pub const BODY_AXES_M: f32 = 0.1;
/// Radius of a 3-D feature point (m).
pub const FEATURE_RADIUS_M: f32 = 0.004;
/// How long [`Logger::finish`] waits for the sinks to take the last data (s).
pub const FLUSH_TIMEOUT_SECS: u64 = 30;
/// Depth units of the logged depth images: millimetres (`u16`), 65.535 m at most.
pub const DEPTH_UNITS_PER_M: f32 = 1000.0;

/// Where a recording goes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sinks {
    /// An `.rrd` file.
    pub file: Option<PathBuf>,
    /// A running viewer, by its gRPC proxy URL (e.g. [`DEFAULT_VIEWER_URL`]).
    pub connect: Option<String>,
    /// Spawn a viewer (the `rerun` executable on `PATH`, e.g. from `pip install rerun-sdk`) and
    /// stream to it.
    pub spawn: bool,
}

/// What is logged how often: images are the bulk of a recording, features, poses and joints are
/// small and logged every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogParams {
    /// RGB, depth and mask images every this many frames (1 = every frame). Default 5 (6 Hz at
    /// 30 Hz): a 300-frame 640×480 run stays a few megabytes.
    pub image_every: usize,
    /// Images are subsampled by this factor in each direction (1 = full size; nearest pixel, so
    /// depth and labels are never blended). Default 2.
    pub image_downscale: usize,
}

impl Default for LogParams {
    fn default() -> Self {
        Self {
            image_every: 5,
            image_downscale: 2,
        }
    }
}

/// What can go wrong while logging.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RerunError {
    /// The `.rrd` file could not be created.
    #[error("cannot create {}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The viewer URL is not a Rerun gRPC proxy URL or the sink could not be set up.
    #[error("--connect {url}: {source} (expected e.g. {DEFAULT_VIEWER_URL})")]
    Connect {
        /// The URL.
        url: String,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// No viewer could be spawned.
    #[error("--spawn: cannot start the Rerun viewer: {0} (install it with `pip install rerun-sdk==0.36.3`, or use --connect to a running viewer)")]
    Spawn(String),
    /// The parameters are unusable.
    #[error("rerun logging: {0}")]
    Params(&'static str),
    /// An image whose data does not match its size.
    #[error("rerun logging: {what} image is {width}x{height} but has {len} pixels")]
    ImageSize {
        /// Which image.
        what: &'static str,
        /// Width (px).
        width: usize,
        /// Height (px).
        height: usize,
        /// Pixels in the data.
        len: usize,
    },
    /// An image could not be encoded.
    #[error("rerun logging: cannot encode the {what} image: {source}")]
    Encode {
        /// Which image.
        what: &'static str,
        /// Why.
        #[source]
        source: png::EncodingError,
    },
    /// The SDK refused a log call or could not flush.
    #[error("rerun logging: {0}")]
    Sdk(String),
}

fn sdk<E: std::fmt::Display>(e: E) -> RerunError {
    RerunError::Sdk(e.to_string())
}

/// One feature of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// Stable feature id, if the tracker has one.
    pub id: Option<u64>,
    /// Position (camera frame, m).
    pub position: [f64; 3],
    /// Pixel `[u, v]` in the full-size image, if the feature was seen in an image.
    pub pixel: Option<[f64; 2]>,
    /// The body that explains it, if any.
    pub body: Option<usize>,
}

/// The images of a frame (all the same size, the camera's).
#[derive(Debug, Clone, Copy)]
pub struct FrameImages<'a> {
    /// Colour.
    pub rgb: Option<ImageView<'a, Rgb8>>,
    /// Depth along the optical axis (m, NaN or 0 = none).
    pub depth_m: Option<ImageView<'a, f32>>,
    /// A body-id label image (e.g. the simulator's true mask: 0 = static scenery, 255 = no
    /// geometry), drawn as a segmentation image over the colour image.
    pub labels: Option<ImageView<'a, u8>>,
}

/// A recording of one run: call [`Logger::set_time`] once per frame, then the `log_*` functions,
/// and [`Logger::finish`] at the end.
///
/// Entities (camera frame: x right, y down, z forward, metres):
/// - `world/camera` — the pinhole (static), with `rgb` (PNG), `depth` (16-bit PNG, mm), `labels`
///   (segmentation) and `features` (2-D points coloured by body) below it;
/// - `world/features` — 3-D feature points, class id = body id ([`UNASSIGNED_CLASS`] = none);
/// - `world/bodies/B` — body B's displacement since its birth (`current = pose · birth`) as a
///   transform with axes;
/// - `world/joints/P-C/axis` (arrow), `axis_cone` (95 % cone of the axis direction),
///   `point` (95 % ellipsoid of the revolute axis point);
/// - `joints/P-C/value` (q, q ± 2σ of the most likely type) and `joints/P-C/probabilities`
///   (rigid, prismatic, revolute, disconnected) as time series.
pub struct Logger {
    rec: RecordingStream,
    params: LogParams,
    frame: Option<usize>,
    camera: Option<Pinhole>,
    bodies: BTreeSet<usize>,
    joints: BTreeSet<(usize, usize)>,
    /// Per body: the centroid of its features in the last `log_features` (prismatic arrows start
    /// there).
    centroids: Vec<(usize, [f64; 3])>,
    scratch: Vec<u8>,
    labels_annotated: bool,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger")
            .field("params", &self.params)
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

/// Colours of bodies 0, 1, 2, ... (body 0, the environment, is grey-blue); they repeat.
const BODY_COLOURS: [[u8; 3]; 10] = [
    [120, 140, 170],
    [230, 80, 60],
    [60, 180, 75],
    [255, 200, 40],
    [70, 130, 240],
    [200, 90, 220],
    [40, 210, 210],
    [245, 130, 50],
    [170, 110, 60],
    [250, 150, 190],
];
/// Colour of unassigned features.
const UNASSIGNED_COLOUR: [u8; 3] = [160, 160, 160];
/// Body ids listed in the annotation context (labels and colours); more bodies keep their colour
/// through [`body_colour`] but get no label.
const ANNOTATED_BODIES: u16 = 64;
/// Joint colours by type, in the order of [`kinematics_core::joints::JointKind::ALL`] (rigid,
/// prismatic, revolute, disconnected).
const JOINT_COLOURS: [[u8; 3]; 4] = [
    [150, 150, 150],
    [60, 160, 255],
    [255, 120, 40],
    [200, 60, 200],
];
/// Names of the probability series, in the order of `JointKind::ALL`.
const KIND_NAMES: [&str; 4] = ["rigid", "prismatic", "revolute", "disconnected"];

/// The colour of body `id` in every view.
#[must_use]
pub fn body_colour(id: usize) -> [u8; 3] {
    BODY_COLOURS[id % BODY_COLOURS.len()]
}

fn colour([r, g, b]: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(r, g, b)
}

fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn joint_path(parent: usize, child: usize) -> String {
    format!("{parent}-{child}")
}

impl Logger {
    /// Opens a recording to `sinks` (at least one), named `name` in the viewer.
    ///
    /// # Errors
    /// No sink, a file that cannot be created (its directory is created if missing), a URL that
    /// is not a viewer's, or no viewer to spawn.
    pub fn open(name: &str, sinks: &Sinks, params: LogParams) -> Result<Self, RerunError> {
        if params.image_every == 0 || params.image_downscale == 0 {
            return Err(RerunError::Params(
                "image_every and image_downscale must be at least 1",
            ));
        }
        let builder = RecordingStreamBuilder::new("ipercept").recording_name(name);
        let mut file_sink = None;
        if let Some(path) = &sinks.file {
            let file_err = |e: Box<dyn std::error::Error + Send + Sync>| RerunError::File {
                path: path.clone(),
                source: e,
            };
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| file_err(Box::new(e)))?;
            }
            file_sink =
                Some(rerun::sink::FileSink::new(path.clone()).map_err(|e| file_err(Box::new(e)))?);
        }
        let url = if sinks.spawn {
            let opts = rerun::SpawnOptions::default();
            // The SDK's message runs over several lines (install tips, PATH): keep the first.
            let spawned = rerun::spawn(&opts).map_err(|e| {
                RerunError::Spawn(e.to_string().lines().next().unwrap_or_default().to_owned())
            })?;
            Some(format!("rerun+http://127.0.0.1:{}/proxy", spawned.port))
        } else {
            sinks.connect.clone()
        };
        let grpc = url
            .map(|url| {
                let connect_err =
                    |e: Box<dyn std::error::Error + Send + Sync>| RerunError::Connect {
                        url: url.clone(),
                        source: e,
                    };
                match url.parse::<rerun::external::re_uri::RedapUri>() {
                    Ok(rerun::external::re_uri::RedapUri::Proxy(uri)) => {
                        Ok(rerun::sink::GrpcSink::new(uri))
                    }
                    Ok(_) => Err(connect_err("not a viewer's proxy URL (…/proxy)".into())),
                    Err(e) => Err(connect_err(Box::new(e))),
                }
            })
            .transpose()?;
        let mut all: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
        if let Some(f) = file_sink {
            all.push(Box::new(f));
        }
        if let Some(g) = grpc {
            all.push(Box::new(g));
        }
        if all.is_empty() {
            return Err(RerunError::Params(
                "no sink: give an .rrd file, a viewer to connect to or --spawn",
            ));
        }
        let rec = builder.set_sinks(all).map_err(sdk)?;
        let logger = Self {
            rec,
            params,
            frame: None,
            camera: None,
            bodies: BTreeSet::new(),
            joints: BTreeSet::new(),
            centroids: Vec::new(),
            scratch: Vec::new(),
            labels_annotated: false,
        };
        logger.log_static()?;
        Ok(logger)
    }

    /// The camera frame's conventions, body labels and colours, and the series names.
    fn log_static(&self) -> Result<(), RerunError> {
        self.rec
            .log_static("world", &rerun::ViewCoordinates::RDF())
            .map_err(sdk)?;
        let mut classes: Vec<(u16, String, [u8; 3])> = (0..ANNOTATED_BODIES)
            .map(|id| {
                let name = if id == 0 {
                    "body 0 (environment)".to_owned()
                } else {
                    format!("body {id}")
                };
                (id, name, body_colour(usize::from(id)))
            })
            .collect();
        classes.push((UNASSIGNED_CLASS, "unassigned".to_owned(), UNASSIGNED_COLOUR));
        let context = rerun::AnnotationContext::new(classes.iter().map(|(id, name, [r, g, b])| {
            (*id, name.as_str(), rerun::Rgba32::from_rgb(*r, *g, *b))
        }));
        self.rec.log_static("world", &context).map_err(sdk)?;
        Ok(())
    }

    /// The recording's parameters.
    #[must_use]
    pub fn params(&self) -> LogParams {
        self.params
    }

    /// Starts frame `frame` (0-based) at `t_secs`: everything logged until the next call is
    /// stamped with it on both timelines.
    pub fn set_time(&mut self, frame: usize, t_secs: f64) {
        self.frame = Some(frame);
        self.rec.set_duration_secs(TIMELINE, t_secs);
        self.rec.set_time_sequence(FRAME_TIMELINE, frame as i64);
    }

    /// `true` when this frame's images are logged (every [`LogParams::image_every`] frames).
    #[must_use]
    pub fn logs_images(&self) -> bool {
        self.frame.is_some_and(|k| k % self.params.image_every == 0)
    }

    /// The camera (static): its intrinsics at the logged image size and its `width`×`height`
    /// (px, full size).
    ///
    /// # Errors
    /// The SDK refused the call.
    pub fn log_camera(
        &mut self,
        camera: Pinhole,
        width: usize,
        height: usize,
    ) -> Result<(), RerunError> {
        let s = self.params.image_downscale as f32;
        let (w, h) = (
            width.div_ceil(self.params.image_downscale),
            height.div_ceil(self.params.image_downscale),
        );
        let k = camera.intrinsics();
        let pinhole = rerun::Pinhole::from_focal_length_and_resolution(
            [k[0] as f32 / s, k[1] as f32 / s],
            [w as f32, h as f32],
        )
        .with_principal_point([
            logged_pixel(k[2], self.params.image_downscale),
            logged_pixel(k[3], self.params.image_downscale),
        ])
        .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
        .with_image_plane_distance(0.3);
        self.rec.log_static("world/camera", &pinhole).map_err(sdk)?;
        self.camera = Some(camera);
        Ok(())
    }

    /// The frame's images, when [`Logger::logs_images`] (otherwise nothing), subsampled by
    /// [`LogParams::image_downscale`]: colour and depth as PNG, labels raw.
    ///
    /// # Errors
    /// An image that cannot be encoded, or the SDK refused the call.
    pub fn log_images(&mut self, images: &FrameImages<'_>) -> Result<(), RerunError> {
        if !self.logs_images() {
            return Ok(());
        }
        let s = self.params.image_downscale;
        if let Some(rgb) = images.rgb {
            let (w, h, data) = subsample(rgb, s);
            let bytes: Vec<u8> = data.iter().flatten().copied().collect();
            self.scratch.clear();
            encode_png(
                &mut self.scratch,
                w,
                h,
                png::ColorType::Rgb,
                png::BitDepth::Eight,
                &bytes,
            )
            .map_err(|source| RerunError::Encode {
                what: "colour",
                source,
            })?;
            let img = rerun::EncodedImage::new(self.scratch.as_slice())
                .with_media_type(rerun::MediaType::png());
            self.rec.log("world/camera/rgb", &img).map_err(sdk)?;
        }
        if let Some(depth) = images.depth_m {
            let (w, h, data) = subsample(depth, s);
            let mut bytes = Vec::with_capacity(data.len() * 2);
            for d in data {
                let units = if d.is_finite() && d > 0.0 {
                    (d * DEPTH_UNITS_PER_M).round().min(f32::from(u16::MAX)) as u16
                } else {
                    0
                };
                // PNG stores 16-bit samples big-endian.
                bytes.extend_from_slice(&units.to_be_bytes());
            }
            self.scratch.clear();
            encode_png(
                &mut self.scratch,
                w,
                h,
                png::ColorType::Grayscale,
                png::BitDepth::Sixteen,
                &bytes,
            )
            .map_err(|source| RerunError::Encode {
                what: "depth",
                source,
            })?;
            let img = rerun::EncodedDepthImage::new(self.scratch.as_slice())
                .with_media_type(rerun::MediaType::png())
                .with_meter(DEPTH_UNITS_PER_M);
            self.rec.log("world/camera/depth", &img).map_err(sdk)?;
        }
        if let Some(labels) = images.labels {
            if !self.labels_annotated {
                self.log_label_classes()?;
                self.labels_annotated = true;
            }
            let (w, h, data) = subsample(labels, s);
            let img = rerun::SegmentationImage::new(
                data,
                rerun::components::ImageFormat::segmentation(
                    [w as u32, h as u32],
                    rerun::ChannelDatatype::U8,
                ),
            )
            .with_opacity(0.4);
            self.rec.log("world/camera/labels", &img).map_err(sdk)?;
        }
        Ok(())
    }

    /// The label image's own classes, so that they do not look like the estimated bodies:
    /// "label N" in the body colours, and 255 ("no geometry" in the simulator) transparent.
    fn log_label_classes(&self) -> Result<(), RerunError> {
        let names: Vec<String> = (0..u8::MAX).map(|l| format!("label {l}")).collect();
        let classes = names
            .iter()
            .enumerate()
            .map(|(l, name)| {
                let [r, g, b] = body_colour(l);
                (l as u16, name.as_str(), rerun::Rgba32::from_rgb(r, g, b))
            })
            .chain([(
                u16::from(u8::MAX),
                "none",
                rerun::Rgba32::from_unmultiplied_rgba(0, 0, 0, 0),
            )]);
        self.rec
            .log_static(
                "world/camera/labels",
                &rerun::AnnotationContext::new(classes),
            )
            .map_err(sdk)
    }

    /// The frame's features: 3-D points coloured by body, and their pixels over the image.
    ///
    /// # Errors
    /// The SDK refused the call.
    pub fn log_features(&mut self, features: &[Feature]) -> Result<(), RerunError> {
        let class = |f: &Feature| {
            f.body
                .and_then(|b| u16::try_from(b).ok())
                .filter(|&b| b != UNASSIGNED_CLASS)
                .unwrap_or(UNASSIGNED_CLASS)
        };
        let colour_of = |f: &Feature| colour(f.body.map_or(UNASSIGNED_COLOUR, body_colour));
        let points = rerun::Points3D::new(features.iter().map(|f| f32x3(f.position)))
            .with_class_ids(features.iter().map(class))
            .with_colors(features.iter().map(colour_of))
            .with_radii([FEATURE_RADIUS_M]);
        let points = match features.iter().map(|f| f.id).collect::<Option<Vec<u64>>>() {
            Some(ids) => points
                .with_labels(ids.iter().map(|id| format!("feature {id}")))
                .with_show_labels(false),
            None => points,
        };
        self.rec.log("world/features", &points).map_err(sdk)?;
        if self.camera.is_some() {
            let s = self.params.image_downscale;
            let seen: Vec<&Feature> = features.iter().filter(|f| f.pixel.is_some()).collect();
            let pixels = rerun::Points2D::new(seen.iter().filter_map(|f| {
                f.pixel
                    .map(|[u, v]| [logged_pixel(u, s), logged_pixel(v, s)])
            }))
            .with_class_ids(seen.iter().map(|f| class(f)))
            .with_colors(seen.iter().map(|f| colour_of(f)))
            .with_radii([rerun::Radius::new_ui_points(3.0)]);
            self.rec
                .log("world/camera/features", &pixels)
                .map_err(sdk)?;
        }
        // Per body: the sum of its features' positions and their count, then the mean.
        let mut sums: Vec<(usize, [f64; 3], usize)> = Vec::new();
        for f in features {
            let Some(b) = f.body else { continue };
            let i = match sums.iter().position(|c| c.0 == b) {
                Some(i) => i,
                None => {
                    sums.push((b, [0.0; 3], 0));
                    sums.len() - 1
                }
            };
            let (_, sum, n) = &mut sums[i];
            for (si, pi) in sum.iter_mut().zip(f.position) {
                *si += pi;
            }
            *n += 1;
        }
        self.centroids.clear();
        self.centroids.extend(
            sums.into_iter()
                .map(|(b, sum, n)| (b, sum.map(|x| x / n as f64))),
        );
        Ok(())
    }

    /// The bodies' displacements since their births (`current = pose · birth`), as transforms of
    /// `world/bodies/ID`; bodies logged before and missing now are cleared.
    ///
    /// # Errors
    /// The SDK refused the call.
    pub fn log_bodies<'a>(
        &mut self,
        bodies: impl IntoIterator<Item = (usize, &'a Se3)>,
    ) -> Result<(), RerunError> {
        let mut now = BTreeSet::new();
        for (id, pose) in bodies {
            let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
            let transform = rerun::Transform3D::from_translation_rotation(
                f32x3(arr(&pose.translation)),
                rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
            );
            let path = format!("world/bodies/{id}");
            self.rec.log(path.as_str(), &transform).map_err(sdk)?;
            if !self.bodies.contains(&id) {
                self.rec
                    .log_static(
                        path.as_str(),
                        &rerun::TransformAxes3D::new(BODY_AXES_M).with_show_frame(true),
                    )
                    .map_err(sdk)?;
            }
            now.insert(id);
        }
        for gone in self.bodies.difference(&now) {
            self.rec
                .log(format!("world/bodies/{gone}"), &rerun::Clear::recursive())
                .map_err(sdk)?;
        }
        self.bodies = now;
        Ok(())
    }

    /// The joints of every body pair: the axis as an arrow with its 95 % cone and, for revolute
    /// joints, the 95 % ellipsoid of its point; the value and the type probabilities as time
    /// series. A prismatic axis is drawn from the child's feature centroid of the last
    /// [`Logger::log_features`]; pairs without an axis (rigid, disconnected) have it cleared.
    ///
    /// # Errors
    /// The SDK refused the call.
    pub fn log_joints(
        &mut self,
        joints: impl IntoIterator<Item = JointSummary>,
    ) -> Result<(), RerunError> {
        let mut now = BTreeSet::new();
        for j in joints {
            let key = (j.parent, j.child);
            let name = joint_path(j.parent, j.child);
            if !self.joints.contains(&key) {
                self.log_joint_series_names(&name)?;
            }
            now.insert(key);
            self.log_joint(&name, &j)?;
        }
        for (p, c) in self.joints.difference(&now) {
            self.rec
                .log(
                    format!("world/joints/{}", joint_path(*p, *c)),
                    &rerun::Clear::recursive(),
                )
                .map_err(sdk)?;
        }
        self.joints = now;
        Ok(())
    }

    fn log_joint_series_names(&self, name: &str) -> Result<(), RerunError> {
        self.rec
            .log_static(
                format!("joints/{name}/probabilities"),
                &rerun::SeriesLines::new()
                    .with_names(KIND_NAMES)
                    .with_colors(JOINT_COLOURS.map(colour)),
            )
            .map_err(sdk)?;
        self.rec
            .log_static(
                format!("joints/{name}/value"),
                &rerun::SeriesLines::new()
                    .with_names(["q", "q - 2σ", "q + 2σ"])
                    .with_colors([[240, 240, 240], [120, 120, 120], [120, 120, 120]].map(colour)),
            )
            .map_err(sdk)?;
        Ok(())
    }

    fn log_joint(&self, name: &str, j: &JointSummary) -> Result<(), RerunError> {
        let e = &j.estimate;
        let kind_colour = colour(JOINT_COLOURS[j.kind.index()]);
        let label = format!("{} {}-{}", j.kind, j.parent, j.child);
        let base = format!("world/joints/{name}");
        let origin = match (e.point, e.axis) {
            (Some(p), _) => Some(arr(&p)),
            (None, Some(_)) => self.centroids.iter().find(|c| c.0 == j.child).map(|c| c.1),
            (None, None) => None,
        };
        match (e.axis, origin) {
            (Some(axis), Some(origin)) if e.is_finite() => {
                let vector = arr(&(axis * AXIS_ARROW_M));
                self.rec
                    .log(
                        format!("{base}/axis"),
                        &rerun::Arrows3D::from_vectors([f32x3(vector)])
                            .with_origins([f32x3(origin)])
                            .with_colors([kind_colour])
                            .with_labels([label.as_str()]),
                    )
                    .map_err(sdk)?;
                match e.axis_cov.and_then(|(cov, basis)| {
                    axis_cone(origin, arr(&axis), AXIS_ARROW_M, &cov, &basis)
                }) {
                    Some(strips) => self
                        .rec
                        .log(
                            format!("{base}/axis_cone"),
                            &rerun::LineStrips3D::new(
                                strips
                                    .iter()
                                    .map(|s| s.iter().map(|p| f32x3(*p)).collect::<Vec<_>>()),
                            )
                            .with_colors([kind_colour])
                            .with_radii([rerun::Radius::new_ui_points(1.0)]),
                        )
                        .map_err(sdk)?,
                    None => self
                        .rec
                        .log(format!("{base}/axis_cone"), &rerun::Clear::flat())
                        .map_err(sdk)?,
                }
                match (e.point, e.point_cov.and_then(|c| point_ellipsoid(&c))) {
                    (Some(p), Some(ell)) => {
                        let q = ell.rotation;
                        self.rec
                            .log(
                                format!("{base}/point"),
                                &rerun::Ellipsoids3D::from_centers_and_half_sizes(
                                    [f32x3(arr(&p))],
                                    [f32x3(ell.half_sizes)],
                                )
                                .with_quaternions([rerun::Quaternion::from_xyzw([
                                    q.i as f32, q.j as f32, q.k as f32, q.w as f32,
                                ])])
                                .with_colors([kind_colour]),
                            )
                            .map_err(sdk)?;
                    }
                    _ => self
                        .rec
                        .log(format!("{base}/point"), &rerun::Clear::flat())
                        .map_err(sdk)?,
                }
            }
            _ => self
                .rec
                .log(base.as_str(), &rerun::Clear::recursive())
                .map_err(sdk)?,
        }
        let series = format!("joints/{name}");
        if e.value.is_finite() && e.value_std.is_finite() {
            let (q, s) = (e.value, 2.0 * e.value_std);
            self.rec
                .log(
                    format!("{series}/value"),
                    &rerun::Scalars::new([q, q - s, q + s]),
                )
                .map_err(sdk)?;
        }
        self.rec
            .log(
                format!("{series}/probabilities"),
                &rerun::Scalars::new(j.probabilities),
            )
            .map_err(sdk)?;
        Ok(())
    }

    /// One frame of the online estimator: its observations as features (coloured by the body
    /// each is assigned to), its bodies and its joints. Call [`Logger::set_time`] first.
    ///
    /// # Errors
    /// The SDK refused a call.
    pub fn log_online(
        &mut self,
        est: &OnlineEstimator,
        observations: &[PointObservation],
    ) -> Result<(), RerunError> {
        let features: Vec<Feature> = observations
            .iter()
            .map(|o| Feature {
                id: Some(o.id),
                position: arr(&o.position),
                pixel: Some(o.pixel),
                body: est.feature_body(o.id),
            })
            .collect();
        self.log_features(&features)?;
        let poses: Vec<(usize, Se3)> = est.bodies().map(|b| (b.id, b.pose)).collect();
        self.log_bodies(poses.iter().map(|(id, p)| (*id, p)))?;
        self.log_joints(est.model().joints())
    }

    /// Flushes every sink and closes the recording.
    ///
    /// # Errors
    /// The data could not be written out.
    pub fn finish(self) -> Result<(), RerunError> {
        self.rec
            .flush_with_timeout(std::time::Duration::from_secs(FLUSH_TIMEOUT_SECS))
            .map_err(|e| {
                RerunError::Sdk(format!(
                    "not all data written out within {FLUSH_TIMEOUT_SECS} s ({e}); is the viewer reachable?"
                ))
            })?;
        self.rec.disconnect();
        Ok(())
    }

    /// The path of a file sink, for messages.
    #[must_use]
    pub fn describe(sinks: &Sinks) -> String {
        let mut parts = Vec::new();
        if let Some(p) = &sinks.file {
            parts.push(p.display().to_string());
        }
        if sinks.spawn {
            parts.push("a spawned viewer".to_owned());
        } else if let Some(url) = &sinks.connect {
            parts.push(format!("the viewer at {url}"));
        }
        parts.join(" and ")
    }
}

/// A full-size pixel coordinate (OpenCV's convention: pixel centres at integers) in the logged
/// image subsampled by `s`, in Rerun's convention (pixel `i` spans `[i, i + 1)`): the logged
/// pixel `i` is the full-size pixel `s i`.
fn logged_pixel(u: f64, s: usize) -> f32 {
    (u / s as f64 + 0.5) as f32
}

/// `image` subsampled by `s` (nearest pixel: every `s`-th row and column from 0).
fn subsample<T: Copy>(image: ImageView<'_, T>, s: usize) -> (usize, usize, Vec<T>) {
    let (w, h) = (image.width().div_ceil(s), image.height().div_ceil(s));
    let mut out = Vec::with_capacity(w * h);
    for row in image.rows().step_by(s) {
        out.extend(row.iter().step_by(s).copied());
    }
    (w, h, out)
}

fn encode_png(
    out: &mut Vec<u8>,
    w: usize,
    h: usize,
    colour: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), png::EncodingError> {
    let (w, h) = (
        u32::try_from(w).map_err(|_| png_too_large())?,
        u32::try_from(h).map_err(|_| png_too_large())?,
    );
    let mut enc = png::Encoder::new(&mut *out, w, h);
    enc.set_color(colour);
    enc.set_depth(depth);
    // Fast compression: a frame costs a few ms, not tens.
    enc.set_compression(png::Compression::Fast);
    let mut writer = enc.write_header()?;
    writer.write_image_data(data)?;
    writer.finish()
}

fn png_too_large() -> png::EncodingError {
    png::EncodingError::LimitsExceeded
}

/// The `.rrd` path beside a run's other outputs.
#[must_use]
pub fn default_rrd_path(out: &Path) -> PathBuf {
    out.join("run.rrd")
}
