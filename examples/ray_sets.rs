//! Traces ray sets dumped by the Embree harness (`benches/compare/embree_bench.c`) through
//! penumbra's hierarchy, one thread, so the two kernels meet on exactly the same rays:
//! closest hit for the camera, diffuse and random sets, any hit for the shadow set.
//!
//! ```text
//! cargo run --release --no-default-features --example ray_sets -- SCENE.toml REPS SET.rays...
//! ```
//! Each `.rays` file holds 8 little-endian `f32` per ray: origin, `tnear`, direction,
//! `tfar` (infinite for closest-hit sets). A set whose name contains `shadow` is traced as
//! any-hit queries. Prints, per set, the median and best Mrays/s over `REPS` runs and the
//! share of rays that hit, which must match the harness's (a correctness checksum); then
//! the same for the set traced in packets of eight consecutive rays, with the widest
//! kernel this CPU runs.
//!
//! One ray at a time, a closest-hit query is timed twice: as `Bvh::nearest`, which answers
//! what Embree's `rtcIntersect1` does (the distance, barycentrics and primitive of the hit),
//! and as `Bvh::intersect`, which adds the shading record the renderer uses (the point,
//! normals, uv and material), work an Embree user does after the call. Packets are timed
//! with their shading records.

use penumbra::bvh::{Bvh, PACKET};
use penumbra::math::{Dir3, Point3, Ray, RayLanes};
use penumbra::simd::Avx2;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene, reps, sets @ ..] = args.as_slice() else {
        return Err("usage: ray_sets SCENE.toml REPS SET.rays...".into());
    };
    let reps: usize = reps
        .parse()
        .map_err(|_| format!("REPS: `{reps}` is not a count"))?;
    let scene = penumbra::scene::load(Path::new(scene)).map_err(|e| e.to_string())?;
    let bvh = Bvh::build(&scene.primitives, scene.camera.shutter);
    let kernel = if Avx2::detect().is_some() {
        "avx2"
    } else {
        "one by one"
    };
    for set in sets {
        let rays = read_rays(Path::new(set))?;
        let (origins, ends): (Vec<Ray>, Vec<f32>) = rays.iter().copied().unzip();
        // In lanes, as the renderer makes its packets.
        let lanes: Vec<RayLanes> = origins.chunks(PACKET).map(RayLanes::of).collect();
        let shadow = set.contains("shadow");
        let single = || {
            rays.iter()
                .filter(|(r, t)| match shadow {
                    true => bvh.occluded(r, *t),
                    false => bvh.nearest(r, *t).is_some(),
                })
                .count()
        };
        let recorded = || {
            rays.iter()
                .filter(|(r, t)| bvh.intersect(r, *t, &scene.attributes).is_some())
                .count()
        };
        let packets = || {
            let chunks = lanes.iter().zip(ends.chunks(PACKET));
            chunks
                .map(|(r, t)| match shadow {
                    true => bvh.occluded_packet(r, t).count_ones() as usize,
                    false => bvh
                        .intersect_packet(r, t, &scene.attributes)
                        .iter()
                        .filter(|h| h.is_some())
                        .count(),
                })
                .sum()
        };
        let query = if shadow { "any hit" } else { "closest hit" };
        report(set, rays.len(), reps, single, query)?;
        if !shadow {
            let what = format!("{query}, with shading records");
            report(set, rays.len(), reps, recorded, &what)?;
        }
        let packed = format!("packets of {PACKET}, {kernel}");
        report(
            set,
            rays.len(),
            reps,
            packets,
            &format!("{query}, {packed}"),
        )?;
    }
    Ok(())
}

/// Times `trace` (which counts hits) `reps` times after a warm-up and prints the median
/// and best rates of `n` rays. Fails only if stdout is gone (a closed pipe).
fn report(
    set: &str,
    n: usize,
    reps: usize,
    trace: impl Fn() -> usize,
    what: &str,
) -> Result<(), String> {
    let hits = trace(); // warm-up
    let mut times: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(trace());
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let rays = n as f64;
    writeln!(
        std::io::stdout(),
        "{set}: {n} rays, hit% {:.1}, median {:.2} Mrays/s (best {:.2}), {what}",
        100.0 * hits as f64 / rays.max(1.0),
        rays / times[times.len() / 2] / 1e6,
        rays / times[0] / 1e6,
    )
    .map_err(|e| format!("stdout: {e}"))
}

/// The rays of a dump file, each with the far end of its range; `tnear` moves the origin.
fn read_rays(path: &Path) -> Result<Vec<(Ray, f32)>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() % 32 != 0 {
        return Err(format!(
            "{}: not a whole number of 32-byte rays",
            path.display()
        ));
    }
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    Ok(bytes
        .chunks_exact(32)
        .map(|r| {
            let v: Vec<f32> = r.chunks_exact(4).map(f).collect();
            let dir = Dir3::new(v[4], v[5], v[6]);
            let origin = Point3::new(v[0], v[1], v[2]) + dir * v[3];
            (Ray::new(origin, dir), v[7] - v[3])
        })
        .collect())
}
