//! How speed gains scale a success's time: `T(g) = c + sum_i w_i / g_i`, with `c, w_i >= 0`.
//!
//! A speed-scaling vector multiplies each axis's command, so the part of an episode an axis
//! carries takes its work over its gain, and the rest (waiting for the jaws, a detector's hold)
//! takes the same time at any speed. The failure-aware model's time ensemble learns only what
//! this leaves over, so where no trial has been it still knows that a faster axis takes less
//! time; an ensemble alone extrapolates nothing there, and a campaign that reached good settings
//! with one axis at its lower bound never tried that axis faster.
//!
//! Fitted by non-negative least squares on the relative error (`(T(g) - t) / t`, linear in the
//! weights), so a slow success does not outweigh many fast ones.

/// The fitted weights. An axis whose gain is not positive anywhere in the box carries no work.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkModel {
    /// Seconds a success takes at any speed.
    pub fixed_s: f64,
    /// Seconds each axis carries at gain 1.
    pub work_s: Vec<f64>,
}

/// Gains below this count as this (the features are `1 / g`).
const MIN_GAIN: f64 = 0.05;

fn features(gains: &[f64]) -> Vec<f64> {
    std::iter::once(1.0).chain(gains.iter().map(|g| 1.0 / g.max(MIN_GAIN))).collect()
}

impl WorkModel {
    /// Fits the weights to successes (`gains[j]` took `times[j]` seconds). `usable[i]` false
    /// keeps axis i's weight at 0.
    pub fn fit(gains: &[Vec<f64>], times: &[f64], usable: &[bool]) -> WorkModel {
        let d = usable.len();
        let rows: Vec<Vec<f64>> =
            gains.iter().zip(times).map(|(g, &t)| features(g).into_iter().map(|f| f / t.max(1e-3)).collect()).collect();
        let mut w = vec![0.0; d + 1];
        if rows.is_empty() {
            return WorkModel { fixed_s: 0.0, work_s: vec![0.0; d] };
        }
        // Start at the fixed time alone (the harmonic mean), then coordinate descent with each
        // weight projected on w >= 0; a small ridge keeps axes the data cannot tell apart equal.
        w[0] = rows.len() as f64 / rows.iter().map(|r| r[0]).sum::<f64>();
        let ridge = 1e-6 * rows.len() as f64;
        let norms: Vec<f64> = (0..=d).map(|k| rows.iter().map(|r| r[k] * r[k]).sum::<f64>() + ridge).collect();
        let mut resid: Vec<f64> = rows.iter().map(|r| dot(r, &w) - 1.0).collect();
        for _ in 0..500 {
            let mut moved = 0.0f64;
            for k in 0..=d {
                if k > 0 && !usable[k - 1] {
                    continue;
                }
                let g: f64 = rows.iter().zip(&resid).map(|(r, e)| r[k] * e).sum::<f64>() + ridge * w[k];
                let new = (w[k] - g / norms[k]).max(0.0);
                let delta = new - w[k];
                if delta != 0.0 {
                    for (e, r) in resid.iter_mut().zip(&rows) {
                        *e += delta * r[k];
                    }
                    w[k] = new;
                    moved = moved.max(delta.abs());
                }
            }
            if moved < 1e-9 {
                break;
            }
        }
        WorkModel { fixed_s: w[0], work_s: w[1..].to_vec() }
    }

    /// The time of a success at these gains, in seconds.
    pub fn time_s(&self, gains: &[f64]) -> f64 {
        self.fixed_s + self.work_s.iter().zip(gains).map(|(w, g)| w / g.max(MIN_GAIN)).sum::<f64>()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use aquabot_types::rng::Rng;

    #[test]
    fn recovers_the_work_of_each_axis_from_noisy_successes() {
        let (fixed, work) = (2.0, [8.0, 3.0, 0.0, 1.5]);
        let mut rng = Rng::new(3);
        let mut gains = Vec::new();
        let mut times = Vec::new();
        for _ in 0..80 {
            let g: Vec<f64> = (0..4).map(|_| rng.range(0.5, 3.0)).collect();
            let t = fixed + work.iter().zip(&g).map(|(w, g)| w / g).sum::<f64>();
            times.push(t * (0.05 * rng.normal()).exp());
            gains.push(g);
        }
        let m = WorkModel::fit(&gains, &times, &[true; 4]);
        assert!((m.work_s[0] - 8.0).abs() < 0.8, "{m:?}");
        assert!((m.work_s[1] - 3.0).abs() < 0.6, "{m:?}");
        assert!(m.work_s[2] < 0.4, "an axis that does no work gets none: {m:?}");
        assert!(m.work_s.iter().all(|w| *w >= 0.0) && m.fixed_s >= 0.0);
        let unusable = WorkModel::fit(&gains, &times, &[true, false, true, true]);
        assert_eq!(unusable.work_s[1], 0.0);
    }
}
