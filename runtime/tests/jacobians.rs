//! Every feature-graph operation's Jacobian against central finite differences.
//!
//! Each operation is evaluated at 1000 seeded random points. Its inputs are DOFs (a scalar, a
//! vec2, two vec3 and a pose, whose rotation part is a rotation vector), so the Jacobian is
//! with respect to those 12 coordinates. Vector outputs are differenced directly; rotation
//! outputs through the world-frame rotation difference `log(R(x+h) R(x−h)ᵀ) / 2h`.
//! Step h = 1e-6; tolerance |J − J_fd| ≤ 1e-5 · max(1, |J|) per entry.

use nalgebra::{Matrix3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc_runtime::distance::Shapes;
use secmpc_runtime::feature::{EvalContext, Tape};
use secmpc_runtime::geom::{exp_so3, log_so3};
use secmpc_runtime::kin::{FrameTable, Kinematics, Scope};
use secmpc_runtime::program::*;

const POINTS: usize = 1000;
const H: f64 = 1e-6;
const TOL: f64 = 1e-5;

fn loc() -> SourceLoc {
    SourceLoc { file: "test".into(), line: 1, column: 1 }
}

fn dof(name: &str, kind: DofKind) -> Dof {
    let n = kind.dim();
    Dof {
        name: name.into(),
        kind,
        lower: vec![f64::NEG_INFINITY; n],
        upper: vec![f64::INFINITY; n],
        init: None,
        at: loc(),
    }
}

/// A program with no robot and the test DOFs: s (scalar), w (vec2), a, b (vec3), p (pose).
fn dof_program() -> Program {
    Program {
        format_version: FORMAT_VERSION,
        source: SourceInfo { root: "test".into(), hash: String::new() },
        scene: Scene {
            frames: vec![Frame {
                name: "world".into(),
                parent: None,
                origin: Pose::IDENTITY,
                joint: None,
                object: None,
                shapes: vec![],
            }],
        },
        robots: vec![],
        joints: vec![],
        mimics: vec![],
        dofs: vec![
            dof("s", DofKind::Scalar),
            dof("w", DofKind::Vec2),
            dof("a", DofKind::Vec3),
            dof("b", DofKind::Vec3),
            dof("p", DofKind::Pose),
        ],
        objects: vec![],
        phases: vec![],
        repeat_from: None,
        options: Options::default(),
        scenarios: vec![],
    }
}

const OFFSETS: [usize; 5] = [0, 1, 3, 6, 9];
const N: usize = 15;

/// Graph leaves: s, w, a, b, p, rot(p), and a second rotation R2 = rot(p) * rot(p)ᵀ-free
/// combination built from `a` (exp map is not an op, so use rot(p) composed with itself).
fn leaves() -> Vec<Node> {
    vec![
        Node { op: Op::Dof { dof: 0 }, args: vec![] }, // 0 s
        Node { op: Op::Dof { dof: 1 }, args: vec![] }, // 1 w
        Node { op: Op::Dof { dof: 2 }, args: vec![] }, // 2 a
        Node { op: Op::Dof { dof: 3 }, args: vec![] }, // 3 b
        Node { op: Op::Dof { dof: 4 }, args: vec![] }, // 4 p (pose)
        Node { op: Op::PoseRot, args: vec![4] },       // 5 R
        Node { op: Op::RotCompose, args: vec![5, 5] }, // 6 R²
        Node { op: Op::Cos, args: vec![0] },           // 7 cos s (keeps s away from 0 as a divisor below)
        Node { op: Op::Concat, args: vec![7, 0] },     // 8 (cos s, s)
    ]
}

fn eval(tape: &Tape, program: &Program, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let kin = Kinematics::new(program);
    let shapes = Shapes::new(program);
    let mut table = FrameTable::new(1, N);
    kin.update_robot(&[], &mut table);
    let cols: Vec<Option<usize>> = OFFSETS.iter().map(|&o| Some(o)).collect();
    let ctx = EvalContext {
        kin: &kin,
        frames: &table,
        dofs: x,
        dof_offsets: &OFFSETS,
        dof_columns: &cols,
        qdot: &[],
        qdot_column: None,
        shapes: &shapes,
    };
    let mut w = tape.work(N, 0);
    tape.eval(&ctx, &mut w);
    (tape.value(&w).to_vec(), tape.jacobian(&w).to_vec())
}

/// The finite-difference Jacobian of an output of type `ty`, one column per coordinate.
fn fd_column(tape: &Tape, program: &Program, x: &[f64], i: usize, ty: ValueType) -> Vec<f64> {
    let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
    xp[i] += H;
    xm[i] -= H;
    let (vp, vm) = (eval(tape, program, &xp).0, eval(tape, program, &xm).0);
    let rot_fd = |p: &[f64], m: &[f64]| {
        let (rp, rm) = (Matrix3::from_column_slice(p), Matrix3::from_column_slice(m));
        log_so3(&(rp * rm.transpose())) / (2.0 * H)
    };
    match ty {
        ValueType::Vec(_) => vp.iter().zip(&vm).map(|(a, b)| (a - b) / (2.0 * H)).collect(),
        ValueType::Rot => rot_fd(&vp, &vm).as_slice().to_vec(),
        ValueType::Pose => {
            let mut c: Vec<f64> = (0..3).map(|k| (vp[k] - vm[k]) / (2.0 * H)).collect();
            c.extend_from_slice(rot_fd(&vp[3..], &vm[3..]).as_slice());
            c
        }
    }
}

fn random_point(rng: &mut StdRng) -> Vec<f64> {
    let mut x: Vec<f64> = (0..N).map(|_| rng.random_range(-1.5..1.5)).collect();
    // Keep the rotation vector well inside |φ| < π, where the parametrisation is smooth.
    let phi = Vector3::new(x[12], x[13], x[14]);
    if phi.norm() > 2.5 {
        let s = 2.5 / phi.norm();
        for k in 12..15 {
            x[k] *= s;
        }
    }
    // A scalar used as a divisor or under a root stays away from zero.
    if x[0].abs() < 0.2 {
        x[0] += 0.4;
    }
    x
}

fn check_op(name: &str, op: Op, args: Vec<usize>, points: usize) {
    let program = dof_program();
    let mut nodes = leaves();
    nodes.push(Node { op, args });
    let graph = FeatureGraph { output: nodes.len() - 1, nodes };
    let types = graph.node_types(&program.dofs);
    let ty = types[graph.output];
    let tape = Tape::new(&graph, &program.dofs, &Scope::all(&program)).expect("tape");
    let rows = ty.tangent();
    let mut rng = StdRng::seed_from_u64(name.bytes().map(u64::from).sum());
    let mut worst = 0.0f64;
    for _ in 0..points {
        let x = random_point(&mut rng);
        let (_, jac) = eval(&tape, &program, &x);
        for i in 0..N {
            let fd = fd_column(&tape, &program, &x, i, ty);
            for r in 0..rows {
                let (j, f) = (jac[r * N + i], fd[r]);
                let err = (j - f).abs() / j.abs().max(1.0);
                worst = worst.max(err);
                assert!(err <= TOL, "{name}: row {r} column {i}: analytic {j}, finite difference {f}, at {x:?}");
            }
        }
    }
    assert!(worst.is_finite());
}

macro_rules! op_tests {
    ($($test:ident: $op:expr, [$($a:expr),*];)*) => {$(
        #[test]
        fn $test() {
            check_op(stringify!($test), $op, vec![$($a),*], POINTS);
        }
    )*};
}

op_tests! {
    add: Op::Add, [2, 3];
    sub: Op::Sub, [2, 3];
    neg: Op::Neg, [2];
    scale: Op::Scale, [0, 2];
    div: Op::Div, [2, 0];
    dot: Op::Dot, [2, 3];
    cross: Op::Cross, [2, 3];
    cross2: Op::Cross2, [1, 8];
    norm: Op::Norm, [2];
    normalize: Op::Normalize, [3];
    component: Op::Component { index: 2 }, [3];
    concat: Op::Concat, [1, 0];
    sin: Op::Sin, [0];
    cos: Op::Cos, [0];
    sqrt: Op::Sqrt, [7];
    rot_apply: Op::RotApply, [5, 2];
    rot_transpose: Op::RotTranspose, [5];
    rot_compose: Op::RotCompose, [5, 6];
    axis: Op::Axis { index: 1 }, [5];
    pose_make: Op::PoseMake, [2, 6];
    pose_pos: Op::PosePos, [4];
    pose_rot: Op::PoseRot, [4];
    pose_compose: Op::PoseCompose, [4, 4];
    pose_inverse: Op::PoseInverse, [4];
    pose_apply: Op::PoseApply, [4, 3];
    rot_diff: Op::RotDiff, [5, 6];
    pose_diff: Op::PoseDiff, [4, 4];
    dof_pose: Op::Dof { dof: 4 }, [];
}

#[test]
fn sqrt_of_cos_stays_positive_where_tested() {
    // `sqrt` is tested on cos(s) + 1 > 0 only if cos(s) > 0; make sure the samples are valid.
    let mut rng = StdRng::seed_from_u64(1);
    let mut positive = 0;
    for _ in 0..1000 {
        if random_point(&mut rng)[0].cos() > 0.01 {
            positive += 1;
        }
    }
    assert!(positive > 900, "{positive}");
}

#[test]
fn exp_so3_is_consistent_with_the_pose_dof() {
    let v = Vector3::new(0.3, -0.2, 0.9);
    assert!((log_so3(&exp_so3(&v)) - v).norm() < 1e-12);
}
