"""Inside Blender: Light Like Plates and Project Nearest Plate, checked by tiny Cycles renders.

argv after "--": OUT_DIR SCENE RENDER_DIR. OUT_DIR holds a lighting.json (sun direction and
colour, a tilted env-map frame) and an envmap.exr whose texels encode their own (x, y) index.
1. Sun units: a white Lambertian plane lit by the lamp alone renders L_sun · cos (shading units).
2. World: narrow cameras aimed at texel centres (frame · lat-long direction) see that texel.
3. Projection: the photo projected from a camera, rendered from that camera, is the photo again
   on every pixel the proxy covers fully (the fixture's pinhole view, and an off-centre view with
   non-square pixels).
Prints SUNSHIFT_RESULT {json}; a failed assert exits non-zero.
"""
import json
import math
import os
import sys

import addon_utils
import bpy
import numpy as np
from mathutils import Vector

argv = sys.argv[sys.argv.index("--") + 1:]
out_dir, scene_dir, render_dir = argv

bpy.ops.wm.read_factory_settings(use_empty=True)  # no cube, camera or lamp in the renders
assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import _native, authoring  # noqa: E402

scene = bpy.context.scene
settings = scene.sunshift
result = {}


def setup_cycles(width, height, samples):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.pixel_filter_type = "BOX"
    scene.cycles.filter_width = 1.0
    scene.cycles.seed = 0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.dither_intensity = 0.0
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.color_mode = "RGB"
    if scene.world is not None:
        scene.world.cycles.sampling_method = "MANUAL"
        scene.world.cycles.sample_map_resolution = 64


def render(name):
    path = os.path.join(render_dir, f"{name}.exr")
    scene.render.filepath = path
    scene.render.use_file_extension = False
    bpy.ops.render.render(write_still=True)
    data, names = _native.read_channels(path)
    return data[..., :3].astype(np.float64)


def add_camera(name, direction, lens=50.0, location=(0.0, 0.0, 0.0), sensor_mm=36.0):
    data = bpy.data.cameras.new(name)
    data.lens = lens
    data.sensor_width = sensor_mm
    obj = bpy.data.objects.new(name, data)
    scene.collection.objects.link(obj)
    obj.matrix_world = Vector(direction).to_track_quat("-Z", "Y").to_matrix().to_4x4()
    obj.location = location
    return obj


# --- 1. Sun lamp: direction, colour, strength ------------------------------------------------------
lighting = json.load(open(os.path.join(out_dir, "lighting.json"), encoding="utf-8"))
omega = np.asarray(lighting["sun"]["direction"]) / np.linalg.norm(lighting["sun"]["direction"])
sun_color = np.asarray(lighting["sun"]["color"])
settings.decomposed_path = out_dir
assert bpy.ops.sunshift.light_like_plates() == {"FINISHED"}
lamp = bpy.data.objects["Sunshift Sun"]
result["lamp_energy"] = lamp.data.energy
result["lamp_color"] = list(lamp.data.color)
bpy.context.view_layer.update()
result["lamp_direction_error"] = float(np.abs(np.array(lamp.matrix_world.to_3x3())[:, 2] - omega).max())
assert scene.world.name == authoring.WORLD_NAME

# A white Lambertian square tilted away from the sun, filling a camera's view; lamp only.
normal = Vector((0.3, -0.2, 1.0)).normalized()
mesh = bpy.data.meshes.new("white")
mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
plane = bpy.data.objects.new("white", mesh)
scene.collection.objects.link(plane)
plane.matrix_world = normal.to_track_quat("Z", "Y").to_matrix().to_4x4()
white = bpy.data.materials.new("white")
white.use_nodes = True
bsdf = white.node_tree.nodes["Principled BSDF"]
white.node_tree.nodes.remove(bsdf)
diffuse = white.node_tree.nodes.new("ShaderNodeBsdfDiffuse")
diffuse.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
white.node_tree.links.new(diffuse.outputs["BSDF"], white.node_tree.nodes["Material Output"].inputs["Surface"])
mesh.materials.append(white)
camera = add_camera("plane camera", -normal, lens=200.0, location=tuple(3.0 * normal))
scene.camera = camera
world = scene.world
scene.world = None  # the sun alone
setup_cycles(8, 8, 16)
pixels = render("sun_plane")
cos = float(np.dot(np.asarray(normal), omega))
result["sun_plane_cos"] = cos
result["sun_plane_rendered"] = pixels.reshape(-1, 3).mean(axis=0).tolist()
result["sun_plane_spread"] = float(pixels.reshape(-1, 3).std(axis=0).max())
result["sun_plane_expected"] = (sun_color * cos).tolist()  # R = 1: I = L_sun · cos
bpy.data.objects.remove(plane)
bpy.data.objects.remove(camera)

# --- 2. World: the env map seen along texel-centre directions --------------------------------------
scene.world = world
texture = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexEnvironment")
texture.interpolation = "Closest"  # the test reads back texel indices
frame = np.asarray(lighting["environment_map"]["frame"]).T
width, height = lighting["environment_map"]["width"], lighting["environment_map"]["height"]
texels = [(0, 3), (17, 20), (64, 40), (100, 63), (128, 64), (200, 90), (255, 120), (37, 110)]
setup_cycles(4, 4, 1)  # Blender's smallest resolution
seen = []
for x, y in texels:
    phi = (x + 0.5) / width * 2 * math.pi - math.pi
    theta = (y + 0.5) / height * math.pi
    direction = frame @ [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    # 0.01 degree field of view: far inside one texel, even near the poles.
    camera = add_camera(f"texel {x} {y}", tuple(direction), lens=5000.0, sensor_mm=1.0)
    scene.camera = camera
    pixels = render(f"texel_{x}_{y}")
    assert pixels.shape == (4, 4, 3), pixels.shape
    seen.append([[float(v) for v in pixels[..., c].ravel()] for c in range(2)])
    bpy.data.objects.remove(camera)
result["texels"] = texels
result["texels_seen"] = seen  # per texel: [x codes of the 16 pixels, y codes]

# --- 3. Projection material ---------------------------------------------------------------------------
scene.world = None  # black outside the proxy
settings.scene_path = scene_dir
assert bpy.ops.sunshift.import_scene() == {"FINISHED"}
native_scene = _native.load_scene(scene_dir)
tracer = _native.RayTracer(native_scene.proxy)
projection = {}
for view_name in ("front", "offcentre"):
    assert bpy.ops.sunshift.project_plate(camera=view_name) == {"FINISHED"}
    material = bpy.data.materials[authoring.PROJECTION_MATERIAL]
    next(n for n in material.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage").interpolation = "Closest"
    assert bpy.ops.sunshift.use_view(camera=view_name) == {"FINISHED"}
    view = next(v for v in native_scene.views if v.name == view_name)
    setup_cycles(view.camera.width, view.camera.height, 4)
    pixels = render(f"projection_{view_name}")
    covered = _native.render_view_maps(tracer, view.camera)["triangle_id"] >= 0
    # Pixels whose 3x3 neighbourhood is all proxy (no background mixed in), or all background.
    padded = np.pad(covered, 1, mode="edge")
    window = [padded[1 + dy:padded.shape[0] - 1 + dy, 1 + dx:padded.shape[1] - 1 + dx]
              for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    interior, exterior = np.logical_and.reduce(window), ~np.logical_or.reduce(window)
    photo = np.asarray(view.image, dtype=np.float64)
    error = np.abs(pixels - photo)[interior]
    projection[view_name] = {"interior_pixels": int(interior.sum()), "max_abs": float(error.max()),
                             "photo_max": float(photo[interior].max()),
                             "exterior_pixels": int(exterior.sum()),
                             "exterior_max": float(pixels[exterior].max()) if exterior.any() else 0.0}
result["projection"] = projection

# The nearest camera is picked when none is named: put the scene camera next to "side".
side = bpy.data.objects["side"]
probe = add_camera("probe", (0.0, 0.0, -1.0), location=tuple(side.matrix_world.translation + Vector((0.01, 0, 0))))
scene.camera = probe
assert bpy.ops.sunshift.project_plate() == {"FINISHED"}
result["nearest"] = bpy.data.materials[authoring.PROJECTION_MATERIAL]["sunshift_camera"]

# Refusals change nothing: a report without the env-map frame.
broken = os.path.join(render_dir, "broken_out")
os.makedirs(broken, exist_ok=True)
doc = dict(lighting, environment_map={"width": 256, "height": 128})
json.dump(doc, open(os.path.join(broken, "lighting.json"), "w", encoding="utf-8"))
settings.decomposed_path = broken
energy = lamp.data.energy
try:
    bpy.ops.sunshift.light_like_plates()
    raise AssertionError("expected an error report")
except RuntimeError as e:
    result["no_frame"] = str(e)
assert lamp.data.energy == energy and scene.world is None

print("SUNSHIFT_RESULT " + json.dumps(result))
