"""Inside Blender, started on the .blend that docs/examples/relight_scene.py saved: what it holds,
then operators fed broken scenes report errors, change nothing and Blender carries on.

argv after "--": BLEND BAD_CORPUS. Prints SUNSHIFT_RESULT {json}; a failed assert exits non-zero.
"""
import hashlib
import json
import math
import os
import sys

import addon_utils
import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
blend_path, corpus = argv
assert os.path.samefile(bpy.data.filepath, blend_path), bpy.data.filepath
assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None

scene = bpy.context.scene
settings = scene.sunshift
out_dir = settings.decomposed_path
lighting = json.load(open(os.path.join(out_dir, "lighting.json"), encoding="utf-8"))
lamp = bpy.data.objects["Sunshift Sun"]
relit = sorted(i.name for i in bpy.data.images if " relit " in i.name)
result = {
    "views": [v.name for v in settings.views], "view": settings.view,
    "layers_images": sorted(i.name for i in bpy.data.images if i.name.endswith(" layers")),
    "relit_images": relit,
    "relit_files_exist": all(os.path.isfile(bpy.path.abspath(bpy.data.images[n].filepath)) for n in relit),
    "world": scene.world.name,
    "lamp_energy": lamp.data.energy, "expected_energy": math.pi * max(lighting["sun"]["color"]),
    "lamp_up": list(lamp.matrix_world.col[2].xyz),
    "compositor_nodes": sorted(n.name for n in scene.node_tree.nodes) if scene.use_nodes else [],
}


def fingerprint():
    """Everything an operator could have changed: datablocks, the lamp, the settings, the tree."""
    blocks = {kind: sorted(b.name for b in getattr(bpy.data, kind))
              for kind in ("objects", "meshes", "cameras", "lights", "images", "collections", "worlds",
                           "materials", "node_groups")}
    s = scene.sunshift
    return json.dumps([blocks, [list(r) for r in lamp.matrix_world], lamp.data.energy, list(lamp.data.color),
                       s.status, s.decomposed_path, s.view, [v.name for v in s.views],
                       sorted(n.name for n in scene.node_tree.nodes)], sort_keys=True)


def file_hash():
    return hashlib.sha256(open(blend_path, "rb").read()).hexdigest()


blend_before = file_hash()
errors = {}
for case, op in (("exr_truncated", bpy.ops.sunshift.decompose),   # photo pixels undecodable
                 ("image_missing", bpy.ops.sunshift.decompose),
                 ("image_missing", bpy.ops.sunshift.import_scene),
                 ("sun_below_horizon", bpy.ops.sunshift.set_sun)):
    settings.scene_path = os.path.join(corpus, case)
    before = fingerprint()
    try:
        op()
        raise AssertionError(f"{case}: {op.idname()} finished instead of reporting an error")
    except RuntimeError as e:
        errors[f"{case} {op.idname()}"] = str(e)
    assert fingerprint() == before, (case, op.idname())
result["errors"] = errors
result["blend_unchanged"] = file_hash() == blend_before
# Blender keeps running: the next operator works.
settings.scene_path = os.path.join(os.environ["SUNSHIFT_SOURCE_DIR"], "tests", "data", "fixture_scene")
result["after_errors"] = sorted(bpy.ops.sunshift.check_scene())
print("SUNSHIFT_RESULT " + json.dumps(result))
