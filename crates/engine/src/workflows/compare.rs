//! `aquabot bench self-learning`: the surrogate variants, random search and Optuna's TPE and
//! constrained GP samplers on the same campaign seeds, against the base-speed mean, with
//! everything stored in one SQLite file.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use super::campaign::{run_campaign, LogProgress, RunOptions};
use crate::{EngineError, ExperimentError};
use aquabot_robot::RobotFactory;
use aquabot_spec::experiment::{ExperimentKind, OptimizerKind, SurrogateVariant};
use aquabot_spec::LoadedExperiment;
use aquabot_store::{SqliteStore, TrialState, TrialStore};

/// One row of the comparison table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CompareRow {
    pub method: String,
    pub seed: u64,
    pub base_mean_s: f64,
    /// Mean completion value of the last 10 exploit trials (random search: the last 10 trials).
    pub final_mean_s: f64,
    pub reduction: f64,
    pub best_params: std::collections::BTreeMap<String, f64>,
}

pub const METHODS: [(&str, OptimizerKind, SurrogateVariant); 7] = [
    ("failure_aware", OptimizerKind::Surrogate, SurrogateVariant::FailureAware),
    ("aquabot", OptimizerKind::Surrogate, SurrogateVariant::Aquabot),
    ("paper", OptimizerKind::Surrogate, SurrogateVariant::Paper),
    ("authors_code", OptimizerKind::Surrogate, SurrogateVariant::AuthorsCode),
    ("random", OptimizerKind::Random, SurrogateVariant::FailureAware),
    ("optuna_tpe", OptimizerKind::OptunaTpe, SurrogateVariant::FailureAware),
    ("optuna_gp_constrained", OptimizerKind::OptunaGpConstrained, SurrogateVariant::FailureAware),
];

async fn mean_of_study(
    store: &SqliteStore,
    study: &str,
    last: usize,
    exploit_only: bool,
) -> Result<(f64, std::collections::BTreeMap<String, f64>), EngineError> {
    let id = store.find_study(study).await?.ok_or_else(|| ExperimentError::NoStudy(study.to_string()))?;
    let trials = store.trials(id).await?;
    let complete: Vec<_> = trials
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter(|t| !exploit_only || t.mode.as_deref() == Some("exploit"))
        .collect();
    let tail: Vec<_> = complete.iter().rev().take(last).collect();
    let mean = tail.iter().filter_map(|t| t.value).sum::<f64>() / tail.len().max(1) as f64;
    let best = complete
        .iter()
        .filter(|t| t.success == Some(true))
        .min_by(|a, b| a.value.unwrap_or(f64::INFINITY).total_cmp(&b.value.unwrap_or(f64::INFINITY)))
        .map(|t| t.params.clone())
        .unwrap_or_default();
    Ok((mean, best))
}

/// Runs the comparison: for each seed a 10-episode base-speed evaluation, then a campaign of
/// `episodes` trials per method.
pub async fn compare(
    exp: &LoadedExperiment,
    store: &SqliteStore,
    robots: &dyn RobotFactory,
    episodes: u32,
    seeds: &[u64],
) -> Result<Vec<CompareRow>, EngineError> {
    let stop = Arc::new(AtomicBool::new(false));
    let mut rows = Vec::new();
    for &seed in seeds {
        let mut base = exp.clone();
        base.experiment.spec.kind = ExperimentKind::Evaluate;
        base.experiment.spec.params =
            Some(exp.task.spec.speed.dimensions.iter().map(|a| (*a, exp.task.spec.speed.base)).collect());
        base.experiment.spec.exploration = None;
        base.experiment.spec.surrogate = None;
        base.experiment.spec.parameters = None;
        let base_study = format!("compare-base-seed{seed}");
        let opts = RunOptions {
            episodes: Some(10),
            seed: Some(seed + 10_000),
            study: Some(base_study.clone()),
            ..RunOptions::default()
        };
        run_campaign(&base, store, robots, &opts, &mut LogProgress, stop.clone()).await?;
        let (base_mean, _) = mean_of_study(store, &base_study, 10, false).await?;
        for (name, optimizer, variant) in METHODS {
            let study = format!("compare-{name}-seed{seed}");
            let opts = RunOptions {
                episodes: Some(episodes),
                seed: Some(seed),
                optimizer: Some(optimizer),
                variant: Some(variant),
                study: Some(study.clone()),
                confirm: Some(0),
                ..RunOptions::default()
            };
            run_campaign(exp, store, robots, &opts, &mut LogProgress, stop.clone()).await?;
            let exploit_only = optimizer == OptimizerKind::Surrogate;
            let (final_mean, best_params) = mean_of_study(store, &study, 10, exploit_only).await?;
            rows.push(CompareRow {
                method: name.into(),
                seed,
                base_mean_s: base_mean,
                final_mean_s: final_mean,
                reduction: 1.0 - final_mean / base_mean,
                best_params,
            });
        }
    }
    Ok(rows)
}
