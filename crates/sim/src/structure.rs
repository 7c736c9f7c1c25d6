//! Fixed bodies in the pool (`scene.structures`): boxes and cylinders that never move. Objects
//! rest on them and slide along them, the hull and jaws are pushed off them, and the cameras
//! see them. A contact is a sphere (an object's collision sphere, or a point of the robot with
//! radius 0) against the body's surface: how deep it reaches in and the surface's outward normal.

use nalgebra::{UnitQuaternion, Vector3};

use aquabot_spec::task::{Shape, Structure};

/// A structure as the physics and the renderer use it.
#[derive(Clone, Debug)]
pub struct Body {
    pub name: String,
    pub shape: Shape,
    pub center: Vector3<f64>,
    /// Box: half extents. Cylinder: (half length, radius, radius), its axis along local x.
    pub half: Vector3<f64>,
    /// Pool from body.
    pub rotation: UnitQuaternion<f64>,
    pub color: [f32; 3],
    pub friction: f64,
}

impl Body {
    pub fn new(spec: &Structure) -> Body {
        let size = Vector3::from(spec.size_m);
        let half = match spec.shape {
            Shape::Cylinder => {
                let r = 0.25 * (size.y + size.z);
                Vector3::new(0.5 * size.x, r, r)
            }
            _ => 0.5 * size,
        };
        Body {
            name: spec.name.clone(),
            shape: spec.shape,
            center: Vector3::from(spec.center_m),
            half,
            rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spec.yaw_deg.to_radians()),
            color: spec.color_rgb.map(|c| c as f32),
            friction: spec.friction,
        }
    }

    /// How far a sphere of `radius` centred at `c` (pool frame) reaches into the body, and the
    /// outward normal there (pool frame); None when they do not touch.
    pub fn contact(&self, c: &Vector3<f64>, radius: f64) -> Option<(f64, Vector3<f64>)> {
        let d = self.rotation.inverse() * (c - self.center);
        let (depth, n_local) = match self.shape {
            Shape::Cylinder => self.cylinder_contact(&d, radius)?,
            _ => self.box_contact(&d, radius)?,
        };
        Some((depth, self.rotation * n_local))
    }

    /// A point of the robot inside the body (how deep, and the outward normal, pool frame),
    /// pushed out through the face the line from `outside` (the vehicle's centre, which is never
    /// inside) crossed to reach it: a fast hull meets a thin wall deeper than half its thickness,
    /// and the nearest face would then push it through.
    pub fn point_contact(&self, p: &Vector3<f64>, outside: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        if self.shape == Shape::Cylinder {
            return self.contact(p, 0.0);
        }
        let inv = self.rotation.inverse();
        let (d, o) = (inv * (p - self.center), inv * (outside - self.center));
        let h = &self.half;
        if (0..3).any(|k| d[k].abs() > h[k]) {
            return None;
        }
        // The slab through which the segment o -> d enters last is the face it crossed.
        let dir = d - o;
        let mut entry: Option<(f64, usize)> = None;
        for k in 0..3 {
            if o[k].abs() <= h[k] || dir[k].abs() < 1e-12 {
                continue;
            }
            let t = (o[k].signum() * h[k] - o[k]) / dir[k];
            if entry.is_none_or(|(best, _)| t > best) {
                entry = Some((t, k));
            }
        }
        let Some((_, k)) = entry else { return self.contact(p, 0.0) };
        let side = o[k].signum();
        let mut n = Vector3::zeros();
        n[k] = side;
        Some((h[k] - side * d[k], self.rotation * n))
    }

    fn box_contact(&self, d: &Vector3<f64>, radius: f64) -> Option<(f64, Vector3<f64>)> {
        let h = &self.half;
        let closest = Vector3::new(d.x.clamp(-h.x, h.x), d.y.clamp(-h.y, h.y), d.z.clamp(-h.z, h.z));
        let sep = d - closest;
        let dist = sep.norm();
        if dist > 1e-9 {
            return (dist < radius).then(|| (radius - dist, sep / dist));
        }
        // The centre is inside: out through the nearest face.
        let pen = h - d.abs();
        let axis = if pen.x < pen.y && pen.x < pen.z {
            0
        } else if pen.y < pen.z {
            1
        } else {
            2
        };
        let mut n = Vector3::zeros();
        n[axis] = if d[axis] >= 0.0 { 1.0 } else { -1.0 };
        Some((radius + pen[axis], n))
    }

    fn cylinder_contact(&self, d: &Vector3<f64>, radius: f64) -> Option<(f64, Vector3<f64>)> {
        let (half_len, r) = (self.half.x, self.half.y);
        let radial = Vector3::new(0.0, d.y, d.z);
        let rho = radial.norm();
        let out_radially = if rho > 1e-9 { radial / rho } else { Vector3::z() };
        let axial_out = d.x.abs() - half_len;
        let radial_out = rho - r;
        if axial_out <= 0.0 && radial_out <= 0.0 {
            // Inside: out through the nearer of the curved side and the end caps.
            return Some(if -axial_out < -radial_out {
                (radius - axial_out, Vector3::new(d.x.signum(), 0.0, 0.0))
            } else {
                (radius - radial_out, out_radially)
            });
        }
        let closest = Vector3::new(d.x.clamp(-half_len, half_len), 0.0, 0.0) + out_radially * rho.min(r);
        let sep = d - closest;
        let dist = sep.norm();
        (dist < radius && dist > 1e-12).then(|| (radius - dist, sep / dist))
    }

    /// The height of the body's top above the floor point (x, y), where the body covers it.
    pub fn top_at(&self, x: f64, y: f64) -> Option<f64> {
        let d = self.rotation.inverse() * (Vector3::new(x, y, self.center.z) - self.center);
        match self.shape {
            Shape::Cylinder => {
                let r = self.half.y;
                (d.x.abs() <= self.half.x && d.y.abs() < r).then(|| self.center.z + (r * r - d.y * d.y).sqrt())
            }
            _ => (d.x.abs() <= self.half.x && d.y.abs() <= self.half.y).then_some(self.center.z + self.half.z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(shape: Shape, size: [f64; 3], yaw_deg: f64) -> Body {
        Body::new(&Structure {
            name: "s".into(),
            shape,
            center_m: [0.0, 0.0, 0.5],
            size_m: size,
            yaw_deg,
            color_rgb: [0.5; 3],
            friction: 0.6,
        })
    }

    #[test]
    fn a_sphere_on_a_box_is_pushed_up_and_one_inside_out_through_the_nearest_face() {
        let b = body(Shape::Box, [0.4, 0.4, 0.2], 30.0);
        let (depth, n) = b.contact(&Vector3::new(0.05, 0.0, 0.64), 0.05).unwrap();
        assert!((depth - 0.01).abs() < 1e-9 && (n - Vector3::z()).norm() < 1e-9, "{depth} {n}");
        assert!(b.contact(&Vector3::new(0.0, 0.0, 0.7), 0.05).is_none());
        let (depth, n) = b.contact(&Vector3::new(0.0, 0.0, 0.58), 0.0).unwrap();
        assert!((depth - 0.02).abs() < 1e-9 && n.z > 0.99, "{depth} {n}");
        assert_eq!(b.top_at(0.0, 0.0), Some(0.6));
        assert_eq!(b.top_at(0.5, 0.0), None);
    }

    #[test]
    fn a_point_deep_in_a_thin_wall_goes_back_out_the_way_it_came() {
        let wall = body(Shape::Box, [0.1, 2.0, 1.0], 0.0);
        // 7 cm into a 10 cm wall from -x: the nearest face is the far one, the entry the near.
        let (depth, n) = wall.point_contact(&Vector3::new(0.02, 0.0, 0.5), &Vector3::new(-0.3, 0.0, 0.5)).unwrap();
        assert!((depth - 0.07).abs() < 1e-9 && n.x < -0.99, "{depth} {n}");
        assert!(wall.point_contact(&Vector3::new(-0.06, 0.0, 0.5), &Vector3::new(-0.3, 0.0, 0.5)).is_none());
    }

    #[test]
    fn a_pipe_pushes_out_radially_and_its_top_is_round() {
        let p = body(Shape::Cylinder, [1.0, 0.2, 0.2], 90.0);
        // Along y after the turn: a point above its axis is pushed up.
        let (depth, n) = p.contact(&Vector3::new(0.0, 0.3, 0.63), 0.05).unwrap();
        assert!((depth - 0.02).abs() < 1e-9 && n.z > 0.99, "{depth} {n}");
        assert!((p.top_at(0.0, 0.3).unwrap() - 0.6).abs() < 1e-9);
        assert!((p.top_at(0.06, 0.0).unwrap() - (0.5 + 0.08)).abs() < 1e-9);
        assert_eq!(p.top_at(0.0, 0.6), None);
        // Past an end cap, pushed along the axis.
        let (_, n) = p.contact(&Vector3::new(0.0, 0.53, 0.5), 0.05).unwrap();
        assert!(n.y > 0.99, "{n}");
    }
}
