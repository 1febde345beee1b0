//! Image textures: loaded once (PNG, or PPM/PGM in ASCII or binary, 8 or 16 bits), decoded
//! from sRGB to linear, sampled bilinearly with repeat wrapping.
//!
//! Convention: uv (0, 0) is the bottom-left corner of the image, u to the right, v up (as in
//! OBJ). 16-bit PPM samples are big-endian (the format's rule, which the original program
//! this project descends from got wrong); the image crate decodes them so.

use crate::color::{srgb_decode, Rgb};
use crate::math::Point2;
use image::DynamicImage;
use std::path::Path;

/// The largest texture side accepted, to refuse absurd headers before allocating.
pub const MAX_SIDE: u32 = 16384;

/// A linear-RGB image, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    width: u32,
    height: u32,
    texels: Vec<Rgb>,
}

impl Texture {
    /// Loads and decodes the image at `path`.
    pub fn load(path: &Path) -> Result<Self, String> {
        let reader = image::ImageReader::open(path)
            .map_err(|e| format!("cannot open: {e}"))?
            .with_guessed_format()
            .map_err(|e| format!("cannot read: {e}"))?;
        let (w, h) = reader
            .into_dimensions()
            .map_err(|e| format!("not an image we can read: {e}"))?;
        if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return Err(format!(
                "image size {w} x {h} is outside 1..={MAX_SIDE} per side"
            ));
        }
        let img = image::open(path).map_err(|e| format!("cannot decode: {e}"))?;
        Ok(Self::from_image(&img))
    }

    /// Decodes an image: 8- and 16-bit data are sRGB-encoded, float data linear.
    pub fn from_image(img: &DynamicImage) -> Self {
        let (width, height) = (img.width(), img.height());
        let texels = match img {
            DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_) => {
                img.to_rgb32f().pixels().map(|p| Rgb::from(p.0)).collect()
            }
            _ => img
                .to_rgb16()
                .pixels()
                .map(|p| Rgb::from(p.0.map(|c| srgb_decode(c as f32 / 65535.0))))
                .collect(),
        };
        Self {
            width,
            height,
            texels,
        }
    }

    /// Width in texels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in texels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The texel at column `x`, row `y` (row 0 at the top).
    pub fn texel(&self, x: u32, y: u32) -> Rgb {
        self.texels[(y * self.width + x) as usize]
    }

    /// Bilinear lookup at `uv`, repeating outside `[0, 1)`. Texel centres sit at half-integer
    /// positions, so the four texels around the seams wrap into each other without a line.
    pub fn sample(&self, uv: Point2) -> Rgb {
        let x = uv.x * self.width as f32 - 0.5;
        let y = (1.0 - uv.y) * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let wrap = |i: f32, n: u32| (i as i64).rem_euclid(n as i64) as u32;
        let (xa, xb) = (wrap(x0, self.width), wrap(x0 + 1.0, self.width));
        let (ya, yb) = (wrap(y0, self.height), wrap(y0 + 1.0, self.height));
        let top = self.texel(xa, ya) * (1.0 - fx) + self.texel(xb, ya) * fx;
        let bottom = self.texel(xa, yb) * (1.0 - fx) + self.texel(xb, yb) * fx;
        top * (1.0 - fy) + bottom * fy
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
            texels: vec![Rgb::X, Rgb::Y, Rgb::Z, Rgb::ONE],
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
        let dir = std::env::temp_dir().join(format!("penumbra-tex-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("one.ppm");
        let mut bytes = b"P6\n1 1\n65535\n".to_vec();
        bytes.extend_from_slice(&[0x12, 0x34, 0x80, 0x00, 0xFF, 0xFF]);
        std::fs::write(&path, bytes).unwrap();
        let t = Texture::load(&path).unwrap();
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
        let t = Texture::load(&ascii).unwrap();
        assert!(
            (t.texel(0, 0).y - srgb_decode(128.0 / 255.0)).abs() < 1e-6,
            "sRGB 128 is linear 0.2158"
        );
        assert!(Texture::load(&dir.join("missing.png")).is_err());
        std::fs::write(dir.join("bad.png"), b"not a png").unwrap();
        assert!(Texture::load(&dir.join("bad.png")).is_err());
    }
}
