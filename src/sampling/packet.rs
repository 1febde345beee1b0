//! A packet's pixel samplers: the samplers of up to [`LANES`] neighbouring pixels of one
//! pass, whose camera rays, and their first hits' shadow rays, are traced together. They
//! draw their points together too: jittered points of a tabled set run in AVX2 lanes
//! (`sampling::avx2`), where one point alone is some fifty instructions, a chain of two
//! hashes and two dependent loads. What the lanes need (the samplers' keys, the pass's row
//! of the table) is gathered once per packet, not once per draw.

#[cfg(target_arch = "x86_64")]
use super::{avx2, Layout, SamplerKind, Shuffle, TABLE_ROWS};
use super::{Effect, PixelSampler};
use crate::math::Point2Lanes;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;
use crate::simd::LANES;

/// The samplers of a packet's pixels, which hand out each dimension's points for all of
/// them at once: each sampler's own ([`PixelSampler::get`]'s), bit for bit.
pub struct SamplerPacket<'p, 'a> {
    /// Borrowed: the samplers are most of a kilobyte, which a move copies.
    samplers: &'p [PixelSampler<'a>],
    /// Where the packet's points can run in lanes: what the kernel reads.
    #[cfg(target_arch = "x86_64")]
    lanes: Option<Lanes<'a>>,
}

/// What the AVX2 kernel reads of a packet of jittered samplers of one tabled set and pass.
#[cfg(target_arch = "x86_64")]
struct Lanes<'a> {
    avx: Avx2,
    /// What each lane's points are made from, from its set and sample keys (lanes past the
    /// packet's end repeat the first's).
    keys: avx2::Keys,
    /// The pass's row of its set's table of permutations.
    row: &'a [u16; TABLE_ROWS],
    grid: &'a [Layout; 2],
    /// The effect every other one is frozen for, if any ([`PixelSampler::get`]).
    isolate: Option<Effect>,
    /// The dimensions the points are stratified in ([`super::SamplerSetup::stratifying`]).
    stratified: u32,
}

impl<'p, 'a> SamplerPacket<'p, 'a> {
    /// The packet of `samplers` (at most [`LANES`]).
    pub fn new(samplers: &'p [PixelSampler<'a>]) -> Self {
        assert!(
            samplers.len() <= LANES,
            "a packet holds at most {LANES} samplers"
        );
        Self {
            #[cfg(target_arch = "x86_64")]
            lanes: Lanes::of(samplers),
            samplers,
        }
    }

    /// The packet's samplers, in lane order.
    pub fn samplers(&self) -> &'p [PixelSampler<'a>] {
        self.samplers
    }

    /// How many pixels the packet holds.
    pub fn len(&self) -> usize {
        self.samplers.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.samplers.is_empty()
    }

    /// Whether [`Self::get`] draws dimension `dim` of `effect` in lanes: for all the lanes at
    /// about what one point costs alone, where elsewhere it draws them one by one. A caller
    /// that needs a point for only some lanes draws it for all of them only then.
    pub fn in_lanes(&self, (effect, dim): (Effect, u32)) -> bool {
        #[cfg(target_arch = "x86_64")]
        return self.lanes.as_ref().is_some_and(|l| l.draws(effect, dim));
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (effect, dim);
            false
        }
    }

    /// The points of dimensions `dims`, each with the effect it serves, of every sampler,
    /// by lane (lanes past [`Self::len`] hold the origin). Several dimensions a call: in
    /// lanes, one dimension's chain of steps overlaps the next's. A call mixing dimensions
    /// drawn in lanes with others (frozen by an isolated effect, or not stratified) draws
    /// the first in lanes and the others one by one. Out of line, so that a profile shows
    /// sample generation's whole share.
    #[inline(never)]
    pub fn get<const N: usize>(&self, dims: [(Effect, u32); N]) -> [Point2Lanes; N] {
        #[cfg(target_arch = "x86_64")]
        if let Some(lanes) = &self.lanes {
            if let Some(mut points) = lanes.get(dims, self.len()) {
                for (points, &(effect, dim)) in points.iter_mut().zip(&dims) {
                    if !lanes.draws(effect, dim) {
                        *points = self.one_by_one(effect, dim);
                    }
                }
                return points;
            }
        }
        dims.map(|(effect, dim)| self.one_by_one(effect, dim))
    }

    /// The points of dimension `dim` drawn by each sampler in turn.
    fn one_by_one(&self, effect: Effect, dim: u32) -> Point2Lanes {
        let mut points = Point2Lanes::default();
        for (l, s) in self.samplers.iter().enumerate() {
            points.set(l, s.get(effect, dim));
        }
        points
    }
}

#[cfg(target_arch = "x86_64")]
impl<'a> Lanes<'a> {
    /// The lanes of `samplers`, if they can run in lanes: jittered samplers of one tabled
    /// set and pass, on a CPU with AVX2.
    fn of(samplers: &[PixelSampler<'a>]) -> Option<Self> {
        let first = samplers.first()?;
        let Shuffle::Table { by_pass } = &first.share.deal else {
            return None;
        };
        let alike = samplers
            .iter()
            .all(|s| std::ptr::eq(s.share, first.share) && s.in_set == first.in_set);
        if !(alike && first.kind == SamplerKind::Jittered) {
            return None;
        }
        // Lanes past the samplers repeat the first's keys. Written in place: collected and
        // padded, the keys cost more than the kernel's hashes of them.
        let (mut set_keys, mut sample_keys) = ([first.set_key; LANES], [first.sample_key; LANES]);
        for ((set, sample), s) in set_keys.iter_mut().zip(&mut sample_keys).zip(samplers) {
            (*set, *sample) = (s.set_key, s.sample_key);
        }
        Some(Self {
            avx: Avx2::detect()?,
            keys: avx2::Keys::of(set_keys, sample_keys),
            row: Shuffle::pass_row(by_pass, first.in_set),
            grid: &first.share.layouts,
            isolate: first.isolate,
            stratified: first.stratified,
        })
    }

    /// Whether the lanes draw dimension `dim` of `effect`: it is drawn (not frozen by an
    /// isolated effect) and stratified (the camera's and the first hit's dimensions).
    #[inline(always)]
    fn draws(&self, effect: Effect, dim: u32) -> bool {
        self.isolate.is_none_or(|only| only == effect) && dim < self.stratified
    }

    /// The points of `dims` for the packet's `n` lanes, where some one is drawn in lanes
    /// ([`Lanes::draws`]); those of the others are the kernel's and must be replaced.
    #[inline(always)]
    fn get<const N: usize>(&self, dims: [(Effect, u32); N], n: usize) -> Option<[Point2Lanes; N]> {
        if !dims.iter().any(|&(effect, dim)| self.draws(effect, dim)) {
            return None;
        }
        let mut points = self.avx.run(avx2::Jittered {
            keys: self.keys,
            row: self.row,
            dims: dims.map(|(_, dim)| dim),
            grid: self.grid,
        });
        if n < LANES {
            for p in &mut points {
                p.x[n..].fill(0.0);
                p.y[n..].fill(0.0);
            }
        }
        Some(points)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SamplerKind, SamplerSetup};
    use super::*;
    use crate::math::Point2;

    /// Each of the packet's lanes must hold its own sampler's point, bit for bit, whether
    /// the lanes ran in AVX2 or one by one, and the lanes past its end the origin.
    fn assert_each_lane_is_its_own(
        packet: &SamplerPacket,
        dims: &[(Effect, u32)],
        got: &[Point2Lanes],
        what: &str,
    ) {
        for (&(effect, dim), points) in dims.iter().zip(got) {
            for lane in 0..LANES {
                let p = points.get(lane);
                let want = packet
                    .samplers()
                    .get(lane)
                    .map_or(Point2::ZERO, |s| s.get(effect, dim));
                assert_eq!(
                    (p.x.to_bits(), p.y.to_bits()),
                    (want.x.to_bits(), want.y.to_bits()),
                    "{what}, lane {lane}, dimension {dim}"
                );
            }
        }
    }

    #[test]
    fn a_packet_draws_each_pixels_own_points() {
        // Every kind; tabled (16, 9, 600 samples: 8, 5 and 300 cells a half) and computed
        // (2100) permutations; split and whole setups; each effect isolated or none (and
        // with an effect isolated, the light's dimension past the stratified ones); packets
        // of one to eight pixels, neighbours and scattered; one, two and three dimensions a
        // call.
        let pixels = [
            0u64,
            1,
            2,
            3,
            4,
            5,
            6,
            7,
            640,
            99_999,
            3,
            12,
            1 << 40,
            77,
            5,
            8,
        ];
        let dims = [(Effect::Pixel, 0), (Effect::Light, 5), (Effect::Lens, 1)];
        for (kind, _) in SamplerKind::ALL {
            for samples in [16u32, 9, 600, 2100] {
                for whole in [false, true] {
                    for isolate in [None, Some(Effect::Light), Some(Effect::Pixel)] {
                        let setup = match whole {
                            true => SamplerSetup::whole(kind, samples, 4),
                            false => SamplerSetup::new(kind, samples, 4),
                        };
                        // Dimension 5 uniform, or stratified as 0 and 1 are.
                        let stratified = if isolate.is_some() { 4 } else { u32::MAX };
                        let setup = setup.isolating(isolate).stratifying(stratified);
                        for (pass, n) in [(0u32, 8usize), (1, 3), (7, 1), (600, 8), (2099, 5)] {
                            let at = (pass as usize) % 8;
                            let lanes: Vec<PixelSampler> = pixels[at..at + n]
                                .iter()
                                .map(|&p| setup.pixel(p, pass))
                                .collect();
                            let packet = SamplerPacket::new(&lanes);
                            let what =
                                format!("{kind:?} {samples} whole {whole} {isolate:?} pass {pass}");
                            assert_each_lane_is_its_own(
                                &packet,
                                &dims[..1],
                                &packet.get([dims[0]]),
                                &what,
                            );
                            assert_each_lane_is_its_own(
                                &packet,
                                &dims[1..],
                                &packet.get([dims[1], dims[2]]),
                                &what,
                            );
                            assert_each_lane_is_its_own(&packet, &dims, &packet.get(dims), &what);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_packet_says_which_dimensions_it_draws_in_lanes() {
        // In lanes: jittered samplers of a tabled set (16 samples: 8 cells a half), on a CPU
        // with AVX2, in a stratified dimension that is not frozen. Else one by one.
        let avx = crate::simd::Avx2::detect().is_some();
        let packet_of = |setup: &SamplerSetup, check: &dyn Fn(&SamplerPacket)| {
            let lanes: Vec<PixelSampler> = (0..8).map(|p| setup.pixel(p, 3)).collect();
            check(&SamplerPacket::new(&lanes));
        };
        let jittered = SamplerSetup::new(SamplerKind::Jittered, 16, 4).stratifying(5);
        packet_of(&jittered, &|p| {
            assert_eq!(p.in_lanes((Effect::Reflection, 4)), avx);
            assert!(
                !p.in_lanes((Effect::Reflection, 5)),
                "past the stratified ones"
            );
        });
        let isolated =
            SamplerSetup::new(SamplerKind::Jittered, 16, 4).isolating(Some(Effect::Light));
        packet_of(&isolated, &|p| {
            assert_eq!(p.in_lanes((Effect::Light, 3)), avx);
            assert!(!p.in_lanes((Effect::Reflection, 4)), "frozen");
            // A call mixing the two still runs the kernel, for the one it draws in lanes;
            // the frozen one is drawn one by one, as each lane's sampler has it.
            let mixed = [(Effect::Light, 3), (Effect::Reflection, 4)];
            #[cfg(target_arch = "x86_64")]
            assert_eq!(
                p.lanes
                    .as_ref()
                    .is_some_and(|l| l.get(mixed, p.len()).is_some()),
                avx,
                "the kernel runs"
            );
            assert_each_lane_is_its_own(p, &mixed, &p.get(mixed), "mixed");
        });
        for setup in [
            SamplerSetup::new(SamplerKind::Jittered, 2100, 4),
            SamplerSetup::new(SamplerKind::Random, 16, 4),
            SamplerSetup::new(SamplerKind::Sobol, 16, 4),
        ] {
            packet_of(&setup, &|p| assert!(!p.in_lanes((Effect::Pixel, 0))));
        }
    }

    #[test]
    fn packets_of_no_pixel_or_of_two_passes_draw_each_their_own() {
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 4);
        let none = SamplerPacket::new(&[]);
        assert!(none.is_empty());
        assert_eq!(none.get([(Effect::Pixel, 0)]), [Point2Lanes::default()]);
        // Pixels of two passes in one packet are drawn one by one, each its own.
        let mixed = [setup.pixel(1, 0), setup.pixel(2, 2)];
        let packet = SamplerPacket::new(&mixed);
        let dims = [(Effect::Pixel, 1)];
        assert_each_lane_is_its_own(&packet, &dims, &packet.get(dims), "two passes");
    }

    #[test]
    #[should_panic(expected = "at most 8 samplers")]
    fn a_packet_holds_at_most_eight_samplers() {
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 4);
        let nine: Vec<PixelSampler> = (0..9).map(|p| setup.pixel(p, 0)).collect();
        SamplerPacket::new(&nine);
    }
}
