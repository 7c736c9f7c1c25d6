//! Tables II and IV on stores written through the store's own API: the sorting task and BC
//! variants cannot run in the simulator without trained checkpoints, so the tests record their
//! trials directly, `scene` events included.

use std::collections::BTreeMap;
use std::path::Path;

use super::tables::{role, table1, table2, table3, table4, Role};
use super::*;
use aquabot_store::{Event, NewStudy, NewTrial, ParamValue, SpecText, StudyId, TrialMode, TrialOutcome, TrialState};
use aquabot_store::{SqliteStore, TrialStore};

const GRASPING: &str = include_str!("../../../tasks/grasping.yaml");
const SORTING: &str = include_str!("../../../tasks/trash_sorting.yaml");

fn spec(kind: &'static str, path: &str, text: &str) -> SpecText {
    SpecText { kind, path: path.into(), text: text.into(), sha256: format!("{kind}:{path}:{}", text.len()) }
}

async fn study(store: &SqliteStore, name: &str, experiment: &str, task: (&str, &str)) -> StudyId {
    let new = NewStudy {
        name: name.into(),
        kind: "evaluate".into(),
        experiment: Some(spec("experiment", &format!("experiments/{name}.yaml"), experiment)),
        task: Some(spec("task", task.0, task.1)),
        episode_budget: None,
        user_attrs: BTreeMap::new(),
    };
    store.get_or_create_study(&new).await.unwrap()
}

/// How a recorded trial ended.
#[derive(Clone, Copy)]
enum End {
    /// COMPLETE, a success in this many seconds.
    Success(f64),
    /// COMPLETE, a timeout.
    Timeout,
    /// FAIL: not judged.
    Fail,
}
use End::*;

/// One trial: its task, variant, outcome and the object kinds of its scene event.
async fn trial(store: &SqliteStore, id: StudyId, task: &str, variant: Option<&str>, end: End, kinds: &[&str]) {
    trial_with(store, id, task, variant, end, kinds, None).await
}

/// As [`trial`], with the decoder its `bc` checkpoint recorded (`aquabot:decoder`).
async fn trial_with(
    store: &SqliteStore,
    id: StudyId,
    task: &str,
    variant: Option<&str>,
    end: End,
    kinds: &[&str],
    decoder: Option<&str>,
) {
    let params = ["surge", "sway", "heave", "yaw", "pitch"]
        .map(|a| ParamValue { name: a.into(), value: 1.0, low: 0.5, high: 3.0 })
        .to_vec();
    let new = NewTrial {
        params,
        mode: TrialMode::Eval,
        seed: 1,
        backend: "sim".into(),
        task_name: Some(task.into()),
        task_sha256: None,
        policy_kind: Some("bc".into()),
        checkpoint_sha256: None,
        variant: variant.map(String::from),
        localisation: None,
        system_attrs: decoder
            .map(|d| (aquabot_store::query::DECODER_ATTR.to_string(), serde_json::json!(d)))
            .into_iter()
            .collect(),
    };
    let t = store.start_trial(id, &new).await.unwrap();
    let objects: Vec<_> =
        kinds.iter().enumerate().map(|(i, k)| serde_json::json!({"name": format!("{k}_{i}"), "kind": k})).collect();
    let events = if kinds.is_empty() {
        Vec::new()
    } else {
        vec![Event { t_s: 0.5, kind: "scene".into(), detail: serde_json::json!({ "objects": objects }) }]
    };
    let time_s = match end {
        Success(t) => Some(t),
        _ => None,
    };
    let outcome = TrialOutcome {
        state: if matches!(end, Fail) { TrialState::Fail } else { TrialState::Complete },
        value: if matches!(end, Fail) { None } else { Some(time_s.unwrap_or(60.0)) },
        success: time_s.is_some(),
        completion_time_s: time_s,
        failure_reason: time_s.is_none().then(|| "timeout".into()),
        episode_duration_s: None,
        events,
        telemetry: Vec::new(),
        user_attrs: BTreeMap::new(),
    };
    store.finish_trial(t, &outcome).await.unwrap();
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
}

fn load_all(db: &Path) -> Report {
    rt().block_on(load(db)).unwrap()
}

#[test]
fn table2_counts_trash_sorting_trials_per_object_category_of_their_scene_event() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let exp = "name: sorting_eval\nkind: evaluate\ntask: ../tasks/trash_sorting.yaml\nepisodes: 6\n";
        let id = study(&store, "sorting_eval", exp, ("tasks/trash_sorting.yaml", SORTING)).await;
        trial(&store, id, "trash_sorting", None, Success(30.0), &["rock"]).await;
        trial(&store, id, "trash_sorting", None, Timeout, &["rock"]).await;
        trial(&store, id, "trash_sorting", None, Success(20.0), &["toy"]).await;
        trial(&store, id, "trash_sorting", None, Success(25.0), &["plastic_bag"]).await;
        // FAIL trials are not judged: in no count.
        trial(&store, id, "trash_sorting", None, Fail, &["toy"]).await;
        // No scene event: only in `all`.
        trial(&store, id, "trash_sorting", None, Success(40.0), &[]).await;
        store.close().await;
    });
    let report = load_all(&db);
    let selected = report.select(&[]).unwrap();
    assert_eq!(role(selected[0]), Role::Sorting);
    let t = table2(&selected).expect("Table II");
    assert_eq!(t.header, ["study", "variant", "policy", "plastic_bag", "rock", "toy", "all"]);
    assert_eq!(t.rows, [["sorting_eval", "-", "bc", "1/1", "1/2", "1/1", "4/5"]]);
    assert!(table1(&selected).is_none() && table3(&selected).is_none());
    assert!(t.markdown().contains("| sorting_eval | - | bc | 1/1 | 1/2 | 1/1 | 4/5 |"), "{}", t.markdown());
}

#[test]
fn bc_variants_with_different_action_horizons_make_table4_not_table1_nor_a_reference() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db");
    let bc = |h: u32| format!("{{kind: bc, checkpoint: ../runs/c.safetensors, action_horizon: {h}}}");
    let exp = format!(
        "name: ah\nkind: evaluate\ntask: ../tasks/grasping.yaml\nepisodes: 2\nvariants:\n  - {{name: ah1, policy: {}}}\n  - {{name: ah4, policy: {}}}\n",
        bc(1),
        bc(4)
    );
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let id = study(&store, "ah", &exp, ("tasks/grasping.yaml", GRASPING)).await;
        trial(&store, id, "grasping", Some("ah1"), Success(10.0), &["rock"]).await;
        trial(&store, id, "grasping", Some("ah1"), Success(14.0), &["rock"]).await;
        trial(&store, id, "grasping", Some("ah4"), Success(30.0), &["rock"]).await;
        trial(&store, id, "grasping", Some("ah4"), Timeout, &["rock"]).await;
        let base = study(
            &store,
            "base",
            "name: base\nkind: evaluate\ntask: ../tasks/grasping.yaml\nepisodes: 1\n",
            ("tasks/grasping.yaml", GRASPING),
        )
        .await;
        trial(&store, base, "grasping", None, Success(12.0), &["rock"]).await;
        store.close().await;
    });
    let report = load_all(&db);
    let ah = report.select(&["ah".to_string()]).unwrap();
    assert_eq!(role(ah[0]), Role::ActionHorizon);
    let t = table4(&ah).expect("Table IV");
    assert_eq!(
        t.rows,
        [
            ["ah", "ah1", "1", "grasping", "bc", "2/2", "12.00", "2.00"],
            ["ah", "ah4", "4", "grasping", "bc", "1/2", "30.00", "0.00"],
        ]
    );
    assert!(table1(&ah).is_none(), "an ablation is not also a Table I row");
    // Table II needs trash_sorting studies, whatever scene events other tasks have.
    assert!(table2(&report.select(&[]).unwrap()).is_none());
    // A curve of any study on grasping gets the single-setting study as its one reference line.
    let refs = figures::references(&report, &report.studies[1]);
    assert_eq!(refs, [Reference { label: "base (bc), base speed".into(), mean: 12.0, std: 0.0 }]);
}

#[test]
fn each_decoder_is_its_own_policy_in_tables_one_and_four() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("d.db");
    let bc = |c: &str, h: u32| format!("{{kind: bc, checkpoint: ../runs/{c}.safetensors, action_horizon: {h}}}");
    let decoders = format!(
        "name: decoders\nkind: evaluate\ntask: ../tasks/grasping.yaml\nepisodes: 1\nvariants:\n  - {{name: mlp, policy: {}}}\n  - {{name: dp, policy: {}}}\n",
        bc("m", 1),
        // Each decoder at its own chunk (as decoder_comparison: DP executes 8): still Table I.
        bc("d", 8)
    );
    let ablation = format!(
        "name: ah\nkind: evaluate\ntask: ../tasks/grasping.yaml\nepisodes: 1\nvariants:\n  - {{name: mlp_ah1, policy: {}}}\n  - {{name: dp_ah8, policy: {}}}\n",
        bc("m8", 1),
        // One checkpoint at two horizons: an ablation.
        bc("m8", 8)
    );
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let id = study(&store, "decoders", &decoders, ("tasks/grasping.yaml", GRASPING)).await;
        trial_with(&store, id, "grasping", Some("mlp"), Success(10.0), &[], Some("mlp")).await;
        trial_with(&store, id, "grasping", Some("dp"), Timeout, &[], Some("diffusion")).await;
        let id = study(&store, "ah", &ablation, ("tasks/grasping.yaml", GRASPING)).await;
        trial_with(&store, id, "grasping", Some("mlp_ah1"), Success(12.0), &[], Some("mlp")).await;
        trial_with(&store, id, "grasping", Some("dp_ah8"), Success(20.0), &[], Some("diffusion, continuous gripper"))
            .await;
        store.close().await;
    });
    let report = load_all(&db);
    let t = table1(&report.select(&["decoders".to_string()]).unwrap()).expect("Table I");
    assert_eq!(
        t.rows,
        [
            ["decoders", "mlp", "grasping", "bc (mlp)", "1/1", "10.00", "0.00"],
            ["decoders", "dp", "grasping", "bc (diffusion)", "0/1", "-", "-"],
        ]
    );
    let t = table4(&report.select(&["ah".to_string()]).unwrap()).expect("Table IV");
    assert_eq!(t.rows[0][4], "bc (mlp)");
    assert_eq!(t.rows[1][2..5], ["8", "grasping", "bc (diffusion, continuous gripper)"]);
}

#[test]
fn mean_std_is_the_population_std() {
    assert_eq!(mean_std(&[]), None);
    assert_eq!(mean_std(&[2.0, 4.0]), Some((3.0, 1.0)));
}

#[test]
fn a_sweep_over_the_world_has_no_gain_to_draw_its_points_against() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("w.db");
    rt().block_on(async {
        let store = SqliteStore::open(&db).await.unwrap();
        let exp = "name: current_sweep\nkind: sweep\ntask: ../tasks/grasping.yaml\nepisodes: 1\n";
        let id = study(&store, "current_sweep", exp, ("tasks/grasping.yaml", GRASPING)).await;
        trial(&store, id, "grasping", Some("current_mps=0"), Success(10.0), &[]).await;
        trial(&store, id, "grasping", Some("current_mps=0.15"), Success(14.0), &[]).await;
        store.close().await;
    });
    let report = load_all(&db);
    let selected = report.select(&[]).unwrap();
    let points = super::data::sweep_points(selected[0]);
    assert_eq!(points.len(), 2);
    assert!(points.iter().all(|p| p.gain.is_none()), "every trial ran at gain 1, which is not what was swept");
    let out = dir.path().join("fig6.png");
    assert!(super::figures::efficiency_vs_speed("w", &points, &out).is_err(), "no figure of gains from a world sweep");
}
