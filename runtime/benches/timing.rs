//! Timing-problem benchmarks (divan), then a percentile report.
//!
//! Instance: 5 waypoints uniform in `[−1, 1]³` (seed 4), from rest at the origin, `α = 1`.
//! - `cold`: build a [`TimingSolver`] and solve from a cold start, as `secmpc timing` does;
//! - `warm`: one MPC cycle: from the stored optimum, `τ_1 −= 0.03`, the start state moved
//!   along the spline to `t = 0.03`, re-solve (the restore of the warm start is inside the
//!   timed body, ~50 ns). Without perturbation the shifted plan is still optimal (temporal
//!   consistency), so this converges at the first gradient test;
//! - `warm_perturbed`: the same cycle with every waypoint moved by up to 1 cm per axis (as
//!   the reference's "hunting" experiment perturbs them), which takes real Newton steps;
//! - `cold_limited`, `warm_limited`: the same with `|ẋ_j| ≤ 0.8`, `|ẍ_j| ≤ 1.5` (active), which
//!   runs the augmented-Lagrangian path;
//! - `crossover`: the perturbed warm cycle for `K` segments (`4K − 3` variables) on the
//!   dense and sparse linear-algebra paths.
//!
//! After the divan table, `main` prints p50/p99 of the cold and warm solves from its own
//! sample loop, iteration counts, and the objective against an emulation of the reference
//! solver settings.
//!
//! Run: `cargo bench -p secmpc-runtime --bench timing`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use secmpc_runtime::nlp::{LinearSolver, Settings};
use secmpc_runtime::problems::timing::{ColdStart, TimingSettings, TimingSolver};

const DIM: usize = 3;
const SHIFT: f64 = 0.03;

fn waypoints(k: usize, seed: u64) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..k * DIM).map(|_| rng.random_range(-1.0..=1.0)).collect()
}

fn settings() -> TimingSettings {
    TimingSettings { alpha: 1.0, ..Default::default() }
}

/// A solver holding the optimum for `w`, the optimum, the start state at `t = SHIFT`, and
/// the waypoints of the next cycle (`w` plus a seeded perturbation of at most `noise`).
struct Warm {
    solver: TimingSolver,
    tau: Vec<f64>,
    vel: Vec<f64>,
    x: [f64; DIM],
    xd: [f64; DIM],
    w: Vec<f64>,
}

impl Warm {
    fn new(settings: TimingSettings, w: Vec<f64>, noise: f64) -> Self {
        let mut solver = TimingSolver::new(DIM, settings).expect("valid settings");
        solver.solve(&[0.0; DIM], &[0.0; DIM], &w).expect("valid instance");
        let (mut x, mut xd, mut xdd) = ([0.0; DIM], [0.0; DIM], [0.0; DIM]);
        solver.spline().eval(SHIFT, &mut x, &mut xd, &mut xdd).expect("eval");
        let mut rng = StdRng::seed_from_u64(99);
        let w = w.iter().map(|v| v + noise * rng.random_range(-1.0..=1.0)).collect();
        Self { tau: solver.tau().to_vec(), vel: solver.velocities().to_vec(), solver, x, xd, w }
    }

    /// One warm MPC cycle; returns the number of Newton iterations.
    fn cycle(&mut self) -> usize {
        self.solver.set_warm_start(&self.tau, &self.vel).expect("valid warm start");
        self.solver.shift_time(SHIFT);
        self.solver
            .solve(black_box(&self.x), black_box(&self.xd), black_box(&self.w))
            .expect("valid instance")
            .iterations
    }
}

fn cold_solve(settings: &TimingSettings, w: &[f64]) -> usize {
    let mut solver = TimingSolver::new(DIM, settings.clone()).expect("valid settings");
    solver.solve(black_box(&[0.0; DIM]), black_box(&[0.0; DIM]), black_box(w)).expect("valid instance").iterations
}

#[divan::bench]
fn cold(bencher: divan::Bencher) {
    let (s, w) = (settings(), waypoints(5, 4));
    bencher.bench_local(|| cold_solve(&s, &w));
}

#[divan::bench]
fn cold_reference_init(bencher: divan::Bencher) {
    let s = TimingSettings { cold_start: ColdStart::Constant { tau: 10.0 }, ..settings() };
    let w = waypoints(5, 4);
    bencher.bench_local(|| cold_solve(&s, &w));
}

#[divan::bench]
fn cold_limited(bencher: divan::Bencher) {
    bencher.bench_local(|| cold_solve(&limited(), &waypoints(5, 4)));
}

#[divan::bench]
fn warm_limited(bencher: divan::Bencher) {
    let mut warm = Warm::new(limited(), waypoints(5, 4), 0.01);
    bencher.bench_local(|| warm.cycle());
}

/// The benchmark instance's settings with `|ẋ_j| ≤ 0.8`, `|ẍ_j| ≤ 1.5` (both active).
fn limited() -> TimingSettings {
    TimingSettings {
        vmax: Some(secmpc_runtime::problems::timing::Limit::Uniform(0.8)),
        amax: Some(secmpc_runtime::problems::timing::Limit::Uniform(1.5)),
        ..settings()
    }
}

#[divan::bench]
fn warm(bencher: divan::Bencher) {
    let mut warm = Warm::new(settings(), waypoints(5, 4), 0.0);
    bencher.bench_local(|| warm.cycle());
}

#[divan::bench]
fn warm_perturbed(bencher: divan::Bencher) {
    let mut warm = Warm::new(settings(), waypoints(5, 4), 0.01);
    bencher.bench_local(|| warm.cycle());
}

#[divan::bench(args = [2, 4, 6, 8, 10, 12, 16, 24, 32])]
fn crossover_dense(bencher: divan::Bencher, k: usize) {
    crossover(bencher, k, LinearSolver::Dense);
}

#[divan::bench(args = [2, 4, 6, 8, 10, 12, 16, 24, 32])]
fn crossover_sparse(bencher: divan::Bencher, k: usize) {
    crossover(bencher, k, LinearSolver::Sparse);
}

fn crossover(bencher: divan::Bencher, k: usize, linear_solver: LinearSolver) {
    let s = TimingSettings { nlp: Settings { linear_solver, ..TimingSettings::default_nlp() }, ..settings() };
    let mut warm = Warm::new(s, waypoints(k, 100 + k as u64), 0.01);
    bencher.bench_local(|| warm.cycle());
}

/// The reference's solver settings emulated in our core: τ = 10, v = 0 cold start,
/// Gauss-Newton only, constant damping 1e-2, `stepMax` 1, `stopTolerance` 1e-4 on the step.
fn reference_emulation() -> TimingSettings {
    TimingSettings {
        cold_start: ColdStart::Constant { tau: 10.0 },
        nlp: Settings {
            use_second_order: false,
            damping_init: 1e-2,
            damping_min: 1e-2,
            damping_max: 1e-2 * 1.000_001,
            damping_increase: 1.000_000_1,
            damping_decrease: 1.0,
            max_step: 1.0,
            armijo: 0.01,
            step_tolerance: 1e-4,
            max_iterations: 1000,
            ..TimingSettings::default_nlp()
        },
        ..settings()
    }
}

fn percentiles(mut samples: Vec<Duration>) -> (f64, f64, f64) {
    samples.sort();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize].as_secs_f64() * 1e6;
    (at(0.5), at(0.99), at(1.0))
}

fn report() {
    let w = waypoints(5, 4);
    let n = 5000;
    let s = settings();
    let cold: Vec<Duration> = (0..n)
        .map(|_| {
            let t = Instant::now();
            cold_solve(&s, &w);
            t.elapsed()
        })
        .collect();
    let sample_warm = |noise: f64| -> Vec<Duration> {
        let mut warm = Warm::new(settings(), w.clone(), noise);
        (0..n)
            .map(|_| {
                let t = Instant::now();
                warm.cycle();
                t.elapsed()
            })
            .collect()
    };
    let warm_times = sample_warm(0.0);
    let perturbed_times = sample_warm(0.01);
    let (c50, c99, cmax) = percentiles(cold);
    let (w50, w99, wmax) = percentiles(warm_times);
    let (p50, p99, pmax) = percentiles(perturbed_times);
    println!("\nsample loop, {n} runs each [µs]:   p50      p99      max");
    println!("  cold (build + solve)       {c50:8.2} {c99:8.2} {cmax:8.2}");
    println!("  warm (30 ms shift)         {w50:8.2} {w99:8.2} {wmax:8.2}");
    println!("  warm, waypoints ±1 cm      {p50:8.2} {p99:8.2} {pmax:8.2}");

    for (name, st) in [
        ("ours, rest-to-rest init", settings()),
        ("ours, reference init τ=10", TimingSettings { cold_start: ColdStart::Constant { tau: 10.0 }, ..settings() }),
        ("reference emulation", reference_emulation()),
    ] {
        let mut solver = TimingSolver::new(DIM, st).expect("valid");
        let stats = solver.solve(&[0.0; DIM], &[0.0; DIM], &w).expect("valid");
        let objective = solver.objective().unwrap_or(f64::NAN);
        println!(
            "  {name:28} status {:9} iterations {:3} evaluations {:3} objective {:.15} |∇|∞ {:.1e} time {:.1} µs",
            stats.status.as_str(),
            stats.iterations,
            stats.evaluations,
            objective,
            stats.gradient_norm,
            stats.time.as_secs_f64() * 1e6
        );
    }
    cold_start_statistics();
    for noise in [0.0, 0.01] {
        let mut warm = Warm::new(settings(), w.clone(), noise);
        println!("  warm cycle iterations (waypoints ±{noise} m): {}", warm.cycle());
    }
}

/// Cold-start iterations of both initialisations over 500 random instances (K = 5 in
/// `[−1, 1]³`, from rest at the origin, α = 1), without and with limits.
fn cold_start_statistics() {
    use secmpc_runtime::problems::timing::Limit;
    for limited in [false, true] {
        for cold in [ColdStart::RestToRest, ColdStart::Constant { tau: 10.0 }] {
            let settings = TimingSettings {
                cold_start: cold,
                vmax: limited.then_some(Limit::Uniform(0.8)),
                amax: limited.then_some(Limit::Uniform(1.5)),
                tau_max: if limited { 100.0 } else { 10.0 },
                ..settings()
            };
            let (mut its, mut evals, mut worst, mut converged) = (0, 0, 0, 0);
            let runs = 500;
            for seed in 0..runs {
                let mut solver = TimingSolver::new(DIM, settings.clone()).expect("valid");
                let stats = solver.solve(&[0.0; DIM], &[0.0; DIM], &waypoints(5, 1000 + seed)).expect("valid");
                its += stats.iterations;
                evals += stats.evaluations;
                worst = worst.max(stats.iterations);
                converged += usize::from(stats.status == secmpc_runtime::nlp::Status::Converged);
            }
            let mean = |v: usize| v as f64 / runs as f64;
            println!(
                "  cold start {cold:?}, limits {limited}: iterations mean {:.1} max {worst}, evaluations mean {:.1}, converged {converged}/{runs}",
                mean(its),
                mean(evals)
            );
        }
    }
}

/// Dense vs sparse on the perturbed warm cycle, interleaved sample by sample so that load
/// drift on a shared machine affects both paths alike: medians and their ratio.
fn crossover_report() {
    println!("\ndense vs sparse, perturbed warm cycle, interleaved, 2000 samples each [µs]:");
    println!("    K    n   dense  sparse  dense/sparse");
    for k in [2, 3, 4, 5, 6, 7, 8, 10, 12, 16, 24, 32] {
        let mut cases = [LinearSolver::Dense, LinearSolver::Sparse].map(|linear_solver| {
            let s = TimingSettings { nlp: Settings { linear_solver, ..TimingSettings::default_nlp() }, ..settings() };
            (Warm::new(s, waypoints(k, 100 + k as u64), 0.01), Vec::with_capacity(2000))
        });
        for _ in 0..2000 {
            for (warm, times) in &mut cases {
                let t = Instant::now();
                warm.cycle();
                times.push(t.elapsed());
            }
        }
        let [(_, dense), (_, sparse)] = cases;
        let (d, s) = (percentiles(dense).0, percentiles(sparse).0);
        println!("  {k:3}  {:3}  {d:6.2}  {s:6.2}  {:.2}", 4 * k - 3, d / s);
    }
}

fn main() {
    divan::main();
    report();
    crossover_report();
}
