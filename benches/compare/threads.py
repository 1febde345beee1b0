#!/usr/bin/env python3
"""One build of penumbra on one thread and on two, side by side: the 2-thread speed-up read
off pairs of renders, so that both runs of a pair meet the machine in the same state.

usage: python3 benches/compare/threads.py BINARY ROUNDS SCENE [RENDER FLAGS...]
e.g.   python3 benches/compare/threads.py target/release/penumbra 16 scenes/demo.toml \\
           --samples 9

Runs `BINARY render SCENE FLAGS --threads 1` and `... --threads 2` in turn, ROUNDS times
(the first of each pair alternates), and reads each render's own time from `--stats-json`,
as `builds.py` does. Prints each thread count's minimum and median seconds, the ratio of
the minimums and the median of the pairs' ratios (one thread / two): on a host whose speed
drifts within minutes, the pairs' median is the figure to read. Not part of `cargo test`.
"""
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from builds import pairs, rounds_arg  # noqa: E402


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    binary, rounds, scene = sys.argv[1], rounds_arg(sys.argv[2]), sys.argv[3]
    flags = sys.argv[4:]
    if "--threads" in flags:
        sys.exit("the thread counts are this script's to set: leave out --threads")
    one, two = (binary, flags + ["--threads", "1"]), (binary, flags + ["--threads", "2"])
    with tempfile.TemporaryDirectory() as folder:
        # Ratios of the second over the first: one thread's time over two's.
        (t2, t1), ratios = pairs(two, one, rounds, scene, folder)
    for threads, t in ((1, t1), (2, t2)):
        print(f"{threads} thread(s): minimum {min(t):.3f} s, median {statistics.median(t):.3f} s")
    print(f"speed-up of the minimums {min(t1) / min(t2):.3f}; median of "
          f"{rounds} pairs {statistics.median(ratios):.3f}"
          f" (pairs: {' '.join(f'{x:.3f}' for x in ratios)})")


if __name__ == "__main__":
    main()
