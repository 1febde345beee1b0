#!/usr/bin/env python3
"""Two builds of penumbra side by side: the same render, alternating, so both meet the
machine in the same state.

usage: python3 benches/compare/builds.py OLD NEW ROUNDS SCENE [RENDER FLAGS...]
e.g.   git worktree add /tmp/old e78b0ac && (cd /tmp/old && cargo build --release)
       python3 benches/compare/builds.py /tmp/old/target/release/penumbra \\
           target/release/penumbra 10 scenes/demo.toml --threads 2 --samples 32

Runs `BINARY render SCENE FLAGS` with each binary in turn, ROUNDS times (the first of each
pair alternates, so neither always runs second), and reads the render's own time from
`--stats-json`, which leaves out loading and writing. Prints each build's minimum and
median seconds and the median of the pairs' ratios new / old: on a host whose speed
drifts within minutes, the pairs' ratio is the figure to read. Each image goes to a
temporary folder, which is removed after. Not part of `cargo test`.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile


def render(binary, scene, flags, folder):
    stats = os.path.join(folder, "stats.json")
    out = os.path.join(folder, "out.pfm")
    cmd = [binary, "render", scene, "-o", out, "--stats-json", stats] + flags
    try:
        done = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:
        sys.exit(f"cannot run {binary}: {e.strerror}")
    if done.returncode != 0:
        sys.exit(f"{binary} failed ({done.returncode}): {done.stderr.strip()}")
    with open(stats) as f:
        return json.load(f)["seconds"]


def rounds_arg(text):
    """ROUNDS as a count of at least 1, or the script exits saying why."""
    if not text.isdigit() or int(text) < 1:
        sys.exit(f"ROUNDS must be a whole number of at least 1, not {text!r}")
    return int(text)


def pairs(a, b, rounds, scene, folder):
    """Renders `a` and `b` (each a binary and its flags) in turn, `rounds` times, the first
    of each pair alternating; returns each one's seconds and the pairs' ratios b / a."""
    times = ([], [])
    ratios = []
    for r in range(rounds):
        pair = [0.0, 0.0]
        for i in ((0, 1) if r % 2 == 0 else (1, 0)):
            binary, flags = (a, b)[i]
            pair[i] = render(binary, scene, flags, folder)
            times[i].append(pair[i])
        ratios.append(pair[1] / pair[0])
    return times, ratios


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    old, new, rounds, scene = sys.argv[1], sys.argv[2], rounds_arg(sys.argv[3]), sys.argv[4]
    flags = sys.argv[5:]
    with tempfile.TemporaryDirectory() as folder:
        times, ratios = pairs((old, flags), (new, flags), rounds, scene, folder)
    for name, binary, t in (("old", old, times[0]), ("new", new, times[1])):
        print(f"{name}: minimum {min(t):.3f} s, median {statistics.median(t):.3f} s ({binary})")
    print(f"new / old, median of {rounds} pairs: {statistics.median(ratios):.3f}"
          f" (pairs: {' '.join(f'{x:.3f}' for x in ratios)})")


if __name__ == "__main__":
    main()
