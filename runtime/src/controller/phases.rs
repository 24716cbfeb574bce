//! The phase logic of Algorithm 1 as one state machine.
//!
//! Every cycle the controller measures a few *facts* about the current phase (its time to go,
//! its waypoint and running constraints on the measured state, whether the waypoint problem
//! has a feasible plan); [`decide`] maps the phase's [`PhaseState`] and those facts to one
//! [`Transition`], a pure function; and the controller applies the transition in one place
//! (`Controller::apply`), with all of its resets. [`checks`] says beforehand which of the
//! (costly) waypoint facts the decision will need.
//!
//! The rules, in order of precedence:
//! 1. *done*: the final waypoint that no longer holds — beyond θ̄ at once, or beyond θ̂ for
//!    [`PhaseRules::reopen_after`] (a pushed box that slides on after the touch and bounces
//!    back) — re-opens the last phase;
//! 2. *given up*: a phase held for an infeasible plan resumes once the plan is feasible;
//! 3. *progress*: the waypoint holds within θ̂ (and the next phase's running constraints hold:
//!    entering a phase that breaks at once is no progress) — checked from the cycle nearest its planned
//!    arrival (`τ_κ ≤ δ/2`), and every cycle once the phase is *chasing* (its waypoint has
//!    moved since the phase was timed: a moving target is caught whenever the robot is on it,
//!    not only when a re-timed arrival happens to fall due), *overdue* (older than its planned
//!    duration) or *committed* (stalled). A host that measures faster than it cycles shows the
//!    controller its states in between (`Controller::observe`): those are checked once the
//!    waypoint is due at their own time, or always where the cycles check every cycle
//!    ([`check_between`]: no half-cycle anticipation), and a waypoint met on one of them
//!    progresses at the next cycle even if it has moved on since;
//! 4. *backtrack*: a running constraint broken beyond θ̄ goes back along the restart chain to
//!    the first phase whose running constraints hold (else to the chain's first phase, where
//!    the new plan mends them). Progress needs the next phase's running constraints; and a
//!    phase left backwards [`PhaseRules::max_attempts`] times without getting past it (a
//!    clearance an obstacle breaks on every approach) stays instead, while the short path
//!    moves the robot clear;
//! 5. *stuck*: a waypoint problem without a feasible plan for [`PhaseRules::infeasible_patience`],
//!    or no progress for [`PhaseRules::stuck_factor`] × the planned duration (at least
//!    [`PhaseRules::stuck_min`]), backtracks to the restart phase (re-grasp, re-approach); after
//!    [`PhaseRules::max_attempts`] such backtracks without getting past the phase, or with no
//!    phase to go back to, the controller *gives up* and holds;
//! 6. *re-target*: a waypoint due and not reached is re-targeted (`τ_κ ← τ_init`);
//! 7. otherwise *stay*.

use crate::eval::{ConstraintRef, Kind, Violation};
use crate::program::Program;

/// Thresholds of the phase logic (part of the controller's settings).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseRules {
    /// A phase with no progress for this many times its planned duration is stuck. Default 4.
    pub stuck_factor: f64,
    /// ... and for at least this long [s]. Default 4.
    pub stuck_min: f64,
    /// A phase whose waypoint problem has had no feasible plan for this long [s] is stuck.
    /// Default 1.
    pub infeasible_patience: f64,
    /// An infeasible waypoint problem keeps the last feasible plan for this long [s], then the
    /// robot holds. Default 0.1.
    pub hold_after: f64,
    /// Backtracks out of a stuck phase before the controller gives up on it and holds.
    /// Default 3.
    pub max_attempts: usize,
    /// A done task whose final waypoint has been violated beyond θ̂ on the measured state for
    /// this long [s] is re-opened (beyond θ̄ it is at once). Default 0.5: longer than sensing
    /// noise around θ̂ stays on one side, shorter than a box takes to come to rest.
    pub reopen_after: f64,
}

impl Default for PhaseRules {
    fn default() -> Self {
        Self {
            stuck_factor: 4.0,
            stuck_min: 4.0,
            infeasible_patience: 1.0,
            hold_after: 0.1,
            max_attempts: 3,
            reopen_after: 0.5,
        }
    }
}

impl PhaseRules {
    /// Whether every threshold is in its domain.
    pub fn is_valid(&self) -> bool {
        self.stuck_factor >= 1.0
            && self.stuck_factor.is_finite()
            && self.stuck_min >= 0.0
            && self.stuck_min.is_finite()
            && self.infeasible_patience >= 0.0
            && self.infeasible_patience.is_finite()
            && self.hold_after >= 0.0
            && self.hold_after.is_finite()
            && self.reopen_after >= 0.0
            && self.reopen_after.is_finite()
    }
}

/// Why a phase was left backwards or given up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StuckCause {
    /// Running constraint `index` of the phase is violated by `violation` (raw units).
    Running { index: usize, violation: f64 },
    /// The waypoint problem has had no feasible plan for the patience.
    Infeasible,
    /// No progress for the phase's stuck time.
    NoProgress,
}

impl StuckCause {
    /// A message naming the constraint and its source location (`phase` is the program phase
    /// the cause belongs to).
    pub fn describe(&self, program: &Program, phase: usize) -> String {
        match *self {
            StuckCause::Running { index, violation } => format!(
                "running constraint {} violated by {violation:.3}",
                ConstraintRef { phase, kind: Kind::Running, index }.describe(program)
            ),
            StuckCause::Infeasible => "its waypoint problem has no feasible solution".to_string(),
            StuckCause::NoProgress => "no progress for several times its planned duration".to_string(),
        }
    }
}

/// One attempt at the current phase: what the decision remembers between cycles. Every field
/// is reset when a new attempt begins (progress, backtrack, re-open, resume); a re-target
/// goes on with the attempt and clears only its commitment and stall count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseState {
    /// When this attempt began [s].
    pub entered: f64,
    /// Its planned duration, τ_κ at its first timing solve [s].
    pub planned: Option<f64>,
    /// How long the re-optimised τ_κ has grown instead of shrinking, in a row: the summed
    /// time since the last cycle of each such cycle [s].
    pub stalled_for: f64,
    /// The timing is frozen (the phase stalled); the waypoint is checked every cycle.
    pub committed: bool,
    /// The waypoint has moved since the attempt was first timed.
    pub chasing: bool,
    /// Since when the waypoint problem has had no feasible plan [s].
    pub infeasible_since: Option<f64>,
    /// The controller gave up on the phase and holds.
    pub given_up: Option<StuckCause>,
    /// Done, since when the final waypoint has been violated beyond θ̂ [s].
    pub slipped_since: Option<f64>,
    /// The relative waypoint violation (≤ 1) on the first state observed between the last
    /// cycle and the next on which the waypoint held ([`check_between`]); the next cycle takes
    /// it as its waypoint fact and clears it.
    pub met_between: Option<f64>,
}

impl PhaseState {
    /// A fresh attempt beginning at `time`.
    pub fn new(time: f64) -> Self {
        Self {
            entered: time,
            planned: None,
            stalled_for: 0.0,
            committed: false,
            chasing: false,
            infeasible_since: None,
            given_up: None,
            slipped_since: None,
            met_between: None,
        }
    }

    /// Whether the attempt is older than its planned duration at `time`.
    pub fn overdue(&self, time: f64) -> bool {
        self.planned.is_some_and(|p| time - self.entered > p)
    }

    /// Whether the waypoint is checked on every observation, not only near its planned
    /// arrival: the phase is committed (stalled), chasing a waypoint that moved, or overdue.
    fn checked_always(&self, time: f64) -> bool {
        self.committed || self.chasing || self.overdue(time)
    }
}

/// How a timing solve updates the attempt (from the controller's settings and options).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingRules {
    /// How long τ_κ grows in a row before the timing is frozen [s].
    pub stall_time: f64,
    /// τ_κ "grows" when it exceeds its shifted value by more than this fraction of δ.
    pub stall_factor: f64,
    /// The waypoint has *moved* when it is this far from where the attempt first timed it
    /// (joint space, the filter radius r).
    pub moved: f64,
}

impl PhaseState {
    /// Notes a timing solve `delta` [s] after the last cycle: `tau` is the new τ_κ [s],
    /// `growth` its change against the time-shifted value per second of elapsed time (`None`
    /// for a fresh timing), `drift` how far the first waypoint is from where the attempt first
    /// timed it, `intercept` whether the waypoint aims at where a moving target is predicted
    /// to be. The first solve of an attempt sets its planned duration; a waypoint that
    /// drifted, or an intercept, makes the phase chasing; τ_κ growing for `stall_time` in a row
    /// commits (freezes) the timing. The stall is measured in time, not cycles, so a fast host
    /// (1 kHz) does not commit on a few milliseconds of a re-timing. Returns whether it just
    /// committed.
    pub fn timed(
        &mut self,
        tau: f64,
        growth: Option<f64>,
        delta: f64,
        drift: f64,
        intercept: bool,
        rules: &TimingRules,
    ) -> bool {
        if self.planned.is_none() {
            self.planned = Some(tau);
        }
        if drift > rules.moved || intercept {
            self.chasing = true;
        }
        match growth {
            Some(g) if g > rules.stall_factor => {
                self.stalled_for += delta;
                // Relative slack: ten 30-ms cycles whose clock steps round down still reach
                // 0.3 s.
                if self.stalled_for >= rules.stall_time * (1.0 - 1e-9) && !self.committed {
                    self.committed = true;
                    return true;
                }
            }
            Some(_) => self.stalled_for = 0.0,
            None => {}
        }
        false
    }
}

/// Which waypoint facts the decision needs this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checks {
    /// The waypoint constraints on the measured state.
    pub waypoint: bool,
    /// ... and, where they do not hold, along the measured motion since the last cycle.
    pub passage: bool,
}

/// What the controller measured this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facts {
    /// Observation time [s] and time since the last cycle [s].
    pub time: f64,
    pub delta: f64,
    /// τ_κ after the time shift (`None` before the first timing solve).
    pub remaining: Option<f64>,
    /// The smallest relative violation of the waypoint constraints (≤ 1: holds), when checked.
    pub waypoint: Option<f64>,
    /// The worst running constraint of the phase on the measured state.
    pub running: Violation,
    /// Where a backtrack out of the phase goes: its restart target (`None` at the first
    /// phase).
    pub backtrack_target: Option<usize>,
    /// With a running constraint broken: the first phase along the restart chain whose running
    /// constraints hold on the measured state, else the chain's first phase (`None` at the
    /// first phase: the phase stays and the short path recovers).
    pub recovery_target: Option<usize>,
    /// The next phase's running constraints hold on the measured state (checked when the
    /// waypoint holds; entering a phase that would break at once is no progress).
    pub next_running_ok: bool,
    /// Backtracks already made out of this phase (for any cause), without getting past it.
    pub attempts: usize,
    /// All phases are done; `final_broken`: the final waypoint is violated beyond θ̄.
    pub done: bool,
    pub final_broken: bool,
}

/// What to do with the phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transition {
    Stay,
    /// The waypoint is reached: the next phase begins, `early` seconds ahead of the plan.
    Progress {
        early: f64,
    },
    /// The waypoint was missed: `τ_κ ← τ_init`.
    Retarget,
    /// Back to virtual phase `to`.
    Backtrack {
        to: usize,
        cause: StuckCause,
    },
    /// The final waypoint broke: the last phase again.
    Reopen,
    /// Stop and hold; nothing that the controller can do helps.
    GiveUp(StuckCause),
    /// A given-up phase has a feasible plan again.
    Resume,
}

/// Which facts [`decide`] will need (see the module docs, rule 3).
pub fn checks(state: &PhaseState, remaining: Option<f64>, time: f64, delta: f64) -> Checks {
    if delta <= 0.0 || state.given_up.is_some() {
        return Checks { waypoint: false, passage: false };
    }
    let due = remaining.is_some_and(|r| r <= 0.0);
    let near = remaining.is_some_and(|r| r <= 0.5 * delta);
    let every_cycle = state.checked_always(time);
    Checks { waypoint: near || every_cycle, passage: due || every_cycle }
}

/// Whether the waypoint is checked on a state observed between cycles, `remaining` seconds
/// before its planned arrival (rule 3 at the observation's own time): once it is due, or at
/// any time when it is checked every cycle. A state observed at the plant's rate needs no
/// half-cycle anticipation, and none is checked once the waypoint has been met or the phase
/// given up.
pub fn check_between(state: &PhaseState, remaining: Option<f64>, time: f64) -> bool {
    state.met_between.is_none()
        && state.given_up.is_none()
        && (remaining.is_some_and(|r| r <= 0.0) || state.checked_always(time))
}

/// The transition for the current phase (see the module docs for the rules).
pub fn decide(state: &PhaseState, facts: &Facts, rules: &PhaseRules) -> Transition {
    if facts.done {
        let slipped = state.slipped_since.is_some_and(|s| facts.time - s >= rules.reopen_after);
        return if facts.final_broken || slipped { Transition::Reopen } else { Transition::Stay };
    }
    if let Some(cause) = state.given_up {
        return match cause {
            StuckCause::Infeasible if state.infeasible_since.is_none() => Transition::Resume,
            _ => Transition::Stay,
        };
    }
    if facts.waypoint.is_some_and(|v| v <= 1.0) && facts.next_running_ok {
        let near = facts.remaining.is_some_and(|r| r <= 0.5 * facts.delta);
        return Transition::Progress { early: if near { facts.remaining.unwrap_or(0.0) } else { 0.0 } };
    }
    if facts.running.relative > 1.0
        && facts.attempts < rules.max_attempts
        && let Some(to) = facts.recovery_target
    {
        let cause = StuckCause::Running { index: facts.running.index, violation: facts.running.raw };
        return Transition::Backtrack { to, cause };
    }
    let elapsed = facts.time - state.entered;
    let infeasible = state.infeasible_since.is_some_and(|s| facts.time - s >= rules.infeasible_patience);
    let no_progress = elapsed >= (rules.stuck_factor * state.planned.unwrap_or(0.0)).max(rules.stuck_min);
    let stuck = if infeasible {
        Some(StuckCause::Infeasible)
    } else if no_progress {
        Some(StuckCause::NoProgress)
    } else {
        None
    };
    if let Some(cause) = stuck {
        return match facts.backtrack_target {
            Some(to) if facts.attempts < rules.max_attempts => Transition::Backtrack { to, cause },
            _ => Transition::GiveUp(cause),
        };
    }
    if facts.delta > 0.0 && facts.remaining.is_some_and(|r| r <= 0.0) {
        return Transition::Retarget;
    }
    Transition::Stay
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn facts(time: f64) -> Facts {
        Facts {
            time,
            delta: 0.03,
            remaining: Some(1.0),
            waypoint: None,
            running: Violation::default(),
            backtrack_target: Some(0),
            recovery_target: Some(0),
            next_running_ok: true,
            attempts: 0,
            done: false,
            final_broken: false,
        }
    }

    fn random_state(rng: &mut StdRng) -> PhaseState {
        PhaseState {
            entered: rng.random_range(0.0..10.0),
            planned: rng.random_bool(0.8).then(|| rng.random_range(0.1..3.0)),
            stalled_for: rng.random_range(0.0..1.0),
            committed: rng.random_bool(0.2),
            chasing: rng.random_bool(0.3),
            infeasible_since: rng.random_bool(0.3).then(|| rng.random_range(0.0..10.0)),
            given_up: None,
            slipped_since: None,
            met_between: None,
        }
    }

    fn random_facts(rng: &mut StdRng, state: &PhaseState) -> Facts {
        Facts {
            time: state.entered + rng.random_range(0.0..30.0),
            delta: rng.random_range(0.0..0.1),
            remaining: rng.random_bool(0.9).then(|| rng.random_range(-1.0..3.0)),
            waypoint: rng.random_bool(0.5).then(|| rng.random_range(0.0..3.0)),
            running: Violation { relative: rng.random_range(0.0..2.0), index: 0, raw: 0.1 },
            backtrack_target: rng.random_bool(0.8).then_some(0),
            recovery_target: rng.random_bool(0.7).then_some(0),
            next_running_ok: rng.random_bool(0.8),
            attempts: rng.random_range(0..5),
            done: false,
            final_broken: false,
        }
    }

    #[test]
    fn an_unperturbed_phase_progresses_only_near_its_planned_arrival() {
        // Property 1: nothing moves, the plan is kept, the waypoint is checked only near τ = 0.
        let state = PhaseState { planned: Some(2.0), ..PhaseState::new(0.0) };
        for k in 1..60 {
            let t = k as f64 * 0.03;
            let c = checks(&state, Some(2.0 - t), t, 0.03);
            assert_eq!(c.waypoint, 2.0 - t <= 0.015, "cycle {k}");
        }
        let f = Facts { remaining: Some(0.01), waypoint: Some(0.5), ..facts(1.99) };
        assert_eq!(decide(&state, &f, &PhaseRules::default()), Transition::Progress { early: 0.01 });
    }

    #[test]
    fn a_broken_constraint_that_holds_nowhere_behind_is_recovered_in_place() {
        let rules = PhaseRules::default();
        let state = PhaseState { planned: Some(2.0), ..PhaseState::new(0.0) };
        let broken = Violation { relative: 3.0, raw: 0.06, index: 1 };
        let f = Facts { running: broken, recovery_target: None, ..facts(0.5) };
        assert_eq!(decide(&state, &f, &rules), Transition::Stay);
        let f = Facts { running: broken, ..facts(0.5) };
        let cause = StuckCause::Running { index: 1, violation: 0.06 };
        assert_eq!(decide(&state, &f, &rules), Transition::Backtrack { to: 0, cause });
        // Left backwards too often: it stays and recovers in place.
        let f = Facts { running: broken, attempts: rules.max_attempts, ..facts(0.5) };
        assert_eq!(decide(&state, &f, &rules), Transition::Stay);
        // A reached waypoint whose next phase would break at once is not progress.
        let f = Facts { waypoint: Some(0.5), next_running_ok: false, ..facts(0.5) };
        assert_eq!(decide(&state, &f, &rules), Transition::Stay);
    }

    #[test]
    fn a_done_task_reopens_when_its_final_waypoint_breaks_or_stays_off_beyond_its_tolerance() {
        let rules = PhaseRules::default();
        let done = |slipped_since: Option<f64>, final_broken: bool, time: f64| {
            let state = PhaseState { slipped_since, ..PhaseState::new(0.0) };
            decide(&state, &Facts { done: true, final_broken, ..facts(time) }, &rules)
        };
        assert_eq!(done(None, false, 5.0), Transition::Stay);
        assert_eq!(done(None, true, 5.0), Transition::Reopen, "beyond θ̄: at once");
        // Beyond θ̂ only: once it has been so for `reopen_after` (the controller restarts that
        // clock whenever the waypoint holds again), not before.
        assert_eq!(done(Some(5.0 - 0.9 * rules.reopen_after), false, 5.0), Transition::Stay);
        assert_eq!(done(Some(5.0 - rules.reopen_after), false, 5.0), Transition::Reopen);
    }

    #[test]
    fn a_chasing_phase_is_checked_every_cycle_and_progresses_when_on_target() {
        let state = PhaseState { planned: Some(2.0), chasing: true, ..PhaseState::new(0.0) };
        let c = checks(&state, Some(0.8), 0.5, 0.03);
        assert!(c.waypoint && c.passage);
        let f = Facts { remaining: Some(0.8), waypoint: Some(0.9), ..facts(0.5) };
        assert_eq!(decide(&state, &f, &PhaseRules::default()), Transition::Progress { early: 0.0 });
    }

    #[test]
    fn between_cycles_the_waypoint_is_checked_once_due_or_when_checked_every_cycle() {
        let mut rng = StdRng::seed_from_u64(11);
        for _ in 0..2000 {
            let mut state = random_state(&mut rng);
            let time = rng.random_range(0.0..10.0);
            let remaining = rng.random_bool(0.9).then(|| rng.random_range(-0.5..2.0));
            let always = state.committed || state.chasing || state.overdue(time);
            let due = remaining.is_some_and(|r| r <= 0.0);
            assert_eq!(check_between(&state, remaining, time), due || always, "{state:?} {remaining:?} {time}");
            // Never before it is due, unless checked every cycle; never once met or given up.
            if !always {
                assert!(!check_between(&state, Some(1e-9), time));
            }
            state.met_between = Some(0.5);
            assert!(!check_between(&state, remaining, time));
            state.met_between = None;
            state.given_up = Some(StuckCause::NoProgress);
            assert!(!check_between(&state, remaining, time));
        }
    }

    #[test]
    fn timing_sets_the_plan_then_notices_a_moving_waypoint_and_a_stall() {
        let rules = TimingRules { stall_time: 0.09, stall_factor: 0.8, moved: 0.02 };
        let mut state = PhaseState::new(0.0);
        assert!(!state.timed(1.5, None, 0.0, 0.0, false, &rules));
        assert_eq!(state.planned, Some(1.5));
        assert!(!state.timed(1.4, Some(-1.0), 0.03, 0.01, false, &rules));
        assert_eq!((state.planned, state.chasing, state.stalled_for), (Some(1.5), false, 0.0));
        assert!(!state.timed(1.4, Some(1.0), 0.03, 0.03, false, &rules));
        assert!(state.chasing);
        assert!(!state.timed(1.4, Some(1.0), 0.03, 0.03, false, &rules));
        assert!(state.timed(1.4, Some(1.0), 0.03, 0.03, false, &rules), "three 30-ms cycles: 0.09 s");
        assert!(state.committed);
        assert!(!state.timed(1.4, Some(1.0), 0.03, 0.03, false, &rules), "commits once");
    }

    #[test]
    fn a_stall_is_a_time_not_a_number_of_cycles() {
        let rules = TimingRules { stall_time: 0.3, stall_factor: 0.8, moved: 0.02 };
        // At 1 kHz, ten growing cycles (10 ms of a re-timing) are no stall, and a shrinking
        // cycle starts the count again.
        let mut fast = PhaseState::new(0.0);
        for _ in 0..10 {
            assert!(!fast.timed(1.0, Some(1.0), 0.001, 0.0, false, &rules));
        }
        assert!(!fast.timed(1.0, Some(0.0), 0.001, 0.0, false, &rules));
        assert_eq!(fast.stalled_for, 0.0);
        let commits = (0..400).filter(|_| fast.timed(1.0, Some(1.0), 0.001, 0.0, false, &rules)).count();
        assert_eq!(commits, 1);
        assert!(fast.committed);
        // Ten 30-ms cycles are, even when their clock steps round down.
        let mut slow = PhaseState::new(0.0);
        let delta = 0.03 - 1e-16;
        let committed_at = (1..=20).find(|_| slow.timed(1.0, Some(1.0), delta, 0.0, false, &rules));
        assert_eq!(committed_at, Some(10));
    }

    #[test]
    fn an_intercept_is_checked_every_cycle_and_its_shrinking_timing_is_not_frozen() {
        let rules = TimingRules { stall_time: 0.09, stall_factor: 0.8, moved: 0.02 };
        let mut state = PhaseState::new(0.0);
        for k in 0..10 {
            assert!(!state.timed(1.5 - 0.03 * k as f64, (k > 0).then_some(0.0), 0.03, 0.0, true, &rules));
        }
        assert!(state.chasing && !state.committed);
        assert!(checks(&state, Some(1.0), 0.3, 0.03).waypoint, "checked long before it is due");
    }

    #[test]
    fn a_long_infeasible_plan_backtracks_then_gives_up() {
        let rules = PhaseRules::default();
        let state = PhaseState { planned: Some(1.0), infeasible_since: Some(2.0), ..PhaseState::new(1.0) };
        assert_eq!(decide(&state, &facts(2.5), &rules), Transition::Stay);
        assert_eq!(decide(&state, &facts(3.0), &rules), Transition::Backtrack { to: 0, cause: StuckCause::Infeasible });
        let tried = Facts { attempts: rules.max_attempts, ..facts(3.0) };
        assert_eq!(decide(&state, &tried, &rules), Transition::GiveUp(StuckCause::Infeasible));
        let first = Facts { backtrack_target: None, ..facts(3.0) };
        assert_eq!(decide(&state, &first, &rules), Transition::GiveUp(StuckCause::Infeasible));
        // Given up, it resumes when the plan is feasible again.
        let held = PhaseState { given_up: Some(StuckCause::Infeasible), ..state };
        assert_eq!(decide(&held, &facts(4.0), &rules), Transition::Stay);
        let feasible = PhaseState { infeasible_since: None, ..held };
        assert_eq!(decide(&feasible, &facts(4.0), &rules), Transition::Resume);
    }

    #[test]
    fn seeded_sweep_of_decisions_keeps_the_rules() {
        let rules = PhaseRules::default();
        let mut rng = StdRng::seed_from_u64(7);
        let mut seen = [0usize; 7];
        for _ in 0..200_000 {
            let state = random_state(&mut rng);
            let f = random_facts(&mut rng, &state);
            let tr = decide(&state, &f, &rules);
            let elapsed = f.time - state.entered;
            let stuck_time = (rules.stuck_factor * state.planned.unwrap_or(0.0)).max(rules.stuck_min);
            let infeasible = state.infeasible_since.is_some_and(|s| f.time - s >= rules.infeasible_patience);
            match tr {
                Transition::Progress { early } => {
                    seen[0] += 1;
                    assert!(f.waypoint.is_some_and(|v| v <= 1.0) && f.next_running_ok);
                    assert!(early <= 0.5 * f.delta + 1e-12);
                }
                Transition::Retarget => {
                    seen[1] += 1;
                    assert!(f.remaining.is_some_and(|r| r <= 0.0) && f.delta > 0.0);
                    assert!(
                        f.running.relative <= 1.0 || f.recovery_target.is_none() || f.attempts >= rules.max_attempts
                    );
                    assert!(!infeasible && elapsed < stuck_time);
                }
                Transition::Backtrack { to, cause } => {
                    seen[2] += 1;
                    match cause {
                        StuckCause::Running { .. } => {
                            assert!(f.running.relative > 1.0 && Some(to) == f.recovery_target);
                            assert!(f.attempts < rules.max_attempts);
                        }
                        StuckCause::Infeasible => assert!(infeasible && f.attempts < rules.max_attempts),
                        StuckCause::NoProgress => assert!(elapsed >= stuck_time && f.attempts < rules.max_attempts),
                    }
                    if !matches!(cause, StuckCause::Running { .. }) {
                        assert_eq!(Some(to), f.backtrack_target);
                    }
                }
                Transition::GiveUp(cause) => {
                    seen[3] += 1;
                    assert!(f.backtrack_target.is_none() || f.attempts >= rules.max_attempts);
                    assert!(matches!(cause, StuckCause::Infeasible | StuckCause::NoProgress));
                    assert!(infeasible || elapsed >= stuck_time);
                }
                Transition::Stay => {
                    seen[4] += 1;
                    assert!(f.waypoint.is_none_or(|v| v > 1.0) || !f.next_running_ok);
                    assert!(
                        f.running.relative <= 1.0 || f.recovery_target.is_none() || f.attempts >= rules.max_attempts
                    );
                    assert!(!infeasible && elapsed < stuck_time);
                    assert!(f.remaining.is_none_or(|r| r > 0.0) || f.delta <= 0.0);
                }
                Transition::Reopen | Transition::Resume => unreachable!("not done and not given up"),
            }
        }
        // Every transition occurs in the sweep.
        assert!(seen[..5].iter().all(|&c| c > 100), "{seen:?}");
    }
}
