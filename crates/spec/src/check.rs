//! Static checks of parsed specs: ranges, names and references between fields. Each problem is
//! reported at the position of the field it concerns; all problems of a file are reported at once.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::common::{Axis, Region, Vec3};
use super::disturbance::Disturbance;
use super::experiment::{EpsilonSchedule, ExperimentKind, ExperimentSpec};
use super::task::{
    CameraName, Decoder, Detector, OpeningSource, Policy, ResetStep, Shape, Skill, Spawn, TaskSpec, Training, ZoneKind,
    BIN_FOR_CLASS,
};
use super::yaml::{self, Node};
use super::{SpecError, SpecErrors};

/// Collects located errors for one file.
pub struct Checker<'a> {
    file: PathBuf,
    root: &'a Node,
    errors: Vec<SpecError>,
}

impl<'a> Checker<'a> {
    pub fn new(file: &Path, root: &'a Node) -> Self {
        Checker { file: file.to_path_buf(), root, errors: Vec::new() }
    }

    pub fn error(&mut self, path: &str, message: impl Into<String>) {
        let m = self.root.locate(&yaml::Path::parse(path));
        self.errors.push(SpecError {
            file: self.file.clone(),
            line: m.line,
            column: m.column,
            path: path.to_string(),
            message: message.into(),
        });
    }

    pub fn finish(self) -> Result<(), SpecErrors> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(SpecErrors(self.errors))
        }
    }

    fn positive(&mut self, path: &str, v: f64) {
        if !(v > 0.0 && v.is_finite()) {
            self.error(path, format!("must be a positive number, got {v}"));
        }
    }
    fn non_negative(&mut self, path: &str, v: f64) {
        if !(v >= 0.0 && v.is_finite()) {
            self.error(path, format!("must be >= 0, got {v}"));
        }
    }
    fn within(&mut self, path: &str, v: f64, lo: f64, hi: f64) {
        if !(v >= lo && v <= hi) {
            self.error(path, format!("must be in [{lo}, {hi}], got {v}"));
        }
    }
    fn at_least(&mut self, path: &str, v: u32, lo: u32) {
        if v < lo {
            self.error(path, format!("must be >= {lo}, got {v}"));
        }
    }
    fn identifier(&mut self, path: &str, s: &str) {
        let ok =
            !s.is_empty() && s.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
        if !ok {
            self.error(path, format!("must be a non-empty name of lowercase letters, digits, `_` or `-`, got {s:?}"));
        }
    }
    // `!(a <= b)`, not `a > b`, here and below: a NaN must fail the check too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn range2(&mut self, path: &str, r: [f64; 2]) {
        if !(r[0] <= r[1]) {
            self.error(path, format!("low must be <= high, got [{}, {}]", r[0], r[1]));
        }
    }
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn region(&mut self, path: &str, r: &Region, pool: Vec3) {
        for i in 0..3 {
            if !(r.min[i] <= r.max[i]) {
                self.error(
                    &format!("{path}.min"),
                    format!("min must be <= max in every component, got min {:?} and max {:?}", r.min, r.max),
                );
                return;
            }
        }
        let lo = [-pool[0] / 2.0, -pool[1] / 2.0, 0.0];
        let hi = [pool[0] / 2.0, pool[1] / 2.0, pool[2]];
        for (field, p) in [("min", r.min), ("max", r.max)] {
            if (0..3).any(|i| p[i] < lo[i] - 1e-9 || p[i] > hi[i] + 1e-9) {
                self.error(
                    &format!("{path}.{field}"),
                    format!(
                        "{p:?} is outside the pool (x in [{}, {}], y in [{}, {}], z in [0, {}])",
                        lo[0], hi[0], lo[1], hi[1], hi[2]
                    ),
                );
            }
        }
    }
    fn unique<'n>(&mut self, path: impl Fn(usize) -> String, names: impl Iterator<Item = &'n str>) {
        let mut seen = BTreeSet::new();
        for (i, n) in names.enumerate() {
            if !seen.insert(n) {
                self.error(&path(i), format!("duplicate name `{n}`"));
            }
        }
    }
}

/// Names the task defines, for reference checks.
struct TaskNames {
    objects: Vec<String>,
    zones: Vec<String>,
    has_bins: bool,
    has_area: bool,
    one_of: bool,
    pool: Vec3,
}

impl TaskNames {
    fn of(t: &TaskSpec) -> Self {
        TaskNames {
            objects: t.scene.objects.iter().map(|o| o.name.clone()).collect(),
            zones: t.scene.zones.iter().map(|z| z.name.clone()).collect(),
            has_bins: t.scene.zones.iter().any(|z| z.kind == ZoneKind::Bin),
            has_area: t.scene.zones.iter().any(|z| z.kind == ZoneKind::Area),
            one_of: t.scene.spawn == Spawn::OneOf,
            pool: t.scene.pool.size_m,
        }
    }
    fn object(&self, c: &mut Checker, path: &str, name: &str) {
        if !self.objects.iter().any(|o| o == name) {
            c.error(path, format!("no object named `{name}` in the scene (objects: {})", self.objects.join(", ")));
        }
    }
    /// A zone reference: a zone's name, or `bin_for_class` (the bin of the classified category).
    fn zone(&self, c: &mut Checker, path: &str, name: &str) {
        if name == BIN_FOR_CLASS {
            if !self.has_bins {
                c.error(path, "`bin_for_class` needs at least one zone of kind `bin` in the scene");
            }
            return;
        }
        if !self.zones.iter().any(|z| z == name) {
            c.error(path, format!("no zone named `{name}` in the scene (zones: {})", list_or_none(&self.zones)));
        }
    }
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

pub fn task(c: &mut Checker, t: &TaskSpec) {
    c.identifier("name", &t.name);
    scene(c, t);
    let names = TaskNames::of(t);
    policy(c, "policy", &t.policy, &names);

    for (i, s) in t.reset.steps.iter().enumerate() {
        reset_step(c, &format!("reset.steps[{i}]"), s, &names, t);
    }
    if let Some(o) = &t.scene.held_at_start {
        names.object(c, "scene.held_at_start", o);
        if names.one_of {
            c.error("scene.held_at_start", "cannot be used with `scene.spawn: one_of` (the object may not be placed)");
        }
    }
    stages(c, t, &names);
    let super::task::Reward::CompletionTime { timeout_s, failure_value } = t.reward;
    c.positive("reward.timeout_s", timeout_s);
    if failure_value < timeout_s {
        c.error("reward.failure_value", format!("must be >= timeout_s ({timeout_s}): a failure may not score better than a slow success, got {failure_value}"));
    }
    if !failure_value.is_finite() {
        c.error("reward.failure_value", format!("must be a finite number, got {failure_value}"));
    }

    if t.speed.dimensions.is_empty() {
        c.error("speed.dimensions", "list at least one axis");
    }
    c.unique(|i| format!("speed.dimensions[{i}]"), t.speed.dimensions.iter().map(|a| a.name()));
    c.positive("speed.base", t.speed.base);

    training(c, &t.training);
    safety(c, t);
}

/// The pool, the robot's start, the objects and the zones.
fn scene(c: &mut Checker, t: &TaskSpec) {
    let pool = t.scene.pool.size_m;
    for (i, v) in pool.iter().enumerate() {
        c.positive(&format!("scene.pool.size_m[{i}]"), *v);
    }
    c.non_negative("scene.current.sigma_mps", t.scene.current.sigma_mps);
    c.positive("scene.current.reversion_per_s", t.scene.current.reversion_per_s);
    c.region("scene.robot_start.region", &t.scene.robot_start.region, pool);
    c.range2("scene.robot_start.yaw_deg", t.scene.robot_start.yaw_deg);

    if t.scene.objects.is_empty() {
        c.error("scene.objects", "a scene needs at least one object");
    }
    c.unique(|i| format!("scene.objects[{i}].name"), t.scene.objects.iter().map(|o| o.name.as_str()));
    for (i, o) in t.scene.objects.iter().enumerate() {
        let p = format!("scene.objects[{i}]");
        c.identifier(&format!("{p}.name"), &o.name);
        for (k, v) in o.size_m.iter().enumerate() {
            c.positive(&format!("{p}.size_m[{k}]"), *v);
        }
        c.positive(&format!("{p}.mass_kg"), o.mass_kg);
        if let Some(v) = o.volume_m3 {
            c.positive(&format!("{p}.volume_m3"), v);
        }
        if let Some(w) = o.grasp_width_m {
            c.positive(&format!("{p}.grasp_width_m"), w);
        }
        for (k, v) in o.color_rgb.iter().enumerate() {
            c.within(&format!("{p}.color_rgb[{k}]"), *v, 0.0, 1.0);
        }
        c.non_negative(&format!("{p}.friction"), o.friction);
        c.non_negative(&format!("{p}.drag_coefficient"), o.drag_coefficient);
        c.region(&format!("{p}.start"), &o.start, pool);
        c.range2(&format!("{p}.yaw_deg"), o.yaw_deg);
    }
    structures(c, t);
    c.unique(|i| format!("scene.zones[{i}].name"), t.scene.zones.iter().map(|z| z.name.as_str()));
    for (i, z) in t.scene.zones.iter().enumerate() {
        c.identifier(&format!("scene.zones[{i}].name"), &z.name);
        c.region(&format!("scene.zones[{i}].region"), &z.region, pool);
    }
}

/// Fixed bodies: named once, boxes or cylinders of positive size whose centre is in the pool.
fn structures(c: &mut Checker, t: &TaskSpec) {
    let pool = t.scene.pool.size_m;
    c.unique(|i| format!("scene.structures[{i}].name"), t.scene.structures.iter().map(|s| s.name.as_str()));
    for (i, s) in t.scene.structures.iter().enumerate() {
        let p = format!("scene.structures[{i}]");
        c.identifier(&format!("{p}.name"), &s.name);
        if s.shape == Shape::Sphere {
            c.error(&format!("{p}.shape"), "a structure is a `box` or a `cylinder`");
        }
        for (k, v) in s.size_m.iter().enumerate() {
            c.positive(&format!("{p}.size_m[{k}]"), *v);
        }
        for (k, v) in s.color_rgb.iter().enumerate() {
            c.within(&format!("{p}.color_rgb[{k}]"), *v, 0.0, 1.0);
        }
        c.non_negative(&format!("{p}.friction"), s.friction);
        let (lo, hi) = ([-pool[0] / 2.0, -pool[1] / 2.0, 0.0], [pool[0] / 2.0, pool[1] / 2.0, pool[2]]);
        if (0..3).any(|k| !(lo[k]..=hi[k]).contains(&s.center_m[k])) {
            c.error(
                &format!("{p}.center_m"),
                format!(
                    "{:?} is outside the pool (x in [{}, {}], y in [{}, {}], z in [0, {}])",
                    s.center_m, lo[0], hi[0], lo[1], hi[1], hi[2]
                ),
            );
        }
    }
}

/// Each stage: its name, timeout, policy and success detector, and that the detector can fire
/// under that policy.
fn stages(c: &mut Checker, t: &TaskSpec, names: &TaskNames) {
    if t.stages.is_empty() {
        c.error("stages", "a task needs at least one stage");
    }
    c.unique(|i| format!("stages[{i}].name"), t.stages.iter().map(|s| s.name.as_str()));
    for (i, s) in t.stages.iter().enumerate() {
        let p = format!("stages[{i}]");
        c.identifier(&format!("{p}.name"), &s.name);
        c.positive(&format!("{p}.timeout_s"), s.timeout_s);
        if let Some(pol) = &s.policy {
            policy(c, &format!("{p}.policy"), pol, names);
        }
        detector(c, &format!("{p}.success"), &s.success, names);
        let stage_policy = s.policy.as_ref().unwrap_or(&t.policy);
        if uses(&s.success, "classified") && !matches!(stage_policy, Policy::Classifier { .. }) {
            c.error(&format!("{p}.success"), "`classified` fires only in a stage whose policy is a `classifier`");
        }
        if uses(&s.success, "policy_done") && !matches!(stage_policy, Policy::Release { .. }) {
            c.error(&format!("{p}.success"), "`policy_done` fires only for a policy with a fixed routine (`release`)");
        }
    }
}

/// Behaviour cloning's settings.
pub fn training(c: &mut Checker, tr: &super::task::Training) {
    c.at_least("training.demos", tr.demos, 2);
    if let Some(n) = tr.demo_action_noise {
        c.non_negative("training.demo_action_noise", n);
    }
    if let Some(d) = &tr.demonstrator {
        if !matches!(d, Policy::ScriptedExpert { .. }) {
            c.error(
                "training.demonstrator",
                format!("must be a `scripted_expert`, got `{}` (a person records with `aquabot teleop`)", d.kind()),
            );
        }
    }
    c.at_least("training.encoder_width", tr.encoder_width, 4);
    c.at_least("training.image", tr.image, 32);
    c.at_least("training.obs_horizon", tr.obs_horizon, 1);
    c.at_least("training.action_horizon", tr.action_horizon, 1);
    c.at_least("training.epochs", tr.epochs, 1);
    c.at_least("training.batch", tr.batch, 1);
    c.at_least("training.window", tr.window, 1);
    c.positive("training.lr", tr.lr);
    c.unique(|i| format!("training.proprioception[{i}]"), tr.proprioception.iter().map(|k| k.name()));
    decoder_settings(c, tr);
    for (d, r) in &tr.randomise {
        let p = format!("training.randomise.{d}");
        c.range2(&p, *r);
        disturbance_value(c, &p, *d, r[0]);
    }
    if !(tr.validation > 0.0 && tr.validation < 1.0) {
        c.error("training.validation", format!("must be a fraction in (0, 1), got {}", tr.validation));
    }
}

/// The diffusion and ACT settings, checked whichever decoder is picked (a typo in a block the
/// task does not use yet should not wait for the day it does).
fn decoder_settings(c: &mut Checker, tr: &Training) {
    let d = &tr.diffusion;
    if d.down_dims.is_empty() {
        c.error("training.diffusion.down_dims", "list at least one level's channels");
    }
    for (i, ch) in d.down_dims.iter().enumerate() {
        // GroupNorm's 8 groups must divide each level's channels.
        if *ch < 8 || !ch.is_multiple_of(8) {
            c.error(&format!("training.diffusion.down_dims[{i}]"), format!("must be a multiple of 8, got {ch}"));
        }
    }
    if d.kernel.is_multiple_of(2) {
        c.error("training.diffusion.kernel", format!("must be odd (the time axis keeps its length), got {}", d.kernel));
    }
    c.at_least("training.diffusion.step_embed", d.step_embed, 2);
    c.at_least("training.diffusion.train_steps", d.train_steps, 2);
    c.at_least("training.diffusion.inference_steps", d.inference_steps, 1);
    if d.inference_steps > d.train_steps {
        c.error(
            "training.diffusion.inference_steps",
            format!("must not exceed train_steps ({}), got {}", d.train_steps, d.inference_steps),
        );
    }
    if tr.decoder == Decoder::Diffusion {
        // Each level after the first halves the time axis: the horizon must divide down.
        let halvings = d.down_dims.len().saturating_sub(1) as u32;
        let step = 1u32 << halvings.min(16);
        if !tr.action_horizon.is_multiple_of(step) {
            c.error(
                "training.action_horizon",
                format!(
                    "a diffusion decoder with {} levels needs a multiple of {step}, got {}",
                    d.down_dims.len(),
                    tr.action_horizon
                ),
            );
        }
    }
    let a = &tr.act;
    c.at_least("training.act.dim", a.dim, 2);
    c.at_least("training.act.heads", a.heads, 1);
    if a.heads > 0 && !a.dim.is_multiple_of(a.heads) {
        c.error("training.act.heads", format!("must divide dim ({}), got {}", a.dim, a.heads));
    }
    c.at_least("training.act.feedforward", a.feedforward, 1);
    c.at_least("training.act.encoder_layers", a.encoder_layers, 1);
    c.at_least("training.act.decoder_layers", a.decoder_layers, 1);
    c.at_least("training.act.latent", a.latent, 1);
    c.non_negative("training.act.kl_weight", a.kl_weight);
    if !(0.0..1.0).contains(&a.dropout) {
        c.error("training.act.dropout", format!("must be in [0, 1), got {}", a.dropout));
    }
}

/// A value a disturbance may take.
fn disturbance_value(c: &mut Checker, path: &str, d: Disturbance, v: f64) {
    if !v.is_finite() {
        c.error(path, format!("must be a finite number, got {v}"));
    } else if let Some(min) = d.minimum() {
        if v < min {
            c.error(path, format!("{d} must be >= {min}, got {v}"));
        }
    }
}

/// Safety limits, and that the robot starts within them.
fn safety(c: &mut Checker, t: &TaskSpec) {
    let pool = t.scene.pool.size_m;
    if let Some(m) = t.safety.max_depth_m {
        c.positive("safety.max_depth_m", m);
        if m > pool[2] {
            c.error("safety.max_depth_m", format!("is deeper than the pool ({} m)", pool[2]));
        }
    }
    let max_depth = t.safety.max_depth(pool[2]);
    let start = &t.scene.robot_start.region;
    if pool[2] - start.min[2] > max_depth {
        c.error(
            "scene.robot_start.region.min",
            format!("the robot may start {} m deep, below safety.max_depth_m ({max_depth})", pool[2] - start.min[2]),
        );
    }
    if let Some(g) = &t.safety.geofence {
        if !(g.contains(start.min) && g.contains(start.max)) {
            c.error("scene.robot_start.region", "the start region must lie inside safety.geofence");
        }
    }
    if let Some(g) = &t.safety.geofence {
        c.region("safety.geofence", g, pool);
    }
    if !(t.safety.thrust_cap > 0.0 && t.safety.thrust_cap <= 1.0) {
        c.error("safety.thrust_cap", format!("must be in (0, 1], got {}", t.safety.thrust_cap));
    }
}

/// Whether a detector tree contains a detector of `kind`.
fn uses(d: &Detector, kind: &str) -> bool {
    match d {
        Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => of.iter().any(|x| uses(x, kind)),
        other => other.kind() == kind,
    }
}

fn control_rate(c: &mut Checker, path: &str, hz: f64) {
    if !(hz > 0.0 && hz <= 100.0) {
        c.error(path, format!("must be in (0, 100] Hz (the low-level loop runs at 100 Hz), got {hz}"));
    }
}

fn policy(c: &mut Checker, p: &str, pol: &Policy, names: &TaskNames) {
    match pol {
        Policy::ScriptedExpert { skill, target, cruise_fraction, reaction_delay_s, action_noise, control_hz } => {
            if *skill == Skill::Drag && !names.has_area {
                c.error(
                    &format!("{p}.skill"),
                    "`drag` pulls the object into the scene's area zone: add a zone of kind `area`",
                );
            }
            if let Some(t) = target {
                names.object(c, &format!("{p}.target"), t);
            }
            if !(*cruise_fraction > 0.0 && *cruise_fraction <= 1.0) {
                c.error(&format!("{p}.cruise_fraction"), format!("must be in (0, 1], got {cruise_fraction}"));
            }
            c.non_negative(&format!("{p}.reaction_delay_s"), *reaction_delay_s);
            c.non_negative(&format!("{p}.action_noise"), *action_noise);
            control_rate(c, &format!("{p}.control_hz"), *control_hz);
        }
        Policy::Bc {
            checkpoint,
            cameras,
            obs_horizon,
            action_horizon,
            control_hz,
            diffusion_steps,
            temporal_ensemble,
        } => {
            if let Some(n) = diffusion_steps {
                c.at_least(&format!("{p}.diffusion_steps"), *n, 1);
            }
            if let Some(k) = temporal_ensemble {
                c.non_negative(&format!("{p}.temporal_ensemble"), *k);
            }
            if checkpoint.as_os_str().is_empty() {
                c.error(&format!("{p}.checkpoint"), "must name a checkpoint file");
            }
            if cameras.is_empty() {
                c.error(&format!("{p}.cameras"), "list at least one camera (top, front)");
            }
            let mut seen = BTreeSet::new();
            for (i, cam) in cameras.iter().enumerate() {
                if !seen.insert(*cam) {
                    c.error(&format!("{p}.cameras[{i}]"), "camera listed twice");
                }
            }
            c.at_least(&format!("{p}.obs_horizon"), *obs_horizon, 1);
            c.at_least(&format!("{p}.action_horizon"), *action_horizon, 1);
            control_rate(c, &format!("{p}.control_hz"), *control_hz);
        }
        Policy::Navigate { target, tolerance_m, height_m, control_hz, pid } => {
            names.zone(c, &format!("{p}.target"), target);
            c.positive(&format!("{p}.tolerance_m"), *tolerance_m);
            c.within(&format!("{p}.height_m"), *height_m, 0.0, names.pool[2]);
            control_rate(c, &format!("{p}.control_hz"), *control_hz);
            if let Some(g) = pid {
                pid_gains(c, &format!("{p}.pid"), g);
            }
        }
        Policy::Release { duration_s } => c.positive(&format!("{p}.duration_s"), *duration_s),
        Policy::GraspAt { position_m, tolerance_m, hover_m, max_command, control_hz, .. } => {
            // The pool frame: x, y about the pool's centre; z up from the floor.
            let [w, l, d] = names.pool;
            c.within(&format!("{p}.position_m[0]"), position_m[0], -0.5 * w, 0.5 * w);
            c.within(&format!("{p}.position_m[1]"), position_m[1], -0.5 * l, 0.5 * l);
            c.within(&format!("{p}.position_m[2]"), position_m[2], 0.0, d);
            c.positive(&format!("{p}.tolerance_m"), *tolerance_m);
            c.non_negative(&format!("{p}.hover_m"), *hover_m);
            c.within(&format!("{p}.max_command"), *max_command, 0.05, 1.0);
            control_rate(c, &format!("{p}.control_hz"), *control_hz);
        }
        Policy::Classifier { checkpoint, frames } => {
            if checkpoint.as_os_str().is_empty() {
                c.error(&format!("{p}.checkpoint"), "must name a checkpoint file");
            }
            c.at_least(&format!("{p}.frames"), *frames, 1);
        }
    }
}

fn reset_step(c: &mut Checker, p: &str, s: &ResetStep, names: &TaskNames, t: &TaskSpec) {
    match s {
        ResetStep::SceneReset { object_in_gripper } => {
            if let Some(o) = object_in_gripper {
                names.object(c, &format!("{p}.object_in_gripper"), o);
                if names.one_of {
                    c.error(
                        &format!("{p}.object_in_gripper"),
                        "cannot be used with `scene.spawn: one_of` (the object may not be placed)",
                    );
                }
            }
        }
        ResetStep::NavigateTo { position_m, jitter_m, tolerance_m, yaw_tolerance_deg, timeout_s, pid, .. } => {
            if let Some(g) = pid {
                pid_gains(c, &format!("{p}.pid"), g);
            }
            let r = Region {
                min: std::array::from_fn(|i| position_m[i] - jitter_m[i].abs()),
                max: std::array::from_fn(|i| position_m[i] + jitter_m[i].abs()),
            };
            c.region(&format!("{p}.position_m"), &r, names.pool);
            for (i, j) in jitter_m.iter().enumerate() {
                c.non_negative(&format!("{p}.jitter_m[{i}]"), *j);
            }
            c.positive(&format!("{p}.tolerance_m"), *tolerance_m);
            c.positive(&format!("{p}.yaw_tolerance_deg"), *yaw_tolerance_deg);
            c.positive(&format!("{p}.timeout_s"), *timeout_s);
        }
        ResetStep::Release { duration_s } | ResetStep::Wait { duration_s } => {
            c.positive(&format!("{p}.duration_s"), *duration_s)
        }
        ResetStep::BackOff { velocity, duration_s } => {
            if velocity.is_empty() {
                c.error(&format!("{p}.velocity"), "give at least one axis, e.g. {surge: -0.5, heave: 0.5}");
            }
            for (axis, v) in velocity {
                c.within(&format!("{p}.velocity.{axis}"), *v, -1.0, 1.0);
            }
            c.positive(&format!("{p}.duration_s"), *duration_s);
        }
        ResetStep::Regrasp { stage, timeout_s, check_s, .. } => {
            c.positive(&format!("{p}.timeout_s"), *timeout_s);
            let found = match stage {
                Some(name) => t.stages.iter().find(|s| &s.name == name).or_else(|| {
                    let known: Vec<&str> = t.stages.iter().map(|s| s.name.as_str()).collect();
                    c.error(&format!("{p}.stage"), format!("no stage named `{name}` (stages: {})", known.join(", ")));
                    None
                }),
                None => t.stages.first(),
            };
            let Some(found) = found else { return };
            match &found.success {
                Detector::GripperStall { hold_s, .. } => {
                    if *check_s <= *hold_s {
                        c.error(
                            &format!("{p}.check_s"),
                            format!(
                                "must be longer than the stage's gripper_stall hold_s ({hold_s} s), or it never fires, got {check_s}"
                            ),
                        );
                    }
                }
                other => c.error(
                    stage.as_ref().map_or(p.to_string(), |_| format!("{p}.stage")).as_str(),
                    format!(
                        "regrasp judges the jaws by the stage's gripper_stall detector; stage `{}` succeeds on `{}`",
                        found.name,
                        other.kind()
                    ),
                ),
            }
        }
    }
}

fn detector(c: &mut Checker, p: &str, d: &Detector, names: &TaskNames) {
    match d {
        Detector::GripperStall { hold_s, closed_below, moving_above, .. } => {
            c.positive(&format!("{p}.hold_s"), *hold_s);
            if !(*closed_below > 0.0 && *closed_below < 1.0) {
                c.error(&format!("{p}.closed_below"), format!("must be in (0, 1), got {closed_below}"));
            }
            c.positive(&format!("{p}.moving_above"), *moving_above);
        }
        Detector::ObjectInRegion { object, zone, hold_s, .. } => {
            if let Some(o) = object {
                names.object(c, &format!("{p}.object"), o);
            }
            names.zone(c, &format!("{p}.zone"), zone);
            c.positive(&format!("{p}.hold_s"), *hold_s);
        }
        Detector::RobotInRegion { zone, margin_m, hold_s } => {
            names.zone(c, &format!("{p}.zone"), zone);
            c.non_negative(&format!("{p}.margin_m"), *margin_m);
            c.positive(&format!("{p}.hold_s"), *hold_s);
        }
        Detector::Classified {} | Detector::PolicyDone {} => {}
        Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => {
            if of.is_empty() {
                c.error(&format!("{p}.of"), "list at least one detector");
            }
            for (i, inner) in of.iter().enumerate() {
                detector(c, &format!("{p}.of[{i}]"), inner, names);
            }
        }
    }
}

/// Checks an experiment on its own (before its task is loaded).
pub fn experiment_alone(c: &mut Checker, e: &ExperimentSpec) {
    use ExperimentKind::*;
    c.identifier("name", &e.name);
    c.at_least("episodes", e.episodes, 1);
    if e.store.as_os_str().is_empty() {
        c.error("store", "must name a database file");
    }
    let only = |c: &mut Checker, field: &str, present: bool, kinds: &[ExperimentKind]| {
        if present && !kinds.contains(&e.kind) {
            let names: Vec<_> = kinds.iter().map(|k| k.name()).collect();
            c.error(field, format!("`{field}` applies to kind {} only, not {}", names.join(" or "), e.kind.name()));
        }
    };
    only(c, "optimizer", e.optimizer.is_some(), &[SelfLearning]);
    only(c, "exploration", e.exploration.is_some(), &[SelfLearning]);
    only(c, "surrogate", e.surrogate.is_some(), &[SelfLearning]);
    only(c, "parameters", e.parameters.is_some(), &[SelfLearning]);
    let over_world = e.grid.as_ref().is_some_and(|g| g.disturbance.is_some());
    if e.params.is_some() && !(e.kind == Evaluate || (e.kind == Sweep && over_world)) {
        c.error(
            "params",
            format!("`params` applies to kind evaluate, or a sweep over a `disturbance`, not {}", e.kind.name()),
        );
    }
    only(c, "variants", e.variants.is_some(), &[Evaluate]);
    only(c, "grid", e.grid.is_some(), &[Sweep]);
    only(c, "source", e.source.is_some(), &[Transfer]);
    only(c, "tasks", e.tasks.is_some(), &[Transfer]);
    only(c, "confirm", e.confirm.is_some(), &[SelfLearning]);
    if let Some(cf) = &e.confirm {
        c.at_least("confirm.episodes", cf.episodes, 1);
    }
    match e.kind {
        Sweep if e.grid.is_none() => c.error("grid", "a sweep needs a `grid: {values: [...]}`"),
        Transfer if e.source.is_none() => c.error("source", "a transfer needs `source: {study: NAME}`"),
        Transfer if e.tasks.as_ref().is_none_or(|t| t.is_empty()) => {
            c.error("tasks", "a transfer needs `tasks:` listing at least one task file")
        }
        _ => {}
    }

    if let Some(ps) = &e.parameters {
        if ps.is_empty() {
            c.error("parameters", "list at least one parameter");
        }
        c.unique(|i| format!("parameters[{i}].name"), ps.iter().map(|p| p.name.name()));
        // `!(a > b)`, not `a <= b`: a NaN must fail the check too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        for (i, p) in ps.iter().enumerate() {
            if !(p.low > 0.0) {
                c.error(&format!("parameters[{i}].low"), format!("a speed gain must be > 0, got {}", p.low));
            }
            if !(p.low < p.high) {
                c.error(&format!("parameters[{i}].high"), format!("high must be > low ({}), got {}", p.low, p.high));
            }
        }
    }
    optimiser_settings(c, e);
    if let Some(params) = &e.params {
        for (axis, v) in params {
            c.positive(&format!("params.{axis}"), *v);
        }
    }
    if let Some(vs) = &e.variants {
        if vs.is_empty() {
            c.error("variants", "list at least one variant, or leave `variants` out");
        }
        c.unique(|i| format!("variants[{i}].name"), vs.iter().map(|v| v.name.as_str()));
        for (i, v) in vs.iter().enumerate() {
            c.identifier(&format!("variants[{i}].name"), &v.name);
        }
    }
    if let Some(g) = &e.grid {
        if g.values.is_empty() {
            c.error("grid.values", "list at least one value");
        }
        for (i, v) in g.values.iter().enumerate() {
            match g.disturbance {
                None => c.positive(&format!("grid.values[{i}]"), *v),
                Some(d) => disturbance_value(c, &format!("grid.values[{i}]"), d, *v),
            }
            if g.values[..i].contains(v) {
                c.error(&format!("grid.values[{i}]"), format!("{v} is listed twice"));
            }
        }
        if let Some(d) = &g.dimensions {
            c.unique(|i| format!("grid.dimensions[{i}]"), d.iter().map(|a| a.name()));
            if g.disturbance.is_some() {
                c.error(
                    "grid.dimensions",
                    "a grid over a `disturbance` runs at the gains of `params`, not over dimensions",
                );
            }
        }
        if g.object.is_some() && g.disturbance != Some(Disturbance::ObjectMassKg) {
            c.error("grid.object", "`object` names whose mass an `object_mass_kg` grid varies");
        }
    }
    if let Some(s) = &e.source {
        c.identifier("source.study", &s.study);
    }
}

/// A self-learning experiment's exploration and surrogate settings.
fn optimiser_settings(c: &mut Checker, e: &ExperimentSpec) {
    if let Some(x) = &e.exploration {
        c.within("exploration.epsilon", x.epsilon, 0.0, 1.0);
        match (x.schedule, x.epsilon_final) {
            (EpsilonSchedule::LinearDecay, None) => {
                c.error("exploration.schedule", "linear_decay needs `epsilon_final`")
            }
            (EpsilonSchedule::Fixed, Some(_)) => {
                c.error("exploration.epsilon_final", "only used with `schedule: linear_decay`")
            }
            (_, Some(f)) => {
                c.within("exploration.epsilon_final", f, 0.0, 1.0);
                if f > x.epsilon {
                    c.error(
                        "exploration.epsilon_final",
                        format!("a decay ends at or below epsilon ({}), got {f}", x.epsilon),
                    );
                }
            }
            _ => {}
        }
    }
    if let Some(s) = &e.surrogate {
        let counts = [
            ("layers", s.layers, 2),
            ("hidden", s.hidden, 1),
            ("iterations", s.iterations, 1),
            ("batch_size", s.batch_size, 1),
            ("restarts", s.restarts, 1),
            ("ascent_steps", s.ascent_steps, 1),
            ("ensemble", s.ensemble, 1),
        ];
        for (field, v, lo) in counts {
            if let Some(v) = v {
                c.at_least(&format!("surrogate.{field}"), v, lo);
            }
        }
        if let Some(v) = s.lr {
            c.positive("surrogate.lr", v);
        }
        if let Some(v) = s.weight_decay {
            c.non_negative("surrogate.weight_decay", v);
        }
        if let Some(v) = s.ascent_lr {
            c.positive("surrogate.ascent_lr", v);
        }
    }
}

/// Checks what an experiment says about its task: dimensions it may tune, policy overrides.
pub fn experiment_with_task(c: &mut Checker, e: &ExperimentSpec, t: &TaskSpec) {
    let dims = &t.speed.dimensions;
    let known = |a: &Axis| dims.contains(a);
    let dim_list = || dims.iter().map(|a| a.name()).collect::<Vec<_>>().join(", ");
    for (i, p) in e.parameters.iter().flatten().enumerate() {
        if !known(&p.name) {
            c.error(
                &format!("parameters[{i}].name"),
                format!("`{}` is not a speed dimension of task `{}` (its dimensions: {})", p.name, t.name, dim_list()),
            );
        }
    }
    for axis in e.params.iter().flat_map(|m| m.keys()) {
        if !known(axis) {
            c.error(
                &format!("params.{axis}"),
                format!("`{axis}` is not a speed dimension of task `{}` (its dimensions: {})", t.name, dim_list()),
            );
        }
    }
    if let Some(d) = e.grid.as_ref().and_then(|g| g.dimensions.as_ref()) {
        for (i, a) in d.iter().enumerate() {
            if !known(a) {
                c.error(
                    &format!("grid.dimensions[{i}]"),
                    format!("`{a}` is not a speed dimension of task `{}` (its dimensions: {})", t.name, dim_list()),
                );
            }
        }
    }
    let names = TaskNames::of(t);
    if let Some(o) = e.grid.as_ref().and_then(|g| g.object.as_deref()) {
        names.object(c, "grid.object", o);
    }
    if let Some(p) = &e.policy {
        policy(c, "policy", p, &names);
    }
    let mut categories: Vec<String> = t.scene.objects.iter().map(|o| o.category_name()).collect();
    categories.sort();
    categories.dedup();
    for (i, v) in e.variants.iter().flatten().enumerate() {
        if let Some(p) = &v.policy {
            policy(c, &format!("variants[{i}].policy"), p, &names);
        }
        if v.policy.is_none() && v.categories.is_none() {
            c.error(&format!("variants[{i}]"), "a variant changes the `policy`, the objects (`categories`), or both");
        }
        for (j, cat) in v.categories.iter().flatten().enumerate() {
            if !categories.contains(cat) {
                c.error(
                    &format!("variants[{i}].categories[{j}]"),
                    format!("no object of category `{cat}` in the task (categories: {categories:?})"),
                );
            }
        }
    }
}

/// Checks of a rig on its own (calibration files are checked when the rig is loaded).
pub fn rig(c: &mut Checker<'_>, r: &super::rig::RigSpec) {
    use super::rig::{LocalisationMode, MarkerSpec, RigBackend, MARKER_IDS, SIM_POOL_CAMERAS};
    c.identifier("name", &r.name);
    if r.pool_cameras.len() != 2 {
        c.error(
            "pool_cameras",
            format!("needs exactly 2 cameras (the localiser triangulates a pair), got {}", r.pool_cameras.len()),
        );
    }
    c.unique(|i| format!("pool_cameras[{i}].name"), r.pool_cameras.iter().map(|p| p.name.as_str()));
    if r.marker.id >= MARKER_IDS {
        c.error("marker.id", format!("DICT_4X4_50 has ids 0..{}, got {}", MARKER_IDS - 1, r.marker.id));
    }
    c.positive("marker.side_m", r.marker.side_m);
    if r.backend == RigBackend::Sim && r.marker != MarkerSpec::default() {
        let d = MarkerSpec::default();
        c.error("marker", format!("the simulator renders marker id {} with side {} m on the hull", d.id, d.side_m));
    }
    let real = r.backend != RigBackend::Sim;
    if real && r.localisation == LocalisationMode::Emulated {
        c.error("localisation", "`emulated` needs the simulator's ground truth: a real rig localises with `cameras`");
    }
    let calibrated = r.pool_cameras.iter().filter(|c| c.calibration.is_some()).count();
    if r.backend == RigBackend::Sim && calibrated != 0 && calibrated != r.pool_cameras.len() {
        c.error("pool_cameras", "give every camera a calibration file or none (none: the simulator's exact cameras)");
    }
    for (i, cam) in r.pool_cameras.iter().enumerate() {
        let p = format!("pool_cameras[{i}]");
        c.identifier(&format!("{p}.name"), &cam.name);
        if cam.source.trim().is_empty() {
            c.error(&format!("{p}.source"), "must be `sim`, a device number, a URL or a video file");
        }
        match (cam.is_sim(), r.backend) {
            (true, RigBackend::Sim) => {
                if !SIM_POOL_CAMERAS.contains(&cam.name.as_str()) {
                    c.error(
                        &format!("{p}.name"),
                        format!("the simulator's pool cameras are {SIM_POOL_CAMERAS:?}, got `{}`", cam.name),
                    );
                }
            }
            (true, RigBackend::External | RigBackend::Mavlink) => {
                c.error(&format!("{p}.source"), "`sim` is the simulator's camera: it needs `backend: sim`")
            }
            (false, RigBackend::Sim) => c.error(
                &format!("{p}.source"),
                "the simulator renders its own pool cameras: use `source: sim` with `backend: sim`",
            ),
            (false, RigBackend::External | RigBackend::Mavlink) => {}
        }
        if !cam.is_sim() && cam.calibration.is_none() {
            c.error(
                &format!("{p}.calibration"),
                "a real camera needs a calibration file (`aquabot calibrate rig` writes one)",
            );
        }
        if let Some([w, h]) = cam.size {
            if w == 0 || h == 0 {
                c.error(&format!("{p}.size"), format!("width and height must be > 0, got [{w}, {h}]"));
            }
        }
    }
    c.unique(|i| format!("onboard_cameras[{i}].camera"), r.onboard_cameras.iter().map(|o| o.camera.name()));
    for (i, cam) in r.onboard_cameras.iter().enumerate() {
        let p = format!("onboard_cameras[{i}]");
        if r.backend == RigBackend::Sim {
            c.error(&p, "the simulator renders its own onboard cameras: onboard_cameras are a real vehicle's");
        }
        if cam.source.trim().is_empty() {
            c.error(&format!("{p}.source"), "must be a device number, a URL, a GStreamer pipeline or a video file");
        }
        c.non_negative(&format!("{p}.latency_ms"), cam.latency_ms);
        if let Some([w, h]) = cam.size {
            if w == 0 || h == 0 {
                c.error(&format!("{p}.size"), format!("width and height must be > 0, got [{w}, {h}]"));
            }
        }
    }
    if let Some(d) = r.pool_depth_m {
        c.positive("pool_depth_m", d);
    }
    mavlink(c, r);
}

/// The `mavlink:` section: present exactly when the backend is MAVLink, and well formed.
fn mavlink(c: &mut Checker<'_>, r: &super::rig::RigSpec) {
    use super::rig::RigBackend;
    let Some(m) = &r.mavlink else {
        if r.backend == RigBackend::Mavlink {
            c.error("backend", "`backend: mavlink` needs a `mavlink:` section (at least `url:`)");
        }
        return;
    };
    if r.backend != RigBackend::Mavlink {
        c.error("mavlink", "a `mavlink:` link is for `backend: mavlink`");
    }
    let scheme_ok = ["udpin:", "udpout:", "udpbcast:", "tcpout:", "tcpin:"].iter().any(|s| m.url.starts_with(s));
    let addr = m.url.split_once(':').map_or("", |(_, a)| a);
    if !scheme_ok || addr.parse::<std::net::SocketAddr>().is_err() {
        c.error(
            "mavlink.url",
            format!(
                "expected udpin:ADDR:PORT, udpout:ADDR:PORT, udpbcast:ADDR:PORT, tcpout:ADDR:PORT or tcpin:ADDR:PORT, got `{}`",
                m.url
            ),
        );
    }
    for (field, b) in [
        ("mavlink.gripper.open_button", m.gripper.open_button),
        ("mavlink.gripper.close_button", m.gripper.close_button),
    ] {
        if b > 31 {
            c.error(field, format!("MANUAL_CONTROL has buttons 0-31, got {b}"));
        }
    }
    if m.gripper.open_button == m.gripper.close_button {
        c.error("mavlink.gripper.close_button", "opening and closing need two different buttons");
    }
    if !(1..=16).contains(&m.gripper.servo_channel) {
        c.error(
            "mavlink.gripper.servo_channel",
            format!("SERVO_OUTPUT_RAW reports channels 1-16, got {}", m.gripper.servo_channel),
        );
    }
    if m.gripper.closed_pwm == m.gripper.open_pwm {
        c.error("mavlink.gripper.open_pwm", "the open and closed PWM must differ");
    }
    if m.system_id == m.target_system {
        c.error(
            "mavlink.system_id",
            format!("our system id {} is the vehicle's: a ground station needs its own", m.system_id),
        );
    }
    if m.link_timeout_ms < 50 {
        c.error(
            "mavlink.link_timeout_ms",
            format!("must be >= 50 ms (telemetry comes at 10-50 Hz), got {}", m.link_timeout_ms),
        );
    }
    if m.control_timeout_ms < 20 {
        c.error(
            "mavlink.control_timeout_ms",
            format!("must be >= 20 ms (two control ticks), got {}", m.control_timeout_ms),
        );
    }
    if !(5.0..=200.0).contains(&m.command_hz) {
        c.error("mavlink.command_hz", format!("must be in [5, 200], got {}", m.command_hz));
    }
    c.positive("mavlink.connect_timeout_s", m.connect_timeout_s);
}

/// A real vehicle a spec is sent to: what it cannot give (a scene placed by the simulator,
/// ground truth for the scripted expert or a detector, a camera the rig does not stream) is an
/// error at its field, before anything moves.
pub struct RealVehicle<'r> {
    /// "a real vehicle (the rig `...`, backend `...`)".
    on: String,
    rig: &'r Path,
    /// The cameras of its own the rig streams.
    onboard: Vec<CameraName>,
    /// Its gripper channel reports the jaws' position (`mavlink.gripper.position_feedback`).
    jaw_feedback: bool,
    /// The rig gives a front-camera jaw gauge (`jaw_gauge`).
    jaw_gauge: bool,
}

impl<'r> RealVehicle<'r> {
    /// The vehicle of `rig` (a rig whose backend is not the simulator), read from `path`.
    pub fn new(rig: &super::rig::RigSpec, path: &'r Path) -> Self {
        RealVehicle {
            on: format!("a real vehicle (the rig `{}`, backend `{}`)", path.display(), rig.backend.name()),
            rig: path,
            onboard: rig.onboard_cameras.iter().map(|o| o.camera).collect(),
            jaw_feedback: rig.mavlink.as_ref().is_some_and(|m| m.gripper.position_feedback),
            jaw_gauge: rig.jaw_gauge.is_some(),
        }
    }

    /// The task's reset, policies and detectors; its own `policy` unless an experiment replaces
    /// it everywhere (`policy_replaced`).
    pub fn task(&self, c: &mut Checker, t: &TaskSpec, policy_replaced: bool) {
        for (i, s) in t.reset.steps.iter().enumerate() {
            if let ResetStep::SceneReset { .. } = s {
                c.error(
                    &format!("reset.steps[{i}]"),
                    format!(
                        "scene_reset places objects by magic, which {} cannot do: reset with navigate_to, release and back_off",
                        self.on
                    ),
                );
            }
        }
        if !policy_replaced {
            self.policy(c, "policy", &t.policy);
        }
        for (i, stage) in t.stages.iter().enumerate() {
            if let Some(pol) = &stage.policy {
                self.policy(c, &format!("stages[{i}].policy"), pol);
            }
            truth_detectors(c, &format!("stages[{i}].success"), &stage.success, &self.on);
            self.jaws(c, &format!("stages[{i}].success"), &stage.success);
        }
    }

    /// A policy at `p` (a task's, or an experiment's override).
    pub fn policy(&self, c: &mut Checker, p: &str, pol: &Policy) {
        match pol {
            Policy::ScriptedExpert { .. } => c.error(
                p,
                format!(
                    "scripted_expert reads the simulator's ground truth, which {} does not report: use a learned policy (bc)",
                    self.on
                ),
            ),
            Policy::Bc { cameras, .. } => {
                for (i, cam) in cameras.iter().enumerate() {
                    self.camera(c, &format!("{p}.cameras[{i}]"), *cam, "the bc policy");
                }
            }
            Policy::Classifier { .. } => self.camera(c, p, CameraName::Front, "the classifier"),
            _ => {}
        }
    }

    /// A `gripper_stall` (anywhere in `d`) must have something that reads the jaws: the
    /// gripper's position feedback, or the front camera and the rig's jaw gauge.
    fn jaws(&self, c: &mut Checker, p: &str, d: &Detector) {
        match d {
            Detector::GripperStall { opening: OpeningSource::Proprioception, .. } if !self.jaw_feedback => c.error(
                p,
                format!(
                    "gripper_stall reads the jaw opening from the gripper's servo output, which on {} is the commanded \
                     PWM, not the jaws' position: use `opening: front_camera` (with the rig's `jaw_gauge`), or set the \
                     rig's `mavlink.gripper.position_feedback: true` if that channel follows the jaws",
                    self.on
                ),
            ),
            Detector::GripperStall { opening: OpeningSource::FrontCamera, .. } => {
                self.camera(c, p, CameraName::Front, "the success detector");
                if !self.jaw_gauge {
                    c.error(
                        p,
                        format!(
                            "gripper_stall reads the jaws from the front camera through the rig's `jaw_gauge`, which the rig `{}` \
                             does not give (`aquabot calibrate jaws` writes one)",
                            self.rig.display()
                        ),
                    );
                }
            }
            Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => {
                for (i, inner) in of.iter().enumerate() {
                    self.jaws(c, &format!("{p}.of[{i}]"), inner);
                }
            }
            _ => {}
        }
    }

    fn camera(&self, c: &mut Checker, p: &str, cam: CameraName, who: &str) {
        if self.onboard.contains(&cam) {
            return;
        }
        let streams = if self.onboard.is_empty() {
            "none".to_string()
        } else {
            self.onboard.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")
        };
        c.error(
            p,
            format!(
                "{who} reads the `{}` camera, which the rig `{}` does not stream (its onboard_cameras: {streams})",
                cam.name(),
                self.rig.display()
            ),
        );
    }
}

fn truth_detectors(c: &mut Checker, p: &str, d: &Detector, on: &str) {
    match d {
        Detector::ObjectInRegion { .. } => {
            c.error(p, format!("object_in_region needs the objects' positions, which {on} does not report"))
        }
        Detector::All { of } | Detector::Any { of } | Detector::Sequence { of } => {
            for (i, inner) in of.iter().enumerate() {
                truth_detectors(c, &format!("{p}.of[{i}]"), inner, on);
            }
        }
        _ => {}
    }
}

/// A navigation controller's gains: each non-negative and finite, a proportional gain on every
/// loop, and an integral limit within full command.
fn pid_gains(c: &mut Checker, p: &str, g: &crate::task::PidGains) {
    for (name, axis) in [("horizontal", &g.horizontal), ("vertical", &g.vertical), ("yaw", &g.yaw)] {
        c.positive(&format!("{p}.{name}.p"), axis.p);
        c.non_negative(&format!("{p}.{name}.i"), axis.i);
        c.non_negative(&format!("{p}.{name}.d"), axis.d);
    }
    c.within(&format!("{p}.integral_limit"), g.integral_limit, 0.0, 1.0);
}
