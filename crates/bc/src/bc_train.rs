//! Training behaviour cloning from a demonstration dataset.
//!
//! Samples: at each 10 Hz control step of an episode, the last `obs_horizon` frames of each
//! camera (the first frame repeated at the start) and the next `action_horizon` actions at 10 Hz
//! spacing. A batch is made of clips of `window` consecutive samples, so the frames that
//! neighbouring samples share go through the encoder once (with obs horizon 2 and window 4, 1.25
//! encoder passes per sample instead of 2). Frames are decoded once into u8 tensors (and kept
//! beside the dataset, [`FrameCache`], so the next training reads them back); clips are
//! cast, randomly shifted (a random crop with 4 px padding) and colour-jittered on the fly.
//! Episodes are split into training and held-out validation episodes; the learning rate follows a
//! cosine schedule after a short warm-up; the checkpoint with the best validation loss is kept.

use std::path::Path;

use tch::{Kind, Tensor};

use super::adam::{Adam, Ema};
use super::bc::{image_input, BcConfig, BcError, BcNet, Precision};
use super::cameras::CameraThreads;
use super::frame_cache::FrameCache;
use aquabot_store::demos::DemoStore;
use aquabot_types::rng::Rng;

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
    /// Consecutive samples per clip (1: independent samples).
    pub window: usize,
    /// Start from this checkpoint instead of fresh weights (its statistics are kept).
    pub init: Option<std::path::PathBuf>,
    /// The encoders' arithmetic in training steps (validation is fp32).
    pub precision: Precision,
    /// Each camera's encoder on a thread of its own where that pays ([`CameraThreads`]); off,
    /// every operation is split across the cores.
    pub camera_threads: bool,
    /// Validate and keep an exponential moving average of the weights ([`Ema`]) instead of the
    /// weights as trained. Needs the flat optimiser (not [`Precision::Fp32Nchw`]).
    pub ema: Option<Ema>,
}

impl TrainConfig {
    /// The network and schedule a task's `training` section asks for.
    pub fn from_spec(t: &aquabot_spec::task::Training, seed: u64) -> Self {
        let net = BcConfig {
            width: t.encoder_width as i64,
            image: t.image as i64,
            obs_horizon: t.obs_horizon as i64,
            action_horizon: t.action_horizon as i64,
            loss: t.loss,
            proprio: t.proprioception.clone(),
            decoder: t.decoder,
            diffusion: t.diffusion.clone(),
            act: t.act.clone(),
            binary: match t.gripper {
                aquabot_spec::task::GripperOutput::Buttons => BcConfig::paper().binary,
                aquabot_spec::task::GripperOutput::Continuous => Vec::new(),
            },
            ..BcConfig::paper()
        };
        TrainConfig {
            net,
            epochs: t.epochs as usize,
            batch: t.batch as usize,
            lr: t.lr,
            validation: t.validation,
            seed,
            max_steps_per_epoch: None,
            window: t.window as usize,
            init: None,
            precision: Precision::auto(BcNet::default_device()),
            camera_threads: true,
            ema: None,
        }
    }
}

/// One episode's decoded frames (per camera, [T, 3, H, W] u8) and actions at each frame.
struct Episode {
    frames: Vec<Tensor>,
    /// [T, action_horizon, 8]
    targets: Tensor,
    /// [T, P]: the configured proprioception at each frame, in the robot's units.
    proprio: Tensor,
    len: i64,
}

pub struct Dataset {
    episodes: Vec<Episode>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub proprio_mean: Vec<f32>,
    pub proprio_std: Vec<f32>,
    /// The dataset file and the SHA-256 of its bytes when it was loaded.
    pub path: std::path::PathBuf,
    pub sha256: String,
    /// Frames decoded and read from the cache while loading.
    pub load: LoadReport,
}

impl Dataset {
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }
    /// Training samples (one per 10 Hz frame) over all episodes.
    pub fn samples(&self) -> i64 {
        self.episodes.iter().map(|e| e.len).sum()
    }
}

impl Dataset {
    /// `episodes` episodes of `len` frames of uniform noise per camera with random actions: what
    /// a training step costs does not depend on what the frames show (`aquabot bench train`).
    pub fn synthetic(cfg: &BcConfig, episodes: usize, len: i64, seed: u64) -> Dataset {
        tch::manual_seed(seed as i64);
        let p = cfg.proprio.len() as i64;
        let episodes = (0..episodes)
            .map(|_| Episode {
                frames: (0..cfg.cameras)
                    .map(|_| Tensor::randint(256, [len, 3, cfg.image, cfg.image], (Kind::Uint8, tch::Device::Cpu)))
                    .collect(),
                targets: Tensor::rand([len, cfg.action_horizon, 8], (Kind::Float, tch::Device::Cpu)),
                proprio: Tensor::rand([len, p], (Kind::Float, tch::Device::Cpu)),
                len,
            })
            .collect();
        Dataset {
            episodes,
            mean: vec![0.5; 8],
            std: vec![0.3; 8],
            proprio_mean: vec![0.5; p as usize],
            proprio_std: vec![0.3; p as usize],
            path: std::path::PathBuf::from("(synthetic)"),
            sha256: String::new(),
            load: LoadReport::default(),
        }
    }
}

/// What one training step costs, split as `aquabot bench train` reports it (seconds, one entry
/// per step).
#[derive(Clone, Debug, Default)]
pub struct StepTimes {
    /// Building the batch: indexing the decoded frames, casting, augmenting.
    pub data_s: Vec<f64>,
    /// Forward, backward and the optimiser's update.
    pub step_s: Vec<f64>,
    /// Samples per batch and frames the encoders ran per batch.
    pub samples: usize,
    pub images: usize,
    /// Whether the encoders ran on threads of their own ([`CameraThreads`]).
    pub camera_threads: bool,
}

/// The network's optimiser at `cfg`'s learning rate, keeping `cfg`'s moving average of the
/// weights when it asks for one.
fn optimizer(net: &BcNet, cfg: &TrainConfig) -> Result<Adam, BcError> {
    match (net.optimizer(cfg.lr)?, cfg.ema) {
        (opt, None) => Ok(opt),
        (Adam::Flat(flat), Some(ema)) => Ok(Adam::Flat(flat.with_ema(ema))),
        (Adam::Libtorch(_), Some(_)) => {
            Err(BcError::Settings("a moving average of the weights needs the flat optimiser, not fp32_nchw".into()))
        }
    }
}

/// Runs `steps` training steps of `cfg` on `ds` (after `warmup` untimed ones) exactly as
/// [`train`] does, timing the batch's making apart from the forward, backward and update.
pub fn time_steps(ds: &Dataset, cfg: &TrainConfig, warmup: usize, steps: usize) -> Result<StepTimes, BcError> {
    tch::manual_seed(cfg.seed as i64);
    let mut rng = Rng::new(cfg.seed);
    let device = BcNet::default_device();
    let mut net = BcNet::new(cfg.net.clone(), device);
    net.set_action_stats(&ds.mean, &ds.std);
    net.set_proprio_stats(&ds.proprio_mean, &ds.proprio_std);
    net.set_training_precision(cfg.precision);
    let mut opt = optimizer(&net, cfg)?;
    let threads = if cfg.camera_threads { CameraThreads::new(&net) } else { None };
    let window = cfg.window.max(1) as i64;
    let clips_per_batch = (cfg.batch / window as usize).max(1);
    let all = clips(ds, 0..ds.episodes.len(), window, 0);
    let mut times = StepTimes {
        samples: clips_per_batch * window as usize,
        images: clips_per_batch * (window + cfg.net.obs_horizon - 1) as usize * cfg.net.cameras as usize,
        camera_threads: threads.is_some(),
        ..Default::default()
    };
    for k in 0..warmup + steps {
        let chunk: Vec<(usize, i64)> = (0..clips_per_batch).map(|_| all[rng.below(all.len())]).collect();
        let t = std::time::Instant::now();
        let b = batch(ds, &chunk, &cfg.net, window, true, &mut rng).into_device(device);
        let data = t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        let loss = opt.step_after(|| b.loss_backward(&net, threads.as_ref()));
        std::hint::black_box(loss.double_value(&[]));
        if k >= warmup {
            times.data_s.push(data);
            times.step_s.push(t.elapsed().as_secs_f64());
        }
    }
    Ok(times)
}

/// Mean and standard deviation (at least `floor`) of each component of `rows`.
fn stats(rows: &[Vec<f64>], dim: usize, floor: f64) -> (Vec<f32>, Vec<f32>) {
    let n = rows.len().max(1) as f64;
    let mean: Vec<f64> = (0..dim).map(|k| rows.iter().map(|a| a[k]).sum::<f64>() / n).collect();
    let std =
        (0..dim).map(|k| ((rows.iter().map(|a| (a[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt().max(floor)) as f32);
    (mean.iter().map(|m| *m as f32).collect(), std.collect())
}

pub const CAMERAS: [&str; 2] = ["top", "front"];

/// How `load_dataset` reads a dataset.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions<'a> {
    /// Only the frames of these stages are samples (the stages the cloned policy drives; in
    /// trash sorting the grasp, not the navigation and release that follow it).
    pub stages: Option<&'a [usize]>,
    /// Leave the DAgger episodes (source `dagger:...`) out, for BC the paper's way.
    pub demonstrations_only: bool,
    /// Keep decoded frames beside the dataset and read them back instead of decoding
    /// ([`FrameCache`]).
    pub frame_cache: bool,
}

/// What loading a dataset cost: frames decoded from JPEG and frames read from the cache.
#[derive(Clone, Debug, Default)]
pub struct LoadReport {
    pub decoded: usize,
    pub cached: usize,
    /// The first failure to keep decoded frames (a full or read-only disk): training goes on.
    pub cache_error: Option<String>,
}

/// Loads and decodes a dataset for `cfg`; episodes that lack a camera's frames are skipped.
pub async fn load_dataset(path: &Path, cfg: &BcConfig, opts: &LoadOptions<'_>) -> Result<Dataset, BcError> {
    let store = DemoStore::open(path, false).await.map_err(|e| BcError::Dataset(e.to_string()))?;
    let mut headers = store.episodes().await.map_err(|e| BcError::Dataset(e.to_string()))?;
    if opts.demonstrations_only {
        headers.retain(|h| !h.source.starts_with("dagger:"));
    }
    let cache = if opts.frame_cache { FrameCache::beside(path) } else { FrameCache::disabled() };
    let mut report = LoadReport::default();
    let mut episodes = Vec::new();
    let mut all_actions: Vec<Vec<f64>> = Vec::new();
    let mut all_proprio: Vec<Vec<f64>> = Vec::new();
    for h in &headers {
        let steps = store.steps(h.episode_id).await.map_err(|e| BcError::Dataset(e.to_string()))?;
        let mut per_cam = Vec::new();
        let mut times: Vec<f64> = Vec::new();
        for cam in CAMERAS.iter().take(cfg.cameras as usize) {
            let frames = store.frames(h.episode_id, cam).await.map_err(|e| BcError::Dataset(e.to_string()))?;
            if times.is_empty() {
                times = frames.iter().map(|f| f.t_s).collect();
            }
            if frames.is_empty() {
                continue;
            }
            per_cam.push(episode_frames(&frames, cfg.image, &cache, &mut report)?);
        }
        let mut len = per_cam.iter().map(|t| t.size()[0]).min().unwrap_or(0);
        if per_cam.len() != cfg.cameras as usize || len == 0 || steps.is_empty() {
            continue;
        }
        // Targets: the actions at each frame's time and the next ones at 10 Hz.
        // and the proprioception reported at the frame's time.
        let at = |t: f64| steps.iter().find(|s| s.t_s >= t - 1e-6).or(steps.last());
        if let Some(keep) = opts.stages {
            // The driven stages come first (they are the episode's opening stages): cut the
            // episode at the first frame of another stage.
            let first_other = (0..len as usize).find(|&i| at(times[i]).is_some_and(|s| !keep.contains(&s.stage)));
            if let Some(n) = first_other {
                len = n as i64;
                for t in per_cam.iter_mut() {
                    *t = t.narrow(0, 0, len);
                }
            }
            if len == 0 {
                continue;
            }
        }
        let mut targets = Vec::with_capacity((len * cfg.action_horizon * 8) as usize);
        let mut proprio = Vec::with_capacity(len as usize * cfg.proprio.len());
        for &t in times.iter().take(len as usize) {
            if let Some(s) = at(t) {
                let p: Vec<f64> = cfg
                    .proprio
                    .iter()
                    .map(|k| k.read(s.gripper_opening, s.gripper_rate, s.rpy_rad, s.depth_m))
                    .collect();
                proprio.extend(p.iter().map(|x| *x as f32));
                all_proprio.push(p);
            }
            for j in 0..cfg.action_horizon as usize {
                let a = at(t + 0.1 * j as f64).map(|s| s.label.unwrap_or(s.action)).unwrap_or([0.0; 8]);
                if j == 0 {
                    all_actions.push(a.to_vec());
                }
                targets.extend(a.iter().map(|x| *x as f32));
            }
        }
        let targets = Tensor::from_slice(&targets).view([len, cfg.action_horizon, 8]);
        let proprio = Tensor::from_slice(&proprio).view([len, cfg.proprio.len() as i64]);
        episodes.push(Episode { frames: per_cam, targets, proprio, len });
    }
    store.close().await;
    // The file's bytes once the store is closed (its write-ahead log folded in).
    let sha256 = aquabot_spec::sha256_file(path).map_err(|e| BcError::Dataset(format!("{}: {e}", path.display())))?;
    if episodes.len() < 2 {
        return Err(BcError::Dataset(format!("{}: needs at least 2 episodes, has {}", path.display(), episodes.len())));
    }
    let (mean, std) = stats(&all_actions, 8, 1e-2);
    let (proprio_mean, proprio_std) = stats(&all_proprio, cfg.proprio.len(), 1e-3);
    Ok(Dataset { episodes, mean, std, proprio_mean, proprio_std, path: path.to_path_buf(), sha256, load: report })
}

/// One episode camera's frames as `[T, 3, size, size]` u8: read from the cache, or decoded (on
/// every core) and kept there.
fn episode_frames(
    frames: &[aquabot_store::demos::DemoFrame],
    size: i64,
    cache: &FrameCache,
    report: &mut LoadReport,
) -> Result<Tensor, BcError> {
    let key = FrameCache::key(frames.iter().map(|f| f.jpeg.as_slice()), size);
    if let Some(t) = cache.load(&key, frames.len() as i64, size) {
        report.cached += frames.len();
        return Ok(t);
    }
    let decoded = decode_all(frames)?;
    report.decoded += frames.len();
    let t = if decoded.iter().all(|(w, h, _)| *w as i64 == size && *h as i64 == size) {
        // Already the network's size (the simulator's cameras): the bytes as they are, HWC to CHW.
        let bytes: Vec<u8> = decoded.into_iter().flat_map(|(_, _, rgb)| rgb).collect();
        Tensor::from_slice(&bytes).view([frames.len() as i64, size, size, 3]).permute([0, 3, 1, 2]).contiguous()
    } else {
        // Frames of another size are resized to the policy's input, and stored as bytes.
        let images: Vec<Tensor> = decoded
            .iter()
            .map(|(w, h, rgb)| {
                let x = image_input(rgb, *w as i64, *h as i64, size);
                (x * 255.0).round().clamp(0.0, 255.0).to_kind(Kind::Uint8)
            })
            .collect();
        Tensor::cat(&images, 0)
    };
    if let Err(e) = cache.store(&key, &t) {
        report.cache_error.get_or_insert_with(|| {
            format!("{}: {e}", cache.dir().map(|d| d.display().to_string()).unwrap_or_default())
        });
    }
    Ok(t)
}

/// Decodes JPEGs to (width, height, RGB bytes), split over the machine's cores.
fn decode_all(frames: &[aquabot_store::demos::DemoFrame]) -> Result<Vec<(usize, usize, Vec<u8>)>, BcError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 8);
    let chunk = frames.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let parts: Vec<_> = frames
            .chunks(chunk)
            .map(|part| {
                s.spawn(move || {
                    part.iter()
                        .map(|f| aquabot_perception::decode_image(&f.jpeg).map_err(|e| BcError::Dataset(e.to_string())))
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .collect();
        let mut out = Vec::with_capacity(frames.len());
        for p in parts {
            out.extend(p.join().map_err(|_| BcError::Dataset("a decoding thread panicked".into()))??);
        }
        Ok(out)
    })
}

/// One batch: per camera [B, window + obs_horizon - 1, 3, H, W] floats in [0, 1], the
/// proprioception [B, window, P] and the targets [B, window, action_horizon, 8].
struct Batch {
    images: Vec<Tensor>,
    proprio: Tensor,
    targets: Tensor,
}

impl Batch {
    fn into_device(self, device: tch::Device) -> Batch {
        Batch {
            images: self.images.into_iter().map(|t| t.to_device(device)).collect(),
            proprio: self.proprio.to_device(device),
            targets: self.targets.to_device(device),
        }
    }
    fn loss(&self, net: &BcNet, train: bool) -> Tensor {
        net.loss(&self.images, Some(&self.proprio), &self.targets, train)
    }
    /// A training step's loss, back-propagated into the weights' gradients (the encoders on
    /// their threads where there are any).
    fn loss_backward(&self, net: &BcNet, threads: Option<&CameraThreads>) -> Tensor {
        match threads {
            Some(t) => t.loss_backward(net, &self.images, Some(&self.proprio), &self.targets),
            None => {
                let loss = self.loss(net, true);
                loss.backward();
                loss
            }
        }
    }
    /// The validation loss, without gradients.
    fn validation_loss(&self, net: &BcNet, threads: Option<&CameraThreads>) -> Tensor {
        match threads {
            Some(t) => t.validation_loss(net, &self.images, Some(&self.proprio), &self.targets),
            None => tch::no_grad(|| self.loss(net, false)),
        }
    }
}

/// A batch of clips, each `window` consecutive samples from `(episode, first sample)`. Indices
/// past either end of the episode repeat its first or last frame.
fn batch(ds: &Dataset, clips: &[(usize, i64)], cfg: &BcConfig, window: i64, augment: bool, rng: &mut Rng) -> Batch {
    let h = cfg.obs_horizon;
    let mut cams = Vec::new();
    for c in 0..cfg.cameras as usize {
        let imgs: Vec<Tensor> = clips
            .iter()
            .map(|&(e, start)| {
                let ep = &ds.episodes[e];
                let idx: Vec<i64> = (start - (h - 1)..start + window).map(|i| i.clamp(0, ep.len - 1)).collect();
                let x = ep.frames[c].index_select(0, &Tensor::from_slice(&idx)).to_kind(Kind::Float) / 255.0;
                if augment {
                    augment_clip(&x, cfg.image, rng)
                } else {
                    x
                }
            })
            .collect();
        cams.push(Tensor::stack(&imgs, 0));
    }
    let per_sample = |pick: fn(&Episode) -> &Tensor| -> Tensor {
        let rows: Vec<Tensor> = clips
            .iter()
            .map(|&(e, start)| {
                let ep = &ds.episodes[e];
                let idx: Vec<i64> = (start..start + window).map(|i| i.clamp(0, ep.len - 1)).collect();
                pick(ep).index_select(0, &Tensor::from_slice(&idx))
            })
            .collect();
        Tensor::stack(&rows, 0)
    };
    Batch { images: cams, proprio: per_sample(|ep| &ep.proprio), targets: per_sample(|ep| &ep.targets) }
}

/// One clip's augmentation, the same for all its frames (so motion between frames stays
/// intact): a random shift (pad 4 px, crop back) and brightness/contrast jitter.
fn augment_clip(x: &Tensor, size: i64, rng: &mut Rng) -> Tensor {
    let (dx, dy) = (rng.below(9) as i64, rng.below(9) as i64);
    let shifted = x.pad([4, 4, 4, 4], "replicate", None).narrow(2, dy, size).narrow(3, dx, size);
    let brightness = rng.range(-0.1, 0.1);
    let contrast = rng.range(0.85, 1.15);
    ((shifted - 0.5) * contrast + 0.5 + brightness).clamp(0.0, 1.0)
}

/// Clip starts covering each episode once, from a per-epoch offset in [0, window).
fn clips(ds: &Dataset, episodes: std::ops::Range<usize>, window: i64, offset: i64) -> Vec<(usize, i64)> {
    episodes
        .flat_map(|e| {
            let len = ds.episodes[e].len;
            let first = if offset < len { offset } else { 0 };
            (first..len).step_by(window as usize).map(move |s| (e, s))
        })
        .collect()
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
    let mut net = match &cfg.init {
        Some(path) => {
            let net = BcNet::load(path, device)?;
            if net.config != cfg.net {
                return Err(BcError::Checkpoint {
                    path: path.display().to_string(),
                    message: format!("its network {:?} is not the one asked for, {:?}", net.config, cfg.net),
                });
            }
            net
        }
        None => {
            let mut net = BcNet::new(cfg.net.clone(), device);
            net.set_action_stats(&ds.mean, &ds.std);
            net.set_proprio_stats(&ds.proprio_mean, &ds.proprio_std);
            net
        }
    };
    net.provenance = Some(serde_json::json!({
        "dataset": ds.path.display().to_string(),
        "dataset_sha256": ds.sha256,
        "episodes": ds.episodes(),
        "samples": ds.samples(),
        "init": cfg.init.as_ref().map(|p| p.display().to_string()),
        "seed": cfg.seed,
        "epochs": cfg.epochs,
        "precision": cfg.precision.name(),
    }));
    net.set_training_precision(cfg.precision);
    let mut opt = optimizer(&net, cfg)?;
    let threads = if cfg.camera_threads { CameraThreads::new(&net) } else { None };
    let window = cfg.window.max(1) as i64;
    let clips_per_batch = (cfg.batch / window as usize).max(1);
    let n_val = ((ds.episodes.len() as f64 * cfg.validation).ceil() as usize).clamp(1, ds.episodes.len() - 1);
    let (train_eps, val_eps) = (0..ds.episodes.len() - n_val, ds.episodes.len() - n_val..ds.episodes.len());
    let val_clips = clips(ds, val_eps, window, 0);
    let steps_per_epoch = {
        let full = clips(ds, train_eps.clone(), window, 0).len().div_ceil(clips_per_batch);
        cfg.max_steps_per_epoch.map_or(full, |m| m.min(full))
    };
    let total_steps = (steps_per_epoch * cfg.epochs).max(1);
    let warmup = (total_steps / 50).max(1);
    let mut step = 0usize;
    let mut best = f64::INFINITY;
    let mut reports = Vec::new();
    for epoch in 0..cfg.epochs {
        let offset = rng.below(window as usize) as i64;
        let mut train_clips = clips(ds, train_eps.clone(), window, offset);
        for i in (1..train_clips.len()).rev() {
            let j = rng.below(i + 1);
            train_clips.swap(i, j);
        }
        let mut total = 0.0;
        let mut count = 0;
        for chunk in train_clips.chunks(clips_per_batch).take(steps_per_epoch) {
            opt.set_lr(cosine_lr(cfg.lr, step, warmup, total_steps));
            let b = batch(ds, chunk, &cfg.net, window, true, &mut rng).into_device(device);
            let loss = opt.step_after(|| b.loss_backward(&net, threads.as_ref()));
            total += loss.double_value(&[]);
            count += 1;
            step += 1;
        }
        // Validated, and kept when best, with the averaged weights when there are any.
        let validation_loss = opt.with_averaged_weights(|| -> Result<f64, BcError> {
            let mut vtotal = 0.0;
            let mut vcount = 0;
            for chunk in val_clips.chunks(clips_per_batch) {
                let b = batch(ds, chunk, &cfg.net, window, false, &mut rng).into_device(device);
                vtotal += b.validation_loss(&net, threads.as_ref()).double_value(&[]) * chunk.len() as f64;
                vcount += chunk.len();
            }
            let loss = vtotal / vcount.max(1) as f64;
            if loss < best {
                best = loss;
                net.save(out)?;
            }
            Ok(loss)
        })?;
        let r = EpochReport { epoch, train_loss: total / count.max(1) as f64, validation_loss };
        on_epoch(&r);
        reports.push(r);
    }
    Ok(reports)
}

/// Linear warm-up to `lr`, then a cosine decay to a hundredth of it.
fn cosine_lr(lr: f64, step: usize, warmup: usize, total: usize) -> f64 {
    if step < warmup {
        return lr * (step + 1) as f64 / warmup as f64;
    }
    let p = (step - warmup) as f64 / (total - warmup).max(1) as f64;
    lr * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * p.min(1.0)).cos()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use aquabot_store::demos::DemoFrame;
    use aquabot_types::robot::{CameraId, Frame};

    /// JPEG frames of a gradient that moves from frame to frame, as a camera records them.
    fn frames(n: usize, size: usize) -> Vec<DemoFrame> {
        (0..n)
            .map(|i| {
                let rgb = (0..size * size * 3).map(|k| ((k / 3 + 7 * i + 40 * (k % 3)) % 256) as u8).collect();
                let f =
                    Frame { camera: CameraId::Top, width: size, height: size, rgb, captured_s: 0.0, available_s: 0.0 };
                let jpeg = aquabot_perception::encode_jpeg(&f, aquabot_types::FRAME_JPEG_QUALITY).unwrap();
                DemoFrame {
                    camera: "top".into(),
                    t_s: i as f64 * 0.1,
                    captured_s: 0.0,
                    width: size,
                    height: size,
                    jpeg,
                }
            })
            .collect()
    }

    /// The frames as one decode-and-resize per frame gives them (how they were loaded before).
    fn one_by_one(frames: &[DemoFrame], size: i64) -> Tensor {
        let images: Vec<Tensor> = frames
            .iter()
            .map(|f| {
                let (w, h, rgb) = aquabot_perception::decode_image(&f.jpeg).unwrap();
                let x = image_input(&rgb, w as i64, h as i64, size);
                (x * 255.0).round().clamp(0.0, 255.0).to_kind(Kind::Uint8)
            })
            .collect();
        Tensor::cat(&images, 0)
    }

    #[test]
    fn frames_are_decoded_once_and_read_back_identical() {
        let dir = tempfile::tempdir().unwrap();
        let cache = FrameCache::beside(&dir.path().join("demos.db"));
        // At the network's size (the simulator's cameras) and resized (a real camera's).
        for (shot, size) in [(24, 24), (40, 24)] {
            let fs = frames(5, shot);
            let want = one_by_one(&fs, size);
            let mut report = LoadReport::default();
            let first = episode_frames(&fs, size, &cache, &mut report).unwrap();
            assert_eq!(first.size(), [5, 3, size, size]);
            assert!(first.equal(&want), "decoded as one frame at a time decodes them ({shot} px)");
            assert_eq!((report.decoded, report.cached), (5, 0));
            let again = episode_frames(&fs, size, &cache, &mut report).unwrap();
            assert!(again.equal(&want), "read back as decoded ({shot} px)");
            assert_eq!((report.decoded, report.cached), (5, 5), "the second load decodes nothing");
            // Another episode (a frame more) is decoded, not confused with the first.
            let more = frames(6, shot);
            assert_eq!(episode_frames(&more, size, &cache, &mut report).unwrap().size()[0], 6);
            assert_eq!(report.decoded, 11);
            assert!(report.cache_error.is_none());
        }
        // Without the cache every load decodes.
        let mut report = LoadReport::default();
        for _ in 0..2 {
            assert_eq!(episode_frames(&frames(3, 24), 24, &FrameCache::disabled(), &mut report).unwrap().size()[0], 3);
        }
        assert_eq!((report.decoded, report.cached), (6, 0));
    }
}
