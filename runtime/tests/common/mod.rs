//! Helpers shared by the integration tests: an independent timing objective, finite
//! differences, seeded instances, and a tolerance assertion.

#![allow(dead_code)] // each test binary uses a different subset

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Asserts `|actual − expected| ≤ abs + rel·|expected|`.
#[track_caller]
pub fn assert_close(expected: f64, actual: f64, rel: f64, abs: f64, what: &str) {
    let tol = abs + rel * expected.abs();
    assert!(
        (actual - expected).abs() <= tol,
        "{what}: expected {expected}, got {actual} (|diff| = {:e} > {tol:e})",
        (actual - expected).abs()
    );
}

/// `ψ` by paper eq. 12, `4τb² + 12τ²ab + 12τ³a²` with the cubic's coefficients of eq. 10–11
/// (an implementation independent of the runtime's eq. 13 form), summed over dimensions.
pub fn psi_eq12(x0: &[f64], v0: &[f64], x1: &[f64], v1: &[f64], tau: f64) -> f64 {
    let mut sum = 0.0;
    for j in 0..x0.len() {
        let delta = x1[j] - x0[j];
        let b = (3.0 * delta - tau * (v1[j] + 2.0 * v0[j])) / (tau * tau);
        let a = (-2.0 * delta + tau * (v1[j] + v0[j])) / (tau * tau * tau);
        sum += 4.0 * tau * b * b + 12.0 * tau * tau * a * b + 12.0 * tau.powi(3) * a * a;
    }
    sum
}

/// A timing instance: start, waypoints (`K×d`), `α`.
#[derive(Debug, Clone)]
pub struct Instance {
    pub dim: usize,
    pub x0: Vec<f64>,
    pub v0: Vec<f64>,
    pub waypoints: Vec<f64>,
    pub alpha: f64,
}

impl Instance {
    pub fn segments(&self) -> usize {
        self.waypoints.len() / self.dim
    }

    /// `Σ τ + α Σ ψ` for `y = (τ_1..τ_K, v_1..v_{K−1})`, `v_K = 0`.
    pub fn objective(&self, y: &[f64]) -> f64 {
        let (k, d) = (self.segments(), self.dim);
        let zeros = vec![0.0; d];
        let mut total = 0.0;
        for i in 0..k {
            let p0 = if i == 0 { &self.x0[..] } else { &self.waypoints[(i - 1) * d..i * d] };
            let p1 = &self.waypoints[i * d..(i + 1) * d];
            let vs = if i == 0 { &self.v0[..] } else { &y[k + (i - 1) * d..k + i * d] };
            let ve = if i + 1 < k { &y[k + i * d..k + (i + 1) * d] } else { &zeros[..] };
            total += y[i] + self.alpha * psi_eq12(p0, vs, p1, ve, y[i]);
        }
        total
    }

    /// Central-difference gradient of [`Instance::objective`] with step `h`.
    pub fn gradient(&self, y: &[f64], h: f64) -> Vec<f64> {
        (0..y.len())
            .map(|i| {
                let (mut p, mut m) = (y.to_vec(), y.to_vec());
                p[i] += h;
                m[i] -= h;
                (self.objective(&p) - self.objective(&m)) / (2.0 * h)
            })
            .collect()
    }
}

/// `k` waypoints uniform in `[−1, 1]^d`, a random start in `[−1, 1]^d` and a random start
/// velocity in `[−vscale, vscale]^d`, `α` uniform in `[0.2, 2]`.
pub fn random_instance(rng: &mut StdRng, k: usize, d: usize, vscale: f64) -> Instance {
    let mut uniform = |n: usize, s: f64| -> Vec<f64> { (0..n).map(|_| rng.random_range(-s..=s)).collect() };
    let x0 = uniform(d, 1.0);
    let v0 = uniform(d, vscale);
    let waypoints = uniform(k * d, 1.0);
    let alpha = rng.random_range(0.2..=2.0);
    Instance { dim: d, x0, v0, waypoints, alpha }
}

/// A seeded generator.
pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// An affine test problem: `r = A x − b`, `h = E x − e`, `g = G x − q`, linear cost `c`,
/// bounds; rows given densely over the `n` variables (the structure holds their nonzeros).
#[derive(Debug, Clone)]
pub struct Affine {
    pub n: usize,
    pub residuals: Vec<(Vec<f64>, f64)>,
    pub equalities: Vec<(Vec<f64>, f64)>,
    pub inequalities: Vec<(Vec<f64>, f64)>,
    pub cost: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Affine {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            residuals: Vec::new(),
            equalities: Vec::new(),
            inequalities: Vec::new(),
            cost: vec![0.0; n],
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
        }
    }

    fn rows(&self) -> impl Iterator<Item = &(Vec<f64>, f64)> {
        self.residuals.iter().chain(&self.equalities).chain(&self.inequalities)
    }
}

impl secmpc_runtime::nlp::Problem for Affine {
    fn dims(&self) -> secmpc_runtime::nlp::Dims {
        secmpc_runtime::nlp::Dims {
            vars: self.n,
            residuals: self.residuals.len(),
            equalities: self.equalities.len(),
            inequalities: self.inequalities.len(),
        }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for (i, (a, _)) in self.rows().enumerate() {
            for (j, v) in a.iter().enumerate() {
                if *v != 0.0 {
                    out.push((i, j));
                }
            }
        }
        out
    }

    fn linear_cost(&self, c: &mut [f64]) {
        c.copy_from_slice(&self.cost);
    }

    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&self.lower);
        upper.copy_from_slice(&self.upper);
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), secmpc_runtime::nlp::EvalError> {
        let mut e = 0;
        for (i, (a, b)) in self.rows().enumerate() {
            values[i] = a.iter().zip(x).map(|(a, x)| a * x).sum::<f64>() - b;
            for v in a.iter().filter(|v| **v != 0.0) {
                jac[e] = *v;
                e += 1;
            }
        }
        Ok(())
    }
}

/// `f(x) = (x − 1)² + (x²/2 − 2)²` as residuals `x − 1`, `x²/2 − 2`, with the exact
/// second-order hook (`∇²r₂ = 1`); `f' = x³ − 2x − 2`, `f'' = 3x² − 2` (indefinite for
/// `|x| < 0.816`).
#[derive(Debug, Clone, Copy)]
pub struct Cubic {
    pub exact: bool,
}

impl secmpc_runtime::nlp::Problem for Cubic {
    fn dims(&self) -> secmpc_runtime::nlp::Dims {
        secmpc_runtime::nlp::Dims { vars: 1, residuals: 2, equalities: 0, inequalities: 0 }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 0)]
    }

    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        if self.exact { vec![(0, 0)] } else { Vec::new() }
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), secmpc_runtime::nlp::EvalError> {
        values[0] = x[0] - 1.0;
        values[1] = 0.5 * x[0] * x[0] - 2.0;
        jac[0] = 1.0;
        jac[1] = x[0];
        Ok(())
    }

    fn add_hessian(
        &mut self,
        _x: &[f64],
        weights: &[f64],
        hessian: &mut [f64],
    ) -> Result<(), secmpc_runtime::nlp::EvalError> {
        hessian[0] += weights[1];
        Ok(())
    }
}

/// `r(x) = ln x − 1` (optimum `x = e`), with an evaluation error for `x ≤ 0`.
#[derive(Debug, Clone, Copy)]
pub struct Log;

impl secmpc_runtime::nlp::Problem for Log {
    fn dims(&self) -> secmpc_runtime::nlp::Dims {
        secmpc_runtime::nlp::Dims { vars: 1, residuals: 1, equalities: 0, inequalities: 0 }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        vec![(0, 0)]
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jac: &mut [f64]) -> Result<(), secmpc_runtime::nlp::EvalError> {
        if x[0] <= 0.0 {
            return Err(secmpc_runtime::nlp::EvalError("log of a non-positive number"));
        }
        values[0] = x[0].ln() - 1.0;
        jac[0] = 1.0 / x[0];
        Ok(())
    }
}
