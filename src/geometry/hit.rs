//! The hit record: what the integrator needs to know about the surface a ray reached, and
//! where secondary rays leaving it must start.

use crate::math::{offset_ray_origin, Dir3, Point3, Ray};
use crate::scene::MaterialId;

/// A ray-surface intersection, resolved to a shading point.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// The surface point, recomputed from the surface itself (barycentric interpolation or
    /// projection onto the sphere), which is more accurate than `origin + t * dir`.
    pub point: Point3,
    /// Unit geometric normal on the side the ray came from (`dot(normal, ray.dir) <= 0`).
    pub normal: Dir3,
    /// Whether the ray arrived at the outside (a sphere's exterior, a triangle's
    /// counter-clockwise face).
    pub front_face: bool,
    /// The surface's material.
    pub material: MaterialId,
}

impl Hit {
    /// Builds the record from an outward normal, flipping it to face the ray.
    pub fn new(ray: &Ray, t: f32, point: Point3, outward: Dir3, material: MaterialId) -> Self {
        let front_face = outward.dot(ray.dir) < 0.0;
        let normal = if front_face { outward } else { -outward };
        Self {
            t,
            point,
            normal,
            front_face,
            material,
        }
    }

    /// A ray leaving this point in direction `dir`, started far enough off the surface on
    /// `dir`'s side that it cannot re-hit the surface through rounding.
    pub fn spawn(&self, dir: Dir3) -> Ray {
        let side = if dir.dot(self.normal) >= 0.0 {
            self.normal
        } else {
            -self.normal
        };
        Ray::new(offset_ray_origin(self.point, side), dir)
    }
}
