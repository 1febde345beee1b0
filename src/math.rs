//! Small value types of the geometry: glam aliases with meaning, rays (one at a time and
//! in lanes), t-intervals, boxes and orthonormal frames. Everything is `f32`; robustness at
//! large coordinates comes from careful intersection code and ray offsetting
//! ([`offset_ray_origin`]), not from `f64`.

use crate::simd::LANES;
use glam::Vec4;

/// A position in world space (scene units).
pub type Point3 = glam::Vec3;
/// A direction or displacement; unit length wherever a function says "unit".
pub type Dir3 = glam::Vec3;
/// A 2D point, used for sample positions in `[0, 1)^2` and texture coordinates.
pub type Point2 = glam::Vec2;

/// A half-line `origin + t * dir`, `t` in scene units when `dir` has unit length, that sees
/// the scene as it is at `time` (scene time units; moving primitives are displaced by
/// `velocity * time`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Where the ray starts.
    pub origin: Point3,
    /// Direction of travel, unit length.
    pub dir: Dir3,
    /// The instant the ray samples.
    pub time: f32,
}

impl Ray {
    /// A ray from `origin` along the unit direction `dir`, at time 0.
    pub fn new(origin: Point3, dir: Dir3) -> Self {
        Self::at_time(origin, dir, 0.0)
    }

    /// A ray from `origin` along the unit direction `dir`, at `time`.
    pub fn at_time(origin: Point3, dir: Dir3, time: f32) -> Self {
        Self { origin, dir, time }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Point3 {
        self.origin + t * self.dir
    }
}

/// Lane `i` (0 to 3) of `v`. glam indexes its SIMD vectors through a `match`, which
/// compiles to a jump table: where the lane changes from one call to the next (the child a
/// ray enters, the triangle it hits), an indirect branch that callgrind's branch model
/// mispredicted 60 to 70% of the time on single rays. As an array it is one indexed load.
#[inline(always)]
pub fn at_lane(v: &Vec4, i: usize) -> f32 {
    let lanes: &[f32; 4] = v.as_ref();
    lanes[i]
}

/// `len`, the count of a packet's rays, checked.
///
/// # Panics
/// If `len` is 0 or over [`LANES`].
pub fn packet_len(len: usize) -> usize {
    assert!(
        (1..=LANES).contains(&len),
        "a packet holds 1 to {LANES} rays"
    );
    len
}

/// Up to [`LANES`] rays field by field, each component in lanes (lane `i`: ray `i`): the
/// layout in which the packet kernels make rays (camera and shadow rays) and read them (the
/// packet walk, the lights seen), so that no kernel gathers eight rays' fields one by one
/// into its registers, nor scatters them back. Lanes past [`RayLanes::count`] (and any a
/// caller leaves without a ray) hold values no one reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayLanes {
    /// Origins' x, y and z.
    pub origin: [[f32; LANES]; 3],
    /// Unit directions' x, y and z.
    pub dir: [[f32; LANES]; 3],
    /// Instants.
    pub time: [f32; LANES],
    /// The rays: lanes `0..len`, 1 to [`LANES`] of them.
    len: usize,
}

impl RayLanes {
    /// `len` rays with every lane zero, to be filled in.
    ///
    /// # Panics
    /// If `len` is 0 or over [`LANES`].
    pub fn new(len: usize) -> Self {
        Self {
            origin: [[0.0; LANES]; 3],
            dir: [[0.0; LANES]; 3],
            time: [0.0; LANES],
            len: packet_len(len),
        }
    }

    /// The rays of `rays`, 1 to [`LANES`] of them, in lanes.
    pub fn of(rays: &[Ray]) -> Self {
        let mut lanes = Self::new(rays.len());
        for (l, ray) in rays.iter().enumerate() {
            lanes.set(l, ray);
        }
        lanes
    }

    /// How many rays there are.
    pub fn count(&self) -> usize {
        self.len
    }

    /// Ray `l`.
    #[inline(always)]
    pub fn ray(&self, l: usize) -> Ray {
        let at = |v: &[[f32; LANES]; 3]| Point3::new(v[0][l], v[1][l], v[2][l]);
        Ray::at_time(at(&self.origin), at(&self.dir), self.time[l])
    }

    /// Lane `l` set to `ray`.
    #[inline(always)]
    pub fn set(&mut self, l: usize, ray: &Ray) {
        for c in 0..3 {
            self.origin[c][l] = ray.origin[c];
            self.dir[c][l] = ray.dir[c];
        }
        self.time[l] = ray.time;
    }
}

/// Up to [`LANES`] 2D points by component (lane `i`: point `i`): the layout in which a
/// packet's sample points are drawn ([`crate::sampling::SamplerPacket::get`]) and read by
/// the kernels that warp them, so that none gathers eight points' coordinates one by one.
/// How many lanes hold points is the caller's to know.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point2Lanes {
    /// The points' x.
    pub x: [f32; LANES],
    /// The points' y.
    pub y: [f32; LANES],
}

impl Point2Lanes {
    /// The points `points` (at most [`LANES`]) in lanes; lanes past them hold the origin.
    pub fn of(points: &[Point2]) -> Self {
        let mut lanes = Self::default();
        for (l, &p) in points.iter().enumerate() {
            lanes.set(l, p);
        }
        lanes
    }

    /// Every lane holding `p`.
    pub fn splat(p: Point2) -> Self {
        Self {
            x: [p.x; LANES],
            y: [p.y; LANES],
        }
    }

    /// Point `l`.
    #[inline(always)]
    pub fn get(&self, l: usize) -> Point2 {
        Point2::new(self.x[l], self.y[l])
    }

    /// Lane `l` set to `p`.
    #[inline(always)]
    pub fn set(&mut self, l: usize, p: Point2) {
        self.x[l] = p.x;
        self.y[l] = p.y;
    }
}

/// An open interval of ray parameters `(min, max)` in which hits count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Hits at or below this parameter are ignored.
    pub min: f32,
    /// Hits at or beyond this parameter are ignored.
    pub max: f32,
}

impl Interval {
    /// The interval `(min, max)`.
    pub fn new(min: f32, max: f32) -> Self {
        Self { min, max }
    }

    /// Whether `t` lies strictly inside.
    pub fn contains(&self, t: f32) -> bool {
        t > self.min && t < self.max
    }
}

/// Axis-aligned bounding box. The empty box has `min = +inf`, `max = -inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Point3,
    /// Upper corner.
    pub max: Point3,
}

impl Aabb {
    /// The empty box, identity of [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb {
        min: Point3::splat(f32::INFINITY),
        max: Point3::splat(f32::NEG_INFINITY),
    };

    /// The smallest box holding both boxes.
    pub fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// The smallest box holding this box and a point.
    pub fn grow(self, p: Point3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Centre of the box.
    pub fn centroid(&self) -> Point3 {
        0.5 * (self.min + self.max)
    }

    /// Surface area, 0 for an empty box.
    pub fn area(&self) -> f32 {
        let e = (self.max - self.min).max(Point3::ZERO);
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }
}

/// A right-handed orthonormal basis whose `z` axis is a given unit vector.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// First tangent.
    pub x: Dir3,
    /// Second tangent.
    pub y: Dir3,
    /// The axis the frame was built around.
    pub z: Dir3,
}

impl Frame {
    /// A frame around the unit vector `z` (Duff et al. 2017, branchless and continuous
    /// except across `z.z = 0` sign changes).
    pub fn from_z(z: Dir3) -> Self {
        let sign = 1.0f32.copysign(z.z);
        let a = -1.0 / (sign + z.z);
        let b = z.x * z.y * a;
        let x = Dir3::new(1.0 + sign * z.x * z.x * a, sign * b, -sign * z.x);
        let y = Dir3::new(b, sign + z.y * z.y * a, -z.y);
        Self { x, y, z }
    }

    /// Transforms local coordinates to world coordinates.
    pub fn to_world(&self, v: Dir3) -> Dir3 {
        v.x * self.x + v.y * self.y + v.z * self.z
    }
}

/// Moves a surface point `p` off the surface along the geometric normal `n` (pointing to
/// the side the new ray leaves into) far enough that the new ray cannot hit the same
/// surface again through rounding, at any scale of coordinates.
///
/// This is the integer-ulp offset of Wächter and Binder ("A Fast and Robust Method for
/// Avoiding Self-Intersection", Ray Tracing Gems, 2019): away from the origin the offset is
/// a fixed number of ulps of each coordinate, so it scales with the coordinates' own
/// rounding error; near the origin, where ulps vanish, a small absolute offset takes over.
pub fn offset_ray_origin(p: Point3, n: Dir3) -> Point3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let step = |p: f32, n: f32| {
        let of_i = (INT_SCALE * n) as i32;
        let bits = p.to_bits() as i32;
        let moved = f32::from_bits(bits.wrapping_add(if p < 0.0 { -of_i } else { of_i }) as u32);
        if p.abs() < ORIGIN {
            p + FLOAT_SCALE * n
        } else {
            moved
        }
    };
    Point3::new(step(p.x, n.x), step(p.y, n.y), step(p.z, n.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lane_is_read_by_its_index() {
        // Distinct bit patterns, a signed zero among them, so that no lane can stand in for
        // another.
        let v = Vec4::new(-0.0, 1.5, f32::MIN_POSITIVE, -7.25);
        for (i, want) in [-0.0f32, 1.5, f32::MIN_POSITIVE, -7.25]
            .into_iter()
            .enumerate()
        {
            assert_eq!(at_lane(&v, i).to_bits(), want.to_bits(), "lane {i}");
        }
    }

    #[test]
    fn rays_in_lanes_are_the_rays_put_there() {
        let ray = |i: usize| {
            let f = i as f32;
            Ray::at_time(
                Point3::new(f, -f, 0.5 * f),
                Dir3::new(0.0, -0.0, 1.0 + f),
                f,
            )
        };
        let rays: Vec<Ray> = (0..5).map(ray).collect();
        let lanes = RayLanes::of(&rays);
        assert_eq!(lanes.count(), 5);
        for (l, r) in rays.iter().enumerate() {
            // Bit for bit, the signed zero included.
            let bits = |r: Ray| [r.origin, r.dir].map(|v| v.to_array().map(f32::to_bits));
            assert_eq!(bits(lanes.ray(l)), bits(*r), "lane {l}");
            assert_eq!(lanes.ray(l).time, r.time);
        }
        // One lane set, the others kept.
        let mut changed = lanes;
        changed.set(2, &ray(7));
        assert_eq!(changed.ray(2), ray(7));
        assert_eq!(changed.ray(3), ray(3));
        for len in [0, LANES + 1] {
            assert!(
                std::panic::catch_unwind(|| RayLanes::new(len)).is_err(),
                "{len}"
            );
        }
    }

    #[test]
    fn points_in_lanes_are_the_points_put_there() {
        let points: Vec<Point2> = (0..3)
            .map(|i| Point2::new(i as f32, -0.0 - i as f32))
            .collect();
        let lanes = Point2Lanes::of(&points);
        for (l, p) in points.iter().enumerate() {
            // Bit for bit, the signed zero included.
            assert_eq!(
                lanes.get(l).to_array().map(f32::to_bits),
                p.to_array().map(f32::to_bits)
            );
        }
        assert!((3..LANES).all(|l| lanes.get(l) == Point2::ZERO));
        let mut changed = lanes;
        changed.set(1, Point2::new(5.0, 6.0));
        assert_eq!(
            (changed.get(1), changed.get(2)),
            (Point2::new(5.0, 6.0), points[2])
        );
        let half = Point2Lanes::splat(Point2::splat(0.5));
        assert!((0..LANES).all(|l| half.get(l) == Point2::splat(0.5)));
    }

    #[test]
    fn frame_is_orthonormal_for_all_octants() {
        for z in [
            Dir3::Z,
            -Dir3::Z,
            Dir3::X,
            Dir3::new(1.0, -2.0, 0.5).normalize(),
            Dir3::new(-0.3, 0.1, -0.9).normalize(),
        ] {
            let f = Frame::from_z(z);
            assert!((f.x.length() - 1.0).abs() < 1e-5);
            assert!((f.y.length() - 1.0).abs() < 1e-5);
            assert!(f.x.dot(f.y).abs() < 1e-5 && f.x.dot(z).abs() < 1e-5);
            assert!((f.x.cross(f.y) - z).length() < 1e-5, "right-handed");
        }
    }

    #[test]
    fn offset_moves_to_the_normal_side_at_every_scale() {
        let n = Dir3::new(0.3, -0.5, 0.8).normalize();
        for scale in [0.0, 1e-8, 1e-3, 1.0, 1e3, 1e6, 1e8] {
            let p = Point3::new(scale, -scale, 0.5 * scale);
            let q = offset_ray_origin(p, n);
            assert!(
                (q - p).dot(n) > 0.0,
                "scale {scale}: offset must leave along n"
            );
            assert!(q.is_finite());
        }
    }

    #[test]
    fn aabb_area_of_empty_box_is_zero() {
        assert_eq!(Aabb::EMPTY.area(), 0.0);
        let b = Aabb::EMPTY.grow(Point3::ZERO).grow(Point3::ONE);
        assert_eq!(b.area(), 6.0);
    }
}
