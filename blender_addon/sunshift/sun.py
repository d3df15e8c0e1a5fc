# SPDX-License-Identifier: GPL-3.0-or-later
"""The Sun lamp "Sunshift Sun" and the ways to aim it.

Convention (DESIGN.md): omega_sun is the unit vector from the scene towards the sun. A Blender sun
lamp shines along its local -Z axis, so the lamp's +Z axis is set to omega_sun.
"""
import bmesh
import bpy
from mathutils import Matrix, Vector

SUN_OBJECT_NAME = "Sunshift Sun"
_SUN_ANGLE_RAD = 0.00935  # angular diameter of the sun, 0.536 deg: sharp shadows like the photos
_MIN_POINT_DISTANCE = 1e-6  # scene units; closer shadow/caster points give no direction


def check_above_horizon(omega, up):
    """Raises ValueError unless omega is strictly above the horizon plane (normal `up`)."""
    up = Vector(up).normalized()
    if Vector(omega).dot(up) <= 0.0:
        raise ValueError(f"the sun direction ({omega[0]:.3f}, {omega[1]:.3f}, {omega[2]:.3f}) is at "
                         "or below the horizon: the caster point must be higher than the shadow point")


def direction_from_points(shadow_point, caster_point, up):
    """omega_sun = normalize(caster - shadow) (DESIGN.md "two points"), checked above the horizon."""
    d = Vector(caster_point) - Vector(shadow_point)
    if d.length <= _MIN_POINT_DISTANCE:
        raise ValueError("the shadow point and the caster point coincide: pick two different points")
    omega = d.normalized()
    check_above_horizon(omega, up)
    return omega


def points_from_edit_mesh(obj):
    """(shadow, caster) world positions from the two selected vertices of a mesh in edit mode, in
    the order they were selected (first = shadow point, second = caster point)."""
    if obj is None or obj.type != "MESH" or obj.mode != "EDIT":
        raise ValueError("enter edit mode on a mesh and select the shadow vertex, then the caster vertex")
    bm = bmesh.from_edit_mesh(obj.data)
    selected = sum(1 for v in bm.verts if v.select)
    if selected != 2:
        raise ValueError(f"select exactly two vertices (shadow point first, then caster point); "
                         f"{selected} selected")
    ordered = [e for e in bm.select_history if isinstance(e, bmesh.types.BMVert) and e.select]
    if len(ordered) != 2:
        raise ValueError("the selection order of the two vertices is unknown: click the shadow "
                         "vertex, then shift-click the caster vertex")
    return tuple(obj.matrix_world @ v.co for v in ordered)


def set_sun_lamp(context, omega):
    """Creates or updates the Sun lamp so that its +Z axis is omega (it shines along -omega).
    Returns the lamp object."""
    omega = Vector(omega).normalized()
    obj = bpy.data.objects.get(SUN_OBJECT_NAME)
    if obj is not None and (obj.type != "LIGHT" or obj.data.type != "SUN"):
        raise ValueError(f"an object named '{SUN_OBJECT_NAME}' exists and is not a Sun lamp: "
                         "rename or delete it")
    if obj is None:
        light = bpy.data.lights.new(SUN_OBJECT_NAME, type="SUN")
        light.angle = _SUN_ANGLE_RAD
        obj = bpy.data.objects.new(SUN_OBJECT_NAME, light)
        distance = 10.0
    else:
        distance = max(obj.matrix_world.translation.length, 1.0)
    if context.scene.objects.get(obj.name) is None:
        context.scene.collection.objects.link(obj)
    # Any rotation whose Z column is omega; 'Y' as the secondary axis keeps it stable and unique.
    rotation = omega.to_track_quat("Z", "Y").to_matrix().to_4x4()
    obj.matrix_world = Matrix.Translation(omega * distance) @ rotation
    return obj
