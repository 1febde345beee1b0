//! The AVX2 kernel behind [`Camera::ray_packet`]: a packet's camera rays worked out in
//! [`crate::simd`]'s eight-lane operations with [`Camera::ray`]'s arithmetic lane for lane
//! (the lens sample as [`concentric_disk`] does it), so the rays are `ray`'s bit for bit.
//!
//! A ray's direction is a chain of a square root and a division on the sum of its film
//! position's products: one ray at a time, a packet's eight chains ran mostly one after
//! another. No closure here holds a lane operation: closures are compiled without AVX2,
//! and the intrinsics in them stay calls.

use super::Camera;
use crate::math::{Point2Lanes, RayLanes};
use crate::sampling::warp::avx2::concentric_disk;
use crate::simd::{normalize3, Avx2, Kernel, F8};

/// The origins and unit directions of the rays through film positions `film` and lens
/// samples `lens`, lane by lane, into `rays`, compiled with AVX2.
pub(super) fn rays(
    avx: Avx2,
    camera: &Camera,
    (film, aspect, lens): (&Point2Lanes, f32, &Point2Lanes),
    rays: &mut RayLanes,
) {
    avx.run(Packet {
        camera,
        film,
        aspect,
        lens,
        rays,
    })
}

struct Packet<'a> {
    camera: &'a Camera,
    film: &'a Point2Lanes,
    aspect: f32,
    lens: &'a Point2Lanes,
    rays: &'a mut RayLanes,
}

impl Kernel for Packet<'_> {
    type Output = ();

    #[inline(always)]
    fn run(self, avx: Avx2) {
        let Packet {
            camera: c,
            film,
            aspect,
            lens,
            rays,
        } = self;
        let film = avx.points(film);
        let (one, two) = (avx.splat(1.0), avx.splat(2.0));
        let tan = avx.splat(c.tan_half_fov);
        let x = (two * film[0] - one) * tan * avx.splat(aspect);
        let y = (one - two * film[1]) * tan;
        let through = [0, 1, 2].map(|k| (c.forward[k], c.right[k], c.up[k]));
        let through = [
            along(avx, through[0], x, y),
            along(avx, through[1], x, y),
            along(avx, through[2], x, y),
        ];
        let eye = [avx.splat(c.eye.x), avx.splat(c.eye.y), avx.splat(c.eye.z)];
        if !c.has_lens() {
            rays.origin = eye.map(F8::to_array);
            rays.dir = normalize3(avx, through).map(F8::to_array);
            return;
        }
        let disk = concentric_disk(avx, avx.points(lens));
        let aperture = avx.splat(c.aperture);
        let (dx, dy) = (aperture * disk[0], aperture * disk[1]);
        let f = avx.splat(c.focus_distance);
        let mut origin = eye;
        let mut to_focus = eye;
        for k in 0..3 {
            origin[k] = eye[k] + dx * avx.splat(c.right[k]) + dy * avx.splat(c.up[k]);
            to_focus[k] = (eye[k] + f * through[k]) - origin[k];
        }
        rays.origin = origin.map(F8::to_array);
        rays.dir = normalize3(avx, to_focus).map(F8::to_array);
    }
}

/// One component of `forward + x right + y up`, from the three vectors' components.
#[inline(always)]
fn along(avx: Avx2, (forward, right, up): (f32, f32, f32), x: F8, y: F8) -> F8 {
    avx.splat(forward) + x * avx.splat(right) + y * avx.splat(up)
}
