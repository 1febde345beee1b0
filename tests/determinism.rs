//! Reproducibility: the image depends on (seed, pixel, pass, dimension) only, never on the
//! number of threads or their scheduling.

use penumbra::render::RenderSession;

fn render_with_threads(threads: usize, seed: u64) -> Vec<u32> {
    let mut scene = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    scene.settings.width = 80;
    scene.settings.height = 60;
    scene.settings.samples = 6;
    scene.settings.seed = seed;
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
