//! The operator's input drivers: what the session reads an [`OperatorInput`] from.
//!
//! The gamepad (gilrs, Xbox layout; body frame x forward, y left, z up, so +sway is left, +yaw
//! turns left and +pitch is nose down):
//!
//! | input | action |
//! |---|---|
//! | left stick up / down | surge forward / backward |
//! | left stick left / right | sway left / right |
//! | right stick up / down | heave up / down |
//! | right stick left / right | yaw left / right |
//! | d-pad up / down | pitch nose up / nose down (full scale) |
//! | d-pad left / right | roll left / right (full scale) |
//! | left trigger | gripper open (analog) |
//! | right trigger | gripper close (analog; closes when it exceeds open) |
//! | A / B / Y | save / discard / re-record |
//! | Start or Back | quit |
//!
//! Sticks have a radial dead zone of 0.1 (rescaled so the output still reaches 1), triggers one
//! of 0.05. If the pad disconnects the action falls to zero until a pad is connected again.
//!
//! The keyboard (crossterm, raw mode; a lower-case letter gives half scale, Shift or Caps Lock
//! full scale):
//!
//! | key | action |
//! |---|---|
//! | W / S | surge forward / backward |
//! | A / D | sway left / right |
//! | R / F | heave up / down |
//! | Q / E | yaw left / right |
//! | Up / Down arrow | pitch nose up / nose down |
//! | Left / Right arrow | roll left / right |
//! | O / C | gripper open / close (full scale) |
//! | Enter / Backspace / X | save / discard / re-record |
//! | Esc or Ctrl-C | quit |
//!
//! Most terminals report key presses but not releases, and auto-repeat a held key only after a
//! delay (typically 250 to 600 ms). So a key counts as held for [`KEY_FIRST_HOLD_S`] after its
//! first press (bridging that delay) and for [`KEY_REPEAT_HOLD_S`] after each repeat, in the
//! episode's time. Where the terminal reports releases (the kitty keyboard protocol: kitty, foot,
//! WezTerm, recent Alacritty), a key acts exactly while it is held.
//!
//! The drivers read devices on their own threads; none reads the clock.

use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::Deserialize;

use super::{lock, TeleopError};
use aquabot_robot::action::{self, DIM};

/// How long a key counts as held after its first press, where the terminal reports no release.
pub const KEY_FIRST_HOLD_S: f64 = 0.5;
/// How long a key counts as held after each auto-repeat, where the terminal reports no release.
pub const KEY_REPEAT_HOLD_S: f64 = 0.15;
const STICK_DEADZONE: f64 = 0.1;
const TRIGGER_DEADZONE: f64 = 0.05;
/// Scale of a lower-case motion key (Shift gives full scale).
const KEY_HALF_SCALE: f64 = 0.5;

/// An operator's decision about the take in hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Control {
    Save,
    Discard,
    ReRecord,
    Quit,
}

/// What the operator is doing now: the 8-D action (motion in [-1, 1], gripper open and close in
/// [0, 1]; the engine clamps anything outside) and a control, if one was just pressed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OperatorInput {
    pub action: [f64; DIM],
    pub control: Option<Control>,
}

/// Where the operator's commands come from.
pub trait InputSource: Send {
    /// The input's name in a dataset's `source` (`teleop:<name>`).
    fn name(&self) -> &'static str;
    /// One line for the operator: the device and its mapping.
    fn describe(&self) -> String;
    /// A take starts (before the task's reset): forget held keys and stale presses.
    fn start_take(&mut self) {}
    /// The operator's input now; `t_s` is the time since the first stage of the take started.
    /// Never blocks.
    fn poll(&mut self, t_s: f64) -> OperatorInput;
    /// The episode ended by itself: blocks until the operator presses a control. Returns
    /// [`Control::Quit`] when `interrupt` is set (Ctrl-C) or the device is gone.
    fn wait_for_control(&mut self, interrupt: &AtomicBool) -> Control;
}

// ---------------------------------------------------------------- scripted

/// An action from `t_s` on, until the next one (seconds since the take's first stage started).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedAction {
    pub t_s: f64,
    pub action: [f64; DIM],
}

/// A control pressed at `t_s`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedControl {
    pub t_s: f64,
    pub control: Control,
}

/// One scripted take: actions, then the control that ends it. If the episode ends by itself
/// first, the control is the operator's decision about it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedTake {
    pub actions: Vec<TimedAction>,
    pub end: TimedControl,
}

/// A script file, as [`ScriptedSource::from_json_file`] reads it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScriptFile {
    takes: Vec<ScriptedTake>,
}

/// Plays takes in order, one per episode attempt; when they run out it quits.
#[derive(Clone, Debug)]
pub struct ScriptedSource {
    pending: VecDeque<ScriptedTake>,
    current: Option<ScriptedTake>,
}

impl ScriptedSource {
    pub fn new(takes: Vec<ScriptedTake>) -> Self {
        ScriptedSource { pending: takes.into(), current: None }
    }

    /// Reads a JSON script: `{"takes": [{"actions": [{"t_s": 0, "action": [0.5, 0, 0, 0, 0, 0, 0,
    /// 0]}], "end": {"t_s": 2.0, "control": "save"}}]}` (controls: `save`, `discard`, `re_record`,
    /// `quit`).
    pub fn from_json_file(path: &Path) -> Result<Self, TeleopError> {
        let script_error = |message: String| TeleopError::Script { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| script_error(e.to_string()))?;
        let file: ScriptFile = serde_json::from_str(&text).map_err(|e| script_error(e.to_string()))?;
        Ok(Self::new(file.takes))
    }
}

impl InputSource for ScriptedSource {
    fn name(&self) -> &'static str {
        "scripted"
    }
    fn describe(&self) -> String {
        format!("scripted input: {} takes", self.pending.len() + usize::from(self.current.is_some()))
    }
    fn start_take(&mut self) {
        self.current = self.pending.pop_front();
    }
    fn poll(&mut self, t_s: f64) -> OperatorInput {
        let Some(take) = &self.current else {
            return OperatorInput { control: Some(Control::Quit), ..Default::default() };
        };
        let action = take
            .actions
            .iter()
            .filter(|a| a.t_s <= t_s + 1e-9)
            .max_by(|a, b| a.t_s.total_cmp(&b.t_s))
            .map_or([0.0; DIM], |a| a.action);
        let control = (t_s + 1e-9 >= take.end.t_s).then_some(take.end.control);
        OperatorInput { action, control }
    }
    fn wait_for_control(&mut self, _interrupt: &AtomicBool) -> Control {
        self.current.as_ref().map_or(Control::Quit, |take| take.end.control)
    }
}

// ---------------------------------------------------------------- gamepad

/// The latest reading of the active pad, mapped to the action.
#[derive(Default)]
struct PadState {
    action: [f64; DIM],
}

/// The first gamepad gilrs sees, read on its own thread (gilrs' context stays on the thread
/// that made it) at 100 Hz or faster.
pub struct GamepadSource {
    pad_name: String,
    state: Arc<Mutex<PadState>>,
    controls: mpsc::Receiver<Control>,
    running: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl GamepadSource {
    /// Opens gilrs and picks the first connected pad. An error, never a panic, when gilrs cannot
    /// start here (no udev, no backend) or sees no pad.
    pub fn open() -> Result<Self, TeleopError> {
        let state = Arc::new(Mutex::new(PadState::default()));
        let running = Arc::new(AtomicBool::new(true));
        let (control_tx, controls) = mpsc::channel();
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = {
            let (state, running) = (state.clone(), running.clone());
            std::thread::Builder::new()
                .name("gamepad".into())
                .spawn(move || pad_thread(&state, &running, &control_tx, &ready_tx))
                .map_err(|e| TeleopError::Gamepad(format!("cannot start the gamepad thread: {e}")))?
        };
        let pad_name = match ready_rx.recv() {
            Ok(Ok(name)) => name,
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(TeleopError::Gamepad("the gamepad thread ended while starting".into())),
        };
        Ok(GamepadSource { pad_name, state, controls, running, thread: Some(thread) })
    }
}

impl Drop for GamepadSource {
    fn drop(&mut self) {
        self.running.store(false, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // The thread wakes every 10 ms; a panic inside it has nothing left to report.
            let _ = t.join();
        }
    }
}

impl InputSource for GamepadSource {
    fn name(&self) -> &'static str {
        "gamepad"
    }
    fn describe(&self) -> String {
        format!(
            "gamepad '{}': left stick surge/sway, right stick heave/yaw, d-pad pitch/roll, LT open, RT close; \
             A save, B discard, Y re-record, Start/Back quit",
            self.pad_name
        )
    }
    fn start_take(&mut self) {
        while self.controls.try_recv().is_ok() {}
    }
    fn poll(&mut self, _t_s: f64) -> OperatorInput {
        let action = lock(&self.state).action;
        let control = match self.controls.try_recv() {
            Ok(c) => Some(c),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(Control::Quit),
        };
        OperatorInput { action, control }
    }
    fn wait_for_control(&mut self, interrupt: &AtomicBool) -> Control {
        while !interrupt.load(Ordering::Relaxed) {
            match self.controls.recv_timeout(Duration::from_millis(50)) {
                Ok(c) => return c,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return Control::Quit,
            }
        }
        Control::Quit
    }
}

/// Owns the gilrs context: reports the pad's name (or why there is none), then keeps the action
/// of the active pad in `state` and sends control presses until `running` is cleared.
fn pad_thread(
    state: &Mutex<PadState>,
    running: &AtomicBool,
    controls: &mpsc::Sender<Control>,
    ready: &mpsc::Sender<Result<String, TeleopError>>,
) {
    // A failed send means the opener gave up waiting; nothing is left to tell.
    let mut gilrs = match gilrs::Gilrs::new() {
        Ok(g) => g,
        Err(gilrs::Error::NotImplemented(_)) => {
            let _ = ready.send(Err(TeleopError::NoGamepad("gilrs has no gamepad backend on this platform".into())));
            return;
        }
        Err(e) => {
            let _ = ready.send(Err(TeleopError::NoGamepad(format!("gilrs cannot read gamepads here: {e}"))));
            return;
        }
    };
    let Some((first, pad)) = gilrs.gamepads().next() else {
        let _ = ready.send(Err(TeleopError::NoGamepad("gilrs sees no connected gamepad".into())));
        return;
    };
    let _ = ready.send(Ok(pad.name().to_string()));
    let mut active = Some(first);
    while running.load(Ordering::Relaxed) {
        while let Some(ev) = gilrs.next_event_blocking(Some(Duration::from_millis(10))) {
            match ev.event {
                gilrs::EventType::Disconnected if active == Some(ev.id) => active = None,
                gilrs::EventType::Connected if active.is_none() => active = Some(ev.id),
                gilrs::EventType::ButtonPressed(button, _) if active == Some(ev.id) => {
                    if let Some(c) = pad_control(button) {
                        // The receiver is gone only when the source is being dropped.
                        let _ = controls.send(c);
                    }
                }
                _ => {}
            }
        }
        let action = match active.and_then(|id| gilrs.connected_gamepad(id)) {
            Some(pad) => pad_action(&PadReading::of(&pad)),
            None => [0.0; DIM],
        };
        lock(state).action = action;
    }
}

/// A pad's controls, by the Xbox layout (gilrs names buttons by position: South is A).
fn pad_control(button: gilrs::Button) -> Option<Control> {
    use gilrs::Button;
    match button {
        Button::South => Some(Control::Save),
        Button::East => Some(Control::Discard),
        Button::North => Some(Control::ReRecord),
        Button::Start | Button::Select => Some(Control::Quit),
        _ => None,
    }
}

/// The pad's analog and d-pad state (stick y is positive up in gilrs).
struct PadReading {
    left: (f64, f64),
    right: (f64, f64),
    left_trigger: f64,
    right_trigger: f64,
    dpad_up: bool,
    dpad_down: bool,
    dpad_left: bool,
    dpad_right: bool,
}

impl PadReading {
    fn of(pad: &gilrs::Gamepad<'_>) -> Self {
        use gilrs::{Axis, Button};
        let axis = |a: Axis| f64::from(pad.value(a));
        let trigger = |b: Button| pad.button_data(b).map_or(0.0, |d| f64::from(d.value()));
        PadReading {
            left: (axis(Axis::LeftStickX), axis(Axis::LeftStickY)),
            right: (axis(Axis::RightStickX), axis(Axis::RightStickY)),
            left_trigger: trigger(Button::LeftTrigger2),
            right_trigger: trigger(Button::RightTrigger2),
            dpad_up: pad.is_pressed(Button::DPadUp),
            dpad_down: pad.is_pressed(Button::DPadDown),
            dpad_left: pad.is_pressed(Button::DPadLeft),
            dpad_right: pad.is_pressed(Button::DPadRight),
        }
    }
}

/// The module's gamepad table as code.
fn pad_action(p: &PadReading) -> [f64; DIM] {
    let (lx, ly) = radial_deadzone(p.left, STICK_DEADZONE);
    let (rx, ry) = radial_deadzone(p.right, STICK_DEADZONE);
    let button = |b: bool| if b { 1.0 } else { 0.0 };
    let trigger = |v: f64| if v > TRIGGER_DEADZONE { v.min(1.0) } else { 0.0 };
    let mut a = [0.0; DIM];
    a[action::SURGE] = ly;
    a[action::SWAY] = -lx;
    a[action::HEAVE] = ry;
    a[action::YAW] = -rx;
    a[action::PITCH] = button(p.dpad_down) - button(p.dpad_up);
    a[action::ROLL] = button(p.dpad_right) - button(p.dpad_left);
    a[action::OPEN] = trigger(p.left_trigger);
    a[action::CLOSE] = trigger(p.right_trigger);
    a
}

/// Zero inside `deadzone`, then rescaled so full deflection still gives magnitude 1.
fn radial_deadzone((x, y): (f64, f64), deadzone: f64) -> (f64, f64) {
    let magnitude = x.hypot(y).min(1.0);
    if magnitude <= deadzone {
        return (0.0, 0.0);
    }
    let scale = (magnitude - deadzone) / (1.0 - deadzone) / x.hypot(y);
    (x * scale, y * scale)
}

// ---------------------------------------------------------------- keyboard

/// A motion or gripper key being held: its action component and value.
#[derive(Clone, Copy, Debug)]
struct HeldKey {
    index: usize,
    value: f64,
    /// Episode time it stops counting (infinite where the terminal reports releases).
    until_s: f64,
}

/// The terminal's keyboard in raw mode (restored on drop). Reads stdin, so it needs a terminal.
///
/// Keys pressed during a take's reset are read when driving starts; a save, discard or re-record
/// among them is ignored (most likely it is the auto-repeat of the key that ended the last take,
/// which would otherwise end the new one at once), a quit is not.
pub struct KeyboardSource {
    reports_releases: bool,
    held: Vec<HeldKey>,
    /// No poll yet in this take: queued controls other than quit are dropped.
    fresh_take: bool,
}

impl KeyboardSource {
    /// Puts the terminal in raw mode and, where it supports it, asks for key-release events.
    pub fn open() -> Result<Self, TeleopError> {
        use crossterm::event::{KeyboardEnhancementFlags, PushKeyboardEnhancementFlags};
        crossterm::terminal::enable_raw_mode().map_err(TeleopError::Terminal)?;
        let reports_releases = matches!(crossterm::terminal::supports_keyboard_enhancement(), Ok(true))
            && crossterm::execute!(
                std::io::stdout(),
                PushKeyboardEnhancementFlags(KeyboardEnhancementFlags::REPORT_EVENT_TYPES)
            )
            .is_ok();
        Ok(KeyboardSource { reports_releases, held: Vec::new(), fresh_take: true })
    }

    /// Applies one key event at episode time `t_s`; returns the control it pressed, if any.
    fn key(&mut self, ev: crossterm::event::KeyEvent, t_s: f64) -> Option<Control> {
        use crossterm::event::KeyEventKind;
        if let Some(c) = key_control(&ev) {
            return (ev.kind == KeyEventKind::Press).then_some(c);
        }
        let (index, value) = key_action(&ev)?;
        let same_key = |h: &HeldKey| h.index == index && h.value.signum() == value.signum();
        if ev.kind == KeyEventKind::Release {
            self.held.retain(|h| !same_key(h));
            return None;
        }
        let until_s = match self.held.iter().find(|h| same_key(h)) {
            _ if self.reports_releases => f64::INFINITY,
            Some(h) if h.until_s > t_s => h.until_s.max(t_s + KEY_REPEAT_HOLD_S),
            _ => t_s + KEY_FIRST_HOLD_S,
        };
        self.held.retain(|h| !same_key(h));
        self.held.push(HeldKey { index, value, until_s });
        None
    }
}

impl Drop for KeyboardSource {
    fn drop(&mut self) {
        // Best effort: a terminal that is already gone has nothing to restore.
        if self.reports_releases {
            let _ = crossterm::execute!(std::io::stdout(), crossterm::event::PopKeyboardEnhancementFlags);
        }
        let _ = crossterm::terminal::disable_raw_mode();
    }
}

impl InputSource for KeyboardSource {
    fn name(&self) -> &'static str {
        "keyboard"
    }
    fn describe(&self) -> String {
        format!(
            "keyboard: W/S surge, A/D sway, R/F heave, Q/E yaw, arrows pitch/roll, O open, C close (Shift: full \
             scale); Enter save, Backspace discard, X re-record, Esc quit{}",
            if self.reports_releases { "" } else { " (no key releases here: a key holds briefly after each press)" }
        )
    }
    fn start_take(&mut self) {
        self.held.clear();
        self.fresh_take = true;
    }
    fn poll(&mut self, t_s: f64) -> OperatorInput {
        use crossterm::event::{self, Event};
        let mut control = None;
        loop {
            match event::poll(Duration::ZERO) {
                Ok(false) => break,
                Ok(true) => match event::read() {
                    Ok(Event::Key(k)) => {
                        let pressed = self.key(k, t_s).filter(|c| !self.fresh_take || *c == Control::Quit);
                        control = control.or(pressed);
                    }
                    Ok(_) => {}
                    Err(_) => return OperatorInput { control: Some(Control::Quit), ..Default::default() },
                },
                // The terminal is gone: nobody is driving any more.
                Err(_) => return OperatorInput { control: Some(Control::Quit), ..Default::default() },
            }
        }
        self.fresh_take = false;
        self.held.retain(|h| h.until_s > t_s);
        let mut action = [0.0; DIM];
        for h in &self.held {
            action[h.index] += h.value;
        }
        OperatorInput { action, control }
    }
    fn wait_for_control(&mut self, interrupt: &AtomicBool) -> Control {
        use crossterm::event::{self, Event, KeyEventKind};
        while !interrupt.load(Ordering::Relaxed) {
            match event::poll(Duration::from_millis(50)) {
                Ok(false) => {}
                Ok(true) => match event::read() {
                    Ok(Event::Key(k)) if k.kind == KeyEventKind::Press => {
                        if let Some(c) = key_control(&k) {
                            return c;
                        }
                    }
                    Ok(_) => {}
                    Err(_) => return Control::Quit,
                },
                Err(_) => return Control::Quit,
            }
        }
        Control::Quit
    }
}

/// The keyboard's controls (Ctrl-C quits: raw mode turns it into a key).
fn key_control(ev: &crossterm::event::KeyEvent) -> Option<Control> {
    use crossterm::event::{KeyCode, KeyModifiers};
    match ev.code {
        KeyCode::Enter => Some(Control::Save),
        KeyCode::Backspace => Some(Control::Discard),
        KeyCode::Esc => Some(Control::Quit),
        KeyCode::Char('c' | 'C') if ev.modifiers.contains(KeyModifiers::CONTROL) => Some(Control::Quit),
        KeyCode::Char('x' | 'X') => Some(Control::ReRecord),
        _ => None,
    }
}

/// The module's keyboard table as code: the action component a key drives and its value.
fn key_action(ev: &crossterm::event::KeyEvent) -> Option<(usize, f64)> {
    use crossterm::event::{KeyCode, KeyModifiers};
    let (index, sign, full_scale) = match ev.code {
        KeyCode::Up => (action::PITCH, -1.0, false),
        KeyCode::Down => (action::PITCH, 1.0, false),
        KeyCode::Left => (action::ROLL, -1.0, false),
        KeyCode::Right => (action::ROLL, 1.0, false),
        KeyCode::Char(c) => {
            let (index, sign) = match c.to_ascii_lowercase() {
                'w' => (action::SURGE, 1.0),
                's' => (action::SURGE, -1.0),
                'a' => (action::SWAY, 1.0),
                'd' => (action::SWAY, -1.0),
                'r' => (action::HEAVE, 1.0),
                'f' => (action::HEAVE, -1.0),
                'q' => (action::YAW, 1.0),
                'e' => (action::YAW, -1.0),
                'o' => (action::OPEN, 1.0),
                'c' => (action::CLOSE, 1.0),
                _ => return None,
            };
            (index, sign, c.is_ascii_uppercase())
        }
        _ => return None,
    };
    let full_scale = full_scale || ev.modifiers.contains(KeyModifiers::SHIFT) || index >= action::OPEN;
    Some((index, sign * if full_scale { 1.0 } else { KEY_HALF_SCALE }))
}
