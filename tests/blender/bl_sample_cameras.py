"""Inside Blender: rebuild the bundled sample's scene and cameras from its seed (no rendering) and
check that the committed COLMAP cameras (read and projected by the native module) put known 3D
points on the same pixels as Blender's own camera (world_to_camera_view). Issue 3, item 2."""
import json
import math
import os
import random
import sys

import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector
import numpy as np

argv = sys.argv[sys.argv.index("--") + 1:]
source_dir, scene_dir = argv
sys.path.insert(0, os.path.join(source_dir, "samples", "generate"))
sys.path.insert(0, os.path.join(source_dir, "blender_addon"))
import make_scene  # noqa: E402
from sunshift import _native  # noqa: E402

settings = json.load(open(os.path.join(scene_dir, "gt", "validation.json")))["settings"]
args = make_scene.parse_args(["--out", "/nonexistent", "--seed", str(settings["seed"]),
                              "--views", "12", "--width", str(settings["width"]),
                              "--height", str(settings["height"])])
scene, objects, lamp, world, sun_dir, views = make_scene.build(args)
native_scene = _native.load_scene(scene_dir, load_images=False)
native_views = {v.name: v for v in native_scene.views}
assert sorted(native_views) == sorted(name for name, _, _ in views), (sorted(native_views), [n for n, _, _ in views])

rng = random.Random(7)
proxy = native_scene.proxy.vertices.astype(np.float64)
picked = proxy[np.random.default_rng(7).choice(len(proxy), size=min(300, len(proxy)), replace=False)]
points = np.concatenate([picked, [[rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(0, 6)] for _ in range(200)]])
w, h = scene.render.resolution_x, scene.render.resolution_y
worst = {}
for name, cam, _ in views:
    pixels, valid = native_views[name].camera.project(points)
    errors = []
    for p, px, ok in zip(points, pixels, valid):
        ndc = world_to_camera_view(scene, cam, Vector(p))
        if ndc.z <= 0.1 or not ok:
            continue
        bx, by = ndc.x * w, (1.0 - ndc.y) * h  # Blender: origin bottom-left; COLMAP: top-left
        if -w < bx < 2 * w and -h < by < 2 * h:
            errors.append(math.hypot(px[0] - bx, px[1] - by))
    assert len(errors) > 100, (name, len(errors))
    worst[name] = max(errors)
print("SAMPLE_CAMERAS_MAX_PX", json.dumps(worst))
assert max(worst.values()) < 0.5, worst
