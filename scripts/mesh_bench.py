#!/usr/bin/env python3
"""tessera against Mitsuba 3 (llvm_ad_rgb) on the same big OBJ scenes, side by side in one run:
load + BVH build seconds, peak resident memory after loading (and per triangle, over the
process's own before loading), and speed of a direct-light render (max depth 2: a camera ray,
one emitter sample with its shadow ray and one BSDF-sampled ray for MIS per sample, on both).

    scripts/mesh_bench.py --sizes 1e4 1e5 1e6 1e7 --spp 16 [--tessera target/release/tessera]

Scenes come from scripts/make_mesh.py (written once into --work). Mitsuba counts no rays, so
its Mrays/s ("mi*") is derived: tessera counts every ray it traces (the camera ray and, at a hit,
the shadow ray and the BSDF-sampled ray), and Mitsuba's path integrator at max depth 2 traces
the same rays per sample, so mi* is Mitsuba's Msamples/s times tessera's rays per sample. For
rays per second measured directly on identical rays, see scripts/ray_bench.py. Needs `pip
install mitsuba` and Debian's libllvm19 (DRJIT_LIBLLVM_PATH).
"""
import argparse
import json
import os
import re
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
LLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"


def peak_rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def mitsuba_scene(scene_dir, width, height, spp):
    """The scene of make_mesh.py as Mitsuba 3 sees it: the same OBJ files, camera and light."""
    import mitsuba as mi

    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 2},
        "sensor": {
            "type": "perspective",
            "fov": 45.0,
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=[0, 1.1, 2.2], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}},
            "sampler": {"type": "independent", "sample_count": spp},
        },
        "terrain": {
            "type": "obj",
            "filename": os.path.join(scene_dir, "terrain.obj"),
            "face_normals": True,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6, 0.6, 0.6]}},
        },
        "light": {
            "type": "obj",
            "filename": os.path.join(scene_dir, "light.obj"),
            "face_normals": True,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0, 0, 0]}},
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [20, 20, 20]}},
        },
    }


def mitsuba_side(scene_dir, spp):
    """Runs in a child process: load, render twice (JIT warm-up, then timed), print JSON."""
    import time

    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM)
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    toml = open(os.path.join(scene_dir, "scene.toml")).read()
    width = int(re.search(r"^width = (\d+)", toml, re.M).group(1))
    height = int(re.search(r"^height = (\d+)", toml, re.M).group(1))
    before = peak_rss()
    start = time.perf_counter()
    scene = mi.load_dict(mitsuba_scene(scene_dir, width, height, spp))
    loaded = time.perf_counter() - start
    after = peak_rss()
    img = mi.render(scene, spp=spp, seed=1)
    dr.eval(img)
    dr.sync_thread()
    start = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=2)
    dr.eval(img)
    dr.sync_thread()
    secs = time.perf_counter() - start
    print(json.dumps({
        "load_s": loaded,
        "peak_before": before,
        "peak_after_load": after,
        "msamples_s": width * height * spp / secs / 1e6,
        "triangles": scene.shapes()[0].face_count() + scene.shapes()[1].face_count(),
    }))
    sys.stdout.flush()
    os._exit(0)


def tessera_side(binary, scene_dir, spp, threads):
    out = subprocess.run(
        [binary, "bench", os.path.join(scene_dir, "scene.toml"), "--spp", str(spp), "--sampler", "independent",
         "--max-depth", "2", "--mis", "on", "--threads", str(threads)],
        capture_output=True, text=True, check=True,
    ).stdout
    load = re.search(r"^load ([\d.]+) s \(read \+ parse ([\d.]+) s, normals \+ emitters \+ BVH ([\d.]+) s\), "
                     r"peak resident ([\d.]+) MB \(([\d.]+) MB before loading\)", out, re.M)
    tris = int(re.search(r"(\d+) triangles", out).group(1))
    row = next(l.split() for l in out.splitlines() if l.startswith("independent"))
    return {
        "load_s": float(load.group(1)),
        "parse_s": float(load.group(2)),
        "build_s": float(load.group(3)),
        "peak_after_load": float(load.group(4)) * 1e6,
        "peak_before": float(load.group(5)) * 1e6,
        "msamples_s": float(row[2]),
        "mrays_s": float(row[3]),
        "triangles": tris,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", default=["1e4", "1e5", "1e6", "1e7"])
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--tessera", default=os.path.join(HERE, "..", "target", "release", "tessera"))
    ap.add_argument("--work", default="/tmp/tessera-meshes")
    ap.add_argument("--mitsuba-child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.mitsuba_child:
        mitsuba_side(a.mitsuba_child, a.spp)
        return
    header = (f"{'triangles':>10} | {'load s':>7} {'mi':>7} | {'peak MB':>8} {'mi':>8} | "
              f"{'B/tri':>6} {'mi':>6} | {'Msamples/s':>10} {'mi':>6} | {'Mrays/s':>7} {'mi*':>6}")
    print(f"max depth 2, {a.spp} spp, {a.threads} threads; mi* = Mitsuba's Msamples/s x tessera's rays per sample")
    print(header)
    print("-" * len(header))
    for size in a.sizes:
        n = int(float(size))
        d = os.path.join(a.work, size)
        if not os.path.exists(os.path.join(d, "scene.toml")):
            subprocess.run([sys.executable, os.path.join(HERE, "make_mesh.py"), "--triangles", str(n), d],
                           check=True, stdout=subprocess.DEVNULL)
        t = tessera_side(a.tessera, d, a.spp, a.threads)
        m = json.loads(subprocess.run([sys.executable, __file__, "--spp", str(a.spp), "--mitsuba-child", d],
                                      capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1])
        per_tri = lambda r: (r["peak_after_load"] - r["peak_before"]) / t["triangles"]
        rays_per_sample = t["mrays_s"] / t["msamples_s"]
        print(f"{t['triangles']:>10} | {t['load_s']:>7.2f} {m['load_s']:>7.2f} | "
              f"{t['peak_after_load'] / 1e6:>8.0f} {m['peak_after_load'] / 1e6:>8.0f} | "
              f"{per_tri(t):>6.0f} {per_tri(m):>6.0f} | {t['msamples_s']:>10.3f} {m['msamples_s']:>6.3f} | "
              f"{t['mrays_s']:>7.2f} {m['msamples_s'] * rays_per_sample:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
