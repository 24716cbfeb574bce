//! Pick and place with the real Franka Panda description of the `example-robot-data` package
//! (PyPI): `panda_description/urdf/panda.urdf`, with its mimic finger joint, Franka's
//! acceleration limits declared in the `.seq`, and the stdlib's `grasp` and `place` macros.
//!
//! The package is found by `tests/python/pin_fk.py robots` (the folder `tests/real_urdfs.rs`
//! reads). Without Python or the package the test says so and skips; `scripts/test` installs
//! it (`pip install example-robot-data`), so there it runs.

use std::path::PathBuf;
use std::process::Command;

use secmpc::runtime::program::Program;
use secmpc::sim::sim::{RunConfig, run};

/// The real Panda's URDF, or why it is not available.
fn real_panda() -> Result<PathBuf, String> {
    let out = Command::new("python3")
        .args(["tests/python/pin_fk.py", "robots"])
        .output()
        .map_err(|e| format!("cannot run python3: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).trim().to_string());
    }
    let urdf = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("panda_description/urdf/panda.urdf");
    if urdf.is_file() { Ok(urdf) } else { Err(format!("{} does not exist", urdf.display())) }
}

/// `examples/pick_place.seq` with the real Panda (8 joints: 7 arm joints and the driving
/// finger joint; the second finger mimics it) and `extra` after the imports.
fn pick_place(urdf: &std::path::Path, extra: &str) -> Program {
    let text = format!(
        r#"import std.grasp
import std.place
{extra}
robot panda = urdf("{}") home (0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.04) max_acceleration (15, 7.5, 10, 12.5, 15, 20, 20, 1)
frame table on world at (0.5, 0, -0.025) shape box(1.2, 1.2, 0.05)

object red shape box(0.05, 0.05, 0.05) at (0.45, -0.15, 0.025)
object green shape box(0.08, 0.08, 0.08) at (0.45, 0.25, 0.04)

skeleton {{
  grasp(gripper: panda.panda_hand_tcp, object: red)
  place(gripper: panda.panda_hand_tcp, object: red, onto: green)
}}
"#,
        urdf.display()
    );
    secmpc::compile_text("real_panda.seq", &text).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_real_panda_picks_and_places_within_its_limits() {
    let urdf = match real_panda() {
        Ok(u) => u,
        Err(why) => {
            eprintln!(
                "SKIPPED: the real Panda of example-robot-data is not available ({why}); `pip install example-robot-data`"
            );
            return;
        }
    };
    for (extra, what) in [("", "default α"), ("options { alpha = 0.0005 }", "fast, limit-bound α")] {
        let program = pick_place(&urdf, extra);
        let names: Vec<&str> = program.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names.len(), 8, "{names:?}");
        assert_eq!(names[7], "panda.panda_finger_joint1");
        assert_eq!(program.mimics.len(), 1, "the second finger follows the first");
        assert_eq!(program.joints[1].max_acceleration, 7.5);
        assert_eq!(program.joints[6].max_velocity, 2.61, "speed limits come from the URDF");
        let s = run(&program, &RunConfig::default(), |_| {}).expect("run");
        assert!(s.success, "{what}: {s:?}");
        assert_eq!(s.events, ["close", "open"], "{what}");
        let r = s.joint_limit_ratio;
        assert!(r.velocity <= 1.0 && r.acceleration <= 1.0, "{what}: {r:?}");
    }
}
