//! The pool world: the vehicle, a mean-reverting current, objects on the floor, the gripper, and
//! the contacts between them. Stepped at 100 Hz (the control box's rate) with 4 substeps.
//!
//! Contacts are penalty springs with damping: the hull and jaws are boxes in the body frame,
//! objects are chains of spheres (one for a ball, several along a long box or cylinder; a
//! humanoid adds two arms, which are where it is held: see [`SimObject::grips`]). Rushing
//! into an object shoves it across the floor; closing the jaws on it while moving fast knocks it
//! away and the jaws close fully (a missed grasp); closing gently holds it with the jaws stopped at
//! its width. A held object adds its mass to the vehicle and its weight, buoyancy, drag and floor
//! friction to the vehicle's load; too much load and it slips out. Objects press on one another
//! sphere to sphere, and fixed structures ([`Body`]) hold objects up and push the robot off.

use nalgebra::{UnitQuaternion, Vector3, Vector6};

use super::params::{GripperParams, VehicleParams, G, RHO_WATER};
use super::structure::Body;
use super::vehicle::Vehicle;
use aquabot_robot::Fault;
use aquabot_spec::task::{ObjectKind, Scene, Shape, Spawn, Zone};
use aquabot_types::rng::Rng;

pub use aquabot_types::{wrap_angle, TICK_S};
const SUBSTEPS: usize = 4;
/// Penalty contact of the hull with the pool, N/m and N s/m.
const CONTACT_K: f64 = 3000.0;
const CONTACT_C: f64 = 60.0;
/// Contacts of objects are scaled by the object's mass so the explicit integration stays stable
/// for a 30 g bag and a 7 kg humanoid alike: natural frequency 120 rad/s, damping ratio 0.7.
const OBJECT_CONTACT_W: f64 = 120.0;
const OBJECT_CONTACT_ZETA: f64 = 0.7;

/// A physical object in the pool.
#[derive(Clone, Debug)]
pub struct SimObject {
    pub name: String,
    pub category: String,
    pub kind: ObjectKind,
    pub shape: Shape,
    pub size: Vector3<f64>,
    pub mass_kg: f64,
    pub volume_m3: f64,
    pub color: [f32; 3],
    pub friction: f64,
    pub drag_coefficient: f64,
    pub grasp_width_m: f64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub yaw: f64,
    /// Offset of the object's centre from the CG, body frame, while held.
    pub held_offset: Option<Vector3<f64>>,
    /// Collision spheres: (centre in the object frame, radius).
    pub spheres: Vec<(Vector3<f64>, f64)>,
    /// Half height: the centre rests this far above the floor.
    pub half_height: f64,
    /// Parts beyond the main shape (a humanoid's arms), drawn by the renderer; their collision
    /// spheres are in `spheres`.
    pub limbs: Vec<Limb>,
    /// Where the jaws can hold the object. Empty: anywhere the jaws close on its centre, from any
    /// direction (a rock, a toy). A humanoid is held by a forearm, its body far outside the jaws.
    pub grips: Vec<Grip>,
    /// While held: the grip's point between the jaws, body frame. The load acts there (the
    /// object pivots about the grip rather than swinging with the vehicle).
    pub held_grip: Option<Vector3<f64>>,
}

/// A cylinder attached to an object, in the object's frame.
#[derive(Clone, Debug)]
pub struct Limb {
    pub center: Vector3<f64>,
    /// Direction of the cylinder's axis (about z, object frame).
    pub yaw: f64,
    pub half_len: f64,
    pub radius: f64,
}

/// A place to hold an object by: the point that must come between the jaws, the direction the
/// jaws must face (about z, object frame) and the half height of what is held there.
#[derive(Clone, Debug)]
pub struct Grip {
    pub point: Vector3<f64>,
    pub yaw: f64,
    pub half_height: f64,
}

/// The humanoid's proportions, as fractions of its length: where the shoulders are from its
/// centre toward the head, and how long an arm is.
const SHOULDER_FRACTION: f64 = 0.28;
const ARM_FRACTION: f64 = 0.3;
/// The jaws hold a forearm this far short of the hand's end, so the palm clears the hand.
const GRIP_FROM_HAND_M: f64 = 0.025;

/// A humanoid's arms: their limbs, the grips on the forearms, and their collision spheres
/// (centre, radius).
type HumanoidArms = (Vec<Limb>, Vec<Grip>, Vec<(Vector3<f64>, f64)>);

/// A humanoid lying on its back (the body is the object's main shape, along its long horizontal
/// axis) with both arms spread sideways from the shoulders, `arm_width` thick, resting at half
/// the body's height. Each forearm is a grip, faced from the hand toward the body.
fn humanoid_arms(size: &Vector3<f64>, body_radius: f64, arm_width: f64) -> HumanoidArms {
    let along_x = size.x >= size.y;
    let long = size.x.max(size.y);
    let (axis, side) = if along_x { (Vector3::x(), Vector3::y()) } else { (Vector3::y(), -Vector3::x()) };
    let arm_r = 0.5 * arm_width;
    let arm_len = ARM_FRACTION * long;
    let z = Vector3::new(0.0, 0.0, -0.25 * size.z);
    let shoulder = axis * (SHOULDER_FRACTION * long) + z;
    let (mut limbs, mut grips, mut spheres) = (Vec::new(), Vec::new(), Vec::new());
    for s in [1.0_f64, -1.0] {
        let dir: Vector3<f64> = side * s;
        let out_yaw = dir.y.atan2(dir.x);
        limbs.push(Limb {
            center: shoulder + dir * (body_radius + 0.5 * arm_len),
            yaw: out_yaw,
            half_len: 0.5 * arm_len,
            radius: arm_r,
        });
        grips.push(Grip {
            point: shoulder + dir * (body_radius + arm_len - GRIP_FROM_HAND_M),
            yaw: out_yaw + std::f64::consts::PI,
            half_height: arm_r,
        });
        let n = ((arm_len / (2.0 * arm_r)).ceil() as usize).max(2);
        for i in 0..n {
            let t = body_radius + arm_r + (arm_len - 2.0 * arm_r) * i as f64 / (n - 1) as f64;
            spheres.push((shoulder + dir * t, arm_r));
        }
    }
    (limbs, grips, spheres)
}

impl SimObject {
    fn new(spec: &aquabot_spec::task::SceneObject) -> Self {
        let size = Vector3::from(spec.size_m);
        let shape_volume = match spec.shape {
            Shape::Box => size.x * size.y * size.z,
            Shape::Sphere => std::f64::consts::PI / 6.0 * size.x * size.y * size.z,
            Shape::Cylinder => std::f64::consts::PI / 4.0 * size.x * size.y * size.z,
        };
        let volume = spec.volume_m3.unwrap_or(shape_volume);
        // Chain of spheres along the longest horizontal axis.
        let (long, short) = if size.x >= size.y { (size.x, size.y) } else { (size.y, size.x) };
        let radius = 0.5 * short.min(size.z).max(0.5 * short);
        let n = ((long / (2.0 * radius)).ceil() as usize).max(1);
        let mut spheres: Vec<_> = (0..n)
            .map(|i| {
                let f = if n == 1 { 0.0 } else { (i as f64 / (n - 1) as f64 - 0.5) * (long - 2.0 * radius).max(0.0) };
                let c = if size.x >= size.y { Vector3::new(f, 0.0, 0.0) } else { Vector3::new(0.0, f, 0.0) };
                (c, radius)
            })
            .collect();
        let grasp_width_m = spec.grasp_width_m.unwrap_or(short);
        let (limbs, grips) = if spec.kind == ObjectKind::Humanoid {
            let (limbs, grips, arm_spheres) = humanoid_arms(&size, radius, grasp_width_m);
            spheres.extend(arm_spheres);
            (limbs, grips)
        } else {
            (Vec::new(), Vec::new())
        };
        SimObject {
            name: spec.name.clone(),
            category: spec.category_name(),
            kind: spec.kind,
            shape: spec.shape,
            size,
            mass_kg: spec.mass_kg,
            volume_m3: volume,
            color: spec.color_rgb.map(|c| c as f32),
            friction: spec.friction,
            drag_coefficient: spec.drag_coefficient,
            grasp_width_m,
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            yaw: 0.0,
            held_offset: None,
            spheres,
            half_height: 0.5 * size.z,
            limbs,
            grips,
            held_grip: None,
        }
    }

    /// The grips as (point, jaw heading, half height) in the object frame; the centre, faced
    /// any way (heading `None`), for an object without grips.
    pub fn grip_points(&self) -> Vec<(Vector3<f64>, Option<f64>, f64)> {
        if self.grips.is_empty() {
            vec![(Vector3::zeros(), None, self.half_height)]
        } else {
            self.grips.iter().map(|g| (g.point, Some(g.yaw), g.half_height)).collect()
        }
    }

    /// Net weight minus buoyancy, N (positive sinks).
    pub fn net_weight_n(&self) -> f64 {
        (self.mass_kg - RHO_WATER * self.volume_m3) * G
    }

    fn frontal_area(&self) -> f64 {
        let s = &self.size;
        (s.x * s.y).max(s.y * s.z).max(s.x * s.z)
    }

    /// Mass plus the added mass of the displaced water (half of it, as for a sphere).
    fn effective_mass(&self) -> f64 {
        self.mass_kg + 0.5 * RHO_WATER * self.volume_m3
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw)
    }

    /// The object's orientation in the pool frame: while held its yaw is relative to the
    /// vehicle (`vehicle` is the vehicle's attitude).
    pub fn pool_rotation(&self, vehicle: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        match self.held_offset {
            Some(_) => vehicle * self.rotation(),
            None => self.rotation(),
        }
    }

    pub fn resting_on_floor(&self) -> bool {
        self.held_offset.is_none() && self.position.z - self.half_height < 0.005 && self.velocity.norm() < 0.02
    }
}

/// The jaws: opening 0 (closed) .. 1 (open).
#[derive(Clone, Debug)]
pub struct Gripper {
    pub params: GripperParams,
    pub opening: f64,
    /// Measured d opening / dt, 1/s.
    pub rate: f64,
    /// Commanded rate in [-1, 1] (+ opens).
    pub rate_cmd: f64,
    /// Set when a closing stroke missed, until the jaws open again.
    missed: bool,
}

/// An axis-aligned box in the body frame: (centre, half extents).
pub type BodyBox = (Vector3<f64>, Vector3<f64>);

/// The whole simulated world.
#[derive(Clone, Debug)]
pub struct World {
    pub pool_m: Vector3<f64>,
    pub vehicle: Vehicle,
    pub gripper: Gripper,
    pub objects: Vec<SimObject>,
    pub zones: Vec<Zone>,
    pub structures: Vec<Body>,
    pub current: Vector3<f64>,
    current_mean: Vector3<f64>,
    current_sigma: f64,
    current_reversion: f64,
    pub t_s: f64,
    rng: Rng,
    pub fault: Option<Fault>,
}

impl World {
    /// Builds the scene for one episode. Placement is drawn from `seed` alone.
    pub fn new(scene: &Scene, seed: u64, object_in_gripper: Option<&str>) -> Result<World, String> {
        Self::with_params(scene, seed, object_in_gripper, VehicleParams::default(), GripperParams::default())
    }

    pub fn with_params(
        scene: &Scene,
        seed: u64,
        object_in_gripper: Option<&str>,
        vehicle: VehicleParams,
        gripper: GripperParams,
    ) -> Result<World, String> {
        let mut place = Rng::derive(seed, 1);
        let specs: Vec<_> = match scene.spawn {
            Spawn::All => scene.objects.iter().collect(),
            Spawn::OneOf => {
                let i = place.below(scene.objects.len());
                vec![&scene.objects[i]]
            }
        };
        let mut vehicle = Vehicle::new(vehicle);
        let r = &scene.robot_start.region;
        vehicle.position = Vector3::new(
            place.range(r.min[0], r.max[0]),
            place.range(r.min[1], r.max[1]),
            place.range(r.min[2], r.max[2]),
        );
        let yaw = place.range(scene.robot_start.yaw_deg[0], scene.robot_start.yaw_deg[1]).to_radians();
        vehicle.attitude = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let structures: Vec<Body> = scene.structures.iter().map(Body::new).collect();
        let mut objects = Vec::with_capacity(specs.len());
        for spec in specs {
            let mut o = SimObject::new(spec);
            let s = &spec.start;
            let (x, y) = (place.range(s.min[0], s.max[0]), place.range(s.min[1], s.max[1]));
            // At least resting on the floor, or on the top of a structure under it.
            let surface = structures.iter().filter_map(|b| b.top_at(x, y)).fold(0.0, f64::max);
            o.position = Vector3::new(x, y, place.range(s.min[2], s.max[2]).max(surface + o.half_height));
            o.yaw = place.range(spec.yaw_deg[0], spec.yaw_deg[1]).to_radians();
            objects.push(o);
        }
        let mut world = World {
            pool_m: Vector3::from(scene.pool.size_m),
            vehicle,
            gripper: Gripper { params: gripper, opening: 1.0, rate: 0.0, rate_cmd: 0.0, missed: false },
            objects,
            zones: scene.zones.clone(),
            structures,
            current: Vector3::from(scene.current.mean_mps),
            current_mean: Vector3::from(scene.current.mean_mps),
            current_sigma: scene.current.sigma_mps,
            current_reversion: scene.current.reversion_per_s,
            t_s: 0.0,
            rng: Rng::derive(seed, 2),
            fault: None,
        };
        if let Some(name) = object_in_gripper {
            let i = world
                .objects
                .iter()
                .position(|o| o.name == name)
                .ok_or_else(|| format!("object_in_gripper: no object named `{name}` in the scene"))?;
            world.grip(i);
        }
        Ok(world)
    }

    /// Puts object `i` between the jaws and closes them on it.
    fn grip(&mut self, i: usize) {
        let c = Vector3::from(self.gripper.params.center_m);
        let o = &mut self.objects[i];
        // The first grip between the jaws, faced along the jaws (the centre for most objects).
        let (point, heading, _) = o.grip_points()[0];
        o.yaw = -heading.unwrap_or(0.0); // relative to the vehicle while held
        let centre = c - o.rotation() * point;
        o.held_offset = Some(centre);
        o.held_grip = Some(c);
        o.position = self.vehicle.position + self.vehicle.attitude * centre;
        o.velocity = Vector3::zeros();
        self.gripper.opening = (o.grasp_width_m / self.gripper.params.max_gap_m).min(1.0);
        let (m, r) = (o.effective_mass(), c);
        self.vehicle.set_payload(Some((m, r)));
    }

    /// A person hands the robot an object: the one named, else the first not held. It goes
    /// between the jaws and they close on it. Returns its name.
    pub fn hand(&mut self, name: Option<&str>) -> Result<String, String> {
        if let Some(h) = self.held() {
            return Err(format!("the jaws already hold `{}`", self.objects[h].name));
        }
        let names = || self.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", ");
        let i = match name {
            Some(n) => self
                .objects
                .iter()
                .position(|o| o.name == n)
                .ok_or_else(|| format!("no object named `{n}` in the scene (objects: {})", names()))?,
            None if self.objects.is_empty() => return Err("the scene has no object to hand".into()),
            None => 0,
        };
        self.grip(i);
        self.gripper.rate = 0.0;
        Ok(self.objects[i].name.clone())
    }

    pub fn held(&self) -> Option<usize> {
        self.objects.iter().position(|o| o.held_offset.is_some())
    }

    /// Sets the thruster command (already speed-scaled) and the gripper rate.
    pub fn command(&mut self, scaled_motion: &[f64; 6], gripper_rate: f64, thrust_cap: f64) {
        if scaled_motion.iter().any(|x| !x.is_finite()) || !gripper_rate.is_finite() || !thrust_cap.is_finite() {
            self.fault.get_or_insert(Fault::NonFinite("a non-finite command".into()));
            return;
        }
        self.vehicle.command(scaled_motion, thrust_cap);
        self.gripper.rate_cmd = gripper_rate.clamp(-1.0, 1.0);
    }

    /// The hull, jaws and palm as boxes in the body frame (jaws move with the opening).
    pub fn body_boxes(&self) -> [BodyBox; 4] {
        let g = &self.gripper.params;
        let h = &self.vehicle.params.hull_half_m;
        let c = Vector3::from(g.center_m);
        let gap = self.gripper.opening * g.max_gap_m;
        let jaw_half = Vector3::new(g.jaw_half_length_m, 0.5 * g.jaw_thickness_m, g.jaw_half_height_m);
        let off = 0.5 * gap + 0.5 * g.jaw_thickness_m;
        let palm_x = c.x - g.jaw_half_length_m - 0.01;
        [
            (Vector3::zeros(), Vector3::new(h[0], h[1], h[2])),
            (c + Vector3::new(0.0, off, 0.0), jaw_half),
            (c - Vector3::new(0.0, off, 0.0), jaw_half),
            (Vector3::new(palm_x, 0.0, c.z), Vector3::new(0.01, off + 0.5 * g.jaw_thickness_m, g.jaw_half_height_m)),
        ]
    }

    /// The centre between the jaws in the pool frame.
    pub fn jaw_center(&self) -> Vector3<f64> {
        self.vehicle.position + self.vehicle.attitude * Vector3::from(self.gripper.params.center_m)
    }

    /// Advances one control tick (10 ms).
    pub fn tick(&mut self) {
        // The state is checked before stepping (whatever set it) and after.
        self.check_faults();
        if self.fault.is_some() {
            return;
        }
        let dt = TICK_S / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            self.substep(dt);
        }
        // Mean-reverting current: v' = -mu (v - mean) + sigma sqrt(2 mu) w.
        let mu = self.current_reversion;
        let s = self.current_sigma * (2.0 * mu * TICK_S).sqrt();
        for i in 0..3 {
            let n = if i == 2 { 0.2 } else { 1.0 } * self.rng.normal();
            self.current[i] += -mu * (self.current[i] - self.current_mean[i]) * TICK_S + s * n;
        }
        self.t_s += TICK_S;
        self.check_faults();
    }

    fn substep(&mut self, dt: f64) {
        let mut external = Vector6::zeros();
        self.hull_contacts(&mut external);
        self.object_contacts(dt, &mut external);
        self.held_load(&mut external);
        self.vehicle.step(dt, &self.current, &external);
        self.gripper_step(dt);
        // Held objects follow the jaws.
        let (p, q) = (self.vehicle.position, self.vehicle.attitude);
        for i in 0..self.objects.len() {
            if let Some(off) = self.objects[i].held_offset {
                let v = self.vehicle.point_velocity_pool(&off);
                let o = &mut self.objects[i];
                o.position = p + q * off;
                o.velocity = v;
            }
        }
    }

    /// Floor, walls and surface against the hull's corners and the jaw tips.
    fn hull_contacts(&self, external: &mut Vector6<f64>) {
        let h = self.vehicle.params.hull_half_m;
        let g = &self.gripper.params;
        let mut points = [Vector3::zeros(); 10];
        let mut k = 0;
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    points[k] = Vector3::new(sx * h[0], sy * h[1], sz * h[2]);
                    k += 1;
                }
            }
        }
        points[8] = Vector3::from(g.center_m) + Vector3::new(g.jaw_half_length_m, 0.0, -g.jaw_half_height_m);
        points[9] = Vector3::from(g.center_m) + Vector3::new(-g.jaw_half_length_m, 0.0, -g.jaw_half_height_m);
        let (lx, ly, d) = (0.5 * self.pool_m.x, 0.5 * self.pool_m.y, self.pool_m.z);
        for r in points {
            let p = self.vehicle.position + self.vehicle.attitude * r;
            let v = self.vehicle.point_velocity_pool(&r);
            let mut f = Vector3::zeros();
            let mut push = |depth: f64, n: Vector3<f64>| {
                if depth > 0.0 {
                    f += hull_push(depth, &n, &v);
                }
            };
            push(-p.z, Vector3::z());
            push(p.z - d, -Vector3::z());
            push(p.x - lx, -Vector3::x());
            push(-lx - p.x, Vector3::x());
            push(p.y - ly, -Vector3::y());
            push(-ly - p.y, Vector3::y());
            if f != Vector3::zeros() {
                add_wrench(external, &self.vehicle.attitude, &r, &f);
            }
        }
        if self.structures.is_empty() {
            return;
        }
        // Structures: the same points, the hull's face centres (which an edge or a pipe can
        // touch between the corners) and the jaws' front edge, top to bottom (a vehicle pushed
        // against a wall by its jaw tips pitches up until their tops touch).
        let faces = [0, 1, 2].into_iter().flat_map(|k| {
            [1.0, -1.0].map(|s| {
                let mut c = Vector3::zeros();
                c[k] = s * h[k];
                c
            })
        });
        let jaw_front = [0.0, 1.0]
            .map(|up| Vector3::from(g.center_m) + Vector3::new(g.jaw_half_length_m, 0.0, up * g.jaw_half_height_m));
        for r in points.into_iter().chain(faces).chain(jaw_front) {
            let p = self.vehicle.position + self.vehicle.attitude * r;
            let v = self.vehicle.point_velocity_pool(&r);
            let mut f = Vector3::zeros();
            for b in &self.structures {
                if let Some((depth, n)) = b.point_contact(&p, &self.vehicle.position) {
                    f += hull_push(depth, &n, &v);
                }
            }
            if f != Vector3::zeros() {
                add_wrench(external, &self.vehicle.attitude, &r, &f);
            }
        }
    }

    /// Free objects: their own dynamics, and their contacts with the robot (reaction on the hull).
    fn object_contacts(&mut self, dt: f64, external: &mut Vector6<f64>) {
        let boxes = self.body_boxes();
        let (pv, q) = (self.vehicle.position, self.vehicle.attitude);
        let q_inv = q.inverse();
        let (lx, ly, depth) = (0.5 * self.pool_m.x, 0.5 * self.pool_m.y, self.pool_m.z);
        let vehicle_mass = self.vehicle.params.mass_kg;
        let grip_force = self.gripper.params.grip_force_n;
        let pairs = self.pair_forces(external);
        for (i, pair) in pairs.iter().enumerate() {
            if self.objects[i].held_offset.is_some() {
                continue;
            }
            let mut force = Vector3::new(0.0, 0.0, -self.objects[i].net_weight_n()) + pair;
            // Resting on a structure's top (friction there may stop the object, as the floor's).
            let mut supported = false;
            let o = &self.objects[i];
            let m = o.effective_mass();
            let (k_c, c_c) =
                (m * OBJECT_CONTACT_W * OBJECT_CONTACT_W, 2.0 * OBJECT_CONTACT_ZETA * m * OBJECT_CONTACT_W);
            // Against the robot the pair vibrates with their reduced mass: an object heavier than
            // the vehicle (the humanoid) would otherwise make the vehicle's side of the contact
            // too stiff for the step.
            let mu = m * vehicle_mass / (m + vehicle_mass);
            let (k_r, c_r) =
                (mu * OBJECT_CONTACT_W * OBJECT_CONTACT_W, 2.0 * OBJECT_CONTACT_ZETA * mu * OBJECT_CONTACT_W);
            // Quadratic drag, applied implicitly below (stable for light, draggy bags).
            let rel = o.velocity - self.current;
            let drag_per_v = 0.5 * RHO_WATER * o.drag_coefficient * o.frontal_area() * rel.norm() + 0.05 * o.mass_kg;
            let rot = o.rotation();
            for (c_local, radius) in &o.spheres {
                let c = o.position + rot * c_local;
                // Against the robot's boxes.
                let c_body = q_inv * (c - pv);
                for (b, (bc, bh)) in boxes.iter().enumerate() {
                    let d = c_body - bc;
                    let closest = Vector3::new(d.x.clamp(-bh.x, bh.x), d.y.clamp(-bh.y, bh.y), d.z.clamp(-bh.z, bh.z));
                    let sep = d - closest;
                    let dist = sep.norm();
                    if dist < *radius {
                        let n_body = if dist > 1e-9 {
                            sep / dist
                        } else {
                            // Centre inside the box: push out along the shallowest face.
                            let pen = bh - d.abs();
                            let axis = if pen.x < pen.y && pen.x < pen.z {
                                0
                            } else if pen.y < pen.z {
                                1
                            } else {
                                2
                            };
                            let mut n = Vector3::zeros();
                            n[axis] = d[axis].signum();
                            n
                        };
                        let contact_body = bc + closest;
                        let v_robot = self.vehicle.point_velocity_pool(&contact_body);
                        let n = q * n_body;
                        let vn = (o.velocity - v_robot).dot(&n);
                        // Across the jaws (boxes 1 and 2) the contact is the gripper's drive: it
                        // presses with at most the grip force, stalling on what it cannot push
                        // away (a humanoid's arm after a missed grasp) instead of crushing it.
                        let jaw_face = (b == 1 || b == 2) && n_body.y.abs() > 0.7;
                        let cap = if jaw_face { grip_force } else { f64::INFINITY };
                        let fn_ = (k_r * (radius - dist) - c_r * vn).clamp(0.0, cap);
                        let f = n * fn_;
                        force += f;
                        add_wrench(external, &q, &contact_body, &(-f));
                    }
                }
                let (f, on_top) = self.structure_push(o, &c, *radius, (k_c, c_c));
                (force, supported) = (force + f, supported || on_top);
                // Floor and walls.
                let bottom = c.z - radius;
                let mut floor_n = 0.0;
                if bottom < 0.0 {
                    floor_n = (k_c * -bottom - c_c * o.velocity.z).max(0.0);
                    force.z += floor_n;
                }
                for (pen, n) in [
                    (c.x + radius - lx, -Vector3::x()),
                    (-lx - (c.x - radius), Vector3::x()),
                    (c.y + radius - ly, -Vector3::y()),
                    (-ly - (c.y - radius), Vector3::y()),
                    (c.z + radius - depth, -Vector3::z()),
                ] {
                    if pen > 0.0 {
                        force += n * (k_c * pen - c_c * o.velocity.dot(&n)).max(0.0);
                    }
                }
                // Coulomb friction with the floor, applied below as a velocity change.
                if floor_n > 0.0 {
                    let per_sphere = o.friction * floor_n;
                    let o_vel = o.velocity;
                    let vh = Vector3::new(o_vel.x, o_vel.y, 0.0);
                    let speed = vh.norm();
                    if speed > 1e-9 {
                        force -= vh / speed * per_sphere;
                    }
                }
            }
            let current = self.current;
            let o = &mut self.objects[i];
            let old_h = Vector3::new(o.velocity.x, o.velocity.y, 0.0);
            o.velocity += force / m * dt;
            // Implicit drag toward the water's velocity: v = vc + (v* - vc) / (1 + dt k / m).
            o.velocity = current + (o.velocity - current) / (1.0 + dt * drag_per_v / m);
            // Friction may stop an object, never reverse it.
            let new_h = Vector3::new(o.velocity.x, o.velocity.y, 0.0);
            if old_h.dot(&new_h) < 0.0 && (supported || o.position.z - o.half_height < 0.01) {
                o.velocity.x = 0.0;
                o.velocity.y = 0.0;
            }
            o.position += o.velocity * dt;
        }
    }

    /// Structures against one of an object's spheres: pressed out along the surface's normal,
    /// with friction along it (Coulomb, or viscous where that is less, so a resting object stays
    /// put). Returns the force and whether a structure holds the sphere up.
    fn structure_push(
        &self,
        o: &SimObject,
        c: &Vector3<f64>,
        radius: f64,
        (k, damp): (f64, f64),
    ) -> (Vector3<f64>, bool) {
        let (mut force, mut on_top) = (Vector3::zeros(), false);
        for b in &self.structures {
            if let Some((depth, n)) = b.contact(c, radius) {
                let (f, pressed) = object_push(depth, &n, &o.velocity, (k, damp), o.friction.min(b.friction));
                force += f;
                on_top |= n.z > 0.5 && pressed;
            }
        }
        (force, on_top)
    }

    /// Objects pressing on one another, sphere to sphere, with friction (Coulomb, or viscous
    /// where that is less): the force on each object, and, where a held object presses on a
    /// free one, the reaction on the vehicle through the jaws.
    fn pair_forces(&self, external: &mut Vector6<f64>) -> Vec<Vector3<f64>> {
        let n = self.objects.len();
        let mut forces = vec![Vector3::zeros(); n];
        if n < 2 {
            return forces;
        }
        let (pv, q) = (self.vehicle.position, self.vehicle.attitude);
        let spheres: Vec<Vec<(Vector3<f64>, f64)>> = self
            .objects
            .iter()
            .map(|o| {
                let rot = o.pool_rotation(&q);
                o.spheres.iter().map(|(c, r)| (o.position + rot * c, *r)).collect()
            })
            .collect();
        // A held object moves with the vehicle: its side of a contact has both masses.
        let mass = |o: &SimObject| {
            o.effective_mass() + if o.held_offset.is_some() { self.vehicle.params.mass_kg } else { 0.0 }
        };
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (&self.objects[i], &self.objects[j]);
                if a.held_offset.is_some() && b.held_offset.is_some() {
                    continue;
                }
                let (ma, mb) = (mass(a), mass(b));
                let mu = ma * mb / (ma + mb);
                let (k, c) =
                    (mu * OBJECT_CONTACT_W * OBJECT_CONTACT_W, 2.0 * OBJECT_CONTACT_ZETA * mu * OBJECT_CONTACT_W);
                let friction = a.friction.min(b.friction);
                let rel_v = a.velocity - b.velocity;
                for (ca, ra) in &spheres[i] {
                    for (cb, rb) in &spheres[j] {
                        let d = ca - cb;
                        let dist = d.norm();
                        if dist >= ra + rb || dist < 1e-9 {
                            continue;
                        }
                        let normal = d / dist;
                        let (f, _) = object_push(ra + rb - dist, &normal, &rel_v, (k, c), friction);
                        forces[i] += f;
                        forces[j] -= f;
                        let at_body = q.inverse() * (cb + normal * *rb - pv);
                        if a.held_offset.is_some() {
                            add_wrench(external, &q, &at_body, &f);
                        } else if b.held_offset.is_some() {
                            add_wrench(external, &q, &at_body, &(-f));
                        }
                    }
                }
            }
        }
        forces
    }

    /// The load a held object puts on the vehicle, and slipping when it is too much.
    fn held_load(&mut self, external: &mut Vector6<f64>) {
        let Some(i) = self.held() else { return };
        let q = self.vehicle.attitude;
        let o = &self.objects[i];
        let off = o.held_grip.or(o.held_offset).unwrap_or_default();
        let rel = o.velocity - self.current;
        let mut f = Vector3::new(0.0, 0.0, -o.net_weight_n());
        f -= rel * (0.5 * RHO_WATER * o.drag_coefficient * o.frontal_area() * rel.norm());
        // A long object (the humanoid) lies on the floor where it reaches down: the floor carries
        // (up to) its weight, and the jaws feel the friction of dragging it. The object pivots
        // about the grip, so pressing it into the floor does not lift the vehicle.
        let rot = o.pool_rotation(&q);
        let mut floor_n = 0.0;
        let m = o.effective_mass();
        for (c_local, radius) in &o.spheres {
            let c = o.position + rot * c_local;
            let pen = radius - c.z;
            if pen > 0.0 {
                floor_n += m * OBJECT_CONTACT_W * OBJECT_CONTACT_W * pen;
            }
        }
        if floor_n > 0.0 {
            let support = floor_n.min(o.net_weight_n().max(0.0));
            f.z += support;
            let vh = Vector3::new(o.velocity.x, o.velocity.y, 0.0);
            if vh.norm() > 1e-6 {
                f -= vh / vh.norm() * (o.friction * support).min(vh.norm() * 200.0);
            }
        }
        if f.norm() > self.gripper.params.grip_force_n {
            self.release(i);
            return;
        }
        add_wrench(external, &q, &off, &f);
    }

    fn release(&mut self, i: usize) {
        let o = &mut self.objects[i];
        o.held_offset = None;
        o.held_grip = None;
        let (_, _, yaw) = (self.vehicle.attitude * o.rotation()).euler_angles();
        o.yaw = yaw;
        self.vehicle.set_payload(None);
    }

    fn gripper_step(&mut self, dt: f64) {
        let g = self.gripper.params.clone();
        let before = self.gripper.opening;
        let mut opening = (before + self.gripper.rate_cmd / g.stroke_s * dt).clamp(0.0, 1.0);
        if self.gripper.rate_cmd > 0.0 {
            self.gripper.missed = false;
        }
        if let Some(i) = self.held() {
            let hold_at = (self.objects[i].grasp_width_m / g.max_gap_m).min(1.0);
            if opening > hold_at + 0.01 / g.max_gap_m {
                self.release(i);
            } else {
                opening = opening.max(hold_at);
            }
        } else if self.gripper.rate_cmd < 0.0 && !self.gripper.missed {
            // Closing: does an object sit between the jaws where they meet it?
            let gap = opening * g.max_gap_m;
            let q_inv = self.vehicle.attitude.inverse();
            let c = Vector3::from(g.center_m);
            let jaw_v = self.vehicle.point_velocity_pool(&c);
            let turn =
                Vector3::new(self.vehicle.velocity[3], self.vehicle.velocity[4], self.vehicle.velocity[5]).norm();
            let vehicle_yaw = self.vehicle.rpy()[2];
            'objects: for i in 0..self.objects.len() {
                let o = &self.objects[i];
                for (point, heading, half_height) in o.grip_points() {
                    let at = o.position + o.rotation() * point;
                    let rel = q_inv * (at - self.vehicle.position) - c;
                    // A grip with a heading (an arm) lies across the jaws only when they face
                    // along it, within 30 degrees.
                    let facing = heading.is_none_or(|h| wrap_angle(o.yaw + h - vehicle_yaw).abs() < 0.52);
                    let inside = rel.x.abs() < g.jaw_half_length_m + 0.01
                        && rel.z.abs() < g.jaw_half_height_m + half_height
                        && rel.y.abs() < 0.5 * gap.max(o.grasp_width_m)
                        && facing;
                    if !inside || gap > o.grasp_width_m {
                        continue;
                    }
                    // A grasp needs the vehicle to hold station over the object: jaws slow over
                    // the ground, object slow relative to the jaws, vehicle not turning.
                    let slow = jaw_v.norm() < g.max_grasp_speed_mps
                        && (o.velocity - jaw_v).norm() < g.max_grasp_speed_mps
                        && turn < g.max_grasp_turn_radps;
                    if slow {
                        let hold_at = (o.grasp_width_m / g.max_gap_m).min(1.0);
                        let (m, grip) = (o.effective_mass(), rel + c);
                        let centre = q_inv * (o.position - self.vehicle.position);
                        let o = &mut self.objects[i];
                        o.held_offset = Some(centre);
                        o.held_grip = Some(grip);
                        o.yaw -= vehicle_yaw;
                        self.vehicle.set_payload(Some((m, grip)));
                        opening = opening.max(hold_at);
                    } else {
                        // Knocked out of the jaws: shoved sideways, and the jaws close on nothing.
                        let side = if rel.y >= 0.0 { 1.0 } else { -1.0 };
                        let push = self.vehicle.attitude * Vector3::new(0.05, side * 0.25, 0.0);
                        let o = &mut self.objects[i];
                        o.velocity += push + 0.5 * (jaw_v - o.velocity);
                        self.gripper.missed = true;
                    }
                    break 'objects;
                }
            }
        }
        self.gripper.opening = opening;
        self.gripper.rate = (opening - before) / dt;
    }

    fn check_faults(&mut self) {
        let v = &self.vehicle;
        if !v.is_finite() || self.objects.iter().any(|o| !o.position.iter().all(|x| x.is_finite())) {
            self.fault = Some(Fault::NonFinite("NaN or infinite vehicle or object state".into()));
            return;
        }
        let p = v.position;
        let (lx, ly, d) = (0.5 * self.pool_m.x, 0.5 * self.pool_m.y, self.pool_m.z);
        let margin = 0.1;
        if p.x.abs() > lx + margin || p.y.abs() > ly + margin || p.z < -margin {
            self.fault =
                Some(Fault::LeftPool(format!("position ({:.2}, {:.2}, {:.2}) m is outside the pool", p.x, p.y, p.z)));
        } else if p.z > d + margin {
            self.fault = Some(Fault::LeftPool(format!("broke the surface (z = {:.2} m, water depth {d} m)", p.z)));
        }
        if self.fault.is_some() {
            return;
        }
        let lin = Vector3::new(v.velocity[0], v.velocity[1], v.velocity[2]).norm();
        let ang = Vector3::new(v.velocity[3], v.velocity[4], v.velocity[5]).norm();
        if lin > 5.0 || ang > 20.0 {
            self.fault = Some(Fault::Runaway(format!("speed {lin:.2} m/s, turn rate {ang:.2} rad/s")));
        }
    }
}

/// A point of the hull pressed `depth` into a surface with outward normal `n`, moving at `v`:
/// the penalty spring and damper, and friction along the surface.
fn hull_push(depth: f64, n: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let vn = v.dot(n);
    let fn_ = (CONTACT_K * depth - CONTACT_C * vn).max(0.0);
    let vt = v - n * vn;
    n * fn_ - vt * (0.5 * CONTACT_C).min(fn_ / (vt.norm() + 1e-6))
}

/// An object's sphere pressed `depth` into a surface with outward normal `n`, moving at `v`
/// relative to it: the spring and damper `(k, c)`, and friction `mu` along the surface (Coulomb,
/// or viscous where that is less, so a resting object stays put). Also whether it pressed.
fn object_push(depth: f64, n: &Vector3<f64>, v: &Vector3<f64>, (k, c): (f64, f64), mu: f64) -> (Vector3<f64>, bool) {
    let vn = v.dot(n);
    let fn_ = (k * depth - c * vn).max(0.0);
    let vt = v - n * vn;
    (n * fn_ - vt * c.min(mu * fn_ / (vt.norm() + 1e-9)), fn_ > 0.0)
}

/// Adds a force `f_pool` acting at body point `r` to a body-frame wrench.
fn add_wrench(w: &mut Vector6<f64>, q: &UnitQuaternion<f64>, r: &Vector3<f64>, f_pool: &Vector3<f64>) {
    let fb = q.inverse() * f_pool;
    let m = r.cross(&fb);
    for i in 0..3 {
        w[i] += fb[i];
        w[i + 3] += m[i];
    }
}
