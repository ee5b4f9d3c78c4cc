#!/usr/bin/env python3
"""Compare two tessera builds side by side: `tessera bench` with the same arguments, run by each
build in turn (ABBA order, so drift of the shared machine's speed cancels), N rounds. Prints each
run and, per column of the bench's table, the mean and median of the per-round ratio AFTER/BEFORE
with its standard error.

    scripts/ab.py --rounds 15 BEFORE_BINARY AFTER_BINARY -- --reference REF.exr --spp 256 --sampler sobol
"""
import argparse
import statistics
import subprocess
import sys


def bench(binary, args):
    out = subprocess.run([binary, "bench", *args], capture_output=True, text=True, check=True).stdout
    lines = [l.split() for l in out.splitlines()]
    header = next(l for l in lines if l and l[0] == "sampler")
    rows = [l for l in lines if l and l[0] in ("sobol", "independent")]
    return {(r[0], h): float(v) for r in rows for h, v in zip(header[1:], r[1:])}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rounds", type=int, default=15)
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("bench_args", nargs=argparse.REMAINDER)
    a = p.parse_args()
    args = [x for x in a.bench_args if x != "--"]
    ratios = {}
    for r in range(a.rounds):
        order = [("before", a.before), ("after", a.after)]
        if r % 2:
            order.reverse()
        got = {name: bench(b, args) for name, b in order}
        line = []
        for key in got["before"]:
            ratio = got["after"][key] / got["before"][key]
            ratios.setdefault(key, []).append(ratio)
            if key[1] in ("Msamples/s", "efficiency", "eff_nolight"):
                line.append(f"{key[0]} {key[1]} {got['before'][key]:.4g} → {got['after'][key]:.4g}")
        print(f"round {r + 1}: " + "; ".join(line), flush=True)
    print("after / before, per round:")
    for key, v in ratios.items():
        mean = statistics.mean(v)
        se = statistics.stdev(v) / len(v) ** 0.5 if len(v) > 1 else 0.0
        print(f"  {key[0]:<12} {key[1]:<12} mean {100 * (mean - 1):+6.2f} ± {100 * se:.2f} %   median {100 * (statistics.median(v) - 1):+6.2f} %")


if __name__ == "__main__":
    sys.exit(main())
