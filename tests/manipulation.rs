//! Multi-step manipulation: objects placed and then built upon, several objects rearranged.

use secmpc::sim::sim::{RunConfig, run};

const STACK: &str = r#"
import std.grasp
import std.place
robot panda = urdf("std/robots/panda.urdf") home (0, -0.785, 0, -2.356, 0, 1.571, 0.785)
frame table on world at (0.5, 0, -0.025) shape box(1.2, 1.2, 0.05)
object red shape box(0.05, 0.05, 0.05) at (0.45, -0.15, 0.025)
object blue shape box(0.05, 0.05, 0.05) at (0.35, -0.25, 0.025)
object green shape box(0.08, 0.08, 0.08) at (0.45, 0.25, 0.04)
skeleton {
  grasp(gripper: panda.tcp, object: blue)
  place(gripper: panda.tcp, object: blue, onto: green)
  grasp(gripper: panda.tcp, object: red)
  place(gripper: panda.tcp, object: red, onto: blue)
}
"#;

#[test]
fn a_placed_box_is_built_upon_a_three_box_stack() {
    // `place` releases the object (its `retreat` phase), so the second place sees blue
    // resting where the first put it, not still attached to the gripper.
    let program = secmpc::compile_text("stack.seq", STACK).unwrap_or_else(|e| panic!("{e}"));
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
        for (name, pad) in [("a", "pad_a"), ("b", "pad_b"), ("c", "pad_c"), ("d", "pad_d")] {
            let [o, p] = [name, pad].map(|n| poses[program.object_index(n).expect(n)].translation);
            let off = ((o[0] - p[0]).powi(2) + (o[1] - p[1]).powi(2)).sqrt();
            assert!(off < 0.03 && (o[2] - 0.045).abs() < 0.01, "seed {seed}: {name} at {o:?} over {pad} at {p:?}");
        }
    }
}
