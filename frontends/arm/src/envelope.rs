//! The safety envelope every command passes through on its way to an arm.
//!
//! A velocity request `r = (r_lin, r_ang)` becomes the command `v` closest to it (least squares,
//! linear and angular parts together) that satisfies, for the tool at `p` with previous command
//! `v_prev`:
//!
//! ```text
//!   workspace box  |v_i| h + v_i² / (2 b) <= d_i     (per axis, d_i the distance to the wall
//!                                                     v_i heads for, b = a_max / √3: the tool
//!                                                     can hold v for the horizon and still
//!                                                     stop before the wall; a tool already
//!                                                     outside may only move back)
//!   speed          |v_lin| <= v_max,  |v_ang| <= w_max
//!   acceleration   |v_lin - v_prev,lin| <= a_max dt,  |v_ang - v_prev,ang| <= alpha_max dt
//!   force          if |f| > f_max:  f · v_lin >= 0   (f: external force on the tool; only
//!                                                     motion that does not push further into
//!                                                     what pushes back, i.e. away or along)
//! ```
//!
//! `h` is [`EnvelopeLimits::horizon_secs`] (how long a command may act), `dt` is
//! [`EnvelopeLimits::period_secs`] (the control period). This is a small second-order cone
//! program (a QP with two-norm constraints), solved with clarabel when the request is not
//! already inside: a request that satisfies every constraint is passed on unchanged. A request
//! faster than the speed limit is first scaled down along its direction (as a robot's speed
//! slider does), which also keeps the solver's numbers tame for huge requests.
//!
//! A pose request (straight line to a target) keeps its orientation; its target position is
//! clamped to the box, then (if the force limit is exceeded) moved to the closest point of the
//! box that does not lie further into the force, `f · (x - p) >= 0` (a QP); its speed and
//! acceleration are clamped to the limits. (The straight line from a tool inside the box to a
//! target inside it stays inside: the box is convex.)
//!
//! Non-finite requests or states, and requests for which no command satisfies the constraints
//! (e.g. the arm cannot slow down within the acceleration limit before it would leave the box)
//! are refused: the caller stops the arm instead. Every command that leaves the envelope has
//! been checked against the constraints above with the tolerances [`SPEED_TOL`] and [`POS_TOL_M`]
//! after the solver ran; one that fails the check is refused, never sent.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use nalgebra::Vector3;

use crate::{ArmState, CartesianVelocity, Command};

/// Tolerance (m/s, rad/s) of the velocity constraints in the final check of an emitted command.
pub const SPEED_TOL: f64 = 1e-9;
/// Tolerance (m) of the position constraints in the final check of an emitted pose target.
pub const POS_TOL_M: f64 = 1e-9;
/// The QP is solved with radii and box bounds shrunk by this fraction of the speed limits (or
/// of the box's size), so that the solver's own tolerance lands inside the exact constraints.
const QP_MARGIN: f64 = 1e-7;
/// Smallest box extent (m) per axis accepted by [`EnvelopeLimits::validate`].
pub const MIN_BOX_EXTENT_M: f64 = 1e-3;

/// The limits of the envelope. All fields must be finite and positive, `box_min_m < box_max_m`
/// by at least [`MIN_BOX_EXTENT_M`] per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeLimits {
    /// Lower corner of the workspace box for the tool centre point (m, base frame).
    pub box_min_m: [f64; 3],
    /// Upper corner of the workspace box (m, base frame).
    pub box_max_m: [f64; 3],
    /// Linear speed limit (m/s). Default 0.25.
    pub max_speed_m_s: f64,
    /// Angular speed limit (rad/s). Default 0.5.
    pub max_angular_speed_rad_s: f64,
    /// Linear acceleration limit between consecutive commands (m/s²). Default 1.0.
    pub max_accel_m_s2: f64,
    /// Angular acceleration limit (rad/s²). Default 2.0.
    pub max_angular_accel_rad_s2: f64,
    /// Force limit (N) above which only motion that does not push into the force is allowed.
    /// Default 30.
    pub max_force_n: f64,
    /// The control period (s), for the acceleration limit. Default 1/30 (camera rate).
    pub period_secs: f64,
    /// How long a velocity command may act (s), for the box. Default 0.1: set it to at least
    /// the control period, and to the watchdog timeout for a box that holds until the watchdog
    /// stops the arm.
    pub horizon_secs: f64,
}

impl EnvelopeLimits {
    /// Limits with this box and the documented defaults.
    #[must_use]
    pub fn with_box(box_min_m: [f64; 3], box_max_m: [f64; 3]) -> Self {
        Self {
            box_min_m,
            box_max_m,
            max_speed_m_s: 0.25,
            max_angular_speed_rad_s: 0.5,
            max_accel_m_s2: 1.0,
            max_angular_accel_rad_s2: 2.0,
            max_force_n: 30.0,
            period_secs: 1.0 / 30.0,
            horizon_secs: 0.1,
        }
    }

    /// Checks the limits.
    ///
    /// # Errors
    /// [`EnvelopeError::InvalidLimit`] naming the field, [`EnvelopeError::EmptyBox`].
    pub fn validate(&self) -> Result<(), EnvelopeError> {
        let positive = [
            ("max_speed_m_s", self.max_speed_m_s),
            ("max_angular_speed_rad_s", self.max_angular_speed_rad_s),
            ("max_accel_m_s2", self.max_accel_m_s2),
            ("max_angular_accel_rad_s2", self.max_angular_accel_rad_s2),
            ("max_force_n", self.max_force_n),
            ("period_secs", self.period_secs),
            ("horizon_secs", self.horizon_secs),
        ];
        for (field, value) in positive {
            // Upper bound: keeps every number the solver sees far from overflow.
            if !(value.is_finite() && value > 0.0 && value < 1e6) {
                return Err(EnvelopeError::InvalidLimit { field, value });
            }
        }
        for axis in 0..3 {
            let (lo, hi) = (self.box_min_m[axis], self.box_max_m[axis]);
            for (field, value) in [("box_min_m", lo), ("box_max_m", hi)] {
                if !(value.is_finite() && value.abs() < 1e6) {
                    return Err(EnvelopeError::InvalidLimit { field, value });
                }
            }
            // Both are finite here.
            if hi - lo < MIN_BOX_EXTENT_M {
                return Err(EnvelopeError::EmptyBox { axis, lo, hi });
            }
        }
        Ok(())
    }
}

/// Invalid envelope limits.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EnvelopeError {
    /// A limit is not finite, not positive or absurdly large.
    #[error("envelope limit {field} = {value} must be finite, positive and below 1e6")]
    InvalidLimit {
        /// The field of [`EnvelopeLimits`].
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The box is empty or thinner than [`MIN_BOX_EXTENT_M`] along an axis.
    #[error(
        "envelope box axis {axis}: [{lo}, {hi}] is empty or thinner than {MIN_BOX_EXTENT_M} m"
    )]
    EmptyBox {
        /// 0, 1, 2 for x, y, z.
        axis: usize,
        /// `box_min_m[axis]`.
        lo: f64,
        /// `box_max_m[axis]`.
        hi: f64,
    },
}

/// Why the envelope refused a command (the caller stops the arm instead).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Refusal {
    /// A component of the command is NaN or infinite.
    #[error("command refused: {0} is not finite")]
    NonFiniteCommand(&'static str),
    /// A pose command's speed or acceleration is not positive.
    #[error("command refused: {field} = {value} must be positive")]
    NotPositive {
        /// `speed_m_s` or `accel_m_s2`.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The arm's state is not finite, so the envelope cannot be evaluated.
    #[error("command refused: the arm's {0} is not finite")]
    NonFiniteState(&'static str),
    /// No command satisfies the constraints (e.g. the arm cannot slow down in time).
    #[error("command refused: no command within the envelope ({0})")]
    Infeasible(String),
    /// The solver's answer failed the final check (never sent).
    #[error("command refused: the solver's command violates the envelope ({0})")]
    CheckFailed(&'static str),
}

/// The safety envelope: limits plus the previous command (for the acceleration limit).
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    limits: EnvelopeLimits,
    /// The previous velocity command; `None` after a pose command or at start (the arm's
    /// measured velocity is the reference then).
    previous: Option<CartesianVelocity>,
}

/// Euclidean norm without overflow for huge finite components.
fn safe_norm(v: &Vector3<f64>) -> f64 {
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * (v / m).norm()
}

/// `v` scaled along its direction to at most `max` long.
fn cap_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = safe_norm(&v);
    if n > max {
        let m = v.amax();
        (v / m) * (max / (n / m))
    } else {
        v
    }
}

/// The fastest speed (m/s) toward a wall `d` m ahead from which the arm, after holding it for
/// the horizon `h`, can still stop before the wall braking at `a` (m/s²): the `v` with
/// `v h + v² / (2 a) = d`, written without cancellation for small `d`.
fn stopping_speed(d: f64, h: f64, a: f64) -> f64 {
    2.0 * d / ((h * h + 2.0 * d / a).sqrt() + h)
}

/// The per-axis bounds of `v_lin` that keep the tool in the box: towards each wall at most the
/// speed from which it can stop before it ([`stopping_speed`], braking at `a_max / √3` per
/// axis, so that braking on all three axes at once fits the acceleration limit); outside the
/// box, not further out. Capped at twice the speed limit (the speed limit binds before that).
///
/// The bound falls no faster than braking does: a tool that obeyed it last period can obey it
/// now within the acceleration limit, so closing in on a wall never makes the request
/// infeasible.
fn box_bounds(l: &EnvelopeLimits, p: &Vector3<f64>) -> ([f64; 3], [f64; 3]) {
    let cap = 2.0 * l.max_speed_m_s;
    let brake = l.max_accel_m_s2 / 3f64.sqrt();
    let reach = |d: f64| stopping_speed(d.max(0.0), l.horizon_secs, brake).min(cap);
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for i in 0..3 {
        lo[i] = -reach(p[i] - l.box_min_m[i]);
        hi[i] = reach(l.box_max_m[i] - p[i]);
    }
    (lo, hi)
}

/// Unit direction of the force when it exceeds the limit.
fn force_direction(l: &EnvelopeLimits, state: &ArmState) -> Result<Option<Vector3<f64>>, Refusal> {
    let Some(w) = state.wrench else {
        return Ok(None);
    };
    if !w.force.iter().all(|x| x.is_finite()) {
        return Err(Refusal::NonFiniteState("force"));
    }
    let n = safe_norm(&w.force);
    if n <= l.max_force_n {
        return Ok(None);
    }
    let m = w.force.amax();
    Ok((w.force / m).try_normalize(0.0))
}

/// Which velocity constraint `v` violates (with the tolerance `tol`), if any.
fn velocity_violation(
    l: &EnvelopeLimits,
    bounds: &([f64; 3], [f64; 3]),
    force_dir: Option<&Vector3<f64>>,
    previous: &CartesianVelocity,
    v: &CartesianVelocity,
    tol: f64,
) -> Option<&'static str> {
    if !v.is_finite() {
        return Some("not finite");
    }
    for i in 0..3 {
        if v.linear[i] < bounds.0[i] - tol || v.linear[i] > bounds.1[i] + tol {
            return Some("workspace box");
        }
    }
    if v.linear.norm() > l.max_speed_m_s + tol {
        return Some("linear speed");
    }
    if v.angular.norm() > l.max_angular_speed_rad_s + tol {
        return Some("angular speed");
    }
    if (v.linear - previous.linear).norm() > l.max_accel_m_s2 * l.period_secs + tol {
        return Some("linear acceleration");
    }
    if (v.angular - previous.angular).norm() > l.max_angular_accel_rad_s2 * l.period_secs + tol {
        return Some("angular acceleration");
    }
    if let Some(n) = force_dir {
        if n.dot(&v.linear) < -tol {
            return Some("force limit");
        }
    }
    None
}

fn solver_settings() -> Result<clarabel::solver::DefaultSettings<f64>, Refusal> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .map_err(|e| Refusal::Infeasible(format!("solver settings: {e}")))
}

/// Solves `min |x - target|^2` subject to `a x <= b` (rows `a_rows` with `n_nonneg` rows of
/// the nonnegative cone first, then the second-order cones `soc` sizes).
fn solve_qp<const N: usize>(
    target: &[f64; N],
    a_rows: &[[f64; N]],
    b: &[f64],
    n_nonneg: usize,
    soc: &[usize],
) -> Result<[f64; N], Refusal> {
    let p = CscMatrix::identity(N);
    let q: Vec<f64> = target.iter().map(|t| -t).collect();
    let a = CscMatrix::from(a_rows.iter());
    let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(1 + soc.len());
    if n_nonneg > 0 {
        cones.push(NonnegativeConeT(n_nonneg));
    }
    cones.extend(soc.iter().map(|&k| SecondOrderConeT(k)));
    let mut solver = DefaultSolver::new(&p, &q, &a, b, &cones, solver_settings()?)
        .map_err(|e| Refusal::Infeasible(format!("solver setup: {e}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved => {
            let mut x = [0.0; N];
            for (xi, s) in x.iter_mut().zip(&solver.solution.x) {
                *xi = *s;
            }
            Ok(x)
        }
        status => Err(Refusal::Infeasible(format!("solver status {status:?}"))),
    }
}

impl Envelope {
    /// An envelope with these limits; the first command's acceleration is measured from the
    /// arm's measured velocity.
    ///
    /// # Errors
    /// As [`EnvelopeLimits::validate`].
    pub fn new(limits: EnvelopeLimits) -> Result<Self, EnvelopeError> {
        limits.validate()?;
        Ok(Self {
            limits,
            previous: None,
        })
    }

    /// The limits.
    #[must_use]
    pub fn limits(&self) -> &EnvelopeLimits {
        &self.limits
    }

    /// Forgets the previous command: the next one's acceleration is measured from the arm's
    /// measured velocity. Call it when a command was not delivered.
    pub fn reset(&mut self) {
        self.previous = None;
    }

    /// The command to send for `request` with the arm in `state`: the request itself when it
    /// is inside the envelope, the closest command inside it otherwise. [`Command::Stop`] is
    /// always allowed. The envelope remembers the emitted command (the next one's acceleration
    /// is measured from it); after a refusal it remembers a stop.
    ///
    /// # Errors
    /// A [`Refusal`]: the caller must stop the arm instead.
    pub fn filter(&mut self, state: &ArmState, request: &Command) -> Result<Command, Refusal> {
        let out = match request {
            Command::Stop => Ok(Command::Stop),
            Command::Velocity(v) => self.filter_velocity(state, v).map(Command::Velocity),
            Command::Pose {
                base_from_tool,
                speed_m_s,
                accel_m_s2,
            } => self.filter_pose(state, base_from_tool, *speed_m_s, *accel_m_s2),
        };
        self.previous = match &out {
            Ok(Command::Velocity(v)) => Some(*v),
            Ok(Command::Pose { .. }) => None,
            Ok(Command::Stop) | Err(_) => Some(CartesianVelocity::ZERO),
        };
        out
    }

    fn filter_velocity(
        &self,
        state: &ArmState,
        request: &CartesianVelocity,
    ) -> Result<CartesianVelocity, Refusal> {
        let l = &self.limits;
        if !request.linear.iter().all(|x| x.is_finite()) {
            return Err(Refusal::NonFiniteCommand("linear velocity"));
        }
        if !request.angular.iter().all(|x| x.is_finite()) {
            return Err(Refusal::NonFiniteCommand("angular velocity"));
        }
        let p = state.base_from_tool.translation;
        if !p.iter().all(|x| x.is_finite()) {
            return Err(Refusal::NonFiniteState("tool position"));
        }
        let previous = match self.previous {
            Some(v) => v,
            None if state.velocity.is_finite() => CartesianVelocity {
                // A measured velocity beyond the limits is taken at the limit: the acceleration
                // constraint then still leaves room to slow down.
                linear: cap_norm(state.velocity.linear, l.max_speed_m_s),
                angular: cap_norm(state.velocity.angular, l.max_angular_speed_rad_s),
            },
            None => return Err(Refusal::NonFiniteState("tool velocity")),
        };
        let force_dir = force_direction(l, state)?;
        let bounds = box_bounds(l, &p);
        let scaled = CartesianVelocity {
            linear: cap_norm(request.linear, l.max_speed_m_s),
            angular: cap_norm(request.angular, l.max_angular_speed_rad_s),
        };
        if velocity_violation(l, &bounds, force_dir.as_ref(), &previous, &scaled, 0.0).is_none() {
            return Ok(scaled);
        }

        // x = [v_lin; v_ang]; constraints a x + s = b, s in the cones.
        let mut rows: Vec<[f64; 6]> = Vec::with_capacity(23);
        let mut b: Vec<f64> = Vec::with_capacity(23);
        let margin = QP_MARGIN * l.max_speed_m_s;
        for i in 0..3 {
            let mut row = [0.0; 6];
            row[i] = 1.0;
            rows.push(row);
            b.push((bounds.1[i] - margin).max(0.0));
            row[i] = -1.0;
            rows.push(row);
            b.push((-bounds.0[i] - margin).max(0.0));
        }
        if let Some(n) = force_dir {
            rows.push([-n.x, -n.y, -n.z, 0.0, 0.0, 0.0]);
            b.push(0.0);
        }
        let n_nonneg = rows.len();
        // Second-order cones (t, y) with t >= |y|: t = b0 (row of zeros), y = b - a x.
        // Each radius shrunk by the margin of its speed limit (absolute, as the box bounds': a
        // small acceleration ball beside a large request gets the solver's absolute error),
        // never by more than half.
        let angular_margin = QP_MARGIN * l.max_angular_speed_rad_s;
        let mut cone = |radius: f64, margin: f64, offset: usize, center: &Vector3<f64>| {
            rows.push([0.0; 6]);
            b.push((radius - margin).max(0.5 * radius));
            for k in 0..3 {
                let mut row = [0.0; 6];
                row[offset + k] = -1.0;
                rows.push(row);
                b.push(-center[k]);
            }
        };
        let zero = Vector3::zeros();
        cone(l.max_speed_m_s, margin, 0, &zero);
        cone(l.max_angular_speed_rad_s, angular_margin, 3, &zero);
        cone(
            l.max_accel_m_s2 * l.period_secs,
            margin,
            0,
            &previous.linear,
        );
        cone(
            l.max_angular_accel_rad_s2 * l.period_secs,
            angular_margin,
            3,
            &previous.angular,
        );
        let target = [
            scaled.linear.x,
            scaled.linear.y,
            scaled.linear.z,
            scaled.angular.x,
            scaled.angular.y,
            scaled.angular.z,
        ];
        let x = solve_qp(&target, &rows, &b, n_nonneg, &[4, 4, 4, 4])?;
        let v = CartesianVelocity {
            linear: Vector3::new(x[0], x[1], x[2]),
            angular: Vector3::new(x[3], x[4], x[5]),
        };
        match velocity_violation(l, &bounds, force_dir.as_ref(), &previous, &v, SPEED_TOL) {
            None => Ok(v),
            Some(what) => Err(Refusal::CheckFailed(what)),
        }
    }

    fn filter_pose(
        &self,
        state: &ArmState,
        base_from_tool: &kinematics_core::se3::Se3,
        speed_m_s: f64,
        accel_m_s2: f64,
    ) -> Result<Command, Refusal> {
        let l = &self.limits;
        if !base_from_tool.is_finite() {
            return Err(Refusal::NonFiniteCommand("target pose"));
        }
        for (field, value) in [("speed_m_s", speed_m_s), ("accel_m_s2", accel_m_s2)] {
            if value.is_nan() {
                return Err(Refusal::NonFiniteCommand(field));
            }
            if value <= 0.0 {
                return Err(Refusal::NotPositive { field, value });
            }
        }
        let p = state.base_from_tool.translation;
        if !p.iter().all(|x| x.is_finite()) {
            return Err(Refusal::NonFiniteState("tool position"));
        }
        let force_dir = force_direction(l, state)?;
        let t = base_from_tool.translation;
        let clamped = Vector3::from_fn(|i, _| t[i].clamp(l.box_min_m[i], l.box_max_m[i]));
        let violates = |x: &Vector3<f64>, tol: f64| -> Option<&'static str> {
            if !x.iter().all(|c| c.is_finite()) {
                return Some("not finite");
            }
            for i in 0..3 {
                if x[i] < l.box_min_m[i] - tol || x[i] > l.box_max_m[i] + tol {
                    return Some("workspace box");
                }
            }
            match force_dir {
                Some(n) if n.dot(&(x - p)) < -tol => Some("force limit"),
                _ => None,
            }
        };
        let target = if violates(&clamped, 0.0).is_none() {
            clamped
        } else {
            let Some(n) = force_dir else {
                return Err(Refusal::CheckFailed("workspace box"));
            };
            let mut rows: Vec<[f64; 3]> = Vec::with_capacity(7);
            let mut b = Vec::with_capacity(7);
            for i in 0..3 {
                let margin = QP_MARGIN * (l.box_max_m[i] - l.box_min_m[i]);
                let mut row = [0.0; 3];
                row[i] = 1.0;
                rows.push(row);
                b.push(l.box_max_m[i] - margin);
                row[i] = -1.0;
                rows.push(row);
                b.push(-l.box_min_m[i] - margin);
            }
            // n · (x - p) >= 0; empty with the box only when the tool is outside it.
            rows.push([-n.x, -n.y, -n.z]);
            b.push(-n.dot(&p));
            let x = solve_qp(&[clamped.x, clamped.y, clamped.z], &rows, &b, 7, &[])?;
            let x = Vector3::new(x[0], x[1], x[2]);
            if let Some(what) = violates(&x, POS_TOL_M) {
                return Err(Refusal::CheckFailed(what));
            }
            x
        };
        Ok(Command::Pose {
            base_from_tool: kinematics_core::se3::Se3::new(base_from_tool.rotation, target),
            speed_m_s: speed_m_s.min(l.max_speed_m_s),
            accel_m_s2: accel_m_s2.min(l.max_accel_m_s2),
        })
    }
}
