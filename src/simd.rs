//! The one module where `unsafe` is allowed: detecting AVX2 at run time, running a kernel
//! compiled with it, and the eight-lane operations such kernels are written in: `f32`
//! lanes in AVX registers (and `i32`, `u64` and `f64` lanes where a kernel needs them).
//!
//! One binary must run on any x86-64, so the crate is compiled for the baseline (SSE2).
//! A kernel that gains from eight-wide registers is written over [`F8`] and [`M8`], whose
//! operations are AVX intrinsics, and runs through [`Avx2::run`], which compiles it again
//! inside a function with AVX2 and FMA enabled. Every such value needs an [`Avx2`] proof
//! to be made, and a proof is made only when the CPU reports both, so each `unsafe` block
//! here rests on one fact checked once. Where there is no proof (another CPU, another
//! target) callers take their scalar path; the kernels' tests check them against it.
#![allow(unsafe_code)]

/// Proof that this CPU runs AVX2 and FMA: made only by [`Avx2::detect`], so every
/// [`F8`] and [`M8`] (which need one to be made) may use those instructions.
#[derive(Clone, Copy, Debug)]
pub struct Avx2(());

impl Avx2 {
    /// The proof, where this CPU has AVX2 and FMA.
    pub fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Some(Avx2(()));
        }
        None
    }

    /// Runs `kernel` compiled with AVX2 and FMA enabled.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub fn run<K: Kernel>(self, kernel: K) -> K::Output {
        // SAFETY: `with_avx2` only enables AVX2 and FMA for the code compiled inside it,
        // and `self` exists only where `detect` found that this CPU executes both.
        unsafe { with_avx2(self, kernel) }
    }
}

/// A computation [`Avx2::run`] compiles with AVX2 enabled. Its `run`, and everything hot
/// it calls, must be `#[inline(always)]`: what the compiler does not inline into
/// [`Avx2::run`]'s function is compiled for the baseline and merely called. (A closure
/// would do, were attributes on closures stable: large ones are not inlined.)
pub trait Kernel {
    /// What the computation returns.
    type Output;
    /// Does it, with the proof that AVX2 may be used.
    fn run(self, avx2: Avx2) -> Self::Output;
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn with_avx2<K: Kernel>(avx2: Avx2, kernel: K) -> K::Output {
    kernel.run(avx2)
}

#[cfg(target_arch = "x86_64")]
pub use lanes::{D4, F8, I8, L4, M8};

/// `a.dot(b)` of three-vectors in lanes, summed as glam sums it: `(x x' + y y') + z z'`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn dot3(a: &[F8; 3], b: &[F8; 3]) -> F8 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `v.normalize()` of three-vectors in lanes, as glam does it: `v * (1 / |v|)`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn normalize3(avx: Avx2, v: [F8; 3]) -> [F8; 3] {
    let inv = avx.splat(1.0) / dot3(&v, &v).sqrt();
    [v[0] * inv, v[1] * inv, v[2] * inv]
}

/// The lanes whose bits are set in `mask`, lowest first.
#[inline]
pub fn set_lanes(mut mask: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        let l = (mask != 0).then(|| mask.trailing_zeros() as usize)?;
        mask &= mask - 1;
        Some(l)
    })
}

/// Asks the cache for the line holding `at`, which will be read soon; nothing elsewhere.
/// `at` may be any address: it is never dereferenced.
#[inline(always)]
pub fn prefetch<T>(at: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint: it reads nothing the program sees and cannot fault,
    // whatever the address (Intel SDM, PREFETCHh: it raises no exception). SSE, which it
    // needs, is in every x86-64.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(at.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

/// Lanes in an AVX register of `f32`: [`F8`]'s, and so a packet's.
pub const LANES: usize = 8;

/// `[f(0), ..., f(7)]`, written out: `std::array::from_fn` was left a call of its own in
/// the kernels.
#[inline(always)]
pub fn lanes8<T>(f: impl Fn(usize) -> T) -> [T; LANES] {
    [f(0), f(1), f(2), f(3), f(4), f(5), f(6), f(7)]
}

#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{lanes8, Avx2, LANES};
    use crate::math::Point2Lanes;
    use glam::Vec3;
    use std::arch::x86_64::*;

    /// Eight `f32` lanes in an AVX register. Made only with an [`Avx2`] proof, so its
    /// operations may use AVX. They are IEEE single precision operations lane by lane, as the
    /// scalar code's: `min` and `max` are `minps` and `maxps` (the second operand where either
    /// is NaN), as glam's `Vec4` on SSE.
    #[derive(Clone, Copy, Debug)]
    pub struct F8(__m256);

    /// Eight lane flags (all ones or all zeros), as [`F8`]'s comparisons make them.
    #[derive(Clone, Copy, Debug)]
    pub struct M8(__m256);

    /// Eight `i32` lanes in an AVX register, made only from [`F8`] lanes or with an
    /// [`Avx2`] proof. Wrapping arithmetic, as `wrapping_add` and `<<` on `i32`.
    #[derive(Clone, Copy, Debug)]
    pub struct I8(__m256i);

    /// One AVX operation on `F8` or `M8` lanes, in an `unsafe` block whose soundness rests on
    /// the type: its values exist only where an [`Avx2`] proof was shown.
    macro_rules! avx {
        ($e:expr) => {
            // SAFETY: AVX, which every `F8` and `M8` proves was detected (see `Avx2`).
            unsafe { $e }
        };
    }

    impl Avx2 {
        /// Eight copies of `x`.
        #[inline(always)]
        pub fn splat(self, x: f32) -> F8 {
            // SAFETY: AVX, which `self` proves was detected.
            F8(unsafe { _mm256_set1_ps(x) })
        }

        /// The lanes of `a`.
        #[inline(always)]
        pub fn f8(self, a: [f32; 8]) -> F8 {
            // SAFETY: `__m256` is eight `f32` lanes, as `a` is: same size, every bit pattern
            // valid. (A transmute, not `_mm256_loadu_ps`: that is a function the compiler
            // does not inline into the AVX2 kernel, while a transmute needs no inlining.)
            F8(unsafe { std::mem::transmute::<[f32; 8], __m256>(a) })
        }

        /// Eight copies of the integer `x`.
        #[inline(always)]
        pub fn splat_i32(self, x: i32) -> I8 {
            // SAFETY: AVX, which `self` proves was detected.
            I8(unsafe { _mm256_set1_epi32(x) })
        }

        /// The integer lanes of `a`.
        #[inline(always)]
        pub fn i8(self, a: [i32; 8]) -> I8 {
            // SAFETY: `__m256i` is 256 bits, as `a` is, and every bit pattern is valid.
            I8(unsafe { std::mem::transmute::<[i32; 8], __m256i>(a) })
        }

        /// The lanes of each of three components (see [`crate::math::RayLanes`]).
        #[inline(always)]
        pub fn f8s(self, a: &[[f32; 8]; 3]) -> [F8; 3] {
            [self.f8(a[0]), self.f8(a[1]), self.f8(a[2])]
        }

        /// Eight vectors' components, each axis in lanes.
        #[inline(always)]
        pub fn vec3s(self, v: &[Vec3; LANES]) -> [F8; 3] {
            [
                self.f8(lanes8(|l| v[l].x)),
                self.f8(lanes8(|l| v[l].y)),
                self.f8(lanes8(|l| v[l].z)),
            ]
        }

        /// Eight 2D points' components, already in lanes.
        #[inline(always)]
        pub fn points(self, p: &Point2Lanes) -> [F8; 2] {
            [self.f8(p.x), self.f8(p.y)]
        }

        /// Lane `i` set (all ones) where `a[i]`.
        #[inline(always)]
        pub fn m8(self, a: [bool; 8]) -> M8 {
            M8::from_lanes(a.map(|x| 0u32.wrapping_sub(u32::from(x))))
        }
    }

    /// Methods `self.name(o)` that apply one two-operand intrinsic to the lanes.
    macro_rules! lanewise {
        ($($(#[$doc:meta])* $name:ident: $in:ident -> $out:ident = $f:expr;)*) => {$(
            $(#[$doc])*
            #[inline(always)]
            pub fn $name(self, o: $in) -> $out {
                $out(avx!(($f)(self.0, o.0)))
            }
        )*};
    }

    impl F8 {
        /// The lanes, as an array.
        #[inline(always)]
        pub fn to_array(self) -> [f32; 8] {
            // SAFETY: as in `Avx2::f8`, the other way.
            unsafe { std::mem::transmute::<__m256, [f32; 8]>(self.0) }
        }

        lanewise! {
            /// `maxps`: `self > o ? self : o`.
            max: F8 -> F8 = _mm256_max_ps;
            /// `minps`: `self < o ? self : o`.
            min: F8 -> F8 = _mm256_min_ps;
            /// `self < o` (false where either is NaN).
            lt: F8 -> M8 = _mm256_cmp_ps::<_CMP_LT_OQ>;
            /// `self <= o` (false where either is NaN).
            le: F8 -> M8 = _mm256_cmp_ps::<_CMP_LE_OQ>;
            /// `self == o` (false where either is NaN).
            eq: F8 -> M8 = _mm256_cmp_ps::<_CMP_EQ_OQ>;
        }

        /// The correctly rounded square root, as `f32::sqrt`.
        #[inline(always)]
        pub fn sqrt(self) -> Self {
            Self(avx!(_mm256_sqrt_ps(self.0)))
        }

        /// The magnitude, as `f32::abs`: the sign bit cleared.
        #[inline(always)]
        pub fn abs(self) -> Self {
            Self(avx!(_mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0)))
        }

        /// `self`'s magnitude with `sign`'s sign bit, as `f32::copysign`.
        #[inline(always)]
        pub fn copysign(self, sign: Self) -> Self {
            avx!({
                let bit = _mm256_set1_ps(-0.0);
                Self(_mm256_or_ps(
                    _mm256_andnot_ps(bit, self.0),
                    _mm256_and_ps(bit, sign.0),
                ))
            })
        }

        /// Each lane's bits as an integer, as `f32::to_bits`.
        #[inline(always)]
        pub fn to_bits(self) -> I8 {
            I8(avx!(_mm256_castps_si256(self.0)))
        }

        /// The lanes whose bits are `bits`', as `f32::from_bits`.
        #[inline(always)]
        pub fn from_bits(bits: I8) -> Self {
            Self(avx!(_mm256_castsi256_ps(bits.0)))
        }

        /// Each lane rounded toward zero, as `as i32` rounds values within `i32`'s range.
        #[inline(always)]
        pub fn to_i32(self) -> I8 {
            I8(avx!(_mm256_cvttps_epi32(self.0)))
        }

        /// The lanes with the bits set in `bits` flipped: `f32::from_bits(x.to_bits() ^ b)`.
        #[inline(always)]
        pub fn flip_bits(self, bits: I8) -> Self {
            Self(avx!(_mm256_xor_ps(self.0, _mm256_castsi256_ps(bits.0))))
        }

        /// `a` where `m` is set, `b` elsewhere.
        #[inline(always)]
        pub fn select(m: M8, a: Self, b: Self) -> Self {
            Self(avx!(_mm256_blendv_ps(b.0, a.0, m.0)))
        }

        /// Bit `i` set where lane `i`'s sign bit is (`movmskps`), as `f32::is_sign_negative`.
        #[inline(always)]
        pub fn sign_bits(self) -> u32 {
            avx!(_mm256_movemask_ps(self.0)) as u32
        }

        /// The smallest lane (`minps` order).
        #[inline(always)]
        pub fn min_lane(self) -> f32 {
            avx!({
                let m = _mm_min_ps(
                    _mm256_castps256_ps128(self.0),
                    _mm256_extractf128_ps::<1>(self.0),
                );
                let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
                _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps::<1>(m, m)))
            })
        }

        /// The largest lane (`maxps` order).
        #[inline(always)]
        pub fn max_lane(self) -> f32 {
            avx!({
                let m = _mm_max_ps(
                    _mm256_castps256_ps128(self.0),
                    _mm256_extractf128_ps::<1>(self.0),
                );
                let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
                _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps::<1>(m, m)))
            })
        }
    }

    /// Operators on lanes `$t`, each one intrinsic.
    macro_rules! operators {
    ($t:ident: $($trait:ident $method:ident $intrinsic:ident),*) => {$(
        impl std::ops::$trait for $t {
            type Output = $t;
            #[inline(always)]
            fn $method(self, o: $t) -> $t {
                $t(avx!($intrinsic(self.0, o.0)))
            }
        }
    )*};
}

    // IEEE single precision arithmetic lane by lane (a product is never fused with a sum:
    // the scalar code rounds each).
    operators!(F8: Add add _mm256_add_ps, Sub sub _mm256_sub_ps, Mul mul _mm256_mul_ps, Div div _mm256_div_ps);

    impl std::ops::Neg for F8 {
        type Output = F8;
        /// The sign bit flipped, as `-x` on `f32` (so `-0.0` from `0.0`, unlike `0.0 - x`).
        #[inline(always)]
        fn neg(self) -> F8 {
            F8(avx!(_mm256_xor_ps(self.0, _mm256_set1_ps(-0.0))))
        }
    }

    impl I8 {
        /// Each lane converted to the nearest `f32`, as `x as f32`.
        #[inline(always)]
        pub fn to_f32(self) -> F8 {
            F8(avx!(_mm256_cvtepi32_ps(self.0)))
        }

        /// `self == o`, lane by lane.
        #[inline(always)]
        pub fn eq(self, o: Self) -> M8 {
            M8(avx!(_mm256_castsi256_ps(_mm256_cmpeq_epi32(self.0, o.0))))
        }
    }

    // Wrapping, as `i32::wrapping_add` and `wrapping_mul`.
    operators!(
        I8: BitAnd bitand _mm256_and_si256,
        BitXor bitxor _mm256_xor_si256,
        Add add _mm256_add_epi32,
        Mul mul _mm256_mullo_epi32
    );

    /// Four `u64` lanes in an AVX register, made only with an [`Avx2`] proof. Wrapping
    /// arithmetic, as `wrapping_sub` on `u64`.
    #[derive(Clone, Copy, Debug)]
    pub struct L4(__m256i);

    impl Avx2 {
        /// Four copies of `x`.
        #[inline(always)]
        pub fn splat_u64(self, x: u64) -> L4 {
            // SAFETY: AVX, which `self` proves was detected.
            L4(unsafe { _mm256_set1_epi64x(x as i64) })
        }
    }

    /// What [`I8`] and [`L4`] share: their lanes as an array.
    macro_rules! integer_lanes {
        ($($t:ident: [$lane:ty; $n:literal];)*) => {$(
            impl $t {
                /// The lanes, as an array.
                #[inline(always)]
                pub fn to_array(self) -> [$lane; $n] {
                    // SAFETY: `__m256i` is 256 bits, as the array is, and every bit
                    // pattern is valid for both.
                    unsafe { std::mem::transmute::<__m256i, [$lane; $n]>(self.0) }
                }
            }
        )*};
    }

    integer_lanes! {
        I8: [i32; 8];
        L4: [u64; 4];
    }

    impl I8 {
        /// Each lane shifted left by `N` bits, as `x << N`.
        #[inline(always)]
        pub fn shl<const N: i32>(self) -> Self {
            Self(avx!(_mm256_slli_epi32::<N>(self.0)))
        }

        /// Each lane shifted right by `N` bits, bringing in zeros, as `x >> N` on the lane
        /// as a `u32`.
        #[inline(always)]
        pub fn shr<const N: i32>(self) -> Self {
            Self(avx!(_mm256_srli_epi32::<N>(self.0)))
        }
    }

    /// Four `f64` lanes in an AVX register, made only from [`F8`] lanes or with an
    /// [`Avx2`] proof. IEEE double precision operations lane by lane, as the scalar code's.
    #[derive(Clone, Copy, Debug)]
    pub struct D4(__m256d);

    impl Avx2 {
        /// Four copies of `x`.
        #[inline(always)]
        pub fn splat_f64(self, x: f64) -> D4 {
            // SAFETY: AVX, which `self` proves was detected.
            D4(unsafe { _mm256_set1_pd(x) })
        }
    }

    impl F8 {
        /// The lanes widened to `f64`, as `x as f64`: lanes 0 to 3, then 4 to 7.
        #[inline(always)]
        pub fn to_f64s(self) -> [D4; 2] {
            avx!([
                D4(_mm256_cvtps_pd(_mm256_castps256_ps128(self.0))),
                D4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(self.0))),
            ])
        }
    }

    impl D4 {
        /// The magnitude, as `f64::abs`: the sign bit cleared.
        #[inline(always)]
        pub fn abs(self) -> Self {
            Self(avx!(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0)))
        }

        /// `self`'s magnitude with `sign`'s sign bit, as `f64::copysign`.
        #[inline(always)]
        pub fn copysign(self, sign: Self) -> Self {
            avx!({
                let bit = _mm256_set1_pd(-0.0);
                Self(_mm256_or_pd(
                    _mm256_andnot_pd(bit, self.0),
                    _mm256_and_pd(bit, sign.0),
                ))
            })
        }

        /// Each lane rounded toward zero, as `f64::trunc`.
        #[inline(always)]
        pub fn trunc(self) -> Self {
            Self(avx!(_mm256_round_pd::<
                { _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC },
            >(self.0)))
        }

        /// Each lane's bits, as `f64::to_bits`.
        #[inline(always)]
        pub fn to_bits(self) -> L4 {
            L4(avx!(_mm256_castpd_si256(self.0)))
        }

        /// Where `self < o` (false where either is NaN), as a mask for [`D4::select`].
        #[inline(always)]
        pub fn lt(self, o: Self) -> Self {
            Self(avx!(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)))
        }

        /// `a` where mask `m` (from [`D4::lt`]) is set, `b` elsewhere.
        #[inline(always)]
        pub fn select(m: Self, a: L4, b: L4) -> L4 {
            avx!(L4(_mm256_castpd_si256(_mm256_blendv_pd(
                _mm256_castsi256_pd(b.0),
                _mm256_castsi256_pd(a.0),
                m.0
            ))))
        }
    }

    operators!(D4: Add add _mm256_add_pd, Mul mul _mm256_mul_pd);

    // Wrapping, as `u64::wrapping_sub`.
    operators!(L4: Sub sub _mm256_sub_epi64);

    impl M8 {
        /// Lane `i` set where bit `i` of `bits` is.
        #[inline(always)]
        pub fn from_bits(_avx2: Avx2, bits: u32) -> Self {
            Self::from_lanes(std::array::from_fn(|i| 0u32.wrapping_sub(bits >> i & 1)))
        }

        /// The mask of lanes `a` (each all ones or all zeros).
        #[inline(always)]
        fn from_lanes(a: [u32; 8]) -> Self {
            // SAFETY: as in `Avx2::f8`: same size, every bit pattern valid.
            Self(unsafe { std::mem::transmute::<[u32; 8], __m256>(a) })
        }

        /// Bit `i` set where lane `i` is.
        #[inline(always)]
        pub fn bits(self) -> u32 {
            avx!(_mm256_movemask_ps(self.0)) as u32
        }

        lanewise! {
            /// Both set.
            and: M8 -> M8 = _mm256_and_ps;
            /// Either set.
            or: M8 -> M8 = _mm256_or_ps;
        }

        /// `self` set and `o` not.
        #[inline(always)]
        pub fn and_not(self, o: Self) -> Self {
            Self(avx!(_mm256_andnot_ps(o.0, self.0)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn f64_lanes_compute_what_scalar_code_computes() {
        let Some(avx) = Avx2::detect() else {
            return;
        };
        let v = [
            -2.5f32,
            -0.0,
            0.5,
            1.5,
            f32::NAN,
            f32::INFINITY,
            -1e-45,
            123_456.79,
        ];
        let [low, high] = avx.f8(v).to_f64s();
        let bits = |d: D4| d.to_bits().to_array().map(f64::from_bits);
        let widened: Vec<f64> = v.iter().map(|&x| x as f64).collect();
        assert_eq!(
            [bits(low), bits(high)].concat().map_bits(),
            widened.map_bits()
        );
        for (d, w) in [(low, &widened[..4]), (high, &widened[4..])] {
            let each = |f: fn(f64) -> f64| w.iter().map(|&x| f(x)).collect::<Vec<_>>();
            assert_eq!(bits(d.abs()).to_vec().map_bits(), each(f64::abs).map_bits());
            assert_eq!(
                bits(d.trunc()).to_vec().map_bits(),
                each(f64::trunc).map_bits()
            );
            let signed = each(|x| 3.0f64.copysign(x));
            let three = avx.splat_f64(3.0);
            assert_eq!(
                bits(three.copysign(d)).to_vec().map_bits(),
                signed.map_bits()
            );
            let sums = each(|x| x + x * 2.0);
            assert_eq!(
                bits(d + d * avx.splat_f64(2.0)).to_vec().map_bits(),
                sums.map_bits()
            );
            let one = avx.splat_f64(1.0);
            let (a, b) = (avx.splat_u64(7), avx.splat_u64(9));
            let picked = D4::select(d.lt(one), a, b).to_array();
            let want: Vec<u64> = w.iter().map(|&x| if x < 1.0 { 7 } else { 9 }).collect();
            assert_eq!(picked.to_vec(), want);
            assert_eq!((b - a).to_array(), [2; 4]);
            assert_eq!((a - b).to_array(), [u64::MAX - 1; 4]);
        }
    }

    /// The bits of each value, so that NaNs compare.
    trait MapBits {
        fn map_bits(&self) -> Vec<u64>;
    }

    impl MapBits for [f64] {
        fn map_bits(&self) -> Vec<u64> {
            self.iter().map(|x| x.to_bits()).collect()
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn i32_lanes_compute_what_scalar_code_computes() {
        let Some(avx) = Avx2::detect() else {
            return;
        };
        // Products and sums that wrap, signs, and hashed values.
        let mut values = vec![
            i32::MAX,
            i32::MIN,
            -1,
            0,
            1,
            0x7feb_352d,
            0x846c_a68b_u32 as i32,
        ];
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        while values.len() < 8 * 64 {
            x = crate::sampling::rng::mix64(x);
            values.extend([x as u32 as i32, (x >> 32) as u32 as i32]);
        }
        values.truncate(8 * 64);
        for (a, b) in values.chunks_exact(8).zip(values.chunks_exact(8).rev()) {
            let (a, b): ([i32; 8], [i32; 8]) = (a.try_into().unwrap(), b.try_into().unwrap());
            let (p, q) = (avx.i8(a), avx.i8(b));
            let each = |f: fn(i32, i32) -> i32| std::array::from_fn::<i32, 8, _>(|k| f(a[k], b[k]));
            assert_eq!((p * q).to_array(), each(i32::wrapping_mul));
            assert_eq!((p + q).to_array(), each(i32::wrapping_add));
            assert_eq!((p & q).to_array(), each(|x, y| x & y));
            assert_eq!((p ^ q).to_array(), each(|x, y| x ^ y));
            assert_eq!(p.shr::<15>().to_array(), a.map(|x| (x as u32 >> 15) as i32));
            assert_eq!(p.shl::<30>().to_array(), a.map(|x| x << 30));
            let eq = (0..8).filter(|&k| a[k] == b[k]).fold(0, |m, k| m | 1 << k);
            assert_eq!(p.eq(q).bits(), eq);
            assert_eq!(p.eq(p).bits(), 0xff);
        }
        assert_eq!(avx.splat_u64(u64::MAX - 2).to_array(), [u64::MAX - 2; 4]);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lanes_compute_what_scalar_code_computes() {
        let Some(avx) = Avx2::detect() else {
            return; // no AVX2 here: nothing to check, callers take the scalar path
        };
        let a = [1.0, -2.0, f32::NAN, 0.0, -0.0, 3.5, f32::INFINITY, 1e-30];
        let b = [2.0, -3.0, 1.0, f32::NAN, 0.0, 3.5, 1.0, -1e30];
        let (x, y) = (avx.f8(a), avx.f8(b));
        // Bit for bit, except that a NaN's sign and payload carry no meaning (the CPU's
        // 0 / 0 is negative, the compiler's constant folding's positive).
        let key = |x: f32| if x.is_nan() { u32::MAX } else { x.to_bits() };
        let each =
            |f: fn(f32, f32) -> f32| -> [u32; 8] { std::array::from_fn(|i| key(f(a[i], b[i]))) };
        let bits = |v: F8| v.to_array().map(key);
        assert_eq!(bits(x + y), each(|p, q| p + q));
        assert_eq!(bits(x - y), each(|p, q| p - q));
        assert_eq!(bits(x * y), each(|p, q| p * q));
        assert_eq!(bits(x / y), each(|p, q| p / q));
        assert_eq!(bits(x.max(y)), each(|p, q| if p > q { p } else { q }));
        assert_eq!(bits(x.min(y)), each(|p, q| if p < q { p } else { q }));
        assert_eq!(bits(x.copysign(y)), each(|p, q| p.copysign(q)));
        let one = |f: fn(f32) -> f32| -> [u32; 8] { std::array::from_fn(|i| key(f(a[i]))) };
        assert_eq!(bits(x.sqrt()), one(f32::sqrt));
        assert_eq!(bits(x.abs()), one(f32::abs));
        assert_eq!(bits(-x), one(|p| -p));
        // Sign bits, of -0.0 too (a NaN's is its own: `a`'s is positive, as written).
        let negative = (0..8)
            .map(|i| u32::from(a[i].is_sign_negative()) << i)
            .sum::<u32>();
        assert_eq!(x.sign_bits(), negative);
        // Three-vectors: glam's dot product and normalisation, summed in its order.
        let c = [0.3, 1e-20, -7.0, 2.0, 0.0, 1e19, -0.5, 4.0];
        let v = |i: usize| glam::Vec3::new(a[i], b[i], c[i]);
        let lanes = [x, y, avx.f8(c)];
        let dot: [u32; 8] = std::array::from_fn(|i| key(v(i).dot(v((i + 1) % 8))));
        let next = [1, 2, 3, 4, 5, 6, 7, 0].map(|i| [a[i], b[i], c[i]]);
        let shifted = [0, 1, 2].map(|k| avx.f8(next.map(|p| p[k])));
        assert_eq!(bits(dot3(&lanes, &shifted)), dot);
        let unit = normalize3(avx, lanes);
        for (k, axis) in unit.iter().enumerate() {
            let want: [u32; 8] = std::array::from_fn(|i| key(v(i).normalize()[k]));
            assert_eq!(bits(*axis), want, "axis {k}");
        }
        // Integer lanes, on values `as i32` keeps (in range, not NaN).
        let t = avx.f8([0.0, 0.99, 1.5, 3.999, -2.5, 7.0, 1e6, -0.0]);
        let q = t.to_i32();
        let ints = [0, 0, 1, 3, -2, 7, 1_000_000, 0];
        assert_eq!(q.to_f32().to_array(), ints.map(|i| i as f32));
        let one_i = avx.splat_i32(1);
        let odd = (0..8)
            .map(|i| u32::from(ints[i] & 1 == 1) << i)
            .sum::<u32>();
        assert_eq!((q & one_i).eq(one_i).bits(), odd);
        assert_eq!(
            (q + one_i).to_f32().to_array(),
            ints.map(|i| (i + 1) as f32)
        );
        // Bit casts, at the edges of `i32`.
        let w = [
            i32::MIN,
            -1,
            0,
            1,
            i32::MAX,
            0x7feb_352d,
            -0x5432_1000,
            12_345,
        ];
        let wi = avx.i8(w);
        assert_eq!(wi.to_array(), w);
        assert_eq!(x.to_bits().to_array(), a.map(|p| p.to_bits() as i32));
        let back = F8::from_bits(wi).to_array().map(f32::to_bits);
        assert_eq!(back, w.map(|p| p as u32));
        let flipped = t.flip_bits((q & avx.splat_i32(2)).shl::<30>()).to_array();
        for i in 0..8 {
            let sign = ((ints[i] & 2) as u32) << 30;
            let want = f32::from_bits(t.to_array()[i].to_bits() ^ sign);
            assert_eq!(flipped[i].to_bits(), want.to_bits());
        }
        let mask =
            |f: fn(f32, f32) -> bool| (0..8).map(|i| u32::from(f(a[i], b[i])) << i).sum::<u32>();
        assert_eq!(x.lt(y).bits(), mask(|p, q| p < q));
        assert_eq!(x.le(y).bits(), mask(|p, q| p <= q));
        assert_eq!(x.eq(y).bits(), mask(|p, q| p == q));
        let m = M8::from_bits(avx, 0b1010_0110);
        assert_eq!(m.bits(), 0b1010_0110);
        assert_eq!(
            avx.m8([true, false, true, true, false, false, false, true])
                .bits(),
            0b1000_1101
        );
        assert_eq!(m.and(x.lt(y)).bits(), 0b1010_0110 & mask(|p, q| p < q));
        assert_eq!(m.or(x.lt(y)).bits(), 0b1010_0110 | mask(|p, q| p < q));
        assert_eq!(m.and_not(x.lt(y)).bits(), 0b1010_0110 & !mask(|p, q| p < q));
        let picked = F8::select(m, x, y).to_array();
        for i in 0..8 {
            let want = if 0b1010_0110 >> i & 1 != 0 {
                a[i]
            } else {
                b[i]
            };
            assert_eq!(picked[i].to_bits(), want.to_bits());
        }
        assert_eq!(
            avx.f8([4.0, 2.0, 7.0, -1.5, 9.0, 3.0, 0.5, 8.0]).min_lane(),
            -1.5
        );
        for top in 0..8 {
            let lanes = lanes8(|l| if l == top { 9.5 } else { l as f32 - 4.0 });
            assert_eq!(avx.f8(lanes).max_lane(), 9.5, "the largest in lane {top}");
        }
        assert_eq!(avx.splat(2.5).to_array(), [2.5; 8]);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn a_kernel_runs_where_the_proof_is_made() {
        struct Sum(u32, u32);
        impl Kernel for Sum {
            type Output = u32;
            #[inline(always)]
            fn run(self, _: Avx2) -> u32 {
                self.0 + self.1
            }
        }
        if let Some(avx) = Avx2::detect() {
            assert_eq!(avx.run(Sum(2, 2)), 4);
        }
    }
}
