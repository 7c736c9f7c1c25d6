//! The Diffusion Policy decoder (Chi et al. 2023): a 1-D temporal U-Net over the action
//! sequence, FiLM-conditioned on the observation features and the diffusion step, trained as a
//! DDPM (epsilon prediction, squared-cosine schedule) and sampled by DDIM (eta 0) with a chosen
//! number of steps. The architecture follows the original's `ConditionalUnet1D` (facts.md):
//! per level two conditional residual blocks (conv, GroupNorm 8, Mish; the condition gives a
//! per-channel scale and bias), a stride-2 convolution down, a transposed convolution up with the
//! skip connection concatenated.
//!
//! What differs from the original: actions are normalised by the dataset's mean and standard
//! deviation as the MLP's are (the original scales each to [-1, 1] by its range), so the sampled
//! clean action is clipped at +-4 standard deviations instead of +-1; the gripper's buttons, when
//! the policy has them, are logits from an MLP on the condition beside the U-Net (not diffused).
//!
//! Inference noise comes from our own seeded generator, not torch's, so a policy's actions depend
//! on its episode seed alone.

use tch::nn;
use tch::{Kind, Tensor};

use aquabot_spec::task::DiffusionSettings;
use aquabot_types::rng::Rng;

/// Where a sampled clean action (normalised) is clipped.
const CLIP: f64 = 4.0;

/// `alphas_cumprod` of the squared-cosine schedule ("squaredcos_cap_v2": Nichol and Dhariwal
/// 2021, betas capped at 0.999) over `steps` noise levels.
pub fn alphas_cumprod(steps: usize) -> Vec<f64> {
    let bar = |t: f64| ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2).cos().powi(2);
    let mut out = Vec::with_capacity(steps);
    let mut acc = 1.0;
    for i in 0..steps {
        let beta = (1.0 - bar((i + 1) as f64 / steps as f64) / bar(i as f64 / steps as f64)).min(0.999);
        acc *= 1.0 - beta;
        out.push(acc);
    }
    out
}

/// DDIM's timesteps for `n` of `train` levels ("leading" spacing), from the noisiest.
pub fn ddim_timesteps(train: usize, n: usize) -> Vec<usize> {
    let ratio = (train / n.clamp(1, train)).max(1);
    (0..n.clamp(1, train)).map(|i| i * ratio).rev().collect()
}

/// Conv1d, GroupNorm(8), Mish.
#[derive(Debug)]
struct ConvBlock {
    conv: nn::Conv1D,
    norm: nn::GroupNorm,
}

impl ConvBlock {
    fn new(p: &nn::Path, cin: i64, cout: i64, k: i64) -> Self {
        let cfg = nn::ConvConfig { padding: k / 2, ..Default::default() };
        ConvBlock {
            conv: nn::conv1d(p / "conv", cin, cout, k, cfg),
            norm: nn::group_norm(p / "norm", 8, cout, Default::default()),
        }
    }
    fn forward(&self, x: &Tensor) -> Tensor {
        x.apply(&self.conv).apply(&self.norm).mish()
    }
}

/// Two conv blocks with a FiLM scale and bias from the condition between them, and a residual.
#[derive(Debug)]
struct ResBlock {
    a: ConvBlock,
    b: ConvBlock,
    film: nn::Linear,
    skip: Option<nn::Conv1D>,
    channels: i64,
}

impl ResBlock {
    fn new(p: &nn::Path, cin: i64, cout: i64, cond: i64, k: i64) -> Self {
        ResBlock {
            a: ConvBlock::new(&(p / "a"), cin, cout, k),
            b: ConvBlock::new(&(p / "b"), cout, cout, k),
            film: nn::linear(p / "film", cond, 2 * cout, Default::default()),
            skip: (cin != cout).then(|| nn::conv1d(p / "skip", cin, cout, 1, Default::default())),
            channels: cout,
        }
    }
    /// x [N, C, T], cond [N, D].
    fn forward(&self, x: &Tensor, cond: &Tensor) -> Tensor {
        let n = x.size()[0];
        let film = cond.mish().apply(&self.film).view([n, 2, self.channels, 1]);
        let y = self.a.forward(x) * film.select(1, 0) + film.select(1, 1);
        let y = self.b.forward(&y);
        let skip = match &self.skip {
            Some(c) => x.apply(c),
            None => x.shallow_clone(),
        };
        y + skip
    }
}

#[derive(Debug)]
struct Level {
    blocks: [ResBlock; 2],
    /// Down (stride-2 conv) on the way in, up (transposed conv) on the way out; none at the
    /// innermost level going down.
    resample: Option<Resample>,
}

#[derive(Debug)]
enum Resample {
    Down(nn::Conv1D),
    Up(nn::ConvTranspose1D),
}

impl Resample {
    fn forward(&self, x: &Tensor) -> Tensor {
        match self {
            Resample::Down(c) => x.apply(c),
            Resample::Up(c) => x.apply(c),
        }
    }
}

/// The conditional 1-D U-Net: noisy actions [N, A, T] and a diffusion step to the predicted noise.
#[derive(Debug)]
struct Unet {
    step_embed: i64,
    step_mlp: (nn::Linear, nn::Linear),
    down: Vec<Level>,
    mid: [ResBlock; 2],
    up: Vec<Level>,
    last: (ConvBlock, nn::Conv1D),
}

impl Unet {
    fn new(p: &nn::Path, actions: i64, obs: i64, s: &DiffusionSettings) -> Self {
        let e = s.step_embed as i64;
        let k = s.kernel as i64;
        let cond = e + obs;
        let dims: Vec<i64> = std::iter::once(actions).chain(s.down_dims.iter().map(|d| *d as i64)).collect();
        let pairs: Vec<(i64, i64)> = dims.windows(2).map(|w| (w[0], w[1])).collect();
        let levels = pairs.len();
        let down = pairs
            .iter()
            .enumerate()
            .map(|(i, &(cin, cout))| {
                let q = p / format!("down{i}");
                let last = i + 1 == levels;
                let cfg = nn::ConvConfig { stride: 2, padding: 1, ..Default::default() };
                Level {
                    blocks: [
                        ResBlock::new(&(&q / "r0"), cin, cout, cond, k),
                        ResBlock::new(&(&q / "r1"), cout, cout, cond, k),
                    ],
                    resample: (!last).then(|| Resample::Down(nn::conv1d(&q / "resample", cout, cout, 3, cfg))),
                }
            })
            .collect();
        let inner = *dims.last().unwrap_or(&actions);
        let mid =
            [ResBlock::new(&(p / "mid0"), inner, inner, cond, k), ResBlock::new(&(p / "mid1"), inner, inner, cond, k)];
        let up = pairs[1..]
            .iter()
            .rev()
            .enumerate()
            .map(|(i, &(cin, cout))| {
                let q = p / format!("up{i}");
                let cfg = nn::ConvTransposeConfig { stride: 2, padding: 1, ..Default::default() };
                Level {
                    blocks: [
                        ResBlock::new(&(&q / "r0"), 2 * cout, cin, cond, k),
                        ResBlock::new(&(&q / "r1"), cin, cin, cond, k),
                    ],
                    resample: Some(Resample::Up(nn::conv_transpose1d(&q / "resample", cin, cin, 4, cfg))),
                }
            })
            .collect();
        let first = dims.get(1).copied().unwrap_or(actions);
        Unet {
            step_embed: e,
            step_mlp: (
                nn::linear(p / "step0", e, 4 * e, Default::default()),
                nn::linear(p / "step1", 4 * e, e, Default::default()),
            ),
            down,
            mid,
            up,
            last: (
                ConvBlock::new(&(p / "last0"), first, first, k),
                nn::conv1d(p / "last1", first, actions, 1, Default::default()),
            ),
        }
    }

    /// x [N, A, T] noisy actions, steps [N] (the noise level of each), obs [N, D].
    fn forward(&self, x: &Tensor, steps: &Tensor, obs: &Tensor) -> Tensor {
        let t = sinusoidal(steps, self.step_embed).apply(&self.step_mlp.0).mish().apply(&self.step_mlp.1);
        let cond = Tensor::cat(&[t, obs.shallow_clone()], 1);
        let mut x = x.shallow_clone();
        let mut skips = Vec::with_capacity(self.down.len());
        for level in &self.down {
            x = level.blocks[1].forward(&level.blocks[0].forward(&x, &cond), &cond);
            skips.push(x.shallow_clone());
            if let Some(r) = &level.resample {
                x = r.forward(&x);
            }
        }
        for b in &self.mid {
            x = b.forward(&x, &cond);
        }
        for level in &self.up {
            let skip = skips.pop().unwrap_or_else(|| x.shallow_clone());
            x = Tensor::cat(&[x, skip], 1);
            x = level.blocks[1].forward(&level.blocks[0].forward(&x, &cond), &cond);
            if let Some(r) = &level.resample {
                x = r.forward(&x);
            }
        }
        self.last.0.forward(&x).apply(&self.last.1)
    }
}

/// The diffusion step's sinusoidal embedding [N, dim].
fn sinusoidal(steps: &Tensor, dim: i64) -> Tensor {
    let half = dim / 2;
    let dev = steps.device();
    let scale = (10000f64).ln() / (half - 1).max(1) as f64;
    let freqs = (Tensor::arange(half, (Kind::Float, dev)) * -scale).exp();
    let x = steps.to_kind(Kind::Float).unsqueeze(1) * freqs.unsqueeze(0);
    let emb = Tensor::cat(&[x.sin(), x.cos()], 1);
    if dim % 2 == 1 {
        emb.pad([0, 1], "constant", Some(0.0))
    } else {
        emb
    }
}

/// The diffusion decoder: the U-Net over the continuous components and, where the policy has
/// buttons, their logits from the condition.
#[derive(Debug)]
pub struct DiffusionHead {
    unet: Unet,
    buttons: Option<nn::Sequential>,
    alphas_cumprod: Vec<f64>,
    horizon: i64,
    continuous: i64,
    binary: i64,
    /// DDIM steps at inference.
    pub inference_steps: usize,
}

impl DiffusionHead {
    /// obs: the condition's size; continuous / binary: the action components diffused / pressed.
    pub fn new(p: &nn::Path, obs: i64, horizon: i64, continuous: i64, binary: i64, s: &DiffusionSettings) -> Self {
        let buttons = (binary > 0).then(|| {
            let q = p / "buttons";
            nn::seq().add(nn::linear(&q / "l0", obs, 256, Default::default())).add_fn(|x| x.mish()).add(nn::linear(
                &q / "l1",
                256,
                horizon * binary,
                Default::default(),
            ))
        });
        DiffusionHead {
            unet: Unet::new(&(p / "unet"), continuous, obs, s),
            buttons,
            alphas_cumprod: alphas_cumprod(s.train_steps as usize),
            horizon,
            continuous,
            binary,
            inference_steps: s.inference_steps as usize,
        }
    }

    /// The DDPM loss: the U-Net's noise prediction against the noise added at a random level
    /// (torch's generator), plus the buttons' binary cross-entropy. obs [N, D], goal [N, T, A]
    /// normalised, pressed [N, T, B] of 0 and 1.
    pub fn loss(&self, obs: &Tensor, goal: &Tensor, pressed: Option<&Tensor>) -> Tensor {
        let n = obs.size()[0];
        let dev = obs.device();
        let levels = self.alphas_cumprod.len() as i64;
        let steps = Tensor::randint(levels, [n], (Kind::Int64, dev));
        let table: Vec<f32> = self.alphas_cumprod.iter().map(|a| *a as f32).collect();
        let abar = Tensor::from_slice(&table).to_device(dev).index_select(0, &steps).view([n, 1, 1]);
        let x0 = goal.transpose(1, 2);
        let noise = x0.randn_like();
        let noisy = abar.sqrt() * &x0 + (abar.neg() + 1.0).sqrt() * &noise;
        let mut loss = self.unet.forward(&noisy, &steps, obs).mse_loss(&noise, tch::Reduction::Mean);
        if let (Some(head), Some(p)) = (&self.buttons, pressed) {
            let logits = obs.apply(head).view([n, self.horizon, self.binary]);
            loss += logits.binary_cross_entropy_with_logits::<Tensor>(p, None, None, tch::Reduction::Mean);
        }
        loss
    }

    /// Samples the continuous components [N, T, A] (normalised) by DDIM from noise drawn with
    /// `seed`, and the buttons' logits [N, T, B].
    pub fn sample(&self, obs: &Tensor, seed: u64, steps: Option<usize>) -> (Tensor, Option<Tensor>) {
        let n = obs.size()[0];
        let dev = obs.device();
        let mut rng = Rng::new(seed);
        let count = (n * self.continuous * self.horizon) as usize;
        let noise: Vec<f32> = (0..count).map(|_| rng.normal() as f32).collect();
        let mut x = Tensor::from_slice(&noise).view([n, self.horizon, self.continuous]).to_device(dev).transpose(1, 2);
        let train = self.alphas_cumprod.len();
        let count = steps.unwrap_or(self.inference_steps).clamp(1, train);
        let ratio = (train / count).max(1);
        let times = ddim_timesteps(train, count);
        for &t in &times {
            let abar = self.alphas_cumprod[t];
            // The original sets the final alpha to one (`set_alpha_to_one`).
            let prev = t.checked_sub(ratio).map_or(1.0, |p| self.alphas_cumprod[p]);
            let k = Tensor::full([n], t as i64, (Kind::Int64, dev));
            let eps = self.unet.forward(&x, &k, obs);
            let x0 = ((&x - (1.0 - abar).sqrt() * &eps) / abar.sqrt()).clamp(-CLIP, CLIP);
            // The noise that clipped x0 implies, as diffusers' DDIM recomputes it.
            let eps = (&x - abar.sqrt() * &x0) / (1.0 - abar).sqrt();
            x = prev.sqrt() * x0 + (1.0 - prev).sqrt() * eps;
        }
        let logits = self.buttons.as_ref().map(|h| obs.apply(h).view([n, self.horizon, self.binary]));
        (x.transpose(1, 2), logits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_squared_cosine_schedule_falls_from_one_to_nearly_zero() {
        let a = alphas_cumprod(100);
        assert!(a[0] > 0.999 && a[0] < 1.0, "{}", a[0]);
        assert!(a.windows(2).all(|w| w[1] < w[0]));
        assert!(a[99] < 1e-3, "{}", a[99]);
        assert_eq!(ddim_timesteps(100, 10), vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
        assert_eq!(ddim_timesteps(100, 1), vec![0]);
    }

    #[test]
    fn the_unet_keeps_the_action_sequence_shape() {
        let _rng = crate::torch_rng();
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let s = DiffusionSettings { down_dims: vec![16, 32, 64], ..Default::default() };
        let head = DiffusionHead::new(&vs.root(), 12, 16, 6, 2, &s);
        let obs = Tensor::rand([3, 12], (Kind::Float, tch::Device::Cpu));
        let (x, logits) = head.sample(&obs, 1, Some(4));
        assert_eq!(x.size(), vec![3, 16, 6]);
        assert_eq!(logits.map(|l: Tensor| l.size()), Some(vec![3, 16, 2]));
        assert!(x.abs().max().double_value(&[]) <= CLIP + 1e-6);
    }
}
