//! Per-cycle time of the controller on reach.seq: the Panda, four position targets, 0.1 s
//! cycles, perfect tracking. The task is run to completion again and again (a fresh
//! controller each time; building it is not timed) until 500 cycles are measured; the first,
//! cold cycle of each run is included. Prints median, p99 and max.
//!
//! The UR5 rows are `examples/ur5_table.seq` (example-robot-data's UR5 with its meshes, `pip
//! install example-robot-data`) with its `running clear(ur5, table, margin: 0.02)`, without
//! it, and with `no_self_collision(ur5)` (the UR5's SRDF) added, so their differences are what
//! the clearance costs (seven hull–box pairs, and the link pairs, per evaluation).
//!
//! `cargo bench --bench controller`

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use secmpc::runtime::controller::Settings;
use secmpc::runtime::program::Program;
use secmpc::sim::tracking::PerfectTracking;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn measure(program: &Program, cycle: f64, count: usize) -> (Vec<Duration>, usize) {
    let mut times = Vec::with_capacity(count);
    let mut runs = 0;
    while times.len() < count {
        let mut host = PerfectTracking::new(program, Settings::default()).expect("controller");
        runs += 1;
        for _ in 0..1000 {
            let start = Instant::now();
            let done = host.cycle().expect("cycle").done;
            times.push(start.elapsed());
            host.follow(cycle, 1, |_, _, _| {});
            if done || times.len() >= count {
                break;
            }
        }
    }
    (times, runs)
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
    println!("| task | cycles | runs | median | p99 | max |");
    println!("|---|---|---|---|---|---|");
    let mut cases: Vec<(String, Program, f64)> = Vec::new();
    for (file, cycle) in [
        ("examples/reach.seq", 0.1),
        ("examples/reach.seq", 0.03),
        ("examples/push.seq", 0.03),
        ("examples/gates.seq", 0.1),
    ] {
        cases.push((file.to_string(), secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}")), cycle));
    }
    let clear = "running clear(ur5, table, margin: 0.02)";
    let both = format!("{clear}\n  running no_self_collision(ur5, srdf: \"SRDF\")");
    cases.push(("examples/ur5_table.seq".into(), ur5(clear), 0.03));
    cases.push(("examples/ur5_table.seq without clear".into(), ur5(""), 0.03));
    cases.push(("examples/ur5_table.seq + no_self_collision (SRDF)".into(), ur5(&both), 0.03));
    for (name, program, cycle) in &cases {
        let (mut t, runs) = measure(program, *cycle, 500);
        t.sort();
        println!(
            "| {name} @ {cycle} s | {} | {runs} | {:.1} µs | {:.1} µs | {:.1} µs |",
            t.len(),
            percentile(&t, 0.5).as_secs_f64() * 1e6,
            percentile(&t, 0.99).as_secs_f64() * 1e6,
            t.last().map_or(0.0, |d| d.as_secs_f64() * 1e6)
        );
    }
}
