//! `secmpc paper fig5a|fig5b|fig5c|hunting [--out DIR] [--json]`: reproduce one of the paper's
//! analytic studies (§VI-D) and write its figure (PNG, SVG) and data (CSV) into DIR.
//!
//! The text output gives the key numbers and the files written; `--json` prints the study's
//! summary (for `hunting`: `full` and `one_phase` with `mean` and `std`, `ratio`, `trials`,
//! and per-trial times) with a `files` list. Exit status 0 on success, 1 when the study
//! cannot run or its files cannot be written, 2 on usage errors.

use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::paper::approach::{Fig5b, Fig5c};
use secmpc::paper::hunting::{HostLoop, Hunting, Params};
use secmpc::paper::needle::Fig5a;
use secmpc::paper::{self, PaperError, Study};
use serde_json::Value;

/// The studies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StudyName {
    /// Timing-optimal 2-D paths through (0, 0) then (0, 1), start velocities (0, 1) and (0, 2).
    Fig5a,
    /// 1-D acceleration from x = 1, v = 1: SECMPC closed loop (0.1 s cycles) vs regulators.
    Fig5b,
    /// 1-D time to go over x0 ∈ [−5, 5] at v0 = 1.
    Fig5c,
    /// Five perturbed waypoints: full sequence vs five one-phase approaches.
    Hunting,
}

/// Arguments of `secmpc paper`.
#[derive(Debug, clap::Args)]
pub struct PaperArgs {
    /// Which study.
    #[arg(value_enum)]
    pub study: StudyName,
    /// Directory for the PNG, SVG and CSV files (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out/paper")]
    pub out: PathBuf,
    /// Print the summary as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// hunting: number of trials.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub trials: u64,
    /// hunting: seed of the first trial (trial i uses SEED + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// hunting: control cycle [s], a multiple of 1 ms.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.1)]
    pub cycle: f64,
    /// hunting: perturbation standard deviation per coordinate [m].
    #[arg(long, value_name = "METRES", default_value_t = 0.05)]
    pub sigma: f64,
    /// hunting: draw the waypoints from the authors' box [−0.5, 0.5]² × [0.5, 1.5] instead
    /// of the paper text's [−1, 1]³.
    #[arg(long)]
    pub authors_box: bool,
    /// hunting: how the host runs the controller: `early-cycles` observes every 1 ms plant
    /// step and cycles at once on one that shows the plan stale; `fixed-rate` observes every
    /// step but cycles only at the period; `cycles-only` shows the state only at the cycles.
    #[arg(long, value_name = "LOOP", default_value = "early-cycles", value_parser = host_loop)]
    pub host: HostLoop,
}

/// Parses `--host` by the names of [`HostLoop::ALL`].
fn host_loop(name: &str) -> Result<HostLoop, String> {
    HostLoop::ALL.into_iter().find(|h| h.name() == name).ok_or_else(|| {
        let names: Vec<&str> = HostLoop::ALL.iter().map(|h| h.name()).collect();
        format!("expected one of: {}", names.join(", "))
    })
}

/// Runs `secmpc paper`.
pub fn run(args: &PaperArgs) -> ExitCode {
    match report(args) {
        Ok(text) => {
            super::emit(&text);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Runs the study, writes its files and formats the report.
fn report(args: &PaperArgs) -> Result<String, PaperError> {
    let study: Box<dyn Study> = match args.study {
        StudyName::Fig5a => Box::new(Fig5a::run(&[[0.0, 1.0], [0.0, 2.0]])?),
        StudyName::Fig5b => Box::new(Fig5b::run(1.0, 1.0, 0.1, 5.0)?),
        StudyName::Fig5c => Box::new(Fig5c::run(1.0)?),
        StudyName::Hunting => {
            let trials = usize::try_from(args.trials).map_err(|_| PaperError::Invalid("too many trials"))?;
            let params = Params {
                trials,
                seed: args.seed,
                cycle: args.cycle,
                sigma: args.sigma,
                host: args.host,
                ..Params::default()
            };
            Box::new(Hunting::run(&if args.authors_box { params.authors_box() } else { params })?)
        }
    };
    let files = paper::write(study.as_ref(), &args.out)?;
    if args.json {
        let mut summary = study.summary();
        if let Some(map) = summary.as_object_mut() {
            let list = files.iter().map(|f| Value::String(f.display().to_string())).collect();
            map.insert("files".into(), Value::Array(list));
        }
        return Ok(format!("{summary}\n"));
    }
    let mut text = study.describe();
    text.push_str("wrote:\n");
    for f in &files {
        text.push_str(&format!("  {}\n", f.display()));
    }
    Ok(text)
}
