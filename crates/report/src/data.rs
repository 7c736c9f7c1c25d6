//! What a report reads: every study of a store, with its experiment and task parsed from the
//! spec texts the store keeps, its trials, and per-arm statistics. Read-only, from the store alone.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::{mean_std, ReportError};
use aquabot_spec::task::Policy;
use aquabot_spec::{ExperimentSpec, TaskSpec};
use aquabot_store::query::{studies, trial_extras};
use aquabot_store::{confirm, AnyStore, Recommendation, TrialRecord, TrialState, TrialStore};

/// One trial with what reports need beyond the optimiser's view of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    pub record: TrialRecord,
    pub policy_kind: Option<String>,
    /// A `bc` policy's decoder, from its checkpoint (`mlp`, `diffusion`, `act`).
    pub decoder: Option<String>,
    /// Kinds of the objects in the episode's scene (the `scene` event), sorted.
    pub object_kinds: Vec<String>,
}

/// One study as stored.
#[derive(Clone, Debug)]
pub struct StudyData {
    pub name: String,
    /// `self_learning`, `evaluate`, `sweep`, `transfer`, or empty for a study AquaBot did not create.
    pub kind: String,
    /// Parsed from the stored experiment text (None when the study has none or it no longer parses).
    pub experiment: Option<ExperimentSpec>,
    /// The experiment's own task, parsed from the stored task text.
    pub task: Option<TaskSpec>,
    /// Every trial, in number order, whatever its state.
    pub trials: Vec<Trial>,
    /// A self-learning study's latest recorded recommendation.
    pub recommendation: Option<Recommendation>,
}

/// The trials of one setting of a study: a variant, a grid point, a transfer task/arm, or all.
#[derive(Clone, Debug)]
pub struct Arm<'a> {
    /// The trials' `variant` label (None for a study with one setting).
    pub label: Option<String>,
    pub trials: Vec<&'a Trial>,
}

/// Counts and times of a set of trials: COMPLETE trials only (FAIL trials could not be judged).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmStats {
    /// COMPLETE trials.
    pub n: usize,
    pub successes: usize,
    /// Mean and population std of the completion time of the successes.
    pub time_s: Option<(f64, f64)>,
    /// Mean and population std of the objective value (failures at their failure value).
    pub value: Option<(f64, f64)>,
}

/// Statistics of `trials` (see [`ArmStats`]).
pub fn stats(trials: &[&Trial]) -> ArmStats {
    let complete: Vec<&TrialRecord> =
        trials.iter().map(|t| &t.record).filter(|r| r.state == TrialState::Complete).collect();
    let times: Vec<f64> =
        complete.iter().filter(|r| r.success == Some(true)).filter_map(|r| r.completion_time_s).collect();
    let values: Vec<f64> = complete.iter().filter_map(|r| r.value).filter(|v| v.is_finite()).collect();
    ArmStats {
        n: complete.len(),
        successes: complete.iter().filter(|r| r.success == Some(true)).count(),
        time_s: mean_std(&times),
        value: mean_std(&values),
    }
}

impl StudyData {
    /// The task the study's trials ran (its experiment's task; a transfer's trials run others).
    pub fn task_name(&self) -> Option<&str> {
        self.task
            .as_ref()
            .map(|t| t.name.as_str())
            .or_else(|| self.trials.iter().find_map(|t| t.record.task_name.as_deref()))
    }

    /// The trials the study learned from: all but the confirmation episodes.
    pub fn learning_trials(&self) -> Vec<&Trial> {
        self.trials.iter().filter(|t| !confirm::is_confirmation(&t.record)).collect()
    }

    /// The confirmation episodes of the latest recommendation, in two arms (`recommended`,
    /// `base`); None without a recommendation or without confirmation episodes of it.
    pub fn confirmation(&self) -> Option<[Arm<'_>; 2]> {
        let used = self.recommendation.as_ref()?.trials_used;
        let of = |label: &str| Arm {
            label: Some(label.to_string()),
            trials: self
                .trials
                .iter()
                .filter(|t| confirm::confirms(&t.record, used) && t.record.variant.as_deref() == Some(label))
                .collect(),
        };
        let arms = [of(confirm::RECOMMENDED), of(confirm::BASE)];
        (!arms[0].trials.is_empty() || !arms[1].trials.is_empty()).then_some(arms)
    }

    /// The trials grouped by `variant`, in the order each label first appears.
    pub fn arms(&self) -> Vec<Arm<'_>> {
        let mut out: Vec<Arm> = Vec::new();
        for t in &self.trials {
            match out.iter_mut().find(|a| a.label == t.record.variant) {
                Some(a) => a.trials.push(t),
                None => out.push(Arm { label: t.record.variant.clone(), trials: vec![t] }),
            }
        }
        out
    }

    /// The distinct policy kinds the trials of `arm` ran, each with its decoder where the
    /// trial recorded one (`bc (diffusion)`), joined with `+`.
    pub fn policies(arm: &Arm) -> String {
        let mut kinds: Vec<String> = arm
            .trials
            .iter()
            .filter_map(|t| {
                let kind = t.policy_kind.as_deref()?;
                Some(t.decoder.as_ref().map_or(kind.to_string(), |d| format!("{kind} ({d})")))
            })
            .collect();
        kinds.sort_unstable();
        kinds.dedup();
        kinds.join("+")
    }

    /// The action horizon of each variant whose policy is a BC policy, from the stored experiment.
    pub fn action_horizons(&self) -> BTreeMap<String, u32> {
        let variants = self.experiment.as_ref().and_then(|e| e.variants.as_ref());
        variants
            .into_iter()
            .flatten()
            .filter_map(|v| match &v.policy {
                Some(Policy::Bc { action_horizon, .. }) => Some((v.name.clone(), *action_horizon)),
                _ => None,
            })
            .collect()
    }

    /// Whether one BC checkpoint runs at two or more action horizons across the variants: an
    /// action-horizon ablation, not a comparison of policies that each predict their own chunk
    /// (a temporally ensembled variant, queried every step, is neither).
    pub fn ablates_action_horizon(&self) -> bool {
        let variants = self.experiment.as_ref().and_then(|e| e.variants.as_ref());
        let mut seen: BTreeMap<&std::path::Path, u32> = BTreeMap::new();
        for v in variants.into_iter().flatten() {
            if let Some(Policy::Bc { checkpoint, action_horizon, temporal_ensemble: None, .. }) = &v.policy {
                if seen.insert(checkpoint.as_path(), *action_horizon).is_some_and(|h| h != *action_horizon) {
                    return true;
                }
            }
        }
        false
    }

    /// The task's base speed gain (from the stored task spec).
    pub fn base_speed(&self) -> Option<f64> {
        self.task.as_ref().map(|t| t.speed.base)
    }
}

/// A store's studies, read once.
#[derive(Clone, Debug)]
pub struct Report {
    pub db: PathBuf,
    /// Every study, in creation order.
    pub studies: Vec<StudyData>,
}

impl Report {
    /// The studies named (all with none), in store order; an error for a name the store lacks.
    pub fn select(&self, names: &[String]) -> Result<Vec<&StudyData>, ReportError> {
        for n in names {
            if !self.studies.iter().any(|s| &s.name == n) {
                return Err(ReportError::UnknownStudy {
                    db: self.db.display().to_string(),
                    name: n.clone(),
                    known: self.studies.iter().map(|s| s.name.clone()).collect::<Vec<_>>().join(", "),
                });
            }
        }
        Ok(self.studies.iter().filter(|s| names.is_empty() || names.contains(&s.name)).collect())
    }
}

/// Reads every study of the store at `db`, opened read-only. Errors: a missing file, a file
/// that is not an AquaBot store, a store with no study.
pub async fn load(db: &Path) -> Result<Report, ReportError> {
    let store = AnyStore::open_read_only(db).await?;
    let result = read_all(&store).await;
    store.close().await;
    let studies = result?;
    if studies.is_empty() {
        return Err(ReportError::Empty { db: db.display().to_string() });
    }
    Ok(Report { db: db.to_path_buf(), studies })
}

async fn read_all(store: &AnyStore) -> Result<Vec<StudyData>, ReportError> {
    let mut out = Vec::new();
    for info in studies(store).await? {
        let records = store.trials(info.id).await?;
        let mut extras = trial_extras(store, info.id).await?;
        let trials = records
            .into_iter()
            .map(|record| {
                let x = extras.remove(&record.trial_id).unwrap_or_default();
                Trial { record, policy_kind: x.policy_kind, decoder: x.decoder, object_kinds: x.object_kinds }
            })
            .collect();
        let (experiment, task) = match store.study_specs(info.id).await? {
            Some(((e_path, e_text), (t_path, t_text))) => {
                let parsed =
                    aquabot_spec::experiment_from_texts(Path::new(&e_path), e_text, Path::new(&t_path), t_text);
                match parsed {
                    Ok(l) => (Some(l.experiment.spec), Some(l.task.spec)),
                    Err(e) => {
                        tracing::warn!(study = info.name, "the stored specs no longer parse: {e}");
                        (None, None)
                    }
                }
            }
            None => (None, None),
        };
        let recommendation = store.recommendation(info.id).await?;
        out.push(StudyData {
            name: info.name,
            kind: info.kind.unwrap_or_default(),
            experiment,
            task,
            trials,
            recommendation,
        });
    }
    Ok(out)
}

/// One grid point of a sweep: its label, the gain every dimension took there (tied grids), and
/// its statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    pub label: String,
    /// The one gain of all its trials' params; None for a product grid's points.
    pub gain: Option<f64>,
    pub stats: ArmStats,
}

/// The grid points of a sweep study, by gain (points without one last, in arm order).
pub fn sweep_points(s: &StudyData) -> Vec<SweepPoint> {
    let mut points: Vec<SweepPoint> = s
        .arms()
        .iter()
        .map(|arm| SweepPoint {
            label: arm.label.clone().unwrap_or_else(|| s.name.clone()),
            // An arm of a sweep over the world (`current_mps=0.15`) ran at fixed gains: it has no
            // gain of its own to be drawn against.
            gain: if arm.label.as_deref().is_some_and(is_disturbance_arm) { None } else { single_gain(&arm.trials) },
            stats: stats(&arm.trials),
        })
        .collect();
    points.sort_by(|a, b| match (a.gain, b.gain) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    points
}

/// Whether a sweep arm's label names a value of a disturbance (`current_mps=0.15`).
fn is_disturbance_arm(label: &str) -> bool {
    let name = label.split_once('=').map_or("", |(k, _)| k);
    aquabot_spec::disturbance::Disturbance::ALL.iter().any(|d| d.name() == name)
}

/// The gain shared by every param of every trial, if there is one.
fn single_gain(trials: &[&Trial]) -> Option<f64> {
    let mut values = trials.iter().flat_map(|t| t.record.params.values());
    let first = *values.next()?;
    values.all(|v| *v == first).then_some(first)
}
