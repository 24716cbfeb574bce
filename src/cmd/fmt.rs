//! `secmpc fmt FILE… [--check]`: rewrite `.seq` files in the canonical layout.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::dsl::fmt::{FormatError, format_source};
use secmpc::dsl::{Renderer, SourceMap, parse};

/// Arguments of `secmpc fmt`.
#[derive(Debug, clap::Args)]
pub struct FmtArgs {
    /// The `.seq` files to format in place.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Do not write; exit 1 if a file would change.
    #[arg(long)]
    pub check: bool,
}

/// Exit 0 when every file is (or now is) formatted, 1 on a parse error or, with `--check`,
/// when a file would change.
pub fn run(args: &FmtArgs) -> ExitCode {
    let renderer = Renderer::new(std::io::stderr().is_terminal());
    let mut status = ExitCode::SUCCESS;
    for path in &args.files {
        let mut sources = SourceMap::new();
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("error: cannot read `{}`: {e}", path.display());
                status = ExitCode::from(1);
                continue;
            }
        };
        let id = sources.add(path.display().to_string(), String::from_utf8_lossy(&bytes).into_owned());
        let text = match std::str::from_utf8(&bytes) {
            Ok(t) => t,
            Err(e) => {
                eprint!("{}", renderer.render_all(&sources, &[parse::utf8_error(id, &e)]));
                status = ExitCode::from(1);
                continue;
            }
        };
        // Never write a file whose meaning would change.
        let formatted = match format_source(id, text) {
            Ok(f) => f,
            Err(FormatError::Syntax(diags)) => {
                eprint!("{}", renderer.render_all(&sources, &diags));
                status = ExitCode::from(1);
                continue;
            }
            Err(FormatError::ChangesMeaning) => {
                eprintln!("error: formatting `{}` would change its meaning; please report this", path.display());
                status = ExitCode::from(1);
                continue;
            }
        };
        if formatted == text {
            continue;
        }
        if args.check {
            eprintln!("would reformat {}", path.display());
            status = ExitCode::from(1);
        } else if let Err(e) = std::fs::write(path, formatted) {
            eprintln!("error: cannot write `{}`: {e}", path.display());
            status = ExitCode::from(1);
        }
    }
    status
}
