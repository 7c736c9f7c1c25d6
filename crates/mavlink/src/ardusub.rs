//! ArduSub's side of MAVLink, as a ground station and a vehicle see it: the stick mapping of
//! MANUAL_CONTROL, the gripper buttons, modes, arming, and the messages each side sends.
//!
//! Frames: AquaBot's body frame is x forward, y left, z up (FLU); MAVLink's is x forward, y right,
//! z down (FRD). So sway, pitch and yaw change sign on the wire, and ATTITUDE's pitch and yaw
//! (NED) are the negated FLU angles. Heave up is throttle above 500.

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
    HEARTBEAT_DATA, MANUAL_CONTROL_DATA,
};

use aquabot_spec::rig::{FlightMode, MavlinkGripper};
use aquabot_types::{action, Command};

/// MANUAL_CONTROL's stick range (x, y, r, s, t in [-1000, 1000]; z in [0, 1000]).
pub const STICK: f64 = 1000.0;
/// Throttle with no heave.
pub const Z_NEUTRAL: i16 = 500;
/// `enabled_extensions`: bit 0 says `s` (pitch) is valid, bit 1 `t` (roll).
pub const EXT_PITCH_ROLL: u8 = 0b11;
/// MAV_CMD_COMPONENT_ARM_DISARM's param2 that forces arming past pre-arm checks (unused here).
pub const FORCE_ARM: f32 = 21196.0;

fn stick(v: f64) -> i16 {
    (v.clamp(-1.0, 1.0) * STICK).round() as i16
}

fn button_mask(button: u8) -> (u16, u16) {
    if button < 16 {
        (1 << button, 0)
    } else {
        (0, 1 << (button - 16))
    }
}

/// The sticks and buttons for a command: the motion after the speed gains and the thrust cap,
/// each axis saturating at full deflection, and the gripper's open or close button held.
pub fn manual_control(cmd: &Command, target_system: u8, gripper: &MavlinkGripper) -> MANUAL_CONTROL_DATA {
    let cap = cmd.thrust_cap.clamp(0.0, 1.0);
    let m = cmd.scaled_motion().map(|v| v.clamp(-cap, cap));
    let (mut buttons, mut buttons2) = (0u16, 0u16);
    let press = |b: u8, on: bool, buttons: &mut u16, buttons2: &mut u16| {
        if on {
            let (lo, hi) = button_mask(b);
            *buttons |= lo;
            *buttons2 |= hi;
        }
    };
    let (open, close) = (cmd.action[action::OPEN] > 0.5, cmd.action[action::CLOSE] > 0.5);
    // Both at once cancel: the jaws hold still, as with no button.
    press(gripper.open_button, open && !close, &mut buttons, &mut buttons2);
    press(gripper.close_button, close && !open, &mut buttons, &mut buttons2);
    MANUAL_CONTROL_DATA {
        x: stick(m[action::SURGE]),
        y: stick(-m[action::SWAY]),
        z: (f64::from(Z_NEUTRAL) + m[action::HEAVE].clamp(-1.0, 1.0) * 500.0).round() as i16,
        r: stick(-m[action::YAW]),
        buttons,
        target: target_system,
        buttons2,
        enabled_extensions: EXT_PITCH_ROLL,
        s: stick(-m[action::PITCH]),
        t: stick(m[action::ROLL]),
        ..Default::default()
    }
}

/// Sticks that move nothing, with no button held: what the watchdog sends.
pub fn neutral(target_system: u8) -> MANUAL_CONTROL_DATA {
    MANUAL_CONTROL_DATA {
        z: Z_NEUTRAL,
        target: target_system,
        enabled_extensions: EXT_PITCH_ROLL,
        ..Default::default()
    }
}

/// The vehicle's reading of MANUAL_CONTROL: the 8-D action in AquaBot's frame (gains already
/// in the sticks). Pitch and roll count only where `enabled_extensions` says so.
pub fn action_from_manual_control(m: &MANUAL_CONTROL_DATA, gripper: &MavlinkGripper) -> [f64; action::DIM] {
    let axis = |v: i16| (f64::from(v) / STICK).clamp(-1.0, 1.0);
    let held = |b: u8| {
        let (lo, hi) = button_mask(b);
        (m.buttons & lo) != 0 || (m.buttons2 & hi) != 0
    };
    let mut a = [0.0; action::DIM];
    a[action::SURGE] = axis(m.x);
    a[action::SWAY] = -axis(m.y);
    a[action::HEAVE] = ((f64::from(m.z) - f64::from(Z_NEUTRAL)) / 500.0).clamp(-1.0, 1.0);
    a[action::YAW] = -axis(m.r);
    if m.enabled_extensions & 0b01 != 0 {
        a[action::PITCH] = -axis(m.s);
    }
    if m.enabled_extensions & 0b10 != 0 {
        a[action::ROLL] = axis(m.t);
    }
    a[action::OPEN] = f64::from(u8::from(held(gripper.open_button)));
    a[action::CLOSE] = f64::from(u8::from(held(gripper.close_button)));
    a
}

/// A ground station's HEARTBEAT (sent at 1 Hz).
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// An ArduSub vehicle's HEARTBEAT: a submarine with ArduPilot's custom modes.
pub fn vehicle_heartbeat(armed: bool, mode: FlightMode) -> MavMessage {
    let mut base_mode =
        MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    if armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_SUBMARINE,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode,
        system_status: if armed { MavState::MAV_STATE_ACTIVE } else { MavState::MAV_STATE_STANDBY },
        mavlink_version: 3,
    })
}

/// Whether a HEARTBEAT says armed (base_mode's safety-armed bit).
pub fn is_armed(h: &HEARTBEAT_DATA) -> bool {
    h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

/// COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM (400): param1 1 arms, 0 disarms.
pub fn arm_command(target_system: u8, target_component: u8, arm: bool) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: if arm { 1.0 } else { 0.0 },
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system,
        target_component,
        ..Default::default()
    })
}

/// COMMAND_LONG MAV_CMD_DO_SET_MODE (176) with ArduPilot's custom mode in param2.
pub fn mode_command(target_system: u8, target_component: u8, mode: FlightMode) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
        param2: mode.custom_mode() as f32,
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system,
        target_component,
        ..Default::default()
    })
}

/// The COMMAND_ACK a vehicle answers a command with.
pub fn ack(command: MavCmd, result: MavResult, target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result, target_system, target_component, ..Default::default() })
}

/// Fresh water's density and standard gravity: depth from absolute pressure.
const RHO_G: f64 = 1000.0 * 9.80665;
/// The surface's absolute pressure, Pa (the vehicle's own reference is not on the wire).
pub const SURFACE_PA: f64 = 101_325.0;

/// SCALED_PRESSURE2's press_abs (hPa) at a depth, and back.
pub fn pressure_hpa(depth_m: f64) -> f32 {
    ((SURFACE_PA + RHO_G * depth_m) / 100.0) as f32
}
pub fn depth_from_pressure(press_abs_hpa: f32) -> f64 {
    (f64::from(press_abs_hpa) * 100.0 - SURFACE_PA) / RHO_G
}

/// The gripper servo's PWM at an opening (0 closed .. 1 open), and back.
pub fn servo_pwm(opening: f64, g: &MavlinkGripper) -> u16 {
    let (c, o) = (f64::from(g.closed_pwm), f64::from(g.open_pwm));
    (c + opening.clamp(0.0, 1.0) * (o - c)).round() as u16
}
pub fn opening_from_pwm(pwm: u16, g: &MavlinkGripper) -> f64 {
    let (c, o) = (f64::from(g.closed_pwm), f64::from(g.open_pwm));
    ((f64::from(pwm) - c) / (o - c)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sticks_carry_the_scaled_motion_in_mavlinks_frame_and_come_back() {
        let g = MavlinkGripper::default();
        let mut cmd = Command::IDLE;
        cmd.action[..6].copy_from_slice(&[0.5, 0.25, -0.4, 0.1, -0.2, 0.3]);
        cmd.action[action::CLOSE] = 1.0;
        cmd.speed_gains = [2.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let m = manual_control(&cmd, 1, &g);
        assert_eq!((m.x, m.y, m.z, m.r, m.s, m.t), (1000, -250, 300, -300, 200, 100));
        assert_eq!(m.enabled_extensions, 0b11);
        assert_eq!(m.buttons, 1 << g.close_button);
        let back = action_from_manual_control(&m, &g);
        let want = [1.0, 0.25, -0.4, 0.1, -0.2, 0.3, 0.0, 1.0];
        for (b, w) in back.iter().zip(want) {
            assert!((b - w).abs() < 1e-3, "{back:?} vs {want:?}");
        }
    }

    #[test]
    fn the_thrust_cap_limits_every_stick_and_buttons_above_15_use_buttons2() {
        let g = MavlinkGripper { open_button: 20, ..MavlinkGripper::default() };
        let mut cmd = Command::IDLE;
        cmd.action = [1.0, -1.0, 1.0, 0.0, 0.0, -1.0, 1.0, 0.0];
        cmd.thrust_cap = 0.5;
        let m = manual_control(&cmd, 1, &g);
        assert_eq!((m.x, m.y, m.z, m.r), (500, 500, 750, 500));
        assert_eq!((m.buttons, m.buttons2), (0, 1 << 4));
        assert_eq!(action_from_manual_control(&m, &g)[action::OPEN], 1.0);
        let n = neutral(1);
        assert_eq!((n.x, n.y, n.z, n.r, n.s, n.t, n.buttons), (0, 0, 500, 0, 0, 0, 0));
    }

    #[test]
    fn depth_and_servo_round_trip() {
        let g = MavlinkGripper::default();
        assert!((depth_from_pressure(pressure_hpa(1.23)) - 1.23).abs() < 1e-3);
        assert_eq!(servo_pwm(0.5, &g), 1500);
        assert!((opening_from_pwm(1700, &g) - 0.75).abs() < 1e-9);
    }
}
