# SPDX-License-Identifier: GPL-3.0-or-later
"""Background example: import a Sunshift scene folder, decompose it, relight it for a new sun,
save a .blend.

    blender -b --factory-startup --python-exit-code 1 --python docs/examples/relight_scene.py -- SCENE OUT_DIR OUT.blend [X Y Z]

The Sunshift add-on must be installed (Preferences > Add-ons > Install, or unpacked into
$BLENDER_USER_SCRIPTS/addons/). Starts from an empty file; then
  1. Import Scene (proxy + cameras) and Set Sun from Scene,
  2. Decompose into OUT_DIR (layers, lighting.json, envmap.exr) and load the layers,
  3. Light Like Plates (the lamp's colour and strength, the World from the environment map),
  4. turns the lamp to the new sun X Y Z (default: the photographed sun turned 30 degrees about the
     scene's up) and Bakes Relit Plates into OUT_DIR/relit/<tag>/,
  5. builds the compositor for the first view and saves OUT.blend.
Exits 1 with a one-line reason on bad input; OUT.blend is then not written.
"""
import math
import os
import sys

import addon_utils
import bpy
from mathutils import Matrix, Vector


def fail(message):
    print(f"relight_scene.py: error: {message}", file=sys.stderr)
    sys.exit(1)


def run(op, **kwargs):
    try:
        op(**kwargs)
    except RuntimeError as e:  # an operator's ERROR report, e.g. a missing photo or a bad camera
        fail(str(e).strip().removeprefix("Error: "))


def main(argv):
    if len(argv) not in (3, 6):
        fail("usage: blender -b --factory-startup --python-exit-code 1 --python relight_scene.py "
             "-- SCENE OUT_DIR OUT.blend [X Y Z]")
    scene_dir, out_dir, out_blend = (os.path.abspath(a) for a in argv[:3])
    try:
        new_sun = Vector([float(c) for c in argv[3:]]) if len(argv) == 6 else None
    except ValueError:
        fail(f"the new sun direction must be three numbers, got {' '.join(argv[3:])}")
    bpy.ops.wm.read_factory_settings(use_empty=True)  # no default cube, camera or light
    names = [n for n in ("sunshift", "bl_ext.user_default.sunshift")
             if n in {m.__name__ for m in addon_utils.modules()}]
    if not names or addon_utils.enable(names[0], default_set=False) is None:
        fail("could not enable the Sunshift add-on: not installed (install "
             "dist/sunshift-<version>.zip) or failed to load (see the messages above)")
    settings = bpy.context.scene.sunshift
    settings.scene_path, settings.output_path = scene_dir, out_dir

    run(bpy.ops.sunshift.import_scene)
    run(bpy.ops.sunshift.set_sun)
    run(bpy.ops.sunshift.decompose)  # blocking in background mode
    print(f"relight_scene.py: {settings.status}")
    run(bpy.ops.sunshift.light_like_plates)

    lamp = bpy.data.objects["Sunshift Sun"]
    if new_sun is None:  # the photographed sun turned 30 degrees about the scene's up
        new_sun = Matrix.Rotation(math.radians(30.0), 3, Vector(settings.scene_up)) @ lamp.matrix_world.col[2].xyz
    if new_sun.length == 0.0:
        fail("the new sun direction must not be zero")
    new_sun.normalize()
    lamp.matrix_world = Matrix.Translation(10.0 * new_sun) @ new_sun.to_track_quat("Z", "Y").to_matrix().to_4x4()
    bpy.context.view_layer.update()
    run(bpy.ops.sunshift.bake_relit)
    print(f"relight_scene.py: {settings.status}")

    run(bpy.ops.sunshift.build_compositor)
    # Blender writes OUT.blend@ and renames it, so a failed save never leaves a half-written file.
    bpy.ops.wm.save_as_mainfile(filepath=out_blend, check_existing=False)
    print(f"relight_scene.py: saved {out_blend}")


main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
