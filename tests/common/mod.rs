//! Helpers shared by the whole-render tests: scenes from TOML text, renders to a resolved
//! image, and image distances.
#![allow(dead_code)]

use penumbra::color::Rgb;
use penumbra::render::RenderSession;
use penumbra::scene::{self, Scene};
use std::path::{Path, PathBuf};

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

/// RMS difference of the per-pixel luminance-free channel mean.
pub fn rmse(a: &[Rgb], b: &[Rgb]) -> f64 {
    assert_eq!(a.len(), b.len());
    let sq: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| {
            let d = (*x - *y).as_dvec3();
            d.length_squared() / 3.0
        })
        .sum();
    (sq / a.len() as f64).sqrt()
}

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

/// An empty folder `penumbra-GROUP-TAG-PID` in the system's temporary folder, emptied if a
/// previous run left it.
pub fn fresh_dir(group: &str, tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("penumbra-{group}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
