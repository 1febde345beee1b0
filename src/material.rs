//! The small Cook-style surface model: a Lambertian part, a glossy reflection part and a
//! glossy dielectric (glass) part, mixed by weights that sum to at most 1 so that no surface
//! creates energy.
//!
//! Scene block it is built from:
//! ```toml
//! [materials.glass]
//! color = [0.9, 0.9, 0.9]  # linear RGB in [0, 1]; tints diffuse, reflection, transmission
//! texture = "assets/checker.png"  # instead of color: albedo = texel * diffuse
//! diffuse = 0.0            # Lambertian weight
//! reflect = 0.0            # glossy (metal-like) reflection weight
//! transmit = 0.95          # dielectric weight, split by Fresnel into reflection and refraction
//! ior = 1.5                # index of refraction of the inside (default 1.5)
//! spread = 0.02            # half-angle (radians) of the reflection and transmission cones
//! ```

use crate::color::Rgb;
use crate::math::Dir3;
use crate::sampling::warp::Cone;

/// Index into the scene's textures.
pub type TextureId = u32;

/// A validated material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Base colour, linear RGB in `[0, 1]` (the texture replaces it for the diffuse part).
    pub color: Rgb,
    /// Albedo texture, looked up at the hit's uv.
    pub texture: Option<TextureId>,
    /// Lambertian weight.
    pub diffuse: f32,
    /// Glossy reflection weight.
    pub reflect: f32,
    /// Dielectric weight: Fresnel splits it into reflection and transmission.
    pub transmit: f32,
    /// Index of refraction of the material's inside relative to the outside.
    pub ior: f32,
    /// The reflection and transmission cones around the mirror and refracted directions.
    pub spread: Spread,
}

/// The half-angle of a material's reflection and transmission cones, radians in
/// `[0, pi/2]` (0: a perfect mirror or clear glass), with its cone worked out once: every
/// lobe ray needs the cone, and its sine was worked out again for each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    angle: f32,
    cone: Cone,
}

impl Spread {
    /// The spread of half-angle `angle` radians.
    pub fn new(angle: f32) -> Self {
        Self {
            angle,
            cone: Cone::from_half_angle(angle),
        }
    }

    /// The half-angle, radians.
    pub fn angle(self) -> f32 {
        self.angle
    }

    /// Whether the cones are wider than their axes: else each is one direction.
    pub fn is_wide(self) -> bool {
        self.angle > 0.0
    }
}

impl Material {
    /// The cone reflection and transmission rays are spread over.
    pub fn lobe(&self) -> Cone {
        self.spread.cone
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

/// How a dielectric interface splits light arriving along `d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Split {
    /// Fraction reflected (Fresnel reflectance); 1 under total internal reflection.
    pub reflected: f32,
    /// The refracted unit direction, if any light is transmitted.
    pub refracted: Option<Dir3>,
}

/// Snell's law with the exact unpolarised Fresnel reflectance for light arriving along the
/// unit `d` at a surface with unit normal `n` facing the arrival side, going from index 1
/// into `eta` relative index (`eta = n_inside / n_outside` when entering, its inverse when
/// leaving). Reflected and transmitted fractions sum to 1 at every angle.
pub fn dielectric(d: Dir3, n: Dir3, eta: f32) -> Split {
    let cos_i = (-d.dot(n)).clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return Split {
            reflected: 1.0,
            refracted: None,
        };
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let reflected = (0.5 * (rs * rs + rp * rp)).clamp(0.0, 1.0);
    let refracted = (d / eta + (cos_i / eta - cos_t) * n).normalize();
    Split {
        reflected,
        refracted: Some(refracted),
    }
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

    #[test]
    fn fresnel_at_normal_incidence_is_4_percent_for_glass() {
        // ((1.5 - 1) / (1.5 + 1))^2 = 0.04, the textbook value.
        let s = dielectric(-Dir3::Y, Dir3::Y, 1.5);
        assert!((s.reflected - 0.04).abs() < 1e-6);
        assert!((s.refracted.unwrap() - -Dir3::Y).length() < 1e-6);
    }

    #[test]
    fn snell_holds_and_total_internal_reflection_starts_at_the_critical_angle() {
        let critical = (1.0f32 / 1.5).asin();
        for deg in 0..90 {
            let theta = (deg as f32).to_radians();
            let d = Dir3::new(theta.sin(), -theta.cos(), 0.0);
            // Entering glass: always some transmission, Snell's law holds.
            let enter = dielectric(d, Dir3::Y, 1.5);
            let t = enter.refracted.unwrap();
            assert!(
                (theta.sin() - 1.5 * t.x).abs() < 1e-5,
                "Snell at {deg} degrees"
            );
            assert!((0.0..=1.0).contains(&enter.reflected));
            // Leaving glass into air: past the critical angle everything reflects.
            let leave = dielectric(d, Dir3::Y, 1.0 / 1.5);
            if theta > critical + 1e-3 {
                assert_eq!(
                    (leave.reflected, leave.refracted),
                    (1.0, None),
                    "{deg} degrees"
                );
            } else if theta < critical - 1e-3 {
                assert!(
                    leave.refracted.is_some() && leave.reflected < 1.0,
                    "{deg} degrees"
                );
            }
        }
    }

    #[test]
    fn reflection_plus_transmission_is_one_at_every_angle() {
        // Transmittance from the Fresnel amplitude coefficients t = 2 cos_i / (..), with the
        // flux factor eta cos_t / cos_i, computed independently of `dielectric`: R + T = 1.
        for deg in 0..90 {
            let theta = (deg as f32).to_radians();
            let d = Dir3::new(theta.sin(), -theta.cos(), 0.0);
            for eta in [1.0 / 1.5, 1.33, 1.5, 2.4] {
                let s = dielectric(d, Dir3::Y, eta);
                let Some(t) = s.refracted else {
                    assert_eq!(s.reflected, 1.0);
                    continue;
                };
                let (ci, ct) = (theta.cos(), -t.y);
                let ts = 2.0 * ci / (ci + eta * ct);
                let tp = 2.0 * ci / (eta * ci + ct);
                let transmitted = 0.5 * eta * ct / ci * (ts * ts + tp * tp);
                assert!(
                    (s.reflected + transmitted - 1.0).abs() < 1e-4,
                    "{deg} degrees, eta {eta}"
                );
            }
        }
    }
}
