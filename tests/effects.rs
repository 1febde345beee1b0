//! The fuzzy effects beyond area lights and glossy reflection, each checked against what
//! optics predicts: depth of field, motion blur, translucency, textures, meshes.

mod common;
use common::render_src;
use penumbra::color::{luminance, Rgb};

const W: usize = 200;

/// A white background with a black half-plane x < `edge_x` at depth `depth` in front of a
/// camera at the origin looking down -z (vertical fov 30 degrees, 200 x 100 pixels).
fn edge_scene(depth: f32, edge_x: f32, camera: &str) -> String {
    format!(
        r#"
[render]
width = 200
height = 100
background = [1, 1, 1]
[camera]
eye = [0, 0, 0]
look_at = [0, 0, -1]
fov = 30
{camera}
[materials.black]
color = [0, 0, 0]
[[triangles]]
vertices = [[-1000, -1000, -{depth}], [{edge_x}, -1000, -{depth}], [{edge_x}, 1000, -{depth}]]
material = "black"
[[triangles]]
vertices = [[-1000, -1000, -{depth}], [{edge_x}, 1000, -{depth}], [-1000, 1000, -{depth}]]
material = "black"
"#
    )
}

/// Luminance along x, averaged over rows `rows`.
fn profile(img: &[Rgb], rows: std::ops::Range<usize>) -> Vec<f64> {
    let n = rows.len() as f64;
    (0..W)
        .map(|x| {
            rows.clone()
                .map(|y| luminance(img[y * W + x]) as f64)
                .sum::<f64>()
                / n
        })
        .collect()
}

/// The x (in pixels, fractional) where a rising profile first crosses `level`.
fn crossing(p: &[f64], level: f64) -> f64 {
    let i = p
        .iter()
        .position(|&v| v >= level)
        .expect("the profile reaches the level");
    let (a, b) = (p[i - 1], p[i]);
    (i - 1) as f64 + (level - a) / (b - a) + 0.5
}

#[test]
fn depth_of_field_keeps_the_focus_plane_sharp_and_blurs_to_the_circle_of_confusion() {
    let (f, a) = (5.0f32, 0.5f32);
    let camera = format!("aperture = {a}\nfocus_distance = {f}");
    // On the focus plane: the 10%-90% edge width is the pixel box filter's, under 1 pixel.
    let sharp = profile(&render_src(&edge_scene(f, 0.0, &camera), 256, 1), 20..80);
    let width = crossing(&sharp, 0.9) - crossing(&sharp, 0.1);
    assert!(width < 1.0, "edge on the focus plane spans {width} px");
    // Far behind it the edge is convolved with the circle of confusion: diameter
    // c = 2a |d - f| / d on the focus plane, 100 px per 2 f tan(15 deg) there. A uniform disk
    // of diameter c spreads a step's 10%-90% over 0.687 c: the disk's area left of a chord at
    // u radii from the centre is (asin u + u sqrt(1 - u^2) + pi/2) / pi, which is 0.9 at
    // u = 0.6870.
    let d = 20.0f32;
    let c_px = (2.0 * a * (d - f) / d) / (2.0 * f * 15f32.to_radians().tan()) * 100.0;
    let blurred = profile(&render_src(&edge_scene(d, 0.0, &camera), 256, 1), 20..80);
    let width = crossing(&blurred, 0.9) - crossing(&blurred, 0.1);
    let expected = 0.6870 * c_px as f64;
    assert!(
        (width / expected - 1.0).abs() < 0.1,
        "blurred edge {width} px, thin lens predicts {expected} px"
    );
    // A pinhole keeps even the far edge sharp.
    let pinhole = profile(&render_src(&edge_scene(d, 0.0, ""), 64, 1), 20..80);
    assert!(crossing(&pinhole, 0.9) - crossing(&pinhole, 0.1) < 1.0);
}

fn moving_sphere(shutter: &str, velocity: f32) -> String {
    format!(
        r#"
[render]
width = 200
height = 100
background = [1, 1, 1]
[camera]
eye = [0, 0, 10]
look_at = [0, 0, 0]
fov = 20
{shutter}
[materials.black]
color = [0, 0, 0]
[[spheres]]
center = [-0.5, 0, 0]
radius = 0.2
material = "black"
velocity = [{velocity}, 0, 0]
"#
    )
}

#[test]
fn motion_blur_streak_matches_velocity_times_shutter() {
    // Along a row through the sphere, coverage is overlap([x - h, x + h], [c0, c1]) / L: a
    // plateau with ramps centred on the start and end positions c0 and c1 of the centre, so
    // the half-plateau crossings are L = v T apart whatever the chord h of the row.
    let img = render_src(&moving_sphere("shutter = [0, 1]", 1.0), 512, 3);
    let px_per_unit = 100.0 / (2.0 * 10.0 * 10f64.to_radians().tan());
    let mut lengths = Vec::new();
    for y in 48..53 {
        let cover: Vec<f64> = (0..W)
            .map(|x| 1.0 - luminance(img[y * W + x]) as f64)
            .collect();
        let plateau = cover[W / 2 - 8..W / 2 + 8].iter().sum::<f64>() / 16.0;
        let left = crossing(&cover, plateau / 2.0);
        let reversed: Vec<f64> = cover.iter().rev().copied().collect();
        let right = W as f64 - crossing(&reversed, plateau / 2.0);
        lengths.push(right - left);
    }
    let measured = lengths.iter().sum::<f64>() / lengths.len() as f64;
    let expected = 1.0 * px_per_unit;
    assert!(
        (measured - expected).abs() < 1.0,
        "streak {measured} px, v T predicts {expected} px"
    );
}

#[test]
fn static_scenes_take_no_time_sample() {
    // Bit-identical with no shutter, a zero-length one, and an open one over a scene in
    // which nothing moves.
    let base = moving_sphere("", 0.0);
    let reference = render_src(&base, 8, 5);
    for shutter in [
        "shutter = [0, 0]",
        "shutter = [0.3, 0.3]",
        "shutter = [0, 1]",
    ] {
        let img = render_src(&moving_sphere(shutter, 0.0), 8, 5);
        assert!(img == reference, "{shutter} changed a static image");
    }
    // And a moving sphere under a closed shutter is sharp at its start position.
    assert!(render_src(&moving_sphere("shutter = [0, 0]", 1.0), 8, 5) == reference);
}

#[test]
fn glass_in_a_white_furnace_never_outshines_the_background() {
    // Uniform radiance 1 everywhere, no lights: a lossless dielectric can only redirect it,
    // so every pixel stays at or below 1, and the sphere does not go dark either.
    for (spread, ior) in [(0.0, 1.5), (0.1, 1.5), (0.0, 2.4), (0.3, 1.1)] {
        let src = format!(
            "[render]\nwidth = 48\nheight = 48\nmax_depth = 12\nbackground = [1, 1, 1]\n\
             [camera]\neye = [0, 0, 4]\nlook_at = [0, 0, 0]\nfov = 35\n\
             [materials.glass]\ncolor = [1, 1, 1]\ntransmit = 1\nior = {ior}\nspread = {spread}\n\
             [[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"glass\"\n"
        );
        let img = render_src(&src, 32, 2);
        let max = img.iter().flat_map(|c| c.to_array()).fold(0.0f32, f32::max);
        assert!(max <= 1.0 + 1e-5, "ior {ior}, spread {spread}: {max} > 1");
        let centre = img[24 * 48 + 24].x;
        assert!(
            centre > 0.5,
            "ior {ior}: the sphere's centre went dark ({centre})"
        );
    }
}

#[test]
fn texture_orientation_follows_uv_from_the_bottom_left() {
    // The checker's red tile is the image's top-left: on a quad with uv (0, 0) at its
    // bottom-left it must show top-left, and the yellow one bottom-right.
    let src = r#"
[render]
width = 64
height = 64
ambient = [1, 1, 1]
[camera]
eye = [0, 0, 2]
look_at = [0, 0, 0]
fov = 53.13
[materials.tex]
texture = "../assets/checker.ppm"
[[triangles]]
vertices = [[-1, -1, 0], [1, -1, 0], [1, 1, 0]]
uvs = [[0, 0], [1, 0], [1, 1]]
material = "tex"
[[triangles]]
vertices = [[-1, -1, 0], [1, 1, 0], [-1, 1, 0]]
uvs = [[0, 0], [1, 1], [0, 1]]
material = "tex"
"#;
    let mut s = penumbra::scene::parse(src, std::path::Path::new("scenes/test.toml")).unwrap();
    s.settings.samples = 4;
    let img = common::render(s);
    let at = |x: usize, y: usize| img[y * 64 + x];
    let red = at(3, 3);
    assert!(red.x > 0.4 && red.y < 0.1 && red.z < 0.1, "top-left {red}");
    let yellow = at(60, 60);
    assert!(
        yellow.x > 0.6 && yellow.y > 0.4 && yellow.z < 0.1,
        "bottom-right {yellow}"
    );
}

#[test]
fn meshes_load_transformed_and_skip_degenerate_faces() {
    let s = penumbra::scene::load(std::path::Path::new("scenes/mesh.toml")).unwrap();
    let tris = s
        .primitives
        .iter()
        .filter(|p| !matches!(p.shape, penumbra::geometry::Shape::Sphere(..)))
        .count();
    assert_eq!(tris, 3 * 320 + 2, "three icospheres and the floor");
    assert!(s.has_motion());
    // A mesh with a zero-area face loads, counting the face it skipped.
    let scratch = common::fresh_dir("effects", "mesh");
    let dir: &std::path::Path = &scratch;
    std::fs::write(
        dir.join("flat.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n",
    )
    .unwrap();
    let src = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n[materials.m]\n[[meshes]]\nfile = \"flat.obj\"\nmaterial = \"m\"\n";
    let s = penumbra::scene::parse(src, &dir.join("s.toml")).unwrap();
    assert_eq!(s.primitives.len(), 1);
    assert_eq!(
        s.warnings,
        vec!["skipped 1 triangle(s) of zero area".to_string()]
    );
}

#[test]
fn a_sixteen_bit_ppm_texture_renders_its_exact_value() {
    // A 1 x 1 texture of 16-bit samples 0x1234, 0x8000, 0xFFFF (big-endian) under ambient 1
    // on a fully diffuse quad: every pixel is the decoded texel. Read little-endian, red
    // would come out 0.034 instead of 0.0061.
    let scratch = common::fresh_dir("effects", "ppm16");
    let dir: &std::path::Path = &scratch;
    let mut bytes = b"P6\n1 1\n65535\n".to_vec();
    bytes.extend_from_slice(&[0x12, 0x34, 0x80, 0x00, 0xFF, 0xFF]);
    std::fs::write(dir.join("t.ppm"), bytes).unwrap();
    let src = "[render]\nwidth = 8\nheight = 8\nambient = [1, 1, 1]\n[camera]\neye = [0, 0, 2]\nlook_at = [0, 0, 0]\n\
               [materials.t]\ntexture = \"t.ppm\"\n\
               [[triangles]]\nvertices = [[-9, -9, 0], [9, -9, 0], [0, 9, 0]]\nuvs = [[0, 0], [1, 0], [0.5, 1]]\nmaterial = \"t\"\n";
    let mut s = penumbra::scene::parse(src, &dir.join("s.toml")).unwrap();
    s.settings.samples = 2;
    let img = common::render(s);
    let want =
        [0x1234u32, 0x8000, 0xFFFF].map(|v| penumbra::color::srgb_decode(v as f32 / 65535.0));
    for p in &img {
        assert_eq!(p.to_array(), want);
    }
    assert!((want[0] - 0.00611).abs() < 1e-4);
}

#[test]
fn isolating_an_effect_the_scene_lacks_freezes_all_noise() {
    // The edge scene has no lens: isolating the lens freezes the pixel and light samples
    // too, so every pass repeats the last and the error estimate is exactly 0; isolating
    // the light leaves the penumbra's noise, so the estimate is not.
    let estimate = |effect| {
        let mut scene = common::scene(common::EDGE_SCENE);
        scene.settings.samples = 8;
        scene.settings.isolate = Some(effect);
        let mut s = penumbra::render::RenderSession::new(scene).unwrap();
        while !s.is_done() {
            s.run_pass(&|| false).unwrap();
        }
        s.estimated_rmse().unwrap()
    };
    assert_eq!(estimate(penumbra::sampling::Effect::Lens), 0.0);
    assert!(estimate(penumbra::sampling::Effect::Light) > 1e-3);
}
