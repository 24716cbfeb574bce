//! The SECMPC controller against a perfect-tracking plant: completion, temporal consistency,
//! backtracking, re-targeting, re-planning, DOFs, bad observations and time budgets.

use secmpc::runtime::controller::{
    Command, Controller, CycleError, Observation, PredictionSettings, Settings, Warning,
};
use secmpc::runtime::kin::{FrameTable, Kinematics};
use secmpc::runtime::program::{EventKind, Pose, Program};
use secmpc::sim::tracking::PerfectTracking;

fn compile_text(name: &str, text: &str) -> Program {
    secmpc::compile_text(name, text).unwrap_or_else(|e| panic!("{e}"))
}

fn compile(path: &str) -> Program {
    secmpc::compile_file(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The perfect-tracking host with the program it runs; each step is one cycle.
struct Sim {
    program: Program,
    host: PerfectTracking,
    cycle: f64,
}

impl std::ops::Deref for Sim {
    type Target = PerfectTracking;
    fn deref(&self) -> &PerfectTracking {
        &self.host
    }
}

impl std::ops::DerefMut for Sim {
    fn deref_mut(&mut self) -> &mut PerfectTracking {
        &mut self.host
    }
}

impl Sim {
    fn new(program: Program, cycle: f64) -> Self {
        Self::with_settings(program, cycle, Settings::default())
    }

    fn with_settings(program: Program, cycle: f64, settings: Settings) -> Self {
        let host = PerfectTracking::new(&program, settings).expect("controller");
        Sim { program, host, cycle }
    }

    fn step(&mut self) -> Command {
        let cmd = self.host.step(self.cycle).expect("a good observation").clone();
        assert_finite(&cmd);
        cmd
    }

    /// The pose the next observation reports of object `o`.
    fn pose(&mut self, o: usize) -> &mut Pose {
        self.host.objects[o].as_mut().expect("every object is seen")
    }

    /// Steps until done (or the limit); returns the commands.
    fn run(&mut self, limit: f64) -> Vec<Command> {
        let mut out = Vec::new();
        while self.time < limit {
            let c = self.step();
            let done = c.done;
            out.push(c);
            if done {
                break;
            }
        }
        out
    }

    fn object(&self, name: &str) -> usize {
        self.program.objects.iter().position(|o| o.name == name).expect("object")
    }
}

fn assert_finite(cmd: &Command) {
    let all = cmd
        .path
        .positions
        .iter()
        .chain(&cmd.path.velocities)
        .chain(&cmd.path.times)
        .chain(&cmd.waypoints)
        .chain(&cmd.durations)
        .chain(&cmd.dofs);
    for v in all {
        assert!(v.is_finite(), "the command holds a non-finite value: {cmd:?}");
    }
}

fn frame_position(program: &Program, q: &[f64], frame: &str) -> nalgebra::Vector3<f64> {
    let kin = Kinematics::new(program);
    let mut table = FrameTable::new(program.scene.frames.len(), 0);
    kin.update_robot(q, &mut table);
    let f = program.scene.frames.iter().position(|fr| fr.name == frame).expect("frame");
    *table.pos(f)
}

#[test]
fn reach_completes_all_phases_under_perfect_tracking() {
    let mut sim = Sim::new(compile("examples/reach.seq"), 0.03);
    let cmds = sim.run(30.0);
    let last = cmds.last().expect("commands");
    assert!(last.done, "not done after {} s", sim.time);
    let progressed: usize = cmds.iter().map(|c| c.progressed).sum();
    assert_eq!(progressed, 4);
    assert_eq!(cmds.iter().map(|c| c.backtracks + c.retargets).sum::<usize>(), 0);
    // Every target was reached by the tool centre point.
    let tcp = frame_position(&sim.program, &sim.q, "panda.tcp");
    let t4 = sim.program.objects[sim.object("t4")].initial_pose.translation;
    assert!((tcp - nalgebra::Vector3::from(t4)).norm() < 0.02, "tcp {tcp} vs t4 {t4:?}");
    // It arrived when it said it would: the first plan's time to go, within a cycle or two.
    let predicted = cmds[1].time_to_go + cmds[1].time;
    assert!((sim.time - predicted).abs() < 0.1, "done at {}, predicted {predicted}", sim.time);
}

#[test]
fn consecutive_cycles_are_temporally_consistent() {
    // Property 1 of the paper: without perturbation the plan of the next cycle is the same,
    // shifted by the elapsed time. Tolerance: 1e-4 s on durations, 1e-4 rad/s on velocities.
    let mut sim = Sim::new(compile("examples/reach.seq"), 0.03);
    let cmds = sim.run(30.0);
    let mut compared = 0;
    for w in cmds.windows(2).skip(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.progressed > 0 || b.done || a.durations.len() != b.durations.len() || a.durations[0] < 0.2 {
            continue;
        }
        let delta = b.time - a.time;
        assert!(
            (b.durations[0] - (a.durations[0] - delta)).abs() < 1e-4,
            "τ₁: {} vs {} − {delta}",
            b.durations[0],
            a.durations[0]
        );
        for (x, y) in a.durations[1..].iter().zip(&b.durations[1..]) {
            assert!((x - y).abs() < 1e-4, "τ: {x} vs {y}");
        }
        for (x, y) in a.waypoint_velocities.iter().zip(&b.waypoint_velocities) {
            assert!((x - y).abs() < 1e-4, "v: {x} vs {y}");
        }
        compared += 1;
    }
    assert!(compared > 100, "only {compared} cycle pairs compared");
}

/// A point robot approaching a marker in three phases; the last two must stay in line with it.
const CORRIDOR: &str = r#"
robot bot = point(2) home (0, 0)
object marker shape sphere(0.05) at (1, 0, 0)
skeleton {
  phase approach {
    waypoint xy(pos(bot.body)) == xy(pos(marker)) - (0.4, 0)
  }
  running inline: pos(bot.body).y - pos(marker).y == 0 tol 0.05
  phase align {
    waypoint xy(pos(bot.body)) == xy(pos(marker)) - (0.2, 0)
  }
  phase touch {
    waypoint xy(pos(bot.body)) == xy(pos(marker)) - (0.05, 0)
  }
}
"#;

#[test]
fn a_broken_running_constraint_backtracks_and_the_task_still_completes() {
    let mut sim = Sim::new(compile_text("corridor.seq", CORRIDOR), 0.03);
    let marker = sim.object("marker");
    let mut moved = false;
    let mut backtracks = 0;
    let mut cmds = Vec::new();
    while sim.time < 30.0 {
        let c = sim.step();
        backtracks += c.backtracks;
        // In the last phase, move the marker sideways: the robot is no longer in line.
        if !moved && c.phase == 2 {
            sim.pose(marker).translation[1] += 0.3;
            moved = true;
        }
        let done = c.done;
        cmds.push(c);
        if done {
            break;
        }
    }
    assert!(moved && backtracks >= 1, "moved {moved}, backtracks {backtracks}");
    assert!(cmds.iter().any(|c| c.warnings.iter().any(|w| matches!(w, Warning::Backtrack { .. }))));
    assert!(cmds.last().is_some_and(|c| c.done), "not done after {} s", sim.time);
    let end = frame_position(&sim.program, &sim.q, "bot.body");
    assert!((end.y - 0.3).abs() < 0.02 && (end.x - 0.95).abs() < 0.02, "ended at {end}");
}

#[test]
fn a_missed_waypoint_is_retargeted() {
    let mut sim = Sim::new(compile_text("corridor.seq", CORRIDOR), 0.03);
    let mut shoved = false;
    let mut retargets = 0;
    let mut done = false;
    while sim.time < 30.0 {
        let c = sim.step();
        retargets += c.retargets;
        // Two cycles before the first waypoint is due (τ ≤ 0.08 s, under the cutoff, so the
        // timing is frozen), knock the robot off its path: neither of the two observations
        // around the planned arrival, nor the motion between them, is at the waypoint.
        if !shoved && c.phase == 0 && c.durations.first().is_some_and(|t| *t < 0.08) {
            sim.q[0] -= 0.15;
            shoved = true;
        }
        if c.done {
            done = true;
            break;
        }
    }
    assert!(shoved, "the shove never happened");
    assert!(retargets >= 1, "no re-target");
    assert!(done, "not done after {} s", sim.time);
}

#[test]
fn a_moved_target_changes_the_far_waypoints_at_once() {
    let mut sim = Sim::new(compile("examples/reach.seq"), 0.03);
    for _ in 0..5 {
        sim.step();
    }
    let t4 = sim.object("t4");
    let before = sim.step();
    assert_eq!(before.phase, 0);
    sim.pose(t4).translation = [0.45, -0.2, 0.35];
    let after = sim.step();
    let n = sim.program.joints.len();
    let far = &after.waypoints[3 * n..4 * n];
    let tcp = frame_position(&sim.program, far, "panda.tcp");
    assert!((tcp - nalgebra::Vector3::new(0.45, -0.2, 0.35)).norm() < 1e-3, "the last waypoint reaches {tcp}");
    assert!(after.durations[3] != before.durations[3], "the timing of the far phase did not change");
    let cmds = sim.run(40.0);
    assert!(cmds.last().is_some_and(|c| c.done));
}

/// A deterministic noise sample, uniform in [−1, 1) (xorshift64).
fn noise(state: &mut u64) -> f64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// `p` turned by `yaw` [rad] about the world's z axis.
fn yawed(p: &Pose, yaw: f64) -> Pose {
    let (c, s) = ((0.5 * yaw).cos(), (0.5 * yaw).sin());
    let [w, x, y, z] = p.rotation;
    Pose { translation: p.translation, rotation: [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w] }
}

/// The Newton steps of the waypoint solves between 0.3 s and 1.5 s of reach.seq, with every
/// target sensed with uniform noise of ±`amplitude` m per axis and ±5·`amplitude` rad of yaw.
fn waypoint_steps_under_sensing_noise(settings: Settings, amplitude: f64) -> usize {
    let mut sim = Sim::with_settings(compile("examples/reach.seq"), 0.03, settings);
    let truth: Vec<Pose> = (0..sim.program.objects.len()).map(|o| *sim.pose(o)).collect();
    let mut state = 0x9e37_79b9_7f4a_7c15;
    let mut steps = 0;
    while sim.time < 1.5 {
        for (o, p) in truth.iter().enumerate() {
            let mut sensed = yawed(p, 5.0 * amplitude * noise(&mut state));
            for v in &mut sensed.translation {
                *v += amplitude * noise(&mut state);
            }
            *sim.pose(o) = sensed;
        }
        let c = sim.step();
        if sim.time > 0.3 {
            steps += c.stats.waypoints.map_or(0, |s| s.iterations);
        }
    }
    steps
}

#[test]
fn sensing_noise_on_still_objects_is_not_chased() {
    // Noise of 1 mm and 0.005 rad: with the targets held the waypoint solves take the steps
    // they take without noise (the plan follows the moving start); planning on every sample,
    // they take the three warm steps in every cycle.
    let noise_free = waypoint_steps_under_sensing_noise(Settings::default(), 0.0);
    let held = waypoint_steps_under_sensing_noise(Settings::default(), 0.001);
    let every_sample = Settings {
        prediction: PredictionSettings { still_distance: 0.0, still_angle: 0.0, ..Default::default() },
        ..Settings::default()
    };
    let chased = waypoint_steps_under_sensing_noise(every_sample, 0.001);
    eprintln!("waypoint Newton steps: {noise_free} without noise, {held} held, {chased} planned on every sample");
    assert!(held <= noise_free + 2, "{held} steps held against {noise_free} without noise");
    assert!(chased >= 3 * held, "{chased} steps planning on every sample against {held} held");
}

#[test]
fn a_negative_or_nan_noise_band_is_a_setup_error() {
    let program = compile("examples/reach.seq");
    for (still_distance, still_angle) in [(-0.001, 0.02), (0.004, f64::NAN), (f64::INFINITY, 0.02)] {
        let prediction = PredictionSettings { still_distance, still_angle, ..Default::default() };
        let err = Controller::new(&program, Settings { prediction, ..Settings::default() }).err();
        assert!(
            err.as_ref().is_some_and(|e| e.to_string().contains("still_distance")),
            "({still_distance}, {still_angle}): {err:?}"
        );
    }
}

#[test]
fn a_still_object_is_held_within_its_noise_band_unless_it_touches_another() {
    let mut sim = Sim::new(compile("examples/reach.seq"), 0.03);
    for _ in 0..5 {
        sim.step();
    }
    let n = sim.program.joints.len();
    let t4 = sim.object("t4");
    let far = |sim: &Sim, c: &Command| frame_position(&sim.program, &c.waypoints[3 * n..4 * n], "panda.tcp");
    let held = nalgebra::Vector3::from(sim.pose(t4).translation);
    // 3 mm, within the default 4 mm: the plan keeps the held pose.
    sim.pose(t4).translation[1] += 0.003;
    let c = sim.step();
    assert!((far(&sim, &c) - held).norm() < 1e-4, "the last waypoint moved to {}", far(&sim, &c));
    // 6 mm from the held pose: the plan takes the sample in this cycle.
    sim.pose(t4).translation[1] += 0.003;
    let moved = nalgebra::Vector3::from(sim.pose(t4).translation);
    let c = sim.step();
    assert!((far(&sim, &c) - moved).norm() < 1e-3, "the last waypoint reaches {}, not {moved}", far(&sim, &c));
    assert!(sim.run(40.0).last().is_some_and(|c| c.done));

    // A target that touches another object (4 cm from a second sphere, which could push it) is
    // planned where it is sensed: 3 mm are taken at once.
    let text = std::fs::read_to_string("examples/reach.seq").expect("reach.seq");
    let t4_line = "object t4 shape sphere(0.02) at (0.3, 0.3, 0.5)\n";
    assert!(text.contains(t4_line));
    let text = text.replace(t4_line, &format!("{t4_line}object pad shape sphere(0.02) at (0.3, 0.3, 0.46)\n"));
    let mut sim = Sim::new(compile_text("touching.seq", &text), 0.03);
    for _ in 0..5 {
        sim.step();
    }
    let t4 = sim.object("t4");
    sim.pose(t4).translation[1] += 0.003;
    let moved = nalgebra::Vector3::from(sim.pose(t4).translation);
    let c = sim.step();
    assert!((far(&sim, &c) - moved).norm() < 1e-3, "the last waypoint reaches {}, not {moved}", far(&sim, &c));
}

#[test]
fn a_warm_waypoint_solve_takes_its_few_steps_and_goes_on_while_infeasible() {
    use secmpc::runtime::nlp::{SolveStats, Status};
    let settings = Settings { warm_iterations: 1, ..Settings::default() };
    let tol = settings.feasibility_tol;
    let mut sim = Sim::with_settings(compile("examples/reach.seq"), 0.03, settings);
    // A solve after one (of the same phase) that left a feasible plan, converged or cut short
    // at its step limit, is warm and takes one step: the steps carry on from cycle to cycle.
    let continues =
        |s: &SolveStats| matches!(s.status, Status::Converged | Status::MaxIterations) && s.max_violation <= tol;
    let mut previous = sim.step().stats.waypoints.expect("a waypoint solve");
    let mut warm = 0;
    while warm < 5 || !continues(&previous) {
        let stats = sim.step().stats.waypoints.expect("a waypoint solve");
        if continues(&previous) {
            assert!(stats.iterations <= 1, "a warm solve took {} steps", stats.iterations);
            warm += 1;
        }
        previous = stats;
        assert!(sim.time < 2.0, "{warm} warm solves by {} s", sim.time);
    }
    // Small moves of the far target: where one step leaves the plan feasible but short of
    // convergence, the next solve carries on warm with its one step.
    let t4 = sim.object("t4");
    let mut after_cut = 0;
    for mm in 1..=20 {
        sim.pose(t4).translation[1] += 0.001 * f64::from(mm);
        let stats = sim.step().stats.waypoints.expect("a waypoint solve");
        if stats.status == Status::MaxIterations && continues(&stats) {
            let next = sim.step().stats.waypoints.expect("a waypoint solve");
            assert!(next.iterations <= 1, "the solve after one cut short took {} steps", next.iterations);
            // One that stops at its one step again shows the cap (a full solve goes on to 60).
            after_cut += usize::from(next.status == Status::MaxIterations);
        }
    }
    eprintln!("after cut {after_cut}");
    assert!(after_cut > 0, "no solve cut short and feasible was carried on warm");
    // A jump of 0.4 m before a warm solve: one Gauss-Newton step of the arm's kinematics leaves
    // the far waypoint off by more than the feasibility tolerance, and the solve goes on.
    while !continues(&previous) {
        previous = sim.step().stats.waypoints.expect("a waypoint solve");
    }
    sim.pose(t4).translation = [0.45, -0.2, 0.35];
    let after = sim.step();
    assert_eq!(after.phase, 0);
    let stats = after.stats.waypoints.expect("a waypoint solve");
    assert!(stats.iterations > 1, "the solve stopped after {} step(s)", stats.iterations);
    assert!(stats.max_violation <= Settings::default().feasibility_tol, "violation {}", stats.max_violation);
    assert!(!after.warnings.iter().any(|w| matches!(w, Warning::WaypointInfeasible { .. })), "{:?}", after.warnings);
    let n = sim.program.joints.len();
    let tcp = frame_position(&sim.program, &after.waypoints[3 * n..4 * n], "panda.tcp");
    assert!((tcp - nalgebra::Vector3::new(0.45, -0.2, 0.35)).norm() < 1e-3, "the last waypoint reaches {tcp}");
    assert!(sim.run(40.0).last().is_some_and(|c| c.done));
}

#[test]
fn dofs_follow_the_objects_that_constrain_them() {
    // push.place is where the red box will end up: next to green. Move green; place moves.
    let mut sim = Sim::new(compile("examples/push.seq"), 0.03);
    sim.step();
    let c = sim.step();
    let place0 = c.dofs.clone();
    let green = sim.object("green");
    sim.pose(green).translation[1] += 0.1;
    let c = sim.step();
    assert!(
        (c.dofs[1] - place0[1] - 0.1).abs() < 0.02 && (c.dofs[0] - place0[0]).abs() < 0.05,
        "place {:?} → {:?}",
        place0,
        c.dofs
    );
}

#[test]
fn bad_observations_are_rejected_and_change_nothing() {
    let program = compile("examples/reach.seq");
    let mut sim = Sim::new(program.clone(), 0.03);
    for _ in 0..10 {
        sim.step();
    }
    let snapshot = format!("{:?}", sim.controller());
    let n = program.joints.len();
    let good_q = sim.q.clone();
    let zeros = vec![0.0; n];
    let all = sim.objects.clone();
    let mut nan_q = good_q.clone();
    nan_q[2] = f64::NAN;
    let mut inf_qdot = zeros.clone();
    inf_qdot[0] = f64::INFINITY;
    let short = &good_q[..n - 1];
    let missing = &all[1..];
    let mut extra = all.clone();
    extra.push(all[0]);
    let mut nan_pose = all.clone();
    nan_pose[0] = Some(Pose { translation: [f64::NAN, 0.0, 0.0], rotation: [1.0, 0.0, 0.0, 0.0] });
    let mut zero_quat = all.clone();
    zero_quat[1] = Some(Pose { translation: [0.5, 0.0, 0.0], rotation: [0.0; 4] });
    let t = sim.time;
    let cases: Vec<(Observation<'_>, &str)> = vec![
        (Observation { time: t, q: &nan_q, qdot: &zeros, objects: &all }, "NaN position"),
        (Observation { time: t, q: &good_q, qdot: &inf_qdot, objects: &all }, "infinite velocity"),
        (Observation { time: t, q: short, qdot: &zeros, objects: &all }, "wrong length"),
        (Observation { time: t, q: &good_q, qdot: &zeros, objects: missing }, "missing object"),
        (Observation { time: t, q: &good_q, qdot: &zeros, objects: &extra }, "one object too many"),
        (Observation { time: t, q: &good_q, qdot: &zeros, objects: &nan_pose }, "NaN object pose"),
        (Observation { time: t - 1.0, q: &good_q, qdot: &zeros, objects: &all }, "time going backwards"),
        (Observation { time: f64::NAN, q: &good_q, qdot: &zeros, objects: &all }, "NaN time"),
        (Observation { time: t, q: &good_q, qdot: &zeros, objects: &zero_quat }, "zero quaternion"),
    ];
    for (obs, what) in &cases {
        let r = sim.controller_mut().cycle(obs);
        assert!(r.is_err(), "{what} was accepted");
        assert_eq!(format!("{:?}", sim.controller()), snapshot, "{what} changed the controller");
        let r = sim.controller_mut().observe(obs);
        assert!(r.is_err(), "{what} was accepted between cycles");
        assert_eq!(format!("{:?}", sim.controller()), snapshot, "{what} between cycles changed the controller");
    }
    assert!(matches!(sim.controller_mut().cycle(&cases[6].0), Err(CycleError::TimeWentBackwards { .. })));
    // And the controller carries on.
    let cmds = sim.run(30.0);
    assert!(cmds.last().is_some_and(|c| c.done));
}

#[test]
fn an_unseen_object_uses_its_last_pose() {
    let program = compile("examples/reach.seq");
    let mut sim = Sim::new(program, 0.03);
    sim.step();
    sim.objects[2] = None;
    let cmd = sim.step();
    assert!(cmd.warnings.iter().any(|w| matches!(w, Warning::ObjectNotSeen { object: 2 })));
}

#[test]
fn a_time_budget_is_honoured_with_the_best_iterate() {
    let program = compile("examples/reach.seq");
    let settings = Settings { cycle_budget: Some(std::time::Duration::from_nanos(1)), ..Settings::default() };
    let mut controller = Controller::new(&program, settings).expect("controller");
    let q: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
    let objects: Vec<Option<Pose>> = program.objects.iter().map(|o| Some(o.initial_pose)).collect();
    let zeros = vec![0.0; q.len()];
    for k in 0..3 {
        let cmd = controller
            .cycle(&Observation { time: 0.03 * k as f64, q: &q, qdot: &zeros, objects: &objects })
            .expect("cycle");
        assert_finite(cmd);
        let statuses = [cmd.stats.waypoints, cmd.stats.short_path];
        assert!(
            statuses.iter().flatten().any(|s| s.status == secmpc::runtime::nlp::Status::OutOfTime),
            "no sub-problem reported running out of time: {:?}",
            cmd.stats
        );
        assert!(cmd.warnings.iter().any(|w| matches!(w, Warning::OutOfTime { .. })));
    }
}

#[test]
fn a_repeating_skeleton_keeps_going_round() {
    let mut sim = Sim::new(compile("examples/gates.seq"), 0.1);
    let mut progressed = 0;
    while sim.time < 40.0 {
        let c = sim.step();
        assert!(!c.done, "a repeating skeleton is never done");
        progressed += c.progressed;
    }
    // Four gates of two phases each: at least two full rounds in 40 s.
    assert!(progressed >= 16, "only {progressed} phases in 40 s");
}

#[test]
fn events_fire_on_reaching_the_waypoint_and_pick_and_place_completes() {
    // The host closes the gripper on `close` and from then on carries the box with the tool.
    let mut sim = Sim::new(compile("examples/pick_place.seq"), 0.03);
    let red = sim.object("red");
    let tcp = sim.program.scene.frames.iter().position(|f| f.name == "panda.tcp").expect("tcp");
    let kin = Kinematics::new(&sim.program);
    let mut table = FrameTable::new(sim.program.scene.frames.len(), 0);
    let mut held: Option<nalgebra::Vector3<f64>> = None;
    let mut events = Vec::new();
    let mut done = false;
    while sim.time < 40.0 {
        let c = sim.step();
        kin.update_robot(&sim.q, &mut table);
        let p = *table.pos(tcp);
        for e in &c.events {
            let name = e.get(&sim.program).expect("an event of the program").kind.name().to_string();
            if name == "close" {
                held = Some(nalgebra::Vector3::from(sim.pose(red).translation) - p);
            } else if name == "open" {
                held = None;
            }
            events.push((name, sim.program.phases[e.phase].name.clone()));
        }
        if let Some(offset) = held {
            let at = p + offset;
            sim.pose(red).translation = [at.x, at.y, at.z];
        }
        if c.done {
            done = true;
            break;
        }
    }
    let names: Vec<&str> = events.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["close", "open"], "{events:?}");
    assert_eq!(events[0].1, "grasp.grasp");
    assert!(done, "not done after {} s", sim.time);
    // The box rests on the green one.
    let green = sim.program.objects[sim.object("green")].initial_pose.translation;
    let box_at = sim.pose(red).translation;
    assert!((box_at[0] - green[0]).abs() < 0.02 && (box_at[1] - green[1]).abs() < 0.02, "box at {box_at:?}");
    assert!((box_at[2] - (green[2] + 0.04 + 0.025)).abs() < 0.02, "box at height {}", box_at[2]);
}

#[test]
fn the_done_state_holds_the_final_waypoint() {
    let mut sim = Sim::new(compile("examples/point2d.seq"), 0.05);
    let cmds = sim.run(20.0);
    assert!(cmds.last().is_some_and(|c| c.done));
    for _ in 0..40 {
        let c = sim.step();
        assert!(c.done && c.time_to_go == 0.0);
    }
    let end = frame_position(&sim.program, &sim.q, "bot.body");
    assert!((end.x).abs() < 0.01 && (end.y - 1.0).abs() < 0.01, "drifted to {end}");
}

/// A point robot reaching a goal on its axis.
const RECEDING: &str = "robot bot = point(1) home (0)\nobject goal shape sphere(0.02) at (1, 0, 0)\nskeleton {\n  phase reach {\n    waypoint pos(bot.body).x == pos(goal).x\n  }\n}\n";

#[test]
fn a_receding_target_is_predicted_and_caught_without_a_stall() {
    // The same goal receding at 15 cm/s, its motion predicted from the sensed history: the
    // timing aims where it will be, the time to it shrinks, and the robot meets it.
    let mut sim = Sim::new(compile_text("run.seq", RECEDING), 0.03);
    let goal = sim.object("goal");
    let mut stalled = false;
    while sim.time < 20.0 {
        sim.pose(goal).translation[0] += 0.15 * 0.03;
        let c = sim.step();
        stalled |= c.warnings.iter().any(|w| matches!(w, Warning::Stalled { .. }));
        if c.done {
            break;
        }
    }
    assert!(sim.time < 6.0 && !stalled, "done at {:.2} s, stalled: {stalled}", sim.time);
    let end = frame_position(&sim.program, &sim.q, "bot.body").x;
    assert!((end - sim.pose(goal).translation[0]).abs() < 0.03, "at {end}");
}

#[test]
fn a_receding_waypoint_is_detected_as_a_stall_and_the_timing_commits() {
    // The target recedes at 15 cm/s, faster than the timing-optimal approach closes in: the
    // time to the waypoint grows cycle after cycle. Once the stall is detected the timing is
    // frozen: τ₁ then shrinks by exactly the elapsed time until the waypoint is due. (With the
    // target's motion not predicted: the stall detector is the fallback for a waypoint that
    // runs away in a way its sensed history does not tell.)
    let settings =
        Settings { prediction: PredictionSettings { window: 0.0, ..Default::default() }, ..Settings::default() };
    let mut sim = Sim::with_settings(compile_text("run.seq", RECEDING), 0.03, settings);
    let goal = sim.object("goal");
    let mut after_stall: Vec<Command> = Vec::new();
    while sim.time < 20.0 && after_stall.len() < 6 {
        sim.pose(goal).translation[0] += 0.15 * 0.03;
        let c = sim.step();
        if !after_stall.is_empty() || c.warnings.iter().any(|w| matches!(w, Warning::Stalled { .. })) {
            after_stall.push(c);
        }
    }
    assert!(!after_stall.is_empty(), "the stall was not detected");
    for w in after_stall.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.retargets > 0 || a.durations.is_empty() || b.durations.is_empty() || a.durations[0] <= 0.03 {
            break;
        }
        assert!(
            (b.durations[0] - (a.durations[0] - 0.03)).abs() < 1e-9,
            "τ₁ {} after {}: not committed",
            b.durations[0],
            a.durations[0]
        );
    }
}

#[test]
fn a_waypoint_passed_between_two_cycles_counts() {
    // point2d passes (0, 0) at about 0.9 m/s: 9 cm per 0.1 s cycle, so no observation need be
    // within θ̂ = 2 cm of it. The motion between the two observations around the planned
    // arrival is, so the phase progresses without a re-target, and the task ends when the
    // first plan said.
    let mut sim = Sim::new(compile("examples/point2d.seq"), 0.1);
    let commands = sim.run(20.0);
    let first = commands[0].time_to_go;
    let last = commands.last().expect("commands");
    assert!(last.done, "not done");
    assert_eq!(commands.iter().map(|c| c.retargets).sum::<usize>(), 0);
    assert!((last.time - first).abs() <= 0.1 + 1e-9, "done at {} s, planned {first} s", last.time);
    // Checking the observations alone misses it.
    let settings = Settings { passage_samples: 0, ..Settings::default() };
    let mut sim = Sim::with_settings(compile("examples/point2d.seq"), 0.1, settings.clone());
    let commands = sim.run(20.0);
    assert!(commands.iter().map(|c| c.retargets).sum::<usize>() >= 1, "no re-target without the passage check");
    // A host that shows the controller every 1 ms state in between needs no passage check:
    // the pass is met on a state it observed, and the task ends when the first plan said.
    let mut host = PerfectTracking::new(&compile("examples/point2d.seq"), settings).expect("controller");
    let (mut retargets, mut planned) = (0, None);
    while host.time < 20.0 {
        let c = host.cycle().expect("cycle");
        retargets += c.retargets;
        let (first, done, time) = (*planned.get_or_insert(c.time_to_go), c.done, c.time);
        if done {
            assert_eq!(retargets, 0, "re-targeted although the pass was observed");
            assert!((time - first).abs() <= 0.1 + 1e-9, "done at {time} s, planned {first} s");
            return;
        }
        host.follow_observed(0.1, 100, |_, _| {}).expect("observation");
    }
    panic!("not done after 20 s");
}

/// Two waypoints on objects, for the between-cycle check: `goal`, then `last`.
const TWO_TARGETS: &str = r#"
robot bot = point(3) home (0, 0, 0)
object goal shape sphere(0.02) at (0.6, 0, 0)
object last shape sphere(0.02) at (0.6, 0.6, 0)
skeleton {
  phase reach {
    waypoint pos(bot.body) == pos(goal)
  }
  phase onward {
    waypoint pos(bot.body) == pos(last)
  }
}
"#;

/// One waypoint on the object `goal`.
const ONE_TARGET: &str = r#"
robot bot = point(3) home (0, 0, 0)
object goal shape sphere(0.02) at (0.6, 0, 0)
skeleton {
  phase reach {
    waypoint pos(bot.body) == pos(goal)
  }
}
"#;

/// Runs `text` (whose first object is `goal`) at 0.1 s cycles with a 1 ms plant, moving `goal`
/// by `jump` [m] along −y at the first plant step at or after `move_at` [s] (`None`: as soon
/// as the controller reports it met on an observed state, which needs `observe`). Returns when
/// it moved, the first cycle after it and the controller.
fn goal_moved_away(text: &str, jump: f64, observe: bool, move_at: Option<f64>) -> (f64, Command, PerfectTracking) {
    let program = compile_text("goal.seq", text);
    let settings = Settings { passage_samples: 0, ..Settings::default() };
    let mut host = PerfectTracking::new(&program, settings).expect("controller");
    let mut moved = None;
    while host.time < 10.0 {
        let cmd = host.cycle().expect("cycle").clone();
        if let Some(at) = moved {
            return (at, cmd, host);
        }
        for _ in 0..100 {
            host.follow(0.001, 1, |_, _, _| {});
            let (q, qdot, objects) = (host.q.clone(), host.qdot.clone(), host.objects.clone());
            let obs = Observation { time: host.time, q: &q, qdot: &qdot, objects: &objects };
            let met = observe && host.controller_mut().observe(&obs).expect("observation");
            if moved.is_none() && move_at.map_or(met, |at| host.time >= at - 1e-9) {
                host.objects[0].as_mut().expect("seen").translation[1] -= jump;
                moved = Some(host.time);
            }
        }
    }
    panic!("the goal was never moved");
}

#[test]
fn a_waypoint_met_between_cycles_progresses_though_it_moves_away_before_the_next() {
    // The host observes every 1 ms; the moment the controller reports the goal met, the goal
    // jumps 10 cm away. The next cycle sees the robot 10 cm from it, yet progresses: the
    // waypoint was met on a measured state (the authors' hunting loop checks every 1 ms).
    let (at, cmd, _) = goal_moved_away(TWO_TARGETS, 0.1, true, None);
    assert_eq!((cmd.progressed, cmd.retargets, cmd.phase), (1, 0, 1), "at {at} s: {cmd:?}");
    assert!(at > 0.5 && at < cmd.time, "moved at {at} s, cycle at {} s", cmd.time);
    // The same jump at the same time, with the controller seeing the cycles only: it is not
    // reached then.
    let (again, cmd, _) = goal_moved_away(TWO_TARGETS, 0.1, false, Some(at));
    assert!((again - at).abs() < 1e-9);
    assert_eq!((cmd.progressed, cmd.phase), (0, 0), "progressed without the observation: {cmd:?}");
}

/// Follows the command for `steps` plant steps of 1 ms, observing each; returns whether the
/// plan went stale on one of them.
fn observe_steps(host: &mut PerfectTracking, steps: usize) -> bool {
    let mut stale = false;
    for _ in 0..steps {
        host.follow(0.001, 1, |_, _, _| {});
        let (q, qdot, objects) = (host.q.clone(), host.qdot.clone(), host.objects.clone());
        let obs = Observation { time: host.time, q: &q, qdot: &qdot, objects: &objects };
        host.controller_mut().observe(&obs).expect("observation");
        stale |= host.controller().plan_stale();
    }
    stale
}

/// Moves `object` of the host's world by `dy` [m] along y.
fn shift_y(host: &mut PerfectTracking, object: usize, dy: f64) {
    host.objects[object].as_mut().expect("seen").translation[1] += dy;
}

#[test]
fn a_target_that_jumps_between_cycles_makes_the_plan_stale_and_an_early_cycle_turns_to_it() {
    let program = compile_text("goal.seq", TWO_TARGETS);
    // Two hosts at 0.1 s cycles observing every 1 ms step: one cycles at once when the plan
    // is stale, the other waits for its next tick. Before the jump: sensing noise well within
    // θ̂ (2 cm), and a jump of the next phase's waypoint, leave the plan as it is.
    let start = || {
        let mut host = PerfectTracking::new(&program, Settings::default()).expect("controller");
        for _ in 0..5 {
            host.cycle().expect("cycle");
            assert!(!observe_steps(&mut host, 100), "nothing moved");
        }
        host.cycle().expect("cycle");
        assert!(!observe_steps(&mut host, 40), "nothing moved");
        shift_y(&mut host, 0, 0.001);
        shift_y(&mut host, 1, 0.1);
        assert!(!observe_steps(&mut host, 5), "1 mm of noise or a later waypoint made the plan stale");
        host
    };
    let (mut early, mut late) = (start(), start());
    // The current waypoint jumps 10 cm: stale at once, in both.
    shift_y(&mut early, 0, -0.1);
    shift_y(&mut late, 0, -0.1);
    assert!(observe_steps(&mut early, 1) && observe_steps(&mut late, 1));
    // The early cycle re-plans towards the goal where it is now, and is not stale after it.
    let cmd = early.cycle().expect("cycle").clone();
    assert!((cmd.waypoints[1] - (-0.099)).abs() < 0.005, "first waypoint {:?}", &cmd.waypoints[..3]);
    assert!(!early.controller().plan_stale(), "a cycle resets it");
    // Against the goal where the early cycle saw it: 1 mm more is noise again.
    shift_y(&mut early, 0, 0.001);
    assert!(!observe_steps(&mut early, 5), "stale again after 1 mm");
    // By the other host's next tick (at 0.6 s), the early one has turned towards the goal
    // (10 cm along −y); the other has gone on towards where it was.
    let remaining = ((0.6 - late.time) / 0.001).round() as usize;
    observe_steps(&mut early, remaining - 5);
    observe_steps(&mut late, remaining);
    assert!((early.time - late.time).abs() < 1e-9, "{} against {}", early.time, late.time);
    assert!(early.qdot[1] < late.qdot[1] - 0.01, "ẏ {} (early) against {} (late)", early.qdot[1], late.qdot[1]);
}

#[test]
fn observations_between_cycles_keep_to_time_order() {
    let mut sim = Sim::new(compile("examples/reach.seq"), 0.03);
    sim.step();
    let (q, qdot, objects) = (sim.q.clone(), sim.qdot.clone(), sim.objects.clone());
    let at = |time| Observation { time, q: &q, qdot: &qdot, objects: &objects };
    let t = sim.time;
    assert!(sim.controller_mut().observe(&at(t + 0.01)).is_ok());
    let snapshot = format!("{:?}", sim.controller());
    // An observation in between may not be older than the latest one, nor than the cycle.
    let back = sim.controller_mut().observe(&at(t + 0.005));
    assert!(matches!(back, Err(CycleError::TimeWentBackwards { last, .. }) if last == t + 0.01), "{back:?}");
    let cycle = sim.controller().command().time;
    let back = sim.controller_mut().observe(&at(cycle - 0.001));
    assert!(matches!(back, Err(CycleError::TimeWentBackwards { last, .. }) if last == cycle), "{back:?}");
    assert_eq!(format!("{:?}", sim.controller()), snapshot, "a rejected observation changed the controller");
    assert!(sim.controller_mut().observe(&at(t + 0.01)).is_ok() && sim.controller_mut().cycle(&at(t + 0.02)).is_ok());
    // After a cycle, only that cycle's time counts.
    assert!(sim.controller_mut().observe(&at(t + 0.02)).is_ok());
    assert!(matches!(sim.controller_mut().observe(&at(t + 0.015)), Err(CycleError::TimeWentBackwards { .. })));
}

#[test]
fn a_final_waypoint_met_between_cycles_is_done_and_held_like_one_met_at_a_cycle() {
    // Met on an observed step, then moved 3 cm (beyond θ̂ = 2 cm, within θ̄ = 5 cm): the next
    // cycle is done; the done task re-opens only once it has been off for `reopen_after`.
    let (at, cmd, mut host) = goal_moved_away(ONE_TARGET, 0.03, true, None);
    assert!(cmd.done && cmd.progressed == 1, "moved at {at} s: {cmd:?}");
    let obs_q = (host.q.clone(), host.qdot.clone(), host.objects.clone());
    let obs = Observation { time: host.time, q: &obs_q.0, qdot: &obs_q.1, objects: &obs_q.2 };
    assert!(!host.controller_mut().observe(&obs).expect("observation"), "nothing to check once done");
    // Moved 10 cm, beyond θ̄: the task is done in that cycle and re-opened at once (the
    // progress and its events are reported, the final phase is current again).
    let (at, cmd, _) = goal_moved_away(ONE_TARGET, 0.1, true, None);
    assert!(!cmd.done && cmd.progressed == 1 && cmd.phase == 0, "moved at {at} s: {cmd:?}");
}

#[test]
fn a_host_defined_event_reaches_the_host_typed() {
    // `beep` is declared by the program; the controller emits it typed, by its declared name,
    // when the phase's waypoint is reached, and the built-in kinds stay distinct.
    let mut sim = Sim::new(compile("tests/diagnostics/host-event.seq"), 0.03);
    let cmds = sim.run(20.0);
    assert!(cmds.last().is_some_and(|c| c.done), "not done");
    let kinds: Vec<EventKind> = cmds
        .iter()
        .flat_map(|c| c.events.iter().map(|e| e.get(&sim.program).expect("an event of the program").kind.clone()))
        .collect();
    assert_eq!(kinds, [EventKind::Host { name: "beep".into() }]);
}

#[test]
fn a_phase_timed_on_the_duration_cap_is_reported() {
    // 3 m at α = 1 from rest wants τ* = (36 α d²)^¼ ≈ 4.2 s; a 2 s cap is binding and said so.
    let capped = "options { tau_max = 2 }\nrobot bot = point(1) home (0)\nobject goal shape sphere(0.02) at (3, 0, 0)\nskeleton {\n  phase reach {\n    waypoint pos(bot.body).x == pos(goal).x\n  }\n}\n";
    let mut sim = Sim::new(compile_text("capped.seq", capped), 0.03);
    let first = sim.step();
    assert!((first.durations[0] - 2.0).abs() < 1e-6, "τ = {:?}", first.durations);
    assert!(
        first.warnings.iter().any(|w| matches!(w, Warning::DurationCapped { phase: 0, tau_max } if *tau_max == 2.0)),
        "{:?}",
        first.warnings
    );
    // With the default cap the same phase gets its optimum, unreported.
    let free = capped.replace("options { tau_max = 2 }\n", "");
    let mut sim = Sim::new(compile_text("free.seq", &free), 0.03);
    let first = sim.step();
    let optimum = (36.0f64 * 9.0).powf(0.25);
    assert!((first.durations[0] - optimum).abs() < 1e-3, "τ = {:?}, τ* = {optimum}", first.durations);
    assert!(!first.warnings.iter().any(|w| matches!(w, Warning::DurationCapped { .. })));
}

#[test]
fn a_budget_too_small_for_one_iteration_warns_but_does_not_stall() {
    // 1 µs holds no Newton iteration: each sub-problem runs one per cycle anyway and says the
    // budget is too small, and the task still completes (it used to plan nothing, forever).
    let settings = Settings { cycle_budget: Some(std::time::Duration::from_micros(1)), ..Settings::default() };
    let mut sim = Sim::with_settings(compile("examples/reach.seq"), 0.03, settings);
    let cmds = sim.run(30.0);
    assert!(cmds.last().is_some_and(|c| c.done), "not done after {} s", sim.time);
    assert!(cmds.iter().any(|c| c.warnings.iter().any(|w| matches!(w, Warning::BudgetTooSmall { .. }))));
}

#[test]
fn a_warm_short_path_solve_takes_its_few_steps_and_goes_on_while_infeasible() {
    use secmpc::runtime::nlp::Status;
    let settings = Settings { short_path_warm_iterations: 1, ..Settings::default() };
    let tol = settings.feasibility_tol;
    let mut sim = Sim::with_settings(compile("examples/obstacle.seq"), 0.03, settings);
    // Whether the next short-path solve is warm: the last one, in this phase, left a feasible
    // path, converged or cut short at its step.
    let continues = |c: &Command| {
        c.stats
            .short_path
            .is_some_and(|s| matches!(s.status, Status::Converged | Status::MaxIterations) && s.max_violation <= tol)
    };
    let warm_after = |c: &Command, next: &Command| c.phase == next.phase && continues(c);
    let mut previous = sim.step();
    let mut warm = 0;
    while warm < 20 {
        let c = sim.step();
        let stats = c.stats.short_path.expect("a short-path solve");
        if warm_after(&previous, &c) {
            assert!(stats.iterations <= 1, "a warm solve took {} steps", stats.iterations);
            warm += 1;
        }
        previous = c;
        assert!(sim.time < 3.0, "{warm} warm solves by {} s", sim.time);
    }
    // The ball appears 13–25 cm ahead of the hand, on its way (it needs 3 cm of clearance):
    // where the one step from the shifted path leaves the clearance violated, the solve goes
    // on — a warm solve is never left infeasible after its one step.
    let ball = sim.object("ball");
    let (mut went_on_to_feasible, mut after_cut) = (0, 0);
    for cm in 13..=25 {
        sim.pose(ball).translation = [0.0, 0.0, -1.0];
        let mut c = sim.step();
        loop {
            let next = sim.step();
            let warm = warm_after(&c, &next);
            c = next;
            if warm {
                break;
            }
            assert!(sim.time < 30.0, "no warm solve by {} s", sim.time);
        }
        let hand = frame_position(&sim.program, &sim.q.clone(), "panda.hand");
        let before = sim.q.clone();
        let c = sim.step();
        let along = frame_position(&sim.program, &sim.q.clone(), "panda.hand")
            - frame_position(&sim.program, &before, "panda.hand");
        let at = hand + along.normalize() * (0.01 * f64::from(cm));
        sim.pose(ball).translation = [at.x, at.y, at.z];
        let warm = continues(&c);
        let placed = sim.step();
        let stats = placed.stats.short_path.expect("a short-path solve");
        if warm && placed.phase == c.phase {
            assert!(
                stats.iterations > 1 || stats.max_violation <= tol,
                "{cm} cm: left infeasible after one step: {stats:?}"
            );
            went_on_to_feasible += usize::from(stats.iterations > 1 && stats.max_violation <= tol);
        }
        // A solve left feasible but short of convergence is carried on warm by the next: one
        // that stops at its one step again shows it (a full solve would go on to 30).
        if stats.status == Status::MaxIterations && continues(&placed) {
            let next = sim.step();
            let s = next.stats.short_path.expect("a short-path solve");
            after_cut +=
                usize::from(next.phase == placed.phase && s.status == Status::MaxIterations && s.iterations == 1);
        }
    }
    assert!(went_on_to_feasible > 0, "no placement made a warm solve go on");
    assert!(after_cut > 0, "no solve cut short and feasible was carried on warm");
    sim.pose(ball).translation = [0.0, 0.0, -1.0];
    assert!(sim.run(40.0).last().is_some_and(|c| c.done));
}
