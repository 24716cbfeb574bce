//! Mutation fuzzing of the whole front end (parse, import, check, lower): valid programs with
//! tokens deleted, duplicated, swapped or inserted, bytes replaced, or the text truncated, and
//! plain random bytes. Every input must produce a result (diagnostics or a program) without a
//! panic, which is what `secmpc check` turns into exit status 0 or 1.
//!
//! The normal run tries 3000 inputs. The long run (documented in the README) sets the count:
//! `SECMPC_FUZZ_CASES=100000 cargo test --release --test fuzz`; `SECMPC_FUZZ_SEED` varies it.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Splits text into tokens: words, numbers, single punctuation, runs of whitespace.
fn tokens(text: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut cur = String::new();
    let mut kind = 0u8;
    for c in text.chars() {
        let k = if c.is_alphanumeric() || c == '_' || c == '.' {
            1
        } else if c.is_whitespace() {
            2
        } else {
            3
        };
        if k != kind || k == 3 {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            kind = k;
        }
        cur.push(c);
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn corpus() -> Vec<String> {
    let mut texts = Vec::new();
    for dir in ["examples", "stdlib/seq"] {
        let mut entries: Vec<_> = std::fs::read_dir(dir).expect("dir").map(|e| e.expect("entry").path()).collect();
        entries.sort();
        for p in entries {
            if p.extension().is_some_and(|e| e == "seq") {
                texts.push(std::fs::read_to_string(p).expect("readable"));
            }
        }
    }
    texts
}

fn mutate(rng: &mut StdRng, seed_text: &str, vocabulary: &[String]) -> Vec<u8> {
    let mut t = tokens(seed_text);
    let rounds = rng.random_range(1..4);
    for _ in 0..rounds {
        if t.is_empty() {
            break;
        }
        let i = rng.random_range(0..t.len());
        match rng.random_range(0..7) {
            0 => {
                t.remove(i);
            }
            1 => {
                let dup = t[i].clone();
                t.insert(i, dup);
            }
            2 => {
                let j = rng.random_range(0..t.len());
                t.swap(i, j);
            }
            3 => {
                let v = vocabulary[rng.random_range(0..vocabulary.len())].clone();
                t.insert(i, v);
            }
            4 => {
                let n = rng.random_range(0..t.len() + 1);
                t.truncate(n);
            }
            5 => {
                let mut bytes = t.concat().into_bytes();
                if !bytes.is_empty() {
                    let k = rng.random_range(0..bytes.len());
                    bytes[k] = rng.random();
                }
                return bytes;
            }
            _ => {
                let n = rng.random_range(0..200);
                return (0..n).map(|_| rng.random()).collect();
            }
        }
    }
    t.concat().into_bytes()
}

#[test]
fn mutated_programs_never_panic() {
    let cases: usize = std::env::var("SECMPC_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3000);
    let seed: u64 = std::env::var("SECMPC_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(7);
    let corpus = corpus();
    assert!(corpus.len() >= 6, "the corpus is the examples and stdlib");
    let mut vocabulary: Vec<String> = corpus.iter().flat_map(|t| tokens(t)).collect();
    vocabulary.sort();
    vocabulary.dedup();
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut with_errors, mut clean) = (0, 0);
    for case in 0..cases {
        let base = &corpus[rng.random_range(0..corpus.len())];
        let input = mutate(&mut rng, base, &vocabulary);
        let loader = secmpc::loader().with_file("fuzz.seq", input.clone());
        let result = catch_unwind(AssertUnwindSafe(|| secmpc::compiler::compile(Path::new("fuzz.seq"), &loader)));
        match result {
            Ok(c) if c.has_errors() => with_errors += 1,
            Ok(c) => {
                assert!(c.program.is_some(), "case {case}: no errors but no program");
                clean += 1;
            }
            Err(_) => panic!("case {case} (seed {seed}) panicked on input:\n{}", String::from_utf8_lossy(&input)),
        }
    }
    // The mutations must exercise both outcomes, or the test is not testing much.
    assert!(with_errors > cases / 4 && clean > 0, "errors {with_errors}, clean {clean}");
}
