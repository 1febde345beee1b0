//! Ray/sphere intersection that stays accurate for tiny and for distant spheres, one
//! sphere at a time or four at once.

use crate::math::{at_lane, Aabb, Dir3, Interval, Point3, Ray};
use glam::{BVec4A, Vec4};
use std::array;

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

/// A sphere by centre and radius (scene units, radius > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre.
    pub center: Point3,
    /// Radius, > 0.
    pub radius: f32,
}

impl Sphere {
    /// The sphere's bounding box.
    pub fn bounds(&self) -> Aabb {
        Aabb {
            min: self.center - Point3::splat(self.radius),
            max: self.center + Point3::splat(self.radius),
        }
    }

    /// The nearest ray parameter in `range` where the unit-direction `ray` meets the sphere.
    ///
    /// Follows Haines et al., "Precision Improvements for Ray/Sphere Intersection" (Ray
    /// Tracing Gems, 2019): the discriminant is formed as `r^2 - |f - (f.d) d|^2` (the
    /// squared distance of the closest approach), which does not cancel catastrophically
    /// when the sphere is small against its distance, and the roots come from the stable
    /// quadratic form `q` and `c / q`. Tangent rays (zero discriminant) count as misses.
    pub fn intersect(&self, ray: &Ray, range: Interval) -> Option<f32> {
        let f = ray.origin - self.center;
        let b = -f.dot(ray.dir);
        let closest = f + b * ray.dir;
        let r2 = self.radius * self.radius;
        let disc = r2 - closest.length_squared();
        if disc <= 0.0 {
            return None;
        }
        let c = f.length_squared() - r2;
        let q = b + disc.sqrt().copysign(b);
        let (t0, t1) = (c / q, q);
        let (near, far) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        [near, far].into_iter().find(|&t| range.contains(t))
    }

    /// The surface point nearest `p` (a hit point pulled back onto the sphere, which removes
    /// the error of `origin + t * dir`) and the outward unit normal there.
    pub fn surface_at(&self, p: Point3) -> (Point3, Dir3) {
        let n: Dir3 = (p - self.center).normalize();
        (self.center + self.radius * n, n)
    }
}

/// Four spheres in structure-of-arrays form, one per lane, tested against a ray at once
/// with exactly the arithmetic of [`Sphere::intersect`] (lane-wise IEEE operations in the
/// same order), so both give the same answer bit for bit. Fewer than four are padded with
/// spheres of radius 0, which no ray hits: their discriminant is never positive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere4 {
    center: [Vec4; 3],
    radius: Vec4,
}

impl Sphere4 {
    /// Packs one to four spheres.
    ///
    /// # Panics
    /// If `spheres` is empty or holds more than four.
    pub fn new(spheres: &[Sphere]) -> Self {
        assert!(
            (1..=4).contains(&spheres.len()),
            "a packet holds 1 to 4 spheres"
        );
        let lane = |l: usize| spheres.get(l).unwrap_or(&spheres[0]);
        let radius = |l: usize| spheres.get(l).map_or(0.0, |s| s.radius);
        Self {
            center: array::from_fn(|a| Vec4::from_array(array::from_fn(|l| lane(l).center[a]))),
            radius: Vec4::from_array(array::from_fn(radius)),
        }
    }

    /// The sphere in `lane` (radius 0 in a padding lane).
    pub fn lane(&self, lane: usize) -> Sphere {
        Sphere {
            center: Point3::from_array(self.center.each_ref().map(|axis| at_lane(axis, lane))),
            radius: at_lane(&self.radius, lane),
        }
    }

    /// The lanes that hold a sphere (bit `i`: lane `i`), not padding.
    #[inline]
    pub fn held(&self) -> u32 {
        self.radius.cmpgt(Vec4::ZERO).bitmask()
    }

    /// The nearest hit in `range`: its lane and ray parameter. Ties go to the lowest lane,
    /// as when the four are tested one by one with a narrowing range.
    #[inline]
    pub fn intersect(&self, ray: &Ray, range: Interval) -> Option<(usize, f32)> {
        let (t, hit) = self.lanes(ray, range);
        if !hit.any() {
            return None;
        }
        let t = Vec4::select(hit, t, Vec4::INFINITY);
        let nearest = t.min_element();
        let lane = t.cmpeq(Vec4::splat(nearest)).bitmask().trailing_zeros() as usize;
        Some((lane, nearest))
    }

    /// Whether any of the four is hit in `range`.
    #[inline]
    pub fn occludes(&self, ray: &Ray, range: Interval) -> bool {
        self.lanes(ray, range).1.any()
    }

    /// Each lane's [`Sphere::intersect`]: the ray parameter, where the mask is set.
    #[inline(always)]
    fn lanes(&self, ray: &Ray, range: Interval) -> (Vec4, BVec4A) {
        let [cx, cy, cz] = self.center;
        let (o, d) = (ray.origin, ray.dir);
        let [dx, dy, dz] = [d.x, d.y, d.z].map(Vec4::splat);
        let f = [
            Vec4::splat(o.x) - cx,
            Vec4::splat(o.y) - cy,
            Vec4::splat(o.z) - cz,
        ];
        // glam's scalar dot product sums x, y, then z: so do these.
        let b = -(f[0] * dx + f[1] * dy + f[2] * dz);
        let closest = [f[0] + b * dx, f[1] + b * dy, f[2] + b * dz];
        let r2 = self.radius * self.radius;
        let disc =
            r2 - (closest[0] * closest[0] + closest[1] * closest[1] + closest[2] * closest[2]);
        let c = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) - r2;
        // NaN where the discriminant is negative: those lanes are masked off below.
        let q = b + disc.sqrt().copysign(b);
        let (t0, t1) = (c / q, q);
        let ordered = t0.cmple(t1);
        let near = Vec4::select(ordered, t0, t1);
        let far = Vec4::select(ordered, t1, t0);
        let (min, max) = (Vec4::splat(range.min), Vec4::splat(range.max));
        let inside = |t: Vec4| t.cmpgt(min) & t.cmplt(max);
        let (near_in, far_in) = (inside(near), inside(far));
        let t = Vec4::select(near_in, near, far);
        (t, disc.cmpgt(Vec4::ZERO) & (near_in | far_in))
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

    #[test]
    fn hits_front_then_back() {
        let s = Sphere {
            center: Point3::new(0.0, 0.0, -5.0),
            radius: 1.0,
        };
        let ray = Ray::new(Point3::ZERO, -Dir3::Z);
        assert_eq!(s.intersect(&ray, ALL), Some(4.0));
        assert_eq!(
            s.intersect(&ray, Interval::new(4.5, f32::INFINITY)),
            Some(6.0)
        );
        assert_eq!(s.intersect(&ray, Interval::new(0.0, 3.9)), None);
    }

    #[test]
    fn tiny_distant_sphere_is_still_hit_accurately() {
        // A 1 mm sphere 1e4 units away: the textbook b^2 - 4ac form loses all digits here.
        let s = Sphere {
            center: Point3::new(0.0, 0.0, -1e4),
            radius: 1e-3,
        };
        let ray = Ray::new(Point3::ZERO, -Dir3::Z);
        let t = s
            .intersect(&ray, ALL)
            .expect("the sphere is straight ahead");
        assert!((t - (1e4 - 1e-3)).abs() < 2e-3, "t = {t}");
        let off = Ray::new(Point3::new(2e-3, 0.0, 0.0), -Dir3::Z);
        assert_eq!(s.intersect(&off, ALL), None);
    }

    #[test]
    fn tangent_and_inside_rays() {
        let s = Sphere {
            center: Point3::ZERO,
            radius: 1.0,
        };
        let tangent = Ray::new(Point3::new(1.0, 0.0, 5.0), -Dir3::Z);
        assert_eq!(s.intersect(&tangent, ALL), None);
        let inside = Ray::new(Point3::ZERO, Dir3::X);
        assert_eq!(s.intersect(&inside, ALL), Some(1.0));
    }

    proptest! {
        // A packet answers exactly as the scalar test run sphere by sphere with a
        // narrowing range: same lane, same t, bit for bit, for 1 to 4 spheres, with rays
        // aimed at a sphere's centre or rim, from outside and inside, near and far.
        #[test]
        fn packet_agrees_with_scalar(
            spheres in proptest::collection::vec(
                (proptest::array::uniform3(-20.0f32..20.0), 1e-3f32..5.0), 1..=4),
            aim in 0usize..4, offset in proptest::array::uniform3(-1.5f32..1.5),
            dir in proptest::array::uniform3(-1.0f32..1.0), dist in 0.0f32..1e3,
            lo in 0.0f32..10.0,
        ) {
            let spheres: Vec<Sphere> = spheres
                .iter()
                .map(|&(c, radius)| Sphere { center: c.into(), radius })
                .collect();
            let dir = Dir3::from(dir);
            prop_assume!(dir.length() > 0.1);
            let dir = dir.normalize();
            let s = &spheres[aim % spheres.len()];
            let target = s.center + s.radius * Point3::from(offset);
            let ray = Ray::new(target - dist * dir, dir);
            for range in [ALL, Interval::new(lo, f32::INFINITY), Interval::new(0.0, 0.5 * dist)] {
                let mut narrowing = range;
                let mut scalar = None;
                for (lane, sphere) in spheres.iter().enumerate() {
                    if let Some(t) = sphere.intersect(&ray, narrowing) {
                        narrowing.max = t;
                        scalar = Some((lane, t));
                    }
                }
                let packet = Sphere4::new(&spheres);
                prop_assert_eq!(packet.intersect(&ray, range), scalar);
                prop_assert_eq!(packet.occludes(&ray, range), scalar.is_some());
            }
        }
    }

    #[test]
    fn padding_lanes_are_never_hit() {
        let s = Sphere {
            center: Point3::ZERO,
            radius: 1.0,
        };
        let packet = Sphere4::new(&[s]);
        assert_eq!(packet.lane(0), s);
        assert_eq!(packet.lane(3).radius, 0.0);
        // Only lane 0 holds a sphere; three spheres fill lanes 0 to 2.
        assert_eq!(packet.held(), 0b1);
        assert_eq!(Sphere4::new(&[s; 3]).held(), 0b111);
        // Straight through the centre, which the padding lanes share: only lane 0 is hit.
        let ray = Ray::new(Point3::new(0.0, 0.0, 5.0), -Dir3::Z);
        assert_eq!(packet.intersect(&ray, ALL), Some((0, 4.0)));
        let past = Interval::new(4.5, f32::INFINITY);
        assert_eq!(packet.intersect(&ray, past), Some((0, 6.0)));
        let beyond = Interval::new(6.5, f32::INFINITY);
        assert_eq!(
            packet.intersect(&ray, beyond),
            None,
            "no radius-0 hit at t = 5"
        );
    }
}
