//! `aquabot ask` and `aquabot tell`: a study's optimiser used from outside a campaign (a person
//! with a stopwatch, another tool).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::{CliError, CliResult};
use aquabot_store::AnyStore;

pub struct AskArgs {
    pub db: PathBuf,
    pub study: String,
    pub experiment: Option<PathBuf>,
    pub json: bool,
}

/// Records a RUNNING trial with the optimiser's next params and prints its number and params.
pub fn ask(args: AskArgs) -> CliResult {
    let out = super::runtime_or_fail()?.block_on(ask_inner(&args))?;
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

async fn ask_inner(args: &AskArgs) -> Result<String, CliError> {
    use aquabot_optim::study::{build_optimizer, param_values, spec_text, trial_attrs};
    use aquabot_store::{NewStudy, NewTrial, TrialStore};
    let fail = CliError::failed;
    let exists = args.db.is_file() || aquabot_store::postgres::url_of(&args.db).is_some();
    if !exists && args.experiment.is_none() {
        return Err(CliError::bad(format!(
            "{} does not exist: create the study with --experiment FILE",
            args.db.display()
        )));
    }
    let store = AnyStore::open(&args.db).await.map_err(CliError::from_store)?;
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
                return Err(CliError::bad(format!(
                    "no study `{}` in {}: create it with --experiment FILE",
                    args.study,
                    args.db.display()
                )));
            };
            let exp = aquabot_spec::load_experiment(path).map_err(CliError::bad)?;
            if exp.experiment.spec.kind != aquabot_spec::ExperimentKind::SelfLearning {
                return Err(CliError::bad(format!("{}: ask/tell needs a self_learning experiment", path.display())));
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
    let ((ep, et), (tp, tt)) = store.study_specs(study).await.map_err(fail)?.ok_or_else(|| {
        CliError::bad(format!("study `{}` was not created by AquaBot: it has no stored experiment", args.study))
    })?;
    let exp = aquabot_spec::experiment_from_texts(Path::new(&ep), et, Path::new(&tp), tt).map_err(CliError::bad)?;
    let e = &exp.experiment.spec;
    let mut optimizer = build_optimizer(&exp, e.seed, e.episodes as u64, None, None);
    // Asks not yet told are pending: told to the optimiser as lies, and the trial is claimed
    // only as the number its suggestion was made for (another ask may have come in between).
    let (s, trial) = loop {
        let history = store.trials(study).await.map_err(fail)?;
        let number = history.len() as i64;
        let (told, pending) = aquabot_optim::study::with_pending(&history);
        let mut s = optimizer.suggest(&told, number).map_err(CliError::failed)?;
        if !pending.is_empty() {
            s.attrs.insert(aquabot_optim::study::PENDING_KEY.into(), serde_json::json!(pending));
        }
        let new = NewTrial {
            params: param_values(&s.params, &exp.parameter_space()),
            mode: s.mode,
            seed: aquabot_types::rng::trial_seed(e.seed, number) as i64,
            backend: aquabot_types::Backend::External.name().into(),
            task_name: Some(exp.task.spec.name.clone()),
            task_sha256: Some(exp.task.sha256.clone()),
            policy_kind: None,
            checkpoint_sha256: None,
            variant: None,
            localisation: None,
            system_attrs: trial_attrs(&s.attrs, s.mode),
        };
        if let Some(trial) = store.claim_trial(study, number, &new).await.map_err(fail)? {
            break (s, trial);
        }
    };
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
pub fn tell(args: TellArgs) -> CliResult {
    use aquabot_store::{TrialOutcome, TrialState, TrialStore};
    super::runtime_or_fail()?.block_on(async {
        let store = AnyStore::open_existing(&args.db).await.map_err(CliError::bad)?;
        let Ok(Some(study)) = store.find_study(&args.study).await else {
            return Err(CliError::bad(format!("no study `{}` in {}", args.study, args.db.display())));
        };
        let Ok(Some(trial)) = store.trial_by_number(study, args.trial).await else {
            return Err(CliError::bad(format!("study `{}` has no trial {}", args.study, args.trial)));
        };
        let value = match (args.value, &args.failed) {
            (Some(v), _) if v.is_finite() => v,
            (Some(v), _) => return Err(CliError::bad(format!("--value must be finite, got {v}"))),
            (None, Some(_)) => {
                // A failure without a value scores the task's failure value.
                let fv = match store.study_specs(study).await {
                    Ok(Some((_, (tp, tt)))) => aquabot_spec::task_from_text(Path::new(&tp), tt).ok().map(|t| {
                        let aquabot_spec::task::Reward::CompletionTime { failure_value, .. } = t.spec.reward;
                        failure_value
                    }),
                    _ => None,
                };
                fv.ok_or_else(|| {
                    CliError::bad("give --value: the study has no stored task to take the failure value from")
                })?
            }
            (None, None) => return Err(CliError::bad("give --value V, or --failed REASON")),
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
        r.map_err(CliError::bad)?;
        println!("trial {} of {}: COMPLETE, value {value}", args.trial, args.study);
        Ok(ExitCode::SUCCESS)
    })
}
