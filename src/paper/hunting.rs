//! The five-waypoint study (paper §VI-D): transitioning through perturbed waypoints with
//! SECMPC over the full sequence against five one-phase approaches.
//!
//! Per trial, `K = 5` waypoints are drawn uniformly from `[−1, 1]³` (the paper's text; the
//! authors' code drew from `[−0.5, 0.5]³` shifted up by 1, see [`Params::authors_box`]). A
//! point robot (`point(3)`) starts at rest at the origin; the waypoints are sensed objects, so
//! a perturbation moves an object in the observation. Two variants run on the same waypoints
//! and the same noise stream:
//! - *full sequence*: one 5-phase program (phase `k`: `pos(bot.body) == pos(w_k)`);
//! - *one-phase*: five 1-phase programs, each knowing only its next waypoint, run one after
//!   the other; each starts (with a fresh controller) in the cycle where the previous one
//!   reports its waypoint reached, from the state the robot is in.
//!
//! Both use the real [`Controller`](secmpc_runtime::controller::Controller) with default
//! settings, `α = 1` (the authors' `TimingMPC(W, 1, 1)`), the progression tolerance
//! `waypoint_tol = 0.02` (the authors' `maxDiff < .02`: the largest coordinate error), the
//! cutoff `ε = 0.1 s` (the paper's), and a perfect-tracking plant that follows the command
//! at 1 ms. Every 1 ms step, with probability `rate · 1 ms` (about `rate` [Hz]), the waypoint
//! of the current phase gets Gaussian noise `N(0, σ²)` per coordinate (a random walk); from
//! the step it is met on (see below), the next waypoint does. The total time is the time of
//! the cycle that reports the last waypoint reached (done, or re-opened at once because the
//! final waypoint, met between cycles, has jumped beyond θ̄ since).
//!
//! Differences to the authors' `ex_hunting`: they re-planned only the timing (no waypoint or
//! short-path problem, no cutoff) every 0.1 s from the spline state and progressed as soon as
//! the point was within 0.02 of the waypoint, checked every 1 ms. Here the whole controller
//! runs every cycle and decides progression itself (paper Algorithm 1). Like the authors'
//! loop, the host shows it the state of every 1 ms plant step in between
//! ([`Params::host`]), and a waypoint met on one of them progresses at the next cycle
//! (checked from its planned arrival on, and at every step once it has moved). Unlike the
//! authors' fixed 0.1 s re-planning, the host cycles at once on a step that shows the plan
//! missing the current waypoint ([`Controller::plan_stale`](secmpc_runtime::controller::Controller::plan_stale):
//! it has jumped), so the plan turns towards it then rather than up to a cycle later. At the cycles
//! it checks the waypoint on the measured state from the cycle nearest the planned arrival on
//! (at most half a cycle from it), once the planned time has passed also along the measured
//! motion since the last cycle, and re-targets it (`τ ← τ_init`) if none of these holds.
//! Below the cutoff the timing is frozen only while the waypoint has not moved; a waypoint
//! that jumps is re-timed. With [`HostLoop::FixedRate`] a jump is seen at once by the
//! progression check but by the plan only at the next cycle: the robot goes on towards where
//! the waypoint was for up to a cycle.
//!
//! Each trial also runs the full sequence through the same waypoints without perturbation,
//! so the study reports what the perturbation costs ([`Hunting::perturbation_cost`]).
//!
//! Trial `i` uses seed `seed + i`: its generator draws the waypoints and then the seed of the
//! noise stream, which both variants replay from the start (common random numbers: the same
//! perturbation times and vectors, applied to whichever waypoint is current).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use secmpc_runtime::controller::Settings;
use secmpc_runtime::program::{Pose, Program};
use serde_json::{Value, json};

use super::plot::{BLUE, Figure, Mark, ORANGE, Panel, Series};
use super::{PaperError, Study, Table};
use crate::sim::tracking::PerfectTracking;

/// Parameters of the study (the defaults are the paper's setting as the issue states it).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Number of trials (20).
    pub trials: usize,
    /// Seed of the first trial; trial `i` uses `seed + i` (1).
    pub seed: u64,
    /// Waypoints per trial (5).
    pub waypoints: usize,
    /// Waypoints are uniform in `center + [−half_width, half_width]³` [m] (1).
    pub half_width: f64,
    /// Centre of the waypoint box [m] (the origin).
    pub center: [f64; 3],
    /// Standard deviation of a perturbation, per coordinate [m] (0.05).
    pub sigma: f64,
    /// Mean rate of perturbations [Hz] (2).
    pub rate: f64,
    /// Control cycle [s] (0.1, the authors' re-planning period).
    pub cycle: f64,
    /// `α` [s³/m²] (1).
    pub alpha: f64,
    /// Progression tolerance θ̂ [m], on the largest coordinate error (0.02).
    pub tolerance: f64,
    /// Cutoff ε [s]: below this time to the waypoint the timing is not re-optimised unless the
    /// waypoint has moved (0.1, the controller's default).
    pub cutoff: f64,
    /// A variant that has not finished after this long is an error [s] (120).
    pub time_limit: f64,
    /// What the host shows the controller, and when it cycles ([`HostLoop::EarlyCycles`]).
    pub host: HostLoop,
}

/// How the study's host runs the controller between its periodic cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostLoop {
    /// Every plant step is observed
    /// ([`Controller::observe`](secmpc_runtime::controller::Controller::observe)), as the
    /// authors checked their waypoint every 1 ms, and a step that shows the plan stale
    /// ([`Controller::plan_stale`](secmpc_runtime::controller::Controller::plan_stale)) is
    /// cycled at once; the period restarts there.
    EarlyCycles,
    /// Every plant step is observed; cycles only at the fixed period (the authors' re-planning).
    FixedRate,
    /// The controller sees the robot's state only at its cycles.
    CyclesOnly,
}

impl HostLoop {
    /// Every host loop.
    pub const ALL: [Self; 3] = [Self::EarlyCycles, Self::FixedRate, Self::CyclesOnly];

    /// The name used on the command line and in the JSON summary.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::EarlyCycles => "early-cycles",
            Self::FixedRate => "fixed-rate",
            Self::CyclesOnly => "cycles-only",
        }
    }
}

impl Params {
    /// The authors' waypoint box: `[−0.5, 0.5]² × [0.5, 1.5]` (their code), instead of the
    /// paper text's `[−1, 1]³`.
    #[must_use]
    pub fn authors_box(self) -> Self {
        Self { half_width: 0.5, center: [0.0, 0.0, 1.0], ..self }
    }
}

impl Default for Params {
    fn default() -> Self {
        Self {
            trials: 20,
            seed: 1,
            waypoints: 5,
            half_width: 1.0,
            center: [0.0; 3],
            sigma: 0.05,
            rate: 2.0,
            cycle: 0.1,
            alpha: 1.0,
            tolerance: 0.02,
            cutoff: 0.1,
            time_limit: 120.0,
            host: HostLoop::EarlyCycles,
        }
    }
}

/// Plant step and perturbation clock [s].
pub const DT: f64 = 0.001;

/// One variant of one trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Total time through all waypoints [s].
    pub time: f64,
    /// Perturbations applied.
    pub perturbations: usize,
    /// Waypoints missed and re-targeted.
    pub retargets: usize,
    /// Cycles the host ran before the period because the plan was stale
    /// ([`HostLoop::EarlyCycles`]).
    pub early_cycles: usize,
    /// The time to go planned in the first cycle of each program, summed [s].
    pub planned: f64,
}

/// One trial: both variants on the same waypoints and noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// The trial's seed.
    pub seed: u64,
    /// The initial waypoints [m].
    pub waypoints: Vec<[f64; 3]>,
    /// The full sequence.
    pub full: Run,
    /// The five one-phase approaches.
    pub one_phase: Run,
    /// The full sequence through the same waypoints without perturbation (the run's own
    /// baseline: what the perturbation costs).
    pub unperturbed: Run,
}

/// Mean, standard deviation and standard error, as the authors' `ex_huntingStats` computes
/// them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population), `√(E[T²] − E[T]²)`.
    pub std: f64,
    /// Standard error of the mean, `std/√n`.
    pub sem: f64,
}

impl MeanStd {
    /// Of `values` (NaN for none).
    #[must_use]
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
        Self { mean, std, sem: std / n.sqrt() }
    }
}

/// The study's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Hunting {
    /// The parameters.
    pub params: Params,
    /// Every trial.
    pub trials: Vec<Trial>,
}

/// The `.seq` text of a program through `waypoints` (objects `w{index}` at their initial
/// positions, one phase each). The planning window holds every waypoint: the paper's full
/// sequence plans all of them jointly.
fn program_text(params: &Params, waypoints: &[(usize, [f64; 3])]) -> String {
    let mut text = format!(
        "options {{\n  alpha = {}\n  waypoint_tol = {}\n  cutoff = {}\n  lookahead = {}\n}}\n\nrobot bot = point(3) home (0, 0, 0)\n",
        params.alpha,
        params.tolerance,
        params.cutoff,
        waypoints.len().max(1)
    );
    for (i, p) in waypoints {
        text.push_str(&format!("object w{i} shape sphere(0.02) at ({}, {}, {})\n", p[0], p[1], p[2]));
    }
    text.push_str("\nskeleton {\n");
    for (i, _) in waypoints {
        text.push_str(&format!("  phase reach{i} {{\n    waypoint pos(bot.body) == pos(w{i})\n  }}\n"));
    }
    text.push_str("}\n");
    text
}

/// A compiled program and which waypoint each of its objects and phases is.
#[derive(Debug)]
struct Stage {
    program: Program,
    /// Waypoint index of each program object (program order).
    objects: Vec<usize>,
    /// Waypoint index of the program's first phase.
    first: usize,
}

impl Stage {
    fn new(params: &Params, waypoints: &[[f64; 3]], range: std::ops::Range<usize>) -> Result<Self, PaperError> {
        let first = range.start;
        let list: Vec<(usize, [f64; 3])> = range.map(|i| (i, waypoints[i])).collect();
        let program = crate::compile_text("hunting.seq", &program_text(params, &list))?;
        let objects = program
            .objects
            .iter()
            .map(|o| o.name.strip_prefix('w').and_then(|i| i.parse().ok()))
            .collect::<Option<Vec<usize>>>()
            .ok_or(PaperError::Invalid("unexpected object name in the generated program"))?;
        Ok(Self { program, objects, first })
    }
}

/// Runs the stages one after the other from rest at the origin, perturbing the current
/// waypoint (a copy of `initial`) with `noise`.
fn run_stages(params: &Params, stages: &[Stage], initial: &[[f64; 3]], mut noise: StdRng) -> Result<Run, PaperError> {
    let normal = Normal::new(0.0, params.sigma).map_err(|_| PaperError::Invalid("sigma must be finite and ≥ 0"))?;
    let substeps = (params.cycle / DT).round().max(1.0) as usize;
    let mut waypoints = initial.to_vec();
    let mut run = Run { time: 0.0, perturbations: 0, retargets: 0, early_cycles: 0, planned: 0.0 };
    let (mut q, mut qdot) = (vec![0.0; 3], vec![0.0; 3]);
    for stage in stages {
        let mut plant = PerfectTracking::at(&stage.program, Settings::default(), &q, &qdot, run.time)?;
        let last_phase = stage.objects.len() - 1;
        let (mut first, mut phase) = (true, 0);
        loop {
            for (slot, &i) in plant.objects.iter_mut().zip(&stage.objects) {
                *slot = Some(Pose::from_translation(waypoints[i]));
            }
            let cmd = plant.cycle()?;
            run.retargets += cmd.retargets;
            if first {
                run.planned += cmd.time_to_go;
                first = false;
            }
            // The stage ends in the cycle that reports its last waypoint reached (done, or
            // re-opened at once because the waypoint was met between cycles and has jumped
            // away since).
            if cmd.done || (cmd.progressed > 0 && phase == last_phase) {
                break;
            }
            phase = cmd.phase;
            if plant.time > params.time_limit {
                return Err(PaperError::DidNotFinish { time: params.time_limit });
            }
            let (probability, count) = (params.rate * DT, waypoints.len());
            // Perturbs waypoint `current` (if any) and updates its object in `objects` (if
            // listed).
            let mut perturb = |current: Option<usize>, objects: &mut [Option<Pose>]| {
                let Some(current) = current else { return };
                if noise.random::<f64>() < probability {
                    for c in &mut waypoints[current] {
                        *c += normal.sample(&mut noise);
                    }
                    run.perturbations += 1;
                    for (slot, _) in objects.iter_mut().zip(&stage.objects).filter(|(_, i)| **i == current) {
                        *slot = Some(Pose::from_translation(waypoints[current]));
                    }
                }
            };
            let current = stage.first + phase;
            if params.host == HostLoop::CyclesOnly {
                plant.follow(substeps as f64 * DT, substeps, |_, _, _| perturb(Some(current), &mut []));
                continue;
            }
            // The current waypoint until it is met on an observed step; then, as in the
            // authors' loop, the next one (if any).
            let mut perturbed = Some(current);
            for step in 1..=substeps {
                let met = plant.follow_observed(DT, 1, |_, objects| perturb(perturbed, objects))?;
                if met && perturbed == Some(current) {
                    perturbed = Some(current + 1).filter(|&next| next < count);
                }
                // (On the last step the cycle is due anyway.)
                if params.host == HostLoop::EarlyCycles && step < substeps && plant.controller().plan_stale() {
                    run.early_cycles += 1;
                    break;
                }
            }
        }
        q.clone_from(&plant.q);
        qdot.clone_from(&plant.qdot);
        run.time = plant.time;
    }
    Ok(run)
}

impl Hunting {
    /// Runs every trial.
    ///
    /// # Errors
    /// Invalid parameters, a controller failure, or a variant that does not finish within
    /// the time limit.
    pub fn run(params: &Params) -> Result<Self, PaperError> {
        let ok = params.trials >= 1
            && params.waypoints >= 1
            && params.half_width > 0.0
            && params.center.iter().all(|c| c.is_finite())
            && (params.sigma >= 0.0 && params.sigma.is_finite())
            && params.rate >= 0.0
            && params.cycle >= DT
            && ((params.cycle / DT).round() * DT - params.cycle).abs() < 1e-9
            && params.time_limit.is_finite();
        if !ok {
            return Err(PaperError::Invalid(
                "hunting needs ≥ 1 trial and waypoint, a finite box with half_width > 0, a finite sigma ≥ 0, \
                 rate ≥ 0 and a cycle that is a positive multiple of 1 ms",
            ));
        }
        let trials = (0..params.trials as u64)
            .map(|i| {
                let seed = params.seed.wrapping_add(i);
                let mut rng = StdRng::seed_from_u64(seed);
                let h = params.half_width;
                let waypoints: Vec<[f64; 3]> =
                    (0..params.waypoints).map(|_| params.center.map(|c| c + rng.random_range(-h..h))).collect();
                let noise = rng.random::<u64>();
                let k = params.waypoints;
                let full = [Stage::new(params, &waypoints, 0..k)?];
                let single = (0..k).map(|i| Stage::new(params, &waypoints, i..i + 1)).collect::<Result<Vec<_>, _>>()?;
                let perturbed = run_stages(params, &full, &waypoints, StdRng::seed_from_u64(noise))?;
                let unperturbed = if params.sigma == 0.0 {
                    perturbed
                } else {
                    let still = Params { sigma: 0.0, ..params.clone() };
                    run_stages(&still, &full, &waypoints, StdRng::seed_from_u64(noise))?
                };
                Ok(Trial {
                    seed,
                    full: perturbed,
                    one_phase: run_stages(params, &single, &waypoints, StdRng::seed_from_u64(noise))?,
                    unperturbed,
                    waypoints,
                })
            })
            .collect::<Result<Vec<_>, PaperError>>()?;
        Ok(Self { params: params.clone(), trials })
    }

    /// Statistics of the full sequence's total times.
    #[must_use]
    pub fn full(&self) -> MeanStd {
        MeanStd::of(&self.trials.iter().map(|t| t.full.time).collect::<Vec<_>>())
    }

    /// Statistics of the one-phase approaches' total times.
    #[must_use]
    pub fn one_phase(&self) -> MeanStd {
        MeanStd::of(&self.trials.iter().map(|t| t.one_phase.time).collect::<Vec<_>>())
    }

    /// Statistics of the full sequence's total times without perturbation.
    #[must_use]
    pub fn unperturbed(&self) -> MeanStd {
        MeanStd::of(&self.trials.iter().map(|t| t.unperturbed.time).collect::<Vec<_>>())
    }

    /// What the perturbation costs the full sequence: its mean time over the mean time
    /// without perturbation, minus 1.
    #[must_use]
    pub fn perturbation_cost(&self) -> f64 {
        self.full().mean / self.unperturbed().mean - 1.0
    }

    /// Mean one-phase time over mean full-sequence time.
    #[must_use]
    pub fn ratio(&self) -> f64 {
        self.one_phase().mean / self.full().mean
    }

    /// Trials in which the full sequence was faster.
    #[must_use]
    pub fn full_wins(&self) -> usize {
        self.trials.iter().filter(|t| t.full.time < t.one_phase.time).count()
    }
}

impl Hunting {
    /// The waypoint box as text, e.g. `[−1, 1]³`.
    fn domain(&self) -> String {
        let (h, c) = (self.params.half_width, self.params.center);
        if c == [0.0; 3] {
            format!("[−{h}, {h}]³")
        } else {
            format!("({}, {}, {}) + [−{h}, {h}]³", c[0], c[1], c[2])
        }
    }

    /// `first…last` seeds.
    fn seeds(&self) -> String {
        let last = self.params.seed.wrapping_add(self.trials.len().saturating_sub(1) as u64);
        format!("{}…{last}", self.params.seed)
    }
}

impl Study for Hunting {
    fn name(&self) -> &'static str {
        "hunting"
    }

    fn figure(&self) -> Figure {
        let p = &self.params;
        let (full, one) = (self.full(), self.one_phase());
        let n = self.trials.len() as f64;
        let mut panel = Panel::new(
            format!("total time through {} perturbed waypoints, {} trials", p.waypoints, self.trials.len()),
            "trial",
            "total time [s]",
        );
        let each = |f: fn(&Trial) -> f64| self.trials.iter().enumerate().map(|(i, t)| ((i + 1) as f64, f(t))).collect();
        panel.series = vec![
            Series::new(
                format!("one-phase approaches: {:.1} ± {:.1} s", one.mean, one.std),
                ORANGE,
                Mark::Triangles,
                each(|t| t.one_phase.time),
            ),
            Series::new(
                format!("full sequence: {:.1} ± {:.1} s (mean ± std)", full.mean, full.std),
                BLUE,
                Mark::Dots,
                each(|t| t.full.time),
            ),
            Series::unlabelled(ORANGE, Mark::Dashed, vec![(0.5, one.mean), (n + 0.5, one.mean)]),
            Series::unlabelled(BLUE, Mark::Dashed, vec![(0.5, full.mean), (n + 0.5, full.mean)]),
        ];
        panel.x_range = Some(0.0..n + 1.0);
        let max = self.trials.iter().map(|t| t.full.time.max(t.one_phase.time)).fold(0.0, f64::max);
        panel.y_range = Some(0.0..max * 1.3);
        Figure {
            width: 900,
            height: 540,
            panels: vec![panel],
            caption: vec![
                format!(
                    "Waypoints uniform in {}, start at rest at the origin; SECMPC (α = {}) at {} s cycles, cutoff {} s, tolerance {} m, perfect tracking.",
                    self.domain(),
                    p.alpha,
                    p.cycle,
                    p.cutoff,
                    p.tolerance,
                ),
                format!(
                    "The current waypoint gets N(0, {}²) noise per coordinate at {} Hz; seeds {}; dashed: means. Full sequence faster in {} of {}.",
                    p.sigma,
                    p.rate,
                    self.seeds(),
                    self.full_wins(),
                    self.trials.len()
                ),
            ],
        }
    }

    fn tables(&self) -> Vec<(String, Table)> {
        let mut t = Table::new(&[
            "trial",
            "seed",
            "full_time",
            "one_phase_time",
            "full_perturbations",
            "one_phase_perturbations",
            "full_retargets",
            "one_phase_retargets",
            "unperturbed_time",
            "full_early_cycles",
            "one_phase_early_cycles",
        ]);
        for (i, trial) in self.trials.iter().enumerate() {
            t.push(vec![
                (i + 1) as f64,
                trial.seed as f64,
                trial.full.time,
                trial.one_phase.time,
                trial.full.perturbations as f64,
                trial.one_phase.perturbations as f64,
                trial.full.retargets as f64,
                trial.one_phase.retargets as f64,
                trial.unperturbed.time,
                trial.full.early_cycles as f64,
                trial.one_phase.early_cycles as f64,
            ]);
        }
        vec![("hunting".into(), t)]
    }

    fn summary(&self) -> Value {
        let (full, one) = (self.full(), self.one_phase());
        let p = &self.params;
        let stats = |m: MeanStd| json!({"mean": m.mean, "std": m.std, "sem": m.sem});
        let per_trial: Vec<Value> = self
            .trials
            .iter()
            .map(|t| {
                json!({
                    "seed": t.seed,
                    "full": t.full.time,
                    "one_phase": t.one_phase.time,
                    "unperturbed": t.unperturbed.time,
                    "planned": [t.full.planned, t.one_phase.planned],
                    "perturbations": [t.full.perturbations, t.one_phase.perturbations],
                    "retargets": [t.full.retargets, t.one_phase.retargets],
                    "early_cycles": [t.full.early_cycles, t.one_phase.early_cycles],
                })
            })
            .collect();
        json!({
            "full": stats(full),
            "one_phase": stats(one),
            "ratio": self.ratio(),
            "unperturbed": stats(self.unperturbed()),
            "perturbation_cost": self.perturbation_cost(),
            "trials": self.trials.len(),
            "full_wins": self.full_wins(),
            "paper": {"full": {"mean": 11.2, "pm": 0.6}, "one_phase": {"mean": 14.1, "pm": 0.6}, "ratio": 14.1 / 11.2},
            "params": {
                "seed": p.seed, "waypoints": p.waypoints, "half_width": p.half_width, "center": p.center,
                "sigma": p.sigma, "rate_hz": p.rate, "cycle": p.cycle, "alpha": p.alpha,
                "tolerance": p.tolerance, "cutoff": p.cutoff, "host": p.host.name(),
            },
            "per_trial": per_trial,
        })
    }

    fn describe(&self) -> String {
        let (full, one) = (self.full(), self.one_phase());
        let p = &self.params;
        format!(
            "Five perturbed waypoints in {}, {} trials (seeds {}), σ = {} m at {} Hz, {} s cycles, α = {}, θ̂ = {}, ε = {} s\n  \
             full sequence:        {:.2} ± {:.2} s (std; standard error {:.2})   paper 11.2 ± 0.6 s\n  \
             one-phase approaches: {:.2} ± {:.2} s (std; standard error {:.2})   paper 14.1 ± 0.6 s\n  \
             ratio {:.3} (paper {:.3}); the full sequence is faster in {} of {} trials\n  \
             without perturbation the full sequence takes {:.2} ± {:.2} s: the perturbation costs it {:+.1} %{}\n",
            self.domain(),
            self.trials.len(),
            self.seeds(),
            p.sigma,
            p.rate,
            p.cycle,
            p.alpha,
            p.tolerance,
            p.cutoff,
            full.mean,
            full.std,
            full.sem,
            one.mean,
            one.std,
            one.sem,
            self.ratio(),
            14.1 / 11.2,
            self.full_wins(),
            self.trials.len(),
            self.unperturbed().mean,
            self.unperturbed().std,
            100.0 * self.perturbation_cost(),
            match p.host {
                HostLoop::EarlyCycles => "",
                HostLoop::FixedRate => " (cycles at the fixed period only)",
                HostLoop::CyclesOnly => " (observed at the cycles only)",
            },
        )
    }
}
