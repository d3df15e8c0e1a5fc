"""Render the ground-truth sky of a generated scene (gt/lighting.json "sky") as a lat-long map in
Sunshift's environment-map frame (world X tangent, world Z up): row y is θ = (y + 0.5)/H · π from
the zenith, column x is φ = (x + 0.5)/W · 2π − π, direction (sinθ cosφ, sinθ sinφ, cosθ).

    blender -b --factory-startup --python-exit-code 1 --python bench/render_sky_latlong.py -- \
        samples/courtyard/gt/lighting.json /tmp/gt_sky.exr [--width 512]

How: an emission plane whose colour is the Sky Texture evaluated at the direction computed from the
plane's UV, seen by an orthographic camera that it fills exactly; 1 sample with a 0.01-px filter
reads each pixel at its centre. No world light, no bounces: the pixel is the sky radiance times the
Background strength, as the scene's renders see it. Seconds on one core at 512 × 256.
"""

import json
import math
import os
import sys

import bpy

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "samples", "generate"))
import exr_io  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(argv) < 2:
    sys.exit("usage: render_sky_latlong.py -- GT_LIGHTING_JSON OUT.exr [--width W]")
lighting_path, out_path = argv[0], argv[1]
width = int(argv[argv.index("--width") + 1]) if "--width" in argv else 512
height = width // 2
with open(lighting_path) as fh:
    sky_rec = json.load(fh)["sky"]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
c = scene.cycles
c.device, c.samples, c.use_denoising, c.use_adaptive_sampling = "CPU", 1, False, False
c.max_bounces = 0
c.filter_width = 0.01
scene.render.threads_mode, scene.render.threads = "FIXED", 1
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = width, height, 100
scene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
scene.render.image_settings.color_depth = "32"
world = bpy.data.worlds.new("black")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
scene.world = world

# Plane [-1, 1] x [-0.5, 0.5] (UV (0,0) bottom-left), orthographic camera of scale 2 above it.
bpy.ops.mesh.primitive_plane_add(size=1.0)
plane = bpy.context.active_object
plane.scale = (2.0, 1.0, 1.0)
mat = bpy.data.materials.new("sky")
mat.use_nodes = True
nodes, links = mat.node_tree.nodes, mat.node_tree.links
nodes.clear()


def math_node(op, a, b=None):
    n = nodes.new("ShaderNodeMath")
    n.operation = op
    for i, v in enumerate((a, b)):
        if v is None:
            continue
        if isinstance(v, (int, float)):
            n.inputs[i].default_value = v
        else:
            links.new(v, n.inputs[i])
    return n.outputs[0]


uv = nodes.new("ShaderNodeTexCoord").outputs["UV"]
sep = nodes.new("ShaderNodeSeparateXYZ")
links.new(uv, sep.inputs[0])
theta = math_node("MULTIPLY", math_node("SUBTRACT", 1.0, sep.outputs["Y"]), math.pi)
phi = math_node("SUBTRACT", math_node("MULTIPLY", sep.outputs["X"], 2 * math.pi), math.pi)
sin_t = math_node("SINE", theta)
comb = nodes.new("ShaderNodeCombineXYZ")
links.new(math_node("MULTIPLY", sin_t, math_node("COSINE", phi)), comb.inputs[0])
links.new(math_node("MULTIPLY", sin_t, math_node("SINE", phi)), comb.inputs[1])
links.new(math_node("COSINE", theta), comb.inputs[2])
sky = nodes.new("ShaderNodeTexSky")
if sky_rec["type"] == "nishita":
    sky.sky_type = "NISHITA"
    sky.sun_disc = sky_rec["sun_disc"]
    sky.sun_elevation = math.radians(sky_rec["sun_elevation_deg"])
    sky.sun_rotation = math.radians(sky_rec["sun_rotation_deg"])
    sky.altitude = sky_rec["altitude_m"]
    sky.air_density, sky.dust_density, sky.ozone_density = (sky_rec["air_density"], sky_rec["dust_density"],
                                                            sky_rec["ozone_density"])
else:
    sky.sky_type = "HOSEK_WILKIE"
    sky.sun_direction = sky_rec["sun_direction"]
    sky.turbidity = sky_rec["turbidity"]
    sky.ground_albedo = sky_rec["ground_albedo"]
links.new(comb.outputs[0], sky.inputs["Vector"])
emission = nodes.new("ShaderNodeEmission")
emission.inputs["Strength"].default_value = sky_rec["strength"]
links.new(sky.outputs["Color"], emission.inputs["Color"])
out = nodes.new("ShaderNodeOutputMaterial")
links.new(emission.outputs[0], out.inputs["Surface"])
plane.data.materials.append(mat)

cam_data = bpy.data.cameras.new("cam")
cam_data.type = "ORTHO"
cam_data.ortho_scale = 2.0
cam_data.sensor_fit = "HORIZONTAL"
cam = bpy.data.objects.new("cam", cam_data)
cam.location = (0.0, 0.0, 1.0)
scene.collection.objects.link(cam)
scene.camera = cam

tmp = out_path + ".render.exr"
scene.render.filepath = tmp
bpy.ops.render.render(write_still=True)
raw = exr_io.read_exr(tmp)
os.remove(tmp)
layer = scene.view_layers[0].name
rgb = {ch: raw[f"{layer}.Combined.{ch}"] for ch in "RGB"}
exr_io.write_exr(out_path, rgb, pixel_type="FLOAT", compression="ZIP")
print(f"wrote {out_path} ({width}x{height})", file=sys.stderr)
