//! What of a task's world an experiment may vary (a `sweep` over `grid.disturbance`) and
//! demonstrations may randomise (`training.randomise`): the water's current, the objects' mass
//! and how high the object starts. Each is a number written into a copy of the task.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::task::{ResetStep, TaskSpec};

/// One number of a task's world.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Disturbance {
    /// The mean current's speed, m/s, along its heading (the task's current's, or across the
    /// pool, +y, when the task's is still).
    CurrentMps,
    /// The mean current's heading in the horizontal plane, degrees from +x toward +y, at the
    /// task's current's speed.
    CurrentHeadingDeg,
    /// Gusts: the current's `sigma_mps`.
    GustMps,
    /// The mass of every object (or of the one named by `object`), kg; its volume stays.
    ObjectMassKg,
    /// How high the object starts, m: the height of the reset's `navigate_to` before its first
    /// `release` (where a held object is let go), else the objects' start height (one that
    /// starts in open water sinks to what is under it).
    StartHeightM,
}

impl Disturbance {
    pub const ALL: [Disturbance; 5] = [
        Disturbance::CurrentMps,
        Disturbance::CurrentHeadingDeg,
        Disturbance::GustMps,
        Disturbance::ObjectMassKg,
        Disturbance::StartHeightM,
    ];

    /// The name YAML spells it with.
    pub fn name(self) -> &'static str {
        match self {
            Disturbance::CurrentMps => "current_mps",
            Disturbance::CurrentHeadingDeg => "current_heading_deg",
            Disturbance::GustMps => "gust_mps",
            Disturbance::ObjectMassKg => "object_mass_kg",
            Disturbance::StartHeightM => "start_height_m",
        }
    }

    /// The lowest value it may take (a heading may take any).
    pub fn minimum(self) -> Option<f64> {
        match self {
            Disturbance::CurrentHeadingDeg => None,
            Disturbance::ObjectMassKg => Some(1e-3),
            _ => Some(0.0),
        }
    }

    /// Writes `value` into the task: `object` narrows a mass to one object.
    pub fn apply(self, task: &mut TaskSpec, value: f64, object: Option<&str>) {
        let current = &mut task.scene.current;
        let [x, y, z] = current.mean_mps;
        let speed = x.hypot(y);
        match self {
            Disturbance::CurrentMps => {
                let (cx, cy) = if speed > 1e-9 { (x / speed, y / speed) } else { (0.0, 1.0) };
                current.mean_mps = [value * cx, value * cy, z];
            }
            Disturbance::CurrentHeadingDeg => {
                let h = value.to_radians();
                current.mean_mps = [speed * h.cos(), speed * h.sin(), z];
            }
            Disturbance::GustMps => current.sigma_mps = value,
            Disturbance::ObjectMassKg => {
                for o in task.scene.objects.iter_mut().filter(|o| object.is_none_or(|n| n == o.name)) {
                    o.mass_kg = value;
                }
            }
            Disturbance::StartHeightM => {
                let release = task.reset.steps.iter().position(|s| matches!(s, ResetStep::Release { .. }));
                let before = &mut task.reset.steps[..release.unwrap_or(0)];
                match before.iter_mut().rev().find_map(|s| match s {
                    ResetStep::NavigateTo { position_m, .. } => Some(position_m),
                    _ => None,
                }) {
                    Some(p) => p[2] = value,
                    None => {
                        for o in task.scene.objects.iter_mut() {
                            o.start.min[2] = value;
                            o.start.max[2] = value;
                        }
                    }
                }
            }
        }
    }
}

impl std::fmt::Display for Disturbance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grasping() -> TaskSpec {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tasks/grasping.yaml");
        crate::load_task(&path).unwrap().spec
    }

    #[test]
    fn each_number_lands_where_the_task_keeps_it() {
        let mut t = grasping();
        t.scene.current.mean_mps = [0.0; 3];
        Disturbance::CurrentMps.apply(&mut t, 0.15, None);
        assert_eq!(t.scene.current.mean_mps, [0.0, 0.15, 0.0], "a still task's current runs across the pool");
        Disturbance::CurrentHeadingDeg.apply(&mut t, 180.0, None);
        let [x, y, _] = t.scene.current.mean_mps;
        assert!((x + 0.15).abs() < 1e-12 && y.abs() < 1e-12, "turned, same speed: {x} {y}");
        Disturbance::CurrentMps.apply(&mut t, 0.05, None);
        assert!((t.scene.current.mean_mps[0] + 0.05).abs() < 1e-12, "its heading kept");
        Disturbance::GustMps.apply(&mut t, 0.02, None);
        assert_eq!(t.scene.current.sigma_mps, 0.02);
        Disturbance::ObjectMassKg.apply(&mut t, 0.15, Some("rock"));
        assert_eq!(t.scene.objects[0].mass_kg, 0.15);
        // Grasping's rock starts in the jaws: its start height is where the reset lets it go.
        Disturbance::StartHeightM.apply(&mut t, 0.45, None);
        let ResetStep::NavigateTo { position_m, .. } = &t.reset.steps[1] else { panic!("{:?}", t.reset.steps[1]) };
        assert_eq!(position_m[2], 0.45);
        // A task whose reset releases nothing: the objects' start.
        t.reset.steps.retain(|s| matches!(s, ResetStep::SceneReset { .. }));
        Disturbance::StartHeightM.apply(&mut t, 0.3, None);
        assert_eq!((t.scene.objects[0].start.min[2], t.scene.objects[0].start.max[2]), (0.3, 0.3));
    }
}
