//! Fig. 5b and 5c: approaching one waypoint in 1-D, timing-optimal against a critically damped
//! linear regulator.
//!
//! The setting is the authors' `ex_1DApproach` / `phase_TimeOpt` / `phase_LQR`
//! (`examples/point1d.seq`): a point on a line goes to the waypoint `x = 0`, where it must
//! come to rest (`ẋ = 0`).
//! - *Timing-optimal*: the timing problem (paper eq. 17) with one segment and `α = 0.25` (the
//!   authors' timeCost 1, ctrlCost 0.5, `α = ctrlCost²`), solved from scratch per start state;
//!   its time to go is `τ*`, exact under perfect tracking. The closed loop of Fig. 5b runs the
//!   real [`Controller`](secmpc_runtime::controller::Controller) on a `point(1)` program at
//!   0.1 s cycles with a perfect-tracking plant; its acceleration is that of the reference
//!   `ξ*` the controller plans and tracks (see [`ClosedLoop::samples`]).
//! - *Regulator*: `ẍ = −k_p·clip(x, ±c) − k_d·ẋ` with `k_p = 2`, `k_d = 2√2` (critically damped),
//!   `c = 2` for the clipped regulator and no clipping for the linear one, integrated with RK4
//!   at 1 ms. Its time to go is the time to a 1 % decay: the time after which `|x| ≤ 0.01`
//!   stays true (1 % of a unit error, the authors' `delta = .01`), simulated. The authors
//!   computed it from the envelope instead, `2 ln(max(|x₀|/0.01, 1))/k_d`
//!   ([`Regulator::envelope_time`]), which ignores the start velocity and the clipping; the
//!   CSV and Fig. 5c give both.
//!
//! Fig. 5b shows the acceleration over time from one start (the reading of the
//! caption, `x = 1, ẋ = 1`) and, as the authors' `plt.acc` plotted it, the initial
//! acceleration over the start position `x₀ ∈ [−5, 5]` at `ẋ₀ = 1`. Fig. 5c is the authors'
//! `plt.timeToGo`: the time to go over the same start positions.
//!
//! Units: positions [m], velocities [m/s], accelerations [m/s²], times [s].

use secmpc_runtime::nlp::Status;
use secmpc_runtime::problems::timing::{TimingSettings, TimingSolver};
use serde_json::{Value, json};

use super::plot::{BLUE, Figure, GREEN, GREY, Mark, ORANGE, Panel, Series};
use super::{PaperError, Study, Table};
use crate::runtime::controller::Settings;
use crate::sim::tracking::PerfectTracking;

/// `α` of the 1-D studies: the authors' ctrlCost 0.5, squared.
pub const ALPHA: f64 = 0.25;
/// The 1 % decay threshold of the regulator's time to go [m].
pub const DECAY_TOL: f64 = 0.01;
/// Integration step of the regulator and sampling step of the closed loop [s].
pub const DT: f64 = 0.001;
/// Horizon of the regulator simulation that measures its time to go [s].
pub const REGULATOR_HORIZON: f64 = 40.0;

/// One sample of a 1-D trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time [s].
    pub t: f64,
    /// Position [m].
    pub x: f64,
    /// Velocity [m/s].
    pub v: f64,
    /// Acceleration [m/s²].
    pub a: f64,
}

/// A PD regulator to `x = 0`: `ẍ = −kp·clip(x, ±clip) − kd·ẋ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Regulator {
    /// Position gain [1/s²].
    pub kp: f64,
    /// Velocity gain [1/s].
    pub kd: f64,
    /// Bound on the position error fed back [m] (`None`: linear).
    pub clip: Option<f64>,
}

impl Regulator {
    /// The authors' critically damped regulator: `kp = 2`, `kd = 2√kp = 2√2`, with the error
    /// clipped to `±clip` [m] or not at all.
    #[must_use]
    pub fn critically_damped(clip: Option<f64>) -> Self {
        let kp = 2.0;
        Self { kp, kd: 2.0 * f64::sqrt(kp), clip }
    }

    /// The clipped regulator of the paper (`±2`).
    #[must_use]
    pub fn clipped() -> Self {
        Self::critically_damped(Some(2.0))
    }

    /// The naive linear (unclipped) regulator.
    #[must_use]
    pub fn linear() -> Self {
        Self::critically_damped(None)
    }

    /// The commanded acceleration at `(x, v)` [m/s²].
    #[must_use]
    pub fn acceleration(&self, x: f64, v: f64) -> f64 {
        let e = match self.clip {
            Some(c) => x.clamp(-c, c),
            None => x,
        };
        -self.kp * e - self.kd * v
    }

    /// The closed loop from `(x0, v0)` for `duration` [s], RK4 with step `dt` [s]: samples at
    /// `t = 0, dt, 2dt, …`.
    #[must_use]
    pub fn simulate(&self, x0: f64, v0: f64, duration: f64, dt: f64) -> Vec<Sample> {
        let steps = (duration / dt).round().max(0.0) as usize;
        let mut out = Vec::with_capacity(steps + 1);
        let (mut x, mut v) = (x0, v0);
        for i in 0..=steps {
            out.push(Sample { t: i as f64 * dt, x, v, a: self.acceleration(x, v) });
            let f = |x: f64, v: f64| (v, self.acceleration(x, v));
            let k1 = f(x, v);
            let k2 = f(x + 0.5 * dt * k1.0, v + 0.5 * dt * k1.1);
            let k3 = f(x + 0.5 * dt * k2.0, v + 0.5 * dt * k2.1);
            let k4 = f(x + dt * k3.0, v + dt * k3.1);
            x += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        }
        out
    }

    /// Time to a 1 % decay from `(x0, v0)`: the time after which `|x| ≤ DECAY_TOL` for the
    /// rest of [`REGULATOR_HORIZON`] (0 if it always holds), `None` if it does not hold at the
    /// horizon. Resolution [`DT`].
    #[must_use]
    pub fn time_to_go(&self, x0: f64, v0: f64) -> Option<f64> {
        let samples = self.simulate(x0, v0, REGULATOR_HORIZON, DT);
        match samples.iter().rposition(|s| s.x.abs() > DECAY_TOL) {
            None => Some(0.0),
            Some(i) if i + 1 < samples.len() => Some(samples[i + 1].t),
            Some(_) => None,
        }
    }

    /// The authors' time to go: the envelope `e^(−kd t/2)|x0|` falling to `DECAY_TOL`,
    /// `2 ln(max(|x0|/DECAY_TOL, 1))/kd` [s].
    #[must_use]
    pub fn envelope_time(&self, x0: f64) -> f64 {
        2.0 * (x0.abs() / DECAY_TOL).max(1.0).ln() / self.kd
    }
}

/// The timing problem with one waypoint at 0 (rest), solved from scratch per start state.
#[derive(Debug)]
pub struct TimingOptimal {
    solver: TimingSolver,
}

impl TimingOptimal {
    /// A 1-D solver with weight `alpha` [s³/m²].
    ///
    /// # Errors
    /// An invalid `alpha`.
    pub fn new(alpha: f64) -> Result<Self, PaperError> {
        Ok(Self { solver: TimingSolver::new(1, TimingSettings { alpha, ..TimingSettings::default() })? })
    }

    /// From `(x0, v0)` to rest at 0, cold-started: the optimal duration `τ*` (the exact time
    /// to go) [s] and the initial acceleration `ξ̈*(0)` [m/s²].
    ///
    /// # Errors
    /// Non-finite input, or a solve that does not converge.
    pub fn solve(&mut self, x0: f64, v0: f64) -> Result<(f64, f64), PaperError> {
        self.solver.reset();
        let stats = self.solver.solve(&[x0], &[v0], &[0.0])?;
        if stats.status != Status::Converged {
            return Err(PaperError::NotConverged { what: "the 1-D timing problem", status: stats.status });
        }
        let (mut x, mut v, mut a) = ([0.0], [0.0], [0.0]);
        self.solver.spline().eval(0.0, &mut x, &mut v, &mut a)?;
        Ok((self.solver.total_time(), a[0]))
    }
}

/// One control cycle of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Time of the cycle [s].
    pub time: f64,
    /// The controller's time to go [s] (0 once done).
    pub time_to_go: f64,
    /// Whether the controller reports the waypoint reached.
    pub done: bool,
    /// Where the cycle's command starts against the executed state at the cycle's time:
    /// `[position, velocity]` of the first knot of the short path minus the robot's [m, m/s].
    /// With a perfect-tracking plant, this is the jump of the executed motion at the cycle
    /// boundary.
    pub jump: [f64; 2],
}

/// The SECMPC closed loop in 1-D: the real controller on a `point(1)` program with one
/// waypoint at `x = 0`, `α = `[`ALPHA`], and a perfect-tracking plant.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoop {
    /// Cycle time [s].
    pub cycle: f64,
    /// Every [`DT`] from `t = 0`: the executed position and velocity, and the acceleration
    /// `ξ̈*(t)` of the timing-optimal reference the controller tracks (0 once done).
    ///
    /// The acceleration is the plan's, not a finite difference of the executed motion: the
    /// executed motion follows the short path, whose knots are 0.1 s apart, and every cycle
    /// restarts it from the (filtered) reference state, so its velocity jumps at cycle
    /// boundaries and its second difference shows impulses of that interface, not the
    /// controller's feedback.
    pub samples: Vec<Sample>,
    /// At every sample: the reference's position and velocity `[ξ*, ξ̇*]` [m, m/s] (NaN once
    /// done).
    pub reference: Vec<[f64; 2]>,
    /// Every cycle.
    pub cycles: Vec<CycleRecord>,
}

impl ClosedLoop {
    /// Time of the first cycle reporting done [s].
    #[must_use]
    pub fn done_at(&self) -> Option<f64> {
        self.cycles.iter().find(|c| c.done).map(|c| c.time)
    }

    /// Largest `|ξ̈*|` of the plans over the run [m/s²].
    #[must_use]
    pub fn peak_acceleration(&self) -> f64 {
        peak(&self.samples)
    }

    /// Largest jump of the executed position and velocity at a cycle boundary (the first
    /// cycle, which starts the motion, excluded) `[m, m/s]`.
    #[must_use]
    pub fn largest_jump(&self) -> [f64; 2] {
        self.cycles.iter().skip(1).fold([0.0, 0.0], |m, c| [m[0].max(c.jump[0].abs()), m[1].max(c.jump[1].abs())])
    }

    /// Largest deviation of the executed position and velocity from the reference `ξ*`
    /// while there is one `[m, m/s]`.
    #[must_use]
    pub fn largest_deviation(&self) -> [f64; 2] {
        self.samples
            .iter()
            .zip(&self.reference)
            .filter(|(_, r)| r[0].is_finite())
            .fold([0.0, 0.0], |m, (s, r)| [m[0].max((s.x - r[0]).abs()), m[1].max((s.v - r[1]).abs())])
    }
}

/// Largest `|a|` of samples [m/s²].
fn peak(samples: &[Sample]) -> f64 {
    samples.iter().map(|s| s.a.abs()).fold(0.0, f64::max)
}

/// The `.seq` program of the 1-D setting (as `examples/point1d.seq`).
fn program_text(alpha: f64) -> String {
    format!(
        "options {{\n  alpha = {alpha}\n}}\n\nrobot bot = point(1) home (0)\n\n\
         skeleton {{\n  phase reach {{\n    waypoint pos(bot.body).x == 0\n  }}\n}}\n"
    )
}

/// Runs the closed loop from `(x0, v0)` for `duration` [s] at `cycle` [s] per control cycle.
///
/// # Errors
/// A cycle time that is not a positive multiple of [`DT`], or a controller failure.
pub fn closed_loop(x0: f64, v0: f64, cycle: f64, duration: f64) -> Result<ClosedLoop, PaperError> {
    let substeps = (cycle / DT).round();
    if !(substeps >= 1.0 && (substeps * DT - cycle).abs() < 1e-9 && duration.is_finite()) {
        return Err(PaperError::Invalid("the cycle time must be a positive multiple of 1 ms"));
    }
    let program = crate::compile_text("point1d.seq", &program_text(ALPHA))?;
    let mut plant = PerfectTracking::at(&program, Settings::default(), &[x0], &[v0], 0.0)?;
    let mut samples = vec![Sample { t: 0.0, x: x0, v: v0, a: 0.0 }];
    let mut reference = Vec::new();
    let mut cycles = Vec::new();
    let (mut x, mut v, mut xdd) = ([0.0], [0.0], [0.0]);
    while plant.time < duration - 1e-9 {
        let (q, qdot) = (plant.q[0], plant.qdot[0]);
        let cmd = plant.cycle()?;
        let start = |k: &[f64]| k.first().copied().unwrap_or(f64::NAN);
        let jump = [start(&cmd.path.positions) - q, start(&cmd.path.velocities) - qdot];
        cycles.push(CycleRecord { time: cmd.time, time_to_go: cmd.time_to_go, done: cmd.done, jump });
        let first = if cycles.len() == 1 { 0 } else { samples.len() };
        plant.follow(cycle, substeps as usize, |t, q, qdot| samples.push(Sample { t, x: q[0], v: qdot[0], a: 0.0 }));
        reference.truncate(first);
        // The reference this cycle's command tracks (none once done: the final hold).
        let cmd = plant.controller().command();
        for s in &mut samples[first..] {
            if !cmd.done && cmd.reference.eval(s.t, &mut x, &mut v, &mut xdd)? {
                s.a = xdd[0];
                reference.push([x[0], v[0]]);
            } else {
                s.a = 0.0;
                reference.push([f64::NAN; 2]);
            }
        }
    }
    Ok(ClosedLoop { cycle, samples, reference, cycles })
}

/// One start state of the sweep over `x0` (Fig. 5b right, Fig. 5c).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepRow {
    /// Start position [m].
    pub x0: f64,
    /// Start velocity [m/s].
    pub v0: f64,
    /// Timing-optimal time to go `τ*` [s].
    pub timing_time: f64,
    /// Timing-optimal initial acceleration [m/s²].
    pub timing_acc: f64,
    /// Clipped regulator: time to 1 % decay [s] (NaN: not within the horizon).
    pub clipped_time: f64,
    /// Clipped regulator: initial acceleration [m/s²].
    pub clipped_acc: f64,
    /// Linear regulator: time to 1 % decay [s] (NaN: not within the horizon).
    pub linear_time: f64,
    /// Linear regulator: initial acceleration [m/s²].
    pub linear_acc: f64,
    /// The authors' envelope estimate of the regulators' time to go [s].
    pub envelope_time: f64,
}

/// The start positions of the sweep: `−5, −4.95, …, 5` [m] (the authors' grid).
#[must_use]
pub fn sweep_positions() -> Vec<f64> {
    (0..=200).map(|i| f64::from(i - 100) / 20.0).collect()
}

/// Timing-optimal and regulators from each start `(x, v0)`.
///
/// # Errors
/// A timing solve that does not converge.
pub fn sweep(positions: &[f64], v0: f64) -> Result<Vec<SweepRow>, PaperError> {
    let mut timing = TimingOptimal::new(ALPHA)?;
    let (clipped, linear) = (Regulator::clipped(), Regulator::linear());
    positions
        .iter()
        .map(|&x0| {
            let (timing_time, timing_acc) = timing.solve(x0, v0)?;
            Ok(SweepRow {
                x0,
                v0,
                timing_time,
                timing_acc,
                clipped_time: clipped.time_to_go(x0, v0).unwrap_or(f64::NAN),
                clipped_acc: clipped.acceleration(x0, v0),
                linear_time: linear.time_to_go(x0, v0).unwrap_or(f64::NAN),
                linear_acc: linear.acceleration(x0, v0),
                envelope_time: clipped.envelope_time(x0),
            })
        })
        .collect()
}

fn sweep_table(rows: &[SweepRow]) -> Table {
    let mut t = Table::new(&[
        "x0",
        "v0",
        "timing_time_to_go",
        "timing_acc0",
        "clipped_time_to_go",
        "clipped_acc0",
        "linear_time_to_go",
        "linear_acc0",
        "envelope_time_to_go",
    ]);
    for r in rows {
        t.push(vec![
            r.x0,
            r.v0,
            r.timing_time,
            r.timing_acc,
            r.clipped_time,
            r.clipped_acc,
            r.linear_time,
            r.linear_acc,
            r.envelope_time,
        ]);
    }
    t
}

/// The value of `f` at the sweep row nearest `x0`.
fn at(rows: &[SweepRow], x0: f64, f: impl Fn(&SweepRow) -> f64) -> Option<f64> {
    rows.iter().min_by(|a, b| (a.x0 - x0).abs().total_cmp(&(b.x0 - x0).abs())).map(f)
}

/// Fig. 5b: acceleration over time from one start, closed-loop SECMPC against the
/// regulators, and the initial acceleration over the start position at the same `v0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig5b {
    /// Start position [m].
    pub x0: f64,
    /// Start velocity [m/s].
    pub v0: f64,
    /// The SECMPC closed loop.
    pub secmpc: ClosedLoop,
    /// The clipped regulator from the same start.
    pub clipped: Vec<Sample>,
    /// The linear regulator from the same start.
    pub linear: Vec<Sample>,
    /// Initial accelerations over `x0` at `v0`.
    pub sweep: Vec<SweepRow>,
}

impl Fig5b {
    /// Runs the study from `(x0, v0)` [m, m/s] for `duration` [s] at `cycle` [s] (the paper:
    /// `(1, 1)`, 0.1 s), and the sweep over [`sweep_positions`] at `v0`.
    ///
    /// # Errors
    /// As [`closed_loop`] and [`sweep`].
    pub fn run(x0: f64, v0: f64, cycle: f64, duration: f64) -> Result<Self, PaperError> {
        Ok(Self {
            x0,
            v0,
            secmpc: closed_loop(x0, v0, cycle, duration)?,
            clipped: Regulator::clipped().simulate(x0, v0, duration, DT),
            linear: Regulator::linear().simulate(x0, v0, duration, DT),
            sweep: sweep(&sweep_positions(), v0)?,
        })
    }
}

impl Study for Fig5b {
    fn name(&self) -> &'static str {
        "fig5b"
    }

    fn figure(&self) -> Figure {
        let every = |s: &[Sample]| s.iter().step_by(20).map(|s| (s.t, s.a)).collect::<Vec<_>>();
        let mut time = Panel::new(
            format!("acceleration from x = {}, v = {}", self.x0, self.v0),
            "time t [s]",
            "acceleration [m/s²]",
        );
        time.series = vec![
            Series::new("TimingOpt: SECMPC closed loop (planned)", BLUE, Mark::Line, every(&self.secmpc.samples)),
            Series::new("clipped linear regulator", ORANGE, Mark::Line, every(&self.clipped)),
            Series::new("linear regulator (unclipped)", GREY, Mark::Dashed, every(&self.linear)),
        ];
        if let Some(t) = self.secmpc.done_at() {
            time.series.push(Series::new("SECMPC reports done", GREEN, Mark::Triangles, vec![(t, 0.0)]));
        }
        time.legend = plotters::chart::SeriesLabelPosition::LowerRight;
        let mut start = Panel::new(
            format!("initial acceleration, v0 = {}", self.v0),
            format!("start position x0 [m] (v0 = {}, waypoint x = 0, v = 0)", self.v0),
            "acceleration at t = 0 [m/s²]",
        );
        let col = |f: fn(&SweepRow) -> f64| self.sweep.iter().map(|r| (r.x0, f(r))).collect::<Vec<_>>();
        start.series = vec![
            Series::new("TimingOpt", BLUE, Mark::Line, col(|r| r.timing_acc)),
            Series::new("clipped linear regulator", ORANGE, Mark::Line, col(|r| r.clipped_acc)),
            Series::new("linear regulator (unclipped)", GREY, Mark::Dashed, col(|r| r.linear_acc)),
        ];
        Figure {
            width: 1300,
            height: 520,
            panels: vec![time, start],
            caption: vec![
                format!(
                    "1-D, waypoint x = 0 at rest. TimingOpt: acceleration of the reference the SECMPC controller (α = {ALPHA}) plans and tracks, {} s cycles, perfect tracking.",
                    self.secmpc.cycle
                ),
                "Regulator: ẍ = −2·clip(x, ±2) − 2√2·ẋ (critically damped); from x0 = 1 the clip is inactive, so both regulators coincide on the left.".into(),
            ],
        }
    }

    fn tables(&self) -> Vec<(String, Table)> {
        let mut series = Table::new(&[
            "t",
            "secmpc_x",
            "secmpc_v",
            "secmpc_a_plan",
            "secmpc_x_plan",
            "secmpc_v_plan",
            "clipped_x",
            "clipped_v",
            "clipped_a",
            "linear_x",
            "linear_v",
            "linear_a",
        ]);
        let samples = self.secmpc.samples.iter().zip(&self.secmpc.reference);
        for (((s, r), c), l) in samples.zip(&self.clipped).zip(&self.linear) {
            series.push(vec![s.t, s.x, s.v, s.a, r[0], r[1], c.x, c.v, c.a, l.x, l.v, l.a]);
        }
        vec![("fig5b".into(), series), ("fig5b_start".into(), sweep_table(&self.sweep))]
    }

    fn summary(&self) -> Value {
        json!({
            "start": {"x": self.x0, "v": self.v0},
            "cycle": self.secmpc.cycle,
            "alpha": ALPHA,
            "secmpc": {
                "peak_acceleration": self.secmpc.peak_acceleration(),
                "initial_time_to_go": self.secmpc.cycles.first().map(|c| c.time_to_go),
                "done_at": self.secmpc.done_at(),
                "largest_jump": {"x": self.secmpc.largest_jump()[0], "v": self.secmpc.largest_jump()[1]},
                "largest_deviation_from_reference": {
                    "x": self.secmpc.largest_deviation()[0],
                    "v": self.secmpc.largest_deviation()[1],
                },
            },
            "clipped": {"peak_acceleration": peak(&self.clipped)},
            "linear": {"peak_acceleration": peak(&self.linear)},
            "initial_acceleration_at_x0_5": {
                "timing": at(&self.sweep, 5.0, |r| r.timing_acc),
                "clipped": at(&self.sweep, 5.0, |r| r.clipped_acc),
                "linear": at(&self.sweep, 5.0, |r| r.linear_acc),
            },
        })
    }

    fn describe(&self) -> String {
        let done = self.secmpc.done_at().map_or_else(|| "never".into(), |t| format!("{t:.2} s"));
        let ttg = self.secmpc.cycles.first().map_or(f64::NAN, |c| c.time_to_go);
        let (jump, dev) = (self.secmpc.largest_jump(), self.secmpc.largest_deviation());
        format!(
            "Fig. 5b: from x = {}, v = {} (α = {ALPHA}, {} s cycles)\n  \
             TimingOpt (SECMPC): peak |a| {:.3} m/s², planned time to go {ttg:.3} s, done reported at {done}\n  \
             executed motion: jumps at cycle boundaries up to {:.2} mm, {:.4} m/s; \
             off the reference by up to {:.2} mm, {:.4} m/s\n  \
             clipped regulator:  peak |a| {:.3} m/s²\n  linear regulator:   peak |a| {:.3} m/s²\n  \
             initial a at x0 = 5, v0 = {}: TimingOpt {:.3}, clipped {:.3}, linear {:.3} m/s²\n",
            self.x0,
            self.v0,
            self.secmpc.cycle,
            self.secmpc.peak_acceleration(),
            1e3 * jump[0],
            jump[1],
            1e3 * dev[0],
            dev[1],
            peak(&self.clipped),
            peak(&self.linear),
            self.v0,
            at(&self.sweep, 5.0, |r| r.timing_acc).unwrap_or(f64::NAN),
            at(&self.sweep, 5.0, |r| r.clipped_acc).unwrap_or(f64::NAN),
            at(&self.sweep, 5.0, |r| r.linear_acc).unwrap_or(f64::NAN),
        )
    }
}

/// Fig. 5c: time to go over the start position at a fixed start velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig5c {
    /// The sweep.
    pub sweep: Vec<SweepRow>,
}

impl Fig5c {
    /// Runs the sweep over [`sweep_positions`] at `v0` [m/s] (the paper: 1).
    ///
    /// # Errors
    /// As [`sweep`].
    pub fn run(v0: f64) -> Result<Self, PaperError> {
        Ok(Self { sweep: sweep(&sweep_positions(), v0)? })
    }

    fn v0(&self) -> f64 {
        self.sweep.first().map_or(f64::NAN, |r| r.v0)
    }
}

impl Study for Fig5c {
    fn name(&self) -> &'static str {
        "fig5c"
    }

    fn figure(&self) -> Figure {
        let v0 = self.v0();
        let col = |f: fn(&SweepRow) -> f64| {
            self.sweep.iter().map(|r| (r.x0, f(r))).filter(|p| p.1.is_finite()).collect::<Vec<_>>()
        };
        let mut panel = Panel::new(
            "time to go",
            format!("start position x0 [m] (v0 = {v0}, waypoint x = 0, v = 0)"),
            "time to go [s]",
        );
        panel.series = vec![
            Series::new("TimingOpt: exact (τ*)", BLUE, Mark::Line, col(|r| r.timing_time)),
            Series::new("clipped regulator: to |x| ≤ 0.01", ORANGE, Mark::Line, col(|r| r.clipped_time)),
            Series::new("linear regulator: to |x| ≤ 0.01", GREY, Mark::Line, col(|r| r.linear_time)),
            Series::new("2 ln(|x0|/0.01)/kd (authors' estimate)", GREEN, Mark::Dashed, col(|r| r.envelope_time)),
        ];
        panel.legend = plotters::chart::SeriesLabelPosition::UpperMiddle;
        Figure {
            width: 900,
            height: 560,
            panels: vec![panel],
            caption: vec![
                format!(
                    "1-D, waypoint x = 0 at rest, start velocity v0 = {v0}. TimingOpt: timing problem, α = {ALPHA}, from scratch per start."
                ),
                "Regulator ẍ = −2·clip(x) − 2√2·ẋ (clip ±2 or none), RK4 at 1 ms; time to go = last time |x| > 0.01."
                    .into(),
            ],
        }
    }

    fn tables(&self) -> Vec<(String, Table)> {
        vec![("fig5c".into(), sweep_table(&self.sweep))]
    }

    fn summary(&self) -> Value {
        let pick = |x0: f64| {
            json!({
                "x0": x0,
                "timing": at(&self.sweep, x0, |r| r.timing_time),
                "clipped": at(&self.sweep, x0, |r| r.clipped_time),
                "linear": at(&self.sweep, x0, |r| r.linear_time),
                "envelope": at(&self.sweep, x0, |r| r.envelope_time),
            })
        };
        json!({"v0": self.v0(), "alpha": ALPHA, "time_to_go": [pick(-5.0), pick(-1.0), pick(0.0), pick(1.0), pick(5.0)]})
    }

    fn describe(&self) -> String {
        let mut out = format!(
            "Fig. 5c: time to go [s] at v0 = {} (α = {ALPHA})\n      x0   TimingOpt   clipped    linear  envelope\n",
            self.v0()
        );
        for x0 in [-5.0, -2.0, -1.0, 0.0, 1.0, 2.0, 5.0] {
            let v = |f: fn(&SweepRow) -> f64| at(&self.sweep, x0, f).unwrap_or(f64::NAN);
            out.push_str(&format!(
                "  {x0:6.2}  {:10.3} {:9.3} {:9.3} {:9.3}\n",
                v(|r| r.timing_time),
                v(|r| r.clipped_time),
                v(|r| r.linear_time),
                v(|r| r.envelope_time)
            ));
        }
        out
    }
}
