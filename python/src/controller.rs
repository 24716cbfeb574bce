//! `secmpc.Controller` and `secmpc.Command`: the control cycle from Python.
//!
//! # Memory
//! The controller owns the observation buffers (joint positions, velocities, the objects in
//! program order) and the object names as Python strings, all made in `Controller(...)`; a
//! cycle copies the caller's arrays into them (see `arrays`), looks every object up in the
//! caller's dict by its interned name, and runs the runtime's allocation-free cycle with the
//! GIL released. The returned `Command` copies the scalars and statistics, and the events and
//! warnings, which allocate only when there are any (the runtime's lists are empty in most
//! cycles). The short path is not copied: `Command.path` and `Command.sample` read the
//! controller's latest output, so they raise `RuntimeError` once a later cycle has replaced
//! it. A `Command` keeps its controller alive.

use std::sync::Arc;
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use secmpc::runtime::controller::{
    Controller as RtController, CycleError, CycleStats, EmittedEvent, Observation, Settings, Warning,
};
use secmpc::runtime::nlp::SolveStats;
use secmpc::runtime::program::{Pose, Program as RtProgram};

use crate::arrays::{self, OutputError};
use crate::program::{ArrayPair, Program};

/// The SECMPC controller of one program: call `cycle` once per control period with the
/// measured state; it returns the `Command` to execute. A host that measures faster than it
/// cycles passes the states in between to `observe`.
///
/// `Controller(program, cycle_budget=None, **settings)`: `cycle_budget` is an optional
/// wall-time budget of one cycle [s]; the other settings are those of the runtime's
/// `Settings` by name: `feasibility_tol`, `stall_time`, `stall_factor`, `passage_samples`,
/// `max_warnings`, `first_cycle_iterations`, `warm_iterations`, `waypoint_max_iterations`,
/// `short_path_max_iterations`, `short_path_warm_iterations`, the noise band of a still object's held
/// pose `still_distance` [m] and `still_angle` [rad], and the phase rules `stuck_factor`, `stuck_min` [s],
/// `infeasible_patience` [s], `hold_after` [s], `max_attempts`, `reopen_after` [s]. Raises `ValueError` for an invalid setting or program,
/// `TypeError` for an unknown keyword.
#[pyclass(module = "secmpc")]
#[derive(Debug)]
pub struct Controller {
    inner: RtController,
    program: Arc<RtProgram>,
    /// The object names in program order, to look the caller's dict up without converting
    /// its keys.
    names: Vec<Py<PyString>>,
    q: Vec<f64>,
    qdot: Vec<f64>,
    objects: Vec<Option<Pose>>,
    /// Cycles run; a `Command` remembers the one that made it.
    generation: u64,
}

/// The settings a `Controller` accepts as keyword arguments, besides `cycle_budget`.
const SETTINGS: [&str; 18] = [
    "feasibility_tol",
    "stall_time",
    "stall_factor",
    "passage_samples",
    "max_warnings",
    "first_cycle_iterations",
    "warm_iterations",
    "waypoint_max_iterations",
    "short_path_max_iterations",
    "short_path_warm_iterations",
    "still_distance",
    "still_angle",
    "stuck_factor",
    "stuck_min",
    "infeasible_patience",
    "hold_after",
    "max_attempts",
    "reopen_after",
];

/// The runtime settings with `cycle_budget` [s] and the keyword overrides applied.
fn settings(cycle_budget: Option<f64>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Settings> {
    let mut s = Settings::default();
    if let Some(b) = cycle_budget {
        s.cycle_budget = Some(
            Duration::try_from_secs_f64(b)
                .ok()
                .filter(|d| !d.is_zero())
                .ok_or_else(|| PyValueError::new_err(format!("cycle_budget must be a positive time [s], got {b}")))?,
        );
    }
    for (name, value) in overrides.into_iter().flat_map(|d| d.iter()) {
        let name: String = name.extract()?;
        match name.as_str() {
            "feasibility_tol" => s.feasibility_tol = value.extract()?,
            "stall_time" => s.stall_time = value.extract()?,
            "stall_factor" => s.stall_factor = value.extract()?,
            "passage_samples" => s.passage_samples = value.extract()?,
            "max_warnings" => s.max_warnings = value.extract()?,
            "first_cycle_iterations" => s.first_cycle_iterations = value.extract()?,
            "warm_iterations" => s.warm_iterations = value.extract()?,
            "waypoint_max_iterations" => s.waypoint_nlp.max_iterations = value.extract()?,
            "short_path_max_iterations" => s.short_path_nlp.max_iterations = value.extract()?,
            "short_path_warm_iterations" => s.short_path_warm_iterations = value.extract()?,
            "still_distance" => s.prediction.still_distance = value.extract()?,
            "still_angle" => s.prediction.still_angle = value.extract()?,
            "stuck_factor" => s.phase_rules.stuck_factor = value.extract()?,
            "stuck_min" => s.phase_rules.stuck_min = value.extract()?,
            "infeasible_patience" => s.phase_rules.infeasible_patience = value.extract()?,
            "hold_after" => s.phase_rules.hold_after = value.extract()?,
            "max_attempts" => s.phase_rules.max_attempts = value.extract()?,
            "reopen_after" => s.phase_rules.reopen_after = value.extract()?,
            _ => {
                return Err(PyTypeError::new_err(format!(
                    "Controller() got an unexpected keyword argument `{name}` (settings: cycle_budget, {})",
                    SETTINGS.join(", ")
                )));
            }
        }
    }
    Ok(s)
}

/// Copies a 1-D sequence of numbers into `buf` (a contiguous float64 array by `memcpy`); the
/// buffer's capacity is kept, so this allocates only for an input longer than any before.
fn fill(buf: &mut Vec<f64>, obj: &Bound<'_, PyAny>) -> PyResult<()> {
    buf.clear();
    if arrays::read(obj, |s| buf.extend_from_slice(s)).is_some() {
        return Ok(());
    }
    for item in obj.try_iter()? {
        buf.push(item?.extract()?);
    }
    Ok(())
}

/// Exactly `N` numbers from a sequence (`what` names it in the error).
fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, what: &dyn Fn() -> String) -> PyResult<[f64; N]> {
    let mut out = [0.0; N];
    let count = match arrays::read(obj, |s| {
        let k = N.min(s.len());
        out[..k].copy_from_slice(&s[..k]);
        s.len()
    }) {
        Some(count) => count,
        None => {
            let mut count = 0;
            for item in obj.try_iter()? {
                let x: f64 = item?.extract()?;
                if count < N {
                    out[count] = x;
                }
                count += 1;
            }
            count
        }
    };
    if count != N {
        return Err(PyValueError::new_err(format!("{}: expected {N} values, got {count}", what())));
    }
    Ok(out)
}

/// A bad observation as a `ValueError` with the runtime's message (and the object's name
/// where the runtime gives its index).
fn cycle_error(e: CycleError, program: &RtProgram) -> PyErr {
    match e {
        CycleError::NeverSeen { object } => PyValueError::new_err(format!(
            "{e} (`{}`: pass its pose in the first cycle)",
            program.objects.get(object).map_or("?", |o| o.name.as_str())
        )),
        _ => PyValueError::new_err(e.to_string()),
    }
}

impl Controller {
    /// Copies the caller's observation into the buffers and runs `step` on it with the GIL
    /// released.
    fn run<R: Send>(
        &mut self,
        py: Python<'_>,
        time: f64,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        objects: Option<&Bound<'_, PyDict>>,
        step: impl FnOnce(&mut RtController, &Observation<'_>) -> Result<R, CycleError> + Send,
    ) -> PyResult<R> {
        fill(&mut self.q, q)?;
        fill(&mut self.qdot, qdot)?;
        self.read_objects(objects)?;
        let Self { inner, q, qdot, objects, program, .. } = self;
        let obs = Observation { time, q, qdot, objects };
        py.detach(|| step(inner, &obs)).map_err(|e| cycle_error(e, program))
    }

    /// Reads the caller's `{name: (position, quaternion) | None}` into `self.objects`; a
    /// missing name is "not seen", an unknown one an error.
    fn read_objects(&mut self, objects: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        self.objects.fill(None);
        let Some(dict) = objects else { return Ok(()) };
        let py = dict.py();
        let mut found = 0;
        for (i, name) in self.names.iter().enumerate() {
            let Some(value) = dict.get_item(name.bind(py))? else { continue };
            found += 1;
            if value.is_none() {
                continue;
            }
            let object = || self.program.objects[i].name.clone();
            let pair = value.cast::<PyTuple>().map_err(|_| {
                PyTypeError::new_err(format!("object `{}`: expected (position, quaternion) or None", object()))
            })?;
            if pair.len() != 2 {
                return Err(PyValueError::new_err(format!(
                    "object `{}`: expected (position, quaternion), got {} items",
                    object(),
                    pair.len()
                )));
            }
            let translation = fixed::<3>(&pair.get_item(0)?, &|| format!("object `{}` position", object()))?;
            let rotation =
                fixed::<4>(&pair.get_item(1)?, &|| format!("object `{}` quaternion (w, x, y, z)", object()))?;
            self.objects[i] = Some(Pose { translation, rotation });
        }
        if found < dict.len() {
            for key in dict.keys() {
                let known = key.extract::<String>().ok().and_then(|k| self.program.object_index(&k));
                if known.is_none() {
                    let names: Vec<&str> = self.program.objects.iter().map(|o| o.name.as_str()).collect();
                    return Err(PyValueError::new_err(format!(
                        "unknown object {} (objects: {})",
                        key.repr()?,
                        names.join(", ")
                    )));
                }
            }
        }
        Ok(())
    }
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (program, cycle_budget=None, **settings))]
    fn new(
        py: Python<'_>,
        program: &Program,
        cycle_budget: Option<f64>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let s = self::settings(cycle_budget, settings)?;
        let p = Arc::clone(&program.inner);
        let inner = RtController::new(&p, s).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let n = p.joints.len();
        Ok(Self {
            inner,
            names: p.objects.iter().map(|o| PyString::intern(py, &o.name).unbind()).collect(),
            q: Vec::with_capacity(n),
            qdot: Vec::with_capacity(n),
            objects: vec![None; p.objects.len()],
            generation: 0,
            program: p,
        })
    }

    /// One control cycle.
    ///
    /// `time` [s] must not decrease; `q` [rad or m] and `qdot` [rad/s or m/s] are the joint
    /// positions and velocities in `program.joints` order (numpy arrays or sequences);
    /// `objects` maps object names to their sensed pose `(position [m], quaternion w, x, y, z)`
    /// in the world frame, or to `None` (or leaves them out) when not seen this cycle; every
    /// object must be seen in the first cycle.
    ///
    /// Raises `ValueError` (the runtime's message) for a wrong length, a non-finite value, an
    /// unknown object name or a time that goes backwards; the controller is then unchanged.
    /// The GIL is released while the controller runs.
    #[pyo3(signature = (time, q, qdot, objects=None))]
    fn cycle(
        slf: &Bound<'_, Self>,
        time: f64,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        objects: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Command> {
        let mut this = slf.try_borrow_mut()?;
        this.run(slf.py(), time, q, qdot, objects, |c, obs| c.cycle(obs).map(|_| ()))?;
        this.generation += 1;
        let cmd = this.inner.command();
        Ok(Command {
            controller: slf.clone().unbind(),
            generation: this.generation,
            program: Arc::clone(&this.program),
            time: cmd.time,
            phase: cmd.phase,
            done: cmd.done,
            time_to_go: cmd.time_to_go,
            holding: cmd.holding,
            gave_up: cmd.gave_up.map(|c| c.describe(&this.program, cmd.phase)),
            stats: cmd.stats,
            events: cmd.events.clone(),
            warnings: cmd.warnings.clone(),
        })
    }

    /// Shows the controller a state measured between two cycles (a host that measures faster
    /// than it cycles calls this at its own rate, e.g. every plant step): if the current
    /// phase's waypoint holds on it where the phase logic allows a check, the next cycle
    /// progresses even if the waypoint has moved on by then. The arguments are those of
    /// `cycle`; `time` must not be older than the last cycle. Returns whether the waypoint has
    /// been met since the last cycle. Raises `ValueError` as `cycle` does; the controller is
    /// then unchanged.
    #[pyo3(signature = (time, q, qdot, objects=None))]
    fn observe(
        slf: &Bound<'_, Self>,
        time: f64,
        q: &Bound<'_, PyAny>,
        qdot: &Bound<'_, PyAny>,
        objects: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<bool> {
        slf.try_borrow_mut()?.run(slf.py(), time, q, qdot, objects, RtController::observe)
    }

    /// Whether a state observed since the last cycle (`observe`) has shown the plan missing
    /// the current waypoint: its objects have moved so that the configuration the plan goes to
    /// violates the waypoint by more than its tolerance beyond what it did at the last cycle
    /// (a target that jumped). A host may cycle at once then instead of at its next tick; the
    /// next cycle resets it.
    #[getter]
    fn plan_stale(&self) -> bool {
        self.inner.plan_stale()
    }

    /// The program this controller runs.
    #[getter]
    fn program(&self) -> Program {
        Program { inner: Arc::clone(&self.program) }
    }

    fn __repr__(&self) -> String {
        format!(
            "<secmpc.Controller {}: phase {} of {}, {} cycles>",
            self.program.source.root,
            self.inner.phase(),
            self.program.phases.len(),
            self.generation
        )
    }
}

/// What one cycle commands: the phase, the events to execute, the short path to follow.
///
/// `done`, `phase`, `phase_index`, `time`, `time_to_go`, `holding`, `gave_up`, `events`, `warnings` and
/// `stats` are values. `path` and `sample` read the controller's latest short path: after
/// the controller's next cycle they raise `RuntimeError`.
#[pyclass(frozen, module = "secmpc")]
#[derive(Debug)]
pub struct Command {
    controller: Py<Controller>,
    generation: u64,
    program: Arc<RtProgram>,
    time: f64,
    /// The program phase.
    phase: usize,
    done: bool,
    time_to_go: f64,
    holding: bool,
    /// Why the controller gave up on the phase (and holds), if it did.
    gave_up: Option<String>,
    stats: CycleStats,
    events: Vec<EmittedEvent>,
    warnings: Vec<Warning>,
}

/// An emitted event as its name and the names of its frames, e.g. `("close", ["panda.tcp"])`.
pub(crate) fn event_parts<'p>(program: &'p RtProgram, e: &EmittedEvent) -> (&'p str, Vec<&'p str>) {
    match e.get(program) {
        Some(ev) => (ev.kind.name(), ev.frames.iter().map(|&f| program.scene.frames[f].name.as_str()).collect()),
        None => ("?", Vec::new()),
    }
}

/// One sub-problem's statistics: status, iterations, outer iterations, evaluations, the
/// largest constraint violation and the wall time [µs].
fn solve_stats<'py>(py: Python<'py>, s: &Option<SolveStats>) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(s) = s else { return Ok(None) };
    let d = PyDict::new(py);
    d.set_item("status", s.status.as_str())?;
    d.set_item("iterations", s.iterations)?;
    d.set_item("outer_iterations", s.outer_iterations)?;
    d.set_item("evaluations", s.evaluations)?;
    d.set_item("max_violation", s.max_violation)?;
    d.set_item("us", s.time.as_secs_f64() * 1e6)?;
    Ok(Some(d))
}

impl Command {
    /// Runs `f` on the controller's current command, if it is still this one.
    fn current<T>(&self, py: Python<'_>, f: impl FnOnce(&secmpc::runtime::controller::Command) -> T) -> PyResult<T> {
        let ctrl = self.controller.bind(py).try_borrow()?;
        if ctrl.generation != self.generation {
            return Err(PyRuntimeError::new_err(format!(
                "this command (cycle {}) was replaced by the controller's cycle {}: its path is gone",
                self.generation, ctrl.generation
            )));
        }
        Ok(f(ctrl.inner.command()))
    }
}

#[pymethods]
impl Command {
    /// All phases are done: the final waypoint is held.
    #[getter]
    fn done(&self) -> bool {
        self.done
    }

    /// The current phase's name.
    #[getter]
    fn phase(&self) -> &str {
        &self.program.phases[self.phase].name
    }

    /// The current phase's index in `program.phases` (`program.phases[cmd.phase_index] ==
    /// cmd.phase`; in a repeating skeleton it starts over every lap).
    #[getter]
    fn phase_index(&self) -> usize {
        self.phase
    }

    /// The observation's time [s].
    #[getter]
    fn time(&self) -> f64 {
        self.time
    }

    /// Expected time until the last planned waypoint is reached [s].
    #[getter]
    fn time_to_go(&self) -> f64 {
        self.time_to_go
    }

    /// The command is the safe fallback: no usable plan, finishing the last short path, then
    /// holding.
    #[getter]
    fn holding(&self) -> bool {
        self.holding
    }

    /// Why the controller gave up on the current phase and holds — stuck, and backtracking
    /// did not help (e.g. a target out of reach) — or `None`.
    #[getter]
    fn gave_up(&self) -> Option<&str> {
        self.gave_up.as_deref()
    }

    /// Events of the phases completed this cycle, in order: `[(name, [frame names])]`, e.g.
    /// `[("close", ["panda.tcp"])]`.
    #[getter]
    fn events(&self) -> Vec<(&str, Vec<&str>)> {
        self.events.iter().map(|e| event_parts(&self.program, e)).collect()
    }

    /// Warnings of this cycle, each naming the phase, constraint and source location.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.warnings.iter().map(|w| w.describe(&self.program)).collect()
    }

    /// `{"waypoints", "timing", "short_path": {status, iterations, outer_iterations,
    /// evaluations, max_violation, us} or None when not solved this cycle, "cycle_us": wall
    /// time of the whole cycle [µs]}`.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("waypoints", solve_stats(py, &self.stats.waypoints)?)?;
        d.set_item("timing", solve_stats(py, &self.stats.timing)?)?;
        d.set_item("short_path", solve_stats(py, &self.stats.short_path)?)?;
        d.set_item("cycle_us", self.stats.time.as_secs_f64() * 1e6)?;
        Ok(d)
    }

    /// The short path: `(times [s] ndarray(steps), positions ndarray(steps × joints))`, times
    /// absolute (the first is the cycle's time).
    #[getter]
    fn path<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.program.joints.len();
        let (times, positions) = self
            .current(py, |c| (PyArray1::from_slice(py, &c.path.times), PyArray1::from_slice(py, &c.path.positions)))?;
        let steps = times.len()?;
        let positions = positions.reshape([steps, n])?;
        PyTuple::new(py, [times.into_any(), positions.into_any()])
    }

    /// Samples the short path at absolute time `t` [s] (cubic Hermite between knots; before
    /// the first knot the first, after the last the last at rest).
    ///
    /// `sample(t)` returns new arrays `(q, qdot)`; `sample(t, out_q, out_qdot)` writes into
    /// two distinct, writeable, contiguous float64 arrays of length joints and returns None
    /// (no allocation). Raises `ValueError` for bad output arrays and `RuntimeError` once the
    /// controller has run a later cycle.
    #[pyo3(signature = (t, out_q=None, out_qdot=None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        t: f64,
        out_q: Option<&Bound<'py, PyArray1<f64>>>,
        out_qdot: Option<&Bound<'py, PyArray1<f64>>>,
    ) -> PyResult<Option<ArrayPair<'py>>> {
        let n = self.program.joints.len();
        let (q, qdot, fresh) = match (out_q, out_qdot) {
            (Some(q), Some(qdot)) => (q.clone(), qdot.clone(), false),
            (None, None) => (PyArray1::zeros(py, n, false), PyArray1::zeros(py, n, false), true),
            _ => return Err(PyTypeError::new_err("sample(t, out_q, out_qdot) needs both output arrays")),
        };
        self.current(py, |c| arrays::write_pair(&q, &qdot, n, |q, qdot| c.sample(t, q, qdot)))?.map_err(|e| {
            PyValueError::new_err(match e {
                OutputError::Overlap => "sample: out_q and out_qdot share memory".to_string(),
                OutputError::Unusable { first } => format!(
                    "sample: {} must be a writeable, contiguous float64 array of {n} values",
                    if first { "out_q" } else { "out_qdot" }
                ),
            })
        })?;
        Ok(fresh.then_some((q, qdot)))
    }

    fn __repr__(&self) -> String {
        format!(
            "<secmpc.Command t={:.3} s phase {} ({}){}, time_to_go {:.3} s>",
            self.time,
            self.phase,
            self.program.phases[self.phase].name,
            if self.done { " done" } else { "" },
            self.time_to_go
        )
    }
}
