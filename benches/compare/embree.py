#!/usr/bin/env python3
"""Side by side with Embree 3, one thread each, on exactly the same rays.

usage: python3 benches/compare/embree.py [ROUNDS]        (from the repository root)

Needs `apt-get install libembree-dev gcc`. Builds the C harness (embree_bench.c: Embree's
rtcIntersect1 / rtcOccluded1 over a 448k-triangle scene and a 485-sphere scene), has it dump
its scenes and ray sets, builds penumbra's `ray_sets` example, and then alternates the two,
ROUNDS times (default 3), so both meet the machine in the same state. Embree runs twice a
round: with its default scene flags (the anchor: its fastest, non-watertight, triangle
test) and in its robust mode (RTC_SCENE_FLAG_ROBUST: watertight, as penumbra's test always
is). Prints each run's Mrays/s (medians of 5 repetitions) and the ratio penumbra / Embree
per ray set, for penumbra's single rays (against both Embree modes), for its closest-hit
single rays with their shading records (`Bvh::intersect`, the renderer's call: the point,
normals, uv and material, which rtcIntersect1 leaves to its caller; the single-ray column
times `Bvh::nearest`, which answers what rtcIntersect1 does), and for its packets of
eight consecutive rays (the AVX2 kernel the renderer uses for camera rays), with the hit
shares, which must agree (they check that all traced the same thing). Each ratio is given as
the range over the rounds and, in brackets, the median of the rounds' ratios: on a host
whose speed drifts within minutes, the median pair is the figure to read.
Each round also renders the two camera-only scenes with the CLI on one thread (`penumbra
render --threads 1`, the renderer's `rays_per_second`: its camera rays in packets with
their sampling, hit records and film included), the measure the performance issue first
stated, and divides it by Embree's camera rays of that round.
Not part of `cargo test`: it needs Embree and takes a minute.
"""
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SETS = [("tris", "primary"), ("tris", "diffuse"), ("tris", "shadow"), ("tris", "random"),
        ("spheres", "primary"), ("spheres", "diffuse"), ("spheres", "shadow"), ("spheres", "random")]


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def prepare(work, cli=True):
    """Builds the harness in `work`, has it dump its scenes and ray sets there, turns them
    into penumbra scenes and builds `ray_sets`, and the CLI if `cli` (with its default
    features, as the README's commands build it, so that no other build of it is
    overwritten); returns the paths of the harness, the dump, the scenes, `ray_sets` and
    the CLI (None if not built)."""
    harness = os.path.join(work, "embree_bench")
    run(["gcc", "-O3", "-march=native", "-fopenmp", os.path.join(HERE, "embree_bench.c"),
         "-lembree3", "-lm", "-o", harness])
    dump, scenes = os.path.join(work, "dump"), os.path.join(work, "scenes")
    os.makedirs(dump)
    run([harness, "1", "1"], env={**os.environ, "EMBREE_BENCH_DUMP": dump}, cwd=work)
    run([sys.executable, os.path.join(HERE, "embree_scenes.py"), dump, scenes])
    run(["cargo", "build", "--release", "--no-default-features", "--example", "ray_sets"])
    release = os.path.join("target", "release")
    if cli:
        run(["cargo", "build", "--release", "--bin", "penumbra"])
    return (harness, dump, scenes, os.path.join(release, "examples", "ray_sets"),
            os.path.join(release, "penumbra") if cli else None)


def render_rate(cli, scene, work):
    """The CLI's rays per second rendering `scene` on one thread (every ray a camera ray)."""
    name = os.path.splitext(os.path.basename(scene))[0]
    stats = os.path.join(work, f"{name}.json")
    run([cli, "render", scene, "-o", os.path.join(work, f"{name}.pfm"), "--threads", "1",
         "--stats-json", stats])
    with open(stats) as f:
        return json.load(f)["rays_per_second"] / 1e6


def main(work):
    """Runs the comparison with its scratch files in `work`."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    harness, dump, scenes, ray_sets, cli = prepare(work)
    env = {**os.environ, "OMP_WAIT_POLICY": "passive", "OMP_NUM_THREADS": "1"}
    # Per set: Embree, Embree robust, penumbra's single rays, the same with shading records,
    # penumbra's packets.
    results = {s: ([], [], [], [], []) for s in SETS}
    rendered = {"tris": [], "spheres": []}
    for _ in range(rounds):
        for column, robust in ((0, "0"), (1, "1")):
            out = run([harness, "1", "5"], env={**env, "EMBREE_BENCH_ROBUST": robust}, cwd=work)
            for scene, name, hit, mrays in re.findall(
                    r"^(\w+)\s+(\w+)\s+threads=1 .*hit%=\s*([\d.]+)\s+median\s+[\d.]+s\s+([\d.]+) Mrays/s",
                    out, re.M):
                if (scene, name) in results:
                    results[(scene, name)][column].append((float(mrays), hit))
        for scene in ("tris", "spheres"):
            files = [os.path.join(dump, f"{scene}_{name}.rays") for s, name in SETS if s == scene]
            out = run([ray_sets, os.path.join(scenes, f"{scene}.toml"), "5", *files])
            for path, hit, mrays, what in re.findall(
                    r"^(\S+): \d+ rays, hit% ([\d.]+), median ([\d.]+) Mrays/s[^,]*, (.*)$",
                    out, re.M):
                name = os.path.basename(path)[len(scene) + 1:-len(".rays")]
                column = 4 if "packets" in what else 3 if "records" in what else 2
                results[(scene, name)][column].append((float(mrays), hit))
            rendered[scene].append(render_rate(cli, os.path.join(scenes, f"{scene}.toml"), work))
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"{cpu}, one thread each, {rounds} alternating rounds (Mrays/s, median of 5 each)")
    print(f"{'set':16} {'Embree':>15} {'Embree robust':>15} {'penumbra':>15} {'ratio':>19} "
          f"{'to robust':>19} {'with records':>19} {'packets of 8':>15} {'ratio':>19}"
          f"  hit% E/R/p/packets")
    for s in SETS:
        e, r, p, w, k = results[s]
        fmt = lambda v: " ".join(f"{x:.2f}" for x, _ in v)
        span = lambda v, base=e: "{:.2f}-{:.2f}x ({:.2f})".format(
            *(f([pv / ev for (ev, _), (pv, _) in zip(base, v)])
              for f in (min, max, statistics.median))) if v else "-"
        print(f"{s[0] + ' ' + s[1]:16} {fmt(e):>15} {fmt(r):>15} {fmt(p):>15} {span(p):>19} "
              f"{span(p, r):>19} {span(w):>19} {fmt(k):>15} {span(k):>19}  "
              f"{e[0][1]}/{r[0][1]}/{p[0][1]}/{k[0][1]}")
    print("\nthe renderer on the camera-only scenes (`penumbra render --threads 1`, Mrays/s) "
          "/ Embree's camera rays of the same round")
    for scene, rates in rendered.items():
        ratios = [c / ev for c, (ev, _) in zip(rates, results[(scene, "primary")][0])]
        print(f"{scene:16} {' '.join(f'{c:.2f}' for c in rates):>15} "
              f"{min(ratios):.2f}-{max(ratios):.2f}x ({statistics.median(ratios):.2f})")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory(prefix="penumbra-embree-") as scratch:
        main(scratch)
