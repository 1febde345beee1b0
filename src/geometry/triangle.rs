//! Watertight ray/triangle intersection (Woop, Benthin and Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013).
//!
//! The ray is sheared so that it runs along `+z` through the origin; the triangle's 2D edge
//! functions are then evaluated from the transformed vertices. Two triangles sharing an
//! edge evaluate that edge from bit-identical inputs with opposite sign, so a ray through
//! the edge hits at least one of them: no cracks.

use crate::math::{at_lane, Aabb, Dir3, Interval, Point3, Ray};
use glam::Vec4;
use std::array;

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
    /// The ray's origin on the axes `k`, in their order. Kept as an array: glam's indexing
    /// of a vector by a run-time axis is a chain of branches, which rays of every direction
    /// mispredict.
    origin: [f32; 3],
    /// The axes that become the sheared frame's x, y and z (the dominant one).
    pub(crate) k: [usize; 3],
    /// The shear factors: `d[kx] / d[kz]`, `d[ky] / d[kz]`, `1 / d[kz]`.
    pub(crate) s: [f32; 3],
}

impl Shear {
    /// Precomputes the shear for `ray`.
    pub fn new(ray: &Ray) -> Self {
        let kz = ray.dir.abs().max_position();
        let (d, o) = (ray.dir.to_array(), ray.origin.to_array());
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Swapping keeps the triangle's winding when the dominant axis points backwards.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Self {
            origin: [o[kx], o[ky], o[kz]],
            k: [kx, ky, kz],
            s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]],
        }
    }
}

impl Shear {
    /// The same shear for a ray whose origin is moved by `delta` (the direction, and so
    /// the axes and shear factors, are unchanged).
    pub fn moved(&self, delta: Dir3) -> Self {
        let delta = delta.to_array();
        Self {
            origin: array::from_fn(|j| self.origin[j] + delta[self.k[j]]),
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
        let [ox, oy, oz] = shear.origin;
        let rel = self.v.map(|v| {
            let v = v.to_array();
            [v[kx] - ox, v[ky] - oy, v[kz] - oz]
        });
        let xy = rel.map(|[x, y, z]| (x - sx * z, y - sy * z));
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
        let z = rel.map(|p| sz * p[2]);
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

/// Four triangles in structure-of-arrays form (`v[vertex][axis]`, one triangle per lane),
/// tested against a ray at once with exactly the arithmetic of [`Triangle::intersect`], so
/// both give the same answer bit for bit. Fewer than four are padded by repeating the
/// first, which never changes an answer: ties go to the lowest lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle4 {
    v: [[Vec4; 3]; 3],
}

/// What the four-lane test found: edge functions, determinants, ray parameters, and which
/// lanes hit (bit `l` for lane `l`).
struct Lanes {
    u: Vec4,
    v: Vec4,
    w: Vec4,
    det: Vec4,
    t: Vec4,
    hit: u32,
}

impl Triangle4 {
    /// Packs one to four triangles.
    ///
    /// # Panics
    /// If `tris` is empty or holds more than four.
    pub fn new(tris: &[Triangle]) -> Self {
        assert!(
            (1..=4).contains(&tris.len()),
            "a packet holds 1 to 4 triangles"
        );
        let lane = |l: usize| tris.get(l).unwrap_or(&tris[0]);
        Self {
            v: array::from_fn(|i| {
                array::from_fn(|a| Vec4::from_array(array::from_fn(|l| lane(l).v[i][a])))
            }),
        }
    }

    /// The triangle in `lane`.
    pub fn lane(&self, lane: usize) -> Triangle {
        Triangle {
            v: self.vertices(lane).map(Point3::from_array),
        }
    }

    /// The vertices of the triangle in `lane`, as arrays.
    #[inline(always)]
    pub fn vertices(&self, lane: usize) -> [[f32; 3]; 3] {
        self.v
            .each_ref()
            .map(|p| p.each_ref().map(|axis| at_lane(axis, lane)))
    }

    /// The nearest hit in `range`: its lane, ray parameter and barycentrics.
    #[inline]
    pub fn intersect(&self, shear: &Shear, range: Interval) -> Option<(usize, f32, Barycentric)> {
        let Some(l) = self.lanes(shear, range) else {
            return self.intersect_each(shear, range);
        };
        let (lane, nearest) = nearest_lane(l.hit, &l.t)?;
        let inv = 1.0 / at_lane(&l.det, lane);
        Some((
            lane,
            nearest,
            [l.u, l.v, l.w].map(|e| at_lane(&e, lane) * inv),
        ))
    }

    /// Whether any of the four is hit in `range`.
    #[inline]
    pub fn occludes(&self, shear: &Shear, range: Interval) -> bool {
        match self.lanes(shear, range) {
            Some(l) => l.hit != 0,
            None => (0..4).any(|lane| self.lane(lane).intersect(shear, range).is_some()),
        }
    }

    /// The scalar test lane by lane, narrowing `range` as a BVH leaf does.
    fn intersect_each(
        &self,
        shear: &Shear,
        mut range: Interval,
    ) -> Option<(usize, f32, Barycentric)> {
        let mut best = None;
        for lane in 0..4 {
            if let Some((t, b)) = self.lane(lane).intersect(shear, range) {
                range.max = t;
                best = Some((lane, t, b));
            }
        }
        best
    }

    /// The four-lane form of [`Triangle::intersect`], or `None` when some edge function is
    /// exactly 0 and the exact scalar path must decide.
    #[inline(always)]
    fn lanes(&self, shear: &Shear, range: Interval) -> Option<Lanes> {
        let [sx, sy, sz] = shear.s;
        let (sx, sy, sz) = (Vec4::splat(sx), Vec4::splat(sy), Vec4::splat(sz));
        let vertex = |i: usize| {
            let rel = |j: usize| self.v[i][shear.k[j]] - Vec4::splat(shear.origin[j]);
            let z = rel(2);
            (rel(0) - sx * z, rel(1) - sy * z, sz * z)
        };
        let (ax, ay, az) = vertex(0);
        let (bx, by, bz) = vertex(1);
        let (cx, cy, cz) = vertex(2);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let zero = Vec4::ZERO;
        if (u.cmpeq(zero) | v.cmpeq(zero) | w.cmpeq(zero)).any() {
            return None;
        }
        // No edge function is 0 here, so "some negative and some positive" is "two signs
        // differ": three sign masks and two XORs instead of six compares and five ORs. A NaN
        // makes `t` NaN, which the range test rejects whatever its sign bit.
        let signs = [u, v, w].map(|e| e.is_negative_bitmask());
        let outside = (signs[0] ^ signs[1]) | (signs[0] ^ signs[2]);
        let det = u + v + w;
        let t = (u * az + v * bz + w * cz) / det;
        let in_range =
            det.cmpne(zero) & t.cmpgt(Vec4::splat(range.min)) & t.cmplt(Vec4::splat(range.max));
        let hit = in_range.bitmask() & !outside;
        Some(Lanes {
            u,
            v,
            w,
            det,
            t,
            hit,
        })
    }
}

/// The lowest lane of `hits` (bit `l` for lane `l`) with the smallest `t`, and that `t`;
/// `None` if no bit is set. A loop over bits, not a masked minimum across lanes: most
/// packets a ray hits are hit in one lane.
#[inline(always)]
fn nearest_lane(hits: u32, t: &Vec4) -> Option<(usize, f32)> {
    let mut lane = (hits != 0).then(|| hits.trailing_zeros() as usize)?;
    let mut nearest = at_lane(t, lane);
    let mut rest = hits & (hits - 1);
    while rest != 0 {
        let l = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        if at_lane(t, l) < nearest {
            (lane, nearest) = (l, at_lane(t, l));
        }
    }
    Some((lane, nearest))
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

        // A moving triangle is tested in the frame of the ray at its instant, through
        // `moved`: that must be the shear of the ray from the moved origin, bit for bit,
        // with the origin on the sheared axes in their order.
        #[test]
        fn a_moved_shear_is_the_shear_of_the_moved_ray(
            o in proptest::array::uniform3(-1e3f32..1e3),
            d in proptest::array::uniform3(-1.0f32..1.0),
            delta in proptest::array::uniform3(-10.0f32..10.0),
        ) {
            let dir = Dir3::from(d);
            prop_assume!(dir.length() > 1e-3);
            let ray = Ray::new(Point3::from(o), dir.normalize());
            let delta = Dir3::from(delta);
            let moved = Shear::new(&ray).moved(delta);
            let want = Shear::new(&Ray::new(ray.origin + delta, ray.dir));
            prop_assert_eq!(moved.origin.map(f32::to_bits), want.origin.map(f32::to_bits));
            prop_assert_eq!(moved.k, want.k);
            prop_assert_eq!(moved.s.map(f32::to_bits), want.s.map(f32::to_bits));
        }

        // A packet answers exactly as the scalar test run lane by lane with a narrowing
        // range: same lane, same t, same barycentrics, bit for bit, for 1 to 4 triangles.
        // Rays aim at a point of one triangle, often exactly at a vertex (an edge function
        // of 0, which takes the exact path), from near and from far.
        #[test]
        fn packet_agrees_with_scalar(
            coords in proptest::collection::vec(-10.0f32..10.0, 9..=36),
            aim in 0usize..4, at_vertex in proptest::bool::ANY, u in 0.0f32..1.0,
            v in 0.0f32..1.0, dir in proptest::array::uniform3(-1.0f32..1.0),
            dist in 0.5f32..1e4,
        ) {
            let tris: Vec<Triangle> = coords
                .chunks_exact(9)
                .map(|c| tri([c[0], c[1], c[2]], [c[3], c[4], c[5]], [c[6], c[7], c[8]]))
                .collect();
            let dir = Dir3::from(dir);
            prop_assume!(dir.length() > 0.1);
            let dir = dir.normalize();
            let target_tri = &tris[aim % tris.len()];
            let target = if at_vertex {
                target_tri.v[0]
            } else {
                let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
                target_tri.point_at([1.0 - u - v, u, v])
            };
            let shear = Shear::new(&Ray::new(target - dist * dir, dir));
            let mut range = ALL;
            let mut scalar = None;
            for (lane, t) in tris.iter().enumerate() {
                if let Some((tt, b)) = t.intersect(&shear, range) {
                    range.max = tt;
                    scalar = Some((lane, tt, b));
                }
            }
            let packet = Triangle4::new(&tris);
            prop_assert_eq!(packet.intersect(&shear, ALL), scalar);
            prop_assert_eq!(packet.occludes(&shear, ALL), scalar.is_some());
            let short = Interval::new(0.0, 0.5 * dist);
            prop_assert_eq!(packet.occludes(&shear, short), tris.iter().any(|t| t.intersect(&shear, short).is_some()));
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
