//! The film's error estimate against the true error, for every sampler: half the RMS
//! difference of the even and odd passes must track the RMSE against a high-sample
//! reference, on a scene of edges and penumbrae and on a smooth one. Stratified samplers
//! would make the two halves correlated if they shared one pattern; the estimate holds
//! because each half follows its own.

mod common;
use penumbra::color::Rgb;
use penumbra::metric::luminance_rmse;
use penumbra::render::RenderSession;
use penumbra::sampling::SamplerKind;

/// Only floor in view, lit by a large light out of view: radiance varies smoothly across
/// the image and within every pixel, with no edge anywhere.
const SMOOTH: &str = r#"
[render]
width = 40
height = 30
[camera]
eye = [0, 3, 3]
look_at = [0, 0, 0]
fov = 30
[materials.white]
color = [0.8, 0.8, 0.8]
[[lights]]
center = [1, 2, -1]
radius = 1.2
intensity = 20
[[triangles]]
vertices = [[-20, 0, -20], [-20, 0, 20], [20, 0, 20]]
material = "white"
[[triangles]]
vertices = [[-20, 0, -20], [20, 0, 20], [20, 0, -20]]
material = "white"
"#;

/// The resolved image and the film's estimate after `samples` passes.
fn render(src: &str, sampler: SamplerKind, samples: u32, seed: u64) -> (Vec<Rgb>, f64) {
    let mut s = common::scene(src);
    (s.settings.sampler, s.settings.samples, s.settings.seed) = (sampler, samples, seed);
    let mut session = RenderSession::new(s).unwrap();
    while !session.is_done() {
        session.run_pass(&|| false).unwrap();
    }
    let film = session.film();
    (film.resolve(), film.estimated_rmse().unwrap())
}

/// Estimated over true RMSE at each count, both pooled (root mean square) over 3 seeds.
fn ratios(src: &str, reference: &[Rgb], sampler: SamplerKind, counts: &[u32]) -> Vec<f64> {
    counts
        .iter()
        .map(|&n| {
            let (mut est, mut truth) = (0.0, 0.0);
            for seed in 1..=3 {
                let (img, e) = render(src, sampler, n, seed);
                est += e * e;
                truth += luminance_rmse(&img, reference).powi(2);
            }
            (est / truth).sqrt()
        })
        .collect()
}

#[test]
fn the_estimate_is_within_one_and_a_half_of_the_true_error_for_every_sampler() {
    let counts = [8, 16, 64, 256];
    let mut wrong = Vec::new();
    for (name, src) in [("edges", common::EDGE_SCENE), ("smooth", SMOOTH)] {
        // 16384 jittered samples: its own error is under a tenth of the 256-sample one's.
        let (reference, _) = render(src, SamplerKind::Jittered, 16384, 1000);
        for (kind, sampler) in SamplerKind::ALL {
            let r = ratios(src, &reference, kind, &counts);
            eprintln!("{name} {sampler}: {r:.2?}");
            for (n, ratio) in counts.iter().zip(&r) {
                if !(1.0 / 1.5..=1.5).contains(ratio) {
                    wrong.push(format!("{name}, {sampler}, {n} samples: {ratio:.2}"));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "estimate / truth outside [1/1.5, 1.5]: {wrong:?}"
    );
}
