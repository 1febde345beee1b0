//! The AVX2 kernels behind [`SphereLight::sample_packet`] and [`nearest_packet`], written in
//! [`crate::simd`]'s eight-lane operations with the scalar path's arithmetic lane for lane,
//! so that their answers are its answers bit for bit:
//! - a packet's cone samples toward one light: [`SphereLight::sample`]'s (the cone of
//!   [`Cone::subtended_by_sphere`], [`Cone::sample`] as [`cone_sample`] does it,
//!   [`Frame::from_z`] and the near-side distance). One sample is a chain of three square
//!   roots and two divisions, each waiting on the one before: one at a time, a packet's
//!   eight chains ran mostly one after another;
//! - the light a packet of rays meets first: each light's sphere tested against all the
//!   rays at once ([`sphere::avx2::intersect`], [`Sphere::intersect`]'s arithmetic).
//!
//! [`nearest_packet`]: super::nearest_packet
//! [`Cone::subtended_by_sphere`]: crate::sampling::warp::Cone::subtended_by_sphere
//! [`Cone::sample`]: crate::sampling::warp::Cone::sample
//! [`Frame::from_z`]: crate::math::Frame::from_z
//! [`Sphere::intersect`]: crate::geometry::Sphere::intersect

use super::SphereLight;
use crate::geometry::{sphere, Sphere};
use crate::math::{Point2Lanes, Point3, RayLanes};
use crate::sampling::warp::avx2::cone_sample;
use crate::simd::{lanes8, Avx2, Kernel, F8, LANES, M8};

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

/// Samples toward `light` from each of the [`LANES`] points `p` with the 2D samples `u`,
/// compiled with AVX2.
pub(super) fn sample(
    avx: Avx2,
    light: &SphereLight,
    p: &[Point3; LANES],
    u: &Point2Lanes,
) -> Samples {
    avx.run(Sample { light, p, u })
}

struct Sample<'a> {
    light: &'a SphereLight,
    p: &'a [Point3; LANES],
    u: &'a Point2Lanes,
}

impl Kernel for Sample<'_> {
    type Output = Samples;

    #[inline(always)]
    fn run(self, avx: Avx2) -> Samples {
        let Sample { light, p, u } = self;
        let (p, u) = (avx.vec3s(p), avx.points(u));
        let (zero, one, two) = (avx.splat(0.0), avx.splat(1.0), avx.splat(2.0));
        let r = avx.splat(light.radius);
        let c = light.center;
        let to_center = [
            avx.splat(c.x) - p[0],
            avx.splat(c.y) - p[1],
            avx.splat(c.z) - p[2],
        ];
        let [tx, ty, tz] = to_center;
        let d2 = tx * tx + ty * ty + tz * tz;
        let d = d2.sqrt();
        let cone = r.le(d).and(zero.lt(d)).bits();
        // Cone::subtended_by_sphere, its cosine, and the weight.
        let x = (r * r / d2).min(one);
        let one_minus_cos = x / (one + (one - x).sqrt());
        let factor = two / (d2 * (one + (one - one_minus_cos)));
        let axis = [tx / d, ty / d, tz / d];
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

/// The nearest of `lights` that each of up to [`LANES`] rays meets before `t_max[i]`: its
/// ray parameter and index, where there is one. Compiled with AVX2.
pub(super) fn nearest(
    avx: Avx2,
    lights: &[SphereLight],
    rays: &RayLanes,
    t_max: &[f32],
) -> [Option<(f32, usize)>; LANES] {
    avx.run(Nearest {
        lights,
        rays,
        t_max,
    })
}

struct Nearest<'a> {
    lights: &'a [SphereLight],
    rays: &'a RayLanes,
    t_max: &'a [f32],
}

impl Kernel for Nearest<'_> {
    type Output = [Option<(f32, usize)>; LANES];

    /// [`nearest`](super::nearest)'s loop, each light's test in lanes.
    #[inline(always)]
    fn run(self, avx: Avx2) -> Self::Output {
        let Nearest {
            lights,
            rays,
            t_max,
        } = self;
        // Lanes past the packet have an empty range.
        let origin = avx.f8s(&rays.origin);
        let dir = avx.f8s(&rays.dir);
        let mut limit = avx.f8(lanes8(|l| t_max.get(l).copied().unwrap_or(0.0)));
        let mut seen = [None; LANES];
        for (i, light) in lights.iter().enumerate() {
            if light.radius <= 0.0 {
                continue;
            }
            let sphere = Sphere {
                center: light.center,
                radius: light.radius,
            };
            let (t, hit) = sphere::avx2::intersect(avx, &sphere, &origin, &dir, limit);
            let hit = hit.bits();
            if hit == 0 {
                continue;
            }
            limit = F8::select(M8::from_bits(avx, hit), t, limit);
            let t = t.to_array();
            for (l, seen) in seen.iter_mut().enumerate() {
                if hit & (1 << l) != 0 {
                    *seen = Some((t[l], i));
                }
            }
        }
        seen
    }
}
