//! Embedding the controller in a host loop: a perfect-tracking plant runs `examples/reach.seq`.
//!
//! `cargo run --release --example embed` (another skeleton: `... --example embed -- FILE.seq`)
//!
//! The host compiles the skeleton once, builds a `Controller`, and then, every cycle, sends
//! the measured state and executes the returned short path. Here the "robot" follows the
//! commanded path exactly and the targets never move, so the plan completes as timed.

use secmpc::runtime::controller::{Controller, Observation, Settings};
use secmpc::runtime::program::Pose;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = std::env::args().nth(1).unwrap_or_else(|| "examples/reach.seq".into());
    let program = secmpc::compile_file(&file)?;
    let mut controller = Controller::new(&program, Settings::default())?;
    // What the host's sensors report of every object, in program order (a host resolves its
    // own names once with `program.object_index(name)`).
    let objects: Vec<Option<Pose>> = program.objects.iter().map(|o| Some(o.initial_pose)).collect();
    let mut q: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
    let mut qdot = vec![0.0; q.len()];
    let cycle = 0.03;
    let mut phase = usize::MAX;
    for k in 0..2000 {
        let time = k as f64 * cycle;
        let cmd = controller.cycle(&Observation { time, q: &q, qdot: &qdot, objects: &objects })?;
        for w in &cmd.warnings {
            println!("{time:6.2} s  warning: {}", w.describe(&program));
        }
        for e in &cmd.events {
            let Some(ev) = e.get(&program) else { continue };
            println!("{time:6.2} s  event {}", ev.kind.name());
        }
        if cmd.done {
            println!("{time:6.2} s  done");
            return Ok(());
        }
        if cmd.phase != phase {
            phase = cmd.phase;
            println!("{time:6.2} s  phase {} (time to go {:.2} s)", program.phases[phase].name, cmd.time_to_go);
        }
        // The perfect plant: be where the command says at the next cycle.
        cmd.sample(time + cycle, &mut q, &mut qdot);
    }
    Err("not done after 60 s".into())
}
