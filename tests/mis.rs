//! Glossy highlights by multiple importance sampling (`glossy_lights = "mis"`): the same
//! image in expectation as reflection rays alone, with far less noise from a small light.

mod common;
use penumbra::color::Rgb;
use penumbra::integrator::GlossyLights;
use penumbra::metric::luminance_rmse;
use penumbra::render::RenderSession;

/// A glossy floor (spread 0.15 rad) that mirrors a small, bright light out of view: reflection rays
/// alone find the light's highlight only by chance.
const GLOSSY_FLOOR: &str = r#"
[render]
width = 32
height = 24
max_depth = 2
background = [0.05, 0.05, 0.06]
[camera]
eye = [0, 1, 4]
look_at = [0, 0, 0]
fov = 50
[materials.floor]
color = [0.9, 0.9, 0.9]
diffuse = 0.2
reflect = 0.7
spread = 0.15
[[lights]]
center = [0, 3, -3]
radius = 0.08
intensity = 4
[[triangles]]
vertices = [[-10, 0, -10], [-10, 0, 10], [10, 0, 10]]
material = "floor"
[[triangles]]
vertices = [[-10, 0, -10], [10, 0, 10], [10, 0, -10]]
material = "floor"
"#;

/// The image and the rays traced, at `samples` with `method`.
fn render(method: GlossyLights, samples: u32, seed: u64) -> (Vec<Rgb>, u64) {
    let mut s = common::scene(GLOSSY_FLOOR);
    (
        s.settings.glossy_lights,
        s.settings.samples,
        s.settings.seed,
    ) = (method, samples, seed);
    let mut session = RenderSession::new(s).unwrap();
    while !session.is_done() {
        session.run_pass(&|| false).unwrap();
    }
    assert_eq!(session.stats().rays.invalid, 0);
    (session.film().resolve(), session.stats().rays.total())
}

fn mean(img: &[Rgb]) -> f64 {
    img.iter()
        .map(|c| (c.x + c.y + c.z) as f64 / 3.0)
        .sum::<f64>()
        / img.len() as f64
}

#[test]
fn mis_keeps_the_image_and_lowers_the_error_at_equal_rays() {
    // The reference: MIS at many samples (it converges fastest; its agreement with the
    // reflection-only image below is the unbiasedness check).
    let (reference, _) = render(GlossyLights::Mis, 8192, 100);
    let (reflection, _) = render(GlossyLights::Reflection, 8192, 101);
    // Reflection rays alone leave the image's mean up to 1.5% apart between seeds at 8192
    // samples (measured 0.0798 to 0.0811 over 5 seeds; MIS 0.0809 for each): 2% holds that,
    // and counting the highlight twice (weights that do not sum to 1) is 20% off.
    let bias = mean(&reflection) / mean(&reference) - 1.0;
    eprintln!(
        "means: reflection alone {:.5}, MIS {:.5}",
        mean(&reflection),
        mean(&reference)
    );
    assert!(bias.abs() < 0.02, "bias {bias:.4}");
    // At 64 samples: error squared times rays (the cost, as time is) is lower with MIS.
    // Measured: RMSE 0.0057 against 0.32 in the same rays (the floor's diffuse part traces
    // the shadow ray anyway; the glossy lobe's light sample shares it).
    let efficiency = |method| {
        let (mut err, mut rays) = (0.0, 0);
        for seed in 1..=3 {
            let (img, r) = render(method, 64, seed);
            err += luminance_rmse(&img, &reference).powi(2) / 3.0;
            rays += r / 3;
        }
        (err * rays as f64, err.sqrt(), rays)
    };
    let (mis, mis_rmse, mis_rays) = efficiency(GlossyLights::Mis);
    let (alone, alone_rmse, alone_rays) = efficiency(GlossyLights::Reflection);
    eprintln!(
        "at 64 samples: MIS RMSE {mis_rmse:.4} in {mis_rays} rays, reflection alone \
         {alone_rmse:.4} in {alone_rays}"
    );
    assert!(
        mis < 0.1 * alone,
        "error^2 x rays: MIS {mis:.3e}, alone {alone:.3e}"
    );
}
