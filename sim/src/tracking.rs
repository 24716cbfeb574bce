//! A perfect-tracking host: the robot is exactly where the last command's short path says,
//! at every instant. The controller tests, the allocation test and the paper's studies run
//! the real [`Controller`] in this one loop.

use secmpc_runtime::controller::{Command, Controller, CycleError, Observation, Settings, SetupError};
use secmpc_runtime::program::{Pose, Program};

/// The controller and the state of a perfectly tracking robot.
///
/// # Real-time
/// [`PerfectTracking::cycle`], [`PerfectTracking::follow`] and
/// [`PerfectTracking::follow_observed`] allocate nothing themselves, so an allocation-counting
/// test sees only the controller's.
#[derive(Debug)]
pub struct PerfectTracking {
    controller: Controller,
    /// Joint positions (program order).
    pub q: Vec<f64>,
    /// Joint velocities.
    pub qdot: Vec<f64>,
    /// What the next observation reports of every object (program order); the caller moves
    /// them to perturb the task.
    pub objects: Vec<Option<Pose>>,
    /// Time [s].
    pub time: f64,
}

impl PerfectTracking {
    /// The robot at home at rest, every object at its initial pose, at time 0.
    ///
    /// # Errors
    /// The controller cannot be built.
    pub fn new(program: &Program, settings: Settings) -> Result<Self, SetupError> {
        let q: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        let qdot = vec![0.0; q.len()];
        Self::at(program, settings, &q, &qdot, 0.0)
    }

    /// The robot at `(q, qdot)` at `time` [s], every object at its initial pose.
    ///
    /// # Errors
    /// The controller cannot be built, or the state does not match the robot's joints.
    pub fn at(program: &Program, settings: Settings, q: &[f64], qdot: &[f64], time: f64) -> Result<Self, SetupError> {
        let n = program.joints.len();
        if q.len() != n || qdot.len() != n {
            return Err(SetupError::Setting("the start state does not match the robot's joints"));
        }
        Ok(Self {
            controller: Controller::new(program, settings)?,
            q: q.to_vec(),
            qdot: qdot.to_vec(),
            objects: program.objects.iter().map(|o| Some(o.initial_pose)).collect(),
            time,
        })
    }

    /// One control cycle at the current time, observing the robot and [`Self::objects`].
    ///
    /// # Errors
    /// The controller rejects the observation.
    pub fn cycle(&mut self) -> Result<&Command, CycleError> {
        let obs = Observation { time: self.time, q: &self.q, qdot: &self.qdot, objects: &self.objects };
        self.controller.cycle(&obs)
    }

    /// Follows the last command for `duration` [s] in `substeps` equal steps, calling
    /// `each(t, q, qdot)` after every step; the time ends at `time + duration`.
    pub fn follow(&mut self, duration: f64, substeps: usize, mut each: impl FnMut(f64, &[f64], &[f64])) {
        let Ok(()) = self.advance::<std::convert::Infallible>(duration, substeps, |host, t| {
            each(t, &host.q, &host.qdot);
            Ok(())
        });
    }

    /// Follows the last command like [`Self::follow`], but after every step lets
    /// `perturb(t, objects)` move the objects and shows the controller the state
    /// ([`Controller::observe`]), as a host that measures at the plant's rate does. Returns
    /// whether the current waypoint has been met since the last cycle.
    ///
    /// # Errors
    /// The controller rejects an observation; the time then stays at the last step's.
    pub fn follow_observed(
        &mut self,
        duration: f64,
        substeps: usize,
        mut perturb: impl FnMut(f64, &mut [Option<Pose>]),
    ) -> Result<bool, CycleError> {
        let mut met = false;
        self.advance(duration, substeps, |host, t| {
            perturb(t, &mut host.objects);
            let obs = Observation { time: t, q: &host.q, qdot: &host.qdot, objects: &host.objects };
            met = host.controller.observe(&obs)?;
            Ok(())
        })?;
        Ok(met)
    }

    /// Samples the last command at `substeps` equal steps over `duration` [s], calling
    /// `step(self, t)` after each (and stopping at its first error).
    fn advance<E>(
        &mut self,
        duration: f64,
        substeps: usize,
        mut step: impl FnMut(&mut Self, f64) -> Result<(), E>,
    ) -> Result<(), E> {
        let (start, steps) = (self.time, substeps.max(1));
        for i in 1..=steps {
            // The last step is exactly at the end (the next cycle's time), so an observation
            // there is never later than that cycle.
            let t = if i == steps { start + duration } else { start + duration * i as f64 / steps as f64 };
            self.controller.command().sample(t, &mut self.q, &mut self.qdot);
            self.time = t;
            step(self, t)?;
        }
        self.time = start + duration;
        Ok(())
    }

    /// One cycle, then following its command for `duration` [s].
    ///
    /// # Errors
    /// As [`PerfectTracking::cycle`].
    pub fn step(&mut self, duration: f64) -> Result<&Command, CycleError> {
        self.cycle()?;
        self.follow(duration, 1, |_, _, _| {});
        Ok(self.controller.command())
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, to feed it observations of the caller's own.
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }
}
