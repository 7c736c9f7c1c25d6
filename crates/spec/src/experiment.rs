//! The experiment spec: a campaign of episodes on one task (or several, for transfer), stored as
//! one Optuna-compatible study named after the experiment.

use std::collections::BTreeMap;
use std::path::PathBuf;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::common::Axis;
use super::disturbance::Disturbance;
use super::task::Policy;

/// A campaign.
///
/// ```yaml
/// name: grasping_self_learning
/// kind: self_learning
/// task: ../tasks/grasping.yaml
/// episodes: 120
/// seed: 1
/// ```
///
/// `episodes` is the budget of COMPLETE trials for `self_learning`; the number of episodes per
/// setting for `evaluate` (per variant), `sweep` (per grid point) and `transfer` (per task and arm).
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// The study name in the store: lowercase letters, digits, `_` and `-`.
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub kind: ExperimentKind,
    /// The task file, relative to this file's folder.
    pub task: PathBuf,
    pub episodes: u32,
    #[serde(default)]
    pub seed: u64,
    /// The store: an SQLite file relative to this file's folder, or a PostgreSQL database as
    /// `postgres://user@host:port/db` (`aquabot run --db` overrides it).
    #[serde(default = "store")]
    pub store: PathBuf,
    /// Replaces the task's policy for the whole campaign (its checkpoint resolved from this
    /// file's folder).
    #[serde(default)]
    pub policy: Option<Policy>,
    /// The search space (self_learning, sweep). Default: the paper's, [0.5, 3] on the task's
    /// speed dimensions.
    #[serde(default)]
    pub parameters: Option<Vec<Parameter>>,
    /// self_learning: `surrogate` (the default), or for comparison `random` search or one of
    /// Optuna's samplers (`optuna_tpe`, `optuna_gp`, `optuna_gp_constrained`, `optuna_cmaes`).
    #[serde(default)]
    pub optimizer: Option<OptimizerKind>,
    /// self_learning: how often to explore.
    #[serde(default)]
    pub exploration: Option<Exploration>,
    /// self_learning: the surrogate and its inverse optimisation.
    #[serde(default)]
    pub surrogate: Option<Surrogate>,
    /// self_learning: once the budget is met, confirm the recommendation: `episodes` episodes at
    /// the recommended speed vector and as many at base speed, paired on fresh seeds.
    #[serde(default)]
    pub confirm: Option<Confirm>,
    /// evaluate: fixed speed gains (unset axes use the task's base).
    #[serde(default)]
    pub params: Option<BTreeMap<Axis, f64>>,
    /// evaluate: policy variants, each evaluated for `episodes` (the action-horizon ablation).
    #[serde(default)]
    pub variants: Option<Vec<Variant>>,
    /// sweep: the grid.
    #[serde(default)]
    pub grid: Option<Grid>,
    /// transfer: where the learned speed vector comes from.
    #[serde(default)]
    pub source: Option<Source>,
    /// transfer: the tasks to evaluate at base speed and at the learned speed.
    #[serde(default)]
    pub tasks: Option<Vec<PathBuf>>,
    /// The rig (backend, localisation, pool cameras and their calibrations), relative to this
    /// file. Default: the simulator's built-in rig with emulated localisation.
    #[serde(default)]
    pub rig: Option<PathBuf>,
}
fn store() -> PathBuf {
    PathBuf::from("../runs/aquabot.db")
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    #[default]
    Surrogate,
    Random,
    /// Optuna's samplers (the outside anchors, through the project venv's Python): TPE, GP, GP
    /// with failed episodes as infeasible (Optuna's constrained GP), CMA-ES.
    OptunaTpe,
    OptunaGp,
    OptunaGpConstrained,
    OptunaCmaes,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ExperimentKind {
    /// Epsilon-greedy surrogate optimisation of the speed vector.
    SelfLearning,
    /// Fixed params (and optional policy variants), N episodes each, in eval mode.
    Evaluate,
    /// A grid over the speed gains: efficiency vs motor speed.
    Sweep,
    /// The best speed vector of another study, applied to other tasks, against base speed.
    Transfer,
}

impl ExperimentKind {
    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::SelfLearning => "self_learning",
            ExperimentKind::Evaluate => "evaluate",
            ExperimentKind::Sweep => "sweep",
            ExperimentKind::Transfer => "transfer",
        }
    }
}

/// One dimension of the search space.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    pub name: Axis,
    pub low: f64,
    pub high: f64,
}

/// Confirmation of a self-learning campaign's recommendation (`confirm: {episodes: 20}`): after
/// the budget, `episodes` pairs of episodes, one at the recommendation and one at base speed on
/// the same seed, drawn from a stream no demonstration, DAgger round or campaign trial uses.
/// They are recorded as trials of mode `confirm` (variant `recommended` or `base`), outside the
/// budget and unseen by the optimiser.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Confirm {
    pub episodes: u32,
}

/// Epsilon-greedy exploration: the first `initial_random` trials explore, then each trial explores
/// with probability epsilon (fixed, or decaying linearly to `epsilon_final` over the budget).
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Exploration {
    #[serde(default = "initial_random")]
    pub initial_random: u32,
    #[serde(default = "epsilon")]
    pub epsilon: f64,
    #[serde(default)]
    pub schedule: EpsilonSchedule,
    #[serde(default)]
    pub epsilon_final: Option<f64>,
}
fn initial_random() -> u32 {
    20
}
fn epsilon() -> f64 {
    0.1
}
impl Default for Exploration {
    fn default() -> Self {
        Exploration {
            initial_random: initial_random(),
            epsilon: epsilon(),
            schedule: EpsilonSchedule::Fixed,
            epsilon_final: None,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EpsilonSchedule {
    #[default]
    Fixed,
    LinearDecay,
}

/// The neural surrogate and its inverse optimisation. Fields left out take the chosen variant's
/// defaults: `failure_aware` (the default) an ensemble of 4 classifiers of success beside an
/// ensemble of 4 time regressions (hidden 128, 400 iterations, batch 16) fitted to the successes,
/// minimising the expected value with failures at their value, candidates around the 8 best
/// trials (`restarts`; `ascent_steps` candidates each); `paper` the paper's (3 layers, hidden 512, AdamW lr 0.01 wd 0.1, Huber, 1000
/// iterations, batch 8, 32 random starts); `authors_code` the authors' published code (200
/// iterations, L1, batch max(8, N/5), one start at the centre, 50 SGD steps); `aquabot` the previous default (an
/// ensemble of 4, hidden 128, 400 iterations, batch 16, starts at the best trials and at random,
/// a trust region around the data, and a penalty on the ensemble's spread).
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Surrogate {
    /// `failure_aware` (the default), `aquabot` (the previous default), `paper` (as written) or
    /// `authors_code` (as published).
    #[serde(default)]
    pub variant: SurrogateVariant,
    /// Linear layers in the MLP.
    #[serde(default)]
    pub layers: Option<u32>,
    #[serde(default)]
    pub hidden: Option<u32>,
    #[serde(default)]
    pub lr: Option<f64>,
    #[serde(default)]
    pub weight_decay: Option<f64>,
    #[serde(default)]
    pub loss: Option<Loss>,
    #[serde(default)]
    pub iterations: Option<u32>,
    #[serde(default)]
    pub batch_size: Option<u32>,
    /// Starting points of the inverse optimisation.
    #[serde(default)]
    pub restarts: Option<u32>,
    /// Gradient steps per start.
    #[serde(default)]
    pub ascent_steps: Option<u32>,
    #[serde(default)]
    pub ascent_lr: Option<f64>,
    /// Members of the ensemble.
    #[serde(default)]
    pub ensemble: Option<u32>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SurrogateVariant {
    /// The default: the chance of success and the time given success modelled apart.
    #[default]
    FailureAware,
    /// The previous default: one regression of the value, ensemble, trust region.
    Aquabot,
    Paper,
    AuthorsCode,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    #[default]
    Huber,
    L1,
    Mse,
}

/// A named variant of an evaluate campaign: another policy (the action-horizon ablation), or
/// only some of the task's objects (trash sorting per category, Table II), or both.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    /// Default: the experiment's `policy`, else the task's (a checkpoint is resolved from the
    /// experiment's folder).
    #[serde(default)]
    pub policy: Option<Policy>,
    /// Keep only the objects of these categories in the scene (with `spawn: one_of`, each
    /// episode draws among them).
    #[serde(default)]
    pub categories: Option<Vec<String>>,
}

/// A sweep grid: every listed dimension takes the same gain at each point (`tied`), or the
/// Cartesian product of `values` over the dimensions (`product`). With `disturbance`, the values
/// are of that number of the task's world instead, at the speed gains of `params`:
///
/// ```yaml
/// grid: {disturbance: current_mps, values: [0.0, 0.05, 0.10, 0.15]}
/// ```
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    pub values: Vec<f64>,
    /// Default: the task's speed dimensions.
    #[serde(default)]
    pub dimensions: Option<Vec<Axis>>,
    #[serde(default)]
    pub mode: GridMode,
    /// Sweep this number of the task's world instead of the gains.
    #[serde(default)]
    pub disturbance: Option<Disturbance>,
    /// With `disturbance: object_mass_kg`: the object whose mass it is (default: every object).
    #[serde(default)]
    pub object: Option<String>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum GridMode {
    #[default]
    Tied,
    Product,
}

/// Where a transfer experiment takes its speed vector from.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// The study (experiment name) the speed vector is taken from.
    pub study: String,
    /// Its store, relative to this file (default: this experiment's store); opened read-only.
    #[serde(default)]
    pub store: Option<PathBuf>,
    /// Which of its settings: `best_trial` (the default) or `surrogate`.
    #[serde(default)]
    pub pick: Pick,
}

/// How a transfer chooses the speed vector of its source study.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Pick {
    /// The params of the fastest successful COMPLETE trial: one episode, so it may be a lucky one.
    #[default]
    BestTrial,
    /// The minimum of the default surrogate fitted to every COMPLETE trial (failures at their
    /// recorded value), found as an exploit step finds it: what the whole history says is fastest.
    Surrogate,
}
