//! `penumbra chart` end to end: the CSV's rows and columns, the convergence slopes its data
//! shows, the chart image, the reference cache and its invalidation, and bad flags.

mod common;
use std::path::Path;
use std::process::{Command, Output};

fn chart(args: &[&str], cwd: &Path) -> (Output, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .arg("chart")
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, err)
}

fn setup(tag: &str) -> common::Scratch {
    let d = common::fresh_dir("chart", tag);
    std::fs::write(d.join("edges.toml"), common::EDGE_SCENE).unwrap();
    d
}

fn files(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Least-squares log-log slope of the root mean square RMSE over seeds against samples,
/// for one sampler, from the CSV's own columns.
fn slope(csv: &str, sampler: &str) -> f64 {
    slope_of(csv, ("sampler", sampler))
}

/// [`slope`] of the rows whose `column` holds `value`.
fn slope_of(csv: &str, (column, value): (&str, &str)) -> f64 {
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (s, n, e) = (col(column), col("samples"), col("rmse"));
    let mut by_count: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f[s] == value {
            let rmse: f64 = f[e].parse().unwrap();
            by_count
                .entry(f[n].parse().unwrap())
                .or_default()
                .push(rmse * rmse);
        }
    }
    let (xs, ys): (Vec<f64>, Vec<f64>) = by_count
        .iter()
        .filter(|(&n, _)| n >= 4)
        .map(|(&n, sq)| (n as f64, (sq.iter().sum::<f64>() / sq.len() as f64).sqrt()))
        .unzip();
    common::log_log_slope(&xs, &ys)
}

/// The CSV of `penumbra chart edges.toml --compare COMPARE` up to `max` samples, `seeds`
/// seeds each, rendered in a fresh folder named by `tag`.
fn compare_csv(tag: &str, compare: &str, (max, seeds): (u32, u32)) -> String {
    let d = setup(tag);
    let (max, seeds) = (max.to_string(), seeds.to_string());
    let args = [
        "edges.toml",
        "--compare",
        compare,
        "--max-samples",
        &max,
        "--seeds",
        &seeds,
        "--csv",
        "c.csv",
    ];
    let (out, err) = chart(&args, &d);
    assert!(out.status.success(), "{err}");
    std::fs::read_to_string(d.join("c.csv")).unwrap()
}

/// The CSV's rows past its header, split into fields.
fn csv_rows(csv: &str) -> Vec<Vec<&str>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect()
}

#[test]
fn a_chart_of_every_sampler_with_its_data_and_a_cached_reference() {
    let d = setup("full");
    let args = [
        "edges.toml",
        "-o",
        "c.png",
        "--csv",
        "c.csv",
        "--max-samples",
        "256",
        "--seeds",
        "4",
    ];
    let (out, err) = chart(&args, &d);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("reference: rendering 4096 samples"), "{err}");
    let csv = std::fs::read_to_string(d.join("c.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "setting,sampler,samples,seed,seconds,rays,rmse,rel_rmse,estimated_rmse"
    );
    // 4 samplers x 9 counts (1 .. 256) x 4 seeds.
    assert_eq!(lines.count(), 4 * 9 * 4);
    // Independent samples converge as N^-1/2; stratified ones faster at the edge and in the
    // penumbra.
    let random = slope(&csv, "random");
    assert!((random + 0.5).abs() < 0.1, "random slope {random}");
    for sampler in ["jittered", "sobol"] {
        let s = slope(&csv, sampler);
        assert!(s < random - 0.08, "{sampler} slope {s} vs random {random}");
    }
    let png = image::open(d.join("c.png")).unwrap().into_rgb8();
    assert_eq!(png.dimensions(), (1280, 560));
    let colours: std::collections::HashSet<[u8; 3]> = png.pixels().map(|p| p.0).collect();
    assert!(
        colours.len() > 50,
        "a blank chart: {} colours",
        colours.len()
    );
    let cached: Vec<String> = files(&d)
        .into_iter()
        .filter(|f| f.ends_with(".exr"))
        .collect();
    assert_eq!(cached.len(), 1, "{cached:?}");
    assert_eq!(
        files(&d).len(),
        4,
        "scene, chart, CSV, reference; no temporaries"
    );

    // Nothing changed: the reference is reused.
    let (out, err) = chart(&args, &d);
    assert!(
        out.status.success() && err.contains("reference: reusing"),
        "{err}"
    );
    // The scene file changed (a comment is a change of content): a new reference, and the
    // old one is gone.
    let mut src = common::EDGE_SCENE.to_string();
    src.push_str("# edited\n");
    std::fs::write(d.join("edges.toml"), src).unwrap();
    let (out, err) = chart(&args, &d);
    assert!(
        out.status.success() && err.contains("reference: rendering"),
        "{err}"
    );
    let now: Vec<String> = files(&d)
        .into_iter()
        .filter(|f| f.ends_with(".exr"))
        .collect();
    assert_eq!(now.len(), 1, "{now:?}");
    assert_ne!(now, cached);
}

#[test]
fn a_change_in_a_file_the_scene_reads_renders_a_new_reference() {
    let d = setup("texture");
    let texture = |v: u8| {
        let mut ppm = b"P6\n2 2\n255\n".to_vec();
        ppm.extend([v; 12]);
        std::fs::write(d.join("t.ppm"), ppm).unwrap();
    };
    texture(200);
    let src = common::EDGE_SCENE.replace(
        "[materials.white]\ncolor = [0.8, 0.8, 0.8]",
        "[materials.white]\ntexture = \"t.ppm\"",
    );
    std::fs::write(d.join("edges.toml"), src).unwrap();
    let args = ["edges.toml", "--max-samples", "4", "--seeds", "1"];
    let (out, err) = chart(&args, &d);
    assert!(
        out.status.success() && err.contains("rendering 64 samples"),
        "{err}"
    );
    assert!(d.join("edges-chart.png").is_file(), "the default name");
    // A reference given by hand is read, never rendered; one of another size is refused.
    let given = files(&d).into_iter().find(|f| f.ends_with(".exr")).unwrap();
    let mut with = args.to_vec();
    with.extend(["-o", "given.png", "--reference", &given]);
    let (out, err) = chart(&with, &d);
    assert!(out.status.success() && !err.contains("reference:"), "{err}");
    with.extend(["--width", "16"]);
    let (out, err) = chart(&with, &d);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the reference is 32 x 32, the chart renders 16 x 32"),
        "{err}"
    );
    let (_, err) = chart(&args, &d);
    assert!(err.contains("reusing"), "{err}");
    texture(100);
    let (_, err) = chart(&args, &d);
    assert!(err.contains("rendering"), "{err}");
}

#[test]
fn bad_flags_and_outputs_are_refused_before_any_work() {
    let d = setup("bad");
    let cases: [(&[&str], i32, &str); 6] = [
        (
            &["edges.toml", "--samplers", "jittered,halton"],
            2,
            "unknown sampler `halton`",
        ),
        (&["edges.toml", "--max-samples", "0"], 2, "--max-samples"),
        (&["edges.toml", "--seeds", "100"], 2, "--seeds"),
        (
            &["edges.toml", "-o", "c.jpg"],
            2,
            "a chart is written as PNG",
        ),
        (&["edges.toml", "--csv", "edges.toml"], 1, "edges.toml"),
        (
            &["edges.toml", "--reference", "missing.exr"],
            2,
            "--reference missing.exr",
        ),
    ];
    for (args, code, text) in cases {
        let (out, err) = chart(args, &d);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(text), "{args:?}: {err}");
    }
    assert_eq!(files(&d), ["edges.toml"], "nothing written");
    assert_eq!(
        std::fs::read_to_string(d.join("edges.toml")).unwrap(),
        common::EDGE_SCENE
    );
}

#[test]
fn compare_charts_one_curve_per_ray_budget() {
    let csv = compare_csv("compare", "shadow-rays", (8, 2));
    let rows = csv_rows(&csv);
    assert_eq!(
        rows.len(),
        3 * 4 * 2,
        "1, 4 and 20 shadow rays; 1, 2, 4, 8 samples; 2 seeds"
    );
    let rays = |setting: &str| -> u64 {
        rows.iter()
            .filter(|r| r[0] == setting && r[2] == "8")
            .map(|r| r[5].parse::<u64>().unwrap())
            .sum()
    };
    for r in &rows {
        assert_eq!(r[1], "jittered", "the scene's sampler: {r:?}");
    }
    // Most camera rays hit a lit surface: 20 shadow rays there cost far more than one.
    let (one, twenty) = (rays("shadow_rays=1"), rays("shadow_rays=20"));
    assert!(twenty > 5 * one, "{one} rays with 1, {twenty} with 20");
    assert!(rays("shadow_rays=4") > one);

    // The paper's light sampling against the cone: the same rays, more noise in the
    // penumbra (half its points lie on the light's far side, the rest unevenly).
    let csv = compare_csv("light-sampling", "light-sampling", (8, 2));
    let lit = csv_rows(&csv);
    let rmse = |setting: &str| -> f64 {
        lit.iter()
            .filter(|r| r[0] == setting && r[2] == "8")
            .map(|r| r[6].parse::<f64>().unwrap())
            .sum()
    };
    let (cone, surface) = (rmse("light_sampling=cone"), rmse("light_sampling=surface"));
    assert!(
        cone > 0.0 && surface > 1.2 * cone,
        "cone {cone}, surface {surface}"
    );
}

#[test]
fn compare_adaptive_charts_every_pixel_against_adaptive_sampling() {
    // 32 passes. The first pass of adaptive sampling takes 8 samples of every pixel, so it
    // traces about 8 times the rays of a pass of every pixel (measured: 13776 against
    // 1718; shadow rays vary with the hits). After it a pass renders the flat pixels in a
    // share of the passes and the noisy ones in more samples, for fewer rays in all
    // (measured from 16 to 32 passes: 0.87 of every pixel's).
    let csv = compare_csv("adaptive", "adaptive", (32, 1));
    let rows = csv_rows(&csv);
    let rays = |setting: &str, samples: &str| -> f64 {
        rows.iter()
            .filter(|r| r[0] == setting && r[2] == samples)
            .map(|r| r[5].parse::<f64>().unwrap())
            .sum()
    };
    assert_eq!(
        csv.lines().count(),
        1 + 2 * 6,
        "2 curves, 1 to 32 passes, 1 seed"
    );
    let first = rays("adaptive=true", "1") / rays("adaptive=false", "1");
    assert!(
        (7.6..8.4).contains(&first),
        "first pass: {first} times the rays"
    );
    let later = |setting: &str| rays(setting, "32") - rays(setting, "16");
    let (all, adaptive) = (later("adaptive=false"), later("adaptive=true"));
    assert!(
        adaptive < all * 0.95,
        "{adaptive} rays adaptively from 16 to 32 passes, {all} for every pixel"
    );
}

#[test]
fn one_whole_pattern_has_less_error_than_independent_halves_and_no_estimate() {
    // The edge scene at 64 passes, 6 seeds: one pattern of 8 x 8 strata against two
    // halves of 8 x 4. Where strata meet an edge the variance falls as m^-1.5 with m
    // strata, so the halves' RMSE is 2^0.25 = 1.19 times the whole set's (1.20 measured);
    // 1.1 is required. Both are unbiased, so both keep falling: a biased one would level
    // off at its bias and its slope flatten past -0.5.
    let csv = compare_csv("whole", "error-estimate", (64, 6));
    let rows = csv_rows(&csv);
    let rmse_at = |setting: &str, samples: &str| -> f64 {
        let sq: Vec<f64> = rows
            .iter()
            .filter(|r| r[0] == setting && r[2] == samples)
            .map(|r| r[6].parse::<f64>().unwrap().powi(2))
            .collect();
        (sq.iter().sum::<f64>() / sq.len() as f64).sqrt()
    };
    let (split, whole) = (
        rmse_at("error_estimate=true", "64"),
        rmse_at("error_estimate=false", "64"),
    );
    assert!(split > 1.1 * whole, "halves {split:.3e}, whole {whole:.3e}");
    let whole_slope = slope_of(&csv, ("setting", "error_estimate=false"));
    assert!(whole_slope < -0.55, "slope {whole_slope}");
    for r in &rows {
        let (whole, one_pass) = (r[0] == "error_estimate=false", r[2] == "1");
        assert_eq!(
            r[8].is_empty(),
            whole || one_pass,
            "estimate column of {r:?}"
        );
    }
}
