#!/usr/bin/env python3
"""Rays per second, tessera's BVH against Mitsuba 3's (llvm_ad_rgb, which traces with Embree), on
the very same rays, side by side in one run, at each size of make_mesh.py's terrains:

    scripts/ray_bench.py --sizes 1e4 1e5 1e6 1e7 [--spp 16] [--rounds 5]
                         [--ray-bench target/release/examples/ray_bench]

Mitsuba makes three sets of rays on the scene of scripts/mesh_bench.py (the same OBJ files):
- camera: one ray per sample, `--spp` per pixel, jittered in the pixel, in pixel order;
- bounce: from each camera ray's hit, a cosine-distributed direction (Mitsuba's spawn_ray
  origin, so both start where Mitsuba would);
- shadow: from each camera ray's hit to a point sampled on the light, a segment.
It writes them to `--work`/SIZE/rays-*.f32 and times its own `ray_intersect_preliminary`
(closest hit; coherent for the camera rays, as its path integrator asks) and `ray_test` (any
hit) on them, the best of `--rounds` after a warm-up. tessera's `ray_bench` example then
traces the same files with its BVH (`closest` and `occluded`), also the best of `--rounds`.
Both use `--threads` threads. The hit counts are printed beside each other: they agree up to
the rays that graze an edge or start on a surface, which the two decide differently.

With `--embree1`, a second table puts tessera on one thread beside Embree 4 tracing the same
files one ray at a time (`rtcIntersect1` / `rtcOccluded1`, through `pip install embreex`, on one
thread, its Python loop included): how much of Mitsuba's lead is Embree's single-ray traversal
and how much its packets.

Needs `pip install mitsuba` and Debian's libllvm19 (DRJIT_LIBLLVM_PATH); build the example
first: `cargo build --release -p tessera-render --example ray_bench`.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from mesh_bench import LLVM, mitsuba_scene  # noqa: E402

SETS = [("camera", "closest"), ("bounce", "closest"), ("shadow", "occluded")]


def mitsuba_side(scene_dir, spp, rounds, threads):
    """Runs in a child process: makes the ray files, times Mitsuba on them, prints JSON."""
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LLVM)
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(threads)
    toml = open(os.path.join(scene_dir, "scene.toml")).read()
    width = int(re.search(r"^width = (\d+)", toml, re.M).group(1))
    height = int(re.search(r"^height = (\d+)", toml, re.M).group(1))
    scene = mi.load_dict(mitsuba_scene(scene_dir, width, height, spp))
    sensor = scene.sensors()[0]

    n = width * height * spp
    index = dr.arange(mi.UInt32, n)
    rng = mi.PCG32(size=n, initstate=index)
    pixel = index // spp
    film = mi.Point2f(mi.Float(pixel % width) + rng.next_float32(), mi.Float(pixel // width) + rng.next_float32())
    camera, _ = sensor.sample_ray(0.0, 0.0, film / mi.Vector2f(width, height), mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(camera)
    hit = dr.compress(si.is_valid())
    si = dr.gather(type(si), si, hit)
    m = dr.width(hit)
    rng2 = mi.PCG32(size=m, initstate=dr.arange(mi.UInt32, m) + n)
    local = mi.warp.square_to_cosine_hemisphere(mi.Point2f(rng2.next_float32(), rng2.next_float32()))
    local.z = dr.select(si.wi.z < 0, -local.z, local.z)
    bounce = si.spawn_ray(si.to_world(local))
    ds, _ = scene.sample_emitter_direction(si, mi.Point2f(rng2.next_float32(), rng2.next_float32()), False)
    towards = si.spawn_ray_to(ds.p)
    dist = dr.norm(towards.d)
    shadow = mi.Ray3f(towards.o, towards.d / dist, dist * (1.0 - 1e-4), 0.0, mi.Color0f())

    out = {}
    for (name, query), ray in zip(SETS, [camera, bounce, shadow]):
        o, d = np.array(ray.o).reshape(3, -1), np.array(ray.d).reshape(3, -1)
        # Mitsuba's unbounded ray ends at the largest float: infinite for tessera.
        maxt = np.broadcast_to(np.array(ray.maxt, dtype=np.float32).reshape(-1), o.shape[1:])
        maxt = np.where(maxt >= np.finfo(np.float32).max, np.float32(np.inf), maxt)
        path = os.path.join(scene_dir, f"rays-{name}.f32")
        np.concatenate([o, d, maxt[None, :]]).T.astype("<f4").tofile(path)
        ray = mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d), mi.Float(np.where(np.isinf(maxt), np.finfo(np.float32).max, maxt)),
                       0.0, mi.Color0f())
        dr.eval(ray)
        best = float("inf")
        for r in range(rounds + 1):
            dr.sync_thread()
            start = time.perf_counter()
            if query == "closest":
                pi = scene.ray_intersect_preliminary(ray, coherent=(name == "camera"))
                valid = pi.is_valid()
                dr.eval(pi.t, valid)
            else:
                valid = scene.ray_test(ray)
                dr.eval(valid)
            dr.sync_thread()
            if r > 0:
                best = min(best, time.perf_counter() - start)
        out[name] = {"rays": dr.width(ray.o), "seconds": best, "hits": int(dr.count(valid)[0]), "path": path}
    print(json.dumps(out))
    sys.stdout.flush()
    os._exit(0)


def read_obj(path):
    """An OBJ's vertex positions and triangles (make_mesh.py writes `v x y z` and `f a b c`)."""
    import numpy as np

    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                faces.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return np.array(vertices, np.float32).reshape(-1, 3), np.array(faces, np.int32).reshape(-1, 3)


def embree1_side(scene_dir, rounds):
    """Runs in a child process: Embree 4 (embreex), one ray at a time on one thread, on the
    ray files; prints JSON."""
    import numpy as np
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    vt, ft = read_obj(os.path.join(scene_dir, "terrain.obj"))
    vl, fl = read_obj(os.path.join(scene_dir, "light.obj"))
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, np.concatenate([vt, vl]), np.concatenate([ft, fl + len(vt)]))
    out = {}
    for name, query in SETS:
        r = np.fromfile(os.path.join(scene_dir, f"rays-{name}.f32"), "<f4").reshape(-1, 7)
        o, d = np.ascontiguousarray(r[:, :3]), np.ascontiguousarray(r[:, 3:6])
        t = np.ascontiguousarray(np.where(np.isinf(r[:, 6]), np.float32(1e30), r[:, 6]).astype(np.float32))
        best = float("inf")
        for k in range(rounds + 1):
            start = time.perf_counter()
            res = scene.run(o, d, dists=t, query="INTERSECT" if query == "closest" else "OCCLUDED")
            if k > 0:
                best = min(best, time.perf_counter() - start)
        hits = int((res >= 0).sum()) if query == "closest" else int((res != -1).sum())
        out[name] = {"rays": len(r), "seconds": best, "hits": hits}
    print(json.dumps(out))
    sys.stdout.flush()
    os._exit(0)


def tessera_side(binary, scene_dir, path, query, threads, rounds):
    line = subprocess.run([binary, os.path.join(scene_dir, "scene.toml"), path, query, str(threads), str(rounds)],
                          capture_output=True, text=True, check=True).stdout
    f = line.split()
    return {"rays": int(f[2]), "seconds": float(f[4]), "hits": int(f[8])}


def child(*args):
    """This script run with `args` in a child process: the JSON of its last line."""
    out = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def print_header(peer):
    header = (f"{'triangles':>10} {'rays':>6} | {'count':>8} | {'Mrays/s':>8} {peer:>8} {'ratio':>6} | "
              f"{'hits':>8} {peer:>8}")
    print(header)
    print("-" * len(header))


def compare(a, size, scene_dir, mitsuba, peer, threads):
    """One row per ray set: tessera on `threads` threads against `peer`'s results."""
    for name, query in SETS:
        t = tessera_side(a.ray_bench, scene_dir, mitsuba[name]["path"], query, threads, a.rounds)
        ours, theirs = t["rays"] / t["seconds"] / 1e6, peer[name]["rays"] / peer[name]["seconds"] / 1e6
        print(f"{size:>10} {name:>6} | {t['rays']:>8} | {ours:>8.2f} {theirs:>8.2f} {ours / theirs:>6.2f} | "
              f"{t['hits']:>8} {peer[name]['hits']:>8}", flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", default=["1e4", "1e5", "1e6", "1e7"])
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--ray-bench", default=os.path.join(HERE, "..", "target", "release", "examples", "ray_bench"))
    ap.add_argument("--work", default="/tmp/tessera-meshes")
    ap.add_argument("--embree1", action="store_true", help="also compare one thread against Embree's single rays")
    ap.add_argument("--mitsuba-child", help=argparse.SUPPRESS)
    ap.add_argument("--embree1-child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.mitsuba_child:
        mitsuba_side(a.mitsuba_child, a.spp, a.rounds, a.threads)
        return
    if a.embree1_child:
        embree1_side(a.embree1_child, a.rounds)
        return
    print(f"{a.spp} camera rays per pixel, {a.threads} threads, best of {a.rounds} rounds")
    print_header("mi")
    measured = []
    for size in a.sizes:
        d = os.path.join(a.work, size)
        if not os.path.exists(os.path.join(d, "scene.toml")):
            subprocess.run([sys.executable, os.path.join(HERE, "make_mesh.py"), "--triangles", str(int(float(size))),
                            d], check=True, stdout=subprocess.DEVNULL)
        m = child("--spp", str(a.spp), "--rounds", str(a.rounds), "--threads", str(a.threads), "--mitsuba-child", d)
        compare(a, size, d, m, m, a.threads)
        measured.append((size, d, m))
    if a.embree1:
        print(f"\none thread each; e1 = Embree 4 one ray at a time (embreex), best of {a.rounds} rounds")
        print_header("e1")
        for size, d, m in measured:
            compare(a, size, d, m, child("--rounds", str(a.rounds), "--embree1-child", d), 1)


if __name__ == "__main__":
    main()
