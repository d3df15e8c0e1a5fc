# SPDX-License-Identifier: GPL-3.0-or-later
"""All Sunshift settings, in one PropertyGroup on the scene (scene.sunshift)."""
import bpy


class SunshiftSettings(bpy.types.PropertyGroup):
    scene_path: bpy.props.StringProperty(
        name="Scene folder", subtype="DIR_PATH",
        description="Folder with scene.json, images/, sparse/ (COLMAP text) and the proxy mesh")
    output_path: bpy.props.StringProperty(
        name="Output folder", subtype="DIR_PATH", default="//sunshift_out",
        description="Where decompose writes layers, lighting.json, casters and relit plates")
    last_summary: bpy.props.StringProperty(
        name="Summary", description="What the last scene check found", options={"SKIP_SAVE"})


classes = (SunshiftSettings,)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.sunshift = bpy.props.PointerProperty(type=SunshiftSettings)


def unregister():
    del bpy.types.Scene.sunshift
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
