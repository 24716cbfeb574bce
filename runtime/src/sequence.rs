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
use crate::program::{Mode, ModeTimeline, Program, mode_timeline};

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
    /// modes of the first pass; `since` is a virtual index of v's own pass).
    pub fn mode(&self, v: usize, o: usize) -> ModeState {
        let last = self.modes.len().saturating_sub(1);
        if v <= last {
            return self.modes.get(v, o);
        }
        // Shift back by whole loop passes into the precomputed range, and the mode's start
        // forward again (a mode begun before the loop stays where it began).
        let p = self.period();
        let shift = (v - last).div_ceil(p) * p;
        let state = self.modes.get(v - shift, o);
        let loop_start = self.repeat_from.unwrap_or(0);
        ModeState { since: state.since.map(|s| if s >= loop_start { s + shift } else { s }), ..state }
    }

    fn period(&self) -> usize {
        match self.repeat_from {
            Some(r) => self.len - r,
            None => 1,
        }
    }

    /// Where backtracking out of virtual index v goes: the latest earlier index of the
    /// declared restart phase, or v − 1. `None` at the first phase.
    ///
    /// A backtrack never re-enters a hold that v has let go of: where an object is attached at
    /// that index (since s) but not in the same hold at v — it was put down in between, so it
    /// is no longer in the hand — the skeleton goes back to acquire it again, to where
    /// backtracking out of the phase that began the hold (s − 1, the grasp) goes. A place
    /// that failed after the release thus re-grasps the object.
    pub fn backtrack_target(&self, v: usize) -> Option<usize> {
        if v == 0 {
            return None;
        }
        let target = match self.restart.get(self.phase(v)).copied().flatten() {
            Some(r) => (0..=v).rev().find(|&u| self.phase(u) == r).filter(|&u| u < v).unwrap_or(v - 1),
            None => v - 1,
        };
        match self.hold_let_go(target, v) {
            Some(since) if since > 0 => self.backtrack_target(since - 1),
            _ => Some(target),
        }
    }

    /// The earliest start of a hold at virtual index `u` that index `v` is no longer in: an
    /// object attached at u whose mode at v is another one (or the same kind, begun anew).
    fn hold_let_go(&self, u: usize, v: usize) -> Option<usize> {
        (0..self.modes.objects())
            .filter_map(|o| {
                let held = self.mode(u, o);
                let now = self.mode(v, o);
                (matches!(held.mode, Some(Mode::Attached { .. })) && held != now).then_some(held.since).flatten()
            })
            .min()
    }
}
