//! The commands `aquabot-vision` runs (OpenCV, no libtorch), shared with `aquabot-full`: the
//! simulator's tools, perception's calibrations and rig check, teleoperation, demonstrations
//! (DAgger aside, which drives a learned policy), and the robots a rig names.

use aquabot_datasets::lerobot::{VideoDecoder, VideoError, VideoFrame, VideoFrames};
use aquabot_perception::video::VideoReader;

use crate::cli::{self, CliError, CliResult, Command};
use crate::{demos_cmd, perception_cmd, sim_cmd, teleop_cmd};

/// Runs `command` if it is one of these, else gives it back.
pub fn run(command: Command) -> Result<CliResult, Box<Command>> {
    Ok(match command {
        Command::Demos { command } => match command {
            cli::DemosCommand::Collect {
                task,
                episodes,
                seed,
                out,
                dagger,
                stage_timeout,
                speed_gains,
                focus_failures,
                kind,
                rig,
            } => {
                let dagger =
                    dagger.as_deref().map(|checkpoint| (checkpoint, stage_timeout, speed_gains, focus_failures));
                demos_cmd::collect(&task, episodes, seed, out, dagger, &kind, rig.as_deref())
            }
            cli::DemosCommand::List { dataset } => demos_cmd::list(&dataset),
            cli::DemosCommand::Show { dataset, episode, out, rerun } => demos_cmd::show(&dataset, episode, out, rerun),
            cli::DemosCommand::Replay { dataset, episode, task } => demos_cmd::replay(&dataset, episode, &task),
            // The CLI's own (the light binary's): they never come here.
            other @ (cli::DemosCommand::Export { .. } | cli::DemosCommand::Import { .. }) => {
                return Err(Box::new(Command::Demos { command: other }))
            }
        },
        Command::Teleop { task, out, seed, input, pace, rig, view } => {
            teleop_cmd::teleop(teleop_cmd::TeleopArgs { task, out, seed, input, pace, rig, view })
        }
        Command::Sim { command: cli::SimCommand::Serve(args) } => sim_cmd::serve(args),
        Command::Sim { command: cli::SimCommand::Snapshot { task, seed, out, resolution } } => {
            sim_cmd::snapshot(&task, seed, &out, resolution)
        }
        Command::Calibrate { which: cli::CalibrateCommand::Intrinsics { pattern, square_m, out, images } } => {
            perception_cmd::calibrate_intrinsics(&pattern, square_m, &out, &images)
        }
        Command::Rig { which: cli::RigCommand::Check { rig, seconds, json } } => {
            perception_cmd::rig_check(&rig, seconds, json)
        }
        Command::Calibrate { which: cli::CalibrateCommand::Jaws { out, max_value, max_chroma, samples } } => {
            perception_cmd::calibrate_jaws(&out, max_value, max_chroma, &samples)
        }
        Command::Calibrate { which: cli::CalibrateCommand::Rig { views, out_dir } } => {
            perception_cmd::calibrate_rig(&views, &out_dir)
        }
        Command::Sim { command: cli::SimCommand::Survey { task, out, views, seed } } => {
            perception_cmd::sim_survey(&task, &out, views, seed)
        }
        other => return Err(Box::new(other)),
    })
}

/// The robots of any rig: the backend it names.
pub fn robots(
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    request: &aquabot_robot::RobotRequest,
) -> Result<Option<Box<dyn aquabot_robot::RobotFactory>>, CliError> {
    aquabot_backends::for_rig(rig, request).map(Some).map_err(CliError::failed)
}

/// The robots of the default rig (the embedded simulator), with `request` on top.
pub fn default_robots(request: &aquabot_robot::RobotRequest) -> Result<Box<dyn aquabot_robot::RobotFactory>, CliError> {
    aquabot_backends::for_rig(None, request).map_err(CliError::failed)
}

/// The robots of the rig at `rig` (default: the embedded simulator) for running `task` outside a
/// campaign, once the task is checked against what a real vehicle gives (located errors).
pub fn rig_robots(
    rig: Option<&std::path::Path>,
    task: &aquabot_spec::Loaded<aquabot_spec::TaskSpec>,
    what: aquabot_spec::OnRig,
) -> Result<Box<dyn aquabot_robot::RobotFactory>, CliError> {
    let Some(path) = rig else { return default_robots(&aquabot_robot::RobotRequest::default()) };
    let rig = aquabot_spec::load_rig(path).map_err(|e| CliError::BadInput(e.to_string()))?;
    aquabot_spec::task_on_rig(task, &rig, what).map_err(|e| CliError::BadInput(e.to_string()))?;
    aquabot_backends::for_rig(Some(&rig), &aquabot_robot::RobotRequest::default()).map_err(CliError::failed)
}

/// The video decoder `demos import` uses for a LeRobot dataset's video features: OpenCV's
/// FFmpeg, each frame kept as JPEG at the quality demonstrations are recorded with.
pub struct OpenCvVideos;

struct OpenCvFrames(aquabot_perception::video::VideoReader);

impl VideoDecoder for OpenCvVideos {
    fn open(&self, path: &std::path::Path) -> Result<Box<dyn VideoFrames>, VideoError> {
        Ok(Box::new(OpenCvFrames(VideoReader::open(path, aquabot_types::FRAME_JPEG_QUALITY)?)))
    }
}

impl VideoFrames for OpenCvFrames {
    fn next_frame(&mut self) -> Result<Option<VideoFrame>, VideoError> {
        Ok(self.0.next_frame()?.map(|f| VideoFrame { t_s: f.t_s, width: f.width, height: f.height, jpeg: f.jpeg }))
    }
}
