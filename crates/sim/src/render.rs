//! Camera rendering by ray casting against analytic primitives: the pool's floor, walls and
//! surface, objects (boxes, spheres, cylinders), structures, bins, the hull and the gripper's jaws.
//!
//! Underwater image formation (as in OceanSim), per channel:
//! `I = J exp(-b d) + B_inf (1 - exp(-b d))`, with `d` the distance to the camera, `b` the
//! attenuation (red fades first) and `B_inf` the blue-green veiling light; then sensor noise.
//! Built for speed: ray directions are precomputed per camera, primitives are collected into a
//! reused buffer, and nothing is allocated per frame once the buffers exist.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::world::World;
use aquabot_spec::task::{Shape, ZoneKind};

/// Intrinsics and pose of one camera (OpenCV convention: x right, y down, z forward).
#[derive(Clone, Debug)]
pub struct CameraModel {
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Unit ray directions in the camera frame, one per pixel, row-major.
    rays: Vec<Vector3<f32>>,
}

impl CameraModel {
    /// A pinhole camera with square pixels and the given horizontal field of view.
    pub fn new(width: usize, height: usize, hfov_deg: f64) -> Self {
        let fx = 0.5 * width as f64 / (0.5 * hfov_deg.to_radians()).tan();
        let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
        let mut rays = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let d = Vector3::new((u as f64 + 0.5 - cx) / fx, (v as f64 + 0.5 - cy) / fx, 1.0).normalize();
                rays.push(d.cast::<f32>());
            }
        }
        CameraModel { width, height, fx, fy: fx, cx, cy, rays }
    }

    /// The 3x3 camera matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// K in OpenCV's pixel convention, where pixel (u, v) covers [u - 0.5, u + 0.5): the ray of
    /// pixel u passes through u + 0.5 here, so the principal point is half a pixel less than
    /// (`cx`, `cy`). This is the calibration a perfect `calibrateCamera` run would return.
    pub fn k_opencv(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx - 0.5, 0.0, self.fy, self.cy - 0.5, 0.0, 0.0, 1.0)
    }
}

/// world_from_cam rotation looking along `forward` with world z up (columns: right, down, forward).
pub fn look_rotation(forward: Vector3<f64>, up: Vector3<f64>) -> Matrix3<f64> {
    let f = forward.normalize();
    let right = f.cross(&up).normalize();
    let down = f.cross(&right);
    Matrix3::from_columns(&[right, down, f])
}

#[derive(Clone, Copy, Debug)]
enum Prim {
    Sphere {
        c: Vector3<f32>,
        r2: f32,
        color: [f32; 3],
    },
    /// An oriented box: `rot` is local_from_world.
    Box {
        c: Vector3<f32>,
        rot: Matrix3<f32>,
        half: Vector3<f32>,
        color: [f32; 3],
    },
    /// The hull's marker: a thin box whose top face (local +z) carries [`HULL_MARKER_CELLS`],
    /// row 0 toward local +x and column 0 toward local +y; its other faces are black.
    Marker {
        c: Vector3<f32>,
        rot: Matrix3<f32>,
        half: Vector3<f32>,
    },
    /// A cylinder along its local x axis.
    Cylinder {
        c: Vector3<f32>,
        rot: Matrix3<f32>,
        half_len: f32,
        r: f32,
        color: [f32; 3],
    },
}

/// Water and sensor settings.
#[derive(Clone, Debug)]
pub struct Water {
    pub attenuation_per_m: [f32; 3],
    pub veiling: [f32; 3],
    pub noise_std: f32,
}

impl Default for Water {
    fn default() -> Self {
        Water { attenuation_per_m: [0.30, 0.07, 0.05], veiling: [0.08, 0.32, 0.42], noise_std: 1.5 / 255.0 }
    }
}

/// Renders frames of a [`World`]; holds the reusable primitive buffer and lookup tables.
#[derive(Clone, Debug)]
pub struct Renderer {
    prims: Vec<Prim>,
    /// Per primitive, for the current eye: (eye - centre, |eye - centre|^2 - r^2) of a bounding
    /// sphere, so most rays are rejected with one dot product.
    bounds: Vec<(Vector3<f32>, f32)>,
    water: Water,
    /// exp(-attenuation * d) per channel, for d in steps of `ATT_STEP_M`.
    att_lut: Vec<[f32; 3]>,
    /// sqrt gamma to 8 bits, for values in steps of 1/GAMMA_STEPS.
    gamma_lut: Vec<u8>,
}

pub use aquabot_types::marker::{HULL_MARKER_CELLS, HULL_MARKER_ID, HULL_MARKER_SIDE_M, HULL_MARKER_THICKNESS_M};
const MARKER_BLACK: [f32; 3] = [0.04, 0.04, 0.04];
const MARKER_WHITE: [f32; 3] = [0.95, 0.95, 0.95];

const ATT_STEP_M: f32 = 0.004;
const ATT_MAX_M: f32 = 12.0;
const GAMMA_STEPS: usize = 4096;

impl Default for Renderer {
    fn default() -> Self {
        Self::with_water(Water::default())
    }
}

const NONE: (f32, [f32; 3], Vector3<f32>) = (f32::INFINITY, [0.0; 3], Vector3::new(0.0, 0.0, 0.0));

impl Renderer {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with_water(water: Water) -> Self {
        let n = (ATT_MAX_M / ATT_STEP_M) as usize + 1;
        let att_lut = (0..n)
            .map(|i| {
                let d = i as f32 * ATT_STEP_M;
                std::array::from_fn(|ch| (-water.attenuation_per_m[ch] * d).exp())
            })
            .collect();
        let gamma_lut =
            (0..=GAMMA_STEPS).map(|i| ((i as f32 / GAMMA_STEPS as f32).sqrt() * 255.0 + 0.5) as u8).collect();
        Renderer { prims: Vec::with_capacity(64), bounds: Vec::with_capacity(64), water, att_lut, gamma_lut }
    }

    pub fn water(&self) -> &Water {
        &self.water
    }

    fn bound(prim: &Prim, e: &Vector3<f32>) -> (Vector3<f32>, f32) {
        let (c, r2) = match prim {
            Prim::Sphere { c, r2, .. } => (*c, *r2),
            Prim::Box { c, half, .. } | Prim::Marker { c, half, .. } => (*c, half.norm_squared()),
            Prim::Cylinder { c, half_len, r, .. } => (*c, half_len * half_len + r * r),
        };
        let oc = e - c;
        (oc, oc.norm_squared() - r2)
    }

    fn collect(&mut self, world: &World, with_hull: bool) {
        self.prims.clear();
        let q = world.vehicle.attitude;
        let p = world.vehicle.position;
        for o in &world.objects {
            let rot = o.pool_rotation(&q);
            let local_from_world = rot.inverse().to_rotation_matrix().into_inner().cast::<f32>();
            let c = o.position.cast::<f32>();
            self.prims.push(match o.shape {
                Shape::Sphere => Prim::Sphere { c, r2: (0.5 * o.size.x as f32).powi(2), color: o.color },
                Shape::Box => {
                    Prim::Box { c, rot: local_from_world, half: (0.5 * o.size).cast::<f32>(), color: o.color }
                }
                Shape::Cylinder => Prim::Cylinder {
                    c,
                    rot: local_from_world,
                    half_len: 0.5 * o.size.x as f32,
                    r: 0.25 * (o.size.y + o.size.z) as f32,
                    color: o.color,
                },
            });
            for l in &o.limbs {
                let limb_rot = rot * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), l.yaw);
                self.prims.push(Prim::Cylinder {
                    c: (o.position + rot * l.center).cast::<f32>(),
                    rot: limb_rot.inverse().to_rotation_matrix().into_inner().cast::<f32>(),
                    half_len: l.half_len as f32,
                    r: l.radius as f32,
                    color: o.color,
                });
            }
        }
        for b in &world.structures {
            let rot = b.rotation.inverse().to_rotation_matrix().into_inner().cast::<f32>();
            let c = b.center.cast::<f32>();
            self.prims.push(match b.shape {
                Shape::Cylinder => {
                    Prim::Cylinder { c, rot, half_len: b.half.x as f32, r: b.half.y as f32, color: b.color }
                }
                _ => Prim::Box { c, rot, half: b.half.cast::<f32>(), color: b.color },
            });
        }
        for z in &world.zones {
            if z.kind != ZoneKind::Bin {
                continue;
            }
            // An open bin: four thin walls.
            let (mn, mx) = (Vector3::from(z.region.min), Vector3::from(z.region.max));
            let h = 0.5 * (mx.z - mn.z).max(0.05);
            let t = 0.01;
            let color = bin_color(z.category.as_deref());
            let walls = [
                (Vector3::new(0.5 * (mn.x + mx.x), mn.y, mn.z + h), Vector3::new(0.5 * (mx.x - mn.x), t, h)),
                (Vector3::new(0.5 * (mn.x + mx.x), mx.y, mn.z + h), Vector3::new(0.5 * (mx.x - mn.x), t, h)),
                (Vector3::new(mn.x, 0.5 * (mn.y + mx.y), mn.z + h), Vector3::new(t, 0.5 * (mx.y - mn.y), h)),
                (Vector3::new(mx.x, 0.5 * (mn.y + mx.y), mn.z + h), Vector3::new(t, 0.5 * (mx.y - mn.y), h)),
            ];
            for (c, half) in walls {
                self.prims.push(Prim::Box { c: c.cast(), rot: Matrix3::identity(), half: half.cast(), color });
            }
        }
        let local_from_world = q.inverse().to_rotation_matrix().into_inner().cast::<f32>();
        for (i, (bc, bh)) in world.body_boxes().iter().enumerate() {
            if i == 0 && !with_hull {
                continue;
            }
            let color = if i == 0 { [0.85, 0.85, 0.88] } else { [0.12, 0.12, 0.14] };
            let c = (p + q * bc).cast::<f32>();
            self.prims.push(Prim::Box { c, rot: local_from_world, half: bh.cast(), color });
        }
        if with_hull {
            // The ArUco marker on the hull's top, for the pool cameras (the onboard cameras never
            // render the hull, so their images do not change with it).
            let h = world.vehicle.params.hull_half_m;
            let c = (p + q * Vector3::new(0.0, 0.0, h[2] + HULL_MARKER_THICKNESS_M)).cast::<f32>();
            let s = 0.5 * HULL_MARKER_SIDE_M as f32;
            let half = Vector3::new(s, s, HULL_MARKER_THICKNESS_M as f32);
            self.prims.push(Prim::Marker { c, rot: local_from_world, half });
        }
    }

    /// Renders `world` from a camera at `eye` with orientation `world_from_cam` into `rgb`
    /// (`width * height * 3` bytes). `noise_seed` makes the sensor noise repeatable.
    #[allow(clippy::too_many_arguments)]
    pub fn render(
        &mut self,
        world: &World,
        cam: &CameraModel,
        eye: Vector3<f64>,
        world_from_cam: &Matrix3<f64>,
        with_hull: bool,
        noise_seed: u64,
        rgb: &mut [u8],
    ) {
        self.collect(world, with_hull);
        let rot = world_from_cam.cast::<f32>();
        let e = eye.cast::<f32>();
        self.bounds.clear();
        for prim in &self.prims {
            self.bounds.push(Self::bound(prim, &e));
        }
        let pool = world.pool_m.cast::<f32>();
        let (lx, ly, d) = (0.5 * pool.x, 0.5 * pool.y, pool.z);
        let light = Vector3::new(0.25f32, 0.15, 1.0).normalize();
        let w = &self.water;
        for (i, ray_cam) in cam.rays.iter().enumerate() {
            let dir = rot * ray_cam;
            // The pool's inside: the nearest wall, floor or surface the ray leaves through.
            let mut best = NONE;
            let inv = Vector3::new(1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z);
            let tx = if dir.x > 0.0 { (lx - e.x) * inv.x } else { (-lx - e.x) * inv.x };
            let ty = if dir.y > 0.0 { (ly - e.y) * inv.y } else { (-ly - e.y) * inv.y };
            let tz = if dir.z > 0.0 { (d - e.z) * inv.z } else { -e.z * inv.z };
            let t_pool = tx.min(ty).min(tz).max(0.0);
            let hit = e + dir * t_pool;
            let (color, normal) = if tz <= tx && tz <= ty {
                if dir.z > 0.0 {
                    ([0.75, 0.92, 1.0], Vector3::new(0.0, 0.0, -1.0))
                } else {
                    (floor_color(world, hit.x, hit.y), Vector3::new(0.0, 0.0, 1.0))
                }
            } else {
                let n = if tx < ty {
                    Vector3::new(-dir.x.signum(), 0.0, 0.0)
                } else {
                    Vector3::new(0.0, -dir.y.signum(), 0.0)
                };
                (wall_color(hit, tx < ty), n)
            };
            best = (t_pool, color, normal).min_by_t(best);
            for (prim, (oc, cc)) in self.prims.iter().zip(&self.bounds) {
                // Bounding sphere: no real root, or both roots behind the eye.
                let b = oc.dot(&dir);
                if *cc > 0.0 && (b > 0.0 || b * b < *cc) {
                    continue;
                }
                if let Some(h) = intersect(prim, &e, &dir) {
                    if h.0 < best.0 {
                        best = h;
                    }
                }
            }
            let (t, c, n) = best;
            let shade = 0.45 + 0.55 * n.dot(&light).max(0.0);
            let noise = w.noise_std * hash_noise(noise_seed, i as u64);
            let att = self.att_lut[((t / ATT_STEP_M) as usize).min(self.att_lut.len() - 1)];
            for ch in 0..3 {
                let v = c[ch] * shade * att[ch] + w.veiling[ch] * (1.0 - att[ch]) + noise;
                rgb[3 * i + ch] = self.gamma_lut[(v.clamp(0.0, 1.0) * GAMMA_STEPS as f32) as usize];
            }
        }
    }
}

trait MinByT {
    fn min_by_t(self, other: Self) -> Self;
}
impl MinByT for (f32, [f32; 3], Vector3<f32>) {
    fn min_by_t(self, other: Self) -> Self {
        if self.0 <= other.0 {
            self
        } else {
            other
        }
    }
}

fn bin_color(category: Option<&str>) -> [f32; 3] {
    match category {
        Some("toy") => [0.9, 0.75, 0.2],
        Some("rock") => [0.45, 0.45, 0.5],
        Some("plastic_bag") => [0.3, 0.6, 0.9],
        _ => [0.7, 0.7, 0.7],
    }
}

fn floor_color(world: &World, x: f32, y: f32) -> [f32; 3] {
    for z in &world.zones {
        if z.kind == ZoneKind::Area {
            let (mn, mx) = (z.region.min, z.region.max);
            if (x as f64) >= mn[0] && (x as f64) <= mx[0] && (y as f64) >= mn[1] && (y as f64) <= mx[1] {
                return [0.85, 0.35, 0.3];
            }
        }
    }
    // Tiles with grout lines every 0.25 m: texture for the policy to see motion against.
    let fx = (x * 4.0).rem_euclid(1.0);
    let fy = (y * 4.0).rem_euclid(1.0);
    if fx < 0.04 || fy < 0.04 {
        [0.35, 0.42, 0.48]
    } else {
        [0.72, 0.78, 0.82]
    }
}

fn wall_color(p: Vector3<f32>, x_wall: bool) -> [f32; 3] {
    let u = if x_wall { p.y } else { p.x };
    let band = ((u * 2.0).rem_euclid(1.0) < 0.03) || (p.z * 4.0).rem_euclid(1.0) < 0.03;
    if band {
        [0.3, 0.45, 0.55]
    } else {
        [0.55, 0.72, 0.8]
    }
}

/// Nearest hit of a ray with a primitive: (distance, colour, normal).
fn intersect(prim: &Prim, e: &Vector3<f32>, dir: &Vector3<f32>) -> Option<(f32, [f32; 3], Vector3<f32>)> {
    match prim {
        Prim::Sphere { c, r2, color } => {
            let oc = e - c;
            let b = oc.dot(dir);
            let cc = oc.norm_squared() - r2;
            let disc = b * b - cc;
            if disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            if t <= 1e-4 {
                return None;
            }
            let n = (e + dir * t - c).normalize();
            Some((t, *color, n))
        }
        Prim::Box { c, rot, half, color } => {
            intersect_box(c, rot, half, e, dir).map(|(t, n_local, _)| (t, *color, rot.transpose() * n_local))
        }
        Prim::Marker { c, rot, half } => intersect_box(c, rot, half, e, dir).map(|(t, n_local, p_local)| {
            let color =
                if n_local.z > 0.5 { marker_color(p_local.x / half.x, p_local.y / half.y) } else { MARKER_BLACK };
            (t, color, rot.transpose() * n_local)
        }),
        Prim::Cylinder { c, rot, half_len, r, color } => {
            let o = rot * (e - c);
            let d = rot * dir;
            // Side: (o.y + t d.y)^2 + (o.z + t d.z)^2 = r^2
            let a = d.y * d.y + d.z * d.z;
            let b = o.y * d.y + o.z * d.z;
            let cc = o.y * o.y + o.z * o.z - r * r;
            let mut best: Option<(f32, Vector3<f32>)> = None;
            if a > 1e-12 {
                let disc = b * b - a * cc;
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / a;
                    if t > 1e-4 && (o.x + t * d.x).abs() <= *half_len {
                        let p = o + d * t;
                        best = Some((t, Vector3::new(0.0, p.y, p.z).normalize()));
                    }
                }
            }
            if d.x.abs() > 1e-9 {
                for s in [-1.0f32, 1.0] {
                    let t = (s * half_len - o.x) / d.x;
                    let p = o + d * t;
                    if t > 1e-4 && p.y * p.y + p.z * p.z <= r * r && best.is_none_or(|(bt, _)| t < bt) {
                        best = Some((t, Vector3::new(s, 0.0, 0.0)));
                    }
                }
            }
            best.map(|(t, n)| (t, *color, rot.transpose() * n))
        }
    }
}

/// Slab test of a ray against an oriented box (`rot` is local_from_world): the distance, the
/// hit face's normal and the hit point, both in the box's frame.
fn intersect_box(
    c: &Vector3<f32>,
    rot: &Matrix3<f32>,
    half: &Vector3<f32>,
    e: &Vector3<f32>,
    dir: &Vector3<f32>,
) -> Option<(f32, Vector3<f32>, Vector3<f32>)> {
    let o = rot * (e - c);
    let d = rot * dir;
    let mut t_near = f32::NEG_INFINITY;
    let mut t_far = f32::INFINITY;
    let mut axis = 0;
    for k in 0..3 {
        if d[k].abs() < 1e-9 {
            if o[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let t1 = (-half[k] - o[k]) / d[k];
        let t2 = (half[k] - o[k]) / d[k];
        let (a, b) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
        if a > t_near {
            t_near = a;
            axis = k;
        }
        t_far = t_far.min(b);
    }
    if t_near > t_far || t_near <= 1e-4 {
        return None;
    }
    let mut n_local = Vector3::zeros();
    n_local[axis] = -d[axis].signum();
    Some((t_near, n_local, o + d * t_near))
}

/// The marker's colour at (u, v) in [-1, 1]^2 of its top face (u along local x, v along y).
fn marker_color(u: f32, v: f32) -> [f32; 3] {
    let n = HULL_MARKER_CELLS.len();
    // Row 0 is at +x (u = 1), column 0 at +y (v = 1).
    let row = (((1.0 - u) * 0.5 * n as f32) as usize).min(n - 1);
    let col = (((1.0 - v) * 0.5 * n as f32) as usize).min(n - 1);
    if HULL_MARKER_CELLS[row][col] == 1 {
        MARKER_WHITE
    } else {
        MARKER_BLACK
    }
}

/// Zero-mean noise in about [-1.7, 1.7] (std ~1), from a hash: repeatable and allocation-free.
fn hash_noise(seed: u64, i: u64) -> f32 {
    let mut x = seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    x ^= x >> 33;
    x = x.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    x ^= x >> 33;
    let a = (x & 0xFFFF) as f32 / 65535.0;
    let b = ((x >> 16) & 0xFFFF) as f32 / 65535.0;
    (a + b - 1.0) * 2.45
}

/// A printed chessboard for calibration: `squares` (columns, rows) of `square_m`, with a white
/// margin one square wide; its frame has x along the columns, y along the rows, z into the board.
#[derive(Clone, Copy, Debug)]
pub struct Chessboard {
    pub squares: (usize, usize),
    pub square_m: f64,
}

impl Chessboard {
    /// The inner corners OpenCV finds, (columns - 1) x (rows - 1).
    pub fn inner_corners(&self) -> (usize, usize) {
        (self.squares.0 - 1, self.squares.1 - 1)
    }

    /// Reflectance at board point (x, y), or `None` off the board.
    fn albedo(&self, x: f64, y: f64) -> Option<f32> {
        let (i, j) = ((x / self.square_m).floor(), (y / self.square_m).floor());
        let (nx, ny) = (self.squares.0 as f64, self.squares.1 as f64);
        if i < -1.0 || j < -1.0 || i > nx || j > ny {
            return None;
        }
        let inside = i >= 0.0 && j >= 0.0 && i < nx && j < ny;
        Some(if inside && (i as i64 + j as i64) % 2 == 0 { 0.08 } else { 0.92 })
    }
}

/// Renders `board` in front of camera `cam` (in air: calibration happens on the bench), placed by
/// `cam_from_board` (rotation) and `board_origin_cam_m` (the board's first corner in the camera
/// frame). Each pixel averages 4x4 rays, as a lens and sensor integrate over the pixel, then gets
/// sensor noise; what is not board is a grey wall. Writes `width * height * 3` RGB bytes.
pub fn render_chessboard(
    cam: &CameraModel,
    board: &Chessboard,
    cam_from_board: &Matrix3<f64>,
    board_origin_cam_m: &Vector3<f64>,
    noise_seed: u64,
    rgb: &mut [u8],
) {
    const SUB: usize = 4;
    let board_from_cam = cam_from_board.transpose();
    let o = board_from_cam * -board_origin_cam_m;
    for v in 0..cam.height {
        for u in 0..cam.width {
            let mut sum = 0.0f32;
            for sv in 0..SUB {
                for su in 0..SUB {
                    let px = u as f64 + (su as f64 + 0.5) / SUB as f64;
                    let py = v as f64 + (sv as f64 + 0.5) / SUB as f64;
                    let d = board_from_cam * Vector3::new((px - cam.cx) / cam.fx, (py - cam.cy) / cam.fy, 1.0);
                    let hit = if d.z.abs() > 1e-12 { Some(-o.z / d.z) } else { None };
                    let a = hit
                        .filter(|t| *t > 0.0)
                        .and_then(|t| board.albedo(o.x + t * d.x, o.y + t * d.y))
                        .unwrap_or(0.45);
                    sum += a;
                }
            }
            let i = v * cam.width + u;
            let value = sum / (SUB * SUB) as f32 + (1.5 / 255.0) * hash_noise(noise_seed, i as u64);
            let byte = (value.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            rgb[3 * i..3 * i + 3].fill(byte);
        }
    }
}
