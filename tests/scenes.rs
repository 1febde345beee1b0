//! Every bundled scene parses and renders (small) without a NaN or a warning.

mod common;

#[test]
fn every_bundled_scene_renders() {
    let mut count = 0;
    let bundled = ["scenes", "scenes/stability"].map(|d| std::fs::read_dir(d).unwrap());
    for entry in bundled.into_iter().flatten() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let mut scene = penumbra::scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            scene.warnings.is_empty(),
            "{}: {:?}",
            path.display(),
            scene.warnings
        );
        scene.settings.width = 32;
        scene.settings.height = 24;
        scene.settings.samples = 2;
        let img = common::render(scene);
        let mean: f32 = img.iter().map(|c| c.x + c.y + c.z).sum::<f32>() / img.len() as f32;
        assert!(mean > 0.01, "{}: the image is black", path.display());
        count += 1;
    }
    assert!(
        count >= 14,
        "8 scenes and the 6 of the stability suite: {count}"
    );
}

#[test]
fn demo_matches_the_brief() {
    // The demo recreates the paper's sample image: spheres on a floor, one area light, 9 spp.
    let s = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    assert_eq!(s.settings.samples, 9);
    assert_eq!(s.lights.len(), 1);
    assert!(s.lights[0].radius > 0.0);
}
