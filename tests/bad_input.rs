//! Hostile inputs: each gets a clear diagnostic, never a panic or a stack overflow.

use std::path::Path;

fn check(bytes: Vec<u8>) -> Vec<&'static str> {
    let loader = secmpc::loader().with_file("input.seq", bytes);
    let c = secmpc::compiler::compile(Path::new("input.seq"), &loader);
    c.diagnostics.iter().map(|d| d.code).collect()
}

#[test]
fn an_empty_file_is_clean() {
    assert!(check(Vec::new()).is_empty());
}

#[test]
fn binary_garbage_is_a_syntax_error() {
    let bytes: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 & 0x7f).collect();
    let codes = check(bytes);
    assert!(codes == ["syntax"] || codes == ["invalid-utf8"], "{codes:?}");
}

#[test]
fn non_utf8_bytes_are_reported() {
    assert_eq!(check(b"let x = 1\n\xff\xfe".to_vec()), ["invalid-utf8"]);
}

#[test]
fn ten_megabytes_are_checked() {
    let mut text = String::with_capacity(10 << 20);
    let mut i = 0;
    while text.len() < 10 << 20 {
        text.push_str(&format!("let v{i} = {i} * 0.5\n"));
        i += 1;
    }
    text.push_str("let v0 = 1\n");
    let codes = check(text.into_bytes());
    assert_eq!(codes, ["duplicate-name"]);
}

#[test]
fn ten_thousand_nested_brackets_do_not_overflow() {
    for (open, close) in [("(", ")"), ("{", "}"), ("[", "]")] {
        let text = format!("let x = {}1{}", open.repeat(10_000), close.repeat(10_000));
        assert_eq!(check(text.into_bytes()), ["too-deep"], "{open}");
    }
    let text = format!("skeleton {}", "{".repeat(10_000));
    assert_eq!(check(text.into_bytes()), ["too-deep"]);
}

#[test]
fn long_operator_chains_do_not_overflow() {
    let text = format!("let x = 1{}", " + 1".repeat(100_000));
    assert_eq!(check(text.into_bytes()), ["too-deep"]);
}

#[test]
fn a_number_too_large_for_f64_is_reported() {
    assert_eq!(check(b"let x = 1e400".to_vec()), ["number-range"]);
}

#[test]
fn a_missing_import_and_a_cycle_are_reported() {
    assert_eq!(check(b"import \"nowhere.seq\"".to_vec()), ["missing-file"]);
    let loader = secmpc::loader()
        .with_file("a.seq", b"import \"b.seq\"".to_vec())
        .with_file("b.seq", b"import \"a.seq\"".to_vec());
    let c = secmpc::compiler::compile(Path::new("a.seq"), &loader);
    let codes: Vec<&str> = c.diagnostics.iter().map(|d| d.code).collect();
    assert_eq!(codes, ["import-cycle"]);
}

/// Recovery is bounded: an unclosed block before 20 000 column-0 items costs a logarithmic
/// number of re-parses per error, not one per item.
#[test]
fn an_unclosed_block_before_twenty_thousand_items_is_checked() {
    let mut text = String::from("skeleton {\n");
    for i in 0..20_000 {
        text.push_str(&format!("let v{i} = {i}\n"));
    }
    assert_eq!(check(text.into_bytes()), ["syntax"]);
}
