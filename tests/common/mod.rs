//! Helpers shared by the whole-render tests: scenes from TOML text, renders to a resolved
//! image, and image distances.
#![allow(dead_code)]

use penumbra::color::Rgb;
use penumbra::render::RenderSession;
use penumbra::scene::{self, Scene};
use std::path::Path;

/// A scene from TOML source; panics with the loader's message if it is invalid.
pub fn scene(src: &str) -> Scene {
    scene::parse(src, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// Renders `scene` to its sample target and returns the resolved linear image.
pub fn render(scene: Scene) -> Vec<Rgb> {
    let mut session = RenderSession::new(scene).expect("session");
    while !session.is_done() {
        session.run_pass(&|| false).expect("not cancelled");
    }
    assert_eq!(session.stats().rays.invalid, 0, "no NaN or infinite sample");
    session.film().resolve()
}

/// Renders the scene in `src` with `samples` passes and `seed`.
pub fn render_src(src: &str, samples: u32, seed: u64) -> Vec<Rgb> {
    let mut s = scene(src);
    s.settings.samples = samples;
    s.settings.seed = seed;
    render(s)
}

#[allow(unused_imports)]
pub use penumbra::metric::rmse;

/// A diffuse sphere on a floor under a large sphere light: the sphere's outline against the
/// background is an edge in the pixel dimension, its shadow a penumbra in the light's.
pub const EDGE_SCENE: &str = r#"
[render]
width = 32
height = 32
sampler = "jittered"
background = [0.9, 0.9, 0.9]
[camera]
eye = [0, 2.5, 4]
look_at = [0, 0.3, 0]
fov = 40
[materials.white]
color = [0.8, 0.8, 0.8]
[[lights]]
center = [1.5, 3, 0]
radius = 1.0
intensity = 25
[[spheres]]
center = [0, 0.6, 0]
radius = 0.6
material = "white"
[[triangles]]
vertices = [[-3, 0, -3], [-3, 0, 3], [3, 0, 3]]
material = "white"
[[triangles]]
vertices = [[-3, 0, -3], [3, 0, 3], [3, 0, -3]]
material = "white"
"#;

/// Least-squares slope of `ln y` against `ln x`.
pub fn log_log_slope(xs: &[f64], ys: &[f64]) -> f64 {
    let lx: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
    let ly: Vec<f64> = ys.iter().map(|y| y.ln()).collect();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let cov: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let var: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    cov / var
}

/// A fresh folder `penumbra-GROUP-TAG-*` in the system's temporary folder, removed with
/// everything in it when the value is dropped, so test runs leave nothing behind.
pub struct Scratch(tempfile::TempDir);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        self.0.path()
    }
}

/// A new, empty [`Scratch`] folder for one test.
pub fn fresh_dir(group: &str, tag: &str) -> Scratch {
    let dir = tempfile::Builder::new()
        .prefix(&format!("penumbra-{group}-{tag}-"))
        .tempdir();
    Scratch(dir.expect("a scratch folder in the temporary folder"))
}

/// Every sampled dimension in use: a lens, an open shutter with a moving sphere, a glossy
/// floor, glass and a sphere light.
pub const EFFECTS_SCENE: &str = r#"
[render]
width = 24
height = 16
samples = 21
[camera]
eye = [0, 1.2, 5]
look_at = [0, 0.6, 0]
fov = 40
aperture = 0.15
focus_distance = 5
shutter = [0, 1]
[materials.floor]
color = [0.6, 0.6, 0.6]
reflect = 0.3
spread = 0.2
[materials.glass]
transmit = 0.9
ior = 1.5
spread = 0.05
[materials.red]
color = [0.8, 0.2, 0.2]
[[lights]]
center = [1, 4, 2]
radius = 0.6
intensity = 40
[[spheres]]
center = [-0.8, 0.6, 0]
radius = 0.6
material = "red"
velocity = [1, 0, 0]
[[spheres]]
center = [0.8, 0.6, 0.5]
radius = 0.6
material = "glass"
[[triangles]]
vertices = [[-5, 0, -5], [-5, 0, 5], [5, 0, 5]]
material = "floor"
[[triangles]]
vertices = [[-5, 0, -5], [5, 0, 5], [5, 0, -5]]
material = "floor"
"#;
