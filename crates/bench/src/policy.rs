//! `aquabot bench policy`: one BC inference step as the `bc` policy runs it on this CPU.

use aquabot_bc::bc::{BcConfig, BcNet, FeatureCache};
use tch::{Device, Kind, Tensor};

/// Median milliseconds of one inference step at `config` on the CPU (two cameras, the newest
/// frame of each encoded, the earlier ones from the cache), with fp32 or bf16 encoders.
pub fn step_ms(config: BcConfig, steps: usize, bf16: bool) -> f64 {
    let mut net = BcNet::new(config.clone(), Device::Cpu);
    if bf16 {
        net.bf16_encoders();
    }
    let mut cache = FeatureCache::default();
    let img = Tensor::rand([1, 3, config.image, config.image], (Kind::Float, Device::Cpu));
    let frames: Vec<Tensor> = (0..config.cameras).map(|_| img.shallow_clone()).collect();
    for _ in 0..3 {
        let _ = net.step(&mut cache, &frames, None);
    }
    let mut times: Vec<f64> = (0..steps)
        .map(|_| {
            let t = std::time::Instant::now();
            let a = net.step(&mut cache, &frames, None);
            std::hint::black_box(a.double_value(&[0, 0, 0]));
            t.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}
