//! The stability suite: for each method, the regime where it fails, what the textbook
//! method does there and what penumbra does, measured on the scenes of
//! `scenes/stability/`.
//!
//! ```text
//! cargo run --release --example stability [-- OUT_DIR]
//! ```
//! prints the README's table (markdown) and writes a picture strip per case to OUT_DIR
//! (default `assets/readme/stability`): the textbook method on the left, penumbra on the
//! right, or a sweep towards a limit from left to right. The textbook variants live here,
//! not in the renderer: each replaces one step (the ray offset, the intersection test, the
//! light's cone) and shades with the same few lines as penumbra's variant beside it.

use penumbra::bvh::Bvh;
use penumbra::color::{luminance, Rgb};
use penumbra::film::Film;
use penumbra::geometry::{Shape, Sphere};
use penumbra::material::{dielectric, mirror};
use penumbra::math::{Frame, Interval, Point2, Point3, Ray};
use penumbra::metric::{luminance_rmse, rmse};
use penumbra::output::{write_image, Image};
use penumbra::render::RenderSession;
use penumbra::sampling::poisson::{Pattern, MAX_POINTS};
use penumbra::sampling::warp::Cone;
use penumbra::sampling::SamplerKind;
use penumbra::scene::{self, Scene};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// One line of the table.
struct Row {
    method: &'static str,
    regime: String,
    naive: String,
    ours: String,
}

type Case = fn(&Path) -> Result<Row, String>;

fn main() -> ExitCode {
    let out = std::env::args()
        .nth(1)
        .map_or_else(|| manifest("assets/readme/stability"), PathBuf::from);
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("error: {}: {e}", out.display());
        return ExitCode::FAILURE;
    }
    let cases: [Case; 11] = [
        self_intersection,
        watertight,
        tiny_spheres,
        inside_a_light,
        horizon,
        limits,
        glass,
        recursion,
        poisson_cap,
        two_buffer_estimate,
        film_precision,
    ];
    println!("| method | where it fails | textbook method there | penumbra |");
    println!("|---|---|---|---|");
    for case in cases {
        match case(&out) {
            Ok(r) => println!("| {} | {} | {} | {} |", r.method, r.regime, r.naive, r.ours),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}

fn manifest(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The scene `scenes/stability/NAME` after `edit` changed its TOML table; relative paths
/// inside it (meshes) still resolve against its folder.
fn variant(name: &str, edit: impl FnOnce(&mut toml::Table)) -> Result<Scene, String> {
    let path = manifest("scenes/stability").join(name);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut table: toml::Table = text.parse().map_err(|e| format!("{name}: {e}"))?;
    edit(&mut table);
    let text = toml::to_string(&table).map_err(|e| e.to_string())?;
    scene::parse(&text, &path).map_err(|e| e.to_string())
}

/// The value at a dotted path (`lights.0.radius`) of a scene table.
fn at<'a>(t: &'a mut toml::Table, path: &str) -> &'a mut toml::Value {
    let mut keys = path.split('.');
    let first = keys.next().unwrap_or_default();
    let mut v = t.get_mut(first).unwrap_or_else(|| panic!("no `{first}`"));
    for k in keys {
        v = match k.parse::<usize>() {
            Ok(i) => v.get_mut(i),
            Err(_) => v.get_mut(k),
        }
        .unwrap_or_else(|| panic!("no `{path}`"));
    }
    v
}

fn set(t: &mut toml::Table, path: &str, value: impl Into<toml::Value>) {
    *at(t, path) = value.into();
}

fn set_point(t: &mut toml::Table, path: &str, p: [f64; 3]) {
    *at(t, path) = toml::Value::Array(p.into_iter().map(toml::Value::Float).collect());
}

fn point(t: &mut toml::Table, path: &str) -> [f64; 3] {
    let a = at(t, path).as_array().expect("a point");
    let c = |i: usize| a[i].as_float().or(a[i].as_integer().map(|x| x as f64));
    [0, 1, 2].map(|i| c(i).expect("a number"))
}

/// Scales the single-sphere scene by `s` about the origin and moves it to `offset` on
/// every axis; the light's intensity grows with `s^2`, so the image stays the same.
fn place(t: &mut toml::Table, s: f64, offset: f64) {
    for p in [
        "camera.eye",
        "camera.look_at",
        "lights.0.center",
        "spheres.0.center",
    ] {
        let q = point(t, p).map(|c| offset + s * c);
        set_point(t, p, q);
    }
    set(t, "spheres.0.radius", s);
    let i = at(t, "lights.0.intensity").as_float().unwrap_or(1.0);
    set(t, "lights.0.intensity", i * s * s);
}

/// One value per pixel centre of the scene's camera, in parallel.
fn per_pixel<T: Send>(scene: &Scene, f: impl Fn(Ray) -> T + Sync) -> Vec<T> {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let aspect = w as f32 / h as f32;
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let film = Point2::new(
                ((i % w) as f32 + 0.5) / w as f32,
                ((i / w) as f32 + 0.5) / h as f32,
            );
            f(scene
                .camera
                .ray(film, aspect, Point2::splat(0.5), scene.camera.shutter[0]))
        })
        .collect()
}

/// Renders `scene` to its sample target with penumbra's integrator.
fn render(scene: Scene) -> Result<(Vec<Rgb>, Film, u64), String> {
    let mut session = RenderSession::new(scene)?;
    while !session.is_done() {
        session.run_pass(&|| false);
    }
    let invalid = session.stats().rays.invalid;
    let (_, film) = session.finish();
    Ok((film.resolve(), film, invalid))
}

/// Writes images of one size side by side, 4 white pixels apart, as `OUT/NAME.png`.
fn strip(out: &Path, name: &str, (w, h): (u32, u32), images: &[&[Rgb]]) -> Result<(), String> {
    const GAP: u32 = 4;
    let n = images.len() as u32;
    let width = n * w + (n - 1) * GAP;
    let mut pixels = vec![Rgb::ONE; (width * h) as usize];
    for (k, img) in images.iter().enumerate() {
        for y in 0..h {
            for x in 0..w {
                let to = (y * width + k as u32 * (w + GAP) + x) as usize;
                pixels[to] = img[(y * w + x) as usize];
            }
        }
    }
    let image = Image {
        width,
        height: h,
        pixels: &pixels,
        exposure: 1.0,
    };
    write_image(&out.join(format!("{name}.png")), image, &[])
}

fn size(scene: &Scene) -> (u32, u32) {
    (scene.settings.width, scene.settings.height)
}

fn percent(count: usize, of: usize) -> String {
    format!("{:.1}%", 100.0 * count as f64 / of.max(1) as f64)
}

/// The strip's path as the README names it.
fn shown(name: &str) -> String {
    format!("<br>![](assets/readme/stability/{name}.png)")
}

/// Shadow rays from a sphere's lit side, started at the hit point plus 1e-4 along the
/// ray (the textbook epsilon) or at penumbra's error-scaled offset.
fn self_intersection(out: &Path) -> Result<Row, String> {
    let places = [(1.0, 0.0), (1.0, 1e5), (1e3, 1e7)];
    let mut naive = Vec::new();
    let mut ours = Vec::new();
    for (k, &(s, offset)) in places.iter().enumerate() {
        let scene = variant("acne.toml", |t| place(t, s, offset))?;
        let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
        let light = scene.lights[0];
        let shade = |textbook: bool| {
            per_pixel(&scene, |ray| {
                let Some(hit) = bvh.intersect(&ray, f32::INFINITY, &scene.attributes) else {
                    return (scene.settings.background, None);
                };
                let to = light.center - hit.point;
                let (d, l) = (to.length(), to.normalize());
                let cos = l.dot(hit.normal);
                if cos <= 0.05 {
                    return (Rgb::ZERO, None);
                }
                let shadow = if textbook {
                    Ray::new(hit.point + 1e-4 * l, l)
                } else {
                    hit.spawn(l)
                };
                let blocked = bvh.occluded(&shadow, d);
                (Rgb::splat(if blocked { 0.0 } else { cos }), Some(blocked))
            })
        };
        let (a, b) = (shade(true), shade(false));
        let acne = |v: &[(Rgb, Option<bool>)]| {
            let lit: Vec<bool> = v.iter().filter_map(|p| p.1).collect();
            percent(lit.iter().filter(|&&b| b).count(), lit.len())
        };
        naive.push(acne(&a));
        ours.push(acne(&b));
        if k == 1 {
            let img = |v: &[(Rgb, Option<bool>)]| v.iter().map(|p| p.0).collect::<Vec<_>>();
            strip(out, "acne", size(&scene), &[&img(&a), &img(&b)])?;
        }
    }
    Ok(Row {
        method: "ray origins off the surface",
        regime: "a unit sphere at 0 and 1e5 from the origin, one 1e3 across at 1e7: the \
                 lit side's shadow rays"
            .into(),
        naive: format!(
            "fixed offset 1e-4: {} of them hit the sphere itself (acne){}",
            naive.join(" / "),
            shown("acne")
        ),
        ours: format!(
            "offset by 256 ulps of each coordinate (Wächter and Binder): {}",
            ours.join(" / ")
        ),
    })
}

/// The textbook Möller-Trumbore test, as most tutorials write it.
fn moller_trumbore(ray: &Ray, v: &[Point3; 3]) -> Option<f32> {
    let (e1, e2) = (v[1] - v[0], v[2] - v[0]);
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-8 {
        return None;
    }
    let s = ray.origin - v[0];
    let u = s.dot(p) / det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let w = ray.dir.dot(q) / det;
    if w < 0.0 || u + w > 1.0 {
        return None;
    }
    let t = e2.dot(q) / det;
    (t > 1e-6).then_some(t)
}

/// Rays from inside a closed cube, through pixel centres and aimed at every vertex and
/// edge midpoint: any that finds no triangle escaped through a crack.
fn watertight(_: &Path) -> Result<Row, String> {
    let mut naive = Vec::new();
    let mut ours = Vec::new();
    for offset in [0.0, 1e4] {
        let scene = variant("inside_box.toml", |t| {
            for p in ["camera.eye", "camera.look_at"] {
                let q = point(t, p).map(|c| c + offset);
                set_point(t, p, q);
            }
            let l = point(t, "lights.0.center").map(|c| c + offset);
            set_point(t, "lights.0.center", l);
            t["meshes"][0]
                .as_table_mut()
                .expect("a mesh")
                .insert("translate".into(), toml::Value::from(vec![offset; 3]));
        })?;
        let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
        let tris: Vec<[Point3; 3]> = scene
            .primitives
            .iter()
            .filter_map(|p| p.static_triangle().map(|t| t.v))
            .collect();
        let eye = scene
            .camera
            .ray(Point2::splat(0.5), 1.0, Point2::splat(0.5), 0.0)
            .origin;
        let aimed: Vec<Ray> = tris
            .iter()
            .flat_map(|v| [v[0], 0.5 * (v[0] + v[1]), 0.5 * (v[1] + v[2])])
            .map(|p| Ray::new(eye, (p - eye).normalize()))
            .collect();
        let hits_naive = |r: &Ray| tris.iter().any(|v| moller_trumbore(r, v).is_some());
        let hits_ours = |r: &Ray| bvh.intersect(r, f32::INFINITY, &scene.attributes).is_some();
        let escaped =
            |f: &(dyn Fn(&Ray) -> bool + Sync)| aimed.par_iter().filter(|r| !f(r)).count();
        naive.push(format!("{} of {}", escaped(&hits_naive), aimed.len()));
        ours.push(format!("{} of {}", escaped(&hits_ours), aimed.len()));
    }
    Ok(Row {
        method: "ray/triangle test",
        regime: "the camera inside a closed, rotated 768-triangle cube, at 0 and 1e4 from \
                 the origin; rays aimed at every vertex and edge midpoint"
            .into(),
        naive: format!(
            "Möller-Trumbore: {} escape through cracks (too thin to show in a picture)",
            naive.join(" / ")
        ),
        ours: format!(
            "watertight test (Woop, Benthin, Wald), shared edges decided once: {} escape",
            ours.join(" / ")
        ),
    })
}

/// The textbook quadratic: `b^2 - 4ac` with `c = |o - c|^2 - r^2`.
fn textbook_sphere(ray: &Ray, s: &Sphere) -> Option<f32> {
    let f = ray.origin - s.center;
    let (a, b, c) = (
        ray.dir.dot(ray.dir),
        2.0 * f.dot(ray.dir),
        f.dot(f) - s.radius * s.radius,
    );
    let disc = b * b - 4.0 * a * c;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / (2.0 * a))
}

/// Spheres shrunk against their distance: which pixels each test says are hit, against
/// the answer in f64 (pixels within 1% of the radius of the rim not counted).
fn tiny_spheres(out: &Path) -> Result<Row, String> {
    let ratios = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6];
    let (mut naive, mut ours) = (Vec::new(), Vec::new());
    for r in ratios {
        let scene = variant("tiny_sphere.toml", |t| {
            set(t, "spheres.0.radius", r * 1000.0);
            set(t, "camera.fov", 2.0 * (1.6f64 * r).atan().to_degrees());
        })?;
        let Shape::Sphere(sphere) = scene.primitives[0].shape else {
            return Err("tiny_sphere.toml: the first primitive is a sphere".into());
        };
        let light = scene.lights[0].center;
        let shade = |t: Option<f32>, ray: &Ray| {
            t.filter(|t| *t > 0.0).map_or(Rgb::splat(0.05), |t| {
                let n = (ray.at(t) - sphere.center).normalize();
                Rgb::splat(0.1 + 0.8 * n.dot((light - ray.at(t)).normalize()).max(0.0))
            })
        };
        let px = per_pixel(&scene, |ray| {
            let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
            let f = o - sphere.center.as_dvec3();
            let miss = (f - f.dot(d) * d).length() / sphere.radius as f64 - 1.0;
            let a = textbook_sphere(&ray, &sphere);
            let b = sphere.intersect(&ray, Interval::new(0.0, f32::INFINITY));
            let wrong = |t: Option<f32>| miss.abs() > 0.01 && t.is_some() != (miss < 0.0);
            ((shade(a, &ray), wrong(a)), (shade(b, &ray), wrong(b)))
        });
        let wrong = |k: usize| {
            let n = px
                .iter()
                .filter(|p| if k == 0 { p.0 .1 } else { p.1 .1 })
                .count();
            percent(n, px.len())
        };
        naive.push(wrong(0));
        ours.push(wrong(1));
        if r == 1e-5 {
            let a: Vec<Rgb> = px.iter().map(|p| p.0 .0).collect();
            let b: Vec<Rgb> = px.iter().map(|p| p.1 .0).collect();
            strip(out, "tiny_sphere", size(&scene), &[&a, &b])?;
        }
    }
    Ok(Row {
        method: "ray/sphere test",
        regime: "a sphere of radius 1e-2 .. 1e-6 of its distance, filling the view: pixels \
                 answered wrongly (hit for miss or miss for hit)"
            .into(),
        naive: format!("`b^2 - 4ac`: {}{}", naive.join(" / "), shown("tiny_sphere")),
        ours: format!(
            "`r^2` less the squared distance of closest approach, stable roots (Haines et \
             al.): {}",
            ours.join(" / ")
        ),
    })
}

/// Irradiance from a sphere light of radius 1 at distances 4 .. 0 from its centre, the
/// normal towards the centre, from 64 x 64 stratified samples, against `pi L min(1,
/// r^2/d^2)`.
fn inside_a_light(_: &Path) -> Result<Row, String> {
    let scene = variant("acne.toml", |t| {
        set(t, "lights.0.radius", 1.0);
        set_point(t, "lights.0.center", [0.0; 3]);
    })?;
    let light = scene.lights[0];
    let l = light.radiance().x as f64;
    let n = 64;
    let grid =
        (0..n * n).map(move |i| Point2::new((i % n) as f32 + 0.5, (i / n) as f32 + 0.5) / n as f32);
    let (mut naive, mut ours) = (Vec::new(), Vec::new());
    for d in [4.0f32, 1.0001, 1.0, 0.5, 0.0] {
        let p = Point3::new(0.0, -d, 0.0);
        let exact = std::f64::consts::PI * l * (1.0 / (d as f64 * d as f64)).min(1.0);
        // The textbook cone: cos = sqrt(1 - r^2 / d^2), NaN once d < r.
        let cos_max = (1.0 - 1.0 / (d * d)).sqrt();
        let cone = Cone {
            one_minus_cos: 1.0 - cos_max,
        };
        let textbook: f64 = grid
            .clone()
            .map(|u| {
                let w = cone.sample(u);
                (light.radiance().x * cone.solid_angle() * w.z.max(0.0)) as f64
            })
            .sum::<f64>()
            / (n * n) as f64;
        let sampled: f64 = grid
            .clone()
            .filter_map(|u| light.sample(p, u))
            .map(|s| (s.weight.x * s.dir.y.max(0.0)) as f64)
            .sum::<f64>()
            / (n * n) as f64;
        let ratio = |e: f64| {
            if e.is_finite() {
                format!("{:.3}", e / exact)
            } else {
                "NaN".into()
            }
        };
        naive.push(ratio(textbook));
        ours.push(ratio(sampled));
    }
    Ok(Row {
        method: "sampling a sphere light",
        regime: "irradiance at d / r = 4, 1.0001, 1, 0.5, 0 from the centre (on and inside \
                 the light), as a fraction of the exact `pi L min(1, r^2/d^2)`"
            .into(),
        naive: format!(
            "the cone it subtends, `cos = sqrt(1 - r^2/d^2)`: {} (NaN samples are dropped: \
             black)",
            naive.join(" / ")
        ),
        ours: format!(
            "the cone outside, the whole sphere of directions inside: {}",
            ours.join(" / ")
        ),
    })
}

/// A glossy floor's cone crossing the horizon, with a light under the floor: the part of
/// the cone below the surface traced anyway, or given no light as penumbra does. 64 x 64
/// stratified directions per pixel, one bounce.
fn horizon(out: &Path) -> Result<Row, String> {
    let scene = variant("horizon.toml", |_| {})?;
    let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
    let light = scene.lights[0];
    let sky = scene.settings.background;
    let n = 32;
    let shade = |textbook: bool| {
        per_pixel(&scene, |ray| {
            let Some(hit) = bvh.intersect(&ray, f32::INFINITY, &scene.attributes) else {
                return (sky, false);
            };
            let m = &scene.materials[hit.material as usize];
            let frame = Frame::from_z(mirror(ray.dir, hit.normal));
            let mut sum = Rgb::ZERO;
            for i in 0..n * n {
                let u = Point2::new((i % n) as f32 + 0.5, (i / n) as f32 + 0.5) / n as f32;
                let dir = frame.to_world(m.lobe().sample(u)).normalize();
                if dir.dot(hit.normal) <= 0.0 && !textbook {
                    continue;
                }
                let r = hit.spawn(dir);
                let seen = light.intersect(&r, Interval::new(0.0, f32::INFINITY));
                sum += seen.map_or(sky, |_| light.radiance());
            }
            (m.specular() * sum / (n * n) as f32, true)
        })
    };
    let (a, b) = (shade(true), shade(false));
    let (rendered, _, invalid) = render(variant("horizon.toml", |_| {})?)?;
    let floor_max = |v: &[(Rgb, bool)]| {
        v.iter()
            .filter(|p| p.1)
            .map(|p| luminance(p.0))
            .fold(0.0f32, f32::max)
    };
    // Half exposure, so that the sky is grey and a floor brighter than the sky shows.
    let img = |v: &mut dyn Iterator<Item = Rgb>| v.map(|c| 0.5 * c).collect::<Vec<_>>();
    let (pa, pb) = (
        img(&mut a.iter().map(|p| p.0)),
        img(&mut b.iter().map(|p| p.0)),
    );
    let full = img(&mut rendered.iter().copied());
    strip(out, "horizon", size(&scene), &[&pa, &pb, &full])?;
    let max_rendered = rendered
        .iter()
        .zip(&b)
        .filter(|(_, p)| p.1)
        .map(|(c, _)| luminance(*c))
        .fold(0.0, f32::max);
    Ok(Row {
        method: "glossy cones at the horizon",
        regime: "a white metal floor (spread 1.5 rad) under a white sky (radiance 1), seen at \
                 2.9 degrees, a light under the floor: the brightest floor pixel"
            .into(),
        naive: format!(
            "trace the whole cone: {:.2}, the light shines through the floor{}",
            floor_max(&a),
            shown("horizon")
        ),
        ours: format!(
            "directions below the surface carry nothing: {:.3} (one bounce), {:.3} in the \
             full render (right), {invalid} invalid samples",
            floor_max(&b),
            max_rendered
        ),
    })
}

/// Each fuzzy effect shrunk to 0: RMSE to the exact image of the limit at 1, 1/4, 1/16
/// and 1/64 of the scene's value, the others held.
fn limits(out: &Path) -> Result<Row, String> {
    let params: [(&str, &str, f64); 4] = [
        ("light radius", "lights.0.radius", 0.8),
        ("spread", "materials.floor.spread", 0.2),
        ("aperture", "camera.aperture", 0.12),
        ("shutter", "camera.shutter", 1.0),
    ];
    let mut cells = Vec::new();
    for (label, path, base) in params {
        let at_value = |v: f64| {
            let scene = variant("limits.toml", |t| {
                if path == "camera.shutter" {
                    *at(t, path) = toml::Value::from(vec![0.0, v]);
                } else {
                    set(t, path, v);
                }
            })?;
            render(scene)
        };
        let (limit, _, _) = at_value(0.0)?;
        let mut images = Vec::new();
        let mut distances = Vec::new();
        for k in 0..4 {
            let (img, _, invalid) = at_value(base / 4f64.powi(k))?;
            if invalid > 0 {
                return Err(format!("{label}: {invalid} invalid samples"));
            }
            distances.push(format!("{:.4}", rmse(&img, &limit)));
            images.push(img);
        }
        images.push(limit);
        let refs: Vec<&[Rgb]> = images.iter().map(Vec::as_slice).collect();
        let name = format!("limit_{}", label.replace(' ', "_"));
        let size = size(&variant("limits.toml", |_| {})?);
        strip(out, &name, size, &refs)?;
        cells.push(format!("{label}: {}{}", distances.join(", "), shown(&name)));
    }
    Ok(Row {
        method: "radius, spread, aperture, shutter -> 0",
        regime: "RMSE to the exact limit image (point light, mirror, pinhole, still) at 1, \
                 1/4, 1/16, 1/64 of the scene's value; 64 samples, the others held"
            .into(),
        naive: "pdfs of `1 / (pi r^2)`, `1 / (2 pi (1 - cos))`: infinite at 0".into(),
        ours: cells.join("<br>"),
    })
}

/// The camera inside glass holding glass, in a white furnace.
fn glass(out: &Path) -> Result<Row, String> {
    let scene = variant("inside_glass.toml", |_| {})?;
    let s = size(&scene);
    let Shape::Sphere(outer) = scene.primitives[0].shape else {
        return Err("inside_glass.toml: the first primitive is a sphere".into());
    };
    // Where the camera's rays meet the outer sphere from inside, Snell's law without the
    // total-internal-reflection test takes the square root of a negative number.
    let tir = per_pixel(&scene, |ray| {
        let t = outer.intersect(&ray, Interval::new(0.0, f32::INFINITY));
        t.is_some_and(|t| {
            let (_, n) = outer.surface_at(ray.at(t));
            dielectric(ray.dir, -n, 1.0 / 1.5).refracted.is_none()
        })
    });
    let (img, _, invalid) = render(scene)?;
    strip(out, "inside_glass", s, &[&img])?;
    let max = img.iter().map(|c| c.max_element()).fold(0.0, f32::max);
    let mean = img.iter().map(|c| luminance(*c) as f64).sum::<f64>() / img.len() as f64;
    Ok(Row {
        method: "Fresnel and total internal reflection",
        regime: "the camera inside a glass sphere (ior 1.5) holding one of ior 1.33, white \
                 furnace, depth 64: every pixel at most 1"
            .into(),
        naive: format!(
            "Snell's law without the TIR test: NaN on the {} of camera rays that meet the \
             outer surface beyond the critical angle",
            percent(tir.iter().filter(|&&b| b).count(), tir.len())
        ),
        ours: format!(
            "all of it reflected there: no pixel above 1 (max {max:.4}), {invalid} invalid \
             samples; mean {mean:.3}, as light should be: rays beyond the critical angle \
             circle a perfect sphere for ever and meet no light{}",
            shown("inside_glass")
        ),
    })
}

/// Rays per camera ray on the demo at 64 x 48, one sample, as the depth grows: penumbra's
/// integrator, and a tree that follows both branches at every dielectric hit (counted by
/// tracing it, mirror-sharp).
fn recursion(_: &Path) -> Result<Row, String> {
    let demo = || {
        let mut s = scene::load(&manifest("scenes/demo.toml")).map_err(|e| e.to_string())?;
        s.settings.width = 64;
        s.settings.height = 48;
        s.settings.samples = 1;
        Ok::<_, String>(s)
    };
    let (mut naive, mut ours) = (Vec::new(), Vec::new());
    for depth in [4, 8, 16, 64] {
        let mut scene = demo()?;
        scene.settings.max_depth = depth;
        let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
        let tree: u64 = per_pixel(&scene, |r| split_rays(&scene, &bvh, &r, 0))
            .into_iter()
            .sum();
        let mut session = RenderSession::new(scene)?;
        let rays = session.run_pass(&|| false).ok_or("cancelled")?.rays;
        let camera = rays.camera as f64;
        naive.push(format!("{:.1}", tree as f64 / camera));
        ours.push(format!(
            "{:.2}",
            (rays.camera + rays.reflection + rays.transmission) as f64 / camera
        ));
    }
    Ok(Row {
        method: "recursion through glass",
        regime: "camera, reflection and transmission rays per camera ray, demo scene, max_depth \
                 4 / 8 / 16 / 64"
            .into(),
        naive: format!("both branches at every glass hit: {}", naive.join(" / ")),
        ours: format!(
            "both at the first hit, one chosen by weight below it: {}",
            ours.join(" / ")
        ),
    })
}

/// Rays in the tree below `ray` when every dielectric hit follows both branches.
fn split_rays(scene: &Scene, bvh: &Bvh, ray: &Ray, depth: u32) -> u64 {
    let Some(hit) = bvh.intersect(ray, f32::INFINITY, &scene.attributes) else {
        return 1;
    };
    let m = &scene.materials[hit.material as usize];
    if depth >= scene.settings.max_depth {
        return 1;
    }
    let mut n = 1;
    let eta = if hit.front_face { m.ior } else { 1.0 / m.ior };
    let refracted = (m.transmit > 0.0)
        .then(|| dielectric(ray.dir, hit.normal, eta).refracted)
        .flatten();
    if m.reflect > 0.0 || m.transmit > 0.0 {
        let r = hit.spawn(mirror(ray.dir, hit.normal));
        n += split_rays(scene, bvh, &r, depth + 1);
    }
    if let Some(dir) = refracted {
        n += split_rays(scene, bvh, &hit.spawn(dir), depth + 1);
    }
    n
}

/// Plain dart throwing at a fixed distance, `factor` of the hexagonal-packing distance
/// for `n` points, stopped after as many consecutive misses as penumbra allows: the points
/// placed, the darts thrown and the seconds taken.
fn dart_throwing(n: usize, factor: f32) -> (usize, u64, f64) {
    use penumbra::sampling::{poisson::torus_distance, rng};
    let r = factor * (2.0 / (3f32.sqrt() * n as f32)).sqrt();
    let start = std::time::Instant::now();
    let mut points: Vec<Point2> = Vec::new();
    let (mut misses, mut dart) = (0, 0u64);
    while points.len() < n && misses < 30 * n {
        let p = Point2::from(rng::unit_pair(rng::hash_with(7, dart)));
        dart += 1;
        if points.iter().all(|q| torus_distance(p, *q) >= r) {
            points.push(p);
            misses = 0;
        } else {
            misses += 1;
        }
    }
    (points.len(), dart, start.elapsed().as_secs_f64())
}

/// Poisson-disk patterns of the largest size: plain dart throwing at a fixed distance
/// against penumbra's, which relaxes the distance when darts keep missing.
fn poisson_cap(_: &Path) -> Result<Row, String> {
    let n = MAX_POINTS;
    let r = 0.75 * (2.0 / (3f32.sqrt() * n as f32)).sqrt();
    let start = std::time::Instant::now();
    let ours = Pattern::new(n, 7);
    let ours_time = start.elapsed().as_secs_f64();
    let plain = [0.75, 0.8].map(|f| {
        let (placed, darts, seconds) = dart_throwing(n, f);
        format!("{f}: {placed} points, {darts} darts, {seconds:.1} s")
    });
    Ok(Row {
        method: "Poisson-disk dart throwing",
        regime: format!(
            "the largest pattern, {n} points, at 0.75 and 0.8 of the hexagonal-packing \
             distance (random dart throwing jams near 0.78)"
        ),
        naive: format!(
            "a fixed distance, brute-force test: {}; without a cap on misses the second \
             never ends",
            plain.join("; ")
        ),
        ours: format!(
            "a grid of cells, the distance relaxed by 10% after {} misses in a row: {} \
             points at {:.2} of 0.75 in {ours_time:.2} s; more samples than {n} reuse the \
             pattern, shifted anew",
            30 * n,
            ours.points.len(),
            ours.min_distance / r
        ),
    })
}

/// The even/odd estimate of the error against the true error, at 2, 8 and 64 passes.
fn two_buffer_estimate(_: &Path) -> Result<Row, String> {
    let at = |sampler: SamplerKind, samples: u32, seed: u64| {
        let mut s = variant("limits.toml", |t| {
            set(t, "render.width", 64i64);
            set(t, "render.height", 48i64);
        });
        if let Ok(s) = &mut s {
            s.settings.sampler = sampler;
            s.settings.samples = samples;
            s.settings.seed = seed;
        }
        render(s?)
    };
    let (reference, _, _) = at(SamplerKind::Random, 4096, 99)?;
    let mut cells = Vec::new();
    for kind in [SamplerKind::Random, SamplerKind::Jittered] {
        let mut ratios = Vec::new();
        for n in [2, 8, 64] {
            let (img, film, _) = at(kind, n, 1)?;
            let truth = luminance_rmse(&img, &reference);
            let estimate = film.estimated_rmse().unwrap_or(f64::NAN);
            ratios.push(format!("{:.2}", estimate / truth));
        }
        cells.push(format!("{}: {}", kind.name(), ratios.join(" / ")));
    }
    Ok(Row {
        method: "the error estimate",
        regime: "half the RMS difference of the even and odd passes over the true RMSE \
                 (against 4096 samples), at 2 / 8 / 64 passes"
            .into(),
        naive: "none: a reference image is needed".into(),
        ours: format!(
            "{}: each half of the passes follows a pattern of its own, so the halves are \
             independent (with one jittered pattern for both: 1.09 / 1.32 / 1.67)",
            cells.join("; ")
        ),
    })
}

/// The mean of 2^26 samples in [0, 20): a running f32 sum against the film's fixed-point sums.
fn film_precision(_: &Path) -> Result<Row, String> {
    let n = 1u32 << 26;
    let sample = |i: u32| 20.0 * penumbra::sampling::rng::unit_f32(i as u64 * 0x9E37_79B9);
    let exact = (0..n).map(|i| sample(i) as f64).sum::<f64>() / n as f64;
    let naive = (0..n).fold(0.0f32, |s, i| s + sample(i)) / n as f32;
    let mut film = Film::new(1, 1)?;
    for i in 0..n {
        film.add_pass(&[Rgb::splat(sample(i))]);
    }
    let ours = film.resolve()[0].x;
    let err = |v: f32| format!("{:.1e}", (v as f64 / exact - 1.0).abs());
    Ok(Row {
        method: "accumulating samples",
        regime: "the mean of 2^26 samples in [0, 20): relative error".into(),
        naive: format!("a running f32 sum: {}", err(naive)),
        ours: format!("fixed-point sums per pixel: {}", err(ours)),
    })
}
