#!/usr/bin/env python3
"""The small scenes tests/references.rs compares with independent renderers, one per feature:
a textured floor (tiled), a mirror, a glass sphere, a smooth-normal sphere, a glossy floor under
a small and a large emitter (MIS), and a cut-out (alpha texture). Run from this folder:

    python3 make_scenes.py

Each scene's reference EXR is rendered by tests/data/mitsuba/tessera2mitsuba.py (Mitsuba 3)
or, for the cut-out (Mitsuba's shadow rays ignore opacity) and the glass (Mitsuba renders it
0.15 % darker than Cycles and tessera), tests/data/cycles/tessera2cycles.py (Cycles);
`references.sh` runs them.
"""
import math
import os
import struct
import zlib


def png(path, width, height, rows, channels):
    """Write an 8-bit PNG (rows: lists of bytes per row, top first)."""
    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    color_type = {3: 2, 4: 6}[channels]
    raw = b"".join(b"\x00" + bytes(r) for r in rows)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, color_type, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def write(folder, name, text):
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, name), "w") as f:
        f.write(text)


def toml(eye, target, fov, width=64, height=64, meshes=("scene.obj",)):
    m = "".join(f'[[mesh]]\nobj = "{o}"\n' for o in meshes)
    return (f"[camera]\neye = {list(eye)}\ntarget = {list(target)}\nup = [0.0, 1.0, 0.0]\nvfov = {fov}\n"
            f"[film]\nwidth = {width}\nheight = {height}\n{m}")


class Obj:
    def __init__(self, mtllib):
        self.lines = [f"mtllib {mtllib}"]
        self.v = self.vt = self.vn = 0

    def use(self, material):
        self.lines.append(f"usemtl {material}")

    def quad(self, corners, uvs=None):
        """A quad, counter-clockwise seen from the side its normal faces."""
        base, tbase = self.v, self.vt
        for p in corners:
            self.lines.append("v %r %r %r" % tuple(p))
        self.v += 4
        if uvs:
            for t in uvs:
                self.lines.append("vt %r %r" % tuple(t))
            self.vt += 4
            self.lines.append("f " + " ".join(f"{base + k + 1}/{tbase + k + 1}" for k in range(4)))
        else:
            self.lines.append("f " + " ".join(str(base + k + 1) for k in range(4)))

    def sphere(self, centre, r, rings, segments, normals=False):
        base, nbase = self.v, self.vn
        for i in range(rings + 1):
            th = math.pi * i / rings
            for j in range(segments):
                ph = 2 * math.pi * j / segments
                d = (math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph))
                self.lines.append("v %r %r %r" % tuple(centre[k] + r * d[k] for k in range(3)))
                if normals:
                    self.lines.append("vn %r %r %r" % d)
        count = (rings + 1) * segments
        self.v += count
        if normals:
            self.vn += count

        def at(i, j):
            return i * segments + j % segments + 1

        for i in range(rings):
            for j in range(segments):
                q = [at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]
                if normals:
                    self.lines.append("f " + " ".join(f"{base + k}//{nbase + k}" for k in q))
                else:
                    self.lines.append("f " + " ".join(str(base + k) for k in q))

    def text(self):
        return "\n".join(self.lines) + "\n"


def room(o, floor="floor", back="back", size=2.0, back_uv=False):
    s = size
    o.use(floor)
    o.quad([(-s, 0, -s), (-s, 0, s), (s, 0, s), (s, 0, -s)])
    o.use(back)
    uv = [(0, 0), (2, 0), (2, 2), (0, 2)] if back_uv else None
    o.quad([(-s, 0, s), (-s, 2 * s, s), (s, 2 * s, s), (s, 0, s)][::-1], uv)


def light(o, centre, half, height, material="light"):
    o.use(material)
    x, z = centre
    # Facing down: counter-clockwise seen from below.
    o.quad([(x - half, height, z - half), (x + half, height, z - half), (x + half, height, z + half), (x - half, height, z + half)])


def checker(path, n=8, channels=3, holes=False):
    rows = []
    for y in range(n):
        row = []
        for x in range(n):
            on = (x + y) % 2 == 0
            c = (220, 180, 40) if on else (40, 90, 200)
            row += list(c)
            if channels == 4:
                cx, cy = x - n / 2 + 0.5, y - n / 2 + 0.5
                row.append(0 if (holes and on) else 255)
        rows.append(row)
    png(path, n, n, rows, channels)


def main():
    here = os.path.dirname(os.path.abspath(__file__))

    # Textured: a checker floor tiled three times (texture coordinates outside [0, 1]).
    d = os.path.join(here, "textured")
    o = Obj("m.mtl")
    o.use("checker")
    o.quad([(-2, 0, -2), (-2, 0, 2), (2, 0, 2), (2, 0, -2)], [(0, 0), (0, 3), (3, 3), (3, 0)])
    light(o, (0.0, 0.5), 0.6, 2.5)
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl checker\nKd 1 1 1\nmap_Kd checker.png\nnewmtl light\nKd 0 0 0\nKe 6 6 6\n")
    checker(os.path.join(d, "checker.png"))
    write(d, "scene.toml", toml((0.0, 1.6, -2.6), (0.0, 0.0, 0.4), 45.0))

    # Mirror: a mirror leaning toward the camera, reflecting the floor, a red block and the
    # light.
    d = os.path.join(here, "mirror")
    o = Obj("m.mtl")
    room(o)
    o.use("mirror")
    o.quad([(-1.2, 0.05, 1.5), (-1.2, 1.7, 0.9), (0.9, 1.7, 0.9), (0.9, 0.05, 1.5)])
    o.use("red")
    o.quad([(0.3, 0.001, -0.6), (0.3, 0.001, 0.0), (0.9, 0.001, 0.0), (0.9, 0.001, -0.6)])
    o.quad([(0.3, 0.6, -0.6), (0.9, 0.6, -0.6), (0.9, 0.6, 0.0), (0.3, 0.6, 0.0)])
    light(o, (0.0, -0.5), 0.5, 3.0)
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl floor\nKd 0.6 0.6 0.6\nnewmtl back\nKd 0.3 0.5 0.3\nnewmtl mirror\nKd 0 0 0\nKs 0.9 0.9 0.9\nillum 5\n"
          "newmtl red\nKd 0.7 0.1 0.1\nnewmtl light\nKd 0 0 0\nKe 8 8 8\n")
    write(d, "scene.toml", toml((0.3, 1.2, -2.4), (-0.2, 0.6, 1.0), 50.0))

    # Glass: a sphere of glass before a checkered wall.
    d = os.path.join(here, "glass")
    o = Obj("m.mtl")
    room(o, back_uv=True)
    o.use("glass")
    o.sphere((0.0, 0.6, 0.2), 0.55, 32, 64)
    light(o, (0.0, -0.8), 0.6, 3.2)
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl floor\nKd 0.6 0.6 0.6\nnewmtl back\nKd 1 1 1\nmap_Kd checker.png\nnewmtl glass\nNi 1.5\nillum 7\n"
          "newmtl light\nKd 0 0 0\nKe 8 8 8\n")
    checker(os.path.join(d, "checker.png"))
    write(d, "scene.toml", toml((0.0, 0.9, -2.2), (0.0, 0.6, 0.5), 40.0))

    # Smooth: a coarse sphere shaded with its vertex normals.
    d = os.path.join(here, "smooth")
    o = Obj("m.mtl")
    room(o)
    o.use("ball")
    o.sphere((0.0, 0.7, 0.3), 0.65, 8, 12, normals=True)
    light(o, (-0.6, -0.6), 0.4, 2.8)
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl floor\nKd 0.6 0.6 0.6\nnewmtl back\nKd 0.5 0.5 0.6\nnewmtl ball\nKd 0.8 0.6 0.3\n"
          "newmtl light\nKd 0 0 0\nKe 10 10 10\n")
    write(d, "scene.toml", toml((0.0, 1.0, -2.2), (0.0, 0.6, 0.3), 40.0))

    # Glossy: a glossy floor reflecting a small bright and a large dim emitter (Veach's case
    # for MIS: each strategy is poor for one of them).
    d = os.path.join(here, "glossy")
    o = Obj("m.mtl")
    o.use("floor")
    o.quad([(-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3)])
    # Both face −z, toward the camera and the floor before them.
    o.use("small")
    o.quad([(-0.7, 1.0, 1.5), (-0.9, 1.0, 1.5), (-0.9, 1.2, 1.5), (-0.7, 1.2, 1.5)])
    o.use("large")
    o.quad([(1.3, 0.6, 1.5), (0.3, 0.6, 1.5), (0.3, 1.6, 1.5), (1.3, 1.6, 1.5)])
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl floor\nKd 0.05 0.05 0.05\nKs 0.6 0.6 0.6\nNs 300\nillum 2\n"
          "newmtl small\nKd 0 0 0\nKe 400 400 400\nnewmtl large\nKd 0 0 0\nKe 2 2 2\n")
    write(d, "scene.toml", toml((0.0, 0.5, -2.0), (0.0, 0.2, 1.0), 40.0))

    # Cut-out: a board with holes (an alpha texture) casting a dappled shadow.
    d = os.path.join(here, "cutout")
    o = Obj("m.mtl")
    room(o)
    o.use("board")
    o.quad([(-0.8, 0.3, 0.2), (-0.8, 1.5, 0.6), (0.8, 1.5, 0.6), (0.8, 0.3, 0.2)], [(0, 0), (0, 1), (1, 1), (1, 0)])
    light(o, (0.0, -0.9), 0.4, 3.0)
    write(d, "scene.obj", o.text())
    write(d, "m.mtl", "newmtl floor\nKd 0.6 0.6 0.6\nnewmtl back\nKd 0.6 0.6 0.6\nnewmtl board\nKd 0.8 0.3 0.2\nmap_d holes.png\n"
          "newmtl light\nKd 0 0 0\nKe 8 8 8\n")
    checker(os.path.join(d, "holes.png"), n=6, channels=4, holes=True)
    write(d, "scene.toml", toml((0.0, 1.0, -2.4), (0.0, 0.8, 0.5), 45.0))


if __name__ == "__main__":
    main()
