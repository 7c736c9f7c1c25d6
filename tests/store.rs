//! The trial store: Optuna reads what we write; trials are never lost or duplicated; `aquabot sql`
//! cannot write.

mod common;

use std::collections::BTreeMap;

use aquabot_store::{Event, NewStudy, NewTrial, SqliteStore, TelemetryRow, TrialOutcome, TrialState, TrialStore};
use common::*;

fn new_study(name: &str) -> NewStudy {
    NewStudy {
        name: name.into(),
        kind: "self_learning".into(),
        experiment: None,
        task: None,
        episode_budget: Some(5),
        user_attrs: BTreeMap::from([("task".to_string(), serde_json::json!("grasping"))]),
    }
}

fn new_trial(surge: f64, yaw: f64) -> NewTrial {
    let mut t = expert_trial(&[("surge", surge), ("yaw", yaw)]);
    t.system_attrs.insert("aquabot:mode".to_string(), serde_json::json!("explore"));
    t
}

fn outcome(value: f64) -> TrialOutcome {
    TrialOutcome {
        state: TrialState::Complete,
        value: Some(value),
        success: true,
        completion_time_s: Some(value),
        failure_reason: None,
        episode_duration_s: Some(value + 4.0),
        events: vec![Event { t_s: 0.0, kind: "stage_start".into(), detail: serde_json::json!({"stage": "grasp"}) }],
        telemetry: (0..20)
            .map(|i| TelemetryRow {
                t_s: i as f64 * 0.1,
                position_m: [0.1 * i as f64, 0.0, 0.5],
                rpy_rad: [0.0; 3],
                velocity_body_mps: [0.2, 0.0, 0.0],
                gripper_opening: 1.0,
                action: [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            })
            .collect(),
        user_attrs: BTreeMap::new(),
    }
}

#[test]
fn optuna_loads_a_campaign_written_by_the_store() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("runs/campaign.db");
    let written = rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let study = store.get_or_create_study(&new_study("grasping_self_learning")).await.unwrap();
        let mut written = Vec::new();
        for (i, (s, y)) in [(1.0, 1.0), (2.5, 0.7), (0.6, 2.9), (1.7, 1.2)].into_iter().enumerate() {
            let t = store.start_trial(study, &new_trial(s, y)).await.unwrap();
            assert_eq!(t.number, i as i64);
            let v = 10.0 + i as f64;
            store.finish_trial(t, &outcome(v)).await.unwrap();
            written.push((t.number, s, y, v));
        }
        // A failed trial: Optuna sees it as FAIL without a value.
        let t = store.start_trial(study, &new_trial(3.0, 3.0)).await.unwrap();
        let mut fail = outcome(0.0);
        fail.state = TrialState::Fail;
        fail.value = None;
        fail.success = false;
        fail.failure_reason = Some("fault: left the geofence".into());
        store.finish_trial(t, &fail).await.unwrap();
        store.close().await;
        written
    });

    let script = r#"
import json, sys, optuna
optuna.logging.set_verbosity(optuna.logging.WARNING)
s = optuna.load_study(study_name="grasping_self_learning", storage="sqlite:///" + sys.argv[1])
out = {"direction": s.direction.name, "user_attrs": s.user_attrs, "trials": [
    {"number": t.number, "state": t.state.name, "params": t.params, "value": t.value,
     "dist": {k: [d.low, d.high] for k, d in t.distributions.items()},
     "system_attrs": t.system_attrs} for t in s.trials]}
t = s.ask()  # Optuna can carry on the study too
out["next_number"] = t.number
print(json.dumps(out))
"#;
    let res = std::process::Command::new(venv_python()).arg("-c").arg(script).arg(&db).output().unwrap();
    assert!(res.status.success(), "optuna failed: {}", String::from_utf8_lossy(&res.stderr));
    let v: serde_json::Value = serde_json::from_slice(&res.stdout).unwrap();
    assert_eq!(v["direction"], "MINIMIZE");
    assert_eq!(v["user_attrs"]["task"], "grasping");
    let trials = v["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 5);
    for (number, s, y, value) in written {
        let t = &trials[number as usize];
        assert_eq!(t["number"], number);
        assert_eq!(t["state"], "COMPLETE");
        assert_eq!(t["params"]["surge"].as_f64().unwrap(), s);
        assert_eq!(t["params"]["yaw"].as_f64().unwrap(), y);
        assert_eq!(t["value"].as_f64().unwrap(), value);
        assert_eq!(t["dist"]["surge"], serde_json::json!([0.5, 3.0]));
        assert_eq!(t["system_attrs"]["aquabot:mode"], "explore");
    }
    assert_eq!(trials[4]["state"], "FAIL");
    assert!(trials[4]["value"].is_null());
    assert_eq!(v["next_number"], 5);
}

#[test]
fn trials_are_never_duplicated_and_stale_ones_are_aborted() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let study = store.get_or_create_study(&new_study("s")).await.unwrap();
        // The same name gives the same study.
        assert_eq!(store.get_or_create_study(&new_study("s")).await.unwrap(), study);
        let a = store.start_trial(study, &new_trial(1.0, 1.0)).await.unwrap();
        store.finish_trial(a, &outcome(12.0)).await.unwrap();
        // Finishing twice is refused and changes nothing.
        let again = store.finish_trial(a, &outcome(99.0)).await;
        assert!(again.is_err());
        // A trial left RUNNING (the process died) is marked FAIL/aborted when the campaign resumes.
        let b = store.start_trial(study, &new_trial(2.0, 2.0)).await.unwrap();
        store.close().await;

        let store = SqliteStore::open(&db).await.unwrap();
        let aborted = store.abort_stale_trials(study, None).await.unwrap();
        assert_eq!(aborted, vec![b.number]);
        let trials = store.trials(study).await.unwrap();
        assert_eq!(trials.len(), 2);
        assert_eq!(trials[0].value, Some(12.0));
        assert_eq!(trials[0].state, TrialState::Complete);
        assert_eq!(trials[1].state, TrialState::Fail);
        assert_eq!(trials[1].failure_reason.as_deref(), Some("aborted"));
        assert_eq!(store.events(b).await.unwrap()[0].kind, "aborted");
        assert_eq!(store.telemetry_len(a).await.unwrap(), 20);
        let c = store.start_trial(study, &new_trial(1.5, 1.5)).await.unwrap();
        assert_eq!(c.number, 2);
        // Params outside their distribution are refused before anything is written.
        assert!(store.start_trial(study, &new_trial(9.0, 1.0)).await.is_err());
        assert_eq!(store.trials(study).await.unwrap().len(), 3);
    });
}

#[test]
fn sql_reads_and_refuses_writes_leaving_the_file_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("q.db");
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let study = store.get_or_create_study(&new_study("q")).await.unwrap();
        let t = store.start_trial(study, &new_trial(1.25, 2.0)).await.unwrap();
        store.finish_trial(t, &outcome(21.5)).await.unwrap();
        store.close().await;
    });
    let before = std::fs::read(&db).unwrap();
    // SQLite's WAL side files (-wal, -shm) may be created by any reader; they carry no data here.
    let listing = |d: &std::path::Path| {
        snapshot(d).into_iter().filter(|(p, _, _)| !p.to_string_lossy().ends_with("-shm")).collect::<Vec<_>>()
    };
    let listing_before: Vec<_> =
        listing(dir.path()).into_iter().filter(|(p, _, _)| !p.to_string_lossy().ends_with("-wal")).collect();

    for write in [
        "DELETE FROM trials",
        "UPDATE trial_values SET value = 0",
        "INSERT INTO studies (study_name) VALUES ('x')",
        "DROP TABLE trials",
        "CREATE TABLE t (x)",
    ] {
        let out = aquabot().args(["sql", "--db"]).arg(&db).arg(write).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{write}: {}", String::from_utf8_lossy(&out.stderr));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("read-only"), "{write}: {err}");
    }
    assert_eq!(std::fs::read(&db).unwrap(), before, "the store file changed");
    let after = listing(dir.path());
    let wal = dir.path().join("q.db-wal");
    assert!(!wal.exists() || std::fs::metadata(&wal).unwrap().len() == 0, "a write reached the WAL");
    let after: Vec<_> = after.into_iter().filter(|(p, _, _)| p != &wal).collect();
    assert_eq!(after, listing_before, "files appeared or changed beside the store");

    let out = aquabot()
        .args(["sql", "--db"])
        .arg(&db)
        .arg("SELECT study, number, state, surge, yaw, value, success FROM trial_summary")
        .arg("--csv")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text, "study,number,state,surge,yaw,value,success\nq,0,COMPLETE,1.25,2,21.5,1\n");

    let out = aquabot()
        .args(["sql", "--db"])
        .arg(&db)
        .arg("SELECT complete, success_rate FROM campaign_progress")
        .output()
        .unwrap();
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(table.contains("complete") && table.contains("(1 row)"), "{table}");

    // A reader that stops early (`aquabot sql ... | head`) ends the output quietly, table or CSV.
    let many = "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 200000) SELECT i FROM n";
    for csv in [false, true] {
        use std::io::Read;
        let mut child = aquabot()
            .args(["sql", "--db"])
            .arg(&db)
            .arg(many)
            .args(csv.then_some("--csv"))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut first = [0u8; 64];
        child.stdout.take().unwrap().read_exact(&mut first).unwrap();
        // The pipe's reading end is closed here, with most of the rows unwritten.
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success() && err.is_empty(), "csv {csv}: {:?} {err}", out.status);
    }

    let missing = aquabot().args(["sql", "--db"]).arg(dir.path().join("nope.db")).arg("SELECT 1").output().unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(!dir.path().join("nope.db").exists(), "sql must not create a database");
}

#[test]
fn every_event_kind_has_one_stored_name_that_reads_back() {
    use aquabot_store::EventKind;
    let names: std::collections::BTreeSet<&str> = EventKind::ALL.iter().map(|k| k.as_str()).collect();
    assert_eq!(names.len(), EventKind::ALL.len(), "two kinds share a name");
    for k in EventKind::ALL {
        assert_eq!(EventKind::from_name(k.as_str()), Some(k));
    }
    assert_eq!(EventKind::from_name("no_such_event"), None);
}

/// A tmpfs of a given size mounted on a folder for as long as it lives (the test needs the
/// right to mount, as root has here; where the OS refuses, it says so and is skipped).
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(size: &str) -> Option<SmallDisk> {
        let dir = tempfile::tempdir().unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(SmallDisk { dir })
    }
    fn grow(&self, size: &str) {
        let s = std::process::Command::new("mount")
            .args(["-o", &format!("remount,size={size}")])
            .arg(self.dir.path())
            .status()
            .unwrap();
        assert!(s.success());
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(self.dir.path()).status();
    }
}

/// A store whose disk fills mid-campaign: the campaign stops with an error that names the
/// file and says what to do; nothing committed is lost (integrity_check passes); once space is
/// freed the same command resumes to its budget, the trial the disk cut short marked aborted.
#[test]
fn a_full_disk_stops_the_campaign_saying_what_to_do_and_it_resumes_once_space_is_freed() {
    let Some(disk) = SmallDisk::mount("3m") else {
        eprintln!("skipped: this host does not let the test mount a tmpfs");
        return;
    };
    let db = disk.dir.path().join("trials.db");
    let run = || {
        aquabot()
            .args([
                "run",
                "experiments/grasping_self_learning_expert.yaml",
                "--episodes",
                "30",
                "--confirm",
                "0",
                "--db",
            ])
            .arg(&db)
            .current_dir(repo())
            .output()
            .unwrap()
    };
    let full = run();
    let stderr = String::from_utf8_lossy(&full.stderr);
    assert_eq!(full.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&db.display().to_string()) && stderr.contains("disk holding the store is full"),
        "{stderr}"
    );
    let sql = |q: &str| {
        let out = aquabot().args(["sql", "--db"]).arg(&db).args(["--csv", q]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).lines().nth(1).unwrap_or_default().to_string()
    };
    assert_eq!(sql("PRAGMA integrity_check"), "ok");
    let before: usize = sql("SELECT count(*) FROM trial_summary WHERE state = 'COMPLETE'").parse().unwrap();
    assert!(before > 0 && before < 30, "{before} trials were recorded before the disk filled");
    disk.grow("64m");
    let again = run();
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(sql("PRAGMA integrity_check"), "ok");
    // The trial the full disk cut is aborted; when the disk filled as a trial was being claimed,
    // none was cut (its row was never written) and none is aborted. Every number once either way.
    // (`coalesce`: where no trial has a failure reason, `sum` of the comparison is NULL.)
    let ended =
        sql("SELECT sum(state = 'COMPLETE'), sum(state = 'RUNNING'), coalesce(sum(failure_reason = 'aborted'), 0), \
         sum(state = 'FAIL'), count(DISTINCT number) = count(*) FROM trial_summary");
    assert!(
        ended == "30,0,1,1,1" || ended == "30,0,0,0,1",
        "COMPLETE, RUNNING, aborted, FAIL, numbers unique: {ended}"
    );
}

/// A demonstration dataset whose disk fills mid-collection: `demos collect` stops naming the
/// file and what to do; the episodes saved before are intact; once space is freed the same
/// command completes the rest, none stored twice.
#[test]
fn a_full_disk_stops_a_collection_and_it_completes_once_space_is_freed() {
    let Some(disk) = SmallDisk::mount("3m") else {
        eprintln!("skipped: this host does not let the test mount a tmpfs");
        return;
    };
    let dataset = disk.dir.path().join("demos.db");
    let collect = || {
        aquabot()
            .args(["demos", "collect", "--task", "tasks/grasping.yaml", "--episodes", "6", "--out"])
            .arg(&dataset)
            .current_dir(repo())
            .output()
            .unwrap()
    };
    let full = collect();
    let stderr = String::from_utf8_lossy(&full.stderr);
    assert_eq!(full.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&dataset.display().to_string()) && stderr.contains("is full"), "{stderr}");
    let sql = |q: &str| {
        let out = aquabot().args(["sql", "--db"]).arg(&dataset).args(["--csv", q]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).lines().nth(1).unwrap_or_default().to_string()
    };
    assert_eq!(sql("PRAGMA integrity_check"), "ok");
    let before: usize = sql("SELECT count(*) FROM demo_episodes").parse().unwrap();
    assert!(before < 6, "{before} episodes were saved before the disk filled");
    disk.grow("64m");
    let again = collect();
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(sql("PRAGMA integrity_check"), "ok");
    assert_eq!(sql("SELECT count(*), count(DISTINCT seed) FROM demo_episodes"), "6,6");
}

/// A store cut short, with flipped bits, or that is no store at all: each command names the file
/// and what to do, and neither panics. `aquabot run` exits 1 on the cut store (SQLite finds the
/// damage when it reads) and 2 where the file is not SQLite at all (its first bytes are checked
/// before the command starts, naming --db); `aquabot sql` exits 2.
#[test]
fn a_damaged_store_is_named_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.db");
    let out = aquabot()
        .args(["run", "experiments/grasping_expert_baseline.yaml", "--episodes", "2", "--db"])
        .arg(&good)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&good).unwrap();
    let mut flipped = bytes.clone();
    for i in (0..flipped.len()).step_by(997) {
        flipped[i] ^= 0x5a;
    }
    let damaged = [
        ("cut.db", bytes[..bytes.len() / 3].to_vec(), 1),
        ("flipped.db", flipped, 2),
        ("text.db", b"not a store at all\n".repeat(100), 2),
    ];
    for (name, content, code) in damaged {
        let db = dir.path().join(name);
        std::fs::write(&db, content).unwrap();
        let run = aquabot()
            .args(["run", "experiments/grasping_expert_baseline.yaml", "--db"])
            .arg(&db)
            .current_dir(repo())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(code), "{name}: {stderr}");
        assert!(stderr.contains(name) && stderr.contains("damaged or is not a store"), "{name}: {stderr}");
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        let sql = aquabot().args(["sql", "--db"]).arg(&db).arg("SELECT count(*) FROM trial_summary").output().unwrap();
        let stderr = String::from_utf8_lossy(&sql.stderr);
        assert_eq!(sql.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains("damaged or is not a store") && !stderr.contains("panicked"), "{name}: {stderr}");
    }
}
