//! What every way of running a study shares: the optimiser an experiment asks for, and what a
//! trial is started with (its params as Optuna distributions, its system attributes, the spec
//! texts a study keeps). Campaigns (`aquabot run`) and ask/tell use the same functions.

use std::collections::BTreeMap;

use aquabot_spec::experiment::{OptimizerKind, SurrogateVariant};
use aquabot_spec::{Axis, Loaded, LoadedExperiment, Parameter};
use aquabot_store::{ParamValue, SpecText, TrialMode, TrialRecord, TrialState};

use crate::optuna::{sampler_name, OptunaOptimizer};
use crate::random::RandomSearch;
use crate::surrogate::{Settings, SurrogateOptimizer};
use crate::Optimizer;

/// The optimiser a self-learning experiment asks for (campaigns and ask/tell share it).
pub fn build_optimizer(
    exp: &LoadedExperiment,
    seed: u64,
    budget: u64,
    optimizer: Option<OptimizerKind>,
    variant: Option<SurrogateVariant>,
) -> Box<dyn Optimizer> {
    let e = &exp.experiment.spec;
    let space = exp.parameter_space();
    match optimizer.or(e.optimizer).unwrap_or_default() {
        OptimizerKind::Random => Box::new(RandomSearch { space, seed }),
        kind @ (OptimizerKind::OptunaTpe
        | OptimizerKind::OptunaGp
        | OptimizerKind::OptunaGpConstrained
        | OptimizerKind::OptunaCmaes) => {
            Box::new(OptunaOptimizer::new(space, seed, sampler_name(kind).expect("an Optuna kind")))
        }
        OptimizerKind::Surrogate => {
            let mut s = e.surrogate.clone().unwrap_or_default();
            if let Some(v) = variant {
                s.variant = v;
            }
            Box::new(SurrogateOptimizer {
                space,
                seed,
                exploration: e.exploration.clone().unwrap_or_default(),
                settings: Settings::resolve(&s),
                budget,
            })
        }
    }
}

/// A spec file as a study stores it.
pub fn spec_text<T>(kind: &'static str, l: &Loaded<T>) -> SpecText {
    SpecText { kind, path: l.path.display().to_string(), text: l.text.clone(), sha256: l.sha256.clone() }
}

/// A trial's params with their distributions (the search space, widened to hold the value).
pub fn param_values(params: &[(Axis, f64)], space: &[Parameter]) -> Vec<ParamValue> {
    params
        .iter()
        .map(|(a, v)| {
            let (lo, hi) = space.iter().find(|p| p.name == *a).map(|p| (p.low, p.high)).unwrap_or((0.5, 3.0));
            ParamValue { name: a.name().to_string(), value: *v, low: lo.min(*v), high: hi.max(*v) }
        })
        .collect()
}

/// A trial's system attributes: how its params were chosen (`aquabot:<key>`) and its mode.
pub fn trial_attrs(
    attrs: &BTreeMap<String, serde_json::Value>,
    mode: TrialMode,
) -> BTreeMap<String, serde_json::Value> {
    let mut out: BTreeMap<String, serde_json::Value> =
        attrs.iter().map(|(k, v)| (format!("aquabot:{k}"), v.clone())).collect();
    out.insert("aquabot:mode".into(), serde_json::json!(mode.as_str()));
    out
}

/// The system attribute (`aquabot:pending`) listing the trials that were still RUNNING when a
/// trial's params were chosen, and so were told to the optimiser as lies (see [`with_pending`]).
pub const PENDING_KEY: &str = "pending";

/// The history an optimiser is asked with while other trials are RUNNING (several workers on one
/// study, or asks not yet told), and the numbers of those trials. Each pending trial is told as
/// a failure at the worst value the study has seen: Optuna's constant liar, so the next
/// suggestion goes elsewhere than a point already being tried, and counts where budgets are
/// counted (a grid point or setting with an episode under way). With nothing RUNNING the history
/// is the same.
pub fn with_pending(history: &[TrialRecord]) -> (Vec<TrialRecord>, Vec<i64>) {
    let worst = history
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| t.value.filter(|v| v.is_finite()))
        .fold(None, |w: Option<f64>, v| Some(w.map_or(v, |w| w.max(v))));
    let mut pending = Vec::new();
    let told = history
        .iter()
        .map(|t| {
            if t.state != TrialState::Running {
                return t.clone();
            }
            pending.push(t.number);
            TrialRecord {
                state: TrialState::Complete,
                value: worst,
                success: Some(false),
                completion_time_s: None,
                failure_reason: Some("pending".into()),
                ..t.clone()
            }
        })
        .collect();
    (told, pending)
}

/// The history trial `number` was chosen from, rebuilt from the study's trials as they are now:
/// the trials before it, those it records as pending back to RUNNING with no outcome. Asking the
/// same optimiser with `with_pending` of this gives the same params (a suggestion is replayable
/// from the store).
pub fn history_at_ask(trials: &[TrialRecord], number: i64) -> Vec<TrialRecord> {
    let pending: Vec<i64> = trials
        .iter()
        .find(|t| t.number == number)
        .and_then(|t| t.system_attrs.get(&format!("aquabot:{PENDING_KEY}")))
        .and_then(|v| serde_json::from_value(v.clone()).ok())
        .unwrap_or_default();
    trials
        .iter()
        .filter(|t| t.number < number)
        .map(|t| {
            if !pending.contains(&t.number) {
                return t.clone();
            }
            TrialRecord {
                state: TrialState::Running,
                value: None,
                success: None,
                completion_time_s: None,
                failure_reason: None,
                ..t.clone()
            }
        })
        .collect()
}
