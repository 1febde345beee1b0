//! The hit record: what the integrator needs to know about the surface a ray reached, and
//! where secondary rays leaving it must start.

use crate::math::{offset_ray_origin, Dir3, Point2, Point3, Ray};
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
    /// Unit shading normal (interpolated vertex normals, else the geometric normal), on the
    /// same side as `normal`.
    pub shading_normal: Dir3,
    /// Texture coordinates: (0, 0) is the bottom-left of an image, u right, v up.
    pub uv: Point2,
    /// Whether the ray arrived at the outside (a sphere's exterior, a triangle's
    /// counter-clockwise face).
    pub front_face: bool,
    /// The surface's material.
    pub material: MaterialId,
    /// The instant of the ray that made the hit; rays spawned here share it.
    pub time: f32,
}

/// The surface data a shape computes for a hit, before facing is decided.
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    /// The surface point.
    pub point: Point3,
    /// Outward unit geometric normal.
    pub outward: Dir3,
    /// Outward unit shading normal.
    pub shading: Dir3,
    /// Texture coordinates.
    pub uv: Point2,
}

impl Hit {
    /// Builds the record from a surface, flipping its normals to face the ray.
    pub fn new(ray: &Ray, t: f32, surface: Surface, material: MaterialId) -> Self {
        let front_face = surface.outward.dot(ray.dir) < 0.0;
        let flip = if front_face { 1.0 } else { -1.0 };
        Self {
            t,
            point: surface.point,
            normal: flip * surface.outward,
            shading_normal: flip * surface.shading,
            uv: surface.uv,
            front_face,
            material,
            time: ray.time,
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
        Ray::at_time(offset_ray_origin(self.point, side), dir, self.time)
    }
}
