//! Image textures: loaded once (PNG, OpenEXR, or PPM/PGM in ASCII or binary, 8 or 16 bits),
//! stored as compactly as the file's information allows, sampled bilinearly with repeat
//! wrapping.
//!
//! Convention: uv (0, 0) is the bottom-left corner of the image, u to the right, v up (as in
//! OBJ). 16-bit PPM samples are big-endian (the format's rule, which the original program
//! this project descends from got wrong); the image crate decodes them so.
//!
//! Storage follows the data: 8- and 16-bit images keep their sRGB-encoded integers (one
//! channel for grey, three for colour; alpha is dropped) and are decoded to linear through
//! a table at lookup, so a 16384 x 16384 1-bit grey PNG costs 256 MiB, not 3 GiB of floats.
//! Float images (EXR) are linear and must hold finite albedos in [0, 1]. The decoded size
//! is checked against [`MAX_TEXTURE_BYTES`] from the header, before anything is decoded.

use crate::color::{srgb_decode, Rgb};
use crate::math::Point2;
use crate::scene::Source;
use image::{ColorType, DynamicImage, ImageDecoder};
use std::path::Path;
use std::sync::OnceLock;

/// The largest texture side accepted.
pub const MAX_SIDE: u32 = 16384;
/// The most memory one texture may take while it is decoded and stored: 1 GiB.
pub const MAX_TEXTURE_BYTES: u64 = 1 << 30;
/// The largest texture coordinate magnitude: beyond 2^24 an `f32` has no fraction left to
/// address a texel, and sums of such values in interpolation can overflow.
pub const MAX_UV: f32 = 16_777_216.0;
/// The largest texture file read (compressed).
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Texels as the file had them, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
enum Texels {
    /// sRGB-encoded 8-bit grey.
    Grey8(Vec<u8>),
    /// sRGB-encoded 8-bit RGB.
    Rgb8(Vec<[u8; 3]>),
    /// sRGB-encoded 16-bit grey.
    Grey16(Vec<u16>),
    /// sRGB-encoded 16-bit RGB.
    Rgb16(Vec<[u16; 3]>),
    /// Linear float RGB.
    Linear(Vec<Rgb>),
}

/// An image texture.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    width: u32,
    height: u32,
    texels: Texels,
}

/// sRGB decoding of every 8-bit value.
fn srgb8_table() -> &'static [f32; 256] {
    static TABLE: OnceLock<[f32; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|i| srgb_decode(i as f32 / 255.0)))
}

/// sRGB decoding of every 16-bit value (256 KiB, built when a 16-bit texture is loaded).
fn srgb16_table() -> &'static [f32] {
    static TABLE: OnceLock<Vec<f32>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=u16::MAX)
            .map(|i| srgb_decode(i as f32 / 65535.0))
            .collect()
    })
}

/// Bytes per texel as stored, for a decoder's colour type.
fn stored_bytes(color: ColorType) -> u64 {
    match color {
        ColorType::L8 | ColorType::La8 => 1,
        ColorType::Rgb8 | ColorType::Rgba8 => 3,
        ColorType::L16 | ColorType::La16 => 2,
        ColorType::Rgb16 | ColorType::Rgba16 => 6,
        _ => 12,
    }
}

impl Texture {
    /// Loads and decodes the image at `path`, refusing before decoding an image whose
    /// decoded and stored size together exceed [`MAX_TEXTURE_BYTES`]. The [`Source`]
    /// records the bytes read.
    pub fn load(path: &Path) -> Result<(Self, Source), String> {
        let bytes = crate::files::read_bounded(path, MAX_FILE_BYTES, "texture")?;
        let source = Source::new(path, &bytes);
        Ok((Self::decode(bytes)?, source))
    }

    /// Decodes an image file's bytes, as [`Texture::load`].
    pub fn decode(bytes: Vec<u8>) -> Result<Self, String> {
        let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| format!("cannot read: {e}"))?;
        let format = reader.format();
        let decoder = reader.into_decoder().map_err(|e| {
            if format.is_none() {
                "not an image in a format penumbra reads (PNG, OpenEXR, PPM/PGM)".to_string()
            } else {
                format!("not an image we can read: {e}")
            }
        })?;
        let (w, h) = decoder.dimensions();
        if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return Err(format!(
                "image size {w} x {h} is outside 1..={MAX_SIDE} per side"
            ));
        }
        let decoded = decoder.total_bytes();
        let stored = w as u64 * h as u64 * stored_bytes(decoder.color_type());
        if decoded.saturating_add(stored) > MAX_TEXTURE_BYTES {
            return Err(format!(
                "image size {w} x {h} ({:?}) needs {} to decode and store, over the limit of {} for a texture",
                decoder.color_type(),
                crate::memory::Bytes(decoded + stored),
                crate::memory::Bytes(MAX_TEXTURE_BYTES),
            ));
        }
        let img = DynamicImage::from_decoder(decoder).map_err(|e| format!("cannot decode: {e}"))?;
        Self::from_image(img)
    }

    /// Keeps an image's texels: 8- and 16-bit data as sRGB integers, float data as linear
    /// values, which must be finite and in [0, 1] (an albedo above 1 would create energy).
    pub fn from_image(img: DynamicImage) -> Result<Self, String> {
        let (width, height) = (img.width(), img.height());
        let texels = match img {
            DynamicImage::ImageLuma8(i) => Texels::Grey8(i.into_raw()),
            DynamicImage::ImageLumaA8(_) => Texels::Grey8(img.to_luma8().into_raw()),
            DynamicImage::ImageRgb8(i) => Texels::Rgb8(i.pixels().map(|p| p.0).collect()),
            DynamicImage::ImageLuma16(i) => Texels::Grey16(i.into_raw()),
            DynamicImage::ImageLumaA16(_) => Texels::Grey16(img.to_luma16().into_raw()),
            DynamicImage::ImageRgb16(i) => Texels::Rgb16(i.pixels().map(|p| p.0).collect()),
            DynamicImage::ImageRgba16(i) => {
                Texels::Rgb16(i.pixels().map(|p| [p[0], p[1], p[2]]).collect())
            }
            DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
                let texels: Vec<Rgb> = img.to_rgb32f().pixels().map(|p| Rgb::from(p.0)).collect();
                check_albedos(&texels, width)?;
                Texels::Linear(texels)
            }
            _ => Texels::Rgb8(img.to_rgb8().pixels().map(|p| p.0).collect()),
        };
        Ok(Self {
            width,
            height,
            texels,
        })
    }

    /// Width in texels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the texels take.
    pub fn heap_bytes(&self) -> u64 {
        use std::mem::size_of_val;
        (match &self.texels {
            Texels::Grey8(t) => size_of_val(t.as_slice()),
            Texels::Rgb8(t) => size_of_val(t.as_slice()),
            Texels::Grey16(t) => size_of_val(t.as_slice()),
            Texels::Rgb16(t) => size_of_val(t.as_slice()),
            Texels::Linear(t) => size_of_val(t.as_slice()),
        }) as u64
    }

    /// The linear texel at column `x`, row `y` (row 0 at the top).
    pub fn texel(&self, x: u32, y: u32) -> Rgb {
        let [t] = self.fetch([(y * self.width + x) as usize]);
        t
    }

    /// The linear texels at row-major indices `at`: one match on the storage and one table
    /// look-up per channel, for all `N` at once (bilinear filtering reads four).
    fn fetch<const N: usize>(&self, at: [usize; N]) -> [Rgb; N] {
        match &self.texels {
            Texels::Grey8(t) => {
                let table = srgb8_table();
                at.map(|i| Rgb::splat(table[t[i] as usize]))
            }
            Texels::Rgb8(t) => {
                let table = srgb8_table();
                at.map(|i| Rgb::from(t[i].map(|c| table[c as usize])))
            }
            Texels::Grey16(t) => {
                let table = srgb16_table();
                at.map(|i| Rgb::splat(table[t[i] as usize]))
            }
            Texels::Rgb16(t) => {
                let table = srgb16_table();
                at.map(|i| Rgb::from(t[i].map(|c| table[c as usize])))
            }
            Texels::Linear(t) => at.map(|i| t[i]),
        }
    }

    /// Bilinear lookup at `uv`, repeating outside `[0, 1)`. Texel centres sit at half-integer
    /// positions, so the four texels around the seams wrap into each other without a line.
    pub fn sample(&self, uv: Point2) -> Rgb {
        // Wrap first: far from [0, 1) the product with the size loses every fraction, and
        // beyond 2^63 the integer conversion would saturate.
        let uv = uv - uv.floor();
        let x = uv.x * self.width as f32 - 0.5;
        let y = (1.0 - uv.y) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f32, n: u32| (i as i64).rem_euclid(n as i64) as usize;
        let (xa, xb) = (wrap(x0, self.width), wrap(x0 + 1.0, self.width));
        let (ya, yb) = (wrap(y0, self.height), wrap(y0 + 1.0, self.height));
        let w = self.width as usize;
        let [ta, tb, ba, bb] = self.fetch([ya * w + xa, ya * w + xb, yb * w + xa, yb * w + xb]);
        let top = ta * (1.0 - fx) + tb * fx;
        let bottom = ba * (1.0 - fx) + bb * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// Refuses float texels outside the albedo range, naming the first one.
fn check_albedos(texels: &[Rgb], width: u32) -> Result<(), String> {
    match texels
        .iter()
        .position(|t| !t.is_finite() || t.min_element() < 0.0 || t.max_element() > 1.0)
    {
        None => Ok(()),
        Some(i) => Err(format!(
            "texel ({}, {}) is {:?}: a float texture holds linear albedos, finite and in [0, 1]",
            i as u32 % width,
            i as u32 / width,
            texels[i].to_array()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2 x 2: top-left red, top-right green, bottom-left blue, bottom-right white.
        Texture {
            width: 2,
            height: 2,
            texels: Texels::Linear(vec![Rgb::X, Rgb::Y, Rgb::Z, Rgb::ONE]),
        }
    }

    #[test]
    fn uv_origin_is_the_bottom_left_corner() {
        let t = checker();
        assert_eq!(t.sample(Point2::new(0.25, 0.25)), Rgb::Z, "bottom left");
        assert_eq!(t.sample(Point2::new(0.25, 0.75)), Rgb::X, "top left");
        assert_eq!(t.sample(Point2::new(0.75, 0.75)), Rgb::Y, "top right");
    }

    #[test]
    fn repeat_wrap_blends_across_the_seam() {
        let t = checker();
        // At u = 0 (and u = 1) the lookup sits halfway between the last and first column.
        let a = t.sample(Point2::new(0.0, 0.25));
        let b = t.sample(Point2::new(1.0, 0.25));
        assert!((a - b).length() < 1e-6 && (a - (Rgb::Z + Rgb::ONE) * 0.5).length() < 1e-6);
        // At v = 0 (the bottom edge) the lookup blends the bottom row with the top one.
        let bottom = t.sample(Point2::new(0.25, 0.0));
        assert!((bottom - t.sample(Point2::new(0.25, 1.0))).length() < 1e-6);
        assert!((bottom - (Rgb::Z + Rgb::X) * 0.5).length() < 1e-6);
        let repeated = t.sample(Point2::new(0.25, 1.25)) - t.sample(Point2::new(0.25, 0.25));
        assert!(repeated.length() < 1e-6);
        assert!(t.sample(Point2::new(-3.7, 12.2)).is_finite());
    }

    #[test]
    fn sixteen_bit_ppm_is_big_endian_and_srgb() {
        // One pixel with 16-bit samples 0x1234, 0x8000, 0xFFFF, stored big-endian.
        let scratch = tempfile::Builder::new()
            .prefix("penumbra-tex-")
            .tempdir()
            .unwrap();
        let dir = scratch.path();
        let path = dir.join("one.ppm");
        let mut bytes = b"P6\n1 1\n65535\n".to_vec();
        bytes.extend_from_slice(&[0x12, 0x34, 0x80, 0x00, 0xFF, 0xFF]);
        std::fs::write(&path, bytes).unwrap();
        let (t, _) = Texture::load(&path).unwrap();
        let want = [0x1234, 0x8000, 0xFFFF].map(|v: u32| srgb_decode(v as f32 / 65535.0));
        assert_eq!(t.texel(0, 0).to_array(), want);
        // Little-endian reading would give 0x3412 for red: 0.0342 linear, not 0.0061.
        assert!(
            (t.texel(0, 0).x - 0.00611).abs() < 1e-4,
            "{}",
            t.texel(0, 0).x
        );
        let ascii = dir.join("ascii.ppm");
        std::fs::write(&ascii, "P3\n1 1\n255\n255 128 0\n").unwrap();
        let (t, _) = Texture::load(&ascii).unwrap();
        assert!(
            (t.texel(0, 0).y - srgb_decode(128.0 / 255.0)).abs() < 1e-6,
            "sRGB 128 is linear 0.2158"
        );
        assert!(Texture::load(&dir.join("missing.png")).is_err());
        std::fs::write(dir.join("bad.png"), b"not a png").unwrap();
        assert!(Texture::load(&dir.join("bad.png")).is_err());
    }

    #[test]
    fn storage_follows_the_files_information_and_limits_come_first() {
        // An 8192 x 8192 1-bit PNG: 8 MiB of zeros, compressed to almost nothing. Stored as
        // 8-bit grey it takes 1 byte per texel; as linear floats it took 12.
        let side = 8192u32;
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, side, side);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::One);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&vec![0xF0; (side / 8 * side) as usize])
                .unwrap();
        }
        let t = Texture::decode(png_bytes).unwrap();
        assert_eq!(t.heap_bytes(), side as u64 * side as u64);
        assert_eq!(t.texel(0, 0), Rgb::ONE, "bits 1111 0000: white first");
        assert_eq!(t.texel(4, 0), Rgb::ZERO);
        // A header promising 16384 x 16384 16-bit RGB (1.5 GiB decoded, as much stored) is
        // refused from the header alone: the file holds six bytes of image data.
        let header_only = b"P6\n16384 16384\n65535\n\x01\x02\x03\x04\x05\x06".to_vec();
        let e = Texture::decode(header_only).unwrap_err();
        assert!(e.contains("over the limit of 1.0 GiB for a texture"), "{e}");
    }

    #[test]
    fn float_textures_must_hold_albedos() {
        let mut img = image::Rgb32FImage::new(2, 1);
        img.put_pixel(1, 0, image::Rgb([0.5, -5.0, 0.2]));
        let e = Texture::from_image(DynamicImage::ImageRgb32F(img)).unwrap_err();
        assert!(e.contains("texel (1, 0) is [0.5, -5.0, 0.2]"), "{e}");
        let far = checker().sample(Point2::new(3e38, -3e38));
        assert!(far.is_finite(), "uv far out still wraps: {far}");
    }
}
