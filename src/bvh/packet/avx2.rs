//! The AVX2 packet kernel behind [`Bvh::intersect_packet`] and [`Bvh::occluded_packet`],
//! written in [`crate::simd`]'s eight-lane operations, and the one that turns a packet's
//! nearest hits into hit records.

use super::PACKET;
use crate::bvh::{Bvh, Child, Leaf, Nearest, Packet, SpherePacket, Wide, LEAF, PAIR, STACK, WIDEN};
use crate::geometry::{
    sphere, Hit, RawHit, RayQuery, Shear, Sphere, TexCoords, TriangleAttributes,
};
use crate::math::{Dir3, Interval, Point2, Point3, Ray, RayLanes};
use crate::simd::{dot3, lanes8, normalize3, set_lanes, Avx2, Kernel, F8, M8};
use arrayvec::ArrayVec;

/// Whether the triangles of `packets` are cheaper to test one ray of `live` at a time,
/// against four triangles at once, than one triangle at a time against all eight rays:
/// counted (callgrind), a ray's setup takes about 30 instructions and each packet of four
/// 75 more, where a triangle against all eight takes about 90. On the 448k-triangle
/// scene's camera rays, where eight neighbouring rays part near the leaves, 5% fewer
/// instructions in all. A leaf of fewer than four triangles always stays in lanes: there
/// the choice would turn on a single ray, a branch the predictor misses (the scene of
/// `mitsuba_compare.py`, whose floor is one leaf of two, missed 4% more branches).
#[inline(always)]
fn by_lane(packets: &[Packet], live: u32) -> bool {
    let triangles: u32 = packets.iter().map(|p| p.len).sum();
    triangles >= 4 && live.count_ones() * (30 + 75 * packets.len() as u32) < 90 * triangles
}

/// Each lane's nearest hit, where it has one.
pub(super) type Best<'a> = [Option<(RawHit, Nearest<'a>)>; PACKET];

/// Traces `rays`, compiled with AVX2, and returns the lanes blocked (any-hit walks);
/// a closest-hit walk writes each lane's nearest hit into `best`. Written there, not
/// returned: the returned hits were a 0.3 KiB copy per packet, twice.
pub(super) fn trace<'a, const CLOSEST: bool>(
    avx: Avx2,
    bvh: &'a Bvh,
    (rays, t_max, valid): (&'a RayLanes, &'a [f32], u32),
    best: Option<&mut Best<'a>>,
) -> u32 {
    avx.run(Trace::<CLOSEST> {
        bvh,
        rays,
        t_max,
        valid,
        best,
    })
}

/// Each lane's hit record from its nearest hit in `best`, into `hits`: what
/// [`Nearest::hit`] gives, bit for bit. The records of packed triangles without vertex
/// attributes and of packed spheres are worked out in lanes (`triangle_hit`'s and
/// `sphere_hit`'s arithmetic, lane for lane), where one at a time each waited on its own
/// square root and division; the other lanes' one by one.
pub(super) fn resolve(
    avx: Avx2,
    rays: &RayLanes,
    best: &Best,
    attributes: &[TriangleAttributes],
    hits: &mut [Option<Hit>; PACKET],
) {
    avx.run(Resolve {
        rays,
        best,
        attributes,
        hits,
    })
}

struct Resolve<'a, 'b> {
    rays: &'a RayLanes,
    best: &'a Best<'b>,
    attributes: &'a [TriangleAttributes],
    hits: &'a mut [Option<Hit>; PACKET],
}

impl Kernel for Resolve<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn run(self, avx: Avx2) {
        let Resolve {
            rays,
            best,
            attributes,
            hits,
        } = self;
        // The lanes' shapes, gathered into arrays: a triangle's vertices and barycentrics,
        // a sphere's centre, radius and ray parameter, and the texture coordinates and
        // material of each lane worked out in lanes. Lanes of the other kind hold zeros,
        // whose answers are not kept. (Gathered straight from the packets into each vector,
        // every value was a load with its own bounds check: the kernel took twice as long.)
        let mut v = [[[0.0; PACKET]; 3]; 3];
        let (mut bary, mut center) = ([[0.0; PACKET]; 3], [[0.0; PACKET]; 3]);
        let (mut radius, mut t) = ([0.0; PACKET], [0.0; PACKET]);
        let (mut triangles, mut spheres) = (0u32, 0u32);
        let mut in_lanes = [None; PACKET];
        for (l, best) in best.iter().enumerate().take(rays.count()) {
            let Some((raw, nearest)) = best else { continue };
            t[l] = raw.t;
            match *nearest {
                Nearest::Packed(p, lane)
                    if attributes.get(p.attributes[lane] as usize).is_none() =>
                {
                    for (i, vertex) in p.tris.vertices(lane).iter().enumerate() {
                        for (axis, &x) in vertex.iter().enumerate() {
                            v[i][axis][l] = x;
                        }
                        bary[i][l] = raw.bary[i];
                    }
                    triangles |= 1 << l;
                    let uv = TexCoords::At(Point2::new(raw.bary[1], raw.bary[2]));
                    in_lanes[l] = Some((uv, p.material[lane]));
                }
                Nearest::Sphere(p, lane) => {
                    let s = p.spheres.lane(lane);
                    center[0][l] = s.center.x;
                    center[1][l] = s.center.y;
                    center[2][l] = s.center.z;
                    radius[l] = s.radius;
                    spheres |= 1 << l;
                    in_lanes[l] = Some((TexCoords::Sphere, p.material[lane]));
                }
                Nearest::Packed(..) | Nearest::Prim(_) => {}
            }
        }
        let dir = avx.f8s(&rays.dir);
        // Only the kinds the packet holds: most packets meet one kind.
        let mut point = [avx.splat(0.0); 3];
        let mut outward = [avx.splat(0.0); 3];
        if triangles != 0 {
            let mut vertices = [[avx.splat(0.0); 3]; 3];
            for (lanes, v) in vertices.iter_mut().zip(&v) {
                *lanes = [avx.f8(v[0]), avx.f8(v[1]), avx.f8(v[2])];
            }
            let bary = [avx.f8(bary[0]), avx.f8(bary[1]), avx.f8(bary[2])];
            (point, outward) = triangle_surface(avx, &vertices, &bary);
        }
        if spheres != 0 {
            let center = [avx.f8(center[0]), avx.f8(center[1]), avx.f8(center[2])];
            let origin = avx.f8s(&rays.origin);
            let at = ray_at(origin, dir, avx.f8(t));
            let (p, n) = sphere_surface(avx, center, avx.f8(radius), at);
            let is_sphere = M8::from_bits(avx, spheres);
            for a in 0..3 {
                point[a] = F8::select(is_sphere, p[a], point[a]);
                outward[a] = F8::select(is_sphere, n[a], outward[a]);
            }
        }
        // `Hit::new`: the normals turned to face the ray.
        let facing = dot3(&outward, &dir);
        let front = facing.lt(avx.splat(0.0));
        let flip = F8::select(front, avx.splat(1.0), avx.splat(-1.0));
        let normal = [flip * outward[0], flip * outward[1], flip * outward[2]];
        let (point, normal) = (point.map(F8::to_array), normal.map(F8::to_array));
        let front = front.bits();
        let each = hits.iter_mut().zip(best).zip(&in_lanes).enumerate();
        for (l, ((hit, best), in_lanes)) in each.take(rays.count()) {
            let Some((raw, nearest)) = best else { continue };
            let Some((uv, material)) = *in_lanes else {
                *hit = Some(nearest.hit(&rays.ray(l), *raw, attributes));
                continue;
            };
            let n = Dir3::new(normal[0][l], normal[1][l], normal[2][l]);
            *hit = Some(Hit {
                t: raw.t,
                point: Point3::new(point[0][l], point[1][l], point[2][l]),
                normal: n,
                shading_normal: n,
                uv,
                front_face: front >> l & 1 != 0,
                material,
                time: rays.time[l],
            });
        }
    }
}

/// `triangle_surface`'s point and outward normal without vertex attributes, lane for lane:
/// `b[0] v[0] + b[1] v[1] + b[2] v[2]`, and the normalised `(v[1] - v[0]) x (v[2] - v[0])`.
#[inline(always)]
fn triangle_surface(avx: Avx2, v: &[[F8; 3]; 3], b: &[F8; 3]) -> ([F8; 3], [F8; 3]) {
    let mut point = [avx.splat(0.0); 3];
    let (mut e1, mut e2) = ([avx.splat(0.0); 3], [avx.splat(0.0); 3]);
    for a in 0..3 {
        point[a] = b[0] * v[0][a] + b[1] * v[1][a] + b[2] * v[2][a];
        e1[a] = v[1][a] - v[0][a];
        e2[a] = v[2][a] - v[0][a];
    }
    let area = [
        e1[1] * e2[2] - e2[1] * e1[2],
        e1[2] * e2[0] - e2[2] * e1[0],
        e1[0] * e2[1] - e2[0] * e1[1],
    ];
    (point, normalize3(avx, area))
}

/// `Sphere::surface_at(ray.at(t))`, lane for lane: the point projected onto the sphere,
/// and the outward normal there.
#[inline(always)]
fn sphere_surface(avx: Avx2, c: [F8; 3], r: F8, p: [F8; 3]) -> ([F8; 3], [F8; 3]) {
    let n = normalize3(avx, [p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
    ([c[0] + r * n[0], c[1] + r * n[1], c[2] + r * n[2]], n)
}

/// `Ray::at`, lane for lane.
#[inline(always)]
fn ray_at(origin: [F8; 3], dir: [F8; 3], t: F8) -> [F8; 3] {
    [
        origin[0] + t * dir[0],
        origin[1] + t * dir[1],
        origin[2] + t * dir[2],
    ]
}

/// The per-ray constants of a packet, in lanes: the box test's ([`BoxQuery`]'s) and the
/// watertight triangle test's ([`Shear`](crate::geometry::Shear)'s).
struct Rays<'r> {
    avx: Avx2,
    /// The rays, for the primitives tested one lane at a time and the exact triangle test.
    /// Rays, not [`RayQuery`]s: a packet's queries were a 0.6 KiB copy, and a sphere needs
    /// no shear.
    rays: &'r RayLanes,
    origin: [F8; 3],
    dir: [F8; 3],
    inv: [F8; 3],
    inv_far: [F8; 3],
    /// Per axis: the direction is not negative, so the box's min plane is the near one.
    positive: [M8; 3],
    /// `axis[c][a]`: the shear's axis `k[c]` is `a`.
    axis: [[M8; 3]; 3],
    shear: [F8; 3],
    /// Lanes that hold a ray to trace.
    valid: u32,
}

/// Bounds of a packet's rays, per axis: the least and greatest origin coordinate and
/// reciprocal direction over its valid lanes (all of one sign), each splatted. A node's
/// children are tested against the packet as a whole with them, eight at once, before
/// those it may enter are tested child by child against each ray: an interval test (as
/// in Wald et al.'s packets of coherent rays) whose entry distance is below and whose exit
/// is above every ray's own, so it culls only what no ray enters. Used at nodes of eight
/// children alone, and made at the first (a shallow tree's packets, of few such nodes,
/// would pay more to make it than it spares them).
struct Frustum {
    origin: [[F8; 2]; 3],
    inv: [[F8; 2]; 3],
    inv_far: [[F8; 2]; 3],
    /// The near and far planes' index in [`Wide::bounds`], by the shared sign.
    planes: [(usize, usize); 3],
}

impl Frustum {
    /// The bounds of the valid lanes of `rays`, if their directions have the same sign
    /// on each axis.
    #[inline(always)]
    fn new(rays: &Rays) -> Option<Self> {
        let Rays {
            avx,
            valid,
            ref positive,
            ..
        } = *rays;
        let lanes = M8::from_bits(avx, valid);
        let mut planes = [(0, 3); 3];
        for (a, plane) in planes.iter_mut().enumerate() {
            *plane = match positive[a].bits() & valid {
                0 => (a + 3, a),
                p if p == valid => (a, a + 3),
                _ => return None,
            };
        }
        if valid == 0 {
            return None;
        }
        Some(Self {
            origin: span(avx, lanes, &rays.origin),
            inv: span(avx, lanes, &rays.inv),
            inv_far: span(avx, lanes, &rays.inv_far),
            planes,
        })
    }

    /// The mask of a node's eight children (bits 4 to 7: the second group's) that some
    /// lane may enter before `t_max`, the greatest of their range ends: a child outside it
    /// is entered by none. Each lane's own test ([`Rays::enter`]) rounds
    /// `(plane - origin) * inv`; rounding is monotone, so the least of that expression
    /// over the bounds' corners, rounded the same way, is at most any lane's entry (the
    /// greatest at least its exit), and the packet's slab holds every lane's.
    #[inline(always)]
    fn enter(&self, avx: Avx2, pair: &[Wide; 2], t_max: f32) -> u32 {
        let (mut near, mut far) = (avx.splat(0.0), avx.splat(t_max));
        for a in 0..3 {
            let (n, f) = self.planes[a];
            let [o_lo, o_hi] = self.origin[a];
            let ([i_lo, i_hi], [f_lo, f_hi]) = (self.inv[a], self.inv_far[a]);
            let (n, f) = (plane8(avx, pair, n), plane8(avx, pair, f));
            let (n0, n1) = (n - o_hi, n - o_lo);
            let (f0, f1) = (f - o_hi, f - o_lo);
            let least = (n0 * i_lo).min(n0 * i_hi).min((n1 * i_lo).min(n1 * i_hi));
            let most = (f0 * f_lo).max(f0 * f_hi).max((f1 * f_lo).max(f1 * f_hi));
            near = near.max(least);
            far = far.min(most);
        }
        near.le(far).bits()
    }
}

/// The mask of the slots of a node's first group, and of its second if `two`, that hold
/// a child (bits 4 to 7: the second group's).
#[inline(always)]
fn occupied(pair: &[Wide; 2], two: bool) -> u32 {
    let mut mask = 0;
    for (g, group) in pair[..1 + usize::from(two)].iter().enumerate() {
        for (c, &meta) in group.meta.iter().enumerate() {
            mask |= u32::from(meta != LEAF) << (4 * g + c);
        }
    }
    mask
}

/// Plane `i` of a node's eight children (see [`Wide::bounds`]), the second group's in
/// lanes 4 to 7.
#[inline(always)]
fn plane8(avx: Avx2, pair: &[Wide; 2], i: usize) -> F8 {
    avx.f8(bytemuck::cast([pair[0].bounds[i], pair[1].bounds[i]]))
}

/// Each axis's least and greatest lane of `v` among `lanes`, splatted.
#[inline(always)]
fn span(avx: Avx2, lanes: M8, v: &[F8; 3]) -> [[F8; 2]; 3] {
    let inf = avx.splat(f32::INFINITY);
    let mut out = [[inf; 2]; 3];
    for (o, &v) in out.iter_mut().zip(v) {
        let lo = F8::select(lanes, v, inf).min_lane();
        let hi = F8::select(lanes, v, -inf).max_lane();
        *o = [avx.splat(lo), avx.splat(hi)];
    }
    out
}

impl<'r> Rays<'r> {
    /// The packet's constants, worked out in lanes: [`BoxQuery::new`]'s and
    /// [`Shear::new`]'s arithmetic, lane for lane. (Per lane into arrays, then loaded as
    /// vectors, they were stored four bytes at a time and read 32: each such load stalls
    /// store forwarding, and a packet had two dozen.) No closure here holds a lane
    /// operation: closures are compiled without AVX2, and their intrinsics stay calls.
    ///
    /// [`BoxQuery::new`]: crate::bvh::BoxQuery
    #[inline(always)]
    fn new(avx: Avx2, rays: &'r RayLanes, valid: u32) -> Self {
        // The lanes without a ray to trace, whatever they hold, are masked off by `valid`.
        let origin = avx.f8s(&rays.origin);
        let d = avx.f8s(&rays.dir);
        let (zero, one) = (avx.splat(0.0), avx.splat(1.0));
        let (mut inv, mut inv_far, mut positive, mut abs) =
            ([zero; 3], [zero; 3], [zero.lt(zero); 3], [zero; 3]);
        for a in 0..3 {
            let i = one / d[a];
            inv_far[a] = finite(avx, i * avx.splat(WIDEN));
            inv[a] = finite(avx, i);
            positive[a] = zero.le(inv[a]);
            abs[a] = d[a].max(zero - d[a]);
        }
        // The shear's axes: z the largest |d| (the first of equals), x and y the next two
        // in turn, swapped where d[z] < 0.
        let y_over_x = abs[0].lt(abs[1]);
        let z_largest = F8::select(y_over_x, abs[1], abs[0]).lt(abs[2]);
        let z_is = [
            M8::from_bits(avx, u32::MAX)
                .and_not(y_over_x)
                .and_not(z_largest),
            y_over_x.and_not(z_largest),
            z_largest,
        ];
        let dz = pick(&z_is, &d);
        let back = dz.lt(zero);
        let mut axis = [z_is; 3];
        for (c, k) in axis.iter_mut().take(2).enumerate() {
            for (a, lanes) in k.iter_mut().enumerate() {
                // k[c] = a: unswapped where z is a - 1 - c (mod 3), swapped where a + 1 + c.
                let (plain, swapped) = (z_is[(a + 2 - c) % 3], z_is[(a + 1 + c) % 3]);
                *lanes = plain.and_not(back).or(swapped.and(back));
            }
        }
        Self {
            origin,
            dir: d,
            inv,
            inv_far,
            positive,
            shear: [pick(&axis[0], &d) / dz, pick(&axis[1], &d) / dz, one / dz],
            axis,
            valid,
            avx,
            rays,
        }
    }

    /// Entry distances into child `c` of `group`, and the lanes of `live` that enter it
    /// before their `t_max`: [`BoxQuery::test4`] lane for lane.
    #[inline(always)]
    fn enter(&self, group: &Wide, c: usize, t_max: F8, live: M8) -> (F8, M8) {
        let (n0, f0) = self.slab(group, c, 0);
        let (n1, f1) = self.slab(group, c, 1);
        let (n2, f2) = self.slab(group, c, 2);
        let near = n0.max(n1).max(n2.max(self.avx.splat(0.0)));
        let far = f0.min(f1).min(f2.min(t_max));
        (near, near.le(far).and(live))
    }

    /// [`Rays::enter`] for child `c` of a node's `pair` of groups (4 to 7: the second's),
    /// with the entry distance infinite where a lane missed, and the entering lanes' bits.
    #[inline(always)]
    fn enter_child(&self, pair: &[Wide; 2], c: usize, t_max: F8, live: M8) -> (F8, u32) {
        let (near, entered) = self.enter(&pair[(c >> 2) & 1], c & 3, t_max, live);
        let inf = self.avx.splat(f32::INFINITY);
        (F8::select(entered, near, inf), entered.bits())
    }

    /// The distances to child `c`'s near and far planes along `axis`.
    #[inline(always)]
    fn slab(&self, group: &Wide, c: usize, axis: usize) -> (F8, F8) {
        let lo = self.avx.splat(group.bounds[axis][c]) - self.origin[axis];
        let hi = self.avx.splat(group.bounds[axis + 3][c]) - self.origin[axis];
        let p = self.positive[axis];
        (
            F8::select(p, lo, hi) * self.inv[axis],
            F8::select(p, hi, lo) * self.inv_far[axis],
        )
    }

    /// The shear's axis `c` of each lane's vertex offsets `rel`.
    #[inline(always)]
    fn pick(&self, c: usize, rel: &[F8; 3]) -> F8 {
        pick(&self.axis[c], rel)
    }

    /// Vertex `v` in each lane's sheared frame.
    #[inline(always)]
    fn vertex(&self, v: [f32; 3]) -> [F8; 3] {
        let rel = [
            self.avx.splat(v[0]) - self.origin[0],
            self.avx.splat(v[1]) - self.origin[1],
            self.avx.splat(v[2]) - self.origin[2],
        ];
        let z = self.pick(2, &rel);
        [
            self.pick(0, &rel) - self.shear[0] * z,
            self.pick(1, &rel) - self.shear[1] * z,
            self.shear[2] * z,
        ]
    }

    /// A triangle against every ray: [`Triangle::intersect`](crate::geometry::Triangle)
    /// lane for lane. Returns the edge functions, determinant and ray parameter, the lanes
    /// of `live` that hit before their `t_max`, and those an edge function of exactly 0
    /// leaves to the exact scalar test.
    #[inline(always)]
    fn triangle(&self, tri: [[f32; 3]; 3], t_max: F8, live: u32) -> ([F8; 5], u32, u32) {
        let [ax, ay, az] = self.vertex(tri[0]);
        let [bx, by, bz] = self.vertex(tri[1]);
        let [cx, cy, cz] = self.vertex(tri[2]);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let det = u + v + w;
        let t = (u * az + v * bz + w * cz) / det;
        let zero = self.avx.splat(0.0);
        let exact = u.eq(zero).or(v.eq(zero)).or(w.eq(zero)).bits() & live;
        // Where no edge function is 0 (the others are `exact`'s), the scalar test's
        // "some negative and some positive" is "two signs differ", and a determinant of
        // 0 would need differing signs too; a NaN edge function makes `t` NaN, which the
        // range test rejects either way.
        let mixed = u.flip_bits(v.to_bits()).sign_bits() | u.flip_bits(w.to_bits()).sign_bits();
        let in_range = zero.lt(t).and(t.lt(t_max)).bits();
        ([u, v, w, det, t], in_range & live & !(exact | mixed), exact)
    }

    /// A sphere against every ray ([`sphere::avx2::intersect`]): the ray parameters and
    /// the lanes of `live` that hit in `(0, t_max)`.
    #[inline(always)]
    fn sphere(&self, s: &Sphere, t_max: F8, live: u32) -> (F8, u32) {
        let (t, hit) = sphere::avx2::intersect(self.avx, s, &self.origin, &self.dir, t_max);
        (t, hit.bits() & live)
    }
}

/// Each lane's `v[a]` for the axis `a` whose mask `k[a]` is set in it.
#[inline(always)]
fn pick(k: &[M8; 3], v: &[F8; 3]) -> F8 {
    F8::select(k[0], v[0], F8::select(k[1], v[1], v[2]))
}

/// `v` clamped to the finite range, as [`BoxQuery::new`](crate::bvh::BoxQuery) clamps.
#[inline(always)]
fn finite(avx: Avx2, v: F8) -> F8 {
    v.max(avx.splat(-f32::MAX)).min(avx.splat(f32::MAX))
}

/// Pushes `child`, with its lanes' entry distances and the lanes that entered it (none:
/// nothing is pushed), onto `stack`, whose entries from `base` on are the children of one
/// node: kept sorted farthest first by their nearest lane's entry when `CLOSEST`.
#[inline(always)]
fn push_sorted<const CLOSEST: bool>(
    stack: &mut ArrayVec<Stacked, STACK>,
    base: usize,
    child: Child,
    (near, live): (F8, u32),
) {
    if live == 0 {
        return;
    }
    let key = if CLOSEST { near.min_lane() } else { 0.0 };
    stack.push(Stacked {
        child,
        near,
        key,
        live,
    });
    let mut i = stack.len() - 1;
    while CLOSEST && i > base && stack[i - 1].key < key {
        stack.swap(i - 1, i);
        i -= 1;
    }
}

/// A child on a packet walk's stack.
struct Stacked {
    child: Child,
    /// Each lane's entry distance (infinite where it missed).
    near: F8,
    /// The nearest of `near`, the child's place in the near-to-far order.
    key: f32,
    /// The lanes that entered it.
    live: u32,
}

/// A packet's traversal state: each lane's range end (narrowed by hits) and the lanes
/// still wanting answers.
struct Walk<'a, 'r> {
    /// Borrowed: moved in, the packet's 1 KiB of constants were copied.
    rays: &'r Rays<'r>,
    /// Kept in memory rather than a register: hits change single lanes.
    t_max: [f32; PACKET],
    /// The nearest hit so far per lane (closest-hit queries).
    best: Option<&'r mut Best<'a>>,
    /// Lanes already answered (any-hit queries: blocked).
    done: u32,
    /// The packet's bounds, once made (see [`Frustum`]): `Some(None)` where its rays'
    /// directions differ in sign.
    frustum: Option<Option<Frustum>>,
}

impl Bvh {
    /// [`Bvh::traverse`] for a packet: visits every leaf that some live ray's boxes lead to,
    /// near to far by the nearest entry among the lanes when `CLOSEST`. A stacked subtree is
    /// skipped when popped if every lane that entered it has since found a nearer hit; an
    /// any-hit walk drops a lane once it is blocked and stops when all are.
    #[inline(always)]
    fn traverse_packet<'a, const CLOSEST: bool>(&'a self, walk: &mut Walk<'a, '_>) {
        let mut stack: ArrayVec<Stacked, STACK> = ArrayVec::new();
        let avx = walk.rays.avx;
        let inf = avx.splat(f32::INFINITY);
        let mut current = (self.root, walk.rays.valid);
        loop {
            let (node, live) = current;
            if let Some(leaf) = node.leaf() {
                self.visit_leaf::<CLOSEST>(walk, leaf, live);
                if !CLOSEST && walk.done == walk.rays.valid {
                    return;
                }
            } else {
                let first = node.index as usize;
                let pair: &[Wide; 2] = self.nodes[first..first + 2]
                    .try_into()
                    .expect("a slice of two");
                let two = node.meta & PAIR != 0;
                // Entered children go on the stack farthest first (by their nearest
                // lane's entry) and the nearest is taken next, as in `Bvh::traverse`.
                let base = stack.len();
                let t_max = avx.f8(walk.t_max);
                let live_lanes = M8::from_bits(avx, live);
                // At a node of eight, the children no ray enters, culled at once by the
                // packet's bounds where it has them, are spared the test ray by ray. (No
                // closures here: they are compiled without AVX2; see `Rays::new`.)
                if two && walk.frustum.is_none() {
                    walk.frustum = Some(Frustum::new(walk.rays));
                }
                let candidates = match &walk.frustum {
                    Some(Some(frustum)) if two => {
                        let t_hi = F8::select(live_lanes, t_max, -inf).max_lane();
                        frustum.enter(avx, pair, t_hi)
                    }
                    _ => occupied(pair, two),
                };
                for c in set_lanes(candidates) {
                    let child = pair[(c >> 2) & 1].child_at(c & 3);
                    let entry = walk.rays.enter_child(pair, c, t_max, live_lanes);
                    push_sorted::<CLOSEST>(&mut stack, base, child, entry);
                }
                if stack.len() > base {
                    let top = stack.pop().expect("a child was pushed");
                    current = (top.child, top.live);
                    continue;
                }
            }
            loop {
                let Some(Stacked {
                    child: next,
                    near,
                    live,
                    ..
                }) = stack.pop()
                else {
                    return;
                };
                let live = near.le(avx.f8(walk.t_max)).bits() & live & !walk.done;
                if live != 0 {
                    current = (next, live);
                    break;
                }
            }
        }
    }

    /// Tests the `live` lanes against a leaf's primitives, narrowing each lane's range on a
    /// hit (`CLOSEST`) or marking it blocked.
    #[inline(always)]
    fn visit_leaf<'a, const CLOSEST: bool>(
        &'a self,
        walk: &mut Walk<'a, '_>,
        leaf: Leaf,
        live: u32,
    ) {
        match leaf {
            Leaf::Packets(range) => {
                let packets = &self.packets[range];
                let live = live & !walk.done;
                if by_lane(packets, live) {
                    walk.triangles_by_lane::<CLOSEST>(packets, live);
                    return;
                }
                for p in packets {
                    for j in 0..(p.len as usize).min(4) {
                        let live = live & !walk.done;
                        let tri = p.tris.vertices(j);
                        let t_max = walk.rays.avx.f8(walk.t_max);
                        let (found, hit, exact) = walk.rays.triangle(tri, t_max, live);
                        let [u, v, w, det, t] = if hit != 0 {
                            found.map(F8::to_array)
                        } else {
                            [[0.0; PACKET]; 5]
                        };
                        for l in set_lanes(hit) {
                            let inv = 1.0 / det[l];
                            let raw = RawHit {
                                t: t[l],
                                bary: [u[l] * inv, v[l] * inv, w[l] * inv],
                            };
                            walk.record::<CLOSEST>(l, raw, Nearest::Packed(p, j));
                        }
                        for l in set_lanes(exact) {
                            let range = Interval::new(0.0, walk.t_max[l]);
                            let shear = Shear::new(&walk.rays.rays.ray(l));
                            if let Some((t, bary)) = p.tris.lane(j).intersect(&shear, range) {
                                walk.record::<CLOSEST>(
                                    l,
                                    RawHit { t, bary },
                                    Nearest::Packed(p, j),
                                );
                            }
                        }
                    }
                }
            }
            Leaf::Spheres(range) => {
                for p in &self.spheres[range] {
                    walk.spheres::<CLOSEST>(p, live);
                }
            }
            Leaf::Prims(range) => {
                walk.lane_by_lane::<CLOSEST, _>(live, &self.prims[range], |p, ray, range| {
                    Some((p.intersect(&RayQuery::new(*ray), range)?, Nearest::Prim(p)))
                })
            }
        }
    }
}

/// A packet's walk as a [`Kernel`], so that it is compiled with AVX2.
struct Trace<'a, 'b, const CLOSEST: bool> {
    bvh: &'a Bvh,
    rays: &'a RayLanes,
    t_max: &'a [f32],
    /// The lanes traced: those of `rays` with a query; the others ride along, masked off.
    valid: u32,
    best: Option<&'b mut Best<'a>>,
}

impl<'a, const CLOSEST: bool> Kernel for Trace<'a, '_, CLOSEST> {
    type Output = u32;

    #[inline(always)]
    fn run(self, avx: Avx2) -> u32 {
        // Lane by lane: a copy of the slice was a call to `memcpy` per packet. Lanes not
        // traced have an empty range.
        let valid = self.valid;
        let t_max = lanes8(|l| match self.t_max.get(l) {
            Some(&t) if valid >> l & 1 != 0 => t,
            _ => f32::NEG_INFINITY,
        });
        let rays = Rays::new(avx, self.rays, valid);
        let mut walk = Walk {
            rays: &rays,
            t_max,
            best: self.best,
            done: 0,
            frustum: None,
        };
        self.bvh.traverse_packet::<CLOSEST>(&mut walk);
        walk.done
    }
}

impl<'a> Walk<'a, '_> {
    /// Tests each of the `live` lanes, one ray at a time, against `items` by `test`, which
    /// gives a hit in a lane's range and what it hit; a lane stops once it is answered.
    #[inline(always)]
    fn lane_by_lane<const CLOSEST: bool, T>(
        &mut self,
        live: u32,
        items: &'a [T],
        test: impl Fn(&'a T, &Ray, Interval) -> Option<(RawHit, Nearest<'a>)>,
    ) {
        for l in set_lanes(live) {
            // Put together once per lane, not once per item.
            let ray = self.rays.rays.ray(l);
            for item in items {
                if self.done >> l & 1 != 0 {
                    break;
                }
                let range = Interval::new(0.0, self.t_max[l]);
                if let Some((raw, nearest)) = test(item, &ray, range) {
                    self.record::<CLOSEST>(l, raw, nearest);
                }
            }
        }
    }

    /// Tests each of the `live` lanes, one ray at a time, against the triangles of
    /// `packets`, four at once ([`Triangle4`]'s test, as [`Bvh::nearest`] makes it).
    #[inline(always)]
    fn triangles_by_lane<const CLOSEST: bool>(&mut self, packets: &'a [Packet], live: u32) {
        for l in set_lanes(live) {
            let shear = Shear::new(&self.rays.rays.ray(l));
            for p in packets {
                let range = Interval::new(0.0, self.t_max[l]);
                if !CLOSEST {
                    if p.tris.occludes(&shear, range) {
                        let raw = RawHit {
                            t: 0.0,
                            bary: [0.0; 3],
                        };
                        self.record::<CLOSEST>(l, raw, Nearest::Packed(p, 0));
                        break;
                    }
                } else if let Some((j, t, bary)) = p.tris.intersect(&shear, range) {
                    self.record::<CLOSEST>(l, RawHit { t, bary }, Nearest::Packed(p, j));
                }
            }
        }
    }

    /// Tests the `live` lanes against a packet's spheres: each sphere against every lane
    /// at once where the lanes are at least as many as the spheres, else each lane against
    /// the four at once. Either way a lane keeps the nearest hit, the lowest sphere of
    /// equals: a sphere tested after a hit at the same distance is outside the narrowed
    /// range.
    #[inline(always)]
    fn spheres<const CLOSEST: bool>(&mut self, p: &'a SpherePacket, live: u32) {
        let held = p.spheres.held();
        if live.count_ones() < held.count_ones() {
            self.lane_by_lane::<CLOSEST, _>(live, std::slice::from_ref(p), |p, ray, range| {
                let (lane, t) = p.spheres.intersect(ray, range)?;
                Some((RawHit { t, bary: [0.0; 3] }, Nearest::Sphere(p, lane)))
            });
            return;
        }
        for j in set_lanes(held) {
            let live = live & !self.done;
            if live == 0 {
                return;
            }
            let t_max = self.rays.avx.f8(self.t_max);
            let (t, hit) = self.rays.sphere(&p.spheres.lane(j), t_max, live);
            let t = if hit != 0 {
                t.to_array()
            } else {
                [0.0; PACKET]
            };
            for l in set_lanes(hit) {
                let raw = RawHit {
                    t: t[l],
                    bary: [0.0; 3],
                };
                self.record::<CLOSEST>(l, raw, Nearest::Sphere(p, j));
            }
        }
    }

    /// Lane `l` hit `nearest` at `raw`, nearer than its range end.
    #[inline(always)]
    fn record<const CLOSEST: bool>(&mut self, l: usize, raw: RawHit, nearest: Nearest<'a>) {
        if CLOSEST {
            self.t_max[l] = raw.t;
            if let Some(best) = self.best.as_deref_mut() {
                best[l] = Some((raw, nearest));
            }
        } else {
            self.t_max[l] = f32::NEG_INFINITY;
            self.done |= 1 << l;
        }
    }
}
