#!/usr/bin/env python3
"""Raw speed per sample, tessera against Mitsuba 3 (llvm_ad_rgb), side by side in one run on the
same scene (default: the Cornell box): Msamples/s of full paths (unbounded depth, Russian
roulette; a sample is one camera path) on all cores, rounds alternating between the two so that
drift of a shared machine's speed falls on both.

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so \\
        scripts/cornell_speed.py [SCENE.toml] [--spp 64] [--rounds 5] [--tessera target/release/tessera]

Mitsuba renders the scene as tests/data/mitsuba/tessera2mitsuba.py translates it; its first
render (the JIT compiling its kernel) is not timed. tessera runs `tessera bench --sampler
independent` (the sampler Mitsuba's `independent` matches) and `--sampler sobol`.
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")


def tessera(binary, scene, spp, sampler):
    out = subprocess.run([binary, "bench", scene, "--spp", str(spp), "--sampler", sampler],
                         capture_output=True, text=True, check=True).stdout
    row = next(l.split() for l in out.splitlines() if l.startswith(sampler))
    return float(row[2])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", nargs="?", default=os.path.join(ROOT, "scenes", "cornell-box", "scene.toml"))
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--tessera", default=os.path.join(ROOT, "target", "release", "tessera"))
    a = ap.parse_args()
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    sys.path.insert(0, os.path.join(ROOT, "tests", "data", "mitsuba"))
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    import tessera2mitsuba

    work = tempfile.mkdtemp()
    scene = mi.load_dict(tessera2mitsuba.to_mitsuba(a.scene, work, -1, a.spp, 0))
    w, h = scene.sensors()[0].film().crop_size()

    def mitsuba(seed):
        start = time.perf_counter()
        img = mi.render(scene, spp=a.spp, seed=seed)
        dr.eval(img)
        dr.sync_thread()
        return w * h * a.spp / (time.perf_counter() - start) / 1e6

    mitsuba(1000)  # JIT warm-up
    rows = {"mitsuba": [], "independent": [], "sobol": []}
    for r in range(a.rounds):
        rows["mitsuba"].append(mitsuba(r))
        rows["independent"].append(tessera(a.tessera, a.scene, a.spp, "independent"))
        rows["sobol"].append(tessera(a.tessera, a.scene, a.spp, "sobol"))
        print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1]:.3f}" for k, v in rows.items()), flush=True)
    m = statistics.median(rows["mitsuba"])
    print(f"{os.path.basename(os.path.dirname(a.scene))} {w}x{h}, {a.spp} spp, {os.cpu_count()} cores; "
          f"median Msamples/s of {a.rounds} rounds:")
    for k, v in rows.items():
        med = statistics.median(v)
        print(f"  {k:<22} {med:7.3f}   ({med / m:.2f}x Mitsuba)")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
