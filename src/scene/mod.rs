//! The validated, immutable scene: camera, render settings, materials, lights and
//! primitives. Everything in a [`Scene`] has passed the checks in [`file`], so the renderer
//! never meets a NaN coordinate, an unknown material or an energy-creating surface.

pub mod file;
pub mod source;

use crate::camera::Camera;
use crate::color::Rgb;
use crate::geometry::{Primitive, TriangleAttributes};
use crate::integrator::GlossyLights;
use crate::light::{LightSampling, SphereLight};
use crate::material::Material;
use crate::sampling::SamplerKind;
use crate::texture::Texture;
use std::sync::Arc;

pub use file::{load, parse, SceneError};
pub use source::Source;

/// Index into [`Scene::materials`].
pub type MaterialId = u32;

/// The most pixels an image may have: 8192 x 8192. The film holds 48 bytes per pixel
/// (two f64 RGB sums), so this caps it at 3 GiB on a 24 GiB machine.
pub const MAX_PIXELS: u64 = 1 << 26;
/// The most samples per pixel a render may ask for.
pub const MAX_SAMPLES: u32 = 1 << 24;
/// The deepest reflection recursion allowed.
pub const MAX_DEPTH: u32 = 64;
/// The most reflection (or transmission) rays, and the most shadow rays per light, that the
/// camera ray's first hit may trace.
pub const MAX_RAYS_PER_HIT: u32 = 64;

/// The `[render]` table: what to compute and how.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width in pixels, >= 1.
    pub width: u32,
    /// Image height in pixels, >= 1.
    pub height: u32,
    /// Samples per pixel: the number of progressive passes to reach.
    pub samples: u32,
    /// Sample pattern.
    pub sampler: SamplerKind,
    /// Reflection recursion limit: 0 means no reflection rays.
    pub max_depth: u32,
    /// Reflection rays (and as many transmission rays) the camera ray's first hit traces,
    /// averaged; deeper hits trace one each, so the branching stays at the first hit.
    pub reflection_rays: u32,
    /// Shadow rays per light at the camera ray's first hit, averaged; deeper hits one each.
    pub shadow_rays: u32,
    /// How shadow rays pick their point on a light.
    pub light_sampling: LightSampling,
    /// How glossy reflections find the lights.
    pub glossy_lights: GlossyLights,
    /// Radiance of rays that escape the scene.
    pub background: Rgb,
    /// Constant ambient radiance seen (unshadowed) by diffuse surfaces.
    pub ambient: Rgb,
    /// Seed of every random number.
    pub seed: u64,
    /// Whether passes after the first few skip pixels by their noise ([`crate::adaptive`]):
    /// `samples` then counts passes, and a pixel renders in a share of them.
    pub adaptive: bool,
    /// Whether the even and odd passes follow independent patterns, so that the film can
    /// estimate its own error (default); `false`: every pass follows one pattern of the
    /// whole target, which lowers the error where strata matter (at edges, about 1.4 times
    /// lower RMSE at 64 samples), with no estimate, so no adaptive sampling or error goal.
    pub error_estimate: bool,
    /// Where set, only this effect's dimensions are sampled, the others frozen (the
    /// previewer's noise-by-effect view; never read from a scene file).
    pub isolate: Option<crate::sampling::Effect>,
}

impl RenderSettings {
    /// Checks the image size against [`MAX_PIXELS`], before anything is allocated.
    pub fn check_size(width: u32, height: u32) -> Result<(), String> {
        if width == 0 || height == 0 {
            return Err(format!(
                "image size {width} x {height}: width and height must be at least 1"
            ));
        }
        let pixels = width as u64 * height as u64;
        if pixels > MAX_PIXELS {
            return Err(format!(
                "image size {width} x {height} = {pixels} pixels is over the limit of {MAX_PIXELS} pixels (8192 x 8192)"
            ));
        }
        Ok(())
    }

    /// `width / height`.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }
}

impl Scene {
    /// Whether anything moves (only then do rays need a time sample).
    pub fn has_motion(&self) -> bool {
        self.primitives.iter().any(|p| {
            matches!(
                p.shape,
                crate::geometry::Shape::MovingSphere(..)
                    | crate::geometry::Shape::MovingTriangle(..)
            )
        })
    }
}

/// A scene ready to render.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Name shown in outputs (the scene file's stem).
    pub name: String,
    /// Settings from `[render]`.
    pub settings: RenderSettings,
    /// The camera.
    pub camera: Camera,
    /// Materials, indexed by [`MaterialId`].
    pub materials: Vec<Material>,
    /// Material names, parallel to `materials`.
    pub material_names: Vec<String>,
    /// Textures, indexed by [`crate::material::TextureId`]. Shared: the previewer clones
    /// a scene for every restart, and images and meshes can be large.
    pub textures: Arc<Vec<Texture>>,
    /// Sphere lights.
    pub lights: Vec<SphereLight>,
    /// Light names, parallel to `lights`: the file's `name`, else the position from 1.
    pub light_names: Vec<String>,
    /// Spheres and triangles (of triangle lists and meshes).
    pub primitives: Arc<Vec<Primitive>>,
    /// Vertex uvs and normals of the triangles that have them.
    pub attributes: Arc<Vec<TriangleAttributes>>,
    /// Things the loader skipped or changed, for the user to read.
    pub warnings: Vec<String>,
    /// Every file the scene was made from: the scene file, then its textures and meshes,
    /// with digests of their contents. No output may be written over one of them.
    pub sources: Vec<Source>,
}
