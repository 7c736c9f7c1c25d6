//! Fuzzed specs (issue "Reliability under abuse", item 2): the shipped tasks, experiments and
//! rigs, mutated at random (lines deleted, duplicated and swapped; scalars changed to huge,
//! non-finite, negative or mistyped values; values nested hundreds deep; very long strings;
//! bytes that are not UTF-8; truncation; stray YAML punctuation), are validated in a copy of the
//! repository's spec folders. Validation must never panic, must return within a second, must
//! locate every error at a line and column inside the file it names, and must write nothing;
//! every 50th case also goes through `aquabot validate`, which must exit 0 or 2 and print each
//! error as `FILE:LINE:COLUMN: ...`. An input that ever fails is written to
//! `target/fuzz-failures/` to become a fixture.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use aquabot_types::rng::Rng;
use common::{aquabot, repo};

/// Cases per run: `AQUABOT_FUZZ_CASES` overrides it.
const CASES: usize = 10_000;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}

/// Every file under `dir` with its length and content hash, to see that nothing was written.
fn listing(dir: &Path) -> Vec<(PathBuf, u64, u64)> {
    common::files_under(dir)
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            let hash =
                bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ *b as u64).wrapping_mul(0x100_0000_01b3));
            (p, bytes.len() as u64, hash)
        })
        .collect()
}

const SCALARS: [&str; 16] = [
    "1e309",
    "-1e309",
    ".nan",
    ".inf",
    "-0",
    "99999999999999999999999999",
    "-5",
    "0",
    "3.5e-320",
    "\"x\"",
    "~",
    "true",
    "[]",
    "{}",
    "[1, 2",
    "{a: 1",
];
const PUNCTUATION: [&str; 14] = [":", "-", "&", "*", "!", "%", "|", ">", "{", "}", "[", "]", "#", "\t"];

/// One random change to the file's bytes.
fn mutate(bytes: &mut Vec<u8>, rng: &mut Rng) {
    let text = String::from_utf8_lossy(bytes).into_owned();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    let n = lines.len();
    let i = rng.below(n);
    match rng.below(10) {
        0 => {
            lines.remove(i);
        }
        1 => lines.insert(i, lines[i].clone()),
        2 => lines.swap(i, rng.below(n)),
        3 | 4 => {
            // A value after `: ` replaced by another scalar or a broken flow collection.
            if let Some(at) = lines[i].find(": ") {
                let s = SCALARS[rng.below(SCALARS.len())];
                lines[i] = format!("{}: {s}", &lines[i][..at]);
            }
        }
        5 => {
            let depth = 1 + rng.below(400);
            if let Some(at) = lines[i].find(": ") {
                lines[i] = format!("{}: {}1{}", &lines[i][..at], "[".repeat(depth), "]".repeat(depth));
            }
        }
        6 => {
            if let Some(at) = lines[i].find(": ") {
                lines[i] = format!("{}: {}", &lines[i][..at], "x".repeat(1 + rng.below(200_000)));
            }
        }
        7 => {
            let p = rng.below(lines[i].len() + 1);
            lines[i].insert_str(p, PUNCTUATION[rng.below(PUNCTUATION.len())]);
        }
        8 => {
            // Not UTF-8.
            let mut b = lines.join("\n").into_bytes();
            let at = rng.below(b.len() + 1);
            b.insert(at, [0xff, 0xc3, 0x80, 0xfe][rng.below(4)]);
            *bytes = b;
            return;
        }
        _ => {
            let mut b = lines.join("\n").into_bytes();
            b.truncate(rng.below(b.len() + 1));
            *bytes = b;
            return;
        }
    }
    *bytes = (lines.join("\n") + "\n").into_bytes();
}

#[test]
fn mutated_specs_give_located_errors_never_a_panic_and_write_nothing() {
    let cases: usize = std::env::var("AQUABOT_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(CASES);
    let dir = tempfile::tempdir().unwrap();
    for sub in ["tasks", "experiments", "rigs"] {
        copy_dir(&repo().join(sub), &dir.path().join(sub));
    }
    let originals: Vec<(PathBuf, Vec<u8>)> = ["tasks", "experiments", "rigs"]
        .iter()
        .flat_map(|sub| std::fs::read_dir(dir.path().join(sub)).unwrap().map(|e| e.unwrap().path()))
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    let failures = repo().join("target/fuzz-failures");
    let mut rng = Rng::new(0xF022);
    let (mut rejected, mut slowest, mut binary) = (0usize, Duration::ZERO, 0usize);
    let started = Instant::now();
    for case in 0..cases {
        let (path, original) = &originals[rng.below(originals.len())];
        let mut bytes = original.clone();
        for _ in 0..1 + rng.below(3) {
            mutate(&mut bytes, &mut rng);
        }
        std::fs::write(path, &bytes).unwrap();
        let before = listing(dir.path());
        let t0 = Instant::now();
        let result = std::panic::catch_unwind(|| aquabot_spec::validate_file(path));
        let took = t0.elapsed();
        slowest = slowest.max(took);
        let keep = |why: String| -> String {
            std::fs::create_dir_all(&failures).unwrap();
            let name = format!("case{case}-{}", path.file_name().unwrap().to_string_lossy());
            std::fs::write(failures.join(&name), &bytes).unwrap();
            format!("case {case} ({}): {why}; input kept as target/fuzz-failures/{name}", path.display())
        };
        let outcome = match result {
            Err(_) => panic!("{}", keep("validate panicked".into())),
            Ok(r) => r,
        };
        assert!(took < Duration::from_secs(1), "{}", keep(format!("validate took {took:?}")));
        assert_eq!(listing(dir.path()), before, "{}", keep("validate wrote to the spec folders".into()));
        if let Err(errors) = outcome {
            rejected += 1;
            assert!(!errors.0.is_empty(), "{}", keep("an error without a message".into()));
            for e in &errors.0 {
                let text = std::fs::read(&e.file).map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
                let lines = text.lines().count().max(1);
                assert!(
                    e.line >= 1 && e.line <= lines + 1 && e.column >= 1,
                    "{}",
                    keep(format!("{e} is not inside {} ({lines} lines)", e.file.display()))
                );
            }
        }
        if case % 50 == 0 {
            let out = aquabot().arg("validate").arg(path).output().unwrap();
            let code = out.status.code();
            assert!(matches!(code, Some(0) | Some(2)), "{}", keep(format!("aquabot validate exited {code:?}")));
            let stderr = String::from_utf8_lossy(&out.stderr);
            let located = stderr.lines().filter(|l| !l.contains(" file(s) have errors")).all(|l| {
                let mut parts = l.splitn(4, ':');
                let (_, line, col) = (parts.next(), parts.next(), parts.next());
                line.is_some_and(|x| x.parse::<usize>().is_ok()) && col.is_some_and(|x| x.parse::<usize>().is_ok())
            });
            assert!(code == Some(0) || located, "{}", keep(format!("unlocated error lines: {stderr}")));
            binary += 1;
        }
        std::fs::write(path, original).unwrap();
    }
    eprintln!(
        "{cases} mutated specs in {:.1} s: {rejected} rejected, slowest {slowest:?}, {binary} through the binary",
        started.elapsed().as_secs_f64()
    );
    assert!(rejected > cases / 2, "most mutations should be caught, only {rejected} of {cases} were");
}
