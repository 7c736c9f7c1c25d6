//! Any `Robot` served as an ArduSub vehicle: what `aquabot sim serve` runs, so that a ground
//! station (ours, pymavlink's, MAVProxy, QGroundControl) drives the simulator over the same
//! protocol as a BlueROV2.
//!
//! Like ArduSub it sends HEARTBEAT as a submarine with ArduPilot's custom modes, ATTITUDE,
//! VFR_HUD, SCALED_PRESSURE2 and SERVO_OUTPUT_RAW; takes MANUAL_CONTROL only from the ground
//! station's system id and only when addressed to it, and only while armed; answers arming and
//! mode commands with COMMAND_ACK; and has the GCS failsafe: no contact for 2.5 s disarms it
//! (FS_GCS_ENABLE = 2, ArduSub's default), announced by STATUSTEXT.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavMessage, MavResult, MavSeverity, ATTITUDE_DATA, SCALED_PRESSURE2_DATA, SERVO_OUTPUT_RAW_DATA,
    STATUSTEXT_DATA, VFR_HUD_DATA,
};

use aquabot_robot::Robot;
use aquabot_spec::rig::{FlightMode, MavlinkGripper};
use aquabot_types::{action, Command, TICK_S};

use crate::ardusub;
use crate::link::Link;
use crate::MavlinkError;

/// How the served vehicle presents itself.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Where to reach the ground station: `udpout:127.0.0.1:14550` as a BlueROV2's companion
    /// sends to the topside, or `udpin:` to listen.
    pub url: String,
    /// The vehicle's system id (SYSID_THISMAV).
    pub system_id: u8,
    /// The ground station it obeys (SYSID_MYGCS).
    pub gcs_system_id: u8,
    pub gripper: MavlinkGripper,
    /// ATTITUDE messages per second (the others come at 10 Hz, HEARTBEAT at 1 Hz).
    pub attitude_hz: f64,
    /// Seconds without ground-station contact before the failsafe disarms (FS_GCS_TIMEOUT).
    pub gcs_timeout_s: f64,
    /// Stop after this many seconds (`None`: until `stop`).
    pub duration_s: Option<f64>,
    /// Sign what it sends and take only messages signed with this key (ArduSub's signing).
    pub signing: Option<crate::link::SigningKey>,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            url: "udpout:127.0.0.1:14550".into(),
            system_id: 1,
            gcs_system_id: 255,
            gripper: MavlinkGripper::default(),
            attitude_hz: 50.0,
            gcs_timeout_s: 2.5,
            duration_s: None,
            signing: None,
        }
    }
}

/// What a serving session saw, for its log and the tests.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServeStats {
    pub ticks: u64,
    pub manual_controls: u64,
    pub ignored_manual_controls: u64,
    pub failsafes: u64,
    pub arms: u64,
    pub disarms: u64,
    /// Ticks that came more than one tick late (the host could not keep real time).
    pub late_ticks: u64,
    /// Messages that could not be sent (the ground station gone: a closed TCP link).
    pub send_failures: u64,
}

/// What a caller may watch or add to each tick of a served robot (a bench's clock, camera
/// streams); every method does nothing by default.
pub trait ServeHooks {
    /// A new MANUAL_CONTROL's action reached the robot at `at`.
    fn applied(&mut self, _at: Instant, _action: &[f64; action::DIM]) {}
    /// The robot has advanced one tick (it may be asked for frames now).
    fn ticked(&mut self, _robot: &mut dyn Robot) {}
}

/// No hooks.
pub struct NoHooks;
impl ServeHooks for NoHooks {}

struct Vehicle<'a> {
    robot: &'a mut dyn Robot,
    hooks: &'a mut dyn ServeHooks,
    /// A MANUAL_CONTROL arrived since the last tick applied one.
    fresh: bool,
    link: Link,
    opts: ServeOptions,
    armed: bool,
    mode: FlightMode,
    action: [f64; action::DIM],
    last_gcs: Option<Instant>,
    stats: ServeStats,
}

/// Serves `robot` (already placed in its scene) in real time until `stop` is set or the
/// duration passes. Each 10 ms tick it applies the newest sticks, advances the robot one tick
/// and sends the telemetry that is due.
pub fn serve(robot: &mut dyn Robot, opts: ServeOptions, stop: &AtomicBool) -> Result<ServeStats, MavlinkError> {
    serve_with(robot, opts, stop, &mut NoHooks)
}

/// [`serve`], with `hooks` called as the robot is driven.
pub fn serve_with(
    robot: &mut dyn Robot,
    opts: ServeOptions,
    stop: &AtomicBool,
    hooks: &mut dyn ServeHooks,
) -> Result<ServeStats, MavlinkError> {
    let link = Link::open(&opts.url, opts.system_id, 1, Duration::from_millis(20), opts.signing.as_ref())?;
    let (tx, rx) = mpsc::channel();
    let rx_stop = std::sync::Arc::new(AtomicBool::new(false));
    let receiver = {
        let (link, rx_stop) = (link.clone(), rx_stop.clone());
        std::thread::Builder::new()
            .name("vehicle-rx".into())
            .spawn(move || {
                while !rx_stop.load(Ordering::Relaxed) {
                    if let Some(m) = link.recv() {
                        if tx.send((Instant::now(), m)).is_err() {
                            break;
                        }
                    }
                }
            })
            .map_err(|e| MavlinkError::Send(format!("thread: {e}")))?
    };
    let mut v = Vehicle {
        robot,
        hooks,
        fresh: false,
        link,
        opts,
        armed: false,
        mode: FlightMode::Manual,
        action: [0.0; action::DIM],
        last_gcs: None,
        stats: ServeStats::default(),
    };
    let result = v.run(&rx, stop);
    rx_stop.store(true, Ordering::Relaxed);
    let _ = receiver.join();
    result.map(|()| v.stats)
}

impl Vehicle<'_> {
    fn run(
        &mut self,
        rx: &mpsc::Receiver<(Instant, (mavlink::MavHeader, MavMessage))>,
        stop: &AtomicBool,
    ) -> Result<(), MavlinkError> {
        let start = Instant::now();
        let attitude_every = ((1.0 / self.opts.attitude_hz) / TICK_S).round().max(1.0) as u64;
        while !stop.load(Ordering::Relaxed) && self.opts.duration_s.is_none_or(|d| start.elapsed().as_secs_f64() < d) {
            while let Ok((at, (header, msg))) = rx.try_recv() {
                self.handle(at, header, msg)?;
            }
            self.failsafe()?;
            let cmd = Command { action: if self.armed { self.action } else { [0.0; action::DIM] }, ..Command::IDLE };
            self.robot.send(&cmd).map_err(|e| MavlinkError::Vehicle(e.to_string()))?;
            if std::mem::take(&mut self.fresh) && self.armed {
                self.hooks.applied(Instant::now(), &cmd.action);
            }
            self.robot.advance(TICK_S).map_err(|e| MavlinkError::Vehicle(e.to_string()))?;
            self.hooks.ticked(&mut *self.robot);
            self.stats.ticks += 1;
            let t = self.stats.ticks;
            if t % 100 == 1 {
                self.say(&ardusub::vehicle_heartbeat(self.armed, self.mode))?;
            }
            if t.is_multiple_of(attitude_every) {
                self.send_attitude(start)?;
            }
            if t.is_multiple_of(10) {
                self.send_slow_telemetry(start)?;
            }
            // Real time: the next tick is due t ticks after the start.
            let due = start + Duration::from_secs_f64(t as f64 * TICK_S);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            } else if now - due > Duration::from_secs_f64(TICK_S) {
                self.stats.late_ticks += 1;
            }
        }
        Ok(())
    }

    fn handle(&mut self, at: Instant, header: mavlink::MavHeader, msg: MavMessage) -> Result<(), MavlinkError> {
        let from_gcs = header.system_id == u32::from(self.opts.gcs_system_id);
        let sender = u8::try_from(header.system_id).unwrap_or(u8::MAX);
        let me = self.opts.system_id;
        match msg {
            MavMessage::HEARTBEAT(_) if from_gcs => self.last_gcs = Some(at),
            MavMessage::MANUAL_CONTROL(m) => {
                if from_gcs && m.target == me {
                    self.last_gcs = Some(at);
                    self.stats.manual_controls += 1;
                    self.action = ardusub::action_from_manual_control(&m, &self.opts.gripper);
                    self.fresh = true;
                } else {
                    self.stats.ignored_manual_controls += 1;
                }
            }
            MavMessage::COMMAND_LONG(c) if c.target_system == me => {
                let result = match c.command {
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                        if from_gcs {
                            self.set_armed(c.param1 > 0.5)?;
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            MavResult::MAV_RESULT_DENIED
                        }
                    }
                    MavCmd::MAV_CMD_DO_SET_MODE => match FlightMode::from_custom_mode(c.param2 as u32) {
                        Some(mode) => {
                            self.mode = mode;
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        None => MavResult::MAV_RESULT_UNSUPPORTED,
                    },
                    _ => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                if from_gcs {
                    self.last_gcs = Some(at);
                }
                self.say(&ardusub::ack(c.command, result, sender, header.component_id))?;
            }
            // SET_MODE is deprecated in favour of MAV_CMD_DO_SET_MODE, but ground stations still send it.
            #[allow(deprecated)]
            MavMessage::SET_MODE(m) if m.target_system == me => {
                if let Some(mode) = FlightMode::from_custom_mode(m.custom_mode) {
                    self.mode = mode;
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// Sends `msg` to the ground station. A failure is the ground station gone (a TCP peer that
    /// closed): counted, and the vehicle goes on as a vehicle does, its failsafe watching.
    fn say(&mut self, msg: &MavMessage) -> Result<(), MavlinkError> {
        if let Err(e) = self.link.send(msg) {
            if self.stats.send_failures == 0 {
                tracing::warn!(error = %e, "cannot send to the ground station");
            }
            self.stats.send_failures += 1;
        }
        Ok(())
    }

    fn set_armed(&mut self, arm: bool) -> Result<(), MavlinkError> {
        if arm != self.armed {
            if arm {
                self.stats.arms += 1;
            } else {
                self.stats.disarms += 1;
                self.action = [0.0; action::DIM];
            }
            self.armed = arm;
            self.status(MavSeverity::MAV_SEVERITY_INFO, if arm { "Arming motors" } else { "Disarming motors" })?;
            self.say(&ardusub::vehicle_heartbeat(self.armed, self.mode))?;
        }
        Ok(())
    }

    /// ArduSub's GCS failsafe (FS_GCS_ENABLE 2): armed and no contact for the timeout disarms.
    fn failsafe(&mut self) -> Result<(), MavlinkError> {
        let lost = self.last_gcs.is_some_and(|t| t.elapsed().as_secs_f64() > self.opts.gcs_timeout_s);
        if self.armed && lost {
            self.stats.failsafes += 1;
            self.status(MavSeverity::MAV_SEVERITY_CRITICAL, "Lost manual control")?;
            self.set_armed(false)?;
        }
        Ok(())
    }

    fn status(&mut self, severity: MavSeverity, text: &str) -> Result<(), MavlinkError> {
        self.say(&MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text.into(), ..Default::default() }))
    }

    fn send_attitude(&mut self, start: Instant) -> Result<(), MavlinkError> {
        let p = self.robot.proprioception();
        let [r, pi, y] = p.rpy_rad;
        let [rr, pr, yr] = p.rates_radps;
        self.say(&MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: start.elapsed().as_millis() as u32,
            roll: r as f32,
            pitch: -pi as f32,
            yaw: -y as f32,
            rollspeed: rr as f32,
            pitchspeed: -pr as f32,
            yawspeed: -yr as f32,
        }))
    }

    fn send_slow_telemetry(&mut self, start: Instant) -> Result<(), MavlinkError> {
        let p = self.robot.proprioception();
        let ms = start.elapsed().as_millis() as u32;
        let heading = (-p.rpy_rad[2]).to_degrees().rem_euclid(360.0) as i16;
        self.say(&MavMessage::VFR_HUD(VFR_HUD_DATA { alt: -p.depth_m as f32, heading, ..Default::default() }))?;
        self.say(&MavMessage::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
            time_boot_ms: ms,
            press_abs: ardusub::pressure_hpa(p.depth_m),
            temperature: 2000,
            ..Default::default()
        }))?;
        let pwm = ardusub::servo_pwm(p.gripper_opening, &self.opts.gripper);
        let mut servos = SERVO_OUTPUT_RAW_DATA { time_usec: ms.wrapping_mul(1000), ..Default::default() };
        for (ch, slot) in [
            &mut servos.servo1_raw,
            &mut servos.servo2_raw,
            &mut servos.servo3_raw,
            &mut servos.servo4_raw,
            &mut servos.servo5_raw,
            &mut servos.servo6_raw,
            &mut servos.servo7_raw,
            &mut servos.servo8_raw,
            &mut servos.servo9_raw,
            &mut servos.servo10_raw,
            &mut servos.servo11_raw,
            &mut servos.servo12_raw,
            &mut servos.servo13_raw,
            &mut servos.servo14_raw,
            &mut servos.servo15_raw,
            &mut servos.servo16_raw,
        ]
        .into_iter()
        .enumerate()
        {
            *slot = if ch + 1 == usize::from(self.opts.gripper.servo_channel) { pwm } else { 1500 };
        }
        self.say(&MavMessage::SERVO_OUTPUT_RAW(servos))
    }
}
