//! `secmpc compile FILE [-o OUT] [--emit ast|typed|program]`.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use secmpc::dsl::Renderer;

/// Arguments of `secmpc compile`.
#[derive(Debug, clap::Args)]
pub struct CompileArgs {
    /// The `.seq` file.
    pub file: PathBuf,
    /// Where to write the output (default: stdout).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// What to emit: the parsed tree, the typed program, or the compiled program (JSON).
    #[arg(long, default_value = "program", value_parser = ["ast", "typed", "program"])]
    pub emit: String,
}

/// Exit 0 on success, 1 on errors (diagnostics on stderr).
pub fn run(args: &CompileArgs) -> ExitCode {
    let c = secmpc::compile(&args.file);
    let renderer = Renderer::new(std::io::stderr().is_terminal());
    eprint!("{}", renderer.render_all(&c.sources, &c.diagnostics));
    let text = match args.emit.as_str() {
        "ast" => match c.root_ast() {
            Some(tree) if c.parsed => serde_json::to_string_pretty(&tree.to_json()).unwrap_or_default(),
            _ => return ExitCode::from(1),
        },
        "typed" => match (&c.checked, c.has_errors()) {
            (Some(t), false) => t.dump(),
            _ => return ExitCode::from(1),
        },
        _ => match &c.program {
            Some(p) => p.to_json(),
            None => return ExitCode::from(1),
        },
    };
    match &args.output {
        Some(path) => {
            if let Err(e) = std::fs::write(path, text + "\n") {
                eprintln!("error: cannot write `{}`: {e}", path.display());
                return ExitCode::from(1);
            }
        }
        None => super::emit(&(text + "\n")),
    }
    ExitCode::SUCCESS
}
