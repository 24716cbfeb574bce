//! The VS Code extension's JSON files parse, and its grammar highlights every keyword and
//! built-in function the compiler knows.

use std::path::Path;

fn json(file: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../editors/vscode").join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_extension_files_are_json_and_agree_with_each_other() {
    let package = json("package.json");
    assert_eq!(package["main"], "./extension.js");
    assert_eq!(package["contributes"]["languages"][0]["extensions"][0], ".seq");
    assert_eq!(package["contributes"]["grammars"][0]["scopeName"], "source.seq");
    assert!(package["dependencies"]["vscode-languageclient"].is_string());
    assert_eq!(package["contributes"]["configuration"]["properties"]["secmpc.path"]["default"], "secmpc");
    let config = json("language-configuration.json");
    assert_eq!(config["comments"]["lineComment"], "//");
    let grammar = json("syntaxes/seq.tmLanguage.json");
    assert_eq!(grammar["scopeName"], "source.seq");
}

/// The words of a grammar rule's `match` pattern.
fn words(grammar: &serde_json::Value, rule: &str) -> Vec<String> {
    let r = &grammar["repository"][rule];
    let patterns: Vec<&str> = match r["patterns"].as_array() {
        Some(ps) => ps.iter().filter_map(|p| p["match"].as_str()).collect(),
        None => r["match"].as_str().into_iter().collect(),
    };
    patterns
        .iter()
        .flat_map(|p| p.split(['(', ')', '|', ':', '?', '\\', '<', '=', '!']))
        .filter(|w| !w.is_empty() && *w != "b")
        .map(str::to_string)
        .collect()
}

#[test]
fn the_grammar_knows_every_keyword_and_built_in() {
    let grammar = json("syntaxes/seq.tmLanguage.json");
    let keywords = words(&grammar, "keywords");
    for k in secmpc_dsl::parse::KEYWORDS.iter().chain(&["object", "event"]) {
        assert!(keywords.iter().any(|w| w == k), "keyword `{k}` is not highlighted: {keywords:?}");
    }
    let builtins = words(&grammar, "builtins");
    for b in secmpc_compiler::expr::BUILTINS.iter().chain(secmpc_compiler::clearance::CLEARANCES) {
        assert!(builtins.iter().any(|w| w == b), "built-in `{b}` is not highlighted: {builtins:?}");
    }
}
