//! Two rigid bodies of 3-D points watched at a fixed rate with Gaussian noise, connected by a
//! revolute, prismatic, rigid or no joint. Ground truth included.
//!
//! Frames: everything is in the camera frame at t = 0 (x right, y down, z forward, metres). Body
//! poses are displacements since t = 0: a point of the child first at `b` is at `child_pose * b`.
//! The joint is the one the paper's experiments use: the parent (the "cabinet") is static except in
//! the rigid case, where both bodies move together along a random free trajectory.

use core::f64::consts::PI;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal, UnitSphere};
use rand_pcg::Pcg64;

use kinematics_core::se3::{Se3, Twist};

/// The relation between the two bodies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    /// The child rotates about a hinge.
    Revolute,
    /// The child slides along an axis.
    Prismatic,
    /// Both bodies move together.
    Rigid,
    /// The child moves freely in 6-DoF.
    Disconnected,
}

impl SceneKind {
    /// All kinds.
    pub const ALL: [SceneKind; 4] = [
        SceneKind::Revolute,
        SceneKind::Prismatic,
        SceneKind::Rigid,
        SceneKind::Disconnected,
    ];
}

/// A seeded two-body scene. Fields are public so tests can vary one thing at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct PairScene {
    /// The joint.
    pub kind: SceneKind,
    /// Seed of the noise and of the geometry.
    pub seed: u64,
    /// Standard deviation of the isotropic Gaussian noise on every observed point (m).
    pub noise_std_m: f64,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Rest before the motion starts (s).
    pub rest_secs: f64,
    /// Duration of the motion (s); a rest of `rest_secs` follows.
    pub motion_secs: f64,
    /// Range of a revolute joint (rad).
    pub revolute_range_rad: f64,
    /// Range of a prismatic joint (m).
    pub prismatic_range_m: f64,
    /// Points of the parent at t = 0 (true positions).
    pub parent_points: Vec<Vector3<f64>>,
    /// Points of the child at t = 0 (true positions).
    pub child_points: Vec<Vector3<f64>>,
    /// Unit joint axis (revolute, prismatic).
    pub axis: Vector3<f64>,
    /// A point on the revolute axis.
    pub axis_point: Vector3<f64>,
    /// Free motion generators (rigid: both bodies; disconnected: the child).
    pub free_motion: [Twist; 2],
}

/// One simulated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFrame {
    /// Timestamp (s).
    pub t: f64,
    /// True displacement of the parent since t = 0.
    pub parent_pose: Se3,
    /// True displacement of the child since t = 0.
    pub child_pose: Se3,
    /// True joint value (rad or m; 0 for rigid and disconnected).
    pub joint_value: f64,
    /// Noisy observations of the parent's points, in the order of [`PairScene::parent_points`].
    pub parent_obs: Vec<Vector3<f64>>,
    /// Noisy observations of the child's points.
    pub child_obs: Vec<Vector3<f64>>,
}

/// A simulated recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The frames, at `1 / rate_hz` spacing from t = 0.
    pub frames: Vec<PointFrame>,
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

fn patch(
    rng: &mut Pcg64,
    n: usize,
    centre: Vector3<f64>,
    half: [f64; 2],
    normal: Vector3<f64>,
) -> Vec<Vector3<f64>> {
    // Points on a slightly thick rectangle with the given normal: the front of a door or drawer.
    let helper = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = normal.cross(&helper);
    let u = u / u.norm();
    let v = normal.cross(&u);
    (0..n)
        .map(|_| {
            centre
                + u * rng.random_range(-half[0]..half[0])
                + v * rng.random_range(-half[1]..half[1])
                + normal * rng.random_range(-0.02..0.02)
        })
        .collect()
}

fn random_unit(rng: &mut Pcg64) -> Vector3<f64> {
    let [x, y, z]: [f64; 3] = UnitSphere.sample(rng);
    Vector3::new(x, y, z)
}

impl PairScene {
    /// Points per body.
    pub const POINTS_PER_BODY: usize = 50;

    /// A random scene of `kind` from `seed`: 50 points per body, 3 mm noise, 30 Hz, 0.5 s rest,
    /// 3 s of motion and 0.5 s rest; revolute 60°, prismatic 20 cm, random axes.
    #[must_use]
    pub fn random(kind: SceneKind, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let parent_centre = Vector3::new(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(1.3..1.8),
        );
        let parent_points = patch(
            &mut rng,
            Self::POINTS_PER_BODY,
            parent_centre,
            [0.35, 0.35],
            Vector3::new(0.0, 0.0, -1.0),
        );
        let axis = random_unit(&mut rng);
        // The child faces the camera roughly, so its points are visible.
        let child_centre = parent_centre
            + Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                -0.15,
            );
        let mut normal = Vector3::new(
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.3..0.3),
            -1.0,
        );
        normal /= normal.norm();
        let child_points = patch(
            &mut rng,
            Self::POINTS_PER_BODY,
            child_centre,
            [0.2, 0.25],
            normal,
        );
        // A hinge runs along one edge of the child: 15–30 cm from its centre, orthogonal to the axis.
        let side = random_unit(&mut rng);
        let side = side - axis * side.dot(&axis);
        let side = side / side.norm();
        let axis_point = child_centre + side * rng.random_range(0.15..0.3);
        let free_motion = [0, 1].map(|_| {
            let w = random_unit(&mut rng) * rng.random_range(0.35..0.7);
            let centre = child_centre;
            let t = random_unit(&mut rng) * rng.random_range(0.1..0.2);
            // Rotation about the body's own centre plus a translation.
            Twist::new(w, -w.cross(&centre) + t)
        });
        Self {
            kind,
            seed,
            noise_std_m: 0.003,
            rate_hz: 30.0,
            rest_secs: 0.5,
            motion_secs: 3.0,
            revolute_range_rad: PI / 3.0,
            prismatic_range_m: 0.2,
            parent_points,
            child_points,
            axis,
            axis_point,
            free_motion,
        }
    }

    /// Number of frames of the recording.
    #[must_use]
    pub fn frame_count(&self) -> usize {
        let secs = 2.0 * self.rest_secs + self.motion_secs;
        (secs * self.rate_hz).round() as usize + 1
    }

    /// Motion phase in `[0, 1]` at time `t`.
    fn phase(&self, t: f64) -> f64 {
        smoothstep((t - self.rest_secs) / self.motion_secs)
    }

    /// True joint value at time `t`.
    #[must_use]
    pub fn joint_value(&self, t: f64) -> f64 {
        let s = self.phase(t);
        match self.kind {
            SceneKind::Revolute => s * self.revolute_range_rad,
            SceneKind::Prismatic => s * self.prismatic_range_m,
            SceneKind::Rigid | SceneKind::Disconnected => 0.0,
        }
    }

    fn free_pose(&self, t: f64) -> Se3 {
        // Two generators on different schedules: not a one-parameter motion.
        let s1 = self.phase(t);
        let u = ((t - self.rest_secs) / self.motion_secs).clamp(0.0, 1.0);
        let s2 = (PI * u).sin() * (2.0 * PI * u).sin();
        Se3::exp(&self.free_motion[0].scaled(s1)) * Se3::exp(&self.free_motion[1].scaled(s2))
    }

    /// True `(parent, child)` displacements since t = 0.
    #[must_use]
    pub fn poses(&self, t: f64) -> (Se3, Se3) {
        let q = self.joint_value(t);
        match self.kind {
            SceneKind::Revolute => {
                let w = self.axis * q;
                (
                    Se3::IDENTITY,
                    Se3::exp(&Twist::new(w, -w.cross(&self.axis_point))),
                )
            }
            SceneKind::Prismatic => (Se3::IDENTITY, Se3::from_translation(self.axis * q)),
            SceneKind::Rigid => {
                let m = self.free_pose(t);
                (m, m)
            }
            SceneKind::Disconnected => (Se3::IDENTITY, self.free_pose(t)),
        }
    }

    /// Simulates the recording (deterministic for a given scene).
    #[must_use]
    pub fn simulate(&self) -> Trajectory {
        let mut rng = Pcg64::seed_from_u64(self.seed);
        let noise = Normal::new(0.0, self.noise_std_m.max(0.0)).ok();
        let mut sample = |p: Vector3<f64>| match &noise {
            Some(n) => p + Vector3::new(n.sample(&mut rng), n.sample(&mut rng), n.sample(&mut rng)),
            None => p,
        };
        let frames = (0..self.frame_count())
            .map(|k| {
                let t = k as f64 / self.rate_hz;
                let (parent_pose, child_pose) = self.poses(t);
                let parent_obs = self
                    .parent_points
                    .iter()
                    .map(|p| sample(parent_pose.transform_point(p)))
                    .collect();
                let child_obs = self
                    .child_points
                    .iter()
                    .map(|p| sample(child_pose.transform_point(p)))
                    .collect();
                PointFrame {
                    t,
                    parent_pose,
                    child_pose,
                    joint_value: self.joint_value(t),
                    parent_obs,
                    child_obs,
                }
            })
            .collect();
        Trajectory { frames }
    }

    /// Centroid of the child's true points at t = 0.
    #[must_use]
    pub fn child_centroid(&self) -> Vector3<f64> {
        let n = self.child_points.len().max(1) as f64;
        self.child_points.iter().sum::<Vector3<f64>>() / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn revolute_keeps_the_axis_fixed_and_reaches_the_range() {
        let s = PairScene::random(SceneKind::Revolute, 1);
        let end = s.rest_secs * 2.0 + s.motion_secs;
        let (_, c) = s.poses(end);
        assert!((c.transform_point(&s.axis_point) - s.axis_point).norm() < 1e-12);
        assert!((c.magnitude().0 - s.revolute_range_rad).abs() < 1e-9);
        let traj = s.simulate();
        assert_eq!(traj.frames.len(), 121);
        assert_eq!(traj.frames[0].child_obs.len(), PairScene::POINTS_PER_BODY);
    }

    #[test]
    fn same_seed_same_recording() {
        let a = PairScene::random(SceneKind::Disconnected, 5).simulate();
        let b = PairScene::random(SceneKind::Disconnected, 5).simulate();
        assert_eq!(a, b);
    }

    #[test]
    fn rigid_bodies_move_together() {
        let s = PairScene::random(SceneKind::Rigid, 2);
        let (p, c) = s.poses(2.0);
        assert_eq!(p, c);
        assert!(p.magnitude().0 > 0.1);
    }
}
