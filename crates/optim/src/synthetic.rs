//! Synthetic objectives for tests and benchmarks, and a campaign on them driven exactly as the
//! engine drives one: suggest from the history, run, record.

use std::collections::BTreeMap;

use super::{Axis, LearnError, Optimizer, TrialRecord};
use aquabot_store::TrialState;
use aquabot_types::rng::Rng;

/// A synthetic 5-D objective with a known optimum and failures in a region, for tests and the
/// benchmark: completion-time-like values around 5 s at the optimum, `fail` beyond a boundary.
pub fn synthetic_value(p: &[f64], optimum: &[f64], noise: f64, fail: f64, rng: &mut Rng) -> f64 {
    let d2: f64 = p.iter().zip(optimum).map(|(a, b)| (a - b).powi(2)).sum();
    // Too fast in the sum of gains: a failure, like rushing a grasp.
    if p.iter().sum::<f64>() > 2.0 * optimum.iter().sum::<f64>() + 2.0 {
        return fail;
    }
    5.0 + 4.0 * d2 + noise * rng.normal()
}

/// A synthetic trial with a bimodal outcome, for tests and benchmarks: five speed gains in
/// [0.5, 3]; the completion time given success falls with every gain (18 s at base, 1 s floor,
/// 10 % log-normal noise), and each gain beyond its own threshold raises the chance of failing
/// (5 % at base), so the best expected value lies just past the thresholds, where a setting that
/// is faster still fails more often than it gains.
pub struct RiskyObjective;

impl RiskyObjective {
    /// Seconds each gain's axis contributes at base speed (1 s floor on top).
    const WORK: [f64; 5] = [8.0, 3.0, 3.0, 1.5, 1.5];
    /// Gains beyond which an axis starts to risk the grasp, and how fast.
    const THRESHOLD: [f64; 5] = [2.0, 1.8, 2.2, 1.6, 1.4];
    const RISK: [f64; 5] = [1.0, 0.8, 0.8, 0.8, 0.6];
    const NOISE: f64 = 0.1;
    pub const FAILURE_VALUE: f64 = 60.0;

    /// The mean completion time given success.
    pub fn time_s(p: &[f64]) -> f64 {
        1.0 + p.iter().zip(Self::WORK).map(|(g, w)| w / g).sum::<f64>()
    }

    pub fn success_probability(p: &[f64]) -> f64 {
        let excess: f64 =
            p.iter().zip(Self::THRESHOLD).zip(Self::RISK).map(|((g, t), a)| a * (g - t).max(0.0).powi(2)).sum();
        0.95 * (-excess).exp()
    }

    /// The exact expected value (the noise's mean included).
    pub fn expected_value(p: &[f64]) -> f64 {
        let s = Self::success_probability(p);
        s * Self::time_s(p) * (0.5 * Self::NOISE * Self::NOISE).exp() + (1.0 - s) * Self::FAILURE_VALUE
    }

    /// One trial: (success, value).
    pub fn sample(p: &[f64], rng: &mut Rng) -> (bool, f64) {
        if rng.uniform() < Self::success_probability(p) {
            (true, Self::time_s(p) * (Self::NOISE * rng.normal()).exp())
        } else {
            (false, Self::FAILURE_VALUE)
        }
    }
}

/// A campaign of `budget` trials of [`RiskyObjective`] (its noise seeded by `noise_seed`), the
/// optimiser suggesting each from the history so far, as `aquabot run` does. Returns the history,
/// or the optimiser's error.
pub fn risky_campaign(opt: &mut dyn Optimizer, budget: i64, noise_seed: u64) -> Result<Vec<TrialRecord>, LearnError> {
    let mut noise = Rng::new(noise_seed ^ 0x005E_ED0F_F00D);
    let mut history: Vec<TrialRecord> = Vec::new();
    for n in 0..budget {
        let s = opt.suggest(&history, n)?;
        let p: Vec<f64> = s.params.iter().map(|x| x.1).collect();
        let (success, value) = RiskyObjective::sample(&p, &mut noise);
        history.push(record(n, &s.params, success, value, s.mode.as_str()));
    }
    Ok(history)
}

/// A COMPLETE trial record as the store would return it.
pub fn record(number: i64, params: &[(Axis, f64)], success: bool, value: f64, mode: &str) -> TrialRecord {
    TrialRecord {
        trial_id: number + 1,
        number,
        state: TrialState::Complete,
        params: params.iter().map(|(a, v)| (a.name().to_string(), *v)).collect(),
        value: Some(value),
        mode: Some(mode.to_string()),
        success: Some(success),
        completion_time_s: success.then_some(value),
        failure_reason: (!success).then(|| "timeout".to_string()),
        variant: None,
        task_name: None,
        seed: None,
        system_attrs: BTreeMap::new(),
    }
}

/// The params of a record, in the paper's axis order.
pub fn params_of(t: &TrialRecord) -> Vec<f64> {
    Axis::PAPER.iter().map(|a| t.params.get(a.name()).copied().unwrap_or(1.0)).collect()
}

/// The mean true expected value of the last `k` suggestions of a history.
pub fn last_expected(history: &[TrialRecord], k: usize) -> f64 {
    let tail: Vec<f64> = history.iter().rev().take(k).map(|t| RiskyObjective::expected_value(&params_of(t))).collect();
    tail.iter().sum::<f64>() / tail.len().max(1) as f64
}
