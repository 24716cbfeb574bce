//! A scenario's perturbations for one run: every random value drawn once from the run's seed,
//! and applying a drawn action to the plant.
//!
//! The draws use their own generator, seeded from the run's seed and the event's index
//! (`splitmix64(seed ⊕ SALT + k)`), never the plant's: adding or changing a random value
//! leaves the plant's noise and the other events' values as they were, and the same seed
//! draws the same values. `uniform(lo, hi)` draws `lo + (hi − lo)·u` with `u` uniform on
//! `[0, 1)`; `normal(mean, std)` draws `mean + std·z` with `z` standard normal; vectors draw
//! each component in turn. A negative draw of a time, a delay, a duration or a sigma acts as
//! 0 (the event fires at once, nothing is held, walked or drifted).

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use secmpc_runtime::program::{Action, Components, Pose, ScenarioEvent, Trigger, Value};

use crate::plant::Plant;

/// One scenario event with its values drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbation {
    pub trigger: Trigger<f64>,
    pub action: Action<f64, [f64; 3]>,
}

/// A value drawn at random for a run (listed in the summary's `perturbation_values`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DrawnValue {
    /// The event's index in its scenario (from 0, in source order).
    pub event: usize,
    /// What was drawn: `at`, `after` (the trigger), or `ACTION.ARGUMENT` (`move.to`).
    pub name: String,
    pub value: Drawn,
}

/// A drawn scalar or 3-vector (serialised as a number or an array of three).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum Drawn {
    Scalar(f64),
    Vector([f64; 3]),
}

impl From<f64> for Drawn {
    fn from(v: f64) -> Self {
        Drawn::Scalar(v)
    }
}

impl From<[f64; 3]> for Drawn {
    fn from(v: [f64; 3]) -> Self {
        Drawn::Vector(v)
    }
}

/// Separates the scenario's stream from the plant's (which is seeded with the bare seed).
const SALT: u64 = 0x5CE7_A210_D2A1_F00D;

/// SplitMix64's output function: a well-mixed 64-bit value of `x`.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Draws every value of a scenario's events for the run with `seed`; returns the drawn
/// events and the values that were random (fixed ones are not listed).
pub fn draw(events: &[ScenarioEvent], seed: u64) -> (Vec<Perturbation>, Vec<DrawnValue>) {
    let mut values = Vec::new();
    let drawn = events
        .iter()
        .enumerate()
        .map(|(event, e)| {
            let rng = StdRng::seed_from_u64(splitmix64((seed ^ SALT).wrapping_add(event as u64)));
            // Both of the action's mappers draw from the one generator, in source order.
            let d = std::cell::RefCell::new(Draws { rng, event, values: &mut values });
            let trigger = e.trigger.map(|name, v| d.borrow_mut().draw(name, v));
            let action = e.action.map(|name, v| d.borrow_mut().draw(name, v), |name, v| d.borrow_mut().draw(name, v));
            Perturbation { trigger, action }
        })
        .collect();
    (drawn, values)
}

/// The draws of one event.
struct Draws<'a> {
    rng: StdRng,
    event: usize,
    values: &'a mut Vec<DrawnValue>,
}

impl Draws<'_> {
    /// Draws `v`, listing it if it is random.
    fn draw<T: Components + Into<Drawn>>(&mut self, name: &str, v: &Value<T>) -> T {
        let x = sample(v, &mut self.rng);
        if v.is_random() {
            self.values.push(DrawnValue { event: self.event, name: name.to_string(), value: x.into() });
        }
        x
    }
}

/// One draw of a value (componentwise for a vector).
pub fn sample<T: Components>(v: &Value<T>, rng: &mut StdRng) -> T {
    match v {
        Value::Fixed(x) => *x,
        Value::Uniform { lo, hi } => T::from_fn(|i| {
            let (l, h) = (lo.components()[i], hi.components()[i]);
            l + (h - l) * rng.random::<f64>()
        }),
        Value::Normal { mean, std } => T::from_fn(|i| {
            let z: f64 = StandardNormal.sample(rng);
            mean.components()[i] + std.components()[i] * z
        }),
    }
}

/// Applies a drawn scenario action to the plant.
pub fn apply(plant: &mut Plant, action: &Action<f64, [f64; 3]>) {
    use secmpc_runtime::geom::{pose_from_parts, pose_parts, rot_z};
    match action {
        Action::Move { object, pose } => {
            plant.move_object(*object, &Pose { translation: pose.translation, rotation: pose.rotation });
        }
        Action::Shift { object, by, yaw } => {
            let p = plant.object_poses()[*object];
            let (t, r) = pose_parts(&p);
            let moved = pose_from_parts(&(t + nalgebra::Vector3::from(*by)), &(rot_z(*yaw) * r));
            plant.move_object(*object, &moved);
        }
        Action::Remove { object } => plant.set_present(*object, false),
        Action::Restore { object, pose } => {
            plant.set_present(*object, true);
            plant.move_object(*object, &Pose { translation: pose.translation, rotation: pose.rotation });
        }
        Action::Shove { velocity } => plant.shove(velocity),
        Action::Hold { duration } => plant.hold(*duration),
        Action::Wander { object, sigma, duration } => plant.wander(*object, *sigma, *duration),
        Action::Drift { object, velocity, duration } => plant.drift(*object, *velocity, *duration),
    }
}
