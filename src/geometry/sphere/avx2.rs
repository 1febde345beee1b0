//! [`Sphere::intersect`] for eight rays at once, in [`crate::simd`]'s eight-lane
//! operations with its arithmetic lane for lane (and so [`super::Sphere4`]'s), so that each
//! lane's answer is its ray's alone, bit for bit: the packet walk's spheres and the lights a
//! packet of camera rays sees.

use super::Sphere;
use crate::simd::{Avx2, F8, M8};

/// Each lane's ray parameter of its ray (`origin`, unit `dir`, by component) on `s`, over
/// the range `(0, max)`: valid where the mask is set.
#[inline(always)]
pub(crate) fn intersect(
    avx: Avx2,
    s: &Sphere,
    origin: &[F8; 3],
    dir: &[F8; 3],
    max: F8,
) -> (F8, M8) {
    let c = s.center;
    let zero = avx.splat(0.0);
    let f = [
        origin[0] - avx.splat(c.x),
        origin[1] - avx.splat(c.y),
        origin[2] - avx.splat(c.z),
    ];
    let b = -(f[0] * dir[0] + f[1] * dir[1] + f[2] * dir[2]);
    let closest = [f[0] + b * dir[0], f[1] + b * dir[1], f[2] + b * dir[2]];
    let r2 = avx.splat(s.radius * s.radius);
    let disc = r2 - (closest[0] * closest[0] + closest[1] * closest[1] + closest[2] * closest[2]);
    let c = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) - r2;
    // NaN where the discriminant is negative: those lanes are masked off below.
    let q = b + disc.sqrt().copysign(b);
    let (t0, t1) = (c / q, q);
    let ordered = t0.le(t1);
    let near = F8::select(ordered, t0, t1);
    let far = F8::select(ordered, t1, t0);
    let near_in = zero.lt(near).and(near.lt(max));
    let far_in = zero.lt(far).and(far.lt(max));
    let t = F8::select(near_in, near, far);
    (t, zero.lt(disc).and(near_in.or(far_in)))
}
