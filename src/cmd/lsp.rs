//! `secmpc lsp`: the language server over stdin and stdout (see the `secmpc-lsp` crate).

use std::process::ExitCode;

/// Exit 0 after `shutdown` and `exit` (or when the client closes the input), 1 on a broken
/// protocol.
pub fn run() -> ExitCode {
    match secmpc::lsp::run_stdio() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("secmpc lsp: {e}");
            ExitCode::from(1)
        }
    }
}
