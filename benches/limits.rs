//! What the joints' speed and acceleration limits cost a controller cycle: each task runs with
//! its program as compiled and with every limit removed (`+∞`: no limit rows in the timing
//! problem or the short path), in alternating runs to completion under perfect tracking (a
//! fresh controller each run; building it is not timed) until 500 cycles of each are measured.
//! Prints median, p99 and max per variant.
//!
//! `cargo bench --bench limits`

use std::time::{Duration, Instant};

use secmpc::runtime::controller::Settings;
use secmpc::runtime::program::Program;
use secmpc::sim::tracking::PerfectTracking;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

/// One run to completion (at most 1000 cycles), its cycle times appended to `times`.
fn run(program: &Program, cycle: f64, times: &mut Vec<Duration>) {
    let mut host = PerfectTracking::new(program, Settings::default()).expect("controller");
    for _ in 0..1000 {
        let start = Instant::now();
        let done = host.cycle().expect("cycle").done;
        times.push(start.elapsed());
        host.follow(cycle, 1, |_, _, _| {});
        if done {
            break;
        }
    }
}

fn main() {
    println!("| task | limits | cycles | median | p99 | max |");
    println!("|---|---|---|---|---|---|");
    let fast_reach = std::fs::read_to_string("examples/reach.seq")
        .expect("reach.seq")
        .replace("import std.reach", "import std.reach\noptions { alpha = 0.0005 }");
    for (name, text, cycle) in [
        ("reach", std::fs::read_to_string("examples/reach.seq").expect("reach.seq"), 0.03),
        ("reach α = 0.0005", fast_reach, 0.03),
        ("push", std::fs::read_to_string("examples/push.seq").expect("push.seq"), 0.03),
    ] {
        let limited = secmpc::compile_text("examples/bench.seq", &text).unwrap_or_else(|e| panic!("{e}"));
        let mut unlimited = limited.clone();
        for j in &mut unlimited.joints {
            (j.max_velocity, j.max_acceleration) = (f64::INFINITY, f64::INFINITY);
        }
        let (mut with, mut without) = (Vec::new(), Vec::new());
        while with.len() < 500 || without.len() < 500 {
            run(&limited, cycle, &mut with);
            run(&unlimited, cycle, &mut without);
        }
        for (label, t) in [("yes", &mut with), ("none", &mut without)] {
            t.sort();
            println!(
                "| {name} @ {cycle} s | {label} | {} | {:.1} µs | {:.1} µs | {:.1} µs |",
                t.len(),
                percentile(t, 0.5).as_secs_f64() * 1e6,
                percentile(t, 0.99).as_secs_f64() * 1e6,
                t.last().map_or(0.0, |d| d.as_secs_f64() * 1e6)
            );
        }
    }
}
