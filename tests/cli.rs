//! The `penumbra render` command end to end: outputs, statistics, and every class of bad
//! input answered with exit status 2, a `file:line:col` message, and no output file.

mod common;
use std::path::Path;
use std::process::{Command, Output};

const SCENE: &str = r#"[render]
width = 16
height = 12
samples = 4
[camera]
eye = [0, 1, 5]
look_at = [0, 1, 0]
up = [0, 1, 0]
fov = 40
[materials.floor]
color = [0.5, 0.5, 0.5]
[materials.chrome]
reflect = 0.9
spread = 0.05
[[lights]]
center = [0, 5, 0]
radius = 0.5
intensity = 60
[[spheres]]
center = [0, 1, 0]
radius = 1
material = "chrome"
[[triangles]]
vertices = [[-4, 0, -4], [4, 0, -4], [4, 0, 4]]
material = "floor"
"#;

fn dir(tag: &str) -> common::Scratch {
    common::fresh_dir("cli", tag)
}

fn penumbra(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

/// Renders `src` as `scene.toml` with `extra` flags; returns the output, the directory and
/// the stderr text.
fn run(tag: &str, src: &str, extra: &[&str]) -> (Output, common::Scratch, String) {
    let d = dir(tag);
    std::fs::write(d.join("scene.toml"), src).unwrap();
    let mut args = vec!["render", "scene.toml"];
    if !extra.contains(&"-o") {
        args.extend(["-o", "out.png"]);
    }
    args.extend_from_slice(extra);
    let out = penumbra(&args, &d);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, d, err)
}

/// Asserts the render was refused with status 2, `expected` in the message, and no image.
fn refused(tag: &str, src: &str, extra: &[&str], expected: &str) {
    let (out, d, err) = run(tag, src, extra);
    assert_eq!(out.status.code(), Some(2), "{tag}: {err}");
    assert!(
        err.contains(expected),
        "{tag}: expected {expected:?} in {err:?}"
    );
    assert!(!err.contains("panicked"), "{tag}: {err}");
    let files: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        files,
        vec![std::ffi::OsString::from("scene.toml")],
        "{tag}: nothing written"
    );
}

#[test]
fn renders_png_with_reproduction_metadata_and_stats() {
    let (out, d, err) = run(
        "ok",
        SCENE,
        &[
            "--stats-json",
            "stats.json",
            "--seed",
            "5",
            "--threads",
            "1",
        ],
    );
    assert!(out.status.success(), "{err}");
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(d.join("out.png")).unwrap(),
    ));
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    assert_eq!((info.width, info.height), (16, 12));
    let text: Vec<(String, String)> = info
        .uncompressed_latin1_text
        .iter()
        .map(|t| (t.keyword.clone(), t.text.clone()))
        .collect();
    for (k, v) in [
        ("penumbra.sampler", "jittered"),
        ("penumbra.samples", "4"),
        ("penumbra.seed", "5"),
        ("penumbra.scene", "scene"),
    ] {
        assert!(
            text.contains(&(k.to_string(), v.to_string())),
            "{k} missing from {text:?}"
        );
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("stats.json")).unwrap()).unwrap();
    assert_eq!(stats["width"], 16);
    assert_eq!(stats["height"], 12);
    assert_eq!(stats["passes"], 4);
    assert_eq!(stats["threads"], 1);
    // 16 x 12 pixels x 4 passes camera rays, plus shadow and reflection rays.
    let rays = stats["rays"].as_u64().unwrap();
    assert_eq!(stats["camera_rays"], 768);
    assert!(rays > 768, "{rays}");
    assert!(stats["rays_per_second"].as_f64().unwrap() > 0.0);
    assert!(stats["seconds"].as_f64().unwrap() > 0.0);
    // What the scene costs: a sphere and a triangle, their hierarchy and film.
    assert_eq!(stats["primitives"], 2);
    // Two sums of three i128 channels, and the luminance of each (an estimating film).
    assert_eq!(stats["film_bytes_per_pixel"], 112);
    let (scene, tree) = (
        stats["scene_bytes"].as_u64().unwrap(),
        stats["hierarchy_bytes"].as_u64().unwrap(),
    );
    assert!(scene > 0 && tree > 0, "{scene} {tree}");
    assert_eq!(
        stats["bytes_per_primitive"].as_f64().unwrap(),
        (scene + tree) as f64 / 2.0
    );
    assert!(stats["hierarchy_build_seconds"].as_f64().unwrap() >= 0.0);
    assert!(stats["load_seconds"].as_f64().unwrap() > 0.0);
    // The per-pass record: 192 camera rays each, the estimate from the second pass on, the
    // last one's the same as the report's.
    let history = stats["history"].as_array().unwrap();
    assert_eq!(history.len(), 4);
    assert!(history.iter().all(|p| p["camera_rays"] == 192));
    assert!(history[0]["estimated_rmse"].is_null());
    assert_eq!(history[3]["estimated_rmse"], stats["estimated_rmse"]);
    assert_eq!(history[3]["elapsed_seconds"], stats["seconds"]);
}

#[test]
fn adaptive_sampling_from_the_flag_plans_the_passes_and_is_recorded() {
    // 24 passes of 16 x 12 pixels: the first takes 8 samples of all 192 pixels, the rest
    // as many of each pixel as the plan says, about one a pixel in all (measured: 187 to
    // 200 camera rays a pass), but not one of every pixel; and the snapshot's settings say
    // it was adaptive.
    let src = SCENE.replace("samples = 4", "samples = 24");
    let (out, d, err) = run("adaptive", &src, &["--adaptive", "--stats-json", "s.json"]);
    assert!(out.status.success(), "{err}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    let history: Vec<u64> = stats["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["camera_rays"].as_u64().unwrap())
        .collect();
    assert_eq!(history.len(), 24);
    assert_eq!(history[0], 8 * 192);
    let later = &history[1..];
    assert!(later.iter().all(|&r| (96..=384).contains(&r)), "{later:?}");
    assert!(later.iter().any(|&r| r != 192), "{later:?}");
    assert_eq!(stats["camera_rays"], history.iter().sum::<u64>());
    let settings = png_settings(&d.join("out.png"));
    assert!(settings.contains("\"adaptive\":true"), "{settings}");
}

/// The settings a PNG that penumbra wrote records.
fn png_settings(path: &Path) -> String {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let reader = decoder.read_info().unwrap();
    let text = &reader.info().uncompressed_latin1_text;
    let settings = text.iter().find(|t| t.keyword == "penumbra.settings");
    settings.map(|t| t.text.clone()).unwrap()
}

#[test]
fn without_an_estimate_the_render_reports_none_and_refuses_adaptive_sampling() {
    let (out, d, err) = run(
        "no-estimate",
        SCENE,
        &["--no-estimate", "--stats-json", "s.json"],
    );
    assert!(out.status.success(), "{err}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    assert!(stats["estimated_rmse"].is_null(), "{stats}");
    assert!(stats["history"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["estimated_rmse"].is_null()));
    let settings = png_settings(&d.join("out.png"));
    assert!(settings.contains("\"error_estimate\":false"), "{settings}");
    // The snapshot's settings reproduce it: the same pattern, so the same image.
    let again = penumbra(
        &[
            "render",
            "scene.toml",
            "-o",
            "again.png",
            "--settings-from",
            "out.png",
        ],
        &d,
    );
    assert!(again.status.success());
    let pixels = |f: &Path| image::open(f).unwrap().to_rgb8().into_raw();
    assert_eq!(pixels(&d.join("again.png")), pixels(&d.join("out.png")));
    let (_, split, _) = run("estimate", SCENE, &[]);
    assert_ne!(
        pixels(&split.join("out.png")),
        pixels(&d.join("out.png")),
        "halves and a whole pattern place their samples apart"
    );
    refused(
        "no-estimate-adaptive",
        &SCENE.replace("[render]\n", "[render]\nadaptive = true\n"),
        &["--no-estimate"],
        "--no-estimate: the scene samples adaptively (render.adaptive = true), and adaptive sampling plans by the error estimate",
    );
    refused(
        "adaptive-no-estimate",
        &SCENE.replace("[render]\n", "[render]\nerror_estimate = false\n"),
        &["--adaptive"],
        "--adaptive: the scene sets render.error_estimate = false",
    );
    refused(
        "both-flags",
        SCENE,
        &["--adaptive", "--no-estimate"],
        "cannot be used with",
    );
}

#[test]
fn float_outputs_and_flag_overrides() {
    let (out, d, err) = run(
        "float",
        SCENE,
        &[
            "--width",
            "7",
            "--height",
            "5",
            "--samples",
            "2",
            "--sampler",
            "random",
        ],
    );
    assert!(out.status.success(), "{err}");
    assert_eq!(image::image_dimensions(d.join("out.png")).unwrap(), (7, 5));
    for name in ["out.exr", "out.pfm"] {
        let out = penumbra(&["render", "scene.toml", "-o", name, "--samples", "1"], &d);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        image::image_dimensions(d.join("out.exr")).unwrap(),
        (16, 12)
    );
    let pfm = std::fs::read(d.join("out.pfm")).unwrap();
    assert!(pfm.starts_with(b"PF\n16 12\n-1\n"));
}

#[test]
fn syntax_errors_name_line_and_column() {
    refused(
        "syntax",
        &SCENE.replace("width = 16", "width = = 16"),
        &[],
        "scene.toml:2:9:",
    );
}

#[test]
fn unknown_keys_are_errors_with_a_suggestion() {
    refused(
        "unknown-key",
        &SCENE.replace("radius = 1\n", "radus = 1\n"),
        &[],
        "did you mean `radius`?",
    );
    refused(
        "unknown-table",
        &SCENE.replace("[camera]", "[camra]"),
        &[],
        "scene.toml:5:2: unknown field `camra`",
    );
}

#[test]
fn wrong_types_are_errors() {
    refused(
        "type",
        &SCENE.replace("radius = 1\n", "radius = \"big\"\n"),
        &[],
        "scene.toml:21:10:",
    );
    refused(
        "arity",
        &SCENE.replace("center = [0, 1, 0]", "center = [0, 1]"),
        &[],
        "scene.toml:20:10:",
    );
}

#[test]
fn unknown_material_is_an_error() {
    refused(
        "material",
        &SCENE.replace("\"floor\"\n", "\"flor\"\n"),
        &[],
        "scene.toml:25:12: triangles[0].material: unknown material `flor`",
    );
}

#[test]
fn bad_numbers_are_errors() {
    refused(
        "negative-radius",
        &SCENE.replace("radius = 1\n", "radius = -1\n"),
        &[],
        "scene.toml:21:10: spheres[0].radius",
    );
    refused(
        "light-radius",
        &SCENE.replace("radius = 0.5", "radius = -0.5"),
        &[],
        "scene.toml:17:10: lights[0].radius",
    );
    refused(
        "zero-up",
        &SCENE.replace("up = [0, 1, 0]", "up = [0, 0, 0]"),
        &[],
        "scene.toml:8:6: camera.up: must not be the zero vector",
    );
    refused(
        "parallel-up",
        &SCENE.replace("up = [0, 1, 0]", "up = [0, 0, 2]"),
        &[],
        "scene.toml:8:6: camera.up: is parallel",
    );
    refused(
        "fov-0",
        &SCENE.replace("fov = 40", "fov = 0"),
        &[],
        "scene.toml:9:7: camera.fov: must be in (0, 180)",
    );
    refused(
        "fov-180",
        &SCENE.replace("fov = 40", "fov = 180"),
        &[],
        "camera.fov",
    );
    refused(
        "width-0",
        &SCENE.replace("width = 16", "width = 0"),
        &[],
        "scene.toml:2:9: render.width",
    );
    refused(
        "height-neg",
        &SCENE.replace("height = 12", "height = -12"),
        &[],
        "scene.toml:3:10: render.height",
    );
    refused(
        "samples-0",
        &SCENE.replace("samples = 4", "samples = 0"),
        &[],
        "scene.toml:4:11: render.samples",
    );
    refused(
        "energy",
        &SCENE.replace("reflect = 0.9", "reflect = 0.9\ndiffuse = 0.5"),
        &[],
        "materials.chrome: diffuse + reflect + transmit = 1.4 is over 1",
    );
    refused(
        "nan",
        &SCENE.replace("center = [0, 1, 0]", "center = [0, nan, 0]"),
        &[],
        "scene.toml:20:10: spheres[0].center",
    );
}

#[test]
fn images_too_large_are_refused_before_allocating() {
    refused(
        "huge-scene",
        &SCENE.replace("height = 12", "height = 10000000"),
        &[],
        "over the limit of 67108864 pixels",
    );
    refused(
        "huge-flags",
        SCENE,
        &["--width", "65536", "--height", "65536"],
        "over the limit of 67108864 pixels",
    );
}

#[test]
fn missing_file_and_bad_flags() {
    let d = dir("missing");
    let out = penumbra(&["render", "nope.toml"], &d);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.toml: cannot open the scene file"));
    refused("threads-0", SCENE, &["--threads", "0"], "--threads");
    refused(
        "sampler",
        SCENE,
        &["--sampler", "sobel"],
        "unknown sampler `sobel`",
    );
    refused("samples-flag", SCENE, &["--samples", "0"], "--samples");
    refused(
        "extension",
        SCENE,
        &["-o", "out.bmp"],
        "unknown image format",
    );
}

#[test]
fn unwritable_output_fails_without_leaving_a_file() {
    let (out, d, err) = run("unwritable", SCENE, &["-o", "no/such/dir/out.png"]);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("its folder no/such/dir cannot be used"),
        "{err}"
    );
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
}

#[test]
fn broken_meshes_and_textures_name_their_file_and_line() {
    let mesh = |tag: &str, obj: &str| {
        let d = dir(tag);
        std::fs::write(d.join("m.obj"), obj).unwrap();
        let src = SCENE.to_string() + "[[meshes]]\nfile = \"m.obj\"\nmaterial = \"floor\"\n";
        std::fs::write(d.join("scene.toml"), src).unwrap();
        let out = penumbra(&["render", "scene.toml", "-o", "out.png"], &d);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
            d,
        )
    };
    let (code, err, d) = mesh("bad-obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("scene.toml:27:8: meshes[0].file:") && err.contains("m.obj:4: face index 7"),
        "{err}"
    );
    assert!(!d.join("out.png").exists());
    let (code, err, _) = mesh("nan-obj", "v nan 0 0\n");
    assert_eq!(code, Some(2));
    assert!(err.contains("m.obj:1: vertex coordinate `nan`"), "{err}");
    let (code, err, _) = mesh("empty-obj", "");
    assert_eq!(code, Some(2));
    assert!(err.contains("m.obj:1: the file has no faces"), "{err}");
    refused(
        "absent-obj",
        &(SCENE.to_string() + "[[meshes]]\nfile = \"absent.obj\"\nmaterial = \"floor\"\n"),
        &[],
        "scene.toml:27:8: meshes[0].file: absent.obj: cannot open the mesh",
    );
    refused(
        "texture",
        &SCENE.replace(
            "[materials.floor]\n",
            "[materials.floor]\ntexture = \"nope.png\"\n",
        ),
        &[],
        "scene.toml:11:11: materials.floor.texture: cannot load",
    );
}

#[test]
fn one_and_two_threads_write_identical_float_images() {
    let d = dir("threads");
    std::fs::write(d.join("scene.toml"), SCENE).unwrap();
    for t in ["1", "2"] {
        let out = penumbra(
            &[
                "render",
                "scene.toml",
                "-o",
                &format!("t{t}.pfm"),
                "--threads",
                t,
                "--samples",
                "9",
            ],
            &d,
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (a, b) = (
        std::fs::read(d.join("t1.pfm")).unwrap(),
        std::fs::read(d.join("t2.pfm")).unwrap(),
    );
    assert_eq!(a.len(), "PF\n16 12\n-1\n".len() + 16 * 12 * 12);
    assert!(a == b, "the thread count changed the image");
}

/// The 8-bit pixels of a PNG.
fn pixels(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path).unwrap().into_rgb8();
    (img.width(), img.height(), img.into_raw())
}

#[test]
fn settings_from_reproduces_sizes_and_partial_snapshots() {
    // A CLI render at a size of its own: the size travels with the image.
    let (out, d, err) = run(
        "repro",
        SCENE,
        &[
            "-o",
            "a.png",
            "--width",
            "20",
            "--height",
            "10",
            "--samples",
            "9",
        ],
    );
    assert!(out.status.success(), "{err}");
    let out = penumbra(
        &[
            "render",
            "scene.toml",
            "--settings-from",
            "a.png",
            "-o",
            "b.png",
        ],
        &d,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(pixels(&d.join("a.png")), pixels(&d.join("b.png")));
    // A previewer-style snapshot: 4 passes of a 9-sample target (the jittered strata are
    // those of 9 samples, not of 4), written through the library as the previewer does.
    let base = penumbra::scene::load(&d.join("scene.toml")).unwrap();
    let mut settings = penumbra::settings::Settings::from_scene(&base);
    settings.samples = 9;
    let scene = settings.apply(&base);
    let mut session = penumbra::render::RenderSession::new(scene).unwrap();
    for _ in 0..4 {
        session.run_pass(&|| false).unwrap();
    }
    let stats = session.stats();
    let (scene, film) = session.finish();
    let linear = film.resolve();
    let image = penumbra::output::Image {
        width: film.width(),
        height: film.height(),
        pixels: &linear,
        exposure: 1.0,
    };
    let meta = penumbra::output::render_metadata(&scene, &d.join("scene.toml"), &stats, &settings);
    penumbra::output::write_image(&d.join("snap.png"), image, &meta).unwrap();
    let out = penumbra(
        &[
            "render",
            "scene.toml",
            "--settings-from",
            "snap.png",
            "-o",
            "c.png",
        ],
        &d,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(pixels(&d.join("snap.png")), pixels(&d.join("c.png")));
    // Bad values in a snapshot are errors naming the field, not clamped renders.
    let bad = serde_json::to_string(&penumbra::settings::Settings {
        light_radii: vec![f32::MAX],
        ..settings
    })
    .unwrap();
    let meta = vec![(penumbra::output::SETTINGS_KEY.to_string(), bad)];
    penumbra::output::write_image(&d.join("bad.png"), image, &meta).unwrap();
    let out = penumbra(&["render", "scene.toml", "--settings-from", "bad.png"], &d);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--settings-from bad.png: light_radii[0]: must be in"),
        "{err}"
    );
}

#[test]
fn settings_from_names_what_changed_in_the_scene() {
    // A textured scene under a name outside Latin-1: its metadata goes in UTF-8 chunks.
    let d = dir("changed");
    let texture = |value: u8| {
        let mut ppm = b"P6\n2 2\n255\n".to_vec();
        ppm.extend([value; 12]);
        std::fs::write(d.join("tex.ppm"), ppm).unwrap();
    };
    texture(200);
    let src = SCENE.replace(
        "[materials.floor]\ncolor = [0.5, 0.5, 0.5]",
        "[materials.floor]\ntexture = \"tex.ppm\"",
    );
    let scene = "场景.toml";
    std::fs::write(d.join(scene), &src).unwrap();
    let render = |out: &str| {
        let o = penumbra(
            &["render", scene, "--settings-from", "a.png", "-o", out],
            &d,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let o = penumbra(&["render", scene, "-o", "a.png"], &d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(render("b.png"), "", "the same scene: no warning");
    texture(100);
    let err = render("c.png");
    assert!(
        err.contains("warning: --settings-from a.png: tex.ppm has changed (sha256"),
        "{err}"
    );
    assert!(
        !err.contains("scene file"),
        "only the texture changed: {err}"
    );
    std::fs::write(d.join(scene), src.replace("fov = 40", "fov = 41")).unwrap();
    let err = render("d.png");
    assert!(
        err.contains(&format!("the scene file {scene} has changed")) && err.contains("tex.ppm"),
        "{err}"
    );
}
