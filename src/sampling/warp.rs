//! Area-preserving maps from the unit square onto cones of directions, with their pdfs.
//!
//! Area preservation matters: a stratified point set on the square stays stratified on the
//! cone, which is what makes jittered shadow and reflection rays converge faster.

use crate::math::{Dir3, Point2};
use std::f32::consts::TAU;

/// A cone of directions around the local `+z` axis, described by `1 - cos(half-angle)`.
///
/// Storing `1 - cos` rather than the angle keeps tiny cones exact: for a half-angle of
/// 1e-4 rad, `cos` rounds to 1 in `f32` but `1 - cos = 5e-9` is representable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    /// `1 - cos(theta_max)`, in `[0, 2]`.
    pub one_minus_cos: f32,
}

impl Cone {
    /// The cone of half-angle `theta` radians (clamped to `[0, pi]`).
    pub fn from_half_angle(theta: f32) -> Self {
        let s = (0.5 * theta.clamp(0.0, std::f32::consts::PI)).sin();
        Self {
            one_minus_cos: 2.0 * s * s,
        }
    }

    /// The cone that a sphere of radius `r` subtends from distance `d > r` to its centre.
    ///
    /// `1 - sqrt(1 - x) = x / (1 + sqrt(1 - x))` with `x = (r/d)^2` is exact and stable, so
    /// the solid angle tends smoothly to the small-angle form `pi r^2 / d^2` as `r -> 0`.
    pub fn subtended_by_sphere(r: f32, d: f32) -> Self {
        let x = ((r / d) * (r / d)).min(1.0);
        Self {
            one_minus_cos: x / (1.0 + (1.0 - x).sqrt()),
        }
    }

    /// Cosine of the half-angle.
    pub fn cos_max(&self) -> f32 {
        1.0 - self.one_minus_cos
    }

    /// Solid angle in steradians: `2 pi (1 - cos theta_max)`.
    pub fn solid_angle(&self) -> f32 {
        TAU * self.one_minus_cos
    }

    /// Maps `u` in `[0, 1)^2` uniformly (by solid angle) onto the cone around `+z`; the
    /// result has unit length. A zero cone maps everything to `+z`.
    pub fn sample(&self, u: Point2) -> Dir3 {
        let h = u.x * self.one_minus_cos; // 1 - cos(theta)
        let cos_theta = 1.0 - h;
        let sin_theta = (h * (2.0 - h)).max(0.0).sqrt();
        let (s, c) = (TAU * u.y).sin_cos();
        Dir3::new(c * sin_theta, s * sin_theta, cos_theta)
    }
}

/// Shirley and Chiu's concentric map of `u` in `[0, 1)^2` onto the unit disk: area
/// preserving, continuous, and with less distortion than polar mapping, so strata stay
/// compact (no rejection, so every sample lands).
pub fn concentric_disk(u: Point2) -> Point2 {
    let o = 2.0 * u - Point2::ONE;
    if o == Point2::ZERO {
        return Point2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, std::f32::consts::FRAC_PI_4 * (o.y / o.x))
    } else {
        (
            o.y,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (o.x / o.y),
        )
    };
    let (s, c) = theta.sin_cos();
    Point2::new(r * c, r * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concentric_disk_stays_inside_and_preserves_area() {
        // Equal-area check: the fraction of a uniform grid landing within radius 0.5 is 1/4.
        let n = 200;
        let mut inner = 0;
        for i in 0..n {
            for j in 0..n {
                let p = concentric_disk(Point2::new(
                    (i as f32 + 0.5) / n as f32,
                    (j as f32 + 0.5) / n as f32,
                ));
                assert!(p.length() <= 1.0 + 1e-6);
                inner += (p.length() < 0.5) as i32;
            }
        }
        assert!((inner as f32 / (n * n) as f32 - 0.25).abs() < 0.005);
    }

    #[test]
    fn cone_samples_stay_inside_and_are_unit() {
        let cone = Cone::from_half_angle(0.3);
        for i in 0..64 {
            for j in 0..64 {
                let d = cone.sample(Point2::new(i as f32 / 64.0, j as f32 / 64.0));
                assert!((d.length() - 1.0).abs() < 1e-5);
                assert!(d.z >= 0.3f32.cos() - 1e-6);
            }
        }
    }

    #[test]
    fn uniform_cone_has_the_right_mean_cosine() {
        // For a uniform cone E[cos] = (1 + cos_max) / 2.
        let cone = Cone::from_half_angle(1.0);
        let n = 256;
        let mut sum = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let u = Point2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                sum += cone.sample(u).z as f64;
            }
        }
        let mean = sum / (n * n) as f64;
        assert!((mean - (1.0 + 1f64.cos()) / 2.0).abs() < 1e-4, "{mean}");
    }

    #[test]
    fn sphere_cone_meets_the_point_light_limit() {
        // Solid angle -> pi r^2 / d^2 as r -> 0, with no cancellation to 0 in f32.
        for r in [1e-1f32, 1e-3, 1e-6, 1e-12] {
            let cone = Cone::subtended_by_sphere(r, 2.0);
            let small = std::f32::consts::PI * r * r / 4.0;
            assert!((cone.solid_angle() / small - 1.0).abs() < 0.01, "r = {r}");
        }
        assert_eq!(Cone::subtended_by_sphere(0.0, 1.0).solid_angle(), 0.0);
        assert_eq!(
            Cone::from_half_angle(0.0).sample(Point2::new(0.7, 0.2)),
            Dir3::Z
        );
    }
}
