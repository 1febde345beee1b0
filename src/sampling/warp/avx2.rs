//! The warps lane for lane, for kernels written in [`crate::simd`]'s eight-lane operations:
//! each repeats its scalar function's arithmetic, operation for operation, so that a
//! kernel's samples are the scalar path's bit for bit.
//!
//! No closure here holds a lane operation: closures are compiled without AVX2, and the
//! intrinsics in them stay calls.

use super::{COS_TURNS, SIN_TURNS};
use crate::simd::{Avx2, F8, I8};

/// [`Cone::sample`](super::Cone::sample) lane for lane, for cones of `one_minus_cos`:
/// the local direction's `x`, `y` and `z`.
#[inline(always)]
pub fn cone_sample(avx: Avx2, one_minus_cos: F8, u: [F8; 2]) -> [F8; 3] {
    let (one, two) = (avx.splat(1.0), avx.splat(2.0));
    let h = u[0] * one_minus_cos;
    let sin_theta = (h * (two - h)).max(avx.splat(0.0)).sqrt();
    let (s, c) = sin_cos_turns(avx, u[1]);
    [c * sin_theta, s * sin_theta, one - h]
}

/// [`concentric_disk`](super::concentric_disk) lane for lane.
#[inline(always)]
pub fn concentric_disk(avx: Avx2, u: [F8; 2]) -> [F8; 2] {
    let (zero, one, two) = (avx.splat(0.0), avx.splat(1.0), avx.splat(2.0));
    let o = [two * u[0] - one, two * u[1] - one];
    let centre = o[0].eq(zero).and(o[1].eq(zero));
    let x_major = o[1].abs().lt(o[0].abs());
    let r = F8::select(x_major, o[0], o[1]);
    let other = F8::select(x_major, o[1], o[0]);
    let q = avx.splat(0.125) * (other / r);
    let turns = F8::select(x_major, q, avx.splat(0.25) - q);
    let turns = F8::select(turns.lt(zero), turns + one, turns);
    let (s, c) = sin_cos_turns(avx, turns);
    [
        F8::select(centre, zero, r * c),
        F8::select(centre, zero, r * s),
    ]
}

/// [`sin_cos_turns`](super::sin_cos_turns) lane for lane.
#[inline(always)]
pub fn sin_cos_turns(avx: Avx2, t: F8) -> (F8, F8) {
    let (s, c) = (SIN_TURNS, COS_TURNS);
    let q = (t * avx.splat(4.0) + avx.splat(0.5)).to_i32();
    let r = t - q.to_f32() * avx.splat(0.25);
    let r2 = r * r;
    let sin = r * (avx.splat(s[0]) + r2 * (avx.splat(s[1]) + r2 * polynomial(avx, r2, s[2], s[3])));
    let cos = avx.splat(1.0)
        + r2 * (avx.splat(c[0]) + r2 * (avx.splat(c[1]) + r2 * polynomial(avx, r2, c[2], c[3])));
    let one = avx.splat_i32(1);
    let swap = (q & one).eq(one);
    let (first, second) = (F8::select(swap, cos, sin), F8::select(swap, sin, cos));
    (
        first.flip_bits(sign_of_bit_1(avx, q)),
        second.flip_bits(sign_of_bit_1(avx, q + one)),
    )
}

/// `a + x b`.
#[inline(always)]
fn polynomial(avx: Avx2, x: F8, a: f32, b: f32) -> F8 {
    avx.splat(a) + x * avx.splat(b)
}

/// Bit 1 of each lane of `q` moved to the sign bit, the others cleared.
#[inline(always)]
fn sign_of_bit_1(avx: Avx2, q: I8) -> I8 {
    (q & avx.splat_i32(2)).shl::<30>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point2, Point2Lanes};
    use crate::sampling::warp::{self, Cone};
    use crate::simd::{lanes8, Kernel};

    /// Each warp of eight points in lanes, as arrays.
    struct Warps(Point2Lanes, f32);

    type Lanes = [[f32; 8]; 7];

    impl Kernel for Warps {
        type Output = Lanes;
        #[inline(always)]
        fn run(self, avx: Avx2) -> Lanes {
            let u = avx.points(&self.0);
            let (s, c) = sin_cos_turns(avx, u[1]);
            let d = concentric_disk(avx, u);
            let k = cone_sample(avx, avx.splat(self.1), u);
            [s, c, d[0], d[1], k[0], k[1], k[2]].map(F8::to_array)
        }
    }

    /// The lanes' answers are the scalar functions', bit for bit, at every quarter and
    /// eighth turn (the quadrant seams), the disk's centre and diagonals, and the square's
    /// edges.
    #[test]
    fn warps_in_lanes_are_the_scalar_warps() {
        let Some(avx) = Avx2::detect() else {
            return; // no AVX2 here: callers take the scalar path
        };
        let mut values: Vec<f32> = (0..=16).map(|i| i as f32 / 16.0).collect();
        values.extend([1e-7, 0.499_999_97, 0.500_000_06, 0.999_999_94, 0.3, 0.7]);
        let points: Vec<Point2> = values
            .iter()
            .flat_map(|&x| values.iter().map(move |&y| Point2::new(x, y)))
            .collect();
        for one_minus_cos in [0.0, 1e-9, 0.02, 1.0, 2.0] {
            let cone = Cone { one_minus_cos };
            for chunk in points.chunks(8) {
                // Lanes past the chunk repeat its first point.
                let p = lanes8(|l| *chunk.get(l).unwrap_or(&chunk[0]));
                let got = avx.run(Warps(Point2Lanes::of(&p), one_minus_cos));
                for (l, &u) in p.iter().enumerate() {
                    let (s, c) = warp::sin_cos_turns(u.y);
                    let d = warp::concentric_disk(u);
                    let k = cone.sample(u);
                    let want = [s, c, d.x, d.y, k.x, k.y, k.z];
                    for (w, g) in want.iter().zip(got) {
                        assert_eq!(w.to_bits(), g[l].to_bits(), "{u:?}, cone {one_minus_cos}");
                    }
                }
            }
        }
    }
}
