//! Adaptive sampling against high-sample references: unbiased (the mean of independent
//! adaptive renders converges on the reference as fast as their count says), its error
//! estimate as honest as the uniform one's, and lower error than rendering every pixel
//! for the same number of camera rays where the noise is in part of the image.

mod common;
use common::EDGE_SCENE;
use penumbra::color::Rgb;
use penumbra::metric::luminance_rmse;
use penumbra::render::RenderSession;
use penumbra::scene::Scene;
use std::sync::Mutex;

/// A wide floor lit by a small light, with one sphere: the noise is in the sphere's soft
/// shadow and outline, a small part of an image that is otherwise nearly converged after a
/// few passes.
const SPOT_SCENE: &str = r#"
[render]
width = 48
height = 36
background = [0.3, 0.3, 0.3]
[camera]
eye = [0, 6, 6]
look_at = [0, 0, 0]
fov = 50
[materials.white]
color = [0.8, 0.8, 0.8]
[[lights]]
center = [2, 4, 5]
radius = 1.0
intensity = 60
[[spheres]]
center = [0, 0.7, 0]
radius = 0.7
material = "white"
[[triangles]]
vertices = [[-20, 0, -20], [-20, 0, 20], [20, 0, 20]]
material = "white"
[[triangles]]
vertices = [[-20, 0, -20], [20, 0, 20], [20, 0, -20]]
material = "white"
"#;

/// A light in view above a floor and a sphere: the light's outline, some 50 times as bright
/// as the lit floor, holds most of a uniform render's error in a few dozen pixels.
const LIGHT_SCENE: &str = r#"
[render]
width = 48
height = 36
background = [0.1, 0.1, 0.1]
[camera]
eye = [0, 1.2, 5]
look_at = [0, 0.8, 0]
fov = 40
[materials.grey]
color = [0.6, 0.6, 0.6]
[[lights]]
center = [1.1, 1.9, -0.5]
radius = 0.3
intensity = 20
[[spheres]]
center = [-0.5, 0.5, 0]
radius = 0.5
material = "grey"
[[triangles]]
vertices = [[-30, 0, 10], [30, 0, 10], [0, 0, -50]]
material = "grey"
"#;

fn scene(src: &str, adaptive: bool, passes: u32, seed: u64) -> Scene {
    let mut s = common::scene(src);
    (s.settings.adaptive, s.settings.samples, s.settings.seed) = (adaptive, passes, seed);
    s
}

/// Renders to the target: the image, the film's estimate and the camera rays traced.
fn render(scene: Scene) -> (Vec<Rgb>, f64, u64) {
    let mut session = RenderSession::new(scene).unwrap();
    while !session.is_done() {
        session.run_pass(&|| false).unwrap();
    }
    let film = session.film();
    let camera = session.stats().rays.camera;
    (film.resolve(), film.estimated_rmse().unwrap(), camera)
}

/// 16384 jittered samples of every pixel, a seed no test render uses; made once per scene
/// for all the tests.
fn reference(src: &'static str) -> Vec<Rgb> {
    static REFERENCES: Mutex<Vec<(&str, Vec<Rgb>)>> = Mutex::new(Vec::new());
    let mut refs = REFERENCES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, image)) = refs.iter().find(|(s, _)| *s == src) {
        return image.clone();
    }
    let image = render(scene(src, false, 16384, 1000)).0;
    refs.push((src, image.clone()));
    image
}

#[test]
fn the_mean_of_adaptive_renders_converges_on_the_reference() {
    // Eight independent 64-pass adaptive renders: if each is unbiased, their mean's error
    // is their own over sqrt(8) = 2.83 (0.354), plus the reference's (16384 uniform passes,
    // many times the samples of any one render; measured 0.344, 0.290 and 0.359). A bias of
    // a third of one render's error per pixel would raise the mean's to sqrt(1/8 + 1/9) =
    // 0.49 of it, over the 0.45 asserted.
    for (name, src) in [
        ("edges", EDGE_SCENE),
        ("spot", SPOT_SCENE),
        ("light", LIGHT_SCENE),
    ] {
        let truth = reference(src);
        let renders: Vec<Vec<Rgb>> = (1..=8)
            .map(|seed| render(scene(src, true, 64, seed)).0)
            .collect();
        let single = (renders
            .iter()
            .map(|r| luminance_rmse(r, &truth).powi(2))
            .sum::<f64>()
            / 8.0)
            .sqrt();
        let mean: Vec<Rgb> = (0..truth.len())
            .map(|i| renders.iter().map(|r| r[i]).sum::<Rgb>() / 8.0)
            .collect();
        let ratio = luminance_rmse(&mean, &truth) / single;
        eprintln!("{name}: one render {single:.5}, mean of 8 / one {ratio:.3}");
        assert!(ratio < 0.45, "{name}: mean of 8 over one render {ratio:.3}");
    }
}

#[test]
fn the_estimate_of_an_adaptive_render_is_within_one_and_a_half_of_the_true_error() {
    // Pooled over 8 seeds: the spot scene's error at 32 passes is a few pixels' (the
    // shadow's and the outline's), and one seed's estimate over its error ranged from 0.64
    // to 1.9; pooled over 3 seeds it reached 1.51 by chance, while over 60 it is 1.00.
    for (name, src) in [
        ("edges", EDGE_SCENE),
        ("spot", SPOT_SCENE),
        ("light", LIGHT_SCENE),
    ] {
        let truth = reference(src);
        for passes in [32, 64, 256] {
            let (mut est, mut err) = (0.0, 0.0);
            for seed in 1..=8 {
                let (img, e, _) = render(scene(src, true, passes, seed));
                est += e * e;
                err += luminance_rmse(&img, &truth).powi(2);
            }
            let ratio = (est / err).sqrt();
            eprintln!("{name}, {passes} passes: estimate / truth {ratio:.3}");
            assert!(
                (1.0 / 1.5..=1.5).contains(&ratio),
                "{name}, {passes} passes: estimate / truth {ratio:.3}"
            );
        }
    }
}

#[test]
fn adaptive_sampling_has_less_error_for_the_same_camera_rays() {
    // Uniform: every pixel in every pass. Adaptive: fewer passes, whose first takes 8
    // samples of every pixel, and whose later ones take up to 64 of the noisy pixels (the
    // sphere's outline and shadow, the light's outline) and render the flat ones in a share
    // of them, so that it traces fewer camera rays. Both pooled over 6 seeds, as the
    // light's outline makes the ratio vary (0.30 to 0.39 over groups of 3). Measured:
    // - spot, 96 adaptive passes against 128: 117 camera rays a pixel, error ratio 0.32
    //   (0.61 when no pass took more than one sample of a pixel, then at 256 passes);
    // - light, 32 against 64: 45 camera rays a pixel, error ratio 0.32 (0.34 over 12
    //   seeds; with one sample a pixel a pass at most, 32 passes held 1.51 of the error
    //   of 64 passes of every pixel over those 12).
    for (name, src, (passes, uniform_passes), most) in [
        ("spot", SPOT_SCENE, (96, 128), 0.5),
        ("light", LIGHT_SCENE, (32, 64), 0.5),
    ] {
        let truth = reference(src);
        let (mut uniform, mut adaptive) = (0.0, 0.0);
        for seed in 1..=6 {
            let (img, _, budget) = render(scene(src, false, uniform_passes, seed));
            uniform += luminance_rmse(&img, &truth).powi(2);
            let (img, _, rays) = render(scene(src, true, passes, seed));
            assert!(
                rays <= budget,
                "{name}: adaptive traced {rays} camera rays, uniform {budget}"
            );
            adaptive += luminance_rmse(&img, &truth).powi(2);
        }
        let ratio = (adaptive / uniform).sqrt();
        eprintln!("{name}: adaptive / uniform error at no more camera rays {ratio:.3}");
        assert!(ratio < most, "{name}: adaptive / uniform error {ratio:.3}");
    }
}
