//! `secmpc lsp` over real stdio: malformed frames (not JSON, not UTF-8, not JSON-RPC) get
//! JSON-RPC errors and the session goes on through initialize, didOpen, shutdown and exit.

use std::io::{BufReader, Write};
use std::process::{Command, Stdio};

use serde_json::{Value, json};

fn frame(body: &[u8]) -> Vec<u8> {
    let mut out = format!("Content-Length: {}\r\n\r\n", body.len()).into_bytes();
    out.extend_from_slice(body);
    out
}

#[test]
fn the_stdio_server_answers_garbage_with_errors_and_keeps_going() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_secmpc"))
        .arg("lsp")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn secmpc lsp");
    let mut input = Vec::new();
    input.extend(frame(b"{this is not json"));
    input.extend(frame(b"\xff\xfe\xfd"));
    input.extend(frame(br#"{"jsonrpc": "2.0", "id": 7}"#));
    input.extend(b"Content-Length: nope\r\n\r\n");
    let msg = |v: Value| frame(v.to_string().as_bytes());
    input.extend(msg(json!({ "jsonrpc": "2.0", "id": 1, "method": "initialize", "params": { "capabilities": {} } })));
    input.extend(msg(json!({ "jsonrpc": "2.0", "method": "initialized", "params": {} })));
    input.extend(msg(json!({ "jsonrpc": "2.0", "method": "textDocument/didOpen", "params": {
        "textDocument": { "uri": "file:///tmp/x.seq", "languageId": "seq", "version": 1, "text": "let x = pos(nothing)\n" } } })));
    input.extend(msg(json!({ "jsonrpc": "2.0", "id": 2, "method": "no/such/method", "params": {} })));
    input.extend(msg(json!({ "jsonrpc": "2.0", "id": 3, "method": "shutdown" })));
    input.extend(msg(json!({ "jsonrpc": "2.0", "method": "exit" })));
    child.stdin.take().expect("stdin").write_all(&input).expect("write");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut messages = Vec::new();
    while let Ok(Some(body)) = secmpc::lsp::transport::read_frame(&mut out) {
        messages.push(serde_json::from_slice::<Value>(&body).expect("the server writes JSON"));
    }
    let status = child.wait().expect("exit");
    assert!(status.success(), "{status:?}");
    let errors: Vec<(Value, i64)> =
        messages.iter().filter_map(|m| m["error"]["code"].as_i64().map(|c| (m["id"].clone(), c))).collect();
    assert_eq!(
        errors,
        [(Value::Null, -32700), (Value::Null, -32700), (json!(7), -32600), (Value::Null, -32700), (json!(2), -32601)],
        "{messages:?}"
    );
    assert!(messages.iter().any(|m| m["id"] == 1 && m["result"]["capabilities"]["hoverProvider"] == true));
    let diags = messages.iter().find(|m| m["method"] == "textDocument/publishDiagnostics").expect("diagnostics");
    assert_eq!(diags["params"]["diagnostics"][0]["code"], "unknown-name");
    assert!(messages.iter().any(|m| m["id"] == 3 && m.get("result").is_some()));
}
