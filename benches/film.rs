//! Criterion: the film's per-pass sweep, which adds a pass's samples to the fixed-point sums
//! and gathers the error estimate's moments in the same sweep, on one thread and on two, at
//! the demo's 640 x 480 and at the 256 x 192 of `benches/compare/mitsuba_compare.py`'s scene.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use penumbra::color::Rgb;
use penumbra::film::Film;
use penumbra::sampling::rng::{hash_with, unit_f32};

/// A pass of `pixels` samples spread over a scene's usual range, 0 to 4 per channel.
fn pass(seed: u64, pixels: u32) -> Vec<Rgb> {
    let channel = |i: u64, c: u64| 4.0 * unit_f32(hash_with(seed, 3 * i + c));
    (0..pixels as u64)
        .map(|i| Rgb::new(channel(i, 0), channel(i, 1), channel(i, 2)))
        .collect()
}

fn bench_film(c: &mut Criterion) {
    for (width, height) in [(640, 480), (256, 192)] {
        let mut g = c.benchmark_group(format!("film_add_pass_{width}x{height}"));
        g.throughput(Throughput::Elements((width * height) as u64));
        let passes = [pass(1, width * height), pass(2, width * height)];
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for (estimating, name) in [(true, "estimating"), (false, "whole_pattern")] {
                let mut film = Film::new(width, height)
                    .unwrap()
                    .estimating(estimating)
                    .unwrap();
                let mut k = 0;
                g.bench_function(format!("{name}_{threads}_threads"), |b| {
                    b.iter(|| {
                        k += 1;
                        pool.install(|| film.add_pass(&passes[k % 2]))
                    })
                });
            }
        }
        g.finish();
    }
}

criterion_group!(benches, bench_film);
criterion_main!(benches);
