#!/usr/bin/env python3
"""Compare tessera renders with a reference, region by region (the material each pixel shows,
from `cargo run --release -p tessera-render --example region_mask -- SCENE.toml OUT.mask`).

    scripts/compare_regions.py SCENE.mask REF.exr [--ref-var REF.var.exr] RENDER.exr [RENDER.exr ...]

For every region: the relative difference of the region's mean (render − reference) / reference
per render, and pooled over the renders, with z = difference / standard error (tessera's own
variance channels, plus the reference's variance if given). Reads EXRs with Mitsuba's Bitmap.
"""
import argparse
import os
import sys

import numpy as np


def channels(path, mi):
    """name -> 2D array, for every channel of the EXR."""
    b = mi.Bitmap(path)
    out = {}
    for layer, img in b.split():
        arr = np.array(img).astype(np.float64)
        names = [f.name for f in img.struct_()]
        for k, n in enumerate(names):
            full = n if layer == "<root>" else f"{layer}.{n}"
            out[full] = arr[..., k] if arr.ndim == 3 else arr
    return out


def rgb(ch, prefix=""):
    return np.stack([ch[prefix + c] for c in "RGB"], axis=-1)


def main():
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    p = argparse.ArgumentParser()
    p.add_argument("mask")
    p.add_argument("reference")
    p.add_argument("--ref-var")
    p.add_argument("renders", nargs="+")
    a = p.parse_args()
    ref = rgb(channels(a.reference, mi))
    h, w = ref.shape[:2]
    mask = np.fromfile(a.mask, dtype=np.uint8).reshape(h, w)
    names = {}
    names_file = a.mask + ".names"
    if os.path.exists(names_file):
        for line in open(names_file):
            i, n = line.split(maxsplit=1)
            names[int(i)] = n.strip()
    ref_var = rgb(channels(a.ref_var, mi)) if a.ref_var else np.zeros_like(ref)
    regions = {}
    for i in sorted(set(mask.flatten()) - {255}):
        regions.setdefault(names.get(int(i), str(i)), []).append(int(i))
    pooled = {r: [0.0, 0.0, 0.0] for r in regions}
    for path in a.renders:
        ch = channels(path, mi)
        image = rgb(ch)
        var = rgb(ch, "variance.") if "variance.R" in ch else np.zeros_like(image)
        line = []
        for r, ids in regions.items():
            m = np.isin(mask, ids)
            d = (image[m] - ref[m]).sum()
            v = (var[m] + ref_var[m]).sum()
            s = ref[m].sum()
            pooled[r][0] += d
            pooled[r][1] += v
            pooled[r][2] += s
            line.append(f"{r} {100 * d / s:+.4f} % (z {d / np.sqrt(v) if v > 0 else 0:+.1f})")
        print(f"{os.path.basename(path)}: " + "; ".join(line))
    print("pooled over", len(a.renders), "renders:")
    for r, (d, v, s) in pooled.items():
        print(f"  {r:<12} {100 * d / s:+.4f} % ± {100 * np.sqrt(v) / s:.4f} %  (z {d / np.sqrt(v):+.1f}), {int(np.isin(mask, regions[r]).sum())} pixels")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)
