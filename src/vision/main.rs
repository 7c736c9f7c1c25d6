//! `aquabot-vision`: the `aquabot` commands that need OpenCV but not libtorch (the simulator's
//! tools, calibration and rig checks, teleoperation, demonstrations, and campaigns and episodes
//! on pool cameras, a vehicle or the front-camera jaw gauge). The light `aquabot` hands them here
//! by `exec`, and this binary hands what needs libtorch on to `aquabot-full`.

#[path = "../cli/mod.rs"]
mod cli;

#[path = "../full/demos_cmd.rs"]
mod demos_cmd;
#[path = "../full/perception_cmd.rs"]
mod perception_cmd;
#[path = "../full/sim_cmd.rs"]
mod sim_cmd;
#[path = "../full/teleop_cmd.rs"]
mod teleop_cmd;
#[path = "../full/vision_cmds.rs"]
mod vision_cmds;

use std::process::ExitCode;

use cli::{CliError, CliResult, Tier};
use vision_cmds::{default_robots, rig_robots};

fn main() -> ExitCode {
    aquabot_vision::install();
    cli::main(cli::Binary {
        tier: Tier::Vision,
        rest,
        robots: vision_cmds::robots,
        videos: Some(&vision_cmds::OpenCvVideos),
    })
}

/// A command left to the binaries that needs no more than OpenCV.
fn rest(command: cli::Command) -> CliResult {
    match vision_cmds::run(command) {
        Ok(done) => done,
        Err(other) => Err(CliError::failed(format!("{other:?} is not a command of aquabot-vision"))),
    }
}
