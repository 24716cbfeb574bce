//! The secmpc compiler: `.seq` source → checked, typed skeleton → runtime [`Program`].
//!
//! | stage | module | input → output |
//! |---|---|---|
//! | load | [`load::load`] | root path → parsed files (imports resolved, cycles reported) |
//! | resolve | [`resolve::resolve`] ([`robot`], [`urdf`]) | files → [`resolve::Resolved`]: scene (robots, frames, objects), globals, macros, event kinds, options |
//! | expand | [`expand::expand`] | resolved → typed phases ([`typed::Checked`]), scenarios checked |
//! | check sequence | [`sequence::check_sequence`] | typed phases → diagnostics needing the whole sequence |
//! | lower | [`lower::lower`] | typed program → [`Program`] |
//!
//! [`check::Checker`] is the context the resolve and expand passes share (diagnostics, scopes,
//! the program being built); [`expr`] types expressions for both.
//!
//! Every stage reports problems as [`Diagnostic`]s and keeps going, so one run shows all of
//! them; lowering runs only when there are no errors.

pub mod check;
pub mod expand;
pub mod expr;
pub mod load;
pub mod lower;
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
    /// The parsed files, imports first and the root last.
    pub files: Vec<(FileId, ast::File)>,
    /// The typed program (when checking got that far).
    pub checked: Option<typed::Checked>,
    /// The compiled program (when there were no errors).
    pub program: Option<Program>,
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
pub fn compile(root: &Path, loader: &Loader) -> Compilation {
    let mut diags = Vec::new();
    let loaded = load::load(root, loader, &mut diags);
    let mut out = Compilation {
        sources: loaded.sources,
        diagnostics: Vec::new(),
        files: loaded.files,
        checked: None,
        program: None,
    };
    if diags.iter().any(Diagnostic::is_error) || loaded.root.is_none() {
        out.diagnostics = finish(diags);
        return out;
    }
    let resolved = resolve::resolve(loader, &loaded.dirs, &out.files, loaded.root);
    let (checked, mut found) = expand::expand(resolved);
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
