"""Inside Blender, started on the .blend that docs/examples/import_scene.py saved (add-on not
enabled): the collection, cameras, photos and Sun lamp are there. Prints SUNSHIFT_RESULT {json}."""
import json
import os
import sys

import bpy
import numpy as np

argv = sys.argv[sys.argv.index("--") + 1:]
blend_path, = argv
assert os.path.samefile(bpy.data.filepath, blend_path), bpy.data.filepath

collection = bpy.data.collections["Sunshift fixture_scene"]
cameras = {o.name: o for o in collection.objects if o.type == "CAMERA"}
proxy = collection.objects["Sunshift fixture_scene proxy"]
lamp = bpy.data.objects["Sunshift Sun"]
m = np.array(lamp.matrix_world.to_3x3())
photos = {name: os.path.exists(bpy.path.abspath(o.data.background_images[0].image.filepath))
          for name, o in cameras.items()}
print("SUNSHIFT_RESULT " + json.dumps({
    "objects": sorted(o.name for o in bpy.data.objects),
    "cameras": {name: {"lens": o.data.lens, "shift": [o.data.shift_x, o.data.shift_y],
                       "resolution": list(o["sunshift_resolution"]), "location": list(o.location)}
                for name, o in cameras.items()},
    "scene_camera": bpy.context.scene.camera.name,
    "resolution": [bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y],
    "proxy": [len(proxy.data.vertices), len(proxy.data.polygons)],
    "lamp_type": lamp.data.type,
    "lamp_shines_along": list(-m[:, 2]),
    "photos_found": photos,
}))
