//! Interaction driven by the online model (paper 004 §V-C), with active exploration.
//!
//! A robot holds a handle. [`Interaction::step`] is called once per frame with the hand's
//! position and the current belief about the joint between the held body and the static scene
//! ([`JointBelief`], from the joint filters' model selection), and returns the hand velocity to
//! command. It goes through three phases:
//!
//! 1. **Explore**: move the handle so that the joint moves, until the joint type is selected
//!    (probability at least [`InteractParams::min_type_probability`]) and the axis orientation
//!    and, for a revolute joint, the axis position are known within
//!    [`InteractParams::axis_std_bound_rad`] and [`InteractParams::point_std_bound_m`] (paper:
//!    5° and 5 cm).
//! 2. **Drive**: bring the joint to the target value with the estimated model (a proportional
//!    law on the estimated joint value, along the direction the estimated joint lets the handle
//!    move), and stop when the model says it is there.
//! 3. **Done**, with the reason: the bound was met (and the target reached), a limit (the hand
//!    could not move, or the exploration budget ran out), or a fault (the handle slipped: the
//!    hand moves but the held body does not).
//!
//! # Policies
//! - [`Policy::Active`] chooses, every [`InteractParams::segment_m`] of hand travel, the
//!   candidate direction with the largest expected joint motion per unit hand motion under the
//!   current belief: `Σₖ P(k) |tₖ · d|` over the prismatic and revolute hypotheses, `tₖ` being the
//!   direction in which hypothesis `k` lets the handle move (the prismatic axis; the tangent of
//!   the circle about the revolute axis). The information a frame adds about an axis grows with
//!   the joint motion it shows, and motion across the hypotheses' admissible directions is what
//!   the filters can tell apart; hand travel the joint does not allow informs nothing. The sign
//!   continues the current direction, so the range explored keeps growing (a range, not a path
//!   back and forth, pins an axis down), and turns back at a limit.
//! - [`Policy::Random`] draws a uniformly random direction every segment (the baseline).
//!
//! Everything is in one frame (the caller's: the camera frame of the estimator's reference),
//! metres, radians and seconds. No allocation, no clock: time enters as `t_secs`.

use nalgebra::Vector3;

use crate::joints::{JointEstimate, JointKind};
use crate::math::{self, SplitMix64};

/// Parameters of [`Interaction`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InteractParams {
    /// Exploration stops when the selected joint's axis orientation standard deviation is below
    /// this (rad; paper 004: 5°).
    pub axis_std_bound_rad: f64,
    /// ... and, for a revolute joint, its axis position standard deviation below this (m; paper
    /// 004: 5 cm).
    pub point_std_bound_m: f64,
    /// The selected type must be at least this probable before the bound counts.
    pub min_type_probability: f64,
    /// The bound must hold, with the same type, this long before the drive starts (s; the hand
    /// holds still meanwhile): the filters' probabilities can swing right after a change.
    pub confirm_secs: f64,
    /// Hand speed while exploring (m/s).
    pub explore_speed_m_s: f64,
    /// Hand travel between two choices of direction (m).
    pub segment_m: f64,
    /// Exploration gives up (stopped on "limit") after this much hand travel (m).
    pub max_explore_travel_m: f64,
    /// Drive: hand speed per unit of handle distance to the target (1/s).
    pub drive_gain_per_s: f64,
    /// Drive: top hand speed (m/s).
    pub max_drive_speed_m_s: f64,
    /// Drive: the target is reached when the estimated revolute value is within this (rad).
    pub value_tol_rad: f64,
    /// ... or the estimated prismatic value within this (m).
    pub value_tol_m: f64,
    /// Drive gives up (stopped on "limit") after this many seconds.
    pub max_drive_secs: f64,
    /// Slip check window: hand displacement (m) over which the held body must be seen to follow.
    pub slip_window_m: f64,
    /// How far (m) the hand may get from where it took the handle before the held body is
    /// found at all: the estimator finds a part only once it has moved from rest (paper 004:
    /// features 2 cm off their body's prediction). Beyond it, nothing was seen to follow the
    /// hand: a slip.
    pub discovery_travel_m: f64,
    /// The held body "follows" when its estimated handle point moved at least this fraction of
    /// the hand's displacement over the window.
    pub slip_min_ratio: f64,
    /// A commanded segment that moves the hand less than this fraction of the commanded travel
    /// is blocked (a joint limit): the direction turns back.
    pub blocked_ratio: f64,
}

impl Default for InteractParams {
    fn default() -> Self {
        Self {
            axis_std_bound_rad: 5f64.to_radians(),
            point_std_bound_m: 0.05,
            min_type_probability: 0.9,
            confirm_secs: 0.5,
            explore_speed_m_s: 0.05,
            segment_m: 0.01,
            max_explore_travel_m: 0.6,
            drive_gain_per_s: 1.5,
            max_drive_speed_m_s: 0.06,
            value_tol_rad: 0.2f64.to_radians(),
            value_tol_m: 0.001,
            max_drive_secs: 20.0,
            slip_window_m: 0.04,
            discovery_travel_m: 0.15,
            slip_min_ratio: 0.3,
            blocked_ratio: 0.2,
        }
    }
}

/// How exploration chooses its directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// The largest expected joint motion under the current belief (module docs).
    Active,
    /// A uniformly random direction each segment, from this seed.
    Random {
        /// Seed of the directions.
        seed: u64,
    },
}

/// Joint values to drive to, one per type (the selected type's is used).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Revolute target (rad, from the rest position).
    pub revolute_rad: f64,
    /// Prismatic target (m, from the rest position).
    pub prismatic_m: f64,
}

impl Default for Target {
    /// Paper 004's experiment: a door to 45°, a drawer to 15 cm.
    fn default() -> Self {
        Self {
            revolute_rad: 45f64.to_radians(),
            prismatic_m: 0.15,
        }
    }
}

/// What the joint filters believe about the joint between the static scene and the held body.
#[derive(Debug, Clone, PartialEq)]
pub struct JointBelief {
    /// `[rigid, prismatic, revolute, disconnected]`.
    pub probabilities: [f64; 4],
    /// The prismatic filter's estimate.
    pub prismatic: JointEstimate,
    /// The revolute filter's estimate.
    pub revolute: JointEstimate,
}

impl JointBelief {
    /// The most probable type and its probability.
    #[must_use]
    pub fn selected(&self) -> (JointKind, f64) {
        let mut best = (JointKind::ALL[0], self.probabilities[0]);
        for (k, p) in JointKind::ALL.iter().zip(self.probabilities) {
            if p > best.1 {
                best = (*k, p);
            }
        }
        best
    }

    fn estimate(&self, kind: JointKind) -> Option<&JointEstimate> {
        match kind {
            JointKind::Prismatic => Some(&self.prismatic),
            JointKind::Revolute => Some(&self.revolute),
            _ => None,
        }
    }
}

/// Why the interaction ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The uncertainty bound was met (and the drive then ended at the target).
    Uncertainty,
    /// A limit: the exploration budget ran out, or the drive could not move or timed out.
    Limit,
    /// A fault, with what went wrong.
    Fault(Fault),
}

impl StopReason {
    /// `"uncertainty"`, `"limit"` or `"fault"` (the `stopped_on` of `interaction.json`).
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Uncertainty => "uncertainty",
            Self::Limit => "limit",
            Self::Fault(_) => "fault",
        }
    }
}

/// What went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The hand moved but the held body did not follow (the grasp slipped).
    Slip,
    /// An input was not finite.
    NonFinite,
}

/// The phase of an interaction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Moving the joint to learn it.
    Explore,
    /// Driving the joint to the target with the model (entered at `since_secs`).
    Drive {
        /// The selected joint type.
        kind: JointKind,
        /// When the bound was met (s).
        since_secs: f64,
    },
    /// Stopped; the hand is commanded to rest.
    Done(StopReason),
}

/// One frame's input.
#[derive(Debug, Clone, PartialEq)]
pub struct Input<'a> {
    /// Frame time (s).
    pub t_secs: f64,
    /// The hand (the grasped handle) position (m).
    pub hand: Vector3<f64>,
    /// The estimated position of the grasp point carried by the held body's estimated motion
    /// (`None` while no moving body has been found).
    pub held_point: Option<Vector3<f64>>,
    /// The joint belief (`None` while no moving body has been found).
    pub belief: Option<&'a JointBelief>,
}

/// The interaction controller; see the module docs.
#[derive(Debug, Clone)]
pub struct Interaction {
    params: InteractParams,
    policy: Policy,
    target: Target,
    phase: Phase,
    rng: SplitMix64,
    /// The current exploration direction (unit).
    direction: Vector3<f64>,
    /// Hand position where the current segment started, and the segment's commanded travel.
    segment_start: Vector3<f64>,
    segment_commanded_m: f64,
    last_hand: Option<Vector3<f64>>,
    last_t: Option<f64>,
    /// Total hand travel while exploring (m).
    explore_travel_m: f64,
    /// Slip window: the held point and the hand at its start.
    window_held: Option<Vector3<f64>>,
    window_hand: Vector3<f64>,
    /// Where the hand took the handle.
    start_hand: Vector3<f64>,
    /// Drive: the speed commanded last frame (m/s) and how long the hand has not followed (s).
    drive_commanded_m_s: f64,
    drive_blocked_secs: f64,
    /// Since when the bound has held, and for which type.
    bound_since: Option<(JointKind, f64)>,
    /// Times the drive went back to exploring because the model changed its type.
    reexplorations: usize,
}

impl Interaction {
    /// A controller that starts exploring along `initial_direction` (e.g. away from the
    /// surface the handle is on: the pull that opens both a drawer and a door), with the hand at
    /// `hand`.
    #[must_use]
    pub fn new(
        params: InteractParams,
        policy: Policy,
        target: Target,
        initial_direction: Vector3<f64>,
        hand: Vector3<f64>,
    ) -> Self {
        let direction = initial_direction
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::z);
        let seed = match policy {
            Policy::Active => 0,
            Policy::Random { seed } => seed,
        };
        Self {
            params,
            policy,
            target,
            phase: Phase::Explore,
            rng: SplitMix64::new(seed),
            direction,
            segment_start: hand,
            segment_commanded_m: 0.0,
            last_hand: None,
            last_t: None,
            explore_travel_m: 0.0,
            window_held: None,
            window_hand: hand,
            start_hand: hand,
            drive_commanded_m_s: 0.0,
            drive_blocked_secs: 0.0,
            bound_since: None,
            reexplorations: 0,
        }
    }

    /// The current phase.
    #[must_use]
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Hand travel while exploring so far (m).
    #[must_use]
    pub fn explore_travel_m(&self) -> f64 {
        self.explore_travel_m
    }

    /// How many times the drive went back to exploring because the model's selected type
    /// changed under it.
    #[must_use]
    pub fn reexplorations(&self) -> usize {
        self.reexplorations
    }

    /// Stops the interaction (e.g. on an arm fault reported by the driver).
    pub fn abort(&mut self, reason: StopReason) {
        if !matches!(self.phase, Phase::Done(_)) {
            self.phase = Phase::Done(reason);
        }
    }

    /// One frame: updates the phase from `input` and returns the hand velocity to command (m/s;
    /// zero once done).
    pub fn step(&mut self, input: &Input<'_>) -> Vector3<f64> {
        if matches!(self.phase, Phase::Done(_)) {
            return Vector3::zeros();
        }
        let finite = input.t_secs.is_finite()
            && input.hand.iter().all(|x| x.is_finite())
            && input
                .held_point
                .is_none_or(|p| p.iter().all(|x| x.is_finite()));
        if !finite {
            self.phase = Phase::Done(StopReason::Fault(Fault::NonFinite));
            return Vector3::zeros();
        }
        let dt = self.last_t.map_or(0.0, |t| (input.t_secs - t).max(0.0));
        let moved = self.last_hand.map_or(0.0, |h| (input.hand - h).norm());
        self.last_t = Some(input.t_secs);
        self.last_hand = Some(input.hand);
        if self.slipped(input) {
            self.phase = Phase::Done(StopReason::Fault(Fault::Slip));
            return Vector3::zeros();
        }
        match self.phase {
            Phase::Explore => self.explore(input, moved, dt),
            Phase::Drive { kind, since_secs } => self.drive(input, kind, since_secs, moved, dt),
            Phase::Done(_) => Vector3::zeros(),
        }
    }

    /// The slip check over windows of hand displacement: each time the hand is
    /// [`InteractParams::slip_window_m`] from where the window began, the held point must have
    /// followed. The window is a displacement, not a path length: back-and-forth jitter of a
    /// hand that goes nowhere moves the part too little for the estimator to see, and is no
    /// evidence of a slip.
    fn slipped(&mut self, input: &Input<'_>) -> bool {
        let p = &self.params;
        if input.held_point.is_none() {
            return (input.hand - self.start_hand).norm() > p.discovery_travel_m;
        }
        if self.window_held.is_none() {
            self.window_held = input.held_point;
            self.window_hand = input.hand;
            return false;
        }
        if (input.hand - self.window_hand).norm() < p.slip_window_m {
            return false;
        }
        let (Some(start), Some(now)) = (self.window_held, input.held_point) else {
            return false;
        };
        let followed = (now - start).norm();
        let slipped = followed < p.slip_min_ratio * (input.hand - self.window_hand).norm();
        self.window_held = input.held_point;
        self.window_hand = input.hand;
        slipped
    }

    fn bound_met(&self, belief: &JointBelief) -> Option<JointKind> {
        let p = &self.params;
        let (kind, prob) = belief.selected();
        let e = belief.estimate(kind)?;
        if prob < p.min_type_probability || !e.initialized {
            return None;
        }
        let axis_ok = e
            .axis_std_deg()
            .is_some_and(|s| s.to_radians() <= p.axis_std_bound_rad);
        let point_ok = kind == JointKind::Prismatic
            || e.point_std_m().is_some_and(|s| s <= p.point_std_bound_m);
        (axis_ok && point_ok).then_some(kind)
    }

    fn explore(&mut self, input: &Input<'_>, moved: f64, dt: f64) -> Vector3<f64> {
        self.explore_travel_m += moved;
        let met = input.belief.and_then(|b| self.bound_met(b));
        self.bound_since = match (met, self.bound_since) {
            (Some(kind), Some((k, since))) if k == kind => Some((k, since)),
            (Some(kind), _) => Some((kind, input.t_secs)),
            (None, _) => None,
        };
        if let Some((kind, since)) = self.bound_since {
            if input.t_secs - since >= self.params.confirm_secs {
                self.phase = Phase::Drive {
                    kind,
                    since_secs: input.t_secs,
                };
                self.drive_commanded_m_s = 0.0;
                self.drive_blocked_secs = 0.0;
                return self.drive(input, kind, input.t_secs, 0.0, 0.0);
            }
        }
        if self.explore_travel_m > self.params.max_explore_travel_m {
            self.phase = Phase::Done(StopReason::Limit);
            return Vector3::zeros();
        }
        if self.bound_since.is_some() {
            // Confirming costs no motion: the hand holds still (a wrong type that looked right
            // at rest is caught by the drive, which goes back to exploring when the model
            // changes its mind).
            return Vector3::zeros();
        }
        self.segment_commanded_m += self.params.explore_speed_m_s * dt;
        let travelled = (input.hand - self.segment_start).norm();
        if self.segment_commanded_m >= self.params.segment_m {
            let blocked = travelled < self.params.blocked_ratio * self.segment_commanded_m;
            self.direction = self.next_direction(input, blocked);
            self.segment_start = input.hand;
            self.segment_commanded_m = 0.0;
        }
        self.direction * self.params.explore_speed_m_s
    }

    fn next_direction(&mut self, input: &Input<'_>, blocked: bool) -> Vector3<f64> {
        match self.policy {
            Policy::Random { .. } => self.random_direction(),
            Policy::Active => {
                let Some(belief) = input.belief else {
                    // No body yet: keep pulling, turn back from a limit.
                    return if blocked {
                        -self.direction
                    } else {
                        self.direction
                    };
                };
                let mut best = (f64::NEG_INFINITY, self.direction);
                let candidates = [
                    admissible(JointKind::Prismatic, belief, &input.hand),
                    admissible(JointKind::Revolute, belief, &input.hand),
                    Some(self.direction),
                ];
                for d in candidates.into_iter().flatten() {
                    let score = expected_motion(belief, &input.hand, &d);
                    if score > best.0 {
                        best = (score, d);
                    }
                }
                let mut d = best.1;
                // The sign of the current direction: the explored range keeps growing.
                if d.dot(&self.direction) < 0.0 {
                    d = -d;
                }
                // Blocked (a limit, or a direction the joint barely allows) and no better
                // direction than the one that was blocked: turn back.
                if blocked && d.dot(&self.direction) > 0.9 {
                    d = -self.direction;
                }
                d
            }
        }
    }

    fn random_direction(&mut self) -> Vector3<f64> {
        // Uniform on the sphere: z uniform in [-1, 1], azimuth uniform.
        let z = 2.0 * self.rng.unit() - 1.0;
        let a = 2.0 * core::f64::consts::PI * self.rng.unit();
        let r = math::sqrt((1.0 - z * z).max(0.0));
        Vector3::new(r * math::cos(a), r * math::sin(a), z)
    }

    fn drive(
        &mut self,
        input: &Input<'_>,
        kind: JointKind,
        since_secs: f64,
        moved: f64,
        dt: f64,
    ) -> Vector3<f64> {
        let p = self.params;
        // The model changed its mind about the type: explore again (the motion so far counts).
        if let Some(b) = input.belief {
            let (now, prob) = b.selected();
            if now != kind && prob >= p.min_type_probability {
                self.phase = Phase::Explore;
                self.bound_since = None;
                self.reexplorations += 1;
                self.segment_start = input.hand;
                self.segment_commanded_m = 0.0;
                return self.direction * p.explore_speed_m_s;
            }
        }
        // The hand did not follow last frame's command (a limit before the target): one second
        // of that stops the drive.
        let followed = moved >= p.blocked_ratio * self.drive_commanded_m_s * dt;
        self.drive_blocked_secs = if followed {
            0.0
        } else {
            self.drive_blocked_secs + dt
        };
        if self.drive_blocked_secs > 1.0 {
            self.phase = Phase::Done(StopReason::Limit);
            return Vector3::zeros();
        }
        let Some(e) = input.belief.and_then(|b| b.estimate(kind)) else {
            return Vector3::zeros();
        };
        if input.t_secs - since_secs > p.max_drive_secs {
            self.phase = Phase::Done(StopReason::Limit);
            return Vector3::zeros();
        }
        let (goal, tol) = match kind {
            JointKind::Revolute => (self.target.revolute_rad, p.value_tol_rad),
            _ => (self.target.prismatic_m, p.value_tol_m),
        };
        let error = goal - e.value;
        if error.abs() <= tol {
            self.phase = Phase::Done(StopReason::Uncertainty);
            return Vector3::zeros();
        }
        let Some((t, lever)) = motion_direction(kind, e, &input.hand) else {
            self.phase = Phase::Done(StopReason::Limit);
            return Vector3::zeros();
        };
        // The handle distance to the target along the joint (m), then a capped proportional
        // speed; the direction is the one that increases the joint value.
        let distance = error * lever;
        let speed = (p.drive_gain_per_s * distance.abs()).min(p.max_drive_speed_m_s);
        self.drive_commanded_m_s = speed;
        t * (speed * error.signum())
    }
}

/// The unit direction in which hypothesis `kind` lets the handle at `hand` move, increasing the
/// joint value, and the handle travel per unit of joint value (1 for prismatic, the radius for
/// revolute); `None` without an axis (or on the axis).
#[must_use]
pub fn motion_direction(
    kind: JointKind,
    e: &JointEstimate,
    hand: &Vector3<f64>,
) -> Option<(Vector3<f64>, f64)> {
    let axis = e.axis?;
    match kind {
        JointKind::Prismatic => Some((axis, 1.0)),
        JointKind::Revolute => {
            let r = hand - e.point?;
            let t = axis.cross(&r);
            let lever = t.norm();
            (lever > 1e-6).then(|| (t / lever, lever))
        }
        _ => None,
    }
}

fn admissible(kind: JointKind, belief: &JointBelief, hand: &Vector3<f64>) -> Option<Vector3<f64>> {
    let e = belief.estimate(kind)?;
    if !e.initialized {
        return None;
    }
    motion_direction(kind, e, hand).map(|(t, _)| t)
}

/// Expected joint motion per unit hand motion along unit `d`: `Σₖ P(k) |tₖ · d|` over the
/// prismatic and revolute hypotheses with an axis (module docs).
#[must_use]
pub fn expected_motion(belief: &JointBelief, hand: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    [(JointKind::Prismatic, 1), (JointKind::Revolute, 2)]
        .iter()
        .filter_map(|&(kind, i)| {
            admissible(kind, belief, hand).map(|t| belief.probabilities[i] * t.dot(d).abs())
        })
        .sum()
}

/// Of the moving bodies' estimated displacements, the one that carries the grasp point (at
/// `grasped_at` when the hand took the handle) closest to where the hand is now: the held body.
/// `bodies` yields `(id, displacement)`; `None` when it yields nothing.
#[must_use]
pub fn held_body(
    grasped_at: &Vector3<f64>,
    hand: &Vector3<f64>,
    bodies: impl Iterator<Item = (usize, crate::se3::Se3)>,
) -> Option<(usize, Vector3<f64>)> {
    let mut best: Option<(f64, usize, Vector3<f64>)> = None;
    for (id, pose) in bodies {
        let p = pose * *grasped_at;
        let d = (p - hand).norm();
        if best.is_none_or(|(b, _, _)| d < b) {
            best = Some((d, id, p));
        }
    }
    best.map(|(_, id, p)| (id, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix3};

    /// An estimate of `kind` with this axis (and point), isotropic axis and point deviations.
    fn estimate(
        kind: JointKind,
        axis: Vector3<f64>,
        point: Option<Vector3<f64>>,
        axis_std_rad: f64,
        point_std_m: f64,
        value: f64,
    ) -> JointEstimate {
        let a = axis.try_normalize(1e-12).unwrap();
        let b0 = a
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::y());
        let b1 = a.cross(&b0);
        let mut point_cov = Matrix3::identity() * point_std_m * point_std_m;
        point_cov -= a * a.transpose() * point_std_m * point_std_m;
        JointEstimate {
            kind,
            axis: Some(a),
            axis_cov: Some((Matrix2::identity() * axis_std_rad * axis_std_rad, [b0, b1])),
            point,
            point_cov: point.map(|_| point_cov),
            value,
            value_std: 0.001,
            rate: 0.0,
            initialized: true,
        }
    }

    /// A drawer along `axis` from `rest` and a perfect observer whose uncertainty shrinks with
    /// the range of motion seen (as a filter's does): the loop must explore, meet the bound,
    /// drive to the target and stop there.
    fn drawer_loop(policy: Policy) -> (Interaction, f64, f64) {
        let axis = Vector3::new(0.3, -1.0, 0.1).try_normalize(1e-12).unwrap();
        let rest = Vector3::new(0.1, 0.2, 1.0);
        let params = InteractParams::default();
        let target = Target::default();
        let mut ctl = Interaction::new(params, policy, target, -Vector3::z(), rest);
        let (mut q, dt) = (0.0f64, 1.0 / 30.0);
        let mut range = (0.0f64, 0.0f64);
        let mut path = 0.0;
        for k in 0..3000 {
            let hand = rest + axis * q;
            range = (range.0.min(q), range.1.max(q));
            let seen = (range.1 - range.0).max(1e-4);
            let belief = JointBelief {
                probabilities: if seen > 0.005 {
                    [0.0, 0.99, 0.01, 0.0]
                } else {
                    [0.25; 4]
                },
                prismatic: estimate(JointKind::Prismatic, axis, None, 0.002 / seen, 0.0, q),
                revolute: estimate(
                    JointKind::Revolute,
                    Vector3::z(),
                    Some(rest + Vector3::x()),
                    1.0,
                    1.0,
                    0.0,
                ),
            };
            let v = ctl.step(&Input {
                t_secs: f64::from(k) * dt,
                hand,
                held_point: Some(hand),
                belief: Some(&belief),
            });
            if matches!(ctl.phase(), Phase::Done(_)) {
                break;
            }
            // The drawer moves along its axis only, within [0, 0.3] m.
            let dq = v.dot(&axis) * dt;
            let q1 = (q + dq).clamp(0.0, 0.3);
            if matches!(ctl.phase(), Phase::Explore) {
                path += (q1 - q).abs();
            }
            q = q1;
        }
        (ctl, q, path)
    }

    #[test]
    fn active_exploration_meets_the_bound_then_drives_to_the_target() {
        let (ctl, q, path) = drawer_loop(Policy::Active);
        assert_eq!(ctl.phase(), Phase::Done(StopReason::Uncertainty));
        assert!((q - 0.15).abs() <= 0.0011, "final {q}");
        // The bound (5°) is met once 0.002 / range < 5°: 2.3 cm of range.
        assert!(path < 0.05, "explored {path} m");
    }

    #[test]
    fn random_exploration_moves_more_than_active() {
        let (_, _, active) = drawer_loop(Policy::Active);
        let mean_random: f64 = (1..=10)
            .map(|seed| drawer_loop(Policy::Random { seed }).2)
            .sum::<f64>()
            / 10.0;
        assert!(
            mean_random > active,
            "random {mean_random} m, active {active} m"
        );
    }

    /// A controller with the default parameters, the hand at the origin, pulling along +x.
    fn pulling_x(policy: Policy) -> Interaction {
        Interaction::new(
            InteractParams::default(),
            policy,
            Target::default(),
            Vector3::x(),
            Vector3::zeros(),
        )
    }

    #[test]
    fn a_hand_that_moves_alone_is_a_slip() {
        let mut ctl = pulling_x(Policy::Active);
        let still = Vector3::new(0.0, 0.0, 1.0);
        for k in 0..200 {
            let hand = Vector3::x() * (0.002 * f64::from(k));
            ctl.step(&Input {
                t_secs: f64::from(k) / 30.0,
                hand,
                held_point: Some(still),
                belief: None,
            });
            if let Phase::Done(r) = ctl.phase() {
                assert_eq!(r, StopReason::Fault(Fault::Slip));
                assert!(hand.x <= 0.05, "slip seen only after {} m", hand.x);
                return;
            }
        }
        panic!("the slip was not detected");
    }

    #[test]
    fn a_hand_jittering_in_place_is_not_a_slip() {
        // Back and forth by ±1 cm for 10 s (2 m of path): too little motion for an estimator to
        // see the part follow, and no evidence of a slip.
        let mut ctl = pulling_x(Policy::Active);
        let still = Vector3::new(0.0, 0.0, 1.0);
        for k in 0..300 {
            let phase = f64::from(k) * 0.5;
            let hand = Vector3::x() * (0.01 * phase.sin());
            ctl.step(&Input {
                t_secs: f64::from(k) / 30.0,
                hand,
                held_point: Some(still),
                belief: None,
            });
            assert_ne!(
                ctl.phase(),
                Phase::Done(StopReason::Fault(Fault::Slip)),
                "frame {k}"
            );
        }
    }

    #[test]
    fn no_body_found_while_the_hand_moves_is_a_slip() {
        let mut ctl = pulling_x(Policy::Active);
        let mut stopped = None;
        for k in 0..300 {
            ctl.step(&Input {
                t_secs: f64::from(k) / 30.0,
                hand: Vector3::x() * (0.002 * f64::from(k)),
                held_point: None,
                belief: None,
            });
            if let Phase::Done(r) = ctl.phase() {
                stopped = Some(r);
                break;
            }
        }
        assert_eq!(stopped, Some(StopReason::Fault(Fault::Slip)));
    }

    #[test]
    fn non_finite_input_stops_with_a_fault_and_commands_rest() {
        let mut ctl = pulling_x(Policy::Active);
        let v = ctl.step(&Input {
            t_secs: 0.0,
            hand: Vector3::new(f64::NAN, 0.0, 0.0),
            held_point: None,
            belief: None,
        });
        assert_eq!(v, Vector3::zeros());
        assert_eq!(
            ctl.phase(),
            Phase::Done(StopReason::Fault(Fault::NonFinite))
        );
    }

    #[test]
    fn the_revolute_tangent_is_orthogonal_to_axis_and_lever() {
        let e = estimate(
            JointKind::Revolute,
            Vector3::z(),
            Some(Vector3::new(1.0, 0.0, 0.0)),
            0.01,
            0.01,
            0.0,
        );
        let hand = Vector3::new(1.0, 0.5, 0.3);
        let (t, lever) = motion_direction(JointKind::Revolute, &e, &hand).unwrap();
        assert!((lever - 0.5).abs() < 1e-12);
        assert!(t.dot(&Vector3::z()).abs() < 1e-12);
        assert!(t.dot(&Vector3::y()).abs() < 1e-12);
        // Counter-clockwise about +z at +y of the axis: towards -x.
        assert!((t.x + 1.0).abs() < 1e-12);
    }

    #[test]
    fn random_directions_are_unit_and_repeat_with_the_seed() {
        let mut a = pulling_x(Policy::Random { seed: 7 });
        let mut b = a.clone();
        for _ in 0..100 {
            let (da, db) = (a.random_direction(), b.random_direction());
            assert!((da.norm() - 1.0).abs() < 1e-12);
            assert_eq!(da, db);
        }
    }
}
