//! The simulated ROV: determinism, vehicle-class speeds, station keeping, grasp geometry,
//! camera images, and faults as results.

use std::path::PathBuf;

use aquabot_robot::{action, CameraId, Command, Fault, Frame, Robot, RobotError, Simulation};
use aquabot_sim::robot::{SimConfig, SimRobot};
use aquabot_spec::task::Scene;
use nalgebra::{UnitQuaternion, Vector3};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A test artefact for a person to look at (pure Rust: the simulator's tests link no OpenCV).
fn write_png(path: &std::path::Path, frame: &Frame) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut enc = png::Encoder::new(file, frame.width as u32, frame.height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(&frame.rgb).unwrap();
}

fn grasping_scene() -> Scene {
    aquabot_spec::load_task(&repo().join("tasks/grasping.yaml")).unwrap().spec.scene
}

fn still_scene() -> Scene {
    let mut s = grasping_scene();
    s.current.mean_mps = [0.0; 3];
    s.current.sigma_mps = 0.0;
    s
}

fn robot(scene: &Scene, seed: u64, cams: &[CameraId]) -> SimRobot {
    let mut r = SimRobot::new(SimConfig::default());
    r.stream_cameras(cams);
    r.reset_scene(scene, seed, None).unwrap();
    r
}

fn weave(t: f64) -> Command {
    let mut c = Command::IDLE;
    c.action[action::SURGE] = 0.5 * (0.8 * t).sin();
    c.action[action::YAW] = 0.3 * (0.5 * t).cos();
    c.action[action::CLOSE] = if t > 3.0 { 1.0 } else { 0.0 };
    c
}

fn run_trace(seed: u64) -> (Vec<[f64; 3]>, Vec<u8>) {
    let mut r = robot(&grasping_scene(), seed, &[CameraId::Top, CameraId::Front]);
    let mut trace = Vec::new();
    for k in 0..60 {
        r.send(&weave(k as f64 * 0.1)).unwrap();
        r.advance(0.1).unwrap();
        trace.push(r.privileged().unwrap().position_m);
    }
    let img = r.frame(CameraId::Front).unwrap().rgb.clone();
    (trace, img)
}

#[test]
fn same_seed_same_commands_give_identical_trajectories_and_images() {
    let (a, ia) = run_trace(5);
    let (b, ib) = run_trace(5);
    assert_eq!(a, b);
    assert_eq!(ia, ib);
    let (c, _) = run_trace(6);
    assert_ne!(a[0], c[0], "a different seed must give a different start state");
}

/// Drives straight ahead for 15 s and returns the final forward speed.
fn terminal_surge(gain: f64) -> f64 {
    let mut r = robot(&still_scene(), 1, &[]);
    // Start in the middle of the pool, facing +x, with room to run.
    let w = r.world_mut().unwrap();
    w.vehicle.position = Vector3::new(-1.7, 0.0, 0.7);
    w.vehicle.attitude = UnitQuaternion::identity();
    w.objects.clear();
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = 1.0;
    cmd.speed_gains = [gain; 6];
    r.send(&cmd).unwrap();
    let mut speed = 0.0;
    for _ in 0..40 {
        r.advance(0.1).unwrap();
        speed = r.privileged().unwrap().velocity_body[0];
    }
    speed
}

#[test]
fn terminal_surge_speeds_match_the_vehicle_class() {
    // Documented in src/sim/params.rs: ~0.6 m/s at full thrust (the scaled BlueROV2 model), and a
    // full stick at the base gain asks for 35 % of the axis' thrust.
    let full = terminal_surge(10.0);
    assert!((0.5..=0.7).contains(&full), "full-thrust surge speed {full:.3} m/s");
    let base = terminal_surge(1.0);
    assert!((0.25..=0.42).contains(&base), "base-gain surge speed {base:.3} m/s");
}

#[test]
fn a_neutral_vehicle_with_no_command_holds_station() {
    let mut r = robot(&still_scene(), 2, &[]);
    r.world_mut().unwrap().objects.clear();
    let start = r.privileged().unwrap().position_m;
    r.send(&Command::IDLE).unwrap();
    r.advance(10.0).unwrap();
    let end = r.privileged().unwrap().position_m;
    let drift = ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2) + (end[2] - start[2]).powi(2)).sqrt();
    assert!(drift < 0.03, "drifted {drift:.4} m in 10 s");
}

/// Puts the scene's rock between the open jaws (resting on the floor), the robot `speed` m/s
/// forward, then closes the jaws for 1.5 s.
fn close_on_rock(speed: f64, rock_offset_y: f64) -> (Option<String>, f64) {
    let mut r = robot(&still_scene(), 3, &[]);
    let w = r.world_mut().unwrap();
    w.vehicle.attitude = UnitQuaternion::identity();
    let jaw = Vector3::from(w.gripper.params.center_m);
    let rock_half_height = w.objects[0].half_height;
    // The jaws' centre at the rock's centre height.
    w.vehicle.position = Vector3::new(0.0, 0.0, rock_half_height - jaw.z);
    w.objects[0].position = Vector3::new(jaw.x, rock_offset_y, rock_half_height);
    w.objects[0].velocity = Vector3::zeros();
    w.vehicle.velocity[0] = speed;
    let mut cmd = Command::IDLE;
    cmd.action[action::CLOSE] = 1.0;
    // Moving means still driving forward while the jaws close.
    cmd.action[action::SURGE] = if speed > 0.0 { 1.0 } else { 0.0 };
    r.send(&cmd).unwrap();
    r.advance(1.5).unwrap();
    let gt = r.privileged().unwrap();
    (gt.held, r.world().unwrap().gripper.opening)
}

#[test]
fn closing_gently_on_an_object_between_the_jaws_holds_it() {
    let (held, opening) = close_on_rock(0.0, 0.0);
    assert_eq!(held.as_deref(), Some("rock"));
    assert!(opening > 0.3 && opening < 0.8, "jaws stop at the rock's width, opening {opening:.3}");
}

#[test]
fn closing_while_moving_fast_or_with_the_object_outside_misses() {
    let (held, opening) = close_on_rock(0.3, 0.0);
    assert_eq!(held, None, "a grasp while driving at ~0.3 m/s must not hold");
    assert!(opening < 0.01, "a missed grasp closes fully, opening {opening:.3}");
    let (held, opening) = close_on_rock(0.0, 0.2);
    assert_eq!(held, None);
    assert!(opening < 0.01);
}

#[test]
fn the_object_in_front_shows_in_the_front_camera() {
    let scene = still_scene();
    let mut with = robot(&scene, 4, &[]);
    let mut without = robot(&scene, 4, &[]);
    for (r, keep) in [(&mut with, true), (&mut without, false)] {
        let w = r.world_mut().unwrap();
        w.vehicle.position = Vector3::new(0.0, 0.0, 0.35);
        w.vehicle.attitude = UnitQuaternion::identity();
        if keep {
            let h = w.objects[0].half_height;
            w.objects[0].position = Vector3::new(0.5, 0.0, h);
        } else {
            w.objects.clear();
        }
    }
    let a = with.render_now(CameraId::Front).unwrap();
    let b = without.render_now(CameraId::Front).unwrap();
    let dir = repo().join("target/test-artifacts/sim");
    std::fs::create_dir_all(&dir).unwrap();
    write_png(&dir.join("front_with_rock.png"), &a);
    write_png(&dir.join("front_without_rock.png"), &b);
    // Where the rock projects: 0.5 m ahead, 0.35 m below the camera's height.
    let model = with.camera_model(CameraId::Front).unwrap();
    let tilt = 20f64.to_radians();
    let (dx, dz) = (0.5 - 0.19, -(0.35 - 0.035));
    let (x_cam, z_cam) = (dx * tilt.cos() - dz * tilt.sin(), dx * tilt.sin() + dz * tilt.cos());
    let v = model.cy - model.fy * (z_cam / x_cam);
    let (u0, v0) = (model.cx as usize, v as usize);
    let mut diff = 0.0;
    let mut n = 0.0;
    for y in v0.saturating_sub(4)..(v0 + 4).min(a.height) {
        for x in u0 - 4..u0 + 4 {
            for ch in 0..3 {
                let i = 3 * (y * a.width + x) + ch;
                diff += (a.rgb[i] as f64 - b.rgb[i] as f64).abs();
                n += 1.0;
            }
        }
    }
    let mean = diff / n;
    assert!(mean > 20.0, "mean abs difference in the rock's region is only {mean:.1} (of 255)");
}

#[test]
fn faults_are_results_not_crashes() {
    // A non-finite command.
    let mut r = robot(&still_scene(), 7, &[]);
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = f64::NAN;
    match r.send(&cmd) {
        Err(RobotError::Faulted(Fault::NonFinite(_))) => {}
        other => panic!("expected a non-finite fault, got {other:?}"),
    }
    assert!(matches!(r.fault(), Some(Fault::NonFinite(_))));
    assert!(r.advance(0.1).is_ok() || r.fault().is_some());

    // Leaving the pool.
    let mut r = robot(&still_scene(), 7, &[]);
    r.world_mut().unwrap().vehicle.position = Vector3::new(5.0, 0.0, 0.5);
    match r.advance(0.1) {
        Err(RobotError::Faulted(Fault::LeftPool(reason))) => assert!(reason.contains("outside the pool"), "{reason}"),
        other => panic!("expected a left-pool fault, got {other:?}"),
    }

    // A runaway state.
    let mut r = robot(&still_scene(), 7, &[]);
    r.world_mut().unwrap().vehicle.velocity[5] = 100.0;
    assert!(matches!(r.advance(0.1), Err(RobotError::Faulted(Fault::Runaway(_)))));
    // Once faulted, further steps keep reporting the fault and never panic or hang.
    assert!(r.advance(1.0).is_err());
}

#[test]
fn rushing_into_an_object_shoves_it_across_the_floor() {
    let mut r = robot(&still_scene(), 8, &[]);
    let w = r.world_mut().unwrap();
    w.vehicle.attitude = UnitQuaternion::identity();
    let h = w.objects[0].half_height;
    let jaw = Vector3::from(w.gripper.params.center_m);
    // The jaws' bottom just clear of the floor, the palm facing the rock.
    let jaw_z = w.gripper.params.jaw_half_height_m + 0.005;
    w.vehicle.position = Vector3::new(-0.6, 0.0, jaw_z - jaw.z);
    w.objects[0].position = Vector3::new(0.0, 0.0, h);
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = 1.0;
    cmd.speed_gains = [3.0; 6];
    r.send(&cmd).unwrap();
    r.advance(2.5).unwrap();
    let gt = r.privileged().unwrap();
    assert_eq!(gt.held, None);
    assert!(gt.objects[0].position_m[0] > 0.15, "the rock moved only to x = {:.3}", gt.objects[0].position_m[0]);
}

#[test]
fn the_humanoid_is_draggable_thanks_to_buoyancy_and_too_heavy_a_load_slips() {
    let task = aquabot_spec::load_task(&repo().join("tasks/rescue_retrieval.yaml")).unwrap();
    let mut scene = task.spec.scene.clone();
    scene.current.sigma_mps = 0.0;
    scene.current.mean_mps = [0.0; 3];
    let mut r = SimRobot::new(SimConfig::default());
    r.reset_scene(&scene, 1, Some("humanoid")).unwrap();
    {
        let w = r.world_mut().unwrap();
        // Low over the floor, so the humanoid's body lies on it while held by the arm.
        w.vehicle.position.z = 0.16;
        w.vehicle.attitude = UnitQuaternion::identity();
    }
    let start = r.privileged().unwrap().objects[0].position_m;
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = -1.0;
    cmd.action[action::CLOSE] = 1.0;
    cmd.speed_gains = [2.0; 6];
    r.send(&cmd).unwrap();
    r.advance(6.0).unwrap();
    let gt = r.privileged().unwrap();
    assert_eq!(gt.held.as_deref(), Some("humanoid"), "the grip held while dragging");
    let moved =
        ((gt.objects[0].position_m[0] - start[0]).powi(2) + (gt.objects[0].position_m[1] - start[1]).powi(2)).sqrt();
    assert!(moved > 0.3, "dragged only {moved:.3} m");

    // A 20 kg lump weighs far more than the jaws can carry: it slips out.
    let mut heavy = scene.clone();
    heavy.objects[0].mass_kg = 20.0;
    let mut r = SimRobot::new(SimConfig::default());
    r.reset_scene(&heavy, 1, Some("humanoid")).unwrap();
    r.world_mut().unwrap().vehicle.position.z = 0.8;
    let mut hold = Command::IDLE;
    hold.action[action::CLOSE] = 1.0;
    r.send(&hold).unwrap();
    r.advance(1.0).unwrap();
    assert_eq!(r.privileged().unwrap().held, None, "20 kg must slip out of the jaws");
}

/// The rescue scene without current, the robot placed with the jaws' centre on the humanoid's
/// first forearm grip, facing `off` radians away from the grip's heading, jaws open.
fn robot_at_humanoid_grip(off: f64) -> SimRobot {
    let task = aquabot_spec::load_task(&repo().join("tasks/rescue_retrieval.yaml")).unwrap();
    let mut scene = task.spec.scene.clone();
    scene.current.sigma_mps = 0.0;
    scene.current.mean_mps = [0.0; 3];
    let mut r = SimRobot::new(SimConfig::default());
    r.reset_scene(&scene, 3, None).unwrap();
    let gt = r.privileged().unwrap();
    let grip = gt.objects[0].grips[0].clone();
    {
        let w = r.world_mut().unwrap();
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), grip.yaw_rad + off);
        let c = Vector3::from(w.gripper.params.center_m);
        w.vehicle.attitude = q;
        w.vehicle.position = Vector3::from(grip.position_m) - q * c;
    }
    r
}

#[test]
fn the_humanoid_is_held_by_a_forearm_across_the_jaws() {
    // Two arms, each with a grip out on the forearm, well clear of the body.
    let r = robot_at_humanoid_grip(0.0);
    let gt = r.privileged().unwrap();
    let h = &gt.objects[0];
    assert_eq!(h.grips.len(), 2);
    for g in &h.grips {
        let (dx, dy) = (g.position_m[0] - h.position_m[0], g.position_m[1] - h.position_m[1]);
        let d = (-h.yaw_rad.sin() * dx + h.yaw_rad.cos() * dy).abs();
        assert!(d > 0.25 && d < 0.4, "grip {d:.3} m from the body's axis");
        assert!(g.position_m[2] > 0.02 && g.position_m[2] < 0.06, "a forearm lies low: z = {:.3}", g.position_m[2]);
    }
    // Facing along the forearm, closing holds it at the arm's width.
    let mut r = r;
    let mut close = Command::IDLE;
    close.action[action::CLOSE] = 1.0;
    r.send(&close).unwrap();
    r.advance(1.5).unwrap();
    let gt = r.privileged().unwrap();
    assert_eq!(gt.held.as_deref(), Some("humanoid"));
    assert!((r.proprioception().gripper_opening - 0.05 / 0.11).abs() < 0.02);
    // Across it (40 degrees off), the jaws close on nothing, and pressing on the arm stays calm.
    let mut r = robot_at_humanoid_grip(0.7);
    r.send(&close).unwrap();
    r.advance(1.5).unwrap();
    let gt = r.privileged().unwrap();
    assert_eq!(gt.held, None);
    assert_eq!(r.fault(), None);
    let v = gt.velocity_body;
    assert!(v.iter().all(|x| x.abs() < 0.5), "the vehicle was thrown about: {v:?}");
}

#[test]
fn a_plastic_bag_drifts_with_the_current() {
    let task = aquabot_spec::load_task(&repo().join("tasks/trash_sorting.yaml")).unwrap();
    let mut scene = task.spec.scene.clone();
    // The bag and a rock, apart (the task draws every object from the same spot).
    scene.spawn = aquabot_spec::task::Spawn::All;
    scene.objects.retain(|o| o.name == "bag_white" || o.name == "rock_dark");
    scene.objects[0].start.min[1] = 0.3;
    scene.objects[0].start.max[1] = 0.3;
    scene.objects[1].start.min[1] = -0.3;
    scene.objects[1].start.max[1] = -0.3;
    scene.current.mean_mps = [0.05, 0.0, 0.0];
    scene.current.sigma_mps = 0.0;
    let mut r = SimRobot::new(SimConfig::default());
    r.reset_scene(&scene, 2, None).unwrap();
    let before = r.privileged().unwrap();
    r.send(&Command::IDLE).unwrap();
    r.advance(20.0).unwrap();
    let after = r.privileged().unwrap();
    let dx = |name: &str| {
        let a = before.objects.iter().find(|o| o.name == name).unwrap().position_m[0];
        let b = after.objects.iter().find(|o| o.name == name).unwrap().position_m[0];
        b - a
    };
    assert!(dx("bag_white") > 0.1, "the bag moved {:.3} m", dx("bag_white"));
    assert!(dx("rock_dark").abs() < 0.01, "the rock moved {:.3} m", dx("rock_dark"));
}

/// The task's thrust cap reaches the thrusters: full stick at gain 3 under a 0.3 cap.
#[test]
fn the_thrust_cap_limits_every_thruster() {
    let mut robot = SimRobot::new(SimConfig::default());
    robot.reset_scene(&grasping_scene(), 1, None).unwrap();
    let mut cmd = Command { speed_gains: [3.0; 6], thrust_cap: 0.3, ..Command::IDLE };
    cmd.action[action::SURGE] = 1.0;
    cmd.action[action::YAW] = 1.0;
    robot.send(&cmd).unwrap();
    robot.advance(2.0).unwrap();
    let w = robot.world().unwrap();
    let peak = w.vehicle.thruster_cmd.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    // Force goes as u|u|: a 0.3 force cap is a sqrt(0.3) input cap.
    assert!(peak <= 0.3f64.sqrt() + 1e-9 && peak > 0.5, "peak thruster input {peak}");
}

/// The still grasping scene with a 0.3 m ledge (`tasks/grasping_ledge.yaml`'s) and, instead of
/// the rock, the given task's objects, each starting over the ledge.
fn on_a_ledge(task: &str, objects: &[&str]) -> Scene {
    let ledge = aquabot_spec::load_task(&repo().join("tasks/grasping_ledge.yaml")).unwrap().spec.scene;
    let from = aquabot_spec::load_task(&repo().join(task)).unwrap().spec.scene;
    let mut s = still_scene();
    s.structures = ledge.structures;
    s.robot_start = ledge.robot_start;
    s.objects = from.objects.into_iter().filter(|o| objects.contains(&o.name.as_str())).collect();
    s.spawn = aquabot_spec::task::Spawn::All;
    for (k, o) in s.objects.iter_mut().enumerate() {
        let y = -0.3 + 0.3 * k as f64;
        o.start = aquabot_spec::Region { min: [0.7, y, 0.0], max: [0.7, y, 0.0] };
        o.yaw_deg = [0.0, 0.0];
    }
    s
}

/// A rock, the lightest bag and the 6.8 kg humanoid placed on a 0.3 m ledge rest on its top for
/// a minute of still water, neither sinking into it nor sliding off; without the ledge the same
/// start puts them on the floor.
#[test]
fn objects_placed_on_a_ledge_stay_there_for_a_minute() {
    let scenes = [
        on_a_ledge("tasks/grasping.yaml", &["rock"]),
        on_a_ledge("tasks/trash_sorting.yaml", &["bag_clear", "rock_red"]),
        on_a_ledge("tasks/rescue_retrieval.yaml", &["humanoid"]),
    ];
    for scene in scenes {
        let mut r = robot(&scene, 1, &[]);
        r.world_mut().unwrap().vehicle.position = Vector3::new(-1.5, 0.0, 0.8);
        let rest: Vec<(String, Vector3<f64>)> =
            r.world().unwrap().objects.iter().map(|o| (o.name.clone(), o.position)).collect();
        r.send(&Command::IDLE).unwrap();
        r.advance(60.0).unwrap();
        let w = r.world().unwrap();
        for (o, (name, start)) in w.objects.iter().zip(&rest) {
            let bottom = o.position.z - o.spheres.iter().map(|(c, r)| r - c.z).fold(0.0, f64::max);
            assert!(start.z > 0.3 && (bottom - 0.3).abs() < 0.01, "{name} rests with its bottom at {bottom:.3} m");
            let slid = (o.position - start).xy().norm();
            assert!(slid < 0.02, "{name} moved {slid:.3} m on the ledge in 60 s");
            assert!(o.velocity.norm() < 0.005, "{name} still moves at {:.4} m/s", o.velocity.norm());
        }
    }
    let mut bare = on_a_ledge("tasks/grasping.yaml", &["rock"]);
    bare.structures.clear();
    let r = robot(&bare, 1, &[]);
    assert!(r.world().unwrap().objects[0].position.z < 0.05, "without the ledge the rock starts on the floor");
}

/// A rock dropped on another comes to rest on top of it; a held rock pushed into a free one
/// shoves it along the floor (the reaction reaches the vehicle through the jaws).
#[test]
fn objects_rest_on_and_push_one_another() {
    let scene = on_a_ledge("tasks/trash_sorting.yaml", &["rock_red", "rock_dark"]);
    let mut stack = scene.clone();
    stack.structures.clear();
    let mut r = robot(&stack, 1, &[]);
    {
        let w = r.world_mut().unwrap();
        w.vehicle.position = Vector3::new(-1.5, 0.0, 0.8);
        let below = w.objects[0].position;
        w.objects[1].position = below + Vector3::new(0.005, 0.0, 0.2);
    }
    r.send(&Command::IDLE).unwrap();
    r.advance(10.0).unwrap();
    let w = r.world().unwrap();
    let (a, b) = (&w.objects[0], &w.objects[1]);
    assert!(
        b.position.z > a.position.z + 0.03,
        "the top rock sank to {:.3} m over {:.3} m",
        b.position.z,
        a.position.z
    );
    assert!(b.velocity.norm() < 0.01 && a.velocity.norm() < 0.01, "the stack still moves");

    let mut r = robot(&stack, 1, &[]);
    r.reset_scene(&stack, 1, Some("rock_red")).unwrap();
    let start = {
        let w = r.world_mut().unwrap();
        w.vehicle.attitude = UnitQuaternion::identity();
        let jaw = Vector3::from(w.gripper.params.center_m);
        w.vehicle.position = Vector3::new(0.0, 0.0, 0.06 - jaw.z);
        let held = w.vehicle.position + jaw;
        w.objects[0].position = held;
        w.objects[1].position = Vector3::new(held.x + 0.2, held.y, w.objects[1].half_height);
        w.objects[1].position
    };
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = 0.6;
    cmd.action[action::CLOSE] = 1.0;
    r.send(&cmd).unwrap();
    r.advance(3.0).unwrap();
    let w = r.world().unwrap();
    assert_eq!(w.held().map(|i| w.objects[i].name.as_str()), Some("rock_red"));
    assert!(w.objects[1].position.x > start.x + 0.1, "the free rock moved only to x = {:.3}", w.objects[1].position.x);
}

/// Driving into a wall stops the hull at its face, and the front camera sees it.
#[test]
fn the_robot_stops_at_a_structure_and_the_cameras_see_it() {
    let mut scene = still_scene();
    let mut wall = on_a_ledge("tasks/grasping.yaml", &["rock"]).structures.remove(0);
    wall.center_m = [1.0, 0.0, 0.75];
    wall.size_m = [0.1, 2.0, 1.5];
    let mut without = robot(&scene, 2, &[]);
    scene.structures.push(wall);
    let mut with = robot(&scene, 2, &[]);
    for r in [&mut with, &mut without] {
        let w = r.world_mut().unwrap();
        w.objects.clear();
        w.vehicle.position = Vector3::new(0.2, 0.0, 0.6);
        w.vehicle.attitude = UnitQuaternion::identity();
    }
    let (a, b) = (with.render_now(CameraId::Front).unwrap(), without.render_now(CameraId::Front).unwrap());
    let diff = a.rgb.iter().zip(&b.rgb).filter(|(x, y)| x.abs_diff(**y) > 20).count();
    assert!(diff > a.rgb.len() / 4, "the wall changes only {diff} of {} bytes", a.rgb.len());
    let mut cmd = Command::IDLE;
    cmd.action[action::SURGE] = 1.0;
    cmd.speed_gains = [3.0; 6];
    for r in [&mut with, &mut without] {
        r.send(&cmd).unwrap();
        r.advance(4.0).unwrap();
    }
    // Nothing of the robot ahead of the wall's face (the vehicle may pitch against it).
    let w = with.world().unwrap();
    let g = &w.gripper.params;
    for up in [-1.0, 0.0, 1.0] {
        let tip = Vector3::from(g.center_m) + Vector3::new(g.jaw_half_length_m, 0.0, up * g.jaw_half_height_m);
        let x = (w.vehicle.position + w.vehicle.attitude * tip).x;
        assert!(x < 0.95 + 0.01, "the jaws' front reached x = {x:.3} m, into the wall at 0.95 m");
    }
    let hull = (w.vehicle.position + w.vehicle.attitude * Vector3::new(w.vehicle.params.hull_half_m[0], 0.0, 0.0)).x;
    assert!(hull < 0.95 + 0.01, "the hull's front reached x = {hull:.3} m");
    assert!(without.world().unwrap().vehicle.position.x > 1.0, "without the wall the robot drives on");
    assert!(with.world().unwrap().fault.is_none());
}
