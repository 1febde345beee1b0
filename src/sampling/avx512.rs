//! The AVX-512 kernel behind [`SamplerSetup::run`](super::SamplerSetup::run): a run of
//! pixels' keys and their sets' keys, [`hash_with`](super::rng::hash_with)'s murmur hashes
//! lane for lane, each 64-bit multiply one `vpmullq` for eight pixels.

use super::rng::{GOLDEN, MURMUR};
use crate::simd::{lanes8, Avx512, Kernel512, L8, LANES};

/// The keys of pixels `first .. first + LANES` under `seed`, and their sets' keys:
/// `mix64(key ^ tag)`, `tag` being the set's tag hashed.
pub(super) fn keys(avx: Avx512, seed: u64, first: u64, tag: u64) -> [[u64; LANES]; 2] {
    avx.run(Keys { seed, first, tag })
}

struct Keys {
    seed: u64,
    first: u64,
    tag: u64,
}

impl Kernel512 for Keys {
    type Output = [[u64; LANES]; 2];

    #[inline(always)]
    fn run(self, avx: Avx512) -> Self::Output {
        let pixels = avx.l8(lanes8(|l| self.first.wrapping_add(l as u64)));
        let hashed = mix64(avx, pixels + avx.splat_u64(GOLDEN));
        let pixel = mix64(avx, avx.splat_u64(self.seed) ^ hashed);
        let set = mix64(avx, pixel ^ avx.splat_u64(self.tag));
        [pixel.to_array(), set.to_array()]
    }
}

/// [`super::rng::mix64`] of eight values.
#[inline(always)]
fn mix64(avx: Avx512, x: L8) -> L8 {
    let x = (x ^ x.shr::<33>()) * avx.splat_u64(MURMUR[0]);
    let x = (x ^ x.shr::<33>()) * avx.splat_u64(MURMUR[1]);
    x ^ x.shr::<33>()
}
