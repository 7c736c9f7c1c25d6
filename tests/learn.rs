//! Self-learning: the surrogate optimiser on synthetic objectives, reproducibility, ask/tell.

mod common;

use aquabot_optim::surrogate::{Settings, SurrogateOptimizer};
use aquabot_optim::synthetic::synthetic_value;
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
    aquabot_optim::synthetic::record(number, params, value < 60.0, value, "exploit")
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
        ours += campaign(&mut surrogate(s, SurrogateVariant::default()), 40, s);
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
        .args(["--episodes", "24", "--confirm", "0"])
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

/// The objective the issue that made `failure_aware` the default describes: a bimodal outcome
/// (a success whose time falls with speed, or a 60 s failure whose chance rises past each axis's
/// threshold). Over four seeds of 60 trials at the paper's protocol (20 random, epsilon 0.1), the
/// new default's last 10 suggestions must be better in true expected value than the previous
/// default's, and better than base speed's on average.
#[test]
fn the_failure_aware_default_beats_the_previous_default_where_fast_settings_fail() {
    use aquabot_optim::synthetic::{last_expected, risky_campaign, RiskyObjective};
    let seeds = [1u64, 2, 3, 4];
    let run = |variant: SurrogateVariant, seed: u64| {
        let mut opt = SurrogateOptimizer {
            space: space(),
            seed,
            exploration: Exploration::default(),
            settings: Settings::resolve(&Surrogate { variant, ..Default::default() }),
            budget: 60,
        };
        last_expected(&risky_campaign(&mut opt, 60, seed).unwrap(), 10)
    };
    let mean = |v: SurrogateVariant| seeds.iter().map(|&s| run(v, s)).sum::<f64>() / seeds.len() as f64;
    let (new, previous) = (mean(SurrogateVariant::FailureAware), mean(SurrogateVariant::Aquabot));
    let base = RiskyObjective::expected_value(&[1.0; 5]);
    assert_eq!(SurrogateVariant::default(), SurrogateVariant::FailureAware);
    assert!(
        new < previous && new < base,
        "expected value of the last 10 suggestions: failure_aware {new:.2}, previous default {previous:.2}, base {base:.2}"
    );
}

/// A recommendation is a fit of the history, not its luckiest trial: the same history and seed
/// recommend the same setting, and over histories of random trials of the risky objective its
/// true expected value is better than that of the fastest trial's params (a setting that is fast
/// when it works and often fails).
#[test]
fn a_recommendation_is_reproducible_and_better_than_the_luckiest_trial() {
    use aquabot_optim::surrogate::recommend;
    use aquabot_optim::synthetic::{params_of, risky_campaign, RiskyObjective};
    let (mut rec, mut lucky) = (Vec::new(), Vec::new());
    for seed in [1u64, 2, 3, 4, 5] {
        let history = risky_campaign(&mut RandomSearch { space: space(), seed }, 60, seed).unwrap();
        let a = recommend(&space(), &history, 9).expect("a random history has successes");
        let b = recommend(&space(), &history, 9).unwrap();
        assert_eq!(a, b, "the same history and seed recommend the same");
        assert!(a.params.iter().all(|v| (0.5..=3.0).contains(v)));
        rec.push(RiskyObjective::expected_value(&a.params));
        let best = history
            .iter()
            .filter(|t| t.success == Some(true))
            .min_by(|x, y| x.value.unwrap().total_cmp(&y.value.unwrap()))
            .unwrap();
        lucky.push(RiskyObjective::expected_value(&params_of(best)));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&rec) < mean(&lucky), "recommendations {rec:?} against the fastest trials {lucky:?}");
}

/// Optuna's samplers answer through the bridge (the venv's Python), reproducibly.
#[test]
fn optunas_tpe_suggests_through_the_bridge_reproducibly() {
    use aquabot_optim::optuna::OptunaOptimizer;
    let mut rng = Rng::new(4);
    let history: Vec<TrialRecord> = (0..15)
        .map(|n| {
            let p: Vec<(Axis, f64)> = space().iter().map(|s| (s.name, rng.range(s.low, s.high))).collect();
            let v = synthetic_value(&p.iter().map(|x| x.1).collect::<Vec<_>>(), &OPTIMUM, 0.3, 60.0, &mut rng);
            record(n, &p, v)
        })
        .collect();
    let mut a = OptunaOptimizer::new(space(), 7, "tpe").with_python(venv_python());
    let mut b = OptunaOptimizer::new(space(), 7, "tpe").with_python(venv_python());
    let (sa, sb) = (a.suggest(&history, 15).unwrap(), b.suggest(&history, 15).unwrap());
    assert_eq!(sa.params, sb.params);
    assert!(sa.params.iter().all(|(_, v)| (0.5..=3.0).contains(v)), "{:?}", sa.params);
    assert_eq!(sa.params.len(), 5);
    assert_ne!(a.suggest(&history, 16).unwrap().params, sa.params, "another trial number, another draw");
}

/// Two workers asking at once: the second asks with the first's trial RUNNING, told as a failure
/// at the worst value seen (`study::with_pending`). Its suggestion moves away from the pending
/// point, where the same ask without the pending trial lands next to it.
#[test]
fn a_pending_trial_is_told_as_a_lie_and_the_next_suggestion_goes_elsewhere() {
    use aquabot_optim::study::with_pending;
    use aquabot_optim::synthetic::risky_campaign;
    let mut opt = SurrogateOptimizer {
        space: space(),
        seed: 3,
        exploration: Exploration { epsilon: 0.0, ..Exploration::default() },
        settings: Settings::resolve(&Surrogate { variant: SurrogateVariant::FailureAware, ..Default::default() }),
        budget: 60,
    };
    let history = risky_campaign(&mut opt, 40, 3).unwrap();
    let dist = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let (mut with, mut without) = (0.0, 0.0);
    for n in 40..44 {
        let first = opt.suggest(&history, n).unwrap();
        assert_eq!(first.mode, aquabot_store::TrialMode::Exploit);
        let mut pending = aquabot_optim::synthetic::record(n, &first.params, true, 0.0, "exploit");
        pending.state = TrialState::Running;
        pending.value = None;
        let mut asked = history.clone();
        asked.push(pending);
        let (told, numbers) = with_pending(&asked);
        assert_eq!(numbers, vec![n]);
        let lie = told.last().unwrap();
        assert_eq!((lie.state, lie.success), (TrialState::Complete, Some(false)));
        let worst = history.iter().filter_map(|t| t.value).fold(f64::MIN, f64::max);
        assert_eq!(lie.value, Some(worst));
        let of = |s: &aquabot_optim::Suggestion| s.params.iter().map(|x| x.1).collect::<Vec<f64>>();
        let p = of(&first);
        let second = opt.suggest(&told, n + 1).unwrap();
        let blind = opt.suggest(&history, n + 1).unwrap();
        with += dist(&of(&second), &p);
        without += dist(&of(&blind), &p);
    }
    // Untold, the two asks differ only in their seed; told, the lie moves the second away.
    assert!(with > 1.25 * without, "mean distance to the pending point: {with:.3} told, {without:.3} not told (x4)");
}
