//! Fossen's 6-DoF vehicle model: M nu' + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau, with
//! rigid-body and added mass, Coriolis and centripetal terms for both, linear and quadratic
//! damping on the velocity relative to the water, and restoring forces from weight and buoyancy
//! with the centre of buoyancy above the centre of gravity. Six thrusters map to the wrench
//! through an allocation matrix, each with a dead band, saturation and a first-order lag.
//!
//! Frames: the pool frame has z up (origin on the floor); the body frame is x forward, y left,
//! z up, with its origin at the CG. Integration is semi-implicit Euler (velocities first, then
//! the pose with the new velocities) at a fixed substep.

use nalgebra::{Matrix3, Matrix6, SMatrix, UnitQuaternion, Vector3, Vector6};

use super::params::{VehicleParams, G, RHO_WATER};

pub type Mat6x6 = SMatrix<f64, 6, 6>;

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The 6x6 rigid-body mass matrix of a point mass `m` at `r` (body frame) about the origin.
pub fn point_mass_matrix(m: f64, r: &Vector3<f64>) -> Mat6x6 {
    let s = skew(r);
    let mut out = Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(Matrix3::identity() * m));
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-m * s));
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(m * s));
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-m * s * s));
    out
}

/// The vehicle's state and fixed model.
#[derive(Clone, Debug)]
pub struct Vehicle {
    pub params: VehicleParams,
    /// Position of the CG in the pool frame.
    pub position: Vector3<f64>,
    /// Attitude: pool_from_body.
    pub attitude: UnitQuaternion<f64>,
    /// Body-frame velocity [u, v, w, p, q, r].
    pub velocity: Vector6<f64>,
    /// Thruster states (normalised, lagged), in [-1, 1].
    pub thruster_state: [f64; 6],
    /// Normalised thruster commands after allocation, saturation and dead band.
    pub thruster_cmd: [f64; 6],
    /// Allocation: wrench = B * thrust (N per thruster).
    allocation: SMatrix<f64, 6, 6>,
    /// Least-squares inverse of B.
    allocation_pinv: SMatrix<f64, 6, 6>,
    /// Largest wrench each axis can get alone (used to scale normalised commands).
    pub axis_max_wrench: [f64; 6],
    /// Mass matrices (rigid body + added), and the extra from a held object.
    m_rb: Mat6x6,
    m_extra: Mat6x6,
    m_inv: Mat6x6,
}

impl Vehicle {
    pub fn new(params: VehicleParams) -> Self {
        let mut b = SMatrix::<f64, 6, 6>::zeros();
        for (j, (pos, dir)) in params.thrusters.iter().enumerate().take(6) {
            let r = Vector3::from(*pos);
            let d = Vector3::from(*dir);
            let m = r.cross(&d);
            for i in 0..3 {
                b[(i, j)] = d[i];
                b[(i + 3, j)] = m[i];
            }
        }
        let allocation_pinv = b.pseudo_inverse(1e-9).unwrap_or_else(|_| SMatrix::zeros());
        // An axis' maximum: the unit wrench on that axis, allocated, scaled until a thruster saturates.
        let axis_max_wrench = std::array::from_fn(|axis| {
            let mut e = Vector6::zeros();
            e[axis] = 1.0;
            let t = allocation_pinv * e;
            let peak = t.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            if peak < 1e-9 {
                0.0
            } else {
                params.thrust_max_n / peak
            }
        });
        let mut m_rb = Matrix6::zeros();
        for i in 0..3 {
            m_rb[(i, i)] = params.mass_kg + params.added_mass[i];
            m_rb[(i + 3, i + 3)] = params.inertia[i] + params.added_mass[i + 3];
        }
        let m_inv = m_rb.try_inverse().unwrap_or_else(Matrix6::zeros);
        Vehicle {
            params,
            position: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            velocity: Vector6::zeros(),
            thruster_state: [0.0; 6],
            thruster_cmd: [0.0; 6],
            allocation: b,
            allocation_pinv,
            axis_max_wrench,
            m_rb,
            m_extra: Matrix6::zeros(),
            m_inv,
        }
    }

    /// Adds (or with `None` removes) a held point mass at `r` in the body frame.
    pub fn set_payload(&mut self, payload: Option<(f64, Vector3<f64>)>) {
        self.m_extra = match payload {
            Some((m, r)) => point_mass_matrix(m, &r),
            None => Matrix6::zeros(),
        };
        self.m_inv = (self.m_rb + self.m_extra).try_inverse().unwrap_or_else(Matrix6::zeros);
    }

    /// Turns a normalised, speed-scaled motion command into thruster commands: each axis asks for
    /// `cmd * stick_fraction * axis_max`, the allocation spreads it over the thrusters, and a
    /// thruster asked for more than it can give (or than `thrust_cap` allows) saturates, so the
    /// wrench is clipped.
    pub fn command(&mut self, scaled_motion: &[f64; 6], thrust_cap: f64) {
        let cap = thrust_cap.clamp(0.0, 1.0);
        let mut wrench = Vector6::zeros();
        for i in 0..6 {
            wrench[i] = scaled_motion[i] * self.params.stick_fraction[i] * self.axis_max_wrench[i];
        }
        let thrust = self.allocation_pinv * wrench;
        for j in 0..6 {
            let f = (thrust[j] / self.params.thrust_max_n).clamp(-cap, cap);
            // F = k u|u|  =>  u = sign(F) sqrt(|F| / k)
            let u = f.signum() * f.abs().sqrt();
            self.thruster_cmd[j] = if u.abs() < self.params.thruster_dead_band { 0.0 } else { u };
        }
    }

    /// The wrench the thrusters give now, body frame.
    pub fn thrust_wrench(&self) -> Vector6<f64> {
        let mut f = Vector6::zeros();
        for j in 0..6 {
            let x = self.thruster_state[j];
            f[j] = self.params.thrust_max_n * x * x.abs();
        }
        self.allocation * f
    }

    /// Restoring forces (weight at the CG, buoyancy at the CB) in the body frame.
    fn restoring(&self) -> Vector6<f64> {
        let body_from_pool = self.attitude.inverse();
        let weight = body_from_pool * Vector3::new(0.0, 0.0, -self.params.mass_kg * G);
        let buoyancy = body_from_pool * Vector3::new(0.0, 0.0, RHO_WATER * G * self.params.volume_m3);
        let cb = Vector3::from(self.params.cb_m);
        let f = weight + buoyancy;
        let m = cb.cross(&buoyancy);
        Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
    }

    /// One substep of `dt` with `current_pool` the water velocity (pool frame) and `external`
    /// any other wrench on the body (contacts, a held object), body frame.
    pub fn step(&mut self, dt: f64, current_pool: &Vector3<f64>, external: &Vector6<f64>) {
        let p = &self.params;
        // Thruster lag: x <- a x + (1 - a) u.
        let a = (-dt / p.thruster_tau_s).exp();
        for j in 0..6 {
            self.thruster_state[j] = a * self.thruster_state[j] + (1.0 - a) * self.thruster_cmd[j];
        }
        let body_from_pool = self.attitude.inverse();
        let vc = body_from_pool * current_pool;
        let nu = self.velocity;
        let v = Vector3::new(nu[0], nu[1], nu[2]);
        let w = Vector3::new(nu[3], nu[4], nu[5]);
        let vr = v - vc;
        // Rigid-body Coriolis about the CG: [m w x v; w x (I w)].
        let m = p.mass_kg;
        let iw = Vector3::new(p.inertia[0] * w.x, p.inertia[1] * w.y, p.inertia[2] * w.z);
        let c_rb_lin = m * w.cross(&v);
        let c_rb_ang = w.cross(&iw);
        // Added-mass Coriolis on the relative velocity: [w x a1; vr x a1 + w x a2].
        let a1 = Vector3::new(p.added_mass[0] * vr.x, p.added_mass[1] * vr.y, p.added_mass[2] * vr.z);
        let a2 = Vector3::new(p.added_mass[3] * w.x, p.added_mass[4] * w.y, p.added_mass[5] * w.z);
        let c_a_lin = w.cross(&a1);
        let c_a_ang = vr.cross(&a1) + w.cross(&a2);
        let nur = [vr.x, vr.y, vr.z, w.x, w.y, w.z];
        let mut rhs = self.thrust_wrench() + self.restoring() + external;
        for i in 0..6 {
            let damping = (p.linear_damping[i] + p.quadratic_damping[i] * nur[i].abs()) * nur[i];
            rhs[i] -= damping;
        }
        for i in 0..3 {
            rhs[i] -= c_rb_lin[i] + c_a_lin[i];
            rhs[i + 3] -= c_rb_ang[i] + c_a_ang[i];
        }
        self.velocity += self.m_inv * rhs * dt;
        let v = Vector3::new(self.velocity[0], self.velocity[1], self.velocity[2]);
        let w = Vector3::new(self.velocity[3], self.velocity[4], self.velocity[5]);
        self.position += self.attitude * v * dt;
        self.attitude *= UnitQuaternion::from_scaled_axis(w * dt);
    }

    /// Roll, pitch, yaw (ZYX) of the attitude, radians.
    pub fn rpy(&self) -> [f64; 3] {
        let (r, p, y) = self.attitude.euler_angles();
        [r, p, y]
    }

    /// Velocity of a body-fixed point (body frame offset `r`) in the pool frame.
    pub fn point_velocity_pool(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let v = Vector3::new(self.velocity[0], self.velocity[1], self.velocity[2]);
        let w = Vector3::new(self.velocity[3], self.velocity[4], self.velocity[5]);
        self.attitude * (v + w.cross(r))
    }

    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|x| x.is_finite())
            && self.velocity.iter().all(|x| x.is_finite())
            && self.attitude.coords.iter().all(|x| x.is_finite())
    }
}
