//! Per-cycle time of the controller on reach.seq: the Panda, four position targets, 0.1 s
//! cycles, perfect tracking. The task is run to completion again and again (a fresh
//! controller each time; building it is not timed) until 500 cycles are measured; the first,
//! cold cycle of each run is included. Prints median, p99 and max.
//!
//! `cargo bench --bench controller`

use std::time::{Duration, Instant};

use secmpc::runtime::controller::{Controller, Observation, Settings};
use secmpc::runtime::program::Pose;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn measure(file: &str, cycle: f64, count: usize) -> (Vec<Duration>, usize) {
    let program = secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}"));
    let objects: Vec<Option<Pose>> = program.objects.iter().map(|o| Some(o.initial_pose)).collect();
    let mut times = Vec::with_capacity(count);
    let mut runs = 0;
    while times.len() < count {
        let mut controller = Controller::new(&program, Settings::default()).expect("controller");
        let mut q: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        let mut qdot = vec![0.0; q.len()];
        runs += 1;
        for k in 0..1000 {
            let time = k as f64 * cycle;
            let start = Instant::now();
            let cmd = controller.cycle(&Observation { time, q: &q, qdot: &qdot, objects: &objects }).expect("cycle");
            times.push(start.elapsed());
            let done = cmd.done;
            cmd.sample(time + cycle, &mut q, &mut qdot);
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
