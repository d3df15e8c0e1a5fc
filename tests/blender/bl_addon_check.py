"""Inside Blender: enable the add-on, call the native module, run the operator on good and bad
scenes. Exits non-zero (via --python-exit-code) on the first failed check."""
import os
import sys

import addon_utils
import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
good_scene, bad_scene = argv

mod = addon_utils.enable("sunshift", default_set=True, handle_error=None)
assert mod is not None, "the add-on did not enable"
assert hasattr(bpy.types.Scene, "sunshift")

from sunshift import _native  # noqa: E402  (the copy inside the installed add-on)
assert os.environ["BLENDER_USER_SCRIPTS"] in _native.__file__, _native.__file__
scene = _native.load_scene(good_scene)
tracer = _native.RayTracer(scene.proxy)
maps = _native.render_view_maps(tracer, scene.views[0].camera)
coverage = float((maps["triangle_id"] >= 0).mean())
assert 0.2 < coverage < 0.9, coverage

settings = bpy.context.scene.sunshift
settings.scene_path = good_scene
result = bpy.ops.sunshift.check_scene()
assert result == {"FINISHED"}, result
assert settings.status == "3 views, 12 vertices, 14 triangles", settings.status

# A bad scene reaches the artist as an operator error report, never a crash.
settings.scene_path = bad_scene
try:
    bpy.ops.sunshift.check_scene()
    raise AssertionError("the operator should have reported an error")
except RuntimeError as e:  # bpy raises ERROR reports of operators called from Python
    assert "below the horizon" in str(e), str(e)

# register()/unregister() are symmetric: every class and the scene property go away, and come back.
from sunshift import operators, panels  # noqa: E402
names = [cls.__name__ for cls in operators.classes + panels.classes]
for cls in operators.classes:  # STYLE.md naming: SUNSHIFT_OT_x <-> "sunshift.x"
    assert cls.__name__ == "SUNSHIFT_OT_" + cls.bl_idname.split("sunshift.", 1)[1], cls.__name__
assert all(hasattr(bpy.types, n) for n in names), names
addon_utils.disable("sunshift", default_set=True)
assert not hasattr(bpy.types.Scene, "sunshift")
assert not any(hasattr(bpy.types, n) for n in names), [n for n in names if hasattr(bpy.types, n)]
assert not hasattr(bpy.types, "SunshiftSettings")
assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
assert all(hasattr(bpy.types, n) for n in names) and hasattr(bpy.types.Scene, "sunshift")
addon_utils.disable("sunshift", default_set=True)
print("SUNSHIFT_ADDON_CHECK_OK", coverage)
