//! Figures and tables from the store alone. It reads trials; it never writes to the store.

use std::path::Path;

use plotters::prelude::*;

use crate::store::{TrialRecord, TrialState};

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("plot {path}: {message}")]
    Plot { path: String, message: String },
}

/// A horizontal reference line: label, mean, std.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    pub label: String,
    pub mean: f64,
    pub std: f64,
}

/// Mean and population std of `x`.
pub fn mean_std(x: &[f64]) -> Option<(f64, f64)> {
    if x.is_empty() {
        return None;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    Some((m, (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()))
}

/// The paper's Fig. 5: completion value per episode, the mean and std over a moving window of
/// `window` episodes, and reference lines (base speed, the human operator). PNG or SVG by the
/// extension of `out`.
pub fn learning_curve(
    title: &str,
    trials: &[TrialRecord],
    window: usize,
    refs: &[Reference],
    out: &Path,
) -> Result<(), ReportError> {
    let err = |e: String| ReportError::Plot { path: out.display().to_string(), message: e };
    let points: Vec<(f64, f64, bool)> = trials
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| t.value.map(|v| (t.number as f64, v, t.mode.as_deref() == Some("exploit"))))
        .collect();
    if points.is_empty() {
        return Err(err("no COMPLETE trials to plot".into()));
    }
    let values: Vec<f64> = points.iter().map(|p| p.1).collect();
    let band: Vec<(f64, f64, f64)> = (window.min(points.len())..=points.len())
        .filter_map(|end| {
            let w = &values[end.saturating_sub(window)..end];
            mean_std(w).map(|(m, s)| (points[end - 1].0, m, s))
        })
        .collect();
    let x_max = points.last().map_or(1.0, |p| p.0 + 1.0);
    let y_max =
        values.iter().cloned().fold(0.0f64, f64::max).max(refs.iter().map(|r| r.mean + r.std).fold(0.0, f64::max))
            * 1.05;
    let is_svg = out.extension().is_some_and(|e| e == "svg");
    let c = Curve { title, points: &points, band: &band, refs, window, x_max, y_max };
    let result = if is_svg {
        draw_curve(SVGBackend::new(out, (960, 600)).into_drawing_area(), &c)
    } else {
        draw_curve(BitMapBackend::new(out, (960, 600)).into_drawing_area(), &c)
    };
    result.map_err(|e| err(e.to_string()))
}

struct Curve<'a> {
    title: &'a str,
    points: &'a [(f64, f64, bool)],
    band: &'a [(f64, f64, f64)],
    refs: &'a [Reference],
    window: usize,
    x_max: f64,
    y_max: f64,
}

fn draw_curve<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    c: &Curve,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..c.x_max, 0f64..c.y_max)?;
    chart.configure_mesh().x_desc("episode").y_desc("completion time (s)").draw()?;
    let blue = RGBColor(31, 119, 180);
    chart.draw_series(AreaSeries::new(c.band.iter().map(|b| (b.0, b.1 + b.2)), 0.0, blue.mix(0.0)))?;
    chart.draw_series(std::iter::once(Polygon::new(
        c.band
            .iter()
            .map(|b| (b.0, b.1 + b.2))
            .chain(c.band.iter().rev().map(|b| (b.0, (b.1 - b.2).max(0.0))))
            .collect::<Vec<_>>(),
        blue.mix(0.2),
    )))?;
    chart
        .draw_series(LineSeries::new(c.band.iter().map(|b| (b.0, b.1)), blue.stroke_width(2)))?
        .label(format!("self-learning, mean +- std over {} episodes", c.window))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2)));
    chart.draw_series(
        c.points
            .iter()
            .map(|p| Circle::new((p.0, p.1), 3, if p.2 { blue.filled() } else { RGBColor(150, 150, 150).filled() })),
    )?;
    let colors = [RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];
    for (r, color) in c.refs.iter().zip(colors.iter().cycle()) {
        let color = *color;
        chart
            .draw_series(LineSeries::new([(0.0, r.mean), (c.x_max, r.mean)], color.stroke_width(2)))?
            .label(format!("{}: {:.2} +- {:.2} s", r.label, r.mean, r.std))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}
