//! Evaluating a program at one state: every frame's pose and every constraint's value, with
//! exact Jacobians. This is `secmpc eval`, and the phase checks of the controller on the
//! measured state.
//!
//! The local columns are `[q (joints) | q̇ (if any constraint reads velocities) | DOF
//! coordinates | slide variables (dx, dy, ψ) of every object that slides in some phase]`.
//! Objects follow the modes in force at the phase being evaluated: an attached object moves
//! with its frame (its relative pose is where it is now), a sliding one gets its slide
//! variables (at zero: where it is now), others stay at their given poses.

use nalgebra::{Matrix3, Vector3};

use crate::distance::Shapes;
use crate::feature::{EvalContext, Tape, TapeError, TapeWork};
use crate::geom::{pose_parts, pose_vector, relative_pose};
use crate::kin::{FrameTable, Kinematics, ObjectSource, Scope};
use crate::program::{Constraint, DofLayout, Mode, ModeTimeline, Pose, Program, mode_timeline};

/// A constraint prepared for evaluation.
#[derive(Debug, Clone)]
struct Prepared {
    tape: Tape,
    work: TapeWork,
}

/// Which constraint list of a phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Waypoint,
    Running,
}

/// One constraint of the program: entry `index` of the `kind` list of program phase `phase`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConstraintRef {
    pub phase: usize,
    pub kind: Kind,
    pub index: usize,
}

impl ConstraintRef {
    /// The constraint in `program` (`None` if the reference does not fit it).
    pub fn get<'a>(&self, program: &'a Program) -> Option<&'a Constraint> {
        let phase = program.phases.get(self.phase)?;
        match self.kind {
            Kind::Waypoint => phase.waypoint.get(self.index),
            Kind::Running => phase.running.get(self.index),
        }
    }

    /// "`name` (text) at file:line" of the constraint, for messages.
    pub fn describe(&self, program: &Program) -> String {
        self.get(program).map_or_else(|| "?".to_string(), |c| format!("`{}` ({}) at {}", c.name, c.text, c.at))
    }
}

/// Evaluates a program's frames and constraints at given states.
#[derive(Debug, Clone)]
pub struct Evaluator {
    kin: Kinematics,
    shapes: Shapes,
    table: FrameTable,
    columns: Vec<String>,
    qdot_column: Option<usize>,
    dof_layout: DofLayout,
    dof_columns: Vec<Option<usize>>,
    slide_column: Vec<Option<usize>>,
    /// The mode of every object at every phase (`None`: at its given pose).
    modes: ModeTimeline,
    /// The frames and objects each phase's constraints read.
    reads: Vec<Scope>,
    waypoint: Vec<Vec<Prepared>>,
    running: Vec<Vec<Prepared>>,
    dofs: Vec<f64>,
    qdot: Vec<f64>,
    n_joints: usize,
}

/// A state to evaluate at.
#[derive(Debug, Clone, Copy)]
pub struct State<'a> {
    /// Joint positions (program order).
    pub q: &'a [f64],
    /// Joint velocities (may be empty: zero).
    pub qdot: &'a [f64],
    /// DOF coordinates, concatenated in program order.
    pub dofs: &'a [f64],
    /// The pose of every object.
    pub objects: &'a [Pose],
}

/// A state of the wrong size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StateError {
    #[error("expected {expected} {what}, got {got}")]
    Dimension { what: &'static str, expected: usize, got: usize },
    #[error("{what} contains a value that is not finite")]
    NotFinite { what: &'static str },
    #[error(transparent)]
    Graph(#[from] TapeError),
}

impl Evaluator {
    /// Prepares a (valid) program.
    ///
    /// # Errors
    /// A graph the evaluator cannot run.
    pub fn new(program: &Program) -> Result<Self, StateError> {
        let n = program.joints.len();
        let uses_velocity =
            program.phases.iter().flat_map(|p| p.waypoint.iter().chain(&p.running)).any(|c| c.graph.reads_velocity());
        let mut columns: Vec<String> = program.joints.iter().map(|j| j.name.clone()).collect();
        let qdot_column = uses_velocity.then(|| {
            columns.extend(program.joints.iter().map(|j| format!("d/dt {}", j.name)));
            n
        });
        let dof_layout = program.dof_layout();
        let mut dof_columns = Vec::new();
        for d in &program.dofs {
            dof_columns.push(Some(columns.len()));
            let suffix: &[&str] = match d.kind.dim() {
                1 => &[""],
                2 => &[".x", ".y"],
                3 => &[".x", ".y", ".z"],
                _ => &[".x", ".y", ".z", ".rx", ".ry", ".rz"],
            };
            columns.extend(suffix.iter().map(|s| format!("{}{s}", d.name)));
        }
        let modes = mode_timeline(
            program.objects.len(),
            program.phases.iter().map(|p| p.modes.iter().map(|m| (m.object, m.mode))),
        );
        // An object slides at some phase if some phase switches it to sliding.
        let mut slides = vec![false; program.objects.len()];
        for m in program.phases.iter().flat_map(|p| &p.modes) {
            if let (Some(s), Mode::Sliding { .. }) = (slides.get_mut(m.object), m.mode) {
                *s = true;
            }
        }
        let mut slide_column = vec![None; program.objects.len()];
        for (o, sc) in slide_column.iter_mut().enumerate() {
            if slides[o] {
                *sc = Some(columns.len());
                let name = &program.objects[o].name;
                columns.extend([format!("{name}.slide.x"), format!("{name}.slide.y"), format!("{name}.slide.yaw")]);
            }
        }
        let m = columns.len();
        let kin = Kinematics::new(program);
        let prepare = |c: &crate::program::Constraint| -> Result<Prepared, StateError> {
            let tape = Tape::new(&c.graph, &program.dofs, kin.scope())?;
            let work = tape.work(m, n);
            Ok(Prepared { tape, work })
        };
        let mut waypoint = Vec::new();
        let mut running = Vec::new();
        for p in &program.phases {
            waypoint.push(p.waypoint.iter().map(prepare).collect::<Result<Vec<_>, _>>()?);
            running.push(p.running.iter().map(prepare).collect::<Result<Vec<_>, _>>()?);
        }
        let reads = program
            .phases
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let graphs = p.waypoint.iter().chain(&p.running).flat_map(|c| c.graph.frames());
                Scope::new(program, graphs, |o, out| match modes.get(k, o).mode {
                    Some(Mode::Attached { frame }) => out.push(frame),
                    Some(Mode::Sliding { surface: Some(s) }) => out.push(s),
                    _ => {}
                })
            })
            .collect();
        Ok(Self {
            kin,
            reads,
            shapes: Shapes::new(program),
            table: FrameTable::new(program.scene.frames.len(), m),
            columns,
            qdot_column,
            dof_layout,
            dof_columns,
            slide_column,
            modes,
            waypoint,
            running,
            dofs: vec![0.0; program.dof_layout().len()],
            qdot: vec![0.0; n],
            n_joints: n,
        })
    }

    /// Names of the local columns of every Jacobian.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Number of robot joints (the first columns).
    pub fn joints(&self) -> usize {
        self.n_joints
    }

    /// Computes every frame at `state`, with the objects in the modes of `phase` (none: all at
    /// their given poses).
    ///
    /// # Errors
    /// Wrong dimensions or non-finite values; the evaluator is unchanged then.
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_state(&mut self, state: &State<'_>, phase: Option<usize>) -> Result<(), StateError> {
        self.check(state, 0..state.objects.len())?;
        self.load(state);
        self.kin.update_robot(state.q, &mut self.table);
        for o in 0..state.objects.len() {
            self.place(o, state, phase);
        }
        Ok(())
    }

    /// [`Evaluator::set_state`] for value checks of phase `phase`'s constraints
    /// ([`Evaluator::constraint_value`], [`Evaluator::worst_violation`]): only what they read
    /// (their frames, their ancestors and the objects among them), so its cost does not grow
    /// with the scene, and only the poses — the Jacobians are computed only when a constraint
    /// of the program reads a velocity (its value needs them). Afterwards the phase's
    /// constraints' values are those after `set_state`; other frames, and every Jacobian,
    /// keep their last values. Only the poses of the objects read are checked.
    ///
    /// # Errors
    /// As [`Evaluator::set_state`].
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_phase_poses(&mut self, state: &State<'_>, phase: usize) -> Result<(), StateError> {
        let Some(reads) = self.reads.get_mut(phase).map(std::mem::take) else { return self.check(state, 0..0) };
        let checked = self.check(state, reads.objects().iter().copied());
        if checked.is_ok() {
            self.load(state);
            // The evaluator's kinematics cover the whole scene: local indices are the program's.
            let frames = reads.frames().iter().copied();
            if self.qdot_column.is_some() {
                self.kin.update_robot_frames(state.q, frames, &mut self.table);
            } else {
                self.kin.update_robot_frame_poses(state.q, frames, &mut self.table);
            }
            for &o in reads.objects() {
                self.place(o, state, Some(phase));
            }
        }
        self.reads[phase] = reads;
        checked
    }

    /// The most violated of phase `phase`'s constraints of `kind` at `state`
    /// ([`Evaluator::set_phase_poses`], then [`Evaluator::worst_violation`]): the controller's
    /// checks.
    ///
    /// # Errors
    /// As [`Evaluator::set_state`].
    ///
    /// # Real-time
    /// No allocation (barring deep shape penetration, see `distance`).
    pub fn phase_violation(
        &mut self,
        program: &Program,
        state: &State<'_>,
        phase: usize,
        kind: Kind,
    ) -> Result<Violation, StateError> {
        self.set_phase_poses(state, phase)?;
        Ok(self.worst_violation(program, phase, kind))
    }

    /// Checks a state's dimensions and values, of the objects `read` only.
    fn check(&self, state: &State<'_>, mut read: impl Iterator<Item = usize>) -> Result<(), StateError> {
        check("joint positions", state.q, self.n_joints)?;
        if !state.qdot.is_empty() {
            check("joint velocities", state.qdot, self.n_joints)?;
        }
        check("dof coordinates", state.dofs, self.dofs.len())?;
        if state.objects.len() != self.slide_column.len() {
            return Err(StateError::Dimension {
                what: "object poses",
                expected: self.slide_column.len(),
                got: state.objects.len(),
            });
        }
        let finite = |p: &Pose| p.translation.iter().chain(&p.rotation).all(|v| v.is_finite());
        if read.any(|o| !finite(&state.objects[o])) {
            return Err(StateError::NotFinite { what: "object poses" });
        }
        Ok(())
    }

    /// Takes a checked state's joint velocities and DOFs.
    fn load(&mut self, state: &State<'_>) {
        self.dofs.copy_from_slice(state.dofs);
        self.qdot.fill(0.0);
        if !state.qdot.is_empty() {
            self.qdot.copy_from_slice(state.qdot);
        }
    }

    /// Places object `o` (of a checked state) in its mode at `phase`.
    fn place(&mut self, o: usize, state: &State<'_>, phase: Option<usize>) {
        let (t, r) = pose_parts(&state.objects[o]);
        let mode = phase.and_then(|k| self.modes.get(k, o).mode);
        let source = match mode {
            Some(Mode::Attached { frame }) => {
                // The relative pose that puts the object where it is.
                let rel = relative_pose(self.table.pos(frame), self.table.rot(frame), &t, &r);
                ObjectSource::Attached { frame, rel, col: None }
            }
            Some(Mode::Sliding { surface }) => {
                let surface = surface.map_or_else(Matrix3::identity, |s| *self.table.rot(s));
                let start = pose_vector(&t, &r);
                ObjectSource::Sliding { start, start_col: None, surface, d: [0.0; 3], col: self.slide_column[o] }
            }
            _ => ObjectSource::Fixed { t, r },
        };
        self.kin.place_object(o, &source, &mut self.table);
    }

    /// World position, orientation and Jacobians (3 × columns, row-major) of a frame.
    pub fn frame(&self, f: usize) -> (&Vector3<f64>, &Matrix3<f64>, &[f64], &[f64]) {
        (self.table.pos(f), self.table.rot(f), self.table.jac_p(f), self.table.jac_w(f))
    }

    /// Evaluates one constraint of a phase at the state last set with
    /// [`Evaluator::set_state`]: its value (the residual, unscaled) and Jacobian (rows ×
    /// columns, row-major).
    ///
    /// # Real-time
    /// No allocation (barring deep shape penetration, see `distance`).
    pub fn constraint(&mut self, phase: usize, kind: Kind, index: usize) -> Option<(&[f64], &[f64])> {
        let p = self.run(phase, kind, index, true)?;
        Some((p.tape.value(&p.work), p.tape.jacobian(&p.work)))
    }

    /// [`Evaluator::constraint`]'s value only, at the state last set with
    /// [`Evaluator::set_state`] or [`Evaluator::set_phase_poses`].
    ///
    /// # Real-time
    /// No allocation (barring deep shape penetration, see `distance`).
    pub fn constraint_value(&mut self, phase: usize, kind: Kind, index: usize) -> Option<&[f64]> {
        let p = self.run(phase, kind, index, false)?;
        Some(p.tape.value(&p.work))
    }

    /// Evaluates a constraint's tape, with its Jacobian if `jacobian`.
    fn run(&mut self, phase: usize, kind: Kind, index: usize, jacobian: bool) -> Option<&Prepared> {
        let list = match kind {
            Kind::Waypoint => self.waypoint.get_mut(phase)?,
            Kind::Running => self.running.get_mut(phase)?,
        };
        let p = list.get_mut(index)?;
        let ctx = EvalContext {
            kin: &self.kin,
            frames: &self.table,
            dofs: &self.dofs,
            dof_offsets: self.dof_layout.offsets(),
            dof_columns: &self.dof_columns,
            qdot: &self.qdot,
            qdot_column: self.qdot_column,
            shapes: &self.shapes,
        };
        if jacobian {
            p.tape.eval(&ctx, &mut p.work);
        } else {
            p.tape.eval_values(&ctx, &mut p.work);
        }
        Some(p)
    }

    /// Number of constraints of a phase of the given kind.
    pub fn count(&self, phase: usize, kind: Kind) -> usize {
        match kind {
            Kind::Waypoint => self.waypoint.get(phase).map_or(0, Vec::len),
            Kind::Running => self.running.get(phase).map_or(0, Vec::len),
        }
    }

    /// The most violated of a phase's waypoint or running constraints at the state last set
    /// (`program` is the one this evaluator was built for). A constraint's violation is
    /// `max |h|` for an equality and `max(0, g)` for an inequality, in its residual's units,
    /// and is judged relative to its tolerance: its own `tol`, else θ̂ or θ̄.
    ///
    /// # Real-time
    /// No allocation.
    pub fn worst_violation(&mut self, program: &Program, phase: usize, kind: Kind) -> Violation {
        let Some(p) = program.phases.get(phase) else { return Violation::default() };
        let (constraints, default_tol) = match kind {
            Kind::Waypoint => (&p.waypoint, program.options.waypoint_tol),
            Kind::Running => (&p.running, program.options.running_tol),
        };
        let mut worst = Violation::default();
        for (index, c) in constraints.iter().enumerate().take(self.count(phase, kind)) {
            let Some(value) = self.constraint_value(phase, kind, index) else { continue };
            let raw = c.kind.violation(value);
            let relative = raw / c.tolerance.unwrap_or(default_tol);
            if relative > worst.relative {
                worst = Violation { relative, raw, index };
            }
        }
        worst
    }
}

/// The most violated constraint of a phase ([`Evaluator::worst_violation`]); all zero when
/// every constraint holds exactly.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Violation {
    /// Violation over tolerance (≤ 1: within tolerance).
    pub relative: f64,
    /// Violation in the residual's units.
    pub raw: f64,
    /// Index of the constraint in its list.
    pub index: usize,
}

fn check(what: &'static str, v: &[f64], expected: usize) -> Result<(), StateError> {
    if v.len() != expected {
        return Err(StateError::Dimension { what, expected, got: v.len() });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(StateError::NotFinite { what });
    }
    Ok(())
}

/// The DOFs' initial values: each `init` graph evaluated with the robot at home and the
/// objects at the given poses; DOFs without one start at 0, clamped into their bounds.
///
/// # Errors
/// As [`Evaluator::set_state`].
pub fn initial_dofs(program: &Program, objects: &[Pose]) -> Result<Vec<f64>, StateError> {
    let n = program.joints.len();
    let layout = program.dof_layout();
    let kin = Kinematics::new(program);
    let shapes = Shapes::new(program);
    let mut table = FrameTable::new(program.scene.frames.len(), 0);
    let home: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
    kin.update_robot(&home, &mut table);
    if objects.len() != program.objects.len() {
        return Err(StateError::Dimension {
            what: "object poses",
            expected: program.objects.len(),
            got: objects.len(),
        });
    }
    for (o, p) in objects.iter().enumerate() {
        kin.set_object_pose(o, p, &mut table);
    }
    let mut values = vec![0.0; layout.len()];
    let no_columns = vec![None; program.dofs.len()];
    for (i, d) in program.dofs.iter().enumerate() {
        let o = layout.offset(i);
        if let Some(g) = &d.init {
            let tape = Tape::new(g, &program.dofs, kin.scope())?;
            let mut w = tape.work(0, n);
            let ctx = EvalContext {
                kin: &kin,
                frames: &table,
                dofs: &values,
                dof_offsets: layout.offsets(),
                dof_columns: &no_columns,
                qdot: &[],
                qdot_column: None,
                shapes: &shapes,
            };
            tape.eval(&ctx, &mut w);
            let v = tape.value(&w);
            if d.kind.dim() == 6 {
                // A pose DOF stores translation and rotation vector; the graph gives p and R.
                let (t, r) = (Vector3::new(v[0], v[1], v[2]), Matrix3::from_column_slice(&v[3..12]));
                values[o..o + 6].copy_from_slice(&pose_vector(&t, &r));
            } else {
                values[o..o + v.len()].copy_from_slice(v);
            }
        }
        for k in 0..d.kind.dim() {
            values[o + k] = values[o + k].clamp(d.lower[k], d.upper[k]);
        }
    }
    Ok(values)
}
