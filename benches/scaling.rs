//! How the controller scales with the length of a skeleton: reach-K (the Panda's tool centre
//! point through K targets drawn from a fixed seed inside its workspace) for K = 4, 16, 64,
//! 256, and the examples push, pick_place and gates. For each: `Controller::new` time, the
//! heap it holds (a counting allocator: bytes live after `new`), and the cycle median and p99
//! over up to 300 cycles of perfect tracking (the first, cold cycle included), also over the
//! cycles whose planning window is full (`lookahead` phases ahead).
//!
//! `cargo bench --bench scaling`

#[path = "../tests/support/reach.rs"]
mod reach;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};
use std::time::{Duration, Instant};

use secmpc::runtime::controller::{Controller, Settings};
use secmpc::runtime::program::Program;
use secmpc::sim::tracking::PerfectTracking;

/// Counts live heap bytes.
struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(new_size as isize - layout.size() as isize, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() as f64 - 1.0) * p).round() as usize]
}

fn micros(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn measure(name: &str, program: &Program, cycle: f64) {
    let before = LIVE.load(Ordering::Relaxed);
    let start = Instant::now();
    let controller = Controller::new(program, Settings::default()).expect("controller");
    let setup = start.elapsed();
    let held = LIVE.load(Ordering::Relaxed) - before;
    drop(controller);
    let mut host = PerfectTracking::new(program, Settings::default()).expect("controller");
    // All cycles, and those whose planning window is full (`lookahead` phases: not yet near
    // the end, where a short skeleton's windows shrink and its cycles get cheaper).
    let (mut times, mut full) = (Vec::with_capacity(300), Vec::with_capacity(300));
    let lookahead = program.options.lookahead;
    for _ in 0..300 {
        let phase = host.controller().phase();
        let start = Instant::now();
        let done = host.cycle().expect("cycle").done;
        let elapsed = start.elapsed();
        times.push(elapsed);
        if phase + lookahead <= program.phases.len() {
            full.push(elapsed);
        }
        host.follow(cycle, 1, |_, _, _| {});
        if done {
            break;
        }
    }
    times.sort();
    full.sort();
    let stat = |t: &[Duration], p: f64| {
        if t.is_empty() { "–".to_string() } else { format!("{:.0} µs", micros(percentile(t, p))) }
    };
    println!(
        "| {name} | {} | {:.1} ms | {:.1} MB | {} | {} | {} / {} |",
        program.phases.len(),
        setup.as_secs_f64() * 1e3,
        held as f64 / 1e6,
        stat(&times, 0.5),
        stat(&times, 0.99),
        stat(&full, 0.5),
        stat(&full, 0.99),
    );
}

fn main() {
    println!("| task | phases | Controller::new | heap held | cycle median | cycle p99 | full window: median / p99 |");
    println!("|---|---|---|---|---|---|---|");
    for k in [4, 16, 64, 256] {
        let program = secmpc::compile_text("reach.seq", &reach::reach_text(k)).unwrap_or_else(|e| panic!("{e}"));
        measure(&format!("reach-{k}"), &program, 0.03);
    }
    for file in ["examples/push.seq", "examples/pick_place.seq", "examples/gates.seq"] {
        let program = secmpc::compile_file(file).unwrap_or_else(|e| panic!("{e}"));
        let cycle = if file.contains("gates") { 0.1 } else { 0.03 };
        measure(file, &program, cycle);
    }
}
