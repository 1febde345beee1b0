//! Criterion: the cost of sample generation, points per second for each sampler, as the
//! integrator draws them (per pixel and pass, a handful of dimensions).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use penumbra::math::Point2Lanes;
use penumbra::sampling::{Effect, PixelSampler, SamplerKind, SamplerPacket, SamplerSetup};
use penumbra::simd::LANES;

/// Pixels and dimensions per iteration: a 64 x 64 tile, eight dimensions each (about what
/// a demo camera path draws: pixel, lens, time, lights, a lobe or two).
const PIXELS: u64 = 64 * 64;
const DIMS: u32 = 8;

fn bench_samplers(c: &mut Criterion) {
    let mut g = c.benchmark_group("sample_points");
    g.throughput(Throughput::Elements(PIXELS * DIMS as u64));
    for (kind, name) in SamplerKind::ALL {
        let setup = SamplerSetup::new(kind, 16, 7);
        let mut pass = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                pass = (pass + 1) % 16;
                let mut sum = 0.0f32;
                for pixel in 0..PIXELS {
                    let s = setup.pixel(pixel, pass);
                    for dim in 0..DIMS {
                        let p = s.get_2d(dim);
                        sum += p.x + p.y;
                    }
                }
                sum
            })
        });
    }
    // The same points drawn a packet of eight pixels at a time, as the camera rays' and
    // their first shadow rays' are: one dimension a call, and all eight in one call.
    let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 7);
    let dims: [(Effect, u32); DIMS as usize] = std::array::from_fn(|d| (Effect::Pixel, d as u32));
    let mut packets = |name: &str, draw: &dyn Fn(&SamplerPacket) -> f32| {
        let mut pass = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                pass = (pass + 1) % 16;
                (0..PIXELS)
                    .step_by(LANES)
                    .map(|first| {
                        let samplers: [PixelSampler; LANES] =
                            std::array::from_fn(|i| setup.pixel(first + i as u64, pass));
                        draw(&SamplerPacket::new(&samplers))
                    })
                    .sum::<f32>()
            })
        });
    };
    let sum = |p: &Point2Lanes| p.x.iter().zip(&p.y).map(|(x, y)| x + y).sum::<f32>();
    packets("jittered_packets", &|packet| {
        dims.iter().map(|&dim| sum(&packet.get([dim])[0])).sum()
    });
    packets("jittered_packets_all_dimensions", &|packet| {
        packet.get(dims).iter().map(sum).sum()
    });
    g.finish();
}

criterion_group!(benches, bench_samplers);
criterion_main!(benches);
