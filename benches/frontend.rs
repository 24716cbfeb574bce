//! Front-end speed: parsing, checking and compiling the examples with the stdlib.
//!
//! `cargo bench --bench frontend`

use std::path::Path;

fn main() {
    divan::main();
}

/// `secmpc check examples/push.seq`: load (file + std.push + the panda URDF), parse, check,
/// lower. The target is under 5 ms.
#[divan::bench(args = ["examples/push.seq", "examples/pick_place.seq", "examples/reach.seq", "examples/gates.seq"])]
fn check(bencher: divan::Bencher, file: &str) {
    let loader = secmpc::loader();
    bencher.bench(|| {
        let c = secmpc::compiler::compile(Path::new(divan::black_box(file)), &loader);
        assert!(!c.has_errors());
        c
    });
}

/// Parsing alone.
#[divan::bench]
fn parse_push(bencher: divan::Bencher) {
    let text = std::fs::read_to_string("examples/push.seq").expect("example");
    bencher.bench(|| secmpc::dsl::parse(secmpc::dsl::FileId(0), divan::black_box(&text)));
}

/// Loading the panda URDF alone (XML parsing and the tree conversion).
#[divan::bench]
fn urdf_panda(bencher: divan::Bencher) {
    let text = secmpc::stdlib::FILES[0].1;
    bencher.bench(|| secmpc::compiler::urdf::parse_urdf(divan::black_box(text)));
}
