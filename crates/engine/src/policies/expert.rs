//! The scripted, human-like operator: the demonstrator for behaviour cloning and the "human
//! operator" baseline.
//!
//! It drives the way a careful pilot with a gamepad does: stick deflection proportional to the
//! remaining distance, counter-steering against its own speed, capped at a conservative cruise
//! deflection, reacting to what it saw `reaction_delay_s` ago, with a little hand noise. It looks
//! at the scene through ground truth (as a person looks through the cameras). The trial's speed
//! gains multiply its stick output like they multiply a learned policy's, so faster gains make it
//! quicker but, with its reaction delay, prone to overshoot and knock the object away.

use std::collections::VecDeque;

use crate::core::policy::{ActionChunk, Needs, Observation, Policy};
use aquabot_robot::{action, GroundTruth, ObjectTruth};
use aquabot_spec::task::{Scene, Skill, ZoneKind};
use aquabot_types::rng::Rng;
use aquabot_types::wrap_angle as wrap;

/// Stick per metre of remaining distance, and per m/s of the vehicle's own speed.
const KP: f64 = 0.7;
const KD: f64 = 0.3;
/// A horizontal footprint this much longer than wide is grasped across its narrow side.
const ELONGATED: f64 = 1.3;
/// How far past the jaws' centre an object may reach toward the palm before it touches it: the
/// jaws are ~9 cm long and the palm sits just behind them, so a longer object is held with its
/// centre forward of the jaws' centre rather than pushed across the floor by the palm.
const JAW_REACH_M: f64 = 0.04;
/// With the jaw tips on the floor the jaws' centre comes no lower than ~4.5 cm above it, so an
/// object whose centre lies below `FLAT_M` (a flat bag) can never be level with it to within
/// 2.5 cm; it is between the jaws anyway once their centre is below `JAW_FLOOR_M`.
const JAW_FLOOR_M: f64 = 0.05;
const FLAT_M: f64 = 0.022;
/// An object held by a grip with a heading (a humanoid's forearm) is approached along it: first
/// to a point this far out from the grip, facing it, then straight in.
const STAND_OFF_M: f64 = 0.3;
/// A dragged object is pulled this far inside the area's nearest edges (at most to its centre),
/// held this much higher than where it was grasped, so that only its buoyant weight hangs on
/// the jaws and its body does not rub along the floor.
const DRAG_MARGIN_M: f64 = 0.25;
const DRAG_LIFT_M: f64 = 0.04;
/// Leaning into a current, as a pilot does. The vehicle drifts with the water where the stick
/// does not explain its motion (about `STICK_SPEED` m/s per unit of stick at cruise); the pilot
/// sees that drift over a few seconds (`DRIFT_TAU_S`) and holds the stick against it,
/// `LEAN_PER_MPS` of stick per m/s of drift. What that lean misses shows as a standing error
/// at the object: within `TRIM_NEAR_M` of it the pilot adds `TRIM_GAIN` of stick per
/// metre-second of that error (at most `TRIM_LIMIT`). The whole lean is at most `LEAN_MAX` of
/// full stick, past the cruise deflection: that is what a lean is for.
const STICK_SPEED: f64 = 0.5;
const DRIFT_TAU_S: f64 = 2.0;
const LEAN_PER_MPS: f64 = 1.5;
const TRIM_NEAR_M: f64 = 0.15;
const TRIM_GAIN: f64 = 0.6;
const TRIM_LIMIT: f64 = 0.5;
const LEAN_MAX: f64 = 0.8;
/// A drift slower than this goes unnoticed (the pilot's own manoeuvres blur it): no lean.
const DRIFT_NOTICE_MPS: f64 = 0.03;

pub struct ScriptedExpert {
    skill: Skill,
    target: String,
    /// Horizontal footprint (x, y extent in the object's frame) of each scene object whose grasp
    /// width is its narrow side (no explicit `grasp_width_m`, such as a humanoid's arm).
    footprints: Vec<(String, [f64; 2])>,
    area: Option<aquabot_spec::common::Region>,
    cruise: f64,
    delay_s: f64,
    noise: f64,
    control_hz: f64,
    /// What the operator saw at each step, with the horizontal stick (body surge, sway) the
    /// vehicle had been given then: see [`ScriptedExpert::perceived`].
    history: VecDeque<(GroundTruth, [f64; 2])>,
    rng: Rng,
    noise_state: [f64; 6],
    closing: bool,
    reopening: bool,
    /// Which of the object's grips it goes for (the nearest at the start), and whether the jaws
    /// were on its approach line at the last step (hysteresis only: judged afresh each step).
    grip: Option<usize>,
    staged: bool,
    /// The jaws' height when the grasp closed (a drag holds the object a little above it).
    grasp_height: Option<f64>,
    /// The drift the pilot has seen, pool frame (x, y), m/s: see [`STICK_SPEED`].
    drift: [f64; 2],
    /// The stick added against a standing error close to the object, pool frame (x, y).
    trim: [f64; 2],
}

impl ScriptedExpert {
    pub fn new(
        skill: Skill,
        target: Option<String>,
        cruise: f64,
        delay_s: f64,
        noise: f64,
        control_hz: f64,
        scene: &Scene,
    ) -> Self {
        // Without a named target: the scene's object (with `spawn: one_of`, whichever was drawn).
        let target = target.unwrap_or_default();
        let area = scene.zones.iter().find(|z| z.kind == ZoneKind::Area).map(|z| z.region.clone());
        let footprints = scene
            .objects
            .iter()
            .filter(|o| o.grasp_width_m.is_none())
            .map(|o| (o.name.clone(), [o.size_m[0], o.size_m[1]]))
            .collect();
        ScriptedExpert {
            skill,
            target,
            footprints,
            area,
            cruise,
            delay_s,
            noise,
            control_hz,
            history: VecDeque::new(),
            rng: Rng::new(0),
            noise_state: [0.0; 6],
            closing: false,
            reopening: false,
            grip: None,
            staged: false,
            grasp_height: None,
            drift: [0.0; 2],
            trim: [0.0; 2],
        }
    }

    /// What the operator perceives now: the scene as it was `delay_s` ago, and the horizontal
    /// stick the vehicle had been given then (`last_motion`'s surge and sway: what the drift
    /// estimate holds the seen motion against).
    fn perceived(&mut self, now: &GroundTruth, last_motion: &[f64; 6]) -> (GroundTruth, [f64; 2]) {
        self.history.push_back((now.clone(), [last_motion[action::SURGE], last_motion[action::SWAY]]));
        while self.history.len() > 1 && self.history[1].0.t_s <= now.t_s - self.delay_s + 1e-9 {
            self.history.pop_front();
        }
        self.history.front().cloned().expect("just pushed")
    }
}

/// Pool-frame vector to body frame (yaw, pitch, roll).
fn to_body(gt: &GroundTruth, v: [f64; 3]) -> [f64; 3] {
    let [r, p, y] = gt.rpy_rad;
    let q = nalgebra::UnitQuaternion::from_euler_angles(r, p, y);
    let b = q.inverse() * nalgebra::Vector3::from(v);
    [b.x, b.y, b.z]
}

impl ScriptedExpert {
    /// Holding the object: keep the jaws shut and drag it into the area (`skill: drag`), or hold
    /// still.
    fn hold(&mut self, gt: &GroundTruth, obj: &ObjectTruth, a: &mut [f64; action::DIM]) {
        let cruise = self.cruise;
        let clamp = |x: f64| x.clamp(-cruise, cruise);
        let v = gt.velocity_body;
        a[action::CLOSE] = 1.0;
        let grasp_height = *self.grasp_height.get_or_insert(gt.jaw_center_m[2]);
        if let (Skill::Drag, Some(area)) = (self.skill, &self.area) {
            // Pull the object into the area, a margin inside its nearest edges, a little
            // above where it was grasped.
            let target: [f64; 2] = std::array::from_fn(|i| {
                let m = DRAG_MARGIN_M.min(0.5 * (area.max[i] - area.min[i]));
                obj.position_m[i].clamp(area.min[i] + m, area.max[i] - m)
            });
            let e = to_body(gt, [target[0] - obj.position_m[0], target[1] - obj.position_m[1], 0.0]);
            a[action::SURGE] = clamp(1.0 * e[0] - 2.0 * v[0]);
            a[action::SWAY] = clamp(1.0 * e[1] - 2.0 * v[1]);
            a[action::HEAVE] = clamp(KP * (grasp_height + DRAG_LIFT_M - gt.jaw_center_m[2]) - KD * v[2]);
        } else {
            a[action::SURGE] = clamp(-2.5 * v[0]);
            a[action::SWAY] = clamp(-2.5 * v[1]);
            a[action::HEAVE] = clamp(-2.5 * v[2]);
        }
        a[action::YAW] = clamp(-0.5 * v[5]);
    }

    /// Leans into a steady drift (see [`STICK_SPEED`]): the part of the vehicle's horizontal
    /// motion the stick it was given (`given`, body surge and sway after the speed gains) does
    /// not explain, low-pass filtered, and the standing error near the object, turned into a
    /// stick against them (pool frame to body). In still water the drift stays below what a
    /// pilot notices ([`DRIFT_NOTICE_MPS`]) and there is no lean.
    ///
    /// The drift is judged against the stick the vehicle got, not the one this expert would
    /// give: labelling a DAgger episode, another policy drives, and the motion its stick
    /// explains is no drift (judged against its own stick, the expert saw a hesitating driver
    /// as a current and its labels ran to full stick).
    fn lean(&mut self, gt: &GroundTruth, given: [f64; 2], grip_point: [f64; 3], a: &mut [f64; action::DIM]) {
        let e = [grip_point[0] - gt.jaw_center_m[0], grip_point[1] - gt.jaw_center_m[1]];
        let noticed = self.drift[0].hypot(self.drift[1]) > DRIFT_NOTICE_MPS;
        if noticed && (e[0] * e[0] + e[1] * e[1]).sqrt() < TRIM_NEAR_M {
            for (t, e) in self.trim.iter_mut().zip(e) {
                *t = (*t + TRIM_GAIN * e / self.control_hz).clamp(-TRIM_LIMIT, TRIM_LIMIT);
            }
        }
        let yaw = gt.rpy_rad[2];
        let (c, s) = (yaw.cos(), yaw.sin());
        let body_to_pool = |x: f64, y: f64| [c * x - s * y, s * x + c * y];
        let v = body_to_pool(gt.velocity_body[0], gt.velocity_body[1]);
        let dt = 1.0 / self.control_hz;
        let k = dt / (DRIFT_TAU_S + dt);
        let trim = self.trim;
        let lean = |d: f64, i: usize| {
            if noticed {
                (-LEAN_PER_MPS * d + trim[i]).clamp(-LEAN_MAX, LEAN_MAX)
            } else {
                0.0
            }
        };
        let (lx, ly) = (lean(self.drift[0], 0), lean(self.drift[1], 1));
        let t = [c * lx + s * ly, -s * lx + c * ly];
        a[action::SURGE] = (a[action::SURGE] + t[0]).clamp(-1.0, 1.0);
        a[action::SWAY] = (a[action::SWAY] + t[1]).clamp(-1.0, 1.0);
        let stick = body_to_pool(given[0], given[1]);
        for i in 0..2 {
            let unexplained = v[i] - STICK_SPEED * stick[i];
            self.drift[i] += k * (unexplained - self.drift[i]);
        }
    }

    /// Where the jaws should go for `obj` (its grip's stand-off point or the grip itself, or an
    /// elongated object's near end), the bearing to it in the body frame, and the heading error
    /// to square up with, if any.
    fn aim(&mut self, gt: &GroundTruth, obj: &ObjectTruth) -> ([f64; 3], f64, Option<f64>) {
        let to_obj = to_body(gt, [obj.position_m[0] - gt.position_m[0], obj.position_m[1] - gt.position_m[1], 0.0]);
        let mut bearing = wrap(to_obj[1].atan2(to_obj[0]));
        // An elongated object is grasped across its narrow side: its long axis along the jaws,
        // approached from whichever end faces the robot, the jaws' centre short of its middle
        // where it is longer than the jaws.
        let footprint = self.footprints.iter().find(|(n, _)| *n == obj.name).map(|(_, f)| *f);
        let mut grip_point = obj.position_m;
        let mut yaw_error = None;
        if !obj.grips.is_empty() {
            // Held by a grip with a heading: line up in front of it, then drive straight in.
            let jaw = gt.jaw_center_m;
            let dist = |p: [f64; 3]| ((p[0] - jaw[0]).powi(2) + (p[1] - jaw[1]).powi(2)).sqrt();
            let k = *self.grip.get_or_insert_with(|| {
                (0..obj.grips.len())
                    .min_by(|&i, &j| dist(obj.grips[i].position_m).total_cmp(&dist(obj.grips[j].position_m)))
                    .unwrap_or(0)
            });
            let g = &obj.grips[k.min(obj.grips.len() - 1)];
            let heading = g.yaw_rad;
            let yaw_err = wrap(heading - gt.rpy_rad[2]);
            let stand_off = [
                g.position_m[0] - STAND_OFF_M * heading.cos(),
                g.position_m[1] - STAND_OFF_M * heading.sin(),
                g.position_m[2],
            ];
            // On the approach line (judged from where the jaws are, not from how they got
            // there, so that a DAgger label is the same whoever drove): behind the grip along
            // its heading, within a few centimetres of its axis, facing along it; once there, a
            // pilot keeps going in unless the jaws stray well off the line.
            let (dx, dy) = (jaw[0] - g.position_m[0], jaw[1] - g.position_m[1]);
            let along = dx * heading.cos() + dy * heading.sin();
            let across = (-dx * heading.sin() + dy * heading.cos()).abs();
            let slack = if self.staged { 2.0 } else { 1.0 };
            self.staged = along > -(STAND_OFF_M + 0.06)
                && along < 0.03 * slack
                && across < 0.04 * slack
                && yaw_err.abs() < 0.15 * slack;
            grip_point = if self.staged { g.position_m } else { stand_off };
            let to_grip = to_body(gt, [grip_point[0] - gt.position_m[0], grip_point[1] - gt.position_m[1], 0.0]);
            bearing = wrap(to_grip[1].atan2(to_grip[0]));
            yaw_error = Some(yaw_err);
        } else if let Some([sx, sy]) = footprint {
            let (long, short) = (sx.max(sy), sx.min(sy));
            if long > ELONGATED * short {
                let yaw = gt.rpy_rad[2];
                let axis = obj.yaw_rad + if sx >= sy { 0.0 } else { std::f64::consts::FRAC_PI_2 };
                let toward = yaw + bearing;
                let axis = if wrap(axis - toward).abs() <= std::f64::consts::FRAC_PI_2 {
                    axis
                } else {
                    axis + std::f64::consts::PI
                };
                let back = (0.5 * long - JAW_REACH_M).max(0.0);
                grip_point[0] -= back * axis.cos();
                grip_point[1] -= back * axis.sin();
                yaw_error = Some(wrap(axis - yaw));
            }
        }
        (grip_point, bearing, yaw_error)
    }
}

impl Policy for ScriptedExpert {
    fn kind(&self) -> &'static str {
        "scripted_expert"
    }
    fn needs(&self) -> Needs {
        Needs { cameras: Vec::new(), privileged: true }
    }
    fn control_hz(&self) -> f64 {
        self.control_hz
    }
    fn start(&mut self, seed: u64) {
        self.history.clear();
        self.rng = Rng::derive(seed, 0xE4);
        self.noise_state = [0.0; 6];
        self.closing = false;
        self.reopening = false;
        self.grip = None;
        self.staged = false;
        self.grasp_height = None;
        self.drift = [0.0; 2];
        self.trim = [0.0; 2];
    }

    fn act(&mut self, obs: &Observation) -> ActionChunk {
        let mut a = [0.0; action::DIM];
        let Some(now) = obs.privileged else { return vec![a] };
        let (gt, given) = self.perceived(now, &obs.last_motion);
        let opening = obs.proprio.gripper_opening;
        let cruise = self.cruise;
        let clamp = |x: f64| x.clamp(-cruise, cruise);
        let v = gt.velocity_body;
        let found =
            if self.target.is_empty() { gt.objects.first() } else { gt.objects.iter().find(|o| o.name == self.target) };
        let Some(obj) = found.cloned() else { return vec![a] };
        let holding = gt.held.as_deref() == Some(obj.name.as_str());

        if holding {
            self.hold(&gt, &obj, &mut a);
            return vec![a];
        }

        // Missed (closed on nothing): open up and back off before trying again.
        if opening < 0.15 && self.closing {
            self.closing = false;
            self.reopening = true;
        }
        if self.reopening {
            a[action::OPEN] = 1.0;
            a[action::SURGE] = -0.3 * cruise;
            if opening > 0.9 {
                self.reopening = false;
                self.staged = false;
            }
            return vec![a];
        }

        let (grip_point, bearing, yaw_error) = self.aim(&gt, &obj);
        let e = to_body(
            &gt,
            [
                grip_point[0] - gt.jaw_center_m[0],
                grip_point[1] - gt.jaw_center_m[1],
                grip_point[2] - gt.jaw_center_m[2],
            ],
        );
        let far = e[0] > 0.25;
        // Line up first: a careful pilot turns toward the object before driving at it.
        let turn_first = far && bearing.abs() > 0.35;
        let heading_error = match yaw_error {
            Some(y) if !far => y,
            _ => bearing,
        };
        a[action::YAW] = clamp(1.0 * heading_error - 1.2 * v[5]);
        // Stick proportional to the remaining distance, with only a little counter-steering: the
        // stick sets a speed the way a pilot thinks of it, so faster gains move the robot faster.
        a[action::SURGE] = if turn_first { clamp(-v[0]) } else { clamp(KP * e[0] - KD * v[0]) };
        a[action::SWAY] = if far { clamp(-v[1]) } else { clamp(KP * e[1] - KD * v[1]) };
        a[action::HEAVE] = clamp(KP * e[2] - KD * v[2]);
        a[action::PITCH] = clamp(-gt.rpy_rad[1]);
        self.lean(&gt, given, grip_point, &mut a);

        let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        // Vertically: level with the object, or as low as the floor lets the jaws go with the
        // object still between them.
        let level =
            e[2].abs() < 0.025 || (obj.position_m[2] < FLAT_M && e[2] > -0.04 && gt.jaw_center_m[2] < JAW_FLOOR_M);
        let square = yaw_error.is_none_or(|y| y.abs() < 0.15);
        let aligned =
            e[0].abs() < 0.02 && e[1].abs() < 0.015 && level && square && (self.staged || obj.grips.is_empty());
        // A pilot who sees the object slide out of line while the jaws are still wide re-opens.
        if self.closing && opening > 0.7 && (e[1].abs() > 0.03 || e[0].abs() > 0.04) {
            self.closing = false;
        }
        if self.closing || (aligned && speed < 0.05) {
            self.closing = true;
            a[action::CLOSE] = 1.0;
        } else {
            a[action::OPEN] = 1.0;
        }
        // Hand noise, low-pass filtered like a thumb on a stick.
        for (ai, n) in a.iter_mut().zip(self.noise_state.iter_mut()) {
            *n = 0.7 * *n + 0.3 * self.noise * self.rng.normal();
            *ai += *n;
        }
        vec![a]
    }
}
