//! The soak (issue 20, item 1): an expert campaign run to its budget while it is killed with
//! SIGKILL and stalled with SIGSTOP/SIGCONT at random moments, and two readers poll it every
//! 100 ms for the whole run: the `sqlite3` shell (with a busy timeout, as a user sets one) and
//! `aquabot sql`. At the end it counts COMPLETE trials, lost and duplicated trial numbers,
//! trials left RUNNING, reader errors, telemetry gaps and dropped rows, and runs `PRAGMA
//! integrity_check`.
//!
//! The suite runs a short version; the full one (1000 trials, 20 kills, 10 stalls) is
//! `cargo test --release --test soak -- --ignored --nocapture` (see the README).

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{aquabot, repo};

/// What the readers saw over the run.
#[derive(Default)]
struct Reads {
    polls: u64,
    errors: Vec<String>,
    /// Every trial number a reader ever saw COMPLETE: each must still be COMPLETE at the end.
    complete_seen: BTreeSet<i64>,
}

/// The figures of a soak.
#[derive(Debug)]
struct Figures {
    complete: i64,
    lost: i64,
    duplicated: i64,
    running: i64,
    aborted: i64,
    other_failures: i64,
    reader_polls: u64,
    reader_errors: usize,
    telemetry_gaps: i64,
    telemetry_dropped: i64,
    integrity: String,
    kills: u32,
    stalls: u32,
    seconds: f64,
}

fn sqlite3(db: &Path, sql: &str) -> Result<String, String> {
    let out = Command::new("sqlite3")
        .arg("-cmd")
        .arg(".timeout 10000")
        .arg("-csv")
        .arg(db)
        .arg(sql)
        .output()
        .map_err(|e| format!("sqlite3: {e}"))?;
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() || !stderr.is_empty() {
        return Err(format!("sqlite3 exit {:?}: {stderr}", out.status.code()));
    }
    Ok(String::from_utf8_lossy(&out.stdout).to_string())
}

fn aquabot_sql(db: &Path, sql: &str) -> Result<String, String> {
    let out = aquabot().args(["sql", "--csv", "--db"]).arg(db).arg(sql).output().map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
    if !out.status.success() || !stderr.is_empty() {
        return Err(format!("aquabot sql exit {:?}: {stderr}", out.status.code()));
    }
    Ok(String::from_utf8_lossy(&out.stdout).to_string())
}

/// Polls the store every 100 ms until `done`, with one tool; records what it saw.
fn reader(db: PathBuf, done: Arc<AtomicBool>, reads: Arc<Mutex<Reads>>, use_sqlite3: bool) {
    let queries = [
        "SELECT * FROM campaign_progress",
        "SELECT number FROM trial_summary WHERE state = 'COMPLETE' ORDER BY number",
    ];
    while !done.load(Ordering::Relaxed) {
        let start = Instant::now();
        // Before the campaign has made the store there is nothing to read.
        if db.exists() {
            for q in queries {
                let r = if use_sqlite3 { sqlite3(&db, q) } else { aquabot_sql(&db, q) };
                let mut reads = reads.lock().unwrap();
                reads.polls += 1;
                match r {
                    Ok(text) if q.contains("state = 'COMPLETE'") => {
                        let rows = text.lines().filter(|l| !l.starts_with("number"));
                        reads.complete_seen.extend(rows.filter_map(|l| l.trim().parse::<i64>().ok()));
                    }
                    Ok(_) => {}
                    Err(e) => reads.errors.push(e),
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100).saturating_sub(start.elapsed()));
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success();
    assert!(ok, "kill {sig} {pid}");
}

/// The highest trial number the store shows RUNNING, waiting (however busy the host) until one
/// numbered `at_least` or more is; `None` if the campaign ended first.
fn wait_for_running(db: &Path, at_least: i64, child: &mut std::process::Child) -> Option<i64> {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let q = format!("SELECT max(number) FROM trial_summary WHERE state = 'RUNNING' AND number >= {at_least}");
        if let Ok(text) = sqlite3(db, &q) {
            if let Ok(n) = text.trim().parse::<i64>() {
                return Some(n);
            }
        }
        if child.try_wait().unwrap().is_some() {
            return None;
        }
        assert!(Instant::now() < deadline, "no RUNNING trial numbered {at_least} or more within 120 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn count(db: &Path, sql: &str) -> i64 {
    sqlite3(db, sql).unwrap().trim().parse().unwrap_or_else(|e| panic!("{sql}: {e}"))
}

/// Runs the campaign to `trials` COMPLETE trials, striking `kills` SIGKILLs and `stalls`
/// SIGSTOP/SIGCONT pauses of 1-3 s, in a random order, each at a random moment of a trial the
/// last strike did not see running.
fn soak(trials: u32, kills: u32, stalls: u32, seed: u64) -> Figures {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("soak.db");
    let exp = repo().join("experiments/grasping_expert_baseline.yaml");
    let started = Instant::now();
    let done = Arc::new(AtomicBool::new(false));
    let reads = Arc::new(Mutex::new(Reads::default()));
    let readers: Vec<_> = [true, false]
        .into_iter()
        .map(|use_sqlite3| {
            let (db, done, reads) = (db.clone(), done.clone(), reads.clone());
            std::thread::spawn(move || reader(db, done, reads, use_sqlite3))
        })
        .collect();
    let mut rng = aquabot_types::rng::Rng::new(seed);
    let mut strikes: Vec<bool> = (0..kills).map(|_| true).chain((0..stalls).map(|_| false)).collect();
    for i in (1..strikes.len()).rev() {
        strikes.swap(i, rng.below(i + 1));
    }
    let spawn = || {
        aquabot()
            .arg("run")
            .arg(&exp)
            .args(["--episodes", &trials.to_string(), "--db"])
            .arg(&db)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let (mut killed, mut stalled, mut next) = (0, 0, 0);
    let mut child = spawn();
    // Spread the strikes over the budget: strike k waits for a trial past k/(strikes+1) of it.
    for (k, kill) in strikes.iter().enumerate() {
        let at = (trials as i64 * (k as i64 + 1) / (strikes.len() as i64 + 1)).max(next);
        let Some(n) = wait_for_running(&db, at, &mut child) else { break };
        next = n + 1;
        std::thread::sleep(Duration::from_millis(rng.range(0.0, 150.0) as u64));
        if *kill {
            child.kill().unwrap();
            child.wait().unwrap();
            killed += 1;
            child = spawn();
        } else {
            signal(child.id(), "-STOP");
            std::thread::sleep(Duration::from_millis(rng.range(1000.0, 3000.0) as u64));
            signal(child.id(), "-CONT");
            stalled += 1;
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "the last run ended {status:?}");
    done.store(true, Ordering::Relaxed);
    for r in readers {
        r.join().unwrap();
    }
    let reads = Arc::try_unwrap(reads).ok().unwrap().into_inner().unwrap();
    let numbers: Vec<i64> = sqlite3(&db, "SELECT number FROM trial_summary ORDER BY number")
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect();
    let distinct: BTreeSet<i64> = numbers.iter().copied().collect();
    let complete_now: BTreeSet<i64> = sqlite3(&db, "SELECT number FROM trial_summary WHERE state = 'COMPLETE'")
        .unwrap()
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect();
    let max = numbers.last().copied().unwrap_or(-1);
    // Lost: a number missing from 0..=max, or a trial a reader saw COMPLETE that no longer is.
    let lost =
        (0..=max).filter(|n| !distinct.contains(n)).count() + reads.complete_seen.difference(&complete_now).count();
    Figures {
        complete: complete_now.len() as i64,
        lost: lost as i64,
        duplicated: (numbers.len() - distinct.len()) as i64,
        running: count(&db, "SELECT count(*) FROM trial_summary WHERE state = 'RUNNING'"),
        aborted: count(&db, "SELECT count(*) FROM trial_summary WHERE state = 'FAIL' AND failure_reason = 'aborted'"),
        other_failures: count(
            &db,
            "SELECT count(*) FROM trial_summary WHERE state = 'FAIL' AND coalesce(failure_reason, '') != 'aborted'",
        ),
        reader_polls: reads.polls,
        reader_errors: reads.errors.len(),
        telemetry_gaps: count(
            &db,
            "SELECT count(*) FROM (SELECT t.trial_id FROM aquabot_telemetry t JOIN trials r ON r.trial_id = t.trial_id \
             WHERE r.state = 'COMPLETE' GROUP BY t.trial_id HAVING max(t.step) + 1 != count(*) OR min(t.step) != 0)",
        ),
        telemetry_dropped: count(
            &db,
            "SELECT coalesce(sum(CAST(value_json AS INTEGER)), 0) FROM trial_user_attributes WHERE key = 'telemetry_dropped'",
        ),
        integrity: sqlite3(&db, "PRAGMA integrity_check").unwrap().trim().to_string(),
        kills: killed,
        stalls: stalled,
        seconds: started.elapsed().as_secs_f64(),
    }
    .report(&reads.errors)
}

impl Figures {
    fn report(self, errors: &[String]) -> Self {
        println!("{self:#?}");
        println!("soak: {} COMPLETE in {:.0} s of wall clock", self.complete, self.seconds);
        for e in errors.iter().take(5) {
            println!("reader error: {e}");
        }
        self
    }

    fn assert_clean(&self, trials: i64) {
        assert_eq!(self.complete, trials, "{self:#?}");
        assert_eq!((self.lost, self.duplicated, self.running), (0, 0, 0), "{self:#?}");
        assert_eq!(self.reader_errors, 0, "{self:#?}");
        assert_eq!((self.telemetry_gaps, self.telemetry_dropped), (0, 0), "{self:#?}");
        assert_eq!(self.integrity, "ok", "{self:#?}");
        assert_eq!(self.other_failures, 0, "only kills may fail a trial: {self:#?}");
        assert!(self.aborted <= self.kills as i64, "{self:#?}");
        assert!(self.reader_polls > 20, "{self:#?}");
    }
}

#[test]
fn a_short_soak_with_kills_stalls_and_readers_loses_nothing() {
    let f = soak(60, 4, 2, 7);
    assert_eq!((f.kills, f.stalls), (4, 2), "every strike landed before the budget was met: {f:#?}");
    assert!(f.aborted >= 1, "some kill should land mid-trial: {f:#?}");
    f.assert_clean(60);
}

#[test]
#[ignore = "the full soak, a few minutes: cargo test --release --test soak -- --ignored --nocapture"]
fn the_full_soak_1000_trials_20_kills_10_stalls() {
    let f = soak(1000, 20, 10, 2026);
    f.assert_clean(1000);
}
