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
    tape: Tape,
    work: TapeWork,
    pub context: usize,
    pub kind: RowKind,
    /// Multiplies value and Jacobian (scale, or √weight).
    pub factor: f64,
    /// First row within its kind's block.
    first_row: usize,
    columns: Vec<GlobalColumn>,
    jac_start: usize,
    /// An inactive instance contributes zeros (its rows stay in the structure).
    pub active: bool,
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

/// The rows and structure of a problem.
#[derive(Debug, Clone, Default)]
pub struct Assembly {
    pub vars: usize,
    pub linear: Vec<LinearRow>,
    pub instances: Vec<Instance>,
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

    /// Adds a graph instance; `m` is the local column count, `n_joints` the robot joints.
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
        let work = tape.work(m, n_joints);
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
        self.instances.push(Instance {
            tape,
            work,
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
            rows[k] += inst.tape.dim();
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
            for r in 0..inst.tape.dim() {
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
    /// Jacobians in `ctx` are not read, except for velocities).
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
        let (r0, e0) = (self.rows[0], self.rows[0] + self.rows[1]);
        for inst in self.instances.iter_mut().filter(|i| i.context == context) {
            let base = match inst.kind {
                RowKind::Residual => 0,
                RowKind::Equality => r0,
                RowKind::Inequality => e0,
            } + inst.first_row;
            let dim = inst.tape.dim();
            let nc = inst.columns.len();
            if !inst.active {
                values[base..base + dim].fill(0.0);
                if let Some(jac) = jac.as_deref_mut() {
                    jac[inst.jac_start..inst.jac_start + dim * nc].fill(0.0);
                }
                continue;
            }
            let Some(jac) = jac.as_deref_mut() else {
                inst.tape.eval_values(ctx, &mut inst.work);
                let v = inst.tape.value(&inst.work);
                for r in 0..dim {
                    values[base + r] = inst.factor * v[r];
                }
                continue;
            };
            inst.tape.eval(ctx, &mut inst.work);
            let v = inst.tape.value(&inst.work);
            let j = inst.tape.jacobian(&inst.work);
            let m = inst.work.columns();
            for r in 0..dim {
                values[base + r] = inst.factor * v[r];
                for (k, c) in inst.columns.iter().enumerate() {
                    let mut s = 0.0;
                    for &(l, f) in &c.terms {
                        s += f * j[r * m + l];
                    }
                    jac[inst.jac_start + r * nc + k] = inst.factor * s;
                }
            }
        }
    }

    /// The inputs that are no variable (sensed poses, held DOFs) changed: every instance's
    /// constant nodes are computed again at the next evaluation.
    pub fn inputs_changed(&mut self) {
        for inst in &mut self.instances {
            inst.work.inputs_changed();
        }
    }

    /// The rows of an instance in the stacked `f`.
    pub fn rows_of(&self, instance: usize) -> std::ops::Range<usize> {
        let inst = &self.instances[instance];
        let base = match inst.kind {
            RowKind::Residual => 0,
            RowKind::Equality => self.rows[0],
            RowKind::Inequality => self.rows[0] + self.rows[1],
        } + inst.first_row;
        base..base + inst.tape.dim()
    }
}
