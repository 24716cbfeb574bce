//! The built-in plant: a simulated robot that tracks the commanded path, rigid objects with
//! contact and friction (rapier), grasping, sensing noise, and the scripted perturbations.
//!
//! *Robot.* Every joint follows the commanded reference with a PD law at `dt` (1 kHz):
//! `q̈ = sat(k_p (q_ref(t − d) − q) + k_d (q̇_ref(t − d) − q̇))`, saturated at the joint's
//! acceleration limit as a drive's current limit would, integrated semi-implicitly, with
//! speed and position limits, an optional command delay d and joint-acceleration noise. A
//! quadrotor is a point mass: the same PD law with its acceleration norm limited, minus drag.
//!
//! *Objects.* Frames fixed in the world with shapes (a table) are static colliders. The robot's
//! links with shapes (and frames fixed on them, such as a stick) are kinematic bodies that follow
//! the simulated joints. An object that initially rests on a static surface or another object
//! (a flat top under its centre; round objects support nothing) is a dynamic rigid body (it
//! slides, rotates and can be knocked over); any other object is a
//! marker that stays where it is put. Objects the skeleton never manipulates (no `mode` in any
//! phase: targets, obstacles) are [`PlantConfig::passive_mass_factor`] times heavier, so a pushed
//! box stops against its target instead of shoving it along. `close(F)` attaches the dynamic object nearest to frame
//! F (within [`PlantConfig::grasp_radius`]) rigidly to it; `open(F)` drops it.
//!
//! *Sensing.* Joint positions and velocities are reported as simulated (plus optional noise);
//! object poses as a motion-capture system would: with Gaussian noise on position and yaw, and
//! `None` for a removed object.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rapier3d_f64::prelude::{
    ColliderBuilder, ColliderHandle, Group, InteractionGroups, InteractionTestMode, PhysicsWorld, RigidBodyBuilder,
    RigidBodyHandle, RigidBodyType,
};
use secmpc_runtime::controller::ShortPath;
use secmpc_runtime::geom::{pose_parts, rot_z};
use secmpc_runtime::kin::{FrameTable, Kinematics};
use secmpc_runtime::program::{EventKind, Geometry, Object, Pose, Program, RobotModel, Shape};

/// Tunables of the plant, with defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantConfig {
    /// Simulation step [s]. Default 1 ms.
    pub dt: f64,
    /// Natural frequency of the joint PD law [rad/s] (critically damped). Default 40.
    pub joint_bandwidth: f64,
    /// Natural frequency of the quadrotor's position law [rad/s]. Default 12.
    pub drone_bandwidth: f64,
    /// Quadrotor acceleration limit [m/s²]. Default 8.
    pub drone_max_accel: f64,
    /// Quadrotor linear drag [1/s]. Default 0.2.
    pub drone_drag: f64,
    /// Delay between a command and its execution [s]. Default 0.
    pub delay: f64,
    /// Standard deviation of a white joint-acceleration disturbance [rad/s² or m/s²].
    pub joint_noise: f64,
    /// Standard deviation of the measurement noise on joint positions [rad or m].
    pub measure_noise: f64,
    /// Standard deviation of the sensed object position [m] and yaw [rad]. Default 1 mm, 0.005.
    pub sensing_noise: f64,
    pub sensing_noise_yaw: f64,
    /// Coefficient of friction of objects on surfaces and tools. Default 0.4.
    pub friction: f64,
    /// Density of objects [kg/m³]. Default 500.
    pub density: f64,
    /// Density factor of objects the skeleton never manipulates. Default 100.
    pub passive_mass_factor: f64,
    /// `close(F)` grasps the object whose centre is nearest to F, if within this [m]. Default 0.06.
    pub grasp_radius: f64,
    /// An object rests on a surface if its bottom is within this of the surface's top [m].
    pub support_tolerance: f64,
    /// The largest force the robot exerts through contact [N] — its links and what it holds,
    /// on the objects it touches (a Panda delivers about 30–50 N at the hand). A plant step
    /// that would push harder is not taken: the robot stalls at the contact, as a
    /// force-limited arm does, so a heavy box is not shoved along and a thin one is not
    /// pressed through the table. Default 50 (a large value gives an arm of unlimited force).
    pub max_contact_force: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            joint_bandwidth: 40.0,
            drone_bandwidth: 12.0,
            drone_max_accel: 8.0,
            drone_drag: 0.2,
            delay: 0.0,
            joint_noise: 0.0,
            measure_noise: 0.0,
            sensing_noise: 0.001,
            sensing_noise_yaw: 0.005,
            friction: 0.4,
            density: 500.0,
            passive_mass_factor: 100.0,
            grasp_radius: 0.06,
            support_tolerance: 0.005,
            max_contact_force: 50.0,
        }
    }
}

impl PlantConfig {
    /// The settings [`PlantConfig::set`] knows, in declaration order.
    pub const NAMES: [&'static str; 16] = [
        "dt",
        "joint_bandwidth",
        "drone_bandwidth",
        "drone_max_accel",
        "drone_drag",
        "delay",
        "joint_noise",
        "measure_noise",
        "sensing_noise",
        "sensing_noise_yaw",
        "friction",
        "density",
        "passive_mass_factor",
        "grasp_radius",
        "support_tolerance",
        "max_contact_force",
    ];

    /// Sets one setting by its field name (`secmpc run --plant delay=0.02`).
    ///
    /// # Errors
    /// An unknown name, or a value that is not finite and ≥ 0 (the plant checks the rest).
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), PlantError> {
        if !(value.is_finite() && value >= 0.0) {
            return Err(PlantError::Setting("plant settings must be finite and ≥ 0"));
        }
        let slot = match name {
            "dt" => &mut self.dt,
            "joint_bandwidth" => &mut self.joint_bandwidth,
            "drone_bandwidth" => &mut self.drone_bandwidth,
            "drone_max_accel" => &mut self.drone_max_accel,
            "drone_drag" => &mut self.drone_drag,
            "delay" => &mut self.delay,
            "joint_noise" => &mut self.joint_noise,
            "measure_noise" => &mut self.measure_noise,
            "sensing_noise" => &mut self.sensing_noise,
            "sensing_noise_yaw" => &mut self.sensing_noise_yaw,
            "friction" => &mut self.friction,
            "density" => &mut self.density,
            "passive_mass_factor" => &mut self.passive_mass_factor,
            "grasp_radius" => &mut self.grasp_radius,
            "support_tolerance" => &mut self.support_tolerance,
            "max_contact_force" => &mut self.max_contact_force,
            _ => return Err(PlantError::UnknownSetting(name.to_string())),
        };
        *slot = value;
        Ok(())
    }
}

/// How an object is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Body {
    /// A dynamic rigid body.
    Dynamic(RigidBodyHandle),
    /// A marker that stays where it is put (kinematic, for collisions if it has a shape).
    Marker(Option<RigidBodyHandle>),
}

/// The time over which the robot's contact force is averaged for its force limit [s].
const CONTACT_FORCE_WINDOW: f64 = 0.02;

/// A scripted random walk of an object.
#[derive(Debug, Clone, Copy)]
struct Walk {
    object: usize,
    sigma: f64,
    until: f64,
}

/// A scripted constant-velocity motion of an object (a conveyor).
#[derive(Debug, Clone, Copy)]
struct Drift {
    object: usize,
    /// [m/s]
    velocity: Vector3<f64>,
    until: f64,
}

/// The simulated world.
pub struct Plant {
    config: PlantConfig,
    kin: Kinematics,
    table: FrameTable,
    world: PhysicsWorld,
    n: usize,
    drone: bool,
    q: Vec<f64>,
    qdot: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    vmax: Vec<f64>,
    /// Acceleration limits [rad/s² or m/s²] (`+∞`: none).
    amax: Vec<f64>,
    /// Kinematic bodies of robot frames: (frame, body).
    robot_bodies: Vec<(usize, RigidBodyHandle)>,
    objects: Vec<Body>,
    poses: Vec<Pose>,
    removed: Vec<bool>,
    /// Grasped objects: (object, frame, relative translation, relative rotation).
    grasped: Vec<(usize, usize, Vector3<f64>, Matrix3<f64>)>,
    /// Received commands (time, path), newest last; the one in force is the latest older
    /// than the delay.
    commands: Vec<(f64, ShortPath)>,
    held_until: f64,
    walks: Vec<Walk>,
    drifts: Vec<Drift>,
    /// Simulated time is `steps · dt` (no accumulated rounding).
    steps: u64,
    time: f64,
    rng: StdRng,
    q_ref: Vec<f64>,
    qd_ref: Vec<f64>,
    /// The joints before the current step (restored when the step would push too hard).
    q_before: Vec<f64>,
    /// The robot's sustained contact force [N], the largest so far, and the steps it stalled.
    contact_force: f64,
    peak_contact_force: f64,
    stalled_steps: u64,
    /// The objects the robot touched in the last step (a reused buffer).
    touched: Vec<usize>,
    /// Objects let go of that stay where they are, kinematic and passed through by the robot,
    /// until its links are clear of them (see [`Plant::event`]).
    releasing: Vec<usize>,
}

/// A plant that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("invalid plant setting: {0}")]
    Setting(&'static str),
    #[error("the program has no robot joints")]
    NoJoints,
    #[error("unknown plant setting `{0}` (settings: {names})", names = PlantConfig::NAMES.join(", "))]
    UnknownSetting(String),
}

impl std::fmt::Debug for Plant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plant")
            .field("time", &self.time)
            .field("q", &self.q)
            .field("poses", &self.poses)
            .finish_non_exhaustive()
    }
}

/// How far every robot link must be from an object let go of before they collide again [m].
const RELEASE_CLEARANCE: f64 = 0.001;

const ROBOT_GROUP: Group = Group::GROUP_1;
const WORLD_GROUP: Group = Group::GROUP_2;
const HELD_GROUP: Group = Group::GROUP_3;

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

fn to_pose(t: &Vector3<f64>, r: &Matrix3<f64>) -> rapier3d_f64::math::Pose {
    use rapier3d_f64::math::{Matrix, Pose as P, Rotation, Vector};
    P::from_parts(Vector::new(t.x, t.y, t.z), Rotation::from_mat3(&Matrix::from_cols_slice(r.as_slice())))
}

fn from_pose(p: &rapier3d_f64::math::Pose) -> (Vector3<f64>, Matrix3<f64>) {
    let q = p.rotation;
    let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z))
        .to_rotation_matrix()
        .into_inner();
    (Vector3::new(p.translation.x, p.translation.y, p.translation.z), r)
}

fn collider(shape: &Shape) -> rapier3d_f64::prelude::ColliderBuilder {
    let (t, r) = pose_parts(&shape.origin);
    let b = match shape.geometry {
        Geometry::Box { half_extents: h } => ColliderBuilder::cuboid(h[0], h[1], h[2]),
        Geometry::Sphere { radius } => ColliderBuilder::ball(radius),
        Geometry::Capsule { radius, half_length } => ColliderBuilder::capsule_z(half_length, radius),
        Geometry::Cylinder { radius, half_length } => {
            // rapier's cylinder lies along y; ours along z.
            let to_z = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
            return ColliderBuilder::cylinder(half_length, radius).position(to_pose(&t, &(r * to_z)));
        }
        Geometry::Convex { ref vertices } => {
            let points: Vec<_> = vertices.iter().map(|v| rapier3d_f64::math::Vector::new(v[0], v[1], v[2])).collect();
            // A hull rapier cannot build (all points in a plane: only a hand-written program
            // has one) collides as its bounding box.
            ColliderBuilder::convex_hull(&points).unwrap_or_else(|| {
                let s = shape.geometry.size();
                ColliderBuilder::cuboid(s[0] / 2.0, s[1] / 2.0, s[2] / 2.0)
            })
        }
    };
    b.position(to_pose(&t, &r))
}

/// Lowest and highest z of a frame's shapes at a pose, and its xy extent (world AABB).
fn aabb(shapes: &[Shape], t: &Vector3<f64>, r: &Matrix3<f64>) -> Option<([f64; 3], [f64; 3])> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for s in shapes {
        let (st, sr) = pose_parts(&s.origin);
        let c = t + r * st;
        let rr = r * sr;
        let he = match s.geometry {
            Geometry::Box { half_extents: h } => Vector3::from(h),
            Geometry::Sphere { radius } => Vector3::repeat(radius),
            Geometry::Capsule { radius, half_length } | Geometry::Cylinder { radius, half_length } => {
                Vector3::new(radius, radius, half_length + radius)
            }
            Geometry::Convex { ref vertices } => {
                for v in vertices {
                    let w = c + rr * Vector3::from(*v);
                    for k in 0..3 {
                        lo[k] = lo[k].min(w[k]);
                        hi[k] = hi[k].max(w[k]);
                    }
                }
                continue;
            }
        };
        for k in 0..3 {
            let ext: f64 = (0..3).map(|j| (rr[(k, j)] * he[j]).abs()).sum();
            lo[k] = lo[k].min(c[k] - ext);
            hi[k] = hi[k].max(c[k] + ext);
        }
    }
    (lo[0].is_finite()).then_some((lo, hi))
}

impl Plant {
    /// A plant for a program: the robot at home, the objects at their declared poses.
    ///
    /// # Errors
    /// Invalid settings, or a program without robot joints.
    pub fn new(program: &Program, config: PlantConfig, seed: u64) -> Result<Self, PlantError> {
        if !(config.dt > 0.0
            && config.dt <= 0.01
            && config.joint_bandwidth > 0.0
            && config.delay >= 0.0
            && config.max_contact_force > 0.0)
        {
            return Err(PlantError::Setting("dt in (0, 0.01], joint_bandwidth > 0, delay ≥ 0, max_contact_force > 0"));
        }
        let n = program.joints.len();
        if n == 0 {
            return Err(PlantError::NoJoints);
        }
        let kin = Kinematics::new(program);
        let mut table = FrameTable::new(program.scene.frames.len(), 0);
        let q: Vec<f64> = program.joints.iter().map(|j| j.home).collect();
        kin.update_robot(&q, &mut table);
        for (o, obj) in program.objects.iter().enumerate() {
            kin.set_object_pose(o, &obj.initial_pose, &mut table);
        }
        let mut world =
            PhysicsWorld { gravity: rapier3d_f64::math::Vector::new(0.0, 0.0, -9.81), ..PhysicsWorld::default() };
        world.integration_parameters.dt = config.dt;
        world.integration_parameters.length_unit = 0.1;
        // Static geometry: frames fixed in the world with shapes, not robot or object frames.
        let mut statics: Vec<([f64; 3], [f64; 3])> = Vec::new();
        let mut robot_bodies = Vec::new();
        for (f, frame) in program.scene.frames.iter().enumerate() {
            if frame.shapes.is_empty() || kin.object_of(f).is_some() {
                continue;
            }
            let (t, r) = (*table.pos(f), *table.rot(f));
            let moving = !kin.ancestor_joints(f).is_empty();
            let body = if moving { RigidBodyBuilder::kinematic_position_based() } else { RigidBodyBuilder::fixed() };
            let h = world.insert_body(body.pose(to_pose(&t, &r)));
            let g = if moving {
                groups(ROBOT_GROUP, WORLD_GROUP)
            } else {
                groups(WORLD_GROUP, ROBOT_GROUP | WORLD_GROUP | HELD_GROUP)
            };
            for s in &frame.shapes {
                world.insert_collider(collider(s).friction(config.friction).collision_groups(g), Some(h));
            }
            if moving {
                robot_bodies.push((f, h));
            } else if let Some(b) = aabb(&frame.shapes, &t, &r) {
                statics.push(b);
            }
        }
        // Objects: dynamic if supported by a static surface or another object, else markers.
        let boxes: Vec<Option<([f64; 3], [f64; 3])>> = program
            .objects
            .iter()
            .map(|o| {
                let (t, r) = pose_parts(&o.initial_pose);
                aabb(&program.scene.frames[o.frame].shapes, &t, &r)
            })
            .collect();
        // An object rests on a support when its bottom is within the tolerance of the
        // support's top and its centre lies over that top (otherwise it tips or rolls off);
        // an object made of spheres and capsules only has no top to rest on. (Two floating
        // target spheres that merely overlap in plan view are markers, not a stack.)
        let round = |o: &Object| {
            program.scene.frames[o.frame]
                .shapes
                .iter()
                .all(|s| matches!(s.geometry, Geometry::Sphere { .. } | Geometry::Capsule { .. }))
        };
        let flat_top: Vec<bool> = program.objects.iter().map(|o| !round(o)).collect();
        let supported = |i: usize| -> bool {
            let Some((lo, hi)) = boxes[i] else { return false };
            let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
            let on = |(slo, shi): &([f64; 3], [f64; 3])| {
                (lo[2] - shi[2]).abs() <= config.support_tolerance
                    && (slo[0]..=shi[0]).contains(&centre[0])
                    && (slo[1]..=shi[1]).contains(&centre[1])
            };
            lo[2].abs() <= config.support_tolerance && statics.is_empty()
                || statics.iter().any(on)
                || boxes.iter().enumerate().any(|(j, b)| j != i && flat_top[j] && b.as_ref().is_some_and(on))
        };
        let mut objects = Vec::with_capacity(program.objects.len());
        for (o, obj) in program.objects.iter().enumerate() {
            let shapes = &program.scene.frames[obj.frame].shapes;
            let (t, r) = pose_parts(&obj.initial_pose);
            let body = if shapes.is_empty() {
                Body::Marker(None)
            } else if supported(o) {
                let manipulated = program.phases.iter().any(|p| p.modes.iter().any(|m| m.object == o));
                let density = if manipulated { config.density } else { config.density * config.passive_mass_factor };
                let h = world.insert_body(
                    RigidBodyBuilder::dynamic()
                        .pose(to_pose(&t, &r))
                        .linear_damping(0.5)
                        .angular_damping(0.5)
                        .ccd_enabled(true),
                );
                for s in shapes {
                    world.insert_collider(
                        collider(s)
                            .friction(config.friction)
                            .density(density)
                            .collision_groups(groups(WORLD_GROUP, ROBOT_GROUP | WORLD_GROUP | HELD_GROUP)),
                        Some(h),
                    );
                }
                Body::Dynamic(h)
            } else {
                let h = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_pose(&t, &r)));
                for s in shapes {
                    world.insert_collider(
                        collider(s).collision_groups(groups(WORLD_GROUP, ROBOT_GROUP | WORLD_GROUP)),
                        Some(h),
                    );
                }
                Body::Marker(Some(h))
            };
            objects.push(body);
        }
        let drone = program.robots.iter().any(|r| r.model == RobotModel::Quadrotor);
        Ok(Self {
            n,
            drone,
            lower: program.joints.iter().map(|j| j.lower).collect(),
            upper: program.joints.iter().map(|j| j.upper).collect(),
            vmax: program.joints.iter().map(|j| j.max_velocity).collect(),
            amax: program.joints.iter().map(|j| j.max_acceleration).collect(),
            qdot: vec![0.0; n],
            q_ref: q.clone(),
            qd_ref: vec![0.0; n],
            q_before: vec![0.0; n],
            contact_force: 0.0,
            peak_contact_force: 0.0,
            stalled_steps: 0,
            touched: Vec::new(),
            releasing: Vec::new(),
            q,
            robot_bodies,
            poses: program.objects.iter().map(|o| o.initial_pose).collect(),
            removed: vec![false; program.objects.len()],
            objects,
            grasped: Vec::new(),
            commands: Vec::new(),
            held_until: f64::NEG_INFINITY,
            walks: Vec::new(),
            drifts: Vec::new(),
            steps: 0,
            time: 0.0,
            rng: StdRng::seed_from_u64(seed),
            kin,
            table,
            world,
            config,
        })
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The true joint positions and velocities.
    pub fn joints(&self) -> (&[f64], &[f64]) {
        (&self.q, &self.qdot)
    }

    /// The true pose of every object (a removed object keeps its last pose).
    pub fn object_poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Whether an object is currently removed from the scene.
    pub fn is_removed(&self, object: usize) -> bool {
        self.removed[object]
    }

    /// Whether an object is a dynamic rigid body (it rests on a support and can fall), not a
    /// marker.
    pub fn is_dynamic(&self, object: usize) -> bool {
        matches!(self.objects[object], Body::Dynamic(_))
    }

    /// Which objects are grasped (attached to a frame).
    pub fn is_grasped(&self, object: usize) -> bool {
        self.grasped.iter().any(|g| g.0 == object)
    }

    /// What the sensors report: joint positions, velocities, and each object's pose (noisy)
    /// or `None` if it is removed.
    pub fn sense(&mut self, q: &mut [f64], qdot: &mut [f64], objects: &mut [Option<Pose>]) {
        let m = Normal::new(0.0, self.config.measure_noise.max(0.0)).ok();
        for j in 0..self.n {
            q[j] = self.q[j] + m.as_ref().map_or(0.0, |d| d.sample(&mut self.rng));
            qdot[j] = self.qdot[j];
        }
        let (np, ny) = (
            Normal::new(0.0, self.config.sensing_noise.max(0.0)).ok(),
            Normal::new(0.0, self.config.sensing_noise_yaw.max(0.0)).ok(),
        );
        for (o, slot) in objects.iter_mut().enumerate() {
            if self.removed[o] {
                *slot = None;
                continue;
            }
            let (mut t, r) = pose_parts(&self.poses[o]);
            for k in 0..3 {
                t[k] += np.as_ref().map_or(0.0, |d| d.sample(&mut self.rng));
            }
            let yaw = ny.as_ref().map_or(0.0, |d| d.sample(&mut self.rng));
            *slot = Some(secmpc_runtime::geom::pose_from_parts(&t, &(rot_z(yaw) * r)));
        }
    }

    /// A new command from the controller, received now (executed after the delay).
    pub fn command(&mut self, path: &ShortPath) {
        let keep = self.commands.iter().rposition(|(t, _)| *t <= self.time - self.config.delay);
        if let Some(k) = keep {
            self.commands.drain(..k);
        }
        self.commands.push((self.time, path.clone()));
    }

    /// An event of the program: `close(F)` grasps, `open(F)` releases; host-defined kinds mean
    /// nothing to the plant.
    pub fn event(&mut self, kind: &EventKind, frames: &[usize]) {
        let Some(&f) = frames.first() else { return };
        match kind {
            EventKind::Close => {
                let p = *self.table.pos(f);
                let best = (0..self.objects.len())
                    .filter(|&o| !self.removed[o] && matches!(self.objects[o], Body::Dynamic(_)) && !self.is_grasped(o))
                    .map(|o| (o, (Vector3::from(self.poses[o].translation) - p).norm()))
                    .filter(|(_, d)| *d <= self.config.grasp_radius)
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((o, _)) = best {
                    let (t, r) = pose_parts(&self.poses[o]);
                    let rf = *self.table.rot(f);
                    self.grasped.push((o, f, rf.transpose() * (t - p), rf.transpose() * r));
                    self.set_dynamic(o, false);
                }
            }
            EventKind::Open => {
                // The fingers open: what they held stays where it is, untouched by the robot,
                // until every link is clear of it, and then drops free. The fingers of the
                // built-in robots are fixed, so an object held overlapping one (anywhere within
                // the grasp radius) would otherwise be wedged on it, or thrown off it.
                let released: Vec<usize> = self.grasped.iter().filter(|g| g.1 == f).map(|g| g.0).collect();
                self.grasped.retain(|g| g.1 != f);
                self.releasing.extend(released);
            }
            EventKind::Host { .. } => {}
        }
    }

    fn set_dynamic(&mut self, o: usize, dynamic: bool) {
        let Body::Dynamic(h) = self.objects[o] else { return };
        let (ty, g) = if dynamic {
            (RigidBodyType::Dynamic, groups(WORLD_GROUP, ROBOT_GROUP | WORLD_GROUP | HELD_GROUP))
        } else {
            (RigidBodyType::KinematicPositionBased, groups(HELD_GROUP, WORLD_GROUP))
        };
        if let Some(body) = self.world.bodies.get_mut(h) {
            body.set_body_type(ty, true);
            let colliders: Vec<_> = body.colliders().to_vec();
            for c in colliders {
                if let Some(col) = self.world.colliders.get_mut(c) {
                    col.set_collision_groups(g);
                }
            }
        }
    }

    /// Objects being let go of become dynamic once every robot link is more than
    /// [`RELEASE_CLEARANCE`] from them (one grasped again meanwhile stays held).
    fn finish_releases(&mut self) {
        let mut releasing = std::mem::take(&mut self.releasing);
        releasing.retain(|&o| {
            if self.is_grasped(o) {
                return false;
            }
            let clear = self.object_colliders(o).all(|c| self.robot_colliders().all(|r| self.apart(c, r)));
            if clear {
                self.set_dynamic(o, true);
            }
            !clear
        });
        self.releasing = releasing;
    }

    fn object_colliders(&self, o: usize) -> impl Iterator<Item = ColliderHandle> + '_ {
        let body = match self.objects[o] {
            Body::Dynamic(h) => self.world.bodies.get(h),
            _ => None,
        };
        body.into_iter().flat_map(|b| b.colliders().iter().copied())
    }

    fn robot_colliders(&self) -> impl Iterator<Item = ColliderHandle> + '_ {
        self.robot_bodies
            .iter()
            .filter_map(|&(_, h)| self.world.bodies.get(h))
            .flat_map(|b| b.colliders().iter().copied())
    }

    /// Whether two colliders are more than [`RELEASE_CLEARANCE`] apart.
    fn apart(&self, a: ColliderHandle, b: ColliderHandle) -> bool {
        let (Some(a), Some(b)) = (self.world.colliders.get(a), self.world.colliders.get(b)) else { return true };
        rapier3d_f64::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
            .is_ok_and(|d| d.distance > RELEASE_CLEARANCE)
    }

    /// Teleports an object (with zero velocity).
    pub fn move_object(&mut self, o: usize, pose: &Pose) {
        self.poses[o] = *pose;
        let (t, r) = pose_parts(pose);
        if let Body::Dynamic(h) | Body::Marker(Some(h)) = self.objects[o]
            && let Some(b) = self.world.bodies.get_mut(h)
        {
            b.set_position(to_pose(&t, &r), true);
            b.set_linvel(rapier3d_f64::math::Vector::ZERO, true);
            b.set_angvel(rapier3d_f64::math::Vector::ZERO, true);
        }
    }

    /// Takes an object out of the scene (`false`) or puts it back (`true`).
    pub fn set_present(&mut self, o: usize, present: bool) {
        self.removed[o] = !present;
        self.grasped.retain(|g| g.0 != o || present);
        if let Body::Dynamic(h) | Body::Marker(Some(h)) = self.objects[o]
            && let Some(b) = self.world.bodies.get_mut(h)
        {
            b.set_enabled(present);
        }
    }

    /// A joint-velocity impulse.
    pub fn shove(&mut self, velocity: &[f64]) {
        for (v, dv) in self.qdot.iter_mut().zip(velocity) {
            *v += dv;
        }
    }

    /// Holds the robot still for `duration` [s].
    pub fn hold(&mut self, duration: f64) {
        self.held_until = self.time + duration;
    }

    /// Random-walks an object's position with `sigma` [m/√s] for `duration` [s].
    pub fn wander(&mut self, o: usize, sigma: f64, duration: f64) {
        self.walks.push(Walk { object: o, sigma, until: self.time + duration });
    }

    /// Moves an object at `velocity` [m/s] for `duration` [s], as a conveyor would: a dynamic
    /// object's horizontal velocity is set to `(v_x, v_y)` every step (its vertical motion and
    /// rotation stay the physics', so it keeps resting on its support) and to zero when the
    /// drift ends; a marker is moved by `v·dt` every step. The drift ends after `duration`, or
    /// when the object is grasped or removed.
    pub fn drift(&mut self, o: usize, velocity: [f64; 3], duration: f64) {
        self.drifts.push(Drift { object: o, velocity: Vector3::from(velocity), until: self.time + duration });
    }

    /// One step of the drifts in force (before the physics step); ended drifts are dropped.
    fn step_drifts(&mut self) {
        let dt = self.config.dt;
        for d in std::mem::take(&mut self.drifts) {
            let o = d.object;
            let grasped = self.is_grasped(o);
            let active = self.time < d.until && !grasped && !self.removed[o];
            match self.objects[o] {
                Body::Dynamic(h) if !grasped => {
                    if let Some(b) = self.world.bodies.get_mut(h) {
                        let (vx, vy) = if active { (d.velocity.x, d.velocity.y) } else { (0.0, 0.0) };
                        let vz = b.linvel().z;
                        b.set_linvel(rapier3d_f64::math::Vector::new(vx, vy, vz), true);
                    }
                }
                Body::Marker(_) if active => {
                    let mut p = self.poses[o];
                    for k in 0..3 {
                        p.translation[k] += d.velocity[k] * dt;
                    }
                    self.move_object(o, &p);
                }
                _ => {}
            }
            if active {
                self.drifts.push(d);
            }
        }
    }

    /// Advances the simulation by `duration` [s] in steps of `dt`.
    pub fn advance(&mut self, duration: f64) {
        let steps = (duration / self.config.dt).round().max(1.0) as usize;
        for _ in 0..steps {
            self.step();
        }
    }

    fn step(&mut self) {
        let dt = self.config.dt;
        // The reference in force.
        let due = self.time - self.config.delay;
        if let Some((_, path)) = self.commands.iter().rev().find(|(t, _)| *t <= due + 1e-12) {
            path.sample(self.time - self.config.delay + dt, &mut self.q_ref, &mut self.qd_ref);
        }
        let noise = Normal::new(0.0, self.config.joint_noise.max(0.0)).ok();
        self.q_before.copy_from_slice(&self.q);
        if self.time < self.held_until {
            self.qdot.fill(0.0);
        } else if self.drone {
            let w = self.config.drone_bandwidth;
            let (kp, kd) = (w * w, 2.0 * w);
            let accel = |p: &Self, j: usize| kp * (p.q_ref[j] - p.q[j]) + kd * (p.qd_ref[j] - p.qdot[j]);
            let norm = (0..self.n).map(|j| accel(self, j).powi(2)).sum::<f64>().sqrt();
            let scale = if norm > self.config.drone_max_accel { self.config.drone_max_accel / norm } else { 1.0 };
            for j in 0..self.n {
                let a = scale * accel(self, j);
                let disturbance = noise.as_ref().map_or(0.0, |d| d.sample(&mut self.rng));
                self.qdot[j] += (a - self.config.drone_drag * self.qdot[j] + disturbance) * dt;
                self.q[j] += self.qdot[j] * dt;
            }
        } else {
            let w = self.config.joint_bandwidth;
            let (kp, kd) = (w * w, 2.0 * w);
            for j in 0..self.n {
                let disturbance = noise.as_ref().map_or(0.0, |d| d.sample(&mut self.rng));
                let drive = kp * (self.q_ref[j] - self.q[j]) + kd * (self.qd_ref[j] - self.qdot[j]);
                let a = drive.clamp(-self.amax[j], self.amax[j]) + disturbance;
                self.qdot[j] = (self.qdot[j] + a * dt).clamp(-self.vmax[j], self.vmax[j]);
                self.q[j] += self.qdot[j] * dt;
                if self.q[j] < self.lower[j] || self.q[j] > self.upper[j] {
                    self.q[j] = self.q[j].clamp(self.lower[j], self.upper[j]);
                    self.qdot[j] = 0.0;
                }
            }
        }
        // Robot bodies and held objects follow the joints.
        self.kin.update_robot(&self.q, &mut self.table);
        for &(f, h) in &self.robot_bodies {
            if let Some(b) = self.world.bodies.get_mut(h) {
                b.set_next_kinematic_position(to_pose(self.table.pos(f), self.table.rot(f)));
            }
        }
        for &(o, f, t, r) in &self.grasped {
            if let Body::Dynamic(h) = self.objects[o]
                && let Some(b) = self.world.bodies.get_mut(h)
            {
                let rf = *self.table.rot(f);
                b.set_next_kinematic_position(to_pose(&(self.table.pos(f) + rf * t), &(rf * r)));
            }
        }
        let now = self.time;
        self.walks.retain(|w| now < w.until);
        for k in 0..self.walks.len() {
            let w = self.walks[k];
            let d = Normal::new(0.0, w.sigma * dt.sqrt()).ok();
            let mut p = self.poses[w.object];
            for k in 0..2 {
                p.translation[k] += d.as_ref().map_or(0.0, |n| n.sample(&mut self.rng));
            }
            if matches!(self.objects[w.object], Body::Marker(_)) {
                self.move_object(w.object, &p);
            } else if let Body::Dynamic(h) = self.objects[w.object]
                && let Some(b) = self.world.bodies.get_mut(h)
            {
                let (t, r) = pose_parts(&p);
                b.set_position(to_pose(&t, &r), true);
            }
        }
        self.step_drifts();
        self.world.step();
        if !self.releasing.is_empty() {
            self.finish_releases();
        }
        // The force limit: a step in which the robot pushed harder than it can is undone (the
        // objects moved by one step of it at most) and reversed; the robot stalls at the
        // contact.
        let mut touched = std::mem::take(&mut self.touched);
        // The sustained force: low-passed over CONTACT_FORCE_WINDOW, so the impulse of an
        // impact (a kinematic link meeting a box at speed) does not count as a push.
        // A step that pushes harder than the limit allows, and harder than the step before, is
        // the one undone: moving along a contact or away from it stays possible.
        let force = self.robot_contact_impulse(&mut touched) / dt;
        let before = self.contact_force;
        self.contact_force += (dt / CONTACT_FORCE_WINDOW).min(1.0) * (force - self.contact_force);
        self.peak_contact_force = self.peak_contact_force.max(self.contact_force.min(self.config.max_contact_force));
        if self.contact_force > self.config.max_contact_force && self.contact_force > before {
            // It yields: back by the step it tried (so a jammed contact eases instead of
            // locking the arm), at rest; what it pushed is put back where it was.
            for (q, before) in self.q.iter_mut().zip(&self.q_before) {
                *q = before - (*q - before);
            }
            self.qdot.fill(0.0);
            for &o in &touched {
                if let Body::Dynamic(h) = self.objects[o]
                    && let Some(b) = self.world.bodies.get_mut(h)
                {
                    let (t, r) = pose_parts(&self.poses[o]);
                    b.set_position(to_pose(&t, &r), true);
                    b.set_linvel(rapier3d_f64::math::Vector::ZERO, true);
                    b.set_angvel(rapier3d_f64::math::Vector::ZERO, true);
                }
            }
            self.stalled_steps += 1;
        }
        self.touched = touched;
        for (o, body) in self.objects.iter().enumerate() {
            if let Body::Dynamic(h) = body
                && !self.removed[o]
                && let Some(b) = self.world.bodies.get(*h)
            {
                let (t, r) = from_pose(b.position());
                self.poses[o] = secmpc_runtime::geom::pose_from_parts(&t, &r);
            }
        }
        self.steps += 1;
        self.time = self.steps as f64 * dt;
    }

    /// The contact impulse of the last step between what the robot moves (its link bodies and
    /// the objects it holds) and the dynamic objects it touches [N·s]; the objects it touches
    /// are listed in `touched`.
    fn robot_contact_impulse(&self, touched: &mut Vec<usize>) -> f64 {
        touched.clear();
        let colliders = &self.world.colliders;
        let body_of = |c| colliders.get(c).and_then(|c: &rapier3d_f64::prelude::Collider| c.parent());
        let pusher = |c| {
            let Some(body) = body_of(c) else { return false };
            self.robot_bodies.iter().any(|&(_, h)| h == body)
                || self.grasped.iter().any(|g| matches!(self.objects[g.0], Body::Dynamic(h) if h == body))
        };
        let dynamic_object = |c| {
            let body = body_of(c)?;
            self.world.bodies.get(body).filter(|b| b.is_dynamic())?;
            self.objects.iter().position(|o| matches!(o, Body::Dynamic(h) if *h == body))
        };
        let mut impulse = 0.0;
        for p in self.world.contact_pairs() {
            let other = if pusher(p.collider1) {
                dynamic_object(p.collider2)
            } else if pusher(p.collider2) {
                dynamic_object(p.collider1)
            } else {
                None
            };
            if let Some(o) = other {
                impulse += p.total_impulse_magnitude();
                touched.push(o);
            }
        }
        impulse
    }

    /// The largest sustained contact force the robot has exerted [N] (averaged over 20 ms; at
    /// most `max_contact_force`).
    pub fn peak_contact_force(&self) -> f64 {
        self.peak_contact_force
    }

    /// Plant steps in which the robot stalled at a contact (its force limit).
    pub fn stalled_steps(&self) -> u64 {
        self.stalled_steps
    }

    /// A random draw for scripted perturbations, from the plant's seeded generator.
    pub fn random(&mut self) -> f64 {
        self.rng.random_range(0.0..1.0)
    }
}
