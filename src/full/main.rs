//! `aquabot-full`: the `aquabot` commands that need libtorch or OpenCV (training, campaigns and
//! episodes, demonstrations, teleoperation, perception, the simulator's tools, benchmarks). The
//! light `aquabot` binary hands them here by `exec`; run directly it does everything `aquabot`
//! does.

#[path = "../cli/mod.rs"]
mod cli;

mod bench_cmd;
mod classifier_cmd;
mod demos_cmd;
mod perception_cmd;
mod sim_cmd;
mod teleop_cmd;
mod train_cmd;

use std::process::ExitCode;

use cli::{bar_line, CliError, CliResult};

fn runtime() -> Result<tokio::runtime::Runtime, CliError> {
    cli::runtime_or_fail()
}

fn main() -> ExitCode {
    aquabot_native::install();
    cli::main(cli::Binary { rest: run, robots, native: true })
}

/// The robots of any rig: the backend it names.
fn robots(
    rig: Option<&aquabot_spec::Loaded<aquabot_spec::RigSpec>>,
    request: &aquabot_robot::RobotRequest,
) -> Result<Option<Box<dyn aquabot_robot::RobotFactory>>, CliError> {
    aquabot_backends::for_rig(rig, request).map(Some).map_err(CliError::failed)
}

/// Every command the light binary does not run itself.
fn run(command: cli::Command) -> CliResult {
    match command {
        cli::Command::Doctor => doctor(),
        cli::Command::Train(args) => train_cmd::train(args),
        cli::Command::Demos { command } => match command {
            cli::DemosCommand::Collect { task, episodes, seed, out, dagger, stage_timeout, speed_gains, kind } => {
                let dagger = dagger.as_deref().map(|checkpoint| (checkpoint, stage_timeout, speed_gains));
                demos_cmd::collect(&task, episodes, seed, out, dagger, &kind)
            }
            cli::DemosCommand::List { dataset } => demos_cmd::list(&dataset),
            cli::DemosCommand::Show { dataset, episode, out } => demos_cmd::show(&dataset, episode, out),
            cli::DemosCommand::Replay { dataset, episode, task } => demos_cmd::replay(&dataset, episode, &task),
        },
        cli::Command::Teleop { task, out, seed, input, pace } => {
            teleop_cmd::teleop(teleop_cmd::TeleopArgs { task, out, seed, input, pace })
        }
        cli::Command::Sim {
            command: cli::SimCommand::Serve { task, mavlink, seed, in_gripper, duration, system_id, http, cameras },
        } => sim_cmd::serve(sim_cmd::ServeArgs {
            task,
            url: mavlink,
            seed,
            in_gripper,
            duration,
            system_id,
            http,
            cameras,
        }),
        cli::Command::Sim { command: cli::SimCommand::Snapshot { task, seed, out, resolution } } => {
            sim_cmd::snapshot(&task, seed, &out, resolution)
        }
        cli::Command::Calibrate { which: cli::CalibrateCommand::Intrinsics { pattern, square_m, out, images } } => {
            perception_cmd::calibrate_intrinsics(&pattern, square_m, &out, &images)
        }
        cli::Command::Classifier { which: cli::ClassifierCommand::Collect { task, episodes, frames, seed, out } } => {
            classifier_cmd::collect(&task, episodes, frames, seed, &out)
        }
        cli::Command::Classifier { which: cli::ClassifierCommand::Train { data, epochs, seed, out } } => {
            classifier_cmd::train(&data, epochs, seed, &out)
        }
        cli::Command::Rig { which: cli::RigCommand::Check { rig, seconds, json } } => {
            perception_cmd::rig_check(&rig, seconds, json)
        }
        cli::Command::Calibrate { which: cli::CalibrateCommand::Jaws { out, max_value, max_chroma, samples } } => {
            perception_cmd::calibrate_jaws(&out, max_value, max_chroma, &samples)
        }
        cli::Command::Calibrate { which: cli::CalibrateCommand::Rig { views, out_dir } } => {
            perception_cmd::calibrate_rig(&views, &out_dir)
        }
        cli::Command::Sim { command: cli::SimCommand::Survey { task, out, views, seed } } => {
            perception_cmd::sim_survey(&task, &out, views, seed)
        }
        cli::Command::Bench { which: cli::BenchCommand::Sim { json, seconds, task } } => {
            bench_cmd::bench_sim(&task, seconds, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Engine { json, episodes, task } } => {
            bench_cmd::bench_engine(&task, episodes, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Policy { json, steps } } => {
            bench_cmd::bench_policy(steps, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Mavlink { json, seconds, task } } => {
            bench_cmd::bench_mavlink(&task, seconds, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Localisation { json, fixes, seed, task } } => {
            bench_cmd::bench_localisation(&task, fixes, seed, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Surrogate { json, trials, repeats } } => {
            bench_cmd::bench_surrogate(trials, repeats, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Optimisers { json, trials, seeds, methods } } => {
            bench_cmd::bench_optimisers(trials, seeds, methods, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::SelfLearning { json, experiment, episodes, seeds, db } } => {
            bench_cmd::bench_self_learning(&experiment, episodes, seeds, db, json)
        }
        light => Err(CliError::failed(format!("{light:?} is run by `aquabot` itself"))),
    }
}

/// The robots of the default rig (the embedded simulator), with `request` on top.
fn default_robots(request: &aquabot_robot::RobotRequest) -> Result<Box<dyn aquabot_robot::RobotFactory>, CliError> {
    aquabot_backends::for_rig(None, request).map_err(CliError::failed)
}

fn doctor() -> CliResult {
    let torch_threads = tch::get_num_threads();
    let cuda = tch::Cuda::is_available();
    let t = tch::Tensor::from_slice(&[1.0f32, 2.0, 3.0]);
    let sum = t.sum(tch::Kind::Float).double_value(&[]);
    println!(
        "libtorch: ok (intra-op threads {torch_threads}, CUDA {}, test sum {sum})",
        if cuda { "available" } else { "not available" }
    );
    match aquabot_perception::opencv_version() {
        Ok(v) => println!("opencv:   {v}"),
        Err(e) => {
            println!("opencv:   error: {e}");
            return Err(CliError::CheckFailed);
        }
    }
    println!("sqlite:   {}", sqlite_version());
    Ok(ExitCode::SUCCESS)
}

fn sqlite_version() -> String {
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => return format!("error: {e}"),
    };
    rt.block_on(async {
        use sqlx::ConnectOptions;
        let opts = sqlx::sqlite::SqliteConnectOptions::new().in_memory(true);
        match opts.connect().await {
            Ok(mut c) => sqlx::query_scalar::<_, String>("SELECT sqlite_version()")
                .fetch_one(&mut c)
                .await
                .unwrap_or_else(|e| format!("error: {e}")),
            Err(e) => format!("error: {e}"),
        }
    })
}
