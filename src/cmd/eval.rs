//! `secmpc eval FILE [--q ..] [--dof NAME=..]… [--object NAME=..]… [--phase K] [--json]`:
//! every frame's pose and every constraint's value, with Jacobians, at one configuration.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::dsl::ast::member_path;
use secmpc::dsl::diag::did_you_mean;
use secmpc::runtime::eval::{Evaluator, Kind, State, initial_dofs};
use secmpc::runtime::geom::matrix_to_quat;
use secmpc::runtime::program::{Pose, Program};
use serde_json::{Value, json};

/// Arguments of `secmpc eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A `.seq` file or a compiled `.json` program.
    pub file: PathBuf,
    /// Joint positions, comma-separated: all of them in configuration order, or some by name
    /// (`panda.joint1=0.3,hand."joint_3.0"=0.1`; the others keep the home pose).
    #[arg(long, allow_hyphen_values = true)]
    pub q: Option<String>,
    /// Joint velocities, comma-separated (default: zero).
    #[arg(long, allow_hyphen_values = true)]
    pub qdot: Option<String>,
    /// A DOF's value: `NAME=v` or `NAME=v1,v2,...` (default: its initial value).
    #[arg(long = "dof", allow_hyphen_values = true)]
    pub dofs: Vec<String>,
    /// An object's pose: `NAME=x,y,z` or `NAME=x,y,z,qw,qx,qy,qz` (default: as declared).
    #[arg(long = "object", allow_hyphen_values = true)]
    pub objects: Vec<String>,
    /// Only this phase (its index from 0, or its name); objects take its modes.
    #[arg(long)]
    pub phase: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Exit 0 on success, 1 on an error (a message on stderr).
pub fn run(args: &EvalArgs) -> ExitCode {
    match eval(args) {
        Ok(text) => {
            super::emit(&(text + "\n"));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

fn numbers(text: &str, what: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|s| {
            let v: f64 = s.trim().parse().map_err(|_| format!("{what}: `{s}` is not a number"))?;
            if v.is_finite() { Ok(v) } else { Err(format!("{what}: `{s}` is not finite")) }
        })
        .collect()
}

fn eval(args: &EvalArgs) -> Result<String, String> {
    let program = secmpc::compile_file(&args.file).map_err(|e| e.rendered.trim_end().to_string())?;
    let n = program.joints.len();
    let q = match &args.q {
        Some(text) if text.contains('=') => named_joints(&program, text)?,
        Some(text) => numbers(text, "--q")?,
        None => program.joints.iter().map(|j| j.home).collect(),
    };
    if q.len() != n {
        return Err(format!(
            "--q has {} values but the configuration has {n} joints ({})",
            q.len(),
            joint_names(&program)
        ));
    }
    let qdot = match &args.qdot {
        Some(text) => numbers(text, "--qdot")?,
        None => vec![0.0; n],
    };
    if qdot.len() != n {
        return Err(format!("--qdot has {} values but the configuration has {n} joints", qdot.len()));
    }
    let mut objects: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
    for spec in &args.objects {
        let (name, values) =
            spec.split_once('=').ok_or_else(|| format!("--object `{spec}`: expected NAME=x,y,z[,qw,qx,qy,qz]"))?;
        let o = program.objects.iter().position(|o| o.name == name).ok_or_else(|| {
            let names: Vec<&str> = program.objects.iter().map(|o| o.name.as_str()).collect();
            format!("--object: no object `{name}` (objects: {})", names.join(", "))
        })?;
        let v = numbers(values, "--object")?;
        objects[o] = match v.as_slice() {
            [x, y, z] => Pose { translation: [*x, *y, *z], rotation: objects[o].rotation },
            [x, y, z, w, qx, qy, qz] => {
                let norm = (w * w + qx * qx + qy * qy + qz * qz).sqrt();
                if !(norm > 1e-9) {
                    return Err(format!("--object `{name}`: the quaternion is zero"));
                }
                Pose { translation: [*x, *y, *z], rotation: [w / norm, qx / norm, qy / norm, qz / norm] }
            }
            _ => return Err(format!("--object `{name}`: expected 3 or 7 numbers, got {}", v.len())),
        };
    }
    let mut dofs = initial_dofs(&program, &objects).map_err(|e| e.to_string())?;
    let layout = program.dof_layout();
    for spec in &args.dofs {
        let (name, values) = spec.split_once('=').ok_or_else(|| format!("--dof `{spec}`: expected NAME=v[,v...]"))?;
        let i = program.dofs.iter().position(|d| d.name == name).ok_or_else(|| {
            let names: Vec<&str> = program.dofs.iter().map(|d| d.name.as_str()).collect();
            format!(
                "--dof: no dof `{name}` (dofs: {})",
                if names.is_empty() { "none".to_string() } else { names.join(", ") }
            )
        })?;
        let v = numbers(values, "--dof")?;
        let range = layout.range(i);
        if v.len() != range.len() {
            return Err(format!("--dof `{name}` has {} coordinates, got {}", range.len(), v.len()));
        }
        dofs[range].copy_from_slice(&v);
    }
    let phases: Vec<usize> = match &args.phase {
        None => (0..program.phases.len()).collect(),
        Some(p) => {
            let k = match p.parse::<usize>() {
                Ok(k) if k < program.phases.len() => k,
                Ok(k) => return Err(format!("--phase {k}: the program has {} phases", program.phases.len())),
                Err(_) => program.phases.iter().position(|ph| ph.name == *p).ok_or_else(|| {
                    let names: Vec<&str> = program.phases.iter().map(|ph| ph.name.as_str()).collect();
                    format!("--phase: no phase `{p}` (phases: {})", names.join(", "))
                })?,
            };
            vec![k]
        }
    };
    let mut ev = Evaluator::new(&program).map_err(|e| e.to_string())?;
    let state = State { q: &q, qdot: &qdot, dofs: &dofs, objects: &objects };
    ev.set_state(&state, phases.first().copied().filter(|_| args.phase.is_some())).map_err(|e| e.to_string())?;
    let m = ev.columns().len();
    let rows = |j: &[f64], r: usize, cols: usize| -> Vec<Vec<f64>> {
        (0..r).map(|k| j[k * m..k * m + cols].to_vec()).collect()
    };
    let mut frames = serde_json::Map::new();
    for (f, fr) in program.scene.frames.iter().enumerate() {
        let (p, r, jp, jw) = ev.frame(f);
        frames.insert(
            fr.name.clone(),
            json!({ "pos": [p.x, p.y, p.z], "quat": matrix_to_quat(r), "jac_pos": rows(jp, 3, n), "jac_rot": rows(jw, 3, n) }),
        );
    }
    let mut constraints = Vec::new();
    for &k in &phases {
        if args.phase.is_none() {
            ev.set_state(&state, Some(k)).map_err(|e| e.to_string())?;
        }
        let phase = &program.phases[k];
        for (kind, list, label) in
            [(Kind::Waypoint, &phase.waypoint, "waypoint"), (Kind::Running, &phase.running, "running")]
        {
            for (i, c) in list.iter().enumerate() {
                let Some((value, jac)) = ev.constraint(k, kind, i) else { continue };
                let dim = value.len();
                constraints.push(json!({
                    "phase": phase.name,
                    "kind": label,
                    "name": c.name,
                    "at": c.at.to_string(),
                    "text": c.text,
                    "value": value,
                    "jacobian": rows(jac, dim, m),
                }));
            }
        }
    }
    let out = json!({
        "joints": program.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>(),
        "mimics": program.mimics.iter().map(|m| json!({
            "name": m.name,
            "driver": program.joints[m.driver].name,
            "multiplier": m.multiplier,
            "offset": m.offset,
            "position": m.multiplier * q[m.driver] + m.offset,
        })).collect::<Vec<_>>(),
        "columns": ev.columns(),
        "frames": Value::Object(frames),
        "constraints": constraints,
    });
    if args.json {
        return Ok(serde_json::to_string_pretty(&out).unwrap_or_default());
    }
    Ok(human(&out))
}

/// Joint names as they are written: `hand."joint_3.0"`.
fn joint_names(p: &Program) -> String {
    p.joints.iter().map(|j| member_path(&j.name)).collect::<Vec<_>>().join(", ")
}

/// `NAME=v,NAME=v,...`: the home pose with the named joints set. A name is the joint's
/// (`hand.joint_3.0`) or as written in `.seq` (`hand."joint_3.0"`).
fn named_joints(p: &Program, text: &str) -> Result<Vec<f64>, String> {
    let mut q: Vec<f64> = p.joints.iter().map(|j| j.home).collect();
    for item in text.split(',') {
        let (name, value) =
            item.split_once('=').ok_or_else(|| format!("--q `{item}`: expected NAME=v (or only numbers, in order)"))?;
        let name = name.trim();
        let j = p.joints.iter().position(|j| j.name == name || member_path(&j.name) == name).ok_or_else(|| {
            let written: Vec<String> = p.joints.iter().map(|j| member_path(&j.name)).collect();
            match did_you_mean(name, written.iter().map(String::as_str)) {
                Some(s) => format!("--q: no joint `{name}`; did you mean `{s}`?"),
                None => format!("--q: no joint `{name}` (joints: {})", written.join(", ")),
            }
        })?;
        q[j] = numbers(value, "--q")?[0];
    }
    Ok(q)
}

/// A readable rendering of the JSON report.
fn human(out: &Value) -> String {
    let mut s = String::new();
    let fmt_row = |v: &Value| -> String {
        v.as_array()
            .map(|a| a.iter().map(|x| format!("{:>9.4}", x.as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(" "))
            .unwrap_or_default()
    };
    let _ = writeln!(
        s,
        "columns: {}",
        out["columns"]
            .as_array()
            .map(|c| c.iter().filter_map(Value::as_str).collect::<Vec<_>>().join(", "))
            .unwrap_or_default()
    );
    let _ = writeln!(s, "\nframes (position [m], quaternion w x y z; then ∂pos/∂q and the angular Jacobian):");
    if let Some(frames) = out["frames"].as_object() {
        for (name, f) in frames {
            let _ = writeln!(s, "  {name:<22} pos {}   quat {}", fmt_row(&f["pos"]), fmt_row(&f["quat"]));
            for key in ["jac_pos", "jac_rot"] {
                if let Some(rows) =
                    f[key].as_array().filter(|r| r.iter().any(|row| row.as_array().is_some_and(|a| !a.is_empty())))
                {
                    for (i, row) in rows.iter().enumerate() {
                        let tag = if i == 0 { key } else { "" };
                        let _ = writeln!(s, "      {tag:<8} {}", fmt_row(row));
                    }
                }
            }
        }
    }
    let _ = writeln!(s, "\nconstraints (value, then the Jacobian over the columns):");
    for c in out["constraints"].as_array().into_iter().flatten() {
        let _ = writeln!(
            s,
            "  [{}] {} {} `{}` at {}\n      value    {}",
            c["phase"].as_str().unwrap_or(""),
            c["kind"].as_str().unwrap_or(""),
            c["name"].as_str().unwrap_or(""),
            c["text"].as_str().unwrap_or(""),
            c["at"].as_str().unwrap_or(""),
            fmt_row(&c["value"])
        );
        for row in c["jacobian"].as_array().into_iter().flatten() {
            let _ = writeln!(s, "      jacobian {}", fmt_row(row));
        }
    }
    s
}
