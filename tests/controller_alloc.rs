//! No heap allocation inside `Controller::cycle` after the first call, nor in
//! `Controller::observe` between cycles: a counting global allocator over hundreds of cycles
//! with moving objects, phase progressions, backtracking and re-targeting (this file is its
//! own test binary, so the allocator affects only it).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use secmpc::runtime::controller::Settings;
use secmpc::runtime::program::Pose;
use secmpc::sim::tracking::PerfectTracking;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Set on the thread that runs the cycles: the test harness's own threads allocate at
    /// times of their own (its bookkeeping, its "running for over 60 s" notes).
    static CYCLE_THREAD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether an allocation now is one of the cycle's.
fn counting() -> bool {
    COUNTING.load(Ordering::Relaxed) && CYCLE_THREAD.try_with(std::cell::Cell::get).unwrap_or(false)
}

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// What [`run`] counts: allocations during cycles 2.., phases progressed, backtracks,
/// re-targets, cycles after which the waypoint had been met on an observed state in between,
/// and after which the plan was stale.
type Counts = (usize, usize, usize, usize, usize, usize);

/// Runs a program for `cycles` cycles under a perfect plant with scripted disturbances at the
/// cycles; with `jump_between`, every object also jumps 5 cm along x at the 15th observed
/// step of every 50th cycle (until the next cycle puts it back).
fn run(
    path: &str,
    cycles: usize,
    jump_between: bool,
    disturb: impl Fn(usize, &mut Vec<f64>, &mut Vec<Pose>),
) -> Counts {
    run_program(&secmpc::compile_file(path).unwrap_or_else(|e| panic!("{e}")), cycles, jump_between, disturb)
}

/// [`run`] for a compiled program.
fn run_program(
    program: &secmpc::runtime::program::Program,
    cycles: usize,
    jump_between: bool,
    disturb: impl Fn(usize, &mut Vec<f64>, &mut Vec<Pose>),
) -> Counts {
    let mut host = PerfectTracking::new(program, Settings::default()).expect("controller");
    let mut poses: Vec<Pose> = program.objects.iter().map(|o| o.initial_pose).collect();
    let (mut progressed, mut backtracks, mut retargets) = (0, 0, 0);
    let (mut allocations, mut met_between, mut stale) = (0, 0, 0);
    for k in 0..cycles {
        disturb(k, &mut host.q, &mut poses);
        for (slot, p) in host.objects.iter_mut().zip(&poses) {
            *slot = Some(*p);
        }
        ALLOCATIONS.store(0, Ordering::Relaxed);
        COUNTING.store(k > 0, Ordering::Relaxed);
        let cmd = host.cycle().expect("cycle");
        let counts = (cmd.progressed, cmd.backtracks, cmd.retargets);
        // ... and the states in between, as a host that measures at 1 kHz shows them.
        let mut step = 0;
        let observed = host.follow_observed(0.03, 30, |_, objects| {
            step += 1;
            if jump_between && k % 50 == 25 && step == 15 {
                for p in objects.iter_mut().flatten() {
                    p.translation[0] += 0.05;
                }
            }
        });
        COUNTING.store(false, Ordering::Relaxed);
        met_between += usize::from(observed.expect("observations"));
        stale += usize::from(host.controller().plan_stale());
        allocations += ALLOCATIONS.load(Ordering::Relaxed);
        progressed += counts.0;
        backtracks += counts.1;
        retargets += counts.2;
    }
    (allocations, progressed, backtracks, retargets, met_between, stale)
}

#[test]
fn cycles_do_not_allocate() {
    CYCLE_THREAD.with(|c| c.set(true));
    // The counter counts (else this test could not fail).
    COUNTING.store(true, Ordering::Relaxed);
    let v = std::hint::black_box(vec![1u8; 64]);
    COUNTING.store(false, Ordering::Relaxed);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) >= 1 && v.len() == 64);
    // reach: the targets wander and one jumps; the robot is knocked off its path once.
    // Between cycles, the targets jump now and then.
    let (allocations, progressed, _, retargets, met_between, stale) =
        run("examples/reach.seq", 400, true, |k, q, poses| {
            let s = (k as f64 * 0.05).sin() * 0.002;
            for p in poses.iter_mut() {
                p.translation[1] += s;
            }
            if k == 40 {
                poses[3].translation[0] -= 0.1;
            }
            if k == 70 {
                q[1] += 0.2;
            }
        });
    assert_eq!(allocations, 0, "allocations during reach cycles");
    assert!(progressed >= 3, "progressed {progressed}");
    assert!(met_between >= 1, "no waypoint met on an observed state: observe's check never ran");
    assert!(stale >= 4, "the plan went stale after {stale} cycles: observe's staleness check never ran");
    let _ = retargets;
    // push: the target moves, which breaks the running constraints: backtracking.
    let (allocations, progressed, backtracks, ..) = run("examples/push.seq", 300, false, |k, _, poses| {
        if k == 50 {
            poses[1].translation[1] -= 0.15;
        }
    });
    assert_eq!(allocations, 0, "allocations during push cycles");
    assert!(progressed >= 2 && backtracks >= 1, "progressed {progressed}, backtracks {backtracks}");
    // ur5_table: the clearance of seven mesh hulls to the table (example-robot-data's UR5).
    let robots =
        std::process::Command::new("python3").args(["tests/python/pin_fk.py", "robots"]).output().expect("python3");
    let robots = std::path::PathBuf::from(String::from_utf8_lossy(&robots.stdout).trim());
    let share =
        robots.parent().and_then(std::path::Path::parent).expect("pip install example-robot-data").to_path_buf();
    let loader = secmpc::loader().with_package_path([share]);
    let c = secmpc::compiler::compile(std::path::Path::new("examples/ur5_table.seq"), &loader);
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    let program = c.program.expect("program");
    let (allocations, progressed, ..) = run_program(&program, 300, false, |_, _, _| {});
    assert_eq!(allocations, 0, "allocations during ur5_table cycles");
    assert!(progressed >= 2, "progressed {progressed}");
}
