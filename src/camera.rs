//! The pinhole camera: where each film position looks.
//!
//! Film coordinates run from (0, 0) at the top-left corner of the image to (1, 1) at the
//! bottom-right, x to the right and y down, as image rows are stored.

use crate::math::{Dir3, Point2, Point3, Ray};

/// A pinhole camera with an orthonormal view basis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Centre of projection.
    pub eye: Point3,
    /// Unit vector to the right on the image.
    right: Dir3,
    /// Unit vector up on the image.
    up: Dir3,
    /// Unit viewing direction.
    forward: Dir3,
    /// `tan(fov / 2)`: half the image height at unit distance.
    tan_half_fov: f32,
}

impl Camera {
    /// A camera at `eye` looking at `look_at`, with `up` giving the image's up direction and
    /// `fov_degrees` the vertical field of view. The caller guarantees `eye != look_at`, `up`
    /// not parallel to the view direction and `fov` in (0, 180) (the scene loader checks).
    pub fn new(eye: Point3, look_at: Point3, up: Dir3, fov_degrees: f32) -> Self {
        let forward = (look_at - eye).normalize();
        let right = forward.cross(up).normalize();
        Self {
            eye,
            right,
            up: right.cross(forward),
            forward,
            tan_half_fov: (0.5 * fov_degrees.to_radians()).tan(),
        }
    }

    /// Unit viewing direction.
    pub fn forward(&self) -> Dir3 {
        self.forward
    }

    /// The primary ray through film position `film` of an image `aspect = width / height`.
    pub fn ray(&self, film: Point2, aspect: f32) -> Ray {
        let x = (2.0 * film.x - 1.0) * self.tan_half_fov * aspect;
        let y = (1.0 - 2.0 * film.y) * self.tan_half_fov;
        let dir = (self.forward + x * self.right + y * self.up).normalize();
        Ray::new(self.eye, dir)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_looks_forward_and_corners_span_the_fov() {
        let cam = Camera::new(Point3::ZERO, -Point3::Z, Dir3::Y, 90.0);
        let c = cam.ray(Point2::splat(0.5), 2.0);
        assert!((c.dir - -Dir3::Z).length() < 1e-6);
        // Top edge at 45 degrees up for a 90 degree vertical fov; image top is +y.
        let top = cam.ray(Point2::new(0.5, 0.0), 2.0);
        assert!((top.dir.y - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        let right = cam.ray(Point2::new(1.0, 0.5), 2.0);
        assert!(right.dir.x > 0.0 && (right.dir.x / -right.dir.z - 2.0).abs() < 1e-5);
    }
}
