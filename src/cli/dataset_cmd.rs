//! `aquabot demos export` and `demos import`: a dataset to and from LeRobot's v3.0 layout
//! (`aquabot_datasets::lerobot`). Neither needs libtorch; the light binary runs them, except
//! an import of video features, which needs OpenCV's decoder (`aquabot-vision`).

use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use aquabot_datasets::lerobot::VideoDecoder;
use aquabot_datasets::DatasetError;
use aquabot_store::demos::DemoStore;

use super::{CliError, CliResult, DatasetFormat};

/// Bad input where the files are not what the format says; a failure where writing failed.
fn cli_error(e: DatasetError) -> CliError {
    match e {
        DatasetError::Format { .. } | DatasetError::Parquet { .. } | DatasetError::Arrow { .. } => CliError::bad(e),
        DatasetError::Store(s) => CliError::from_store(s),
        DatasetError::Io { .. } => CliError::failed(e),
    }
}

fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

pub fn export(dataset: &Path, format: DatasetFormat, out: &Path, robot_type: &str) -> CliResult {
    let DatasetFormat::Lerobot = format;
    let started = Instant::now();
    let done = super::runtime_or_fail()?.block_on(async {
        let store = DemoStore::open(dataset, false).await.map_err(CliError::from_store)?;
        let done = aquabot_datasets::lerobot::export(&store, out, robot_type).await.map_err(cli_error);
        store.close().await;
        done
    })?;
    println!(
        "wrote {}: LeRobot {} dataset, {} episodes, {} rows at {} fps, {} frames of {} as image features, {} data file(s), {:.1} MiB ({:.1} s)",
        out.display(),
        aquabot_datasets::lerobot::CODEBASE_VERSION,
        done.episodes,
        done.rows,
        done.fps,
        done.frames,
        done.cameras.join(" and "),
        done.data_files,
        mib(done.bytes),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn import(
    format: DatasetFormat,
    dir: &Path,
    out: &Path,
    videos: Option<&'static (dyn VideoDecoder + Sync)>,
) -> CliResult {
    let DatasetFormat::Lerobot = format;
    let started = Instant::now();
    let videos = videos.map(|v| v as &dyn VideoDecoder);
    let done =
        super::runtime_or_fail()?.block_on(aquabot_datasets::lerobot::import(dir, out, videos)).map_err(cli_error)?;
    let size = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {}: {} episodes, {} steps, {} frames{}, {:.1} MiB ({:.1} s)",
        out.display(),
        done.episodes,
        done.steps,
        done.frames,
        if done.exact {
            " (an AquaBot export: restored exactly)".to_string()
        } else if done.from_video > 0 {
            format!(" ({} decoded from video features, kept as JPEG)", done.from_video)
        } else {
            " (every row a frame; no aquabot.* features)".to_string()
        },
        mib(size),
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}
