//! `aquabot`: the commands that need neither libtorch nor OpenCV run here and start in
//! milliseconds (campaigns and episodes of the scripted expert on the plain simulator among
//! them); every other command is handed to `aquabot-vision` or `aquabot-full` beside this binary
//! (see `src/cli`).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Every command the shared command line leaves to the binaries needs more than this one has.
    let rest = |other| Err(cli::CliError::failed(format!("{other:?} needs aquabot-vision or aquabot-full")));
    cli::main(cli::Binary { tier: cli::Tier::Light, rest, robots: plain_simulator, videos: None })
}

/// The simulator where a rig needs no pool-camera images; anything else is another binary's.
fn plain_simulator(
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    request: &aquabot_robot::RobotRequest,
) -> Result<Option<Box<dyn aquabot_robot::RobotFactory>>, cli::CliError> {
    Ok(aquabot_sim::factory::plain(rig, request).map(|r| Box::new(r) as Box<dyn aquabot_robot::RobotFactory>))
}
