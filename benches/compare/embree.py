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
Not part of `cargo test`: it needs Embree and takes a minute.
"""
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


def prepare(work):
    """Builds the harness in `work`, has it dump its scenes and ray sets there, turns them
    into penumbra scenes and builds `ray_sets`; returns the paths of the harness, the dump,
    the scenes and `ray_sets`."""
    harness = os.path.join(work, "embree_bench")
    run(["gcc", "-O3", "-march=native", "-fopenmp", os.path.join(HERE, "embree_bench.c"),
         "-lembree3", "-lm", "-o", harness])
    dump, scenes = os.path.join(work, "dump"), os.path.join(work, "scenes")
    os.makedirs(dump)
    run([harness, "1", "1"], env={**os.environ, "EMBREE_BENCH_DUMP": dump}, cwd=work)
    run([sys.executable, os.path.join(HERE, "embree_scenes.py"), dump, scenes])
    run(["cargo", "build", "--release", "--no-default-features", "--example", "ray_sets"])
    return harness, dump, scenes, os.path.join("target", "release", "examples", "ray_sets")


def main(work):
    """Runs the comparison with its scratch files in `work`."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    harness, dump, scenes, ray_sets = prepare(work)
    env = {**os.environ, "OMP_WAIT_POLICY": "passive", "OMP_NUM_THREADS": "1"}
    # Per set: Embree, Embree robust, penumbra's single rays, the same with shading records,
    # penumbra's packets.
    results = {s: ([], [], [], [], []) for s in SETS}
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


if __name__ == "__main__":
    with tempfile.TemporaryDirectory(prefix="penumbra-embree-") as scratch:
        main(scratch)
