//! The shapes a scene is made of and how a ray meets them: spheres, watertight triangles
//! and the [`Hit`] record with its self-intersection-free ray spawning.

pub mod hit;
pub mod sphere;
pub mod triangle;

pub use hit::Hit;
pub use sphere::Sphere;
pub use triangle::{Shear, Triangle};

use crate::math::{Aabb, Interval, Point3, Ray};
use crate::scene::MaterialId;

/// A closed set of shapes, dispatched by `match` (no virtual calls on the hot path).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere(Sphere),
    /// A triangle.
    Triangle(Triangle),
}

/// A shape with its material: the unit the BVH stores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// The geometry.
    pub shape: Shape,
    /// Its material.
    pub material: MaterialId,
}

/// A ray with what every primitive test reuses, computed once per traced ray.
#[derive(Clone, Copy, Debug)]
pub struct RayQuery {
    /// The ray.
    pub ray: Ray,
    /// The watertight triangle test's shear.
    pub shear: Shear,
}

impl RayQuery {
    /// Precomputes the per-ray data.
    pub fn new(ray: Ray) -> Self {
        Self {
            ray,
            shear: Shear::new(&ray),
        }
    }
}

/// Where on a primitive a ray hit, before shading data is worked out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawHit {
    /// Ray parameter.
    pub t: f32,
    /// Barycentrics for triangles; unused for spheres.
    pub bary: [f32; 3],
}

impl Primitive {
    /// The primitive's bounding box.
    pub fn bounds(&self) -> Aabb {
        match &self.shape {
            Shape::Sphere(s) => s.bounds(),
            Shape::Triangle(t) => t.bounds(),
        }
    }

    /// The centre used to sort primitives into BVH bins.
    pub fn centroid(&self) -> Point3 {
        self.bounds().centroid()
    }

    /// The nearest intersection in `range`.
    #[inline]
    pub fn intersect(&self, q: &RayQuery, range: Interval) -> Option<RawHit> {
        match &self.shape {
            Shape::Sphere(s) => s
                .intersect(&q.ray, range)
                .map(|t| RawHit { t, bary: [0.0; 3] }),
            Shape::Triangle(tri) => tri
                .intersect(&q.shear, range)
                .map(|(t, bary)| RawHit { t, bary }),
        }
    }

    /// Resolves a raw hit into a shading record.
    pub fn hit(&self, ray: &Ray, raw: RawHit) -> Hit {
        match &self.shape {
            Shape::Sphere(s) => {
                let (p, n) = s.surface_at(ray.at(raw.t));
                Hit::new(ray, raw.t, p, n, self.material)
            }
            Shape::Triangle(tri) => {
                let n = tri.area_vector().normalize();
                Hit::new(ray, raw.t, tri.point_at(raw.bary), n, self.material)
            }
        }
    }
}
