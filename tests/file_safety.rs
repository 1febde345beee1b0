//! The binary never harms what is not its to write, and refuses before any work what it
//! cannot finish: outputs on inputs or on each other, devices, pipes and sockets, folders
//! that take no file, non-regular inputs, renders over the memory limit.
#![cfg(unix)]

mod common;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const SCENE: &str = r#"[render]
width = 16
height = 12
samples = 2
[camera]
eye = [0, 1, 5]
look_at = [0, 1, 0]
[materials.floor]
color = [0.5, 0.5, 0.5]
[[lights]]
center = [0, 5, 0]
radius = 0.5
intensity = 60
[[spheres]]
center = [0, 1, 0]
radius = 1
material = "floor"
"#;

fn dir(tag: &str) -> common::Scratch {
    common::fresh_dir("safety", tag)
}

fn penumbra(args: &[&str], cwd: &Path) -> (Output, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    (out, err)
}

/// A folder holding `scene.toml` (with `src`).
fn with_scene(tag: &str, src: &str) -> common::Scratch {
    let d = dir(tag);
    std::fs::write(d.join("scene.toml"), src).unwrap();
    d
}

fn names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn outputs_on_inputs_are_refused_however_they_are_spelt() {
    let d = with_scene("inputs", SCENE);
    std::fs::create_dir(d.join("x")).unwrap();
    std::fs::hard_link(d.join("scene.toml"), d.join("hard.png")).unwrap();
    std::os::unix::fs::symlink(d.join("scene.toml"), d.join("soft.png")).unwrap();
    for args in [
        &["render", "scene.toml", "--stats-json", "scene.toml"][..],
        &["render", "scene.toml", "--stats-json", "./x/../scene.toml"],
        &["render", "scene.toml", "-o", "hard.png"],
        &["render", "scene.toml", "-o", "soft.png"],
    ] {
        let (out, err) = penumbra(args, &d);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("which this render reads"), "{args:?}: {err}");
        assert_eq!(
            std::fs::read_to_string(d.join("scene.toml")).unwrap(),
            SCENE
        );
    }
    // Two outputs of one run on one file.
    let (out, err) = penumbra(
        &[
            "render",
            "scene.toml",
            "-o",
            "x/../a.png",
            "--stats-json",
            "a.png",
        ],
        &d,
    );
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("same file as the output of -o"), "{err}");
    assert_eq!(names(&d), ["hard.png", "scene.toml", "soft.png", "x"]);
}

#[test]
fn a_scene_named_like_its_default_output_is_not_overwritten() {
    // The default output is NAME.png in the current folder: for `foo.png` that is itself.
    let d = dir("selfname");
    std::fs::write(d.join("foo.png"), SCENE).unwrap();
    let (out, err) = penumbra(&["render", "foo.png"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(std::fs::read_to_string(d.join("foo.png")).unwrap(), SCENE);
}

#[test]
fn a_texture_is_an_input_too() {
    let d = dir("texture");
    let tex = image::RgbImage::from_pixel(2, 2, image::Rgb([200, 100, 50]));
    tex.save(d.join("tex.png")).unwrap();
    let before = std::fs::read(d.join("tex.png")).unwrap();
    let src = SCENE.replace("color = [0.5, 0.5, 0.5]", "texture = \"tex.png\"");
    std::fs::write(d.join("scene.toml"), src).unwrap();
    let (out, err) = penumbra(&["render", "scene.toml", "-o", "./tex.png"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("tex.png"), "{err}");
    assert_eq!(std::fs::read(d.join("tex.png")).unwrap(), before);
}

#[test]
fn devices_and_pipes_are_written_through_sockets_refused() {
    let d = with_scene("devices", SCENE);
    // As root, replacing /dev/null with a JSON file would break the whole machine.
    let (out, err) = penumbra(
        &[
            "render",
            "scene.toml",
            "-o",
            "a.png",
            "--stats-json",
            "/dev/null",
        ],
        &d,
    );
    assert!(out.status.success(), "{err}");
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    // Through a pipe: the statistics arrive on standard output.
    let (out, err) = penumbra(
        &[
            "render",
            "scene.toml",
            "--stats-json",
            "/dev/stdout",
            "-o",
            "b.pfm",
        ],
        &d,
    );
    assert!(out.status.success(), "{err}");
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(stats["passes"], 2);
    let _socket = std::os::unix::net::UnixListener::bind(d.join("sock.png")).unwrap();
    let (out, err) = penumbra(&["render", "scene.toml", "-o", "sock.png"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("is a socket"), "{err}");
    assert!(std::fs::metadata(d.join("sock.png"))
        .unwrap()
        .file_type()
        .is_socket());
}

#[test]
fn an_unwritable_folder_is_found_before_rendering() {
    // 10^7 samples would take hours: the refusal must come first. /proc takes no new
    // file even for root.
    let d = with_scene(
        "folder",
        &SCENE.replace("samples = 2", "samples = 10000000"),
    );
    let (out, err) = penumbra(&["render", "scene.toml", "-o", "/proc/penumbra.png"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("does not take new files"), "{err}");
    let (out, err) = penumbra(&["render", "scene.toml", "-o", "missing/a.png"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("its folder missing cannot be used"), "{err}");
}

#[test]
fn non_regular_inputs_are_refused_without_hanging() {
    let d = dir("fifo");
    let fifo = d.join("scene.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let (out, err) = penumbra(&["render", "scene.toml"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the scene file is a FIFO, not a regular file"),
        "{err}"
    );
    let d = with_scene(
        "zero",
        &format!("{SCENE}[[meshes]]\nfile = \"/dev/zero\"\nmaterial = \"floor\"\n"),
    );
    let (out, err) = penumbra(&["render", "scene.toml"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("the mesh is a character device"), "{err}");
    let d = with_scene(
        "zerotex",
        &SCENE.replace("color = [0.5, 0.5, 0.5]", "texture = \"/dev/zero\""),
    );
    let (out, err) = penumbra(&["render", "scene.toml"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("the texture is a character device"), "{err}");
}

#[test]
fn renders_over_the_memory_limit_are_refused_before_allocating() {
    let big = SCENE.replace("width = 16\nheight = 12", "width = 8192\nheight = 8192");
    let d = with_scene("memory", &big);
    // 8192^2 pixels need 112 B of film and 18 B of resolved and encoded image each: 8.1 GiB
    // with the baseline, over a 4.5 GB address space.
    let (out, err) = penumbra(&["render", "scene.toml", "--max-memory", "2G"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("film 7.0 GiB") && err.contains("--max-memory limit of 2.0 GiB"),
        "{err}"
    );
    let bin = env!("CARGO_BIN_EXE_penumbra");
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 4400000 && exec {bin} render scene.toml --threads 2"
        ))
        .current_dir(&d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("address-space limit (ulimit -v)"), "{err}");
    assert_eq!(names(&d), ["scene.toml"]);
}

#[test]
fn the_estimate_bounds_the_measured_peak() {
    // 2048 x 2048 with one sample: the film and image buffers dominate. The estimate must
    // cover the peak resident size, and not be more than 1.6 times it (so it refuses
    // nothing that would fit).
    let src = SCENE
        .replace("width = 16\nheight = 12", "width = 2048\nheight = 2048")
        .replace("samples = 2", "samples = 1");
    let d = with_scene("peak", &src);
    for out_name in ["a.png", "a.exr", "a.pfm"] {
        render_within_estimate(&d, out_name);
    }
}

/// Renders `scene.toml` in `d` to `out_name` and asserts that the memory estimate covers
/// the peak resident size and is not more than 1.6 times it (so it refuses nothing that
/// would fit); returns the statistics.
fn render_within_estimate(d: &Path, out_name: &str) -> serde_json::Value {
    let args = [
        "render",
        "scene.toml",
        "-o",
        out_name,
        "--stats-json",
        "s.json",
    ];
    let (out, err) = penumbra(&args, d);
    assert!(out.status.success(), "{err}");
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap();
    let estimate = stats["memory_estimate_bytes"].as_f64().unwrap();
    let peak = stats["peak_resident_bytes"].as_f64().unwrap();
    assert!(
        peak <= estimate,
        "{out_name}: peak {peak} over estimate {estimate}"
    );
    assert!(
        estimate < 1.6 * peak,
        "{out_name}: estimate {estimate}, peak {peak}"
    );
    stats
}

/// A height field of `n x n` vertices, `2 (n - 1)^2` triangles, as OBJ text.
fn height_field(n: usize) -> String {
    use std::fmt::Write;
    let mut obj = String::with_capacity(n * n * 60);
    for j in 0..n {
        for i in 0..n {
            let (x, z) = (
                i as f32 / (n - 1) as f32 * 4.0 - 2.0,
                j as f32 / (n - 1) as f32 * 4.0 - 2.0,
            );
            let y = 0.3 * (3.0 * x).sin() * (3.0 * z).cos();
            writeln!(obj, "v {x} {y} {z}").unwrap();
        }
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = j * n + i + 1;
            writeln!(
                obj,
                "f {a} {} {}\nf {} {} {}",
                a + n,
                a + 1,
                a + 1,
                a + n,
                a + n + 1
            )
            .unwrap();
        }
    }
    obj
}

#[test]
fn the_estimate_bounds_the_measured_peak_of_a_million_triangles() {
    // A mesh of 1,002,528 triangles on a small image: the scene, the hierarchy's plan and the
    // finished hierarchy dominate. The estimate made after the plan knows their sizes
    // exactly, so it must cover the peak and stay within 1.6 times it (measured: 253 MB
    // against 193 MB; the bound from the triangle count alone, before the plan, is 2.6x).
    let d = with_scene(
        "mesh-peak",
        &SCENE.replace(
            "[[spheres]]",
            "[[meshes]]\nfile = \"field.obj\"\nmaterial = \"floor\"\n[[spheres]]",
        ),
    );
    std::fs::write(d.join("field.obj"), height_field(709)).unwrap();
    let stats = render_within_estimate(&d, "a.pfm");
    assert_eq!(stats["primitives"].as_u64().unwrap(), 2 * 708 * 708 + 1);
    // 60 bytes of primitive and 59 of hierarchy a triangle, packets filled to the plan.
    let per = stats["bytes_per_primitive"].as_f64().unwrap();
    assert!(per < 125.0, "{per} bytes a primitive");
}

#[test]
fn thread_counts_are_capped() {
    let d = with_scene("threads", SCENE);
    let (out, err) = penumbra(&["render", "scene.toml", "--threads", "10000"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--threads"), "{err}");
}

#[test]
fn a_failed_write_says_writing_in_every_format() {
    // A full disk, as /dev/full behind a link with the format's extension.
    let d = with_scene("full", SCENE);
    for name in ["full.png", "full.exr", "full.pfm"] {
        std::os::unix::fs::symlink("/dev/full", d.join(name)).unwrap();
        let (out, err) = penumbra(&["render", "scene.toml", "-o", name], &d);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(
            err.contains(&format!("{name}: cannot write: No space left on device")),
            "{err}"
        );
        assert!(!err.contains("decoding"), "{err}");
    }
}
