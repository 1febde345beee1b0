//! Owen-scrambled Sobol points, padded per dimension pair (Burley, "Practical Hash-based
//! Owen Scrambling", JCGT 2020).
//!
//! Each 2D dimension uses the first two Sobol dimensions (a (0,2)-sequence), Owen-scrambled
//! with a seed of its own, and the sample index is itself Owen-scrambled per dimension, which
//! decorrelates the dimensions while keeping every power-of-two prefix of passes a (0,m,2)-net.
//! No sample count has to be fixed in advance.

/// The Laine-Karras hash permutation, Burley's constants: flips each bit of `x` depending on
/// the bits below it only.
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Owen scrambling of `x` read as a binary fraction, most significant bit first.
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// The first two dimensions of the Sobol sequence at `index`, as 32-bit fractions.
pub fn sobol_2d(index: u32) -> [u32; 2] {
    let mut y = 0u32;
    let mut v = 1u32 << 31;
    let mut i = index;
    while i != 0 {
        if i & 1 != 0 {
            y ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    [index.reverse_bits(), y]
}

/// Point `index` of the scrambled sequence with per-dimension seed `seed`.
pub fn scrambled_2d(index: u32, seed: u64) -> [u32; 2] {
    let s = |k: u32| ((seed >> (k * 16)) as u32) ^ (seed as u32).rotate_left(k * 7 + 3);
    let shuffled = owen_scramble(index, s(0));
    let [a, b] = sobol_2d(shuffled);
    [owen_scramble(a, s(1)), owen_scramble(b, s(2))]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_points_of_the_sequence() {
        assert_eq!(sobol_2d(0), [0, 0]);
        assert_eq!(sobol_2d(1), [1 << 31, 1 << 31]);
        // Third point: (0.25, 0.75), fourth: (0.75, 0.25).
        assert_eq!(sobol_2d(2), [1 << 30, 3 << 30]);
        assert_eq!(sobol_2d(3), [3 << 30, 1 << 30]);
    }

    #[test]
    fn scrambling_is_a_bijection_on_prefixes() {
        // Owen scrambling maps each aligned block of 2^k values onto an aligned block.
        let seed = 0x1234_5678;
        let mut seen = [false; 256];
        for x in 0..256u32 {
            let y = owen_scramble(x << 24, seed) >> 24;
            assert!(!seen[y as usize]);
            seen[y as usize] = true;
        }
    }
}
