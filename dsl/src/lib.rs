//! The `.seq` language: grammar, spanned AST, parser, diagnostics and formatter.
//!
//! `parse` turns text into an [`ast::File`]; every node carries a [`span::Span`]. Problems are
//! [`diag::Diagnostic`] values, rendered in one place ([`diag::Renderer`]). [`fmt::format`]
//! prints the canonical layout.

pub mod ast;
pub mod diag;
pub mod explain;
pub mod fmt;
pub mod parse;
pub mod span;

pub use diag::{Diagnostic, Renderer, Severity};
pub use parse::{parse, parse_bytes};
pub use span::{FileId, SourceMap, Span};
