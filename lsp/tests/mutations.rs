//! Broken documents never crash the server: every example and stdlib module, mutated (byte
//! ranges deleted, duplicated or replaced by punctuation and keywords), is opened, and hover,
//! definition, completion, formatting and symbols are asked at many positions.

use std::path::Path;
use std::str::FromStr;

use lsp_server::{Request, RequestId};
use lsp_types::Uri;
use secmpc_lsp::{LineIndex, Server};
use serde_json::json;

/// A small deterministic generator (xorshift64*), so the test needs no dependency.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 33) as usize % n.max(1)
    }
}

fn corpus() -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut out = Vec::new();
    for dir in ["examples", "stdlib/seq"] {
        let mut files: Vec<_> =
            std::fs::read_dir(root.join(dir)).expect("dir").map(|e| e.expect("entry").path()).collect();
        files.sort();
        out.extend(
            files
                .iter()
                .filter(|p| p.extension().is_some_and(|e| e == "seq"))
                .map(|p| std::fs::read_to_string(p).expect("text")),
        );
    }
    out
}

fn mutate(rng: &mut Rng, text: &str) -> String {
    const INSERTS: [&str; 8] = ["(", "}", "{", ",", "phase", "frame x on", "é", "\n"];
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(3) {
        let at = rng.below(chars.len());
        let len = rng.below(12).min(chars.len() - at);
        match rng.below(3) {
            0 => {
                chars.drain(at..at + len);
            }
            1 => {
                let copy: Vec<char> = chars[at..at + len].to_vec();
                chars.splice(at..at, copy);
            }
            _ => {
                let ins: Vec<char> = INSERTS[rng.below(INSERTS.len())].chars().collect();
                chars.splice(at..at + len, ins);
            }
        }
    }
    chars.into_iter().collect()
}

#[test]
fn mutated_documents_get_answers_not_crashes() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let uri = Uri::from_str("file:///tmp/secmpc-lsp-mutations/doc.seq").expect("uri");
    let mut server = Server::new();
    let mut id = 0;
    for text in corpus() {
        for _ in 0..40 {
            let doc = mutate(&mut rng, &text);
            server.update(uri.clone(), doc.clone());
            let lines = doc.lines().count().max(1);
            for _ in 0..8 {
                let position = json!({ "line": rng.below(lines + 1), "character": rng.below(60) });
                let at = json!({ "textDocument": { "uri": uri.as_str() }, "position": position });
                for method in ["textDocument/hover", "textDocument/definition", "textDocument/completion"] {
                    id += 1;
                    let r = server.request(Request::new(RequestId::from(id), method.to_string(), at.clone()));
                    assert!(r.response_result.is_ok(), "{method} at {position} of\n{doc}");
                }
            }
            for method in ["textDocument/formatting", "textDocument/documentSymbol"] {
                id += 1;
                let p = json!({ "textDocument": { "uri": uri.as_str() }, "options": { "tabSize": 2, "insertSpaces": true } });
                let r = server.request(Request::new(RequestId::from(id), method.to_string(), p));
                assert!(r.response_result.is_ok(), "{method} of\n{doc}");
            }
            // Every diagnostic lies inside the document.
            let published = server.update(uri.clone(), doc.clone());
            let end = LineIndex::new(&doc).whole().end;
            assert!(published.diagnostics.iter().all(|d| d.range.start <= d.range.end && d.range.end <= end));
        }
    }
}
