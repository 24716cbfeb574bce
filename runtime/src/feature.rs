//! Evaluation of feature graphs: the value of every node and its exact Jacobian.
//!
//! A [`Tape`] is a graph prepared once (offsets, types); a [`TapeWork`] holds its buffers for a
//! local space of `m` columns. Several graphs evaluated in one context can share a tape
//! ([`Tape::merge`]): a subexpression they have in common is one node, evaluated once. Jacobian rows per value type: a vector of n entries has n rows
//! (∂v/∂x); a rotation has 3 rows, the angular Jacobian ε with `dR = [ε dx]× R`; a pose has 6
//! rows, position then angular. Rules used (J_a denotes the Jacobian of argument a):
//!
//! ```text
//! s·a        J = a J_sᵀ + s J_a            a/s       J = J_a/s − a J_s/s²
//! a·b        J = aᵀJ_b + bᵀJ_a            a×b       J = [a]× J_b − [b]× J_a
//! |a|        J = aᵀJ_a/|a|                a/|a|     J = (I − uuᵀ) J_a/|a|
//! R v        J = −[Rv]× ε_R + R J_v       Rᵀ        ε = −Rᵀ ε_R
//! R₁R₂       ε = ε₁ + R₁ ε₂               R e_i     J = −[R e_i]× ε_R
//! P₁P₂       J_p = J_p1 − [R₁p₂]× ε₁ + R₁J_p2,  ε = ε₁ + R₁ε₂
//! P⁻¹        J_p = −Rᵀ[p]× ε − Rᵀ J_p,  ε = −Rᵀ ε
//! R_a − R_b  column c: −[R_a e_c]× ε_a + [R_b e_c]× ε_b
//! distance   J = n₁ᵀ (J(w₂ on b) − J(w₁ on a)),  J(w on f) = J_p(f) − [w − p_f]× J_ω(f)
//! clearance  min(d, reach): J as for distance where d ≤ reach, else 0
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::distance::Shapes;
use crate::geom::{exp_so3, left_jacobian_so3};
use crate::kin::{FrameTable, Kinematics, Scope};
use crate::program::{Dof, FeatureGraph, Op, ValueType};

/// A feature graph prepared for repeated evaluation.
#[derive(Debug, Clone)]
pub struct Tape {
    nodes: Vec<TapeNode>,
    output: usize,
    vals: usize,
    rows: usize,
    uses_velocity: bool,
}

#[derive(Debug, Clone)]
struct TapeNode {
    op: Op,
    args: [usize; 4],
    nargs: usize,
    ty: ValueType,
    val: usize,
    row: usize,
    /// The value depends on no local column: the Jacobian rows stay zero and are skipped.
    constant: bool,
}

/// Buffers for evaluating one tape in a local space of `m` columns.
#[derive(Debug, Clone)]
pub struct TapeWork {
    m: usize,
    /// The constant nodes' values are current (see [`TapeWork::inputs_changed`]).
    primed: bool,
    /// Per node: evaluated (see [`Tape::select`]); all are, unless selected otherwise.
    needed: Vec<bool>,
    vals: Vec<f64>,
    jac: Vec<f64>,
    scratch_q: Vec<f64>,
    scratch_qd: Vec<f64>,
}

/// Everything a graph can read, for one configuration.
#[derive(Debug, Clone, Copy)]
pub struct EvalContext<'a> {
    pub kin: &'a Kinematics,
    /// Frame poses with Jacobians in the local columns.
    pub frames: &'a FrameTable,
    /// All DOF coordinates, concatenated in program order.
    pub dofs: &'a [f64],
    /// Start of each DOF in `dofs`.
    pub dof_offsets: &'a [usize],
    /// Local column of each DOF's first coordinate; `None` if it is held constant here.
    pub dof_columns: &'a [Option<usize>],
    /// Joint velocities, for `vel(..)`.
    pub qdot: &'a [f64],
    /// Local column of q̇₀ when the velocities are decision variables.
    pub qdot_column: Option<usize>,
    pub shapes: &'a Shapes,
}

/// A graph that cannot be prepared as a tape.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TapeError {
    #[error("feature graph node {0} has more than four arguments")]
    TooManyArgs(usize),
    #[error("feature graph node {node} reads frame #{frame}, which is outside the evaluation's scope")]
    OutOfScope { node: usize, frame: usize },
}

impl Tape {
    /// Prepares a graph (which must be valid for `dofs`, see `Program::validate`) for the
    /// frames of `scope`: the tape reads frames by their local index there.
    ///
    /// # Errors
    /// A node with more than four arguments, or one reading a frame outside the scope.
    pub fn new(graph: &FeatureGraph, dofs: &[Dof], scope: &Scope) -> Result<Tape, TapeError> {
        let types = graph.node_types(dofs);
        let mut tape = Tape::empty();
        for (i, n) in graph.nodes.iter().enumerate() {
            if n.args.len() > 4 {
                return Err(TapeError::TooManyArgs(i));
            }
            let mut args = [0; 4];
            args[..n.args.len()].copy_from_slice(&n.args);
            let ty = types[i];
            let local = |frame: usize| scope.frame(frame).ok_or(TapeError::OutOfScope { node: i, frame });
            let op = match n.op {
                Op::FramePos { frame } => Op::FramePos { frame: local(frame)? },
                Op::FrameRot { frame } => Op::FrameRot { frame: local(frame)? },
                Op::FramePose { frame } => Op::FramePose { frame: local(frame)? },
                Op::FrameVel { frame } => Op::FrameVel { frame: local(frame)? },
                Op::Distance { a, b } => Op::Distance { a: local(a)?, b: local(b)? },
                Op::Clearance { a, b, reach } => Op::Clearance { a: local(a)?, b: local(b)?, reach },
                ref op => op.clone(),
            };
            tape.push(TapeNode { op, args, nargs: n.args.len(), ty, val: 0, row: 0, constant: false });
        }
        tape.output = graph.output;
        tape.uses_velocity = graph.reads_velocity();
        Ok(tape)
    }

    /// Appends a node, placing its value and Jacobian rows after the others'; returns its index.
    fn push(&mut self, node: TapeNode) -> usize {
        let ty = node.ty;
        self.nodes.push(TapeNode { val: self.vals, row: self.rows, ..node });
        self.vals += ty.storage();
        self.rows += ty.tangent();
        self.nodes.len() - 1
    }

    /// Each node's operation (frames by local index) and arguments, in evaluation order.
    pub fn nodes(&self) -> impl Iterator<Item = (&Op, &[usize])> {
        self.nodes.iter().map(|n| (&n.op, &n.args[..n.nargs]))
    }

    /// The output node (of the graph merged last, for a tape of several, see [`Tape::merge`]).
    pub fn output(&self) -> usize {
        self.output
    }

    /// A tape of no graph, to be filled by [`Tape::merge`].
    pub fn empty() -> Tape {
        Tape { nodes: Vec::new(), output: 0, vals: 0, rows: 0, uses_velocity: false }
    }

    /// Appends the nodes of `other` (a tape of the same scope and DOFs) that this tape does not
    /// hold yet, and returns where each node of `other` is here; `other`'s output becomes this
    /// tape's [`Tape::output`]. A node of `other` is one held here if it has the same operation
    /// (constants bit for bit), the same arguments (as merged), the same type and constancy
    /// ([`Tape::mark_constant`]) and `same(here, there)` (the caller's test, e.g. that both
    /// depend on the same columns); its evaluation is then shared, and gives the numbers each
    /// tape would give alone.
    ///
    /// # Memory
    /// Build time only: the search is linear in the nodes held, per node merged.
    pub fn merge(&mut self, other: &Tape, same: impl Fn(usize, usize) -> bool) -> Vec<usize> {
        let mut here = Vec::with_capacity(other.nodes.len());
        for (i, n) in other.nodes.iter().enumerate() {
            let mut args = [0; 4];
            for (a, &b) in args.iter_mut().zip(&n.args[..n.nargs]) {
                *a = here[b];
            }
            let held = self.nodes.iter().enumerate().position(|(h, e)| {
                e.nargs == n.nargs
                    && e.args == args
                    && e.ty == n.ty
                    && e.constant == n.constant
                    && same_op(&e.op, &n.op)
                    && same(h, i)
            });
            here.push(held.unwrap_or_else(|| self.push(TapeNode { args, ..n.clone() })));
        }
        self.uses_velocity |= other.uses_velocity;
        self.output = here[other.output];
        here
    }

    /// Marks node `node` as depending on no local column (a dependency analysis found none,
    /// e.g. a sensed object's position in the short path): its Jacobian rows keep the zeros of
    /// [`Tape::work`] and are not computed, and its value is computed once per set of inputs
    /// (until [`TapeWork::inputs_changed`]).
    pub fn mark_constant(&mut self, node: usize) {
        if let Some(n) = self.nodes.get_mut(node) {
            n.constant = true;
        }
    }

    /// The output's dimension (rows of the residual).
    pub fn dim(&self) -> usize {
        self.dim_at(self.output)
    }

    /// The dimension of node `node`'s value (its Jacobian rows).
    pub fn dim_at(&self, node: usize) -> usize {
        self.nodes[node].ty.tangent()
    }

    /// Evaluates, from now on, only the nodes that `outputs` depend on (every node until
    /// this is called): a tape of several graphs ([`Tape::merge`]) whose outputs are not all
    /// read skips the work of those that are not. The constant nodes are computed again at
    /// the next evaluation.
    ///
    /// # Real-time
    /// No allocation.
    pub fn select(&self, w: &mut TapeWork, outputs: impl IntoIterator<Item = usize>) {
        w.needed.fill(false);
        for o in outputs {
            if let Some(needed) = w.needed.get_mut(o) {
                *needed = true;
            }
        }
        for (i, n) in self.nodes.iter().enumerate().rev() {
            if w.needed[i] {
                for &a in &n.args[..n.nargs] {
                    w.needed[a] = true;
                }
            }
        }
        w.primed = false;
    }

    /// Whether the graph reads joint velocities.
    pub fn uses_velocity(&self) -> bool {
        self.uses_velocity
    }

    /// Buffers for `m` local columns and `n_joints` robot joints.
    pub fn work(&self, m: usize, n_joints: usize) -> TapeWork {
        let mut w = TapeWork {
            m,
            primed: false,
            needed: vec![true; self.nodes.len()],
            vals: vec![0.0; self.vals],
            jac: vec![0.0; self.rows * m],
            scratch_q: vec![0.0; 3 * n_joints],
            scratch_qd: vec![0.0; 3 * n_joints],
        };
        for n in &self.nodes {
            if let Op::Const { value, .. } = &n.op {
                w.vals[n.val..n.val + value.len()].copy_from_slice(value);
            }
        }
        w
    }

    /// Evaluates every node. Afterwards [`TapeWork::value`] and [`TapeWork::jacobian`] hold the
    /// output's value and its Jacobian (rows × m, row-major).
    ///
    /// # Real-time
    /// No allocation.
    pub fn eval(&self, ctx: &EvalContext<'_>, w: &mut TapeWork) {
        self.run(ctx, w, w.m);
    }

    /// [`Tape::eval`] without Jacobians: afterwards [`Tape::value`] holds the output's value
    /// (exactly as `eval` computes it), and the Jacobians are stale.
    ///
    /// # Real-time
    /// No allocation.
    pub fn eval_values(&self, ctx: &EvalContext<'_>, w: &mut TapeWork) {
        self.run(ctx, w, 0);
    }

    /// Evaluates every node with Jacobians of `m` columns (`w.m`, or 0 for none: every
    /// Jacobian slice is then empty).
    fn run(&self, ctx: &EvalContext<'_>, w: &mut TapeWork, m: usize) {
        for (i, n) in self.nodes.iter().enumerate() {
            if !w.needed[i] || n.constant && w.primed {
                continue;
            }
            let m = if n.constant { 0 } else { m };
            match n.op {
                Op::Const { .. } => {}
                Op::FrameVel { frame } => velocity_leaf(n, frame, ctx, w, m),
                _ => compute(n, &self.nodes, w, m, |n, vals, jac| leaf(n, ctx, vals, jac, m)),
            }
        }
        w.primed = true;
    }

    /// The output value after [`Tape::eval`].
    pub fn value<'w>(&self, w: &'w TapeWork) -> &'w [f64] {
        self.value_at(w, self.output)
    }

    /// The output Jacobian after [`Tape::eval`]: `dim()` rows of `m` columns, row-major.
    pub fn jacobian<'w>(&self, w: &'w TapeWork) -> &'w [f64] {
        self.jacobian_at(w, self.output)
    }

    /// The value of node `node` after [`Tape::eval`] (if it was evaluated, see
    /// [`Tape::select`]).
    pub fn value_at<'w>(&self, w: &'w TapeWork, node: usize) -> &'w [f64] {
        let n = &self.nodes[node];
        &w.vals[n.val..n.val + n.ty.storage()]
    }

    /// The Jacobian of node `node` after [`Tape::eval`]: `dim_at(node)` rows of `m` columns,
    /// row-major.
    pub fn jacobian_at<'w>(&self, w: &'w TapeWork, node: usize) -> &'w [f64] {
        let n = &self.nodes[node];
        &w.jac[n.row * w.m..(n.row + n.ty.tangent()) * w.m]
    }
}

impl TapeWork {
    /// Number of local columns.
    pub fn columns(&self) -> usize {
        self.m
    }

    /// The inputs that are no local column (sensed poses, held DOFs) changed: the constant
    /// nodes' values are computed again at the next evaluation.
    pub fn inputs_changed(&mut self) {
        self.primed = false;
    }
}

/// Evaluates a non-leaf operation on constant arguments (for the compiler's constant folding).
/// Returns `None` for leaves (frames, DOFs, distances) or ill-typed arguments.
pub fn fold(op: &Op, args: &[(ValueType, &[f64])]) -> Option<(ValueType, Vec<f64>)> {
    if matches!(
        op,
        Op::FramePos { .. }
            | Op::FrameRot { .. }
            | Op::FramePose { .. }
            | Op::FrameVel { .. }
            | Op::Dof { .. }
            | Op::Distance { .. }
            | Op::Clearance { .. }
    ) || args.len() > 4
    {
        return None;
    }
    let types: Vec<ValueType> = args.iter().map(|a| a.0).collect();
    let ty = crate::program::result_type(op, &types)?;
    if args.iter().any(|(t, v)| t.storage() != v.len()) {
        return None;
    }
    let mut nodes: Vec<TapeNode> = Vec::with_capacity(args.len() + 1);
    let mut vals = Vec::new();
    for (i, (t, v)) in args.iter().enumerate() {
        nodes.push(TapeNode {
            op: Op::Const { ty: *t, value: v.to_vec() },
            args: [0; 4],
            nargs: 0,
            ty: *t,
            val: vals.len(),
            row: i,
            constant: true,
        });
        vals.extend_from_slice(v);
    }
    let mut a = [0; 4];
    for (i, slot) in a.iter_mut().enumerate().take(args.len()) {
        *slot = i;
    }
    let out =
        TapeNode { op: op.clone(), args: a, nargs: args.len(), ty, val: vals.len(), row: args.len(), constant: true };
    vals.resize(vals.len() + ty.storage(), 0.0);
    nodes.push(out.clone());
    let mut w = TapeWork {
        m: 0,
        primed: false,
        needed: vec![true; nodes.len()],
        vals,
        jac: Vec::new(),
        scratch_q: Vec::new(),
        scratch_qd: Vec::new(),
    };
    compute(&out, &nodes, &mut w, 0, |_, _, _| {});
    let value = w.vals[out.val..out.val + ty.storage()].to_vec();
    value.iter().all(|v| v.is_finite()).then_some((ty, value))
}

/// Whether two operations are the same, constants compared bit for bit (`0.0 == -0.0`, but
/// they are different constants).
fn same_op(a: &Op, b: &Op) -> bool {
    match (a, b) {
        (Op::Const { ty: ta, value: va }, Op::Const { ty: tb, value: vb }) => {
            ta == tb && va.len() == vb.len() && same_bits(va, vb)
        }
        _ => a == b,
    }
}

/// Whether two sequences of numbers are the same bit for bit, as far as the shorter goes
/// (`0.0` and `-0.0` differ; a NaN equals itself).
pub(crate) fn same_bits<'a>(a: impl IntoIterator<Item = &'a f64>, b: impl IntoIterator<Item = &'a f64>) -> bool {
    a.into_iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
}

/// Reads argument `k` of a node: its value and Jacobian rows.
fn arg<'a>(
    n: &TapeNode,
    nodes: &[TapeNode],
    k: usize,
    vals: &'a [f64],
    jac: &'a [f64],
    m: usize,
) -> (&'a [f64], &'a [f64]) {
    let a = &nodes[n.args[k]];
    (&vals[a.val..a.val + a.ty.storage()], &jac[a.row * m..(a.row + a.ty.tangent()) * m])
}

fn v3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}

fn mat(s: &[f64]) -> Matrix3<f64> {
    Matrix3::from_column_slice(&s[..9])
}

/// Column c of a 3×m row-major block.
fn col3(j: &[f64], m: usize, c: usize) -> Vector3<f64> {
    Vector3::new(j[c], j[m + c], j[2 * m + c])
}

fn put3(j: &mut [f64], m: usize, c: usize, v: &Vector3<f64>) {
    j[c] = v.x;
    j[m + c] = v.y;
    j[2 * m + c] = v.z;
}

/// Evaluates node `n` into `w` with Jacobians of `m` columns (0: values only); `leaf` handles
/// frames, DOFs and distances.
fn compute(
    n: &TapeNode,
    nodes: &[TapeNode],
    w: &mut TapeWork,
    m: usize,
    leaf: impl FnOnce(&TapeNode, &mut [f64], &mut [f64]),
) {
    let (before_v, rest_v) = w.vals.split_at_mut(n.val);
    let out_v = &mut rest_v[..n.ty.storage()];
    let (before_j, rest_j) = w.jac.split_at_mut(n.row * m);
    let out_j = &mut rest_j[..n.ty.tangent() * m];
    let a = |k: usize| arg(n, nodes, k, before_v, before_j, m);
    match &n.op {
        Op::Const { .. } => {}
        Op::FramePos { .. }
        | Op::FrameRot { .. }
        | Op::FramePose { .. }
        | Op::FrameVel { .. }
        | Op::Dof { .. }
        | Op::Distance { .. }
        | Op::Clearance { .. } => {
            leaf(n, out_v, out_j);
        }
        Op::Add | Op::Sub => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            let sign = if matches!(n.op, Op::Add) { 1.0 } else { -1.0 };
            for (o, (x, y)) in out_v.iter_mut().zip(av.iter().zip(bv)) {
                *o = x + sign * y;
            }
            for (o, (x, y)) in out_j.iter_mut().zip(aj.iter().zip(bj)) {
                *o = x + sign * y;
            }
        }
        Op::Neg => {
            let (av, aj) = a(0);
            for (o, x) in out_v.iter_mut().zip(av) {
                *o = -x;
            }
            for (o, x) in out_j.iter_mut().zip(aj) {
                *o = -x;
            }
        }
        Op::Scale => {
            let ((sv, sj), (av, aj)) = (a(0), a(1));
            let s = sv[0];
            for i in 0..av.len() {
                out_v[i] = s * av[i];
                for c in 0..m {
                    out_j[i * m + c] = av[i] * sj[c] + s * aj[i * m + c];
                }
            }
        }
        Op::Div => {
            let ((av, aj), (sv, sj)) = (a(0), a(1));
            let s = sv[0];
            for i in 0..av.len() {
                out_v[i] = av[i] / s;
                for c in 0..m {
                    out_j[i * m + c] = aj[i * m + c] / s - av[i] * sj[c] / (s * s);
                }
            }
        }
        Op::Dot => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            out_v[0] = av.iter().zip(bv).map(|(x, y)| x * y).sum();
            for c in 0..m {
                out_j[c] = (0..av.len()).map(|i| av[i] * bj[i * m + c] + bv[i] * aj[i * m + c]).sum();
            }
        }
        Op::Cross => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            let (x, y) = (v3(av), v3(bv));
            out_v.copy_from_slice(x.cross(&y).as_slice());
            for c in 0..m {
                let d = x.cross(&col3(bj, m, c)) - y.cross(&col3(aj, m, c));
                put3(out_j, m, c, &d);
            }
        }
        Op::Cross2 => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            out_v[0] = av[0] * bv[1] - av[1] * bv[0];
            for c in 0..m {
                out_j[c] = bv[1] * aj[c] - bv[0] * aj[m + c] + av[0] * bj[m + c] - av[1] * bj[c];
            }
        }
        Op::Norm => {
            let (av, aj) = a(0);
            let norm = av.iter().map(|x| x * x).sum::<f64>().sqrt();
            out_v[0] = norm;
            for c in 0..m {
                out_j[c] =
                    if norm > 0.0 { (0..av.len()).map(|i| av[i] * aj[i * m + c]).sum::<f64>() / norm } else { 0.0 };
            }
        }
        Op::Normalize => {
            let (av, aj) = a(0);
            let norm = av.iter().map(|x| x * x).sum::<f64>().sqrt();
            let inv = if norm > 0.0 { 1.0 / norm } else { 0.0 };
            for i in 0..av.len() {
                out_v[i] = av[i] * inv;
            }
            for c in 0..m {
                let u_dot: f64 = (0..av.len()).map(|i| out_v[i] * aj[i * m + c]).sum();
                for i in 0..av.len() {
                    out_j[i * m + c] = (aj[i * m + c] - out_v[i] * u_dot) * inv;
                }
            }
        }
        Op::Component { index } => {
            let (av, aj) = a(0);
            let i = *index as usize;
            out_v[0] = av[i];
            out_j.copy_from_slice(&aj[i * m..(i + 1) * m]);
        }
        Op::Concat => {
            let (mut vo, mut ro) = (0, 0);
            for k in 0..n.nargs {
                let (av, aj) = a(k);
                out_v[vo..vo + av.len()].copy_from_slice(av);
                out_j[ro..ro + aj.len()].copy_from_slice(aj);
                vo += av.len();
                ro += aj.len();
            }
        }
        Op::Sin | Op::Cos | Op::Sqrt => {
            let (av, aj) = a(0);
            let x = av[0];
            let (v, d) = match n.op {
                Op::Sin => (x.sin(), x.cos()),
                Op::Cos => (x.cos(), -x.sin()),
                _ => {
                    let r = x.max(0.0).sqrt();
                    (r, if r > 0.0 { 0.5 / r } else { 0.0 })
                }
            };
            out_v[0] = v;
            for c in 0..m {
                out_j[c] = d * aj[c];
            }
        }
        Op::RotApply => {
            let ((rv, rj), (vv, vj)) = (a(0), a(1));
            let r = mat(rv);
            let out = r * v3(vv);
            out_v.copy_from_slice(out.as_slice());
            for c in 0..m {
                let d = -out.cross(&col3(rj, m, c)) + r * col3(vj, m, c);
                put3(out_j, m, c, &d);
            }
        }
        Op::RotTranspose => {
            let (rv, rj) = a(0);
            let rt = mat(rv).transpose();
            out_v.copy_from_slice(rt.as_slice());
            for c in 0..m {
                put3(out_j, m, c, &(-(rt * col3(rj, m, c))));
            }
        }
        Op::RotCompose => {
            let ((r1v, r1j), (r2v, r2j)) = (a(0), a(1));
            let r1 = mat(r1v);
            out_v.copy_from_slice((r1 * mat(r2v)).as_slice());
            for c in 0..m {
                put3(out_j, m, c, &(col3(r1j, m, c) + r1 * col3(r2j, m, c)));
            }
        }
        Op::Axis { index } => {
            let (rv, rj) = a(0);
            let i = *index as usize;
            let ax = v3(&rv[3 * i..3 * i + 3]);
            out_v.copy_from_slice(ax.as_slice());
            for c in 0..m {
                put3(out_j, m, c, &(-ax.cross(&col3(rj, m, c))));
            }
        }
        Op::PoseMake => {
            let ((pv, pj), (rv, rj)) = (a(0), a(1));
            out_v[..3].copy_from_slice(pv);
            out_v[3..].copy_from_slice(rv);
            out_j[..3 * m].copy_from_slice(pj);
            out_j[3 * m..].copy_from_slice(rj);
        }
        Op::PosePos => {
            let (pv, pj) = a(0);
            out_v.copy_from_slice(&pv[..3]);
            out_j.copy_from_slice(&pj[..3 * m]);
        }
        Op::PoseRot => {
            let (pv, pj) = a(0);
            out_v.copy_from_slice(&pv[3..]);
            out_j.copy_from_slice(&pj[3 * m..]);
        }
        Op::PoseCompose => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            let (p1, r1, p2, r2) = (v3(av), mat(&av[3..]), v3(bv), mat(&bv[3..]));
            let lever = r1 * p2;
            out_v[..3].copy_from_slice((p1 + lever).as_slice());
            out_v[3..].copy_from_slice((r1 * r2).as_slice());
            let (aw, bw) = (&aj[3 * m..], &bj[3 * m..]);
            for c in 0..m {
                let w1 = col3(aw, m, c);
                let dp = col3(aj, m, c) - lever.cross(&w1) + r1 * col3(bj, m, c);
                let dw = w1 + r1 * col3(bw, m, c);
                put3(&mut out_j[..3 * m], m, c, &dp);
                put3(&mut out_j[3 * m..], m, c, &dw);
            }
        }
        Op::PoseInverse => {
            let (av, aj) = a(0);
            let (p, rt) = (v3(av), mat(&av[3..]).transpose());
            out_v[..3].copy_from_slice((-(rt * p)).as_slice());
            out_v[3..].copy_from_slice(rt.as_slice());
            let aw = &aj[3 * m..];
            for c in 0..m {
                let w = col3(aw, m, c);
                let dp = -(rt * p.cross(&w)) - rt * col3(aj, m, c);
                put3(&mut out_j[..3 * m], m, c, &dp);
                put3(&mut out_j[3 * m..], m, c, &(-(rt * w)));
            }
        }
        Op::PoseApply => {
            let ((pv, pj), (vv, vj)) = (a(0), a(1));
            let (p, r) = (v3(pv), mat(&pv[3..]));
            let rv = r * v3(vv);
            out_v.copy_from_slice((rv + p).as_slice());
            let pw = &pj[3 * m..];
            for c in 0..m {
                let d = col3(pj, m, c) - rv.cross(&col3(pw, m, c)) + r * col3(vj, m, c);
                put3(out_j, m, c, &d);
            }
        }
        Op::RotDiff => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            rot_diff(av, aj, bv, bj, out_v, out_j, m);
        }
        Op::PoseDiff => {
            let ((av, aj), (bv, bj)) = (a(0), a(1));
            for i in 0..3 {
                out_v[i] = av[i] - bv[i];
            }
            for i in 0..3 * m {
                out_j[i] = aj[i] - bj[i];
            }
            rot_diff(&av[3..], &aj[3 * m..], &bv[3..], &bj[3 * m..], &mut out_v[3..], &mut out_j[3 * m..], m);
        }
    }
}

/// vec(R_a − R_b) and its Jacobian (9 rows).
fn rot_diff(av: &[f64], aj: &[f64], bv: &[f64], bj: &[f64], out_v: &mut [f64], out_j: &mut [f64], m: usize) {
    for i in 0..9 {
        out_v[i] = av[i] - bv[i];
    }
    for col in 0..3 {
        let (ca, cb) = (v3(&av[3 * col..]), v3(&bv[3 * col..]));
        for c in 0..m {
            let d = -ca.cross(&col3(aj, m, c)) + cb.cross(&col3(bj, m, c));
            put3(&mut out_j[3 * col * m..], m, c, &d);
        }
    }
}

/// Frames, DOFs, velocities and distances, read from the context, with Jacobians of `m`
/// columns (the table's, or 0 for values only).
fn leaf(n: &TapeNode, ctx: &EvalContext<'_>, out_v: &mut [f64], out_j: &mut [f64], m: usize) {
    let jac = m > 0;
    match n.op {
        Op::FramePos { frame } => {
            out_v.copy_from_slice(ctx.frames.pos(frame).as_slice());
            if jac {
                out_j.copy_from_slice(ctx.frames.jac_p(frame));
            }
        }
        Op::FrameRot { frame } => {
            out_v.copy_from_slice(ctx.frames.rot(frame).as_slice());
            if jac {
                out_j.copy_from_slice(ctx.frames.jac_w(frame));
            }
        }
        Op::FramePose { frame } => {
            out_v[..3].copy_from_slice(ctx.frames.pos(frame).as_slice());
            out_v[3..].copy_from_slice(ctx.frames.rot(frame).as_slice());
            if jac {
                out_j[..3 * m].copy_from_slice(ctx.frames.jac_p(frame));
                out_j[3 * m..].copy_from_slice(ctx.frames.jac_w(frame));
            }
        }
        Op::Dof { dof } => dof_leaf(dof, ctx, out_v, out_j, m),
        Op::Distance { a, b } | Op::Clearance { a, b, .. } => {
            out_j.fill(0.0);
            let reach = match n.op {
                Op::Clearance { reach, .. } => reach,
                _ => f64::INFINITY,
            };
            let Some(c) = ctx.shapes.distance_within(a, b, ctx.frames, reach) else {
                out_v[0] = f64::INFINITY.min(reach);
                return;
            };
            if c.dist > reach {
                out_v[0] = reach;
                return;
            }
            out_v[0] = c.dist;
            let (ra, rb) = (c.point_a - ctx.frames.pos(a), c.point_b - ctx.frames.pos(b));
            let (na, nb) = (ra.cross(&c.normal), rb.cross(&c.normal));
            let (jpa, jwa, jpb, jwb) =
                (ctx.frames.jac_p(a), ctx.frames.jac_w(a), ctx.frames.jac_p(b), ctx.frames.jac_w(b));
            for col in 0..m {
                out_j[col] = c.normal.dot(&col3(jpb, m, col)) + nb.dot(&col3(jwb, m, col))
                    - c.normal.dot(&col3(jpa, m, col))
                    - na.dot(&col3(jwa, m, col));
            }
        }
        _ => {}
    }
}

fn dof_leaf(dof: usize, ctx: &EvalContext<'_>, out_v: &mut [f64], out_j: &mut [f64], m: usize) {
    let off = ctx.dof_offsets[dof];
    let col = ctx.dof_columns[dof].filter(|_| m > 0);
    out_j.fill(0.0);
    if out_v.len() == 12 {
        // A pose DOF: translation t and rotation vector φ; R = exp(φ), ε = J_l(φ) dφ.
        let (t, phi) = (v3(&ctx.dofs[off..]), v3(&ctx.dofs[off + 3..]));
        out_v[..3].copy_from_slice(t.as_slice());
        out_v[3..].copy_from_slice(exp_so3(&phi).as_slice());
        if let Some(c0) = col {
            let jl = left_jacobian_so3(&phi);
            for i in 0..3 {
                out_j[i * m + c0 + i] = 1.0;
                for k in 0..3 {
                    out_j[(3 + i) * m + c0 + 3 + k] = jl[(i, k)];
                }
            }
        }
    } else {
        out_v.copy_from_slice(&ctx.dofs[off..off + out_v.len()]);
        if let Some(c0) = col {
            for i in 0..out_v.len() {
                out_j[i * m + c0 + i] = 1.0;
            }
        }
    }
}

fn velocity_leaf(n: &TapeNode, frame: usize, ctx: &EvalContext<'_>, w: &mut TapeWork, m: usize) {
    let nj = ctx.kin.joints();
    let v = ctx.kin.velocity(frame, ctx.qdot, ctx.frames, &mut w.scratch_q, &mut w.scratch_qd);
    w.vals[n.val..n.val + 3].copy_from_slice(v.as_slice());
    let out_j = &mut w.jac[n.row * m..(n.row + 3) * m];
    out_j.fill(0.0);
    for k in 0..3 {
        for j in 0..nj.min(m) {
            out_j[k * m + j] = w.scratch_q[k * nj + j];
        }
        if let Some(c0) = ctx.qdot_column {
            for j in 0..nj {
                if c0 + j < m {
                    out_j[k * m + c0 + j] = w.scratch_qd[k * nj + j];
                }
            }
        }
    }
}
