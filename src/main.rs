//! `aquabot`: the commands that need neither libtorch nor OpenCV run here and start in
//! milliseconds (campaigns and episodes of the scripted expert on the plain simulator among
//! them); every other command is handed to `aquabot-full` beside this binary (see `src/cli`).

mod cli;

use std::os::unix::process::CommandExt;
use std::process::ExitCode;

fn main() -> ExitCode {
    cli::main(cli::Binary { rest: exec_full, robots: plain_simulator, native: false })
}

/// The simulator where a rig needs no pool-camera images; anything else is `aquabot-full`'s.
fn plain_simulator(
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    request: &aquabot_robot::RobotRequest,
) -> Result<Option<Box<dyn aquabot_robot::RobotFactory>>, cli::CliError> {
    Ok(aquabot_sim::factory::plain(rig, request).map(|r| Box::new(r) as Box<dyn aquabot_robot::RobotFactory>))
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
