//! Python bindings of secmpc: the native module `secmpc._secmpc`, re-exported by the `secmpc`
//! package (`python/package/secmpc/__init__.py`).
//!
//! - [`check`], [`compile`]: the front end, with diagnostics as [`Diagnostic`] values;
//! - [`program::Program`]: a compiled program;
//! - [`controller::Controller`], [`controller::Command`]: the control cycle, numpy in and out,
//!   the GIL released while it runs;
//! - [`run`], [`timing`]: `secmpc run --json` and `secmpc timing --json` as dicts.
//!
//! Every error is a Python exception (`ValueError` for bad input, `CompileError` for a
//! program that does not compile); nothing here panics on any input.

mod arrays;
mod controller;
mod program;

use std::path::{Path, PathBuf};

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use secmpc::runtime::problems::timing::Limit;
use secmpc::runtime::program::Program as RtProgram;
use secmpc::sim::plant::PlantConfig;
use secmpc::sim::sim::{RunConfig, Simulation};
use secmpc::timing::TimingInput;

create_exception!(
    secmpc,
    CompileError,
    PyException,
    "A `.seq` file that does not compile. `str(e)` is the rendered report; `e.diagnostics` is \
     the list of `Diagnostic` values (empty for an unreadable or invalid `.json` program)."
);

/// One finding of the front end, as `secmpc check --format json` reports it.
///
/// `line` and `column` are 1-based (columns count characters) and point at the start of the
/// primary span; `end_line` and `end_column` at its end.
#[pyclass(frozen, get_all, module = "secmpc")]
#[derive(Debug, Clone)]
pub struct Diagnostic {
    /// `"error"` or `"warning"`.
    severity: String,
    /// A stable kebab-case code, e.g. `"unknown-name"`.
    code: String,
    message: String,
    /// The file as named in the diagnostics (the path given, or `std/<module>.seq`).
    file: String,
    line: usize,
    column: usize,
    end_line: usize,
    end_column: usize,
    /// How to fix it, if known.
    help: Option<String>,
}

#[pymethods]
impl Diagnostic {
    fn __repr__(&self) -> String {
        format!("<Diagnostic {}>", self.__str__())
    }

    /// `file:line:column: severity[code]: message`.
    fn __str__(&self) -> String {
        format!("{}:{}:{}: {}[{}]: {}", self.file, self.line, self.column, self.severity, self.code, self.message)
    }
}

impl Diagnostic {
    /// The fields of [`secmpc::dsl::diag::to_json`], so Python sees what `secmpc check
    /// --format json` prints.
    fn new(sources: &secmpc::dsl::SourceMap, diag: &secmpc::dsl::Diagnostic) -> Self {
        let v = secmpc::dsl::diag::to_json(sources, diag);
        let text = |key: &str| v[key].as_str().unwrap_or_default().to_string();
        let int = |key: &str| v[key].as_u64().map_or(0, |x| x as usize);
        Self {
            severity: text("severity"),
            code: text("code"),
            message: text("message"),
            file: text("file"),
            line: int("line"),
            column: int("column"),
            end_line: int("end_line"),
            end_column: int("end_column"),
            help: v["help"].as_str().map(str::to_string),
        }
    }
}

/// Checks a `.seq` file and returns its diagnostics (errors and warnings; empty when clean).
///
/// An unreadable file is a diagnostic too, not an exception.
#[pyfunction]
fn check(path: PathBuf) -> Vec<Diagnostic> {
    let c = secmpc::compile(&path);
    c.diagnostics.iter().map(|d| Diagnostic::new(&c.sources, d)).collect()
}

/// Compiles a `.seq` file (with the embedded standard library) or loads a compiled `.json`
/// program.
///
/// Raises `CompileError` (with `.diagnostics`) when it does not compile; warnings alone do
/// not raise.
#[pyfunction]
fn compile(py: Python<'_>, path: PathBuf) -> PyResult<program::Program> {
    Ok(program::Program::from(load(py, &path)?))
}

/// The program of a `.seq` or `.json` file, or a `CompileError`.
fn load(py: Python<'_>, path: &Path) -> PyResult<RtProgram> {
    let error = |rendered: String, diagnostics: Vec<Diagnostic>| -> PyResult<RtProgram> {
        let err = CompileError::new_err(rendered);
        err.value(py).setattr("diagnostics", diagnostics)?;
        Err(err)
    };
    if path.extension().is_some_and(|e| e == "json") {
        return secmpc::compile_file(path).or_else(|e| error(e.rendered, Vec::new()));
    }
    let c = secmpc::compile(path);
    match c.program {
        Some(p) if !c.has_errors() => Ok(p),
        _ => error(
            secmpc::dsl::Renderer::plain().render_all(&c.sources, &c.diagnostics),
            c.diagnostics.iter().map(|d| Diagnostic::new(&c.sources, d)).collect(),
        ),
    }
}

/// Runs a program against the built-in plant, as `secmpc run FILE --json` does, and returns
/// the same summary as a dict (`success`, `time_s` [s], `phases`, `events`, `cycle_us`, …).
///
/// `scenario` names one of the program's scenarios (default: none), `seed` seeds the plant's
/// noise, `duration` is the simulated time limit [s] (default: as `secmpc run`'s, 60 s or
/// 2.5 s per phase of a longer plan), `cycle` the control cycle [s] and
/// `laps` the laps of a repeating skeleton that make a success. Every other keyword is a
/// plant setting by name (`delay=0.02`, `sensing_noise=0.005`, …; see
/// `secmpc::sim::plant::PlantConfig`). With `trials = N > 1` it runs seeds `seed … seed+N−1`
/// and returns a list of N summaries.
///
/// The GIL is released while the plant and controller run; Ctrl-C is honoured between
/// cycles.
#[pyfunction]
#[pyo3(signature = (path, scenario=None, seed=0, duration=None, trials=1, *, cycle=0.03, laps=2, **plant))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    path: PathBuf,
    scenario: Option<String>,
    seed: u64,
    duration: Option<f64>,
    trials: usize,
    cycle: f64,
    laps: usize,
    plant: Option<&Bound<'_, PyDict>>,
) -> PyResult<Py<PyAny>> {
    if trials == 0 {
        return Err(PyValueError::new_err("trials must be at least 1"));
    }
    let program = load(py, &path)?;
    let duration = duration.unwrap_or_else(|| RunConfig::default_duration(&program));
    let mut config = RunConfig { cycle, duration, seed, scenario, laps, ..RunConfig::default() };
    config.plant = plant_config(plant)?;
    let json = py.import("json")?;
    let mut summaries = Vec::with_capacity(trials);
    for trial in 0..trials as u64 {
        let config = RunConfig { seed: seed.wrapping_add(trial), ..config.clone() };
        let mut sim = Simulation::new(&program, config).map_err(|e| PyValueError::new_err(e.to_string()))?;
        while py.detach(|| sim.step().map(|r| r.is_some())).map_err(|e| PyRuntimeError::new_err(e.to_string()))? {
            py.check_signals()?;
        }
        let text = serde_json::to_string(&sim.summary()).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        summaries.push(json.call_method1("loads", (text,))?);
    }
    Ok(match summaries.pop() {
        Some(one) if trials == 1 => one.unbind(),
        last => {
            summaries.extend(last);
            PyList::new(py, summaries)?.into_any().unbind()
        }
    })
}

/// The plant settings with the keyword overrides applied by name.
fn plant_config(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<PlantConfig> {
    let mut config = PlantConfig::default();
    for (name, value) in overrides.into_iter().flat_map(|d| d.iter()) {
        let name: String = name.extract()?;
        let value: f64 = value.extract()?;
        config.set(&name, value).map_err(|e| PyValueError::new_err(format!("plant setting `{name}`: {e}")))?;
    }
    Ok(config)
}

/// Solves one timing problem from a cold start, as `secmpc timing --json` does, and returns
/// the same dict: `tau` (segment durations [s]), `v` (velocities at the interior waypoints),
/// `total` [s], `iterations`, `status`, `solve_us` (build + solve wall time [µs]).
///
/// `x0`, `v0`: start position and velocity (`d` entries); `waypoints`: `K × d`; `alpha` > 0
/// weighs time against effort; `vmax`, `amax`: a positive number or one per dimension;
/// `tau_max`: the longest duration of one segment [s] (default 100). `capped` in the result
/// is the first segment timed on `tau_max` (its optimum is longer), or `None`. `stops`: the
/// 0-based indices of waypoints passed at rest (velocity 0 there). `first_velocity` with
/// `first_at`: the first waypoint moves at that velocity (`d` entries, per second of a later
/// arrival) and is at `waypoints[0]` for the arrival `first_at` [s]; `intercept` in the result
/// is where it is met (`None` when it is fixed).
/// Bad input raises `ValueError` with the CLI's message.
#[pyfunction]
#[pyo3(signature = (
    x0, v0, waypoints, alpha, vmax=None, amax=None, tau_max=None, stops=None, first_velocity=None, first_at=None
))]
#[allow(clippy::too_many_arguments)] // The Python signature: one argument per problem field.
fn timing(
    py: Python<'_>,
    x0: Vec<f64>,
    v0: Vec<f64>,
    waypoints: Vec<Vec<f64>>,
    alpha: f64,
    vmax: Option<&Bound<'_, PyAny>>,
    amax: Option<&Bound<'_, PyAny>>,
    tau_max: Option<f64>,
    stops: Option<Vec<i64>>,
    first_velocity: Option<Vec<f64>>,
    first_at: Option<f64>,
) -> PyResult<Py<PyAny>> {
    let limit = |v: Option<&Bound<'_, PyAny>>| -> PyResult<Option<Limit>> {
        Ok(match v {
            None => None,
            Some(v) => Some(match v.extract::<f64>() {
                Ok(x) => Limit::Uniform(x),
                Err(_) => Limit::PerDimension(v.extract()?),
            }),
        })
    };
    let input = TimingInput::new(x0, v0, &waypoints, alpha, limit(vmax)?, limit(amax)?, tau_max)
        .and_then(|input| input.with_stops(&stops.unwrap_or_default()))
        .and_then(|input| input.with_moving_first(first_velocity, first_at))
        .map_err(PyValueError::new_err)?;
    let solution = py.detach(|| input.solve(None)).map_err(PyValueError::new_err)?;
    let text = solution.to_json().to_string();
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// The native part of the `secmpc` package.
#[pymodule]
fn _secmpc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(timing, m)?)?;
    m.add_class::<Diagnostic>()?;
    m.add_class::<program::Program>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<controller::Command>()?;
    m.add("CompileError", m.py().get_type::<CompileError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
