//! Per-cycle time of the controller on the examples. Each task is run to completion again and
//! again (a fresh controller each time; building it is not timed) until 500 cycles are
//! measured; the first, cold cycle of each run is included. Prints median, p99 and max, and
//! for each sub-problem the median solve time and Newton steps over the cycles that solved it
//! (where the cycle goes).
//!
//! Two kinds of host:
//! - **perfect tracking** (`@ CYCLE s`): the robot follows every command exactly and the
//!   objects stay where the program puts them. A pushed box never moves, so push.seq's slide
//!   pushes against it until the 500 cycles are spent: a stalled push, not a push.
//! - **plant replay** (`in the plant`): `secmpc run`'s built-in plant (rapier contact, 1 mm
//!   sensing noise, 0.03 s cycles) runs the task once at seed 0, recording what the controller
//!   observed each cycle; those observations are then fed to fresh controllers, which replay
//!   the run's cycles exactly (the bench checks the phases match). Only the controller is
//!   timed, with the plant's physics not in between, so the caches are warmer than in `run`.
//!
//! The UR5 rows are `examples/ur5_table.seq` (example-robot-data's UR5 with its meshes, `pip
//! install example-robot-data`) with its `running clear(ur5, table, margin: 0.02)`, without
//! it, and with `no_self_collision(ur5)` (the UR5's SRDF) added, so their differences are what
//! the clearance costs (seven hull–box pairs, and the link pairs, per evaluation).
//!
//! `cargo bench --bench controller [-- FILTER]`: with a filter, only the rows whose task names
//! contain it (`-- "push.seq in the plant"`), e.g. to alternate two builds' binaries quickly or
//! to count one row's instructions under `valgrind --tool=callgrind`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use secmpc::runtime::controller::{Command as ControllerCommand, Controller, Observation, Settings};
use secmpc::runtime::program::{Pose, Program};
use secmpc::sim::sim::{RunConfig, Simulation};
use secmpc::sim::tracking::PerfectTracking;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

/// Per-cycle wall times, and each sub-problem's solve time [µs] and Newton steps in the
/// cycles that solved it (waypoints, timing, short path).
struct Measured {
    cycles: Vec<Duration>,
    runs: usize,
    solves: [Vec<(f64, usize)>; 3],
}

impl Measured {
    fn new(count: usize) -> Self {
        Self { cycles: Vec::with_capacity(count), runs: 0, solves: Default::default() }
    }

    fn record(&mut self, elapsed: Duration, command: &ControllerCommand) {
        self.cycles.push(elapsed);
        let stats = command.stats;
        for (solves, s) in self.solves.iter_mut().zip([stats.waypoints, stats.timing, stats.short_path]) {
            solves.extend(s.map(|s| (s.time.as_secs_f64() * 1e6, s.iterations)));
        }
    }
}

/// `count` cycles under perfect tracking at `cycle` [s].
fn measure_tracking(program: &Program, cycle: f64, count: usize) -> Measured {
    let mut m = Measured::new(count);
    while m.cycles.len() < count {
        let mut host = PerfectTracking::new(program, Settings::default()).expect("controller");
        m.runs += 1;
        for _ in 0..1000 {
            let start = Instant::now();
            let command = host.cycle().expect("cycle");
            let elapsed = start.elapsed();
            m.record(elapsed, command);
            let done = command.done;
            host.follow(cycle, 1, |_, _, _| {});
            if done || m.cycles.len() >= count {
                break;
            }
        }
    }
    m
}

/// One observation of a plant run, owned, with the phase the controller was in after it.
struct Recorded {
    time: f64,
    q: Vec<f64>,
    qdot: Vec<f64>,
    objects: Vec<Option<Pose>>,
    phase: usize,
}

/// `count` cycles replaying the observations of one plant run at seed 0.
fn measure_replay(program: &Program, count: usize) -> Measured {
    let mut sim = Simulation::new(program, RunConfig::default()).expect("simulation");
    let mut run = Vec::new();
    while let Some(record) = sim.step().expect("plant run") {
        let phase = record.command.phase;
        let o = sim.observation();
        run.push(Recorded { time: o.time, q: o.q.to_vec(), qdot: o.qdot.to_vec(), objects: o.objects.to_vec(), phase });
    }
    assert!(sim.summary().success, "the plant run succeeds");
    let mut m = Measured::new(count);
    while m.cycles.len() < count {
        let mut controller = Controller::new(program, Settings::default()).expect("controller");
        m.runs += 1;
        for r in &run {
            let obs = Observation { time: r.time, q: &r.q, qdot: &r.qdot, objects: &r.objects };
            let start = Instant::now();
            let command = controller.cycle(&obs).expect("cycle");
            let elapsed = start.elapsed();
            assert_eq!(command.phase, r.phase, "the replay follows the plant run at {} s", r.time);
            m.record(elapsed, command);
            if m.cycles.len() >= count {
                break;
            }
        }
    }
    m
}

/// `median µs / median steps` of one sub-problem's solves, `–` if it never ran.
fn solve_summary(solves: &[(f64, usize)]) -> String {
    if solves.is_empty() {
        return "–".into();
    }
    let mut time: Vec<f64> = solves.iter().map(|s| s.0).collect();
    let mut steps: Vec<usize> = solves.iter().map(|s| s.1).collect();
    time.sort_by(f64::total_cmp);
    steps.sort_unstable();
    format!("{:.1} µs / {}", time[time.len() / 2], steps[steps.len() / 2])
}

/// The UR5 example with its clearance statement replaced by `clearance`; the description is
/// found through the example-robot-data package's folder (asked of Python, as the tests do).
fn ur5(clearance: &str) -> Program {
    let robots = Command::new("python3").args(["tests/python/pin_fk.py", "robots"]).output().expect("python3");
    let robots = PathBuf::from(String::from_utf8_lossy(&robots.stdout).trim());
    let share = robots.parent().and_then(Path::parent).expect("pip install example-robot-data").to_path_buf();
    let srdf = robots.join("ur_description/srdf/ur5.srdf");
    let file = "examples/ur5_table.seq";
    let text = std::fs::read_to_string(file).expect("example");
    let clearance = clearance.replace("SRDF", &srdf.display().to_string());
    let text = text.replace("running clear(ur5, table, margin: 0.02)", &clearance);
    let loader = secmpc::loader().with_package_path([share]).with_file(file, text.into_bytes());
    let c = secmpc::compiler::compile(Path::new(file), &loader);
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    c.program.expect("program")
}

fn main() {
    // `cargo bench` passes `--bench` to a harness-less bench; the first other argument filters.
    let filter = std::env::args().skip(1).find(|a| !a.starts_with("--")).unwrap_or_default();
    let wanted = |name: &str| name.contains(filter.as_str());
    println!("| task | cycles | runs | median | p99 | max | waypoints | timing | short path |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let compile = |file: &str| secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}"));
    let mut rows: Vec<(String, Measured)> = Vec::new();
    for (file, cycle) in [
        ("examples/reach.seq", 0.1),
        ("examples/reach.seq", 0.03),
        ("examples/push.seq", 0.03),
        ("examples/gates.seq", 0.1),
    ] {
        let name = format!("{file} @ {cycle} s");
        if wanted(&name) {
            rows.push((name, measure_tracking(&compile(file), cycle, 500)));
        }
    }
    for file in ["examples/reach.seq", "examples/push.seq", "examples/pick_place.seq"] {
        let name = format!("{file} in the plant");
        if wanted(&name) {
            rows.push((name, measure_replay(&compile(file), 500)));
        }
    }
    let clear = "running clear(ur5, table, margin: 0.02)";
    let both = format!("{clear}\n  running no_self_collision(ur5, srdf: \"SRDF\")");
    for (name, clearance) in [("", clear), (" without clear", ""), (" + no_self_collision (SRDF)", &both)] {
        let name = format!("examples/ur5_table.seq{name} @ 0.03 s");
        if wanted(&name) {
            rows.push((name, measure_tracking(&ur5(clearance), 0.03, 500)));
        }
    }
    for (name, Measured { cycles: mut t, runs, solves }) in rows {
        t.sort();
        println!(
            "| {name} | {} | {runs} | {:.1} µs | {:.1} µs | {:.1} µs | {} | {} | {} |",
            t.len(),
            percentile(&t, 0.5).as_secs_f64() * 1e6,
            percentile(&t, 0.99).as_secs_f64() * 1e6,
            t.last().map_or(0.0, |d| d.as_secs_f64() * 1e6),
            solve_summary(&solves[0]),
            solve_summary(&solves[1]),
            solve_summary(&solves[2]),
        );
    }
}
