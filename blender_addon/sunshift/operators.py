# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators. Each catches native errors and reports them: an artist never sees a crash."""
import bpy

from . import native


class SUNSHIFT_OT_check_scene(bpy.types.Operator):
    """Load the scene folder with the native module and report its views, proxy and sun"""
    bl_idname = "sunshift.check_scene"
    bl_label = "Check Scene"
    bl_options = {"REGISTER"}

    def execute(self, context):
        settings = context.scene.sunshift
        path = bpy.path.abspath(settings.scene_path)
        try:
            _native = native.load()
            scene = _native.load_scene(path, load_images=False)
        except (ImportError, ValueError, RuntimeError) as e:
            self.report({"ERROR"}, f"Sunshift: {e}")
            return {"CANCELLED"}
        stats = scene.proxy.stats()
        settings.last_summary = (f"{len(scene.views)} views, {stats['vertices']} vertices, "
                                 f"{stats['triangles']} triangles")
        self.report({"INFO"}, f"Sunshift: {settings.last_summary}")
        return {"FINISHED"}


classes = (SUNSHIFT_OT_check_scene,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
