//! Golden tests of the diagnostics: every `tests/diagnostics/*.seq` whose first line is
//! `// expect: CODE` must produce a diagnostic with that code, and its rendering must equal the
//! `.stderr` file beside it. Run with `UPDATE_GOLDEN=1` to rewrite the goldens after a
//! deliberate change (then review the diff).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn cases() -> Vec<(PathBuf, Option<String>)> {
    let mut out = Vec::new();
    let dir = Path::new("tests/diagnostics");
    let mut entries: Vec<PathBuf> =
        std::fs::read_dir(dir).expect("tests/diagnostics exists").map(|e| e.expect("entry").path()).collect();
    entries.sort();
    for p in entries {
        if p.extension().is_none_or(|e| e != "seq") {
            continue;
        }
        let text = String::from_utf8_lossy(&std::fs::read(&p).expect("readable")).into_owned();
        let Some(expect) = text.lines().next().and_then(|l| l.strip_prefix("// expect: ")) else { continue };
        let code = (expect != "nothing").then(|| expect.trim().to_string());
        out.push((p, code));
    }
    out
}

#[test]
fn every_malformed_program_gets_its_diagnostic_and_the_rendering_is_stable() {
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    let mut failures = Vec::new();
    let cases = cases();
    assert!(cases.len() >= 30, "at least 30 golden cases, found {}", cases.len());
    for (path, code) in &cases {
        let c = secmpc::compile(path);
        let codes: Vec<&str> = c.diagnostics.iter().map(|d| d.code).collect();
        match code {
            Some(code) if !codes.contains(&code.as_str()) => {
                failures.push(format!("{}: expected `{code}`, got {codes:?}", path.display()));
            }
            None if !c.diagnostics.is_empty() => {
                failures.push(format!("{}: expected no diagnostics, got {codes:?}", path.display()))
            }
            _ => {}
        }
        let rendered = secmpc::dsl::Renderer::plain().render_all(&c.sources, &c.diagnostics);
        let golden = path.with_extension("stderr");
        if update {
            std::fs::write(&golden, &rendered).expect("write golden");
        } else {
            let want = std::fs::read_to_string(&golden).unwrap_or_default();
            if want != rendered {
                failures.push(format!(
                    "{}: rendering differs from {}:\n--- want\n{want}\n--- got\n{rendered}",
                    path.display(),
                    golden.display()
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// The codes the front end can emit: the string literals `Diagnostic::error` and
/// `Diagnostic::warning` are called with under `dsl/src` and `compiler/src`.
fn emitted_codes() -> BTreeSet<String> {
    let mut emitted = BTreeSet::new();
    for dir in ["dsl/src", "compiler/src"] {
        for e in std::fs::read_dir(dir).expect("source dir") {
            let text = std::fs::read_to_string(e.expect("entry").path()).expect("source");
            for marker in ["Diagnostic::error(", "Diagnostic::warning("] {
                for (i, _) in text.match_indices(marker) {
                    let rest = text[i + marker.len()..].trim_start();
                    if let Some(code) = rest.strip_prefix('"').and_then(|r| r.split('"').next()) {
                        emitted.insert(code.to_string());
                    }
                }
            }
        }
    }
    emitted
}

/// Every diagnostic code the front end can emit has a golden case.
#[test]
fn every_diagnostic_code_is_covered() {
    let mut emitted = emitted_codes();
    emitted.remove("internal");
    let covered: BTreeSet<String> = cases().into_iter().filter_map(|(_, c)| c).collect();
    let missing: Vec<&String> = emitted.difference(&covered).collect();
    assert!(emitted.len() > 40, "found only {} codes; is the scan broken?", emitted.len());
    assert!(missing.is_empty(), "diagnostic codes without a golden case: {missing:?}");
}

/// Every code has an explanation for `secmpc explain`, and every explanation is of a code.
#[test]
fn every_diagnostic_code_is_explained() {
    let emitted = emitted_codes();
    let explained: BTreeSet<String> = secmpc::dsl::explain::EXPLANATIONS.iter().map(|e| e.code.to_string()).collect();
    assert!(emitted.len() > 40, "found only {} codes; is the scan broken?", emitted.len());
    let missing: Vec<&String> = emitted.difference(&explained).collect();
    assert!(missing.is_empty(), "codes without an explanation: {missing:?}");
    let stale: Vec<&String> = explained.difference(&emitted).collect();
    assert!(stale.is_empty(), "explanations of codes nothing emits: {stale:?}");
}

/// `out-of-reach` never fires on a point the robot does reach: the tool frames of the Panda and
/// of a point robot carrying an offset frame, at seeded random configurations within the joint
/// limits, become waypoint targets, and none is reported; a point just beyond each chain's
/// reach is (the negative control).
#[test]
fn out_of_reach_never_fires_on_a_point_the_robot_reaches() {
    use rand::{RngExt, SeedableRng};
    use secmpc::runtime::eval::{Evaluator, State};
    let robots = [
        ("robot panda = urdf(\"std/robots/panda.urdf\")", "panda.tcp", "(0, 1.2, 0.333)"),
        (
            "robot bot = point(3) at (1, 2, 0.3) limits [-0.5, 0.8]\nframe tip on bot.body at (0.1, 0.2, 0.3)",
            "tip",
            "(1, 2, 3.2)",
        ),
    ];
    let mut rng = rand::rngs::StdRng::seed_from_u64(17);
    for (robot, tool, beyond) in robots {
        let compile = |phases: &str| {
            let text = format!("{robot}\nskeleton {{\n{phases}}}\n");
            secmpc::compiler::compile(
                Path::new("reach.seq"),
                &secmpc::loader().with_file("reach.seq", text.into_bytes()),
            )
        };
        let phase = |k: usize, p: &str| format!("  phase p{k} {{ waypoint pos({tool}) == {p} }}\n");
        let base = compile(&phase(0, "(0.3, 0, 0.5)"));
        let program = base.program.as_ref().unwrap_or_else(|| panic!("{:?}", base.diagnostics));
        let frame = program.scene.frames.iter().position(|f| f.name == tool).expect("the tool frame");
        let mut eval = Evaluator::new(program).expect("evaluator");
        let mut phases = String::new();
        for k in 0..300 {
            let q: Vec<f64> = program.joints.iter().map(|j| rng.random_range(j.lower..=j.upper)).collect();
            eval.set_state(&State { q: &q, qdot: &[], dofs: &[], objects: &[] }, None).expect("state");
            let p = eval.frame(frame).0;
            phases += &phase(k, &format!("({:?}, {:?}, {:?})", p.x, p.y, p.z));
        }
        let reached = compile(&phases);
        let codes: Vec<&str> = reached.diagnostics.iter().map(|d| d.code).collect();
        assert!(codes.is_empty(), "{tool}: {codes:?}");
        phases += &phase(300, beyond);
        let codes: Vec<&str> = compile(&phases).diagnostics.iter().map(|d| d.code).collect();
        assert_eq!(codes, ["out-of-reach"], "{tool} at {beyond}");
    }
}
