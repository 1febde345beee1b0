//! The scene file format (TOML) and its validation into a [`Scene`].
//!
//! The schema below is the contract; unknown keys are errors (with the nearest known key
//! suggested), and every error names `file:line:col`. Paths are relative to the scene file.
//! ```toml
//! [render]                 # optional; every key has a default
//! width = 640              # pixels (default 640)
//! height = 480             # pixels (default 480)
//! samples = 16             # samples per pixel = progressive passes (default 16)
//! sampler = "jittered"     # jittered | random (default jittered)
//! max_depth = 5            # reflection recursion limit (default 5)
//! reflection_rays = 1      # reflection (and transmission) rays at the first hit (1..64)
//! shadow_rays = 1          # shadow rays per light at the first hit (1..64)
//! light_sampling = "cone"  # cone (default) | surface: how shadow rays pick a light point
//! glossy_lights = "reflection"  # reflection (default) | mis: how glossy lobes find lights
//! background = [0.02, 0.02, 0.03]  # radiance of escaping rays (default black)
//! ambient = [0.0, 0.0, 0.0]        # constant ambient radiance on diffuse surfaces
//! seed = 0
//! adaptive = false         # true: later passes skip pixels by their noise (`adaptive`)
//! error_estimate = true    # false: one pattern over all passes, lower error, no estimate
//!
//! [camera]
//! eye = [0.0, 1.5, 6.0]
//! look_at = [0.0, 0.8, 0.0]
//! up = [0.0, 1.0, 0.0]     # default +y
//! fov = 40.0               # vertical field of view, degrees, in (0, 180) (default 40)
//!
//! [materials.floor]        # a material with no weight given is fully diffuse
//! color = [0.8, 0.8, 0.8]  # linear RGB in [0, 1] (default 0.8 grey)
//! diffuse = 1.0            # Lambertian weight
//! reflect = 0.0            # glossy reflection weight; diffuse + reflect <= 1
//! spread = 0.0             # reflection cone half-angle, radians, in [0, pi/2]
//!
//! [[lights]]               # see `light`
//! [[spheres]]              # center, radius (0 = empty, skipped), material
//! [[triangles]]            # vertices = [[x,y,z] x 3], counter-clockwise front; material
//! ```

use super::{MaterialId, RenderSettings, Scene, Source};
use crate::camera::Camera;
use crate::color::Rgb;
use crate::geometry::{mesh, Primitive, Shape, Sphere, Triangle, TriangleAttributes};
use crate::integrator::GlossyLights;
use crate::light::{LightSampling, SphereLight};
use crate::material::{Material, Spread, TextureId};
use crate::math::{Dir3, Point2, Point3};
use crate::ranges::{Bound, Count};
use crate::sampling::SamplerKind;
use crate::texture::Texture;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use toml::Spanned;

/// Coordinates beyond this magnitude are refused: the squared lengths of edge cross
/// products (up to `(2e9)^4 = 1.6e37`) must stay below `f32::MAX = 3.4e38`.
pub const MAX_COORDINATE: f32 = 1e9;

/// A scene file that cannot be used, with where and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneError {
    /// The scene file.
    pub path: PathBuf,
    /// 1-based line and column, where the problem has a place in the file.
    pub location: Location,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.location {
            Some((line, col)) => {
                write!(f, "{}:{line}:{col}: {}", self.path.display(), self.message)
            }
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

impl std::error::Error for SceneError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileScene {
    render: Option<Spanned<FileRender>>,
    camera: Spanned<FileCamera>,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<FileMaterial>>,
    #[serde(default)]
    lights: Vec<Spanned<FileLight>>,
    #[serde(default)]
    spheres: Vec<Spanned<FileSphere>>,
    #[serde(default)]
    triangles: Vec<Spanned<FileTriangle>>,
    #[serde(default)]
    meshes: Vec<Spanned<FileMesh>>,
}

type Num = Spanned<f32>;
type Vec3 = Spanned<[f32; 3]>;
type Int = Spanned<i64>;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct FileRender {
    width: Option<Int>,
    height: Option<Int>,
    samples: Option<Int>,
    sampler: Option<Spanned<String>>,
    max_depth: Option<Int>,
    reflection_rays: Option<Int>,
    shadow_rays: Option<Int>,
    light_sampling: Option<Spanned<String>>,
    glossy_lights: Option<Spanned<String>>,
    background: Option<Vec3>,
    ambient: Option<Vec3>,
    seed: Option<Int>,
    adaptive: Option<bool>,
    error_estimate: Option<Spanned<bool>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCamera {
    eye: Vec3,
    look_at: Vec3,
    up: Option<Vec3>,
    fov: Option<Num>,
    aperture: Option<Num>,
    focus_distance: Option<Num>,
    shutter: Option<Spanned<[f32; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileMaterial {
    color: Option<Vec3>,
    texture: Option<Spanned<String>>,
    diffuse: Option<Num>,
    reflect: Option<Num>,
    transmit: Option<Num>,
    ior: Option<Num>,
    spread: Option<Num>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLight {
    name: Option<Spanned<String>>,
    center: Vec3,
    radius: Option<Num>,
    color: Option<Vec3>,
    intensity: Num,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSphere {
    center: Vec3,
    radius: Num,
    material: Spanned<String>,
    velocity: Option<Vec3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileTriangle {
    vertices: Spanned<[[f32; 3]; 3]>,
    material: Spanned<String>,
    uvs: Option<Spanned<[[f32; 2]; 3]>>,
    normals: Option<Spanned<[[f32; 3]; 3]>>,
    velocity: Option<Vec3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileMesh {
    file: Spanned<String>,
    material: Spanned<String>,
    scale: Option<Num>,
    rotate: Option<Vec3>,
    translate: Option<Vec3>,
    velocity: Option<Vec3>,
}

/// The largest scene file read. Geometry of any size belongs in meshes.
pub const MAX_SCENE_BYTES: u64 = 64 << 20;

/// Reads and validates the scene file at `path`.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let fail = |location, message| SceneError {
        path: path.to_path_buf(),
        location,
        message,
    };
    let bytes = crate::files::read_bounded(path, MAX_SCENE_BYTES, "scene file")
        .map_err(|e| fail(None, e))?;
    let src = decode_text(&bytes).map_err(|(at, e)| fail(at, e))?;
    parse_source(src, Source::new(path, &bytes))
}

/// A 1-based (line, column), where a problem has one.
type Location = Option<(usize, usize)>;

/// The file's text, or where and why it is not UTF-8 (UTF-16 files are named as such).
fn decode_text(bytes: &[u8]) -> Result<&str, (Location, String)> {
    let utf16 = |order: &str| {
        Err((
            None,
            format!("the scene file is UTF-16 ({order}); save it as UTF-8"),
        ))
    };
    match bytes {
        [0xFF, 0xFE, ..] => return utf16("little-endian"),
        [0xFE, 0xFF, ..] => return utf16("big-endian"),
        [a, 0, ..] if *a != 0 => return utf16("little-endian, no byte order mark"),
        [0, b, ..] if *b != 0 => return utf16("big-endian, no byte order mark"),
        _ => {}
    }
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
        let line_start = good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let col = String::from_utf8_lossy(&good[line_start..]).chars().count() + 1;
        (
            Some((line, col)),
            format!(
                "invalid UTF-8 (byte 0x{:02X} at offset {}); save the scene file as UTF-8",
                bytes[e.valid_up_to()],
                e.valid_up_to()
            ),
        )
    })
}

/// Validates scene source `src`; `path` names it in errors and gives the scene its name.
pub fn parse(src: &str, path: &Path) -> Result<Scene, SceneError> {
    parse_source(src, Source::new(path, src.as_bytes()))
}

/// Validates `src`, the text of the scene file `file` records.
fn parse_source(src: &str, file: Source) -> Result<Scene, SceneError> {
    let src = src.strip_prefix('\u{feff}').unwrap_or(src);
    let ctx = Ctx {
        path: &file.path,
        src,
    };
    let parsed: FileScene = toml::from_str(src).map_err(|e| ctx.toml_error(&e))?;
    ctx.build(parsed, file.clone())
}

/// The file being validated, for turning byte spans into `line:col` errors.
struct Ctx<'a> {
    path: &'a Path,
    src: &'a str,
}

impl Ctx<'_> {
    fn error(&self, span: Range<usize>, message: String) -> SceneError {
        let before = &self.src[..span.start.min(self.src.len())];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        SceneError {
            path: self.path.to_path_buf(),
            location: Some((line, col)),
            message,
        }
    }

    fn toml_error(&self, e: &toml::de::Error) -> SceneError {
        let raw = e.message().trim();
        let message = match e.span() {
            Some(span) if raw == "duplicate key" => {
                let key = self.src.get(span.clone()).unwrap_or("?").trim();
                format!(
                    "duplicate key `{key}`: {}.{key} is set twice",
                    self.field_at(span.start)
                )
            }
            Some(span) if !raw.starts_with("unknown field") => {
                format!("{}: {}", self.field_at(span.start), plain_words(raw))
            }
            _ => with_suggestion(raw),
        };
        match e.span() {
            Some(span) => self.error(span, message),
            None => SceneError {
                path: self.path.to_path_buf(),
                location: None,
                message,
            },
        }
    }

    /// The source text at `span`, noting a number too large for single precision (which
    /// the parser turns into infinity, so the value alone cannot say what was written).
    fn shown(&self, span: Range<usize>) -> String {
        let text = self.src.get(span).unwrap_or("?").trim();
        let overflows = text
            .split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
            .filter_map(|t| t.replace('_', "").parse::<f64>().ok())
            .any(|v| v.is_finite() && v.abs() > f32::MAX as f64);
        if overflows {
            format!("{text}, beyond single precision (±{})", fmt_limit(f32::MAX))
        } else {
            text.to_string()
        }
    }

    /// The dotted name of the key whose value is at byte `offset`, in the user's words:
    /// `camera.fov`, `spheres[2].radius`; the table's name for a table itself.
    fn field_at(&self, offset: usize) -> String {
        let before = &self.src[..offset.min(self.src.len())];
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let key = before[line_start..]
            .split_once('=')
            .map(|(k, _)| k.trim().trim_matches('"').to_string());
        let line_end = self.src[line_start..]
            .find('\n')
            .map_or(self.src.len(), |i| line_start + i);
        let header = self.src[..line_end]
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('['));
        let table = header.map(|h| {
            let name = h
                .trim_start_matches('[')
                .split(']')
                .next()
                .unwrap_or("")
                .trim();
            if h.starts_with("[[") {
                let count = self.src[..line_end].matches(&format!("[[{name}]]")).count();
                format!("{name}[{}]", count.saturating_sub(1))
            } else {
                name.to_string()
            }
        });
        match (table, key) {
            (Some(t), Some(k)) => format!("{t}.{k}"),
            (Some(t), None) => t,
            (None, Some(k)) => k,
            (None, None) => "the scene".to_string(),
        }
    }

    fn build(&self, file: FileScene, scene_file: Source) -> Result<Scene, SceneError> {
        let settings = self.settings(file.render.map(Spanned::into_inner).unwrap_or_default())?;
        let camera = self.camera(&file.camera)?;
        let material_names: Vec<String> = file.materials.keys().cloned().collect();
        let mut textures = Textures::default();
        let materials = file
            .materials
            .iter()
            .map(|(name, m)| self.material(name, m.get_ref(), &mut textures))
            .collect::<Result<Vec<_>, _>>()?;
        let lights = file
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| self.light(i, l.get_ref()))
            .collect::<Result<Vec<_>, _>>()?;
        let light_names = self.light_names(&file.lights)?;
        let mut geometry = Geometry::default();
        for (i, s) in file.spheres.iter().enumerate() {
            self.sphere(
                &format!("spheres[{i}]"),
                s.get_ref(),
                &material_names,
                &mut geometry,
            )?;
        }
        for (i, t) in file.triangles.iter().enumerate() {
            self.triangle(
                &format!("triangles[{i}]"),
                t.get_ref(),
                &material_names,
                &mut geometry,
            )?;
        }
        for (i, m) in file.meshes.iter().enumerate() {
            self.mesh(
                &format!("meshes[{i}]"),
                m.get_ref(),
                &material_names,
                &mut geometry,
            )?;
        }
        let warnings = geometry.warnings();
        let sources = std::iter::once(scene_file)
            .chain(textures.sources)
            .chain(geometry.meshes)
            .collect();
        Ok(Scene {
            name: self
                .path
                .file_stem()
                .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned()),
            settings,
            camera,
            materials,
            material_names,
            textures: Arc::new(textures.list),
            lights,
            light_names,
            primitives: Arc::new(geometry.primitives),
            attributes: Arc::new(geometry.attributes),
            warnings,
            sources,
        })
    }

    fn sphere(
        &self,
        field: &str,
        s: &FileSphere,
        names: &[String],
        g: &mut Geometry,
    ) -> Result<(), SceneError> {
        let sphere = Sphere {
            center: self.point(&s.center, &format!("{field}.center"))?,
            radius: self.bounded(&s.radius, Bound::LENGTH, &format!("{field}.radius"))?,
        };
        let material = self.material_id(names, &s.material, field)?;
        let velocity = self.velocity(s.velocity.as_ref(), field)?;
        if sphere.radius == 0.0 {
            g.empty_spheres += 1;
            return Ok(());
        }
        let shape = match velocity {
            Some(v) => Shape::MovingSphere(sphere, v),
            None => Shape::Sphere(sphere),
        };
        g.primitives.push(Primitive::new(shape, material));
        Ok(())
    }

    fn triangle(
        &self,
        field: &str,
        t: &FileTriangle,
        names: &[String],
        g: &mut Geometry,
    ) -> Result<(), SceneError> {
        let verts = t.vertices.get_ref();
        for v in verts {
            self.check_point(v, &t.vertices, &format!("{field}.vertices"))?;
        }
        let material = self.material_id(names, &t.material, field)?;
        let velocity = self.velocity(t.velocity.as_ref(), field)?;
        let uvs = match &t.uvs {
            Some(uv)
                if uv
                    .get_ref()
                    .iter()
                    .flatten()
                    .all(|x| x.abs() <= crate::texture::MAX_UV) =>
            {
                Some(uv.get_ref().map(Point2::from))
            }
            Some(uv) => {
                return Err(self.error(
                    uv.span(),
                    format!(
                        "{field}.uvs: must be finite numbers within ±{:e}",
                        crate::texture::MAX_UV
                    ),
                ))
            }
            None => None,
        };
        let normals = match &t.normals {
            Some(n) => {
                let ns = n.get_ref().map(|v| Dir3::from(v).normalize_or_zero());
                if ns.iter().any(|v| *v == Dir3::ZERO || !v.is_finite()) {
                    return Err(self.error(
                        n.span(),
                        format!("{field}.normals: every normal must be finite and non-zero"),
                    ));
                }
                Some(ns)
            }
            None => None,
        };
        g.push_triangle(
            verts.map(Point3::from),
            material,
            velocity,
            TriangleAttributes { uvs, normals },
        );
        Ok(())
    }

    fn mesh(
        &self,
        field: &str,
        m: &FileMesh,
        names: &[String],
        g: &mut Geometry,
    ) -> Result<(), SceneError> {
        let material = self.material_id(names, &m.material, field)?;
        let velocity = self.velocity(m.velocity.as_ref(), field)?;
        let scale = match &m.scale {
            Some(s) if *s.get_ref() > 0.0 && s.get_ref().is_finite() => *s.get_ref(),
            Some(s) => {
                return Err(self.error(
                    s.span(),
                    format!(
                        "{field}.scale: must be a positive number, got {}",
                        self.shown(s.span())
                    ),
                ))
            }
            None => 1.0,
        };
        let rotate = match &m.rotate {
            Some(r) => self.point(r, &format!("{field}.rotate"))?,
            None => Point3::ZERO,
        };
        let translate = match &m.translate {
            Some(t) => self.point(t, &format!("{field}.translate"))?,
            None => Point3::ZERO,
        };
        let path = self.resolve(m.file.get_ref());
        let (obj, source) = mesh::load_obj(&path)
            .map_err(|e| self.error(m.file.span(), format!("{field}.file: {e}")))?;
        g.meshes.push(source);
        // Scale, then rotate about x, y, z in turn, then translate.
        let r = glam::Mat3::from_euler(
            glam::EulerRot::ZYX,
            rotate.z.to_radians(),
            rotate.y.to_radians(),
            rotate.x.to_radians(),
        );
        let positions: Vec<Point3> = obj
            .positions
            .iter()
            .map(|p| r * (*p * scale) + translate)
            .collect();
        if let Some(p) = positions
            .iter()
            .find(|p| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE)
        {
            return Err(self.error(
                m.file.span(),
                format!("{field}: a transformed vertex {p} is beyond ±{MAX_COORDINATE:e}"),
            ));
        }
        let normals: Vec<Dir3> = obj.normals.iter().map(|n| r * *n).collect();
        for tri in &obj.triangles {
            let uvs = tri
                .iter()
                .map(|c| c.t.map(|t| obj.uvs[t as usize]))
                .collect::<Option<Vec<_>>>();
            let ns = tri
                .iter()
                .map(|c| c.n.map(|n| normals[n as usize]))
                .collect::<Option<Vec<_>>>();
            let attributes = TriangleAttributes {
                uvs: uvs.map(|u| [u[0], u[1], u[2]]),
                normals: ns
                    .filter(|n| n.iter().all(|v| *v != Dir3::ZERO))
                    .map(|n| [n[0], n[1], n[2]]),
            };
            g.push_triangle(
                tri.map(|c| positions[c.p as usize]),
                material,
                velocity,
                attributes,
            );
        }
        Ok(())
    }

    /// A path in the scene file, relative to the scene file's directory.
    fn resolve(&self, relative: &str) -> PathBuf {
        self.path.parent().unwrap_or(Path::new("")).join(relative)
    }

    /// A velocity, or `None` for a static primitive (absent or zero).
    fn velocity(&self, v: Option<&Vec3>, field: &str) -> Result<Option<Dir3>, SceneError> {
        let Some(v) = v else { return Ok(None) };
        let velocity = self.point(v, &format!("{field}.velocity"))?;
        Ok((velocity != Dir3::ZERO).then_some(velocity))
    }

    fn settings(&self, r: FileRender) -> Result<RenderSettings, SceneError> {
        let width = self.int(r.width.as_ref(), 640, 1, u32::MAX as i64, "render.width")? as u32;
        let height = self.int(r.height.as_ref(), 480, 1, u32::MAX as i64, "render.height")? as u32;
        if let Err(msg) = RenderSettings::check_size(width, height) {
            let span = r
                .width
                .as_ref()
                .or(r.height.as_ref())
                .map_or(0..0, Spanned::span);
            return Err(self.error(span, format!("render: {msg}")));
        }
        let sampler = match &r.sampler {
            None => SamplerKind::default(),
            Some(s) => SamplerKind::from_name(s.get_ref()).ok_or_else(|| {
                let names: Vec<&str> = SamplerKind::ALL.iter().map(|(_, n)| *n).collect();
                self.error(
                    s.span(),
                    format!(
                        "render.sampler: unknown sampler `{}`; known: {}",
                        s.get_ref(),
                        names.join(", ")
                    ),
                )
            })?,
        };
        let light_sampling = match &r.light_sampling {
            None => LightSampling::default(),
            Some(s) => LightSampling::from_name(s.get_ref()).ok_or_else(|| {
                self.error(
                    s.span(),
                    format!(
                        "render.light_sampling: unknown method `{}`; known: cone, surface",
                        s.get_ref()
                    ),
                )
            })?,
        };
        let glossy_lights = match &r.glossy_lights {
            None => GlossyLights::default(),
            Some(s) => GlossyLights::from_name(s.get_ref()).ok_or_else(|| {
                self.error(
                    s.span(),
                    format!(
                        "render.glossy_lights: unknown method `{}`; known: reflection, mis",
                        s.get_ref()
                    ),
                )
            })?,
        };
        let adaptive = r.adaptive.unwrap_or(false);
        let error_estimate = r.error_estimate.as_ref().is_none_or(|e| *e.get_ref());
        if adaptive && !error_estimate {
            let span = r.error_estimate.as_ref().map_or(0..0, Spanned::span);
            return Err(self.error(
                span,
                "render.error_estimate: adaptive sampling (render.adaptive = true) plans by the error estimate, so it cannot be false".into(),
            ));
        }
        Ok(RenderSettings {
            light_sampling,
            glossy_lights,
            isolate: None,
            width,
            height,
            samples: self.count(r.samples.as_ref(), 16, Count::SAMPLES, "render.samples")?,
            sampler,
            max_depth: self.count(r.max_depth.as_ref(), 5, Count::DEPTH, "render.max_depth")?,
            reflection_rays: self.count(
                r.reflection_rays.as_ref(),
                1,
                Count::RAYS_PER_HIT,
                "render.reflection_rays",
            )?,
            shadow_rays: self.count(
                r.shadow_rays.as_ref(),
                1,
                Count::RAYS_PER_HIT,
                "render.shadow_rays",
            )?,
            background: self.color(r.background.as_ref(), 0.0, f32::MAX, "render.background")?,
            ambient: self.color(r.ambient.as_ref(), 0.0, f32::MAX, "render.ambient")?,
            seed: self.int(r.seed.as_ref(), 0, 0, i64::MAX, "render.seed")? as u64,
            adaptive,
            error_estimate,
        })
    }

    fn camera(&self, c: &Spanned<FileCamera>) -> Result<Camera, SceneError> {
        let cam = c.get_ref();
        let eye = self.point(&cam.eye, "camera.eye")?;
        let look_at = self.point(&cam.look_at, "camera.look_at")?;
        let forward = look_at - eye;
        if forward.length_squared() < f32::MIN_POSITIVE {
            return Err(self.error(
                cam.look_at.span(),
                "camera.look_at: must differ from camera.eye".into(),
            ));
        }
        let up = match &cam.up {
            None => Dir3::Y,
            Some(u) => {
                let up: Dir3 = self.point(u, "camera.up")?;
                if up.length_squared() < f32::MIN_POSITIVE {
                    return Err(
                        self.error(u.span(), "camera.up: must not be the zero vector".into())
                    );
                }
                if forward.normalize().cross(up.normalize()).length() < 1e-6 {
                    return Err(self.error(
                        u.span(),
                        "camera.up: is parallel to the view direction (look_at - eye)".into(),
                    ));
                }
                up
            }
        };
        let fov = match &cam.fov {
            None => 40.0,
            Some(f) => {
                let v = *f.get_ref();
                if !(v > 0.0 && v < 180.0) {
                    return Err(self.error(
                        f.span(),
                        format!(
                            "camera.fov: must be in (0, 180) degrees, got {}",
                            self.shown(f.span())
                        ),
                    ));
                }
                v
            }
        };
        let mut camera = Camera::new(eye, look_at, up, fov);
        if let Some(a) = &cam.aperture {
            camera.aperture = self.bounded(a, Bound::LENGTH, "camera.aperture")?;
        }
        if let Some(f) = &cam.focus_distance {
            camera.focus_distance =
                self.at_least(f, 0.0, MAX_COORDINATE, "camera.focus_distance")?;
            if camera.focus_distance == 0.0 {
                return Err(self.error(
                    f.span(),
                    "camera.focus_distance: must be greater than 0".into(),
                ));
            }
        }
        if let Some(sh) = &cam.shutter {
            let [open, close] = *sh.get_ref();
            if !(open.is_finite() && close.is_finite() && open <= close) {
                return Err(self.error(sh.span(), format!("camera.shutter: must be [open, close] with open <= close, got [{open}, {close}]")));
            }
            camera.shutter = [open, close];
        }
        Ok(camera)
    }

    fn material(
        &self,
        name: &str,
        m: &FileMaterial,
        textures: &mut Textures,
    ) -> Result<Material, SceneError> {
        let field = format!("materials.{name}");
        let color = self.color(m.color.as_ref(), 0.8, 1.0, &format!("{field}.color"))?;
        let weight = |w: &Option<Num>, key: &str| match w {
            None => Ok(None),
            Some(w) => self
                .at_least(w, 0.0, 1.0, &format!("{field}.{key}"))
                .map(Some),
        };
        let (diffuse, reflect, transmit) = match (
            weight(&m.diffuse, "diffuse")?,
            weight(&m.reflect, "reflect")?,
            weight(&m.transmit, "transmit")?,
        ) {
            (None, None, None) => (1.0, 0.0, 0.0),
            (d, r, t) => (d.unwrap_or(0.0), r.unwrap_or(0.0), t.unwrap_or(0.0)),
        };
        let total = diffuse + reflect + transmit;
        if total > 1.0 + 1e-6 {
            let span = [&m.transmit, &m.reflect, &m.diffuse]
                .iter()
                .find_map(|w| w.as_ref())
                .map_or(0..0, Spanned::span);
            return Err(self.error(
                span,
                format!("{field}: diffuse + reflect + transmit = {total} is over 1, so the surface would create energy"),
            ));
        }
        let spread = match &m.spread {
            None => 0.0,
            Some(s) => self.bounded(s, Bound::SPREAD, &format!("{field}.spread"))?,
        };
        let ior = match &m.ior {
            None => 1.5,
            Some(i) => self.at_least(i, 1e-3, 100.0, &format!("{field}.ior"))?,
        };
        let texture = match &m.texture {
            None => None,
            Some(t) => {
                let path = self.resolve(t.get_ref());
                Some(textures.load(&path).map_err(|e| {
                    self.error(
                        t.span(),
                        format!("{field}.texture: cannot load `{}`: {e}", path.display()),
                    )
                })?)
            }
        };
        Ok(Material {
            color,
            texture,
            diffuse,
            reflect,
            transmit,
            ior,
            spread: Spread::new(spread),
        })
    }

    /// Each light's name: its `name`, else its position from 1; no two alike, so the
    /// previewer can follow a light by it when the file changes.
    fn light_names(&self, lights: &[Spanned<FileLight>]) -> Result<Vec<String>, SceneError> {
        let mut names: Vec<String> = Vec::with_capacity(lights.len());
        for (i, l) in lights.iter().enumerate() {
            let name = match &l.get_ref().name {
                Some(n) if n.get_ref().trim().is_empty() => {
                    return Err(
                        self.error(n.span(), format!("lights[{i}].name: must not be empty"))
                    );
                }
                Some(n) => n.get_ref().clone(),
                None => (i + 1).to_string(),
            };
            if let Some(j) = names.iter().position(|m| *m == name) {
                let span = l
                    .get_ref()
                    .name
                    .as_ref()
                    .map_or_else(|| l.span(), Spanned::span);
                return Err(self.error(
                    span,
                    format!("lights[{i}].name: `{name}` is already the name of lights[{j}]; light names must differ (an unnamed light is named by its position from 1)"),
                ));
            }
            names.push(name);
        }
        Ok(names)
    }

    fn light(&self, i: usize, l: &FileLight) -> Result<SphereLight, SceneError> {
        let field = format!("lights[{i}]");
        let radius = match &l.radius {
            None => 0.0,
            Some(r) => self.bounded(r, Bound::LENGTH, &format!("{field}.radius"))?,
        };
        let color = self.color(l.color.as_ref(), 1.0, f32::MAX, &format!("{field}.color"))?;
        let intensity =
            self.at_least(&l.intensity, 0.0, f32::MAX, &format!("{field}.intensity"))?;
        let light = SphereLight {
            center: self.point(&l.center, &format!("{field}.center"))?,
            radius,
            intensity: color * intensity,
        };
        // The inputs can each be in range while what the renderer derives from them is not.
        if !light.intensity.is_finite() {
            return Err(self.error(
                l.intensity.span(),
                format!("{field}: color x intensity overflows single precision (beyond {}); lower one of them", fmt_limit(f32::MAX)),
            ));
        }
        if radius > 0.0 && !light.surface_radiance().is_finite() {
            return Err(self.error(
                l.radius.as_ref().map_or(0..0, Spanned::span),
                format!("{field}.radius: the emitted radiance color x intensity / (pi radius^2) overflows single precision at radius {radius}; raise the radius or use 0 for a point light"),
            ));
        }
        Ok(light)
    }

    fn material_id(
        &self,
        names: &[String],
        name: &Spanned<String>,
        field: &str,
    ) -> Result<MaterialId, SceneError> {
        let wanted = name.get_ref();
        names
            .iter()
            .position(|n| n == wanted)
            .map(|i| i as MaterialId)
            .ok_or_else(|| {
                let hint = nearest(wanted, names.iter().map(String::as_str))
                    .map_or_else(String::new, |n| format!("; did you mean `{n}`?"));
                let known = if names.is_empty() {
                    "none defined".to_string()
                } else {
                    names.join(", ")
                };
                self.error(
                    name.span(),
                    format!("{field}.material: unknown material `{wanted}` (known: {known}){hint}"),
                )
            })
    }

    fn int(
        &self,
        v: Option<&Int>,
        default: i64,
        min: i64,
        max: i64,
        field: &str,
    ) -> Result<i64, SceneError> {
        let Some(v) = v else { return Ok(default) };
        let x = *v.get_ref();
        if x < min || x > max {
            return Err(self.error(
                v.span(),
                format!("{field}: must be in [{min}, {max}], got {x}"),
            ));
        }
        Ok(x)
    }

    /// A count within one of the [`Count`] ranges, or `default` when absent.
    fn count(
        &self,
        v: Option<&Int>,
        default: u32,
        range: Count,
        field: &str,
    ) -> Result<u32, SceneError> {
        let (min, max) = (range.min as i64, range.max as i64);
        Ok(self.int(v, default as i64, min, max, field)? as u32)
    }

    /// A number within one of the [`Bound`] ranges.
    fn bounded(&self, v: &Num, range: Bound, field: &str) -> Result<f32, SceneError> {
        self.at_least(v, range.min, range.max, field)
    }

    fn at_least(&self, v: &Num, min: f32, max: f32, field: &str) -> Result<f32, SceneError> {
        let x = *v.get_ref();
        if !(x >= min && x <= max) {
            return Err(self.error(
                v.span(),
                format!(
                    "{field}: must be a number in [{}, {}], got {}",
                    fmt_limit(min),
                    fmt_limit(max),
                    self.shown(v.span())
                ),
            ));
        }
        Ok(x)
    }

    fn color(
        &self,
        v: Option<&Vec3>,
        default: f32,
        max: f32,
        field: &str,
    ) -> Result<Rgb, SceneError> {
        let Some(v) = v else {
            return Ok(Rgb::splat(default));
        };
        let c = v.get_ref();
        if !c.iter().all(|&x| x >= 0.0 && x <= max) {
            return Err(self.error(
                v.span(),
                format!(
                    "{field}: every channel must be in [0, {}], got {}",
                    fmt_limit(max),
                    self.shown(v.span())
                ),
            ));
        }
        Ok(Rgb::from(*c))
    }

    fn point(&self, v: &Vec3, field: &str) -> Result<Point3, SceneError> {
        self.check_point(v.get_ref(), v, field)?;
        Ok(Point3::from(*v.get_ref()))
    }

    fn check_point<T>(&self, p: &[f32; 3], at: &Spanned<T>, field: &str) -> Result<(), SceneError> {
        if p.iter().all(|x| x.abs() <= MAX_COORDINATE) {
            return Ok(());
        }
        Err(self.error(
            at.span(),
            format!(
                "{field}: coordinates must be finite and within ±{MAX_COORDINATE:e}, got {}",
                self.shown(at.span())
            ),
        ))
    }
}

/// Textures loaded so far, each file once.
#[derive(Default)]
struct Textures {
    sources: Vec<Source>,
    list: Vec<Texture>,
}

impl Textures {
    fn load(&mut self, path: &Path) -> Result<TextureId, String> {
        if let Some(i) = self.sources.iter().position(|s| s.path == path) {
            return Ok(i as TextureId);
        }
        let (texture, source) = Texture::load(path)?;
        self.list.push(texture);
        self.sources.push(source);
        Ok((self.list.len() - 1) as TextureId)
    }
}

/// Primitives being collected, with counts of what was skipped.
#[derive(Default)]
struct Geometry {
    primitives: Vec<Primitive>,
    attributes: Vec<TriangleAttributes>,
    /// The mesh files read, in order.
    meshes: Vec<Source>,
    empty_spheres: usize,
    degenerate: usize,
}

impl Geometry {
    /// Adds a triangle unless it has zero area, with its attributes if it has any.
    fn push_triangle(
        &mut self,
        v: [Point3; 3],
        material: MaterialId,
        velocity: Option<Dir3>,
        attributes: TriangleAttributes,
    ) {
        let tri = Triangle { v };
        // Below the smallest normal float the normal cannot be normalised reliably.
        if tri.area_vector().length_squared() < f32::MIN_POSITIVE {
            self.degenerate += 1;
            return;
        }
        let shape = match velocity {
            Some(vel) => Shape::MovingTriangle(tri, vel),
            None => Shape::Triangle(tri),
        };
        let mut prim = Primitive::new(shape, material);
        if attributes.uvs.is_some() || attributes.normals.is_some() {
            prim.attributes = self.attributes.len() as u32;
            self.attributes.push(attributes);
        }
        self.primitives.push(prim);
    }

    fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.empty_spheres > 0 {
            w.push(format!(
                "skipped {} sphere(s) of radius 0 (they are empty)",
                self.empty_spheres
            ));
        }
        if self.degenerate > 0 {
            w.push(format!(
                "skipped {} triangle(s) of zero area",
                self.degenerate
            ));
        }
        w
    }
}

/// A limit as a person writes it: `3.4e38` for `f32::MAX`, `1e9`, `1.5707964`.
fn fmt_limit(x: f32) -> String {
    if x == f32::MAX {
        "3.4e38".into()
    } else if x.abs() >= 1e6 {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// serde's type errors in the scene file's words: "expected a number, got a string".
fn plain_words(message: &str) -> String {
    let Some(rest) = message.strip_prefix("invalid type: ") else {
        return message.to_string();
    };
    let Some((got, expected)) = rest.split_once(", expected ") else {
        return message.to_string();
    };
    let expected = match expected {
        "f32" | "f64" => "a number".to_string(),
        "i64" | "i32" | "u32" | "u64" => "an integer".to_string(),
        e if e.starts_with("struct ") || e.starts_with("a map") => "a table".to_string(),
        e if e.starts_with("a sequence") => "an array".to_string(),
        e => e.to_string(),
    };
    let (kind, value) = got.split_once(' ').unwrap_or((got, ""));
    let got = match kind {
        "string" => format!("a string {value}"),
        "integer" => format!("an integer {}", value.trim_matches('`')),
        "floating" => format!(
            "a number {}",
            value.trim_start_matches("point ").trim_matches('`')
        ),
        "boolean" => format!("a boolean {}", value.trim_matches('`')),
        "sequence" => "an array".to_string(),
        "map" => "a table".to_string(),
        _ => got.to_string(),
    };
    format!("expected {expected}, got {}", got.trim_end())
}

/// Adds "did you mean" to serde's unknown-field message, which lists the known fields in
/// backticks after the unknown one.
fn with_suggestion(message: &str) -> String {
    if !message.starts_with("unknown field") {
        return message.to_string();
    }
    let words: Vec<&str> = message.split('`').skip(1).step_by(2).collect();
    match words
        .split_first()
        .and_then(|(bad, known)| nearest(bad, known.iter().copied()))
    {
        Some(n) => format!("{message}; did you mean `{n}`?"),
        None => message.to_string(),
    }
}

/// The candidate closest to `word` by edit distance, if it is close enough to be a typo.
fn nearest<'a>(word: &str, candidates: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, c)| *d <= (c.len().max(word.len()) / 3).max(1))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (diag + (ca != cb) as usize)
                .min(row[j] + 1)
                .min(row[j + 1] + 1);
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[render]
width = 8
height = 6
[camera]
eye = [0, 1, 5]
look_at = [0, 1, 0]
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

    fn err(src: &str) -> String {
        parse(src, Path::new("s.toml")).unwrap_err().to_string()
    }

    #[test]
    fn good_scene_loads_with_defaults() {
        let s = parse(GOOD, Path::new("dir/demo.toml")).unwrap();
        assert_eq!(s.name, "demo");
        assert_eq!(
            (s.settings.width, s.settings.samples, s.settings.max_depth),
            (8, 16, 5)
        );
        assert_eq!(s.primitives.len(), 2);
        let floor = &s.materials[s.material_names.iter().position(|n| n == "floor").unwrap()];
        assert_eq!(
            (floor.diffuse, floor.reflect),
            (1.0, 0.0),
            "no weights: fully diffuse"
        );
        let chrome = &s.materials[s.material_names.iter().position(|n| n == "chrome").unwrap()];
        assert_eq!((chrome.diffuse, chrome.reflect), (0.0, 0.9));
        assert_eq!(s.lights[0].intensity, Rgb::splat(60.0));
    }

    #[test]
    fn errors_carry_line_and_column() {
        let bad = GOOD.replace("radius = 1\n", "radius = -1\n");
        assert_eq!(
            err(&bad),
            "s.toml:19:10: spheres[0].radius: must be a number in [0, 1e9], got -1"
        );
    }

    #[test]
    fn the_error_estimate_is_on_unless_the_file_turns_it_off_and_adaptive_needs_it() {
        assert!(
            parse(GOOD, Path::new("s.toml"))
                .unwrap()
                .settings
                .error_estimate
        );
        let off = GOOD.replace("[render]\n", "[render]\nerror_estimate = false\n");
        assert!(
            !parse(&off, Path::new("s.toml"))
                .unwrap()
                .settings
                .error_estimate
        );
        let both = GOOD.replace(
            "[render]\n",
            "[render]\nadaptive = true\nerror_estimate = false\n",
        );
        assert_eq!(
            err(&both),
            "s.toml:4:18: render.error_estimate: adaptive sampling (render.adaptive = true) plans by the error estimate, so it cannot be false"
        );
        let e = err(&GOOD.replace("[render]\n", "[render]\nerror_estimate = \"no\"\n"));
        assert!(
            e.starts_with("s.toml:3:18: render.error_estimate: expected a boolean"),
            "{e}"
        );
    }

    #[test]
    fn adaptive_sampling_is_off_unless_the_file_asks_and_takes_only_a_boolean() {
        assert!(!parse(GOOD, Path::new("s.toml")).unwrap().settings.adaptive);
        let on = GOOD.replace("[render]\n", "[render]\nadaptive = true\n");
        assert!(parse(&on, Path::new("s.toml")).unwrap().settings.adaptive);
        let e = err(&GOOD.replace("[render]\n", "[render]\nadaptive = 1\n"));
        assert_eq!(
            e,
            "s.toml:3:12: render.adaptive: expected a boolean, got an integer 1"
        );
    }

    #[test]
    fn unknown_keys_suggest_the_nearest() {
        let bad = GOOD.replace("radius = 1\n", "radus = 1\n");
        let e = err(&bad);
        assert!(e.starts_with("s.toml:19:1: unknown field `radus`"), "{e}");
        assert!(e.ends_with("did you mean `radius`?"), "{e}");
    }

    #[test]
    fn unknown_material_suggests_the_nearest() {
        let e = err(&GOOD.replace("\"chrome\"", "\"chrom\""));
        assert!(
            e.contains("unknown material `chrom`") && e.ends_with("did you mean `chrome`?"),
            "{e}"
        );
    }

    #[test]
    fn energy_creating_material_is_refused() {
        let e = err(&GOOD.replace("reflect = 0.9", "reflect = 0.9\ndiffuse = 0.2"));
        assert!(
            e.contains("materials.chrome: diffuse + reflect + transmit = 1.1"),
            "{e}"
        );
    }

    #[test]
    fn camera_checks() {
        assert!(
            err(&GOOD.replace("look_at = [0, 1, 0]", "look_at = [0, 1, 5]"))
                .contains("must differ")
        );
        assert!(
            err(&GOOD.replace("look_at = [0, 1, 0]", "look_at = [0, 1, 0]\nup = [0, 0, 1]"))
                .contains("parallel")
        );
        assert!(
            err(&GOOD.replace("look_at = [0, 1, 0]", "look_at = [0, 1, 0]\nfov = 180"))
                .contains("(0, 180)")
        );
    }

    #[test]
    fn degenerate_input_is_skipped_with_a_warning() {
        let src = GOOD
            .replace("[4, 0, 4]]", "[0, 0, -4]]")
            .replace("radius = 1\n", "radius = 0\n");
        let s = parse(&src, Path::new("s.toml")).unwrap();
        assert!(s.primitives.is_empty());
        assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
    }

    #[test]
    fn nan_and_huge_values_are_refused() {
        assert!(
            err(&GOOD.replace("center = [0, 1, 0]", "center = [nan, 1, 0]"))
                .contains("spheres[0].center")
        );
        assert!(
            err(&GOOD.replace("center = [0, 1, 0]", "center = [1e39, 1, 0]"))
                .contains("spheres[0].center")
        );
        assert!(
            err(&GOOD.replace("width = 8\nheight = 6", "width = 100000\nheight = 100000"))
                .contains("over the limit")
        );
    }

    #[test]
    fn messages_use_the_users_words() {
        let e = err(&GOOD
            .replace("fov = 40", "")
            .replace("look_at = [0, 1, 0]", "look_at = [0, 1, 0]\nfov = \"wide\""));
        assert!(
            e.ends_with("camera.fov: expected a number, got a string \"wide\""),
            "{e}"
        );
        let e = err(&GOOD.replace("radius = 1\n", "radius = 1\nradius = 2\n"));
        assert!(
            e.contains("duplicate key `radius`: spheres[0].radius is set twice"),
            "{e}"
        );
        let e = err(&GOOD.replace("radius = 0.5", "radius = 1e39"));
        assert!(
            e.contains("lights[0].radius: must be a number in [0, 1e9], got 1e39, beyond single precision (±3.4e38)"),
            "{e}"
        );
        let e = err(&GOOD.replace("intensity = 60", "intensity = -1"));
        assert!(e.contains("in [0, 3.4e38], got -1"), "{e}");
        let second = GOOD.replace("material = \"chrome\"\n[[triangles]]", "material = \"chrome\"\n[[spheres]]\ncenter = [0, 0, 0]\nradius = true\nmaterial = \"chrome\"\n[[triangles]]");
        let e = err(&second);
        assert!(
            e.contains("spheres[1].radius: expected a number, got a boolean true"),
            "{e}"
        );
    }

    #[test]
    fn text_that_is_not_utf8_is_named() {
        let e = decode_text(b"\xFF\xFE[\0r\0").unwrap_err();
        assert_eq!(
            e.1,
            "the scene file is UTF-16 (little-endian); save it as UTF-8"
        );
        assert!(decode_text(b"[\0r\0")
            .unwrap_err()
            .1
            .contains("no byte order mark"));
        let e = decode_text(b"[render]\nwidth = \xE9\n").unwrap_err();
        assert_eq!(e.0, Some((2, 9)));
        assert!(
            e.1.contains("invalid UTF-8 (byte 0xE9 at offset 17)"),
            "{}",
            e.1
        );
    }

    #[test]
    fn derived_light_radiance_must_be_finite() {
        let e = err(&GOOD.replace("intensity = 60", "intensity = 3e38\ncolor = [3e38, 1, 1]"));
        assert!(e.contains("lights[0]: color x intensity overflows"), "{e}");
        let e = err(&GOOD.replace("radius = 0.5", "radius = 1e-20"));
        assert!(e.contains("lights[0].radius: the emitted radiance"), "{e}");
        // Radius 0 is a point light: no surface, nothing to overflow.
        assert!(parse(
            &GOOD.replace("radius = 0.5", "radius = 0"),
            Path::new("s.toml")
        )
        .is_ok());
    }

    #[test]
    fn byte_order_mark_is_accepted() {
        assert!(parse(&format!("\u{feff}{GOOD}"), Path::new("s.toml")).is_ok());
    }

    #[test]
    fn edit_distance_basics() {
        assert_eq!(edit_distance("radus", "radius"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(nearest("xyz", ["radius", "center"].into_iter()), None);
    }

    #[test]
    fn light_names_must_differ_and_not_be_empty() {
        let light = |name: &str| format!("[[lights]]\n{name}center = [0, 5, 0]\nintensity = 1\n");
        let base = "[camera]\neye = [0, 0, 1]\nlook_at = [0, 0, 0]\n";
        let twice = format!(
            "{base}{}{}",
            light("name = \"key\"\n"),
            light("name = \"key\"\n")
        );
        let e = err(&twice);
        assert!(
            e.contains("s.toml:9:8:")
                && e.contains("lights[1].name: `key` is already the name of lights[0]"),
            "{e}"
        );
        // An unnamed light is "its position": a light named "1" beside it clashes.
        let e = err(&format!("{base}{}{}", light(""), light("name = \"1\"\n")));
        assert!(e.contains("lights[1].name: `1` is already"), "{e}");
        let e = err(&format!("{base}{}", light("name = \" \"\n")));
        assert!(e.contains("lights[0].name: must not be empty"), "{e}");
        let ok = crate::scene::parse(
            &format!("{base}{}{}", light(""), light("name = \"rim\"\n")),
            Path::new("s.toml"),
        )
        .unwrap();
        assert_eq!(ok.light_names, ["1", "rim"]);
    }
}
