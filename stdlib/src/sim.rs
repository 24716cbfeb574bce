//! Running a program against the built-in plant: the controller in the loop, the scenario's
//! perturbations, and a summary. This is `secmpc run`.
//!
//! Each cycle (default 30 ms of simulated time): due perturbations are applied; the sensors
//! are read; the controller runs; its events go to the plant (a gripper closes or opens) and
//! its short path becomes the robot's reference; an observer sees everything (the progress
//! line, the MCAP log); then the plant advances one cycle. The run succeeds when all phases
//! are done and the final waypoint constraints hold on the plant's *true* state (for a
//! repeating skeleton: after the requested number of laps).

use secmpc_runtime::controller::{Command, Controller, Settings, Warning};
use secmpc_runtime::eval::{Evaluator, Kind, State};
use secmpc_runtime::program::{Action, Pose, Program, Trigger};

use crate::plant::{Plant, PlantConfig, PlantError};

/// How to run.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Control cycle [s]. Default 0.03.
    pub cycle: f64,
    /// Simulated time limit [s]. Default 60.
    pub duration: f64,
    /// Seed of the plant's noise and random walks.
    pub seed: u64,
    /// The scenario (`None` or `"none"`: no perturbation).
    pub scenario: Option<String>,
    /// For a repeating skeleton: how many laps make a success. Default 2.
    pub laps: usize,
    pub plant: PlantConfig,
    pub controller: Settings,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            cycle: 0.03,
            duration: 60.0,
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
    /// Largest violation of the final waypoint constraints on the true state at the end,
    /// relative to their tolerance (≤ 1: holds).
    pub final_violation: f64,
    /// Largest violation of the current phase's running constraints on the true state over
    /// all cycles, relative to their tolerance θ̄ (perturbations that break them count too).
    pub running_violation: f64,
    pub cycle_us: CycleTimes,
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
}

/// Runs `program` against the plant, calling `observe` after every cycle.
///
/// # Errors
/// Invalid settings, an unknown scenario, or a plant/controller that cannot be built.
pub fn run(
    program: &Program,
    config: &RunConfig,
    mut observe: impl FnMut(&CycleRecord<'_>),
) -> Result<Summary, RunError> {
    if !(config.cycle > 0.0 && config.cycle.is_finite() && config.duration > 0.0 && config.duration.is_finite()) {
        return Err(RunError::Setting("cycle and duration must be positive"));
    }
    let events = match config.scenario.as_deref() {
        None | Some("none") => Vec::new(),
        Some(name) => match program.scenarios.iter().find(|s| s.name == name) {
            Some(s) => s.events.clone(),
            None => {
                let mut known: Vec<&str> = vec!["none"];
                known.extend(program.scenarios.iter().map(|s| s.name.as_str()));
                return Err(RunError::UnknownScenario { name: name.to_string(), known: known.join(", ") });
            }
        },
    };
    let mut plant = Plant::new(program, config.plant.clone(), config.seed)?;
    let mut controller = Controller::new(program, config.controller.clone())?;
    let mut checks = Evaluator::new(program)?;
    let n = program.joints.len();
    let (mut q, mut qdot) = (vec![0.0; n], vec![0.0; n]);
    let mut sensed: Vec<Option<Pose>> = vec![None; program.objects.len()];
    let names: Vec<&str> = program.objects.iter().map(|o| o.name.as_str()).collect();
    // Triggers: time-based ones are due at their time; phase entries get a time when entered.
    let mut due: Vec<Option<f64>> =
        events.iter().map(|e| if let Trigger::Time { t } = e.trigger { Some(t) } else { None }).collect();
    let mut fired = vec![false; events.len()];
    let loop_len = program.repeat_from.map(|r| program.phases.len() - r);
    let mut summary = Summary::default();
    let mut cycle_us: Vec<f64> = Vec::new();
    let mut entered = vec![false; program.phases.len()];
    let steps = (config.duration / config.cycle).ceil() as usize;
    for _ in 0..=steps {
        let t = plant.time();
        for (k, e) in events.iter().enumerate() {
            if !fired[k] && due[k].is_some_and(|d| t + 1e-9 >= d) {
                apply(&mut plant, &e.action);
                fired[k] = true;
                summary.perturbations += 1;
            }
        }
        plant.sense(&mut q, &mut qdot, &mut sensed);
        let objects: Vec<(&str, Option<Pose>)> = names.iter().copied().zip(sensed.iter().copied()).collect();
        let obs = secmpc_runtime::controller::Observation { time: t, q: &q, qdot: &qdot, objects: &objects };
        let cmd = controller.cycle(&obs)?;
        summary.cycles += 1;
        cycle_us.push(cmd.stats.time.as_secs_f64() * 1e6);
        summary.phases += cmd.progressed;
        summary.backtracks += cmd.backtracks;
        summary.retargets += cmd.retargets;
        summary.infeasible_cycles +=
            usize::from(cmd.warnings.iter().any(|w| matches!(w, Warning::WaypointInfeasible { .. })));
        summary.holding_cycles += usize::from(cmd.holding);
        for e in &cmd.events {
            let ev = &program.phases[e.phase].events[e.event];
            plant.event(&ev.name, &ev.frames);
            summary.events.push(ev.name.clone());
        }
        if !entered[cmd.phase] {
            entered[cmd.phase] = true;
            for (k, e) in events.iter().enumerate() {
                if let Trigger::Enter { phase, delay } = e.trigger
                    && phase == cmd.phase
                    && due[k].is_none()
                {
                    due[k] = Some(t + delay);
                }
            }
        }
        let running = violation(program, &mut checks, &plant, &cmd.dofs, cmd.phase, Kind::Running)?;
        summary.running_violation = summary.running_violation.max(running);
        plant.command(&cmd.path);
        let mut success = false;
        if let Some(len) = loop_len {
            let before = program.repeat_from.unwrap_or(0);
            summary.laps = summary.phases.saturating_sub(before) / len.max(1);
            success = summary.laps >= config.laps;
        } else if cmd.done {
            let v = final_violation(program, &mut checks, &plant, &cmd.dofs)?;
            summary.final_violation = v;
            success = v <= 1.0;
        }
        summary.time_s = t;
        observe(&CycleRecord { program, plant: &plant, command: cmd, summary: &summary });
        if success {
            summary.success = true;
            break;
        }
        plant.advance(config.cycle);
    }
    if !summary.success && program.repeat_from.is_none() {
        let dofs = controller.command().dofs.clone();
        summary.final_violation = final_violation(program, &mut checks, &plant, &dofs)?;
    }
    cycle_us.sort_by(f64::total_cmp);
    let pick =
        |p: f64| cycle_us.get(((cycle_us.len().saturating_sub(1)) as f64 * p).round() as usize).copied().unwrap_or(0.0);
    summary.cycle_us = CycleTimes { median: pick(0.5), p99: pick(0.99), max: cycle_us.last().copied().unwrap_or(0.0) };
    Ok(summary)
}

/// Applies a scripted perturbation.
fn apply(plant: &mut Plant, action: &Action) {
    match action {
        Action::Move { object, pose } => plant.move_object(*object, pose),
        Action::Shift { object, by, yaw } => {
            let p = plant.object_poses()[*object];
            let (t, r) = secmpc_runtime::geom::pose_parts(&p);
            let moved = secmpc_runtime::geom::pose_from_parts(
                &(t + nalgebra::Vector3::from(*by)),
                &(secmpc_runtime::geom::rot_z(*yaw) * r),
            );
            plant.move_object(*object, &moved);
        }
        Action::Remove { object } => plant.set_present(*object, false),
        Action::Restore { object, pose } => {
            plant.set_present(*object, true);
            plant.move_object(*object, pose);
        }
        Action::Shove { velocity } => plant.shove(velocity),
        Action::Hold { duration } => plant.hold(*duration),
        Action::Wander { object, sigma, duration } => plant.wander(*object, *sigma, *duration),
    }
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
