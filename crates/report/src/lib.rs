//! Figures and tables from the store alone (`aquabot report`). It reads the store opened
//! read-only; it never writes to it.
//!
//! [`data`] reads every study with the specs the store keeps; [`tables`] maps studies onto the
//! paper's Tables I to V by their kind, task and variants ([`tables::role`]); [`figures`] draws
//! Fig. 5 (a learning curve per self-learning study) and Fig. 6 (efficiency vs motor speed per
//! sweep study) with plotters; [`write`] puts it all in one folder with a Markdown file.

pub mod data;
pub mod figures;
pub mod tables;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

pub use data::{load, Report, StudyData};
pub use figures::{learning_curve, Reference, FIGURE_SIZE};
pub use tables::Table;

use aquabot_store::StoreError;
use tables::{role, Role};

/// The Markdown file `write` puts in the output folder.
pub const MARKDOWN_FILE: &str = "report.md";
/// The moving window of Fig. 5 and of the self-learning summary, as in the paper.
pub const DEFAULT_WINDOW: usize = 20;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("plot {path}: {message}")]
    Plot { path: String, message: String },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("store `{db}` holds no study: run a campaign first")]
    Empty { db: String },
    #[error("store `{db}` has no study named `{name}` (it has: {known})")]
    UnknownStudy { db: String, name: String, known: String },
    #[error("cannot write {path}: {source}")]
    Io { path: String, source: std::io::Error },
}

impl ReportError {
    /// The error is the input's (a missing or foreign file, an unknown study), not the run's.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            ReportError::Empty { .. }
                | ReportError::UnknownStudy { .. }
                | ReportError::Store(
                    StoreError::Open { .. } | StoreError::Invalid(_) | StoreError::Sql(sqlx::Error::Database(_))
                )
        ) || matches!(self, ReportError::Store(e) if e.is_wrong_file())
    }
}

pub use aquabot_types::mean_std;

/// What [`write`] wrote.
#[derive(Clone, Debug)]
pub struct Written {
    pub tables: Vec<Table>,
    pub markdown: PathBuf,
    /// Every figure file, PNG and SVG.
    pub figures: Vec<PathBuf>,
    /// Figures that could not be drawn, and why.
    pub notes: Vec<String>,
}

/// Writes the report of the studies `names` (every study with none) into `out` (created if
/// needed): [`MARKDOWN_FILE`] with every table the studies have data for, and per self-learning
/// study `<study>_learning_curve.{png,svg}` (Fig. 5), per sweep study `<study>_efficiency.{png,svg}`
/// (Fig. 6). `window`: the moving window of Fig. 5 and of the self-learning summary.
pub fn write(report: &Report, names: &[String], out: &Path, window: usize) -> Result<Written, ReportError> {
    let selected = report.select(names)?;
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| ReportError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let tables = tables::all(&selected, window);
    let mut figures = Vec::new();
    let mut notes = Vec::new();
    let mut sections = Vec::new();
    for s in &selected {
        let (stem, heading) = match role(s) {
            Role::SelfLearning => {
                (format!("{}_learning_curve", s.name), format!("Fig. 5. Learning curve of {}", s.name))
            }
            Role::Sweep => (format!("{}_efficiency", s.name), format!("Fig. 6. Efficiency vs motor speed, {}", s.name)),
            _ => continue,
        };
        let mut drawn = Vec::new();
        for ext in ["png", "svg"] {
            let path = out.join(format!("{stem}.{ext}"));
            let result = match role(s) {
                Role::SelfLearning => figures::study_learning_curve(report, s, window, &path),
                _ => figures::study_efficiency(s, &path),
            };
            match result {
                Ok(()) => drawn.push(path),
                Err(e) => {
                    notes.push(format!("{heading}: not drawn: {e}"));
                    break;
                }
            }
        }
        if drawn.len() == 2 {
            sections.push(figure_markdown(report, s, &heading, &stem, window));
            figures.extend(drawn);
        }
    }
    let markdown = out.join(MARKDOWN_FILE);
    let text = markdown_text(report, &selected, &tables, &sections, &notes);
    std::fs::write(&markdown, text).map_err(io(&markdown))?;
    Ok(Written { tables, markdown, figures, notes })
}

fn figure_markdown(report: &Report, s: &StudyData, heading: &str, stem: &str, window: usize) -> String {
    let about = if role(s) == Role::SelfLearning {
        let refs = figures::references(report, s);
        let refs = if refs.is_empty() {
            "none in the store".to_string()
        } else {
            refs.iter().map(|r| format!("{} {:.2} +- {:.2} s", r.label, r.mean, r.std)).collect::<Vec<_>>().join("; ")
        };
        format!(
            "Objective value per COMPLETE trial (completion time; failures at the task's failure value), \
             filled: exploit trials; band: mean +- std over a moving window of {window}. Reference lines \
             (single-setting `evaluate` studies of the same task at base speed): {refs}."
        )
    } else {
        "Mean completion time of the successes with std error bars, and the success rate (right axis), \
         per grid point."
            .to_string()
    };
    format!("## {heading}\n\n{about}\n\n![{heading}]({stem}.png)\n\nSVG: [{stem}.svg]({stem}.svg)\n")
}

fn markdown_text(
    report: &Report,
    selected: &[&StudyData],
    tables: &[Table],
    figures: &[String],
    notes: &[String],
) -> String {
    let list: Vec<String> = selected
        .iter()
        .map(|s| {
            format!(
                "`{}` ({}, {} trials)",
                s.name,
                if s.kind.is_empty() { "unknown kind" } else { &s.kind },
                s.trials.len()
            )
        })
        .collect();
    let mut out = format!(
        "# AquaBot report\n\nFrom the store `{}` alone. Studies: {}.\n\n",
        report.db.display(),
        list.join(", ")
    );
    let missing: Vec<&str> = [
        ("table1", "Table I"),
        ("table2", "Table II"),
        ("table3", "Table III"),
        ("table4", "Table IV"),
        ("table5", "Table V"),
    ]
    .iter()
    .filter(|(k, _)| !tables.iter().any(|t| t.key == *k))
    .map(|(_, name)| *name)
    .collect();
    if !missing.is_empty() {
        out += &format!("No data in these studies for: {}.\n\n", missing.join(", "));
    }
    for t in tables {
        out += &t.markdown();
        out += "\n";
    }
    for f in figures {
        out += f;
        out += "\n";
    }
    for n in notes {
        out += &format!("- {n}\n");
    }
    out
}
