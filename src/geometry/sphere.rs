//! Ray/sphere intersection that stays accurate for tiny and for distant spheres.

use crate::math::{Aabb, Dir3, Interval, Point3, Ray};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
