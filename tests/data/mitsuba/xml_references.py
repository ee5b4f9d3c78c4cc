#!/usr/bin/env python3
"""Reference images of Mitsuba 3 scene files, rendered by Mitsuba 3 itself.

    python3 tests/data/mitsuba/xml_references.py SCENE.xml OUT.exr --width W --height H \
        --spp 16384 [--passes 16] [--variant scalar_rgb] [-D name=value ...]

The scene file is rendered as it is, but for its film's size: the `width` and `height` of its
first `<film>` are replaced (the same edit `tests/mitsuba_scenes.rs` makes before tessera reads
it), in a copy written beside it and removed afterwards. `--passes` passes of `--spp / --passes`
samples with seeds 0, 1, … are averaged into OUT.exr; OUT.var.exr holds the variance of that mean
per pixel, estimated from the passes (the reference's own noise). `scalar_rgb` (the default)
weighs samples with Mitsuba's discretised pixel filter, which is the one tessera samples.

Needs: pip install mitsuba numpy.
"""

import argparse
import os
import re
import sys
import time

import numpy as np


def small_film(text, width, height):
    """The scene text with its first film's width and height replaced."""
    start = text.find("<film")
    end = text.find("</film>", start)
    if start < 0 or end < 0:
        sys.exit("the scene has no <film> ... </film> to resize")
    film = text[start:end]
    for name, value in (("width", width), ("height", height)):
        film, n = re.subn(
            r'(<integer\s+name="%s"\s+value=")[^"]*(")' % name, r"\g<1>%d\g<2>" % value, film
        )
        if n != 1:
            sys.exit(f"the film has {n} <integer name=\"{name}\"> (expected 1)")
    return text[:start] + film + text[end:]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("scene")
    p.add_argument("out")
    p.add_argument("--width", type=int, required=True)
    p.add_argument("--height", type=int, required=True)
    p.add_argument("--spp", type=int, default=16384)
    p.add_argument("--passes", type=int, default=16)
    p.add_argument("--variant", default="scalar_rgb")
    p.add_argument("-D", dest="defines", action="append", default=[])
    a = p.parse_args()

    import mitsuba as mi

    mi.set_variant(a.variant)
    params = dict(d.split("=", 1) for d in a.defines)
    text = open(a.scene, encoding="utf-8").read()
    copy = os.path.join(os.path.dirname(os.path.abspath(a.scene)), ".reference-small.xml")
    with open(copy, "w", encoding="utf-8") as f:
        f.write(small_film(text, a.width, a.height))
    try:
        scene = mi.load_file(copy, **params)
    finally:
        os.remove(copy)
    per_pass = a.spp // a.passes
    images = []
    start = time.time()
    for k in range(a.passes):
        images.append(np.array(mi.render(scene, spp=per_pass, seed=k), dtype=np.float64)[..., :3])
    elapsed = time.time() - start
    stack = np.stack(images)
    mean = stack.mean(axis=0)
    var = stack.var(axis=0, ddof=1) / a.passes
    base = a.out[: -len(".exr")] if a.out.endswith(".exr") else a.out
    mi.util.write_bitmap(base + ".exr", mi.TensorXf(mean.astype(np.float32)), write_async=False)
    mi.util.write_bitmap(base + ".var.exr", mi.TensorXf(var.astype(np.float32)), write_async=False)
    samples = a.width * a.height * per_pass * a.passes
    print(
        f"{a.scene}: {a.width}x{a.height} at {per_pass * a.passes} spp ({a.variant}): "
        f"{elapsed:.1f} s, {samples / elapsed / 1e6:.3f} Msamples/s; mean {mean.mean(axis=(0, 1))}"
    )


if __name__ == "__main__":
    main()
