//! `aquabot report`: the paper's tables and figures from a store alone, printed and written.

use std::path::PathBuf;
use std::process::ExitCode;

use super::{CliError, CliResult};
use aquabot_report::{ReportError, Table};

/// The long help: which study feeds which table or figure.
pub const LONG_ABOUT: &str = "\
Tables and figures of the paper's evaluation from a store alone (opened read-only).

Writes into OUT: report.md with every table the studies have data for; per self_learning study
STUDY_learning_curve.png and .svg (Fig. 5); per sweep study STUDY_efficiency.png and .svg
(Fig. 6), all 960x600. Prints the tables. STUDY arguments restrict the report to those studies
(an unknown name is an error, exit 2); with none, every study.

Which study feeds what, by its kind, task and variants (all read from the store):
  Table I    evaluate studies on any task but trash_sorting and rescue_retrieval, a row per variant
  Table II   evaluate studies on trash_sorting, success per object category (the `scene` events)
  Table III  evaluate studies on rescue_retrieval
  Table IV   evaluate studies whose variants are BC policies with different action horizons
  Table V    transfer studies: per task, base speed against the learned speed
  Fig. 5     self_learning studies (also a summary table); reference lines: every evaluate study
             with one setting on the same task at base speed, from the whole store
  Fig. 6     sweep studies with a tied grid (also the numbers, as a table)
Counts are of COMPLETE trials; times are the mean and std of the successes' completion times.";

/// `aquabot report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// The store.
    #[arg(long)]
    pub db: PathBuf,
    /// Only these studies (default: every study in the store).
    pub studies: Vec<String>,
    /// The folder to write report.md and the figures into (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Moving window of Fig. 5 and of the self-learning summary, episodes.
    #[arg(long, default_value_t = aquabot_report::DEFAULT_WINDOW as u16, value_parser = clap::value_parser!(u16).range(1..))]
    pub window: u16,
}

pub fn report(args: ReportArgs) -> CliResult {
    let w = super::runtime_or_fail()?
        .block_on(aquabot_report::load(&args.db))
        .and_then(|r| aquabot_report::write(&r, &args.studies, &args.out, usize::from(args.window)))
        .map_err(|e: ReportError| if e.is_bad_input() { CliError::bad(e) } else { CliError::failed(e) })?;
    for t in &w.tables {
        print_table(t);
    }
    for n in &w.notes {
        eprintln!("warning: {n}");
    }
    println!("wrote {}", w.markdown.display());
    for f in &w.figures {
        println!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(t: &Table) {
    let mut table = comfy_table::Table::new();
    table.set_header(&t.header);
    for r in &t.rows {
        table.add_row(r);
    }
    println!("{}\n{table}\n", t.title);
}
