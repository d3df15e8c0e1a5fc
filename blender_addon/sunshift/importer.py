# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene folder -> Blender: a collection with the proxy mesh and one camera per view.

Two phases so that a failed import leaves the .blend as it was: `plan_import` loads and validates
everything without touching bpy.data; `create_scene` then creates the datablocks and removes every
one it made if anything still fails (e.g. Blender cannot read a photo).
"""
import os
from typing import NamedTuple

import bpy
import numpy as np
from mathutils import Matrix

from . import colmap_blender, native

# Custom properties on each camera object (Blender has one render resolution per scene).
PROP_VIEW = "sunshift_view"
PROP_RESOLUTION = "sunshift_resolution"      # [W, H] of the photo
PROP_PIXEL_ASPECT = "sunshift_pixel_aspect"  # [aspect_x, aspect_y], fx / fy = aspect_y / aspect_x
PROP_MODEL = "sunshift_model"                # COLMAP model name
PROP_PARAMS = "sunshift_params"              # COLMAP params, distortion included
PROP_IMAGE = "sunshift_image"                # absolute path of the photo
PROP_DISTORTED = "sunshift_distorted"        # 1 if the Blender camera dropped lens distortion
PROP_SCENE = "sunshift_scene"                # on the collection: absolute scene folder


class ViewPlan(NamedTuple):
    name: str
    image_path: str
    width: int
    height: int
    model: str
    params: list
    intrinsics: colmap_blender.BlenderIntrinsics
    world_from_camera: np.ndarray  # 4x4 Blender matrix_world
    clip_end: float


class ImportPlan(NamedTuple):
    folder: str
    collection_name: str
    vertices: np.ndarray  # (N, 3) float32, world (Z-up) as stored
    triangles: np.ndarray  # (M, 3) int32
    views: list
    up: tuple
    scene_diagonal: float


def plan_import(folder):
    """Loads and validates a scene folder with the native module; touches nothing in bpy.data.
    Raises ValueError (bad input, with the file named) or ImportError (native module missing)."""
    if not folder.strip():
        raise ValueError("no scene folder set: choose one in the Sunshift panel")
    folder = os.path.abspath(bpy.path.abspath(folder))
    if not os.path.isdir(folder):
        raise ValueError(f"{folder}: scene folder does not exist")
    _native = native.load()
    # load_images=False still checks every photo's header and size against its camera.
    scene = _native.load_scene(folder, load_images=False)
    vertices = np.asarray(scene.proxy.vertices, dtype=np.float32)
    triangles = np.asarray(scene.proxy.triangles, dtype=np.int32)
    if len(vertices) == 0 or len(triangles) == 0:
        raise ValueError(f"{scene.proxy_path}: proxy mesh is empty")
    lo, hi = vertices.min(axis=0).astype(np.float64), vertices.max(axis=0).astype(np.float64)
    diagonal = float(np.linalg.norm(hi - lo))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    views = []
    for view in scene.views:
        cam = view.camera
        intrinsics = colmap_blender.blender_intrinsics(cam.model, cam.width, cam.height, cam.params)
        world_from_camera = colmap_blender.blender_world_from_colmap_camera(cam.rotation, cam.tvec)
        farthest = float(np.linalg.norm(corners - np.asarray(cam.center), axis=1).max())
        views.append(ViewPlan(view.name, os.path.abspath(view.image_path), cam.width, cam.height,
                              cam.model, list(cam.params), intrinsics, world_from_camera,
                              max(100.0, 2.0 * farthest)))
    name = os.path.basename(os.path.normpath(folder))
    return ImportPlan(folder, f"Sunshift {name}", vertices, triangles, views,
                      tuple(float(u) for u in scene.up), diagonal)


def linear_colorspace_name(image):
    """The name of scene-linear Rec.709 in this Blender's OCIO config ('Linear' up to 3.6,
    'Linear Rec.709' from 4.0)."""
    names = {item.identifier for item in
             image.colorspace_settings.bl_rna.properties["name"].enum_items}
    for candidate in ("Linear", "Linear Rec.709"):
        if candidate in names:
            return candidate
    raise ValueError("this Blender's colour management has no linear Rec.709 colour space")


def create_scene(context, plan):
    """Creates the collection, proxy mesh, cameras and background photos from a validated plan.
    On any failure removes what it created and re-raises. Returns the collection."""
    created = []  # (bpy.data collection, datablock), removed in reverse order on failure
    try:
        photos = []
        for view in plan.views:
            count = len(bpy.data.images)
            image = bpy.data.images.load(view.image_path, check_existing=True)
            if len(bpy.data.images) > count:  # new; an already loaded photo keeps its settings
                created.append((bpy.data.images, image))
                if view.image_path.lower().endswith(".exr"):
                    image.colorspace_settings.name = linear_colorspace_name(image)
            photos.append(image)

        collection = bpy.data.collections.new(plan.collection_name)
        created.append((bpy.data.collections, collection))
        collection[PROP_SCENE] = plan.folder

        mesh = bpy.data.meshes.new(f"{plan.collection_name} proxy")
        created.append((bpy.data.meshes, mesh))
        mesh.from_pydata(plan.vertices.tolist(), [], plan.triangles.tolist())
        mesh.update()
        proxy = bpy.data.objects.new(mesh.name, mesh)
        created.append((bpy.data.objects, proxy))
        collection.objects.link(proxy)

        display_size = max(0.01, 0.03 * plan.scene_diagonal)
        clip_start = min(0.1, max(1e-4, 1e-3 * plan.scene_diagonal))
        cameras = []
        for view, photo in zip(plan.views, photos):
            k = view.intrinsics
            data = bpy.data.cameras.new(view.name)
            created.append((bpy.data.cameras, data))
            data.sensor_fit = "HORIZONTAL"
            data.sensor_width = k.sensor_width
            data.lens = k.lens
            data.shift_x = k.shift_x
            data.shift_y = k.shift_y
            data.clip_start = clip_start
            data.clip_end = view.clip_end
            data.display_size = display_size
            data.show_background_images = True
            background = data.background_images.new()
            background.image = photo
            background.frame_method = "STRETCH"  # the frame is the photo, non-square pixels included
            background.alpha = 1.0
            obj = bpy.data.objects.new(view.name, data)
            created.append((bpy.data.objects, obj))
            obj.matrix_world = Matrix(view.world_from_camera.tolist())
            obj[PROP_VIEW] = view.name
            obj[PROP_RESOLUTION] = [view.width, view.height]
            obj[PROP_PIXEL_ASPECT] = [k.pixel_aspect_x, k.pixel_aspect_y]
            obj[PROP_MODEL] = view.model
            obj[PROP_PARAMS] = view.params
            obj[PROP_IMAGE] = view.image_path
            obj[PROP_DISTORTED] = int(k.has_distortion)
            collection.objects.link(obj)
            cameras.append(obj)

        # Linking into the scene comes last: until here nothing visible has changed.
        context.scene.collection.children.link(collection)
    except BaseException:
        for pool, block in reversed(created):
            pool.remove(block)
        raise
    settings = context.scene.sunshift
    settings.scene_up = plan.up
    use_view(context.scene, cameras[0])
    return collection


def use_view(scene, camera_object):
    """Makes an imported camera the scene camera and gives the scene its resolution and pixel
    aspect (stored on the camera because Blender has one render resolution per scene)."""
    if camera_object is None or camera_object.type != "CAMERA" or PROP_RESOLUTION not in camera_object:
        raise ValueError("select a camera imported by Sunshift")
    width, height = camera_object[PROP_RESOLUTION]
    aspect_x, aspect_y = camera_object[PROP_PIXEL_ASPECT]
    render = scene.render
    render.resolution_x, render.resolution_y = int(width), int(height)
    render.resolution_percentage = 100
    render.pixel_aspect_x, render.pixel_aspect_y = float(aspect_x), float(aspect_y)
    scene.camera = camera_object


def summary(plan):
    distorted = [v.name for v in plan.views if v.intrinsics.has_distortion]
    text = (f"{len(plan.views)} views, proxy {len(plan.vertices)} vertices / "
            f"{len(plan.triangles)} triangles")
    if distorted:
        text += f"; lens distortion dropped for {', '.join(distorted)}"
    return text
