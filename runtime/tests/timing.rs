//! Public-API tests of the timing problem, its solver and its spline, against independent
//! references: closed forms, dense scans, finite differences of an independently written
//! objective (paper eq. 12), and the principle of optimality.

mod common;

use common::{Instance, assert_close, random_instance, rng};
use rand::RngExt;
use secmpc_runtime::nlp::{LinearSolver, Settings, Status};
use secmpc_runtime::problems::timing::{ColdStart, Limit, TimingSettings, TimingSolver};

fn solver(dim: usize, alpha: f64) -> TimingSolver {
    TimingSolver::new(dim, TimingSettings { alpha, ..Default::default() }).expect("valid settings")
}

/// The solution as `y = (τ, v)` for [`Instance::objective`].
fn solution(t: &TimingSolver) -> Vec<f64> {
    [t.tau(), t.velocities()].concat()
}

#[test]
fn rest_to_rest_1d_matches_closed_form() {
    for alpha in [0.25, 1.0, 4.0] {
        for dist in [0.5, 1.0, 3.0, -2.0] {
            let mut t = solver(1, alpha);
            let stats = t.solve(&[dist], &[0.0], &[0.0]).expect("solve");
            assert_eq!(stats.status, Status::Converged);
            let expected = (36.0 * alpha * dist * dist).powf(0.25);
            assert_close(expected, t.tau()[0], 1e-10, 0.0, "τ* = (36 α d²)^(1/4)");
        }
    }
    let mut t = solver(1, 0.25);
    t.solve(&[1.0], &[0.0], &[0.0]).expect("solve");
    assert_close(3f64.sqrt(), t.tau()[0], 1e-12, 0.0, "α = 0.25, d = 1 gives √3");
}

/// Minimises `f(τ) = τ + α ψ(x0, v0, 0, 0, τ)` by a dense scan and a golden-section refinement.
fn scan_optimum(x0: f64, v0: f64, alpha: f64) -> f64 {
    let inst = Instance { dim: 1, x0: vec![x0], v0: vec![v0], waypoints: vec![0.0], alpha };
    minimise_1d(|tau| inst.objective(&[tau]), 0.01, 10.0)
}

/// The minimum of `f` on `[lo, hi]` by a dense scan of 10⁵ points and a golden-section
/// refinement around the best.
fn minimise_1d(f: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
    let n = 100_000;
    let best =
        (0..=n).map(|i| lo + (hi - lo) * i as f64 / n as f64).min_by(|a, b| f(*a).total_cmp(&f(*b))).unwrap_or(lo);
    let step = (hi - lo) / n as f64;
    let (mut a, mut b) = (best - step, best + step);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

/// A waypoint on a target that recedes at `v` from `d0` (1-D, from rest, α = 1): the timing
/// with the waypoint's motion finds the true intercept optimum, `min τ + 12α(d0 + vτ)²/τ³`,
/// whatever arrival the waypoint was predicted for; re-timing a fixed waypoint predicted for
/// the last τ (what a controller without the motion does, cycle after cycle) converges to a
/// later arrival.
#[test]
fn a_moving_first_waypoint_is_met_at_the_true_intercept_optimum() {
    let (d0, v, alpha) = (1.0, 0.3, 1.0);
    let optimum = minimise_1d(|tau| tau + 12.0 * alpha * (d0 + v * tau).powi(2) / tau.powi(3), 0.1, 10.0);
    for predicted_for in [0.5, 1.0, 2.5] {
        let mut t = solver(1, alpha);
        t.set_motion(Some(&[v]), predicted_for).expect("valid");
        let stats = t.solve(&[0.0], &[0.0], &[d0 + v * predicted_for]).expect("solve");
        assert_eq!(stats.status, Status::Converged);
        assert_close(optimum, t.tau()[0], 1e-7, 0.0, &format!("predicted for {predicted_for} s"));
        let (mut x, mut xd, mut xdd) = ([0.0], [0.0], [0.0]);
        t.spline().eval(t.tau()[0], &mut x, &mut xd, &mut xdd).expect("eval");
        assert_close(d0 + v * optimum, x[0], 1e-7, 0.0, "the spline ends where the target is");
    }
    let mut fixed = solver(1, alpha);
    let mut tau = 1.0;
    for _ in 0..100 {
        fixed.solve(&[0.0], &[0.0], &[d0 + v * tau]).expect("solve");
        tau = fixed.tau()[0];
    }
    assert!(tau > 1.05 * optimum, "fixed point {tau} against the optimum {optimum}");
    // Without a motion the solver is the fixed-waypoint one again.
    let mut t = solver(1, alpha);
    t.set_motion(Some(&[v]), 1.0).expect("valid");
    t.set_motion(None, 0.0).expect("valid");
    t.solve(&[0.0], &[0.0], &[d0]).expect("solve");
    assert_close((36.0 * alpha * d0 * d0).powf(0.25), t.tau()[0], 1e-10, 0.0, "fixed again");
    assert!(t.set_motion(Some(&[f64::NAN]), 1.0).is_err() && t.set_motion(Some(&[1.0, 2.0]), 1.0).is_err());
}

/// With a small α a rest-to-rest piece is as fast as its acceleration limit allows: its
/// acceleration is `±6Δ_j/τ²` at its ends, so `τ* = max_j √(6|Δ_j|/amax_j)` — here
/// `√(6·1/2) = √3` s from the first dimension (the second needs `√(6·2/8) ≈ 1.22` s, and an
/// unlimited third none).
#[test]
fn an_active_acceleration_limit_gives_the_hand_computed_duration() {
    let amax = Limit::PerDimension(vec![2.0, 8.0, f64::INFINITY]);
    let settings = TimingSettings { alpha: 1e-4, amax: Some(amax), ..Default::default() };
    let mut t = TimingSolver::new(3, settings).expect("valid");
    let stats = t.solve(&[0.0; 3], &[0.0; 3], &[1.0, -2.0, 4.0]).expect("solve");
    assert_eq!(stats.status, Status::Converged);
    assert_close(3f64.sqrt(), t.tau()[0], 1e-6, 0.0, "τ* = √(6Δ/amax)");
    let (_, a) = sampled_maxima(&t, 3);
    assert_close(2.0, a[0], 1e-5, 0.0, "the limit is reached");
    assert!(a[1] < 8.0, "{a:?}");
    // Without the limit the piece is much faster.
    let mut free = solver(3, 1e-4);
    free.solve(&[0.0; 3], &[0.0; 3], &[1.0, -2.0, 4.0]).expect("solve");
    assert!(free.tau()[0] < 0.5 * t.tau()[0], "{:?}", free.tau());
}

#[test]
fn moving_start_1d_matches_dense_scan() {
    // The reference's probe values: α = 0.25, waypoint 0.
    for (x0, v0, analytic) in [(-2.0, 1.0, 2.0), (2.0, 1.0, 3.0)] {
        let scanned = scan_optimum(x0, v0, 0.25);
        assert_close(analytic, scanned, 1e-6, 0.0, "scan reproduces the probe value");
        let mut t = solver(1, 0.25);
        let stats = t.solve(&[x0], &[v0], &[0.0]).expect("solve");
        assert_eq!(stats.status, Status::Converged);
        assert_close(analytic, t.tau()[0], 1e-10, 0.0, "moving start");
    }
    for (x0, v0) in [(1.5, -0.7), (-0.3, 2.0), (0.8, 0.8)] {
        let mut t = solver(1, 0.6);
        t.solve(&[x0], &[v0], &[0.0]).expect("solve");
        assert_close(scan_optimum(x0, v0, 0.6), t.tau()[0], 1e-7, 0.0, "scan optimum");
    }
}

/// Random 3-D instances: the finite-difference gradient of the independent objective vanishes
/// at the optimum (|∂f|∞ ≤ 1e-6, the accuracy of central differences with h = 1e-6), the
/// solver's own projected gradient is ≤ 1e-9·max(1, f), and no random perturbation lowers the
/// objective.
#[test]
fn random_3d_optimum_is_stationary_and_locally_minimal() {
    let mut r = rng(42);
    for case in 0..60 {
        let k = 1 + case % 6;
        let inst = random_instance(&mut r, k, 3, 1.0);
        let mut t = solver(3, inst.alpha);
        let stats = t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert_eq!(stats.status, Status::Converged, "case {case}");
        let y = solution(&t);
        let f = inst.objective(&y);
        assert_close(f, stats.cost, 1e-12, 0.0, "reported cost is the objective");
        assert!(stats.gradient_norm <= 1e-9 * f.max(1.0), "case {case}: {}", stats.gradient_norm);
        let grad = inst.gradient(&y, 1e-6);
        for (i, g) in grad.iter().enumerate() {
            let at_bound = i < k && (y[i] <= 0.01 + 1e-12 || y[i] >= 10.0 - 1e-12);
            if at_bound {
                // At τ_min the objective must increase inwards, at τ_max decrease.
                assert!(if y[i] <= 0.01 + 1e-12 { *g >= 0.0 } else { *g <= 0.0 });
            } else {
                assert!(g.abs() <= 1e-6, "case {case}, ∂f/∂y[{i}] = {g}");
            }
        }
        for _ in 0..100 {
            let scale = 10f64.powf(r.random_range(-4.0..=-1.5));
            let z: Vec<f64> = y
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let p = v + scale * r.random_range(-1.0..=1.0);
                    if i < k { p.clamp(0.01, 10.0) } else { p }
                })
                .collect();
            assert!(inst.objective(&z) >= f - 1e-12 * f, "case {case}: a perturbation lowered f");
        }
    }
}

#[test]
fn spline_interpolates_waypoints_with_returned_velocities_and_ends_at_rest() {
    let mut r = rng(7);
    let inst = random_instance(&mut r, 5, 3, 0.5);
    let mut t = solver(3, inst.alpha);
    t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
    let s = t.spline();
    let (mut x, mut xd, mut xdd) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    s.eval(0.0, &mut x, &mut xd, &mut xdd).expect("eval");
    assert_eq!((x.to_vec(), xd.to_vec()), (inst.x0.clone(), inst.v0.clone()));
    let mut time = 0.0;
    for k in 0..5 {
        time += t.tau()[k];
        s.eval(time, &mut x, &mut xd, &mut xdd).expect("eval");
        for j in 0..3 {
            assert_close(inst.waypoints[3 * k + j], x[j], 0.0, 1e-12, "waypoint");
            let v = if k < 4 { t.velocities()[3 * k + j] } else { 0.0 };
            assert_close(v, xd[j], 0.0, 1e-12, "knot velocity");
        }
    }
    assert_close(time, t.total_time(), 1e-14, 0.0, "total time");
    s.eval(time + 1.0, &mut x, &mut xd, &mut xdd).expect("eval");
    assert_eq!(xd, [0.0; 3]);
    for j in 0..3 {
        assert_close(inst.waypoints[12 + j], x[j], 0.0, 1e-12, "holds the end");
    }
}

#[test]
fn warm_start_from_perturbed_solution_beats_cold_start() {
    let mut r = rng(3);
    for cold in [ColdStart::RestToRest, ColdStart::Constant { tau: 10.0 }] {
        let inst = random_instance(&mut r, 5, 3, 0.5);
        let settings = TimingSettings { alpha: inst.alpha, cold_start: cold, ..Default::default() };
        let mut t = TimingSolver::new(3, settings).expect("valid");
        let cold_stats = t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        let y = solution(&t);
        let tau: Vec<f64> = t.tau().iter().map(|v| v * 1.02).collect();
        let vel: Vec<f64> = t.velocities().iter().map(|v| v + 0.01).collect();
        t.set_warm_start(&tau, &vel).expect("valid");
        let warm_stats = t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert_eq!(warm_stats.status, Status::Converged);
        assert!(
            warm_stats.iterations < cold_stats.iterations,
            "warm {} vs cold {}",
            warm_stats.iterations,
            cold_stats.iterations
        );
        for (a, b) in solution(&t).iter().zip(&y) {
            assert_close(*b, *a, 1e-8, 1e-9, "same optimum");
        }
    }
}

/// Principle of optimality (the paper's temporal consistency): after following the optimal
/// spline for δ, the re-optimised plan is the rest of the old one.
#[test]
fn time_shift_and_resolve_reproduces_the_remaining_plan() {
    let mut r = rng(11);
    let inst = random_instance(&mut r, 5, 3, 0.5);
    let mut t = solver(3, inst.alpha);
    t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
    let (tau, vel) = (t.tau().to_vec(), t.velocities().to_vec());
    let delta = 0.03;
    let (mut x, mut xd, mut xdd) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    t.spline().eval(delta, &mut x, &mut xd, &mut xdd).expect("eval");
    let remaining = t.shift_time(delta).expect("solution stored");
    assert_close(tau[0] - delta, remaining, 1e-15, 0.0, "remaining time");
    let stats = t.solve(&x, &xd, &inst.waypoints).expect("solve");
    assert_eq!(stats.status, Status::Converged);
    assert!(stats.iterations <= 3, "warm re-solve took {}", stats.iterations);
    assert_close(tau[0] - delta, t.tau()[0], 1e-8, 0.0, "τ_1 shifted");
    for k in 1..5 {
        assert_close(tau[k], t.tau()[k], 1e-8, 0.0, "later τ unchanged");
    }
    for (a, b) in t.velocities().iter().zip(&vel) {
        assert_close(*b, *a, 1e-8, 1e-9, "velocities unchanged");
    }
}

#[test]
fn the_time_left_falls_through_tau_min_however_short_the_steps() {
    // Shifted in 1 ms steps (shorter than tau_min = 10 ms), the first waypoint still falls due
    // τ_1 after the solve, and overdue goes negative; the stored duration, the warm start,
    // stays at tau_min.
    let mut r = rng(3);
    let inst = random_instance(&mut r, 3, 2, 0.5);
    let mut t = solver(2, inst.alpha);
    t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
    let tau = t.tau().to_vec();
    let steps = (tau[0] / 0.001).floor() as usize;
    let mut remaining = tau[0];
    for _ in 0..steps + 5 {
        remaining = t.shift_time(0.001).expect("solution stored");
    }
    assert_close(tau[0] - 0.001 * (steps + 5) as f64, remaining, 0.0, 1e-12, "time left");
    assert!(remaining < -0.004, "not overdue: {remaining}");
    assert!(t.first_remaining().is_some_and(|r| (r - remaining).abs() < 1e-15), "{:?}", t.first_remaining());
    assert_eq!(t.tau()[0], t.settings().tau_min);
    assert_eq!(&t.tau()[1..], &tau[1..], "later durations untouched");
    // A segment appended for a longer window keeps the time left.
    t.append_segment(1.0).expect("solution stored");
    assert_eq!(t.segments(), 4);
    assert!(t.first_remaining().is_some_and(|r| (r - remaining).abs() < 1e-15), "{:?}", t.first_remaining());
    assert_eq!(&t.velocities()[4..], &[0.0, 0.0], "the old last waypoint gets velocity 0");
    assert!(t.append_segment(0.0).is_err());
    // A new solution starts the count afresh.
    t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
    assert_eq!(t.first_remaining(), Some(t.tau()[0]));
}

#[test]
fn dropping_a_reached_segment_keeps_the_plan() {
    let mut r = rng(5);
    let inst = random_instance(&mut r, 4, 2, 0.5);
    let mut t = solver(2, inst.alpha);
    t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
    let (tau, vel) = (t.tau().to_vec(), t.velocities().to_vec());
    t.drop_first_segment().expect("has a solution");
    assert_eq!(t.tau(), &tau[1..]);
    // At the first waypoint with its velocity, the rest of the plan is optimal.
    let stats = t.solve(&inst.waypoints[..2], &vel[..2], &inst.waypoints[2..]).expect("solve");
    assert_eq!(stats.status, Status::Converged);
    assert!(stats.iterations <= 2, "took {}", stats.iterations);
    for k in 0..3 {
        assert_close(tau[k + 1], t.tau()[k], 1e-8, 0.0, "remaining τ");
    }
    // Drop down to nothing, then a cold start works again.
    for _ in 0..3 {
        t.drop_first_segment().expect("has a solution");
    }
    assert_eq!(t.segments(), 0);
    assert!(t.drop_first_segment().is_err());
    assert!(t.shift_time(0.1).is_none());
}

/// A stop at an interior waypoint fixes its velocity at 0, so the problem falls apart into
/// the plan up to that waypoint (ending at rest) and the plan from it at rest: both solved on
/// their own must give the same durations and velocities, and the spline is still there.
#[test]
fn a_stop_splits_the_plan_into_two_independent_ones() {
    for seed in 0..5 {
        let mut r = rng(40 + seed);
        let inst = random_instance(&mut r, 5, 3, 0.5);
        let (d, stop) = (3, 1 + (seed as usize % 3));
        let mut stops = vec![false; 5];
        stops[stop] = true;
        let mut whole = solver(d, inst.alpha);
        whole.set_stops(&stops);
        let stats = whole.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert_eq!(stats.status, Status::Converged);
        let mut before = solver(d, inst.alpha);
        before.solve(&inst.x0, &inst.v0, &inst.waypoints[..(stop + 1) * d]).expect("solve");
        let mut after = solver(d, inst.alpha);
        let at = &inst.waypoints[stop * d..(stop + 1) * d];
        after.solve(at, &[0.0; 3], &inst.waypoints[(stop + 1) * d..]).expect("solve");
        let tau = [before.tau(), after.tau()].concat();
        for (k, (a, b)) in whole.tau().iter().zip(&tau).enumerate() {
            assert_close(*b, *a, 1e-7, 0.0, &format!("seed {seed}: τ_{k}"));
        }
        let vel = [before.velocities(), &[0.0; 3], after.velocities()].concat();
        for (a, b) in whole.velocities().iter().zip(&vel) {
            assert_close(*b, *a, 1e-7, 1e-9, &format!("seed {seed}: velocities"));
        }
        let t_stop: f64 = whole.tau()[..=stop].iter().sum();
        let (mut x, mut xd, mut xdd) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        whole.spline().eval(t_stop, &mut x, &mut xd, &mut xdd).expect("eval");
        for j in 0..d {
            assert_close(at[j], x[j], 1e-12, 1e-12, "at the stop");
            assert!(xd[j].abs() < 1e-12, "seed {seed}: moving at the stop: {xd:?}");
        }
        // Without the stop the optimum passes the waypoint moving, and is faster.
        whole.set_stops(&[]);
        whole.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert!(whole.velocities()[stop * d..(stop + 1) * d].iter().any(|v| v.abs() > 1e-3));
        assert!(whole.total_time() < tau.iter().sum::<f64>());
    }
}

/// Samples `|ẋ_j|` and `|ẍ_j|` densely along the spline (including just inside every knot).
fn sampled_maxima(t: &TimingSolver, dim: usize) -> (Vec<f64>, Vec<f64>) {
    let s = t.spline();
    let (mut vmax, mut amax) = (vec![0.0_f64; dim], vec![0.0_f64; dim]);
    let (mut x, mut xd, mut xdd) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
    let end = s.end_time();
    let n = 20_000;
    let knots = s.knot_times().to_vec();
    let times = (0..=n)
        .map(|i| end * i as f64 / n as f64)
        .chain(knots.iter().flat_map(|k| [k - 1e-12, k + 1e-12]))
        .filter(|t| (0.0..=end).contains(t));
    for time in times {
        s.eval(time, &mut x, &mut xd, &mut xdd).expect("eval");
        for j in 0..dim {
            vmax[j] = vmax[j].max(xd[j].abs());
            amax[j] = amax[j].max(xdd[j].abs());
        }
    }
    (vmax, amax)
}

#[test]
fn limits_hold_along_the_whole_spline_and_cost_time() {
    let mut r = rng(19);
    for (case, cold) in
        [ColdStart::RestToRest, ColdStart::Constant { tau: 10.0 }].into_iter().cycle().take(12).enumerate()
    {
        let inst = random_instance(&mut r, 1 + case % 5, 3, 0.0); // from rest
        let mut free = solver(3, inst.alpha);
        free.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        let (v_free, a_free) = sampled_maxima(&free, 3);
        // Limits at 60 % of the unconstrained maxima, so they must be active.
        let vlim: Vec<f64> = v_free.iter().map(|v| 0.6 * v.max(0.05)).collect();
        let alim = 0.6 * a_free.iter().fold(0.0_f64, |m, a| m.max(*a));
        let settings = TimingSettings {
            alpha: inst.alpha,
            vmax: Some(Limit::PerDimension(vlim.clone())),
            amax: Some(Limit::Uniform(alim)),
            cold_start: cold,
            tau_max: 100.0, // the hull bound is conservative: a slow single piece needs room
            ..Default::default()
        };
        let mut limited = TimingSolver::new(3, settings).expect("valid");
        let stats = limited.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert_eq!(stats.status, Status::Converged, "case {case}: {stats:?} τ = {:?}", limited.tau());
        let (v_lim, a_lim) = sampled_maxima(&limited, 3);
        for j in 0..3 {
            assert!(v_lim[j] <= vlim[j] * (1.0 + 1e-7), "case {case}: |v_{j}| {} > {}", v_lim[j], vlim[j]);
            assert!(a_lim[j] <= alim * (1.0 + 1e-7), "case {case}: |a_{j}| {} > {alim}", a_lim[j]);
        }
        assert!(
            limited.total_time() > free.total_time() * (1.0 + 1e-6),
            "case {case}: limited {} vs free {}",
            limited.total_time(),
            free.total_time()
        );
        // Warm re-solve after a time shift keeps the limits.
        let (mut x, mut xd, mut xdd) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        limited.spline().eval(0.03, &mut x, &mut xd, &mut xdd).expect("eval");
        limited.shift_time(0.03);
        let warm = limited.solve(&x, &xd, &inst.waypoints).expect("solve");
        assert_eq!(warm.status, Status::Converged);
        assert!(
            warm.iterations < stats.iterations.max(2),
            "case {case}: warm {} cold {}",
            warm.iterations,
            stats.iterations
        );
        let (v_lim, a_lim) = sampled_maxima(&limited, 3);
        for j in 0..3 {
            assert!(v_lim[j] <= vlim[j] * (1.0 + 1e-7));
            assert!(a_lim[j] <= alim * (1.0 + 1e-7));
        }
    }
}

#[test]
fn dense_and_sparse_paths_agree() {
    let mut r = rng(23);
    let inst = random_instance(&mut r, 12, 3, 0.5); // 45 variables
    let mut results = Vec::new();
    for linear_solver in [LinearSolver::Dense, LinearSolver::Sparse] {
        let settings = TimingSettings {
            alpha: inst.alpha,
            vmax: Some(Limit::Uniform(1.0)),
            nlp: Settings { linear_solver, ..TimingSettings::default_nlp() },
            ..Default::default()
        };
        let mut t = TimingSolver::new(3, settings).expect("valid");
        let stats = t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
        assert_eq!(stats.status, Status::Converged);
        assert_eq!(t.nlp_solver(12).expect("built").uses_dense(), linear_solver == LinearSolver::Dense);
        results.push((stats.iterations, solution(&t)));
    }
    for (a, b) in results[0].1.iter().zip(&results[1].1) {
        assert_close(*a, *b, 1e-9, 1e-10, "dense vs sparse");
    }
}

#[test]
fn shrinking_and_growing_k_uses_cached_stages() {
    let mut r = rng(31);
    let inst = random_instance(&mut r, 6, 2, 0.3);
    let mut t = solver(2, inst.alpha);
    t.prepare(6).expect("prepare");
    for k in (1..=6).rev().chain(2..=6) {
        let w = &inst.waypoints[(6 - k) * 2..];
        let stats = t.solve(&inst.x0, &inst.v0, w).expect("solve");
        assert_eq!(stats.status, Status::Converged);
        assert_eq!(t.segments(), k);
        let fresh = {
            let mut f = solver(2, inst.alpha);
            f.solve(&inst.x0, &inst.v0, w).expect("solve");
            f.tau().to_vec()
        };
        for (a, b) in t.tau().iter().zip(&fresh) {
            assert_close(*b, *a, 1e-9, 0.0, "cached stage equals a fresh solver");
        }
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut t = solver(2, 1.0);
    assert!(t.solve(&[0.0, 0.0], &[0.0, 0.0], &[]).is_err());
    assert!(t.solve(&[0.0], &[0.0, 0.0], &[1.0, 1.0]).is_err());
    assert!(t.solve(&[0.0, 0.0], &[0.0, 0.0], &[1.0, 1.0, 2.0]).is_err());
    assert!(t.solve(&[0.0, f64::NAN], &[0.0, 0.0], &[1.0, 1.0]).is_err());
    assert!(t.solve(&[0.0, 0.0], &[0.0, 0.0], &[1.0, f64::INFINITY]).is_err());
    assert!(t.set_warm_start(&[1.0, -1.0], &[0.0, 0.0]).is_err());
    assert!(t.set_warm_start(&[1.0, 1.0], &[0.0]).is_err());
    assert!(t.solve(&[0.0, 0.0], &[0.0, 0.0], &[1.0, 1.0]).is_ok());
    // Coincident waypoints and a huge start velocity are solved, not rejected.
    let stats = t.solve(&[1.0, 1.0], &[50.0, -50.0], &[1.0, 1.0, 1.0, 1.0]).expect("solve");
    assert!(stats.cost.is_finite());
}

/// Gauss-Newton alone converges only linearly on this problem (its Hessian is 0.375× the true
/// one for 1-D rest-to-rest); the exact second-order terms make the same solve quadratic.
#[test]
fn exact_hessian_terms_beat_gauss_newton() {
    let mut r = rng(17);
    for _ in 0..10 {
        let inst = random_instance(&mut r, 5, 3, 0.5);
        let run = |use_second_order: bool| {
            let settings = TimingSettings {
                alpha: inst.alpha,
                nlp: Settings { use_second_order, max_iterations: 1000, ..TimingSettings::default_nlp() },
                ..Default::default()
            };
            let mut t = TimingSolver::new(3, settings).expect("valid");
            let stats = t.solve(&inst.x0, &inst.v0, &inst.waypoints).expect("solve");
            assert_eq!(stats.status, Status::Converged);
            (stats.iterations, solution(&t))
        };
        let ((exact, y_exact), (gn, y_gn)) = (run(true), run(false));
        assert!(2 * exact < gn, "exact {exact} vs Gauss-Newton {gn}");
        for (a, b) in y_exact.iter().zip(&y_gn) {
            assert_close(*a, *b, 1e-7, 1e-8, "same optimum");
        }
    }
    // 1-D rest-to-rest: f = τ + 12αΔ²/τ³; Gauss-Newton's 2r'² is 54αΔ²/τ⁵, f'' is 144αΔ²/τ⁵.
    assert_close(0.375, 54.0 / 144.0, 0.0, 1e-15, "ratio");
}

/// A seeded sweep over wide scales (distances 0.01–3, start speeds up to 30, `α` 0.01–10,
/// limits 0.1–10, coincident waypoints, K ≤ 7, d ≤ 3): without limits every solve converges;
/// with limits (start velocity inside them) at least 96 % converge (97.0 % measured; the rest
/// are near-infeasible instances that end at the iteration limit or as infeasible), none
/// fails numerically, and every converged spline respects its limits at 400 samples.
#[test]
fn robustness_sweep() {
    let mut r = rng(99);
    let (mut free_ok, mut limited_ok, mut limited_total) = (0, 0, 0);
    let cases = 1200;
    for case in 0..cases {
        let d = 1 + case % 3;
        let k = 1 + (case / 3) % 7;
        let scale = 10f64.powf(r.random_range(-2.0..=0.5));
        let vscale = 10f64.powf(r.random_range(-3.0..=1.5));
        let (vmax, amax) = (10f64.powf(r.random_range(-1.0..=1.0)), 10f64.powf(r.random_range(-1.0..=1.0)));
        let limited = case % 2 == 0;
        let settings = TimingSettings {
            alpha: 10f64.powf(r.random_range(-2.0..=1.0)),
            vmax: limited.then_some(Limit::Uniform(vmax)),
            amax: limited.then_some(Limit::Uniform(amax)),
            tau_max: 100.0,
            ..Default::default()
        };
        let x0: Vec<f64> = (0..d).map(|_| scale * r.random_range(-1.0..=1.0)).collect();
        let v0: Vec<f64> = (0..d)
            .map(|_| {
                let v = vscale * r.random_range(-1.0..=1.0);
                if limited { v.clamp(-0.9 * vmax, 0.9 * vmax) } else { v }
            })
            .collect();
        let mut w: Vec<f64> = (0..k * d).map(|_| scale * r.random_range(-1.0..=1.0)).collect();
        if case % 7 == 0 {
            w[..d].copy_from_slice(&x0); // the first waypoint is the start
        }
        let mut t = TimingSolver::new(d, settings).expect("valid");
        let stats = t.solve(&x0, &v0, &w).expect("valid input");
        assert_ne!(stats.status, Status::NumericalFailure, "case {case}: {stats:?}");
        if !limited {
            assert_eq!(stats.status, Status::Converged, "case {case}: {stats:?}");
            free_ok += 1;
            continue;
        }
        limited_total += 1;
        if stats.status == Status::Converged {
            limited_ok += 1;
            let s = t.spline();
            let (mut x, mut xd, mut xdd) = (vec![0.0; d], vec![0.0; d], vec![0.0; d]);
            for i in 0..=400 {
                s.eval(s.end_time() * f64::from(i) / 400.0, &mut x, &mut xd, &mut xdd).expect("eval");
                for j in 0..d {
                    assert!(xd[j].abs() <= vmax * (1.0 + 1e-6), "case {case}: v {} > {vmax}", xd[j]);
                    assert!(xdd[j].abs() <= amax * (1.0 + 1e-6), "case {case}: a {} > {amax}", xdd[j]);
                }
            }
        }
    }
    assert_eq!(free_ok, cases / 2);
    assert!(limited_ok * 100 >= 96 * limited_total, "{limited_ok}/{limited_total} converged");
}

#[test]
fn a_time_budget_stops_the_solve_with_its_best_iterate() {
    // The controller gives the timing problem a share of the cycle budget: a spent budget is
    // a status (with a usable iterate), and lifting it solves to convergence again.
    let mut t = solver(3, 1.0);
    let (x0, v0, wps) = ([0.0; 3], [0.0; 3], [1.0, 0.5, -0.2, 0.3, 1.0, 0.4]);
    t.set_time_budget(Some(std::time::Duration::from_nanos(1)));
    let stats = t.solve(&x0, &v0, &wps).expect("solve");
    assert_eq!(stats.status, Status::OutOfTime);
    assert!(t.tau().iter().all(|d| d.is_finite() && *d > 0.0), "{:?}", t.tau());
    t.set_time_budget(None);
    t.reset();
    let stats = t.solve(&x0, &v0, &wps).expect("solve");
    assert_eq!(stats.status, Status::Converged);
}
