//! The solve loop: projected, Levenberg-damped (Gauss-)Newton on the PHR augmented
//! Lagrangian, with an Armijo line search, inside multiplier updates.
//!
//! With multipliers `λ` and penalty `μ`, the merit of one inner minimisation is
//! ```text
//! m(x) = cᵀx + Σ_res r_k² + Σ_eq (λ_k h_k + μ h_k²) + Σ_ineq (max(0, λ_k + 2μ g_k)² − λ_k²) / 4μ
//!      = cᵀx + Σ_k φ_k(f_k(x))
//! ```
//! Each iteration solves, on the free variables `F` (those not held at a bound),
//! ```text
//! (Jᵀ diag(φ'') J + Σ_k φ'_k ∇²f_k + βI)_FF Δ_F = −(c + Jᵀφ')_F,   Δ_fixed = 0,
//! ```
//! with the second-order sum only when the problem provides it (and it is positive definite;
//! otherwise that iteration is Gauss-Newton), then backtracks on `α` until
//! `m(Π(x + αΔ)) ≤ m(x) + σ ∇mᵀ(Π(x + αΔ) − x)` (`Π` projects onto the box) — or, when the
//! change of `m` is within its rounding noise, until the projected gradient decreases. A
//! rejected full step is first solved again with the inequality rows it crossed in its model
//! (`Solver::refine_step`), and the search restarts from that step. The damping `β`
//! shrinks after full steps and grows after backtracking or failed factorisations. After an
//! inner minimisation the multipliers are updated, `λ_eq ← λ + 2μh`,
//! `λ_ineq ← max(0, λ + 2μg)`, and `μ` grows when the violation did not shrink enough.

use std::time::{Duration, Instant};

use super::linalg::Cholesky;
use super::structure::{Secant, Structure};
use super::{Dims, EvalError, Evaluated, NlpError, Problem, Settings};

/// How a solve ended. A status, not an error: the iterate is always returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// The projected Lagrangian gradient and the constraint violation are within tolerance.
    Converged,
    /// The iteration limit (Newton steps or outer iterations) was reached.
    MaxIterations,
    /// The time budget was spent; the current iterate is returned.
    OutOfTime,
    /// The violation stopped shrinking at the largest penalty: the constraints appear
    /// inconsistent. The returned `x` is a (locally) least-violating point.
    Infeasible,
    /// The start point could not be evaluated, no positive-definite Newton matrix or descent
    /// direction was found even at the largest damping, or the line search failed there.
    NumericalFailure,
}

impl Status {
    /// A lower-case name: `converged`, `max_iterations`, `out_of_time`, `infeasible`,
    /// `numerical_failure`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::MaxIterations => "max_iterations",
            Self::OutOfTime => "out_of_time",
            Self::Infeasible => "infeasible",
            Self::NumericalFailure => "numerical_failure",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Statistics of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// How the solve ended.
    pub status: Status,
    /// Newton steps (each one factorisation attempt series and one line search).
    pub iterations: usize,
    /// Inner minimisations, each followed by a multiplier update (0 for a problem without
    /// constraints).
    pub outer_iterations: usize,
    /// Calls of [`Problem::eval`].
    pub evaluations: usize,
    /// Objective `cᵀx + Σ r_i²` at the returned `x` (NaN if it could not be evaluated).
    pub cost: f64,
    /// `max(|h|∞, max(0, g)∞)` at the returned `x` (0 without constraints).
    pub max_violation: f64,
    /// `‖x − Π(x − ∇ℓ)‖∞`, the projected gradient of the Lagrangian
    /// `ℓ = cᵀx + Σr² + λ̃ᵀ(h, g)` at the returned `x`, with `λ̃` the first-order update of the
    /// returned multipliers `λ` there (`λ + 2μh`, `max(0, λ + 2μg)`): the merit's gradient,
    /// which the solve's convergence test reads. A converged solve returns `λ̃` as its
    /// multipliers. Where the solve ended without that gradient at `x` (a failed line search,
    /// a numerical failure), `λ̃ = λ`.
    pub gradient_norm: f64,
    /// Wall time of the solve.
    pub time: Duration,
}

/// Relative rounding noise of the merit: when `|m(x⁺) − m(x)|` is below
/// `MERIT_NOISE · max(1, |m|)` the Armijo comparison carries no information, and the line
/// search accepts `x⁺` only if it lowers the projected gradient instead.
const MERIT_NOISE: f64 = 16.0 * f64::EPSILON;

/// The most times one Newton step is solved again with the inequality rows it crosses
/// ([`Solver::refine_step`]).
const MAX_STEP_REFINEMENTS: usize = 3;

/// Counters and adaptive parameters of one solve.
#[derive(Debug)]
struct Run {
    start: Instant,
    mu: f64,
    damping: f64,
    iterations: usize,
    outer: usize,
    evaluations: usize,
    /// The violation at the current point, when the outer loop computed it there last
    /// (`stats` reuses it).
    violation: Option<f64>,
}

/// A line search's accepted step.
#[derive(Debug, Clone, Copy)]
struct Accepted {
    /// Its length (max-norm).
    length: f64,
    /// Whether it was the first trial (the full step).
    full_step: bool,
    /// The merit and the objective at the accepted point.
    merit: Merit,
}

/// The merit at a point, and its objective `cᵀx + Σ r²`.
#[derive(Debug, Clone, Copy)]
struct Merit {
    value: f64,
    objective: f64,
}

/// Which second-order term the Newton matrix of one iteration gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SecondOrder {
    /// Gauss-Newton only.
    None,
    /// The problem's exact `Σ w_k ∇²f_k`.
    Exact,
    /// The secant estimate `Σ w_k B_k` ([`Settings::secant`]).
    Secant,
}

/// How one inner minimisation ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Inner {
    Converged,
    Stalled,
    MaxIterations,
    OutOfTime,
    NumericalFailure,
}

/// The NLP solver, built once for a problem's dimensions and sparsity structure and then
/// reused for every solve.
///
/// # Memory
/// Every buffer (iterates, Jacobians, the Newton matrix, the factorisation and its
/// workspace, the sparse symbolic analysis) is allocated in [`Solver::new`]; [`Solver::solve`]
/// allocates nothing.
///
/// # Real-time
/// Each solve is bounded by [`Settings::max_iterations`] Newton steps of at most
/// [`Settings::max_line_search_steps`] evaluations each, and optionally by
/// [`Settings::time_budget`].
#[derive(Debug)]
pub struct Solver {
    settings: Settings,
    structure: Structure,
    cholesky: Cholesky,
    cost: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    values: Vec<f64>,
    /// The Jacobian values in structure order: `jac[..varying]` written by every evaluation,
    /// the rest the problem's [constant](Problem::constant_jacobian) entries, written once
    /// (as in `jac_trial`, so that the two can be swapped).
    jac: Vec<f64>,
    varying: usize,
    x_trial: Vec<f64>,
    values_trial: Vec<f64>,
    jac_trial: Vec<f64>,
    weight: Vec<f64>,
    kappa: Vec<f64>,
    grad: Vec<f64>,
    /// Whether `weight` and `grad` are the merit's at the current point.
    grad_current: bool,
    /// The row weights and merit gradient at a line-search trial point.
    weight_trial: Vec<f64>,
    kappa_trial: Vec<f64>,
    grad_trial: Vec<f64>,
    step: Vec<f64>,
    /// The row weights and gradient of the step's model once inequality rows the step
    /// crosses are in it ([`Solver::refine_step`]), and the step before a refinement.
    kappa_model: Vec<f64>,
    weight_model: Vec<f64>,
    grad_model: Vec<f64>,
    step_prev: Vec<f64>,
    fixed: Vec<bool>,
    h_gn: Vec<f64>,
    h_so: Vec<f64>,
    /// Per-row secant Hessian approximations ([`Settings::secant`]; empty when off).
    secant: Secant,
    k_vals: Vec<f64>,
    /// The matrix `cholesky` holds the factor of, if it holds one: a Newton matrix equal to
    /// the last one is not factorised again (reach.seq's short path is the same QP every cycle
    /// while no limit is active: its matrix only changes with the damping).
    k_factored: Vec<f64>,
    factored: bool,
    multipliers: Vec<f64>,
    /// The penalty `μ` the next solve starts with: part of the dual warm start.
    penalty: f64,
    /// How long one Newton iteration is expected to take: the longest recent one, decaying by
    /// 10 % per iteration (kept across solves), so a time budget stops *before* an iteration
    /// that would overrun it rather than after.
    iteration_time: Duration,
}

impl Solver {
    /// Builds a solver for `problem`'s dimensions and structure.
    ///
    /// # Errors
    /// Invalid settings, an invalid structure (out of range, duplicate entries, no
    /// variables), a constant Jacobian longer than the structure or not finite, or a failed
    /// sparse symbolic analysis.
    pub fn new<P: Problem + ?Sized>(problem: &P, settings: Settings) -> Result<Self, NlpError> {
        settings.validate()?;
        let mut structure = Structure::new(problem)?;
        let dims = structure.dims();
        let cholesky = Cholesky::new(structure.pattern(), settings.uses_dense(dims.vars))?;
        let (n, rows) = (dims.vars, dims.rows());
        let (nnz_j, nnz_k) = (structure.jacobian_nnz(), structure.pattern().nnz());
        let mu_init = settings.mu_init;
        let secant = Secant::new(&structure, settings.secant);
        let constant = problem.constant_jacobian();
        if constant.len() > nnz_j {
            return Err(NlpError::ConstantJacobianTooLong { constant: constant.len(), entries: nnz_j });
        }
        if let Some(index) = constant.iter().position(|v| !v.is_finite()) {
            return Err(NlpError::NotFinite { what: "constant Jacobian", index });
        }
        let varying = nnz_j - constant.len();
        let mut jac = vec![0.0; nnz_j];
        jac[varying..].copy_from_slice(constant);
        structure.fix_constant_rows(varying, &jac);
        Ok(Self {
            settings,
            cholesky,
            cost: vec![0.0; n],
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            values: vec![0.0; rows],
            jac_trial: jac.clone(),
            jac,
            varying,
            x_trial: vec![0.0; n],
            values_trial: vec![0.0; rows],
            weight: vec![0.0; rows],
            kappa: vec![0.0; rows],
            grad: vec![0.0; n],
            grad_current: false,
            weight_trial: vec![0.0; rows],
            kappa_trial: vec![0.0; rows],
            grad_trial: vec![0.0; n],
            step: vec![0.0; n],
            kappa_model: vec![0.0; rows],
            weight_model: vec![0.0; rows],
            grad_model: vec![0.0; n],
            step_prev: vec![0.0; n],
            fixed: vec![false; n],
            h_gn: vec![0.0; nnz_k],
            h_so: vec![0.0; structure.hessian_nnz()],
            secant,
            k_vals: vec![0.0; nnz_k],
            k_factored: vec![0.0; nnz_k],
            factored: false,
            multipliers: vec![0.0; dims.constraints()],
            penalty: mu_init,
            iteration_time: Duration::ZERO,
            structure,
        })
    }

    /// The dimensions this solver was built for.
    #[must_use]
    pub fn dims(&self) -> Dims {
        self.structure.dims()
    }

    /// The settings in use.
    #[must_use]
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces the settings; rebuilds the factorisation if the dense/sparse choice changes.
    ///
    /// # Errors
    /// Invalid settings (the old ones are kept), or a failed sparse symbolic analysis.
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), NlpError> {
        settings.validate()?;
        let dense = settings.uses_dense(self.dims().vars);
        if dense != self.cholesky.is_dense() {
            self.cholesky = Cholesky::new(self.structure.pattern(), dense)?;
            self.factored = false;
        }
        self.penalty = self.penalty.max(settings.mu_init).min(settings.mu_max);
        if settings.secant != self.settings.secant {
            self.secant = Secant::new(&self.structure, settings.secant);
        }
        self.settings = settings;
        Ok(())
    }

    /// Sets the limits of the next solves, the settings a real-time caller changes every
    /// cycle: at most `max_iterations` Newton steps (at least 1) within `time_budget` (at
    /// least 1 ns; `None`: no budget). The other settings are kept.
    ///
    /// # Memory
    /// Allocation-free.
    pub fn set_limits(&mut self, max_iterations: usize, time_budget: Option<Duration>) {
        self.settings.max_iterations = max_iterations.max(1);
        self.settings.time_budget = time_budget.map(|b| b.max(Duration::from_nanos(1)));
    }

    /// Whether the Newton system is solved by the dense path.
    #[must_use]
    pub fn uses_dense(&self) -> bool {
        self.cholesky.is_dense()
    }

    /// The Lagrange multipliers: equalities, then inequalities (each `≥ 0`). They persist
    /// across solves as the dual warm start.
    #[must_use]
    pub fn multipliers(&self) -> &[f64] {
        &self.multipliers
    }

    /// Sets the multipliers (equalities, then inequalities).
    ///
    /// # Errors
    /// A wrong length, a non-finite value, or a negative inequality multiplier.
    pub fn set_multipliers(&mut self, multipliers: &[f64]) -> Result<(), NlpError> {
        check_len("multipliers", self.multipliers.len(), multipliers.len())?;
        let eq = self.dims().equalities;
        for (index, &l) in multipliers.iter().enumerate() {
            if !l.is_finite() || (index >= eq && l < 0.0) {
                return Err(NlpError::InvalidMultiplier { index });
            }
        }
        self.multipliers.copy_from_slice(multipliers);
        Ok(())
    }

    /// The penalty `μ` the next solve starts with. It persists across solves with the
    /// multipliers (a warm-started solve needs few multiplier updates only if `μ` is not
    /// reset), starting at [`Settings::mu_init`].
    #[must_use]
    pub fn penalty(&self) -> f64 {
        self.penalty
    }

    /// Sets the penalty the next solve starts with, clamped to `[mu_init, mu_max]` — with
    /// [`Solver::set_multipliers`], a dual warm start carried over from another solver (a
    /// penalty too small for the problem's curvature can make the optimum a saddle of the
    /// augmented Lagrangian, which the solve would then leave).
    pub fn set_penalty(&mut self, mu: f64) {
        if mu.is_finite() {
            self.penalty = mu.clamp(self.settings.mu_init, self.settings.mu_max);
        }
    }

    /// Sets all multipliers to zero and the penalty to [`Settings::mu_init`] (a dual cold
    /// start).
    pub fn reset_multipliers(&mut self) {
        self.multipliers.fill(0.0);
        self.penalty = self.settings.mu_init;
    }

    /// Solves `problem` from `x`, overwriting `x` with the result. The multipliers and the
    /// penalty start from their values after the previous solve (see
    /// [`Solver::multipliers`], [`Solver::penalty`]); after an [`Status::Infeasible`] or
    /// [`Status::NumericalFailure`] solve they are reset.
    ///
    /// # Errors
    /// Only misuse: `problem`'s dimensions differ from those the solver was built for, `x`
    /// has the wrong length or is not finite, the cost is not finite, or a lower bound
    /// exceeds its upper bound. Non-convergence is a [`Status`], not an error.
    ///
    /// # Memory
    /// Allocation-free.
    pub fn solve<P: Problem + ?Sized>(&mut self, problem: &mut P, x: &mut [f64]) -> Result<SolveStats, NlpError> {
        let start = Instant::now();
        self.prepare(problem, x)?;
        let mut run = Run {
            start,
            mu: self.penalty,
            damping: self.settings.damping_init,
            iterations: 0,
            outer: 0,
            evaluations: 1,
            violation: None,
        };
        if evaluate(problem, x, &mut self.values, &mut self.jac[..self.varying]).is_err() {
            self.reset_multipliers();
            return Ok(SolveStats {
                status: Status::NumericalFailure,
                iterations: 0,
                outer_iterations: 0,
                evaluations: 1,
                cost: f64::NAN,
                max_violation: f64::NAN,
                gradient_norm: f64::NAN,
                time: start.elapsed(),
            });
        }
        self.grad_current = false;
        let status = self.outer_loop(problem, x, &mut run);
        let stats = self.stats(x, &run, status);
        self.penalty = run.mu;
        if matches!(status, Status::Infeasible | Status::NumericalFailure) {
            self.reset_multipliers();
        }
        Ok(stats)
    }

    /// Checks the call, reads the cost and bounds, and projects `x` onto the box.
    fn prepare<P: Problem + ?Sized>(&mut self, problem: &P, x: &mut [f64]) -> Result<(), NlpError> {
        let dims = self.dims();
        let got = problem.dims();
        if got != dims {
            return Err(NlpError::DimsMismatch { expected: dims, got });
        }
        check_len("x", dims.vars, x.len())?;
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(NlpError::NotFinite { what: "x", index });
        }
        problem.linear_cost(&mut self.cost);
        if let Some(index) = self.cost.iter().position(|v| !v.is_finite()) {
            return Err(NlpError::NotFinite { what: "linear cost", index });
        }
        problem.bounds(&mut self.lower, &mut self.upper);
        for (index, (&lower, &upper)) in self.lower.iter().zip(&self.upper).enumerate() {
            // Also rejects NaN and an empty box at ±∞.
            if !(lower <= upper && lower < f64::INFINITY && upper > f64::NEG_INFINITY) {
                return Err(NlpError::InvalidBounds { index, lower, upper });
            }
        }
        for ((v, &lo), &hi) in x.iter_mut().zip(&self.lower).zip(&self.upper) {
            *v = project(*v, lo, hi);
        }
        Ok(())
    }

    /// Alternates inner minimisations and multiplier updates until a final status.
    fn outer_loop<P: Problem + ?Sized>(&mut self, problem: &mut P, x: &mut [f64], run: &mut Run) -> Status {
        let constrained = self.dims().constraints() > 0;
        // The first outer iteration never raises μ: after a warm start the violation at the
        // start point is already tiny, and comparing against it would ratchet μ up every solve.
        let mut violation_prev = f64::INFINITY;
        let mut stalled = 0;
        loop {
            run.violation = None;
            let inner = self.minimise(problem, x, run);
            match inner {
                Inner::MaxIterations => return Status::MaxIterations,
                Inner::OutOfTime => return Status::OutOfTime,
                Inner::NumericalFailure => return Status::NumericalFailure,
                Inner::Converged | Inner::Stalled => {}
            }
            if !constrained {
                return if inner == Inner::Converged { Status::Converged } else { Status::NumericalFailure };
            }
            let violation = self.violation();
            // The point does not move before a return below.
            run.violation = Some(violation);
            self.update_multipliers(run.mu);
            run.outer += 1;
            if inner == Inner::Converged && violation <= self.settings.constraint_tolerance {
                return Status::Converged;
            }
            if run.outer >= self.settings.max_outer_iterations {
                return Status::MaxIterations;
            }
            if violation > self.settings.violation_decrease * violation_prev {
                if run.mu >= self.settings.mu_max {
                    stalled = if violation >= 0.9 * violation_prev { stalled + 1 } else { 0 };
                    if stalled >= self.settings.infeasible_outer_iterations {
                        return Status::Infeasible;
                    }
                }
                run.mu = (run.mu * self.settings.mu_increase).min(self.settings.mu_max);
            } else {
                stalled = 0;
            }
            violation_prev = violation;
        }
    }

    /// Minimises the merit for fixed `λ`, `μ` from `x` (already evaluated into `values`).
    fn minimise<P: Problem + ?Sized>(&mut self, problem: &mut P, x: &mut [f64], run: &mut Run) -> Inner {
        let use_second_order = self.settings.use_second_order && !self.h_so.is_empty();
        let use_secant = !use_second_order && self.secant.is_on();
        let mut iteration_start: Option<Instant> = None;
        // The merit at `x` when the line search has just computed it there.
        let mut merit_known: Option<Merit> = None;
        loop {
            if let Some(t0) = iteration_start.take() {
                self.iteration_time = t0.elapsed().max(self.iteration_time.mul_f64(0.9));
            }
            self.set_row_weights(run.mu);
            let Merit { value: merit, objective } =
                merit_known.take().unwrap_or_else(|| self.merit(x, &self.values, run.mu));
            self.structure.gradient(&self.cost, &self.weight, &self.jac, &mut self.grad);
            self.grad_current = true;
            let pg = projected_norm(x, &self.grad, &self.lower, &self.upper);
            let scale = objective.abs().max(1.0);
            if pg <= self.settings.gradient_tolerance * scale {
                return Inner::Converged;
            }
            if run.iterations >= self.settings.max_iterations {
                return Inner::MaxIterations;
            }
            // A budget stops before an iteration that would overrun it. The first iteration of
            // a solve always runs, so a budget shorter than one iteration still makes progress
            // (and the solve ends `OutOfTime` after one iteration).
            if let Some(budget) = self.settings.time_budget
                && run.iterations > 0
                && run.start.elapsed() + self.iteration_time > budget
            {
                return Inner::OutOfTime;
            }
            iteration_start = Some(Instant::now());
            run.iterations += 1;
            self.mark_active(x, pg);
            self.structure.gauss_newton(&self.kappa, &self.jac, &mut self.h_gn);
            let second = if use_second_order {
                self.h_so.fill(0.0);
                let ok = problem.add_hessian(x, &self.weight, &mut self.h_so).is_ok()
                    && self.h_so.iter().all(|v| v.is_finite());
                if ok { SecondOrder::Exact } else { SecondOrder::None }
            } else if use_secant {
                SecondOrder::Secant
            } else {
                SecondOrder::None
            };
            let Some(second) = self.newton_step(second, run) else {
                return Inner::NumericalFailure;
            };
            match self.line_search(problem, x, merit, pg, second, run) {
                Some(Accepted { length, full_step, merit }) => {
                    merit_known = Some(merit);
                    run.damping = if full_step {
                        (run.damping * self.settings.damping_decrease).max(self.settings.damping_min)
                    } else {
                        (run.damping * self.settings.damping_increase).min(self.settings.damping_max)
                    };
                    if length <= self.settings.step_tolerance {
                        return Inner::Converged;
                    }
                }
                None => {
                    run.damping *= self.settings.damping_increase;
                    if run.damping > self.settings.damping_max {
                        return Inner::Stalled;
                    }
                }
            }
        }
    }

    /// Shrinks the step to [`Settings::max_step`] (max-norm) and returns its length.
    fn limit_step(&mut self) -> f64 {
        let longest = self.step.iter().fold(0.0_f64, |m, s| m.max(s.abs()));
        if longest > self.settings.max_step {
            let shrink = self.settings.max_step / longest;
            self.step.iter_mut().for_each(|s| *s *= shrink);
        }
        longest.min(self.settings.max_step)
    }

    /// Factorises the damped Newton matrix (with the second-order term if requested and
    /// positive definite, else Gauss-Newton, raising the damping until it factorises) and
    /// solves for the step. Returns the second-order term used, or `None` if no descent step
    /// exists up to the largest damping.
    fn newton_step(&mut self, mut second: SecondOrder, run: &mut Run) -> Option<SecondOrder> {
        loop {
            if self.solve_newton_system(second, run.damping, false) {
                return Some(second);
            }
            if second != SecondOrder::None {
                second = SecondOrder::None;
                continue;
            }
            run.damping = (run.damping * self.settings.damping_increase).max(self.settings.damping_init);
            if run.damping > self.settings.damping_max {
                return None;
            }
        }
    }

    /// Factorises `K` (from `h_gn`; unless the factor held is of this very matrix) and solves
    /// `K Δ = −g` with `g` the merit gradient, or the model's gradient `grad_model` if
    /// `model`; true if `Δ` is finite and descends the merit.
    fn solve_newton_system(&mut self, second: SecondOrder, damping: f64, model: bool) -> bool {
        self.newton_matrix(second, damping);
        if !(self.factored && self.k_vals == self.k_factored) {
            self.factored = self.cholesky.factorize(self.structure.pattern(), &self.k_vals).is_ok();
            if !self.factored {
                return false;
            }
            self.k_factored.copy_from_slice(&self.k_vals);
        }
        let rhs = if model { &self.grad_model } else { &self.grad };
        for ((s, &g), &fixed) in self.step.iter_mut().zip(rhs).zip(&self.fixed) {
            *s = if fixed { 0.0 } else { -g };
        }
        self.cholesky.solve_in_place(&mut self.step);
        let slope: f64 = self.step.iter().zip(&self.grad).map(|(s, g)| s * g).sum();
        slope < 0.0 && self.step.iter().all(|s| s.is_finite())
    }

    /// Puts the inequality rows the rejected full step crossed into the step's model, and
    /// solves for the step again. True if the step changed.
    ///
    /// The Gauss-Newton model leaves out an inactive inequality row (`λ + 2μg < 0`, where its
    /// merit term is flat), so a step may cross it far: the merit there grows like `μ g²` and
    /// the line search backtracks many times (push.seq's short path: the tool driven past the
    /// box it must stay behind, 74 evaluations in 13 steps). On the rows' linearisation
    /// `g + J Δ` the merit is a convex piecewise quadratic in `Δ`, minimised here by
    /// semismooth Newton (a primal-dual active-set iteration): the model holds the rows active
    /// at the rejected trial point (`values_trial`), then those predicted active at `x + Δ`,
    /// each with `κ = 2μ` and the unclipped weight `λ + 2μg` — 2μ times its distance to the
    /// activation point, so the model's gradient at `Δ = 0` is still the merit's — and the
    /// step is solved again until that set stops changing, at most [`MAX_STEP_REFINEMENTS`]
    /// times. A system that fails to factorise or to descend keeps the step before it. Only a
    /// rejected full step pays for this: an accepted one costs nothing extra. The model's
    /// Gauss-Newton matrix and gradient are the iteration's (`h_gn`, `grad`) plus the terms of
    /// the rows that entered or left, so a pass costs those rows and one factorisation.
    fn refine_step(&mut self, second: SecondOrder, run: &Run) -> bool {
        let dims = self.dims();
        let first_inequality = dims.residuals + dims.equalities;
        self.kappa_model.copy_from_slice(&self.kappa);
        self.weight_model.copy_from_slice(&self.weight);
        self.grad_model.copy_from_slice(&self.grad);
        let mut changed = false;
        for pass in 0..MAX_STEP_REFINEMENTS {
            let mut entered_or_left = false;
            for k in first_inequality..dims.rows() {
                if self.kappa[k] != 0.0 {
                    continue;
                }
                let g = if pass == 0 {
                    self.values_trial[k]
                } else {
                    self.values[k] + self.structure.row_times(k, &self.jac, &self.step)
                };
                let l = self.multipliers[k - dims.residuals];
                let active = l + 2.0 * run.mu * g > 0.0;
                if active == (self.kappa_model[k] != 0.0) {
                    continue;
                }
                let (kappa, weight) =
                    if active { (2.0 * run.mu, l + 2.0 * run.mu * self.values[k]) } else { (0.0, 0.0) };
                self.structure.add_row_outer(k, kappa - self.kappa_model[k], &self.jac, &mut self.h_gn);
                self.structure.add_row(k, weight - self.weight_model[k], &self.jac, &mut self.grad_model);
                (self.kappa_model[k], self.weight_model[k]) = (kappa, weight);
                entered_or_left = true;
            }
            if !entered_or_left {
                break;
            }
            self.step_prev.copy_from_slice(&self.step);
            if !self.solve_newton_system(second, run.damping, true) {
                self.step.copy_from_slice(&self.step_prev);
                break;
            }
            changed = true;
        }
        changed
    }

    /// `K = H_GN (+ S) + βI`, with the rows and columns of fixed variables set to identity.
    fn newton_matrix(&mut self, second: SecondOrder, damping: f64) {
        self.k_vals.copy_from_slice(&self.h_gn);
        match second {
            SecondOrder::Exact => self.structure.add_second_order(&self.h_so, &mut self.k_vals),
            SecondOrder::Secant => self.secant.add_to(&self.structure, &self.weight, &mut self.k_vals),
            SecondOrder::None => {}
        }
        let pattern = self.structure.pattern();
        for &d in pattern.diag() {
            self.k_vals[d] += damping;
        }
        if self.fixed.iter().any(|&f| f) {
            let (col_ptr, row_idx) = (pattern.col_ptr(), pattern.row_idx());
            for (j, &fixed_j) in self.fixed.iter().enumerate() {
                for slot in col_ptr[j]..col_ptr[j + 1] {
                    let i = row_idx[slot];
                    if fixed_j || self.fixed[i] {
                        self.k_vals[slot] = if i == j { 1.0 } else { 0.0 };
                    }
                }
            }
        }
    }

    /// Backtracking Armijo search along the projected path `Π(x + αΔ)` (`pg`: the projected
    /// gradient norm at `x`), the step first limited to [`Settings::max_step`]. A rejected
    /// full step is refined once ([`Solver::refine_step`], with the second-order term
    /// `second` of its system) and the search starts again from the refined full step. On
    /// success `x`, `values` and `jac` hold the accepted point.
    fn line_search<P: Problem + ?Sized>(
        &mut self,
        problem: &mut P,
        x: &mut [f64],
        merit: f64,
        pg: f64,
        second: SecondOrder,
        run: &mut Run,
    ) -> Option<Accepted> {
        let noise = MERIT_NOISE * merit.abs().max(1.0);
        let mut length = self.limit_step();
        let mut alpha = 1.0;
        let mut refinable = self.dims().inequalities > 0;
        let mut full = 0;
        for trial in 0..self.settings.max_line_search_steps {
            for i in 0..x.len() {
                self.x_trial[i] = project(x[i] + alpha * self.step[i], self.lower[i], self.upper[i]);
            }
            run.evaluations += 1;
            // The full step is usually accepted (three times in four on push.seq's short path),
            // so it is evaluated with its Jacobian; a backtracking trial first for its values.
            let jac_trial = &mut self.jac_trial[..self.varying];
            let evaluated = if trial == full {
                evaluate(problem, &self.x_trial, &mut self.values_trial, jac_trial).map(|()| Evaluated::WithJacobian)
            } else {
                evaluate_values(problem, &self.x_trial, &mut self.values_trial, jac_trial)
            };
            if let Ok(evaluated) = evaluated {
                let trial_merit = self.merit(&self.x_trial, &self.values_trial, run.mu);
                let m = trial_merit.value;
                let slope: f64 =
                    self.grad.iter().zip(self.x_trial.iter().zip(x.iter())).map(|(g, (xt, x0))| g * (xt - x0)).sum();
                let decrease = m <= merit + self.settings.armijo * slope;
                // A trial that may be accepted needs its Jacobian: for the gradient test, and as
                // the next iterate's.
                let candidate = (decrease || (m - merit).abs() <= noise)
                    && (evaluated == Evaluated::WithJacobian || {
                        run.evaluations += 1;
                        evaluate(problem, &self.x_trial, &mut self.values_trial, &mut self.jac_trial[..self.varying])
                            .is_ok()
                    });
                let accept = candidate && (decrease || self.trial_gradient_norm(run.mu) < pg);
                if accept {
                    if self.secant.is_on() {
                        self.secant.update(&self.structure, x, &self.x_trial, &self.jac, &self.jac_trial);
                    }
                    x.copy_from_slice(&self.x_trial);
                    self.grad_current = false;
                    std::mem::swap(&mut self.values, &mut self.values_trial);
                    std::mem::swap(&mut self.jac, &mut self.jac_trial);
                    return Some(Accepted { length: alpha * length, full_step: trial == full, merit: trial_merit });
                }
                if trial == full && refinable {
                    refinable = false;
                    if self.refine_step(second, run) {
                        length = self.limit_step();
                        full = trial + 1;
                        continue;
                    }
                }
            }
            alpha *= self.settings.backtrack;
        }
        None
    }

    /// Holds at their bound the variables within the active-set tolerance whose gradient
    /// points out of the box (`lo = hi` always).
    fn mark_active(&mut self, x: &[f64], pg: f64) {
        let eps = self.settings.active_set_tolerance.min(pg);
        let bounds = self.lower.iter().zip(&self.upper);
        for ((fixed, (&x, &g)), (&lo, &hi)) in self.fixed.iter_mut().zip(x.iter().zip(&self.grad)).zip(bounds) {
            // `&` and `|`, not `&&` and `||`: no branches.
            *fixed = (lo == hi) | ((x - lo <= eps) & (g > 0.0)) | ((hi - x <= eps) & (g < 0.0));
        }
    }

    /// The merit at `x` with row values `values`.
    fn merit(&self, x: &[f64], values: &[f64], mu: f64) -> Merit {
        let dims = self.dims();
        let (eq, ineq) = values[dims.residuals..].split_at(dims.equalities);
        let (l_eq, l_in) = self.multipliers.split_at(dims.equalities);
        let equalities = sum_pairs(eq, l_eq, |h, l| l * h + mu * h * h);
        // Σ (t² − λ²) / 4μ, divided once: a division per row was most of the merit's cost
        // on the short path, whose speed and acceleration rows are mostly inactive (t = λ = 0).
        let inequalities = sum_pairs(ineq, l_in, |g, l| {
            let t = (l + 2.0 * mu * g).max(0.0);
            t * t - l * l
        });
        let objective = self.objective(x, values);
        Merit { value: objective + equalities + inequalities / (4.0 * mu), objective }
    }

    /// The row weights `w = φ'`, `κ = φ''` at the current point.
    fn set_row_weights(&mut self, mu: f64) {
        row_weights(self.structure.dims(), &self.values, &self.multipliers, mu, &mut self.weight, &mut self.kappa);
    }

    /// The projected merit gradient at the line-search trial point (the current point's row
    /// weights are kept: a refinement of the step still needs them).
    fn trial_gradient_norm(&mut self, mu: f64) -> f64 {
        row_weights(
            self.structure.dims(),
            &self.values_trial,
            &self.multipliers,
            mu,
            &mut self.weight_trial,
            &mut self.kappa_trial,
        );
        self.structure.gradient(&self.cost, &self.weight_trial, &self.jac_trial, &mut self.grad_trial);
        projected_norm(&self.x_trial, &self.grad_trial, &self.lower, &self.upper)
    }

    /// `λ_eq ← λ + 2μh`, `λ_ineq ← max(0, λ + 2μg)` at the current point.
    fn update_multipliers(&mut self, mu: f64) {
        let dims = self.dims();
        let (eq, ineq) = self.values[dims.residuals..].split_at(dims.equalities);
        let (l_eq, l_in) = self.multipliers.split_at_mut(dims.equalities);
        for (l, &h) in l_eq.iter_mut().zip(eq) {
            *l += 2.0 * mu * h;
        }
        for (l, &g) in l_in.iter_mut().zip(ineq) {
            *l = (*l + 2.0 * mu * g).max(0.0);
        }
    }

    /// `cᵀx + Σ r²`.
    fn objective(&self, x: &[f64], values: &[f64]) -> f64 {
        let res = &values[..self.dims().residuals];
        sum_pairs(&self.cost, x, |c, x| c * x) + sum_pairs(res, res, |r, _| r * r)
    }

    /// `max(|h|∞, max(0, g)∞)` at the current point.
    fn violation(&self) -> f64 {
        let dims = self.dims();
        dims.violation(&self.values, dims.residuals..dims.rows())
    }

    /// Final statistics, with the merit's gradient at `x` if it is current there (the
    /// Lagrangian's at the multipliers' first-order update, see [`SolveStats::gradient_norm`]),
    /// else the Lagrangian's at the current multipliers.
    fn stats(&mut self, x: &[f64], run: &Run, status: Status) -> SolveStats {
        // The merit's row weights at the point its gradient was last computed at are `2r`,
        // `λ + 2μh`, `max(0, λ + 2μg)`: a converged solve updated the multipliers to exactly
        // those, and one stopped at its iteration or time limit did not move since.
        if !self.grad_current {
            let r = self.dims().residuals;
            let (residual_weights, constraint_weights) = self.weight.split_at_mut(r);
            for (w, &v) in residual_weights.iter_mut().zip(&self.values) {
                *w = 2.0 * v;
            }
            constraint_weights.copy_from_slice(&self.multipliers);
            self.structure.gradient(&self.cost, &self.weight, &self.jac, &mut self.grad);
        }
        SolveStats {
            status,
            iterations: run.iterations,
            outer_iterations: run.outer,
            evaluations: run.evaluations,
            cost: self.objective(x, &self.values),
            max_violation: run.violation.unwrap_or_else(|| self.violation()),
            gradient_norm: projected_norm(x, &self.grad, &self.lower, &self.upper),
            time: run.start.elapsed(),
        }
    }
}

/// The merit's row derivatives at row values `values`: `w = φ'`, `κ = φ''` (`2r`, 2 for
/// residuals; `λ + 2μh`, `2μ` for equalities; `max(0, λ + 2μg)` and `2μ` or 0 for
/// inequalities).
fn row_weights(dims: Dims, values: &[f64], multipliers: &[f64], mu: f64, weight: &mut [f64], kappa: &mut [f64]) {
    let (r, e) = (dims.residuals, dims.equalities);
    let (l_eq, l_in) = multipliers.split_at(e);
    let (v_res, v) = values.split_at(r);
    let (v_eq, v_in) = v.split_at(e);
    let (w_res, w) = weight.split_at_mut(r);
    let (w_eq, w_in) = w.split_at_mut(e);
    let (k_res, k) = kappa.split_at_mut(r);
    let (k_eq, k_in) = k.split_at_mut(e);
    for ((w, kk), &v) in w_res.iter_mut().zip(k_res).zip(v_res) {
        (*w, *kk) = (2.0 * v, 2.0);
    }
    // An equality's weight is `t = λ + 2μh` whatever its sign; an inequality's only where
    // active. (One loop per kind: a single loop testing each row's kind took 27 % more
    // instructions on reach.seq.)
    for (((w, kk), &v), &l) in w_eq.iter_mut().zip(k_eq).zip(v_eq).zip(l_eq) {
        (*w, *kk) = (l + 2.0 * mu * v, 2.0 * mu);
    }
    // Without a branch, so that the loop vectorises (`t.max(0.0)` is `t` or a zero).
    for (((w, kk), &v), &l) in w_in.iter_mut().zip(k_in).zip(v_in).zip(l_in) {
        let t = l + 2.0 * mu * v;
        *w = t.max(0.0);
        *kk = if t > 0.0 { 2.0 * mu } else { 0.0 };
    }
}

/// Evaluates `problem` (`jac`: its varying Jacobian entries) and rejects non-finite output.
fn evaluate<P: Problem + ?Sized>(
    problem: &mut P,
    x: &[f64],
    values: &mut [f64],
    jac: &mut [f64],
) -> Result<(), EvalError> {
    problem.eval(x, values, jac)?;
    if all_finite(values) && all_finite(jac) { Ok(()) } else { Err(EvalError("non-finite value or Jacobian entry")) }
}

/// [`Problem::eval_values`], rejecting non-finite outputs (of the Jacobian too, if written).
fn evaluate_values<P: Problem + ?Sized>(
    problem: &mut P,
    x: &[f64],
    values: &mut [f64],
    jac: &mut [f64],
) -> Result<Evaluated, EvalError> {
    let evaluated = problem.eval_values(x, values, jac)?;
    let jac: &[f64] = if evaluated == Evaluated::WithJacobian { jac } else { &[] };
    if all_finite(values) && all_finite(jac) {
        Ok(evaluated)
    } else {
        Err(EvalError("non-finite value or Jacobian entry"))
    }
}

/// `Σ_i f(a_i, b_i)` over slices of equal length, in four independent partial sums: one
/// chain of dependent additions costs an addition's latency per row, and the merit sums
/// every row at every trial point.
fn sum_pairs(a: &[f64], b: &[f64], f: impl Fn(f64, f64) -> f64) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let (chunks_a, chunks_b) = (a.chunks_exact(4), b.chunks_exact(4));
    let rest: f64 = chunks_a.remainder().iter().zip(chunks_b.remainder()).map(|(&x, &y)| f(x, y)).sum();
    let mut lanes = [0.0_f64; 4];
    for (x, y) in chunks_a.zip(chunks_b) {
        for ((lane, &x), &y) in lanes.iter_mut().zip(x).zip(y) {
            *lane += f(x, y);
        }
    }
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + rest
}

/// Whether every entry of `v` is finite. An entry is ±∞ or NaN iff its 11 exponent bits are
/// all set, and then adding one to the exponent field carries into the sign bit; OR-ing
/// those sums is an integer reduction, which the compiler vectorises and reorders freely
/// (the solver checks every value and Jacobian entry of every evaluation).
fn all_finite(v: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    const EXPONENT_ONE: u64 = 0x0010_0000_0000_0000;
    let carried = v.iter().fold(0_u64, |acc, x| acc | ((x.to_bits() & EXPONENT) + EXPONENT_ONE));
    carried >> 63 == 0
}

/// `v` clamped to `[lo, hi]` (never panics; `lo ≤ hi` is checked per solve).
fn project(v: f64, lo: f64, hi: f64) -> f64 {
    v.max(lo).min(hi)
}

/// `‖x − Π(x − g)‖∞`.
fn projected_norm(x: &[f64], g: &[f64], lower: &[f64], upper: &[f64]) -> f64 {
    let bounds = lower.iter().zip(upper);
    let terms = x.iter().zip(g).zip(bounds).map(|((&x, &g), (&lo, &hi))| (x - project(x - g, lo, hi)).abs());
    terms.fold(0.0, f64::max)
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), NlpError> {
    if expected == got { Ok(()) } else { Err(NlpError::WrongLength { what, expected, got }) }
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_finds_a_non_finite_entry_at_every_position() {
        for len in 0..11 {
            let v: Vec<f64> = (0..len).map(|i| (i as f64 - 4.5) * 1e300).collect();
            assert!(all_finite(&v), "length {len}");
            for at in 0..len {
                for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
                    let mut w = v.clone();
                    w[at] = bad;
                    assert!(!all_finite(&w), "{bad} at {at} of {len}");
                }
            }
        }
    }
}
