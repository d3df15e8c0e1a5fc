"""Inside Blender: decompose the bundled sample, build the compositor for one view, render the
"Sunshift Relight" group to a float EXR, and save the numbers the host compares with numpy.

Then relight: the lamp turned to NEW_SUN with Live Relight on (background mode relights at once
from the depsgraph handler) feeds the group v', S_sun' and the native weights; that render is saved
too. The lamp keyframed over frames, a frame change relights again. Bake Relit Plates writes every view.

argv after "--": SCENE OUT_DIR RENDER_EXR VIEW W_SUN W_SKY_R W_SKY_G W_SKY_B W_IND RELIT_RENDER_EXR
NEW_SUN_X NEW_SUN_Y NEW_SUN_Z. Prints SUNSHIFT_RESULT {json}; a failed assert exits non-zero.
"""
import math
import json
import os
import sys

import addon_utils
import bpy
import numpy as np
from mathutils import Matrix, Vector

argv = sys.argv[sys.argv.index("--") + 1:]
scene_dir, out_dir, render_path, view = argv[:4]
w_sun, w_sky, w_ind = float(argv[4]), [float(c) for c in argv[5:8]], float(argv[8])
relit_render_path, new_sun = argv[9], Vector([float(c) for c in argv[10:13]]).normalized()

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import _native, compositor, relight, sun  # noqa: E402

scene = bpy.context.scene
settings = scene.sunshift
settings.scene_path, settings.output_path = scene_dir, out_dir
settings.rays_per_vertex = 64  # the test compares the compositor with the layers, whatever their noise
assert bpy.ops.sunshift.decompose() == {"FINISHED"}
first_view = settings.view

assert bpy.ops.sunshift.build_compositor() == {"FINISHED"}
tree = scene.node_tree
shown_first = tree.nodes[compositor.IMAGE_NODE].image.name
settings.view = view  # the view switcher: the Image node follows
assert tree.nodes[compositor.IMAGE_NODE].image.name == f"Sunshift {view} layers"
group_node = tree.nodes[compositor.GROUP_NODE]
compositor.set_weights(group_node, w_sun, w_sky, w_ind)
# Building again keeps the artist's weights and does not duplicate nodes.
node_count = len(tree.nodes)
assert bpy.ops.sunshift.build_compositor() == {"FINISHED"}
assert len(tree.nodes) == node_count and len(bpy.data.node_groups) == 1
assert abs(tree.nodes[compositor.GROUP_NODE].inputs["w_sun"].default_value[0] - w_sun) < 1e-7

# Colour management that leaves linear values alone; a float EXR through the Composite node.
scene.view_settings.view_transform = "Standard"
scene.view_settings.look = "None"
scene.view_settings.exposure = 0.0
scene.view_settings.gamma = 1.0
scene.render.dither_intensity = 0.0
image_settings = scene.render.image_settings
image_settings.file_format = "OPEN_EXR"
image_settings.color_depth = "32"
image_settings.color_mode = "RGB"
image_settings.exr_codec = "ZIP"
scene.render.filepath = render_path
scene.render.use_file_extension = False
bpy.ops.render.render(write_still=True)

result = {"first_view": first_view, "shown_first": shown_first, "nodes": sorted(n.name for n in tree.nodes),
          "resolution": [scene.render.resolution_x, scene.render.resolution_y],
          "group_inputs": [s.name for s in bpy.data.node_groups[compositor.GROUP_NAME].inputs]}


def image_pixels(image):
    """(H, W, 3) rows top-down, as numpy and the native module have them."""
    width, height = image.size
    rgba = np.empty(width * height * 4, dtype=np.float32)
    image.pixels.foreach_get(rgba)
    return np.flipud(rgba.reshape(height, width, 4))[..., :3]


def point_lamp(direction):
    lamp = bpy.data.objects[sun.SUN_OBJECT_NAME]
    lamp.matrix_world = Matrix.Translation(10 * direction) @ direction.to_track_quat("Z", "Y").to_matrix().to_4x4()


# --- Live relight: turning the lamp relights the active view ----------------------------------------
assert bpy.ops.sunshift.set_sun() == {"FINISHED"}
settings.live_relight = True  # relights now, for the photographed sun
relit_name = relight.relit_image_name(view)
r = relight.relighter(out_dir, view)
photographed = Vector(r.sun_direction)
# The lamp holds the photographed sun in float32: compare with the native relight for the lamp's own
# direction (a 1e-7 rad change can flip a shadow-edge pixel's ray).
result["photographed_relit_vs_native"] = float(np.abs(
    image_pixels(bpy.data.images[relit_name]) - r.relight(tuple(relight.lamp_direction()))).max())
result["lamp_vs_photographed_deg"] = math.degrees(Vector(relight.lamp_direction()).angle(photographed))
point_lamp(new_sun)
bpy.context.view_layer.update()  # the depsgraph handler relights (at once in background mode)
expected = r.relight(tuple(new_sun))
result["live_vs_native"] = float(np.abs(image_pixels(bpy.data.images[relit_name]) - expected).max())
result["native_max"] = float(np.abs(expected).max())
result["new_sun_weights"] = {k: list(v) for k, v in r.weights(tuple(new_sun)).items() if k != "why"}
result["group_w_sun"] = list(tree.nodes[compositor.GROUP_NODE].inputs["w_sun"].default_value)[:3]
result["status"] = settings.status
scene.render.filepath = relit_render_path
bpy.ops.render.render(write_still=True)

# The time slider: the lamp keyframed from the photographed sun (frame 1) to the new one (frame 11).
lamp = bpy.data.objects[sun.SUN_OBJECT_NAME]
lamp.rotation_mode = "QUATERNION"
for frame, direction in ((1, photographed), (11, new_sun)):
    point_lamp(direction)
    lamp.keyframe_insert("rotation_quaternion", frame=frame)
scene.frame_set(6)  # the frame-change handler relights
halfway = relight.lamp_direction()
result["halfway_angle_deg"] = float(np.degrees(Vector(halfway).angle(photographed)))
result["frame_vs_native"] = float(np.abs(image_pixels(bpy.data.images[relit_name]) - r.relight(halfway)).max())

# A sun below the horizon stops live relight with a reason; Blender carries on.
scene.frame_set(1)
lamp.animation_data_clear()
point_lamp(Vector((0.3, 0.2, -0.5)).normalized())
bpy.context.view_layer.update()
result["below_horizon_status"] = settings.status
result["live_after_error"] = settings.live_relight

# --- Bake relit plates for the new sun ------------------------------------------------------------
point_lamp(new_sun)
settings.relight_tag = "new_sun"
assert bpy.ops.sunshift.bake_relit() == {"FINISHED"}
baked = os.path.join(out_dir, "relit", "new_sun")
result["baked_files"] = sorted(os.listdir(baked))
baked_view, _ = _native.read_channels(os.path.join(baked, f"{view}.exr"))
result["baked_vs_native"] = float(np.abs(baked_view[..., :3] - expected).max())
result["baked_images"] = sorted(i.name for i in bpy.data.images if i.name.endswith(" relit new_sun"))
result["covered_pixels"] = int(r.covered.sum())
np.save(os.path.join(os.path.dirname(relit_render_path), "covered.npy"), r.covered)
np.save(os.path.join(os.path.dirname(relit_render_path), "native_relit.npy"), expected)

print("SUNSHIFT_RESULT " + json.dumps(result))
