//! The spec language: every shipped spec validates, every fixture in tests/spec-cases/ produces
//! exactly the located error its `# expect:` line states, and validation writes nothing.

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn yaml_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    v.sort();
    v
}

#[test]
fn shipped_tasks_and_experiments_validate() {
    let mut files = yaml_files(&repo().join("tasks"));
    files.extend(yaml_files(&repo().join("experiments")));
    files.extend(yaml_files(&repo().join("rigs")));
    assert!(files.len() >= 13, "expected the paper's 3 tasks and 7 experiments, and 3 rigs, found {files:?}");
    let out = aquabot().arg("validate").args(&files).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn committed_json_schemas_are_current() {
    let out = aquabot().args(["schema", "--check", "--out"]).arg(repo().join("schema")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Every shipped spec points editors at the schema.
    for dir in ["tasks", "experiments", "rigs"] {
        for f in yaml_files(&repo().join(dir)) {
            let first = std::fs::read_to_string(&f).unwrap().lines().next().unwrap_or("").to_string();
            assert!(first.contains("$schema=../schema/"), "{} does not reference its JSON Schema", f.display());
        }
    }
}

struct Case {
    file: PathBuf,
    /// None for a valid case; else the file the error is in (when not the case itself),
    /// line, column, field path and a part of the message.
    expect: Option<(Option<PathBuf>, usize, usize, String, String)>,
}

fn cases() -> Vec<Case> {
    let dir = repo().join("tests/spec-cases");
    yaml_files(&dir)
        .into_iter()
        .map(|file| {
            let text = std::fs::read_to_string(&file).unwrap();
            let first = text.lines().next().unwrap_or("");
            let spec = first
                .strip_prefix("# expect: ")
                .unwrap_or_else(|| panic!("{}: first line must be `# expect: ...`", file.display()));
            let expect = if spec.trim() == "ok" {
                None
            } else {
                let (loc, rest) = spec.split_once(' ').unwrap();
                // `LINE:COL`, or `FILE:LINE:COL` for an error in a file the case references.
                let mut parts: Vec<&str> = loc.rsplitn(3, ':').collect();
                parts.reverse();
                let (in_file, line, col) = match parts.as_slice() {
                    [f, l, c] => (Some(PathBuf::from(f)), *l, *c),
                    [l, c] => (None, *l, *c),
                    _ => panic!("{}: bad location `{loc}`", file.display()),
                };
                let (path, msg) = rest.split_once(": ").unwrap();
                Some((in_file, line.parse().unwrap(), col.parse().unwrap(), path.to_string(), msg.to_string()))
            };
            Case { file, expect }
        })
        .collect()
}

#[test]
fn fixtures_give_the_stated_location_field_and_message() {
    let cases = cases();
    let invalid = cases.iter().filter(|c| c.expect.is_some()).count();
    assert!(invalid >= 30, "need >= 30 invalid fixtures, have {invalid}");
    let cwd = tempfile::tempdir().unwrap();
    let watched = [
        repo().join("tests/spec-cases"),
        repo().join("tasks"),
        repo().join("experiments"),
        repo().join("rigs"),
        cwd.path().to_path_buf(),
    ];
    let before: Vec<_> = watched.iter().map(|d| snapshot(d)).collect();

    for case in &cases {
        let out = aquabot().current_dir(cwd.path()).arg("validate").arg(&case.file).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        match &case.expect {
            None => assert!(out.status.success(), "{}: expected ok, got {stderr}", case.file.display()),
            Some((in_file, line, col, path, msg)) => {
                assert_eq!(out.status.code(), Some(2), "{}: expected exit 2; stderr: {stderr}", case.file.display());
                let first = stderr.lines().next().unwrap_or("");
                let located =
                    in_file.as_ref().map_or_else(|| case.file.clone(), |f| case.file.parent().unwrap().join(f));
                let prefix = format!("{}:{line}:{col}: {path}: ", located.display());
                assert!(
                    first.starts_with(&prefix),
                    "{}:\n  expected `{prefix}...`\n  got      `{first}`",
                    case.file.display()
                );
                assert!(first.contains(msg.as_str()), "{}: message `{first}` lacks `{msg}`", case.file.display());
                // The library reports the same first error.
                let lib = aquabot_spec::validate_file(&case.file).unwrap_err();
                assert_eq!((lib.0[0].line, lib.0[0].column, lib.0[0].path.as_str()), (*line, *col, path.as_str()));
            }
        }
    }
    let after: Vec<_> = watched.iter().map(|d| snapshot(d)).collect();
    assert_eq!(before, after, "validation wrote or changed files");
}

#[test]
fn validate_reports_every_bad_file_and_exits_2() {
    let good = repo().join("tasks/grasping.yaml");
    let bad = cases().into_iter().find(|c| c.expect.is_some()).unwrap().file;
    let out = aquabot().arg("validate").arg(&good).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stdout).contains("ok   "));
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 of 2 file(s) have errors"));
}

#[test]
fn semantic_checks_report_all_problems_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("tasks/grasping.yaml"))
        .unwrap()
        .replace("mass_kg: 0.45", "mass_kg: -0.45")
        .replace("thrust_cap: 1.0", "thrust_cap: 1.5");
    let f = dir.path().join("t.yaml");
    std::fs::write(&f, text).unwrap();
    let errs = aquabot_spec::load_task(&f).unwrap_err();
    let paths: Vec<_> = errs.0.iter().map(|e| e.path.as_str()).collect();
    assert_eq!(paths, ["scene.objects[0].mass_kg", "safety.thrust_cap"]);
}

/// `validate --try N` runs a task's reset and demonstrator and names what fails: here a drop
/// point the vehicle cannot reach within the step's timeout, at its reset step.
#[test]
fn validate_try_reports_the_reset_step_that_cannot_reach_its_drop_point() {
    let dir = tempfile::tempdir().unwrap();
    let task = std::fs::read_to_string(repo().join("tasks/grasping.yaml")).unwrap();
    let reachable = "- {kind: navigate_to, position_m: [0.0, 0.0, 0.25], jitter_m: [0.3, 0.3, 0.0], tolerance_m: 0.1, timeout_s: 30}";
    assert!(task.contains(reachable));
    let far =
        task.replace(reachable, "- {kind: navigate_to, position_m: [1.8, 1.8, 0.25], tolerance_m: 0.1, timeout_s: 8}");
    let path = dir.path().join("far_drop.yaml");
    std::fs::write(&path, far).unwrap();
    let out = aquabot().args(["validate", "--try", "2"]).arg(&path).current_dir(repo()).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.contains(
            "seed 1: reset.steps[1] (navigate_to): reset_failed: navigate_to did not reach (1.80, 1.80, 0.25)"
        ),
        "{text}"
    );
    assert!(text.contains("failed: reset.steps[1] (navigate_to) (2 of 2)"), "{text}");
    // The shipped task tries clean.
    let ok = aquabot().args(["validate", "--try", "2", "tasks/grasping.yaml"]).current_dir(repo()).output().unwrap();
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success() && text.contains("all 2 succeeded"), "{text}");
}
