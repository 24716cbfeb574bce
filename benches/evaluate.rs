//! Evaluation speed: forward kinematics with Jacobians, and every constraint of a program.
//!
//! `cargo bench --bench evaluate`

use secmpc::runtime::eval::{Evaluator, Kind, State, initial_dofs};
use secmpc::runtime::kin::{FrameTable, Kinematics};
use secmpc::runtime::program::{Pose, Program};

fn main() {
    divan::main();
}

fn program(path: &str) -> Program {
    match secmpc::compile_file(path) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    }
}

/// All frames of the 7-joint Panda (14 frames) with position and angular Jacobians.
/// The target is at most 1 µs.
#[divan::bench]
fn panda_forward_kinematics(bencher: divan::Bencher) {
    let p = program("examples/reach.seq");
    let kin = Kinematics::new(&p);
    let mut table = FrameTable::new(p.scene.frames.len(), p.joints.len());
    let q: Vec<f64> = p.joints.iter().map(|j| j.home + 0.1).collect();
    bencher.bench_local(|| kin.update_robot(divan::black_box(&q), &mut table));
}

/// Every waypoint and running constraint of every phase of push.seq with its Jacobian
/// (objects in each phase's modes). The target is at most 10 µs.
#[divan::bench(args = ["examples/push.seq", "examples/pick_place.seq"])]
fn all_constraints(bencher: divan::Bencher, file: &str) {
    let p = program(file);
    let mut ev = Evaluator::new(&p).expect("evaluator");
    let objects: Vec<Pose> = p.objects.iter().map(|o| o.initial_pose).collect();
    let dofs = initial_dofs(&p, &objects).expect("dofs");
    let q: Vec<f64> = p.joints.iter().map(|j| j.home).collect();
    let phases = p.phases.len();
    bencher.bench_local(|| {
        let mut sum = 0.0;
        for k in 0..phases {
            let state = State { q: &q, qdot: &[], dofs: &dofs, objects: &objects };
            ev.set_state(&state, Some(k)).expect("state");
            for kind in [Kind::Waypoint, Kind::Running] {
                for i in 0..ev.count(k, kind) {
                    if let Some((v, _)) = ev.constraint(k, kind, i) {
                        sum += v[0];
                    }
                }
            }
        }
        sum
    });
}
