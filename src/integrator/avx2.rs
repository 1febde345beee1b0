//! The AVX2 kernels of a packet's light sampling, written in [`crate::simd`]'s eight-lane
//! operations with the scalar path's arithmetic lane for lane, so that their answers are
//! its answers bit for bit: the lit lanes' shadow-ray origins ([`Hit::above`]),
//! [`Integrator::shadow_ray`]'s tests for the plain lanes (see [`LitLanes`]), and the sums
//! of what the unblocked shadow rays add. One lane at a time, each origin was three chains
//! of integer steps and branches, each test a chain of dot products and branches, and
//! each sum a branch.
//!
//! [`Integrator::shadow_ray`]: super::Integrator::shadow_ray
//! [`Hit::above`]: crate::geometry::Hit::above

use super::{LaneColors, LaneSums, LitLanes};
use crate::light::LightSamples;
use crate::math::Point3;
use crate::simd::{dot3, Avx2, Kernel, F8, LANES, M8};

/// [`offset_ray_origin`](crate::math::offset_ray_origin) of each lane's point `p` along its normal `n` (by component), for
/// normals within `[-1, 1]`, where the conversion to an integer cannot overflow.
pub(super) fn above(avx: Avx2, p: &[Point3; LANES], n: &[[f32; LANES]; 3]) -> [[f32; LANES]; 3] {
    avx.run(Above { p, n })
}

/// The shadow rays of samples `s` that a diffuse surface counts, by lane (the light above
/// the geometric surface and in front of the shading normal), and what each adds to its
/// lane's irradiance when unblocked: `weight * cos`, as `shadow_ray` works it out.
pub(super) fn diffuse(avx: Avx2, s: &LightSamples, lanes: &LitLanes) -> (u32, LaneColors) {
    avx.run(Diffuse { s, lanes })
}

/// Adds `add` to `sums` in the lanes of `lanes`.
pub(super) fn accumulate(avx: Avx2, sums: &mut LaneSums, add: &LaneSums, lanes: u32) {
    avx.run(Accumulate { sums, add, lanes })
}

struct Diffuse<'a, 's, 'f> {
    s: &'a LightSamples,
    lanes: &'a LitLanes<'s, 'f>,
}

impl Kernel for Diffuse<'_, '_, '_> {
    type Output = (u32, LaneColors);

    #[inline(always)]
    fn run(self, avx: Avx2) -> Self::Output {
        let Diffuse { s, lanes } = self;
        let dir = load3(avx, &s.dir);
        // `s.dir.dot(n)`: glam's order of the sums, which `dot3` keeps.
        let cos = dot3(&dir, &load3(avx, &lanes.shading));
        let up = dot3(&dir, &load3(avx, &lanes.normal));
        let zero = avx.splat(0.0);
        let through = zero.lt(cos).and(zero.lt(up)).bits();
        let w = load3(avx, &s.weight);
        // No closure holds a lane operation: closures are compiled without AVX2.
        let add = [
            (w[0] * cos).to_array(),
            (w[1] * cos).to_array(),
            (w[2] * cos).to_array(),
        ];
        (through, LaneColors(add))
    }
}

struct Accumulate<'a> {
    sums: &'a mut LaneSums,
    add: &'a LaneSums,
    lanes: u32,
}

impl Kernel for Accumulate<'_> {
    type Output = ();

    #[inline(always)]
    fn run(self, avx: Avx2) {
        let keep = M8::from_bits(avx, self.lanes);
        let zero = avx.splat(0.0);
        let pairs = [
            (&mut self.sums.e, &self.add.e),
            (&mut self.sums.g, &self.add.g),
        ];
        for (sum, add) in pairs {
            for c in 0..3 {
                let more = F8::select(keep, avx.f8(add.0[c]), zero);
                sum.0[c] = (avx.f8(sum.0[c]) + more).to_array();
            }
        }
    }
}

struct Above<'a> {
    p: &'a [Point3; LANES],
    n: &'a [[f32; LANES]; 3],
}

impl Kernel for Above<'_> {
    type Output = [[f32; LANES]; 3];

    #[inline(always)]
    fn run(self, avx: Avx2) -> Self::Output {
        let (p, n) = (avx.vec3s(self.p), load3(avx, self.n));
        [
            offset(avx, p[0], n[0]).to_array(),
            offset(avx, p[1], n[1]).to_array(),
            offset(avx, p[2], n[2]).to_array(),
        ]
    }
}

/// One coordinate's step of [`offset_ray_origin`](crate::math::offset_ray_origin), lane for lane. Its `-of_i` is the
/// truncation of `-(256 n)`: truncation toward zero is symmetric, and AVX2 has no
/// integer negation.
#[inline(always)]
fn offset(avx: Avx2, p: F8, n: F8) -> F8 {
    let scaled = avx.splat(256.0) * n;
    let (up, down) = (
        F8::from_bits(scaled.to_i32()),
        F8::from_bits((-scaled).to_i32()),
    );
    let step = F8::select(p.lt(avx.splat(0.0)), down, up).to_bits();
    let moved = F8::from_bits(p.to_bits() + step);
    let near = p + avx.splat(1.0 / 65536.0) * n;
    F8::select(p.abs().lt(avx.splat(1.0 / 32.0)), near, moved)
}

/// Three components' lanes.
#[inline(always)]
fn load3(avx: Avx2, v: &[[f32; LANES]; 3]) -> [F8; 3] {
    [avx.f8(v[0]), avx.f8(v[1]), avx.f8(v[2])]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{offset_ray_origin, Dir3, Point2};
    use crate::sampling::rng::{hash_with, unit_pair};
    use crate::sampling::warp::Cone;

    #[test]
    fn origins_in_lanes_are_offset_ray_origins() {
        let Some(avx) = Avx2::detect() else {
            return;
        };
        // Coordinates on both sides of the near-origin threshold (1/32), signed zeros,
        // tiny and huge ones; the axes and normals in every direction.
        let coords = [
            0.0,
            -0.0,
            1e-30,
            -1e-30,
            0.031_25,
            -0.031_25,
            0.031_249_998,
            0.5,
            -0.75,
            3.0,
            -1e4,
            1e7,
            -3e30,
            123.456,
        ];
        let pick = |i: u64| coords[(hash_with(i, 3) % coords.len() as u64) as usize];
        let sphere = Cone::from_half_angle(std::f32::consts::PI);
        for k in 0..400u64 {
            let (mut p, mut n) = ([Point3::ZERO; LANES], [[0.0; LANES]; 3]);
            for l in 0..LANES {
                let key = k * LANES as u64 + l as u64;
                p[l] = Point3::new(pick(3 * key), pick(3 * key + 1), pick(3 * key + 2));
                let dir = match key % 5 {
                    0 => Dir3::X,
                    1 => -Dir3::Y,
                    2 => Dir3::Z,
                    _ => sphere.sample(Point2::from(unit_pair(hash_with(key, 5)))),
                };
                for c in 0..3 {
                    n[c][l] = dir[c];
                }
            }
            let got = above(avx, &p, &n);
            for l in 0..LANES {
                let dir = Dir3::new(n[0][l], n[1][l], n[2][l]);
                let want = offset_ray_origin(p[l], dir);
                for c in 0..3 {
                    assert_eq!(got[c][l].to_bits(), want[c].to_bits(), "{:?} {dir:?}", p[l]);
                }
            }
        }
    }
}
