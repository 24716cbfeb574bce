//! Public-API tests of the NLP core: the augmented Lagrangian, bounds, the second-order hook,
//! limits and statuses, dense vs sparse, warm starts, and misuse errors. Known solutions are
//! derived by hand (Lagrange conditions) or checked through independently computed KKT
//! conditions.

mod common;

use std::time::Duration;

use common::{Affine, Cubic, Log, assert_close, rng};
use rand::RngExt;
use secmpc_runtime::nlp::{Dims, EvalError, LinearSolver, NlpError, Problem, Settings, Solver, Status};

fn solve(problem: &mut Affine, x: &mut [f64], settings: Settings) -> (secmpc_runtime::nlp::SolveStats, Solver) {
    let mut solver = Solver::new(problem, settings).expect("valid problem");
    let stats = solver.solve(problem, x).expect("valid call");
    (stats, solver)
}

/// `min |x − (1, 2, 3)|²  s.t.  x₀ + x₁ + x₂ = 3`: `x = (0, 1, 2)`, and from
/// `2(x − p) + λ·1 = 0` the multiplier `λ = 2`.
#[test]
fn equality_constrained_quadratic() {
    let mut p = Affine::new(3);
    for (i, target) in [1.0, 2.0, 3.0].into_iter().enumerate() {
        let mut row = vec![0.0; 3];
        row[i] = 1.0;
        p.residuals.push((row, target));
    }
    p.equalities.push((vec![1.0, 1.0, 1.0], 3.0));
    let mut x = [5.0, -4.0, 0.0];
    let (stats, solver) = solve(&mut p, &mut x, Settings::default());
    assert_eq!(stats.status, Status::Converged);
    for (xi, e) in x.iter().zip([0.0, 1.0, 2.0]) {
        assert_close(e, *xi, 0.0, 1e-8, "x");
    }
    assert_close(2.0, solver.multipliers()[0], 1e-7, 0.0, "λ");
    assert!(stats.max_violation <= 1e-8);
    assert_close(3.0, stats.cost, 1e-7, 0.0, "cost |x − p|² = 3");
}

/// `min (x₀ − 2)² + (x₁ − 1)²  s.t.  x₀ + x₁ ≤ 1 (active), x₀ − x₁ ≤ 5 (inactive)`: the
/// projection `x = (1, 0)` with `λ = 2` and `0`.
#[test]
fn active_and_inactive_inequalities() {
    let mut p = Affine::new(2);
    p.residuals.push((vec![1.0, 0.0], 2.0));
    p.residuals.push((vec![0.0, 1.0], 1.0));
    p.inequalities.push((vec![1.0, 1.0], 1.0));
    p.inequalities.push((vec![1.0, -1.0], 5.0));
    let mut x = [0.0, 0.0];
    let (stats, solver) = solve(&mut p, &mut x, Settings::default());
    assert_eq!(stats.status, Status::Converged);
    assert_close(1.0, x[0], 0.0, 1e-8, "x₀");
    assert_close(0.0, x[1], 0.0, 1e-8, "x₁");
    assert_close(2.0, solver.multipliers()[0], 1e-7, 0.0, "active λ");
    assert_eq!(solver.multipliers()[1], 0.0, "inactive λ is exactly 0");
}

/// `min Σ (x_i − t_i)²  s.t.  x_i ≤ 1`.
fn capped_targets(targets: &[f64]) -> Affine {
    let n = targets.len();
    let mut p = Affine::new(n);
    for (i, &t) in targets.iter().enumerate() {
        let mut row = vec![0.0; n];
        row[i] = 1.0;
        p.residuals.push((row.clone(), t));
        p.inequalities.push((row, 1.0));
    }
    p
}

/// `min Σ (x_i − 10)²  s.t.  x_i ≤ 1` from `x = 0` with cold duals and a large penalty, as
/// in an MPC re-solve whose target moved past its constraints: every row is inactive at the
/// start, so the Gauss-Newton step alone goes to `x = 10`, where the merit is `μ·81` per row.
/// The rejected full step puts the crossed rows into the step's model, and the refined full
/// step is accepted: each Newton step takes at most two evaluations (without the refinement:
/// 34 evaluations in 9 Newton steps), and the solution is the projection `x = 1`.
#[test]
fn a_step_across_inactive_inequalities_is_refined_not_backtracked() {
    let n = 10;
    let mut p = capped_targets(&[10.0; 10]);
    let mut x = vec![0.0; n];
    let settings = Settings { mu_init: 1e3, ..Settings::default() };
    let (stats, solver) = solve(&mut p, &mut x, settings);
    assert_eq!(stats.status, Status::Converged);
    for (i, &xi) in x.iter().enumerate() {
        assert_close(1.0, xi, 0.0, 1e-6, &format!("x_{i}"));
        assert_close(18.0, solver.multipliers()[i], 1e-4, 0.0, &format!("λ_{i} = 2(10 − 1)"));
    }
    // The reported gradient is the Lagrangian's at the reported multipliers: 2(x − 10) + λ.
    let lagrangian = x.iter().zip(solver.multipliers()).map(|(xi, l)| (2.0 * (xi - 10.0) + l).abs());
    assert_close(lagrangian.fold(0.0, f64::max), stats.gradient_norm, 1e-12, 1e-12, "gradient norm");
    assert!(
        stats.evaluations <= 1 + 2 * stats.iterations,
        "{} evaluations in {} Newton steps",
        stats.evaluations,
        stats.iterations
    );
}

/// The same problem stopped after one Newton step: the reported gradient is the merit's, the
/// Lagrangian's at the multipliers' first-order update `max(0, λ + 2μg)` at the returned `x`
/// (the multipliers themselves are not updated in an inner minimisation cut short).
#[test]
fn a_solve_cut_short_reports_the_merit_gradient() {
    let mut p = capped_targets(&[10.0, 11.0, 12.0, 13.0]);
    let mut x = vec![0.0; 4];
    let settings = Settings { mu_init: 10.0, max_iterations: 1, ..Settings::default() };
    let (stats, solver) = solve(&mut p, &mut x, settings);
    assert_eq!(stats.status, Status::MaxIterations);
    let mu = solver.penalty();
    let merit_gradient = x.iter().zip(solver.multipliers()).enumerate().map(|(i, (xi, l))| {
        let updated = (l + 2.0 * mu * (xi - 1.0)).max(0.0);
        (2.0 * (xi - 10.0 - i as f64) + updated).abs()
    });
    let expected = merit_gradient.fold(0.0, f64::max);
    assert!(expected > 1e-6, "the solve was cut short before converging: {expected}");
    assert_close(expected, stats.gradient_norm, 1e-12, 1e-12, "gradient norm");
}

/// `min (x₀ − 3)² + x₁ + (x₂ − 0.5)²` on `x₀ ≤ 1`, `x₁ ∈ [−2, 5]`, `x₂ ∈ [0, 1]`:
/// `x = (1, −2, 0.5)`: one bound active through a residual, one through the linear cost, one
/// inactive.
#[test]
fn active_bounds() {
    let mut p = Affine::new(3);
    p.residuals.push((vec![1.0, 0.0, 0.0], 3.0));
    p.residuals.push((vec![0.0, 0.0, 1.0], 0.5));
    p.cost = vec![0.0, 1.0, 0.0];
    p.lower = vec![f64::NEG_INFINITY, -2.0, 0.0];
    p.upper = vec![1.0, 5.0, 1.0];
    let mut x = [7.0, 4.0, 0.9]; // outside the box: projected first
    let (stats, _) = solve(&mut p, &mut x, Settings::default());
    assert_eq!(stats.status, Status::Converged);
    assert_eq!(x[0], 1.0);
    assert_eq!(x[1], -2.0);
    assert_close(0.5, x[2], 0.0, 1e-9, "free variable");
    assert_close(4.0 - 2.0, stats.cost, 1e-9, 0.0, "cost");
    assert!(stats.gradient_norm <= 1e-9);
}

/// `x ≤ 0` and `x ≥ 1` cannot both hold.
#[test]
fn inconsistent_inequalities_are_infeasible() {
    let mut p = Affine::new(1);
    p.residuals.push((vec![1.0], 0.3));
    p.inequalities.push((vec![1.0], 0.0)); // x ≤ 0
    p.inequalities.push((vec![-1.0], -1.0)); // 1 − x ≤ 0
    let mut x = [0.0];
    let (stats, solver) = solve(&mut p, &mut x, Settings::default());
    assert_eq!(stats.status, Status::Infeasible, "{stats:?}");
    assert!(stats.max_violation > 0.4, "the violation is at least 1/2 at best");
    assert_close(0.5, x[0], 0.0, 1e-3, "least-violating point");
    assert_eq!(solver.multipliers(), &[0.0, 0.0], "reset after an infeasible solve");
    // Likewise for inconsistent equalities.
    let mut q = Affine::new(2);
    q.equalities.push((vec![1.0, 1.0], 1.0));
    q.equalities.push((vec![1.0, 1.0], 2.0));
    let mut x = [0.0, 0.0];
    assert_eq!(solve(&mut q, &mut x, Settings::default()).0.status, Status::Infeasible);
}

/// A random sparse convex problem with equalities, inequalities and bounds: the dense and
/// sparse paths agree, and the KKT conditions hold with the returned multipliers (checked
/// here from the problem data).
#[test]
fn dense_and_sparse_paths_agree_and_satisfy_kkt() {
    let mut r = rng(2024);
    let n = 30;
    let mut p = Affine::new(n);
    // Feasible by construction: the constraints hold at a point inside the box.
    let feasible: Vec<f64> = (0..n).map(|_| r.random_range(-0.4..=0.4)).collect();
    let row = |r: &mut rand::rngs::StdRng, nnz: usize, slack: f64| {
        let mut a = vec![0.0; n];
        for _ in 0..nnz {
            a[r.random_range(0..n)] = r.random_range(-1.0..=1.0);
        }
        let at: f64 = a.iter().zip(&feasible).map(|(a, x)| a * x).sum();
        (a, at + slack)
    };
    p.residuals = (0..40).map(|_| row(&mut r, 4, 1.0)).collect();
    p.equalities = (0..5).map(|_| row(&mut r, 4, 0.0)).collect();
    p.inequalities = (0..10).map(|_| row(&mut r, 4, 0.05)).collect();
    p.cost = (0..n).map(|_| r.random_range(-0.2..=0.2)).collect();
    p.lower = vec![-0.5; n];
    p.upper = vec![0.5; n];
    let mut results = Vec::new();
    for linear_solver in [LinearSolver::Dense, LinearSolver::Sparse] {
        let mut x = vec![0.0; n];
        let settings = Settings { linear_solver, ..Default::default() };
        let (stats, solver) = solve(&mut p, &mut x, settings);
        assert_eq!(stats.status, Status::Converged, "{linear_solver:?}: {stats:?}");
        assert_eq!(solver.uses_dense(), linear_solver == LinearSolver::Dense);
        results.push((x, solver.multipliers().to_vec()));
    }
    for (a, b) in results[0].0.iter().zip(&results[1].0) {
        assert_close(*a, *b, 0.0, 1e-9, "x dense vs sparse");
    }
    // KKT: ∇f + Eᵀλ + Gᵀν projected on the box is 0, g ≤ 0, ν ≥ 0, ν g = 0, h = 0.
    let (x, l) = &results[1];
    let dot = |a: &[f64], x: &[f64]| a.iter().zip(x).map(|(a, x)| a * x).sum::<f64>();
    let mut grad = p.cost.clone();
    for (a, b) in &p.residuals {
        let rv = dot(a, x) - b;
        grad.iter_mut().zip(a).for_each(|(g, a)| *g += 2.0 * rv * a);
    }
    for ((a, e), lam) in p.equalities.iter().zip(l) {
        assert!((dot(a, x) - e).abs() <= 1e-8, "h = 0");
        grad.iter_mut().zip(a).for_each(|(g, a)| *g += lam * a);
    }
    for ((a, q), nu) in p.inequalities.iter().zip(&l[5..]) {
        let gv = dot(a, x) - q;
        assert!(gv <= 1e-8 && *nu >= 0.0 && (nu * gv).abs() <= 1e-8, "complementarity");
        grad.iter_mut().zip(a).for_each(|(g, a)| *g += nu * a);
    }
    for (i, g) in grad.iter().enumerate() {
        let projected = x[i] - (x[i] - g).clamp(-0.5, 0.5);
        assert!(projected.abs() <= 1e-8, "stationarity at {i}: {projected}");
    }
}

/// An [`Affine`] problem that declares the Jacobian entries of some rows constant: it lists
/// them last in its structure (`order[k]`: the inner entry at position `k`), and checks that
/// its evaluations are handed only the others.
struct ConstantRows {
    inner: Affine,
    order: Vec<usize>,
    constant: Vec<f64>,
    scratch: Vec<f64>,
}

impl ConstantRows {
    /// The rows `constant_rows` (indices into the stacked `(r, h, g)`) declared constant.
    fn new(inner: Affine, constant_rows: std::ops::Range<usize>) -> Self {
        let structure = inner.jacobian_structure();
        let (fixed, varying): (Vec<usize>, Vec<usize>) =
            (0..structure.len()).partition(|&e| constant_rows.contains(&structure[e].0));
        let (mut values, mut jac) = (vec![0.0; inner.dims().rows()], vec![0.0; structure.len()]);
        let mut probe = inner.clone();
        probe.eval(&vec![0.0; inner.n], &mut values, &mut jac).expect("affine");
        let constant = fixed.iter().map(|&e| jac[e]).collect();
        Self { inner, order: [varying, fixed].concat(), constant, scratch: jac }
    }

    /// The inequality rows, the last entries of the inner structure already.
    fn inequalities(inner: Affine) -> Self {
        let dims = inner.dims();
        Self::new(inner, dims.residuals + dims.equalities..dims.rows())
    }
}

impl Problem for ConstantRows {
    fn dims(&self) -> Dims {
        self.inner.dims()
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let structure = self.inner.jacobian_structure();
        self.order.iter().map(|&e| structure[e]).collect()
    }
    fn constant_jacobian(&self) -> &[f64] {
        &self.constant
    }
    fn linear_cost(&self, c: &mut [f64]) {
        self.inner.linear_cost(c);
    }
    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        self.inner.bounds(lower, upper);
    }
    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError> {
        assert_eq!(jac.len(), self.scratch.len() - self.constant.len(), "only the varying entries");
        self.inner.eval(x, values, &mut self.scratch)?;
        for (j, &e) in jac.iter_mut().zip(&self.order) {
            *j = self.scratch[e];
        }
        Ok(())
    }
}

/// A random affine problem of 2–11 variables: `n + 2` residual rows, up to one equality and
/// 1–7 inequalities, each row with about 60 % of the variables.
fn random_affine(r: &mut rand::rngs::StdRng) -> Affine {
    let n = r.random_range(2..12);
    let mut p = Affine::new(n);
    let row = |r: &mut rand::rngs::StdRng, b: f64| {
        let a: Vec<f64> = (0..n).map(|_| if r.random_bool(0.6) { r.random_range(-1.0..=1.0) } else { 0.0 }).collect();
        (a, b)
    };
    p.residuals = (0..n + 2).map(|_| row(r, 1.0)).collect();
    p.equalities = (0..r.random_range(0..2)).map(|_| row(r, 0.2)).collect();
    p.inequalities = (0..r.random_range(1..8)).map(|_| row(r, -0.3)).collect();
    p
}

/// A solve with the inequality rows' Jacobian declared constant is the solve without: the
/// same iterates, bit for bit, on random problems with active and inactive inequalities.
#[test]
fn a_constant_jacobian_tail_solves_as_if_evaluated() {
    let mut r = rng(77);
    for trial in 0..20 {
        let mut p = random_affine(&mut r);
        let n = p.n;
        let mut declared = ConstantRows::inequalities(p.clone());
        assert!(!declared.constant.is_empty() || p.inequalities.iter().all(|(a, _)| a.iter().all(|&v| v == 0.0)));
        let x0: Vec<f64> = (0..n).map(|_| r.random_range(-1.0..=1.0)).collect();
        let (mut x, mut y) = (x0.clone(), x0);
        let (plain, _) = solve(&mut p, &mut x, Settings::default());
        let mut solver = Solver::new(&declared, Settings::default()).expect("valid");
        let constant = solver.solve(&mut declared, &mut y).expect("valid");
        assert_eq!(x, y, "trial {trial}: the iterates differ");
        assert_eq!((plain.status, plain.iterations), (constant.status, constant.iterations), "trial {trial}");
    }
    // A constant part longer than the structure, or not finite, is refused when the solver is
    // built.
    let mut p = Affine::new(2);
    p.inequalities.push((vec![1.0, 1.0], 1.0));
    let mut declared = ConstantRows::inequalities(p);
    declared.constant = vec![1.0; 3];
    assert!(matches!(
        Solver::new(&declared, Settings::default()),
        Err(NlpError::ConstantJacobianTooLong { constant: 3, entries: 2 })
    ));
    declared.constant = vec![f64::NAN];
    assert!(matches!(
        Solver::new(&declared, Settings::default()),
        Err(NlpError::NotFinite { what: "constant Jacobian", index: 0 })
    ));
}

/// Residual rows of constant Jacobian entries enter the Gauss-Newton matrix as one sum made
/// when the solver is built: a solve with them declared constant takes the steps of the solve
/// without, up to rounding (the sums are added in another order), on random problems with
/// equalities and active and inactive inequalities.
#[test]
fn constant_residual_rows_solve_as_if_evaluated() {
    let mut r = rng(78);
    let mut converged = 0;
    for trial in 0..20 {
        let mut p = random_affine(&mut r);
        let n = p.n;
        // Half of the residual rows constant, some inequalities varying after them.
        let mut declared = ConstantRows::new(p.clone(), 0..n.div_ceil(2));
        let x0: Vec<f64> = (0..n).map(|_| r.random_range(-1.0..=1.0)).collect();
        let (mut x, mut y) = (x0.clone(), x0);
        let (plain, _) = solve(&mut p, &mut x, Settings::default());
        let mut solver = Solver::new(&declared, Settings::default()).expect("valid");
        let constant = solver.solve(&mut declared, &mut y).expect("valid");
        assert_eq!((plain.status, plain.iterations), (constant.status, constant.iterations), "trial {trial}");
        converged += usize::from(plain.status == Status::Converged);
        for (a, b) in x.iter().zip(&y) {
            assert_close(*a, *b, 1e-12, 1e-12, "x with constant residuals");
        }
    }
    assert!(converged >= 10, "{converged} of 20 random problems converged");
}

/// The root of `x³ − 2x − 2` by bisection.
fn cubic_root() -> f64 {
    let (mut a, mut b) = (1.0_f64, 2.0_f64);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m * m * m - 2.0 * m - 2.0 > 0.0 {
            b = m;
        } else {
            a = m;
        }
    }
    0.5 * (a + b)
}

/// On a nonzero-residual problem exact Newton (through the hook) needs fewer iterations than
/// Gauss-Newton; from a point where the exact Hessian is indefinite it falls back to
/// Gauss-Newton and still converges.
#[test]
fn second_order_hook_gives_exact_newton_with_fallback() {
    let root = cubic_root();
    let run = |exact: bool, x0: f64| {
        let mut p = Cubic { exact };
        let mut solver = Solver::new(&p, Settings::default()).expect("valid");
        let mut x = [x0];
        let stats = solver.solve(&mut p, &mut x).expect("valid");
        assert_eq!(stats.status, Status::Converged);
        assert_close(root, x[0], 1e-10, 0.0, "minimiser");
        stats.iterations
    };
    let (gn, newton) = (run(false, 3.0), run(true, 3.0));
    assert!(newton < gn, "exact {newton} vs Gauss-Newton {gn}");
    run(true, 0.1); // f''(0.1) < 0
    // With the hook disabled by the settings, the exact problem behaves like Gauss-Newton.
    let mut p = Cubic { exact: true };
    let settings = Settings { use_second_order: false, ..Default::default() };
    let mut solver = Solver::new(&p, settings).expect("valid");
    let mut x = [3.0];
    assert_eq!(solver.solve(&mut p, &mut x).expect("valid").iterations, gn);
}

#[test]
fn evaluation_errors_are_backtracked_or_reported() {
    // From x = 10 the Gauss-Newton step lands at x < 0, where eval fails: backtrack.
    let mut p = Log;
    let mut solver = Solver::new(&p, Settings::default()).expect("valid");
    let mut x = [10.0];
    let stats = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(stats.status, Status::Converged);
    assert_close(std::f64::consts::E, x[0], 1e-10, 0.0, "x = e");
    // At the start point it is a status, not an error or a panic.
    let mut x = [-1.0];
    let stats = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(stats.status, Status::NumericalFailure);
    assert!(stats.cost.is_nan());
}

#[test]
fn warm_started_duals_need_fewer_iterations() {
    let mut p = Affine::new(3);
    for (i, t) in [1.0, 2.0, 3.0].into_iter().enumerate() {
        let mut row = vec![0.0; 3];
        row[i] = 1.0;
        p.residuals.push((row, t));
    }
    p.equalities.push((vec![1.0, 2.0, 0.5], 1.0));
    p.inequalities.push((vec![1.0, -1.0, 1.0], -0.5));
    let mut solver = Solver::new(&p, Settings::default()).expect("valid");
    let mut x = [0.0; 3];
    let cold = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(cold.status, Status::Converged);
    assert!(cold.outer_iterations >= 2);
    let duals = solver.multipliers().to_vec();
    // Small change of the data; re-solve from the old primal-dual point.
    p.residuals[0].1 = 1.01;
    let mut y = x;
    let warm = solver.solve(&mut p, &mut y).expect("valid");
    assert_eq!(warm.status, Status::Converged);
    solver.reset_multipliers();
    assert_eq!(solver.penalty(), Settings::default().mu_init);
    let mut z = x;
    let recold = solver.solve(&mut p, &mut z).expect("valid");
    assert!(warm.iterations < recold.iterations, "warm {} vs cold duals {}", warm.iterations, recold.iterations);
    assert!(warm.outer_iterations < recold.outer_iterations);
    for (a, b) in y.iter().zip(&z) {
        assert_close(*a, *b, 0.0, 1e-8, "same solution");
    }
    // Multipliers can be written back.
    solver.set_multipliers(&duals).expect("valid");
    assert_eq!(solver.multipliers(), &duals[..]);
    assert!(solver.set_multipliers(&[1.0, -1.0]).is_err(), "negative inequality multiplier");
    assert!(solver.set_multipliers(&[1.0]).is_err(), "wrong length");
    assert!(solver.set_multipliers(&[f64::NAN, 0.0]).is_err());
}

#[test]
fn iteration_and_time_limits_are_statuses() {
    let mut p = Log;
    let settings = Settings { max_iterations: 1, ..Default::default() };
    let mut solver = Solver::new(&p, settings).expect("valid");
    let mut x = [10.0];
    let stats = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(stats.status, Status::MaxIterations);
    assert_eq!(stats.iterations, 1);
    assert!(x[0] > 0.0 && x[0] != 10.0, "the iterate moved and is returned");
    // A budget too short for one iteration still runs one (progress, not a stall), then stops.
    let settings = Settings { time_budget: Some(Duration::from_nanos(1)), ..Default::default() };
    let mut solver = Solver::new(&p, settings).expect("valid");
    let mut x = [10.0];
    let stats = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(stats.status, Status::OutOfTime);
    assert_eq!(stats.iterations, 1);
    assert!(x[0] > 0.0 && x[0] != 10.0, "one step was taken");
    // The limits change between solves without rebuilding the solver; the other settings
    // stay, and a zero limit or budget is the smallest there is.
    solver.set_limits(0, Some(Duration::ZERO));
    assert_eq!(solver.settings().max_iterations, 1);
    assert_eq!(solver.settings().time_budget, Some(Duration::from_nanos(1)));
    solver.set_limits(100, None);
    assert_eq!(*solver.settings(), Settings { max_iterations: 100, ..Default::default() });
    let mut x = [10.0];
    let stats = solver.solve(&mut p, &mut x).expect("valid");
    assert_eq!(stats.status, Status::Converged);
    assert_close(std::f64::consts::E, x[0], 0.0, 1e-6, "x = e");
}

struct Bad {
    structure: Vec<(usize, usize)>,
    hessian: Vec<(usize, usize)>,
    vars: usize,
}

impl Problem for Bad {
    fn dims(&self) -> Dims {
        Dims { vars: self.vars, residuals: 2, equalities: 0, inequalities: 0 }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        self.structure.clone()
    }
    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        self.hessian.clone()
    }
    fn eval(&mut self, _: &[f64], _: &mut [f64], _: &mut [f64]) -> Result<(), EvalError> {
        Ok(())
    }
}

#[test]
fn misuse_is_an_error() {
    let bad = |structure: Vec<(usize, usize)>, hessian: Vec<(usize, usize)>, vars: usize| {
        Solver::new(&Bad { structure, hessian, vars }, Settings::default()).err()
    };
    assert!(matches!(bad(vec![(2, 0)], vec![], 2), Some(NlpError::JacobianEntryOutOfRange { .. })));
    assert!(matches!(bad(vec![(0, 2)], vec![], 2), Some(NlpError::JacobianEntryOutOfRange { .. })));
    assert!(matches!(bad(vec![(0, 1), (0, 1)], vec![], 2), Some(NlpError::DuplicateJacobianEntry { row: 0, col: 1 })));
    assert!(matches!(bad(vec![(0, 1)], vec![(0, 5)], 2), Some(NlpError::HessianEntryOutOfRange { .. })));
    assert!(matches!(bad(vec![], vec![], 0), Some(NlpError::NoVariables)));
    assert!(bad(vec![(0, 1), (1, 0)], vec![(1, 0), (0, 1)], 2).is_none(), "valid structure");
    let settings = Settings { armijo: 0.7, ..Default::default() };
    assert!(matches!(Solver::new(&Log, settings), Err(NlpError::InvalidSetting { name: "armijo", .. })));

    let mut p = Affine::new(2);
    p.residuals.push((vec![1.0, 1.0], 1.0));
    let mut solver = Solver::new(&p, Settings::default()).expect("valid");
    assert!(matches!(solver.solve(&mut p, &mut [0.0; 3]), Err(NlpError::WrongLength { .. })));
    assert!(matches!(solver.solve(&mut p, &mut [0.0, f64::NAN]), Err(NlpError::NotFinite { .. })));
    let mut wider = Affine::new(3);
    wider.residuals.push((vec![1.0, 1.0, 1.0], 1.0));
    assert!(matches!(solver.solve(&mut wider, &mut [0.0; 3]), Err(NlpError::DimsMismatch { .. })));
    p.lower = vec![1.0, 0.0];
    p.upper = vec![0.0, 0.0];
    assert!(matches!(solver.solve(&mut p, &mut [0.0; 2]), Err(NlpError::InvalidBounds { index: 0, .. })));
    p.lower = vec![0.0, f64::NAN];
    assert!(matches!(solver.solve(&mut p, &mut [0.0; 2]), Err(NlpError::InvalidBounds { index: 1, .. })));
    p.lower = vec![0.0, 0.0];
    p.cost = vec![f64::INFINITY, 0.0];
    assert!(matches!(solver.solve(&mut p, &mut [0.0; 2]), Err(NlpError::NotFinite { .. })));
    // Switching the linear-algebra path after building.
    p.cost = vec![0.0, 0.0];
    p.lower = vec![f64::NEG_INFINITY; 2];
    p.upper = vec![f64::INFINITY; 2];
    assert!(solver.uses_dense());
    solver.set_settings(Settings { linear_solver: LinearSolver::Sparse, ..Default::default() }).expect("valid");
    assert!(!solver.uses_dense());
    let mut x = [0.3, 0.0];
    assert_eq!(solver.solve(&mut p, &mut x).expect("valid").status, Status::Converged);
    assert_close(1.0, x[0] + x[1], 0.0, 1e-9, "x₀ + x₁ = 1");
}

/// `min w |x − a|²  s.t.  |x|² = 1` with `|a| = 3` and a small weight `w`: the solution is
/// `a/|a|` with `λ = w(|a| − 1)`: on the sphere's tangent plane the Lagrangian Hessian is
/// `2w + 2λ = 2w|a|`, of which Gauss-Newton sees only `2w` (it leaves out `λ∇²h = 2λI`), so it
/// contracts the error by only `1 − 1/|a|` per step.
struct Sphere {
    a: [f64; 3],
    w: f64,
}

impl Problem for Sphere {
    fn dims(&self) -> Dims {
        Dims { vars: 3, residuals: 3, equalities: 1, inequalities: 0 }
    }
    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 1), (2, 2), (3, 0), (3, 1), (3, 2)]
    }
    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError> {
        let s = self.w.sqrt();
        for i in 0..3 {
            values[i] = s * (x[i] - self.a[i]);
            jac[i] = s;
            jac[3 + i] = 2.0 * x[i];
        }
        values[3] = x.iter().map(|v| v * v).sum::<f64>() - 1.0;
        Ok(())
    }
}

#[test]
fn the_secant_estimate_restores_newton_speed_on_warm_re_solves() {
    let run = |secant: bool| {
        let settings = Settings { secant, max_iterations: 5000, mu_init: 10.0, ..Settings::default() };
        let mut p = Sphere { a: [3.0, 0.0, 0.0], w: 0.01 };
        let mut solver = Solver::new(&p, settings).expect("valid problem");
        let mut x = [1.0, 0.2, 0.0];
        let mut iterations = 0;
        // A slowly moving target, as in a controller's cycles.
        for k in 0..20 {
            let phi = 0.01 * k as f64;
            p.a = [3.0 * phi.cos(), 3.0 * phi.sin(), 0.0];
            let stats = solver.solve(&mut p, &mut x).expect("valid call");
            assert_eq!(stats.status, Status::Converged);
            for (xi, ai) in x.iter().zip(p.a) {
                assert_close(ai / 3.0, *xi, 0.0, 1e-7, "x = a/|a|");
            }
            assert_close(0.01 * 2.0, solver.multipliers()[0], 1e-5, 0.0, "λ = w(|a| − 1)");
            if k >= 5 {
                iterations += stats.iterations;
            }
        }
        iterations
    };
    let (gn, secant) = (run(false), run(true));
    // Measured: 3 Newton steps per re-solve against 14.
    assert!(3 * secant <= gn, "secant {secant} Newton steps against Gauss-Newton {gn}");
}
