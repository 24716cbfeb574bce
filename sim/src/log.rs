//! MCAP logs of runs, readable by Foxglove and the official mcap tools.
//!
//! Channels (JSON messages with JSON-schema schemas; Foxglove recognises its well-known
//! schemas by name):
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | every frame's pose in `world` (true state) |
//! | `/scene` | `foxglove.SceneUpdate` | the collision shapes, attached to their frames |
//! | `/plan` | `foxglove.SceneUpdate` | the tool frame at the waypoints, along the timing spline and along the short path |
//! | `/secmpc/cycle` | `secmpc.Cycle` | phase, durations, DOFs, events, warnings, solver statistics; in the last cycle the run's outcome (success, or the reason: an object that fell, the phase given up on, the time limit) |
//! | `/secmpc/joints` | `secmpc.Joints` | measured and commanded joints |
//!
//! The file's metadata record `secmpc` holds the root file, the source hash and the format
//! version; attachments hold every source file and the compiled program. Messages are built in
//! the simulation loop (not inside the controller's cycle) and written by a separate thread.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use nalgebra::{Matrix3, Vector3};
use secmpc_runtime::geom::pose_parts;
use secmpc_runtime::kin::{FrameTable, Kinematics};
use secmpc_runtime::program::{Geometry, Op, Program};
use serde_json::{Value, json};

use crate::sim::CycleRecord;

const CHANNELS: [(&str, &str, &str); 5] = [
    ("/tf", "foxglove.FrameTransforms", include_str!("schemas/FrameTransforms.json")),
    ("/scene", "foxglove.SceneUpdate", include_str!("schemas/SceneUpdate.json")),
    ("/plan", "foxglove.SceneUpdate", include_str!("schemas/SceneUpdate.json")),
    ("/secmpc/cycle", "secmpc.Cycle", include_str!("schemas/Cycle.json")),
    ("/secmpc/joints", "secmpc.Joints", include_str!("schemas/Joints.json")),
];

/// A log that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("cannot write the log: {0}")]
    Io(#[from] std::io::Error),
    #[error("cannot write the log: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("the log writer stopped unexpectedly")]
    WriterGone,
}

enum Msg {
    Message { channel: usize, time_ns: u64, data: Vec<u8> },
    Finish,
}

/// Writes one run's MCAP file on a background thread.
#[derive(Debug)]
pub struct McapLogger {
    tx: Sender<Msg>,
    writer: Option<JoinHandle<Result<usize, LogError>>>,
    kin: Kinematics,
    table: FrameTable,
    tool: Option<usize>,
    scene_sent: bool,
    present: Vec<bool>,
}

/// The stamp `{sec, nsec}` of a time in seconds.
fn stamp(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn quat(r: &Matrix3<f64>) -> Value {
    let [w, x, y, z] = secmpc_runtime::geom::matrix_to_quat(r);
    json!({ "x": x, "y": y, "z": z, "w": w })
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({ "x": v.x, "y": v.y, "z": v.z })
}

fn pose(t: &Vector3<f64>, r: &Matrix3<f64>) -> Value {
    json!({ "position": vec3(t), "orientation": quat(r) })
}

/// The frame the plan is drawn for: the first moving frame whose position a waypoint
/// constraint of the first phase reads, else the robot's last frame.
fn tool_frame(program: &Program, kin: &Kinematics) -> Option<usize> {
    let moving = |f: usize| !kin.ancestor_joints(f).is_empty() && kin.object_of(f).is_none();
    program
        .phases
        .first()
        .into_iter()
        .flat_map(|p| &p.waypoint)
        .flat_map(|c| &c.graph.nodes)
        .find_map(|n| match n.op {
            Op::FramePos { frame } | Op::FramePose { frame } if moving(frame) => Some(frame),
            _ => None,
        })
        .or_else(|| (0..program.scene.frames.len()).rev().find(|&f| moving(f)))
}

impl McapLogger {
    /// Creates the file and writes the metadata and attachments: `sources` are the `.seq`
    /// files (name, text) the program was compiled from.
    ///
    /// # Errors
    /// The file cannot be created or written.
    pub fn create(path: &Path, program: &Program, sources: &[(String, String)]) -> Result<Self, LogError> {
        let file = BufWriter::new(File::create(path)?);
        let mut writer =
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)).profile("secmpc").create(file)?;
        let mut ids = Vec::new();
        for (topic, schema, text) in CHANNELS {
            let sid = writer.add_schema(schema, "jsonschema", text.as_bytes())?;
            ids.push(writer.add_channel(sid, topic, "json", &BTreeMap::new())?);
        }
        let mut meta = BTreeMap::new();
        meta.insert("root".to_string(), program.source.root.clone());
        meta.insert("hash".to_string(), program.source.hash.clone());
        meta.insert("format_version".to_string(), program.format_version.to_string());
        writer.write_metadata(&mcap::records::Metadata { name: "secmpc".into(), metadata: meta })?;
        for (name, text) in sources {
            writer.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.clone(),
                media_type: "text/plain".into(),
                data: std::borrow::Cow::Borrowed(text.as_bytes()),
            })?;
        }
        writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "program.json".into(),
            media_type: "application/json".into(),
            data: std::borrow::Cow::Owned(program.to_json().into_bytes()),
        })?;
        let (tx, rx) = channel();
        let handle = std::thread::spawn(move || write_loop(writer, rx, ids));
        let kin = Kinematics::new(program);
        let tool = tool_frame(program, &kin);
        Ok(Self {
            tx,
            writer: Some(handle),
            table: FrameTable::new(program.scene.frames.len(), 0),
            tool,
            scene_sent: false,
            present: vec![true; program.objects.len()],
            kin,
        })
    }

    fn send(&self, channel: usize, t: f64, v: &Value) -> Result<(), LogError> {
        let data = serde_json::to_vec(v).map_err(std::io::Error::other)?;
        self.tx
            .send(Msg::Message { channel, time_ns: (t.max(0.0) * 1e9).round() as u64, data })
            .map_err(|_| LogError::WriterGone)
    }

    /// Logs one cycle.
    ///
    /// # Errors
    /// The writer thread has stopped (its error is returned by [`McapLogger::finish`]).
    pub fn record(&mut self, r: &CycleRecord<'_>) -> Result<(), LogError> {
        let (program, plant, cmd) = (r.program, r.plant, r.command);
        let t = cmd.time;
        let (q, qdot) = plant.joints();
        self.kin.update_robot(q, &mut self.table);
        for (o, p) in plant.object_poses().iter().enumerate() {
            self.kin.set_object_pose(o, p, &mut self.table);
        }
        let transforms: Vec<Value> = program
            .scene
            .frames
            .iter()
            .enumerate()
            .skip(1)
            .map(|(f, fr)| {
                let (p, rot) = (self.table.pos(f), self.table.rot(f));
                json!({ "timestamp": stamp(t), "parent_frame_id": "world", "child_frame_id": fr.name, "translation": vec3(p), "rotation": quat(rot) })
            })
            .collect();
        self.send(0, t, &json!({ "transforms": transforms }))?;
        let presence: Vec<bool> = (0..program.objects.len()).map(|o| !plant.is_removed(o)).collect();
        if !self.scene_sent || presence != self.present {
            self.send(1, t, &scene(program, &presence, t))?;
            self.scene_sent = true;
            self.present = presence;
        }
        let plan = self.plan(program, cmd, t);
        self.send(2, t, &plan)?;
        let solve = |s: Option<secmpc_runtime::nlp::SolveStats>| {
            s.map(|s| json!({ "status": s.status.as_str(), "iterations": s.iterations, "violation": s.max_violation, "cost": s.cost, "time_us": s.time.as_secs_f64() * 1e6 }))
        };
        let events: Vec<&str> = cmd.events.iter().map(|e| e.get(program).map_or("?", |ev| ev.kind.name())).collect();
        let warnings: Vec<String> = cmd.warnings.iter().map(|w| w.describe(program)).collect();
        self.send(
            3,
            t,
            &json!({
                "time": t,
                "phase": cmd.phase,
                "phase_name": program.phases[cmd.phase].name,
                "phase_index": cmd.phase_index,
                "done": cmd.done,
                "holding": cmd.holding,
                "time_to_go": cmd.time_to_go,
                "tau": cmd.durations,
                "dofs": cmd.dofs,
                "events": events,
                "warnings": warnings,
                "progressed": cmd.progressed,
                "backtracks": cmd.backtracks,
                "retargets": cmd.retargets,
                "cycle_us": cmd.stats.time.as_secs_f64() * 1e6,
                "waypoints": solve(cmd.stats.waypoints),
                "timing": solve(cmd.stats.timing),
                "short_path": solve(cmd.stats.short_path),
                "outcome": r.finished.then(|| json!({ "success": r.summary.success, "reason": r.summary.reason })),
            }),
        )?;
        let names: Vec<&str> = program.joints.iter().map(|j| j.name.as_str()).collect();
        let reference = cmd.path.positions.get(..q.len()).unwrap_or(&[]);
        self.send(4, t, &json!({ "names": names, "position": q, "velocity": qdot, "reference": reference }))
    }

    /// The tool frame at the waypoints, along the timing spline, and along the short path.
    fn plan(&mut self, program: &Program, cmd: &secmpc_runtime::controller::Command, t: f64) -> Value {
        let Some(tool) = self.tool else { return json!({ "deletions": [], "entities": [] }) };
        let n = program.joints.len();
        let kin = &self.kin;
        let point = |q: &[f64], table: &mut FrameTable| -> Value {
            kin.update_robot(q, table);
            vec3(table.pos(tool))
        };
        let mut scratch = FrameTable::new(program.scene.frames.len(), 0);
        let waypoints: Vec<Value> = cmd.waypoints.chunks(n).map(|q| point(q, &mut scratch)).collect();
        let short: Vec<Value> = cmd.path.positions.chunks(n).map(|q| point(q, &mut scratch)).collect();
        // The reference the controller tracks, from now to its end.
        let mut spline_points = Vec::new();
        let reference = &cmd.reference;
        if reference.spline.dim() == n && reference.spline.pieces() > 0 {
            let (from, to) = (t, (reference.start + reference.spline.end_time()).max(t));
            let (mut x, mut xd, mut xdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            for k in 0..=40 {
                if reference.eval(from + (to - from) * f64::from(k) / 40.0, &mut x, &mut xd, &mut xdd).is_ok() {
                    spline_points.push(point(&x, &mut scratch));
                }
            }
        }
        let identity = pose(&Vector3::zeros(), &Matrix3::identity());
        let line = |points: Vec<Value>, color: Value, thickness: f64| json!({ "type": 0, "pose": identity, "thickness": thickness, "scale_invariant": false, "points": points, "color": color, "colors": [], "indices": [] });
        let spheres: Vec<Value> = waypoints
            .iter()
            .map(|p| json!({ "pose": { "position": p, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1} }, "size": {"x": 0.03, "y": 0.03, "z": 0.03}, "color": {"r": 1.0, "g": 0.6, "b": 0.0, "a": 0.9} }))
            .collect();
        let entity = |id: &str, spheres: Vec<Value>, lines: Vec<Value>| {
            json!({ "timestamp": stamp(t), "frame_id": "world", "id": id, "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false,
                    "metadata": [], "arrows": [], "cubes": [], "spheres": spheres, "cylinders": [], "lines": lines, "triangles": [], "texts": [], "models": [] })
        };
        json!({ "deletions": [], "entities": [
            entity("waypoints", spheres, vec![]),
            entity("timing spline", vec![], vec![line(spline_points, json!({"r": 0.2, "g": 0.5, "b": 1.0, "a": 0.9}), 0.006)]),
            entity("short path", vec![], vec![line(short, json!({"r": 0.1, "g": 0.9, "b": 0.3, "a": 1.0}), 0.01)]),
        ]})
    }

    /// Flushes and closes the file; returns the number of messages written.
    ///
    /// # Errors
    /// A write error of the background thread.
    pub fn finish(mut self) -> Result<usize, LogError> {
        let _ = self.tx.send(Msg::Finish);
        match self.writer.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            _ => Err(LogError::WriterGone),
        }
    }
}

/// The collision shapes of every frame, attached to their frames (removed objects left out).
fn scene(program: &Program, present: &[bool], t: f64) -> Value {
    let entities: Vec<Value> = program
        .scene
        .frames
        .iter()
        .filter(|f| !f.shapes.is_empty() && f.object.is_none_or(|o| present[o]))
        .map(|f| {
            let color = if f.object.is_some() { json!({"r": 0.85, "g": 0.25, "b": 0.2, "a": 1.0}) } else if f.joint.is_some() || f.parent.is_some_and(|p| p > 0) {
                json!({"r": 0.75, "g": 0.75, "b": 0.8, "a": 1.0})
            } else {
                json!({"r": 0.55, "g": 0.45, "b": 0.35, "a": 1.0})
            };
            let (mut cubes, mut spheres, mut cylinders, mut triangles) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for s in &f.shapes {
                let (st, sr) = pose_parts(&s.origin);
                let prim = |center: Vector3<f64>, size: Vector3<f64>| json!({ "pose": pose(&center, &sr), "size": vec3(&size), "color": color, "bottom_scale": 1.0, "top_scale": 1.0 });
                match s.geometry {
                    Geometry::Convex { ref vertices } => triangles.push(json!({ "pose": pose(&st, &sr), "points": hull_triangles(vertices), "color": color, "colors": [], "indices": [] })),
                    Geometry::Box { half_extents: h } => cubes.push(prim(st, Vector3::from(h) * 2.0)),
                    Geometry::Sphere { radius } => spheres.push(prim(st, Vector3::repeat(2.0 * radius))),
                    Geometry::Cylinder { radius, half_length } => cylinders.push(prim(st, Vector3::new(2.0 * radius, 2.0 * radius, 2.0 * half_length))),
                    Geometry::Capsule { radius, half_length } => {
                        cylinders.push(prim(st, Vector3::new(2.0 * radius, 2.0 * radius, 2.0 * half_length)));
                        for sign in [-1.0, 1.0] {
                            spheres.push(prim(st + sr * Vector3::new(0.0, 0.0, sign * half_length), Vector3::repeat(2.0 * radius)));
                        }
                    }
                }
            }
            json!({ "timestamp": stamp(t), "frame_id": f.name, "id": f.name, "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": true,
                    "metadata": [], "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": cylinders, "lines": [], "triangles": triangles, "texts": [], "models": [] })
        })
        .collect();
    json!({ "deletions": [{ "timestamp": stamp(t), "type": 1, "id": "" }], "entities": entities })
}

/// The faces of a convex polytope's hull as a triangle list (three points per face), for
/// Foxglove's `TriangleListPrimitive`; none if the points span no volume.
fn hull_triangles(vertices: &[[f64; 3]]) -> Vec<Value> {
    let points: Vec<_> = vertices.iter().map(|v| rapier3d_f64::math::Vector::new(v[0], v[1], v[2])).collect();
    let Ok((points, faces)) = rapier3d_f64::parry::transformation::try_convex_hull(&points) else { return Vec::new() };
    faces
        .iter()
        .flatten()
        .map(|&i| {
            let p = points[i as usize];
            json!({ "x": p.x, "y": p.y, "z": p.z })
        })
        .collect()
}

fn write_loop(mut writer: mcap::Writer<BufWriter<File>>, rx: Receiver<Msg>, ids: Vec<u16>) -> Result<usize, LogError> {
    let mut count = 0;
    let mut sequence = vec![0u32; ids.len()];
    while let Ok(msg) = rx.recv() {
        match msg {
            Msg::Message { channel, time_ns, data } => {
                sequence[channel] += 1;
                let header = mcap::records::MessageHeader {
                    channel_id: ids[channel],
                    sequence: sequence[channel],
                    log_time: time_ns,
                    publish_time: time_ns,
                };
                writer.write_to_known_channel(&header, &data)?;
                count += 1;
            }
            Msg::Finish => break,
        }
    }
    writer.finish()?;
    Ok(count)
}
