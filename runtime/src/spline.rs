//! Piecewise cubic Hermite splines: the timing-optimal path `ξ*` of SECMPC.
//!
//! The spline starts at `(x_0, v_0)` at `t_0 = 0` and passes through knots `(t_k, x_k, v_k)`,
//! `k = 1..K`, with `t_k = Σ_{i≤k} τ_i`. On piece `k`, with `s = t − t_{k−1} ∈ [0, τ]`,
//! `τ = τ_k`, `Δ = x_k − x_{k−1}` (paper eq. 9–11):
//! ```text
//! ξ(s)  = x_{k−1} + v_{k−1} s + b s² + a s³
//! ξ̇(s)  = v_{k−1} + 2b s + 3a s²
//! ξ̈(s)  = 2b + 6a s
//! b = (3Δ − τ(v_k + 2v_{k−1})) / τ²,    a = (−2Δ + τ(v_k + v_{k−1})) / τ³
//! ```
//! Before `t = 0` the spline is the start state (`x_0`, `v_0`, zero acceleration); after `t_K`
//! it holds the end position `x_K` with zero velocity and acceleration. Times in seconds,
//! positions in the units of the waypoints.
//!
//! # Memory
//! [`CubicSpline::set`] and [`CubicSpline::set_to_rest`] reuse the spline's buffers (they
//! allocate only to grow beyond the largest size seen); [`CubicSpline::eval`] writes into
//! caller slices and allocates nothing.

/// Invalid input to a [`CubicSpline`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// A slice has the wrong length for the spline's dimension and number of pieces.
    #[error("`{what}` has length {got}, expected {expected}")]
    WrongLength {
        /// Which argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A duration is not finite and positive.
    #[error("duration {index} is {value}; durations must be finite and > 0")]
    InvalidDuration {
        /// Piece index (0-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A position or velocity is not finite.
    #[error("{what}[{index}] is not finite")]
    NotFinite {
        /// Which argument.
        what: &'static str,
        /// Index of the first bad entry.
        index: usize,
    },
    /// The evaluation time is NaN.
    #[error("the evaluation time is NaN")]
    NanTime,
}

/// A piecewise cubic Hermite spline in `dim` dimensions. See the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    dim: usize,
    /// `t_0 = 0, t_1, …, t_K`.
    times: Vec<f64>,
    /// `x_0, …, x_K`, row-major `(K+1)×dim`.
    points: Vec<f64>,
    /// `v_0, …, v_K`, row-major `(K+1)×dim`.
    velocities: Vec<f64>,
}

impl CubicSpline {
    /// A spline of dimension `dim` resting at the origin (no pieces).
    #[must_use]
    pub fn new(dim: usize) -> Self {
        Self::with_capacity(dim, 0)
    }

    /// Like [`CubicSpline::new`], with room for `pieces` pieces without reallocation.
    #[must_use]
    pub fn with_capacity(dim: usize, pieces: usize) -> Self {
        let mut times = Vec::with_capacity(pieces + 1);
        times.push(0.0);
        let mut points = Vec::with_capacity((pieces + 1) * dim);
        points.resize(dim, 0.0);
        let mut velocities = Vec::with_capacity((pieces + 1) * dim);
        velocities.resize(dim, 0.0);
        Self { dim, times, points, velocities }
    }

    /// Reserves room for `pieces` pieces, so that setting up to that many does not allocate.
    pub fn reserve(&mut self, pieces: usize) {
        let d = self.dim;
        self.times.reserve((pieces + 1).saturating_sub(self.times.len()));
        self.points.reserve(((pieces + 1) * d).saturating_sub(self.points.len()));
        self.velocities.reserve(((pieces + 1) * d).saturating_sub(self.velocities.len()));
    }

    /// Sets the spline from the start state `(x0, v0)` through `K = durations.len()` knots with
    /// `positions` and `velocities` (each `K×dim`, row-major).
    ///
    /// # Errors
    /// Wrong lengths, non-finite values, or a duration that is not finite and positive; the
    /// spline is left unchanged.
    pub fn set(
        &mut self,
        x0: &[f64],
        v0: &[f64],
        durations: &[f64],
        positions: &[f64],
        velocities: &[f64],
    ) -> Result<(), SplineError> {
        let k = durations.len();
        self.check(x0, v0, durations, positions)?;
        check("velocities", velocities, k * self.dim)?;
        self.fill(x0, v0, durations, positions);
        self.velocities.extend_from_slice(velocities);
        Ok(())
    }

    /// Like [`CubicSpline::set`] for a spline that ends at rest: `interior_velocities` are
    /// `v_1..v_{K−1}` (`(K−1)×dim`) and `v_K = 0`, as the timing problem returns them.
    ///
    /// # Errors
    /// As [`CubicSpline::set`].
    pub fn set_to_rest(
        &mut self,
        x0: &[f64],
        v0: &[f64],
        durations: &[f64],
        positions: &[f64],
        interior_velocities: &[f64],
    ) -> Result<(), SplineError> {
        let k = durations.len();
        self.check(x0, v0, durations, positions)?;
        check("interior_velocities", interior_velocities, k.saturating_sub(1) * self.dim)?;
        self.fill(x0, v0, durations, positions);
        self.velocities.extend_from_slice(interior_velocities);
        if k > 0 {
            self.velocities.resize((k + 1) * self.dim, 0.0);
        }
        Ok(())
    }

    fn check(&self, x0: &[f64], v0: &[f64], durations: &[f64], positions: &[f64]) -> Result<(), SplineError> {
        check("x0", x0, self.dim)?;
        check("v0", v0, self.dim)?;
        check("positions", positions, durations.len() * self.dim)?;
        if let Some((index, &value)) = durations.iter().enumerate().find(|(_, t)| !(t.is_finite() && **t > 0.0)) {
            return Err(SplineError::InvalidDuration { index, value });
        }
        Ok(())
    }

    /// Writes times, points and `v_0` (velocities are completed by the caller).
    fn fill(&mut self, x0: &[f64], v0: &[f64], durations: &[f64], positions: &[f64]) {
        self.times.clear();
        self.times.push(0.0);
        let mut t = 0.0;
        for tau in durations {
            t += tau;
            self.times.push(t);
        }
        self.points.clear();
        self.points.extend_from_slice(x0);
        self.points.extend_from_slice(positions);
        self.velocities.clear();
        self.velocities.extend_from_slice(v0);
    }

    /// Makes this spline a copy of `other`, reusing its buffers (no allocation when they are
    /// large enough).
    pub fn copy_from(&mut self, other: &CubicSpline) {
        self.dim = other.dim;
        self.times.clone_from(&other.times);
        self.points.clone_from(&other.points);
        self.velocities.clone_from(&other.velocities);
    }

    /// Dimension of the configuration.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of cubic pieces `K`.
    #[must_use]
    pub fn pieces(&self) -> usize {
        self.times.len() - 1
    }

    /// The knot times `0, t_1, …, t_K` [s].
    #[must_use]
    pub fn knot_times(&self) -> &[f64] {
        &self.times
    }

    /// The end time `t_K` [s] (0 without pieces).
    #[must_use]
    pub fn end_time(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }

    /// Writes position `x`, velocity `xd` and acceleration `xdd` at time `t` [s].
    ///
    /// # Errors
    /// An output slice whose length is not [`CubicSpline::dim`], or `t` NaN.
    pub fn eval(&self, t: f64, x: &mut [f64], xd: &mut [f64], xdd: &mut [f64]) -> Result<(), SplineError> {
        let d = self.dim;
        for (what, len) in [("x", x.len()), ("xd", xd.len()), ("xdd", xdd.len())] {
            if len != d {
                return Err(SplineError::WrongLength { what, expected: d, got: len });
            }
        }
        if t.is_nan() {
            return Err(SplineError::NanTime);
        }
        let k_pieces = self.pieces();
        if t < 0.0 {
            x.copy_from_slice(&self.points[..d]);
            xd.copy_from_slice(&self.velocities[..d]);
            xdd.fill(0.0);
            return Ok(());
        }
        // Piece k covers (t_k, t_{k+1}]; piece 0 also holds t = 0.
        let k = self.times[1..].partition_point(|&tk| tk < t);
        if k >= k_pieces {
            x.copy_from_slice(&self.points[k_pieces * d..]);
            xd.fill(0.0);
            xdd.fill(0.0);
            return Ok(());
        }
        let tau = self.times[k + 1] - self.times[k];
        let s = t - self.times[k];
        let (p0, p1) = (&self.points[k * d..(k + 1) * d], &self.points[(k + 1) * d..(k + 2) * d]);
        let (v0, v1) = (&self.velocities[k * d..(k + 1) * d], &self.velocities[(k + 1) * d..(k + 2) * d]);
        for j in 0..d {
            (x[j], xd[j], xdd[j]) = hermite(p0[j], v0[j], p1[j], v1[j], tau, s);
        }
        Ok(())
    }
}

/// One coordinate of the cubic Hermite piece from `(p0, v0)` to `(p1, v1)` over a duration
/// `tau` > 0, at `s ∈ [0, tau]` (the [module](self)'s formula): `(ξ, ξ̇, ξ̈)` at `s`.
/// The one definition of the cubic used by the spline, the short path's sampling and the
/// controller's passage check.
#[must_use]
pub fn hermite(p0: f64, v0: f64, p1: f64, v1: f64, tau: f64, s: f64) -> (f64, f64, f64) {
    let delta = p1 - p0;
    let b = (3.0 * delta - tau * (v1 + 2.0 * v0)) / (tau * tau);
    let a = (-2.0 * delta + tau * (v1 + v0)) / (tau * tau * tau);
    (p0 + s * (v0 + s * (b + s * a)), v0 + s * (2.0 * b + 3.0 * a * s), 2.0 * b + 6.0 * a * s)
}

fn check(what: &'static str, values: &[f64], expected: usize) -> Result<(), SplineError> {
    if values.len() != expected {
        return Err(SplineError::WrongLength { what, expected, got: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SplineError::NotFinite { what, index }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: &CubicSpline, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let (mut x, mut xd, mut xdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        s.eval(t, &mut x, &mut xd, &mut xdd).expect("eval");
        (x, xd, xdd)
    }

    #[test]
    fn hermite_piece_matches_boundary_conditions_and_derivatives() {
        let mut s = CubicSpline::new(2);
        let (x0, v0) = ([1.0, -1.0], [0.5, 2.0]);
        s.set(&x0, &v0, &[0.8, 1.3], &[2.0, 0.0, -1.0, 3.0], &[-1.0, 0.25, 0.7, -0.3]).expect("valid");
        assert_eq!(s.pieces(), 2);
        assert!((s.end_time() - 2.1).abs() < 1e-15);
        let (x, xd, _) = at(&s, 0.0);
        assert_eq!((x, xd), (x0, v0));
        let (x, xd, _) = at(&s, 0.8);
        assert!((x[0] - 2.0).abs() < 1e-12 && (x[1] - 0.0).abs() < 1e-12);
        assert!((xd[0] + 1.0).abs() < 1e-12 && (xd[1] - 0.25).abs() < 1e-12);
        // Continuity of position and velocity across the knot, from the second piece.
        let (x, xd, _) = at(&s, 0.8 + 1e-12);
        assert!((x[0] - 2.0).abs() < 1e-9 && (xd[1] - 0.25).abs() < 1e-9);
        let (x, xd, _) = at(&s, 2.1);
        assert!((x[0] + 1.0).abs() < 1e-12 && (x[1] - 3.0).abs() < 1e-12);
        assert!((xd[0] - 0.7).abs() < 1e-12 && (xd[1] + 0.3).abs() < 1e-12);
        // Derivatives against central differences inside a piece.
        let (t, h) = (1.37, 1e-5);
        let (xp, xdp, _) = at(&s, t + h);
        let (xm, xdm, _) = at(&s, t - h);
        let (_, xd, xdd) = at(&s, t);
        for j in 0..2 {
            assert!(((xp[j] - xm[j]) / (2.0 * h) - xd[j]).abs() < 1e-8);
            assert!(((xdp[j] - xdm[j]) / (2.0 * h) - xdd[j]).abs() < 1e-6);
        }
    }

    #[test]
    fn before_start_and_after_end() {
        let mut s = CubicSpline::new(2);
        s.set_to_rest(&[0.0, 0.0], &[1.0, 0.0], &[1.0, 1.0], &[1.0, 1.0, 2.0, 0.0], &[0.5, 0.5]).expect("valid");
        assert_eq!(at(&s, -3.0), ([0.0, 0.0], [1.0, 0.0], [0.0, 0.0]));
        assert_eq!(at(&s, 7.0), ([2.0, 0.0], [0.0, 0.0], [0.0, 0.0]));
        let (_, xd, _) = at(&s, 2.0);
        assert_eq!(xd, [0.0, 0.0]);
    }

    #[test]
    fn rejects_bad_input_and_stays_unchanged() {
        let mut s = CubicSpline::new(1);
        s.set_to_rest(&[0.0], &[0.0], &[1.0], &[1.0], &[]).expect("valid");
        let before = s.clone();
        assert_eq!(
            s.set_to_rest(&[0.0], &[0.0], &[0.0], &[1.0], &[]),
            Err(SplineError::InvalidDuration { index: 0, value: 0.0 })
        );
        assert!(matches!(
            s.set(&[0.0], &[f64::NAN], &[1.0], &[1.0], &[0.0]),
            Err(SplineError::NotFinite { what: "v0", .. })
        ));
        assert!(matches!(
            s.set(&[0.0], &[0.0], &[1.0], &[1.0, 2.0], &[0.0]),
            Err(SplineError::WrongLength { what: "positions", .. })
        ));
        assert_eq!(s, before);
        let mut x = [0.0; 2];
        assert!(s.eval(0.5, &mut x, &mut [0.0], &mut [0.0]).is_err());
        assert_eq!(s.eval(f64::NAN, &mut [0.0], &mut [0.0], &mut [0.0]), Err(SplineError::NanTime));
    }
}
