//! The `bc` policy kind: a trained [`BcNet`] acting at 10 Hz on the top and front cameras (and
//! the proprioception its checkpoint was trained with), with the observation horizon served
//! from a feature cache (each frame is encoded once). Frames of
//! another size than the network's input (a real camera's) are resized. A diffusion decoder
//! draws its noise from the episode's seed and the step's number; ACT's chunks can be
//! temporally ensembled.

use std::collections::VecDeque;
use std::path::Path;

use aquabot_bc::bc::{image_input, prefers_bf16, BcNet, FeatureCache};
use aquabot_engine::core::policy::{ActionChunk, Needs, Observation, Policy, PolicyError};
use aquabot_robot::{action, CameraId};

pub struct BcPolicy {
    net: BcNet,
    cache: FeatureCache,
    cameras: Vec<CameraId>,
    action_horizon: usize,
    control_hz: f64,
    diffusion_steps: Option<usize>,
    /// Temporal ensembling's k and the chunks predicted so far (the step each began at).
    ensemble: Option<(f64, VecDeque<(u64, ActionChunk)>)>,
    seed: u64,
    steps: u64,
}

/// How a `bc` policy runs its checkpoint (the policy spec's settings).
#[derive(Clone, Copy, Debug)]
pub struct Inference {
    pub action_horizon: u32,
    pub control_hz: f64,
    pub diffusion_steps: Option<u32>,
    pub temporal_ensemble: Option<f64>,
}

impl BcPolicy {
    pub fn load(checkpoint: &Path, how: Inference) -> Result<Self, PolicyError> {
        let mut net = BcNet::load(checkpoint, BcNet::default_device()).map_err(|e| PolicyError::Load(e.to_string()))?;
        // Wide encoders run in bf16 where the CPU computes it natively (AMX, AVX-512 BF16).
        if net.vs.device() == tch::Device::Cpu && prefers_bf16(&net.config) {
            net.bf16_encoders();
        }
        // The model's camera order is the dataset's: top, then front.
        let cameras = [CameraId::Top, CameraId::Front].into_iter().take(net.config.cameras as usize).collect();
        let trained = net.config.action_horizon as usize;
        Ok(BcPolicy {
            net,
            cache: FeatureCache::default(),
            cameras,
            action_horizon: (how.action_horizon as usize).clamp(1, trained.max(1)),
            control_hz: how.control_hz,
            diffusion_steps: how.diffusion_steps.map(|n| n as usize),
            ensemble: how.temporal_ensemble.map(|k| (k, VecDeque::new())),
            seed: 0,
            steps: 0,
        })
    }
}

/// The action for `step` from every stored chunk that covers it, weighted exp(-k i) with i = 0
/// the oldest chunk (ACT's temporal ensembling); buttons are pressed when their weighted mean
/// exceeds one half.
fn ensembled(chunks: &VecDeque<(u64, ActionChunk)>, step: u64, k: f64, binary: &[i64]) -> [f64; action::DIM] {
    let mut sum = [0.0; action::DIM];
    let mut total = 0.0;
    let covering = chunks.iter().filter_map(|(start, c)| c.get(step.checked_sub(*start)? as usize));
    for (i, a) in covering.enumerate() {
        let w = (-k * i as f64).exp();
        total += w;
        for (s, x) in sum.iter_mut().zip(a) {
            *s += w * x;
        }
    }
    let mut out = sum.map(|s| s / total.max(f64::MIN_POSITIVE));
    for &b in binary {
        if let Some(x) = out.get_mut(b as usize) {
            *x = if *x > 0.5 { 1.0 } else { 0.0 };
        }
    }
    out
}

impl Policy for BcPolicy {
    fn kind(&self) -> &'static str {
        "bc"
    }
    fn needs(&self) -> Needs {
        Needs { cameras: self.cameras.clone(), privileged: false }
    }
    fn control_hz(&self) -> f64 {
        self.control_hz
    }
    fn start(&mut self, seed: u64) {
        self.cache.clear();
        self.seed = seed;
        self.steps = 0;
        if let Some((_, chunks)) = &mut self.ensemble {
            chunks.clear();
        }
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let size = self.net.config.image;
        let mut newest = Vec::with_capacity(self.cameras.len());
        for cam in &self.cameras {
            let Some(f) = obs.frames.iter().find(|f| f.camera == *cam) else { return vec![[0.0; action::DIM]] };
            let t = image_input(&f.rgb, f.width as i64, f.height as i64, size);
            newest.push(t.to_device(self.net.vs.device()));
        }
        let signals = &self.net.config.proprio;
        let reading = (!signals.is_empty()).then(|| {
            let p = &obs.proprio;
            let values: Vec<f32> = signals
                .iter()
                .map(|k| k.read(p.gripper_opening, p.gripper_rate, p.rpy_rad, p.depth_m) as f32)
                .collect();
            tch::Tensor::from_slice(&values).to_device(self.net.vs.device())
        });
        let noise = aquabot_types::rng::mix64(self.seed ^ self.steps.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let out = self
            .net
            .step(&mut self.cache, &newest, reading.as_ref(), noise, self.diffusion_steps)
            .to_device(tch::Device::Cpu);
        let flat: Vec<f32> = Vec::<f32>::try_from(out.flatten(0, -1)).unwrap_or_default();
        let chunk: ActionChunk = flat
            .chunks(action::DIM)
            .map(|c| std::array::from_fn(|i| c.get(i).copied().unwrap_or(0.0) as f64))
            .collect();
        let step = self.steps;
        match &mut self.ensemble {
            Some((k, chunks)) => {
                // Queried every step; chunks that end before this step are dropped.
                chunks.push_back((step, chunk));
                chunks.retain(|(start, c)| start + c.len() as u64 > step);
                self.steps += 1;
                vec![ensembled(chunks, step, *k, &self.net.config.binary)]
            }
            None => {
                let executed: ActionChunk = chunk.into_iter().take(self.action_horizon).collect();
                self.steps += executed.len() as u64;
                executed
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporal_ensembling_weights_the_oldest_chunk_most_and_presses_buttons_by_majority() {
        let a = |x: f64, close: f64| {
            let mut v = [0.0; action::DIM];
            v[0] = x;
            v[7] = close;
            v
        };
        let mut chunks = VecDeque::new();
        chunks.push_back((0, vec![a(1.0, 1.0), a(1.0, 1.0), a(1.0, 1.0)]));
        chunks.push_back((1, vec![a(3.0, 0.0), a(3.0, 0.0), a(3.0, 0.0)]));
        // Step 0: only the first chunk covers it.
        assert_eq!(ensembled(&chunks, 0, 0.01, &[6, 7])[0], 1.0);
        // Step 1: weights 1 and exp(-k).
        let k: f64 = 0.5;
        let w = (-k).exp();
        let got = ensembled(&chunks, 1, k, &[6, 7]);
        assert!((got[0] - (1.0 + 3.0 * w) / (1.0 + w)).abs() < 1e-12, "{}", got[0]);
        assert_eq!(got[7], 1.0, "the older chunk's press outweighs the newer's release");
        // k = 0: a plain mean, and a tie is not a press.
        assert_eq!(ensembled(&chunks, 1, 0.0, &[6, 7])[7], 0.0);
        assert_eq!(ensembled(&chunks, 1, 0.0, &[6, 7])[0], 2.0);
    }
}
