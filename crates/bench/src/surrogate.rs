//! `aquabot bench surrogate`: one full exploit step of each surrogate variant at 120 trials.

use aquabot_optim::failure_aware::{fit_and_choose, Attitude, Observation};
use aquabot_optim::surrogate::{fit_and_propose, Settings};
use aquabot_optim::synthetic::synthetic_value;
use aquabot_spec::experiment::{Surrogate, SurrogateVariant};
use aquabot_spec::{Axis, Parameter};
use aquabot_types::rng::Rng;

/// Median seconds of one full exploit step (fit + inverse optimisation) at `trials` trials.
pub fn step_s(variant: SurrogateVariant, trials: usize, repeats: usize) -> f64 {
    let space: Vec<Parameter> = Axis::PAPER.iter().map(|&name| Parameter { name, low: 0.5, high: 3.0 }).collect();
    let optimum = [1.8, 1.2, 2.4, 1.0, 1.5];
    let mut rng = Rng::new(42);
    let data: Vec<(Vec<f64>, f64)> = (0..trials)
        .map(|_| {
            let p: Vec<f64> = space.iter().map(|s| rng.range(s.low, s.high)).collect();
            let v = synthetic_value(&p, &optimum, 0.3, 60.0, &mut rng);
            (p, v)
        })
        .collect();
    let settings = Settings::resolve(&Surrogate { variant, ..Default::default() });
    let observations: Vec<Observation> =
        data.iter().map(|(p, v)| Observation { params: p.clone(), success: *v < 60.0, value: *v }).collect();
    let mut times: Vec<f64> = (0..repeats)
        .map(|k| {
            let mut r = Rng::new(k as u64);
            let t = std::time::Instant::now();
            if variant == SurrogateVariant::FailureAware {
                std::hint::black_box(fit_and_choose(&settings, &space, &observations, Attitude::Explore, &mut r));
            } else {
                std::hint::black_box(fit_and_propose(&settings, &space, &data, &mut r));
            }
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}

/// Median seconds of one step of each variant, in [`SurrogateVariant`]'s order.
pub fn measure(variants: &[SurrogateVariant], trials: usize, repeats: usize) -> Vec<(SurrogateVariant, f64)> {
    variants.iter().map(|&v| (v, step_s(v, trials, repeats))).collect()
}
