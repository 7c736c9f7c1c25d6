//! `aquabot train`: behaviour cloning on a demonstration dataset.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

use crate::cli::TrainArgs;

/// Trains BC on a dataset; prints per-epoch train and validation losses; keeps the best.
pub fn train(args: TrainArgs) -> CliResult {
    use aquabot_bc::bc_train::{load_dataset, train, LoadOptions, TrainConfig};
    let task = aquabot_spec::load_task(&args.task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let mut settings = task.spec.training.clone();
    if args.paper_size {
        let paper = aquabot_spec::task::Training::default();
        (settings.encoder_width, settings.image) = (paper.encoder_width, paper.image);
    }
    settings.epochs = args.epochs.unwrap_or(settings.epochs);
    settings.batch = args.batch.unwrap_or(settings.batch);
    settings.lr = args.lr.unwrap_or(settings.lr);
    settings.action_horizon = args.action_horizon.unwrap_or(settings.action_horizon);
    use aquabot_spec::task::{Decoder, GripperOutput};
    match args.decoder.as_deref() {
        Some("mlp") => settings.decoder = Decoder::Mlp,
        Some("diffusion") => settings.decoder = Decoder::Diffusion,
        Some("act") => settings.decoder = Decoder::Act,
        _ => {}
    }
    match args.gripper.as_deref() {
        Some("buttons") => settings.gripper = GripperOutput::Buttons,
        Some("continuous") => settings.gripper = GripperOutput::Continuous,
        _ => {}
    }
    // The overridden settings are checked as the task's own are (a diffusion decoder's horizon).
    aquabot_spec::check_training(&task, &settings)
        .map_err(|e| CliError::BadInput(format!("{e} (with the command line's overrides)")))?;
    let mut cfg = TrainConfig::from_spec(&settings, args.seed);
    cfg.max_steps_per_epoch = args.max_steps_per_epoch;
    cfg.init = args.init.clone();
    match args.precision.as_str() {
        "fp32" => cfg.precision = aquabot_bc::bc::Precision::Fp32,
        "bf16" => cfg.precision = aquabot_bc::bc::Precision::Bf16,
        _ => {}
    }
    cfg.camera_threads = args.threads == "camera";
    cfg.ema = args.ema.then(aquabot_bc::adam::Ema::diffusion_policy);
    let out =
        args.out.unwrap_or_else(|| PathBuf::from("runs/checkpoints").join(format!("{}.safetensors", task.spec.name)));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| CliError::failed(format!("{}: {e}", dir.display())))?;
    }
    let rt = crate::cli::runtime_or_fail()?;
    let loading = std::time::Instant::now();
    // The stages the cloned policy drives: those without a policy of their own.
    let driven: Vec<usize> =
        task.spec.stages.iter().enumerate().filter(|(_, s)| s.policy.is_none()).map(|(i, _)| i).collect();
    let opts = LoadOptions {
        stages: Some(&driven),
        demonstrations_only: args.demonstrations_only,
        frame_cache: !args.no_frame_cache,
    };
    let ds = rt.block_on(load_dataset(&args.dataset, &cfg.net, &opts)).map_err(CliError::bad)?;
    println!(
        "{}: {} episodes, {} samples; {} frames decoded, {} read from the frame cache, in {:.1} s",
        args.dataset.display(),
        ds.episodes(),
        ds.samples(),
        ds.load.decoded,
        ds.load.cached,
        loading.elapsed().as_secs_f64()
    );
    if let Some(e) = &ds.load.cache_error {
        eprintln!("warning: decoded frames not kept ({e}); training goes on");
    }
    let bar = indicatif::ProgressBar::new(cfg.epochs as u64);
    let started = std::time::Instant::now();
    let result = train(&ds, &cfg, &out, |r| {
        super::bar_line(
            &bar,
            format!("epoch {:>3}  train {:.4}  validation {:.4}", r.epoch, r.train_loss, r.validation_loss),
        );
        bar.inc(1);
    });
    bar.finish_and_clear();
    match result {
        Ok(reports) => {
            let best = reports.iter().map(|r| r.validation_loss).fold(f64::INFINITY, f64::min);
            println!(
                "{}: best validation loss {best:.4} after {} epochs in {:.1} s ({} encoders; task {})",
                out.display(),
                reports.len(),
                started.elapsed().as_secs_f64(),
                cfg.precision.name(),
                task.spec.name
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}
