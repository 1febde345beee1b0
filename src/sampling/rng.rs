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
/// PractRand): one multiply where [`hash_with`] chains four. A pixel's keys are two or
/// three of these of its index (`sampling::pass`), and the samplers take one for most
/// points that are not a tabled jittered set's. `key` must itself be a hash output,
/// unrelated to any other key: a key with a few bits flipped gives correlated outputs (the
/// multiply does not avalanche the key's low bits as a murmur finaliser does), and two
/// keys a few Weyl steps apart share terms, which for unrelated 64-bit keys has a chance
/// of about `2^-58` per pair.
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
fn weyl(index: u64) -> u64 {
    index.wrapping_add(1).wrapping_mul(WEYL)
}

/// wyrand's mixing constant, which [`hash_dim`]'s term is multiplied by after an xor.
const WY_MIX: u64 = 0xe703_7ed1_a0b4_28db;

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

/// Where [`jitter`] puts dimension `d` among a key half's inputs: `d` times an odd number
/// with its bits spread (2^32 over the golden ratio), so each dimension's input differs
/// from the next's in many bits.
pub const JITTER_STEP: u32 = 0x9e37_79b9;

/// The jitter of dimension `dim` of the sample keyed `key` (a hash output), a jittered
/// point's place in its cell: two uniform floats in `[0, 1)`, 24 bits each, from
/// [`mix32`] of each half of the key offset by the dimension. Two 32-bit hashes rather
/// than one [`hash_dim`]: the jittered kernel runs them eight lanes to an AVX2 register,
/// where AVX2's lack of a 64-bit multiply made the 128-bit product four 32-bit ones for
/// four lanes, half the kernel's work.
#[inline]
pub fn jitter(key: u64, dim: u32) -> [f32; 2] {
    let d = dim.wrapping_mul(JITTER_STEP);
    let unit = |h: u32| (h >> 8) as f32 * (1.0 / 16_777_216.0);
    [
        unit(mix32(key as u32 ^ d)),
        unit(mix32((key >> 32) as u32 ^ d)),
    ]
}

/// Chris Wellons's `lowbias32` integer hash: a bijection of `u32` whose output bits each
/// flip with near one half the chance for any flipped input bit (bias 0.17 in his tests).
#[inline]
pub fn mix32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jitters_are_uniform_and_unrelated_across_coordinates_dimensions_and_keys() {
        // 2^16 keys (hash outputs, as a sampler's are) times dimensions 0 and 1: every
        // coordinate's mean within 4 sd (1/sqrt(12 n)) of 1/2, and the correlations of x
        // with y, of a dimension with the next, and of neighbouring keys within 4 sd
        // (1/sqrt(n)) of 0.
        let n = 1 << 16;
        let keys: Vec<u64> = (0..n).map(|i| hash_with(7, i)).collect();
        let points = |dim: u32| -> Vec<[f32; 2]> { keys.iter().map(|&k| jitter(k, dim)).collect() };
        let (p0, p1) = (points(0), points(1));
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let corr = |a: &[f64], b: &[f64]| {
            let (ma, mb) = (mean(a), mean(b));
            let cov = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - ma) * (y - mb))
                .sum::<f64>();
            let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
            cov / (var(a, ma) * var(b, mb)).sqrt()
        };
        let axis =
            |p: &[[f32; 2]], a: usize| -> Vec<f64> { p.iter().map(|q| q[a] as f64).collect() };
        let (x0, y0, x1) = (axis(&p0, 0), axis(&p0, 1), axis(&p1, 0));
        let sd_mean = 4.0 / (12.0 * n as f64).sqrt();
        for v in [&x0, &y0, &x1] {
            assert!((mean(v) - 0.5).abs() < sd_mean, "{}", mean(v));
            assert!(v.iter().all(|&c| (0.0..1.0).contains(&c)));
        }
        let sd_corr = 4.0 / (n as f64).sqrt();
        let next_key: Vec<f64> = x0[1..].to_vec();
        for (what, r) in [
            ("x and y", corr(&x0, &y0)),
            ("dimensions 0 and 1", corr(&x0, &x1)),
            ("neighbouring keys", corr(&x0[..n as usize - 1], &next_key)),
        ] {
            assert!(r.abs() < sd_corr, "{what}: {r}");
        }
        // The hash is a bijection: no two of 2^16 consecutive inputs collide.
        let mut seen: Vec<u32> = (0..1 << 16).map(mix32).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 1 << 16);
    }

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
