#!/usr/bin/env python3
"""Render a tessera scene (scene.toml + OBJ/MTL) with Mitsuba 3, as an independent reference.

    pip install mitsuba; apt-get install libllvm19
    DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so \
        python3 tests/data/mitsuba/tessera2mitsuba.py SCENE.toml OUT.exr --spp 4096 [--passes 16] [--max-depth N] [--seed S]

Renders `--passes` passes of `--spp / --passes` samples with seeds seed, seed + 1, … (Mitsuba's
LLVM variant holds a whole pass in memory) and writes their mean; `OUT.var.exr` holds the
variance of that mean per pixel, estimated from the passes (the reference's own noise).

The scene is translated to what tessera models, statement by statement: the pinhole look-at
camera (vertical field of view), a box pixel filter, the independent sampler, the `path`
integrator (max_depth -1 = unbounded with Russian roulette; tessera's --max-depth N is Mitsuba's
max_depth N: both count path segments, the camera ray included), and per MTL material: `Kd` as a
two-sided `diffuse`, `Ke` as a one-sided `area` emitter on the side of the counter-clockwise
normal. Mitsuba's `obj` loader ignores MTL files, so every material's faces are written to an OBJ
of their own (face normals, as tessera shades with the geometric normal).
"""
import argparse
import os
import sys
import tempfile

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib


def parse_mtl(path):
    """name -> {statement: [values]}"""
    materials, current = {}, None
    for line in open(path):
        w = line.split()
        if not w or w[0].startswith("#"):
            continue
        if w[0] == "newmtl":
            current = " ".join(w[1:])
            materials[current] = {}
        elif current is not None:
            materials[current][w[0]] = w[1:]
    return materials


def parse_obj(path):
    """Vertices and the triangles (fan-triangulated) of each material: (verts, {material: [(a, b, c)]}, mtllibs)."""
    verts, faces, mtllibs, current = [], {}, [], None
    for line in open(path):
        w = line.split()
        if not w:
            continue
        if w[0] == "v":
            verts.append(tuple(float(x) for x in w[1:4]))
        elif w[0] == "mtllib":
            mtllibs += w[1:]
        elif w[0] == "usemtl":
            current = " ".join(w[1:])
        elif w[0] == "f":
            idx = []
            for item in w[1:]:
                i = int(item.split("/")[0])
                idx.append(i - 1 if i > 0 else len(verts) + i)
            for k in range(1, len(idx) - 1):
                faces.setdefault(current, []).append((idx[0], idx[k], idx[k + 1]))
    return verts, faces, mtllibs


def floats(values, n=3):
    v = [float(x) for x in values[:n]]
    return v if len(v) == n else v * n


def to_mitsuba(scene_path, workdir, max_depth, spp, seed):
    import mitsuba as mi

    root = os.path.dirname(os.path.abspath(scene_path))
    scene = tomllib.load(open(scene_path, "rb"))
    cam, film = scene["camera"], scene["film"]
    d = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {
            "type": "perspective",
            "fov": cam["vfov"],
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=cam["eye"], target=cam["target"], up=cam["up"]
            ),
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
            "film": {
                "type": "hdrfilm",
                "width": film["width"],
                "height": film["height"],
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
                "component_format": "float32",
            },
        },
    }
    n = 0
    for mesh in scene.get("mesh", []):
        obj_path = os.path.join(root, mesh["obj"])
        verts, faces, mtllibs = parse_obj(obj_path)
        materials = {}
        for lib in mtllibs:
            materials.update(parse_mtl(os.path.join(os.path.dirname(obj_path), lib)))
        for name, tris in faces.items():
            m = materials.get(name, {})
            out = os.path.join(workdir, f"shape{n}.obj")
            used = sorted({i for t in tris for i in t})
            remap = {v: k + 1 for k, v in enumerate(used)}
            with open(out, "w") as f:
                for v in used:
                    f.write("v %r %r %r\n" % verts[v])
                for a, b, c in tris:
                    f.write(f"f {remap[a]} {remap[b]} {remap[c]}\n")
            kd = floats(m["Kd"]) if "Kd" in m else [0.5, 0.5, 0.5]
            shape = {
                "type": "obj",
                "filename": out,
                "face_normals": True,
                "bsdf": {
                    "type": "twosided",
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": kd}},
                },
            }
            ke = floats(m["Ke"]) if "Ke" in m else [0, 0, 0]
            if max(ke) > 0:
                shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": ke}}
            d[f"shape{n}"] = shape
            n += 1
    return d


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene")
    p.add_argument("output")
    p.add_argument("--spp", type=int, default=1024)
    p.add_argument("--passes", type=int, default=1)
    p.add_argument("--max-depth", type=int, default=-1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", default="llvm_ad_rgb")
    a = p.parse_args()
    import mitsuba as mi

    mi.set_variant(a.variant)
    import numpy as np

    per_pass = max(1, a.spp // a.passes)
    with tempfile.TemporaryDirectory() as work:
        scene = mi.load_dict(to_mitsuba(a.scene, work, a.max_depth, per_pass, a.seed))
        images = []
        for k in range(a.passes):
            images.append(np.array(mi.render(scene, spp=per_pass, seed=a.seed + k), dtype=np.float64))
            print(f"pass {k + 1}/{a.passes}", file=sys.stderr, flush=True)
        stack = np.stack(images)
        mean = stack.mean(axis=0)
        mi.util.write_bitmap(a.output, mi.TensorXf(mean.astype(np.float32)), write_async=False)
        if a.passes > 1:
            var = stack.var(axis=0, ddof=1) / a.passes
            base = a.output[:-4] if a.output.endswith(".exr") else a.output
            mi.util.write_bitmap(base + ".var.exr", mi.TensorXf(var.astype(np.float32)), write_async=False)
    print(f"wrote {a.output} ({per_pass * a.passes} spp)")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Dr.Jit's LLVM backend can hang in interpreter shutdown on these machines: leave at once.
    os._exit(0)
