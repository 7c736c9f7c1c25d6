//! The paper's figures with plotters: Fig. 5 (a self-learning study's learning curve) and
//! Fig. 6 (a sweep's efficiency vs motor speed), each as PNG or SVG by the file's extension, at
//! [`FIGURE_SIZE`].

use std::path::Path;

use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;

use super::data::{Report, StudyData, SweepPoint};
use super::tables::{role, Role};
use super::{mean_std, ReportError};
use aquabot_store::{TrialRecord, TrialState};

/// Width and height of every figure: pixels of the PNG, user units of the SVG.
pub const FIGURE_SIZE: (u32, u32) = (960, 600);

/// A horizontal reference line: label, mean, std.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    pub label: String,
    pub mean: f64,
    pub std: f64,
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Something drawn on any plotters backend, inside the frame every figure shares.
trait Figure {
    fn title(&self) -> &str;
    /// Draws on the chart builder `render` set up (white page, caption, margins, label areas).
    fn draw<DB: DrawingBackend>(&self, chart: &mut ChartBuilder<'_, '_, DB>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

/// Draws `fig` to `out`: SVG if its extension is `svg`, else PNG.
fn render(fig: &impl Figure, out: &Path) -> Result<(), ReportError> {
    fn on<DB: DrawingBackend>(fig: &impl Figure, root: DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root);
        chart.caption(fig.title(), ("sans-serif", 22)).margin(12).x_label_area_size(40).y_label_area_size(55);
        fig.draw(&mut chart)?;
        root.present()?;
        Ok(())
    }
    let result = if out.extension().is_some_and(|e| e == "svg") {
        on(fig, SVGBackend::new(out, FIGURE_SIZE).into_drawing_area())
    } else {
        on(fig, BitMapBackend::new(out, FIGURE_SIZE).into_drawing_area())
    };
    result.map_err(|e| ReportError::Plot { path: out.display().to_string(), message: e.to_string() })
}

/// The legend, top right.
fn legend<'a, DB, CT>(chart: &mut ChartContext<'a, DB, CT>) -> DrawResult
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn plot_error(out: &Path, message: &str) -> ReportError {
    ReportError::Plot { path: out.display().to_string(), message: message.into() }
}

const BLUE: RGBColor = RGBColor(31, 119, 180);
const REF_COLORS: [RGBColor; 5] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The reference lines of a self-learning study's curve: every `evaluate` study with a single
/// setting (no variants) on the same task, over its COMPLETE trials at the task's base speed
/// (every gain equal to `speed.base`), labelled by study name and policy kind. They are taken
/// from the whole store, whatever studies a report selects.
pub fn references(report: &Report, study: &StudyData) -> Vec<Reference> {
    let Some(task) = study.task_name() else { return Vec::new() };
    let mut out = Vec::new();
    for s in &report.studies {
        if s.kind != "evaluate" || s.task_name() != Some(task) || role(s) == Role::ActionHorizon {
            continue;
        }
        let arms = s.arms();
        let (Some(base), [arm]) = (s.base_speed(), arms.as_slice()) else { continue };
        let at_base: Vec<_> =
            arm.trials.iter().copied().filter(|t| t.record.params.values().all(|v| *v == base)).collect();
        if let Some((mean, std)) = mean_std(&complete_values(&at_base)) {
            let policy = StudyData::policies(arm);
            out.push(Reference { label: format!("{} ({policy}), base speed", s.name), mean, std });
        }
    }
    out
}

/// The finite values of the COMPLETE trials among `trials` (failures at their failure value).
fn complete_values(trials: &[&super::data::Trial]) -> Vec<f64> {
    trials
        .iter()
        .filter(|t| t.record.state == TrialState::Complete)
        .filter_map(|t| t.record.value)
        .filter(|v| v.is_finite())
        .collect()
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
    let points: Vec<(f64, f64, bool)> = trials
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| t.value.map(|v| (t.number as f64, v, t.mode.as_deref() == Some("exploit"))))
        .filter(|p| p.1.is_finite())
        .collect();
    if points.is_empty() {
        return Err(plot_error(out, "no COMPLETE trials to plot"));
    }
    let window = window.max(1);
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
    render(&Curve { title, points: &points, band: &band, refs, window, x_max, y_max: y_max.max(1.0) }, out)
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

impl Figure for Curve<'_> {
    fn title(&self) -> &str {
        self.title
    }

    fn draw<DB: DrawingBackend>(&self, chart: &mut ChartBuilder<'_, '_, DB>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let c = self;
        let mut chart = chart.build_cartesian_2d(0f64..c.x_max, 0f64..c.y_max)?;
        chart.configure_mesh().x_desc("episode").y_desc("completion time (s)").draw()?;
        chart.draw_series(std::iter::once(Polygon::new(
            c.band
                .iter()
                .map(|b| (b.0, b.1 + b.2))
                .chain(c.band.iter().rev().map(|b| (b.0, (b.1 - b.2).max(0.0))))
                .collect::<Vec<_>>(),
            BLUE.mix(0.2),
        )))?;
        chart
            .draw_series(LineSeries::new(c.band.iter().map(|b| (b.0, b.1)), BLUE.stroke_width(2)))?
            .label(format!("self-learning, mean +- std over {} episodes", c.window))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart.draw_series(
            c.points.iter().map(|p| {
                Circle::new((p.0, p.1), 3, if p.2 { BLUE.filled() } else { RGBColor(150, 150, 150).filled() })
            }),
        )?;
        for (r, color) in c.refs.iter().zip(REF_COLORS.iter().cycle()) {
            let color = *color;
            chart
                .draw_series(LineSeries::new([(0.0, r.mean), (c.x_max, r.mean)], color.stroke_width(2)))?
                .label(format!("{}: {:.2} +- {:.2} s", r.label, r.mean, r.std))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
        legend(&mut chart)
    }
}

/// The paper's Fig. 6: mean completion time of the successes (std as error bars) against the
/// gain every speed dimension took, and the success rate on a second axis. Needs a tied grid
/// (one gain per point); PNG or SVG by the extension of `out`.
pub fn efficiency_vs_speed(title: &str, points: &[SweepPoint], out: &Path) -> Result<(), ReportError> {
    let points: Vec<&SweepPoint> = points.iter().filter(|p| p.gain.is_some() && p.stats.n > 0).collect();
    let gains: Vec<f64> = points.iter().filter_map(|p| p.gain).collect();
    let (Some(lo), Some(hi)) = (gains.iter().copied().reduce(f64::min), gains.iter().copied().reduce(f64::max)) else {
        return Err(plot_error(out, "no grid point with one gain and COMPLETE trials (Fig. 6 needs a tied grid)"));
    };
    let pad = if hi > lo { 0.08 * (hi - lo) } else { 0.5 };
    // Headroom above both series for the legend.
    let y_max = points.iter().filter_map(|p| p.stats.time_s.map(|(m, s)| m + s)).fold(0.0f64, f64::max) * 1.25;
    render(&Efficiency { title, points: &points, x: (lo - pad, hi + pad), y_max: y_max.max(1.0) }, out)
}

struct Efficiency<'a> {
    title: &'a str,
    points: &'a [&'a SweepPoint],
    x: (f64, f64),
    y_max: f64,
}

impl Figure for Efficiency<'_> {
    fn title(&self) -> &str {
        self.title
    }

    fn draw<DB: DrawingBackend>(&self, chart: &mut ChartBuilder<'_, '_, DB>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let e = self;
        let mut chart = chart
            .right_y_label_area_size(55)
            .build_cartesian_2d(e.x.0..e.x.1, 0f64..e.y_max)?
            .set_secondary_coord(e.x.0..e.x.1, 0f64..125f64);
        chart
            .configure_mesh()
            .x_desc("speed gain (every dimension)")
            .y_desc("completion time of successes (s)")
            .draw()?;
        chart.configure_secondary_axes().y_desc("success rate (%)").draw()?;
        let timed: Vec<(f64, f64, f64)> =
            e.points.iter().filter_map(|p| Some((p.gain?, p.stats.time_s?.0, p.stats.time_s?.1))).collect();
        let cap = 0.01 * (e.x.1 - e.x.0);
        chart.draw_series(timed.iter().flat_map(|&(x, m, s)| {
            let (lo, hi) = ((m - s).max(0.0), m + s);
            [
                PathElement::new(vec![(x, lo), (x, hi)], BLUE.stroke_width(1)),
                PathElement::new(vec![(x - cap, lo), (x + cap, lo)], BLUE.stroke_width(1)),
                PathElement::new(vec![(x - cap, hi), (x + cap, hi)], BLUE.stroke_width(1)),
            ]
        }))?;
        chart
            .draw_series(LineSeries::new(timed.iter().map(|p| (p.0, p.1)), BLUE.stroke_width(2)))?
            .label("completion time, mean +- std")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        chart.draw_series(timed.iter().map(|p| Circle::new((p.0, p.1), 4, BLUE.filled())))?;
        let red = REF_COLORS[0];
        let rate: Vec<(f64, f64)> = e
            .points
            .iter()
            .filter_map(|p| Some((p.gain?, 100.0 * p.stats.successes as f64 / p.stats.n as f64)))
            .collect();
        chart
            .draw_secondary_series(LineSeries::new(rate.iter().copied(), red.stroke_width(2)))?
            .label("success rate")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
        chart.draw_secondary_series(rate.iter().map(|&p| TriangleMarker::new(p, 6, red.filled())))?;
        legend(&mut chart)
    }
}

/// Fig. 5 of one self-learning study, with its [`references`] and, when its recommendation was
/// confirmed, the confirmation's two arms as lines of their own.
pub fn study_learning_curve(report: &Report, study: &StudyData, window: usize, out: &Path) -> Result<(), ReportError> {
    let trials: Vec<TrialRecord> = study.learning_trials().iter().map(|t| t.record.clone()).collect();
    let mut refs = references(report, study);
    for arm in study.confirmation().into_iter().flatten() {
        let values = complete_values(&arm.trials);
        if let Some((mean, std)) = mean_std(&values) {
            let label = format!("confirmed, {} ({} episodes)", arm.label.as_deref().unwrap_or("-"), values.len());
            refs.push(Reference { label, mean, std });
        }
    }
    let title = format!("{}: completion time per episode", study.name);
    learning_curve(&title, &trials, window, &refs, out)
}

/// Fig. 6 of one sweep study.
pub fn study_efficiency(study: &StudyData, out: &Path) -> Result<(), ReportError> {
    let title = format!("{}: efficiency vs motor speed", study.name);
    efficiency_vs_speed(&title, &super::data::sweep_points(study), out)
}
