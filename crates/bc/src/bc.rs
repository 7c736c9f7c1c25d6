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

use aquabot_spec::task::{ActSettings, BcLoss, Decoder, DiffusionSettings, ProprioSignal};

use crate::act::ActHead;
use crate::adam::{Adam, FlatAdam};
use crate::diffusion::DiffusionHead;
use tch::{Device, Kind, Tensor};

#[derive(Debug, thiserror::Error)]
pub enum BcError {
    #[error("torch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint `{path}`: {message}")]
    Checkpoint { path: String, message: String },
    #[error("dataset: {0}")]
    Dataset(String),
    #[error("training settings: {0}")]
    Settings(String),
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
    /// What maps the observation features to the action chunk (checkpoints from before decoders
    /// were selectable are MLPs).
    #[serde(default)]
    pub decoder: Decoder,
    /// The diffusion decoder's shape and schedule (read with `decoder: diffusion`).
    #[serde(default)]
    pub diffusion: DiffusionSettings,
    /// The ACT decoder's shape (read with `decoder: act`).
    #[serde(default)]
    pub act: ActSettings,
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
            decoder: Decoder::Mlp,
            diffusion: DiffusionSettings::default(),
            act: ActSettings::default(),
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
    /// The size of one observation's features: keypoints per camera and frame, then the
    /// proprioception.
    fn observation_size(&self) -> i64 {
        self.cameras * self.obs_horizon * self.features_per_image() + self.proprio.len() as i64
    }
}

/// The decoder and its weights.
enum Head {
    Mlp(nn::Sequential),
    Diffusion(Box<DiffusionHead>),
    Act(Box<ActHead>),
}

impl Head {
    fn new(root: &nn::Path, c: &BcConfig) -> Self {
        let inp = c.observation_size();
        let (cont, bin) = (c.continuous().len() as i64, c.binary.len() as i64);
        match c.decoder {
            Decoder::Mlp => {
                let m = root / "mlp";
                Head::Mlp(
                    nn::seq()
                        .add(nn::linear(&m / "l0", inp, c.hidden, Default::default()))
                        .add_fn(|x| x.leaky_relu())
                        .add(nn::linear(&m / "l1", c.hidden, c.hidden, Default::default()))
                        .add_fn(|x| x.leaky_relu())
                        .add(nn::linear(&m / "l2", c.hidden, c.action_dim * c.action_horizon, Default::default())),
                )
            }
            Decoder::Diffusion => Head::Diffusion(Box::new(DiffusionHead::new(
                &(root / "diffusion"),
                inp,
                c.action_horizon,
                cont,
                bin,
                &c.diffusion,
            ))),
            Decoder::Act => {
                let tokens = (c.cameras * c.obs_horizon, c.features_per_image(), c.proprio.len() as i64);
                Head::Act(Box::new(ActHead::new(&(root / "act"), tokens, c.action_horizon, c.action_dim, &c.act)))
            }
        }
    }
}

/// What a decoder gives for a batch of observations: the continuous components (normalised)
/// and the buttons' logits, each [N, action_horizon, k].
struct Outputs {
    continuous: Tensor,
    logits: Option<Tensor>,
}

/// A convolution without bias and its batch norm. In a lower precision than the weights'
/// (bf16 mixed-precision training), the kernel is cast for the convolution, so the gradient
/// reaches the fp32 weights, and the batch norm keeps fp32 statistics. The layers are made by
/// tch's `conv2d` and `batch_norm2d` (their initialisation and variable names) and kept as their
/// tensors, so that an encoder can be handed to another thread ([`Encoder::shallow_clone`]).
#[derive(Debug)]
struct ConvBn {
    kernel: Tensor,
    bn_weight: Tensor,
    bn_bias: Tensor,
    running_mean: Tensor,
    running_var: Tensor,
    stride: i64,
    padding: i64,
}

impl ConvBn {
    /// tch's `BatchNormConfig::default()`, which `nn::batch_norm2d` used.
    const BN_MOMENTUM: f64 = 0.1;
    const BN_EPS: f64 = 1e-5;

    fn new(p: &nn::Path, cin: i64, cout: i64, k: i64, stride: i64) -> Self {
        let padding = k / 2;
        let cfg = nn::ConvConfig { stride, padding, bias: false, ..Default::default() };
        let conv = nn::conv2d(p / "conv", cin, cout, k, cfg);
        let bn = nn::batch_norm2d(p / "bn", cout, Default::default());
        let affine = |t: Option<Tensor>| t.expect("batch_norm2d's default config is affine");
        ConvBn {
            kernel: conv.ws,
            bn_weight: affine(bn.ws),
            bn_bias: affine(bn.bs),
            running_mean: bn.running_mean,
            running_var: bn.running_var,
            stride,
            padding,
        }
    }
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let kernel = if x.kind() == self.kernel.kind() {
            self.kernel.shallow_clone()
        } else {
            channels_last(&self.kernel.to_kind(x.kind()))
        };
        x.conv2d(&kernel, None::<Tensor>, [self.stride; 2], [self.padding; 2], [1, 1], 1).batch_norm(
            Some(&self.bn_weight),
            Some(&self.bn_bias),
            Some(&self.running_mean),
            Some(&self.running_var),
            train,
            Self::BN_MOMENTUM,
            Self::BN_EPS,
            true,
        )
    }
    /// The same layer: its tensors are the same variables.
    fn shallow_clone(&self) -> Self {
        ConvBn {
            kernel: self.kernel.shallow_clone(),
            bn_weight: self.bn_weight.shallow_clone(),
            bn_bias: self.bn_bias.shallow_clone(),
            running_mean: self.running_mean.shallow_clone(),
            running_var: self.running_var.shallow_clone(),
            ..*self
        }
    }
}

/// A ResNet basic block.
#[derive(Debug)]
struct Block {
    a: ConvBn,
    b: ConvBn,
    down: Option<ConvBn>,
}

impl Block {
    fn new(p: &nn::Path, cin: i64, cout: i64, stride: i64) -> Self {
        let down = (stride != 1 || cin != cout).then(|| ConvBn::new(&(p / "down"), cin, cout, 1, stride));
        Block { a: ConvBn::new(&(p / "a"), cin, cout, 3, stride), b: ConvBn::new(&(p / "b"), cout, cout, 3, 1), down }
    }
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let y = self.a.forward(x, train).relu_();
        let y = self.b.forward(&y, train);
        let skip = match &self.down {
            Some(d) => d.forward(x, train),
            None => x.shallow_clone(),
        };
        (y + skip).relu_()
    }
    fn shallow_clone(&self) -> Self {
        Block {
            a: self.a.shallow_clone(),
            b: self.b.shallow_clone(),
            down: self.down.as_ref().map(ConvBn::shallow_clone),
        }
    }
}

/// The trunk (ResNet-18 less its last stage) and the spatial-softmax head.
#[derive(Debug)]
pub(crate) struct Encoder {
    stem: ConvBn,
    blocks: Vec<Block>,
}

impl Encoder {
    fn new(p: &nn::Path, w: i64) -> Self {
        let stem = ConvBn::new(&(p / "stem"), 3, w, 7, 2);
        let plan = [(w, w, 1), (w, w, 1), (w, 2 * w, 2), (2 * w, 2 * w, 1), (2 * w, 4 * w, 2), (4 * w, 4 * w, 1)];
        let blocks =
            plan.iter().enumerate().map(|(i, &(a, b, s))| Block::new(&(p / format!("block{i}")), a, b, s)).collect();
        Encoder { stem, blocks }
    }

    /// [N, 3, H, W] in [0, 1] -> [N, 2C] keypoints in [-1, 1], computed in `x`'s precision.
    fn forward(&self, x: &Tensor, train: bool) -> Tensor {
        let mut y = self.stem.forward(x, train).relu_().max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for b in &self.blocks {
            y = b.forward(&y, train);
        }
        spatial_softmax(&y)
    }

    /// The same encoder (the same variables: gradients reach the network's weights), to run on
    /// another thread.
    pub(crate) fn shallow_clone(&self) -> Self {
        Encoder { stem: self.stem.shallow_clone(), blocks: self.blocks.iter().map(Block::shallow_clone).collect() }
    }

    /// A training or validation batch's frames of one camera, [B, T, 3, H, W] in [0, 1], to
    /// keypoints [B, T, F]: training steps run on channels-last frames in `precision`, validation
    /// (`train: false`) in the weights' precision.
    pub(crate) fn encode_clips(&self, x: &Tensor, image: i64, train: bool, precision: Precision) -> Tensor {
        let (b, t) = (x.size()[0], x.size()[1]);
        let x = x.view([b * t, 3, image, image]);
        // Training steps run on channels-last frames (in fp32 too: 1.2-1.3x the samples per
        // second of NCHW here, `aquabot bench train`).
        let x = match (train, precision) {
            (true, Precision::Bf16) => channels_last(&x.to_kind(Kind::BFloat16)),
            (true, Precision::Fp32) => channels_last(&x),
            (true, Precision::Fp32Nchw) | (false, _) => x,
        };
        self.forward(&x, train).view([b, t, -1])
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
    head: Head,
    /// Per action component, for normalisation.
    action_mean: Tensor,
    action_std: Tensor,
    /// Per proprioceptive input, for normalisation (`None` without proprioception).
    proprio_stats: Option<(Tensor, Tensor)>,
    /// The encoders' precision: fp32, or bf16 after [`BcNet::bf16_encoders`].
    encoder_kind: Kind,
    /// The encoders' arithmetic in training (see [`BcNet::set_training_precision`]).
    train_precision: Precision,
    /// Where the weights came from (the dataset, its SHA-256, a start checkpoint), saved with
    /// them as JSON.
    pub provenance: Option<serde_json::Value>,
}

/// The same NCHW tensor laid out channels-last (NHWC in memory), the layout oneDNN's fast
/// convolutions want.
fn channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// The encoders' arithmetic in training.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    Fp32,
    /// bf16 mixed precision: fp32 weights and statistics, bf16 convolutions.
    Bf16,
    /// fp32 on frames in the NCHW layout, stepped by libtorch's per-tensor Adam: how training
    /// ran before channels-last, bf16 and [`FlatAdam`] (the baseline `aquabot bench train`
    /// pairs today's default against); not chosen by `auto`.
    Fp32Nchw,
}

impl Precision {
    /// bf16 on a CPU that computes it natively (AMX or AVX-512 BF16), else fp32 (on CUDA too).
    pub fn auto(device: Device) -> Self {
        if device == Device::Cpu && cpu_has_bf16() {
            Precision::Bf16
        } else {
            Precision::Fp32
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
            Precision::Fp32Nchw => "fp32_nchw",
        }
    }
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
        let head = Head::new(&root, &config);
        let action_mean = root.zeros_no_train("action_mean", &[config.action_dim]);
        let action_std = root.ones_no_train("action_std", &[config.action_dim]);
        let proprio_stats = (proprio > 0)
            .then(|| (root.zeros_no_train("proprio_mean", &[proprio]), root.ones_no_train("proprio_std", &[proprio])));
        BcNet {
            config,
            vs,
            encoders,
            head,
            action_mean,
            action_std,
            proprio_stats,
            encoder_kind: Kind::Float,
            train_precision: Precision::Fp32,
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

    /// The encoders' arithmetic in training steps (`train: true`, on channels-last frames):
    /// fp32, or bf16 mixed precision, where the weights, their gradients, the optimiser and the
    /// batch norms' statistics stay fp32 and the convolutions run in bf16. Evaluation
    /// (`train: false`) stays in the weights' precision.
    pub fn set_training_precision(&mut self, p: Precision) {
        self.train_precision = p;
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

    /// The observation features of windows of consecutive frames. images: per camera,
    /// [B, T, 3, H, W] in [0, 1] with T = L + obs_horizon - 1; each frame is encoded once and
    /// the L observation windows share them. proprio: [B, L, P] in the robot's units, the
    /// reading at each window's newest frame (ignored without configured proprioception).
    /// Returns [B, L, D]: per camera the keypoints of the window's frames (oldest first), then
    /// the normalised proprioception.
    pub fn features(&self, images: &[Tensor], proprio: Option<&Tensor>, train: bool) -> Tensor {
        let keypoints: Vec<Tensor> = images
            .iter()
            .zip(&self.encoders)
            .map(|(x, enc)| enc.encode_clips(x, self.config.image, train, self.train_precision))
            .collect();
        self.observations(&keypoints, proprio)
    }

    /// [`BcNet::features`] from each camera's keypoints of the clips' frames ([B, T, F] each).
    pub(crate) fn observations(&self, keypoints: &[Tensor], proprio: Option<&Tensor>) -> Tensor {
        let h = self.config.obs_horizon;
        let windows: Vec<Tensor> = keypoints
            .iter()
            .map(|f| {
                let (b, t) = (f.size()[0], f.size()[1]);
                // [B, T, F] -> windows [B, L, F, H] -> oldest frame first, [B, L, H * F].
                f.unfold(1, h, 1).permute([0, 1, 3, 2]).reshape([b, t - h + 1, -1])
            })
            .collect();
        let mut z = Tensor::cat(&windows, 2);
        let (b, l) = (z.size()[0], z.size()[1]);
        if let Some(p) = self.proprio_input(proprio, &[b, l]) {
            z = Tensor::cat(&[z, p], 2);
        }
        z
    }

    /// The encoders (one per camera), for [`crate::cameras`].
    pub(crate) fn encoders(&self) -> &[Encoder] {
        &self.encoders
    }

    pub(crate) fn training_precision(&self) -> Precision {
        self.train_precision
    }

    fn index(&self, components: &[i64], dev: Device) -> Tensor {
        Tensor::from_slice(components).to_device(dev)
    }

    /// The decoder's outputs for observations [N, D] at inference; `seed` draws a diffusion
    /// decoder's noise, `steps` overrides its DDIM steps.
    fn infer(&self, z: &Tensor, seed: u64, steps: Option<usize>) -> Outputs {
        let c = &self.config;
        let n = z.size()[0];
        let raw_split = |raw: Tensor| {
            let raw = raw.view([n, c.action_horizon, c.action_dim]);
            Outputs {
                continuous: raw.index_select(-1, &self.index(&c.continuous(), raw.device())),
                logits: (!c.binary.is_empty()).then(|| raw.index_select(-1, &self.index(&c.binary, raw.device()))),
            }
        };
        match &self.head {
            Head::Mlp(mlp) => raw_split(z.apply_t(mlp, false)),
            Head::Act(act) => raw_split(act.infer(z)),
            Head::Diffusion(d) => {
                let (continuous, logits) = d.sample(z, seed, steps);
                Outputs { continuous, logits }
            }
        }
    }

    /// Outputs to actions in the robot's units [N, action_horizon, action_dim]: regressed
    /// components de-normalised, buttons pressed (1) when their probability exceeds one half.
    fn assemble(&self, o: &Outputs) -> Tensor {
        let c = &self.config;
        let dev = o.continuous.device();
        let cont = self.index(&c.continuous(), dev);
        let (n, t) = (o.continuous.size()[0], o.continuous.size()[1]);
        let mean = self.action_mean.index_select(0, &cont).view([1, 1, -1]);
        let std = self.action_std.index_select(0, &cont).view([1, 1, -1]);
        let out = Tensor::zeros([n, t, c.action_dim], (Kind::Float, dev));
        let mut out = out.index_copy(-1, &cont, &(&o.continuous * std + mean));
        if let Some(l) = &o.logits {
            out = out.index_copy(-1, &self.index(&c.binary, dev), &l.gt(0.0).to_kind(Kind::Float));
        }
        out
    }

    /// Actions in the robot's units for windows of frames (see [`BcNet::features`]):
    /// [B, L, action_horizon, action_dim]. A diffusion decoder starts from the noise of seed 0.
    pub fn act(&self, images: &[Tensor], proprio: Option<&Tensor>) -> Tensor {
        self.act_seeded(images, proprio, 0)
    }

    /// As [`BcNet::act`], a diffusion decoder's noise drawn with `seed` (window after window, as
    /// one [`BcNet::step`] per window with the same seed would draw it).
    pub fn act_seeded(&self, images: &[Tensor], proprio: Option<&Tensor>, seed: u64) -> Tensor {
        tch::no_grad(|| {
            let z = self.features(images, proprio, false);
            let (b, l, d) = z.size3().unwrap_or((1, 1, 1));
            let c = &self.config;
            let z = z.view([b * l, d]);
            let actions = match self.head {
                // Each window's noise from the seed, as a step draws it.
                Head::Diffusion(_) => Tensor::cat(
                    &(0..b * l).map(|i| self.assemble(&self.infer(&z.narrow(0, i, 1), seed, None))).collect::<Vec<_>>(),
                    0,
                ),
                _ => self.assemble(&self.infer(&z, seed, None)),
            };
            actions.view([b, l, c.action_horizon, c.action_dim])
        })
    }

    /// The training loss. targets: [B, L, action_horizon, action_dim] in the robot's units.
    /// MLP and ACT: MSE (or L1) on the normalised regressed components plus binary cross-entropy
    /// on the buttons (ACT adds its KL term); diffusion: the DDPM noise-prediction loss plus the
    /// buttons' cross-entropy.
    pub fn loss(&self, images: &[Tensor], proprio: Option<&Tensor>, targets: &Tensor, train: bool) -> Tensor {
        self.decoder_loss(&self.features(images, proprio, train), targets, train)
    }

    /// [`BcNet::loss`] from the observation features ([`BcNet::features`]).
    pub(crate) fn decoder_loss(&self, z: &Tensor, targets: &Tensor, train: bool) -> Tensor {
        let c = &self.config;
        let (b, l, d) = z.size3().unwrap_or((1, 1, 1));
        let z = z.view([b * l, d]);
        let targets = targets.view([b * l, c.action_horizon, c.action_dim]);
        let dev = z.device();
        let (cont, bin) = (self.index(&c.continuous(), dev), self.index(&c.binary, dev));
        let norm = (&targets - self.action_mean.view([1, 1, -1])) / self.action_std.view([1, 1, -1]);
        let goal = norm.index_select(-1, &cont);
        let pressed = (!c.binary.is_empty()).then(|| targets.index_select(-1, &bin).gt(0.5).to_kind(Kind::Float));
        let regression_and_buttons = |raw: &Tensor| {
            let raw = raw.view([b * l, c.action_horizon, c.action_dim]);
            let pred = raw.index_select(-1, &cont);
            let regression = match c.loss {
                BcLoss::Mse => pred.mse_loss(&goal, tch::Reduction::Mean),
                BcLoss::L1 => pred.l1_loss(&goal, tch::Reduction::Mean),
            };
            match &pressed {
                Some(p) => {
                    regression
                        + raw.index_select(-1, &bin).binary_cross_entropy_with_logits::<Tensor>(
                            p,
                            None,
                            None,
                            tch::Reduction::Mean,
                        )
                }
                None => regression,
            }
        };
        match &self.head {
            Head::Mlp(mlp) => regression_and_buttons(&z.apply_t(mlp, train)),
            Head::Act(act) => {
                // The CVAE reads the whole chunk, buttons as 0 and 1, the rest normalised.
                let chunk = match &pressed {
                    Some(p) => norm.index_copy(-1, &bin, p),
                    None => norm.shallow_clone(),
                };
                let (raw, kl) = act.forward_train(&z, &chunk, train);
                regression_and_buttons(&raw) + kl * act.kl_weight()
            }
            Head::Diffusion(diffusion) => diffusion.loss(&z, &goal, pressed.as_ref()),
        }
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

    /// An Adam optimiser over the trainable weights (the action statistics are fixed): one
    /// update over all of them ([`FlatAdam`], which makes them views of one buffer), or, at the
    /// pre-#24 baseline precision ([`Precision::Fp32Nchw`]), libtorch's tensor by tensor.
    /// Set the training precision first.
    pub fn optimizer(&self, lr: f64) -> Result<Adam, BcError> {
        Ok(match self.train_precision {
            Precision::Fp32Nchw => Adam::Libtorch(nn::Adam::default().build(&self.vs, lr)?),
            Precision::Fp32 | Precision::Bf16 => Adam::Flat(FlatAdam::new(&self.vs, lr)),
        })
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
    /// proprio: the newest reading of the configured signals, in the robot's units. Returns the
    /// chunk [1, action_horizon, action_dim]; a diffusion decoder draws its noise with `seed`
    /// and samples in `steps` DDIM steps (default: its training's).
    pub fn step(
        &self,
        cache: &mut FeatureCache,
        newest: &[Tensor],
        proprio: Option<&Tensor>,
        seed: u64,
        steps: Option<usize>,
    ) -> Tensor {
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
            self.assemble(&self.infer(&z, seed, steps))
        })
    }

    /// A diffusion decoder's DDIM steps at inference by default (None for the other decoders).
    pub fn diffusion_steps(&self) -> Option<usize> {
        match &self.head {
            Head::Diffusion(d) => Some(d.inference_steps),
            _ => None,
        }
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

    /// A small network with every input kind: two cameras, observation horizon 2, a 4-step
    /// chunk, buttons, two proprioceptive signals.
    fn small(decoder: Decoder) -> BcConfig {
        BcConfig {
            width: 8,
            image: 32,
            cameras: 2,
            obs_horizon: 2,
            action_horizon: 4,
            hidden: 64,
            action_dim: 8,
            binary: vec![6, 7],
            loss: BcLoss::Mse,
            proprio: vec![ProprioSignal::Depth, ProprioSignal::GripperOpening],
            decoder,
            diffusion: DiffusionSettings { down_dims: vec![64, 128, 256], step_embed: 32, ..Default::default() },
            act: ActSettings { dim: 32, heads: 4, feedforward: 64, dropout: 0.0, ..Default::default() },
        }
    }

    /// A second network with `net`'s weights and statistics, copied rather than drawn again from
    /// the same seed.
    fn twin(net: &BcNet) -> BcNet {
        let mut other = BcNet::new(net.config.clone(), Device::Cpu);
        other.vs.copy(&net.vs).unwrap();
        other
    }

    /// The loss (a diffusion decoder's at the same noise draws) on a fixed batch.
    fn fixed_loss(net: &BcNet, imgs: &[Tensor], p: Option<&Tensor>, target: &Tensor) -> f64 {
        tch::manual_seed(11);
        tch::no_grad(|| net.loss(imgs, p, target, false).double_value(&[]))
    }

    /// How far the acted continuous components are from the targets: the mean absolute error or,
    /// for the diffusion decoder, the mean spread of each chunk's components. Every target chunk
    /// has all its components equal, so a sample that lands on the data has no spread; DDIM from
    /// an untrained U-Net gives about 1.7 here. (On 16 samples the U-Net first learns where
    /// the data lies and only much later, past what a unit test can wait for, which of the 16 an
    /// observation asks for: 600 steps here still drew one chunk for every observation.)
    fn action_error(net: &BcNet, imgs: &[Tensor], p: Option<&Tensor>, target: &Tensor) -> f64 {
        let a = net.act_seeded(imgs, p, 3).narrow(-1, 0, 6);
        match net.config.decoder {
            Decoder::Diffusion => {
                let (b, l) = (a.size()[0], a.size()[1]);
                a.reshape([b * l, -1]).std_dim([1i64].as_slice(), false, false).mean(Kind::Float).double_value(&[])
            }
            _ => (a - target.narrow(-1, 0, 6)).abs().mean(Kind::Float).double_value(&[]),
        }
    }

    /// Trains `cfg` on a batch whose actions its inputs determine and checks what every decoder
    /// must do: the loss falls, the acted actions come closer to the targets, a saved checkpoint
    /// acts the same (a diffusion decoder from the same noise seed), the statistics travel with
    /// it, proprioception matters, the cached 10 Hz step equals the batch forward, and buttons
    /// are pressed or not.
    fn decoder_learns_and_reloads(cfg: BcConfig, steps: usize) {
        let mut net = BcNet::new(cfg, Device::Cpu);
        net.set_action_stats(&[0.1; 8], &[0.5; 8]);
        net.set_proprio_stats(&[1.0, 1.0], &[0.6, 0.6]);
        let mut opt = net.optimizer(1e-3).unwrap();
        let (imgs, proprio, target) = batch(&net, 16, 1);
        let p = Some(&proprio);
        let first = fixed_loss(&net, &imgs, p, &target);
        let first_error = action_error(&net, &imgs, p, &target);
        tch::manual_seed(2);
        for _ in 0..steps {
            let loss = net.loss(&imgs, p, &target, true);
            opt.backward_step(&loss);
        }
        let last = fixed_loss(&net, &imgs, p, &target);
        assert!(last < 0.5 * first, "loss {first} -> {last}");
        let last_error = action_error(&net, &imgs, p, &target);
        assert!(last_error < 0.5 * first_error, "action error {first_error} -> {last_error}");

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bc.safetensors");
        net.save(&path).unwrap();
        let back = BcNet::load(&path, Device::Cpu).unwrap();
        assert_eq!(back.config, net.config);
        let a = net.act_seeded(&imgs, p, 5);
        let b = back.act_seeded(&imgs, p, 5);
        let diff = (&a - &b).abs().max().double_value(&[]);
        assert!(diff < 1e-6, "reloaded actions differ by {diff}");
        // The statistics were loaded, not re-initialised, and stayed fixed during training.
        assert!((back.action_mean.double_value(&[0]) - 0.1).abs() < 1e-6);
        let (_, pstd) = back.proprio_stats.as_ref().expect("proprioception statistics reloaded");
        assert!((pstd.double_value(&[1]) - 0.6).abs() < 1e-6);
        // The proprioceptive input matters: another reading gives other actions.
        let other = back.act_seeded(&imgs, Some(&(&proprio + 1.0)), 5);
        assert!((&b - other).abs().max().double_value(&[]) > 1e-3);
        // Inference from the feature cache gives the batch forward's first window.
        let mut cache = FeatureCache::default();
        let newest: Vec<Tensor> = imgs.iter().map(|x| x.get(0).get(0).unsqueeze(0)).collect();
        let previous: Vec<Tensor> = imgs.iter().map(|x| x.get(0).get(1).unsqueeze(0)).collect();
        let reading = proprio.get(0);
        let _ = back.step(&mut cache, &newest, Some(&reading), 5, None);
        let stepped = back.step(&mut cache, &previous, Some(&reading), 5, None);
        assert_eq!(stepped.size(), vec![1, 4, 8]);
        let d = (stepped - b.get(0)).abs().max().double_value(&[]);
        assert!(d < 1e-4, "cached step differs from the batch forward by {d}");
        // Buttons come out pressed or not, never in between.
        let buttons = b.narrow(-1, 6, 2);
        let ok = buttons.eq(0.0).logical_or(&buttons.eq(1.0)).all().int64_value(&[]);
        assert_eq!(ok, 1, "button outputs must be 0 or 1");
    }

    #[test]
    fn the_mlp_learns_and_a_saved_checkpoint_acts_the_same() {
        let _rng = crate::torch_rng();
        decoder_learns_and_reloads(small(Decoder::Mlp), 60);
    }

    #[test]
    fn the_diffusion_decoder_learns_and_a_saved_checkpoint_samples_the_same() {
        let _rng = crate::torch_rng();
        decoder_learns_and_reloads(small(Decoder::Diffusion), 200);
    }

    #[test]
    fn the_act_decoder_learns_and_a_saved_checkpoint_acts_the_same() {
        let _rng = crate::torch_rng();
        decoder_learns_and_reloads(small(Decoder::Act), 100);
    }

    #[test]
    fn a_diffusion_decoder_draws_other_actions_from_other_seeds_and_the_same_from_one() {
        let _rng = crate::torch_rng();
        let net = BcNet::new(small(Decoder::Diffusion), Device::Cpu);
        let (imgs, proprio, _) = batch(&net, 2, 4);
        let p = Some(&proprio);
        let a = net.act_seeded(&imgs, p, 1);
        assert_eq!((&a - net.act_seeded(&imgs, p, 1)).abs().max().double_value(&[]), 0.0);
        assert!((&a - net.act_seeded(&imgs, p, 2)).abs().max().double_value(&[]) > 1e-3);
    }

    #[test]
    fn a_continuous_gripper_is_regressed_not_pressed() {
        let _rng = crate::torch_rng();
        for decoder in [Decoder::Mlp, Decoder::Diffusion, Decoder::Act] {
            let net = BcNet::new(BcConfig { binary: Vec::new(), ..small(decoder) }, Device::Cpu);
            let (imgs, proprio, target) = batch(&net, 2, 6);
            let a = net.act_seeded(&imgs, Some(&proprio), 1);
            assert_eq!(a.size(), vec![2, 1, 4, 8]);
            let g = a.narrow(-1, 6, 2);
            let between = g.ne(0.0).logical_and(&g.ne(1.0)).any().int64_value(&[]);
            assert_eq!(between, 1, "{decoder:?}: the gripper is a number, not a button");
            assert!(net.loss(&imgs, Some(&proprio), &target, true).double_value(&[]).is_finite());
        }
    }

    #[test]
    fn bf16_encoders_act_like_fp32() {
        let _rng = crate::torch_rng();
        let cfg = BcConfig { width: 8, image: 32, binary: Vec::new(), ..BcConfig::cpu() };
        let mut net = BcNet::new(cfg, Device::Cpu);
        tch::manual_seed(5);
        let frames: Vec<Tensor> = (0..2).map(|_| Tensor::rand([1, 3, 32, 32], (Kind::Float, Device::Cpu))).collect();
        let feats32 = net.encode_step(&frames);
        let a32 = net.step(&mut FeatureCache::default(), &frames, None, 0, None);
        net.bf16_encoders();
        let feats16 = net.encode_step(&frames);
        assert_eq!(feats16[0].kind(), Kind::Float, "keypoints come out in fp32");
        let a16 = net.step(&mut FeatureCache::default(), &frames, None, 0, None);
        let df = (&feats32[0] - &feats16[0]).abs().max().double_value(&[]);
        let da = (&a32 - &a16).abs().max().double_value(&[]);
        let scale = a32.abs().max().double_value(&[]).max(1e-3);
        assert!(df < 0.05, "keypoints differ by {df}");
        assert!(da < 0.05 * scale + 1e-3, "actions differ by {da} (scale {scale})");
        assert!(df > 0.0, "the bf16 path really ran in bf16");
    }

    #[test]
    fn bf16_mixed_precision_trains_as_fp32_does_and_keeps_fp32_weights() {
        let _rng = crate::torch_rng();
        let cfg = small(Decoder::Mlp);
        let mut fp32 = BcNet::new(cfg, Device::Cpu);
        fp32.set_action_stats(&[0.1; 8], &[0.5; 8]);
        fp32.set_proprio_stats(&[1.0, 1.0], &[0.6, 0.6]);
        let mut mixed = twin(&fp32);
        let stem = |net: &BcNet| net.vs.variables()["encoder0.stem.conv.weight"].copy();
        let stem_before = stem(&mixed);
        mixed.set_training_precision(Precision::Bf16);
        let (imgs, proprio, target) = batch(&fp32, 16, 1);
        let p = Some(&proprio);
        let first = fixed_loss(&fp32, &imgs, p, &target);
        assert_eq!(first, fixed_loss(&mixed, &imgs, p, &target), "evaluation stays in fp32");
        let train_loss = |net: &BcNet| {
            tch::manual_seed(2);
            tch::no_grad(|| net.loss(&imgs, p, &target, true).double_value(&[]))
        };
        let (l32, l16) = (train_loss(&fp32), train_loss(&mixed));
        assert!(l32 != l16, "the mixed step really ran in bf16");
        assert!((l32 - l16).abs() < 0.05 * l32, "first training losses {l32} (fp32) and {l16} (bf16)");
        let mut last = Vec::new();
        for net in [&mut fp32, &mut mixed] {
            let mut opt = net.optimizer(1e-3).unwrap();
            tch::manual_seed(2);
            for _ in 0..60 {
                let loss = net.loss(&imgs, p, &target, true);
                opt.backward_step(&loss);
            }
            last.push(fixed_loss(net, &imgs, p, &target));
        }
        assert!(last[1] < 0.5 * first, "bf16 training: loss {first} -> {}", last[1]);
        assert!(last[1] < 2.0 * last[0] + 0.01, "bf16 ends at {} against fp32's {}", last[1], last[0]);
        for (name, v) in mixed.vs.variables() {
            assert_eq!(v.kind(), Kind::Float, "{name} stays fp32");
        }
        // The encoders learnt too (the gradient reached the fp32 kernels through the casts).
        assert!((stem(&mixed) - stem_before).abs().max().double_value(&[]) > 1e-4);
    }

    #[test]
    fn windows_share_frames_and_match_single_windows() {
        let _rng = crate::torch_rng();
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

    /// The flat Adam takes libtorch's steps: two copies of a network, one stepped by each,
    /// through a changing learning rate, end with the same weights; a weight the loss does not
    /// reach stays put; the gradients stay views of the one buffer.
    #[test]
    fn flat_adam_steps_as_libtorchs_adam() {
        let _rng = crate::torch_rng();
        let mut torch_net = BcNet::new(small(Decoder::Mlp), Device::Cpu);
        torch_net.set_action_stats(&[0.1; 8], &[0.5; 8]);
        torch_net.set_proprio_stats(&[1.0, 1.0], &[0.6, 0.6]);
        torch_net.set_training_precision(Precision::Fp32Nchw);
        let mut flat_net = twin(&torch_net);
        flat_net.set_training_precision(Precision::Fp32Nchw);
        let start: std::collections::HashMap<String, Tensor> =
            torch_net.vs.variables().into_iter().map(|(n, w)| (n, w.copy())).collect();
        let unused = flat_net.vs.root().var("unused", &[3], nn::Init::Const(1.0));
        let mut torch_opt = Adam::Libtorch(nn::Adam::default().build(&torch_net.vs, 1e-3).unwrap());
        let mut flat_opt = FlatAdam::new(&flat_net.vs, 1e-3);
        let (imgs, proprio, target) = batch(&torch_net, 8, 1);
        let p = Some(&proprio);
        for step in 0..12 {
            let lr = 1e-3 * (1.0 - step as f64 / 12.0);
            torch_opt.set_lr(lr);
            flat_opt.set_lr(lr);
            torch_opt.backward_step(&torch_net.loss(&imgs, p, &target, true));
            flat_opt.backward_step(&flat_net.loss(&imgs, p, &target, true));
        }
        let flat_vars = flat_net.vs.variables();
        let mut moved = 0.0f64;
        for (name, w) in torch_net.vs.variables() {
            let f = &flat_vars[&name];
            let diff = (&w - f).abs().max().double_value(&[]);
            let step = (&w - &start[&name]).abs().max().double_value(&[]);
            // Within 2 % of how far the weights moved: libtorch's reductions may sum in another
            // order when other tests share the cores, and Adam scales such differences up in
            // small gradients (a wrong beta2 puts them 50 % apart).
            assert!(diff <= 1e-6 + 0.02 * step, "{name}: the two Adams' weights differ by {diff} (moved {step})");
            moved = moved.max(step);
        }
        assert!(moved > 1e-3, "the weights moved ({moved})");
        assert_eq!(Vec::<f32>::try_from(&unused).unwrap(), vec![1.0; 3], "a weight the loss never reached");
        assert!(flat_opt.grads_are_views(), "every gradient a view of the one buffer");
        // Every decoder's training loss reaches every weight (where libtorch's Adam would skip
        // an unreached one, the flat one decays its moments).
        for decoder in [Decoder::Mlp, Decoder::Diffusion, Decoder::Act] {
            let mut net = BcNet::new(small(decoder), Device::Cpu);
            net.set_training_precision(Precision::Fp32);
            let mut opt = net.optimizer(1e-3).unwrap();
            opt.backward_step(&net.loss(&imgs, p, &target, true));
            for (name, w) in net.vs.variables() {
                assert!(!w.requires_grad() || w.grad().defined(), "{decoder:?}: {name} got no gradient");
            }
        }
    }

    /// The moving average follows Diffusion Policy's schedule over every step's weights; the
    /// network sees it only inside `with_averaged_weights`, and gets its own weights back after.
    #[test]
    fn flat_adam_averages_the_weights_it_steps() {
        let _rng = crate::torch_rng();
        use crate::adam::Ema;
        let mut net = BcNet::new(small(Decoder::Mlp), Device::Cpu);
        net.set_action_stats(&[0.1; 8], &[0.5; 8]);
        net.set_training_precision(Precision::Fp32);
        let mut opt = FlatAdam::new(&net.vs, 1e-2).with_ema(Ema::diffusion_policy());
        let (imgs, proprio, target) = batch(&net, 8, 1);
        let watched = |net: &BcNet| -> Vec<Tensor> {
            let vars = net.vs.variables();
            ["encoder0.stem.conv.weight", "mlp.l2.weight"].iter().map(|n| vars[*n].copy()).collect()
        };
        let mut expected = watched(&net);
        let mut schedule = Ema::diffusion_policy();
        for _ in 0..10 {
            opt.backward_step(&net.loss(&imgs, Some(&proprio), &target, true));
            let d = schedule.decay();
            schedule.steps += 1;
            for (e, w) in expected.iter_mut().zip(watched(&net)) {
                *e = &*e * d + w * (1.0 - d);
            }
        }
        let trained = watched(&net);
        let seen = opt.with_averaged_weights(|| watched(&net));
        for ((s, e), t) in seen.iter().zip(&expected).zip(&trained) {
            let diff = (s - e).abs().max().double_value(&[]);
            assert!(diff < 1e-6, "the average is off by {diff}");
            let apart = (s - t).abs().max().double_value(&[]);
            assert!(apart > 1e-4, "the average differs from the trained weights ({apart})");
        }
        for (w, t) in watched(&net).iter().zip(&trained) {
            assert_eq!((w - t).abs().max().double_value(&[]), 0.0, "the trained weights are put back");
        }
    }

    /// Each camera's encoder on a thread of its own takes the one thread's step: from the same
    /// weights, every decoder gets the same loss, the same gradient of every weight and the same
    /// batch-norm statistics, and without gradients the same validation loss. libtorch's thread
    /// count is given back afterwards.
    #[test]
    fn camera_threads_step_as_one_thread_does() {
        let _rng = crate::torch_rng();
        // At least two intra-op threads on this test's thread, whatever the host (their count
        // is kept per thread), so that there are threads to share out.
        tch::set_num_threads(tch::get_num_threads().max(2));
        let before = tch::get_num_threads();
        for decoder in [Decoder::Mlp, Decoder::Diffusion, Decoder::Act] {
            let mut one = BcNet::new(small(decoder), Device::Cpu);
            one.set_action_stats(&[0.1; 8], &[0.5; 8]);
            one.set_proprio_stats(&[1.0, 1.0], &[0.6, 0.6]);
            one.set_training_precision(Precision::Fp32);
            let mut two = twin(&one);
            two.set_training_precision(Precision::Fp32);
            let threads = crate::cameras::CameraThreads::new(&two).expect("two cameras on two threads get one each");
            let (imgs, proprio, target) = batch(&one, 8, 3);
            let p = Some(&proprio);
            // The diffusion and ACT decoders draw noise: the same draws for both.
            tch::manual_seed(5);
            let serial = one.loss(&imgs, p, &target, true);
            serial.backward();
            tch::manual_seed(5);
            let threaded = threads.loss_backward(&two, &imgs, p, &target);
            let (a, b) = (serial.double_value(&[]), threaded.double_value(&[]));
            assert!((a - b).abs() <= 1e-5 * a.abs(), "{decoder:?}: loss {a} on one thread, {b} on the cameras'");
            let vars = two.vs.variables();
            for (name, w) in one.vs.variables() {
                let other = &vars[&name];
                let (x, y) = if w.requires_grad() {
                    (w.grad(), other.grad())
                } else {
                    (w.shallow_clone(), other.shallow_clone())
                };
                assert!(y.defined(), "{decoder:?}: {name} got no gradient on the cameras' threads");
                let scale = x.abs().max().double_value(&[]);
                let diff = (&x - &y).abs().max().double_value(&[]);
                // Reductions may add up in another order on one intra-op thread than on two.
                assert!(diff <= 1e-6 + 1e-4 * scale, "{decoder:?}: {name} differs by {diff} (of {scale})");
            }
            tch::manual_seed(6);
            let a = tch::no_grad(|| one.loss(&imgs, p, &target, false)).double_value(&[]);
            tch::manual_seed(6);
            let b = threads.validation_loss(&two, &imgs, p, &target).double_value(&[]);
            assert!((a - b).abs() <= 1e-5 * a.abs(), "{decoder:?}: validation loss {a} against {b}");
            drop(threads);
            assert_eq!(tch::get_num_threads(), before, "the intra-op threads given back");
        }
    }

    /// A failure on a camera's thread (here frames of the wrong size) panics the caller with
    /// what went wrong and where, and the threads still end and give the cores back.
    #[test]
    fn a_failure_on_a_cameras_thread_reaches_the_caller() {
        let _rng = crate::torch_rng();
        tch::set_num_threads(tch::get_num_threads().max(2));
        let before = tch::get_num_threads();
        let mut net = BcNet::new(small(Decoder::Mlp), Device::Cpu);
        net.set_training_precision(Precision::Fp32);
        let threads = crate::cameras::CameraThreads::new(&net).expect("two cameras on two threads get one each");
        let (mut imgs, proprio, target) = batch(&net, 4, 3);
        imgs[1] = imgs[1].narrow(4, 0, 16);
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let _ = threads.loss_backward(&net, &imgs, Some(&proprio), &target);
        }));
        let message = caught.expect_err("frames of the wrong size fail");
        let message = message.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(message.starts_with("camera 1's encoder: "), "{message}");
        assert!(message.contains("shape"), "libtorch's reason: {message}");
        drop(threads);
        assert_eq!(tch::get_num_threads(), before);
    }
}
