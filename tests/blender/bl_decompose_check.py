"""Inside Blender: the Decompose operator (blocking path), its refusals, cancellation of the worker
job, and the layers as image datablocks.

argv after "--": SCENE OUT_DIR. Prints SUNSHIFT_RESULT {json}; a failed assert exits non-zero.
"""
import json
import os
import sys

import addon_utils
import bpy
import numpy as np

argv = sys.argv[sys.argv.index("--") + 1:]
scene_dir, out_dir = argv

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import _native, decompose  # noqa: E402

settings = bpy.context.scene.sunshift
result = {}


def counts():
    return {name: len(getattr(bpy.data, name)) for name in ("images", "objects", "node_groups")} | {
        "views": len(settings.views), "decomposed_path": settings.decomposed_path}


def expect_error(op, fragment, *args):
    try:
        op(*args)
    except RuntimeError as e:  # bpy turns an operator's ERROR report into RuntimeError
        assert fragment in str(e), str(e)
        return str(e)
    raise AssertionError(f"expected an error report containing {fragment!r}")


# --- Refusals: nothing changes ---------------------------------------------------------------------
before = counts()
settings.scene_path = scene_dir
settings.output_path = "//sunshift_out"  # relative to a .blend that was never saved
result["unsaved_relative"] = expect_error(bpy.ops.sunshift.decompose, "not saved yet")
settings.output_path = out_dir
settings.scene_path = os.path.join(out_dir, "no_such_scene")
result["missing_scene"] = expect_error(bpy.ops.sunshift.decompose, "scene folder does not exist")
settings.scene_path = os.path.join(scene_dir, "images")  # a folder without scene.json
result["not_a_scene"] = expect_error(bpy.ops.sunshift.decompose, "scene.json")
result["load_before_decompose"] = expect_error(bpy.ops.sunshift.load_layers, "run Decompose first")
assert counts() == before, (counts(), before)
assert not os.path.exists(out_dir)  # refused before the native side wrote anything

# --- Cancellation: the progress callback asks to stop, the native side throws Cancelled ------------
settings.scene_path = scene_dir
cancel_dir = out_dir + "_cancelled"
job = decompose.DecomposeJob(scene_dir, cancel_dir, 64)
stages = []
report_progress = job._on_progress


def cancel_at_first_decompose_stage(stage, fraction):
    stages.append(stage)
    if stage != "load scene":
        job.cancel()  # as Esc does, from the UI thread; here from the callback, deterministic
    return report_progress(stage, fraction)


job._on_progress = cancel_at_first_decompose_stage
job.start()
assert job.wait(timeout=120)
assert job.cancelled, repr(job.error)
assert job.report is None
result["cancel_stages"] = stages
result["cancel_error"] = str(job.error)
result["cancel_lighting_written"] = os.path.exists(os.path.join(cancel_dir, "lighting.json"))
assert counts() == before  # the job itself never touches bpy.data

# --- Decompose (blocking, as scripts and background mode run it) ---------------------------------
settings.rays_per_vertex = 64
assert bpy.ops.sunshift.decompose() == {"FINISHED"}
result["status"] = settings.status
result["views"] = [v.name for v in settings.views]
result["view"] = settings.view
result["decomposed_path"] = settings.decomposed_path
report = json.load(open(os.path.join(out_dir, "lighting.json"), encoding="utf-8"))
result["rays_per_vertex"] = report["irradiance"]["rays_per_vertex"]
layers = {}
for view in result["views"]:
    image = bpy.data.images[decompose.layer_image_name(view)]
    size = list(image.size)  # loads the file; a multilayer image reports (0, 0) in background mode
    data, names = _native.read_channels(os.path.join(out_dir, "layers", f"{view}.exr"))
    layers[view] = {"type": image.type, "filepath": bpy.path.abspath(image.filepath),
                    "resolution": list(image[decompose.PROP_RESOLUTION]), "native_shape": list(data.shape),
                    "out": image[decompose.PROP_OUT],
                    "passes": sorted(n.split(".")[0] for n in names)}
result["layers"] = layers
# The Image node sees every layer as a socket (what the compositor group needs).
tree_scene = bpy.data.scenes.new("probe")
tree_scene.use_nodes = True
node = tree_scene.node_tree.nodes.new("CompositorNodeImage")
node.image = bpy.data.images[decompose.layer_image_name(result["views"][0])]
result["image_node_outputs"] = sorted(o.name for o in node.outputs)
bpy.data.scenes.remove(tree_scene)

# Again through INVOKE_DEFAULT: in background mode it takes the blocking path, and the images are
# reloaded in place (same datablocks, no duplicates).
images_before = len(bpy.data.images)
assert bpy.ops.sunshift.decompose("INVOKE_DEFAULT") == {"FINISHED"}
result["images_added_by_second_run"] = len(bpy.data.images) - images_before

# A broken layers file: Load Layers refuses it and changes nothing.
broken = os.path.join(out_dir, "layers", "zz_broken.exr")
_native.write_image(broken, np.zeros((4, 4, 3), np.float32))
before = counts()
result["broken_layers"] = expect_error(bpy.ops.sunshift.load_layers, "not a Sunshift layers file")
assert counts() == before
os.remove(broken)
assert bpy.ops.sunshift.load_layers() == {"FINISHED"}

addon_utils.disable("sunshift", default_set=True)
print("SUNSHIFT_RESULT " + json.dumps(result))
