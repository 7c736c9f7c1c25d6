//! The `classifier` policy kind: trash sorting's classify stage. It holds still with the object
//! in its jaws and decides its category from the front camera.

use std::path::Path;

use aquabot_bc::classifier::Classifier;
use aquabot_robot::{action, CameraId};
use aquabot_spec::task::Scene;

use aquabot_engine::core::policy::{ActionChunk, Needs, Observation, Policy, PolicyError};

/// Holds station with the jaws closed and averages the classifier's probabilities over `frames`
/// new front frames; then decides.
pub struct ClassifierPolicy {
    model: Classifier,
    frames: u32,
    seen: u32,
    last_captured_s: f64,
    sum: Vec<f64>,
    decision: Option<String>,
}

impl ClassifierPolicy {
    /// The policy for a checkpoint, whose every class must have a bin in `scene`.
    pub fn load(path: &Path, frames: u32, scene: &Scene) -> Result<Self, PolicyError> {
        let model = Classifier::load(path).map_err(|e| PolicyError::Load(e.to_string()))?;
        let bins: Vec<&str> = scene.zones.iter().filter_map(|z| z.category.as_deref()).collect();
        if let Some(c) = model.classes.iter().find(|c| !bins.contains(&c.as_str())) {
            return Err(PolicyError::Checkpoint {
                path: path.display().to_string(),
                message: format!("class `{c}` has no bin in the scene (bins: {bins:?})"),
            });
        }
        Ok(ClassifierPolicy::new(model, frames))
    }

    pub fn new(model: Classifier, frames: u32) -> Self {
        let n = model.classes.len();
        ClassifierPolicy {
            model,
            frames: frames.max(1),
            seen: 0,
            last_captured_s: f64::NAN,
            sum: vec![0.0; n],
            decision: None,
        }
    }
}

impl Policy for ClassifierPolicy {
    fn kind(&self) -> &'static str {
        "classifier"
    }
    fn needs(&self) -> Needs {
        Needs { cameras: vec![CameraId::Front], privileged: false }
    }
    fn start(&mut self, _seed: u64) {
        self.seen = 0;
        self.last_captured_s = f64::NAN;
        self.sum.iter_mut().for_each(|s| *s = 0.0);
        self.decision = None;
    }
    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut a = [0.0; action::DIM];
        a[action::CLOSE] = 1.0;
        if self.decision.is_none() {
            if let Some(f) = obs.frames.iter().find(|f| f.camera == CameraId::Front) {
                if f.captured_s != self.last_captured_s {
                    self.last_captured_s = f.captured_s;
                    for (s, p) in self.sum.iter_mut().zip(self.model.probabilities(&f.rgb, f.width, f.height)) {
                        *s += p;
                    }
                    self.seen += 1;
                    if self.seen >= self.frames {
                        let best = self.sum.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i);
                        self.decision = best.map(|i| self.model.classes[i].clone());
                    }
                }
            }
        }
        vec![a]
    }
    fn decision(&self) -> Option<String> {
        self.decision.clone()
    }
}
