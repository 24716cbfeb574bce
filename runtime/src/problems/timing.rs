//! The timing sub-problem of SECMPC (paper eq. 13–17): durations and waypoint velocities of
//! the piecewise-cubic path through fixed waypoints.
//!
//! Given the start `(x_0, v_0)`, waypoints `x_1..x_K ∈ ℝ^d` and `α > 0`, over `τ_1..τ_K` and
//! `v_1..v_{K−1}` (`v_K = 0`):
//! ```text
//! minimise  Σ_k τ_k + α Σ_k ψ(x_{k−1}, v_{k−1}, x_k, v_k, τ_k),      τ_min ≤ τ_k ≤ τ_max
//! ψ = 12/τ³ |D|² + 1/τ |V|²,   D = (x_k − x_{k−1}) − τ (v_{k−1} + v_k)/2,   V = v_k − v_{k−1}
//! ```
//! `ψ` is `∫‖ξ̈‖²` of the cubic piece. As least squares: `c = (1, …, 1, 0, …)` on the `τ`s and
//! the residuals `√(12α) τ^(−3/2) D_j` and `√α τ^(−1/2) V_j` per piece and dimension.
//!
//! Gauss-Newton alone converges only linearly here (for 1-D rest-to-rest the Gauss-Newton
//! Hessian is 0.375× the true one), so the problem provides the exact second-order terms of
//! its rows through [`Problem::add_hessian`]. With `s = v_{k−1} + v_k` they give, e.g.,
//! `∂²ψ/∂v_{k−1}² = 8/τ`, `∂²ψ/∂v_{k−1}∂v_k = 4/τ`,
//! `∂²ψ/∂τ² = 6|s|²/τ³ + 72 D·s/τ⁴ + 144|D|²/τ⁵ + 2|V|²/τ³`.
//!
//! # Limits
//! Optional per-dimension limits `|ξ̇_j(t)| ≤ vmax_j`, `|ξ̈_j(t)| ≤ amax_j` hold along the
//! whole spline (within the solver's constraint tolerance):
//! - the velocity of a cubic piece is a quadratic Bézier curve with control points
//!   `v_{k−1}`, `3Δ/τ − v_{k−1} − v_k`, `v_k`; it lies in their convex hull, so the knot
//!   velocities are box bounds and the middle point gives the inequalities
//!   `±(3Δ_j/τ − v_{k−1,j} − v_{k,j}) / vmax_j − 1 ≤ 0` (the start velocity `v_0` is data;
//!   if it exceeds the limit, so does the spline near `t = 0`);
//! - the acceleration is linear on a piece, so its end values
//!   `6Δ/τ² − (4v_{k−1} + 2v_k)/τ` and `−6Δ/τ² + (2v_{k−1} + 4v_k)/τ` give
//!   `±ξ̈_j / amax_j − 1 ≤ 0`.
//!
//! # A moving first waypoint
//! A waypoint that follows a moving target (a box on a conveyor) is where the target will be
//! when the robot arrives: `x_1(τ_1) = x̂_1 + w (τ_1 − τ̂)`, with `x̂_1` the waypoint for the
//! arrival `τ̂` it was predicted for and `w` its velocity [units/s]
//! ([`TimingProblem::set_motion`]). The optimum then weighs what a later arrival costs in
//! distance too: it intercepts earlier than the fixed point of re-timing a fixed waypoint
//! predicted for the last `τ_1`. The rows of pieces 1 and 2 depend on `τ_1` through `x_1`:
//! `∂D_1/∂τ_1 = w − s/2`, `∂D_2/∂τ_1 = −w`, `∂Δ_1/∂τ_1 = w`, `∂Δ_2/∂τ_1 = −w`; the second-order
//! terms gain, e.g., `−3a τ^(−5/2) w` in `∂²r/∂τ_1²` of piece 1's `D` rows and the coupling
//! `∂²/∂τ_1∂τ_2` through piece 2's rows. With `w = 0` the problem is the one above.
//!
//! # Variables and rows
//! `x = (τ_1..τ_K, v_1..v_{K−1})` with `v_k` at `K + (k−1)d`. Residual rows `2(kd + j)` (`D`)
//! and `2(kd + j) + 1` (`V`) for piece `k` (0-based) and dimension `j`; then, per piece, the
//! `2d` velocity rows (`+`, `−` per dimension) and the `4d` acceleration rows (start `+`, `−`,
//! end `+`, `−` per dimension) of the enabled limits.

use crate::nlp::{self, Dims, EvalError, NlpError, Problem, SolveStats, Solver, Status};
use crate::spline::{CubicSpline, SplineError};

/// A velocity or acceleration limit: one value for every dimension, or one per dimension.
/// A limit of `+∞` leaves its dimension unbounded (its rows are always satisfied).
#[derive(Debug, Clone, PartialEq)]
pub enum Limit {
    /// The same limit in every dimension.
    Uniform(f64),
    /// One limit per dimension.
    PerDimension(Vec<f64>),
}

impl Limit {
    /// The limit of each of `dim` dimensions.
    ///
    /// # Errors
    /// A per-dimension limit of the wrong length, or a limit that is not positive (or NaN).
    pub fn resolve(&self, what: &'static str, dim: usize) -> Result<Vec<f64>, TimingError> {
        let values = match self {
            Self::Uniform(v) => vec![*v; dim],
            Self::PerDimension(v) if v.len() == dim => v.clone(),
            Self::PerDimension(v) => {
                return Err(TimingError::WrongLength { what, expected: dim, got: v.len() });
            }
        };
        match values.iter().position(|v| !(*v > 0.0)) {
            Some(index) => Err(TimingError::InvalidLimit { what, index, value: values[index] }),
            None => Ok(values),
        }
    }
}

/// The measured dense/sparse crossover of the timing problem's block-tridiagonal Newton
/// matrix: 25 variables (`K = 7` segments in 3-D). Dense is 4–15 % faster below, sparse
/// faster above (2.2× at 125 variables); `benches/timing.rs`, interleaved crossover report.
pub const TIMING_DENSE_THRESHOLD: usize = 25;

/// Initial penalty of the limit constraints. They are normalised (`|·|/limit − 1`), so a
/// larger start than the core's 1 is safe: over 500 random 5-waypoint instances with limits
/// it cuts cold-start iterations from 25.6 to 19.4 on average, with the same robustness on
/// the wide-scale sweep of `tests/timing.rs` (582 vs 583 of 600 converge; 100 would give
/// 16.7 iterations but only 573 of 600; see `notes-issue4.md`).
pub const TIMING_MU_INIT: f64 = 10.0;

/// How a cold start (no previous solution for this number of segments) initialises `x`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum ColdStart {
    /// `τ_k = tau` (clamped to the bounds), `v = 0`. The reference implementation uses 10.
    Constant {
        /// Initial duration [s].
        tau: f64,
    },
    /// Each piece's rest-to-rest optimum `τ_k = (36 α |Δ_k|²)^(1/4)`, raised where needed so
    /// that the rest-to-rest piece satisfies the limits (`τ ≥ 3|Δ_j|/vmax_j`,
    /// `τ ≥ √(6|Δ_j|/amax_j)`), clamped to the bounds; `v = 0`.
    #[default]
    RestToRest,
}

/// Settings of the timing problem. Defaults: `α = 1`, `τ ∈ [0.01, 10]` (the reference's
/// bounds), no limits, [`ColdStart::RestToRest`], and the default [`nlp::Settings`] except
/// [`dense_threshold`](nlp::Settings::dense_threshold) = [`TIMING_DENSE_THRESHOLD`] and
/// [`mu_init`](nlp::Settings::mu_init) = [`TIMING_MU_INIT`].
#[derive(Debug, Clone, PartialEq)]
pub struct TimingSettings {
    /// Weight `α > 0` of the control cost `Σψ` against the total time [s³/m², per unit of
    /// the waypoints squared]. (The reference's `ctrlCost` enters squared: `α = ctrlCost²`.)
    pub alpha: f64,
    /// Lower bound of every duration [s], `> 0`.
    pub tau_min: f64,
    /// Upper bound of every duration [s], `≥ tau_min`.
    pub tau_max: f64,
    /// Optional velocity limit [units/s].
    pub vmax: Option<Limit>,
    /// Optional acceleration limit [units/s²].
    pub amax: Option<Limit>,
    /// Initialisation of a cold start.
    pub cold_start: ColdStart,
    /// Settings of the NLP core.
    pub nlp: nlp::Settings,
}

impl Default for TimingSettings {
    fn default() -> Self {
        Self {
            alpha: 1.0,
            tau_min: 0.01,
            tau_max: 100.0,
            vmax: None,
            amax: None,
            cold_start: ColdStart::RestToRest,
            nlp: Self::default_nlp(),
        }
    }
}

/// Invalid timing-problem input or settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// `α` is not finite and positive.
    #[error("alpha must be finite and > 0, got {0}")]
    InvalidAlpha(f64),
    /// The duration bounds are not `0 < tau_min ≤ tau_max < ∞`.
    #[error("duration bounds must satisfy 0 < tau_min ≤ tau_max < ∞, got [{min}, {max}]")]
    InvalidTauBounds {
        /// `tau_min`.
        min: f64,
        /// `tau_max`.
        max: f64,
    },
    /// The initial duration of [`ColdStart::Constant`] is not finite and positive.
    #[error("the cold-start duration must be finite and > 0, got {0}")]
    InvalidColdStart(f64),
    /// A limit is not positive (`+∞`: none).
    #[error("{what}[{index}] = {value}: limits must be > 0 (inf: none)")]
    InvalidLimit {
        /// `vmax` or `amax`.
        what: &'static str,
        /// Dimension.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The configuration dimension is zero.
    #[error("the dimension must be at least 1")]
    ZeroDimension,
    /// There are no waypoints.
    #[error("at least one waypoint is required")]
    NoWaypoints,
    /// A slice has the wrong length.
    #[error("`{what}` has length {got}, expected {expected}")]
    WrongLength {
        /// Which argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An input value is not finite.
    #[error("{what}[{index}] is not finite")]
    NotFinite {
        /// Which argument.
        what: &'static str,
        /// Index of the first bad entry.
        index: usize,
    },
    /// A warm-start duration is not positive.
    #[error("tau[{index}] = {value}: durations must be > 0")]
    InvalidDuration {
        /// Segment (0-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// There is no stored solution for the requested operation.
    #[error("there is no stored solution")]
    NoSolution,
    /// The NLP core rejected the problem or a call.
    #[error(transparent)]
    Nlp(#[from] NlpError),
    /// The spline rejected the solution.
    #[error(transparent)]
    Spline(#[from] SplineError),
}

/// `ψ(x0, v0, x1, v1, τ) = 12/τ³ |D|² + 1/τ |V|²`, the squared-acceleration integral of the
/// cubic piece (paper eq. 13). All slices of one length; `τ > 0`.
#[must_use]
pub fn psi(x0: &[f64], v0: &[f64], x1: &[f64], v1: &[f64], tau: f64) -> f64 {
    let (mut dd, mut vv) = (0.0, 0.0);
    for j in 0..x0.len() {
        let d = (x1[j] - x0[j]) - 0.5 * tau * (v0[j] + v1[j]);
        let v = v1[j] - v0[j];
        dd += d * d;
        vv += v * v;
    }
    12.0 * dd / (tau * tau * tau) + vv / tau
}

fn check_finite(what: &'static str, values: &[f64], expected: usize) -> Result<(), TimingError> {
    if values.len() != expected {
        return Err(TimingError::WrongLength { what, expected, got: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(TimingError::NotFinite { what, index }),
        None => Ok(()),
    }
}

/// A first waypoint's motion: a finite velocity of `dim` entries and a finite arrival.
fn check_motion(velocity: &[f64], tau_at: f64, dim: usize) -> Result<(), TimingError> {
    check_finite("velocity", velocity, dim)?;
    if tau_at.is_finite() { Ok(()) } else { Err(TimingError::NotFinite { what: "tau_at", index: 0 }) }
}

impl TimingSettings {
    /// The NLP settings tuned for the timing problem: the core's defaults with
    /// `dense_threshold = `[`TIMING_DENSE_THRESHOLD`] and `mu_init = `[`TIMING_MU_INIT`].
    /// Start from these when overriding single fields:
    /// `nlp: Settings { max_iterations: 50, ..TimingSettings::default_nlp() }`.
    #[must_use]
    pub fn default_nlp() -> nlp::Settings {
        nlp::Settings { dense_threshold: TIMING_DENSE_THRESHOLD, mu_init: TIMING_MU_INIT, ..nlp::Settings::default() }
    }

    /// Checks `α`, the bounds, the limits for dimension `dim` and the cold start.
    ///
    /// # Errors
    /// The first invalid setting.
    pub fn validate(&self, dim: usize) -> Result<(), TimingError> {
        if dim == 0 {
            return Err(TimingError::ZeroDimension);
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(TimingError::InvalidAlpha(self.alpha));
        }
        let (min, max) = (self.tau_min, self.tau_max);
        if !(min > 0.0 && min <= max && max.is_finite()) {
            return Err(TimingError::InvalidTauBounds { min, max });
        }
        if let ColdStart::Constant { tau } = self.cold_start
            && !(tau.is_finite() && tau > 0.0)
        {
            return Err(TimingError::InvalidColdStart(tau));
        }
        if let Some(v) = &self.vmax {
            v.resolve("vmax", dim)?;
        }
        if let Some(a) = &self.amax {
            a.resolve("amax", dim)?;
        }
        self.nlp.validate()?;
        Ok(())
    }
}

/// The timing problem for a fixed number of segments `K` and dimension `d`, as an
/// [`nlp::Problem`]. Its data (start state and waypoints) is replaced by
/// [`TimingProblem::set_data`] before each solve. Most callers want [`TimingSolver`].
#[derive(Debug, Clone)]
pub struct TimingProblem {
    segments: usize,
    dim: usize,
    alpha: f64,
    tau_min: f64,
    tau_max: f64,
    /// `1/vmax_j`, empty without a velocity limit.
    inv_vmax: Vec<f64>,
    /// `vmax_j`, empty without a velocity limit.
    vmax: Vec<f64>,
    /// `1/amax_j`, empty without an acceleration limit.
    inv_amax: Vec<f64>,
    x0: Vec<f64>,
    v0: Vec<f64>,
    waypoints: Vec<f64>,
    zeros: Vec<f64>,
    /// `stops[k]`: waypoint `k` (0-based) is passed at rest, `v_{k+1} = 0` (its bounds are
    /// `[0, 0]`); the last waypoint always is.
    stops: Vec<bool>,
    /// The first waypoint as set (`x̂_1`, at `τ_1 = motion_at`), its velocity `w` and `τ̂`;
    /// `waypoints[..d]` holds it moved to the `τ_1` of the last evaluation.
    first: Vec<f64>,
    motion: Vec<f64>,
    motion_at: f64,
    /// First Hessian-structure entry of each segment; the `(τ_1, τ_2)` entry is the last.
    hess_base: Vec<usize>,
}

/// The data of one piece at a point `x`.
struct Piece<'a> {
    tau: f64,
    /// The first waypoint's velocity `w` on the first two pieces (empty on the others): it is
    /// the first piece's end and the second piece's start.
    moving: &'a [f64],
    /// The piece's rows depend on `τ_1` besides its own duration (the second piece).
    has_tau1: bool,
    p0: &'a [f64],
    p1: &'a [f64],
    vs: &'a [f64],
    ve: &'a [f64],
    has_vs: bool,
    has_ve: bool,
}

impl Piece<'_> {
    /// `(∂Δ_j/∂τ, ∂Δ_j/∂τ_1)` of `Δ = p1 − p0` through the moving first waypoint: `(w_j, 0)`
    /// on the first piece (its duration is `τ_1`), `(0, −w_j)` on the second, zero elsewhere.
    fn moving(&self, j: usize) -> (f64, f64) {
        let w = self.moving.get(j).copied().unwrap_or(0.0);
        if self.has_tau1 { (0.0, -w) } else { (w, 0.0) }
    }
}

/// Writes Jacobian entries in structure order: `τ`, then the start and end velocity entries
/// that are variables.
struct JacWriter<'a> {
    jac: &'a mut [f64],
    pos: usize,
}

impl JacWriter<'_> {
    /// One row: `∂/∂τ` (own duration), `∂/∂v_start`, `∂/∂v_end`, and `∂/∂τ_1` on the second
    /// piece.
    fn row(&mut self, piece: &Piece<'_>, d_tau: f64, d_vs: f64, d_ve: f64, d_tau1: f64) {
        self.jac[self.pos] = d_tau;
        self.pos += 1;
        if piece.has_vs {
            self.jac[self.pos] = d_vs;
            self.pos += 1;
        }
        if piece.has_ve {
            self.jac[self.pos] = d_ve;
            self.pos += 1;
        }
        if piece.has_tau1 {
            self.jac[self.pos] = d_tau1;
            self.pos += 1;
        }
    }
}

impl TimingProblem {
    /// A problem with `segments ≥ 1` pieces in `dim ≥ 1` dimensions; the data is zero until
    /// [`TimingProblem::set_data`].
    ///
    /// # Errors
    /// Invalid settings, or zero segments.
    pub fn new(segments: usize, dim: usize, settings: &TimingSettings) -> Result<Self, TimingError> {
        settings.validate(dim)?;
        if segments == 0 {
            return Err(TimingError::NoWaypoints);
        }
        let vmax = match &settings.vmax {
            Some(v) => v.resolve("vmax", dim)?,
            None => Vec::new(),
        };
        let inv_amax = match &settings.amax {
            Some(a) => a.resolve("amax", dim)?.iter().map(|a| 1.0 / a).collect(),
            None => Vec::new(),
        };
        let mut hess_base = Vec::with_capacity(segments);
        let mut next = 0;
        for k in 0..segments {
            hess_base.push(next);
            let vel_vars = usize::from(k > 0) + usize::from(k + 1 < segments);
            next += 1 + dim * vel_vars;
        }
        hess_base.push(next);
        Ok(Self {
            segments,
            dim,
            alpha: settings.alpha,
            tau_min: settings.tau_min,
            tau_max: settings.tau_max,
            inv_vmax: vmax.iter().map(|v| 1.0 / v).collect(),
            vmax,
            inv_amax,
            x0: vec![0.0; dim],
            v0: vec![0.0; dim],
            waypoints: vec![0.0; segments * dim],
            zeros: vec![0.0; dim],
            stops: vec![false; segments],
            first: vec![0.0; dim],
            motion: vec![0.0; dim],
            motion_at: 0.0,
            hess_base,
        })
    }

    /// Sets the start state and the waypoints (`K×d`, row-major).
    ///
    /// # Errors
    /// Wrong lengths or non-finite values; the data is then unchanged.
    pub fn set_data(&mut self, x0: &[f64], v0: &[f64], waypoints: &[f64]) -> Result<(), TimingError> {
        check_finite("x0", x0, self.dim)?;
        check_finite("v0", v0, self.dim)?;
        check_finite("waypoints", waypoints, self.segments * self.dim)?;
        self.x0.copy_from_slice(x0);
        self.v0.copy_from_slice(v0);
        self.waypoints.copy_from_slice(waypoints);
        self.first.copy_from_slice(&waypoints[..self.dim]);
        Ok(())
    }

    /// Makes the first waypoint move: it is where [`TimingProblem::set_data`] put it when its
    /// arrival is `tau_at` [s], and moves at `velocity` (length `d`, per second of a later
    /// arrival) — `x_1(τ_1) = x̂_1 + w (τ_1 − τ̂)`. `None` holds it fixed.
    ///
    /// # Errors
    /// A wrong length or a non-finite value; the motion is then unchanged.
    ///
    /// # Memory
    /// Allocation-free.
    pub fn set_motion(&mut self, velocity: Option<&[f64]>, tau_at: f64) -> Result<(), TimingError> {
        let d = self.dim;
        match velocity {
            Some(w) => {
                check_motion(w, tau_at, d)?;
                self.motion.copy_from_slice(w);
                self.motion_at = tau_at;
            }
            None => {
                self.motion.fill(0.0);
                self.motion_at = 0.0;
            }
        }
        Ok(())
    }

    /// Moves the first waypoint (`waypoints[..d]`) to where it is for the arrival `tau1`.
    fn place_first(&mut self, tau1: f64) {
        let shift = tau1 - self.motion_at;
        for j in 0..self.dim {
            self.waypoints[j] = self.first[j] + self.motion[j] * shift;
        }
    }

    /// Marks the waypoints passed at rest: waypoint `k` (0-based) stops if `stops[k]`; missing
    /// entries do not stop (the last waypoint always ends at rest).
    ///
    /// # Memory
    /// Allocation-free.
    pub fn set_stops(&mut self, stops: &[bool]) {
        self.stops.fill(false);
        let n = stops.len().min(self.segments);
        self.stops[..n].copy_from_slice(&stops[..n]);
    }

    /// Number of segments `K`.
    #[must_use]
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// Dimension `d`.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of variables `K + (K−1)d`.
    #[must_use]
    pub fn vars(&self) -> usize {
        self.segments + (self.segments - 1) * self.dim
    }

    /// The start position.
    #[must_use]
    pub fn x0(&self) -> &[f64] {
        &self.x0
    }

    /// The start velocity.
    #[must_use]
    pub fn v0(&self) -> &[f64] {
        &self.v0
    }

    /// The waypoints, `K×d` row-major: the first one where it is for the `τ_1` last
    /// evaluated (where it was set without a motion).
    #[must_use]
    pub fn waypoints(&self) -> &[f64] {
        &self.waypoints
    }

    fn rows_per_piece(&self) -> usize {
        2 * self.inv_vmax.len() + 4 * self.inv_amax.len()
    }

    /// Piece `k` at the point `x`.
    fn piece<'a>(&'a self, x: &'a [f64], k: usize) -> Piece<'a> {
        let (n_seg, d) = (self.segments, self.dim);
        let has_vs = k > 0;
        let has_ve = k + 1 < n_seg;
        let moving = if k < 2 { &self.motion[..] } else { &[] };
        Piece {
            tau: x[k],
            moving,
            has_tau1: k == 1,
            p0: if has_vs { &self.waypoints[(k - 1) * d..k * d] } else { &self.x0 },
            p1: &self.waypoints[k * d..(k + 1) * d],
            vs: if has_vs { &x[n_seg + (k - 1) * d..n_seg + k * d] } else { &self.v0 },
            ve: if has_ve { &x[n_seg + k * d..n_seg + (k + 1) * d] } else { &self.zeros },
            has_vs,
            has_ve,
        }
    }

    /// The objective `Σ τ_k + α Σ ψ_k` at `x` (NaN or ∞ if a `τ` is not positive).
    #[must_use]
    pub fn objective(&self, x: &[f64]) -> f64 {
        let d = self.dim;
        // The first waypoint where it is for x's τ_1 (`waypoints[..d]` holds it for the τ_1
        // last evaluated).
        let shift = x.first().map_or(0.0, |t1| t1 - self.motion_at);
        let first = |j: usize| self.first[j] + self.motion[j] * shift;
        (0..self.segments)
            .map(|k| {
                let p = self.piece(x, k);
                let (mut dd, mut vv) = (0.0, 0.0);
                for j in 0..d {
                    let p0 = if k == 1 { first(j) } else { p.p0[j] };
                    let p1 = if k == 0 { first(j) } else { p.p1[j] };
                    let dj = (p1 - p0) - 0.5 * p.tau * (p.vs[j] + p.ve[j]);
                    let vj = p.ve[j] - p.vs[j];
                    dd += dj * dj;
                    vv += vj * vj;
                }
                p.tau + self.alpha * (12.0 * dd / (p.tau * p.tau * p.tau) + vv / p.tau)
            })
            .sum()
    }

    /// Writes the cold-start point of `cold` into `x` (length [`TimingProblem::vars`]).
    ///
    /// # Errors
    /// A wrong length of `x`.
    pub fn initial_guess(&self, cold: ColdStart, x: &mut [f64]) -> Result<(), TimingError> {
        if x.len() != self.vars() {
            return Err(TimingError::WrongLength { what: "x", expected: self.vars(), got: x.len() });
        }
        let (taus, vels) = x.split_at_mut(self.segments);
        vels.fill(0.0);
        let d = self.dim;
        for (k, tau) in taus.iter_mut().enumerate() {
            let p0 = if k == 0 { &self.x0[..] } else { &self.waypoints[(k - 1) * d..k * d] };
            let p1 = &self.waypoints[k * d..(k + 1) * d];
            let t = match cold {
                ColdStart::Constant { tau } => tau,
                ColdStart::RestToRest => {
                    let mut dist2 = 0.0;
                    let mut t: f64 = 0.0;
                    for j in 0..d {
                        let delta = (p1[j] - p0[j]).abs();
                        dist2 += delta * delta;
                        if let Some(inv_v) = self.inv_vmax.get(j) {
                            t = t.max(3.0 * delta * inv_v);
                        }
                        if let Some(inv_a) = self.inv_amax.get(j) {
                            t = t.max((6.0 * delta * inv_a).sqrt());
                        }
                    }
                    t.max((36.0 * self.alpha * dist2).sqrt().sqrt())
                }
            };
            *tau = t.max(self.tau_min).min(self.tau_max);
        }
        Ok(())
    }
}

impl Problem for TimingProblem {
    fn dims(&self) -> Dims {
        Dims {
            vars: self.vars(),
            residuals: 2 * self.segments * self.dim,
            equalities: 0,
            inequalities: self.segments * self.rows_per_piece(),
        }
    }

    fn jacobian_structure(&self) -> Vec<(usize, usize)> {
        let (n_seg, d) = (self.segments, self.dim);
        let mut out = Vec::new();
        let push_row = |out: &mut Vec<(usize, usize)>, row: usize, k: usize, j: usize| {
            out.push((row, k));
            if k > 0 {
                out.push((row, n_seg + (k - 1) * d + j));
            }
            if k + 1 < n_seg {
                out.push((row, n_seg + k * d + j));
            }
            if k == 1 {
                // Through the moving first waypoint.
                out.push((row, 0));
            }
        };
        for k in 0..n_seg {
            for j in 0..d {
                push_row(&mut out, 2 * (k * d + j), k, j);
                push_row(&mut out, 2 * (k * d + j) + 1, k, j);
            }
        }
        let mut row = 2 * n_seg * d;
        for k in 0..n_seg {
            // 2 velocity rows per dimension, then 4 acceleration rows per dimension.
            for (count, enabled) in [(2, !self.inv_vmax.is_empty()), (4, !self.inv_amax.is_empty())] {
                if !enabled {
                    continue;
                }
                for j in 0..d {
                    for _ in 0..count {
                        push_row(&mut out, row, k, j);
                        row += 1;
                    }
                }
            }
        }
        out
    }

    fn hessian_structure(&self) -> Vec<(usize, usize)> {
        let (n_seg, d) = (self.segments, self.dim);
        let mut out = Vec::new();
        for k in 0..n_seg {
            out.push((k, k));
            for j in 0..d {
                if k > 0 {
                    out.push((k, n_seg + (k - 1) * d + j));
                }
                if k + 1 < n_seg {
                    out.push((k, n_seg + k * d + j));
                }
            }
        }
        if n_seg > 1 {
            out.push((0, 1));
        }
        out
    }

    fn linear_cost(&self, c: &mut [f64]) {
        let (taus, vels) = c.split_at_mut(self.segments);
        taus.fill(1.0);
        vels.fill(0.0);
    }

    fn bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        let n_seg = self.segments;
        lower[..n_seg].fill(self.tau_min);
        upper[..n_seg].fill(self.tau_max);
        for (i, (lo, hi)) in lower[n_seg..].iter_mut().zip(&mut upper[n_seg..]).enumerate() {
            let v = if self.stops[i / self.dim] {
                0.0
            } else {
                self.vmax.get(i % self.dim).copied().unwrap_or(f64::INFINITY)
            };
            (*lo, *hi) = (-v, v);
        }
    }

    fn eval(&mut self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) -> Result<(), EvalError> {
        if x[..self.segments].iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(EvalError("a duration is not finite and positive"));
        }
        self.place_first(x[0]);
        let d = self.dim;
        let a = (12.0 * self.alpha).sqrt();
        let b = self.alpha.sqrt();
        let mut w = JacWriter { jac: jacobian, pos: 0 };
        for k in 0..self.segments {
            let p = self.piece(x, k);
            let ti = 1.0 / p.tau;
            let t12 = ti.sqrt();
            let t32 = ti * t12;
            let t52 = t32 * ti;
            for j in 0..d {
                let s = p.vs[j] + p.ve[j];
                let dd = (p.p1[j] - p.p0[j]) - 0.5 * p.tau * s;
                let vv = p.ve[j] - p.vs[j];
                let (own, tau1) = p.moving(j);
                let row = 2 * (k * d + j);
                values[row] = a * t32 * dd;
                let dv = -0.5 * a * t12;
                w.row(&p, a * (-1.5 * t52 * dd + t32 * (own - 0.5 * s)), dv, dv, a * t32 * tau1);
                values[row + 1] = b * t12 * vv;
                w.row(&p, -0.5 * b * t32 * vv, -b * t12, b * t12, 0.0);
            }
        }
        let mut row = 2 * self.segments * d;
        for k in 0..self.segments {
            let p = self.piece(x, k);
            let ti = 1.0 / p.tau;
            for (j, &c) in self.inv_vmax.iter().enumerate() {
                let delta = p.p1[j] - p.p0[j];
                let (own, tau1) = p.moving(j);
                let mid = 3.0 * delta * ti - p.vs[j] - p.ve[j];
                let d_tau = -3.0 * delta * ti * ti + 3.0 * own * ti;
                for sign in [1.0, -1.0] {
                    values[row] = sign * c * mid - 1.0;
                    w.row(&p, sign * c * d_tau, -sign * c, -sign * c, sign * c * 3.0 * tau1 * ti);
                    row += 1;
                }
            }
            for (j, &c) in self.inv_amax.iter().enumerate() {
                let delta = p.p1[j] - p.p0[j];
                let (own, tau1) = p.moving(j);
                let (vs, ve) = (p.vs[j], p.ve[j]);
                let ti2 = ti * ti;
                let acc0 = 6.0 * delta * ti2 - (4.0 * vs + 2.0 * ve) * ti;
                let acc0_tau = -12.0 * delta * ti2 * ti + (4.0 * vs + 2.0 * ve) * ti2 + 6.0 * own * ti2;
                let acc1 = -6.0 * delta * ti2 + (2.0 * vs + 4.0 * ve) * ti;
                let acc1_tau = 12.0 * delta * ti2 * ti - (2.0 * vs + 4.0 * ve) * ti2 - 6.0 * own * ti2;
                for (acc, acc_tau, acc_vs, acc_ve, acc_tau1) in [
                    (acc0, acc0_tau, -4.0 * ti, -2.0 * ti, 6.0 * tau1 * ti2),
                    (acc1, acc1_tau, 2.0 * ti, 4.0 * ti, -6.0 * tau1 * ti2),
                ] {
                    for sign in [1.0, -1.0] {
                        let sc = sign * c;
                        values[row] = sc * acc - 1.0;
                        w.row(&p, sc * acc_tau, sc * acc_vs, sc * acc_ve, sc * acc_tau1);
                        row += 1;
                    }
                }
            }
        }
        Ok(())
    }

    fn add_hessian(&mut self, x: &[f64], weights: &[f64], hessian: &mut [f64]) -> Result<(), EvalError> {
        if x[..self.segments].iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(EvalError("a duration is not finite and positive"));
        }
        self.place_first(x[0]);
        let d = self.dim;
        // The (τ_1, τ_2) entry, from the second piece's rows through the moving first waypoint.
        let mut tau1_tau2 = 0.0;
        let a = (12.0 * self.alpha).sqrt();
        let b = self.alpha.sqrt();
        let per_piece = self.rows_per_piece();
        let ineq_base = 2 * self.segments * d;
        for k in 0..self.segments {
            let p = self.piece(x, k);
            let ti = 1.0 / p.tau;
            let t12 = ti.sqrt();
            let t32 = ti * t12;
            let t52 = t32 * ti;
            let t72 = t52 * ti;
            // Hessian entries of this piece: ττ, then per dimension (τ, v_start), (τ, v_end).
            let base = self.hess_base[k];
            let n_vel = usize::from(p.has_vs) + usize::from(p.has_ve);
            let mut tau_tau = 0.0;
            let add_cross = |hessian: &mut [f64], j: usize, start: f64, end: f64| {
                let mut at = base + 1 + j * n_vel;
                if p.has_vs {
                    hessian[at] += start;
                    at += 1;
                }
                if p.has_ve {
                    hessian[at] += end;
                }
            };
            for j in 0..d {
                let s = p.vs[j] + p.ve[j];
                let dd = (p.p1[j] - p.p0[j]) - 0.5 * p.tau * s;
                let vv = p.ve[j] - p.vs[j];
                let (own, tau1) = p.moving(j);
                let row = 2 * (k * d + j);
                let (w_d, w_v) = (weights[row], weights[row + 1]);
                // √(12α) τ^(−3/2) D with ∂D/∂τ = own − s/2: ∂ττ = a(15/4 τ^(−7/2) D
                // − 3 τ^(−5/2) ∂D/∂τ), ∂τv = a/4 τ^(−3/2); and ∂τ∂τ_1 = −3a/2 τ^(−5/2) ∂Δ/∂τ_1.
                tau_tau += w_d * a * (3.75 * t72 * dd + 1.5 * t52 * s - 3.0 * t52 * own);
                tau1_tau2 -= w_d * 1.5 * a * t52 * tau1;
                let cross_d = w_d * 0.25 * a * t32;
                // √α τ^(−1/2) V: ∂ττ = 3b/4 τ^(−5/2) V, ∂τv_start = b/2 τ^(−3/2) = −∂τv_end.
                tau_tau += w_v * 0.75 * b * t52 * vv;
                let cross_v = w_v * 0.5 * b * t32;
                add_cross(hessian, j, cross_d + cross_v, cross_d - cross_v);
            }
            let mut row = ineq_base + k * per_piece;
            for (j, &c) in self.inv_vmax.iter().enumerate() {
                let delta = p.p1[j] - p.p0[j];
                let (own, tau1) = p.moving(j);
                let sigma = (weights[row] - weights[row + 1]) * c;
                // ∂²(3Δ/τ)/∂τ² = 6Δ/τ³ − 6 ∂Δ/∂τ /τ², ∂²(3Δ/τ)/∂τ∂τ_1 = −3 ∂Δ/∂τ_1 /τ².
                tau_tau += sigma * (6.0 * delta * ti * ti * ti - 6.0 * own * ti * ti);
                tau1_tau2 -= sigma * 3.0 * tau1 * ti * ti;
                row += 2;
            }
            for (j, &c) in self.inv_amax.iter().enumerate() {
                let delta = p.p1[j] - p.p0[j];
                let (own, tau1) = p.moving(j);
                let (vs, ve) = (p.vs[j], p.ve[j]);
                let s0 = (weights[row] - weights[row + 1]) * c;
                let s1 = (weights[row + 2] - weights[row + 3]) * c;
                let (ti2, ti3, ti4) = (ti * ti, ti * ti * ti, ti * ti * ti * ti);
                // ±6Δ/τ²: ∂ττ = ±(36Δ/τ⁴ − 24 ∂Δ/∂τ /τ³), ∂τ∂τ_1 = ∓12 ∂Δ/∂τ_1 /τ³.
                tau_tau += s0 * (36.0 * delta * ti4 - 24.0 * own * ti3 - 2.0 * (4.0 * vs + 2.0 * ve) * ti3);
                tau_tau += s1 * (-36.0 * delta * ti4 + 24.0 * own * ti3 + 2.0 * (2.0 * vs + 4.0 * ve) * ti3);
                tau1_tau2 += (s1 - s0) * 12.0 * tau1 * ti3;
                add_cross(hessian, j, s0 * 4.0 * ti2 - s1 * 2.0 * ti2, s0 * 2.0 * ti2 - s1 * 4.0 * ti2);
                row += 4;
            }
            hessian[base] += tau_tau;
        }
        if self.segments > 1 {
            hessian[self.hess_base[self.segments]] += tau1_tau2;
        }
        Ok(())
    }
}

/// The built stage for `k` segments.
fn stage_mut(stages: &mut [Option<Box<Stage>>], k: usize) -> Result<&mut Stage, TimingError> {
    stages
        .get_mut(k)
        .and_then(|s| s.as_deref_mut())
        .ok_or(TimingError::Nlp(NlpError::Internal("timing stage not built")))
}

/// One cached problem and solver for a number of segments.
#[derive(Debug)]
struct Stage {
    problem: TimingProblem,
    solver: Solver,
    x: Vec<f64>,
}

/// The timing problem as an MPC component: built once for a dimension, re-solved every
/// control cycle with a new start state and waypoints, warm-started from the previous
/// solution. Problems and solvers are cached per number of segments `K`, so `K` may shrink
/// as phases complete without rebuilding.
///
/// # Example
/// ```
/// use secmpc_runtime::problems::timing::{TimingSettings, TimingSolver};
///
/// let mut timing = TimingSolver::new(1, TimingSettings { alpha: 0.25, ..Default::default() })?;
/// let stats = timing.solve(&[1.0], &[0.0], &[0.0])?; // from x = 1 at rest to the waypoint 0
/// assert_eq!(stats.status, secmpc_runtime::nlp::Status::Converged);
/// assert!((timing.tau()[0] - 3f64.sqrt()).abs() < 1e-8); // τ* = (36 α d²)^(1/4)
/// timing.shift_time(0.03); // 30 ms later: warm start for the next cycle
/// # Ok::<(), secmpc_runtime::problems::timing::TimingError>(())
/// ```
///
/// # Memory
/// After [`TimingSolver::prepare`] (or a first solve) for the largest `K`, [`solve`], the
/// time shift and [`drop_first_segment`] allocate nothing.
///
/// [`solve`]: TimingSolver::solve
/// [`drop_first_segment`]: TimingSolver::drop_first_segment
#[derive(Debug)]
pub struct TimingSolver {
    dim: usize,
    settings: TimingSettings,
    /// `stages[K]`, built on first use.
    stages: Vec<Option<Box<Stage>>>,
    /// The stored result / warm start: `segments` durations and `(segments−1)·dim`
    /// velocities (`segments = 0`: none).
    tau: Vec<f64>,
    velocities: Vec<f64>,
    segments: usize,
    /// How far the first segment's time left lies below its stored duration, which
    /// [`TimingSolver::shift_time`] keeps at `tau_min` or more for the warm start [s]: the time
    /// left is `τ_1 − first_overrun` ([`TimingSolver::first_remaining`]).
    first_overrun: f64,
    /// Whether the next solve with `segments` waypoints starts from the stored result.
    warm: bool,
    /// `K` of the stage the last solve used (0: none).
    last_stage: usize,
    stats: Option<SolveStats>,
    spline: CubicSpline,
    /// The waypoints passed at rest in later solves (see [`TimingSolver::set_stops`]).
    stops: Vec<bool>,
    /// The first waypoint's velocity and the arrival it is set for, in later solves (see
    /// [`TimingSolver::set_motion`]); `None`: fixed.
    motion: Vec<f64>,
    motion_at: Option<f64>,
}

impl TimingSolver {
    /// A solver for configurations of dimension `dim`.
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(dim: usize, settings: TimingSettings) -> Result<Self, TimingError> {
        settings.validate(dim)?;
        Ok(Self {
            dim,
            settings,
            stages: Vec::new(),
            tau: Vec::new(),
            velocities: Vec::new(),
            segments: 0,
            first_overrun: 0.0,
            warm: false,
            last_stage: 0,
            stats: None,
            spline: CubicSpline::new(dim),
            stops: Vec::new(),
            motion: vec![0.0; dim],
            motion_at: None,
        })
    }

    /// Builds the problems and solvers for `1..=max_segments` segments and reserves every
    /// buffer, so that later solves with up to `max_segments` waypoints never allocate.
    ///
    /// # Errors
    /// As [`TimingProblem::new`] and [`Solver::new`].
    pub fn prepare(&mut self, max_segments: usize) -> Result<(), TimingError> {
        for k in 1..=max_segments {
            self.ensure_stage(k)?;
        }
        Ok(())
    }

    /// Builds the stage for `k ≥ 1` segments if missing, and reserves the solution buffers.
    fn ensure_stage(&mut self, k: usize) -> Result<(), TimingError> {
        if self.stages.len() <= k {
            self.stages.resize_with(k + 1, || None);
            self.tau.reserve(k.saturating_sub(self.tau.len()));
            self.velocities.reserve((k * self.dim).saturating_sub(self.velocities.len()));
            self.spline.reserve(k);
            self.stops.reserve(k.saturating_sub(self.stops.len()));
        }
        if self.stages[k].is_none() {
            let problem = TimingProblem::new(k, self.dim, &self.settings)?;
            let solver = Solver::new(&problem, self.settings.nlp.clone())?;
            let x = vec![0.0; problem.vars()];
            self.stages[k] = Some(Box::new(Stage { problem, solver, x }));
        }
        Ok(())
    }

    /// Solves for the start `(x0, v0)` (length `dim` each) and the waypoints (`K×dim`,
    /// row-major), warm-started from the stored result if it has `K` segments, else from
    /// the [`ColdStart`] (with zero multipliers). The result is stored (see
    /// [`TimingSolver::tau`], [`TimingSolver::velocities`], [`TimingSolver::spline`]) whatever
    /// the status; after an [`Status::Infeasible`] or [`Status::NumericalFailure`] solve the
    /// next one is cold.
    ///
    /// # Errors
    /// Wrong lengths, non-finite input, no waypoints. A non-converged solve is a status.
    ///
    /// # Memory
    /// Allocation-free once the stage for `K` exists (see [`TimingSolver::prepare`]).
    pub fn solve(&mut self, x0: &[f64], v0: &[f64], waypoints: &[f64]) -> Result<SolveStats, TimingError> {
        let d = self.dim;
        if waypoints.is_empty() {
            return Err(TimingError::NoWaypoints);
        }
        if !waypoints.len().is_multiple_of(d) {
            return Err(TimingError::WrongLength {
                what: "waypoints",
                expected: waypoints.len().div_ceil(d) * d,
                got: waypoints.len(),
            });
        }
        let k = waypoints.len() / d;
        let warm = self.warm && self.segments == k;
        let cold_start = self.settings.cold_start;
        self.ensure_stage(k)?;
        let stage = stage_mut(&mut self.stages, k)?;
        stage.problem.set_data(x0, v0, waypoints)?;
        stage.problem.set_stops(&self.stops);
        match self.motion_at {
            Some(at) => stage.problem.set_motion(Some(&self.motion), at)?,
            None => stage.problem.set_motion(None, 0.0)?,
        }
        if warm {
            stage.x[..k].copy_from_slice(&self.tau);
            stage.x[k..].copy_from_slice(&self.velocities);
        } else {
            stage.problem.initial_guess(cold_start, &mut stage.x)?;
            stage.solver.reset_multipliers();
        }
        let stats = stage.solver.solve(&mut stage.problem, &mut stage.x)?;
        stage.problem.place_first(stage.x[0]);
        let Stage { problem, x, .. } = &*stage;
        self.spline.set_to_rest(problem.x0(), problem.v0(), &x[..k], problem.waypoints(), &x[k..])?;
        self.tau.clear();
        self.tau.extend_from_slice(&x[..k]);
        self.velocities.clear();
        self.velocities.extend_from_slice(&x[k..]);
        self.segments = k;
        self.first_overrun = 0.0;
        self.warm = !matches!(stats.status, Status::Infeasible | Status::NumericalFailure);
        self.last_stage = k;
        self.stats = Some(stats);
        Ok(stats)
    }

    /// Sets the waypoints that later solves pass at rest: waypoint `k` (0-based, in the order
    /// given to [`TimingSolver::solve`]) has velocity 0 if `stops[k]`; missing entries do not
    /// stop, and the last waypoint always ends at rest. A stop splits the problem into
    /// independent plans before and after the waypoint: the piece into it ends at rest, and
    /// follows the chord from the waypoint before when that one stops too (a straight line in
    /// configuration space).
    ///
    /// # Memory
    /// Allocation-free once [`TimingSolver::prepare`] has run for the largest `K`.
    pub fn set_stops(&mut self, stops: &[bool]) {
        self.stops.clear();
        self.stops.extend_from_slice(stops);
    }

    /// Makes the first waypoint of later solves move (a waypoint on a moving target): the
    /// waypoint given to [`TimingSolver::solve`] is where it is for the arrival `tau_at` [s],
    /// and it moves at `velocity` (length `dim`) per second of a later arrival (see
    /// [`TimingProblem::set_motion`]); the spline passes it where the solution arrives.
    /// `None` holds it fixed.
    ///
    /// # Errors
    /// A wrong length or a non-finite value; the motion is then unchanged.
    ///
    /// # Memory
    /// Allocation-free.
    pub fn set_motion(&mut self, velocity: Option<&[f64]>, tau_at: f64) -> Result<(), TimingError> {
        match velocity {
            Some(w) => {
                check_motion(w, tau_at, self.dim)?;
                self.motion.copy_from_slice(w);
                self.motion_at = Some(tau_at);
            }
            None => self.motion_at = None,
        }
        Ok(())
    }

    /// Sets the wall-time budget of every later solve (`None`: iteration limits only); a solve
    /// that runs out returns its best iterate with [`Status::OutOfTime`].
    ///
    /// # Memory
    /// Allocation-free.
    pub fn set_time_budget(&mut self, budget: Option<std::time::Duration>) {
        if self.settings.nlp.time_budget == budget {
            return;
        }
        self.settings.nlp.time_budget = budget;
        for stage in self.stages.iter_mut().flatten() {
            let iterations = stage.solver.settings().max_iterations;
            stage.solver.set_limits(iterations, budget);
        }
    }

    /// Advances time by `delta` [s]: the first segment's time left falls by `delta`, and its
    /// stored duration, the warm start, is that time left kept at `tau_min` or more. Returns
    /// the time left ([`TimingSolver::first_remaining`]; ≤ 0 means the first waypoint is due),
    /// or `None` without a stored result. The time left is not clamped: however short the
    /// steps, an unchanged timing falls due `τ_1` after it was solved.
    pub fn shift_time(&mut self, delta: f64) -> Option<f64> {
        if self.segments == 0 {
            return None;
        }
        let first = self.tau.first_mut()?;
        let remaining = *first - self.first_overrun - delta;
        *first = remaining.max(self.settings.tau_min);
        self.first_overrun = *first - remaining;
        Some(remaining)
    }

    /// The time left until the first waypoint of the stored solution [s]: `τ_1`, less the
    /// time shifted past it (negative once it is overdue); `None` without a stored result.
    #[must_use]
    pub fn first_remaining(&self) -> Option<f64> {
        self.tau().first().map(|tau| tau - self.first_overrun)
    }

    /// Drops the first segment of the stored solution (its waypoint was reached), so that
    /// the next solve with the remaining `K − 1` waypoints is warm-started, including the
    /// multipliers of the remaining limit constraints.
    ///
    /// # Errors
    /// [`TimingError::NoSolution`] without a stored solution; errors from building the
    /// stage for `K − 1` segments.
    pub fn drop_first_segment(&mut self) -> Result<(), TimingError> {
        let k = self.segments;
        if k == 0 {
            return Err(TimingError::NoSolution);
        }
        self.tau.remove(0);
        self.velocities.drain(..self.dim.min(self.velocities.len()));
        self.segments = k - 1;
        self.first_overrun = 0.0;
        if k > 1 {
            // Limit rows are ordered by piece: the multipliers of pieces 2..K move down.
            self.ensure_stage(k - 1)?;
            if let [.., Some(shorter), Some(longer)] = &mut self.stages[..=k] {
                let skip = longer.problem.rows_per_piece();
                shorter.solver.set_multipliers(&longer.solver.multipliers()[skip..])?;
            }
        }
        Ok(())
    }

    /// Appends a segment of duration `tau` [s] to the stored solution, as the warm start of the
    /// next solve with one more waypoint: the old last waypoint, passed at rest so far, gets
    /// the interior velocity 0. The first waypoint's time left is kept.
    ///
    /// # Errors
    /// [`TimingError::NoSolution`] without a stored solution; a non-positive or non-finite
    /// `tau`.
    pub fn append_segment(&mut self, tau: f64) -> Result<(), TimingError> {
        let k = self.segments;
        if k == 0 {
            return Err(TimingError::NoSolution);
        }
        if !(tau > 0.0 && tau.is_finite()) {
            return Err(TimingError::InvalidDuration { index: k, value: tau });
        }
        self.tau.truncate(k);
        self.tau.push(tau);
        self.velocities.truncate((k - 1) * self.dim);
        self.velocities.extend(std::iter::repeat_n(0.0, self.dim));
        self.segments = k + 1;
        self.warm = true;
        Ok(())
    }

    /// Replaces the stored solution / warm start: `tau` (`K`) and the interior velocities
    /// (`(K−1)×dim`).
    ///
    /// # Errors
    /// Wrong lengths, non-finite values, or a non-positive duration.
    pub fn set_warm_start(&mut self, tau: &[f64], velocities: &[f64]) -> Result<(), TimingError> {
        let k = tau.len();
        if k == 0 {
            return Err(TimingError::NoWaypoints);
        }
        check_finite("tau", tau, k)?;
        if let Some(index) = tau.iter().position(|t| *t <= 0.0) {
            return Err(TimingError::InvalidDuration { index, value: tau[index] });
        }
        check_finite("velocities", velocities, (k - 1) * self.dim)?;
        self.tau.clear();
        self.tau.extend_from_slice(tau);
        self.velocities.clear();
        self.velocities.extend_from_slice(velocities);
        self.segments = k;
        self.first_overrun = 0.0;
        self.warm = true;
        Ok(())
    }

    /// Makes the next solve a cold start (the stored result stays readable).
    pub fn reset(&mut self) {
        self.warm = false;
    }

    /// The dimension.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &TimingSettings {
        &self.settings
    }

    /// Number of segments of the stored result (0: none).
    #[must_use]
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// The stored durations `τ_1..τ_K` [s]: the last result (whatever its status), a warm
    /// start set by [`TimingSolver::set_warm_start`], or their time-shifted versions.
    #[must_use]
    pub fn tau(&self) -> &[f64] {
        &self.tau[..self.segments.min(self.tau.len())]
    }

    /// The stored interior velocities `v_1..v_{K−1}` (`(K−1)×dim`, row-major); `v_K = 0`.
    #[must_use]
    pub fn velocities(&self) -> &[f64] {
        &self.velocities[..self.segments.saturating_sub(1) * self.dim]
    }

    /// The first segment of the stored solution whose duration sits on the upper bound
    /// `tau_max` (within 10⁻⁶ relative): its optimum is longer than the cap allows, so the
    /// solution is the best *capped* timing, not the timing optimum.
    #[must_use]
    pub fn capped_segment(&self) -> Option<usize> {
        let cap = self.settings.tau_max * (1.0 - 1e-6);
        self.tau().iter().position(|&t| t >= cap)
    }

    /// `Σ τ_k` of the stored solution [s].
    #[must_use]
    pub fn total_time(&self) -> f64 {
        self.tau().iter().sum()
    }

    /// Statistics of the last solve.
    #[must_use]
    pub fn stats(&self) -> Option<SolveStats> {
        self.stats
    }

    /// The spline of the last solve (start state, waypoints, durations and velocities as
    /// they were when it returned; unaffected by [`TimingSolver::shift_time`]).
    #[must_use]
    pub fn spline(&self) -> &CubicSpline {
        &self.spline
    }

    /// The objective `Σ τ + α Σ ψ` of the last solve's result (`None` before any solve).
    #[must_use]
    pub fn objective(&self) -> Option<f64> {
        let stage = self.stages.get(self.last_stage)?.as_deref()?;
        Some(stage.problem.objective(&stage.x))
    }

    /// The solver of the stage for `k` segments, if built (to read multipliers or settings).
    #[must_use]
    pub fn nlp_solver(&self, k: usize) -> Option<&Solver> {
        Some(&self.stages.get(k)?.as_deref()?.solver)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random instance; with `moving`, its first waypoint moves at a random velocity.
    fn problem(k: usize, d: usize, limits: bool, seed: u64, moving: bool) -> (TimingProblem, Vec<f64>) {
        let mut state = seed;
        let mut next = || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let settings = TimingSettings {
            alpha: 0.7,
            vmax: limits.then_some(Limit::Uniform(0.8)),
            amax: limits.then(|| Limit::PerDimension((0..d).map(|j| 1.0 + j as f64).collect())),
            ..Default::default()
        };
        let mut p = TimingProblem::new(k, d, &settings).expect("valid");
        let x0: Vec<f64> = (0..d).map(|_| next()).collect();
        let v0: Vec<f64> = (0..d).map(|_| next()).collect();
        let w: Vec<f64> = (0..k * d).map(|_| next()).collect();
        p.set_data(&x0, &v0, &w).expect("valid");
        if moving {
            let velocity: Vec<f64> = (0..d).map(|_| next()).collect();
            p.set_motion(Some(&velocity), 0.8).expect("valid");
        }
        let mut x: Vec<f64> = (0..p.vars()).map(|_| next()).collect();
        for t in &mut x[..k] {
            *t = 0.6 + 0.5 * *t;
        }
        (p, x)
    }

    fn eval(p: &mut TimingProblem, x: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let dims = p.dims();
        let mut values = vec![0.0; dims.rows()];
        let mut jac = vec![0.0; p.jacobian_structure().len()];
        p.eval(x, &mut values, &mut jac).expect("eval");
        (values, jac)
    }

    #[test]
    fn jacobian_matches_central_differences() {
        for (k, d, limits, moving) in
            [(1, 1, false, false), (3, 2, true, false), (4, 3, true, false), (1, 2, true, true), (3, 2, true, true)]
        {
            let (mut p, x) = problem(k, d, limits, 11 + k as u64, moving);
            let structure = p.jacobian_structure();
            let (_, jac) = eval(&mut p, &x);
            let h = 1e-6;
            for (e, &(row, col)) in structure.iter().enumerate() {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[col] += h;
                xm[col] -= h;
                let fd = (eval(&mut p, &xp).0[row] - eval(&mut p, &xm).0[row]) / (2.0 * h);
                assert!((fd - jac[e]).abs() < 1e-6 * (1.0 + fd.abs()), "entry ({row},{col}): {fd} vs {}", jac[e]);
            }
            // Every nonzero derivative is in the structure.
            for col in 0..x.len() {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[col] += h;
                xm[col] -= h;
                let (vp, vm) = (eval(&mut p, &xp).0, eval(&mut p, &xm).0);
                for row in 0..vp.len() {
                    if (vp[row] - vm[row]).abs() > 1e-12 {
                        assert!(structure.contains(&(row, col)), "missing ({row},{col})");
                    }
                }
            }
        }
    }

    #[test]
    fn second_order_terms_match_finite_differences_of_the_row_gradients() {
        for (k, d, limits, moving) in
            [(1, 2, false, false), (3, 2, true, false), (4, 1, true, false), (1, 2, true, true), (3, 2, true, true)]
        {
            let (mut p, x) = problem(k, d, limits, 5 + k as u64, moving);
            let rows = p.dims().rows();
            let structure = p.jacobian_structure();
            let hs = p.hessian_structure();
            let weights: Vec<f64> = (0..rows).map(|r| ((r * 7 % 5) as f64 - 2.0) * 0.3).collect();
            let mut hess = vec![0.0; hs.len()];
            p.add_hessian(&x, &weights, &mut hess).expect("hessian");
            // Σ w_k ∇f_k at x ± h e_a, differenced: column a of Σ w_k ∇²f_k.
            let grad = |p: &mut TimingProblem, x: &[f64]| {
                let (_, jac) = eval(p, x);
                let mut g = vec![0.0; x.len()];
                for (e, &(row, col)) in structure.iter().enumerate() {
                    g[col] += weights[row] * jac[e];
                }
                g
            };
            let h = 1e-6;
            let n = x.len();
            let mut fd = vec![0.0; n * n];
            for a in 0..n {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[a] += h;
                xm[a] -= h;
                let (gp, gm) = (grad(&mut p, &xp), grad(&mut p, &xm));
                for b in 0..n {
                    fd[a * n + b] = (gp[b] - gm[b]) / (2.0 * h);
                }
            }
            let mut dense = vec![0.0; n * n];
            for (&(a, b), &v) in hs.iter().zip(&hess) {
                dense[a * n + b] += v;
                if a != b {
                    dense[b * n + a] += v;
                }
            }
            for i in 0..n * n {
                assert!(
                    (fd[i] - dense[i]).abs() < 1e-5 * (1.0 + fd[i].abs()),
                    "entry {i}: fd {} vs {}",
                    fd[i],
                    dense[i]
                );
            }
        }
    }

    /// Second differences of a scalar function of `y` at `y`, entry `(i, j)`.
    fn second_difference(f: &dyn Fn(&[f64]) -> f64, y: &[f64], i: usize, j: usize, h: f64) -> f64 {
        let shifted = |si: f64, sj: f64| {
            let mut z = y.to_vec();
            z[i] += si * h;
            z[j] += sj * h;
            f(&z)
        };
        (shifted(1.0, 1.0) - shifted(1.0, -1.0) - shifted(-1.0, 1.0) + shifted(-1.0, -1.0)) / (4.0 * h * h)
    }

    /// The closed forms of the module docs against second differences of `ψ` itself, in
    /// `y = (τ, v0 (2), v1 (2))` for fixed `x0`, `x1`.
    #[test]
    fn closed_form_second_derivatives_of_psi() {
        let (x0, x1) = ([0.3, -0.2], [1.0, 0.4]);
        let y = [0.9, 0.5, 0.1, -0.3, 0.7];
        let f = |y: &[f64]| psi(&x0, &y[1..3], &x1, &y[3..5], y[0]);
        let tau = y[0];
        let s = [y[1] + y[3], y[2] + y[4]];
        let dv = [x1[0] - x0[0] - 0.5 * tau * s[0], x1[1] - x0[1] - 0.5 * tau * s[1]];
        let vv = [y[3] - y[1], y[4] - y[2]];
        let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
        let tt = 6.0 * dot(s, s) / tau.powi(3)
            + 72.0 * dot(dv, s) / tau.powi(4)
            + 144.0 * dot(dv, dv) / tau.powi(5)
            + 2.0 * dot(vv, vv) / tau.powi(3);
        let h = 1e-4;
        assert!((second_difference(&f, &y, 0, 0, h) - tt).abs() < 1e-5 * tt.abs());
        for j in 0..2 {
            assert!((second_difference(&f, &y, 1 + j, 1 + j, h) - 8.0 / tau).abs() < 1e-5);
            assert!((second_difference(&f, &y, 3 + j, 3 + j, h) - 8.0 / tau).abs() < 1e-5);
            assert!((second_difference(&f, &y, 1 + j, 3 + j, h) - 4.0 / tau).abs() < 1e-5);
        }
        // Different dimensions do not couple.
        assert!(second_difference(&f, &y, 1, 4, h).abs() < 1e-6);
    }

    /// `2JᵀJ + Σ 2r ∇²r` from the problem equals the Hessian of its objective by second
    /// differences, so the solver's exact Newton matrix is the true Hessian.
    #[test]
    fn gauss_newton_plus_second_order_terms_is_the_objective_hessian() {
        for (k, d, moving) in [(1, 1, false), (2, 2, false), (3, 1, false), (1, 1, true), (2, 2, true), (3, 1, true)] {
            let (mut p, x) = problem(k, d, false, 21 + k as u64, moving);
            let structure = p.jacobian_structure();
            let (values, jac) = eval(&mut p, &x);
            let hs = p.hessian_structure();
            let weights: Vec<f64> = values.iter().map(|r| 2.0 * r).collect();
            let mut so = vec![0.0; hs.len()];
            p.add_hessian(&x, &weights, &mut so).expect("hessian");
            let n = x.len();
            let mut full = vec![0.0; n * n];
            for (e1, &(r1, c1)) in structure.iter().enumerate() {
                for (e2, &(r2, c2)) in structure.iter().enumerate() {
                    if r1 == r2 {
                        full[c1 * n + c2] += 2.0 * jac[e1] * jac[e2];
                    }
                }
            }
            for (&(a, b), &v) in hs.iter().zip(&so) {
                full[a * n + b] += v;
                if a != b {
                    full[b * n + a] += v;
                }
            }
            let obj = |y: &[f64]| p.objective(y);
            for i in 0..n {
                for j in 0..n {
                    let fd = second_difference(&obj, &x, i, j, 1e-4);
                    let exact = full[i * n + j];
                    assert!((fd - exact).abs() < 1e-4 * (1.0 + fd.abs()), "({i},{j}): {fd} vs {exact}");
                }
            }
        }
    }

    #[test]
    fn eval_rejects_non_positive_durations() {
        let (mut p, mut x) = problem(2, 2, false, 3, false);
        x[1] = 0.0;
        let dims = p.dims();
        let mut values = vec![0.0; dims.rows()];
        let mut jac = vec![0.0; p.jacobian_structure().len()];
        assert!(p.eval(&x, &mut values, &mut jac).is_err());
        let mut hess = vec![0.0; p.hessian_structure().len()];
        assert!(p.add_hessian(&x, &values, &mut hess).is_err());
    }

    #[test]
    fn settings_are_validated() {
        let bad = |s: TimingSettings| TimingSolver::new(2, s).is_err();
        assert!(bad(TimingSettings { alpha: 0.0, ..Default::default() }));
        assert!(bad(TimingSettings { alpha: f64::NAN, ..Default::default() }));
        assert!(bad(TimingSettings { tau_min: 0.0, ..Default::default() }));
        assert!(bad(TimingSettings { tau_min: 2.0, tau_max: 1.0, ..Default::default() }));
        assert!(bad(TimingSettings { vmax: Some(Limit::Uniform(-1.0)), ..Default::default() }));
        assert!(bad(TimingSettings { amax: Some(Limit::PerDimension(vec![1.0])), ..Default::default() }));
        assert!(bad(TimingSettings { cold_start: ColdStart::Constant { tau: 0.0 }, ..Default::default() }));
        assert!(TimingSolver::new(0, TimingSettings::default()).is_err());
        assert!(TimingSolver::new(2, TimingSettings::default()).is_ok());
    }
}
