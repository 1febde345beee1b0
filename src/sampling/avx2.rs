//! The AVX2 kernel behind [`SamplerPacket::get`]: a packet's jittered points,
//! [`PixelSampler::jittered`]'s arithmetic lane for lane, so that its points are the scalar
//! path's bit for bit: 32-bit integer lanes throughout, eight to a register. A cell is a
//! load per lane from the pass's entries of the table, in the row [`table_row`] picks; its
//! corner, which the scalar path loads from a table of its own, a rounded quotient in
//! lanes; the jitter [`jitter`]'s two [`mix32`] hashes.
//!
//! [`SamplerPacket::get`]: super::SamplerPacket::get
//! [`PixelSampler::jittered`]: super::PixelSampler::jittered
//! [`table_row`]: super::table_row
//! [`jitter`]: super::rng::jitter
//! [`mix32`]: super::rng::mix32

use super::rng::JITTER_STEP;
use super::{Layout, TABLE_ROWS};
use crate::math::Point2Lanes;
use crate::simd::{lanes8, Avx2, Kernel, F8, I8, LANES};

/// The points of dimensions `dims` of up to [`LANES`] pixels of one pass of a tabled set:
/// several dimensions a call, as one dimension's points are a chain of dependent steps
/// (the row, a load, the corner's quotient), which the next dimension's overlap.
pub(super) struct Jittered<'a, const N: usize> {
    /// What each lane's points are made from (lanes past the packet's end repeat the
    /// first's).
    pub keys: Keys,
    /// The pass's cells in each permutation.
    pub row: &'a [u16; TABLE_ROWS],
    pub dims: [u32; N],
    /// The share's grid, lying along x, then along y.
    pub grid: &'a [Layout; 2],
}

impl<const N: usize> Kernel for Jittered<'_, N> {
    /// Each dimension's points.
    type Output = [Point2Lanes; N];

    #[inline(always)]
    fn run(self, avx: Avx2) -> Self::Output {
        let mut points = [Point2Lanes::default(); N];
        for (p, &dim) in points.iter_mut().zip(&self.dims) {
            *p = self.points(avx, dim as u64);
        }
        points
    }
}

/// Each lane's first row and stride of rows, as [`super::table_row`] takes them from its
/// set key, and the halves of its sample key, which [`super::rng::jitter`] hashes.
#[derive(Clone, Copy, Debug)]
pub(super) struct Keys {
    first: [i32; LANES],
    stride: [i32; LANES],
    low: [i32; LANES],
    high: [i32; LANES],
}

impl Keys {
    /// The lanes of set keys `set` and sample keys `sample`.
    pub fn of(set: [u64; LANES], sample: [u64; LANES]) -> Self {
        let half = |keys: [u64; LANES], shift: u32| keys.map(|k| (k >> shift) as u32 as i32);
        Self {
            first: half(set, 0),
            stride: half(set, 32).map(|s| s | 1),
            low: half(sample, 0),
            high: half(sample, 32),
        }
    }
}

impl<const N: usize> Jittered<'_, N> {
    /// The points of dimension `dim`.
    #[inline(always)]
    fn points(&self, avx: Avx2, dim: u64) -> Point2Lanes {
        // The permutation's row, in wrapping 32-bit arithmetic as `table_row`'s; the
        // grid's lie by the row's half of the table.
        let (first, stride) = (avx.i8(self.keys.first), avx.i8(self.keys.stride));
        let rows =
            (first + stride * avx.splat_i32(dim as i32)) & avx.splat_i32(TABLE_ROWS as i32 - 1);
        let at = rows.to_array();
        let cells = lanes8(|l| self.row[at[l] as usize % TABLE_ROWS] as i32);
        let cell = avx.i8(cells).to_f32();
        let half = avx.splat_i32(TABLE_ROWS as i32 / 2);
        let across = (rows & half).eq(half);
        let [along, down] = self.grid;
        let cols = F8::select(
            across,
            avx.splat(down.cols.get() as f32),
            avx.splat(along.cols.get() as f32),
        );
        let inv_x = F8::select(across, avx.splat(down.inv[0]), avx.splat(along.inv[0]));
        let inv_y = F8::select(across, avx.splat(down.inv[1]), avx.splat(along.inv[1]));
        // The cell's row as a rounded-down float quotient, exact for a tabled grid's cells
        // (see the tests), where the scalar path's corner table holds `Divisor`'s.
        let row = ((cell + avx.splat(0.5)) * inv_x).to_i32().to_f32();
        let col = cell - row * cols;
        // The jitter: each half of the sample key, offset by the dimension, hashed; its top
        // 24 bits.
        let step = avx.splat_i32((dim as u32).wrapping_mul(JITTER_STEP) as i32);
        let (jx, jy) = (
            unit(avx, self.keys.low, step),
            unit(avx, self.keys.high, step),
        );
        Point2Lanes {
            x: inside(avx, col, jx, inv_x).to_array(),
            y: inside(avx, row, jy, inv_y).to_array(),
        }
    }
}

/// The uniform floats of [`super::rng::jitter`] for key halves `half` offset by `step`.
#[inline(always)]
fn unit(avx: Avx2, half: [i32; LANES], step: I8) -> F8 {
    let bits = mix32(avx, avx.i8(half) ^ step).shr::<8>();
    bits.to_f32() * avx.splat(1.0 / 16_777_216.0)
}

/// [`super::rng::mix32`] of each lane. (Functions, not closures, here and in [`unit`]: the
/// compiler left a closure's intrinsics uninlined, each a call of its own.)
#[inline(always)]
fn mix32(avx: Avx2, x: I8) -> I8 {
    let x = x ^ x.shr::<16>();
    let x = x * avx.splat_i32(0x7feb_352d);
    let x = x ^ x.shr::<15>();
    let x = x * avx.splat_i32(0x846c_a68b_u32 as i32);
    x ^ x.shr::<16>()
}

/// The point at jitter `j` in cell `c` of `1 / inv` along one axis, held to the largest
/// float inside the cell, as [`Layout::point`] holds it to its tabled top: `(c + 1) * inv`'s
/// `next_down`, which for a positive float is its bits less one.
#[inline(always)]
fn inside(avx: Avx2, c: F8, j: F8, inv: F8) -> F8 {
    let v = (c + j) * inv;
    let top = F8::from_bits(((c + avx.splat(1.0)) * inv).to_bits() + avx.splat_i32(-1));
    v.min(top)
}

#[cfg(test)]
mod tests {
    use super::super::{grid, lie_of_row, rng, table_row, Shuffle, TABLED_CELLS};
    use super::*;

    #[test]
    fn every_cell_of_every_tabled_grid_is_found_as_the_scalar_path_finds_it() {
        let Some(avx) = Avx2::detect() else {
            return; // no AVX2 here: the scalar path is the only one
        };
        // Every grid a tabled set can have (targets up to 2 x TABLED_CELLS), each lying
        // both ways, every cell: the float quotient must be `Divisor`'s, the top the
        // tabled one. Lanes of random keys, so both lies and many jitters are met.
        let mut grids: Vec<[u32; 2]> = (1..=2 * TABLED_CELLS).map(grid).collect();
        grids.retain(|[l, s]| l * s <= TABLED_CELLS);
        grids.dedup();
        let mut key = 0x5eed_u64;
        let mut lies = [0u32; 2];
        for [long, short] in grids {
            let layouts = [Layout::new(long, short), Layout::new(short, long)];
            for cell in 0..long * short {
                let row = [cell as u16; TABLE_ROWS];
                let mut keys = [[0u64; LANES]; 2];
                for (i, k) in keys.iter_mut().flatten().enumerate() {
                    key = rng::hash_with(key, i as u64);
                    *k = key;
                }
                // Dimensions up to past 2^31 / stride, where the rows' products wrap.
                let dim = [cell % 7, 1023 + cell, u32::MAX - cell][cell as usize % 3];
                let lanes = Jittered {
                    keys: Keys::of(keys[0], keys[1]),
                    row: &row,
                    dims: [dim],
                    grid: &layouts,
                };
                let [Point2Lanes { x, y }] = avx.run(lanes);
                for l in 0..LANES {
                    let lie = lie_of_row(table_row(keys[0][l], dim));
                    let layout = &layouts[lie];
                    lies[lie] += 1;
                    let jitter = rng::jitter(keys[1][l], dim);
                    let want = layout.point(layout.corners[cell as usize], jitter);
                    assert_eq!(
                        [x[l].to_bits(), y[l].to_bits()],
                        [want.x.to_bits(), want.y.to_bits()],
                        "{long} x {short}, cell {cell}, lane {l}"
                    );
                }
            }
        }
        assert!(lies.iter().all(|&n| n > 1000), "{lies:?}");
        // The table's rows are what the kernel is handed.
        let Shuffle::Table { by_pass } = Shuffle::new(8, 1) else {
            panic!("8 cells are tabled");
        };
        assert_eq!(
            Shuffle::pass_row(&by_pass, 3)[5] as u32,
            Shuffle::tabled(&by_pass, 3, 5)
        );
    }

    #[test]
    fn jitters_at_a_cells_top_are_held_inside_it() {
        let Some(avx) = Avx2::detect() else {
            return;
        };
        // The largest jitter, in the last cell of grids whose sums round up to the top:
        // held to the tabled top, the float below 1.
        for n in [3u32, 7, 45, 1024] {
            let layout = Layout::new(n, 1);
            let (c, inv) = (avx.splat((n - 1) as f32), avx.splat(layout.inv[0]));
            let j = avx.splat(1.0 - 1.0 / 16_777_216.0);
            let got = inside(avx, c, j, inv).to_array()[0];
            assert_eq!(got, layout.tops[0][n as usize - 1], "{n}");
            assert_eq!(got, 1.0f32.next_down(), "{n}");
        }
    }
}
