//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The project venv's Python (installed by the README's commands).
pub fn venv_python() -> PathBuf {
    let p = repo().join(".venv/bin/python");
    assert!(p.is_file(), "{} is missing: run the README's test command, which installs it", p.display());
    p
}

pub fn aquabot() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aquabot"))
}

pub fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().expect("tokio runtime")
}

/// Every file under `dir` with its size and modification time: to prove nothing was written.
pub fn snapshot(dir: &Path) -> Vec<(PathBuf, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            let Ok(m) = e.metadata() else { continue };
            if m.is_dir() {
                stack.push(p);
            } else {
                out.push((p, m.len(), m.modified().unwrap_or(std::time::UNIX_EPOCH)));
            }
        }
    }
    out.sort();
    out
}

/// A new sim trial of the grasping task by the scripted expert at these params ([0.5, 3] each).
pub fn expert_trial(params: &[(&str, f64)]) -> aquabot_store::NewTrial {
    aquabot_store::NewTrial {
        params: params
            .iter()
            .map(|(name, value)| aquabot_store::ParamValue {
                name: name.to_string(),
                value: *value,
                low: 0.5,
                high: 3.0,
            })
            .collect(),
        mode: aquabot_store::TrialMode::Explore,
        seed: 7,
        backend: "sim".into(),
        task_name: Some("grasping".into()),
        task_sha256: None,
        policy_kind: Some("scripted_expert".into()),
        checkpoint_sha256: None,
        variant: None,
        localisation: None,
        system_attrs: std::collections::BTreeMap::new(),
    }
}

/// tasks/grasping_mavlink.yaml (the task a real vehicle runs) with each `(from, to)` replaced,
/// written to `dir/task.yaml`. Each `from` must be in the text: an edit that no longer matches
/// the shipped task fails here instead of leaving the test on the unedited task.
pub fn grasping_mavlink_task(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join("tasks/grasping_mavlink.yaml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "tasks/grasping_mavlink.yaml has no `{from}` to edit");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("task.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `aquabot run EXPERIMENT ARGS...` from the repository into a fresh store and returns
/// the CSV `query` gives on it, header first.
#[allow(dead_code)]
pub fn run_and_query(experiment: &str, args: &[&str], query: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("trials.db");
    let run = aquabot().args(["run", experiment]).args(args).arg("--db").arg(&db).current_dir(repo()).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let out = aquabot().args(["sql", "--db"]).arg(&db).args(["--csv", query]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Every file under `dir`, at any depth, sorted.
#[allow(dead_code)]
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// A child process killed when the test ends, however it ends (a server, a display).
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
