//! Expanding the skeleton: macro calls, DOFs, running blocks, phases, modes, repeats.
//!
//! Phases are numbered in the order they are expanded. A phase inside a macro call is named
//! `label.phase`, where the label is the call's (`first: gate_pass(..)`) or the macro's name,
//! numbered `#2`, `#3`... when a block calls the same macro again. A `running` statement of a
//! block holds during every later phase of that block, including phases of macros called from
//! it. `repeat N { }` expands its body N times (`#2`... on the names); `repeat { }`, the last
//! statement of a skeleton, repeats its phases forever.

use std::collections::HashMap;

use secmpc_dsl::Diagnostic;
use secmpc_dsl::ast::{self, CmpOp, ConstraintOpt, ModeKind, PhaseStmtKind, StmtKind};
use secmpc_dsl::diag::did_you_mean;
use secmpc_dsl::span::Span;
use secmpc_runtime::program::{DofKind, Mode, Op};

use crate::check::{Binding, Checker, Scope};
use crate::index::{NameIndex, Target};
use crate::resolve::Resolved;
use crate::typed::{Checked, ConstraintIr, CostIr, DofIr, PhaseIr, TExpr, TKind, Ty};

/// The deepest macro call nesting accepted.
const MAX_CALL_DEPTH: usize = 32;
/// The largest `repeat N`.
const MAX_REPEAT: usize = 100;

/// Names of one expansion (the skeleton, or one macro call).
#[derive(Debug, Default)]
struct Expansion {
    parent: Option<usize>,
    /// Local phase name → phase index.
    phases: HashMap<String, usize>,
}

/// A `restart` waiting for all phases to exist.
#[derive(Debug)]
struct PendingRestart {
    phase: usize,
    target: ast::Path,
    expansion: usize,
}

/// Per-block state: the prefix of names, labels used, running constraints declared.
#[derive(Debug, Default)]
struct BlockCtx {
    prefix: String,
    suffix: String,
    labels: HashMap<String, (Span, usize)>,
    running: Vec<ConstraintIr>,
    expansion: usize,
}

/// The expansion in progress.
#[derive(Debug, Default)]
pub struct ExpandState {
    expansions: Vec<Expansion>,
    restarts: Vec<PendingRestart>,
    blocks: Vec<BlockCtx>,
    call_stack: Vec<usize>,
    in_forever: bool,
}

/// What [`expand`] produces.
#[derive(Debug)]
pub struct Expanded {
    /// The typed program.
    pub checked: Checked,
    /// Every diagnostic so far (resolution's too).
    pub diagnostics: Vec<Diagnostic>,
    /// What each name refers to and the type of each expression.
    pub index: NameIndex,
}

/// Expands the skeleton of a resolved program into typed phases (macro calls, DOFs, running
/// blocks, modes, events, restarts, repeats) and checks its scenarios; returns the typed
/// program with every diagnostic so far and the name index.
pub fn expand(resolved: Resolved<'_>) -> Expanded {
    let mut checker = resolved.checker;
    checker.expand_skeleton();
    checker.check_scenarios();
    checker.index.finish();
    Expanded { checked: checker.out, diagnostics: checker.diags, index: checker.index }
}

impl Checker<'_> {
    /// Validates macro parameter types once, at their definitions.
    pub(crate) fn check_macro_defs(&mut self) {
        for (m, _) in self.macros.clone() {
            for p in &m.params {
                if let Some(t) = &p.ty
                    && param_type(&t.name).is_none()
                {
                    let mut d =
                        Diagnostic::error("unknown-type", format!("unknown type `{}`", t.name), t.span, "not a type");
                    d = match did_you_mean(&t.name, PARAM_TYPES.iter().copied()) {
                        Some(s) => d.with_help(format!("did you mean `{s}`?")),
                        None => d.with_help(format!("types: {}", PARAM_TYPES.join(", "))),
                    };
                    self.diags.push(d);
                }
                if p.ty.is_none() && p.default.is_none() {
                    self.diags.push(
                        Diagnostic::error(
                            "untyped-parameter",
                            format!("parameter `{}` has neither a type nor a default", p.name.name),
                            p.span,
                            "add `: type` or `= default`",
                        )
                        .with_help("e.g. `tool: frame` or `standoff = 0.03`"),
                    );
                }
            }
        }
    }

    /// Expands the skeleton into phases.
    fn expand_skeleton(&mut self) {
        let Some(skeleton) = self.skeleton else { return };
        let mut st = ExpandState::default();
        st.expansions.push(Expansion::default());
        self.scopes = vec![Scope::default()];
        self.block(&mut st, &skeleton.stmts, String::new(), String::new(), 0, true);
        self.scopes.clear();
        self.resolve_restarts(&st);
    }

    #[allow(clippy::too_many_arguments)]
    fn block(
        &mut self,
        st: &mut ExpandState,
        stmts: &[ast::Stmt],
        prefix: String,
        suffix: String,
        expansion: usize,
        top: bool,
    ) {
        st.blocks.push(BlockCtx { prefix, suffix, expansion, ..BlockCtx::default() });
        for (i, s) in stmts.iter().enumerate() {
            match &s.kind {
                StmtKind::Dof(d) => self.dof(st, d),
                StmtKind::Let(l) => {
                    let e = self.expr(&l.value);
                    if e.ty != Ty::Error {
                        self.bind(&l.name, Binding::Value(e));
                    }
                }
                StmtKind::Running(cs) => {
                    let prefix = self.block_name(st, "");
                    let base = st.blocks.last().map_or(0, |b| b.running.len());
                    for (k, c) in cs.iter().enumerate() {
                        let name = format!(
                            "{}running#{}",
                            if prefix.is_empty() { String::new() } else { format!("{prefix}/") },
                            base + k + 1
                        );
                        if let Some(ir) = self.constraint(c, name)
                            && let Some(b) = st.blocks.last_mut()
                        {
                            b.running.push(ir);
                        }
                    }
                }
                StmtKind::Clearance(c) => {
                    let prefix = self.block_name(st, "");
                    let base = st.blocks.last().map_or(0, |b| b.running.len());
                    let name = format!(
                        "{}running#{}",
                        if prefix.is_empty() { String::new() } else { format!("{prefix}/") },
                        base + 1
                    );
                    let irs = self.clearance(c, &name);
                    if let Some(b) = st.blocks.last_mut() {
                        b.running.extend(irs);
                    }
                }
                StmtKind::Phase(p) => self.phase(st, p),
                StmtKind::Repeat { count, body } => {
                    self.repeat(st, count.as_ref(), body, s.span, top && i + 1 == stmts.len())
                }
                StmtKind::Call(c) => self.macro_call(st, c, s.span),
            }
        }
        st.blocks.pop();
    }

    /// `prefix.name` of the innermost block, with the repeat suffix.
    fn block_name(&self, st: &ExpandState, local: &str) -> String {
        let b = st.blocks.last();
        let prefix = b.map_or("", |b| b.prefix.as_str());
        let suffix = b.map_or("", |b| b.suffix.as_str());
        match (prefix.is_empty(), local.is_empty()) {
            (true, _) => format!("{local}{suffix}"),
            (false, true) => prefix.to_string(),
            (false, false) => format!("{prefix}.{local}{suffix}"),
        }
    }

    fn repeat(
        &mut self,
        st: &mut ExpandState,
        count: Option<&ast::Number>,
        body: &ast::Block,
        span: Span,
        last_of_skeleton: bool,
    ) {
        let (prefix, suffix, expansion) = match st.blocks.last() {
            Some(b) => (b.prefix.clone(), b.suffix.clone(), b.expansion),
            None => (String::new(), String::new(), 0),
        };
        match count {
            Some(n) => {
                let k = n.value;
                if !(k >= 1.0 && k.fract() == 0.0 && k <= MAX_REPEAT as f64) {
                    self.diags.push(Diagnostic::error(
                        "invalid-value",
                        format!("`repeat` takes a whole number from 1 to {MAX_REPEAT}, not {}", n.text),
                        n.span,
                        "invalid count",
                    ));
                    return;
                }
                for i in 0..k as usize {
                    let s = if i == 0 { suffix.clone() } else { format!("{suffix}#{}", i + 1) };
                    self.scopes.push(Scope::default());
                    self.block(st, &body.stmts, prefix.clone(), s, expansion, false);
                    self.scopes.pop();
                }
            }
            None => {
                if !last_of_skeleton || st.in_forever {
                    self.diags.push(
                        Diagnostic::error(
                            "misplaced-repeat",
                            "`repeat { }` without a count must be the last statement of the skeleton",
                            span,
                            "repeats forever",
                        )
                        .with_help("give a count (`repeat 3 { }`) or move it to the end of the skeleton"),
                    );
                    return;
                }
                let start = self.out.phases.len();
                st.in_forever = true;
                self.scopes.push(Scope::default());
                self.block(st, &body.stmts, prefix, suffix, expansion, false);
                self.scopes.pop();
                st.in_forever = false;
                if self.out.phases.len() == start {
                    self.diags.push(Diagnostic::error(
                        "empty-repeat",
                        "`repeat { }` has no phases",
                        span,
                        "nothing to repeat",
                    ));
                } else {
                    self.out.repeat_from = Some(start);
                }
            }
        }
    }

    fn dof(&mut self, st: &mut ExpandState, d: &ast::DofDecl) {
        if st.in_forever {
            self.diags.push(
                Diagnostic::error(
                    "dof-in-repeat",
                    "a dof cannot be declared inside `repeat { }`",
                    d.name.span,
                    "repeats forever",
                )
                .with_help("every pass would share it; declare it outside the repeat, or use `repeat N { }`"),
            );
            self.bind(&d.name, Binding::Value(TExpr::error(d.name.span)));
            return;
        }
        let kind = match d.ty.name.as_str() {
            "scalar" => DofKind::Scalar,
            "vec2" => DofKind::Vec2,
            "vec3" => DofKind::Vec3,
            "pose" => DofKind::Pose,
            other => {
                let mut diag = Diagnostic::error(
                    "unknown-type",
                    format!("unknown dof type `{other}`"),
                    d.ty.span,
                    "not a dof type",
                );
                diag = match did_you_mean(other, ["scalar", "vec2", "vec3", "pose"]) {
                    Some(s) => diag.with_help(format!("did you mean `{s}`?")),
                    None => diag.with_help("dofs are scalar, vec2, vec3 or pose"),
                };
                self.diags.push(diag);
                self.bind(&d.name, Binding::Value(TExpr::error(d.name.span)));
                return;
            }
        };
        let ty = Ty::of(kind.value_type());
        let n = kind.dim();
        let (mut lower, mut upper) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
        if let Some((lo, hi)) = &d.bounds {
            if kind == DofKind::Pose {
                self.diags.push(Diagnostic::error(
                    "invalid-bounds",
                    "a pose dof cannot have bounds",
                    lo.span.to(hi.span),
                    "bounds on a pose",
                ));
            } else if let (Some(l), Some(h)) =
                (self.constant(lo, ty, "a dof bound"), self.constant(hi, ty, "a dof bound"))
            {
                if l.iter().zip(&h).any(|(a, b)| a > b) {
                    self.diags.push(Diagnostic::error(
                        "invalid-bounds",
                        "a dof's lower bound exceeds its upper bound",
                        lo.span.to(hi.span),
                        "empty range",
                    ));
                } else {
                    lower = l;
                    upper = h;
                }
            }
        }
        let init = d.init.as_ref().and_then(|e| {
            let t = self.expr_of_type(e, ty, |found| format!("the initial value of a {ty} dof is a {found}"))?;
            if t.reads_dof() {
                self.diags.push(Diagnostic::error(
                    "invalid-init",
                    "a dof's initial value cannot use other dofs",
                    e.span,
                    "uses a dof",
                ));
                return None;
            }
            Some(t)
        });
        let name = self.block_name(st, &d.name.name);
        let index = self.out.dofs.len();
        self.out.dofs.push(DofIr { name, kind, lower, upper, init, span: d.name.span });
        let e = TExpr { kind: TKind::Node(Op::Dof { dof: index }, Vec::new()), ty, span: d.name.span };
        self.bind(&d.name, Binding::Value(e));
    }

    fn phase(&mut self, st: &mut ExpandState, p: &ast::Phase) {
        let index = self.out.phases.len();
        let local = match st.blocks.last() {
            Some(b) => format!("{}{}", p.name.name, b.suffix),
            None => p.name.name.clone(),
        };
        let name = self.block_name(st, &p.name.name);
        let expansion = st.blocks.last().map_or(0, |b| b.expansion);
        if let Some(&prev) = st.expansions[expansion].phases.get(&local) {
            let prev_span = self.out.phases[prev].span;
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("phase `{}` is defined twice", p.name.name),
                    p.name.span,
                    "second definition",
                )
                .with_label(prev_span, "first defined here"),
            );
        } else {
            st.expansions[expansion].phases.insert(local, index);
        }
        self.index.use_(p.name.span, p.name.span, Target::Phase(index));
        let mut phase = PhaseIr {
            name: name.clone(),
            span: p.name.span,
            waypoint: Vec::new(),
            running: st.blocks.iter().flat_map(|b| b.running.iter().cloned()).collect(),
            costs: Vec::new(),
            modes: Vec::new(),
            events: Vec::new(),
            restart: None,
        };
        self.scopes.push(Scope::default());
        for s in &p.body {
            match &s.kind {
                PhaseStmtKind::Waypoint(cs) => {
                    for c in cs {
                        let n = format!("{name}/waypoint#{}", phase.waypoint.len() + 1);
                        if let Some(ir) = self.constraint(c, n) {
                            phase.waypoint.push(ir);
                        }
                    }
                }
                PhaseStmtKind::Running(cs) => {
                    for c in cs {
                        let n = format!("{name}/running#{}", phase.running.len() + 1);
                        if let Some(ir) = self.constraint(c, n) {
                            phase.running.push(ir);
                        }
                    }
                }
                PhaseStmtKind::Clearance(c) => {
                    let irs = self.clearance(c, &format!("{name}/running#{}", phase.running.len() + 1));
                    phase.running.extend(irs);
                }
                PhaseStmtKind::Minimize(c) => {
                    let e = self.expr(&c.expr);
                    let weight = match &c.weight {
                        Some(w) => self.number(w, "a cost weight", true),
                        None => Some(1.0),
                    };
                    match (e.ty, weight) {
                        (Ty::Error, _) | (_, None) => {}
                        (Ty::Num(_), Some(weight)) => {
                            let n = c.label.as_ref().map_or_else(
                                || format!("{name}/minimize#{}", phase.costs.len() + 1),
                                |l| l.name.clone(),
                            );
                            phase.costs.push(CostIr { name: n, span: s.span, expr: e, weight });
                        }
                        (t, _) => {
                            self.type_error(
                                format!("`minimize` takes a scalar or vector, found {t}"),
                                c.expr.span,
                                "not a number or vector",
                            );
                        }
                    }
                }
                PhaseStmtKind::Mode(m) => {
                    if let Some(mode) = self.mode(m) {
                        if let Some((_, _, prev)) = phase.modes.iter().find(|(o, _, _)| *o == mode.0) {
                            let prev = *prev;
                            self.diags.push(
                                Diagnostic::error(
                                    "duplicate-mode",
                                    "an object has two modes in one phase",
                                    s.span,
                                    "second mode",
                                )
                                .with_label(prev, "first here"),
                            );
                        } else {
                            phase.modes.push((mode.0, mode.1, s.span));
                        }
                    }
                }
                PhaseStmtKind::Emit(e) => {
                    let kind = self.event_kind(e);
                    let frames: Vec<usize> = e.args.iter().filter_map(|a| self.frame_path(a)).collect();
                    if let Some(kind) = kind.filter(|_| frames.len() == e.args.len()) {
                        phase.events.push((kind, frames));
                    }
                }
                PhaseStmtKind::Restart(target) => {
                    if st.restarts.iter().any(|r| r.phase == index) {
                        self.diags.push(Diagnostic::error(
                            "duplicate-restart",
                            "a phase has two restart targets",
                            target.span,
                            "second restart",
                        ));
                    } else {
                        st.restarts.push(PendingRestart { phase: index, target: target.clone(), expansion });
                    }
                }
                PhaseStmtKind::Let(l) => {
                    let e = self.expr(&l.value);
                    if e.ty != Ty::Error {
                        self.bind(&l.name, Binding::Value(e));
                    }
                }
            }
        }
        self.scopes.pop();
        if phase.waypoint.is_empty() && !p.body.iter().any(|s| matches!(s.kind, PhaseStmtKind::Waypoint(_))) {
            self.diags.push(
                Diagnostic::error(
                    "no-waypoint",
                    format!("phase `{name}` has no waypoint constraint"),
                    p.name.span,
                    "nothing to reach",
                )
                .with_help("a phase ends when its waypoint constraints hold; add `waypoint ...`"),
            );
        }
        self.out.phases.push(phase);
    }

    /// `mode OBJECT attached to FRAME | slides [on SURFACE] | released`.
    fn mode(&mut self, m: &ast::Mode) -> Option<(usize, Mode)> {
        let f = self.frame_path(&m.object)?;
        let Some(object) = self.out.scene.frames[f].object else {
            let n = self.out.scene.frames[f].name.clone();
            self.diags.push(
                Diagnostic::error(
                    "not-an-object",
                    format!("`{n}` is not an object"),
                    m.object.span,
                    "modes apply to objects",
                )
                .with_help("declare it with `object`: only sensed objects can be attached, slide or be released"),
            );
            return None;
        };
        let mode = match &m.kind {
            ModeKind::AttachedTo(to) => {
                let frame = self.frame_path(to)?;
                if self.out.scene.object_of(frame).is_some() {
                    let (on, n) =
                        (self.out.scene.object_of(frame) == Some(object), self.out.scene.frames[frame].name.clone());
                    let msg = if on {
                        format!("object `{n}` cannot be attached to itself")
                    } else {
                        format!("`{n}` belongs to an object")
                    };
                    self.diags.push(
                        Diagnostic::error(
                            "attach-to-self",
                            msg,
                            to.span,
                            if on { "the object itself" } else { "an object's frame" },
                        )
                        .with_help("attach objects to robot frames (a gripper, a hand)"),
                    );
                    return None;
                }
                Mode::Attached { frame }
            }
            ModeKind::Slides { on } => {
                let surface = match on {
                    Some(s) => {
                        let sf = self.frame_path(s)?;
                        if self.out.scene.driven_by_joints(sf) || self.out.scene.object_of(sf).is_some() {
                            self.diags.push(Diagnostic::error(
                                "moving-surface",
                                "objects can only slide on fixed surfaces",
                                s.span,
                                "this frame moves",
                            ));
                            return None;
                        }
                        Some(sf)
                    }
                    None => None,
                };
                Mode::Sliding { surface }
            }
            ModeKind::Released => Mode::Released,
        };
        Some((object, mode))
    }

    /// Types a constraint; `name` is used when it has no label.
    fn constraint(&mut self, c: &ast::Constraint, name: String) -> Option<ConstraintIr> {
        let (lhs, rhs) = (self.expr(&c.lhs), self.expr(&c.rhs));
        if lhs.ty == Ty::Error || rhs.ty == Ty::Error {
            return None;
        }
        let mut scale = 1.0;
        let mut tol = None;
        let (mut seen_scale, mut seen_tol) = (false, false);
        for o in &c.options {
            let (e, what, seen) = match o {
                ConstraintOpt::Scale(e) => (e, "scale", &mut seen_scale),
                ConstraintOpt::Tol(e) => (e, "tol", &mut seen_tol),
            };
            if *seen {
                self.diags.push(Diagnostic::error(
                    "duplicate-clause",
                    format!("`{what}` is given twice"),
                    e.span,
                    "again here",
                ));
                continue;
            }
            *seen = true;
            let v = self.number(e, &format!("a constraint's {what}"), true)?;
            if what == "scale" {
                scale = v;
            } else {
                tol = Some(v);
            }
        }
        for side in [&lhs, &rhs] {
            if matches!(side.ty, Ty::Frame | Ty::Str) {
                let hint = if side.ty == Ty::Frame {
                    "compare positions or poses: pos(a) == pos(b)"
                } else {
                    "strings are only file paths"
                };
                self.diags.push(
                    Diagnostic::error(
                        "type-mismatch",
                        format!("a constraint cannot compare a {}", side.ty),
                        side.span,
                        "not a value",
                    )
                    .with_help(hint),
                );
                return None;
            }
        }
        if lhs.ty != rhs.ty {
            self.diags.push(
                Diagnostic::error(
                    "dimension-mismatch",
                    format!("the sides of this constraint differ: {} {} {}", lhs.ty, c.op.as_str(), rhs.ty),
                    c.span,
                    "",
                )
                .with_label(lhs.span, format!("{}", lhs.ty))
                .with_label(rhs.span, format!("{}", rhs.ty)),
            );
            return None;
        }
        if matches!(lhs.ty, Ty::Rot | Ty::Pose) && c.op != CmpOp::Eq {
            self.diags.push(
                Diagnostic::error(
                    "type-mismatch",
                    format!("a {} can only be constrained with `==`", lhs.ty),
                    c.span,
                    "no order on rotations",
                )
                .with_help("constrain an axis instead, e.g. dot(zaxis(hand), (0, 0, -1)) >= 0.99"),
            );
            return None;
        }
        let name = c.label.as_ref().map_or(name, |l| l.name.clone());
        Some(ConstraintIr { name, span: c.span, op: c.op, lhs, rhs, scale, tol })
    }

    fn macro_call(&mut self, st: &mut ExpandState, c: &ast::MacroCall, span: Span) {
        let index = match self.global(&c.name.name) {
            Some(Binding::Macro(i)) => i,
            Some(_) => {
                self.diags.push(Diagnostic::error(
                    "not-a-macro",
                    format!("`{}` is not a macro", c.name.name),
                    c.name.span,
                    "cannot be called",
                ));
                return;
            }
            None => {
                let names: Vec<&str> = self.macros.iter().map(|(m, _)| m.name.name.as_str()).collect();
                let mut d = Diagnostic::error(
                    "unknown-macro",
                    format!("unknown macro `{}`", c.name.name),
                    c.name.span,
                    "not defined",
                );
                d = match did_you_mean(&c.name.name, names.iter().copied()) {
                    Some(s) => d.with_help(format!("did you mean `{s}`?")),
                    None if names.is_empty() => {
                        d.with_help("no macros are defined; import one, e.g. `import std.push`")
                    }
                    None => d.with_help(format!("macros: {}", names.join(", "))),
                };
                self.diags.push(d);
                return;
            }
        };
        let (def, def_span) = self.macros[index];
        self.index.use_(c.name.span, def_span, Target::Macro);
        if st.call_stack.contains(&index) || st.call_stack.len() >= MAX_CALL_DEPTH {
            self.diags.push(
                Diagnostic::error(
                    "recursive-macro",
                    format!("macro `{}` calls itself", def.name.name),
                    span,
                    "recursive call",
                )
                .with_label(def_span, "defined here"),
            );
            return;
        }
        // Arguments, typed in the caller's scope.
        let params = &def.params;
        let mut slots: Vec<Option<(TExpr, Span)>> = vec![None; params.len()];
        let mut ok = true;
        for (i, a) in c.args.iter().enumerate() {
            let k = match &a.name {
                Some(n) => match params.iter().position(|p| p.name.name == n.name) {
                    Some(k) => {
                        self.index.use_(n.span, params[k].name.span, Target::Param);
                        k
                    }
                    None => {
                        let names: Vec<&str> = params.iter().map(|p| p.name.name.as_str()).collect();
                        let mut d = Diagnostic::error(
                            "unknown-argument",
                            format!("`{}` has no parameter `{}`", def.name.name, n.name),
                            n.span,
                            "unknown parameter",
                        )
                        .with_label(def_span, "macro defined here");
                        d = match did_you_mean(&n.name, names.iter().copied()) {
                            Some(s) => d.with_help(format!("did you mean `{s}`?")),
                            None => d.with_help(format!("parameters: {}", names.join(", "))),
                        };
                        self.diags.push(d);
                        ok = false;
                        continue;
                    }
                },
                None => i,
            };
            if k >= params.len() {
                self.diags.push(
                    Diagnostic::error(
                        "extra-argument",
                        format!("`{}` takes {} arguments", def.name.name, params.len()),
                        a.span,
                        "extra argument",
                    )
                    .with_label(def_span, "macro defined here"),
                );
                ok = false;
                continue;
            }
            if slots[k].is_some() {
                self.diags.push(Diagnostic::error(
                    "duplicate-argument",
                    format!("`{}` is given twice", params[k].name.name),
                    a.span,
                    "given again",
                ));
                ok = false;
                continue;
            }
            let v = self.expr(&a.value);
            if v.ty == Ty::Error {
                ok = false;
            }
            slots[k] = Some((v, a.value.span));
        }
        let missing: Vec<&str> = params
            .iter()
            .zip(&slots)
            .filter(|(p, s)| s.is_none() && p.default.is_none())
            .map(|(p, _)| p.name.name.as_str())
            .collect();
        // With a misnamed, extra or broken argument the missing one was likely meant: reported.
        if !missing.is_empty() && ok {
            self.diags.push(
                Diagnostic::error(
                    "missing-argument",
                    format!(
                        "`{}` is missing {}",
                        def.name.name,
                        missing.iter().map(|m| format!("`{m}`")).collect::<Vec<_>>().join(", ")
                    ),
                    span,
                    "missing arguments",
                )
                .with_label(def_span, "macro defined here"),
            );
            ok = false;
        }
        if !ok {
            return;
        }
        let label = self.call_label(st, c);
        let parent_exp = st.blocks.last().map_or(0, |b| b.expansion);
        st.expansions.push(Expansion { parent: Some(parent_exp), ..Expansion::default() });
        let expansion = st.expansions.len() - 1;
        // The body sees the globals and its parameters only.
        let saved = std::mem::replace(&mut self.scopes, vec![Scope::default()]);
        for (p, slot) in params.iter().zip(slots) {
            let (value, at) = match slot {
                Some(v) => v,
                None => {
                    let Some(default) = &p.default else { continue };
                    let v = self.expr(default);
                    if v.ty == Ty::Error {
                        self.scopes = saved;
                        return;
                    }
                    let s = v.span;
                    (v, s)
                }
            };
            if !self.param_accepts(p, &value, at) {
                self.scopes = saved;
                return;
            }
            let binding = match value.kind {
                TKind::Frame(f) => Binding::Frame(f),
                _ => Binding::Value(value),
            };
            self.bind(&p.name, binding);
        }
        st.call_stack.push(index);
        self.block(st, &def.body.stmts, label, String::new(), expansion, false);
        st.call_stack.pop();
        self.scopes = saved;
    }

    /// The name prefix of a macro call's phases.
    fn call_label(&mut self, st: &mut ExpandState, c: &ast::MacroCall) -> String {
        let explicit = c.label.is_some();
        let base = c.label.as_ref().map_or(c.name.name.clone(), |l| l.name.clone());
        let span = c.label.as_ref().map_or(c.name.span, |l| l.span);
        let Some(block) = st.blocks.last_mut() else { return base };
        let entry = block.labels.entry(base.clone()).or_insert((span, 0));
        entry.1 += 1;
        let (first, count) = *entry;
        let local = if count == 1 {
            base.clone()
        } else if explicit {
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("label `{base}` is used twice in this block"),
                    span,
                    "second use",
                )
                .with_label(first, "first used here"),
            );
            format!("{base}#{count}")
        } else {
            format!("{base}#{count}")
        };
        self.block_name(st, &local)
    }

    /// Whether an argument fits a parameter's declared type (or its default's type).
    fn param_accepts(&mut self, p: &ast::Param, value: &TExpr, at: Span) -> bool {
        let want = match (&p.ty, &p.default) {
            (Some(t), _) => match param_type(&t.name) {
                Some(w) => w,
                None => return false,
            },
            (None, Some(_)) => return true,
            (None, None) => return false,
        };
        let ok = match want {
            ParamType::Value(t) => value.ty == t,
            ParamType::Frame => value.ty == Ty::Frame,
            ParamType::Object => match value.kind {
                TKind::Frame(f) => self.out.scene.frames[f].object.is_some(),
                _ => false,
            },
        };
        if !ok {
            let found = match (&value.kind, want) {
                (TKind::Frame(_), ParamType::Object) => "a frame that is not an object".to_string(),
                _ => format!("a {}", value.ty),
            };
            self.diags.push(
                Diagnostic::error(
                    "type-mismatch",
                    format!("parameter `{}` takes {}, found {found}", p.name.name, want.describe()),
                    at,
                    "wrong type",
                )
                .with_label(p.span, "parameter declared here"),
            );
        }
        ok
    }

    fn resolve_restarts(&mut self, st: &ExpandState) {
        for r in &st.restarts {
            let dotted = r.target.dotted();
            let mut found = None;
            let mut e = Some(r.expansion);
            while let Some(i) = e {
                if let Some(&p) = st.expansions[i].phases.get(&dotted) {
                    found = Some(p);
                    break;
                }
                e = st.expansions[i].parent;
            }
            let found = found.or_else(|| self.out.phases.iter().position(|p| p.name == dotted));
            if let Some(t) = found {
                self.index.use_(r.target.span, self.out.phases[t].span, Target::Phase(t));
            }
            match found {
                Some(t) if t <= r.phase => self.out.phases[r.phase].restart = Some(t),
                Some(_) => self.diags.push(
                    Diagnostic::error(
                        "restart-forward",
                        format!("restart target `{dotted}` comes after this phase"),
                        r.target.span,
                        "a later phase",
                    )
                    .with_help("backtracking goes back: restart at this phase or an earlier one"),
                ),
                None => {
                    let names: Vec<&str> = self.out.phases.iter().map(|p| p.name.as_str()).collect();
                    let mut d = Diagnostic::error(
                        "unknown-restart",
                        format!("no phase `{dotted}` to restart at"),
                        r.target.span,
                        "unknown phase",
                    );
                    if let Some(s) = did_you_mean(&dotted, names.iter().copied()) {
                        d = d.with_help(format!("did you mean `{s}`?"));
                    }
                    self.diags.push(d);
                }
            }
        }
    }
}

/// The parameter types of macros.
const PARAM_TYPES: &[&str] = &["frame", "object", "scalar", "vec2", "vec3", "rot", "pose"];

#[derive(Debug, Clone, Copy)]
enum ParamType {
    Value(Ty),
    Frame,
    Object,
}

impl ParamType {
    fn describe(self) -> String {
        match self {
            ParamType::Value(t) => format!("a {t}"),
            ParamType::Frame => "a frame".into(),
            ParamType::Object => "an object".into(),
        }
    }
}

fn param_type(name: &str) -> Option<ParamType> {
    Some(match name {
        "frame" => ParamType::Frame,
        "object" => ParamType::Object,
        "scalar" => ParamType::Value(Ty::SCALAR),
        "vec2" => ParamType::Value(Ty::VEC2),
        "vec3" => ParamType::Value(Ty::VEC3),
        "rot" => ParamType::Value(Ty::Rot),
        "pose" => ParamType::Value(Ty::Pose),
        _ => return None,
    })
}
