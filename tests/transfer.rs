//! Speed transfer: which speed vector a transfer takes from its source study (`source.pick`), and
//! from which store (`source.store`, opened read-only).

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use aquabot_engine::workflows::campaign::learned_params;
use aquabot_spec::experiment::{Pick, Source};
use aquabot_spec::Axis;
use aquabot_store::{NewStudy, SqliteStore, TrialOutcome, TrialState, TrialStore};
use common::*;

/// Completion time of a synthetic campaign: a bowl with its floor (10 s) at 1.6 on every axis.
fn bowl(p: &[f64]) -> f64 {
    10.0 + 8.0 * p.iter().map(|x| (x - 1.6) * (x - 1.6)).sum::<f64>()
}

/// Writes a COMPLETE study of `points` (axis values, completion time) into `db`.
fn write_study(db: &Path, name: &str, axes: &[&str], points: &[(Vec<f64>, f64)]) {
    rt().block_on(async {
        let store = SqliteStore::open(db).await.unwrap();
        let study = store
            .get_or_create_study(&NewStudy {
                name: name.into(),
                kind: "self_learning".into(),
                experiment: None,
                task: None,
                episode_budget: Some(points.len() as i64),
                user_attrs: BTreeMap::new(),
            })
            .await
            .unwrap();
        for (p, v) in points {
            let named: Vec<(&str, f64)> = axes.iter().copied().zip(p.iter().copied()).collect();
            let trial = expert_trial(&named);
            let t = store.start_trial(study, &trial).await.unwrap();
            let outcome = TrialOutcome {
                state: TrialState::Complete,
                value: Some(*v),
                success: true,
                completion_time_s: Some(*v),
                failure_reason: None,
                episode_duration_s: Some(*v),
                events: Vec::new(),
                telemetry: Vec::new(),
                user_attrs: BTreeMap::new(),
            };
            store.finish_trial(t, &outcome).await.unwrap();
        }
        store.close().await;
    });
}

/// `n` points spread over [0.5, 3]^dims (a fixed low-discrepancy sequence), valued by `bowl`
/// with +-0.5 s of deterministic noise.
fn campaign(n: usize, dims: usize) -> Vec<(Vec<f64>, f64)> {
    let primes = [2.0, 3.0, 5.0, 7.0, 11.0];
    (1..=n)
        .map(|i| {
            let p: Vec<f64> = (0..dims)
                .map(|d| {
                    // Halton sequence in base primes[d].
                    let (mut f, mut r, mut k) = (1.0, 0.0, i as f64);
                    while k > 0.0 {
                        f /= primes[d];
                        r += f * (k % primes[d]);
                        k = (k / primes[d]).floor();
                    }
                    0.5 + 2.5 * r
                })
                .collect();
            let noise = 0.5 * ((i as f64 * 12.9898).sin() * 43758.5453).fract();
            let v = bowl(&p) + noise;
            (p, v)
        })
        .collect()
}

#[test]
fn the_surrogate_pick_follows_the_history_not_one_lucky_trial() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("source.db");
    let mut points = campaign(60, 2);
    // One lucky episode far from where the campaign is consistently fast.
    points.push((vec![2.9, 0.6], 5.0));
    write_study(&db, "noisy", &["surge", "yaw"], &points);

    let pick = |pick: Pick| {
        let source = Source { study: "noisy".into(), store: None, pick };
        rt().block_on(async {
            let store = SqliteStore::open_read_only(&db).await.unwrap();
            let mut p = learned_params(&store, &source, 5001).await.unwrap();
            p.sort_by_key(|(a, _)| a.name());
            p
        })
    };
    let best = pick(Pick::BestTrial);
    assert_eq!(best, vec![(Axis::Surge, 2.9), (Axis::Yaw, 0.6)], "best_trial is the fastest single trial");
    let learned = pick(Pick::Surrogate);
    let axes: Vec<Axis> = learned.iter().map(|(a, _)| *a).collect();
    assert_eq!(axes, [Axis::Surge, Axis::Yaw]);
    let values: Vec<f64> = learned.iter().map(|(_, v)| *v).collect();
    assert!(
        bowl(&values) < 14.0,
        "the surrogate's pick {values:?} should lie near the bowl's floor at 1.6 (true time {:.1} s), not at the lucky trial",
        bowl(&values)
    );
    assert_eq!(pick(Pick::Surrogate), learned, "the same history and seed pick the same vector");
}

/// A transfer of grasping onto itself, one episode per arm, from `study` in `other/source.db`.
fn write_transfer(dir: &Path, name: &str, study: &str) -> std::path::PathBuf {
    let task = repo().join("tasks/grasping.yaml");
    let path = dir.join(format!("{name}.yaml"));
    let t = task.display();
    let text = format!(
        "name: {name}\nkind: transfer\ntask: {t}\nepisodes: 1\nseed: 21\n\
         source: {{study: {study}, store: other/source.db}}\ntasks: [{t}]\n"
    );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_transfer_reads_its_source_from_the_store_it_names_and_leaves_that_store_alone() {
    let dir = tempfile::tempdir().unwrap();
    let source_db = dir.path().join("other/source.db");
    std::fs::create_dir_all(source_db.parent().unwrap()).unwrap();
    let axes = ["surge", "sway", "heave", "yaw", "pitch"];
    let fast = vec![1.3, 1.2, 1.1, 1.4, 1.0];
    write_study(&source_db, "elsewhere", &axes, &[(vec![0.8; 5], 20.0), (fast.clone(), 12.0), (vec![2.5; 5], 30.0)]);
    let before = std::fs::read(&source_db).unwrap();

    let exp = write_transfer(dir.path(), "t_transfer_elsewhere", "elsewhere");
    let db = dir.path().join("runs.db");
    let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // (SQLite may add empty -wal/-shm files beside it to read it; the database itself is unchanged.)
    assert!(std::fs::read(&source_db).unwrap() == before, "the source store is only read");

    let q = "SELECT p.param_name, p.param_value FROM trial_params p JOIN aquabot_trials a ON a.trial_id = p.trial_id
             WHERE a.variant = 'grasping/learned' ORDER BY p.param_name";
    let r = rt().block_on(aquabot_store::query::run_read_only(&db, q)).unwrap();
    let got: BTreeMap<String, f64> =
        r.rows.iter().map(|row| (row[0].clone().unwrap(), row[1].clone().unwrap().parse().unwrap())).collect();
    let want: BTreeMap<String, f64> = axes.iter().map(|a| a.to_string()).zip(fast).collect();
    assert_eq!(got, want, "the learned arm ran at the source store's best trial");

    // A source study that is in neither store is a setup error that names it.
    let missing = write_transfer(dir.path(), "t_transfer_missing", "nowhere");
    let out = aquabot().arg("run").arg(&missing).arg("--db").arg(&db).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("`nowhere`"), "{}", String::from_utf8_lossy(&out.stderr));
}

/// `pick: surrogate` takes the recommendation the source campaign recorded for its history; once
/// the study has grown past it, it recommends again from the whole history.
#[test]
fn the_surrogate_pick_reads_the_recorded_recommendation() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("source.db");
    write_study(&db, "recorded", &["surge", "yaw"], &campaign(30, 2));
    let recorded = aquabot_store::Recommendation {
        trials_used: 30,
        method: "failure_aware".into(),
        params: BTreeMap::from([("surge".to_string(), 1.234), ("yaw".to_string(), 2.345)]),
        predicted_value: Some(11.0),
        predicted_success: Some(0.9),
        predicted_time_s: Some(10.0),
    };
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let id = store.find_study("recorded").await.unwrap().unwrap();
        store.record_recommendation(id, &recorded).await.unwrap();
        // The same fit again is left as it was.
        store
            .record_recommendation(id, &aquabot_store::Recommendation { method: "other".into(), ..recorded.clone() })
            .await
            .unwrap();
        assert_eq!(store.recommendation(id).await.unwrap().as_ref(), Some(&recorded));
        store.close().await;
    });
    let pick = || {
        let source = Source { study: "recorded".into(), store: None, pick: Pick::Surrogate };
        rt().block_on(async {
            let store = SqliteStore::open_read_only(&db).await.unwrap();
            let mut p = learned_params(&store, &source, 5001).await.unwrap();
            p.sort_by_key(|(a, _)| a.name());
            p
        })
    };
    assert_eq!(pick(), vec![(Axis::Surge, 1.234), (Axis::Yaw, 2.345)]);
    // Five more trials: the recorded recommendation is stale, the pick is a fit of all 35.
    write_study(&db, "recorded", &["surge", "yaw"], &campaign(5, 2));
    let refit = pick();
    assert_ne!(refit, vec![(Axis::Surge, 1.234), (Axis::Yaw, 2.345)]);
    let values: Vec<f64> = refit.iter().map(|(_, v)| *v).collect();
    assert!(bowl(&values) < 14.0, "{values:?}");
}
