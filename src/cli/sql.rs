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
    if csv { print_csv(&result) } else { print_table(&result) }.map_err(CliError::failed)?;
    Ok(ExitCode::SUCCESS)
}

fn print_table(r: &QueryResult) -> std::io::Result<()> {
    let mut t = comfy_table::Table::new();
    t.set_header(&r.columns);
    for row in &r.rows {
        t.add_row(row.iter().map(|c| c.clone().unwrap_or_default()));
    }
    println!("{t}");
    println!("({} row{})", r.rows.len(), if r.rows.len() == 1 { "" } else { "s" });
    Ok(())
}

fn print_csv(r: &QueryResult) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(std::io::stdout());
    w.write_record(&r.columns)?;
    for row in &r.rows {
        w.write_record(row.iter().map(|c| c.as_deref().unwrap_or("")))?;
    }
    w.flush()
}
