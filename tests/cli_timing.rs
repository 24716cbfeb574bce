//! `secmpc timing`: good inputs (text and JSON, samples, limits) and every bad-input class
//! (exit code 1 with a one-line error on stderr, nothing on stdout, no panic).

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde_json::Value;

/// Writes `content` to a fresh temporary file.
fn file(content: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    let path = std::env::temp_dir().join(format!(
        "secmpc-cli-timing-{}-{}.json",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&path, content).expect("write a temporary file");
    path
}

fn run(content: &str, args: &[&str]) -> Output {
    let path = file(content);
    let out =
        Command::new(env!("CARGO_BIN_EXE_secmpc")).arg("timing").arg(&path).args(args).output().expect("run secmpc");
    let _ = std::fs::remove_file(&path);
    out
}

fn json(out: &Output) -> Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

const REST_TO_REST: &str = r#"{"x0": [1], "v0": [0], "waypoints": [[0]], "alpha": 0.25}"#;

#[test]
fn text_output_reports_the_closed_form_optimum() {
    let out = run(REST_TO_REST, &[]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf-8");
    for key in ["status", "iterations", "total", "tau", "v ", "v_K = 0", "solve_us"] {
        assert!(text.contains(key), "missing {key} in\n{text}");
    }
    assert!(text.contains("converged"));
    assert!(text.contains("1.732050808"), "τ* = √3:\n{text}");
}

#[test]
fn json_output_has_exactly_the_documented_keys() {
    let v = json(&run(REST_TO_REST, &["--json"]));
    let mut keys: Vec<&str> = v.as_object().expect("object").keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(keys, ["capped", "intercept", "iterations", "solve_us", "status", "tau", "total", "v"]);
    assert!(v["intercept"].is_null(), "a fixed first waypoint has no intercept");
    assert_eq!(v["status"], "converged");
    let tau = v["tau"][0].as_f64().expect("number");
    assert!((tau - 3f64.sqrt()).abs() < 1e-9);
    assert_eq!(v["v"].as_array().map(Vec::len), Some(0), "K − 1 = 0 interior velocities");
    assert!(v["solve_us"].as_f64().expect("number") > 0.0);
}

#[test]
fn samples_span_the_spline_from_start_to_end() {
    let problem = r#"{"x0": [0, 0], "v0": [0.5, 0], "waypoints": [[1, 0], [1, 1], [0, 1]],
                      "alpha": 1, "vmax": 1.5, "amax": [2, 3]}"#;
    let v = json(&run(problem, &["--json", "--samples", "11"]));
    assert_eq!(v["status"], "converged");
    assert_eq!(v["tau"].as_array().map(Vec::len), Some(3));
    assert_eq!(v["v"].as_array().map(Vec::len), Some(2));
    assert_eq!(v["v"][0].as_array().map(Vec::len), Some(2));
    let samples = v["samples"].as_array().expect("samples");
    assert_eq!(samples.len(), 11);
    let total = v["total"].as_f64().expect("number");
    let first = &samples[0];
    let last = &samples[10];
    assert_eq!(first["t"], 0.0);
    assert_eq!(first["x"], serde_json::json!([0.0, 0.0]));
    assert_eq!(first["xd"], serde_json::json!([0.5, 0.0]));
    assert!((last["t"].as_f64().expect("t") - total).abs() < 1e-12);
    for (got, want) in last["x"].as_array().expect("x").iter().zip([0.0, 1.0]) {
        assert!((got.as_f64().expect("number") - want).abs() < 1e-12);
    }
    for s in samples {
        for (j, limit) in [2.0, 3.0].into_iter().enumerate() {
            assert!(s["xd"][j].as_f64().expect("xd").abs() <= 1.5 * (1.0 + 1e-7));
            assert!(s["xdd"][j].as_f64().expect("xdd").abs() <= limit * (1.0 + 1e-7));
        }
    }
    // Text output lists the samples too.
    let out = run(problem, &["--samples", "3"]);
    let text = String::from_utf8(out.stdout).expect("utf-8");
    assert!(text.contains("samples"), "{text}");
}

#[test]
fn every_bad_input_class_exits_1_with_one_line() {
    let base = r#""x0": [0, 0], "v0": [0, 0], "waypoints": [[1, 1]]"#;
    let cases: Vec<(String, &str)> = vec![
        ("{\"x0\": [0".into(), "malformed JSON"),
        ("NaN".into(), "malformed JSON"),
        (format!("{{{base}, \"alpha\": 1e999}}"), "malformed JSON"),
        ("[]".into(), "object"),
        (r#"{"v0": [0], "waypoints": [[1]], "alpha": 1}"#.into(), "missing key `x0`"),
        (format!("{{{base}}}"), "missing key `alpha`"),
        (r#"{"x0": [0], "v0": [0], "waypoints": [], "alpha": 1}"#.into(), "at least one waypoint"),
        (r#"{"x0": [0, 0], "v0": [0, 0], "waypoints": [[1, 1], [2]], "alpha": 1}"#.into(), "waypoints[1]"),
        (r#"{"x0": [0, 0], "v0": [0], "waypoints": [[1, 1]], "alpha": 1}"#.into(), "`v0`"),
        (format!("{{{base}, \"alpha\": 0}}"), "`alpha` must be > 0"),
        (format!("{{{base}, \"alpha\": -2}}"), "`alpha` must be > 0"),
        (format!("{{{base}, \"alpha\": \"inf\"}}"), "must be a number"),
        (r#"{"x0": [0, null], "v0": [0, 0], "waypoints": [[1, 1]], "alpha": 1}"#.into(), "x0[1]"),
        (format!("{{{base}, \"alpha\": 1, \"vmax\": -1}}"), "`vmax` must be > 0"),
        (format!("{{{base}, \"alpha\": 1, \"amax\": [1, 0]}}"), "`amax[1]` must be > 0"),
        (format!("{{{base}, \"alpha\": 1, \"vmax\": [1, 2, 3]}}"), "`vmax` has 3 entries"),
        (format!("{{{base}, \"alpha\": 1, \"speed\": 1}}"), "unknown key"),
    ];
    for (content, expected) in &cases {
        let out = run(content, &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{content}: {stderr}");
        assert!(out.stdout.is_empty(), "{content}");
        assert!(stderr.starts_with("error: "), "{content}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{content}: {stderr}");
        assert!(stderr.contains(expected), "{content}: expected `{expected}` in {stderr}");
        assert!(!stderr.contains("panicked"));
    }
    // An unreadable file.
    let out = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .args(["timing", "/nonexistent/secmpc/problem.json"])
        .output()
        .expect("run secmpc");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.starts_with("error: ") && stderr.contains("cannot read"), "{stderr}");
}

#[test]
fn long_phases_get_their_optimum_and_a_binding_cap_is_reported() {
    // 100 m at α = 1 and 1 m at α = 10⁴ both want τ* = (36 α d²)^¼ ≈ 24.49 s: the default cap
    // (100 s) leaves them their optimum; an explicit 10 s cap binds and is reported.
    let optimum = (36.0f64 * 1e4).powf(0.25);
    for problem in [
        r#"{"x0": [0], "v0": [0], "waypoints": [[100]], "alpha": 1}"#,
        r#"{"x0": [0], "v0": [0], "waypoints": [[1]], "alpha": 10000}"#,
    ] {
        let v = json(&run(problem, &["--json"]));
        let tau = v["tau"][0].as_f64().expect("tau");
        assert!((tau - optimum).abs() < 1e-6, "{problem}: τ = {tau}, τ* = {optimum}");
        assert!(v["capped"].is_null(), "{problem}: {v}");
        let capped = problem.replace("}", r#", "tau_max": 10}"#);
        let v = json(&run(&capped, &["--json"]));
        assert!((v["tau"][0].as_f64().expect("tau") - 10.0).abs() < 1e-9, "{capped}: {v}");
        assert_eq!(v["capped"], 0, "{capped}: {v}");
        let text = String::from_utf8_lossy(&run(&capped, &[]).stdout).into_owned();
        assert!(text.contains("timed at tau_max"), "{text}");
    }
    let out = run(r#"{"x0": [0], "v0": [0], "waypoints": [[1]], "alpha": 1, "tau_max": -1}"#, &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`tau_max`"));
}
