//! Speed against accuracy, measured: what `penumbra chart` runs. For each curve (a sampler,
//! or one setting of a compared choice) and sample counts 1, 2, 4, ... N, with K seeds
//! each, a render's wall time and rays and its error against a reference image.
//!
//! Errors are of luminance, the quantity the film's own estimate
//! ([`crate::film::Film::estimated_rmse`]) estimates, so the two can be set side by side:
//! `rmse` against the reference, `rel_rmse` that divided by the reference's RMS luminance.
//! The reference is rendered at 16 times the largest count (its own error then adds about
//! 3% to the smallest error measured) and cached under a hash of everything it depends
//! on: the scene file, every file it reads, the image size, its sample count and the
//! program's version.

use crate::bvh::Bvh;
use crate::color::{luminance, Rgb};
use crate::integrator::GlossyLights;
use crate::light::LightSampling;
use crate::metric::luminance_rmse;
use crate::render::RenderSession;
use crate::sampling::SamplerKind;
use crate::scene::{source, Scene};
use sha2::{Digest, Sha256};
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The seed of the reference render: no run uses it (runs take seeds 1 to K).
const REFERENCE_SEED: u64 = 0xC0FFEE;

/// One curve of the chart: what varies between curves.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The legend's and the CSV's name for it.
    pub setting: String,
    /// The sampler its runs use.
    pub sampler: SamplerKind,
    /// The one render setting it changes, beside the sampler.
    pub edit: Edit,
}

/// A render setting a curve changes from the scene's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edit {
    /// Nothing.
    None,
    /// `reflection_rays`.
    ReflectionRays(u32),
    /// `shadow_rays`.
    ShadowRays(u32),
    /// `light_sampling`.
    LightSampling(LightSampling),
    /// `glossy_lights`.
    GlossyLights(GlossyLights),
    /// `adaptive` (on, with the error estimate it plans by).
    Adaptive(bool),
    /// `error_estimate` (off, every pixel in every pass: nothing to plan by).
    ErrorEstimate(bool),
}

impl Edit {
    /// `name=value`, as the legend and the CSV show it.
    pub fn label(self) -> String {
        match self {
            Edit::None => String::new(),
            Edit::ReflectionRays(k) => format!("reflection_rays={k}"),
            Edit::ShadowRays(k) => format!("shadow_rays={k}"),
            Edit::LightSampling(m) => format!("light_sampling={}", m.name()),
            Edit::GlossyLights(m) => format!("glossy_lights={}", m.name()),
            Edit::Adaptive(on) => format!("adaptive={on}"),
            Edit::ErrorEstimate(on) => format!("error_estimate={on}"),
        }
    }
}

impl Curve {
    /// The curve of `sampler` with the scene's other settings.
    pub fn sampler(sampler: SamplerKind) -> Self {
        Self {
            setting: sampler.name().to_string(),
            sampler,
            edit: Edit::None,
        }
    }

    /// The curve of `sampler` with `edit`, named by the edit.
    pub fn edited(sampler: SamplerKind, edit: Edit) -> Self {
        Self {
            setting: edit.label(),
            sampler,
            edit,
        }
    }

    /// The scene with this curve's settings, `samples` and `seed`.
    fn apply(&self, scene: &Scene, samples: u32, seed: u64) -> Scene {
        let mut scene = scene.clone();
        let s = &mut scene.settings;
        (s.sampler, s.samples, s.seed) = (self.sampler, samples, seed);
        match self.edit {
            Edit::None => {}
            Edit::ReflectionRays(k) => s.reflection_rays = k,
            Edit::ShadowRays(k) => s.shadow_rays = k,
            Edit::LightSampling(m) => s.light_sampling = m,
            Edit::GlossyLights(m) => s.glossy_lights = m,
            Edit::Adaptive(on) => {
                s.adaptive = on;
                s.error_estimate |= on;
            }
            Edit::ErrorEstimate(on) => {
                s.error_estimate = on;
                s.adaptive &= on;
            }
        }
        scene
    }
}

/// One render of the chart's data.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The curve it belongs to.
    pub setting: String,
    /// Its sampler.
    pub sampler: SamplerKind,
    /// Samples per pixel.
    pub samples: u32,
    /// Its seed.
    pub seed: u64,
    /// Wall time of its passes.
    pub seconds: f64,
    /// Rays it traced.
    pub rays: u64,
    /// RMSE of luminance against the reference.
    pub rmse: f64,
    /// `rmse` over the reference's RMS luminance.
    pub rel_rmse: f64,
    /// The film's own estimate of `rmse` (none for one sample).
    pub estimated_rmse: Option<f64>,
}

/// The sample counts of a chart up to `max`: the powers of two below it, and `max`.
pub fn counts(max: u32) -> Vec<u32> {
    let mut c: Vec<u32> = (0..32)
        .map(|k| 1u32 << k)
        .take_while(|&n| n < max)
        .collect();
    c.push(max.max(1));
    c
}

/// The reference's sample count for a chart up to `max` samples.
pub fn reference_samples(max: u32) -> u32 {
    max.saturating_mul(16).min(crate::scene::MAX_SAMPLES)
}

/// The key a cached reference of `scene` at `samples` is stored under: it changes when
/// any file the scene reads, the image size, the sample count or the program changes.
pub fn reference_key(scene: &Scene, samples: u32) -> String {
    let s = &scene.settings;
    let text = format!(
        "{}\n{}x{}\n{samples}\n{}",
        source::listing(&scene.sources),
        s.width,
        s.height,
        env!("CARGO_PKG_VERSION")
    );
    Sha256::digest(text.as_bytes())
        .iter()
        .take(8)
        .fold(String::new(), |mut k, b| {
            let _ = write!(k, "{b:02x}");
            k
        })
}

/// Renders `scene` as `curve` sets it, with `samples` and `seed`, on the current rayon pool
/// over the shared hierarchy; `pass_done` is told after every pass.
fn render(
    scene: &Scene,
    bvh: &Arc<Bvh>,
    (curve, samples, seed): (&Curve, u32, u64),
    pass_done: &dyn Fn(),
) -> Result<RenderSession, String> {
    let scene = curve.apply(scene, samples, seed);
    let mut session = RenderSession::with_bvh(scene, Arc::clone(bvh))?;
    while !session.is_done() {
        session.run_pass(&|| false);
        pass_done();
    }
    Ok(session)
}

/// The reference image: `samples` jittered samples of the scene as it is, at a seed no run
/// uses.
pub fn render_reference(
    scene: &Scene,
    bvh: &Arc<Bvh>,
    samples: u32,
    pass_done: &dyn Fn(),
) -> Result<Vec<Rgb>, String> {
    let curve = Curve::sampler(SamplerKind::Jittered);
    let session = render(scene, bvh, (&curve, samples, REFERENCE_SEED), pass_done)?;
    Ok(session.film().resolve())
}

/// The largest reference file read.
pub const MAX_REFERENCE_BYTES: u64 = 1 << 30;

/// A reference image from a linear EXR file of `size`, as penumbra writes them; errors
/// leave naming the file to the caller.
pub fn read_reference(path: &Path, (width, height): (u32, u32)) -> Result<Vec<Rgb>, String> {
    let bytes = crate::files::read_bounded(path, MAX_REFERENCE_BYTES, "reference")?;
    let image = image::load_from_memory_with_format(&bytes, image::ImageFormat::OpenExr)
        .map_err(|e| format!("not a readable EXR image: {e}"))?
        .into_rgb32f();
    if image.dimensions() != (width, height) {
        return Err(format!(
            "the reference is {} x {}, the chart renders {width} x {height}",
            image.width(),
            image.height()
        ));
    }
    let pixels: Vec<Rgb> = image.pixels().map(|p| Rgb::from_array(p.0)).collect();
    if pixels.iter().any(|c| !c.is_finite()) {
        return Err("the reference holds NaN or infinite values".into());
    }
    Ok(pixels)
}

/// Where the cached reference of a chart written to `output` lives: beside it, named by
/// the chart's name and [`reference_key`].
pub fn reference_cache(output: &Path, key: &str) -> PathBuf {
    let stem = output
        .file_stem()
        .map_or_else(|| "chart".into(), |s| s.to_string_lossy().into_owned());
    output.with_file_name(format!("{stem}.reference-{key}.exr"))
}

/// Earlier cached references of the chart at `output` other than `keep`: files of exactly
/// the cache's own naming pattern, which no one else writes, so they are ours to remove.
pub fn stale_references(output: &Path, keep: &Path) -> Vec<PathBuf> {
    let Some(dir) = output.parent().map(|d| {
        if d.as_os_str().is_empty() {
            Path::new(".")
        } else {
            d
        }
    }) else {
        return Vec::new();
    };
    let stem = output
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let prefix = format!("{stem}.reference-");
    let ours = |name: &str| {
        name.strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(".exr"))
            .is_some_and(|key| key.len() == 16 && key.bytes().all(|b| b.is_ascii_hexdigit()))
    };
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter(|e| ours(&e.file_name().to_string_lossy()))
        .map(|e| e.path())
        .filter(|p| p.file_name() != keep.file_name())
        .collect()
}

/// Every run of the chart: each curve, each count up to `max_samples`, seeds 1 to `seeds`.
pub fn measure(
    scene: &Scene,
    bvh: &Arc<Bvh>,
    reference: &[Rgb],
    (curves, max_samples, seeds): (&[Curve], u32, u64),
    pass_done: &dyn Fn(),
) -> Result<Vec<Run>, String> {
    let scale = rms_luminance(reference).max(f64::MIN_POSITIVE);
    // One untimed pass first: the pool's threads and the caches warm up on it, not on the
    // first curve's first run.
    if let Some(first) = curves.first() {
        render(scene, bvh, (first, 1, 0), &|| {})?;
    }
    let mut runs = Vec::new();
    for curve in curves {
        for samples in counts(max_samples) {
            for seed in 1..=seeds {
                let session = render(scene, bvh, (curve, samples, seed), pass_done)?;
                let film = session.film();
                let rmse = luminance_rmse(&film.resolve(), reference);
                let stats = session.stats();
                runs.push(Run {
                    setting: curve.setting.clone(),
                    sampler: curve.sampler,
                    samples,
                    seed,
                    seconds: stats.time.as_secs_f64(),
                    rays: stats.rays.total(),
                    rmse,
                    rel_rmse: rmse / scale,
                    estimated_rmse: film.estimated_rmse(),
                });
            }
        }
    }
    Ok(runs)
}

/// Passes a chart renders: its reference (if rendered) and every run; for a progress bar.
pub fn total_passes(curves: usize, max_samples: u32, seeds: u64) -> u64 {
    let per_curve: u64 = counts(max_samples).iter().map(|&n| n as u64).sum();
    curves as u64 * per_curve * seeds
}

fn rms_luminance(image: &[Rgb]) -> f64 {
    let sum: f64 = image.iter().map(|c| (luminance(*c) as f64).powi(2)).sum();
    (sum / image.len().max(1) as f64).sqrt()
}

/// The runs as CSV: a header, then one row per run.
pub fn csv(runs: &[Run]) -> String {
    let mut out =
        String::from("setting,sampler,samples,seed,seconds,rays,rmse,rel_rmse,estimated_rmse\n");
    for r in runs {
        let estimate = r
            .estimated_rmse
            .map_or(String::new(), |e| format!("{e:.6e}"));
        let _ = writeln!(
            out,
            "{},{},{},{},{:.6},{},{:.6e},{:.6e},{estimate}",
            r.setting,
            r.sampler.name(),
            r.samples,
            r.seed,
            r.seconds,
            r.rays,
            r.rmse,
            r.rel_rmse
        );
    }
    out
}

/// One point of a curve: the mean over seeds at one sample count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Samples per pixel.
    pub samples: u32,
    /// Mean wall seconds.
    pub seconds: f64,
    /// Root of the mean squared error over the seeds.
    pub rmse: f64,
    /// The same of the film's estimate, where every seed has one.
    pub estimated_rmse: Option<f64>,
}

/// The points of the curve `setting`, in order of samples.
pub fn points(runs: &[Run], setting: &str) -> Vec<Point> {
    let mine: Vec<&Run> = runs.iter().filter(|r| r.setting == setting).collect();
    let mut samples: Vec<u32> = mine.iter().map(|r| r.samples).collect();
    samples.dedup();
    samples
        .into_iter()
        .map(|n| {
            let at: Vec<&&Run> = mine.iter().filter(|r| r.samples == n).collect();
            let k = at.len() as f64;
            let root_mean_square =
                |v: &mut dyn Iterator<Item = f64>| (v.map(|x| x * x).sum::<f64>() / k).sqrt();
            let estimates: Option<Vec<f64>> = at.iter().map(|r| r.estimated_rmse).collect();
            Point {
                samples: n,
                seconds: at.iter().map(|r| r.seconds).sum::<f64>() / k,
                rmse: root_mean_square(&mut at.iter().map(|r| r.rmse)),
                estimated_rmse: estimates.map(|e| root_mean_square(&mut e.into_iter())),
            }
        })
        .collect()
}

/// Least-squares slope of `ln y` against `ln x` over the pairs where both are positive;
/// `None` with fewer than two.
pub fn log_log_slope(pairs: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> = pairs
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if logs.len() < 2 {
        return None;
    }
    let n = logs.len() as f64;
    let (mx, my) = logs
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let cov: f64 = logs.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let var: f64 = logs.iter().map(|(x, _)| (x - mx) * (x - mx)).sum();
    (var > 0.0).then(|| cov / var)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_powers_of_two_then_the_maximum() {
        assert_eq!(counts(1), [1]);
        assert_eq!(counts(16), [1, 2, 4, 8, 16]);
        assert_eq!(counts(100), [1, 2, 4, 8, 16, 32, 64, 100]);
        assert_eq!(reference_samples(256), 4096);
    }

    #[test]
    fn the_reference_cache_is_named_by_its_key_and_only_ours_are_stale() {
        let scratch = tempfile::Builder::new()
            .prefix("penumbra-chart-cache-")
            .tempdir()
            .unwrap();
        let dir = scratch.path();
        let output = dir.join("c.png");
        let keep = reference_cache(&output, "0123456789abcdef");
        assert_eq!(keep, dir.join("c.reference-0123456789abcdef.exr"));
        let old = reference_cache(&output, "fedcba9876543210");
        let names = [
            "c.reference-0123456789abcdef.exr",
            "c.reference-fedcba9876543210.exr",
            "c.reference-mine.exr",
            "d.reference-fedcba9876543210.exr",
            "c.reference-fedcba9876543210.exr.bak",
        ];
        for n in names {
            std::fs::write(dir.join(n), b"x").unwrap();
        }
        assert_eq!(stale_references(&output, &keep), [old]);
    }

    #[test]
    fn slopes_of_exact_power_laws() {
        let pairs: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0]
            .iter()
            .map(|&x: &f64| (x, 3.0 * x.powf(-0.5)))
            .collect();
        assert!((log_log_slope(&pairs).unwrap() + 0.5).abs() < 1e-12);
        assert_eq!(log_log_slope(&pairs[..1]), None);
        assert_eq!(log_log_slope(&[(1.0, 1.0), (1.0, 2.0)]), None);
    }

    #[test]
    fn points_pool_the_seeds() {
        let run = |samples, seed, rmse: f64| Run {
            setting: "a".into(),
            sampler: SamplerKind::Random,
            samples,
            seed,
            seconds: 1.0,
            rays: 10,
            rmse,
            rel_rmse: rmse,
            estimated_rmse: (samples > 1).then_some(rmse),
        };
        let runs = [
            run(1, 1, 3.0),
            run(1, 2, 4.0),
            run(2, 1, 1.0),
            run(2, 2, 1.0),
        ];
        let p = points(&runs, "a");
        assert_eq!(p.len(), 2);
        assert!(
            (p[0].rmse - 12.5f64.sqrt()).abs() < 1e-12,
            "root mean square"
        );
        assert_eq!(p[0].estimated_rmse, None);
        assert_eq!(p[1].estimated_rmse, Some(1.0));
        let text = csv(&runs);
        assert_eq!(text.lines().count(), 5);
        assert!(
            text.lines().nth(1).unwrap().ends_with(','),
            "no estimate, empty cell"
        );
    }
}
