//! Sample generation: which point in `[0, 1)^2` a pixel gets for each sampled dimension
//! (pixel area, lens, time, light, reflection and transmission lobes) in each pass, and the
//! warps that map those points onto disks, cones and spheres.
//!
//! A [`PixelSampler`] is made per (pixel, pass) and hands out one 2D point per numbered
//! dimension, so pass `k` of pixel `p` always sees the same numbers, and dimension `d` means
//! the same thing (say, the first light at the first bounce) in every pass. Every sampler
//! serves every dimension.
//!
//! The passes alternate between two halves, even and odd, and each half follows a pattern
//! of its own, seeded independently, for half the target: the two halves' images are then
//! independent estimates, which the film's error estimate needs (with one pattern for
//! all passes the halves are correlated, and the estimate came out 1.7 to 6 times the
//! true error for jittered, Poisson and Sobol samples; `tests/estimate.rs`). A target of
//! 16 jittered samples is two interleaved sets of 8 (4 x 2 strata each).
//!
//! That independence has a price: two stratified sets of `n/2` integrate an edge worse
//! than one of `n` (with `m` strata the variance at an edge falls as `m^-1.5`, so two
//! halves hold about 1.4 times the variance of one whole set). A render that needs no
//! estimate can have every pass follow one pattern of the whole target instead
//! ([`SamplerSetup::whole`], `[render] error_estimate = false`).

pub mod poisson;
pub mod rng;
pub mod sobol;
pub mod warp;

#[cfg(target_arch = "x86_64")]
mod avx2;
mod packet;
mod pass;

pub use packet::SamplerPacket;
pub use pass::PassSampler;

use crate::math::Point2;
use poisson::Pattern;
use rng::{hash_dim, hash_with, jitter, unit_f32, unit_pair, Divisor, Permutation};
use std::sync::Arc;

/// The largest `f32` below 1.
const ONE_MINUS_ULP: f32 = 1.0 - f32::EPSILON / 2.0;

/// The sample patterns a scene can ask for (`[render] sampler`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SamplerKind {
    /// Cook's jittered n x n stratification in every dimension, with an independent
    /// per-pixel shuffle of strata per dimension (so dimensions are uncorrelated). A
    /// renderer stratifies the camera's and the first hit's dimensions and draws the deeper
    /// bounces' as independent uniform points ([`SamplerSetup::stratifying`]).
    #[default]
    Jittered,
    /// Independent uniform points.
    Random,
    /// A Poisson-disk pattern of `samples` points (see [`poisson`]), toroidally shifted and
    /// reordered per pixel and dimension.
    Poisson,
    /// Owen-scrambled Sobol (see [`sobol`]): stratified at every power of two, with no
    /// sample count fixed in advance.
    Sobol,
}

impl SamplerKind {
    /// Every kind with its scene-file name.
    pub const ALL: [(SamplerKind, &'static str); 4] = [
        (SamplerKind::Jittered, "jittered"),
        (SamplerKind::Random, "random"),
        (SamplerKind::Poisson, "poisson"),
        (SamplerKind::Sobol, "sobol"),
    ];

    /// The scene-file name.
    pub fn name(self) -> &'static str {
        crate::names::name_in(&Self::ALL, self)
    }

    /// The kind with this scene-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        crate::names::find_in(&Self::ALL, name)
    }
}

/// The effects whose sample dimensions a render draws, for isolating one's noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Effect {
    /// The pixel area (antialiasing).
    Pixel,
    /// The lens (depth of field).
    Lens,
    /// The shutter interval (motion blur).
    Time,
    /// The lights' areas (soft shadows).
    Light,
    /// The reflection lobes (glossy reflection).
    Reflection,
    /// The transmission lobes (translucency) and glass's choice of branch.
    Transmission,
}

impl Effect {
    /// Every effect with its name.
    pub const ALL: [(Effect, &'static str); 6] = [
        (Effect::Pixel, "pixel"),
        (Effect::Lens, "lens"),
        (Effect::Time, "time"),
        (Effect::Light, "light"),
        (Effect::Reflection, "reflection"),
        (Effect::Transmission, "transmission"),
    ];

    /// The name.
    pub fn name(self) -> &'static str {
        crate::names::name_in(&Self::ALL, self)
    }

    /// The effect of this name.
    pub fn from_name(name: &str) -> Option<Self> {
        crate::names::find_in(&Self::ALL, name)
    }
}

/// What every pixel's sampler shares: the kind and the patterns the passes follow.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplerSetup {
    kind: SamplerKind,
    /// The even passes' pattern, then the odd passes'; or one that every pass follows.
    shares: Box<[Share]>,
    /// Where set, every other effect's dimensions are frozen (see [`Self::isolating`]).
    isolate: Option<Effect>,
    /// Jittered points stratify the dimensions below this; see [`Self::stratifying`].
    stratified: u32,
    seed: u64,
}

/// The pattern one share of the passes follows: the even or the odd half, or all of them.
#[derive(Clone, Debug, PartialEq)]
struct Share {
    /// The stratification grid of [`grid`], `[long, short]` cells, lying along x (`long`
    /// columns), then along y, with what a point in a cell needs of it worked out once. A
    /// set is `long * short` of the share's passes.
    layouts: [Layout; 2],
    /// How each dimension deals a set's passes to its strata: the grid's cells, or the
    /// Poisson-disk pattern's points.
    deal: Shuffle,
    /// The Poisson-disk pattern, for [`SamplerKind::Poisson`] only.
    pattern: Option<Arc<Pattern>>,
    /// Passes of the share in one set of its pattern (the strata `deal` deals to), with its
    /// reciprocal: every pixel of every pass divides its pass's index by it, and a hardware
    /// division was a third of a pixel sampler's making.
    set: Divisor,
    seed: u64,
}

impl Share {
    fn new(kind: SamplerKind, samples: u64, seed: u64) -> Self {
        let pattern = (kind == SamplerKind::Poisson).then(|| {
            let n = samples.min(poisson::MAX_POINTS as u64) as usize;
            Arc::new(Pattern::new(n, hash_with(seed, 0x9015)))
        });
        let [long, short] = grid(samples.min(u32::MAX as u64) as u32);
        let set = pattern
            .as_ref()
            .map_or(long * short, |p| p.points.len() as u32);
        // Only the stratified kinds deal passes to strata (the others just count sets).
        let deal = match kind {
            SamplerKind::Jittered | SamplerKind::Poisson => Shuffle::new(set, seed),
            SamplerKind::Random | SamplerKind::Sobol => Shuffle::Hashed(Permutation::new(set)),
        };
        Self {
            layouts: [Layout::new(long, short), Layout::new(short, long)],
            set: Divisor::new(deal.size()),
            deal,
            pattern,
            seed,
        }
    }
}

/// Sets of at most this many strata (grid cells, Poisson points) are dealt from a table of
/// permutations: sample targets up to 2048. A table holds `TABLE_ROWS` entries of 2 bytes
/// per stratum, 2 MiB at the most, and a pass reads 2 KiB of it.
const TABLED_CELLS: u32 = 1024;
/// Permutations in such a table. A pixel's first 1024 dimensions in a set take distinct
/// rows ([`table_row`]); dimensions of two pixels share one with probability 1/1024 (and
/// are then correlated, though each stays stratified and unbiased).
const TABLE_ROWS: usize = 1024;

/// The row of a table of permutations that dimension `dim` of the pixel whose set key is
/// `set_key` takes: `first + dim * stride` (mod [`TABLE_ROWS`]), both from the key, the
/// stride odd, so that a pixel's dimensions take distinct rows. The rows are independent
/// random permutations, so distinct rows are all a pixel's dimensions need to be
/// uncorrelated: a multiply and an add, where a hash per dimension was half of a jittered
/// point's cost. Rows in the table's upper half lie their oblong grids along y.
#[inline]
fn table_row(set_key: u64, dim: u32) -> u32 {
    let (first, stride) = (set_key as u32, (set_key >> 32) as u32 | 1);
    first.wrapping_add(dim.wrapping_mul(stride)) % TABLE_ROWS as u32
}

/// Which way a grid lies for table row `row` (see [`table_row`]): 0 along x, 1 along y.
#[inline]
fn lie_of_row(row: u32) -> usize {
    (row >= TABLE_ROWS as u32 / 2) as usize
}

/// How a set of passes is dealt to a grid's cells, one permutation per (pixel, set,
/// dimension) picked by its key.
#[derive(Clone, Debug, PartialEq)]
enum Shuffle {
    /// Grids of up to [`TABLED_CELLS`] cells: a row of a table of random permutations
    /// ([`table_row`]), a load where Kensler's permutation is a chain of a dozen
    /// dependent multiplies (it was most of a jittered point's cost, and a fifth of a
    /// 576-sample render's).
    /// Entry `index * TABLE_ROWS + row` is row `row`'s cell for pass `index`: stored by
    /// pass, as every pixel of a pass reads only its pass's `TABLE_ROWS` entries (stored by
    /// row, a 32-cell half's table was 32 KiB read at random, most of a point's time in
    /// L1 misses on a 64-sample render).
    Table { by_pass: Arc<[u16]> },
    /// Larger grids: Kensler's permutation, computed.
    Hashed(Permutation),
}

impl Shuffle {
    fn new(cells: u32, seed: u64) -> Self {
        if cells > TABLED_CELLS {
            return Shuffle::Hashed(Permutation::new(cells));
        }
        let n = cells as usize;
        let mut by_pass = vec![0u16; TABLE_ROWS * n];
        let mut row: Vec<u16> = Vec::with_capacity(n);
        for r in 0..TABLE_ROWS {
            row.clear();
            row.extend(0..cells as u16);
            // Fisher-Yates, from the share's seed; `j` by multiply and shift (Lemire), as a
            // 1024-cell table takes a million of them.
            let key = hash_with(seed ^ 0x5eed_7ab1e, r as u64);
            for i in (1..n).rev() {
                let j = ((hash_dim(key, i as u64) >> 32) * (i as u64 + 1)) >> 32;
                row.swap(i, j as usize);
            }
            for (i, &c) in row.iter().enumerate() {
                by_pass[i * TABLE_ROWS + r] = c;
            }
        }
        Shuffle::Table {
            by_pass: by_pass.into(),
        }
    }

    /// How many strata a set deals to.
    fn size(&self) -> u32 {
        match self {
            // `TABLE_ROWS` entries per stratum.
            Shuffle::Table { by_pass } => (by_pass.len() / TABLE_ROWS) as u32,
            Shuffle::Hashed(p) => p.size(),
        }
    }

    /// The cell of the set's pass `index` in the permutation `key` picks.
    #[inline]
    fn cell(&self, index: u32, key: u32) -> u32 {
        match self {
            Shuffle::Table { by_pass } => Self::tabled(by_pass, index, key % TABLE_ROWS as u32),
            Shuffle::Hashed(p) => p.apply(index, key),
        }
    }

    /// The cell of the set's pass `index` in row `row` of a [`Shuffle::Table`].
    #[inline]
    fn tabled(by_pass: &[u16], index: u32, row: u32) -> u32 {
        by_pass[index as usize * TABLE_ROWS + row as usize] as u32
    }

    /// The cells of a [`Shuffle::Table`]'s set pass `index` in each permutation.
    #[cfg(target_arch = "x86_64")]
    fn pass_row(by_pass: &[u16], index: u32) -> &[u16; TABLE_ROWS] {
        let start = index as usize * TABLE_ROWS;
        by_pass[start..start + TABLE_ROWS]
            .try_into()
            .expect("a table holds TABLE_ROWS entries per pass")
    }
}

/// A jittered grid of `cols x rows` cells, with what a point in a cell needs of it worked
/// out once.
#[derive(Clone, Debug, PartialEq)]
struct Layout {
    cols: Divisor,
    /// One over the columns, then over the rows.
    inv: [f32; 2],
    /// Per column, then per row: the largest value inside it, which a point whose sum
    /// rounds up is held to, so it stays in its cell (and below 1).
    tops: [Vec<f32>; 2],
    /// For grids of up to [`TABLED_CELLS`] cells, the interactive sample counts, each
    /// cell's [`Self::corner`], so a point is one load away from its cell rather than a
    /// division and two more loads; empty for larger grids.
    corners: Vec<Corner>,
}

/// A cell's column and row, then the top of each (see [`Layout::tops`]).
type Corner = [f32; 4];

impl Layout {
    fn new(cols: u32, rows: u32) -> Self {
        let inv = [1.0 / cols as f32, 1.0 / rows as f32];
        let tops = |n: u32, inv: f32| (1..=n).map(|c| (c as f32 * inv).next_down()).collect();
        let mut layout = Self {
            cols: Divisor::new(cols),
            inv,
            tops: [tops(cols, inv[0]), tops(rows, inv[1])],
            corners: Vec::new(),
        };
        if cols * rows <= TABLED_CELLS {
            layout.corners = (0..cols * rows).map(|c| layout.corner(c)).collect();
        }
        layout
    }

    /// Cell `cell`'s (row-major) column and row, and their tops.
    fn corner(&self, cell: u32) -> Corner {
        let (row, col) = (self.cols.quotient(cell), self.cols.remainder(cell));
        let [tops_x, tops_y] = &self.tops;
        [
            col as f32,
            row as f32,
            tops_x[col as usize],
            tops_y[row as usize],
        ]
    }

    /// The point at `jitter` in the cell of `corner`, strictly inside it.
    #[inline]
    fn point(&self, [x, y, top_x, top_y]: Corner, jitter: [f32; 2]) -> Point2 {
        let below = |c: f32, j: f32, inv: f32, top: f32| {
            let v = (c + j) * inv;
            if v < top {
                v
            } else {
                top
            }
        };
        Point2::new(
            below(x, jitter[0], self.inv[0], top_x),
            below(y, jitter[1], self.inv[1], top_y),
        )
    }
}

/// The jittered grid for `n` samples: `n = long x short` cells when `n` has such a
/// factorisation with `long <= 2 short` (every square and every twice a square, so the
/// halves of the square targets 16, 64, 256 fill 4 x 2, 8 x 4, 16 x 8 grids), else the
/// smallest square of at least `n` cells, partly used.
fn grid(n: u32) -> [u32; 2] {
    let n = n.max(1);
    let root = n.isqrt();
    let fits = (root.div_ceil(2).max(1)..=root)
        .rev()
        .find(|&short| n.is_multiple_of(short) && n / short <= 2 * short);
    match fits {
        Some(short) => [n / short, short],
        None => {
            let side = if root * root == n { root } else { root + 1 };
            [side, side]
        }
    }
}

impl SamplerSetup {
    /// A setup for `samples` samples per pixel (at least 1) in two halves: a pattern of
    /// `ceil(samples / 2)` for the even passes, one of the rest (at least 1) for the odd
    /// ones, each with a seed of its own, so that the film's error estimate holds.
    pub fn new(kind: SamplerKind, samples: u32, seed: u64) -> Self {
        let samples = samples.max(1) as u64;
        let half = |h: u64| Share::new(kind, ((samples + 1 - h) / 2).max(1), hash_with(seed, h));
        Self::of(kind, [half(0), half(1)].into(), seed)
    }

    /// A setup for `samples` samples per pixel (at least 1) in one pattern that every pass
    /// follows: stratified over the whole target, but its halves are not independent, so
    /// the film's error estimate does not hold (see the module's notes).
    pub fn whole(kind: SamplerKind, samples: u32, seed: u64) -> Self {
        let share = Share::new(kind, samples.max(1) as u64, hash_with(seed, 0));
        Self::of(kind, [share].into(), seed)
    }

    fn of(kind: SamplerKind, shares: Box<[Share]>, seed: u64) -> Self {
        Self {
            kind,
            shares,
            isolate: None,
            stratified: u32::MAX,
            seed,
        }
    }

    /// Whether the passes follow two independent halves (made by [`Self::new`]).
    pub fn is_split(&self) -> bool {
        self.shares.len() == 2
    }

    /// The share pass `pass` belongs to, and its index among that share's passes.
    #[inline]
    fn share_of(&self, pass: u32) -> (&Share, u32) {
        // 1 with two shares, 0 with one: a mask and a shift, where a division by the
        // count of shares cost a slow integer division per pixel.
        let split = self.shares.len() as u32 - 1;
        (&self.shares[(pass & split) as usize], pass >> split)
    }

    /// This setup with every effect's dimensions but `effect`'s frozen: each pixel keeps
    /// one point per such dimension in every pass, so the image's remaining noise, and the
    /// error estimate, are that one effect's alone (a diagnostic: the frozen effects are
    /// not integrated). `None` draws every effect as usual.
    pub fn isolating(mut self, effect: Option<Effect>) -> Self {
        self.isolate = effect;
        self
    }

    /// This setup with jittered points stratified in dimensions `0..dims` only, and
    /// independent uniform points in the others (every dimension is stratified unless
    /// set). A renderer stratifies the camera's and the first hit's dimensions: below the
    /// first bounce a dimension's stratification over the passes no longer shows in the
    /// image (the demo's and the glossy scene's RMSE at 16 and 64 samples, 8 seeds: -1.3%
    /// to +0.4% against fully stratified, inside the seeds' spread), and a uniform point
    /// costs half a jittered one. This is pbrt-v3's stratified sampler's choice for the
    /// dimensions past its arrays. The other kinds keep their patterns in every dimension,
    /// which is what they are chosen for.
    pub fn stratifying(mut self, dims: u32) -> Self {
        self.stratified = dims;
        self
    }
}

/// The 2D sample points of one pixel in one pass, one point per numbered dimension.
#[derive(Clone, Debug)]
pub struct PixelSampler<'a> {
    kind: SamplerKind,
    isolate: Option<Effect>,
    /// See [`SamplerSetup::stratifying`].
    stratified: u32,
    /// Keys the frozen points: the pixel's, the same in every pass and share.
    frozen_key: u64,
    share: &'a Share,
    /// Keys the pixel's own scrambling: Sobol's only, 0 for the other kinds.
    pixel_key: u64,
    sample_key: u64,
    /// Keys the permutations of the set of passes this one belongs to.
    set_key: u64,
    /// The pass's place among its share's passes, and within its set.
    index: u32,
    in_set: u32,
}

impl PixelSampler<'_> {
    /// The point of dimension `dim`, which serves `effect`: a fixed one per pixel where
    /// another effect is isolated.
    pub fn get(&self, effect: Effect, dim: u32) -> Point2 {
        match self.isolate {
            Some(only) if only != effect => {
                Point2::from(unit_pair(hash_dim(self.frozen_key, dim as u64)))
            }
            _ => self.get_2d(dim),
        }
    }

    /// The point of dimension `dim`, in `[0, 1)^2`.
    pub fn get_2d(&self, dim: u32) -> Point2 {
        match (self.kind, &self.share.pattern) {
            (SamplerKind::Jittered, _) if dim < self.stratified => self.jittered(dim),
            (SamplerKind::Poisson, Some(pattern)) => self.poisson(dim, pattern),
            (SamplerKind::Sobol, _) => self.sobol(dim),
            // One 128-bit product, cheaper one at a time than a jitter's two hashes.
            (SamplerKind::Random | SamplerKind::Poisson | SamplerKind::Jittered, _) => {
                Point2::from(unit_pair(hash_dim(self.sample_key, dim as u64)))
            }
        }
    }

    /// The share's pass `k` lands in stratum `perm(k mod cells)` of this dimension's own
    /// permutation; each further run of `cells` passes draws a fresh permutation, so a
    /// sample target raised past one set keeps adding stratified sets. An oblong grid lies
    /// along x or y as the same key says, so neither axis is favoured.
    fn jittered(&self, dim: u32) -> Point2 {
        let Shuffle::Table { by_pass } = &self.share.deal else {
            return self.jittered_large(dim);
        };
        let row = table_row(self.set_key, dim);
        let layout = &self.share.layouts[lie_of_row(row)];
        // A tabled set's grid has its corners tabled too: both hold at most TABLED_CELLS.
        let cell = Shuffle::tabled(by_pass, self.in_set, row);
        self.jitter_in(layout, layout.corners[cell as usize], dim)
    }

    /// [`Self::jittered`] in a grid too large for tables, whose permutation and lie a hash
    /// of the dimension picks: apart and out of line, so the tabled path, the interactive
    /// sample counts, saves no registers for its calls.
    #[inline(never)]
    fn jittered_large(&self, dim: u32) -> Point2 {
        let perm_key = hash_dim(self.set_key, dim as u64);
        let layout = &self.share.layouts[(perm_key >> 63) as usize];
        let cell = self.share.deal.cell(self.in_set, perm_key as u32);
        self.jitter_in(layout, layout.corner(cell), dim)
    }

    /// The pass's point of dimension `dim` in the cell of `corner`.
    #[inline]
    fn jitter_in(&self, layout: &Layout, corner: Corner, dim: u32) -> Point2 {
        layout.point(corner, jitter(self.sample_key, dim))
    }

    /// The pass's point of the pixel's scrambled Sobol sequence for dimension `dim`.
    #[inline(never)]
    fn sobol(&self, dim: u32) -> Point2 {
        let [a, b] = sobol::scrambled_2d(self.index, hash_dim(self.pixel_key, dim as u64));
        Point2::new(unit_f32((a as u64) << 32), unit_f32((b as u64) << 32))
    }

    /// The share's pass `k` takes point `perm(k mod n)` of its pattern, shifted on the torus;
    /// each further run of `n` passes draws a fresh order and shift.
    #[inline(never)]
    fn poisson(&self, dim: u32, pattern: &Pattern) -> Point2 {
        let key = hash_dim(self.set_key, dim as u64);
        let p = pattern.points[self.share.deal.cell(self.in_set, key as u32) as usize];
        // A murmur hash of the key, not [`hash_dim`]: its multiply would leave the shift
        // correlated with the key's low bits, which pick the permutation (so the point).
        let shift = Point2::from(unit_pair(hash_with(key, 1)));
        // Both terms are below 1, so subtracting the sum's whole part (0 or 1) wraps it;
        // the min guards the sum rounding to exactly 1.0. Arithmetic, not a comparison:
        // half the sums wrap, at random, and a branch there cost this sampler half its speed.
        let wrap = |v: f32| (v - v as i32 as f32).min(ONE_MINUS_ULP);
        Point2::new(wrap(p.x + shift.x), wrap(p.y + shift.y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(kind: SamplerKind, samples: u32, pixel: u64, dim: u32) -> Vec<Point2> {
        points_seeded(kind, samples, 3, pixel, dim)
    }

    /// The points of one half (0: even passes, 1: odd) of a `samples`-pass render.
    fn half(points: &[Point2], h: usize) -> Vec<Point2> {
        points.iter().skip(h).step_by(2).copied().collect()
    }

    #[test]
    fn an_isolated_effect_alone_varies_from_pass_to_pass() {
        for (kind, _) in SamplerKind::ALL {
            let setup = SamplerSetup::new(kind, 16, 7).isolating(Some(Effect::Light));
            let at = |pass: u32, effect: Effect, dim: u32| setup.pixel(42, pass).get(effect, dim);
            // The pixel dimension is frozen: one point in every pass, in both halves.
            assert!((0..16).all(|p| at(p, Effect::Pixel, 0) == at(0, Effect::Pixel, 0)));
            // The light's is drawn as without isolation.
            let free = SamplerSetup::new(kind, 16, 7);
            for p in 0..16 {
                assert_eq!(at(p, Effect::Light, 3), free.pixel(42, p).get_2d(3));
            }
            assert_ne!(at(0, Effect::Light, 3), at(1, Effect::Light, 3));
        }
    }

    #[test]
    fn grids_up_to_1024_cells_deal_from_a_table_of_true_permutations() {
        let rows_of = |n: usize| -> Vec<Vec<u16>> {
            let deal = Shuffle::new(n as u32, 3);
            let Shuffle::Table { by_pass } = &deal else {
                panic!("{n} cells are tabled");
            };
            assert_eq!((deal.size() as usize, by_pass.len()), (n, n * TABLE_ROWS));
            (0..TABLE_ROWS)
                .map(|r| (0..n).map(|i| by_pass[i * TABLE_ROWS + r]).collect())
                .collect()
        };
        for n in [8, 300, 1024] {
            let rows = rows_of(n);
            for row in &rows {
                let mut sorted = row.to_vec();
                sorted.sort_unstable();
                assert!(sorted.iter().copied().eq(0..n as u16), "{n} cells");
            }
            // Where a pass lands is uniform over the cells: the mean of 1024 rows' first
            // cells is (n - 1) / 2, with an sd of n / sqrt(12 * 1024); 6 sd allowed.
            let mean = rows.iter().map(|r| r[0] as f64).sum::<f64>() / TABLE_ROWS as f64;
            let sd = n as f64 / (12.0 * TABLE_ROWS as f64).sqrt();
            assert!(
                (mean - (n as f64 - 1.0) / 2.0).abs() < 6.0 * sd,
                "{n}: {mean}"
            );
        }
        // The rows differ: of 1024 random permutations of 8 (40320 in all), about 13 pairs
        // coincide by chance; far fewer distinct rows would mean a broken shuffle.
        let rows = rows_of(8);
        let distinct: std::collections::HashSet<&Vec<u16>> = rows.iter().collect();
        assert!(distinct.len() > 990, "{} distinct rows", distinct.len());
        assert!(matches!(Shuffle::new(1025, 3), Shuffle::Hashed(_)));
    }

    #[test]
    fn tabled_dimensions_are_shuffled_independently() {
        // 16 samples: halves of 8 passes on 4 x 2 cells, tabled. Two dimensions of a pixel
        // deal its passes alike only when they pick the same row (1 in 1024) or two rows
        // happen to agree: expected 2 of 2000 pixels; 20 would mean correlated picks.
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 5);
        let cells = |pixel: u64, dim: u32| -> Vec<(u32, u32)> {
            (0..8)
                .map(|k| setup.pixel(pixel, 2 * k).get_2d(dim))
                .map(|p| ((p.x * 4.0) as u32, (p.y * 4.0) as u32))
                .collect()
        };
        let same = (0..2000).filter(|&p| cells(p, 0) == cells(p, 1)).count();
        assert!(same < 20, "{same} of 2000 pixels deal two dimensions alike");
    }

    #[test]
    fn grids_fill_exactly_where_they_can() {
        assert_eq!(grid(1), [1, 1]);
        assert_eq!(grid(8), [4, 2]);
        assert_eq!(grid(9), [3, 3]);
        assert_eq!(grid(32), [8, 4]);
        assert_eq!(grid(128), [16, 8]);
        assert_eq!(grid(12), [4, 3]);
        assert_eq!(grid(5), [3, 3], "no factorisation: a square, partly used");
        assert_eq!(grid(7), [3, 3]);
        for n in 1..2000 {
            let [a, b] = grid(n);
            assert!(a * b >= n && a <= 2 * b, "{n}: {a} x {b}");
        }
    }

    #[test]
    fn jittered_puts_one_point_in_each_stratum_of_every_dimension_in_each_half() {
        // 256 and 600 deal from tables of 128 and 300 cells, 2100 by Kensler's permutation.
        for samples in [32u32, 18, 20, 9, 256, 7, 600, 2100] {
            for dim in 0..4 {
                let all = points(SamplerKind::Jittered, samples, 11, dim);
                for h in 0..2 {
                    let [long, short] = grid(((samples + 1 - h as u32) / 2).max(1));
                    let pts = half(&all, h);
                    assert!(pts
                        .iter()
                        .all(|p| p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0));
                    // Whichever way the grid lies, it lies so for every point of the set.
                    assert!(
                        one_per_cell(&pts, long, short) || one_per_cell(&pts, short, long),
                        "{samples} spp dim {dim} half {h}"
                    );
                }
            }
        }
    }

    #[test]
    fn jittered_points_past_the_stratified_dimensions_are_uniform() {
        // Stratified in dimensions 0..3 only: those are the full pattern's points, and each
        // half puts one point in each of its 8 cells; dimension 3 and on are the pixel's
        // own uniform points, which fill all 8 cells of a half with probability 8!/8^8 (1 in
        // 400), and the stratified dimensions do for every pixel.
        let full = SamplerSetup::new(SamplerKind::Jittered, 16, 11);
        let some = full.clone().stratifying(3);
        let stratified = |setup: &SamplerSetup, dim: u32| {
            (0..200u64)
                .filter(|&pixel| {
                    let pts: Vec<Point2> = (0..16)
                        .map(|pass| setup.pixel(pixel, pass).get_2d(dim))
                        .collect();
                    (0..2).all(|h| {
                        let pts = half(&pts, h);
                        one_per_cell(&pts, 4, 2) || one_per_cell(&pts, 2, 4)
                    })
                })
                .count()
        };
        for dim in 0..3 {
            assert_eq!(stratified(&some, dim), 200, "dimension {dim}");
            assert!((0..16)
                .all(|pass| some.pixel(9, pass).get_2d(dim) == full.pixel(9, pass).get_2d(dim)));
        }
        for dim in 3..6 {
            assert_eq!(
                stratified(&full, dim),
                200,
                "dimension {dim}, fully stratified"
            );
            let uniform = stratified(&some, dim);
            assert!(
                uniform <= 4,
                "dimension {dim}: {uniform} of 200 pixels stratified"
            );
            let p = some.pixel(9, 5).get_2d(dim);
            assert!(
                (0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y),
                "{p:?}"
            );
        }
    }

    /// Whether `pts` put at most one point in each cell of a `cols x rows` grid.
    fn one_per_cell(pts: &[Point2], cols: u32, rows: u32) -> bool {
        let mut cells = vec![0u32; (cols * rows) as usize];
        for p in pts {
            cells[(p.y * rows as f32) as usize * cols as usize + (p.x * cols as f32) as usize] += 1;
        }
        cells.iter().all(|&c| c <= 1)
    }

    #[test]
    fn a_whole_pattern_is_stratified_over_every_pass() {
        // One pattern for all passes: the target's whole grid (8 x 8 for 64, 16 x 16 for
        // 256, 16 x 8 for 128; 600 and 2100 as in the halves' test) holds one point per
        // cell, where each half of a split setup fills a grid of half as many cells, which
        // the union of both overfills (checked too, so the test tells the two apart).
        for samples in [64u32, 256, 128, 9, 600, 2100] {
            let [long, short] = grid(samples);
            for kind in [SamplerKind::Jittered, SamplerKind::Poisson] {
                for dim in 0..3 {
                    let setup = SamplerSetup::whole(kind, samples, 11);
                    assert!(!setup.is_split());
                    let pts: Vec<Point2> = (0..samples)
                        .map(|pass| setup.pixel(5, pass).get_2d(dim))
                        .collect();
                    if kind == SamplerKind::Jittered {
                        assert!(
                            one_per_cell(&pts, long, short) || one_per_cell(&pts, short, long),
                            "{samples} spp dim {dim}"
                        );
                    }
                    // Every pass a point of its own; a second set starts a fresh order.
                    let mut sorted: Vec<_> =
                        pts.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect();
                    sorted.sort();
                    sorted.dedup();
                    assert_eq!(sorted.len(), samples as usize, "{kind:?} {samples}");
                }
            }
            let halves = points(SamplerKind::Jittered, samples, 11, 0);
            if samples >= 64 {
                assert!(!one_per_cell(&halves, long, short) && !one_per_cell(&halves, short, long));
            }
        }
    }

    #[test]
    fn the_halves_are_independent() {
        // The two halves follow patterns of their own: the odd passes are not the even
        // passes' pattern again (with one seed for both, they would be the same points).
        let all = points(SamplerKind::Sobol, 64, 7, 0);
        let (even, odd) = (half(&all, 0), half(&all, 1));
        assert!(even.iter().all(|p| !odd.contains(p)));
        let setup = SamplerSetup::new(SamplerKind::Jittered, 64, 7);
        assert_ne!(setup.shares[0], setup.shares[1]);
    }

    #[test]
    fn dimensions_are_shuffled_independently() {
        // With the same permutation in two dimensions, pass k would sit in the same stratum
        // in both; independent shuffles make that rare (expected 16 * 1/16 = 1 coincidence).
        let a = half(&points(SamplerKind::Jittered, 512, 5, 0), 0);
        let b = half(&points(SamplerKind::Jittered, 512, 5, 1), 0);
        let same = a
            .iter()
            .zip(&b)
            .filter(|(p, q)| {
                (p.x * 16.0) as u32 == (q.x * 16.0) as u32
                    && (p.y * 16.0) as u32 == (q.y * 16.0) as u32
            })
            .count();
        assert!(
            same < 8,
            "{same} of 256 passes share strata across dimensions"
        );
    }

    #[test]
    fn samples_depend_only_on_seed_pixel_pass_and_dimension() {
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 9);
        let a = setup.pixel(42, 5).get_2d(3);
        let _ = setup.pixel(43, 5).get_2d(3);
        assert_eq!(a, setup.pixel(42, 5).get_2d(3));
        assert_ne!(a, setup.pixel(42, 6).get_2d(3));
        assert_ne!(a, setup.pixel(42, 5).get_2d(4));
    }

    fn points_seeded(
        kind: SamplerKind,
        samples: u32,
        seed: u64,
        pixel: u64,
        dim: u32,
    ) -> Vec<Point2> {
        let setup = SamplerSetup::new(kind, samples, seed);
        (0..samples)
            .map(|pass| setup.pixel(pixel, pass).get_2d(dim))
            .collect()
    }

    proptest::proptest! {
        #[test]
        fn every_sampler_gives_n_points_in_the_unit_square(
            k in 0usize..4, samples in 1u32..80, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            let kind = SamplerKind::ALL[k].0;
            let pts = points_seeded(kind, samples, seed, pixel, dim);
            proptest::prop_assert_eq!(pts.len(), samples as usize);
            for p in pts {
                proptest::prop_assert!(p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0, "{:?}", p);
            }
        }

        #[test]
        fn poisson_points_keep_their_minimum_distance(
            samples in 2u32..64, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            let setup = SamplerSetup::new(SamplerKind::Poisson, samples, seed);
            let all = points_seeded(SamplerKind::Poisson, samples, seed, pixel, dim);
            for (h, half_setup) in setup.shares.iter().enumerate() {
                let r = half_setup.pattern.as_ref().unwrap().min_distance;
                let pts = half(&all, h);
                for (i, a) in pts.iter().enumerate() {
                    for b in &pts[i + 1..] {
                        // The toroidal shift keeps distances up to rounding of the wrap.
                        proptest::prop_assert!(poisson::torus_distance(*a, *b) >= r * (1.0 - 1e-5));
                    }
                }
            }
        }

        #[test]
        fn sobol_prefixes_are_elementary_nets(
            m in 1u32..7, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            // 2^m points of each half: every elementary interval of area 2^-m (2^a x
            // 2^(m-a) cells) holds exactly one point.
            let n = 1u32 << m;
            let all = points_seeded(SamplerKind::Sobol, 2 * n, seed, pixel, dim);
            for pts in [half(&all, 0), half(&all, 1)] {
            for a in 0..=m {
                let (cols, rows) = (1u32 << a, 1u32 << (m - a));
                let mut cells = vec![0u8; n as usize];
                for p in &pts {
                    let c = (p.y * rows as f32) as u32 * cols + (p.x * cols as f32) as u32;
                    cells[c as usize] += 1;
                }
                proptest::prop_assert!(cells.iter().all(|&c| c == 1), "{}x{}: {:?}", cols, rows, cells);
            }
            }
        }
    }

    #[test]
    fn sampler_names_round_trip() {
        for (k, n) in SamplerKind::ALL {
            assert_eq!(SamplerKind::from_name(n), Some(k));
            assert_eq!(k.name(), n);
        }
    }
}
