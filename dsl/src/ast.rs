//! The abstract syntax tree of a `.seq` file. Every node carries a [`Span`].
//!
//! The tree mirrors `grammar.pest` one to one and keeps everything the formatter needs to
//! print the file back (number literals keep their text, parentheses are kept as written).
//! Spans are skipped when the tree is serialised, so two trees parsed from differently
//! formatted texts of the same program serialise to the same JSON (see [`File::to_json`]).

use serde::Serialize;

use crate::span::Span;

/// A name as written, with its span.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ident {
    pub name: String,
    #[serde(skip)]
    pub span: Span,
}

/// A dotted name: `panda.hand`, `push.place`, `std.push`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Path {
    pub segments: Vec<Ident>,
    #[serde(skip)]
    pub span: Span,
}

impl Path {
    /// The names joined by `.`, without quotes (module and phase paths, frame names).
    pub fn dotted(&self) -> String {
        let names: Vec<&str> = self.segments.iter().map(|s| s.name.as_str()).collect();
        names.join(".")
    }

    /// The path as it must be written: segments after the first that are no identifiers
    /// in quotes (`hand."link_3.0"`).
    pub fn written(&self) -> String {
        let mut out = String::new();
        for (i, s) in self.segments.iter().enumerate() {
            if i == 0 {
                out.push_str(&s.name);
            } else {
                out.push('.');
                out.push_str(&segment(&s.name));
            }
        }
        out
    }
}

/// A name as a path segment: itself if it is an identifier, else in quotes.
pub fn segment(name: &str) -> String {
    if crate::parse::is_identifier(name) { name.to_string() } else { format!("\"{name}\"") }
}

/// A robot link or joint name `robot.name` (as frames and joints are named) as it must be
/// written: `hand."link_3.0"`.
pub fn member_path(full: &str) -> String {
    match full.split_once('.') {
        Some((robot, name)) => format!("{robot}.{}", segment(name)),
        None => full.to_string(),
    }
}

/// A parsed file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct File {
    pub items: Vec<Item>,
    #[serde(skip)]
    pub span: Span,
}

impl File {
    /// The tree as JSON without spans: the `--emit ast` dump and the formatter's round-trip key.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// A top-level item.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Item {
    pub kind: ItemKind,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ItemKind {
    Import(Import),
    Options(Vec<OptionEntry>),
    Robot(Robot),
    Frame(FrameDecl),
    Object(ObjectDecl),
    Macro(MacroDef),
    Event(EventDecl),
    Skeleton(Block),
    Scenario(Scenario),
    Let(Let),
}

/// `import std.push` or `import "lib/common.seq"`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Import {
    Module(Path),
    File(StrLit),
}

/// A string literal (no escapes; used for file paths).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrLit {
    pub value: String,
    #[serde(skip)]
    pub span: Span,
}

/// `key = value` in an `options { }` block.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptionEntry {
    pub key: Ident,
    pub value: Expr,
    #[serde(skip)]
    pub span: Span,
}

/// `robot panda = urdf("std/robots/panda.urdf") at (0, 0, 0) home (...)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robot {
    pub name: Ident,
    pub model: Call,
    pub clauses: Vec<Clause>,
}

/// `frame tip on stick at (0, 0, 0.25) shape sphere(0.01)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameDecl {
    pub name: Ident,
    pub parent: Path,
    pub clauses: Vec<Clause>,
}

/// `object red shape box(0.06, 0.06, 0.06) at (0.55, 0, 0.03)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectDecl {
    pub name: Ident,
    pub clauses: Vec<Clause>,
}

/// A keyword-led clause of a robot, frame or object declaration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Clause {
    pub kind: ClauseKind,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ClauseKind {
    /// `at POSITION [rpy(..) | quat(..) | axis_angle(..)]`
    At { position: Expr, rotation: Option<Call> },
    /// `shape box(..)`
    Shape(Call),
    /// `home (q1, q2, ...)`
    Home(Vec<Expr>),
    /// `limits [lo, hi]`
    Limits(Expr, Expr),
    /// `max_acceleration (a1, a2, ...)` or `max_acceleration (a)` for every joint
    MaxAcceleration(Vec<Expr>),
}

/// `macro push(tool: frame, standoff = 0.03) { ... }`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MacroDef {
    pub name: Ident,
    pub params: Vec<Param>,
    pub body: Block,
}

/// `event beep(source: frame)`: a host-defined event kind and the frames it names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventDecl {
    pub name: Ident,
    pub params: Vec<Param>,
}

/// A macro parameter: a type, a default, or both.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Param {
    pub name: Ident,
    pub ty: Option<Ident>,
    pub default: Option<Expr>,
    #[serde(skip)]
    pub span: Span,
}

/// `{ stmt* }` of a skeleton, macro or repeat.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Block {
    pub stmts: Vec<Stmt>,
    #[serde(skip)]
    pub span: Span,
}

/// A statement of a skeleton or macro body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stmt {
    pub kind: StmtKind,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum StmtKind {
    Dof(DofDecl),
    Let(Let),
    /// Running constraints that hold during every later phase of the same block.
    Running(Vec<Constraint>),
    /// `running clear(..)` or `running no_self_collision(..)`, likewise.
    Clearance(Clearance),
    Phase(Phase),
    /// `repeat { }` repeats forever; `repeat N { }` N times.
    Repeat {
        count: Option<Number>,
        body: Block,
    },
    Call(MacroCall),
}

/// `dof place: vec2 in [(-1, -1), (1, 1)] = (0.5, 0)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DofDecl {
    pub name: Ident,
    pub ty: Ident,
    pub bounds: Option<(Expr, Expr)>,
    pub init: Option<Expr>,
}

/// `let name = expr`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Let {
    pub name: Ident,
    pub value: Expr,
}

/// `phase name { ... }`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    pub name: Ident,
    pub body: Vec<PhaseStmt>,
    /// The span of `{ ... }`.
    #[serde(skip)]
    pub body_span: Span,
}

/// A statement inside a phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseStmt {
    pub kind: PhaseStmtKind,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum PhaseStmtKind {
    Waypoint(Vec<Constraint>),
    Running(Vec<Constraint>),
    Clearance(Clearance),
    Minimize(Cost),
    Mode(Mode),
    Emit(Emit),
    Restart(Path),
    Let(Let),
}

/// `running [label:] clear(robot, frame, margin: m)` or `running [label:]
/// no_self_collision(robot, ...)`: a built-in family of running constraints on every collision
/// link of a robot, which the compiler expands.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Clearance {
    pub label: Option<Ident>,
    pub call: Call,
    #[serde(skip)]
    pub span: Span,
}

/// `[label:] lhs OP rhs [scale s] [tol t]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Constraint {
    pub label: Option<Ident>,
    pub lhs: Expr,
    pub op: CmpOp,
    pub rhs: Expr,
    pub options: Vec<ConstraintOpt>,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum CmpOp {
    Eq,
    Le,
    Ge,
}

impl CmpOp {
    /// The operator as written.
    pub fn as_str(self) -> &'static str {
        match self {
            CmpOp::Eq => "==",
            CmpOp::Le => "<=",
            CmpOp::Ge => ">=",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ConstraintOpt {
    Scale(Expr),
    Tol(Expr),
}

/// `minimize [label:] expr [weight w]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cost {
    pub label: Option<Ident>,
    pub expr: Expr,
    pub weight: Option<Expr>,
}

/// `mode OBJECT attached to FRAME | slides [on SURFACE] | released`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mode {
    pub object: Path,
    pub kind: ModeKind,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ModeKind {
    AttachedTo(Path),
    Slides { on: Option<Path> },
    Released,
}

/// `emit close(hand)`: an event the host acts on when the phase's waypoint is reached.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Emit {
    pub name: Ident,
    pub args: Vec<Path>,
}

/// `[label:] name(args)` in a skeleton or macro body.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MacroCall {
    pub label: Option<Ident>,
    pub name: Ident,
    pub args: Vec<Arg>,
}

/// A call argument, positional or `name: value`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Arg {
    pub name: Option<Ident>,
    pub value: Expr,
    #[serde(skip)]
    pub span: Span,
}

/// `scenario name { at 2.0 move(green, to: (0.7, 0.2, 0.03)) ... }`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    pub name: Ident,
    pub events: Vec<ScenarioEvent>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioEvent {
    pub trigger: Trigger,
    pub action: Call,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Trigger {
    /// `at TIME`: simulated time in seconds.
    At(Expr),
    /// `when enter PHASE [after DELAY]`.
    Enter { phase: Path, after: Option<Expr> },
}

/// A number literal: its value and its text as written.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Number {
    pub value: f64,
    pub text: String,
    #[serde(skip)]
    pub span: Span,
}

/// `name(args)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Call {
    pub func: Ident,
    pub args: Vec<Arg>,
    #[serde(skip)]
    pub span: Span,
}

/// An expression.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Expr {
    pub kind: ExprKind,
    #[serde(skip)]
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum ExprKind {
    Number(Number),
    Str(StrLit),
    Path(Path),
    Call(Call),
    /// `(a, b)` or `(a, b, c)`.
    Tuple(Vec<Expr>),
    Paren(Box<Expr>),
    Neg(Box<Expr>),
    Binary {
        op: BinOp,
        lhs: Box<Expr>,
        rhs: Box<Expr>,
    },
    /// `expr.field` after a call or parenthesis (`pos(tip).z`); `a.b` is a [`Path`].
    Member {
        base: Box<Expr>,
        field: Ident,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinOp {
    /// The operator as written.
    pub fn as_str(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
        }
    }

    /// Binding strength: `*` and `/` bind tighter than `+` and `-`.
    pub fn precedence(self) -> u8 {
        match self {
            BinOp::Add | BinOp::Sub => 1,
            BinOp::Mul | BinOp::Div => 2,
        }
    }
}
