//! `fmt ∘ parse` on every example and stdlib file: the formatted text parses to the same tree,
//! formatting it again changes nothing, and every comment survives.

use std::path::{Path, PathBuf};

use secmpc_dsl::{FileId, fmt, parse};

fn seq_files() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for dir in ["examples", "stdlib/seq", "tests/diagnostics"] {
        for e in std::fs::read_dir(root.join(dir)).expect("directory exists") {
            let p = e.expect("entry").path();
            if p.extension().is_some_and(|x| x == "seq") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn formatting_preserves_the_tree_and_is_a_fixed_point() {
    let mut checked = 0;
    for path in seq_files() {
        let bytes = std::fs::read(&path).expect("readable");
        let Ok(text) = String::from_utf8(bytes) else { continue };
        let Ok(tree) = parse(FileId(0), &text) else { continue };
        let once = fmt::format(&tree, &text);
        let again = match parse(FileId(0), &once) {
            Ok(t) => t,
            Err(d) => panic!("{}: formatted text does not parse: {d:?}\n{once}", path.display()),
        };
        assert_eq!(tree.to_json(), again.to_json(), "{}: the tree changed", path.display());
        assert_eq!(fmt::format(&again, &once), once, "{}: not a fixed point", path.display());
        let comments =
            |s: &str| s.lines().filter_map(|l| l.find("//").map(|i| l[i..].trim().to_string())).collect::<Vec<_>>();
        assert_eq!(comments(&text), comments(&once), "{}: comments changed", path.display());
        checked += 1;
    }
    assert!(checked >= 40, "only {checked} files were checked");
}

#[test]
fn examples_and_stdlib_are_formatted() {
    for path in seq_files().into_iter().filter(|p| !p.to_string_lossy().contains("diagnostics")) {
        let text = std::fs::read_to_string(&path).expect("readable");
        let tree = parse(FileId(0), &text).unwrap_or_else(|d| panic!("{}: {d:?}", path.display()));
        assert_eq!(fmt::format(&tree, &text), text, "{} is not in canonical layout: run `secmpc fmt`", path.display());
    }
}

/// Quoted path segments: kept where the name is no identifier (or is a keyword), dropped
/// where it is one; the tree is the same either way.
#[test]
fn quoted_names_keep_their_quotes_only_where_needed() {
    let text = "frame f on hand.\"link_3.0\" at (0, 0, 1)\nframe g on hand.\"palm\"\nframe h on hand.\"at\"\n\
                skeleton {\n  phase p {\n    waypoint pos(hand.\"link_11.0_tip\").z == pos(hand.\"0th\").z\n  }\n}\n";
    let tree = parse(FileId(0), text).unwrap_or_else(|d| panic!("{d:?}"));
    let once = fmt::format(&tree, text);
    let want = "frame f on hand.\"link_3.0\" at (0, 0, 1)\nframe g on hand.palm\nframe h on hand.\"at\"\n\n\
                skeleton {\n  phase p {\n    waypoint pos(hand.\"link_11.0_tip\").z == pos(hand.\"0th\").z\n  }\n}\n";
    assert_eq!(once, want);
    let again = parse(FileId(0), &once).unwrap_or_else(|d| panic!("{d:?}"));
    assert_eq!(tree.to_json(), again.to_json());
    assert_eq!(fmt::format(&again, &once), once);
    // The name inside the quotes is the segment's name.
    assert!(tree.to_json().to_string().contains("\"name\":\"link_3.0\""));
}
