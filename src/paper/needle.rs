//! Fig. 5a: timing-optimal paths in 2-D through two aligned waypoints, `(0, 0)` then `(0, 1)`.
//!
//! The authors' `needleThreading2D`: starts `x₀ = (0.1, y₀)` (a small lateral offset) below
//! the first waypoint with an upward start velocity; the timing problem (paper eq. 17,
//! `α = 1`, the authors' ctrlCost 1) is solved from scratch for every start and its spline
//! sampled. Close to the first waypoint the optimum switches discontinuously from steering
//! straight through it to passing it and looping back (paper §V-B).
//!
//! "From scratch" means three initial guesses per solve ([`STARTS`]) and the lowest converged
//! objective: the timing problem is not convex, and from the authors' guess alone (every
//! duration 10 s) the solver finds the looping local optimum from much farther away than the
//! global switch (with `v₀ = (0, 2)`: from `y₀ = −0.6` instead of `−0.3`). Each path records
//! the objective and the behaviour every guess leads to.
//!
//! The start velocity: the issue text and the paper's caption say `(0, 1)`, the authors' code
//! `(0, 2)`; the study runs both. The authors' heights `y₀ ∈ [−1, −0.2]` show the switch only
//! for `(0, 2)` (at `y₀ ≈ −0.33`); with `(0, 1)` it lies at `y₀ ≈ −0.17`, so the heights run
//! to `−0.05`. Units: positions [m], velocities [m/s], times [s].

use secmpc_runtime::nlp::Status;
use secmpc_runtime::problems::timing::{TimingSettings, TimingSolver};
use secmpc_runtime::spline::CubicSpline;
use serde_json::{Value, json};

use super::plot::{BLUE, Figure, GREY, Mark, Panel, RED, Series};
use super::{PaperError, Study, Table};

/// `α` of the study (the authors' ctrlCost 1).
pub const ALPHA: f64 = 1.0;
/// The two waypoints, in order [m].
pub const WAYPOINTS: [[f64; 2]; 2] = [[0.0, 0.0], [0.0, 1.0]];
/// The lateral offset of every start [m].
pub const X_OFFSET: f64 = 0.1;
/// Samples per path, evenly spaced in time.
pub const SAMPLES: usize = 200;
/// The initial guesses of a solve from scratch: every duration 10 s and `v₁ = 0` (the
/// authors' reset); each piece's rest-to-rest optimum and `v₁ = 0` (the solver's cold
/// start); and "keep moving", `v₁ = v₀` with each piece taking its distance at the start
/// speed (used when `v₀ ≠ 0`).
pub const STARTS: [&str; 3] = ["tau = 10 (authors)", "rest-to-rest", "keep moving"];

/// What one initial guess converged to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Local {
    /// `Σ τ + α Σ ψ` at the solution.
    pub objective: f64,
    /// Whether that solution loops back.
    pub loops: bool,
}

/// One timing-optimal path.
#[derive(Debug, Clone, PartialEq)]
pub struct NeedlePath {
    /// Start position [m].
    pub start: [f64; 2],
    /// Start velocity [m/s].
    pub v0: [f64; 2],
    /// Durations to the two waypoints [s].
    pub tau: [f64; 2],
    /// Velocity at the first waypoint [m/s].
    pub v1: [f64; 2],
    /// `Σ τ + α Σ ψ` of the optimum.
    pub objective: f64,
    /// Whether the path moves backwards (`ẏ < 0`) somewhere: it passes the first waypoint and
    /// loops back to it.
    pub loops: bool,
    /// `(t, x, y)` samples [s, m, m].
    pub points: Vec<[f64; 3]>,
    /// Per initial guess of [`STARTS`]: its solution (`None`: not converged or not used).
    pub locals: [Option<Local>; STARTS.len()],
}

/// The study: one path per start height and start velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct Fig5a {
    /// The start velocities, one figure panel each [m/s].
    pub velocities: Vec<[f64; 2]>,
    /// Every path, grouped by start velocity, then by increasing `y₀`.
    pub paths: Vec<NeedlePath>,
}

/// The start heights `y₀ = −1, −0.95, …, −0.05` [m].
#[must_use]
pub fn start_heights() -> Vec<f64> {
    (0..=19).map(|i| f64::from(5 * i - 100) / 100.0).collect()
}

/// Samples a spline at [`SAMPLES`]` + 1` times; returns `(t, x, y)` and whether `ẏ < 0`
/// anywhere.
fn sample(spline: &CubicSpline) -> Result<(Vec<[f64; 3]>, bool), PaperError> {
    let end = spline.end_time();
    let (mut x, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let mut points = Vec::with_capacity(SAMPLES + 1);
    let mut loops = false;
    for i in 0..=SAMPLES {
        let t = end * i as f64 / SAMPLES as f64;
        spline.eval(t, &mut x, &mut v, &mut a)?;
        loops |= v[1] < -1e-9;
        points.push([t, x[0], x[1]]);
    }
    Ok((points, loops))
}

/// Solves the two-waypoint problem from `(start, v0)` from each of the [`STARTS`] and keeps
/// the converged solution with the lowest objective.
///
/// # Errors
/// No initial guess converges.
pub fn solve(solver: &mut TimingSolver, start: [f64; 2], v0: [f64; 2]) -> Result<NeedlePath, PaperError> {
    let flat = [WAYPOINTS[0][0], WAYPOINTS[0][1], WAYPOINTS[1][0], WAYPOINTS[1][1]];
    let speed = v0[0].hypot(v0[1]);
    let leg = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]).hypot(b[1] - a[1]) / speed).max(0.05);
    let moving = [leg(start, WAYPOINTS[0]), leg(WAYPOINTS[0], WAYPOINTS[1])];
    let mut locals = [None; STARTS.len()];
    let mut best: Option<NeedlePath> = None;
    for (i, local) in locals.iter_mut().enumerate() {
        match i {
            0 => solver.set_warm_start(&[10.0, 10.0], &[0.0, 0.0])?,
            1 => solver.reset(),
            _ if speed > 0.0 => solver.set_warm_start(&moving, &v0)?,
            _ => continue,
        }
        if solver.solve(&start, &v0, &flat)?.status != Status::Converged {
            continue;
        }
        let objective = solver.objective().unwrap_or(f64::INFINITY);
        let (points, loops) = sample(solver.spline())?;
        *local = Some(Local { objective, loops });
        if best.as_ref().is_none_or(|b| objective < b.objective) {
            let (tau, vel) = (solver.tau(), solver.velocities());
            best = Some(NeedlePath {
                start,
                v0,
                tau: [tau[0], tau[1]],
                v1: [vel[0], vel[1]],
                objective,
                loops,
                points,
                locals: [None; STARTS.len()],
            });
        }
    }
    let mut path = best.ok_or(PaperError::Invalid("no initial guess of the 2-D timing problem converged"))?;
    path.locals = locals;
    Ok(path)
}

/// Per start velocity: where the behaviour switches, and how the authors' guess alone fares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch {
    /// The start velocity [m/s].
    pub v0: [f64; 2],
    /// The lowest `y₀` whose optimum loops back (`None`: none does) [m].
    pub first_looping: Option<f64>,
    /// The same from the authors' initial guess alone.
    pub first_looping_authors: Option<f64>,
    /// Starts at which the authors' guess ends in a worse local optimum (by more than 1e-6).
    pub authors_worse: usize,
}

impl Fig5a {
    /// Solves every start of [`start_heights`] at the lateral offset [`X_OFFSET`] for each
    /// start velocity (the paper's caption: `(0, 1)`; the authors' code: `(0, 2)`).
    ///
    /// # Errors
    /// A start from which no initial guess converges.
    pub fn run(velocities: &[[f64; 2]]) -> Result<Self, PaperError> {
        let mut solver = TimingSolver::new(2, TimingSettings { alpha: ALPHA, ..TimingSettings::default() })?;
        let mut paths = Vec::new();
        for &v0 in velocities {
            for y0 in start_heights() {
                paths.push(solve(&mut solver, [X_OFFSET, y0], v0)?);
            }
        }
        Ok(Self { velocities: velocities.to_vec(), paths })
    }

    /// The switch per start velocity.
    #[must_use]
    pub fn switches(&self) -> Vec<Switch> {
        self.velocities
            .iter()
            .map(|&v0| {
                let group: Vec<&NeedlePath> = self.paths.iter().filter(|p| p.v0 == v0).collect();
                let first = |loops: &dyn Fn(&NeedlePath) -> bool| {
                    group.iter().filter(|p| loops(p)).map(|p| p.start[1]).reduce(f64::min)
                };
                Switch {
                    v0,
                    first_looping: first(&|p| p.loops),
                    first_looping_authors: first(&|p| p.locals[0].is_some_and(|l| l.loops)),
                    authors_worse: group
                        .iter()
                        .filter(|p| p.locals[0].is_none_or(|l| l.objective > p.objective + 1e-6))
                        .count(),
                }
            })
            .collect()
    }
}

impl Study for Fig5a {
    fn name(&self) -> &'static str {
        "fig5a"
    }

    fn figure(&self) -> Figure {
        let panels = self
            .velocities
            .iter()
            .map(|v0| {
                let mut panel = Panel::new(format!("start velocity ({}, {})", v0[0], v0[1]), "x [m]", "y [m]");
                panel.x_range = Some(-0.5..0.5);
                panel.y_range = Some(-1.1..1.4);
                let group: Vec<&NeedlePath> = self.paths.iter().filter(|p| p.v0 == *v0).collect();
                let (mut straight_seen, mut loop_seen) = (false, false);
                for p in &group {
                    let xy = p.points.iter().map(|q| (q[1], q[2])).collect();
                    let (color, seen, label) = if p.loops {
                        (RED, &mut loop_seen, "loops back")
                    } else {
                        (BLUE, &mut straight_seen, "straight through")
                    };
                    panel.series.push(if *seen {
                        Series::unlabelled(color, Mark::Line, xy)
                    } else {
                        Series::new(label, color, Mark::Line, xy)
                    });
                    *seen = true;
                }
                panel.series.push(Series::new(
                    "starts",
                    GREY,
                    Mark::Triangles,
                    group.iter().map(|p| (p.start[0], p.start[1])).collect(),
                ));
                panel.series.push(Series::new(
                    "waypoints",
                    RED,
                    Mark::Dots,
                    WAYPOINTS.iter().map(|w| (w[0], w[1])).collect(),
                ));
                panel.legend = plotters::chart::SeriesLabelPosition::UpperLeft;
                panel
            })
            .collect::<Vec<_>>();
        Figure {
            width: 430 * panels.len() as u32,
            height: 720,
            panels,
            caption: vec![
                format!("Timing-optimal paths (α = {ALPHA}) through (0, 0) then (0, 1), ending at rest;"),
                format!(
                    "starts (x, y) = ({X_OFFSET}, −1 … −0.05), step 0.05, each solved from scratch (best of 3 initial guesses)."
                ),
            ],
        }
    }

    fn tables(&self) -> Vec<(String, Table)> {
        let mut t =
            Table::new(&["v0_x", "v0_y", "start_x", "start_y", "loops", "tau1", "tau2", "objective", "t", "x", "y"]);
        for p in &self.paths {
            for q in &p.points {
                t.push(vec![
                    p.v0[0],
                    p.v0[1],
                    p.start[0],
                    p.start[1],
                    f64::from(u8::from(p.loops)),
                    p.tau[0],
                    p.tau[1],
                    p.objective,
                    q[0],
                    q[1],
                    q[2],
                ]);
            }
        }
        vec![("fig5a".into(), t)]
    }

    fn summary(&self) -> Value {
        let groups: Vec<Value> = self
            .switches()
            .into_iter()
            .map(|sw| {
                let paths: Vec<Value> = self
                    .paths
                    .iter()
                    .filter(|p| p.v0 == sw.v0)
                    .map(|p| {
                        let locals: Vec<Value> = p
                            .locals
                            .iter()
                            .zip(STARTS)
                            .map(|(l, name)| match l {
                                Some(l) => json!({"start": name, "objective": l.objective, "loops": l.loops}),
                                None => json!({"start": name, "converged": false}),
                            })
                            .collect();
                        json!({"y0": p.start[1], "loops": p.loops, "tau": p.tau, "v1": p.v1, "objective": p.objective, "initial_guesses": locals})
                    })
                    .collect();
                json!({
                    "v0": sw.v0,
                    "first_looping_y0": sw.first_looping,
                    "first_looping_y0_authors_guess": sw.first_looping_authors,
                    "authors_guess_worse": sw.authors_worse,
                    "paths": paths,
                })
            })
            .collect();
        json!({"alpha": ALPHA, "x_offset": X_OFFSET, "waypoints": WAYPOINTS, "velocities": groups})
    }

    fn describe(&self) -> String {
        let mut out = format!("Fig. 5a: α = {ALPHA}, starts ({X_OFFSET}, y0), y0 = −1 … −0.05 step 0.05\n");
        let show = |y: Option<f64>| y.map_or_else(|| "none".into(), |y| format!("y0 ≥ {y:.2}"));
        for sw in self.switches() {
            out.push_str(&format!(
                "  v0 = ({}, {}): loops back from {}; from the authors' guess alone: {} (worse local optimum at {} of {} starts)\n",
                sw.v0[0],
                sw.v0[1],
                show(sw.first_looping),
                show(sw.first_looping_authors),
                sw.authors_worse,
                start_heights().len()
            ));
        }
        out
    }
}
