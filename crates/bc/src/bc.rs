//! Behaviour cloning (tch): per camera a ResNet-18-style trunk with its last residual stage
//! removed and a spatial-softmax keypoint head; the keypoints of both cameras over the
//! observation horizon go into a 3-layer MLP (hidden 64, LeakyReLU) that predicts the 8-D action
//! for the action horizon, trained with MSE on actions normalised by the dataset's statistics.
//! The gripper's open and close components are buttons on the operator's pad (0 or 1), so they
//! are predicted as logits with a binary cross-entropy loss and act as pressed when p > 0.5: a
//! regression on a rare binary command averages it away (the close button is held for ~15 % of
//! a grasping demo, and an MSE head never predicts more than ~0.2 for it).
//!
//! `width` 64 at 224x224 is the paper's size; a narrower trunk and smaller images are selectable
//! for CPU training. Checkpoints are safetensors files; the configuration and the action
//! statistics travel inside them as extra tensors, so a checkpoint is self-contained.

use std::path::Path;

use tch::nn::{self, OptimizerConfig};

use aquabot_spec::task::{BcLoss, ProprioSignal};
use tch::{Device, Kind, Tensor};

#[derive(Debug, thiserror::Error)]
pub enum BcError {
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint `{path}`: {message}")]
    Checkpoint { path: String, message: String },
    #[error("dataset: {0}")]
    Dataset(String),
}

/// What to say of a checkpoint that safetensors cannot read (cut short, bits flipped, or another
/// kind of file), with what to do.
pub(crate) fn damaged(e: &tch::TchError) -> String {
    format!("is damaged or is not a safetensors checkpoint ({e}); train it again with `aquabot train`, or give another")
}

/// The policy's shape.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BcConfig {
    /// Channels of the trunk's first stage (64 = ResNet-18).
    pub width: i64,
    /// Square input size.
    pub image: i64,
    pub cameras: i64,
    pub obs_horizon: i64,
    pub action_horizon: i64,
    pub hidden: i64,
    pub action_dim: i64,
    /// Action components that are buttons (0 or 1), predicted as logits; the rest are regressed.
    #[serde(default)]
    pub binary: Vec<i64>,
    /// The loss on the regressed components.
    #[serde(default)]
    pub loss: BcLoss,
    /// Proprioceptive inputs beside the images (the newest reading, normalised by the
    /// dataset's statistics); empty in the paper.
    #[serde(default)]
    pub proprio: Vec<ProprioSignal>,
}

impl BcConfig {
    /// The paper's policy: ResNet-18 trunk at 224x224, two cameras, observation horizon 2.
    pub fn paper() -> Self {
        BcConfig {
            width: 64,
            image: 224,
            cameras: 2,
            obs_horizon: 2,
            action_horizon: 1,
            hidden: 64,
            action_dim: 8,
            binary: vec![6, 7],
            loss: BcLoss::Mse,
            proprio: Vec::new(),
        }
    }
    /// The CPU default: a quarter-width trunk at 96x96.
    pub fn cpu() -> Self {
        BcConfig { width: 16, image: 96, ..Self::paper() }
    }
    fn continuous(&self) -> Vec<i64> {
        (0..self.action_dim).filter(|k| !self.binary.contains(k)).collect()
    }
    fn features_per_image(&self) -> i64 {
        // Spatial softmax over the third stage's channels: (x, y) per channel.
        2 * 4 * self.width
    }
}

fn conv_bn(p: &nn::Path, cin: i64, cout: i64, k: i64, stride: i64) -> (nn::Conv2D, nn::BatchNorm) {
    let cfg = nn::ConvConfig { stride, padding: k / 2, bias: false, ..Default::default() };
    (nn::conv2d(p / "conv", cin, cout, k, cfg), nn::batch_norm2d(p / "bn", cout, Default::default()))
}

/// A ResNet basic block.
#[derive(Debug)]
struct Block {
    a: (nn::Conv2D, nn::BatchNorm),
    b: (nn::Conv2D, nn::BatchNorm),
    down: Option<(nn::Conv2D, nn::BatchNorm)>,
}

impl Block {
    fn new(p: &nn::Path, cin: i64, cout: i64, stride: i64) -> Self {
        let down = (stride != 1 || cin != cout).then(|| conv_bn(&(p / "down"), cin, cout, 1, stride));
        Block { a: conv_bn(&(p / "a"), cin, cout, 3, stride), b: conv_bn(&(p / "b"), cout, cout, 3, 1), down }
    }
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let y = x.apply(&self.a.0).apply_t(&self.a.1, train).relu();
        let y = y.apply(&self.b.0).apply_t(&self.b.1, train);
        let skip = match &self.down {
            Some((c, bn)) => x.apply(c).apply_t(bn, train),
            None => x.shallow_clone(),
        };
        (y + skip).relu()
    }
}

/// The trunk (ResNet-18 less its last stage) and the spatial-softmax head.
#[derive(Debug)]
struct Encoder {
    stem: (nn::Conv2D, nn::BatchNorm),
    blocks: Vec<Block>,
}

impl Encoder {
    fn new(p: &nn::Path, w: i64) -> Self {
        let stem = {
            let cfg = nn::ConvConfig { stride: 2, padding: 3, bias: false, ..Default::default() };
            (nn::conv2d(p / "stem" / "conv", 3, w, 7, cfg), nn::batch_norm2d(p / "stem" / "bn", w, Default::default()))
        };
        let plan = [(w, w, 1), (w, w, 1), (w, 2 * w, 2), (2 * w, 2 * w, 1), (2 * w, 4 * w, 2), (4 * w, 4 * w, 1)];
        let blocks =
            plan.iter().enumerate().map(|(i, &(a, b, s))| Block::new(&(p / format!("block{i}")), a, b, s)).collect();
        Encoder { stem, blocks }
    }

    /// [N, 3, H, W] in [0, 1] -> [N, 2C] keypoints in [-1, 1].
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y =
            x.apply(&self.stem.0).apply_t(&self.stem.1, train).relu().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for b in &self.blocks {
            y = b.forward(&y, train);
        }
        spatial_softmax(&y)
    }
}

/// Expected (x, y) image coordinates of each channel's softmax over its feature map.
pub fn spatial_softmax(features: &Tensor) -> Tensor {
    let (n, c, h, w) = features.size4().unwrap_or((1, 1, 1, 1));
    // In fp32 whatever the trunk ran in; reshape, as a channels-last map is not viewable.
    let attention = features.to_kind(Kind::Float).reshape([n, c, h * w]).softmax(-1, Kind::Float);
    let dev = features.device();
    let xs = Tensor::linspace(-1.0, 1.0, w, (Kind::Float, dev));
    let ys = Tensor::linspace(-1.0, 1.0, h, (Kind::Float, dev));
    let grid_x = xs.repeat([h]);
    let grid_y = ys.repeat_interleave_self_int(w, None, None);
    let ex = (&attention * grid_x.view([1, 1, h * w])).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
    let ey = (&attention * grid_y.view([1, 1, h * w])).sum_dim_intlist([-1i64].as_slice(), false, Kind::Float);
    Tensor::cat(&[ex, ey], 1)
}

/// The policy network with its weights and action statistics.
pub struct BcNet {
    pub config: BcConfig,
    pub vs: nn::VarStore,
    encoders: Vec<Encoder>,
    mlp: nn::Sequential,
    /// Per action component, for normalisation.
    action_mean: Tensor,
    action_std: Tensor,
    /// Per proprioceptive input, for normalisation (`None` without proprioception).
    proprio_stats: Option<(Tensor, Tensor)>,
    /// The encoders' precision: fp32, or bf16 after [`BcNet::bf16_encoders`].
    encoder_kind: Kind,
    /// Where the weights came from (the dataset, its SHA-256, a start checkpoint), saved with
    /// them as JSON.
    pub provenance: Option<serde_json::Value>,
}

/// The same NCHW tensor laid out channels-last (NHWC in memory), the layout oneDNN's fast
/// convolutions want.
fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// Whether the `bc` policy should run `config`'s encoders in bf16 on this CPU: when the CPU
/// computes bf16 natively (AMX or AVX-512 BF16) and the trunk is wide enough to gain from it.
/// Measured with `aquabot bench policy` on a 2-core Sapphire Rapids: the paper's width-64 trunk
/// at 224 takes 21 ms per step in bf16 against 66 ms in fp32, the width-16 trunk at 96 4.5 ms
/// against 3.7 ms.
pub fn prefers_bf16(config: &BcConfig) -> bool {
    config.width >= 32 && cpu_has_bf16()
}

/// Whether this CPU computes bfloat16 natively (AMX or AVX-512 BF16), so a bf16 encoder is
/// faster than fp32 rather than emulated.
pub fn cpu_has_bf16() -> bool {
    std::fs::read_to_string("/proc/cpuinfo")
        .map(|s| s.split_whitespace().any(|f| f == "amx_bf16" || f == "avx512_bf16"))
        .unwrap_or(false)
}

impl BcNet {
    pub fn new(config: BcConfig, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let encoders =
            (0..config.cameras).map(|i| Encoder::new(&(&root / format!("encoder{i}")), config.width)).collect();
        let proprio = config.proprio.len() as i64;
        let inp = config.cameras * config.obs_horizon * config.features_per_image() + proprio;
        let out = config.action_dim * config.action_horizon;
        let m = &root / "mlp";
        let mlp = nn::seq()
            .add(nn::linear(&m / "l0", inp, config.hidden, Default::default()))
            .add_fn(|x| x.leaky_relu())
            .add(nn::linear(&m / "l1", config.hidden, config.hidden, Default::default()))
            .add_fn(|x| x.leaky_relu())
            .add(nn::linear(&m / "l2", config.hidden, out, Default::default()));
        let action_mean = root.zeros_no_train("action_mean", &[config.action_dim]);
        let action_std = root.ones_no_train("action_std", &[config.action_dim]);
        let proprio_stats = (proprio > 0)
            .then(|| (root.zeros_no_train("proprio_mean", &[proprio]), root.ones_no_train("proprio_std", &[proprio])));
        BcNet {
            config,
            vs,
            encoders,
            mlp,
            action_mean,
            action_std,
            proprio_stats,
            encoder_kind: Kind::Float,
            provenance: None,
        }
    }

    /// For inference only: the encoders' weights become bfloat16, convolution kernels
    /// channels-last (the MLP and the action statistics stay fp32). On a CPU with AMX this runs
    /// the paper-size encoder about 4x faster than fp32; actions differ from fp32 by bf16
    /// rounding. Do not train or save the network afterwards.
    pub fn bf16_encoders(&mut self) {
        tch::no_grad(|| {
            for (name, v) in self.vs.variables() {
                if name.starts_with("encoder") {
                    let mut v = v;
                    let b = v.to_kind(Kind::BFloat16);
                    v.set_data(&if b.dim() == 4 { channels_last(&b) } else { b });
                }
            }
        });
        self.encoder_kind = Kind::BFloat16;
    }

    /// Device: CUDA when present, else CPU.
    pub fn default_device() -> Device {
        Device::cuda_if_available()
    }

    pub fn set_action_stats(&mut self, mean: &[f32], std: &[f32]) {
        tch::no_grad(|| {
            self.action_mean.copy_(&Tensor::from_slice(mean).to_device(self.vs.device()));
            self.action_std.copy_(&Tensor::from_slice(std).clamp_min(1e-3).to_device(self.vs.device()));
        });
    }

    pub fn set_proprio_stats(&mut self, mean: &[f32], std: &[f32]) {
        if let Some((m, s)) = &mut self.proprio_stats {
            tch::no_grad(|| {
                m.copy_(&Tensor::from_slice(mean).to_device(m.device()));
                s.copy_(&Tensor::from_slice(std).clamp_min(1e-3).to_device(s.device()));
            });
        }
    }

    /// Proprioception in the robot's units [..., P] -> the MLP's normalised inputs.
    fn proprio_input(&self, proprio: Option<&Tensor>, lead: &[i64]) -> Option<Tensor> {
        let (m, s) = self.proprio_stats.as_ref()?;
        let p = self.config.proprio.len() as i64;
        let shape: Vec<i64> = lead.iter().copied().chain([p]).collect();
        let raw = match proprio {
            Some(x) => x.view(shape.as_slice()),
            // A caller without readings gets the dataset's mean (zero after normalisation).
            None => m.expand(shape.as_slice(), false),
        };
        let view: Vec<i64> = lead.iter().map(|_| 1).chain([p]).collect();
        Some((raw - m.view(view.as_slice())) / s.view(view.as_slice()))
    }

    /// Runs the network over windows of consecutive frames. images: per camera,
    /// [B, T, 3, H, W] in [0, 1] with T = L + obs_horizon - 1; each frame is encoded once and
    /// the L observation windows share them. proprio: [B, L, P] in the robot's units, the
    /// reading at each window's newest frame (ignored without configured proprioception).
    /// Returns raw outputs [B, L, action_horizon, action_dim]: normalised actions for the
    /// regressed components, logits for the buttons.
    pub fn forward_windows(&self, images: &[Tensor], proprio: Option<&Tensor>, train: bool) -> Tensor {
        let c = &self.config;
        let h = c.obs_horizon;
        let feats: Vec<Tensor> = images
            .iter()
            .zip(&self.encoders)
            .map(|(x, enc)| {
                let (b, t) = (x.size()[0], x.size()[1]);
                let f = enc.forward(&x.view([b * t, 3, c.image, c.image]), train).view([b, t, -1]);
                // [B, T, F] -> windows [B, L, F, H] -> oldest frame first, [B, L, H * F].
                f.unfold(1, h, 1).permute([0, 1, 3, 2]).reshape([b, t - h + 1, -1])
            })
            .collect();
        let mut z = Tensor::cat(&feats, 2);
        let (b, l) = (z.size()[0], z.size()[1]);
        if let Some(p) = self.proprio_input(proprio, &[b, l]) {
            z = Tensor::cat(&[z, p], 2);
        }
        z.apply_t(&self.mlp, train).view([b, l, c.action_horizon, c.action_dim])
    }

    /// Raw outputs to actions in the robot's units: regressed components de-normalised, buttons
    /// pressed (1) when their probability exceeds one half.
    fn decode(&self, raw: &Tensor) -> Tensor {
        let shape = [1i64; 1].repeat(raw.dim() - 1).into_iter().chain([-1]).collect::<Vec<_>>();
        let mut out = raw * self.action_std.view(shape.as_slice()) + self.action_mean.view(shape.as_slice());
        if !self.config.binary.is_empty() {
            let idx = Tensor::from_slice(&self.config.binary).to_device(raw.device());
            let pressed = raw.index_select(-1, &idx).gt(0.0).to_kind(Kind::Float);
            out = out.index_copy(-1, &idx, &pressed);
        }
        out
    }

    /// Actions in the robot's units for windows of frames (see [`BcNet::forward_windows`]):
    /// [B, L, action_horizon, action_dim].
    pub fn act(&self, images: &[Tensor], proprio: Option<&Tensor>) -> Tensor {
        tch::no_grad(|| self.decode(&self.forward_windows(images, proprio, false)))
    }

    /// MSE (or L1) on the normalised regressed components plus binary cross-entropy on the buttons.
    /// targets: [B, L, action_horizon, action_dim] in the robot's units.
    pub fn loss(&self, images: &[Tensor], proprio: Option<&Tensor>, targets: &Tensor, train: bool) -> Tensor {
        let raw = self.forward_windows(images, proprio, train);
        let dev = raw.device();
        let cont = Tensor::from_slice(&self.config.continuous()).to_device(dev);
        let norm = (targets - self.action_mean.view([1, 1, 1, -1])) / self.action_std.view([1, 1, 1, -1]);
        let (pred, goal) = (raw.index_select(-1, &cont), norm.index_select(-1, &cont));
        let regression = match self.config.loss {
            BcLoss::Mse => pred.mse_loss(&goal, tch::Reduction::Mean),
            BcLoss::L1 => pred.l1_loss(&goal, tch::Reduction::Mean),
        };
        if self.config.binary.is_empty() {
            return regression;
        }
        let bin = Tensor::from_slice(&self.config.binary).to_device(dev);
        let pressed = targets.index_select(-1, &bin).gt(0.5).to_kind(Kind::Float);
        let bce = raw.index_select(-1, &bin).binary_cross_entropy_with_logits::<Tensor>(
            &pressed,
            None,
            None,
            tch::Reduction::Mean,
        );
        regression + bce
    }

    /// Writes weights, statistics and the config (as a JSON byte tensor) to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<(), BcError> {
        let json = serde_json::to_vec(&self.config).unwrap_or_default();
        let config = Tensor::from_slice(&json);
        let mut named: Vec<(String, Tensor)> = self.vs.variables().into_iter().collect();
        named.push(("__config_json".into(), config));
        if let Some(p) = &self.provenance {
            named.push(("__provenance_json".into(), Tensor::from_slice(&serde_json::to_vec(p).unwrap_or_default())));
        }
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let tmp = path.with_extension("safetensors.tmp");
        Tensor::write_safetensors(&named, &tmp)?;
        std::fs::rename(&tmp, path)
            .map_err(|e| BcError::Checkpoint { path: path.display().to_string(), message: e.to_string() })
    }

    /// Loads a checkpoint written by [`BcNet::save`].
    pub fn load(path: &Path, device: Device) -> Result<Self, BcError> {
        let err = |m: String| BcError::Checkpoint { path: path.display().to_string(), message: m };
        let tensors = Tensor::read_safetensors(path).map_err(|e| err(damaged(&e)))?;
        let json =
            tensors.iter().find(|(n, _)| n == "__config_json").ok_or_else(|| err("no embedded config".into()))?;
        let bytes: Vec<u8> = Vec::<u8>::try_from(&json.1).map_err(|e| err(e.to_string()))?;
        let config: BcConfig = serde_json::from_slice(&bytes).map_err(|e| err(e.to_string()))?;
        let mut net = BcNet::new(config, device);
        let mut vars = net.vs.variables();
        tch::no_grad(|| -> Result<(), BcError> {
            for (name, t) in &tensors {
                if name == "__config_json" {
                    continue;
                }
                if name == "__provenance_json" {
                    let bytes = Vec::<u8>::try_from(t).map_err(|e| err(e.to_string()))?;
                    net.provenance = serde_json::from_slice(&bytes).ok();
                    continue;
                }
                let v = vars.get_mut(name).ok_or_else(|| err(format!("unexpected tensor {name}")))?;
                v.copy_(t);
            }
            Ok(())
        })?;
        net.refresh_stats();
        Ok(net)
    }

    fn refresh_stats(&mut self) {
        let vars = self.vs.variables();
        if let (Some(m), Some(s)) = (vars.get("action_mean"), vars.get("action_std")) {
            self.action_mean = m.shallow_clone();
            self.action_std = s.shallow_clone();
        }
        if let (Some(m), Some(s)) = (vars.get("proprio_mean"), vars.get("proprio_std")) {
            self.proprio_stats = Some((m.shallow_clone(), s.shallow_clone()));
        }
    }

    /// An Adam optimiser over the trainable weights (the action statistics are fixed).
    pub fn optimizer(&self, lr: f64) -> Result<nn::Optimizer, BcError> {
        let opt = nn::Adam::default().build(&self.vs, lr)?;
        Ok(opt)
    }

    /// Keypoint features of one image per camera ([1, 3, H, W] each), for inference.
    pub fn encode_step(&self, images: &[Tensor]) -> Vec<Tensor> {
        tch::no_grad(|| {
            images
                .iter()
                .zip(&self.encoders)
                .map(|(x, e)| match self.encoder_kind {
                    Kind::Float => e.forward(x, false),
                    kind => e.forward(&channels_last(&x.to_kind(kind)), false),
                })
                .collect()
        })
    }

    /// One 10 Hz inference step with the observation horizon served from a feature cache: only
    /// the newest frame of each camera is encoded; earlier frames' features are reused.
    /// proprio: the newest reading of the configured signals, in the robot's units.
    pub fn step(&self, cache: &mut FeatureCache, newest: &[Tensor], proprio: Option<&Tensor>) -> Tensor {
        let feats = self.encode_step(newest);
        cache.push(feats, self.config.obs_horizon as usize);
        tch::no_grad(|| {
            let per_camera: Vec<Tensor> = (0..self.config.cameras as usize)
                .map(|c| Tensor::cat(&cache.history.iter().map(|f| f[c].shallow_clone()).collect::<Vec<_>>(), 1))
                .collect();
            let mut z = Tensor::cat(&per_camera, 1);
            if let Some(p) = self.proprio_input(proprio, &[1]) {
                z = Tensor::cat(&[z, p], 1);
            }
            self.decode(&z.apply_t(&self.mlp, false).view([1, self.config.action_horizon, self.config.action_dim]))
        })
    }
}

/// An RGB8 image ([H, W, 3] bytes) as the network's input [1, 3, size, size] in [0, 1],
/// resized (bilinear, antialiased when shrinking) when it is not already `size` square.
pub fn image_input(rgb: &[u8], width: i64, height: i64, size: i64) -> Tensor {
    let x = Tensor::from_slice(rgb).view([1, height, width, 3]).permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0;
    if width == size && height == size {
        x
    } else {
        let shrink = width > size || height > size;
        if shrink {
            x.internal_upsample_bilinear2d_aa(&[size, size][..], false, None, None)
        } else {
            x.upsample_bilinear2d(&[size, size][..], false, None, None)
        }
    }
}

/// The last `obs_horizon` steps' features per camera (the first frame is repeated at the start).
#[derive(Default)]
pub struct FeatureCache {
    history: std::collections::VecDeque<Vec<Tensor>>,
}

impl FeatureCache {
    fn push(&mut self, feats: Vec<Tensor>, horizon: usize) {
        if self.history.is_empty() {
            for _ in 1..horizon {
                self.history.push_back(feats.iter().map(|t| t.shallow_clone()).collect());
            }
        }
        self.history.push_back(feats);
        while self.history.len() > horizon {
            self.history.pop_front();
        }
    }
    pub fn clear(&mut self) {
        self.history.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(net: &BcNet, b: i64, seed: i64) -> (Vec<Tensor>, Tensor, Tensor) {
        tch::manual_seed(seed);
        let c = &net.config;
        let imgs: Vec<Tensor> = (0..c.cameras)
            .map(|_| Tensor::rand([b, c.obs_horizon, 3, c.image, c.image], (Kind::Float, Device::Cpu)))
            .collect();
        let proprio = Tensor::rand([b, 1, c.proprio.len() as i64], (Kind::Float, Device::Cpu)) * 2.0;
        // A target the inputs determine: the mean brightness of the first camera plus the first
        // proprioceptive reading, per action.
        let m = imgs[0].mean_dim([1i64, 2, 3, 4].as_slice(), false, Kind::Float);
        let p0 = proprio.narrow(2, 0, 1).view([b]);
        let target = ((m - 0.5) * 10.0 + (p0 - 1.0) * 2.0).view([b, 1, 1, 1])
            * Tensor::ones([1, 1, c.action_horizon, c.action_dim], (Kind::Float, Device::Cpu));
        (imgs, proprio, target)
    }

    #[test]
    fn training_lowers_the_loss_and_a_saved_checkpoint_acts_the_same() {
        let cfg = BcConfig {
            width: 8,
            image: 32,
            cameras: 2,
            obs_horizon: 2,
            action_horizon: 2,
            hidden: 64,
            action_dim: 8,
            binary: vec![6, 7],
            loss: BcLoss::Mse,
            proprio: vec![ProprioSignal::Depth, ProprioSignal::GripperOpening],
        };
        let mut net = BcNet::new(cfg, Device::Cpu);
        net.set_action_stats(&[0.1; 8], &[0.5; 8]);
        net.set_proprio_stats(&[1.0, 1.0], &[0.6, 0.6]);
        let mut opt = net.optimizer(1e-3).unwrap();
        let (imgs, proprio, target) = batch(&net, 16, 1);
        let p = Some(&proprio);
        let first = net.loss(&imgs, p, &target, false).double_value(&[]);
        for _ in 0..60 {
            let loss = net.loss(&imgs, p, &target, true);
            opt.backward_step(&loss);
        }
        let last = net.loss(&imgs, p, &target, false).double_value(&[]);
        assert!(last < 0.5 * first, "loss {first} -> {last}");

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bc.safetensors");
        net.save(&path).unwrap();
        let back = BcNet::load(&path, Device::Cpu).unwrap();
        assert_eq!(back.config, net.config);
        let a = net.act(&imgs, p);
        let b = back.act(&imgs, p);
        let diff = (a - b).abs().max().double_value(&[]);
        assert!(diff < 1e-6, "reloaded actions differ by {diff}");
        // The statistics were loaded, not re-initialised, and stayed fixed during training.
        assert!((back.action_mean.double_value(&[0]) - 0.1).abs() < 1e-6);
        let (_, pstd) = back.proprio_stats.as_ref().expect("proprioception statistics reloaded");
        assert!((pstd.double_value(&[1]) - 0.6).abs() < 1e-6);
        // The proprioceptive input matters: another reading gives other actions.
        let other = back.act(&imgs, Some(&(&proprio + 1.0)));
        assert!((back.act(&imgs, p) - other).abs().max().double_value(&[]) > 1e-3);
        // Inference from the feature cache gives the batch forward's first action.
        let mut cache = FeatureCache::default();
        let newest: Vec<Tensor> = imgs.iter().map(|x| x.get(0).get(0).unsqueeze(0)).collect();
        let previous: Vec<Tensor> = imgs.iter().map(|x| x.get(0).get(1).unsqueeze(0)).collect();
        let reading = proprio.get(0);
        let _ = back.step(&mut cache, &newest, Some(&reading));
        let stepped = back.step(&mut cache, &previous, Some(&reading));
        let batch_first = back.act(&imgs, p).get(0);
        let d = (stepped - batch_first).abs().max().double_value(&[]);
        assert!(d < 1e-4, "cached step differs from the batch forward by {d}");
        // Buttons come out pressed or not, never in between.
        let a = back.act(&imgs, p);
        let buttons = a.narrow(-1, 6, 2);
        let ok = buttons.eq(0.0).logical_or(&buttons.eq(1.0)).all().int64_value(&[]);
        assert_eq!(ok, 1, "button outputs must be 0 or 1");
    }

    #[test]
    fn bf16_encoders_act_like_fp32() {
        let cfg = BcConfig { width: 8, image: 32, binary: Vec::new(), ..BcConfig::cpu() };
        let mut net = BcNet::new(cfg, Device::Cpu);
        tch::manual_seed(5);
        let frames: Vec<Tensor> = (0..2).map(|_| Tensor::rand([1, 3, 32, 32], (Kind::Float, Device::Cpu))).collect();
        let feats32 = net.encode_step(&frames);
        let a32 = net.step(&mut FeatureCache::default(), &frames, None);
        net.bf16_encoders();
        let feats16 = net.encode_step(&frames);
        assert_eq!(feats16[0].kind(), Kind::Float, "keypoints come out in fp32");
        let a16 = net.step(&mut FeatureCache::default(), &frames, None);
        let df = (&feats32[0] - &feats16[0]).abs().max().double_value(&[]);
        let da = (&a32 - &a16).abs().max().double_value(&[]);
        let scale = a32.abs().max().double_value(&[]).max(1e-3);
        assert!(df < 0.05, "keypoints differ by {df}");
        assert!(da < 0.05 * scale + 1e-3, "actions differ by {da} (scale {scale})");
        assert!(df > 0.0, "the bf16 path really ran in bf16");
    }

    #[test]
    fn windows_share_frames_and_match_single_windows() {
        let cfg = BcConfig { width: 4, image: 16, cameras: 2, action_horizon: 1, ..BcConfig::cpu() };
        let net = BcNet::new(cfg, Device::Cpu);
        tch::manual_seed(3);
        // Five consecutive frames per camera give four windows of obs_horizon 2.
        let seq: Vec<Tensor> = (0..2).map(|_| Tensor::rand([1, 5, 3, 16, 16], (Kind::Float, Device::Cpu))).collect();
        let all = net.act(&seq, None);
        assert_eq!(all.size(), vec![1, 4, 1, 8]);
        for j in 0..4 {
            let one: Vec<Tensor> = seq.iter().map(|x| x.narrow(1, j, 2)).collect();
            let d = (net.act(&one, None).get(0).get(0) - all.get(0).get(j)).abs().max().double_value(&[]);
            assert!(d < 1e-5, "window {j} differs by {d}");
        }
    }

    #[test]
    fn spatial_softmax_finds_the_bright_spot() {
        let f = Tensor::zeros([1, 1, 9, 9], (Kind::Float, Device::Cpu));
        let _ = f.get(0).get(0).get(2).get(6).fill_(50.0);
        let k = spatial_softmax(&f);
        let (x, y) = (k.double_value(&[0, 0]), k.double_value(&[0, 1]));
        assert!((x - 0.5).abs() < 0.02 && (y + 0.5).abs() < 0.02, "({x}, {y})");
    }
}
