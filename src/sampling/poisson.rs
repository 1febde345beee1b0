//! Poisson-disk patterns by dart throwing on the unit torus.
//!
//! A pattern of `n` points is made once per render and shared by every pixel and dimension;
//! each (pixel, dimension) sees it through its own toroidal shift and its own order of
//! points, so neighbouring pixels and different dimensions are decorrelated while every
//! point set keeps its minimum distance (a toroidal shift preserves distances on the torus).
//!
//! The minimum distance starts at 0.75 of the hexagonal-packing distance for `n` points,
//! `sqrt(2 / (sqrt(3) n))`, about what dart throwing can reach. When `ATTEMPTS_PER_POINT * n`
//! darts in a row miss, the distance shrinks by 10% and throwing continues with the points
//! already placed (which satisfy the smaller distance too), so generation always ends with
//! exactly `n` points; the distance reached is reported with the pattern.

use super::rng::{hash_with, unit_pair};
use crate::math::Point2;

/// Darts thrown per missing point before the distance is relaxed.
const ATTEMPTS_PER_POINT: usize = 30;
/// The largest pattern made; longer renders reuse it with fresh shifts per set of passes.
pub const MAX_POINTS: usize = 4096;

/// A Poisson-disk point set on the unit torus.
#[derive(Clone, Debug, PartialEq)]
pub struct Pattern {
    /// The points, in `[0, 1)^2`.
    pub points: Vec<Point2>,
    /// The minimum toroidal distance every pair of points keeps.
    pub min_distance: f32,
}

impl Pattern {
    /// Throws darts until `n` points (1 to [`MAX_POINTS`]) lie at least the (possibly
    /// relaxed) minimum distance apart.
    pub fn new(n: usize, seed: u64) -> Self {
        let n = n.clamp(1, MAX_POINTS);
        let mut r = 0.75 * (2.0 / (3f32.sqrt() * n as f32)).sqrt();
        let mut points: Vec<Point2> = Vec::with_capacity(n);
        let mut dart = 0u64;
        while points.len() < n {
            let mut grid = Grid::new(r, &points);
            let mut misses = 0;
            while points.len() < n && misses < ATTEMPTS_PER_POINT * n {
                let p = Point2::from(unit_pair(hash_with(seed, dart)));
                dart += 1;
                if grid.is_free(p, r, &points) {
                    grid.insert(p, points.len());
                    points.push(p);
                    misses = 0;
                } else {
                    misses += 1;
                }
            }
            if points.len() < n {
                r *= 0.9;
            }
        }
        Self {
            points,
            min_distance: r,
        }
    }
}

/// Buckets of point indices on a `side x side` torus grid with cells at least `r` wide, so a
/// point's neighbours within `r` lie in its own and the eight surrounding cells.
struct Grid {
    side: usize,
    cells: Vec<Vec<usize>>,
}

impl Grid {
    fn new(r: f32, points: &[Point2]) -> Self {
        let side = ((1.0 / r).floor() as usize).clamp(1, 1024);
        let mut g = Self {
            side,
            cells: vec![Vec::new(); side * side],
        };
        for (i, p) in points.iter().enumerate() {
            g.insert(*p, i);
        }
        g
    }

    fn cell(&self, p: Point2) -> (usize, usize) {
        let c = |v: f32| ((v * self.side as f32) as usize).min(self.side - 1);
        (c(p.x), c(p.y))
    }

    fn insert(&mut self, p: Point2, index: usize) {
        let (x, y) = self.cell(p);
        self.cells[y * self.side + x].push(index);
    }

    fn is_free(&self, p: Point2, r: f32, points: &[Point2]) -> bool {
        let (x, y) = self.cell(p);
        let s = self.side;
        // With fewer than 3 cells per side the 3x3 neighbourhood wraps onto itself.
        let offsets: &[usize] = if s < 3 { &[0, 1] } else { &[s - 1, 0, 1] };
        offsets.iter().all(|&dy| {
            offsets.iter().all(|&dx| {
                let cell = &self.cells[((y + dy) % s) * s + (x + dx) % s];
                cell.iter().all(|&i| torus_distance(p, points[i]) >= r)
            })
        })
    }
}

/// Distance on the unit torus (each axis wraps at 1).
pub fn torus_distance(a: Point2, b: Point2) -> f32 {
    let d = (a - b).abs();
    d.min(Point2::ONE - d).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_have_exactly_n_points_and_keep_their_distance() {
        for n in [1usize, 2, 7, 16, 64, 300] {
            let p = Pattern::new(n, 5);
            assert_eq!(p.points.len(), n);
            assert!(p
                .points
                .iter()
                .all(|q| q.x >= 0.0 && q.x < 1.0 && q.y >= 0.0 && q.y < 1.0));
            for (i, a) in p.points.iter().enumerate() {
                for b in &p.points[i + 1..] {
                    assert!(torus_distance(*a, *b) >= p.min_distance, "n = {n}");
                }
            }
            // Well spread: at least half the hexagonal-packing distance.
            let hex = (2.0 / (3f32.sqrt() * n as f32)).sqrt();
            assert!(
                p.min_distance > 0.5 * hex || n == 1,
                "n = {n}: {} vs {hex}",
                p.min_distance
            );
        }
    }
}
