//! A calibrated pool camera as plain data: intrinsics in OpenCV's convention and its pose in the
//! pool frame, with the pinhole projection. Calibrating and detecting live in perception.

use nalgebra::{Matrix3, Matrix3x4, Vector3};

/// A camera's intrinsics in OpenCV's convention: K and distortion (k1, k2, p1, p2, k3).
#[derive(Clone, Debug, PartialEq)]
pub struct Intrinsics {
    pub width: usize,
    pub height: usize,
    pub camera_matrix: Matrix3<f64>,
    pub dist_coeffs: [f64; 5],
}

/// A pool camera: intrinsics and where it is in the pool frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PoolCamera {
    pub name: String,
    pub intrinsics: Intrinsics,
    /// The optical centre in the pool frame, m.
    pub eye_m: Vector3<f64>,
    /// pool_from_cam rotation (columns: the camera's x right, y down, z forward in the pool frame).
    pub pool_from_cam: Matrix3<f64>,
}

impl PoolCamera {
    /// The 3x4 projection matrix K [R | t] from pool coordinates to pixels.
    pub fn projection(&self) -> Matrix3x4<f64> {
        let cam_from_pool = self.pool_from_cam.transpose();
        let t = -(cam_from_pool * self.eye_m);
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&cam_from_pool);
        rt.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        self.intrinsics.camera_matrix * rt
    }

    /// The pixel a pool point projects to, if it is in front of the camera (no distortion).
    pub fn project(&self, p_pool: &Vector3<f64>) -> Option<[f64; 2]> {
        let c = self.pool_from_cam.transpose() * (p_pool - self.eye_m);
        if c.z <= 1e-6 {
            return None;
        }
        let k = &self.intrinsics.camera_matrix;
        Some([k[(0, 0)] * c.x / c.z + k[(0, 2)], k[(1, 1)] * c.y / c.z + k[(1, 2)]])
    }
}
