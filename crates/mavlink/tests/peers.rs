//! `MavlinkRobot` against a vehicle written with pymavlink (tests/peers/vehicle.py), an
//! implementation of MAVLink that is not ours: what reaches the wire, field by field, and the
//! watchdog's neutral sticks when the link is cut or the control loop stalls.

use std::path::PathBuf;
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use aquabot_mavlink::MavlinkRobot;
use aquabot_robot::Robot;
use aquabot_spec::rig::MavlinkSpec;
use aquabot_types::{action, Command, Fault, RobotError};
use serde_json::Value;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The tests here run one at a time: each picks a free port by binding and releasing it, and
/// two tests at once could be handed the same port before their robots bind it (a clean-clone run saw
/// "Address already in use").
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A UDP port free on loopback now.
fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn vehicle(port: u16, seconds: f64, extra: &[&str]) -> Child {
    vehicle_at(&format!("udpout:127.0.0.1:{port}"), seconds, extra)
}

/// The pymavlink vehicle on its connection string `url`.
fn vehicle_at(url: &str, seconds: f64, extra: &[&str]) -> Child {
    let python = repo().join(".venv/bin/python");
    assert!(python.exists(), "{} is missing: run ./test.sh, which makes the venv", python.display());
    Process::new(python)
        .arg(repo().join("tests/peers/vehicle.py"))
        .arg(url)
        .arg(seconds.to_string())
        .args(extra)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

fn report(child: Child) -> Value {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "vehicle.py failed: {:?}", out.status);
    serde_json::from_slice(&out.stdout).unwrap()
}

fn spec(port: u16, extra: Value) -> MavlinkSpec {
    let mut v = serde_json::json!({"url": format!("udpin:127.0.0.1:{port}"), "connect_timeout_s": 10.0});
    v.as_object_mut().unwrap().extend(extra.as_object().unwrap().clone());
    serde_json::from_value(v).unwrap()
}

fn command() -> Command {
    let mut c = Command::IDLE;
    c.action[..6].copy_from_slice(&[0.5, 0.25, -0.4, 0.1, -0.2, 0.3]);
    c.action[action::CLOSE] = 1.0;
    c
}

/// Sends `cmd` every 10 ms (as the engine's 100 Hz loop does) for `secs`, or until a fault.
fn drive(robot: &mut MavlinkRobot, cmd: &Command, secs: f64) -> Option<RobotError> {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        if let Err(e) = robot.send(cmd).and_then(|()| robot.advance(0.01)) {
            return Some(e);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

fn is_neutral(m: &Value) -> bool {
    ["x", "y", "r", "s", "t_roll", "buttons"].iter().all(|k| m[k] == 0) && m["z"] == 500
}

#[test]
fn a_pymavlink_vehicle_receives_what_a_ground_station_sends_field_by_field() {
    let _serial = one_at_a_time();
    let port = free_port();
    let child = vehicle(port, 6.0, &[]);
    let mut robot = MavlinkRobot::connect(&spec(port, serde_json::json!({})), None).expect("connect, set mode, arm");
    assert!(drive(&mut robot, &command(), 3.5).is_none());
    // What the vehicle reported, in AquaBot's frame: depth from VFR_HUD, FLU angles, servo 9.
    let p = robot.proprioception();
    assert!((p.depth_m - 1.5).abs() < 1e-6, "{p:?}");
    assert!(
        (p.rpy_rad[0] - 0.01).abs() < 1e-6 && (p.rpy_rad[1] + 0.02).abs() < 1e-6 && (p.rpy_rad[2] + 0.5).abs() < 1e-6
    );
    assert!((p.gripper_opening - 0.75).abs() < 1e-9, "servo 9 at 1700 us is 75 % open: {p:?}");
    robot.hold();
    std::thread::sleep(Duration::from_millis(100));
    drop(robot);
    let r = report(child);

    let hbs = r["gcs_heartbeats"].as_array().unwrap();
    let manual = r["manual"].as_array().unwrap();
    let span = |v: &[Value]| (v.first().map(|m| m["t"].clone()), v.last().map(|m| m["t"].clone()));
    assert!(hbs.len() >= 3, "{hbs:?}; MANUAL_CONTROL from/to {:?}; {:?}", span(manual), r["commands"]);
    assert!(hbs.iter().all(|h| h["sysid"] == 255 && h["type"] == 6), "HEARTBEATs as a GCS from system 255: {hbs:?}");
    let t: Vec<f64> = hbs.iter().map(|h| h["t"].as_f64().unwrap()).collect();
    for w in t.windows(2) {
        assert!((0.8..1.2).contains(&(w[1] - w[0])), "1 Hz heartbeat: {t:?}");
    }
    assert!(
        manual.iter().all(|m| m["sysid"] == 255 && m["target"] == 1 && m["ext"] == 3),
        "from 255 to 1, s/t enabled"
    );
    // The command, in MAVLink's frame: y, r, s flip; z about 500; the close button (10) held.
    let want =
        serde_json::json!({"x": 500, "y": -250, "z": 300, "r": -300, "s": 200, "t_roll": 100, "buttons": 1 << 10});
    let sent: Vec<&Value> = manual
        .iter()
        .filter(|m| ["x", "y", "z", "r", "s", "t_roll", "buttons"].iter().all(|k| m[k] == want[k]))
        .collect();
    let span = sent.last().unwrap()["t"].as_f64().unwrap() - sent[0]["t"].as_f64().unwrap();
    let rate = (sent.len() - 1) as f64 / span;
    assert!(sent.len() > 60 && (35.0..65.0).contains(&rate), "{} commands at {rate:.1} Hz (command_hz 50)", sent.len());
    assert!(is_neutral(manual.last().unwrap()), "neutral once the engine holds: {:?}", manual.last());
    let cmds = r["commands"].as_array().unwrap();
    assert_eq!(cmds[0]["command"], 176, "mode first: {cmds:?}");
    assert_eq!(cmds[0]["param2"], 19.0, "MANUAL is custom mode 19");
    assert!(cmds.iter().any(|c| c["command"] == 400 && c["param1"] == 1.0), "armed");
    assert_eq!(cmds.last().unwrap()["param1"], 0.0, "disarmed when dropped: {cmds:?}");
    assert_eq!(r["armed_at_end"], false);
}

#[test]
fn a_cut_link_gets_neutral_sticks_within_200_ms_of_the_timeout_and_ends_the_trial_as_link_lost() {
    let _serial = one_at_a_time();
    let port = free_port();
    let child = vehicle(port, 4.0, &["--silent-after", "2.0"]);
    let mut robot = MavlinkRobot::connect(&spec(port, serde_json::json!({"link_timeout_ms": 500})), None).unwrap();
    let err = drive(&mut robot, &command(), 3.5).expect("the watchdog ends the trial");
    assert!(matches!(err, RobotError::Faulted(Fault::LinkLost(_))), "{err}");
    drop(robot);
    let r = report(child);
    let manual = r["manual"].as_array().unwrap();
    // The vehicle fell silent at 2.0 s of its clock (its last telemetry just before): the
    // timeout expires 0.5 s after that; the first neutral must follow within 0.2 s.
    let first_neutral = manual.iter().find(|m| is_neutral(m) && m["t"].as_f64().unwrap() > 1.0).expect("neutral sent");
    let late = first_neutral["t"].as_f64().unwrap() - (2.0 + 0.5);
    eprintln!("link cut: first neutral {late:+.3} s after the timeout");
    assert!(late < 0.2, "neutral {late:.3} s after the timeout");
    assert!(late > -0.1, "not before the timeout: {late:.3} s");
}

#[test]
fn a_stalled_control_loop_gets_neutral_sticks_and_ends_the_trial_as_control_stalled() {
    let _serial = one_at_a_time();
    let port = free_port();
    let child = vehicle(port, 4.0, &[]);
    let mut robot = MavlinkRobot::connect(&spec(port, serde_json::json!({"control_timeout_ms": 250})), None).unwrap();
    assert!(drive(&mut robot, &command(), 1.0).is_none());
    let stalled_at = Instant::now();
    std::thread::sleep(Duration::from_millis(1000)); // a policy step that takes 1 s
    let tripped = robot.tripped().expect("the watchdog tripped during the stall");
    let after = tripped.at.duration_since(stalled_at).as_secs_f64();
    assert!(matches!(tripped.fault, Fault::ControlStalled(_)), "{:?}", tripped.fault);
    assert!((0.2..0.45).contains(&after), "tripped {after:.3} s into the stall (control_timeout_ms 250)");
    let err = robot.send(&command()).unwrap_err();
    assert!(matches!(err, RobotError::Faulted(Fault::ControlStalled(_))), "{err}");
    drop(robot);
    let r = report(child);
    let manual = r["manual"].as_array().unwrap();
    let last_moving = manual.iter().rposition(|m| m["x"] == 500).unwrap();
    let next = &manual[last_moving + 1];
    assert!(is_neutral(next), "neutral straight after the last command: {next:?}");
    let gap = next["t"].as_f64().unwrap() - manual[last_moving]["t"].as_f64().unwrap();
    eprintln!(
        "control stall: tripped {after:.3} s into the stall; neutral {gap:.3} s after the last command on the wire"
    );
    assert!(gap < 0.2, "{gap}");
}

#[test]
fn over_tcp_with_message_signing_a_pymavlink_vehicle_takes_our_signed_messages_and_a_wrong_key_gets_nowhere() {
    let _serial = one_at_a_time();
    use aquabot_mavlink::link::SigningKey;
    // A passphrase, hashed as MAVProxy's `signing setup` does; pymavlink is given the key itself.
    let key = SigningKey::from_secret("pool day passphrase");
    let hex: String = key.0.iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(SigningKey::from_secret(&hex), key, "64 hex digits are the key itself");
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    // The vehicle listens on TCP (as ArduSub SITL on 5760, or a router's TCP server); we connect.
    let child = vehicle_at(&format!("tcpin:127.0.0.1:{port}"), 5.0, &["--signing-key", &hex]);
    let url = serde_json::json!({"url": format!("tcpout:127.0.0.1:{port}")});
    let connect = || {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            // The vehicle's script may not be listening yet.
            match MavlinkRobot::connect(&spec(port, url.clone()), Some(&key)) {
                Ok(r) => break r,
                Err(e) if Instant::now() < deadline && e.to_string().contains("refused") => {
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => panic!("connect over signed TCP: {e}"),
            }
        }
    };
    let mut robot = connect();
    assert!(drive(&mut robot, &command(), 2.0).is_none());
    let p = robot.proprioception();
    assert!((p.depth_m - 1.5).abs() < 1e-6, "its signed telemetry was taken: {p:?}");
    robot.hold();
    drop(robot);
    let r = report(child);
    let signing = &r["signing"];
    assert!(signing["good"].as_u64().unwrap() > 50, "our messages carried good signatures: {signing}");
    assert_eq!(signing["bad"], 0, "{signing}");
    assert_eq!(signing["unsigned"], 0, "{signing}");
    assert!(r["manual"].as_array().unwrap().len() > 50 && r["armed_at_end"] == false, "armed, driven, disarmed");

    // The same vehicle, and a ground station with another key: neither takes the other's.
    let child = vehicle_at(&format!("tcpin:127.0.0.1:{port}"), 4.0, &["--signing-key", &hex]);
    let wrong = SigningKey::from_secret("another passphrase");
    let mut s = spec(port, url.clone());
    s.connect_timeout_s = 2.0;
    let deadline = Instant::now() + Duration::from_secs(10);
    let err = loop {
        match MavlinkRobot::connect(&s, Some(&wrong)) {
            Err(e) if Instant::now() < deadline && e.to_string().contains("refused") => {
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => break e.to_string(),
            Ok(_) => panic!("connected with the wrong key"),
        }
    };
    assert!(err.contains("no HEARTBEAT from the vehicle"), "{err}");
    let r = report(child);
    assert!(r["signing"]["bad"].as_u64().unwrap() > 0, "the vehicle saw bad signatures: {}", r["signing"]);
    assert!(r["manual"].as_array().unwrap().is_empty() && r["commands"].as_array().unwrap().is_empty(), "{r}");
}
