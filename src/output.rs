//! Writing images and reports: 8-bit sRGB PNG with reproduction metadata in text chunks,
//! linear float EXR and PFM, each written through [`crate::files::write_output`].

use crate::color::{to_srgb8, Rgb};
use crate::files::write_output;
use crate::render::SessionStats;
use crate::scene::Scene;
use crate::settings::Settings;
use serde::{Deserialize, Serialize};
use std::io::{self, Seek, Write};
use std::path::Path;

/// The image formats written, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// `.png`: 8-bit sRGB, with text chunks.
    Png,
    /// `.exr`: linear 32-bit float RGB.
    Exr,
    /// `.pfm`: linear 32-bit float RGB Portable Float Map, bottom row first.
    Pfm,
}

impl ImageFormat {
    /// The format for `path`'s extension (case-insensitive), or an error naming the choices.
    pub fn from_path(path: &Path) -> Result<Self, String> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(Self::Png),
            Some("exr") => Ok(Self::Exr),
            Some("pfm") => Ok(Self::Pfm),
            _ => Err(format!(
                "{}: unknown image format; use .png, .exr or .pfm",
                path.display()
            )),
        }
    }
}

/// A resolved image: linear radiance, row-major, row 0 at the top.
#[derive(Clone, Copy, Debug)]
pub struct Image<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` linear RGB values.
    pub pixels: &'a [Rgb],
    /// Factor applied before 8-bit encoding (PNG only); float formats keep raw radiance.
    pub exposure: f32,
}

/// The PNG text-chunk key holding the [`Settings`] (JSON) an image was made with, which
/// `penumbra render --settings-from IMAGE.png` reads back to reproduce it.
pub const SETTINGS_KEY: &str = "penumbra.settings";

/// The PNG text-chunk key holding the `sha256sum` listing of the files the scene was made
/// from ([`crate::scene::source::listing`]).
pub const SOURCES_KEY: &str = "penumbra.sources";

/// What identifies the render an image or a film file comes from: the scene, its files'
/// digests and one hash of them all, the size, and the full settings (sampler, target,
/// seed and every control).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The scene's name.
    pub scene: String,
    /// The scene file as it was named to penumbra (informative: machines differ).
    pub scene_file: String,
    /// [`crate::scene::source::content_hash`] of its files.
    pub scene_hash: String,
    /// Their `sha256sum` listing ([`crate::scene::source::listing`]).
    pub sources: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The settings, `samples` the target whose pattern the passes follow.
    pub settings: Settings,
}

impl Provenance {
    /// The provenance of rendering `scene`, read from `scene_file`, with `settings`.
    pub fn of(scene: &Scene, scene_file: &Path, settings: &Settings) -> Self {
        Self {
            scene: scene.name.clone(),
            scene_file: scene_file.display().to_string(),
            scene_hash: crate::scene::source::content_hash(&scene.sources),
            sources: crate::scene::source::listing(&scene.sources),
            width: scene.settings.width,
            height: scene.settings.height,
            settings: settings.clone(),
        }
    }

    /// PNG text chunks for an image of `passes` passes that took `seconds` to render.
    pub fn metadata(&self, passes: u32, seconds: f64) -> Vec<(String, String)> {
        let json = serde_json::to_string(&self.settings).expect("settings serialise");
        [
            (
                "Software",
                format!("penumbra {}", env!("CARGO_PKG_VERSION")),
            ),
            ("penumbra.scene", self.scene.clone()),
            ("penumbra.scene_file", self.scene_file.clone()),
            ("penumbra.scene_hash", self.scene_hash.clone()),
            (SOURCES_KEY, self.sources.clone()),
            ("penumbra.sampler", self.settings.sampler.clone()),
            ("penumbra.samples", passes.to_string()),
            ("penumbra.seed", self.settings.seed.to_string()),
            ("penumbra.size", format!("{}x{}", self.width, self.height)),
            ("penumbra.render_seconds", format!("{seconds:.3}")),
            (SETTINGS_KEY, json),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// What it takes to reproduce an image ([`Provenance::metadata`]), for a render of
/// `scene` read from `scene_file` with `settings`.
pub fn render_metadata(
    scene: &Scene,
    scene_file: &Path,
    stats: &SessionStats,
    settings: &Settings,
) -> Vec<(String, String)> {
    Provenance::of(scene, scene_file, settings).metadata(stats.passes, stats.time.as_secs_f64())
}

/// The largest snapshot file read for its settings.
pub const MAX_SNAPSHOT_BYTES: u64 = 1 << 30;

/// What a penumbra PNG says about how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// The settings, with `samples` the target whose pattern the passes followed.
    pub settings: Settings,
    /// Passes in the image, where recorded (a previewer snapshot may stop short of the
    /// target, and the jittered pattern depends on the target, not on the passes).
    pub passes: Option<u32>,
    /// Image size, where recorded (a CLI render may override the scene's).
    pub size: Option<(u32, u32)>,
    /// The `sha256sum` listing of the scene's files, where recorded.
    pub sources: Option<String>,
    /// The scene file as it was named to penumbra, where recorded.
    pub scene_file: Option<String>,
}

/// The [`Settings`] stored in a PNG written by penumbra; errors leave naming the file to
/// the caller.
pub fn read_settings(path: &Path) -> Result<Settings, String> {
    read_snapshot(path).map(|s| s.settings)
}

/// Everything a PNG written by penumbra records for reproducing it; errors as
/// [`read_settings`].
pub fn read_snapshot(path: &Path) -> Result<Snapshot, String> {
    let (file, _) = crate::files::open_bounded(path, MAX_SNAPSHOT_BYTES, "snapshot")?;
    let reader = png::Decoder::new(io::BufReader::new(file))
        .read_info()
        .map_err(|e| format!("not a PNG snapshot: {e}"))?;
    let info = reader.info();
    let text = |key: &str| {
        let latin1 = info
            .uncompressed_latin1_text
            .iter()
            .find(|t| t.keyword == key);
        let utf8 = || info.utf8_text.iter().find(|t| t.keyword == key);
        latin1
            .map(|t| t.text.clone())
            .or_else(|| utf8().and_then(|t| t.get_text().ok()))
    };
    let json = text(SETTINGS_KEY)
        .ok_or_else(|| format!("no `{SETTINGS_KEY}` text chunk: not a penumbra snapshot"))?;
    let settings =
        serde_json::from_str(&json).map_err(|e| format!("bad `{SETTINGS_KEY}` chunk: {e}"))?;
    let passes = text("penumbra.samples")
        .map(|t| {
            t.parse()
                .map_err(|_| format!("bad `penumbra.samples` chunk `{t}`"))
        })
        .transpose()?;
    let size = text("penumbra.size")
        .map(|t| {
            t.split_once('x')
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .ok_or_else(|| format!("bad `penumbra.size` chunk `{t}`"))
        })
        .transpose()?;
    Ok(Snapshot {
        settings,
        passes,
        size,
        sources: text(SOURCES_KEY),
        scene_file: text("penumbra.scene_file"),
    })
}

/// Writes `image` to `path` in the format its extension names. `metadata` (key, value)
/// pairs go into PNG text chunks; float formats have no place for them.
pub fn write_image(path: &Path, image: Image, metadata: &[(String, String)]) -> Result<(), String> {
    let format = ImageFormat::from_path(path)?;
    write_output(path, |w| match format {
        ImageFormat::Png => write_png(w, image, metadata),
        ImageFormat::Exr => write_exr(w, image),
        ImageFormat::Pfm => write_pfm(w, image),
    })
    .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Writes 8-bit sRGB `rgb` rows (`width x height`, three bytes a pixel) to `path` as PNG,
/// with `metadata` in text chunks: for images made elsewhere than the film (charts).
pub fn write_rgb8_png(
    path: &Path,
    (width, height): (u32, u32),
    rgb: &[u8],
    metadata: &[(String, String)],
) -> Result<(), String> {
    write_output(path, |w| encode_png(w, (width, height), rgb, metadata))
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

fn write_png(w: &mut impl Write, image: Image, metadata: &[(String, String)]) -> io::Result<()> {
    let data: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|&c| to_srgb8(c, image.exposure))
        .collect();
    encode_png(w, (image.width, image.height), &data, metadata)
}

fn encode_png(
    w: &mut impl Write,
    (width, height): (u32, u32),
    data: &[u8],
    metadata: &[(String, String)],
) -> io::Result<()> {
    let mut enc = png::Encoder::new(w, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    // tEXt holds Latin-1 only; a scene file named in another script goes in UTF-8 iTXt.
    for (k, v) in metadata {
        if v.chars().all(|c| u32::from(c) < 256) {
            enc.add_text_chunk(k.clone(), v.clone())
        } else {
            enc.add_itxt_chunk(k.clone(), v.clone())
        }
        .map_err(io::Error::other)?;
    }
    let mut writer = enc.write_header().map_err(io::Error::other)?;
    writer.write_image_data(data).map_err(io::Error::other)?;
    writer.finish().map_err(io::Error::other)
}

fn write_exr(w: &mut (impl Write + Seek), image: Image) -> io::Result<()> {
    use image::ImageEncoder;
    let bytes: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|c| c.to_array())
        .flat_map(f32::to_le_bytes)
        .collect();
    image::codecs::openexr::OpenExrEncoder::new(w)
        .write_image(
            &bytes,
            image.width,
            image.height,
            image::ExtendedColorType::Rgb32F,
        )
        .map_err(encoding_error)
}

/// The encoder's error as what it is: the image crate reports any failure of its EXR
/// encoder, a full disk included, as "Format error decoding OpenExr".
fn encoding_error(e: image::ImageError) -> io::Error {
    match e {
        image::ImageError::IoError(e) => e,
        image::ImageError::Decoding(d) => match std::error::Error::source(&d) {
            Some(cause) => io::Error::other(cause.to_string()),
            None => io::Error::other(d.to_string()),
        },
        other => io::Error::other(other),
    }
}

/// PFM as pbrt writes it: `PF`, size, a negative scale for little-endian, rows bottom-up.
fn write_pfm(w: &mut impl Write, image: Image) -> io::Result<()> {
    write!(w, "PF\n{} {}\n-1\n", image.width, image.height)?;
    for row in image.pixels.chunks(image.width as usize).rev() {
        for v in row.iter().flat_map(|c| c.to_array()) {
            w.write_all(&v.to_le_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(tag: &str) -> tempfile::TempDir {
        let prefix = format!("penumbra-output-{tag}-");
        tempfile::Builder::new().prefix(&prefix).tempdir().unwrap()
    }

    const PIXELS: [Rgb; 6] = [
        Rgb::new(0.0, 0.5, 1.0),
        Rgb::new(2.0, 0.25, 0.125),
        Rgb::new(0.1, 0.2, 0.3),
        Rgb::new(1.0, 1.0, 1.0),
        Rgb::new(0.0, 0.0, 0.0),
        Rgb::new(0.75, 0.5, 3.5),
    ];

    fn image() -> Image<'static> {
        Image {
            width: 3,
            height: 2,
            pixels: &PIXELS,
            exposure: 1.0,
        }
    }

    #[test]
    fn exr_round_trips_exactly() {
        let dir = tmp_dir("exr");
        let path = dir.path().join("a.exr");
        write_image(&path, image(), &[]).unwrap();
        let back = image::open(&path).unwrap().into_rgb32f();
        let got: Vec<f32> = back.into_raw();
        let want: Vec<f32> = PIXELS.iter().flat_map(|c| c.to_array()).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn pfm_is_bottom_up_little_endian() {
        let dir = tmp_dir("pfm");
        let path = dir.path().join("a.pfm");
        write_image(&path, image(), &[]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let header = b"PF\n3 2\n-1\n";
        assert_eq!(&bytes[..header.len()], header);
        let first = f32::from_le_bytes(bytes[header.len()..header.len() + 4].try_into().unwrap());
        assert_eq!(first, 1.0, "the first stored pixel is the bottom-left one");
        assert_eq!(bytes.len(), header.len() + 6 * 12);
    }

    #[test]
    fn png_carries_text_chunks_and_srgb() {
        let dir = tmp_dir("png");
        let path = dir.path().join("a.png");
        let meta = vec![("penumbra.seed".to_string(), "7".to_string())];
        write_image(&path, image(), &meta).unwrap();
        let decoder = png::Decoder::new(io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let info = reader.info();
        assert_eq!(info.uncompressed_latin1_text[0].text, "7");
        assert!(info.srgb.is_some());
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        assert_eq!(&buf[..3], &[0, 188, 255]);
    }

    #[test]
    fn unknown_formats_are_refused() {
        let dir = tmp_dir("fail");
        let path = dir.path().join("c.bmp");
        let e = write_image(&path, image(), &[]).unwrap_err();
        assert!(e.contains("unknown image format"), "{e}");
        assert!(!path.exists());
    }
}
