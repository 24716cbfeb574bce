//! The server's state (open documents and their compilations) and the dispatch of requests
//! and notifications to the features.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use lsp_server::{Connection, ErrorCode, Message, Notification, ProtocolError, Request, RequestId, Response};
use lsp_types::{
    CompletionOptions, DiagnosticRelatedInformation, DiagnosticSeverity, HoverProviderCapability, Location,
    NumberOrString, OneOf, PublishDiagnosticsParams, ServerCapabilities, TextDocumentSyncCapability,
    TextDocumentSyncKind, Uri,
};
use secmpc_compiler::{Compilation, Loader, compile};
use secmpc_dsl::{Diagnostic, FileId, Span};
use serde::de::DeserializeOwned;

use crate::convert::{LineIndex, path_of, uri_of};
use crate::features;

/// What the server offers: full text sync, hover, definition, completion, formatting and
/// document symbols.
pub fn capabilities() -> ServerCapabilities {
    ServerCapabilities {
        text_document_sync: Some(TextDocumentSyncCapability::Kind(TextDocumentSyncKind::FULL)),
        hover_provider: Some(HoverProviderCapability::Simple(true)),
        definition_provider: Some(OneOf::Left(true)),
        completion_provider: Some(CompletionOptions {
            trigger_characters: Some(vec![".".into(), "(".into(), ",".into()]),
            ..CompletionOptions::default()
        }),
        document_formatting_provider: Some(OneOf::Left(true)),
        document_symbol_provider: Some(OneOf::Left(true)),
        ..ServerCapabilities::default()
    }
}

/// Runs the server on a connection until `shutdown` and `exit` (or until the client goes).
///
/// # Errors
/// A broken protocol: no `initialize` first, or no `exit` after `shutdown`.
pub fn serve(connection: &Connection) -> Result<(), ProtocolError> {
    let caps = serde_json::to_value(capabilities()).unwrap_or_default();
    connection.initialize(caps)?;
    let mut server = Server::new();
    for msg in &connection.receiver {
        let reply: Vec<Message> = match msg {
            Message::Request(req) => {
                if connection.handle_shutdown(&req)? {
                    return Ok(());
                }
                vec![server.request(req).into()]
            }
            Message::Notification(n) if n.method == "exit" => return Ok(()),
            Message::Notification(n) => server.notification(n).into_iter().map(Into::into).collect(),
            Message::Response(_) => Vec::new(),
        };
        for m in reply {
            if connection.sender.send(m).is_err() {
                return Ok(());
            }
        }
    }
    Ok(())
}

/// One open document and what compiling it produced.
#[derive(Debug)]
pub struct Document {
    pub uri: Uri,
    /// The path it is compiled under (imports are relative to it).
    pub path: PathBuf,
    pub text: String,
    pub compilation: Compilation,
}

impl Document {
    /// The root file's id in the compilation.
    pub fn root(&self) -> Option<FileId> {
        self.compilation
            .files
            .last()
            .map(|(id, _)| *id)
            .or_else(|| self.compilation.sources.files().next().map(|(id, _)| id))
    }
}

/// The server: open documents, compiled from the editor's text.
#[derive(Debug)]
pub struct Server {
    docs: HashMap<String, Document>,
    /// The stdlib, plus every open document as an in-memory file.
    loader: Loader,
    /// Where the stdlib sources are written for go-to-definition (once, on demand).
    std_dir: Option<PathBuf>,
}

impl Default for Server {
    fn default() -> Self {
        Self::new()
    }
}

impl Server {
    /// A server with no open documents.
    pub fn new() -> Self {
        Self {
            docs: HashMap::new(),
            loader: Loader::new().with_std(secmpc_stdlib::SEQ_MODULES, secmpc_stdlib::FILES),
            std_dir: None,
        }
    }

    /// Opens or replaces a document and compiles it; returns its diagnostics to publish.
    pub fn update(&mut self, uri: Uri, text: String) -> PublishDiagnosticsParams {
        let path = path_of(&uri);
        self.loader = std::mem::take(&mut self.loader).with_file(path.clone(), text.clone().into_bytes());
        let compilation = compile(&path, &self.loader);
        let doc = Document { uri: uri.clone(), path, text, compilation };
        let diagnostics = self.diagnostics(&doc);
        self.docs.insert(uri.as_str().to_string(), doc);
        PublishDiagnosticsParams { uri, diagnostics, version: None }
    }

    /// Closes a document: it is read from disk again, and its diagnostics are cleared.
    pub fn close(&mut self, uri: Uri) -> PublishDiagnosticsParams {
        if let Some(doc) = self.docs.remove(uri.as_str()) {
            self.loader = std::mem::take(&mut self.loader).without_file(&doc.path);
        }
        PublishDiagnosticsParams { uri, diagnostics: Vec::new(), version: None }
    }

    /// An open document.
    pub fn document(&self, uri: &Uri) -> Option<&Document> {
        self.docs.get(uri.as_str())
    }

    /// Handles a notification; returns the diagnostics to publish, if any.
    pub fn notification(&mut self, n: Notification) -> Option<Notification> {
        use lsp_types::notification::{
            DidChangeTextDocument, DidCloseTextDocument, DidOpenTextDocument, Notification as _, PublishDiagnostics,
        };
        let publish = match n.method.as_str() {
            DidOpenTextDocument::METHOD => {
                let p: lsp_types::DidOpenTextDocumentParams = params(n.params).ok()?;
                self.update(p.text_document.uri, p.text_document.text)
            }
            DidChangeTextDocument::METHOD => {
                let p: lsp_types::DidChangeTextDocumentParams = params(n.params).ok()?;
                let text = p.content_changes.into_iter().last()?.text;
                self.update(p.text_document.uri, text)
            }
            DidCloseTextDocument::METHOD => {
                let p: lsp_types::DidCloseTextDocumentParams = params(n.params).ok()?;
                self.close(p.text_document.uri)
            }
            _ => return None,
        };
        Some(Notification::new(PublishDiagnostics::METHOD.to_string(), publish))
    }

    /// Answers a request: a result, `null` when there is nothing to say (an unknown document,
    /// a position outside it), or an error for an unknown method or bad parameters.
    pub fn request(&mut self, req: Request) -> Response {
        use lsp_types::request::{
            Completion, DocumentSymbolRequest, Formatting, GotoDefinition, HoverRequest, Request as _,
        };
        let Request { id, method, params: p } = req;
        let result = match method.as_str() {
            HoverRequest::METHOD => self.answer(p, |s, q: lsp_types::HoverParams| {
                let pos = q.text_document_position_params;
                let doc = s.document(&pos.text_document.uri)?;
                features::hover(doc, LineIndex::new(&doc.text).offset(pos.position)?)
            }),
            GotoDefinition::METHOD => self.answer(p, |s, q: lsp_types::GotoDefinitionParams| {
                let pos = q.text_document_position_params;
                let offset = LineIndex::new(&s.document(&pos.text_document.uri)?.text).offset(pos.position)?;
                s.definition(&pos.text_document.uri, offset).map(lsp_types::GotoDefinitionResponse::Scalar)
            }),
            Completion::METHOD => self.answer(p, |s, q: lsp_types::CompletionParams| {
                let pos = q.text_document_position;
                let doc = s.document(&pos.text_document.uri)?;
                let offset = LineIndex::new(&doc.text).offset(pos.position)?;
                Some(lsp_types::CompletionResponse::Array(features::completion(doc, offset)))
            }),
            Formatting::METHOD => self.answer(p, |s, q: lsp_types::DocumentFormattingParams| {
                features::formatting(s.document(&q.text_document.uri)?)
            }),
            DocumentSymbolRequest::METHOD => self.answer(p, |s, q: lsp_types::DocumentSymbolParams| {
                Some(lsp_types::DocumentSymbolResponse::Nested(features::symbols(s.document(&q.text_document.uri)?)))
            }),
            _ => Err((ErrorCode::MethodNotFound, format!("unknown method `{method}`"))),
        };
        respond(id, result)
    }

    /// Decodes the parameters and runs `f`; `None` becomes `null`.
    fn answer<P: DeserializeOwned, R: serde::Serialize>(
        &mut self,
        p: serde_json::Value,
        f: impl FnOnce(&mut Self, P) -> Option<R>,
    ) -> Result<serde_json::Value, (ErrorCode, String)> {
        let p = params(p).map_err(|e| (ErrorCode::InvalidParams, e))?;
        Ok(f(self, p).and_then(|r| serde_json::to_value(r).ok()).unwrap_or_default())
    }

    /// Where the name at `offset` of a document is defined.
    pub fn definition(&mut self, uri: &Uri, offset: usize) -> Option<Location> {
        let doc = self.docs.get(uri.as_str())?;
        let u = doc.compilation.index.use_at(doc.root()?, u32::try_from(offset).ok()?)?.clone();
        if let secmpc_compiler::index::Target::File(path) = &u.target {
            let uri = self.file_uri(path.to_str()?)?;
            return Some(Location { uri, range: lsp_types::Range::default() });
        }
        self.location(uri, u.def)
    }

    /// The location of a span of a document's compilation.
    pub fn location(&mut self, doc_uri: &Uri, span: Span) -> Option<Location> {
        let doc = self.docs.get(doc_uri.as_str())?;
        let file = doc.compilation.sources.get(span.file)?;
        let range = LineIndex::new(&file.text).range(span.start, span.end);
        let uri = if Some(span.file) == doc.root() { doc.uri.clone() } else { self.file_uri(&file.name.clone())? };
        Some(Location { uri, range })
    }

    /// The URI of a file as the compiler names it: a path, or `std/…` for the stdlib (written
    /// to a read-only cache folder on first use).
    fn file_uri(&mut self, name: &str) -> Option<Uri> {
        match name.strip_prefix(secmpc_compiler::load::STD_PREFIX) {
            Some(rest) => uri_of(&self.std_dir()?.join(rest)),
            None => {
                let path = Path::new(name);
                uri_of(&std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()))
            }
        }
    }

    /// The folder holding the stdlib's sources, written on first use.
    fn std_dir(&mut self) -> Option<PathBuf> {
        if self.std_dir.is_none() {
            let dir = std::env::temp_dir().join(format!("secmpc-std-{}", env!("CARGO_PKG_VERSION")));
            let modules = secmpc_stdlib::SEQ_MODULES.iter().map(|(n, t)| (format!("{n}.seq"), *t));
            let files = secmpc_stdlib::FILES.iter().map(|(n, t)| ((*n).to_string(), *t));
            for (name, text) in modules.chain(files) {
                write_read_only(&dir.join(name), text).ok()?;
            }
            self.std_dir = Some(dir);
        }
        self.std_dir.clone()
    }

    /// A document's diagnostics in LSP form. Those in other files (an import) are shown at the
    /// start of the document, with their location in the message.
    fn diagnostics(&mut self, doc: &Document) -> Vec<lsp_types::Diagnostic> {
        let c = &doc.compilation;
        let root = doc.root();
        let index = LineIndex::new(&doc.text);
        c.diagnostics.iter().map(|d| self.diagnostic(doc, d, root, &index)).collect()
    }

    fn diagnostic(
        &mut self,
        doc: &Document,
        d: &Diagnostic,
        root: Option<FileId>,
        index: &LineIndex<'_>,
    ) -> lsp_types::Diagnostic {
        let c = &doc.compilation;
        let here = Some(d.primary.span.file) == root;
        let range =
            if here { index.range(d.primary.span.start, d.primary.span.end) } else { lsp_types::Range::default() };
        let mut message =
            if here { d.message.clone() } else { format!("{}: {}", c.sources.location(d.primary.span), d.message) };
        if !d.primary.message.is_empty() && here {
            message.push_str(&format!(" ({})", d.primary.message));
        }
        if let Some(h) = &d.help {
            message.push_str(&format!("\nhelp: {h}"));
        }
        // Labels in other files (a stdlib macro's definition) point into them.
        let mut related = Vec::new();
        for l in &d.secondary {
            let location = if Some(l.span.file) == root {
                Some(Location { uri: doc.uri.clone(), range: index.range(l.span.start, l.span.end) })
            } else {
                c.sources.get(l.span.file).and_then(|f| {
                    let range = LineIndex::new(&f.text).range(l.span.start, l.span.end);
                    self.file_uri(&f.name).map(|uri| Location { uri, range })
                })
            };
            if let Some(location) = location {
                related.push(DiagnosticRelatedInformation { location, message: l.message.clone() });
            }
        }
        lsp_types::Diagnostic {
            range,
            severity: Some(if d.is_error() { DiagnosticSeverity::ERROR } else { DiagnosticSeverity::WARNING }),
            code: Some(NumberOrString::String(d.code.to_string())),
            source: Some("secmpc".into()),
            message,
            related_information: (!related.is_empty()).then_some(related),
            ..lsp_types::Diagnostic::default()
        }
    }
}

/// Writes `text` to `path` unless it is there already, and makes the file read-only.
fn write_read_only(path: &Path, text: &str) -> std::io::Result<()> {
    if std::fs::read_to_string(path).is_ok_and(|t| t == text) {
        return Ok(());
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    if let Ok(meta) = std::fs::metadata(path) {
        let mut perms = meta.permissions();
        #[allow(clippy::permissions_set_readonly_false)]
        perms.set_readonly(false);
        std::fs::set_permissions(path, perms)?;
    }
    std::fs::write(path, text)?;
    let mut perms = std::fs::metadata(path)?.permissions();
    perms.set_readonly(true);
    std::fs::set_permissions(path, perms)
}

fn params<P: DeserializeOwned>(p: serde_json::Value) -> Result<P, String> {
    serde_json::from_value(p).map_err(|e| format!("bad parameters: {e}"))
}

fn respond(id: RequestId, result: Result<serde_json::Value, (ErrorCode, String)>) -> Response {
    match result {
        Ok(v) => Response { id, response_result: Ok(v) },
        Err((code, message)) => Response::new_err(id, code as i32, message),
    }
}
