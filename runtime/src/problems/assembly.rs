//! Assembling a sub-problem from feature graphs: instances of constraint and cost graphs in
//! evaluation *contexts* (a waypoint, a time step), each with a map from its local Jacobian
//! columns to the problem's variables, plus linear residual rows.
//!
//! A row of the stacked function `f = (r, h, g)` is
//!
//! ```text
//! linear residual   r = w (Σ_k a_k x_k − b)          (b may change every cycle)
//! graph residual    r = √weight · φ(x)               (a `minimize` cost)
//! equality          h = scale · φ(x)
//! inequality        g = scale · φ(x)  (≤ 0)
//! ```
//!
//! and its Jacobian entries are `factor · Σ (local column contributions)` over the
//! structurally nonzero global columns, found once by a dependency analysis of the graph.
//!
//! The instances of one context share one tape ([`Tape::merge`]): the subexpressions their
//! graphs have in common (the tool's position, a push direction, the same running constraint
//! of the phases a short path looks ahead to) are evaluated once per context, and only those
//! the active instances read.

use crate::eval::ConstraintRef;
use crate::feature::{EvalContext, Tape, TapeError, TapeWork};
use crate::kin::Scope;
use crate::nlp::Dims;
use crate::program::{Dof, FeatureGraph, Op};

/// Which part of `f` a row belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    Residual,
    Equality,
    Inequality,
}

/// A global column of a graph instance: `Σ factor · J_local[local]`.
#[derive(Debug, Clone)]
pub struct GlobalColumn {
    pub col: usize,
    pub terms: Vec<(usize, f64)>,
}

/// A feature graph evaluated in one context.
#[derive(Debug, Clone)]
pub struct Instance {
    /// Its output node in the context's tape, and that node's dimension (the rows).
    node: usize,
    dim: usize,
    pub context: usize,
    pub kind: RowKind,
    /// Multiplies value and Jacobian (scale, or √weight).
    pub factor: f64,
    /// First row within its kind's block.
    first_row: usize,
    columns: Vec<GlobalColumn>,
    jac_start: usize,
    /// An inactive instance contributes zeros (its rows stay in the structure).
    active: bool,
    /// Which part of the program the rows come from.
    pub origin: RowOrigin,
}

/// What a block of rows is, for reports and for carrying multipliers between windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowOrigin {
    /// A waypoint or running constraint of the program.
    Constraint(ConstraintRef),
    /// Cost `index` of program phase `phase`.
    Cost { phase: usize, index: usize },
    /// The no-jump tie of an object's new mode to its previous one.
    Tie { object: usize },
}

/// A linear residual row `w (Σ a_k x_k − b)`.
#[derive(Debug, Clone)]
pub struct LinearRow {
    pub terms: Vec<(usize, f64)>,
    pub weight: f64,
    pub target: f64,
}

/// The tape of one evaluation context: its instances' graphs, merged.
#[derive(Debug, Clone)]
struct ContextTape {
    tape: Tape,
    /// Buffers for `m` local columns and `n_joints` joints, made by [`Assembly::finish`].
    work: Option<TapeWork>,
    m: usize,
    n_joints: usize,
    /// The instances of this context, in order.
    instances: Vec<usize>,
    /// While building: the local columns each node depends on (merged nodes agree on them).
    columns: Vec<Vec<usize>>,
    /// An instance was switched on or off since the tape's nodes were selected.
    reselect: bool,
}

/// The rows and structure of a problem.
#[derive(Debug, Clone, Default)]
pub struct Assembly {
    pub vars: usize,
    pub linear: Vec<LinearRow>,
    pub instances: Vec<Instance>,
    /// By context index.
    contexts: Vec<ContextTape>,
    rows: [usize; 3],
    structure: Vec<(usize, usize)>,
    /// The linear rows' Jacobian entries `w·a_k`, which never change: the last entries of
    /// [`Assembly::structure`], after every instance's.
    linear_jacobian: Vec<f64>,
}

/// What an instance needs to be built.
#[allow(missing_debug_implementations)]
pub struct InstanceSpec<'a> {
    pub graph: &'a FeatureGraph,
    pub context: usize,
    pub kind: RowKind,
    pub factor: f64,
    /// For every local column, the global columns it maps to with their factors.
    pub local_to_global: &'a [Vec<(usize, f64)>],
    /// Local columns each leaf can depend on (see [`Dependencies`]), by local frame index.
    pub deps: &'a dyn Dependencies,
    /// The frames the context computes (the graph reads them by their local index there).
    pub scope: &'a Scope,
    pub origin: RowOrigin,
}

/// The local columns a graph leaf can depend on in a context.
pub trait Dependencies {
    /// Local columns of a frame's pose.
    fn frame(&self, frame: usize, out: &mut Vec<usize>);
    /// Local columns of a frame's velocity.
    fn velocity(&self, frame: usize, out: &mut Vec<usize>);
    /// Local columns of a DOF.
    fn dof(&self, dof: usize, out: &mut Vec<usize>);
}

/// The local columns each node of a tape can depend on.
pub fn node_columns(tape: &Tape, deps: &dyn Dependencies) -> Vec<Vec<usize>> {
    let mut sets: Vec<Vec<usize>> = Vec::new();
    for (op, args) in tape.nodes() {
        let mut s = Vec::new();
        match *op {
            Op::FramePos { frame } | Op::FrameRot { frame } | Op::FramePose { frame } => deps.frame(frame, &mut s),
            Op::FrameVel { frame } => deps.velocity(frame, &mut s),
            Op::Dof { dof } => deps.dof(dof, &mut s),
            Op::Distance { a, b } | Op::Clearance { a, b, .. } => {
                deps.frame(a, &mut s);
                deps.frame(b, &mut s);
            }
            _ => {
                for &a in args {
                    s.extend_from_slice(&sets[a]);
                }
            }
        }
        s.sort_unstable();
        s.dedup();
        sets.push(s);
    }
    sets
}

impl Assembly {
    /// An empty assembly over `vars` variables.
    pub fn new(vars: usize) -> Self {
        Self { vars, ..Self::default() }
    }

    /// Adds a linear residual row.
    pub fn add_linear(&mut self, row: LinearRow) -> usize {
        self.linear.push(row);
        self.linear.len() - 1
    }

    /// Adds a graph instance; `m` is the local column count, `n_joints` the robot joints (the
    /// same for every instance of a context, as is the scope). Its graph joins the context's
    /// tape, sharing the nodes that are already there with the same dependencies.
    ///
    /// # Errors
    /// A graph the evaluator cannot run, or one reading a frame outside `spec.scope`.
    pub fn add_instance(
        &mut self,
        spec: &InstanceSpec<'_>,
        dofs: &[Dof],
        m: usize,
        n_joints: usize,
    ) -> Result<usize, TapeError> {
        let mut tape = Tape::new(spec.graph, dofs, spec.scope)?;
        let sets = node_columns(&tape, spec.deps);
        for (node, set) in sets.iter().enumerate() {
            if set.is_empty() {
                tape.mark_constant(node);
            }
        }
        let locals = sets.get(tape.output()).cloned().unwrap_or_default();
        let mut columns: Vec<GlobalColumn> = Vec::new();
        for l in locals {
            for &(g, f) in spec.local_to_global.get(l).map_or(&[][..], Vec::as_slice) {
                match columns.iter_mut().find(|c| c.col == g) {
                    Some(c) => c.terms.push((l, f)),
                    None => columns.push(GlobalColumn { col: g, terms: vec![(l, f)] }),
                }
            }
        }
        columns.sort_by_key(|c| c.col);
        if self.contexts.len() <= spec.context {
            self.contexts.resize_with(spec.context + 1, || ContextTape {
                tape: Tape::empty(),
                work: None,
                m,
                n_joints,
                instances: Vec::new(),
                columns: Vec::new(),
                reselect: false,
            });
        }
        let c = &mut self.contexts[spec.context];
        (c.m, c.n_joints) = (m, n_joints);
        let held = &c.columns;
        let here = c.tape.merge(&tape, |h, there| held[h] == sets[there]);
        for (set, &h) in sets.into_iter().zip(&here) {
            if h == c.columns.len() {
                c.columns.push(set);
            }
        }
        let node = here[tape.output()];
        c.instances.push(self.instances.len());
        self.instances.push(Instance {
            node,
            dim: tape.dim(),
            context: spec.context,
            kind: spec.kind,
            factor: spec.factor,
            first_row: 0,
            columns,
            jac_start: 0,
            active: true,
            origin: spec.origin,
        });
        Ok(self.instances.len() - 1)
    }

    /// Fixes the row numbering and the Jacobian structure; call after adding everything.
    /// The linear rows come first among the rows, and their (constant) Jacobian entries last
    /// in the structure, so a problem can declare them its
    /// [constant Jacobian](crate::nlp::Problem::constant_jacobian).
    pub fn finish(&mut self) {
        let mut rows = [self.linear.len(), 0, 0];
        let mut structure = Vec::new();
        for inst in &mut self.instances {
            let k = match inst.kind {
                RowKind::Residual => 0,
                RowKind::Equality => 1,
                RowKind::Inequality => 2,
            };
            inst.first_row = rows[k];
            rows[k] += inst.dim;
        }
        for c in &mut self.contexts {
            c.work = Some(c.tape.work(c.m, c.n_joints));
            c.columns = Vec::new();
        }
        self.rows = rows;
        let (r0, e0) = (rows[0], rows[0] + rows[1]);
        for inst in &mut self.instances {
            let base = match inst.kind {
                RowKind::Residual => 0,
                RowKind::Equality => r0,
                RowKind::Inequality => e0,
            };
            inst.jac_start = structure.len();
            for r in 0..inst.dim {
                structure.extend(inst.columns.iter().map(|c| (base + inst.first_row + r, c.col)));
            }
        }
        for (r, l) in self.linear.iter().enumerate() {
            structure.extend(l.terms.iter().map(|&(c, _)| (r, c)));
        }
        self.linear_jacobian = self.linear.iter().flat_map(|l| l.terms.iter().map(|&(_, a)| l.weight * a)).collect();
        self.structure = structure;
    }

    /// The linear rows' Jacobian entries, the last [`Assembly::structure`] entries: constant
    /// (a linear row's terms and weight never change, only its target).
    pub fn linear_jacobian(&self) -> &[f64] {
        &self.linear_jacobian
    }

    /// The problem's dimensions.
    pub fn dims(&self) -> Dims {
        Dims { vars: self.vars, residuals: self.rows[0], equalities: self.rows[1], inequalities: self.rows[2] }
    }

    /// The Jacobian structure (see [`crate::nlp::Problem::jacobian_structure`]).
    pub fn structure(&self) -> Vec<(usize, usize)> {
        self.structure.clone()
    }

    /// Evaluates the linear rows into `values` (their Jacobian is
    /// [`Assembly::linear_jacobian`]).
    pub fn eval_linear(&self, x: &[f64], values: &mut [f64]) {
        for (value, l) in values.iter_mut().zip(&self.linear) {
            let v = l.terms.iter().fold(-l.target, |v, &(c, a)| v + a * x[c]);
            *value = l.weight * v;
        }
    }

    /// Evaluates the instances of one context (whose frames are set in `ctx`) into `values`
    /// and, if given, their Jacobian entries into `jac` (else only values: the frames'
    /// Jacobians in `ctx` are not read, except for velocities). The context's tape runs once,
    /// for the nodes its active instances read.
    ///
    /// # Real-time
    /// No allocation.
    pub fn eval_context(
        &mut self,
        context: usize,
        ctx: &EvalContext<'_>,
        values: &mut [f64],
        mut jac: Option<&mut [f64]>,
    ) {
        let Some(c) = self.contexts.get_mut(context) else { return };
        let Some(work) = c.work.as_mut() else { return };
        let instances = &self.instances;
        if c.reselect {
            c.tape.select(work, c.instances.iter().map(|&i| &instances[i]).filter(|i| i.active).map(|i| i.node));
            c.reselect = false;
        }
        if c.instances.iter().any(|&i| instances[i].active) {
            if jac.is_some() {
                c.tape.eval(ctx, work);
            } else {
                c.tape.eval_values(ctx, work);
            }
        }
        let (r0, e0) = (self.rows[0], self.rows[0] + self.rows[1]);
        for inst in c.instances.iter().map(|&i| &instances[i]) {
            let base = match inst.kind {
                RowKind::Residual => 0,
                RowKind::Equality => r0,
                RowKind::Inequality => e0,
            } + inst.first_row;
            let (dim, nc) = (inst.dim, inst.columns.len());
            let rows = &mut values[base..base + dim];
            if !inst.active {
                rows.fill(0.0);
                if let Some(jac) = jac.as_deref_mut() {
                    jac[inst.jac_start..inst.jac_start + dim * nc].fill(0.0);
                }
                continue;
            }
            for (row, v) in rows.iter_mut().zip(c.tape.value_at(work, inst.node)) {
                *row = inst.factor * v;
            }
            let Some(jac) = jac.as_deref_mut() else { continue };
            let j = c.tape.jacobian_at(work, inst.node);
            let m = work.columns();
            for r in 0..dim {
                for (k, col) in inst.columns.iter().enumerate() {
                    let mut s = 0.0;
                    for &(l, f) in &col.terms {
                        s += f * j[r * m + l];
                    }
                    jac[inst.jac_start + r * nc + k] = inst.factor * s;
                }
            }
        }
    }

    /// The inputs that are no variable (sensed poses, held DOFs) changed: every context's
    /// constant nodes are computed again at the next evaluation.
    pub fn inputs_changed(&mut self) {
        for work in self.contexts.iter_mut().filter_map(|c| c.work.as_mut()) {
            work.inputs_changed();
        }
    }

    /// Switches instance `instance` on or off (off: it contributes zeros, its rows stay in
    /// the structure); all are on when added.
    pub fn set_active(&mut self, instance: usize, active: bool) {
        let inst = &mut self.instances[instance];
        if inst.active != active {
            inst.active = active;
            self.contexts[inst.context].reselect = true;
        }
    }

    /// Whether instance `instance` is on (see [`Assembly::set_active`]).
    pub fn is_active(&self, instance: usize) -> bool {
        self.instances[instance].active
    }

    /// The rows of an instance in the stacked `f`.
    pub fn rows_of(&self, instance: usize) -> std::ops::Range<usize> {
        let inst = &self.instances[instance];
        let base = match inst.kind {
            RowKind::Residual => 0,
            RowKind::Equality => self.rows[0],
            RowKind::Inequality => self.rows[0] + self.rows[1],
        } + inst.first_row;
        base..base + inst.dim
    }
}
