//! The simulated FIFISH-class ROV and its pool: hydrodynamics ([`vehicle`]), the world with
//! current, objects, gripper and contacts ([`world`]; fixed bodies: [`structure`]), and rendered
//! cameras ([`render`]).
//!
//! It knows scenes (what to place), not tasks or trials. The `Robot` backend that wraps it, with
//! camera latency and sensor noise, is [`robot::SimRobot`]; pool-camera localisation is handed to
//! it ([`aquabot_types::PoolLocaliser`]), so the simulator never links OpenCV.

pub mod factory;
pub mod params;
pub mod render;
pub mod robot;
pub mod structure;
pub mod vehicle;
pub mod world;

use nalgebra::{Matrix3, Vector3};

pub use world::{World, TICK_S};

/// Square resolution of the simulated onboard cameras unless asked otherwise (224 is the paper's;
/// smaller is faster on CPU).
pub const DEFAULT_ONBOARD_RESOLUTION: usize = 96;

use aquabot_robot::CameraId;

/// Where a camera sits.
#[derive(Clone, Debug)]
pub enum Mount {
    /// On the robot: position in the body frame and a downward tilt of the optical axis.
    Onboard { position_body_m: [f64; 3], tilt_down_deg: f64 },
    /// Fixed in the pool: eye position and the point it looks at.
    Fixed { eye_m: [f64; 3], target_m: [f64; 3] },
}

/// One camera of the rig.
#[derive(Clone, Debug)]
pub struct CameraSpec {
    pub id: CameraId,
    pub mount: Mount,
    pub hfov_deg: f64,
    pub latency_s: f64,
    pub fps: f64,
}

impl CameraSpec {
    /// Eye position and world_from_cam rotation in `world` now.
    pub fn pose(&self, world: &World) -> (Vector3<f64>, Matrix3<f64>) {
        match &self.mount {
            Mount::Onboard { position_body_m, tilt_down_deg } => {
                let a = tilt_down_deg.to_radians();
                let q = world.vehicle.attitude;
                let fwd_body = Vector3::new(a.cos(), 0.0, -a.sin());
                let right_body = Vector3::new(0.0, -1.0, 0.0);
                let down_body = fwd_body.cross(&right_body);
                let r_body = Matrix3::from_columns(&[right_body, down_body, fwd_body]);
                let eye = world.vehicle.position + q * Vector3::from(*position_body_m);
                (eye, q.to_rotation_matrix().into_inner() * r_body)
            }
            Mount::Fixed { eye_m, target_m } => {
                let eye = Vector3::from(*eye_m);
                (eye, render::look_rotation(Vector3::from(*target_m) - eye, Vector3::z()))
            }
        }
    }
}

/// The paper's rig: a top camera (~100 ms) and the front camera (~700 ms) on the robot, both at
/// 10 Hz, and two pool cameras for localisation, just below the surface at the middle of two
/// adjacent walls (-x and -y), both aimed at the pool's centre. Mid-wall rather than corners: the
/// cameras are ~2.3 m from the centre instead of ~2.9 m and look down at ~30 deg instead of
/// ~19 deg, which is what it takes for 640x480 cameras to resolve the cells of the hull's 30 cm
/// ArUco marker; and their lines of sight cross at 90 deg, the best case for triangulation.
pub fn paper_rig(pool_m: [f64; 3]) -> Vec<CameraSpec> {
    let (lx, ly, d) = (0.5 * pool_m[0], 0.5 * pool_m[1], pool_m[2]);
    vec![
        CameraSpec {
            id: CameraId::Top,
            mount: Mount::Onboard { position_body_m: [0.06, 0.0, 0.10], tilt_down_deg: 35.0 },
            hfov_deg: 80.0,
            latency_s: 0.1,
            fps: 10.0,
        },
        CameraSpec {
            id: CameraId::Front,
            mount: Mount::Onboard { position_body_m: [0.19, 0.0, 0.0], tilt_down_deg: 20.0 },
            hfov_deg: 90.0,
            latency_s: 0.7,
            fps: 10.0,
        },
        CameraSpec {
            id: CameraId::PoolLeft,
            mount: Mount::Fixed { eye_m: [-lx + 0.05, 0.0, d - 0.05], target_m: [0.0, 0.0, 0.3] },
            hfov_deg: 75.0,
            latency_s: 0.1,
            fps: 10.0,
        },
        CameraSpec {
            id: CameraId::PoolRight,
            mount: Mount::Fixed { eye_m: [0.0, -ly + 0.05, d - 0.05], target_m: [0.0, 0.0, 0.3] },
            hfov_deg: 75.0,
            latency_s: 0.1,
            fps: 10.0,
        },
    ]
}
