//! Linear RGB and its encodings: luminance, the sRGB transfer curve, 8-bit quantisation.
//!
//! All light transport is in linear RGB with Rec. 709 primaries; only images written for
//! display are sRGB-encoded.

/// Linear RGB: radiance (W sr^-1 m^-2 per channel) or a reflectance in `[0, 1]`.
pub type Rgb = glam::Vec3;

/// Relative luminance of linear Rec. 709 RGB.
pub fn luminance(c: Rgb) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The sRGB opto-electronic transfer function (IEC 61966-2-1) of a linear value in `[0, 1]`.
pub fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse of [`srgb_encode`]: an sRGB-encoded value in `[0, 1]` to linear.
pub fn srgb_decode(encoded: f32) -> f32 {
    if encoded <= 0.040_45 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    }
}

/// Scales linear radiance by `exposure`, clamps to `[0, 1]` (NaN becomes 0) and encodes it
/// as 8-bit sRGB, rounding to nearest.
pub fn to_srgb8(c: Rgb, exposure: f32) -> [u8; 3] {
    let q = |v: f32| {
        let v = if v.is_nan() {
            0.0
        } else {
            (v * exposure).clamp(0.0, 1.0)
        };
        (srgb_encode(v) * 255.0 + 0.5) as u8
    };
    [q(c.x), q(c.y), q(c.z)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_matches_known_points_and_inverts() {
        // 18% grey encodes to about 46.1% (the textbook value), 0 and 1 are fixed points.
        assert!((srgb_encode(0.18) - 0.4614).abs() < 1e-3);
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        for i in 0..=100 {
            let x = i as f32 / 100.0;
            assert!((srgb_decode(srgb_encode(x)) - x).abs() < 1e-5);
        }
    }

    #[test]
    fn srgb8_clamps_and_swallows_nan() {
        assert_eq!(to_srgb8(Rgb::new(2.0, -1.0, f32::NAN), 1.0), [255, 0, 0]);
        assert_eq!(to_srgb8(Rgb::splat(0.5), 2.0), [255, 255, 255]);
        // Linear 0.5 is sRGB 188 (0.7354 * 255 = 187.5, rounded up).
        assert_eq!(to_srgb8(Rgb::splat(0.5), 1.0)[0], 188);
    }

    #[test]
    fn luminance_of_white_is_one() {
        assert!((luminance(Rgb::ONE) - 1.0).abs() < 1e-6);
    }
}
