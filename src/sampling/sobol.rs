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

/// The second Sobol dimension's direction numbers, one per bit of the index.
const DIRECTIONS: [u32; 32] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
};

/// For each byte of the index and each value of it, the XOR of the direction numbers of
/// its set bits: four loads instead of a loop over 32 bits with a branch each (a scrambled
/// index has all of them, and the branches are unpredictable).
const BYTE_TABLES: [[u32; 256]; 4] = {
    let mut t = [[0u32; 256]; 4];
    let mut byte = 0;
    while byte < 4 {
        let mut x = 0;
        while x < 256 {
            let mut y = 0u32;
            let mut j = 0;
            while j < 8 {
                if x >> j & 1 != 0 {
                    y ^= DIRECTIONS[8 * byte + j];
                }
                j += 1;
            }
            t[byte][x] = y;
            x += 1;
        }
        byte += 1;
    }
    t
};

/// The first two dimensions of the Sobol sequence at `index`, as 32-bit fractions.
pub fn sobol_2d(index: u32) -> [u32; 2] {
    let [b0, b1, b2, b3] = index.to_le_bytes();
    let t = &BYTE_TABLES;
    let y = t[0][b0 as usize] ^ t[1][b1 as usize] ^ t[2][b2 as usize] ^ t[3][b3 as usize];
    [index.reverse_bits(), y]
}

/// Point `index` of the scrambled sequence with per-dimension seed `seed`.
pub fn scrambled_2d(index: u32, seed: u64) -> [u32; 2] {
    let s = |k: u32| ((seed >> (k * 16)) as u32) ^ (seed as u32).rotate_left(k * 7 + 3);
    let shuffled = owen_scramble(index, s(0));
    let [_, b] = sobol_2d(shuffled);
    // The first dimension is the index's bits reversed, which scrambling reverses back:
    // owen_scramble(shuffled.reverse_bits()) without either reversal.
    [
        laine_karras(shuffled, s(1)).reverse_bits(),
        owen_scramble(b, s(2)),
    ]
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

    /// The definition the tables stand for: XOR the direction number of every set bit.
    fn by_bits(index: u32) -> u32 {
        (0..32)
            .filter(|k| index >> k & 1 != 0)
            .fold(0, |y, k| y ^ DIRECTIONS[k])
    }

    proptest::proptest! {
        #[test]
        fn the_byte_tables_give_the_sequence_bit_by_bit(index: u32) {
            proptest::prop_assert_eq!(sobol_2d(index)[1], by_bits(index));
        }
    }

    #[test]
    fn the_second_dimension_is_a_0_2_sequence() {
        // Each aligned block of 2^m points of the two dimensions together puts one point
        // in each of the 2^m elementary intervals of every shape 2^a x 2^(m-a).
        for m in 1..=8u32 {
            for a in 0..=m {
                let mut cells = vec![0u8; 1 << m];
                for i in 0..1u32 << m {
                    let [x, y] = sobol_2d(i + (5 << m));
                    let top = |v: u32, bits: u32| v.checked_shr(32 - bits).unwrap_or(0);
                    let c = top(x, a) << (m - a) | top(y, m - a);
                    cells[c as usize] += 1;
                }
                assert!(cells.iter().all(|&c| c == 1), "m {m}, a {a}");
            }
        }
        assert_eq!(sobol_2d(u32::MAX)[1], by_bits(u32::MAX));
    }

    #[test]
    fn the_first_dimension_skips_two_reversals_exactly() {
        for (index, seed) in [
            (0u32, 0u64),
            (5, 77),
            (1 << 20, u64::MAX),
            (12345, 0xdead_beef_cafe),
        ] {
            let s = |k: u32| ((seed >> (k * 16)) as u32) ^ (seed as u32).rotate_left(k * 7 + 3);
            let shuffled = owen_scramble(index, s(0));
            let [a, _] = sobol_2d(shuffled);
            assert_eq!(scrambled_2d(index, seed)[0], owen_scramble(a, s(1)));
        }
    }
}
