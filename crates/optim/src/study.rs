//! What every way of running a study shares: the optimiser an experiment asks for, and what a
//! trial is started with (its params as Optuna distributions, its system attributes, the spec
//! texts a study keeps). Campaigns (`aquabot run`) and ask/tell use the same functions.

use std::collections::BTreeMap;

use aquabot_spec::experiment::{OptimizerKind, SurrogateVariant};
use aquabot_spec::{Axis, Loaded, LoadedExperiment, Parameter};
use aquabot_store::{ParamValue, SpecText, TrialMode};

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
