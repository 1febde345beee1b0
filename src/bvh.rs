//! The bounding volume hierarchy over all primitives: a binned surface-area-heuristic build
//! into a flat, depth-first node array, with closest-hit and any-hit (shadow) traversal.
//!
//! Nodes are 32 bytes (two per cache line); an interior node's first child follows it in
//! the array and only the second child's index is stored, which keeps the layout ready for
//! wider nodes later without changing the traversal contract.

use crate::geometry::{Hit, Primitive, RawHit, RayQuery};
use crate::math::{Aabb, Dir3, Interval, Point3, Ray};

/// Number of SAH bins per axis: 16 is within a few percent of a full sweep in tree quality.
const BINS: usize = 16;
/// Leaves never hold more than this many primitives unless they cannot be split.
const MAX_LEAF: usize = 8;
/// Cost of one node visit relative to one primitive test, for the SAH.
const TRAVERSAL_COST: f32 = 1.0;
/// Deep enough for any tree this builder makes from up to 2^32 primitives.
const STACK: usize = 64;
/// Leaf flag in [`Node::meta`].
const LEAF: u32 = 1 << 31;

/// One flat BVH node.
#[derive(Clone, Copy, Debug)]
struct Node {
    min: Point3,
    /// Interior: index of the second child. Leaf: first primitive.
    offset: u32,
    max: Point3,
    /// Interior: split axis (0, 1, 2). Leaf: `LEAF | primitive count`.
    meta: u32,
}

impl Node {
    fn leaf_count(&self) -> Option<usize> {
        (self.meta & LEAF != 0).then_some((self.meta & !LEAF) as usize)
    }
}

/// The hierarchy and the primitives it owns, reordered so that each leaf's are contiguous.
#[derive(Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    prims: Vec<Primitive>,
}

/// What the build works on: one entry per primitive.
struct BuildItem {
    bounds: Aabb,
    centroid: Point3,
    index: u32,
}

impl Bvh {
    /// Builds the hierarchy over `prims` (which may be empty).
    pub fn build(prims: Vec<Primitive>) -> Self {
        let mut items: Vec<BuildItem> = prims
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let bounds = p.bounds();
                BuildItem {
                    bounds,
                    centroid: bounds.centroid(),
                    index: i as u32,
                }
            })
            .collect();
        let mut nodes = Vec::with_capacity(2 * items.len().max(1));
        if items.is_empty() {
            nodes.push(Node {
                min: Point3::splat(f32::INFINITY),
                offset: 0,
                max: Point3::splat(f32::NEG_INFINITY),
                meta: LEAF,
            });
        } else {
            build_node(&mut nodes, &mut items, 0);
        }
        let prims = items.iter().map(|it| prims[it.index as usize]).collect();
        Self { nodes, prims }
    }

    /// Number of nodes, for statistics.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The primitives in leaf order.
    pub fn primitives(&self) -> &[Primitive] {
        &self.prims
    }

    /// The bounds of everything in the hierarchy.
    pub fn bounds(&self) -> Aabb {
        Aabb {
            min: self.nodes[0].min,
            max: self.nodes[0].max,
        }
    }

    /// The nearest hit along `ray` with `t < t_max`.
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        let q = RayQuery::new(*ray);
        let mut best: Option<(RawHit, usize)> = None;
        let mut range = Interval::new(0.0, t_max);
        self.traverse(&q, &mut range, |prim, range| {
            let raw = self.prims[prim].intersect(&q, *range)?;
            range.max = raw.t;
            best = Some((raw, prim));
            Some(false)
        });
        best.map(|(raw, i)| self.prims[i].hit(ray, raw))
    }

    /// Whether anything blocks `ray` before `t_max` (stops at the first blocker).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        let q = RayQuery::new(*ray);
        let mut range = Interval::new(0.0, t_max);
        let mut hit = false;
        self.traverse(&q, &mut range, |prim, range| {
            self.prims[prim].intersect(&q, *range)?;
            hit = true;
            Some(true)
        });
        hit
    }

    /// Visits, front to back, every leaf primitive whose node box the ray enters within
    /// `range`. `visit` returns `Some(true)` to stop, `Some(false)` after narrowing `range`
    /// on a hit, `None` on a miss.
    #[inline]
    fn traverse(
        &self,
        q: &RayQuery,
        range: &mut Interval,
        mut visit: impl FnMut(usize, &mut Interval) -> Option<bool>,
    ) {
        let inv = Dir3::ONE / q.ray.dir;
        let neg = [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0];
        let mut stack = [0u32; STACK];
        let mut top = 0usize;
        let mut index = 0usize;
        loop {
            let node = &self.nodes[index];
            if enters(node, q.ray.origin, inv, *range) {
                if let Some(count) = node.leaf_count() {
                    let first = node.offset as usize;
                    for prim in first..first + count {
                        if visit(prim, range) == Some(true) {
                            return;
                        }
                    }
                } else {
                    let (near, far) = if neg[node.meta as usize] {
                        (node.offset as usize, index + 1)
                    } else {
                        (index + 1, node.offset as usize)
                    };
                    stack[top] = far as u32;
                    top += 1;
                    index = near;
                    continue;
                }
            }
            if top == 0 {
                return;
            }
            top -= 1;
            index = stack[top] as usize;
        }
    }
}

/// Slab test. The far distance is widened by `1 + 2 gamma(3)` (pbrt's bound on the slab
/// arithmetic's rounding) so that a ray grazing a box face is never culled by rounding.
#[inline]
fn enters(node: &Node, origin: Point3, inv: Dir3, range: Interval) -> bool {
    const WIDEN: f32 = 1.0 + 2.0 * 3.0 * f32::EPSILON * 0.5 / (1.0 - 3.0 * f32::EPSILON * 0.5);
    let t0 = (node.min - origin) * inv;
    let t1 = (node.max - origin) * inv;
    let near = t0.min(t1).max_element().max(range.min);
    let far = (t0.max(t1).min_element() * WIDEN).min(range.max);
    near <= far
}

/// Builds the subtree over `items` (whose primitives start at `first` in the final order)
/// and returns its node index.
fn build_node(nodes: &mut Vec<Node>, items: &mut [BuildItem], first: usize) -> usize {
    let bounds = items.iter().fold(Aabb::EMPTY, |b, it| b.union(it.bounds));
    let index = nodes.len();
    nodes.push(Node {
        min: bounds.min,
        offset: first as u32,
        max: bounds.max,
        meta: LEAF | items.len() as u32,
    });
    if items.len() <= 1 {
        return index;
    }
    let Some((axis, mid)) = choose_split(items, bounds) else {
        return index;
    };
    let (left, right) = items.split_at_mut(mid);
    build_node(nodes, left, first);
    let second = build_node(nodes, right, first + mid);
    nodes[index].offset = second as u32;
    nodes[index].meta = axis as u32;
    index
}

/// Picks the binned-SAH split and partitions `items` around it; `None` makes a leaf.
fn choose_split(items: &mut [BuildItem], bounds: Aabb) -> Option<(usize, usize)> {
    let cbounds = items.iter().fold(Aabb::EMPTY, |b, it| b.grow(it.centroid));
    let extent = cbounds.max - cbounds.min;
    let axis = extent.max_position();
    if extent[axis] <= 0.0 {
        // All centroids coincide: no split can separate them.
        return None;
    }
    let scale = BINS as f32 / extent[axis];
    let bin_of = |c: Point3| (((c[axis] - cbounds.min[axis]) * scale) as usize).min(BINS - 1);
    let mut bins = [(Aabb::EMPTY, 0usize); BINS];
    for it in items.iter() {
        let b = &mut bins[bin_of(it.centroid)];
        *b = (b.0.union(it.bounds), b.1 + 1);
    }
    let (best_cost, best_bin) = best_bin_split(&bins);
    let leaf_cost = items.len() as f32;
    let split_cost = TRAVERSAL_COST + best_cost / bounds.area().max(f32::MIN_POSITIVE);
    if split_cost >= leaf_cost && items.len() <= MAX_LEAF {
        return None;
    }
    let mid = partition(items, |it| bin_of(it.centroid) <= best_bin);
    if mid == 0 || mid == items.len() {
        // Degenerate binning (e.g. a NaN-free but huge spread): fall back to the median.
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| a.centroid[axis].total_cmp(&b.centroid[axis]));
        return Some((axis, mid));
    }
    Some((axis, mid))
}

/// The SAH cost (area-weighted counts, unnormalised) and the last bin of the left side of
/// the best of the `BINS - 1` splits between bins.
fn best_bin_split(bins: &[(Aabb, usize); BINS]) -> (f32, usize) {
    let mut right_cost = [0.0f32; BINS];
    let (mut acc, mut count) = (Aabb::EMPTY, 0usize);
    for i in (1..BINS).rev() {
        acc = acc.union(bins[i].0);
        count += bins[i].1;
        right_cost[i] = acc.area() * count as f32;
    }
    let (mut acc, mut count) = (Aabb::EMPTY, 0usize);
    let mut best = (f32::INFINITY, 0);
    for i in 0..BINS - 1 {
        acc = acc.union(bins[i].0);
        count += bins[i].1;
        let cost = acc.area() * count as f32 + right_cost[i + 1];
        if cost < best.0 {
            best = (cost, i);
        }
    }
    best
}

/// Moves items satisfying `left` to the front; returns how many there are.
fn partition(items: &mut [BuildItem], left: impl Fn(&BuildItem) -> bool) -> usize {
    let mut mid = 0;
    for i in 0..items.len() {
        if left(&items[i]) {
            items.swap(i, mid);
            mid += 1;
        }
    }
    mid
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Shape, Sphere, Triangle};
    use crate::sampling::rng::{hash_with, unit_pair};

    fn spheres(n: usize) -> Vec<Primitive> {
        (0..n)
            .map(|i| {
                let [a, b] = unit_pair(hash_with(1, i as u64));
                let [c, r] = unit_pair(hash_with(2, i as u64));
                Primitive {
                    shape: Shape::Sphere(Sphere {
                        center: Point3::new(a, b, c) * 20.0 - 10.0,
                        radius: 0.05 + 0.5 * r,
                    }),
                    material: 0,
                }
            })
            .collect()
    }

    /// The answer a linear scan gives, to check the tree against.
    fn brute_force(prims: &[Primitive], ray: &Ray) -> Option<f32> {
        let q = RayQuery::new(*ray);
        let mut range = Interval::new(0.0, f32::INFINITY);
        for p in prims {
            if let Some(h) = p.intersect(&q, range) {
                range.max = h.t;
            }
        }
        range.max.is_finite().then_some(range.max)
    }

    #[test]
    fn closest_hit_agrees_with_brute_force() {
        let prims = spheres(500);
        let bvh = Bvh::build(prims.clone());
        assert_eq!(bvh.primitives().len(), 500);
        for i in 0..2000u64 {
            let [a, b] = unit_pair(hash_with(3, i));
            let [c, d] = unit_pair(hash_with(4, i));
            let dir = crate::sampling::warp::Cone { one_minus_cos: 2.0 }.sample((a, b).into());
            let ray = Ray::new(Point3::new(c, d, 0.5) * 30.0 - 15.0, dir);
            let got = bvh.intersect(&ray, f32::INFINITY).map(|h| h.t);
            assert_eq!(got, brute_force(&prims, &ray), "ray {i}");
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), got.is_some());
        }
    }

    #[test]
    fn empty_and_coincident_inputs_build() {
        let empty = Bvh::build(Vec::new());
        assert!(empty
            .intersect(&Ray::new(Point3::ZERO, Dir3::X), f32::INFINITY)
            .is_none());
        // 100 identical triangles: centroids coincide, so they must share one leaf.
        let t = Primitive {
            shape: Shape::Triangle(Triangle {
                v: [Point3::ZERO, Point3::X, Point3::Y],
            }),
            material: 0,
        };
        let bvh = Bvh::build(vec![t; 100]);
        assert_eq!(bvh.node_count(), 1);
        let ray = Ray::new(Point3::new(0.2, 0.2, 1.0), -Dir3::Z);
        assert!((bvh.intersect(&ray, f32::INFINITY).unwrap().t - 1.0).abs() < 1e-6);
    }

    #[test]
    fn axis_parallel_rays_hit_flat_boxes() {
        // A floor is a zero-thickness box; rays along the axes produce 0 * inf in the slab test.
        let floor = Primitive {
            shape: Shape::Triangle(Triangle {
                v: [
                    Point3::new(-1.0, 0.0, -1.0),
                    Point3::new(1.0, 0.0, -1.0),
                    Point3::new(0.0, 0.0, 1.0),
                ],
            }),
            material: 0,
        };
        let ball = spheres(1)[0];
        let bvh = Bvh::build(vec![floor, ball, floor]);
        let down = Ray::new(Point3::new(0.0, 30.0, 0.0), -Dir3::Y);
        let h = bvh
            .intersect(&down, f32::INFINITY)
            .expect("straight down onto the floor");
        assert_eq!((h.t, h.point.y), (30.0, 0.0));
    }
}
