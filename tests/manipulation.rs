//! Multi-step manipulation: objects placed and then built upon, several objects rearranged,
//! an object put down and grasped again, a place that fails after the release redone.

use secmpc::runtime::controller::Warning;
use secmpc::runtime::program::{Pose, Program};
use secmpc::runtime::sequence::Sequence;
use secmpc::sim::sim::{RunConfig, run};

/// The table of `examples/pick_place.seq` with three boxes (5, 5 and 8 cm).
const SCENE: &str = r#"
import std.grasp
import std.place
robot panda = urdf("std/robots/panda.urdf") home (0, -0.785, 0, -2.356, 0, 1.571, 0.785)
frame table on world at (0.5, 0, -0.025) shape box(1.2, 1.2, 0.05)
object red shape box(0.05, 0.05, 0.05) at (0.45, -0.15, 0.025)
object blue shape box(0.05, 0.05, 0.05) at (0.35, -0.25, 0.025)
object green shape box(0.08, 0.08, 0.08) at (0.45, 0.25, 0.04)
"#;

/// Issue 17, case 1: blue onto green, then red onto blue.
const STACK: &str = r#"
skeleton {
  grasp(gripper: panda.tcp, object: blue)
  place(gripper: panda.tcp, object: blue, onto: green)
  grasp(gripper: panda.tcp, object: red)
  place(gripper: panda.tcp, object: red, onto: blue)
}
"#;

/// Issue 17, case 2: blue is put down on green, then grasped again from there and put onto red.
const REGRASP: &str = r#"
skeleton {
  grasp(gripper: panda.tcp, object: blue)
  place(gripper: panda.tcp, object: blue, onto: green)
  grasp(gripper: panda.tcp, object: blue)
  place(gripper: panda.tcp, object: blue, onto: red)
}
"#;

/// [`SCENE`] with a skeleton.
fn compile_plan(skeleton: &str) -> Program {
    secmpc::compile_text("plan.seq", &format!("{SCENE}{skeleton}")).unwrap_or_else(|e| panic!("{e}"))
}

/// Asserts that each `(object, pad)` pair has the object resting on its 2 cm pad on the plant's
/// true state: its centre within 3 cm of the pad's, at a 5 cm box's height on the pad.
fn assert_on_pads(program: &Program, poses: &[Pose], pairs: &[(&str, &str)], run: &str) {
    for &(name, pad) in pairs {
        let [o, p] = [name, pad].map(|n| poses[program.object_index(n).expect(n)].translation);
        let off = ((o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2)).sqrt();
        assert!(off < 0.03 && (o[2] - 0.045).abs() < 0.01, "{run}: {name} at {o:?} over {pad} at {p:?}");
    }
}

#[test]
fn a_placed_box_is_built_upon_a_three_box_stack() {
    // `place` releases the object (its `retreat` phase), so the second place sees blue
    // resting where the first put it, not still attached to the gripper.
    let program = compile_plan(STACK);
    let mut last = None;
    let s = run(&program, &RunConfig { duration: 90.0, ..RunConfig::default() }, |r| {
        last = Some(r.plant.object_poses().to_vec());
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.success, "{s:?}");
    let poses = last.expect("cycles ran");
    let [red, blue, green] = [0, 1, 2].map(|o| poses[o].translation);
    // On the true state: blue on green, red on blue (centres above each other, heights add up).
    assert!((blue[2] - (0.08 + 0.025)).abs() < 0.01, "blue at {blue:?}");
    assert!((red[2] - (0.08 + 0.05 + 0.025)).abs() < 0.01, "red at {red:?}");
    for (top, bottom) in [(blue, green), (red, blue)] {
        let off = ((top[0] - bottom[0]).powi(2) + (top[1] - bottom[1]).powi(2)).sqrt();
        assert!(off < 0.02, "{top:?} over {bottom:?}");
    }
}

/// Where `examples/rearrange.seq` puts its boxes.
const REARRANGED: [(&str, &str); 4] = [("a", "pad_a"), ("b", "pad_b"), ("c", "pad_c"), ("d", "pad_d")];

#[test]
fn four_boxes_are_rearranged_onto_thin_pads_that_stay_on_the_table() {
    // Issue 17, case 3: each box onto its own 2 cm pad. The robot pushes with a bounded force,
    // so no pad is pressed through the table and nothing is followed below it.
    let program = secmpc::compile_file("examples/rearrange.seq").unwrap_or_else(|e| panic!("{e}"));
    for seed in [0, 1] {
        let mut lowest = f64::INFINITY;
        let mut last = None;
        let s = run(&program, &RunConfig { seed, duration: 120.0, ..RunConfig::default() }, |r| {
            lowest = r.plant.object_poses().iter().map(|p| p.translation[2]).fold(lowest, f64::min);
            last = Some(r.plant.object_poses().to_vec());
        })
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.success, "seed {seed}: {s:?}");
        // A box let go of while it touches a finger drops free of it: the retreat is not held
        // up (seed 0 took 70 s while the fixed finger stayed wedged against the released box).
        assert!(s.time_s < 45.0, "seed {seed}: {s:?}");
        assert!(lowest > 0.005, "seed {seed}: an object went down to z = {lowest:.3}");
        let poses = last.expect("cycles ran");
        assert_on_pads(&program, &poses, &REARRANGED, &format!("seed {seed}"));
    }
}

/// The virtual index of the phase named `name` (a plan without repetition).
fn phase(program: &Program, name: &str) -> usize {
    program.phases.iter().position(|p| p.name == name).unwrap_or_else(|| panic!("no phase {name}"))
}

#[test]
fn a_backtrack_never_re_enters_a_hold_that_was_let_go_of() {
    for text in [STACK, REGRASP] {
        let program = compile_plan(text);
        let seq = Sequence::new(&program);
        let at = |name: &str| phase(&program, name);
        // While the object is held, a place goes back within the hold: the object is still in
        // the hand.
        assert_eq!(seq.backtrack_target(at("place.place")), Some(at("place.preplace")));
        assert_eq!(seq.backtrack_target(at("place.preplace")), Some(at("place.lift")));
        // The first phase of the hold goes back to the grasp, which begins it anew.
        assert_eq!(seq.backtrack_target(at("place.lift")), Some(at("grasp.grasp")));
        // After the release, the phases of the hold assume an object the hand no longer has:
        // the retreat goes back to where backtracking out of the grasp goes, its approach.
        assert_eq!(seq.backtrack_target(at("place.retreat")), Some(at("grasp.pregrasp")));
        assert_eq!(seq.backtrack_target(at("place#2.retreat")), Some(at("grasp#2.pregrasp")));
        // Outside any hold nothing changes.
        assert_eq!(seq.backtrack_target(at("grasp#2.pregrasp")), Some(at("place.retreat")));
    }
}

#[test]
fn an_object_put_down_is_grasped_again_and_placed_elsewhere() {
    let program = compile_plan(REGRASP);
    for seed in 0..10 {
        let mut last = None;
        let s = run(&program, &RunConfig { seed, ..RunConfig::default() }, |r| {
            last = Some(r.plant.object_poses().to_vec());
        })
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.success, "seed {seed}: {s:?}");
        assert_eq!(s.events, ["close", "open", "close", "open"], "seed {seed}");
        let poses = last.expect("cycles ran");
        let [red, blue] = [0, 1].map(|o| poses[o].translation);
        let off = ((blue[0] - red[0]).powi(2) + (blue[1] - red[1]).powi(2)).sqrt();
        assert!(off < 0.02 && (blue[2] - 0.075).abs() < 0.01, "seed {seed}: blue at {blue:?}, red at {red:?}");
    }
}

#[test]
fn a_box_knocked_off_its_pad_after_the_release_is_grasped_and_placed_again() {
    // Issue 17, item 3: `b` is pushed 8 cm off pad_b while the gripper retreats from it. The
    // retreat's `on_support` check breaks, the skeleton goes back to grasp b again (not to
    // `place`, whose hold the gripper has let go of), and the run ends with every box on its
    // pad on the plant's true state.
    let program = secmpc::compile_file("examples/rearrange.seq").unwrap_or_else(|e| panic!("{e}"));
    let (retreat, pregrasp) = (phase(&program, "place#2.retreat"), phase(&program, "grasp#2.pregrasp"));
    let config = RunConfig { scenario: Some("placed_box_knocked".into()), ..RunConfig::default() };
    let mut backtracks = Vec::new();
    let mut last = None;
    let s = run(&program, &config, |r| {
        for w in &r.command.warnings {
            if let Warning::Backtrack { from, to, .. } = w {
                backtracks.push((*from, *to));
            }
        }
        last = Some(r.plant.object_poses().to_vec());
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.success, "{s:?}");
    assert_eq!(s.perturbations, 1);
    assert_eq!(backtracks, [(retreat, pregrasp)], "{s:?}");
    assert_eq!(s.events.iter().filter(|e| *e == "close").count(), 5, "{:?}", s.events);
    assert_on_pads(&program, &last.expect("cycles ran"), &REARRANGED, "placed_box_knocked");
}

#[test]
fn sixteen_pick_and_place_steps_carry_four_boxes_around_a_ring_of_pads() {
    // 96 phases; every box is grasped again four times from where an earlier place put it.
    // The whole chain, end to end, on the plant's true state (the rates over 100 seeds per
    // randomised family are the README's robustness table).
    let program = secmpc::compile_file("examples/carousel.seq").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(program.phases.len(), 96);
    // `secmpc run`'s (and Python's) time limit: 2.5 s per phase beyond 24 phases.
    assert_eq!(RunConfig::default_duration(&program), 240.0);
    let config = RunConfig { duration: RunConfig::default_duration(&program), ..RunConfig::default() };
    for seed in 0..2 {
        let mut last = None;
        let s = run(&program, &RunConfig { seed, ..config.clone() }, |r| last = Some(r.plant.object_poses().to_vec()))
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(s.success, "seed {seed}: {s:?}");
        assert_eq!(s.events.len(), 32);
        // Four pads on: a (from p0) on p4, b on p5, c on p0, d on p1.
        let pairs = [("a", "p4"), ("b", "p5"), ("c", "p0"), ("d", "p1")];
        assert_on_pads(&program, &last.expect("cycles ran"), &pairs, &format!("carousel seed {seed}"));
    }
}

#[test]
fn a_phase_entering_the_planning_window_is_planned_from_home_not_from_a_drifted_posture() {
    // rearrange.seq, `rand_arm_shoved`, seed 38: when `place.preplace` begins, the next grasp's
    // pregrasp enters the window. Started where the waypoint before it was, it inherited the
    // posture the chain had drifted to along the Panda's self-motion (joint 1 at 0.58, 1.15,
    // 1.77 rad over the window) and converged to 2.75 rad with joints 3 and 7 at their limits,
    // 14 cm from the pregrasp above `b`, for 165 cycles. Started at home, every cycle's plan
    // is feasible.
    let program = secmpc::compile_file("examples/rearrange.seq").unwrap_or_else(|e| panic!("{e}"));
    let config = RunConfig { scenario: Some("rand_arm_shoved".into()), seed: 38, ..RunConfig::default() };
    let mut infeasible = 0;
    let s = run(&program, &config, |r| {
        infeasible += usize::from(r.command.warnings.iter().any(|w| matches!(w, Warning::WaypointInfeasible { .. })));
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.success, "{s:?}");
    assert_eq!(infeasible, 0, "cycles with an infeasible waypoint problem");
}
