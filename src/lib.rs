//! secmpc: Sequence-of-Constraints MPC as a language, a compiler and a runtime.
//!
//! This facade ties the crates together: [`loader`] reads `.seq` files with the embedded
//! standard library, [`compile_file`] turns one into a [`runtime::program::Program`];
//! [`timing`] solves one timing problem (`secmpc timing`, Python's `secmpc.timing`).
//!
//! ```no_run
//! let program = secmpc::compile_file("examples/reach.seq")?;
//! println!("{} phases", program.phases.len());
//! # Ok::<(), secmpc::CompileError>(())
//! ```

pub use secmpc_compiler as compiler;
pub use secmpc_dsl as dsl;
pub use secmpc_lsp as lsp;
pub use secmpc_runtime as runtime;
pub use secmpc_sim as sim;
pub use secmpc_stdlib as stdlib;

pub mod paper;
pub mod timing;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use compiler::{Compilation, Loader};
use runtime::program::Program;

/// A loader for the file system with the standard library embedded; `package://` URLs are
/// searched in the folders of [`set_package_path`], then `SECMPC_PACKAGE_PATH`, then
/// `ROS_PACKAGE_PATH` (each a `:`-separated list); mesh hulls are cached under
/// `$XDG_CACHE_HOME/secmpc` (else `~/.cache/secmpc`) unless `SECMPC_NO_CACHE` is set.
pub fn loader() -> Loader {
    let from_env = ["SECMPC_PACKAGE_PATH", "ROS_PACKAGE_PATH"]
        .into_iter()
        .filter_map(std::env::var_os)
        .flat_map(|v| std::env::split_paths(&v).collect::<Vec<_>>())
        .filter(|p| !p.as_os_str().is_empty());
    let dirs: Vec<PathBuf> = PACKAGE_PATH.get().cloned().unwrap_or_default().into_iter().chain(from_env).collect();
    let loader = Loader::new().with_std(stdlib::SEQ_MODULES, stdlib::FILES).with_package_path(dirs);
    match cache_dir() {
        Some(dir) if std::env::var_os("SECMPC_NO_CACHE").is_none() => loader.with_cache_dir(dir),
        _ => loader,
    }
}

/// Folders given on the command line (`--package-path`), searched first by [`loader`].
static PACKAGE_PATH: OnceLock<Vec<PathBuf>> = OnceLock::new();

/// Sets the folders [`loader`] searches first for `package://` files (once per process; the
/// CLI's `--package-path`). Returns `false` if they were set before.
pub fn set_package_path(dirs: Vec<PathBuf>) -> bool {
    PACKAGE_PATH.set(dirs).is_ok()
}

/// `$XDG_CACHE_HOME/secmpc`, else `$HOME/.cache/secmpc`.
fn cache_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("secmpc"))
}

/// Compiles a `.seq` file (with the standard library).
pub fn compile(path: impl AsRef<Path>) -> Compilation {
    compiler::compile(path.as_ref(), &loader())
}

/// A `.seq` file that did not compile; `Display` shows the rendered diagnostics.
#[derive(Debug, thiserror::Error)]
#[error("{rendered}")]
pub struct CompileError {
    pub rendered: String,
    pub diagnostics: Vec<dsl::Diagnostic>,
}

/// Compiles a `.seq` file, or loads a compiled program (`.json`), into a program.
///
/// # Errors
/// The diagnostics of a file that does not compile, or why a JSON program is invalid.
pub fn compile_file(path: impl AsRef<Path>) -> Result<Program, CompileError> {
    let path = path.as_ref();
    if path.extension().is_some_and(|e| e == "json") {
        let text = std::fs::read_to_string(path).map_err(|e| CompileError {
            rendered: format!("cannot read `{}`: {e}", path.display()),
            diagnostics: Vec::new(),
        })?;
        return Program::from_json(&text)
            .map_err(|e| CompileError { rendered: format!("{}: {e}", path.display()), diagnostics: Vec::new() });
    }
    program_of(compile(path))
}

/// Compiles `.seq` text held in memory, under the file name `name` (with the standard
/// library; relative imports and URDF paths resolve from the working directory).
///
/// # Errors
/// The rendered diagnostics of text that does not compile.
pub fn compile_text(name: &str, text: &str) -> Result<Program, CompileError> {
    let loader = loader().with_file(name, text.as_bytes().to_vec());
    program_of(compiler::compile(Path::new(name), &loader))
}

/// The program of a compilation, or its rendered diagnostics.
fn program_of(c: Compilation) -> Result<Program, CompileError> {
    match c.program {
        Some(p) if !c.has_errors() => Ok(p),
        _ => Err(CompileError {
            rendered: dsl::Renderer::plain().render_all(&c.sources, &c.diagnostics),
            diagnostics: c.diagnostics,
        }),
    }
}
