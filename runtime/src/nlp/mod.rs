//! Sparse nonlinear least squares with an augmented Lagrangian: the solver core of all three
//! SECMPC sub-problems (waypoints, timing, short path).
//!
//! # Problem
//! ```text
//! minimise    cᵀx + Σ_i r_i(x)²
//! subject to  h(x) = 0,   g(x) ≤ 0,   lo ≤ x ≤ hi
//! ```
//! A problem implements [`Problem`]: its [`Dims`], the fixed sparsity structure of the stacked
//! Jacobian `∂(r, h, g)/∂x`, the cost vector `c`, the bounds, an allocation-free `eval`, and
//! optionally exact second-order terms `Σ_k w_k ∇²f_k` for exact Newton.
//!
//! # Method
//! PHR augmented Lagrangian for `h` and `g`: each outer iteration minimises, for fixed
//! multipliers `λ` and penalty `μ`,
//! ```text
//! m(x) = cᵀx + Σ r_k² + Σ_eq (λ_k h_k + μ h_k²) + Σ_ineq (max(0, λ_k + 2μ g_k)² − λ_k²) / 4μ
//! ```
//! over the box by projected Newton: the Newton matrix is the Gauss-Newton matrix
//! `Jᵀ diag(φ'') J` (`2JᵀJ` for the residuals) plus the problem's optional exact terms plus
//! an adaptive Levenberg damping `βI`, with the rows and columns of variables held at an
//! active bound removed; an Armijo backtracking line search on `m` along the projected path
//! accepts the step. Then `λ_eq ← λ + 2μh`, `λ_ineq ← max(0, λ + 2μg)`, and `μ` grows when
//! the violation did not shrink enough. Details on [`Solver`].
//!
//! The Newton matrix lives in a fixed upper-triangular pattern built once (index maps, no
//! searching per iteration) and is factorised by a dense in-place Cholesky for small problems
//! or by faer's sparse Cholesky, whose symbolic analysis is computed once per solver.
//!
//! # Memory and real-time
//! [`Solver::new`] allocates everything; [`Solver::solve`] allocates nothing, is bounded in
//! iterations and optionally in wall time, and never panics. Multipliers persist across
//! solves (the dual warm start); `x` is the primal warm start and the result.

mod linalg;
mod problem;
mod settings;
mod solver;
mod structure;

pub use problem::{Dims, EvalError, Evaluated, Problem};
pub use settings::{LinearSolver, Settings};
pub use solver::{SolveStats, Solver, Status};

/// Misuse of the NLP core: a bad problem structure, bad settings, or a call that does not fit
/// the solver. (Non-convergence is a [`Status`], not an error.)
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NlpError {
    /// A setting is out of its valid range.
    #[error("invalid setting `{name}`: {reason}")]
    InvalidSetting {
        /// Field name in [`Settings`].
        name: &'static str,
        /// What is required.
        reason: &'static str,
    },
    /// The problem has no variables.
    #[error("the problem has no variables")]
    NoVariables,
    /// A Jacobian structure entry lies outside the stacked Jacobian.
    #[error(
        "Jacobian structure entry {index} = ({row}, {col}) lies outside the {rows}×{cols} \
         stacked Jacobian"
    )]
    JacobianEntryOutOfRange {
        /// Position in the structure list.
        index: usize,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
        /// Rows of the stacked Jacobian.
        rows: usize,
        /// Columns (variables).
        cols: usize,
    },
    /// The Jacobian structure lists an entry twice.
    #[error("the Jacobian structure lists entry ({row}, {col}) twice")]
    DuplicateJacobianEntry {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// [`Problem::constant_jacobian`] has more entries than the Jacobian structure.
    #[error("the constant Jacobian has {constant} entries, more than the structure's {entries}")]
    ConstantJacobianTooLong {
        /// Its length.
        constant: usize,
        /// Entries of the Jacobian structure.
        entries: usize,
    },
    /// A Hessian structure entry lies outside the `n×n` Hessian.
    #[error("Hessian structure entry {index} = ({row}, {col}) lies outside the {n}×{n} Hessian")]
    HessianEntryOutOfRange {
        /// Position in the structure list.
        index: usize,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
        /// Number of variables.
        n: usize,
    },
    /// The problem's dimensions differ from those the solver was built for.
    #[error("the problem has dimensions {got:?}, the solver was built for {expected:?}")]
    DimsMismatch {
        /// Dimensions at build time.
        expected: Dims,
        /// Dimensions now.
        got: Dims,
    },
    /// A slice has the wrong length.
    #[error("`{what}` has length {got}, expected {expected}")]
    WrongLength {
        /// Which argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A value that must be finite is not.
    #[error("{what}[{index}] is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Index of the first bad entry.
        index: usize,
    },
    /// A lower bound exceeds its upper bound, is NaN, or the box is empty at infinity.
    #[error("invalid bounds for variable {index}: [{lower}, {upper}]")]
    InvalidBounds {
        /// Variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A multiplier is not finite, or an inequality multiplier is negative.
    #[error("multiplier {index} is not finite, or is a negative inequality multiplier")]
    InvalidMultiplier {
        /// Position (equalities first).
        index: usize,
    },
    /// faer's sparse symbolic analysis failed.
    #[error("sparse symbolic analysis failed: {0}")]
    Symbolic(String),
    /// A workspace could not be allocated.
    #[error("out of memory while allocating the solver workspace")]
    OutOfMemory,
    /// An internal invariant failed (a bug in the solver, please report).
    #[error("internal error: {0}")]
    Internal(&'static str),
}
