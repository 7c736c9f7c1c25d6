//! Training behaviour cloning from a demonstration dataset.
//!
//! Samples: at each 10 Hz control step of an episode, the last `obs_horizon` frames of each
//! camera (the first frame repeated at the start) and the next `action_horizon` actions at 10 Hz
//! spacing. Frames are decoded once into u8 tensors; batches are cast, randomly shifted (a random
//! crop with 4 px padding) and colour-jittered on the fly. Episodes are split into training and
//! held-out validation episodes; the checkpoint with the best validation loss is kept.

use std::path::Path;

use tch::{Device, Kind, Tensor};

use super::bc::{BcConfig, BcError, BcNet};
use crate::sim::rng::Rng;
use crate::store::demos::DemoStore;

/// Settings of `aquabot train`.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    pub net: BcConfig,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    /// Fraction of episodes held out for validation (at least one).
    pub validation: f64,
    pub seed: u64,
    /// Stop after this many optimiser steps per epoch (None: a full pass).
    pub max_steps_per_epoch: Option<usize>,
}

/// One episode's decoded frames (per camera, [T, 3, H, W] u8) and actions at each frame.
struct Episode {
    frames: Vec<Tensor>,
    /// [T, action_horizon, 8]
    targets: Tensor,
    len: i64,
}

pub struct Dataset {
    episodes: Vec<Episode>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

pub const CAMERAS: [&str; 2] = ["top", "front"];

/// Loads and decodes a dataset for `cfg` (its image size must match the recorded frames).
pub async fn load_dataset(path: &Path, cfg: &BcConfig) -> Result<Dataset, BcError> {
    let store = DemoStore::open(path, false).await.map_err(|e| BcError::Dataset(e.to_string()))?;
    let headers = store.episodes().await.map_err(|e| BcError::Dataset(e.to_string()))?;
    let mut episodes = Vec::new();
    let mut all_actions: Vec<[f64; 8]> = Vec::new();
    for h in &headers {
        let steps = store.steps(h.episode_id).await.map_err(|e| BcError::Dataset(e.to_string()))?;
        let mut per_cam = Vec::new();
        let mut times: Vec<f64> = Vec::new();
        for cam in CAMERAS.iter().take(cfg.cameras as usize) {
            let frames = store.frames(h.episode_id, cam).await.map_err(|e| BcError::Dataset(e.to_string()))?;
            if times.is_empty() {
                times = frames.iter().map(|f| f.t_s).collect();
            }
            let mut bytes = Vec::with_capacity(frames.len() * (cfg.image * cfg.image * 3) as usize);
            for f in &frames {
                let (w, hgt, rgb) =
                    crate::perception::decode_image(&f.jpeg).map_err(|e| BcError::Dataset(e.to_string()))?;
                if w as i64 != cfg.image || hgt as i64 != cfg.image {
                    return Err(BcError::Dataset(format!(
                        "episode {}: frames are {w}x{hgt}, the policy expects {}x{}",
                        h.episode_id, cfg.image, cfg.image
                    )));
                }
                bytes.extend_from_slice(&rgb);
            }
            let t = frames.len() as i64;
            per_cam
                .push(Tensor::from_slice(&bytes).view([t, cfg.image, cfg.image, 3]).permute([0, 3, 1, 2]).contiguous());
        }
        let len = per_cam.iter().map(|t| t.size()[0]).min().unwrap_or(0);
        if len == 0 || steps.is_empty() {
            continue;
        }
        // Targets: the actions at each frame's time and the next ones at 10 Hz.
        let mut targets = Vec::with_capacity((len * cfg.action_horizon * 8) as usize);
        for i in 0..len as usize {
            for j in 0..cfg.action_horizon as usize {
                let t = times[i] + 0.1 * j as f64;
                let s = steps.iter().find(|s| s.t_s >= t - 1e-6).or(steps.last()).map(|s| s.action).unwrap_or([0.0; 8]);
                if j == 0 {
                    all_actions.push(s);
                }
                targets.extend(s.iter().map(|x| *x as f32));
            }
        }
        let targets = Tensor::from_slice(&targets).view([len, cfg.action_horizon, 8]);
        episodes.push(Episode { frames: per_cam, targets, len });
    }
    store.close().await;
    if episodes.len() < 2 {
        return Err(BcError::Dataset(format!("{}: needs at least 2 episodes, has {}", path.display(), episodes.len())));
    }
    let n = all_actions.len() as f64;
    let mean: Vec<f32> = (0..8).map(|k| (all_actions.iter().map(|a| a[k]).sum::<f64>() / n) as f32).collect();
    let std: Vec<f32> = (0..8)
        .map(|k| {
            ((all_actions.iter().map(|a| (a[k] - mean[k] as f64).powi(2)).sum::<f64>() / n).sqrt() as f32).max(1e-2)
        })
        .collect();
    Ok(Dataset { episodes, mean, std })
}

/// A batch: per camera [B, obs_horizon, 3, H, W] floats in [0, 1], and [B, action_horizon, 8].
fn batch(ds: &Dataset, picks: &[(usize, i64)], cfg: &BcConfig, augment: bool, rng: &mut Rng) -> (Vec<Tensor>, Tensor) {
    let mut cams = Vec::new();
    for c in 0..cfg.cameras as usize {
        let imgs: Vec<Tensor> = picks
            .iter()
            .map(|&(e, i)| {
                let ep = &ds.episodes[e];
                let idx: Vec<i64> = (0..cfg.obs_horizon).map(|k| (i - (cfg.obs_horizon - 1 - k)).max(0)).collect();
                ep.frames[c].index_select(0, &Tensor::from_slice(&idx))
            })
            .collect();
        let mut x = Tensor::stack(&imgs, 0).to_kind(Kind::Float) / 255.0;
        if augment {
            // Random shift (pad 4, crop back) and brightness/contrast jitter, per batch.
            let (dx, dy) = (rng.below(9) as i64, rng.below(9) as i64);
            let s = x.size();
            let flat = x.view([s[0] * s[1], 3, cfg.image, cfg.image]);
            let padded = flat.pad([4, 4, 4, 4], "replicate", None);
            x = padded.narrow(2, dy, cfg.image).narrow(3, dx, cfg.image).view([s[0], s[1], 3, cfg.image, cfg.image]);
            let brightness = rng.range(-0.1, 0.1);
            let contrast = rng.range(0.85, 1.15);
            x = ((x - 0.5) * contrast + 0.5 + brightness).clamp(0.0, 1.0);
        }
        cams.push(x);
    }
    let targets: Vec<Tensor> = picks.iter().map(|&(e, i)| ds.episodes[e].targets.get(i)).collect();
    (cams, Tensor::stack(&targets, 0))
}

/// Per-epoch losses.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochReport {
    pub epoch: usize,
    pub train_loss: f64,
    pub validation_loss: f64,
}

/// Trains on the dataset, keeping the checkpoint with the best validation loss at `out`.
pub fn train(
    ds: &Dataset,
    cfg: &TrainConfig,
    out: &Path,
    mut on_epoch: impl FnMut(&EpochReport),
) -> Result<Vec<EpochReport>, BcError> {
    tch::manual_seed(cfg.seed as i64);
    let mut rng = Rng::new(cfg.seed);
    let device = BcNet::default_device();
    let mut net = BcNet::new(cfg.net.clone(), device);
    net.set_action_stats(&ds.mean, &ds.std);
    let mut opt = net.optimizer(cfg.lr)?;
    let n_val = ((ds.episodes.len() as f64 * cfg.validation).ceil() as usize).clamp(1, ds.episodes.len() - 1);
    let (train_eps, val_eps) = (0..ds.episodes.len() - n_val, ds.episodes.len() - n_val..ds.episodes.len());
    let samples = |r: std::ops::Range<usize>| -> Vec<(usize, i64)> {
        r.flat_map(|e| (0..ds.episodes[e].len).map(move |i| (e, i))).collect()
    };
    let mut train_samples = samples(train_eps);
    let val_samples = samples(val_eps);
    let mut best = f64::INFINITY;
    let mut reports = Vec::new();
    for epoch in 0..cfg.epochs {
        // Shuffle.
        for i in (1..train_samples.len()).rev() {
            let j = rng.below(i + 1);
            train_samples.swap(i, j);
        }
        let mut total = 0.0;
        let mut count = 0;
        for (k, chunk) in train_samples.chunks(cfg.batch).enumerate() {
            if cfg.max_steps_per_epoch.is_some_and(|m| k >= m) {
                break;
            }
            let (x, y) = batch(ds, chunk, &cfg.net, true, &mut rng);
            let x: Vec<Tensor> = x.into_iter().map(|t| t.to_device(device)).collect();
            let loss = net.loss(&x, &y.to_device(device), true);
            opt.backward_step(&loss);
            total += loss.double_value(&[]);
            count += 1;
        }
        let mut vtotal = 0.0;
        let mut vcount = 0;
        tch::no_grad(|| {
            for chunk in val_samples.chunks(cfg.batch.max(1)) {
                let (x, y) = batch(ds, chunk, &cfg.net, false, &mut rng);
                let x: Vec<Tensor> = x.into_iter().map(|t| t.to_device(device)).collect();
                vtotal += net.loss(&x, &y.to_device(device), false).double_value(&[]) * chunk.len() as f64;
                vcount += chunk.len();
            }
        });
        let r = EpochReport {
            epoch,
            train_loss: total / count.max(1) as f64,
            validation_loss: vtotal / vcount.max(1) as f64,
        };
        if r.validation_loss < best {
            best = r.validation_loss;
            net.save(out)?;
        }
        on_epoch(&r);
        reports.push(r);
    }
    let _ = Device::Cpu;
    Ok(reports)
}
