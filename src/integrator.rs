//! Radiance along one ray, Cook-style: direct light from every sphere light by one shadow
//! ray each, a constant ambient term on diffuse surfaces, and one glossy reflection ray
//! distributed over the material's cone, recursively to `max_depth`.
//!
//! Sample dimensions are fixed by role, so that dimension `d` means the same thing in every
//! pass (which is what keeps each dimension stratified): dimension 0 is the pixel area;
//! bounce `b` uses `1 + b (L + 1) + i` for light `i` of `L` and `1 + b (L + 1) + L` for the
//! reflection lobe.

use crate::bvh::Bvh;
use crate::color::Rgb;
use crate::geometry::Hit;
use crate::material::mirror;
use crate::math::{Frame, Interval, Ray};
use crate::sampling::PixelSampler;
use crate::scene::Scene;
use std::f32::consts::FRAC_1_PI;
use std::ops::AddAssign;

/// Rays traced, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounts {
    /// Primary rays.
    pub camera: u64,
    /// Shadow rays towards lights.
    pub shadow: u64,
    /// Glossy reflection rays.
    pub reflection: u64,
    /// Samples whose radiance came out NaN or infinite and were dropped (should stay 0).
    pub invalid: u64,
}

impl RayCounts {
    /// Every ray traced.
    pub fn total(&self) -> u64 {
        self.camera + self.shadow + self.reflection
    }
}

impl AddAssign for RayCounts {
    fn add_assign(&mut self, o: Self) {
        self.camera += o.camera;
        self.shadow += o.shadow;
        self.reflection += o.reflection;
        self.invalid += o.invalid;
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
    /// Radiance arriving at a ray's origin along it; `depth` counts reflections so far.
    pub fn radiance(
        &self,
        ray: &Ray,
        depth: u32,
        sampler: &PixelSampler,
        counts: &mut RayCounts,
    ) -> Rgb {
        let hit = self.bvh.intersect(ray, f32::INFINITY);
        let t_max = hit.map_or(f32::INFINITY, |h| h.t);
        if let Some(emitted) = self.light_seen(ray, t_max) {
            return emitted;
        }
        let Some(hit) = hit else {
            return self.scene.settings.background;
        };
        let m = &self.scene.materials[hit.material as usize];
        let lights = self.scene.lights.len() as u32;
        let base = 1 + depth * (lights + 1);
        let mut l = Rgb::ZERO;
        if m.diffuse > 0.0 {
            let albedo = m.albedo();
            l += albedo * self.scene.settings.ambient;
            l += albedo * FRAC_1_PI * self.direct(&hit, base, sampler, counts);
        }
        if m.reflect > 0.0 && depth < self.scene.settings.max_depth {
            let axis = mirror(ray.dir, hit.normal);
            let dir = Frame::from_z(axis).to_world(m.lobe().sample(sampler.get_2d(base + lights)));
            // A direction below the surface gets weight 0 (as in Mitsuba): no light leaks
            // through, and no energy is made up to compensate.
            if dir.dot(hit.normal) > 0.0 {
                counts.reflection += 1;
                l += m.specular()
                    * self.radiance(&hit.spawn(dir.normalize()), depth + 1, sampler, counts);
            }
        }
        l
    }

    /// Irradiance at `hit` from all lights (one shadow ray each), before the `albedo / pi`.
    fn direct(&self, hit: &Hit, base: u32, sampler: &PixelSampler, counts: &mut RayCounts) -> Rgb {
        let mut e = Rgb::ZERO;
        for (i, light) in self.scene.lights.iter().enumerate() {
            let Some(s) = light.sample(hit.point, sampler.get_2d(base + i as u32)) else {
                continue;
            };
            let cos = s.dir.dot(hit.normal);
            if cos <= 0.0 {
                continue;
            }
            counts.shadow += 1;
            let shadow = hit.spawn(s.dir);
            // The offset origin is closer to the light than the hit point was, never further.
            if !self.bvh.occluded(&shadow, s.distance) {
                e += s.weight * cos;
            }
        }
        e
    }

    /// The emitted radiance of the nearest light surface hit before `t_max`, if any.
    fn light_seen(&self, ray: &Ray, t_max: f32) -> Option<Rgb> {
        let mut best: Option<(f32, Rgb)> = None;
        for light in &self.scene.lights {
            let limit = best.map_or(t_max, |b| b.0);
            if let Some(t) = light.intersect(ray, Interval::new(0.0, limit)) {
                best = Some((t, light.radiance()));
            }
        }
        best.map(|b| b.1)
    }
}
