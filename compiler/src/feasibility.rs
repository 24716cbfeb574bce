//! Structural feasibility: constraints that can never hold given the declared scene, found
//! before the run. Both checks are conservative — a constraint that some motion satisfies is
//! never reported:
//!
//! - a constraint of constants and world-fixed frames only (no robot frame, no object, no
//!   DOF) is evaluated here with the runtime's own operations (`feature::fold`) and judgement
//!   (`ConstraintKind::violation`); violated beyond its tolerance, it can never hold
//!   (`never-holds`, an error, which [`crate::sequence`] reports in place of
//!   `no-decision-variable`);
//! - a waypoint `pos(F) == P`, with F on a robot's kinematic chain and P read from constants,
//!   world-fixed frames and objects at their declared poses (no mode has moved them yet), is
//!   out of reach when `|P − root| > reach + √3·tol`: `root` is where the chain's first moving
//!   joint sits, `reach` the lengths of the offsets between the frames below it plus every
//!   prismatic joint's largest travel — an upper bound of `|pos(F) − root|` over all
//!   configurations, joint limits of rotations ignored — and √3·tol because the waypoint check
//!   allows each component its tolerance (`out-of-reach`, a warning: objects are sensed, and
//!   may have been moved within reach by the time the phase runs).

use nalgebra::{Matrix3, Vector3};
use secmpc_dsl::ast::CmpOp;
use secmpc_dsl::diag::Diagnostic;
use secmpc_runtime::eval::Kind;
use secmpc_runtime::feature::fold;
use secmpc_runtime::geom::pose_parts;
use secmpc_runtime::program::{JointKind, ModeTimeline, Op, ValueType};

use crate::typed::{Checked, ConstraintIr, Residual, Scene, TExpr, TKind};

/// A constraint of constants and world-fixed frames only that is violated beyond its
/// tolerance: the `never-holds` error, or `None` when it holds or reads anything else.
/// `kind` says which list of phase `phase` it is in.
pub(crate) fn never_holds(checked: &Checked, c: &ConstraintIr, kind: Kind, phase: &str) -> Option<Diagnostic> {
    let statics = Statics::new(&checked.scene);
    let fixed = Admit { robots: false, objects: &[] };
    let (_, residual) = match c.residual() {
        Residual::Side(e) => statics.value(e, fixed)?,
        Residual::Op(op, args) => statics.apply(&op, &args, fixed)?,
    };
    let (list, default_tol, consequence) = match kind {
        Kind::Waypoint => ("waypoint", checked.options.waypoint_tol, format!("phase `{phase}` can never complete")),
        Kind::Running => {
            ("running", checked.options.running_tol, format!("phase `{phase}` always fails its running check"))
        }
    };
    let tol = c.tol.unwrap_or(default_tol);
    let off = c.kind().violation(&residual);
    // A margin for rounding: the runtime evaluates the same operations, not the same bits.
    if !(off > tol * (1.0 + 1e-9) + 1e-12) {
        return None;
    }
    Some(
        Diagnostic::error(
            "never-holds",
            format!("{list} `{}` of phase `{phase}` can never hold", c.name),
            c.span,
            format!("constant, and off by {} (tolerance {})", number(off), number(tol)),
        )
        .with_help(format!(
            "it reads only constants and frames fixed in the world, so {consequence}; correct the values, or \
             name a robot frame, a dof or an object"
        )),
    )
}

/// Waypoints `pos(F) == P` (either way round) out of reach of F's kinematic chain: one
/// `out-of-reach` warning each. `timeline` is the objects' modes at every phase.
pub(crate) fn check_reach(checked: &Checked, timeline: &ModeTimeline, diags: &mut Vec<Diagnostic>) {
    let scene = &checked.scene;
    let statics = Statics::new(scene);
    let objects = scene.objects.len();
    let last = checked.phases.len().checked_sub(1);
    let ever_moved: Vec<bool> =
        (0..objects).map(|o| last.is_some_and(|l| timeline.get(l, o).since.is_some())).collect();
    for (k, phase) in checked.phases.iter().enumerate() {
        // An object is where it was declared until a mode moves it; in a repeating tail, a
        // mode of any phase may have moved it in an earlier lap.
        let lap = checked.repeat_from.is_some_and(|r| k >= r);
        let declared: Vec<bool> =
            (0..objects).map(|o| timeline.get(k, o).mode.is_none() && !(lap && ever_moved[o])).collect();
        let admit = Admit { robots: false, objects: &declared };
        for c in phase.waypoint.iter().filter(|c| c.op == CmpOp::Eq) {
            for (tool, target) in [(&c.lhs, &c.rhs), (&c.rhs, &c.lhs)] {
                let TKind::Node(Op::FramePos { frame }, _) = tool.kind else { continue };
                let Some(chain) = statics.chain(frame) else { continue };
                let Some((ValueType::Vec(3), p)) = statics.value(target, admit) else { continue };
                let p = Vector3::new(p[0], p[1], p[2]);
                let distance = (p - chain.root).norm();
                let slack = 3.0_f64.sqrt() * c.tol.unwrap_or(checked.options.waypoint_tol);
                if !(distance > chain.reach + slack) {
                    continue;
                }
                diags.push(out_of_reach(checked, c, &phase.name, frame, target, &p, &chain));
            }
        }
    }
}

/// The `out-of-reach` warning of waypoint `c` of phase `phase`: `pos(frame) == target`, the
/// target at `p`, beyond the reach of `frame`'s chain.
fn out_of_reach(
    checked: &Checked,
    c: &ConstraintIr,
    phase: &str,
    frame: usize,
    target: &TExpr,
    p: &Vector3<f64>,
    chain: &Chain,
) -> Diagnostic {
    let scene = &checked.scene;
    let distance = (p - chain.root).norm();
    let robot = &scene.robots[chain.robot].name;
    let tool = &scene.frames[frame].name;
    // The objects the target reads, in order, each once.
    let mut read: Vec<usize> = Vec::new();
    target.walk(&mut |n| {
        if let TKind::Node(Op::FramePos { frame: f } | Op::FrameRot { frame: f } | Op::FramePose { frame: f }, _) =
            n.kind
            && let Some(o) = scene.object_of(f)
            && !read.contains(&o)
        {
            read.push(o);
        }
    });
    let names: Vec<String> = read.iter().map(|&o| format!("`{}`", scene.objects[o].name)).collect();
    let what = match target.kind {
        TKind::Node(Op::FramePos { frame: f }, _) if scene.frames[f].object.is_some() => {
            format!("`{}` at {}", scene.frames[f].name, point(p))
        }
        _ => format!("the target {}", point(p)),
    };
    let unless = if names.is_empty() {
        String::new()
    } else {
        format!(", or ignore this if {} will have been moved within reach by the time it runs", names.join(" and "))
    };
    let mut d = Diagnostic::warning(
        "out-of-reach",
        format!(
            "{what} is {distance:.2} m from {robot}'s base; the chain to {tool} reaches at most {:.2} m",
            chain.reach
        ),
        c.span,
        format!("out of reach in phase `{phase}`"),
    )
    .with_help(format!(
        "the reach is an upper bound: the link offsets from {robot}'s first moving joint (at {}) to {tool}, plus \
         the travel of its prismatic joints; bring the target nearer or move the robot (`at (x, y, z)` on its \
         declaration){unless}",
        point(&chain.root)
    ));
    for &o in &read {
        let object = &scene.objects[o];
        d = d.with_label(object.span, format!("`{}` declared here", object.name));
    }
    d
}

/// Which frames a pose may be read from at compile time. Frames a joint moves never are.
#[derive(Debug, Clone, Copy)]
struct Admit<'a> {
    /// Robot frames no joint moves (a robot's base).
    robots: bool,
    /// Object `o` at its declared pose where `objects[o]`.
    objects: &'a [bool],
}

/// Where a robot frame's kinematic chain starts and how far the frame can get from there.
#[derive(Debug, Clone, Copy)]
struct Chain {
    robot: usize,
    /// The world position of the chain's first moving joint (at any configuration).
    root: Vector3<f64>,
    /// An upper bound of the distance of the frame's origin from `root` [m].
    reach: f64,
}

/// The scene's frames as far as compile time knows them.
struct Statics<'a> {
    scene: &'a Scene,
    /// The robot of every frame: its links and the frames fixed on them.
    robot: Vec<Option<usize>>,
}

impl<'a> Statics<'a> {
    fn new(scene: &'a Scene) -> Self {
        let mut robot: Vec<Option<usize>> = vec![None; scene.frames.len()];
        for (r, ir) in scene.robots.iter().enumerate() {
            for &(_, f) in &ir.links {
                if let Some(slot) = robot.get_mut(f) {
                    *slot = Some(r);
                }
            }
        }
        // Parents precede children, so one pass reaches frames fixed on frames fixed on links.
        for f in 0..scene.frames.len() {
            if robot[f].is_none()
                && let Some(p) = scene.frames[f].parent.filter(|&p| p < f)
            {
                robot[f] = robot[p];
            }
        }
        Self { scene, robot }
    }

    /// Whether a joint or mimic joint moves frame `f` relative to its parent.
    fn moves(&self, f: usize) -> bool {
        self.scene.frames[f].joint.is_some() || self.scene.mimics.iter().any(|m| m.frame == f)
    }

    /// The largest distance joint motion moves frame `f`'s origin from where its parent and
    /// origin put it: a prismatic joint's largest |q| [m]; 0 for rotations and fixed frames.
    fn travel(&self, f: usize) -> f64 {
        let largest = |j: usize| self.scene.joints.get(j).map_or(f64::INFINITY, |j| j.lower.abs().max(j.upper.abs()));
        if let Some(j) = self.scene.frames[f].joint {
            let prismatic = self.scene.joints.get(j).is_none_or(|j| j.kind == JointKind::Prismatic);
            return if prismatic { largest(j) } else { 0.0 };
        }
        match self.scene.mimics.iter().find(|m| m.frame == f) {
            Some(m) if m.kind == JointKind::Prismatic => m.multiplier.abs() * largest(m.driver) + m.offset.abs(),
            _ => 0.0,
        }
    }

    /// The frames from `f` up to the world (`None` for a frame out of range or a broken tree).
    fn path(&self, f: usize) -> Option<Vec<usize>> {
        let frames = &self.scene.frames;
        let mut path = vec![f];
        let mut at = frames.get(f)?;
        while let Some(p) = at.parent {
            if path.len() > frames.len() {
                return None;
            }
            path.push(p);
            at = frames.get(p)?;
        }
        Some(path)
    }

    /// The world pose of frame `f` if nothing on its chain can move: no joint, robot frames
    /// and objects only as `admit` allows.
    fn pose(&self, f: usize, admit: Admit<'_>) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let mut t = Vector3::zeros();
        let mut r = Matrix3::identity();
        // From `f` up: the pose so far is of `f` in the current frame's parent.
        for x in self.path(f)? {
            let fr = &self.scene.frames[x];
            if self.moves(x) || (self.robot[x].is_some() && !admit.robots) {
                return None;
            }
            let (ot, or) = match fr.object {
                Some(o) if admit.objects.get(o).copied().unwrap_or(false) => {
                    pose_parts(&self.scene.objects.get(o)?.pose)
                }
                Some(_) => return None,
                None => pose_parts(&fr.origin),
            };
            t = ot + or * t;
            r = or * r;
            if fr.object.is_some() {
                break; // an object's pose is in the world
            }
        }
        Some((t, r))
    }

    /// The chain of robot frame `f`, if a joint moves it.
    fn chain(&self, f: usize) -> Option<Chain> {
        let robot = self.robot.get(f).copied().flatten()?;
        let path = self.path(f)?;
        let top = path.iter().rposition(|&x| self.moves(x))?;
        let mut reach = 0.0;
        for (i, &x) in path[..=top].iter().enumerate() {
            if i < top {
                reach += Vector3::from(self.scene.frames[x].origin.translation).norm();
            }
            reach += self.travel(x);
        }
        let first = &self.scene.frames[path[top]];
        let (t, r) = self.pose(first.parent?, Admit { robots: true, objects: &[] })?;
        Some(Chain { robot, root: t + r * Vector3::from(first.origin.translation), reach })
    }

    /// The value of an expression whose leaves are constants and frames whose poses `admit`
    /// allows reading.
    fn value(&self, e: &TExpr, admit: Admit<'_>) -> Option<(ValueType, Vec<f64>)> {
        match &e.kind {
            TKind::Const(v) => Some((e.ty.value_type()?, v.clone())),
            TKind::Node(op, args) if args.is_empty() => {
                let (t, r) = match *op {
                    Op::FramePos { frame } | Op::FrameRot { frame } | Op::FramePose { frame } => {
                        self.pose(frame, admit)?
                    }
                    _ => return None,
                };
                Some(match op {
                    Op::FramePos { .. } => (ValueType::Vec(3), t.as_slice().to_vec()),
                    Op::FrameRot { .. } => (ValueType::Rot, r.as_slice().to_vec()),
                    _ => (ValueType::Pose, t.iter().chain(r.iter()).copied().collect()),
                })
            }
            TKind::Node(op, args) => self.apply(op, &args.iter().collect::<Vec<_>>(), admit),
            TKind::Frame(_) | TKind::Str(_) | TKind::Error => None,
        }
    }

    /// An operation on expressions' values ([`Statics::value`]), folded as the runtime does.
    fn apply(&self, op: &Op, args: &[&TExpr], admit: Admit<'_>) -> Option<(ValueType, Vec<f64>)> {
        let values = args.iter().map(|a| self.value(a, admit)).collect::<Option<Vec<_>>>()?;
        let refs: Vec<(ValueType, &[f64])> = values.iter().map(|(t, v)| (*t, v.as_slice())).collect();
        fold(op, &refs)
    }
}

/// A number for a message: at most four decimals, trailing zeros dropped.
fn number(x: f64) -> String {
    let s = format!("{:.4}", x + 0.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

/// A point for a message: `(x, y, z)`.
fn point(p: &Vector3<f64>) -> String {
    format!("({}, {}, {})", number(p.x), number(p.y), number(p.z))
}
