//! `secmpc lsp`: the `.seq` language server, over stdio with lsp-server and lsp-types.
//!
//! Every open document is compiled from the editor's text (the loader's in-memory overlay)
//! on open and on every change (full sync), and the answers are read from that compilation:
//! diagnostics with their related spans and help, hover, go to definition (the stdlib's
//! sources are written to a read-only cache folder), completion, formatting and document
//! symbols. Names are never re-resolved here: the compiler's name index says what each one
//! refers to. The server depends on the compiler and the stdlib, never on the simulator, so
//! it links no physics engine.

mod convert;
mod features;
mod server;
pub mod transport;

pub use convert::{LineIndex, path_of, uri_of};
pub use server::{Document, Server, capabilities, serve};

/// Runs the server over stdin and stdout until the client sends `exit` or closes the input.
///
/// # Errors
/// A broken protocol (no `initialize` first, no `exit` after `shutdown`).
pub fn run_stdio() -> Result<(), lsp_server::ProtocolError> {
    let (connection, threads) = transport::stdio();
    let result = serve(&connection);
    drop(connection);
    threads.join();
    result
}
