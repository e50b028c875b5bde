//! The kinematic model of a scene: bodies and, for every pair of bodies, the four joint filters and
//! the selected joint (paper 004, §IV-C-4).
//!
//! Joints are decided pair by pair, so branching mechanisms and closed chains come out naturally:
//! nothing forces the selected joints into a tree. [`KinematicModel::joints`] lists every pair
//! with its probabilities; [`KinematicModel::connections`] keeps the pairs whose most likely type
//! is not "disconnected".
//!
//! Each body reports, per frame, its displacement since its own birth (camera frame) with a 6×6
//! covariance, ideally the single-frame pose of
//! [`StepReport::frame_pose`](crate::rigid_body::StepReport::frame_pose) so that the joint filters
//! see independent errors. A pair is formed when its younger body is added; its relative motion is
//! measured from that moment, in the camera frame of that moment.

use alloc::vec::Vec;
use core::fmt;

use nalgebra::{Matrix6, Vector3};

use crate::joints::{
    JointError, JointEstimate, JointKind, JointPair, JointParams, RelativeMotion, SelectionParams,
};
use crate::se3::Se3;

/// A body's displacement since its birth and its covariance (left perturbation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyMeasurement {
    /// Displacement since birth, camera frame.
    pub pose: Se3,
    /// 6×6 covariance.
    pub cov: Matrix6<f64>,
}

impl BodyMeasurement {
    /// An exactly known displacement (e.g. the static environment seen by a fixed camera).
    #[must_use]
    pub fn exact(pose: Se3) -> Self {
        Self {
            pose,
            cov: Matrix6::zeros(),
        }
    }
}

/// Why the model could not be updated.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// A body id was added twice.
    DuplicateBody {
        /// The id.
        id: usize,
    },
    /// A joint filter failed for the pair `(parent, child)`; other pairs were still updated.
    Joint {
        /// Parent body id.
        parent: usize,
        /// Child body id.
        child: usize,
        /// The cause.
        error: JointError,
    },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DuplicateBody { id } => write!(f, "body {id} already exists"),
            Self::Joint {
                parent,
                child,
                error,
            } => write!(f, "joint between bodies {parent} and {child}: {error}"),
        }
    }
}

impl core::error::Error for ModelError {}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Body {
    id: usize,
    last: Option<BodyMeasurement>,
}

#[derive(Debug, Clone, PartialEq)]
struct Pair {
    parent: usize,
    child: usize,
    /// Displacements of the bodies when the pair was formed, with their uncertainty.
    parent_ref: Option<BodyMeasurement>,
    child_ref: BodyMeasurement,
    reference_point: Vector3<f64>,
    /// Created once both references are known.
    filters: Option<JointPair>,
    pending_dt: f64,
    /// The child was found after it started moving: its first measurement is not at rest.
    born_moving: bool,
}

/// One pair of bodies with its selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSummary {
    /// Parent body id (the older body).
    pub parent: usize,
    /// Child body id.
    pub child: usize,
    /// The most probable type.
    pub kind: JointKind,
    /// Probabilities `[rigid, prismatic, revolute, disconnected]`.
    pub probabilities: [f64; 4],
    /// The estimate of the most probable type's filter.
    pub estimate: JointEstimate,
    /// Frames fed to the pair.
    pub frames: usize,
}

/// Bodies and pairwise joints of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicModel {
    joint_params: JointParams,
    selection: SelectionParams,
    bodies: Vec<Body>,
    pairs: Vec<Pair>,
}

impl KinematicModel {
    /// An empty model.
    #[must_use]
    pub fn new(joint_params: JointParams, selection: SelectionParams) -> Self {
        Self {
            joint_params,
            selection,
            bodies: Vec::new(),
            pairs: Vec::new(),
        }
    }

    /// Adds a body born now and a pair with every existing body. `centroid` (camera frame now)
    /// is the reference point reported on revolute axes. `birth_cov` is the uncertainty of the
    /// new body's frame (the pose covariance its birth observations support: all later poses are
    /// measured against them). `existing` gives the current displacement estimates of existing
    /// bodies; a pair with a body missing there takes its reference from that body's next
    /// measurement.
    ///
    /// # Errors
    /// [`ModelError::DuplicateBody`].
    pub fn add_body(
        &mut self,
        id: usize,
        centroid: Vector3<f64>,
        birth_cov: Matrix6<f64>,
        existing: &[(usize, BodyMeasurement)],
    ) -> Result<(), ModelError> {
        self.add_body_since(id, centroid, birth_cov, existing, 0.0)
    }

    /// [`KinematicModel::add_body`] for a body whose motion began `elapsed_secs` before now:
    /// its first measurement is the displacement over that time (a body found once it has
    /// moved), so its pairs take `elapsed_secs` as the time of their first step.
    ///
    /// # Errors
    /// [`ModelError::DuplicateBody`].
    pub fn add_body_since(
        &mut self,
        id: usize,
        centroid: Vector3<f64>,
        birth_cov: Matrix6<f64>,
        existing: &[(usize, BodyMeasurement)],
        elapsed_secs: f64,
    ) -> Result<(), ModelError> {
        let elapsed = if elapsed_secs.is_finite() {
            elapsed_secs.max(0.0)
        } else {
            0.0
        };
        if self.bodies.iter().any(|b| b.id == id) {
            return Err(ModelError::DuplicateBody { id });
        }
        for b in &self.bodies {
            let parent_ref = existing.iter().find(|(i, _)| *i == b.id).map(|(_, m)| *m);
            let mut pair = Pair {
                parent: b.id,
                child: id,
                parent_ref,
                child_ref: BodyMeasurement {
                    pose: Se3::IDENTITY,
                    cov: birth_cov,
                },
                reference_point: centroid,
                filters: None,
                pending_dt: elapsed,
                born_moving: elapsed > 0.0,
            };
            if let Some(pr) = parent_ref {
                pair.filters =
                    Some(self.pair_filters(&pr, &pair.child_ref, centroid, pair.born_moving));
            }
            self.pairs.push(pair);
        }
        self.bodies.push(Body { id, last: None });
        Ok(())
    }

    /// [`KinematicModel::add_body_since`] for a part split from body `parent` whose frame is
    /// the parent's (its displacements are measured since the parent's birth; `now` is its
    /// displacement now). Its pair with the parent, and its pair with each body whose pair with
    /// the parent has a reference, are measured from the parent's birth: the joint to the parent
    /// in the parent's birth frame, the others with the motion the part made along with the
    /// parent (a forearm's joint to the base then includes the shoulder's turn). A pair with any
    /// other body is measured from now, from `existing` and `now`. `birth_cov` and
    /// `parent_birth_cov` are the uncertainties of the part's and of the parent's frame.
    ///
    /// # Errors
    /// [`ModelError::DuplicateBody`].
    #[allow(clippy::too_many_arguments)]
    pub fn add_part(
        &mut self,
        id: usize,
        parent: usize,
        centroid: Vector3<f64>,
        birth_cov: Matrix6<f64>,
        parent_birth_cov: Matrix6<f64>,
        existing: &[(usize, BodyMeasurement)],
        now: BodyMeasurement,
        elapsed_secs: f64,
    ) -> Result<(), ModelError> {
        let elapsed = if elapsed_secs.is_finite() {
            elapsed_secs.max(0.0)
        } else {
            0.0
        };
        if self.bodies.iter().any(|b| b.id == id) {
            return Err(ModelError::DuplicateBody { id });
        }
        let at_birth = BodyMeasurement {
            pose: Se3::IDENTITY,
            cov: birth_cov,
        };
        let mut pairs = Vec::with_capacity(self.bodies.len());
        for b in &self.bodies {
            // The body's displacement when the parent was at its birth, where known.
            let at_parent_birth = if b.id == parent {
                Some(BodyMeasurement {
                    pose: Se3::IDENTITY,
                    cov: parent_birth_cov,
                })
            } else {
                self.pairs
                    .iter()
                    .find(|p| p.parent == b.id && p.child == parent)
                    .and_then(|p| p.parent_ref)
            };
            let (parent_ref, child_ref, reference_point, born_moving) = match at_parent_birth {
                Some(r) => (Some(r), at_birth, centroid, elapsed > 0.0),
                None => (
                    existing.iter().find(|(i, _)| *i == b.id).map(|(_, m)| *m),
                    now,
                    now.pose * centroid,
                    false,
                ),
            };
            let mut pair = Pair {
                parent: b.id,
                child: id,
                parent_ref,
                child_ref,
                reference_point,
                filters: None,
                pending_dt: if born_moving { elapsed } else { 0.0 },
                born_moving,
            };
            if let Some(pr) = parent_ref {
                pair.filters =
                    Some(self.pair_filters(&pr, &child_ref, reference_point, born_moving));
            }
            pairs.push(pair);
        }
        self.pairs.extend(pairs);
        self.bodies.push(Body { id, last: None });
        Ok(())
    }

    fn pair_filters(
        &self,
        parent_ref: &BodyMeasurement,
        child_ref: &BodyMeasurement,
        reference_point: Vector3<f64>,
        born_moving: bool,
    ) -> JointPair {
        let pair = JointPair::new(self.joint_params, self.selection, reference_point)
            .with_reference_cov(parent_ref.cov, child_ref.cov);
        if born_moving {
            pair.moving_from_start()
        } else {
            pair
        }
    }

    /// Ids of the bodies, in insertion order.
    pub fn body_ids(&self) -> impl Iterator<Item = usize> + '_ {
        self.bodies.iter().map(|b| b.id)
    }

    /// Feeds one frame: `dt_secs` since the previous frame and the measurements of the bodies seen
    /// in it (bodies not listed are skipped; their pairs wait and accumulate `dt`).
    ///
    /// # Errors
    /// The first pair that failed ([`ModelError::Joint`]); every other pair is still updated and
    /// the failed pair keeps its previous state.
    pub fn update(
        &mut self,
        dt_secs: f64,
        measurements: &[(usize, BodyMeasurement)],
    ) -> Result<(), ModelError> {
        let find = |id: usize| measurements.iter().find(|(i, _)| *i == id).map(|(_, m)| m);
        for b in &mut self.bodies {
            if let Some(m) = find(b.id) {
                b.last = Some(*m);
            }
        }
        let mut first_error = None;
        for k in 0..self.pairs.len() {
            self.pairs[k].pending_dt += dt_secs;
            let (Some(p), Some(c)) = (find(self.pairs[k].parent), find(self.pairs[k].child)) else {
                continue;
            };
            if self.pairs[k].filters.is_none() {
                let pair = &self.pairs[k];
                let parent_ref = *p;
                let filters = self.pair_filters(
                    &parent_ref,
                    &pair.child_ref,
                    pair.reference_point,
                    pair.born_moving,
                );
                let pair = &mut self.pairs[k];
                pair.parent_ref = Some(parent_ref);
                pair.filters = Some(filters);
            }
            let pair = &mut self.pairs[k];
            let (Some(parent_ref), Some(filters)) = (pair.parent_ref, pair.filters.as_mut()) else {
                continue;
            };
            let rel = RelativeMotion::between(
                &(p.pose * parent_ref.pose.inverse()),
                &p.cov,
                &(c.pose * pair.child_ref.pose.inverse()),
                &c.cov,
            );
            match filters.step(pair.pending_dt, &rel) {
                Ok(_) => pair.pending_dt = 0.0,
                Err(error) => {
                    first_error.get_or_insert(ModelError::Joint {
                        parent: pair.parent,
                        child: pair.child,
                        error,
                    });
                }
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Every pair (once both references are known) with its probabilities and the estimate of
    /// its most likely type, up to the latest update: a pair whose bodies were not measured
    /// since its last step reports its joint value predicted over the gap, with the grown
    /// uncertainty.
    pub fn joints(&self) -> impl Iterator<Item = JointSummary> + '_ {
        self.pairs.iter().filter_map(|p| {
            let filters = p.filters.as_ref()?;
            let kind = filters.most_likely();
            Some(JointSummary {
                parent: p.parent,
                child: p.child,
                kind,
                probabilities: filters.probabilities(),
                // Up to now: a pair not measured lately has its estimate predicted over the gap.
                estimate: filters.estimate_ahead(kind, p.pending_dt),
                frames: filters.frames(),
            })
        })
    }

    /// The pairs whose most likely type is not disconnected: the edges of the kinematic structure.
    pub fn connections(&self) -> impl Iterator<Item = JointSummary> + '_ {
        self.joints().filter(|j| j.kind != JointKind::Disconnected)
    }

    /// The joint filters of a pair, for inspection of every hypothesis.
    #[must_use]
    pub fn pair(&self, parent: usize, child: usize) -> Option<&JointPair> {
        self.pairs
            .iter()
            .find(|p| p.parent == parent && p.child == child)
            .and_then(|p| p.filters.as_ref())
    }

    /// The kinematic level's prediction of `child`'s displacement since its birth, `dt_secs`
    /// ahead, through its most likely connection to `parent` whose own prediction is given: the
    /// "third process model" of the rigid-body level. `None` when the pair is unknown, has no
    /// reference yet, or is most likely disconnected.
    #[must_use]
    pub fn predict_child(
        &self,
        parent: usize,
        child: usize,
        parent_predicted: &Se3,
        dt_secs: f64,
    ) -> Option<BodyMeasurement> {
        let pair = self
            .pairs
            .iter()
            .find(|p| p.parent == parent && p.child == child)?;
        let filters = pair.filters.as_ref()?;
        let kind = filters.most_likely();
        if kind == JointKind::Disconnected {
            return None;
        }
        let (pref, cref) = (pair.parent_ref?.pose, pair.child_ref.pose);
        let rel = filters.predict(kind, pair.pending_dt + dt_secs).ok()?;
        // C C_ref⁻¹ = (P P_ref⁻¹) D  ⇒  C = P P_ref⁻¹ D C_ref.
        let parent_motion = *parent_predicted * pref.inverse();
        let pose = parent_motion * rel.pose * cref;
        let ad = parent_motion.adjoint();
        Some(BodyMeasurement {
            pose,
            cov: ad * rel.cov * ad.transpose(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::se3::Twist;
    use core::f64::consts::PI;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64;

    const DT: f64 = 1.0 / 30.0;
    const FRAMES: usize = 150;
    /// Per-frame pose noise: 2 mrad and 0.5 mm about the body's centre.
    const SIGMA: [f64; 2] = [0.002, 0.0005];

    fn smooth(t: f64, start: f64, len: f64) -> f64 {
        let u = ((t - start) / len).clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    }

    fn rotation_about(axis: Vector3<f64>, point: Vector3<f64>, q: f64) -> Se3 {
        let w = axis * q;
        Se3::exp(&Twist::new(w, -w.cross(&point)))
    }

    /// Feeds `poses(t) -> [displacement of body k]` with noise about each body's centre.
    fn run(centres: &[Vector3<f64>], poses: impl Fn(f64) -> Vec<Se3>) -> KinematicModel {
        let mut rng = Pcg64::seed_from_u64(17);
        let n = Normal::new(0.0, 1.0).unwrap();
        let mut model = KinematicModel::new(JointParams::default(), SelectionParams::default());
        let covs: Vec<Matrix6<f64>> = centres
            .iter()
            .map(|c| {
                crate::rigid_body::twist_cov_about(c, SIGMA[0] * SIGMA[0], SIGMA[1] * SIGMA[1])
            })
            .collect();
        for (id, (c, cov)) in centres.iter().zip(&covs).enumerate() {
            let existing: Vec<_> = (0..id)
                .map(|k| {
                    (
                        k,
                        BodyMeasurement {
                            pose: Se3::IDENTITY,
                            cov: covs[k],
                        },
                    )
                })
                .collect();
            model.add_body(id, *c, *cov, &existing).unwrap();
        }
        for k in 1..FRAMES {
            let t = k as f64 * DT;
            let truth = poses(t);
            let measured: Vec<_> = truth
                .iter()
                .zip(centres)
                .zip(&covs)
                .enumerate()
                .map(|(id, ((p, c), cov))| {
                    // Noise as a rotation about the body's current centre plus a translation.
                    let w = Vector3::from_fn(|_, _| SIGMA[0] * n.sample(&mut rng));
                    let v = Vector3::from_fn(|_, _| SIGMA[1] * n.sample(&mut rng));
                    let centre = p.transform_point(c);
                    let noise = Se3::exp(&Twist::new(w, v - w.cross(&centre)));
                    let ad = Se3::from_translation(centre - c).adjoint();
                    (
                        id,
                        BodyMeasurement {
                            pose: noise * *p,
                            cov: ad * cov * ad.transpose(),
                        },
                    )
                })
                .collect();
            model.update(DT, &measured).unwrap();
        }
        model
    }

    fn kind(model: &KinematicModel, parent: usize, child: usize) -> JointKind {
        model.pair(parent, child).unwrap().most_likely()
    }

    #[test]
    fn serial_chain_of_two_revolute_joints() {
        let a1 = Vector3::new(0.0, 1.0, 0.0);
        let p1 = Vector3::new(0.3, 0.0, 1.5);
        let a2 = Vector3::new(0.0, 0.0, 1.0);
        let p2 = Vector3::new(0.0, 0.1, 1.4);
        let centres = [
            Vector3::new(0.0, 0.0, 1.6),
            Vector3::new(0.1, 0.0, 1.4),
            Vector3::new(-0.1, 0.2, 1.4),
        ];
        let model = run(&centres, |t| {
            let q1 = smooth(t, 0.3, 2.0) * PI / 2.0;
            let q2 = smooth(t, 1.0, 3.0) * 140f64.to_radians();
            let t1 = rotation_about(a1, p1, q1);
            // The second joint is carried by the first body: its axis moves with it.
            let t2 = t1 * rotation_about(a2, p2, q2);
            alloc::vec![Se3::IDENTITY, t1, t2]
        });
        assert_eq!(kind(&model, 0, 1), JointKind::Revolute);
        assert_eq!(kind(&model, 1, 2), JointKind::Revolute);
        assert_eq!(kind(&model, 0, 2), JointKind::Disconnected);
        let e = model.pair(0, 1).unwrap().estimate(JointKind::Revolute);
        let axis = e.axis.unwrap();
        assert!(axis.dot(&a1).abs() > 1f64.to_radians().cos(), "axis {axis}");
        // Body 1 moved since the pair (1, 2) was formed, so its axis is given in body 1's frame
        // at the reference time: the frame where it was a2 through p2.
        let e = model.pair(1, 2).unwrap().estimate(JointKind::Revolute);
        assert!(e.axis.unwrap().dot(&a2).abs() > 2f64.to_radians().cos());
        let connections: Vec<_> = model.connections().map(|j| (j.parent, j.child)).collect();
        assert_eq!(connections, [(0, 1), (1, 2)]);
    }

    #[test]
    fn branching_door_and_drawer() {
        let door_axis = Vector3::new(0.0, 1.0, 0.0);
        let hinge = Vector3::new(-0.3, 0.0, 1.5);
        let drawer_axis = Vector3::new(0.0, 0.0, -1.0);
        let centres = [
            Vector3::new(0.0, 0.0, 1.6),
            Vector3::new(-0.1, -0.2, 1.45),
            Vector3::new(0.1, 0.3, 1.45),
        ];
        let model = run(&centres, |t| {
            let door = rotation_about(door_axis, hinge, smooth(t, 0.3, 2.0) * 1.2);
            let drawer = Se3::from_translation(drawer_axis * smooth(t, 1.5, 2.5) * 0.25);
            alloc::vec![Se3::IDENTITY, door, drawer]
        });
        assert_eq!(kind(&model, 0, 1), JointKind::Revolute);
        assert_eq!(kind(&model, 0, 2), JointKind::Prismatic);
        assert_eq!(kind(&model, 1, 2), JointKind::Disconnected);
        // The kinematic level predicts the door from the static body close to where it is.
        let predicted = model.predict_child(0, 1, &Se3::IDENTITY, DT).unwrap();
        let truth = rotation_about(door_axis, hinge, 1.2);
        let err = (predicted.pose * truth.inverse()).magnitude();
        assert!(err.0 < 0.02 && err.1 < 0.02, "{err:?}");
        assert!(
            model.predict_child(1, 2, &Se3::IDENTITY, DT).is_none(),
            "disconnected"
        );
    }

    /// A door that goes unobserved while it turns: the model's report moves its value on at
    /// the estimated rate and widens its uncertainty, instead of holding the last value with the
    /// confidence it had when last seen.
    #[test]
    fn an_unobserved_joint_is_reported_predicted_with_growing_uncertainty() {
        let axis = Vector3::new(0.0, 1.0, 0.0);
        let hinge = Vector3::new(-0.3, 0.0, 1.5);
        let centres = [Vector3::new(0.0, 0.0, 1.6), Vector3::new(-0.1, -0.2, 1.45)];
        // Still turning at the end of the run (half-way along its smoothstep).
        let mut model = run(&centres, |t| {
            let door = rotation_about(axis, hinge, smooth(t, 0.0, 2.0 * FRAMES as f64 * DT));
            alloc::vec![Se3::IDENTITY, door]
        });
        let report = |m: &KinematicModel| m.joints().find(|j| j.child == 1).unwrap();
        let seen = report(&model);
        assert_eq!(seen.kind, JointKind::Revolute);
        assert!(seen.estimate.rate > 0.1, "rate {}", seen.estimate.rate);
        let gap = 1.0;
        for _ in 0..30 {
            let env = BodyMeasurement {
                pose: Se3::IDENTITY,
                cov: Matrix6::identity() * 1e-8,
            };
            model.update(gap / 30.0, &[(0, env)]).unwrap();
        }
        let unseen = report(&model);
        let moved = unseen.estimate.value - seen.estimate.value;
        assert!(
            (moved - seen.estimate.rate * gap).abs() < 1e-9,
            "moved {moved}, rate {}",
            seen.estimate.rate
        );
        assert!(
            unseen.estimate.value_std > 2.0 * seen.estimate.value_std,
            "std {} then {}",
            seen.estimate.value_std,
            unseen.estimate.value_std
        );
        // The filters themselves are untouched: one new measurement resumes from them.
        let pair = model.pair(0, 1).unwrap();
        assert_eq!(
            pair.estimate(JointKind::Revolute).value,
            seen.estimate.value
        );
    }

    #[test]
    fn duplicate_bodies_and_missing_measurements() {
        let mut model = KinematicModel::new(JointParams::default(), SelectionParams::default());
        model
            .add_body(0, Vector3::zeros(), Matrix6::identity() * 1e-8, &[])
            .unwrap();
        assert_eq!(
            model.add_body(0, Vector3::zeros(), Matrix6::identity(), &[]),
            Err(ModelError::DuplicateBody { id: 0 })
        );
        model
            .add_body(1, Vector3::zeros(), Matrix6::identity() * 1e-8, &[])
            .unwrap();
        // Body 0 has no reference yet: the pair waits for its first measurement.
        assert_eq!(model.joints().count(), 0);
        model
            .update(DT, &[(1, BodyMeasurement::exact(Se3::IDENTITY))])
            .unwrap();
        assert_eq!(model.joints().count(), 0);
        let m = BodyMeasurement {
            pose: Se3::IDENTITY,
            cov: Matrix6::identity() * 1e-8,
        };
        model.update(DT, &[(0, m), (1, m)]).unwrap();
        let j: Vec<_> = model.joints().collect();
        assert_eq!(j.len(), 1);
        assert_eq!(j[0].frames, 1);
        // A non-finite measurement fails that pair and leaves it as it was.
        let mut bad = m;
        bad.cov[(0, 0)] = f64::NAN;
        let before = model.pair(0, 1).copied();
        assert!(matches!(
            model.update(DT, &[(0, m), (1, bad)]),
            Err(ModelError::Joint {
                parent: 0,
                child: 1,
                ..
            })
        ));
        assert_eq!(model.pair(0, 1).copied(), before);
    }
}
