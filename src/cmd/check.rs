//! `secmpc check FILE… [--format json]`: diagnostics for `.seq` files.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::dsl::{Renderer, diag};

/// Arguments of `secmpc check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The `.seq` files to check.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// `human` (rustc-style, on stderr) or `json` (one object per line, on stdout).
    #[arg(long, default_value = "human", value_parser = ["human", "json"])]
    pub format: String,
}

/// Exit 0 when no file has errors (warnings allowed), 1 otherwise.
pub fn run(args: &CheckArgs) -> ExitCode {
    let json = args.format == "json";
    let renderer = Renderer::new(std::io::stderr().is_terminal());
    let mut failed = false;
    let (mut out, mut err) = (std::io::stdout().lock(), std::io::stderr().lock());
    for f in &args.files {
        let c = secmpc::compile(f);
        failed |= c.has_errors();
        if json {
            for d in &c.diagnostics {
                let _ = writeln!(out, "{}", diag::to_json(&c.sources, d));
            }
        } else {
            let _ = write!(err, "{}", renderer.render_all(&c.sources, &c.diagnostics));
        }
    }
    if failed { ExitCode::from(1) } else { ExitCode::SUCCESS }
}
