//! Re-checking `examples/push.seq` through the server path: a `didChange` with the full
//! text → compile from the in-memory overlay → LSP diagnostics (the target is < 20 ms).
//!
//! `cargo bench -p secmpc-lsp --bench recheck`

use std::path::Path;

use secmpc_lsp::{Server, uri_of};

fn main() {
    divan::main();
}

#[divan::bench]
fn recheck_push(bencher: divan::Bencher) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/push.seq");
    let text = std::fs::read_to_string(&path).expect("examples/push.seq");
    let uri = uri_of(&std::path::absolute(&path).expect("absolute")).expect("uri");
    let mut server = Server::new();
    server.update(uri.clone(), text.clone());
    bencher.bench_local(|| {
        let published = server.update(uri.clone(), divan::black_box(text.clone()));
        assert!(published.diagnostics.is_empty());
        published
    });
}
