//! The AVX2 kernel behind [`SphereLight::sample_packet`]: a packet's cone samples toward
//! one light, worked out in [`crate::simd`]'s eight-lane operations with
//! [`SphereLight::sample`]'s arithmetic lane for lane (the cone of
//! [`Cone::subtended_by_sphere`], [`Cone::sample`] as [`cone_sample`] does it,
//! [`Frame::from_z`] and the near-side distance), so the samples are `sample`'s bit for
//! bit.
//!
//! One sample is a chain of three square roots and two divisions, each waiting on the one
//! before: one at a time, a packet's eight chains ran mostly one after another.
//!
//! [`Cone::subtended_by_sphere`]: crate::sampling::warp::Cone::subtended_by_sphere
//! [`Cone::sample`]: crate::sampling::warp::Cone::sample
//! [`Frame::from_z`]: crate::math::Frame::from_z

use super::SphereLight;
use crate::math::{Point2, Point3};
use crate::sampling::warp::avx2::cone_sample;
use crate::simd::{lanes8, Avx2, Kernel, F8, LANES};

/// A packet's samples, lane by lane: what [`SphereLight::sample`] returns, for the lanes
/// in `cone`.
pub(super) struct Samples {
    /// The unit directions' components.
    pub dir: [[f32; LANES]; 3],
    pub distance: [f32; LANES],
    /// The weight over the light's intensity.
    pub factor: [f32; LANES],
    pub pdf: [f32; LANES],
    /// Bit `i` set where lane `i` takes the cone branch (`d >= r` and `d > 0`); the others
    /// (inside the light, at a point light's centre) are `sample`'s to do one by one.
    pub cone: u32,
}

/// Samples toward `light` from each of up to [`LANES`] points `p` with the 2D samples `u`,
/// compiled with AVX2.
pub(super) fn sample(avx: Avx2, light: &SphereLight, p: &[Point3], u: &[Point2]) -> Samples {
    avx.run(Sample { light, p, u })
}

struct Sample<'a> {
    light: &'a SphereLight,
    p: &'a [Point3],
    u: &'a [Point2],
}

impl Kernel for Sample<'_> {
    type Output = Samples;

    #[inline(always)]
    fn run(self, avx: Avx2) -> Samples {
        let Sample { light, p, u } = self;
        // Lanes past the packet repeat its first, and are masked off.
        let p = lanes8(|l| *p.get(l).unwrap_or(&p[0]));
        let u = lanes8(|l| *u.get(l).unwrap_or(&u[0]));
        let valid = (1u32 << self.p.len()) - 1;
        let (zero, one, two) = (avx.splat(0.0), avx.splat(1.0), avx.splat(2.0));
        let r = avx.splat(light.radius);
        let c = light.center;
        let to_center = [
            avx.splat(c.x) - avx.f8(lanes8(|l| p[l].x)),
            avx.splat(c.y) - avx.f8(lanes8(|l| p[l].y)),
            avx.splat(c.z) - avx.f8(lanes8(|l| p[l].z)),
        ];
        let [tx, ty, tz] = to_center;
        let d2 = tx * tx + ty * ty + tz * tz;
        let d = d2.sqrt();
        let cone = r.le(d).and(zero.lt(d)).bits() & valid;
        // Cone::subtended_by_sphere, its cosine, and the weight.
        let x = (r * r / d2).min(one);
        let one_minus_cos = x / (one + (one - x).sqrt());
        let factor = two / (d2 * (one + (one - one_minus_cos)));
        let axis = [tx / d, ty / d, tz / d];
        let u = [avx.f8(lanes8(|l| u[l].x)), avx.f8(lanes8(|l| u[l].y))];
        let local = cone_sample(avx, one_minus_cos, u);
        let dir = to_world(avx, axis, local);
        // The near side, as `sample` finds it for d >= r.
        let sin2 = local[0] * local[0] + local[1] * local[1];
        let root = (r * r - d * d * sin2).max(zero).sqrt();
        let near = d * local[2] - root;
        let far = (d * local[2] + root).max(zero);
        let distance = F8::select(zero.lt(near), near, far);
        Samples {
            dir: [dir[0].to_array(), dir[1].to_array(), dir[2].to_array()],
            distance: distance.to_array(),
            factor: factor.to_array(),
            pdf: (one / (avx.splat(std::f32::consts::TAU) * one_minus_cos)).to_array(),
            cone,
        }
    }
}

// No closure below holds a lane operation: closures are compiled without AVX2, and the
// intrinsics in them stay calls.

/// `Frame::from_z(z).to_world(v)` lane for lane.
#[inline(always)]
fn to_world(avx: Avx2, z: [F8; 3], v: [F8; 3]) -> [F8; 3] {
    let one = avx.splat(1.0);
    let sign = one.copysign(z[2]);
    let a = avx.splat(-1.0) / (sign + z[2]);
    let b = z[0] * z[1] * a;
    let x = [one + sign * z[0] * z[0] * a, sign * b, -sign * z[0]];
    let y = [b, sign + z[1] * z[1] * a, -z[1]];
    [
        v[0] * x[0] + v[1] * y[0] + v[2] * z[0],
        v[0] * x[1] + v[1] * y[1] + v[2] * z[1],
        v[0] * x[2] + v[1] * y[2] + v[2] * z[2],
    ]
}
