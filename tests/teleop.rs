//! Teleoperation: a scripted operator drives takes through re-record, save, discard, a success
//! that waits for the operator's decision, and quit; the dataset holds exactly the saved episodes,
//! in the format `demos collect` writes.
// Scenario tests read as one story each, however long.
#![allow(clippy::too_many_lines)]

mod common;

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use aquabot_engine::clock::SimClock;
use aquabot_engine::teleop::{
    teleop_session, Control, Operator, ScriptedSource, ScriptedTake, TeleopEvent, TimedAction, TimedControl,
};
use aquabot_store::demos::DemoStore;
use aquabot_types::rng::trial_seed;
use common::*;

/// grasping.yaml with a short reset that starts with the rock held (no navigation): closing the
/// gripper then stalls on the rock, so the task's own success detector fires about 1 s later.
fn quick_grasping_task(dir: &std::path::Path) -> std::path::PathBuf {
    let spec = std::fs::read_to_string(repo().join("tasks/grasping.yaml")).unwrap();
    let (i, j) = (spec.find("\nreset:").unwrap() + 1, spec.find("\nstages:").unwrap() + 1);
    let reset = "reset:\n  steps:\n    - {kind: scene_reset, object_in_gripper: rock}\n    \
                 - {kind: back_off, velocity: {heave: 0.3}, duration_s: 0.5}\n";
    let path = dir.join("grasping_quick.yaml");
    std::fs::write(&path, format!("{}{reset}{}", &spec[..i], &spec[j..])).unwrap();
    path
}

fn take(actions: &[(f64, [f64; 8])], end_s: f64, control: Control) -> ScriptedTake {
    ScriptedTake {
        actions: actions.iter().map(|&(t_s, action)| TimedAction { t_s, action }).collect(),
        end: TimedControl { t_s: end_s, control },
    }
}

const FORWARD_YAW: [f64; 8] = [0.6, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0];
/// Heave beyond the action range: recorded clamped to 1.
const SWAY_UP: [f64; 8] = [0.0, -0.5, 1.7, 0.0, 0.0, 0.0, 0.0, 0.0];
const SWAY_UP_CLAMPED: [f64; 8] = [0.0, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
const CLOSE: [f64; 8] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

#[test]
fn a_scripted_operator_saves_discards_and_re_records_and_the_dataset_holds_exactly_the_saves() {
    // Frames are stored as JPEG through the engine's native side, as in aquabot-full.
    aquabot_vision::install();
    let dir = tempfile::tempdir().unwrap();
    let task = aquabot_spec::load_task(&quick_grasping_task(dir.path())).unwrap();
    let db = dir.path().join("teleop.db");
    let takes = vec![
        // Seed 0: re-recorded after 1 s, then driven again and saved at 2 s.
        take(&[(0.0, [0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])], 1.0, Control::ReRecord),
        take(&[(0.0, FORWARD_YAW), (1.0, SWAY_UP)], 2.0, Control::Save),
        // Seed 1: discarded.
        take(&[(0.0, [-0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])], 1.5, Control::Discard),
        // Seed 2: the grasp succeeds long before 30 s; the episode ends and waits for the
        // operator, whose decision (save) the script gives then.
        take(&[(0.0, CLOSE)], 30.0, Control::Save),
        // Seed 3: quit while driving.
        take(&[(0.0, FORWARD_YAW)], 0.5, Control::Quit),
    ];
    let events: Arc<Mutex<Vec<String>>> = Default::default();
    let seen_attempts: Arc<Mutex<Vec<(u64, u32)>>> = Default::default();
    let monitor = {
        let (events, seen_attempts) = (events.clone(), seen_attempts.clone());
        Box::new(move |e: &TeleopEvent<'_>| {
            let line = match e {
                TeleopEvent::Driving(s) => {
                    let mut seen = seen_attempts.lock().unwrap();
                    if !seen.contains(&(s.seed, s.attempt)) {
                        seen.push((s.seed, s.attempt));
                    }
                    return;
                }
                TeleopEvent::Ended { seed, outcome, .. } => format!("ended {seed} {outcome:?}"),
                TeleopEvent::ResetFailed { seed, .. } => format!("reset failed {seed}"),
                TeleopEvent::Saved { seed, .. } => format!("saved {seed}"),
                TeleopEvent::Discarded { seed } => format!("discarded {seed}"),
                TeleopEvent::ReRecording { seed } => format!("re-recording {seed}"),
                // What a pilot's screen shows: `the_pilot_sees_both_cameras...` below.
                TeleopEvent::Frames(_) => return,
            };
            events.lock().unwrap().push(line);
        })
    };
    let (report, episodes, steps, frames, rows) = rt().block_on(async {
        let store = DemoStore::open(&db, true).await.unwrap();
        let mut robot = sim_robots().build().unwrap();
        let operator = Operator {
            source: Box::new(ScriptedSource::new(takes)),
            monitor,
            seed: 7,
            stop: Arc::new(AtomicBool::new(false)),
        };
        let report = teleop_session(&task, robot.as_mut(), SimClock::new, &store, operator).await.unwrap();
        let episodes = store.episodes().await.unwrap();
        let mut steps = Vec::new();
        let mut frames = Vec::new();
        for e in &episodes {
            steps.push(store.steps(e.episode_id).await.unwrap());
            let top = store.frames(e.episode_id, "top").await.unwrap();
            frames.push((top, store.frames(e.episode_id, "front").await.unwrap()));
        }
        store.close().await;
        let rows = aquabot_store::query::run_read_only(
            &db,
            "SELECT (SELECT COUNT(*) FROM demo_steps), (SELECT COUNT(*) FROM demo_frames), \
             (SELECT COUNT(DISTINCT episode_id) FROM demo_steps)",
        )
        .await
        .unwrap()
        .rows;
        (report, episodes, steps, frames, rows)
    });
    let seed = |k: i64| trial_seed(7, k);

    // The session's story: the re-recorded take and its save share seed 0.
    let (s0, s1, s2) = (seed(0), seed(1), seed(2));
    assert_eq!(
        *events.lock().unwrap(),
        vec![
            format!("re-recording {s0}"),
            format!("saved {s0}"),
            format!("discarded {s1}"),
            format!("ended {s2} Success"),
            format!("saved {s2}"),
        ]
    );
    assert_eq!(*seen_attempts.lock().unwrap(), vec![(s0, 1), (s0, 2), (s1, 1), (s2, 1), (seed(3), 1)]);
    assert_eq!(report.saved.iter().map(|s| (s.seed, s.success)).collect::<Vec<_>>(), vec![(s0, false), (s2, true)]);
    assert_eq!((report.discarded, report.re_recorded, report.reset_failures), (1, 1, 0));
    assert!(!report.interrupted);

    // Exactly the saved episodes are stored, with their seeds, under the teleop source.
    assert_eq!(
        episodes.iter().map(|e| e.episode_id).collect::<Vec<_>>(),
        vec![report.saved[0].episode_id, report.saved[1].episode_id]
    );
    assert_eq!(episodes.iter().map(|e| e.seed).collect::<Vec<_>>(), vec![s0, s2]);
    for e in &episodes {
        assert_eq!(e.source, "teleop:scripted");
        assert_eq!(e.task_name, "grasping");
        assert_eq!(e.task_sha256, task.sha256);
        assert_eq!((e.frame_hz, e.action_hz), (10.0, 30.0));
    }
    // Saved while driving: the operator's judgement, not the detector's.
    assert!(!episodes[0].success && episodes[0].completion_time_s.is_none());
    let completion = episodes[1].completion_time_s.expect("the detector fired");
    assert!(episodes[1].success && (0.9..5.0).contains(&completion), "completion {completion} s");
    // Nothing from the discarded, re-recorded or quit takes: every stored row belongs to a save.
    let stored_steps: i64 = episodes.iter().map(|e| e.steps).sum();
    let stored_frames: i64 = episodes.iter().map(|e| e.frames).sum();
    let row = |k: usize| rows[0][k].as_deref().unwrap().parse::<i64>().unwrap();
    assert_eq!((row(0), row(1), row(2)), (stored_steps, stored_frames, 2));

    // The saved drive: about 2 s of steps at 30 Hz and frames at 10 Hz per camera.
    let drive = &steps[0];
    let duration = drive.last().unwrap().t_s;
    assert!((1.9..=2.05).contains(&duration), "saved at 2 s, the steps end at {duration} s");
    let action_rate = drive.len() as f64 / duration;
    assert!((28.0..=32.0).contains(&action_rate), "action rate {action_rate:.1} Hz");
    let (top, front) = &frames[0];
    for (camera, f) in [("top", top), ("front", front)] {
        let frame_rate = f.len() as f64 / duration;
        assert!((9.0..=11.0).contains(&frame_rate), "{camera} frame rate {frame_rate:.1} Hz");
    }
    assert_eq!(episodes[0].frames as usize, top.len() + front.len(), "top and front, nothing else");
    assert!(drive.iter().all(|s| s.stage == 0));

    // The recorded actions are what the script commanded, clamped to the action range (a step
    // within one control tick of the change may carry either).
    let (mut before, mut after) = (0, 0);
    for s in drive {
        if s.t_s < 0.98 {
            assert_eq!(s.action, FORWARD_YAW, "t {}", s.t_s);
            before += 1;
        } else if s.t_s > 1.02 {
            assert_eq!(s.action, SWAY_UP_CLAMPED, "t {}", s.t_s);
            after += 1;
        }
    }
    assert!(before > 25 && after > 25, "{before} steps before the change, {after} after");
    // The successful take closed the gripper on the rock.
    assert!(steps[1].iter().all(|s| s.action == CLOSE));

    // The demos commands read a teleop dataset unchanged.
    let list = aquabot().args(["demos", "list", "--dataset"]).arg(&db).output().unwrap();
    let text = String::from_utf8_lossy(&list.stdout);
    assert!(list.status.success() && text.contains("(2 episodes)") && text.contains("teleop:scripted"), "{text}");
}

#[test]
fn the_teleop_command_runs_a_script_file_and_refuses_inputs_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let task = quick_grasping_task(dir.path());
    let db = dir.path().join("cli.db");
    let script = dir.path().join("script.json");
    std::fs::write(
        &script,
        r#"{"takes": [{"actions": [{"t_s": 0, "action": [0.5, 0, 0, 0, 0, 0, 0, 0]}],
                      "end": {"t_s": 1.0, "control": "save"}}]}"#,
    )
    .unwrap();
    let out = aquabot()
        .args(["teleop", "--task"])
        .arg(&task)
        .arg("--out")
        .arg(&db)
        .arg("--input")
        .arg(format!("script:{}", script.display()))
        .args(["--seed", "3", "--pace", "1000"])
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains(&format!("1 saved (episode 1, seed {})", trial_seed(3, 0))), "{stdout}");

    // Bad input is exit code 2, with a message naming the problem.
    for (input, message) in [
        ("keyboard", "needs a terminal"),
        ("joystick", "--input must be gamepad, keyboard or script:FILE"),
        ("script:/nonexistent/script.json", "/nonexistent/script.json"),
    ] {
        let out = aquabot()
            .args(["teleop", "--task"])
            .arg(&task)
            .arg("--out")
            .arg(dir.path().join("refused.db"))
            .args(["--input", input])
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--input {input}: {stderr}");
        assert!(stderr.contains(message), "--input {input}: {stderr}");
    }
    assert!(!dir.path().join("refused.db").exists(), "a refused command writes nothing");
}

/// The embedded simulator's robots, from the factory the workflows use.
fn sim_robots() -> Box<dyn aquabot_robot::RobotFactory> {
    aquabot_backends::for_rig(None, &aquabot_robot::RobotRequest::default()).expect("the simulator's factory")
}

#[test]
fn the_pilot_sees_both_cameras_and_the_status_in_a_window_on_a_virtual_display() {
    let dir = tempfile::tempdir().unwrap();
    let task = quick_grasping_task(dir.path());
    // A display of our own: Xvfb (the README's set-up installs it) on a free number.
    let n = (90..400)
        .find(|n| {
            !std::path::Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
                && !std::path::Path::new(&format!("/tmp/.X{n}-lock")).exists()
        })
        .expect("a free display number");
    let display = format!(":{n}");
    let _xvfb = KillOnDrop(
        std::process::Command::new("Xvfb")
            .args([display.as_str(), "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("Xvfb (Debian's xvfb, installed by the README's commands)"),
    );
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !std::path::Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
        assert!(std::time::Instant::now() < deadline, "Xvfb did not start on {display}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // Six seconds of driving in real time, then save: the window is up all along.
    let script = dir.path().join("script.json");
    std::fs::write(
        &script,
        r#"{"takes": [{"actions": [{"t_s": 0, "action": [0.3, 0, 0, 0, 0, 0.2, 0, 0]}],
                      "end": {"t_s": 6.0, "control": "save"}}]}"#,
    )
    .unwrap();
    let db = dir.path().join("d.db");
    let mut teleop = KillOnDrop(
        aquabot()
            .args(["teleop", "--task"])
            .arg(&task)
            .arg("--out")
            .arg(&db)
            .arg("--input")
            .arg(format!("script:{}", script.display()))
            .args(["--seed", "3", "--pace", "1", "--view", "window"])
            .env("DISPLAY", &display)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // Grab the screen until the window shows the pool (the cameras' cyan water), as a person
    // would see it; wait for that, not for a fixed time.
    let shots = repo().join("target/test-artifacts");
    std::fs::create_dir_all(&shots).unwrap();
    let shot = shots.join("teleop-window.png");
    let _ = std::fs::remove_file(&shot);
    let grab = r#"
import sys
import numpy as np
from PIL import ImageGrab
img = ImageGrab.grab(xdisplay=sys.argv[1])
a = np.asarray(img.convert("RGB")).astype(int)
water = ((a[..., 2] > 120) & (a[..., 1] > 100) & (a[..., 0] < a[..., 2] - 20)).sum()
text = ((a[..., 0] > 200) & (a[..., 1] > 200) & (a[..., 2] > 200)).sum()
if water > 50000 and text > 200:
    img.save(sys.argv[2])
print(water, text)
"#;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let mut last = String::new();
    while !shot.is_file() {
        if let Some(status) = teleop.0.try_wait().unwrap() {
            panic!("teleop ended ({status}) before the window showed the cameras; last grab: {last}");
        }
        assert!(std::time::Instant::now() < deadline, "no window with the cameras on {display}; last grab: {last}");
        let out =
            std::process::Command::new(venv_python()).arg("-c").arg(grab).arg(&display).arg(&shot).output().unwrap();
        last = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let status = teleop.0.wait().unwrap();
    let mut stdout = String::new();
    use std::io::Read;
    teleop.0.stdout.take().unwrap().read_to_string(&mut stdout).unwrap();
    assert!(status.success(), "{stdout}");
    assert!(stdout.contains("1 saved"), "{stdout}");
}
