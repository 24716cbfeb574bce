//! Multi-step manipulation: objects placed and then built upon.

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
fn a_placed_box_is_grasped_again_and_carried_on() {
    // Attached, released, attached again, released: blue goes onto green, then onto red.
    let text = STACK
        .replace("grasp(gripper: panda.tcp, object: red)", "grasp(gripper: panda.tcp, object: blue)")
        .replace("object: red, onto: blue", "object: blue, onto: red");
    let program = secmpc::compile_text("regrasp.seq", &text).unwrap_or_else(|e| panic!("{e}"));
    let mut last = None;
    let s = run(&program, &RunConfig { duration: 90.0, ..RunConfig::default() }, |r| {
        last = Some(r.plant.object_poses().to_vec());
    })
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(s.success, "{s:?}");
    assert_eq!(s.events, ["close", "open", "close", "open"]);
    let poses = last.expect("cycles ran");
    let [red, blue] = [0, 1].map(|o| poses[o].translation);
    assert!((blue[2] - 0.075).abs() < 0.01, "blue at {blue:?}");
    assert!(((blue[0] - red[0]).powi(2) + (blue[1] - red[1]).powi(2)).sqrt() < 0.02, "blue {blue:?} red {red:?}");
}
