#!/usr/bin/env python3
"""Render a tessera scene (scene.toml + OBJ/MTL) with Blender's Cycles, as a third, independent
reference (beside Mitsuba 3: tests/data/mitsuba/tessera2mitsuba.py).

    pip install bpy
    python3 tests/data/cycles/tessera2cycles.py SCENE.toml OUT.exr --spp 4096 [--passes 8] [--direct-only] [--seed S]

What is translated: the pinhole look-at camera (vertical field of view, sensor fit vertical), a
box pixel filter of width 1, every MTL material's `Kd` as a Diffuse BSDF (Lambertian, two-sided
in Cycles), its `Ke` as an Emission shader of strength 1 (radiance `Ke`), flat shading (tessera
shades with the geometric normal), a black world. No denoising, adaptive sampling, clamping,
light threshold or glossy filter: every shortcut that biases is off. `--direct-only` is Cycles'
max bounces 0 (camera ray, and light from emitters at the first hit): tessera's `--max-depth 2`.
Cycles' emitters shine from both sides; tessera's from the front only, so scenes compared this
way must not let an emitter's back face light anything.

Renders `--passes` passes with seeds seed, seed + 1, … and writes their mean to OUT.exr and the
variance of that mean to OUT.var.exr (RGB, linear).
"""
import argparse
import math
import os
import sys
import tomllib


def parse_mtl(path):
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


def build(scene_path, spp, direct_only):
    import bpy
    from mathutils import Matrix, Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    root = os.path.dirname(os.path.abspath(scene_path))
    desc = tomllib.load(open(scene_path, "rb"))
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = spp
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0
    c.blur_glossy = 0.0
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    if direct_only:
        c.max_bounces = 0
    else:
        c.max_bounces = 1024
        c.diffuse_bounces = 1024
    c.caustics_reflective = True
    c.caustics_refractive = True
    scene.render.resolution_x = desc["film"]["width"]
    scene.render.resolution_y = desc["film"]["height"]
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world

    cam_desc = desc["camera"]
    cam = bpy.data.cameras.new("camera")
    cam.sensor_fit = "VERTICAL"
    cam.angle_y = math.radians(cam_desc["vfov"])
    cam.clip_start = 1e-4
    cam.clip_end = 1e9
    cam_obj = bpy.data.objects.new("camera", cam)
    scene.collection.objects.link(cam_obj)
    eye, target, up = (Vector(cam_desc[k]) for k in ("eye", "target", "up"))
    forward = (target - eye).normalized()
    right = forward.cross(up).normalized()
    true_up = right.cross(forward)
    # Blender cameras look along their local −Z with +Y up and +X to the image's right; tessera's
    # image right is forward × up.
    m = Matrix.Identity(4)
    for i in range(3):
        m[i][0], m[i][1], m[i][2], m[i][3] = right[i], true_up[i], -forward[i], eye[i]
    cam_obj.matrix_world = m
    scene.camera = cam_obj

    n = 0
    for mesh_desc in desc.get("mesh", []):
        obj_path = os.path.join(root, mesh_desc["obj"])
        verts, faces, mtllibs = parse_obj(obj_path)
        materials = {}
        for lib in mtllibs:
            materials.update(parse_mtl(os.path.join(os.path.dirname(obj_path), lib)))
        for name, tris in faces.items():
            m_desc = materials.get(name, {})
            used = sorted({i for t in tris for i in t})
            remap = {v: k for k, v in enumerate(used)}
            mesh = bpy.data.meshes.new(f"mesh{n}")
            mesh.from_pydata([verts[v] for v in used], [], [tuple(remap[i] for i in t) for t in tris])
            mesh.update()
            for poly in mesh.polygons:
                poly.use_smooth = False
            mat = bpy.data.materials.new(f"mat{n}")
            mat.use_nodes = True
            nodes, links = mat.node_tree.nodes, mat.node_tree.links
            nodes.clear()
            out = nodes.new("ShaderNodeOutputMaterial")
            kd = floats(m_desc["Kd"]) if "Kd" in m_desc else [0.5, 0.5, 0.5]
            ke = floats(m_desc["Ke"]) if "Ke" in m_desc else [0.0, 0.0, 0.0]
            diffuse = nodes.new("ShaderNodeBsdfDiffuse")
            diffuse.inputs["Color"].default_value = (*kd, 1.0)
            diffuse.inputs["Roughness"].default_value = 0.0
            surface = diffuse.outputs["BSDF"]
            if max(ke) > 0:
                emission = nodes.new("ShaderNodeEmission")
                emission.inputs["Color"].default_value = (*ke, 1.0)
                emission.inputs["Strength"].default_value = 1.0
                add = nodes.new("ShaderNodeAddShader")
                links.new(diffuse.outputs["BSDF"], add.inputs[0])
                links.new(emission.outputs["Emission"], add.inputs[1])
                surface = add.outputs["Shader"]
            links.new(surface, out.inputs["Surface"])
            mesh.materials.append(mat)
            obj = bpy.data.objects.new(f"shape{n}", mesh)
            scene.collection.objects.link(obj)
            n += 1
    return scene


def read_exr(path):
    import bpy
    import numpy as np

    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.array(img.pixels[:], dtype=np.float64).reshape(h, w, 4)[::-1, :, :3]
    bpy.data.images.remove(img)
    return px


def write_exr(path, rgb):
    import bpy
    import numpy as np

    path = os.path.abspath(path)  # Blender resolves relative paths against the .blend file
    h, w, _ = rgb.shape
    img = bpy.data.images.new("out", width=w, height=h, float_buffer=True, alpha=True)
    img.colorspace_settings.name = "Non-Color"
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[:, :, :3] = rgb[::-1]
    img.pixels[:] = rgba.flatten()
    img.filepath_raw = path
    img.file_format = "OPEN_EXR"
    img.save()
    bpy.data.images.remove(img)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene")
    p.add_argument("output")
    p.add_argument("--spp", type=int, default=1024)
    p.add_argument("--passes", type=int, default=1)
    p.add_argument("--direct-only", action="store_true")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    import bpy
    import numpy as np

    per_pass = max(1, a.spp // a.passes)
    scene = build(a.scene, per_pass, a.direct_only)
    base = os.path.abspath(a.output[:-4] if a.output.endswith(".exr") else a.output)
    passes, files = [], []
    for k in range(a.passes):
        scene.cycles.seed = a.seed + k
        path = f"{base}.pass{k}.exr"
        scene.render.filepath = path
        bpy.ops.render.render(write_still=True)
        passes.append(read_exr(path))
        files.append(path)
        print(f"pass {k + 1}/{a.passes}", file=sys.stderr, flush=True)
    stack = np.stack(passes)
    write_exr(base + ".exr", stack.mean(axis=0))
    if a.passes > 1:
        write_exr(base + ".var.exr", stack.var(axis=0, ddof=1) / a.passes)
    for f in files:
        os.remove(f)
    print(f"wrote {a.output} ({per_pass * a.passes} spp)")


if __name__ == "__main__":
    main()
