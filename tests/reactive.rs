//! Reactive behaviour under perturbations the examples' own scenarios do not contain: targets
//! that keep moving, an obstacle next to the path, a box turned under the gripper, a phase that
//! can never be reached. Each case runs several seeds through the built-in plant.

use secmpc::sim::sim::{FailureReason, RunConfig, Simulation, Summary};
use secmpc_runtime::program::Program;

fn example_with(file: &str, scenarios: &str) -> Program {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{file}: {e}"));
    secmpc::compile_text(file, &format!("{text}\n{scenarios}")).unwrap_or_else(|e| panic!("{e}"))
}

fn config(scenario: &str, seed: u64, duration: f64) -> RunConfig {
    RunConfig { scenario: Some(scenario.to_string()), seed, duration, ..RunConfig::default() }
}

/// Runs to the end; returns the summary and the time each phase index was first reached.
fn run_recording(program: &Program, config: RunConfig, mut each: impl FnMut(&Simulation)) -> (Summary, Vec<f64>) {
    let mut sim = Simulation::new(program, config).unwrap_or_else(|e| panic!("{e}"));
    let mut reached = vec![0.0];
    while let Some(record) = sim.step().unwrap_or_else(|e| panic!("{e}")) {
        let (index, time) = (record.command.phase_index, record.command.time);
        while reached.len() <= index {
            reached.push(time);
        }
        each(&sim);
    }
    (sim.summary(), reached)
}

/// When the first phase completes in a run without perturbations (which must succeed).
fn first_phase_time_unperturbed(program: &Program) -> f64 {
    let (s, reached) = run_recording(program, RunConfig::default(), |_| {});
    assert!(s.success, "{s:?}");
    reached[1]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// reach.seq with one reach of t1, and `scenarios`.
fn one_reach(scenarios: &str) -> Program {
    let text = std::fs::read_to_string("examples/reach.seq").unwrap_or_else(|e| panic!("{e}"));
    let (scene, _) = text.split_once("skeleton").expect("reach.seq has a skeleton");
    let source = format!("{scene}skeleton {{\n  reach(tool: panda.tcp, target: t1)\n}}\n{scenarios}");
    secmpc::compile_text("examples/reach.seq", &source).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_target_on_a_random_walk_is_caught_within_one_and_a_half_times_the_static_time() {
    // t1 walks at σ = 0.05 m/√s for the whole run; the first phase completes while it moves.
    let program = example_with("examples/reach.seq", "scenario walk { at 0 wander(t1, sigma: 0.05, duration: 60) }");
    let static_time = first_phase_time_unperturbed(&program);
    let mut times = Vec::new();
    for seed in 0..9 {
        let (s, reached) = run_recording(&program, config("walk", seed, 30.0), |_| {});
        assert!(s.success, "seed {seed}: {s:?}");
        times.push(reached[1]);
    }
    let m = median(times.clone());
    assert!(m <= 1.5 * static_time, "median {m:.2} s against {static_time:.2} s static: {times:?}");
}

#[test]
fn an_obstacle_that_breaks_the_clearance_on_every_approach_does_not_make_the_controller_oscillate() {
    // The ball next to the path to t2 breaks the clearance as the hand passes: after a few
    // backtracks the phase stays and the short path keeps the hand clear (issue 10, case 4).
    let program = example_with(
        "examples/obstacle.seq",
        "scenario near { when enter reach#2.reach after 0.35 move(ball, to: (0.55, -0.13, 0.38)) }",
    );
    for seed in [0, 1, 2] {
        let (s, _) = run_recording(&program, config("near", seed, 60.0), |_| {});
        assert!(s.success, "seed {seed}: {s:?}");
        assert!(s.backtracks <= 6, "seed {seed}: {s:?}");
    }
}

#[test]
fn a_box_turned_under_the_gripper_is_grasped_and_placed_and_never_carried_through_the_table() {
    // Issue 10, case 3: red shifted and turned 0.33 s into the pre-grasp.
    let program = example_with(
        "examples/pick_place.seq",
        "scenario turned { when enter grasp.pregrasp after 0.33 shift(red, by: (-0.04, -0.03, 0), yaw: -0.67) }",
    );
    let red = program.object_index("red").expect("red");
    for seed in [53, 0, 1, 2] {
        let mut lowest = f64::INFINITY;
        let (s, _) = run_recording(&program, config("turned", seed, 60.0), |sim| {
            lowest = lowest.min(sim.plant().object_poses()[red].translation[2]);
        });
        // Seed 53 once tilted the turned box by 19° in the fingers: the hand passed the
        // pre-grasp at speed and came down on a diagonal (now the grasp is reached at rest).
        assert!(s.success, "seed {seed}: {s:?}");
        // The box's centre never goes below the table top (z = 0; it rests at 0.025).
        assert!(lowest > 0.0, "seed {seed}: red went down to z = {lowest:.3}");
    }
}

#[test]
fn a_far_phase_out_of_reach_does_not_freeze_the_near_ones_and_the_controller_gives_up_on_it() {
    // t4 is 2 m away: the waypoint problem is infeasible from the start, but only at its
    // last waypoint; the first three phases are executed, then the controller holds.
    let text = std::fs::read_to_string("examples/reach.seq")
        .expect("reach.seq")
        .replace("object t4 shape sphere(0.02) at (0.3, 0.3, 0.5)", "object t4 shape sphere(0.02) at (2.3, 0.3, 0.5)");
    let program = secmpc::compile_text("far.seq", &text).unwrap_or_else(|e| panic!("{e}"));
    let mut gave_up = None;
    let (s, reached) = run_recording(&program, RunConfig { duration: 30.0, ..RunConfig::default() }, |sim| {
        gave_up = gave_up.or(sim.controller().command().gave_up.map(|_| sim.plant().time()));
    });
    assert!(!s.success, "{s:?}");
    // The three reachable phases complete (the stuck fourth backtracks to the third a few
    // times before the controller gives up, so the third is reached again).
    assert_eq!(reached.len(), 4, "phase indices reached at {reached:?}: {s:?}");
    assert!(reached[3] < 12.0, "the near phases took until {:.1} s", reached[3]);
    assert!(gave_up.is_some(), "the controller never gave up: {s:?}");
    // The run stops early and names the phase and the constraint that kept it.
    assert!(s.time_s < 20.0, "{s:?}");
    let Some(FailureReason::Stuck { why }) = &s.reason else { panic!("{s:?}") };
    assert!(why.contains("reach#4.reach") && why.contains("std/reach.seq:4"), "{why}");
}

#[test]
fn a_force_limited_robot_does_not_shove_a_heavy_box() {
    // push.seq with red 30× denser (≈ 3 kg: 12 N of friction) is pushed; 400× (≈ 43 kg,
    // 170 N) is more than the 50 N the robot can push with: it stalls at the contact, and
    // red stays where it is. With an arm of unlimited force, the same box is shoved along.
    // (At 4 kg the push is marginal: 14 of 20 seeds on 2026-12-23, for the impulse of a
    // contact at speed comes on top of the friction.)
    let program = secmpc::compile_file("examples/push.seq").unwrap_or_else(|e| panic!("{e}"));
    let red = program.object_index("red").expect("red");
    let start = program.objects[red].initial_pose.translation;
    let moved = |density: f64, force: f64| {
        let mut config = RunConfig { duration: 12.0, ..RunConfig::default() };
        config.plant.density = density;
        config.plant.max_contact_force = force;
        let mut sim = Simulation::new(&program, config).unwrap_or_else(|e| panic!("{e}"));
        while sim.step().unwrap_or_else(|e| panic!("{e}")).is_some() {}
        let p = sim.plant().object_poses()[red].translation;
        let d = ((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2)).sqrt();
        (d, sim.plant().peak_contact_force(), sim.plant().stalled_steps(), sim.summary())
    };
    let (light, ..) = moved(15_000.0, 50.0);
    assert!(light > 0.05, "a 3 kg box is pushed: moved {light:.3} m");
    let (heavy, peak, stalled, summary) = moved(200_000.0, 50.0);
    assert!(heavy < 0.01, "a 43 kg box stays: moved {heavy:.3} m ({summary:?})");
    assert!(stalled > 0 && peak <= 50.0, "stalled {stalled} steps, peak {peak:.1} N");
    assert!(!summary.success);
    let (unlimited, ..) = moved(200_000.0, 1e9);
    assert!(unlimited > 0.05, "an arm of unlimited force shoves it: moved {unlimited:.3} m");
}

#[test]
fn a_target_at_constant_velocity_is_caught_within_one_and_a_half_times_the_static_time() {
    // t1 drifts at 0.1 m/s, as on a conveyor, along each of the six axis directions for the
    // whole approach: the controller plans with t1 where it will be at the planned arrival,
    // and the timing knows that this intercept moves with the arrival. Every run, not only
    // the median, is met within 1.5× the static time.
    let static_time =
        first_phase_time_unperturbed(&secmpc::compile_file("examples/reach.seq").unwrap_or_else(|e| panic!("{e}")));
    let mut times = Vec::new();
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)] {
        let mut v = [0.0; 3];
        v[axis] = 0.1 * sign;
        let program = example_with(
            "examples/reach.seq",
            &format!("scenario conveyor {{ at 0 drift(t1, velocity: ({}, {}, {}), duration: 30) }}", v[0], v[1], v[2]),
        );
        for seed in [0, 1] {
            let (_, reached) = run_recording(&program, config("conveyor", seed, 8.0), |_| {});
            let time = reached.get(1).copied().unwrap_or(f64::INFINITY);
            eprintln!("velocity {v:?}, seed {seed}: the first phase done at {time:.2} s (static {static_time:.2} s)");
            times.push(time);
        }
    }
    // Outwards (+x) t1 leaves the arm's reach after about 4.3 s.
    let worst = times.iter().copied().fold(0.0, f64::max);
    assert!(worst <= 1.5 * static_time, "{times:?} against {static_time:.2} s static");
}

#[test]
fn a_target_at_constant_velocity_in_any_direction_is_caught_by_a_one_phase_reach() {
    // t1 drifts at 0.1 m/s in each of the 26 directions of the axes, the face diagonals and
    // the space diagonals. The timing knows that the intercept moves with the arrival, so
    // outwards (+x, +x+y, where t1 leaves the arm's reach after about 3.3 s) it is met early.
    let (s, _) = run_recording(&one_reach(""), RunConfig::default(), |_| {});
    assert!(s.success, "{s:?}");
    let static_time = s.time_s;
    let mut worst: (f64, [f64; 3]) = (0.0, [0.0; 3]);
    for d in 0..27 {
        let direction = [d / 9, d / 3 % 3, d % 3].map(|c| c as f64 - 1.0);
        let norm = direction.iter().map(|c| c * c).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let v = direction.map(|c| 0.1 * c / norm);
        let program = one_reach(&format!(
            "scenario conveyor {{ at 0 drift(t1, velocity: ({}, {}, {}), duration: 30) }}",
            v[0], v[1], v[2]
        ));
        let times: Vec<f64> = (0..3)
            .map(|seed| {
                let (s, _) = run_recording(&program, config("conveyor", seed, 8.0), |_| {});
                assert!(s.success, "velocity {v:?}, seed {seed}: {s:?}");
                s.time_s
            })
            .collect();
        eprintln!("velocity {v:.3?}: done at {times:.2?} s (static {static_time:.2} s)");
        let m = median(times);
        if m > worst.0 {
            worst = (m, v);
        }
    }
    let (m, v) = worst;
    assert!(m <= 1.5 * static_time, "velocity {v:?}: median {m:.2} s against {static_time:.2} s static");
}

#[test]
fn a_target_that_runs_to_the_edge_of_the_workspace_and_stops_there_is_met_without_holding() {
    // t1 runs out at 0.15 m/s for 2.2 s and stops at x = 0.83, at the edge of the arm's reach.
    // While it runs, the intercept predicted for the planned arrival lies beyond the reach:
    // the controller then aims at t1 where it is sensed, instead of holding until t1 stops
    // (which took 6 s).
    let program = one_reach("scenario edge { at 0 drift(t1, velocity: (0.15, 0, 0), duration: 2.2) }");
    let (unperturbed, _) = run_recording(&program, RunConfig::default(), |_| {});
    for seed in 0..4 {
        let mut sim = Simulation::new(&program, config("edge", seed, 8.0)).unwrap_or_else(|e| panic!("{e}"));
        let mut held = 0;
        while let Some(record) = sim.step().unwrap_or_else(|e| panic!("{e}")) {
            held += usize::from(record.command.holding);
        }
        let s = sim.summary();
        eprintln!("seed {seed}: done at {:.2} s (static {:.2} s), held {held} cycles", s.time_s, unperturbed.time_s);
        assert!(s.success, "seed {seed}: {s:?}");
        assert_eq!(held, 0, "seed {seed}: held {held} cycles");
        assert!(
            s.time_s <= 1.5 * unperturbed.time_s,
            "seed {seed}: {:.2} s against {:.2} s",
            s.time_s,
            unperturbed.time_s
        );
    }
}

#[test]
fn a_pushed_box_that_slides_on_after_the_touch_and_bounces_back_is_pushed_again() {
    // push/rand_target_moved seed 5: green moved to (0.686, 0.274) during the slide. The touch
    // holds on the sensed state while red still slides; red then hits green, bounces back and
    // rests 1.2 θ̂ short of it, inside θ̄, so the done task was never re-opened and the run ran
    // into its time limit. Now a final waypoint off beyond θ̂ for `reopen_after` re-opens the
    // slide, and red is pushed back to green. Since still objects are planned at held poses,
    // seed 5's run ends without a re-opening (5.58 s); of seeds 0–119, 30 and 50 are re-opened
    // once after the task was done, and succeed.
    let program = secmpc::compile_file("examples/push.seq").unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Simulation::new(&program, config("rand_target_moved", 30, 60.0)).unwrap_or_else(|e| panic!("{e}"));
    let mut reopened = 0;
    let mut was_done = false;
    while let Some(record) = sim.step().unwrap_or_else(|e| panic!("{e}")) {
        reopened += usize::from(was_done && !record.command.done);
        was_done = record.command.done;
    }
    let s = sim.summary();
    assert!(s.success, "{s:?}");
    assert_eq!(reopened, 1, "{s:?}");
    assert!(s.time_s < 10.0, "{s:?}");
}

#[test]
fn a_push_into_a_turned_target_stops_where_the_boxes_meet() {
    // Issue 10, case 2: green moved and turned to yaw 1.1 as the tool comes down to red, and
    // a larger red box pushed into green with no perturbation. Red stops at green (the touch
    // waypoint holds), and neither box is driven along, let alone off the table (x > 1.1).
    let turned = example_with(
        "examples/push.seq",
        "scenario turned { when enter push.contact after 0 move(green, to: (0.71, 0.27, 0.03), rot: rpy(0, 0, 1.1)) }",
    );
    let large = secmpc::compile_text(
        "large.seq",
        &std::fs::read_to_string("examples/push.seq")
            .expect("push.seq")
            .replace(
                "object red shape box(0.06, 0.06, 0.06) at (0.5, 0.05, 0.03) rpy(0, 0, 0.927)",
                "object red shape box(0.1, 0.1, 0.06) at (0.45, -0.15, 0.03)",
            )
            .replace(
                "object green shape box(0.06, 0.06, 0.06) at (0.65, 0.25, 0.03) rpy(0, 0, 0.927)",
                "object green shape box(0.06, 0.06, 0.06) at (0.55, 0.25, 0.03)",
            ),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    for (program, scenario, placed) in [(&turned, Some("turned"), [0.71, 0.27]), (&large, None, [0.55, 0.25])] {
        let green = program.object_index("green").expect("green");
        for seed in 0..3 {
            let config =
                RunConfig { scenario: scenario.map(str::to_string), seed, duration: 30.0, ..RunConfig::default() };
            let mut last = [0.0; 3];
            let (s, _) = run_recording(program, config, |sim| last = sim.plant().object_poses()[green].translation);
            assert!(s.success, "{scenario:?}, seed {seed}: {s:?}");
            assert!(s.time_s < 10.0, "{scenario:?}, seed {seed}: {s:?}");
            let farthest = ((last[0] - placed[0]).powi(2) + (last[1] - placed[1]).powi(2)).sqrt();
            assert!(farthest < 0.2, "{scenario:?}, seed {seed}: green moved {farthest:.3} m");
        }
    }
}
