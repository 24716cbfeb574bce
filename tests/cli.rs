//! The command-line interface: exit statuses, output formats, file handling.

use std::process::{Command, Output};

fn secmpc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_secmpc")).args(args).output().expect("the binary runs")
}

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("secmpc-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

#[test]
fn check_accepts_every_example() {
    let mut files: Vec<String> = std::fs::read_dir("examples")
        .expect("examples")
        .map(|e| e.expect("entry").path().display().to_string())
        .filter(|p| p.ends_with(".seq"))
        .collect();
    files.sort();
    let mut args = vec!["check"];
    args.extend(files.iter().map(String::as_str));
    // examples/ur5_*.seq read example-robot-data's UR5 (`pip install example-robot-data`).
    let robots = Command::new("python3").args(["tests/python/pin_fk.py", "robots"]).output().expect("python3");
    let robots = std::path::PathBuf::from(String::from_utf8_lossy(&robots.stdout).trim());
    let share = robots.parent().and_then(std::path::Path::parent).expect("the package's share folder");
    let o = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .args(&args)
        .env("SECMPC_PACKAGE_PATH", share)
        .output()
        .expect("runs");
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty());
}

#[test]
fn check_reports_structural_infeasibility_before_the_run() {
    // A constant waypoint that is false can never hold: an error, so `check` fails.
    let o = secmpc(&["check", "tests/diagnostics/never-holds.seq"]);
    assert_eq!(code(&o), 1);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error[never-holds]") && err.contains("never-holds.seq:7:14"), "{err}");
    // examples/reach.seq with t4 out of the Panda's reach: a warning, so `check` passes.
    let dir = temp_dir("reach");
    let far = dir.join("far.seq");
    let text = std::fs::read_to_string("examples/reach.seq")
        .expect("reach.seq")
        .replace("object t4 shape sphere(0.02) at (0.3, 0.3, 0.5)", "object t4 shape sphere(0.02) at (2.3, 0.3, 0.5)");
    std::fs::write(&far, text).expect("write");
    let o = secmpc(&["check", &far.display().to_string()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(code(&o), 0, "{err}");
    assert!(
        err.contains("warning[out-of-reach]: `t4` at (2.3, 0.3, 0.5) is 2.33 m from panda's base; the chain to panda.tcp reaches at most 1.09 m"),
        "{err}"
    );
    assert_eq!(err.matches("warning[out-of-reach]").count(), 1, "only t4 is out of reach: {err}");
    // `run` compiles through the same checks and prints the warning before it runs.
    let o = secmpc(&["run", &far.display().to_string(), "--duration", "0.1", "--quiet"]);
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("warning[out-of-reach]"), "{o:?}");
    let o = secmpc(&["run", "tests/diagnostics/never-holds.seq", "--duration", "0.1", "--quiet"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("error[never-holds]"), "{o:?}");
    assert!(o.stdout.is_empty(), "no run: {o:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn check_exit_status_distinguishes_errors_warnings_and_usage() {
    let o = secmpc(&["check", "tests/diagnostics/unknown-shape.seq"]);
    assert_eq!(code(&o), 1);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error[unknown-shape]") && err.contains("unknown-shape.seq:2:18"), "{err}");
    let o = secmpc(&["check", "tests/diagnostics/unused-dof.seq"]);
    assert_eq!(code(&o), 0, "warnings do not fail a check");
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning[unused-dof]"));
    assert_eq!(code(&secmpc(&["check"])), 2);
    assert_eq!(code(&secmpc(&["check", "--format", "xml", "examples/reach.seq"])), 2);
    assert_eq!(code(&secmpc(&["check", "does-not-exist.seq"])), 1);
}

#[test]
fn check_json_has_one_object_per_diagnostic() {
    let o = secmpc(&[
        "check",
        "--format",
        "json",
        "tests/diagnostics/macro-unknown-parameter.seq",
        "tests/diagnostics/unknown-shape.seq",
    ]);
    assert_eq!(code(&o), 1);
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON object per line"))
        .collect();
    assert_eq!(lines.len(), 2);
    for key in ["severity", "code", "message", "file", "line", "column", "end_line", "end_column"] {
        assert!(lines.iter().all(|l| l.get(key).is_some()), "missing {key}");
    }
    assert_eq!(lines[1]["code"], "unknown-shape");
    assert_eq!(
        (lines[1]["line"].as_u64(), lines[1]["column"].as_u64(), lines[1]["end_column"].as_u64()),
        (Some(2), Some(18), Some(21))
    );
}

#[test]
fn fmt_rewrites_and_check_reports() {
    let dir = temp_dir("fmt");
    let f = dir.join("messy.seq");
    std::fs::write(&f, "robot bot=point(1) home(1)\nskeleton{phase a{waypoint pos(bot.body).x==0}}\n").expect("write");
    let p = f.display().to_string();
    let o = secmpc(&["fmt", "--check", &p]);
    assert_eq!(code(&o), 1);
    assert!(String::from_utf8_lossy(&o.stderr).contains("would reformat"));
    assert_eq!(code(&secmpc(&["fmt", &p])), 0);
    assert_eq!(code(&secmpc(&["fmt", "--check", &p])), 0);
    let text = std::fs::read_to_string(&f).expect("read");
    assert!(text.contains("    waypoint pos(bot.body).x == 0\n"), "{text}");
    std::fs::write(&f, "skeleton {").expect("write");
    assert_eq!(code(&secmpc(&["fmt", &p])), 1, "a syntax error is reported, the file left alone");
    assert_eq!(std::fs::read_to_string(&f).expect("read"), "skeleton {");
}

#[test]
fn compile_emits_each_stage() {
    for emit in ["ast", "program"] {
        let o = secmpc(&["compile", "examples/push.seq", "--emit", emit]);
        assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
        let _: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    }
    let o = secmpc(&["compile", "examples/push.seq", "--emit", "typed"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("3 push.slide"));
    let o = secmpc(&["compile", "tests/diagnostics/unknown-shape.seq"]);
    assert_eq!(code(&o), 1);
    assert!(o.stdout.is_empty());
}

#[test]
fn compile_to_an_unwritable_path_fails_cleanly() {
    let o = secmpc(&["compile", "examples/reach.seq", "-o", "/nonexistent-dir/x.json"]);
    assert_eq!(code(&o), 1);
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
}

#[test]
fn compiled_program_of_point1d_matches_the_golden_file() {
    let o = secmpc(&["compile", "examples/point1d.seq"]);
    assert_eq!(code(&o), 0);
    let got = String::from_utf8_lossy(&o.stdout).to_string();
    let golden = "tests/golden/point1d.program.json";
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(golden, &got).expect("write golden");
    }
    let want = std::fs::read_to_string(golden).unwrap_or_default();
    assert_eq!(got, want, "run with UPDATE_GOLDEN=1 after a deliberate change");
    // And it loads back as a valid program.
    let dir = temp_dir("golden");
    let path = dir.join("p.json");
    std::fs::write(&path, &got).expect("write");
    assert!(secmpc::compile_file(&path).is_ok());
}

/// Links and joints whose names are no identifiers: `--q` names joints as written in `.seq`
/// (quoted) or as they are named in the URDF; frames keep the URDF link names.
#[test]
fn eval_names_joints_with_quotes_and_keeps_urdf_link_names() {
    let file = "tests/diagnostics/quoted-link-names.seq";
    let o = secmpc(&["eval", file, "--json", "--q", "hand.\"joint_3.0\"=0.5,hand.joint_11.0=0.25"]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(out["joints"], serde_json::json!(["hand.joint_3.0", "hand.joint_11.0"]));
    // `tip` is 1 cm along z of link_11.0_tip, which is turned 0.5 about z and 0.25 about y.
    let tip = &out["frames"]["tip"]["pos"];
    let (s, c) = 0.25_f64.sin_cos();
    let want = [0.01 * s * 0.5_f64.cos(), 0.01 * s * 0.5_f64.sin(), 0.05 + 0.01 * c];
    for k in 0..3 {
        assert!((tip[k].as_f64().unwrap_or(f64::NAN) - want[k]).abs() < 1e-12, "{tip} vs {want:?}");
    }
    assert!(out["frames"]["hand.link_11.0_tip"].is_object());
    let o = secmpc(&["eval", file, "--q", "hand.\"joint_3.1\"=0.5"]);
    assert_eq!(code(&o), 1);
    assert!(String::from_utf8_lossy(&o.stderr).contains("did you mean `hand.\"joint_3.0\"`?"));
}

#[test]
fn explain_prints_a_code_and_rejects_an_unknown_one() {
    let o = secmpc(&["explain", "unknown-name"]);
    assert_eq!(code(&o), 0);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.starts_with("unknown-name\n") && out.contains("Example:"), "{out}");
    let o = secmpc(&["explain", "error[no-shape]"]);
    assert_eq!(code(&o), 0, "{}", String::from_utf8_lossy(&o.stderr));
    let o = secmpc(&["explain", "no-such-code"]);
    assert_eq!(code(&o), 2);
    assert!(o.stdout.is_empty());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("`no-such-code` is not a diagnostic code") && err.contains("unknown-name"), "{err}");
    // Rendered diagnostics point at it.
    let o = secmpc(&["check", "tests/diagnostics/unknown-shape.seq"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("= note: run `secmpc explain unknown-shape`"));
}
