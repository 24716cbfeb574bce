//! Long skeletons: reach-K (see `support/reach.rs`) runs to completion with no false
//! infeasibility, on the perfect-tracking loop and on the plant.

#[path = "support/reach.rs"]
mod reach;

use secmpc::runtime::controller::{Settings, Warning};
use secmpc::sim::sim::{RunConfig, Simulation};
use secmpc::sim::tracking::PerfectTracking;

fn reach_program(k: usize) -> secmpc::runtime::program::Program {
    secmpc::compile_text("reach.seq", &reach::reach_text(k)).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs reach-K on perfect tracking at 0.03 s cycles for at most `limit` seconds; returns
/// whether it completed and the number of cycles with an infeasible waypoint solve.
fn run_perfect_tracking(k: usize, limit: f64) -> (bool, usize) {
    let program = reach_program(k);
    let mut host = PerfectTracking::new(&program, Settings::default()).expect("controller");
    let mut infeasible = 0;
    while !host.controller().is_done() && host.time < limit {
        let cmd = host.step(0.03).expect("a good observation");
        infeasible += usize::from(cmd.warnings.iter().any(|w| matches!(w, Warning::WaypointInfeasible { .. })));
    }
    (host.controller().is_done(), infeasible)
}

#[test]
fn reach_64_completes_on_perfect_tracking() {
    assert_eq!(run_perfect_tracking(64, 150.0), (true, 0), "(completed, infeasible cycles)");
}

#[test]
fn reach_256_completes_on_perfect_tracking() {
    assert_eq!(run_perfect_tracking(256, 600.0), (true, 0), "(completed, infeasible cycles)");
}

/// The root cause of the false infeasibility at K = 64: targets t0 and t25 (and t44 and t7)
/// overlap in plan view with the upper one's bottom at the lower one's top, and the plant took
/// that for a stack — the upper sphere became a dynamic body, rolled off and fell, and the
/// waypoint at it ran away. Round objects support nothing now, and a support must lie under
/// the object's centre.
#[test]
fn reach_64_completes_on_the_plant() {
    let config = RunConfig { duration: 150.0, ..RunConfig::default() };
    let mut sim = Simulation::new(&reach_program(64), config).expect("simulation");
    while sim.step().expect("step").is_some() {}
    let summary = sim.summary();
    assert!(summary.success, "reach-64 failed on the plant: {summary:?}");
    assert_eq!(summary.infeasible_cycles, 0, "{summary:?}");
}
