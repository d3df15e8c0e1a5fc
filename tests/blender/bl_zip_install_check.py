"""Inside Blender with an empty user-scripts folder: install the add-on zip the way Preferences >
Add-ons > Install does, enable it, and use it. Prints SUNSHIFT_RESULT {json}."""
import json
import os
import sys

import addon_utils
import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
zip_path, scene_dir = argv
user_addons = os.path.join(os.environ["BLENDER_USER_SCRIPTS"], "addons")
assert not os.path.exists(os.path.join(user_addons, "sunshift")), "the user-scripts folder is not empty"

assert bpy.ops.preferences.addon_install(filepath=zip_path) == {"FINISHED"}
installed = sorted(os.listdir(os.path.join(user_addons, "sunshift")))
assert bpy.ops.preferences.addon_enable(module="sunshift") == {"FINISHED"}
assert "sunshift" in {m.module for m in bpy.context.preferences.addons}

import sunshift  # noqa: E402  (the installed copy)
from sunshift import _native  # noqa: E402
assert os.path.dirname(sunshift.__file__) == os.path.join(user_addons, "sunshift"), sunshift.__file__
assert os.path.dirname(_native.__file__) == os.path.join(user_addons, "sunshift"), _native.__file__
bl_info = addon_utils.module_bl_info(sunshift)

bpy.context.scene.sunshift.scene_path = scene_dir
assert bpy.ops.sunshift.import_scene() == {"FINISHED"}
cameras = sorted(o.name for o in bpy.data.collections["Sunshift fixture_scene"].objects if o.type == "CAMERA")
assert bpy.ops.preferences.addon_disable(module="sunshift") == {"FINISHED"}
assert not hasattr(bpy.types.Scene, "sunshift")
print("SUNSHIFT_RESULT " + json.dumps({"installed": installed, "version": list(bl_info["version"]),
                                       "blender": list(bl_info["blender"]), "cameras": cameras}))
