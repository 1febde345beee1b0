//! Sphere lights: uniform emitters sampled over the cone of directions they subtend (the
//! whole sphere of directions from inside).
//!
//! Scene block:
//! ```toml
//! [[lights]]
//! name = "key"        # optional; the previewer keeps a user's radius by it on reload
//! center = [2.0, 5.0, 3.0]
//! radius = 0.5        # scene units; 0 = point light
//! color = [1.0, 1.0, 1.0]
//! intensity = 60.0    # radiant intensity, W/sr
//! ```
//! A light of radius `r` emits the uniform radiance `color * intensity / (pi r^2)` from its
//! surface, so its power (and the irradiance it gives at distance `d`, `intensity / d^2`
//! for a light overhead) does not depend on `r`.

use crate::color::Rgb;
use crate::geometry::Sphere;
use crate::math::{Dir3, Frame, Interval, Point2, Point2Lanes, Point3, Ray, RayLanes};
use crate::sampling::warp::Cone;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;
use crate::simd::LANES;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// How shadow rays pick their point on a light (`[render] light_sampling`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum LightSampling {
    /// Directions uniform in the cone the sphere subtends ([`SphereLight::sample`]).
    #[default]
    Cone,
    /// The 1984 paper's way: points on the sphere's surface drawn by polar and azimuth
    /// angle, weighted by their cosine and distance ([`SphereLight::sample_surface`]).
    Surface,
}

impl LightSampling {
    /// Every method with its scene-file name.
    pub const ALL: [(LightSampling, &'static str); 2] = [
        (LightSampling::Cone, "cone"),
        (LightSampling::Surface, "surface"),
    ];

    /// The scene-file name.
    pub fn name(self) -> &'static str {
        crate::names::name_in(&Self::ALL, self)
    }

    /// The method of a scene-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        crate::names::find_in(&Self::ALL, name)
    }
}

/// A validated sphere light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereLight {
    /// Centre.
    pub center: Point3,
    /// Radius, >= 0 (0 = point light, which camera and reflection rays cannot see).
    pub radius: f32,
    /// `color * intensity`: radiant intensity per channel, W/sr.
    pub intensity: Rgb,
}

/// A direction towards a light from a shading point, for one shadow ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the shading point to the sampled point of the light.
    pub dir: Dir3,
    /// Distance to that point: the shadow ray's extent.
    pub distance: f32,
    /// Radiance divided by the direction's pdf: `L_e * solid angle`, which for a light far
    /// away or of radius 0 is `intensity / d^2`.
    pub weight: Rgb,
    /// The direction's density by solid angle (infinite for a point light), for weighing
    /// it against another way of finding the light (multiple importance sampling).
    pub pdf: f32,
}

/// Up to [`LANES`] light samples, lane by lane: [`LightSample`]'s fields, component by
/// component, in arrays.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightSamples {
    /// The unit directions' components.
    pub dir: [[f32; LANES]; 3],
    /// The shadow rays' extents.
    pub distance: [f32; LANES],
    /// The weights' channels.
    pub weight: [[f32; LANES]; 3],
    /// The directions' densities by solid angle.
    pub pdf: [f32; LANES],
    /// Bit `i` set where lane `i` holds a sample; the other lanes' fields mean nothing.
    pub some: u32,
}

impl LightSamples {
    /// Lane `l`'s sample, where it holds one.
    pub fn get(&self, l: usize) -> Option<LightSample> {
        (self.some >> l & 1 != 0).then(|| LightSample {
            dir: Dir3::new(self.dir[0][l], self.dir[1][l], self.dir[2][l]),
            distance: self.distance[l],
            weight: Rgb::new(self.weight[0][l], self.weight[1][l], self.weight[2][l]),
            pdf: self.pdf[l],
        })
    }

    /// Puts `s` in lane `l`.
    fn set(&mut self, l: usize, s: LightSample) {
        for c in 0..3 {
            self.dir[c][l] = s.dir[c];
            self.weight[c][l] = s.weight[c];
        }
        self.distance[l] = s.distance;
        self.pdf[l] = s.pdf;
        self.some |= 1 << l;
    }
}

impl SphereLight {
    /// Emitted radiance of the surface (zero for a point light, which has no surface). A
    /// radius so small that the radiance overflows (the scene loader refuses one, a slider
    /// can reach one) acts as the limit it tends to, a point light, which no ray sees.
    pub fn radiance(&self) -> Rgb {
        let l = self.surface_radiance();
        if l.is_finite() {
            l
        } else {
            Rgb::ZERO
        }
    }

    /// `intensity / (pi r^2)`, unchecked: infinite or NaN for radius 0.
    pub fn surface_radiance(&self) -> Rgb {
        self.intensity / (std::f32::consts::PI * self.radius * self.radius)
    }

    /// Samples a direction uniformly within the cone the light subtends from `p`, using the
    /// 2D sample `u`.
    ///
    /// Uniform in the cone, not on the sphere's surface: every direction hits the visible
    /// cap, and stratified `u` stays stratified in solid angle. From inside the light the
    /// cone construction breaks (`r / d > 1`); there every direction meets the surface,
    /// which rays see from inside as from outside, so the whole sphere of directions is
    /// sampled and the irradiance is `pi L_e`, the limit of `pi L_e (r / d)^2` at `d = r`.
    /// A point light gives nothing at its own centre (`None`).
    // Inlined (with `sample_by`) into the shadow-ray loop: returned through memory, the
    // sample's direction was written four bytes at a time and read back eight, which stalls
    // store forwarding.
    #[inline(always)]
    pub fn sample(&self, p: Point3, u: Point2) -> Option<LightSample> {
        let to_center = self.center - p;
        let d2 = to_center.length_squared();
        let d = d2.sqrt();
        let r = self.radius;
        let (axis, cone, weight) = if d >= r && d > 0.0 {
            let cone = Cone::subtended_by_sphere(r, d2);
            // L_e * solid angle = I / (pi r^2) * 2 pi (1 - cos) = 2 I / (d^2 (1 + cos)),
            // written without dividing by r so that r = 0 is the point light exactly.
            let weight = self.intensity * (2.0 / (d2 * (1.0 + cone.cos_max())));
            (to_center / d, cone, weight)
        } else {
            // L_e * 4 pi; not finite only for a radius whose radiance overflows.
            let weight = self.intensity * (4.0 / (r * r));
            if !weight.is_finite() {
                return None;
            }
            (Dir3::Z, Cone::from_half_angle(std::f32::consts::PI), weight)
        };
        let local = cone.sample(u);
        // An orthonormal frame keeps the unit sample unit to a few ulp: normalising again
        // would put a square root and a division on the shadow ray's critical path.
        let dir = Frame::from_z(axis).to_world(local);
        let distance = if d >= r {
            // Where the direction at angle theta off the axis meets the near side, without a
            // general ray-sphere test: d cos(theta) - sqrt(r^2 - d^2 sin^2(theta)), the sine
            // from the sample's own x and y (no cancellation in tiny cones). At the cone's rim
            // the root may come out negative by rounding: the point of closest approach then.
            // From a point on the surface itself the near root is 0: the far one is meant.
            let sin2 = local.x * local.x + local.y * local.y;
            let root = (r * r - d * d * sin2).max(0.0).sqrt();
            let near = d * local.z - root;
            if near > 0.0 {
                near
            } else {
                (d * local.z + root).max(0.0)
            }
        } else {
            let sphere = Sphere {
                center: self.center,
                radius: r,
            };
            let ray = Ray::new(p, dir);
            sphere
                .intersect(&ray, Interval::new(0.0, f32::INFINITY))
                .unwrap_or_else(|| to_center.dot(dir).max(0.0))
        };
        Some(LightSample {
            dir,
            distance,
            weight,
            pdf: 1.0 / cone.solid_angle(),
        })
    }

    /// [`Self::sample_by`] from the points `p[i]` of the lanes `i` in `lanes`, with the 2D
    /// samples `u[i]`: the same samples bit for bit, in lane `i` of the answer. Cone samples
    /// are worked out eight at a time where the CPU has AVX2, where one at a time each
    /// waited on its own chain of square roots and divisions. The answer stays in lanes, as
    /// the shadow rays' tests that follow work on it.
    pub fn sample_packet(
        &self,
        method: LightSampling,
        p: &[Point3; LANES],
        u: &Point2Lanes,
        lanes: u32,
    ) -> LightSamples {
        let mut out = LightSamples::default();
        #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
        let mut one_by_one = lanes;
        #[cfg(target_arch = "x86_64")]
        if let (LightSampling::Cone, Some(avx)) = (method, Avx2::detect()) {
            let s = avx2::sample(avx, self, p, u);
            let cone = s.cone & lanes;
            out.dir = s.dir;
            out.distance = s.distance;
            out.pdf = s.pdf;
            // `sample`'s `intensity * factor`, channel by channel.
            for (w, i) in out.weight.iter_mut().zip(self.intensity.to_array()) {
                for (w, f) in w.iter_mut().zip(s.factor) {
                    *w = i * f;
                }
            }
            out.some = cone;
            one_by_one &= !cone;
        }
        for l in (0..LANES).filter(|l| one_by_one >> l & 1 != 0) {
            if let Some(s) = self.sample_by(method, p[l], u.get(l)) {
                out.set(l, s);
            }
        }
        out
    }

    /// A shadow ray's direction by `method`: [`Self::sample`] or [`Self::sample_surface`].
    #[inline(always)]
    pub fn sample_by(&self, method: LightSampling, p: Point3, u: Point2) -> Option<LightSample> {
        match method {
            LightSampling::Cone => self.sample(p, u),
            LightSampling::Surface => self.sample_surface(p, u),
        }
    }

    /// The paper's method: a point on the sphere at polar angle `pi u.x` (from the axis
    /// towards `p`) and azimuth `2 pi u.y`, uniform in both angles, so of density
    /// `1 / (2 pi^2 r^2 sin(theta))` by area. The estimate of `L_e cos_q / d^2` over that
    /// density is `2 pi I sin(theta) cos_q / d^2`, with `cos_q` the cosine at the light's
    /// surface; points on the far side (`cos_q <= 0`) are hidden by the light itself and
    /// give `None`. Unbiased, but every sample off the visible cap is wasted and the visible
    /// cap is covered unevenly: the noise `penumbra chart --compare light-sampling` shows.
    /// A point light, and a point inside the light, are sampled as by [`Self::sample`].
    pub fn sample_surface(&self, p: Point3, u: Point2) -> Option<LightSample> {
        let to_p = p - self.center;
        let d_center = to_p.length();
        if self.radius == 0.0 || d_center < self.radius {
            return self.sample(p, u);
        }
        let theta = std::f32::consts::PI * u.x;
        let phi = std::f32::consts::TAU * u.y;
        let (sin_t, cos_t) = theta.sin_cos();
        let normal = Frame::from_z(to_p / d_center)
            .to_world(Dir3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t))
            .normalize();
        let to_q = self.center + self.radius * normal - p;
        let distance = to_q.length();
        let dir = to_q / distance;
        let cos_q = -dir.dot(normal);
        if cos_q <= 0.0 || distance <= 0.0 {
            return None;
        }
        let weight =
            self.intensity * (std::f32::consts::TAU * sin_t * cos_q / (distance * distance));
        Some(LightSample {
            dir,
            distance,
            weight,
            pdf: self.surface_pdf(sin_t, cos_q, distance),
        })
    }

    /// The density by solid angle of a surface sample at polar angle `theta` (its sine),
    /// seen at `distance` under the cosine `cos_q`: `d^2 / (cos_q 2 pi^2 r^2 sin(theta))`.
    fn surface_pdf(&self, sin_t: f32, cos_q: f32, distance: f32) -> f32 {
        let pi = std::f32::consts::PI;
        distance * distance / (cos_q * 2.0 * pi * pi * self.radius * self.radius * sin_t)
    }

    /// The density by solid angle with which `method` picks `dir` from `p`, for a `dir`
    /// that meets the light first at `distance`.
    pub fn pdf(&self, method: LightSampling, p: Point3, dir: Dir3, distance: f32) -> f32 {
        let to_p = p - self.center;
        let d2 = to_p.length_squared();
        let d = d2.sqrt();
        if method == LightSampling::Cone || self.radius == 0.0 || d < self.radius {
            let cone = if d >= self.radius && d > 0.0 {
                Cone::subtended_by_sphere(self.radius, d2)
            } else {
                Cone::from_half_angle(std::f32::consts::PI)
            };
            return 1.0 / cone.solid_angle();
        }
        let normal = ((p + dir * distance) - self.center) / self.radius;
        let cos_t = normal.dot(to_p / d).clamp(-1.0, 1.0);
        let sin_t = (1.0 - cos_t * cos_t).sqrt();
        self.surface_pdf(sin_t, -dir.dot(normal), distance)
    }

    /// The ray parameter in `range` where `ray` meets the light's surface.
    pub fn intersect(&self, ray: &Ray, range: Interval) -> Option<f32> {
        if self.radius <= 0.0 {
            return None;
        }
        Sphere {
            center: self.center,
            radius: self.radius,
        }
        .intersect(ray, range)
    }
}

/// The nearest of `lights` that `ray` meets before `t_max`: its ray parameter and index.
pub fn nearest(lights: &[SphereLight], ray: &Ray, t_max: f32) -> Option<(f32, usize)> {
    let mut best: Option<(f32, usize)> = None;
    for (i, light) in lights.iter().enumerate() {
        let limit = best.map_or(t_max, |b| b.0);
        if let Some(t) = light.intersect(ray, Interval::new(0.0, limit)) {
            best = Some((t, i));
        }
    }
    best
}

/// [`nearest`] for each of up to [`LANES`] rays, with its own `t_max[i]`: the same answers
/// bit for bit, in lane `i` (lanes past `rays` hold `None`), each light tested against all
/// the rays at once where the CPU has AVX2.
///
/// # Panics
/// If `t_max` is not as long as `rays` is.
pub fn nearest_packet(
    lights: &[SphereLight],
    rays: &RayLanes,
    t_max: &[f32],
) -> [Option<(f32, usize)>; LANES] {
    assert!(
        rays.count() == t_max.len(),
        "a packet's rays each have their range"
    );
    #[cfg(target_arch = "x86_64")]
    if let Some(avx) = Avx2::detect() {
        return avx2::nearest(avx, lights, rays, t_max);
    }
    let mut seen = [None; LANES];
    for (l, (seen, &t)) in seen.iter_mut().zip(t_max).enumerate() {
        *seen = nearest(lights, &rays.ray(l), t);
    }
    seen
}

#[cfg(test)]
mod tests {
    use super::*;

    fn light(radius: f32) -> SphereLight {
        SphereLight {
            center: Point3::new(0.0, 2.0, 0.0),
            radius,
            intensity: Rgb::splat(10.0),
        }
    }

    /// Every bit of a sample, for comparing paths exactly.
    fn bits(s: Option<LightSample>) -> Option<[u32; 8]> {
        s.map(|s| {
            let (d, w) = (s.dir, s.weight);
            [d.x, d.y, d.z, s.distance, w.x, w.y, w.z, s.pdf].map(f32::to_bits)
        })
    }

    /// A packet's samples are `sample_by`'s bit for bit, lane by lane, on both methods, and
    /// the lanes not asked for hold none.
    fn packet_agrees(l: &SphereLight, p: &[Point3; LANES], u: &[Point2; LANES], lanes: u32) {
        for (method, _) in LightSampling::ALL {
            let packet = l.sample_packet(method, p, &Point2Lanes::of(u), lanes);
            for k in 0..LANES {
                let want = (lanes >> k & 1 != 0)
                    .then(|| l.sample_by(method, p[k], u[k]))
                    .flatten();
                assert_eq!(bits(packet.get(k)), bits(want), "lane {k} of {lanes:#b}");
            }
        }
    }

    #[test]
    fn a_packet_samples_as_each_point_alone_at_the_edges() {
        // Quarter and eighth turns (the sine's quadrant seams), the cone's axis and rim,
        // points on the surface, inside, at the centre, and far from a tiny light.
        let u = [
            (0.0, 0.0),
            (0.5, 0.125),
            (0.999_999_94, 0.25),
            (0.25, 0.375),
            (1.0, 0.5),
            (0.75, 0.625),
            (0.3, 0.75),
            (0.9, 0.999_999_94),
        ]
        .map(|(x, y)| Point2::new(x, y));
        for r in [0.0, 1e-4, 0.5, 2.0] {
            let l = light(r);
            let c = l.center;
            let p = [
                Point3::ZERO,
                c + Point3::new(0.0, -r, 0.0),
                c + Point3::new(r, 0.0, 0.0) * 0.5,
                c,
                c + Point3::new(1e3, -2e3, 5e2),
                Point3::new(-0.0, 0.0, -0.0),
                c + Point3::new(0.0, 0.0, r + 1e-6),
                Point3::new(3.0, -1.0, 0.25),
            ];
            for lanes in [0b1, 0b111, 0xff, 0b1010_0110] {
                packet_agrees(&l, &p, &u, lanes);
            }
        }
    }

    proptest::proptest! {
        // Rays aimed at a light's centre or near its rim, from outside and inside, at
        // lights that overlap or hide one another, with ranges that end before, inside and
        // past them: the packet finds each ray's light at the same distance, bit for bit.
        #[test]
        fn a_packet_sees_the_lights_each_ray_sees(
            lights in proptest::collection::vec(
                (proptest::array::uniform3(-5.0f32..5.0),
                 proptest::sample::select(vec![0.0f32, 1e-3, 0.5, 2.0])), 1..=3),
            rays in proptest::collection::vec(
                (0usize..3, proptest::array::uniform3(-1.2f32..1.2),
                 proptest::array::uniform3(-1.0f32..1.0), 0.0f32..30.0, 0.0f32..40.0),
                1..=LANES),
        ) {
            let lights: Vec<SphereLight> = lights
                .iter()
                .map(|&(c, radius)| SphereLight {
                    center: c.into(),
                    radius,
                    intensity: Rgb::ONE,
                })
                .collect();
            let (mut packet, mut ends) = (Vec::new(), Vec::new());
            for &(aim, offset, dir, distance, t_max) in &rays {
                let dir = Dir3::from(dir);
                proptest::prop_assume!(dir.length() > 0.1);
                let dir = dir.normalize();
                let l = &lights[aim % lights.len()];
                let target = l.center + l.radius.max(0.1) * Point3::from(offset);
                packet.push(Ray::new(target - distance * dir, dir));
                ends.push(if t_max > 35.0 { f32::INFINITY } else { t_max });
            }
            let seen = nearest_packet(&lights, &RayLanes::of(&packet), &ends);
            for (l, got) in seen.iter().enumerate() {
                let want = packet.get(l).and_then(|ray| nearest(&lights, ray, ends[l]));
                let bits = |s: Option<(f32, usize)>| s.map(|(t, i)| (t.to_bits(), i));
                proptest::prop_assert_eq!(bits(*got), bits(want), "lane {}", l);
            }
        }

        #[test]
        fn a_packet_samples_as_each_point_alone(
            radius in proptest::sample::select(vec![0.0f32, 1e-3, 0.3, 1.0, 4.0]),
            center in proptest::array::uniform3(-10.0f32..10.0),
            points in proptest::array::uniform8(
                (proptest::array::uniform3(-1.0f32..1.0), 0.0f32..50.0,
                 0.0f32..1.0, 0.0f32..1.0)),
            lanes in 1u32..=0xff,
        ) {
            let l = SphereLight {
                center: center.into(),
                radius,
                intensity: Rgb::new(3.0, 0.5, 7.0),
            };
            // Points at distances from inside the light to far away, in any direction.
            let p = points.map(|(d, s, _, _)| l.center + Point3::from(d) * (s * radius.max(0.1)));
            let u = points.map(|(_, _, x, y)| Point2::new(x, y));
            packet_agrees(&l, &p, &u, lanes);
        }
    }

    #[test]
    fn irradiance_overhead_is_intensity_over_d2_for_every_radius() {
        // E = sum(weight * cos) / n over a stratified grid; expected 10 / 2^2 = 2.5.
        for r in [0.0, 0.01, 0.5, 1.5] {
            let l = light(r);
            let n = 64;
            let mut e = 0.0f64;
            for i in 0..n {
                for j in 0..n {
                    let u = Point2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                    let s = l.sample(Point3::ZERO, u).unwrap();
                    e += (s.weight.x * s.dir.y.max(0.0)) as f64;
                }
            }
            e /= (n * n) as f64;
            assert!((e - 2.5).abs() < 2.5e-3, "radius {r}: E = {e}");
        }
    }

    #[test]
    fn surface_points_give_the_same_irradiance() {
        // The paper's surface sampling: the same E = 10 / 2^2 overhead, with more noise (a
        // 256 x 256 grid leaves well under 1%).
        for r in [0.0, 0.5, 1.5] {
            let l = light(r);
            let n = 256;
            let mut e = 0.0f64;
            for i in 0..n * n {
                let u = Point2::new((i % n) as f32 + 0.5, (i / n) as f32 + 0.5) / n as f32;
                if let Some(s) = l.sample_by(LightSampling::Surface, Point3::ZERO, u) {
                    let q = s.dir * s.distance;
                    assert!(((q - l.center).length() - r).abs() < 1e-4, "on the sphere");
                    e += (s.weight.x * s.dir.y.max(0.0)) as f64;
                }
            }
            e /= (n * n) as f64;
            assert!((e - 2.5).abs() < 0.01, "radius {r}: E = {e}");
        }
        for (k, name) in LightSampling::ALL {
            assert_eq!(LightSampling::from_name(name), Some(k));
            assert_eq!(k.name(), name);
        }
    }

    #[test]
    fn sample_densities_match_the_pdf_of_their_direction() {
        let l = light(0.5);
        let p = Point3::new(0.3, -0.5, 0.2);
        for method in [LightSampling::Cone, LightSampling::Surface] {
            for i in 0..50 {
                let u = Point2::new(((i as f32 + 0.5) * 0.618) % 1.0, (i as f32 + 0.5) / 50.0);
                let Some(s) = l.sample_by(method, p, u) else {
                    continue;
                };
                let pdf = l.pdf(method, p, s.dir, s.distance);
                assert!(
                    (pdf / s.pdf - 1.0).abs() < 1e-3,
                    "{method:?}: {pdf} vs {}",
                    s.pdf
                );
            }
        }
    }

    #[test]
    fn cone_samples_meet_the_near_side_where_a_ray_does() {
        // The distance worked out from the cone's angle is the ray's first hit on the
        // sphere, near and far, small and large, and at the cone's rim (u.x near 1).
        for (r, p) in [
            (0.5, Point3::new(0.3, -0.5, 0.2)),
            (1e-3, Point3::new(0.0, -1000.0, 0.0)),
            (50.0, Point3::new(0.0, -60.0, 0.0)),
        ] {
            let l = light(r);
            let sphere = Sphere {
                center: l.center,
                radius: r,
            };
            for i in 0..200 {
                let u = Point2::new(
                    ((i as f32 + 0.5) / 200.0).min(0.999_99),
                    (i as f32 * 0.618) % 1.0,
                );
                let s = l.sample(p, u).unwrap();
                let t = sphere.intersect(&Ray::new(p, s.dir), Interval::new(0.0, f32::INFINITY));
                let expected = t.unwrap_or(s.distance);
                assert!(
                    (s.distance / expected - 1.0).abs() < 1e-4,
                    "r {r}: {} vs {expected}",
                    s.distance
                );
            }
        }
    }

    #[test]
    fn samples_land_on_the_light() {
        let l = light(0.5);
        for i in 0..100 {
            let u = Point2::new((i as f32 * 0.618) % 1.0, i as f32 / 100.0);
            let s = l.sample(Point3::ZERO, u).unwrap();
            let q = s.dir * s.distance;
            assert!(((q - l.center).length() - 0.5).abs() < 1e-4);
            // Unit without a final normalisation: a few ulp (1.2e-7 each) off at most.
            assert!((s.dir.length() - 1.0).abs() < 6e-7, "{}", s.dir.length());
        }
        // Axes where the frame's terms cancel most (near -z, where its sign flips).
        for axis in [
            Dir3::new(1e-4, 2e-4, -1.0),
            Dir3::new(0.6, -0.8, 1e-6),
            Dir3::Y,
        ] {
            let l = SphereLight {
                center: 3.0 * axis,
                ..light(0.9)
            };
            for i in 0..100 {
                let u = Point2::new((i as f32 * 0.618) % 1.0, i as f32 / 100.0);
                let len = l.sample(Point3::ZERO, u).unwrap().dir.length();
                assert!((len - 1.0).abs() < 6e-7, "{axis}: {len}");
            }
        }
    }

    #[test]
    fn inside_the_light_every_direction_sees_it() {
        // Radius 3 around a point 2 from the centre: E on any plane is pi L = I / r^2 =
        // 10 / 9, on the surface (d = r = 2) it is I / d^2 = 2.5, the cone's limit.
        let irradiance = |l: SphereLight, p: Point3| {
            let n = 64;
            let mut e = 0.0f64;
            for i in 0..n * n {
                let u = Point2::new((i % n) as f32 + 0.5, (i / n) as f32 + 0.5) / n as f32;
                let s = l.sample(p, u).unwrap();
                assert!(s.distance > 0.0 && s.weight.is_finite());
                e += (s.weight.x * s.dir.y.max(0.0)) as f64;
            }
            e / (n * n) as f64
        };
        let inside = irradiance(light(3.0), Point3::ZERO);
        assert!((inside - 10.0 / 9.0).abs() < 2e-3, "inside: E = {inside}");
        let on = irradiance(light(2.0), Point3::ZERO);
        assert!((on - 2.5).abs() < 2.5e-3, "on the surface: E = {on}");
        assert!(light(0.0)
            .sample(light(0.0).center, Point2::splat(0.5))
            .is_none());
        assert_eq!(light(0.0).radiance(), Rgb::ZERO);
    }
}
