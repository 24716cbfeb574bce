//! Clearance statements: `running clear(robot, obstacle, margin: 0.02)` and
//! `running no_self_collision(robot, margin: 0.01, srdf: "robot.srdf")`.
//!
//! Each expands to one running constraint per collision link (or link pair),
//!
//! ```text
//! clearance(link, obstacle, reach) ≥ margin,   clearance = min(distance, reach),
//! reach = margin + REACH_SLACK,
//! ```
//!
//! so a pair farther apart than `reach` costs a bounding-sphere test and writes an inactive
//! row ([`secmpc_runtime::program::Op::Clearance`]): the narrow phase runs only for pairs
//! near the margin. `clear` covers every link with a shape that some joint moves (links fixed
//! to the base cannot get clear of what they are mounted on). `no_self_collision` covers every
//! pair of links with shapes except links on the same rigid body (joined by fixed joints),
//! adjacent bodies (one joint apart: their shapes touch at the joint by design), and the pairs
//! an SRDF lists as `<disable_collisions link1 link2/>`.

use std::collections::HashSet;

use secmpc_dsl::ast::{self, CmpOp, ExprKind};
use secmpc_dsl::diag::did_you_mean;
use secmpc_dsl::{Diagnostic, Span};
use secmpc_runtime::program::Op;

use crate::check::{Binding, Checker};
use crate::typed::{ConstraintIr, TExpr, TKind, Ty};

/// How far beyond the margin a pair still gets the exact distance [m].
pub const REACH_SLACK: f64 = 0.05;
/// A clearance statement's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `clear(robot, obstacle, margin)`.
    Clear,
    /// `no_self_collision(robot, margin, srdf)`.
    NoSelfCollision,
}

impl Kind {
    /// Its parameters; the first `required` of them must be given.
    fn params(self) -> (&'static [&'static str], usize) {
        match self {
            Kind::Clear => (&["robot", "obstacle", "margin"], 2),
            Kind::NoSelfCollision => (&["robot", "margin", "srdf"], 1),
        }
    }

    /// The margin when none is given [m].
    fn default_margin(self) -> f64 {
        match self {
            Kind::Clear => 0.02,
            Kind::NoSelfCollision => 0.01,
        }
    }
}

/// The clearance statements (`running NAME(..)`), for hints and completion.
pub const CLEARANCES: &[&str] = &["clear", "no_self_collision"];
/// Their signatures, in the order of [`CLEARANCES`].
pub const SIGNATURES: &[&str] = &[
    "running clear(robot, obstacle, margin: 0.02)",
    "running no_self_collision(robot, margin: 0.01, srdf: \"file.srdf\")",
];

impl Checker<'_> {
    /// The running constraints of a clearance statement, named `base/LINK` (`base/A-B` for a
    /// pair), where `base` is the label or `default_base`.
    pub(crate) fn clearance(&mut self, c: &ast::Clearance, default_base: &str) -> Vec<ConstraintIr> {
        let base = c.label.as_ref().map_or(default_base, |l| l.name.as_str()).to_string();
        let call = &c.call;
        let kind = match call.func.name.as_str() {
            "clear" => Kind::Clear,
            "no_self_collision" => Kind::NoSelfCollision,
            other => {
                let mut d = Diagnostic::error(
                    "unknown-function",
                    format!("`running {other}(..)` is no clearance statement"),
                    call.func.span,
                    "not clear or no_self_collision",
                );
                d = match did_you_mean(other, CLEARANCES.iter().copied()) {
                    Some(s) => d.with_help(format!("did you mean `{s}`?")),
                    None => d.with_help(
                        "a running statement is a constraint, clear(robot, obstacle) or no_self_collision(robot)",
                    ),
                };
                self.diags.push(d);
                return Vec::new();
            }
        };
        let (params, required) = kind.params();
        let Some(args) = self.bind_some_args(call, params, required, &call.func.name) else { return Vec::new() };
        let Some(robot) = self.robot_arg(call, args[0]) else { return Vec::new() };
        let (margin_arg, other) = match kind {
            Kind::Clear => (args[2], args[1]),
            Kind::NoSelfCollision => (args[1], args[2]),
        };
        let margin = match margin_arg {
            Some(a) => match self.number(a, "a clearance margin", true) {
                Some(m) => m,
                None => return Vec::new(),
            },
            None => kind.default_margin(),
        };
        let pairs = match kind {
            Kind::Clear => {
                let Some(obstacle) = self.obstacle_arg(call, other, robot) else { return Vec::new() };
                self.clear_pairs(robot, obstacle, call.span)
            }
            Kind::NoSelfCollision => {
                let disabled = match other {
                    Some(a) => match self.srdf(a) {
                        Some(d) => d,
                        None => return Vec::new(),
                    },
                    None => HashSet::new(),
                };
                self.self_pairs(robot, &disabled, call.span)
            }
        };
        let reach = margin + REACH_SLACK;
        pairs
            .into_iter()
            .map(|(a, b, what)| ConstraintIr {
                name: format!("{base}/{what}"),
                span: c.span,
                op: CmpOp::Ge,
                lhs: TExpr {
                    kind: TKind::Node(Op::Clearance { a, b, reach }, Vec::new()),
                    ty: Ty::SCALAR,
                    span: c.span,
                },
                rhs: TExpr::scalar(margin, c.span),
                scale: 1.0,
                tol: None,
            })
            .collect()
    }

    /// The robot named by an argument.
    fn robot_arg(&mut self, call: &ast::Call, arg: Option<&ast::Expr>) -> Option<usize> {
        let a = arg?;
        if let ExprKind::Path(p) = &a.kind
            && let [name] = p.segments.as_slice()
        {
            match self.lookup_ident(name) {
                Some(Binding::Robot(r)) => return Some(r),
                None => {
                    self.unknown_name(name, "robot");
                    return None;
                }
                Some(_) => {}
            }
        }
        self.diags.push(Diagnostic::error(
            "type-mismatch",
            format!("the first argument of `{}` is a robot", call.func.name),
            a.span,
            "not a robot",
        ));
        None
    }

    /// The frame with a shape that `clear` keeps the robot away from.
    fn obstacle_arg(&mut self, call: &ast::Call, arg: Option<&ast::Expr>, robot: usize) -> Option<usize> {
        let a = arg?;
        let e = self.expr(a);
        let f = match e.kind {
            TKind::Frame(f) => f,
            TKind::Error => return None,
            _ => {
                self.diags.push(Diagnostic::error(
                    "type-mismatch",
                    format!("the obstacle of `{}` is a frame or object, not a {}", call.func.name, e.ty),
                    a.span,
                    "not a frame",
                ));
                return None;
            }
        };
        let frame = &self.out.scene.frames[f];
        if frame.shapes.is_empty() {
            self.diags.push(
                Diagnostic::error(
                    "no-shape",
                    format!("`{}` has no shape to keep clear of", frame.name),
                    a.span,
                    "no shape",
                )
                .with_help("give the frame or object a `shape`"),
            );
            return None;
        }
        if self.out.scene.robots[robot].links.iter().any(|(_, l)| *l == f) {
            self.diags.push(
                Diagnostic::error(
                    "invalid-value",
                    format!("`{}` is a link of the robot itself", frame.name),
                    a.span,
                    "own link",
                )
                .with_help("keep links apart with no_self_collision(robot)"),
            );
            return None;
        }
        Some(f)
    }

    /// `(link, obstacle, link name)` for every link of the robot with a shape that a joint moves.
    fn clear_pairs(&mut self, robot: usize, obstacle: usize, span: Span) -> Vec<(usize, usize, String)> {
        let scene = &self.out.scene;
        let r = &scene.robots[robot];
        let pairs: Vec<(usize, usize, String)> = r
            .links
            .iter()
            .filter(|(_, f)| !scene.frames[*f].shapes.is_empty() && scene.driven_by_joints(*f))
            .map(|(name, f)| (*f, obstacle, name.clone()))
            .collect();
        if pairs.is_empty() {
            let msg = format!("`{}` has no link with a collision shape that a joint moves", r.name);
            self.diags.push(Diagnostic::error("no-shape", msg, span, "nothing to keep clear"));
        }
        pairs
    }

    /// `(link a, link b, "a-b")` for every pair of links with shapes on bodies that are
    /// neither the same nor adjacent, and not disabled.
    fn self_pairs(
        &mut self,
        robot: usize,
        disabled: &HashSet<(String, String)>,
        span: Span,
    ) -> Vec<(usize, usize, String)> {
        let scene = &self.out.scene;
        let r = &scene.robots[robot];
        let moves = |f: usize| scene.frames[f].joint.is_some() || scene.mimics.iter().any(|m| m.frame == f);
        // The rigid body of a frame: its nearest ancestor (or itself) that a joint moves, or
        // the robot's base.
        let body = |mut f: usize| loop {
            if f == r.base_frame || moves(f) {
                return f;
            }
            match scene.frames[f].parent {
                Some(p) => f = p,
                None => return f,
            }
        };
        let parent_body = |b: usize| if b == r.base_frame { None } else { scene.frames[b].parent.map(body) };
        let links: Vec<&(String, usize)> =
            r.links.iter().filter(|(_, f)| !scene.frames[*f].shapes.is_empty()).collect();
        let mut pairs = Vec::new();
        for (i, (na, a)) in links.iter().enumerate() {
            for (nb, b) in &links[i + 1..] {
                let (ba, bb) = (body(*a), body(*b));
                let adjacent = ba == bb || parent_body(ba) == Some(bb) || parent_body(bb) == Some(ba);
                let off = disabled.contains(&(na.clone(), nb.clone())) || disabled.contains(&(nb.clone(), na.clone()));
                if !adjacent && !off {
                    pairs.push((*a, *b, format!("{na}-{nb}")));
                }
            }
        }
        if pairs.is_empty() {
            let msg = format!("`{}` has no pair of links that could collide", r.name);
            self.diags.push(Diagnostic::error("no-shape", msg, span, "nothing to keep apart"));
        }
        pairs
    }

    /// The `<disable_collisions link1 link2/>` pairs of the SRDF file an argument names
    /// (relative to the declaring file).
    fn srdf(&mut self, a: &ast::Expr) -> Option<HashSet<(String, String)>> {
        let ExprKind::Str(path) = &a.kind else {
            self.diags.push(Diagnostic::error(
                "type-mismatch",
                "`srdf` takes a path in quotes",
                a.span,
                "expected a string",
            ));
            return None;
        };
        let full = self.dirs.get(&a.span.file).cloned().unwrap_or_default().join(&path.value);
        let text = match self.loader.read(&full) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                let msg = format!("cannot read `{}`: {e}", path.value);
                self.diags.push(Diagnostic::error("missing-file", msg, a.span, "SRDF file"));
                return None;
            }
        };
        match roxmltree::Document::parse(&text) {
            Ok(doc) => Some(
                doc.root_element()
                    .children()
                    .filter(|n| n.has_tag_name("disable_collisions"))
                    .filter_map(|n| Some((n.attribute("link1")?.to_string(), n.attribute("link2")?.to_string())))
                    .collect(),
            ),
            Err(e) => {
                let msg = format!("cannot read `{}`: not well-formed XML: {e}", path.value);
                self.diags.push(Diagnostic::error("bad-urdf", msg, a.span, "malformed SRDF"));
                None
            }
        }
    }
}
