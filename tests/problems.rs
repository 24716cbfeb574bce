//! The assembled sub-problems' Jacobians against central finite differences, for every
//! window of every example: this covers the local-to-global column maps, the mode placements
//! (attached, sliding, released), the ties, and the short path's velocity chain rule.
//! Step 1e-6; tolerance 1e-4 · max(1, |J|) per entry (distances are only C¹ at edges).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc::runtime::nlp::{Problem, Solver};
use secmpc::runtime::problems::short_path::{ShortPathInputs, ShortPathProblem};
use secmpc::runtime::problems::waypoints::{WaypointProblem, WaypointWeights};
use secmpc::runtime::program::{Pose, Program};
use secmpc::runtime::sequence::Sequence;

fn check_jacobian<P: Problem>(p: &mut P, x: &[f64], what: &str) {
    let dims = p.dims();
    let structure = p.jacobian_structure();
    // The varying entries from `eval`, then the constant ones.
    let varying = structure.len() - p.constant_jacobian().len();
    let (mut f, mut j) = (vec![0.0; dims.rows()], vec![0.0; structure.len()]);
    j[varying..].copy_from_slice(p.constant_jacobian());
    p.eval(x, &mut f, &mut j[..varying]).unwrap_or_else(|e| panic!("{what}: {e}"));
    let mut dense = vec![0.0; dims.rows() * dims.vars];
    for (k, &(r, c)) in structure.iter().enumerate() {
        dense[r * dims.vars + c] = j[k];
    }
    let h = 1e-6;
    let (mut fp, mut fm, mut jj) = (vec![0.0; dims.rows()], vec![0.0; dims.rows()], vec![0.0; varying]);
    for c in 0..dims.vars {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[c] += h;
        xm[c] -= h;
        p.eval(&xp, &mut fp, &mut jj).expect("eval");
        p.eval(&xm, &mut fm, &mut jj).expect("eval");
        for r in 0..dims.rows() {
            let fd = (fp[r] - fm[r]) / (2.0 * h);
            let a = dense[r * dims.vars + c];
            assert!(
                (a - fd).abs() <= 1e-4 * a.abs().max(1.0),
                "{what}: row {r} column {c}: analytic {a}, finite difference {fd}"
            );
        }
    }
}

fn examples() -> Vec<Program> {
    ["examples/reach.seq", "examples/push.seq", "examples/pick_place.seq", "examples/gates.seq", "examples/point2d.seq"]
        .iter()
        .map(|p| secmpc::compile_file(p).unwrap_or_else(|e| panic!("{e}")))
        .collect()
}

#[test]
fn waypoint_problem_jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(11);
    for program in examples() {
        let seq = Sequence::new(&program);
        let objects: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
        let home: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        for t in 0..seq.templates() {
            let mut p = WaypointProblem::new(
                &program,
                &seq,
                seq.template_start(t),
                WaypointWeights { motion: 1.0, home: 0.01, slide: 0.01 },
            )
            .expect("problem");
            p.set_inputs(&home, &home, &objects);
            for _ in 0..5 {
                let mut x = vec![0.0; p.var_ids().len()];
                p.init_mode_vars(&mut x);
                for (k, v) in x.iter_mut().enumerate() {
                    *v += if k < p.dofs_offset() {
                        home[k % home.len()] + rng.random_range(-0.3..0.3)
                    } else {
                        rng.random_range(-0.05..0.05)
                    };
                }
                check_jacobian(&mut p, &x, &format!("{} template {t}", program.source.root));
            }
        }
    }
}

/// Values and varying Jacobian entries of one evaluation of `p` at `x`.
fn evaluation<P: Problem>(p: &mut P, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let varying = p.jacobian_structure().len() - p.constant_jacobian().len();
    let (mut f, mut j) = (vec![0.0; p.dims().rows()], vec![0.0; varying]);
    p.eval(x, &mut f, &mut j).expect("eval");
    (f, j)
}

/// A waypoint problem evaluated again at the point of its last evaluation, after inputs that
/// change only the start configuration (its linear rows), replays the nonlinear rows of the
/// last evaluation; after moved objects or a moved measured robot (attachments in progress)
/// it computes them again, on the robot poses it already has. Either way its numbers are
/// those of a problem built afresh with the same inputs, bit for bit, also after a
/// values-only evaluation elsewhere and one with Jacobians there.
#[test]
fn a_waypoint_evaluation_is_replayed_only_for_the_same_point_and_inputs() {
    let mut rng = StdRng::seed_from_u64(12);
    let weights = WaypointWeights { motion: 1.0, home: 0.01, slide: 0.01 };
    for program in examples() {
        let seq = Sequence::new(&program);
        let objects: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
        let moved: Vec<Pose> = objects
            .iter()
            .map(|o| {
                let mut o = *o;
                o.translation[0] += 0.02;
                o
            })
            .collect();
        let home: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        let near: Vec<f64> = home.iter().map(|q| q + 0.1).collect();
        for t in 0..seq.templates() {
            let build = || WaypointProblem::new(&program, &seq, seq.template_start(t), weights).expect("problem");
            let mut p = build();
            p.set_inputs(&home, &home, &objects);
            let mut x = vec![0.0; p.var_ids().len()];
            p.init_mode_vars(&mut x);
            for (k, v) in x.iter_mut().enumerate() {
                *v += if k < p.dofs_offset() { home[k % home.len()] + rng.random_range(-0.3..0.3) } else { 0.0 };
            }
            let what = format!("{} template {t}", program.source.root);
            let fresh = |q_start: &[f64], q_measured: &[f64], objects: &[Pose], at: &[f64]| {
                let mut p = build();
                p.set_inputs(q_start, q_measured, objects);
                evaluation(&mut p, at)
            };
            evaluation(&mut p, &x);
            for (q_start, q_measured, objects) in
                [(&near, &home, &objects), (&home, &near, &objects), (&near, &near, &moved), (&home, &home, &objects)]
            {
                p.set_inputs(q_start, q_measured, objects);
                let mut elsewhere = x.clone();
                elsewhere[0] += 0.2;
                let (mut f, mut j) = (vec![0.0; p.dims().rows()], vec![0.0; p.jacobian_structure().len()]);
                p.eval_values(&elsewhere, &mut f, &mut j).expect("eval");
                // After poses only, the Jacobians there are computed.
                let there = evaluation(&mut p, &elsewhere);
                assert!(there == fresh(q_start, q_measured, objects, &elsewhere), "{what}: an evaluation differs");
                let again = evaluation(&mut p, &x);
                assert!(again == fresh(q_start, q_measured, objects, &x), "{what}: a replayed evaluation differs");
            }
        }
    }
}

#[test]
fn short_path_jacobians_match_finite_differences() {
    let mut rng = StdRng::seed_from_u64(12);
    for program in examples() {
        let seq = Sequence::new(&program);
        let objects: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
        let home: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        let dofs = secmpc::runtime::eval::initial_dofs(&program, &objects).expect("dofs");
        for t in 0..seq.templates() {
            let mut p = ShortPathProblem::new(&program, &seq, seq.template_start(t), 0.5).expect("problem");
            let n = home.len();
            let steps = p.steps();
            let reference: Vec<f64> = (0..steps * n).map(|i| home[i % n] + 0.01 * i as f64 / n as f64).collect();
            let active: Vec<Option<usize>> = (0..steps).map(|s| Some(s * 3 / steps)).collect();
            let v0 = vec![0.1; n];
            p.set_inputs(&ShortPathInputs {
                q0: &home,
                v0: &v0,
                a0: &v0,
                reference: &reference,
                dofs: &dofs,
                q_measured: &home,
                objects: &objects,
                active_phase: &active,
            });
            for _ in 0..3 {
                let x: Vec<f64> = (0..steps * n).map(|i| home[i % n] + rng.random_range(-0.2..0.2)).collect();
                check_jacobian(&mut p, &x, &format!("{} short path {t}", program.source.root));
            }
        }
    }
}

/// A point robot grasps a box from 10 cm above, puts it down, grasps it again from 20 cm above
/// and puts it elsewhere: attached → released → attached → released in one waypoint problem.
const MODE_CHAIN: &str = r#"
options { lookahead = 6 }
robot bot = point(3) home (0, 0, 0.5)
object box shape box(0.1, 0.1, 0.1) at (1, 0, 0)
skeleton {
  phase pick1 { waypoint pos(bot.body) == pos(box) + (0, 0, 0.1) }
  phase place1 {
    mode box attached to bot.body
    waypoint pos(box) == (2, 0, 0)
  }
  phase away1 {
    mode box released
    waypoint pos(bot.body) == (0, 1, 0.5)
  }
  phase pick2 { waypoint pos(bot.body) == pos(box) + (0, 0, 0.2) }
  phase place2 {
    mode box attached to bot.body
    waypoint pos(box) == (3, 1, 0)
  }
  phase away2 {
    mode box released
    waypoint pos(bot.body) == pos(box) + (0, 0, 0.5)
  }
}
"#;

#[test]
fn a_mode_chain_in_one_waypoint_problem_has_the_hand_derived_solution() {
    // By hand: the first hold carries the box 10 cm below the body, so placing it at (2, 0, 0)
    // puts the body at (2, 0, 0.1); the released box rests there, so the second grasp is 20 cm
    // above (2, 0, 0); the second hold (a new relative pose, 20 cm) puts the body at
    // (3, 1, 0.2) for the place at (3, 1, 0); the box then rests at (3, 1, 0) and the last
    // waypoint is 50 cm above it.
    let program = secmpc::compile_text("chain.seq", MODE_CHAIN).unwrap_or_else(|e| panic!("{e}"));
    let seq = Sequence::new(&program);
    let weights = WaypointWeights { motion: 1.0, home: 0.01, slide: 0.01 };
    let mut p = WaypointProblem::new(&program, &seq, 0, weights).expect("problem");
    assert_eq!(p.waypoints(), 6);
    let objects: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
    let home: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
    p.set_inputs(&home, &home, &objects);
    let mut x = vec![0.0; p.var_ids().len()];
    for (k, v) in x[..p.dofs_offset()].iter_mut().enumerate() {
        *v = home[k % home.len()];
    }
    p.init_mode_vars(&mut x);
    let mut solver = Solver::new(&p, secmpc::runtime::controller::Settings::default().waypoint_nlp).expect("solver");
    let stats = solver.solve(&mut p, &mut x).expect("solve");
    assert!(stats.max_violation < 1e-6, "{stats:?}");
    let expected =
        [[1.0, 0.0, 0.1], [2.0, 0.0, 0.1], [0.0, 1.0, 0.5], [2.0, 0.0, 0.2], [3.0, 1.0, 0.2], [3.0, 1.0, 0.5]];
    for (i, e) in expected.iter().enumerate() {
        let q = &x[3 * i..3 * i + 3];
        for (a, b) in q.iter().zip(e) {
            assert!((a - b).abs() < 1e-5, "waypoint {i}: {q:?}, expected {e:?}");
        }
    }
}
