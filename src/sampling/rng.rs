//! Counter-based random numbers: every value is a hash of (seed, pixel, pass, dimension), so
//! a sample never depends on which thread computed it or in what order.

/// The two multipliers of [`mix64`].
pub const MURMUR: [u64; 2] = [0xff51_afd7_ed55_8ccd, 0xc4ce_b9fe_1a85_ec53];

/// What [`hash_with`] adds to its value before mixing it: the golden ratio's bits.
pub const GOLDEN: u64 = 0x9e37_79b9_7f4a_7c15;

/// The 64-bit finaliser of MurmurHash3: a bijective mix with full avalanche.
pub const fn mix64(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(MURMUR[0]);
    x ^= x >> 33;
    x = x.wrapping_mul(MURMUR[1]);
    x ^ (x >> 33)
}

/// Hashes `value` into the running key `key`; distinct call chains give unrelated outputs.
pub fn hash_with(key: u64, value: u64) -> u64 {
    mix64(key ^ mix64(value.wrapping_add(GOLDEN)))
}

/// The hash of `index` under `key`: term `index + 1` of a Weyl sequence started at `key`,
/// folded through wyrand's 128-bit multiply (Wang Yi's generator, which passes BigCrush and
/// PractRand): one multiply where [`hash_with`] chains four. The samplers take one or two
/// of these per dimension of every pixel in every pass, and hashing was most of a point's
/// cost; a pixel's keys are three of these of its index (`sampling::pass`). `key` must itself be a hash output, unrelated to any other key: a key with a few
/// bits flipped gives correlated outputs (the multiply does not avalanche the key's low
/// bits as a murmur finaliser does), and two keys a few Weyl steps apart share terms, which
/// for unrelated 64-bit keys has a chance of about `2^-58` per pair.
#[inline]
pub fn hash_dim(key: u64, index: u64) -> u64 {
    let s = key.wrapping_add(weyl(index));
    let t = s as u128 * (s ^ WY_MIX) as u128;
    (t >> 64) as u64 ^ t as u64
}

/// wyrand's increment: odd, with its bits spread, so successive terms differ in most bits.
const WEYL: u64 = 0xa076_1d64_78bd_642f;

/// The Weyl step [`hash_dim`] adds to its key for `index`.
#[inline]
pub fn weyl(index: u64) -> u64 {
    index.wrapping_add(1).wrapping_mul(WEYL)
}

/// wyrand's mixing constant, which [`hash_dim`]'s term is multiplied by after an xor.
pub const WY_MIX: u64 = 0xe703_7ed1_a0b4_28db;

/// A divisor with its 64-bit reciprocal, for the quotients and remainders the samplers
/// take per dimension without a hardware division (Lemire, Kaser and Kurz, "Faster
/// remainder by direct computation", 2019: exact for every 32-bit numerator).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Divisor {
    d: u32,
    /// `ceil(2^64 / d)`, which wraps to 0 for `d = 1` (handled apart in `quotient`).
    m: u64,
}

impl Divisor {
    /// The divisor `d` (at least 1).
    pub const fn new(d: u32) -> Self {
        assert!(d > 0, "a divisor is positive");
        Self {
            d,
            m: (u64::MAX / d as u64).wrapping_add(1),
        }
    }

    /// The divisor itself.
    pub fn get(self) -> u32 {
        self.d
    }

    /// `a / d`.
    #[inline]
    pub fn quotient(self, a: u32) -> u32 {
        if self.d == 1 {
            return a;
        }
        ((self.m as u128 * a as u128) >> 64) as u32
    }

    /// `a % d`.
    #[inline]
    pub fn remainder(self, a: u32) -> u32 {
        let low = self.m.wrapping_mul(a as u64);
        ((low as u128 * self.d as u128) >> 64) as u32
    }
}

/// Pseudo-random permutations of `0..len`, keyed: Kensler's hash-based permutation
/// ("Correlated Multi-Jittered Sampling", Pixar 2013) with cycle walking, so no table of
/// `len` entries is ever built; what it needs of `len` is worked out once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Permutation {
    len: Divisor,
    /// The smallest `2^k - 1` at least `len - 1`: the cycle-walking domain.
    mask: u32,
}

impl Permutation {
    /// The permutations of `0..len` (`len` at least 1).
    pub const fn new(len: u32) -> Self {
        let mut w = len - 1;
        w |= w >> 1;
        w |= w >> 2;
        w |= w >> 4;
        w |= w >> 8;
        w |= w >> 16;
        Self {
            len: Divisor::new(len),
            mask: w,
        }
    }

    /// The length.
    pub fn size(self) -> u32 {
        self.len.get()
    }

    /// The permutation keyed by `key`, evaluated at `index` (below the length).
    #[inline]
    pub fn apply(self, index: u32, key: u32) -> u32 {
        let (len, w, p) = (self.len.get(), self.mask, key);
        debug_assert!(index < len);
        let mut i = index;
        loop {
            i ^= p;
            i = i.wrapping_mul(0xe170_893d);
            i ^= p >> 16;
            i ^= (i & w) >> 4;
            i ^= p >> 8;
            i = i.wrapping_mul(0x0929_eb3f);
            i ^= p >> 23;
            i ^= (i & w) >> 1;
            i = i.wrapping_mul(1 | p >> 27);
            i = i.wrapping_mul(0x6935_fa69);
            i ^= (i & w) >> 11;
            i = i.wrapping_mul(0x74dc_b303);
            i ^= (i & w) >> 2;
            i = i.wrapping_mul(0x9e50_1cc3);
            i ^= (i & w) >> 2;
            i = i.wrapping_mul(0xc860_a3df);
            i &= w;
            i ^= i >> 5;
            if i < len {
                break;
            }
        }
        // (i + p) mod len: i < len, so one subtraction wraps.
        let shifted = i + self.len.remainder(p);
        if shifted >= len {
            shifted - len
        } else {
            shifted
        }
    }
}

/// A uniform float in `[0, 1)` from the top 24 bits of `bits`.
///
/// 24 bits fill an `f32` mantissa exactly, so the largest value is `1 - 2^-24`. (Taking all 32
/// bits and scaling by `2^-32` rounds values near the top up to exactly 1.0.)
pub fn unit_f32(bits: u64) -> f32 {
    (bits >> 40) as f32 * (1.0 / 16_777_216.0)
}

/// Two independent uniform floats in `[0, 1)` from one 64-bit hash (bits 40..64 and 8..32).
pub fn unit_pair(bits: u64) -> [f32; 2] {
    [unit_f32(bits), unit_f32(bits << 32)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_f32_never_reaches_one() {
        assert_eq!(unit_f32(u64::MAX), 1.0 - 1.0 / 16_777_216.0);
        assert_eq!(unit_f32(0), 0.0);
        // The pitfall this avoids: u32::MAX scaled by 2^-32 rounds to 1.0 in f32.
        assert_eq!(u32::MAX as f32 * (1.0 / 4_294_967_296.0), 1.0);
    }

    #[test]
    fn permute_is_a_bijection_for_awkward_lengths() {
        for len in [1u32, 2, 3, 7, 16, 17, 100, 1000] {
            for key in [0u32, 1, 0xdead_beef] {
                let mut seen = vec![false; len as usize];
                for i in 0..len {
                    let j = Permutation::new(len).apply(i, key) as usize;
                    assert!(!seen[j], "len {len}: {j} twice");
                    seen[j] = true;
                }
            }
        }
    }

    #[test]
    fn hash_outputs_look_uniform() {
        // 100k values in 10 bins: each bin expects 10000 with sd 95; allow 5 sd.
        let mut bins = [0u32; 10];
        for i in 0..100_000u64 {
            bins[(unit_f32(hash_with(7, i)) * 10.0) as usize] += 1;
        }
        for b in bins {
            assert!((b as i64 - 10_000).abs() < 475, "{bins:?}");
        }
    }

    /// Pearson's chi-square of 100k points of `[0, 1)^2` in 10 x 10 bins.
    fn chi_square(points: impl Iterator<Item = [f32; 2]>) -> f64 {
        let mut bins = [0u32; 100];
        let mut n = 0;
        for [x, y] in points {
            bins[(y * 10.0) as usize * 10 + (x * 10.0) as usize] += 1;
            n += 1;
        }
        let expected = n as f64 / 100.0;
        bins.iter()
            .map(|&b| (b as f64 - expected).powi(2) / expected)
            .sum()
    }

    #[test]
    fn dimension_hashes_are_jointly_uniform() {
        // With 99 degrees of freedom chi-square has mean 99 and sd 14: 170 is 5 sd. The
        // pairs are what the samplers combine: one dimension's two floats, two successive
        // dimensions of one key, one dimension of neighbouring pixels' keys (a pass's key's
        // hashes of the pixel index, which a Weyl step apart would repeat terms), one
        // dimension of one pixel's pass and set keys (two pass keys' hashes of its index),
        // and the low bits the permutation rows are picked by.
        let (pass, set) = (hash_with(1, 0), hash_with(1, 1 << 63));
        let key = |k: u64| hash_dim(pass, k);
        let low = |h: u64| (h & 0x3ff) as f32 / 1024.0;
        type Pair<'a> = Box<dyn Fn(u64) -> [f32; 2] + 'a>;
        let cases: [(&str, Pair); 5] = [
            (
                "one dimension's pair",
                Box::new(|k| unit_pair(hash_dim(key(k), 3))),
            ),
            (
                "successive dimensions",
                Box::new(|k| [unit_f32(hash_dim(key(k), 3)), unit_f32(hash_dim(key(k), 4))]),
            ),
            (
                "neighbouring pixels",
                Box::new(|k| {
                    [
                        unit_f32(hash_dim(key(k), 0)),
                        unit_f32(hash_dim(key(k + 1), 0)),
                    ]
                }),
            ),
            (
                "a pixel's pass and set keys",
                Box::new(|k| {
                    [
                        unit_f32(hash_dim(key(k), 2)),
                        unit_f32(hash_dim(hash_dim(set, k), 2)),
                    ]
                }),
            ),
            (
                "row bits of successive dimensions",
                Box::new(|k| [low(hash_dim(key(k), 0)), low(hash_dim(key(k), 1))]),
            ),
        ];
        for (name, case) in cases {
            let chi = chi_square((0..100_000).map(case));
            assert!(chi < 170.0, "{name}: chi-square {chi:.0}");
        }
    }

    #[test]
    fn every_bit_of_the_index_moves_every_output_bit() {
        // Flipping an index bit flips each output bit in half the trials: 4000 trials give
        // an sd of 0.008, and 0.44..0.56 is 7.5 sd. A Weyl step alone (no multiply) moves
        // no bit below the flipped one, and fails. (A key bit does not avalanche so, which
        // is why keys must be unrelated hash outputs, never one key with bits flipped.)
        const TRIALS: u64 = 4000;
        for bit in 0..20 {
            let mut counts = [0u32; 64];
            for t in 0..TRIALS {
                let (key, index) = (hash_with(9, t), t % 64);
                let diff = hash_dim(key, index) ^ hash_dim(key, index ^ 1 << bit);
                for (b, c) in counts.iter_mut().enumerate() {
                    *c += (diff >> b & 1) as u32;
                }
            }
            let rates = counts.map(|c| c as f64 / TRIALS as f64);
            assert!(
                rates.iter().all(|r| (0.44..0.56).contains(r)),
                "bit {bit}: {rates:?}"
            );
        }
    }

    proptest::proptest! {
        #[test]
        fn divisors_divide_like_hardware(a: u32, d in 1u32..) {
            let q = Divisor::new(d);
            proptest::prop_assert_eq!((q.quotient(a), q.remainder(a)), (a / d, a % d));
        }

        #[test]
        fn small_divisors_divide_like_hardware(a: u32, d in 1u32..64) {
            let q = Divisor::new(d);
            proptest::prop_assert_eq!((q.quotient(a), q.remainder(a)), (a / d, a % d));
        }
    }

    #[test]
    fn divisors_at_the_edges() {
        for d in [1u32, 2, 3, 7, 641, 65_535, 65_536, u32::MAX - 1, u32::MAX] {
            let q = Divisor::new(d);
            for a in [
                0u32,
                1,
                d - 1,
                d,
                d.saturating_add(1),
                u32::MAX - 1,
                u32::MAX,
            ] {
                assert_eq!((q.quotient(a), q.remainder(a)), (a / d, a % d), "{a} / {d}");
            }
        }
    }
}
