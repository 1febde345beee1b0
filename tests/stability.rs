//! Where methods fail: lobes below the surface, grazing rays, zero spreads and radii,
//! degenerate input. Each test states what a broken renderer would show.

mod common;
use common::{render_src, scene};

/// A glossy floor seen at a grazing angle under a uniform white sky, no lights.
fn furnace(spread: f32, eye_height: f32) -> String {
    format!(
        r#"
[render]
width = 24
height = 16
background = [1, 1, 1]
max_depth = 3
[camera]
eye = [0, {eye_height}, 8]
look_at = [0, 0, 0]
fov = 30
[materials.metal]
color = [1, 1, 1]
reflect = 1.0
spread = {spread}
[[triangles]]
vertices = [[-50, 0, -50], [-50, 0, 50], [50, 0, 50]]
material = "metal"
[[triangles]]
vertices = [[-50, 0, -50], [50, 0, 50], [50, 0, -50]]
material = "metal"
"#
    )
}

#[test]
fn lobes_below_the_surface_neither_leak_nor_add_energy() {
    // A white reflector under a white sky can at most return the sky (1.0). Directions of
    // the cone below the surface carry weight 0, so at grazing angles it returns less.
    for spread in [0.0f32, 0.3, std::f32::consts::FRAC_PI_2] {
        let img = render_src(&furnace(spread, 0.05), 64, 2);
        let max = img.iter().flat_map(|c| c.to_array()).fold(0.0f32, f32::max);
        assert!(
            max <= 1.0 + 1e-6,
            "spread {spread}: {max} > 1 creates energy"
        );
        if spread > 0.0 {
            let floor_mean: f32 =
                img[img.len() / 2..].iter().map(|c| c.x).sum::<f32>() / (img.len() / 2) as f32;
            assert!(
                floor_mean < 0.99,
                "spread {spread}: grazing lobe lost nothing ({floor_mean})"
            );
        }
    }
}

#[test]
fn light_below_a_glossy_floor_does_not_leak_through() {
    // A light under an opaque floor: every direction that dips below the surface must be
    // dropped, not traced through to the light, so the floor seen from above stays black.
    let src = furnace(std::f32::consts::FRAC_PI_2, 0.3)
        .replace("background = [1, 1, 1]", "background = [0, 0, 0]")
        + "[[lights]]\ncenter = [0, -0.5, 0]\nradius = 0.4\nintensity = 1000\n";
    let img = render_src(&src, 16, 3);
    assert!(
        img.iter().all(|c| *c == penumbra::color::Rgb::ZERO),
        "light leaked through the floor"
    );
}

#[test]
fn spheres_do_not_shadow_themselves_at_any_scale() {
    // A diffuse sphere lit head-on by a point light behind the camera: every pixel on the
    // sphere faces the light, so none may be black (acne would leave black speckles).
    for (scale, offset) in [(1e-3f32, 0.0f32), (1.0, 0.0), (1.0, 1e5), (1e3, 1e8)] {
        let p = |x: f32| x * scale + offset;
        let src = format!(
            "[render]\nwidth = 32\nheight = 32\n[camera]\neye = [{o}, {o}, {ez}]\nlook_at = [{o}, {o}, {o}]\nfov = 20\n\
             [materials.white]\n[[lights]]\ncenter = [{o}, {o}, {lz}]\nintensity = {i}\n\
             [[spheres]]\ncenter = [{o}, {o}, {o}]\nradius = {r}\nmaterial = \"white\"\n",
            o = offset,
            ez = p(5.0),
            lz = p(6.0),
            i = 36.0 * scale * scale,
            r = scale,
        );
        let img = render_src(&src, 4, 1);
        // The central 8x8 pixels all see the sphere's front.
        for y in 12..20 {
            for x in 12..20 {
                assert!(
                    img[y * 32 + x].x > 0.1,
                    "scale {scale} offset {offset}: acne at ({x}, {y})"
                );
            }
        }
    }
}

#[test]
fn zero_and_extreme_parameters_render_without_nan() {
    let base = furnace(0.0, 1.0);
    for src in [
        base.replace("fov = 30", "fov = 179.9"),
        base.replace("fov = 30", "fov = 0.0001"),
        base.replace("max_depth = 3", "max_depth = 0"),
        base.replace("max_depth = 3", "max_depth = 64"),
        base.replace("eye = [0, 1, 8]", "eye = [0, 0, 8]"),
        base + "[[lights]]\ncenter = [0, 1e-7, 0]\nradius = 0\nintensity = 1\n[[spheres]]\ncenter = [0, 0.5, 0]\nradius = 1e-30\nmaterial = \"metal\"\n",
    ] {
        // common::render asserts that no sample came out NaN or infinite.
        let mut s = scene(&src);
        s.settings.samples = 4;
        common::render(s);
    }
}

/// Rays of one 1-sample pass of the demo at `depth`.
fn demo_rays(depth: u32) -> u64 {
    let mut s = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
    s.settings.width = 64;
    s.settings.height = 48;
    s.settings.samples = 1;
    s.settings.max_depth = depth;
    let mut session = penumbra::render::RenderSession::new(s).unwrap();
    session.run_pass(&|| false).unwrap().rays.total()
}

#[test]
fn glass_rays_grow_linearly_with_depth() {
    // Splitting at every glass hit traced 2^depth rays: 20.9 M at depth 64 against 17.7 k
    // at depth 8. One branch below the first hit bounds the growth by the depth ratio.
    let (d8, d64) = (demo_rays(8), demo_rays(64));
    assert!(d64 <= 8 * d8, "depth 8: {d8} rays, depth 64: {d64}");
    assert!(d8 > 64 * 48, "camera rays at least: {d8}");
}

/// A glass sphere (ior 1.5, transmission colour `c`, mirror-sharp) filling a narrow view
/// in a furnace of radiance 1. At normal incidence Fresnel reflects R = 0.04 on the way in
/// and at every inner hit (a sphere's inner angle equals the refracted one), so
/// L = R + c^2 (1 - R)^2 sum_k R^k = R + c^2 (1 - R).
fn glass_furnace(c: f32) -> String {
    format!(
        "[render]\nwidth = 8\nheight = 8\nbackground = [1, 1, 1]\nmax_depth = 64\n\
         [camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = 2\n\
         [materials.glass]\ncolor = [{c}, {c}, {c}]\ntransmit = 1\nior = 1.5\n\
         [[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"glass\"\n"
    )
}

#[test]
fn choosing_one_glass_branch_keeps_the_expected_radiance() {
    let r = 0.04f64;
    for (c, samples, tolerance) in [(1.0f32, 16, 1e-5), (0.5, 1024, 0.01)] {
        let img = render_src(&glass_furnace(c), samples, 9);
        let mean = img.iter().map(|p| p.x as f64).sum::<f64>() / img.len() as f64;
        let want = r + (c as f64).powi(2) * (1.0 - r);
        // White glass conserves energy on every path: each sample is 1, whatever branch.
        // Grey glass: 65 536 samples of a two-valued branch weight, standard error ~0.001.
        assert!(
            (mean - want).abs() < tolerance,
            "c = {c}: mean {mean}, expected {want}"
        );
    }
}

#[test]
fn more_reflection_rays_at_the_first_hit_keep_the_expected_radiance() {
    // 4 reflection and 4 transmission rays asked at the camera ray's hit, one branch below
    // it: still R + c^2 (1 - R). Clear glass traces one ray of each at the hit, as its 4
    // would be one ray 4 times; those 2 are all the branching there is.
    let r = 0.04f64;
    for (c, samples, tolerance) in [(1.0f32, 16, 1e-5), (0.5, 256, 0.01)] {
        let src = glass_furnace(c).replace("[render]\n", "[render]\nreflection_rays = 4\n");
        let mut s = common::scene(&src);
        (s.settings.samples, s.settings.seed) = (samples, 9);
        let mut session = penumbra::render::RenderSession::new(s).unwrap();
        while !session.is_done() {
            session.run_pass(&|| false).unwrap();
        }
        let img = session.film().resolve();
        let mean = img.iter().map(|p| p.x as f64).sum::<f64>() / img.len() as f64;
        let want = r + (c as f64).powi(2) * (1.0 - r);
        assert!(
            (mean - want).abs() < tolerance,
            "c = {c}: mean {mean}, expected {want}"
        );
        let rays = session.stats().rays;
        let per_camera = (rays.reflection + rays.transmission) as f64 / rays.camera as f64;
        assert!(
            (2.0..2.0 + 64.0).contains(&per_camera),
            "2 at the first hit, at most one a bounce below: {per_camera}"
        );
    }
}

#[test]
fn a_camera_looking_straight_down_sees_the_floor() {
    // With the default up, the view basis used to degenerate to NaN: every ray missed.
    let src = "[render]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 5, 0]\nlook_at = [0, 0, 0]\n\
               [materials.white]\n[[lights]]\ncenter = [0, 4, 0]\nintensity = 16\n\
               [[triangles]]\nvertices = [[-10, 0, -10], [-10, 0, 10], [10, 0, 10]]\nmaterial = \"white\"\n\
               [[triangles]]\nvertices = [[-10, 0, -10], [10, 0, 10], [10, 0, -10]]\nmaterial = \"white\"\n";
    let img = render_src(src, 1, 0);
    assert!(img.iter().all(|p| p.x > 0.1), "{:?}", img[0]);
}

/// The brightest channel of `scenes/stability/NAME` rendered at 48 x 32, 16 samples.
fn brightest(name: &str) -> f32 {
    let path = std::path::Path::new("scenes/stability").join(name);
    let mut s = penumbra::scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    (s.settings.width, s.settings.height, s.settings.samples) = (48, 32, 16);
    let img = common::render(s);
    img.iter().map(|c| c.max_element()).fold(0.0, f32::max)
}

#[test]
fn nothing_in_a_white_furnace_outshines_the_sky() {
    // A glossy floor with a light under it (tracing the cone below the surface showed the
    // floor 22x brighter than the sky), and a camera inside nested glass (no absorption, no
    // emission): radiance 1 at most, to rounding.
    for name in ["horizon.toml", "inside_glass.toml"] {
        let max = brightest(name);
        assert!(max <= 1.0 + 1e-5, "{name}: {max}");
    }
}
