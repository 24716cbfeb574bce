//! A host loop around the real [`Controller`] with a perfect-tracking plant: the robot is
//! exactly where the last command's short path says, at every instant.

use std::path::Path;

use secmpc_runtime::controller::{Command, Controller, Observation, Settings};
use secmpc_runtime::program::{Pose, Program};
use secmpc_runtime::spline::CubicSpline;

use super::PaperError;

/// Compiles `.seq` text given in memory (with the standard library) under the name `name`.
///
/// # Errors
/// [`PaperError::Compile`] with the rendered diagnostics.
pub(crate) fn compile_text(name: &str, text: &str) -> Result<Program, PaperError> {
    let loader = crate::loader().with_file(name, text.as_bytes().to_vec());
    let c = crate::compiler::compile(Path::new(name), &loader);
    match c.program {
        Some(program) if !c.has_errors() => Ok(program),
        _ => Err(PaperError::Compile(crate::dsl::Renderer::plain().render_all(&c.sources, &c.diagnostics))),
    }
}

/// The controller and the state of a perfectly tracking robot.
#[derive(Debug)]
pub(crate) struct Plant {
    controller: Controller,
    /// Object names in program order.
    names: Vec<String>,
    /// Joint positions.
    pub(crate) q: Vec<f64>,
    /// Joint velocities.
    pub(crate) qdot: Vec<f64>,
    /// Time [s].
    pub(crate) time: f64,
}

impl Plant {
    /// A fresh controller for `program` (default [`Settings`]) with the robot at `(q, qdot)`
    /// at `time` [s].
    ///
    /// # Errors
    /// The controller cannot be built, or the state has the wrong dimension.
    pub(crate) fn new(program: &Program, q: &[f64], qdot: &[f64], time: f64) -> Result<Self, PaperError> {
        let n = program.joints.len();
        if q.len() != n || qdot.len() != n {
            return Err(PaperError::Invalid("the start state does not match the robot's joints"));
        }
        Ok(Self {
            controller: Controller::new(program, Settings::default())?,
            names: program.objects.iter().map(|o| o.name.clone()).collect(),
            q: q.to_vec(),
            qdot: qdot.to_vec(),
            time,
        })
    }

    /// One control cycle at the current time, observing the robot's state and every object
    /// at `positions` (program order, unrotated).
    ///
    /// # Errors
    /// The controller rejects the observation (e.g. a position per object is missing).
    pub(crate) fn cycle(&mut self, positions: &[[f64; 3]]) -> Result<&Command, PaperError> {
        let objects: Vec<(&str, Option<Pose>)> =
            self.names.iter().zip(positions).map(|(n, p)| (n.as_str(), Some(Pose::from_translation(*p)))).collect();
        let obs = Observation { time: self.time, q: &self.q, qdot: &self.qdot, objects: &objects };
        Ok(self.controller.cycle(&obs)?)
    }

    /// Follows the last command for `duration` [s] in `substeps` equal steps, calling
    /// `each(t, q, qdot)` after every step; the time ends at `time + duration`.
    pub(crate) fn follow(&mut self, duration: f64, substeps: usize, mut each: impl FnMut(f64, &[f64], &[f64])) {
        let (start, steps) = (self.time, substeps.max(1));
        for i in 1..=steps {
            let t = start + duration * i as f64 / steps as f64;
            self.controller.command().sample(t, &mut self.q, &mut self.qdot);
            each(t, &self.q, &self.qdot);
        }
        self.time = start + duration;
    }
}

/// The timing-optimal reference `ξ*` the controller tracks, rebuilt from its commands.
///
/// A cycle that solved the timing problem starts a new reference at its time, from its start
/// state (the first knot of the short path, i.e. the filtered state) through the remaining
/// waypoints with their durations and velocities; a cycle that did not (below the cutoff ε,
/// or with the timing committed) keeps the previous one, as the controller does; once done
/// there is none (the controller holds the last waypoint).
#[derive(Debug, Default)]
pub(crate) struct Reference {
    /// The spline and the absolute time of its `t = 0` [s].
    plan: Option<(CubicSpline, f64)>,
}

impl Reference {
    /// Follows one command of a robot with `dim` joints.
    ///
    /// # Errors
    /// A command whose lengths do not match `dim`.
    pub(crate) fn update(&mut self, cmd: &Command, dim: usize) -> Result<(), PaperError> {
        if cmd.done || cmd.durations.is_empty() {
            self.plan = None;
        } else if cmd.stats.timing.is_some() {
            let (Some(x0), Some(v0)) = (cmd.path.positions.get(..dim), cmd.path.velocities.get(..dim)) else {
                return Err(PaperError::Invalid("a command without a start knot"));
            };
            let mut spline = CubicSpline::new(dim);
            spline.set(x0, v0, &cmd.durations, &cmd.waypoints, &cmd.waypoint_velocities)?;
            self.plan = Some((spline, cmd.time));
        }
        Ok(())
    }

    /// `ξ*`, `ξ̇*` and `ξ̈*` at absolute time `t` [s], written into `x`, `v` and `xdd`;
    /// `false` (and nothing written) without a reference.
    ///
    /// # Errors
    /// The slices do not have the reference's dimension.
    pub(crate) fn eval(&self, t: f64, x: &mut [f64], v: &mut [f64], xdd: &mut [f64]) -> Result<bool, PaperError> {
        match &self.plan {
            Some((spline, start)) => {
                spline.eval(t - start, x, v, xdd)?;
                Ok(true)
            }
            None => Ok(false),
        }
    }
}
