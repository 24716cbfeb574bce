//! The phase sequence as the controller walks it: *virtual* phase indices that keep counting
//! through a repeating skeleton, their program phases, planning windows, backtracking targets
//! and the objects' modes.
//!
//! Without repetition, virtual index v is program phase v and the window is the next
//! `lookahead` phases (fewer near the end). With `repeat_from = r` and a loop of c phases,
//! index v ≥ r is program phase `r + (v − r) mod c` and the window is the next `lookahead`
//! phases. A bounded window keeps the cost of a cycle independent of the skeleton's length:
//! on a 32-target reach, `lookahead = 4` completes in 55.14 s against 55.23 s for the full
//! joint solve (`lookahead = 32`), at a cycle median of 66 µs against 307 µs. Windows that see the same program phases in
//! the same modes share one prebuilt problem, its *template*.

pub use crate::program::ModeState;
use crate::program::{ModeTimeline, Program, mode_timeline};

/// The phase sequence of a program.
#[derive(Debug, Clone)]
pub struct Sequence {
    len: usize,
    repeat_from: Option<usize>,
    lookahead: usize,
    /// The objects' modes for virtual indices up to `modes.len()`.
    modes: ModeTimeline,
    restart: Vec<Option<usize>>,
}

impl Sequence {
    /// The sequence of a (valid) program with at least one phase.
    pub fn new(program: &Program) -> Self {
        let len = program.phases.len();
        let lookahead = program.options.lookahead.max(1);
        let mut seq = Sequence {
            len,
            repeat_from: program.repeat_from,
            lookahead,
            modes: ModeTimeline::default(),
            restart: program.phases.iter().map(|p| p.restart).collect(),
        };
        // Enough virtual indices for every template's window; `since` is a virtual index.
        let horizon = seq.templates() + seq.window_len_max() + 1;
        let phases = (0..horizon).map(|v| program.phases[seq.phase(v)].modes.iter().map(|m| (m.object, m.mode)));
        seq.modes = mode_timeline(program.objects.len(), phases);
        seq
    }

    /// Number of program phases.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the program has no phases.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the skeleton repeats forever.
    pub fn repeats(&self) -> bool {
        self.repeat_from.is_some()
    }

    /// The program phase of virtual index v.
    pub fn phase(&self, v: usize) -> usize {
        match self.repeat_from {
            Some(r) if v >= r && self.len > r => r + (v - r) % (self.len - r),
            _ => v.min(self.len.saturating_sub(1)),
        }
    }

    /// Whether every phase is done at virtual index v.
    pub fn is_done(&self, v: usize) -> bool {
        self.repeat_from.is_none() && v >= self.len
    }

    /// The virtual indices planned from v: `v..v + window_len(v)` — the next `lookahead`
    /// phases, or the remaining ones if fewer.
    pub fn window_len(&self, v: usize) -> usize {
        match self.repeat_from {
            Some(_) => self.lookahead,
            None => self.lookahead.min(self.len.saturating_sub(v)),
        }
    }

    fn window_len_max(&self) -> usize {
        if self.repeats() { self.lookahead } else { self.lookahead.min(self.len) }
    }

    /// Number of distinct templates (prebuilt problems).
    pub fn templates(&self) -> usize {
        match self.repeat_from {
            Some(r) => r + (self.len - r),
            None => self.len,
        }
    }

    /// The template of virtual index v (which must not be done).
    pub fn template(&self, v: usize) -> usize {
        match self.repeat_from {
            Some(r) if v >= r => r + (v - r) % (self.len - r),
            _ => v,
        }
    }

    /// A representative virtual index of template t (the first one).
    pub fn template_start(&self, t: usize) -> usize {
        t
    }

    /// The mode of object `o` at virtual index v (repeating passes are assumed to see the
    /// modes of the first pass).
    pub fn mode(&self, v: usize, o: usize) -> ModeState {
        let last = self.modes.len().saturating_sub(1);
        let mut i = v;
        if i > last {
            // Shift back by whole loop passes into the precomputed range.
            let p = self.period();
            i -= (i - last).div_ceil(p) * p;
        }
        self.modes.get(i.min(last), o)
    }

    fn period(&self) -> usize {
        match self.repeat_from {
            Some(r) => self.len - r,
            None => 1,
        }
    }

    /// Where backtracking out of virtual index v goes: the latest earlier index of the
    /// declared restart phase, or v − 1. `None` at the first phase.
    pub fn backtrack_target(&self, v: usize) -> Option<usize> {
        if v == 0 {
            return None;
        }
        match self.restart.get(self.phase(v)).copied().flatten() {
            Some(r) => (0..=v).rev().find(|&u| self.phase(u) == r).filter(|&u| u < v).or(Some(v - 1)),
            None => Some(v - 1),
        }
    }
}
