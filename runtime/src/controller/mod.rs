//! The SECMPC controller: Algorithm 1 of the paper over a compiled program.
//!
//! Every [`Controller::cycle`]:
//! 1. *time shift*: `τ_κ −= δ` with δ the time since the last cycle;
//! 2. *the phase logic* ([`phases`], one state machine: facts → a pure decision → one place
//!    that applies it): progress when the waypoint constraints of phase κ hold within θ̂ on the
//!    measured state (or, once due, anywhere on the measured motion since the last cycle — a
//!    Hermite curve through the two observations, against the objects interpolated between
//!    their two sensed poses), checked from the cycle nearest the planned arrival
//!    (`τ_κ ≤ δ/2`), and every cycle once the phase chases a moving waypoint, is overdue or
//!    stalled; re-target a waypoint due and missed (`τ_κ ← τ_init`);
//! 3. *backtracking*: to the phase's restart target (default κ − 1) when a running constraint
//!    is violated beyond θ̄, or when the phase is stuck (no feasible plan for a while, or no
//!    progress for several times its planned duration); after a few stuck attempts, or with
//!    nowhere to go back to, the controller *gives up* and holds ([`Command::gave_up`]); when
//!    done, a final waypoint that no longer holds re-opens the last phase;
//! 4. *filter*: the start state is the old reference ξ*(T), pulled to within `r` of the
//!    measured configuration;
//! 5. the *waypoint problem* for the remaining phases (warm-started). Its motion cost starts
//!    from the configuration where the current phase began — the reached waypoint, or the
//!    state at a backtrack or re-target — rather than from the moving current state: so the
//!    waypoints of two unperturbed cycles are identical (the paper's Property 1 needs fixed
//!    waypoints; a redundant arm would otherwise drift in its null space as it moves), while
//!    the current state enters through the timing and the short path;
//! 6. the *timing problem* unless `τ_κ ≤ ε` (the cutoff) or the phase stalls: when τ_κ grew
//!    instead of shrinking for [`Settings::stall_time`] in a row (the waypoint runs away as fast as it is
//!    approached), the timing is frozen so the robot commits to an arrival time, and the
//!    waypoint is checked every cycle from then on — the phase completes as soon as it holds,
//!    and is re-targeted if it still does not hold when the committed time runs out;
//! 7. the *short path* tracking ξ* under the running constraints.
//!
//! When a sub-problem fails the controller keeps the last usable result; with nothing usable
//! it finishes the last short path and holds. An infeasible waypoint solution is never
//! executed: only a solution whose leading waypoints are feasible is a plan (the near phases
//! run while a far one is reported infeasible); without one the last plan is kept for
//! [`PhaseRules::hold_after`], then the robot holds. Bad observations are rejected before any
//! state changes.
//!
//! # Real-time
//! Every problem of every window (one *template* per window composition) is built in
//! [`Controller::new`]; after the first cycle, [`Controller::cycle`] allocates nothing
//! (barring deep shape penetration, see `distance`) and is bounded by the iteration limits and
//! the optional time budget.

mod command;
mod phases;
mod prediction;

use std::time::{Duration, Instant};

pub use command::{Command, CycleStats, EmittedEvent, Reference, ShortPath, SubProblem, Warning};
pub use phases::{PhaseRules, StuckCause};
pub use prediction::PredictionSettings;

use phases::{PhaseState, Transition};
use prediction::ObjectMotion;

use crate::eval::{ConstraintRef, Evaluator, Kind, State, Violation, initial_dofs};
use crate::nlp::{self, NlpError, Solver, Status};
use crate::problems::short_path::{PHASES_AHEAD, ShortPathInputs, ShortPathProblem};
use crate::problems::timing::{Limit, TimingError, TimingSettings, TimingSolver};
use crate::problems::waypoints::{BuildError, RowId, RowOrigin, VarId, WaypointProblem, WaypointWeights};
use crate::program::{DofLayout, Pose, Program};
use crate::sequence::Sequence;
use crate::spline::{CubicSpline, hermite};

/// Every tunable of the controller (the program's `options` give α, the horizon and step,
/// ε, θ̂, θ̄, r, the cost weights, τ_init and the lookahead).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// NLP settings of the waypoint problem.
    pub waypoint_nlp: nlp::Settings,
    /// NLP settings of the short-path problem.
    pub short_path_nlp: nlp::Settings,
    /// Timing-problem settings (α is taken from the program).
    pub timing: TimingSettings,
    /// A waypoint solution counts as feasible when its largest constraint violation (scaled
    /// units) is at most this. Default 1e-3.
    pub feasibility_tol: f64,
    /// How long the time to the waypoint grows in a row before the timing is frozen [s].
    /// Default 0.3 (ten cycles at `secmpc run`'s 30 ms), in time so that it means the same
    /// at any cycle rate.
    pub stall_time: f64,
    /// A cycle "grows" the time to the waypoint when the re-optimised τ_κ exceeds its
    /// shifted value by more than this fraction of the elapsed time (the reference's 0.8).
    pub stall_factor: f64,
    /// A waypoint that is due is also checked on the motion since the last cycle: the cubic
    /// Hermite curve through the last and the current measured `(q, q̇)`, at this many
    /// interior points (0: the current state only). A waypoint passed at speed v between two
    /// observations δ apart is otherwise seen up to v·δ/2 away. Default 8.
    pub passage_samples: usize,
    /// Optional wall-time budget of one cycle, shared by the sub-problems by deadlines
    /// (waypoints until 50 %, timing until 65 %, short path until 95 % of it); each returns its
    /// best iterate when its time is spent, and stops before an iteration it has no time for.
    /// A budget shorter than one iteration still runs one per sub-problem (and warns).
    pub cycle_budget: Option<Duration>,
    /// Capacity of the warning list (warnings beyond it are dropped). Default 32.
    pub max_warnings: usize,
    /// Iteration limit of the waypoint problem in the first cycle, which starts cold (every
    /// waypoint at the current configuration). Default 500.
    pub first_cycle_iterations: usize,
    /// Newton steps of a *warm* waypoint solve: one of the same phase as the last cycle's,
    /// which left a feasible plan (within `feasibility_tol`), converged or at its step limit. Its
    /// solution is then a warm start of a problem that moved only by a cycle's motion and
    /// sensing, and a few steps restore feasibility and carry the optimisation on from where
    /// the last cycle left it (a real-time iteration: the steps of successive cycles add up
    /// to one solve that follows the moving problem). A warm solve that is not feasible after
    /// them goes on up to `waypoint_nlp.max_iterations`, so infeasibility is judged only on
    /// full solves; after an infeasible, failed or timed-out solve the next one is full. At
    /// least 1; default 3 (with 2, `push`'s `rand_target_turned` seed 6 took 6–9 backtracks, not
    /// 3, or failed).
    pub warm_iterations: usize,
    /// Newton steps of a *warm* short-path solve: one of the same template as the last
    /// cycle's, which left a feasible path (within `feasibility_tol`), converged or at its step
    /// limit. The path moved on by a cycle and the reference and the measurements by a cycle's
    /// change, so one Newton step from the shifted path carries the solve on (push.seq:
    /// projected gradient 1–3 at the start, 0.02–0.08 after one step,
    /// ~3·10⁻⁷ after two). As for the waypoints ([`Settings::warm_iterations`]), one still
    /// above `feasibility_tol` after its steps goes on up to `short_path_nlp.max_iterations`.
    /// At least 1; default 1.
    pub short_path_warm_iterations: usize,
    /// When a phase is stuck, and how often it is retried before the controller holds.
    pub phase_rules: PhaseRules,
    /// How free objects that move (a target on a conveyor) are predicted to where they will
    /// be when the current waypoint is reached.
    pub prediction: PredictionSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            waypoint_nlp: nlp::Settings {
                max_iterations: 60,
                gradient_tolerance: 1e-5,
                constraint_tolerance: 1e-5,
                // Waypoint constraints are in metres and the costs in rad²: a penalty of this
                // order keeps the optimum a minimum of the augmented Lagrangian from the start,
                // and a cold first solve takes 2-3 multiplier updates instead of 5-8.
                mu_init: 1e4,
                // The constraints' curvature times their multipliers is large against the
                // costs' (a redundant arm's null space is held only by small weights), so
                // Gauss-Newton converges linearly; the secant estimate restores Newton speed.
                secant: true,
                ..nlp::Settings::default()
            },
            short_path_nlp: nlp::Settings {
                max_iterations: 30,
                gradient_tolerance: 1e-5,
                constraint_tolerance: 1e-5,
                // Tracking and smoothness are quadratic: an undamped first step is exact.
                damping_init: 1e-9,
                // As for the waypoints: a template switch starts the duals cold, and from
                // μ = 1 the penalty needs 5-9 multiplier updates to reach the running
                // constraints' scale.
                mu_init: 1e3,
                ..nlp::Settings::default()
            },
            timing: TimingSettings::default(),
            feasibility_tol: 1e-3,
            stall_time: 0.3,
            stall_factor: 0.8,
            passage_samples: 8,
            cycle_budget: None,
            max_warnings: 32,
            first_cycle_iterations: 500,
            warm_iterations: 3,
            short_path_warm_iterations: 1,
            phase_rules: PhaseRules::default(),
            prediction: PredictionSettings::default(),
        }
    }
}

/// A solve that may be *warm*: with `cap = Some(c)`, `run(budget, c)` first takes at most `c`
/// Newton steps, and goes on with the rest of `limit` within `rest()` of the budget only
/// when it ended on that cap with a violation above `feasibility_tol` (so infeasibility is
/// judged on full solves only); without a cap it is `run(budget, limit)`. The statistics are
/// of the whole solve.
fn warm_solve(
    cap: Option<usize>,
    limit: usize,
    feasibility_tol: f64,
    budget: Option<Duration>,
    rest: impl Fn() -> Option<Duration>,
    mut run: impl FnMut(Option<Duration>, usize) -> Option<nlp::SolveStats>,
) -> Option<nlp::SolveStats> {
    let Some(cap) = cap.filter(|&c| c < limit) else {
        return run(budget, limit);
    };
    let first = run(budget, cap)?;
    if first.status != Status::MaxIterations || is_feasible(&first, feasibility_tol) {
        return Some(first);
    }
    let more = run(rest(), limit - cap)?;
    Some(nlp::SolveStats {
        iterations: first.iterations + more.iterations,
        outer_iterations: first.outer_iterations + more.outer_iterations,
        evaluations: first.evaluations + more.evaluations,
        time: first.time + more.time,
        ..more
    })
}

/// Whether a solve ended feasible: its violation within `feasibility_tol`, and no numerical
/// failure.
fn is_feasible(stats: &nlp::SolveStats, feasibility_tol: f64) -> bool {
    stats.max_violation <= feasibility_tol && stats.status != Status::NumericalFailure
}

/// Whether a solve leaves an iterate that the next cycle's solve of the same problem carries
/// on warm, with its few Newton steps ([`warm_solve`]): a feasible one that converged or
/// stopped at its step limit. After an infeasible, failed or timed-out solve the next one is
/// full.
fn continues_warm(stats: &nlp::SolveStats, feasibility_tol: f64) -> bool {
    matches!(stats.status, Status::Converged | Status::MaxIterations) && is_feasible(stats, feasibility_tol)
}

/// What is left of `budget` since `start`, at least 1 ns (so a spent budget still allows a
/// solve's first step); `None` without a budget.
fn time_left(budget: Option<Duration>, start: Instant) -> Option<Duration> {
    budget.map(|b| b.saturating_sub(start.elapsed()).max(Duration::from_nanos(1)))
}

/// The measured state of one cycle.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Time [s], non-decreasing across cycles.
    pub time: f64,
    /// Joint positions, in program order.
    pub q: &'a [f64],
    /// Joint velocities.
    pub qdot: &'a [f64],
    /// Every object of the program in program order ([`Program::objects`]; resolve names
    /// once with [`Program::object_index`]), with its sensed pose, or `None` when it is not
    /// seen this cycle.
    pub objects: &'a [Option<Pose>],
}

/// A controller that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error("the program has no phases")]
    NoPhases,
    #[error("the program has no robot joints")]
    NoJoints,
    #[error(transparent)]
    Program(#[from] crate::program::InvalidProgram),
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(transparent)]
    Nlp(#[from] NlpError),
    #[error(transparent)]
    Timing(#[from] TimingError),
    #[error(transparent)]
    Eval(#[from] crate::eval::StateError),
    #[error(transparent)]
    Graph(#[from] crate::feature::TapeError),
    #[error("invalid setting: {0}")]
    Setting(&'static str),
}

/// A bad observation; the controller is left exactly as it was.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CycleError {
    #[error("observation time {time} is before the last one, {last}")]
    TimeWentBackwards { time: f64, last: f64 },
    #[error("the observation time is not finite")]
    TimeNotFinite,
    #[error("{what}: expected {expected} values, got {got}")]
    Dimension { what: &'static str, expected: usize, got: usize },
    #[error("{what} contains a value that is not finite")]
    NotFinite { what: &'static str },
    #[error("object #{object} has never been seen")]
    NeverSeen { object: usize },
}

/// The prebuilt problems of one window composition.
#[derive(Debug)]
struct Template {
    start: usize,
    wp: WaypointProblem,
    wp_solver: Solver,
    wp_x: Vec<f64>,
    /// Function values and Jacobian of the waypoint problem, for reports.
    wp_values: Vec<f64>,
    wp_jac: Vec<f64>,
    sp: ShortPathProblem,
    sp_solver: Solver,
    sp_x: Vec<f64>,
    sp_values: Vec<f64>,
    sp_jac: Vec<f64>,
}

/// The SECMPC controller.
#[derive(Debug)]
pub struct Controller {
    program: Program,
    settings: Settings,
    seq: Sequence,
    dof_layout: DofLayout,
    n: usize,
    templates: Vec<Template>,
    timing: TimingSolver,
    checks: Evaluator,
    // State.
    kappa: usize,
    done: bool,
    started: bool,
    /// Time of the last cycle [s].
    last_time: f64,
    /// Time of the latest observation since the last cycle, its own or one in between
    /// ([`Controller::observe`]) [s]; no later one in between may be older. (A cycle only
    /// has to be no older than the last cycle, so a host whose clock rounds differently for
    /// the two calls is not refused.)
    last_observed: f64,
    /// The current waypoint's violation at the configuration the timing goes to
    /// (`timed_first`), on the objects of the last cycle (relative); computed by the first
    /// observation in between that sees an object moved, and reset by every cycle.
    planned_violation: Option<f64>,
    /// An observation since the last cycle has shown the plan missing the current waypoint
    /// ([`Controller::plan_stale`]).
    plan_stale: bool,
    /// The first waypoint as the timing last saw it, and the virtual phase it belongs to.
    timed_first: Vec<f64>,
    timed_kappa: usize,
    /// The last cycle's measured joints and velocities (for the passage check).
    last_q: Vec<f64>,
    last_qdot: Vec<f64>,
    passage_q: Vec<f64>,
    passage_qdot: Vec<f64>,
    /// The objects as sensed in the last cycle, and interpolated for the passage check.
    last_objects: Vec<Pose>,
    passage_objects: Vec<Pose>,
    active_template: Option<usize>,
    /// The virtual index of the last waypoint solve.
    solved_kappa: usize,
    /// Whether the last waypoint solve left a feasible plan ([`continues_warm`]): the next one
    /// of the same virtual index is warm (see [`Settings::warm_iterations`]).
    solved_continues: bool,
    /// The template whose last short-path solve left a feasible path ([`continues_warm`]): the
    /// next one of it is warm (see [`Settings::short_path_warm_iterations`]).
    short_path_warm: Option<usize>,
    dofs: Vec<f64>,
    objects: Vec<Pose>,
    seen: Vec<bool>,
    /// Velocity estimates of the objects, and the poses the waypoint problem plans with: the
    /// free objects where they will be at the current waypoint's planned arrival, or, if they
    /// hold still, at their held pose (`held`, see [`Controller::hold_still_objects`]).
    motion: ObjectMotion,
    predicted: Vec<Pose>,
    held: Vec<Pose>,
    /// The last waypoint solve aimed ahead of a moving target (see [`PhaseState::timed`]).
    intercept: bool,
    /// With an intercept, the velocity of the first window waypoint (per joint, per second
    /// of a later arrival) as the target moves on, and the arrival it was solved for (see
    /// [`Controller::estimate_first_motion`]); `None`: the waypoint is fixed.
    first_motion: Vec<f64>,
    first_motion_at: Option<f64>,
    /// A waypoint solution kept while the problem is probed (capacity of the largest).
    wp_saved: Vec<f64>,
    /// The reference spline and the absolute time of its t = 0.
    reference_start: f64,
    hold: CubicSpline,
    use_hold: bool,
    /// The current attempt at phase κ (see [`phases`]).
    phase_state: PhaseState,
    /// The phase left backwards last and how often, since the controller last got past it.
    stuck_at: Option<usize>,
    attempts: usize,
    /// The current phase's first waypoint when the attempt was first timed.
    entry_waypoint: Vec<f64>,
    /// Waypoints per program phase from the last accepted solve (warm starts); empty for a
    /// phase not planned yet in this run.
    phase_q: Vec<Vec<f64>>,
    /// Where the motion cost of the waypoint problem starts (see the module docs).
    anchor: Vec<f64>,
    // Buffers.
    x_ref: Vec<f64>,
    v_ref: Vec<f64>,
    /// The new reference's acceleration at the short path's start.
    a_ref: Vec<f64>,
    scratch_a: Vec<f64>,
    scratch_b: Vec<f64>,
    reference: Vec<f64>,
    active: Vec<Option<usize>>,
    waypoints_flat: Vec<f64>,
    /// Per window waypoint: passed at rest (see [`Controller::window_stops`]).
    stops: Vec<bool>,
    tau_scratch: Vec<f64>,
    vel_scratch: Vec<f64>,
    dual_scratch: Vec<f64>,
    prev_path: ShortPath,
    cmd: Command,
}

impl Controller {
    /// Builds every problem for a program.
    ///
    /// # Errors
    /// An invalid program (no phases, no joints, inconsistent data) or settings.
    pub fn new(program: &Program, settings: Settings) -> Result<Self, SetupError> {
        program.validate()?;
        if program.phases.is_empty() {
            return Err(SetupError::NoPhases);
        }
        let n = program.joints.len();
        if n == 0 {
            return Err(SetupError::NoJoints);
        }
        if !(settings.feasibility_tol > 0.0)
            || !(settings.stall_factor >= 0.0)
            || !(settings.stall_time > 0.0)
            || settings.max_warnings == 0
            || settings.warm_iterations == 0
            || settings.short_path_warm_iterations == 0
        {
            return Err(SetupError::Setting(
                "feasibility_tol > 0, stall_factor ≥ 0, stall_time > 0, max_warnings ≥ 1, warm_iterations ≥ 1, \
                 short_path_warm_iterations ≥ 1",
            ));
        }
        if !settings.prediction.is_valid() {
            return Err(SetupError::Setting(
                "prediction: window, significance, max_horizon, still_distance and still_angle ≥ 0 and finite",
            ));
        }
        if !settings.phase_rules.is_valid() {
            return Err(SetupError::Setting(
                "phase rules: stuck_factor ≥ 1, stuck_min, infeasible_patience, hold_after and reopen_after ≥ 0 and finite",
            ));
        }
        let seq = Sequence::new(program);
        let o = program.options;
        let weights = WaypointWeights { motion: o.motion_weight, home: o.home_weight, slide: o.slide_weight };
        let mut templates = Vec::with_capacity(seq.templates());
        let mut max_window = 1;
        for t in 0..seq.templates() {
            let start = seq.template_start(t);
            let wp = WaypointProblem::new(program, &seq, start, weights)?;
            let wp_solver = Solver::new(&wp, settings.waypoint_nlp.clone())?;
            let sp = ShortPathProblem::new(program, &seq, start, o.path_smoothness)?;
            let sp_solver = Solver::new(&sp, settings.short_path_nlp.clone())?;
            max_window = max_window.max(wp.waypoints());
            let (wv, sv) = (wp.var_ids().len(), sp.steps() * n);
            let (rows, nnz) = (nlp::Problem::dims(&wp).rows(), nlp::Problem::jacobian_structure(&wp).len());
            templates.push(Template {
                start,
                wp,
                wp_solver,
                wp_x: vec![0.0; wv],
                wp_values: vec![0.0; rows],
                wp_jac: vec![0.0; nnz],
                sp_values: vec![0.0; nlp::Problem::dims(&sp).rows()],
                sp_jac: vec![0.0; nlp::Problem::jacobian_structure(&sp).len()],
                sp,
                sp_solver,
                sp_x: vec![0.0; sv],
            });
        }
        // The joints' speed and acceleration limits bound the timing-optimal reference (eq. 17
        // with its limit constraints), unless the settings give limits of their own.
        let vmax =
            settings.timing.vmax.clone().or_else(|| program.joint_limit(|j| j.max_velocity).map(Limit::PerDimension));
        let amax = settings
            .timing
            .amax
            .clone()
            .or_else(|| program.joint_limit(|j| j.max_acceleration).map(Limit::PerDimension));
        let mut timing = TimingSolver::new(
            n,
            TimingSettings { alpha: o.alpha, tau_max: o.tau_max, vmax, amax, ..settings.timing.clone() },
        )?;
        timing.prepare(max_window)?;
        let steps = templates.iter().map(|t| t.sp.steps()).max().unwrap_or(1);
        let max_rows = templates.iter().map(|t| t.wp.row_ids().len()).max().unwrap_or(0);
        let dof_layout = program.dof_layout();
        let dof_len = dof_layout.len();
        let max_wp_vars = templates.iter().map(|t| t.wp_x.len()).max().unwrap_or(0);
        let mut cmd = Command {
            path: ShortPath {
                times: Vec::with_capacity(steps + 1),
                positions: Vec::with_capacity((steps + 1) * n),
                velocities: Vec::with_capacity((steps + 1) * n),
            },
            reference: Reference { spline: CubicSpline::with_capacity(n, max_window), start: 0.0 },
            waypoints: Vec::with_capacity(max_window * n),
            durations: Vec::with_capacity(max_window),
            waypoint_velocities: Vec::with_capacity(max_window * n),
            dofs: vec![0.0; dof_len],
            events: Vec::with_capacity(program.phases.iter().map(|p| p.events.len()).sum::<usize>() * 2 + 4),
            warnings: Vec::with_capacity(settings.max_warnings),
            ..Command::default()
        };
        cmd.path.times.clear();
        let prev_path = cmd.path.clone();
        Ok(Self {
            checks: Evaluator::new(program)?,
            seq,
            dof_layout,
            n,
            templates,
            timing,
            kappa: 0,
            done: false,
            started: false,
            last_time: f64::NEG_INFINITY,
            last_observed: f64::NEG_INFINITY,
            planned_violation: None,
            plan_stale: false,
            timed_first: Vec::with_capacity(n),
            timed_kappa: 0,
            last_q: vec![0.0; n],
            last_qdot: vec![0.0; n],
            passage_q: vec![0.0; n],
            passage_qdot: vec![0.0; n],
            last_objects: program.objects.iter().map(|o| o.initial_pose).collect(),
            passage_objects: program.objects.iter().map(|o| o.initial_pose).collect(),
            active_template: None,
            solved_kappa: 0,
            solved_continues: false,
            short_path_warm: None,
            dofs: vec![0.0; dof_len],
            objects: program.objects.iter().map(|o| o.initial_pose).collect(),
            seen: vec![false; program.objects.len()],
            motion: ObjectMotion::new(program, settings.prediction),
            predicted: program.objects.iter().map(|o| o.initial_pose).collect(),
            held: program.objects.iter().map(|o| o.initial_pose).collect(),
            intercept: false,
            first_motion: vec![0.0; n],
            first_motion_at: None,
            wp_saved: Vec::with_capacity(max_wp_vars),
            reference_start: 0.0,
            hold: CubicSpline::with_capacity(n, 1),
            use_hold: false,
            phase_state: PhaseState::new(0.0),
            stuck_at: None,
            attempts: 0,
            entry_waypoint: Vec::with_capacity(n),
            phase_q: vec![Vec::with_capacity(n); program.phases.len()],
            anchor: vec![0.0; n],
            x_ref: vec![0.0; n],
            v_ref: vec![0.0; n],
            a_ref: vec![0.0; n],
            scratch_a: vec![0.0; n],
            scratch_b: vec![0.0; n],
            reference: vec![0.0; steps * n],
            active: vec![None; steps],
            waypoints_flat: Vec::with_capacity(max_window * n),
            stops: Vec::with_capacity(max_window),
            tau_scratch: Vec::with_capacity(max_window + 1),
            vel_scratch: Vec::with_capacity((max_window + 1) * n),
            dual_scratch: Vec::with_capacity(max_rows),
            prev_path,
            cmd,
            program: program.clone(),
            settings,
        })
    }

    /// The program being executed.
    pub fn program(&self) -> &Program {
        &self.program
    }

    /// The current program phase.
    pub fn phase(&self) -> usize {
        self.seq.phase(self.kappa)
    }

    /// Whether all phases are done.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The last command.
    pub fn command(&self) -> &Command {
        &self.cmd
    }

    /// Runs one control cycle on a measured state.
    ///
    /// # Errors
    /// A bad observation (see [`CycleError`]); the controller's state is then unchanged.
    ///
    /// # Real-time
    /// After the first call, no allocation; bounded by iteration limits and the budget.
    pub fn cycle(&mut self, obs: &Observation<'_>) -> Result<&Command, CycleError> {
        self.validate(obs)?;
        let start = Instant::now();
        let t = obs.time;
        let delta = if self.started { t - self.last_time } else { 0.0 };
        self.cmd.warnings.clear();
        self.cmd.events.clear();
        self.cmd.progressed = 0;
        self.cmd.backtracks = 0;
        self.cmd.retargets = 0;
        self.cmd.holding = false;
        self.cmd.stats = CycleStats::default();
        self.update_objects(obs, delta);
        if !self.started {
            self.first_cycle(obs);
        }
        self.manage_phases(obs, delta);
        self.filter(obs, t);
        // Each sub-problem gets the time left until its deadline within the budget (waypoints
        // until 50 %, timing until 65 %, the short path until 95 %; the rest is the checks
        // and the command), so one that finishes early leaves its time to the next.
        let budget = self.settings.cycle_budget;
        let until = |f: f64| time_left(budget.map(|b| b.mul_f64(f)), start);
        if self.done {
            self.hold_final(t);
        } else {
            let accepted = self.solve_waypoints(obs, until(0.5));
            let state = &mut self.phase_state;
            if accepted {
                state.infeasible_since = None;
            } else if state.infeasible_since.is_none() {
                state.infeasible_since = Some(t);
            }
            // An infeasible plan is never executed: the last feasible one is kept for a
            // moment (a solve that needs another cycle), then the robot holds.
            let hold_after = self.settings.phase_rules.hold_after;
            if state.given_up.is_some() || state.infeasible_since.is_some_and(|s| t - s >= hold_after) {
                self.hold_here(t);
            } else if accepted {
                self.solve_timing(t, delta, until(0.65));
            }
        }
        self.solve_short_path(obs, t, until(0.95));
        self.fill_command(t);
        self.started = true;
        self.last_time = t;
        self.last_observed = t;
        self.planned_violation = None;
        self.plan_stale = false;
        self.last_q.copy_from_slice(obs.q);
        self.last_qdot.copy_from_slice(obs.qdot);
        self.cmd.stats.time = start.elapsed();
        Ok(&self.cmd)
    }

    /// Shows the controller a state measured between two cycles (a host that measures faster
    /// than it cycles, e.g. at every plant step). If the current phase's waypoint may be checked
    /// at the observation's time (once it is due, or at any time while the phase chases a moving
    /// waypoint, is overdue or stalled; see [`phases`]) and its constraints hold within θ̂ on
    /// this state and the sensed objects, the next cycle progresses — unless the next phase's
    /// running constraints are broken then — even if the waypoint has moved on by then: it was
    /// met. (The final waypoint is then done, and re-opened in that same cycle if it has moved
    /// beyond θ̄, as a done task always is.) Nothing else is taken from the observation;
    /// objects not seen count at their last pose. The first state on which the waypoint holds
    /// counts; later ones are not checked. Returns whether the waypoint has been met since the
    /// last cycle. An observation whose objects show the plan missing the waypoint makes
    /// [`Controller::plan_stale`] true.
    ///
    /// # Errors
    /// A bad observation (see [`CycleError`]), including one older than the last cycle or
    /// than the latest observation since; the controller's state is then unchanged.
    ///
    /// # Real-time
    /// No allocation; one forward kinematics and the phase's waypoint features, and, while an
    /// object differs from its pose at the last cycle and the plan is not yet stale, as much
    /// again at the planned waypoint (twice for the first such observation).
    pub fn observe(&mut self, obs: &Observation<'_>) -> Result<bool, CycleError> {
        self.validate(obs)?;
        if !self.started {
            return Ok(false);
        }
        if obs.time < self.last_observed {
            return Err(CycleError::TimeWentBackwards { time: obs.time, last: self.last_observed });
        }
        self.last_observed = obs.time;
        if self.done {
            return Ok(false);
        }
        let remaining = self.timing.first_remaining().map(|r| r - (obs.time - self.last_time));
        if phases::check_between(&self.phase_state, remaining, obs.time) {
            self.take_observed_objects(obs, false);
            let state = State { q: obs.q, qdot: obs.qdot, dofs: &self.dofs, objects: &self.passage_objects };
            let p = self.seq.phase(self.kappa);
            // A state the evaluator rejects is not a state on which the waypoint holds.
            if let Ok(v) = self.checks.phase_violation(&self.program, &state, p, Kind::Waypoint)
                && v.relative <= 1.0
            {
                self.phase_state.met_between = Some(v.relative);
            }
        }
        if !self.plan_stale
            && obs
                .objects
                .iter()
                .zip(&self.objects)
                .enumerate()
                .any(|(o, (pose, last))| self.free(o) && pose.is_some_and(|p| p.normalised() != *last))
        {
            self.plan_stale = self.plan_misses(obs);
        }
        Ok(self.phase_state.met_between.is_some())
    }

    /// Whether an observation since the last cycle ([`Controller::observe`]) has shown the
    /// plan missing the current phase's waypoint: at the configuration the timing goes to, the
    /// waypoint's constraints are violated by more than θ̂ beyond what they were on the objects
    /// of the last cycle (`v_observed > v_planned + 1`, relative to their tolerances). A target
    /// that has jumped makes it true; sensing noise well within θ̂, or a target that moves as
    /// the plan predicted, does not. A host that observes between its cycles may cycle at once
    /// then rather than at its next tick, so the plan turns towards the target a cycle earlier;
    /// the next cycle resets it.
    #[must_use]
    pub fn plan_stale(&self) -> bool {
        self.plan_stale
    }

    /// Whether no mode moves object `o` in the current phase (it is not held, pushed or put
    /// down by the robot): only then does its sensed motion tell where it goes.
    fn free(&self, o: usize) -> bool {
        self.seq.mode(self.kappa, o).mode.is_none()
    }

    /// Writes the observed objects into `passage_objects`: each where `obs` sees it, else at
    /// its last sensed pose; with `free_only`, an object a mode moves stays at that pose too
    /// (it is where the robot takes it).
    fn take_observed_objects(&mut self, obs: &Observation<'_>, free_only: bool) {
        for o in 0..self.objects.len() {
            let seen = obs.objects[o].as_ref().filter(|_| !free_only || self.free(o));
            self.passage_objects[o] = seen.map_or(self.objects[o], Pose::normalised);
        }
    }

    /// [`Controller::plan_stale`] on one observation (the objects not seen, and those a mode
    /// moves, at their last pose).
    fn plan_misses(&mut self, obs: &Observation<'_>) -> bool {
        if self.done || self.use_hold || self.timed_first.len() != self.n || self.timed_kappa != self.kappa {
            return false;
        }
        let p = self.seq.phase(self.kappa);
        let planned = match self.planned_violation {
            Some(v) => v,
            None => {
                let state = State { q: &self.timed_first, qdot: &[], dofs: &self.dofs, objects: &self.objects };
                *self.planned_violation.insert(
                    self.checks.phase_violation(&self.program, &state, p, Kind::Waypoint).unwrap_or_default().relative,
                )
            }
        };
        self.take_observed_objects(obs, true);
        let state = State { q: &self.timed_first, qdot: &[], dofs: &self.dofs, objects: &self.passage_objects };
        // A state the evaluator rejects tells nothing about the plan.
        self.checks.phase_violation(&self.program, &state, p, Kind::Waypoint).is_ok_and(|v| v.relative > planned + 1.0)
    }

    /// Rejects a bad observation without touching any state.
    fn validate(&self, obs: &Observation<'_>) -> Result<(), CycleError> {
        if !obs.time.is_finite() {
            return Err(CycleError::TimeNotFinite);
        }
        if self.started && obs.time < self.last_time {
            return Err(CycleError::TimeWentBackwards { time: obs.time, last: self.last_time });
        }
        for (what, v) in [("joint positions", obs.q), ("joint velocities", obs.qdot)] {
            if v.len() != self.n {
                return Err(CycleError::Dimension { what, expected: self.n, got: v.len() });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(CycleError::NotFinite { what });
            }
        }
        if obs.objects.len() != self.program.objects.len() {
            return Err(CycleError::Dimension {
                what: "objects",
                expected: self.program.objects.len(),
                got: obs.objects.len(),
            });
        }
        for (object, pose) in obs.objects.iter().enumerate() {
            if let Some(p) = pose {
                if p.translation.iter().chain(&p.rotation).any(|v| !v.is_finite()) || !(p.rotation_norm() > 1e-9) {
                    return Err(CycleError::NotFinite { what: "object poses" });
                }
            } else if !self.seen[object] && !self.started {
                return Err(CycleError::NeverSeen { object });
            }
        }
        Ok(())
    }

    /// Reports a sub-problem that ran out of its time: after one iteration, its share of the
    /// budget is too small for even that.
    fn note_time(&mut self, problem: SubProblem, stats: &nlp::SolveStats) {
        if stats.status == Status::OutOfTime {
            self.warn(Warning::OutOfTime { problem });
            if stats.iterations <= 1 {
                self.warn(Warning::BudgetTooSmall { problem });
            }
        }
    }

    fn warn(&mut self, w: Warning) {
        if self.cmd.warnings.len() < self.cmd.warnings.capacity() {
            self.cmd.warnings.push(w);
        }
    }

    /// Takes in the sensed objects (an object not seen keeps its last pose) and their motion
    /// over the `delta` seconds since the last cycle.
    fn update_objects(&mut self, obs: &Observation<'_>, delta: f64) {
        self.last_objects.copy_from_slice(&self.objects);
        for (o, pose) in obs.objects.iter().enumerate() {
            match pose {
                Some(p) => {
                    self.objects[o] = p.normalised();
                    if self.seen[o] {
                        self.motion.observe(o, &self.last_objects[o], &self.objects[o], delta);
                    }
                    self.seen[o] = true;
                }
                None => self.warn(Warning::ObjectNotSeen { object: o }),
            }
        }
        self.motion.sense_robot(obs.q, &self.objects);
    }

    fn first_cycle(&mut self, obs: &Observation<'_>) {
        self.x_ref.copy_from_slice(obs.q);
        self.v_ref.copy_from_slice(obs.qdot);
        if let Ok(d) = initial_dofs(&self.program, &self.objects) {
            self.dofs.copy_from_slice(&d);
        }
        for q in &mut self.phase_q {
            q.clear();
        }
        self.anchor.copy_from_slice(obs.q);
        self.held.copy_from_slice(&self.objects);
        self.motion.reset();
        self.kappa = 0;
        self.done = false;
        self.phase_state = PhaseState::new(obs.time);
        self.timing.reset();
    }

    /// The most violated of a phase's constraints on the measured state.
    fn violation(&mut self, obs: &Observation<'_>, phase: usize, kind: Kind) -> Violation {
        self.violation_at(obs.q, obs.qdot, phase, kind)
    }

    /// [`Controller::violation`] at a given joint state (the sensed objects, the current DOFs).
    fn violation_at(&mut self, q: &[f64], qdot: &[f64], phase: usize, kind: Kind) -> Violation {
        let state = State { q, qdot, dofs: &self.dofs, objects: &self.objects };
        // A state that cannot be evaluated counts as violating nothing.
        self.checks.phase_violation(&self.program, &state, phase, kind).unwrap_or_default()
    }

    /// The smallest relative waypoint violation of phase `p` along the measured motion since
    /// the last cycle (`delta` ago): the cubic Hermite curve through the last and the current
    /// `(q, q̇)`, at [`Settings::passage_samples`] interior points, against the objects
    /// interpolated between their last and current sensed poses (a target that moved between
    /// the observations is met where it was when the robot passed).
    fn passage_violation(&mut self, obs: &Observation<'_>, p: usize, delta: f64) -> f64 {
        let samples = self.settings.passage_samples;
        let mut best = f64::INFINITY;
        for k in 1..=samples {
            let s = delta * k as f64 / (samples + 1) as f64;
            for j in 0..self.n {
                let (q0, v0, q1, v1) = (self.last_q[j], self.last_qdot[j], obs.q[j], obs.qdot[j]);
                (self.passage_q[j], self.passage_qdot[j], _) = hermite(q0, v0, q1, v1, delta, s);
            }
            let w = s / delta;
            for (o, (a, b)) in self.passage_objects.iter_mut().zip(self.last_objects.iter().zip(&self.objects)) {
                *o = a.interpolate(b, w);
            }
            let state = State {
                q: &self.passage_q,
                qdot: &self.passage_qdot,
                dofs: &self.dofs,
                objects: &self.passage_objects,
            };
            let v = self.checks.phase_violation(&self.program, &state, p, Kind::Waypoint).unwrap_or_default();
            best = best.min(v.relative);
        }
        best
    }

    /// Steps 1–3: the time shift, then the phase logic ([`phases`]): the facts it needs are
    /// measured, [`phases::decide`] picks a transition and [`Controller::apply`] carries it out,
    /// until the phase stays (a cycle can progress and then backtrack, or backtrack twice).
    fn manage_phases(&mut self, obs: &Observation<'_>, delta: f64) {
        let mut remaining = if !self.done && delta > 0.0 { self.timing.shift_time(delta) } else { None };
        // Each pass either stays, or moves κ; a bounded number of passes (a backtrack chain
        // ends at the first phase, a progress happens at most once per cycle).
        for pass in 0..=self.seq.len().max(1) + 2 {
            let checks = if pass == 0 {
                phases::checks(&self.phase_state, remaining, obs.time, delta)
            } else {
                phases::Checks { waypoint: false, passage: false }
            };
            let facts = self.facts(obs, delta, remaining, checks);
            let transition = phases::decide(&self.phase_state, &facts, &self.settings.phase_rules);
            if transition == Transition::Stay {
                break;
            }
            self.apply(transition, obs);
            remaining = None;
            if matches!(transition, Transition::GiveUp(_) | Transition::Resume) {
                break;
            }
        }
    }

    /// What the phase logic needs to know this cycle (the waypoint only where `checks` asks).
    /// When done, it also keeps the clock of how long the final waypoint has been off beyond
    /// θ̂ (`PhaseState::slipped_since`, restarted whenever it holds again).
    fn facts(
        &mut self,
        obs: &Observation<'_>,
        delta: f64,
        remaining: Option<f64>,
        checks: phases::Checks,
    ) -> phases::Facts {
        let p = self.seq.phase(self.kappa);
        let final_violation = self.done.then(|| self.violation(obs, self.program.phases.len() - 1, Kind::Waypoint));
        let final_broken = final_violation.is_some_and(|v| v.raw > self.program.options.running_tol);
        let slipped = final_violation.is_some_and(|v| v.relative > 1.0);
        let since = self.phase_state.slipped_since;
        self.phase_state.slipped_since = slipped.then(|| since.unwrap_or(obs.time));
        let checked = (checks.waypoint && !self.done).then(|| {
            let v = self.violation(obs, p, Kind::Waypoint).relative;
            if v > 1.0 && checks.passage { v.min(self.passage_violation(obs, p, delta)) } else { v }
        });
        // A waypoint met between cycles counts once time has moved on since the last cycle
        // (as the cycle's own checks do).
        let met_between = self.phase_state.met_between.take().filter(|_| delta > 0.0);
        let waypoint = match (checked, met_between) {
            (Some(v), Some(m)) => Some(v.min(m)),
            (v, m) => v.or(m),
        };
        let running = if self.done { Violation::default() } else { self.violation(obs, p, Kind::Running) };
        let mut recovery_target = None;
        if running.relative > 1.0 {
            let mut target = self.seq.backtrack_target(self.kappa);
            while let Some(v) = target {
                recovery_target = Some(v);
                if self.violation(obs, self.seq.phase(v), Kind::Running).relative <= 1.0 {
                    break;
                }
                target = self.seq.backtrack_target(v);
            }
        }
        let next = self.kappa + 1;
        let next_running_ok = !waypoint.is_some_and(|v| v <= 1.0)
            || self.seq.is_done(next)
            || self.violation(obs, self.seq.phase(next), Kind::Running).relative <= 1.0;
        phases::Facts {
            time: obs.time,
            delta,
            remaining,
            waypoint,
            running,
            backtrack_target: self.seq.backtrack_target(self.kappa),
            recovery_target,
            next_running_ok,
            attempts: if self.stuck_at == Some(self.kappa) { self.attempts } else { 0 },
            done: self.done,
            final_broken,
        }
    }

    /// Carries out a transition with all of its resets: every transition but a re-target
    /// begins a new attempt at the (new) phase, whose motion cost starts where it begins.
    fn apply(&mut self, transition: Transition, obs: &Observation<'_>) {
        let t = obs.time;
        let p = self.seq.phase(self.kappa);
        match transition {
            Transition::Stay => {}
            Transition::Progress { early } => {
                for e in 0..self.program.phases[p].events.len() {
                    if self.cmd.events.len() < self.cmd.events.capacity() {
                        self.cmd.events.push(EmittedEvent { phase: p, event: e });
                    }
                }
                if self.phase_q[p].len() == self.n {
                    self.anchor.copy_from_slice(&self.phase_q[p]);
                }
                self.kappa += 1;
                self.cmd.progressed += 1;
                self.phase_state = PhaseState::new(t);
                if self.stuck_at.is_some_and(|s| self.kappa > s) {
                    (self.stuck_at, self.attempts) = (None, 0);
                }
                if self.seq.is_done(self.kappa) {
                    self.done = true;
                } else if self.timing.drop_first_segment().is_ok() {
                    // Time ahead of the plan is added to the next segment, so it keeps the
                    // plan's timeline; time past it counts against the next waypoint.
                    let _ = self.timing.shift_time(-early);
                    self.extend_timing_window();
                }
            }
            Transition::Retarget => self.retarget(p),
            Transition::Backtrack { to, cause } => {
                if self.stuck_at == Some(self.kappa) {
                    self.attempts += 1;
                } else {
                    (self.stuck_at, self.attempts) = (Some(self.kappa), 1);
                }
                self.warn(Warning::Backtrack { from: p, to: self.seq.phase(to), cause });
                self.kappa = to;
                self.cmd.backtracks += 1;
                self.begin_attempt(obs);
            }
            Transition::Reopen => {
                self.done = false;
                self.kappa = self.program.phases.len() - 1;
                self.begin_attempt(obs);
            }
            Transition::GiveUp(cause) => {
                self.phase_state.given_up = Some(cause);
                self.warn(Warning::GaveUp { phase: p, cause });
            }
            Transition::Resume => self.begin_attempt(obs),
        }
    }

    /// A new attempt at the current phase from the measured state, timed afresh.
    fn begin_attempt(&mut self, obs: &Observation<'_>) {
        self.anchor.copy_from_slice(obs.q);
        self.phase_state = PhaseState::new(obs.time);
        self.timing.reset();
    }

    /// Re-target the waypoint of phase p: `τ_κ ← τ_init` (the spline loops back). The attempt
    /// goes on (its clock keeps running, so a phase that keeps missing becomes stuck).
    fn retarget(&mut self, p: usize) {
        self.warn(Warning::Retarget { phase: p });
        self.anchor.copy_from_slice(&self.x_ref);
        self.cmd.retargets += 1;
        self.phase_state.committed = false;
        self.phase_state.stalled_for = 0.0;
        self.tau_scratch.clear();
        self.tau_scratch.extend_from_slice(self.timing.tau());
        if let Some(first) = self.tau_scratch.first_mut() {
            *first = self.program.options.tau_init;
        }
        self.vel_scratch.clear();
        self.vel_scratch.extend_from_slice(self.timing.velocities());
        if self.tau_scratch.is_empty() || self.timing.set_warm_start(&self.tau_scratch, &self.vel_scratch).is_err() {
            self.timing.reset();
        }
    }

    /// While phases remain beyond the planning window, the window keeps its length: after
    /// dropping the reached segment, a new last one starts at τ_init.
    fn extend_timing_window(&mut self) {
        if self.seq.window_len(self.kappa) <= self.timing.segments() {
            return;
        }
        if self.timing.append_segment(self.program.options.tau_init).is_err() {
            self.timing.reset();
        }
    }

    /// Step 4: the reference start, between the old reference and the measured state, at most
    /// `r` from the measured state; the velocity is the old reference's.
    fn filter(&mut self, obs: &Observation<'_>, t: f64) {
        if !self.started {
            return;
        }
        let spline = if self.use_hold { &self.hold } else { self.timing.spline() };
        if spline.dim() != self.n
            || spline.eval(t - self.reference_start, &mut self.scratch_a, &mut self.v_ref, &mut self.scratch_b).is_err()
        {
            self.x_ref.copy_from_slice(obs.q);
            self.v_ref.copy_from_slice(obs.qdot);
            return;
        }
        let r = self.program.options.filter_radius;
        let dist = self.scratch_a.iter().zip(obs.q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        let k = if dist > r && dist > 0.0 { r / dist } else { 1.0 };
        for j in 0..self.n {
            self.x_ref[j] = obs.q[j] + k * (self.scratch_a[j] - obs.q[j]);
        }
    }

    /// Step 5. Returns whether the solution is a plan: feasible, or at least its first
    /// waypoints are (a *feasible prefix*: the near phases can be executed while a far one has
    /// no solution yet, which is then reported by name). Only a plan's waypoints are kept.
    ///
    /// An intercept that has no feasible solution (a target predicted to leave the
    /// workspace by the planned arrival) is solved once more for the objects where they are
    /// sensed, within what is left of the budget: the robot follows the target as far as it
    /// can reach instead of holding.
    fn solve_waypoints(&mut self, obs: &Observation<'_>, budget: Option<Duration>) -> bool {
        let start = Instant::now();
        let horizon = self.timing.tau().first().copied().unwrap_or(0.0);
        self.first_motion_at = None;
        self.hold_still_objects();
        self.predict_objects(horizon);
        let t = self.seq.template(self.kappa);
        let offset = self.kappa - self.templates[t].start;
        if self.active_template != Some(t) {
            self.warm_start_template(t, offset, obs);
            self.active_template = Some(t);
        }
        let warm = self.started && self.solved_continues && self.solved_kappa == self.kappa;
        self.solved_kappa = self.kappa;
        self.solved_continues = false;
        let rest = || time_left(budget, start);
        let solved = self.solve_plan(t, obs, warm, budget, rest);
        let Some(mut stats) = self.report_waypoints(solved) else { return false };
        if self.intercept && !self.is_feasible(&stats) {
            self.predict_objects(0.0);
            let solved = self.run_waypoint_solve(t, obs, rest(), usize::MAX);
            let Some(retry) = self.report_waypoints(solved) else { return false };
            stats = retry;
        } else if self.intercept {
            self.estimate_first_motion(t, obs, horizon, rest());
        }
        let n = self.n;
        let numerical = stats.status == Status::NumericalFailure;
        let feasible = self.is_feasible(&stats);
        let planned = if feasible {
            self.templates[t].wp.waypoints()
        } else {
            let (worst, prefix) = self.infeasibility(t);
            self.warn(Warning::WaypointInfeasible { worst, violation: stats.max_violation });
            if numerical { 0 } else { prefix }
        };
        self.solved_continues = continues_warm(&stats, self.settings.feasibility_tol);
        if planned == 0 {
            return false;
        }
        let tpl = &self.templates[t];
        let dofs_at = tpl.wp.dofs_offset();
        let len = self.dofs.len();
        self.dofs.copy_from_slice(&tpl.wp_x[dofs_at..dofs_at + len]);
        for (i, &p) in tpl.wp.phases().iter().enumerate().take(planned) {
            self.phase_q[p].clear();
            self.phase_q[p].extend_from_slice(&tpl.wp_x[i * n..(i + 1) * n]);
        }
        true
    }

    /// The plan's solve of template `t`, warm or full (see [`warm_solve`]).
    fn solve_plan(
        &mut self,
        t: usize,
        obs: &Observation<'_>,
        warm: bool,
        budget: Option<Duration>,
        rest: impl Fn() -> Option<Duration>,
    ) -> Option<nlp::SolveStats> {
        let cap = warm.then_some(self.settings.warm_iterations);
        let limit = self.waypoint_iteration_limit();
        let tol = self.settings.feasibility_tol;
        warm_solve(cap, limit, tol, budget, rest, |budget, iterations| {
            self.run_waypoint_solve(t, obs, budget, iterations)
        })
    }

    /// The velocity `w` of the first waypoint of an intercept as its target moves on, for the
    /// timing (`x_1(τ_1) = x̂_1 + w (τ_1 − τ̂)`, see [`TimingSolver::set_motion`]): the waypoint
    /// problem is solved again from its solution for the objects predicted [`MOTION_PROBE`]
    /// later than `horizon` (at most [`PROBE_ITERATIONS`] iterations from the solution), and
    /// the first waypoints are differenced. The solution, the inputs and the predictions are
    /// then restored (the solver's multipliers stay the probe's, those of a problem 0.1 s of
    /// target motion away: a warm start as good). No estimate when the probe is not feasible
    /// or runs out of the budget; the probe is not reported in the cycle's statistics and
    /// warnings (a budget spent by the plan's solve is no warning of the probe's).
    fn estimate_first_motion(&mut self, t: usize, obs: &Observation<'_>, horizon: f64, budget: Option<Duration>) {
        let n = self.n;
        self.wp_saved.clear();
        self.wp_saved.extend_from_slice(&self.templates[t].wp_x);
        self.predict_objects(horizon + MOTION_PROBE);
        // Not reported: the cycle's waypoint statistics and time warnings are the plan's.
        let probe = self.run_waypoint_solve(t, obs, budget, PROBE_ITERATIONS);
        if probe.is_some_and(|s| s.status != Status::OutOfTime && self.is_feasible(&s)) {
            let tpl = &self.templates[t];
            for j in 0..n {
                self.first_motion[j] = (tpl.wp_x[j] - self.wp_saved[j]) / MOTION_PROBE;
            }
            self.first_motion_at = Some(horizon);
        }
        self.predict_objects(horizon);
        let tpl = &mut self.templates[t];
        tpl.wp_x.copy_from_slice(&self.wp_saved);
        tpl.wp.set_inputs(&self.anchor, obs.q, &self.predicted);
    }

    /// Reports a waypoint solve in the command's statistics and time warnings (a solver
    /// failure, `None`, as a warning), and passes it on.
    fn report_waypoints(&mut self, solved: Option<nlp::SolveStats>) -> Option<nlp::SolveStats> {
        match solved {
            Some(stats) => {
                self.cmd.stats.waypoints = Some(stats);
                self.note_time(SubProblem::Waypoints, &stats);
            }
            None => self.warn(Warning::SolverFailure { problem: SubProblem::Waypoints }),
        }
        solved
    }

    /// One solve of template `t`'s waypoint problem for the current inputs (the predicted
    /// objects) from its last solution, with at most `max_iterations`; `None` after a solver
    /// failure. Not reported (see [`Controller::report_waypoints`]).
    fn run_waypoint_solve(
        &mut self,
        t: usize,
        obs: &Observation<'_>,
        budget: Option<Duration>,
        max_iterations: usize,
    ) -> Option<nlp::SolveStats> {
        let iterations = max_iterations.min(self.waypoint_iteration_limit());
        let tpl = &mut self.templates[t];
        tpl.wp.set_inputs(&self.anchor, obs.q, &self.predicted);
        tpl.wp_solver.set_limits(iterations, budget);
        tpl.wp_solver.solve(&mut tpl.wp, &mut tpl.wp_x).ok()
    }

    /// The Newton steps a waypoint solve may take: [`Settings::first_cycle_iterations`] in
    /// the first cycle, `waypoint_nlp.max_iterations` after it.
    fn waypoint_iteration_limit(&self) -> usize {
        if self.started { self.settings.waypoint_nlp.max_iterations } else { self.settings.first_cycle_iterations }
    }

    /// Whether a waypoint solve ended feasible ([`is_feasible`] at the settings' tolerance).
    fn is_feasible(&self, stats: &nlp::SolveStats) -> bool {
        is_feasible(stats, self.settings.feasibility_tol)
    }

    /// The held poses of the still objects, once a cycle before the waypoint solve: a free
    /// object (no mode moves it) that is not predicted to move and touches no other keeps its
    /// held pose while its samples stay within [`PredictionSettings::still_distance`] and
    /// [`PredictionSettings::still_angle`] of it, so the plan does not follow sensing noise;
    /// every other object is held where it is sensed. (One that touches another may be pushed
    /// by it, a little every cycle, and a plan that puts an object against it needs where it
    /// is.)
    fn hold_still_objects(&mut self) {
        let PredictionSettings { still_distance, still_angle, .. } = self.settings.prediction;
        for (o, (held, sensed)) in self.held.iter_mut().zip(&self.objects).enumerate() {
            // The contact test is quadratic in the objects: only for one that is free and at rest.
            let still = self.seq.mode(self.kappa, o).mode.is_none()
                && self.motion.velocity(o) == [0.0; 3]
                && !self.motion.touching(o, &self.objects);
            if !(still && held.within(sensed, still_distance, still_angle)) {
                *held = *sensed;
            }
        }
    }

    /// The poses the waypoint problem plans with: an object that no mode has moved yet (not
    /// held, pushed or put down by the robot: a conveyor's box before its grasp, a moving
    /// target) where its estimated velocity takes it by `horizon` (the current waypoint's
    /// planned arrival `τ_κ`), unless it touches another object or began to move under the
    /// robot's touch; every other object at its held pose ([`Controller::hold_still_objects`]:
    /// where it is sensed, or for a still one, within the sensing noise of that). (A box the
    /// robot has put down, or one that touches another or that the robot set moving, moves
    /// because it is dragged or pushed, and friction stops it: a pushed box's target would run
    /// ahead of the push, and the robot would chase a box it drags.) The plan is an
    /// *intercept* when it aims more than [`INTERCEPT_LEAD`] ahead of a target. `horizon` is
    /// the arrival predicted for [s]: `τ_κ`, or 0 for every object at its held pose.
    fn predict_objects(&mut self, horizon: f64) {
        let mut lead: f64 = 0.0;
        for (o, (predicted, sensed)) in self.predicted.iter_mut().zip(&self.objects).enumerate() {
            // The contact test is quadratic in the objects: only for one that moves.
            let moving = self.seq.mode(self.kappa, o).mode.is_none()
                && self.motion.velocity(o) != [0.0; 3]
                && !self.motion.touching(o, &self.objects);
            if moving {
                *predicted = self.motion.predict(o, sensed, horizon);
                let d2: f64 =
                    predicted.translation.iter().zip(&sensed.translation).map(|(a, b)| (a - b) * (a - b)).sum();
                lead = lead.max(d2.sqrt());
            } else {
                *predicted = self.held[o];
            }
        }
        self.intercept = lead > INTERCEPT_LEAD;
    }

    /// The most violated program constraint (or tie) at the last waypoint solution, and how
    /// many leading waypoints have all their rows within the feasibility tolerance.
    fn infeasibility(&mut self, t: usize) -> (Option<RowOrigin>, usize) {
        let tpl = &mut self.templates[t];
        let mut prefix = tpl.wp.waypoints();
        if nlp::Problem::eval(&mut tpl.wp, &tpl.wp_x, &mut tpl.wp_values, &mut tpl.wp_jac).is_err() {
            return (None, 0);
        }
        let dims = nlp::Problem::dims(&tpl.wp);
        let mut worst: (f64, Option<RowOrigin>) = (0.0, None);
        for (k, (origin, waypoint)) in tpl.wp.origins().zip(tpl.wp.instance_waypoints()).enumerate() {
            let v = dims.violation(&tpl.wp_values, tpl.wp.rows_of(k));
            if v > self.settings.feasibility_tol {
                prefix = prefix.min(waypoint);
            }
            if v > worst.0 {
                worst = (v, Some(origin));
            }
        }
        (worst.1, prefix)
    }

    /// Carries the warm start into a template: robot waypoints from the last accepted solve
    /// of their phase, DOFs from the estimate, mode variables by identity from the previous
    /// template (else where the objects are now).
    fn warm_start_template(&mut self, t: usize, offset: usize, obs: &Observation<'_>) {
        let prev = self.active_template.filter(|&p| p != t);
        // The previous template was last solved at virtual index `solved_kappa`.
        let prev_offset = prev.map_or(0, |p| self.solved_kappa.saturating_sub(self.templates[p].start));
        let n = self.n;
        let Self { templates, seq, phase_q, dofs, dof_layout, anchor, predicted, dual_scratch, program, .. } = self;
        let (cur, old) = match prev {
            Some(p) if p < t => {
                let (a, b) = templates.split_at_mut(t);
                (&mut b[0], Some(&a[p]))
            }
            Some(p) => {
                let (a, b) = templates.split_at_mut(p);
                (&mut a[t], Some(&b[0]))
            }
            None => (&mut templates[t], None),
        };
        cur.wp.set_inputs(anchor, obs.q, predicted);
        cur.wp.init_mode_vars(&mut cur.wp_x);
        for (k, id) in cur.wp.var_ids().iter().enumerate() {
            match *id {
                // A phase not planned yet starts at the robot's home posture (the first
                // waypoint where the robot is).
                VarId::Joint { v, j } => {
                    let p = seq.phase(v + offset);
                    cur.wp_x[k] = match phase_q[p].get(j) {
                        Some(&q) => q,
                        None if k >= n => program.joints[j].home,
                        None => obs.q[j],
                    };
                }
                VarId::Dof { d, k: c } => cur.wp_x[k] = dofs[dof_layout.offset(d) + c],
                VarId::Mode { o, kind, v, k: c } => {
                    let Some(old) = old else { continue };
                    // The same mode variable (object, kind, virtual phase, coordinate) there.
                    let want = VarId::Mode { o, kind, v: v + offset - prev_offset, k: c };
                    if let Some(i) = old.wp.var_ids().iter().position(|p| *p == want) {
                        cur.wp_x[k] = old.wp_x[i];
                    }
                }
            }
        }
        // Multipliers of the rows both windows have (same waypoint, same constraint).
        if let Some(old) = old {
            // Rows the old window does not have keep this template's own last multipliers.
            dual_scratch.clear();
            dual_scratch.extend_from_slice(cur.wp_solver.multipliers());
            let eq = nlp::Problem::dims(&cur.wp).equalities;
            for (k, id) in cur.wp.row_ids().iter().enumerate() {
                let want = RowId { v: id.v + offset - prev_offset, ..*id };
                if let Some(i) = old.wp.row_ids().iter().position(|r| *r == want) {
                    let l = old.wp_solver.multipliers()[i];
                    dual_scratch[k] = if k >= eq { l.max(0.0) } else { l };
                }
            }
            let _ = cur.wp_solver.set_multipliers(dual_scratch);
            cur.wp_solver.set_penalty(old.wp_solver.penalty());
        }
    }

    /// Step 6.
    fn solve_timing(&mut self, t: f64, delta: f64, budget: Option<Duration>) {
        let Some(tpl_index) = self.active_template else { return };
        let n = self.n;
        let tpl = &self.templates[tpl_index];
        let w = tpl.wp.waypoints();
        self.waypoints_flat.clear();
        self.waypoints_flat.extend_from_slice(&tpl.wp_x[..w * n]);
        let tau0 = self.timing.tau().first().copied();
        let fresh = self.timing.segments() != w;
        let cutoff = self.program.options.cutoff;
        // Below the cutoff the timing is frozen — unless the next waypoint has moved since it
        // was timed (by more than the filter radius, in joint space): the frozen spline would
        // run to where the waypoint was, and the waypoint would be missed.
        let moved = self.timed_first.len() == n
            && w > 0
            && self
                .timed_first
                .iter()
                .zip(&self.waypoints_flat[..n])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
                > self.program.options.filter_radius;
        if !fresh && (self.phase_state.committed || (tau0.is_some_and(|t0| t0 <= cutoff) && !moved)) {
            return;
        }
        self.timing.set_time_budget(budget);
        self.window_stops(w);
        self.timing.set_stops(&self.stops);
        // The velocity is finite and of the timing's dimension: this cannot fail.
        let _ = match self.first_motion_at {
            Some(at) => self.timing.set_motion(Some(&self.first_motion), at),
            None => self.timing.set_motion(None, 0.0),
        };
        match self.timing.solve(&self.x_ref, &self.v_ref, &self.waypoints_flat) {
            Ok(stats) => {
                self.cmd.stats.timing = Some(stats);
                self.note_time(SubProblem::Timing, &stats);
                if let Some(k) = self.timing.capped_segment() {
                    let phase = self.seq.phase(self.kappa + k);
                    self.warn(Warning::DurationCapped { phase, tau_max: self.program.options.tau_max });
                }
                self.timed_first.clear();
                self.timed_first.extend_from_slice(&self.waypoints_flat[..n.min(self.waypoints_flat.len())]);
                self.timed_kappa = self.kappa;
                self.reference_start = t;
                self.use_hold = false;
                if matches!(stats.status, Status::NumericalFailure) {
                    self.warn(Warning::SolverFailure { problem: SubProblem::Timing });
                }
                let first = &self.waypoints_flat[..n];
                if self.entry_waypoint.len() != n || self.phase_state.planned.is_none() {
                    self.entry_waypoint.clear();
                    self.entry_waypoint.extend_from_slice(first);
                }
                let drift = self.entry_waypoint.iter().zip(first).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
                let growth = match tau0 {
                    Some(expected) if !fresh && delta > 0.0 => {
                        self.timing.tau().first().map(|new| (new - expected) / delta)
                    }
                    _ => None,
                };
                let rules = phases::TimingRules {
                    stall_time: self.settings.stall_time,
                    stall_factor: self.settings.stall_factor,
                    moved: self.program.options.filter_radius,
                };
                let tau = self.timing.tau().first().copied().unwrap_or(0.0);
                if self.phase_state.timed(tau, growth, delta, drift, self.intercept, &rules) {
                    let p = self.seq.phase(self.kappa);
                    self.warn(Warning::Stalled { phase: p });
                }
            }
            Err(_) => self.warn(Warning::SolverFailure { problem: SubProblem::Timing }),
        }
    }

    /// Which of the `w` window waypoints the reference passes at rest: those that emit an
    /// event. The host acts on a still robot (a gripper closes on a hand that has stopped over
    /// the object), and the approach to the waypoint is planned to end there, instead of
    /// passing at speed and being stopped by the hold (which swung the hand past the object).
    fn window_stops(&mut self, w: usize) {
        self.stops.clear();
        for k in 0..w {
            let p = self.seq.phase(self.kappa + k);
            self.stops.push(!self.program.phases[p].events.is_empty());
        }
    }

    /// The done state: the reference moves from the current start state to the final
    /// waypoint in τ_init and holds it.
    fn hold_final(&mut self, t: f64) {
        let last = self.program.phases.len() - 1;
        let q = &self.phase_q[last];
        if q.len() == self.n
            && !self.use_hold
            && self.hold.set_to_rest(&self.x_ref, &self.v_ref, &[self.program.options.tau_init], q, &[]).is_ok()
        {
            self.use_hold = true;
            self.reference_start = t;
        }
    }

    /// Holding: the reference comes to rest where the robot is (set once per hold; a new
    /// timing solve ends it).
    fn hold_here(&mut self, t: f64) {
        self.cmd.holding = true;
        self.warn(Warning::Holding);
        if !self.use_hold
            && self
                .hold
                .set_to_rest(&self.x_ref, &self.v_ref, &[self.program.options.tau_init], &self.x_ref, &[])
                .is_ok()
        {
            self.use_hold = true;
            self.reference_start = t;
        }
    }

    /// Step 7.
    fn solve_short_path(&mut self, obs: &Observation<'_>, t: f64, budget: Option<Duration>) {
        let n = self.n;
        let tpl_index = self.active_template.unwrap_or(0);
        let steps = self.templates[tpl_index].sp.steps();
        let dt = self.templates[tpl_index].sp.dt();
        let spline = if self.use_hold { &self.hold } else { self.timing.spline() };
        let have_reference = spline.dim() == n && spline.pieces() > 0;
        // The reference at the step times and the phase active at each step.
        let tau = self.timing.tau();
        for s in 0..steps {
            let time = (s + 1) as f64 * dt;
            let row = &mut self.reference[s * n..(s + 1) * n];
            if !have_reference
                || spline.eval(t + time - self.reference_start, row, &mut self.scratch_a, &mut self.scratch_b).is_err()
            {
                row.copy_from_slice(&self.x_ref);
            }
            let mut acc = 0.0;
            let mut k = 0;
            for (i, d) in tau.iter().enumerate() {
                acc += d;
                if time <= acc || i + 1 == tau.len() {
                    k = i;
                    break;
                }
            }
            self.active[s] = (!self.done).then_some(k.min(PHASES_AHEAD - 1));
        }
        if !have_reference
            || spline.eval(t - self.reference_start, &mut self.scratch_a, &mut self.scratch_b, &mut self.a_ref).is_err()
        {
            self.a_ref.fill(0.0);
        }
        // Warm start: the last path shifted to this cycle; past its end, the reference plus
        // the last path's final deviation from it (the running constraints may hold the path
        // away from the reference; jumping back onto it would be a large acceleration).
        let tpl = &mut self.templates[tpl_index];
        let prev_end = self.prev_path.times.last().copied().filter(|_| self.prev_path.len() > 1);
        for s in 0..steps {
            let time = t + (s + 1) as f64 * dt;
            let (done, rest) = tpl.sp_x.split_at_mut(s * n);
            let row = &mut rest[..n];
            if prev_end.is_some_and(|end| time <= end) {
                self.prev_path.sample(time, row, &mut self.scratch_a);
            } else if s > 0 && prev_end.is_some() {
                let (last, last_ref) = (&done[(s - 1) * n..], &self.reference[(s - 1) * n..s * n]);
                for j in 0..n {
                    row[j] = self.reference[s * n + j] + last[j] - last_ref[j];
                }
            } else {
                row.copy_from_slice(&self.reference[s * n..(s + 1) * n]);
            }
        }
        tpl.sp.set_inputs(&ShortPathInputs {
            q0: &self.x_ref,
            v0: &self.v_ref,
            a0: &self.a_ref,
            reference: &self.reference,
            dofs: &self.dofs,
            q_measured: obs.q,
            objects: &self.objects,
            active_phase: &self.active,
        });
        let warm = self.short_path_warm == Some(tpl_index);
        let cap = warm.then_some(self.settings.short_path_warm_iterations);
        let limit = self.settings.short_path_nlp.max_iterations;
        let start = Instant::now();
        let rest = || time_left(budget, start);
        let solved = warm_solve(cap, limit, self.settings.feasibility_tol, budget, rest, |budget, iterations| {
            tpl.sp_solver.set_limits(iterations, budget);
            tpl.sp_solver.solve(&mut tpl.sp, &mut tpl.sp_x).ok()
        });
        self.short_path_warm = None;
        match solved {
            Some(stats) if stats.status != Status::NumericalFailure => {
                if continues_warm(&stats, self.settings.feasibility_tol) {
                    self.short_path_warm = Some(tpl_index);
                }
                self.cmd.stats.short_path = Some(stats);
                self.note_time(SubProblem::ShortPath, &stats);
                if !is_feasible(&stats, self.settings.feasibility_tol)
                    && let Some(constraint) = self.worst_short_path_row(tpl_index)
                {
                    self.warn(Warning::ShortPathInfeasible { constraint, violation: stats.max_violation });
                }
                self.write_path(t, steps, dt);
            }
            _ => {
                self.warn(Warning::SolverFailure { problem: SubProblem::ShortPath });
                self.keep_previous_path(t);
            }
        }
    }

    /// The running constraint (program phase, index) most violated by the short path.
    fn worst_short_path_row(&mut self, t: usize) -> Option<ConstraintRef> {
        let tpl = &mut self.templates[t];
        if nlp::Problem::eval(&mut tpl.sp, &tpl.sp_x, &mut tpl.sp_values, &mut tpl.sp_jac).is_err() {
            return None;
        }
        let dims = nlp::Problem::dims(&tpl.sp);
        let mut worst = (0.0, None);
        for i in 0..tpl.sp.instances() {
            let v = dims.violation(&tpl.sp_values, tpl.sp.rows_of(i));
            if tpl.sp.is_active(i)
                && v > worst.0
                && let (_, RowOrigin::Constraint(c)) = tpl.sp.instance_origin(i)
            {
                worst = (v, Some(c));
            }
        }
        worst.1
    }

    /// The new short path into the command: the start, then the solved steps; velocities
    /// by central differences (the start's is the reference's, the end's one-sided).
    fn write_path(&mut self, t: f64, steps: usize, dt: f64) {
        let n = self.n;
        let x = &self.templates[self.active_template.unwrap_or(0)].sp_x;
        let path = &mut self.cmd.path;
        path.times.clear();
        path.positions.clear();
        path.velocities.clear();
        path.times.push(t);
        path.positions.extend_from_slice(&self.x_ref);
        path.times.extend((1..=steps).map(|s| t + s as f64 * dt));
        path.positions.extend_from_slice(&x[..steps * n]);
        path.velocities.extend_from_slice(&self.v_ref);
        for s in 1..=steps {
            for j in 0..n {
                let next = if s < steps { path.positions[(s + 1) * n + j] } else { path.positions[s * n + j] };
                let prev = path.positions[(s - 1) * n + j];
                let span = if s < steps { 2.0 * dt } else { dt };
                let v = if s < steps { (next - prev) / span } else { (path.positions[s * n + j] - prev) / dt };
                path.velocities.push(v);
            }
        }
        self.prev_path.times.clone_from(&path.times);
        self.prev_path.positions.clone_from(&path.positions);
        self.prev_path.velocities.clone_from(&path.velocities);
    }

    /// The safe fallback: the rest of the previous path, then holding its end.
    fn keep_previous_path(&mut self, t: f64) {
        self.cmd.holding = true;
        self.warn(Warning::Holding);
        let path = &mut self.cmd.path;
        if self.prev_path.is_empty() {
            path.times.clear();
            path.positions.clear();
            path.velocities.clear();
            path.times.push(t);
            path.positions.extend_from_slice(&self.x_ref);
            path.velocities.extend(std::iter::repeat_n(0.0, self.n));
            return;
        }
        path.times.clone_from(&self.prev_path.times);
        path.positions.clone_from(&self.prev_path.positions);
        path.velocities.clone_from(&self.prev_path.velocities);
    }

    fn fill_command(&mut self, t: f64) {
        let n = self.n;
        self.cmd.time = t;
        self.cmd.phase_index = self.kappa;
        self.cmd.phase = self.seq.phase(self.kappa);
        self.cmd.done = self.done;
        self.cmd.gave_up = self.phase_state.given_up;
        self.cmd.dofs.copy_from_slice(&self.dofs);
        let spline = if self.use_hold { &self.hold } else { self.timing.spline() };
        self.cmd.reference.spline.copy_from(spline);
        self.cmd.reference.start = self.reference_start;
        self.cmd.durations.clear();
        self.cmd.waypoints.clear();
        self.cmd.waypoint_velocities.clear();
        if !self.done {
            self.cmd.durations.extend_from_slice(self.timing.tau());
            self.cmd.waypoints.extend_from_slice(&self.waypoints_flat);
            self.cmd.waypoint_velocities.extend_from_slice(self.timing.velocities());
            self.cmd.waypoint_velocities.extend(std::iter::repeat_n(0.0, n));
        }
        self.cmd.time_to_go = if self.done { 0.0 } else { self.timing.tau().iter().sum() };
    }
}

/// How far ahead of a moving target [m] a waypoint must aim for its plan to count as an
/// intercept (committed to, see [`PhaseState::timed`]); below it the target is as good as still.
const INTERCEPT_LEAD: f64 = 0.005;

/// How much later [s] an intercept's waypoint problem is solved again to difference the first
/// waypoint's velocity (see [`Controller::estimate_first_motion`]).
const MOTION_PROBE: f64 = 0.1;

/// The iterations the probe of [`MOTION_PROBE`] may take: it starts at the solution of a
/// problem whose targets are a few centimetres away (at 0.1 m/s, 1 cm).
const PROBE_ITERATIONS: usize = 5;
