# SPDX-License-Identifier: GPL-3.0-or-later
"""Relight: the active view relit for the Sun lamp's direction, live, and relit plates baked for
every view (stage 9 in the native module).

Live relight: a depsgraph handler and a frame-change handler watch the lamp "Sunshift Sun"; when
its direction changes they schedule one relight through a timer (THROTTLE_S later, with the
latest direction: turning the lamp coalesces into a few relights). Background mode has no timers,
so there the handlers relight at once. The native `Relighter` of a view is prepared once (it
loads the scene and traces the view's pixels) and cached; a new sun then costs one shadow query.
Handlers never raise: an error stops live relight and goes to the status line and the console.
"""
import os

import bpy
from bpy.app.handlers import persistent
from mathutils import Vector

from . import compositor, native, sun

THROTTLE_S = 0.1       # a relight at most this long after the lamp moved
_SAME_SUN = 1e-7       # directions closer than this (max abs component) are the same sun
_relighters = {}       # (out_dir, view) -> _native.Relighter
_last_sun = {}         # scene name -> the direction last relit
_scheduled = set()     # scene names with a relight timer pending


def relit_image_name(view):
    return f"Sunshift {view} relit"


def relighter(out_dir, view):
    """The native Relighter of one decomposed view, prepared once per (out folder, view)."""
    key = (out_dir, view)
    if key not in _relighters:
        _relighters[key] = native.load().Relighter(out_dir, view)
    return _relighters[key]


def forget_relighters():
    """Drops the prepared relighters (after a new decomposition into the same folder)."""
    _relighters.clear()
    _last_sun.clear()


def lamp_direction():
    """ω_sun of the lamp "Sunshift Sun" (its +Z axis, world), or ValueError if there is none."""
    lamp = bpy.data.objects.get(sun.SUN_OBJECT_NAME)
    if lamp is None or lamp.type != "LIGHT" or lamp.data.type != "SUN":
        raise ValueError(f"no Sun lamp '{sun.SUN_OBJECT_NAME}': use Set Sun from Scene first")
    z = lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))
    if z.length == 0.0:
        raise ValueError(f"the lamp '{sun.SUN_OBJECT_NAME}' has a zero scale: no direction")
    return tuple(z.normalized())


def float_image(name, width, height, pixels):
    """A float image datablock holding `pixels` (flat RGBA float32, rows bottom-up: Blender's
    Image.pixels, as the native `Relighter.blender_images` writes them), linear values as they are
    (Non-Color, set before the pixels). Resized if it exists."""
    image = bpy.data.images.get(name)
    if image is not None and (not image.is_float or tuple(image.size) != (width, height)):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, width, height, alpha=False, float_buffer=True)
    # Only when it differs: setting it, even to the same name, frees the pixel buffer that
    # foreach_set then rebuilds (11 ms of a 12 ms hand-over per 1-MP image, measured).
    if image.colorspace_settings.name != "Non-Color":
        image.colorspace_settings.name = "Non-Color"
    image.pixels.foreach_set(pixels)
    image.update()
    return image


def relight_active_view(scene, direction=None):
    """Relights the scene's active view for `direction` (default: the lamp's): the native relit
    image into "Sunshift <view> relit", and, if the Sunshift compositor tree exists, the new sun's
    visibility, sun shading and weights into the "Sunshift Relight" group. Returns the weights."""
    settings = scene.sunshift
    out_dir, view = settings.decomposed_path, settings.view
    if not out_dir or not view:
        raise ValueError("no decomposition loaded: run Decompose or Load Layers first")
    direction = tuple(direction) if direction is not None else lamp_direction()
    r = relighter(out_dir, view)
    feed_compositor = compositor.has_tree(scene)
    # One shadow query, and every image already in Blender's pixel layout (RGBA, rows bottom-up):
    # numpy's RGB -> RGBA copies, flips and the S_sun' product cost more than the relight itself.
    relit, visibility, sun_shading = r.blender_images(direction, sun_shading=feed_compositor)  # ValueError below the horizon
    weights = r.weights(direction)
    float_image(relit_image_name(view), r.width, r.height, relit)
    if feed_compositor:
        compositor.use_new_sun(scene, float_image(f"Sunshift {view} new visibility", r.width, r.height, visibility),
                               float_image(f"Sunshift {view} new sun shading", r.width, r.height, sun_shading),
                               weights)
    _last_sun[scene.name] = direction
    return weights


def _sun_moved(scene):
    try:
        direction = lamp_direction()
    except ValueError:
        return False
    last = _last_sun.get(scene.name)
    return last is None or max(abs(a - b) for a, b in zip(direction, last)) > _SAME_SUN


def relight_now(scene):
    """Live relight of the active view now; errors stop live relight (status line, console)."""
    _relight_now(scene.name)


def _relight_now(scene_name):
    _scheduled.discard(scene_name)
    scene = bpy.data.scenes.get(scene_name)
    if scene is None or not scene.sunshift.live_relight:
        return None
    try:
        weights = relight_active_view(scene)
        scene.sunshift.status = "Live relight: '{}', w_sun ({:.3f}, {:.3f}, {:.3f})".format(
            scene.sunshift.view, *weights["sun"])
    except Exception as e:  # a handler must not raise: stop, and say why
        scene.sunshift.live_relight = False
        scene.sunshift.status = f"Live relight stopped: {e}"
        print(f"Sunshift: live relight stopped: {type(e).__name__}: {e}")
    return None  # a one-shot timer


def _on_change(scene, _depsgraph=None):
    if not scene.sunshift.live_relight or scene.name in _scheduled or not _sun_moved(scene):
        return
    if bpy.app.background:  # no event loop, no timers
        _relight_now(scene.name)
        return
    _scheduled.add(scene.name)
    bpy.app.timers.register(lambda: _relight_now(scene.name), first_interval=THROTTLE_S)


@persistent
def _depsgraph_handler(scene, depsgraph):
    _on_change(scene, depsgraph)


@persistent
def _frame_handler(scene, depsgraph=None):
    _on_change(scene, depsgraph)


@persistent
def _load_handler(*_args):
    forget_relighters()  # another .blend: another decomposition perhaps
    _scheduled.clear()


def bake(scene, tag, progress=None):
    """Writes out/relit/<tag>/<view>.exr (+ .png) for every view for the lamp's direction and loads
    the EXRs as images "Sunshift <view> relit <tag>". Returns the native report (relight.json)."""
    settings = scene.sunshift
    out_dir = settings.decomposed_path
    if not out_dir:
        raise ValueError("no decomposition loaded: run Decompose or Load Layers first")
    report = native.load().relight(out_dir, sun_direction=lamp_direction(), tag=tag, progress=progress)
    folder = os.path.join(out_dir, "relit", report["tag"])
    for name in sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".exr")):
        image_name = f"{relit_image_name(name)} {report['tag']}"
        path = os.path.join(folder, f"{name}.exr")
        image = bpy.data.images.get(image_name)
        if image is None:
            image = bpy.data.images.load(path)
            image.name = image_name
        else:
            image.filepath = path
            image.reload()
        image.colorspace_settings.name = "Non-Color"
        image.use_fake_user = True  # kept in the .blend while nothing uses it
    return report


def register():
    bpy.app.handlers.depsgraph_update_post.append(_depsgraph_handler)
    bpy.app.handlers.frame_change_post.append(_frame_handler)
    bpy.app.handlers.load_post.append(_load_handler)


def unregister():
    for handlers, fn in ((bpy.app.handlers.depsgraph_update_post, _depsgraph_handler),
                         (bpy.app.handlers.frame_change_post, _frame_handler),
                         (bpy.app.handlers.load_post, _load_handler)):
        if fn in handlers:
            handlers.remove(fn)
    forget_relighters()
    _scheduled.clear()
