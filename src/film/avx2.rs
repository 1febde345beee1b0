//! The AVX2 kernel behind the film's sums: a run of a pass's samples as fixed-point units,
//! eight channels at a time, [`Fixed::unit`]'s rounding lane for lane, so that the sums
//! are the scalar path's bit for bit. Within `(-2^50, 2^50)` units (radiance below 1024)
//! adding the half and truncating is exact, and the whole number left converts to an
//! integer through its bits (AVX2 has no `f64` to `i64` conversion): added to `1.5 * 2^52`
//! it lies where consecutive doubles are consecutive integers. Other values (NaN, the
//! largest) are left to the scalar path.
//!
//! [`Fixed::unit`]: super::Fixed::unit

use super::Fixed;
use crate::simd::{Avx2, Kernel, D4, L4, LANES};

/// What [`units`] writes for a value it leaves to [`Fixed::unit`]: no value within its
/// range has it.
pub(super) const SLOW: i64 = i64::MIN;

/// Each of `v`'s values in units of [`Fixed::QUANTUM`] into `out` (as long), as
/// [`Fixed::unit`] rounds it, or [`SLOW`].
pub(super) fn units(avx: Avx2, v: &[f32], out: &mut [i64]) {
    avx.run(Units { v, out })
}

struct Units<'a> {
    v: &'a [f32],
    out: &'a mut [i64],
}

impl Kernel for Units<'_> {
    type Output = ();

    #[inline(always)]
    fn run(self, avx: Avx2) {
        let Units { v, out } = self;
        let (values, rest) = v.as_chunks::<LANES>();
        let (outs, out_rest) = out.as_chunks_mut::<LANES>();
        for (v, out) in values.iter().zip(outs) {
            units8(avx, v, out);
        }
        // The last few, padded with zeros.
        let mut v = [0.0; LANES];
        v[..rest.len()].copy_from_slice(rest);
        let mut units = [0; LANES];
        units8(avx, &v, &mut units);
        out_rest[..rest.len()].copy_from_slice(&units[..rest.len()]);
    }
}

/// Eight values' units, or [`SLOW`].
#[inline(always)]
fn units8(avx: Avx2, v: &[f32; LANES], out: &mut [i64; LANES]) {
    let [low, high] = avx.f8(*v).to_f64s();
    let [a, b] = [units4(avx, low), units4(avx, high)];
    for (o, u) in out
        .iter_mut()
        .zip(a.to_array().into_iter().chain(b.to_array()))
    {
        *o = u as i64;
    }
}

/// Four values' units, or [`SLOW`].
#[inline(always)]
fn units4(avx: Avx2, v: D4) -> L4 {
    // Dividing by the quantum, a power of two, is multiplying by its inverse exactly.
    let units = v * avx.splat_f64(1.0 / Fixed::QUANTUM);
    let fast = units.abs().lt(avx.splat_f64((1u64 << 50) as f64));
    let whole = (units + avx.splat_f64(0.5).copysign(units)).trunc();
    let magic = avx.splat_f64(1.5 * (1u64 << 52) as f64);
    let int = (whole + magic).to_bits() - magic.to_bits();
    D4::select(fast, int, avx.splat_u64(SLOW as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_in_lanes_are_each_values_own() {
        let Some(avx) = Avx2::detect() else {
            return;
        };
        // Ties at every scale (a half unit and its odd multiples, both signs), signed
        // zeros, values just inside and outside the kernel's range (1024) and where the
        // conversion through the bits would fail (2048 to 8192), the clamp, NaN,
        // infinities, subnormals, and a spread of ordinary radiances.
        let q = Fixed::QUANTUM as f32;
        let mut v = vec![
            0.0,
            -0.0,
            0.5 * q,
            -0.5 * q,
            1.5 * q,
            -2.5 * q,
            3.5 * q,
            1e-45,
            -1e-45,
            1_023.999_9,
            -1_023.999_9,
            1024.0,
            -1024.0,
            2047.9,
            3000.3,
            -5000.7,
            8191.9,
            1e15,
            -2e15,
            1e30,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            0.1,
            0.25,
            7.5,
            -3.3,
        ];
        let mut x = 7u64;
        for _ in 0..2000 {
            x = crate::sampling::rng::mix64(x);
            let [a, b] = crate::sampling::rng::unit_pair(x);
            v.push((a - 0.25) * 10f32.powf(b * 8.0 - 5.0));
        }
        for n in [v.len(), v.len() - 3, 5, 0] {
            let mut out = vec![0; n];
            units(avx, &v[..n], &mut out);
            for (&v, &u) in v.iter().zip(&out) {
                let got = if u == SLOW { Fixed::unit(v) } else { u as i128 };
                assert_eq!(got, Fixed::unit(v), "{v:e}");
                if v.abs() < 1000.0 {
                    assert_ne!(u, SLOW, "{v:e} is in the kernel's range");
                }
            }
        }
    }
}
