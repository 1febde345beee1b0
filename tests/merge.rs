//! Renders split by pass ranges: parts rendered apart and merged equal one render of every
//! pass bit for bit (films, images, error estimates), for every sampler with depth of field
//! and motion blur on; `penumbra render --passes/--part --film` and `penumbra merge` end to
//! end, refusing parts that do not belong together and saying what a subset holds.

mod common;
use penumbra::film::Film;
use penumbra::film_file;
use penumbra::render::RenderSession;
use penumbra::sampling::SamplerKind;
use penumbra::scene::Scene;
use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;

use common::EFFECTS_SCENE as SCENE;

fn scene(sampler: SamplerKind) -> Scene {
    let mut s = common::scene(SCENE);
    s.settings.sampler = sampler;
    s
}

/// The film of passes `range` of `scene`'s pattern.
fn film_of(scene: &Scene, range: std::ops::Range<u32>) -> Film {
    let bvh = Arc::new(penumbra::bvh::Bvh::build(
        &scene.primitives,
        scene.camera.shutter,
    ));
    let mut session = RenderSession::from_pass(scene.clone(), bvh, range.start).unwrap();
    while session.film().next_pass() < range.end {
        session.run_pass(&|| false).unwrap();
    }
    session.finish().1
}

#[test]
fn any_split_merges_to_one_render_bit_for_bit_for_every_sampler() {
    // 21 passes: 1 part, 2, 3 even shares, and 7 uneven ranges, merged in reverse order.
    let splits: [&[u32]; 4] = [
        &[0, 21],
        &[0, 10, 21],
        &[0, 7, 14, 21],
        &[0, 1, 2, 5, 6, 13, 20, 21],
    ];
    for (sampler, name) in SamplerKind::ALL {
        let scene = scene(sampler);
        let whole = film_of(&scene, 0..21);
        assert!(whole.estimated_rmse().is_some());
        for cuts in splits {
            let mut parts: Vec<Film> = cuts
                .windows(2)
                .map(|w| film_of(&scene, w[0]..w[1]))
                .collect();
            parts.reverse();
            let mut merged = parts.remove(0);
            for p in &parts {
                merged.absorb(p).unwrap();
            }
            let what = format!("{name}, split at {cuts:?}");
            assert_eq!(merged.passes(), 21, "{what}");
            assert!(merged == whole, "{what}: the sums differ");
            assert_eq!(merged.resolve(), whole.resolve(), "{what}");
            assert_eq!(merged.estimated_rmse(), whole.estimated_rmse(), "{what}");
        }
    }
}

#[test]
fn even_shares_cover_the_pattern_as_cli_parts_do() {
    // `--part K/N` shares: 3 of 21 are 7 passes each, 7 of 64 are 9 or 10.
    let shares: Vec<_> = (0..3).map(|k| film_file::share(k, 3, 21)).collect();
    assert_eq!(shares, [0..7, 7..14, 14..21]);
    let lens: Vec<u32> = (0..7)
        .map(|k| film_file::share(k, 7, 64).len() as u32)
        .collect();
    assert_eq!(lens.iter().sum::<u32>(), 64);
    assert!(lens.iter().all(|&l| l == 9 || l == 10), "{lens:?}");
}

fn dir(tag: &str) -> common::Scratch {
    let d = common::fresh_dir("merge", tag);
    std::fs::write(d.join("scene.toml"), SCENE).unwrap();
    d
}

fn penumbra(args: &[&str], cwd: &Path) -> (Output, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    (out, o, e)
}

fn ok(args: &[&str], cwd: &Path) -> String {
    let (out, stdout, err) = penumbra(args, cwd);
    assert!(out.status.success(), "penumbra {args:?}: {err}");
    stdout
}

/// Renders passes `range` of scene.toml (with `extra` flags) into the film file `film`.
fn part(d: &Path, range: &str, film: &str, extra: &[&str]) {
    let args = [
        &["render", "scene.toml", "--passes", range, "--film", film],
        extra,
    ]
    .concat();
    ok(&args, d);
}

/// The film file's sums, without the header (which records seconds).
fn sums(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap();
    let body = bytes.iter().skip(16).position(|&b| b == b'\n').unwrap() + 17;
    bytes[body..bytes.len() - 32].to_vec()
}

#[test]
fn cli_parts_merge_to_the_single_render_in_image_film_and_estimate() {
    let d = dir("cli");
    let base = ["render", "scene.toml", "--sampler", "sobol"];
    ok(
        &[&base[..], &["-o", "single.pfm", "--film", "single.pfilm"]].concat(),
        &d,
    );
    for k in 0..3 {
        let part = format!("{k}/3");
        let film = format!("p{k}.pfilm");
        ok(
            &[&base[..], &["--part", &part, "--film", &film]].concat(),
            &d,
        );
    }
    assert!(
        !d.join("p0.png").exists() && !d.join("scene.png").exists(),
        "a film only"
    );
    let said = ok(
        &[
            "merge",
            "p2.pfilm",
            "p0.pfilm",
            "p1.pfilm",
            "-o",
            "merged.pfm",
            "--film",
            "all.pfilm",
        ],
        &d,
    );
    assert!(
        said.contains("merged 3 part(s) of scene: all 21 passes"),
        "{said}"
    );
    let read = |n: &str| std::fs::read(d.join(n)).unwrap();
    assert!(
        read("single.pfm") == read("merged.pfm"),
        "the images differ"
    );
    assert!(
        sums(&d.join("single.pfilm")) == sums(&d.join("all.pfilm")),
        "the sums differ"
    );
    let (single, all) = (
        film_file::read(&d.join("single.pfilm")).unwrap(),
        film_file::read(&d.join("all.pfilm")).unwrap(),
    );
    assert_eq!(single.1.estimated_rmse(), all.1.estimated_rmse());
    assert_eq!(all.0.passes, [[0, 21]]);
    assert_eq!(
        single.0.rays, all.0.rays,
        "the parts traced the single render's rays"
    );
    // A merged PNG records the render: --settings-from reproduces it.
    ok(
        &[
            "merge",
            "p0.pfilm",
            "p1.pfilm",
            "p2.pfilm",
            "-o",
            "merged.png",
        ],
        &d,
    );
    ok(
        &[
            "render",
            "scene.toml",
            "--settings-from",
            "merged.png",
            "-o",
            "again.pfm",
        ],
        &d,
    );
    assert!(
        read("again.pfm") == read("single.pfm"),
        "--settings-from a merged PNG"
    );
}

#[test]
fn a_subset_merges_and_says_which_passes_it_holds() {
    let d = dir("subset");
    part(&d, "0..5", "a.pfilm", &[]);
    part(&d, "12..21", "b.pfilm", &[]);
    let (out, stdout, err) = penumbra(&["merge", "a.pfilm", "b.pfilm", "-o", "s.png"], &d);
    assert!(out.status.success(), "{err}");
    assert!(
        stdout.contains("passes 0..5, 12..21 of 21 (missing 5..12)"),
        "{stdout}"
    );
    assert!(
        err.contains("warning: the merge holds passes 0..5, 12..21 of 21"),
        "{err}"
    );
    let png = penumbra::output::read_snapshot(&d.join("s.png")).unwrap();
    assert_eq!(png.passes, Some(14));
}

/// Runs a merge expected to be refused, and checks its message and that no image was
/// written.
fn refused(parts: &[&str], cwd: &Path, expect: &str) {
    let args = [&["merge"], parts, &["-o", "out.png"]].concat();
    let (out, _, err) = penumbra(&args, cwd);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(expect),
        "{args:?}: expected `{expect}` in: {err}"
    );
    assert!(!cwd.join("out.png").exists());
}

#[test]
fn overlapping_foreign_and_damaged_parts_are_refused() {
    let d = dir("refuse");
    part(&d, "0..8", "a.pfilm", &[]);
    part(&d, "6..12", "b.pfilm", &[]);
    part(&d, "8..12", "c.pfilm", &[]);
    refused(
        &["a.pfilm", "b.pfilm"],
        &d,
        "a.pfilm (passes 0..8) and b.pfilm (passes 6..12) overlap",
    );
    refused(&["a.pfilm", "a.pfilm"], &d, "overlap");
    for (flag, value, expect) in [
        ("--seed", "9", "its seed is 9, the first part's 0"),
        (
            "--sampler",
            "random",
            "its sampler is random, the first part's jittered",
        ),
        ("--samples", "30", "its target is 30, the first part's 21"),
        ("--width", "12", "its size is 12x16, the first part's 24x16"),
    ] {
        part(&d, "8..12", "x.pfilm", &[flag, value]);
        refused(
            &["a.pfilm", "x.pfilm"],
            &d,
            &format!("x.pfilm: cannot be merged: {expect}"),
        );
    }
    // Adaptive sampling is a setting the parts must share; adaptive parts merge (each
    // planned from its own passes).
    part(&d, "8..12", "x.pfilm", &["--adaptive"]);
    refused(
        &["a.pfilm", "x.pfilm"],
        &d,
        "x.pfilm: cannot be merged: its settings differ from the first part's (adaptive true)",
    );
    part(&d, "0..12", "p.pfilm", &["--adaptive"]);
    part(&d, "12..21", "q.pfilm", &["--adaptive"]);
    let merged = ok(&["merge", "q.pfilm", "p.pfilm", "-o", "adaptive.png"], &d);
    assert!(merged.contains("all 21 passes"), "{merged}");
    // So is the pattern: parts of one whole pattern merge, and estimate nothing.
    part(&d, "8..12", "x.pfilm", &["--no-estimate"]);
    refused(
        &["a.pfilm", "x.pfilm"],
        &d,
        "x.pfilm: cannot be merged: its settings differ from the first part's (error_estimate false)",
    );
    part(&d, "0..12", "p.pfilm", &["--no-estimate"]);
    part(&d, "12..21", "q.pfilm", &["--no-estimate"]);
    let merged = ok(&["merge", "q.pfilm", "p.pfilm", "-o", "whole.png"], &d);
    assert!(merged.contains("all 21 passes"), "{merged}");
    assert!(!merged.contains("estimated RMSE"), "{merged}");
    let halves = ok(&["merge", "a.pfilm", "c.pfilm", "-o", "m.png"], &d);
    assert!(halves.contains("estimated RMSE"), "{halves}");
    // Another scene: the same file edited between the parts.
    let edited = SCENE.replace("intensity = 40", "intensity = 41");
    std::fs::write(d.join("scene.toml"), edited).unwrap();
    part(&d, "8..12", "x.pfilm", &[]);
    refused(&["a.pfilm", "x.pfilm"], &d, "x.pfilm: cannot be merged: it is of another scene (scene: the scene file scene.toml has changed");
    // Damaged: truncated, a flipped bit in the sums, an edited header, not a film at all.
    let bytes = std::fs::read(d.join("c.pfilm")).unwrap();
    std::fs::write(d.join("t.pfilm"), &bytes[..bytes.len() - 100]).unwrap();
    refused(&["a.pfilm", "t.pfilm"], &d, "t.pfilm: truncated");
    let mut flipped = bytes.clone();
    let n = flipped.len();
    flipped[n - 200] ^= 1;
    std::fs::write(d.join("f.pfilm"), &flipped).unwrap();
    refused(&["a.pfilm", "f.pfilm"], &d, "f.pfilm: damaged or edited");
    let text =
        String::from_utf8_lossy(&bytes).replace("\"passes\":[[8,12]]", "\"passes\":[[8,13]]");
    let header_end = bytes.iter().skip(16).position(|&b| b == b'\n').unwrap() + 17;
    let mut edited = text.as_bytes()[..header_end].to_vec();
    edited.extend_from_slice(&bytes[header_end..]);
    std::fs::write(d.join("e.pfilm"), &edited).unwrap();
    refused(&["a.pfilm", "e.pfilm"], &d, "e.pfilm: damaged or edited");
    std::fs::write(d.join("n.pfilm"), "P6\n1 1\n255\nabc").unwrap();
    refused(&["n.pfilm"], &d, "n.pfilm: not a penumbra film file");
    refused(
        &["missing.pfilm"],
        &d,
        "missing.pfilm: cannot open the film file",
    );
    // The untouched parts still merge.
    ok(&["merge", "a.pfilm", "c.pfilm", "-o", "good.png"], &d);
}

#[test]
fn bad_ranges_and_outputs_are_refused_before_rendering() {
    let d = dir("flags");
    for (args, expect) in [
        (
            vec!["--passes", "0..30"],
            "the target is 21 samples, so a range must lie in 0..21",
        ),
        (vec!["--passes", "7..3"], "`7..3` is empty"),
        (vec!["--passes", "x"], "is not a pass range A..B"),
        (vec!["--part", "3/3"], "K counts from 0"),
        (
            vec!["--part", "0/30"],
            "30 shares of 21 passes leave this one empty",
        ),
        (vec!["--film", "f.png"], "name film files .pfilm"),
        (
            vec!["--passes", "0..3", "--part", "0/2"],
            "cannot be used with",
        ),
    ] {
        let all = [&["render", "scene.toml"][..], &args].concat();
        let (out, _, err) = penumbra(&all, &d);
        assert_eq!(out.status.code(), Some(2), "{all:?}: {err}");
        assert!(
            err.contains(expect),
            "{all:?}: expected `{expect}` in {err}"
        );
    }
    let (out, _, err) = penumbra(&["merge", "a.pfilm"], &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--output") || err.contains("--film"), "{err}");
    part(&d, "0..2", "a.pfilm", &[]);
    let (out, _, err) = penumbra(&["merge", "a.pfilm", "--film", "a.pfilm"], &d);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        film_file::read(&d.join("a.pfilm")).is_ok(),
        "the input survives"
    );
}

/// The shell command of the manifest's render container (a folded `>-` block) and of its
/// merge container (a one-element `args` list).
fn manifest_commands(yaml: &str) -> (String, String) {
    let lines: Vec<&str> = yaml.lines().collect();
    let at = lines.iter().position(|l| l.trim() == "- >-").unwrap();
    let indent = |l: &str| l.len() - l.trim_start().len();
    let block: Vec<&str> = lines[at + 1..]
        .iter()
        .take_while(|l| indent(l) > indent(lines[at]))
        .map(|l| l.trim())
        .collect();
    let merge = yaml
        .split("args: [\"")
        .nth(1)
        .unwrap()
        .split("\"]")
        .next()
        .unwrap();
    (block.join(" "), merge.to_string())
}

#[test]
fn the_kubernetes_manifest_renders_and_merges_what_one_render_does() {
    // Each pod's command, run here with JOB_COMPLETION_INDEX 0..N, /work a temporary
    // folder and the scene a small one at the manifest's sample count.
    let d = dir("k8s");
    let yaml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/cluster/kubernetes.yaml"
    ))
    .unwrap();
    let n: u32 = yaml
        .lines()
        .find_map(|l| l.trim().strip_prefix("completions: "))
        .unwrap()
        .parse()
        .unwrap();
    let (render, merge) = manifest_commands(&yaml);
    assert!(
        render.contains(&format!("--part \"$JOB_COMPLETION_INDEX/{n}\"")),
        "{render}"
    );
    std::fs::create_dir_all(d.join("scene")).unwrap();
    std::fs::write(
        d.join("scene/demo.toml"),
        SCENE.replace("width = 24", "width = 8"),
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_penumbra");
    let local = |cmd: &str| {
        cmd.replace("/work", &d.display().to_string())
            .replace("exec penumbra ", &format!("exec {bin} "))
    };
    let sh = |cmd: &str, index: Option<u32>| {
        let mut c = Command::new("/bin/sh");
        c.arg("-c").arg(local(cmd)).current_dir(&d);
        if let Some(k) = index {
            c.env("JOB_COMPLETION_INDEX", k.to_string());
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            local(cmd),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    for k in 0..n {
        sh(&render, Some(k));
    }
    let said = sh(&merge, None);
    let samples = render
        .split("--samples ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap();
    assert!(
        said.contains(&format!("merged {n} part(s) of demo: all {samples} passes")),
        "{said}"
    );
    ok(
        &[
            "render",
            "scene/demo.toml",
            "--samples",
            samples,
            "-o",
            "single.png",
        ],
        &d,
    );
    let pixels = |name: &str| image::open(d.join(name)).unwrap().into_rgb8().into_raw();
    assert!(
        pixels("final.png") == pixels("single.png"),
        "the merged image differs"
    );
}

#[test]
fn slurm_dry_run_prints_both_scripts_and_writes_nothing() {
    let d = dir("slurm-dry");
    let out = ok(
        &[
            "slurm",
            "scene.toml",
            "--tasks",
            "3",
            "-o",
            "final.exr",
            "--dry-run",
        ],
        &d,
    );
    let folder = d.join("final.slurm");
    assert!(
        out.contains(&format!("# {}/render.sbatch", folder.display())),
        "{out}"
    );
    assert!(out.contains("#SBATCH --array=0-2"), "{out}");
    assert!(out.contains("--part \"$SLURM_ARRAY_TASK_ID/3\""), "{out}");
    assert!(
        out.contains(&format!("# {}/merge.sbatch", folder.display())),
        "{out}"
    );
    assert!(out.contains("part-0002.pfilm"), "{out}");
    assert!(!folder.exists(), "a dry run writes nothing");
    // More tasks than passes, and no sbatch to submit to, are refused with a reason.
    let (o, _, err) = penumbra(
        &[
            "slurm",
            "scene.toml",
            "--tasks",
            "22",
            "-o",
            "f.png",
            "--dry-run",
        ],
        &d,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("more tasks than the 21 passes"), "{err}");
    let (o, _, err) = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args(["slurm", "scene.toml", "--tasks", "2", "-o", "f.png"])
        .current_dir(&d)
        .env("PATH", "/nonexistent")
        .output()
        .map(|o| {
            let e = String::from_utf8_lossy(&o.stderr).into_owned();
            (o, String::new(), e)
        })
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot run sbatch"), "{err}");
}
