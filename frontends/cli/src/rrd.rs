//! `--rrd FILE`, `--no-rrd`, `--connect [ADDR]`, `--spawn`: the run logged for Rerun through
//! `ipercept-rerun` (cargo feature `rerun`, on by default). The per-frame loops call one method
//! each ([`Rrd::sim_frame`], [`Rrd::rgbd_frame`], [`Rrd::points_frame`]) and [`Rrd::finish`] at the
//! end. A logging failure stops the logging, and [`Rrd::finish`] reports it once, after the model
//! was written; without the feature, asking for a recording is an error and the default one is
//! skipped.

use std::path::{Path, PathBuf};

use ipercept_sim::render::RenderedFrame;
use kinematics_core::multi_body::MultiBodyEstimator;
use nalgebra::Vector3;
use vision_core::camera::Pinhole;
use vision_core::online::{OnlineEstimator, PointObservation};
use vision_core::source::RgbdFrame;

/// The address `--connect` uses without a value.
pub const DEFAULT_CONNECT: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The recording options of `demo` and `run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RrdArgs {
    /// Write the Rerun recording to FILE (default: OUT/run.rrd, beside model.json).
    #[arg(long, value_name = "FILE", conflicts_with = "no_rrd")]
    pub rrd: Option<PathBuf>,
    /// Write no Rerun recording (a viewer given by --connect or --spawn still gets the stream).
    #[arg(long)]
    pub no_rrd: bool,
    /// Also stream the recording to a running Rerun viewer: a URL
    /// (rerun+http://HOST:PORT/proxy) or HOST:PORT [default: 127.0.0.1:9876].
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_CONNECT)]
    pub connect: Option<String>,
    /// Also spawn a Rerun viewer (the `rerun` executable on PATH, e.g. from
    /// `pip install rerun-sdk==0.36.3`) and stream the recording to it.
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// Images (colour, depth, labels) in the recording every N frames; features, poses and
    /// joints are in every frame.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub rrd_image_every: usize,
}

impl RrdArgs {
    /// The `.rrd` file: `--rrd FILE`, none with `--no-rrd`, else `OUT/run.rrd`.
    fn file(&self, out: &Path) -> Option<PathBuf> {
        match (&self.rrd, self.no_rrd) {
            (_, true) => None,
            (Some(f), false) => Some(f.clone()),
            (None, false) => Some(out.join("run.rrd")),
        }
    }

    /// `true` when the user asked for a recording explicitly (not only the default file).
    #[cfg_attr(feature = "rerun", allow(dead_code))]
    fn explicit(&self) -> bool {
        self.rrd.is_some() || self.connect.is_some() || self.spawn
    }
}

/// `--connect` to a proxy URL: full URLs as given, `HOST:PORT` completed.
fn connect_url(addr: &str) -> String {
    if addr.contains("://") {
        addr.to_owned()
    } else {
        format!("rerun+http://{addr}/proxy")
    }
}

/// The recording of one run (or nothing).
pub struct Rrd {
    #[cfg(feature = "rerun")]
    logger: Option<ipercept_rerun::Logger>,
    #[cfg(feature = "rerun")]
    camera: Option<Pinhole>,
    #[cfg(feature = "rerun")]
    camera_logged: bool,
    /// Where it goes, for the final message.
    target: String,
    /// The first logging error; the logging stopped there.
    error: Option<anyhow::Error>,
}

impl Rrd {
    /// Opens the recording that `args` ask for (`name` in the viewer; `camera` for the images,
    /// `None` for a run without images).
    ///
    /// # Errors
    /// The file cannot be created, the viewer address is bad or no viewer can be spawned; or,
    /// built without the `rerun` feature, a recording was asked for explicitly.
    #[cfg(feature = "rerun")]
    pub fn open(
        args: &RrdArgs,
        out: &Path,
        name: &str,
        camera: Option<Pinhole>,
    ) -> anyhow::Result<Self> {
        let sinks = ipercept_rerun::Sinks {
            file: args.file(out),
            connect: args.connect.as_deref().map(connect_url),
            spawn: args.spawn,
        };
        let mut rrd = Self {
            logger: None,
            camera,
            camera_logged: false,
            target: ipercept_rerun::Logger::describe(&sinks),
            error: None,
        };
        if sinks == ipercept_rerun::Sinks::default() {
            return Ok(rrd);
        }
        if args.rrd_image_every == 0 {
            anyhow::bail!("--rrd-image-every 0: must be at least 1");
        }
        let params = ipercept_rerun::LogParams {
            image_every: args.rrd_image_every,
            ..ipercept_rerun::LogParams::default()
        };
        rrd.logger = Some(ipercept_rerun::Logger::open(name, &sinks, params)?);
        Ok(rrd)
    }

    /// Without the `rerun` feature: an error when a recording was asked for, else nothing.
    ///
    /// # Errors
    /// `--rrd`, `--connect` or `--spawn` was given.
    #[cfg(not(feature = "rerun"))]
    pub fn open(
        args: &RrdArgs,
        out: &Path,
        _name: &str,
        _camera: Option<Pinhole>,
    ) -> anyhow::Result<Self> {
        let _ = args.file(out);
        if args.explicit() {
            anyhow::bail!(
                "--rrd/--connect/--spawn: this ipercept was built without Rerun logging \
                 (rebuild with the default `rerun` feature of ipercept-cli)"
            );
        }
        let _ = connect_url;
        Ok(Self {
            target: String::new(),
            error: None,
        })
    }

    /// Runs `f` on the logger while nothing failed; keeps the first error.
    #[cfg(feature = "rerun")]
    fn with(
        &mut self,
        f: impl FnOnce(&mut ipercept_rerun::Logger) -> Result<(), ipercept_rerun::RerunError>,
    ) {
        if self.error.is_some() {
            return;
        }
        if let Some(logger) = &mut self.logger {
            if let Err(e) = f(logger) {
                self.error = Some(e.into());
            }
        }
    }

    /// Frame `k` of a simulated scene at `t` (s): its images, the true body-id mask, and the
    /// online estimator's features, bodies and joints.
    #[cfg_attr(not(feature = "rerun"), allow(unused_variables))]
    pub fn sim_frame(
        &mut self,
        k: usize,
        t: f64,
        frame: &RenderedFrame,
        est: &OnlineEstimator,
        obs: &[PointObservation],
    ) {
        #[cfg(feature = "rerun")]
        {
            use vision_core::image::ImageView;
            let (w, h) = (frame.width as usize, frame.height as usize);
            let camera = self.camera_once();
            self.with(|log| {
                if let Some(c) = camera {
                    log.log_camera(c, w, h)?;
                }
                log.set_time(k, t);
                let (rgb, _) = frame.rgb.as_chunks::<3>();
                log.log_images(&ipercept_rerun::FrameImages {
                    rgb: ImageView::new(w, h, w, rgb).ok(),
                    depth_m: ImageView::new(w, h, w, &frame.depth_m).ok(),
                    labels: ImageView::new(w, h, w, &frame.mask).ok(),
                })?;
                log.log_online(est, obs)
            });
        }
    }

    /// Frame `k` at `t` (s) without images (a run whose level 1 renders none, e.g. the sim's
    /// oracle tracker): the online estimator's features, bodies and joints.
    #[cfg_attr(not(feature = "rerun"), allow(unused_variables))]
    pub fn online_frame(
        &mut self,
        k: usize,
        t: f64,
        est: &OnlineEstimator,
        obs: &[PointObservation],
    ) {
        #[cfg(feature = "rerun")]
        self.with(|log| {
            log.set_time(k, t);
            log.log_online(est, obs)
        });
    }

    /// Frame `k` of a recording: its images and the online estimator's features, bodies and
    /// joints.
    #[cfg_attr(not(feature = "rerun"), allow(unused_variables))]
    pub fn rgbd_frame(
        &mut self,
        k: usize,
        frame: &RgbdFrame,
        est: &OnlineEstimator,
        obs: &[PointObservation],
    ) {
        #[cfg(feature = "rerun")]
        {
            let camera = self.camera_once();
            self.with(|log| {
                if let Some(c) = camera {
                    log.log_camera(c, frame.rgb.width(), frame.rgb.height())?;
                }
                log.set_time(k, frame.t_secs);
                log.log_images(&ipercept_rerun::FrameImages {
                    rgb: Some(frame.rgb.view()),
                    depth_m: Some(frame.depth_m.view()),
                    labels: None,
                })?;
                log.log_online(est, obs)
            });
        }
    }

    /// Frame `k` of a point scene at `t` (s): each body's observed points, its pose and the
    /// joints.
    #[cfg_attr(not(feature = "rerun"), allow(unused_variables))]
    pub fn points_frame(
        &mut self,
        k: usize,
        t: f64,
        bodies: &[(usize, &[Vector3<f64>])],
        est: &MultiBodyEstimator,
    ) {
        #[cfg(feature = "rerun")]
        self.with(|log| {
            log.set_time(k, t);
            let features: Vec<ipercept_rerun::Feature> = bodies
                .iter()
                .flat_map(|(id, pts)| {
                    pts.iter().map(|p| ipercept_rerun::Feature {
                        id: None,
                        position: [p.x, p.y, p.z],
                        pixel: None,
                        body: Some(*id),
                    })
                })
                .collect();
            log.log_features(&features)?;
            let poses: Vec<(usize, kinematics_core::se3::Se3)> = bodies
                .iter()
                .filter_map(|(id, _)| est.body_state(*id).map(|s| (*id, s.pose)))
                .collect();
            log.log_bodies(poses.iter().map(|(id, p)| (*id, p)))?;
            log.log_joints(est.model().joints())
        });
    }

    /// The camera to log, the first time only.
    #[cfg(feature = "rerun")]
    fn camera_once(&mut self) -> Option<Pinhole> {
        if self.camera_logged {
            return None;
        }
        self.camera_logged = true;
        self.camera
    }

    /// Closes the recording: `Some(where it went)` once written, `None` when there was none.
    ///
    /// # Errors
    /// Logging failed during the run, or the data could not be written out.
    pub fn finish(self) -> anyhow::Result<Option<String>> {
        if let Some(e) = self.error {
            return Err(e.context(format!("Rerun recording to {}", self.target)));
        }
        #[cfg(feature = "rerun")]
        if let Some(logger) = self.logger {
            logger
                .finish()
                .map_err(|e| anyhow::anyhow!("Rerun recording to {}: {e}", self.target))?;
            return Ok(Some(self.target));
        }
        Ok(None)
    }
}
