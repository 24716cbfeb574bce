//! The short-path problem (paper eq. 18–20): a finely discretised path over a short horizon
//! that tracks the timing-optimal spline ξ* while satisfying the running constraints of the
//! phase active at each step.
//!
//! ```text
//! minimise  Σ_{t=1..T} dt |q_t − ξ*(t·dt)|²  +  w dt Σ_{t=0..T−1} |(q_{t+1} − 2q_t + q_{t−1}) / dt²|²
//! subject to the running constraints of phase k(t) at q_t (velocities (q_t − q_{t−1})/dt),
//!            joint position limits, and the joints' speed and acceleration limits along the
//!            commanded path,
//! ```
//! with `w` the program's `path_smoothness` (eq. 18's α), `q_0` the start configuration and
//! `q_{−1} = q_0 − dt·v_0 + ½dt²·a_0` with the reference's start velocity and acceleration (the
//! past of a path on the reference: without `a_0` the first step would see a kink from zero
//! acceleration, and the optimum would trade tracking to smooth it). Variables are `[q_1 | … | q_T]`. The running constraints of the next few
//! phases are present at every step and switched on or off by the phase timing, so the
//! sparsity pattern is fixed. Objects attached at the current phase move with their frame;
//! all others stay at their sensed poses; DOFs are held at the waypoint solution.
//!
//! # Speed and acceleration limits
//! The host executes the path as the controller commands it: cubic Hermite pieces between the
//! knots `p_0 = q_0, p_t = q_t` (`ShortPath::sample`) with the knot velocities `u_0 = v_0`,
//! `u_t = (q_{t+1} − q_{t−1}) / 2dt` and `u_T = (q_T − q_{T−1}) / dt`. All of these are linear
//! in the variables, and so are the limits that make the whole piece respect
//! `|q̇_j| ≤ vmax_j`, `|q̈_j| ≤ amax_j` (as in the timing problem): the acceleration is linear
//! on a piece, so it is bounded by its values at the two ends; the velocity is a quadratic
//! Bézier curve with control points `u_t`, `3(p_{t+1} − p_t)/dt − u_t − u_{t+1}`, `u_{t+1}`,
//! so it is bounded by them. Each bound is a pair of rows `±e(x)/((1 − m)·limit) − 1 ≤ 0`
//! (`m` = [`LIMIT_MARGIN`]) after the running constraints' rows. A kind of bound no joint has
//! a limit for has no rows; a joint without the limit of a kind others have gets rows
//! `−1 ≤ 0` without Jacobian entries (so that the rows of one kind stay in step with the
//! variables, see [`LimitRows`]).

use nalgebra::{Matrix3, Vector3};

use super::assembly::{Assembly, Dependencies, InstanceSpec, LinearRow, RowKind, RowOrigin};
use crate::distance::Shapes;
use crate::eval::{ConstraintRef, Kind};
use crate::feature::{EvalContext, TapeError};
use crate::geom::{pose_parts, relative_pose};
use crate::kin::{FrameTable, Kinematics, ObjectSource, Scope};
use crate::nlp::{Dims, EvalError, Evaluated, Problem};
use crate::program::{ConstraintKind, DofLayout, Mode, Pose, Program};
use crate::sequence::{ModeState, Sequence};
use crate::spline::hermite;

/// How many phases ahead of the current one the short path carries running constraints for.
pub const PHASES_AHEAD: usize = 3;

/// The short path plans to `1 − LIMIT_MARGIN` of each speed and acceleration limit, so that a
/// solve ending at its constraint tolerance (10⁻⁵ of the limit by default) or at its iteration
/// or time limit slightly outside still commands a motion within the limits.
pub const LIMIT_MARGIN: f64 = 0.01;

/// The data of one short-path solve.
#[derive(Debug, Clone, Copy)]
pub struct ShortPathInputs<'a> {
    /// Start configuration q₀ (the filtered current state).
    pub q0: &'a [f64],
    /// Start velocity v₀.
    pub v0: &'a [f64],
    /// Start acceleration a₀ (the reference's).
    pub a0: &'a [f64],
    /// The reference at the step times: `reference[t·n..]` is ξ*((t+1)·dt).
    pub reference: &'a [f64],
    /// DOF values (held fixed).
    pub dofs: &'a [f64],
    /// The measured configuration, for the relative poses of attached objects.
    pub q_measured: &'a [f64],
    /// Sensed object poses.
    pub objects: &'a [Pose],
    /// Window offset of the phase active at each step (`None`: no running constraints, e.g.
    /// once done).
    pub active_phase: &'a [Option<usize>],
}

/// The short-path problem of one window template.
#[derive(Debug, Clone)]
pub struct ShortPathProblem {
    kin: Kinematics,
    shapes: Shapes,
    n: usize,
    steps: usize,
    dt: f64,
    /// Window offset (0 = current phase) of each instance's phase.
    instance_phase: Vec<usize>,
    attached: Vec<Option<usize>>,
    tables: Vec<FrameTable>,
    assembly: Assembly,
    /// First tracking row and first acceleration row.
    tracking_rows: usize,
    accel_rows: usize,
    q0: Vec<f64>,
    q_prev: Vec<f64>,
    qdot: Vec<f64>,
    dofs: Vec<f64>,
    dof_layout: DofLayout,
    no_dof_columns: Vec<Option<usize>>,
    qdot_column: Option<usize>,
    sensed: Vec<(Vector3<f64>, Matrix3<f64>)>,
    rel: Vec<[f64; 6]>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    scratch: FrameTable,
    /// The speed and acceleration rows, after the assembly's rows and Jacobian entries.
    limits: LimitRows,
    /// The Jacobian entries that never change, the last of the structure: the assembly's
    /// linear rows' (tracking and smoothness), then the limit rows'.
    constant_jacobian: Vec<f64>,
}

/// A linear function of one joint's path `Σ a_k x_k + c_q q_{0,j} + c_v v_{0,j}`: a knot's
/// position or velocity, or a Hermite piece's velocity control point or end acceleration.
#[derive(Debug, Clone, Default)]
struct Linear {
    terms: Vec<(usize, f64)>,
    q0: f64,
    v0: f64,
}

impl Linear {
    /// `Σ c_i · e_i`, with the variable terms merged.
    fn combine(parts: &[(f64, &Linear)]) -> Linear {
        let mut out = Linear::default();
        for &(c, e) in parts {
            out.q0 += c * e.q0;
            out.v0 += c * e.v0;
            for &(k, a) in &e.terms {
                match out.terms.iter_mut().find(|(m, _)| *m == k) {
                    Some(t) => t.1 += c * a,
                    None => out.terms.push((k, c * a)),
                }
            }
        }
        out.terms.retain(|t| t.1 != 0.0);
        out.terms.sort_by_key(|t| t.0);
        out
    }
}

/// The terms of one bounded expression of piece `t`: the variables of steps `t − 2 … t + 1`
/// (`q_{t−1} … q_{t+2}`; step `s`'s variables `x[s·n..(s + 1)·n]` are `q_{s+1}`).
const LIMIT_TERMS: usize = 4;

/// The speed and acceleration rows: for every bounded expression `e = Σ_k c_k x_k + b`
/// (scaled by `1/((1 − m)·limit)`) the pair `e − 1 ≤ 0`, `−e − 1 ≤ 0`: rows `i` and `E + i` of
/// the `2E` rows, expression `i` in the order kind, piece `t`, joint `j` ([`LimitKind`]). The
/// Jacobian entries ([`LimitRows::jacobian`]) are those of rows `0..E` (`c`), then those of rows
/// `E..2E` (`−c`): a constant block, the problem's [`Problem::constant_jacobian`]. The
/// constants `b = c_q q_{0,j} + c_v v_{0,j}` are set per solve from the start state. The rows
/// stay in units of the limit: scaled to unit largest coefficient (joint-position units, like
/// the tracking rows) the fast reach took 2.8 instead of 3.6 short-path iterations per cycle,
/// but a solve that stops early enforces them less — `push` under `box_knocked` commanded
/// 1.012 of an acceleration limit.
///
/// In this order one kind's expressions `t·n + j` read the variables `x[(t − 2 + d)·n + j]`,
/// `d < 4`: the variables shifted by `(d − 2)·n`. So the values are `b + Σ_d c_d ∘ shift_d(x)`,
/// four passes of contiguous products per kind, which vectorise: 3.8 k instead of 10 k
/// instructions per evaluation of reach.seq's short path (280 expressions), whose sums over
/// each expression's own terms gathered one variable at a time.
#[derive(Debug, Clone, Default)]
struct LimitRows {
    n: usize,
    kinds: Vec<LimitKind>,
}

/// One kind of bounded expression (a piece's middle velocity control point, end velocity, start
/// or end acceleration), for every piece and joint: expression `t·n + j`. A kind is present if
/// some joint has its limit; a joint without it has zero coefficients (its rows read
/// `−1 ≤ 0`).
#[derive(Debug, Clone)]
struct LimitKind {
    /// `coefficients[d][t·n + j]`: of `x[(t − 2 + d)·n + j]` (zero where that is no term).
    coefficients: [Vec<f64>; LIMIT_TERMS],
    /// Per expression of the leading pieces that read the start state (the first two: piece
    /// `t` reads `q_{t−1} … q_{t+2}` and `u_t`): the coefficients `c_q`, `c_v` of its joint's.
    /// The later pieces' constants stay 0.
    start_state: Vec<(f64, f64)>,
    /// Per expression: `b`.
    constant: Vec<f64>,
}

impl LimitRows {
    /// Number of rows (two per expression).
    fn len(&self) -> usize {
        2 * self.expressions()
    }

    /// Number of expressions `E`.
    fn expressions(&self) -> usize {
        self.kinds.iter().map(|k| k.constant.len()).sum()
    }

    /// Each expression's Jacobian entries `(column, c)`, in expression order.
    fn entries(&self) -> impl Iterator<Item = impl Iterator<Item = (usize, f64)> + '_> + '_ {
        let n = self.n;
        self.kinds.iter().flat_map(move |kind| {
            (0..kind.constant.len()).map(move |i| {
                kind.coefficients.iter().enumerate().filter(move |(_, c)| c[i] != 0.0).map(move |(d, c)| {
                    // Expression `i = t·n + j` reads `x[(t − 2 + d)·n + j] = x[i + d·n − 2n]`.
                    (i + d * n - 2 * n, c[i])
                })
            })
        })
    }

    /// The Jacobian entries, in [`LimitRows::structure`] order: the coefficients of rows `0..E`,
    /// then their negatives (rows `E..2E`).
    fn jacobian(&self) -> impl Iterator<Item = f64> + '_ {
        let coefficients = || self.entries().flatten().map(|(_, c)| c);
        coefficients().chain(coefficients().map(|c| -c))
    }

    /// The Jacobian structure of the rows, numbered from `first`: rows `0..E`' entries, then
    /// rows `E..2E`'.
    fn structure(&self, first: usize) -> Vec<(usize, usize)> {
        let e = self.expressions();
        (0..2)
            .flat_map(|sign| {
                self.entries()
                    .enumerate()
                    .flat_map(move |(i, terms)| terms.map(move |(k, _)| (first + sign * e + i, k)))
            })
            .collect()
    }

    /// Sets the constants `b` from the start state `q0`, `v0`.
    fn set_start_state(&mut self, q0: &[f64], v0: &[f64]) {
        for kind in &mut self.kinds {
            // One piece's expressions at a time, joint by joint.
            let pieces = kind.constant.chunks_exact_mut(self.n).zip(kind.start_state.chunks_exact(self.n));
            for (b, start_state) in pieces {
                for (((b, &(cq, cv)), &q), &v) in b.iter_mut().zip(start_state).zip(q0).zip(v0) {
                    *b = cq * q + cv * v;
                }
            }
        }
    }

    /// The rows' values at `x` into `values` (length [`LimitRows::len`]).
    fn values(&self, x: &[f64], values: &mut [f64]) {
        let (upper, lower) = values.split_at_mut(self.expressions());
        let mut upper_rest = &mut upper[..];
        for kind in &self.kinds {
            let (e, rest) = std::mem::take(&mut upper_rest).split_at_mut(kind.constant.len());
            upper_rest = rest;
            e.copy_from_slice(&kind.constant);
            // The terms in increasing step, as a sum over each expression's own terms would add
            // them; a missing term adds `0 · x`, exactly nothing (`x` being finite).
            for (d, c) in kind.coefficients.iter().enumerate() {
                // `e[i] += c[i]·x[i + (d − 2)·n]` where that variable exists.
                let (lead, lag) = ((2 - d.min(2)) * self.n, (d.max(2) - 2) * self.n);
                let len = e.len().min(x.len()).saturating_sub(lead + lag);
                let terms = c[lead..lead + len].iter().zip(&x[lag..lag + len]);
                for (e, (&c, &x)) in e[lead..lead + len].iter_mut().zip(terms) {
                    *e += c * x;
                }
            }
        }
        for (u, l) in upper.iter_mut().zip(lower) {
            let e = *u;
            *u = e - 1.0;
            *l = -e - 1.0;
        }
    }
}

/// The speed and acceleration rows of the path of `steps` knots after the start, step `dt`
/// (see the module docs), for joints with the speed and acceleration `limits` (`+∞`: none),
/// each at `1 −`[`LIMIT_MARGIN`] of its limit.
fn limit_rows(limits: &[(f64, f64)], steps: usize, dt: f64) -> LimitRows {
    let n = limits.len();
    // One joint's knots and knot velocities; `Linear` column `s` is step `s`, `q_{s+1}`.
    let position = |t: usize| match t {
        0 => Linear { q0: 1.0, ..Linear::default() },
        _ => Linear { terms: vec![(t - 1, 1.0)], ..Linear::default() },
    };
    let velocity = |t: usize| match t {
        0 => Linear { v0: 1.0, ..Linear::default() },
        t if t < steps => Linear::combine(&[(0.5 / dt, &position(t + 1)), (-0.5 / dt, &position(t - 1))]),
        t => Linear::combine(&[(1.0 / dt, &position(t)), (-1.0 / dt, &position(t - 1))]),
    };
    // Per piece, its four kinds' expressions.
    let pieces: Vec<[Linear; 4]> = (0..steps)
        .map(|t| {
            let (p0, u0, p1, u1) = (position(t), velocity(t), position(t + 1), velocity(t + 1));
            // The piece is linear in its end data: its coefficients are the Hermite piece of
            // each unit datum, `spline::hermite` being the one definition of the cubic.
            let piece = |f: &dyn Fn(f64, f64, f64, f64) -> f64| {
                Linear::combine(&[
                    (f(1.0, 0.0, 0.0, 0.0), &p0),
                    (f(0.0, 1.0, 0.0, 0.0), &u0),
                    (f(0.0, 0.0, 1.0, 0.0), &p1),
                    (f(0.0, 0.0, 0.0, 1.0), &u1),
                ])
            };
            let accel_at = |s: f64| piece(&|a, b, c, d| hermite(a, b, c, d, dt, s).2);
            // The middle Bézier control point of q̇: 2 q̇(dt/2) − (u_t + u_{t+1})/2.
            let middle = piece(&|a, b, c, d| 2.0 * hermite(a, b, c, d, dt, 0.5 * dt).1 - 0.5 * (b + d));
            [middle, u1.clone(), accel_at(0.0), accel_at(dt)]
        })
        .collect();
    let scale = |limit: f64| if limit.is_finite() { 1.0 / ((1.0 - LIMIT_MARGIN) * limit) } else { 0.0 };
    let velocity_scale: Vec<f64> = limits.iter().map(|&(v, _)| scale(v)).collect();
    let acceleration_scale: Vec<f64> = limits.iter().map(|&(_, a)| scale(a)).collect();
    let scales = [&velocity_scale, &velocity_scale, &acceleration_scale, &acceleration_scale];
    let kinds = (0..4)
        .filter(|&k| scales[k].iter().any(|&s| s != 0.0))
        .map(|k| {
            let mut coefficients: [Vec<f64>; LIMIT_TERMS] = std::array::from_fn(|_| vec![0.0; steps * n]);
            let mut start_state = vec![(0.0, 0.0); steps * n];
            for (t, exprs) in pieces.iter().enumerate() {
                let expr = &exprs[k];
                for (j, &s) in scales[k].iter().enumerate() {
                    for &(step, a) in &expr.terms {
                        // A term of steps t − 2 … t + 1 (see `LIMIT_TERMS`).
                        coefficients[step + 2 - t][t * n + j] = s * a;
                    }
                    start_state[t * n + j] = (s * expr.q0, s * expr.v0);
                }
            }
            // Only the leading pieces with a start-state term are set per solve.
            let reading = start_state.iter().rposition(|&c| c != (0.0, 0.0)).map_or(0, |i| i / n.max(1) + 1);
            start_state.truncate(reading * n);
            LimitKind { coefficients, start_state, constant: vec![0.0; steps * n] }
        })
        .collect();
    LimitRows { n, kinds }
}

struct Deps<'a> {
    kin: &'a Kinematics,
    n: usize,
    attached: &'a [Option<usize>],
}

impl Dependencies for Deps<'_> {
    fn frame(&self, frame: usize, out: &mut Vec<usize>) {
        out.extend(self.kin.ancestor_joints(frame).iter().copied().filter(|&j| j < self.n));
        if let Some(f) = self.kin.object_of(frame).and_then(|o| self.attached[o]) {
            self.frame(f, out);
        }
    }

    fn velocity(&self, frame: usize, out: &mut Vec<usize>) {
        let joints = self.kin.ancestor_joints(frame);
        out.extend(joints.iter().copied().filter(|&j| j < self.n));
        out.extend(joints.iter().copied().filter(|&j| j < self.n).map(|j| self.n + j));
    }

    fn dof(&self, _dof: usize, _out: &mut Vec<usize>) {}
}

impl ShortPathProblem {
    /// Builds the problem for the window template starting at virtual index `v0`.
    ///
    /// # Errors
    /// A graph the evaluator cannot run.
    pub fn new(program: &Program, seq: &Sequence, v0: usize, smoothness: f64) -> Result<Self, TapeError> {
        let n = program.joints.len();
        let dt = program.options.step;
        let steps = program.options.short_path_steps();
        let candidates: Vec<usize> =
            (v0..v0 + seq.window_len(v0).clamp(1, PHASES_AHEAD)).map(|v| seq.phase(v)).collect();
        // The frame an object is attached to from the current phase on.
        let attached_to = |o: usize| match seq.mode(v0, o) {
            ModeState { mode: Some(Mode::Attached { frame }), since } if since.is_some_and(|s| s <= v0) => Some(frame),
            _ => None,
        };
        let graphs = candidates.iter().flat_map(|&p| &program.phases[p].running);
        let scope = Scope::new(program, graphs.flat_map(|c| c.graph.frames()), |o, out| out.extend(attached_to(o)));
        let kin = Kinematics::scoped(program, scope);
        let attached: Vec<Option<usize>> =
            kin.scope().objects().iter().map(|&o| attached_to(o).and_then(|f| kin.scope().frame(f))).collect();
        let uses_velocity =
            candidates.iter().flat_map(|&p| &program.phases[p].running).any(|c| c.graph.reads_velocity());
        let m = if uses_velocity { 2 * n } else { n };
        let vars = steps * n;
        let mut assembly = Assembly::new(vars);
        let (w_track, w_acc) = (dt.sqrt(), (smoothness / (dt * dt * dt)).sqrt());
        let tracking_rows = 0;
        for t in 1..=steps {
            for j in 0..n {
                assembly.add_linear(LinearRow { terms: vec![((t - 1) * n + j, 1.0)], weight: w_track, target: 0.0 });
            }
        }
        let accel_rows = steps * n;
        for t in 0..steps {
            for j in 0..n {
                // q_{t+1} − 2 q_t + q_{t−1}; q_0 and q_{−1} are constants (in the target).
                let mut terms = vec![(t * n + j, 1.0)];
                if t >= 1 {
                    terms.push(((t - 1) * n + j, -2.0));
                }
                if t >= 2 {
                    terms.push(((t - 2) * n + j, 1.0));
                }
                assembly.add_linear(LinearRow { terms, weight: w_acc, target: 0.0 });
            }
        }
        let deps = Deps { kin: &kin, n, attached: &attached };
        let mut instance_phase = Vec::new();
        for t in 1..=steps {
            // Local columns: q_t, then q̇_t = (q_t − q_{t−1}) / dt.
            let mut map: Vec<Vec<(usize, f64)>> = (0..n).map(|j| vec![((t - 1) * n + j, 1.0)]).collect();
            if uses_velocity {
                for j in 0..n {
                    let mut v = vec![((t - 1) * n + j, 1.0 / dt)];
                    if t >= 2 {
                        v.push(((t - 2) * n + j, -1.0 / dt));
                    }
                    map.push(v);
                }
            }
            for (offset, &p) in candidates.iter().enumerate() {
                for (k, c) in program.phases[p].running.iter().enumerate() {
                    let kind = if c.kind == ConstraintKind::Eq { RowKind::Equality } else { RowKind::Inequality };
                    let spec = InstanceSpec {
                        graph: &c.graph,
                        context: t - 1,
                        kind,
                        factor: c.scale,
                        local_to_global: &map,
                        deps: &deps,
                        scope: kin.scope(),
                        origin: RowOrigin::Constraint(ConstraintRef { phase: p, kind: Kind::Running, index: k }),
                    };
                    assembly.add_instance(&spec, &program.dofs, m, n)?;
                    instance_phase.push(offset);
                }
            }
        }
        assembly.finish();
        let dof_layout = program.dof_layout();
        let (frames, objects) = (kin.frames(), attached.len());
        let lower = (0..vars).map(|i| program.joints[i % n].lower).collect();
        let joint_limits: Vec<(f64, f64)> =
            program.joints.iter().map(|j| (j.max_velocity, j.max_acceleration)).collect();
        let limits = limit_rows(&joint_limits, steps, dt);
        let upper = (0..vars).map(|i| program.joints[i % n].upper).collect();
        Ok(Self {
            shapes: Shapes::scoped(program, kin.scope()),
            n,
            steps,
            dt,
            instance_phase,
            attached,
            tables: (0..steps).map(|_| FrameTable::new(frames, m)).collect(),
            tracking_rows,
            accel_rows,
            q0: vec![0.0; n],
            q_prev: vec![0.0; n],
            qdot: vec![0.0; n],
            dofs: vec![0.0; program.dof_layout().len()],
            dof_layout,
            no_dof_columns: vec![None; program.dofs.len()],
            qdot_column: uses_velocity.then_some(n),
            sensed: vec![(Vector3::zeros(), Matrix3::identity()); objects],
            rel: vec![[0.0; 6]; objects],
            lower,
            upper,
            scratch: FrameTable::new(frames, 0),
            constant_jacobian: assembly.linear_jacobian().iter().copied().chain(limits.jacobian()).collect(),
            assembly,
            limits,
            kin,
        })
    }

    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Step length [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Sets the data of a solve (see [`ShortPathInputs`]).
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_inputs(&mut self, inputs: &ShortPathInputs<'_>) {
        let ShortPathInputs { q0, v0, a0, reference, dofs, q_measured, objects, active_phase } = *inputs;
        let (n, dt) = (self.n, self.dt);
        self.assembly.inputs_changed();
        self.q0.copy_from_slice(q0);
        for j in 0..n {
            self.q_prev[j] = q0[j] - dt * v0[j] + 0.5 * dt * dt * a0[j];
        }
        for t in 0..self.steps {
            for j in 0..n {
                self.assembly.linear[self.tracking_rows + t * n + j].target = reference[t * n + j];
            }
        }
        for j in 0..n {
            // Row t = 0: q_1 − 2q_0 + q_{−1}; row t = 1: q_2 − 2q_1 + q_0.
            self.assembly.linear[self.accel_rows + j].target = 2.0 * q0[j] - self.q_prev[j];
            if self.steps > 1 {
                self.assembly.linear[self.accel_rows + n + j].target = -q0[j];
            }
        }
        self.limits.set_start_state(q0, v0);
        self.dofs.copy_from_slice(dofs);
        for (sensed, p) in self.sensed.iter_mut().zip(self.kin.scope().objects().iter().filter_map(|&o| objects.get(o)))
        {
            *sensed = pose_parts(p);
        }
        // The measured robot's poses, for the objects it holds.
        if self.attached.iter().any(Option::is_some) {
            self.kin.update_robot_poses(q_measured, &mut self.scratch);
        }
        for o in 0..self.rel.len() {
            if let Some(frame) = self.attached[o] {
                let (t, r) = &self.sensed[o];
                self.rel[o] = relative_pose(self.scratch.pos(frame), self.scratch.rot(frame), t, r);
            }
        }
        // An object that is not held stays where it was sensed at every step of this solve.
        for (o, &(t, r)) in self.sensed.iter().enumerate().filter(|&(o, _)| self.attached[o].is_none()) {
            for table in &mut self.tables {
                self.kin.place_object(o, &ObjectSource::Fixed { t, r }, table);
            }
        }
        let per_step = self.instance_phase.len() / self.steps.max(1);
        for i in 0..self.assembly.instances.len() {
            let t = i / per_step.max(1);
            let active = active_phase.get(t).copied().flatten() == Some(self.instance_phase[i]);
            self.assembly.set_active(i, active);
        }
    }

    /// Which running constraint instance `i` is, and at which step.
    pub fn instance_origin(&self, i: usize) -> (usize, RowOrigin) {
        let inst = &self.assembly.instances[i];
        (inst.context, inst.origin)
    }

    /// The rows of instance `i` in the stacked function.
    pub fn rows_of(&self, i: usize) -> std::ops::Range<usize> {
        self.assembly.rows_of(i)
    }

    /// Number of constraint instances.
    pub fn instances(&self) -> usize {
        self.assembly.instances.len()
    }

    /// Whether instance `i` is switched on for this solve.
    pub fn is_active(&self, i: usize) -> bool {
        self.assembly.is_active(i)
    }
}

impl Problem for ShortPathProblem {
    fn dims(&self) -> Dims {
        let dims = self.assembly.dims();
        Dims { inequalities: dims.inequalities + self.limits.len(), ..dims }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let first = self.assembly.dims().rows();
        let mut structure = self.assembly.structure();
        structure.extend(self.limits.structure(first));
        structure
    }

    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.lower);
        upper.copy_from_slice(&self.upper);
    }

    fn constant_jacobian(&self) -> &[f64] {
        &self.constant_jacobian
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

impl ShortPathProblem {
    /// [`Problem::eval`], or only the values when `jacobian` is `None` (the frames' poses
    /// without their Jacobians, unless a graph reads a velocity: its value needs them).
    /// Non-finite values are left to the solver to reject.
    fn evaluate(&mut self, x: &[f64], values: &mut [f64], mut jacobian: Option<&mut [f64]>) {
        // The linear rows' and the limit rows' Jacobian entries are the problem's constant
        // ones (`Problem::constant_jacobian`); the limit rows' values are a sparse product.
        self.assembly.eval_linear(x, values);
        let (values, limit_values) = values.split_at_mut(self.assembly.dims().rows());
        self.limits.values(x, limit_values);
        if self.assembly.instances.is_empty() {
            // No running constraints: the problem is the tracking and smoothness costs alone.
            return;
        }
        let n = self.n;
        for t in 0..self.steps {
            let q = &x[t * n..(t + 1) * n];
            let prev = if t == 0 { &self.q0[..] } else { &x[(t - 1) * n..t * n] };
            for j in 0..n {
                self.qdot[j] = (q[j] - prev[j]) / self.dt;
            }
            if jacobian.is_some() || self.qdot_column.is_some() {
                self.kin.update_robot(q, &mut self.tables[t]);
            } else {
                self.kin.update_robot_poses(q, &mut self.tables[t]);
            }
            // The objects that are not held were placed by `set_inputs`.
            for (o, &rel) in self.rel.iter().enumerate() {
                if let Some(frame) = self.attached[o] {
                    self.kin.place_object(o, &ObjectSource::Attached { frame, rel, col: None }, &mut self.tables[t]);
                }
            }
            let ctx = EvalContext {
                kin: &self.kin,
                frames: &self.tables[t],
                dofs: &self.dofs,
                dof_offsets: self.dof_layout.offsets(),
                dof_columns: &self.no_dof_columns,
                qdot: &self.qdot,
                qdot_column: self.qdot_column,
                shapes: &self.shapes,
            };
            self.assembly.eval_context(t, &ctx, values, jacobian.as_deref_mut());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{LIMIT_MARGIN, limit_rows};
    use crate::spline::hermite;

    #[test]
    fn the_limit_rows_bound_each_pieces_velocity_control_points_and_end_accelerations() {
        let inf = f64::INFINITY;
        // Joint 1 has no speed limit and joints 0 and 2 no acceleration limit.
        // (speed, acceleration) limits.
        let joints = [(1.5, inf), (inf, 4.0), (2.0, inf)];
        let (n, steps, dt) = (3, 5, 0.1);
        let rows = limit_rows(&joints, steps, dt);
        let (q0, v0) = ([0.1, -0.2, 0.3], [0.5, -1.0, 0.25]);
        let x: Vec<f64> = (0..steps * n).map(|i| (0.37 * i as f64).sin()).collect();
        let mut limits = rows.clone();
        limits.set_start_state(&q0, &v0);
        let mut values = vec![0.0; limits.len()];
        limits.values(&x, &mut values);
        // Every kind has a limited joint: E = 4 kinds × steps × n expressions.
        let e = 4 * steps * n;
        assert_eq!(values.len(), 2 * e);
        // The path's knots and knot velocities (module docs), per joint.
        let p = |t: usize, j: usize| if t == 0 { q0[j] } else { x[(t - 1) * n + j] };
        let u = |t: usize, j: usize| match t {
            0 => v0[j],
            t if t < steps => (p(t + 1, j) - p(t - 1, j)) / (2.0 * dt),
            t => (p(t, j) - p(t - 1, j)) / dt,
        };
        for kind in 0..4 {
            for t in 0..steps {
                for (j, &(max_velocity, max_acceleration)) in joints.iter().enumerate() {
                    let (a, b, c, d) = (p(t, j), u(t, j), p(t + 1, j), u(t + 1, j));
                    let (expr, limit) = match kind {
                        0 => (3.0 * (c - a) / dt - b - d, max_velocity),
                        1 => (d, max_velocity),
                        2 => (hermite(a, b, c, d, dt, 0.0).2, max_acceleration),
                        _ => (hermite(a, b, c, d, dt, dt).2, max_acceleration),
                    };
                    let scaled = if limit.is_finite() { expr / ((1.0 - LIMIT_MARGIN) * limit) } else { 0.0 };
                    let i = (kind * steps + t) * n + j;
                    let tolerance = 1e-9 * (1.0 + scaled.abs());
                    assert!(
                        (values[i] - (scaled - 1.0)).abs() < tolerance,
                        "{kind} {t} {j}: {} vs {scaled}",
                        values[i]
                    );
                    assert!((values[e + i] - (-scaled - 1.0)).abs() < tolerance, "{kind} {t} {j}");
                }
            }
        }
        // The rows are linear in `x` with the declared constant Jacobian.
        let structure = rows.structure(0);
        let jacobian: Vec<f64> = rows.jacobian().collect();
        assert_eq!(structure.len(), jacobian.len());
        for k in 0..x.len() {
            let mut moved = x.clone();
            moved[k] += 1.0;
            let mut shifted = vec![0.0; values.len()];
            limits.values(&moved, &mut shifted);
            let mut column = vec![0.0; values.len()];
            for (&(row, col), &v) in structure.iter().zip(&jacobian) {
                if col == k {
                    column[row] += v;
                }
            }
            for (row, (&after, &before)) in shifted.iter().zip(&values).enumerate() {
                assert!((after - before - column[row]).abs() < 1e-9, "row {row}, column {k}");
            }
        }
        // A joint without a limit has rows without entries, and no kind is present that no
        // joint is limited in.
        let unlimited_row = |row: usize| {
            let (kind, (max_velocity, max_acceleration)) = ((row % e) / (steps * n), joints[row % n]);
            !if kind < 2 { max_velocity } else { max_acceleration }.is_finite()
        };
        assert!(structure.iter().all(|&(row, _)| !unlimited_row(row)));
        let unlimited = limit_rows(&[(1.0, inf)], steps, dt);
        assert_eq!(unlimited.len(), 2 * 2 * steps, "two velocity kinds only");
    }
}
