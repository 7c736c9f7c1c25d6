//! `aquabot bench train`: training throughput of the BC policy on this CPU, per decoder at the
//! CPU default, with the batch's making timed apart from forward, backward and update, and a
//! reference figure from the same run so that figures from different hours compare.

use aquabot_bc::bc::{BcConfig, Precision};
use aquabot_bc::bc_train::{time_steps, Dataset, StepTimes, TrainConfig};
use aquabot_spec::task::Decoder;
use tch::{Device, Kind, Tensor};

use crate::BenchError;

/// One decoder's figures (medians over the timed steps).
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainFigures {
    pub decoder: &'static str,
    /// The encoders' arithmetic (`fp32`, or `bf16` mixed precision).
    pub precision: &'static str,
    /// Whether each camera's encoder ran on a thread of its own (`aquabot_bc::cameras`).
    pub camera_threads: bool,
    pub action_horizon: i64,
    /// Samples (one per 10 Hz frame and its action chunk) per second of forward, backward and
    /// update; the batch's making not counted.
    pub samples_per_s: f64,
    /// Camera frames through the encoders per second (each frame once per clip).
    pub images_per_s: f64,
    /// Samples per second counting the batch's making too (what an epoch gets).
    pub samples_per_s_with_data: f64,
    pub step_ms: f64,
    pub data_ms: f64,
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// GFLOP/s of a 512 x 512 fp32 matrix product on this CPU through libtorch (median of 20): the
/// host's speed now, to read the other figures against.
pub fn reference_gflops() -> f64 {
    let a = Tensor::rand([512, 512], (Kind::Float, Device::Cpu));
    let b = Tensor::rand([512, 512], (Kind::Float, Device::Cpu));
    let _ = a.matmul(&b);
    let times: Vec<f64> = (0..20)
        .map(|_| {
            let t = std::time::Instant::now();
            std::hint::black_box(a.matmul(&b).double_value(&[0, 0]));
            t.elapsed().as_secs_f64()
        })
        .collect();
    2.0 * 512f64.powi(3) / median(&times) / 1e9
}

/// The figures of `decoder` at the CPU default (`base`: the grasping task's network), at `batch`
/// samples in clips of `window`, in each of `variants` (the encoders' precision, and whether
/// each camera's encoder runs on a thread of its own where that pays): `steps` timed steps
/// each, taken in four alternating rounds (each after two untimed steps), so that a change of the
/// host's speed falls on all of them alike.
pub fn throughput(
    base: &BcConfig,
    decoder: Decoder,
    variants: &[(Precision, bool)],
    batch: usize,
    window: usize,
    steps: usize,
) -> Result<Vec<TrainFigures>, BenchError> {
    let net = crate::policy::with_decoder(base.clone(), decoder, false);
    let ds = Dataset::synthetic(&net, 4, 120, 1);
    let cfg = |(precision, camera_threads): (Precision, bool)| TrainConfig {
        net: net.clone(),
        epochs: 1,
        batch,
        lr: 1e-3,
        validation: 0.25,
        seed: 1,
        max_steps_per_epoch: None,
        window,
        init: None,
        precision,
        camera_threads,
        ema: None,
    };
    const ROUNDS: usize = 4;
    let mut times: Vec<Option<StepTimes>> = variants.iter().map(|_| None).collect();
    for round in 0..ROUNDS {
        let n = steps / ROUNDS + usize::from(round < steps % ROUNDS);
        for (v, acc) in variants.iter().zip(&mut times) {
            let t = time_steps(&ds, &cfg(*v), 2, n.max(1)).map_err(|e| BenchError::Setup(e.to_string()))?;
            match acc {
                Some(a) => {
                    a.step_s.extend(t.step_s);
                    a.data_s.extend(t.data_s);
                }
                None => *acc = Some(t),
            }
        }
    }
    Ok(variants
        .iter()
        .zip(times.into_iter().flatten())
        .map(|((p, _), t)| {
            let (step, data) = (median(&t.step_s), median(&t.data_s));
            TrainFigures {
                decoder: decoder.name(),
                precision: p.name(),
                camera_threads: t.camera_threads,
                action_horizon: net.action_horizon,
                samples_per_s: t.samples as f64 / step,
                images_per_s: t.images as f64 / step,
                samples_per_s_with_data: t.samples as f64 / (step + data),
                step_ms: step * 1000.0,
                data_ms: data * 1000.0,
            }
        })
        .collect())
}
