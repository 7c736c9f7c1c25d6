//! Several workers on one study, through one SQLite store: threads of one process (`aquabot run
//! --workers N`) and processes (`aquabot worker`), one of them killed with SIGKILL mid-trial.
//! Each ends with the budget met exactly, every number once, nothing left RUNNING, and every
//! suggestion replayable from the store.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, Instant};

use aquabot_optim::study::{build_optimizer, history_at_ask, with_pending};
use aquabot_store::{SqliteStore, TrialRecord, TrialRef, TrialState, TrialStore};
use common::*;

const EXPERIMENT: &str = "experiments/grasping_self_learning_expert.yaml";
const STUDY: &str = "grasping_self_learning_expert";

/// The study's trials as the store holds them now (None until the study exists).
fn trials(db: &Path) -> Option<Vec<TrialRecord>> {
    rt().block_on(async {
        let store = SqliteStore::open_read_only(db).await.ok()?;
        let id = store.find_study(STUDY).await.ok()??;
        let t = store.trials(id).await.ok();
        store.close().await;
        t
    })
}

fn worker_of(t: &TrialRecord) -> String {
    t.system_attrs.get("aquabot:worker").and_then(|v| v.as_str()).unwrap_or_default().to_string()
}

/// Exactly `budget` COMPLETE trials, numbers 0..n each once, none RUNNING.
fn assert_budget_met(t: &[TrialRecord], budget: usize) {
    let numbers: Vec<i64> = t.iter().map(|t| t.number).collect();
    assert_eq!(numbers, (0..t.len() as i64).collect::<Vec<_>>(), "trial numbers are not 0..n each once");
    let complete = t.iter().filter(|t| t.state == TrialState::Complete).count();
    assert_eq!(complete, budget, "COMPLETE trials");
    let running: Vec<i64> = t.iter().filter(|t| t.state == TrialState::Running).map(|t| t.number).collect();
    assert!(running.is_empty(), "trials left RUNNING: {running:?}");
}

/// Every trial's params are what the experiment's optimiser suggests from the history it was
/// chosen from, rebuilt from the store (the pending trials it records back to RUNNING).
fn assert_replayable(t: &[TrialRecord], budget: u64) {
    let exp = aquabot_spec::load_experiment(&repo().join(EXPERIMENT)).unwrap();
    let mut optimizer = build_optimizer(&exp, exp.experiment.spec.seed, budget, None, None);
    for trial in t {
        let (told, _) = with_pending(&history_at_ask(t, trial.number));
        let s = optimizer.suggest(&told, trial.number).unwrap();
        for (axis, v) in &s.params {
            let stored = trial.params[axis.name()];
            assert!((stored - v).abs() < 1e-9, "trial {}: {axis} {stored} stored, {v} replayed", trial.number);
        }
    }
}

#[test]
fn two_workers_in_one_process_meet_the_budget_exactly_and_every_suggestion_replays() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("w.db");
    let out = aquabot()
        .arg("run")
        .arg(repo().join(EXPERIMENT))
        .args(["--episodes", "24", "--confirm", "0", "--workers", "2", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db).expect("the study exists");
    assert_budget_met(&t, 24);
    let workers: BTreeSet<String> = t.iter().map(worker_of).collect();
    assert_eq!(workers.len(), 2, "trials were not shared by two workers: {workers:?}");
    // The workers ran side by side: most trials were chosen while the other's was RUNNING.
    let pending = t.iter().filter(|t| t.system_attrs.contains_key("aquabot:pending")).count();
    assert!(pending >= 12, "only {pending} of 24 trials were chosen with another pending");
    assert_replayable(&t, 24);
}

/// Starts `aquabot worker` on the shared store, with heartbeats every 0.5 s and a 3 s grace.
fn spawn_worker(db: &Path, budget: u32) -> std::process::Child {
    aquabot()
        .arg("worker")
        .arg(repo().join(EXPERIMENT))
        .args(["--episodes", &budget.to_string(), "--confirm", "0"])
        .args(["--heartbeat-interval", "0.5", "--grace-period", "3", "--db"])
        .arg(db)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits (up to two minutes, however busy the host) until `check` holds of the study's trials.
fn wait_until(db: &Path, what: &str, check: impl Fn(&[TrialRecord]) -> bool) -> Vec<TrialRecord> {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(t) = trials(db).filter(|t| check(t)) {
            return t;
        }
        assert!(Instant::now() < deadline, "not within 120 s: {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_worker_killed_mid_trial_is_marked_aborted_by_another_and_the_budget_is_still_met() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("shared.db");
    let budget = 16;
    let mut first = spawn_worker(&db, budget);
    wait_until(&db, "the first worker created the study", |_| true);
    let second = spawn_worker(&db, budget);
    let first_pid = format!(":{}/", first.id());
    let second_pid = format!(":{}/", second.id());
    // Both at work, then the first killed while a trial of its own is RUNNING: it is stopped
    // (SIGSTOP) to look, and killed only if one is, so the kill lands mid-trial.
    let signal = |sig: &str, pid: u32| {
        assert!(std::process::Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success());
    };
    let mine = |t: &TrialRecord| t.state == TrialState::Running && worker_of(t).contains(&first_pid);
    loop {
        wait_until(&db, "a trial of each worker, and one of the first's RUNNING", |t| {
            t.iter().any(|t| worker_of(t).contains(&second_pid)) && t.iter().any(mine)
        });
        signal("-STOP", first.id());
        if trials(&db).unwrap().iter().any(mine) {
            break;
        }
        signal("-CONT", first.id());
    }
    first.kill().unwrap();
    first.wait().unwrap();
    let out = second.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let t = trials(&db).unwrap();
    assert_budget_met(&t, budget as usize);
    let left: Vec<&TrialRecord> =
        t.iter().filter(|t| worker_of(t).contains(&first_pid) && t.state != TrialState::Complete).collect();
    assert_eq!(left.len(), 1, "the killed worker's unfinished trials: {left:?}");
    let killed = left[0];
    assert_eq!(killed.state, TrialState::Fail);
    assert_eq!(killed.failure_reason.as_deref(), Some("aborted"));
    // The other worker said why, and went on with trials after it.
    let events = rt().block_on(async {
        let store = SqliteStore::open_read_only(&db).await.unwrap();
        store.events(TrialRef { trial_id: killed.trial_id, number: killed.number }).await.unwrap()
    });
    let why = events.iter().find(|e| e.kind == "aborted").map(|e| e.detail.to_string()).unwrap_or_default();
    assert!(why.contains("heartbeat stopped"), "{events:?}");
    assert!(t.iter().any(|t| t.number > killed.number && worker_of(t).contains(&second_pid)));
    assert_replayable(&t, budget as u64);
}
