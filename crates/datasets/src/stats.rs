//! `meta/stats.json`: per feature min, max, mean, std, count and the q01..q99 quantiles, as
//! LeRobot's normalisers read them (images per channel, in [0, 1], shaped [3][1][1]).

use serde_json::{json, Value};

/// The quantiles LeRobot 0.4 records.
const QUANTILES: [(&str, f64); 5] = [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)];

/// Every value of a numeric feature, one column per dimension.
pub(crate) struct Numeric {
    columns: Vec<Vec<f64>>,
    integer: bool,
}

impl Numeric {
    pub fn new(dim: usize, integer: bool) -> Self {
        Numeric { columns: vec![Vec::new(); dim], integer }
    }

    pub fn push(&mut self, row: &[f64]) {
        for (c, v) in self.columns.iter_mut().zip(row) {
            c.push(*v);
        }
    }

    pub fn to_json(&self) -> Value {
        let n = self.columns.first().map_or(0, Vec::len);
        let mut out = serde_json::Map::new();
        let per_dim = |f: &dyn Fn(&[f64]) -> f64| -> Vec<f64> { self.columns.iter().map(|c| f(c)).collect() };
        let min = per_dim(&|c| c.iter().copied().fold(f64::INFINITY, f64::min));
        let max = per_dim(&|c| c.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        if self.integer {
            out.insert("min".into(), json!(min.iter().map(|v| *v as i64).collect::<Vec<_>>()));
            out.insert("max".into(), json!(max.iter().map(|v| *v as i64).collect::<Vec<_>>()));
        } else {
            out.insert("min".into(), json!(min));
            out.insert("max".into(), json!(max));
        }
        let mean = per_dim(&|c| c.iter().sum::<f64>() / c.len().max(1) as f64);
        let std: Vec<f64> = self
            .columns
            .iter()
            .zip(&mean)
            .map(|(c, m)| (c.iter().map(|v| (v - m).powi(2)).sum::<f64>() / c.len().max(1) as f64).sqrt())
            .collect();
        out.insert("mean".into(), json!(mean));
        out.insert("std".into(), json!(std));
        out.insert("count".into(), json!([n]));
        let sorted: Vec<Vec<f64>> = self
            .columns
            .iter()
            .map(|c| {
                let mut s = c.clone();
                s.sort_by(f64::total_cmp);
                s
            })
            .collect();
        for (name, q) in QUANTILES {
            out.insert(name.into(), json!(sorted.iter().map(|s| quantile(s, q)).collect::<Vec<_>>()));
        }
        Value::Object(out)
    }
}

/// The `q` quantile of sorted values, linearly interpolated (numpy's default).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => 0.0,
        1 => sorted[0],
        n => {
            let x = q * (n - 1) as f64;
            let i = x.floor() as usize;
            let j = (i + 1).min(n - 1);
            sorted[i] + (sorted[j] - sorted[i]) * (x - i as f64)
        }
    }
}

/// Per-channel histograms of 8-bit RGB pixels over the frames sampled.
pub(crate) struct ImageStats {
    histogram: [[u64; 256]; 3],
    frames: usize,
}

impl ImageStats {
    pub fn new() -> Self {
        ImageStats { histogram: [[0; 256]; 3], frames: 0 }
    }

    /// Adds one decoded frame (interleaved RGB).
    pub fn push(&mut self, rgb: &[u8]) {
        for px in rgb.chunks_exact(3) {
            for (c, v) in px.iter().enumerate() {
                self.histogram[c][*v as usize] += 1;
            }
        }
        self.frames += 1;
    }

    pub fn to_json(&self) -> Value {
        let per_channel = |f: &dyn Fn(&[u64; 256]) -> f64| -> Value {
            Value::Array(self.histogram.iter().map(|h| json!([[f(h)]])).collect())
        };
        let total = |h: &[u64; 256]| h.iter().sum::<u64>().max(1) as f64;
        let mean =
            |h: &[u64; 256]| h.iter().enumerate().map(|(v, n)| v as f64 * *n as f64).sum::<f64>() / total(h) / 255.0;
        let level_quantile = |h: &[u64; 256], q: f64| {
            let want = q * total(h);
            let mut seen = 0.0;
            for (v, n) in h.iter().enumerate() {
                seen += *n as f64;
                if seen >= want && *n > 0 {
                    return v as f64 / 255.0;
                }
            }
            1.0
        };
        let mut out = serde_json::Map::new();
        out.insert("min".into(), per_channel(&|h| h.iter().position(|n| *n > 0).unwrap_or(0) as f64 / 255.0));
        out.insert("max".into(), per_channel(&|h| h.iter().rposition(|n| *n > 0).unwrap_or(0) as f64 / 255.0));
        out.insert("mean".into(), per_channel(&mean));
        out.insert(
            "std".into(),
            per_channel(&|h| {
                let m = mean(h);
                let var = h.iter().enumerate().map(|(v, n)| (v as f64 / 255.0 - m).powi(2) * *n as f64).sum::<f64>()
                    / total(h);
                var.sqrt()
            }),
        );
        out.insert("count".into(), json!([self.frames]));
        for (name, q) in QUANTILES {
            out.insert(name.into(), per_channel(&|h| level_quantile(h, q)));
        }
        Value::Object(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_as_numpy_does() {
        let s = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&s, 0.5), 3.0);
        assert!((quantile(&s, 0.1) - 1.4).abs() < 1e-12);
        assert_eq!(quantile(&s, 0.99).min(5.0), quantile(&s, 0.99));
    }

    #[test]
    fn image_statistics_are_per_channel_in_unit_range() {
        let mut st = ImageStats::new();
        // Two pixels: red channel 0 and 255, green 51 twice, blue 255 twice.
        st.push(&[0, 51, 255, 255, 51, 255]);
        let j = st.to_json();
        assert_eq!(j["min"][0][0][0], 0.0);
        assert_eq!(j["max"][0][0][0], 1.0);
        assert!((j["mean"][0][0][0].as_f64().unwrap() - 0.5).abs() < 1e-12);
        assert!((j["mean"][1][0][0].as_f64().unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(j["std"][2][0][0], 0.0);
        assert_eq!(j["count"][0], 1);
    }
}
