//! The shapes a scene is made of and how a ray meets them: spheres, watertight triangles
//! (optionally moving, optionally with texture coordinates and vertex normals), OBJ meshes,
//! and the [`Hit`] record with its self-intersection-free ray spawning.

pub mod hit;
pub mod mesh;
pub mod sphere;
pub mod triangle;

pub use hit::{Hit, Surface, TexCoords};
pub use sphere::{Sphere, Sphere4};
pub use triangle::{Shear, Triangle, Triangle4};

use crate::math::{Aabb, Dir3, Interval, Point2, Point3, Ray};
use crate::scene::MaterialId;

/// A closed set of shapes, dispatched by `match` (no virtual calls on the hot path). Moving
/// shapes carry their velocity (scene units per unit time); static ones pay nothing for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere(Sphere),
    /// A triangle.
    Triangle(Triangle),
    /// A sphere at `center + velocity * time`.
    MovingSphere(Sphere, Dir3),
    /// A triangle at `v + velocity * time`.
    MovingTriangle(Triangle, Dir3),
}

/// Per-vertex data of a triangle, beyond its positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleAttributes {
    /// Texture coordinates of the three vertices.
    pub uvs: Option<[Point2; 3]>,
    /// Unit vertex normals, interpolated for shading.
    pub normals: Option<[Dir3; 3]>,
}

/// [`Primitive::attributes`] of a primitive without [`TriangleAttributes`].
pub const NO_ATTRIBUTES: u32 = u32::MAX;

/// A shape with its material: the unit the BVH stores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// The geometry.
    pub shape: Shape,
    /// Its material.
    pub material: MaterialId,
    /// Index into the scene's triangle attributes, or [`NO_ATTRIBUTES`].
    pub attributes: u32,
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
    /// A static primitive without vertex attributes.
    pub fn new(shape: Shape, material: MaterialId) -> Self {
        Self {
            shape,
            material,
            attributes: NO_ATTRIBUTES,
        }
    }

    /// The triangle, if this is one that does not move (the kind the BVH packs).
    pub fn static_triangle(&self) -> Option<&Triangle> {
        match &self.shape {
            Shape::Triangle(t) => Some(t),
            _ => None,
        }
    }

    /// The box holding the primitive at every time in `shutter`; for linear motion the
    /// union of the boxes at the two ends is exact.
    pub fn bounds(&self, shutter: [f32; 2]) -> Aabb {
        let moved = |b: Aabb, v: Dir3| {
            let at = |t: f32| Aabb {
                min: b.min + v * t,
                max: b.max + v * t,
            };
            at(shutter[0]).union(at(shutter[1]))
        };
        match &self.shape {
            Shape::Sphere(s) => s.bounds(),
            Shape::Triangle(t) => t.bounds(),
            Shape::MovingSphere(s, v) => moved(s.bounds(), *v),
            Shape::MovingTriangle(t, v) => moved(t.bounds(), *v),
        }
    }

    /// The nearest intersection in `range`. A moving shape is tested in its own frame at
    /// the ray's time: translating the ray by `-velocity * time` is exact for translation.
    #[inline]
    pub fn intersect(&self, q: &RayQuery, range: Interval) -> Option<RawHit> {
        let sphere =
            |s: &Sphere, r: &Ray| s.intersect(r, range).map(|t| RawHit { t, bary: [0.0; 3] });
        let triangle =
            |t: &Triangle, sh: &Shear| t.intersect(sh, range).map(|(t, bary)| RawHit { t, bary });
        match &self.shape {
            Shape::Sphere(s) => sphere(s, &q.ray),
            Shape::Triangle(t) => triangle(t, &q.shear),
            Shape::MovingSphere(s, v) => sphere(
                s,
                &Ray {
                    origin: q.ray.origin - *v * q.ray.time,
                    ..q.ray
                },
            ),
            Shape::MovingTriangle(t, v) => triangle(t, &q.shear.moved(-*v * q.ray.time)),
        }
    }

    /// Resolves a raw hit into a shading record; `attributes` is the scene's table.
    pub fn hit(&self, ray: &Ray, raw: RawHit, attributes: &[TriangleAttributes]) -> Hit {
        let attr = || attributes.get(self.attributes as usize);
        let (surface, offset) = match &self.shape {
            Shape::Sphere(s) => return sphere_hit(s, ray, raw.t, self.material),
            Shape::Triangle(t) => return triangle_hit(t, ray, raw, attr(), self.material),
            Shape::MovingSphere(s, v) => {
                let shift = *v * ray.time;
                (sphere_surface(s, ray.at(raw.t) - shift), shift)
            }
            Shape::MovingTriangle(t, v) => (triangle_surface(t, raw.bary, attr()), *v * ray.time),
        };
        let surface = Surface {
            point: surface.point + offset,
            ..surface
        };
        Hit::new(ray, raw.t, surface, self.material)
    }
}

/// The shading record of `ray` meeting the static sphere `s` at `t`: what
/// [`Primitive::hit`] gives, for a sphere that the hierarchy keeps packed.
#[inline]
pub fn sphere_hit(s: &Sphere, ray: &Ray, t: f32, material: MaterialId) -> Hit {
    Hit::new(ray, t, sphere_surface(s, ray.at(t)), material)
}

/// The shading record of `ray` meeting the static triangle `t` at `raw`, with its vertex
/// attributes `attr` if it has any: what [`Primitive::hit`] gives, for a triangle that the
/// hierarchy keeps packed.
#[inline]
pub fn triangle_hit(
    t: &Triangle,
    ray: &Ray,
    raw: RawHit,
    attr: Option<&TriangleAttributes>,
    material: MaterialId,
) -> Hit {
    Hit::new(ray, raw.t, triangle_surface(t, raw.bary, attr), material)
}

/// The surface of `t` at barycentrics `b`: point, geometric normal, and the shading normal
/// and uv of its vertex attributes `attr` where it has them.
// Inlined, so that a triangle gathered from a packet's lanes stays in registers: spilled,
// its eight-byte reloads of four-byte stores stalled store forwarding (the hottest load of
// a demo pass's hit resolution).
#[inline(always)]
fn triangle_surface(t: &Triangle, b: [f32; 3], attr: Option<&TriangleAttributes>) -> Surface {
    let outward = t.area_vector().normalize();
    let uv = attr
        .and_then(|a| a.uvs)
        .map_or(Point2::new(b[1], b[2]), |uv| {
            b[0] * uv[0] + b[1] * uv[1] + b[2] * uv[2]
        });
    let shading = attr
        .and_then(|a| a.normals)
        .map(|n| (b[0] * n[0] + b[1] * n[1] + b[2] * n[2]).normalize_or_zero())
        .filter(|n| *n != Dir3::ZERO)
        // Vertex normals are authored for the outside; keep them on the geometric side.
        .map_or(outward, |n| if n.dot(outward) < 0.0 { -n } else { n });
    Surface {
        point: t.point_at(b),
        outward,
        shading,
        uv: TexCoords::At(uv),
    }
}

/// A sphere's surface at (near) `p`; its texture coordinates wait until a texture asks.
fn sphere_surface(s: &Sphere, p: Point3) -> Surface {
    let (point, n) = s.surface_at(p);
    Surface {
        point,
        outward: n,
        shading: n,
        uv: TexCoords::Sphere,
    }
}
