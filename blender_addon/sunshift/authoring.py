# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene authoring: light inserted CG objects like the plates, and preview the plates from new
viewpoints.

Units (DESIGN.md "Image model"): shadings are irradiance / π, so the sun colour L_sun of
lighting.json is radiance-like: a white Lambertian surface facing the sun shows L_sun. A Blender
Sun lamp of strength E (W/m², irradiance on a surface facing it) and colour c gives that surface
the outgoing radiance c·E/π. Hence the one conversion, here:

    E = π · max_c L_sun,     c = L_sun / max_c L_sun       (so that c·E/π = L_sun)

The environment map (out/envmap.exr) holds radiance, which a World Background of strength 1
emits as is: sky shading = ∫ L cosθ dω / π on both sides.
"""
import json
import math
import os

import bpy
import numpy as np
from mathutils import Matrix

from . import colmap_blender, importer, relight, sun

WORLD_NAME = "Sunshift World"
ENVMAP_IMAGE = "Sunshift envmap"
PROJECTION_MATERIAL = "Sunshift Projection"


def read_lighting(out_dir):
    """out/lighting.json as a dict; ValueError naming the file if missing or not a Sunshift report."""
    path = os.path.join(out_dir, "lighting.json")
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise ValueError(f"{path}: not found; run Decompose first") from None
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: unreadable ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != "sunshift-lighting/1":
        raise ValueError(f"{path}: not a Sunshift lighting report (format 'sunshift-lighting/1')")
    return doc


def _vector(doc, path, keys):
    """doc[keys[0]][keys[1]]... as 3 finite floats; ValueError naming the file and key otherwise."""
    value = doc
    for key in keys:
        value = value.get(key) if isinstance(value, dict) else None
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f"{path}: '{'.'.join(keys)}' must be 3 finite numbers, got {value!r}")
    return array


def lamp_from_sun_color(sun_color):
    """(strength W/m², linear RGB colour with max 1) of the Sun lamp that gives L_sun = sun_color."""
    sun_color = np.asarray(sun_color, dtype=np.float64)
    peak = float(sun_color.max())
    if not np.isfinite(sun_color).all() or peak <= 0.0 or sun_color.min() < 0.0:
        raise ValueError(f"the sun colour {tuple(sun_color)} must be finite, non-negative and not black")
    return math.pi * peak, tuple(float(c) for c in sun_color / peak)


def envmap_frame(doc, path):
    """The environment map's frame (columns tangent, bitangent, up) from lighting.json."""
    frame = np.asarray(doc.get("environment_map", {}).get("frame", []), dtype=np.float64)
    if frame.shape != (3, 3) or not np.isfinite(frame).all():
        raise ValueError(f"{path}: no 'environment_map.frame' (3 columns of 3 numbers); "
                         "re-run Decompose with this version")
    frame = frame.T  # stored as a list of columns
    if np.abs(frame.T @ frame - np.eye(3)).max() > 1e-4 or np.linalg.det(frame) < 0:
        raise ValueError(f"{path}: 'environment_map.frame' is not a rotation")
    return frame


# Lat-long conventions. Sunshift (envmap.cc): texel x = W (φ + π) / 2π with φ = atan2(d·t, d·b')
# in the map's frame, row 0 at the zenith. Blender's Environment Texture (measured in 3.4 by test):
# x = W (1/2 − φ_B / 2π), φ_B = atan2(d_y, d_x), same rows. So Blender must look up the direction
# D·Fᵀ·d with D = diag(1, −1, 1) (φ mirrored). The Mapping node scales before it rotates, so it
# gets scale D and rotation D·Fᵀ·D (a rotation: D·Fᵀ·D·D = D·Fᵀ).
_MIRROR = np.diag([1.0, -1.0, 1.0])


def light_like_plates(context, out_dir):
    """Aims, colours and scales the Sun lamp from out/lighting.json and makes the World
    "Sunshift World" emit out/envmap.exr. Everything is read and checked before anything changes.
    Returns (lamp, world)."""
    path = os.path.join(out_dir, "lighting.json")
    doc = read_lighting(out_dir)
    omega = _vector(doc, path, ("sun", "direction"))
    strength, color = lamp_from_sun_color(_vector(doc, path, ("sun", "color")))
    frame = envmap_frame(doc, path)
    envmap_path = os.path.join(out_dir, "envmap.exr")
    if not os.path.isfile(envmap_path):
        raise ValueError(f"{envmap_path}: not found; run Decompose first")
    lamp = sun.set_sun_lamp(context, tuple(omega))
    lamp.data.energy = strength
    lamp.data.color = color
    return lamp, set_world_from_envmap(context, envmap_path, frame)


def set_world_from_envmap(context, envmap_path, frame):
    """Makes the World "Sunshift World" emit the lat-long radiance map `envmap_path` (strength 1)
    in the map's frame, and the scene's world. Returns the world."""
    image = bpy.data.images.get(ENVMAP_IMAGE)
    if image is None:
        image = bpy.data.images.load(envmap_path)
        image.name = ENVMAP_IMAGE
    else:
        image.filepath = envmap_path
        image.reload()
    image.colorspace_settings.name = importer.linear_colorspace_name(image)

    world = bpy.data.worlds.get(WORLD_NAME) or bpy.data.worlds.new(WORLD_NAME)
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    coords = nodes.new("ShaderNodeTexCoord")
    coords.location = (-800, 0)
    mapping = nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.location = (-600, 0)
    mapping.inputs["Scale"].default_value = (1.0, -1.0, 1.0)
    rotation = Matrix((_MIRROR @ frame.T @ _MIRROR).tolist())
    mapping.inputs["Rotation"].default_value = rotation.to_euler("XYZ")
    texture = nodes.new("ShaderNodeTexEnvironment")
    texture.image = image
    texture.projection = "EQUIRECTANGULAR"
    texture.location = (-350, 0)
    background = nodes.new("ShaderNodeBackground")
    background.inputs["Strength"].default_value = 1.0
    background.location = (-50, 0)
    output = nodes.new("ShaderNodeOutputWorld")
    output.location = (150, 0)
    links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], texture.inputs["Vector"])
    links.new(texture.outputs["Color"], background.inputs["Color"])
    links.new(background.outputs["Background"], output.inputs["Surface"])
    context.scene.world = world
    return world


# --- Projection of a plate onto the proxy -----------------------------------------------------------

def imported_cameras():
    return [o for o in bpy.data.objects if o.type == "CAMERA" and importer.PROP_RESOLUTION in o]


def nearest_camera(location):
    """The imported camera whose centre is nearest to `location`; ValueError if there is none."""
    cameras = imported_cameras()
    if not cameras:
        raise ValueError("no camera imported by Sunshift: run Import Scene first")
    return min(cameras, key=lambda c: ((c.matrix_world.translation - location).length, c.name))


def proxy_objects():
    """The proxy mesh objects of the imported Sunshift collections."""
    return [o for c in bpy.data.collections if importer.PROP_SCENE in c
            for o in c.objects if o.type == "MESH"]


def _math(nodes, links, operation, a, b, location):
    node = nodes.new("ShaderNodeMath")
    node.operation = operation
    node.location = location
    for socket, value in zip(node.inputs, (a, b)):
        if isinstance(value, (int, float)):
            socket.default_value = value
        else:
            links.new(value, socket)
    return node.outputs[0]


def projection_material(camera, image):
    """The material "Sunshift Projection": `image` projected through `camera` (an imported
    Sunshift camera, pinhole part), emitted as is (Emission strength 1, so a render shows the plate's
    linear values). Per pixel, in the camera's COLMAP frame x_c = (x, −y, −z) of Blender's camera
    space: u = fx x_c / z_c + cx, v = fy y_c / z_c + cy, texture (u / W, 1 − v / H); black behind the
    camera and outside the frame. No occlusion test: surfaces hidden from that camera get the
    occluder's texture."""
    if camera is None or camera.type != "CAMERA" or importer.PROP_RESOLUTION not in camera:
        raise ValueError("select a camera imported by Sunshift")
    k = colmap_blender.pinhole_intrinsics(camera[importer.PROP_MODEL], list(camera[importer.PROP_PARAMS]))
    width, height = (float(v) for v in camera[importer.PROP_RESOLUTION])
    material = bpy.data.materials.get(PROJECTION_MATERIAL) or bpy.data.materials.new(PROJECTION_MATERIAL)
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    coords = nodes.new("ShaderNodeTexCoord")
    coords.object = camera  # Object output: positions in the camera's local (Blender camera) space
    coords.location = (-1200, 0)
    split = nodes.new("ShaderNodeSeparateXYZ")
    split.location = (-1000, 0)
    links.new(coords.outputs["Object"], split.inputs["Vector"])
    x, y, z = split.outputs
    depth = _math(nodes, links, "MULTIPLY", z, -1.0, (-800, -200))                  # z_c = −z
    # u / W = (fx / W) · x / z_c + cx / W;  1 − v / H = 1 − (fy / H) · (−y) / z_c − cy / H
    u = _math(nodes, links, "DIVIDE", x, depth, (-600, 100))
    u = _math(nodes, links, "MULTIPLY_ADD", u, k.fx / width, (-400, 100))
    u.node.inputs[2].default_value = k.cx / width
    v = _math(nodes, links, "DIVIDE", y, depth, (-600, -50))
    v = _math(nodes, links, "MULTIPLY_ADD", v, k.fy / height, (-400, -50))
    v.node.inputs[2].default_value = 1.0 - k.cy / height
    uv = nodes.new("ShaderNodeCombineXYZ")
    uv.location = (-200, 0)
    links.new(u, uv.inputs["X"])
    links.new(v, uv.inputs["Y"])
    texture = nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.extension = "CLIP"  # black outside the frame
    texture.location = (0, 0)
    links.new(uv.outputs["Vector"], texture.inputs["Vector"])
    in_front = _math(nodes, links, "GREATER_THAN", depth, 0.0, (0, -250))
    masked = nodes.new("ShaderNodeMixRGB")
    masked.blend_type = "MULTIPLY"
    masked.inputs["Fac"].default_value = 1.0
    masked.location = (300, 0)
    links.new(texture.outputs["Color"], masked.inputs["Color1"])
    links.new(in_front, masked.inputs["Color2"])
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    emission.location = (500, 0)
    links.new(masked.outputs["Color"], emission.inputs["Color"])
    output = nodes.new("ShaderNodeOutputMaterial")
    output.location = (700, 0)
    links.new(emission.outputs["Emission"], output.inputs["Surface"])
    material["sunshift_camera"] = camera.name
    return material


def plate_image(context, camera):
    """The image to project from `camera`: its live relit plate ("Sunshift <view> relit") if there
    is one, else its photo (the camera's background image)."""
    if camera is None or camera.type != "CAMERA" or importer.PROP_RESOLUTION not in camera:
        raise ValueError("select a camera imported by Sunshift")
    relit = bpy.data.images.get(relight.relit_image_name(camera[importer.PROP_VIEW]))
    if relit is not None:
        return relit
    for background in camera.data.background_images:
        if background.image is not None:
            return background.image
    return bpy.data.images.load(camera[importer.PROP_IMAGE], check_existing=True)


def assign_material(obj, material):
    """Puts `material` in the first slot of obj (adding a slot if it has none)."""
    if len(obj.data.materials) == 0:
        obj.data.materials.append(material)
    else:
        obj.data.materials[0] = material
