//! The hit record: what the integrator needs to know about the surface a ray reached, and
//! where secondary rays leaving it must start.

use crate::math::{offset_ray_origin, Dir3, Point2, Point3, Ray};
use crate::scene::MaterialId;
use std::f32::consts::{FRAC_1_PI, PI};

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
    /// Texture coordinates; see [`Hit::uv`].
    pub uv: TexCoords,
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
    pub uv: TexCoords,
}

/// Texture coordinates as a shape provides them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TexCoords {
    /// Known at the hit (a triangle's, interpolated).
    At(Point2),
    /// A sphere's equirectangular coordinates, worked out from the normal only when a
    /// texture asks: two inverse trigonometric functions that untextured spheres skip.
    Sphere,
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

    /// Texture coordinates: (0, 0) is the bottom-left of an image, u right, v up. On a
    /// sphere, u runs around the y axis from -x and v from the south pole (0) to the north
    /// pole (1).
    pub fn uv(&self) -> Point2 {
        match self.uv {
            TexCoords::At(uv) => uv,
            TexCoords::Sphere => {
                let n = if self.front_face {
                    self.normal
                } else {
                    -self.normal
                };
                let u = 0.5 + n.z.atan2(-n.x) * (0.5 * FRAC_1_PI);
                let v = 0.5 + n.y.clamp(-1.0, 1.0).asin() / PI;
                Point2::new(u, v)
            }
        }
    }

    /// A ray leaving this point in direction `dir`, started far enough off the surface on
    /// `dir`'s side that it cannot re-hit the surface through rounding.
    pub fn spawn(&self, dir: Dir3) -> Ray {
        if dir.dot(self.normal) >= 0.0 {
            self.spawn_above(self.above(), dir)
        } else {
            Ray::at_time(offset_ray_origin(self.point, -self.normal), dir, self.time)
        }
    }

    /// The origin [`Hit::spawn`] gives every ray on the geometric normal's side: found once
    /// for a hit's shadow rays, which all leave on that side.
    pub fn above(&self) -> Point3 {
        offset_ray_origin(self.point, self.normal)
    }

    /// [`Hit::spawn`]'s ray in direction `dir`, on the normal's side, from `origin`, which
    /// is [`Hit::above`].
    pub fn spawn_above(&self, origin: Point3, dir: Dir3) -> Ray {
        Ray::at_time(origin, dir, self.time)
    }
}

#[cfg(test)]
mod tests {
    use crate::geometry::{Primitive, RayQuery, Shape, Sphere};
    use crate::math::{Dir3, Interval, Point2, Point3, Ray};

    /// A sphere's texture coordinates depend on the point only, not on the side the ray
    /// came from: v is 1 at the north pole, and u is 0.75 where the normal is +z and 0.25
    /// where it is -z (u = 0.5 + atan2(z, -x) / 2 pi).
    #[test]
    fn sphere_uv_is_the_same_from_either_side() {
        let center = Point3::new(1.0, 2.0, 3.0);
        let s = Primitive::new(
            Shape::Sphere(Sphere {
                center,
                radius: 2.0,
            }),
            0,
        );
        let uv = |origin: Point3, dir: Dir3, outside: bool| {
            let q = RayQuery::new(Ray::new(origin, dir));
            let raw = s.intersect(&q, Interval::new(0.0, f32::INFINITY)).unwrap();
            let hit = s.hit(&q.ray, raw, &[]);
            assert_eq!(hit.front_face, outside);
            hit.uv()
        };
        // At the pole u is arbitrary: compare v only there.
        let close = |a: Point2, b: Point2, pole: bool| {
            (a.y - b.y).abs() < 1e-6 && (pole || (a.x - b.x).abs() < 1e-6)
        };
        for (dir, expected) in [
            (Dir3::Y, Point2::new(0.5, 1.0)),
            (Dir3::Z, Point2::new(0.75, 0.5)),
            (-Dir3::Z, Point2::new(0.25, 0.5)),
        ] {
            let pole = dir == Dir3::Y;
            let from_outside = uv(center + 10.0 * dir, -dir, true);
            let from_inside = uv(center, dir, false);
            assert!(
                close(from_outside, expected, pole),
                "{from_outside} for {dir}"
            );
            assert!(
                close(from_inside, expected, pole),
                "{from_inside} for {dir}"
            );
        }
    }
}
