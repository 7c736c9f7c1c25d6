//! What the neural surrogates share: a variant's resolved settings, and training an ensemble of
//! MLPs on them. The epsilon-greedy optimiser ([`crate::surrogate`]) and the failure-aware
//! model's time ensemble ([`crate::failure_aware`]) both build on it.

use super::mlp::{AdamW, Loss, Mlp, Workspace};
use aquabot_spec::experiment::{Loss as SpecLoss, Surrogate, SurrogateVariant};
use aquabot_types::rng::Rng;

/// Fully resolved settings of one variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub variant: SurrogateVariant,
    pub layers: usize,
    pub hidden: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub loss: Loss,
    pub iterations: usize,
    /// Fixed batch, or (authors) max(8, N/5) when None.
    pub batch_size: Option<usize>,
    pub restarts: usize,
    pub ascent_steps: usize,
    pub ascent_lr: f64,
    pub ensemble: usize,
}

impl Settings {
    pub fn resolve(s: &Surrogate) -> Self {
        let (layers, hidden, lr, wd, loss, iters, batch, restarts, steps, alr, ens) = match s.variant {
            SurrogateVariant::Paper => (3, 512, 0.01, 0.1, Loss::Huber, 1000, Some(8), 32, 100, 0.02, 1),
            SurrogateVariant::AuthorsCode => (3, 512, 0.01, 0.1, Loss::L1, 200, None, 1, 50, 0.01, 1),
            SurrogateVariant::Aquabot => (3, 128, 0.01, 0.1, Loss::Huber, 400, Some(16), 24, 60, 0.05, 4),
            // The time model's settings; `restarts` anchors, `ascent_steps` candidates per anchor.
            SurrogateVariant::FailureAware => (3, 128, 0.01, 0.1, Loss::Huber, 400, Some(16), 8, 96, 0.0, 4),
        };
        let loss = match s.loss {
            Some(SpecLoss::Huber) => Loss::Huber,
            Some(SpecLoss::L1) => Loss::L1,
            Some(SpecLoss::Mse) => Loss::Mse,
            None => loss,
        };
        Settings {
            variant: s.variant,
            layers: s.layers.map_or(layers, |v| v as usize),
            hidden: s.hidden.map_or(hidden, |v| v as usize),
            lr: s.lr.unwrap_or(lr),
            weight_decay: s.weight_decay.unwrap_or(wd),
            loss,
            iterations: s.iterations.map_or(iters, |v| v as usize),
            batch_size: s.batch_size.map(|v| v as usize).or(batch),
            restarts: s.restarts.map_or(restarts, |v| v as usize),
            ascent_steps: s.ascent_steps.map_or(steps, |v| v as usize),
            ascent_lr: s.ascent_lr.unwrap_or(alr),
            ensemble: s.ensemble.map_or(ens, |v| v as usize).max(1),
        }
    }
}

/// Trains the ensemble's members on (xs, ys), two at a time on the machine's cores; returns them
/// and their mean loss over the last tenth of the iterations.
pub(crate) fn train_ensemble(
    settings: &Settings,
    d: usize,
    xs: &[Vec<f32>],
    ys: &[f32],
    rng: &mut Rng,
) -> (Vec<Mlp>, f64) {
    let n = xs.len();
    let batch = settings.batch_size.unwrap_or_else(|| (n / 5).max(8));
    let mut dims = vec![d];
    dims.extend(std::iter::repeat_n(settings.hidden, settings.layers.saturating_sub(1)));
    dims.push(1);
    let opt = AdamW::new(settings.lr, settings.weight_decay);
    let seeds: Vec<u64> = (0..settings.ensemble).map(|_| rng.next_u64()).collect();
    // The failure-aware variant bags its members (each on its own resample of the data), so their
    // spread also says how much a fit near the trials depends on which of them it saw.
    let bagged = settings.variant == SurrogateVariant::FailureAware;
    let train = |seed: u64| -> (Mlp, f64) {
        let mut r = Rng::new(seed);
        let mut m = Mlp::new(&dims, &mut r);
        let sample: Vec<usize> = if bagged { (0..n).map(|_| r.below(n)).collect() } else { (0..n).collect() };
        let mut ws = Workspace::default();
        let mut bx = vec![0f32; batch * d];
        let mut by = vec![0f32; batch];
        let mut tail = 0.0;
        let tail_len = (settings.iterations / 10).max(1);
        for it in 0..settings.iterations {
            for bi in 0..batch {
                let k = sample[r.below(n)];
                bx[bi * d..(bi + 1) * d].copy_from_slice(&xs[k]);
                by[bi] = ys[k];
            }
            let l = m.train_step(&bx, &by, batch, settings.loss, &opt, &mut ws);
            if it + tail_len >= settings.iterations {
                tail += l as f64;
            }
        }
        (m, tail / tail_len as f64)
    };
    let mut members: Vec<(Mlp, f64)> = Vec::with_capacity(seeds.len());
    if seeds.len() > 1 {
        std::thread::scope(|s| {
            let handles: Vec<_> = seeds
                .chunks(seeds.len().div_ceil(2))
                .map(|c| s.spawn(move || c.iter().map(|&sd| train(sd)).collect::<Vec<_>>()))
                .collect();
            for h in handles {
                members.extend(h.join().unwrap_or_default());
            }
        });
    } else {
        members.push(train(seeds[0]));
    }
    let train_loss = members.iter().map(|m| m.1).sum::<f64>() / members.len() as f64;
    (members.into_iter().map(|m| m.0).collect(), train_loss)
}
