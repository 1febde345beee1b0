//! Radiance along one ray, Cook-style: direct light from every sphere light by shadow rays,
//! a constant ambient term on diffuse surfaces, glossy reflection and glossy transmission
//! rays, each distributed over the material's cone, recursively to `max_depth`. Shadow rays
//! treat every surface, glass included, as opaque. Below the camera ray's hit, a dielectric
//! follows one of its two rays at random (see `one_branch`), so the rays of a sample grow
//! linearly with depth.
//!
//! Camera rays come in packets of neighbouring pixels ([`Integrator::radiance_of_camera_packet`]):
//! their first hits' shadow rays toward one light, in one sample dimension, are traced as
//! a packet too, and summed in the order one ray's would be, so a pixel's radiance is what
//! its ray alone would give, bit for bit. The first hits' light samples, and their first
//! reflection rays' points, are drawn for the packet at once. Deeper rays go one by one.
//!
//! The camera ray's first hit traces `shadow_rays` shadow rays per light and
//! `reflection_rays` reflection (and as many transmission) rays, and averages them, as the
//! paper's 20 light and 20 reflection rays per hit; every deeper hit traces one of each,
//! so a sample costs about `1 + L k_s + 2 k_r` rays more than with one each, not a power.
//! A lobe of no spread (a perfect mirror, clear glass) is one ray, however many are asked.
//!
//! With `glossy_lights = "mis"`, a glossy reflector's highlights come from its reflection
//! rays and from light sampling both, weighted by the power heuristic ([`GlossyLights`]).
//!
//! Sample dimensions are fixed by role, so that dimension `d` means the same thing in every
//! pass (which is what keeps each dimension stratified): 0 is the pixel area, 1 the lens,
//! 2 the shutter time; each bounce then has a block (see [`Block`]): one dimension per
//! shadow ray of each light, then the reflection and the transmission rays. Dimensions an
//! effect does not use are never drawn.

use crate::bvh::{Bvh, PACKET};
use crate::color::Rgb;
use crate::geometry::Hit;
use crate::light;
use crate::light::LightSample;
use crate::material::{dielectric, mirror, Material};
use crate::math::{Dir3, Frame, Point2, Point2Lanes, Point3, Ray, RayLanes};
use crate::sampling::{Effect, PixelSampler, SamplerPacket};
use crate::scene::Scene;
use crate::simd::set_lanes;
use std::f32::consts::FRAC_1_PI;
use std::ops::AddAssign;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;

/// The dimension of the pixel-area sample.
pub const DIM_PIXEL: u32 = 0;
/// The dimension of the lens sample.
pub const DIM_LENS: u32 = 1;
/// The dimension of the shutter-time sample.
pub const DIM_TIME: u32 = 2;

/// How many dimensions the camera ray and its first hit take in `scene`: those a jittered
/// render stratifies ([`crate::sampling::SamplerSetup::stratifying`]); the deeper bounces'
/// follow.
pub fn first_hit_dimensions(scene: &Scene) -> u32 {
    Block::of(scene, 0).end()
}

/// Rays traced, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    /// Primary rays.
    pub camera: u64,
    /// Shadow rays towards lights.
    pub shadow: u64,
    /// Glossy reflection rays.
    pub reflection: u64,
    /// Transmission (refraction) rays.
    pub transmission: u64,
    /// Samples whose radiance came out NaN or infinite and were dropped (should stay 0).
    pub invalid: u64,
}

impl RayCounts {
    /// Every ray traced.
    pub fn total(&self) -> u64 {
        self.camera + self.shadow + self.reflection + self.transmission
    }
}

impl AddAssign for RayCounts {
    fn add_assign(&mut self, o: Self) {
        self.camera += o.camera;
        self.shadow += o.shadow;
        self.reflection += o.reflection;
        self.transmission += o.transmission;
        self.invalid += o.invalid;
    }
}

/// How glossy reflections find the lights (`[render] glossy_lights`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GlossyLights {
    /// Cook's way: a light shows in a glossy reflection only where a reflection ray
    /// happens to hit it, so a small light makes sparkles until many samples have landed.
    #[default]
    Reflection,
    /// Reflection rays and the shadow rays of light sampling both, each weighted by the
    /// power heuristic (Veach's multiple importance sampling): the light's highlight comes
    /// from whichever finds it more often. Unbiased: the same image in expectation.
    Mis,
}

impl GlossyLights {
    /// Every method with its scene-file name.
    pub const ALL: [(GlossyLights, &'static str); 2] = [
        (GlossyLights::Reflection, "reflection"),
        (GlossyLights::Mis, "mis"),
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

/// A glossy lobe that light sampling covers too: its axis, its cone and the density of its
/// directions (uniform over the cone).
#[derive(Clone, Copy, Debug)]
struct Glossy {
    axis: Dir3,
    one_minus_cos: f32,
    pdf: f32,
}

impl Glossy {
    fn contains(&self, dir: Dir3) -> bool {
        1.0 - dir.dot(self.axis) <= self.one_minus_cos
    }
}

/// What a reflection ray of a [`Glossy`] lobe carries to weigh a light it hits against the
/// shadow rays that could have found it: sample counts times densities.
#[derive(Clone, Copy, Debug)]
struct Mis {
    /// Reflection rays at the hit times the lobe's density.
    lobe: f32,
    /// Shadow rays per light at the hit.
    shadow_rays: u32,
}

/// The power heuristic's weight `a^2 / (a^2 + b^2)` of a strategy with (count x density)
/// `a` against one with `b`, written as `1 / (1 + (b/a)^2)` so that densities whose squares
/// overflow (a tiny light far away) still weigh right. A point light (infinite density) is
/// found by light sampling alone.
fn power(a: f32, b: f32) -> f32 {
    if a.is_infinite() {
        return if b.is_infinite() { 0.5 } else { 1.0 };
    }
    if a.is_nan() || a <= 0.0 {
        return 0.0;
    }
    let r = b / a;
    1.0 / (1.0 + r * r)
}

/// The sample dimensions of one bounce, and how many rays of each kind it traces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Block {
    base: u32,
    lights: u32,
    shadow: u32,
    lobes: u32,
}

impl Block {
    /// The block of bounce `depth` (0: the camera ray's hit) in `scene`.
    fn of(scene: &Scene, depth: u32) -> Self {
        let lights = scene.lights.len() as u32;
        let s = &scene.settings;
        let first = Self {
            base: 3,
            lights,
            shadow: s.shadow_rays,
            lobes: s.reflection_rays,
        };
        if depth == 0 {
            return first;
        }
        Self {
            base: first.end() + (depth - 1) * (lights + 2),
            lights,
            shadow: 1,
            lobes: 1,
        }
    }

    fn end(&self) -> u32 {
        self.base + self.lights * self.shadow + 2 * self.lobes
    }

    /// Shadow ray `j` of light `i`.
    fn light(&self, i: u32, j: u32) -> u32 {
        self.base + i * self.shadow + j
    }

    /// Reflection ray `j`.
    fn reflect(&self, j: u32) -> u32 {
        self.base + self.lights * self.shadow + j
    }

    /// Transmission ray `j`.
    fn transmit(&self, j: u32) -> u32 {
        self.reflect(self.lobes) + j
    }

    /// The dimension and effect of `draw`.
    fn dim_of(&self, draw: Draw) -> (Effect, u32) {
        match draw {
            Draw::Shadow(i, j) => (Effect::Light, self.light(i, j)),
            Draw::Reflection => (Effect::Reflection, self.reflect(0)),
        }
    }

    /// Every shadow ray `(light, ray)` of the block, light by light: the order the
    /// irradiance is summed in.
    fn shadow_rays(&self) -> impl Iterator<Item = (u32, u32)> {
        let shadow = self.shadow;
        (0..self.lights).flat_map(move |i| (0..shadow).map(move |j| (i, j)))
    }
}

/// A point a packet draws for its first hits in lanes ([`Integrator::direct_packet`]): a
/// shadow ray's `(light, ray)`, or the first reflection ray's.
#[derive(Clone, Copy)]
enum Draw {
    Shadow(u32, u32),
    Reflection,
}

/// A lane's point of its first hit's first reflection ray, which its packet drew ahead
/// ([`Integrator::direct_packet`]). Handed down as the packet's lanes and the lane: a
/// [`Point2`] passed along was stored as two floats and read back as one eight-byte load,
/// which stalls store forwarding: the demo took 2 to 3% longer.
#[derive(Clone, Copy)]
struct Drawn<'p> {
    points: &'p Point2Lanes,
    lane: usize,
}

/// How far a ray whose nearest surface hit is `hit` sees a light: up to that hit.
fn reach(hit: Option<&Hit>) -> f32 {
    hit.map_or(f32::INFINITY, |h| h.t)
}

/// What a ray finds: radiance that ends it (a light, the background), or a surface.
// A surface is most of the size and the common case: boxing it would cost an allocation.
#[allow(clippy::large_enum_variant)]
enum Found<'a> {
    Radiance(Rgb),
    Surface(Surface<'a>),
}

/// A surface hit to shade, with what its shading reads of the material and the bounce.
/// The hit is borrowed: a packet's surfaces were most of a kilobyte copied.
#[derive(Clone, Copy)]
struct Surface<'a> {
    hit: &'a Hit,
    m: &'a Material,
    block: Block,
    glossy: Option<Glossy>,
    depth: u32,
}

impl Surface<'_> {
    /// Whether light sampling reaches it: through a diffuse part, or a glossy lobe that
    /// light sampling covers too.
    fn is_lit(&self) -> bool {
        self.m.diffuse > 0.0 || self.glossy.is_some()
    }
}

/// A shadow ray of light sampling, with what it adds to the irradiance (`e`) and to the
/// glossy lobe (`g`) if nothing blocks it before `distance`.
struct ShadowRay {
    ray: Ray,
    distance: f32,
    e: Rgb,
    g: Rgb,
}

/// A packet's surfaces that light sampling reaches, lane by lane (lane `i`: camera ray
/// `i`'s), laid out for their shadow rays' tests in lanes.
struct LitLanes<'s, 'a> {
    surfaces: [Option<&'s Surface<'a>>; PACKET],
    /// The hits' points, which light samples are drawn from, and their [`Hit::above`],
    /// which shadow rays leave from.
    points: [Point3; PACKET],
    origins: [[f32; PACKET]; 3],
    /// The geometric and the shading normals, by component.
    normal: [[f32; PACKET]; 3],
    shading: [[f32; PACKET]; 3],
    /// The hits' instants, which their shadow rays sample.
    time: [f32; PACKET],
    /// The lanes with a surface light sampling reaches.
    lit: u32,
    /// The lit lanes whose shadow rays add to the diffuse part alone: diffuse, without a
    /// glossy lobe that light sampling covers.
    plain: u32,
}

impl<'s, 'a> LitLanes<'s, 'a> {
    /// The lit surfaces among `found`, by lane; `None` if there is none.
    fn of(found: &'s [Found<'a>]) -> Option<Self> {
        let mut lanes = LitLanes {
            surfaces: [None; PACKET],
            points: [Point3::ZERO; PACKET],
            origins: [[0.0; PACKET]; 3],
            normal: [[0.0; PACKET]; 3],
            shading: [[0.0; PACKET]; 3],
            time: [0.0; PACKET],
            lit: 0,
            plain: 0,
        };
        for (l, found) in found.iter().enumerate() {
            let s = match found {
                Found::Surface(s) if s.is_lit() => s,
                _ => continue,
            };
            let hit = s.hit;
            lanes.surfaces[l] = Some(s);
            lanes.points[l] = hit.point;
            for c in 0..3 {
                lanes.normal[c][l] = hit.normal[c];
                lanes.shading[c][l] = hit.shading_normal[c];
            }
            lanes.time[l] = hit.time;
            lanes.lit |= 1 << l;
            if s.m.diffuse > 0.0 && s.glossy.is_none() {
                lanes.plain |= 1 << l;
            }
        }
        if lanes.lit == 0 {
            return None;
        }
        lanes.find_origins();
        Some(lanes)
    }

    /// Each lit lane's [`Hit::above`], in lanes where the CPU has AVX2.
    fn find_origins(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            self.origins = avx2::above(avx, &self.points, &self.normal);
            return;
        }
        for l in set_lanes(self.lit) {
            let origin = self.surfaces[l]
                .expect("a lit lane holds its surface")
                .hit
                .above();
            for c in 0..3 {
                self.origins[c][l] = origin[c];
            }
        }
    }

    /// Lane `l`'s origin.
    fn origin(&self, l: usize) -> Point3 {
        Point3::new(self.origins[0][l], self.origins[1][l], self.origins[2][l])
    }
}

/// Colours by lane, channel by channel.
#[derive(Clone, Copy, Default)]
struct LaneColors([[f32; PACKET]; 3]);

impl LaneColors {
    fn lane(&self, l: usize) -> Rgb {
        Rgb::new(self.0[0][l], self.0[1][l], self.0[2][l])
    }

    fn set(&mut self, l: usize, c: Rgb) {
        for (channel, v) in self.0.iter_mut().zip(c.to_array()) {
            channel[l] = v;
        }
    }
}

/// A packet's shadow-ray sums by lane: irradiance and the glossy lobe's part, as
/// [`ShadowRay`]'s `e` and `g`.
#[derive(Clone, Copy, Default)]
struct LaneSums {
    e: LaneColors,
    g: LaneColors,
}

impl LaneSums {
    /// Adds `other`'s sums in the lanes of `lanes`.
    fn add(&mut self, other: &LaneSums, lanes: u32) {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            return avx2::accumulate(avx, self, other, lanes);
        }
        for l in set_lanes(lanes) {
            self.e.set(l, self.e.lane(l) + other.e.lane(l));
            self.g.set(l, self.g.lane(l) + other.g.lane(l));
        }
    }
}

/// What the integrator reads: the scene's shading data and the hierarchy.
#[derive(Clone, Copy)]
pub struct Integrator<'a> {
    /// Materials, lights and settings.
    pub scene: &'a Scene,
    /// The geometry.
    pub bvh: &'a Bvh,
}

impl Integrator<'_> {
    /// Radiance arriving at a ray's origin along it, `depth` bounces from the camera; a ray
    /// leaving a [`Glossy`] lobe weighs a light it hits as `mis` says.
    fn radiance_from(
        &self,
        ray: &Ray,
        depth: u32,
        mis: Option<Mis>,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> Rgb {
        let hit = self
            .bvh
            .intersect(ray, f32::INFINITY, &self.scene.attributes);
        self.shade(ray, hit, depth, mis, sampler, counts)
    }

    /// Radiance arriving at each of a packet's camera rays' origins along it, given their
    /// nearest hits (which the renderer finds for the packet at once): what each ray's own
    /// shading gives, bit for bit, with the first hits' shadow rays traced as packets too,
    /// one per light and shadow ray ([`Bvh::occluded_packet`]). Lane `i` is ray `i`'s; lanes
    /// past the rays are black.
    // Plain arrays filled in place, here and in `direct_packet`: each `ArrayVec` collected
    // was copied once more on the way out (the surfaces found are most of a kilobyte).
    pub fn radiance_of_camera_packet(
        &self,
        rays: &RayLanes,
        hits: &[Option<Hit>],
        packet: &SamplerPacket,
        counts: &mut RayCounts,
    ) -> [Rgb; PACKET] {
        let n = rays.count();
        let mut ends = [0.0; PACKET];
        for (end, hit) in ends.iter_mut().zip(hits) {
            *end = reach(hit.as_ref());
        }
        let seen = light::nearest_packet(&self.scene.lights, rays, &ends[..n]);
        let mut found = [const { Found::Radiance(Rgb::ZERO) }; PACKET];
        for (l, ((found, hit), &seen)) in found.iter_mut().zip(hits).zip(&seen).enumerate() {
            *found = self.find(&rays.ray(l), hit.as_ref(), seen, (0, None));
        }
        let found = &found[..n];
        let mut direct = [(Rgb::ZERO, Rgb::ZERO); PACKET];
        let reflection = self.direct_packet(found, packet, counts, &mut direct);
        let mut radiance = [Rgb::ZERO; PACKET];
        let each = radiance.iter_mut().zip(found).enumerate();
        for ((l, (out, found)), (sampler, &direct)) in
            each.zip(packet.samplers().iter().zip(&direct))
        {
            *out = match found {
                Found::Radiance(l) => *l,
                Found::Surface(s) => {
                    let drawn = reflection.as_ref().map(|points| Drawn { points, lane: l });
                    self.shade_surface(&rays.ray(l), s, direct, (sampler, drawn), counts)
                }
            };
        }
        radiance
    }

    /// The radiance along `ray`, whose nearest surface hit is `hit`: a light in front of it,
    /// or the light it reflects.
    fn shade(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        depth: u32,
        mis: Option<Mis>,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> Rgb {
        let seen = light::nearest(&self.scene.lights, ray, reach(hit.as_ref()));
        match self.find(ray, hit.as_ref(), seen, (depth, mis)) {
            Found::Radiance(l) => l,
            Found::Surface(s) => {
                let direct = self.direct(&s, sampler, counts);
                self.shade_surface(ray, &s, direct, (sampler, None), counts)
            }
        }
    }

    /// What `ray` finds, `depth` bounces from the camera, given its nearest surface hit
    /// `hit` and `seen`, the first light it meets within its [`reach`] (distance and
    /// index): that light (weighed as `mis` says), the background, or the surface.
    #[inline(always)]
    fn find<'a>(
        &'a self,
        ray: &Ray,
        hit: Option<&'a Hit>,
        seen: Option<(f32, usize)>,
        (depth, mis): (u32, Option<Mis>),
    ) -> Found<'a> {
        if let Some((t, i)) = seen {
            let light = &self.scene.lights[i];
            let w = mis.map_or(1.0, |m| {
                let method = self.scene.settings.light_sampling;
                let pdf = light.pdf(method, ray.origin, ray.dir, t);
                power(m.lobe, m.shadow_rays as f32 * pdf)
            });
            return Found::Radiance(light.radiance() * w);
        }
        let Some(hit) = hit else {
            return Found::Radiance(self.scene.settings.background);
        };
        let m = &self.scene.materials[hit.material as usize];
        Found::Surface(Surface {
            glossy: self.glossy(m, hit, ray, depth),
            block: Block::of(self.scene, depth),
            depth,
            hit,
            m,
        })
    }

    /// The radiance a surface sends back along `ray`: from its direct light `(e, g)` (see
    /// [`Self::direct`]), the ambient term, and its reflection and transmission rays, whose
    /// points `sampler` draws but for the first reflection ray's where it was drawn already
    /// (`drawn`: a camera ray's hit, whose packet drew it in lanes).
    // Inlined into its two callers: called, the direct light was handed over through memory
    // and read back at once, and that load alone was 2% of a diffuse scene's profile.
    #[inline(always)]
    fn shade_surface(
        &self,
        ray: &Ray,
        surface: &Surface,
        (e, g): (Rgb, Rgb),
        (sampler, drawn): (&PixelSampler, Option<Drawn>),
        counts: &mut RayCounts,
    ) -> Rgb {
        let Surface {
            hit,
            m,
            block,
            glossy,
            depth,
        } = *surface;
        let mut l = Rgb::ZERO;
        if surface.is_lit() {
            let ambient = self.scene.settings.ambient;
            // A diffuse part that no light reaches, without ambient light, adds nothing: no
            // texture lookup for it (a shadowed pixel's, say).
            if m.diffuse > 0.0 && (e != Rgb::ZERO || ambient != Rgb::ZERO) {
                let albedo = self.albedo(m, hit);
                l += albedo * ambient + albedo * FRAC_1_PI * e;
            }
            l += m.specular() * g;
        }
        if depth >= self.scene.settings.max_depth || (m.reflect == 0.0 && m.transmit == 0.0) {
            return l;
        }
        // A dielectric splits its weight by Fresnel; under total internal reflection all of
        // it goes to the reflection ray.
        let (fresnel, refracted) = if m.transmit > 0.0 {
            let eta = if hit.front_face { m.ior } else { 1.0 / m.ior };
            let split = dielectric(ray.dir, hit.normal, eta);
            (split.reflected, split.refracted)
        } else {
            (0.0, None)
        };
        let reflect_weight = m.specular() + Rgb::splat(m.transmit * fresnel);
        let transmitted = refracted
            .filter(|_| fresnel < 1.0)
            .map(|axis| (axis, m.color * (m.transmit * (1.0 - fresnel))));
        let both = depth > 0 && reflect_weight != Rgb::ZERO;
        if let Some((axis, transmit_weight)) = transmitted.filter(|_| both) {
            return l + self.one_branch(
                (m, hit, ray),
                [reflect_weight, transmit_weight],
                axis,
                sampler.get(Effect::Transmission, block.reflect(0)),
                depth,
                sampler,
                counts,
            );
        }
        let reflected = (reflect_weight != Rgb::ZERO)
            .then(|| (mirror(ray.dir, hit.shading_normal), reflect_weight, true));
        let refracted = transmitted.map(|(axis, weight)| (axis, weight, false));
        for (axis, weight, above) in reflected.into_iter().chain(refracted) {
            let mis = glossy.filter(|_| above).map(|g| Mis {
                lobe: block.lobes as f32 * g.pdf,
                shadow_rays: block.shadow,
            });
            let hit_axis = (hit, axis, above);
            let drawn = drawn.filter(|_| above);
            l += weight * self.lobes(m, hit_axis, (&block, mis), depth, (sampler, drawn), counts);
        }
        l
    }

    /// The reflection lobe of `m` at `hit` as light sampling covers it too, where the scene
    /// asks for it (`glossy_lights = "mis"`) and reflection rays are traced: a glossy
    /// reflector (no transmission, a cone wider than 0) below the depth limit.
    fn glossy(&self, m: &Material, hit: &Hit, ray: &Ray, depth: u32) -> Option<Glossy> {
        let s = &self.scene.settings;
        let on = s.glossy_lights == GlossyLights::Mis
            && m.transmit == 0.0
            && m.reflect > 0.0
            && m.spread.is_wide()
            && depth < s.max_depth
            && !self.scene.lights.is_empty();
        // Only then the axis and the density: not worth working out at every hit.
        on.then(|| {
            let cone = m.lobe();
            Glossy {
                axis: mirror(ray.dir, hit.shading_normal),
                one_minus_cos: cone.one_minus_cos,
                pdf: 1.0 / cone.solid_angle(),
            }
        })
    }

    /// The mean radiance of the block's reflection rays (`above`) or transmission rays
    /// around `axis`; a ray on the wrong side of the surface counts as black (see
    /// [`Self::lobe`]). The first ray's point is `drawn` where given, else `sampler`'s. A
    /// perfect mirror or clear glass (no spread) traces one ray along the axis and draws no
    /// point: its block's rays would all be that ray, and every dimension below it is shared
    /// by them too, so each would return the same radiance.
    // Inlined into `shade_surface`, and so into the packet's shading: left to itself the
    // compiler kept it out of line once it took a drawn point, and the demo lost 1.5%.
    #[inline(always)]
    fn lobes(
        &self,
        m: &Material,
        (hit, axis, above): (&Hit, Dir3, bool),
        (block, mis): (&Block, Option<Mis>),
        depth: u32,
        (sampler, drawn): (&PixelSampler, Option<Drawn>),
        counts: &mut RayCounts,
    ) -> Rgb {
        let mut sum = Rgb::ZERO;
        let wide = m.spread.is_wide();
        let rays = if wide { block.lobes } else { 1 };
        for j in 0..rays {
            let (effect, dim) = if above {
                (Effect::Reflection, block.reflect(j))
            } else {
                (Effect::Transmission, block.transmit(j))
            };
            let u = match (wide, drawn) {
                (false, _) => Point2::ZERO,
                (true, Some(d)) if j == 0 => d.points.get(d.lane),
                (true, _) => sampler.get(effect, dim),
            };
            let ray = (axis, u, above, mis);
            if let Some(r) = self.lobe(m, hit, ray, depth, sampler, counts) {
                if above {
                    counts.reflection += 1;
                } else {
                    counts.transmission += 1;
                }
                sum += r;
            }
        }
        sum / rays as f32
    }

    /// Below the first hit a dielectric follows one branch, reflection or transmission,
    /// chosen with probability proportional to its weight and divided by that
    /// probability: unbiased, and rays grow linearly with depth instead of as `2^depth`.
    /// The choice reuses the lobe sample's first coordinate, rescaled, so it costs no
    /// dimension and keeps the sample stratified.
    #[allow(clippy::too_many_arguments)]
    fn one_branch(
        &self,
        (m, hit, ray): (&Material, &Hit, &Ray),
        [reflect, transmit]: [Rgb; 2],
        refracted: Dir3,
        u: Point2,
        depth: u32,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> Rgb {
        let total = |w: Rgb| w.x + w.y + w.z;
        let p = total(reflect) / (total(reflect) + total(transmit));
        let reflected = u.x < p;
        let (axis, weight, x) = if reflected {
            (mirror(ray.dir, hit.shading_normal), reflect / p, u.x / p)
        } else {
            (refracted, transmit / (1.0 - p), (u.x - p) / (1.0 - p))
        };
        let u = Point2::new(x.min(1.0f32.next_down()), u.y);
        let Some(l) = self.lobe(m, hit, (axis, u, reflected, None), depth, sampler, counts) else {
            return Rgb::ZERO;
        };
        if reflected {
            counts.reflection += 1;
        } else {
            counts.transmission += 1;
        }
        weight * l
    }

    /// Radiance from one direction spread uniformly over the material's cone around `axis`,
    /// or `None` (weight 0, no ray traced) for a direction on the wrong side of the surface:
    /// below it for reflection, above it for transmission. As in Mitsuba, no light leaks
    /// through, and no energy is made up to compensate.
    fn lobe(
        &self,
        m: &Material,
        hit: &Hit,
        (axis, u, above, mis): (Dir3, Point2, bool, Option<Mis>),
        depth: u32,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> Option<Rgb> {
        // The axis is unit (a mirrored or a normalised refracted direction) and the frame
        // orthonormal, so the direction is unit to a few ulp, and reflection keeps a length:
        // normalising again put a square root and a division on every lobe ray's path. A
        // cone of no spread is its axis: no frame, no warp.
        let dir = match m.spread.is_wide() {
            true => Frame::from_z(axis).to_world(m.lobe().sample(u)),
            false => axis,
        };
        if (dir.dot(hit.normal) > 0.0) != above {
            return None;
        }
        Some(self.radiance_from(&hit.spawn(dir), depth + 1, mis, sampler, counts))
    }

    /// The Lambertian albedo at the hit: the texture's texel (or the colour) times the
    /// diffuse weight.
    fn albedo(&self, m: &Material, hit: &Hit) -> Rgb {
        let base = m.texture.map_or(m.color, |t| {
            self.scene.textures[t as usize].sample(hit.uv())
        });
        base * m.diffuse
    }

    /// From all lights, by the block's shadow rays per light (averaged): the irradiance at
    /// the surface before the `albedo / pi` (where diffuse), and the light-sampled part of
    /// its glossy lobe's mean radiance, weighted against its reflection rays (see [`Mis`]);
    /// black for a surface light sampling does not reach.
    // Inlined into `shade`, its one caller: the two colours it returned through memory were
    // read back with wider loads than they were written with, which stalls store forwarding.
    #[inline(always)]
    fn direct(
        &self,
        surface: &Surface,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> (Rgb, Rgb) {
        let (mut e, mut g) = (Rgb::ZERO, Rgb::ZERO);
        if !surface.is_lit() {
            return (e, g);
        }
        let origin = surface.hit.above();
        for (i, j) in surface.block.shadow_rays() {
            let sample = self.light_sample(surface, (i, j), sampler);
            let Some(s) = sample.and_then(|sample| self.shadow_ray(surface, origin, sample)) else {
                continue;
            };
            counts.shadow += 1;
            if !self.bvh.occluded(&s.ray, s.distance) {
                e += s.e;
                g += s.g;
            }
        }
        let n = surface.block.shadow as f32;
        (e / n, g / n)
    }

    /// [`Self::direct`] of each camera ray's hit in a packet (black where it found no
    /// surface), each shadow ray sampled and traced with those of the other lanes toward
    /// the same light in the same dimension: the samples' arithmetic and most of the
    /// shadow rays' tests run in lanes, and rays from neighbouring points to one light share
    /// node loads. The sums run in the order `direct`'s do, so the answers are its answers.
    /// Written into `sums`, which starts black, not returned: returned, they were a 0.2 KiB
    /// copy per packet.
    ///
    /// Where a lane's surface has a wide lobe to reflect and the points run in lanes, the
    /// first reflection ray's point is drawn too, with a light sample, and returned: a few
    /// instructions a lane in the light's call, where drawn one by one as the lane shades it
    /// was some ninety.
    fn direct_packet(
        &self,
        found: &[Found],
        packet: &SamplerPacket,
        counts: &mut RayCounts,
        sums: &mut [(Rgb, Rgb); PACKET],
    ) -> Option<Point2Lanes> {
        let block = Block::of(self.scene, 0);
        let glossy = |f: &Found| matches!(f, Found::Surface(s) if s.m.spread.is_wide());
        let reflection = found.iter().any(glossy)
            && self.scene.settings.max_depth > 0
            && packet.in_lanes(block.dim_of(Draw::Reflection));
        if block.lights == 0 {
            // The lit lanes' points and normals are gathered for shadow rays alone: a scene
            // without lights gathers none, and draws its reflection points alone.
            let lit = found
                .iter()
                .any(|f| matches!(f, Found::Surface(s) if s.is_lit()));
            return (lit && reflection).then(|| {
                let [u] = packet.get([block.dim_of(Draw::Reflection)]);
                u
            });
        }
        let lanes = LitLanes::of(found)?;
        let mut lane_sums = LaneSums::default();
        let mut reflection_points = None;
        // Two points at a time: drawn together, in lanes, one's chain of steps overlaps the
        // other's (see `SamplerPacket::get`).
        let mut draws = (block.shadow_rays().map(|(i, j)| Draw::Shadow(i, j)))
            .chain(reflection.then_some(Draw::Reflection));
        while let Some(first) = draws.next() {
            let second = draws.next();
            let drawn = match second {
                Some(second) => packet.get([first, second].map(|d| block.dim_of(d))),
                None => {
                    let [u] = packet.get([block.dim_of(first)]);
                    [u, Point2Lanes::default()]
                }
            };
            // One call of `shadow_packet`, which is then inlined, as its answers were
            // copied through memory out of line.
            for (draw, u) in [Some(first), second].into_iter().flatten().zip(&drawn) {
                match draw {
                    Draw::Shadow(light, _) => {
                        self.shadow_packet(light, &lanes, u, counts, &mut lane_sums)
                    }
                    Draw::Reflection => reflection_points = Some(*u),
                }
            }
        }
        let n = block.shadow as f32;
        for (l, sum) in sums.iter_mut().enumerate() {
            if lanes.lit >> l & 1 != 0 {
                *sum = (lane_sums.e.lane(l) / n, lane_sums.g.lane(l) / n);
            }
        }
        reflection_points
    }

    /// The shadow rays of the lit lanes toward light `light`, with the light samples `u`
    /// (by lane), traced together; what each unblocked one adds goes into its lane's sums.
    /// [`Self::shadow_ray`]'s tests run in lanes for the plain lanes, whose rays add to the
    /// diffuse part alone, and one by one for the others.
    fn shadow_packet(
        &self,
        light: u32,
        lanes: &LitLanes,
        u: &Point2Lanes,
        counts: &mut RayCounts,
        sums: &mut LaneSums,
    ) {
        let method = self.scene.settings.light_sampling;
        let light = &self.scene.lights[light as usize];
        let s = light.sample_packet(method, &lanes.points, u, lanes.lit);
        let (mut add, mut traced) = (LaneSums::default(), 0u32);
        // Every lane's ray as the plain lanes' are; the lanes traced one by one set theirs.
        let mut rays = RayLanes::new(PACKET);
        (rays.origin, rays.dir, rays.time) = (lanes.origins, s.dir, lanes.time);
        let mut ends = [0.0; PACKET];
        // The plain lanes' tests in lanes where the CPU has AVX2; the other lanes', and
        // all of them elsewhere, one by one.
        #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
        let mut one_by_one = lanes.lit & s.some;
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            let (through, e) = avx2::diffuse(avx, &s, lanes);
            add.e = e;
            traced = through & lanes.plain & s.some;
            one_by_one &= !lanes.plain;
            ends = s.distance;
        }
        for l in set_lanes(one_by_one) {
            let surface = lanes.surfaces[l].expect("a lit lane holds its surface");
            let sample = s.get(l).expect("the lane holds a sample");
            if let Some(r) = self.shadow_ray(surface, lanes.origin(l), sample) {
                rays.set(l, &r.ray);
                ends[l] = r.distance;
                add.e.set(l, r.e);
                add.g.set(l, r.g);
                traced |= 1 << l;
            }
        }
        if traced == 0 {
            return;
        }
        counts.shadow += u64::from(traced.count_ones());
        let clear = traced & !self.bvh.occluded_lanes(&rays, &ends, traced);
        sums.add(&add, clear);
    }

    /// The light sample of shadow ray `j` toward light `i` from `surface`.
    #[inline(always)]
    fn light_sample(
        &self,
        surface: &Surface,
        (i, j): (u32, u32),
        sampler: &PixelSampler,
    ) -> Option<LightSample> {
        let u = sampler.get(Effect::Light, surface.block.light(i, j));
        let method = self.scene.settings.light_sampling;
        self.scene.lights[i as usize].sample_by(method, surface.hit.point, u)
    }

    /// The shadow ray of light sample `s` from `surface`, leaving from `origin` (its hit's
    /// [`Hit::above`]), with what it adds to the irradiance and to the glossy lobe if
    /// nothing blocks it; `None` where it would add nothing.
    #[inline(always)]
    fn shadow_ray(&self, surface: &Surface, origin: Point3, s: LightSample) -> Option<ShadowRay> {
        let Surface {
            hit,
            m,
            block,
            glossy,
            ..
        } = surface;
        // The light must be above the geometric surface (else the shadow ray would start
        // below it); for the diffuse part also in front of the shading normal.
        let cos = s.dir.dot(hit.shading_normal);
        let above = s.dir.dot(hit.normal) > 0.0;
        let lit = m.diffuse > 0.0 && cos > 0.0 && above;
        let in_lobe = glossy.filter(|l| above && l.contains(s.dir));
        if !lit && in_lobe.is_none() {
            return None;
        }
        let g = in_lobe.map_or(Rgb::ZERO, |l| {
            let w = power(block.shadow as f32 * s.pdf, block.lobes as f32 * l.pdf);
            s.weight * (l.pdf * w)
        });
        Some(ShadowRay {
            // The offset origin is closer to the light than the hit point, never further.
            // The light is above the surface, so its side is the normal's.
            ray: hit.spawn_above(origin, s.dir),
            distance: s.distance,
            e: if lit { s.weight * cos } else { Rgb::ZERO },
            g,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::SamplerSetup;

    #[test]
    fn a_packet_of_camera_rays_shades_as_each_ray_alone() {
        // Every lit path of the first hit: a diffuse and glossy scene (glossy lobes lit by
        // light sampling with mis), several shadow rays per light, textures and glass (the
        // demo; with an odd count of shadow rays the first reflection ray's point is drawn
        // with the last one's light sample, with an even count alone), lights seen directly
        // and rays that escape, a point light and points inside a light (the camera's,
        // sampled one by one), hits at different instants (motion blur); packets of 1 to 8
        // camera rays of pixels spread over the image. Radiance and ray counts must match
        // the one-by-one shading exactly.
        let around_the_camera = "[[lights]]\ncenter = [0.0, 4.0, 7.5]\nradius = 6.5\n\
                                 intensity = 5.0\n[[lights]]\ncenter = [1.0, 3.0, 1.0]\n\
                                 radius = 0.0\nintensity = 20.0\n";
        for (file, edit, more) in [
            (
                "scenes/demo.toml",
                "[render]\nshadow_rays = 3\nglossy_lights = \"mis\"\n",
                "",
            ),
            (
                "scenes/demo.toml",
                "[render]\nshadow_rays = 2\nreflection_rays = 3\n",
                "",
            ),
            (
                "scenes/glossy.toml",
                "[render]\nglossy_lights = \"mis\"\n",
                "",
            ),
            (
                "scenes/soft_shadows.toml",
                "[render]\nshadow_rays = 2\n",
                "",
            ),
            ("scenes/soft_shadows.toml", "[render]\n", around_the_camera),
            ("scenes/motion.toml", "[render]\nshadow_rays = 2\n", ""),
        ] {
            let src = std::fs::read_to_string(file)
                .unwrap()
                .replacen("[render]\n", edit, 1)
                + more;
            let scene = crate::scene::parse(&src, std::path::Path::new(file)).unwrap();
            let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
            let it = Integrator {
                scene: &scene,
                bvh: &bvh,
            };
            let setup = SamplerSetup::new(scene.settings.sampler, 16, 3);
            let (w, h) = (97u32, 61u32);
            let mut lit = 0;
            for k in 0..300u32 {
                let len = 1 + (k % PACKET as u32) as usize;
                let pixels: Vec<u64> = (0..len as u64)
                    .map(|l| (k as u64 * 37 + l * 5) % (w * h) as u64)
                    .collect();
                let samplers: Vec<PixelSampler> =
                    pixels.iter().map(|&p| setup.pixel(p, k % 16)).collect();
                let rays: Vec<Ray> = pixels
                    .iter()
                    .zip(&samplers)
                    .map(|(&p, s)| {
                        let u = s.get(Effect::Pixel, DIM_PIXEL);
                        let film = Point2::new(
                            ((p % w as u64) as f32 + u.x) / w as f32,
                            ((p / w as u64) as f32 + u.y) / h as f32,
                        );
                        let time = scene.camera.time(s.get(Effect::Time, DIM_TIME).x);
                        scene.camera.ray(
                            film,
                            w as f32 / h as f32,
                            s.get(Effect::Lens, DIM_LENS),
                            time,
                        )
                    })
                    .collect();
                let hits: Vec<Option<Hit>> = rays
                    .iter()
                    .map(|r| bvh.intersect(r, f32::INFINITY, &scene.attributes))
                    .collect();
                let mut packed = RayCounts::default();
                let packet = SamplerPacket::new(&samplers);
                let lanes = RayLanes::of(&rays);
                let together = it.radiance_of_camera_packet(&lanes, &hits, &packet, &mut packed);
                let mut alone = RayCounts::default();
                for (((ray, hit), s), l) in rays.iter().zip(&hits).zip(&samplers).zip(&together) {
                    let one = it.shade(ray, *hit, 0, None, s, &mut alone);
                    assert_eq!(
                        one.to_array().map(f32::to_bits),
                        l.to_array().map(f32::to_bits),
                        "{file} packet {k}"
                    );
                }
                assert_eq!(packed, alone, "{file} packet {k}");
                lit += packed.shadow;
            }
            assert!(
                lit > 300,
                "{file}: {lit} shadow rays: the packets must reach lit surfaces"
            );
        }
    }

    #[test]
    fn power_weights_sum_to_one() {
        for (a, b) in [(1.0f32, 1.0f32), (3.0, 0.5), (0.0, 2.0), (1e-20, 1e20)] {
            assert!((power(a, b) + power(b, a) - 1.0).abs() < 1e-6, "{a} {b}");
        }
        assert_eq!(
            power(f32::INFINITY, 5.0),
            1.0,
            "a point light: light sampling alone"
        );
        assert_eq!(power(5.0, f32::INFINITY), 0.0);
        assert_eq!(power(0.0, 0.0), 0.0);
        assert!((power(3.0, 1.0) - 0.9).abs() < 1e-6, "9 / (9 + 1)");
    }

    #[test]
    fn blocks_give_every_ray_a_dimension_of_its_own() {
        let src = "[render]\nshadow_rays = 3\nreflection_rays = 2\n[camera]\neye = [0, 0, 5]\n\
                   look_at = [0, 0, 0]\n[materials.m]\n[[lights]]\ncenter = [0, 4, 0]\n\
                   intensity = 1\n[[lights]]\ncenter = [0, -4, 0]\nintensity = 1\n";
        let scene = crate::scene::parse(src, std::path::Path::new("t.toml")).unwrap();
        let mut dims = vec![DIM_PIXEL, DIM_LENS, DIM_TIME];
        for depth in 0..3 {
            let b = Block::of(&scene, depth);
            assert_eq!(b.base as usize, dims.len(), "blocks follow each other");
            for i in 0..2 {
                dims.extend((0..b.shadow).map(|j| b.light(i, j)));
            }
            dims.extend((0..b.lobes).map(|j| b.reflect(j)));
            dims.extend((0..b.lobes).map(|j| b.transmit(j)));
            assert_eq!(b.end() as usize, dims.len());
        }
        // 3 x 2 shadow and 2 x 2 lobe rays at the first hit, 2 + 2 at each deeper one.
        assert_eq!(dims.len(), 3 + 10 + 4 + 4);
        assert!(
            dims.iter().enumerate().all(|(i, &d)| d == i as u32),
            "{dims:?}"
        );
    }

    #[test]
    fn a_lobe_of_no_spread_traces_one_ray_whatever_the_rays_per_hit() {
        // A sphere of `spread` before a lit wall: with 4 reflection rays per hit a perfect
        // mirror traces one ray per mirror hit, as with 1; a glossy sphere traces four at
        // its first hits. (The images differ: the deeper bounces' dimensions follow the
        // first hit's block, which holds 4 lobe dimensions or 1.)
        let scene = |spread: f32, rays: u32| {
            let src = format!(
                "[render]\nreflection_rays = {rays}\n[camera]\neye = [0, 0, 5]\n\
                 look_at = [0, 0, 0]\nfov = 30\n[materials.ball]\nreflect = 0.9\n\
                 diffuse = 0.0\nspread = {spread}\n[materials.wall]\n[[lights]]\n\
                 center = [0, 3, 4]\nradius = 0.5\nintensity = 40\n[[spheres]]\n\
                 center = [0, 0, 0]\nradius = 1\nmaterial = \"ball\"\n[[spheres]]\n\
                 center = [0, 0, 106]\nradius = 100\nmaterial = \"wall\"\n"
            );
            crate::scene::parse(&src, std::path::Path::new("t.toml")).unwrap()
        };
        let shade_all = |scene: &Scene| {
            let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
            let it = Integrator { scene, bvh: &bvh };
            let setup = SamplerSetup::new(scene.settings.sampler, 16, 3);
            let mut counts = RayCounts::default();
            for k in 0..400u32 {
                let film = Point2::new((k % 20) as f32 / 20.0, (k / 20) as f32 / 20.0);
                let ray = scene.camera.ray(film, 1.0, Point2::ZERO, 0.0);
                let hit = bvh.intersect(&ray, f32::INFINITY, &scene.attributes);
                let s = setup.pixel(k as u64, k % 16);
                let l = it.shade(&ray, hit, 0, None, &s, &mut counts);
                assert!(l.is_finite(), "{l:?}");
            }
            counts.reflection
        };
        let one = shade_all(&scene(0.0, 1));
        let four = shade_all(&scene(0.0, 4));
        // Radius 1 at 5 units in a 30-degree view: about 130 of the 400 pixels.
        assert!(one > 100, "{one} reflection rays: the ball must be in view");
        assert_eq!(four, one, "a perfect mirror traces one ray per hit");
        let glossy = [1, 4].map(|rays| shade_all(&scene(0.1, rays)));
        assert!(
            glossy[1] >= 3 * glossy[0],
            "{glossy:?}: four rays per first hit"
        );
    }
}
