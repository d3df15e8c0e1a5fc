# SPDX-License-Identifier: GPL-3.0-or-later
"""All Sunshift settings, in one PropertyGroup on the scene (scene.sunshift)."""
import bpy


class SunshiftView(bpy.types.PropertyGroup):
    """One decomposed view (its name is the view name); listed for the view switcher."""


def _view_changed(settings, context):
    # Late imports: properties are registered before the modules that use them.
    from . import compositor, relight
    compositor.show_view(context.scene, settings.view)
    if settings.live_relight:
        relight.relight_now(context.scene)


def _live_relight_changed(settings, context):
    from . import relight
    if settings.live_relight:
        relight.relight_now(context.scene)


class SunshiftSettings(bpy.types.PropertyGroup):
    scene_path: bpy.props.StringProperty(
        name="Scene folder", subtype="DIR_PATH",
        description="Folder with scene.json, images/, sparse/ (COLMAP text) and the proxy mesh")
    output_path: bpy.props.StringProperty(
        name="Output folder", subtype="DIR_PATH", default="//sunshift_out",
        description="Where decompose writes layers, lighting.json, casters and relit plates")
    rays_per_vertex: bpy.props.IntProperty(
        name="Rays per vertex", default=256, min=1, max=65536,
        description="Hemisphere rays per proxy vertex for the sky and indirect shading (stage 3)")
    views: bpy.props.CollectionProperty(type=SunshiftView, name="Views",
                                        description="The views decomposed into the output folder")
    view: bpy.props.StringProperty(
        name="View", update=_view_changed,
        description="The view the compositor shows (and the scene camera, if that camera was imported)")
    live_relight: bpy.props.BoolProperty(
        name="Live Relight", default=False, update=_live_relight_changed,
        description="Relight the active view whenever the Sun lamp turns or the frame changes")
    relight_tag: bpy.props.StringProperty(
        name="Tag", description="Folder name under out/relit/ for Bake Relit Plates; empty: "
                                "el<elevation>_az<azimuth> of the lamp's sun")
    decomposed_path: bpy.props.StringProperty(
        name="Decomposed folder", subtype="DIR_PATH",
        description="The absolute output folder whose layers are loaded (set by Decompose / Load Layers)")
    status: bpy.props.StringProperty(
        name="Status", description="What the last successful Sunshift operation did")
    scene_up: bpy.props.FloatVectorProperty(
        name="Scene up", size=3, default=(0.0, 0.0, 1.0), subtype="DIRECTION",
        description="The imported scene's up vector (scene.json 'up'); the horizon is normal to it")

    # "Set sun from two points": a point in shadow and the point that casts it (DESIGN.md).
    shadow_point: bpy.props.FloatVectorProperty(
        name="Shadow point", size=3, subtype="XYZ", unit="LENGTH",
        description="A point in cast shadow (stored from the 3D cursor)")
    caster_point: bpy.props.FloatVectorProperty(
        name="Caster point", size=3, subtype="XYZ", unit="LENGTH",
        description="The point whose shadow falls on the shadow point (stored from the 3D cursor)")
    has_shadow_point: bpy.props.BoolProperty(name="Shadow point stored", default=False)
    has_caster_point: bpy.props.BoolProperty(name="Caster point stored", default=False)

    # Sun from place and time (world +Y is north).
    latitude_deg: bpy.props.FloatProperty(
        name="Latitude", min=-90.0, max=90.0, precision=6,
        description="Geographic latitude in degrees, north positive")
    longitude_deg: bpy.props.FloatProperty(
        name="Longitude", min=-180.0, max=180.0, precision=6,
        description="Geographic longitude in degrees, east positive")
    time: bpy.props.StringProperty(
        name="Time", default="2003-10-17T12:30:30-07:00",
        description="Local date and time in ISO-8601 with its UTC offset")


classes = (SunshiftView, SunshiftSettings)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.sunshift = bpy.props.PointerProperty(type=SunshiftSettings)


def unregister():
    del bpy.types.Scene.sunshift
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
