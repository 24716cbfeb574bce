//! Diagnostics as data, and the one place they are rendered (rustc-style text, or JSON).

use serde::Serialize;

use crate::span::{SourceMap, Span};

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Warning,
    Error,
}

/// A message attached to a span.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub span: Span,
    pub message: String,
}

/// One finding of the front end: what is wrong, where, and how to fix it.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    /// A stable kebab-case code, e.g. `unknown-name`.
    pub code: &'static str,
    pub message: String,
    pub primary: Label,
    /// Further places, e.g. "declared here".
    pub secondary: Vec<Label>,
    pub help: Option<String>,
}

impl Diagnostic {
    /// An error at `span`.
    pub fn error(code: &'static str, message: impl Into<String>, span: Span, label: impl Into<String>) -> Self {
        Self {
            severity: Severity::Error,
            code,
            message: message.into(),
            primary: Label { span, message: label.into() },
            secondary: Vec::new(),
            help: None,
        }
    }

    /// A warning at `span`.
    pub fn warning(code: &'static str, message: impl Into<String>, span: Span, label: impl Into<String>) -> Self {
        Self { severity: Severity::Warning, ..Self::error(code, message, span, label) }
    }

    /// Adds a secondary label.
    #[must_use]
    pub fn with_label(mut self, span: Span, message: impl Into<String>) -> Self {
        self.secondary.push(Label { span, message: message.into() });
        self
    }

    /// Adds a hint.
    #[must_use]
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// Whether this is an error (not a warning).
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// Renders diagnostics for humans, in the style of rustc:
///
/// ```text
/// error[unknown-name]: unknown name `rde`
///   --> examples/push.seq:12:27
///    |
/// 12 |   push(tool: tip, object: rde, target: green)
///    |                           ^^^ not declared
///    |
///    = help: did you mean `red`?
///    = note: run `secmpc explain unknown-name`
/// ```
///
/// Secondary labels in the same file are drawn with `-`; those in other files follow as
/// `note:` sections with their own excerpt. A code with an explanation ends with
/// `= note: run `secmpc explain CODE``.
#[derive(Debug, Clone)]
pub struct Renderer {
    color: bool,
}

/// ANSI styles (empty when colour is off).
struct Style {
    error: &'static str,
    warning: &'static str,
    note: &'static str,
    bold: &'static str,
    gutter: &'static str,
    reset: &'static str,
}

const COLOR: Style = Style {
    error: "\x1b[1;31m",
    warning: "\x1b[1;33m",
    note: "\x1b[1;32m",
    bold: "\x1b[1m",
    gutter: "\x1b[1;34m",
    reset: "\x1b[0m",
};
const PLAIN: Style = Style { error: "", warning: "", note: "", bold: "", gutter: "", reset: "" };

impl Renderer {
    /// A renderer; `color` selects ANSI colours.
    pub fn new(color: bool) -> Self {
        Self { color }
    }

    /// Plain text without colours, for golden tests.
    pub fn plain() -> Self {
        Self::new(false)
    }

    /// The human rendering of one diagnostic, ending with a blank line.
    pub fn render(&self, sources: &SourceMap, diag: &Diagnostic) -> String {
        let st = if self.color { &COLOR } else { &PLAIN };
        let (word, sev) = match diag.severity {
            Severity::Error => ("error", st.error),
            Severity::Warning => ("warning", st.warning),
        };
        let mut out = format!("{sev}{word}[{}]{}{}: {}{}\n", diag.code, st.reset, st.bold, diag.message, st.reset);
        let file = diag.primary.span.file;
        let mut here: Vec<(&Label, bool)> = vec![(&diag.primary, true)];
        here.extend(diag.secondary.iter().filter(|l| l.span.file == file).map(|l| (l, false)));
        let width = gutter_width(sources, here.iter().map(|(l, _)| l.span));
        excerpt(&mut out, sources, &here, width, st, sev);
        for l in diag.secondary.iter().filter(|l| l.span.file != file) {
            out.push_str(&format!("{}note{}{}: {}{}\n", st.note, st.reset, st.bold, l.message, st.reset));
            let w = gutter_width(sources, std::iter::once(l.span));
            excerpt(&mut out, sources, &[(l, false)], w, st, st.note);
        }
        if let Some(h) = &diag.help {
            out.push_str(&format!(
                "{}{:w$} ={} {}help{}: {h}\n",
                st.gutter,
                "",
                st.reset,
                st.bold,
                st.reset,
                w = width
            ));
        }
        if crate::explain::explain(diag.code).is_some() {
            out.push_str(&format!(
                "{}{:w$} ={} {}note{}: run `secmpc explain {}`\n",
                st.gutter,
                "",
                st.reset,
                st.bold,
                st.reset,
                diag.code,
                w = width
            ));
        }
        out.push('\n');
        out
    }

    /// The rendering of many diagnostics followed by a one-line summary (`2 errors, 1 warning`).
    pub fn render_all(&self, sources: &SourceMap, diags: &[Diagnostic]) -> String {
        let mut out = String::new();
        for d in diags {
            out.push_str(&self.render(sources, d));
        }
        let errors = diags.iter().filter(|d| d.is_error()).count();
        let warnings = diags.len() - errors;
        if !diags.is_empty() {
            out.push_str(&summary(errors, warnings));
            out.push('\n');
        }
        out
    }
}

/// Width of the line-number gutter for these spans.
fn gutter_width(sources: &SourceMap, spans: impl Iterator<Item = Span>) -> usize {
    spans
        .filter_map(|s| sources.get(s.file).map(|f| f.line_col(s.end).0.max(f.line_col(s.start).0)))
        .max()
        .unwrap_or(1)
        .to_string()
        .len()
}

/// `--> file:line:col`, then each labelled line with its underline.
fn excerpt(
    out: &mut String,
    sources: &SourceMap,
    labels: &[(&Label, bool)],
    width: usize,
    st: &Style,
    primary_style: &str,
) {
    let Some((first, _)) = labels.first() else { return };
    let Some(file) = sources.get(first.span.file) else { return };
    let (l0, c0) = file.line_col(first.span.start);
    let bar = |out: &mut String| out.push_str(&format!("{}{:width$} |{}\n", st.gutter, "", st.reset));
    out.push_str(&format!("{}{:width$}--> {}{}:{l0}:{c0}\n", st.gutter, "", st.reset, file.name));
    bar(out);
    let mut lines: Vec<(usize, &Label, bool)> =
        labels.iter().map(|(l, p)| (file.line_col(l.span.start).0, *l, *p)).collect();
    lines.sort_by_key(|(line, _, primary)| (*line, !*primary));
    let mut last_line = 0;
    for (line, label, primary) in lines {
        if line != last_line {
            if last_line != 0 && line > last_line + 1 {
                out.push_str(&format!("{}{:width$}...{}\n", st.gutter, "", st.reset));
            }
            let text = source_line(file, line);
            out.push_str(&format!("{}{line:>width$} |{} {text}\n", st.gutter, st.reset));
            last_line = line;
        }
        let text = source_line(file, line);
        let (_, col) = file.line_col(label.span.start);
        let (end_line, end_col) = file.line_col(label.span.end);
        let line_chars = text.chars().count();
        let len = if end_line == line { end_col.saturating_sub(col) } else { (line_chars + 1).saturating_sub(col) };
        let mark = if primary { '^' } else { '-' };
        let style = if primary { primary_style } else { st.gutter };
        let pad: String =
            text.chars().take(col.saturating_sub(1)).map(|c| if c == '\t' { '\t' } else { ' ' }).collect();
        let underline: String = std::iter::repeat_n(mark, len.max(1)).collect();
        let msg = if label.message.is_empty() { String::new() } else { format!(" {}", label.message) };
        out.push_str(&format!("{}{:width$} |{} {pad}{style}{underline}{msg}{}\n", st.gutter, "", st.reset, st.reset));
    }
    bar(out);
}

/// One line of a file (1-based), without its newline; control characters shown as spaces.
fn source_line(file: &crate::span::SourceFile, line: usize) -> String {
    let text = file.text.lines().nth(line.saturating_sub(1)).unwrap_or("");
    text.chars().map(|c| if c.is_control() && c != '\t' { ' ' } else { c }).collect()
}

fn summary(errors: usize, warnings: usize) -> String {
    let plural = |n: usize, w: &str| if n == 1 { format!("{n} {w}") } else { format!("{n} {w}s") };
    match (errors, warnings) {
        (0, w) => plural(w, "warning"),
        (e, 0) => plural(e, "error"),
        (e, w) => format!("{}, {}", plural(e, "error"), plural(w, "warning")),
    }
}

/// The JSON-lines form of a diagnostic for editors: severity, code, message, file and the
/// 1-based start and end positions of the primary span (columns count characters).
pub fn to_json(sources: &SourceMap, diag: &Diagnostic) -> serde_json::Value {
    let (file, (line, column), (end_line, end_column)) = match sources.get(diag.primary.span.file) {
        Some(f) => (f.name.clone(), f.line_col(diag.primary.span.start), f.line_col(diag.primary.span.end)),
        None => (String::new(), (0, 0), (0, 0)),
    };
    let related: Vec<serde_json::Value> = diag
        .secondary
        .iter()
        .map(|l| serde_json::json!({ "message": l.message, "at": sources.location(l.span) }))
        .collect();
    serde_json::json!({
        "severity": diag.severity,
        "code": diag.code,
        "message": diag.message,
        "file": file,
        "line": line,
        "column": column,
        "end_line": end_line,
        "end_column": end_column,
        "label": diag.primary.message,
        "help": diag.help,
        "related": related,
    })
}

/// Edit distance with adjacent transpositions (optimal string alignment), for "did you mean".
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let w = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * w];
    for i in 0..=a.len() {
        d[i * w] = i;
    }
    for (j, cell) in d.iter_mut().enumerate().take(w) {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[(i - 1) * w + j] + 1).min(d[i * w + j - 1] + 1).min(d[(i - 1) * w + j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[(i - 2) * w + j - 2] + 1);
            }
            d[i * w + j] = v;
        }
    }
    d[a.len() * w + b.len()]
}

/// The closest candidate to `name`, if it is close enough to be a likely typo.
pub fn did_you_mean<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (name.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (edit_distance(name, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, c)| (d, c.len()))
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn did_you_mean_finds_close_names_only() {
        assert_eq!(did_you_mean("rde", ["red", "green"]), Some("red"));
        assert_eq!(did_you_mean("blue", ["red", "green"]), None);
        assert_eq!(did_you_mean("panda_hnad", ["panda_hand", "panda_link1"]), Some("panda_hand"));
    }

    #[test]
    fn summary_pluralises() {
        assert_eq!(summary(1, 0), "1 error");
        assert_eq!(summary(2, 1), "2 errors, 1 warning");
        assert_eq!(summary(0, 3), "3 warnings");
    }
}
