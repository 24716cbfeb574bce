//! The compiled program: plain serde data, the contract between compiler and runtime.
//!
//! A [`Program`] holds the scene (a frame tree with joints and collision shapes), the
//! configuration layout (robot joints in order, then manipulation DOFs), the sensed objects,
//! the phases with their constraints (each a typed [`FeatureGraph`]), and the options. It is
//! written by `secmpc compile` as JSON and can be loaded by a host that embeds only the
//! runtime. [`Program::validate`] checks every index and every graph's types, so a hand-edited
//! or corrupted file gives an error, never a panic later.
//!
//! Conventions: lengths in metres, angles in radians, times in seconds; quaternions are
//! `[w, x, y, z]`; rotation matrices are stored column-major (`[r00, r10, r20, r01, ...]`).

use serde::{Deserialize, Serialize};

/// Version of this format; bumped on every incompatible change. Version 2 added
/// [`Program::mimics`] and typed events ([`EventKind`]); a version-1 file without events
/// (which has no mimics) still loads. Version 3 added convex shapes ([`Geometry::Convex`],
/// the hulls of URDF collision meshes), [`Op::Clearance`], random scenario values ([`Value`])
/// and the `drift` action; older files have none of them (a fixed scenario value is written
/// as before) and still load.
pub const FORMAT_VERSION: u32 = 3;

/// The oldest format version this runtime reads.
pub const OLDEST_FORMAT_VERSION: u32 = 1;

/// A compiled skeleton, ready to be executed by the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Program {
    pub format_version: u32,
    /// The root source file's name and a hash of all sources (FNV-1a, hex).
    pub source: SourceInfo,
    pub scene: Scene,
    /// The robots, whose joints make up the configuration.
    pub robots: Vec<Robot>,
    /// The robot joints, in configuration order.
    pub joints: Vec<Joint>,
    /// Joints that follow a configuration joint (URDF `<mimic>`); not coordinates.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mimics: Vec<MimicJoint>,
    /// Manipulation DOFs, following the joints in the configuration.
    pub dofs: Vec<Dof>,
    pub objects: Vec<Object>,
    pub phases: Vec<Phase>,
    /// `Some(k)`: phases `k..` repeat forever (a `repeat { }` skeleton).
    pub repeat_from: Option<usize>,
    pub options: Options,
    /// Scripted perturbations for the built-in plant, by name.
    #[serde(default)]
    pub scenarios: Vec<Scenario>,
}

/// Where a program came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceInfo {
    pub root: String,
    pub hash: String,
}

/// A place in the `.seq` sources, shown as `file:line:col`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceLoc {
    pub file: String,
    pub line: u32,
    pub column: u32,
}

impl std::fmt::Display for SourceLoc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.column)
    }
}

/// A rigid transform: translation [m] and unit quaternion `[w, x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose { translation: [0.0; 3], rotation: [1.0, 0.0, 0.0, 0.0] };

    /// The pose a fraction `w` ∈ [0, 1] of the way from `self` to `other`: the translation
    /// linearly, the rotation by normalised linear interpolation of the quaternions (on the
    /// shorter arc). Exact at `w = 0` and `w = 1`.
    pub fn interpolate(&self, other: &Pose, w: f64) -> Pose {
        let (a, b) = (self.rotation, other.rotation);
        let sign = if a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>() < 0.0 { -1.0 } else { 1.0 };
        let mut q = [0.0; 4];
        for i in 0..4 {
            q[i] = (1.0 - w) * a[i] + w * sign * b[i];
        }
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let rotation = if norm > 1e-12 { q.map(|v| v / norm) } else { a };
        let mut translation = [0.0; 3];
        for i in 0..3 {
            translation[i] = (1.0 - w) * self.translation[i] + w * other.translation[i];
        }
        Pose { translation, rotation }
    }

    /// Whether `other` lies within `distance` [m] of this pose's translation and within
    /// `angle` [rad] of its rotation (both normalised): `|t − t'| ≤ distance` and the angle of
    /// the rotation between them, `2·acos|⟨q, q'⟩|`, at most `angle`.
    pub fn within(&self, other: &Pose, distance: f64, angle: f64) -> bool {
        let d2: f64 = self.translation.iter().zip(&other.translation).map(|(a, b)| (a - b) * (a - b)).sum();
        let cos_half: f64 = self.rotation.iter().zip(&other.rotation).map(|(a, b)| a * b).sum();
        d2 <= distance * distance && cos_half.abs() >= (0.5 * angle.min(std::f64::consts::PI)).cos()
    }

    /// The same pose with its rotation quaternion scaled to unit length (a sensed pose need
    /// not be normalised; the controller rejects one with a zero or non-finite quaternion).
    pub fn normalised(&self) -> Pose {
        let n = self.rotation_norm();
        Pose { translation: self.translation, rotation: self.rotation.map(|v| v / n) }
    }

    /// The Euclidean norm of the rotation quaternion (1 for a normalised pose).
    pub fn rotation_norm(&self) -> f64 {
        self.rotation.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// A pure translation.
    pub fn from_translation(t: [f64; 3]) -> Pose {
        Pose { translation: t, rotation: [1.0, 0.0, 0.0, 0.0] }
    }
}

/// The frame tree. `frames[0]` is the world; every frame's parent precedes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub frames: Vec<Frame>,
}

/// A robot: a model and the joints and frames it contributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    pub name: String,
    pub model: RobotModel,
    /// The frame the robot is mounted on (its base link).
    pub base_frame: usize,
    /// Indices of its joints in `Program::joints`.
    pub joints: Vec<usize>,
}

/// Where a robot's kinematics came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum RobotModel {
    /// A URDF file (path as written in the source).
    Urdf { path: String },
    /// A point on 1 to 3 prismatic joints along x, y, z.
    Point { dim: u8 },
    /// A quadrotor modelled as a point mass on three prismatic joints.
    Quadrotor,
}

/// One frame of the tree. Its pose is `parent ∘ origin ∘ joint motion`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// `world`, `panda.hand`, `stick`, `red`, ...
    pub name: String,
    pub parent: Option<usize>,
    /// Fixed transform from the parent frame (for an object: its initial pose in the world).
    pub origin: Pose,
    /// The joint that moves this frame relative to `origin`, as an index into `joints`.
    pub joint: Option<usize>,
    /// The object this frame is, as an index into `objects` (its pose is sensed).
    pub object: Option<usize>,
    /// Collision shapes, in this frame's coordinates.
    pub shapes: Vec<Shape>,
}

/// A robot joint: one coordinate of the configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// `panda.joint1`, `bot.x`, ...
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame (after `origin`).
    pub axis: [f64; 3],
    /// Position limits [rad or m]; infinite for continuous joints (`"inf"` in JSON).
    #[serde(with = "ext_f64")]
    pub lower: f64,
    #[serde(with = "ext_f64")]
    pub upper: f64,
    /// Speed limit [rad/s or m/s]; infinite if unknown.
    #[serde(with = "ext_f64")]
    pub max_velocity: f64,
    /// Acceleration limit `|q̈| ≤ max_acceleration` [rad/s² or m/s²]; infinite if unknown
    /// (and in files written before the field existed, which still load).
    #[serde(with = "ext_f64", default = "unlimited", skip_serializing_if = "is_unlimited")]
    pub max_acceleration: f64,
    /// Home position, the target of the home pull in the waypoint problem.
    pub home: f64,
    /// The frame this joint moves.
    pub frame: usize,
}

/// A joint that follows a configuration joint: its position is
/// `q = multiplier · q_driver + offset` [rad or m], so it is no coordinate of its own. A mimic
/// of a mimic is stored resolved: `driver` is always a configuration joint. The mimic's own
/// position limits are folded into the driver's limits by the compiler.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MimicJoint {
    /// `panda.panda_finger_joint2`, ...
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame (after `origin`).
    pub axis: [f64; 3],
    /// The configuration joint it follows, as an index into `joints`.
    pub driver: usize,
    /// Gain on the driver's position [1, or m/rad and rad/m across kinds].
    pub multiplier: f64,
    /// Position at a zero driver position [rad or m].
    pub offset: f64,
    /// The frame this joint moves (no configuration joint moves it too).
    pub frame: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
}

/// A collision shape placed in its frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    pub geometry: Geometry,
    pub origin: Pose,
}

/// Shape geometry. Capsules and cylinders lie along their local z axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Geometry {
    Box {
        half_extents: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// A convex polytope given by its vertices in the shape's frame [m] (the convex hull of a
    /// URDF collision mesh; at least 4 points, not all in a plane).
    Convex {
        vertices: Vec<[f64; 3]>,
    },
}

impl Geometry {
    /// Full extents of the axis-aligned bounding box in the shape's frame [m].
    pub fn size(&self) -> [f64; 3] {
        match *self {
            Geometry::Box { half_extents: h } => [2.0 * h[0], 2.0 * h[1], 2.0 * h[2]],
            Geometry::Sphere { radius: r } => [2.0 * r; 3],
            Geometry::Capsule { radius: r, half_length: h } => [2.0 * r, 2.0 * r, 2.0 * (h + r)],
            Geometry::Cylinder { radius: r, half_length: h } => [2.0 * r, 2.0 * r, 2.0 * h],
            Geometry::Convex { ref vertices } => {
                let mut size = [0.0; 3];
                for (k, s) in size.iter_mut().enumerate() {
                    let (lo, hi) = vertices
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v[k]), hi.max(v[k])));
                    *s = if hi >= lo { hi - lo } else { 0.0 };
                }
                size
            }
        }
    }
}

/// A manipulation DOF: a decision variable shared by the waypoints, e.g. where a pushed object
/// will end up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dof {
    /// `push.place`, ...
    pub name: String,
    pub kind: DofKind,
    /// Bounds per coordinate (infinite if none were declared).
    #[serde(with = "ext_f64_vec")]
    pub lower: Vec<f64>,
    #[serde(with = "ext_f64_vec")]
    pub upper: Vec<f64>,
    /// The initial value, evaluated once on the first cycle (objects at their sensed poses,
    /// robot at home). A pose DOF's coordinates are translation then rotation vector.
    pub init: Option<FeatureGraph>,
    pub at: SourceLoc,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DofKind {
    Scalar,
    Vec2,
    Vec3,
    /// Translation (3) and rotation vector (3).
    Pose,
}

impl DofKind {
    /// Number of coordinates in the configuration.
    pub fn dim(self) -> usize {
        match self {
            DofKind::Scalar => 1,
            DofKind::Vec2 => 2,
            DofKind::Vec3 => 3,
            DofKind::Pose => 6,
        }
    }

    /// The value type a graph sees when it reads this DOF.
    pub fn value_type(self) -> ValueType {
        match self {
            DofKind::Scalar => ValueType::Vec(1),
            DofKind::Vec2 => ValueType::Vec(2),
            DofKind::Vec3 => ValueType::Vec(3),
            DofKind::Pose => ValueType::Pose,
        }
    }
}

/// A sensed object: its pose is an input refreshed every cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    pub name: String,
    pub frame: usize,
    /// The pose declared in the source (the plant's initial pose; the controller uses sensing).
    pub initial_pose: Pose,
}

/// One phase of the skeleton.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Phase {
    /// `push.contact`, ...
    pub name: String,
    pub at: SourceLoc,
    /// Constraints on the configuration at the end of the phase.
    pub waypoint: Vec<Constraint>,
    /// Constraints that hold throughout the phase.
    pub running: Vec<Constraint>,
    /// Soft costs on the waypoint: `weight · |graph|²`.
    pub costs: Vec<Cost>,
    /// How objects behave during this phase (from its start waypoint on).
    pub modes: Vec<ModeChange>,
    /// Emitted when the phase's waypoint is reached.
    pub events: Vec<Event>,
    /// Where backtracking out of this phase goes (default: the previous phase).
    pub restart: Option<usize>,
}

/// A constraint `graph == 0` or `graph <= 0`, scaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Constraint {
    /// A label from the source, or a generated `phase/waypoint#1`.
    pub name: String,
    pub at: SourceLoc,
    /// The source text of the constraint, for messages.
    pub text: String,
    pub kind: ConstraintKind,
    pub graph: FeatureGraph,
    /// Multiplies the residual in the solvers.
    pub scale: f64,
    /// Overrides the phase-management tolerance for this constraint (unscaled units).
    pub tolerance: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// `graph == 0`
    Eq,
    /// `graph <= 0` (element-wise)
    Ineq,
}

impl ConstraintKind {
    /// How far a residual is from satisfying the constraint, in its units: `max |h|` for an
    /// equality, `max(0, g)` for an inequality (0 when it holds exactly).
    pub fn violation(self, residual: &[f64]) -> f64 {
        let eq = self == ConstraintKind::Eq;
        residual.iter().map(|r| if eq { r.abs() } else { r.max(0.0) }).fold(0.0, f64::max)
    }
}

/// A soft cost `weight · |graph|²` on a waypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cost {
    pub name: String,
    pub at: SourceLoc,
    pub graph: FeatureGraph,
    pub weight: f64,
}

/// An object's mode from the start of a phase on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModeChange {
    pub object: usize,
    pub mode: Mode,
}

/// How an object enters the waypoint problem (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Mode {
    /// Rigidly attached to a frame; the relative pose is a decision variable.
    Attached { frame: usize },
    /// Sliding on a surface frame (or the world's xy plane): planar pose per waypoint.
    Sliding { surface: Option<usize> },
    /// Resting wherever the last waypoint put it.
    Released,
}

/// The mode of one object at one phase, and the phase whose `mode` statement set it (its
/// start waypoint, the one before, is the switch).
///
/// The one reading of modes that the compiler, the evaluator and the problems share:
/// - `mode: None`: never moved by a mode, always at its sensed pose;
/// - `Attached`/`Sliding`: moved by a decision variable (a relative grasp pose, planar slide
///   poses) from the switch waypoint on;
/// - `Released`: resting where the switch waypoint put it — a rest pose tied to the previous
///   mode in the waypoint problem, the sensed pose on the measured state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ModeState {
    pub mode: Option<Mode>,
    pub since: Option<usize>,
}

impl ModeState {
    /// Whether decision variables can move the object at this phase (attached, sliding, or
    /// released after a mode that moved it: its rest pose is where that mode left it).
    pub fn moved_by_decisions(&self, previous: Option<Mode>) -> bool {
        match self.mode {
            Some(Mode::Attached { .. } | Mode::Sliding { .. }) => true,
            Some(Mode::Released) => previous.is_some_and(|m| m != Mode::Released),
            None => false,
        }
    }
}

/// Every object's [`ModeState`] at each phase of a sequence, stored as each object's mode
/// changes (so its memory is linear in the phases plus the changes, not their product).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModeTimeline {
    phases: usize,
    /// Per object, `(phase, mode)` for every change, in phase order.
    changes: Vec<Vec<(usize, Mode)>>,
}

impl ModeTimeline {
    /// Number of phases.
    pub fn len(&self) -> usize {
        self.phases
    }

    /// Whether there are no phases.
    pub fn is_empty(&self) -> bool {
        self.phases == 0
    }

    /// Number of objects.
    pub fn objects(&self) -> usize {
        self.changes.len()
    }

    /// The mode in force for `object` at phase `phase` (the last change at or before it);
    /// the default (none) for an object or phase out of range.
    pub fn get(&self, phase: usize, object: usize) -> ModeState {
        let Some(changes) = self.changes.get(object).filter(|_| phase < self.phases) else {
            return ModeState::default();
        };
        match changes.partition_point(|&(k, _)| k <= phase) {
            0 => ModeState::default(),
            i => ModeState { mode: Some(changes[i - 1].1), since: Some(changes[i - 1].0) },
        }
    }
}

/// The [`ModeTimeline`] of a sequence: `phases` yields, in order, each phase's mode changes
/// `(object, mode)`; a mode lasts until the object's next change. Objects out of range are
/// ignored.
pub fn mode_timeline<P, C>(objects: usize, phases: P) -> ModeTimeline
where
    P: IntoIterator<Item = C>,
    C: IntoIterator<Item = (usize, Mode)>,
{
    let mut timeline = ModeTimeline { phases: 0, changes: vec![Vec::new(); objects] };
    for (k, changes) in phases.into_iter().enumerate() {
        for (o, mode) in changes {
            if let Some(list) = timeline.changes.get_mut(o) {
                // A second change of the same object in one phase replaces the first.
                if list.last().is_some_and(|&(j, _)| j == k) {
                    list.pop();
                }
                list.push((k, mode));
            }
        }
        timeline.phases = k + 1;
    }
    timeline
}

/// An event the host acts on when a phase's waypoint is reached, e.g. `close(panda.tcp)`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Event {
    pub kind: EventKind,
    /// The frames it names (a gripper's for `close` and `open`).
    pub frames: Vec<usize>,
}

/// What an event means. The compiler checks every `emit` against these: `close` and `open`
/// are built in (one frame, the gripper); other kinds are declared in the program with
/// `event NAME(PARAM: frame, …)` and are the host's to interpret.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum EventKind {
    /// Close the gripper at the frame (grasp what is between its fingers).
    Close,
    /// Open the gripper at the frame (release what it holds).
    Open,
    /// A host-defined event, by its declared name.
    Host { name: String },
}

impl EventKind {
    /// The names of the built-in kinds.
    pub const BUILT_IN: [&'static str; 2] = ["close", "open"];

    /// The kind's name as written in `emit NAME(...)`.
    pub fn name(&self) -> &str {
        match self {
            EventKind::Close => "close",
            EventKind::Open => "open",
            EventKind::Host { name } => name,
        }
    }

    /// How many frames a built-in kind names (`None`: host-defined, as declared).
    pub fn frames(&self) -> Option<usize> {
        match self {
            EventKind::Close | EventKind::Open => Some(1),
            EventKind::Host { .. } => None,
        }
    }

    /// The built-in kind called `name`, if any.
    pub fn built_in(name: &str) -> Option<EventKind> {
        match name {
            "close" => Some(EventKind::Close),
            "open" => Some(EventKind::Open),
            _ => None,
        }
    }
}

/// Controller options from the `options { }` block; each has a documented default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Options {
    /// α: weight of the integrated squared acceleration against total time [s³].
    pub alpha: f64,
    /// H: horizon of the short path [s].
    pub horizon: f64,
    /// Step of the short path [s].
    pub step: f64,
    /// ε: below this time to the next waypoint the timing is frozen, unless the waypoint moves [s].
    pub cutoff: f64,
    /// θ̂: tolerance of the waypoint check for phase progression (scaled residual units).
    pub waypoint_tol: f64,
    /// θ̄: tolerance of the running check for backtracking (scaled residual units).
    pub running_tol: f64,
    /// r: the start-state filter radius [joint-space norm].
    pub filter_radius: f64,
    /// Weight of the pull towards the home pose in the waypoint problem (default 0.05). It
    /// resolves a redundant arm's self-motion: at 0.01, over a plan of several grasps and
    /// places each waypoint's posture drifted along the self-motion from the last one until
    /// a wrist sat at its limit and a nudged object could no longer be reached (`stack`
    /// under `rand_nudged`: 24 of 30; at 0.05: 30 of 30).
    pub home_weight: f64,
    /// Weight of the squared motion between consecutive waypoints.
    pub motion_weight: f64,
    /// Weight of the squared displacement (dx, dy, yaw) of a sliding object: among the
    /// placements that satisfy the constraints, the smallest, straightest push.
    pub slide_weight: f64,
    /// Weight of the short path's integrated squared acceleration against its integrated
    /// squared tracking error (eq. 18's α) [s⁴]. The paper writes the timing's α there; with
    /// that the path lags the timing-optimal reference it only has to bend where running
    /// constraints require. The authors' code weights the equivalent of 0.001.
    pub path_smoothness: f64,
    /// τ_init: the duration a re-initialised phase is given [s].
    pub tau_init: f64,
    /// τ_max: the longest duration the timing problem gives one phase [s]. A phase timed at
    /// this cap is reported (`Warning::DurationCapped`): its optimum is longer.
    pub tau_max: f64,
    /// How many phases ahead the waypoint and timing problems plan (the planning window).
    pub lookahead: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            alpha: 1.0,
            horizon: 1.0,
            step: 0.1,
            cutoff: 0.1,
            waypoint_tol: 0.02,
            running_tol: 0.05,
            filter_radius: 0.02,
            home_weight: 0.05,
            motion_weight: 1.0,
            slide_weight: 0.01,
            path_smoothness: 0.001,
            tau_init: 1.0,
            tau_max: 100.0,
            lookahead: 4,
        }
    }
}

/// The values an option admits: a range, open or closed at its lower end, of real or whole
/// numbers. Every option has one, so no value can make the controller's problems unbounded
/// (a horizon of 10¹² s would be 10¹³ short-path steps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptionDomain {
    pub min: f64,
    pub max: f64,
    /// Whether `min` itself is excluded (`(min, max]`).
    pub min_exclusive: bool,
    /// Whole numbers only.
    pub whole: bool,
}

impl OptionDomain {
    /// `(0, max]`.
    const fn positive(max: f64) -> Self {
        Self { min: 0.0, max, min_exclusive: true, whole: false }
    }

    /// `[min, max]`.
    const fn range(min: f64, max: f64) -> Self {
        Self { min, max, min_exclusive: false, whole: false }
    }

    /// The whole numbers `1..=max`.
    const fn count(max: f64) -> Self {
        Self { min: 1.0, max, min_exclusive: false, whole: true }
    }

    /// Whether `v` lies in the domain.
    #[must_use]
    pub fn admits(self, v: f64) -> bool {
        let above = if self.min_exclusive { v > self.min } else { v >= self.min };
        v.is_finite() && above && v <= self.max && (!self.whole || v.fract() == 0.0)
    }

    /// The domain in words, for messages: "in (0, 10]", "a whole number from 1 to 256".
    #[must_use]
    pub fn describe(self) -> String {
        if self.whole {
            format!("a whole number from {} to {}", self.min, self.max)
        } else {
            format!("in {}{}, {}]", if self.min_exclusive { "(" } else { "[" }, self.min, self.max)
        }
    }
}

/// The most short-path steps (`horizon / step`) a program may ask for.
pub const MAX_SHORT_PATH_STEPS: usize = 500;

/// One option's value, by reference.
enum OptionSlot<'o> {
    Real(&'o mut f64),
    Count(&'o mut usize),
}

/// Every option: its name in `options { }`, its domain and its field — the one table the
/// compiler (names, domains, diagnostics) and [`Program::validate`] read.
type OptionField = (&'static str, OptionDomain, for<'o> fn(&'o mut Options) -> OptionSlot<'o>);

const OPTION_FIELDS: [OptionField; 14] = [
    ("alpha", OptionDomain::positive(1e6), |o| OptionSlot::Real(&mut o.alpha)),
    ("horizon", OptionDomain::positive(10.0), |o| OptionSlot::Real(&mut o.horizon)),
    ("step", OptionDomain::range(1e-3, 1.0), |o| OptionSlot::Real(&mut o.step)),
    ("cutoff", OptionDomain::range(0.0, 10.0), |o| OptionSlot::Real(&mut o.cutoff)),
    ("waypoint_tol", OptionDomain::positive(10.0), |o| OptionSlot::Real(&mut o.waypoint_tol)),
    ("running_tol", OptionDomain::positive(10.0), |o| OptionSlot::Real(&mut o.running_tol)),
    ("filter_radius", OptionDomain::range(0.0, 10.0), |o| OptionSlot::Real(&mut o.filter_radius)),
    ("home_weight", OptionDomain::range(0.0, 1e6), |o| OptionSlot::Real(&mut o.home_weight)),
    ("motion_weight", OptionDomain::range(0.0, 1e6), |o| OptionSlot::Real(&mut o.motion_weight)),
    ("slide_weight", OptionDomain::range(0.0, 1e6), |o| OptionSlot::Real(&mut o.slide_weight)),
    ("path_smoothness", OptionDomain::range(0.0, 1e3), |o| OptionSlot::Real(&mut o.path_smoothness)),
    ("tau_init", OptionDomain::range(0.01, 100.0), |o| OptionSlot::Real(&mut o.tau_init)),
    ("tau_max", OptionDomain::range(0.1, 1e4), |o| OptionSlot::Real(&mut o.tau_max)),
    ("lookahead", OptionDomain::count(256.0), |o| OptionSlot::Count(&mut o.lookahead)),
];

/// Each option's domain, by name (for documentation and diagnostics).
pub fn option_domain(name: &str) -> Option<OptionDomain> {
    OPTION_FIELDS.iter().find(|f| f.0 == name).map(|f| f.1)
}

/// Why [`Options::set`] refused a value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OptionError {
    /// No option of that name.
    Unknown,
    /// The value is outside the option's domain.
    OutOfDomain(OptionDomain),
}

impl Options {
    /// The option names, in documentation order.
    pub fn names() -> impl Iterator<Item = &'static str> {
        OPTION_FIELDS.iter().map(|f| f.0)
    }

    /// Sets option `name` to `value`.
    ///
    /// # Errors
    /// An unknown name, or a value outside the option's domain (the option is unchanged).
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), OptionError> {
        let (_, domain, field) = OPTION_FIELDS.iter().find(|f| f.0 == name).ok_or(OptionError::Unknown)?;
        if !domain.admits(value) {
            return Err(OptionError::OutOfDomain(*domain));
        }
        match field(self) {
            OptionSlot::Real(v) => *v = value,
            OptionSlot::Count(v) => *v = value as usize,
        }
        Ok(())
    }

    /// The name of the first option outside its domain, if any, or `horizon` if the horizon
    /// is shorter than one step or longer than [`MAX_SHORT_PATH_STEPS`] steps. (The compiler
    /// reports the same rules with source locations.)
    #[must_use]
    pub fn invalid(&self) -> Option<&'static str> {
        let mut copy = *self;
        for (name, domain, field) in &OPTION_FIELDS {
            let value = match field(&mut copy) {
                OptionSlot::Real(v) => *v,
                OptionSlot::Count(v) => *v as f64,
            };
            if !domain.admits(value) {
                return Some(name);
            }
        }
        (self.horizon < self.step || self.short_path_steps() > MAX_SHORT_PATH_STEPS).then_some("horizon")
    }

    /// Steps of the short path: `round(horizon / step)`, at least 1.
    #[must_use]
    pub fn short_path_steps(&self) -> usize {
        ((self.horizon / self.step).round() as usize).max(1)
    }
}

/// A named list of scripted perturbations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    pub events: Vec<ScenarioEvent>,
}

/// One scripted perturbation and what triggers it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioEvent {
    pub trigger: Trigger,
    pub action: Action,
    pub at: SourceLoc,
}

/// A scenario number or vector that may be random: drawn once per run from the run's seed
/// (componentwise for a vector). A fixed value is stored as the bare value, so files without
/// random values read as before.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Value<T> {
    /// Uniform on `[lo, hi]` (`lo ≤ hi` componentwise).
    Uniform { lo: T, hi: T },
    /// Gaussian with this mean and standard deviation (`std ≥ 0` componentwise).
    Normal { mean: T, std: T },
    #[serde(untagged)]
    Fixed(T),
}

/// A scalar of a scenario, possibly random.
pub type Scalar = Value<f64>;
/// A 3-vector of a scenario, possibly random.
pub type Vector = Value<[f64; 3]>;

impl<T: Copy> Value<T> {
    /// Whether this value is drawn at random.
    pub fn is_random(&self) -> bool {
        !matches!(self, Value::Fixed(_))
    }
}

/// The components of a scenario value (a scalar or a 3-vector), for checks and sampling
/// that work componentwise.
pub trait Components: Copy {
    /// The components, in order.
    fn components(&self) -> &[f64];
    /// The value with each component replaced by `f(component index)`.
    #[must_use]
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self;
}

impl Components for f64 {
    fn components(&self) -> &[f64] {
        std::slice::from_ref(self)
    }
    fn from_fn(mut f: impl FnMut(usize) -> f64) -> Self {
        f(0)
    }
}

impl Components for [f64; 3] {
    fn components(&self) -> &[f64] {
        self
    }
    fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        std::array::from_fn(f)
    }
}

impl<T: Components> Value<T> {
    /// Why this value cannot be drawn (a bound or parameter that is not finite, `lo > hi`,
    /// `std < 0`), or `None` if it can.
    pub fn invalid(&self) -> Option<&'static str> {
        let finite = |v: &T| v.components().iter().all(|x| x.is_finite());
        let pairs =
            |a: &T, b: &T, ok: fn(f64, f64) -> bool| a.components().iter().zip(b.components()).all(|(&x, &y)| ok(x, y));
        match self {
            Value::Fixed(v) => (!finite(v)).then_some("a value is not finite"),
            Value::Uniform { lo, hi } => {
                if !(finite(lo) && finite(hi)) {
                    Some("uniform bounds must be finite")
                } else {
                    (!pairs(lo, hi, |l, h| l <= h)).then_some("uniform(LO, HI) needs LO ≤ HI")
                }
            }
            Value::Normal { mean, std } => {
                if !(finite(mean) && finite(std)) {
                    Some("normal parameters must be finite")
                } else {
                    (!pairs(mean, std, |_, s| s >= 0.0)).then_some("normal(MEAN, STD) needs STD ≥ 0")
                }
            }
        }
    }
}

/// What triggers a scenario event; `S` is a (possibly random, [`Scalar`]) time or, once drawn, an `f64`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Trigger<S = Scalar> {
    /// At a simulated time [s].
    Time { t: S },
    /// When a phase is entered (the first time), after a delay [s].
    Enter { phase: usize, delay: S },
}

impl<S> Trigger<S> {
    /// The same trigger with its time or delay mapped by `f(name, value)` (name `at` or
    /// `after`, as written).
    pub fn map<S2>(&self, mut f: impl FnMut(&str, &S) -> S2) -> Trigger<S2> {
        match self {
            Trigger::Time { t } => Trigger::Time { t: f("at", t) },
            Trigger::Enter { phase, delay } => Trigger::Enter { phase: *phase, delay: f("after", delay) },
        }
    }
}

/// A pose whose translation may be random: a translation [m] and a unit quaternion
/// `[w, x, y, z]` (serialised like [`Pose`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement<V = Vector> {
    pub translation: V,
    pub rotation: [f64; 4],
}

/// What a scenario event does to the plant. `S` and `V` are its scalars and 3-vectors:
/// possibly random ([`Scalar`], [`Vector`]) in a program, drawn (`f64`, `[f64; 3]`) in a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Action<S = Scalar, V = Vector> {
    /// Teleport an object to a pose.
    Move { object: usize, pose: Placement<V> },
    /// Displace an object by a translation [m] and a yaw [rad].
    Shift { object: usize, by: V, yaw: S },
    /// Take an object out of the scene (it is no longer sensed).
    Remove { object: usize },
    /// Put a removed object back at a pose.
    Restore { object: usize, pose: Placement<V> },
    /// A joint-velocity impulse on the robot [rad/s or m/s per joint].
    Shove { velocity: Vec<S> },
    /// Hold the robot still for a duration [s].
    Hold { duration: S },
    /// Random-walk an object's position with this standard deviation per second [m/√s].
    Wander { object: usize, sigma: S, duration: S },
    /// Move an object at a constant velocity [m/s] for a duration [s], as on a conveyor (a
    /// resting object moves in the plane of its support; it stops when grasped).
    Drift { object: usize, velocity: V, duration: S },
}

impl<S, V> Action<S, V> {
    /// The action's name as written in a scenario (`move`, `shift`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Action::Move { .. } => "move",
            Action::Shift { .. } => "shift",
            Action::Remove { .. } => "remove",
            Action::Restore { .. } => "restore",
            Action::Shove { .. } => "shove",
            Action::Hold { .. } => "hold",
            Action::Wander { .. } => "wander",
            Action::Drift { .. } => "drift",
        }
    }

    /// The object acted on (`None` for the robot actions `shove` and `hold`).
    pub fn object(&self) -> Option<usize> {
        match self {
            Action::Move { object, .. }
            | Action::Shift { object, .. }
            | Action::Remove { object }
            | Action::Restore { object, .. }
            | Action::Wander { object, .. }
            | Action::Drift { object, .. } => Some(*object),
            Action::Shove { .. } | Action::Hold { .. } => None,
        }
    }

    /// The same action with every scalar mapped by `fs(name, value)` and every vector by
    /// `fv(name, value)`, in the order they are written; names are `ACTION.ARGUMENT`
    /// (`move.to`, `shift.yaw`, `shove.speed[J]` for joint J, counted from 1).
    pub fn map<S2, V2>(
        &self,
        mut fs: impl FnMut(&str, &S) -> S2,
        mut fv: impl FnMut(&str, &V) -> V2,
    ) -> Action<S2, V2> {
        match self {
            Action::Move { object, pose } => Action::Move {
                object: *object,
                pose: Placement { translation: fv("move.to", &pose.translation), rotation: pose.rotation },
            },
            Action::Shift { object, by, yaw } => {
                Action::Shift { object: *object, by: fv("shift.by", by), yaw: fs("shift.yaw", yaw) }
            }
            Action::Remove { object } => Action::Remove { object: *object },
            Action::Restore { object, pose } => Action::Restore {
                object: *object,
                pose: Placement { translation: fv("restore.to", &pose.translation), rotation: pose.rotation },
            },
            Action::Shove { velocity } => Action::Shove {
                velocity: velocity.iter().enumerate().map(|(j, v)| fs(&format!("shove.speed[{}]", j + 1), v)).collect(),
            },
            Action::Hold { duration } => Action::Hold { duration: fs("hold.duration", duration) },
            Action::Wander { object, sigma, duration } => Action::Wander {
                object: *object,
                sigma: fs("wander.sigma", sigma),
                duration: fs("wander.duration", duration),
            },
            Action::Drift { object, velocity, duration } => Action::Drift {
                object: *object,
                velocity: fv("drift.velocity", velocity),
                duration: fs("drift.duration", duration),
            },
        }
    }
}

/// A typed expression DAG: `nodes[i]` may only use nodes before it; `output` is the value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureGraph {
    pub nodes: Vec<Node>,
    pub output: usize,
}

/// One operation of a feature graph with the indices of its arguments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub op: Op,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub args: Vec<usize>,
}

/// The type of a node's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValueType {
    /// A vector of this many entries; `Vec(1)` is a scalar.
    Vec(u8),
    /// A rotation (3×3 orthonormal).
    Rot,
    /// A rigid transform (position and rotation).
    Pose,
}

impl ValueType {
    /// Number of stored values: n for vectors, 9 for rotations, 12 for poses.
    pub fn storage(self) -> usize {
        match self {
            ValueType::Vec(n) => n as usize,
            ValueType::Rot => 9,
            ValueType::Pose => 12,
        }
    }

    /// Rows of the Jacobian: n for vectors, 3 (angular) for rotations, 6 for poses.
    pub fn tangent(self) -> usize {
        match self {
            ValueType::Vec(n) => n as usize,
            ValueType::Rot => 3,
            ValueType::Pose => 6,
        }
    }
}

/// The operations of a feature graph. The Jacobian of each is exact (see `feature`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "op")]
pub enum Op {
    /// A constant of the given type (`value` has `ty.storage()` entries).
    Const { ty: ValueType, value: Vec<f64> },
    /// World position of a frame's origin (vec3).
    FramePos { frame: usize },
    /// World orientation of a frame (rot).
    FrameRot { frame: usize },
    /// World pose of a frame (pose).
    FramePose { frame: usize },
    /// World linear velocity of a frame's origin (vec3); robot frames only.
    FrameVel { frame: usize },
    /// The current value of a DOF.
    Dof { dof: usize },
    /// Signed distance between the shapes of two frames (scalar, negative in penetration).
    Distance { a: usize, b: usize },
    /// The distance between two frames' shapes saturated at `reach` [m]: `min(d, reach)`,
    /// with a zero Jacobian where `d > reach`. Beyond reach the value is known from bounding
    /// spheres alone, so a clearance constraint `min(d, reach) ≥ margin` (`reach > margin`)
    /// costs a narrow-phase query only for pairs that are near (`clear`, `no_self_collision`).
    Clearance { a: usize, b: usize, reach: f64 },
    /// a + b (same vector type).
    Add,
    /// a − b (same vector type).
    Sub,
    /// −a.
    Neg,
    /// s · a, with s scalar.
    Scale,
    /// a / s, with s scalar.
    Div,
    /// a · b.
    Dot,
    /// a × b (vec3).
    Cross,
    /// a.x b.y − a.y b.x (vec2 → scalar).
    Cross2,
    /// |a|.
    Norm,
    /// a / |a|.
    Normalize,
    /// Entry `index` of a vector.
    Component { index: u8 },
    /// A vector from scalars, or from a vec2 and a scalar (vec3).
    Concat,
    /// sin s.
    Sin,
    /// cos s.
    Cos,
    /// √s.
    Sqrt,
    /// R v.
    RotApply,
    /// Rᵀ.
    RotTranspose,
    /// R₁ R₂.
    RotCompose,
    /// Column `index` of R (the frame's x, y or z axis).
    Axis { index: u8 },
    /// Pose from position and rotation.
    PoseMake,
    /// Position of a pose.
    PosePos,
    /// Rotation of a pose.
    PoseRot,
    /// P₁ P₂.
    PoseCompose,
    /// P⁻¹.
    PoseInverse,
    /// P v = R v + p.
    PoseApply,
    /// Chordal difference of rotations, vec(R_a − R_b) (9 entries, column-major).
    RotDiff,
    /// Position difference then chordal rotation difference (12 entries).
    PoseDiff,
}

/// The default of a limit a file does not give: none (`+∞`).
fn unlimited() -> f64 {
    f64::INFINITY
}

/// Whether a limit is none (not written, so files without limits read as before).
fn is_unlimited(v: &f64) -> bool {
    *v == f64::INFINITY
}

/// Serde for an f64 that may be infinite: JSON numbers, or the strings `"inf"` / `"-inf"`.
mod ext_f64 {
    use serde::{Deserialize, Deserializer, Serializer};

    #[derive(Deserialize)]
    #[serde(untagged)]
    pub(super) enum Repr {
        Num(f64),
        Text(String),
    }

    pub(super) fn from_repr<E: serde::de::Error>(r: Repr) -> Result<f64, E> {
        match r {
            Repr::Num(v) => Ok(v),
            Repr::Text(t) if t == "inf" => Ok(f64::INFINITY),
            Repr::Text(t) if t == "-inf" => Ok(f64::NEG_INFINITY),
            Repr::Text(t) => Err(E::custom(format!("expected a number, \"inf\" or \"-inf\", found \"{t}\""))),
        }
    }

    pub(super) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else if *v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        from_repr(Repr::deserialize(d)?)
    }
}

/// [`ext_f64`] for vectors.
mod ext_f64_vec {
    use serde::ser::SerializeSeq;
    use serde::{Deserialize, Deserializer, Serializer};

    struct Item(f64);

    impl serde::Serialize for Item {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            super::ext_f64::serialize(&self.0, s)
        }
    }

    pub(super) fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(v.len()))?;
        for x in v {
            seq.serialize_element(&Item(*x))?;
        }
        seq.end()
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<super::ext_f64::Repr>::deserialize(d)?.into_iter().map(super::ext_f64::from_repr).collect()
    }
}

/// Where each DOF's coordinates sit in the flat DOF vector `[dof₀ coords, dof₁ coords, …]`:
/// DOF `d` occupies `range(d) = offset(d) .. offset(d) + dim(d)`. Computed once per program
/// ([`Program::dof_layout`]) and shared by the evaluator, the problems and the controller.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct DofLayout {
    offsets: Vec<usize>,
    len: usize,
}

impl DofLayout {
    /// The layout of `dofs`, in order.
    pub fn new(dofs: &[Dof]) -> Self {
        let mut offsets = Vec::with_capacity(dofs.len());
        let mut len = 0;
        for d in dofs {
            offsets.push(len);
            len += d.kind.dim();
        }
        Self { offsets, len }
    }

    /// The first coordinate of DOF `d`.
    pub fn offset(&self, d: usize) -> usize {
        self.offsets[d]
    }

    /// The coordinates of DOF `d` in the flat vector.
    pub fn range(&self, d: usize) -> std::ops::Range<usize> {
        let end = self.offsets.get(d + 1).copied().unwrap_or(self.len);
        self.offsets[d]..end
    }

    /// Every DOF's first coordinate, in DOF order.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// Total number of DOF coordinates.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no DOF coordinates.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// A program that does not hang together: an index out of range or an ill-typed graph.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid program: {0}")]
pub struct InvalidProgram(pub String);

impl Program {
    /// Reads a program from JSON and validates it.
    ///
    /// # Errors
    /// Malformed JSON, a different format version, or an inconsistent program.
    pub fn from_json(text: &str) -> Result<Program, InvalidProgram> {
        let program: Program =
            serde_json::from_str(text).map_err(|e| InvalidProgram(format!("malformed JSON: {e}")))?;
        program.validate()?;
        Ok(program)
    }

    /// The program as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Number of configuration coordinates: joints, then DOF coordinates.
    pub fn config_dim(&self) -> usize {
        self.joints.len() + self.dof_layout().len()
    }

    /// Where each DOF's coordinates sit in the flat DOF vector.
    pub fn dof_layout(&self) -> DofLayout {
        DofLayout::new(&self.dofs)
    }

    /// The index of the object called `name` (the position hosts use in
    /// [`Observation::objects`](crate::controller::Observation::objects)).
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// One limit of every joint in configuration order (`limit` reads it, e.g.
    /// `|j| j.max_velocity`; `+∞` where a joint has none), or `None` if no joint has one.
    #[must_use]
    pub fn joint_limit(&self, limit: impl Fn(&Joint) -> f64) -> Option<Vec<f64>> {
        let values: Vec<f64> = self.joints.iter().map(limit).collect();
        values.iter().any(|v| v.is_finite()).then_some(values)
    }

    /// Checks every index and every graph, so the runtime can trust the program.
    ///
    /// # Errors
    /// The first inconsistency found.
    pub fn validate(&self) -> Result<(), InvalidProgram> {
        let bad = |m: String| Err(InvalidProgram(m));
        if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&self.format_version) {
            return bad(format!(
                "format version {} (this runtime reads {OLDEST_FORMAT_VERSION} to {FORMAT_VERSION})",
                self.format_version
            ));
        }
        if let Some(name) = self.options.invalid() {
            return bad(format!("option `{name}` is out of its range"));
        }
        let nf = self.scene.frames.len();
        if nf == 0 || self.scene.frames[0].parent.is_some() {
            return bad("frame 0 must be the world".into());
        }
        for (i, f) in self.scene.frames.iter().enumerate() {
            if i > 0 && f.parent.is_none_or(|p| p >= i) {
                return bad(format!("frame `{}` must have a parent that precedes it", f.name));
            }
            if f.joint.is_some_and(|j| j >= self.joints.len()) || f.object.is_some_and(|o| o >= self.objects.len()) {
                return bad(format!("frame `{}` refers to a missing joint or object", f.name));
            }
            check_pose(&f.origin, &f.name)?;
            for s in &f.shapes {
                check_pose(&s.origin, &f.name)?;
                check_geometry(&s.geometry, &f.name)?;
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            let norm = (j.axis[0].powi(2) + j.axis[1].powi(2) + j.axis[2].powi(2)).sqrt();
            if j.frame >= nf || self.scene.frames[j.frame].joint != Some(i) {
                return bad(format!("joint `{}` does not match its frame", j.name));
            }
            if (norm - 1.0).abs() > 1e-9
                || !(j.lower <= j.upper)
                || j.home.is_nan()
                || !(j.max_velocity > 0.0)
                || !(j.max_acceleration > 0.0)
            {
                return bad(format!("joint `{}` has an invalid axis, limits or home", j.name));
            }
        }
        for (i, m) in self.mimics.iter().enumerate() {
            let norm = (m.axis[0].powi(2) + m.axis[1].powi(2) + m.axis[2].powi(2)).sqrt();
            let frame_taken = |f: usize| {
                self.scene.frames[f].joint.is_some() || self.mimics[..i].iter().any(|other| other.frame == f)
            };
            if m.driver >= self.joints.len() || m.frame >= nf || m.frame == 0 || frame_taken(m.frame) {
                return bad(format!("mimic joint `{}` refers to a missing joint or a frame already moved", m.name));
            }
            if (norm - 1.0).abs() > 1e-9 || !m.multiplier.is_finite() || !m.offset.is_finite() {
                return bad(format!("mimic joint `{}` has an invalid axis, multiplier or offset", m.name));
            }
        }
        for r in &self.robots {
            if r.base_frame >= nf || r.joints.iter().any(|&j| j >= self.joints.len()) {
                return bad(format!("robot `{}` refers to a missing frame or joint", r.name));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            if o.frame >= nf || self.scene.frames[o.frame].object != Some(i) {
                return bad(format!("object `{}` does not match its frame", o.name));
            }
        }
        let ctx = GraphContext { frames: nf, dofs: &self.dofs };
        for d in &self.dofs {
            if d.lower.len() != d.kind.dim() || d.upper.len() != d.kind.dim() {
                return bad(format!("dof `{}` has bounds of the wrong length", d.name));
            }
            if d.lower.iter().zip(&d.upper).any(|(l, u)| !(l <= u)) {
                return bad(format!("dof `{}` has empty bounds", d.name));
            }
            if let Some(g) = &d.init {
                let t = g.validate(&ctx).map_err(|e| InvalidProgram(format!("dof `{}` init: {e}", d.name)))?;
                if t != d.kind.value_type() {
                    return bad(format!("dof `{}` init has type {t:?}", d.name));
                }
            }
        }
        for p in &self.phases {
            for c in p.waypoint.iter().chain(&p.running) {
                let t = c.graph.validate(&ctx).map_err(|e| InvalidProgram(format!("constraint `{}`: {e}", c.name)))?;
                if !matches!(t, ValueType::Vec(_)) {
                    return bad(format!("constraint `{}` is not a vector residual", c.name));
                }
                if !(c.scale.is_finite() && c.scale > 0.0) || c.tolerance.is_some_and(|t| !(t > 0.0)) {
                    return bad(format!("constraint `{}` has an invalid scale or tolerance", c.name));
                }
            }
            for c in &p.costs {
                let t = c.graph.validate(&ctx).map_err(|e| InvalidProgram(format!("cost `{}`: {e}", c.name)))?;
                if !matches!(t, ValueType::Vec(_)) || !(c.weight >= 0.0) {
                    return bad(format!("cost `{}` is not a weighted vector", c.name));
                }
            }
            for m in &p.modes {
                let frame_ok = match m.mode {
                    Mode::Attached { frame } => frame < nf,
                    Mode::Sliding { surface } => surface.is_none_or(|s| s < nf),
                    Mode::Released => true,
                };
                if m.object >= self.objects.len() || !frame_ok {
                    return bad(format!("phase `{}` has a mode with a missing object or frame", p.name));
                }
            }
            if p.events.iter().any(|e| e.frames.iter().any(|&f| f >= nf)) {
                return bad(format!("phase `{}` has an event with a missing frame", p.name));
            }
            if let Some(e) = p.events.iter().find(|e| e.kind.frames().is_some_and(|k| e.frames.len() != k)) {
                return bad(format!("phase `{}`: event `{}` has the wrong number of frames", p.name, e.kind.name()));
            }
            if p.restart.is_some_and(|r| r >= self.phases.len()) {
                return bad(format!("phase `{}` restarts at a missing phase", p.name));
            }
        }
        if self.repeat_from.is_some_and(|r| r >= self.phases.len()) {
            return bad("repeat_from is past the last phase".into());
        }
        for s in &self.scenarios {
            for e in &s.events {
                self.validate_scenario_event(e)
                    .map_err(|m| InvalidProgram(format!("scenario `{}` at {}: {m}", s.name, e.at)))?;
            }
        }
        Ok(())
    }

    /// Checks one scenario event: its object, phase and joint indices, and that every value
    /// can be drawn.
    fn validate_scenario_event(&self, e: &ScenarioEvent) -> Result<(), String> {
        if let Trigger::Enter { phase, .. } = e.trigger
            && phase >= self.phases.len()
        {
            return Err("the trigger names a missing phase".into());
        }
        if e.action.object().is_some_and(|o| o >= self.objects.len()) {
            return Err(format!("`{}` acts on a missing object", e.action.name()));
        }
        if let Action::Shove { velocity } = &e.action
            && velocity.len() != self.joints.len()
        {
            return Err("`shove` needs one velocity per joint".into());
        }
        if let Action::Move { pose, .. } | Action::Restore { pose, .. } = &e.action {
            check_pose(&Pose { translation: [0.0; 3], rotation: pose.rotation }, e.action.name())
                .map_err(|err| err.0)?;
        }
        // The first value that cannot be drawn (set once; both mappers share it).
        let first = std::cell::OnceCell::new();
        let note = |name: &str, why: Option<&'static str>| {
            if let Some(why) = why {
                let _ = first.set(format!("`{name}`: {why}"));
            }
        };
        e.trigger.map(|name, v| note(name, v.invalid()));
        e.action.map(|name, v| note(name, v.invalid()), |name, v| note(name, v.invalid()));
        first.into_inner().map_or(Ok(()), Err)
    }
}

fn check_pose(p: &Pose, what: &str) -> Result<(), InvalidProgram> {
    let q = p.rotation;
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if p.translation.iter().chain(&q).any(|v| !v.is_finite()) || (n - 1.0).abs() > 1e-6 {
        return Err(InvalidProgram(format!("`{what}` has a non-finite pose or a non-unit quaternion")));
    }
    Ok(())
}

fn check_geometry(g: &Geometry, what: &str) -> Result<(), InvalidProgram> {
    let ok = match *g {
        Geometry::Box { half_extents: h } => h.iter().all(|v| v.is_finite() && *v > 0.0),
        Geometry::Sphere { radius } => radius.is_finite() && radius > 0.0,
        Geometry::Capsule { radius, half_length } | Geometry::Cylinder { radius, half_length } => {
            radius.is_finite() && radius > 0.0 && half_length.is_finite() && half_length >= 0.0
        }
        Geometry::Convex { ref vertices } => vertices.len() >= 4 && vertices.iter().flatten().all(|v| v.is_finite()),
    };
    if ok { Ok(()) } else { Err(InvalidProgram(format!("`{what}` has an invalid shape"))) }
}

/// What a graph may refer to.
struct GraphContext<'a> {
    frames: usize,
    dofs: &'a [Dof],
}

impl FeatureGraph {
    /// Whether the graph reads a frame velocity (so it needs the joint velocities `q̇` as
    /// inputs or decision variables).
    pub fn reads_velocity(&self) -> bool {
        self.nodes.iter().any(|n| matches!(n.op, Op::FrameVel { .. }))
    }

    /// The frames the graph reads (a distance reads two), in node order, with repeats.
    pub fn frames(&self) -> impl Iterator<Item = usize> + '_ {
        self.nodes
            .iter()
            .flat_map(|n| match n.op {
                Op::FramePos { frame } | Op::FrameRot { frame } | Op::FramePose { frame } | Op::FrameVel { frame } => {
                    [Some(frame), None]
                }
                Op::Distance { a, b } | Op::Clearance { a, b, .. } => [Some(a), Some(b)],
                _ => [None, None],
            })
            .flatten()
    }

    /// Checks arguments and types of every node; returns the output type.
    fn validate(&self, ctx: &GraphContext<'_>) -> Result<ValueType, String> {
        let mut types = Vec::with_capacity(self.nodes.len());
        for (i, n) in self.nodes.iter().enumerate() {
            if n.args.iter().any(|&a| a >= i) {
                return Err(format!("node {i} uses a later node"));
            }
            let args: Vec<ValueType> = n.args.iter().map(|&a| types[a]).collect();
            let t = node_type(&n.op, &args, ctx)
                .ok_or_else(|| format!("node {i} ({:?}) is ill-typed for {args:?}", n.op))?;
            types.push(t);
        }
        types.get(self.output).copied().ok_or_else(|| "output out of range".to_string())
    }

    /// The type of every node (the graph must be valid).
    pub fn node_types(&self, dofs: &[Dof]) -> Vec<ValueType> {
        let ctx = GraphContext { frames: usize::MAX, dofs };
        let mut types: Vec<ValueType> = Vec::with_capacity(self.nodes.len());
        for n in &self.nodes {
            let args: Vec<ValueType> = n.args.iter().map(|&a| types[a]).collect();
            types.push(node_type(&n.op, &args, &ctx).unwrap_or(ValueType::Vec(1)));
        }
        types
    }
}

/// The result type of an operation on arguments of the given types, or `None` if ill-typed.
/// Index arguments (frames, DOFs) are not checked here; leaves other than `Dof` have fixed
/// types, and a `Dof` leaf's type depends on the program (see [`DofKind::value_type`]).
pub fn result_type(op: &Op, args: &[ValueType]) -> Option<ValueType> {
    use ValueType::{Pose as P, Rot as R, Vec as V};
    Some(match (op, args) {
        (Op::Const { ty, value }, []) => {
            let ok =
                value.len() == ty.storage() && value.iter().all(|v| v.is_finite()) && matches!(ty, V(1..=12) | R | P);
            if !ok {
                return None;
            }
            *ty
        }
        (Op::FramePos { .. } | Op::FrameVel { .. }, []) => V(3),
        (Op::FrameRot { .. }, []) => R,
        (Op::FramePose { .. }, []) => P,
        (Op::Distance { a, b } | Op::Clearance { a, b, .. }, []) if a != b => V(1),
        (Op::Add | Op::Sub, [V(a), V(b)]) if a == b => V(*a),
        (Op::Neg, [V(a)]) => V(*a),
        (Op::Scale, [V(1), V(a)]) => V(*a),
        (Op::Div, [V(a), V(1)]) => V(*a),
        (Op::Dot, [V(a), V(b)]) if a == b => V(1),
        (Op::Cross, [V(3), V(3)]) => V(3),
        (Op::Cross2, [V(2), V(2)]) => V(1),
        (Op::Norm, [V(_)]) => V(1),
        (Op::Normalize, [V(a)]) => V(*a),
        (Op::Component { index }, [V(a)]) if index < a => V(1),
        (Op::Concat, parts) if !parts.is_empty() && parts.iter().all(|p| matches!(p, V(_))) => {
            let n: usize = parts.iter().map(|p| p.storage()).sum();
            if n > 12 {
                return None;
            }
            V(n as u8)
        }
        (Op::Sin | Op::Cos | Op::Sqrt, [V(1)]) => V(1),
        (Op::RotApply, [R, V(3)]) => V(3),
        (Op::RotTranspose, [R]) => R,
        (Op::RotCompose, [R, R]) => R,
        (Op::Axis { index }, [R]) if *index < 3 => V(3),
        (Op::PoseMake, [V(3), R]) => P,
        (Op::PosePos, [P]) => V(3),
        (Op::PoseRot, [P]) => R,
        (Op::PoseCompose, [P, P]) => P,
        (Op::PoseInverse, [P]) => P,
        (Op::PoseApply, [P, V(3)]) => V(3),
        (Op::RotDiff, [R, R]) => V(9),
        (Op::PoseDiff, [P, P]) => V(12),
        _ => return None,
    })
}

/// [`result_type`] with the indices checked against the program.
fn node_type(op: &Op, args: &[ValueType], ctx: &GraphContext<'_>) -> Option<ValueType> {
    match *op {
        Op::FramePos { frame } | Op::FrameVel { frame } | Op::FrameRot { frame } | Op::FramePose { frame }
            if frame >= ctx.frames =>
        {
            None
        }
        Op::Distance { a, b } if a >= ctx.frames || b >= ctx.frames => None,
        Op::Clearance { a, b, reach } if a >= ctx.frames || b >= ctx.frames || !(reach > 0.0 && reach.is_finite()) => {
            None
        }
        Op::Dof { dof } if args.is_empty() => ctx.dofs.get(dof).map(|d| d.kind.value_type()),
        Op::Dof { .. } => None,
        _ => result_type(op, args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The change list reads as the phase-by-phase state it replaces: each object's last
    /// change at or before the phase, a later change in one phase winning.
    #[test]
    fn a_mode_timeline_gives_the_last_change_at_or_before_each_phase() {
        let attach = Mode::Attached { frame: 3 };
        let slide = Mode::Sliding { surface: None };
        let phases: Vec<Vec<(usize, Mode)>> =
            vec![vec![], vec![(0, attach)], vec![], vec![(1, slide), (0, Mode::Released), (1, attach)], vec![]];
        let t = mode_timeline(2, phases.clone());
        assert_eq!(t.len(), 5);
        let mut state = [ModeState::default(); 2];
        for (k, changes) in phases.iter().enumerate() {
            for &(o, mode) in changes {
                state[o] = ModeState { mode: Some(mode), since: Some(k) };
            }
            for (o, s) in state.iter().enumerate() {
                assert_eq!(t.get(k, o), *s, "phase {k}, object {o}");
            }
        }
        assert_eq!(t.get(5, 0), ModeState::default(), "past the end");
        assert_eq!(t.get(1, 2), ModeState::default(), "no such object");
    }

    /// `within` bounds the translation's distance and the rotation's angle, either order of the
    /// poses and either sign of the quaternion (q and −q are one rotation).
    #[test]
    fn a_pose_is_within_a_distance_and_an_angle_of_another() {
        let yawed = |x: f64, yaw: f64| Pose {
            translation: [x, 0.0, 0.0],
            rotation: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()],
        };
        let a = yawed(0.0, 0.0);
        assert!(a.within(&yawed(0.003, 0.0), 0.004, 0.02));
        assert!(!a.within(&yawed(0.005, 0.0), 0.004, 0.02), "5 mm is outside 4 mm");
        assert!(a.within(&yawed(0.0, 0.019), 0.004, 0.02));
        assert!(!a.within(&yawed(0.0, 0.021), 0.004, 0.02), "0.021 rad is outside 0.02 rad");
        assert!(!yawed(0.0, 0.021).within(&a, 0.004, 0.02), "the other way round");
        let flipped = Pose { rotation: yawed(0.0, 0.019).rotation.map(|v| -v), ..a };
        assert!(a.within(&flipped, 0.004, 0.02), "−q is the same rotation");
        let half_turn = yawed(0.0, std::f64::consts::PI);
        assert!(
            a.within(&half_turn, 0.0, 4.0) && !a.within(&half_turn, 0.0, 3.0),
            "angles beyond π cover every rotation"
        );
        assert!(a.within(&a, 0.0, 0.0), "a pose is within nothing of itself");
    }
}
