//! Running a program against the built-in plant: the controller in the loop, the scenario's
//! perturbations, and a summary. This is `secmpc run`.
//!
//! [`Simulation::step`] runs one cycle (default 30 ms of simulated time): the plant advances to
//! the cycle's time, due perturbations are applied, the sensors are read, the controller runs,
//! its events go to the plant (a gripper closes or opens) and its short path becomes the
//! robot's reference; the returned [`CycleRecord`] shows everything (to the progress line, the
//! MCAP log, a Python host). The run succeeds when all phases
//! are done and the final waypoint constraints hold on the plant's *true* state (for a
//! repeating skeleton: after the requested number of laps).

use secmpc_runtime::controller::{Command, Controller, Observation, Settings, ShortPath, Warning};
use secmpc_runtime::eval::{Evaluator, Kind, State};
use secmpc_runtime::problems::waypoints::RowOrigin;
use secmpc_runtime::program::{Joint, Pose, Program, Trigger};
use secmpc_runtime::spline::hermite;

use crate::perturbation::{DrawnValue, Perturbation, apply, draw};
use crate::plant::{Plant, PlantConfig, PlantError};
use crate::trials::percentile;

/// How to run.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Control cycle [s]. Default 0.03.
    pub cycle: f64,
    /// Simulated time limit [s]. Default 60.
    pub duration: f64,
    /// Seed of the plant's noise and random walks, and (in a separate stream) of the
    /// scenario's random values.
    pub seed: u64,
    /// The scenario (`None` or `"none"`: no perturbation).
    pub scenario: Option<String>,
    /// For a repeating skeleton: how many laps make a success. Default 2.
    pub laps: usize,
    pub plant: PlantConfig,
    pub controller: Settings,
}

/// The simulated time limit of a run unless told otherwise [s].
const DEFAULT_DURATION: f64 = 60.0;

impl RunConfig {
    /// The time limit a run of `program` gets unless told otherwise [s]: 60 s, or 2.5 s per
    /// phase for a longer plan (a 96-phase plan completes in about 125 s); 60 s for a
    /// repeating skeleton, whose success is counted in laps.
    pub fn default_duration(program: &Program) -> f64 {
        const PER_PHASE: f64 = 2.5;
        if program.repeat_from.is_some() {
            DEFAULT_DURATION
        } else {
            (PER_PHASE * program.phases.len() as f64).max(DEFAULT_DURATION)
        }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            cycle: 0.03,
            duration: DEFAULT_DURATION,
            seed: 0,
            scenario: None,
            laps: 2,
            plant: PlantConfig::default(),
            controller: Settings::default(),
        }
    }
}

/// Median, 99th percentile and maximum of the controller's cycle time [µs].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct CycleTimes {
    pub median: f64,
    pub p99: f64,
    pub max: f64,
}

/// What happened in a run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    /// All phases done (or the laps completed) and the final waypoint holds on the true state.
    pub success: bool,
    /// When it succeeded, or the simulated time at the end [s].
    pub time_s: f64,
    /// Phases completed (progressions).
    pub phases: usize,
    pub backtracks: usize,
    pub retargets: usize,
    /// Cycles whose waypoint problem was infeasible.
    pub infeasible_cycles: usize,
    /// Cycles in which the controller fell back to holding.
    pub holding_cycles: usize,
    pub cycles: usize,
    /// Laps of a repeating skeleton (0 otherwise).
    pub laps: usize,
    /// Events emitted, in order (`close`, `open`, ...).
    pub events: Vec<String>,
    /// Scripted perturbations applied.
    pub perturbations: usize,
    /// The scenario's values drawn at random for this run (`uniform`, `normal`).
    pub perturbation_values: Vec<DrawnValue>,
    /// Why the run failed (`None` on success).
    pub reason: Option<FailureReason>,
    /// The name of the phase the run ended in.
    pub phase: String,
    /// Largest violation of the final waypoint constraints on the true state at the end,
    /// relative to their tolerance (≤ 1: holds).
    pub final_violation: f64,
    /// Largest violation of the current phase's running constraints on the true state over
    /// all cycles, relative to their tolerance θ̄ (perturbations that break them count too).
    pub running_violation: f64,
    /// The commanded motion against the joints' limits.
    pub joint_limit_ratio: JointLimitRatio,
    pub cycle_us: CycleTimes,
}

/// Why a run did not succeed; serialised as `{"kind": "time_limit", "message": "…", …}` with
/// the variant's fields.
#[derive(Debug, Clone, PartialEq)]
pub enum FailureReason {
    /// The simulated time limit was reached.
    TimeLimit,
    /// The time limit was reached while the waypoint problem was infeasible; its most violated
    /// constraint (name and source text) and where it is written.
    Infeasible { constraint: String, at: String },
    /// An object fell off its support (its centre more than [`FALL_DEPTH`] below where it
    /// started).
    ObjectFell { object: String },
    /// The controller gave up on a phase and held for [`GIVE_UP_STOP`]: it was stuck (no
    /// feasible plan, or no progress) and backtracking did not help — a target out of reach.
    /// `why` names the phase and the cause (with the infeasible constraint where known).
    Stuck { why: String },
}

impl FailureReason {
    /// The variant as a `snake_case` word.
    pub fn kind(&self) -> &'static str {
        match self {
            FailureReason::TimeLimit => "time_limit",
            FailureReason::Infeasible { .. } => "infeasible",
            FailureReason::ObjectFell { .. } => "object_fell",
            FailureReason::Stuck { .. } => "stuck",
        }
    }
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureReason::TimeLimit => write!(f, "time limit"),
            FailureReason::Infeasible { constraint, at } => {
                write!(f, "infeasible at the time limit: {constraint} at {at}")
            }
            FailureReason::ObjectFell { object } => write!(f, "`{object}` fell off its support"),
            FailureReason::Stuck { why } => write!(f, "stuck: {why}"),
        }
    }
}

impl serde::Serialize for FailureReason {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = serializer.serialize_map(None)?;
        m.serialize_entry("kind", self.kind())?;
        match self {
            FailureReason::Infeasible { constraint, at } => {
                m.serialize_entry("constraint", constraint)?;
                m.serialize_entry("at", at)?;
            }
            FailureReason::ObjectFell { object } => m.serialize_entry("object", object)?,
            FailureReason::Stuck { why } => m.serialize_entry("why", why)?,
            FailureReason::TimeLimit => {}
        }
        m.serialize_entry("message", &self.to_string())?;
        m.end()
    }
}

/// How long the controller holds a phase it gave up on before the run stops [s] (a plan given
/// up for being infeasible resumes if the world changes within it).
pub const GIVE_UP_STOP: f64 = 2.0;

/// How far below its initial height a dynamic object's centre must be to have fallen off its
/// support [m].
pub const FALL_DEPTH: f64 = 0.1;

/// The commanded short paths against the joints' limits over a run (≤ 1: within the limits;
/// joints without a limit do not count).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct JointLimitRatio {
    /// The largest `|q̇_j| / max_velocity_j`.
    pub velocity: f64,
    /// The largest `|q̈_j| / max_acceleration_j`.
    pub acceleration: f64,
}

impl JointLimitRatio {
    /// The ratios of one short path as the plant follows it: a cubic Hermite piece between
    /// consecutive knots (`ShortPath::sample`). On a piece of length `h` the acceleration is
    /// linear, so its largest magnitude is at an end (`s = 0` or `h`); the velocity is
    /// quadratic, `q̇(s) = v_0 + a_0 s + ½ j s²` with `j = (a_h − a_0)/h`, so its largest
    /// magnitude is at an end or at the stationary point `s* = −a_0/j` if that lies inside.
    #[must_use]
    pub fn of_path(path: &ShortPath, joints: &[Joint]) -> Self {
        let n = joints.len();
        let mut out = Self::default();
        if n == 0 || path.positions.len() < path.len() * n || path.velocities.len() < path.len() * n {
            return out;
        }
        let ratio = |value: f64, limit: f64| if limit.is_finite() { value.abs() / limit } else { 0.0 };
        for (k, joint) in joints.iter().enumerate() {
            if path.len() == 1 {
                out.velocity = out.velocity.max(ratio(path.velocities[k], joint.max_velocity));
            }
            for i in 1..path.len() {
                let h = path.times[i] - path.times[i - 1];
                if !(h > 0.0) {
                    continue;
                }
                let (p0, v0) = (path.positions[(i - 1) * n + k], path.velocities[(i - 1) * n + k]);
                let (p1, v1) = (path.positions[i * n + k], path.velocities[i * n + k]);
                let (_, _, a0) = hermite(p0, v0, p1, v1, h, 0.0);
                let (_, _, a1) = hermite(p0, v0, p1, v1, h, h);
                let jerk = (a1 - a0) / h;
                let mut v = v0.abs().max(v1.abs());
                if jerk != 0.0 && (0.0..h).contains(&(-a0 / jerk)) {
                    v = v.max(hermite(p0, v0, p1, v1, h, -a0 / jerk).1.abs());
                }
                out.velocity = out.velocity.max(ratio(v, joint.max_velocity));
                out.acceleration = out.acceleration.max(ratio(a0.abs().max(a1.abs()), joint.max_acceleration));
            }
        }
        out
    }

    /// The larger of each ratio.
    #[must_use]
    pub fn max(self, other: Self) -> Self {
        Self { velocity: self.velocity.max(other.velocity), acceleration: self.acceleration.max(other.acceleration) }
    }
}

impl Summary {
    /// The summary without wall-clock measurements (equal across runs with the same seed).
    pub fn deterministic(&self) -> Summary {
        Summary { cycle_us: CycleTimes::default(), ..self.clone() }
    }
}

/// A run that could not start or continue.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error(transparent)]
    Controller(#[from] secmpc_runtime::controller::SetupError),
    #[error("the controller rejected an observation: {0}")]
    Cycle(#[from] secmpc_runtime::controller::CycleError),
    #[error(transparent)]
    Eval(#[from] secmpc_runtime::eval::StateError),
    #[error("no scenario `{name}` (scenarios: {known})")]
    UnknownScenario { name: String, known: String },
    #[error("invalid run setting: {0}")]
    Setting(&'static str),
}

/// Everything an observer sees after a cycle.
#[derive(Debug)]
pub struct CycleRecord<'a> {
    pub program: &'a Program,
    pub plant: &'a Plant,
    pub command: &'a Command,
    /// Totals so far.
    pub summary: &'a Summary,
    /// Whether the run ended with this cycle (the summary then has its outcome and, for a
    /// failed run, its reason).
    pub finished: bool,
}

/// A run of a program against the plant, one control cycle per [`Simulation::step`].
///
/// `secmpc run`, Monte-Carlo trials and hosts in other languages all drive this one loop:
///
/// ```no_run
/// # fn demo(program: &secmpc_runtime::program::Program) -> Result<(), secmpc_sim::sim::RunError> {
/// use secmpc_sim::sim::{RunConfig, Simulation};
/// let mut sim = Simulation::new(program, RunConfig::default())?;
/// while let Some(record) = sim.step()? {
///     println!("{:.2} s: phase {}", record.command.time, record.command.phase);
/// }
/// println!("success: {}", sim.summary().success);
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct Simulation {
    program: Program,
    config: RunConfig,
    plant: Plant,
    controller: Controller,
    checks: Evaluator,
    q: Vec<f64>,
    qdot: Vec<f64>,
    /// The objects as sensed this cycle, in program order.
    sensed: Vec<Option<Pose>>,
    /// The scenario's perturbations, their values drawn.
    perturbations: Vec<Perturbation>,
    /// When each perturbation is due: time triggers at their time, phase entries once entered.
    due: Vec<Option<f64>>,
    fired: Vec<bool>,
    /// Which program phases have been entered.
    entered: Vec<bool>,
    /// The waypoint problem's most violated constraint in the last cycle, if it was
    /// infeasible there (name and text, source location).
    infeasible: Option<(String, String)>,
    /// Since when the controller has given up on the current phase [s].
    gave_up_since: Option<f64>,
    summary: Summary,
    /// The controller's cycle times so far [µs].
    cycle_us: Vec<f64>,
    /// Cycles run so far, and the most the duration allows.
    cycles: usize,
    max_cycles: usize,
    finished: bool,
}

impl Simulation {
    /// Sets up the plant, the controller and the scenario.
    ///
    /// # Errors
    /// Invalid settings, an unknown scenario, or a plant/controller that cannot be built.
    pub fn new(program: &Program, config: RunConfig) -> Result<Self, RunError> {
        if !(config.cycle > 0.0 && config.cycle.is_finite() && config.duration > 0.0 && config.duration.is_finite()) {
            return Err(RunError::Setting("cycle and duration must be positive"));
        }
        if config.duration / config.cycle > MAX_CYCLES {
            return Err(RunError::Setting("duration / cycle exceeds 10⁷ cycles"));
        }
        let events = match config.scenario.as_deref() {
            None | Some("none") => &[][..],
            Some(name) => match program.scenarios.iter().find(|s| s.name == name) {
                Some(s) => &s.events[..],
                None => {
                    let mut known: Vec<&str> = vec!["none"];
                    known.extend(program.scenarios.iter().map(|s| s.name.as_str()));
                    return Err(RunError::UnknownScenario { name: name.to_string(), known: known.join(", ") });
                }
            },
        };
        let (perturbations, perturbation_values) = draw(events, config.seed);
        let plant = Plant::new(program, config.plant.clone(), config.seed)?;
        let controller = Controller::new(program, config.controller.clone())?;
        let n = program.joints.len();
        Ok(Self {
            checks: Evaluator::new(program)?,
            q: vec![0.0; n],
            qdot: vec![0.0; n],
            sensed: vec![None; program.objects.len()],
            due: perturbations
                .iter()
                .map(|e| if let Trigger::Time { t } = e.trigger { Some(t) } else { None })
                .collect(),
            fired: vec![false; perturbations.len()],
            entered: vec![false; program.phases.len()],
            infeasible: None,
            gave_up_since: None,
            perturbations,
            summary: Summary { perturbation_values, ..Summary::default() },
            cycle_us: Vec::new(),
            cycles: 0,
            max_cycles: (config.duration / config.cycle).ceil() as usize + 1,
            finished: false,
            program: program.clone(),
            plant,
            controller,
            config,
        })
    }

    /// Runs one control cycle: the plant advances to the cycle's time (from the second cycle
    /// on), due perturbations are applied, the sensors are read, the controller runs, its
    /// events go to the plant and its short path becomes the robot's reference; success is
    /// judged on the true state. Returns what happened, or `None` once the run has ended (it
    /// succeeded, or the duration ran out).
    ///
    /// # Errors
    /// The controller rejected an observation, or the true state cannot be evaluated.
    pub fn step(&mut self) -> Result<Option<CycleRecord<'_>>, RunError> {
        if self.finished {
            return Ok(None);
        }
        if self.cycles > 0 {
            self.plant.advance(self.config.cycle);
        }
        let t = self.plant.time();
        for (k, e) in self.perturbations.iter().enumerate() {
            if !self.fired[k] && self.due[k].is_some_and(|d| t + 1e-9 >= d) {
                apply(&mut self.plant, &e.action);
                self.fired[k] = true;
                self.summary.perturbations += 1;
            }
        }
        self.plant.sense(&mut self.q, &mut self.qdot, &mut self.sensed);
        let obs = Observation { time: t, q: &self.q, qdot: &self.qdot, objects: &self.sensed };
        let cmd = self.controller.cycle(&obs)?;
        self.cycles += 1;
        let summary = &mut self.summary;
        summary.cycles += 1;
        self.cycle_us.push(cmd.stats.time.as_secs_f64() * 1e6);
        summary.phases += cmd.progressed;
        summary.backtracks += cmd.backtracks;
        summary.retargets += cmd.retargets;
        let infeasible = cmd.warnings.iter().find_map(|w| match w {
            Warning::WaypointInfeasible { worst, .. } => Some(*worst),
            _ => None,
        });
        summary.infeasible_cycles += usize::from(infeasible.is_some());
        self.infeasible = match infeasible {
            Some(Some(RowOrigin::Constraint(c))) => {
                c.get(&self.program).map(|k| (format!("`{}` ({})", k.name, k.text), k.at.to_string()))
            }
            _ => None,
        };
        summary.holding_cycles += usize::from(cmd.holding);
        for e in &cmd.events {
            let Some(ev) = e.get(&self.program) else { continue };
            self.plant.event(&ev.kind, &ev.frames);
            summary.events.push(ev.kind.name().to_string());
        }
        if !self.entered[cmd.phase] {
            self.entered[cmd.phase] = true;
            for (k, e) in self.perturbations.iter().enumerate() {
                if let Trigger::Enter { phase, delay } = e.trigger
                    && phase == cmd.phase
                    && self.due[k].is_none()
                {
                    self.due[k] = Some(t + delay);
                }
            }
        }
        let running = violation(&self.program, &mut self.checks, &self.plant, &cmd.dofs, cmd.phase, Kind::Running)?;
        summary.running_violation = summary.running_violation.max(running);
        let path_ratio = JointLimitRatio::of_path(&cmd.path, &self.program.joints);
        summary.joint_limit_ratio = summary.joint_limit_ratio.max(path_ratio);
        self.plant.command(&cmd.path);
        let mut success = false;
        if let Some(repeat_from) = self.program.repeat_from {
            summary.laps = laps_completed(cmd.phase_index, repeat_from, self.program.phases.len());
            success = summary.laps >= self.config.laps;
        } else if cmd.done {
            let v = final_violation(&self.program, &mut self.checks, &self.plant, &cmd.dofs)?;
            summary.final_violation = v;
            success = v <= 1.0;
        }
        summary.time_s = t;
        summary.success = success;
        summary.phase.clone_from(&self.program.phases[cmd.phase].name);
        let fell = fallen(&self.program, &self.plant);
        self.gave_up_since = cmd.gave_up.and(self.gave_up_since.or(Some(t)));
        let stuck = cmd.gave_up.filter(|_| self.gave_up_since.is_some_and(|s| t - s >= GIVE_UP_STOP));
        if success || fell.is_some() || stuck.is_some() || self.cycles >= self.max_cycles {
            self.finished = true;
            if !success && self.program.repeat_from.is_none() {
                summary.final_violation = final_violation(&self.program, &mut self.checks, &self.plant, &cmd.dofs)?;
            }
            let phase = &self.program.phases[cmd.phase].name;
            summary.reason = (!success).then(|| match (fell, stuck, self.infeasible.take()) {
                (Some(o), ..) => FailureReason::ObjectFell { object: self.program.objects[o].name.clone() },
                (None, Some(cause), infeasible) => {
                    let mut why = format!("gave up on {phase}: {}", cause.describe(&self.program, cmd.phase));
                    if let Some((constraint, at)) = infeasible {
                        why.push_str(&format!(" ({constraint} at {at})"));
                    }
                    FailureReason::Stuck { why }
                }
                (None, None, Some((constraint, at))) => FailureReason::Infeasible { constraint, at },
                (None, None, None) => FailureReason::TimeLimit,
            });
        }
        Ok(Some(CycleRecord {
            program: &self.program,
            plant: &self.plant,
            command: cmd,
            summary: &self.summary,
            finished: self.finished,
        }))
    }

    /// Whether the run has ended.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// The totals so far, with the controller's cycle-time statistics.
    pub fn summary(&self) -> Summary {
        let mut sorted = self.cycle_us.clone();
        sorted.sort_by(f64::total_cmp);
        let cycle_us = CycleTimes {
            median: percentile(&sorted, 0.5),
            p99: percentile(&sorted, 0.99),
            max: percentile(&sorted, 1.0),
        };
        Summary { cycle_us, ..self.summary.clone() }
    }

    /// The controller's time of every cycle so far [µs].
    pub fn cycle_times(&self) -> &[f64] {
        &self.cycle_us
    }

    /// What the controller observed in the last cycle (sensing noise included). Fed to a
    /// fresh controller in the same order, these replay the run's cycles exactly.
    pub fn observation(&self) -> Observation<'_> {
        Observation { time: self.plant.time(), q: &self.q, qdot: &self.qdot, objects: &self.sensed }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The program being run.
    pub fn program(&self) -> &Program {
        &self.program
    }
}

/// Laps of a repeating skeleton completed at virtual phase index `phase_index` (the program's
/// `phases` phases repeat from `repeat_from` on): counted from how far the sequence has got,
/// not from the progressions, so phases repeated after a backtrack do not count twice.
fn laps_completed(phase_index: usize, repeat_from: usize, phases: usize) -> usize {
    phase_index.saturating_sub(repeat_from) / phases.saturating_sub(repeat_from).max(1)
}

/// The most cycles one run may take (a guard against absurd durations).
const MAX_CYCLES: f64 = 1e7;

/// Runs `program` to the end, calling `observe` after every cycle.
///
/// # Errors
/// As [`Simulation::new`] and [`Simulation::step`].
pub fn run(
    program: &Program,
    config: &RunConfig,
    mut observe: impl FnMut(&CycleRecord<'_>),
) -> Result<Summary, RunError> {
    let mut sim = Simulation::new(program, config.clone())?;
    while let Some(record) = sim.step()? {
        observe(&record);
    }
    Ok(sim.summary())
}

/// The first dynamic object (not grasped, not removed) whose centre is more than
/// [`FALL_DEPTH`] below its initial height.
fn fallen(program: &Program, plant: &Plant) -> Option<usize> {
    let poses = plant.object_poses();
    program.objects.iter().enumerate().position(|(o, obj)| {
        plant.is_dynamic(o)
            && !plant.is_grasped(o)
            && !plant.is_removed(o)
            && poses[o].translation[2] < obj.initial_pose.translation[2] - FALL_DEPTH
    })
}

/// The largest violation of the last phase's waypoint constraints on the plant's true state,
/// relative to each constraint's tolerance (≤ 1: holds).
fn final_violation(program: &Program, checks: &mut Evaluator, plant: &Plant, dofs: &[f64]) -> Result<f64, RunError> {
    violation(program, checks, plant, dofs, program.phases.len() - 1, Kind::Waypoint)
}

/// The largest violation of one phase's waypoint or running constraints on the plant's true
/// state, relative to the tolerances.
fn violation(
    program: &Program,
    checks: &mut Evaluator,
    plant: &Plant,
    dofs: &[f64],
    phase: usize,
    kind: Kind,
) -> Result<f64, RunError> {
    let (q, qdot) = plant.joints();
    checks.set_state(&State { q, qdot, dofs, objects: plant.object_poses() }, Some(phase))?;
    Ok(checks.worst_violation(program, phase, kind).relative)
}

#[cfg(test)]
mod tests {
    use super::{JointLimitRatio, ShortPath, laps_completed};
    use secmpc_runtime::program::{Joint, JointKind};

    fn joint(max_velocity: f64, max_acceleration: f64) -> Joint {
        Joint {
            name: "j".into(),
            kind: JointKind::Revolute,
            axis: [0.0, 0.0, 1.0],
            lower: -10.0,
            upper: 10.0,
            max_velocity,
            max_acceleration,
            home: 0.0,
            frame: 1,
        }
    }

    #[test]
    fn limit_ratios_are_the_hermite_pieces_extremes() {
        // Rest to rest over 1 s in one piece: q̇ = 6s(1 − s) peaks at 1.5 rad/s inside it,
        // q̈ = 6 − 12s is ±6 rad/s² at its ends.
        let path = ShortPath { times: vec![2.0, 3.0], positions: vec![0.0, 1.0], velocities: vec![0.0, 0.0] };
        let r = JointLimitRatio::of_path(&path, &[joint(3.0, 8.0)]);
        assert!((r.velocity - 0.5).abs() < 1e-12 && (r.acceleration - 0.75).abs() < 1e-12, "{r:?}");
        // A constant 3 rad/s² from rest, sampled at 0.1 s with exact knot velocities.
        let times: Vec<f64> = (0..=10).map(|s| 0.1 * f64::from(s)).collect();
        let path = ShortPath {
            positions: times.iter().map(|t| 1.5 * t * t).collect(),
            velocities: times.iter().map(|t| 3.0 * t).collect(),
            times,
        };
        let r = JointLimitRatio::of_path(&path, &[joint(6.0, 4.0)]);
        assert!((r.velocity - 0.5).abs() < 1e-12 && (r.acceleration - 0.75).abs() < 1e-9, "{r:?}");
        // A joint without limits does not count.
        assert_eq!(JointLimitRatio::of_path(&path, &[joint(f64::INFINITY, f64::INFINITY)]), JointLimitRatio::default());
    }

    #[test]
    fn laps_follow_the_phase_index_through_backtracks() {
        // Two lead-in phases, a loop of three: index 2 starts the first lap.
        assert_eq!(laps_completed(0, 2, 5), 0);
        assert_eq!(laps_completed(4, 2, 5), 0);
        assert_eq!(laps_completed(5, 2, 5), 1);
        // Progressing 3 → 4, backtracking to 3 and progressing to 4 again is four
        // progressions past the loop start, but the sequence has not gone round.
        assert_eq!(laps_completed(4, 2, 5), 0);
        assert_eq!(laps_completed(11, 2, 5), 3);
        // A skeleton that is all loop.
        assert_eq!(laps_completed(6, 0, 3), 2);
    }
}
