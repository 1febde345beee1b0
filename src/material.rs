//! The small Cook-style surface model: a Lambertian part and a glossy reflection part,
//! mixed by weights that sum to at most 1 so that no surface creates energy.
//!
//! Scene block it is built from:
//! ```toml
//! [materials.chrome]
//! color = [0.9, 0.9, 0.9]  # linear RGB in [0, 1]
//! diffuse = 0.1            # Lambertian weight: albedo = color * diffuse
//! reflect = 0.8            # glossy reflection weight
//! spread = 0.05            # half-angle (radians) of the reflection cone; 0 = mirror
//! ```

use crate::color::Rgb;
use crate::math::Dir3;
use crate::sampling::warp::Cone;

/// A validated material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Base colour, linear RGB in `[0, 1]`.
    pub color: Rgb,
    /// Lambertian weight.
    pub diffuse: f32,
    /// Glossy reflection weight.
    pub reflect: f32,
    /// Half-angle of the reflection cone around the mirror direction, radians in
    /// `[0, pi/2]`; 0 is a perfect mirror.
    pub spread: f32,
}

impl Material {
    /// Lambertian albedo: `color * diffuse`.
    pub fn albedo(&self) -> Rgb {
        self.color * self.diffuse
    }

    /// The cone reflection rays are spread over.
    pub fn lobe(&self) -> Cone {
        Cone::from_half_angle(self.spread)
    }

    /// Reflectance of the glossy lobe: `color * reflect`.
    pub fn specular(&self) -> Rgb {
        self.color * self.reflect
    }
}

/// The mirror image of the incident direction `d` about the unit normal `n`.
pub fn mirror(d: Dir3, n: Dir3) -> Dir3 {
    d - 2.0 * d.dot(n) * n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_keeps_tangent_and_flips_normal_part() {
        let d = Dir3::new(1.0, -1.0, 0.0).normalize();
        let r = mirror(d, Dir3::Y);
        assert!((r - Dir3::new(1.0, 1.0, 0.0).normalize()).length() < 1e-6);
    }
}
