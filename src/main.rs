//! The `secmpc` command-line tool.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

/// Sequence-of-Constraints MPC: check, compile and run `.seq` skeletons.
#[derive(Debug, Parser)]
#[command(name = "secmpc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// A folder to search for `package://NAME/...` files of robot descriptions (DIR/NAME/...);
    /// repeatable, searched before SECMPC_PACKAGE_PATH and ROS_PACKAGE_PATH.
    #[arg(long = "package-path", value_name = "DIR", global = true)]
    package_path: Vec<std::path::PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check .seq files and report diagnostics.
    Check(cmd::check::CheckArgs),
    /// Rewrite .seq files in the canonical layout.
    Fmt(cmd::fmt::FmtArgs),
    /// Compile a .seq file to a program (or dump an intermediate stage).
    Compile(cmd::compile::CompileArgs),
    /// Run a skeleton against the built-in plant (simulated robot and objects).
    Run(cmd::run::RunArgs),
    /// Evaluate frames and constraints, with Jacobians, at one configuration.
    Eval(cmd::eval::EvalArgs),
    /// Solve a timing-optimal spline problem given as JSON.
    Timing(cmd::timing::TimingArgs),
    /// Reproduce the paper's analytic studies (figures and tables).
    Paper(cmd::paper::PaperArgs),
    /// Run the language server (LSP over stdin and stdout) for editors.
    Lsp,
    /// Explain a diagnostic code at length, with an example.
    Explain(cmd::explain::ExplainArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    secmpc::set_package_path(cli.package_path);
    match cli.command {
        Command::Check(args) => cmd::check::run(&args),
        Command::Fmt(args) => cmd::fmt::run(&args),
        Command::Compile(args) => cmd::compile::run(&args),
        Command::Run(args) => cmd::run::run_cmd(&args),
        Command::Eval(args) => cmd::eval::run(&args),
        Command::Timing(args) => cmd::timing::run(&args),
        Command::Paper(args) => cmd::paper::run(&args),
        Command::Lsp => cmd::lsp::run(),
        Command::Explain(args) => cmd::explain::run(&args),
    }
}
