//! `secmpc explain CODE`: the longer explanation of a diagnostic code, with an example.

use std::process::ExitCode;

use secmpc::dsl::explain::{EXPLANATIONS, explain};

/// Arguments of `secmpc explain`.
#[derive(Debug, clap::Args)]
pub struct ExplainArgs {
    /// The code, as in `error[unknown-name]`.
    pub code: String,
}

/// Exit 0 with the explanation on stdout, 2 for a code that does not exist.
pub fn run(args: &ExplainArgs) -> ExitCode {
    let code = args.code.trim().trim_start_matches("error[").trim_start_matches("warning[").trim_end_matches(']');
    match explain(code) {
        Some(e) => {
            super::emit(&e.render());
            ExitCode::SUCCESS
        }
        None => {
            let codes: Vec<&str> = EXPLANATIONS.iter().map(|e| e.code).collect();
            eprintln!("error: `{}` is not a diagnostic code\n\ncodes: {}", args.code, codes.join(", "));
            ExitCode::from(2)
        }
    }
}
