//! What both backends make of the rows they read: trial records from the trial, param and
//! attribute rows, and the event a stale trial's abort records. The SQL differs by dialect; this
//! does not.

use std::collections::BTreeMap;
use std::time::Duration;

use super::{StoreError, TrialRecord, TrialState};

/// One trial's row of the history query, before its params and attributes are attached.
pub(crate) struct TrialRow {
    pub trial_id: i64,
    pub number: i64,
    pub state: String,
    pub value: Option<f64>,
    pub value_type: Option<String>,
    pub mode: Option<String>,
    pub success: Option<bool>,
    pub completion_time_s: Option<f64>,
    pub failure_reason: Option<String>,
    pub variant: Option<String>,
    pub task_name: Option<String>,
    pub seed: Option<i64>,
}

/// The trial records of `rows` (in their order), each with its params and system attributes
/// (`(trial_id, name, value)`; attribute values as stored JSON text). Optuna stores an infinite
/// value as NULL with its `value_type`.
pub(crate) fn assemble(
    rows: Vec<TrialRow>,
    params: Vec<(i64, String, f64)>,
    attrs: Vec<(i64, String, String)>,
) -> Result<Vec<TrialRecord>, StoreError> {
    let mut params_of: BTreeMap<i64, BTreeMap<String, f64>> = BTreeMap::new();
    for (id, name, value) in params {
        params_of.entry(id).or_default().insert(name, value);
    }
    let mut attrs_of: BTreeMap<i64, BTreeMap<String, serde_json::Value>> = BTreeMap::new();
    for (id, key, json) in attrs {
        let v = serde_json::from_str(&json).unwrap_or(serde_json::Value::Null);
        attrs_of.entry(id).or_default().insert(key, v);
    }
    rows.into_iter()
        .map(|r| {
            let state = TrialState::parse(&r.state)
                .ok_or_else(|| StoreError::Invalid(format!("trial {} has unknown state {}", r.trial_id, r.state)))?;
            let value = match r.value_type.as_deref() {
                Some("INF_POS") => Some(f64::INFINITY),
                Some("INF_NEG") => Some(f64::NEG_INFINITY),
                _ => r.value,
            };
            Ok(TrialRecord {
                trial_id: r.trial_id,
                number: r.number,
                state,
                params: params_of.remove(&r.trial_id).unwrap_or_default(),
                value,
                mode: r.mode,
                success: r.success,
                completion_time_s: r.completion_time_s,
                failure_reason: r.failure_reason,
                variant: r.variant,
                task_name: r.task_name,
                seed: r.seed,
                system_attrs: attrs_of.remove(&r.trial_id).unwrap_or_default(),
            })
        })
        .collect()
}

/// The `aborted` event's detail for a trial marked FAIL by `abort_stale_trials(_, silent_for)`.
pub(crate) fn abort_detail(silent_for: Option<Duration>) -> String {
    let why = match silent_for {
        None => "found RUNNING when the campaign resumed".to_string(),
        Some(g) => format!("its heartbeat stopped: none for over {:.1} s", g.as_secs_f64()),
    };
    serde_json::json!({ "reason": why }).to_string()
}

/// A recommendation's params from their stored JSON.
pub(crate) fn recommendation_params(json: &str) -> Result<BTreeMap<String, f64>, StoreError> {
    serde_json::from_str(json).map_err(|e| StoreError::Invalid(format!("a recommendation's params: {e}")))
}
