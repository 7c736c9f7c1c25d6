//! `aquabot sql`: one read-only statement, printed as a table or CSV.

use std::path::Path;
use std::process::ExitCode;

use aquabot_store::query::{run_read_only, QueryResult};
use aquabot_store::StoreError;

use super::{CliError, CliResult};

pub fn run(db: &Path, query: &str, csv: bool) -> CliResult {
    let result = super::runtime_or_fail()?.block_on(run_read_only(db, query)).map_err(|e| match e {
        StoreError::Invalid(_) | StoreError::Open { .. } | StoreError::Sql(sqlx::Error::Database(_)) => {
            CliError::bad(e)
        }
        other => CliError::failed(other),
    })?;
    match if csv { print_csv(&result) } else { print_table(&result) } {
        // A reader that stopped early (`| head`) wants no more: not an error of the query.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(ExitCode::SUCCESS),
        r => r.map(|()| ExitCode::SUCCESS).map_err(CliError::failed),
    }
}

fn print_table(r: &QueryResult) -> std::io::Result<()> {
    let mut t = comfy_table::Table::new();
    t.set_header(&r.columns);
    for row in &r.rows {
        t.add_row(row.iter().map(|c| c.clone().unwrap_or_default()));
    }
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{t}")?;
    writeln!(out, "({} row{})", r.rows.len(), if r.rows.len() == 1 { "" } else { "s" })?;
    out.flush()
}

fn print_csv(r: &QueryResult) -> std::io::Result<()> {
    // The writer's own error hides the I/O error's kind (a closed pipe): unwrap it.
    let io = |e: csv::Error| match e.into_kind() {
        csv::ErrorKind::Io(e) => e,
        other => std::io::Error::other(format!("{other:?}")),
    };
    let mut w = csv::Writer::from_writer(std::io::stdout());
    w.write_record(&r.columns).map_err(io)?;
    for row in &r.rows {
        w.write_record(row.iter().map(|c| c.as_deref().unwrap_or(""))).map_err(io)?;
    }
    w.flush()
}
