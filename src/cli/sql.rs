//! `aquabot sql`: one read-only statement, printed as a table or CSV.

use std::path::Path;
use std::process::ExitCode;

use aquabot_store::query::{run_read_only, QueryResult};
use aquabot_store::StoreError;

pub fn run(db: &Path, query: &str, csv: bool) -> ExitCode {
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match rt.block_on(run_read_only(db, query)) {
        Ok(result) => {
            let printed = if csv { print_csv(&result) } else { print_table(&result) };
            match printed {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(super::EXIT_FAILED)
                }
            }
        }
        Err(e @ (StoreError::Invalid(_) | StoreError::Open { .. } | StoreError::Sql(sqlx::Error::Database(_)))) => {
            eprintln!("error: {e}");
            ExitCode::from(super::EXIT_BAD_INPUT)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(super::EXIT_FAILED)
        }
    }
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
