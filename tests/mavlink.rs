//! The simulator served as an ArduSub vehicle (`aquabot sim serve`), driven by a ground station
//! written with pymavlink (tests/peers/gcs.py) and by the engine's own robot factory through a
//! `backend: mavlink` rig; and the capabilities a real vehicle lacks refused at validation.

mod common;

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use aquabot_robot::RobotRequest;
use aquabot_types::{action, Backend, Command};

use common::{aquabot, grasping_mavlink_task, repo, venv_python};

/// The tests here run one at a time: each picks free ports by binding and releasing them, and
/// two tests at once could be handed the same port before their processes bind it.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `aquabot sim serve` sending to a ground station on `port`, its pool cameras on `http`, for
/// at most `secs`.
fn serve(port: u16, http: u16, secs: u32) -> Child {
    serve_task("tasks/grasping.yaml", port, http, secs)
}

fn serve_task(task: &str, port: u16, http: u16, secs: u32) -> Child {
    serve_cameras(task, port, http, secs, "pool_left,pool_right")
}

/// [`serve_task`] with the cameras named (comma-separated) served.
fn serve_cameras(task: &str, port: u16, http: u16, secs: u32, cameras: &str) -> Child {
    aquabot()
        .args(["sim", "serve", task, "--mavlink", &format!("udpout:127.0.0.1:{port}")])
        .args(["--duration", &secs.to_string(), "--http", &format!("127.0.0.1:{http}")])
        .args(["--cameras", cameras])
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
    let _serial = one_at_a_time();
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
    let _serial = one_at_a_time();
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
             - {{name: pool_right, source: \"http://127.0.0.1:{http}/pool_right.mjpg\", calibration: {0}/pool_right.yaml}}\n\
             onboard_cameras:\n  - {{camera: front, source: \"http://127.0.0.1:{http}/front.mjpg\", latency_ms: 700}}\n",
            calib.display()
        ),
    )
    .unwrap();
    let rig = aquabot_spec::load_rig(&rig_path).unwrap();
    let vehicle = serve_cameras("tasks/grasping.yaml", port, http, 30, "pool_left,pool_right,front");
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
    // Dive with the jaws opening, then close them: depth and the servo follow over the wire,
    // and the front camera, streamed beside the link, sees the jaws move.
    let start = robot.proprioception();
    let mut captures = std::collections::BTreeSet::new();
    let mut run = |heave: f64, grip: usize, secs: u64| {
        let mut cmd = Command::IDLE;
        cmd.action[action::HEAVE] = heave;
        cmd.action[grip] = 1.0;
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            robot.send(&cmd).unwrap();
            robot.advance(0.01).unwrap();
            if let Some(f) = robot.frame(aquabot_types::CameraId::Front) {
                captures.insert((f.captured_s * 1e3) as i64);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        (robot.proprioception(), robot.frame(aquabot_types::CameraId::Front).cloned())
    };
    let (opened, open_view) = run(-0.6, action::OPEN, 2);
    // The front camera's 700 ms latency: wait that long again so its frames show the jaws shut.
    let (closed, closed_view) = run(0.0, action::CLOSE, 3);
    robot.hold();
    let (open_view, closed_view) = (open_view.expect("front frames"), closed_view.expect("front frames"));
    assert_eq!(open_view.camera, aquabot_types::CameraId::Front);
    assert_eq!((open_view.width, open_view.height), (closed_view.width, closed_view.height));
    assert_eq!(open_view.rgb.len(), open_view.width * open_view.height * 3);
    assert!((open_view.available_s - open_view.captured_s - 0.7).abs() < 1e-9, "the rig's latency");
    assert!(captures.len() >= 20, "new frames kept coming (10 Hz for 5 s): {}", captures.len());
    let changed = open_view.rgb.iter().zip(&closed_view.rgb).filter(|(a, b)| a.abs_diff(**b) > 40).count();
    assert!(
        changed * 100 > open_view.rgb.len(),
        "the jaws moved in view: {changed} of {} bytes changed",
        open_view.rgb.len()
    );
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
    let _serial = one_at_a_time();
    let case = repo().join("tests/spec-cases/invalid-70-vehicle-scene-reset.yaml");
    let out = aquabot().arg("validate").arg(&case).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("grasping.yaml:31:7: reset.steps[0]: scene_reset places objects by magic"), "{stderr}");
    assert!(
        stderr.contains("grasping.yaml:22:3: policy: scripted_expert reads the simulator's ground truth"),
        "{stderr}"
    );
    // The same task on the simulator is fine.
    let ok = aquabot().arg("validate").arg(repo().join("experiments/grasping_expert_baseline.yaml")).output().unwrap();
    assert!(ok.status.success());
}

/// A rig and experiment like rigs/sim_mavlink.yaml and experiments/grasping_mavlink.yaml, on
/// free ports, in `dir`; `mavlink: false` gives the in-process twin (rigs/sim_calibrated.yaml).
fn grasping_mavlink_experiment(dir: &std::path::Path, udp: u16, http: u16, mavlink: bool) -> std::path::PathBuf {
    let calib = repo().join("rigs/calib");
    let rig = if mavlink {
        format!(
            "name: served\nbackend: mavlink\nlocalisation: cameras\npool_depth_m: 1.5\n\
             marker: {{id: 0, side_m: 0.3, centre_body_m: [0.0, 0.0, 0.072]}}\n\
             mavlink: {{url: \"udpin:127.0.0.1:{udp}\", depth: scaled_pressure2, gripper: {{position_feedback: true}}}}\npool_cameras:\n\
             \x20 - {{name: pool_left, source: \"http://127.0.0.1:{http}/pool_left.mjpg\", calibration: {0}/pool_left.yaml}}\n\
             \x20 - {{name: pool_right, source: \"http://127.0.0.1:{http}/pool_right.mjpg\", calibration: {0}/pool_right.yaml}}\n",
            calib.display()
        )
    } else {
        std::fs::read_to_string(repo().join("rigs/sim_calibrated.yaml"))
            .unwrap()
            .replace("calib/", &format!("{}/", calib.display()))
    };
    std::fs::write(dir.join("rig.yaml"), rig).unwrap();
    let exp = std::fs::read_to_string(repo().join("experiments/grasping_mavlink.yaml"))
        .unwrap()
        .replace("../tasks/", &format!("{}/tasks/", repo().display()))
        .replace("../rigs/sim_mavlink.yaml", "rig.yaml")
        .replace("store: ../runs/aquabot.db", "store: trials.db");
    let path = dir.join("experiment.yaml");
    std::fs::write(&path, exp).unwrap();
    path
}

/// `query` on the experiment's store in `dir`, as CSV (`aquabot sql`, read-only).
fn store_csv(dir: &std::path::Path, query: &str) -> String {
    let out = aquabot().args(["sql", "--db"]).arg(dir.join("trials.db")).args(["--csv", query]).output().unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// How many trials of the experiment's store in `dir` have begun (judged or running).
fn trials_begun(dir: &std::path::Path) -> usize {
    let csv = store_csv(dir, "SELECT count(*) FROM trials");
    csv.lines().nth(1).and_then(|l| l.trim().parse().ok()).unwrap_or(0)
}

/// (COMPLETE trials, successes, backends) of the experiment's store in `dir`.
fn outcomes(dir: &std::path::Path) -> (usize, usize, String) {
    let csv = store_csv(dir, "SELECT state, success, backend FROM trial_summary ORDER BY number");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    let complete = rows.iter().filter(|r| r.starts_with("COMPLETE")).count();
    let successes = rows.iter().filter(|r| r.split(',').nth(1) == Some("1")).count();
    (complete, successes, csv)
}

#[test]
fn a_campaign_runs_through_mavlink_against_the_served_simulator_as_it_does_in_process() {
    let _serial = one_at_a_time();
    const TRIALS: &str = "3";
    let (udp, http) = (free_port(), free_tcp_port());
    let over = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(over.path(), udp, http, true);
    let vehicle = serve_task("tasks/grasping_mavlink.yaml", udp, http, 300);
    let run = aquabot().arg("run").arg(&exp).args(["--episodes", TRIALS]).output().unwrap();
    let log = stop(vehicle);
    assert!(run.status.success(), "{}\nserve: {log}", String::from_utf8_lossy(&run.stderr));
    let (complete, over_mavlink, csv) = outcomes(over.path());
    assert_eq!(complete, 3, "every trial judged: {csv}");
    assert!(csv.lines().skip(1).all(|r| r.ends_with(",mavlink")), "recorded as mavlink: {csv}");

    let inproc = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(inproc.path(), 0, 0, false);
    let run = aquabot().arg("run").arg(&exp).args(["--episodes", TRIALS]).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let (_, in_process, csv_in) = outcomes(inproc.path());
    eprintln!("successes over MAVLink {over_mavlink}/3, in-process {in_process}/3");
    assert!(over_mavlink.abs_diff(in_process) <= 1, "over MAVLink:\n{csv}\nin-process:\n{csv_in}");
    assert!(over_mavlink >= 2, "the grasp works over the wire: {csv}");
}

/// A UDP relay between the served vehicle and the robot that can cut the link both ways, and
/// lose and delay datagrams on it.
struct Relay {
    cut: std::sync::Arc<std::sync::atomic::AtomicBool>,
    /// Datagrams dropped by the cut.
    dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// One datagram in this many is lost, each way (0: none).
    lose_one_in: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// Datagrams lost that way.
    lost: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// Each datagram is held this long before it goes on, each way.
    delay_ms: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl Relay {
    /// Listens on `vehicle_port` (where the vehicle sends) and forwards to the robot's `robot_port`.
    fn start(vehicle_port: u16, robot_port: u16) -> Relay {
        use std::net::{SocketAddr, UdpSocket};
        use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
        use std::sync::{mpsc, Arc, Mutex};
        let from_vehicle = UdpSocket::bind(("127.0.0.1", vehicle_port)).unwrap();
        let to_robot = UdpSocket::bind("127.0.0.1:0").unwrap();
        to_robot.connect(("127.0.0.1", robot_port)).unwrap();
        let vehicle_addr: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let relay = Relay {
            cut: Arc::new(AtomicBool::new(false)),
            dropped: Arc::new(AtomicU64::new(0)),
            lose_one_in: Arc::new(AtomicU64::new(0)),
            lost: Arc::new(AtomicU64::new(0)),
            delay_ms: Arc::new(AtomicU64::new(0)),
        };
        // What goes on, and when: a thread per direction sends each datagram at its time.
        type Line = mpsc::Sender<(Instant, Vec<u8>)>;
        type Deliver = Box<dyn Fn(&[u8]) + Send>;
        let deliver = |send: Deliver| -> Line {
            let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
            std::thread::spawn(move || {
                for (at, bytes) in rx {
                    if let Some(wait) = at.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                    send(&bytes);
                }
            });
            tx
        };
        let to_robot_line = {
            let out = to_robot.try_clone().unwrap();
            deliver(Box::new(move |b| {
                let _ = out.send(b);
            }))
        };
        let to_vehicle_line = {
            let (out, addr) = (from_vehicle.try_clone().unwrap(), vehicle_addr.clone());
            deliver(Box::new(move |b| {
                if let Some(to) = *addr.lock().unwrap() {
                    let _ = out.send_to(b, to);
                }
            }))
        };
        // Whether the `n`th datagram of a direction goes on, and when.
        let admit = {
            let (cut, dropped, one_in, lost, delay) = (
                relay.cut.clone(),
                relay.dropped.clone(),
                relay.lose_one_in.clone(),
                relay.lost.clone(),
                relay.delay_ms.clone(),
            );
            move |n: u64| -> Option<Instant> {
                if cut.load(Ordering::Relaxed) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                    return None;
                }
                let k = one_in.load(Ordering::Relaxed);
                // A fixed scramble of the count, so losses come in no regular pattern.
                if k > 0 && n.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17).is_multiple_of(k) {
                    lost.fetch_add(1, Ordering::Relaxed);
                    return None;
                }
                Some(Instant::now() + Duration::from_millis(delay.load(Ordering::Relaxed)))
            }
        };
        {
            let (rx, addr, admit) = (from_vehicle.try_clone().unwrap(), vehicle_addr.clone(), admit.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                let mut n = 0u64;
                while let Ok((len, from)) = rx.recv_from(&mut buf) {
                    *addr.lock().unwrap() = Some(from);
                    n += 1;
                    if let Some(at) = admit(n) {
                        let _ = to_robot_line.send((at, buf[..len].to_vec()));
                    }
                }
            });
        }
        std::thread::spawn(move || {
            let mut buf = [0u8; 2048];
            let mut n = 0u64;
            loop {
                let len = match to_robot.recv(&mut buf) {
                    Ok(len) => len,
                    // A datagram sent before the robot bound its port comes back as ICMP
                    // "port unreachable", which a connected socket reports on its next read.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                    Err(_) => break,
                };
                n += 1;
                // Until the vehicle has sent once, there is nowhere to send to.
                if vehicle_addr.lock().unwrap().is_none() {
                    continue;
                }
                if let Some(at) = admit(n) {
                    let _ = to_vehicle_line.send((at, buf[..len].to_vec()));
                }
            }
        });
        relay
    }
}

#[test]
fn a_link_cut_mid_campaign_faults_one_trial_and_the_campaign_completes_its_budget_after_the_link_returns() {
    let _serial = one_at_a_time();
    use std::sync::atomic::Ordering;
    let (relay_port, robot_port, http) = (free_port(), free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(dir.path(), robot_port, http, true);
    let relay = Relay::start(relay_port, robot_port);
    let vehicle = serve_task("tasks/grasping_mavlink.yaml", relay_port, http, 300);
    let run = aquabot().arg("run").arg(&exp).args(["--episodes", "2"]).stderr(Stdio::piped()).spawn().unwrap();
    // Wait until the first trial is judged and the second has begun (its reset flies the rock,
    // still held from the first grasp, to the release pose), then cut for 3 s: longer than our
    // 500 ms watchdog and the vehicle's 2.5 s GCS failsafe, which disarms it. The cut comes
    // before the reset's release step: a vehicle goes on with the last command it had until its
    // failsafe, so a cut during the release would open the jaws wherever the vehicle drifts, and
    // the rock would not be where the task's `grasp_at` looks for it.
    let deadline = Instant::now() + Duration::from_secs(180);
    let mut run = run;
    while trials_begun(dir.path()) < 2 {
        if Instant::now() > deadline || run.try_wait().unwrap().is_some() {
            let _ = run.kill();
            let out = run.wait_with_output().unwrap();
            panic!("the second trial never began: {}\nserve: {}", String::from_utf8_lossy(&out.stderr), stop(vehicle));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    relay.cut.store(true, Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs(3));
    relay.cut.store(false, Ordering::Relaxed);
    let out = run.wait_with_output().unwrap();
    let log = stop(vehicle);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}\nserve: {log}");
    assert!(relay.dropped.load(Ordering::Relaxed) > 10, "the cut dropped packets");
    let (complete, _, csv) = outcomes(dir.path());
    assert_eq!(complete, 2, "the budget of judged trials: {csv}");
    let all = aquabot()
        .args(["sql", "--db"])
        .arg(dir.path().join("trials.db"))
        .args(["--csv", "SELECT number, state, failure_reason FROM trial_summary ORDER BY number"])
        .output()
        .unwrap();
    let all = String::from_utf8_lossy(&all.stdout).into_owned();
    let rows: Vec<&str> = all.lines().skip(1).collect();
    for (i, r) in rows.iter().enumerate() {
        assert!(r.starts_with(&format!("{i},")), "every trial once, numbered in order: {all}");
    }
    let lost: Vec<&&str> = rows.iter().filter(|r| r.contains("link lost")).collect();
    assert_eq!(lost.len(), 1, "the cut trial, and only it, faulted link_lost: {all}");
    assert!(lost[0].contains("FAIL") && !rows[0].contains("link lost"), "{all}");
    let texts = aquabot()
        .args(["sql", "--db"])
        .arg(dir.path().join("trials.db"))
        .args([
            "--csv",
            "SELECT count(*) FROM aquabot_events WHERE kind = 'vehicle_text' AND detail LIKE '%Arming motors%'",
        ])
        .output()
        .unwrap();
    let texts = String::from_utf8_lossy(&texts.stdout).into_owned();
    let arming: u32 = texts.lines().nth(1).and_then(|l| l.trim().parse().ok()).unwrap_or(0);
    assert!(arming >= 2, "the vehicle's STATUSTEXT of each arming is in the trials' events: {texts}");
    let (_, successes, _) = outcomes(dir.path());
    assert_eq!(successes, 2, "both judged trials grasped the rock, the one after the cut too: {all}");
    assert!(
        log.contains("1 failsafes") && log.contains("2 arms"),
        "the vehicle's failsafe disarmed it, and the campaign re-armed it: {log}"
    );
}

#[test]
fn a_campaign_runs_with_mavproxy_routing_between_it_and_the_served_simulator() {
    let _serial = one_at_a_time();
    // The vehicle sends to MAVProxy (a real ground station and router); MAVProxy forwards to
    // the campaign's link and back, and talks to the vehicle itself (heartbeats, parameters).
    let (to_router, router_out, http) = (free_port(), free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(dir.path(), router_out, http, true);
    let mavproxy = repo().join(".venv/bin/mavproxy.py");
    assert!(mavproxy.is_file(), "{} is missing: run ./test.sh, which installs MAVProxy", mavproxy.display());
    let router = std::process::Command::new(venv_python())
        .arg(&mavproxy)
        .args(["--master", &format!("udpin:127.0.0.1:{to_router}"), "--out", &format!("udp:127.0.0.1:{router_out}")])
        .args(["--daemon", "--non-interactive", "--state-basedir"])
        .arg(dir.path())
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let vehicle = serve_task("tasks/grasping_mavlink.yaml", to_router, http, 300);
    let run = aquabot().arg("run").arg(&exp).args(["--episodes", "2"]).output().unwrap();
    let log = stop(vehicle);
    let mut router = router;
    let _ = router.kill();
    let routed = router.wait_with_output().unwrap();
    let routed = String::from_utf8_lossy(&routed.stdout).into_owned();
    assert!(run.status.success(), "{}\nserve: {log}\nmavproxy: {routed}", String::from_utf8_lossy(&run.stderr));
    let (complete, successes, csv) = outcomes(dir.path());
    assert_eq!(complete, 2, "{csv}");
    assert_eq!(successes, 2, "the grasp works with MAVProxy in the middle: {csv}\nmavproxy: {routed}");
    assert!(routed.contains("ARMED"), "MAVProxy saw the campaign arm the vehicle: {routed}");
}

/// Collects a child's output stream line by line on a thread, so a test can wait for a line.
fn collect(stream: impl std::io::Read + Send + 'static) -> std::sync::Arc<std::sync::Mutex<String>> {
    use std::io::BufRead;
    let text = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let into = text.clone();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stream).lines().map_while(Result::ok) {
            let mut t = into.lock().unwrap();
            t.push_str(&line);
            t.push('\n');
        }
    });
    text
}

/// Waits until `text` holds `needle`, or panics after `secs` with what it holds.
fn wait_for_line(text: &std::sync::Mutex<String>, needle: &str, secs: u64, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !text.lock().unwrap().contains(needle) {
        assert!(Instant::now() < deadline, "{what}: no `{needle}` within {secs} s:\n{}", text.lock().unwrap());
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_reset_that_cannot_regrasp_over_mavlink_asks_a_person_and_goes_on_once_they_hand_the_rock_over() {
    let _serial = one_at_a_time();
    use std::io::Write;
    let (udp, http) = (free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(dir.path(), udp, http, true);
    // A second is too short to reach the rock, so the first trial leaves it on the floor; the
    // regrasp, which does not know where the last reset released it, looks 0.5 m to the side.
    grasping_mavlink_task(
        dir.path(),
        &[
            ("position_m: [0.19, 0.0, 0.05]", "position_m: [0.19, 0.5, 0.05]"),
            ("    timeout_s: 60\nreward", "    timeout_s: 1\nreward"),
            (
                "{kind: regrasp, attempts: 2, timeout_s: 60, then: ask}",
                "{kind: regrasp, attempts: 1, timeout_s: 8, then: ask}",
            ),
        ],
    );
    let text = std::fs::read_to_string(&exp).unwrap();
    let text = text.replace(&format!("{}/tasks/grasping_mavlink.yaml", repo().display()), "task.yaml");
    std::fs::write(&exp, text).unwrap();

    let mut vehicle = aquabot()
        .args(["sim", "serve", "tasks/grasping_mavlink.yaml", "--mavlink", &format!("udpout:127.0.0.1:{udp}")])
        .args(["--duration", "300", "--http", &format!("127.0.0.1:{http}")])
        .current_dir(repo())
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let served = collect(vehicle.stderr.take().unwrap());
    let mut run = aquabot()
        .arg("run")
        .arg(&exp)
        .args(["--episodes", "2"])
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let said = collect(run.stderr.take().unwrap());
    // The second trial's reset finds the jaws empty, misses once, and asks.
    wait_for_line(&said, "Press Enter when done", 240, "the campaign");
    assert!(said.lock().unwrap().contains("the jaws hold nothing after 1 grasp attempt"), "{}", said.lock().unwrap());
    // The person at the pool hands the rock over, then answers the campaign.
    writeln!(vehicle.stdin.as_mut().unwrap(), "hand").unwrap();
    wait_for_line(&served, "handed `rock` to the robot", 30, "sim serve");
    writeln!(run.stdin.as_mut().unwrap(),).unwrap();
    let status = run.wait().unwrap();
    let _ = std::process::Command::new("kill").args(["-INT", &vehicle.id().to_string()]).status();
    let _ = vehicle.wait();
    assert!(status.success(), "{}\nserve: {}", said.lock().unwrap(), served.lock().unwrap());
    let (complete, _, csv) = outcomes(dir.path());
    assert_eq!(complete, 2, "both trials judged: {csv}");
    let story = store_csv(
        dir.path(),
        "SELECT t.number, e.kind, json_extract(e.detail, '$.held'), json_extract(e.detail, '$.answer') \
         FROM aquabot_events e JOIN trial_summary t ON t.trial_id = e.trial_id \
         WHERE e.kind IN ('regrasp', 'operator_asked', 'operator_answered') ORDER BY t.number, e.t_s",
    );
    let rows: Vec<&str> = story.lines().skip(1).collect();
    assert_eq!(
        rows,
        [
            "0,regrasp,1,",
            "1,regrasp,0,",
            "1,regrasp,0,",
            "1,operator_asked,,",
            "1,operator_answered,,done",
            "1,regrasp,1,",
        ],
        "held at the start; after the first trial empty, missed, asked, answered, held: {story}"
    );
}

/// A robot whose control loop stalls once: its `send` sleeps `stall` the first time it is
/// called `after_sends` commands into the `after_holds`-th episode boundary, as a policy step
/// that took that long would hold up the loop.
struct Stalling {
    inner: Box<dyn aquabot_robot::Robot>,
    holds: u32,
    sends_since_hold: u64,
    after_holds: u32,
    after_sends: u64,
    stall: Duration,
    stalled_at: std::sync::Arc<std::sync::Mutex<Option<Instant>>>,
}

impl aquabot_robot::Robot for Stalling {
    fn backend(&self) -> Backend {
        self.inner.backend()
    }
    fn time_s(&self) -> f64 {
        self.inner.time_s()
    }
    fn send(&mut self, cmd: &Command) -> Result<(), aquabot_robot::RobotError> {
        self.sends_since_hold += 1;
        let mut stalled = self.stalled_at.lock().unwrap();
        if stalled.is_none() && self.holds == self.after_holds && self.sends_since_hold == self.after_sends {
            *stalled = Some(Instant::now());
            std::thread::sleep(self.stall);
        }
        drop(stalled);
        self.inner.send(cmd)
    }
    fn advance(&mut self, dt_s: f64) -> Result<(), aquabot_robot::RobotError> {
        self.inner.advance(dt_s)
    }
    fn proprioception(&mut self) -> aquabot_types::Proprioception {
        self.inner.proprioception()
    }
    fn pose_estimate(&mut self) -> aquabot_types::PoseEstimate {
        self.inner.pose_estimate()
    }
    fn frame(&mut self, camera: aquabot_types::CameraId) -> Option<&aquabot_types::Frame> {
        self.inner.frame(camera)
    }
    fn stream_cameras(&mut self, cameras: &[aquabot_types::CameraId]) {
        self.inner.stream_cameras(cameras)
    }
    fn fault(&self) -> Option<aquabot_types::Fault> {
        self.inner.fault()
    }
    fn hold(&mut self) {
        self.holds += 1;
        self.sends_since_hold = 0;
        self.inner.hold()
    }
    fn take_status_texts(&mut self) -> Vec<(String, String)> {
        self.inner.take_status_texts()
    }
    fn recover(&mut self) -> Result<(), aquabot_robot::RobotError> {
        self.inner.recover()
    }
}

/// The rig's robots, each stalling once as [`Stalling`] says.
struct StallingRobots {
    inner: Box<dyn aquabot_robot::RobotFactory>,
    stalled_at: std::sync::Arc<std::sync::Mutex<Option<Instant>>>,
}

impl aquabot_robot::RobotFactory for StallingRobots {
    fn backend(&self) -> Backend {
        self.inner.backend()
    }
    fn time_base(&self) -> aquabot_types::TimeBase {
        self.inner.time_base()
    }
    fn localisation(&self) -> aquabot_spec::rig::LocalisationMode {
        self.inner.localisation()
    }
    fn onboard_resolution(&self) -> usize {
        self.inner.onboard_resolution()
    }
    fn build(&self) -> Result<Box<dyn aquabot_robot::Robot>, aquabot_robot::RobotError> {
        Ok(Box::new(Stalling {
            inner: self.inner.build()?,
            holds: 0,
            sends_since_hold: 0,
            // The second trial's reset, 3 s (300 ticks) in: on its way to the release pose.
            after_holds: 1,
            after_sends: 300,
            stall: Duration::from_secs(2),
            stalled_at: self.stalled_at.clone(),
        }))
    }
    fn jaw_calibration_frames(
        &self,
        scene: &aquabot_spec::task::Scene,
    ) -> Result<Option<Vec<(aquabot_types::Frame, f64)>>, aquabot_robot::RobotError> {
        self.inner.jaw_calibration_frames(scene)
    }
}

#[test]
fn over_a_lossy_slow_link_a_stalled_control_loop_faults_one_trial_and_the_campaign_completes_its_budget() {
    let _serial = one_at_a_time();
    use std::sync::atomic::Ordering;
    aquabot_vision::install();
    let (relay_port, robot_port, http) = (free_port(), free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let exp_path = grasping_mavlink_experiment(dir.path(), robot_port, http, true);
    // One datagram in ten lost and 40 ms added, each way: a poor tether or Wi-Fi topside link.
    let relay = Relay::start(relay_port, robot_port);
    relay.lose_one_in.store(10, Ordering::Relaxed);
    relay.delay_ms.store(40, Ordering::Relaxed);
    let vehicle = serve_task("tasks/grasping_mavlink.yaml", relay_port, http, 300);

    let exp = aquabot_spec::load_experiment(&exp_path).unwrap();
    let robots = aquabot_backends::for_rig(exp.rig.as_ref(), &RobotRequest::default()).unwrap();
    let stalled_at = std::sync::Arc::new(std::sync::Mutex::new(None));
    let robots = StallingRobots { inner: robots, stalled_at: stalled_at.clone() };
    let halt = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let opts = aquabot_engine::workflows::campaign::RunOptions { episodes: Some(2), ..Default::default() };
    let summary = common::rt().block_on(async {
        let store = aquabot_store::SqliteStore::open(&dir.path().join("trials.db")).await.unwrap();
        let mut progress = aquabot_engine::workflows::campaign::LogProgress;
        let summary =
            aquabot_engine::workflows::campaign::run_campaign(&exp, &store, &robots, &opts, &mut progress, halt).await;
        store.close().await;
        summary
    });
    drop(robots);
    let log = stop(vehicle);
    let summary = summary.unwrap_or_else(|e| panic!("{e}\nserve: {log}"));
    assert!(!summary.interrupted);
    assert!(stalled_at.lock().unwrap().is_some(), "the loop stalled");
    let lost = relay.lost.load(Ordering::Relaxed);
    assert!(lost > 50, "the link lost datagrams: {lost}");
    let rows =
        store_csv(dir.path(), "SELECT number, state, success, failure_reason FROM trial_summary ORDER BY number");
    let rows: Vec<&str> = rows.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "two judged trials and the stalled one: {rows:?}");
    assert!(rows[0].starts_with("0,COMPLETE,1,"), "{rows:?}");
    assert!(
        rows[1].starts_with("1,FAIL,0,") && rows[1].contains("control stalled: no command from the control loop"),
        "the stalled trial, caught by the watchdog: {rows:?}"
    );
    assert!(rows[2].starts_with("2,COMPLETE,1,"), "{rows:?}");
    assert!(!rows.iter().any(|r| r.contains("link lost")), "the lossy link never read as lost: {rows:?}");
    eprintln!("lost {lost} datagrams of the link; {rows:?}");
}

#[test]
fn what_only_the_simulator_can_do_is_refused_on_a_vehicle_rig_with_the_place_that_asks_for_it() {
    let rig = repo().join("rigs/sim_mavlink.yaml");
    let refused = |args: &[&str]| {
        let out = aquabot().args(args).arg("--rig").arg(&rig).current_dir(repo()).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.db");
    let out = out.to_str().unwrap();
    let demos = refused(&["demos", "collect", "--task", "tasks/grasping.yaml", "--out", out]);
    assert!(
        demos.contains("grasping.yaml:22:3: policy: scripted_expert reads the simulator's ground truth"),
        "{demos}"
    );
    let frames = refused(&["classifier", "collect", "--task", "tasks/trash_sorting.yaml", "--out", out]);
    assert!(
        frames.contains("sim_mavlink.yaml:") && frames.contains(": backend: classifier collect labels"),
        "{frames}"
    );
    let teleop = refused(&["teleop", "--task", "tasks/grasping_mavlink.yaml", "--out", out, "--input", "keyboard"]);
    assert!(
        teleop.contains("onboard_cameras: demonstrations record the top and front cameras")
            && teleop.contains("add the vehicle's `top` camera"),
        "{teleop}"
    );
    let episode = refused(&["episode", "tasks/grasping.yaml"]);
    assert!(
        episode.contains("grasping.yaml:") && episode.contains(": reset.steps[0]: scene_reset places objects by magic"),
        "{episode}"
    );
    assert!(!std::path::Path::new(out).exists(), "nothing was written");
}

#[test]
fn one_episode_runs_on_the_served_simulator_through_a_rig_and_the_vehicle_is_disarmed_after_it() {
    let _serial = one_at_a_time();
    let (udp, http) = (free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    grasping_mavlink_experiment(dir.path(), udp, http, true);
    let vehicle = serve_task("tasks/grasping_mavlink.yaml", udp, http, 90);
    let out = aquabot()
        .args(["episode", "tasks/grasping_mavlink.yaml", "--seed", "3", "--json", "--rig"])
        .arg(dir.path().join("rig.yaml"))
        .current_dir(repo())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let log = stop(vehicle);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let r: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{e}: {stdout}\n{}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(r["task"], "grasping_mavlink");
    // Judged on the vehicle: its reset ran what a pool has (regrasp, navigate_to, release, back_off).
    let kinds: Vec<&str> = r["events"].as_array().unwrap().iter().filter_map(|e| e["kind"].as_str()).collect();
    assert!(kinds.contains(&"regrasp") && kinds.contains(&"reset_done"), "{kinds:?}");
    assert!(kinds.contains(&"vehicle_text"), "the vehicle's STATUSTEXT reaches the episode's events: {kinds:?}");
    assert!(r["success"].is_boolean() && r["outcome"] != "faulted", "{r}");
    // The robot disarms when the episode ends: sim serve logged the disarm before it was stopped.
    assert!(log.contains("1 arms, 1 disarms, 0 failsafes"), "{log}");
}

#[test]
fn a_person_teleoperates_the_vehicle_over_mavlink_and_the_take_is_saved_with_its_onboard_frames() {
    let _serial = one_at_a_time();
    let (udp, http) = (free_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    // Only its rig.yaml is used here.
    grasping_mavlink_experiment(dir.path(), udp, http, true);
    let rig = std::fs::read_to_string(dir.path().join("rig.yaml")).unwrap()
        + &format!(
            "onboard_cameras:\n  - {{camera: top, source: \"http://127.0.0.1:{http}/top.mjpg\", latency_ms: 100}}\n  \
             - {{camera: front, source: \"http://127.0.0.1:{http}/front.mjpg\", latency_ms: 700}}\n"
        );
    std::fs::write(dir.path().join("rig.yaml"), rig).unwrap();
    // The reset without its regrasp: the take below leaves the rock on the floor, and the session
    // ends before another reset.
    grasping_mavlink_task(dir.path(), &[("    - {kind: regrasp, attempts: 2, timeout_s: 60, then: ask}\n", "")]);
    // The person closes the jaws and saves after 3 s; the script then runs out, which quits.
    let script = dir.path().join("takes.json");
    std::fs::write(
        &script,
        r#"{"takes": [{"actions": [{"t_s": 0, "action": [0.3, 0, 0, 0, 0, 0, 0, 1]}], "end": {"t_s": 3.0, "control": "save"}}]}"#,
    )
    .unwrap();
    let mut vehicle = serve_cameras("tasks/grasping_mavlink.yaml", udp, http, 120, "pool_left,pool_right,top,front");
    let served = collect(vehicle.stderr.take().unwrap());
    let out = dir.path().join("teleop.db");
    let run = aquabot()
        .arg("teleop")
        .arg("--task")
        .arg(dir.path().join("task.yaml"))
        .arg("--rig")
        .arg(dir.path().join("rig.yaml"))
        .arg("--out")
        .arg(&out)
        .arg("--input")
        .arg(format!("script:{}", script.display()))
        .output()
        .unwrap();
    let _ = std::process::Command::new("kill").args(["-INT", &vehicle.id().to_string()]).status();
    let _ = vehicle.wait();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success() && stdout.contains("1 saved"),
        "{stdout}\n{}\nserve: {}",
        String::from_utf8_lossy(&run.stderr),
        served.lock().unwrap()
    );
    let listed = aquabot().args(["demos", "list", "--dataset"]).arg(&out).output().unwrap();
    let listed = String::from_utf8_lossy(&listed.stdout).into_owned();
    let row = listed.lines().find(|l| l.contains("teleop:scripted")).unwrap_or_else(|| panic!("{listed}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).filter(|c| !c.is_empty()).collect();
    let (frames, steps): (usize, usize) = (cells[5].parse().unwrap(), cells[6].parse().unwrap());
    // 3 s of the person's commands (recorded at 30 Hz) and frames of each camera (10 Hz).
    assert!(steps >= 60 && frames >= 10, "the take's steps and frames: {listed}");
    let per_camera = aquabot()
        .args(["sql", "--db"])
        .arg(&out)
        .args(["--csv", "SELECT camera, count(*) > 4, min(width) FROM demo_frames GROUP BY camera ORDER BY camera"])
        .output()
        .unwrap();
    let per_camera = String::from_utf8_lossy(&per_camera.stdout).into_owned();
    assert_eq!(per_camera.lines().skip(1).collect::<Vec<_>>(), ["front,1,96", "top,1,96"], "{per_camera}");
    assert!(served.lock().unwrap().contains("1 arms"), "{}", served.lock().unwrap());
}

#[test]
fn a_campaign_runs_over_signed_tcp_against_the_served_simulator() {
    let _serial = one_at_a_time();
    let (tcp, http) = (free_tcp_port(), free_tcp_port());
    let dir = tempfile::tempdir().unwrap();
    let exp = grasping_mavlink_experiment(dir.path(), tcp, http, true);
    // The served vehicle listens on TCP as ArduSub SITL does on 5760; both ends share a passphrase.
    std::fs::write(dir.path().join("link.key"), "pool day passphrase\n").unwrap();
    let rig = std::fs::read_to_string(dir.path().join("rig.yaml")).unwrap().replace(
        &format!("url: \"udpin:127.0.0.1:{tcp}\""),
        &format!("url: \"tcpout:127.0.0.1:{tcp}\", signing_key_file: link.key"),
    );
    assert!(rig.contains("tcpout:"), "{rig}");
    std::fs::write(dir.path().join("rig.yaml"), rig).unwrap();
    let vehicle = aquabot()
        .args(["sim", "serve", "tasks/grasping_mavlink.yaml", "--mavlink", &format!("tcpin:127.0.0.1:{tcp}")])
        .args(["--duration", "120", "--http", &format!("127.0.0.1:{http}")])
        .arg("--signing-key-file")
        .arg(dir.path().join("link.key"))
        .current_dir(repo())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // `sim serve` may not be listening yet when the campaign first connects: it is retried.
    let deadline = Instant::now() + Duration::from_secs(20);
    let run = loop {
        let run = aquabot().arg("run").arg(&exp).args(["--episodes", "1"]).output().unwrap();
        let refused = String::from_utf8_lossy(&run.stderr).contains("Connection refused");
        if run.status.success() || !refused || Instant::now() > deadline {
            break run;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let log = stop(vehicle);
    assert!(run.status.success(), "{}\nserve: {log}", String::from_utf8_lossy(&run.stderr));
    let (complete, successes, csv) = outcomes(dir.path());
    // What this test is about is the link: the trial is judged, every command was signed with
    // the shared key and applied (none ignored), and the vehicle was armed once.
    assert_eq!(complete, 1, "a judged trial over signed TCP: {csv}");
    assert_eq!(
        (served_count(&log, " arms,"), served_count(&log, " ignored,")),
        (1, 0),
        "one arming, nothing ignored: {log}"
    );
    assert!(served_count(&log, "MANUAL_CONTROL applied") >= 100, "commands reached the vehicle: {log}");
    // The grasp's verdict depends on both ends keeping real time: judged only where the served
    // simulator and the campaign's control loop did (a loaded host makes them late; the link is
    // what is tested here).
    let missed = store_csv(dir.path(), "SELECT count(*) FROM aquabot_events WHERE kind = 'missed_ticks'");
    let campaign_late = missed.lines().nth(1).map(str::trim) != Some("0");
    if served_count(&log, "late ticks") == 0 && !campaign_late {
        assert_eq!(successes, 1, "a successful grasp over signed TCP: {csv}\nserve: {log}");
    } else {
        eprintln!("a side ran late (campaign: {missed}), the grasp is not judged: {log}");
    }
}

/// The number before `what` in `sim serve`'s summary line ("served 12.3 s: 1234 MANUAL_CONTROL
/// applied, 0 ignored, ..., 0 late ticks, ...").
fn served_count(log: &str, what: &str) -> u64 {
    let line = log.lines().find(|l| l.starts_with("served ")).unwrap_or_else(|| panic!("no summary: {log}"));
    let before = line.split(what).next().filter(|b| b.len() < line.len()).unwrap_or_else(|| panic!("{what}? {line}"));
    before
        .rsplit([' ', ':'])
        .find(|w| !w.is_empty())
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("{what}: {line}"))
}
