//! The epsilon-greedy neural-surrogate optimiser of the paper (after PaperBot), in four variants.
//!
//! Explore: with probability epsilon (and for the first `initial_random` trials), sample the box
//! uniformly. Exploit: train an MLP surrogate from params to value on every COMPLETE trial of the
//! study (failed episodes enter with their failure value), then optimise the params through the
//! trained surrogate from several starts, kept inside the bounds, and take the best predicted.
//!
//! - `paper`: as the paper writes it (3 layers, hidden 512, AdamW lr 0.01 wd 0.1, Huber, 1000
//!   iterations, batch 8; gradient steps from 32 random starts, clamped to the box every step).
//! - `authors_code`: as the authors' public code does it (200 iterations, L1, batch max(8, N/5),
//!   100 synthetic out-of-box points labelled bad, one start at the centre, 50 SGD steps at lr
//!   0.01, clamped at the end).
//! - `failure_aware` (the default): models the chance of success and the time given success
//!   apart, and minimises the expected value; see [`crate::failure_aware`].
//! - `aquabot` (the previous default): the paper's protocol is fragile where fast settings often
//!   fail, because the surrogate extrapolates and its optimum lands on the edge of the box, where
//!   the failures are. Ours fits an ensemble on log-values normalised to zero mean and unit
//!   variance, starts the search at the best trials as well as at random, keeps each search
//!   inside a trust region around the data, and minimises the ensemble's mean plus its spread, so
//!   it does not chase corners no trial has visited.

use std::collections::BTreeMap;

use super::ensemble::train_ensemble;
pub use super::ensemble::Settings;
use super::failure_aware::{fit_and_choose, observations, Attitude, Choice};
use super::mlp::{Mlp, Workspace};
use super::{trial_seed, Axis, LearnError, Optimizer, Parameter, Suggestion, TrialMode, TrialRecord};
use aquabot_spec::experiment::{EpsilonSchedule, Exploration, Surrogate, SurrogateVariant};
use aquabot_types::rng::Rng;

/// What one exploit step produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposal {
    /// In the parameter space (not normalised).
    pub params: Vec<f64>,
    pub predicted_value: f64,
    pub train_loss: f64,
    pub spread: f64,
}

/// The input scaling: [0, 1] for the authors' code (they sample p in [0, 1]), else [-1, 1].
fn unit_range(variant: SurrogateVariant) -> (f64, f64) {
    match variant {
        SurrogateVariant::AuthorsCode => (0.0, 1.0),
        _ => (-1.0, 1.0),
    }
}

/// Fits the surrogate(s) to `data` (params, value) and optimises the params through it.
pub fn fit_and_propose(settings: &Settings, space: &[Parameter], data: &[(Vec<f64>, f64)], rng: &mut Rng) -> Proposal {
    let d = space.len();
    let (u0, u1) = unit_range(settings.variant);
    let to_unit = |p: &[f64]| -> Vec<f32> {
        p.iter().zip(space).map(|(v, s)| (u0 + (u1 - u0) * (v - s.low) / (s.high - s.low)) as f32).collect()
    };
    let from_unit = |u: &[f32]| -> Vec<f64> {
        u.iter()
            .zip(space)
            .map(|(x, s)| (s.low + (s.high - s.low) * ((*x as f64 - u0) / (u1 - u0))).clamp(s.low, s.high))
            .collect()
    };
    // Targets: raw values (paper, authors) or normalised log-values (ours).
    let ours = matches!(settings.variant, SurrogateVariant::Aquabot | SurrogateVariant::FailureAware);
    let raw: Vec<f64> = data.iter().map(|(_, v)| *v).collect();
    let (mean, std) = if ours {
        let logs: Vec<f64> = raw.iter().map(|v| v.max(1e-3).ln()).collect();
        let m = logs.iter().sum::<f64>() / logs.len() as f64;
        let s = (logs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / logs.len() as f64).sqrt().max(1e-6);
        (m, s)
    } else {
        (0.0, 1.0)
    };
    let encode = |v: f64| if ours { ((v.max(1e-3).ln() - mean) / std) as f32 } else { v as f32 };
    let decode = |y: f64| if ours { (y * std + mean).exp() } else { y };
    let mut xs: Vec<Vec<f32>> = data.iter().map(|(p, _)| to_unit(p)).collect();
    let mut ys: Vec<f32> = data.iter().map(|(_, v)| encode(*v)).collect();
    if settings.variant == SurrogateVariant::AuthorsCode {
        outside_points(&raw, d, rng, &mut xs, &mut ys);
    }
    let (mut nets, train_loss) = train_ensemble(settings, d, &xs, &ys, rng);
    let starts = start_points(settings, &raw, &xs, d, (u0, u1), rng);

    // Ours: each search stays within a radius of the data point nearest its start.
    let radius = 0.35f32 * (u1 - u0) as f32;
    let anchors: Vec<Vec<f32>> = starts
        .iter()
        .map(|s| {
            xs.iter()
                .take(data.len())
                .min_by(|a, b| dist2(a, s).total_cmp(&dist2(b, s)))
                .cloned()
                .unwrap_or_else(|| s.clone())
        })
        .collect();
    let beta = if ours { 1.0f32 } else { 0.0 };
    let s_count = starts.len();
    let mut x: Vec<f32> = starts.concat();
    let mut ws = Workspace::default();
    let (mut m1, mut m2) = (vec![0f32; x.len()], vec![0f32; x.len()]);
    let clamp_every_step = settings.variant != SurrogateVariant::AuthorsCode;
    let project = |x: &mut [f32]| {
        for s in 0..s_count {
            let p = &mut x[s * d..(s + 1) * d];
            if ours {
                let a = &anchors[s];
                let r = dist2(p, a).sqrt();
                if r > radius {
                    for k in 0..d {
                        p[k] = a[k] + (p[k] - a[k]) * radius / r;
                    }
                }
            }
            for v in p.iter_mut() {
                *v = v.clamp(u0 as f32, u1 as f32);
            }
        }
    };
    project(&mut x);
    for step in 0..settings.ascent_steps {
        let (_, grad) = acquisition(&mut nets, &x, s_count, beta, &mut ws);
        for i in 0..x.len() {
            if ours {
                // Adam on the inputs: scale-free steps.
                m1[i] = 0.9 * m1[i] + 0.1 * grad[i];
                m2[i] = 0.999 * m2[i] + 0.001 * grad[i] * grad[i];
                let t = (step + 1) as i32;
                let mh = m1[i] / (1.0 - 0.9f32.powi(t));
                let vh = m2[i] / (1.0 - 0.999f32.powi(t));
                x[i] -= settings.ascent_lr as f32 * mh / (vh.sqrt() + 1e-8);
            } else {
                x[i] -= settings.ascent_lr as f32 * grad[i];
            }
        }
        if clamp_every_step {
            project(&mut x);
        }
    }
    project(&mut x);
    let (values, _) = acquisition(&mut nets, &x, s_count, beta, &mut ws);
    let (best, _) = values.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
    let point = &x[best * d..(best + 1) * d];
    let (mean_pred, spread) = ensemble_stats(&mut nets, point, &mut ws);
    Proposal { params: from_unit(point), predicted_value: decode(mean_pred as f64), train_loss, spread: spread as f64 }
}

/// The authors' code's 100 synthetic points outside the box, labelled worse than anything seen.
fn outside_points(raw: &[f64], d: usize, rng: &mut Rng, xs: &mut Vec<Vec<f32>>, ys: &mut Vec<f32>) {
    let worst = raw.iter().cloned().fold(f64::MIN, f64::max);
    let best = raw.iter().cloned().fold(f64::MAX, f64::min);
    let bad = worst + (worst - best).max(1.0);
    for _ in 0..100 {
        let mut p: Vec<f32> = (0..d).map(|_| rng.range(-0.5, 1.5) as f32).collect();
        if p.iter().all(|x| (0.0..=1.0).contains(x)) {
            let k = rng.below(d);
            p[k] = if rng.uniform() < 0.5 { -0.25 } else { 1.25 };
        }
        xs.push(p);
        ys.push(bad as f32);
    }
}

/// Where the inverse optimisation starts, per variant: the box's centre (authors' code), random
/// points (paper), or the best third of the data and random points (ours).
fn start_points(
    settings: &Settings,
    raw: &[f64],
    xs: &[Vec<f32>],
    d: usize,
    (u0, u1): (f64, f64),
    rng: &mut Rng,
) -> Vec<Vec<f32>> {
    let mut starts: Vec<Vec<f32>> = Vec::new();
    match settings.variant {
        SurrogateVariant::AuthorsCode => starts.push(vec![(0.5 * (u0 + u1)) as f32; d]),
        SurrogateVariant::Paper => {
            for _ in 0..settings.restarts {
                starts.push((0..d).map(|_| rng.range(u0, u1) as f32).collect());
            }
        }
        SurrogateVariant::Aquabot | SurrogateVariant::FailureAware => {
            let mut order: Vec<usize> = (0..raw.len()).collect();
            order.sort_by(|&a, &b| raw[a].total_cmp(&raw[b]));
            let best_k = (settings.restarts / 3).max(1);
            for &i in order.iter().take(best_k) {
                starts.push(xs[i].clone());
            }
            while starts.len() < settings.restarts {
                starts.push((0..d).map(|_| rng.range(u0, u1) as f32).collect());
            }
        }
    }
    starts
}

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// mean + beta * std of the ensemble at `count` points, and its gradient.
fn acquisition(nets: &mut [Mlp], x: &[f32], count: usize, beta: f32, ws: &mut Workspace) -> (Vec<f32>, Vec<f32>) {
    let d = x.len() / count;
    let e = nets.len() as f32;
    let mut preds = Vec::with_capacity(nets.len());
    let mut grads = Vec::with_capacity(nets.len());
    for net in nets.iter_mut() {
        let (p, g) = net.predict_with_input_grad(x, count, ws);
        preds.push(p);
        grads.push(g);
    }
    let mut value = vec![0f32; count];
    let mut grad = vec![0f32; count * d];
    for s in 0..count {
        let mean = preds.iter().map(|p| p[s]).sum::<f32>() / e;
        let var = preds.iter().map(|p| (p[s] - mean).powi(2)).sum::<f32>() / e;
        let std = var.sqrt();
        value[s] = mean + beta * std;
        for k in 0..d {
            let gm = grads.iter().map(|g| g[s * d + k]).sum::<f32>() / e;
            let gs = if std > 1e-6 {
                preds.iter().zip(&grads).map(|(p, g)| (p[s] - mean) * g[s * d + k]).sum::<f32>() / (e * std)
            } else {
                0.0
            };
            grad[s * d + k] = gm + beta * gs;
        }
    }
    (value, grad)
}

fn ensemble_stats(nets: &mut [Mlp], x: &[f32], ws: &mut Workspace) -> (f32, f32) {
    let preds: Vec<f32> = nets.iter().map(|n| n.predict(x, 1, ws)[0]).collect();
    let e = preds.len() as f32;
    let mean = preds.iter().sum::<f32>() / e;
    let std = (preds.iter().map(|p| (p - mean).powi(2)).sum::<f32>() / e).sqrt();
    (mean, std)
}

/// Epsilon-greedy over the surrogate.
#[derive(Clone, Debug)]
pub struct SurrogateOptimizer {
    pub space: Vec<Parameter>,
    pub seed: u64,
    pub exploration: Exploration,
    pub settings: Settings,
    /// The campaign's budget, for a decaying epsilon.
    pub budget: u64,
}

impl SurrogateOptimizer {
    fn epsilon(&self, number: i64) -> f64 {
        let x = &self.exploration;
        match (x.schedule, x.epsilon_final) {
            (EpsilonSchedule::LinearDecay, Some(f)) => {
                let span = (self.budget as f64 - x.initial_random as f64).max(1.0);
                let t = ((number as f64 - x.initial_random as f64) / span).clamp(0.0, 1.0);
                x.epsilon + (f - x.epsilon) * t
            }
            _ => x.epsilon,
        }
    }
}

/// What a surrogate is fitted to: (params over `space`, value) of every COMPLETE trial with a
/// finite value that set every parameter of the space.
pub fn history_data(space: &[Parameter], history: &[TrialRecord]) -> Vec<(Vec<f64>, f64)> {
    history
        .iter()
        .filter(|t| t.state == aquabot_store::TrialState::Complete)
        .filter_map(|t| {
            let v = t.value.filter(|v| v.is_finite())?;
            let p: Option<Vec<f64>> = space.iter().map(|s| t.params.get(s.name.name()).copied()).collect();
            Some((p?, v))
        })
        .collect()
}

impl Optimizer for SurrogateOptimizer {
    fn suggest(&mut self, history: &[TrialRecord], trial_number: i64) -> Result<Suggestion, LearnError> {
        let mut rng = Rng::derive(trial_seed(self.seed, trial_number), 0x5u64);
        let random = RandomSearchLike { space: &self.space };
        let data = history_data(&self.space, history);
        let roll = rng.uniform();
        let eps = self.epsilon(trial_number);
        let reason = if (trial_number as u64) < self.exploration.initial_random as u64 {
            Some("initial_random")
        } else if roll < eps {
            Some("epsilon")
        } else if data.len() < 2 {
            Some("too_few_trials")
        } else {
            None
        };
        let mut attrs = BTreeMap::new();
        attrs.insert("variant".to_string(), serde_json::json!(variant_name(self.settings.variant)));
        if let Some(r) = reason {
            attrs.insert("explore_reason".into(), serde_json::json!(r));
            return Ok(Suggestion { params: random.sample(&mut rng), mode: TrialMode::Explore, attrs });
        }
        if self.settings.variant == SurrogateVariant::FailureAware {
            return Ok(self.failure_aware(history, rng, attrs));
        }
        let p = fit_and_propose(&self.settings, &self.space, &data, &mut rng);
        attrs.insert("predicted_value".into(), serde_json::json!(p.predicted_value));
        attrs.insert("surrogate_train_loss".into(), serde_json::json!(p.train_loss));
        attrs.insert("ensemble_spread".into(), serde_json::json!(p.spread));
        attrs.insert("trials_used".into(), serde_json::json!(data.len()));
        let params = self.space.iter().zip(p.params).map(|(s, v)| (s.name, v)).collect();
        Ok(Suggestion { params, mode: TrialMode::Exploit, attrs })
    }
}

impl SurrogateOptimizer {
    /// An exploit step of the failure-aware model (explores while it has fewer than two
    /// successes to fit a time to).
    fn failure_aware(
        &self,
        history: &[TrialRecord],
        mut rng: Rng,
        mut attrs: BTreeMap<String, serde_json::Value>,
    ) -> Suggestion {
        let obs = observations(&self.space, history);
        if obs.iter().filter(|o| o.success).count() < 2 {
            attrs.insert("explore_reason".into(), serde_json::json!("too_few_successes"));
            let params = RandomSearchLike { space: &self.space }.sample(&mut rng);
            return Suggestion { params, mode: TrialMode::Explore, attrs };
        }
        let c = fit_and_choose(&self.settings, &self.space, &obs, Attitude::Explore, &mut rng);
        choice_attrs(&c, &mut attrs);
        attrs.insert("trials_used".into(), serde_json::json!(obs.len()));
        let params = self.space.iter().zip(c.params).map(|(s, v)| (s.name, v)).collect();
        Suggestion { params, mode: TrialMode::Exploit, attrs }
    }
}

/// What the failure-aware model said of a setting, as trial or study attributes.
pub fn choice_attrs(c: &Choice, attrs: &mut BTreeMap<String, serde_json::Value>) {
    attrs.insert("predicted_value".into(), serde_json::json!(c.expected_value));
    attrs.insert("predicted_success".into(), serde_json::json!(c.success));
    attrs.insert("predicted_time_s".into(), serde_json::json!(c.time_s));
    attrs.insert("acquisition".into(), serde_json::json!(c.acquisition));
    attrs.insert("success_logit_sd".into(), serde_json::json!(c.success_logit_sd));
    attrs.insert("surrogate_train_loss".into(), serde_json::json!(c.time_train_loss));
    attrs.insert("classifier_train_loss".into(), serde_json::json!(c.success_train_loss));
}

/// The setting a study's history recommends: the failure-aware model's minimum of the expected
/// value, its spread counted against it, near the trials (see [`Attitude::Recommend`]). Seeded,
/// so the same history gives the same recommendation. None while the history has fewer than
/// two successes.
pub fn recommend(space: &[Parameter], history: &[TrialRecord], seed: u64) -> Option<Choice> {
    let obs = observations(space, history);
    if space.is_empty() || obs.iter().filter(|o| o.success).count() < 2 {
        return None;
    }
    let settings = Settings::resolve(&Surrogate { variant: SurrogateVariant::FailureAware, ..Default::default() });
    let mut rng = Rng::derive(seed, 0x7265_636f_6d6d_656e);
    Some(fit_and_choose(&settings, space, &obs, Attitude::Recommend, &mut rng))
}

pub fn variant_name(v: SurrogateVariant) -> &'static str {
    match v {
        SurrogateVariant::FailureAware => "failure_aware",
        SurrogateVariant::Aquabot => "aquabot",
        SurrogateVariant::Paper => "paper",
        SurrogateVariant::AuthorsCode => "authors_code",
    }
}

struct RandomSearchLike<'a> {
    space: &'a [Parameter],
}

impl RandomSearchLike<'_> {
    fn sample(&self, rng: &mut Rng) -> Vec<(Axis, f64)> {
        self.space.iter().map(|p| (p.name, rng.range(p.low, p.high))).collect()
    }
}
