//! The `aquabot` command: see `cli` for the commands and README.md for what they do.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
