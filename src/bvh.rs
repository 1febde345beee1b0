//! The bounding volume hierarchy over all primitives: a binned surface-area-heuristic
//! binary build, collapsed into a four-wide tree whose nodes hold their children's boxes in
//! structure-of-arrays form, so one ray is tested against four boxes with a few SSE
//! instructions. Closest-hit and any-hit (shadow) traversal.
//!
//! A wide node is 128 bytes (two cache lines, aligned); unused child slots hold inverted
//! boxes that no ray can enter.

use crate::geometry::{Hit, Primitive, RawHit, RayQuery, TriangleAttributes};
use crate::math::{Aabb, Interval, Point3, Ray};
use arrayvec::ArrayVec;
use glam::{Vec3A, Vec4};

/// Number of SAH bins per axis: 16 is within a few percent of a full sweep in tree quality.
const BINS: usize = 16;
/// Leaves never hold more than this many primitives unless they cannot be split.
const MAX_LEAF: usize = 8;
/// Cost of one node visit relative to one primitive test, for the SAH.
const TRAVERSAL_COST: f32 = 1.0;
/// The binary build stops splitting at this depth, which bounds the traversal stack.
const MAX_DEPTH: usize = 48;
/// Each wide level stacks at most 3 children.
const STACK: usize = 3 * MAX_DEPTH + 1;
/// Leaf flag in a child's `meta`.
const LEAF: u32 = 1 << 31;

/// Four children: boxes as `[min_x, min_y, min_z, max_x, max_y, max_z]`, one child per lane.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Wide {
    bounds: [Vec4; 6],
    /// Interior child: index of its wide node. Leaf child: its first primitive.
    child: [u32; 4],
    /// Interior child: 0. Leaf child: `LEAF | primitive count`. Unused slot: `LEAF | 0`.
    meta: [u32; 4],
}

/// A reference to a subtree, as stacked during traversal.
#[derive(Clone, Copy, Debug, Default)]
struct Child {
    index: u32,
    meta: u32,
}

impl Child {
    fn leaf_count(self) -> Option<usize> {
        (self.meta & LEAF != 0).then_some((self.meta & !LEAF) as usize)
    }
}

/// The hierarchy and the primitives it owns, reordered so that each leaf's are contiguous.
#[derive(Debug)]
pub struct Bvh {
    root: Child,
    nodes: Vec<Wide>,
    prims: Vec<Primitive>,
}

/// The per-ray constants of the box test, splatted across the four lanes once per ray.
struct BoxQuery {
    origin: [Vec4; 3],
    inv: [Vec4; 3],
    /// Index into [`Wide::bounds`] of the near plane per axis, chosen by direction sign;
    /// the far plane's index is 3 away.
    near: [usize; 3],
    far: [usize; 3],
}

impl BoxQuery {
    fn new(ray: &Ray) -> Self {
        // Clamping 1/0 = inf to f32::MAX keeps 0 * inf = NaN out of the slab test for rays
        // that lie in a box's face plane.
        let inv = (Vec3A::ONE / Vec3A::from(ray.dir))
            .clamp(Vec3A::splat(-f32::MAX), Vec3A::splat(f32::MAX));
        let near = [0, 1, 2].map(|a| if inv[a] >= 0.0 { a } else { a + 3 });
        Self {
            origin: [0, 1, 2].map(|a| Vec4::splat(ray.origin[a])),
            inv: [0, 1, 2].map(|a| Vec4::splat(inv[a])),
            near,
            far: near.map(|n| (n + 3) % 6),
        }
    }

    /// Entry distances of the four children and the mask of those the ray enters within
    /// `range`. Planes are picked by direction sign (not by min/max), so inverted boxes of
    /// unused slots are never entered. The far distance is widened by `1 + 2 gamma(3)`
    /// (pbrt's bound on the slab arithmetic's rounding) so grazing rays are not culled.
    #[inline(always)]
    fn test(&self, node: &Wide, range: Interval) -> (Vec4, u32) {
        const WIDEN: f32 = 1.0 + 2.0 * 3.0 * f32::EPSILON * 0.5 / (1.0 - 3.0 * f32::EPSILON * 0.5);
        // (plane - origin) * inv, not plane * inv - origin * inv: the latter cancels
        // catastrophically far from the world origin, which the error bound does not cover.
        let slab =
            |axis: usize, plane: usize| (node.bounds[plane] - self.origin[axis]) * self.inv[axis];
        let near = slab(0, self.near[0])
            .max(slab(1, self.near[1]))
            .max(slab(2, self.near[2]).max(Vec4::splat(range.min)));
        let far = (slab(0, self.far[0])
            .min(slab(1, self.far[1]))
            .min(slab(2, self.far[2]))
            * WIDEN)
            .min(Vec4::splat(range.max));
        (near, near.cmple(far).bitmask())
    }
}

/// What the build works on: one entry per primitive.
struct BuildItem {
    bounds: Aabb,
    centroid: Point3,
    index: u32,
}

/// The binary tree the SAH build makes, before it is collapsed into wide nodes.
enum BinNode {
    Leaf {
        bounds: Aabb,
        first: usize,
        count: usize,
    },
    Interior {
        bounds: Aabb,
        children: Box<[BinNode; 2]>,
    },
}

impl BinNode {
    fn bounds(&self) -> Aabb {
        match self {
            BinNode::Leaf { bounds, .. } | BinNode::Interior { bounds, .. } => *bounds,
        }
    }
}

impl Bvh {
    /// Builds the hierarchy over `prims` (which may be empty), bounding moving primitives
    /// over the whole `shutter` interval.
    pub fn build(prims: &[Primitive], shutter: [f32; 2]) -> Self {
        let mut items: Vec<BuildItem> = prims
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let bounds = p.bounds(shutter);
                BuildItem {
                    bounds,
                    centroid: bounds.centroid(),
                    index: i as u32,
                }
            })
            .collect();
        let tree = build_binary(&mut items, 0, 0);
        let mut nodes = Vec::with_capacity(items.len() / 2);
        let root = collapse(&tree, &mut nodes);
        let prims = items.iter().map(|it| prims[it.index as usize]).collect();
        Self { root, nodes, prims }
    }

    /// Number of wide nodes, for statistics.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The primitives in leaf order.
    pub fn primitives(&self) -> &[Primitive] {
        &self.prims
    }

    /// The nearest hit along `ray` with `t < t_max`; `attributes` is the scene's table of
    /// triangle uvs and normals.
    pub fn intersect(
        &self,
        ray: &Ray,
        t_max: f32,
        attributes: &[TriangleAttributes],
    ) -> Option<Hit> {
        let q = RayQuery::new(*ray);
        let mut best: Option<(RawHit, usize)> = None;
        let mut range = Interval::new(0.0, t_max);
        self.traverse::<true>(&q, &mut range, |prim, range| {
            let raw = self.prims[prim].intersect(&q, *range)?;
            range.max = raw.t;
            best = Some((raw, prim));
            Some(false)
        });
        best.map(|(raw, i)| self.prims[i].hit(ray, raw, attributes))
    }

    /// Whether anything blocks `ray` before `t_max` (stops at the first blocker).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        let q = RayQuery::new(*ray);
        let mut range = Interval::new(0.0, t_max);
        let mut hit = false;
        self.traverse::<false>(&q, &mut range, |prim, range| {
            self.prims[prim].intersect(&q, *range)?;
            hit = true;
            Some(true)
        });
        hit
    }

    /// Visits, near to far, every leaf primitive whose boxes the ray enters within `range`.
    /// `visit` returns `Some(true)` to stop, `Some(false)` after narrowing `range` on a
    /// hit, `None` on a miss.
    ///
    /// At a wide node the entered children are sorted by entry distance when `ORDERED`
    /// (closest-hit queries): the nearest is taken next, the others stacked with their
    /// distances and skipped when popped if a hit has since come closer. Any-hit queries
    /// must visit every entered node of an unoccluded ray anyway and skip the sort.
    #[inline]
    fn traverse<const ORDERED: bool>(
        &self,
        q: &RayQuery,
        range: &mut Interval,
        mut visit: impl FnMut(usize, &mut Interval) -> Option<bool>,
    ) {
        let bq = BoxQuery::new(&q.ray);
        // ArrayVec: a fixed-capacity stack that, unlike an array, is not cleared per ray.
        let mut stack: ArrayVec<(Child, f32), STACK> = ArrayVec::new();
        let mut current = self.root;
        loop {
            if let Some(count) = current.leaf_count() {
                let first = current.index as usize;
                for prim in first..first + count {
                    if visit(prim, range) == Some(true) {
                        return;
                    }
                }
            } else {
                let node = &self.nodes[current.index as usize];
                let (t, mut mask) = bq.test(node, *range);
                if mask != 0 {
                    // Push the entered children farthest first, so the nearest is on top.
                    let base = stack.len();
                    while mask != 0 {
                        let lane = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        let child = Child {
                            index: node.child[lane],
                            meta: node.meta[lane],
                        };
                        stack.push((child, t[lane]));
                        let mut i = stack.len() - 1;
                        while ORDERED && i > base && stack[i - 1].1 < stack[i].1 {
                            stack.swap(i - 1, i);
                            i -= 1;
                        }
                    }
                    current = stack.pop().expect("a child was pushed").0;
                    continue;
                }
            }
            loop {
                let Some((next, t_near)) = stack.pop() else {
                    return;
                };
                if t_near <= range.max {
                    current = next;
                    break;
                }
            }
        }
    }
}

/// The binned-SAH binary tree over `items`, whose primitives start at `first` in the final
/// order.
fn build_binary(items: &mut [BuildItem], first: usize, depth: usize) -> BinNode {
    let bounds = items.iter().fold(Aabb::EMPTY, |b, it| b.union(it.bounds));
    let split = if depth < MAX_DEPTH {
        choose_split(items, bounds)
    } else {
        None
    };
    let Some(mid) = split else {
        return BinNode::Leaf {
            bounds,
            first,
            count: items.len(),
        };
    };
    let (left, right) = items.split_at_mut(mid);
    let children = Box::new([
        build_binary(left, first, depth + 1),
        build_binary(right, first + mid, depth + 1),
    ]);
    BinNode::Interior { bounds, children }
}

/// Appends the wide nodes of `tree` to `nodes` (parents before children) and returns the
/// reference to its root. Each wide node gathers up to four descendants by repeatedly
/// opening the interior child of largest surface area, the one most likely to be entered.
fn collapse(tree: &BinNode, nodes: &mut Vec<Wide>) -> Child {
    let BinNode::Interior { children, .. } = tree else {
        let BinNode::Leaf { first, count, .. } = tree else {
            unreachable!()
        };
        return Child {
            index: *first as u32,
            meta: LEAF | *count as u32,
        };
    };
    let mut slots: Vec<&BinNode> = children.iter().collect();
    while slots.len() < 4 {
        let widest = slots
            .iter()
            .enumerate()
            .filter(|(_, n)| matches!(n, BinNode::Interior { .. }))
            .max_by(|a, b| a.1.bounds().area().total_cmp(&b.1.bounds().area()))
            .map(|(i, _)| i);
        let Some(i) = widest else { break };
        let BinNode::Interior { children, .. } = slots.swap_remove(i) else {
            unreachable!()
        };
        slots.extend(children.iter());
    }
    let index = nodes.len();
    nodes.push(Wide {
        bounds: [
            Vec4::INFINITY,
            Vec4::INFINITY,
            Vec4::INFINITY,
            Vec4::NEG_INFINITY,
            Vec4::NEG_INFINITY,
            Vec4::NEG_INFINITY,
        ],
        child: [0; 4],
        meta: [LEAF; 4],
    });
    for (lane, slot) in slots.iter().enumerate() {
        let b = slot.bounds();
        let child = collapse(slot, nodes);
        let node = &mut nodes[index];
        for axis in 0..3 {
            node.bounds[axis][lane] = b.min[axis];
            node.bounds[axis + 3][lane] = b.max[axis];
        }
        node.child[lane] = child.index;
        node.meta[lane] = child.meta;
    }
    Child {
        index: index as u32,
        meta: 0,
    }
}

/// Picks the binned-SAH split and partitions `items` around it, returning the size of the
/// first part; `None` makes a leaf.
fn choose_split(items: &mut [BuildItem], bounds: Aabb) -> Option<usize> {
    if items.len() <= 1 {
        return None;
    }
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
        return Some(mid);
    }
    Some(mid)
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
    use crate::math::Dir3;
    use crate::sampling::rng::{hash_with, unit_pair};

    fn spheres(n: usize) -> Vec<Primitive> {
        (0..n)
            .map(|i| {
                let [a, b] = unit_pair(hash_with(1, i as u64));
                let [c, r] = unit_pair(hash_with(2, i as u64));
                Primitive::new(
                    Shape::Sphere(Sphere {
                        center: Point3::new(a, b, c) * 20.0 - 10.0,
                        radius: 0.05 + 0.5 * r,
                    }),
                    0,
                )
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
        let bvh = Bvh::build(&prims, [0.0; 2]);
        assert_eq!(bvh.primitives().len(), 500);
        for i in 0..2000u64 {
            let [a, b] = unit_pair(hash_with(3, i));
            let [c, d] = unit_pair(hash_with(4, i));
            let dir = crate::sampling::warp::Cone { one_minus_cos: 2.0 }.sample((a, b).into());
            let ray = Ray::new(Point3::new(c, d, 0.5) * 30.0 - 15.0, dir);
            let got = bvh.intersect(&ray, f32::INFINITY, &[]).map(|h| h.t);
            assert_eq!(got, brute_force(&prims, &ray), "ray {i}");
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), got.is_some());
        }
    }

    #[test]
    fn empty_and_coincident_inputs_build() {
        let empty = Bvh::build(&[], [0.0; 2]);
        assert!(empty
            .intersect(&Ray::new(Point3::ZERO, Dir3::X), f32::INFINITY, &[])
            .is_none());
        // 100 identical triangles: centroids coincide, so they must share one leaf.
        let t = Primitive::new(
            Shape::Triangle(Triangle {
                v: [Point3::ZERO, Point3::X, Point3::Y],
            }),
            0,
        );
        let bvh = Bvh::build(&[t; 100], [0.0; 2]);
        assert_eq!(bvh.node_count(), 0, "a single leaf needs no wide node");
        assert_eq!(std::mem::size_of::<Wide>(), 128);
        let ray = Ray::new(Point3::new(0.2, 0.2, 1.0), -Dir3::Z);
        assert!((bvh.intersect(&ray, f32::INFINITY, &[]).unwrap().t - 1.0).abs() < 1e-6);
    }

    #[test]
    fn axis_parallel_rays_hit_flat_boxes() {
        // A floor is a zero-thickness box; rays along the axes produce 0 * inf in the slab test.
        let floor = Primitive::new(
            Shape::Triangle(Triangle {
                v: [
                    Point3::new(-1.0, 0.0, -1.0),
                    Point3::new(1.0, 0.0, -1.0),
                    Point3::new(0.0, 0.0, 1.0),
                ],
            }),
            0,
        );
        let ball = spheres(1)[0];
        let bvh = Bvh::build(&[floor, ball, floor], [0.0; 2]);
        let down = Ray::new(Point3::new(0.0, 30.0, 0.0), -Dir3::Y);
        let h = bvh
            .intersect(&down, f32::INFINITY, &[])
            .expect("straight down onto the floor");
        assert_eq!((h.t, h.point.y), (30.0, 0.0));
    }
}
