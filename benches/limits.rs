//! What the joints' speed and acceleration limits cost a controller cycle: each task runs in
//! closed loop with the built-in plant (`secmpc run`'s loop, 30 ms cycles), with its program as
//! compiled and with every limit removed (`+∞`: no limit rows in the timing problem or the
//! short path), in alternating runs until 1000 cycles of each are measured. The time is the
//! controller's own (`CycleStats::time`), not the plant's. Prints median, p99 and max per
//! variant, and the short path's mean iterations.
//!
//! `cargo bench --bench limits`

use secmpc::runtime::program::Program;
use secmpc::sim::sim::{RunConfig, Simulation};

/// One run to completion: the controller's cycle times [µs] and short-path iterations.
fn run(program: &Program, times: &mut Vec<f64>, iterations: &mut Vec<usize>) {
    let mut sim = Simulation::new(program, RunConfig::default()).expect("simulation");
    while let Some(record) = sim.step().expect("step") {
        times.push(record.command.stats.time.as_secs_f64() * 1e6);
        iterations.extend(record.command.stats.short_path.map(|s| s.iterations));
    }
}

fn main() {
    println!("| task | limits | cycles | median | p99 | max | short-path iterations |");
    println!("|---|---|---|---|---|---|---|");
    let read = |file: &str| std::fs::read_to_string(file).expect("example");
    for (name, text) in [
        ("reach", read("examples/reach.seq")),
        (
            "reach α = 0.0005",
            read("examples/reach.seq").replace("import std.reach", "import std.reach\noptions { alpha = 0.0005 }"),
        ),
        ("push", read("examples/push.seq")),
        ("pick_place", read("examples/pick_place.seq")),
    ] {
        let limited = secmpc::compile_text("examples/bench.seq", &text).unwrap_or_else(|e| panic!("{e}"));
        let mut unlimited = limited.clone();
        for j in &mut unlimited.joints {
            (j.max_velocity, j.max_acceleration) = (f64::INFINITY, f64::INFINITY);
        }
        let mut variants = [("yes", &limited, Vec::new(), Vec::new()), ("none", &unlimited, Vec::new(), Vec::new())];
        while variants.iter().any(|v| v.2.len() < 1000) {
            for (_, program, times, iterations) in &mut variants {
                run(program, times, iterations);
            }
        }
        for (label, _, times, iterations) in &mut variants {
            times.sort_by(f64::total_cmp);
            let pick = |p: f64| times[((times.len() as f64 - 1.0) * p).round() as usize];
            println!(
                "| {name} | {label} | {} | {:.1} µs | {:.1} µs | {:.1} µs | {:.2} |",
                times.len(),
                pick(0.5),
                pick(0.99),
                times.last().copied().unwrap_or(0.0),
                iterations.iter().sum::<usize>() as f64 / iterations.len().max(1) as f64
            );
        }
    }
}
