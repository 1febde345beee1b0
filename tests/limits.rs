//! Limits of the fuzzy effects: as a spread or a radius shrinks to 0 the image approaches
//! the exact (mirror, point light) image smoothly, with no jump and no NaN.

mod common;
use common::{render_src, rmse};

/// Three diffuse spheres over a glossy floor, lit by one sphere light out of view. The floor
/// mirrors the spheres, so its look depends on the spread; the shadows depend on the radius.
fn scene(spread: f32, radius: f32) -> String {
    format!(
        r#"
[render]
width = 64
height = 48
max_depth = 2
background = [0.3, 0.35, 0.4]
[camera]
eye = [0, 1.2, 5]
look_at = [0, 0.5, 0]
fov = 45
[materials.floor]
color = [0.9, 0.9, 0.9]
diffuse = 0.3
reflect = 0.7
spread = {spread}
[materials.red]
color = [0.9, 0.2, 0.1]
[materials.green]
color = [0.2, 0.8, 0.2]
[[lights]]
center = [2, 4, 2]
radius = {radius}
intensity = 30
[[spheres]]
center = [-1.2, 0.5, 0]
radius = 0.5
material = "red"
[[spheres]]
center = [0.2, 0.6, -0.6]
radius = 0.6
material = "green"
[[spheres]]
center = [1.2, 0.3, 0.8]
radius = 0.3
material = "red"
[[triangles]]
vertices = [[-20, 0, -20], [-20, 0, 20], [20, 0, 20]]
material = "floor"
[[triangles]]
vertices = [[-20, 0, -20], [20, 0, 20], [20, 0, -20]]
material = "floor"
"#
    )
}

/// Distances to the limit image for a falling sequence of parameters, checked to fall
/// steadily: every step closer than the last, and the smallest parameter's image within
/// `1/ratio` of the largest's distance.
fn assert_converges(distances: &[f64], ratio: f64, what: &str) {
    for w in distances.windows(2) {
        assert!(
            w[1] < w[0],
            "{what}: distance rose from {} to {} ({distances:?})",
            w[0],
            w[1]
        );
    }
    let (first, last) = (distances[0], distances[distances.len() - 1]);
    assert!(last * ratio < first, "{what}: {distances:?}");
    assert!(last < 0.01, "{what}: still {last} away from the limit");
}

#[test]
fn spread_to_zero_converges_to_the_mirror_image() {
    // Same seed and passes: only the reflection cone changes, and it shrinks continuously.
    // 32 passes: two halves of 16, each stratified 4 x 4 (at 16 passes, 4 x 2 grids, the
    // distances still fall at every step, but only 18x from first to last).
    let mirror = render_src(&scene(0.0, 0.3), 32, 7);
    let d: Vec<f64> = [0.2f32, 0.05, 0.0125, 0.003]
        .iter()
        .map(|&s| rmse(&render_src(&scene(s, 0.3), 32, 7), &mirror))
        .collect();
    assert_converges(&d, 20.0, "spread");
}

#[test]
fn radius_to_zero_converges_to_the_point_light_image() {
    let point = render_src(&scene(0.05, 0.0), 32, 7);
    // The shadow edge moves by sub-pixel amounts at small radii, so the distance falls like
    // sqrt(radius) (a count of flipped shadow rays) with some noise: steps of 5x keep each
    // step clearly below the last. Over the 625x from first to last radius that law gives
    // 25x; at the last the count is a handful of rays, whose luck moves the distance by a
    // factor of 2 either way (one sample pattern gave 1460x with no ray flipped, the next
    // 16.5x), so 10x is asked.
    let d: Vec<f64> = [0.8f32, 0.16, 0.032, 0.0064, 0.00128]
        .iter()
        .map(|&r| rmse(&render_src(&scene(0.05, r), 32, 7), &point))
        .collect();
    assert_converges(&d, 10.0, "radius");
}
