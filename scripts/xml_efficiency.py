#!/usr/bin/env python3
"""Efficiency against Mitsuba 3 on the shipped Mitsuba scenes, side by side in one run: each
renderer renders the same XML (at the film size of tests/mitsuba_scenes.rs) and its error
against the 16,384-spp Mitsuba reference of tests/data/references is measured;
efficiency = 1 / (MSE · seconds), which a Monte Carlo estimator keeps at any spp, so the ratio of
two efficiencies is the ratio of the times they need for the same error (equal-time efficiency).

    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so \\
        scripts/xml_efficiency.py [--spp 256] [--rounds 3] [--tessera target/release/tessera] [SCENE ...]

tessera: `tessera bench` (render time on all cores, the scene already loaded), Sobol and
independent samplers. Mitsuba: `llvm_ad_rgb` on all cores, its first render (the JIT compiling
its kernels) not timed; its pixel filter is the continuous one (the reference's, `scalar_rgb`,
is Mitsuba's discretised table: a difference far below these renders' noise). Rounds alternate
between the two so that drift of a shared machine's speed falls on both; the median counts.
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(ROOT, "tests", "data", "mitsuba"))
from xml_references import small_film  # noqa: E402

SCENES = {
    "veach-mis": (128, 72),
    "cornell-box": (64, 64),
    "veach-bidir": (64, 64),
    "staircase2": (128, 72),
    "spaceship-cockpit": (128, 72),
    "veach-ajar": (128, 72),
}


def tessera(binary, scene, reference, spp):
    out = subprocess.run(
        [binary, "bench", scene, "--reference", reference, "--spp", str(spp)],
        capture_output=True, text=True, check=True,
    ).stdout
    rows = {}
    for line in out.splitlines():
        w = line.split()
        if w and w[0] in ("independent", "sobol"):
            rows[w[0]] = (float(w[1]), float(w[5]), float(w[6]))  # seconds, RMSE, efficiency
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--tessera", default=os.path.join(ROOT, "target", "release", "tessera"))
    a = ap.parse_args()
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    print(f"{'scene':<12} {'renderer':<20} {'seconds':>8} {'RMSE':>9} {'efficiency':>11} {'ratio':>6}")
    for name in a.scenes:
        width, height = SCENES[name]
        path = os.path.join(ROOT, "scenes", "mitsuba", name, "scene.xml")
        reference = os.path.join(ROOT, "tests", "data", "references", f"mitsuba-{name}-mitsuba3.exr")
        ref = np.array(mi.Bitmap(reference), dtype=np.float64)[..., :3]
        copy = os.path.join(os.path.dirname(path), ".efficiency-small.xml")
        with open(path, encoding="utf-8") as f:
            text = small_film(f.read(), width, height)
        with open(copy, "w", encoding="utf-8") as f:
            f.write(text)
        try:
            scene = mi.load_file(copy)

            def mitsuba(seed):
                start = time.perf_counter()
                img = mi.render(scene, spp=a.spp, seed=seed)
                dr.eval(img)
                dr.sync_thread()
                secs = time.perf_counter() - start
                mse = float(np.mean((np.array(img, dtype=np.float64)[..., :3] - ref) ** 2))
                return secs, mse ** 0.5, 1.0 / (mse * secs)

            mitsuba(1000)  # JIT warm-up
            results = {"mitsuba llvm_ad_rgb": [], "tessera sobol": [], "tessera independent": []}
            for k in range(a.rounds):
                results["mitsuba llvm_ad_rgb"].append(mitsuba(k))
                for sampler, row in tessera(a.tessera, copy, reference, a.spp).items():
                    results[f"tessera {sampler}"].append(row)
        finally:
            os.remove(copy)
        base = statistics.median(r[2] for r in results["mitsuba llvm_ad_rgb"])
        for renderer, rows in results.items():
            secs = statistics.median(r[0] for r in rows)
            rmse = statistics.median(r[1] for r in rows)
            eff = statistics.median(r[2] for r in rows)
            print(f"{name:<12} {renderer:<20} {secs:>8.3f} {rmse:>9.5f} {eff:>11.0f} {eff / base:>6.2f}")


if __name__ == "__main__":
    main()
