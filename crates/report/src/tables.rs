//! The paper's Tables I to V, mapped onto what a store holds, plus a self-learning summary and
//! the numbers behind Fig. 6. Which study feeds which table is decided by [`role`] alone: the
//! study's kind, its task's name and its variants, all read from the store.
//!
//! Counts are of COMPLETE trials (FAIL trials could not be judged and are left out); times are
//! the mean and population std of the completion time of the successes, in seconds, to 2 decimals.

use std::collections::BTreeSet;

use super::data::{stats, sweep_points, Arm, ArmStats, StudyData, Trial};
use aquabot_store::TrialState;

/// The task whose evaluate studies make Table II (per-category sorting success).
pub const SORTING_TASK: &str = "trash_sorting";
/// The task whose evaluate studies make Table III (rescue success).
pub const RESCUE_TASK: &str = "rescue_retrieval";

/// Which table a study's rows go to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Table I: an `evaluate` study on any task but sorting and rescue, one row per variant.
    Evaluation,
    /// Table II: an `evaluate` study on `trash_sorting` (rows need `scene` events).
    Sorting,
    /// Table III: an `evaluate` study on `rescue_retrieval`.
    Rescue,
    /// Table IV: an `evaluate` study whose variants run one BC checkpoint at different action
    /// horizons.
    ActionHorizon,
    /// Table V: a `transfer` study.
    Transfer,
    /// The self-learning summary and a Fig. 5 learning curve.
    SelfLearning,
    /// The Fig. 6 data and figure.
    Sweep,
    /// A study AquaBot did not create: in no table.
    Unknown,
}

/// The role of a study (see [`Role`]); the action-horizon test comes before the task's name.
pub fn role(s: &StudyData) -> Role {
    match s.kind.as_str() {
        "self_learning" => Role::SelfLearning,
        "sweep" => Role::Sweep,
        "transfer" => Role::Transfer,
        "evaluate" => {
            if s.ablates_action_horizon() {
                Role::ActionHorizon
            } else {
                match s.task_name() {
                    Some(SORTING_TASK) => Role::Sorting,
                    Some(RESCUE_TASK) => Role::Rescue,
                    _ => Role::Evaluation,
                }
            }
        }
        _ => Role::Unknown,
    }
}

/// A table: Markdown in the report file, the same cells on the terminal.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// A stable key: `table1` .. `table5`, `self_learning`, `confirmation`, `fig6`.
    pub key: &'static str,
    pub title: String,
    /// Where the rows come from.
    pub source: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    fn new(key: &'static str, title: &str, source: &str, header: &[&str]) -> Self {
        Table {
            key,
            title: title.into(),
            source: source.into(),
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// A Markdown section: `## title`, the source line, then the table.
    pub fn markdown(&self) -> String {
        let line = |cells: &[String]| {
            format!("| {} |\n", cells.iter().map(|c| c.replace('|', "\\|")).collect::<Vec<_>>().join(" | "))
        };
        let mut out = format!("## {}\n\n{}\n\n", self.title, self.source);
        out += &line(&self.header);
        out += &line(&self.header.iter().map(|_| "---".to_string()).collect::<Vec<_>>());
        for r in &self.rows {
            out += &line(r);
        }
        out
    }
}

/// Seconds to 2 decimals, `-` for none.
pub fn fmt_s(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.2}"))
}

/// `successes/COMPLETE`.
pub fn fmt_success(s: &ArmStats) -> String {
    format!("{}/{}", s.successes, s.n)
}

/// Speed gains as `surge 1.25, sway 0.80`.
pub fn fmt_params(p: &std::collections::BTreeMap<String, f64>) -> String {
    p.iter().map(|(k, v)| format!("{k} {v:.2}")).collect::<Vec<_>>().join(", ")
}

fn label(arm: &Arm) -> String {
    arm.label.clone().unwrap_or_else(|| "-".into())
}

/// The cells success, mean time, std of a set of trials.
fn outcome_cells(s: &ArmStats) -> [String; 3] {
    [fmt_success(s), fmt_s(s.time_s.map(|t| t.0)), fmt_s(s.time_s.map(|t| t.1))]
}

/// One row per arm of every study of `role`: study, variant, `extra(study, arm)`, policy,
/// success, mean time, std.
fn arm_table(
    mut t: Table,
    studies: &[&StudyData],
    role_wanted: Role,
    extra: &dyn Fn(&StudyData, &Arm) -> Vec<String>,
) -> Option<Table> {
    for s in studies.iter().filter(|s| role(s) == role_wanted) {
        for arm in s.arms() {
            let mut row = vec![s.name.clone(), label(&arm)];
            row.extend(extra(s, &arm));
            row.push(StudyData::policies(&arm));
            row.extend(outcome_cells(&stats(&arm.trials)));
            t.rows.push(row);
        }
    }
    (!t.rows.is_empty()).then_some(t)
}

/// Table I: every arm of the evaluation studies.
pub fn table1(studies: &[&StudyData]) -> Option<Table> {
    let t = Table::new(
        "table1",
        "Table I. Object grasping performance",
        "Rows: every variant of the `evaluate` studies on tasks other than trash_sorting and \
         rescue_retrieval (action-horizon ablations are Table IV). Success: successes/COMPLETE trials; \
         times: completion time of the successes.",
        &["study", "variant", "task", "policy", "success", "mean time (s)", "std (s)"],
    );
    arm_table(t, studies, Role::Evaluation, &|s, _| vec![s.task_name().unwrap_or("-").to_string()])
}

/// Table II: success per object category of the sorting studies, from each trial's `scene`
/// event; None when no sorting trial has one.
pub fn table2(studies: &[&StudyData]) -> Option<Table> {
    let sorting: Vec<&&StudyData> = studies.iter().filter(|s| role(s) == Role::Sorting).collect();
    let categories: BTreeSet<&str> =
        sorting.iter().flat_map(|s| s.trials.iter().flat_map(|t| t.object_kinds.iter().map(|k| k.as_str()))).collect();
    if categories.is_empty() {
        return None;
    }
    let mut header = vec!["study", "variant", "policy"];
    header.extend(categories.iter().copied());
    header.push("all");
    let mut t = Table::new(
        "table2",
        "Table II. Trash sorting performance per object category",
        "Rows: every variant of the `evaluate` studies on trash_sorting; a trial counts for the \
         category (`kind`) of each object its `scene` event lists. Cells: successes/COMPLETE trials.",
        &header,
    );
    for s in sorting {
        for arm in s.arms() {
            let mut row = vec![s.name.clone(), label(&arm), StudyData::policies(&arm)];
            for c in &categories {
                let of: Vec<_> = arm.trials.iter().copied().filter(|t| t.object_kinds.iter().any(|k| k == c)).collect();
                row.push(fmt_success(&stats(&of)));
            }
            row.push(fmt_success(&stats(&arm.trials)));
            t.rows.push(row);
        }
    }
    Some(t)
}

/// Table III: success of the rescue studies.
pub fn table3(studies: &[&StudyData]) -> Option<Table> {
    let t = Table::new(
        "table3",
        "Table III. Rescue retrieval success",
        "Rows: every variant of the `evaluate` studies on rescue_retrieval.",
        &["study", "variant", "policy", "success", "mean time (s)", "std (s)"],
    );
    arm_table(t, studies, Role::Rescue, &|_, _| Vec::new())
}

/// Table IV: the action-horizon ablations, one row per variant.
pub fn table4(studies: &[&StudyData]) -> Option<Table> {
    let t = Table::new(
        "table4",
        "Table IV. Performance vs action horizon",
        "Rows: every variant of the `evaluate` studies whose variants are BC policies with different \
         `action_horizon`s (read from the experiment spec the store keeps).",
        &["study", "variant", "action horizon", "task", "policy", "success", "mean time (s)", "std (s)"],
    );
    arm_table(t, studies, Role::ActionHorizon, &|s, arm| {
        let h = arm.label.as_ref().and_then(|l| s.action_horizons().get(l).copied());
        vec![h.map_or("-".into(), |h| h.to_string()), s.task_name().unwrap_or("-").to_string()]
    })
}

/// Table V: per transfer study and task, base speed against the learned speed.
pub fn table5(studies: &[&StudyData]) -> Option<Table> {
    let mut t = Table::new(
        "table5",
        "Table V. Learned speed on other tasks",
        "Rows: every task of the `transfer` studies (arms `TASK/base` and `TASK/learned`); change: \
         learned mean time against base mean time (negative is faster).",
        &[
            "study",
            "task",
            "source study",
            "base success",
            "base mean time (s)",
            "learned success",
            "learned mean time (s)",
            "change",
            "learned params",
        ],
    );
    for s in studies.iter().filter(|s| role(s) == Role::Transfer) {
        let arms = s.arms();
        let source = s.experiment.as_ref().and_then(|e| e.source.as_ref()).map_or("-".into(), |x| x.study.clone());
        let mut tasks: Vec<&str> = Vec::new();
        for a in &arms {
            if let Some((task, _)) = a.label.as_deref().and_then(|l| l.rsplit_once('/')) {
                if !tasks.contains(&task) {
                    tasks.push(task);
                }
            }
        }
        for task in tasks {
            let arm = |which: &str| arms.iter().find(|a| a.label.as_deref() == Some(&format!("{task}/{which}")));
            let (base, learned) = (arm("base"), arm("learned"));
            let base_s = stats(base.map_or(&[][..], |a| &a.trials));
            let learned_s = stats(learned.map_or(&[][..], |a| &a.trials));
            let change = match (base_s.time_s, learned_s.time_s) {
                (Some((b, _)), Some((l, _))) if b > 0.0 => format!("{:+.1}%", 100.0 * (l - b) / b),
                _ => "-".into(),
            };
            let params = learned
                .and_then(|a| a.trials.iter().find(|t| t.record.state == TrialState::Complete))
                .map_or("-".into(), |t| fmt_params(&t.record.params));
            t.rows.push(vec![
                s.name.clone(),
                task.to_string(),
                source.clone(),
                fmt_success(&base_s),
                fmt_s(base_s.time_s.map(|x| x.0)),
                fmt_success(&learned_s),
                fmt_s(learned_s.time_s.map(|x| x.0)),
                change,
                params,
            ]);
        }
    }
    (!t.rows.is_empty()).then_some(t)
}

/// The self-learning studies: trials, successes, the best trial and the mean objective value
/// over the first and the last `window` COMPLETE trials.
pub fn self_learning(studies: &[&StudyData], window: usize) -> Option<Table> {
    let first = format!("first-{window} mean value");
    let last = format!("last-{window} mean value");
    let mut t = Table::new(
        "self_learning",
        "Self-learning summary",
        "Rows: the `self_learning` studies. Best: the fastest successful COMPLETE trial; mean value: \
         the objective (completion time, failures at the task's failure value) over the first and the \
         last COMPLETE trials.",
        &["study", "task", "policy", "trials", "success", "best time (s)", "best params", &first, &last],
    );
    for s in studies.iter().filter(|s| role(s) == Role::SelfLearning) {
        let all: Vec<_> = s.learning_trials();
        let complete: Vec<_> = all.iter().copied().filter(|t| t.record.state == TrialState::Complete).collect();
        let best = complete
            .iter()
            .filter(|t| t.record.success == Some(true))
            .filter_map(|t| t.record.completion_time_s.map(|c| (c, t)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let w = window.min(complete.len());
        let mean_value = |ts: &[&Trial]| fmt_s(stats(ts).value.map(|v| v.0));
        t.rows.push(vec![
            s.name.clone(),
            s.task_name().unwrap_or("-").to_string(),
            StudyData::policies(&Arm { label: None, trials: all.clone() }),
            complete.len().to_string(),
            fmt_success(&stats(&all)),
            fmt_s(best.map(|b| b.0)),
            best.map_or("-".into(), |b| fmt_params(&b.1.record.params)),
            mean_value(&complete[..w]),
            mean_value(&complete[complete.len() - w..]),
        ]);
    }
    (!t.rows.is_empty()).then_some(t)
}

/// The recommendation of each self-learning study, and its confirmation against base speed:
/// paired episodes on the same fresh seeds.
pub fn confirmation(studies: &[&StudyData]) -> Option<Table> {
    let mut t = Table::new(
        "confirmation",
        "Recommendation, confirmed",
        "Rows: the `self_learning` studies with a recorded recommendation (the failure-aware model's \
         minimum of the expected value over the study's trials, not its luckiest trial) and the \
         `confirm` episodes run at it and at base speed, in pairs sharing a seed. Faster: the change \
         in mean completion time of the successes.",
        &[
            "study",
            "from trials",
            "recommended params",
            "predicted (s)",
            "recommended success",
            "recommended time (s)",
            "base success",
            "base time (s)",
            "faster",
        ],
    );
    for s in studies.iter().filter(|s| role(s) == Role::SelfLearning) {
        let Some(r) = &s.recommendation else { continue };
        let (rec, base) = match s.confirmation() {
            Some([a, b]) => (Some(stats(&a.trials)), Some(stats(&b.trials))),
            None => (None, None),
        };
        let time = |x: &Option<ArmStats>| fmt_s(x.as_ref().and_then(|s| s.time_s.map(|t| t.0)));
        let success = |x: &Option<ArmStats>| x.as_ref().map_or("-".into(), fmt_success);
        let faster = match (rec.as_ref().and_then(|s| s.time_s), base.as_ref().and_then(|s| s.time_s)) {
            (Some(a), Some(b)) => format!("{:.0} %", 100.0 * (1.0 - a.0 / b.0)),
            _ => "-".into(),
        };
        t.rows.push(vec![
            s.name.clone(),
            r.trials_used.to_string(),
            fmt_params(&r.params),
            fmt_s(r.predicted_value),
            success(&rec),
            time(&rec),
            success(&base),
            time(&base),
            faster,
        ]);
    }
    (!t.rows.is_empty()).then_some(t)
}

/// The numbers behind Fig. 6: per sweep study and grid point.
pub fn sweep(studies: &[&StudyData]) -> Option<Table> {
    let mut t = Table::new(
        "fig6",
        "Fig. 6 data. Efficiency vs motor speed",
        "Rows: every grid point of the `sweep` studies, by gain.",
        &["study", "grid point", "gain", "success", "mean time (s)", "std (s)"],
    );
    for s in studies.iter().filter(|s| role(s) == Role::Sweep) {
        for p in sweep_points(s) {
            let mut row = vec![s.name.clone(), p.label.clone(), p.gain.map_or("-".into(), |g| format!("{g}"))];
            row.extend(outcome_cells(&p.stats));
            t.rows.push(row);
        }
    }
    (!t.rows.is_empty()).then_some(t)
}

/// Every table the selected studies have data for, in the paper's order.
pub fn all(selected: &[&StudyData], window: usize) -> Vec<Table> {
    [
        table1(selected),
        table2(selected),
        table3(selected),
        table4(selected),
        table5(selected),
        self_learning(selected, window),
        confirmation(selected),
        sweep(selected),
    ]
    .into_iter()
    .flatten()
    .collect()
}
