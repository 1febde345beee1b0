//! Distances between images of the same size (linear RGB, row-major): what the tests, the
//! stability suite and `penumbra chart` measure an image's error with.

use crate::color::{luminance, Rgb};

/// Root mean square difference over every channel of every pixel.
pub fn rmse(a: &[Rgb], b: &[Rgb]) -> f64 {
    mean_square(a, b, |x, y| (x - y).as_dvec3().length_squared() / 3.0).sqrt()
}

/// Root mean square difference of the pixels' luminance: the quantity the film's error
/// estimate ([`crate::film::Film::estimated_rmse`]) estimates.
pub fn luminance_rmse(a: &[Rgb], b: &[Rgb]) -> f64 {
    mean_square(a, b, |x, y| ((luminance(x) - luminance(y)) as f64).powi(2)).sqrt()
}

fn mean_square(a: &[Rgb], b: &[Rgb], square: impl Fn(Rgb, Rgb) -> f64) -> f64 {
    assert_eq!(a.len(), b.len(), "images of the same size");
    let sum: f64 = a.iter().zip(b).map(|(x, y)| square(*x, *y)).sum();
    sum / a.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_of_known_images() {
        let a = [Rgb::ZERO, Rgb::ONE];
        let b = [Rgb::new(0.3, 0.0, 0.0), Rgb::ONE];
        // One pixel of two differs in one channel of three by 0.3: sqrt(0.09 / 6).
        assert!((rmse(&a, &b) - (0.09f64 / 6.0).sqrt()).abs() < 1e-7);
        let l = luminance(b[0]) as f64;
        assert!((luminance_rmse(&a, &b) - (l * l / 2.0).sqrt()).abs() < 1e-7);
        assert_eq!(rmse(&a, &a), 0.0);
    }
}
