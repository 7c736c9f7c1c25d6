//! The gripper's opening read from the front camera, for robots that report no jaw position (the
//! authors' robot among them: their code estimates the opening from the main camera's image).
//!
//! The jaws are fixed to the body, so they sit at the same place in every front image; only how
//! far apart they are changes. A [`JawGauge`] scans a few image rows near the jaw tips outward
//! from the image's centre column to the first jaw pixel on each side (a jaw pixel is dark and
//! colourless: every channel at most `max_value`, channels within `max_chroma` of each other),
//! takes the gap between the two, and maps the median gap over its rows linearly to the opening
//! (0 closed .. 1 open). Rows, gain and offset come from calibration: front images at known
//! openings (on the simulator, rendered; on a robot, the jaws commanded fully open, fully closed
//! and in between). The rows are the topmost where the gap is linear in the opening: near the
//! tips a held object hides the least of the jaws, so what is read is the jaws' gap, not the
//! object's.
//!
//! Known limit: something dark and grey between the jaw tips (a dark rock in front of an open
//! gripper) reads as a jaw, so the gauge reports the gripper more closed than it is.

use std::path::Path;

use opencv::core::{FileStorage, Mat};
use opencv::prelude::*;
use serde::Serialize;

use super::PerceptionError;
use aquabot_robot::Frame;

/// Reads the jaw opening from a front-camera frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JawGauge {
    /// A jaw pixel: every channel <= max_value, max - min channel <= max_chroma (0..255).
    pub max_value: u8,
    pub max_chroma: u8,
    /// The rows read, as fractions of the image height (resolution-independent).
    pub rows: Vec<f64>,
    /// opening = offset + gain * gap, the gap as a fraction of the image width.
    pub gain: f64,
    pub offset: f64,
    /// RMS error of the fit on the calibration images, in opening units.
    pub rms: f64,
}

/// Jaw-pixel thresholds that suit the simulator's dark grey jaws and most black grippers.
pub const DEFAULT_MAX_VALUE: u8 = 110;
pub const DEFAULT_MAX_CHROMA: u8 = 25;

/// A row is used when a line fits its gap to the opening within this RMS (opening units).
pub const ROW_FIT_RMS: f64 = 0.03;

fn is_jaw(px: &[u8], max_value: u8, max_chroma: u8) -> bool {
    let (lo, hi) = (px.iter().min().copied().unwrap_or(0), px.iter().max().copied().unwrap_or(255));
    hi <= max_value && hi - lo <= max_chroma
}

/// The gap between the jaws on row `r` of `frame` as a fraction of its width: 0 when they meet
/// at the centre, `None` when a jaw is not on the row.
fn row_gap(frame: &Frame, r: usize, max_value: u8, max_chroma: u8) -> Option<f64> {
    let w = frame.width;
    let row = &frame.rgb[r * w * 3..(r + 1) * w * 3];
    let jaw = |c: usize| is_jaw(&row[c * 3..c * 3 + 3], max_value, max_chroma);
    let c = w / 2;
    if jaw(c) || jaw(c - 1) {
        return Some(0.0);
    }
    let left = (0..c).rev().find(|&x| jaw(x))?;
    let right = (c..w).find(|&x| jaw(x))?;
    Some((right - left - 1) as f64 / w as f64)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// Least squares y = a + b x; (a, b, rms).
fn line_fit(xy: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let n = xy.len() as f64;
    let (mx, my) = (xy.iter().map(|p| p.0).sum::<f64>() / n, xy.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx < 1e-12 {
        return None;
    }
    let b = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx;
    let a = my - b * mx;
    let rms = (xy.iter().map(|p| (a + b * p.0 - p.1).powi(2)).sum::<f64>() / n).sqrt();
    Some((a, b, rms))
}

impl aquabot_types::JawReader for JawGauge {
    fn opening(&self, frame: &Frame) -> Option<f64> {
        JawGauge::opening(self, frame)
    }
}

impl JawGauge {
    /// The median gap over the gauge's rows (fraction of the width), if any row shows both jaws.
    pub fn gap(&self, frame: &Frame) -> Option<f64> {
        let gaps = self
            .rows
            .iter()
            .map(|f| ((f * frame.height as f64) as usize).min(frame.height.saturating_sub(1)))
            .filter_map(|r| row_gap(frame, r, self.max_value, self.max_chroma))
            .collect();
        median(gaps)
    }

    /// The opening (0 closed .. 1 open) the frame shows.
    pub fn opening(&self, frame: &Frame) -> Option<f64> {
        self.gap(frame).map(|g| (self.offset + self.gain * g).clamp(0.0, 1.0))
    }

    /// Fits a gauge to front images at known openings (at least 3, spanning at least half the
    /// stroke). Uses the `rows` rows whose gap is most linear in the opening.
    pub fn calibrate(samples: &[(&Frame, f64)], max_value: u8, max_chroma: u8) -> Result<JawGauge, PerceptionError> {
        let bad = |m: String| PerceptionError::Io(format!("jaw gauge: {m}"));
        if samples.len() < 3 {
            return Err(bad(format!("needs at least 3 images at known openings, got {}", samples.len())));
        }
        let (lo, hi) = samples.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| (a.min(s.1), b.max(s.1)));
        if hi - lo < 0.5 {
            return Err(bad(format!("the openings span {lo:.2}..{hi:.2}: include the jaws open and closed")));
        }
        let (w, h) = (samples[0].0.width, samples[0].0.height);
        if samples.iter().any(|s| (s.0.width, s.0.height) != (w, h)) {
            return Err(bad("the images differ in size".into()));
        }
        // Rows where both jaws are found at every opening and the gap is linear in the opening
        // (within ROW_FIT_RMS); of those the topmost, nearest the tips, where a held object
        // hides the least of the jaws.
        let rows: Vec<f64> = (0..h)
            .filter(|&r| {
                let xy: Option<Vec<(f64, f64)>> =
                    samples.iter().map(|(f, o)| row_gap(f, r, max_value, max_chroma).map(|g| (g, *o))).collect();
                xy.and_then(|xy| line_fit(&xy)).is_some_and(|(_, b, rms)| b > 0.0 && rms <= ROW_FIT_RMS)
            })
            .take(5)
            .map(|r| (r as f64 + 0.5) / h as f64)
            .collect();
        if rows.is_empty() {
            return Err(bad("no image row shows both jaws at every opening: is this the front camera?".into()));
        }
        let mut gauge = JawGauge { max_value, max_chroma, rows, gain: 1.0, offset: 0.0, rms: 0.0 };
        let xy: Vec<(f64, f64)> = samples.iter().filter_map(|(f, o)| gauge.gap(f).map(|g| (g, *o))).collect();
        let (a, b, rms) = line_fit(&xy).ok_or_else(|| bad("the gap does not change with the opening".into()))?;
        (gauge.offset, gauge.gain, gauge.rms) = (a, b, rms);
        Ok(gauge)
    }

    /// Writes the gauge as OpenCV YAML (atomically).
    pub fn save(&self, path: &Path) -> Result<(), PerceptionError> {
        let tmp = path.with_extension("yaml.tmp");
        let mut fs = FileStorage::new(&tmp, opencv::core::FileStorage_Mode::WRITE as i32, "")?;
        if !fs.is_opened()? {
            return Err(PerceptionError::Io(format!("{}: cannot write", tmp.display())));
        }
        fs.write_i32("max_value", self.max_value as i32)?;
        fs.write_i32("max_chroma", self.max_chroma as i32)?;
        fs.write_mat("rows", &Mat::from_slice(&self.rows)?)?;
        fs.write_f64("gain", self.gain)?;
        fs.write_f64("offset", self.offset)?;
        fs.write_f64("rms", self.rms)?;
        fs.release()?;
        std::fs::rename(&tmp, path).map_err(|e| PerceptionError::Io(format!("{}: {e}", path.display())))
    }

    /// Reads a gauge written by [`JawGauge::save`].
    pub fn load(path: &Path) -> Result<JawGauge, PerceptionError> {
        let bad = |m: &str| PerceptionError::Io(format!("{}: {m}", path.display()));
        if !path.is_file() {
            return Err(bad("no such file"));
        }
        let fs = FileStorage::new(path, opencv::core::FileStorage_Mode::READ as i32, "")?;
        if !fs.is_opened()? || fs.get("gain")?.empty()? {
            return Err(bad("not a jaw gauge (run `aquabot calibrate jaws`)"));
        }
        let byte = |k: &str| -> Result<u8, PerceptionError> {
            let v = fs.get(k)?.to_i32()?;
            u8::try_from(v).map_err(|_| bad(&format!("`{k}` must be 0..255, got {v}")))
        };
        let mut rows_mat = Mat::default();
        fs.get("rows")?.mat()?.convert_to_def(&mut rows_mat, opencv::core::CV_64F)?;
        let rows = rows_mat.data_typed::<f64>()?.to_vec();
        if rows.is_empty() || rows.iter().any(|r| !(0.0..1.0).contains(r)) {
            return Err(bad("`rows` must be fractions of the image height in [0, 1)"));
        }
        Ok(JawGauge {
            max_value: byte("max_value")?,
            max_chroma: byte("max_chroma")?,
            rows,
            gain: fs.get("gain")?.to_f64()?,
            offset: fs.get("offset")?.to_f64()?,
            rms: fs.get("rms")?.to_f64()?,
        })
    }

    /// A gauge fitted to front-camera frames of the jaws alone at known openings with the default
    /// thresholds (what a robot factory's `jaw_calibration_frames` gives: the simulator's own).
    pub fn from_frames(frames: &[(Frame, f64)]) -> Result<JawGauge, PerceptionError> {
        let samples: Vec<(&Frame, f64)> = frames.iter().map(|(f, o)| (f, *o)).collect();
        JawGauge::calibrate(&samples, DEFAULT_MAX_VALUE, DEFAULT_MAX_CHROMA)
    }
}
