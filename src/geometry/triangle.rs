//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013).
//!
//! The ray is sheared so that it runs along `+z` through the origin; the triangle's 2D edge
//! functions are then evaluated from the transformed vertices. Two triangles sharing an
//! edge evaluate that edge from bit-identical inputs with opposite sign, so a ray through
//! the edge hits at least one of them: no cracks.

use crate::math::{Aabb, Dir3, Interval, Point3, Ray};

/// A triangle by its three vertices; counter-clockwise seen from the front.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// The vertices.
    pub v: [Point3; 3],
}

/// The per-ray part of the watertight test, computed once per ray and reused for every
/// triangle the ray is tested against.
#[derive(Clone, Copy, Debug)]
pub struct Shear {
    origin: Point3,
    k: [usize; 3],
    s: [f32; 3],
}

impl Shear {
    /// Precomputes the shear for `ray`.
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let kz = d.abs().max_position();
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Swapping keeps the triangle's winding when the dominant axis points backwards.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Self {
            origin: ray.origin,
            k: [kx, ky, kz],
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
        }
    }
}

impl Shear {
    /// The same shear for a ray whose origin is moved by `delta` (the direction, and so
    /// the axes and shear factors, are unchanged).
    pub fn moved(&self, delta: Dir3) -> Self {
        Self {
            origin: self.origin + delta,
            ..*self
        }
    }
}

/// Barycentric coordinates of a hit, weights of vertices 0, 1 and 2.
pub type Barycentric = [f32; 3];

impl Triangle {
    /// The triangle's bounding box.
    pub fn bounds(&self) -> Aabb {
        Aabb::EMPTY.grow(self.v[0]).grow(self.v[1]).grow(self.v[2])
    }

    /// Twice the area vector: `(v1 - v0) x (v2 - v0)`, zero for a degenerate triangle.
    pub fn area_vector(&self) -> Dir3 {
        (self.v[1] - self.v[0]).cross(self.v[2] - self.v[0])
    }

    /// The ray parameter in `range` and barycentrics of the hit, if any.
    pub fn intersect(&self, shear: &Shear, range: Interval) -> Option<(f32, Barycentric)> {
        let [kx, ky, kz] = shear.k;
        let [sx, sy, sz] = shear.s;
        let rel = self.v.map(|v| v - shear.origin);
        let xy = rel.map(|p| (p[kx] - sx * p[kz], p[ky] - sy * p[kz]));
        let [(ax, ay), (bx, by), (cx, cy)] = xy;
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // An edge function of exactly 0 may be a rounding artefact: redo it in f64 so that
        // rays through shared edges and vertices are decided consistently.
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let e = |px: f32, py: f32, qx: f32, qy: f32| {
                (px as f64 * qy as f64 - py as f64 * qx as f64) as f32
            };
            u = e(cx, cy, bx, by);
            v = e(ax, ay, cx, cy);
            w = e(bx, by, ax, ay);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let z = rel.map(|p| sz * p[kz]);
        let t_scaled = u * z[0] + v * z[1] + w * z[2];
        let t = t_scaled / det;
        if !range.contains(t) {
            return None;
        }
        let inv = 1.0 / det;
        Some((t, [u * inv, v * inv, w * inv]))
    }

    /// The point with barycentrics `b`.
    pub fn point_at(&self, b: Barycentric) -> Point3 {
        b[0] * self.v[0] + b[1] * self.v[1] + b[2] * self.v[2]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ALL: Interval = Interval {
        min: 0.0,
        max: f32::INFINITY,
    };

    fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Triangle {
        Triangle {
            v: [a.into(), b.into(), c.into()],
        }
    }

    #[test]
    fn hits_inside_misses_outside() {
        let t = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let down = Ray::new(Point3::new(0.25, 0.25, 2.0), -Dir3::Z);
        let (tt, b) = t.intersect(&Shear::new(&down), ALL).unwrap();
        assert!((tt - 2.0).abs() < 1e-6);
        assert!((t.point_at(b) - Point3::new(0.25, 0.25, 0.0)).length() < 1e-6);
        let outside = Ray::new(Point3::new(0.75, 0.75, 2.0), -Dir3::Z);
        assert!(t.intersect(&Shear::new(&outside), ALL).is_none());
    }

    proptest! {
        // A ray through a point on the shared diagonal of a quad hits one of its two
        // triangles, whatever the quad's position and the ray's direction. (Away from the
        // quad's outer corners: a rounded ray aimed at a corner may pass just outside.)
        #[test]
        fn shared_edge_has_no_crack(
            s in 0.01f32..0.99, ox in -1e4f32..1e4, oy in -1e4f32..1e4,
            dx in -1.0f32..1.0, dy in -1.0f32..1.0, dist in 0.1f32..1e3,
        ) {
            let (a, b, c, d) = (
                Point3::new(ox, oy, 0.0), Point3::new(ox + 1.0, oy, 0.0),
                Point3::new(ox + 1.0, oy + 1.0, 0.0), Point3::new(ox, oy + 1.0, 0.0),
            );
            let t1 = Triangle { v: [a, b, c] };
            let t2 = Triangle { v: [a, c, d] };
            let target = a + s * (c - a);
            let dir = Dir3::new(dx, dy, -1.0).normalize();
            let ray = Ray::new(target - dist * dir, dir);
            let shear = Shear::new(&ray);
            prop_assert!(t1.intersect(&shear, ALL).is_some() || t2.intersect(&shear, ALL).is_some());
        }

        // Every returned hit is inside the triangle and on the ray.
        #[test]
        fn hits_are_consistent(
            u in 0.01f32..0.98, v in 0.01f32..0.98, dx in -1.0f32..1.0, dy in -1.0f32..1.0,
        ) {
            prop_assume!(u + v < 0.99);
            let t = tri([0.0, 0.0, 0.0], [2.0, 0.0, 1.0], [0.0, 2.0, -1.0]);
            let target = t.point_at([1.0 - u - v, u, v]);
            let dir = Dir3::new(dx, dy, 1.0).normalize();
            let ray = Ray::new(target - 5.0 * dir, dir);
            let (tt, b) = t.intersect(&Shear::new(&ray), ALL).expect("aimed inside");
            prop_assert!((tt - 5.0).abs() < 1e-4);
            prop_assert!(b.iter().all(|&x| x >= 0.0));
            prop_assert!((t.point_at(b) - target).length() < 1e-4);
        }
    }
}
