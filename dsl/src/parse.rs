//! Text → [`ast::File`]: the pest parser, its error conversion, and the tree builder.
//!
//! Before pest runs, a linear pre-scan rejects bracket nesting deeper than [`MAX_NESTING`], so
//! no input can overflow the stack; the builder bounds expression depth by [`MAX_EXPR_DEPTH`]
//! for the same reason (long operator chains make deep trees).

use pest::Parser as _;
use pest::iterators::Pair;

use crate::ast::*;
use crate::diag::Diagnostic;
use crate::span::{FileId, Span};

#[derive(pest_derive::Parser)]
#[grammar = "grammar.pest"]
struct SeqParser;

/// The deepest bracket nesting accepted (`(`, `[`, `{` together).
pub const MAX_NESTING: usize = 64;
/// The deepest expression tree accepted (operators in one chain count too).
pub const MAX_EXPR_DEPTH: usize = 200;

/// Parses one file; the tree is returned only when there are no problems.
///
/// # Errors
/// Every problem [`parse_recovering`] found, as diagnostics.
pub fn parse(file: FileId, text: &str) -> Result<File, Vec<Diagnostic>> {
    let (tree, diags) = parse_recovering(file, text);
    if diags.is_empty() { Ok(tree) } else { Err(diags) }
}

/// Parses bytes that may not be UTF-8; invalid UTF-8 is a diagnostic at the first bad byte.
///
/// # Errors
/// As [`parse`], plus invalid UTF-8.
/// Whether `name` can be written as it is in a path: an identifier that is not a keyword.
/// Other link and joint names are written in quotes (`hand."link_3.0"`).
pub fn is_identifier(name: &str) -> bool {
    SeqParser::parse(Rule::ident, name).is_ok_and(|p| p.as_str().len() == name.len())
}

pub fn parse_bytes(file: FileId, bytes: &[u8]) -> Result<File, Vec<Diagnostic>> {
    let (tree, diags) = parse_bytes_recovering(file, bytes);
    if diags.is_empty() { Ok(tree) } else { Err(diags) }
}

/// As [`parse_recovering`] for bytes; text that is not UTF-8 gives an empty tree.
pub fn parse_bytes_recovering(file: FileId, bytes: &[u8]) -> (File, Vec<Diagnostic>) {
    match std::str::from_utf8(bytes) {
        Ok(text) => parse_recovering(file, text),
        Err(e) => (empty_file(file), vec![utf8_error(file, &e)]),
    }
}

/// The most items [`parse_recovering`] skips before it gives up on the rest of a file.
pub const MAX_SKIPPED_ITEMS: usize = 50;

/// Parses one file, recovering per top-level item: the tree of every item that parses, and a
/// diagnostic for each that does not.
///
/// Pest stops at the first syntax error. The item it was in — from the last line at or before
/// the error that starts with a top-level keyword (in column 0, as the formatter writes
/// items) and follows complete items, to the next such line — is then blanked out (its bytes
/// become spaces, so every span keeps its offset) and the text parsed again, at most
/// [`MAX_SKIPPED_ITEMS`] times. Literal
/// errors (numbers out of range, too deep expressions) are collected too.
pub fn parse_recovering(file: FileId, text: &str) -> (File, Vec<Diagnostic>) {
    if let Err(d) = check_nesting(file, text) {
        return (empty_file(file), vec![d]);
    }
    let starts = item_starts(text);
    let mut diags = Vec::new();
    let mut blanked: Option<Vec<u8>> = None;
    // Text before this offset is known to parse.
    let mut good = 0;
    for _ in 0..=MAX_SKIPPED_ITEMS {
        let current = blanked.as_deref().and_then(|b| std::str::from_utf8(b).ok()).unwrap_or(text);
        let e = match SeqParser::parse(Rule::file, current) {
            Ok(mut pairs) => {
                let Some(root) = pairs.next() else { break };
                let mut b = Builder { file, diags };
                let tree = b.file(root);
                return (tree, b.diags);
            }
            Err(e) => e,
        };
        diags.push(syntax_error(file, current, &e));
        let pos = error_pos(&e);
        // The broken item starts at the last item line before the error that follows
        // complete items (an unclosed item may run on into the next lines). Text that parses
        // up to one item line parses up to the earlier ones too, so bisection finds it with
        // a logarithmic number of parses.
        let candidates: Vec<usize> = starts.iter().copied().filter(|&s| s >= good && s <= pos).collect();
        let complete =
            candidates.partition_point(|&s| s == good || SeqParser::parse(Rule::file, &current[..s]).is_ok());
        let start = complete.checked_sub(1).map_or(good, |k| candidates[k]);
        let end = starts.iter().copied().find(|&n| n > start).unwrap_or(text.len());
        let bytes = blanked.get_or_insert_with(|| text.as_bytes().to_vec());
        if !blank(bytes, start, end) && !blank(bytes, start, text.len()) {
            break;
        }
        good = start;
    }
    (empty_file(file), diags)
}

/// An empty tree (nothing of the file could be read).
fn empty_file(file: FileId) -> File {
    File { items: Vec::new(), span: Span::new(file, 0, 0) }
}

/// The byte offsets of the lines that start with a top-level keyword in column 0.
fn item_starts(text: &str) -> Vec<usize> {
    const ITEM_KEYWORDS: [&str; 10] =
        ["import", "options", "robot", "frame", "object", "event", "macro", "skeleton", "scenario", "let"];
    let mut out = Vec::new();
    let mut line = 0;
    for l in text.split_inclusive('\n') {
        let word_len = l.bytes().take_while(|b| b.is_ascii_alphanumeric() || *b == b'_').count();
        if ITEM_KEYWORDS.contains(&&l[..word_len]) {
            out.push(line);
        }
        line += l.len();
    }
    out
}

/// Replaces `bytes[start..end]` (whole lines, so character boundaries) by spaces, keeping
/// line breaks; whether anything but the grammar's whitespace was there.
fn blank(bytes: &mut [u8], start: usize, end: usize) -> bool {
    let mut changed = false;
    for b in bytes.get_mut(start..end).unwrap_or_default() {
        if !matches!(*b, b' ' | b'\t' | b'\r' | b'\n') {
            *b = b' ';
            changed = true;
        }
    }
    changed
}

/// Where pest reports an error.
fn error_pos(e: &pest::error::Error<Rule>) -> usize {
    match e.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((s, _)) => s,
    }
}

/// The diagnostic for bytes that are not UTF-8.
pub fn utf8_error(file: FileId, e: &std::str::Utf8Error) -> Diagnostic {
    let at = e.valid_up_to();
    Diagnostic::error(
        "invalid-utf8",
        "file is not valid UTF-8",
        Span::new(file, at, at),
        "invalid byte sequence starts here",
    )
    .with_help(".seq files must be UTF-8 text")
}

/// Rejects bracket nesting deeper than [`MAX_NESTING`] (outside strings and comments).
fn check_nesting(file: FileId, text: &str) -> Result<(), Diagnostic> {
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i < bytes.len() && !(bytes[i] == b'*' && bytes.get(i + 1) == Some(&b'/')) {
                    i += 1;
                }
                i += 1;
            }
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Err(Diagnostic::error(
                        "too-deep",
                        format!("brackets nested deeper than {MAX_NESTING} levels"),
                        Span::new(file, i, i + 1),
                        "too deep here",
                    )
                    .with_help("flatten the expression with `let` bindings"));
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

/// Converts a pest error: "expected `}` or a statement, found `waypont`".
fn syntax_error(file: FileId, text: &str, e: &pest::error::Error<Rule>) -> Diagnostic {
    let pos = error_pos(e);
    let (found, found_len) = token_at(text, pos);
    let mut expected: Vec<&'static str> = match &e.variant {
        pest::error::ErrorVariant::ParsingError { positives, .. } => {
            positives.iter().filter_map(|r| describe(*r)).collect()
        }
        pest::error::ErrorVariant::CustomError { .. } => Vec::new(),
    };
    expected.sort_unstable();
    expected.dedup();
    let expected_text = match expected.as_slice() {
        [] => "something else".to_string(),
        [one] => (*one).to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    };
    let message = format!("expected {expected_text}, found {found}");
    let mut d = Diagnostic::error(
        "syntax",
        message,
        Span::new(file, pos, pos + found_len),
        format!("expected {expected_text}"),
    );
    if let Some(help) = syntax_hint(&expected, text, pos) {
        d = d.with_help(help);
    }
    d
}

/// A hint for common slips.
fn syntax_hint(expected: &[&str], text: &str, pos: usize) -> Option<String> {
    let rest = &text[pos.min(text.len())..];
    if rest.starts_with('=') && !rest.starts_with("==") && expected.contains(&"a comparison (`==`, `<=`, `>=`)") {
        return Some("constraints compare with `==`; `=` only binds names".to_string());
    }
    let word: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
    if KEYWORDS.contains(&word.as_str()) && expected.contains(&"a name") {
        return Some(format!("`{word}` is a keyword and cannot be used as a name"));
    }
    // `hand.link_11.0_tip`: a dotted run that stopped inside a link name.
    if expected.contains(&"a name in quotes") && text[..pos.min(text.len())].ends_with('.') {
        let in_run = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '.';
        let before = &text[..pos];
        let start = before.char_indices().rev().find(|(_, c)| !in_run(*c)).map_or(0, |(i, c)| i + c.len_utf8());
        let end = pos + rest.find(|c: char| !in_run(c)).unwrap_or(rest.len());
        if let Some((robot, name)) = text[start..end].split_once('.') {
            return Some(format!("a name that is no identifier is written in quotes: `{robot}.\"{name}\"`"));
        }
    }
    None
}

/// Words reserved by the grammar (kept in sync with `keyword` in grammar.pest; a test checks).
pub const KEYWORDS: &[&str] = &[
    "import",
    "options",
    "robot",
    "frame",
    "macro",
    "skeleton",
    "scenario",
    "dof",
    "let",
    "phase",
    "waypoint",
    "running",
    "minimize",
    "mode",
    "attached",
    "slides",
    "released",
    "emit",
    "restart",
    "repeat",
    "at",
    "on",
    "to",
    "in",
    "shape",
    "home",
    "limits",
    "max_acceleration",
    "scale",
    "tol",
    "weight",
    "when",
    "enter",
    "after",
];

/// What the user wrote at `pos`: a quoted word or character, or "end of file".
fn token_at(text: &str, pos: usize) -> (String, usize) {
    let rest = text.get(pos..).unwrap_or("");
    let Some(c) = rest.chars().next() else {
        return ("end of file".to_string(), 0);
    };
    if c.is_ascii_alphanumeric() || c == '_' {
        let word: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '.').collect();
        let len = word.len();
        (format!("`{word}`"), len)
    } else if c.is_whitespace() || c.is_control() {
        (format!("{:?}", c), c.len_utf8())
    } else {
        (format!("`{c}`"), c.len_utf8())
    }
}

/// How an expected rule is named in an error message (`None`: not worth naming).
fn describe(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::EOI => "end of file",
        Rule::ident | Rule::label | Rule::arg_name => "a name",
        Rule::number => "a number",
        Rule::string | Rule::string_body => "a string",
        Rule::path | Rule::module_path | Rule::phase_ref | Rule::phase_seg => "a name",
        Rule::quoted_name | Rule::quoted_body => "a name in quotes",
        Rule::expr
        | Rule::sum
        | Rule::product
        | Rule::unary
        | Rule::postfix
        | Rule::call
        | Rule::tuple
        | Rule::paren
        | Rule::neg => "an expression",
        Rule::add_op | Rule::mul_op => "an operator",
        Rule::member => "`.`",
        Rule::cmp_op => "a comparison (`==`, `<=`, `>=`)",
        Rule::import | Rule::kw_import => "`import`",
        Rule::options | Rule::kw_options => "`options`",
        Rule::robot | Rule::kw_robot => "`robot`",
        Rule::frame_decl | Rule::kw_frame => "`frame`",
        Rule::object_decl | Rule::kw_object => "`object`",
        Rule::macro_def | Rule::kw_macro => "`macro`",
        Rule::event_decl | Rule::kw_event => "`event`",
        Rule::skeleton | Rule::kw_skeleton => "`skeleton`",
        Rule::scenario | Rule::kw_scenario => "`scenario`",
        Rule::dof_decl | Rule::kw_dof => "`dof`",
        Rule::let_decl | Rule::kw_let => "`let`",
        Rule::phase | Rule::kw_phase => "`phase`",
        Rule::waypoint_stmt | Rule::kw_waypoint => "`waypoint`",
        Rule::running_stmt | Rule::kw_running => "`running`",
        Rule::minimize_stmt | Rule::kw_minimize => "`minimize`",
        Rule::mode_stmt | Rule::kw_mode => "`mode`",
        Rule::mode_attached | Rule::kw_attached => "`attached to`",
        Rule::mode_slides | Rule::kw_slides => "`slides`",
        Rule::mode_released | Rule::kw_released => "`released`",
        Rule::emit_stmt | Rule::kw_emit => "`emit`",
        Rule::restart_stmt | Rule::kw_restart => "`restart`",
        Rule::repeat_block | Rule::kw_repeat => "`repeat`",
        Rule::macro_call => "a macro call",
        Rule::at_clause | Rule::kw_at | Rule::trigger_time => "`at`",
        Rule::on_clause | Rule::kw_on => "`on`",
        Rule::kw_to => "`to`",
        Rule::kw_in | Rule::dof_bounds => "`in`",
        Rule::shape_clause | Rule::kw_shape => "`shape`",
        Rule::home_clause | Rule::kw_home => "`home`",
        Rule::limits_clause | Rule::kw_limits => "`limits`",
        Rule::max_acceleration_clause | Rule::kw_max_acceleration => "`max_acceleration`",
        Rule::constraint_opt | Rule::kw_scale => "`scale`",
        Rule::kw_tol => "`tol`",
        Rule::kw_weight => "`weight`",
        Rule::trigger_enter | Rule::kw_when => "`when`",
        Rule::kw_enter => "`enter`",
        Rule::kw_after => "`after`",
        Rule::rotation => "a rotation (`rpy(..)`, `quat(..)`, `axis_angle(..)`)",
        Rule::lbrace => "`{`",
        Rule::rbrace => "`}`",
        Rule::lparen => "`(`",
        Rule::rparen => "`)`",
        Rule::lbracket => "`[`",
        Rule::rbracket => "`]`",
        Rule::comma => "`,`",
        Rule::colon => "`:`",
        Rule::assign => "`=`",
        Rule::dot => "`.`",
        Rule::constraint | Rule::constraint_block => "a constraint",
        Rule::type_name => "a type",
        Rule::param => "a parameter",
        Rule::arg => "an argument",
        Rule::scenario_event => "a scenario event",
        Rule::option_entry => "an option",
        _ => return None,
    })
}

/// Whether a pair is punctuation or a keyword the tree does not keep.
fn is_token(rule: Rule) -> bool {
    matches!(
        rule,
        Rule::lbrace
            | Rule::rbrace
            | Rule::lparen
            | Rule::rparen
            | Rule::lbracket
            | Rule::rbracket
            | Rule::comma
            | Rule::colon
            | Rule::assign
            | Rule::dot
            | Rule::EOI
            | Rule::kw_import
            | Rule::kw_options
            | Rule::kw_event
            | Rule::kw_robot
            | Rule::kw_frame
            | Rule::kw_object
            | Rule::kw_macro
            | Rule::kw_skeleton
            | Rule::kw_scenario
            | Rule::kw_dof
            | Rule::kw_let
            | Rule::kw_phase
            | Rule::kw_waypoint
            | Rule::kw_running
            | Rule::kw_minimize
            | Rule::kw_mode
            | Rule::kw_attached
            | Rule::kw_slides
            | Rule::kw_released
            | Rule::kw_emit
            | Rule::kw_restart
            | Rule::kw_repeat
            | Rule::kw_at
            | Rule::kw_on
            | Rule::kw_to
            | Rule::kw_in
            | Rule::kw_shape
            | Rule::kw_home
            | Rule::kw_limits
            | Rule::kw_max_acceleration
            | Rule::kw_scale
            | Rule::kw_tol
            | Rule::kw_weight
            | Rule::kw_when
            | Rule::kw_enter
            | Rule::kw_after
    )
}

/// The meaningful children of a pair.
fn kids(pair: Pair<'_, Rule>) -> impl Iterator<Item = Pair<'_, Rule>> {
    pair.into_inner().filter(|p| !is_token(p.as_rule()))
}

struct Builder {
    file: FileId,
    diags: Vec<Diagnostic>,
}

impl Builder {
    /// The span of a pair, ending at its last token: a rule that ends in a repetition may
    /// have swallowed the whitespace and comments that follow it.
    fn span(&self, pair: &Pair<'_, Rule>) -> Span {
        let s = pair.as_span();
        let end = if pair.as_rule() == Rule::string {
            s.end()
        } else {
            match pair.clone().into_inner().flatten().last() {
                Some(last) => last.as_span().end(),
                None => s.start() + pair.as_str().trim_end().len(),
            }
        };
        Span::new(self.file, s.start(), end)
    }

    fn file(&mut self, pair: Pair<'_, Rule>) -> File {
        let span = self.span(&pair);
        let items = kids(pair).map(|p| self.item(p)).collect();
        File { items, span }
    }

    fn item(&mut self, pair: Pair<'_, Rule>) -> Item {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::import => {
                let p = first(pair);
                match p.as_rule() {
                    Rule::string => ItemKind::Import(Import::File(self.string(p))),
                    _ => ItemKind::Import(Import::Module(self.path(p))),
                }
            }
            Rule::options => ItemKind::Options(
                kids(pair)
                    .map(|e| {
                        let span = self.span(&e);
                        let mut it = kids(e);
                        let key = self.ident(next(&mut it));
                        let value = self.expr(next(&mut it));
                        OptionEntry { key, value, span }
                    })
                    .collect(),
            ),
            Rule::robot => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let model = self.call(next(&mut it));
                let clauses = it.map(|c| self.clause(c)).collect();
                ItemKind::Robot(Robot { name, model, clauses })
            }
            Rule::frame_decl => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let parent = self.path(first(next(&mut it)));
                let clauses = it.map(|c| self.clause(c)).collect();
                ItemKind::Frame(FrameDecl { name, parent, clauses })
            }
            Rule::object_decl => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let clauses = it.map(|c| self.clause(c)).collect();
                ItemKind::Object(ObjectDecl { name, clauses })
            }
            Rule::event_decl => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let params = it.map(|p| self.param(p)).collect();
                ItemKind::Event(EventDecl { name, params })
            }
            Rule::macro_def => {
                let mut it = kids(pair).peekable();
                let name = self.ident(next(&mut it));
                let mut params = Vec::new();
                while it.peek().is_some_and(|p| p.as_rule() == Rule::param) {
                    params.push(self.param(next(&mut it)));
                }
                let body = self.block(next(&mut it));
                ItemKind::Macro(MacroDef { name, params, body })
            }
            Rule::skeleton => ItemKind::Skeleton(self.block(first(pair))),
            Rule::scenario => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let events = it.map(|e| self.scenario_event(e)).collect();
                ItemKind::Scenario(Scenario { name, events })
            }
            Rule::let_decl => ItemKind::Let(self.let_decl(pair)),
            _ => unreachable_rule(&pair),
        };
        Item { kind, span }
    }

    fn clause(&mut self, pair: Pair<'_, Rule>) -> Clause {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::at_clause => {
                let mut it = kids(pair);
                let position = self.expr(next(&mut it));
                let rotation = it.next().map(|r| self.call(first(r)));
                ClauseKind::At { position, rotation }
            }
            Rule::shape_clause => ClauseKind::Shape(self.call(first(pair))),
            Rule::home_clause => ClauseKind::Home(kids(pair).map(|e| self.expr(e)).collect()),
            Rule::max_acceleration_clause => ClauseKind::MaxAcceleration(kids(pair).map(|e| self.expr(e)).collect()),
            Rule::limits_clause => {
                let mut it = kids(pair);
                let lo = self.expr(next(&mut it));
                let hi = self.expr(next(&mut it));
                ClauseKind::Limits(lo, hi)
            }
            _ => unreachable_rule(&pair),
        };
        Clause { kind, span }
    }

    fn param(&mut self, pair: Pair<'_, Rule>) -> Param {
        let span = self.span(&pair);
        let mut it = kids(pair).peekable();
        let name = self.ident(next(&mut it));
        let ty = it.next_if(|p| p.as_rule() == Rule::type_name).map(|p| self.ident(p));
        let default = it.next().map(|p| self.expr(p));
        Param { name, ty, default, span }
    }

    fn block(&mut self, pair: Pair<'_, Rule>) -> Block {
        let span = self.span(&pair);
        let stmts = kids(pair).map(|s| self.stmt(s)).collect();
        Block { stmts, span }
    }

    fn stmt(&mut self, pair: Pair<'_, Rule>) -> Stmt {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::dof_decl => {
                let mut it = kids(pair).peekable();
                let name = self.ident(next(&mut it));
                let ty = self.ident(next(&mut it));
                let bounds = it.next_if(|p| p.as_rule() == Rule::dof_bounds).map(|b| {
                    let mut bi = kids(b);
                    let lo = self.expr(next(&mut bi));
                    let hi = self.expr(next(&mut bi));
                    (lo, hi)
                });
                let init = it.next().map(|p| self.expr(p));
                StmtKind::Dof(DofDecl { name, ty, bounds, init })
            }
            Rule::let_decl => StmtKind::Let(self.let_decl(pair)),
            Rule::running_stmt => match self.clearance(&pair) {
                Some(c) => StmtKind::Clearance(c),
                None => StmtKind::Running(self.constraints(pair)),
            },
            Rule::phase => StmtKind::Phase(self.phase(pair)),
            Rule::repeat_block => {
                let mut it = kids(pair).peekable();
                let count = it.next_if(|p| p.as_rule() == Rule::number).map(|p| self.number(p));
                let body = self.block(next(&mut it));
                StmtKind::Repeat { count, body }
            }
            Rule::macro_call => {
                let mut it = kids(pair).peekable();
                let first_name = self.ident(next(&mut it));
                let (label, name) = if it.peek().is_some_and(|p| p.as_rule() == Rule::ident) {
                    (Some(first_name), self.ident(next(&mut it)))
                } else {
                    (None, first_name)
                };
                let args = it.map(|a| self.arg(a)).collect();
                StmtKind::Call(MacroCall { label, name, args })
            }
            _ => unreachable_rule(&pair),
        };
        Stmt { kind, span }
    }

    fn let_decl(&mut self, pair: Pair<'_, Rule>) -> Let {
        let mut it = kids(pair);
        let name = self.ident(next(&mut it));
        let value = self.expr(next(&mut it));
        Let { name, value }
    }

    fn phase(&mut self, pair: Pair<'_, Rule>) -> Phase {
        let mut it = kids(pair);
        let name = self.ident(next(&mut it));
        let body_pair = next(&mut it);
        let body_span = self.span(&body_pair);
        let body = kids(body_pair).map(|s| self.phase_stmt(s)).collect();
        Phase { name, body, body_span }
    }

    fn phase_stmt(&mut self, pair: Pair<'_, Rule>) -> PhaseStmt {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::waypoint_stmt => PhaseStmtKind::Waypoint(self.constraints(pair)),
            Rule::running_stmt => match self.clearance(&pair) {
                Some(c) => PhaseStmtKind::Clearance(c),
                None => PhaseStmtKind::Running(self.constraints(pair)),
            },
            Rule::minimize_stmt => {
                let mut it = kids(pair).peekable();
                let label = it.next_if(|p| p.as_rule() == Rule::label).map(|l| self.ident(first(l)));
                let expr = self.expr(next(&mut it));
                let weight = it.next().map(|w| self.expr(w));
                PhaseStmtKind::Minimize(Cost { label, expr, weight })
            }
            Rule::mode_stmt => {
                let mut it = kids(pair);
                let object = self.path(next(&mut it));
                let k = next(&mut it);
                let kind = match k.as_rule() {
                    Rule::mode_attached => ModeKind::AttachedTo(self.path(first(k))),
                    Rule::mode_slides => ModeKind::Slides { on: kids(k).next().map(|p| self.path(p)) },
                    _ => ModeKind::Released,
                };
                PhaseStmtKind::Mode(Mode { object, kind })
            }
            Rule::emit_stmt => {
                let mut it = kids(pair);
                let name = self.ident(next(&mut it));
                let args = it.map(|p| self.path(p)).collect();
                PhaseStmtKind::Emit(Emit { name, args })
            }
            Rule::restart_stmt => PhaseStmtKind::Restart(self.path(first(pair))),
            Rule::let_decl => PhaseStmtKind::Let(self.let_decl(pair)),
            _ => unreachable_rule(&pair),
        };
        PhaseStmt { kind, span }
    }

    /// The clearance call of a `running` statement, if it is one.
    fn clearance(&mut self, pair: &Pair<'_, Rule>) -> Option<Clearance> {
        let inner = first(pair.clone());
        if inner.as_rule() != Rule::clearance {
            return None;
        }
        let span = self.span(&inner);
        let mut it = kids(inner).peekable();
        let label = it.next_if(|p| p.as_rule() == Rule::label).map(|l| self.ident(first(l)));
        let call = self.call(next(&mut it));
        Some(Clearance { label, call, span })
    }

    /// The constraints of a `waypoint`/`running` statement (single or block form).
    fn constraints(&mut self, pair: Pair<'_, Rule>) -> Vec<Constraint> {
        let inner = first(pair);
        match inner.as_rule() {
            Rule::constraint_block => kids(inner).map(|c| self.constraint(c)).collect(),
            _ => vec![self.constraint(inner)],
        }
    }

    fn constraint(&mut self, pair: Pair<'_, Rule>) -> Constraint {
        let span = self.span(&pair);
        let mut it = kids(pair).peekable();
        let label = it.next_if(|p| p.as_rule() == Rule::label).map(|l| self.ident(first(l)));
        let lhs = self.expr(next(&mut it));
        let op = match next(&mut it).as_str() {
            "==" => CmpOp::Eq,
            "<=" => CmpOp::Le,
            _ => CmpOp::Ge,
        };
        let rhs = self.expr(next(&mut it));
        let options = it
            .map(|o| {
                let is_scale = o.as_str().starts_with("scale");
                let e = self.expr(first(o));
                if is_scale { ConstraintOpt::Scale(e) } else { ConstraintOpt::Tol(e) }
            })
            .collect();
        Constraint { label, lhs, op, rhs, options, span }
    }

    fn scenario_event(&mut self, pair: Pair<'_, Rule>) -> ScenarioEvent {
        let span = self.span(&pair);
        let mut it = kids(pair);
        let t = next(&mut it);
        let trigger = match t.as_rule() {
            Rule::trigger_time => Trigger::At(self.expr(first(t))),
            _ => {
                let mut ti = kids(t);
                let phase = self.path(next(&mut ti));
                let after = ti.next().map(|e| self.expr(e));
                Trigger::Enter { phase, after }
            }
        };
        let action = self.call(next(&mut it));
        ScenarioEvent { trigger, action, span }
    }

    fn arg(&mut self, pair: Pair<'_, Rule>) -> Arg {
        let span = self.span(&pair);
        let mut it = kids(pair).peekable();
        let name = it.next_if(|p| p.as_rule() == Rule::arg_name).map(|p| self.ident(p));
        let value = self.expr(next(&mut it));
        Arg { name, value, span }
    }

    fn call(&mut self, pair: Pair<'_, Rule>) -> Call {
        let span = self.span(&pair);
        let mut it = kids(pair);
        let func = self.ident(next(&mut it));
        let args = it.map(|a| self.arg(a)).collect();
        Call { func, args, span }
    }

    fn ident(&mut self, pair: Pair<'_, Rule>) -> Ident {
        Ident { name: pair.as_str().to_string(), span: self.span(&pair) }
    }

    /// A `path` or a `phase_ref` (whose segments may carry `#N`); a quoted segment
    /// (`hand."link_3.0"`) is the name between the quotes, spanned with them.
    fn path(&mut self, pair: Pair<'_, Rule>) -> Path {
        let span = self.span(&pair);
        let segments = kids(pair)
            .map(|p| match p.as_rule() {
                Rule::quoted_name => {
                    let span = self.span(&p);
                    Ident { name: first(p).as_str().to_string(), span }
                }
                _ => self.ident(p),
            })
            .collect();
        Path { segments, span }
    }

    fn string(&mut self, pair: Pair<'_, Rule>) -> StrLit {
        let span = self.span(&pair);
        let value = first(pair).as_str().to_string();
        StrLit { value, span }
    }

    fn number(&mut self, pair: Pair<'_, Rule>) -> Number {
        let span = self.span(&pair);
        let text = pair.as_str().to_string();
        let value = match text.parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            _ => {
                self.diags.push(
                    Diagnostic::error(
                        "number-range",
                        format!("number `{text}` is out of range"),
                        span,
                        "too large for a 64-bit float",
                    )
                    .with_help("numbers must lie within ±1.8e308"),
                );
                0.0
            }
        };
        Number { value, text, span }
    }

    fn expr(&mut self, pair: Pair<'_, Rule>) -> Expr {
        let (e, depth) = self.expr_depth(pair);
        if depth > MAX_EXPR_DEPTH {
            self.too_deep(e.span);
            return Expr {
                kind: ExprKind::Number(Number { value: 0.0, text: "0".into(), span: e.span }),
                span: e.span,
            };
        }
        e
    }

    fn too_deep(&mut self, span: Span) {
        if !self.diags.iter().any(|d| d.code == "too-deep") {
            self.diags.push(
                Diagnostic::error(
                    "too-deep",
                    format!("expression nested deeper than {MAX_EXPR_DEPTH} levels"),
                    span,
                    "this expression",
                )
                .with_help("split it with `let` bindings"),
            );
        }
    }

    /// Builds an expression and returns its tree depth. Deep subtrees are cut off early so
    /// that no later pass recurses too deeply.
    fn expr_depth(&mut self, pair: Pair<'_, Rule>) -> (Expr, usize) {
        let span = self.span(&pair);
        match pair.as_rule() {
            Rule::expr => self.expr_depth(first(pair)),
            Rule::sum | Rule::product => {
                let mut it = kids(pair);
                let (mut acc, mut depth) = self.expr_depth(next(&mut it));
                while let Some(op) = it.next() {
                    let op = match op.as_str() {
                        "+" => BinOp::Add,
                        "-" => BinOp::Sub,
                        "*" => BinOp::Mul,
                        _ => BinOp::Div,
                    };
                    let (rhs, d) = self.expr_depth(next(&mut it));
                    depth = depth.max(d) + 1;
                    if depth > MAX_EXPR_DEPTH {
                        self.too_deep(span);
                        return (acc, depth);
                    }
                    let s = acc.span.to(rhs.span);
                    acc = Expr { kind: ExprKind::Binary { op, lhs: Box::new(acc), rhs: Box::new(rhs) }, span: s };
                }
                (acc, depth)
            }
            Rule::unary => {
                let mut negs = 0usize;
                let mut inner = None;
                for p in kids(pair) {
                    if p.as_rule() == Rule::neg {
                        negs += 1;
                    } else {
                        inner = Some(p);
                    }
                }
                let Some(inner) = inner else { return (self.error_expr(span), 1) };
                let (mut e, depth) = self.expr_depth(inner);
                if depth + negs > MAX_EXPR_DEPTH {
                    self.too_deep(span);
                    return (e, depth + negs);
                }
                for _ in 0..negs {
                    e = Expr { kind: ExprKind::Neg(Box::new(e)), span };
                }
                (e, depth + negs)
            }
            Rule::postfix => {
                let mut it = kids(pair);
                let (mut e, mut depth) = self.expr_depth(next(&mut it));
                for m in it {
                    let field = self.ident(first(m));
                    let s = e.span.to(field.span);
                    e = Expr { kind: ExprKind::Member { base: Box::new(e), field }, span: s };
                    depth += 1;
                }
                (e, depth)
            }
            Rule::number => (Expr { kind: ExprKind::Number(self.number(pair)), span }, 1),
            Rule::string => (Expr { kind: ExprKind::Str(self.string(pair)), span }, 1),
            Rule::path => (Expr { kind: ExprKind::Path(self.path(pair)), span }, 1),
            Rule::call => {
                let c = self.call(pair);
                (Expr { kind: ExprKind::Call(c), span }, 2)
            }
            Rule::tuple => {
                let items: Vec<Expr> = kids(pair).map(|p| self.expr(p)).collect();
                (Expr { kind: ExprKind::Tuple(items), span }, 2)
            }
            Rule::paren => {
                let (e, d) = self.expr_depth(first(pair));
                (Expr { kind: ExprKind::Paren(Box::new(e)), span }, d + 1)
            }
            _ => (self.error_expr(span), 1),
        }
    }

    fn error_expr(&mut self, span: Span) -> Expr {
        self.diags.push(Diagnostic::error("syntax", "malformed expression", span, "here"));
        Expr { kind: ExprKind::Number(Number { value: 0.0, text: "0".into(), span }), span }
    }
}

/// The first meaningful child (the grammar guarantees it exists).
fn first(pair: Pair<'_, Rule>) -> Pair<'_, Rule> {
    let rule = pair.as_rule();
    let span = pair.as_span();
    match kids(pair).next() {
        Some(p) => p,
        None => panic!("grammar invariant: {rule:?} at {}..{} has a child", span.start(), span.end()),
    }
}

/// The next meaningful child (the grammar guarantees it exists).
fn next<'a>(it: &mut impl Iterator<Item = Pair<'a, Rule>>) -> Pair<'a, Rule> {
    match it.next() {
        Some(p) => p,
        None => panic!("grammar invariant: a required child is missing"),
    }
}

fn unreachable_rule(pair: &Pair<'_, Rule>) -> ! {
    panic!("grammar invariant: unexpected rule {:?}", pair.as_rule())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(src: &str) -> File {
        match parse(FileId(0), src) {
            Ok(f) => f,
            Err(d) => panic!("{src}: {d:?}"),
        }
    }

    fn err(src: &str) -> Diagnostic {
        match parse(FileId(0), src) {
            Ok(_) => panic!("{src}: parsed"),
            Err(mut d) => d.remove(0),
        }
    }

    #[test]
    fn parses_the_design_example() {
        let f = ok(r#"
            import std.push
            robot panda = urdf("std/robots/panda.urdf")
            frame stick on panda.hand at (0, 0, 0.25) shape capsule(radius: 0.01, length: 0.5)
            frame tip on stick at (0, 0, 0.25)
            object red shape box(0.06, 0.06, 0.06) at (0.55, 0.00, 0.03) // sensed
            skeleton { push(tool: tip, object: red, target: green) }
        "#);
        assert_eq!(f.items.len(), 6);
    }

    #[test]
    fn keywords_are_not_names_but_prefixes_are() {
        ok("let tolerance = 1\nlet atom = 2\nlet into = 3\nlet toll = tol2");
        let d = err("let tol = 1");
        assert_eq!(d.code, "syntax");
        assert!(d.help.as_deref().unwrap_or("").contains("keyword"), "{d:?}");
    }

    #[test]
    fn keyword_list_matches_grammar() {
        let grammar = include_str!("grammar.pest");
        for k in KEYWORDS {
            assert!(grammar.contains(&format!("(\"{k}\" ~ !ident_char)")), "{k} missing from grammar");
        }
        assert_eq!(grammar.matches("~ !ident_char)").count(), KEYWORDS.len());
    }

    #[test]
    fn precedence_and_associativity() {
        let f = ok("let x = 1 - 2 - 3 * 4 / 5");
        let ItemKind::Let(l) = &f.items[0].kind else { panic!() };
        let ExprKind::Binary { op: BinOp::Sub, lhs, .. } = &l.value.kind else { panic!("{:?}", l.value) };
        assert!(matches!(lhs.kind, ExprKind::Binary { op: BinOp::Sub, .. }));
    }

    #[test]
    fn assignment_instead_of_comparison_gets_a_hint() {
        let d = err("skeleton { phase a { waypoint pos(x) = pos(y) } }");
        assert!(d.message.contains("comparison"), "{}", d.message);
        assert!(d.help.is_some());
    }

    #[test]
    fn deep_nesting_is_rejected_before_parsing() {
        let src = format!("let x = {}1{}", "(".repeat(10_000), ")".repeat(10_000));
        assert_eq!(err(&src).code, "too-deep");
        let src = format!("let x = 1{}", " + 1".repeat(50_000));
        assert_eq!(err(&src).code, "too-deep");
        let src = format!("let x = {}1", "-".repeat(50_000));
        assert_eq!(err(&src).code, "too-deep");
    }

    #[test]
    fn huge_numbers_are_diagnosed() {
        assert_eq!(err("let x = 1e999").code, "number-range");
    }

    #[test]
    fn a_syntax_error_loses_only_its_item() {
        let src = "frame a on world\nskeleton {\n  phase p { waypoint pos(a) = (0, 0, 0) }\n}\nframe b on world\nlet z =\nlet w = 2\n";
        let (tree, diags) = parse_recovering(FileId(0), src);
        let names: Vec<&str> = tree
            .items
            .iter()
            .filter_map(|i| match &i.kind {
                ItemKind::Frame(f) => Some(f.name.name.as_str()),
                ItemKind::Let(l) => Some(l.name.name.as_str()),
                _ => None,
            })
            .collect();
        assert_eq!(names, ["a", "b", "w"]);
        assert_eq!(diags.len(), 2, "{diags:?}");
        assert!(diags.iter().all(|d| d.code == "syntax"));
        // Spans keep their offsets in the original text.
        let b = tree.items.iter().find_map(|i| match &i.kind {
            ItemKind::Frame(f) if f.name.name == "b" => Some(f.name.span),
            _ => None,
        });
        assert_eq!(b.map(|s| &src[s.start as usize..s.end as usize]), Some("b"));
        // The first diagnostic is the one `parse` reports alone before recovery.
        assert!(diags[0].message.contains("comparison"), "{}", diags[0].message);
        assert!(parse(FileId(0), src).is_err());
    }

    #[test]
    fn recovery_is_bounded_and_ends_on_unsyncable_text() {
        let src = "frame a on\n".repeat(500);
        let (tree, diags) = parse_recovering(FileId(0), &src);
        assert!(tree.items.is_empty());
        assert_eq!(diags.len(), MAX_SKIPPED_ITEMS + 1);
        let (_, diags) = parse_recovering(FileId(0), "  garbage {\n  more }");
        assert_eq!(diags.len(), 1);
    }

    #[test]
    fn invalid_utf8_is_diagnosed() {
        let d = parse_bytes(FileId(0), b"let x = 1\xff").err().map(|mut d| d.remove(0));
        assert_eq!(d.map(|d| d.code), Some("invalid-utf8"));
    }
}
