"""Writes tests/data/fixture_scene: a 10 m ground plane with a 2 m box, three small views.

The images are shaded by ray casting the mesh itself (Lambert sun + constant sky, cast shadows by
the native RayTracer), so they are consistent with the proxy and the sun, and the ground truth is
exact: gt/<view>/ layers (reflectance, unshadowed sun shading, visibility, sky shading, zero
indirect, sky mask), gt/lighting.json, and gt/relit/alt/ for another sun. One view is an sRGB PNG
with an OPENCV lens, to exercise the integer-format and distortion paths.

    PYTHONPATH=blender_addon /usr/bin/python3 tests/data/make_fixture_scene.py [OUT]

OUT defaults to tests/data/fixture_scene. The output is byte-identical from run to run and to the
committed fixture (tests/python/test_fixture_scene.py regenerates it and compares): no random
numbers, and the native writer stamps no time into EXR headers.
"""
import json
import os
import sys

import numpy as np

from sunshift import _native

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "fixture_scene")
SUN = np.array([0.4, -0.3, 0.866])
SUN /= np.linalg.norm(SUN)
ALT_SUN = np.array([-0.5, -0.2, 0.6])
ALT_SUN /= np.linalg.norm(ALT_SUN)
SUN_COLOR = np.array([1.0, 0.95, 0.85])
SKY_SHADING = np.array([0.15, 0.18, 0.25])
SKY_RADIANCE = np.array([0.3, 0.45, 0.8])


def box_and_ground():
    v = [[-5, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]]
    f = [[0, 1, 2], [0, 2, 3]]
    b = [[x, y, z] for z in (0, 2) for y in (-1, 1) for x in (-1, 1)]  # 8 corners
    o = len(v)
    v += b
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    for a, b_, c, d in quads:  # outward-facing, counter-clockwise
        f += [[o + a, o + b_, o + c], [o + a, o + c, o + d]]
    return np.array(v, np.float32), np.array(f, np.int32)


def look_at(center, target):
    """COLMAP world->camera (R, t) for a camera at center looking at target, world Z up."""
    forward = target - center
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    r = np.stack([right, down, forward])  # rows: camera axes in world
    return r, -r @ center


def trace_sun(tracer, mesh, camera, sun):
    """Ray casts every pixel centre of camera into mesh and the hit points towards the sun. Returns
    per pixel (flattened, row-major): hit (bool), triangle (-1 where nothing is hit), points (world),
    cos (n . sun clamped at 0; n the geometric normal) and visibility (1 where the sun reaches a
    front-lit point, else 0). Shared by the fixture and the random scenes of test_properties.py."""
    h, w = camera.height, camera.width
    ys, xs = np.mgrid[0:h, 0:w]
    pixels = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1).astype(np.float64)
    dirs, ok = camera.unproject(pixels)
    origins = np.tile(camera.center, (len(dirs), 1)).astype(np.float32)
    hits = tracer.intersect(origins, dirs.astype(np.float32))
    tri = hits["triangle"]
    hit = (tri >= 0) & ok
    points = origins + dirs.astype(np.float32) * np.where(hit, hits["t"], 0)[:, None]
    v = mesh.vertices
    f = mesh.triangles[np.maximum(tri, 0)]
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    cos = np.clip(n @ sun, 0, None)
    shadow_origin = (points + 1e-3 * n).astype(np.float32)
    lit = ~tracer.occluded(shadow_origin, np.tile(sun, (len(points), 1)).astype(np.float32))
    visibility = np.where(cos > 0, lit, 0).astype(np.float64)
    return {"hit": hit, "triangle": tri, "points": points, "cos": cos, "visibility": visibility}


def shade(tracer, mesh, camera, sun):
    """Returns the image and its exact layers for one camera and sun, each (H, W, C)."""
    h, w = camera.height, camera.width
    traced = trace_sun(tracer, mesh, camera, sun)
    hit, points, cos, visibility = traced["hit"], traced["points"], traced["cos"], traced["visibility"]
    albedo = np.where(points[:, 2:3] > 1e-3, [0.6, 0.5, 0.4], [0.3, 0.35, 0.3])
    sun_shading = SUN_COLOR * cos[:, None]
    radiance = albedo * (sun_shading * visibility[:, None] + SKY_SHADING)
    sky = ~hit
    image = np.where(sky[:, None], SKY_RADIANCE, radiance)
    zero = np.zeros_like(image)

    def img(a):
        return np.asarray(a, np.float32).reshape(h, w, -1)
    return {
        "image": img(image),
        "reflectance": img(np.where(sky[:, None], 0, albedo)),
        "sun_shading": img(np.where(sky[:, None], 0, sun_shading)),
        "visibility": img(np.where(sky, 1, visibility)),
        "sky_shading": img(np.where(sky[:, None], 0, np.broadcast_to(SKY_SHADING, image.shape))),
        "indirect_shading": img(zero),
        "sky_mask": img(sky),
    }


def to_srgb(image):
    image = np.clip(image, 0, 1)
    return np.where(image <= 0.0031308, image * 12.92, 1.055 * np.power(image, 1 / 2.4) - 0.055)


def main(out=OUT):
    vertices, triangles = box_and_ground()
    mesh = _native.Mesh(vertices, triangles)
    os.makedirs(os.path.join(out, "images"), exist_ok=True)
    os.makedirs(os.path.join(out, "sparse"), exist_ok=True)
    _native.write_ply(os.path.join(out, "proxy.ply"), mesh)
    tracer = _native.RayTracer(mesh)
    views = [  # name, centre, model, params
        ("front.exr", [8.0, -6.0, 4.0], "PINHOLE", [56.0, 56.0, 32.0, 24.0]),
        ("side.exr", [-7.0, -7.0, 5.0], "SIMPLE_PINHOLE", [50.0, 32.0, 24.0]),
        ("back.png", [0.0, 9.0, 3.0], "OPENCV", [52.0, 53.0, 31.7, 24.2, -0.05, 0.01, 0.001, -0.001]),
    ]
    cameras, images = [], []
    for i, (name, center, model, params) in enumerate(views, start=1):
        r, t = look_at(np.array(center), np.array([0.0, 0.0, 0.5]))
        q = _native.qvec_from_rotation(r)
        camera = _native.Camera(model, 64, 48, params, q, t)
        layers = shade(tracer, mesh, camera, SUN)
        path = os.path.join(out, "images", name)
        if name.endswith(".png"):
            _native.write_image(path, to_srgb(layers["image"]), half=False)  # 8-bit by extension
        else:
            _native.write_image(path, layers["image"])
        stem = os.path.splitext(name)[0]
        gt = os.path.join(out, "gt", stem)
        for layer in ("reflectance", "sun_shading", "sky_shading", "indirect_shading"):
            _native.write_image(os.path.join(gt, layer + ".exr"), layers[layer], half=False)
        _native.write_image(os.path.join(gt, "visibility.exr"), layers["visibility"], ["V"], half=False)
        _native.write_image(os.path.join(gt, "sky_mask.exr"), layers["sky_mask"], ["V"], half=False)
        relit = shade(tracer, mesh, camera, ALT_SUN)["image"]
        _native.write_image(os.path.join(out, "gt", "relit", "alt", stem + ".exr"), relit, half=False)
        cameras.append(f"{i} {model} 64 48 " + " ".join(repr(p) for p in params))
        images.append(f"{i} " + " ".join(repr(float(x)) for x in q) + " " +
                      " ".join(repr(float(x)) for x in t) + f" {i} {name}\n")
    with open(os.path.join(out, "sparse", "cameras.txt"), "w") as fh:
        fh.write("# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n" + "\n".join(cameras) + "\n")
    with open(os.path.join(out, "sparse", "images.txt"), "w") as fh:
        fh.write("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n" + "\n".join(images))
    scene = {"format": "sunshift-scene/1", "images": "images", "colmap": "sparse", "proxy": "proxy.ply",
             "up": [0, 0, 1], "color_space": "srgb", "sun": {"direction": SUN.tolist()}, "gt": "gt"}
    with open(os.path.join(out, "gt", "lighting.json"), "w") as fh:
        json.dump({"sun_direction": SUN.tolist(), "sun_color": SUN_COLOR.tolist(), "turbidity": None}, fh, indent=2)
    with open(os.path.join(out, "gt", "relit", "alt", "sun.json"), "w") as fh:
        json.dump({"sun_direction": ALT_SUN.tolist(), "sun_color": SUN_COLOR.tolist(), "tag": "alt"}, fh, indent=2)
    with open(os.path.join(out, "scene.json"), "w") as fh:
        json.dump(scene, fh, indent=2)
    print("wrote", out)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else OUT))
