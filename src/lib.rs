//! penumbra: a progressive distribution ray tracer after Cook, Porter and Carpenter (1984).
//!
//! Every ray that a classic ray tracer traces once is replaced here by many rays spread over
//! the domain it stands for: the pixel area (antialiasing), the light's area (soft shadows)
//! and the reflection lobe (glossy reflection). Passes add one sample per pixel each, so an
//! image can be watched converging.
//!
//! Data flows one way: scene file ([`scene::file`]) -> validated [`scene::Scene`] ->
//! [`bvh::Bvh`] -> [`render::RenderSession`] -> per-pass [`sampling::PixelSampler`] (and,
//! where asked for, [`adaptive`]'s choice of pixels) -> [`integrator`] -> [`film::Film`] ->
//! [`output`].
// `simd` alone may allow it, for its run-time dispatch.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod adaptive;
#[cfg(feature = "gui")]
pub mod app;
pub mod bvh;
pub mod camera;
pub mod chart;
pub mod cli;
pub mod color;
pub mod driver;
pub mod files;
pub mod film;
pub mod film_file;
pub mod geometry;
pub mod integrator;
pub mod light;
pub mod material;
pub mod math;
pub mod memory;
pub mod metric;
pub mod names;
pub mod output;
pub mod plot;
pub mod ranges;
pub mod render;
pub mod sampling;
pub mod scene;
pub mod settings;
pub mod simd;
pub mod slurm;
pub mod texture;
