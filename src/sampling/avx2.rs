//! The AVX2 kernel behind [`SamplerPacket::get`]: a packet's jittered points,
//! [`PixelSampler::jittered`]'s arithmetic lane for lane, so that its points are the scalar
//! path's bit for bit. AVX2 has no 64-bit multiply: [`hash_dim`]'s 128-bit product is four
//! 32-bit ones ([`L4::mul_wide`]). A cell is a load per lane from the pass's entries of the
//! table, in the row [`table_row`] picks; its corner, which the scalar path loads from a
//! table of its own, a rounded quotient in lanes.
//!
//! [`SamplerPacket::get`]: super::SamplerPacket::get
//! [`PixelSampler::jittered`]: super::PixelSampler::jittered
//! [`hash_dim`]: super::rng::hash_dim
//! [`table_row`]: super::table_row

use super::rng::{weyl, WY_MIX};
use super::{Layout, TABLE_ROWS};
use crate::math::Point2Lanes;
use crate::simd::{lanes8, Avx2, Kernel, F8, I8, L4, LANES};

/// The points of dimensions `dims` of up to [`LANES`] pixels of one pass of a tabled set:
/// several dimensions a call, as one dimension's points are a chain of dependent steps
/// (the row, a load, the corner's quotient), which the next dimension's overlap.
pub(super) struct Jittered<'a, const N: usize> {
    /// Each lane's first row and stride of rows ([`super::table_row`]), and its sample key
    /// (lanes past the packet's end repeat the first's).
    pub rows: Rows,
    pub sample_keys: [u64; LANES],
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
/// set key.
#[derive(Clone, Copy, Debug)]
pub(super) struct Rows {
    pub first: [i32; LANES],
    pub stride: [i32; LANES],
}

impl Rows {
    /// The rows of the lanes of set keys `keys`.
    pub fn of(keys: [u64; LANES]) -> Self {
        Self {
            first: keys.map(|k| k as u32 as i32),
            stride: keys.map(|k| ((k >> 32) as u32 | 1) as i32),
        }
    }
}

impl<const N: usize> Jittered<'_, N> {
    /// The points of dimension `dim`.
    #[inline(always)]
    fn points(&self, avx: Avx2, dim: u64) -> Point2Lanes {
        // The permutation's row, in wrapping 32-bit arithmetic as `table_row`'s; the
        // grid's lie by the row's half of the table.
        let (first, stride) = (avx.i8(self.rows.first), avx.i8(self.rows.stride));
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
        // The jitter: `unit_pair`'s bits 40..64 and 8..32.
        let bits = hash_dim(avx, self.sample_keys, dim);
        let jx = I8::low_halves(bits[0].shr::<40>(), bits[1].shr::<40>());
        let jy = I8::low_halves(bits[0].shr::<8>(), bits[1].shr::<8>());
        let jy = jy & avx.splat_i32(0xff_ffff);
        let unit = avx.splat(1.0 / 16_777_216.0);
        Point2Lanes {
            x: inside(avx, col, jx.to_f32() * unit, inv_x).to_array(),
            y: inside(avx, row, jy.to_f32() * unit, inv_y).to_array(),
        }
    }
}

/// [`super::rng::hash_dim`] of each of eight keys, four lanes to a register.
#[inline(always)]
fn hash_dim(avx: Avx2, keys: [u64; LANES], index: u64) -> [L4; 2] {
    let step = avx.splat_u64(weyl(index));
    let [a, b, c, d, e, f, g, h] = keys;
    [
        hash4(avx, avx.l4([a, b, c, d]), step),
        hash4(avx, avx.l4([e, f, g, h]), step),
    ]
}

/// [`hash_dim`] of four keys, with the Weyl step `step` of its index. (A function, not a
/// closure: the compiler left a closure's intrinsics uninlined, each a call of its own.)
#[inline(always)]
fn hash4(avx: Avx2, keys: L4, step: L4) -> L4 {
    let s = keys + step;
    let (lo, hi) = s.mul_wide(s ^ avx.splat_u64(WY_MIX), avx);
    hi ^ lo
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
                    rows: Rows::of(keys[0]),
                    sample_keys: keys[1],
                    row: &row,
                    dims: [dim],
                    grid: &layouts,
                };
                let [Point2Lanes { x, y }] = avx.run(lanes);
                for l in 0..LANES {
                    let lie = lie_of_row(table_row(keys[0][l], dim));
                    let layout = &layouts[lie];
                    lies[lie] += 1;
                    let jitter = rng::unit_pair(rng::hash_dim(keys[1][l], dim as u64));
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
