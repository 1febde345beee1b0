//! Area-preserving maps from the unit square onto cones of directions, with their pdfs.
//!
//! Area preservation matters: a stratified point set on the square stays stratified on the
//! cone, which is what makes jittered shadow and reflection rays converge faster.

use crate::math::{Dir3, Point2};
use std::f32::consts::TAU;

#[cfg(target_arch = "x86_64")]
pub mod avx2;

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

    /// The cone that a sphere of radius `r` subtends from squared distance `d2 > r^2` to
    /// its centre. Squared, because `(r/d)^2` needs no square root: a light sample can
    /// start on its cone while the distance's root is still being taken.
    ///
    /// `1 - sqrt(1 - x) = x / (1 + sqrt(1 - x))` with `x = (r/d)^2` is exact and stable, so
    /// the solid angle tends smoothly to the small-angle form `pi r^2 / d^2` as `r -> 0`.
    pub fn subtended_by_sphere(r: f32, d2: f32) -> Self {
        let x = (r * r / d2).min(1.0);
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
        let (s, c) = sin_cos_turns(u.y);
        Dir3::new(c * sin_theta, s * sin_theta, cos_theta)
    }
}

/// [`sin_cos_turns`]'s polynomial for `sin 2 pi r`, odd: `r (S0 + r^2 (S1 + ...))`.
pub const SIN_TURNS: [f32; 4] = [TAU, -41.341_63, 81.588_12, -75.239_84];
/// [`sin_cos_turns`]'s polynomial for `cos 2 pi r`, even: `1 + r^2 (C0 + r^2 (C1 + ...))`.
pub const COS_TURNS: [f32; 4] = [-19.739_209, 64.939_33, -85.443_65, 59.242_935];

/// `(sin 2 pi t, cos 2 pi t)` for `t` in `[0, 1]` (angles in turns), within 2e-7 of the
/// exact values: the nearest quarter turn is taken off exactly, and the rest, at most an
/// eighth of a turn, goes through two short polynomials (least-squares fits of degree 7
/// and 8 on that interval, 1e-9 from exact in real arithmetic). Every direction sampler
/// takes one per sample; libm's `sincosf`, which must serve any angle, was 3.5% of a demo
/// pass.
pub fn sin_cos_turns(t: f32) -> (f32, f32) {
    const S: [f32; 4] = SIN_TURNS;
    const C: [f32; 4] = COS_TURNS;
    debug_assert!((0.0..=1.0).contains(&t), "{t} turns");
    // The nearest quarter: truncation rounds down for t >= 0, and is one instruction where
    // `round` is a libm call on baseline x86-64.
    let q = (t * 4.0 + 0.5) as i32;
    // Exact: t and q / 4 are within an eighth of a turn of each other (Sterbenz).
    let r = t - q as f32 * 0.25;
    let r2 = r * r;
    let s = r * (S[0] + r2 * (S[1] + r2 * (S[2] + r2 * S[3])));
    let c = 1.0 + r2 * (C[0] + r2 * (C[1] + r2 * (C[2] + r2 * C[3])));
    // Quarter turns on by bits, not by `match`: the quadrant of a sample is random, and a
    // jump on it was mispredicted three times in four. Odd quarters swap the pair; the
    // first is negated in quarters 2 and 3, the second in 1 and 2.
    let swap = 0u32.wrapping_sub((q & 1) as u32);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let first = (sb & !swap) | (cb & swap);
    let second = (cb & !swap) | (sb & swap);
    let sign = |bit: i32| ((bit & 2) as u32) << 30;
    (
        f32::from_bits(first ^ sign(q)),
        f32::from_bits(second ^ sign(q + 1)),
    )
}

/// Shirley and Chiu's concentric map of `u` in `[0, 1)^2` onto the unit disk: area
/// preserving, continuous, and with less distortion than polar mapping, so strata stay
/// compact (no rejection, so every sample lands).
pub fn concentric_disk(u: Point2) -> Point2 {
    let o = 2.0 * u - Point2::ONE;
    if o == Point2::ZERO {
        return Point2::ZERO;
    }
    // The angle in turns: pi/4 (y/x), or pi/2 - pi/4 (x/y), over 2 pi. One division and
    // selects, where two branches on random signs were mispredicted half the time.
    let x_major = o.x.abs() > o.y.abs();
    let (r, other) = if x_major { (o.x, o.y) } else { (o.y, o.x) };
    let q = 0.125 * (other / r);
    let turns = if x_major { q } else { 0.25 - q };
    // Negative angles are a whole turn on, where the quadrant arithmetic expects them.
    let (s, c) = sin_cos_turns(if turns < 0.0 { turns + 1.0 } else { turns });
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
            let cone = Cone::subtended_by_sphere(r, 4.0);
            let small = std::f32::consts::PI * r * r / 4.0;
            assert!((cone.solid_angle() / small - 1.0).abs() < 0.01, "r = {r}");
        }
        assert_eq!(Cone::subtended_by_sphere(0.0, 1.0).solid_angle(), 0.0);
        assert_eq!(
            Cone::from_half_angle(0.0).sample(Point2::new(0.7, 0.2)),
            Dir3::Z
        );
    }

    #[test]
    fn sin_cos_turns_is_within_2e_7_of_exact() {
        let mut worst = 0.0f64;
        for i in 0..=1_000_000u32 {
            let t = i as f32 / 1_000_000.0;
            let (s, c) = sin_cos_turns(t);
            let (es, ec) = (std::f64::consts::TAU * t as f64).sin_cos();
            worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
        }
        assert!(worst < 2e-7, "{worst}");
        // The quarter turns are exact, and the circle is closed.
        assert_eq!(sin_cos_turns(0.0), (0.0, 1.0));
        assert_eq!(sin_cos_turns(0.25), (1.0, -0.0));
        assert_eq!(sin_cos_turns(1.0), (0.0, 1.0));
    }
}
