//! The waypoint problem (paper eq. 2–3): one robot configuration per remaining phase, plus
//! the manipulation DOFs and the mode variables, solved jointly.
//!
//! ```text
//! minimise   Σ_i  w_m |q_i − q_{i−1}|²  +  w_h |q_i − q_home|²  +  Σ costs of phase i at q_i
//!            + w_s Σ |d|² over the displacements d of sliding objects
//! subject to waypoint constraints of phase i at q_i,
//!            running constraints of phase i at q_{i−1} (if a variable) and q_i,
//!            mode ties, joint limits and DOF bounds,
//! ```
//! with `q_{−1}` the (filtered) current configuration. Variables are laid out
//! `[q_0 | q_1 | … | q_{W−1} | DOFs | mode variables]`.
//!
//! Modes (DESIGN §3): an object attached during phase k moves as `F(q_i) ∘ rel` for the
//! waypoints of the mode; `rel` is a pose variable tied at the switch waypoint k−1 by
//! `F(q_{k−1})⁻¹ ∘ P_{k−1} = rel` (no jump), or — when the switch lies at or before the
//! current state — computed from the measured state. A sliding object has a planar
//! displacement `(dx, dy, ψ)` per waypoint of the mode, from where it was at the switch. A
//! released object rests at a pose variable tied to where the previous mode put it. Mode
//! variables are appended to the DOFs as synthetic DOFs, so graphs read them with `Dof`.

use nalgebra::{Matrix3, Vector3};

pub use super::assembly::RowOrigin;
use super::assembly::{Assembly, Dependencies, InstanceSpec, LinearRow, RowKind};
use crate::distance::Shapes;
use crate::eval::{ConstraintRef, Kind};
use crate::feature::{EvalContext, TapeError, same_bits};
use crate::geom::{pose_parts, pose_vector, relative_pose};
use crate::kin::{FrameTable, Kinematics, ObjectSource, Scope};
use crate::nlp::{Dims, EvalError, Evaluated, Problem};
use crate::program::{ConstraintKind, Dof, DofKind, DofLayout, FeatureGraph, Mode, Node, Op, Pose, Program, SourceLoc};
use crate::sequence::{ModeState, Sequence};

/// How an object is placed at one waypoint of a window.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Placement {
    /// At its sensed pose.
    Sensed,
    /// Attached to a frame with the relative pose measured now.
    AttachedMeasured { frame: usize },
    /// Attached to a frame with a relative-pose DOF.
    AttachedVar { frame: usize, dof: usize },
    /// Sliding from its sensed pose by a displacement DOF.
    SlidingFromSensed { surface: Option<usize>, dof: usize },
    /// Sliding from a released-pose DOF by a displacement DOF.
    SlidingFromVar { surface: Option<usize>, start: usize, dof: usize },
    /// At a released-pose DOF.
    Released { dof: usize },
}

/// What a variable of the layout is, for carrying warm starts between windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarId {
    /// Joint `j` at the waypoint of virtual phase `v`.
    Joint { v: usize, j: usize },
    /// Coordinate `k` of program DOF `d`.
    Dof { d: usize, k: usize },
    /// Coordinate `k` of a mode variable of object `o` belonging to virtual phase `v`.
    Mode { o: usize, kind: ModeVar, v: usize, k: usize },
}

/// The kinds of mode variable (synthetic DOFs of the waypoint problem).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeVar {
    /// The pose of an attached object relative to its frame, for the whole attachment.
    Grasp,
    /// A sliding object's planar displacement `(dx, dy, ψ)` at one waypoint.
    Slide,
    /// Where a released object rests, for the whole release.
    Rest,
}

/// Weights of the costs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointWeights {
    /// w_m on the squared motion between consecutive waypoints.
    pub motion: f64,
    /// w_h on the squared distance to the home pose.
    pub home: f64,
    /// w_s on the squared displacement `(dx, dy, ψ)` of a sliding object.
    pub slide: f64,
}

/// What a constraint row (a Lagrange multiplier) is, for carrying dual warm starts between
/// windows: the virtual phase of its waypoint, its origin, and the row within its block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowId {
    pub v: usize,
    pub origin: RowOrigin,
    pub row: usize,
}

/// The waypoint problem of one window template.
#[derive(Debug, Clone)]
pub struct WaypointProblem {
    kin: Kinematics,
    shapes: Shapes,
    n: usize,
    /// Program phase of each waypoint.
    phases: Vec<usize>,
    dof_layout: DofLayout,
    dof_columns: Vec<Option<usize>>,
    extras: usize,
    placements: Vec<Vec<Placement>>,
    tables: Vec<FrameTable>,
    assembly: Assembly,
    /// Identity of every constraint row, in multiplier order (equalities, then inequalities).
    row_ids: Vec<RowId>,
    /// Rows of the motion cost of the first waypoint (their target is the start state).
    start_rows: std::ops::Range<usize>,
    vars: Vec<VarId>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    sensed: Vec<(Vector3<f64>, Matrix3<f64>)>,
    measured_rel: Vec<[f64; 6]>,
    /// The objects attached in the window and the frame of their first attachment
    /// ([`first_attachments`]).
    attached: Vec<(usize, usize)>,
    scratch: FrameTable,
    last: LastEvaluation,
    /// Per waypoint, the configuration its table's robot frames were last computed at
    /// (`fk_q[i·n..(i+1)·n]`) and whether with their Jacobians (`None`: not yet). An
    /// evaluation at that configuration (a solve's first, at the last one's solution, with
    /// the objects moved) does not compute them again.
    fk_q: Vec<f64>,
    fk_jacobians: Vec<Option<bool>>,
}

/// The last evaluation with its Jacobian, and the point it was at. A converged plan starts
/// the next cycle's solve from its solution with the same sensed objects (a static scene,
/// perfect tracking): only the start configuration moved, and it enters only the linear
/// rows, so the nonlinear rows are those of the last evaluation, bit for bit, and are copied
/// instead of computed.
#[derive(Debug, Clone)]
struct LastEvaluation {
    x: Vec<f64>,
    values: Vec<f64>,
    jacobian: Vec<f64>,
    /// Whether the buffers hold an evaluation at `x` for the current inputs.
    valid: bool,
}

impl LastEvaluation {
    /// Whether the buffers hold the evaluation at `x`: the same point, bit for bit.
    fn holds(&self, x: &[f64]) -> bool {
        self.valid && self.x.len() == x.len() && same_bits(&self.x, x)
    }
}

/// An error building a waypoint problem.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Graph(#[from] TapeError),
    #[error("the window is empty")]
    EmptyWindow,
    #[error("internal error: constraint row {0} belongs to no constraint")]
    UnownedRow(usize),
    #[error("internal error: frame #{0} is outside the window's scope")]
    OutOfScope(usize),
}

struct Deps<'a> {
    kin: &'a Kinematics,
    n: usize,
    placement: &'a [Placement],
    dof_columns: &'a [Option<usize>],
    dofs: &'a [Dof],
}

impl Deps<'_> {
    fn dof_cols(&self, d: usize, out: &mut Vec<usize>) {
        if let Some(c) = self.dof_columns.get(d).copied().flatten() {
            out.extend(c..c + self.dofs[d].kind.dim());
        }
    }
}

impl Dependencies for Deps<'_> {
    fn frame(&self, frame: usize, out: &mut Vec<usize>) {
        out.extend(self.kin.ancestor_joints(frame).iter().copied().filter(|&j| j < self.n));
        if let Some(o) = self.kin.object_of(frame) {
            match self.placement[o] {
                Placement::Sensed => {}
                Placement::AttachedMeasured { frame: f } => self.frame(f, out),
                Placement::AttachedVar { frame: f, dof } => {
                    self.frame(f, out);
                    self.dof_cols(dof, out);
                }
                Placement::SlidingFromSensed { dof, .. } | Placement::Released { dof } => self.dof_cols(dof, out),
                Placement::SlidingFromVar { start, dof, .. } => {
                    self.dof_cols(start, out);
                    self.dof_cols(dof, out);
                }
            }
        }
    }

    fn velocity(&self, _frame: usize, _out: &mut Vec<usize>) {}

    fn dof(&self, dof: usize, out: &mut Vec<usize>) {
        self.dof_cols(dof, out);
    }
}

/// Per object attached at some waypoint of the window (held from before it, or grasped in
/// it), the object and the frame of its first attachment, by object.
fn first_attachments(placements: &[Vec<Placement>], objects: usize) -> Vec<(usize, usize)> {
    (0..objects)
        .filter_map(|o| {
            placements.iter().find_map(|ps| match ps.get(o) {
                Some(Placement::AttachedMeasured { frame } | Placement::AttachedVar { frame, .. }) => Some((o, *frame)),
                _ => None,
            })
        })
        .collect()
}

/// A synthetic DOF for a mode variable.
fn mode_dof(name: String, kind: DofKind) -> Dof {
    let n = kind.dim();
    Dof {
        name,
        kind,
        lower: vec![f64::NEG_INFINITY; n],
        upper: vec![f64::INFINITY; n],
        init: None,
        at: SourceLoc { file: String::new(), line: 0, column: 0 },
    }
}

impl WaypointProblem {
    /// Builds the problem for the window starting at virtual index `v0` (a template start).
    ///
    /// # Errors
    /// An empty window or a graph the evaluator cannot run.
    pub fn new(program: &Program, seq: &Sequence, v0: usize, weights: WaypointWeights) -> Result<Self, BuildError> {
        let w = seq.window_len(v0);
        if w == 0 {
            return Err(BuildError::EmptyWindow);
        }
        let n = program.joints.len();
        let phases: Vec<usize> = (v0..v0 + w).map(|v| seq.phase(v)).collect();
        let no_velocity = |g: &FeatureGraph| !g.reads_velocity();
        // The scene this window reads: its graphs' frames, and where the modes of the objects
        // among them put those (so a long skeleton's window does not carry its whole scene).
        let graphs = phases.iter().flat_map(|&p| {
            let phase = &program.phases[p];
            let constraints = phase.waypoint.iter().chain(&phase.running).filter(|c| no_velocity(&c.graph));
            constraints.map(|c| &c.graph).chain(phase.costs.iter().map(|c| &c.graph))
        });
        let scope = Scope::new(program, graphs.flat_map(FeatureGraph::frames), |o, out| {
            for v in v0..v0 + w {
                match seq.mode(v, o).mode {
                    Some(Mode::Attached { frame }) => out.push(frame),
                    Some(Mode::Sliding { surface: Some(s) }) => out.push(s),
                    _ => {}
                }
            }
        });
        let kin = Kinematics::scoped(program, scope);
        let scope = kin.scope();
        let n_obj = scope.objects().len();
        // Placements name frames by their index in the scope (which holds them: it was closed
        // over the objects' modes).
        let local = |f: usize| scope.frame(f).ok_or(BuildError::OutOfScope(f));
        // Mode variables: synthetic DOFs after the program's.
        let mut dofs = program.dofs.clone();
        let mut var_ids: Vec<VarId> = Vec::new();
        for (d, dof) in program.dofs.iter().enumerate() {
            var_ids.extend((0..dof.kind.dim()).map(|k| VarId::Dof { d, k }));
        }
        let mut placements: Vec<Vec<Placement>> = vec![vec![Placement::Sensed; n_obj]; w];
        // Ties to add: (object, waypoint index of the switch, previous placement, new placement).
        let mut ties: Vec<(usize, usize, Placement, Placement)> = Vec::new();
        let new_dof =
            |dofs: &mut Vec<Dof>, ids: &mut Vec<VarId>, name: String, kind: DofKind, o: usize, k: ModeVar, v: usize| {
                dofs.push(mode_dof(name, kind));
                ids.extend((0..kind.dim()).map(|c| VarId::Mode { o, kind: k, v, k: c }));
                dofs.len() - 1
            };
        for (lo, &o) in scope.objects().iter().enumerate() {
            let oname = &program.objects[o].name;
            // The variable of the mode segment in progress: (its `since`, its placement).
            let mut segment_var: Option<(Option<usize>, Placement)> = None;
            for i in 0..w {
                let v = v0 + i;
                let ModeState { mode, since } = seq.mode(v, o);
                // A mode whose switch waypoint (since − 1) is at or before the current state
                // started in the past.
                let switch = since.map(|s| s as isize - 1 - v0 as isize);
                let started_before = switch.is_none_or(|s| s < 0);
                let segment = since;
                let placement = match mode {
                    None => Placement::Sensed,
                    Some(Mode::Released) if started_before => Placement::Sensed,
                    Some(Mode::Attached { frame }) if started_before => {
                        Placement::AttachedMeasured { frame: local(frame)? }
                    }
                    Some(Mode::Sliding { surface }) => {
                        let surface = surface.map(local).transpose()?;
                        let start = match segment_var {
                            Some((s, p)) if s == segment => p,
                            _ => {
                                let p = if started_before {
                                    Placement::Sensed
                                } else {
                                    placements[(switch.unwrap_or(0)) as usize][lo]
                                };
                                segment_var = Some((segment, p));
                                p
                            }
                        };
                        let dof = new_dof(
                            &mut dofs,
                            &mut var_ids,
                            format!("{oname}.slide@{i}"),
                            DofKind::Vec3,
                            o,
                            ModeVar::Slide,
                            v,
                        );
                        match start {
                            Placement::Released { dof: s } => Placement::SlidingFromVar { surface, start: s, dof },
                            _ => Placement::SlidingFromSensed { surface, dof },
                        }
                    }
                    Some(m) => {
                        // Attached or released with the switch inside the window: one variable
                        // for the whole segment, tied at the switch waypoint.
                        match segment_var {
                            Some((s, p)) if s == segment => p,
                            _ => {
                                let sw = switch.unwrap_or(0) as usize;
                                let before = placements[sw][lo];
                                let p = match m {
                                    Mode::Attached { frame } => Placement::AttachedVar {
                                        frame: local(frame)?,
                                        dof: new_dof(
                                            &mut dofs,
                                            &mut var_ids,
                                            format!("{oname}.grasp@{i}"),
                                            DofKind::Pose,
                                            o,
                                            ModeVar::Grasp,
                                            v,
                                        ),
                                    },
                                    _ => Placement::Released {
                                        dof: new_dof(
                                            &mut dofs,
                                            &mut var_ids,
                                            format!("{oname}.rest@{i}"),
                                            DofKind::Pose,
                                            o,
                                            ModeVar::Rest,
                                            v,
                                        ),
                                    },
                                };
                                ties.push((lo, sw, before, p));
                                segment_var = Some((segment, p));
                                p
                            }
                        }
                    }
                };
                placements[i][lo] = placement;
            }
        }
        let dof_layout = DofLayout::new(&dofs);
        let extras = dof_layout.len();
        let m = n + extras;
        let dof_columns: Vec<Option<usize>> = dof_layout.offsets().iter().map(|o| Some(n + o)).collect();
        let vars = w * n + extras;
        let mut ids: Vec<VarId> = (0..w).flat_map(|i| (0..n).map(move |j| VarId::Joint { v: v0 + i, j })).collect();
        ids.extend(var_ids);

        let mut assembly = Assembly::new(vars);
        // Linear costs: motion from the previous waypoint (the start for i = 0), home pull.
        let (wm, wh) = (weights.motion.sqrt(), weights.home.sqrt());
        for i in 0..w {
            for j in 0..n {
                let mut terms = vec![(i * n + j, 1.0)];
                if i > 0 {
                    terms.push(((i - 1) * n + j, -1.0));
                }
                assembly.add_linear(LinearRow { terms, weight: wm, target: 0.0 });
            }
        }
        let start_rows = 0..n;
        for i in 0..w {
            for j in 0..n {
                assembly.add_linear(LinearRow {
                    terms: vec![(i * n + j, 1.0)],
                    weight: wh,
                    target: program.joints[j].home,
                });
            }
        }
        // A sliding object moves as little as the constraints allow (a straight push, no
        // spin): without this its placement along a target's contour would be free.
        for (v, id) in ids.iter().enumerate() {
            if let VarId::Mode { kind: ModeVar::Slide, .. } = id {
                assembly.add_linear(LinearRow { terms: vec![(v, 1.0)], weight: weights.slide.sqrt(), target: 0.0 });
            }
        }
        // Local column → global: q columns to the waypoint's block, extras to themselves.
        let maps: Vec<Vec<Vec<(usize, f64)>>> = (0..w)
            .map(|i| (0..m).map(|l| if l < n { vec![(i * n + l, 1.0)] } else { vec![(w * n + l - n, 1.0)] }).collect())
            .collect();
        for i in 0..w {
            let p = phases[i];
            let phase = &program.phases[p];
            let deps = Deps { kin: &kin, n, placement: &placements[i], dof_columns: &dof_columns, dofs: &dofs };
            for (k, c) in phase.waypoint.iter().enumerate().filter(|(_, c)| no_velocity(&c.graph)) {
                let kind = if c.kind == ConstraintKind::Eq { RowKind::Equality } else { RowKind::Inequality };
                let spec = InstanceSpec {
                    graph: &c.graph,
                    context: i,
                    kind,
                    factor: c.scale,
                    local_to_global: &maps[i],
                    deps: &deps,
                    scope,
                    origin: RowOrigin::Constraint(ConstraintRef { phase: p, kind: Kind::Waypoint, index: k }),
                };
                assembly.add_instance(&spec, &dofs, m, n)?;
            }
            for (k, cost) in phase.costs.iter().enumerate() {
                let spec = InstanceSpec {
                    graph: &cost.graph,
                    context: i,
                    kind: RowKind::Residual,
                    factor: cost.weight.sqrt(),
                    local_to_global: &maps[i],
                    deps: &deps,
                    scope,
                    origin: RowOrigin::Cost { phase: p, index: k },
                };
                assembly.add_instance(&spec, &dofs, m, n)?;
            }
            // Running constraints at the end waypoint, and at the start waypoint when it is a
            // variable and the previous phase does not already hold the same constraint there.
            for (k, c) in phase.running.iter().enumerate().filter(|(_, c)| no_velocity(&c.graph)) {
                let kind = if c.kind == ConstraintKind::Eq { RowKind::Equality } else { RowKind::Inequality };
                let mut at = vec![i];
                if i > 0 && !program.phases[phases[i - 1]].running.iter().any(|r| r.name == c.name && r.at == c.at) {
                    at.push(i - 1);
                }
                for ctx in at {
                    let deps_c =
                        Deps { kin: &kin, n, placement: &placements[ctx], dof_columns: &dof_columns, dofs: &dofs };
                    let spec = InstanceSpec {
                        graph: &c.graph,
                        context: ctx,
                        kind,
                        factor: c.scale,
                        local_to_global: &maps[ctx],
                        deps: &deps_c,
                        scope,
                        origin: RowOrigin::Constraint(ConstraintRef { phase: p, kind: Kind::Running, index: k }),
                    };
                    assembly.add_instance(&spec, &dofs, m, n)?;
                }
            }
        }
        // Ties: the new mode's pose equals the previous mode's at the switch waypoint. The
        // graph compares the object's pose there (placed by the previous mode) with the
        // variable: for an attachment, F⁻¹ P = rel; for a release, P = rest.
        for &(lo, sw, before, after) in &ties {
            let o = scope.objects()[lo];
            let of = program.objects[o].frame;
            let graph = match after {
                Placement::AttachedVar { frame, dof } => FeatureGraph {
                    nodes: vec![
                        Node { op: Op::FramePose { frame: scope.frames()[frame] }, args: vec![] },
                        Node { op: Op::PoseInverse, args: vec![0] },
                        Node { op: Op::FramePose { frame: of }, args: vec![] },
                        Node { op: Op::PoseCompose, args: vec![1, 2] },
                        Node { op: Op::Dof { dof }, args: vec![] },
                        Node { op: Op::PoseDiff, args: vec![3, 4] },
                    ],
                    output: 5,
                },
                Placement::Released { dof } => FeatureGraph {
                    nodes: vec![
                        Node { op: Op::FramePose { frame: of }, args: vec![] },
                        Node { op: Op::Dof { dof }, args: vec![] },
                        Node { op: Op::PoseDiff, args: vec![0, 1] },
                    ],
                    output: 2,
                },
                _ => continue,
            };
            let mut placement = placements[sw].clone();
            placement[lo] = before;
            let deps = Deps { kin: &kin, n, placement: &placement, dof_columns: &dof_columns, dofs: &dofs };
            let spec = InstanceSpec {
                graph: &graph,
                context: sw,
                kind: RowKind::Equality,
                factor: 1.0,
                local_to_global: &maps[sw],
                deps: &deps,
                scope,
                origin: RowOrigin::Tie { object: o },
            };
            assembly.add_instance(&spec, &dofs, m, n)?;
        }
        assembly.finish();
        let residuals = assembly.dims().residuals;
        let mut row_ids: Vec<Option<RowId>> = vec![None; assembly.dims().constraints()];
        for (k, inst) in assembly.instances.iter().enumerate() {
            let rows = assembly.rows_of(k);
            if rows.start < residuals {
                continue;
            }
            for (r, row) in rows.enumerate() {
                row_ids[row - residuals] = Some(RowId { v: v0 + inst.context, origin: inst.origin, row: r });
            }
        }
        let row_ids = row_ids
            .into_iter()
            .enumerate()
            .map(|(row, id)| id.ok_or(BuildError::UnownedRow(row)))
            .collect::<Result<Vec<RowId>, BuildError>>()?;
        let mut lower = vec![f64::NEG_INFINITY; vars];
        let mut upper = vec![f64::INFINITY; vars];
        for i in 0..w {
            for j in 0..n {
                lower[i * n + j] = program.joints[j].lower;
                upper[i * n + j] = program.joints[j].upper;
            }
        }
        for (d, dof) in program.dofs.iter().enumerate() {
            for k in 0..dof.kind.dim() {
                lower[w * n + dof_layout.offset(d) + k] = dof.lower[k];
                upper[w * n + dof_layout.offset(d) + k] = dof.upper[k];
            }
        }
        let frames = kin.frames();
        let attached = first_attachments(&placements, n_obj);
        let last = LastEvaluation {
            x: vec![0.0; vars],
            values: vec![0.0; assembly.dims().rows()],
            jacobian: vec![0.0; assembly.structure().len() - assembly.linear_jacobian().len()],
            valid: false,
        };
        Ok(Self {
            shapes: Shapes::scoped(program, scope),
            n,
            phases,
            dof_layout,
            dof_columns,
            extras,
            placements,
            tables: (0..w).map(|_| FrameTable::new(frames, m)).collect(),
            assembly,
            row_ids,
            start_rows,
            vars: ids,
            lower,
            upper,
            sensed: vec![(Vector3::zeros(), Matrix3::identity()); n_obj],
            measured_rel: vec![[0.0; 6]; n_obj],
            attached,
            scratch: FrameTable::new(frames, 0),
            last,
            fk_q: vec![0.0; w * n],
            fk_jacobians: vec![None; w],
            kin,
        })
    }

    /// Number of waypoints.
    pub fn waypoints(&self) -> usize {
        self.phases.len()
    }

    /// What each variable is.
    pub fn var_ids(&self) -> &[VarId] {
        &self.vars
    }

    /// The offset of the DOF coordinates in the variables.
    pub fn dofs_offset(&self) -> usize {
        self.phases.len() * self.n
    }

    /// Sets the data of a solve: the start configuration `q_start` (the filtered current
    /// state), the measured configuration (for attachments in progress) and the sensed
    /// poses of every object of the program.
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_inputs(&mut self, q_start: &[f64], q_measured: &[f64], objects: &[Pose]) {
        self.assembly.inputs_changed();
        for (r, j) in self.start_rows.clone().zip(0..self.n) {
            self.assembly.linear[r].target = q_start[j];
        }
        let mut changed = false;
        for (sensed, p) in self.sensed.iter_mut().zip(self.kin.scope().objects().iter().filter_map(|&o| objects.get(o)))
        {
            let new = pose_parts(p);
            changed |= !same_bits(new.0.iter().chain(&new.1), sensed.0.iter().chain(&sensed.1));
            *sensed = new;
        }
        // Relative poses of attachments in progress (and the initial guess of future ones),
        // from the measured robot and object.
        if !self.attached.is_empty() {
            self.kin.update_robot_poses(q_measured, &mut self.scratch);
        }
        for &(o, frame) in &self.attached {
            let (t, r) = &self.sensed[o];
            let rel = relative_pose(self.scratch.pos(frame), self.scratch.rot(frame), t, r);
            changed |= !same_bits(&rel, &self.measured_rel[o]);
            self.measured_rel[o] = rel;
        }
        if changed {
            self.last.valid = false;
        }
        // An object placed where it was sensed is there at every evaluation of this solve.
        for (placements, table) in self.placements.iter().zip(&mut self.tables) {
            for (o, &(t, r)) in self.sensed.iter().enumerate() {
                if let Some(Placement::Sensed) = placements.get(o) {
                    self.kin.place_object(o, &ObjectSource::Fixed { t, r }, table);
                }
            }
        }
    }

    /// An initial guess for the mode variables: attachments and rests where the objects are
    /// now, no sliding. (Robot waypoints and DOFs are the caller's.)
    pub fn init_mode_vars(&self, x: &mut [f64]) {
        let base = self.dofs_offset();
        for ps in &self.placements {
            for (o, p) in ps.iter().enumerate() {
                let (t, r) = &self.sensed[o];
                let free = pose_vector(t, r);
                match *p {
                    Placement::AttachedVar { dof, .. } => {
                        let off = base + self.dof_layout.offset(dof);
                        x[off..off + 6].copy_from_slice(&self.measured_rel[o]);
                    }
                    Placement::Released { dof } => {
                        let off = base + self.dof_layout.offset(dof);
                        x[off..off + 6].copy_from_slice(&free);
                    }
                    Placement::SlidingFromSensed { dof, .. } | Placement::SlidingFromVar { dof, .. } => {
                        let off = base + self.dof_layout.offset(dof);
                        x[off..off + 3].fill(0.0);
                    }
                    _ => {}
                }
            }
        }
    }

    /// What each constraint row (multiplier) is.
    pub fn row_ids(&self) -> &[RowId] {
        &self.row_ids
    }

    /// What a row block of the stacked function is (by instance, in order), for reports.
    pub fn origins(&self) -> impl Iterator<Item = RowOrigin> + '_ {
        self.assembly.instances.iter().map(|inst| inst.origin)
    }

    /// The waypoint (index in the window) of each row block, in the order of
    /// [`WaypointProblem::origins`].
    pub fn instance_waypoints(&self) -> impl Iterator<Item = usize> + '_ {
        self.assembly.instances.iter().map(|inst| inst.context)
    }

    /// The rows of instance `k` (same order as [`WaypointProblem::origins`]).
    pub fn rows_of(&self, k: usize) -> std::ops::Range<usize> {
        self.assembly.rows_of(k)
    }

    /// The program phase of each waypoint.
    pub fn phases(&self) -> &[usize] {
        &self.phases
    }

    /// Robot joints per waypoint.
    pub fn joints(&self) -> usize {
        self.n
    }

    /// Places the objects of waypoint `i` whose pose depends on the variables `x` (those placed
    /// where they were sensed are placed once, by [`WaypointProblem::set_inputs`]).
    fn place(&mut self, i: usize, x: &[f64]) {
        let dofs = &x[self.phases.len() * self.n..];
        for o in 0..self.placements[i].len() {
            let (t, r) = self.sensed[o];
            let read6 = |d: usize| -> [f64; 6] {
                let off = self.dof_layout.offset(d);
                let mut a = [0.0; 6];
                a.copy_from_slice(&dofs[off..off + 6]);
                a
            };
            let read3 = |d: usize| -> [f64; 3] {
                let off = self.dof_layout.offset(d);
                [dofs[off], dofs[off + 1], dofs[off + 2]]
            };
            let surface = |s: Option<usize>, table: &FrameTable| s.map_or_else(Matrix3::identity, |f| *table.rot(f));
            let sensed6 = || pose_vector(&t, &r);
            let source = match self.placements[i][o] {
                // Placed by `set_inputs`.
                Placement::Sensed => continue,
                Placement::AttachedMeasured { frame } => {
                    ObjectSource::Attached { frame, rel: self.measured_rel[o], col: None }
                }
                Placement::AttachedVar { frame, dof } => {
                    ObjectSource::Attached { frame, rel: read6(dof), col: self.dof_columns[dof] }
                }
                Placement::SlidingFromSensed { surface: s, dof } => ObjectSource::Sliding {
                    start: sensed6(),
                    start_col: None,
                    surface: surface(s, &self.tables[i]),
                    d: read3(dof),
                    col: self.dof_columns[dof],
                },
                Placement::SlidingFromVar { surface: s, start, dof } => ObjectSource::Sliding {
                    start: read6(start),
                    start_col: self.dof_columns[start],
                    surface: surface(s, &self.tables[i]),
                    d: read3(dof),
                    col: self.dof_columns[dof],
                },
                Placement::Released { dof } => ObjectSource::Free { pose: read6(dof), col: self.dof_columns[dof] },
            };
            self.kin.place_object(o, &source, &mut self.tables[i]);
        }
    }
}

impl Problem for WaypointProblem {
    fn dims(&self) -> Dims {
        self.assembly.dims()
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        self.assembly.structure()
    }

    fn constant_jacobian(&self) -> &[f64] {
        self.assembly.linear_jacobian()
    }

    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.lower);
        upper.copy_from_slice(&self.upper);
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) -> Result<(), EvalError> {
        self.evaluate(x, values, Some(jacobian));
        Ok(())
    }

    fn eval_values(&mut self, x: &[f64], values: &mut [f64], _: &mut [f64]) -> Result<Evaluated, EvalError> {
        self.evaluate(x, values, None);
        Ok(Evaluated::Values)
    }
}

impl WaypointProblem {
    /// [`Problem::eval`], or only the values when `jacobian` is `None` (the frames' poses
    /// without their Jacobians).
    /// Non-finite values are left to the solver to reject.
    fn evaluate(&mut self, x: &[f64], values: &mut [f64], mut jacobian: Option<&mut [f64]>) {
        let last = &self.last;
        if last.holds(x)
            && values.len() == last.values.len()
            && jacobian.as_deref().is_none_or(|j| j.len() == last.jacobian.len())
        {
            values.copy_from_slice(&last.values);
            if let Some(jacobian) = jacobian {
                jacobian.copy_from_slice(&last.jacobian);
            }
            self.assembly.eval_linear(x, values);
            return;
        }
        self.assembly.eval_linear(x, values);
        let (n, w) = (self.n, self.phases.len());
        for i in 0..w {
            let (q, fk_q) = (&x[i * n..(i + 1) * n], &mut self.fk_q[i * n..(i + 1) * n]);
            let with_jacobians = jacobian.is_some();
            let computed = self.fk_jacobians[i].is_some_and(|has| has || !with_jacobians) && same_bits(q, &*fk_q);
            if !computed {
                if with_jacobians {
                    self.kin.update_robot(q, &mut self.tables[i]);
                } else {
                    self.kin.update_robot_poses(q, &mut self.tables[i]);
                }
                fk_q.copy_from_slice(q);
                self.fk_jacobians[i] = Some(with_jacobians);
            }
            self.place(i, x);
            let ctx = EvalContext {
                kin: &self.kin,
                frames: &self.tables[i],
                dofs: &x[w * n..w * n + self.extras],
                dof_offsets: self.dof_layout.offsets(),
                dof_columns: &self.dof_columns,
                qdot: &[],
                qdot_column: None,
                shapes: &self.shapes,
            };
            self.assembly.eval_context(i, &ctx, values, jacobian.as_deref_mut());
        }
        // A values-only evaluation leaves the last one with its Jacobian as it was.
        let last = &mut self.last;
        if let Some(jacobian) = jacobian
            && x.len() == last.x.len()
            && values.len() == last.values.len()
            && jacobian.len() == last.jacobian.len()
        {
            last.x.copy_from_slice(x);
            last.values.copy_from_slice(values);
            last.jacobian.copy_from_slice(jacobian);
            last.valid = true;
        }
    }
}
