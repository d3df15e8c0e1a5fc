"""Inside Blender: sunshift.import_scene on the extended fixture scene.

Checks that proxy vertices projected through every Blender camera (world_to_camera_view, with the
scene set to that view's resolution and pixel aspect) land on the pixels the native COLMAP camera
gives, that failed imports leave bpy.data unchanged, and the collection / camera / photo contents.
Prints SUNSHIFT_RESULT {json}; any failed assert exits non-zero (--python-exit-code 1).
"""
import json
import os
import sys

import addon_utils
import bpy
import numpy as np
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

argv = sys.argv[sys.argv.index("--") + 1:]
scene_dir, bad_scene_dir = argv

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import _native, colmap_blender, importer  # noqa: E402

context = bpy.context
settings = context.scene.sunshift


def counts():
    return {name: len(getattr(bpy.data, name))
            for name in ("objects", "meshes", "cameras", "collections", "images", "lights")} | {
        "scene_children": len(context.scene.collection.children)}


def expect_error(op, fragment, **kwargs):
    """Calls a Sunshift operator that must report an ERROR containing `fragment`."""
    try:
        op(**kwargs)
    except RuntimeError as e:  # bpy turns an operator's ERROR report into RuntimeError
        assert fragment in str(e), str(e)
        return str(e)
    raise AssertionError(f"expected an error report containing {fragment!r}")


# --- Failed imports leave the .blend as it was -------------------------------------------------
before = counts()
errors = {}
settings.scene_path = ""
errors["no_folder"] = expect_error(bpy.ops.sunshift.import_scene, "no scene folder set")
settings.scene_path = bad_scene_dir
errors["below_horizon"] = expect_error(bpy.ops.sunshift.import_scene, "below the horizon")
settings.scene_path = os.path.join(bad_scene_dir, "does_not_exist")
errors["missing_folder"] = expect_error(bpy.ops.sunshift.import_scene, "does not exist")
assert counts() == before, (counts(), before)

# A failure in the middle of creating datablocks (after photos, mesh and some cameras exist).
real_matrix, calls = importer.Matrix, []


class InjectedFailure(Exception):
    pass


def failing_matrix(rows):
    calls.append(1)
    if len(calls) == 3:
        raise InjectedFailure("injected failure while creating the third camera")
    return real_matrix(rows)


importer.Matrix = failing_matrix
settings.scene_path = scene_dir
errors["mid_creation"] = expect_error(bpy.ops.sunshift.import_scene, "injected failure")
importer.Matrix = real_matrix
assert len(calls) == 3, calls
assert counts() == before, (counts(), before)
assert settings.status == "", settings.status  # no success was reported

# --- The import ----------------------------------------------------------------------------------
assert bpy.ops.sunshift.import_scene() == {"FINISHED"}
native_scene = _native.load_scene(scene_dir, load_images=False)
names = [v.name for v in native_scene.views]
after = counts()
assert after["objects"] == before["objects"] + 1 + len(names), (after, before)
assert after["cameras"] == before["cameras"] + len(names)
assert after["meshes"] == before["meshes"] + 1
assert after["images"] == before["images"] + len(names)
assert after["collections"] == before["collections"] + 1
collection = bpy.data.collections["Sunshift extended_scene"]
assert collection.name in context.scene.collection.children
assert sorted(o.name for o in collection.objects) == sorted(names + ["Sunshift extended_scene proxy"])
assert settings.status == ("Imported 'Sunshift extended_scene': 5 views, proxy 12 vertices / 14 "
                           "triangles; lens distortion dropped for back"), settings.status

proxy = collection.objects["Sunshift extended_scene proxy"]
vertices = np.asarray(native_scene.proxy.vertices, dtype=np.float64)
blender_vertices = np.array([proxy.matrix_world @ v.co for v in proxy.data.vertices])
assert len(proxy.data.polygons) == 14 and all(len(p.vertices) == 3 for p in proxy.data.polygons)
assert np.abs(blender_vertices - vertices).max() < 1e-6  # Z-up world, as stored
assert sorted(tuple(p.vertices) for p in proxy.data.polygons) == sorted(
    tuple(int(i) for i in t) for t in native_scene.proxy.triangles)

# The first view sets the scene camera and resolution.
assert context.scene.camera.name == names[0]
assert (context.scene.render.resolution_x, context.scene.render.resolution_y) == (64, 48)

# --- Projection: Blender camera vs native COLMAP camera -----------------------------------------
projection = {}
for view in native_scene.views:
    cam = view.camera
    obj = bpy.data.objects[view.name]
    assert bpy.ops.sunshift.use_view(camera=view.name) == {"FINISHED"}
    render = context.scene.render
    assert (render.resolution_x, render.resolution_y) == (cam.width, cam.height)
    assert list(obj[importer.PROP_RESOLUTION]) == [cam.width, cam.height]
    assert obj[importer.PROP_MODEL] == cam.model
    assert np.allclose(list(obj[importer.PROP_PARAMS]), cam.params)
    k = colmap_blender.pinhole_intrinsics(cam.model, cam.params)
    assert abs(render.pixel_aspect_y / render.pixel_aspect_x - k.fx / k.fy) < 1e-6
    assert obj.data.sensor_fit == "HORIZONTAL"
    # Blender can only represent the pinhole part; compare against exactly that native camera.
    pinhole = _native.Camera("PINHOLE", cam.width, cam.height, [k.fx, k.fy, k.cx, k.cy],
                             cam.qvec, cam.tvec)
    native_px, valid = pinhole.project(vertices)
    frame = [tuple(world_to_camera_view(context.scene, obj, Vector(p))) for p in vertices]
    in_front = np.array([f[2] > 0 for f in frame])
    blender_px = colmap_blender.colmap_pixels_from_camera_view([f[:2] for f in frame],
                                                               cam.width, cam.height)
    assert in_front[valid].all(), (view.name, valid, in_front)
    assert valid.sum() >= 6, (view.name, int(valid.sum()))
    error = float(np.abs(blender_px - native_px)[valid].max())
    # A wrong shift sign would move the off-centre views by |W - 2 cx| or |H - 2 cy| pixels.
    assert error < 0.5, (view.name, error)
    entry = {"max_error_px": error, "points": int(valid.sum()), "model": cam.model,
             "distorted": bool(obj[importer.PROP_DISTORTED])}
    if k.distortion:
        distorted_px, dvalid = cam.project(vertices)
        both = dvalid & valid
        entry["distortion_dropped_px"] = float(np.abs(distorted_px - native_px)[both].max())
    projection[view.name] = entry

assert [n for n, e in projection.items() if e["distorted"]] == ["back"]
errors["use_view_not_sunshift"] = expect_error(bpy.ops.sunshift.use_view, "select a camera imported by Sunshift",
                                               camera="Camera")  # the factory-startup camera
assert projection["offcentre"]["points"] >= 6 and projection["portrait"]["points"] >= 6

# --- Photos as camera backgrounds ---------------------------------------------------------------
for view in native_scene.views:
    data = bpy.data.objects[view.name].data
    assert data.show_background_images and len(data.background_images) == 1
    image = data.background_images[0].image
    assert os.path.samefile(bpy.path.abspath(image.filepath), view.image_path)
    assert tuple(image.size) == (view.camera.width, view.camera.height), (view.name, tuple(image.size))
    expected = "Linear" if view.image_path.endswith(".exr") else "sRGB"
    assert image.colorspace_settings.name == expected, (view.name, image.colorspace_settings.name)

# A second import of the same folder is a second collection, the first untouched.
assert bpy.ops.sunshift.import_scene() == {"FINISHED"}
assert "Sunshift extended_scene.001" in bpy.data.collections
assert len(bpy.data.images) == after["images"]  # photos are shared, not loaded twice

addon_utils.disable("sunshift", default_set=True)
print("SUNSHIFT_RESULT " + json.dumps({"projection": projection, "errors": errors}))
