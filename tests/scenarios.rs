//! Randomised scenarios: random values drawn per run from the seed (determinism, bounds, a
//! stream separate from the plant's), the `drift` action, the run summary's failure reason,
//! and `secmpc run --trials` (JSON shape, exit codes).

use std::process::Command;

use secmpc::runtime::program::{Program, Value};
use secmpc::sim::perturbation::{Drawn, draw};
use secmpc::sim::plant::{Plant, PlantConfig};
use secmpc::sim::sim::{FailureReason, RunConfig, Summary, run};

/// point1d with one extra scenario.
fn point1d_with(scenario: &str) -> Program {
    let text = std::fs::read_to_string("examples/point1d.seq").expect("point1d.seq") + "\n" + scenario;
    secmpc::compile_text("point1d.seq", &text).unwrap_or_else(|e| panic!("{e}"))
}

/// A box resting on a table and a marker in the air, with a point robot far away.
fn conveyor(scenario: &str) -> Program {
    let text = format!(
        "robot bot = point(3) home (0, 0, 1)\n\
         frame table on world at (0.5, 0, -0.025) shape box(1.2, 1.2, 0.05)\n\
         object crate shape box(0.06, 0.06, 0.06) at (0.3, 0, 0.03)\n\
         object tag at (0.5, 0.5, 0.5)\n\
         skeleton {{ phase p {{ waypoint pos(bot.body) == (1, 0, 2) }} }}\n{scenario}"
    );
    secmpc::compile_text("conveyor.seq", &text).unwrap_or_else(|e| panic!("{e}"))
}

fn run_with(program: &Program, scenario: &str, seed: u64) -> Summary {
    let config = RunConfig { scenario: Some(scenario.into()), seed, duration: 5.0, ..RunConfig::default() };
    run(program, &config, |_| {}).expect("runs")
}

const RANDOM: &str = "scenario r {\n  at uniform(0.2, 0.6) shove(bot, speed: normal(1.0, 0.3))\n  \
                      at 0 hold(bot, duration: uniform(0.1, 0.2))\n}";

#[test]
fn random_values_are_drawn_from_the_seed() {
    let program = point1d_with(RANDOM);
    let a = run_with(&program, "r", 7);
    let b = run_with(&program, "r", 7);
    assert_eq!(a.deterministic(), b.deterministic(), "same seed, same run");
    let names: Vec<(usize, &str)> = a.perturbation_values.iter().map(|v| (v.event, v.name.as_str())).collect();
    assert_eq!(names, [(0, "at"), (0, "shove.speed[1]"), (1, "hold.duration")]);
    let c = run_with(&program, "r", 8);
    assert_ne!(a.perturbation_values, c.perturbation_values, "another seed, other values");
    // A fixed value is not listed.
    let fixed = point1d_with("scenario f { at 0.5 shove(bot, speed: 1.0) }");
    assert!(run_with(&fixed, "f", 7).perturbation_values.is_empty());
}

#[test]
fn draws_stay_within_their_bounds_and_have_the_right_moments() {
    let program = point1d_with(
        "scenario r {\n  at uniform(0.2, 0.6) shove(bot, speed: normal(1.0, 0.3))\n  \
         at 0 drift(bot_target, velocity: uniform((0, -1, 2), (0.5, 1, 2)), duration: 1)\n}\n\
         object bot_target at (0, 0, 0)",
    );
    let events = &program.scenarios.iter().find(|s| s.name == "r").expect("scenario r").events;
    let (mut at, mut speed) = (Vec::new(), Vec::new());
    for seed in 0..2000 {
        let (_, values) = draw(events, seed);
        for v in values {
            match (v.name.as_str(), v.value) {
                ("at", Drawn::Scalar(x)) => at.push(x),
                ("shove.speed[1]", Drawn::Scalar(x)) => speed.push(x),
                ("drift.velocity", Drawn::Vector([x, y, z])) => {
                    assert!((0.0..=0.5).contains(&x) && (-1.0..=1.0).contains(&y) && z == 2.0, "{x} {y} {z}");
                }
                other => panic!("unexpected draw {other:?}"),
            }
        }
    }
    assert!(at.iter().all(|t| (0.2..=0.6).contains(t)));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let std = |v: &[f64]| (v.iter().map(|x| (x - mean(v)).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    // Uniform on [0.2, 0.6]: mean 0.4, std 0.4/√12 = 0.115; normal(1, 0.3). 2000 draws.
    assert!((mean(&at) - 0.4).abs() < 0.01 && (std(&at) - 0.1155).abs() < 0.01, "{} {}", mean(&at), std(&at));
    assert!((mean(&speed) - 1.0).abs() < 0.03 && (std(&speed) - 0.3).abs() < 0.02);
}

#[test]
fn a_vector_with_random_components_draws_them_and_keeps_the_fixed_ones() {
    let program = point1d_with(
        "object tag at (0, 0, 0)\n\
         scenario r { at 0 move(tag, to: (uniform(0.6, 0.8), 0.1, uniform(0, 0.05))) }\n\
         scenario n { at 0 move(tag, to: (normal(1, 0.1), 2, 3)) }",
    );
    let events = |name: &str| program.scenarios.iter().find(|s| s.name == name).expect("scenario").events.clone();
    let pick = |v: &Drawn| if let Drawn::Vector(v) = v { *v } else { panic!("{v:?}") };
    let mut spread = 0.0_f64;
    for seed in 0..200 {
        let (_, values) = draw(&events("r"), seed);
        let [x, y, z] = pick(&values[0].value);
        assert!((0.6..=0.8).contains(&x) && y == 0.1 && (0.0..=0.05).contains(&z), "{x} {y} {z}");
        let (_, values) = draw(&events("n"), seed);
        let [x, y, z] = pick(&values[0].value);
        assert!((y, z) == (2.0, 3.0), "the fixed components of a normal vector stay: {y} {z}");
        spread = spread.max((x - 1.0).abs());
    }
    assert!(spread > 0.1 && spread < 0.6, "normal(1, 0.1) over 200 draws: {spread}");
}

#[test]
fn a_random_value_does_not_change_the_plant_noise() {
    // uniform(0.5, 0.5) always draws 0.5: the run equals the fixed one, with sensing and joint
    // noise on, because the scenario's draws do not come from the plant's generator.
    let program = point1d_with(
        "scenario fixed { at 0.5 shove(bot, speed: 1.0) }\nscenario drawn { at uniform(0.5, 0.5) shove(bot, speed: 1.0) }",
    );
    let mut plant = PlantConfig::default();
    plant.set("joint_noise", 0.5).expect("setting");
    plant.set("measure_noise", 0.001).expect("setting");
    let go = |scenario: &str| {
        let config =
            RunConfig { scenario: Some(scenario.into()), seed: 3, plant: plant.clone(), ..RunConfig::default() };
        run(&program, &config, |_| {}).expect("runs")
    };
    let (a, b) = (go("fixed"), go("drawn"));
    assert_eq!(b.perturbation_values.len(), 1);
    assert_eq!(Summary { perturbation_values: Vec::new(), ..b.deterministic() }, a.deterministic());
    // Negative control: another seed changes the noise and so the run.
    let config = RunConfig { scenario: Some("fixed".into()), seed: 4, plant, ..RunConfig::default() };
    assert_ne!(run(&program, &config, |_| {}).expect("runs").deterministic(), a.deterministic());
}

#[test]
fn drift_moves_an_object_at_its_velocity_and_stops() {
    let program = conveyor("");
    let mut plant = Plant::new(&program, PlantConfig::default(), 0).expect("plant");
    let crate_ = program.object_index("crate").expect("crate");
    let tag = program.object_index("tag").expect("tag");
    assert!(plant.is_dynamic(crate_) && !plant.is_dynamic(tag));
    plant.advance(0.2); // settle on the table
    let p0 = plant.object_poses()[crate_].translation;
    let m0 = plant.object_poses()[tag].translation;
    plant.drift(crate_, [0.05, 0.02, 0.0], 1.0);
    plant.drift(tag, [0.0, -0.1, 0.05], 0.5);
    plant.advance(1.0);
    let p1 = plant.object_poses()[crate_].translation;
    let m1 = plant.object_poses()[tag].translation;
    // 1 s at (0.05, 0.02) m/s: 5 cm and 2 cm (table friction slows each 1 ms step by μg·dt).
    assert!((p1[0] - p0[0] - 0.05).abs() < 0.003 && (p1[1] - p0[1] - 0.02).abs() < 0.002, "{p0:?} → {p1:?}");
    assert!((p1[2] - p0[2]).abs() < 1e-3, "the crate stays on the table: {p0:?} → {p1:?}");
    // The marker moves along the whole velocity, for its 0.5 s.
    for (k, want) in [0.0, -0.05, 0.025].into_iter().enumerate() {
        assert!((m1[k] - m0[k] - want).abs() < 1e-3, "tag {m0:?} → {m1:?}");
    }
    // Both have stopped.
    plant.advance(0.5);
    let p2 = plant.object_poses()[crate_].translation;
    assert!((p2[0] - p1[0]).abs() < 2e-3 && (p2[1] - p1[1]).abs() < 2e-3, "{p1:?} → {p2:?}");
    assert_eq!(plant.object_poses()[tag].translation, m1);
}

#[test]
fn drift_stops_when_the_object_is_grasped() {
    // The robot's body is far from the crate; a large grasp radius lets it grasp anyway.
    let program = conveyor("");
    let crate_ = program.object_index("crate").expect("crate");
    let body = program.scene.frames.iter().position(|f| f.name == "bot.body").expect("bot.body");
    let mut config = PlantConfig::default();
    config.set("grasp_radius", 2.0).expect("setting");
    let start = |grasp: bool| {
        let mut plant = Plant::new(&program, config.clone(), 0).expect("plant");
        plant.advance(0.1);
        plant.drift(crate_, [0.1, 0.0, 0.0], 5.0);
        plant.advance(0.5);
        if grasp {
            plant.event(&secmpc::runtime::program::EventKind::Close, &[body]);
            assert!(plant.is_grasped(crate_));
        }
        let x = plant.object_poses()[crate_].translation[0];
        plant.advance(0.5);
        plant.object_poses()[crate_].translation[0] - x
    };
    // The robot stands still, so the held crate does not move: the drift has ended.
    assert!(start(true).abs() < 1e-6);
    // Negative control: ungrasped, it drifts on (5 cm in 0.5 s).
    assert!((start(false) - 0.05).abs() < 0.003);
}

#[test]
fn a_scenario_drift_is_applied_and_its_values_listed() {
    let program =
        conveyor("scenario belt { at 0.1 drift(crate, velocity: uniform((0.02, 0, 0), (0.04, 0, 0)), duration: 1) }");
    let s = run_with(&program, "belt", 1);
    assert_eq!(s.perturbations, 1);
    let Some(Drawn::Vector(v)) = s.perturbation_values.first().map(|v| v.value) else { panic!("{s:?}") };
    assert!((0.02..=0.04).contains(&v[0]));
}

#[test]
fn a_failed_run_says_why_and_where() {
    let program = point1d_with("");
    let config = RunConfig { duration: 0.5, ..RunConfig::default() };
    let s = run(&program, &config, |_| {}).expect("runs");
    assert!(!s.success);
    assert_eq!((s.reason.clone(), s.phase.as_str()), (Some(FailureReason::TimeLimit), "reach"));
    let json = serde_json::to_value(&s).expect("json");
    assert_eq!(json["reason"]["kind"], "time_limit");
    assert!(json["reason"]["message"].as_str().is_some_and(|m| m.contains("time limit")));
    let ok = run(&program, &RunConfig::default(), |_| {}).expect("runs");
    assert!(ok.success && ok.reason.is_none());
    assert_eq!(serde_json::to_value(&ok).expect("json")["reason"], serde_json::Value::Null);
    // A waypoint outside the joint's limits: the waypoint problem is infeasible to the end,
    // and the reason names the constraint and where it is written.
    let text = "robot bot = point(1) home (0) limits [-1, 1]\n\
                skeleton {\n  phase reach {\n    waypoint pos(bot.body).x == 5\n  }\n}\n";
    let program = secmpc::compile_text("far.seq", text).unwrap_or_else(|e| panic!("{e}"));
    let s = run(&program, &RunConfig { duration: 1.0, ..RunConfig::default() }, |_| {}).expect("runs");
    let Some(FailureReason::Infeasible { constraint, at }) = &s.reason else { panic!("{s:?}") };
    assert!(constraint.contains("pos(bot.body).x == 5") && at == "far.seq:4:14", "{constraint} at {at}");
}

#[test]
fn an_object_pushed_off_the_table_ends_the_run() {
    // The crate is moved past the table's edge: it falls, and the run stops at once.
    let program = conveyor("scenario off { at 0.2 move(crate, to: (1.3, 0, 0.03)) }");
    let s = run_with(&program, "off", 0);
    assert!(!s.success && s.time_s < 1.5, "{s:?}");
    assert_eq!(s.reason, Some(FailureReason::ObjectFell { object: "crate".into() }));
}

#[test]
fn fixed_scenario_values_are_written_as_in_format_2() {
    // A version-2 reader's shape: bare numbers and vectors.
    let program = point1d_with("");
    let shoved = serde_json::to_value(&program.scenarios[0].events[0]).expect("json");
    assert_eq!(shoved["trigger"], serde_json::json!({"type": "time", "t": 0.5}));
    assert_eq!(shoved["action"], serde_json::json!({"type": "shove", "velocity": [1.0]}));
    let old = program.to_json().replace("\"format_version\": 3", "\"format_version\": 2");
    assert_eq!(Program::from_json(&old).expect("a version-2 file loads").scenarios, program.scenarios);
}

#[test]
fn a_program_file_with_an_impossible_random_value_is_rejected() {
    let program = point1d_with("scenario r { at uniform(0.2, 0.6) shove(bot, speed: 1) }");
    let json = program.to_json();
    assert!(Program::from_json(&json).is_ok());
    let bad = json.replace("\"lo\": 0.2", "\"lo\": 0.9");
    assert_ne!(bad, json);
    let err = Program::from_json(&bad).expect_err("lo > hi");
    assert!(err.to_string().contains("LO ≤ HI"), "{err}");
    assert!(matches!(
        program.scenarios[1].events[0].trigger,
        secmpc::runtime::program::Trigger::Time { t: Value::Uniform { .. } }
    ));
}

fn secmpc_run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_secmpc")).arg("run").args(args).output().expect("the binary runs")
}

#[test]
fn trials_print_one_json_report_and_exit_by_outcome() {
    let o = secmpc_run(&["examples/point1d.seq", "--scenario", "shoved", "--trials", "6", "--jobs", "2", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!((v["trials"].as_u64(), v["successes"].as_u64(), v["rate"].as_f64()), (Some(6), Some(6), Some(1.0)));
    let ci = v["ci95"].as_array().expect("ci95");
    assert!(ci.len() == 2 && ci[0].as_f64().is_some_and(|lo| lo > 0.5 && lo < 1.0) && ci[1] == 1.0, "{ci:?}");
    for (group, keys) in [
        ("time_s", &["median", "p90", "max"][..]),
        ("backtracks", &["median", "max"]),
        ("cycle_us", &["median", "p99", "max"]),
    ] {
        for k in keys {
            assert!(v[group][k].as_f64().is_some(), "{group}.{k}");
        }
    }
    assert_eq!(v["failures"].as_array().map(Vec::len), Some(0));
    // Too short a time: every trial fails (exit 3), each failure with seed, reason, phase, time.
    let o = secmpc_run(&["examples/point1d.seq", "--trials", "3", "--seed", "10", "--duration", "0.5", "--json"]);
    assert_eq!(o.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let failures = v["failures"].as_array().expect("failures");
    let seeds: Vec<u64> = failures.iter().filter_map(|f| f["seed"].as_u64()).collect();
    assert_eq!(seeds, [10, 11, 12]);
    assert_eq!(failures[0]["reason"]["kind"], "time_limit");
    assert_eq!(failures[0]["phase"], "reach");
    assert!(failures[0]["time_s"].as_f64().is_some_and(|t| t >= 0.5));
    assert_eq!(v["time_s"], serde_json::Value::Null);
    // The text table, and errors: exit 1.
    let o = secmpc_run(&["examples/point1d.seq", "--trials", "2", "--quiet"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("2/2 trials succeeded"));
    assert_eq!(secmpc_run(&["examples/point1d.seq", "--trials", "0"]).status.code(), Some(1));
    assert_eq!(secmpc_run(&["examples/point1d.seq", "--trials", "2", "--scenario", "nope"]).status.code(), Some(1));
}

#[test]
fn the_trials_do_not_depend_on_the_number_of_jobs() {
    let go = |jobs: &str| {
        let o = secmpc_run(&["examples/point2d.seq", "--scenario", "held", "--trials", "4", "--jobs", jobs, "--json"]);
        let mut v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
        v["cycle_us"] = serde_json::Value::Null;
        v
    };
    assert_eq!(go("1"), go("2"));
}

#[test]
fn every_example_program_survives_a_json_round_trip_bit_for_bit() {
    // Every f64 (quaternions from rotation matrices among them) reads back as it was written.
    for name in
        ["carousel", "gates", "obstacle", "pick_place", "point1d", "point2d", "push", "reach", "rearrange", "stack"]
    {
        let program = secmpc::compile_file(format!("examples/{name}.seq")).unwrap_or_else(|e| panic!("{name}: {e}"));
        let text = program.to_json();
        let again = Program::from_json(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(again == program, "{name}: the program changed in the round trip");
        assert_eq!(again.to_json(), text, "{name}");
    }
}
