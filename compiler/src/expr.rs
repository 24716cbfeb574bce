//! Typing expressions: names, operators and the built-in functions, with constant folding.
//!
//! | function | argument types → result |
//! |---|---|
//! | `pos(f)`, `rot(f)`, `pose(f)` | frame → vec3, rot, pose; also pose → vec3 / rot |
//! | `pose(p, r)` | vec3, rot → pose |
//! | `vel(f)` | robot frame → vec3 (world linear velocity) |
//! | `xaxis`, `yaxis`, `zaxis` | frame, rot or pose → vec3 |
//! | `rel(a, b)`, `relpos(a, b)` | frames → pose / vec3 of a in b's frame |
//! | `distance(a, b)` | frames with shapes → scalar (signed) |
//! | `size(f)` | frame with a shape → vec3 (constant extents) |
//! | `dot`, `cross`, `norm`, `normalize` | vectors |
//! | `vec2(s, s)`, `vec3(s, s, s)`, `vec3(v2, s)`, `xy(v3)`, `x/y/z(v or f)` | building and taking apart |
//! | `sin`, `cos`, `sqrt`, `deg` | scalar → scalar |
//! | `rpy(r, p, y)`, `quat(w, x, y, z)`, `axis_angle(axis, angle)` | constants → rot |
//! | `inv(r or p)`, `transpose(r)` | inverse rotation or pose |

use secmpc_dsl::Diagnostic;
use secmpc_dsl::ast::{self, BinOp, ExprKind};
use secmpc_dsl::diag::did_you_mean;
use secmpc_dsl::span::Span;
use secmpc_runtime::feature::fold;
use secmpc_runtime::geom;
use secmpc_runtime::program::{Op, ValueType, result_type};

use crate::check::{Binding, Checker};
use crate::typed::{TExpr, TKind, Ty};

/// The built-in functions (for hints).
pub const BUILTINS: &[&str] = &[
    "pos",
    "rot",
    "pose",
    "vel",
    "xaxis",
    "yaxis",
    "zaxis",
    "rel",
    "relpos",
    "distance",
    "size",
    "dot",
    "cross",
    "norm",
    "normalize",
    "vec2",
    "vec3",
    "xy",
    "x",
    "y",
    "z",
    "sin",
    "cos",
    "sqrt",
    "deg",
    "rpy",
    "quat",
    "axis_angle",
    "inv",
    "transpose",
];

impl Checker<'_> {
    /// Types an expression, and records its type in the index.
    pub fn expr(&mut self, e: &ast::Expr) -> TExpr {
        let t = self.expr_untracked(e);
        self.index.types.push((e.span, t.ty));
        t
    }

    fn expr_untracked(&mut self, e: &ast::Expr) -> TExpr {
        let span = e.span;
        match &e.kind {
            ExprKind::Number(n) => TExpr::scalar(n.value, span),
            ExprKind::Str(s) => TExpr { kind: TKind::Str(s.value.clone()), ty: Ty::Str, span },
            ExprKind::Path(p) => self.path_expr(p),
            ExprKind::Call(c) => self.call(c, span),
            ExprKind::Paren(inner) => TExpr { span, ..self.expr(inner) },
            ExprKind::Tuple(items) => {
                let parts: Vec<TExpr> = items.iter().map(|i| self.expr(i)).collect();
                if parts.iter().any(|p| p.ty == Ty::Error) {
                    return TExpr::error(span);
                }
                if parts.len() > 3 {
                    self.diags.push(
                        Diagnostic::error(
                            "type-mismatch",
                            format!("a tuple has 2 or 3 entries, not {}", parts.len()),
                            span,
                            "too many entries",
                        )
                        .with_help("vectors are vec2 or vec3"),
                    );
                    return TExpr::error(span);
                }
                if let Some(bad) = parts.iter().find(|p| p.ty != Ty::SCALAR) {
                    self.diags.push(Diagnostic::error(
                        "type-mismatch",
                        format!("tuple entries must be scalars, found {}", bad.ty),
                        bad.span,
                        "not a scalar",
                    ));
                    return TExpr::error(span);
                }
                self.node(Op::Concat, parts, span)
            }
            ExprKind::Neg(inner) => {
                let a = self.expr(inner);
                match a.ty {
                    Ty::Error => TExpr::error(span),
                    Ty::Num(_) => self.node(Op::Neg, vec![a], span),
                    t => self.type_error(format!("cannot negate a {t}"), span, "not a number or vector"),
                }
            }
            ExprKind::Binary { op, lhs, rhs } => {
                let (a, b) = (self.expr(lhs), self.expr(rhs));
                self.binary(*op, a, b, span)
            }
            ExprKind::Member { base, field } => {
                let b = self.expr(base);
                self.component(b, field, span)
            }
        }
    }

    /// A typed node; folds it when every argument is constant.
    pub fn node(&mut self, op: Op, args: Vec<TExpr>, span: Span) -> TExpr {
        let types: Vec<ValueType> = args.iter().filter_map(|a| a.ty.value_type()).collect();
        let ty = match (types.len() == args.len()).then(|| self.op_type(&op, &types)).flatten() {
            Some(t) => t,
            None => return self.type_error(format!("internal type error in `{op:?}`"), span, "here"),
        };
        if args.iter().all(|a| matches!(a.kind, TKind::Const(_))) && !args.is_empty() {
            let values: Vec<(ValueType, &[f64])> =
                args.iter().zip(&types).filter_map(|(a, t)| a.constant().map(|v| (*t, v))).collect();
            if let Some((vt, v)) = fold(&op, &values) {
                return TExpr { kind: TKind::Const(v), ty: Ty::of(vt), span };
            }
        }
        TExpr { kind: TKind::Node(op, args), ty: Ty::of(ty), span }
    }

    fn op_type(&self, op: &Op, types: &[ValueType]) -> Option<ValueType> {
        match op {
            Op::Dof { dof } => self.out.dofs.get(*dof).map(|d| d.kind.value_type()),
            _ => result_type(op, types),
        }
    }

    /// A leaf on a frame.
    fn leaf(&mut self, op: Op, span: Span) -> TExpr {
        self.node(op, Vec::new(), span)
    }

    pub fn type_error(&mut self, message: String, span: Span, label: &str) -> TExpr {
        self.diags.push(Diagnostic::error("type-mismatch", message, span, label));
        TExpr::error(span)
    }

    fn path_expr(&mut self, p: &ast::Path) -> TExpr {
        let first = &p.segments[0];
        let span = p.span;
        match self.lookup_ident(first) {
            None => {
                self.unknown_name(first, "name");
                TExpr::error(span)
            }
            Some(Binding::Value(v)) => {
                let mut e = TExpr { span: first.span, ..v };
                for seg in &p.segments[1..] {
                    let s = e.span.to(seg.span);
                    e = self.component(e, seg, s);
                }
                e
            }
            Some(Binding::Frame(f)) => {
                if let Some(seg) = p.segments.get(1) {
                    let name = &first.name;
                    self.diags.push(
                        Diagnostic::error(
                            "type-mismatch",
                            format!("`{name}` is a frame and has no `{}`", seg.name),
                            seg.span,
                            "not a field of a frame",
                        )
                        .with_help(format!("use `pos({name}).{}` for a coordinate of its position", seg.name)),
                    );
                    return TExpr::error(span);
                }
                TExpr { kind: TKind::Frame(f), ty: Ty::Frame, span }
            }
            Some(Binding::Robot(_)) => match self.frame_path(p) {
                Some(f) => TExpr { kind: TKind::Frame(f), ty: Ty::Frame, span },
                None => TExpr::error(span),
            },
            Some(Binding::Macro(_)) => {
                self.diags.push(
                    Diagnostic::error(
                        "type-mismatch",
                        format!("`{}` is a macro, not a value", first.name),
                        span,
                        "a macro",
                    )
                    .with_help("macros are called as statements of a skeleton or macro body"),
                );
                TExpr::error(span)
            }
        }
    }

    /// `.x`, `.y`, `.z` of a vector.
    fn component(&mut self, base: TExpr, field: &ast::Ident, span: Span) -> TExpr {
        if base.ty == Ty::Error {
            return TExpr::error(span);
        }
        let index = match field.name.as_str() {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => {
                return self.type_error(
                    format!("a {} has no field `{}`", base.ty, field.name),
                    field.span,
                    "fields are x, y, z",
                );
            }
        };
        match base.ty {
            Ty::Num(n) if n >= 2 && index < n => self.node(Op::Component { index }, vec![base], span),
            Ty::Frame => {
                let msg = format!("a frame has no `{}`", field.name);
                self.diags.push(
                    Diagnostic::error("type-mismatch", msg, field.span, "not a field of a frame")
                        .with_help("use `pos(frame).x` for a coordinate of its position"),
                );
                TExpr::error(span)
            }
            t => self.type_error(format!("a {t} has no component `{}`", field.name), field.span, "no such component"),
        }
    }

    fn binary(&mut self, op: BinOp, a: TExpr, b: TExpr, span: Span) -> TExpr {
        if a.ty == Ty::Error || b.ty == Ty::Error {
            return TExpr::error(span);
        }
        match (op, a.ty, b.ty) {
            (BinOp::Add, Ty::Num(x), Ty::Num(y)) if x == y => self.node(Op::Add, vec![a, b], span),
            (BinOp::Sub, Ty::Num(x), Ty::Num(y)) if x == y => self.node(Op::Sub, vec![a, b], span),
            (BinOp::Add | BinOp::Sub, ta, tb) => {
                let verb = if op == BinOp::Add { "add" } else { "subtract" };
                let hint = if ta == Ty::Frame || tb == Ty::Frame { "; take `pos(..)` of frames first" } else { "" };
                self.type_error(format!("cannot {verb} {ta} and {tb}{hint}"), span, "different types")
            }
            (BinOp::Mul, Ty::Num(1), Ty::Num(_)) => self.node(Op::Scale, vec![a, b], span),
            (BinOp::Mul, Ty::Num(_), Ty::Num(1)) => self.node(Op::Scale, vec![b, a], span),
            (BinOp::Mul, Ty::Rot, Ty::Num(3)) => self.node(Op::RotApply, vec![a, b], span),
            (BinOp::Mul, Ty::Rot, Ty::Rot) => self.node(Op::RotCompose, vec![a, b], span),
            (BinOp::Mul, Ty::Pose, Ty::Pose) => self.node(Op::PoseCompose, vec![a, b], span),
            (BinOp::Mul, Ty::Pose, Ty::Num(3)) => self.node(Op::PoseApply, vec![a, b], span),
            (BinOp::Mul, Ty::Num(_), Ty::Num(_)) => self
                .type_error(format!("cannot multiply {} and {}", a.ty, b.ty), span, "vectors do not multiply")
                .with_help_last(self, "use dot(a, b) or cross(a, b)"),
            (BinOp::Div, Ty::Num(_), Ty::Num(1)) => self.node(Op::Div, vec![a, b], span),
            (o, ta, tb) => {
                let verb = if o == BinOp::Mul { "multiply" } else { "divide" };
                self.type_error(format!("cannot {verb} {ta} by {tb}"), span, "unsupported operand types")
            }
        }
    }

    fn call(&mut self, c: &ast::Call, span: Span) -> TExpr {
        let name = c.func.name.as_str();
        if crate::scenario::Random::of(name).is_some() {
            self.diags.push(
                Diagnostic::error(
                    "random-not-allowed",
                    format!("`{name}(..)` cannot be part of an expression"),
                    c.span,
                    "a random value",
                )
                .with_help(
                    "a random value is a whole scenario argument (a trigger time, a delay, an action's number or \
                     vector) or a component of a vector argument: (uniform(0.6, 0.8), 0.1, 0.03)",
                ),
            );
            return TExpr::error(span);
        }
        if !BUILTINS.contains(&name) {
            let is_macro = self.is_global(name) && matches!(self.lookup(name), Some(Binding::Macro(_)));
            let mut d = Diagnostic::error(
                "unknown-function",
                format!("unknown function `{name}`"),
                c.func.span,
                "not a function",
            );
            if is_macro {
                d = d.with_help(format!("`{name}` is a macro; call it as a statement of a skeleton or macro body"));
            } else if let Some(s) = did_you_mean(name, BUILTINS.iter().copied()) {
                d = d.with_help(format!("did you mean `{s}`?"));
            }
            self.diags.push(d);
            return TExpr::error(span);
        }
        if let Some(named) = c.args.iter().find_map(|a| a.name.as_ref()) {
            return self.type_error(
                format!("`{name}` takes positional arguments, not `{}:`", named.name),
                named.span,
                "named argument",
            );
        }
        let args: Vec<TExpr> = c.args.iter().map(|a| self.expr(&a.value)).collect();
        if args.iter().any(|a| a.ty == Ty::Error) {
            return TExpr::error(span);
        }
        let types: Vec<Ty> = args.iter().map(|a| a.ty).collect();
        let frame = |k: usize| match args.get(k).map(|a| &a.kind) {
            Some(TKind::Frame(f)) => *f,
            _ => 0,
        };
        use Ty::{Frame as F, Num, Pose as P, Rot as R};
        match (name, types.as_slice()) {
            ("pos", [F]) => self.leaf(Op::FramePos { frame: frame(0) }, span),
            ("pos", [P]) => self.node(Op::PosePos, args, span),
            ("rot", [F]) => self.leaf(Op::FrameRot { frame: frame(0) }, span),
            ("rot", [P]) => self.node(Op::PoseRot, args, span),
            ("pose", [F]) => self.leaf(Op::FramePose { frame: frame(0) }, span),
            ("pose", [Num(3), R]) => self.node(Op::PoseMake, args, span),
            ("vel", [F]) => {
                let f = frame(0);
                if !self.out.scene.driven_by_joints(f) || self.out.scene.object_of(f).is_some() {
                    let n = self.out.scene.frames[f].name.clone();
                    return self.type_error(
                        format!("`vel` needs a robot frame; `{n}` does not move with the robot joints"),
                        span,
                        "not a robot frame",
                    );
                }
                self.leaf(Op::FrameVel { frame: f }, span)
            }
            ("xaxis" | "yaxis" | "zaxis", [F | R | P]) => {
                let index = match name {
                    "xaxis" => 0,
                    "yaxis" => 1,
                    _ => 2,
                };
                let r = match types[0] {
                    F => self.leaf(Op::FrameRot { frame: frame(0) }, span),
                    P => self.node(Op::PoseRot, args, span),
                    _ => args.into_iter().next().unwrap_or_else(|| TExpr::error(span)),
                };
                self.node(Op::Axis { index }, vec![r], span)
            }
            ("rel", [F, F]) => {
                let (a, b) = (
                    self.leaf(Op::FramePose { frame: frame(0) }, span),
                    self.leaf(Op::FramePose { frame: frame(1) }, span),
                );
                let inv_b = self.node(Op::PoseInverse, vec![b], span);
                self.node(Op::PoseCompose, vec![inv_b, a], span)
            }
            ("relpos", [F, F]) => {
                let (pa, pb) = (
                    self.leaf(Op::FramePos { frame: frame(0) }, span),
                    self.leaf(Op::FramePos { frame: frame(1) }, span),
                );
                let rb = self.leaf(Op::FrameRot { frame: frame(1) }, span);
                let d = self.node(Op::Sub, vec![pa, pb], span);
                let rt = self.node(Op::RotTranspose, vec![rb], span);
                self.node(Op::RotApply, vec![rt, d], span)
            }
            ("distance", [F, F]) => {
                let (a, b) = (frame(0), frame(1));
                for (k, f) in [(0, a), (1, b)] {
                    if self.out.scene.frames[f].shapes.is_empty() {
                        let n = self.out.scene.frames[f].name.clone();
                        self.diags.push(
                            Diagnostic::error(
                                "no-shape",
                                format!("`{n}` has no shape to measure a distance to"),
                                args[k].span,
                                "no shape",
                            )
                            .with_help("give the frame or object a `shape`, or use norm(pos(a) - pos(b))"),
                        );
                        return TExpr::error(span);
                    }
                }
                if a == b {
                    return self.type_error(
                        "the distance of a frame to itself is always zero".into(),
                        span,
                        "same frame twice",
                    );
                }
                self.leaf(Op::Distance { a, b }, span)
            }
            ("size", [F]) => {
                let f = frame(0);
                match self.out.scene.frames[f].shapes.first() {
                    Some(s) => TExpr { kind: TKind::Const(s.geometry.size().to_vec()), ty: Ty::VEC3, span },
                    None => {
                        let n = self.out.scene.frames[f].name.clone();
                        self.type_error(format!("`{n}` has no shape, so no size"), span, "no shape")
                    }
                }
            }
            ("dot", [Num(a), Num(b)]) if a == b => self.node(Op::Dot, args, span),
            ("cross", [Num(3), Num(3)]) => self.node(Op::Cross, args, span),
            ("cross", [Num(2), Num(2)]) => self.node(Op::Cross2, args, span),
            ("norm", [Num(_)]) => self.node(Op::Norm, args, span),
            ("normalize", [Num(_)]) => self.node(Op::Normalize, args, span),
            ("vec2", [Num(1), Num(1)]) | ("vec3", [Num(1), Num(1), Num(1)] | [Num(2), Num(1)] | [Num(1), Num(2)]) => {
                self.node(Op::Concat, args, span)
            }
            ("xy", [Num(3)]) => {
                let a = args.into_iter().next().unwrap_or_else(|| TExpr::error(span));
                let x = self.node(Op::Component { index: 0 }, vec![a.clone()], span);
                let y = self.node(Op::Component { index: 1 }, vec![a], span);
                self.node(Op::Concat, vec![x, y], span)
            }
            ("x" | "y" | "z", [Num(n)]) if axis_index(name) < *n && *n >= 2 => {
                self.node(Op::Component { index: axis_index(name) }, args, span)
            }
            ("x" | "y" | "z", [F]) => {
                let p = self.leaf(Op::FramePos { frame: frame(0) }, span);
                self.node(Op::Component { index: axis_index(name) }, vec![p], span)
            }
            ("sin", [Num(1)]) => self.node(Op::Sin, args, span),
            ("cos", [Num(1)]) => self.node(Op::Cos, args, span),
            ("sqrt", [Num(1)]) => self.node(Op::Sqrt, args, span),
            ("deg", [Num(1)]) => {
                let k = TExpr::scalar(std::f64::consts::PI / 180.0, span);
                self.node(Op::Scale, vec![k, args.into_iter().next().unwrap_or_else(|| TExpr::error(span))], span)
            }
            ("rpy" | "quat" | "axis_angle", _) => self.rotation_literal(name, &args, span),
            ("inv", [R]) | ("transpose", [R]) => self.node(Op::RotTranspose, args, span),
            ("inv", [P]) => self.node(Op::PoseInverse, args, span),
            _ => {
                let found: Vec<&str> = types.iter().map(|t| t.name()).collect();
                self.type_error(format!("`{name}` does not take ({})", found.join(", ")), span, "wrong argument types")
                    .with_help_last(self, signature(name))
            }
        }
    }

    /// `rpy(r, p, y)`, `quat(w, x, y, z)`, `axis_angle(axis, angle)`: constant rotations.
    fn rotation_literal(&mut self, name: &str, args: &[TExpr], span: Span) -> TExpr {
        let consts: Option<Vec<&[f64]>> = args.iter().map(TExpr::constant).collect();
        let Some(consts) = consts else {
            return self
                .type_error(format!("`{name}` takes constant arguments"), span, "not constant")
                .with_help_last(self, "compose rotations with `*`, or use rot(frame) for a moving frame");
        };
        let flat: Vec<f64> = consts.iter().flat_map(|c| c.iter().copied()).collect();
        let shape_ok = match name {
            "rpy" => args.len() == 3 && flat.len() == 3,
            "quat" => args.len() == 4 && flat.len() == 4,
            _ => args.len() == 2 && args[0].ty == Ty::VEC3 && args[1].ty == Ty::SCALAR,
        };
        if !shape_ok {
            return self
                .type_error(format!("`{name}` does not take these arguments"), span, "wrong arguments")
                .with_help_last(self, signature(name));
        }
        let m = match name {
            "rpy" => geom::rpy(flat[0], flat[1], flat[2]),
            "quat" => {
                let n = flat.iter().map(|v| v * v).sum::<f64>().sqrt();
                if !(n > 1e-12) {
                    return self.type_error("a quaternion cannot be zero".into(), span, "zero quaternion");
                }
                geom::quat_to_matrix([flat[0], flat[1], flat[2], flat[3]])
            }
            _ => {
                let axis = nalgebra::Vector3::new(flat[0], flat[1], flat[2]);
                let n = axis.norm();
                if !(n > 1e-12) {
                    return self.type_error("a rotation axis cannot be zero".into(), span, "zero axis");
                }
                geom::exp_so3(&(axis / n * flat[3]))
            }
        };
        TExpr { kind: TKind::Const(m.as_slice().to_vec()), ty: Ty::Rot, span }
    }
}

fn axis_index(name: &str) -> u8 {
    match name {
        "x" => 0,
        "y" => 1,
        _ => 2,
    }
}

/// How a built-in is called, for hints (and an editor's completion).
pub fn signature(name: &str) -> &'static str {
    match name {
        "pos" | "rot" | "pose" => "pos/rot/pose(frame); pos/rot(pose); pose(position, rotation)",
        "vel" => "vel(robot frame)",
        "xaxis" | "yaxis" | "zaxis" => "xaxis(frame | rot | pose)",
        "rel" | "relpos" => "rel(frame, frame), relpos(frame, frame)",
        "distance" => "distance(frame, frame)",
        "size" => "size(frame with a shape)",
        "dot" => "dot(v, v) with vectors of the same size",
        "cross" => "cross(vec3, vec3) or cross(vec2, vec2)",
        "norm" | "normalize" => "norm(vector), normalize(vector)",
        "vec2" | "vec3" => "vec2(s, s), vec3(s, s, s), vec3(vec2, s)",
        "xy" => "xy(vec3)",
        "x" | "y" | "z" => "x(vector | frame)",
        "sin" | "cos" | "sqrt" | "deg" => "takes one scalar",
        "rpy" => "rpy(roll, pitch, yaw) in radians",
        "quat" => "quat(w, x, y, z)",
        "axis_angle" => "axis_angle(axis: vec3, angle)",
        _ => "inv(rot | pose), transpose(rot)",
    }
}

/// Adds a hint to the diagnostic just pushed.
trait WithHelpLast {
    fn with_help_last(self, c: &mut Checker<'_>, help: &str) -> Self;
}

impl WithHelpLast for TExpr {
    fn with_help_last(self, c: &mut Checker<'_>, help: &str) -> Self {
        if let Some(d) = c.diags.last_mut() {
            d.help = Some(help.to_string());
        }
        self
    }
}
