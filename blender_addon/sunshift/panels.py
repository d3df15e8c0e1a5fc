# SPDX-License-Identifier: GPL-3.0-or-later
"""The Sunshift tab in the 3D Viewport's sidebar."""
import bpy


class SUNSHIFT_PT_main(bpy.types.Panel):
    bl_label = "Sunshift"
    bl_idname = "SUNSHIFT_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Sunshift"

    def draw(self, context):
        settings = context.scene.sunshift
        layout = self.layout
        layout.prop(settings, "scene_path")
        layout.operator("sunshift.check_scene", icon="CHECKMARK")
        if settings.last_summary:
            layout.label(text=settings.last_summary)


classes = (SUNSHIFT_PT_main,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
