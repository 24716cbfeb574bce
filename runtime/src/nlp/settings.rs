//! Tunables of the NLP core, with their defaults in one place ([`Settings::default`]).
//!
//! Names of the authors' optimizer (rai `OptOptions`) are given where an option corresponds
//! to one; see `notes/reference-implementation.md` §2.

use std::time::Duration;

use super::NlpError;

/// Which factorisation solves the Newton system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolver {
    /// Dense for at most [`Settings::dense_threshold`] variables, sparse above.
    #[default]
    Auto,
    /// Dense in-place Cholesky `K = UᵀU` (no fill-reducing ordering).
    Dense,
    /// faer's sparse `LLᵀ` with an AMD ordering; the symbolic analysis is done once, when the
    /// solver is built.
    Sparse,
}

/// Tunables of [`Solver`](super::Solver). Every field is documented with its default and,
/// where there is one, the corresponding rai `OptOptions` name.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Maximum number of Newton steps (line searches) per solve, over all outer iterations.
    /// Default 200. (rai: `stopInners`/`stopEvals` play this role.)
    pub max_iterations: usize,
    /// Maximum number of augmented-Lagrangian multiplier updates per solve. Default 50.
    /// (rai: `stopOuters`.)
    pub max_outer_iterations: usize,
    /// Wall-time budget of one solve, checked before every Newton step but the first: a solve
    /// stops with the current iterate and [`Status::OutOfTime`](super::Status::OutOfTime) when
    /// the time left is less than one step is expected to take (the longest recent step). The
    /// first step always runs, so a budget shorter than a step still makes progress. Default
    /// `None` (no budget).
    pub time_budget: Option<Duration>,
    /// Convergence test on the projected gradient of the (augmented) Lagrangian:
    /// `‖x − Π(x − ∇L)‖∞ ≤ gradient_tolerance · max(1, |f(x)|)` with `f = cᵀx + Σr²`.
    /// Default 1e-9. (rai has `stopGTolerance`, off by default, and stops on the step size
    /// instead, see [`step_tolerance`](Settings::step_tolerance).)
    pub gradient_tolerance: f64,
    /// Feasibility test: `max(|h|∞, max(0, g)∞) ≤ constraint_tolerance`, in the units of `h`
    /// and `g`. Default 1e-8. (rai: a *sum* of violations `< 0.1` counts as feasible.)
    pub constraint_tolerance: f64,
    /// Also accept convergence when an accepted step is at most this long in the ∞-norm.
    /// Default 0 (off: only the gradient test converges). rai's `stopTolerance` is this test
    /// (1e-4 in the timing MPC); it stops early on slowly converging problems.
    pub step_tolerance: f64,
    /// Initial Levenberg damping `β` of every solve: the Newton matrix is `H + βI`, `β` in the
    /// units of `H`. Default 1e-4. (rai: `damping`, which stays constant; 1e-2 in the timing
    /// MPC.)
    pub damping_init: f64,
    /// Smallest damping. Default 1e-12 (small enough for quadratic convergence of exact
    /// Newton, large enough to regularise a singular Gauss-Newton matrix).
    pub damping_min: f64,
    /// Largest damping; a line search that fails at this damping ends the solve with
    /// [`Status::NumericalFailure`](super::Status::NumericalFailure). Default 1e12.
    pub damping_max: f64,
    /// Factor on `β` after a step that needed backtracking, a failed line search or a failed
    /// factorisation. Default 10.
    pub damping_increase: f64,
    /// Factor on `β` after a full step accepted at the first trial. Default 0.1.
    pub damping_decrease: f64,
    /// Maximum ∞-norm of a Newton step (the step is scaled down to it). Default ∞.
    /// (rai: `stepMax`, 1 in the timing MPC.)
    pub max_step: f64,
    /// Armijo constant `σ` of the line search: accept `x⁺` if
    /// `m(x⁺) ≤ m(x) + σ ∇mᵀ(x⁺ − x)` (up to roundoff). Default 1e-4. (rai: `wolfe`, 0.01.)
    pub armijo: f64,
    /// Step-length factor of each backtracking trial. Default 0.5. (rai: `stepDec`.)
    pub backtrack: f64,
    /// Maximum trials of one line search. Default 20. (rai: `stopLineSteps`, 10.)
    pub max_line_search_steps: usize,
    /// Initial penalty `μ` (`μh²`, `μ max(0, g + λ/2μ)²`) of a dual cold start; later solves
    /// continue from the last `μ`. Default 1. (rai: `muInit`.)
    pub mu_init: f64,
    /// Factor on `μ` after an outer iteration that did not shrink the violation by
    /// [`violation_decrease`](Settings::violation_decrease). Default 5. (rai: `muInc`, which
    /// it applies after every outer iteration.)
    pub mu_increase: f64,
    /// Largest penalty. Default 1e6. (rai: `muMax`, 1e4.)
    pub mu_max: f64,
    /// Required shrink factor of the constraint violation per outer iteration; `μ` is
    /// increased when the violation shrinks less. Default 0.05: fast dual convergence of warm
    /// re-solves (6–8 Newton steps on the banded benchmark of `benches/nlp.rs`, against 8–20
    /// with the textbook 0.25) while `μ` settles instead of ratcheting up across solves.
    pub violation_decrease: f64,
    /// The solve ends with [`Status::Infeasible`](super::Status::Infeasible) after this many
    /// consecutive outer iterations at `μ = mu_max` that shrink the violation by less than
    /// 10 %. Default 3.
    pub infeasible_outer_iterations: usize,
    /// A variable within this distance of a bound, with the gradient pointing out of the box,
    /// is held fixed in the Newton system (projected Newton). Default 1e-9.
    pub active_set_tolerance: f64,
    /// Use the problem's exact second-order terms
    /// ([`Problem::add_hessian`](super::Problem::add_hessian)) when it declares any.
    /// Default `true`; `false` gives pure Gauss-Newton.
    pub use_second_order: bool,
    /// Without exact second-order terms, estimate them: every row `k` keeps a secant (SR1)
    /// approximation `B_k ≈ ∇²f_k` on its own columns, updated after each accepted step from
    /// the change of its Jacobian row (partitioned quasi-Newton, Griewank–Toint), and the
    /// Newton matrix gets `Σ_k w_k B_k` (falling back to Gauss-Newton when that is not
    /// positive definite). The approximations persist across solves, so warm re-solves of a
    /// slowly changing problem converge superlinearly where Gauss-Newton is linear — on
    /// problems whose constraint multipliers are large against the costs' curvature.
    /// Default `false`.
    pub secant: bool,
    /// Which factorisation to use. Default [`LinearSolver::Auto`].
    pub linear_solver: LinearSolver,
    /// [`LinearSolver::Auto`] uses the dense path for at most this many variables. Default 96.
    /// The crossover depends on the fill of the factor: on waypoint/short-path-like patterns
    /// (rows of 20 nonzeros in a band of 32, `benches/nlp.rs`) dense takes 0.68–0.86× the
    /// sparse time up to 128 variables and breaks even at 160; on the block-tridiagonal timing
    /// pattern only up to 25 variables (which
    /// [`TimingSettings`](crate::problems::timing::TimingSettings) uses). See
    /// `notes-issue4.md`.
    pub dense_threshold: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            max_outer_iterations: 50,
            time_budget: None,
            gradient_tolerance: 1e-9,
            constraint_tolerance: 1e-8,
            step_tolerance: 0.0,
            damping_init: 1e-4,
            damping_min: 1e-12,
            damping_max: 1e12,
            damping_increase: 10.0,
            damping_decrease: 0.1,
            max_step: f64::INFINITY,
            armijo: 1e-4,
            backtrack: 0.5,
            max_line_search_steps: 20,
            mu_init: 1.0,
            mu_increase: 5.0,
            mu_max: 1e6,
            violation_decrease: 0.05,
            infeasible_outer_iterations: 3,
            active_set_tolerance: 1e-9,
            use_second_order: true,
            secant: false,
            linear_solver: LinearSolver::Auto,
            dense_threshold: 96,
        }
    }
}

impl Settings {
    /// Checks every field for a usable value.
    ///
    /// # Errors
    /// [`NlpError::InvalidSetting`] naming the first bad field.
    pub fn validate(&self) -> Result<(), NlpError> {
        let bad = |name: &'static str, reason: &'static str| Err(NlpError::InvalidSetting { name, reason });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        if self.max_outer_iterations == 0 {
            return bad("max_outer_iterations", "must be at least 1");
        }
        if !positive(self.gradient_tolerance) {
            return bad("gradient_tolerance", "must be finite and > 0");
        }
        if !positive(self.constraint_tolerance) {
            return bad("constraint_tolerance", "must be finite and > 0");
        }
        if !(self.step_tolerance.is_finite() && self.step_tolerance >= 0.0) {
            return bad("step_tolerance", "must be finite and ≥ 0");
        }
        if !positive(self.damping_min) {
            return bad("damping_min", "must be finite and > 0");
        }
        if !(positive(self.damping_max) && self.damping_max >= self.damping_min) {
            return bad("damping_max", "must be finite and ≥ damping_min");
        }
        if !(self.damping_init >= self.damping_min && self.damping_init <= self.damping_max) {
            return bad("damping_init", "must lie in [damping_min, damping_max]");
        }
        if !(self.damping_increase.is_finite() && self.damping_increase > 1.0) {
            return bad("damping_increase", "must be finite and > 1");
        }
        if !(self.damping_decrease > 0.0 && self.damping_decrease <= 1.0) {
            return bad("damping_decrease", "must lie in (0, 1]");
        }
        if !(self.max_step > 0.0) {
            return bad("max_step", "must be > 0 (∞ allowed)");
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("armijo", "must lie in (0, 0.5)");
        }
        if !(self.backtrack > 0.0 && self.backtrack < 1.0) {
            return bad("backtrack", "must lie in (0, 1)");
        }
        if self.max_line_search_steps == 0 {
            return bad("max_line_search_steps", "must be at least 1");
        }
        if !positive(self.mu_init) {
            return bad("mu_init", "must be finite and > 0");
        }
        if !(self.mu_increase.is_finite() && self.mu_increase > 1.0) {
            return bad("mu_increase", "must be finite and > 1");
        }
        if !(positive(self.mu_max) && self.mu_max >= self.mu_init) {
            return bad("mu_max", "must be finite and ≥ mu_init");
        }
        if !(self.violation_decrease > 0.0 && self.violation_decrease < 1.0) {
            return bad("violation_decrease", "must lie in (0, 1)");
        }
        if self.infeasible_outer_iterations == 0 {
            return bad("infeasible_outer_iterations", "must be at least 1");
        }
        if !(self.active_set_tolerance.is_finite() && self.active_set_tolerance >= 0.0) {
            return bad("active_set_tolerance", "must be finite and ≥ 0");
        }
        if let Some(budget) = self.time_budget
            && budget.is_zero()
        {
            return bad("time_budget", "must be > 0 when set");
        }
        Ok(())
    }

    /// Whether a problem with `vars` variables uses the dense factorisation.
    #[must_use]
    pub fn uses_dense(&self, vars: usize) -> bool {
        match self.linear_solver {
            LinearSolver::Auto => vars <= self.dense_threshold,
            LinearSolver::Dense => true,
            LinearSolver::Sparse => false,
        }
    }
}
