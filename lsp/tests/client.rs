//! An LSP client drives the server on in-memory channels: initialize, didOpen with an error,
//! didChange fixing it, hover, definition, completion, formatting, document symbols, and
//! shutdown/exit; malformed requests get errors and broken documents empty answers.

use std::str::FromStr;
use std::thread;
use std::time::Duration;

use lsp_server::{Connection, ErrorCode, Message, Notification, Request, RequestId, Response};
use lsp_types::Uri;
use serde_json::{Value, json};

/// The fixed program: push.seq with a local macro, a `let`, a DOF and a restart.
const FIXED: &str = r#"import std.push

robot panda = urdf("std/robots/panda.urdf") home (0, -0.3, 0, -2.2, 0, 1.9, 0.785)
frame stick on panda.hand at (0, 0, 0.25) shape capsule(radius: 0.01, length: 0.5)
frame tip on stick at (0, 0, 0.25)
frame table on world at (0.5, 0, -0.025) shape box(1.2, 1.2, 0.05)

object red shape box(0.06, 0.06, 0.06) at (0.5, 0.05, 0.03) rpy(0, 0, 0.927)
object green shape box(0.06, 0.06, 0.06) at (0.65, 0.25, 0.03) rpy(0, 0, 0.927)

skeleton {
  push(tool: tip, object: red, target: green)
}

scenario target_moved {
  when enter push.slide after 0.2 move(green, to: (0.7, 0.1, 0.03))
}
"#;

struct Client {
    conn: Connection,
    server: Option<thread::JoinHandle<Result<(), lsp_server::ProtocolError>>>,
    next_id: i32,
    /// Notifications received while waiting for responses.
    notifications: Vec<Notification>,
}

impl Client {
    fn start() -> Client {
        let (server_side, client_side) = Connection::memory();
        let server = thread::spawn(move || secmpc_lsp::serve(&server_side));
        let mut c = Client { conn: client_side, server: Some(server), next_id: 0, notifications: Vec::new() };
        let caps = c.request("initialize", json!({ "capabilities": {} }));
        assert!(caps.response_result.is_ok(), "{caps:?}");
        c.notify("initialized", json!({}));
        c
    }

    fn send(&self, m: Message) {
        self.conn.sender.send(m).expect("server is running");
    }

    fn notify(&self, method: &str, params: Value) {
        self.send(Notification::new(method.to_string(), params).into());
    }

    fn request(&mut self, method: &str, params: Value) -> Response {
        self.next_id += 1;
        let id = RequestId::from(self.next_id);
        self.send(Request::new(id.clone(), method.to_string(), params).into());
        loop {
            match self.conn.receiver.recv_timeout(Duration::from_secs(30)).expect("an answer") {
                Message::Response(r) if r.id == id => return r,
                Message::Notification(n) => self.notifications.push(n),
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    /// The result of a request that must succeed.
    fn result(&mut self, method: &str, params: Value) -> Value {
        match self.request(method, params).response_result {
            Ok(v) => v,
            Err(e) => panic!("{method}: {e:?}"),
        }
    }

    fn error_code(&mut self, method: &str, params: Value) -> i32 {
        match self.request(method, params).response_result {
            Ok(v) => panic!("{method}: expected an error, got {v}"),
            Err(e) => e.code,
        }
    }

    /// The next publishDiagnostics for `uri`.
    fn diagnostics(&mut self, uri: &str) -> Vec<Value> {
        loop {
            if let Some(i) = self.notifications.iter().position(|n| n.method == "textDocument/publishDiagnostics") {
                let n = self.notifications.remove(i);
                if n.params["uri"] == uri {
                    return n.params["diagnostics"].as_array().cloned().unwrap_or_default();
                }
                continue;
            }
            match self.conn.receiver.recv_timeout(Duration::from_secs(30)).expect("diagnostics") {
                Message::Notification(n) => self.notifications.push(n),
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    fn shutdown(mut self) {
        let r = self.request("shutdown", Value::Null);
        assert!(r.response_result.is_ok());
        self.notify("exit", Value::Null);
        let server = self.server.take().expect("running");
        assert!(server.join().expect("no panic").is_ok());
    }
}

fn pos(text: &str, needle: &str, plus: usize) -> Value {
    let at = text.find(needle).unwrap_or_else(|| panic!("no {needle}")) + plus;
    let line = text[..at].matches('\n').count();
    let col = at - text[..at].rfind('\n').map_or(0, |i| i + 1);
    json!({ "line": line, "character": col })
}

fn at(uri: &str, text: &str, needle: &str, plus: usize) -> Value {
    json!({ "textDocument": { "uri": uri }, "position": pos(text, needle, plus) })
}

const URI: &str = "file:///tmp/secmpc-lsp-test/push.seq";

#[test]
fn a_session_from_initialize_to_exit() {
    let mut c = Client::start();
    // didOpen with an error: a misspelt object.
    let broken = format!("{FIXED}\nlet lift = pos(rde)\n");
    c.notify(
        "textDocument/didOpen",
        json!({ "textDocument": { "uri": URI, "languageId": "seq", "version": 1, "text": broken } }),
    );
    let diags = c.diagnostics(URI);
    assert_eq!(diags.len(), 1, "{diags:?}");
    assert_eq!(diags[0]["code"], "unknown-name");
    assert_eq!(diags[0]["range"]["start"], pos(&broken, "rde", 0));
    assert!(diags[0]["message"].as_str().is_some_and(|m| m.contains("help: did you mean `red`?")), "{}", diags[0]);

    // didChange fixing it: the diagnostics are cleared.
    c.notify(
        "textDocument/didChange",
        json!({ "textDocument": { "uri": URI, "version": 2 }, "contentChanges": [{ "text": FIXED }] }),
    );
    assert_eq!(c.diagnostics(URI), Vec::<Value>::new());

    // Hover: a stdlib macro's signature and doc comment; a frame; a robot link's joint; a type.
    let h = c.result("textDocument/hover", at(URI, FIXED, "push(tool", 1));
    let text = h["contents"]["value"].as_str().unwrap_or_default();
    assert!(text.contains("macro push(tool: frame, object: object, target: object, standoff = 0.03"), "{text}");
    assert!(text.contains("push an object with a tool until it touches a target object"), "{text}");
    let h = c.result("textDocument/hover", at(URI, FIXED, "on stick", 4));
    let text = h["contents"]["value"].as_str().unwrap_or_default();
    assert!(
        text.contains("frame stick on panda.hand") && text.contains("capsule(radius: 0.01, length: 0.5)"),
        "{text}"
    );
    let h = c.result("textDocument/hover", at(URI, FIXED, "panda.hand", 7));
    let text = h["contents"]["value"].as_str().unwrap_or_default();
    assert!(text.contains("frame panda.hand on panda.flange") && text.contains("no joint: fixed"), "{text}");
    let h = c.result("textDocument/hover", at(URI, FIXED, "(0.7, 0.1", 2));
    assert!(h["contents"]["value"].as_str().is_some_and(|t| t.contains("scalar")), "{h}");

    // Definition: a local frame; a stdlib macro (a read-only cached file); a restart-free
    // named parameter; the robot's URDF.
    let d = c.result("textDocument/definition", at(URI, FIXED, "tool: tip", 7));
    assert_eq!(d["uri"], URI);
    assert_eq!(d["range"]["start"], pos(FIXED, "tip on stick", 0));
    let d = c.result("textDocument/definition", at(URI, FIXED, "push(tool", 0));
    let file = d["uri"].as_str().and_then(|u| u.strip_prefix("file://")).expect("a file uri").to_string();
    let text = std::fs::read_to_string(&file).expect("the cached stdlib source");
    assert!(text.contains("macro push("), "{file}");
    assert!(std::fs::metadata(&file).expect("exists").permissions().readonly());
    let line = d["range"]["start"]["line"].as_u64().expect("line") as usize;
    assert!(text.lines().nth(line).is_some_and(|l| l.starts_with("macro push(")));
    let d = c.result("textDocument/definition", at(URI, FIXED, "std/robots", 1));
    assert!(d["uri"].as_str().is_some_and(|u| u.ends_with("robots/panda.urdf")), "{d}");

    // Completion: macro parameters by name, option names, actions, names and built-ins.
    let labels = |v: &Value| -> Vec<String> {
        v.as_array().into_iter().flatten().filter_map(|i| i["label"].as_str().map(String::from)).collect()
    };
    let comp = c.result("textDocument/completion", at(URI, FIXED, "object: red", 0));
    let l = labels(&comp);
    for want in ["tool", "standoff", "lift", "red", "tip", "panda", "pos", "distance"] {
        assert!(l.contains(&want.to_string()), "{want} missing from {l:?}");
    }
    let pos_item = comp.as_array().into_iter().flatten().find(|i| i["label"] == "distance").expect("distance");
    assert_eq!(pos_item["detail"], "distance(frame, frame)");
    let with_options = FIXED.replace("skeleton {", "options {\n  \n}\n\nskeleton {");
    c.notify(
        "textDocument/didChange",
        json!({ "textDocument": { "uri": URI, "version": 3 }, "contentChanges": [{ "text": with_options }] }),
    );
    c.diagnostics(URI);
    let l = labels(&c.result("textDocument/completion", at(URI, &with_options, "options {\n ", 13)));
    assert!(l.contains(&"horizon".to_string()) && l.contains(&"alpha".to_string()), "{l:?}");
    let l = labels(&c.result("textDocument/completion", at(URI, &with_options, "  when", 2)));
    assert!(l.contains(&"shove".to_string()) && l.contains(&"move".to_string()), "{l:?}");

    // Formatting: the formatter's output as one edit.
    let messy = FIXED.replace("frame tip on stick at (0, 0, 0.25)", "frame   tip on stick at (0,0,0.25)");
    c.notify(
        "textDocument/didChange",
        json!({ "textDocument": { "uri": URI, "version": 4 }, "contentChanges": [{ "text": messy }] }),
    );
    c.diagnostics(URI);
    let edits = c.result(
        "textDocument/formatting",
        json!({ "textDocument": { "uri": URI }, "options": { "tabSize": 2, "insertSpaces": true } }),
    );
    let edits = edits.as_array().cloned().unwrap_or_default();
    assert_eq!(edits.len(), 1);
    assert_eq!(edits[0]["newText"], FIXED);

    // Document symbols: the scene, the skeleton, the scenario.
    let syms = c.result("textDocument/documentSymbol", json!({ "textDocument": { "uri": URI } }));
    let names =
        labels(&Value::Array(syms.as_array().into_iter().flatten().map(|s| json!({ "label": s["name"] })).collect()));
    for want in ["robot panda", "frame tip", "object red", "skeleton", "scenario target_moved"] {
        assert!(names.contains(&want.to_string()), "{want} missing from {names:?}");
    }
    c.shutdown();
}

#[test]
fn a_local_macro_gets_symbols_with_phases_and_restarts_resolve() {
    let mut c = Client::start();
    let text = "robot bot = point(1)\n\n// Goes up.\nmacro up(goal: scalar, step = 0.1) {\n  dof d: scalar = 0\n  phase rise {\n    waypoint pos(bot.body).x == goal + d\n  }\n  phase hold {\n    waypoint pos(bot.body).x == goal\n    restart rise\n  }\n}\n\nskeleton {\n  up(goal: 1)\n}\n";
    let uri = "untitled:Untitled-1";
    c.notify(
        "textDocument/didOpen",
        json!({ "textDocument": { "uri": uri, "languageId": "seq", "version": 1, "text": text } }),
    );
    let diags = c.diagnostics(uri);
    assert!(diags.iter().all(|d| d["severity"] != 1), "{diags:?}");
    let syms = c.result("textDocument/documentSymbol", json!({ "textDocument": { "uri": uri } }));
    let m = syms
        .as_array()
        .into_iter()
        .flatten()
        .find(|s| s["name"].as_str().is_some_and(|n| n.starts_with("macro up")))
        .expect("macro");
    let kids: Vec<&str> = m["children"].as_array().into_iter().flatten().filter_map(|k| k["name"].as_str()).collect();
    assert_eq!(kids, ["phase rise", "phase hold"]);
    let d = c.result("textDocument/definition", at(uri, text, "restart rise", 9));
    assert_eq!(d["uri"], uri);
    assert_eq!(d["range"]["start"], pos(text, "rise {", 0));
    let d = c.result("textDocument/definition", at(uri, text, "+ d", 2));
    assert_eq!(d["range"]["start"], pos(text, "d: scalar", 0));
    let h = c.result("textDocument/hover", at(uri, text, "up(goal: 1)", 0));
    assert!(
        h["contents"]["value"]
            .as_str()
            .is_some_and(|t| t.contains("macro up(goal: scalar, step = 0.1)") && t.contains("Goes up.")),
        "{h}"
    );
    let h = c.result("textDocument/hover", at(uri, text, "bot.body", 5));
    assert!(h["contents"]["value"].as_str().is_some_and(|t| t.contains("joint `bot.x`: Prismatic")), "{h}");
    let h = c.result("textDocument/hover", at(uri, text, "goal: 1", 0));
    assert!(h["contents"]["value"].as_str().is_some_and(|t| t.contains("goal: scalar")), "{h}");
    c.shutdown();
}

#[test]
fn malformed_requests_and_broken_documents_get_errors_or_empty_answers() {
    let mut c = Client::start();
    assert_eq!(c.error_code("textDocument/unknownThing", json!({})), ErrorCode::MethodNotFound as i32);
    assert_eq!(c.error_code("textDocument/hover", json!({ "nonsense": true })), ErrorCode::InvalidParams as i32);
    assert_eq!(c.error_code("textDocument/definition", json!([1, 2, 3])), ErrorCode::InvalidParams as i32);
    // An unknown document, positions outside the document: null.
    assert_eq!(c.result("textDocument/hover", at("file:///nowhere.seq", "x", "x", 0)), Value::Null);
    c.notify(
        "textDocument/didOpen",
        json!({ "textDocument": { "uri": URI, "languageId": "seq", "version": 1, "text": FIXED } }),
    );
    c.diagnostics(URI);
    let far = json!({ "textDocument": { "uri": URI }, "position": { "line": 9999, "character": 0 } });
    assert_eq!(c.result("textDocument/hover", far.clone()), Value::Null);
    assert_eq!(c.result("textDocument/definition", far.clone()), Value::Null);
    assert_eq!(c.result("textDocument/completion", far), Value::Null);
    let wide = json!({ "textDocument": { "uri": URI }, "position": { "line": 0, "character": u32::MAX } });
    assert!(c.request("textDocument/hover", wide).response_result.is_ok());
    // Bad notifications are ignored.
    c.notify("textDocument/didChange", json!({ "bogus": 1 }));
    c.notify("$/unknownNotification", json!(null));
    // A broken document: a syntax error keeps the other items (symbols), formatting gives
    // nothing, and every position answers without a crash.
    let broken = FIXED.replace("frame tip on stick at (0, 0, 0.25)", "frame tip on stick at (0, 0,");
    c.notify(
        "textDocument/didChange",
        json!({ "textDocument": { "uri": URI, "version": 2 }, "contentChanges": [{ "text": broken }] }),
    );
    let diags = c.diagnostics(URI);
    assert_eq!(diags.iter().map(|d| d["code"].clone()).collect::<Vec<_>>(), [json!("syntax")]);
    assert_eq!(
        c.result(
            "textDocument/formatting",
            json!({ "textDocument": { "uri": URI }, "options": { "tabSize": 2, "insertSpaces": true } })
        ),
        Value::Null
    );
    let syms = c.result("textDocument/documentSymbol", json!({ "textDocument": { "uri": URI } }));
    assert!(syms.as_array().is_some_and(|s| s.iter().any(|s| s["name"] == "scenario target_moved")), "{syms}");
    let lines = broken.lines().count();
    for line in 0..lines {
        for character in [0, 5, 17, 40] {
            let p = json!({ "textDocument": { "uri": URI }, "position": { "line": line, "character": character } });
            for m in ["textDocument/hover", "textDocument/definition", "textDocument/completion"] {
                assert!(c.request(m, p.clone()).response_result.is_ok(), "{m} at {line}:{character}");
            }
        }
    }
    // Garbage text.
    let garbage: String = (0..2000u32).map(|i| char::from_u32(32 + (i * 7919) % 95).unwrap_or(' ')).collect();
    c.notify(
        "textDocument/didChange",
        json!({ "textDocument": { "uri": URI, "version": 3 }, "contentChanges": [{ "text": garbage }] }),
    );
    assert!(!c.diagnostics(URI).is_empty());
    // didClose clears the diagnostics.
    c.notify("textDocument/didClose", json!({ "textDocument": { "uri": URI } }));
    assert_eq!(c.diagnostics(URI), Vec::<Value>::new());
    c.shutdown();
}

#[test]
fn related_spans_in_the_stdlib_point_into_its_cached_sources() {
    let mut c = Client::start();
    let text = FIXED.replace("target: green)", "target: green, bogus: 1)");
    c.notify(
        "textDocument/didOpen",
        json!({ "textDocument": { "uri": URI, "languageId": "seq", "version": 1, "text": text } }),
    );
    let diags = c.diagnostics(URI);
    let d = diags.iter().find(|d| d["code"] == "unknown-argument").expect("unknown-argument");
    let related = &d["relatedInformation"][0];
    assert_eq!(related["message"], "macro defined here");
    let file = related["location"]["uri"].as_str().and_then(|u| u.strip_prefix("file://")).expect("a file uri");
    let line = related["location"]["range"]["start"]["line"].as_u64().expect("line") as usize;
    let source = std::fs::read_to_string(file).expect("cached stdlib source");
    assert!(source.lines().nth(line).is_some_and(|l| l.starts_with("macro push(")), "{file}:{line}");
    c.shutdown();
}

#[test]
fn uris_name_their_files() {
    let uri = Uri::from_str("file:///tmp/a%20b/c.seq").expect("uri");
    assert_eq!(secmpc_lsp::path_of(&uri), std::path::Path::new("/tmp/a b/c.seq"));
}
