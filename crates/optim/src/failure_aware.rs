//! The failure-aware surrogate (`failure_aware`, the default).
//!
//! A trial's outcome is bimodal: a success in some seconds, or a failure at the task's failure
//! value. One regression through both (the `paper`, `authors_code` and `aquabot` variants) averages
//! them, and so keeps proposing settings that are fast when they work and fail often. This model
//! keeps them apart:
//!
//! - **p(success | params)**: a Bayesian logistic regression on quadratic features of the
//!   params, fitted to every COMPLETE trial ([`SuccessModel`]);
//! - **time | success**: how the gains scale it ([`WorkModel`]: a fixed part and each axis's work
//!   over its gain), and an ensemble of MLPs on what that leaves of the successes' log times;
//! - **expected value** `E = s * T + (1 - s) * F`, with `F` the failure value the history records.
//!
//! A suggestion minimises an optimistic `E` (the success logit half a posterior standard
//! deviation above its mean; the time with the ensemble's spread counted against it, since
//! optimism about time draws the search to settings that are fast when they work), so it
//! explores where the success model is unsure, not where failures are known. The search draws
//! candidates around the trials the model rates best, along each axis alone from them (the work
//! model says a faster axis saves time where no trial has been), and uniformly in the box; it
//! keeps each within a trust radius of some trial and refines the best locally.
//!
//! A **recommendation** (what a user should run now) minimises a pessimistic `E` (spread counted
//! against it) close to the trials, so it is the setting the whole history supports, not the
//! luckiest trial.

use super::ensemble::{train_ensemble, Settings};
use super::mlp::{Mlp, Workspace};
use super::work::WorkModel;
use super::{Parameter, TrialRecord};
use aquabot_store::TrialState;
use aquabot_types::rng::Rng;

/// One COMPLETE trial as the model sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    pub params: Vec<f64>,
    pub success: bool,
    pub value: f64,
}

/// The COMPLETE trials with a finite value that set every parameter of the space. A trial that
/// recorded no success flag counts as a success (a value told from outside).
pub fn observations(space: &[Parameter], history: &[TrialRecord]) -> Vec<Observation> {
    history
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| {
            let value = t.value.filter(|v| v.is_finite())?;
            let params: Option<Vec<f64>> = space.iter().map(|s| t.params.get(s.name.name()).copied()).collect();
            Some(Observation { params: params?, success: t.success.unwrap_or(true), value })
        })
        .collect()
}

/// How much the search trusts the model away from the trials: optimistic for suggestions,
/// pessimistic for a recommendation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attitude {
    /// Suggest the next trial: the spread counts in favour (explore where the models disagree).
    Explore,
    /// Recommend what to run: the spread counts against, and only settings near trials.
    Recommend,
}

impl Attitude {
    /// How many standard deviations are added to the success logit and taken off the log time
    /// given success, and the trust radius around the trials (inputs scaled to [-1, 1]).
    /// Exploring counts only the success model's doubt in favour: optimism about time as well
    /// draws the search to settings that are fast when they work, which is the trap.
    fn weights(self) -> Weights {
        match self {
            Attitude::Explore => Weights { success: 0.5, time: -1.0, radius: 0.7 },
            Attitude::Recommend => Weights { success: -1.0, time: -1.0, radius: 0.3 },
        }
    }
}

/// See [`Attitude::weights`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub success: f32,
    pub time: f32,
    pub radius: f32,
}

/// What the model says of one setting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// The success logit's posterior mean and standard deviation.
    pub logit_mean: f64,
    pub logit_sd: f64,
    /// The log of the work model's time (seconds).
    pub log_work: f64,
    /// Normalised log time given success, beyond the work model's, and its spread.
    pub log_time_mean: f32,
    pub log_time_spread: f32,
}

/// The two fitted ensembles and what decodes their outputs.
pub struct Model {
    work: WorkModel,
    /// Each parameter's (low, high), to read a scaled setting as gains.
    bounds: Vec<(f64, f64)>,
    time: Vec<Mlp>,
    success: SuccessModel,
    /// Mean and std of the successes' log times beyond the work model's (the time ensemble's
    /// targets are normalised).
    log_mean: f64,
    log_std: f64,
    /// The variance of the successes' log times about the time model (its training residuals):
    /// the model predicts the median time, the mean is `exp(residual_var / 2)` times longer.
    residual_var: f64,
    pub failure_value: f64,
    pub time_train_loss: f64,
    pub success_train_loss: f64,
    ws: Workspace,
}

/// The failure value a history implies: the median value of its failures, else (no failure
/// yet) twice its slowest success.
fn failure_value(obs: &[Observation]) -> f64 {
    let mut f: Vec<f64> = obs.iter().filter(|o| !o.success).map(|o| o.value).collect();
    if f.is_empty() {
        return 2.0 * obs.iter().map(|o| o.value).fold(1.0, f64::max);
    }
    f.sort_by(|a, b| a.total_cmp(b));
    f[f.len() / 2]
}

/// p(success | params) as a Bayesian logistic regression on quadratic features (the gains, their
/// squares and their pairwise products): the MAP weights by Newton's method under a Gaussian
/// prior, and the Laplace approximation's covariance for how sure it is. Failure grows with speed
/// smoothly along a few axes, which this captures from tens of trials where a small network
/// memorises single lucky successes.
#[derive(Clone, Debug)]
pub struct SuccessModel {
    weights: Vec<f64>,
    /// The inverse Hessian at the MAP weights (the posterior covariance).
    covariance: Vec<f64>,
    /// The mean log-likelihood per trial at the MAP weights.
    pub train_loss: f64,
}

/// The prior standard deviation of each feature's weight: intercept, linear, square, product.
const PRIOR_SD: [f64; 4] = [3.0, 2.0, 1.5, 1.0];

fn features(x: &[f32]) -> Vec<f64> {
    let d = x.len();
    let mut f = Vec::with_capacity(1 + 2 * d + d * (d - 1) / 2);
    f.push(1.0);
    f.extend(x.iter().map(|&v| v as f64));
    f.extend(x.iter().map(|&v| (v as f64).powi(2)));
    for i in 0..d {
        for j in i + 1..d {
            f.push(x[i] as f64 * x[j] as f64);
        }
    }
    f
}

fn prior_precision(d: usize) -> Vec<f64> {
    let sd = std::iter::once(PRIOR_SD[0])
        .chain(std::iter::repeat_n(PRIOR_SD[1], d))
        .chain(std::iter::repeat_n(PRIOR_SD[2], d))
        .chain(std::iter::repeat_n(PRIOR_SD[3], d * (d - 1) / 2));
    sd.map(|s| 1.0 / (s * s)).collect()
}

/// Cholesky factor (lower, row-major) of a symmetric positive definite `n x n` matrix.
fn cholesky(a: &[f64], n: usize) -> Vec<f64> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            l[i * n + j] = if i == j { s.max(1e-12).sqrt() } else { s / l[j * n + j] };
        }
    }
    l
}

/// Solves `L L^T x = b`.
fn cholesky_solve(l: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>()) / l[i * n + i];
    }
    x
}

fn logistic(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

impl SuccessModel {
    /// Fits the weights to labelled settings (inputs scaled to [-1, 1]).
    pub fn fit(xs: &[Vec<f32>], success: &[bool]) -> SuccessModel {
        let d = xs.first().map_or(0, |x| x.len());
        let phi: Vec<Vec<f64>> = xs.iter().map(|x| features(x)).collect();
        let m = phi.first().map_or(1, |f| f.len());
        let lambda = prior_precision(d);
        let mut w = vec![0.0; m];
        let mut h = vec![0.0; m * m];
        for _ in 0..30 {
            let mut g: Vec<f64> = w.iter().zip(&lambda).map(|(w, l)| w * l).collect();
            h.iter_mut().for_each(|v| *v = 0.0);
            for k in 0..m {
                h[k * m + k] = lambda[k];
            }
            for (f, &y) in phi.iter().zip(success) {
                let p = logistic(f.iter().zip(&w).map(|(a, b)| a * b).sum());
                let r = p - if y { 1.0 } else { 0.0 };
                let c = (p * (1.0 - p)).max(1e-9);
                for i in 0..m {
                    g[i] += r * f[i];
                    for j in 0..=i {
                        h[i * m + j] += c * f[i] * f[j];
                    }
                }
            }
            for i in 0..m {
                for j in 0..i {
                    h[j * m + i] = h[i * m + j];
                }
            }
            let step = cholesky_solve(&cholesky(&h, m), m, &g);
            let size = step.iter().map(|s| s * s).sum::<f64>().sqrt();
            // Damped when far from the optimum (separable data), so the weights stay finite.
            let scale = if size > 5.0 { 5.0 / size } else { 1.0 };
            w.iter_mut().zip(&step).for_each(|(w, s)| *w -= scale * s);
            if size < 1e-8 {
                break;
            }
        }
        let l = cholesky(&h, m);
        let mut covariance = vec![0.0; m * m];
        for j in 0..m {
            let e: Vec<f64> = (0..m).map(|i| if i == j { 1.0 } else { 0.0 }).collect();
            let col = cholesky_solve(&l, m, &e);
            for i in 0..m {
                covariance[i * m + j] = col[i];
            }
        }
        let train_loss = phi
            .iter()
            .zip(success)
            .map(|(f, &y)| {
                let p = logistic(f.iter().zip(&w).map(|(a, b)| a * b).sum()).clamp(1e-9, 1.0 - 1e-9);
                -if y { p.ln() } else { (1.0 - p).ln() }
            })
            .sum::<f64>()
            / phi.len().max(1) as f64;
        SuccessModel { weights: w, covariance, train_loss }
    }

    /// The logit's posterior mean and standard deviation at a setting.
    pub fn logit(&self, x: &[f32]) -> (f64, f64) {
        let f = features(x);
        let m = f.len();
        let mean = f.iter().zip(&self.weights).map(|(a, b)| a * b).sum();
        let mut var = 0.0;
        for i in 0..m {
            var += f[i] * (0..m).map(|j| self.covariance[i * m + j] * f[j]).sum::<f64>();
        }
        (mean, var.max(0.0).sqrt())
    }
}

fn mean_spread(values: &[f32]) -> (f32, f32) {
    let e = values.len().max(1) as f32;
    let mean = values.iter().sum::<f32>() / e;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / e;
    (mean, var.sqrt())
}

impl Model {
    /// Fits the models to the observations (`xs`: their params scaled to [-1, 1] over `space`).
    /// Needs at least one success.
    pub fn fit(settings: &Settings, space: &[Parameter], xs: &[Vec<f32>], obs: &[Observation], rng: &mut Rng) -> Model {
        let d = xs.first().map_or(0, |x| x.len());
        let bounds: Vec<(f64, f64)> = space.iter().map(|s| (s.low, s.high)).collect();
        let usable: Vec<bool> = bounds.iter().map(|&(low, _)| low > 0.0).collect();
        let wins: Vec<&Observation> = obs.iter().filter(|o| o.success).collect();
        let work = WorkModel::fit(
            &wins.iter().map(|o| o.params.clone()).collect::<Vec<_>>(),
            &wins.iter().map(|o| o.value).collect::<Vec<_>>(),
            &usable,
        );
        // What the work model leaves of each success's log time.
        let beyond = |o: &Observation| o.value.max(1e-3).ln() - work.time_s(&o.params).max(1e-3).ln();
        let logs: Vec<f64> = wins.iter().map(|o| beyond(o)).collect();
        let log_mean = logs.iter().sum::<f64>() / logs.len().max(1) as f64;
        let log_std =
            (logs.iter().map(|x| (x - log_mean).powi(2)).sum::<f64>() / logs.len().max(1) as f64).sqrt().max(0.05);
        let (txs, tys): (Vec<Vec<f32>>, Vec<f32>) = xs
            .iter()
            .zip(obs)
            .filter(|(_, o)| o.success)
            .map(|(x, o)| (x.clone(), ((beyond(o) - log_mean) / log_std) as f32))
            .unzip();
        let (time, time_train_loss) = train_ensemble(settings, d, &txs, &tys, rng);
        let mut ws = Workspace::default();
        let fitted: Vec<Vec<f32>> = time.iter().map(|m| m.predict(&txs.concat(), txs.len(), &mut ws)).collect();
        let residual_var = tys
            .iter()
            .enumerate()
            .map(|(i, y)| {
                let m = fitted.iter().map(|f| f[i]).sum::<f32>() / fitted.len() as f32;
                ((y - m) as f64 * log_std).powi(2)
            })
            .sum::<f64>()
            / tys.len().max(1) as f64;
        let labels: Vec<bool> = obs.iter().map(|o| o.success).collect();
        let success = SuccessModel::fit(xs, &labels);
        let success_train_loss = success.train_loss;
        Model {
            work,
            bounds,
            time,
            success,
            log_mean,
            log_std,
            residual_var,
            failure_value: failure_value(obs),
            time_train_loss,
            success_train_loss,
            ws: Workspace::default(),
        }
    }

    /// The log of the work model's time at a setting scaled to [-1, 1].
    fn log_work(&self, x: &[f32]) -> f64 {
        let gains: Vec<f64> =
            x.iter().zip(&self.bounds).map(|(u, (low, high))| low + (high - low) * (*u as f64 + 1.0) / 2.0).collect();
        self.work.time_s(&gains).max(1e-3).ln()
    }

    /// Predictions at `x.len() / d` settings (row-major, scaled to [-1, 1]).
    pub fn predict(&mut self, x: &[f32], d: usize) -> Vec<Prediction> {
        let count = x.len() / d;
        let times: Vec<Vec<f32>> = self.time.iter().map(|m| m.predict(x, count, &mut self.ws)).collect();
        (0..count)
            .map(|i| {
                let (tm, ts) = mean_spread(&times.iter().map(|t| t[i]).collect::<Vec<_>>());
                let xi = &x[i * d..(i + 1) * d];
                let (logit_mean, logit_sd) = self.success.logit(xi);
                Prediction { logit_mean, logit_sd, log_work: self.log_work(xi), log_time_mean: tm, log_time_spread: ts }
            })
            .collect()
    }

    /// The mean completion time given success, in seconds, with the log time `kappa` ensemble
    /// spreads below the ensemble's mean.
    pub fn time_s(&self, p: &Prediction, kappa: f32) -> f64 {
        let log_median =
            p.log_work + self.log_mean + self.log_std * (p.log_time_mean - kappa * p.log_time_spread) as f64;
        (log_median + 0.5 * self.residual_var).exp()
    }

    /// The chance of success with the logit `kappa` standard deviations above its mean; at 0,
    /// the posterior's (probit-moderated) mean.
    pub fn success(&self, p: &Prediction, kappa: f32) -> f64 {
        if kappa == 0.0 {
            logistic(p.logit_mean / (1.0 + std::f64::consts::PI * p.logit_sd.powi(2) / 8.0).sqrt())
        } else {
            logistic(p.logit_mean + kappa as f64 * p.logit_sd)
        }
    }

    /// The expected value `s T + (1 - s) F`, with the success and the time taken at the given
    /// numbers of standard deviations in favour (0, 0: the posterior mean).
    pub fn expected(&self, p: &Prediction, w: Weights) -> f64 {
        let s = self.success(p, w.success);
        s * self.time_s(p, w.time) + (1.0 - s) * self.failure_value
    }
}

/// The setting a search found and what the model says of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// In the parameter space (not scaled).
    pub params: Vec<f64>,
    /// The expected value at the model's mean (no spread counted).
    pub expected_value: f64,
    pub success: f64,
    pub time_s: f64,
    /// The objective the search minimised (optimistic or pessimistic expected value).
    pub acquisition: f64,
    /// How unsure the success model is there (the logit's posterior standard deviation).
    pub success_logit_sd: f64,
    pub time_train_loss: f64,
    pub success_train_loss: f64,
}

/// Fits the model to the observations and searches the box with the given attitude. Needs at
/// least one success among the observations.
pub fn fit_and_choose(
    settings: &Settings,
    space: &[Parameter],
    obs: &[Observation],
    attitude: Attitude,
    rng: &mut Rng,
) -> Choice {
    let d = space.len();
    let to_unit = |p: &[f64]| -> Vec<f32> {
        p.iter().zip(space).map(|(v, s)| (-1.0 + 2.0 * (v - s.low) / (s.high - s.low)) as f32).collect()
    };
    let from_unit = |u: &[f32]| -> Vec<f64> {
        u.iter()
            .zip(space)
            .map(|(x, s)| (s.low + (s.high - s.low) * (*x as f64 + 1.0) / 2.0).clamp(s.low, s.high))
            .collect()
    };
    let xs: Vec<Vec<f32>> = obs.iter().map(|o| to_unit(&o.params)).collect();
    let mut model = Model::fit(settings, space, &xs, obs, rng);
    let w = attitude.weights();
    let (radius, mean) = (w.radius, Weights { success: 0.0, time: 0.0, radius: 0.0 });

    // Anchors: the trials the model rates best where they stand (not the luckiest values).
    let here = model.predict(&xs.concat(), d);
    let mut order: Vec<usize> = (0..obs.len()).collect();
    order.sort_by(|&a, &b| model.expected(&here[a], mean).total_cmp(&model.expected(&here[b], mean)));
    let anchors: Vec<&Vec<f32>> = order.iter().take(settings.restarts.max(1)).map(|&i| &xs[i]).collect();

    // Candidates: the trials themselves, Gaussian steps around the anchors at three scales, and
    // uniform draws; each pulled back within `radius` of its nearest trial and into the box.
    let per_anchor = settings.ascent_steps.max(1);
    let mut cands: Vec<Vec<f32>> = xs.clone();
    for a in &anchors {
        for k in 0..per_anchor {
            let sigma = [0.05f32, 0.15, 0.3][k % 3];
            cands.push(a.iter().map(|v| v + sigma * rng.normal() as f32).collect());
        }
    }
    // One axis at a time from each anchor, across the box: a campaign that reached good
    // settings with an axis at a bound otherwise rarely tries that axis alone elsewhere.
    for a in &anchors {
        for k in 0..d {
            for _ in 0..4 {
                let mut c = (*a).clone();
                c[k] = rng.range(-1.0, 1.0) as f32;
                cands.push(c);
            }
        }
    }
    if attitude == Attitude::Explore {
        for _ in 0..per_anchor * 2 {
            cands.push((0..d).map(|_| rng.range(-1.0, 1.0) as f32).collect());
        }
    }
    let project = |c: &mut Vec<f32>| {
        let nearest = xs.iter().min_by(|a, b| dist2(a, c).total_cmp(&dist2(b, c)));
        if let Some(n) = nearest {
            let r = dist2(n, c).sqrt();
            if r > radius {
                for k in 0..d {
                    c[k] = n[k] + (c[k] - n[k]) * radius / r;
                }
            }
        }
        for v in c.iter_mut() {
            *v = v.clamp(-1.0, 1.0);
        }
    };
    let best_of = |model: &mut Model, cands: &mut Vec<Vec<f32>>| -> (Vec<f32>, Prediction, f64) {
        for c in cands.iter_mut() {
            project(c);
        }
        let preds = model.predict(&cands.concat(), d);
        let (i, a) = preds
            .iter()
            .map(|p| model.expected(p, w))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY));
        (cands[i].clone(), preds[i], a)
    };
    let (mut best, mut pred, acq) = best_of(&mut model, &mut cands);
    // Local refinement around the best candidate.
    let mut local: Vec<Vec<f32>> = std::iter::once(best.clone())
        .chain((0..per_anchor).map(|_| best.iter().map(|v| v + 0.03 * rng.normal() as f32).collect()))
        .collect();
    let (b2, p2, a2) = best_of(&mut model, &mut local);
    if a2 < acq {
        (best, pred) = (b2, p2);
    }
    Choice {
        params: from_unit(&best),
        expected_value: model.expected(&pred, mean),
        success: model.success(&pred, 0.0),
        time_s: model.time_s(&pred, 0.0),
        acquisition: model.expected(&pred, w),
        success_logit_sd: pred.logit_sd,
        time_train_loss: model.time_train_loss,
        success_train_loss: model.success_train_loss,
    }
}

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Axis;
    use aquabot_spec::experiment::{Surrogate, SurrogateVariant};

    fn space() -> Vec<Parameter> {
        Axis::PAPER.iter().map(|&name| Parameter { name, low: 0.5, high: 3.0 }).collect()
    }

    /// A policy that never fails and whose time each axis's gain divides, and a history as a
    /// campaign leaves it when it has settled with one axis (the second) at its lower bound: 20
    /// random trials, then 40 around the settled setting. Both the next suggestion and the
    /// recommendation raise that axis, which the settled trials never did.
    #[test]
    fn an_axis_left_at_its_lower_bound_is_tried_faster() {
        let work = [6.0, 4.0, 1.0, 0.5, 0.5];
        let time = |g: &[f64]| 2.0 + work.iter().zip(g).map(|(w, g)| w / g).sum::<f64>();
        let mut rng = Rng::new(11);
        let mut obs = Vec::new();
        for k in 0..60 {
            let params: Vec<f64> = if k < 20 {
                (0..5).map(|_| rng.range(0.5, 3.0)).collect()
            } else {
                [2.6, 0.5, 2.0, 1.5, 1.5]
                    .iter()
                    .enumerate()
                    .map(|(i, c)| if i == 1 { 0.5 } else { (c + 0.15 * rng.normal()).clamp(0.5, 3.0) })
                    .collect()
            };
            let value = time(&params) * (0.05 * rng.normal()).exp();
            obs.push(Observation { params, success: true, value });
        }
        let settings = Settings::resolve(&Surrogate { variant: SurrogateVariant::FailureAware, ..Default::default() });
        for attitude in [Attitude::Explore, Attitude::Recommend] {
            let c = fit_and_choose(&settings, &space(), &obs, attitude, &mut Rng::new(5));
            assert!(c.params[1] > 0.8, "{attitude:?} keeps the second axis at {:.2}: {:?}", c.params[1], c.params);
            assert!(time(&c.params) < time(&[2.6, 0.5, 2.0, 1.5, 1.5]), "{attitude:?}: {:?}", c.params);
        }
    }
}
