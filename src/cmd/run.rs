//! `secmpc run FILE [--scenario NAME] [--seed N] [--duration S] [--cycle S] [--log OUT.mcap]
//! [--trials N [--jobs J]] [--json] [--quiet] [--plant NAME=VALUE]...`: the controller against
//! the built-in plant, once or as Monte-Carlo trials (seeds `N … N+trials−1`, aggregated by
//! `secmpc::sim::trials`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::runtime::program::Program;
use secmpc::sim::log::McapLogger;
use secmpc::sim::plant::PlantConfig;
use secmpc::sim::sim::{RunConfig, Summary, run};
use secmpc::sim::trials::{Report, run_trials};

/// Arguments of `secmpc run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// A `.seq` file or a compiled `.json` program.
    pub file: PathBuf,
    /// The scenario of scripted perturbations (default: none).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Seed of the plant's noise, random walks and the scenario's random values (with
    /// `--trials`: the first seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run this many trials (seeds SEED, SEED+1, …) in parallel and print their statistics.
    #[arg(long, value_name = "N", conflicts_with = "log")]
    pub trials: Option<usize>,
    /// Worker threads for `--trials` (default: one per core).
    #[arg(long, value_name = "J", requires = "trials")]
    pub jobs: Option<usize>,
    /// Simulated time limit [s] (default: 60, or 2.5 per phase of a longer plan).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Control cycle [s].
    #[arg(long, default_value_t = 0.03)]
    pub cycle: f64,
    /// For a repeating skeleton: laps that make a success.
    #[arg(long, default_value_t = 2)]
    pub laps: usize,
    /// Wall-time budget of one controller cycle [ms], shared by the three solves (each
    /// returns its best iterate when its share is spent).
    #[arg(long, value_name = "MS")]
    pub budget: Option<f64>,
    /// Write an MCAP log (opens in Foxglove).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    /// A plant setting, e.g. `--plant delay=0.02 --plant sensing_noise=0.005` (see
    /// `secmpc::sim::plant::PlantConfig`).
    #[arg(long = "plant", value_name = "NAME=VALUE")]
    pub plant: Vec<String>,
}

/// The plant settings with the `--plant NAME=VALUE` overrides applied.
fn plant_config(overrides: &[String]) -> Result<PlantConfig, String> {
    let mut config = PlantConfig::default();
    for item in overrides {
        let (name, value) = item.split_once('=').ok_or_else(|| format!("`--plant {item}`: expected NAME=VALUE"))?;
        let value: f64 = value.trim().parse().map_err(|_| format!("`--plant {item}`: `{value}` is not a number"))?;
        config.set(name.trim(), value).map_err(|e| format!("`--plant {item}`: {e}"))?;
    }
    Ok(config)
}

/// Exit 0 on success (with `--trials`: every trial succeeded), 3 if the task was not
/// completed in the duration (in some trial), 1 on errors.
pub fn run_cmd(args: &RunArgs) -> ExitCode {
    let (program, sources) = match load(&args.file) {
        Ok(p) => p,
        Err(e) => {
            eprint!("{e}");
            return ExitCode::from(1);
        }
    };
    let config = match run_config(args, &program) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    match args.trials {
        Some(n) => trials_cmd(args, &program, &config, n),
        None => single_cmd(args, &program, &sources, &config),
    }
}

/// The run's settings from the arguments.
fn run_config(args: &RunArgs, program: &Program) -> Result<RunConfig, String> {
    let plant = plant_config(&args.plant)?;
    let budget = match args.budget {
        Some(ms) if !(ms > 0.0 && ms <= 10_000.0) => {
            return Err(format!("`--budget {ms}`: the cycle budget must be in (0, 10000] ms"));
        }
        Some(ms) => Some(std::time::Duration::from_secs_f64(ms * 1e-3)),
        None => None,
    };
    let controller = secmpc::runtime::controller::Settings { cycle_budget: budget, ..Default::default() };
    Ok(RunConfig {
        controller,
        plant,
        cycle: args.cycle,
        duration: args.duration.unwrap_or_else(|| RunConfig::default_duration(program)),
        seed: args.seed,
        scenario: args.scenario.clone(),
        laps: args.laps,
    })
}

/// `--trials N`: the runs in parallel, a progress bar, then the table or the JSON report.
fn trials_cmd(args: &RunArgs, program: &Program, config: &RunConfig, n: usize) -> ExitCode {
    let progress = (!args.quiet && !args.json && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(n as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials  {msg}  ({elapsed}, ~{eta} left)")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let failed = std::sync::atomic::AtomicUsize::new(0);
    let result = run_trials(program, config, n, args.jobs.unwrap_or(0), |s| {
        if let Some(bar) = &progress {
            if !s.success {
                let f = failed.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                bar.set_message(format!("{f} failed"));
            }
            bar.inc(1);
        }
    });
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if args.json {
        super::emit(&(serde_json::to_string(&report).unwrap_or_default() + "\n"));
    } else {
        let scenario = config.scenario.as_deref().unwrap_or("none");
        print_report(&format!("{} --scenario {scenario}", args.file.display()), config.seed, &report);
    }
    if report.successes == report.trials { ExitCode::SUCCESS } else { ExitCode::from(3) }
}

fn print_report(what: &str, first_seed: u64, r: &Report) {
    use std::fmt::Write;
    let mut t = String::new();
    let last = first_seed + r.trials as u64 - 1;
    let _ = writeln!(
        t,
        "{what}: {}/{} trials succeeded ({:.1} %, 95 % interval {:.1}–{:.1} %; seeds {first_seed}–{last})",
        r.successes,
        r.trials,
        100.0 * r.rate,
        100.0 * r.ci95[0],
        100.0 * r.ci95[1]
    );
    match r.time_s {
        Some(ts) => {
            let _ =
                writeln!(t, "  time (successes)   median {:.2} s, p90 {:.2} s, max {:.2} s", ts.median, ts.p90, ts.max);
        }
        None => {
            let _ = writeln!(t, "  time (successes)   -");
        }
    }
    let _ = writeln!(t, "  backtracks         median {}, max {}", r.backtracks.median, r.backtracks.max);
    let _ = writeln!(
        t,
        "  cycle time         median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        r.cycle_us.median, r.cycle_us.p99, r.cycle_us.max
    );
    for f in &r.failures {
        let reason = f.reason.as_ref().map_or_else(|| "?".to_string(), ToString::to_string);
        let _ = writeln!(t, "  failed: seed {:<6} {reason}, in phase {} at {:.2} s", f.seed, f.phase, f.time_s);
    }
    super::emit(&t);
}

/// One run, with its progress line and optional log.
fn single_cmd(args: &RunArgs, program: &Program, sources: &[(String, String)], config: &RunConfig) -> ExitCode {
    let mut logger = match &args.log {
        Some(path) => match McapLogger::create(path, program, sources) {
            Ok(l) => Some(l),
            Err(e) => {
                eprintln!("error: `{}`: {e}", path.display());
                return ExitCode::from(1);
            }
        },
        None => None,
    };
    let mut log_error = None;
    let progress = (!args.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        bar
    });
    let result = run(program, config, |r| {
        if let Some(l) = &mut logger
            && log_error.is_none()
            && let Err(e) = l.record(r)
        {
            log_error = Some(e);
        }
        if let Some(bar) = &progress
            && r.summary.cycles % 10 == 0
        {
            bar.set_message(format!(
                "t = {:6.2} s  phase {:<24} backtracks {}  re-targets {}",
                r.summary.time_s, program.phases[r.command.phase].name, r.summary.backtracks, r.summary.retargets
            ));
            bar.tick();
        }
    });
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    let summary = match result {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(l) = logger {
        let written = l.finish();
        if let Some(e) = log_error.map(Err).unwrap_or(written.map(|_| ())).err() {
            eprintln!("error: the log: {e}");
            return ExitCode::from(1);
        }
    }
    if args.json {
        super::emit(&(serde_json::to_string(&summary).unwrap_or_default() + "\n"));
    } else {
        print_summary(&args.file.display().to_string(), &summary);
    }
    if summary.success { ExitCode::SUCCESS } else { ExitCode::from(3) }
}

fn print_summary(file: &str, s: &Summary) {
    use std::fmt::Write;
    let verdict = match &s.reason {
        None if s.success => "success".to_string(),
        None => "not completed".to_string(),
        Some(reason) => format!("not completed ({reason}, in phase {})", s.phase),
    };
    let laps = if s.laps > 0 { format!(" ({} laps)", s.laps) } else { String::new() };
    let mut t = String::new();
    let _ = writeln!(t, "{file}: {verdict} after {:.2} s simulated", s.time_s);
    let _ = writeln!(t, "  phases completed   {}{laps}", s.phases);
    let _ = writeln!(t, "  backtracks         {}", s.backtracks);
    let _ = writeln!(t, "  re-targets         {}", s.retargets);
    let _ = writeln!(t, "  infeasible cycles  {}", s.infeasible_cycles);
    let _ = writeln!(t, "  perturbations      {}", s.perturbations);
    for v in &s.perturbation_values {
        let value = match v.value {
            secmpc::sim::perturbation::Drawn::Scalar(x) => format!("{x:.4}"),
            secmpc::sim::perturbation::Drawn::Vector([x, y, z]) => format!("({x:.4}, {y:.4}, {z:.4})"),
        };
        let _ = writeln!(t, "    event {} {:<18} {value}", v.event, v.name);
    }
    if !s.events.is_empty() {
        let _ = writeln!(t, "  events             {}", s.events.join(", "));
    }
    let _ = writeln!(t, "  final violation    {:.3} (of the tolerance)", s.final_violation);
    let _ = writeln!(t, "  running violation  {:.3} (worst cycle, of the tolerance)", s.running_violation);
    let _ = writeln!(t, "  joint speed        {:.3} (fastest commanded, of the limit)", s.joint_limit_ratio.velocity);
    let _ =
        writeln!(t, "  joint acceleration {:.3} (largest commanded, of the limit)", s.joint_limit_ratio.acceleration);
    let _ = writeln!(
        t,
        "  cycle time         median {:.0} µs, p99 {:.0} µs, max {:.0} µs ({} cycles)",
        s.cycle_us.median, s.cycle_us.p99, s.cycle_us.max, s.cycles
    );
    super::emit(&t);
}

/// The program and its sources (name, text) from a `.seq` or compiled `.json` file; a `.seq`
/// file's warnings (a target out of reach, …) are printed to stderr before the run.
fn load(path: &std::path::Path) -> Result<(Program, Vec<(String, String)>), String> {
    if path.extension().is_some_and(|e| e == "json") {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("error: cannot read `{}`: {e}\n", path.display()))?;
        let program = Program::from_json(&text).map_err(|e| format!("error: {}: {e}\n", path.display()))?;
        return Ok((program, vec![(path.display().to_string(), text)]));
    }
    let c = secmpc::compile(path);
    let renderer = secmpc::dsl::Renderer::new(std::io::stderr().is_terminal());
    match c.program {
        Some(p) if !c.has_errors() => {
            eprint!("{}", renderer.render_all(&c.sources, &c.diagnostics));
            let sources = c.sources.files().map(|(_, f)| (f.name.clone(), f.text.to_string())).collect();
            Ok((p, sources))
        }
        _ => Err(renderer.render_all(&c.sources, &c.diagnostics)),
    }
}
