# SPDX-License-Identifier: GPL-3.0-or-later
"""The Sunshift tab in the 3D Viewport's sidebar: scene folder, import, sun, decompose, compositor,
authoring, relight, status."""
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

        box = layout.box()
        box.label(text="Scene", icon="FILE_FOLDER")
        box.prop(settings, "scene_path", text="")
        row = box.row(align=True)
        row.operator("sunshift.check_scene", text="Check", icon="CHECKMARK")
        row.operator("sunshift.import_scene", text="Import", icon="IMPORT")
        box.operator("sunshift.use_view", text="Use Selected View", icon="OUTLINER_OB_CAMERA")

        box = layout.box()
        box.label(text="Sun", icon="LIGHT_SUN")
        box.operator("sunshift.set_sun", icon="LIGHT_SUN")
        box.label(text="Store the 3D cursor as:")
        row = box.row(align=True)
        op = row.operator("sunshift.store_cursor", text="Shadow", icon="PIVOT_CURSOR")
        op.role = "SHADOW"
        op = row.operator("sunshift.store_cursor", text="Caster", icon="PIVOT_CURSOR")
        op.role = "CASTER"
        col = box.column(align=True)
        col.enabled = False  # read-only display of what is stored
        if settings.has_shadow_point:
            col.prop(settings, "shadow_point")
        if settings.has_caster_point:
            col.prop(settings, "caster_point")
        box.operator("sunshift.sun_from_points", icon="DRIVER_DISTANCE")
        col = box.column(align=True)
        col.prop(settings, "latitude_deg")
        col.prop(settings, "longitude_deg")
        col.label(text="Local time with UTC offset:")
        col.prop(settings, "time", text="")
        col.operator("sunshift.sun_from_time", icon="TIME")

        box = layout.box()
        box.label(text="Decompose", icon="NODE_COMPOSITING")
        box.prop(settings, "output_path", text="")
        box.prop(settings, "rays_per_vertex")
        row = box.row(align=True)
        row.operator("sunshift.decompose", icon="PLAY")
        row.operator("sunshift.load_layers", icon="FILE_IMAGE")
        if len(settings.views):
            box.prop_search(settings, "view", settings, "views", icon="OUTLINER_OB_CAMERA")
            box.operator("sunshift.build_compositor", icon="NODETREE")
            col = box.column(align=True)
            col.operator("sunshift.light_like_plates", icon="WORLD")
            col.operator("sunshift.project_plate", icon="MOD_UVPROJECT")

            box = layout.box()
            box.label(text="Relight", icon="LIGHT_SUN")
            box.prop(settings, "live_relight")
            col = box.column(align=True)
            col.prop(settings, "relight_tag")
            col.operator("sunshift.bake_relit", icon="RENDER_STILL")

        if settings.status:
            layout.label(text=settings.status)


classes = (SUNSHIFT_PT_main,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
