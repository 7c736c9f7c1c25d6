//! Self-learning: the surrogate optimiser on synthetic objectives, reproducibility, ask/tell.

mod common;

use std::collections::BTreeMap;

use aquabot_optim::surrogate::{synthetic_value, Settings, SurrogateOptimizer};
use aquabot_optim::{random::RandomSearch, Optimizer};
use aquabot_spec::experiment::{Exploration, Surrogate, SurrogateVariant};
use aquabot_spec::{Axis, Parameter};
use aquabot_store::{TrialRecord, TrialState};
use aquabot_types::rng::Rng;
use common::*;

const OPTIMUM: [f64; 5] = [1.8, 1.2, 2.4, 1.0, 1.5];

fn space() -> Vec<Parameter> {
    Axis::PAPER.iter().map(|&name| Parameter { name, low: 0.5, high: 3.0 }).collect()
}

fn record(number: i64, params: &[(Axis, f64)], value: f64) -> TrialRecord {
    TrialRecord {
        trial_id: number + 1,
        number,
        state: TrialState::Complete,
        params: params.iter().map(|(a, v)| (a.name().to_string(), *v)).collect(),
        value: Some(value),
        mode: None,
        success: Some(value < 60.0),
        completion_time_s: Some(value),
        failure_reason: None,
        variant: None,
        task_name: None,
        seed: None,
        system_attrs: BTreeMap::new(),
    }
}

/// Runs `budget` trials of the synthetic objective; returns the distance of the best trial's
/// params to the optimum.
fn campaign(opt: &mut dyn Optimizer, budget: i64, seed: u64) -> f64 {
    let mut noise = Rng::new(seed ^ 0xABCD);
    let mut history = Vec::new();
    for n in 0..budget {
        let s = opt.suggest(&history, n).unwrap();
        let p: Vec<f64> = s.params.iter().map(|x| x.1).collect();
        let v = synthetic_value(&p, &OPTIMUM, 0.3, 60.0, &mut noise);
        history.push(record(n, &s.params, v));
    }
    let best = history.iter().min_by(|a, b| a.value.unwrap().total_cmp(&b.value.unwrap())).unwrap();
    Axis::PAPER.iter().zip(OPTIMUM).map(|(a, o)| (best.params[a.name()] - o).powi(2)).sum::<f64>().sqrt()
}

fn surrogate(seed: u64, variant: SurrogateVariant) -> SurrogateOptimizer {
    SurrogateOptimizer {
        space: space(),
        seed,
        exploration: Exploration { initial_random: 10, epsilon: 0.1, ..Exploration::default() },
        settings: Settings::resolve(&Surrogate { variant, ..Default::default() }),
        budget: 40,
    }
}

#[test]
fn the_default_surrogate_gets_closer_to_the_optimum_than_random_search() {
    let seeds = [1u64, 2, 3];
    let mut ours = 0.0;
    let mut random = 0.0;
    for &s in &seeds {
        ours += campaign(&mut surrogate(s, SurrogateVariant::Aquabot), 40, s);
        random += campaign(&mut RandomSearch { space: space(), seed: s }, 40, s);
    }
    let (ours, random) = (ours / seeds.len() as f64, random / seeds.len() as f64);
    assert!(ours < random, "mean distance to the optimum: surrogate {ours:.3}, random {random:.3}");
}

#[test]
fn the_same_seed_and_history_give_the_same_suggestion() {
    let mut rng = Rng::new(5);
    let history: Vec<TrialRecord> = (0..30)
        .map(|n| {
            let p: Vec<(Axis, f64)> = Axis::PAPER.iter().map(|&a| (a, rng.range(0.5, 3.0))).collect();
            let v = synthetic_value(&p.iter().map(|x| x.1).collect::<Vec<_>>(), &OPTIMUM, 0.3, 60.0, &mut rng);
            record(n, &p, v)
        })
        .collect();
    for variant in [SurrogateVariant::Aquabot, SurrogateVariant::Paper, SurrogateVariant::AuthorsCode] {
        // Trial 30 is past the initial random phase; pick a number whose epsilon roll exploits.
        let n = (30..60)
            .find(|&n| surrogate(9, variant).suggest(&history, n).unwrap().mode == aquabot_store::TrialMode::Exploit)
            .unwrap();
        let a = surrogate(9, variant).suggest(&history, n).unwrap();
        let b = surrogate(9, variant).suggest(&history, n).unwrap();
        assert_eq!(a, b, "{variant:?}");
        assert!(a.attrs.contains_key("predicted_value") && a.attrs.contains_key("surrogate_train_loss"));
        let c = surrogate(10, variant).suggest(&history, n).unwrap();
        assert_ne!(a.params, c.params, "{variant:?}: another seed should search differently");
    }
}

#[test]
fn ask_and_tell_drive_the_same_optimiser_as_a_campaign() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("at.db");
    let exp = repo().join("experiments/grasping_self_learning_expert.yaml");
    let mut noise = Rng::new(77);
    for n in 0..30 {
        let mut cmd = aquabot();
        cmd.args(["ask", "--db"]).arg(&db).args(["--study", "stopwatch", "--json"]);
        if n == 0 {
            cmd.arg("--experiment").arg(&exp);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "ask {n}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["trial"], n);
        let p: Vec<f64> = Axis::PAPER.iter().map(|a| v["params"][a.name()].as_f64().unwrap()).collect();
        let value = synthetic_value(&p, &OPTIMUM, 0.3, 60.0, &mut noise);
        let mut tell = aquabot();
        tell.args(["tell", "--db"]).arg(&db).args(["--study", "stopwatch", "--trial", &n.to_string()]);
        if value >= 60.0 {
            tell.args(["--failed", "knocked the rock away"]);
        } else {
            tell.args(["--value", &value.to_string()]);
        }
        let out = tell.output().unwrap();
        assert!(out.status.success(), "tell {n}: {}", String::from_utf8_lossy(&out.stderr));
    }
    // Telling twice is refused.
    let out = aquabot()
        .args(["tell", "--db"])
        .arg(&db)
        .args(["--study", "stopwatch", "--trial", "3", "--value", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));

    // Replay: the campaign's optimiser, given each prefix of the stored history, suggests exactly
    // what ask returned.
    let loaded = aquabot_spec::load_experiment(&exp).unwrap();
    let history = rt().block_on(async {
        use aquabot_store::TrialStore;
        let store = aquabot_store::SqliteStore::open_existing(&db).await.unwrap();
        let id = store.find_study("stopwatch").await.unwrap().unwrap();
        store.trials(id).await.unwrap()
    });
    assert_eq!(history.len(), 30);
    assert!(history.iter().all(|t| t.state == TrialState::Complete));
    let e = &loaded.experiment.spec;
    let mut exploits = 0;
    for n in 0..30usize {
        let mut opt =
            aquabot_engine::workflows::campaign::build_optimizer(&loaded, e.seed, e.episodes as u64, None, None);
        let s = opt.suggest(&history[..n], n as i64).unwrap();
        exploits += (s.mode == aquabot_store::TrialMode::Exploit) as usize;
        for (a, v) in &s.params {
            assert_eq!(history[n].params[a.name()], *v, "trial {n}, {a}");
        }
        assert_eq!(history[n].mode.as_deref(), Some(s.mode.as_str()));
    }
    assert!(exploits >= 5, "only {exploits} exploit trials in 30");
}

#[test]
fn a_self_learning_run_draws_its_learning_curve() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("lc.db");
    let base = aquabot()
        .arg("run")
        .arg(repo().join("experiments/grasping_expert_baseline.yaml"))
        .arg("--db")
        .arg(&db)
        .output()
        .unwrap();
    assert!(base.status.success());
    let out = aquabot()
        .arg("run")
        .arg(repo().join("experiments/grasping_self_learning_expert.yaml"))
        .arg("--db")
        .arg(&db)
        .args(["--episodes", "24"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let png = dir.path().join("grasping_self_learning_expert_learning_curve.png");
    assert!(String::from_utf8_lossy(&out.stdout).contains("learning curve:"));
    let (w, h, rgb) = aquabot_perception::decode_png(&png).unwrap();
    assert_eq!((w, h), (960, 600));
    // Not blank: the curve, points and the expert's line put colour on the white page.
    let coloured = rgb.chunks(3).filter(|p| !(p[0] > 240 && p[1] > 240 && p[2] > 240)).count();
    assert!(coloured > 5000, "only {coloured} non-white pixels");
    // Exploit trials record how their params were chosen.
    let history = rt().block_on(async {
        use aquabot_store::TrialStore;
        let store = aquabot_store::SqliteStore::open_existing(&db).await.unwrap();
        let id = store.find_study("grasping_self_learning_expert").await.unwrap().unwrap();
        store.trials(id).await.unwrap()
    });
    let exploit: Vec<_> = history.iter().filter(|t| t.mode.as_deref() == Some("exploit")).collect();
    assert!(!exploit.is_empty());
    for t in exploit {
        for key in ["aquabot:predicted_value", "aquabot:surrogate_train_loss", "aquabot:variant", "aquabot:mode"] {
            assert!(t.system_attrs.contains_key(key), "trial {} lacks {key}", t.number);
        }
    }
}
