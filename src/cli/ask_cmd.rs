//! `aquabot ask` and `aquabot tell`: a study's optimiser used from outside a campaign (a person
//! with a stopwatch, another tool).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{EXIT_BAD_INPUT, EXIT_FAILED};
use aquabot_store::SqliteStore;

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
    use aquabot_optim::study::{build_optimizer, param_values, spec_text, trial_attrs};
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
    let attrs = trial_attrs(&s.attrs, s.mode);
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
