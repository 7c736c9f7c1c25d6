//! `aquabot bench surrogate`, `aquabot bench self-learning`, `aquabot ask` and `aquabot tell`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};
use aquabot_store::SqliteStore;

pub(super) fn tempdir_path() -> PathBuf {
    let p = std::env::temp_dir().join(format!("aquabot-compare-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&p);
    p
}

pub struct AskArgs {
    pub db: PathBuf,
    pub study: String,
    pub experiment: Option<PathBuf>,
    pub json: bool,
}

/// Records a RUNNING trial with the optimiser's next params and prints its number and params.
pub fn ask(args: AskArgs) -> ExitCode {
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    rt.block_on(async {
        match ask_inner(&args).await {
            Ok(out) => {
                println!("{out}");
                ExitCode::SUCCESS
            }
            Err((code, msg)) => {
                eprintln!("error: {msg}");
                ExitCode::from(code)
            }
        }
    })
}

async fn ask_inner(args: &AskArgs) -> Result<String, (u8, String)> {
    use aquabot_engine::workflows::campaign::{build_optimizer, param_values, spec_text};
    use aquabot_store::{NewStudy, NewTrial, TrialStore};
    let fail = |e: aquabot_store::StoreError| (EXIT_FAILED, e.to_string());
    let exists = args.db.is_file();
    if !exists && args.experiment.is_none() {
        return Err((
            EXIT_BAD_INPUT,
            format!("{} does not exist: create the study with --experiment FILE", args.db.display()),
        ));
    }
    let store = SqliteStore::open(&args.db).await.map_err(fail)?;
    let study = match store.find_study(&args.study).await.map_err(fail)? {
        Some(id) => {
            if args.experiment.is_some() {
                eprintln!(
                    "note: study `{}` exists; its stored experiment settings are used, --experiment is ignored",
                    args.study
                );
            }
            id
        }
        None => {
            let Some(path) = &args.experiment else {
                return Err((
                    EXIT_BAD_INPUT,
                    format!("no study `{}` in {}: create it with --experiment FILE", args.study, args.db.display()),
                ));
            };
            let exp = aquabot_spec::load_experiment(path).map_err(|e| (EXIT_BAD_INPUT, e.to_string()))?;
            if exp.experiment.spec.kind != aquabot_spec::ExperimentKind::SelfLearning {
                return Err((EXIT_BAD_INPUT, format!("{}: ask/tell needs a self_learning experiment", path.display())));
            }
            store
                .get_or_create_study(&NewStudy {
                    name: args.study.clone(),
                    kind: "self_learning".into(),
                    experiment: Some(spec_text("experiment", &exp.experiment)),
                    task: Some(spec_text("task", &exp.task)),
                    episode_budget: Some(exp.experiment.spec.episodes as i64),
                    user_attrs: [("aquabot:kind".to_string(), serde_json::json!("ask_tell"))].into_iter().collect(),
                })
                .await
                .map_err(fail)?
        }
    };
    let ((ep, et), (tp, tt)) = store.study_specs(study).await.map_err(fail)?.ok_or((
        EXIT_BAD_INPUT,
        format!("study `{}` was not created by AquaBot: it has no stored experiment", args.study),
    ))?;
    let exp = aquabot_spec::experiment_from_texts(Path::new(&ep), et, Path::new(&tp), tt)
        .map_err(|e| (EXIT_BAD_INPUT, e.to_string()))?;
    let e = &exp.experiment.spec;
    let mut optimizer = build_optimizer(&exp, e.seed, e.episodes as u64, None, None);
    let history = store.trials(study).await.map_err(fail)?;
    let number = history.len() as i64;
    let s = optimizer.suggest(&history, number).map_err(|e| (EXIT_FAILED, e.to_string()))?;
    let mut attrs: std::collections::BTreeMap<String, serde_json::Value> =
        s.attrs.iter().map(|(k, v)| (format!("aquabot:{k}"), v.clone())).collect();
    attrs.insert("aquabot:mode".into(), serde_json::json!(s.mode.as_str()));
    let trial = store
        .start_trial(
            study,
            &NewTrial {
                params: param_values(&s.params, &exp.parameter_space()),
                mode: s.mode,
                seed: aquabot_types::rng::trial_seed(e.seed, number) as i64,
                backend: "external".into(),
                task_name: Some(exp.task.spec.name.clone()),
                task_sha256: Some(exp.task.sha256.clone()),
                policy_kind: None,
                checkpoint_sha256: None,
                variant: None,
                localisation: None,
                system_attrs: attrs,
            },
        )
        .await
        .map_err(fail)?;
    store.close().await;
    let params: serde_json::Map<String, serde_json::Value> =
        s.params.iter().map(|(a, v)| (a.name().to_string(), serde_json::json!(v))).collect();
    Ok(if args.json {
        serde_json::json!({"study": args.study, "trial": trial.number, "mode": s.mode.as_str(), "params": params})
            .to_string()
    } else {
        let p: Vec<String> = s.params.iter().map(|(a, v)| format!("{a}={v:.4}")).collect();
        format!("trial {} ({}): {}", trial.number, s.mode.as_str(), p.join(","))
    })
}

pub struct TellArgs {
    pub db: PathBuf,
    pub study: String,
    pub trial: i64,
    pub value: Option<f64>,
    pub failed: Option<String>,
}

/// Completes a RUNNING trial with its value (or as failed).
pub fn tell(args: TellArgs) -> ExitCode {
    use aquabot_store::{TrialOutcome, TrialState, TrialStore};
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    rt.block_on(async {
        let store = match SqliteStore::open_existing(&args.db).await {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        };
        let Ok(Some(study)) = store.find_study(&args.study).await else {
            eprintln!("error: no study `{}` in {}", args.study, args.db.display());
            return ExitCode::from(EXIT_BAD_INPUT);
        };
        let Ok(Some(trial)) = store.trial_by_number(study, args.trial).await else {
            eprintln!("error: study `{}` has no trial {}", args.study, args.trial);
            return ExitCode::from(EXIT_BAD_INPUT);
        };
        let value = match (args.value, &args.failed) {
            (Some(v), _) if v.is_finite() => v,
            (Some(v), _) => {
                eprintln!("error: --value must be finite, got {v}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
            (None, Some(_)) => {
                // A failure without a value scores the task's failure value.
                let fv = match store.study_specs(study).await {
                    Ok(Some((_, (tp, tt)))) => aquabot_spec::task_from_text(Path::new(&tp), tt).ok().map(|t| {
                        let aquabot_spec::task::Reward::CompletionTime { failure_value, .. } = t.spec.reward;
                        failure_value
                    }),
                    _ => None,
                };
                match fv {
                    Some(v) => v,
                    None => {
                        eprintln!("error: give --value: the study has no stored task to take the failure value from");
                        return ExitCode::from(EXIT_BAD_INPUT);
                    }
                }
            }
            (None, None) => {
                eprintln!("error: give --value V, or --failed REASON");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        };
        let success = args.failed.is_none();
        let outcome = TrialOutcome {
            state: TrialState::Complete,
            value: Some(value),
            success,
            completion_time_s: success.then_some(value),
            failure_reason: args.failed.clone(),
            episode_duration_s: None,
            events: Vec::new(),
            telemetry: Vec::new(),
            user_attrs: Default::default(),
        };
        let r = store.finish_trial(trial, &outcome).await;
        store.close().await;
        match r {
            Ok(()) => {
                println!("trial {} of {}: COMPLETE, value {value}", args.trial, args.study);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(EXIT_BAD_INPUT)
            }
        }
    })
}

/// `aquabot train`: the task's `training` settings, each overridable.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[arg(long)]
    pub task: PathBuf,
    #[arg(long)]
    pub dataset: PathBuf,
    /// The checkpoint (default: runs/checkpoints/<task>.safetensors).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overrides the task's `training.epochs`.
    #[arg(long)]
    pub epochs: Option<u32>,
    /// Overrides the task's `training.batch`.
    #[arg(long)]
    pub batch: Option<u32>,
    /// Overrides the task's `training.lr`.
    #[arg(long)]
    pub lr: Option<f64>,
    /// The paper's network size (ResNet-18 width at 224x224) whatever the task says.
    #[arg(long)]
    pub paper_size: bool,
    /// Overrides the task's `training.action_horizon`.
    #[arg(long)]
    pub action_horizon: Option<u32>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Cap the optimiser steps per epoch (quick runs).
    #[arg(long)]
    pub max_steps_per_epoch: Option<usize>,
    /// Start from this checkpoint's weights and action statistics (e.g. a DAgger round's
    /// policy, fine-tuned on the grown dataset); its network must match the task's settings.
    #[arg(long)]
    pub init: Option<PathBuf>,
}

/// Trains BC on a dataset; prints per-epoch train and validation losses; keeps the best.
pub fn train(args: TrainArgs) -> ExitCode {
    use aquabot_bc::bc_train::{load_dataset, train, TrainConfig};
    let task = match aquabot_spec::load_task(&args.task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let mut settings = task.spec.training.clone();
    if args.paper_size {
        let paper = aquabot_spec::task::Training::default();
        (settings.encoder_width, settings.image) = (paper.encoder_width, paper.image);
    }
    settings.epochs = args.epochs.unwrap_or(settings.epochs);
    settings.batch = args.batch.unwrap_or(settings.batch);
    settings.lr = args.lr.unwrap_or(settings.lr);
    settings.action_horizon = args.action_horizon.unwrap_or(settings.action_horizon);
    let mut cfg = TrainConfig::from_spec(&settings, args.seed);
    cfg.max_steps_per_epoch = args.max_steps_per_epoch;
    cfg.init = args.init.clone();
    let out =
        args.out.unwrap_or_else(|| PathBuf::from("runs/checkpoints").join(format!("{}.safetensors", task.spec.name)));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!("error: {}: {e}", dir.display());
            return ExitCode::from(EXIT_FAILED);
        }
    }
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    let loading = std::time::Instant::now();
    // The stages the cloned policy drives: those without a policy of their own.
    let driven: Vec<usize> =
        task.spec.stages.iter().enumerate().filter(|(_, s)| s.policy.is_none()).map(|(i, _)| i).collect();
    let ds = match rt.block_on(load_dataset(&args.dataset, &cfg.net, Some(&driven))) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    println!(
        "{}: {} episodes, {} samples, decoded in {:.1} s",
        args.dataset.display(),
        ds.episodes(),
        ds.samples(),
        loading.elapsed().as_secs_f64()
    );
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
                "{}: best validation loss {best:.4} after {} epochs in {:.1} s (task {})",
                out.display(),
                reports.len(),
                started.elapsed().as_secs_f64(),
                task.spec.name
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}
