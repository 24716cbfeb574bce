//! The secmpc compiler: `.seq` source → checked, typed skeleton → runtime [`Program`].
//!
//! | stage | module | input → output |
//! |---|---|---|
//! | load | [`load::load`] | root path → parsed files (imports resolved, cycles reported) |
//! | resolve | [`resolve::resolve`] ([`robot`], [`urdf`]) | files → [`resolve::Resolved`]: scene (robots, frames, objects), globals, macros, event kinds, options |
//! | expand | [`expand::expand`] | resolved → typed phases ([`typed::Checked`]), scenarios checked, the [`index::NameIndex`] |
//! | check sequence | [`sequence::check_sequence`] ([`feasibility`]) | typed phases → diagnostics needing the whole sequence, structural infeasibility among them |
//! | lower | [`lower::lower`] | typed program → [`Program`] |
//!
//! [`check::Checker`] is the context the resolve and expand passes share (diagnostics, scopes,
//! the program being built); [`expr`] types expressions for both.
//!
//! Every stage reports problems as [`Diagnostic`]s and keeps going, so one run shows all of
//! them; lowering runs only when there are no errors.

pub mod check;
pub mod clearance;
pub mod expand;
pub mod expr;
pub mod feasibility;
pub mod index;
pub mod load;
pub mod lower;
pub mod mesh;
pub mod resolve;
pub mod robot;
pub mod scenario;
pub mod sequence;
pub mod typed;
pub mod urdf;

use std::path::Path;

use secmpc_dsl::ast;
use secmpc_dsl::{Diagnostic, FileId, SourceMap};
use secmpc_runtime::program::Program;

pub use load::Loader;

/// The most diagnostics reported for one compilation.
pub const MAX_DIAGNOSTICS: usize = 200;

/// Everything one compilation produced.
#[derive(Debug, Default)]
pub struct Compilation {
    pub sources: SourceMap,
    /// Errors and warnings, in source order.
    pub diagnostics: Vec<Diagnostic>,
    /// The parsed files, imports first and the root last. A file with syntax errors holds the
    /// items that parsed.
    pub files: Vec<(FileId, ast::File)>,
    /// Whether every file was read and parsed without errors (so `checked` is complete).
    pub parsed: bool,
    /// The typed program (when checking got that far; incomplete when there are errors).
    pub checked: Option<typed::Checked>,
    /// The compiled program (when there were no errors).
    pub program: Option<Program>,
    /// What every name refers to and the type of every expression, also when there are
    /// errors (even syntax errors: the items that parsed are indexed).
    pub index: index::NameIndex,
}

impl Compilation {
    /// Whether any diagnostic is an error.
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }

    /// The parsed root file.
    pub fn root_ast(&self) -> Option<&ast::File> {
        self.files.last().map(|(_, f)| f)
    }
}

/// Compiles the file at `root` (read through `loader`).
///
/// When a file does not load or parse, the items that did are still resolved and expanded
/// to fill the [`Compilation::index`], but only the load and syntax diagnostics are reported:
/// the names a broken item defines would otherwise be reported as unknown wherever used.
pub fn compile(root: &Path, loader: &Loader) -> Compilation {
    let mut diags = Vec::new();
    let loaded = load::load(root, loader, &mut diags);
    let mut out = Compilation {
        sources: loaded.sources,
        diagnostics: Vec::new(),
        files: loaded.files,
        parsed: !diags.iter().any(Diagnostic::is_error),
        checked: None,
        program: None,
        index: index::NameIndex::default(),
    };
    if loaded.root.is_none() {
        out.parsed = false;
        out.diagnostics = finish(diags);
        return out;
    }
    let resolved = resolve::resolve(loader, &loaded.dirs, &out.files, loaded.root);
    let expand::Expanded { checked, diagnostics: mut found, index } = expand::expand(resolved);
    out.index = index;
    if !out.parsed {
        out.checked = Some(checked);
        out.diagnostics = finish(diags);
        return out;
    }
    diags.append(&mut found);
    diags.extend(sequence::check_sequence(&checked));
    if !diags.iter().any(Diagnostic::is_error) {
        let program = lower::lower(&checked, &out.sources, &root.display().to_string());
        match program.validate() {
            Ok(()) => out.program = Some(program),
            Err(e) => diags.push(Diagnostic::error(
                "internal",
                format!("the compiler produced an invalid program ({e}); please report this"),
                secmpc_dsl::Span::default(),
                "",
            )),
        }
    }
    out.checked = Some(checked);
    out.diagnostics = finish(diags);
    out
}

/// Source order, duplicates removed, capped at [`MAX_DIAGNOSTICS`].
fn finish(mut diags: Vec<Diagnostic>) -> Vec<Diagnostic> {
    diags.sort_by_key(|d| (d.primary.span.file, d.primary.span.start));
    diags.dedup_by(|a, b| a.code == b.code && a.primary.span == b.primary.span && a.message == b.message);
    diags.truncate(MAX_DIAGNOSTICS);
    diags
}
