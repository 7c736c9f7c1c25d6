//! `aquabot sim snapshot` and `aquabot sim serve`.

use std::path::Path;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

use aquabot_robot::CameraId;

pub fn snapshot(task: &Path, seed: u64, out: &Path, resolution: usize) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    let request = aquabot_robot::RobotRequest { onboard_resolution: Some(resolution), ..Default::default() };
    let mut robot = super::default_robots(&request)?.build().map_err(CliError::failed)?;
    let in_gripper = task.spec.reset.steps.iter().find_map(|s| match s {
        aquabot_spec::task::ResetStep::SceneReset { object_in_gripper } => object_in_gripper.clone(),
        _ => None,
    });
    // The snapshot shows the scene as the policy meets it: objects placed, none held.
    let _ = in_gripper;
    aquabot_robot::reset_scene(robot.as_mut(), &task.spec.scene, seed, None).map_err(CliError::failed)?;
    std::fs::create_dir_all(out).map_err(|e| CliError::failed(format!("cannot create {}: {e}", out.display())))?;
    for cam in CameraId::ALL {
        let Some(frame) = robot.simulation_mut().and_then(|s| s.render_now(cam)) else { continue };
        let path = out.join(format!("{}.png", cam.name()));
        aquabot_perception::write_png(&path, &frame).map_err(CliError::failed)?;
        println!("wrote {} ({}x{})", path.display(), frame.width, frame.height);
    }
    Ok(ExitCode::SUCCESS)
}

/// `aquabot sim serve`: the simulator as an ArduSub vehicle, its cameras as MJPEG, until Ctrl-C
/// or the duration.
pub fn serve(a: crate::cli::ServeArgs) -> CliResult {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let task = aquabot_spec::load_task(&a.task).map_err(|e| CliError::BadInput(e.to_string()))?;
    if let Some(name) = &a.in_gripper {
        if !task.spec.scene.objects.iter().any(|o| &o.name == name) {
            let names: Vec<&str> = task.spec.scene.objects.iter().map(|o| o.name.as_str()).collect();
            return Err(CliError::bad(format!(
                "--in-gripper: no object `{name}` in {} (objects: {names:?})",
                task.path.display()
            )));
        }
    }
    let mut cameras = Vec::new();
    for name in a.cameras.iter().filter(|n| !n.is_empty()) {
        let id = CameraId::ALL.into_iter().find(|c| c.name() == name);
        let known: Vec<&str> = CameraId::ALL.iter().map(|c| c.name()).collect();
        cameras.push(id.ok_or_else(|| CliError::bad(format!("--cameras: no camera `{name}` (cameras: {known:?})")))?);
    }
    let names: Vec<&str> = cameras.iter().map(|c| c.name()).collect();
    let server = if cameras.is_empty() {
        None
    } else {
        let s = aquabot_backends::stream::MjpegServer::bind(&a.http, &names)
            .map_err(|e| CliError::failed(format!("--http {}: {e}", a.http)))?;
        for n in &names {
            eprintln!("camera {n}: {}", s.url(n));
        }
        Some(s)
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build();
            if let Ok(rt) = rt {
                if rt.block_on(tokio::signal::ctrl_c()).is_ok() {
                    stop.store(true, Ordering::Relaxed);
                }
            }
        });
    }
    let signing = match &a.signing_key_file {
        Some(f) => Some(
            aquabot_mavlink::link::SigningKey::from_file(f)
                .map_err(|e| CliError::bad(format!("--signing-key-file: {e}")))?,
        ),
        None => None,
    };
    let opts = aquabot_mavlink::vehicle::ServeOptions {
        url: a.mavlink.clone(),
        system_id: a.system_id,
        duration_s: a.duration,
        signing,
        ..Default::default()
    };
    let held = a.in_gripper.or_else(|| task.spec.scene.held_at_start.clone());
    let placed = aquabot_backends::ServeScene { seed: a.seed, object_in_gripper: held };
    eprintln!("serving {} as MAVLink system {} on {} (Ctrl-C stops)", task.spec.name, a.system_id, a.mavlink);
    eprintln!("a line `hand [OBJECT]` here puts the object between the robot's jaws, as a pool-side helper would");
    let stream = server.as_ref().map(|s| (s, cameras.as_slice()));
    let mut hooks = Helper::on_stdin();
    let stats = aquabot_backends::serve_sim(&task.spec.scene, &placed, opts, &stop, stream, &mut hooks)
        .map_err(CliError::failed)?;
    eprintln!(
        "served {:.1} s: {} MANUAL_CONTROL applied, {} ignored, {} arms, {} disarms, {} failsafes, {} late ticks, {} unsent",
        stats.ticks as f64 * aquabot_types::TICK_S,
        stats.manual_controls,
        stats.ignored_manual_controls,
        stats.arms,
        stats.disarms,
        stats.failsafes,
        stats.late_ticks,
        stats.send_failures
    );
    Ok(ExitCode::SUCCESS)
}

/// A person at the served pool: each line `hand [OBJECT]` on standard input puts the object
/// (default: the scene's first) between the robot's jaws, and they close on it.
struct Helper {
    lines: std::sync::mpsc::Receiver<String>,
}

impl Helper {
    fn on_stdin() -> Helper {
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::stdin().lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Helper { lines }
    }
}

impl aquabot_mavlink::vehicle::ServeHooks for Helper {
    fn ticked(&mut self, robot: &mut dyn aquabot_robot::Robot) {
        while let Ok(line) = self.lines.try_recv() {
            let mut words = line.split_whitespace();
            match (words.next(), robot.simulation_mut()) {
                (Some("hand"), Some(sim)) => match sim.hand_object(words.next()) {
                    Ok(name) => eprintln!("handed `{name}` to the robot"),
                    Err(e) => eprintln!("hand: {e}"),
                },
                (Some(other), _) => eprintln!("`{other}`? (`hand [OBJECT]` puts an object between the jaws)"),
                (None, _) => {}
            }
        }
    }
}
