//! Renders checked against closed-form radiometry.

mod common;
use common::render_src;
use std::f64::consts::PI;

/// A grey Lambertian floor under a sphere light at height `2 * scale` straight above the
/// point the single pixel sees, everything shifted by `offset`. The camera looks from the
/// side with a 0.05 degree field of view, so the pixel covers about `3e-3 * scale` of floor
/// and the radiance across it varies by under 1e-5. The intensity grows with `scale^2`, so the
/// expected radiance is `albedo * I / (pi d^2) = 0.5 * 10 / (4 pi) = 0.3979` at every scale.
fn plane_under_light(radius: f32, scale: f32, offset: [f32; 3]) -> String {
    let [ox, oy, oz] = offset;
    let s = scale;
    format!(
        r#"
[render]
width = 1
height = 1
[camera]
eye = [{ex}, {ey}, {oz}]
look_at = [{ox}, {oy}, {oz}]
fov = 0.05
[materials.grey]
color = [0.5, 0.5, 0.5]
[[lights]]
center = [{ox}, {ly}, {oz}]
radius = {r}
intensity = {i}
[[triangles]]
vertices = [[{a}, {oy}, {b}], [{a}, {oy}, {c}], [{d}, {oy}, {c}]]
material = "grey"
[[triangles]]
vertices = [[{a}, {oy}, {b}], [{d}, {oy}, {c}], [{d}, {oy}, {b}]]
material = "grey"
"#,
        ex = ox + 3.0 * s,
        ey = oy + 1.0 * s,
        ly = oy + 2.0 * s,
        r = radius * s,
        i = 10.0 * s * s,
        a = ox - 10.0 * s,
        d = ox + 10.0 * s,
        b = oz - 10.0 * s,
        c = oz + 10.0 * s,
    )
}

const EXPECTED: f64 = 0.5 * 10.0 / (PI * 4.0);

#[test]
fn lambertian_plane_under_sphere_light_matches_albedo_intensity_over_pi_d2() {
    // Every radius below d = 2 gives the same radiance; 4096 jittered light samples leave
    // well under 1% noise. A light of radius 4 holds the floor point (and the eye): every
    // direction sees its radiance L = I / (pi r^2), so the floor shows albedo * L, where
    // the cone construction of the light's samples has no cone (and gave black before).
    let inside = 0.5 * 10.0 / (PI * 16.0);
    for (radius, expected) in [
        (0.0f32, EXPECTED),
        (0.05, EXPECTED),
        (1.5, EXPECTED),
        (4.0, inside),
    ] {
        let img = render_src(&plane_under_light(radius, 1.0, [0.0; 3]), 4096, 1);
        let got = img[0].x as f64;
        assert!(
            (got / expected - 1.0).abs() < 0.01,
            "radius {radius}: {got} vs {expected}"
        );
    }
}

#[test]
fn far_from_the_origin_the_floor_shows_no_acne() {
    // The same configuration far out, scaled so that f32 can still place the shading point
    // (its ulp is 1e-7 of the offset): a floor that shadowed itself through rounding would
    // come out black or darker than the analytic value. Point light: only the pixel position
    // is sampled, so 16 passes suffice.
    for (scale, offset) in [
        (1.0f32, [1e5f32, 2e4, -1e5]),
        (1e2, [1e7, -4e6, 8e6]),
        (1e3, [-3e8, 1e8, 3e8]),
    ] {
        let img = render_src(&plane_under_light(0.0, scale, offset), 16, 1);
        let got = img[0].x as f64;
        assert!(
            (got / EXPECTED - 1.0).abs() < 0.01,
            "offset {offset:?}: {got} vs {EXPECTED}"
        );
    }
    // And tiny: the whole configuration a thousandth of a unit across, near the origin.
    let img = render_src(&plane_under_light(0.0, 1e-3, [1e-3, 0.0, 0.0]), 16, 1);
    assert!(
        (img[0].x as f64 / EXPECTED - 1.0).abs() < 0.01,
        "tiny scene: {}",
        img[0].x
    );
}

#[test]
fn ambient_on_a_diffuse_surface_is_albedo_times_ambient() {
    // A light of intensity 0 contributes nothing, so the floor reflects albedo * A exactly.
    let src = plane_under_light(0.0, 1.0, [0.0; 3])
        .replace("intensity = 10", "intensity = 0")
        .replace("[render]", "[render]\nambient = [0.2, 0.4, 0.6]");
    let img = render_src(&src, 4, 0);
    for (got, want) in img[0].to_array().iter().zip([0.1f32, 0.2, 0.3]) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
}

#[test]
fn more_shadow_rays_per_hit_keep_the_radiance_and_cost_what_they_say() {
    // 4 shadow rays a hit, averaged, over 1024 passes: the same 4096 light samples a
    // pixel, and the same expected radiance; every camera ray's hit traces exactly 4.
    let src =
        plane_under_light(1.5, 1.0, [0.0; 3]).replace("[render]\n", "[render]\nshadow_rays = 4\n");
    let mut s = common::scene(&src);
    s.settings.samples = 1024;
    let mut session = penumbra::render::RenderSession::new(s).unwrap();
    while !session.is_done() {
        session.run_pass(&|| false).unwrap();
    }
    let rays = session.stats().rays;
    assert_eq!(rays.shadow, 4 * rays.camera);
    let got = session.film().resolve()[0].x as f64;
    assert!((got / EXPECTED - 1.0).abs() < 0.01, "{got} vs {EXPECTED}");
}

#[test]
fn the_papers_surface_sampling_of_lights_gives_the_same_radiance() {
    // Points on the sphere by polar and azimuth angle, weighted by cosine and distance:
    // unbiased, noisier (16384 samples for 1%), and the same as the cone at every radius.
    for radius in [0.05f32, 1.5] {
        let src = plane_under_light(radius, 1.0, [0.0; 3])
            .replace("[render]\n", "[render]\nlight_sampling = \"surface\"\n");
        let got = render_src(&src, 16384, 3)[0].x as f64;
        assert!(
            (got / EXPECTED - 1.0).abs() < 0.01,
            "radius {radius}: {got} vs {EXPECTED}"
        );
    }
}
