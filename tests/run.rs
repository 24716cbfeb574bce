//! `secmpc run`: the stdlib examples against the built-in plant, with and without scripted
//! perturbations; determinism; and the MCAP log.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use secmpc::runtime::program::Joint;
use secmpc::sim::sim::{JointLimitRatio, RunConfig, Summary, run};

fn run_example(file: &str, scenario: Option<&str>, seed: u64) -> Summary {
    let program = secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}"));
    let config = RunConfig { scenario: scenario.map(str::to_string), seed, duration: 60.0, ..RunConfig::default() };
    run(&program, &config, |_| {}).unwrap_or_else(|e| panic!("{file}: {e}"))
}

#[test]
fn every_example_completes_without_perturbation() {
    for file in [
        "examples/reach.seq",
        "examples/push.seq",
        "examples/pick_place.seq",
        "examples/gates.seq",
        "examples/obstacle.seq",
        "examples/point1d.seq",
        "examples/point2d.seq",
    ] {
        let s = run_example(file, None, 1);
        assert!(s.success, "{file}: {s:?}");
        assert!(s.final_violation <= 1.0, "{file}: {s:?}");
        assert_eq!(s.perturbations, 0);
        within_limits(&s, file);
    }
}

#[test]
fn every_example_completes_under_a_perturbation() {
    for (file, scenario) in [
        ("examples/push.seq", "target_moved"),
        ("examples/push.seq", "box_knocked"),
        ("examples/pick_place.seq", "stolen"),
        ("examples/pick_place.seq", "target_moved"),
        ("examples/gates.seq", "gate_moved"),
        ("examples/reach.seq", "target_moved"),
        ("examples/obstacle.seq", "obstacle"),
        ("examples/point1d.seq", "shoved"),
        ("examples/point2d.seq", "held"),
    ] {
        let s = run_example(file, Some(scenario), 2);
        assert!(s.success, "{file} / {scenario}: {s:?}");
        assert!(s.perturbations >= 1, "{file} / {scenario}: no perturbation applied");
        // Backtracks, re-targets and shoves are the motions most likely to ask for more.
        within_limits(&s, &format!("{file} / {scenario}"));
    }
}

/// Every commanded short path of the run within the joints' speed and acceleration limits.
fn within_limits(s: &Summary, what: &str) {
    let JointLimitRatio { velocity, acceleration } = s.joint_limit_ratio;
    assert!(velocity <= 1.0 && acceleration <= 1.0, "{what}: commanded {:?} of the limits", s.joint_limit_ratio);
}

#[test]
fn a_perturbed_push_re_approaches() {
    // Moving the target mid-push breaks the alignment: the controller backtracks and
    // pushes again, and the box still ends up touching the (moved) target.
    let s = run_example("examples/push.seq", Some("target_moved"), 3);
    assert!(s.success && s.backtracks >= 1, "{s:?}");
}

#[test]
fn an_obstacle_brought_into_the_path_is_avoided() {
    // The ball appears across the path to the second target. The clearance constraint
    // (3 cm) is active on the true state — the path had to bend round the ball — but never
    // violated by more than the running tolerance θ̄.
    let s = run_example("examples/obstacle.seq", Some("obstacle"), 5);
    assert!(s.success, "{s:?}");
    assert!(s.running_violation > 0.0 && s.running_violation < 1.0, "{s:?}");
    assert_eq!(s.backtracks, 0, "{s:?}");
}

#[test]
fn a_waypoint_passed_at_speed_is_recognised() {
    // point2d passes (0, 0) at about 0.9 m/s on its way to (0, 1): 2.6 cm per 30 ms cycle, more
    // than θ̂. The waypoint is checked in the cycle nearest its planned time, so the run
    // takes the planned 3.5 s without a re-target.
    let s = run_example("examples/point2d.seq", None, 6);
    assert!(s.success && s.retargets == 0 && s.time_s < 3.6, "{s:?}");
}

#[test]
fn the_grasp_events_reach_the_plant() {
    let s = run_example("examples/pick_place.seq", None, 4);
    assert_eq!(s.events, ["close", "open"]);
}

#[test]
fn the_same_seed_gives_the_same_summary() {
    let a = run_example("examples/push.seq", Some("box_knocked"), 9).deterministic();
    let b = run_example("examples/push.seq", Some("box_knocked"), 9).deterministic();
    assert_eq!(a, b);
}

#[test]
fn the_cli_reports_json_and_exit_status() {
    let bin = env!("CARGO_BIN_EXE_secmpc");
    let o = Command::new(bin).args(["run", "examples/reach.seq", "--json", "--quiet"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    for key in ["success", "time_s", "phases", "backtracks", "retargets"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for key in ["median", "p99", "max"] {
        assert!(v["cycle_us"][key].as_f64().is_some_and(|x| x > 0.0), "cycle_us.{key}");
    }
    // Not completed in too short a time: exit 3.
    let o = Command::new(bin).args(["run", "examples/reach.seq", "--duration", "1", "--quiet"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(3));
    // Errors: exit 1.
    let o = Command::new(bin).args(["run", "examples/reach.seq", "--scenario", "nope"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("target_moved"));
    let o = Command::new(bin).args(["run", "tests/diagnostics/unknown-shape.seq"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(1));
    // Plant settings by name; an unknown one is an error that lists the known ones.
    let o = Command::new(bin)
        .args(["run", "examples/point1d.seq", "--quiet", "--plant", "delay=0.02", "--plant", "joint_bandwidth=20"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(bin).args(["run", "examples/point1d.seq", "--plant", "lag=1"]).output().expect("runs");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("sensing_noise"));
}

#[test]
fn the_log_is_valid_mcap_with_the_expected_channels() {
    let dir = std::env::temp_dir().join(format!("secmpc-log-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("pick.mcap");
    let bin = env!("CARGO_BIN_EXE_secmpc");
    let o = Command::new(bin)
        .args(["run", "examples/pick_place.seq", "--quiet", "--log"])
        .arg(&path)
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&path).expect("log written");
    let summary = mcap::Summary::read(&bytes).expect("readable").expect("has a summary");
    let topics: BTreeMap<String, String> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default()))
        .collect();
    assert_eq!(topics.get("/tf").map(String::as_str), Some("foxglove.FrameTransforms"));
    assert_eq!(topics.get("/scene").map(String::as_str), Some("foxglove.SceneUpdate"));
    assert_eq!(topics.get("/plan").map(String::as_str), Some("foxglove.SceneUpdate"));
    assert_eq!(topics.get("/secmpc/cycle").map(String::as_str), Some("secmpc.Cycle"));
    assert_eq!(topics.get("/secmpc/joints").map(String::as_str), Some("secmpc.Joints"));
    let mut cycles = 0;
    let mut events = Vec::new();
    let mut outcomes = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("JSON message");
        if m.channel.topic == "/secmpc/cycle" {
            cycles += 1;
            events.extend(v["events"].as_array().into_iter().flatten().filter_map(|e| e.as_str().map(str::to_string)));
            if !v["outcome"].is_null() {
                outcomes.push((cycles, v["outcome"].clone()));
            }
        }
        if m.channel.topic == "/tf" {
            assert!(v["transforms"].as_array().is_some_and(|t| t.iter().any(|x| x["child_frame_id"] == "red")));
        }
    }
    assert!(cycles > 100, "{cycles} cycle messages");
    assert_eq!(events, ["close", "open"]);
    // The last cycle, and only it, carries the run's outcome.
    assert_eq!(outcomes, [(cycles, serde_json::json!({ "success": true, "reason": null }))]);
    // The sources and the program are attached.
    let attachments: Vec<String> = summary.attachment_indexes.iter().map(|a| a.name.clone()).collect();
    assert!(
        attachments.iter().any(|a| a.ends_with("pick_place.seq")) && attachments.contains(&"program.json".to_string()),
        "{attachments:?}"
    );
    assert!(Path::new(&path).metadata().is_ok_and(|m| m.len() > 10_000));
}

#[test]
fn an_object_that_falls_off_the_table_is_the_outcome_in_the_log() {
    let dir = std::env::temp_dir().join(format!("secmpc-fell-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let (file, log) = (dir.join("fall.seq"), dir.join("fall.mcap"));
    let text = std::fs::read_to_string("examples/pick_place.seq").expect("example");
    std::fs::write(&file, format!("{text}\nscenario off {{ at 0.3 move(red, to: (1.3, 0, 0.03)) }}\n")).expect("write");
    let o = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .args(["run", "--quiet", "--scenario", "off", "--log"])
        .arg(&log)
        .arg(&file)
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&log).expect("log written");
    let last = mcap::MessageStream::new(&bytes)
        .expect("stream")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == "/secmpc/cycle")
        .last()
        .expect("cycles");
    let v: serde_json::Value = serde_json::from_slice(&last.data).expect("JSON message");
    assert_eq!(v["outcome"]["success"], false, "{v}");
    assert_eq!(v["outcome"]["reason"]["kind"], "object_fell", "{v}");
    assert_eq!(v["outcome"]["reason"]["object"], "red", "{v}");
}

/// An example with one piece of its text replaced (the edit must apply).
fn edited(file: &str, from: &str, to: &str) -> secmpc::runtime::program::Program {
    let text = std::fs::read_to_string(file).expect("example");
    assert!(text.contains(from), "{file} has {from}");
    secmpc::compile_text(file, &text.replace(from, to)).unwrap_or_else(|e| panic!("{e}"))
}

/// The commanded short paths of a run measured against `joints`' limits, independently of
/// the summary (cubic Hermite pieces, as the plant samples them).
fn measured_ratio(program: &secmpc::runtime::program::Program, joints: &[Joint]) -> (Summary, JointLimitRatio) {
    let mut worst = JointLimitRatio::default();
    let s = run(program, &RunConfig::default(), |r| {
        worst = worst.max(JointLimitRatio::of_path(&r.command.path, joints));
    })
    .expect("run");
    (s, worst)
}

#[test]
fn a_fast_reach_keeps_the_commanded_joint_speeds_and_accelerations_within_the_limits() {
    // α = 0.0005 asks for a plan far faster than the Panda's 2.175 rad/s and 7.5-20 rad/s²
    // joints: the timing problem and the short path are bounded by the URDF's speed and
    // acceleration limits, so the plant can follow and every phase completes.
    let program = edited("examples/reach.seq", "import std.reach", "import std.reach\noptions { alpha = 0.0005 }");
    assert_eq!(program.joints[1].max_acceleration, 7.5, "the stdlib Panda carries Franka's limits");
    let (s, measured) = measured_ratio(&program, &program.joints);
    assert!(s.success, "{s:?}");
    assert_eq!(s.joint_limit_ratio, measured);
    let JointLimitRatio { velocity, acceleration } = measured;
    assert!(velocity <= 1.0 && acceleration <= 1.0, "commanded {measured:?} of the limits");
    assert!(velocity > 0.5 && acceleration > 0.5, "the limits should be nearly reached: {measured:?}");
    // Negative control: without the acceleration limits in the plan, the same task commands
    // more than Franka's accelerations.
    let mut unlimited = program.clone();
    for j in &mut unlimited.joints {
        j.max_acceleration = f64::INFINITY;
    }
    let (_, measured) = measured_ratio(&unlimited, &program.joints);
    assert!(measured.acceleration > 1.2, "{measured:?}");
}

#[test]
fn a_fast_quadrotor_respects_its_acceleration_limit_and_completes_its_laps() {
    // α = 0.005 asks for more than the vehicle's 8 m/s²: planned within 8/√3 per axis (a box
    // inside the plant's ball), the quadrotor follows and flies its laps.
    let program = edited("examples/gates.seq", "alpha = 0.25", "alpha = 0.005");
    let (s, measured) = measured_ratio(&program, &program.joints);
    assert!(s.success && s.laps >= 2, "{s:?}");
    assert!(measured.acceleration <= 1.0 && measured.acceleration > 0.5, "{measured:?}");
    assert!(s.retargets < 20, "{s:?}");
}
