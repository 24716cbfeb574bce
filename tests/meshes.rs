//! Collision meshes: the three file formats (fixtures in `tests/meshes/`: a 0.1 × 0.2 × 0.3 m
//! box centred at (0.01, 0.02, 0.03) as binary STL (also with a header that starts with
//! `solid`, as many exporters write), ASCII STL, OBJ, and COLLADA with a unit
//! node transform and with millimetre units and a node scale), URDF `scale`, `package://`
//! resolution, the hull cache, the size cap; distances between mesh hulls against coal
//! (Pinocchio's collision library, `tests/python/coal_distance.py`) on the UR5 of
//! example-robot-data, and their Jacobians against central differences; the clearance
//! statements' expansion; the UR5 example.
//!
//! The tests that need Python fail, never skip, when it or the packages are missing:
//! `pip install pin example-robot-data`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc::runtime::distance::Shapes;
use secmpc::runtime::geom::pose_parts;
use secmpc::runtime::kin::FrameTable;
use secmpc::runtime::program::{Geometry, Op, Program};
use secmpc::sim::sim::{RunConfig, run};
use serde_json::{Value, json};

#[path = "support/leaf.rs"]
mod leaf;

const INSTALL: &str = "pip install pin example-robot-data";

/// Runs a reference script with `input` on stdin; its stdout.
fn python(script: &str, args: &[&str], input: &str) -> String {
    let mut child = Command::new("python3")
        .arg(script)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); install Python 3 and `{INSTALL}`"));
    child.stdin.take().expect("stdin").write_all(input.as_bytes()).expect("write to python");
    let out = child.wait_with_output().expect("python3 output");
    assert!(out.status.success(), "{script} failed; run `{INSTALL}`:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `robots` folder of example-robot-data.
fn robots_dir() -> PathBuf {
    PathBuf::from(python("tests/python/pin_fk.py", &["robots"], "").trim())
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("secmpc-meshes-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Compiles `text` (held in memory as `dir/t.seq`) with `loader`; the program or the error
/// messages.
fn compile_with(loader: secmpc::compiler::Loader, dir: &Path, text: &str) -> Result<Program, String> {
    let root = dir.join("t.seq");
    let loader = loader.with_file(&root, text.as_bytes().to_vec());
    let c = secmpc::compiler::compile(&root, &loader);
    if c.has_errors() {
        return Err(c.diagnostics.iter().map(|d| format!("{}: {}", d.code, d.message)).collect::<Vec<_>>().join("\n"));
    }
    c.program.ok_or_else(|| "no program".into())
}

/// A loader without the environment's package path or cache.
fn plain_loader() -> secmpc::compiler::Loader {
    secmpc::compiler::Loader::new().with_std(secmpc::stdlib::SEQ_MODULES, secmpc::stdlib::FILES)
}

/// A URDF with one link per `(name, filename, scale)` mesh, all fixed to the first.
fn mesh_urdf(meshes: &[(&str, &str, &str)]) -> String {
    let mut s = String::from("<robot name=\"m\"><link name=\"base\"/>");
    for (name, file, scale) in meshes {
        s += &format!(
            "<link name=\"{name}\"><collision><origin xyz=\"0 0 1\"/><geometry><mesh filename=\"{file}\" scale=\"{scale}\"/></geometry></collision></link>\
             <joint name=\"{name}_j\" type=\"fixed\"><parent link=\"base\"/><child link=\"{name}\"/></joint>"
        );
    }
    s + "</robot>"
}

/// The convex shape of frame `r.LINK`: vertices and the shape's origin translation.
fn hull(p: &Program, link: &str) -> (Vec<[f64; 3]>, [f64; 3]) {
    let f = p.scene.frames.iter().find(|f| f.name == format!("r.{link}")).unwrap_or_else(|| panic!("no link {link}"));
    match &f.shapes[..] {
        [s] => match &s.geometry {
            Geometry::Convex { vertices } => (vertices.clone(), s.origin.translation),
            other => panic!("{link}: {other:?}"),
        },
        other => panic!("{link}: {} shapes", other.len()),
    }
}

/// The bounds `(lo, hi)` of a point set.
fn bounds(v: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

fn assert_box(v: &[[f64; 3]], size: [f64; 3], centre: [f64; 3], what: &str) {
    assert_eq!(v.len(), 8, "{what}: a box's hull has 8 vertices, got {}", v.len());
    let (lo, hi) = bounds(v);
    for k in 0..3 {
        // The files hold f32 coordinates.
        assert!(((hi[k] - lo[k]) - size[k]).abs() < 1e-6, "{what}: size {k}: {lo:?} .. {hi:?}, want {size:?}");
        assert!(
            (0.5 * (hi[k] + lo[k]) - centre[k]).abs() < 1e-6,
            "{what}: centre {k}: {lo:?} .. {hi:?}, want {centre:?}"
        );
    }
}

#[test]
fn every_mesh_format_loads_as_its_convex_hull_with_scale() {
    let dir = std::fs::canonicalize("tests/meshes").expect("fixtures");
    let urdf = mesh_urdf(&[
        ("binary", "box_binary.stl", "1 1 1"),
        ("binary_solid", "box_binary_solid_header.stl", "1 1 1"),
        ("ascii", "box_ascii.stl", "1 1 1"),
        ("obj", "box.obj", "1 1 1"),
        ("dae", "box.dae", "1 1 1"),
        ("dae_mm_scaled", "box_scaled.dae", "1 1 1"),
        ("stl_scaled", "box_binary.stl", "2 1 0.5"),
    ]);
    let loader = plain_loader().with_file(dir.join("r.urdf"), urdf.into_bytes());
    let p = compile_with(loader, &dir, "robot r = urdf(\"r.urdf\")\n").unwrap_or_else(|e| panic!("{e}"));
    let (size, centre) = ([0.1, 0.2, 0.3], [0.01, 0.02, 0.03]);
    for link in ["binary", "binary_solid", "ascii", "obj", "dae"] {
        let (v, origin) = hull(&p, link);
        assert_box(&v, size, centre, link);
        assert_eq!(origin, [0.0, 0.0, 1.0], "{link}: the <collision> origin");
    }
    // Millimetre coordinates with <unit meter="0.001"/>, and a node <scale>1 1 2</scale>.
    assert_box(&hull(&p, "dae_mm_scaled").0, [0.1, 0.2, 0.6], [0.01, 0.02, 0.06], "dae_mm_scaled");
    // URDF scale="2 1 0.5" scales the mesh's coordinates (so its centre too).
    assert_box(&hull(&p, "stl_scaled").0, [0.2, 0.2, 0.15], [0.02, 0.02, 0.015], "stl_scaled");
}

#[test]
fn package_urls_resolve_over_the_search_path_and_above_the_description() {
    let root = temp_dir("package");
    let meshes = root.join("shared/mypkg/meshes");
    std::fs::create_dir_all(&meshes).expect("dirs");
    std::fs::copy("tests/meshes/box_binary.stl", meshes.join("box.stl")).expect("copy");
    let urdf = mesh_urdf(&[("l", "package://mypkg/meshes/box.stl", "1 1 1")]);
    // A description outside its package: only the search path finds it.
    let outside = root.join("elsewhere");
    std::fs::create_dir_all(&outside).expect("dir");
    std::fs::write(outside.join("r.urdf"), &urdf).expect("urdf");
    let text = "robot r = urdf(\"r.urdf\")\n";
    let e = compile_with(plain_loader(), &outside, text).expect_err("no package path");
    assert!(e.contains("bad-mesh") && e.contains("package `mypkg` has no `meshes/box.stl`"), "{e}");
    for dir in [root.join("shared"), root.join("shared/mypkg")] {
        let loader = plain_loader().with_package_path([root.join("nothing-here"), dir.clone()]);
        let p = compile_with(loader, &outside, text).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        assert_box(&hull(&p, "l").0, [0.1, 0.2, 0.3], [0.01, 0.02, 0.03], "package");
    }
    // A description inside its package finds its meshes without a search path, and
    // `urdf("package://...")` names the description itself.
    std::fs::create_dir_all(root.join("shared/mypkg/urdf")).expect("dir");
    std::fs::write(root.join("shared/mypkg/urdf/r.urdf"), &urdf).expect("urdf");
    let p = compile_with(plain_loader(), &root.join("shared/mypkg/urdf"), text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(hull(&p, "l").0.len(), 8);
    let by_url = "robot r = urdf(\"package://mypkg/urdf/r.urdf\")\n";
    let loader = plain_loader().with_package_path([root.join("shared")]);
    assert!(compile_with(loader, &outside, by_url).is_ok());
    let e = compile_with(plain_loader(), &outside, by_url).expect_err("not on the path");
    assert!(e.contains("missing-file") && e.contains("package `mypkg`"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn hulls_are_cached_by_content_and_a_broken_entry_is_rebuilt() {
    let root = temp_dir("cache");
    let dir = std::fs::canonicalize("tests/meshes").expect("fixtures");
    let urdf = mesh_urdf(&[("a", "box_ascii.stl", "1 1 1"), ("b", "box_ascii.stl", "1 1 3")]);
    let loader =
        || plain_loader().with_cache_dir(root.join("cache")).with_file(dir.join("c.urdf"), urdf.clone().into_bytes());
    let text = "robot r = urdf(\"c.urdf\")\n";
    let first = compile_with(loader(), &dir, text).unwrap_or_else(|e| panic!("{e}"));
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(root.join("cache/hulls")).expect("cache").map(|e| e.expect("entry").path()).collect();
    entries.sort();
    // One entry per (file content, scale).
    assert_eq!(entries.len(), 2, "{entries:?}");
    assert_eq!(compile_with(loader(), &dir, text).expect("cached").scene, first.scene);
    for e in &entries {
        std::fs::write(e, b"{ not json").expect("corrupt");
    }
    assert_eq!(compile_with(loader(), &dir, text).expect("rebuilt").scene, first.scene);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn meshes_too_large_flat_or_of_unknown_format_are_diagnostics() {
    let root = temp_dir("bad");
    // A sparse 65 MiB file: refused by its size, before it is read.
    let big = std::fs::File::create(root.join("big.stl")).expect("file");
    big.set_len(65 << 20).expect("sparse");
    std::fs::write(root.join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n").expect("obj");
    std::fs::write(root.join("box.ply"), "ply\n").expect("ply");
    std::fs::write(root.join("empty.obj"), "# nothing\n").expect("obj");
    let urdf = mesh_urdf(&[
        ("big", "big.stl", "1 1 1"),
        ("flat", "flat.obj", "1 1 1"),
        ("ply", "box.ply", "1 1 1"),
        ("empty", "empty.obj", "1 1 1"),
    ]);
    std::fs::write(root.join("r.urdf"), urdf).expect("urdf");
    let e = compile_with(plain_loader(), &root, "robot r = urdf(\"r.urdf\")\n").expect_err("bad meshes");
    for want in [
        "link `big` (line 1): collision mesh `big.stl`: cannot read",
        "more than the 67108864 read",
        "link `flat` (line 1): collision mesh `flat.obj`: its vertices span no volume",
        "`.ply` is not a mesh format read here",
        "link `empty` (line 1): collision mesh `empty.obj`: it has no vertices",
    ] {
        assert!(e.contains(want), "missing `{want}` in:\n{e}");
    }
    assert_eq!(e.matches("bad-mesh").count(), 4, "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

/// The UR5 of example-robot-data with a ball and a table.
fn ur5(extra: &str) -> Program {
    let urdf = robots_dir().join("ur_description/urdf/ur5_robot.urdf");
    let text = format!(
        "robot r = urdf(\"{}\") home (0, -1.57, 1.57, -1.57, -1.57, 0)\n\
         object ball shape sphere(0.05) at (0.35, 0.1, 0.35)\n\
         frame table on world at (0.3, 0, -0.025) shape box(1.4, 1.4, 0.05)\n{extra}",
        urdf.display()
    );
    compile_with(plain_loader(), Path::new("."), &text).unwrap_or_else(|e| panic!("{e}"))
}

fn frame(p: &Program, name: &str) -> usize {
    p.scene.frames.iter().position(|f| f.name == name).unwrap_or_else(|| panic!("no frame {name}"))
}

/// Frame `f`'s hull vertices in world coordinates.
/// A scalar leaf's value and Jacobian at `q` (columns `[q]`).
fn scalar_leaf(p: &Program, shapes: &Shapes, op: Op, q: &[f64]) -> (f64, Vec<f64>) {
    let (value, jacobian) = leaf::eval_leaf(p, shapes, op, q, &[]);
    (value[0], jacobian)
}

fn world_hull(p: &Program, table: &FrameTable, f: usize) -> Vec<[f64; 3]> {
    let s = &p.scene.frames[f].shapes[0];
    let Geometry::Convex { vertices } = &s.geometry else { panic!("{} is no mesh link", p.scene.frames[f].name) };
    let (t, r) = pose_parts(&s.origin);
    vertices
        .iter()
        .map(|v| {
            let w = table.pos(f) + table.rot(f) * (t + r * Vector3::from(*v));
            [w.x, w.y, w.z]
        })
        .collect()
}

fn random_q(p: &Program, rng: &mut StdRng) -> Vec<f64> {
    p.joints.iter().map(|j| rng.random_range(j.lower.max(-3.0)..j.upper.min(3.0))).collect()
}

/// Link pairs two or more joints apart and link–ball pairs, at seeded random configurations:
/// the runtime's signed distance equals coal's on the same hulls to 1 mm, separated or not.
#[test]
fn mesh_distances_agree_with_coal_on_the_ur5() {
    let p = ur5("");
    let shapes = Shapes::new(&p);
    let links = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"];
    let frames: Vec<usize> = links.iter().map(|l| frame(&p, &format!("r.{l}"))).collect();
    let ball = frame(&p, "ball");
    let mut rng = StdRng::seed_from_u64(11);
    let (mut pairs, mut ours) = (Vec::new(), Vec::new());
    for _ in 0..40 {
        let q = random_q(&p, &mut rng);
        let (_, table) = leaf::table_at(&p, &q, p.joints.len());
        for (i, &a) in frames.iter().enumerate() {
            for &b in frames.get(i + 2..).unwrap_or_default() {
                pairs.push(json!({ "a": world_hull(&p, &table, a), "b": world_hull(&p, &table, b) }));
                ours.push(shapes.distance(a, b, &table).expect("shapes").dist);
            }
            let c = table.pos(ball);
            pairs.push(json!({ "a": world_hull(&p, &table, a), "sphere": [c.x, c.y, c.z, 0.05] }));
            ours.push(shapes.distance(a, ball, &table).expect("shapes").dist);
        }
    }
    let out: Value =
        serde_json::from_str(&python("tests/python/coal_distance.py", &[], &json!({ "pairs": pairs }).to_string()))
            .expect("JSON from python");
    let reference: Vec<f64> =
        out["distances"].as_array().expect("distances").iter().filter_map(Value::as_f64).collect();
    assert_eq!(reference.len(), ours.len());
    let (mut worst, mut worst_overlap, mut separated, mut penetrating) = (0.0_f64, 0.0_f64, 0, 0);
    for (k, (d, want)) in ours.iter().zip(&reference).enumerate() {
        // Separated pairs by GJK, overlapping ones by EPA's depth (both negative).
        let (count, worst) =
            if *want > 0.0 { (&mut separated, &mut worst) } else { (&mut penetrating, &mut worst_overlap) };
        *count += 1;
        *worst = worst.max((d - want).abs());
        assert!((d - want).abs() <= 1e-3, "pair {k}: ours {d}, coal {want}");
    }
    eprintln!(
        "{separated} separated pairs (worst |Δd| {worst:e} m), {penetrating} overlapping (worst |Δdepth| {worst_overlap:e} m)"
    );
    assert!(separated > 200 && penetrating > 5, "{separated} separated, {penetrating} overlapping");
}

/// `distance` and `clearance` of mesh links, against central differences (step 1e-6,
/// |J − J_fd| ≤ 1e-4·max(1, |J|)); a sample where the one-sided differences disagree lies on a
/// switch of closest features and is skipped (counted). Beyond reach a clearance is `reach`
/// with a zero Jacobian.
#[test]
fn mesh_distance_jacobians_match_finite_differences() {
    let p = ur5("");
    let shapes = Shapes::new(&p);
    let (wrist, forearm, upper, ball, table) = (
        frame(&p, "r.wrist_3_link"),
        frame(&p, "r.forearm_link"),
        frame(&p, "r.upper_arm_link"),
        frame(&p, "ball"),
        frame(&p, "table"),
    );
    let ops = [
        Op::Distance { a: wrist, b: ball },
        Op::Distance { a: wrist, b: upper },
        Op::Clearance { a: forearm, b: table, reach: 10.0 },
        Op::Distance { a: forearm, b: ball },
    ];
    let h = 1e-6;
    let mut rng = StdRng::seed_from_u64(12);
    let (mut total, mut skipped) = (0, 0);
    for op in ops {
        for _ in 0..150 {
            let q = random_q(&p, &mut rng);
            let (d, jac) = scalar_leaf(&p, &shapes, op.clone(), &q);
            if !(d > 1e-3) {
                continue;
            }
            total += 1;
            let mut kink = false;
            for c in 0..q.len() {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[c] += h;
                qm[c] -= h;
                let (dp, dm) =
                    (scalar_leaf(&p, &shapes, op.clone(), &qp).0, scalar_leaf(&p, &shapes, op.clone(), &qm).0);
                let (fwd, bwd) = ((dp - d) / h, (d - dm) / h);
                if (fwd - bwd).abs() > 1e-3 * fwd.abs().max(1.0) {
                    kink = true;
                    break;
                }
                let fd = (dp - dm) / (2.0 * h);
                assert!(
                    (jac[c] - fd).abs() <= 1e-4 * jac[c].abs().max(1.0),
                    "{op:?} column {c}: {} vs {fd} at {q:?}",
                    jac[c]
                );
            }
            skipped += usize::from(kink);
        }
    }
    eprintln!("mesh distance samples: {total}, on feature switches (skipped) {skipped}");
    assert!(total > 300 && skipped * 10 < total, "{skipped} of {total} skipped");
    // Beyond reach: exactly reach, no gradient; and the broad phase agrees with the distance.
    let q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    let (d, _) = scalar_leaf(&p, &shapes, Op::Distance { a: wrist, b: table }, &q);
    let (c, jac) = scalar_leaf(&p, &shapes, Op::Clearance { a: wrist, b: table, reach: 0.5 * d }, &q);
    assert!(c == 0.5 * d && jac.iter().all(|v| *v == 0.0), "{c} {jac:?}");
    let (c, _) = scalar_leaf(&p, &shapes, Op::Clearance { a: wrist, b: table, reach: 2.0 * d }, &q);
    assert!((c - d).abs() < 1e-12, "{c} vs {d}");
}

/// Running constraints of `p`'s phase 0, by name.
fn running_names(p: &Program) -> Vec<String> {
    p.phases[0].running.iter().map(|c| c.name.clone()).collect()
}

#[test]
fn clearance_statements_expand_to_one_constraint_per_link_or_pair() {
    let skeleton = |s: &str| {
        format!(
            "frame t on world at (0.4, 0.2, 0.3)\nskeleton {{\n  {s}\n  phase p {{ waypoint pos(r.tool0) == pos(t) }}\n}}\n"
        )
    };
    let p = ur5(&skeleton("running clear(r, table, margin: 0.03)"));
    let names = running_names(&p);
    // Every link with a mesh that a joint moves (not the base link), and ee_link's box.
    let links =
        ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "ee_link"];
    assert_eq!(names, links.iter().map(|l| format!("running#1/{l}")).collect::<Vec<_>>());
    let graph = &p.phases[0].running[0].graph;
    assert!(
        graph.nodes.iter().any(|n| matches!(n.op, Op::Clearance { reach, .. } if (reach - 0.08).abs() < 1e-12)),
        "{graph:?}"
    );
    // Self-collision: 8 links with shapes on 7 bodies (ee_link is fixed to wrist_3); pairs on
    // one body or adjacent bodies are left out, and so are the SRDF's.
    let p = ur5(&skeleton("running self: no_self_collision(r)"));
    let pairs = running_names(&p);
    assert!(pairs.contains(&"self/base_link-upper_arm_link".to_string()), "{pairs:?}");
    assert!(
        !pairs.iter().any(|n| n == "self/base_link-shoulder_link" || n == "self/wrist_3_link-ee_link"),
        "{pairs:?}"
    );
    assert_eq!(pairs.len(), 28 - 7 - 1, "{pairs:?}");
    let srdf = robots_dir().join("ur_description/srdf/ur5.srdf");
    let p = ur5(&skeleton(&format!("running self: no_self_collision(r, srdf: \"{}\")", srdf.display())));
    let fewer = running_names(&p);
    assert!(fewer.len() < pairs.len() && fewer.iter().all(|n| pairs.contains(n)), "{fewer:?}");
}

#[test]
fn the_ur5_example_reaches_its_targets_clear_of_the_table() {
    let share = robots_dir().parent().and_then(Path::parent).expect("share folder").to_path_buf();
    let out = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .args(["run", "examples/ur5_table.seq", "--json", "--package-path"])
        .arg(&share)
        .env_remove("SECMPC_PACKAGE_PATH")
        .env_remove("ROS_PACKAGE_PATH")
        .output()
        .expect("secmpc run");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: Value = serde_json::from_slice(&out.stdout).expect("summary JSON");
    assert_eq!(s["success"], true, "{s}");
    assert_eq!(s["phases"], 4, "{s}");
    assert!(s["running_violation"].as_f64().is_some_and(|v| v <= 1.0), "{s}");
    // With the UR5's self-collision pairs too (its SRDF), it still completes, clear throughout.
    let srdf = robots_dir().join("ur_description/srdf/ur5.srdf");
    let text = std::fs::read_to_string("examples/ur5_table.seq").expect("example").replace(
        "running clear(ur5, table, margin: 0.02)",
        &format!(
            "running clear(ur5, table, margin: 0.02)\n  running no_self_collision(ur5, srdf: \"{}\")",
            srdf.display()
        ),
    );
    let p = compile_with(plain_loader().with_package_path([share.clone()]), Path::new("examples"), &text)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(p.phases[0].running.len() > 7, "{} running constraints", p.phases[0].running.len());
    let config = RunConfig { seed: 0, duration: 60.0, ..RunConfig::default() };
    let s = run(&p, &config, |_| {}).expect("run");
    assert!(s.success && s.running_violation <= 1.0, "{s:?}");
    // Without the package path the description is not found, and the message says how.
    let out = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .args(["check", "examples/ur5_table.seq"])
        .env_remove("SECMPC_PACKAGE_PATH")
        .env_remove("ROS_PACKAGE_PATH")
        .output()
        .expect("secmpc check");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--package-path"), "{err}");
}
