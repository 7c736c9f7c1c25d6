//! Several workers on one study: threads of one process (`aquabot run --workers N`) and
//! processes (`aquabot worker`), one of them killed with SIGKILL mid-trial, on an SQLite file and
//! on a real PostgreSQL server the test starts (`initdb` in a temporary folder, a loopback port).
//! Each ends with the budget met exactly, every number once, nothing left RUNNING, and every
//! suggestion replayable from the store; optuna loads the PostgreSQL study and asks it a trial.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, Instant};

use aquabot_optim::study::{build_optimizer, history_at_ask, with_pending};
use aquabot_store::{AnyStore, PgStore, SqliteStore, TrialRecord, TrialRef, TrialState, TrialStore};
use common::*;

const EXPERIMENT: &str = "experiments/grasping_self_learning_expert.yaml";
const STUDY: &str = "grasping_self_learning_expert";

/// The study's trials as the store holds them now (None until the study exists): an SQLite
/// file read-only, or a PostgreSQL database by URL.
fn trials(db: &Path) -> Option<Vec<TrialRecord>> {
    rt().block_on(async {
        let store = match aquabot_store::postgres::url_of(db) {
            Some(url) => AnyStore::Postgres(PgStore::open(url).await.ok()?),
            None => AnyStore::Sqlite(SqliteStore::open_read_only(db).await.ok()?),
        };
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
fn three_workers_in_one_process_meet_the_budget_exactly_and_every_suggestion_replays() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("w.db");
    let out = aquabot()
        .arg("run")
        .arg(repo().join(EXPERIMENT))
        .args(["--episodes", "24", "--confirm", "0", "--workers", "3", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db).expect("the study exists");
    assert_budget_met(&t, 24);
    let workers: BTreeSet<String> = t.iter().map(worker_of).collect();
    assert_eq!(workers.len(), 3, "trials were not shared by three workers: {workers:?}");
    // The workers ran side by side: most trials were chosen while another's was RUNNING.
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
    killed_worker_on(&dir.path().join("shared.db"), 16);
}

/// Two `aquabot worker` processes on the store `db`, the first killed mid-trial: the second marks
/// its trial FAIL/aborted when its heartbeat has been silent for the grace period, and meets the
/// budget. Returns the study's trials.
fn killed_worker_on(db: &Path, budget: u32) -> Vec<TrialRecord> {
    let db = db.to_path_buf();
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
        let store = AnyStore::open_existing(&db).await.unwrap();
        store.events(TrialRef { trial_id: killed.trial_id, number: killed.number }).await.unwrap()
    });
    let why = events.iter().find(|e| e.kind == "aborted").map(|e| e.detail.to_string()).unwrap_or_default();
    assert!(why.contains("heartbeat stopped"), "{events:?}");
    assert!(t.iter().any(|t| t.number > killed.number && worker_of(t).contains(&second_pid)));
    assert_replayable(&t, budget as u64);
    t
}

/// A PostgreSQL server from Debian's packages (bootstrap.sh installs them) in a temporary folder,
/// on a free loopback port, trusting local connections; run by the `postgres` user when the
/// tests run as root (initdb refuses root). Stopped, and its folder removed, on drop.
struct PgServer {
    dir: tempfile::TempDir,
    bin: std::path::PathBuf,
    port: u16,
    root: bool,
}

impl PgServer {
    fn start() -> PgServer {
        let bin = std::fs::read_dir("/usr/lib/postgresql")
            .ok()
            .and_then(|d| d.flatten().map(|e| e.path().join("bin")).find(|b| b.join("initdb").exists()))
            .expect("PostgreSQL's server (Debian's postgresql package, which bootstrap.sh installs) is not installed");
        let root = std::process::Command::new("id").arg("-u").output().unwrap().stdout.starts_with(b"0");
        let dir = tempfile::tempdir().unwrap();
        if root {
            let owner = std::process::Command::new("chown").arg("postgres").arg(dir.path()).status().unwrap();
            assert!(owner.success(), "cannot hand the server's folder to the postgres user");
        }
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let server = PgServer { dir, bin, port, root };
        let data = server.dir.path().join("data");
        server.pg("initdb", &["-D", data.to_str().unwrap(), "-U", "aquabot", "--auth=trust", "-E", "UTF8"]);
        let opts = format!("-p {port} -k {} -c listen_addresses=127.0.0.1", server.dir.path().display());
        let log = server.dir.path().join("log");
        server.pg("pg_ctl", &["-D", data.to_str().unwrap(), "-o", &opts, "-l", log.to_str().unwrap(), "-w", "start"]);
        server
    }

    /// Runs one of the server's programs (as `postgres` when root); panics with its output if it fails.
    fn pg(&self, program: &str, args: &[&str]) {
        let exe = self.bin.join(program);
        let mut cmd = if self.root {
            let mut c = std::process::Command::new("runuser");
            c.args(["-u", "postgres", "--"]).arg(&exe);
            c
        } else {
            std::process::Command::new(&exe)
        };
        let out = cmd.args(args).current_dir(self.dir.path()).output().unwrap();
        assert!(
            out.status.success(),
            "{program}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// A new database on the server, by URL.
    fn database(&self, name: &str) -> String {
        self.pg("createdb", &["-h", "127.0.0.1", "-p", &self.port.to_string(), "-U", "aquabot", name]);
        format!("postgres://aquabot@127.0.0.1:{}/{name}", self.port)
    }
}

impl Drop for PgServer {
    fn drop(&mut self) {
        let data = self.dir.path().join("data");
        let exe = self.bin.join("pg_ctl");
        let mut cmd = if self.root {
            let mut c = std::process::Command::new("runuser");
            c.args(["-u", "postgres", "--"]).arg(&exe);
            c
        } else {
            std::process::Command::new(&exe)
        };
        let _ = cmd.args(["-D", data.to_str().unwrap_or_default(), "-m", "immediate", "stop"]).output();
    }
}

#[test]
fn two_workers_share_a_postgres_study_one_killed_and_optuna_reads_and_asks_it() {
    let server = PgServer::start();
    let url = server.database("shared");
    let t = killed_worker_on(Path::new(&url), 16);
    // The study as optuna itself reads it from PostgreSQL: every trial, then one more asked.
    let script = format!(
        "import optuna\n\
         s = optuna.load_study(study_name='{STUDY}', storage='{}')\n\
         ts = s.get_trials()\n\
         print(len(ts), sum(t.state == optuna.trial.TrialState.COMPLETE for t in ts), len(ts[0].params))\n\
         print('asked', s.ask().number)\n",
        url.replace("postgres://", "postgresql+psycopg2://")
    );
    let out = std::process::Command::new(venv_python()).arg("-c").arg(&script).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let complete = t.iter().filter(|t| t.state == TrialState::Complete).count();
    assert!(stdout.contains(&format!("{} {complete} 5\n", t.len())), "optuna read: {stdout}");
    assert!(stdout.contains(&format!("asked {}", t.len())), "{stdout}");
}

/// Three workers in one process on a PostgreSQL study named by the experiment's own `store:`,
/// then `aquabot sql` (read-only), `report` and `ask`/`tell` on the same database.
#[test]
fn three_workers_in_one_process_on_postgres_then_sql_report_and_ask_tell_on_it() {
    let server = PgServer::start();
    let url = server.database("threads");
    // The experiment as a user writes it for a shared study: the store is the database's URL.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join(EXPERIMENT)).unwrap();
    let task = repo().join("tasks/grasping.yaml");
    let text = text
        .replace("task: ../tasks/grasping.yaml", &format!("task: {}", task.display()))
        .replace("store: ../runs/aquabot.db", &format!("store: {url}"));
    let exp = dir.path().join("shared.yaml");
    std::fs::write(&exp, text).unwrap();
    let out =
        aquabot().arg("run").arg(&exp).args(["--episodes", "20", "--confirm", "0", "--workers", "3"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(Path::new(&url)).expect("the study exists");
    assert_budget_met(&t, 20);
    assert_eq!(t.iter().map(worker_of).collect::<BTreeSet<_>>().len(), 3);
    assert_replayable(&t, 20);

    // Read-only SQL: the views answer, a write is refused (exit 2) and changes nothing.
    let sql = |q: &str| aquabot().args(["sql", "--csv", "--db", &url, q]).output().unwrap();
    let out = sql("SELECT study, complete, running FROM campaign_progress");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("{STUDY},20,0")), "{:?}", out);
    let out = sql("DELETE FROM aquabot_telemetry");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("read-only"), "{:?}", out);
    let out = sql("SELECT COUNT(*) FROM aquabot_telemetry WHERE trial_id > 0");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("\n0\n"), "the write went through: {out:?}");

    // The report reads the database as it reads a file.
    let out_dir = dir.path().join("report");
    let report = aquabot().args(["report", "--db", &url, "--out"]).arg(&out_dir).output().unwrap();
    assert!(report.status.success(), "{}", String::from_utf8_lossy(&report.stderr));
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    assert!(md.contains(STUDY) && md.contains("| 20 "), "{md}");

    // A person with a stopwatch on the same database.
    let ask = aquabot()
        .args(["ask", "--db", &url, "--study", "by-hand", "--json", "--experiment"])
        .arg(&exp)
        .output()
        .unwrap();
    assert!(ask.status.success(), "{}", String::from_utf8_lossy(&ask.stderr));
    let asked: serde_json::Value = serde_json::from_slice(&ask.stdout).unwrap();
    assert_eq!(asked["trial"], 0);
    let tell = aquabot()
        .args(["tell", "--db", &url, "--study", "by-hand", "--trial", "0", "--value", "7.5"])
        .output()
        .unwrap();
    assert!(tell.status.success(), "{}", String::from_utf8_lossy(&tell.stderr));
    let out = sql("SELECT state, value FROM trial_summary WHERE study = 'by-hand'");
    assert!(String::from_utf8_lossy(&out.stdout).contains("COMPLETE,7.5"), "{out:?}");
}
