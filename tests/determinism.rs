//! Reproducibility: the image depends on (seed, pixel, pass, dimension) only, never on the
//! number of threads or their scheduling.

use penumbra::render::RenderSession;

fn render_with_threads(threads: usize, seed: u64) -> Vec<u32> {
    render_passes(threads, seed, (6, false, true))
}

/// The demo at 80 x 60 after `passes`, adaptively or not, in halves that estimate the
/// error or in one whole pattern, on `threads` threads, as bits.
fn render_passes(
    threads: usize,
    seed: u64,
    (passes, adaptive, estimate): (u32, bool, bool),
) -> Vec<u32> {
    let mut scene = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    scene.settings.width = 80;
    scene.settings.height = 60;
    scene.settings.samples = passes;
    scene.settings.seed = seed;
    scene.settings.adaptive = adaptive;
    scene.settings.error_estimate = estimate;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut session = RenderSession::new(scene).unwrap();
    pool.install(|| {
        while !session.is_done() {
            session.run_pass(&|| false).unwrap();
        }
    });
    session
        .film()
        .resolve()
        .iter()
        .flat_map(|c| c.to_array())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn one_and_two_threads_give_bit_identical_images() {
    let one = render_with_threads(1, 3);
    assert_eq!(one, render_with_threads(2, 3));
    assert_eq!(one, render_with_threads(2, 3), "and again");
    assert_ne!(one, render_with_threads(2, 4), "the seed matters");
}

#[test]
fn adaptive_sampling_gives_the_same_image_on_any_thread_count() {
    // 16 passes: 8 of warm-up, then 8 that skip pixels by a plan made from the film. The
    // 4800 pixels make two chunks of the plan's parallel sweeps.
    let one = render_passes(1, 3, (16, true, true));
    assert_eq!(one, render_passes(2, 3, (16, true, true)));
    assert_eq!(one, render_passes(3, 3, (16, true, true)));
    assert_ne!(
        one,
        render_passes(2, 3, (16, false, true)),
        "the skipping shows"
    );
}

#[test]
fn one_whole_pattern_gives_the_same_image_on_any_thread_count() {
    let one = render_passes(1, 3, (8, false, false));
    assert_eq!(one, render_passes(2, 3, (8, false, false)));
    assert_eq!(one, render_passes(3, 3, (8, false, false)));
    assert_ne!(
        one,
        render_passes(2, 3, (8, false, true)),
        "another pattern"
    );
}

#[test]
fn a_cancelled_pass_leaves_the_film_untouched() {
    let scene = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    let mut session = RenderSession::new(scene).unwrap();
    assert!(session.run_pass(&|| true).is_none());
    assert_eq!(session.film().passes(), 0);
    assert!(session
        .film()
        .resolve()
        .iter()
        .all(|c| *c == penumbra::color::Rgb::ZERO));
}
