//! Every URDF of the `example-robot-data` package (PyPI) against Pinocchio.
//!
//! Each description is compiled as `robot r = urdf("ABS PATH")`. One whose joints are all
//! revolute, continuous, prismatic, fixed or mimic must load, and its forward kinematics —
//! through the runtime's evaluator, at seeded random configurations within the joint limits —
//! must agree with Pinocchio's (`tests/python/pin_fk.py`, mimic joints as dependent joints)
//! for every link: position and rotation-matrix entries to 1e-9. One with a floating or planar
//! joint, or without links, must get a diagnostic that says so. Every `<collision>` mesh must
//! become a convex shape (found relative to the URDF or, for `package://`, above it). The test fails, never skips,
//! when Python or the packages are missing: `pip install pin example-robot-data`.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc::runtime::eval::{Evaluator, State, initial_dofs};
use secmpc::runtime::program::{Geometry, Program};
use serde_json::{Value, json};

const INSTALL: &str = "pip install pin example-robot-data";
const SCRIPT: &str = "tests/python/pin_fk.py";
const CONFIGS: usize = 10;
const TOL: f64 = 1e-9;

/// Runs the reference script; its stdout, or a failure naming the pip install.
fn python(mode: &str, input: Option<&str>) -> String {
    let mut child = Command::new("python3")
        .args([SCRIPT, mode])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); install Python 3 and `{INSTALL}`"));
    if let Some(text) = input {
        child.stdin.take().expect("stdin").write_all(text.as_bytes()).expect("write to python");
    }
    drop(child.stdin.take());
    let out = child.wait_with_output().expect("python3 output");
    assert!(
        out.status.success(),
        "{SCRIPT} {mode} failed ({}); run `{INSTALL}`:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn urdfs(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).expect("readable robots folder").map(|e| e.expect("entry").path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            urdfs(&p, out);
        } else if p.extension().is_some_and(|e| e == "urdf") {
            out.push(p);
        }
    }
}

fn temp_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("secmpc-real-urdfs-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The program of `robot r = urdf("path")`, or the error diagnostics' messages. The `.seq`
/// lives in memory, so tests running in parallel do not share a file.
fn compile(urdf: &Path) -> Result<Program, String> {
    let text = format!("robot r = urdf(\"{}\")\n", urdf.display());
    let loader = secmpc::loader().with_file("robot.seq", text.into_bytes());
    let c = secmpc::compiler::compile(Path::new("robot.seq"), &loader);
    if c.has_errors() {
        let errors: Vec<String> = c
            .diagnostics
            .iter()
            .filter(|d| d.severity == secmpc::dsl::diag::Severity::Error)
            .map(|d| d.message.clone())
            .collect();
        return Err(errors.join("; "));
    }
    c.program.ok_or_else(|| "no program".to_string())
}

/// Positions within the limits (±π where a joint has none).
fn random_q(p: &Program, rng: &mut StdRng) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    p.joints.iter().map(|j| rng.random_range(j.lower.max(-pi)..=j.upper.min(pi))).collect()
}

/// Every `r.LINK` frame's pose `[x, y, z, R column-major]` at `q`, through the evaluator.
fn poses(p: &Program, q: &[f64]) -> BTreeMap<String, [f64; 12]> {
    let objects: Vec<_> = p.objects.iter().map(|o| o.initial_pose).collect();
    let dofs = initial_dofs(p, &objects).expect("dofs");
    let mut ev = Evaluator::new(p).expect("evaluator");
    ev.set_state(&State { q, qdot: &[], dofs: &dofs, objects: &objects }, None).expect("state");
    let mut out = BTreeMap::new();
    for (f, fr) in p.scene.frames.iter().enumerate() {
        let Some(link) = fr.name.strip_prefix("r.") else { continue };
        let (t, r, _, _) = ev.frame(f);
        let mut pose = [0.0; 12];
        pose[..3].copy_from_slice(t.as_slice());
        pose[3..].copy_from_slice(r.as_slice());
        out.insert(link.to_string(), pose);
    }
    out
}

/// A description that loaded, and the configurations it is checked at.
type Loaded = (Program, Vec<Vec<f64>>);

#[test]
fn every_example_robot_data_urdf_loads_and_matches_pinocchio() {
    let robots = PathBuf::from(python("robots", None).trim());
    let mut files = Vec::new();
    urdfs(&robots, &mut files);
    assert!(files.len() > 50, "only {} URDFs under {}", files.len(), robots.display());
    let mut rng = StdRng::seed_from_u64(2026);
    // Per file: the program and its configurations, or why it was rejected.
    let mut results: Vec<Result<Loaded, String>> = Vec::new();
    let mut cases = Vec::new();
    for f in &files {
        match compile(f) {
            Err(e) => {
                cases.push(json!({ "urdf": f, "joints": [], "configs": [] }));
                results.push(Err(e));
            }
            Ok(p) => {
                let configs: Vec<Vec<f64>> = (0..CONFIGS).map(|_| random_q(&p, &mut rng)).collect();
                let joints: Vec<&str> = p.joints.iter().map(|j| j.name.strip_prefix("r.").unwrap_or(&j.name)).collect();
                cases.push(json!({ "urdf": f, "joints": joints, "configs": configs }));
                results.push(Ok((p, configs)));
            }
        }
    }
    let reference: Value =
        serde_json::from_str(&python("fk", Some(&json!({ "cases": cases }).to_string()))).expect("JSON from python");
    let reference = reference["cases"].as_array().expect("cases").clone();
    assert_eq!(reference.len(), files.len());
    let mut failures = Vec::new();
    let (mut max_err, mut compared, mut mimic_robots, mut by_hand) = (0.0_f64, 0usize, 0usize, 0usize);
    let (mut meshes, mut mesh_robots) = (0usize, 0usize);
    let mut rejected: Vec<(String, String)> = Vec::new();
    for ((f, result), r) in files.iter().zip(&results).zip(&reference) {
        let name = f.strip_prefix(&robots).unwrap_or(f).display().to_string();
        let types = r["joint_types"].as_object().cloned().unwrap_or_default();
        let unsupported: Vec<&str> = ["floating", "planar"].into_iter().filter(|t| types.contains_key(*t)).collect();
        let no_links = r["links"].as_u64() == Some(0);
        let expected_rejection =
            if no_links { Some("no links".to_string()) } else { unsupported.first().map(|t| format!("type {t}")) };
        let (p, configs) = match (result, expected_rejection) {
            (Err(why), Some(expected)) => {
                if !why.contains(&expected) {
                    failures.push(format!("{name}: expected a diagnostic saying `{expected}`, got `{why}`"));
                }
                rejected.push((name, why.clone()));
                continue;
            }
            (Err(why), None) => {
                failures.push(format!("{name} has only supported joints ({types:?}) but was rejected: {why}"));
                rejected.push((name, why.clone()));
                continue;
            }
            (Ok(_), Some(expected)) => {
                failures.push(format!("{name} loaded, but it should be rejected with `{expected}`"));
                continue;
            }
            (Ok((p, configs)), None) => (p, configs),
        };
        // Every collision mesh became a convex hull.
        let mut text = std::fs::read_to_string(f).unwrap_or_default();
        while let Some(start) = text.find("<!--") {
            let end = text[start..].find("-->").map_or(text.len(), |e| start + e + 3);
            text.replace_range(start..end, "");
        }
        let want = text
            .split("<collision")
            .skip(1)
            .filter(|c| c.split("</collision>").next().is_some_and(|c| c.contains("<mesh")))
            .count();
        let got = p
            .scene
            .frames
            .iter()
            .flat_map(|f| &f.shapes)
            .filter(|s| matches!(s.geometry, Geometry::Convex { .. }))
            .count();
        if got != want {
            failures.push(format!("{name}: {want} collision meshes, {got} convex shapes"));
        }
        meshes += got;
        mesh_robots += usize::from(got > 0);
        if let Some(e) = r["error"].as_str() {
            failures.push(format!("{name}: the reference failed: {e}"));
            continue;
        }
        if !p.mimics.is_empty() {
            mimic_robots += 1;
            by_hand += usize::from(r["mimic_by_hand"].as_bool() == Some(true));
        }
        if name.ends_with("panda_description/urdf/panda.urdf") && r["mimic_by_hand"].as_bool() != Some(false) {
            failures.push("the Panda's mimic finger must be checked by pinocchio's own mimic joints".into());
        }
        let want_poses = r["poses"].as_array().cloned().unwrap_or_default();
        for (q, want) in configs.iter().zip(&want_poses) {
            let got = poses(p, q);
            let want = want.as_object().cloned().unwrap_or_default();
            if got.len() != want.len() {
                failures.push(format!("{name}: {} links here, {} in pinocchio", got.len(), want.len()));
            }
            for (link, pose) in &got {
                let Some(w) = want.get(link).and_then(Value::as_array) else {
                    failures.push(format!("{name}: pinocchio has no link {link}"));
                    continue;
                };
                let err =
                    pose.iter().zip(w).map(|(a, b)| (a - b.as_f64().unwrap_or(f64::NAN)).abs()).fold(0.0, f64::max);
                compared += 1;
                max_err = max_err.max(err);
                if !(err <= TOL) {
                    failures.push(format!("{name}: link {link} differs by {err:e} at q = {q:?}"));
                }
            }
        }
    }
    let loaded = results.iter().filter(|r| r.is_ok()).count();
    let mut reasons: BTreeMap<String, Vec<&str>> = BTreeMap::new();
    for (name, why) in &rejected {
        reasons.entry(why.clone()).or_default().push(name);
    }
    eprintln!(
        "example-robot-data: {} URDFs, {} load ({} with mimic joints, {by_hand} of them checked with \
         the mimic joints set by hand), {} rejected; {compared} link poses compared with pinocchio, \
         max error {max_err:.3e}; {meshes} collision meshes of {mesh_robots} robots read as convex hulls",
        files.len(),
        loaded,
        mimic_robots,
        rejected.len()
    );
    for (why, names) in &reasons {
        eprintln!("  rejected ({}): {why}: {}", names.len(), names.join(", "));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(compared > 1000, "only {compared} link poses compared");
    assert!(mimic_robots >= 5, "only {mimic_robots} robots with mimic joints loaded");
    assert!(mesh_robots >= 20 && meshes >= 300, "only {meshes} meshes of {mesh_robots} robots");
}

/// The official Franka Panda: the second finger is a mimic of the first, so the configuration
/// has 8 coordinates and the fingers open symmetrically.
#[test]
fn the_real_panda_loads_with_its_fingers_moving_together() {
    let robots = PathBuf::from(python("robots", None).trim());
    let p = compile(&robots.join("panda_description/urdf/panda.urdf")).expect("panda loads");
    assert_eq!(p.joints.len(), 8);
    let [m] = p.mimics.as_slice() else { panic!("one mimic joint, got {:?}", p.mimics) };
    assert_eq!((m.name.as_str(), p.joints[m.driver].name.as_str()), ("r.panda_finger_joint2", "r.panda_finger_joint1"));
    assert_eq!((m.multiplier, m.offset), (1.0, 0.0));
    let mut q = vec![0.0; 8];
    let mut midpoint = None;
    for opening in [0.0, 0.01, 0.035] {
        q[7] = opening;
        let poses = poses(&p, &q);
        let (l, r) = (poses["panda_leftfinger"], poses["panda_rightfinger"]);
        // Both fingers move by the opening, in opposite directions: their midpoint stays.
        let mid = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0, (l[2] + r[2]) / 2.0];
        let m0 = *midpoint.get_or_insert(mid);
        let gap = ((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2) + (l[2] - r[2]).powi(2)).sqrt();
        assert!((0..3).all(|k| (mid[k] - m0[k]).abs() < 1e-12), "midpoint {mid:?} vs {m0:?}");
        assert!((gap - 2.0 * opening).abs() < 1e-12, "gap {gap} at opening {opening}");
    }
}

/// Floating and planar joints (none ships in the package: their floating bases are implied)
/// get a diagnostic naming the joint and its type.
#[test]
fn floating_and_planar_joints_get_a_clear_diagnostic() {
    let dir = temp_dir().join("unsupported");
    std::fs::create_dir_all(&dir).expect("dir");
    for ty in ["floating", "planar"] {
        let urdf = dir.join(format!("{ty}.urdf"));
        let text = format!(
            "<robot name=\"r\"><link name=\"world\"/><link name=\"body\"/>\n\
             <joint name=\"base_joint\" type=\"{ty}\"><parent link=\"world\"/><child link=\"body\"/></joint></robot>"
        );
        std::fs::write(&urdf, text).expect("write urdf");
        let e = compile(&urdf).err().unwrap_or_default();
        assert!(e.contains(&format!("joint `base_joint` (line 2) has type {ty}, which is not supported")), "{e}");
    }
}

/// Closed loop through the built-in plant: the real Panda reaches, then opens its gripper to a
/// 7.5 cm gap. One finger alone reaches at most 4 cm (its limit), so success on the plant's
/// true state needs both fingers to follow the one finger coordinate.
#[test]
fn the_real_panda_opens_its_gripper_in_the_plant() {
    let robots = PathBuf::from(python("robots", None).trim());
    let dir = temp_dir();
    let seq = dir.join("gripper.seq");
    let urdf = robots.join("panda_description/urdf/panda.urdf");
    let text = format!(
        "robot panda = urdf(\"{}\") home (0, -0.3, 0, -2.2, 0, 1.9, 0.785, 0.01)\n\
         skeleton {{\n  phase reach {{\n    waypoint pos(panda.panda_hand) == (0.45, 0.1, 0.4)\n  }}\n\
         \x20 phase open {{\n    waypoint norm(pos(panda.panda_rightfinger) - pos(panda.panda_leftfinger)) == 0.075\n  }}\n}}\n",
        urdf.display()
    );
    std::fs::write(&seq, text).expect("write .seq");
    let program = secmpc::compile_file(&seq).unwrap_or_else(|e| panic!("{e}"));
    let config = secmpc::sim::sim::RunConfig { duration: 30.0, ..Default::default() };
    let s = secmpc::sim::sim::run(&program, &config, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.success && s.final_violation <= 1.0, "{s:?}");
}
