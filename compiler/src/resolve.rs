//! Resolution: the loaded files → the scene (robots, frames, objects), every top-level name,
//! the macros' signatures, the event kinds and the options. Globals resolve on demand, so
//! declaration order does not matter and self-dependent definitions are reported; resolving
//! them all here reports errors in unused declarations too.

use std::collections::HashMap;
use std::path::PathBuf;

use secmpc_dsl::{Diagnostic, FileId, ast};

use crate::check::Checker;
use crate::load::Loader;
use crate::typed::Scene;

/// The resolved program: every global bound, the scene complete, nothing expanded yet.
#[derive(Debug)]
pub struct Resolved<'a> {
    pub(crate) checker: Checker<'a>,
}

impl Resolved<'_> {
    /// The scene: frames (robot links first), joints, objects.
    pub fn scene(&self) -> &Scene {
        &self.checker.out.scene
    }

    /// The diagnostics found so far.
    pub fn diagnostics(&self) -> &[Diagnostic] {
        &self.checker.diags
    }
}

/// Resolves the top-level items of `files` (imports first, the root file `root` last).
pub fn resolve<'a>(
    loader: &'a Loader,
    dirs: &'a HashMap<FileId, PathBuf>,
    files: &'a [(FileId, ast::File)],
    root: Option<FileId>,
) -> Resolved<'a> {
    let mut checker = Checker::new(loader, dirs, files, root);
    checker.check_macro_defs();
    checker.resolve_all();
    Resolved { checker }
}
