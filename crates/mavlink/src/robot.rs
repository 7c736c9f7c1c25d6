//! `MavlinkRobot`: a `Robot` over a MAVLink link to an ArduSub vehicle, driven as a pilot's
//! ground station drives it.
//!
//! Three threads, none of which waits on the engine's control loop:
//! - the receiver keeps the newest telemetry (HEARTBEAT, ATTITUDE, depth, the gripper servo),
//!   the command ACKs and the STATUSTEXTs;
//! - the link thread sends our HEARTBEAT at 1 Hz and the engine's newest command as
//!   MANUAL_CONTROL at `command_hz`, and is the **watchdog**: when telemetry has been silent for
//!   `link_timeout_ms`, or the engine has not sent a command for `control_timeout_ms`, it sends
//!   neutral sticks at once and from then on, and latches the fault (`link_lost`,
//!   `control_stalled`) that ends the trial;
//! - the caller's thread (the engine) only reads the shared state and sets the command.
//!
//! Dropping the robot disarms the vehicle.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};

use aquabot_robot::{FrameFeed, PoseFeed, Robot};
use aquabot_spec::rig::{DepthSource, FlightMode, MavlinkSpec};
use aquabot_types::{Backend, CameraId, Command, Fault, FixQuality, Frame, PoseEstimate, Proprioception, RobotError};

use crate::ardusub;
use crate::link::{Link, SigningKey};
use crate::MavlinkError;

/// What the vehicle last told us.
#[derive(Clone, Debug, Default)]
pub struct Telemetry {
    /// When any message of the vehicle last arrived.
    pub last_rx: Option<Instant>,
    pub heartbeats: u64,
    /// ATTITUDE messages received (the fastest telemetry stream).
    pub attitudes: u64,
    pub armed: bool,
    pub mode: Option<FlightMode>,
    /// Roll, pitch, yaw in AquaBot's frame (FLU), rad; and the body rates, rad/s.
    pub rpy_rad: [f64; 3],
    pub rates_radps: [f64; 3],
    pub depth_m: f64,
    pub gripper_opening: f64,
    pub gripper_rate: f64,
    gripper_at: Option<Instant>,
    /// COMMAND_ACKs not yet taken: (command, result).
    acks: Vec<(MavCmd, MavResult)>,
    /// STATUSTEXTs not yet taken: (severity, text).
    pub texts: VecDeque<(String, String)>,
}

/// The watchdog's record: when it first sent neutral and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Tripped {
    pub at: Instant,
    pub fault: Fault,
}

struct Shared {
    spec: MavlinkSpec,
    telemetry: Mutex<Telemetry>,
    /// The engine's newest command and when it was set; `None` before the first.
    command: Mutex<Option<(Command, Instant)>>,
    /// Whether a trial is under way (the control-stall watchdog watches only then).
    engaged: AtomicBool,
    tripped: Mutex<Option<Tripped>>,
    stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// An onboard frame older than this (since it arrived) is no frame: its stream stopped.
const STALE_FRAME_S: f64 = 1.0;

/// One of the vehicle's own cameras: its feed, how old a frame is when it arrives, the newest.
struct Onboard {
    id: CameraId,
    feed: Box<dyn FrameFeed>,
    latency_s: f64,
    newest: Option<Frame>,
    /// The feed's error, logged once.
    failed: bool,
}

/// A vehicle over MAVLink.
pub struct MavlinkRobot {
    link: Link,
    /// The pool cameras' fix, where the rig gives a feed.
    pose: Option<Box<dyn PoseFeed>>,
    /// The vehicle's own cameras the rig streams, and the newest frame of each.
    cameras: Vec<Onboard>,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    started: Instant,
}

impl MavlinkRobot {
    /// Opens the link (signed with `signing`, where the rig gives a key), waits for the
    /// vehicle's HEARTBEAT, sets the rig's mode and arms, each confirmed by the vehicle's ACK and
    /// HEARTBEAT within `connect_timeout_s`.
    pub fn connect(spec: &MavlinkSpec, signing: Option<&SigningKey>) -> Result<MavlinkRobot, MavlinkError> {
        let link = Link::open(&spec.url, spec.system_id, spec.component_id, Duration::from_millis(20), signing)?;
        let shared = Arc::new(Shared {
            spec: spec.clone(),
            telemetry: Mutex::new(Telemetry::default()),
            command: Mutex::new(None),
            engaged: AtomicBool::new(false),
            tripped: Mutex::new(None),
            stop: AtomicBool::new(false),
        });
        let threads = vec![
            spawn("mavlink-rx", {
                let (link, shared) = (link.clone(), shared.clone());
                move || receive(&link, &shared)
            })?,
            spawn("mavlink-link", {
                let (link, shared) = (link.clone(), shared.clone());
                move || drive(&link, &shared)
            })?,
        ];
        let mut robot =
            MavlinkRobot { link, pose: None, cameras: Vec::new(), shared, threads, started: Instant::now() };
        let within = robot.timeout();
        robot.wait_for("HEARTBEAT from the vehicle", within, |t| t.heartbeats > 0)?;
        let mode = ardusub::mode_command(spec.target_system, spec.target_component, spec.mode);
        robot.command(mode, MavCmd::MAV_CMD_DO_SET_MODE, within)?;
        let mode = spec.mode;
        robot.wait_for("HEARTBEAT in the rig's mode", within, |t| t.mode == Some(mode))?;
        robot.set_armed(true, within)?;
        Ok(robot)
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.shared.spec.connect_timeout_s)
    }

    fn timed_out(&self, what: &'static str, after: Duration) -> MavlinkError {
        MavlinkError::Timeout { what, url: self.shared.spec.url.clone(), after_s: after.as_secs_f64() }
    }

    /// Waits (polling the receiver's state) until `done` holds, or fails naming `what`.
    fn wait_for(
        &self,
        what: &'static str,
        within: Duration,
        done: impl Fn(&Telemetry) -> bool,
    ) -> Result<(), MavlinkError> {
        let deadline = Instant::now() + within;
        loop {
            if done(&lock(&self.shared.telemetry)) {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(self.timed_out(what, within));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends a COMMAND_LONG and waits for its ACK; anything but ACCEPTED is an error.
    fn command(&self, msg: MavMessage, cmd: MavCmd, within: Duration) -> Result<(), MavlinkError> {
        lock(&self.shared.telemetry).acks.retain(|(c, _)| *c != cmd);
        let deadline = Instant::now() + within;
        let mut next_send = Instant::now();
        loop {
            if Instant::now() >= next_send {
                self.link.send(&msg)?;
                next_send = Instant::now() + Duration::from_millis(500);
            }
            let result = {
                let mut t = lock(&self.shared.telemetry);
                let found = t.acks.iter().position(|(c, _)| *c == cmd);
                found.map(|i| t.acks.remove(i).1)
            };
            match result {
                Some(MavResult::MAV_RESULT_ACCEPTED) => return Ok(()),
                Some(r) => return Err(MavlinkError::Refused { command: format!("{cmd:?}"), result: format!("{r:?}") }),
                None if Instant::now() > deadline => return Err(self.timed_out("ACK of a command", within)),
                None => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    }

    /// Arms or disarms, confirmed by ACK and HEARTBEAT within `within`.
    pub fn set_armed(&mut self, arm: bool, within: Duration) -> Result<(), MavlinkError> {
        let s = &self.shared.spec;
        let msg = ardusub::arm_command(s.target_system, s.target_component, arm);
        self.command(msg, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, within)?;
        let what = if arm { "HEARTBEAT saying armed" } else { "HEARTBEAT saying disarmed" };
        self.wait_for(what, within, |t| t.armed == arm)
    }

    /// Takes its pose fix from `feed` (the rig's pool cameras).
    pub fn with_pose_feed(mut self, feed: Box<dyn PoseFeed>) -> Self {
        self.pose = Some(feed);
        self
    }

    /// Takes camera `id`'s frames from `feed`, each captured `latency_s` before it arrived.
    pub fn with_camera(mut self, id: CameraId, feed: Box<dyn FrameFeed>, latency_s: f64) -> Self {
        self.cameras.retain(|c| c.id != id);
        self.cameras.push(Onboard { id, feed, latency_s, newest: None, failed: false });
        self
    }

    /// The newest telemetry (for tools and tests).
    pub fn telemetry(&self) -> Telemetry {
        lock(&self.shared.telemetry).clone()
    }

    /// When and why the watchdog sent neutral, if it has.
    pub fn tripped(&self) -> Option<Tripped> {
        lock(&self.shared.tripped).clone()
    }

    /// Clears a tripped watchdog once the link is back (telemetry fresh again): the next
    /// trial may start. Returns whether it was cleared.
    pub fn rearm_watchdog(&mut self) -> bool {
        let fresh = lock(&self.shared.telemetry)
            .last_rx
            .is_some_and(|t| t.elapsed() < Duration::from_millis(self.shared.spec.link_timeout_ms));
        if fresh {
            *lock(&self.shared.tripped) = None;
            *lock(&self.shared.command) = None;
            self.shared.engaged.store(false, Ordering::SeqCst);
        }
        fresh
    }

    fn fault_now(&self) -> Option<Fault> {
        lock(&self.shared.tripped).as_ref().map(|t| t.fault.clone())
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> Result<JoinHandle<()>, MavlinkError> {
    std::thread::Builder::new().name(name.into()).spawn(f).map_err(|e| MavlinkError::Send(format!("thread: {e}")))
}

/// The receiver: every message of the target vehicle updates the telemetry.
fn receive(link: &Link, shared: &Shared) {
    let spec = &shared.spec;
    while !shared.stop.load(Ordering::Relaxed) {
        let Some((header, msg)) = link.recv() else { continue };
        if header.system_id != u32::from(spec.target_system) {
            continue;
        }
        let now = Instant::now();
        let mut t = lock(&shared.telemetry);
        t.last_rx = Some(now);
        match msg {
            MavMessage::HEARTBEAT(h) => {
                t.heartbeats += 1;
                t.armed = ardusub::is_armed(&h);
                t.mode = FlightMode::from_custom_mode(h.custom_mode);
            }
            MavMessage::ATTITUDE(a) => {
                t.attitudes += 1;
                t.rpy_rad = [f64::from(a.roll), -f64::from(a.pitch), -f64::from(a.yaw)];
                t.rates_radps = [f64::from(a.rollspeed), -f64::from(a.pitchspeed), -f64::from(a.yawspeed)];
            }
            MavMessage::VFR_HUD(v) if spec.depth == DepthSource::VfrHud => t.depth_m = -f64::from(v.alt),
            MavMessage::SCALED_PRESSURE2(p) if spec.depth == DepthSource::ScaledPressure2 => {
                t.depth_m = ardusub::depth_from_pressure(p.press_abs);
            }
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                let pwm = servo_raw(&s, spec.gripper.servo_channel);
                let opening = ardusub::opening_from_pwm(pwm, &spec.gripper);
                if let Some(at) = t.gripper_at {
                    let dt = now.duration_since(at).as_secs_f64();
                    if dt > 1e-3 {
                        t.gripper_rate = (opening - t.gripper_opening) / dt;
                    }
                }
                t.gripper_opening = opening;
                t.gripper_at = Some(now);
            }
            MavMessage::COMMAND_ACK(a) => t.acks.push((a.command, a.result)),
            MavMessage::STATUSTEXT(s) => {
                let text = s.text.to_str().unwrap_or("").trim_end_matches('\0').to_string();
                let severity = format!("{:?}", s.severity).trim_start_matches("MAV_SEVERITY_").to_lowercase();
                if t.texts.len() < 256 {
                    t.texts.push_back((severity, text));
                }
            }
            _ => {}
        }
    }
}

fn servo_raw(s: &mavlink::dialects::ardupilotmega::SERVO_OUTPUT_RAW_DATA, channel: u8) -> u16 {
    [
        s.servo1_raw,
        s.servo2_raw,
        s.servo3_raw,
        s.servo4_raw,
        s.servo5_raw,
        s.servo6_raw,
        s.servo7_raw,
        s.servo8_raw,
        s.servo9_raw,
        s.servo10_raw,
        s.servo11_raw,
        s.servo12_raw,
        s.servo13_raw,
        s.servo14_raw,
        s.servo15_raw,
        s.servo16_raw,
    ][usize::from(channel.clamp(1, 16)) - 1]
}

/// The link thread: heartbeat, the command stream, and the watchdog.
fn drive(link: &Link, shared: &Shared) {
    let spec = &shared.spec;
    let period = Duration::from_secs_f64(1.0 / spec.command_hz);
    // Checked more often than commands are sent, so neutral goes out within a few ms.
    let check = Duration::from_millis(5).min(period);
    let (mut next_heartbeat, mut next_command) = (Instant::now(), Instant::now());
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let newly_tripped = watchdog(shared, now);
        if now >= next_heartbeat {
            // A failed send is a lost link, which the telemetry timeout reports.
            let _ = link.send(&ardusub::gcs_heartbeat());
            next_heartbeat = now + Duration::from_secs(1);
        }
        if now >= next_command || newly_tripped {
            let tripped = lock(&shared.tripped).is_some();
            let sticks = match *lock(&shared.command) {
                Some((cmd, _)) if !tripped => ardusub::manual_control(&cmd, spec.target_system, &spec.gripper),
                _ => ardusub::neutral(spec.target_system),
            };
            let _ = link.send(&MavMessage::MANUAL_CONTROL(sticks));
            // On a fixed schedule, so the rate holds at command_hz; after a late wake-up, resync.
            next_command = (next_command + period).max(now);
        }
        std::thread::sleep(check);
    }
}

/// Trips the watchdog when telemetry or the engine went silent; says whether it just did.
fn watchdog(shared: &Shared, now: Instant) -> bool {
    let spec = &shared.spec;
    if lock(&shared.tripped).is_some() {
        return false;
    }
    let silent_for = lock(&shared.telemetry).last_rx.map(|t| now.saturating_duration_since(t));
    let link_ms = spec.link_timeout_ms;
    let fault = match silent_for {
        Some(d) if d > Duration::from_millis(link_ms) => Some(Fault::LinkLost(format!(
            "no telemetry from the vehicle for {} ms (link_timeout_ms {link_ms})",
            d.as_millis()
        ))),
        _ if shared.engaged.load(Ordering::SeqCst) => {
            let since = lock(&shared.command).map(|(_, at)| now.saturating_duration_since(at));
            let ctl_ms = spec.control_timeout_ms;
            since.filter(|d| *d > Duration::from_millis(ctl_ms)).map(|d| {
                Fault::ControlStalled(format!(
                    "no command from the control loop for {} ms (control_timeout_ms {ctl_ms})",
                    d.as_millis()
                ))
            })
        }
        _ => None,
    };
    match fault {
        Some(fault) => {
            tracing::warn!(%fault, "watchdog: neutral sticks sent");
            *lock(&shared.tripped) = Some(Tripped { at: now, fault });
            true
        }
        None => false,
    }
}

impl Robot for MavlinkRobot {
    fn backend(&self) -> Backend {
        Backend::Mavlink
    }
    fn time_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
    fn send(&mut self, cmd: &Command) -> Result<(), RobotError> {
        if let Some(f) = self.fault_now() {
            return Err(RobotError::Faulted(f));
        }
        *lock(&self.shared.command) = Some((*cmd, Instant::now()));
        self.shared.engaged.store(true, Ordering::SeqCst);
        Ok(())
    }
    fn advance(&mut self, _dt_s: f64) -> Result<(), RobotError> {
        // Time passes on the engine's wall clock; the link threads run on their own.
        match self.fault_now() {
            Some(f) => Err(RobotError::Faulted(f)),
            None => Ok(()),
        }
    }
    fn proprioception(&mut self) -> Proprioception {
        let t = lock(&self.shared.telemetry);
        Proprioception {
            t_s: self.started.elapsed().as_secs_f64(),
            gripper_opening: t.gripper_opening,
            gripper_rate: t.gripper_rate,
            rpy_rad: t.rpy_rad,
            rates_radps: t.rates_radps,
            depth_m: t.depth_m,
        }
    }
    fn pose_estimate(&mut self) -> PoseEstimate {
        let imu = self.proprioception();
        match self.pose.as_mut() {
            Some(feed) => feed.latest(&imu),
            // No pool cameras: attitude from the IMU, no position.
            None => {
                PoseEstimate { t_s: imu.t_s, position_m: [0.0; 3], rpy_rad: imu.rpy_rad, quality: FixQuality::None }
            }
        }
    }
    fn frame(&mut self, camera: CameraId) -> Option<&Frame> {
        let now = self.started.elapsed().as_secs_f64();
        let cam = self.cameras.iter_mut().find(|c| c.id == camera)?;
        match cam.feed.take_newest() {
            Ok(Some(mut f)) => {
                // On this robot's clock: it arrived now, and was exposed its latency before.
                f.camera = camera;
                f.available_s = now;
                f.captured_s = now - cam.latency_s;
                cam.newest = Some(f);
            }
            Ok(None) => {}
            Err(e) if !cam.failed => {
                tracing::warn!(camera = camera.name(), error = %e, "onboard camera stopped");
                cam.failed = true;
            }
            Err(_) => {}
        }
        // A stream that stopped gives no frame: a policy must not act on an old one forever.
        cam.newest.as_ref().filter(|f| now - f.available_s < STALE_FRAME_S)
    }
    fn stream_cameras(&mut self, _cameras: &[CameraId]) {}
    fn fault(&self) -> Option<Fault> {
        self.fault_now()
    }
    fn take_status_texts(&mut self) -> Vec<(String, String)> {
        lock(&self.shared.telemetry).texts.drain(..).collect()
    }
    fn recover(&mut self) -> Result<(), RobotError> {
        let within = self.timeout();
        let fresh = Duration::from_millis(self.shared.spec.link_timeout_ms);
        let back = |t: &Telemetry| t.last_rx.is_some_and(|r| r.elapsed() < fresh);
        let connect = |e: MavlinkError| RobotError::Connect(e.to_string());
        self.wait_for("telemetry from the vehicle again", within, back).map_err(connect)?;
        // What it says of itself now (its failsafe may have disarmed it while we were cut off):
        // a HEARTBEAT that left after the link came back.
        let seen = lock(&self.shared.telemetry).heartbeats;
        self.wait_for("a fresh HEARTBEAT", within, |t| t.heartbeats > seen).map_err(connect)?;
        self.rearm_watchdog();
        // The vehicle's own failsafe may have disarmed it, or a person changed its mode.
        let (armed, mode) = {
            let t = lock(&self.shared.telemetry);
            (t.armed, t.mode)
        };
        let s = self.shared.spec.clone();
        if mode != Some(s.mode) {
            let msg = ardusub::mode_command(s.target_system, s.target_component, s.mode);
            self.command(msg, MavCmd::MAV_CMD_DO_SET_MODE, within).map_err(connect)?;
        }
        if !armed {
            self.set_armed(true, within).map_err(connect)?;
        }
        tracing::info!("the vehicle is back: link fresh, armed, in its mode");
        Ok(())
    }
    fn hold(&mut self) {
        self.shared.engaged.store(false, Ordering::SeqCst);
        *lock(&self.shared.command) = None;
    }
}

impl Drop for MavlinkRobot {
    fn drop(&mut self) {
        // Stop commanding, then disarm (best effort: the vehicle's own GCS failsafe follows).
        self.shared.engaged.store(false, Ordering::SeqCst);
        *lock(&self.shared.command) = None;
        let s = &self.shared.spec;
        let _ = self.link.send(&MavMessage::MANUAL_CONTROL(ardusub::neutral(s.target_system)));
        if lock(&self.shared.telemetry).armed {
            // At most a second: with the link gone the vehicle's own GCS failsafe disarms it.
            if let Err(e) = self.set_armed(false, self.timeout().min(Duration::from_secs(1))) {
                tracing::warn!(error = %e, "could not confirm the vehicle disarmed");
            }
        }
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
