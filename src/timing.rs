//! One timing problem solved from a cold start: the engine of `secmpc timing` and of the
//! Python `secmpc.timing`.
//!
//! A problem is `{"x0": […], "v0": […], "waypoints": [[…], …], "alpha": α}` and optionally
//! `"vmax"` and `"amax"`, each a positive number (every dimension) or an array with one
//! positive number per dimension, `"tau_max"`, the longest duration of one segment [s]
//! (default 100), `"stops"`, the (0-based) indices of waypoints passed at rest (the last
//! one always is), and `"first_velocity"` with `"first_at"`: the first waypoint moves (a
//! waypoint on a moving target) — it is where `waypoints[0]` says for the arrival `first_at`
//! [s] and moves at `first_velocity` per second of a later arrival. The solution gives the
//! durations `tau`, `intercept` (where a moving first waypoint is met, or null), the interior
//! velocities `v` (`v_1..v_{K−1}`; `v_K = 0`), the total time, the iteration count, the
//! solver status, `capped` (the first segment timed on `tau_max`, whose optimum is longer, or
//! null), and `solve_us`: the wall time to build the problem and solve it from a cold
//! start, as a fresh MPC solve would. Bad input is a one-line message; a solve that does not
//! converge is a solution with its status.

use std::time::Instant;

use secmpc_runtime::problems::timing::{Limit, TimingSettings, TimingSolver};
use serde_json::{Map, Value};

/// A validated timing problem.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingInput {
    /// Start position (its length is the dimension `d`).
    pub x0: Vec<f64>,
    /// Start velocity (`d` entries).
    pub v0: Vec<f64>,
    /// The `K` waypoints, `K×d`, row-major.
    pub waypoints: Vec<f64>,
    /// Weight of the total time against the control effort (paper eq. 17), > 0.
    pub alpha: f64,
    /// Velocity limit [units/s], if any.
    pub vmax: Option<Limit>,
    /// Acceleration limit [units/s²], if any.
    pub amax: Option<Limit>,
    /// The longest duration of one segment [s] (the solver's default without one).
    pub tau_max: Option<f64>,
    /// Indices (0-based) of the waypoints passed at rest.
    pub stops: Vec<usize>,
    /// The first waypoint's velocity (`d` entries) and the arrival [s] at which it is at
    /// `waypoints[0]`, if it moves.
    pub moving_first: Option<(Vec<f64>, f64)>,
}

/// The timing-optimal spline, as `secmpc timing --json` prints it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimingSolution {
    /// Duration of each segment [s].
    pub tau: Vec<f64>,
    /// Where a moving first waypoint is met, `x̂_1 + w (τ_1 − τ̂)` (`None`: it is fixed).
    pub intercept: Option<Vec<f64>>,
    /// Velocities at the interior waypoints `v_1..v_{K−1}` (`v_K = 0`).
    pub v: Vec<Vec<f64>>,
    /// Total time [s].
    pub total: f64,
    pub iterations: usize,
    /// `converged`, `max_iterations`, …
    pub status: &'static str,
    /// The first segment whose duration sits on `tau_max`: its optimum is longer than the
    /// cap allows (`None`: no duration is capped).
    pub capped: Option<usize>,
    /// Wall time to build the problem and solve it from a cold start [µs].
    pub solve_us: f64,
    /// Evenly spaced samples of the spline, when asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<Vec<TimingSample>>,
}

/// One spline sample: time [s], position, velocity and acceleration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimingSample {
    pub t: f64,
    pub x: Vec<f64>,
    pub xd: Vec<f64>,
    pub xdd: Vec<f64>,
}

impl TimingSolution {
    /// The JSON object `secmpc timing --json` prints (keys sorted).
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).unwrap_or_default()
    }
}

impl TimingInput {
    /// Validates a problem: `x0` has at least one entry (the dimension `d`), `v0` and every
    /// waypoint have `d`, there is at least one waypoint, every number is finite, `alpha` and
    /// the limits are positive and a per-dimension limit has `d` entries.
    ///
    /// # Errors
    /// A one-line message naming the bad argument.
    pub fn new(
        x0: Vec<f64>,
        v0: Vec<f64>,
        waypoints: &[Vec<f64>],
        alpha: f64,
        vmax: Option<Limit>,
        amax: Option<Limit>,
        tau_max: Option<f64>,
    ) -> Result<Self, String> {
        let dim = x0.len();
        if dim == 0 {
            return Err("`x0` must have at least one entry".into());
        }
        finite(&x0, "x0")?;
        if v0.len() != dim {
            return Err(format!("`v0` has {} entries, `x0` has {dim}", v0.len()));
        }
        finite(&v0, "v0")?;
        if waypoints.is_empty() {
            return Err("`waypoints` is empty: at least one waypoint is required".into());
        }
        for (k, w) in waypoints.iter().enumerate() {
            if w.len() != dim {
                return Err(format!("`waypoints[{k}]` has {} entries, `x0` has {dim}", w.len()));
            }
            finite(w, &format!("waypoints[{k}]"))?;
        }
        if !(alpha > 0.0 && alpha.is_finite()) {
            return Err(format!("`alpha` must be > 0, got {alpha}"));
        }
        for (l, what) in [(&vmax, "vmax"), (&amax, "amax")] {
            match l {
                Some(Limit::Uniform(x)) => positive(*x, what)?,
                Some(Limit::PerDimension(values)) => {
                    if values.len() != dim {
                        return Err(format!("`{what}` has {} entries, the problem has dimension {dim}", values.len()));
                    }
                    for (i, x) in values.iter().enumerate() {
                        positive(*x, &format!("{what}[{i}]"))?;
                    }
                }
                None => {}
            }
        }
        if let Some(t) = tau_max
            && !(t.is_finite() && t >= TimingSettings::default().tau_min)
        {
            return Err(format!(
                "`tau_max` must be a finite number ≥ {} s, got {t}",
                TimingSettings::default().tau_min
            ));
        }
        Ok(Self {
            x0,
            v0,
            waypoints: waypoints.concat(),
            alpha,
            vmax,
            amax,
            tau_max,
            stops: Vec::new(),
            moving_first: None,
        })
    }

    /// The same problem with its first waypoint moving at `velocity` (`d` entries, per second
    /// of a later arrival), at `waypoints[0]` for the arrival `at` [s]; neither: unchanged.
    ///
    /// # Errors
    /// Only one of the two, a velocity of the wrong length or not finite, or an arrival that is
    /// not a finite number ≥ 0.
    pub fn with_moving_first(self, velocity: Option<Vec<f64>>, at: Option<f64>) -> Result<Self, String> {
        let (velocity, at) = match (velocity, at) {
            (None, None) => return Ok(self),
            (Some(velocity), Some(at)) => (velocity, at),
            _ => return Err("`first_velocity` and `first_at` go together: give both or neither".into()),
        };
        let dim = self.x0.len();
        if velocity.len() != dim {
            return Err(format!("`first_velocity` has {} entries, `x0` has {dim}", velocity.len()));
        }
        finite(&velocity, "first_velocity")?;
        if !(at.is_finite() && at >= 0.0) {
            return Err(format!("`first_at` must be a finite number ≥ 0 [s], got {at}"));
        }
        Ok(Self { moving_first: Some((velocity, at)), ..self })
    }

    /// The same problem with the waypoints `stops` (0-based indices) passed at rest.
    ///
    /// # Errors
    /// An index that is negative or names no waypoint.
    pub fn with_stops(self, stops: &[i64]) -> Result<Self, String> {
        let count = self.waypoints.len() / self.x0.len();
        let stops = stops
            .iter()
            .enumerate()
            .map(|(i, &k)| match usize::try_from(k) {
                Ok(index) if index < count => Ok(index),
                Ok(_) => Err(format!("`stops[{i}]` is {k}: there is no such waypoint (indices 0–{})", count - 1)),
                Err(_) => Err(format!("`stops[{i}]` must be a waypoint index (an integer ≥ 0), got {k}")),
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { stops, ..self })
    }

    /// Parses and validates a problem file.
    ///
    /// # Errors
    /// A one-line message naming the bad key.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let value: Value = serde_json::from_str(text).map_err(|e| format!("malformed JSON: {e}"))?;
        let Value::Object(map) = value else {
            return Err("the top level must be a JSON object".into());
        };
        const KEYS: [&str; 10] =
            ["x0", "v0", "waypoints", "alpha", "vmax", "amax", "tau_max", "stops", "first_velocity", "first_at"];
        if let Some(key) = map.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(format!("unknown key `{key}` (expected {})", KEYS.join(", ")));
        }
        let x0 = vector(required(&map, "x0")?, "x0")?;
        let v0 = vector(required(&map, "v0")?, "v0")?;
        let Value::Array(list) = required(&map, "waypoints")? else {
            return Err("`waypoints` must be an array of arrays of numbers".into());
        };
        let waypoints: Vec<Vec<f64>> =
            list.iter().enumerate().map(|(k, w)| vector(w, &format!("waypoints[{k}]"))).collect::<Result<_, _>>()?;
        let alpha = number(required(&map, "alpha")?, "alpha")?;
        let limit = |what: &str| -> Result<Option<Limit>, String> {
            Ok(match map.get(what) {
                None => None,
                Some(v @ Value::Array(_)) => Some(Limit::PerDimension(vector(v, what)?)),
                Some(v) => Some(Limit::Uniform(number(v, what)?)),
            })
        };
        let tau_max = map.get("tau_max").map(|v| number(v, "tau_max")).transpose()?;
        let stops: Vec<i64> = match map.get("stops") {
            None => Vec::new(),
            Some(Value::Array(items)) => items
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    v.as_i64().ok_or_else(|| format!("`stops[{i}]` must be a waypoint index (an integer ≥ 0), got {v}"))
                })
                .collect::<Result<_, _>>()?,
            Some(_) => return Err("`stops` must be an array of waypoint indices".into()),
        };
        let first_velocity = map.get("first_velocity").map(|w| vector(w, "first_velocity")).transpose()?;
        let first_at = map.get("first_at").map(|v| number(v, "first_at")).transpose()?;
        Self::new(x0, v0, &waypoints, alpha, limit("vmax")?, limit("amax")?, tau_max)?
            .with_stops(&stops)?
            .with_moving_first(first_velocity, first_at)
    }

    /// Builds the problem and solves it from a cold start; with `samples: Some(n)`, adds `n`
    /// samples at `t_i = total · i/(n − 1)` (`t = 0` for `n = 1`).
    ///
    /// # Errors
    /// The solver rejects the settings or the data.
    pub fn solve(&self, samples: Option<usize>) -> Result<TimingSolution, String> {
        let dim = self.x0.len();
        let settings = TimingSettings {
            alpha: self.alpha,
            vmax: self.vmax.clone(),
            amax: self.amax.clone(),
            tau_max: self.tau_max.unwrap_or(TimingSettings::default().tau_max),
            ..TimingSettings::default()
        };
        let start = Instant::now();
        let mut solver = TimingSolver::new(dim, settings).map_err(|e| e.to_string())?;
        let count = self.waypoints.len() / dim;
        solver.set_stops(&(0..count).map(|k| self.stops.contains(&k)).collect::<Vec<_>>());
        if let Some((velocity, at)) = &self.moving_first {
            solver.set_motion(Some(velocity), *at).map_err(|e| e.to_string())?;
        }
        let stats = solver.solve(&self.x0, &self.v0, &self.waypoints).map_err(|e| e.to_string())?;
        let solve_us = start.elapsed().as_secs_f64() * 1e6;
        let intercept = self.moving_first.as_ref().map(|(velocity, at)| {
            let shift = solver.tau()[0] - at;
            self.waypoints[..dim].iter().zip(velocity).map(|(x, w)| x + w * shift).collect()
        });
        Ok(TimingSolution {
            tau: solver.tau().to_vec(),
            intercept,
            v: solver.velocities().chunks(dim).map(<[f64]>::to_vec).collect(),
            total: solver.total_time(),
            iterations: stats.iterations,
            status: stats.status.as_str(),
            capped: solver.capped_segment(),
            solve_us,
            samples: samples.map(|n| sample(&solver, n)).transpose().map_err(|e| e.to_string())?,
        })
    }
}

/// `n` samples at `t_i = total · i/(n − 1)` (`t = 0` for `n = 1`).
fn sample(solver: &TimingSolver, n: usize) -> Result<Vec<TimingSample>, secmpc_runtime::spline::SplineError> {
    let spline = solver.spline();
    let (dim, end) = (spline.dim(), spline.end_time());
    (0..n)
        .map(|i| {
            let t = if n > 1 { end * i as f64 / (n - 1) as f64 } else { 0.0 };
            let mut s = TimingSample { t, x: vec![0.0; dim], xd: vec![0.0; dim], xdd: vec![0.0; dim] };
            spline.eval(t, &mut s.x, &mut s.xd, &mut s.xdd)?;
            Ok(s)
        })
        .collect()
}

fn required<'a>(map: &'a Map<String, Value>, key: &str) -> Result<&'a Value, String> {
    map.get(key).ok_or_else(|| format!("missing key `{key}`"))
}

fn number(v: &Value, what: &str) -> Result<f64, String> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        Some(_) => Err(format!("`{what}` is not finite")),
        None => Err(format!("`{what}` must be a number, got {v}")),
    }
}

fn vector(v: &Value, what: &str) -> Result<Vec<f64>, String> {
    let Value::Array(items) = v else {
        return Err(format!("`{what}` must be an array of numbers"));
    };
    items.iter().enumerate().map(|(i, x)| number(x, &format!("{what}[{i}]"))).collect()
}

fn finite(values: &[f64], what: &str) -> Result<(), String> {
    match values.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!("`{what}[{i}]` is not finite")),
        None => Ok(()),
    }
}

fn positive(x: f64, what: &str) -> Result<(), String> {
    if x > 0.0 && x.is_finite() { Ok(()) } else { Err(format!("`{what}` must be > 0, got {x}")) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_valid_file_with_limits() {
        let input = TimingInput::from_json(
            r#"{"x0": [0, 1], "v0": [0, 0], "waypoints": [[1, 1], [2, 0]], "alpha": 0.5,
                "vmax": 2, "amax": [1, 3]}"#,
        )
        .expect("valid");
        assert_eq!(input.waypoints, vec![1.0, 1.0, 2.0, 0.0]);
        assert_eq!(input.vmax, Some(Limit::Uniform(2.0)));
        assert_eq!(input.amax, Some(Limit::PerDimension(vec![1.0, 3.0])));
    }

    #[test]
    fn each_bad_input_class_has_a_clear_message() {
        let base = r#""x0": [0], "v0": [0], "waypoints": [[1]]"#;
        for (text, expected) in [
            ("{", "malformed JSON"),
            ("[1]", "top level"),
            (r#"{"v0": [0], "waypoints": [[1]], "alpha": 1}"#, "missing key `x0`"),
            (r#"{"x0": [0], "waypoints": [[1]], "alpha": 1}"#, "missing key `v0`"),
            (r#"{"x0": [0], "v0": [0], "alpha": 1}"#, "missing key `waypoints`"),
            (&format!("{{{base}}}"), "missing key `alpha`"),
            (r#"{"x0": [0], "v0": [0], "waypoints": [], "alpha": 1}"#, "empty"),
            (r#"{"x0": [0, 0], "v0": [0, 0], "waypoints": [[1, 1], [1]], "alpha": 1}"#, "`waypoints[1]` has 1"),
            (r#"{"x0": [0, 0], "v0": [0], "waypoints": [[1, 1]], "alpha": 1}"#, "`v0` has 1"),
            (&format!("{{{base}, \"alpha\": 0}}"), "`alpha` must be > 0"),
            (&format!("{{{base}, \"alpha\": -1}}"), "`alpha` must be > 0"),
            (&format!("{{{base}, \"alpha\": \"NaN\"}}"), "must be a number"),
            (&format!("{{{base}, \"alpha\": 1e999}}"), "malformed JSON"),
            (&format!("{{{base}, \"alpha\": 1, \"vmax\": 0}}"), "`vmax` must be > 0"),
            (&format!("{{{base}, \"alpha\": 1, \"amax\": [-1]}}"), "`amax[0]` must be > 0"),
            (&format!("{{{base}, \"alpha\": 1, \"vmax\": [1, 2]}}"), "`vmax` has 2 entries"),
            (&format!("{{{base}, \"alpha\": 1, \"vmx\": 1}}"), "unknown key `vmx`"),
            (r#"{"x0": [], "v0": [], "waypoints": [[]], "alpha": 1}"#, "at least one entry"),
            (
                &format!("{{{base}, \"alpha\": 1, \"stops\": [1]}}"),
                "`stops[0]` is 1: there is no such waypoint (indices 0–0)",
            ),
            (&format!("{{{base}, \"alpha\": 1, \"stops\": [-1]}}"), "`stops[0]` must be a waypoint index"),
            (&format!("{{{base}, \"alpha\": 1, \"stops\": [0.5]}}"), "`stops[0]` must be a waypoint index"),
            (&format!("{{{base}, \"alpha\": 1, \"stops\": 0}}"), "`stops` must be an array"),
            (&format!("{{{base}, \"alpha\": 1, \"first_velocity\": [1]}}"), "go together"),
            (&format!("{{{base}, \"alpha\": 1, \"first_at\": 1}}"), "go together"),
            (
                &format!("{{{base}, \"alpha\": 1, \"first_velocity\": [1, 2], \"first_at\": 1}}"),
                "`first_velocity` has 2 entries",
            ),
            (&format!("{{{base}, \"alpha\": 1, \"first_velocity\": [1], \"first_at\": -1}}"), "`first_at` must be"),
        ] {
            let err = TimingInput::from_json(text).expect_err(text);
            assert!(err.contains(expected), "{text}: {err}");
            assert!(!err.contains('\n'), "one line: {err}");
        }
    }

    #[test]
    fn arguments_are_checked_like_a_file() {
        let bad = |x0: f64, alpha: f64, vmax: Option<Limit>| {
            TimingInput::new(vec![x0], vec![0.0], &[vec![1.0]], alpha, vmax, None, None).expect_err("invalid")
        };
        assert!(bad(f64::NAN, 1.0, None).contains("`x0[0]` is not finite"));
        assert!(bad(0.0, f64::INFINITY, None).contains("`alpha` must be > 0"));
        assert!(bad(0.0, 1.0, Some(Limit::Uniform(f64::NAN))).contains("`vmax` must be > 0"));
        let ok = TimingInput::new(vec![0.0], vec![0.0], &[vec![1.0]], 1.0, None, None, None).expect("valid");
        let solution = ok.solve(Some(3)).expect("solves");
        assert_eq!(solution.status, "converged");
        assert_eq!(solution.samples.map(|s| s.len()), Some(3));
    }

    #[test]
    fn a_stop_is_passed_at_rest_and_costs_time() {
        let text = |stops: &str| {
            format!(r#"{{"x0": [0], "v0": [0], "waypoints": [[1], [2], [3]], "alpha": 1, "stops": [{stops}]}}"#)
        };
        let free = TimingInput::from_json(&text("")).expect("valid").solve(None).expect("solves");
        let stopped = TimingInput::from_json(&text("1")).expect("valid").solve(None).expect("solves");
        assert!(free.v[1][0] > 0.1, "{free:?}");
        assert_eq!(stopped.v[1], [0.0]);
        assert!(stopped.v[0][0] > 0.1);
        assert!(stopped.total > free.total + 0.1, "{} vs {}", stopped.total, free.total);
    }

    #[test]
    fn a_moving_first_waypoint_is_met_where_it_is_whatever_arrival_it_was_given_for() {
        // A waypoint receding at 0.3 from 1.0 at t = 0, given for the arrivals 1 s and 2 s.
        let solve = |at: f64| {
            let text = format!(
                r#"{{"x0": [0], "v0": [0], "waypoints": [[{}]], "alpha": 1, "first_velocity": [0.3], "first_at": {at}}}"#,
                1.0 + 0.3 * at
            );
            TimingInput::from_json(&text).expect("valid").solve(None).expect("solves")
        };
        let (early, late) = (solve(1.0), solve(2.0));
        assert_eq!(early.status, "converged");
        assert!((early.tau[0] - late.tau[0]).abs() < 1e-8, "{early:?} vs {late:?}");
        let met = early.intercept.expect("moving")[0];
        assert!((met - (1.0 + 0.3 * early.tau[0])).abs() < 1e-12, "met at {met}");
        let fixed = TimingInput::from_json(r#"{"x0": [0], "v0": [0], "waypoints": [[1]], "alpha": 1}"#)
            .expect("valid")
            .solve(None)
            .expect("solves");
        assert_eq!(fixed.intercept, None);
        assert!(early.tau[0] > fixed.tau[0], "a receding waypoint takes longer: {} vs {}", early.tau[0], fixed.tau[0]);
    }
}
