//! Forward kinematics, frame velocities and signed distances on the compiled Panda, against
//! an independent Denavit-Hartenberg implementation and central finite differences.
//!
//! Tolerances: poses 1e-12 against the DH table; Jacobians |J − J_fd| ≤ 1e-6·max(1, |J|) with
//! step 1e-6 (1e-4 for distances: near the edge of a core the distance is only C¹). A distance
//! sample where the one-sided differences disagree lies on a switch of closest features (the
//! distance is not differentiable there); such samples are skipped and counted.

use nalgebra::{Matrix3, Matrix4, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc::runtime::distance::Shapes;
use secmpc::runtime::eval::{Evaluator, Kind, State};
use secmpc::runtime::feature::{EvalContext, Tape};
use secmpc::runtime::geom::log_so3;
use secmpc::runtime::kin::{FrameTable, Kinematics, Scope};
use secmpc::runtime::program::{FeatureGraph, Op, Program};

#[path = "support/leaf.rs"]
mod leaf;

fn panda_program(extra: &str) -> Program {
    let src = format!("robot panda = urdf(\"std/robots/panda.urdf\")\n{extra}\n");
    let loader = secmpc::loader().with_file("k.seq", src.into_bytes());
    let c = secmpc::compiler::compile(std::path::Path::new("k.seq"), &loader);
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    c.program.expect("program")
}

fn frame(p: &Program, name: &str) -> usize {
    p.scene.frames.iter().position(|f| f.name == name).unwrap_or_else(|| panic!("no frame {name}"))
}

fn random_q(p: &Program, rng: &mut StdRng) -> Vec<f64> {
    p.joints.iter().map(|j| rng.random_range(j.lower..j.upper)).collect()
}

/// Craig's modified DH: T_i = Rx(α) Tx(a) Rz(θ) Tz(d), Franka's published table.
fn dh_chain(q: &[f64]) -> Vec<Matrix4<f64>> {
    let pi2 = std::f64::consts::FRAC_PI_2;
    let table = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -pi2),
        (0.0, 0.316, pi2),
        (0.0825, 0.0, pi2),
        (-0.0825, 0.384, -pi2),
        (0.0, 0.0, pi2),
        (0.088, 0.0, pi2),
    ];
    let rx = |a: f64| {
        let (s, c) = a.sin_cos();
        Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0)
    };
    let rz = |a: f64| {
        let (s, c) = a.sin_cos();
        Matrix4::new(c, -s, 0.0, 0.0, s, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    };
    let tr =
        |x: f64, y: f64, z: f64| Matrix4::new(1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0);
    let mut t = Matrix4::identity();
    let mut out = Vec::new();
    for (i, (a, d, alpha)) in table.iter().enumerate() {
        t = t * rx(*alpha) * tr(*a, 0.0, 0.0) * rz(q[i]) * tr(0.0, 0.0, *d);
        out.push(t);
    }
    let flange = t * tr(0.0, 0.0, 0.107);
    let hand = flange * rz(-std::f64::consts::FRAC_PI_4);
    let tcp = hand * tr(0.0, 0.0, 0.1034);
    out.extend([flange, hand, tcp]);
    out
}

#[test]
fn panda_forward_kinematics_matches_the_dh_table() {
    let p = panda_program("");
    let kin = Kinematics::new(&p);
    let mut table = FrameTable::new(p.scene.frames.len(), p.joints.len());
    let names = ["link1", "link2", "link3", "link4", "link5", "link6", "link7", "flange", "hand", "tcp"];
    // The zero pose, by hand: the flange is 0.088 m forward, 0.333 + 0.316 + 0.384 − 0.107 up.
    kin.update_robot(&[0.0; 7], &mut table);
    let flange = table.pos(frame(&p, "panda.flange"));
    assert!((flange - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12, "{flange}");
    let tcp = table.pos(frame(&p, "panda.tcp"));
    assert!((tcp - Vector3::new(0.088, 0.0, 0.926 - 0.1034)).norm() < 1e-12, "{tcp}");
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..1000 {
        let q = random_q(&p, &mut rng);
        kin.update_robot(&q, &mut table);
        for (name, t) in names.iter().zip(dh_chain(&q)) {
            let f = frame(&p, &format!("panda.{name}"));
            let pos = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
            let rot: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
            assert!((table.pos(f) - pos).norm() < 1e-12, "{name} position at {q:?}");
            assert!((table.rot(f) - rot).norm() < 1e-12, "{name} rotation at {q:?}");
        }
    }
}

#[test]
fn frame_jacobians_match_finite_differences() {
    let p = panda_program("frame tool on panda.hand at (0.02, -0.01, 0.3) rpy(0.3, 0.2, 0.1)");
    check_frame_jacobians(&p, 4, 1000);
}

/// Every frame's J_p and J_ω against central differences at `samples` random configurations.
fn check_frame_jacobians(p: &Program, seed: u64, samples: usize) {
    let kin = Kinematics::new(p);
    let n = p.joints.len();
    let (mut t0, mut tp, mut tm) = (
        FrameTable::new(p.scene.frames.len(), n),
        FrameTable::new(p.scene.frames.len(), n),
        FrameTable::new(p.scene.frames.len(), n),
    );
    let h = 1e-6;
    let mut rng = StdRng::seed_from_u64(seed);
    for _ in 0..samples {
        let q = random_q(p, &mut rng);
        kin.update_robot(&q, &mut t0);
        for j in 0..n {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[j] += h;
            qm[j] -= h;
            kin.update_robot(&qp, &mut tp);
            kin.update_robot(&qm, &mut tm);
            for f in 1..p.scene.frames.len() {
                let dp = (tp.pos(f) - tm.pos(f)) / (2.0 * h);
                let dw = log_so3(&(tp.rot(f) * tm.rot(f).transpose())) / (2.0 * h);
                for k in 0..3 {
                    let (jp, jw) = (t0.jac_p(f)[k * n + j], t0.jac_w(f)[k * n + j]);
                    assert!(
                        (jp - dp[k]).abs() <= 1e-6 * jp.abs().max(1.0),
                        "J_p {} q{j} row {k}: {jp} vs {}",
                        p.scene.frames[f].name,
                        dp[k]
                    );
                    assert!(
                        (jw - dw[k]).abs() <= 1e-6 * jw.abs().max(1.0),
                        "J_w {} q{j} row {k}: {jw} vs {}",
                        p.scene.frames[f].name,
                        dw[k]
                    );
                }
            }
        }
    }
}

#[test]
fn velocity_jacobians_match_finite_differences() {
    let p = panda_program("");
    check_velocity_jacobians(&p, &["panda.link4", "panda.tcp"], 5, 1000);
}

/// A frame velocity and its Jacobian in [q | q̇] against central differences.
fn check_velocity_jacobians(p: &Program, frames: &[&str], seed: u64, samples: usize) {
    let shapes = Shapes::new(p);
    let n = p.joints.len();
    let h = 1e-6;
    let mut rng = StdRng::seed_from_u64(seed);
    for &name in frames {
        let f = frame(p, name);
        for _ in 0..samples {
            let q = random_q(p, &mut rng);
            let qdot: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (v, jac) = leaf::eval_leaf(p, &shapes, Op::FrameVel { frame: f }, &q, &qdot);
            // The velocity itself is the position's directional derivative.
            let step: Vec<f64> = q.iter().zip(&qdot).map(|(a, b)| a + h * b).collect();
            let back: Vec<f64> = q.iter().zip(&qdot).map(|(a, b)| a - h * b).collect();
            let (pp, pm) = (
                leaf::eval_leaf(p, &shapes, Op::FramePos { frame: f }, &step, &qdot).0,
                leaf::eval_leaf(p, &shapes, Op::FramePos { frame: f }, &back, &qdot).0,
            );
            for k in 0..3 {
                let fd = (pp[k] - pm[k]) / (2.0 * h);
                assert!((v[k] - fd).abs() < 1e-6 * v[k].abs().max(1.0), "{name}: v {} vs {fd}", v[k]);
            }
            for c in 0..2 * n {
                let (mut qp, mut qm, mut dp, mut dm) = (q.clone(), q.clone(), qdot.clone(), qdot.clone());
                if c < n {
                    qp[c] += h;
                    qm[c] -= h;
                } else {
                    dp[c - n] += h;
                    dm[c - n] -= h;
                }
                let (vp, vm) = (
                    leaf::eval_leaf(p, &shapes, Op::FrameVel { frame: f }, &qp, &dp).0,
                    leaf::eval_leaf(p, &shapes, Op::FrameVel { frame: f }, &qm, &dm).0,
                );
                for k in 0..3 {
                    let (j, fd) = (jac[k * 2 * n + c], (vp[k] - vm[k]) / (2.0 * h));
                    assert!((j - fd).abs() <= 1e-6 * j.abs().max(1.0), "{name} dv/dx{c} row {k}: {j} vs {fd}");
                }
            }
        }
    }
}

#[test]
fn distance_jacobians_match_finite_differences() {
    let shapes = [
        "sphere(0.04)",
        "capsule(radius: 0.03, length: 0.12)",
        "box(0.08, 0.05, 0.1)",
        "cylinder(radius: 0.04, length: 0.1)",
    ];
    let pairs = [(0, 2), (1, 1), (2, 2), (3, 0), (1, 2), (2, 3)];
    let h = 1e-6;
    let mut rng = StdRng::seed_from_u64(6);
    let (mut total, mut skipped, mut penetrating) = (0, 0, 0);
    for (a, b) in pairs {
        let extra = format!(
            "frame tool on panda.hand at (0, 0, 0.12) rpy(0.4, 0.2, 0) shape {}\nobject obst shape {} at (0.45, 0.05, 0.45) rpy(0.3, -0.2, 0.5)",
            shapes[a], shapes[b]
        );
        let p = panda_program(&extra);
        let geometry = Shapes::new(&p);
        let (tool, obst) = (frame(&p, "tool"), frame(&p, "obst"));
        let n = p.joints.len();
        let op = Op::Distance { a: tool, b: obst };
        let tol = 1e-4;
        let mut done = 0;
        while done < 1000 {
            // Configurations around one that brings the tool near the obstacle.
            let base = [0.0, 0.2, 0.0, -1.9, 0.0, 2.0, 0.785];
            let q: Vec<f64> = base.iter().map(|v| v + rng.random_range(-0.5..0.5)).collect();
            let (d, jac) = leaf::eval_leaf(&p, &geometry, op.clone(), &q, &[0.0; 7]);
            if d[0] > 0.3 {
                continue;
            }
            done += 1;
            total += 1;
            penetrating += usize::from(d[0] < 0.0);
            let mut kink = false;
            let mut bad = None;
            for c in 0..n {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[c] += h;
                qm[c] -= h;
                let (dp, dm) = (
                    leaf::eval_leaf(&p, &geometry, op.clone(), &qp, &[0.0; 7]).0[0],
                    leaf::eval_leaf(&p, &geometry, op.clone(), &qm, &[0.0; 7]).0[0],
                );
                let (fwd, bwd) = ((dp - d[0]) / h, (d[0] - dm) / h);
                if (fwd - bwd).abs() > 1e-3 {
                    kink = true;
                    break;
                }
                let fd = (dp - dm) / (2.0 * h);
                let j = jac[c];
                if (j - fd).abs() > tol * j.abs().max(1.0) {
                    bad = Some(format!("{} vs {}: q{c}: {j} vs {fd} (d = {}) at {q:?}", shapes[a], shapes[b], d[0]));
                }
            }
            if kink {
                skipped += 1;
            } else if let Some(msg) = bad {
                panic!("{msg}");
            }
        }
    }
    eprintln!("distance samples: {total}, penetrating {penetrating}, on feature switches (skipped) {skipped}");
    assert!(penetrating > 50, "penetrating samples: {penetrating} of {total}");
    assert!(skipped * 50 < total, "{skipped} of {total} samples were on feature switches");
}

/// A robot with mimic joints: `m2 = 1.5 j1 + 0.2` (revolute), `m4 = −0.7 m2 + 0.1` (a mimic of
/// a mimic, revolute, downstream of the prismatic j3 and of m2, so column j1 enters the tool's
/// chain twice), and `m5 = 0.3 j3 − 0.05` (prismatic) on a branch of its own. With
/// `mimic = false` the same tree has the mimic joints as independent joints.
fn mimic_urdf(mimic: bool) -> String {
    let tag = |driver: &str, m: f64, o: f64| {
        if mimic { format!("<mimic joint=\"{driver}\" multiplier=\"{m}\" offset=\"{o}\"/>") } else { String::new() }
    };
    let joint = |name: &str, ty: &str, parent: &str, child: &str, origin: &str, axis: &str, extra: String| {
        format!(
            "<joint name=\"{name}\" type=\"{ty}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
             <origin {origin}/><axis xyz=\"{axis}\"/><limit lower=\"-2\" upper=\"2\" velocity=\"1\"/>{extra}</joint>"
        )
    };
    let links: String =
        ["base", "l1", "l2", "l3", "l4", "l5"].iter().map(|l| format!("<link name=\"{l}\"/>")).collect();
    [
        "<robot name=\"mimics\">".to_string(),
        links,
        joint("j1", "revolute", "base", "l1", "xyz=\"0 0 0.3\" rpy=\"0.1 0 0\"", "0 0 1", String::new()),
        joint("m2", "revolute", "l1", "l2", "xyz=\"0.2 0 0.1\" rpy=\"0 0.3 0\"", "0 1 0", tag("j1", 1.5, 0.2)),
        joint("j3", "prismatic", "l2", "l3", "xyz=\"0 0.1 0.25\"", "0.6 0 0.8", String::new()),
        joint("m4", "revolute", "l3", "l4", "xyz=\"0.15 0 0\" rpy=\"0 0 0.4\"", "1 0 0", tag("m2", -0.7, 0.1)),
        joint("m5", "prismatic", "l1", "l5", "xyz=\"0 -0.1 0\"", "0 1 0", tag("j3", 0.3, -0.05)),
        "</robot>".to_string(),
    ]
    .concat()
}

fn mimic_program(mimic: bool) -> Program {
    let src = "robot r = urdf(\"m.urdf\")\nframe tool on r.l4 at (0.1, 0.05, 0.2)\n";
    let loader = secmpc::loader()
        .with_file("k.seq", src.as_bytes().to_vec())
        .with_file("m.urdf", mimic_urdf(mimic).into_bytes());
    let c = secmpc::compiler::compile(std::path::Path::new("k.seq"), &loader);
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    c.program.expect("program")
}

#[test]
fn mimic_joints_follow_their_drivers() {
    let (p, free) = (mimic_program(true), mimic_program(false));
    let names: Vec<&str> = p.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["r.j1", "r.j3"], "mimic joints are no configuration coordinates");
    assert_eq!(p.mimics.len(), 3);
    let m4 = p.mimics.iter().find(|m| m.name == "r.m4").expect("m4");
    // m4 = −0.7 (1.5 j1 + 0.2) + 0.1 = −1.05 j1 − 0.04.
    assert_eq!(p.joints[m4.driver].name, "r.j1");
    assert!((m4.multiplier + 1.05).abs() < 1e-15 && (m4.offset + 0.04).abs() < 1e-15, "{m4:?}");
    // Every mimic lies in its own limits [−2, 2] over the driver's narrowed range:
    // m2 ⇒ j1 ∈ [−1.4667, 1.2]; m4 ⇒ j1 ∈ [−1.8667, 1.9429]; m5 ⇒ j3 ∈ [−2, 2].
    assert!((p.joints[0].lower + 2.2 / 1.5).abs() < 1e-12 && (p.joints[0].upper - 1.2).abs() < 1e-12);
    assert_eq!((p.joints[1].lower, p.joints[1].upper), (-2.0, 2.0));
    // FK against the same tree with the mimic joints set by hand.
    let (kin, kin_free) = (Kinematics::new(&p), Kinematics::new(&free));
    let mut table = FrameTable::new(p.scene.frames.len(), 2);
    let mut table_free = FrameTable::new(free.scene.frames.len(), 5);
    let mut rng = StdRng::seed_from_u64(11);
    for _ in 0..1000 {
        let q = random_q(&p, &mut rng);
        let m2 = 1.5 * q[0] + 0.2;
        let value = |name: &str| match name {
            "r.j1" => q[0],
            "r.m2" => m2,
            "r.j3" => q[1],
            "r.m4" => -0.7 * m2 + 0.1,
            _ => 0.3 * q[1] - 0.05,
        };
        let by_hand: Vec<f64> = free.joints.iter().map(|j| value(&j.name)).collect();
        kin.update_robot(&q, &mut table);
        kin_free.update_robot(&by_hand, &mut table_free);
        for (f, fr) in p.scene.frames.iter().enumerate() {
            let g = frame(&free, &fr.name);
            assert!((table.pos(f) - table_free.pos(g)).norm() < 1e-14, "{} at {q:?}", fr.name);
            assert!((table.rot(f) - table_free.rot(g)).norm() < 1e-14, "{} at {q:?}", fr.name);
        }
    }
}

#[test]
fn mimic_jacobians_match_finite_differences() {
    let p = mimic_program(true);
    check_frame_jacobians(&p, 12, 500);
    check_velocity_jacobians(&p, &["r.l2", "r.l4", "r.l5", "tool"], 13, 300);
}

#[test]
fn mimic_joints_survive_the_program_format_and_bad_indices_are_rejected() {
    let p = mimic_program(true);
    let back = Program::from_json(&p.to_json()).expect("round trip");
    assert_eq!(back.mimics.len(), p.mimics.len());
    for (a, b) in back.mimics.iter().zip(&p.mimics) {
        assert_eq!((&a.name, a.kind, a.driver, a.frame), (&b.name, b.kind, b.driver, b.frame));
        assert!((a.multiplier - b.multiplier).abs() < 1e-15 && (a.offset - b.offset).abs() < 1e-15);
    }
    for corrupt in [
        |p: &mut Program| p.mimics[0].driver = 7,
        |p: &mut Program| p.mimics[0].frame = p.joints[0].frame,
        |p: &mut Program| p.mimics[1].frame = p.mimics[0].frame,
        |p: &mut Program| p.mimics[0].multiplier = f64::NAN,
    ] {
        let mut bad = p.clone();
        corrupt(&mut bad);
        assert!(bad.validate().is_err(), "{:?}", bad.mimics);
    }
    // A version-1 program (no mimics) still loads.
    let old = panda_program("")
        .to_json()
        .replace(&format!("\"format_version\": {}", secmpc::runtime::program::FORMAT_VERSION), "\"format_version\": 1");
    assert!(old.contains("\"format_version\": 1") && !old.contains("mimics"));
    assert!(Program::from_json(&old).is_ok());
}

/// A scope of a few frames computes them as the whole scene does, objects included (a box
/// with a frame fixed on it, a sphere elsewhere), and holds nothing else: the frames it reads
/// with their poses and Jacobians, the joint links on the way with their poses, and the fixed
/// links between (base, flange, hand) not at all — their origins are folded into their
/// children's, so the poses agree up to rounding.
#[test]
fn a_scope_computes_its_frames_as_the_whole_scene_does() {
    let p = panda_program(
        "object crate shape box(0.1, 0.1, 0.1) at (0.5, 0, 0.05)\nframe top on crate at (0, 0, 0.05)\n\
         object ball shape sphere(0.02) at (0.4, 0.2, 0.3)",
    );
    let (tcp, top, ball) = (frame(&p, "panda.tcp"), frame(&p, "top"), frame(&p, "ball"));
    let scope = Scope::new(&p, [tcp, top], |_, _| {});
    assert!(scope.frame(ball).is_none() && scope.object(1).is_none(), "the ball is not read");
    assert_eq!(scope.objects(), &[0]);
    assert_eq!(scope.jacobian_frames(), &[tcp.min(top), tcp.max(top)], "only the frames read get Jacobians");
    let passed_through: Vec<usize> = ["panda.base", "panda.flange", "panda.hand"].map(|f| frame(&p, f)).to_vec();
    let n = p.joints.len();
    let (full, part) = (Kinematics::new(&p), Kinematics::scoped(&p, scope.clone()));
    let (mut t_full, mut t_part) = (FrameTable::new(full.frames(), n), FrameTable::new(part.frames(), n));
    let untouched = FrameTable::new(part.frames(), n);
    let mut rng = StdRng::seed_from_u64(11);
    for _ in 0..100 {
        let q = random_q(&p, &mut rng);
        full.update_robot(&q, &mut t_full);
        part.update_robot(&q, &mut t_part);
        for (o, obj) in p.objects.iter().enumerate() {
            full.set_object_pose(o, &obj.initial_pose, &mut t_full);
        }
        part.set_object_pose(0, &p.objects[0].initial_pose, &mut t_part);
        for (local, &f) in scope.frames().iter().enumerate() {
            let name = &p.scene.frames[f].name;
            if passed_through.contains(&f) {
                assert_eq!(t_part.pos(local), untouched.pos(local), "{name} is passed through");
                assert_eq!(t_part.rot(local), untouched.rot(local), "{name} is passed through");
                continue;
            }
            assert!((t_part.pos(local) - t_full.pos(f)).amax() <= 1e-14, "frame {name}");
            assert!((t_part.rot(local) - t_full.rot(f)).amax() <= 1e-14, "frame {name}");
            if scope.jacobian_frames().contains(&f) {
                let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-14);
                assert!(close(t_part.jac_p(local), t_full.jac_p(f)), "frame {name}");
                assert!(close(t_part.jac_w(local), t_full.jac_w(f)), "frame {name}");
            }
        }
    }
}

/// The controller's phase checks (`set_phase_poses`, only the poses of the frames a phase
/// reads, and `constraint_value`) judge every constraint of every phase of every example as
/// the whole-scene evaluation does.
#[test]
fn phase_checks_agree_with_the_whole_scene() {
    let mut rng = StdRng::seed_from_u64(12);
    for file in ["push", "pick_place", "obstacle", "gates", "reach"] {
        let p = secmpc::compile_file(format!("examples/{file}.seq")).unwrap_or_else(|e| panic!("{e}"));
        let (mut full, mut part) = (Evaluator::new(&p).expect("evaluator"), Evaluator::new(&p).expect("evaluator"));
        let objects: Vec<_> = p.objects.iter().map(|o| o.initial_pose).collect();
        let dofs = vec![0.0; p.dof_layout().len()];
        for _ in 0..20 {
            let q: Vec<f64> = p.joints.iter().map(|j| rng.random_range(j.lower.max(-2.0)..j.upper.min(2.0))).collect();
            let qdot: Vec<f64> = p.joints.iter().map(|_| rng.random_range(-1.0..1.0)).collect();
            let state = State { q: &q, qdot: &qdot, dofs: &dofs, objects: &objects };
            for phase in 0..p.phases.len() {
                full.set_state(&state, Some(phase)).expect("state");
                part.set_phase_poses(&state, phase).expect("state");
                for kind in [Kind::Waypoint, Kind::Running] {
                    for i in 0..full.count(phase, kind) {
                        let a = full.constraint(phase, kind, i).map(|(v, _)| v.to_vec());
                        let b = part.constraint_value(phase, kind, i).map(<[f64]>::to_vec);
                        assert_eq!(a, b, "{file}: phase {phase} {kind:?} #{i}");
                    }
                    let (a, b) = (full.worst_violation(&p, phase, kind), part.worst_violation(&p, phase, kind));
                    assert_eq!(a, b, "{file}: phase {phase} {kind:?}");
                }
            }
        }
    }
}

#[test]
fn the_touch_test_agrees_with_the_distance() {
    // `Shapes::within` (GJK up to a margin, no penetration depth) against `Shapes::distance`
    // for every pair of shape kinds, in contact, penetrating and apart.
    let shapes = [
        "sphere(0.04)",
        "capsule(radius: 0.03, length: 0.12)",
        "box(0.08, 0.05, 0.1)",
        "cylinder(radius: 0.04, length: 0.1)",
    ];
    let margin = 0.01;
    let mut rng = StdRng::seed_from_u64(9);
    let (mut touching, mut apart, mut inside) = (0, 0, 0);
    for a in 0..shapes.len() {
        for b in 0..shapes.len() {
            let extra = format!(
                "frame tool on panda.hand at (0, 0, 0.12) rpy(0.4, 0.2, 0) shape {}\nobject obst shape {} at (0.45, 0.05, 0.45) rpy(0.3, -0.2, 0.5)",
                shapes[a], shapes[b]
            );
            let p = panda_program(&extra);
            let geometry = Shapes::new(&p);
            let kin = Kinematics::new(&p);
            let mut table = FrameTable::new(kin.frames(), p.joints.len());
            let (tool, obst) = (frame(&p, "tool"), frame(&p, "obst"));
            kin.set_object_pose(0, &p.objects[0].initial_pose, &mut table);
            let mut kept = 0;
            for _ in 0..50_000 {
                let base = [0.0, 0.2, 0.0, -1.9, 0.0, 2.0, 0.785];
                let q: Vec<f64> = base.iter().map(|v| v + rng.random_range(-0.5..0.5)).collect();
                kin.update_robot(&q, &mut table);
                let d = geometry.distance(tool, obst, &table).expect("shapes").dist;
                // Near the obstacle (and not on the margin itself, where rounding decides).
                if d > 0.05 || (d - margin).abs() < 1e-4 {
                    continue;
                }
                kept += 1;
                if kept > 100 {
                    break;
                }
                let within = geometry.within(tool, obst, &table, margin);
                assert_eq!(within, d < margin, "{} vs {} at {q:?}: distance {d}", shapes[a], shapes[b]);
                touching += usize::from(within);
                apart += usize::from(!within);
                inside += usize::from(d < 0.0);
            }
        }
    }
    assert!(touching > 200 && apart > 200 && inside > 50, "{touching} within, {apart} apart, {inside} inside");
}

/// Graphs that share a tape (`Tape::merge`, one per evaluation context in the problems)
/// evaluate bit for bit as they do alone, hold their common subexpressions once (push.seq's
/// phases repeat the macro's running constraints, and its waypoints recompute the push
/// direction), and after `Tape::select` evaluate only the nodes the selected outputs read.
#[test]
fn graphs_sharing_a_tape_evaluate_as_they_do_alone() {
    let p = secmpc::compile_file("examples/push.seq").unwrap_or_else(|e| panic!("{e}"));
    let n = p.joints.len();
    let graphs: Vec<&FeatureGraph> = p
        .phases
        .iter()
        .flat_map(|ph| ph.waypoint.iter().chain(&ph.running).map(|c| &c.graph).chain(ph.costs.iter().map(|c| &c.graph)))
        .collect();
    let kin = Kinematics::new(&p);
    let alone: Vec<Tape> = graphs.iter().map(|g| Tape::new(g, &p.dofs, kin.scope()).expect("tape")).collect();
    let mut merged = Tape::empty();
    let outputs: Vec<usize> = alone.iter().map(|t| merged.merge(t, |_, _| true)[t.output()]).collect();
    let (held, alone_nodes) = (merged.nodes().count(), alone.iter().map(|t| t.nodes().count()).sum::<usize>());
    assert!(2 * held < alone_nodes, "{held} nodes merged of {alone_nodes}");
    let running = |phase: &str, name: &str| {
        let k = p.phases.iter().position(|ph| ph.name.ends_with(phase)).expect("phase");
        let i = p.phases[k].running.iter().position(|c| c.name.ends_with(name)).expect("running constraint");
        let waypoints: usize =
            p.phases[..k].iter().map(|ph| ph.waypoint.len() + ph.running.len() + ph.costs.len()).sum();
        outputs[waypoints + p.phases[k].waypoint.len() + i]
    };
    assert_eq!(running("lift", "behind"), running("slide", "behind"), "the phases' `behind` is one node");

    let shapes = Shapes::new(&p);
    let layout = p.dof_layout();
    let dofs = vec![0.1; layout.len()];
    let no_columns = vec![None; p.dofs.len()];
    let mut rng = StdRng::seed_from_u64(13);
    let mut w = merged.work(n, n);
    let mut alone_w: Vec<_> = alone.iter().map(|t| t.work(n, n)).collect();
    let mut before: Vec<Vec<f64>> = Vec::new();
    for trial in 0..10 {
        let q = random_q(&p, &mut rng);
        let (kin, table) = leaf::table_at(&p, &q, n);
        let ctx = EvalContext {
            kin: &kin,
            frames: &table,
            dofs: &dofs,
            dof_offsets: layout.offsets(),
            dof_columns: &no_columns,
            qdot: &[],
            qdot_column: None,
            shapes: &shapes,
        };
        // From trial 5 on, only the first graph is selected.
        if trial == 5 {
            merged.select(&mut w, [outputs[0]]);
        }
        merged.eval(&ctx, &mut w);
        for (g, (t, tw)) in alone.iter().zip(&mut alone_w).enumerate() {
            t.eval(&ctx, tw);
            let (value, jacobian) = (merged.value_at(&w, outputs[g]), merged.jacobian_at(&w, outputs[g]));
            if trial < 5 || outputs[g] == outputs[0] {
                assert_eq!(value, t.value(tw), "graph {g}, trial {trial}");
                assert_eq!(jacobian, t.jacobian(tw), "graph {g}, trial {trial}");
            } else if value != t.value(tw) {
                // Not selected: what the last evaluation before the selection left.
                assert_eq!(value, before[g], "graph {g}, trial {trial}");
            }
        }
        if trial == 4 {
            before = outputs.iter().map(|&o| merged.value_at(&w, o).to_vec()).collect();
        }
    }
    // The graphs not selected whose value moved since: the tape kept their old value.
    let moved: Vec<usize> =
        (0..alone.len()).filter(|&g| outputs[g] != outputs[0] && alone[g].value(&alone_w[g]) != before[g]).collect();
    assert!(!moved.is_empty(), "no graph that is not selected moved");
    for g in moved {
        assert_eq!(merged.value_at(&w, outputs[g]), before[g], "graph {g} is not evaluated");
    }
}
