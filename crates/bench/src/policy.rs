//! `aquabot bench policy`: one BC inference step as the `bc` policy runs it on this CPU, for each
//! decoder at the CPU default and at the paper's size.

use aquabot_bc::bc::{BcConfig, BcNet, FeatureCache};
use aquabot_spec::task::{ActSettings, Decoder, DiffusionSettings};
use tch::{Device, Kind, Tensor};

/// Diffusion Policy's prediction horizon (the original: 16, of which 8 are executed).
pub const DIFFUSION_HORIZON: i64 = 16;
/// ACT's chunk: the original's 2 s (100 steps at 50 Hz) at our 10 Hz.
pub const ACT_CHUNK: i64 = 20;

/// `base` (the CPU default or the paper's trunk) with `decoder` at its size: the CPU default's
/// settings, or with `paper` the original's (facts.md: Diffusion Policy's image U-Net, ACT's
/// transformer).
pub fn with_decoder(base: BcConfig, decoder: Decoder, paper: bool) -> BcConfig {
    match decoder {
        Decoder::Mlp => BcConfig { decoder, ..base },
        Decoder::Diffusion => BcConfig {
            decoder,
            action_horizon: DIFFUSION_HORIZON,
            diffusion: if paper {
                DiffusionSettings { down_dims: vec![512, 1024, 2048], step_embed: 128, ..Default::default() }
            } else {
                DiffusionSettings::default()
            },
            ..base
        },
        Decoder::Act => BcConfig {
            decoder,
            action_horizon: ACT_CHUNK,
            act: if paper {
                ActSettings {
                    dim: 512,
                    heads: 8,
                    feedforward: 3200,
                    encoder_layers: 4,
                    decoder_layers: 7,
                    ..Default::default()
                }
            } else {
                ActSettings::default()
            },
            ..base
        },
    }
}

/// Median milliseconds of one inference step at `config` on the CPU (two cameras, the newest
/// frame of each encoded, the earlier ones from the cache), with fp32 or bf16 encoders; a
/// diffusion decoder samples in its default DDIM steps.
pub fn step_ms(config: BcConfig, steps: usize, bf16: bool) -> f64 {
    let mut net = BcNet::new(config.clone(), Device::Cpu);
    if bf16 {
        net.bf16_encoders();
    }
    let mut cache = FeatureCache::default();
    let img = Tensor::rand([1, 3, config.image, config.image], (Kind::Float, Device::Cpu));
    let frames: Vec<Tensor> = (0..config.cameras).map(|_| img.shallow_clone()).collect();
    for _ in 0..3 {
        let _ = net.step(&mut cache, &frames, None, 0, None);
    }
    let mut times: Vec<f64> = (0..steps as u64)
        .map(|k| {
            let t = std::time::Instant::now();
            let a = net.step(&mut cache, &frames, None, k, None);
            std::hint::black_box(a.double_value(&[0, 0, 0]));
            t.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}
