//! Name resolution and the scene: globals resolved on demand, robots (URDF or built-in),
//! frames and objects placed, options read.
//!
//! Top-level names (robots, frames, objects, macros, `let`s) share one namespace and may be
//! used before they are declared; each is resolved once, on first use, and a definition that
//! depends on itself is reported. Local names (macro parameters, DOFs, `let`s in a macro or
//! phase) live in scopes; a macro body sees the globals and its own scope only.

use std::collections::HashMap;
use std::path::PathBuf;

use secmpc_dsl::ast::{self, Call, ClauseKind, ItemKind, member_path, segment};
use secmpc_dsl::diag::did_you_mean;
use secmpc_dsl::{Diagnostic, FileId, Span};
use secmpc_runtime::geom::matrix_to_quat;
use secmpc_runtime::program::{EventKind, Geometry, MAX_SHORT_PATH_STEPS, OptionError, Options, Pose, Shape};

use crate::index::{NameIndex, Target};
use crate::load::Loader;
use crate::typed::{Checked, FrameIr, ObjectIr, TExpr, TKind, Ty};

/// What a name stands for.
#[derive(Debug, Clone)]
pub enum Binding {
    Value(TExpr),
    Frame(usize),
    Robot(usize),
    Macro(usize),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GlobalKind {
    Robot,
    Frame,
    Object,
    Let,
    Macro,
}

#[derive(Debug)]
struct Global<'a> {
    kind: GlobalKind,
    item: &'a ast::Item,
    file: FileId,
    span: Span,
    state: State,
}

#[derive(Debug, Clone)]
enum State {
    Unresolved,
    InProgress,
    Done(Option<Binding>),
}

/// One scope of local names.
#[derive(Debug, Default, Clone)]
pub struct Scope {
    pub names: HashMap<String, (Binding, Span)>,
}

/// The context of the resolve and expand passes: the sources, the program being built
/// (scene, DOFs, phases), the globals and local scopes, and the diagnostics found.
pub struct Checker<'a> {
    pub(crate) loader: &'a Loader,
    pub(crate) dirs: &'a HashMap<FileId, PathBuf>,
    pub(crate) diags: Vec<Diagnostic>,
    pub(crate) out: Checked,
    /// What each name refers to, recorded where names are bound and looked up.
    pub(crate) index: NameIndex,
    globals: HashMap<String, Global<'a>>,
    /// Global names in declaration order (for resolving everything and for hints).
    global_order: Vec<String>,
    /// Macro definitions, by index.
    pub(crate) macros: Vec<(&'a ast::MacroDef, Span)>,
    /// Local scopes, innermost last.
    pub(crate) scopes: Vec<Scope>,
    /// The skeleton (root file only) and its span.
    pub(crate) skeleton: Option<&'a ast::Block>,
    pub(crate) scenarios: Vec<&'a ast::Scenario>,
    options: Vec<&'a ast::OptionEntry>,
    /// Host-defined event kinds (`event NAME(...)`), their own namespace beside the
    /// built-in `close` and `open`.
    pub(crate) events: HashMap<String, &'a ast::EventDecl>,
}

impl std::fmt::Debug for Checker<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Checker").field("diags", &self.diags.len()).finish_non_exhaustive()
    }
}

impl<'a> Checker<'a> {
    /// Registers the top-level items of all files (root last).
    pub(crate) fn new(
        loader: &'a Loader,
        dirs: &'a HashMap<FileId, PathBuf>,
        files: &'a [(FileId, ast::File)],
        root: Option<FileId>,
    ) -> Self {
        let mut c = Checker {
            loader,
            dirs,
            diags: Vec::new(),
            out: Checked::default(),
            index: NameIndex::default(),
            globals: HashMap::new(),
            global_order: Vec::new(),
            macros: Vec::new(),
            scopes: Vec::new(),
            skeleton: None,
            scenarios: Vec::new(),
            options: Vec::new(),
            events: HashMap::new(),
        };
        c.out.scene.frames.push(FrameIr {
            name: "world".into(),
            parent: None,
            origin: Pose::IDENTITY,
            joint: None,
            object: None,
            shapes: Vec::new(),
            span: Span::default(),
        });
        for (file, f) in files {
            for item in &f.items {
                c.register(item, *file, Some(*file) == root);
            }
        }
        c
    }

    fn register(&mut self, item: &'a ast::Item, file: FileId, is_root: bool) {
        let (kind, name) = match &item.kind {
            ItemKind::Robot(r) => (GlobalKind::Robot, &r.name),
            ItemKind::Frame(f) => (GlobalKind::Frame, &f.name),
            ItemKind::Object(o) => (GlobalKind::Object, &o.name),
            ItemKind::Let(l) => (GlobalKind::Let, &l.name),
            ItemKind::Macro(m) => (GlobalKind::Macro, &m.name),
            ItemKind::Skeleton(b) => {
                if !is_root {
                    self.diags.push(
                        Diagnostic::error(
                            "misplaced-skeleton",
                            "a skeleton in an imported file",
                            b.span,
                            "only the root file may have a skeleton",
                        )
                        .with_help("move it into the file you check or run, or turn it into a macro"),
                    );
                } else if let Some(first) = self.skeleton {
                    self.diags.push(
                        Diagnostic::error("duplicate-skeleton", "a second skeleton", b.span, "second skeleton")
                            .with_label(first.span, "first skeleton here"),
                    );
                } else {
                    self.skeleton = Some(b);
                }
                return;
            }
            ItemKind::Scenario(s) => {
                self.scenarios.push(s);
                return;
            }
            ItemKind::Options(entries) => {
                self.options.extend(entries.iter());
                return;
            }
            ItemKind::Event(e) => {
                self.register_event(e);
                return;
            }
            ItemKind::Import(_) => return,
        };
        if name.name == "world" || name.name == "pi" {
            self.diags.push(Diagnostic::error(
                "duplicate-name",
                format!("`{}` is a built-in name", name.name),
                name.span,
                "cannot be redefined",
            ));
            return;
        }
        if let Some(prev) = self.globals.get(&name.name) {
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("`{}` is defined twice", name.name),
                    name.span,
                    "second definition",
                )
                .with_label(prev.span, "first defined here"),
            );
            return;
        }
        if kind == GlobalKind::Macro
            && let ItemKind::Macro(m) = &item.kind
        {
            self.macros.push((m, name.span));
        }
        self.global_order.push(name.name.clone());
        self.globals.insert(name.name.clone(), Global { kind, item, file, span: name.span, state: State::Unresolved });
    }

    /// Records a host-defined event kind: a new name whose parameters are all frames.
    fn register_event(&mut self, e: &'a ast::EventDecl) {
        let name = &e.name;
        if EventKind::built_in(&name.name).is_some() {
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("`{}` is a built-in event", name.name),
                    name.span,
                    "cannot be redeclared",
                )
                .with_help("`close(gripper)` and `open(gripper)` are built in; give a host event another name"),
            );
            return;
        }
        if let Some(prev) = self.events.get(&name.name) {
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("event `{}` is declared twice", name.name),
                    name.span,
                    "second declaration",
                )
                .with_label(prev.name.span, "first declared here"),
            );
            return;
        }
        for p in &e.params {
            if p.ty.as_ref().is_none_or(|t| t.name != "frame") || p.default.is_some() {
                self.diags.push(
                    Diagnostic::error(
                        "bad-event-parameter",
                        format!("parameter `{}` of event `{}` is not a frame", p.name.name, name.name),
                        p.span,
                        "events name frames",
                    )
                    .with_help(format!("write `{}: frame`, without a default", p.name.name)),
                );
            }
        }
        self.index.define(&name.name, name.span, Target::Event, true);
        self.events.insert(name.name.clone(), e);
    }

    /// The kind of an `emit`: built in or declared, with the right number of frames.
    pub fn event_kind(&mut self, e: &ast::Emit) -> Option<EventKind> {
        let (kind, params) = match EventKind::built_in(&e.name.name) {
            Some(kind) => (kind, vec!["gripper".to_string()]),
            None => match self.events.get(&e.name.name) {
                Some(decl) => (
                    EventKind::Host { name: e.name.name.clone() },
                    decl.params.iter().map(|p| p.name.name.clone()).collect(),
                ),
                None => {
                    let mut d = Diagnostic::error(
                        "unknown-event",
                        format!("unknown event `{}`", e.name.name),
                        e.name.span,
                        "not an event kind",
                    );
                    let known = EventKind::BUILT_IN.iter().copied().chain(self.events.keys().map(String::as_str));
                    d = match did_you_mean(&e.name.name, known) {
                        Some(s) => d.with_help(format!("did you mean `{s}`?")),
                        None => d.with_help(format!(
                            "events are `close(gripper)`, `open(gripper)`, or declared: `event {}(source: frame)`",
                            e.name.name
                        )),
                    };
                    self.diags.push(d);
                    return None;
                }
            },
        };
        if let Some(decl) = self.events.get(&e.name.name) {
            self.index.use_(e.name.span, decl.name.span, Target::Event);
        }
        if e.args.len() != params.len() {
            self.diags.push(
                Diagnostic::error(
                    "event-arity",
                    format!("event `{}` names {} frame(s), got {}", e.name.name, params.len(), e.args.len()),
                    e.name.span,
                    "wrong number of frames",
                )
                .with_help(format!("write `emit {}({})`", e.name.name, params.join(", "))),
            );
            return None;
        }
        Some(kind)
    }

    /// Resolves every global (so errors in unused declarations are reported too) and reads the
    /// options.
    pub(crate) fn resolve_all(&mut self) {
        let mut macro_index = 0;
        for name in self.global_order.clone() {
            if self.globals.get(&name).is_some_and(|g| g.kind == GlobalKind::Macro) {
                if let Some(g) = self.globals.get_mut(&name) {
                    g.state = State::Done(Some(Binding::Macro(macro_index)));
                }
                macro_index += 1;
            }
        }
        for name in self.global_order.clone() {
            if let Some(b) = self.global(&name)
                && let Some(g) = self.globals.get(&name)
            {
                self.index.define(&name, g.span, Target::of(&b), true);
            }
        }
        self.read_options();
    }

    /// The binding of a global name, resolving it on first use. `None` if unknown or broken
    /// (already reported).
    pub fn global(&mut self, name: &str) -> Option<Binding> {
        if name == "world" {
            return Some(Binding::Frame(0));
        }
        if name == "pi" {
            return Some(Binding::Value(TExpr::scalar(std::f64::consts::PI, Span::default())));
        }
        let g = self.globals.get_mut(name)?;
        match &g.state {
            State::Done(b) => return b.clone(),
            State::InProgress => {
                let span = g.span;
                g.state = State::Done(None);
                self.diags.push(
                    Diagnostic::error(
                        "cyclic-definition",
                        format!("`{name}` is defined in terms of itself"),
                        span,
                        "this definition depends on itself",
                    )
                    .with_help("a frame cannot be placed on itself, and a `let` cannot use its own name"),
                );
                return None;
            }
            State::Unresolved => g.state = State::InProgress,
        }
        let (kind, item, file) = (g.kind, g.item, g.file);
        let saved = std::mem::take(&mut self.scopes);
        let binding = match (&item.kind, kind) {
            (ItemKind::Robot(r), _) => self.robot(r, file).map(Binding::Robot),
            (ItemKind::Frame(f), _) => self.frame(f).map(Binding::Frame),
            (ItemKind::Object(o), _) => self.object(o).map(Binding::Frame),
            (ItemKind::Let(l), _) => {
                let e = self.expr(&l.value);
                (e.ty != Ty::Error).then_some(Binding::Value(e))
            }
            _ => None,
        };
        self.scopes = saved;
        if let Some(g) = self.globals.get_mut(name)
            && matches!(g.state, State::InProgress)
        {
            g.state = State::Done(binding.clone());
        }
        binding
    }

    /// All names visible here, for "did you mean" hints.
    pub fn visible_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.scopes.iter().flat_map(|s| s.names.keys().cloned()).collect();
        v.extend(self.global_order.iter().cloned());
        v.push("world".into());
        v
    }

    /// Looks a name up: innermost scope first, then the globals.
    pub fn lookup(&mut self, name: &str) -> Option<Binding> {
        match self.local(name) {
            Some((b, _)) => Some(b.clone()),
            None => self.global(name),
        }
    }

    /// A local name's binding and definition, innermost scope first.
    fn local(&self, name: &str) -> Option<&(Binding, Span)> {
        self.scopes.iter().rev().find_map(|s| s.names.get(name))
    }

    /// Looks a written name up as [`Checker::lookup`] does, and records the use in the index.
    pub fn lookup_ident(&mut self, name: &ast::Ident) -> Option<Binding> {
        let (b, def) = match self.local(&name.name).cloned() {
            Some(found) => found,
            None => {
                let b = self.global(&name.name)?;
                let Some(def) = self.globals.get(&name.name).map(|g| g.span) else { return Some(b) };
                (b, def)
            }
        };
        self.index.use_(name.span, def, Target::of(&b));
        Some(b)
    }

    /// Whether a global with this name exists (resolved or not).
    pub fn is_global(&self, name: &str) -> bool {
        self.globals.contains_key(name) || name == "world" || name == "pi"
    }

    /// Binds a local name in the innermost scope; a duplicate in the same scope is an error.
    pub fn bind(&mut self, name: &ast::Ident, b: Binding) {
        let Some(scope) = self.scopes.last_mut() else { return };
        if let Some((_, prev)) = scope.names.get(&name.name) {
            let prev = *prev;
            self.diags.push(
                Diagnostic::error(
                    "duplicate-name",
                    format!("`{}` is defined twice in this scope", name.name),
                    name.span,
                    "second definition",
                )
                .with_label(prev, "first defined here"),
            );
            return;
        }
        self.index.define(&name.name, name.span, Target::of(&b), false);
        scope.names.insert(name.name.clone(), (b, name.span));
    }

    // -----------------------------------------------------------------------------------------
    // Constants

    /// Types an expression that must be of type `ty`; a mismatch is reported with
    /// `mismatch(found)` as the message.
    pub fn expr_of_type(&mut self, e: &ast::Expr, ty: Ty, mismatch: impl FnOnce(Ty) -> String) -> Option<TExpr> {
        let t = self.expr(e);
        if t.ty == Ty::Error {
            return None;
        }
        if t.ty != ty {
            self.diags.push(Diagnostic::error("type-mismatch", mismatch(t.ty), e.span, format!("expected {ty}")));
            return None;
        }
        Some(t)
    }

    /// Evaluates a constant expression of the given type; reports an error otherwise.
    pub fn constant(&mut self, e: &ast::Expr, ty: Ty, what: &str) -> Option<Vec<f64>> {
        let t = self.expr_of_type(e, ty, |found| format!("{what} must be a {ty}, found {found}"))?;
        match t.kind {
            TKind::Const(v) => Some(v),
            _ => {
                self.diags.push(
                    Diagnostic::error(
                        "not-constant",
                        format!("{what} must be a constant"),
                        e.span,
                        "depends on the robot, an object or a dof",
                    )
                    .with_help("use numbers, `let`s of numbers, and positions of frames fixed in the world"),
                );
                None
            }
        }
    }

    /// A constant number, optionally required positive.
    pub fn number(&mut self, e: &ast::Expr, what: &str, positive: bool) -> Option<f64> {
        let v = self.constant(e, Ty::SCALAR, what)?[0];
        if positive && !(v > 0.0) {
            self.diags.push(Diagnostic::error(
                "invalid-value",
                format!("{what} must be positive, found {v}"),
                e.span,
                "not positive",
            ));
            return None;
        }
        Some(v)
    }

    /// A pose from an `at` clause: a vec3 position and an optional rotation.
    pub(crate) fn placement(&mut self, position: &ast::Expr, rotation: Option<&Call>) -> Option<Pose> {
        let p = self.constant(position, Ty::VEC3, "a position")?;
        let rot = match rotation {
            Some(c) => {
                let e = ast::Expr { kind: ast::ExprKind::Call(c.clone()), span: c.span };
                self.constant(&e, Ty::Rot, "a rotation")?
            }
            None => vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        };
        let m = nalgebra::Matrix3::from_column_slice(&rot);
        Some(Pose { translation: [p[0], p[1], p[2]], rotation: matrix_to_quat(&m) })
    }

    /// A shape from `box(..)`, `sphere(..)`, `capsule(..)`, `cylinder(..)`.
    fn shape(&mut self, c: &Call) -> Option<Shape> {
        const SHAPES: [(&str, &[&str]); 4] = [
            ("box", &["x", "y", "z"]),
            ("sphere", &["radius"]),
            ("capsule", &["radius", "length"]),
            ("cylinder", &["radius", "length"]),
        ];
        let Some(&(name, params)) = SHAPES.iter().find(|(n, _)| *n == c.func.name) else {
            let mut d = Diagnostic::error(
                "unknown-shape",
                format!("unknown shape `{}`", c.func.name),
                c.func.span,
                "not a shape",
            );
            d = match did_you_mean(&c.func.name, SHAPES.iter().map(|(n, _)| *n)) {
                Some(s) => d.with_help(format!("did you mean `{s}`?")),
                None => d.with_help(
                    "shapes are box(x, y, z), sphere(radius), capsule(radius, length), cylinder(radius, length)",
                ),
            };
            self.diags.push(d);
            return None;
        };
        let values = self.bind_args(c, params, name)?;
        let mut v = Vec::with_capacity(values.len());
        for (p, e) in params.iter().zip(&values) {
            v.push(self.number(e, &format!("the {p} of a {name}"), true)?);
        }
        let geometry = match name {
            "box" => Geometry::Box { half_extents: [v[0] / 2.0, v[1] / 2.0, v[2] / 2.0] },
            "sphere" => Geometry::Sphere { radius: v[0] },
            "capsule" => Geometry::Capsule { radius: v[0], half_length: v[1] / 2.0 },
            _ => Geometry::Cylinder { radius: v[0], half_length: v[1] / 2.0 },
        };
        Some(Shape { geometry, origin: Pose::IDENTITY })
    }

    /// Matches a call's arguments (positional or named) to parameter names; all required.
    pub fn bind_args<'c>(&mut self, c: &'c Call, params: &[&str], what: &str) -> Option<Vec<&'c ast::Expr>> {
        let slots = self.bind_some_args(c, params, params.len(), what)?;
        Some(slots.into_iter().flatten().collect())
    }

    /// Matches a call's arguments (positional or named) to parameter names, of which the first
    /// `required` must be given.
    pub fn bind_some_args<'c>(
        &mut self,
        c: &'c Call,
        params: &[&str],
        required: usize,
        what: &str,
    ) -> Option<Vec<Option<&'c ast::Expr>>> {
        let mut slots: Vec<Option<&ast::Expr>> = vec![None; params.len()];
        let mut ok = true;
        for (i, a) in c.args.iter().enumerate() {
            let idx = match &a.name {
                Some(n) => match params.iter().position(|p| *p == n.name) {
                    Some(k) => k,
                    None => {
                        self.diags.push(
                            Diagnostic::error(
                                "unknown-argument",
                                format!("`{what}` has no parameter `{}`", n.name),
                                n.span,
                                "unknown parameter",
                            )
                            .with_help(format!("parameters: {}", params.join(", "))),
                        );
                        ok = false;
                        continue;
                    }
                },
                None => i,
            };
            if idx >= params.len() {
                self.diags.push(Diagnostic::error(
                    "extra-argument",
                    format!("`{what}` takes {} argument{}", params.len(), if params.len() == 1 { "" } else { "s" }),
                    a.span,
                    "extra argument",
                ));
                ok = false;
            } else if slots[idx].is_some() {
                self.diags.push(Diagnostic::error(
                    "duplicate-argument",
                    format!("`{}` is given twice", params[idx]),
                    a.span,
                    "given again",
                ));
                ok = false;
            } else {
                slots[idx] = Some(&a.value);
            }
        }
        let missing: Vec<&str> =
            params.iter().zip(&slots).take(required).filter(|(_, s)| s.is_none()).map(|(p, _)| *p).collect();
        // With a misnamed or extra argument the missing one is likely that one: reported already.
        if !missing.is_empty() && ok {
            self.diags.push(Diagnostic::error(
                "missing-argument",
                format!(
                    "`{what}` is missing {}",
                    missing.iter().map(|m| format!("`{m}`")).collect::<Vec<_>>().join(", ")
                ),
                c.span,
                "missing arguments",
            ));
            ok = false;
        }
        ok.then_some(slots)
    }

    // -----------------------------------------------------------------------------------------
    // Scene

    fn add_frame(&mut self, f: FrameIr) -> usize {
        self.out.scene.frames.push(f);
        self.out.scene.frames.len() - 1
    }

    /// The clauses, with unknown or repeated ones reported.
    pub(crate) fn unique_clauses<'c>(
        &mut self,
        clauses: &'c [ast::Clause],
        allowed: &[&str],
        what: &str,
    ) -> Vec<&'c ast::Clause> {
        let mut seen: Vec<(&str, Span)> = Vec::new();
        let mut out = Vec::new();
        for c in clauses {
            let name = match c.kind {
                ClauseKind::At { .. } => "at",
                ClauseKind::Shape(_) => "shape",
                ClauseKind::Home(_) => "home",
                ClauseKind::Limits(..) => "limits",
                ClauseKind::MaxAcceleration(_) => "max_acceleration",
            };
            if !allowed.contains(&name) {
                self.diags.push(Diagnostic::error(
                    "unexpected-clause",
                    format!("{what} has no `{name}` clause"),
                    c.span,
                    "not allowed here",
                ));
            } else if let Some((_, prev)) = seen.iter().find(|(n, _)| *n == name) {
                let prev = *prev;
                self.diags.push(
                    Diagnostic::error("duplicate-clause", format!("`{name}` is given twice"), c.span, "again here")
                        .with_label(prev, "first here"),
                );
            } else {
                seen.push((name, c.span));
                out.push(c);
            }
        }
        out
    }

    fn frame(&mut self, f: &'a ast::FrameDecl) -> Option<usize> {
        let parent = self.frame_path(&f.parent)?;
        let mut origin = Pose::IDENTITY;
        let mut shapes = Vec::new();
        for c in self.unique_clauses(&f.clauses, &["at", "shape"], "a frame") {
            match &c.kind {
                ClauseKind::At { position, rotation } => origin = self.placement(position, rotation.as_ref())?,
                ClauseKind::Shape(s) => shapes.push(self.shape(s)?),
                _ => {}
            }
        }
        Some(self.add_frame(FrameIr {
            name: f.name.name.clone(),
            parent: Some(parent),
            origin,
            joint: None,
            object: None,
            shapes,
            span: f.name.span,
        }))
    }

    fn object(&mut self, o: &'a ast::ObjectDecl) -> Option<usize> {
        let mut pose = None;
        let mut shapes = Vec::new();
        for c in self.unique_clauses(&o.clauses, &["at", "shape"], "an object") {
            match &c.kind {
                ClauseKind::At { position, rotation } => pose = Some(self.placement(position, rotation.as_ref())?),
                ClauseKind::Shape(s) => shapes.push(self.shape(s)?),
                _ => {}
            }
        }
        let Some(pose) = pose else {
            self.diags.push(
                Diagnostic::error(
                    "missing-pose",
                    format!("object `{}` has no initial pose", o.name.name),
                    o.name.span,
                    "needs `at (x, y, z)`",
                )
                .with_help("objects are sensed at run time; `at` gives where the simulated plant puts them"),
            );
            return None;
        };
        let index = self.out.scene.objects.len();
        let frame = self.add_frame(FrameIr {
            name: o.name.name.clone(),
            parent: Some(0),
            origin: pose,
            joint: None,
            object: Some(index),
            shapes,
            span: o.name.span,
        });
        self.out.scene.objects.push(ObjectIr { name: o.name.name.clone(), frame, pose, span: o.name.span });
        Some(frame)
    }

    /// A path that must name a frame: `world`, `stick`, `red`, `panda.hand`.
    pub fn frame_path(&mut self, p: &ast::Path) -> Option<usize> {
        let first = &p.segments[0];
        match self.lookup_ident(first) {
            Some(Binding::Frame(f)) if p.segments.len() == 1 => Some(f),
            Some(Binding::Robot(r)) if p.segments.len() == 2 => self.robot_link(r, &p.segments[1]),
            Some(Binding::Robot(r)) if p.segments.len() > 2 => {
                let link = self.robot_link(r, &p.segments[1])?;
                let (name, field) = (member_path(&self.out.scene.frames[link].name), &p.segments[2]);
                self.diags.push(
                    Diagnostic::error(
                        "type-mismatch",
                        format!("`{name}` is a frame and has no `{}`", field.name),
                        field.span,
                        "not a field of a frame",
                    )
                    .with_help(format!("use `pos({name}).{}` for a coordinate of its position", field.name)),
                );
                None
            }
            Some(Binding::Robot(r)) if p.segments.len() == 1 => {
                let robot = &self.out.scene.robots[r];
                let links: Vec<&str> = robot.links.iter().map(|(n, _)| n.as_str()).collect();
                self.diags.push(
                    Diagnostic::error(
                        "type-mismatch",
                        format!("`{}` is a robot, not a frame", first.name),
                        p.span,
                        "a robot",
                    )
                    .with_help(format!(
                        "name one of its links, e.g. `{}.{}`",
                        first.name,
                        segment(links.last().copied().unwrap_or("base"))
                    )),
                );
                None
            }
            Some(_) => {
                self.diags.push(Diagnostic::error(
                    "type-mismatch",
                    format!("`{}` is not a frame", p.written()),
                    p.span,
                    "expected a frame",
                ));
                None
            }
            None => {
                self.unknown_name(first, "frame");
                None
            }
        }
    }

    fn robot_link(&mut self, r: usize, link: &ast::Ident) -> Option<usize> {
        let robot = &self.out.scene.robots[r];
        if let Some((_, f)) = robot.links.iter().find(|(n, _)| *n == link.name) {
            let f = *f;
            self.index.use_(link.span, robot.span, Target::Frame(f));
            return Some(f);
        }
        let names: Vec<&str> = robot.links.iter().map(|(n, _)| n.as_str()).collect();
        let mut d = Diagnostic::error(
            "unknown-name",
            format!("robot `{}` has no link `{}`", robot.name, segment(&link.name)),
            link.span,
            "unknown link",
        )
        .with_label(robot.span, "robot declared here");
        d = match did_you_mean(&link.name, names.iter().copied()) {
            Some(s) => d.with_help(format!("did you mean `{}.{}`?", robot.name, segment(s))),
            None => d.with_help(format!("links: {}", names.iter().map(|n| segment(n)).collect::<Vec<_>>().join(", "))),
        };
        self.diags.push(d);
        None
    }

    /// Reports an unknown name with a hint (silently accepts a known global whose definition
    /// is broken: that was reported already).
    pub fn unknown_name(&mut self, name: &ast::Ident, what: &str) {
        if self.is_global(&name.name) {
            return;
        }
        let names = self.visible_names();
        let mut d =
            Diagnostic::error("unknown-name", format!("unknown {what} `{}`", name.name), name.span, "not declared");
        if let Some(s) = did_you_mean(&name.name, names.iter().map(String::as_str)) {
            d = d.with_help(format!("did you mean `{s}`?"));
        }
        self.diags.push(d);
    }

    // -----------------------------------------------------------------------------------------
    // Options

    fn read_options(&mut self) {
        let mut o = Options::default();
        let mut seen: HashMap<String, Span> = HashMap::new();
        for entry in self.options.clone() {
            let key = entry.key.name.as_str();
            if let Some(prev) = seen.get(key) {
                let prev = *prev;
                self.diags.push(
                    Diagnostic::error(
                        "duplicate-option",
                        format!("option `{key}` is set twice"),
                        entry.key.span,
                        "again here",
                    )
                    .with_label(prev, "first set here"),
                );
                continue;
            }
            seen.insert(key.to_string(), entry.key.span);
            if !Options::names().any(|name| name == key) {
                let mut d = Diagnostic::error(
                    "unknown-option",
                    format!("unknown option `{key}`"),
                    entry.key.span,
                    "not an option",
                );
                d = match did_you_mean(key, Options::names()) {
                    Some(s) => d.with_help(format!("did you mean `{s}`?")),
                    None => d.with_help(format!("options: {}", Options::names().collect::<Vec<_>>().join(", "))),
                };
                self.diags.push(d);
                continue;
            }
            let Some(v) = self.number(&entry.value, &format!("option `{key}`"), false) else { continue };
            if let Err(OptionError::OutOfDomain(domain)) = o.set(key, v) {
                let need = domain.describe();
                self.diags.push(Diagnostic::error(
                    "invalid-value",
                    format!("option `{key}` must be {need}, found {v}"),
                    entry.value.span,
                    format!("must be {need}"),
                ));
            }
        }
        let span = || seen.get("step").or(seen.get("horizon")).copied().unwrap_or_default();
        if o.step > o.horizon {
            self.diags.push(Diagnostic::error(
                "invalid-value",
                format!("the step {} is longer than the horizon {}", o.step, o.horizon),
                span(),
                "step > horizon",
            ));
        } else if o.short_path_steps() > MAX_SHORT_PATH_STEPS {
            self.diags.push(
                Diagnostic::error(
                    "invalid-value",
                    format!(
                        "the short path would have {} steps (horizon {} s / step {} s)",
                        o.short_path_steps(),
                        o.horizon,
                        o.step
                    ),
                    span(),
                    format!("at most {MAX_SHORT_PATH_STEPS} steps"),
                )
                .with_help("lengthen the step or shorten the horizon"),
            );
        }
        self.out.options = o;
    }

    /// Converts a rotation value (column-major 3×3) to a quaternion.
    pub fn rotation_quat(r: &[f64]) -> [f64; 4] {
        matrix_to_quat(&nalgebra::Matrix3::from_column_slice(r))
    }
}
