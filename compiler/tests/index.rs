//! The name index: uses resolve to their definitions, expressions carry their types, and a
//! file with a syntax error still indexes the items that parsed.

use std::path::Path;

use secmpc_compiler::index::Target;
use secmpc_compiler::typed::Ty;
use secmpc_compiler::{Compilation, Loader, compile};

const SRC: &str = r#"import std.push
robot panda = urdf("std/robots/panda.urdf")
frame stick on panda.hand at (0, 0, 0.25) shape capsule(radius: 0.01, length: 0.5)
frame tip on stick at (0, 0, 0.25)
object red shape box(0.06, 0.06, 0.06) at (0.5, 0.05, 0.03)
object green shape box(0.06, 0.06, 0.06) at (0.65, 0.25, 0.03)
let lift = 0.2
skeleton {
  dof d: scalar = 0
  push(tool: tip, object: red, target: green)
  phase up {
    waypoint pos(tip).z == lift + d
    restart up
  }
}
"#;

fn compile_text(text: &str) -> Compilation {
    let loader = Loader::new()
        .with_std(secmpc_stdlib::SEQ_MODULES, secmpc_stdlib::FILES)
        .with_file("a.seq", text.as_bytes().to_vec());
    compile(Path::new("a.seq"), &loader)
}

/// The byte offset of the `nth` occurrence of `needle` in `text`, plus `plus`.
fn at(text: &str, needle: &str, nth: usize, plus: usize) -> u32 {
    let i = text.match_indices(needle).nth(nth).map(|(i, _)| i).unwrap_or_else(|| panic!("no {needle}"));
    (i + plus) as u32
}

fn def_text(c: &Compilation, offset: u32) -> (String, String, Target) {
    let root = c.files.last().map(|(id, _)| *id).expect("root");
    let u = c.index.use_at(root, offset).unwrap_or_else(|| panic!("no use at {offset}"));
    let f = c.sources.file(u.def.file);
    (f.name.clone(), f.slice(u.def).to_string(), u.target.clone())
}

#[test]
fn uses_resolve_to_their_definitions() {
    let c = compile_text(SRC);
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    // A stdlib macro: its definition is in std/push.seq.
    let (file, name, target) = def_text(&c, at(SRC, "push(", 0, 1));
    assert_eq!((file.as_str(), name.as_str(), target), ("std/push.seq", "push", Target::Macro));
    // A frame, used as a parent and as an argument.
    let (file, name, target) = def_text(&c, at(SRC, "on stick", 0, 4));
    assert_eq!((file.as_str(), name.as_str()), ("a.seq", "stick"));
    assert!(matches!(target, Target::Frame(_)));
    let (_, name, _) = def_text(&c, at(SRC, "tool: tip", 0, 7));
    assert_eq!(name, "tip");
    // A named macro argument: the parameter in the stdlib.
    let (file, name, target) = def_text(&c, at(SRC, "tool:", 0, 1));
    assert_eq!((file.as_str(), name.as_str(), target), ("std/push.seq", "tool", Target::Param));
    // A robot link: the robot, with the link's frame as target.
    let (_, name, target) = def_text(&c, at(SRC, "panda.hand", 0, 7));
    assert_eq!(name, "panda");
    assert!(matches!(target, Target::Frame(f) if f > 0));
    // A global `let`, a DOF, a restart phase.
    assert_eq!(def_text(&c, at(SRC, "lift + d", 0, 1)).1, "lift");
    let (_, name, target) = def_text(&c, at(SRC, "+ d", 0, 2));
    assert_eq!((name.as_str(), target), ("d", Target::Value(Ty::SCALAR)));
    let (_, name, target) = def_text(&c, at(SRC, "restart up", 0, 9));
    assert_eq!(name, "up");
    assert!(matches!(target, Target::Phase(_)));
    // The URDF file of a robot.
    let root = c.files.last().map(|(id, _)| *id).expect("root");
    let u = c.index.use_at(root, at(SRC, "std/robots", 0, 2)).expect("urdf use");
    assert_eq!(u.target, Target::File("std/robots/panda.urdf".into()));
}

#[test]
fn expressions_have_types_and_names_are_listed() {
    let c = compile_text(SRC);
    let root = c.files.last().map(|(id, _)| *id).expect("root");
    let (span, ty) = c.index.type_at(root, at(SRC, "pos(tip).z", 0, 1)).expect("typed");
    assert_eq!((c.sources.file(root).slice(span), ty), ("pos(tip)", Ty::VEC3));
    let (span, ty) = c.index.type_at(root, at(SRC, ".z ==", 0, 1)).expect("typed");
    assert_eq!((c.sources.file(root).slice(span), ty), ("pos(tip).z", Ty::SCALAR));
    let globals: Vec<&str> = c.index.names.iter().filter(|n| n.global).map(|n| n.name.as_str()).collect();
    for g in ["panda", "stick", "tip", "red", "green", "lift", "push"] {
        assert!(globals.contains(&g), "{g} missing from {globals:?}");
    }
    assert!(c.index.names.iter().any(|n| !n.global && n.name == "d"));
}

#[test]
fn a_syntax_error_keeps_the_other_items_indexed_and_reports_no_follow_up_errors() {
    let broken = SRC.replace("frame tip on stick at (0, 0, 0.25)", "frame tip on stick at (0, 0,");
    let c = compile_text(&broken);
    let codes: Vec<&str> = c.diagnostics.iter().map(|d| d.code).collect();
    assert_eq!(codes, ["syntax"], "{:?}", c.diagnostics);
    assert!(!c.parsed);
    let (_, name, _) = def_text(&c, at(&broken, "panda.hand", 0, 7));
    assert_eq!(name, "panda");
    let (file, _, _) = def_text(&c, at(&broken, "push(", 0, 1));
    assert_eq!(file, "std/push.seq");
    // Every item but the broken frame: import, robot, stick, red, green, lift, skeleton.
    assert_eq!(c.root_ast().map(|f| f.items.len()), Some(7));
}
