//! `aquabot`: the commands that need neither libtorch nor OpenCV run here and start in
//! milliseconds; every other command is handed to `aquabot-full` beside this binary (see
//! `src/cli`).

mod cli;

use std::os::unix::process::CommandExt;
use std::process::ExitCode;

fn main() -> ExitCode {
    cli::main(exec_full)
}

/// Replaces this process with `aquabot-full` and the same arguments: same process id (signals,
/// exit code and terminal are the caller's), libtorch and OpenCV loaded only now.
fn exec_full(_: cli::Command) -> cli::CliResult {
    let mut args = std::env::args_os();
    let name = args.next().unwrap_or_else(|| "aquabot".into());
    let full = match std::env::current_exe() {
        Ok(exe) => exe.with_file_name("aquabot-full"),
        Err(e) => {
            return Err(cli::CliError::failed(format!(
                "cannot find this executable to start aquabot-full beside it: {e}"
            )))
        }
    };
    let err = std::process::Command::new(&full).arg0(name).args(args).exec();
    Err(cli::CliError::failed(format!(
        "cannot start {}: {err} (it runs the commands that need libtorch or OpenCV; `cargo build --release` builds it)",
        full.display()
    )))
}
