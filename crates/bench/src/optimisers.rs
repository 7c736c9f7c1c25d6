//! `aquabot bench optimisers`: every optimiser on the same synthetic campaigns of a bimodal
//! objective ([`RiskyObjective`]: fast settings fail more often), side by side with Optuna's
//! samplers, scored by the true expected value of what each suggests at the end.

use aquabot_optim::optuna::OptunaOptimizer;
use aquabot_optim::random::RandomSearch;
use aquabot_optim::surrogate::{recommend, Settings, SurrogateOptimizer};
use aquabot_optim::synthetic::{last_expected, risky_campaign, RiskyObjective};
use aquabot_optim::Optimizer;
use aquabot_spec::experiment::{Exploration, Surrogate, SurrogateVariant};
use aquabot_spec::{Axis, Parameter};

/// The methods, in table order: ours, the previous default, the paper's two, random search and
/// Optuna's samplers.
pub const METHODS: [&str; 9] = [
    "failure_aware",
    "aquabot",
    "paper",
    "authors_code",
    "random",
    "optuna_tpe",
    "optuna_gp",
    "optuna_gp_constrained",
    "optuna_cmaes",
];

/// One method over the seeds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MethodResult {
    pub method: String,
    /// Per seed: the true expected value of the last 10 suggestions (what the campaign is running
    /// at its end; explore trials included).
    pub last10_expected: Vec<f64>,
    /// Per seed: the true expected value at the recommendation made from that method's history.
    pub recommendation_expected: Vec<f64>,
    pub seconds: f64,
}

fn space() -> Vec<Parameter> {
    Axis::PAPER.iter().map(|&name| Parameter { name, low: 0.5, high: 3.0 }).collect()
}

fn optimizer(method: &str, seed: u64, budget: u64) -> Option<Box<dyn Optimizer>> {
    let surrogate = |variant| -> Box<dyn Optimizer> {
        Box::new(SurrogateOptimizer {
            space: space(),
            seed,
            exploration: Exploration::default(),
            settings: Settings::resolve(&Surrogate { variant, ..Default::default() }),
            budget,
        })
    };
    Some(match method {
        "failure_aware" => surrogate(SurrogateVariant::FailureAware),
        "aquabot" => surrogate(SurrogateVariant::Aquabot),
        "paper" => surrogate(SurrogateVariant::Paper),
        "authors_code" => surrogate(SurrogateVariant::AuthorsCode),
        "random" => Box::new(RandomSearch { space: space(), seed }),
        "optuna_tpe" => Box::new(OptunaOptimizer::new(space(), seed, "tpe")),
        "optuna_gp" => Box::new(OptunaOptimizer::new(space(), seed, "gp")),
        "optuna_gp_constrained" => Box::new(OptunaOptimizer::new(space(), seed, "gp_constrained")),
        "optuna_cmaes" => Box::new(OptunaOptimizer::new(space(), seed, "cmaes")),
        _ => return None,
    })
}

/// Runs `methods` for `trials` trials on each of `seeds` (the objective's noise and the
/// optimiser share the seed). An unknown method name is an error.
pub fn run(methods: &[String], trials: i64, seeds: &[u64]) -> Result<Vec<MethodResult>, String> {
    let mut out = Vec::new();
    for m in methods {
        let t = std::time::Instant::now();
        let (mut last, mut rec) = (Vec::new(), Vec::new());
        for &s in seeds {
            let mut opt = optimizer(m, s, trials as u64)
                .ok_or_else(|| format!("unknown method `{m}` (known: {})", METHODS.join(", ")))?;
            let history = risky_campaign(opt.as_mut(), trials, s).map_err(|e| format!("{m}, seed {s}: {e}"))?;
            last.push(last_expected(&history, 10));
            rec.push(
                recommend(&space(), &history, s)
                    .map_or(RiskyObjective::FAILURE_VALUE, |c| RiskyObjective::expected_value(&c.params)),
            );
        }
        out.push(MethodResult {
            method: m.clone(),
            last10_expected: last,
            recommendation_expected: rec,
            seconds: t.elapsed().as_secs_f64(),
        });
    }
    Ok(out)
}

/// The objective's expected value at base speed and at its optimum (found by a local search).
pub fn anchors() -> (f64, f64) {
    let base = RiskyObjective::expected_value(&[1.0; 5]);
    let mut best = ([1.0f64; 5], base);
    let mut rng = aquabot_types::rng::Rng::new(1);
    for _ in 0..50_000 {
        let mut p = best.0;
        for v in p.iter_mut() {
            *v = (*v + 0.05 * rng.normal()).clamp(0.5, 3.0);
        }
        let e = RiskyObjective::expected_value(&p);
        if e < best.1 {
            best = (p, e);
        }
    }
    (base, best.1)
}
