//! `secmpc timing FILE.json [--json] [--samples N]`: solve one timing problem from a cold
//! start and print the timing-optimal spline (the problem format and the solution are
//! [`secmpc::timing`]'s). Bad input is a one-line error on stderr and exit code 1; a solve
//! that does not converge is reported with its status and exit code 0.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::timing::TimingInput;

/// Arguments of `secmpc timing`.
#[derive(Debug, clap::Args)]
pub struct TimingArgs {
    /// The problem file: {"x0": [..], "v0": [..], "waypoints": [[..], ..], "alpha": 1.0},
    /// optionally with "vmax" and "amax" (a number, or one number per dimension) and
    /// "tau_max" (the longest duration of one segment [s], default 100), "stops" (the
    /// 0-based indices of waypoints passed at rest) and "first_velocity" with "first_at" (the
    /// first waypoint moves at that velocity and is at waypoints[0] for the arrival first_at [s]).
    pub file: PathBuf,
    /// Print one JSON object (keys tau, intercept, v, total, iterations, status, capped,
    /// solve_us, and samples with --samples) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Add N samples (t, x, ẋ, ẍ) of the spline, evenly spaced over [0, total].
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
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
    let solution = TimingInput::from_json(&text)?.solve(args.samples)?;
    if args.json {
        return Ok(format!("{}\n", solution.to_json()));
    }
    let mut out = String::new();
    let vector = |v: &[f64]| {
        let items: Vec<String> = v.iter().map(|x| format!("{x:.9}")).collect();
        format!("[{}]", items.join(", "))
    };
    let _ = writeln!(out, "status      {}", solution.status);
    let _ = writeln!(out, "iterations  {}", solution.iterations);
    let _ = writeln!(out, "total       {:.9} s", solution.total);
    let _ = writeln!(out, "tau         {} s", vector(&solution.tau));
    if let Some(intercept) = &solution.intercept {
        let _ = writeln!(out, "intercept   {}  (where the moving first waypoint is met)", vector(intercept));
    }
    let listed: Vec<String> = solution.v.iter().map(|r| vector(r)).collect();
    let _ = writeln!(out, "v           [{}]  (v_1..v_K-1; v_K = 0)", listed.join(", "));
    let _ = writeln!(out, "solve_us    {:.1}", solution.solve_us);
    if let Some(k) = solution.capped {
        let _ = writeln!(
            out,
            "warning     segment {k} is timed at tau_max ({:.3} s): its optimum is longer; raise \"tau_max\"",
            solution.tau[k]
        );
    }
    if let Some(samples) = &solution.samples {
        let _ = writeln!(out, "samples     t, x, xd, xdd");
        for s in samples {
            let _ = writeln!(out, "  {:.6}  {}  {}  {}", s.t, vector(&s.x), vector(&s.xd), vector(&s.xdd));
        }
    }
    Ok(out)
}
