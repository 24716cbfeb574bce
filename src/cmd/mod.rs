//! One module per subcommand.

pub mod check;
pub mod compile;
pub mod eval;
pub mod explain;
pub mod fmt;
pub mod lsp;
pub mod paper;
pub mod run;
pub mod timing;

/// Writes `text` to stdout; a closed pipe (`secmpc compile x.seq | head`) ends output quietly
/// instead of panicking as `print!` would.
pub fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}
