//! Vehicle parameters of a 3.8 kg FIFISH V-EVO-class ROV.
//!
//! Source: the published BlueROV2 Heavy Fossen model (von Benzon et al. 2022, "An Open-Source
//! Benchmark Simulator: Control of a BlueROV2 Underwater Robot", J. Mar. Sci. Eng.), scaled by
//! geometric similarity to 3.8 kg (lambda = (3.8/13.5)^(1/3) = 0.655): mass, inertia, added mass
//! and damping below are those scaled values. Thrust per thruster is ~8.6 N at full input,
//! F = k u|u| with a dead band |u| < 0.05 and a first-order lag (tau 0.1 s), as in UUV Simulator
//! and Stonefish. With these numbers the terminal surge speed at full thrust is ~0.6 m/s.
//!
//! The V-EVO's real thruster layout was not found. Assumed here: four horizontal thrusters at
//! +-45 deg at the corners (surge, sway, yaw) and two vertical ones fore and aft (heave, pitch).
//! Roll is not actuated and is held by the metacentric height (centre of buoyancy 1 cm above the
//! centre of gravity); the paper leaves roll out of its speed vector for the same reason.
//! The vehicle is trimmed neutrally buoyant, as operators ballast such ROVs.

/// Water density, kg/m^3 (fresh pool water).
pub const RHO_WATER: f64 = 1000.0;
/// Gravity, m/s^2.
pub const G: f64 = 9.81;

#[derive(Clone, Debug, PartialEq)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub volume_m3: f64,
    /// Diagonal rigid-body inertia about the CG, kg m^2.
    pub inertia: [f64; 3],
    /// Centre of buoyancy relative to the CG, body frame (x fwd, y left, z up), m.
    pub cb_m: [f64; 3],
    /// Added mass magnitudes X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot.
    pub added_mass: [f64; 6],
    /// Linear damping magnitudes per axis.
    pub linear_damping: [f64; 6],
    /// Quadratic damping magnitudes per axis.
    pub quadratic_damping: [f64; 6],
    /// Thrust at full input per thruster, N.
    pub thrust_max_n: f64,
    pub thruster_dead_band: f64,
    pub thruster_tau_s: f64,
    /// Thruster positions and unit thrust directions in the body frame.
    pub thrusters: Vec<([f64; 3], [f64; 3])>,
    /// Fraction of each axis' maximum wrench (surge, sway, heave, roll, pitch, yaw) that a full
    /// stick deflection asks for at gain 1, like a pilot's trimmed stick sensitivity: rotations
    /// are trimmed lower because the thrusters' lever arms make the small hull very quick to turn.
    /// Gains above 1/fraction saturate the thrusters (the paper's gains reach 3).
    pub stick_fraction: [f64; 6],
    /// Half extents of the hull box, m (V-EVO: 383 x 331 x 143 mm).
    pub hull_half_m: [f64; 3],
}

impl Default for VehicleParams {
    fn default() -> Self {
        let d = std::f64::consts::FRAC_1_SQRT_2;
        let (hx, hy) = (0.14, 0.12);
        VehicleParams {
            mass_kg: 3.8,
            volume_m3: 3.8 / RHO_WATER,
            inertia: [0.031, 0.028, 0.045],
            cb_m: [0.0, 0.0, 0.01],
            added_mass: [1.79, 2.00, 5.26, 0.023, 0.016, 0.027],
            linear_damping: [5.9, 5.9, 14.2, 0.15, 0.15, 0.3],
            quadratic_damping: [60.5, 93.2, 81.6, 0.14, 0.057, 0.18],
            thrust_max_n: 8.6,
            thruster_dead_band: 0.05,
            thruster_tau_s: 0.1,
            thrusters: vec![
                ([hx, -hy, 0.0], [d, d, 0.0]),
                ([hx, hy, 0.0], [d, -d, 0.0]),
                ([-hx, -hy, 0.0], [d, -d, 0.0]),
                ([-hx, hy, 0.0], [d, d, 0.0]),
                ([0.15, 0.0, 0.0], [0.0, 0.0, 1.0]),
                ([-0.15, 0.0, 0.0], [0.0, 0.0, 1.0]),
            ],
            stick_fraction: [0.35, 0.35, 0.35, 0.2, 0.2, 0.1],
            hull_half_m: [0.19, 0.165, 0.07],
        }
    }
}

/// The parallel-jaw gripper, mounted under the front of the hull.
#[derive(Clone, Debug, PartialEq)]
pub struct GripperParams {
    /// Centre of the space between the jaws, body frame, m.
    pub center_m: [f64; 3],
    /// Half length of the jaws along body x, m.
    pub jaw_half_length_m: f64,
    /// Half height of the jaws along body z, m.
    pub jaw_half_height_m: f64,
    pub jaw_thickness_m: f64,
    /// Gap between the jaws when fully open, m.
    pub max_gap_m: f64,
    /// Time for a full stroke at full rate command, s.
    pub stroke_s: f64,
    /// A grasp holds only if the object's speed relative to the jaws is below this when they close.
    pub max_grasp_speed_mps: f64,
    /// ... and the vehicle turns slower than this.
    pub max_grasp_turn_radps: f64,
    /// Largest force the closed jaws transmit before the object slips, N.
    pub grip_force_n: f64,
}

impl Default for GripperParams {
    fn default() -> Self {
        GripperParams {
            center_m: [0.25, 0.0, -0.07],
            jaw_half_length_m: 0.045,
            jaw_half_height_m: 0.045,
            jaw_thickness_m: 0.012,
            max_gap_m: 0.11,
            stroke_s: 1.0,
            max_grasp_speed_mps: 0.12,
            max_grasp_turn_radps: 0.8,
            grip_force_n: 25.0,
        }
    }
}
