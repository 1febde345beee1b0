//! Packets of up to eight rays traced through the hierarchy together: each node's boxes and
//! each leaf's triangles and spheres are loaded once for the packet and tested against all
//! its rays at once, lane by lane in eight-wide registers where the CPU has AVX2
//! (`packet/avx2.rs`).
//!
//! Single-ray traversal is bound by the latency of one node load after another; a packet
//! of coherent rays (camera rays of neighbouring pixels) shares those loads. Each ray keeps
//! its own range, so the answers are the single-ray ones: the same nearest distance bit
//! for bit (the box, triangle and sphere arithmetic is the single-ray box test's,
//! [`Triangle::intersect`](crate::geometry::Triangle::intersect)'s and
//! [`Sphere::intersect`](crate::geometry::Sphere::intersect)'s, lane for lane), and
//! the same primitive unless two are hit at exactly that distance.
//! A packet enters a node when any of its live rays does; a ray rides along where it
//! missed, masked off.

use super::Bvh;
use crate::geometry::{Hit, TriangleAttributes};
use crate::math::RayLanes;
use crate::simd::set_lanes;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Rays in a packet: one AVX register of `f32` lanes.
pub const PACKET: usize = crate::simd::LANES;

impl Bvh {
    /// The nearest hit of each of up to [`PACKET`] rays with `t < t_max[i]`, in lane `i`
    /// (lanes past `rays` hold `None`): what [`Bvh::intersect`] finds for each, at the same
    /// distance. Traced together by the AVX2 kernel where the CPU has it, which also works
    /// out the hit records of packed shapes in lanes; one by one elsewhere. Coherent rays
    /// (neighbouring camera rays) gain most.
    ///
    /// # Panics
    /// If `t_max` is not as long as `rays` is.
    // A plain array filled in place: collected into an `ArrayVec`, the hits (most of a
    // kilobyte) were copied once more on the way out.
    pub fn intersect_packet(
        &self,
        rays: &RayLanes,
        t_max: &[f32],
        attributes: &[TriangleAttributes],
    ) -> [Option<Hit>; PACKET] {
        check(rays, t_max);
        let mut hits = [const { None }; PACKET];
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            let mut best = [const { None }; PACKET];
            let all = (1 << rays.count()) - 1;
            avx2::trace::<true>(avx, self, (rays, t_max, all), Some(&mut best));
            avx2::resolve(avx, rays, &best, attributes, &mut hits);
            return hits;
        }
        for (l, (hit, &t)) in hits.iter_mut().zip(t_max).enumerate() {
            *hit = self.intersect(&rays.ray(l), t, attributes);
        }
        hits
    }

    /// Whether anything blocks each of up to [`PACKET`] rays before `t_max[i]`:
    /// [`Bvh::occluded`] for each, traced as [`Bvh::intersect_packet`] traces them. Bit `i`
    /// of the answer is ray `i`'s.
    ///
    /// # Panics
    /// As [`Bvh::intersect_packet`].
    pub fn occluded_packet(&self, rays: &RayLanes, t_max: &[f32]) -> u32 {
        check(rays, t_max);
        self.occluded_lanes(rays, t_max, (1 << rays.count()) - 1)
    }

    /// [`Bvh::occluded_packet`] of the rays in the lanes of `lanes` (bit `i`: ray `i`),
    /// the others skipped and answered clear: for a packet whose rays were worked out in
    /// lanes, some of which have no ray to trace, with no gaps to close first.
    ///
    /// # Panics
    /// As [`Bvh::intersect_packet`], or if `lanes` names a lane past `rays`.
    pub fn occluded_lanes(&self, rays: &RayLanes, t_max: &[f32], lanes: u32) -> u32 {
        check(rays, t_max);
        assert!(lanes >> rays.count() == 0, "every lane traced holds a ray");
        if lanes == 0 {
            return 0;
        }
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            return avx2::trace::<false>(avx, self, (rays, t_max, lanes), None);
        }
        set_lanes(lanes)
            .map(|l| u32::from(self.occluded(&rays.ray(l), t_max[l])) << l)
            .sum()
    }
}

fn check(rays: &RayLanes, t_max: &[f32]) {
    assert!(
        rays.count() == t_max.len(),
        "a packet's rays each have their range"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::tests::mixed;
    use crate::bvh::Nearest;
    use crate::geometry::{Primitive, Shape, TexCoords, Triangle};
    use crate::math::{Dir3, Point2, Point3, Ray};
    use crate::sampling::rng::{hash_with, unit_pair};
    use crate::sampling::warp::Cone;

    /// A height field of `n` x `n` quads over [-8, 8]^2: neighbours share edges and
    /// vertices exactly, where rays tie and take the exact edge test. Material `1000 + i`
    /// marks triangle `i`.
    fn terrain(n: usize) -> (Vec<Primitive>, Vec<Point3>) {
        let p = |i: usize, j: usize| {
            let [h, _] = unit_pair(hash_with(21, (i * (n + 1) + j) as u64));
            let s = 16.0 / n as f32;
            Point3::new(i as f32 * s - 8.0, h - 4.0, j as f32 * s - 8.0)
        };
        let mut prims = Vec::new();
        let mut points = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
                for v in [[a, c, b], [a, d, c]] {
                    let id = 1000 + prims.len() as u32;
                    prims.push(Primitive::new(Shape::Triangle(Triangle { v }), id));
                }
                points.extend([a, 0.5 * (a + c), 0.5 * (a + b)]);
            }
        }
        (prims, points)
    }

    fn direction(k: u64) -> Dir3 {
        let [a, b] = unit_pair(hash_with(22, k));
        Cone { one_minus_cos: 2.0 }.sample((a, b).into())
    }

    /// Packets of 1 to 8 rays: camera-like bundles from one eye, random rays at random
    /// times, rays aimed exactly at the terrain's vertices and edge midpoints, rays whose
    /// largest direction components tie, or are zero or negative zero (where the shear
    /// picks its axes and the slabs their planes by the first of equals and by sign), and
    /// bundles from spread origins (through a lens to one focus, and from the terrain
    /// toward one light), which the kernel's packet bounds test as a whole.
    fn packets(targets: &[Point3]) -> Vec<Vec<Ray>> {
        let even = |x: f32, y: f32, z: f32| Dir3::new(x, y, z).normalize();
        let ties = [
            even(1.0, -1.0, 0.0),
            even(-1.0, -1.0, -1.0),
            even(0.0, -1.0, 1.0),
            even(-1.0, -1.0, 0.0),
            even(0.5, -1.0, -0.5),
            Dir3::new(0.0, -1.0, 0.0),
            Dir3::new(-0.0, -1.0, -0.0),
            even(1.0, -0.0, 1.0),
            Dir3::new(0.0, 0.0, -1.0),
        ];
        let mut out = Vec::new();
        for k in 0..1200u64 {
            let len = 1 + (k % PACKET as u64) as usize;
            let [ex, ey] = unit_pair(hash_with(23, k));
            let eye = Point3::new(ex * 30.0 - 15.0, 12.0, ey * 30.0 - 15.0);
            let rays = (0..len as u64).map(|l| {
                let key = k * 8 + l;
                let [time, _] = unit_pair(hash_with(24, key));
                let [dx, dz] = unit_pair(hash_with(26, key));
                let spread = Dir3::new(dx - 0.5, 0.0, dz - 0.5);
                match k % 6 {
                    3 => Ray::new(eye * 0.5, ties[(key % ties.len() as u64) as usize]),
                    4 => {
                        let (origin, focus) = (eye + spread, Point3::new(1.0, -3.0, 0.5));
                        Ray::new(origin, (focus - origin).normalize())
                    }
                    5 => {
                        let on = targets[(hash_with(27, k) % targets.len() as u64) as usize];
                        let origin = on + 0.3 * spread + Dir3::new(0.0, 1e-3, 0.0);
                        let light = Point3::new(3.0, 9.0, -2.0) + spread;
                        Ray::new(origin, (light - origin).normalize())
                    }
                    0 => {
                        let aim = Point3::new(l as f32 * 0.05, -2.0, (k % 7) as f32 * 0.05);
                        Ray::new(eye, (aim - eye).normalize())
                    }
                    1 => Ray::at_time(eye * 0.5, direction(key), time),
                    _ => {
                        let target = targets[(hash_with(25, key) % targets.len() as u64) as usize];
                        Ray::new(eye, (target - eye).normalize())
                    }
                }
            });
            out.push(rays.collect());
        }
        out
    }

    /// The AVX2 kernel against the single-ray traversal, closest and any hit (where this
    /// CPU has no AVX2, both sides are single rays and agree trivially).
    #[test]
    fn packets_agree_with_single_rays() {
        if Avx2::detect().is_none() {
            eprintln!("no AVX2 on this CPU: the packet kernel is not exercised");
        }
        let (mut prims, targets) = terrain(24);
        prims.extend(mixed(800));
        let bvh = Bvh::build(&prims, [0.0, 1.0]);
        let (mut tied, mut hits_seen) = (0, 0);
        for rays in packets(&targets) {
            let inf = vec![f32::INFINITY; rays.len()];
            let single: Vec<Option<Hit>> = rays
                .iter()
                .map(|r| bvh.intersect(r, f32::INFINITY, &[]))
                .collect();
            let in_lanes = RayLanes::of(&rays);
            let hits = bvh.intersect_packet(&in_lanes, &inf, &[]);
            for (i, (got, want)) in hits.iter().zip(&single).enumerate() {
                // The same distance bit for bit; the same surface unless two tie there.
                assert_eq!(got.map(|h| h.t), want.map(|h| h.t), "ray {i} of {rays:?}");
                if let (Some(g), Some(w)) = (got, want) {
                    hits_seen += 1;
                    if g.material != w.material {
                        assert!((g.point - w.point).length() < 1e-4 * (1.0 + g.t));
                        tied += 1;
                    }
                }
            }
            let past = &hits[rays.len()..];
            assert!(
                past.iter().all(Option::is_none),
                "lanes without a ray hold no hit"
            );
            // Shadow ranges: to half the nearest hit, exactly to it (which it does not
            // block: ranges are open), and past it.
            for f in [0.5f32, 1.0, 2.0] {
                let ends: Vec<f32> = single
                    .iter()
                    .map(|h| h.map_or(f32::INFINITY, |h| h.t * f))
                    .collect();
                let bits = bvh.occluded_packet(&in_lanes, &ends);
                for (i, r) in rays.iter().enumerate() {
                    assert_eq!(
                        bits >> i & 1 != 0,
                        bvh.occluded(r, ends[i]),
                        "ray {i}, x{f}"
                    );
                }
                assert_eq!(bits >> rays.len(), 0, "lanes without a ray stay clear");
                // Every other lane, then every third: the lanes skipped stay clear, the
                // others are answered as alone.
                for every in [2, 3] {
                    let some = (0..rays.len()).filter(|i| i % every == 1).map(|i| 1 << i);
                    let lanes: u32 = some.sum();
                    let masked = bvh.occluded_lanes(&in_lanes, &ends, lanes);
                    assert_eq!(masked, bits & lanes, "lanes {lanes:#b}, x{f}");
                }
            }
        }
        // Most rays hit something, and ties (on shared edges) are rare.
        assert!(hits_seen > 1500, "{hits_seen} hits");
        assert!(tied < hits_seen / 20, "{tied} ties in {hits_seen} hits");
    }

    /// Every bit of a hit record, for comparing paths exactly.
    fn bits(h: &Hit) -> Vec<u32> {
        let v = |p: Point3| [p.x, p.y, p.z].map(f32::to_bits);
        let uv = match h.uv {
            TexCoords::At(uv) => [1, uv.x.to_bits(), uv.y.to_bits()],
            TexCoords::Sphere => [2, 0, 0],
        };
        let flags = [
            u32::from(h.front_face),
            h.material,
            h.t.to_bits(),
            h.time.to_bits(),
        ];
        [v(h.point), v(h.normal), v(h.shading_normal)]
            .concat()
            .into_iter()
            .chain(uv)
            .chain(flags)
            .collect()
    }

    /// The kernel's hit records against `Nearest::hit`'s on the same nearest hits: packed
    /// triangles with and without vertex attributes (uvs, normals, both), packed spheres,
    /// moving shapes, and lanes that miss.
    #[test]
    fn a_packets_hit_records_are_each_hits_own() {
        let Some(avx) = Avx2::detect() else {
            eprintln!("no AVX2 on this CPU: the packet kernel is not exercised");
            return;
        };
        let (mut prims, targets) = terrain(24);
        let n = Dir3::new(0.3, 1.0, -0.2).normalize();
        let uvs = [
            Point2::new(0.1, 0.2),
            Point2::new(0.9, 0.3),
            Point2::new(0.4, 0.8),
        ];
        let attributes = [
            TriangleAttributes {
                uvs: Some(uvs),
                normals: None,
            },
            TriangleAttributes {
                uvs: None,
                normals: Some([n, -n, Dir3::Y]),
            },
            TriangleAttributes {
                uvs: Some(uvs),
                normals: Some([Dir3::Y, n, Dir3::X]),
            },
        ];
        for (i, p) in prims.iter_mut().enumerate().filter(|(i, _)| i % 5 < 3) {
            p.attributes = (i % 5) as u32;
        }
        // Fewer shapes over the terrain than above, so that rays reach it.
        prims.extend(mixed(120));
        let bvh = Bvh::build(&prims, [0.0, 1.0]);
        let mut kinds = [0; 4];
        for rays in packets(&targets) {
            let inf = vec![f32::INFINITY; rays.len()];
            let mut best = [const { None }; PACKET];
            let all = (1 << rays.len()) - 1;
            let lanes = RayLanes::of(&rays);
            avx2::trace::<true>(avx, &bvh, (&lanes, &inf, all), Some(&mut best));
            let mut hits = [const { None }; PACKET];
            avx2::resolve(avx, &lanes, &best, &attributes, &mut hits);
            for (l, (got, best)) in hits.iter().zip(&best).enumerate() {
                let want = best
                    .as_ref()
                    .map(|(raw, near)| near.hit(&rays[l], *raw, &attributes));
                assert_eq!(
                    got.as_ref().map(bits),
                    want.as_ref().map(bits),
                    "lane {l} of {rays:?}"
                );
                let kind = match best.as_ref().map(|(_, near)| near) {
                    None => 0,
                    Some(Nearest::Packed(p, lane)) => 1 + usize::from(p.attributes[*lane] < 3),
                    Some(Nearest::Sphere(..)) => 1,
                    Some(Nearest::Prim(_)) => 3,
                };
                kinds[kind] += 1;
            }
        }
        // Misses, lanes resolved in lanes, with attributes, and moving shapes all occur.
        assert!(kinds.iter().all(|&k| k > 100), "{kinds:?}");
    }

    #[test]
    fn an_empty_hierarchy_is_missed_by_every_lane() {
        let bvh = Bvh::build(&[], [0.0; 2]);
        let rays = RayLanes::of(&[Ray::new(Point3::ZERO, Dir3::X); 3]);
        let hits = bvh.intersect_packet(&rays, &[f32::INFINITY; 3], &[]);
        assert!(hits.iter().all(Option::is_none));
        assert_eq!(bvh.occluded_packet(&rays, &[1.0; 3]), 0);
    }
}
