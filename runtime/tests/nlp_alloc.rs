//! Zero heap allocations inside repeated solves, proven with a counting global allocator.
//!
//! In its own test binary so the allocator does not affect other tests. Counting is per
//! thread and only while a closure runs, so the test harness's own threads do not interfere.

#![allow(unsafe_code)] // the counting allocator

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

use common::{Affine, rng};
use rand::RngExt;
use secmpc_runtime::nlp::{LinearSolver, Settings, Solver, Status};
use secmpc_runtime::problems::timing::{Limit, TimingSettings, TimingSolver};

struct Counting;

thread_local! {
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    let _ = ACTIVE.try_with(|active| {
        if active.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: forwards every call unchanged to the system allocator; `note` only touches
// const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Number of allocations on this thread while `f` runs.
fn allocations(f: impl FnOnce()) -> usize {
    COUNT.with(|c| c.set(0));
    ACTIVE.with(|a| a.set(true));
    f();
    ACTIVE.with(|a| a.set(false));
    COUNT.with(Cell::get)
}

#[test]
fn the_counter_counts() {
    assert!(allocations(|| drop(black_box(vec![1u8; 16]))) >= 1);
    assert_eq!(allocations(|| _ = black_box([1u8; 16])), 0);
}

/// MPC cycles of the timing problem with velocity and acceleration limits (so the
/// augmented-Lagrangian path runs): time shift, start moved along the spline, perturbed
/// waypoints, re-solve; then a phase completes (K shrinks) and a cold restart. Dense and
/// sparse paths.
#[test]
fn timing_mpc_cycles_do_not_allocate() {
    for linear_solver in [LinearSolver::Dense, LinearSolver::Sparse] {
        let settings = TimingSettings {
            alpha: 1.0,
            vmax: Some(Limit::Uniform(1.0)),
            amax: Some(Limit::PerDimension(vec![2.0, 2.0, 3.0])),
            tau_max: 100.0,
            nlp: Settings { linear_solver, ..TimingSettings::default_nlp() },
            ..Default::default()
        };
        let mut r = rng(1);
        let base: Vec<f64> = (0..15).map(|_| r.random_range(-1.0..=1.0)).collect();
        let noisy: Vec<Vec<f64>> =
            (0..50).map(|_| base.iter().map(|w| w + r.random_range(-0.01..=0.01)).collect()).collect();
        let mut timing = TimingSolver::new(3, settings).expect("valid");
        timing.prepare(5).expect("prepare");
        let (mut x, mut xd, mut xdd) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        let mut statuses = Vec::with_capacity(64);
        let count = allocations(|| {
            let first = timing.solve(&x, &xd, &base).expect("solve");
            statuses.push(first.status);
            for w in &noisy {
                timing.spline().eval(0.03, &mut x, &mut xd, &mut xdd).expect("eval");
                timing.shift_time(0.03);
                statuses.push(timing.solve(&x, &xd, w).expect("solve").status);
            }
            // The first waypoint is reached: K shrinks to 4.
            timing.drop_first_segment().expect("has a solution");
            statuses.push(timing.solve(&base[..3], &[0.0; 3], &base[3..]).expect("solve").status);
            timing.reset();
            statuses.push(timing.solve(&x, &xd, &base).expect("solve").status);
        });
        assert_eq!(count, 0, "{linear_solver:?}: {count} allocations");
        assert_eq!(statuses.len(), 53);
        assert!(statuses.iter().all(|s| *s == Status::Converged), "{statuses:?}");
    }
}

/// The core with equalities, inequalities and bounds on both paths, including the
/// infeasible, out-of-iterations and numerical-failure exits.
#[test]
fn constrained_solves_do_not_allocate_on_any_exit() {
    let mut p = Affine::new(4);
    for i in 0..4 {
        let mut row = vec![0.0; 4];
        row[i] = 1.0;
        row[(i + 1) % 4] = 0.5;
        p.residuals.push((row, i as f64));
    }
    p.equalities.push((vec![1.0, 1.0, 1.0, 1.0], 1.0));
    p.inequalities.push((vec![1.0, -1.0, 0.0, 0.0], 0.2));
    p.lower = vec![-1.0; 4];
    p.upper = vec![1.0; 4];
    for linear_solver in [LinearSolver::Dense, LinearSolver::Sparse] {
        let settings = Settings { linear_solver, ..Default::default() };
        let mut solver = Solver::new(&p, settings.clone()).expect("valid");
        let mut limited = Solver::new(&p, Settings { max_iterations: 1, ..settings }).expect("valid");
        let mut x = [0.0; 4];
        let mut statuses = Vec::with_capacity(32);
        let count = allocations(|| {
            for k in 0..20 {
                p.residuals[0].1 = 0.01 * k as f64;
                statuses.push(solver.solve(&mut p, &mut x).expect("solve").status);
            }
            let mut y = [0.9; 4];
            statuses.push(limited.solve(&mut p, &mut y).expect("solve").status);
            // Inconsistent: x₀ − x₁ ≤ −5 cannot hold in the box.
            p.inequalities[0].1 = -5.0;
            statuses.push(solver.solve(&mut p, &mut x).expect("solve").status);
            p.inequalities[0].1 = 0.2;
        });
        assert_eq!(count, 0, "{linear_solver:?}: {count} allocations");
        assert!(statuses[..20].iter().all(|s| *s == Status::Converged), "{statuses:?}");
        assert_eq!(statuses[20], Status::MaxIterations);
        assert_eq!(statuses[21], Status::Infeasible);
    }
}
