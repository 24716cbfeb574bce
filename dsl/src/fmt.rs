//! The canonical layout of a `.seq` file: `secmpc fmt`.
//!
//! One statement per line, two-space indentation, spaces around binary operators and after
//! commas, constraint lists of more than one entry as blocks. Comments are kept: a comment on a
//! line of its own stays on a line of its own before the next statement; a comment after code
//! stays at the end of that line. Blank lines between statements are kept (collapsed to one).
//! The output parses to the same tree (see [`crate::ast::File::to_json`]) and is a fixed point.

use crate::ast::*;

const INDENT: &str = "  ";

/// Why [`format_source`] gives no text.
#[derive(Debug, Clone, PartialEq)]
pub enum FormatError {
    /// The text does not parse.
    Syntax(Vec<crate::Diagnostic>),
    /// The formatted text would not parse to the same tree (a formatter bug).
    ChangesMeaning,
}

/// Parses and formats source text, checking that the result means the same (parses to the
/// same tree): what `secmpc fmt` writes and an editor applies.
///
/// # Errors
/// The syntax errors of a text that does not parse, or a formatting that changes the meaning.
pub fn format_source(file: crate::FileId, text: &str) -> Result<String, FormatError> {
    let tree = crate::parse::parse(file, text).map_err(FormatError::Syntax)?;
    let formatted = format(&tree, text);
    let same = crate::parse::parse(file, &formatted).is_ok_and(|t| t.to_json() == tree.to_json());
    if same { Ok(formatted) } else { Err(FormatError::ChangesMeaning) }
}

/// Formats a parsed file; `text` is the source it was parsed from (for comments and blank lines).
pub fn format(file: &File, text: &str) -> String {
    let mut p = Printer { out: String::new(), depth: 0, text, comments: scan_comments(text), next: 0, last_end: 0 };
    let mut prev_block = false;
    for (i, item) in file.items.iter().enumerate() {
        let is_block = matches!(
            item.kind,
            ItemKind::Macro(_) | ItemKind::Skeleton(_) | ItemKind::Scenario(_) | ItemKind::Options(_)
        );
        let force_blank = i > 0 && (is_block || prev_block);
        p.before(item.span.start as usize, force_blank);
        p.item(item);
        p.after(item.span.end as usize);
        prev_block = is_block;
    }
    p.before(text.len(), false);
    let mut out = p.out;
    while out.ends_with("\n\n") {
        out.pop();
    }
    if !out.is_empty() && !out.ends_with('\n') {
        out.push('\n');
    }
    out
}

/// A comment in the source.
#[derive(Debug)]
struct Comment {
    start: usize,
    end: usize,
    /// Nothing but whitespace before it on its line.
    own_line: bool,
}

/// Finds every comment outside string literals.
fn scan_comments(text: &str) -> Vec<Comment> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' && b[i] != b'\n' {
                    i += 1;
                }
                i += 1;
            }
            b'/' if matches!(b.get(i + 1), Some(b'/') | Some(b'*')) => {
                let start = i;
                if b[i + 1] == b'/' {
                    while i < b.len() && b[i] != b'\n' {
                        i += 1;
                    }
                } else {
                    i += 2;
                    while i < b.len() && !(b[i] == b'*' && b.get(i + 1) == Some(&b'/')) {
                        i += 1;
                    }
                    i = (i + 2).min(b.len());
                }
                let line_start = text[..start].rfind('\n').map_or(0, |n| n + 1);
                let own_line = text[line_start..start].trim().is_empty();
                out.push(Comment { start, end: i, own_line });
            }
            _ => i += 1,
        }
    }
    out
}

struct Printer<'a> {
    out: String,
    depth: usize,
    text: &'a str,
    comments: Vec<Comment>,
    /// Index of the first comment not yet printed.
    next: usize,
    /// Source offset of the end of the last thing printed (node or comment).
    last_end: usize,
}

impl Printer<'_> {
    /// Prints the comments before source offset `start` and the blank line the source had.
    fn before(&mut self, start: usize, force_blank: bool) {
        let has_comments = self.comments.get(self.next).is_some_and(|c| c.start < start);
        if force_blank && has_comments {
            // The leading comments belong to the node: the blank line goes above them.
            self.blank();
        }
        self.flush_comments(start);
        if (force_blank && !has_comments) || self.blank_between(self.last_end, start) {
            self.blank();
        }
    }

    /// Prints the comments before source offset `start`.
    fn flush_comments(&mut self, start: usize) {
        while self.next < self.comments.len() && self.comments[self.next].start < start {
            let c = &self.comments[self.next];
            let (cs, ce, own) = (c.start, c.end, c.own_line);
            let body = self.text[cs..ce].trim_end().to_string();
            if own || self.out.is_empty() {
                if self.blank_between(self.last_end, cs) {
                    self.blank();
                }
                self.line(&body);
            } else {
                self.append_to_last_line(&body);
            }
            self.last_end = ce;
            self.next += 1;
        }
    }

    /// Records the end of a printed node and attaches a comment that follows on the same line.
    fn after(&mut self, end: usize) {
        self.last_end = self.last_end.max(end);
        if let Some(c) = self.comments.get(self.next)
            && c.start >= end
            && !self.text[end..c.start].contains('\n')
        {
            let (cs, ce) = (c.start, c.end);
            let body = self.text[cs..ce].trim_end().to_string();
            self.append_to_last_line(&body);
            self.last_end = ce;
            self.next += 1;
        }
    }

    fn blank_between(&self, a: usize, b: usize) -> bool {
        !self.out.is_empty() && a < b && self.text[a..b].matches('\n').count() >= 2
    }

    fn blank(&mut self) {
        if !self.out.is_empty() && !self.out.ends_with("\n\n") && !self.out.ends_with("{\n") {
            self.out.push('\n');
        }
    }

    fn line(&mut self, s: &str) {
        for (i, l) in s.lines().enumerate() {
            if i == 0 || !l.trim().is_empty() {
                for _ in 0..self.depth {
                    self.out.push_str(INDENT);
                }
            }
            self.out.push_str(if i == 0 { l } else { l.trim_start() });
            self.out.push('\n');
        }
    }

    fn append_to_last_line(&mut self, comment: &str) {
        if self.out.ends_with('\n') {
            self.out.pop();
        }
        self.out.push_str("  ");
        self.out.push_str(comment);
        self.out.push('\n');
    }

    /// Opens `head {`, runs `body` one level deeper, and closes with `}` (comments before
    /// `end` are printed inside). An empty body prints `head {}`.
    fn block(&mut self, head: &str, end: usize, empty: bool, body: impl FnOnce(&mut Self)) {
        let has_comments = self.comments.get(self.next).is_some_and(|c| c.start < end);
        if empty && !has_comments {
            self.line(&format!("{head} {{}}"));
            return;
        }
        self.line(&format!("{head} {{"));
        self.depth += 1;
        body(self);
        self.flush_comments(end.saturating_sub(1));
        self.depth -= 1;
        self.line("}");
    }

    fn item(&mut self, item: &Item) {
        let end = item.span.end as usize;
        match &item.kind {
            ItemKind::Import(Import::Module(p)) => self.line(&format!("import {}", p.dotted())),
            ItemKind::Import(Import::File(s)) => self.line(&format!("import \"{}\"", s.value)),
            ItemKind::Options(entries) => self.block("options", end, entries.is_empty(), |p| {
                for e in entries {
                    p.before(e.span.start as usize, false);
                    p.line(&format!("{} = {}", e.key.name, expr(&e.value)));
                    p.after(e.span.end as usize);
                }
            }),
            ItemKind::Robot(r) => {
                self.line(&format!("robot {} = {}{}", r.name.name, call(&r.model), clauses(&r.clauses)))
            }
            ItemKind::Frame(f) => {
                self.line(&format!("frame {} on {}{}", f.name.name, f.parent.written(), clauses(&f.clauses)));
            }
            ItemKind::Object(o) => self.line(&format!("object {}{}", o.name.name, clauses(&o.clauses))),
            ItemKind::Event(e) => {
                let params: Vec<String> = e.params.iter().map(param).collect();
                self.line(&format!("event {}({})", e.name.name, params.join(", ")));
            }
            ItemKind::Macro(m) => {
                let params: Vec<String> = m.params.iter().map(param).collect();
                let head = format!("macro {}({})", m.name.name, params.join(", "));
                self.stmts_block(&head, &m.body);
            }
            ItemKind::Skeleton(b) => self.stmts_block("skeleton", b),
            ItemKind::Scenario(s) => {
                self.block(&format!("scenario {}", s.name.name), end, s.events.is_empty(), |p| {
                    for ev in &s.events {
                        p.before(ev.span.start as usize, false);
                        let trigger = match &ev.trigger {
                            Trigger::At(t) => format!("at {}", expr(t)),
                            Trigger::Enter { phase, after: None } => format!("when enter {}", phase.dotted()),
                            Trigger::Enter { phase, after: Some(d) } => {
                                format!("when enter {} after {}", phase.dotted(), expr(d))
                            }
                        };
                        p.line(&format!("{trigger} {}", call(&ev.action)));
                        p.after(ev.span.end as usize);
                    }
                });
            }
            ItemKind::Let(l) => self.line(&let_decl(l)),
        }
    }

    fn stmts_block(&mut self, head: &str, b: &Block) {
        self.block(head, b.span.end as usize, b.stmts.is_empty(), |p| {
            for s in &b.stmts {
                p.before(s.span.start as usize, false);
                p.stmt(s);
                p.after(s.span.end as usize);
            }
        });
    }

    fn stmt(&mut self, s: &Stmt) {
        match &s.kind {
            StmtKind::Dof(d) => {
                let mut t = format!("dof {}: {}", d.name.name, d.ty.name);
                if let Some((lo, hi)) = &d.bounds {
                    t.push_str(&format!(" in [{}, {}]", expr(lo), expr(hi)));
                }
                if let Some(init) = &d.init {
                    t.push_str(&format!(" = {}", expr(init)));
                }
                self.line(&t);
            }
            StmtKind::Let(l) => self.line(&let_decl(l)),
            StmtKind::Running(cs) => self.constraints("running", cs, s.span.end as usize),
            StmtKind::Clearance(c) => self.line(&clearance(c)),
            StmtKind::Phase(ph) => {
                let end = ph.body_span.end as usize;
                self.block(&format!("phase {}", ph.name.name), end, ph.body.is_empty(), |p| {
                    for st in &ph.body {
                        p.before(st.span.start as usize, false);
                        p.phase_stmt(st);
                        p.after(st.span.end as usize);
                    }
                });
            }
            StmtKind::Repeat { count, body } => {
                let head = match count {
                    Some(n) => format!("repeat {}", n.text),
                    None => "repeat".to_string(),
                };
                self.stmts_block(&head, body);
            }
            StmtKind::Call(c) => {
                let label = c.label.as_ref().map(|l| format!("{}: ", l.name)).unwrap_or_default();
                self.line(&format!("{label}{}({})", c.name.name, args(&c.args)));
            }
        }
    }

    fn phase_stmt(&mut self, s: &PhaseStmt) {
        let end = s.span.end as usize;
        match &s.kind {
            PhaseStmtKind::Waypoint(cs) => self.constraints("waypoint", cs, end),
            PhaseStmtKind::Running(cs) => self.constraints("running", cs, end),
            PhaseStmtKind::Clearance(c) => self.line(&clearance(c)),
            PhaseStmtKind::Minimize(c) => {
                let label = c.label.as_ref().map(|l| format!("{}: ", l.name)).unwrap_or_default();
                let weight = c.weight.as_ref().map(|w| format!(" weight {}", expr(w))).unwrap_or_default();
                self.line(&format!("minimize {label}{}{weight}", expr(&c.expr)));
            }
            PhaseStmtKind::Mode(m) => {
                let kind = match &m.kind {
                    ModeKind::AttachedTo(f) => format!("attached to {}", f.written()),
                    ModeKind::Slides { on: Some(s) } => format!("slides on {}", s.written()),
                    ModeKind::Slides { on: None } => "slides".to_string(),
                    ModeKind::Released => "released".to_string(),
                };
                self.line(&format!("mode {} {kind}", m.object.written()));
            }
            PhaseStmtKind::Emit(e) => {
                if e.args.is_empty() {
                    self.line(&format!("emit {}", e.name.name));
                } else {
                    let a: Vec<String> = e.args.iter().map(Path::written).collect();
                    self.line(&format!("emit {}({})", e.name.name, a.join(", ")));
                }
            }
            PhaseStmtKind::Restart(p) => self.line(&format!("restart {}", p.dotted())),
            PhaseStmtKind::Let(l) => self.line(&let_decl(l)),
        }
    }

    fn constraints(&mut self, kw: &str, cs: &[Constraint], end: usize) {
        match cs {
            [one] if !self.comments_within(one.span.end as usize, end) => {
                self.line(&format!("{kw} {}", constraint(one)));
            }
            _ => self.block(kw, end, cs.is_empty(), |p| {
                for c in cs {
                    p.before(c.span.start as usize, false);
                    p.line(&constraint(c));
                    p.after(c.span.end as usize);
                }
            }),
        }
    }

    /// Whether an own-line comment lies in `a..b` (then a block form keeps it inside).
    fn comments_within(&self, a: usize, b: usize) -> bool {
        self.comments[self.next..].iter().any(|c| c.start >= a && c.start < b && c.own_line)
    }
}

fn clauses(cs: &[Clause]) -> String {
    let mut s = String::new();
    for c in cs {
        s.push(' ');
        match &c.kind {
            ClauseKind::At { position, rotation } => {
                s.push_str(&format!("at {}", expr(position)));
                if let Some(r) = rotation {
                    s.push(' ');
                    s.push_str(&call(r));
                }
            }
            ClauseKind::Shape(sh) => s.push_str(&format!("shape {}", call(sh))),
            ClauseKind::Home(v) => {
                let items: Vec<String> = v.iter().map(expr).collect();
                s.push_str(&format!("home ({})", items.join(", ")));
            }
            ClauseKind::MaxAcceleration(v) => {
                let items: Vec<String> = v.iter().map(expr).collect();
                s.push_str(&format!("max_acceleration ({})", items.join(", ")));
            }
            ClauseKind::Limits(lo, hi) => s.push_str(&format!("limits [{}, {}]", expr(lo), expr(hi))),
        }
    }
    s
}

fn param(p: &Param) -> String {
    let mut s = p.name.name.clone();
    if let Some(t) = &p.ty {
        s.push_str(&format!(": {}", t.name));
    }
    if let Some(d) = &p.default {
        s.push_str(&format!(" = {}", expr(d)));
    }
    s
}

fn let_decl(l: &Let) -> String {
    format!("let {} = {}", l.name.name, expr(&l.value))
}

fn clearance(c: &Clearance) -> String {
    let label = c.label.as_ref().map(|l| format!("{}: ", l.name)).unwrap_or_default();
    format!("running {label}{}", call(&c.call))
}

fn constraint(c: &Constraint) -> String {
    let mut s = String::new();
    if let Some(l) = &c.label {
        s.push_str(&format!("{}: ", l.name));
    }
    s.push_str(&format!("{} {} {}", expr(&c.lhs), c.op.as_str(), expr(&c.rhs)));
    for o in &c.options {
        match o {
            ConstraintOpt::Scale(e) => s.push_str(&format!(" scale {}", expr(e))),
            ConstraintOpt::Tol(e) => s.push_str(&format!(" tol {}", expr(e))),
        }
    }
    s
}

fn call(c: &Call) -> String {
    format!("{}({})", c.func.name, args(&c.args))
}

fn args(a: &[Arg]) -> String {
    let items: Vec<String> = a
        .iter()
        .map(|a| match &a.name {
            Some(n) => format!("{}: {}", n.name, expr(&a.value)),
            None => expr(&a.value),
        })
        .collect();
    items.join(", ")
}

/// An expression on one line. Parentheses are printed where the tree has them; the tree of a
/// parsed file already encodes precedence, so no others are needed.
pub fn expr(e: &Expr) -> String {
    match &e.kind {
        ExprKind::Number(n) => n.text.clone(),
        ExprKind::Str(s) => format!("\"{}\"", s.value),
        ExprKind::Path(p) => p.written(),
        ExprKind::Call(c) => call(c),
        ExprKind::Tuple(items) => {
            let v: Vec<String> = items.iter().map(expr).collect();
            format!("({})", v.join(", "))
        }
        ExprKind::Paren(inner) => format!("({})", expr(inner)),
        ExprKind::Neg(inner) => format!("-{}", expr(inner)),
        ExprKind::Binary { op, lhs, rhs } => {
            // A right operand of equal precedence was parenthesised in the source (the parser
            // folds left), so it is a Paren node; a lower-precedence operand likewise.
            format!("{} {} {}", expr(lhs), op.as_str(), expr(rhs))
        }
        ExprKind::Member { base, field } => format!("{}.{}", expr(base), field.name),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parse::parse;
    use crate::span::FileId;

    fn fmt(src: &str) -> String {
        match parse(FileId(0), src) {
            Ok(f) => format(&f, src),
            Err(d) => panic!("{d:?}"),
        }
    }

    #[test]
    fn canonical_layout_and_fixed_point() {
        let src = "robot bot=point(2)   home(0,0)\n\n\n// the skeleton\nskeleton{phase a{waypoint pos(bot.body)==(1,0,0) tol 0.01 // close\nrunning{x<=1\ny>=2}}}\n";
        let once = fmt(src);
        assert_eq!(
            once,
            "robot bot = point(2) home (0, 0)\n\n// the skeleton\nskeleton {\n  phase a {\n    waypoint pos(bot.body) == (1, 0, 0) tol 0.01  // close\n    running {\n      x <= 1\n      y >= 2\n    }\n  }\n}\n"
        );
        assert_eq!(fmt(&once), once);
    }

    #[test]
    fn comments_inside_blocks_survive() {
        let src = "skeleton {\n  // first\n  phase a {\n    waypoint x == 1\n    // trailing in phase\n  }\n  /* block */\n}\n";
        let once = fmt(src);
        assert!(
            once.contains("// first") && once.contains("// trailing in phase") && once.contains("/* block */"),
            "{once}"
        );
        assert_eq!(fmt(&once), once);
    }

    #[test]
    fn a_blank_line_before_a_comment_is_kept() {
        let src = "let a = 1\n\n// c\nlet b = 2\n";
        assert_eq!(fmt(src), src);
    }

    #[test]
    fn negation_of_a_sum_keeps_its_parentheses() {
        assert_eq!(fmt("let x = -(a + b) * 2"), "let x = -(a + b) * 2\n");
        assert_eq!(fmt("let x = a - (b - c)"), "let x = a - (b - c)\n");
    }
}
