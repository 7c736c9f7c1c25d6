//! The spec language: serde types of task, experiment and rig YAML, their validation, JSON Schema.
//!
//! Loading runs in phases and stops at the first that fails, before anything moves or is written:
//! 1. parse: YAML syntax and types, with unknown fields rejected ([`yaml`]);
//! 2. static checks: ranges, names, references between fields ([`check`]);
//! 3. references to other files: the experiment's task (and transfer tasks) exist and validate.
//!
//! Checks that need the world (a checkpoint produced later by training, the robot offering the
//! cameras a policy needs) belong to whoever is about to use it, not here.
//!
//! Every error is a [`SpecError`] printed as `file:line:column: field.path: message`.
//! This module does no I/O beyond reading the spec files themselves.

pub mod check;
pub mod common;
pub mod disturbance;
pub mod experiment;
pub mod rig;
pub mod task;
pub mod yaml;

use std::fmt;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use common::{Axis, Region, Vec3};
pub use experiment::{ExperimentKind, ExperimentSpec, Parameter};
pub use rig::RigSpec;
pub use task::TaskSpec;

/// One problem in a spec file, located.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecError {
    pub file: PathBuf,
    pub line: usize,
    pub column: usize,
    /// The field path, e.g. `scene.objects[0].mass_kg`, or `(document)`.
    pub path: String,
    pub message: String,
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: {}: {}", self.file.display(), self.line, self.column, self.path, self.message)
    }
}

/// All problems found in one load (parse errors stop at the first; static checks report all).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct SpecErrors(pub Vec<SpecError>);

impl fmt::Display for SpecErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl SpecErrors {
    fn one(file: &Path, line: usize, column: usize, path: &str, message: impl Into<String>) -> Self {
        SpecErrors(vec![SpecError {
            file: file.to_path_buf(),
            line,
            column,
            path: path.to_string(),
            message: message.into(),
        }])
    }
}

/// A spec as loaded: the typed value plus what the store records about its source.
#[derive(Clone, Debug)]
pub struct Loaded<T> {
    pub spec: T,
    /// The file it came from, as given.
    pub path: PathBuf,
    /// The exact text, stored with every trial so a campaign can be re-read later.
    pub text: String,
    /// SHA-256 of `text`, hex.
    pub sha256: String,
}

impl<T> Loaded<T> {
    /// The folder relative paths in this spec are resolved against.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir().join(p)
        }
    }
}

/// An experiment with everything it references, all validated.
#[derive(Clone, Debug)]
pub struct LoadedExperiment {
    pub experiment: Loaded<ExperimentSpec>,
    pub task: Loaded<TaskSpec>,
    /// The tasks of a transfer experiment.
    pub transfer_tasks: Vec<Loaded<TaskSpec>>,
    /// The rig it names (`rig:`), if any; without one the simulator's built-in rig is used.
    pub rig: Option<Loaded<RigSpec>>,
}

impl LoadedExperiment {
    /// What of the experiment needs a native library to run, if anything (the greatest need):
    /// a learned policy kind of its own or of a variant, or its tasks' needs
    /// ([`TaskSpec::native_need`]). (What its rig needs is the robot factory's to say.)
    pub fn native_need(&self) -> Option<task::NativeNeed> {
        let e = &self.experiment.spec;
        let mut own = e.policy.iter().chain(e.variants.iter().flatten().filter_map(|v| v.policy.as_ref()));
        if let Some(p) = own.find(|p| p.is_learned()) {
            let why = format!("experiment `{}`: policy kind `{}`", e.name, p.kind());
            return Some(task::NativeNeed { lib: task::NativeLib::Libtorch, why });
        }
        std::iter::once(&self.task)
            .chain(&self.transfer_tasks)
            .filter_map(|t| t.spec.native_need())
            .max_by_key(|n| n.lib)
    }
    /// The store path the experiment names, resolved against its folder.
    /// The store the experiment names: its SQLite file resolved against the experiment's folder,
    /// or a PostgreSQL URL (`postgres://...`) as written.
    pub fn store_path(&self) -> PathBuf {
        let store = &self.experiment.spec.store;
        match store.to_str() {
            Some(url) if url.starts_with("postgres://") || url.starts_with("postgresql://") => store.clone(),
            _ => self.experiment.resolve(store),
        }
    }
    /// The search space: the experiment's parameters, or [0.5, 3] on the task's speed dimensions.
    pub fn parameter_space(&self) -> Vec<Parameter> {
        match &self.experiment.spec.parameters {
            Some(p) => p.clone(),
            None => {
                self.task.spec.speed.dimensions.iter().map(|&name| Parameter { name, low: 0.5, high: 3.0 }).collect()
            }
        }
    }
}

/// Which kind of spec a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpecKind {
    Task,
    Experiment,
    Rig,
}

impl SpecKind {
    pub fn name(self) -> &'static str {
        match self {
            SpecKind::Task => "task",
            SpecKind::Experiment => "experiment",
            SpecKind::Rig => "rig",
        }
    }
}

fn read(path: &Path) -> Result<String, SpecErrors> {
    std::fs::read_to_string(path)
        .map_err(|e| SpecErrors::one(path, 1, 1, "(document)", format!("cannot read the file: {e}")))
}

/// Parses YAML that must be a mapping of fields (every spec file is).
fn parse_mapping(path: &Path, text: &str) -> Result<yaml::Node, SpecErrors> {
    let root = yaml::parse(text).map_err(|e| located(path, e, None))?;
    if !matches!(root.value, yaml::Value::Map(_)) {
        return Err(SpecErrors::one(
            path,
            root.mark.line,
            root.mark.column,
            "(document)",
            "a spec file must be a mapping of fields",
        ));
    }
    Ok(root)
}

fn parse_typed<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<(T, yaml::Node), SpecErrors> {
    let root = parse_mapping(path, text)?;
    let value: T = yaml::from_node(&root).map_err(|e| located(path, e, Some(&root)))?;
    Ok((value, root))
}

fn located(path: &Path, e: yaml::YamlError, root: Option<&yaml::Node>) -> SpecErrors {
    let mark = e.mark.or_else(|| root.map(|r| r.locate(&e.path))).unwrap_or(yaml::Mark { line: 1, column: 1 });
    SpecErrors::one(path, mark.line, mark.column, &e.path.to_string(), e.message)
}

fn sha256_hex(text: &str) -> String {
    hex::encode(Sha256::digest(text.as_bytes()))
}

/// The SHA-256 of a file's bytes, hex, read in a stream: how a checkpoint or a dataset is
/// identified in what was recorded about it.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    let mut hasher = Sha256::new();
    std::io::copy(&mut std::fs::File::open(path)?, &mut hasher)?;
    Ok(hex::encode(hasher.finalize()))
}

/// Reads a YAML data file (not a spec: e.g. a rig survey) into `T`, with the same located
/// errors as specs.
pub fn load_data<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SpecErrors> {
    let text = read(path)?;
    parse_typed(path, &text).map(|(v, _)| v)
}

/// Loads and checks a task file.
pub fn load_task(path: &Path) -> Result<Loaded<TaskSpec>, SpecErrors> {
    let text = read(path)?;
    task_from_text(path, text)
}

/// What a workflow that runs `task` on `rig` outside a campaign asks of a real vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnRig {
    /// A person drives (`aquabot teleop`): the task's policy is not run, and the recorded
    /// cameras (top and front) must be streamed.
    Teleop,
    /// The task's demonstrator drives (`aquabot demos collect`, DAgger's labels).
    Demonstrations,
    /// The task's own policy runs one episode (`aquabot episode --rig`).
    Episode,
}

/// Checks that `task` can run on `rig` as `what` asks, before anything moves: nothing to check
/// on the simulator; on a real vehicle, what [`check::RealVehicle`] refuses, each error at its
/// field in the task (or the rig).
pub fn task_on_rig(task: &Loaded<TaskSpec>, rig: &Loaded<RigSpec>, what: OnRig) -> Result<(), SpecErrors> {
    if rig.spec.backend == rig::RigBackend::Sim {
        return Ok(());
    }
    let onboard: Vec<task::CameraName> = rig.spec.onboard_cameras.iter().map(|o| o.camera).collect();
    let vehicle = check::RealVehicle::new(&rig.spec, &rig.path);
    let (_, task_root): (TaskSpec, _) = parse_typed(&task.path, &task.text)?;
    let mut c = check::Checker::new(&task.path, &task_root);
    vehicle.task(&mut c, &task.spec, what != OnRig::Episode);
    if what == OnRig::Demonstrations {
        match &task.spec.training.demonstrator {
            Some(d) => vehicle.policy(&mut c, "training.demonstrator", d),
            None => vehicle.policy(&mut c, "policy", &task.spec.policy),
        }
    }
    c.finish()?;
    if what == OnRig::Teleop {
        let (_, rig_root): (RigSpec, _) = parse_typed(&rig.path, &rig.text)?;
        let mut c = check::Checker::new(&rig.path, &rig_root);
        for cam in [task::CameraName::Top, task::CameraName::Front] {
            if !onboard.contains(&cam) {
                c.error(
                    "onboard_cameras",
                    format!(
                        "demonstrations record the top and front cameras (behaviour cloning learns from them); add the vehicle's `{}` camera",
                        cam.name()
                    ),
                );
            }
        }
        c.finish()?;
    }
    Ok(())
}

/// Labelled training frames (`aquabot classifier collect`) are the simulator's: their labels are
/// its knowledge of the object it put in the jaws. A real vehicle's rig is an error at its
/// `backend`.
pub fn labelled_frames_on_rig(rig: &Loaded<RigSpec>) -> Result<(), SpecErrors> {
    if rig.spec.backend == rig::RigBackend::Sim {
        return Ok(());
    }
    let (_, root): (RigSpec, _) = parse_typed(&rig.path, &rig.text)?;
    let mut c = check::Checker::new(&rig.path, &root);
    c.error(
        "backend",
        format!(
            "classifier collect labels each frame with the object the simulator put in the jaws, which a real vehicle (`{}`) cannot know: \
             save labelled images of your own as OUT/<category>/*.png and run `aquabot classifier train`",
            rig.spec.backend.name()
        ),
    );
    c.finish()
}

/// Checks a task given as text (e.g. as stored with a study); `path` names it in errors.
pub fn task_from_text(path: &Path, text: String) -> Result<Loaded<TaskSpec>, SpecErrors> {
    let (spec, root): (TaskSpec, _) = parse_typed(path, &text)?;
    let mut c = check::Checker::new(path, &root);
    check::task(&mut c, &spec);
    c.finish()?;
    Ok(Loaded { spec, path: path.to_path_buf(), sha256: sha256_hex(&text), text })
}

/// Checks `training` (a task's settings with a command's overrides) as the task file's own
/// `training` section is checked; errors point into that file's section.
pub fn check_training(task: &Loaded<TaskSpec>, training: &task::Training) -> Result<(), SpecErrors> {
    let (_, root): (TaskSpec, _) = parse_typed(&task.path, &task.text)?;
    let mut c = check::Checker::new(&task.path, &root);
    check::training(&mut c, training);
    c.finish()
}

/// Loads and checks an experiment file and every task it references.
pub fn load_experiment(path: &Path) -> Result<LoadedExperiment, SpecErrors> {
    let text = read(path)?;
    let (experiment, root) = experiment_checked(path, text)?;
    let task = load_referenced_task(&experiment, &root, "task", &experiment.spec.task)?;
    let mut transfer_tasks = Vec::new();
    for (i, t) in experiment.spec.tasks.iter().flatten().enumerate() {
        transfer_tasks.push(load_referenced_task(&experiment, &root, &format!("tasks[{i}]"), t)?);
    }
    let rig = match &experiment.spec.rig {
        Some(rel) => Some(load_referenced(&experiment, &root, "rig", rel, "rig", load_rig)?),
        None => None,
    };
    if let Some(r) = rig.as_ref().filter(|r| r.spec.backend != rig::RigBackend::Sim) {
        let vehicle = check::RealVehicle::new(&r.spec, &r.path);
        // The experiment's own policies first: they replace the task's.
        let mut c = check::Checker::new(&experiment.path, &root);
        let e = &experiment.spec;
        if let Some(pol) = &e.policy {
            vehicle.policy(&mut c, "policy", pol);
        }
        for (i, v) in e.variants.iter().flatten().enumerate() {
            if let Some(pol) = &v.policy {
                vehicle.policy(&mut c, &format!("variants[{i}].policy"), pol);
            }
        }
        c.finish()?;
        let replaced = match &e.variants {
            Some(vs) if !vs.is_empty() => vs.iter().all(|v| v.policy.is_some() || e.policy.is_some()),
            _ => e.policy.is_some(),
        };
        for t in std::iter::once(&task).chain(&transfer_tasks) {
            let (_, task_root): (TaskSpec, _) = parse_typed(&t.path, &t.text)?;
            let mut c = check::Checker::new(&t.path, &task_root);
            vehicle.task(&mut c, &t.spec, replaced);
            c.finish()?;
        }
    }
    let mut loaded = with_task(experiment, &root, task, transfer_tasks)?;
    loaded.rig = rig;
    Ok(loaded)
}

/// Loads and checks a rig file; its calibration files must exist (their content is read by
/// `perception::rig` when the rig is opened).
pub fn load_rig(path: &Path) -> Result<Loaded<RigSpec>, SpecErrors> {
    let text = read(path)?;
    let (spec, root): (RigSpec, _) = parse_typed(path, &text)?;
    let rig = Loaded { spec, path: path.to_path_buf(), sha256: sha256_hex(&text), text };
    let mut c = check::Checker::new(path, &root);
    check::rig(&mut c, &rig.spec);
    for (i, cam) in rig.spec.pool_cameras.iter().enumerate() {
        if let Some(f) = &cam.calibration {
            let full = rig.resolve(f);
            if !full.is_file() {
                c.error(
                    &format!("pool_cameras[{i}].calibration"),
                    format!(
                        "calibration file `{}` does not exist (paths are relative to this file's folder)",
                        full.display()
                    ),
                );
            }
        }
    }
    let files = [
        (
            "mavlink.signing_key_file",
            "signing key",
            rig.spec.mavlink.as_ref().and_then(|m| m.signing_key_file.as_ref()),
        ),
        ("jaw_gauge", "jaw gauge", rig.spec.jaw_gauge.as_ref()),
    ];
    for (field, what, file) in files {
        let Some(full) = file.map(|f| rig.resolve(f)).filter(|full| !full.is_file()) else { continue };
        c.error(
            field,
            format!("{what} file `{}` does not exist (paths are relative to this file's folder)", full.display()),
        );
    }
    c.finish()?;
    Ok(rig)
}

/// Parses an experiment and runs the checks that need only the experiment itself.
fn experiment_checked(path: &Path, text: String) -> Result<(Loaded<ExperimentSpec>, yaml::Node), SpecErrors> {
    let (spec, root): (ExperimentSpec, _) = parse_typed(path, &text)?;
    let experiment = Loaded { spec, path: path.to_path_buf(), sha256: sha256_hex(&text), text };
    let mut c = check::Checker::new(path, &root);
    check::experiment_alone(&mut c, &experiment.spec);
    c.finish()?;
    // The experiment's own policies name their checkpoints from the experiment's folder (a
    // task's are resolved from the task's, by the engine): made absolute here, so that the
    // engine's resolving against the task's folder leaves them as they are.
    let dir = experiment.dir().to_path_buf();
    let resolve = |p: &Path| std::path::absolute(dir.join(p)).unwrap_or_else(|_| dir.join(p));
    let mut experiment = experiment;
    let e = &mut experiment.spec;
    e.policy = e.policy.take().map(|p| p.with_paths_resolved(resolve));
    for v in e.variants.iter_mut().flatten() {
        v.policy = v.policy.take().map(|p| p.with_paths_resolved(resolve));
    }
    Ok((experiment, root))
}

/// The checks between an experiment and its task.
fn with_task(
    experiment: Loaded<ExperimentSpec>,
    root: &yaml::Node,
    task: Loaded<TaskSpec>,
    transfer_tasks: Vec<Loaded<TaskSpec>>,
) -> Result<LoadedExperiment, SpecErrors> {
    let mut c = check::Checker::new(&experiment.path, root);
    check::experiment_with_task(&mut c, &experiment.spec, &task.spec);
    c.finish()?;
    Ok(LoadedExperiment { experiment, task, transfer_tasks, rig: None })
}

fn load_referenced_task(
    exp: &Loaded<ExperimentSpec>,
    root: &yaml::Node,
    field: &str,
    rel: &Path,
) -> Result<Loaded<TaskSpec>, SpecErrors> {
    load_referenced(exp, root, field, rel, "task", load_task)
}

/// Loads a file an experiment names in `field`; a missing file is an error at that field.
fn load_referenced<T>(
    exp: &Loaded<ExperimentSpec>,
    root: &yaml::Node,
    field: &str,
    rel: &Path,
    what: &str,
    load: impl Fn(&Path) -> Result<T, SpecErrors>,
) -> Result<T, SpecErrors> {
    let full = exp.resolve(rel);
    if !full.is_file() {
        let m = root.locate(&yaml::Path::parse(field));
        return Err(SpecErrors::one(
            &exp.path,
            m.line,
            m.column,
            field,
            format!("{what} file `{}` does not exist (paths are relative to this file's folder)", full.display()),
        ));
    }
    load(&full)
}

/// Re-reads an experiment and its task from their stored texts (a study's record), without
/// touching the files they came from.
pub fn experiment_from_texts(
    experiment_path: &Path,
    experiment_text: String,
    task_path: &Path,
    task_text: String,
) -> Result<LoadedExperiment, SpecErrors> {
    let (experiment, root) = experiment_checked(experiment_path, experiment_text)?;
    let task = task_from_text(task_path, task_text)?;
    with_task(experiment, &root, task, Vec::new())
}

/// Tells a task file from an experiment file by its top-level fields.
pub fn detect_kind(path: &Path) -> Result<SpecKind, SpecErrors> {
    let text = read(path)?;
    let root = parse_mapping(path, &text)?;
    let has = |k: &str| root.get(&yaml::Path::root().key(k)).is_some();
    Ok(if has("pool_cameras") {
        SpecKind::Rig
    } else if has("scene") || has("stages") {
        SpecKind::Task
    } else if has("task") || has("episodes") || has("tasks") {
        SpecKind::Experiment
    } else {
        return Err(SpecErrors::one(
            path,
            root.mark.line,
            root.mark.column,
            "(document)",
            "neither a task (has `scene`, `stages`), an experiment (has `task`, `episodes`) nor a rig (has `pool_cameras`)",
        ));
    })
}

/// Validates one file of either kind; returns what it was.
pub fn validate_file(path: &Path) -> Result<SpecKind, SpecErrors> {
    match detect_kind(path)? {
        SpecKind::Task => load_task(path).map(|_| SpecKind::Task),
        SpecKind::Experiment => load_experiment(path).map(|_| SpecKind::Experiment),
        SpecKind::Rig => load_rig(path).map(|_| SpecKind::Rig),
    }
}

/// JSON Schemas of both spec kinds, as (file name, pretty JSON).
pub fn json_schemas() -> Vec<(&'static str, String)> {
    let task = schemars::schema_for!(TaskSpec);
    let exp = schemars::schema_for!(ExperimentSpec);
    let rig = schemars::schema_for!(RigSpec);
    let pretty = |s: &schemars::Schema| serde_json::to_string_pretty(s).unwrap_or_default() + "\n";
    vec![
        ("task.schema.json", pretty(&task)),
        ("experiment.schema.json", pretty(&exp)),
        ("rig.schema.json", pretty(&rig)),
    ]
}

#[cfg(test)]
mod tests;
