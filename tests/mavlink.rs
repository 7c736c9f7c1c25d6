//! The simulator served as an ArduSub vehicle (`aquabot sim serve`), driven by a ground station
//! written with pymavlink (tests/peers/gcs.py) and by the engine's own robot factory through a
//! `backend: mavlink` rig; and the capabilities a real vehicle lacks refused at validation.

mod common;

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use aquabot_robot::RobotRequest;
use aquabot_types::{action, Backend, Command};

use common::{aquabot, repo, venv_python};

fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `aquabot sim serve` sending to a ground station on `port`, its pool cameras on `http`, for
/// at most `secs`.
fn serve(port: u16, http: u16, secs: u32) -> Child {
    aquabot()
        .args(["sim", "serve", "tasks/grasping.yaml", "--mavlink", &format!("udpout:127.0.0.1:{port}")])
        .args(["--duration", &secs.to_string(), "--http", &format!("127.0.0.1:{http}")])
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Stops it as Ctrl-C does (it prints what it served) and returns its log.
fn stop(child: Child) -> String {
    let sent = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    assert!(sent.is_ok_and(|s| s.success()), "could not signal sim serve");
    let out = child.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_pymavlink_ground_station_arms_the_served_simulator_and_sees_it_dive_and_turn() {
    let port = free_port();
    let vehicle = serve(port, free_tcp_port(), 30);
    let out = std::process::Command::new(venv_python())
        .arg(repo().join("tests/peers/gcs.py"))
        .args([format!("udpin:127.0.0.1:{port}"), "3".into()])
        .output()
        .unwrap();
    let log = stop(vehicle);
    assert!(out.status.success(), "gcs.py: {}\nserve: {log}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["vehicle_type"], 12, "MAV_TYPE_SUBMARINE");
    assert_eq!(r["autopilot"], 3, "MAV_AUTOPILOT_ARDUPILOTMEGA");
    for ack in ["mode_ack", "arm_ack", "disarm_ack"] {
        assert_eq!(r[ack], 0, "{ack}: MAV_RESULT_ACCEPTED");
    }
    assert_eq!(r["armed_seen"], true);
    let (d0, d1) = (r["depth_start_m"].as_f64().unwrap(), r["depth_end_m"].as_f64().unwrap());
    assert!(d1 > d0 + 0.1, "heave down (z 250) dives: depth {d0:.3} -> {d1:.3} m");
    let turn = r["yaw_end_rad"].as_f64().unwrap() - r["yaw_start_rad"].as_f64().unwrap();
    let turn = (turn + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    assert!(turn > 0.3, "r 400 turns right (NED yaw grows): {turn:.3} rad");
    let att = r["rates_hz"]["ATTITUDE"].as_f64().unwrap();
    assert!(att > 30.0, "ATTITUDE at {att:.1} Hz (served at 50)");
}

#[test]
fn the_engines_robot_factory_drives_the_served_simulator_through_a_mavlink_rig() {
    let (port, http) = (free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let rig_path = dir.path().join("rig.yaml");
    let calib = repo().join("rigs/calib");
    std::fs::write(
        &rig_path,
        format!(
            "name: served\nbackend: mavlink\nlocalisation: cameras\nmavlink: {{url: \"udpin:127.0.0.1:{port}\"}}\n\
             marker: {{id: 0, side_m: 0.3, centre_body_m: [0.0, 0.0, 0.072]}}\n\
             pool_cameras:\n  - {{name: pool_left, source: \"http://127.0.0.1:{http}/pool_left.mjpg\", calibration: {0}/pool_left.yaml}}\n  \
             - {{name: pool_right, source: \"http://127.0.0.1:{http}/pool_right.mjpg\", calibration: {0}/pool_right.yaml}}\n",
            calib.display()
        ),
    )
    .unwrap();
    let rig = aquabot_spec::load_rig(&rig_path).unwrap();
    let vehicle = serve(port, http, 30);
    let robots = aquabot_backends::for_rig(Some(&rig), &RobotRequest::default()).unwrap();
    assert_eq!(robots.backend(), Backend::Mavlink);
    let mut robot = robots.build().expect("connects, sets MANUAL, arms");
    assert_eq!(robot.backend(), Backend::Mavlink);
    assert!(robot.simulation().is_none() && robot.privileged().is_none(), "no ground truth over the wire");
    // The fix from the served pool cameras (MJPEG), localised on this side with the rig's
    // calibration: inside the task's start region (x, y in [-0.3, 0.3], z in [0.4, 0.6]).
    let deadline = Instant::now() + Duration::from_secs(20);
    let fix = loop {
        let p = robot.pose_estimate();
        if p.quality == aquabot_types::FixQuality::Good || Instant::now() > deadline {
            break p;
        }
        robot.send(&Command::IDLE).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(fix.quality, aquabot_types::FixQuality::Good, "a fix from the served cameras");
    let [x, y, z] = fix.position_m;
    assert!(x.abs() < 0.4 && y.abs() < 0.4 && (0.3..0.7).contains(&z), "fix in the start region: {:?}", fix.position_m);
    // Dive with the jaws opening, then close them: depth and the servo follow over the wire.
    let start = robot.proprioception();
    let mut run = |heave: f64, grip: usize, secs: u64| {
        let mut cmd = Command::IDLE;
        cmd.action[action::HEAVE] = heave;
        cmd.action[grip] = 1.0;
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            robot.send(&cmd).unwrap();
            robot.advance(0.01).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        robot.proprioception()
    };
    let opened = run(-0.6, action::OPEN, 2);
    let closed = run(0.0, action::CLOSE, 2);
    robot.hold();
    drop(robot);
    let log = stop(vehicle);
    assert!(opened.depth_m > start.depth_m + 0.1, "dived: {:.3} -> {:.3} m\n{log}", start.depth_m, opened.depth_m);
    assert!(
        opened.gripper_opening > 0.8 && closed.gripper_opening < 0.2,
        "the open and close buttons move the jaws: {:.2} -> {:.2} -> {:.2}\n{log}",
        start.gripper_opening,
        opened.gripper_opening,
        closed.gripper_opening
    );
    assert!(log.contains("1 arms, 1 disarms"), "armed by the factory, disarmed when dropped: {log}");
}

#[test]
fn a_task_that_needs_the_simulator_is_refused_for_a_real_vehicle_at_validation() {
    let case = repo().join("tests/spec-cases/invalid-70-vehicle-scene-reset.yaml");
    let out = aquabot().arg("validate").arg(&case).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("grasping.yaml:31:7: reset.steps[0]: scene_reset places objects by magic"), "{stderr}");
    assert!(stderr.contains("grasping.yaml:22:3: policy: scripted_expert reads the simulator's ground truth"), "{stderr}");
    // The same task on the simulator is fine.
    let ok = aquabot().arg("validate").arg(repo().join("experiments/grasping_expert_baseline.yaml")).output().unwrap();
    assert!(ok.status.success());
}
