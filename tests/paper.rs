//! The paper's analytic studies (§VI-D) against independent numbers: closed-form optima of
//! the 1-D timing problem, brute-force minimisation of eq. 17, the analytic step response of
//! the critically damped regulator, and the qualitative claims of Fig. 5 and the
//! five-waypoint comparison.

use std::process::{Command, Output};

use secmpc::paper::approach::{self, ALPHA, Regulator};
use secmpc::paper::hunting::{HostLoop, Hunting, Params};
use secmpc::paper::needle::{self, Fig5a};

/// `τ + α ψ` of one 1-D piece from `(x0, v0)` to rest at 0 (paper eq. 13, written out here).
fn one_piece_objective(x0: f64, v0: f64, tau: f64) -> f64 {
    let d = (0.0 - x0) - 0.5 * tau * v0;
    let v = 0.0 - v0;
    tau + ALPHA * (12.0 * d * d / tau.powi(3) + v * v / tau)
}

/// The global minimiser of `f` over `[0.01, 10]`: a log-spaced scan, then golden sections.
fn brute_force_min(f: impl Fn(f64) -> f64) -> f64 {
    let n = 20_000;
    let grid = |i: usize| 0.01 * 1000f64.powf(i as f64 / n as f64);
    let best = (0..=n).min_by(|&a, &b| f(grid(a)).total_cmp(&f(grid(b)))).expect("grid");
    let (mut lo, mut hi) = (grid(best.saturating_sub(1)), grid((best + 1).min(n)));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(a) < f(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn the_brute_force_reference_is_right_on_the_closed_form_case() {
    // From rest, τ* = (36 α d²)^(1/4): d = 1, α = 0.25 gives √3.
    assert!((brute_force_min(|t| one_piece_objective(1.0, 0.0, t)) - 3f64.sqrt()).abs() < 1e-7);
}

#[test]
fn timing_optimal_time_to_go_is_the_minimum_of_the_timing_problem() {
    let positions = [-5.0, -2.0, -1.0, -0.5, 0.0, 0.3, 1.0, 2.0, 5.0];
    let rows = approach::sweep(&positions, 1.0).expect("sweep");
    for r in rows {
        let expected = brute_force_min(|t| one_piece_objective(r.x0, 1.0, t));
        assert!(
            (r.timing_time - expected).abs() < 1e-5 * expected.max(1.0),
            "x0 = {}: time to go {} vs brute force {expected}",
            r.x0,
            r.timing_time
        );
        // ξ̈(0) = 2b of the cubic (paper eq. 10) with Δ = −x0, v1 = 0.
        let b = (3.0 * -r.x0 - expected * 2.0) / (expected * expected);
        assert!((r.timing_acc - 2.0 * b).abs() < 1e-3, "x0 = {}: a0 {} vs {}", r.x0, r.timing_acc, 2.0 * b);
    }
}

#[test]
fn closed_loop_time_to_go_falls_with_elapsed_time_and_it_arrives_when_it_said() {
    let cycle = 0.1;
    let run = approach::closed_loop(1.0, 1.0, cycle, 4.0).expect("closed loop");
    let tau = brute_force_min(|t| one_piece_objective(1.0, 1.0, t));
    let first = run.cycles[0];
    assert!((first.time_to_go - tau).abs() < 1e-6, "planned {} vs optimum {tau}", first.time_to_go);
    // Every cycle until arrival predicts the same arrival time: the time to go falls by the
    // elapsed time, exactly.
    let mut compared = 0;
    for c in run.cycles.iter().take_while(|c| !c.done) {
        assert!(
            (c.time + c.time_to_go - tau).abs() < 1e-6,
            "at t = {}: {} + {} vs {tau}",
            c.time,
            c.time,
            c.time_to_go
        );
        compared += 1;
    }
    assert!(compared as f64 >= (tau / cycle).floor(), "only {compared} cycles before done");
    // Done is reported in a cycle next to the predicted arrival.
    let done = run.done_at().expect("done");
    assert!((done - tau).abs() <= cycle + 1e-9, "done at {done}, predicted {tau}");
    // The executed motion is at the waypoint, at rest, at the predicted time — and not before.
    let at = |t: f64| {
        run.samples.iter().min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs())).copied().expect("samples")
    };
    let arrive = at(tau);
    assert!(arrive.x.abs() < 2e-3 && arrive.v.abs() < 2e-2, "at {tau}: x = {}, v = {}", arrive.x, arrive.v);
    let early = at(tau - 0.3);
    assert!(early.x.abs() > 0.02, "already at the waypoint 0.3 s early: x = {}", early.x);
    let later = at(tau + 1.0);
    assert!(later.x.abs() < 2e-3 && later.v.abs() < 1e-3, "does not hold the waypoint: {later:?}");
}

/// The short path of eq. 18 without running constraints, in 1-D, solved independently: the
/// `steps` positions after `q0` minimising `Σ dt (q_t − ξ(t·dt))² + w dt Σ ((q_{t+1} − 2q_t +
/// q_{t−1})/dt²)²` with the given `q_{−1}` (the controller's: `q0 − dt·v0 + ½dt²·a0`), by
/// Gaussian elimination on the normal equations.
fn short_path(xi: impl Fn(f64) -> f64, q0: f64, q_prev: f64, w: f64, dt: f64, steps: usize) -> Vec<f64> {
    // Rows over [q_1 … q_T] with a constant; q_0 and q_{−1} are constants.
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    for t in 1..=steps {
        let mut r = vec![0.0; steps];
        r[t - 1] = dt.sqrt();
        rows.push((r, dt.sqrt() * xi(t as f64 * dt)));
    }
    let wa = (w / dt.powi(3)).sqrt();
    for t in 0..steps as i64 {
        let mut r = vec![0.0; steps];
        let mut constant = 0.0;
        for (k, c) in [(t + 1, 1.0), (t, -2.0), (t - 1, 1.0)] {
            match k {
                k if k >= 1 => r[k as usize - 1] += wa * c,
                0 => constant += wa * c * q0,
                _ => constant += wa * c * q_prev,
            }
        }
        rows.push((r, -constant));
    }
    let mut m = vec![vec![0.0; steps + 1]; steps];
    for (r, b) in &rows {
        for i in 0..steps {
            for j in 0..steps {
                m[i][j] += r[i] * r[j];
            }
            m[i][steps] += r[i] * b;
        }
    }
    for c in 0..steps {
        let p = (c..steps).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs())).expect("pivot");
        m.swap(c, p);
        for r in 0..steps {
            if r != c {
                let f = m[r][c] / m[c][c];
                for k in c..=steps {
                    m[r][k] -= f * m[c][k];
                }
            }
        }
    }
    (0..steps).map(|i| m[i][steps] / m[i][i]).collect()
}

#[test]
fn executed_motion_follows_the_reference_as_the_short_path_optimum_says() {
    // Fig. 5b's executed motion follows the short path, which restarts from ξ* every cycle.
    // The first cycle's path, recomputed from eq. 18 with the default path_smoothness 0.001,
    // 0.1 s steps over the 1 s horizon and the start q₋₁ = q₀ − dt·v₀ + ξ̈*(0)dt²/2 (the
    // reference's own past): where the robot is at the end of the cycle against ξ*(0.1), i.e.
    // the jump at the first cycle boundary.
    let (x0, v0, dt) = (1.0, 1.0, 0.1);
    let run = approach::closed_loop(x0, v0, dt, 3.0).expect("closed loop");
    let tau = brute_force_min(|t| one_piece_objective(x0, v0, t));
    // ξ(t) = x0 + v0 t + b t² + c t³ with ξ(τ) = 0, ξ̇(τ) = 0.
    let (r1, r2) = (-x0 - v0 * tau, -v0);
    let c = (r2 * tau - 2.0 * r1) / tau.powi(3);
    let b = (r1 - c * tau.powi(3)) / (tau * tau);
    let xi = |t: f64| x0 + v0 * t + b * t * t + c * t.powi(3);
    let xi_dot = |t: f64| v0 + 2.0 * b * t + 3.0 * c * t * t;
    let q = short_path(xi, x0, x0 - dt * v0 + b * dt * dt, 0.001, dt, 10);
    // The plant follows the path's Hermite interpolation, with central-difference velocities.
    let expected = [xi(dt) - q[0], xi_dot(dt) - (q[1] - x0) / (2.0 * dt)];
    let jump = run.cycles[1].jump;
    assert!((jump[0] - expected[0]).abs() < 1e-6, "position jump {} vs {}", jump[0], expected[0]);
    assert!((jump[1] - expected[1]).abs() < 1e-5, "velocity jump {} vs {}", jump[1], expected[1]);
    assert!(jump[0].abs() < 1e-3, "jump {} m", jump[0]);
    // Started as if the robot had not been accelerating (q₋₁ = q₀ − dt·v₀), the same small
    // weight would smooth that kink at the price of several millimetres of lag; without the
    // smoothness term the path is on ξ*.
    let kinked = short_path(xi, x0, x0 - dt * v0, 0.001, dt, 10);
    assert!((xi(dt) - kinked[0]) > 5e-3 && (xi(dt) - kinked[0]) < 1e-2, "{} vs {}", kinked[0], xi(dt));
    let exact = short_path(xi, x0, x0 - dt * v0, 0.0, dt, 10);
    assert!((exact[0] - xi(dt)).abs() < 1e-9);
    // Until the 1 s horizon reaches the end of the spline the executed motion stays within a
    // millimetre of the reference at every cycle boundary; after that the short path rounds
    // off the spline's end (at rest, but with a nonzero acceleration) and lags more.
    let arrival = run.cycles[0].time_to_go;
    for c in run.cycles.iter().skip(1).filter(|c| c.time < arrival - 1.0) {
        assert!(c.jump[0].abs() < 1e-3, "jump {:?} at {} s", c.jump, c.time);
    }
}

#[test]
fn timing_optimal_peak_acceleration_stays_bounded_where_the_linear_regulator_grows() {
    // Rest-to-rest, the optimum is one cubic with peak |ẍ| = 6d/τ², τ² = 6√α d: exactly
    // 1/√α = 2 m/s², whatever the distance. The linear regulator's peak is kp·d at t = 0.
    let bound = 1.0 / ALPHA.sqrt();
    let (linear, clipped) = (Regulator::linear(), Regulator::clipped());
    let mut peaks = Vec::new();
    for d in [0.5, 1.0, 2.0, 4.0, 8.0] {
        let tau = (36.0 * ALPHA * d * d).powf(0.25);
        let run = approach::closed_loop(d, 0.0, 0.1, tau + 0.5).expect("closed loop");
        let peak = run.peak_acceleration();
        assert!((peak - bound).abs() < 0.1 * bound, "d = {d}: SECMPC peak {peak} vs {bound}");
        let lin = linear.simulate(d, 0.0, 10.0, 1e-3).iter().map(|s| s.a.abs()).fold(0.0, f64::max);
        assert!((lin - 2.0 * d).abs() < 1e-9, "d = {d}: linear regulator peak {lin} vs kp·d = {}", 2.0 * d);
        let clip = clipped.simulate(d, 0.0, 10.0, 1e-3).iter().map(|s| s.a.abs()).fold(0.0, f64::max);
        assert!(clip <= 2.0 * 2.0 + 1e-9, "d = {d}: clipped regulator peak {clip} > kp·2");
        peaks.push((d, peak, lin));
    }
    let (d, peak, lin) = peaks[peaks.len() - 1];
    assert!(lin > 7.0 * peak, "from d = {d} the regulator ({lin}) should far exceed SECMPC ({peak})");
    // Also moving, over the authors' sweep at v0 = 1: TimingOpt's initial acceleration stays
    // moderate at |x0| = 5 where the linear regulator commands −kp·x0 − kd·v0.
    let rows = approach::sweep(&[-5.0, 5.0], 1.0).expect("sweep");
    for r in rows {
        let lin = -2.0 * r.x0 - 2.0 * 2f64.sqrt();
        assert!((r.linear_acc - lin).abs() < 1e-12);
        assert!(
            r.timing_acc.abs() < 3.0 && lin.abs() > 7.0,
            "x0 = {}: TimingOpt {} vs linear {lin}",
            r.x0,
            r.timing_acc
        );
    }
}

#[test]
fn regulator_time_to_go_matches_the_critically_damped_step_response() {
    // From rest, x(t) = x0 (1 + ωt) e^(−ωt) with ω = √kp = √2; it reaches 0.01 once.
    let w = 2f64.sqrt();
    for x0 in [0.5, 1.0, 2.0] {
        let (mut lo, mut hi) = (0.0, 40.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if x0 * (1.0 + w * mid) * (-w * mid).exp() > approach::DECAY_TOL {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let t = Regulator::linear().time_to_go(x0, 0.0).expect("settles");
        assert!((t - lo).abs() < 2e-3, "x0 = {x0}: {t} vs {lo}");
    }
    // Clipped from far away: a phase at the terminal speed kp·2/kd = √2 m/s makes it slower.
    let far = Regulator::clipped().time_to_go(5.0, 0.0).expect("settles");
    let linear = Regulator::linear().time_to_go(5.0, 0.0).expect("settles");
    assert!(far > linear + 1.0, "clipped {far} vs linear {linear}");
}

/// `Σ τ + α Σ ψ` of the two-waypoint problem, written out (paper eq. 13, 17), with `α = 1`.
fn two_piece_objective(start: [f64; 2], v0: [f64; 2], tau: [f64; 2], v1: [f64; 2]) -> f64 {
    let psi = |x0: [f64; 2], va: [f64; 2], x1: [f64; 2], vb: [f64; 2], t: f64| {
        (0..2)
            .map(|j| {
                let d = (x1[j] - x0[j]) - 0.5 * t * (va[j] + vb[j]);
                12.0 * d * d / t.powi(3) + (vb[j] - va[j]).powi(2) / t
            })
            .sum::<f64>()
    };
    let [w1, w2] = needle::WAYPOINTS;
    tau[0] + tau[1] + psi(start, v0, w1, v1, tau[0]) + psi(w1, v1, w2, [0.0; 2], tau[1])
}

#[test]
fn fig5a_switches_from_steering_through_to_looping_back() {
    let study = Fig5a::run(&[[0.0, 1.0], [0.0, 2.0]]).expect("fig5a");
    for v0 in [[0.0, 1.0], [0.0, 2.0]] {
        let group: Vec<_> = study.paths.iter().filter(|p| p.v0 == v0).collect();
        assert_eq!(group.len(), needle::start_heights().len());
        for p in &group {
            // The reported optimum, re-evaluated independently, is a local minimum.
            let f = |tau: [f64; 2], v1: [f64; 2]| two_piece_objective(p.start, v0, tau, v1);
            let best = f(p.tau, p.v1);
            assert!((best - p.objective).abs() < 1e-8 * best, "objective {best} vs {}", p.objective);
            for (i, h) in [(0, 1e-4), (1, 1e-4), (2, 1e-4), (3, 1e-4), (0, -1e-4), (1, -1e-4), (2, -1e-4), (3, -1e-4)] {
                let (mut tau, mut v1) = (p.tau, p.v1);
                if i < 2 {
                    tau[i] += h;
                } else {
                    v1[i - 2] += h;
                }
                assert!(f(tau, v1) >= best - 1e-12, "y0 = {}: a step {h} on variable {i} improves", p.start[1]);
            }
            // The path passes the first waypoint at τ1.
            let passing = p.points.iter().min_by(|a, b| (a[0] - p.tau[0]).abs().total_cmp(&(b[0] - p.tau[0]).abs()));
            let q = passing.expect("points");
            assert!(q[1].hypot(q[2]) < 0.02, "y0 = {}: at τ1 the path is at {q:?}", p.start[1]);
            // Looping back: the path goes beyond the first waypoint before passing it.
            let overshoots = p.points.iter().any(|q| q[0] < p.tau[0] && q[2] > 0.02);
            assert_eq!(overshoots, p.loops, "y0 = {}: loops {} but overshoot {overshoots}", p.start[1], p.loops);
        }
        // Far starts steer straight through, near ones loop back, with one switch between.
        assert!(!group[0].loops && group[group.len() - 1].loops, "v0 = {v0:?}: no switch");
        let switches = group.windows(2).filter(|w| w[0].loops != w[1].loops).count();
        assert_eq!(switches, 1, "v0 = {v0:?}: the behaviour switches {switches} times");
    }
    // Where: a multi-start Nelder–Mead minimisation of eq. 17 (scipy, 192 starts per y0) puts
    // the first looping start at y0 = −0.15 for v0 = (0, 1) and at −0.30 for (0, 2).
    let switches = study.switches();
    let first = |v0: [f64; 2]| switches.iter().find(|s| s.v0 == v0).and_then(|s| s.first_looping);
    assert_eq!(first([0.0, 1.0]), Some(-0.15));
    assert_eq!(first([0.0, 2.0]), Some(-0.3));
}

#[test]
fn fig5a_paths_are_global_optima_on_a_grid_of_durations_and_velocities() {
    // No point of a coarse grid over (τ1, τ2, v1) beats the reported optimum: a local optimum
    // on the wrong branch (straight vs looping) would lose by seconds.
    let study = Fig5a::run(&[[0.0, 1.0], [0.0, 2.0]]).expect("fig5a");
    let taus1: Vec<f64> = (0..25).map(|i| 0.05 * 120f64.powf(i as f64 / 24.0)).collect();
    let taus2: Vec<f64> = (0..15).map(|i| 0.5 + 0.25 * i as f64).collect();
    let vx: Vec<f64> = (0..11).map(|i| -1.0 + 0.2 * i as f64).collect();
    let vy: Vec<f64> = (0..15).map(|i| -1.0 + 0.25 * i as f64).collect();
    for p in &study.paths {
        let mut grid_min = f64::INFINITY;
        for &t1 in &taus1 {
            for &t2 in &taus2 {
                for &x in &vx {
                    for &y in &vy {
                        grid_min = grid_min.min(two_piece_objective(p.start, p.v0, [t1, t2], [x, y]));
                    }
                }
            }
        }
        assert!(
            p.objective <= grid_min + 1e-9,
            "y0 = {}, v0 = {:?}: {} vs grid {grid_min}",
            p.start[1],
            p.v0,
            p.objective
        );
    }
}

/// `Σ (36 α d_k²)^(1/4)` with `α = 1`: the rest-to-rest optimum through the legs from the
/// origin through `waypoints`.
fn rest_to_rest(waypoints: &[[f64; 3]]) -> f64 {
    let mut from = [0.0; 3];
    let mut total = 0.0;
    for w in waypoints {
        let d = (0..3).map(|j| (w[j] - from[j]).powi(2)).sum::<f64>().sqrt();
        total += (36.0 * d * d).powf(0.25);
        from = *w;
    }
    total
}

#[test]
fn hunting_full_sequence_is_faster_on_average_through_perturbed_waypoints() {
    // The paper's claim: over 20 random trials with perturbed waypoints, the mean total time
    // of the full sequence is lower. Tested as a paired one-sided t-test at 5 % (t₀.₉₅(19) =
    // 1.73). Per trial it is faster in about 4 of 5 (83 of 100 seeds) and most of the rest
    // tie (both end chasing the same last waypoint); at these 20 seeds 19 faster, 1 slower,
    // asserted as at least 14 faster and at most 4 slower.
    let study = Hunting::run(&Params::default()).expect("hunting");
    assert_eq!(study.trials.len(), 20);
    let diffs: Vec<f64> = study.trials.iter().map(|t| t.one_phase.time - t.full.time).collect();
    let n = diffs.len() as f64;
    let mean = diffs.iter().sum::<f64>() / n;
    let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let t = mean / (sd / n.sqrt());
    assert!(t > 1.73, "paired t = {t:.2} (mean saving {mean:.2} s, sd {sd:.2} s)");
    assert!(study.full_wins() >= 14, "the full sequence is faster in only {} of 20 trials", study.full_wins());
    let slower = study.trials.iter().filter(|t| t.full.time > t.one_phase.time + 1e-9).count();
    assert!(slower <= 4, "the full sequence is slower in {slower} of 20 trials");
    for t in &study.trials {
        // Perturbations happened at about 2 Hz in both variants.
        for run in [t.full, t.one_phase] {
            let rate = run.perturbations as f64 / run.time;
            assert!(rate > 0.5 && rate < 4.0, "seed {}: {} perturbations in {} s", t.seed, run.perturbations, run.time);
        }
        // Each one-phase approach ends at rest: no faster than the rest-to-rest optimum over
        // the initial waypoints, less what the noise can plausibly shorten.
        let bound = rest_to_rest(&t.waypoints);
        assert!(t.one_phase.time > 0.8 * bound, "seed {}: {} s vs rest-to-rest {bound} s", t.seed, t.one_phase.time);
    }
    // What the perturbation costs the full sequence against its own unperturbed runs: at most
    // the 10 % at these seeds (12.96 against 12.21 s: +6.1 %; +9.6 % over seeds
    // 1–100, +11.5 % over 101–200).
    let cost = study.perturbation_cost();
    assert!(cost > 0.0 && cost <= 0.10, "the perturbation costs {:.1} %", 100.0 * cost);
    // Each part of the host loop counts: cycling at the fixed period only, the plan turns to
    // a jumped waypoint up to a cycle late (+8.6 %); checking at the cycles only, a waypoint
    // passed just before it jumps is not met either (+12.6 %).
    let fixed_rate = Hunting::run(&Params { host: HostLoop::FixedRate, ..Params::default() }).expect("hunting");
    let cycles_only = Hunting::run(&Params { host: HostLoop::CyclesOnly, ..Params::default() }).expect("hunting");
    let (fixed_rate, cycles_only) = (fixed_rate.perturbation_cost(), cycles_only.perturbation_cost());
    assert!(
        fixed_rate > cost + 0.015 && cycles_only > fixed_rate + 0.02,
        "{:.1} % with early cycles, {:.1} % at the fixed rate, {:.1} % at the cycles only",
        100.0 * cost,
        100.0 * fixed_rate,
        100.0 * cycles_only
    );
    assert!(study.trials.iter().all(|t| t.unperturbed.early_cycles == 0), "an early cycle without a perturbation");
    assert!(study.trials.iter().all(|t| t.full.early_cycles > 0), "a trial without an early cycle");
}

#[test]
fn hunting_completes_at_one_millisecond_cycles() {
    // A host that cycles at the plant's 1 kHz. These seeds once never finished: a timing
    // frozen by a stall kept its first duration at `tau_min` = 10 ms, so it never fell due at
    // 1 ms steps; and ten growing 1-ms cycles (a re-timing after a jump) counted as a stall.
    for seed in [16, 27] {
        let params = Params { trials: 1, seed, cycle: 0.001, ..Params::default() };
        let study = Hunting::run(&params).expect("hunting finishes");
        let t = &study.trials[0];
        assert!(
            t.full.time < 1.2 * t.unperturbed.time,
            "seed {seed}: {} s against {} s unperturbed",
            t.full.time,
            t.unperturbed.time
        );
    }
}

#[test]
fn hunting_without_perturbation_full_sequence_beats_one_phase_in_at_least_18_of_20_trials() {
    // Without noise the comparison isolates planning through the sequence from chasing a
    // moving waypoint. 30 ms cycles (the paper's control cycle) keep the progression check
    // close to the planned arrival.
    let cycle = 0.03;
    let study = Hunting::run(&Params { sigma: 0.0, cycle, ..Params::default() }).expect("hunting");
    assert!(study.full_wins() >= 18, "the full sequence is faster in only {} of 20 trials", study.full_wins());
    for t in &study.trials {
        assert_eq!(t.full.retargets + t.one_phase.retargets, 0, "seed {}: a waypoint was missed", t.seed);
        // The one-phase approaches are rest-to-rest legs: their optimum, up to the check of
        // each arrival at the cycle nearest to it and the short path's lag.
        let bound = rest_to_rest(&t.waypoints);
        assert!(
            (t.one_phase.time - bound).abs() < 5.0 * cycle + 0.05,
            "seed {}: {} s vs rest-to-rest {bound} s",
            t.seed,
            t.one_phase.time
        );
        // The full sequence arrives when its first plan said (Property 1).
        assert!(
            (t.full.time - t.full.planned).abs() < cycle,
            "seed {}: {} s vs planned {} s",
            t.seed,
            t.full.time,
            t.full.planned
        );
        assert!(t.full.time < bound, "seed {}: full {} s not below rest-to-rest {bound} s", t.seed, t.full.time);
    }
}

fn secmpc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_secmpc")).args(args).output().expect("the binary runs")
}

#[test]
fn cli_writes_figures_and_data_and_reports_errors() {
    let dir = std::env::temp_dir().join(format!("secmpc-paper-{}", std::process::id()));
    let out = dir.join("figures");
    let o = secmpc(&["paper", "fig5c", "--json", "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(json["files"].as_array().map(Vec::len), Some(3), "{json}");
    let png = std::fs::read(out.join("fig5c.png")).expect("png");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(out.join("fig5c.svg")).expect("svg");
    assert!(svg.contains("<svg") && svg.contains("time to go"));
    let csv = std::fs::read_to_string(out.join("fig5c.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 202, "header and 201 start positions");

    let o = secmpc(&["paper", "hunting", "--trials", "2", "--json", "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    for key in ["full", "one_phase"] {
        assert!(json[key]["mean"].as_f64().is_some_and(|m| m > 0.0) && json[key]["std"].is_f64(), "{json}");
    }
    assert!(json["ratio"].is_f64() && json["trials"] == 2, "{json}");
    assert!(json["unperturbed"]["mean"].as_f64().is_some_and(|m| m > 0.0), "{json}");
    assert!(json["perturbation_cost"].is_f64() && json["params"]["host"] == "early-cycles", "{json}");
    assert!(json["per_trial"][0]["early_cycles"][0].as_u64().is_some_and(|n| n > 0), "{json}");
    for host in ["fixed-rate", "cycles-only"] {
        let o = secmpc(&[
            "paper",
            "hunting",
            "--trials",
            "1",
            "--host",
            host,
            "--json",
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert_eq!(json["params"]["host"], host, "{json}");
        assert_eq!(json["per_trial"][0]["early_cycles"], serde_json::json!([0, 0]), "{json}");
    }
    let o = secmpc(&["paper", "hunting", "--host", "sometimes"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("early-cycles, fixed-rate, cycles-only"));

    // A directory that cannot be created: below a regular file.
    std::fs::write(dir.join("file"), b"").expect("file");
    let bad = dir.join("file").join("sub");
    let o = secmpc(&["paper", "fig5c", "--out", bad.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
    assert_eq!(secmpc(&["paper", "fig6"]).status.code(), Some(2));
    assert_eq!(secmpc(&["paper"]).status.code(), Some(2));
    assert_eq!(secmpc(&["paper", "hunting", "--trials", "0"]).status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
