# SPDX-License-Identifier: GPL-3.0-or-later
"""Background example: import a Sunshift scene folder, set the sun from it, save a .blend.

    blender -b --factory-startup --python-exit-code 1 --python docs/examples/import_scene.py -- SCENE OUT.blend

The Sunshift add-on must be installed (Preferences > Add-ons > Install, or unpacked into
$BLENDER_USER_SCRIPTS/addons/). Starts from an empty file, so OUT.blend holds only the collection
"Sunshift <scene name>" (proxy mesh + one camera per view, photos as camera backgrounds) and the
lamp "Sunshift Sun". Exits 1 with a one-line reason on bad input.
"""
import os
import sys

import addon_utils
import bpy


def fail(message):
    print(f"import_scene.py: error: {message}", file=sys.stderr)
    sys.exit(1)


def main(argv):
    if len(argv) != 2:
        fail("usage: blender -b --factory-startup --python-exit-code 1 --python import_scene.py "
             "-- SCENE OUT.blend")
    scene_dir, out_blend = (os.path.abspath(a) for a in argv)
    bpy.ops.wm.read_factory_settings(use_empty=True)  # no default cube, camera or light
    # "sunshift" as a legacy add-on (3.4, Preferences > Install); bl_ext.user_default.sunshift
    # when installed as a 4.2+ extension.
    names = [n for n in ("sunshift", "bl_ext.user_default.sunshift")
             if n in {m.__name__ for m in addon_utils.modules()}]
    if not names or addon_utils.enable(names[0], default_set=False) is None:
        fail("could not enable the Sunshift add-on: not installed (install "
             "dist/sunshift-<version>.zip) or failed to load (see the messages above)")
    settings = bpy.context.scene.sunshift
    settings.scene_path = scene_dir
    try:
        bpy.ops.sunshift.import_scene()
        bpy.ops.sunshift.set_sun()
    except RuntimeError as e:  # an operator's ERROR report, e.g. a missing photo or a bad camera
        fail(str(e).strip().removeprefix("Error: "))
    print(f"import_scene.py: {settings.status}")
    # Blender writes OUT.blend@ and renames it, so a failed save never leaves a half-written file.
    bpy.ops.wm.save_as_mainfile(filepath=out_blend, check_existing=False)
    print(f"import_scene.py: saved {out_blend}")


main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
