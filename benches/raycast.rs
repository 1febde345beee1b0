//! Ray-casting throughput on a scene of 405k triangles and 300 spheres, single-threaded (rays
//! per second per core; camera and shadow rays also in packets of eight), the BVH build time on every core (it builds large subtrees in
//! parallel), and one demo pass at 1 and 2 threads.
//!
//! Run: `cargo bench --bench raycast`. Criterion prints `thrpt` in rays (elements) per second.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use penumbra::bvh::{Bvh, PACKET};
use penumbra::camera::Camera;
use penumbra::geometry::{Primitive, Shape, Sphere, Triangle};
use penumbra::math::{Dir3, Point2, Point3, Ray, RayLanes};
use penumbra::render::RenderSession;
use penumbra::sampling::rng::{hash_with, unit_pair};
use penumbra::sampling::warp::Cone;
use std::hint::black_box;
use std::time::Duration;

/// Grid cells per side of the terrain: 2 * 450^2 = 405,000 triangles.
const GRID: usize = 450;
const RAYS: usize = 64 * 1024;

fn height(x: f32, z: f32) -> f32 {
    0.6 * (0.35 * x).sin() * (0.27 * z).cos() + 0.15 * (1.7 * x + 0.5).sin() * (1.3 * z).sin()
}

/// A rolling terrain 40 units across with 300 spheres resting on and floating above it.
fn terrain() -> Vec<Primitive> {
    let step = 40.0 / GRID as f32;
    let p = |i: usize, j: usize| {
        let (x, z) = (i as f32 * step - 20.0, j as f32 * step - 20.0);
        Point3::new(x, height(x, z), z)
    };
    let mut prims = Vec::with_capacity(2 * GRID * GRID + 300);
    for i in 0..GRID {
        for j in 0..GRID {
            let (a, b, c, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            for v in [[a, c, b], [a, d, c]] {
                prims.push(Primitive::new(Shape::Triangle(Triangle { v }), 0));
            }
        }
    }
    for k in 0..300u64 {
        let [u, v] = unit_pair(hash_with(11, k));
        let [w, r] = unit_pair(hash_with(12, k));
        let (x, z) = (u * 36.0 - 18.0, v * 36.0 - 18.0);
        let radius = 0.1 + 0.4 * r;
        prims.push(Primitive::new(
            Shape::Sphere(Sphere {
                center: Point3::new(x, height(x, z) + radius + 2.0 * w, z),
                radius,
            }),
            0,
        ));
    }
    prims
}

fn camera_rays() -> Vec<Ray> {
    let cam = Camera::new(
        Point3::new(0.0, 6.0, 22.0),
        Point3::new(0.0, 0.0, 0.0),
        Dir3::Y,
        50.0,
    );
    let side = (RAYS as f32).sqrt() as usize;
    (0..side * side)
        .map(|i| {
            cam.ray(
                Point2::new(
                    (i % side) as f32 / side as f32,
                    (i / side) as f32 / side as f32,
                ),
                1.0,
                Point2::splat(0.5),
                0.0,
            )
        })
        .collect()
}

fn incoherent_rays() -> Vec<Ray> {
    let sphere = Cone { one_minus_cos: 2.0 };
    (0..RAYS as u64)
        .map(|i| {
            let [a, b] = unit_pair(hash_with(21, i));
            let [c, d] = unit_pair(hash_with(22, i));
            let origin = Point3::new(a * 40.0 - 20.0, 0.8 + 2.0 * c, b * 40.0 - 20.0);
            Ray::new(origin, sphere.sample(Point2::new(d, a)))
        })
        .collect()
}

/// Shadow rays from the camera rays' hit points towards a point light above the terrain.
fn shadow_rays(bvh: &Bvh) -> Vec<(Ray, f32)> {
    let light = Point3::new(5.0, 12.0, 4.0);
    camera_rays()
        .iter()
        .filter_map(|r| bvh.intersect(r, f32::INFINITY, &[]))
        .map(|h| {
            let to = light - h.point;
            (h.spawn(to.normalize()), to.length())
        })
        .collect()
}

fn bench_bvh(c: &mut Criterion) {
    let prims = terrain();
    let mut g = c.benchmark_group("bvh");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(prims.len() as u64));
    g.bench_function("build_405k_tris_300_spheres", |b| {
        b.iter(|| black_box(Bvh::build(&prims, [0.0; 2])))
    });
    g.finish();

    let bvh = Bvh::build(&prims, [0.0; 2]);
    let mut g = c.benchmark_group("rays_1_thread");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    let camera = camera_rays();
    g.throughput(Throughput::Elements(camera.len() as u64));
    g.bench_function("camera_closest_hit", |b| {
        b.iter(|| {
            camera
                .iter()
                .filter(|r| bvh.intersect(r, f32::INFINITY, &[]).is_some())
                .count()
        })
    });
    // The same rays eight at a time, as the renderer traces camera rays (the AVX2 packet
    // kernel where the CPU has it, single rays elsewhere).
    // Made in lanes, as the renderer makes them.
    let far = [f32::INFINITY; PACKET];
    let camera_lanes: Vec<RayLanes> = camera.chunks(PACKET).map(RayLanes::of).collect();
    g.bench_function("camera_closest_hit_packets", |b| {
        b.iter(|| {
            camera_lanes
                .iter()
                .map(|r| {
                    let hits = bvh.intersect_packet(r, &far[..r.count()], &[]);
                    hits.iter().filter(|h| h.is_some()).count()
                })
                .sum::<usize>()
        })
    });
    let incoherent = incoherent_rays();
    g.throughput(Throughput::Elements(incoherent.len() as u64));
    g.bench_function("incoherent_closest_hit", |b| {
        b.iter(|| {
            incoherent
                .iter()
                .filter(|r| bvh.intersect(r, f32::INFINITY, &[]).is_some())
                .count()
        })
    });
    let shadow = shadow_rays(&bvh);
    g.throughput(Throughput::Elements(shadow.len() as u64));
    g.bench_function("shadow_any_hit", |b| {
        b.iter(|| shadow.iter().filter(|(r, t)| bvh.occluded(r, *t)).count())
    });
    let (shadow_rays, shadow_ends): (Vec<Ray>, Vec<f32>) = shadow.iter().copied().unzip();
    let shadow_lanes: Vec<RayLanes> = shadow_rays.chunks(PACKET).map(RayLanes::of).collect();
    g.bench_function("shadow_any_hit_packets", |b| {
        b.iter(|| {
            let packets = shadow_lanes.iter().zip(shadow_ends.chunks(PACKET));
            packets
                .map(|(r, t)| bvh.occluded_packet(r, t).count_ones())
                .sum::<u32>()
        })
    });
    g.finish();
}

fn bench_demo_pass(c: &mut Criterion) {
    let mut g = c.benchmark_group("demo_pass_640x480");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    for threads in [1, 2] {
        let scene = penumbra::scene::load(std::path::Path::new("scenes/demo.toml")).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut session = RenderSession::new(scene).unwrap();
        g.bench_function(format!("{threads}_threads"), |b| {
            b.iter(|| pool.install(|| session.run_pass(&|| false)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_bvh, bench_demo_pass);
criterion_main!(benches);
