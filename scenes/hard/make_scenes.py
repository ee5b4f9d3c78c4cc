#!/usr/bin/env python3
"""Writes the hard-case scenes of scenes/hard/ (each folder: scene.toml, OBJ, MTL).
Run from this folder: python3 make_scenes.py. Faces are counter-clockwise seen from the side
their normal points to. See README.md for what each scene claims and which test proves it."""
import math, os, re

HERE = os.path.dirname(os.path.abspath(__file__))
CORNELL = os.path.join(HERE, "..", "cornell-box")

def write(folder, files):
    os.makedirs(os.path.join(HERE, folder), exist_ok=True)
    for name, text in files.items():
        with open(os.path.join(HERE, folder, name), "w") as f:
            f.write(text)

def toml(eye, target, vfov, width, height, obj, extra="", up=(0, 1, 0)):
    f = lambda v: "[%s]" % ", ".join(repr(float(x)) for x in v)
    return ("[camera]\neye = %s\ntarget = %s\nup = %s\nvfov = %r\n\n[film]\nwidth = %d\nheight = %d\n\n"
            "[render]\nspp = 64\n%s\n[[mesh]]\nobj = \"%s\"\n" % (f(eye), f(target), f(up), vfov, width, height, extra, obj))

cornell_obj = open(os.path.join(CORNELL, "cornell-box.obj")).read()
cornell_mtl = open(os.path.join(CORNELL, "cornell-box.mtl")).read()

def transform_obj(text, scale, offset):
    out = []
    for line in text.splitlines():
        if line.startswith("v "):
            x, y, z = (float(t) for t in line.split()[1:4])
            out.append("v %.9g %.9g %.9g" % (x * scale + offset, y * scale + offset, z * scale + offset))
        else:
            out.append(line)
    return "\n".join(out) + "\n"

# 1. Tiny bright light: the light quad shrunk to 1/10,000 of its area around its centre, its
#    radiance raised 10,000x so its power is unchanged.
def shrink_light(text, factor=100.0):
    out, in_light = [], False
    for line in text.splitlines():
        if line.startswith("o "):
            in_light = line.strip() == "o light"
        if in_light and line.startswith("v "):
            x, y, z = (float(t) for t in line.split()[1:4])
            cx, cz = 278.0, 279.5
            line = "v %.9g %.9g %.9g" % (cx + (x - cx) / factor, y, cz + (z - cz) / factor)
        out.append(line)
    return "\n".join(out) + "\n"
tiny_mtl = cornell_mtl.replace("Ke 17 12 4", "Ke 170000 120000 40000")
write("tiny-light", {
    "scene.toml": "# The Cornell box with its light shrunk to 1/10,000 of its area, same power.\n" +
        toml((278, 273, -800), (278, 273, 0), 39.3077, 64, 64, "tiny-light.obj"),
    "tiny-light.obj": shrink_light(cornell_obj).replace("mtllib cornell-box.mtl", "mtllib tiny-light.mtl"),
    "tiny-light.mtl": tiny_mtl,
})

# ... and shrunk to 1/100 of its area (radiance x100): the tiny light must agree with this one
# within noise, as the light's size only matters to second order once it is small.
write("small-light", {
    "scene.toml": "# The Cornell box with its light shrunk to 1/100 of its area, same power.\n" +
        toml((278, 273, -800), (278, 273, 0), 39.3077, 64, 64, "small-light.obj"),
    "small-light.obj": shrink_light(cornell_obj, 10.0).replace("mtllib cornell-box.mtl", "mtllib small-light.mtl"),
    "small-light.mtl": cornell_mtl.replace("Ke 17 12 4", "Ke 1700 1200 400"),
})

# 2. Scale and distance: the Cornell box scaled by 1e-3, and translated by 1e6 units.
for folder, scale, offset in (("scaled", 1e-3, 0.0), ("far", 1.0, 1e6)):
    t = lambda v: [c * scale + offset for c in v]
    write(folder, {
        "scene.toml": "# The Cornell box, scaled by %g and translated by %g.\n" % (scale, offset) +
            toml(t((278, 273, -800)), t((278, 273, 0)), 39.3077, 64, 64, folder + ".obj"),
        folder + ".obj": transform_obj(cornell_obj, scale, offset).replace("mtllib cornell-box.mtl", "mtllib %s.mtl" % folder),
        folder + ".mtl": cornell_mtl,
    })
# The untransformed box at the same resolution, to compare with.
write("cornell-64", {
    "scene.toml": "# The Cornell box at 64x64: what tiny-light, scaled and far are compared with.\n" +
        toml((278, 273, -800), (278, 273, 0), 39.3077, 64, 64, "cornell-64.obj"),
    "cornell-64.obj": cornell_obj.replace("mtllib cornell-box.mtl", "mtllib cornell-64.mtl"),
    "cornell-64.mtl": cornell_mtl,
})

# 3. Many lights: a hall lit by 1,024 small downward-facing emissive triangles under its
#    ceiling, radiances over six decades (1e-3 .. 1e3), with pillars casting shadows.
V, F = [], []
def quad(a, b, c, d, m):
    i = len(V) + 1; V.extend([a, b, c, d]); F.append((m, (i, i + 1, i + 2, i + 3)))
def tri(a, b, c, m):
    i = len(V) + 1; V.extend([a, b, c]); F.append((m, (i, i + 1, i + 2)))
W, D, H = 40.0, 40.0, 4.0
quad((0, 0, 0), (0, 0, D), (W, 0, D), (W, 0, 0), "floor")
quad((0, H, 0), (W, H, 0), (W, H, D), (0, H, D), "wall")
quad((0, 0, D), (0, H, D), (W, H, D), (W, 0, D), "wall")
quad((0, 0, 0), (0, H, 0), (0, H, D), (0, 0, D), "wall")
quad((W, 0, 0), (W, 0, D), (W, H, D), (W, H, 0), "wall")
def box(x0, x1, y0, y1, z0, z1, m):
    quad((x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0), m)
    quad((x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0), m)
    quad((x1, y0, z1), (x0, y0, z1), (x0, y1, z1), (x1, y1, z1), m)
    quad((x0, y0, z1), (x0, y0, z0), (x0, y1, z0), (x0, y1, z1), m)
    quad((x1, y0, z0), (x1, y0, z1), (x1, y1, z1), (x1, y1, z0), m)
for k in range(16):
    px, pz = 5 + (k % 4) * 10, 5 + (k // 4) * 10
    box(px - 0.4, px + 0.4, 0, H, pz - 0.4, pz + 0.4, "wall")
y = H - 0.05
for i in range(32):
    for j in range(32):
        x, z = 0.625 + i * 1.25, 0.625 + j * 1.25
        decade = (i * 7 + j * 3) % 7  # 0..6 -> Ke 1e-3 .. 1e3
        tri((x, y, z), (x + 0.3, y, z), (x, y, z + 0.3), "e%d" % decade)
lines = ["# A hall lit by 1,024 emissive triangles whose radiances span six decades.", "mtllib many-lights.mtl"]
lines += ["v %g %g %g" % v for v in V]
cur = None
for m, f in F:
    if m != cur:
        lines.append("usemtl " + m); cur = m
    lines.append("f " + " ".join(str(i) for i in f))
mtl = "newmtl floor\nKd 0.6 0.6 0.6\n\nnewmtl wall\nKd 0.5 0.5 0.5\n\n"
for d in range(7):
    mtl += "newmtl e%d\nKd 0 0 0\nKe %g %g %g\n\n" % (d, 10.0 ** (d - 3), 10.0 ** (d - 3), 10.0 ** (d - 3))
write("many-lights", {
    "scene.toml": "# 1,024 emitters over six decades of power, seen from under the ceiling looking down at\n"
        "# the floor and pillars they light: where the spatial light sampler earns its keep.\n" +
        toml((19.0, 3.8, 21.0), (19.0, 0.0, 21.0), 100.0, 64, 48, "many-lights.obj", 'light_sampler = "spatial"\n', up=(0, 0, 1)),
    "many-lights.obj": "\n".join(lines) + "\n",
    "many-lights.mtl": mtl,
})

# 4. Grazing and thin: a two-sided slab 1e-3 thick, lit and seen at grazing angles, and the same
#    scene with only the slab's top face (a plane) to compare with.
V, F = [], []
t = 1e-3
box(-5, 5, 0, t, -5, 5, "slab")
slab = V[:], F[:]
V, F = [], []
quad((-5, t, -5), (-5, t, 5), (5, t, 5), (5, t, -5), "slab")
plane = V[:], F[:]
for name, (verts, faces) in (("slab", slab), ("plane", plane)):
    V, F = verts[:], faces[:]
    # A large emitter low over the horizon, facing the slab: light arrives at ~6 degrees.
    quad((-30, 0.5, 40), (-30, 6.5, 40), (30, 6.5, 40), (30, 0.5, 40), "light")
    lines = ["# A %s lit and seen at grazing angles." % name, "mtllib grazing.mtl"]
    lines += ["v %.9g %.9g %.9g" % v for v in V]
    cur = None
    for m, f in F:
        if m != cur:
            lines.append("usemtl " + m); cur = m
        lines.append("f " + " ".join(str(i) for i in f))
    write("grazing", {name + ".obj": "\n".join(lines) + "\n"})
write("grazing", {
    "grazing.mtl": "newmtl slab\nKd 0.8 0.8 0.8\n\nnewmtl light\nKd 0 0 0\nKe 5 5 5\n",
    "scene.toml": "# A slab 1e-3 thick, lit and seen at grazing angles: no black or bright seams.\n" +
        toml((0.0, 0.3, -8.0), (0.0, 0.0, 2.0), 8.0, 64, 32, "slab.obj"),
    "plane.toml": "# The slab's top face alone: what the slab must look like.\n" +
        toml((0.0, 0.3, -8.0), (0.0, 0.0, 2.0), 8.0, 64, 32, "plane.obj"),
})

# 5. High albedo: the furnace sphere with rho = 0.99 (expectation Le / (1 - rho) = 100).
furnace_obj = open(os.path.join(HERE, "..", "furnace", "furnace.obj")).read()
write("furnace-099", {
    "scene.toml": "# The white furnace with albedo 0.99: every pixel's expectation is 1 / (1 - 0.99) = 100.\n" +
        toml((0.1, -0.2, 0.05), (1.0, 0.3, 0.6), 90.0, 8, 8, "furnace.obj"),
    "furnace.obj": furnace_obj,
    "furnace.mtl": "newmtl furnace\nKd 0.99 0.99 0.99\nKe 1 1 1\n",
})

# 6. Dynamic range: emitters of radiance 1e6 (small) and 1e-6 (large) over one floor.
V, F = [], []
quad((-10, 0, -10), (-10, 0, 10), (10, 0, 10), (10, 0, -10), "floor")
quad((-4.05, 3, -0.05), (-3.95, 3, -0.05), (-3.95, 3, 0.05), (-4.05, 3, 0.05), "bright")
quad((1, 3, -3), (7, 3, -3), (7, 3, 3), (1, 3, 3), "dim")
# The same geometry three times; a light not in `keep` gets the black, non-emitting material.
for name, keep in (("both", ("floor", "bright", "dim")), ("bright-only", ("floor", "bright")), ("dim-only", ("floor", "dim"))):
    lines = ["# Emitters of radiance 1e6 and 1e-6 over a floor (%s)." % name, "mtllib dynamic-range.mtl"]
    lines += ["v %g %g %g" % v for v in V]
    for m, f in F:
        lines.append("usemtl " + (m if m in keep else "off"))
        lines.append("f " + " ".join(str(i) for i in f))
    write("dynamic-range", {name + ".obj": "\n".join(lines) + "\n",
        name + ".toml": "# Emitters of radiance 1e6 and 1e-6 (%s).\n" % name +
            toml((0.0, 8.0, -12.0), (0.0, 0.0, 0.0), 60.0, 48, 32, name + ".obj", 'light_sampler = "uniform"\n')})
write("dynamic-range", {"dynamic-range.mtl": "newmtl floor\nKd 0.5 0.5 0.5\n\nnewmtl bright\nKd 0 0 0\nKe 1e6 1e6 1e6\n\nnewmtl dim\nKd 0 0 0\nKe 1e-6 1e-6 1e-6\n\nnewmtl off\nKd 0 0 0\n"})

# 7. Degenerate input: zero-area triangles, repeated vertices, a zero-area emitter, next to a
#    valid lit floor. Loads with warnings; renders finite.
write("degenerate", {
    "scene.toml": "# Zero-area triangles, repeated vertices and a zero-area emitter beside valid geometry.\n" +
        toml((0.0, 3.0, -6.0), (0.0, 0.0, 0.0), 50.0, 32, 24, "degenerate.obj"),
    "degenerate.obj": "mtllib degenerate.mtl\nv -5 0 -5\nv -5 0 5\nv 5 0 5\nv 5 0 -5\nusemtl floor\nf 1 2 3 4\n"
        "f 1 1 2\nf 2 2 2\nv 0 1 0\nv 1 1 0\nv 2 1 0\nf 5 6 7\n"
        "v -1 2 -1\nv 1 2 -1\nv 1 2 1\nv -1 2 1\nusemtl light\nf 8 9 10 11\nf 8 8 9\nv 3 2 3\nf 12 12 12\n",
    "degenerate.mtl": "newmtl floor\nKd 0.5 0.5 0.5\n\nnewmtl light\nKd 0 0 0\nKe 10 10 10\n",
})
