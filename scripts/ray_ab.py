#!/usr/bin/env python3
"""Two builds of the `ray_bench` example side by side on the same ray files, for a kernel
change: each round runs both (ABBA order, so that drift of a shared machine's speed falls on
both), and the per-round ratio AFTER/BEFORE is summarised by its median and mean ± standard
error. Single runs of one thread spread ±5–15 % here; the ratio of runs side by side is what
can show a change of a few percent.

    scripts/ray_ab.py BEFORE/ray_bench AFTER/ray_bench [--sizes 1e4 1e6] [--sets camera bounce shadow]
                      [--rounds 6] [--threads 1] [--work /tmp/tessera-meshes]

The ray files are those `scripts/ray_bench.py` writes with Mitsuba (`--work`/SIZE/rays-*.f32);
run it once first. Copy a build's `target/release/examples/ray_bench` aside before building the
other.
"""
import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from ray_bench import SETS, tessera_side  # noqa: E402


def run(binary, scene_dir, name, threads):
    """Mrays/s of `binary` on the ray set `name`, the best of 3 passes."""
    query = dict(SETS)[name]
    t = tessera_side(binary, scene_dir, os.path.join(scene_dir, f"rays-{name}.f32"), query, threads, 3)
    return t["rays"] / t["seconds"] / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--sizes", nargs="+", default=["1e4", "1e5", "1e6"])
    ap.add_argument("--sets", nargs="+", default=["camera", "bounce", "shadow"])
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--threads", default="1")
    ap.add_argument("--work", default="/tmp/tessera-meshes")
    a = ap.parse_args()
    print(f"Mrays/s, best of each build over {a.rounds} rounds; after / before per round")
    for size in a.sizes:
        d = os.path.join(a.work, size)
        for name in a.sets:
            ratios, before, after = [], [], []
            for r in range(a.rounds):
                order = [(a.before, before), (a.after, after)]
                for binary, out in order if r % 2 == 0 else order[::-1]:
                    out.append(run(binary, d, name, a.threads))
                ratios.append(after[-1] / before[-1])
            se = statistics.stdev(ratios) / len(ratios) ** 0.5 if len(ratios) > 1 else 0.0
            print(f"{size:>5} {name:6} before {max(before):7.3f} after {max(after):7.3f}   "
                  f"median {statistics.median(ratios):.3f}  mean {statistics.mean(ratios):.3f} ± {se:.3f}", flush=True)


if __name__ == "__main__":
    main()
