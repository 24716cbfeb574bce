//! Where a moving object will be: a velocity estimate per object from its sensed positions,
//! trusted only as far as it stands out of the sensed motion's noise.
//!
//! Per object and axis, two exponentially weighted statistics of the sensed positions `xᵢ` at
//! times `tᵢ` (weights `exp(−(t − tᵢ)/T)`, `T` the window):
//! - the *velocity* `b`: the slope of the weighted least-squares line `x ≈ a + b·(tᵢ − t)`
//!   [m/s]. A line fitted to every sample is exact on a steady motion from the third sample
//!   on and averages sensor noise out (finite differences would amplify it by 1/δ);
//! - the *diffusion* `s`, a moving average (weight `w = 1 − exp(−δ/T)` per cycle of δ) of
//!   `|d − b·δ|²/δ` over each cycle's displacement `d` [m²/s]: how far the object strays from
//!   the steady motion per unit time. A random walk of σ m/√s per axis has `s ≈ 3σ²`, sensor
//!   noise of σₙ m per axis `s ≈ 6σₙ²/δ`, a jump of J m one cycle of `w·J²/δ`.
//!
//! Under pure noise, a velocity averaged over the window scatters by `E|b|² ≈ s/(2T)`: its
//! *signal-to-noise ratio* is `ρ = 2T·|b|²/s` (with `T` the span the samples cover, `W·T`,
//! while the track is younger than its window). The velocity used for prediction is `b` scaled
//! by `clamp((ρ − z²) / (3·z²), 0, 1)` with `z` the significance: nothing below `z²`, all of
//! it from `4z²` on. A target on a conveyor (steady motion, little spread) is predicted at its
//! velocity; a random walk, a noisy sensor at rest or a jump (a box put somewhere else) are not
//! predicted — the best guess of where a random walk will be is where it is. The estimate is of
//! the translation only.
//!
//! An object whose motion began while the robot touched it (within [`ROBOT_CONTACT_MARGIN`] of
//! a shape that a joint moves, at the measured configuration, in the cycle its velocity became
//! significant) is not predicted either, until it comes to rest: it moves because the robot
//! drags or pushes it, and a target predicted ahead of such a motion would make the robot chase
//! the box it drags. A target that was moving before the robot reached it (a conveyor, a
//! receding goal) is predicted also when the robot touches it.
//!
//! A free object that is not predicted to move and touches no other is planned at a *held* pose
//! ([`PredictionSettings::still_distance`]): its sensed pose, kept while the later samples stay
//! within the sensing noise of it, and replaced by the sample as soon as one does not. The plan
//! then does not follow the noise: a plan made for every sample moves its waypoints by the noise
//! every cycle, and a waypoint solve that starts from the last solution has to take its steps
//! again (push.seq in the plant, sensing noise 1 mm and 0.005 rad: three Newton steps in 95 of
//! the run's 105 cycles; with the boxes held, none or one in most cycles until the push moves
//! the box). An object that may touch another is planned where it is sensed: the other may
//! push it a little every cycle, and a plan that puts an object against it needs where it is
//! (push.seq's `rand_target_turned`, seed 55: with the target held while the pushed box was
//! against it, the push did not finish).

use crate::distance::Shapes;
use crate::kin::{FrameTable, Kinematics};
use crate::program::{Pose, Program};

/// Two objects closer than their bounding spheres plus this [m] may touch.
const CONTACT_MARGIN: f64 = 0.01;

/// A robot shape closer than this [m] to an object's touches it (the distance of rounded
/// shapes: a box's edges are rounded, so an edge contact reads a few millimetres).
const ROBOT_CONTACT_MARGIN: f64 = 0.005;

/// How moving objects are predicted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionSettings {
    /// The averaging window `T` of the velocity estimate [s]; 0 turns prediction off.
    /// Default 0.5 s.
    pub window: f64,
    /// The significance `z` a velocity must have against the sensed motion's noise before it
    /// is used (see the module docs). Default 2.
    pub significance: f64,
    /// The longest look-ahead [s]: a target is predicted at most this far ahead. Default 3 s.
    pub max_horizon: f64,
    /// How far [m] a still free object's samples may stray from its held pose before the
    /// plan takes the new sample (the noise band of the held pose, with
    /// [`PredictionSettings::still_angle`]); 0 plans with every sample. Default 4 mm: four
    /// times a motion-capture noise of σ = 1 mm per axis, which two samples of an object at
    /// rest exceed in 5 % of cycles (`|Δ|²/2σ²` is χ² with 3 degrees of freedom); a real
    /// displacement is taken in the cycle it is sensed, and one that creeps is followed to
    /// within this distance.
    pub still_distance: f64,
    /// How far [rad] a still free object's sensed rotation may turn from its held pose's
    /// before the plan takes the new sample. Default 0.02 rad: four times a yaw noise of
    /// σ = 0.005 rad (two samples differ by more than that in 0.5 % of cycles).
    pub still_angle: f64,
}

impl Default for PredictionSettings {
    fn default() -> Self {
        Self { window: 0.5, significance: 2.0, max_horizon: 3.0, still_distance: 0.004, still_angle: 0.02 }
    }
}

impl PredictionSettings {
    /// Every value finite and non-negative.
    pub fn is_valid(&self) -> bool {
        [self.window, self.significance, self.max_horizon, self.still_distance, self.still_angle]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// Slower than this [m/s] is at rest (the line fit's rounding error on still positions).
const MIN_SPEED: f64 = 1e-6;

/// The motion estimate of one object: the weighted sums of the line fit, with times relative
/// to the last sample (`Σw`, `Σw·τ`, `Σw·τ²`, and per axis `Σw·x`, `Σw·τ·x`), and the diffusion.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Track {
    s0: f64,
    s1: f64,
    s2: f64,
    sx: [f64; 3],
    s1x: [f64; 3],
    /// The averaged diffusion `s` [m²/s] and the weight `W` its average has gathered.
    diffusion: f64,
    weight: f64,
}

impl Track {
    /// The slope `b` of the weighted line fit [m/s] (zero before three samples).
    fn slope(&self) -> [f64; 3] {
        let det = self.s0 * self.s2 - self.s1 * self.s1;
        if !(det > 1e-12 * self.s0 * self.s2) {
            return [0.0; 3];
        }
        std::array::from_fn(|i| (self.s0 * self.s1x[i] - self.s1 * self.sx[i]) / det)
    }
}

/// Velocity estimates of every object of a program.
#[derive(Debug, Clone)]
pub(super) struct ObjectMotion {
    settings: PredictionSettings,
    tracks: Vec<Track>,
    /// Each object's bounding-sphere radius about its frame's origin [m] (0 without shapes).
    radii: Vec<f64>,
    /// `None`: the robot has no shape a joint moves.
    robot: Option<RobotContact>,
    /// Per object, whether it moved at the last [`ObjectMotion::sense_robot`], and whether its
    /// motion began while the robot touched it.
    was_moving: Vec<bool>,
    pushed_by_robot: Vec<bool>,
}

/// The robot's shapes against the objects', at a measured configuration.
#[derive(Debug, Clone)]
struct RobotContact {
    kin: Kinematics,
    shapes: Shapes,
    table: FrameTable,
    /// The frames with a shape that some joint moves (not an object's).
    frames: Vec<usize>,
    /// Each object's own frame.
    object_frames: Vec<usize>,
}

impl RobotContact {
    /// `None` when no joint moves a shape.
    fn new(program: &Program) -> Option<Self> {
        let kin = Kinematics::new(program);
        let shapes = Shapes::new(program);
        let frames: Vec<usize> = (0..kin.frames())
            .filter(|&f| shapes.has_shape(f) && !kin.ancestor_joints(f).is_empty() && kin.object_of(f).is_none())
            .collect();
        let object_frames = program.objects.iter().map(|o| o.frame).collect();
        (!frames.is_empty()).then(|| Self {
            table: FrameTable::new(kin.frames(), 0),
            kin,
            shapes,
            frames,
            object_frames,
        })
    }
}

impl ObjectMotion {
    pub(super) fn new(program: &Program, settings: PredictionSettings) -> Self {
        let radii = program
            .objects
            .iter()
            .map(|o| {
                let shapes = program.scene.frames.get(o.frame).map_or(&[][..], |f| &f.shapes[..]);
                shapes.iter().fold(0.0, |r: f64, s| {
                    let centre = s.origin.translation.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let half_diagonal = 0.5 * s.geometry.size().iter().map(|v| v * v).sum::<f64>().sqrt();
                    r.max(centre + half_diagonal)
                })
            })
            .collect();
        let count = program.objects.len();
        Self {
            settings,
            tracks: vec![Track::default(); count],
            radii,
            robot: RobotContact::new(program),
            was_moving: vec![false; count],
            pushed_by_robot: vec![false; count],
        }
    }

    /// Whether object `o` may touch another object at the poses `objects` (their bounding
    /// spheres, grown by [`CONTACT_MARGIN`], overlap), or its motion began under the robot's
    /// touch (see [`ObjectMotion::sense_robot`]).
    pub(super) fn touching(&self, o: usize, objects: &[Pose]) -> bool {
        if self.pushed_by_robot.get(o).copied().unwrap_or(false) {
            return true;
        }
        let (Some(me), Some(r)) = (objects.get(o), self.radii.get(o)) else { return false };
        objects.iter().zip(&self.radii).enumerate().any(|(p, (other, rp))| {
            let d2: f64 = me.translation.iter().zip(&other.translation).map(|(a, b)| (a - b) * (a - b)).sum();
            p != o && d2.sqrt() < r + rp + CONTACT_MARGIN
        })
    }

    /// Notes, for every object whose velocity has just become significant, whether the robot
    /// touches it at the measured configuration `q` (the objects at `objects`): such a motion
    /// is the robot's push, until the object comes to rest. The robot's forward kinematics
    /// runs only in a cycle where some object starts to move.
    ///
    /// # Real-time
    /// No allocation.
    pub(super) fn sense_robot(&mut self, q: &[f64], objects: &[Pose]) {
        let mut posed = false;
        for o in 0..self.tracks.len() {
            let moving = self.velocity(o) != [0.0; 3];
            if moving && !self.was_moving[o] {
                self.pushed_by_robot[o] = match (&mut self.robot, objects.get(o)) {
                    (Some(RobotContact { kin, shapes, table, frames, object_frames }), Some(pose)) => {
                        if !posed {
                            kin.update_robot_poses(q, table);
                            posed = true;
                        }
                        let object_frame = object_frames[o];
                        kin.set_object_pose(o, pose, table);
                        frames.iter().any(|&f| shapes.within(f, object_frame, table, ROBOT_CONTACT_MARGIN))
                    }
                    _ => false,
                };
            } else if !moving {
                self.pushed_by_robot[o] = false;
            }
            self.was_moving[o] = moving;
        }
    }

    /// Forgets every estimate (a new run).
    pub(super) fn reset(&mut self) {
        self.tracks.fill(Track::default());
        self.was_moving.fill(false);
        self.pushed_by_robot.fill(false);
    }

    /// Takes in object `o`'s sensed move from `before` to `after` over `delta` seconds.
    pub(super) fn observe(&mut self, o: usize, before: &Pose, after: &Pose, delta: f64) {
        let window = self.settings.window;
        let Some(t) = self.tracks.get_mut(o) else { return };
        if !(delta > 0.0) || !(window > 0.0) {
            return;
        }
        if t.s0 == 0.0 {
            // The first sample: `before`, at τ = 0.
            t.s0 = 1.0;
            t.sx = before.translation;
        }
        let b = t.slope();
        let mut spread = 0.0;
        for i in 0..3 {
            let dev = after.translation[i] - before.translation[i] - b[i] * delta;
            spread += dev * dev;
        }
        let w = 1.0 - (-delta / window).exp();
        t.diffusion += w * (spread / delta - t.diffusion);
        t.weight += w * (1.0 - t.weight);
        // Age the sums by δ (every τ becomes τ − δ) and decay them, then add the new sample.
        let decay = 1.0 - w;
        t.s2 = decay * (t.s2 - 2.0 * delta * t.s1 + delta * delta * t.s0);
        t.s1 = decay * (t.s1 - delta * t.s0);
        t.s0 = decay * t.s0 + 1.0;
        for i in 0..3 {
            t.s1x[i] = decay * (t.s1x[i] - delta * t.sx[i]);
            t.sx[i] = decay * t.sx[i] + after.translation[i];
        }
    }

    /// The velocity object `o` is predicted with [m/s] (zero when it does not stand out of
    /// the noise).
    pub(super) fn velocity(&self, o: usize) -> [f64; 3] {
        let Some(track) = self.tracks.get(o) else { return [0.0; 3] };
        let b = track.slope();
        let speed2: f64 = b.iter().map(|v| v * v).sum();
        if !(speed2 > MIN_SPEED * MIN_SPEED) || !(track.weight > 0.0) {
            return [0.0; 3];
        }
        // The window the samples span so far: `W·T` (the track's age while it is young).
        let (diffusion, span) = (track.diffusion / track.weight, track.weight * self.settings.window);
        let z2 = self.settings.significance * self.settings.significance;
        let ratio = if diffusion > 0.0 { 2.0 * span * speed2 / diffusion } else { f64::INFINITY };
        let scale = ((ratio - z2) / (3.0 * z2)).clamp(0.0, 1.0);
        b.map(|v| v * scale)
    }

    /// `pose` moved on by object `o`'s predicted velocity for `horizon` seconds (at most the
    /// longest look-ahead).
    pub(super) fn predict(&self, o: usize, pose: &Pose, horizon: f64) -> Pose {
        let h = horizon.clamp(0.0, self.settings.max_horizon);
        let v = self.velocity(o);
        let mut p = *pose;
        for i in 0..3 {
            p.translation[i] += v[i] * h;
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: [f64; 3]) -> Pose {
        Pose { translation: x, rotation: [1.0, 0.0, 0.0, 0.0] }
    }

    /// Feeds `steps` cycles of `dt` of positions from `path(t)`.
    fn track(path: impl Fn(usize) -> [f64; 3], steps: usize, dt: f64) -> ObjectMotion {
        let mut m = ObjectMotion {
            settings: PredictionSettings::default(),
            tracks: vec![Track::default()],
            radii: vec![0.0],
            robot: None,
            was_moving: vec![false],
            pushed_by_robot: vec![false],
        };
        for k in 1..=steps {
            m.observe(0, &at(path(k - 1)), &at(path(k)), dt);
        }
        m
    }

    /// A small deterministic pseudo-random sequence (an LCG) of standard normals (Box–Muller).
    fn normals(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        move || {
            let mut uniform = || {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            let (a, b) = (uniform(), uniform());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        }
    }

    #[test]
    fn a_steady_motion_is_predicted_at_its_velocity() {
        let dt = 0.01;
        let m = track(|k| [0.1 * k as f64 * dt, -0.05 * k as f64 * dt, 0.0], 20, dt);
        let v = m.velocity(0);
        assert!((v[0] - 0.1).abs() < 1e-6 && (v[1] + 0.05).abs() < 1e-6 && v[2].abs() < 1e-12, "{v:?}");
        let p = m.predict(0, &at([1.0, 0.0, 0.0]), 2.0);
        assert!((p.translation[0] - 1.2).abs() < 1e-5, "{p:?}");
        // The look-ahead is bounded.
        let far = m.predict(0, &at([0.0; 3]), 100.0);
        assert!((far.translation[0] - 0.3).abs() < 1e-5, "{far:?}");
    }

    #[test]
    fn an_object_at_rest_is_not_moved() {
        let m = track(|_| [0.4, 0.2, 0.1], 100, 0.01);
        assert_eq!(m.velocity(0), [0.0; 3]);
        assert_eq!(m.predict(0, &at([0.4, 0.2, 0.1]), 1.0).translation, [0.4, 0.2, 0.1]);
    }

    #[test]
    fn a_random_walk_is_hardly_predicted_and_a_steady_motion_under_noise_is() {
        // σ = 0.05 m/√s per axis at 100 Hz: over 40 seeds the predicted speed stays far below
        // the walk's raw averaged velocity (≈ σ/√(2T) = 0.065 m/s per axis).
        let dt: f64 = 0.01;
        let mut worst: f64 = 0.0;
        for seed in 0..40 {
            let mut n = normals(seed);
            let mut x = [0.0; 3];
            let path: Vec<[f64; 3]> = (0..300)
                .map(|_| {
                    x = x.map(|v| v + 0.05 * dt.sqrt() * n());
                    x
                })
                .collect();
            let m = track(|k| path[k], 299, dt);
            worst = worst.max(m.velocity(0).iter().map(|v| v * v).sum::<f64>().sqrt());
        }
        eprintln!("random walk: predicted at up to {worst} m/s");
        assert!(worst < 0.04, "a random walk was predicted at up to {worst} m/s");
        // 0.1 m/s along x with 1 mm of sensor noise at 33 Hz: the velocity stands out, and
        // within 3 mm/s (over 2 s, 6 mm of the predicted position) of the true one.
        let dt = 0.03;
        for seed in 0..20 {
            let mut n = normals(100 + seed);
            let noisy: Vec<[f64; 3]> =
                (0..60).map(|k| [0.1 * k as f64 * dt + 1e-3 * n(), 1e-3 * n(), 1e-3 * n()]).collect();
            let v = track(|k| noisy[k], 59, dt).velocity(0);
            assert!((v[0] - 0.1).abs() < 3e-3 && v[1].abs() < 3e-3 && v[2].abs() < 3e-3, "seed {seed}: {v:?}");
        }
    }

    #[test]
    fn a_jump_is_not_taken_for_a_motion() {
        // At rest, then put 10 cm away in one cycle, then at rest again.
        let dt = 0.01;
        let m = track(|k| if k < 100 { [0.0; 3] } else { [0.1, 0.0, 0.0] }, 101, dt);
        assert_eq!(m.velocity(0), [0.0; 3]);
        let later = track(|k| if k < 100 { [0.0; 3] } else { [0.1, 0.0, 0.0] }, 160, dt);
        assert_eq!(later.velocity(0), [0.0; 3]);
        // ... nor right after the track began (a few samples, then the jump), at 33 Hz.
        for before in 1..6 {
            let young = track(|k| if k <= before { [0.0; 3] } else { [0.0, 0.1, 0.0] }, before + 1, 0.03);
            assert_eq!(young.velocity(0), [0.0; 3], "{before} samples before the jump");
        }
    }

    /// A tool (a 2 cm sphere) on a prismatic x joint and a 6 cm box, at rest at x = 0.5.
    fn tool_and_box() -> Program {
        use crate::program::{
            FORMAT_VERSION, Frame, Geometry, Joint, JointKind, Object, Options, Robot, RobotModel, Scene, Shape,
            SourceInfo,
        };
        let frame = |name: &str, parent, joint, object, shapes| Frame {
            name: name.into(),
            parent,
            origin: Pose::IDENTITY,
            joint,
            object,
            shapes,
        };
        let sphere = Shape { geometry: Geometry::Sphere { radius: 0.02 }, origin: Pose::IDENTITY };
        let cube = Shape { geometry: Geometry::Box { half_extents: [0.03; 3] }, origin: Pose::IDENTITY };
        Program {
            format_version: FORMAT_VERSION,
            source: SourceInfo { root: "test".into(), hash: String::new() },
            scene: Scene {
                frames: vec![
                    frame("world", None, None, None, vec![]),
                    frame("bot.tool", Some(0), Some(0), None, vec![sphere]),
                    frame("box", Some(0), None, Some(0), vec![cube]),
                ],
            },
            robots: vec![Robot {
                name: "bot".into(),
                model: RobotModel::Point { dim: 1 },
                base_frame: 0,
                joints: vec![0],
            }],
            joints: vec![Joint {
                name: "bot.x".into(),
                kind: JointKind::Prismatic,
                axis: [1.0, 0.0, 0.0],
                lower: -2.0,
                upper: 2.0,
                max_velocity: f64::INFINITY,
                max_acceleration: f64::INFINITY,
                home: 0.0,
                frame: 1,
            }],
            mimics: vec![],
            dofs: vec![],
            objects: vec![Object { name: "box".into(), frame: 2, initial_pose: at([0.5, 0.0, 0.0]) }],
            phases: vec![],
            repeat_from: None,
            options: Options::default(),
            scenarios: vec![],
        }
    }

    #[test]
    fn a_box_the_robot_pushes_is_not_predicted_and_one_that_moves_on_its_own_is() {
        let program = tool_and_box();
        let dt = 0.03;
        // The box moves at 0.1 m/s along x. Pushed: the tool is right behind it from the start
        // (its sphere touches the box's face). On its own: the tool catches up from 10 cm
        // behind and touches it only after 20 cycles — still its own motion, still predicted.
        for (pushed, gap) in [(true, [0.0; 30]), (false, std::array::from_fn(|k| if k < 20 { 0.1 } else { 0.0 }))] {
            let mut m = ObjectMotion::new(&program, PredictionSettings::default());
            let mut objects = vec![at([0.5, 0.0, 0.0])];
            for k in 1..=30 {
                let before = objects[0];
                objects[0] = at([0.5 + 0.1 * k as f64 * dt, 0.0, 0.0]);
                m.observe(0, &before, &objects[0], dt);
                let tool = objects[0].translation[0] - 0.03 - 0.02 - gap[k - 1];
                m.sense_robot(&[tool], &objects);
            }
            assert!((m.velocity(0)[0] - 0.1).abs() < 1e-6, "{:?}", m.velocity(0));
            assert_eq!(m.touching(0, &objects), pushed, "pushed {pushed}");
        }
        // Once the pushed box comes to rest, a later motion is judged afresh.
        let mut m = ObjectMotion::new(&program, PredictionSettings::default());
        let mut objects = vec![at([0.5, 0.0, 0.0])];
        for k in 1..=200 {
            let before = objects[0];
            let x = if k <= 30 {
                0.5 + 0.1 * k as f64 * dt
            } else if k <= 130 {
                0.59
            } else {
                0.59 + 0.1 * (k - 130) as f64 * dt
            };
            objects[0] = at([x, 0.0, 0.0]);
            m.observe(0, &before, &objects[0], dt);
            let tool = if k <= 30 { x - 0.05 } else { 0.0 };
            m.sense_robot(&[tool], &objects);
            if k == 130 {
                assert_eq!(m.velocity(0), [0.0; 3], "at rest after 3 s");
            }
        }
        assert!(m.velocity(0)[0] > 0.05 && !m.touching(0, &objects));
    }
}
