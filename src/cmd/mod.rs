//! One module per subcommand.

pub mod check;
pub mod compile;
pub mod eval;
pub mod fmt;
pub mod timing;
