//! Dense vs sparse linear algebra in the NLP core on patterns like those of the waypoint and
//! short-path problems: `n` variables, `2n` residual rows and `n/4` equality rows, each with
//! up to 20 nonzeros at random columns inside a band of width 32 (consecutive waypoints or
//! time steps couple), box bounds on every variable.
//!
//! `r_i = a_iᵀx − b_i + 0.1 sin(x_{c_i})`, `h_i = e_iᵀx − d_i`. Each benchmark iteration is a
//! warm re-solve (primal and dual) after a seeded perturbation of `b`, restoring the warm
//! start first, as in an MPC cycle; it takes a few Gauss-Newton steps.
//!
//! Run: `cargo bench -p secmpc-runtime --bench nlp`.

use std::hint::black_box;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc_runtime::nlp::{Dims, EvalError, LinearSolver, Problem, Settings, Solver, Status};

const BAND: usize = 32;
const ROW_NNZ: usize = 20;

/// One sparse row: columns (sorted, distinct) and coefficients.
struct Row {
    cols: Vec<usize>,
    coef: Vec<f64>,
}

struct Banded {
    n: usize,
    residuals: Vec<Row>,
    equalities: Vec<Row>,
    b: Vec<f64>,
    d: Vec<f64>,
}

fn random_row(rng: &mut StdRng, n: usize) -> Row {
    let width = BAND.min(n);
    let start = rng.random_range(0..=n - width);
    let mut cols: Vec<usize> = (0..ROW_NNZ.min(width)).map(|_| start + rng.random_range(0..width)).collect();
    cols.sort_unstable();
    cols.dedup();
    let coef = cols.iter().map(|_| rng.random_range(-1.0..=1.0)).collect();
    Row { cols, coef }
}

impl Banded {
    fn new(n: usize, seed: u64) -> Self {
        let mut rng = StdRng::seed_from_u64(seed);
        let residuals: Vec<Row> = (0..2 * n).map(|_| random_row(&mut rng, n)).collect();
        let equalities: Vec<Row> = (0..n / 4).map(|_| random_row(&mut rng, n)).collect();
        let b = residuals.iter().map(|_| rng.random_range(-1.0..=1.0)).collect();
        let d = equalities.iter().map(|_| rng.random_range(-0.5..=0.5)).collect();
        Self { n, residuals, equalities, b, d }
    }

    fn rows(&self) -> impl Iterator<Item = &Row> {
        self.residuals.iter().chain(&self.equalities)
    }
}

impl Problem for Banded {
    fn dims(&self) -> Dims {
        Dims { vars: self.n, residuals: self.residuals.len(), equalities: self.equalities.len(), inequalities: 0 }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        self.rows().enumerate().flat_map(|(i, row)| row.cols.iter().map(move |&c| (i, c))).collect()
    }

    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-2.0);
        upper.fill(2.0);
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), EvalError> {
        let mut e = 0;
        for (i, row) in self.residuals.iter().enumerate() {
            let c0 = row.cols[0];
            let mut v = 0.1 * x[c0].sin() - self.b[i];
            for (k, (&c, &a)) in row.cols.iter().zip(&row.coef).enumerate() {
                v += a * x[c];
                jac[e] = a + if k == 0 { 0.1 * x[c0].cos() } else { 0.0 };
                e += 1;
            }
            values[i] = v;
        }
        let r = self.residuals.len();
        for (i, row) in self.equalities.iter().enumerate() {
            let mut v = -self.d[i];
            for (&c, &a) in row.cols.iter().zip(&row.coef) {
                v += a * x[c];
                jac[e] = a;
                e += 1;
            }
            values[r + i] = v;
        }
        Ok(())
    }
}

struct Case {
    problem: Banded,
    solver: Solver,
    x_opt: Vec<f64>,
    duals: Vec<f64>,
    x: Vec<f64>,
}

impl Case {
    fn new(n: usize, linear_solver: LinearSolver) -> Self {
        let mut problem = Banded::new(n, 1000 + n as u64);
        let settings = Settings { linear_solver, gradient_tolerance: 1e-8, ..Default::default() };
        let mut solver = Solver::new(&problem, settings).expect("valid problem");
        let mut x_opt = vec![0.0; n];
        let stats = solver.solve(&mut problem, &mut x_opt).expect("valid call");
        assert_eq!(stats.status, Status::Converged, "n = {n}: {stats:?}");
        let duals = solver.multipliers().to_vec();
        // The next cycle's data: b perturbed.
        let mut rng = StdRng::seed_from_u64(7);
        for b in &mut problem.b {
            *b += 0.01 * rng.random_range(-1.0..=1.0);
        }
        Self { problem, solver, x: x_opt.clone(), x_opt, duals }
    }

    fn cycle(&mut self) -> usize {
        self.x.copy_from_slice(&self.x_opt);
        self.solver.set_multipliers(&self.duals).expect("valid multipliers");
        self.solver.solve(&mut self.problem, black_box(&mut self.x)).expect("valid call").iterations
    }
}

const SIZES: [usize; 10] = [8, 16, 24, 32, 40, 48, 64, 96, 128, 160];

#[divan::bench(args = SIZES)]
fn banded_dense(bencher: divan::Bencher, n: usize) {
    let mut case = Case::new(n, LinearSolver::Dense);
    bencher.bench_local(|| case.cycle());
}

#[divan::bench(args = SIZES)]
fn banded_sparse(bencher: divan::Bencher, n: usize) {
    let mut case = Case::new(n, LinearSolver::Sparse);
    bencher.bench_local(|| case.cycle());
}

/// Dense vs sparse, interleaved sample by sample so that load drift on a shared machine
/// affects both paths alike: medians and their ratio.
fn crossover_report() {
    println!("\ndense vs sparse, warm re-solve, interleaved, 300 samples each [µs]:");
    println!("    n    dense   sparse  dense/sparse");
    for n in SIZES {
        let mut cases =
            [LinearSolver::Dense, LinearSolver::Sparse].map(|ls| (Case::new(n, ls), Vec::with_capacity(300)));
        for _ in 0..300 {
            for (case, times) in &mut cases {
                let t = std::time::Instant::now();
                case.cycle();
                times.push(t.elapsed());
            }
        }
        let [(_, mut dense), (_, mut sparse)] = cases;
        dense.sort();
        sparse.sort();
        let (d, s) = (dense[150].as_secs_f64() * 1e6, sparse[150].as_secs_f64() * 1e6);
        println!("  {n:3}  {d:7.1}  {s:7.1}  {:.2}", d / s);
    }
}

fn main() {
    divan::main();
    crossover_report();
    println!("\niterations of warm re-solves 1, 2 and 100 (dense / sparse), penalty after 100:");
    for n in SIZES {
        let (mut d, mut s) = (Case::new(n, LinearSolver::Dense), Case::new(n, LinearSolver::Sparse));
        let (d1, s1, d2, s2) = (d.cycle(), s.cycle(), d.cycle(), s.cycle());
        let (mut d100, mut s100) = (0, 0);
        for _ in 2..100 {
            (d100, s100) = (d.cycle(), s.cycle());
        }
        println!("  n = {n:3}: {d1}, {d2}, {d100} / {s1}, {s2}, {s100}   μ = {:.0e}", d.solver.penalty());
    }
}
