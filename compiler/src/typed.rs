//! The typed program: every name resolved to an index, every expression typed and constant
//! parts folded. This is what `--emit typed` prints and what `lower` turns into a `Program`.

use std::fmt::{self, Write as _};

use secmpc_dsl::Span;
use secmpc_dsl::ast::CmpOp;
use secmpc_runtime::program::{
    ConstraintKind, DofKind, EventKind, Joint, MimicJoint, Mode, Op, Options, Pose, RobotModel, Shape, Trigger,
    ValueType,
};

/// The type of an expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// A vector of 1 (scalar), 2 or 3 entries.
    Num(u8),
    Rot,
    Pose,
    Frame,
    Str,
    /// An expression that already produced a diagnostic.
    Error,
}

impl Ty {
    pub const SCALAR: Ty = Ty::Num(1);
    pub const VEC2: Ty = Ty::Num(2);
    pub const VEC3: Ty = Ty::Num(3);

    /// The runtime value type, for types that have one.
    pub fn value_type(self) -> Option<ValueType> {
        match self {
            Ty::Num(n) => Some(ValueType::Vec(n)),
            Ty::Rot => Some(ValueType::Rot),
            Ty::Pose => Some(ValueType::Pose),
            _ => None,
        }
    }

    /// The type of a runtime value type.
    pub fn of(v: ValueType) -> Ty {
        match v {
            ValueType::Vec(n) => Ty::Num(n),
            ValueType::Rot => Ty::Rot,
            ValueType::Pose => Ty::Pose,
        }
    }

    /// The name used in the language.
    pub fn name(self) -> &'static str {
        match self {
            Ty::Num(1) => "scalar",
            Ty::Num(2) => "vec2",
            Ty::Num(3) => "vec3",
            Ty::Num(_) => "vector",
            Ty::Rot => "rot",
            Ty::Pose => "pose",
            Ty::Frame => "frame",
            Ty::Str => "string",
            Ty::Error => "{error}",
        }
    }
}

impl fmt::Display for Ty {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A typed expression.
#[derive(Debug, Clone, PartialEq)]
pub struct TExpr {
    pub kind: TKind,
    pub ty: Ty,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum TKind {
    /// A constant value, stored as the runtime stores it (`ty.storage()` entries).
    Const(Vec<f64>),
    /// A frame (only as an argument of frame functions).
    Frame(usize),
    Str(String),
    /// An operation; leaves (frames, DOFs, distances) have no arguments.
    Node(Op, Vec<TExpr>),
    /// A placeholder after an error.
    Error,
}

impl TExpr {
    /// Whether the expression reads a DOF.
    pub fn reads_dof(&self) -> bool {
        let mut any = false;
        self.walk(&mut |n| any |= matches!(n.kind, TKind::Node(Op::Dof { .. }, _)));
        any
    }

    /// An error placeholder.
    pub fn error(span: Span) -> TExpr {
        TExpr { kind: TKind::Error, ty: Ty::Error, span }
    }

    /// A scalar constant.
    pub fn scalar(v: f64, span: Span) -> TExpr {
        TExpr { kind: TKind::Const(vec![v]), ty: Ty::SCALAR, span }
    }

    /// The constant value, if this is one.
    pub fn constant(&self) -> Option<&[f64]> {
        match &self.kind {
            TKind::Const(v) => Some(v),
            _ => None,
        }
    }

    /// Visits every node, parents first.
    pub fn walk(&self, f: &mut impl FnMut(&TExpr)) {
        f(self);
        if let TKind::Node(_, args) = &self.kind {
            for a in args {
                a.walk(f);
            }
        }
    }
}

/// The scene: frames, joints, robots, objects.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// `frames[0]` is the world; parents precede children.
    pub frames: Vec<FrameIr>,
    pub joints: Vec<Joint>,
    /// Joints that follow a configuration joint (each moves one frame).
    pub mimics: Vec<MimicJoint>,
    pub robots: Vec<RobotIr>,
    pub objects: Vec<ObjectIr>,
}

#[derive(Debug, Clone)]
pub struct FrameIr {
    pub name: String,
    pub parent: Option<usize>,
    pub origin: Pose,
    pub joint: Option<usize>,
    pub object: Option<usize>,
    pub shapes: Vec<Shape>,
    /// Where it was declared (a robot's frames: the robot declaration).
    pub span: Span,
}

#[derive(Debug, Clone)]
pub struct RobotIr {
    pub name: String,
    pub model: RobotModel,
    pub base_frame: usize,
    pub joints: Vec<usize>,
    /// Link name → frame index.
    pub links: Vec<(String, usize)>,
    pub span: Span,
}

#[derive(Debug, Clone)]
pub struct ObjectIr {
    pub name: String,
    pub frame: usize,
    pub pose: Pose,
    pub span: Span,
}

impl Scene {
    /// Whether a frame moves with the robot joints (a joint or mimic joint among its ancestors).
    pub fn driven_by_joints(&self, mut f: usize) -> bool {
        loop {
            let fr = &self.frames[f];
            if fr.joint.is_some() || self.mimics.iter().any(|m| m.frame == f) {
                return true;
            }
            match fr.parent {
                Some(p) => f = p,
                None => return false,
            }
        }
    }

    /// The object a frame is or is fixed on.
    pub fn object_of(&self, mut f: usize) -> Option<usize> {
        loop {
            let fr = &self.frames[f];
            if let Some(o) = fr.object {
                return Some(o);
            }
            f = fr.parent?;
        }
    }
}

/// A manipulation DOF.
#[derive(Debug, Clone)]
pub struct DofIr {
    pub name: String,
    pub kind: DofKind,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub init: Option<TExpr>,
    pub span: Span,
}

/// A constraint `lhs OP rhs`.
#[derive(Debug, Clone)]
pub struct ConstraintIr {
    pub name: String,
    pub span: Span,
    pub op: CmpOp,
    pub lhs: TExpr,
    pub rhs: TExpr,
    pub scale: f64,
    pub tol: Option<f64>,
}

impl ConstraintIr {
    /// Equality or inequality, as the runtime judges it.
    pub fn kind(&self) -> ConstraintKind {
        if self.op == CmpOp::Eq { ConstraintKind::Eq } else { ConstraintKind::Ineq }
    }

    /// How the residual (`r = 0` or `r ≤ 0`) is computed from the sides: `lhs − rhs` for `==`
    /// and `<=`, `rhs − lhs` for `>=`, the chordal difference for rotations and poses, and
    /// no operation where the other side is zero.
    pub fn residual(&self) -> Residual<'_> {
        let (l, r) = (&self.lhs, &self.rhs);
        let is_zero = |e: &TExpr| e.constant().is_some_and(|v| v.iter().all(|x| *x == 0.0));
        match (self.op, l.ty) {
            (CmpOp::Eq, Ty::Rot) => Residual::Op(Op::RotDiff, vec![l, r]),
            (CmpOp::Eq, Ty::Pose) => Residual::Op(Op::PoseDiff, vec![l, r]),
            (CmpOp::Ge, _) if is_zero(r) => Residual::Op(Op::Neg, vec![l]),
            (CmpOp::Ge, _) => Residual::Op(Op::Sub, vec![r, l]),
            (_, _) if is_zero(r) => Residual::Side(l),
            _ => Residual::Op(Op::Sub, vec![l, r]),
        }
    }
}

/// A constraint's residual in terms of its sides ([`ConstraintIr::residual`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Residual<'a> {
    /// One side itself.
    Side(&'a TExpr),
    /// An operation on the sides.
    Op(Op, Vec<&'a TExpr>),
}

/// A soft cost `weight · |expr|²`.
#[derive(Debug, Clone)]
pub struct CostIr {
    pub name: String,
    pub span: Span,
    pub expr: TExpr,
    pub weight: f64,
}

#[derive(Debug, Clone)]
pub struct PhaseIr {
    pub name: String,
    pub span: Span,
    pub waypoint: Vec<ConstraintIr>,
    pub running: Vec<ConstraintIr>,
    pub costs: Vec<CostIr>,
    pub modes: Vec<(usize, Mode, Span)>,
    pub events: Vec<(EventKind, Vec<usize>)>,
    pub restart: Option<usize>,
}

#[derive(Debug, Clone)]
pub struct ScenarioIr {
    pub name: String,
    pub events: Vec<(Trigger, secmpc_runtime::program::Action, Span)>,
}

/// A checked program.
#[derive(Debug, Clone, Default)]
pub struct Checked {
    pub scene: Scene,
    pub dofs: Vec<DofIr>,
    pub phases: Vec<PhaseIr>,
    pub repeat_from: Option<usize>,
    pub options: Options,
    pub scenarios: Vec<ScenarioIr>,
}

impl Checked {
    /// The readable dump printed by `secmpc compile --emit typed`.
    pub fn dump(&self) -> String {
        let mut s = String::new();
        let frame = |f: usize| self.scene.frames.get(f).map_or("?", |fr| fr.name.as_str()).to_string();
        let _ = writeln!(s, "frames:");
        for (f, fr) in self.scene.frames.iter().enumerate() {
            let parent = fr.parent.map(frame).unwrap_or_else(|| "-".into());
            let mimic = self.scene.mimics.iter().find(|m| m.frame == f).map(|m| {
                let driver = &self.scene.joints[m.driver].name;
                format!(" joint {} = {} * {driver} + {}", m.name, m.multiplier, m.offset)
            });
            let joint = fr.joint.map(|j| format!(" joint {}", self.scene.joints[j].name)).or(mimic).unwrap_or_default();
            let object = fr.object.map(|_| " (sensed)".to_string()).unwrap_or_default();
            let _ = writeln!(s, "  {} on {}{}{}{}", fr.name, parent, joint, object, shapes(&fr.shapes));
        }
        let _ = writeln!(s, "joints:");
        for j in &self.scene.joints {
            let _ =
                writeln!(s, "  {} {:?} axis {:?} [{}, {}] home {}", j.name, j.kind, j.axis, j.lower, j.upper, j.home);
        }
        let _ = writeln!(s, "dofs:");
        for d in &self.dofs {
            let init = d.init.as_ref().map(|e| format!(" = {}", self.expr(e))).unwrap_or_default();
            let _ = writeln!(s, "  {}: {:?} in [{:?}, {:?}]{init}", d.name, d.kind, d.lower, d.upper);
        }
        let _ = writeln!(s, "phases:");
        for (i, p) in self.phases.iter().enumerate() {
            let repeat = if self.repeat_from == Some(i) { "  (repeat from here)" } else { "" };
            let _ = writeln!(s, "  {i} {}{repeat}", p.name);
            for (o, m, _) in &p.modes {
                let _ = writeln!(s, "    mode {} {:?}", self.scene.objects[*o].name, m);
            }
            for c in &p.waypoint {
                let _ = writeln!(s, "    waypoint {}", self.constraint(c));
            }
            for c in &p.running {
                let _ = writeln!(s, "    running {}", self.constraint(c));
            }
            for c in &p.costs {
                let _ = writeln!(s, "    minimize {}: {} weight {}", c.name, self.expr(&c.expr), c.weight);
            }
            for (e, fs) in &p.events {
                let names: Vec<String> = fs.iter().map(|f| frame(*f)).collect();
                let _ = writeln!(s, "    emit {}({})", e.name(), names.join(", "));
            }
            if let Some(r) = p.restart {
                let _ = writeln!(s, "    restart {}", self.phases[r].name);
            }
        }
        s
    }

    fn constraint(&self, c: &ConstraintIr) -> String {
        let tol = c.tol.map(|t| format!(" tol {t}")).unwrap_or_default();
        format!("{}: {} {} {} scale {}{tol}", c.name, self.expr(&c.lhs), c.op.as_str(), self.expr(&c.rhs), c.scale)
    }

    /// An expression as an S-expression with types: `(sub:vec3 (pos tip) (pos red))`.
    pub fn expr(&self, e: &TExpr) -> String {
        let frame = |f: usize| self.scene.frames.get(f).map_or("?", |fr| fr.name.as_str()).to_string();
        match &e.kind {
            TKind::Const(v) => {
                let items: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
                if items.len() == 1 { items[0].clone() } else { format!("[{}]", items.join(" ")) }
            }
            TKind::Frame(f) => frame(*f),
            TKind::Str(s) => format!("{s:?}"),
            TKind::Error => "{error}".into(),
            TKind::Node(op, args) => {
                let head = match op {
                    Op::FramePos { frame: f } => return format!("(pos {})", frame(*f)),
                    Op::FrameRot { frame: f } => return format!("(rot {})", frame(*f)),
                    Op::FramePose { frame: f } => return format!("(pose {})", frame(*f)),
                    Op::FrameVel { frame: f } => return format!("(vel {})", frame(*f)),
                    Op::Dof { dof } => {
                        return format!("(dof {})", self.dofs.get(*dof).map_or("?", |d| d.name.as_str()));
                    }
                    Op::Distance { a, b } => return format!("(distance {} {})", frame(*a), frame(*b)),
                    Op::Clearance { a, b, reach } => {
                        return format!("(clearance {} {} {reach})", frame(*a), frame(*b));
                    }
                    Op::Component { index } => format!("component{index}"),
                    Op::Axis { index } => format!("axis{index}"),
                    other => op_name(other).to_string(),
                };
                let parts: Vec<String> = args.iter().map(|a| self.expr(a)).collect();
                format!("({head}:{} {})", e.ty, parts.join(" "))
            }
        }
    }
}

/// The snake_case name of an operation.
fn op_name(op: &Op) -> String {
    serde_json::to_value(op)
        .ok()
        .and_then(|v| v.get("op").and_then(|s| s.as_str()).map(str::to_string))
        .unwrap_or_default()
}

fn shapes(s: &[Shape]) -> String {
    if s.is_empty() {
        return String::new();
    }
    let names: Vec<String> = s.iter().map(|sh| format!("{:?}", sh.geometry)).collect();
    format!(" shapes [{}]", names.join(", "))
}
