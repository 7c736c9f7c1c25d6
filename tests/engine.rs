//! The episode engine and campaigns on the simulator, with real SQLite files.

mod common;

use std::collections::BTreeSet;
use std::process::Stdio;
use std::time::Duration;

use aquabot_store::{SqliteStore, TrialState, TrialStore};
use common::*;

fn trials(db: &std::path::Path, study: &str) -> Vec<aquabot_store::TrialRecord> {
    rt().block_on(async {
        let store = SqliteStore::open_existing(db).await.unwrap();
        let id = store.find_study(study).await.unwrap().expect("study exists");
        let t = store.trials(id).await.unwrap();
        store.close().await;
        t
    })
}

/// Waits (up to a minute, however busy the host) until the study has a RUNNING trial numbered
/// `at_least` or more, read from the store as another process writes it; returns its number.
fn wait_for_running(db: &std::path::Path, study: &str, at_least: i64) -> i64 {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let running = rt().block_on(async {
            let store = SqliteStore::open_read_only(db).await.ok()?;
            let id = store.find_study(study).await.ok()??;
            let t = store.trials(id).await.ok()?;
            store.close().await;
            t.iter().find(|t| t.state == TrialState::Running && t.number >= at_least).map(|t| t.number)
        });
        if let Some(n) = running {
            return n;
        }
        assert!(std::time::Instant::now() < deadline, "no RUNNING trial numbered {at_least} or more within 60 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_ten_episode_expert_campaign_records_ten_complete_trials() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("c.db");
    let out = aquabot()
        .args(["run"])
        .arg(repo().join("experiments/grasping_expert_baseline.yaml"))
        .arg("--db")
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("10/10 COMPLETE"), "{stdout}");
    let t = trials(&db, "grasping_expert_baseline");
    assert_eq!(t.len(), 10);
    assert!(t.iter().all(|t| t.state == TrialState::Complete));
    let successes = t.iter().filter(|t| t.success == Some(true)).count();
    assert!(successes >= 9, "the expert succeeded in only {successes}/10 at base speed");
    for trial in &t {
        assert_eq!(trial.params.len(), 5, "params of trial {}", trial.number);
        assert!(trial.params.values().all(|v| *v == 1.0));
        if trial.success == Some(true) {
            let ct = trial.completion_time_s.unwrap();
            assert!(ct > 1.0 && ct < 60.0);
            assert_eq!(trial.value, Some(ct));
        }
    }
    // Events and telemetry for every trial.
    rt().block_on(async {
        let store = SqliteStore::open_existing(&db).await.unwrap();
        for trial in &t {
            let r = aquabot_store::TrialRef { trial_id: trial.trial_id, number: trial.number };
            let events = store.events(r).await.unwrap();
            let kinds: Vec<&str> = events.iter().map(|e| e.kind.as_str()).collect();
            assert!(kinds.contains(&"reset_done") && kinds.contains(&"stage_start"), "{kinds:?}");
            assert!(store.telemetry_len(r).await.unwrap() > 50);
        }
        store.close().await;
    });
}

#[test]
fn kill_9_at_random_moments_loses_and_duplicates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    let exp = repo().join("experiments/grasping_expert_baseline.yaml");
    // Paced at 40x real time an episode (~17 simulated s) takes ~0.4 s. Each kill waits for a
    // trial the last one did not see to be RUNNING, then strikes at once (the first) or up to
    // 0.3 s later, so at least one lands mid-trial and the rest anywhere near it.
    let mut rng = aquabot_types::rng::Rng::new(2024);
    let mut next = 0;
    for k in 0..3 {
        let mut child = aquabot()
            .arg("run")
            .arg(&exp)
            .arg("--db")
            .arg(&db)
            .args(["--pace", "40"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        next = wait_for_running(&db, "grasping_expert_baseline", next) + 1;
        if k > 0 {
            std::thread::sleep(Duration::from_millis(rng.range(0.0, 300.0) as u64));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
    }
    let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db, "grasping_expert_baseline");
    let complete = t.iter().filter(|t| t.state == TrialState::Complete).count();
    assert_eq!(complete, 10, "the budget of COMPLETE trials");
    let numbers: BTreeSet<i64> = t.iter().map(|t| t.number).collect();
    assert_eq!(numbers.len(), t.len(), "trial numbers must be unique");
    assert_eq!(numbers, (0..t.len() as i64).collect(), "numbers are 0..n without gaps");
    let aborted: Vec<_> = t.iter().filter(|t| t.state == TrialState::Fail).collect();
    assert!(!aborted.is_empty(), "three kills mid-campaign should leave at least one aborted trial");
    for a in &aborted {
        assert_eq!(a.failure_reason.as_deref(), Some("aborted"), "trial {}", a.number);
    }
    assert!(t.iter().all(|t| t.state != TrialState::Running));
}

#[test]
fn ctrl_c_aborts_the_current_trial_cleanly_and_a_rerun_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("i.db");
    let exp = repo().join("experiments/grasping_expert_baseline.yaml");
    let child = aquabot()
        .arg("run")
        .arg(&exp)
        .arg("--db")
        .arg(&db)
        .args(["--pace", "40"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A trial under way: the interrupt lands in it, however busy the host.
    wait_for_running(&db, "grasping_expert_baseline", 1);
    let status = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db, "grasping_expert_baseline");
    assert!(t.iter().all(|t| t.state != TrialState::Running), "no trial may be left RUNNING");
    let interrupted = t.iter().filter(|t| t.failure_reason.as_deref() == Some("interrupted")).count();
    assert_eq!(interrupted, 1);
    let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).output().unwrap();
    assert!(out.status.success());
    let t = trials(&db, "grasping_expert_baseline");
    assert_eq!(t.iter().filter(|t| t.state == TrialState::Complete).count(), 10);
}

#[test]
fn a_task_written_only_in_yaml_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("y.db");
    let out = aquabot()
        .arg("run")
        .arg(repo().join("tests/fixtures/yaml_only_experiment.yaml"))
        .arg("--db")
        .arg(&db)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db, "block_pickup_eval");
    assert_eq!(t.len(), 3);
    assert!(t.iter().all(|t| t.task_name.as_deref() == Some("block_pickup")));
    assert!(t.iter().filter(|t| t.success == Some(true)).count() >= 2, "{t:?}");
    // Its speed dimensions are its own: four, not the paper's five.
    assert_eq!(t[0].params.len(), 4);
}

#[test]
fn episode_prints_a_json_result_and_rejects_bad_params() {
    let task = repo().join("tasks/grasping.yaml");
    let out = aquabot()
        .arg("episode")
        .arg(&task)
        .args(["--seed", "3", "--json", "--params", "surge=1.2,yaw=0.9"])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["task"], "grasping");
    assert!(v["success"].is_boolean());
    assert_eq!(out.status.code(), Some(if v["success"] == true { 0 } else { 1 }));
    assert!(v["events"].as_array().unwrap().iter().any(|e| e["kind"] == "stage_start"));
    for bad in ["thrust=2", "surge=-1", "surge", "roll=1.5"] {
        let out = aquabot().arg("episode").arg(&task).args(["--params", bad]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "--params {bad}");
    }
}

#[test]
fn safety_limits_end_the_episode_as_a_fault_with_the_reason() {
    use aquabot_engine::clock::SimClock;
    use aquabot_engine::episode::{run_episode, EpisodePlan, Outcome};
    use std::sync::atomic::AtomicBool;
    let loaded = aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap();
    let run = |task: &aquabot_spec::TaskSpec| {
        let plan = EpisodePlan {
            task,
            task_dir: loaded.dir(),
            policy_override: None,
            gains: [1.0; 6],
            seed: 5,
            telemetry_hz: 10.0,
            record_cameras: Vec::new(),
            jaw_gauge: None,
            operator: None,
        };
        let mut robot = sim_robots().build().unwrap();
        let mut clock = SimClock::new();
        let mut tel = Vec::new();
        rt().block_on(run_episode(robot.as_mut(), &mut clock, &plan, &mut tel, &AtomicBool::new(false))).unwrap()
    };
    // Depth: the rock lies deeper than this limit allows the robot to go.
    let mut shallow = loaded.spec.clone();
    shallow.safety.max_depth_m = Some(1.2);
    let r = run(&shallow);
    assert_eq!(r.outcome, Outcome::Fault);
    assert!(r.failure_reason.as_deref().unwrap().starts_with("safety: depth"), "{:?}", r.failure_reason);
    assert!(r.events.iter().any(|e| e.kind == "fault"));
    // Geofence: a box whose floor is above the rock: reaching down for it leaves the fence.
    let mut fenced = loaded.spec.clone();
    fenced.safety.geofence = Some(aquabot_spec::Region { min: [-1.9, -1.9, 0.2], max: [1.9, 1.9, 1.5] });
    let r = run(&fenced);
    assert_eq!(r.outcome, Outcome::Fault);
    assert!(r.failure_reason.as_deref().unwrap().contains("geofence"), "{:?}", r.failure_reason);
}

#[test]
fn a_sweep_runs_each_grid_point_for_its_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let out = aquabot()
        .arg("run")
        .arg(repo().join("experiments/speed_sweep.yaml"))
        .arg("--db")
        .arg(&db)
        .args(["--episodes", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t = trials(&db, "speed_sweep");
    assert_eq!(t.len(), 16, "8 grid points x 2 episodes");
    for gain in [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0] {
        let label = format!("gain={gain}");
        let at: Vec<_> = t.iter().filter(|t| t.variant.as_deref() == Some(label.as_str())).collect();
        assert_eq!(at.len(), 2, "{label}");
        assert!(at.iter().all(|t| t.mode.as_deref() == Some("sweep") && t.params.values().all(|v| *v == gain)));
    }
}

/// The embedded simulator's robots, from the factory the workflows use.
fn sim_robots() -> Box<dyn aquabot_robot::RobotFactory> {
    aquabot_backends::for_rig(None, &aquabot_robot::RobotRequest::default()).expect("the simulator's factory")
}

#[test]
fn a_self_learning_campaign_records_its_recommendation_and_confirms_it_on_paired_fresh_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("r.db");
    let exp = dir.path().join("confirmed.yaml");
    std::fs::write(
        &exp,
        format!(
            "name: confirmed\nkind: self_learning\ntask: {}\nepisodes: 4\nseed: 3\n\
             exploration: {{initial_random: 2, epsilon: 0.0}}\nconfirm: {{episodes: 2}}\n",
            repo().join("tasks/grasping.yaml").display()
        ),
    )
    .unwrap();
    let run = || {
        let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let stdout = run();
    assert!(stdout.contains("4/4 COMPLETE"), "confirmations are not part of the budget: {stdout}");
    assert!(stdout.contains("recommended (from 4 trials)"), "{stdout}");
    assert!(stdout.contains("confirmation"), "{stdout}");
    let t = trials(&db, "confirmed");
    let (confirm, learning): (Vec<_>, Vec<_>) = t.iter().partition(|t| t.mode.as_deref() == Some("confirm"));
    assert_eq!(learning.len(), 4);
    assert_eq!(confirm.len(), 4, "2 pairs");
    let rec = rt().block_on(async {
        let store = SqliteStore::open_existing(&db).await.unwrap();
        let id = store.find_study("confirmed").await.unwrap().unwrap();
        let r = store.recommendation(id).await.unwrap();
        store.close().await;
        r
    });
    let rec = rec.expect("a recommendation recorded");
    assert_eq!(rec.trials_used, 4);
    assert_eq!(rec.params.len(), 5);
    let learning_seeds: BTreeSet<i64> = learning.iter().filter_map(|t| t.seed).collect();
    for arm in ["recommended", "base"] {
        let at: Vec<_> = confirm.iter().filter(|t| t.variant.as_deref() == Some(arm)).collect();
        assert_eq!(at.len(), 2, "{arm}");
        for t in &at {
            assert_eq!(t.state, TrialState::Complete);
            assert!(!learning_seeds.contains(&t.seed.unwrap()), "a confirmation reused a campaign seed");
            if arm == "base" {
                assert!(t.params.values().all(|v| *v == 1.0), "{:?}", t.params);
            } else {
                for (k, v) in &rec.params {
                    assert!((t.params[k] - v).abs() < 1e-9, "{k}: ran {} for the recommended {v}", t.params[k]);
                }
            }
        }
    }
    let seeds = |arm: &str| -> BTreeSet<i64> {
        confirm.iter().filter(|t| t.variant.as_deref() == Some(arm)).filter_map(|t| t.seed).collect()
    };
    assert_eq!(seeds("recommended"), seeds("base"), "pairs share their seeds");
    assert_eq!(seeds("base").len(), 2, "each pair has its own seed");

    // A rerun finds the budget met and the confirmation complete: nothing new, the same summary.
    let again = run();
    assert_eq!(trials(&db, "confirmed").len(), 8, "{again}");
    assert!(again.contains("recommended (from 4 trials)"), "{again}");

    // The report tabulates the pair and keeps confirmations out of the learning curve's study row.
    let out = aquabot().arg("report").arg("--db").arg(&db).arg("--out").arg(dir.path().join("rep")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(dir.path().join("rep/report.md")).unwrap();
    let row =
        md.lines().find(|l| l.starts_with("| confirmed | 4 |")).unwrap_or_else(|| panic!("no confirmation row: {md}"));
    assert_eq!(row.matches("/2").count(), 2, "2 episodes per arm: {row}");
    assert!(md.contains("Recommendation, confirmed"), "{md}");
    let summary = md.lines().find(|l| l.starts_with("| confirmed | grasping |")).expect("the self-learning row");
    assert!(summary.contains("| 4 |"), "4 learning trials, not 8: {summary}");
}
