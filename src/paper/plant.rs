//! Compiling the studies' programs; they run the real controller in
//! [`PerfectTracking`](crate::sim::tracking::PerfectTracking).

use std::path::Path;

use secmpc_runtime::program::Program;

use super::PaperError;

/// Compiles `.seq` text given in memory (with the standard library) under the name `name`.
///
/// # Errors
/// [`PaperError::Compile`] with the rendered diagnostics.
pub(crate) fn compile_text(name: &str, text: &str) -> Result<Program, PaperError> {
    let loader = crate::loader().with_file(name, text.as_bytes().to_vec());
    let c = crate::compiler::compile(Path::new(name), &loader);
    match c.program {
        Some(program) if !c.has_errors() => Ok(program),
        _ => Err(PaperError::Compile(crate::dsl::Renderer::plain().render_all(&c.sources, &c.diagnostics))),
    }
}
