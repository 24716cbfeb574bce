//! The answers: hover, completion, formatting and document symbols, read from a document's
//! compilation (its name index, typed program and syntax tree).

use lsp_types::{
    CompletionItem, CompletionItemKind, DocumentSymbol, Hover, HoverContents, MarkupContent, MarkupKind, SymbolKind,
    TextEdit,
};
use secmpc_compiler::index::Target;
use secmpc_compiler::typed::Checked;
use secmpc_compiler::{Compilation, expr, scenario};
use secmpc_dsl::ast::{self, ItemKind, StmtKind};
use secmpc_dsl::{Span, fmt};
use secmpc_runtime::program::{Geometry, Options, RobotModel};

use crate::convert::LineIndex;
use crate::server::Document;

/// Hover: what the name at `offset` is (a macro's signature and doc comment, a frame's parent,
/// placement and shapes, a robot link's joint, a value's type), or the type of the innermost
/// expression there.
pub fn hover(doc: &Document, offset: usize) -> Option<Hover> {
    let c = &doc.compilation;
    let root = doc.root()?;
    let offset = u32::try_from(offset).ok()?;
    let (span, text) = match c.index.use_at(root, offset) {
        Some(u) => (u.span, describe(c, u)?),
        None => {
            let (span, ty) = c.index.type_at(root, offset)?;
            (span, format!("```seq\n{}\n```\n{ty}", c.sources.file(root).slice(span)))
        }
    };
    let range = LineIndex::new(&doc.text).range(span.start, span.end);
    Some(Hover {
        contents: HoverContents::Markup(MarkupContent { kind: MarkupKind::Markdown, value: text }),
        range: Some(range),
    })
}

/// Markdown for a use of a name.
fn describe(c: &Compilation, u: &secmpc_compiler::index::Use) -> Option<String> {
    let name = c.sources.get(u.span.file).map(|f| f.slice(u.span).to_string()).unwrap_or_default();
    let checked = c.checked.as_ref();
    Some(match &u.target {
        Target::Macro => {
            let (m, item) = macro_def(c, u.def)?;
            let doc = doc_comment(c, item.span);
            format!("```seq\n{}\n```\n{doc}", macro_signature(m))
        }
        Target::Param => {
            let (m, p) = c.files.iter().flat_map(|(_, f)| &f.items).find_map(|i| match &i.kind {
                ItemKind::Macro(m) => m.params.iter().find(|p| p.name.span == u.def).map(|p| (m, p)),
                _ => None,
            })?;
            format!("```seq\n{}\n```\nparameter of macro `{}`", param_text(p), m.name.name)
        }
        Target::Frame(f) => frame_text(checked?, *f),
        Target::Robot(r) => {
            let robot = checked?.scene.robots.get(*r)?;
            let model = match &robot.model {
                RobotModel::Urdf { path } => format!("urdf(\"{path}\")"),
                RobotModel::Point { dim } => format!("point({dim})"),
                RobotModel::Quadrotor => "quadrotor()".into(),
            };
            let links: Vec<&str> = robot.links.iter().map(|(n, _)| n.as_str()).collect();
            format!(
                "```seq\nrobot {} = {model}\n```\n{} joints; links: {}",
                robot.name,
                robot.joints.len(),
                links.join(", ")
            )
        }
        Target::Value(ty) => format!("```seq\n{name}: {ty}\n```"),
        Target::Phase(p) => format!("```seq\nphase {}\n```", checked?.phases.get(*p)?.name),
        Target::Event => format!("```seq\nevent {name}\n```\nan event kind the host defines"),
        Target::File(path) => format!("URDF file `{}`", path.display()),
    })
}

/// The macro defined at `def` (its name's span), with its item.
fn macro_def(c: &Compilation, def: Span) -> Option<(&ast::MacroDef, &ast::Item)> {
    c.files.iter().flat_map(|(_, f)| &f.items).find_map(|i| match &i.kind {
        ItemKind::Macro(m) if m.name.span == def => Some((m, i)),
        _ => None,
    })
}

/// `macro push(tool: frame, standoff = 0.03)`.
pub fn macro_signature(m: &ast::MacroDef) -> String {
    let params: Vec<String> = m.params.iter().map(param_text).collect();
    format!("macro {}({})", m.name.name, params.join(", "))
}

fn param_text(p: &ast::Param) -> String {
    let mut s = p.name.name.clone();
    if let Some(t) = &p.ty {
        s.push_str(&format!(": {}", t.name));
    }
    if let Some(d) = &p.default {
        s.push_str(&format!(" = {}", fmt::expr(d)));
    }
    s
}

/// The `//` comment lines right above an item.
fn doc_comment(c: &Compilation, item: Span) -> String {
    let Some(file) = c.sources.get(item.file) else { return String::new() };
    let before = file.text.get(..item.start as usize).unwrap_or("");
    let mut lines: Vec<&str> = before
        .lines()
        .rev()
        .skip_while(|l| l.trim().is_empty())
        .take_while(|l| l.trim_start().starts_with("//"))
        .map(|l| {
            l.trim_start().trim_start_matches('/').strip_prefix(' ').unwrap_or(l.trim_start().trim_start_matches('/'))
        })
        .collect();
    lines.reverse();
    lines.join("\n")
}

/// A frame: parent, placement, shapes; a robot link's joint; an object.
fn frame_text(checked: &Checked, f: usize) -> String {
    let scene = &checked.scene;
    let Some(fr) = scene.frames.get(f) else { return String::new() };
    let parent = fr.parent.and_then(|p| scene.frames.get(p)).map_or("none", |p| p.name.as_str());
    let kind = if fr.object.is_some() { "object" } else { "frame" };
    let t = fr.origin.translation;
    let q = fr.origin.rotation;
    let mut out = format!(
        "```seq\n{kind} {} on {parent}\n```\nat ({:.4}, {:.4}, {:.4}), rotation quat({:.4}, {:.4}, {:.4}, {:.4}) relative to `{parent}`",
        fr.name, t[0], t[1], t[2], q[0], q[1], q[2], q[3]
    );
    for s in &fr.shapes {
        let shape = match s.geometry {
            Geometry::Convex { ref vertices } => format!("convex hull of a mesh ({} vertices)", vertices.len()),
            Geometry::Box { half_extents: h } => format!("box({}, {}, {})", 2.0 * h[0], 2.0 * h[1], 2.0 * h[2]),
            Geometry::Sphere { radius } => format!("sphere(radius: {radius})"),
            Geometry::Capsule { radius, half_length } => {
                format!("capsule(radius: {radius}, length: {})", 2.0 * half_length)
            }
            Geometry::Cylinder { radius, half_length } => {
                format!("cylinder(radius: {radius}, length: {})", 2.0 * half_length)
            }
        };
        out.push_str(&format!("\n\nshape {shape}"));
    }
    match fr.joint.and_then(|j| scene.joints.get(j)) {
        Some(j) => out.push_str(&format!(
            "\n\njoint `{}`: {:?} about ({}, {}, {}), limits [{}, {}], max speed {}, max acceleration {}",
            j.name, j.kind, j.axis[0], j.axis[1], j.axis[2], j.lower, j.upper, j.max_velocity, j.max_acceleration
        )),
        None if scene.driven_by_joints(f) => out.push_str(&format!("\n\nno joint: fixed to `{parent}`")),
        None => {}
    }
    out
}

/// Where the cursor is, judged from the text before it (which may not parse).
#[derive(Debug, PartialEq)]
enum Context<'t> {
    /// Inside the parentheses of `name(`.
    Args(&'t str),
    /// Inside `options { }`.
    Options,
    /// Inside `scenario NAME { }`.
    Scenario,
    /// Anywhere else.
    Plain,
}

fn context(before: &str) -> Context<'_> {
    let bytes = before.as_bytes();
    let mut depth = 0usize;
    for i in (0..bytes.len()).rev() {
        match bytes[i] {
            b')' | b']' | b'}' => depth += 1,
            b'(' | b'[' | b'{' if depth > 0 => depth -= 1,
            b'(' => return Context::Args(last_word(&before[..i])),
            b'{' => {
                let words: Vec<&str> = before[..i].split_whitespace().rev().take(2).collect();
                return match words.as_slice() {
                    ["options", ..] => Context::Options,
                    [_, "scenario"] => Context::Scenario,
                    _ => Context::Plain,
                };
            }
            b'[' => return Context::Plain,
            _ => {}
        }
    }
    Context::Plain
}

/// The name just before the end of `s` (blanks skipped).
fn last_word(s: &str) -> &str {
    let s = s.trim_end();
    let start = s
        .char_indices()
        .rev()
        .take_while(|(_, c)| c.is_ascii_alphanumeric() || *c == '_')
        .last()
        .map_or(s.len(), |(i, _)| i);
    &s[start..]
}

/// Completion at `offset`: in a macro call its parameters by name, in a scenario action its
/// arguments, in `options { }` the option names, in a scenario the actions; the names in
/// scope and the built-in functions everywhere else (and inside calls).
pub fn completion(doc: &Document, offset: usize) -> Vec<CompletionItem> {
    let c = &doc.compilation;
    let before = doc.text.get(..offset).unwrap_or(&doc.text);
    let mut items = Vec::new();
    match context(before) {
        Context::Options => {
            return Options::names()
                .map(|n| item(n, CompletionItemKind::PROPERTY, "option", Some(format!("{n} = "))))
                .collect();
        }
        Context::Scenario => {
            for (name, required, optional) in scenario::ACTIONS {
                let args: Vec<String> = required
                    .iter()
                    .map(|a| format!("{a}: .."))
                    .chain(optional.iter().map(|a| format!("[{a}: ..]")))
                    .collect();
                let detail = format!("{name}(target{}{})", if args.is_empty() { "" } else { ", " }, args.join(", "));
                items.push(item(name, CompletionItemKind::EVENT, &detail, None));
            }
        }
        Context::Args(callee) => {
            if let Some(m) = c
                .index
                .names
                .iter()
                .find(|n| n.name == callee && n.target == Target::Macro)
                .and_then(|n| macro_def(c, n.def))
            {
                for p in &m.0.params {
                    items.push(item(
                        &p.name.name,
                        CompletionItemKind::FIELD,
                        &param_text(p),
                        Some(format!("{}: ", p.name.name)),
                    ));
                }
            } else if let Some((_, required, optional)) = scenario::ACTIONS.iter().find(|a| a.0 == callee) {
                for a in required.iter().chain(optional.iter()) {
                    items.push(item(a, CompletionItemKind::FIELD, "argument", Some(format!("{a}: "))));
                }
            }
        }
        Context::Plain => {}
    }
    names_in_scope(doc, offset, &mut items);
    for b in expr::BUILTINS {
        items.push(item(b, CompletionItemKind::FUNCTION, expr::signature(b), None));
    }
    for (b, signature) in secmpc_compiler::clearance::CLEARANCES.iter().zip(secmpc_compiler::clearance::SIGNATURES) {
        items.push(item(b, CompletionItemKind::FUNCTION, signature, None));
    }
    items
}

/// The globals, and the locals defined earlier in the same top-level item.
fn names_in_scope(doc: &Document, offset: usize, items: &mut Vec<CompletionItem>) {
    let c = &doc.compilation;
    let Some(root) = doc.root() else { return };
    let offset = u32::try_from(offset).unwrap_or(u32::MAX);
    let enclosing = c
        .root_ast()
        .and_then(|f| f.items.iter().find(|i| i.span.start <= offset && offset <= i.span.end))
        .map(|i| i.span);
    for n in &c.index.names {
        let visible =
            n.global || enclosing.is_some_and(|s| n.def.file == root && s.start <= n.def.start && n.def.end <= offset);
        if !visible {
            continue;
        }
        let (kind, detail) = match &n.target {
            Target::Macro => (
                CompletionItemKind::FUNCTION,
                macro_def(c, n.def).map_or_else(|| "macro".to_string(), |(m, _)| macro_signature(m)),
            ),
            Target::Frame(_) => (CompletionItemKind::CONSTANT, "frame".to_string()),
            Target::Robot(_) => (CompletionItemKind::MODULE, "robot".to_string()),
            Target::Value(ty) => (CompletionItemKind::VARIABLE, ty.to_string()),
            Target::Event => (CompletionItemKind::EVENT, "event".to_string()),
            _ => continue,
        };
        items.push(item(&n.name, kind, &detail, None));
    }
    items.push(item("world", CompletionItemKind::CONSTANT, "frame", None));
    items.push(item("pi", CompletionItemKind::CONSTANT, "scalar", None));
}

fn item(label: &str, kind: CompletionItemKind, detail: &str, insert: Option<String>) -> CompletionItem {
    CompletionItem {
        label: label.to_string(),
        kind: Some(kind),
        detail: Some(detail.to_string()),
        insert_text: insert,
        ..CompletionItem::default()
    }
}

/// Formatting: one edit replacing the whole text with the canonical layout, none when it is
/// formatted already, `None` when it does not parse.
pub fn formatting(doc: &Document) -> Option<Vec<TextEdit>> {
    let formatted = fmt::format_source(secmpc_dsl::FileId(0), &doc.text).ok()?;
    if formatted == doc.text {
        return Some(Vec::new());
    }
    Some(vec![TextEdit { range: LineIndex::new(&doc.text).whole(), new_text: formatted }])
}

/// Document symbols: macros and the skeleton with their phases, scenarios, and the scene's
/// robots, frames and objects — from the items that parsed.
pub fn symbols(doc: &Document) -> Vec<DocumentSymbol> {
    let Some(file) = doc.compilation.root_ast() else { return Vec::new() };
    let ix = LineIndex::new(&doc.text);
    let mut out = Vec::new();
    for i in &file.items {
        let (name, kind, sel, children) = match &i.kind {
            ItemKind::Macro(m) => (macro_signature(m), SymbolKind::FUNCTION, m.name.span, phases(&m.body, &ix)),
            ItemKind::Skeleton(b) => ("skeleton".to_string(), SymbolKind::NAMESPACE, i.span, phases(b, &ix)),
            ItemKind::Scenario(s) => (format!("scenario {}", s.name.name), SymbolKind::EVENT, s.name.span, Vec::new()),
            ItemKind::Robot(r) => (format!("robot {}", r.name.name), SymbolKind::CLASS, r.name.span, Vec::new()),
            ItemKind::Frame(f) => (format!("frame {}", f.name.name), SymbolKind::OBJECT, f.name.span, Vec::new()),
            ItemKind::Object(o) => (format!("object {}", o.name.name), SymbolKind::OBJECT, o.name.span, Vec::new()),
            _ => continue,
        };
        out.push(symbol(name, kind, &ix, i.span, sel, children));
    }
    out
}

fn phases(b: &ast::Block, ix: &LineIndex<'_>) -> Vec<DocumentSymbol> {
    let mut out = Vec::new();
    for s in &b.stmts {
        match &s.kind {
            StmtKind::Phase(p) => out.push(symbol(
                format!("phase {}", p.name.name),
                SymbolKind::METHOD,
                ix,
                s.span,
                p.name.span,
                Vec::new(),
            )),
            StmtKind::Repeat { body, .. } => out.extend(phases(body, ix)),
            _ => {}
        }
    }
    out
}

#[allow(deprecated)] // `deprecated` is a required field of the struct.
fn symbol(
    name: String,
    kind: SymbolKind,
    ix: &LineIndex<'_>,
    span: Span,
    sel: Span,
    children: Vec<DocumentSymbol>,
) -> DocumentSymbol {
    DocumentSymbol {
        name,
        detail: None,
        kind,
        tags: None,
        deprecated: None,
        range: ix.range(span.start, span.end),
        selection_range: ix.range(sel.start, sel.end),
        children: (!children.is_empty()).then_some(children),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_context_is_read_from_unparsed_text() {
        assert_eq!(context("skeleton {\n  push(tool: tip, "), Context::Args("push"));
        assert_eq!(context("skeleton {\n  push(tool: pos(a), "), Context::Args("push"));
        assert_eq!(context("options {\n  al"), Context::Options);
        assert_eq!(context("scenario s {\n  at 1.0 "), Context::Scenario);
        assert_eq!(context("scenario s {\n  at 1.0 move(red, "), Context::Args("move"));
        assert_eq!(context("skeleton {\n  phase a {\n    waypoint "), Context::Plain);
        assert_eq!(context(""), Context::Plain);
        assert_eq!(context("scenario  s\n{ at 1 "), Context::Scenario);
        assert_eq!(context("let é = ç("), Context::Args(""));
        assert_eq!(context("let x = émove("), Context::Args("move"));
    }
}
