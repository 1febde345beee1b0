//! The camera: a pinhole, or a thin lens when it has an aperture, with a shutter interval.
//!
//! Film coordinates run from (0, 0) at the top-left corner of the image to (1, 1) at the
//! bottom-right, x to the right and y down, as image rows are stored.
//!
//! Scene block:
//! ```toml
//! [camera]
//! eye = [0.0, 1.5, 6.0]
//! look_at = [0.0, 0.8, 0.0]
//! up = [0.0, 1.0, 0.0]
//! fov = 40.0               # vertical field of view, degrees
//! aperture = 0.0           # lens radius, scene units; 0 = pinhole (no lens sampling)
//! focus_distance = 6.04    # distance to the plane in focus (default |look_at - eye|)
//! shutter = [0.0, 0.0]     # open and close times; equal = no motion blur
//! ```
//! With `up` left out and the view straight down, the image's up is -z (+z straight up).

use crate::math::{packet_len, Dir3, Point2, Point2Lanes, Point3, Ray, RayLanes};
use crate::sampling::warp::concentric_disk;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;
use crate::simd::LANES;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// A camera with an orthonormal view basis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Centre of projection (the lens centre).
    pub eye: Point3,
    /// Unit vector to the right on the image.
    right: Dir3,
    /// Unit vector up on the image.
    up: Dir3,
    /// Unit viewing direction.
    forward: Dir3,
    /// `tan(fov / 2)`: half the image height at unit distance.
    tan_half_fov: f32,
    /// Lens radius, scene units; 0 for a pinhole.
    pub aperture: f32,
    /// Distance along `forward` to the plane in perfect focus.
    pub focus_distance: f32,
    /// Shutter open and close times.
    pub shutter: [f32; 2],
}

impl Camera {
    /// A pinhole camera at `eye` looking at `look_at`, with `up` giving the image's up
    /// direction and `fov_degrees` the vertical field of view, focused at `look_at`, shutter
    /// closed at time 0. The caller guarantees `eye != look_at`, `up` not parallel to the
    /// view direction and `fov` in (0, 180) (the scene loader checks).
    ///
    /// An `up` parallel to the view (the default +y when looking straight down or up) is
    /// replaced by -z looking down and +z looking up (by ±y if `up` is near z): the image's
    /// top is then where it was for a camera tilted down (up) from a view along -z.
    pub fn new(eye: Point3, look_at: Point3, up: Dir3, fov_degrees: f32) -> Self {
        let forward = (look_at - eye).normalize();
        let mut right = forward.cross(up.normalize());
        if right.length_squared() < 1e-12 {
            let across = if up.z.abs() < 0.9 { Dir3::Z } else { Dir3::Y };
            right = forward.cross(across * forward.dot(up).signum());
        }
        let right = right.normalize();
        Self {
            eye,
            right,
            up: right.cross(forward),
            forward,
            tan_half_fov: (0.5 * fov_degrees.to_radians()).tan(),
            aperture: 0.0,
            focus_distance: (look_at - eye).length(),
            shutter: [0.0, 0.0],
        }
    }

    /// Unit viewing direction.
    pub fn forward(&self) -> Dir3 {
        self.forward
    }

    /// Whether rays need a lens sample (the aperture is open).
    pub fn has_lens(&self) -> bool {
        self.aperture > 0.0
    }

    /// Whether rays need a time sample (the shutter is open for a while).
    pub fn has_motion(&self) -> bool {
        self.shutter[1] > self.shutter[0]
    }

    /// The time for a uniform sample `u` in `[0, 1)`: open plus `u` of the interval.
    pub fn time(&self, u: f32) -> f32 {
        self.shutter[0] + u * (self.shutter[1] - self.shutter[0])
    }

    /// The primary ray through film position `film` of an image `aspect = width / height`,
    /// through lens sample `lens` (in `[0, 1)^2`; ignored by a pinhole) at `time`.
    pub fn ray(&self, film: Point2, aspect: f32, lens: Point2, time: f32) -> Ray {
        let x = (2.0 * film.x - 1.0) * self.tan_half_fov * aspect;
        let y = (1.0 - 2.0 * film.y) * self.tan_half_fov;
        let through = self.forward + x * self.right + y * self.up;
        if !self.has_lens() {
            return Ray::at_time(self.eye, through.normalize(), time);
        }
        // Thin lens: every ray through film point p meets the pinhole ray of p on the
        // focus plane, wherever it crosses the lens.
        let focus = self.eye + self.focus_distance * through;
        let d = self.aperture * concentric_disk(lens);
        let origin = self.eye + d.x * self.right + d.y * self.up;
        Ray::at_time(origin, (focus - origin).normalize(), time)
    }

    /// [`Self::ray`] of each lane of `samples`, in that lane: the same rays bit for bit,
    /// worked out eight at a time where the CPU has AVX2.
    pub fn ray_packet(&self, samples: &CameraSamples, aspect: f32) -> RayLanes {
        let mut rays = RayLanes::new(samples.count());
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            avx2::rays(avx, self, (&samples.film, aspect, &samples.lens), &mut rays);
            rays.time = samples.time;
            return rays;
        }
        for l in 0..samples.count() {
            let (film, lens) = (samples.film.get(l), samples.lens.get(l));
            rays.set(l, &self.ray(film, aspect, lens, samples.time[l]));
        }
        rays
    }
}

/// A packet's camera samples, lane by lane (lane `i`: ray `i`): film positions, lens
/// samples (in `[0, 1)^2`, read only by a lens) and instants, as [`Camera::ray`] takes
/// them. Lanes past [`CameraSamples::count`] hold values no one reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSamples {
    /// Film positions (see the module's coordinates).
    pub film: Point2Lanes,
    /// Lens samples.
    pub lens: Point2Lanes,
    /// Instants, in the shutter interval.
    pub time: [f32; LANES],
    /// The rays: lanes `0..len`, 1 to [`LANES`] of them.
    len: usize,
}

impl CameraSamples {
    /// `len` rays' samples: pinhole rays at instant 0 until the lanes are filled in.
    ///
    /// # Panics
    /// If `len` is 0 or over [`LANES`].
    pub fn new(len: usize) -> Self {
        Self {
            film: Point2Lanes::default(),
            lens: Point2Lanes::splat(Point2::splat(0.5)),
            time: [0.0; LANES],
            len: packet_len(len),
        }
    }

    /// How many rays there are.
    pub fn count(&self) -> usize {
        self.len
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CENTRE: Point2 = Point2::new(0.5, 0.5);

    /// A packet's rays are [`Camera::ray`]'s, bit for bit, lane by lane.
    fn packet_agrees(cam: &Camera, film: &[Point2], lens: &[Point2], time: &[f32]) {
        let bits = |r: &Ray| {
            let (o, d) = (r.origin, r.dir);
            [o.x, o.y, o.z, d.x, d.y, d.z, r.time].map(f32::to_bits)
        };
        let mut samples = CameraSamples::new(film.len());
        (samples.film, samples.lens) = (Point2Lanes::of(film), Point2Lanes::of(lens));
        samples.time[..time.len()].copy_from_slice(time);
        let packet = cam.ray_packet(&samples, 1.5);
        assert_eq!(packet.count(), film.len());
        for l in 0..film.len() {
            let want = cam.ray(film[l], 1.5, lens[l], time[l]);
            assert_eq!(
                bits(&packet.ray(l)),
                bits(&want),
                "lane {l}: {:?} {:?}",
                film[l],
                lens[l]
            );
        }
    }

    #[test]
    fn a_packet_of_rays_is_each_ray_alone_at_the_lens_seams() {
        // The lens's centre, its diagonals (where the concentric map changes octant) and
        // edges, film corners; a pinhole and a lens.
        let seams = [0.0, 0.25, 0.5, 0.75, 0.999_999_94];
        let points: Vec<Point2> = seams
            .iter()
            .flat_map(|&x| seams.iter().map(move |&y| Point2::new(x, y)))
            .collect();
        let mut cam = Camera::new(Point3::new(1.0, 2.0, 3.0), Point3::ZERO, Dir3::Y, 50.0);
        for aperture in [0.0, 0.3] {
            cam.aperture = aperture;
            for (film, lens) in points.chunks(8).zip(points.chunks(8).rev()) {
                let n = film.len().min(lens.len());
                packet_agrees(&cam, &film[..n], &lens[..n], &vec![0.5; n]);
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn a_packet_of_rays_is_each_ray_alone(
            eye in proptest::array::uniform3(-20.0f32..20.0),
            at in proptest::array::uniform3(-20.0f32..20.0),
            fov in 1.0f32..170.0,
            aperture in proptest::sample::select(vec![0.0f32, 0.01, 0.5, 3.0]),
            focus in 0.1f32..100.0,
            lanes in proptest::collection::vec(
                (0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0), 1..=LANES),
        ) {
            let (eye, at) = (Point3::from(eye), Point3::from(at));
            proptest::prop_assume!(eye.distance(at) > 1e-3);
            let mut cam = Camera::new(eye, at, Dir3::Y, fov);
            cam.aperture = aperture;
            cam.focus_distance = focus;
            let film: Vec<Point2> = lanes.iter().map(|l| Point2::new(l.0, l.1)).collect();
            let lens: Vec<Point2> = lanes.iter().map(|l| Point2::new(l.2, l.3)).collect();
            let time: Vec<f32> = lanes.iter().map(|l| l.4).collect();
            packet_agrees(&cam, &film, &lens, &time);
        }
    }

    #[test]
    fn centre_looks_forward_and_corners_span_the_fov() {
        let cam = Camera::new(Point3::ZERO, -Point3::Z, Dir3::Y, 90.0);
        let c = cam.ray(CENTRE, 2.0, CENTRE, 0.0);
        assert!((c.dir - -Dir3::Z).length() < 1e-6);
        // Top edge at 45 degrees up for a 90 degree vertical fov; image top is +y.
        let top = cam.ray(Point2::new(0.5, 0.0), 2.0, CENTRE, 0.0);
        assert!((top.dir.y - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        let right = cam.ray(Point2::new(1.0, 0.5), 2.0, CENTRE, 0.0);
        assert!(right.dir.x > 0.0 && (right.dir.x / -right.dir.z - 2.0).abs() < 1e-5);
    }

    #[test]
    fn a_vertical_view_with_the_default_up_keeps_a_basis() {
        // Without the fallback, forward x up is 0 and every ray direction is NaN.
        let down = Camera::new(Point3::Y * 10.0, Point3::ZERO, Dir3::Y, 40.0);
        let top = down.ray(Point2::new(0.5, 0.0), 1.0, CENTRE, 0.0);
        assert!(
            top.dir.is_finite() && top.dir.z < 0.0,
            "image top is -z: {}",
            top.dir
        );
        let right = down.ray(Point2::new(1.0, 0.5), 1.0, CENTRE, 0.0);
        assert!(right.dir.x > 0.0, "image right stays +x: {}", right.dir);
        let up = Camera::new(Point3::ZERO, Point3::Y * 3.0, Dir3::Y, 40.0);
        let top = up.ray(Point2::new(0.5, 0.0), 1.0, CENTRE, 0.0);
        assert!(
            top.dir.is_finite() && top.dir.z > 0.0,
            "image top is +z: {}",
            top.dir
        );
    }

    #[test]
    fn lens_rays_meet_on_the_focus_plane() {
        let mut cam = Camera::new(Point3::ZERO, -Point3::Z * 4.0, Dir3::Y, 40.0);
        cam.aperture = 0.5;
        let film = Point2::new(0.3, 0.6);
        let pin = cam.ray(film, 1.5, CENTRE, 0.0);
        for lens in [
            Point2::new(0.1, 0.2),
            Point2::new(0.9, 0.5),
            Point2::new(0.4, 0.99),
        ] {
            let r = cam.ray(film, 1.5, lens, 0.0);
            assert!(r.origin.length() <= 0.5 + 1e-6 && r.origin.z == 0.0);
            // Both reach z = -4 at the same point.
            let at = |r: &Ray| r.at(-4.0 / r.dir.z);
            assert!((at(&r) - at(&pin)).length() < 1e-4);
        }
    }
}
