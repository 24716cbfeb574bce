//! Forward kinematics of the frame tree with geometric Jacobians.
//!
//! A frame's pose is `parent ∘ origin ∘ joint(θ)`. Jacobians are kept in a *local* column
//! space of `m` columns chosen by the caller (the robot joints occupy columns `0..n_joints`;
//! further columns belong to DOFs and mode variables). A frame is moved by a configuration
//! joint j (`θ = q_j`) or by a mimic joint following j (`θ = s q_j + o`); either way its
//! *motion* has a column j and a scale s (1 for a configuration joint). For frame f with
//! parent p and lever `r = p_f − p_p`, by the chain rule through θ:
//!
//! ```text
//! J_ω(f) = J_ω(p) + [revolute] s a_f e_j          (a_f: the joint axis in world coordinates)
//! J_p(f) = J_p(p) − [r]× J_ω(p) + [prismatic] s a_f e_j
//! ```
//!
//! Objects are roots whose pose (and Jacobian, when a mode makes it depend on decision
//! variables) is set by the caller; frames fixed on an object follow it.
//!
//! A [`Kinematics`] covers a [`Scope`]: the frames one problem reads and their ancestors, and
//! the objects among them, numbered locally in program order. A problem of a long skeleton
//! reads a handful of frames however many objects the scene has, so its tables, and the work
//! of every evaluation, do not grow with the scene. Within the scope, the fixed links between
//! the frames read and the joints (a robot's base, flange and hand on the way to its tool) are
//! not computed at all: their origins are folded into their children's.
//!
//! The velocity of a robot frame's origin is `v = Σ_k u_k θ̇_k` over the motions k on its
//! chain (root first), `u_k = a_k × (p_f − p_k)` for a revolute motion and `a_k` for a
//! prismatic one, `θ̇_k = s_k q̇_{j_k}`. Its exact derivative (for constraints on velocities) is
//!
//! ```text
//! ∂v/∂θ_i = [revolute i] a_i × (Σ_{k ≥ i} u_k θ̇_k) + (Σ_{k < i, revolute} θ̇_k a_k) × u_i ,
//! ∂v/∂q_j = Σ_{i: j_i = j} s_i ∂v/∂θ_i .
//! ```

use nalgebra::{Matrix3, Vector3};

use crate::geom::{exp_so3, left_jacobian_so3, pose_parts, rot_z};
use crate::program::{JointKind, Pose, Program};

/// How a frame moves: `θ = scale · q[col] + offset` about or along `axis` (joint frame).
#[derive(Debug, Clone, Copy)]
struct Motion {
    col: usize,
    kind: JointKind,
    axis: Vector3<f64>,
    scale: f64,
    offset: f64,
}

#[derive(Debug, Clone)]
struct KinFrame {
    parent: Option<usize>,
    origin_t: Vector3<f64>,
    origin_r: Matrix3<f64>,
    motion: Option<Motion>,
    /// The object this frame is, or the object it is fixed on.
    under_object: Option<usize>,
    /// Whether its Jacobians are computed (a robot frame the scope reads, see
    /// [`Scope::jacobian_frames`]); the others get poses only.
    jacobian: bool,
    /// A robot frame without a joint that the scope does not read: its pose is not computed,
    /// and its children hold its origin composed into theirs (see [`Kinematics::scoped`]).
    pass_through: bool,
}

/// How an object's pose is given in one evaluation (DESIGN §3, "Modes"). Variables are read
/// from the arrays; `col` is the local column of their first entry when they are decision
/// variables (`None`: held constant).
#[derive(Debug, Clone, Copy)]
pub enum ObjectSource {
    /// A given pose, e.g. the sensed one.
    Fixed { t: Vector3<f64>, r: Matrix3<f64> },
    /// Rigidly attached to `frame` with relative pose `rel = [t, φ]`: `F ∘ (t, exp φ)`.
    Attached { frame: usize, rel: [f64; 6], col: Option<usize> },
    /// Sliding on a surface (rotation `surface`, normal = its z axis) from a start pose
    /// `[t, φ]` by `d = [dx, dy, ψ]` in the surface's coordinates; the start is a decision
    /// variable too when `start_col` is given (a released object that starts to slide).
    Sliding { start: [f64; 6], start_col: Option<usize>, surface: Matrix3<f64>, d: [f64; 3], col: Option<usize> },
    /// A free pose `[t, φ]`: position t, rotation exp φ (a released object).
    Free { pose: [f64; 6], col: Option<usize> },
}

/// A part of a program's scene: a set of frames closed under parents, and the objects whose
/// frames are among them. Local index i is the i-th of them in program order (parents precede
/// children, as in the program). Of its frames, those read (the `used` and placement frames
/// of [`Scope::new`]) get Jacobians; their ancestors are there for their poses.
///
/// # Memory
/// Linear in the frames and objects it holds, not in the scene's.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Scope {
    frames: Vec<usize>,
    objects: Vec<usize>,
    /// The program frames whose Jacobians are read, sorted.
    jacobian_frames: Vec<usize>,
}

impl Scope {
    /// The whole scene, every frame with its Jacobians.
    pub fn all(program: &Program) -> Self {
        let frames: Vec<usize> = (0..program.scene.frames.len()).collect();
        Self { jacobian_frames: frames.clone(), frames, objects: (0..program.objects.len()).collect() }
    }

    /// The frames `used` with their ancestors and — for every object among them — the frames
    /// `placement(object, out)` adds (where the object's modes put it: the frame it is attached
    /// to, the surface it slides on), closed again. The `used` and placement frames are the
    /// [`Scope::jacobian_frames`]. Indices out of range are ignored.
    pub fn new(
        program: &Program,
        used: impl IntoIterator<Item = usize>,
        mut placement: impl FnMut(usize, &mut Vec<usize>),
    ) -> Self {
        let frames = &program.scene.frames;
        let mut scope = Scope::default();
        let mut todo: Vec<usize> = used.into_iter().collect();
        let mut read = todo.clone();
        let mut more = Vec::new();
        while let Some(f) = todo.pop() {
            let mut cur = Some(f);
            while let Some(c) = cur.filter(|&c| c < frames.len()) {
                let Err(at) = scope.frames.binary_search(&c) else { break };
                scope.frames.insert(at, c);
                if let Some(o) = frames[c].object
                    && let Err(at) = scope.objects.binary_search(&o)
                {
                    scope.objects.insert(at, o);
                    placement(o, &mut more);
                    read.extend_from_slice(&more);
                    todo.append(&mut more);
                }
                cur = frames[c].parent;
            }
        }
        read.retain(|&f| f < frames.len());
        read.sort_unstable();
        read.dedup();
        scope.jacobian_frames = read;
        scope
    }

    /// The local index of program frame `frame`, if it is in the scope.
    pub fn frame(&self, frame: usize) -> Option<usize> {
        self.frames.binary_search(&frame).ok()
    }

    /// The local index of program object `object`, if it is in the scope.
    pub fn object(&self, object: usize) -> Option<usize> {
        self.objects.binary_search(&object).ok()
    }

    /// The program frames, by local index.
    pub fn frames(&self) -> &[usize] {
        &self.frames
    }

    /// The program objects, by local index.
    pub fn objects(&self) -> &[usize] {
        &self.objects
    }

    /// The program frames whose Jacobians are computed (the frames read), sorted.
    pub fn jacobian_frames(&self) -> &[usize] {
        &self.jacobian_frames
    }
}

/// The kinematic structure of a [`Scope`] of a program's scene; frames and objects are its
/// local indices.
#[derive(Debug, Clone)]
pub struct Kinematics {
    scope: Scope,
    frames: Vec<KinFrame>,
    n_joints: usize,
    /// Frames of each object's subtree (the object frame first), flattened.
    object_frames: Vec<usize>,
    object_ranges: Vec<(usize, usize)>,
    /// Configuration joints that move each frame (through its ancestors' motions), in the
    /// order they first occur from the root, flattened.
    chain: Vec<usize>,
    chain_ranges: Vec<(usize, usize)>,
    /// Ancestor frames (the frame itself included) that have a motion, root first, flattened.
    motion_chain: Vec<usize>,
    motion_ranges: Vec<(usize, usize)>,
}

/// World poses and Jacobians of every frame, in a local space of `m` columns.
#[derive(Debug, Clone)]
pub struct FrameTable {
    m: usize,
    pos: Vec<Vector3<f64>>,
    rot: Vec<Matrix3<f64>>,
    /// The world axis of each frame's joint motion times its mimic multiplier (zero without
    /// a motion): the Jacobian column its joint contributes.
    axis: Vec<Vector3<f64>>,
    /// Row-major 3×m blocks, one per frame.
    jac_p: Vec<f64>,
    jac_w: Vec<f64>,
}

impl FrameTable {
    /// A table for `frames` frames and `m` local columns.
    pub fn new(frames: usize, m: usize) -> Self {
        Self {
            m,
            pos: vec![Vector3::zeros(); frames],
            rot: vec![Matrix3::identity(); frames],
            axis: vec![Vector3::zeros(); frames],
            jac_p: vec![0.0; frames * 3 * m],
            jac_w: vec![0.0; frames * 3 * m],
        }
    }

    /// Number of local columns.
    pub fn columns(&self) -> usize {
        self.m
    }

    /// World position of a frame's origin [m].
    pub fn pos(&self, f: usize) -> &Vector3<f64> {
        &self.pos[f]
    }

    /// World orientation of a frame.
    pub fn rot(&self, f: usize) -> &Matrix3<f64> {
        &self.rot[f]
    }

    /// ∂p/∂x, row-major 3×m.
    pub fn jac_p(&self, f: usize) -> &[f64] {
        &self.jac_p[f * 3 * self.m..(f + 1) * 3 * self.m]
    }

    /// The angular Jacobian (maps ẋ to the world angular velocity), row-major 3×m.
    pub fn jac_w(&self, f: usize) -> &[f64] {
        &self.jac_w[f * 3 * self.m..(f + 1) * 3 * self.m]
    }

    /// Column c of the Jacobians of the frame at block offset `dst` from its parent's at
    /// `src`, with lever r: `J_ω = J_ω(p)`, `J_p = J_p(p) − [r]× J_ω(p)`.
    #[inline(always)]
    fn shift_column(&mut self, src: usize, dst: usize, c: usize, r: &Vector3<f64>) {
        let m = self.m;
        let w = Vector3::new(self.jac_w[src + c], self.jac_w[src + m + c], self.jac_w[src + 2 * m + c]);
        let dp = w.cross(r);
        for k in 0..3 {
            self.jac_w[dst + k * m + c] = w[k];
            self.jac_p[dst + k * m + c] = self.jac_p[src + k * m + c] + dp[k];
        }
    }

    /// Sets a frame's pose and Jacobians (zero Jacobians if `jac` is `None`).
    pub fn set(&mut self, f: usize, pos: Vector3<f64>, rot: Matrix3<f64>, jac: Option<(&[f64], &[f64])>) {
        self.pos[f] = pos;
        self.rot[f] = rot;
        let m = self.m;
        let (jp, jw) = (&mut self.jac_p[f * 3 * m..(f + 1) * 3 * m], &mut self.jac_w[f * 3 * m..(f + 1) * 3 * m]);
        match jac {
            Some((p, w)) => {
                jp.copy_from_slice(p);
                jw.copy_from_slice(w);
            }
            None => {
                jp.fill(0.0);
                jw.fill(0.0);
            }
        }
    }
}

impl Kinematics {
    /// The kinematics of a program's whole scene (which must be valid).
    pub fn new(program: &Program) -> Self {
        Self::scoped(program, Scope::all(program))
    }

    /// The kinematics of a scope of a (valid) program's scene. A robot frame of the scope that
    /// has no joint and is not read ([`Scope::jacobian_frames`]) is passed through: its pose is
    /// never computed (its table entry stays as [`FrameTable::new`] made it), and its children
    /// compose its origin into theirs — the same poses up to rounding, for fewer products.
    /// Over the whole scene ([`Kinematics::new`]) every frame is read and computed.
    ///
    /// # Memory
    /// Linear in the scope's frames (times their depth).
    pub fn scoped(program: &Program, scope: Scope) -> Self {
        let mut frames: Vec<KinFrame> = scope
            .frames
            .iter()
            .map(|&g| {
                let f = &program.scene.frames[g];
                let (origin_t, origin_r) = pose_parts(&f.origin);
                let motion = f.joint.map(|j| {
                    let jt = &program.joints[j];
                    Motion { col: j, kind: jt.kind, axis: Vector3::from(jt.axis), scale: 1.0, offset: 0.0 }
                });
                KinFrame {
                    parent: f.parent.and_then(|p| scope.frame(p)),
                    origin_t,
                    origin_r,
                    motion,
                    under_object: None,
                    jacobian: scope.jacobian_frames.binary_search(&g).is_ok(),
                    pass_through: false,
                }
            })
            .collect();
        for m in &program.mimics {
            if let Some(f) = scope.frame(m.frame) {
                frames[f].motion = Some(Motion {
                    col: m.driver,
                    kind: m.kind,
                    axis: Vector3::from(m.axis),
                    scale: m.multiplier,
                    offset: m.offset,
                });
            }
        }
        for i in 0..frames.len() {
            let under = match (program.scene.frames[scope.frames[i]].object, frames[i].parent) {
                (Some(o), _) => scope.object(o),
                (None, Some(p)) => frames[p].under_object,
                (None, None) => None,
            };
            frames[i].under_object = under;
        }
        // Fixed links between the frames that are read or move (a robot's base, flange and
        // hand on the way to its tool) are passed through: a child of one takes the parent's
        // origin into its own, `origin ← origin_p ∘ origin`, and hangs from the parent's
        // parent. Parents precede children, so whole chains of them fold into one origin.
        for i in 0..frames.len() {
            if let Some(p) = frames[i].parent.filter(|&p| frames[p].pass_through) {
                let (t, r) = (
                    frames[p].origin_t + frames[p].origin_r * frames[i].origin_t,
                    frames[p].origin_r * frames[i].origin_r,
                );
                (frames[i].origin_t, frames[i].origin_r, frames[i].parent) = (t, r, frames[p].parent);
            }
            let f = &frames[i];
            let pass_through = f.parent.is_some() && f.motion.is_none() && !f.jacobian && f.under_object.is_none();
            frames[i].pass_through = pass_through;
        }
        let mut kin = Kinematics {
            frames,
            n_joints: program.joints.len(),
            object_frames: Vec::new(),
            object_ranges: Vec::new(),
            chain: Vec::new(),
            chain_ranges: Vec::new(),
            motion_chain: Vec::new(),
            motion_ranges: Vec::new(),
            scope,
        };
        // Each object's subtree: its frame first (it precedes the frames fixed on it).
        let mut by_object: Vec<Vec<usize>> = vec![Vec::new(); kin.scope.objects.len()];
        for (f, fr) in kin.frames.iter().enumerate() {
            if let Some(o) = fr.under_object {
                by_object[o].push(f);
            }
        }
        for list in by_object {
            let start = kin.object_frames.len();
            kin.object_frames.extend(list);
            kin.object_ranges.push((start, kin.object_frames.len()));
        }
        for f in 0..kin.frames.len() {
            let start = kin.motion_chain.len();
            let mut cur = Some(f);
            while let Some(c) = cur {
                if kin.frames[c].motion.is_some() {
                    kin.motion_chain.push(c);
                }
                cur = kin.frames[c].parent;
            }
            kin.motion_chain[start..].reverse();
            kin.motion_ranges.push((start, kin.motion_chain.len()));
            let chain_start = kin.chain.len();
            for i in start..kin.motion_chain.len() {
                let j = kin.frames[kin.motion_chain[i]].motion.map_or(0, |m| m.col);
                if !kin.chain[chain_start..].contains(&j) {
                    kin.chain.push(j);
                }
            }
            kin.chain_ranges.push((chain_start, kin.chain.len()));
        }
        kin
    }

    /// The part of the scene these kinematics cover (local index → program index).
    pub fn scope(&self) -> &Scope {
        &self.scope
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// Number of robot joints (the first local columns).
    pub fn joints(&self) -> usize {
        self.n_joints
    }

    /// The configuration joints that move a frame (its ancestors' joints and the drivers of
    /// their mimic joints), root first.
    pub fn ancestor_joints(&self, f: usize) -> &[usize] {
        let (s, e) = self.chain_ranges[f];
        &self.chain[s..e]
    }

    /// The object a frame belongs to (is, or is fixed on), if any.
    pub fn object_of(&self, f: usize) -> Option<usize> {
        self.frames[f].under_object
    }

    /// Computes every frame that is not part of an object subtree (nor passed through, see
    /// [`Kinematics::scoped`]) from the joint positions `q`, with the Jacobians of those the
    /// scope reads ([`Scope::jacobian_frames`]) in columns `0..n_joints` of the table (the
    /// others' are left as they were).
    ///
    /// # Real-time
    /// No allocation.
    pub fn update_robot(&self, q: &[f64], table: &mut FrameTable) {
        self.update(q, 0..self.frames.len(), table, true);
    }

    /// [`Kinematics::update_robot`] without Jacobians: the robot frames' poses only (their
    /// Jacobians are left as they were, stale).
    ///
    /// # Real-time
    /// No allocation.
    pub fn update_robot_poses(&self, q: &[f64], table: &mut FrameTable) {
        self.update(q, 0..self.frames.len(), table, false);
    }

    /// [`Kinematics::update_robot`] for some frames only: `frames` (local indices, each after
    /// its parent, their parents computed before or listed too).
    ///
    /// # Real-time
    /// No allocation.
    pub fn update_robot_frames(&self, q: &[f64], frames: impl IntoIterator<Item = usize>, table: &mut FrameTable) {
        self.update(q, frames, table, true);
    }

    /// [`Kinematics::update_robot_frames`] without Jacobians (they are left as they were,
    /// stale).
    ///
    /// # Real-time
    /// No allocation.
    pub fn update_robot_frame_poses(&self, q: &[f64], frames: impl IntoIterator<Item = usize>, table: &mut FrameTable) {
        self.update(q, frames, table, false);
    }

    fn update(&self, q: &[f64], frames: impl IntoIterator<Item = usize>, table: &mut FrameTable, jacobians: bool) {
        for f in frames {
            let fr = &self.frames[f];
            if fr.under_object.is_some() || fr.pass_through {
                continue;
            }
            let Some(p) = fr.parent else {
                table.set(f, Vector3::zeros(), Matrix3::identity(), None);
                continue;
            };
            self.propagate(f, p, q, table, jacobians);
        }
    }

    /// Places an object (and the frames fixed on it) as its mode says, with the Jacobian of
    /// its pose in the table's columns. Frames the object depends on (an attached object's
    /// parent) must already be computed.
    ///
    /// # Real-time
    /// No allocation.
    pub fn place_object(&self, object: usize, source: &ObjectSource, table: &mut FrameTable) {
        let (s, e) = self.object_ranges[object];
        let m = table.m;
        let Some(&of) = self.object_frames.get(s) else { return };
        let base = of * 3 * m;
        table.jac_p[base..base + 3 * m].fill(0.0);
        table.jac_w[base..base + 3 * m].fill(0.0);
        let (pos, rot) = match *source {
            ObjectSource::Fixed { t, r } => (t, r),
            ObjectSource::Attached { frame, rel, col } => {
                let (pf, rf) = (table.pos[frame], table.rot[frame]);
                let (t, phi) = (Vector3::new(rel[0], rel[1], rel[2]), Vector3::new(rel[3], rel[4], rel[5]));
                let lever = rf * t;
                // p = p_F + R_F t, R = R_F exp(φ):
                // J_p = J_pF − [R_F t]× J_ωF + R_F dt,  J_ω = J_ωF + R_F J_l(φ) dφ.
                let fb = frame * 3 * m;
                for c in 0..m {
                    let w = Vector3::new(table.jac_w[fb + c], table.jac_w[fb + m + c], table.jac_w[fb + 2 * m + c]);
                    let dp = w.cross(&lever);
                    for k in 0..3 {
                        table.jac_w[base + k * m + c] = w[k];
                        table.jac_p[base + k * m + c] = table.jac_p[fb + k * m + c] + dp[k];
                    }
                }
                if let Some(c0) = col.filter(|c| c + 6 <= m) {
                    let rj = rf * left_jacobian_so3(&phi);
                    for k in 0..3 {
                        for i in 0..3 {
                            table.jac_p[base + k * m + c0 + i] += rf[(k, i)];
                            table.jac_w[base + k * m + c0 + 3 + i] += rj[(k, i)];
                        }
                    }
                }
                (pf + lever, rf * exp_so3(&phi))
            }
            ObjectSource::Sliding { start, start_col, surface, d, col } => {
                // From the start pose (t₀, exp φ₀): p = t₀ + R_S (dx, dy, 0),
                // R = Rz_S(ψ) exp(φ₀) with Rz_S = R_S Rz(ψ) R_Sᵀ, so dp = dt₀ + R_S e_x dx + R_S e_y dy
                // and ε = R_S e_z dψ + Rz_S J_l(φ₀) dφ₀.
                let (t0, phi0) =
                    (Vector3::new(start[0], start[1], start[2]), Vector3::new(start[3], start[4], start[5]));
                let spin = surface * rot_z(d[2]) * surface.transpose();
                if let Some(c0) = col.filter(|c| c + 3 <= m) {
                    for k in 0..3 {
                        table.jac_p[base + k * m + c0] = surface[(k, 0)];
                        table.jac_p[base + k * m + c0 + 1] = surface[(k, 1)];
                        table.jac_w[base + k * m + c0 + 2] = surface[(k, 2)];
                    }
                }
                if let Some(c0) = start_col.filter(|c| c + 6 <= m) {
                    let rj = spin * left_jacobian_so3(&phi0);
                    for k in 0..3 {
                        table.jac_p[base + k * m + c0 + k] += 1.0;
                        for i in 0..3 {
                            table.jac_w[base + k * m + c0 + 3 + i] += rj[(k, i)];
                        }
                    }
                }
                (t0 + surface * Vector3::new(d[0], d[1], 0.0), spin * exp_so3(&phi0))
            }
            ObjectSource::Free { pose, col } => {
                let (t, phi) = (Vector3::new(pose[0], pose[1], pose[2]), Vector3::new(pose[3], pose[4], pose[5]));
                if let Some(c0) = col.filter(|c| c + 6 <= m) {
                    let jl = left_jacobian_so3(&phi);
                    for k in 0..3 {
                        table.jac_p[base + k * m + c0 + k] = 1.0;
                        for i in 0..3 {
                            table.jac_w[base + k * m + c0 + 3 + i] = jl[(k, i)];
                        }
                    }
                }
                (t, exp_so3(&phi))
            }
        };
        table.pos[of] = pos;
        table.rot[of] = rot;
        for &f in &self.object_frames[s + 1..e] {
            if let Some(p) = self.frames[f].parent {
                self.propagate(f, p, &[], table, true);
            }
        }
    }

    /// Places an object at a given pose (no Jacobian).
    pub fn set_object_pose(&self, object: usize, pose: &Pose, table: &mut FrameTable) {
        let (t, r) = pose_parts(pose);
        self.place_object(object, &ObjectSource::Fixed { t, r }, table);
    }

    /// Pose of frame f from its (already computed) parent p, and its Jacobian if `jacobians`
    /// and the frame needs one.
    ///
    /// A robot frame's Jacobian comes from its motion chain: every ancestor joint frame `a`
    /// (the frame itself included) with world axis `u_a` (times its mimic multiplier)
    /// contributes to its column `J_ω += u_a`, `J_p += u_a × (p_f − p_a)` if revolute, or
    /// `J_p += u_a` if prismatic. Only frames the scope reads need it
    /// ([`Scope::jacobian_frames`]): the links between the root and a tool get poses only.
    /// The Jacobian is nonzero only in the columns of the chain
    /// ([`Kinematics::ancestor_joints`]); the other columns are zero from [`FrameTable::new`]
    /// and are never written. Frames fixed on an object follow its Jacobian in every column,
    /// shifted by their lever: `J_ω = J_ω(p)`, `J_p = J_p(p) − [r]× J_ω(p)`.
    fn propagate(&self, f: usize, p: usize, q: &[f64], table: &mut FrameTable, jacobians: bool) {
        let fr = &self.frames[f];
        let (pp, rp) = (table.pos[p], table.rot[p]);
        let mut pos = pp + rp * fr.origin_t;
        let mut rot = rp * fr.origin_r;
        if let Some(Motion { kind, axis, scale, offset, col }) = fr.motion {
            let theta = scale * q.get(col).copied().unwrap_or(0.0) + offset;
            let a_world = rot * axis;
            match kind {
                JointKind::Revolute | JointKind::Continuous => rot = rotate(&rot, &axis, theta),
                JointKind::Prismatic => pos += a_world * theta,
            }
            table.axis[f] = a_world * scale;
        }
        table.pos[f] = pos;
        table.rot[f] = rot;
        if !jacobians {
            return;
        }
        let m = table.m;
        let dst = f * 3 * m;
        if fr.under_object.is_some() {
            let (src, r) = (p * 3 * m, pos - pp);
            for c in 0..m {
                table.shift_column(src, dst, c, &r);
            }
            return;
        }
        if !fr.jacobian {
            return;
        }
        for &c in self.ancestor_joints(f).iter().filter(|&&c| c < m) {
            for k in 0..3 {
                table.jac_p[dst + k * m + c] = 0.0;
                table.jac_w[dst + k * m + c] = 0.0;
            }
        }
        let (s, e) = self.motion_ranges[f];
        for &a in &self.motion_chain[s..e] {
            let Some(Motion { col, kind, .. }) = self.frames[a].motion else { continue };
            if col >= m {
                continue;
            }
            let u = table.axis[a];
            let linear = if kind == JointKind::Prismatic {
                u
            } else {
                for k in 0..3 {
                    table.jac_w[dst + k * m + col] += u[k];
                }
                u.cross(&(pos - table.pos[a]))
            };
            for k in 0..3 {
                table.jac_p[dst + k * m + col] += linear[k];
            }
        }
    }

    /// The world linear velocity of a robot frame's origin for joint velocities `qdot`, and its
    /// Jacobian: `dv_dq` (3×n_joints, row-major) and `dv_dqdot` (= J_p restricted to joints).
    ///
    /// # Real-time
    /// No allocation.
    pub fn velocity(
        &self,
        f: usize,
        qdot: &[f64],
        table: &FrameTable,
        dv_dq: &mut [f64],
        dv_dqdot: &mut [f64],
    ) -> Vector3<f64> {
        let n = self.n_joints;
        let m = table.m;
        let jp = table.jac_p(f);
        let col = |j: usize| Vector3::new(jp[j], jp[m + j], jp[2 * m + j]);
        let mut v = Vector3::zeros();
        for j in 0..n.min(m) {
            let c = col(j);
            v += c * qdot.get(j).copied().unwrap_or(0.0);
            for k in 0..3 {
                dv_dqdot[k * n + j] = c[k];
            }
        }
        dv_dq[..3 * n].fill(0.0);
        let (s, e) = self.motion_ranges[f];
        let pf = table.pos[f];
        // suffix = Σ_{k ≥ i} u_k θ̇_k over the chain; omega_before = Σ_{k < i, revolute} θ̇_k a_k.
        let mut suffix = v;
        let mut omega_before = Vector3::zeros();
        for &jf in &self.motion_chain[s..e] {
            let Some(Motion { col: j, kind, axis, scale, .. }) = self.frames[jf].motion else { continue };
            let a = table.rot[jf] * axis;
            let revolute = kind != JointKind::Prismatic;
            let u = if revolute { a.cross(&(pf - table.pos[jf])) } else { a };
            let mut d = omega_before.cross(&u);
            if revolute {
                d += a.cross(&suffix);
            }
            if j < n {
                for k in 0..3 {
                    dv_dq[k * n + j] += scale * d[k];
                }
            }
            let theta_dot = scale * qdot.get(j).copied().unwrap_or(0.0);
            suffix -= u * theta_dot;
            if revolute {
                omega_before += a * theta_dot;
            }
        }
        v
    }
}

/// `R · Rot(a, θ)` for a unit axis a. About a coordinate axis e_k, `Rot` has the entries 1, c
/// and ±s only (exactly so in [`nalgebra::Rotation3::from_axis_angle`]), so the product is
/// two columns mixed and one kept — the same numbers as the general product, for a third of
/// its work (URDF joints mostly turn about z).
fn rotate(r: &Matrix3<f64>, axis: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let Some(k) = (0..3).find(|&k| axis[k] == 1.0 && axis[(k + 1) % 3] == 0.0 && axis[(k + 2) % 3] == 0.0) else {
        return r * nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(*axis), theta).into_inner();
    };
    if theta == 0.0 {
        return *r;
    }
    // Columns i, j follow k cyclically: Rot e_i = c e_i + s e_j, Rot e_j = −s e_i + c e_j.
    let (s, c) = theta.sin_cos();
    let col = |i: usize| Vector3::new(r[(0, i)], r[(1, i)], r[(2, i)]);
    let (ri, rj) = (col((k + 1) % 3), col((k + 2) % 3));
    let (ni, nj) = (ri * c + rj * s, ri * -s + rj * c);
    match k {
        0 => Matrix3::from_columns(&[col(0), ni, nj]),
        1 => Matrix3::from_columns(&[nj, col(1), ni]),
        _ => Matrix3::from_columns(&[ni, nj, col(2)]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The coordinate-axis rotation gives the general product's numbers.
    #[test]
    fn rotation_about_a_coordinate_axis_equals_the_general_product() {
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.5).into_inner();
        for k in 0..3 {
            let axis = Vector3::ith(k, 1.0);
            for step in -20..=20 {
                let theta = 0.37 * f64::from(step);
                let general =
                    r * nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), theta).into_inner();
                assert_eq!(rotate(&r, &axis, theta), general, "axis {k}, θ = {theta}");
            }
        }
    }
}
