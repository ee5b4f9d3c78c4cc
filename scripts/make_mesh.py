#!/usr/bin/env python3
"""Write a big test scene of any size: a displaced terrain (a grid of hills and ridges with
fine detail, every vertex moved, so no two triangles are coplanar) of about N triangles under
one square area light, as OBJ/MTL plus a tessera scene.toml (and a light.obj the Mitsuba
script of scripts/mesh_bench.py reads too). Deterministic: the same N gives the same bytes.

    scripts/make_mesh.py --triangles 1000000 OUT_DIR

The OBJ is written in row blocks, so memory stays at a few rows of the grid whatever N is.
"""
import argparse
import math
import os

import numpy as np


def height(x, z):
    """The terrain: broad hills, ridges and fine ripples (about 1/50 of the extent)."""
    return (
        0.18 * np.sin(3.1 * x) * np.cos(2.3 * z)
        + 0.07 * np.sin(11.0 * x + 3.0 * z)
        + 0.02 * np.cos(37.0 * z - 5.0 * x)
        + 0.006 * np.sin(151.0 * x) * np.sin(149.0 * z)
    )


def write_terrain(path, n):
    """An n×n grid of quads on [-1, 1]², two triangles each: 2n² triangles."""
    with open(path, "w") as f:
        f.write(f"# tessera scripts/make_mesh.py: displaced terrain, {n}x{n} quads, {2 * n * n} triangles\n")
        f.write("mtllib terrain.mtl\n")
        coords = np.linspace(-1.0, 1.0, n + 1)
        for j in range(n + 1):
            z = np.full(n + 1, coords[j])
            y = height(coords, z)
            rows = np.column_stack([coords, y, z])
            f.write("".join(f"v {a:.7f} {b:.7f} {c:.7f}\n" for a, b, c in rows))
        f.write("usemtl ground\n")
        w = n + 1
        for j in range(n):
            i = np.arange(n)
            a = j * w + i + 1  # OBJ indices count from 1
            b, c, d = a + 1, a + w, a + w + 1
            f.write("".join(f"f {p} {r} {q}\nf {q} {r} {s}\n" for p, q, r, s in zip(a, b, c, d)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--triangles", type=int, required=True, help="about this many triangles")
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--height", type=int, default=256)
    ap.add_argument("out")
    a = ap.parse_args()
    n = max(1, int(round(math.sqrt(a.triangles / 2))))
    os.makedirs(a.out, exist_ok=True)
    write_terrain(os.path.join(a.out, "terrain.obj"), n)
    with open(os.path.join(a.out, "terrain.mtl"), "w") as f:
        f.write("newmtl ground\nKd 0.6 0.6 0.6\n")
    with open(os.path.join(a.out, "light.obj"), "w") as f:
        # A 0.5 × 0.5 square at y = 1.5 facing down (counter-clockwise seen from below).
        f.write("mtllib light.mtl\nv -0.25 1.5 -0.25\nv 0.25 1.5 -0.25\nv 0.25 1.5 0.25\nv -0.25 1.5 0.25\n")
        f.write("usemtl light\nf 1 2 3\nf 1 3 4\n")
    with open(os.path.join(a.out, "light.mtl"), "w") as f:
        f.write("newmtl light\nKd 0 0 0\nKe 20 20 20\n")
    with open(os.path.join(a.out, "scene.toml"), "w") as f:
        f.write(f"""# Written by scripts/make_mesh.py --triangles {a.triangles}: {2 * n * n} triangles.
[camera]
eye = [0.0, 1.1, 2.2]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
vfov = 45.0

[film]
width = {a.width}
height = {a.height}

[render]
spp = 16
seed = 0
light_sampler = "power"

[[mesh]]
obj = "terrain.obj"

[[mesh]]
obj = "light.obj"
""")
    print(f"{a.out}: {2 * n * n} triangles")


if __name__ == "__main__":
    main()
