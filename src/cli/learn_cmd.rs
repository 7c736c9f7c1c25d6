//! `aquabot bench surrogate`, `aquabot bench self-learning`, `aquabot ask` and `aquabot tell`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};
use crate::learn::surrogate::{bench_step, variant_name};
use crate::spec::experiment::SurrogateVariant;
use crate::store::SqliteStore;

pub fn bench_surrogate(trials: usize, repeats: usize, json: bool) -> ExitCode {
    let variants = [SurrogateVariant::Aquabot, SurrogateVariant::Paper, SurrogateVariant::AuthorsCode];
    let times: Vec<(SurrogateVariant, f64)> = variants.iter().map(|&v| (v, bench_step(v, trials, repeats))).collect();
    if json {
        let mut obj = serde_json::json!({"step_s_median": times[0].1, "trials": trials});
        for (v, t) in &times {
            obj[format!("{}_step_s_median", variant_name(*v))] = serde_json::json!(t);
        }
        println!("{obj}");
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["variant", "median step (s)", "target"]);
        for (v, s) in &times {
            let target = if *v == SurrogateVariant::Aquabot { "<= 0.25 s (the default)" } else { "" };
            t.add_row([variant_name(*v).to_string(), format!("{s:.3}"), target.to_string()]);
        }
        println!("{t}");
        println!("(fit + inverse optimisation at {trials} trials, median of {repeats}, this machine's 2 cores)");
    }
    ExitCode::SUCCESS
}

pub fn bench_policy(steps: usize, json: bool) -> ExitCode {
    use crate::learn::bc::{bench_step_ms, cpu_has_bf16, prefers_bf16, BcConfig};
    // Each size as the `bc` policy runs it here (bf16 encoders where that is faster), and fp32.
    let (paper_cfg, default_cfg) = (BcConfig::paper(), BcConfig::cpu());
    let paper_fp32 = bench_step_ms(paper_cfg.clone(), steps, false);
    let default_fp32 = bench_step_ms(default_cfg.clone(), steps, false);
    let paper_bf16 = cpu_has_bf16().then(|| bench_step_ms(paper_cfg.clone(), steps, true));
    let default_bf16 = cpu_has_bf16().then(|| bench_step_ms(default_cfg.clone(), steps, true));
    let pick = |cfg: &BcConfig, fp32: f64, bf16: Option<f64>| match bf16 {
        Some(b) if prefers_bf16(cfg) => (b, "bf16"),
        _ => (fp32, "fp32"),
    };
    let (paper, paper_precision) = pick(&paper_cfg, paper_fp32, paper_bf16);
    let (default, default_precision) = pick(&default_cfg, default_fp32, default_bf16);
    if json {
        println!(
            "{}",
            serde_json::json!({
                "paper_step_ms": paper,
                "default_step_ms": default,
                "paper_fp32_step_ms": paper_fp32,
                "default_fp32_step_ms": default_fp32,
                "paper_bf16_step_ms": paper_bf16,
                "default_bf16_step_ms": default_bf16,
                "paper_precision": paper_precision,
                "default_precision": default_precision,
                "threads": tch::get_num_threads(),
            })
        );
    } else {
        let mut t = comfy_table::Table::new();
        t.set_header(["policy", "encoders", "median step (ms)", "target"]);
        let paper_name = "paper: 2 cameras at 224, ResNet-18 trunk, obs horizon 2".to_string();
        let default_name = format!("CPU default: 2 cameras at {}, quarter-width trunk", default_cfg.image);
        let ms = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.1}"));
        t.add_row([paper_name.clone(), "fp32".into(), ms(Some(paper_fp32)), "<= 30 ms".into()]);
        t.add_row([paper_name, "bf16".into(), ms(paper_bf16), "<= 30 ms".into()]);
        t.add_row([default_name.clone(), "fp32".into(), ms(Some(default_fp32)), String::new()]);
        t.add_row([default_name, "bf16".into(), ms(default_bf16), String::new()]);
        println!("{t}");
        println!(
            "(one 10 Hz step: the newest frame per camera encoded, the earlier one from the cache; CPU, {} threads. \
             The bc policy runs the paper size in {paper_precision} ({paper:.1} ms) and the CPU default in \
             {default_precision} ({default:.1} ms) here; bf16 is measured only where the CPU computes it natively)",
            tch::get_num_threads()
        );
    }
    ExitCode::SUCCESS
}

pub fn bench_self_learning(experiment: &Path, episodes: u32, seeds: u64, db: Option<PathBuf>, json: bool) -> ExitCode {
    let exp = match crate::spec::load_experiment(experiment) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let tmp = tempdir_path();
    let db = db.unwrap_or_else(|| tmp.join("compare.db"));
    let rt = match super::runtime() {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    let seeds: Vec<u64> = (1..=seeds).collect();
    let result = rt.block_on(async {
        let store = SqliteStore::open(&db).await?;
        let rows = crate::engine::compare::compare(&exp, &store, episodes, &seeds).await;
        store.close().await;
        rows
    });
    let _ = std::fs::remove_dir_all(&tmp);
    match result {
        Ok(rows) => {
            if json {
                let mut obj = serde_json::json!({"rows": rows});
                for (name, _, _) in crate::engine::compare::METHODS {
                    let r: Vec<f64> = rows.iter().filter(|r| r.method == name).map(|r| r.reduction).collect();
                    obj[format!("{name}_mean_reduction")] =
                        serde_json::json!(r.iter().sum::<f64>() / r.len().max(1) as f64);
                }
                println!("{obj}");
            } else {
                let mut t = comfy_table::Table::new();
                t.set_header(["method", "seed", "base mean (s)", "final mean (s)", "reduction", "best params"]);
                for r in &rows {
                    let p: Vec<String> = r.best_params.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
                    t.add_row([
                        r.method.clone(),
                        r.seed.to_string(),
                        format!("{:.2}", r.base_mean_s),
                        format!("{:.2}", r.final_mean_s),
                        format!("{:.0} %", 100.0 * r.reduction),
                        p.join(", "),
                    ]);
                }
                println!("{t}");
                println!("(final mean: the last 10 exploit trials of {episodes}; random search: its last 10 trials)");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

fn tempdir_path() -> PathBuf {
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
    use crate::engine::campaign::{build_optimizer, param_values, spec_text};
    use crate::store::{NewStudy, NewTrial, TrialStore};
    let fail = |e: crate::store::StoreError| (EXIT_FAILED, e.to_string());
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
            let exp = crate::spec::load_experiment(path).map_err(|e| (EXIT_BAD_INPUT, e.to_string()))?;
            if exp.experiment.spec.kind != crate::spec::ExperimentKind::SelfLearning {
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
    let exp = crate::spec::experiment_from_texts(Path::new(&ep), et, Path::new(&tp), tt)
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
                seed: crate::learn::trial_seed(e.seed, number) as i64,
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
    use crate::store::{TrialOutcome, TrialState, TrialStore};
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
                    Ok(Some((_, (tp, tt)))) => crate::spec::task_from_text(Path::new(&tp), tt).ok().map(|t| {
                        let crate::spec::task::Reward::CompletionTime { failure_value, .. } = t.spec.reward;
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
    use crate::learn::bc_train::{load_dataset, train, TrainConfig};
    let task = match crate::spec::load_task(&args.task) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let mut settings = task.spec.training.clone();
    if args.paper_size {
        let paper = crate::spec::task::Training::default();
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
