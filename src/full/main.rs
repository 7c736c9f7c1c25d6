//! `aquabot-full`: the `aquabot` commands that need libtorch (training, learned policies'
//! campaigns and episodes, DAgger, the classifier, benchmarks, doctor). The light `aquabot` and
//! `aquabot-vision` hand them here by `exec`; run directly it does everything `aquabot` does.

#[path = "../cli/mod.rs"]
mod cli;

mod bench_cmd;
mod classifier_cmd;
mod demos_cmd;
mod perception_cmd;
mod sim_cmd;
mod teleop_cmd;
mod train_cmd;
mod vision_cmds;

use std::process::ExitCode;

use cli::{bar_line, CliError, CliResult};
use vision_cmds::{default_robots, rig_robots};

fn main() -> ExitCode {
    if let Err(e) = load_cuda() {
        return CliError::failed(e).report();
    }
    aquabot_vision::install();
    aquabot_learned::install();
    cli::main(cli::Binary {
        tier: cli::Tier::Full,
        rest: run,
        robots: vision_cmds::robots,
        videos: Some(&vision_cmds::OpenCvVideos),
    })
}

/// Every command the shared command line leaves to the binaries: those of `aquabot-vision`,
/// then those that need libtorch.
fn run(command: cli::Command) -> CliResult {
    let command = match vision_cmds::run(command) {
        Ok(done) => return done,
        Err(rest) => *rest,
    };
    match command {
        cli::Command::Doctor => doctor(),
        cli::Command::Train(args) => train_cmd::train(args),
        cli::Command::Classifier {
            which: cli::ClassifierCommand::Collect { task, episodes, frames, seed, out, rig },
        } => classifier_cmd::collect(&task, episodes, frames, seed, &out, rig.as_deref()),
        cli::Command::Classifier { which: cli::ClassifierCommand::Train { data, epochs, seed, out } } => {
            classifier_cmd::train(&data, epochs, seed, &out)
        }
        cli::Command::Bench { which: cli::BenchCommand::Sim { json, seconds, task } } => {
            bench_cmd::bench_sim(&task, seconds, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Engine { json, episodes, task } } => {
            bench_cmd::bench_engine(&task, episodes, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Workers { json, episodes, n, experiment, localisation } } => {
            bench_cmd::bench_workers(&experiment, episodes, n, &localisation, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Policy { json, steps } } => {
            bench_cmd::bench_policy(steps, json)
        }
        cli::Command::Bench { which: cli::BenchCommand::Host { json } } => bench_cmd::bench_host(json),
        cli::Command::Bench { which: cli::BenchCommand::Train { json, steps, batch, task } } => {
            bench_cmd::bench_train(&task, steps, batch, json)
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
        shared => Err(CliError::failed(format!("{shared:?} is run by the shared command line"))),
    }
}

/// libtorch's CUDA part, where a GPU is asked for (`AQUABOT_DEVICE`) and present; whether it
/// was loaded.
fn load_cuda() -> Result<bool, aquabot_learned::cuda::CudaError> {
    use aquabot_learned::cuda;
    match option_env!("AQUABOT_TORCH_LIB") {
        Some(lib) => cuda::load(cuda::DeviceChoice::from_env()?, std::path::Path::new(lib)),
        None => Ok(false),
    }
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
    println!(
        "cuda:     NVIDIA device {}, AQUABOT_DEVICE={} (cpu | cuda | auto: its CUDA part is loaded where a device is)",
        if aquabot_learned::cuda::device_present() { "present" } else { "absent" },
        std::env::var("AQUABOT_DEVICE").unwrap_or_else(|_| "auto".into())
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
