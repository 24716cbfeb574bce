//! What the controller returns every cycle, and the warnings it raises.

use std::fmt;

use crate::eval::{ConstraintRef, Kind};
use crate::nlp::SolveStats;
use crate::problems::assembly::RowOrigin;
use crate::program::Program;

use super::StuckCause;
use crate::spline::{CubicSpline, SplineError, hermite};

/// The short path to execute: knots at absolute times with positions and velocities.
#[derive(Debug, Clone, Default)]
pub struct ShortPath {
    /// Knot times [s] (absolute, the first is the cycle's time).
    pub times: Vec<f64>,
    /// Joint positions, `times.len() × joints`, row-major.
    pub positions: Vec<f64>,
    /// Joint velocities, same layout.
    pub velocities: Vec<f64>,
}

impl ShortPath {
    /// Number of knots.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether the path has no knots.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Samples the path at absolute time `t` by cubic Hermite interpolation between knots;
    /// before the first knot it gives the first, after the last it holds the last at rest.
    /// Writes `q` and `qdot` (length = joints). Never produces NaN for finite knots.
    pub fn sample(&self, t: f64, q: &mut [f64], qdot: &mut [f64]) {
        let n = q.len();
        let k = self.times.len();
        if k == 0 || n == 0 || self.positions.len() < k * n {
            return;
        }
        if t.is_nan() || t <= self.times[0] {
            q.copy_from_slice(&self.positions[..n]);
            qdot.copy_from_slice(&self.velocities[..n]);
            return;
        }
        if t >= self.times[k - 1] {
            q.copy_from_slice(&self.positions[(k - 1) * n..k * n]);
            qdot.fill(0.0);
            return;
        }
        let i = self.times.partition_point(|&s| s <= t).saturating_sub(1).min(k - 2);
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let h = (t1 - t0).max(1e-12);
        for j in 0..n {
            let (p0, p1) = (self.positions[i * n + j], self.positions[(i + 1) * n + j]);
            let (v0, v1) = (self.velocities[i * n + j], self.velocities[(i + 1) * n + j]);
            (q[j], qdot[j], _) = hermite(p0, v0, p1, v1, h, t - t0);
        }
    }
}

/// An event of the program emitted on a phase transition, e.g. `close(panda.tcp)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EmittedEvent {
    /// The program phase whose waypoint was reached.
    pub phase: usize,
    /// Index of the event in that phase's `events`.
    pub event: usize,
}

impl EmittedEvent {
    /// The event in `program` (the controller's): its typed kind and frames (`None` for
    /// another program that lacks it).
    pub fn get<'a>(&self, program: &'a Program) -> Option<&'a crate::program::Event> {
        program.phases.get(self.phase)?.events.get(self.event)
    }
}

/// Something the controller did or noticed that the host should know about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Warning {
    /// The waypoint problem did not find a feasible solution; `worst` is its most violated
    /// row block (a constraint, or an object's mode tie).
    WaypointInfeasible { worst: Option<RowOrigin>, violation: f64 },
    /// The short path violates a running constraint at some step.
    ShortPathInfeasible { constraint: ConstraintRef, violation: f64 },
    /// A sub-problem failed numerically; the previous solution is kept.
    SolverFailure { problem: SubProblem },
    /// A sub-problem ran out of its share of the cycle's time budget.
    OutOfTime { problem: SubProblem },
    /// A sub-problem's share of the budget did not hold even one iteration: it ran one anyway
    /// (so the controller still makes progress), and the budget is overrun.
    BudgetTooSmall { problem: SubProblem },
    /// An object was not seen this cycle; its last seen pose is used.
    ObjectNotSeen { object: usize },
    /// The waypoint of this phase was missed; it is re-targeted.
    Retarget { phase: usize },
    /// Backtracked from one program phase to another: a running constraint broke, or the
    /// phase was stuck (no feasible plan, or no progress).
    Backtrack { from: usize, to: usize, cause: StuckCause },
    /// The controller gave up on a phase: it is stuck and backtracking did not help. The robot
    /// holds (a phase given up for an infeasible plan resumes when the plan is feasible again).
    GaveUp { phase: usize, cause: StuckCause },
    /// The time to the waypoint kept growing (it runs away); the timing is frozen so the
    /// robot commits to arriving, and the waypoint is checked every cycle until then.
    Stalled { phase: usize },
    /// No usable plan: executing the rest of the last short path, then holding.
    Holding,
    /// The timing gives this phase the longest duration allowed (option `tau_max` [s]): its
    /// timing optimum is longer, so the plan is slower than optimal there.
    DurationCapped { phase: usize, tau_max: f64 },
}

/// The three sub-problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubProblem {
    Waypoints,
    Timing,
    ShortPath,
}

impl fmt::Display for SubProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SubProblem::Waypoints => "waypoint problem",
            SubProblem::Timing => "timing problem",
            SubProblem::ShortPath => "short-path problem",
        })
    }
}

impl Warning {
    /// A message naming phases, constraints and their source locations.
    pub fn describe(&self, program: &Program) -> String {
        let phase = |p: usize| program.phases.get(p).map_or("?", |ph| ph.name.as_str()).to_string();
        let constraint = |c: ConstraintRef| c.describe(program);
        match *self {
            Warning::WaypointInfeasible { worst: Some(RowOrigin::Constraint(c)), violation } => format!(
                "waypoint problem infeasible: phase {}, {} {}, violation {violation:.3}",
                phase(c.phase),
                if c.kind == Kind::Waypoint { "waypoint" } else { "running" },
                constraint(c)
            ),
            Warning::WaypointInfeasible { worst: Some(RowOrigin::Tie { object }), violation } => format!(
                "waypoint problem infeasible: the mode of `{}` cannot be tied to its previous one, violation {violation:.3}",
                program.objects.get(object).map_or("?", |o| o.name.as_str())
            ),
            Warning::WaypointInfeasible { worst: Some(RowOrigin::Cost { .. }) | None, violation } => {
                format!("waypoint problem infeasible, violation {violation:.3}")
            }
            Warning::ShortPathInfeasible { constraint: c, violation } => format!(
                "short path violates running constraint {} of phase {}, violation {violation:.3}",
                constraint(c),
                phase(c.phase)
            ),
            Warning::SolverFailure { problem } => {
                format!("{problem} failed numerically; keeping the previous solution")
            }
            Warning::OutOfTime { problem } => format!("{problem} ran out of time; using its best iterate"),
            Warning::BudgetTooSmall { problem } => format!(
                "the cycle budget's share of the {problem} does not hold one iteration; running one anyway (raise the budget)"
            ),
            Warning::ObjectNotSeen { object } => format!(
                "object `{}` not seen; using its last seen pose",
                program.objects.get(object).map_or("?", |o| o.name.as_str())
            ),
            Warning::Retarget { phase: p } => format!("missed the waypoint of phase {}; re-targeting it", phase(p)),
            Warning::Backtrack { from, to, cause } => {
                format!("backtracking from phase {} to {}: {}", phase(from), phase(to), cause.describe(program, from))
            }
            Warning::GaveUp { phase: p, cause } => {
                format!("giving up on phase {} and holding: {}", phase(p), cause.describe(program, p))
            }
            Warning::Stalled { phase: p } => {
                format!("the waypoint of phase {} keeps running away; committing to the current timing", phase(p))
            }
            Warning::Holding => "no usable plan: finishing the last short path, then holding".to_string(),
            Warning::DurationCapped { phase: p, tau_max } => format!(
                "phase {} is timed at the longest duration allowed, tau_max = {tau_max} s: its optimum is longer (raise `tau_max` in `options`)",
                phase(p)
            ),
        }
    }
}

/// Statistics of one cycle.
#[derive(Debug, Clone, Copy, Default)]
pub struct CycleStats {
    pub waypoints: Option<SolveStats>,
    pub timing: Option<SolveStats>,
    pub short_path: Option<SolveStats>,
    /// Wall time of the whole cycle.
    pub time: std::time::Duration,
}

/// The controller's output of one cycle.
#[derive(Debug, Clone, Default)]
pub struct Command {
    /// The time of the observation [s].
    pub time: f64,
    /// The current virtual phase index (it keeps counting through a repeating skeleton).
    pub phase_index: usize,
    /// The current program phase.
    pub phase: usize,
    /// All phases done: the final waypoint is held.
    pub done: bool,
    /// Expected time until the last planned waypoint is reached [s] (for a repeating
    /// skeleton: the last of the lookahead).
    pub time_to_go: f64,
    /// The path to execute.
    pub path: ShortPath,
    /// The timing-optimal reference `ξ*` the short path tracks (the hold of the final
    /// waypoint once done; no pieces before the first timing solve).
    pub reference: Reference,
    /// The planned waypoints of the remaining phases (`durations.len() × joints`).
    pub waypoints: Vec<f64>,
    /// Time from one waypoint to the next, starting now [s].
    pub durations: Vec<f64>,
    /// Joint velocities at the waypoints (the last is zero).
    pub waypoint_velocities: Vec<f64>,
    /// The DOF estimates.
    pub dofs: Vec<f64>,
    /// Events of the phases whose waypoints were reached this cycle.
    pub events: Vec<EmittedEvent>,
    pub warnings: Vec<Warning>,
    /// Whether the command is the safe fallback (see [`Warning::Holding`]).
    pub holding: bool,
    /// The controller gave up on the current phase and holds (see [`Warning::GaveUp`]).
    pub gave_up: Option<StuckCause>,
    /// Phases progressed, backtracks and re-targets this cycle.
    pub progressed: usize,
    pub backtracks: usize,
    pub retargets: usize,
    pub stats: CycleStats,
}

/// The reference spline the controller tracks, with the absolute time of its `t = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    pub spline: CubicSpline,
    /// Absolute time [s] of the spline's `t = 0`.
    pub start: f64,
}

impl Default for Reference {
    fn default() -> Self {
        Self { spline: CubicSpline::new(0), start: 0.0 }
    }
}

impl Reference {
    /// `ξ*`, `ξ̇*` and `ξ̈*` at absolute time `t` [s]; `false` (nothing written) when there
    /// is no reference yet.
    ///
    /// # Errors
    /// A slice whose length is not the spline's dimension, or `t` NaN.
    pub fn eval(&self, t: f64, x: &mut [f64], xd: &mut [f64], xdd: &mut [f64]) -> Result<bool, SplineError> {
        if self.spline.pieces() == 0 {
            return Ok(false);
        }
        self.spline.eval(t - self.start, x, xd, xdd)?;
        Ok(true)
    }
}

impl Command {
    /// Samples the commanded reference at absolute time `t` (see [`ShortPath::sample`]).
    pub fn sample(&self, t: f64, q: &mut [f64], qdot: &mut [f64]) {
        self.path.sample(t, q, qdot);
    }
}
