//! Optuna's samplers as an [`Optimizer`], the outside anchor the default is measured against.
//!
//! A Python child process (the project venv's, which has optuna) runs `python/optuna_bridge.py`;
//! each suggestion sends it the study's COMPLETE trials and a seed derived from the trial
//! number, and it rebuilds an in-memory Optuna study from them and asks its sampler. So Optuna's
//! suggestions, like ours, follow from the stored history and the seed alone: a resumed campaign
//! or `aquabot ask` gets the same params. The child is started on the first suggestion and lives
//! as long as the optimiser.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use super::{trial_seed, Axis, LearnError, Optimizer, Parameter, Suggestion, TrialMode, TrialRecord};
use aquabot_spec::experiment::OptimizerKind;
use aquabot_store::TrialState;

const BRIDGE: &str = include_str!("../python/optuna_bridge.py");

/// Trials Optuna's samplers draw at random before they model (their `n_startup_trials` default).
const STARTUP_TRIALS: i64 = 10;

/// The Optuna sampler an [`OptimizerKind`] names, as the bridge spells it.
pub fn sampler_name(kind: OptimizerKind) -> Option<&'static str> {
    Some(match kind {
        OptimizerKind::OptunaTpe => "tpe",
        OptimizerKind::OptunaGp => "gp",
        OptimizerKind::OptunaGpConstrained => "gp_constrained",
        OptimizerKind::OptunaCmaes => "cmaes",
        OptimizerKind::Surrogate | OptimizerKind::Random => return None,
    })
}

/// The Python that runs the bridge: `AQUABOT_PYTHON`, else the active venv's, else the project
/// venv in the working directory (`.venv`, which bootstrap.sh makes), else `python3`.
fn python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("AQUABOT_PYTHON") {
        return p.into();
    }
    let venvs = std::env::var_os("VIRTUAL_ENV").map(std::path::PathBuf::from).into_iter().chain(Some(".venv".into()));
    for v in venvs {
        let p = v.join("bin/python");
        if p.exists() {
            return p;
        }
    }
    "python3".into()
}

struct Bridge {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One of Optuna's samplers over the search space, seeded per trial number.
pub struct OptunaOptimizer {
    pub space: Vec<Parameter>,
    pub seed: u64,
    /// The bridge's name for the sampler (see [`sampler_name`]).
    pub sampler: &'static str,
    /// The Python that runs the bridge (default: `AQUABOT_PYTHON`, the active venv's, `python3`).
    pub python: std::path::PathBuf,
    bridge: Option<Bridge>,
}

impl OptunaOptimizer {
    pub fn new(space: Vec<Parameter>, seed: u64, sampler: &'static str) -> Self {
        OptunaOptimizer { space, seed, sampler, python: python(), bridge: None }
    }

    /// The same sampler, its bridge run by `python`.
    pub fn with_python(self, python: std::path::PathBuf) -> Self {
        OptunaOptimizer { python, bridge: None, ..self }
    }

    fn bridge(&mut self) -> Result<&mut Bridge, LearnError> {
        if self.bridge.is_none() {
            let py = &self.python;
            let mut child = Command::new(py)
                .arg("-c")
                .arg(BRIDGE)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .map_err(|e| LearnError::Bridge(format!("cannot start {} for Optuna: {e}", py.display())))?;
            let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
                return Err(LearnError::Bridge("the Optuna bridge has no pipes".into()));
            };
            self.bridge = Some(Bridge { child, stdin, stdout: BufReader::new(stdout) });
        }
        Ok(self.bridge.as_mut().expect("started above"))
    }
}

impl Optimizer for OptunaOptimizer {
    fn suggest(&mut self, history: &[TrialRecord], trial_number: i64) -> Result<Suggestion, LearnError> {
        let trials: Vec<serde_json::Value> = history
            .iter()
            .filter(|t| t.state == TrialState::Complete)
            .filter_map(|t| {
                let v = t.value.filter(|v| v.is_finite())?;
                Some(serde_json::json!({"params": t.params, "value": v, "success": t.success.unwrap_or(true)}))
            })
            .collect();
        // Optuna's seeds are 32-bit.
        let seed = trial_seed(self.seed, trial_number) & 0xFFFF_FFFF;
        let space: Vec<serde_json::Value> = self
            .space
            .iter()
            .map(|p| serde_json::json!({"name": p.name.name(), "low": p.low, "high": p.high}))
            .collect();
        let req = serde_json::json!({"sampler": self.sampler, "seed": seed, "space": space, "trials": trials});
        let b = self.bridge()?;
        let broken = |e: std::io::Error| LearnError::Bridge(format!("the Optuna bridge: {e}"));
        writeln!(b.stdin, "{req}").and_then(|_| b.stdin.flush()).map_err(broken)?;
        let mut line = String::new();
        if b.stdout.read_line(&mut line).map_err(broken)? == 0 {
            self.bridge = None;
            return Err(LearnError::Bridge("the Optuna bridge exited (is optuna in the venv?)".into()));
        }
        let reply: serde_json::Value = serde_json::from_str(&line)
            .map_err(|e| LearnError::Bridge(format!("the Optuna bridge replied {line:?}: {e}")))?;
        if let Some(err) = reply.get("error") {
            return Err(LearnError::Bridge(format!("Optuna: {err}")));
        }
        let params = self
            .space
            .iter()
            .map(|p| {
                reply["params"][p.name.name()]
                    .as_f64()
                    .map(|v| (p.name, v))
                    .ok_or_else(|| LearnError::Bridge(format!("Optuna gave no value for {}", p.name.name())))
            })
            .collect::<Result<Vec<(Axis, f64)>, _>>()?;
        let mode = if trial_number < STARTUP_TRIALS { TrialMode::Explore } else { TrialMode::Exploit };
        let attrs = BTreeMap::from([("sampler".to_string(), serde_json::json!(format!("optuna_{}", self.sampler)))]);
        Ok(Suggestion { params, mode, attrs })
    }
}
