#!/usr/bin/env python3
"""Where a render's time goes: `perf record` on `tessera bench` with the given arguments, and the
render's samples (the load's left out) split into traversal, triangle tests, sample numbers,
light choice, BSDFs, the path loop and the film, as docs/performance.md reports them.

    cargo build --release -p tessera --features tessera-render/profile-split
    scripts/profile_split.py [--tessera target/release/tessera] -- SCENE.toml --spp 64 [bench args]

The `profile-split` feature keeps the triangle test, the sample streams, the shading point,
direct lighting and BSDF sampling out of line (same bits, a little slower), so that each shows
as a function of its own; in a normal build they are inlined into the traversal and the path
loop. Needs `perf` (software cpu-clock sampling is enough).
"""
import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))

# (share, symbol patterns): a symbol counts for the first share it matches.
SHARES = [
    ("traversal, closest hit (camera, bounce rays)", [r"Bvh::closest", r"Scene::closest", r"FnMut<A> for &F>::call_mut"]),
    ("traversal, any hit (shadow rays)", [r"Bvh::occluded", r"Scene::occluded"]),
    ("triangle tests", [r"TriangleBlock::intersect", r"Triangle::intersect"]),
    ("sample numbers (Sobol, Owen scrambles)", [r"sampler::Sampler"]),
    ("light choice, emitter sampling, MIS", [r"estimate_direct", r"LightSampler", r"light::", r"power_heuristic"]),
    ("BSDF evaluation and sampling", [r"Bsdf::", r"material::", r"sincosf", r"libm::"]),
    ("path loop, shading points", [r"integrator::", r"SurfacePoint", r"Scene::emitted", r"Scene::material"]),
    ("camera rays and film sums", [r"sums_of_tile", r"filter::", r"camera::", r"film::", r"stats::"]),
]
# The load: reading the scene and building the BVH (the kernel's samples are left out too).
LOAD = [r"sah::", r"collapse::", r"obj::", r"node8::from_cwbvh", r"TriangleBlock::(bounds|new)", r"mem(move|cpy|set)", r"scene::",
        r"mitsuba::", r"ploc", r"alloc", r"malloc", r"free", r"dec2flt", r"memchr", r"memcmp", r"str::"]


def split(report):
    """{share: percent of the render's samples} and the other symbols, from `perf report`."""
    shares, other = collections.Counter(), []
    for line in report.splitlines():
        m = re.match(r"\s+([0-9.]+)%\s+\S+\s+\S+\s+\[(.)\]\s+(.*)", line)
        if not m:
            continue
        pct, kernel, sym = float(m.group(1)), m.group(2) == "k", m.group(3)
        if kernel:
            continue
        share = next((s for s, pats in SHARES if any(re.search(p, sym) for p in pats)), None)
        if share:
            shares[share] += pct
        elif not any(re.search(p, sym) for p in LOAD):
            other.append((pct, sym))
    total = sum(shares.values()) + sum(p for p, _ in other)
    return {s: 100 * shares[s] / total for s, _ in SHARES}, 100 * sum(p for p, _ in other) / total, other


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--tessera", default=os.path.join(HERE, "..", "target", "release", "tessera"))
    ap.add_argument("bench_args", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    args = [x for x in a.bench_args if x != "--"]
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        bench = subprocess.run(["perf", "record", "-q", "-o", data, a.tessera, "bench", *args],
                               capture_output=True, text=True)
        if bench.returncode != 0:
            sys.exit(f"perf record / tessera bench failed:\n{bench.stderr}")
        report = subprocess.run(["perf", "report", "-i", data, "--no-children", "--stdio", "--sort",
                                 "comm,dso,sym"], capture_output=True, text=True, check=True).stdout
    shares, other, rest = split(report)
    print(f"tessera bench {' '.join(args)}: share of the render's samples (the load left out)")
    for s, pct in shares.items():
        print(f"  {s:46} {pct:5.1f} %")
    print(f"  {'other':46} {other:5.1f} %")
    for pct, sym in sorted(rest, reverse=True)[:5]:
        print(f"      other: {pct:5.2f} % {sym[:90]}")


if __name__ == "__main__":
    main()
