//! `aquabot teleop`: a person drives the simulator in real time and records demonstrations.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use aquabot_engine::clock::RobotClock;
use aquabot_engine::episode::Outcome;
use aquabot_engine::teleop::{
    teleop_session, DriveStatus, GamepadSource, InputSource, KeyboardSource, Operator, ScriptedSource, TeleopEvent,
};
use aquabot_perception::pilot::PilotWindow;
use aquabot_store::demos::DemoStore;

pub struct TeleopArgs {
    pub task: PathBuf,
    pub out: PathBuf,
    pub seed: u64,
    /// `gamepad`, `keyboard` or `script:FILE`; `None` picks a pad if there is one, else the keyboard.
    pub input: Option<String>,
    pub pace: f64,
    /// The rig whose robot is driven (default: the embedded simulator).
    pub rig: Option<PathBuf>,
    /// `auto`, `window` or `none` (the pilot's screen).
    pub view: String,
}

pub fn teleop(args: TeleopArgs) -> CliResult {
    let loaded = aquabot_spec::load_task(&args.task).map_err(|e| CliError::BadInput(e.to_string()))?;
    if !(args.pace.is_finite() && args.pace > 0.0) {
        return Err(CliError::bad(format!("--pace must be a positive number, got {}", args.pace)));
    }
    let robots = super::rig_robots(args.rig.as_deref(), &loaded, aquabot_spec::OnRig::Teleop)?;
    let time_base = robots.time_base();
    let rt = crate::cli::runtime_or_fail()?;
    // Opened last: the keyboard puts the terminal in raw mode until the source is dropped.
    let source = open_source(args.input.as_deref()).map_err(CliError::bad)?;
    // `auto`: a window where one opens (there is a display), else the status line alone.
    let window = match args.view.as_str() {
        "window" => Some(PilotWindow::open("aquabot teleop").map_err(CliError::bad)?),
        "auto" => PilotWindow::open("aquabot teleop").ok(),
        _ => None,
    };
    let line = StatusLine::new(window);
    line.event(&format!("{}: {}", loaded.spec.name, source.describe()));
    let stop = Arc::new(AtomicBool::new(false));
    let pace = args.pace;
    let result = rt.block_on(async {
        let store = DemoStore::open(&args.out, true).await?;
        {
            // In keyboard mode raw mode turns Ctrl-C into a key (quit); otherwise it is a signal.
            let stop = stop.clone();
            tokio::spawn(async move {
                if tokio::signal::ctrl_c().await.is_ok() {
                    stop.store(true, Ordering::Relaxed);
                }
            });
        }
        let mut robot = robots.build()?;
        let monitor = {
            let line = line.clone();
            Box::new(move |e: &TeleopEvent<'_>| line.show(e))
        };
        let operator = Operator { source, monitor, seed: args.seed, stop };
        // The simulator paced to real time; a vehicle on the wall clock.
        let clock = || RobotClock::for_robots(time_base, Some(pace));
        let r = teleop_session(&loaded, robot.as_mut(), clock, &store, operator).await;
        line.clear();
        store.close().await;
        anyhow::Ok(r?)
    });
    match result {
        Ok(r) => {
            let ids: Vec<String> =
                r.saved.iter().map(|s| format!("episode {}, seed {}", s.episode_id, s.seed)).collect();
            println!(
                "{}: {} saved{}, {} discarded, {} re-recorded{}{}",
                args.out.display(),
                r.saved.len(),
                if ids.is_empty() { String::new() } else { format!(" ({})", ids.join("; ")) },
                r.discarded,
                r.re_recorded,
                if r.reset_failures > 0 { format!(", {} failed resets", r.reset_failures) } else { String::new() },
                if r.interrupted { " (interrupted)" } else { "" }
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

/// The chosen input source, or why there is none (bad input: exit code 2).
fn open_source(input: Option<&str>) -> Result<Box<dyn InputSource>, String> {
    let keyboard = || -> Result<Box<dyn InputSource>, String> {
        if !std::io::stdin().is_terminal() {
            return Err("the keyboard input needs a terminal on stdin".into());
        }
        Ok(Box::new(KeyboardSource::open().map_err(|e| e.to_string())?))
    };
    match input {
        None => match GamepadSource::open() {
            Ok(pad) => Ok(Box::new(pad)),
            Err(pad_error) => keyboard().map_err(|kb_error| {
                format!(
                    "no input to drive with: {pad_error}, and {kb_error}; plug in a gamepad, run in a terminal, \
                     or pass --input script:FILE"
                )
            }),
        },
        Some("gamepad") => Ok(Box::new(GamepadSource::open().map_err(|e| e.to_string())?)),
        Some("keyboard") => keyboard(),
        Some(other) => match other.strip_prefix("script:") {
            Some(file) => Ok(Box::new(ScriptedSource::from_json_file(file.as_ref()).map_err(|e| e.to_string())?)),
            None => Err(format!("--input must be gamepad, keyboard or script:FILE, got `{other}`")),
        },
    }
}

/// One status line on stderr, redrawn in place at most 10 times a second while driving; events
/// print above it. Where stderr is no terminal only the events are printed.
/// With a pilot's window, the cameras and the same status are drawn there too.
#[derive(Clone)]
struct StatusLine {
    live: bool,
    last_drawn_s: Arc<std::sync::Mutex<Option<f64>>>,
    window: Option<Arc<std::sync::Mutex<Pilot>>>,
}

/// The pilot's window and what it shows under the pictures.
struct Pilot {
    window: PilotWindow,
    last_event: String,
    last_drawn_s: Option<f64>,
}

impl StatusLine {
    fn new(window: Option<PilotWindow>) -> Self {
        StatusLine {
            live: std::io::stderr().is_terminal(),
            last_drawn_s: Default::default(),
            window: window.map(|window| {
                Arc::new(std::sync::Mutex::new(Pilot { window, last_event: String::new(), last_drawn_s: None }))
            }),
        }
    }

    fn show(&self, e: &TeleopEvent<'_>) {
        let message = match e {
            TeleopEvent::Frames(frames) => {
                if let Some(p) = &self.window {
                    p.lock().unwrap_or_else(std::sync::PoisonError::into_inner).window.update(frames);
                }
                return;
            }
            TeleopEvent::Driving(s) => {
                self.draw_window(s);
                return self.driving(s);
            }
            TeleopEvent::Ended { seed, outcome, reason } => format!(
                "seed {seed}: the episode ended ({}{}): save, discard, re-record or quit?",
                match outcome {
                    Outcome::Success => "the task succeeded",
                    Outcome::Failure => "failed",
                    Outcome::Fault => "fault",
                    Outcome::ResetFailed => "reset failed",
                    Outcome::Interrupted => "interrupted",
                },
                reason.map_or(String::new(), |r| format!(": {r}"))
            ),
            TeleopEvent::ResetFailed { seed, reason } => format!("seed {seed}: {reason}; next seed"),
            TeleopEvent::Saved { seed, episode_id, success, steps, frames } => format!(
                "seed {seed}: saved as episode {episode_id} ({steps} steps, {frames} frames, task success: {success})"
            ),
            TeleopEvent::Discarded { seed } => format!("seed {seed}: discarded"),
            TeleopEvent::ReRecording { seed } => format!("seed {seed}: re-recording"),
        };
        if let Some(p) = &self.window {
            p.lock().unwrap_or_else(std::sync::PoisonError::into_inner).last_event = message.clone();
        }
        self.event(&message);
    }

    /// Redraws the pilot's window at most 20 times a second of robot time.
    fn draw_window(&self, s: &DriveStatus<'_>) {
        let Some(p) = &self.window else { return };
        let mut p = p.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if p.last_drawn_s.is_some_and(|t| s.t_s >= t && s.t_s - t < 0.05) {
            return;
        }
        p.last_drawn_s = Some(s.t_s);
        let action: Vec<String> = s.action.iter().map(|x| format!("{x:+.1}")).collect();
        let q = s.position_m;
        let mut lines = vec![
            format!("seed {} take {} | t {:5.1} s | {} | saved {}", s.seed, s.attempt, s.t_s, s.stage, s.saved),
            format!("gripper {:.2} | pos {:+.2} {:+.2} {:+.2} m", s.gripper_opening, q[0], q[1], q[2]),
            format!("action {}", action.join(" ")),
        ];
        if !p.last_event.is_empty() {
            lines.push(p.last_event.clone());
        }
        // The window is best effort too: the robot goes on being driven if drawing fails.
        let _ = p.window.draw(&lines);
    }

    fn driving(&self, s: &DriveStatus<'_>) {
        if !self.live {
            return;
        }
        let mut last = self.last_drawn_s.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if last.is_some_and(|t| s.t_s >= t && s.t_s - t < 0.1) {
            return;
        }
        *last = Some(s.t_s);
        let action: Vec<String> = s.action.iter().map(|x| format!("{x:+.1}")).collect();
        let p = s.position_m;
        let line = format!(
            "seed {} take {} | t {:5.1} s | {} | gripper {:.2} | pos {:+.2} {:+.2} {:+.2} | action {} | saved {}",
            s.seed,
            s.attempt,
            s.t_s,
            s.stage,
            s.gripper_opening,
            p[0],
            p[1],
            p[2],
            action.join(" "),
            s.saved
        );
        let width = crossterm::terminal::size().map_or(120, |(w, _)| w as usize).saturating_sub(1);
        let line: String = line.chars().take(width).collect();
        // The status line is best effort: a closed stderr must not stop the robot being driven.
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r\x1b[2K{line}");
        let _ = err.flush();
    }

    /// Removes the status line (before the command's last words).
    fn clear(&self) {
        if self.live {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K");
            let _ = err.flush();
        }
    }

    /// A line above the status line (`\r\n`: the terminal may be in raw mode).
    fn event(&self, message: &str) {
        let mut err = std::io::stderr().lock();
        let _ = if self.live { write!(err, "\r\x1b[2K{message}\r\n") } else { writeln!(err, "{message}") };
        let _ = err.flush();
        if let Ok(mut last) = self.last_drawn_s.lock() {
            *last = None;
        }
    }
}
