//! The bounding volume hierarchy over all primitives: a binned surface-area-heuristic
//! binary build (every axis, in parallel for large sets), collapsed into a tree of up to
//! eight children per node whose boxes are stored in structure-of-arrays form, so one ray
//! is tested against four boxes with a few SSE instructions. Closest-hit and any-hit
//! (shadow) traversal.
//!
//! A node is one or two groups of four children, 128 bytes each (two cache lines,
//! aligned): nodes low in the tree rarely have more than four children and do not pay for
//! eight. Unused child slots hold inverted boxes that no ray can enter. Leaves hold one kind
//! of primitive: static triangles, packed four to a [`Triangle4`], or static spheres, four
//! to a [`Sphere4`], each packet tested at once; or moving shapes, tested one by one. The
//! SAH counts a packet as one test, so it makes leaves of four. A hit on a packed shape is
//! resolved from the packet itself (vertices, material, attribute index), so a ray touches
//! no other primitive data.
//!
//! Camera rays are traced eight at a time where the CPU has AVX2 (`bvh::packet`), with the
//! same answers.
//!
//! Why these choices (measured on the 405k-triangle benchmark, `cargo bench --bench
//! raycast`): traversal was bound by the latency of one node load after another, so what
//! paid was fewer levels (eight-wide nodes, leaves of four triangles) and fewer bytes per
//! ray. Counted beside Embree since (`benches/compare/instructions.py`), a triangle ray
//! runs 1.5 to 1.7 times Embree's instructions to find its hit ([`Bvh::nearest`]), the
//! largest parts in the two groups' box tests, the triangle tests, and picking and stacking
//! a node's children. The walk waits on each level's node load more than it executes:
//! leaves of at most four primitives instead of eight cut a tenth of the instructions and
//! no time.

use crate::geometry::{
    sphere_hit, triangle_hit, Hit, Primitive, RawHit, RayQuery, Shape, Shear, Sphere, Sphere4,
    Triangle, Triangle4, TriangleAttributes,
};
use crate::math::{Aabb, Interval, Point3, Ray};
use crate::scene::MaterialId;
use arrayvec::ArrayVec;
use glam::{Vec3A, Vec4};
use std::ops::Range;

mod packet;
pub use packet::PACKET;

/// Number of SAH bins per axis: 16 is within a few percent of a full sweep in tree quality.
const BINS: usize = 16;
/// Sets at least this large build their two halves in parallel: below it the split into
/// tasks costs more than it saves.
const PARALLEL_BUILD: usize = 4096;
/// Leaves never hold more than this many primitives unless they cannot be split.
const MAX_LEAF: usize = 8;
/// Cost of one node visit relative to one primitive (or packet) test, for the SAH.
const TRAVERSAL_COST: f32 = 1.0;
/// The binary build stops splitting at this depth, which bounds the traversal stack.
const MAX_DEPTH: usize = 48;
/// Most children of a node: two [`Wide`] groups of four, each tested with one set of SSE
/// instructions. Eight-wide nodes make the tree a third shallower than four-wide ones, and
/// traversal is bound by the latency of each level's node load.
const WIDTH: usize = 8;
/// Each wide level stacks at most `WIDTH - 1` children; separating a mixed leaf adds one
/// level.
const STACK: usize = (WIDTH - 1) * (MAX_DEPTH + 2);
/// Leaf flag in a child's `meta`.
const LEAF: u32 = 1 << 31;
/// With [`LEAF`]: the leaf's count is of [`Packet`]s, not of primitives.
const PACKETS: u32 = 1 << 30;
/// With [`LEAF`]: the leaf's count is of [`SpherePacket`]s. Counts stay below it: 2^28
/// packets of any kind would be over 20 GiB, far past what a scene may load.
const SPHERES: u32 = 1 << 28;
/// Interior child `meta`: the node has more than four children, in two consecutive
/// [`Wide`] groups. Nodes low in the tree mostly have four or fewer, and take one group.
const PAIR: u32 = 1 << 29;

/// Four children of a node (its lanes 0-3, or 4-7 in the second group): boxes as
/// `[min_x, min_y, min_z, max_x, max_y, max_z]`, one child per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
struct Wide {
    bounds: [[f32; 4]; 6],
    /// Interior child: index of its node's first group. Leaf child: its first packet or
    /// primitive.
    child: [u32; 4],
    /// Interior child: 0 or [`PAIR`]. Leaf child: `LEAF | count`, with `PACKETS` for a
    /// triangle leaf. Unused slot: `LEAF | 0`.
    meta: [u32; 4],
}

impl Wide {
    /// A group of unused slots: inverted boxes, which no ray enters.
    const EMPTY: Self = Self {
        bounds: [
            [f32::INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::NEG_INFINITY; 4],
            [f32::NEG_INFINITY; 4],
        ],
        child: [0; 4],
        meta: [LEAF; 4],
    };

    /// The child in `slot`, taken modulo 4 (so a pair's lane 0 to 7 names its slot in its group).
    #[inline(always)]
    fn child_at(&self, slot: usize) -> Child {
        Child {
            index: self.child[slot & 3],
            meta: self.meta[slot & 3],
        }
    }
}

/// Up to four static triangles of one leaf with their materials and attribute indices, so
/// that a hit is resolved from the packet already in cache.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
struct Packet {
    tris: Triangle4,
    material: [MaterialId; 4],
    attributes: [u32; 4],
    /// How many of the four lanes hold a triangle of their own (the rest repeat the
    /// first's), so that a packet of rays tests no padding. (In the alignment's padding:
    /// the packet takes no more memory.)
    len: u32,
}

impl Packet {
    /// Packs one to four static triangles (padded by repeating the first).
    fn new(prims: &[&Primitive]) -> Self {
        let tris: ArrayVec<Triangle, 4> = prims
            .iter()
            .filter_map(|p| p.static_triangle().copied())
            .collect();
        Self {
            tris: Triangle4::new(&tris),
            material: lanes(prims, |p| p.material),
            attributes: lanes(prims, |p| p.attributes),
            len: tris.len() as u32,
        }
    }
}

/// `field` of each of a packet's one to four primitives, padding lanes repeating the first's.
fn lanes(prims: &[&Primitive], field: impl Fn(&Primitive) -> u32) -> [u32; 4] {
    [0, 1, 2, 3].map(|l| field(prims.get(l).unwrap_or(&prims[0])))
}

/// Up to four static spheres of one leaf with their materials.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SpherePacket {
    spheres: Sphere4,
    material: [MaterialId; 4],
}

impl SpherePacket {
    /// Packs one to four static spheres (padding lanes keep the first's material).
    fn new(prims: &[&Primitive]) -> Self {
        let spheres: ArrayVec<Sphere, 4> = prims
            .iter()
            .filter_map(|p| match p.shape {
                Shape::Sphere(s) => Some(s),
                _ => None,
            })
            .collect();
        Self {
            spheres: Sphere4::new(&spheres),
            material: lanes(prims, |p| p.material),
        }
    }
}

/// A ray's nearest hit as the walk finds it: its ray parameter and barycentrics, and on
/// which primitive. The surface there (point, normals, uv, material) is left until
/// [`Intersection::hit`] asks for it. This is the answer Embree's `rtcIntersect1` gives;
/// [`Bvh::intersect`] asks for both.
#[derive(Clone, Copy, Debug)]
pub struct Intersection<'a> {
    raw: RawHit,
    on: Nearest<'a>,
}

impl Intersection<'_> {
    /// The hit's ray parameter.
    pub fn t(&self) -> f32 {
        self.raw.t
    }

    /// The shading record of the hit of `ray`, the ray that was traced; `attributes` is the
    /// scene's table of triangle uvs and normals.
    #[inline]
    pub fn hit(&self, ray: &Ray, attributes: &[TriangleAttributes]) -> Hit {
        self.on.hit(ray, self.raw, attributes)
    }
}

/// The nearest hit's primitive so far; a packed shape is unpacked only once traversal has
/// found the nearest.
#[derive(Clone, Copy, Debug)]
enum Nearest<'a> {
    Packed(&'a Packet, usize),
    Sphere(&'a SpherePacket, usize),
    Prim(&'a Primitive),
}

impl Nearest<'_> {
    /// The shading record of `ray`'s hit `raw` on this primitive, resolved from the packet
    /// itself where the shape is packed; `attributes` is the scene's table.
    #[inline]
    fn hit(&self, ray: &Ray, raw: RawHit, attributes: &[TriangleAttributes]) -> Hit {
        match *self {
            Nearest::Packed(p, lane) => {
                let attr = attributes.get(p.attributes[lane] as usize);
                triangle_hit(&p.tris.lane(lane), ray, raw, attr, p.material[lane])
            }
            Nearest::Sphere(p, lane) => {
                sphere_hit(&p.spheres.lane(lane), ray, raw.t, p.material[lane])
            }
            Nearest::Prim(p) => p.hit(ray, raw, attributes),
        }
    }
}

/// A reference to a subtree, as stacked during traversal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Child {
    index: u32,
    meta: u32,
}

/// What a leaf holds: a range of [`Bvh::packets`], [`Bvh::spheres`] or [`Bvh::prims`].
enum Leaf {
    Packets(Range<usize>),
    Spheres(Range<usize>),
    Prims(Range<usize>),
}

impl Child {
    fn leaf(self) -> Option<Leaf> {
        if self.meta & LEAF == 0 {
            return None;
        }
        let first = self.index as usize;
        let range = first..first + (self.meta & !(LEAF | PACKETS | SPHERES)) as usize;
        Some(if self.meta & PACKETS != 0 {
            Leaf::Packets(range)
        } else if self.meta & SPHERES != 0 {
            Leaf::Spheres(range)
        } else {
            Leaf::Prims(range)
        })
    }
}

/// The hierarchy and the primitives it owns, reordered so that each leaf's are contiguous.
#[derive(Debug, PartialEq)]
pub struct Bvh {
    root: Child,
    /// The wide nodes, a node's groups consecutive, and one [`Wide::EMPTY`] at the end so
    /// that any node's first group and the one after it are a pair that can be read without
    /// a bounds check per child.
    nodes: Vec<Wide>,
    /// The static triangles, packed, in leaf order.
    packets: Vec<Packet>,
    /// The static spheres, packed, in leaf order.
    spheres: Vec<SpherePacket>,
    /// The other primitives (moving shapes), in leaf order.
    prims: Vec<Primitive>,
}

/// The per-ray constants of the box test, splatted across the four lanes once per ray.
struct BoxQuery {
    origin: [Vec4; 3],
    inv: [Vec4; 3],
    /// `inv` widened by `1 + 2 gamma(4)`, for the far planes: pbrt bounds the slab
    /// arithmetic's rounding by `1 + 2 gamma(3)`, and one more rounding step is folded in
    /// here so that the widening costs the traversal nothing. Grazing rays are not culled.
    inv_far: [Vec4; 3],
    /// Per axis, where in [`Wide::bounds`], flattened, the near plane starts (chosen by
    /// direction sign); `far` likewise for the far plane. An index of `f32`s, which x86's
    /// addressing scales for free: an index of 16-byte planes took two more instructions a
    /// plane to scale.
    near: [usize; 3],
    far: [usize; 3],
}

/// What the far planes' distances are multiplied by, beyond the reciprocal direction, so
/// that rounding never makes a ray miss a box it touches.
const WIDEN: f32 = 1.0 + 2.0 * 4.0 * f32::EPSILON * 0.5 / (1.0 - 4.0 * f32::EPSILON * 0.5);

impl BoxQuery {
    fn new(ray: &Ray) -> Self {
        // Clamping 1/0 = inf to f32::MAX keeps 0 * inf = NaN out of the slab test for rays
        // that lie in a box's face plane.
        let finite = |v: Vec3A| v.clamp(Vec3A::splat(-f32::MAX), Vec3A::splat(f32::MAX));
        let inv = Vec3A::ONE / Vec3A::new(ray.dir.x, ray.dir.y, ray.dir.z);
        let inv_far = finite(inv * WIDEN);
        let inv = finite(inv);
        let planes = |a: usize| {
            let (min, max) = (4 * a, 4 * (a + 3));
            if inv[a] >= 0.0 {
                (min, max)
            } else {
                (max, min)
            }
        };
        let (p0, p1, p2) = (planes(0), planes(1), planes(2));
        let o = ray.origin;
        Self {
            origin: [Vec4::splat(o.x), Vec4::splat(o.y), Vec4::splat(o.z)],
            inv: [Vec4::splat(inv.x), Vec4::splat(inv.y), Vec4::splat(inv.z)],
            inv_far: [
                Vec4::splat(inv_far.x),
                Vec4::splat(inv_far.y),
                Vec4::splat(inv_far.z),
            ],
            near: [p0.0, p1.0, p2.0],
            far: [p0.1, p1.1, p2.1],
        }
    }

    /// Entry distances of a node's children, lane by lane, and the mask of those the ray
    /// enters within `range`: of the first group's, and of the second's if `two`.
    #[inline(always)]
    fn test(&self, groups: &[Wide; 2], two: bool, range: Interval) -> ([f32; 8], u32) {
        let (t0, m0) = self.test4(&groups[0].bounds, range);
        if !two {
            return (bytemuck::cast([t0, Vec4::ZERO]), m0);
        }
        let (t1, m1) = self.test4(&groups[1].bounds, range);
        (bytemuck::cast([t0, t1]), m0 | m1 << 4)
    }

    /// [`BoxQuery::test`] for one group of four boxes. Planes are picked by direction sign
    /// (not by min/max), so inverted boxes of unused slots are never entered.
    #[inline(always)]
    fn test4(&self, bounds: &[[f32; 4]; 6], range: Interval) -> (Vec4, u32) {
        let planes = bounds.as_flattened();
        // (plane - origin) * inv, not plane * inv - origin * inv: the latter cancels
        // catastrophically far from the world origin, which the error bound does not cover.
        let slab = |axis: usize, at: usize, inv: &[Vec4; 3]| {
            (Vec4::from_slice(&planes[at..at + 4]) - self.origin[axis]) * inv[axis]
        };
        let near = slab(0, self.near[0], &self.inv)
            .max(slab(1, self.near[1], &self.inv))
            .max(slab(2, self.near[2], &self.inv).max(Vec4::splat(range.min)));
        let far = slab(0, self.far[0], &self.inv_far)
            .min(slab(1, self.far[1], &self.inv_far))
            .min(slab(2, self.far[2], &self.inv_far).min(Vec4::splat(range.max)));
        (near, near.cmple(far).bitmask())
    }
}

/// What the build works on: one entry per primitive.
struct BuildItem {
    bounds: Aabb,
    centroid: Point3,
    index: u32,
    kind: Kind,
}

/// The kinds of primitive a leaf holds only one of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// Static triangles, packed four to a [`Packet`].
    Triangle = 0,
    /// Static spheres, packed four to a [`SpherePacket`].
    Sphere = 1,
    /// Moving shapes, tested one by one.
    Other = 2,
}

impl Kind {
    fn of(p: &Primitive) -> Self {
        match p.shape {
            Shape::Triangle(_) => Kind::Triangle,
            Shape::Sphere(_) => Kind::Sphere,
            Shape::MovingSphere(..) | Shape::MovingTriangle(..) => Kind::Other,
        }
    }
}

/// How many primitives of each [`Kind`] a set holds, for the SAH's leaf cost.
#[derive(Clone, Copy, Debug, Default)]
struct Counts([usize; 3]);

impl Counts {
    fn of(items: &[BuildItem]) -> Self {
        items.iter().fold(Self::default(), |c, it| c.add(it))
    }

    fn add(mut self, it: &BuildItem) -> Self {
        self.0[it.kind as usize] += 1;
        self
    }

    fn union(self, o: Self) -> Self {
        Self(std::array::from_fn(|k| self.0[k] + o.0[k]))
    }

    /// Intersection tests a leaf of these takes: one per packet of four, one per other
    /// primitive.
    fn tests(self) -> f32 {
        let [tris, spheres, others] = self.0;
        (tris.div_ceil(4) + spheres.div_ceil(4) + others) as f32
    }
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

/// The first half of a build: the binary SAH tree over the primitives, and the exact sizes
/// of the arrays that [`Plan::finish`] fills, so that a caller can check them against a
/// memory limit before they are allocated. The tree's shape decides them (a leaf of one
/// triangle takes a whole packet), so no bound from the primitive count alone is tight.
pub struct Plan {
    items: Vec<BuildItem>,
    tree: BinNode,
    sizes: Sizes,
}

/// How many of each the finished hierarchy holds, and how many pairs of children the
/// binary tree allocated.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sizes {
    groups: usize,
    packets: usize,
    spheres: usize,
    prims: usize,
    pairs: usize,
}

impl Sizes {
    /// Adds what `node` collapses into, as [`Bvh::collapse`] collapses it.
    fn count(&mut self, node: &BinNode, items: &[BuildItem]) {
        match node {
            BinNode::Leaf { first, count, .. } => match items.get(*first).map(|it| it.kind) {
                Some(Kind::Triangle) => self.packets += count.div_ceil(4),
                Some(Kind::Sphere) => self.spheres += count.div_ceil(4),
                Some(Kind::Other) | None => self.prims += count,
            },
            BinNode::Interior { children, .. } => {
                self.pairs += 1;
                self.count(&children[0], items);
                self.count(&children[1], items);
            }
        }
    }

    /// Adds the wide groups that `node` collapses into, as [`Bvh::collapse`] makes them.
    fn count_groups(&mut self, node: &BinNode) {
        if let BinNode::Interior { children, .. } = node {
            let slots = slots(children);
            self.groups += slots.len().div_ceil(4);
            for slot in slots {
                self.count_groups(slot);
            }
        }
    }

    fn bytes(self) -> u64 {
        use std::mem::size_of;
        (self.groups * size_of::<Wide>()
            + self.packets * size_of::<Packet>()
            + self.spheres * size_of::<SpherePacket>()
            + self.prims * size_of::<Primitive>()) as u64
    }
}

impl Plan {
    /// Heap bytes of the hierarchy [`Plan::finish`] makes: exactly what it allocates.
    pub fn finished_bytes(&self) -> u64 {
        self.sizes.bytes()
    }

    /// Heap bytes the plan itself holds: its build items and its tree's pairs of nodes
    /// (each with the allocator's 16 bytes), at most [`Bvh::plan_bytes_bound`].
    pub fn bytes(&self) -> u64 {
        use std::mem::size_of;
        let pair = 2 * size_of::<BinNode>() + 16;
        (self.items.capacity() * size_of::<BuildItem>() + self.sizes.pairs * pair) as u64
    }

    /// The hierarchy over `prims`, the primitives this plan was made from.
    pub fn finish(self, prims: &[Primitive]) -> Bvh {
        let mut bvh = Bvh {
            root: Child::default(),
            nodes: Vec::with_capacity(self.sizes.groups),
            packets: Vec::with_capacity(self.sizes.packets),
            spheres: Vec::with_capacity(self.sizes.spheres),
            prims: Vec::with_capacity(self.sizes.prims),
        };
        bvh.root = bvh.collapse(&self.tree, &self.items, prims);
        bvh.nodes.push(Wide::EMPTY);
        bvh
    }
}

/// A node's children after collapsing: its two, then the one with the largest surface area
/// among them opened into its own two, and so on up to [`WIDTH`] or until only leaves are
/// left. Large boxes are opened first because rays enter them most.
fn slots(children: &[BinNode; 2]) -> ArrayVec<&BinNode, WIDTH> {
    let mut slots: ArrayVec<&BinNode, WIDTH> = children.iter().collect();
    while !slots.is_full() {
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
    slots
}

impl Bvh {
    /// Builds the hierarchy over `prims` (which may be empty), bounding moving primitives
    /// over the whole `shutter` interval.
    pub fn build(prims: &[Primitive], shutter: [f32; 2]) -> Self {
        Self::plan(prims, shutter).finish(prims)
    }

    /// The first half of [`Bvh::build`]: the binary tree, and what the rest will allocate.
    pub fn plan(prims: &[Primitive], shutter: [f32; 2]) -> Plan {
        let mut items: Vec<BuildItem> = prims
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let bounds = p.bounds(shutter);
                BuildItem {
                    bounds,
                    centroid: bounds.centroid(),
                    index: i as u32,
                    kind: Kind::of(p),
                }
            })
            .collect();
        let tree = build_binary(&mut items, 0, 0);
        let mut sizes = Sizes::default();
        sizes.count(&tree, &items);
        sizes.count_groups(&tree);
        // The empty group at the end, so that every node can be read as a pair of groups.
        sizes.groups += 1;
        Plan { items, tree, sizes }
    }

    /// An upper bound of the memory a [`Plan`] of `primitives` holds, before it is made:
    /// one build item per primitive and a binary tree of at most `n - 1` pairs of nodes
    /// (leaves of one primitive). The finished hierarchy comes on top, as
    /// [`Plan::finished_bytes`] says once the plan is made.
    pub fn plan_bytes_bound(primitives: usize) -> u64 {
        use std::mem::size_of;
        let per = size_of::<BuildItem>() + 2 * size_of::<BinNode>() + 16;
        (primitives * per) as u64
    }

    /// Heap bytes of the finished hierarchy.
    pub fn heap_bytes(&self) -> u64 {
        use std::mem::size_of;
        (self.nodes.capacity() * size_of::<Wide>()
            + self.packets.capacity() * size_of::<Packet>()
            + self.spheres.capacity() * size_of::<SpherePacket>()
            + self.prims.capacity() * size_of::<Primitive>()) as u64
    }

    /// Number of four-child node groups, for statistics (not the empty one at the end).
    pub fn node_count(&self) -> usize {
        self.nodes.len() - 1
    }

    /// The shading record of the nearest hit along `ray` with `t < t_max`; `attributes` is
    /// the scene's table of triangle uvs and normals.
    pub fn intersect(
        &self,
        ray: &Ray,
        t_max: f32,
        attributes: &[TriangleAttributes],
    ) -> Option<Hit> {
        self.nearest(ray, t_max)
            .map(|found| found.hit(ray, attributes))
    }

    /// The nearest hit along `ray` with `t < t_max`, its surface not yet worked out.
    pub fn nearest(&self, ray: &Ray, t_max: f32) -> Option<Intersection<'_>> {
        let shear = Shear::new(ray);
        let mut best: Option<Intersection> = None;
        let mut range = Interval::new(0.0, t_max);
        self.traverse::<true>(ray, &mut range, |leaf, range| {
            match leaf {
                Leaf::Packets(packets) => {
                    for p in &self.packets[packets] {
                        if let Some((lane, t, bary)) = p.tris.intersect(&shear, *range) {
                            range.max = t;
                            let raw = RawHit { t, bary };
                            best = Some(Intersection {
                                raw,
                                on: Nearest::Packed(p, lane),
                            });
                        }
                    }
                }
                Leaf::Spheres(spheres) => {
                    for p in &self.spheres[spheres] {
                        if let Some((lane, t)) = p.spheres.intersect(ray, *range) {
                            range.max = t;
                            let raw = RawHit { t, bary: [0.0; 3] };
                            best = Some(Intersection {
                                raw,
                                on: Nearest::Sphere(p, lane),
                            });
                        }
                    }
                }
                Leaf::Prims(prims) => {
                    let q = RayQuery { ray: *ray, shear };
                    for p in &self.prims[prims] {
                        if let Some(raw) = p.intersect(&q, *range) {
                            range.max = raw.t;
                            best = Some(Intersection {
                                raw,
                                on: Nearest::Prim(p),
                            });
                        }
                    }
                }
            }
            false
        });
        best
    }

    /// Whether anything blocks `ray` before `t_max` (stops at the first blocker).
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        let q = RayQuery::new(*ray);
        let mut range = Interval::new(0.0, t_max);
        let mut hit = false;
        self.traverse::<false>(ray, &mut range, |leaf, range| {
            hit = match leaf {
                Leaf::Packets(packets) => self.packets[packets]
                    .iter()
                    .any(|p| p.tris.occludes(&q.shear, *range)),
                Leaf::Spheres(spheres) => self.spheres[spheres]
                    .iter()
                    .any(|p| p.spheres.occludes(ray, *range)),
                Leaf::Prims(prims) => self.prims[prims]
                    .iter()
                    .any(|p| p.intersect(&q, *range).is_some()),
            };
            hit
        });
        hit
    }

    /// Prefetches a stacked interior child's first node group, so that its load overlaps
    /// the nearer children's subtrees. On the 448k-triangle scene's rays, one at a time:
    /// diffuse and random rays 3 to 7% faster, camera and shadow rays 1%. Prefetching the
    /// leaves' packets too added nothing.
    #[inline(always)]
    fn prefetch(&self, c: Child) {
        if c.meta & LEAF == 0 {
            // No bounds check: an interior child's index is in range by construction, and
            // a prefetch of any address is harmless.
            crate::simd::prefetch(self.nodes.as_ptr().wrapping_add(c.index as usize));
        }
    }

    /// Visits, near to far, every leaf whose boxes the ray enters within `range`. `visit`
    /// narrows `range` on a hit and returns `true` to stop.
    ///
    /// At a wide node the entered children are sorted by entry distance when `ORDERED`
    /// (closest-hit queries): the nearest is taken next, the others stacked with their
    /// distances and skipped when popped if a hit has since come closer. Any-hit queries
    /// must visit every entered node of an unoccluded ray anyway and skip the sort.
    #[inline]
    fn traverse<const ORDERED: bool>(
        &self,
        ray: &Ray,
        range: &mut Interval,
        mut visit: impl FnMut(Leaf, &mut Interval) -> bool,
    ) {
        let bq = BoxQuery::new(ray);
        // ArrayVec: a fixed-capacity stack that, unlike an array, is not cleared per ray.
        let mut stack: ArrayVec<(Child, f32), STACK> = ArrayVec::new();
        let mut current = self.root;
        loop {
            if let Some(leaf) = current.leaf() {
                if visit(leaf, range) {
                    return;
                }
            } else {
                let first_group = current.index as usize;
                let node: &[Wide; 2] = self.nodes[first_group..first_group + 2]
                    .try_into()
                    .expect("a slice of two");
                let (t, mut mask) = bq.test(node, current.meta & PAIR != 0, *range);
                if mask != 0 {
                    // `& 1` and `& 7` keep the lane provably in range, so the compiler checks
                    // no bounds per child.
                    let child = |lane: usize| node[(lane >> 2) & 1].child_at(lane);
                    // Any-hit queries never narrow `range`, so they need no entry distances.
                    let entry = |lane: usize| match ORDERED {
                        true => t[lane & 7],
                        false => 0.0,
                    };
                    let first = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    if mask == 0 {
                        // One child entered (the common case low in the tree): no stack.
                        current = child(first);
                        continue;
                    }
                    let second = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    // The nearer of the first two; on a tie the later lane, as an insertion
                    // sort would have it. A select, not a branch: which is nearer is a coin
                    // toss. Of the nodes where a ray enters more than one child, most have
                    // it enter two, and those need no sort at all.
                    let (near, far) = match ORDERED && entry(first) < entry(second) {
                        true => (first, second),
                        false => (second, first),
                    };
                    if mask == 0 {
                        self.prefetch(child(far));
                        stack.push((child(far), entry(far)));
                        current = child(near);
                        continue;
                    }
                    // Push the entered children farthest first, so the nearest is on top.
                    for lane in [far, near] {
                        self.prefetch(child(lane));
                    }
                    let base = stack.len();
                    stack.push((child(far), entry(far)));
                    stack.push((child(near), entry(near)));
                    while mask != 0 {
                        let lane = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        self.prefetch(child(lane));
                        stack.push((child(lane), entry(lane)));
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
/// order. A leaf mixing kinds of primitive is split by kind, so that every leaf holds one.
fn build_binary(items: &mut [BuildItem], first: usize, depth: usize) -> BinNode {
    // Both boxes in one sweep: the node's, and its centroids', which the bins divide.
    let (bounds, centroids) = items.iter().fold((Aabb::EMPTY, Aabb::EMPTY), |(b, c), it| {
        (b.union(it.bounds), c.grow(it.centroid))
    });
    let split = if depth < MAX_DEPTH {
        choose_split(items, bounds, centroids)
    } else {
        None
    };
    let mid = match split {
        Some(mid) => mid,
        None => {
            let kind = items.first().map(|it| it.kind);
            let same = partition(items, |it| Some(it.kind) == kind);
            if same == items.len() {
                return BinNode::Leaf {
                    bounds,
                    first,
                    count: items.len(),
                };
            }
            same
        }
    };
    let parallel = items.len() >= PARALLEL_BUILD;
    let (left, right) = items.split_at_mut(mid);
    let mut build_left = || build_binary(left, first, depth + 1);
    let mut build_right = || build_binary(right, first + mid, depth + 1);
    // Subtrees are independent, so large ones build on two threads; the tree is the same
    // whatever the thread count.
    let (l, r) = if parallel {
        rayon::join(build_left, build_right)
    } else {
        (build_left(), build_right())
    };
    BinNode::Interior {
        bounds,
        children: Box::new([l, r]),
    }
}

impl Bvh {
    /// Appends the wide nodes of `tree` (parents before children) and the packets of its
    /// triangle leaves, and returns the reference to its root. Each wide node gathers up to
    /// eight descendants by repeatedly opening the interior child of largest surface area,
    /// the one most likely to be entered.
    fn collapse(&mut self, tree: &BinNode, items: &[BuildItem], prims: &[Primitive]) -> Child {
        let BinNode::Interior { children, .. } = tree else {
            let BinNode::Leaf { first, count, .. } = *tree else {
                unreachable!()
            };
            return self.leaf(&items[first..first + count], prims);
        };
        let slots = slots(children);
        let index = self.nodes.len();
        let groups = slots.len().div_ceil(4);
        self.nodes.extend(std::iter::repeat_n(Wide::EMPTY, groups));
        for (lane, slot) in slots.iter().enumerate() {
            let b = slot.bounds();
            let child = self.collapse(slot, items, prims);
            let group = &mut self.nodes[index + lane / 4];
            let l = lane % 4;
            for axis in 0..3 {
                group.bounds[axis][l] = b.min[axis];
                group.bounds[axis + 3][l] = b.max[axis];
            }
            group.child[l] = child.index;
            group.meta[l] = child.meta;
        }
        Child {
            index: index as u32,
            meta: if groups == 2 { PAIR } else { 0 },
        }
    }

    /// The reference to a new leaf over the primitives of `items` (all of one [`Kind`]),
    /// packing static triangles and spheres four to a packet.
    fn leaf(&mut self, items: &[BuildItem], prims: &[Primitive]) -> Child {
        let prim = |it: &BuildItem| &prims[it.index as usize];
        let fours = || {
            items
                .chunks(4)
                .map(move |c| c.iter().map(prim).collect::<ArrayVec<&Primitive, 4>>())
        };
        let (first, flag, count) = match items.first().map(|it| it.kind) {
            Some(Kind::Triangle) => {
                let first = self.packets.len();
                self.packets.extend(fours().map(|c| Packet::new(&c)));
                (first, PACKETS, self.packets.len() - first)
            }
            Some(Kind::Sphere) => {
                let first = self.spheres.len();
                self.spheres.extend(fours().map(|c| SpherePacket::new(&c)));
                (first, SPHERES, self.spheres.len() - first)
            }
            Some(Kind::Other) | None => {
                self.prims.extend(items.iter().map(prim));
                (self.prims.len() - items.len(), 0, items.len())
            }
        };
        Child {
            index: first as u32,
            meta: LEAF | flag | count as u32,
        }
    }
}

/// Picks the binned-SAH split of `items` (in `bounds`, with centroids in `centroids`) and
/// partitions them around it, returning the size of the first part; `None` makes a leaf.
fn choose_split(items: &mut [BuildItem], bounds: Aabb, centroids: Aabb) -> Option<usize> {
    if items.len() <= 1 {
        return None;
    }
    let extent = centroids.max - centroids.min;
    let scale = Point3::splat(BINS as f32) / extent;
    let bin_of = |axis: usize, c: Point3| {
        (((c[axis] - centroids.min[axis]) * scale[axis]) as usize).min(BINS - 1)
    };
    // All three axes binned in one sweep over the items, which is where a build spends its
    // time (an axis without spread bins everything into bin 0, NaN cast to 0, unused).
    let mut bins = [[(Aabb::EMPTY, Counts::default()); BINS]; 3];
    for it in items.iter() {
        for (axis, bins) in bins.iter_mut().enumerate() {
            let b = &mut bins[bin_of(axis, it.centroid)];
            *b = (b.0.union(it.bounds), b.1.add(it));
        }
    }
    // The cheapest split along any axis with spread.
    let Some((best_cost, axis, best_bin)) = (0..3)
        .filter(|&axis| extent[axis] > 0.0)
        .map(|axis| {
            let (cost, bin) = best_bin_split(&bins[axis]);
            (cost, axis, bin)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
    else {
        // All centroids coincide: no split can separate them.
        return None;
    };
    let leaf_cost = Counts::of(items).tests();
    let split_cost = TRAVERSAL_COST + best_cost / bounds.area().max(f32::MIN_POSITIVE);
    if split_cost >= leaf_cost && items.len() <= MAX_LEAF {
        return None;
    }
    let mid = partition(items, |it| bin_of(axis, it.centroid) <= best_bin);
    if mid == 0 || mid == items.len() {
        // Degenerate binning (e.g. a NaN-free but huge spread): fall back to the median.
        let mid = items.len() / 2;
        items.select_nth_unstable_by(mid, |a, b| a.centroid[axis].total_cmp(&b.centroid[axis]));
        return Some(mid);
    }
    Some(mid)
}

/// The SAH cost (area-weighted test counts, unnormalised) and the last bin of the left side
/// of the best of the `BINS - 1` splits between bins.
fn best_bin_split(bins: &[(Aabb, Counts); BINS]) -> (f32, usize) {
    let mut right_cost = [0.0f32; BINS];
    let (mut acc, mut count) = (Aabb::EMPTY, Counts::default());
    for i in (1..BINS).rev() {
        acc = acc.union(bins[i].0);
        count = count.union(bins[i].1);
        right_cost[i] = acc.area() * count.tests();
    }
    let (mut acc, mut count) = (Aabb::EMPTY, Counts::default());
    let mut best = (f32::INFINITY, 0);
    for i in 0..BINS - 1 {
        acc = acc.union(bins[i].0);
        count = count.union(bins[i].1);
        let cost = acc.area() * count.tests() + right_cost[i + 1];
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

    /// A scene of every kind: random triangles of all sizes, spheres, and moving shapes,
    /// so that leaves mix kinds and packets are padded. Material `i` marks primitive `i`.
    pub(super) fn mixed(n: u64) -> Vec<Primitive> {
        let point = |k: u64| {
            let [a, b] = unit_pair(hash_with(5, k));
            let [c, _] = unit_pair(hash_with(6, k));
            Point3::new(a, b, c) * 20.0 - 10.0
        };
        (0..n)
            .map(|i| {
                let [size, kind] = unit_pair(hash_with(7, i));
                let p = point(3 * i);
                let corner = |k: u64| p + (point(3 * i + k) - p) * size * size;
                let tri = Triangle {
                    v: [p, corner(1), corner(2)],
                };
                let sphere = Sphere {
                    center: p,
                    radius: 0.05 + size,
                };
                let v = Dir3::new(1.0, -0.5, 0.25);
                let shape = match (kind * 10.0) as u32 {
                    0..=5 => Shape::Triangle(tri),
                    6 | 7 => Shape::Sphere(sphere),
                    8 => Shape::MovingSphere(sphere, v),
                    _ => Shape::MovingTriangle(tri, v),
                };
                Primitive::new(shape, i as u32)
            })
            .collect()
    }

    /// The nearest hit's distance and material by a linear scan, to check the tree against.
    fn brute_force(prims: &[Primitive], ray: &Ray) -> Option<(f32, MaterialId)> {
        let q = RayQuery::new(*ray);
        let mut range = Interval::new(0.0, f32::INFINITY);
        let mut best = None;
        for p in prims {
            if let Some(h) = p.intersect(&q, range) {
                range.max = h.t;
                best = Some((h.t, p.material));
            }
        }
        best
    }

    /// Compares 3000 random rays at random times against the linear scan, for both queries.
    fn check_against_brute_force(prims: &[Primitive]) {
        let bvh = Bvh::build(prims, [0.0, 1.0]);
        for i in 0..3000u64 {
            let [a, b] = unit_pair(hash_with(3, i));
            let [c, d] = unit_pair(hash_with(4, i));
            let [e, time] = unit_pair(hash_with(8, i));
            let dir = crate::sampling::warp::Cone { one_minus_cos: 2.0 }.sample((a, b).into());
            let ray = Ray::at_time(Point3::new(c, d, e) * 30.0 - 15.0, dir, time);
            let got = bvh.intersect(&ray, f32::INFINITY, &[]);
            let expected = brute_force(prims, &ray);
            assert_eq!(got.map(|h| (h.t, h.material)), expected, "ray {i}");
            // The query without the shading record finds the same hit.
            let found = bvh.nearest(&ray, f32::INFINITY);
            assert_eq!(found.map(|f| f.t()), expected.map(|(t, _)| t), "ray {i}");
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), expected.is_some());
            if let Some((t, _)) = expected {
                assert!(
                    !bvh.occluded(&ray, t),
                    "ray {i}: nothing is nearer than {t}"
                );
            }
        }
    }

    /// Static spheres go four to a packet, as static triangles do, and moving shapes into
    /// leaves of their own kind: the demo's five spheres (one rolling) and five triangles
    /// make two triangle packets, one sphere packet and one primitive, under a root of one
    /// group of four.
    #[test]
    fn static_spheres_and_triangles_are_packed_by_kind() {
        let sphere = |x: f32, y: f32, z: f32, radius: f32| Sphere {
            center: Point3::new(x, y, z),
            radius,
        };
        let mut prims: Vec<Primitive> = [
            sphere(-2.1, 0.8, 0.2, 0.8),
            sphere(-0.2, 1.0, -0.8, 1.0),
            sphere(1.8, 0.7, 0.6, 0.7),
            sphere(-0.9, 0.45, 2.2, 0.45),
        ]
        .map(|s| Primitive::new(Shape::Sphere(s), 0))
        .into();
        let rolling = sphere(0.3, 0.35, 1.9, 0.35);
        prims.push(Primitive::new(Shape::MovingSphere(rolling, Dir3::X), 0));
        let (floor, wall) = (
            Point3::new(-10.0, 0.0, -10.0),
            Point3::new(-10.0, 8.0, -4.0),
        );
        for k in 0..5 {
            let o = if k < 2 { floor } else { wall };
            let v = [o, o + Point3::X * (k as f32 + 1.0), o + Point3::Z];
            prims.push(Primitive::new(Shape::Triangle(Triangle { v }), 0));
        }
        let bvh = Bvh::build(&prims, [0.0, 1.0]);
        assert_eq!(bvh.spheres.len(), 1, "four static spheres, one packet");
        assert_eq!(bvh.prims.len(), 1, "the moving sphere alone");
        assert_eq!(bvh.packets.len(), 2, "five triangles, two packets");
        assert_eq!(bvh.node_count(), 1, "four leaves under one group");
        assert_eq!(
            bvh.nodes.last(),
            Some(&Wide::EMPTY),
            "and the empty one at the end"
        );
        check_against_brute_force(&prims);
    }

    #[test]
    fn closest_hit_agrees_with_brute_force() {
        check_against_brute_force(&spheres(500));
        check_against_brute_force(&mixed(2000));
        // Few primitives: the root is one partly filled wide node, or a single leaf.
        for n in [1, 3, 5, 9] {
            check_against_brute_force(&mixed(n));
        }
    }

    #[test]
    fn parallel_build_is_deterministic() {
        let prims = mixed(20_000);
        let build = |threads| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| Bvh::build(&prims, [0.0, 1.0]))
        };
        assert!(build(1) == build(2), "the tree depends on the thread count");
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

    #[test]
    fn the_plan_says_exactly_what_the_finished_hierarchy_allocates() {
        // 20 000 mixed primitives, 20 000 spheres (no packets), one triangle (a leaf at the
        // root) and none: the arrays are allocated to the planned sizes and filled to them.
        for prims in [mixed(20_000), spheres(20_000), mixed(1), Vec::new()] {
            let plan = Bvh::plan(&prims, [0.0, 1.0]);
            let (planned, sizes) = (plan.finished_bytes(), plan.sizes);
            let bvh = plan.finish(&prims);
            assert_eq!(bvh.heap_bytes(), planned, "{} primitives", prims.len());
            let filled = (bvh.nodes.len(), bvh.packets.len(), bvh.prims.len());
            assert_eq!(filled, (sizes.groups, sizes.packets, sizes.prims));
        }
    }

    #[test]
    fn the_plan_counts_its_own_bytes_within_the_bound() {
        // Every interior node of the binary tree is one allocated pair of children; leaves of
        // several primitives make far fewer than the bound's n - 1.
        fn interior(n: &BinNode) -> usize {
            match n {
                BinNode::Leaf { .. } => 0,
                BinNode::Interior { children, .. } => {
                    1 + interior(&children[0]) + interior(&children[1])
                }
            }
        }
        for prims in [mixed(5000), spheres(5000), mixed(1)] {
            let plan = Bvh::plan(&prims, [0.0, 1.0]);
            assert_eq!(plan.sizes.pairs, interior(&plan.tree));
            let bound = Bvh::plan_bytes_bound(prims.len());
            assert!(plan.bytes() <= bound, "{} of {bound}", plan.bytes());
            assert_eq!(plan.items.capacity(), prims.len());
        }
    }
}
