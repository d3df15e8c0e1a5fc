"""Inside Blender: decompose the bundled sample, build the compositor for one view, render the
"Sunshift Relight" group to a float EXR, and save the numbers the host compares with numpy.

argv after "--": SCENE OUT_DIR RENDER_EXR VIEW W_SUN W_SKY_R W_SKY_G W_SKY_B W_IND.
Prints SUNSHIFT_RESULT {json}; a failed assert exits non-zero.
"""
import json
import sys

import addon_utils
import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
scene_dir, out_dir, render_path, view = argv[:4]
w_sun, w_sky, w_ind = float(argv[4]), [float(c) for c in argv[5:8]], float(argv[8])

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import compositor  # noqa: E402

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
assert abs(tree.nodes[compositor.GROUP_NODE].inputs["w_sun"].default_value - w_sun) < 1e-7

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

print("SUNSHIFT_RESULT " + json.dumps({
    "first_view": first_view, "shown_first": shown_first, "nodes": sorted(n.name for n in tree.nodes),
    "resolution": [scene.render.resolution_x, scene.render.resolution_y],
    "group_inputs": [s.name for s in bpy.data.node_groups[compositor.GROUP_NAME].inputs]}))
