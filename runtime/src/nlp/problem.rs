//! The interface between a problem and the NLP core.
//!
//! A problem is
//! ```text
//! minimise    cᵀx + Σ_i r_i(x)²
//! subject to  h(x) = 0,  g(x) ≤ 0,  lo ≤ x ≤ hi
//! ```
//! and talks to the solver through the stacked function vector `f = (r, h, g)` of length
//! [`Dims::rows`] and its Jacobian `J = ∂f/∂x`, whose sparsity structure is fixed when the
//! solver is built.

/// Sizes of a problem.
///
/// The stacked function vector is `f = (r_0..r_{R−1}, h_0..h_{E−1}, g_0..g_{I−1})`: row `i` of
/// `f` is residual `i` for `i < R`, equality `i − R` for `R ≤ i < R + E`, and inequality
/// `i − R − E` after that.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Number of decision variables `n`.
    pub vars: usize,
    /// Number of least-squares residuals `R`; the objective holds `Σ r_i²`.
    pub residuals: usize,
    /// Number of equality constraints `E` (`h_i(x) = 0`).
    pub equalities: usize,
    /// Number of inequality constraints `I` (`g_i(x) ≤ 0`).
    pub inequalities: usize,
}

impl Dims {
    /// Rows of the stacked function vector `f = (r, h, g)`: `R + E + I`.
    #[must_use]
    pub fn rows(&self) -> usize {
        self.residuals + self.equalities + self.inequalities
    }

    /// Number of constraint rows `E + I` (the number of Lagrange multipliers).
    #[must_use]
    pub fn constraints(&self) -> usize {
        self.equalities + self.inequalities
    }

    /// The largest violation among `rows` of the stacked values `f`: `|h|` for an equality
    /// row, `max(0, g)` for an inequality row, nothing for a residual row.
    #[must_use]
    pub fn violation(&self, f: &[f64], rows: std::ops::Range<usize>) -> f64 {
        let eq_end = self.residuals + self.equalities;
        // The parts of `rows` (clamped to `f`) among the equality and the inequality rows.
        let end = rows.end.min(f.len());
        let part = |lo: usize, hi: usize| {
            let start = lo.max(rows.start).min(end);
            &f[start..hi.min(end).max(start)]
        };
        let equalities = largest(part(self.residuals, eq_end), f64::abs);
        // From 0, `max(m, g)` is `max(m, max(0, g))`.
        let inequalities = largest(part(eq_end, end), |g| g);
        equalities.max(inequalities)
    }
}

/// `max(0, max_i f(v_i))`, NaN values counting as 0, in four independent running maxima: one
/// running maximum is a chain of dependent comparisons, one per row (the short path's 560
/// speed and acceleration rows on reach.seq).
fn largest(v: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder().iter().fold(0.0, |m: f64, &x| m.max(f(x)));
    let mut lanes = [0.0_f64; 4];
    for chunk in chunks {
        for (lane, &x) in lanes.iter_mut().zip(chunk) {
            *lane = lane.max(f(x));
        }
    }
    (lanes[0].max(lanes[1])).max(lanes[2].max(lanes[3])).max(rest)
}

/// A numerical fault while evaluating a problem (a NaN, a division by zero, a point outside
/// the domain). The solver treats it as "this point is not acceptable": a line-search trial is
/// rejected, and a fault at the start point ends the solve with
/// [`Status::NumericalFailure`](super::Status::NumericalFailure).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("numerical fault in the problem evaluation: {0}")]
pub struct EvalError(pub &'static str);

/// What [`Problem::eval_values`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evaluated {
    /// The values only; the Jacobian buffer is stale.
    Values,
    /// The values and the Jacobian.
    WithJacobian,
}

/// A problem the NLP core can solve. See the [module documentation](self) for the form.
///
/// # Contract
/// - [`dims`](Problem::dims), [`jacobian_structure`](Problem::jacobian_structure),
///   [`constant_jacobian`](Problem::constant_jacobian) and
///   [`hessian_structure`](Problem::hessian_structure) are read once, when a
///   [`Solver`](super::Solver) is built, and must not change while that solver is used with
///   the problem ([`dims`](Problem::dims) is re-checked on every solve).
/// - [`linear_cost`](Problem::linear_cost) and [`bounds`](Problem::bounds) are read at the
///   start of every solve, so they may change between solves.
/// - [`eval`](Problem::eval), [`eval_values`](Problem::eval_values) and
///   [`add_hessian`](Problem::add_hessian) are called inside the solve loop; to keep the solve allocation-free they must not allocate, and they must not
///   panic on any `x` (return [`EvalError`] instead).
///
/// # Example
/// `minimise (x₀ − 1)² + (x₁ − 2)²  s.t.  x₀ + x₁ = 1`:
/// ```
/// use secmpc_runtime::nlp::{Dims, EvalError, Problem, Settings, Solver, Status};
///
/// struct Quadratic;
/// impl Problem for Quadratic {
///     fn dims(&self) -> Dims {
///         Dims { vars: 2, residuals: 2, equalities: 1, inequalities: 0 }
///     }
///     fn jacobian_structure(&self) -> Vec<(usize, usize)> {
///         vec![(0, 0), (1, 1), (2, 0), (2, 1)] // (row, col): r₀, r₁, then h
///     }
///     fn eval(&mut self, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError> {
///         f[0] = x[0] - 1.0;
///         f[1] = x[1] - 2.0;
///         f[2] = x[0] + x[1] - 1.0;
///         jac.copy_from_slice(&[1.0, 1.0, 1.0, 1.0]); // in structure order
///         Ok(())
///     }
/// }
///
/// let mut problem = Quadratic;
/// let mut solver = Solver::new(&problem, Settings::default())?;
/// let mut x = [0.0, 0.0];
/// let stats = solver.solve(&mut problem, &mut x)?;
/// assert_eq!(stats.status, Status::Converged);
/// assert!((x[0] - 0.0).abs() < 1e-6 && (x[1] - 1.0).abs() < 1e-6);
/// # Ok::<(), secmpc_runtime::nlp::NlpError>(())
/// ```
pub trait Problem {
    /// The sizes of the problem.
    fn dims(&self) -> Dims;

    /// The nonzero entries `(row, col)` of the stacked Jacobian `∂(r, h, g)/∂x`, in the order
    /// in which [`eval`](Problem::eval) writes their values. No duplicates.
    fn jacobian_structure(&self) -> Vec<(usize, usize)>;

    /// The values of the last entries of [`jacobian_structure`](Problem::jacobian_structure)
    /// if they never change (the rows of linear constraints, such as the short path's speed
    /// and acceleration limits). A solver reads them once, when it is built, and keeps them in
    /// its Jacobian buffers; [`eval`](Problem::eval) and [`eval_values`](Problem::eval_values)
    /// then get only the entries before them, a `jacobian` of length
    /// `jacobian_structure().len() − constant_jacobian().len()`. Default: none.
    fn constant_jacobian(&self) -> &[f64] {
        &[]
    }

    /// The entries `(a, b)` of the Hessian that [`add_hessian`](Problem::add_hessian) writes,
    /// in its order. `(a, b)` and `(b, a)` denote the same symmetric entry; give each once
    /// (a repeated entry is summed). Empty (the default): the solver uses Gauss-Newton only.
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        Vec::new()
    }

    /// Writes the linear cost vector `c` (length `n`). Default: `c = 0`.
    fn linear_cost(&self, c: &mut [f64]) {
        c.fill(0.0);
    }

    /// Writes the box bounds `lo ≤ x ≤ hi` (length `n` each; `±∞` for none). Default: none.
    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(f64::NEG_INFINITY);
        upper.fill(f64::INFINITY);
    }

    /// Evaluates `f(x) = (r, h, g)` into `values` (length [`Dims::rows`]) and the Jacobian
    /// entries, in [`jacobian_structure`](Problem::jacobian_structure) order, into
    /// `jacobian` (all of them but the [constant](Problem::constant_jacobian) ones).
    ///
    /// # Errors
    /// An [`EvalError`] for a numerical fault. (The solver also rejects non-finite outputs.)
    fn eval(&mut self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) -> Result<(), EvalError>;

    /// Evaluates `f(x)` into `values` at a line-search trial point. The solver asks for the
    /// Jacobian ([`eval`](Problem::eval)) only at a trial it may accept, so a problem whose
    /// Jacobian is the larger part of an evaluation can skip it here and leave `jacobian`
    /// (scratch of the Jacobian's length) as it is. The values must be exactly those `eval`
    /// writes. Returns what was written; the default evaluates both.
    ///
    /// # Errors
    /// As [`eval`](Problem::eval).
    fn eval_values(&mut self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) -> Result<Evaluated, EvalError> {
        self.eval(x, values, jacobian).map(|()| Evaluated::WithJacobian)
    }

    /// Adds exact second-order terms `Σ_k w_k ∇²f_k(x)` over the rows `k` of `f = (r, h, g)`
    /// to `hessian`, one value per [`hessian_structure`](Problem::hessian_structure) entry.
    /// The solver zeroes `hessian` before the call and chooses the weights `w_k = ∂m/∂f_k` of
    /// its merit function `m` (`w = 2r` for residuals; the augmented-Lagrangian multiplier
    /// estimate for constraints, 0 for an inactive inequality). Rows a problem does not model
    /// are simply left out (they stay Gauss-Newton). The solver adds `2JᵀJ`-type terms
    /// itself, and falls back to Gauss-Newton for an iteration in which the result is not
    /// positive definite (or this returns an error). It must not rely on state left by the
    /// last [`eval`](Problem::eval): it may be called after evaluations at other points.
    ///
    /// # Errors
    /// An [`EvalError`] for a numerical fault; the iteration then uses Gauss-Newton.
    fn add_hessian(&mut self, x: &[f64], weights: &[f64], hessian: &mut [f64]) -> Result<(), EvalError> {
        let _ = (x, weights, hessian);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Dims;

    /// `Dims::violation` row by row, as documented.
    fn reference(dims: &Dims, f: &[f64], rows: std::ops::Range<usize>) -> f64 {
        let eq_end = dims.residuals + dims.equalities;
        rows.filter_map(|k| match f.get(k) {
            Some(v) if k >= eq_end => Some(v.max(0.0)),
            Some(v) if k >= dims.residuals => Some(v.abs()),
            _ => None,
        })
        .fold(0.0, f64::max)
    }

    #[test]
    fn violation_is_the_largest_over_the_rows_given() {
        let dims = Dims { vars: 1, residuals: 2, equalities: 3, inequalities: 4 };
        let f = [9.0, -9.0, 0.5, -0.7, 0.1, -2.0, 0.3, f64::NAN, 0.2];
        for start in 0..12 {
            for end in 0..12 {
                assert_eq!(dims.violation(&f, start..end), reference(&dims, &f, start..end), "{start}..{end}");
            }
        }
        assert_eq!(dims.violation(&f, 0..9), 0.7);
        assert_eq!(dims.violation(&f, 5..9), 0.3);
        assert_eq!(dims.violation(&f[..4], 0..9), 0.7, "rows beyond the values are ignored");
    }
}
