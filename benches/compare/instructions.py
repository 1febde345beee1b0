#!/usr/bin/env python3
"""Instructions per ray, penumbra's single-ray queries against Embree 3's, on the same rays.

usage: python3 benches/compare/instructions.py [EVERY]   (from the repository root)

Needs what embree.py needs, and valgrind. Builds and dumps as embree.py does (embree.py's
`prepare`), takes every EVERY-th ray of each set (default 5: 61k of the 307k camera rays),
and counts under callgrind the instructions of every rtcIntersect1 / rtcOccluded1 call of
embree_count.c and of every `Bvh::nearest` / `Bvh::occluded` call of penumbra's
`ray_sets` (`Bvh::nearest` answers what rtcIntersect1 does; `Bvh::intersect`, which adds
the shading record, is counted beside it): inclusive counts over the number of calls.
Embree is counted twice, in its default mode (the anchor) and in its robust, watertight
one (as embree.py times it).
Instruction counts do not move with the host's load, which timings on a shared 2-core
machine do by 10 to 20%; they are not times: a kernel that waits on memory runs fewer
instructions a cycle. Under valgrind
Embree picks its AVX2 kernels (valgrind has no AVX-512), as penumbra's widest are.
Not part of `cargo test`: it takes a few minutes.
"""
import os
import re
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from embree import HERE, SETS, prepare, run  # noqa: E402


def per_call(out_file, function):
    """Instructions per call of `function` in a callgrind output collected only inside it:
    the file's total over the calls its call records count."""
    names, calls, total, callee = {}, 0, None, None
    for line in open(out_file):
        m = re.match(r"^c?fn=\((\d+)\)(?: (.*))?$", line.rstrip("\n"))
        if m:
            if m.group(2) is not None:
                names[m.group(1)] = m.group(2)
            if line.startswith("cfn="):
                callee = names.get(m.group(1))
            continue
        if line.startswith("calls=") and callee == function:
            calls += int(line.split()[0][len("calls="):])
        elif line.startswith("totals:"):
            total = int(line.split()[1])
    if not calls or total is None:
        raise SystemExit(f"{out_file}: no calls of {function} counted")
    return total / calls, calls


def count(cmd, function, work, env=None):
    """Runs `cmd` under callgrind, collecting inside `function` only."""
    out = os.path.join(work, "callgrind.out")
    run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
         f"--toggle-collect={function}", *cmd], env={**os.environ, **(env or {})})
    return per_call(out, function)


def main(work):
    every = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    _, dump, scenes, ray_sets, _ = prepare(work, cli=False)
    counter = os.path.join(work, "embree_count")
    run(["gcc", "-O2", os.path.join(HERE, "embree_count.c"), "-lembree3", "-o", counter])
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo")
                if l.startswith("model name")), "?")
    print(f"{cpu}; every {every}th ray of each set; instructions per ray, one ray at a time")
    print(f"{'set':18} {'rays':>7} {'Embree':>9} {'robust':>9} {'penumbra':>9} {'ratio p/E':>10}"
          f" {'p/robust':>9} {'+records':>9}")
    for scene, name in SETS:
        rays = open(os.path.join(dump, f"{scene}_{name}.rays"), "rb").read()
        subset = os.path.join(work, f"{scene}_{name}.rays")
        with open(subset, "wb") as f:
            f.write(b"".join(rays[i:i + 32] for i in range(0, len(rays), 32 * every)))
        shadow = "shadow" in name
        query = "rtcOccluded1" if shadow else "rtcIntersect1"
        embree, n = count([counter, dump, scene, subset], query, work)
        robust, _ = count([counter, dump, scene, subset], query, work,
                          {"EMBREE_BENCH_ROBUST": "1"})
        ours_cmd = [os.path.abspath(ray_sets), os.path.join(scenes, f"{scene}.toml"), "1", subset]
        query = "occluded" if shadow else "nearest"
        ours, _ = count(ours_cmd, f"penumbra::bvh::Bvh::{query}", work)
        # The closest-hit query with its shading record, the form the renderer calls.
        recorded = "" if shadow else "{:>9.0f}".format(
            count(ours_cmd, "penumbra::bvh::Bvh::intersect", work)[0])
        print(f"{scene + ' ' + name:18} {n:>7} {embree:>9.0f} {robust:>9.0f} {ours:>9.0f} "
              f"{ours / embree:>9.2f}x {ours / robust:>8.2f}x {recorded:>9}")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory(prefix="penumbra-instructions-") as scratch:
        main(scratch)
