//! `secmpc timing FILE.json [--json] [--samples N]`: solve one timing problem from a cold
//! start and print the timing-optimal spline.
//!
//! The file holds `{"x0": […], "v0": […], "waypoints": [[…], …], "alpha": α}` and optionally
//! `"vmax"` and `"amax"`, each a positive number (every dimension) or an array with one
//! positive number per dimension. The output gives the durations `tau`, the interior
//! velocities `v` (`v_1..v_{K−1}`; `v_K = 0`), the total time, the iteration count, the
//! solver status, and `solve_us`: the wall time to build the problem and solve it from a cold
//! start, as a fresh MPC solve would. Bad input is a one-line error on stderr and exit code 1;
//! a solve that does not converge is reported with its status and exit code 0.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use secmpc_runtime::problems::timing::{Limit, TimingSettings, TimingSolver};
use serde_json::{Map, Value, json};

/// Arguments of `secmpc timing`.
#[derive(Debug, clap::Args)]
pub struct TimingArgs {
    /// The problem file: {"x0": [..], "v0": [..], "waypoints": [[..], ..], "alpha": 1.0},
    /// optionally with "vmax" and "amax" (a number, or one number per dimension).
    pub file: PathBuf,
    /// Print one JSON object (keys tau, v, total, iterations, status, solve_us, and samples
    /// with --samples) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Add N samples (t, x, ẋ, ẍ) of the spline, evenly spaced over [0, total].
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
}

/// A validated problem file.
#[derive(Debug)]
struct Input {
    x0: Vec<f64>,
    v0: Vec<f64>,
    /// `K×d`, row-major.
    waypoints: Vec<f64>,
    alpha: f64,
    vmax: Option<Limit>,
    amax: Option<Limit>,
}

/// Runs `secmpc timing`.
pub fn run(args: &TimingArgs) -> ExitCode {
    match solve(args) {
        Ok(text) => {
            super::emit(&text);
            ExitCode::SUCCESS
        }
        Err(message) => {
            eprintln!("error: {}: {message}", args.file.display());
            ExitCode::FAILURE
        }
    }
}

/// Reads, solves and formats; every failure is a one-line message.
fn solve(args: &TimingArgs) -> Result<String, String> {
    let text = std::fs::read_to_string(&args.file).map_err(|e| format!("cannot read the file: {e}"))?;
    let input = parse(&text)?;
    let dim = input.x0.len();
    let settings =
        TimingSettings { alpha: input.alpha, vmax: input.vmax, amax: input.amax, ..TimingSettings::default() };
    let start = Instant::now();
    let mut solver = TimingSolver::new(dim, settings).map_err(|e| e.to_string())?;
    let stats = solver.solve(&input.x0, &input.v0, &input.waypoints).map_err(|e| e.to_string())?;
    let solve_us = start.elapsed().as_secs_f64() * 1e6;

    let rows = |values: &[f64]| -> Vec<Vec<f64>> { values.chunks(dim).map(<[f64]>::to_vec).collect() };
    let tau = solver.tau().to_vec();
    let v = rows(solver.velocities());
    let total = solver.total_time();
    let samples = match args.samples {
        Some(n) => Some(sample(&solver, n).map_err(|e| e.to_string())?),
        None => None,
    };
    if args.json {
        let mut out = json!({
            "tau": tau,
            "v": v,
            "total": total,
            "iterations": stats.iterations,
            "status": stats.status.as_str(),
            "solve_us": solve_us,
        });
        if let (Some(samples), Some(map)) = (samples, out.as_object_mut()) {
            let list: Vec<Value> =
                samples.iter().map(|s| json!({"t": s.t, "x": s.x, "xd": s.xd, "xdd": s.xdd})).collect();
            map.insert("samples".into(), Value::Array(list));
        }
        return Ok(format!("{out}\n"));
    }
    let mut out = String::new();
    let vector = |v: &[f64]| {
        let items: Vec<String> = v.iter().map(|x| format!("{x:.9}")).collect();
        format!("[{}]", items.join(", "))
    };
    let _ = writeln!(out, "status      {}", stats.status);
    let _ = writeln!(out, "iterations  {}", stats.iterations);
    let _ = writeln!(out, "total       {total:.9} s");
    let _ = writeln!(out, "tau         {} s", vector(&tau));
    let listed: Vec<String> = v.iter().map(|r| vector(r)).collect();
    let _ = writeln!(out, "v           [{}]  (v_1..v_K-1; v_K = 0)", listed.join(", "));
    let _ = writeln!(out, "solve_us    {solve_us:.1}");
    if let Some(samples) = samples {
        let _ = writeln!(out, "samples     t, x, xd, xdd");
        for s in samples {
            let _ = writeln!(out, "  {:.6}  {}  {}  {}", s.t, vector(&s.x), vector(&s.xd), vector(&s.xdd));
        }
    }
    Ok(out)
}

/// One spline sample.
#[derive(Debug)]
struct Sample {
    t: f64,
    x: Vec<f64>,
    xd: Vec<f64>,
    xdd: Vec<f64>,
}

/// `n` samples at `t_i = total · i/(n − 1)` (`t = 0` for `n = 1`).
fn sample(solver: &TimingSolver, n: usize) -> Result<Vec<Sample>, secmpc_runtime::spline::SplineError> {
    let spline = solver.spline();
    let (dim, end) = (spline.dim(), spline.end_time());
    (0..n)
        .map(|i| {
            let t = if n > 1 { end * i as f64 / (n - 1) as f64 } else { 0.0 };
            let mut s = Sample { t, x: vec![0.0; dim], xd: vec![0.0; dim], xdd: vec![0.0; dim] };
            spline.eval(t, &mut s.x, &mut s.xd, &mut s.xdd)?;
            Ok(s)
        })
        .collect()
}

/// Parses and validates a problem file.
fn parse(text: &str) -> Result<Input, String> {
    let value: Value = serde_json::from_str(text).map_err(|e| format!("malformed JSON: {e}"))?;
    let Value::Object(map) = value else {
        return Err("the top level must be a JSON object".into());
    };
    const KEYS: [&str; 6] = ["x0", "v0", "waypoints", "alpha", "vmax", "amax"];
    if let Some(key) = map.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(format!("unknown key `{key}` (expected {})", KEYS.join(", ")));
    }
    let x0 = vector(required(&map, "x0")?, "x0")?;
    let dim = x0.len();
    if dim == 0 {
        return Err("`x0` must have at least one entry".into());
    }
    let v0 = vector(required(&map, "v0")?, "v0")?;
    if v0.len() != dim {
        return Err(format!("`v0` has {} entries, `x0` has {dim}", v0.len()));
    }
    let Value::Array(list) = required(&map, "waypoints")? else {
        return Err("`waypoints` must be an array of arrays of numbers".into());
    };
    if list.is_empty() {
        return Err("`waypoints` is empty: at least one waypoint is required".into());
    }
    let mut waypoints = Vec::with_capacity(list.len() * dim);
    for (k, w) in list.iter().enumerate() {
        let what = format!("waypoints[{k}]");
        let w = vector(w, &what)?;
        if w.len() != dim {
            return Err(format!("`{what}` has {} entries, `x0` has {dim}", w.len()));
        }
        waypoints.extend(w);
    }
    let alpha = number(required(&map, "alpha")?, "alpha")?;
    if alpha <= 0.0 {
        return Err(format!("`alpha` must be > 0, got {alpha}"));
    }
    let vmax = map.get("vmax").map(|v| limit(v, "vmax", dim)).transpose()?;
    let amax = map.get("amax").map(|v| limit(v, "amax", dim)).transpose()?;
    Ok(Input { x0, v0, waypoints, alpha, vmax, amax })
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

/// A positive number, or an array of `dim` positive numbers.
fn limit(v: &Value, what: &str, dim: usize) -> Result<Limit, String> {
    let positive = |x: f64, name: &str| {
        if x > 0.0 { Ok(x) } else { Err(format!("`{name}` must be > 0, got {x}")) }
    };
    match v {
        Value::Array(_) => {
            let values = vector(v, what)?;
            if values.len() != dim {
                return Err(format!("`{what}` has {} entries, the problem has dimension {dim}", values.len()));
            }
            for (i, x) in values.iter().enumerate() {
                positive(*x, &format!("{what}[{i}]"))?;
            }
            Ok(Limit::PerDimension(values))
        }
        _ => Ok(Limit::Uniform(positive(number(v, what)?, what)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_valid_file_with_limits() {
        let input = parse(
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
        ] {
            let err = parse(text).expect_err(text);
            assert!(err.contains(expected), "{text}: {err}");
            assert!(!err.contains('\n'), "one line: {err}");
        }
    }
}
