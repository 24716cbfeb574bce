//! A forgiving stdio transport: LSP's `Content-Length` framing, where a message that is not
//! UTF-8, not JSON or not JSON-RPC gets a JSON-RPC error response (parse error or invalid
//! request) and the server reads on, instead of ending the connection as lsp-server's own
//! stdio transport does.

use std::io::{self, BufRead, Write};
use std::sync::{Arc, Mutex};
use std::thread;

use crossbeam_channel::{Receiver, bounded, unbounded};
use lsp_server::{Connection, ErrorCode, Message};

/// The largest message accepted [bytes]; a longer one ends the connection.
pub const MAX_MESSAGE: usize = 64 << 20;

/// The reader and writer threads of [`stdio`].
#[derive(Debug)]
pub struct IoThreads {
    reader: thread::JoinHandle<()>,
    writer: thread::JoinHandle<()>,
}

impl IoThreads {
    /// Waits for both threads (the reader ends at end of input or after `exit`, the writer
    /// when the server drops its sender).
    pub fn join(self) {
        let _ = self.reader.join();
        let _ = self.writer.join();
    }
}

/// A connection over stdin and stdout.
pub fn stdio() -> (Connection, IoThreads) {
    let out: Arc<Mutex<io::Stdout>> = Arc::new(Mutex::new(io::stdout()));
    let (to_client, from_server) = unbounded::<Message>();
    let writer_out = Arc::clone(&out);
    let writer = thread::spawn(move || write_all(&from_server, &writer_out));
    let (to_server, from_client) = bounded::<Message>(0);
    let reader = thread::spawn(move || {
        let stdin = io::stdin();
        let mut input = stdin.lock();
        loop {
            let decoded = match read_frame(&mut input) {
                Ok(Some(body)) => decode(&body),
                Ok(None) => break,
                Err(Framing::Skip(reason)) => {
                    Err(error_response(serde_json::Value::Null, ErrorCode::ParseError, &reason))
                }
                Err(Framing::Fatal(reason)) => {
                    eprintln!("secmpc lsp: {reason}; closing the connection");
                    break;
                }
            };
            match decoded {
                Ok(msg) => {
                    let exit = matches!(&msg, Message::Notification(n) if n.method == "exit");
                    if to_server.send(msg).is_err() || exit {
                        break;
                    }
                }
                Err(response) => write_raw(&out, &response),
            }
        }
    });
    (Connection { sender: to_client, receiver: from_client }, IoThreads { reader, writer })
}

fn write_all(messages: &Receiver<Message>, out: &Mutex<io::Stdout>) {
    for msg in messages {
        let Ok(mut w) = out.lock() else { return };
        if msg.write(&mut *w).is_err() {
            return;
        }
    }
}

fn write_raw(out: &Mutex<io::Stdout>, body: &str) {
    if let Ok(mut w) = out.lock() {
        let _ = write!(w, "Content-Length: {}\r\n\r\n{body}", body.len()).and_then(|()| w.flush());
    }
}

/// What went wrong reading a frame.
#[derive(Debug, PartialEq)]
pub enum Framing {
    /// A malformed header: answered with a parse error, then the next frame is read.
    Skip(String),
    /// The input cannot be read on (an I/O error, a truncated or oversized body).
    Fatal(String),
}

/// Reads one frame's body; `Ok(None)` at the end of the input.
///
/// # Errors
/// A malformed header block, or input that cannot be read on.
pub fn read_frame(input: &mut impl BufRead) -> Result<Option<Vec<u8>>, Framing> {
    let mut length = None;
    let mut bad = None;
    let mut line = Vec::new();
    let mut any = false;
    loop {
        line.clear();
        let n = input.read_until(b'\n', &mut line).map_err(|e| Framing::Fatal(e.to_string()))?;
        if n == 0 {
            return if any { Err(Framing::Fatal("end of input inside a header".into())) } else { Ok(None) };
        }
        any = true;
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end_matches(['\r', '\n']);
        if text.is_empty() {
            break;
        }
        if let Some((name, value)) = text.split_once(':')
            && name.trim().eq_ignore_ascii_case("content-length")
        {
            length = value.trim().parse::<usize>().ok();
            if length.is_none() {
                bad = Some(format!("bad Content-Length `{}`", value.trim()));
            }
        }
    }
    if let Some(reason) = bad {
        return Err(Framing::Skip(reason));
    }
    let Some(length) = length else { return Err(Framing::Skip("a message without Content-Length".into())) };
    if length > MAX_MESSAGE {
        return Err(Framing::Fatal(format!("a message of {length} bytes is longer than {MAX_MESSAGE}")));
    }
    let mut body = vec![0; length];
    input.read_exact(&mut body).map_err(|e| Framing::Fatal(format!("truncated message: {e}")))?;
    Ok(Some(body))
}

/// A message from a frame's body, or the JSON-RPC error response to send back.
///
/// # Errors
/// The serialised error response: a parse error for a body that is not UTF-8 JSON, an invalid
/// request for JSON that is not a JSON-RPC message.
pub fn decode(body: &[u8]) -> Result<Message, String> {
    let value: serde_json::Value = match std::str::from_utf8(body) {
        Err(e) => {
            return Err(error_response(serde_json::Value::Null, ErrorCode::ParseError, &format!("not UTF-8: {e}")));
        }
        Ok(text) => serde_json::from_str(text)
            .map_err(|e| error_response(serde_json::Value::Null, ErrorCode::ParseError, &format!("not JSON: {e}")))?,
    };
    let id = value.get("id").filter(|id| id.is_number() || id.is_string()).cloned().unwrap_or_default();
    let valid = value.get("jsonrpc").and_then(|v| v.as_str()) == Some("2.0")
        && (value.get("method").is_some_and(serde_json::Value::is_string) || value.get("id").is_some());
    if !valid {
        return Err(error_response(id, ErrorCode::InvalidRequest, "not a JSON-RPC 2.0 message"));
    }
    serde_json::from_value(value).map_err(|e| error_response(id, ErrorCode::InvalidRequest, &e.to_string()))
}

fn error_response(id: serde_json::Value, code: ErrorCode, message: &str) -> String {
    serde_json::json!({ "jsonrpc": "2.0", "id": id, "error": { "code": code as i32, "message": message } }).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_read_and_bad_headers_skipped() {
        let mut input: &[u8] = b"Content-Length: 2\r\n\r\n{}Content-Length: x\r\n\r\nContent-Length: 1\r\n\r\n1";
        assert_eq!(read_frame(&mut input), Ok(Some(b"{}".to_vec())));
        assert!(matches!(read_frame(&mut input), Err(Framing::Skip(_))));
        assert_eq!(read_frame(&mut input), Ok(Some(b"1".to_vec())));
        assert_eq!(read_frame(&mut input), Ok(None));
        let mut truncated: &[u8] = b"Content-Length: 10\r\n\r\n{}";
        assert!(matches!(read_frame(&mut truncated), Err(Framing::Fatal(_))));
    }

    #[test]
    fn bodies_that_are_not_json_rpc_get_error_responses() {
        let code = |body: &[u8]| {
            let e = decode(body).expect_err("an error");
            let v: serde_json::Value = serde_json::from_str(&e).expect("json");
            (v["error"]["code"].as_i64(), v["id"].clone())
        };
        assert_eq!(code(b"\xff\xfe"), (Some(ErrorCode::ParseError as i64), serde_json::Value::Null));
        assert_eq!(code(b"{not json"), (Some(ErrorCode::ParseError as i64), serde_json::Value::Null));
        assert_eq!(code(br#"{"id": 3}"#), (Some(ErrorCode::InvalidRequest as i64), serde_json::json!(3)));
        assert_eq!(code(br#"[1, 2]"#).0, Some(ErrorCode::InvalidRequest as i64));
        let ok = decode(br#"{"jsonrpc": "2.0", "id": 1, "method": "shutdown"}"#);
        assert!(matches!(ok, Ok(Message::Request(r)) if r.method == "shutdown"));
    }
}
