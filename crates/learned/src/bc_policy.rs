//! The `bc` policy kind: a trained [`BcNet`] acting at 10 Hz on the top and front cameras (and
//! the proprioception its checkpoint was trained with), with the observation horizon served
//! from a feature cache (each frame is encoded once). Frames of
//! another size than the network's input (a real camera's) are resized.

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
    last_captured: Vec<f64>,
}

impl BcPolicy {
    pub fn load(checkpoint: &Path, action_horizon: u32, control_hz: f64) -> Result<Self, PolicyError> {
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
            action_horizon: (action_horizon as usize).clamp(1, trained.max(1)),
            control_hz,
            last_captured: Vec::new(),
        })
    }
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
    fn start(&mut self, _seed: u64) {
        self.cache.clear();
        self.last_captured.clear();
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
        let out = self.net.step(&mut self.cache, &newest, reading.as_ref()).to_device(tch::Device::Cpu);
        let flat: Vec<f32> = Vec::<f32>::try_from(out.flatten(0, -1)).unwrap_or_default();
        flat.chunks(action::DIM)
            .take(self.action_horizon)
            .map(|c| std::array::from_fn(|i| c.get(i).copied().unwrap_or(0.0) as f64))
            .collect()
    }
}
