//! Types shared by task and experiment specs: axes, vectors, regions.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A vector in metres (or m/s), `[x, y, z]` in the pool frame: x east, y north, z up, origin at
/// the pool's floor centre, so depth below the surface is `pool.size_m[2] - z`.
pub type Vec3 = [f64; 3];

/// One of the robot's six motion axes, as the normalised action names them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    Surge,
    Sway,
    Heave,
    Roll,
    Pitch,
    Yaw,
}

impl Axis {
    pub const ALL: [Axis; 6] = [Axis::Surge, Axis::Sway, Axis::Heave, Axis::Roll, Axis::Pitch, Axis::Yaw];

    /// The paper's tunable speed dimensions: every axis but roll.
    pub const PAPER: [Axis; 5] = [Axis::Surge, Axis::Sway, Axis::Heave, Axis::Yaw, Axis::Pitch];

    pub fn name(self) -> &'static str {
        match self {
            Axis::Surge => "surge",
            Axis::Sway => "sway",
            Axis::Heave => "heave",
            Axis::Roll => "roll",
            Axis::Pitch => "pitch",
            Axis::Yaw => "yaw",
        }
    }

    /// Index of this axis in the 8-D action `[surge, sway, heave, roll, pitch, yaw, open, close]`.
    pub fn action_index(self) -> usize {
        self as usize
    }

    pub fn from_name(s: &str) -> Option<Axis> {
        Axis::ALL.into_iter().find(|a| a.name() == s)
    }
}

impl std::fmt::Display for Axis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An axis-aligned box in the pool frame, metres.
///
/// ```yaml
/// region: {min: [-0.5, -0.5, 0.0], max: [0.5, 0.5, 0.2]}
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Region {
    pub min: Vec3,
    pub max: Vec3,
}

impl Region {
    pub fn contains(&self, p: Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
    pub fn center(&self) -> Vec3 {
        [0, 1, 2].map(|i| 0.5 * (self.min[i] + self.max[i]))
    }
}

/// A closed interval `[low, high]`, e.g. a yaw range in degrees.
pub type Range2 = [f64; 2];

pub(crate) mod defaults {
    //! Default values for spec fields, one function each because serde wants a path.
    pub fn zero() -> f64 {
        0.0
    }
    pub fn one() -> f64 {
        1.0
    }
    pub fn yes() -> bool {
        true
    }
}
