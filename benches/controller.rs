//! Per-cycle time of the controller on reach.seq: the Panda, four position targets, 0.1 s
//! cycles, perfect tracking. The task is run to completion again and again (a fresh
//! controller each time; building it is not timed) until 500 cycles are measured; the first,
//! cold cycle of each run is included. Prints median, p99 and max.
//!
//! `cargo bench --bench controller`

use std::time::{Duration, Instant};

use secmpc::runtime::controller::Settings;
use secmpc::sim::tracking::PerfectTracking;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn measure(file: &str, cycle: f64, count: usize) -> (Vec<Duration>, usize) {
    let program = secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}"));
    let mut times = Vec::with_capacity(count);
    let mut runs = 0;
    while times.len() < count {
        let mut host = PerfectTracking::new(&program, Settings::default()).expect("controller");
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

fn main() {
    println!("| task | cycles | runs | median | p99 | max |");
    println!("|---|---|---|---|---|---|");
    for (file, cycle) in [
        ("examples/reach.seq", 0.1),
        ("examples/reach.seq", 0.03),
        ("examples/push.seq", 0.03),
        ("examples/gates.seq", 0.1),
    ] {
        let (mut t, runs) = measure(file, cycle, 500);
        t.sort();
        println!(
            "| {file} @ {cycle} s | {} | {runs} | {:.1} µs | {:.1} µs | {:.1} µs |",
            t.len(),
            percentile(&t, 0.5).as_secs_f64() * 1e6,
            percentile(&t, 0.99).as_secs_f64() * 1e6,
            t.last().map_or(0.0, |d| d.as_secs_f64() * 1e6)
        );
    }
}
