"""Inside Blender: the Sun lamp operators and the panel.

set_sun from the scene, sun_from_points from stored cursor points and from two selected vertices
(selection order), the refusals (below the horizon, coincident points, nothing stored), the
not-yet-available solar position, and what the sidebar panel shows. Prints SUNSHIFT_RESULT {json}.
"""
import json
import math
import sys

import addon_utils
import bmesh
import bpy
import numpy as np
from mathutils import Euler, Vector

argv = sys.argv[sys.argv.index("--") + 1:]
scene_dir, bad_scene_dir = argv

assert addon_utils.enable("sunshift", default_set=True, handle_error=None) is not None
from sunshift import _native, panels  # noqa: E402

context = bpy.context
settings = context.scene.sunshift
result = {}


def expect_error(op, fragment, **kwargs):
    try:
        op(**kwargs)
    except RuntimeError as e:  # bpy turns an operator's ERROR report into RuntimeError
        assert fragment in str(e), str(e)
        return str(e)
    raise AssertionError(f"expected an error report containing {fragment!r}")


def lamp_axes():
    """(-Z axis = direction the lamp shines, +Z axis) of "Sunshift Sun" in world space."""
    context.view_layer.update()
    m = np.array(bpy.data.objects["Sunshift Sun"].matrix_world.to_3x3())
    return -m[:, 2], m[:, 2]


def check_lamp(omega, name):
    shines, z_axis = lamp_axes()
    omega = np.asarray(omega, dtype=np.float64) / np.linalg.norm(omega)
    error = float(np.abs(shines - (-omega)).max())
    assert error < 1e-6, (name, shines, omega)
    assert abs(np.linalg.norm(z_axis) - 1.0) < 1e-6
    result[name] = error


# --- From the scene's sun ------------------------------------------------------------------------
settings.scene_path = scene_dir
lights_before = len(bpy.data.lights)
assert bpy.ops.sunshift.set_sun() == {"FINISHED"}
omega_scene = np.asarray(_native.load_scene(scene_dir, load_images=False).sun_direction)
check_lamp(omega_scene, "scene_sun_error")
lamp = bpy.data.objects["Sunshift Sun"]
assert lamp.type == "LIGHT" and lamp.data.type == "SUN"
assert lamp.name in context.scene.objects
assert len(bpy.data.lights) == lights_before + 1
# Updating reuses the lamp (the artist's strength and colour stay).
lamp.data.energy = 4.5
assert bpy.ops.sunshift.set_sun() == {"FINISHED"}
assert len(bpy.data.lights) == lights_before + 1 and bpy.data.objects["Sunshift Sun"] == lamp
assert lamp.data.energy == 4.5

settings.scene_path = bad_scene_dir
result["bad_scene"] = expect_error(bpy.ops.sunshift.set_sun, "below the horizon")
check_lamp(omega_scene, "after_bad_scene")  # unchanged

# --- From two stored 3D-cursor points -------------------------------------------------------------
result["nothing_stored"] = expect_error(bpy.ops.sunshift.sun_from_points, "no shadow and caster point stored")
shadow, caster = Vector((1.0, 2.0, 0.0)), Vector((3.0, 1.0, 4.0))
context.scene.cursor.location = shadow
assert bpy.ops.sunshift.store_cursor(role="SHADOW") == {"FINISHED"}
result["only_shadow"] = expect_error(bpy.ops.sunshift.sun_from_points, "no caster point stored")
context.scene.cursor.location = caster
assert bpy.ops.sunshift.store_cursor(role="CASTER") == {"FINISHED"}
assert tuple(settings.shadow_point) == tuple(shadow) and tuple(settings.caster_point) == tuple(caster)
assert bpy.ops.sunshift.sun_from_points() == {"FINISHED"}
check_lamp(caster - shadow, "cursor_points_error")

# Refusals leave the lamp as it was.
context.scene.cursor.location = (3.0, 1.0, -0.5)  # caster below the shadow point
bpy.ops.sunshift.store_cursor(role="CASTER")
result["below_horizon"] = expect_error(bpy.ops.sunshift.sun_from_points, "at or below the horizon")
context.scene.cursor.location = (5.0, 2.0, 0.0)  # level with it: exactly on the horizon
bpy.ops.sunshift.store_cursor(role="CASTER")
expect_error(bpy.ops.sunshift.sun_from_points, "at or below the horizon")
context.scene.cursor.location = shadow
bpy.ops.sunshift.store_cursor(role="CASTER")
result["coincident"] = expect_error(bpy.ops.sunshift.sun_from_points, "coincide")
check_lamp(caster - shadow, "after_refusals")

# --- From two selected vertices, in selection order ------------------------------------------------
mesh = bpy.data.meshes.new("picks")
local = [(0.0, 0.0, 0.0), (0.5, -1.0, 0.2), (2.0, 1.0, 3.0)]
mesh.from_pydata(local, [], [])
obj = bpy.data.objects.new("picks", mesh)
context.scene.collection.objects.link(obj)
obj.location = (10.0, -3.0, 1.0)
obj.rotation_euler = Euler((0.0, 0.0, math.radians(90.0)))
obj.scale = (2.0, 2.0, 2.0)
context.view_layer.objects.active = obj
obj.select_set(True)
context.view_layer.update()
world = [obj.matrix_world @ Vector(p) for p in local]
bpy.ops.object.mode_set(mode="EDIT")


def select(indices):
    bm = bmesh.from_edit_mesh(mesh)
    bm.verts.ensure_lookup_table()
    for v in bm.verts:
        v.select = False
    bm.select_history.clear()
    for i in indices:
        bm.verts[i].select = True
        bm.select_history.add(bm.verts[i])
    bmesh.update_edit_mesh(mesh)


select([1, 2])  # shadow = vertex 1, caster = vertex 2
assert bpy.ops.sunshift.sun_from_points() == {"FINISHED"}
check_lamp(world[2] - world[1], "vertices_error")
select([2, 1])  # reversed: the "caster" is lower, so the sun would be below the horizon
result["vertices_reversed"] = expect_error(bpy.ops.sunshift.sun_from_points, "below the horizon")
select([0, 1, 2])
result["three_selected"] = expect_error(bpy.ops.sunshift.sun_from_points, "select exactly two vertices")
select([1, 2])
bmesh.from_edit_mesh(mesh).select_history.clear()  # e.g. box-selected: no order known
result["no_order"] = expect_error(bpy.ops.sunshift.sun_from_points, "selection order")
check_lamp(world[2] - world[1], "after_vertex_refusals")
bpy.ops.object.mode_set(mode="OBJECT")
result["vertices_outside_edit_mode"] = expect_error(bpy.ops.sunshift.sun_from_points, "enter edit mode",
                                                    source="VERTICES")

# --- Latitude / longitude / time: the SPA report's test case ----------------------------------------
settings.latitude_deg, settings.longitude_deg = 39.742476, -105.1786
settings.time = "2003-10-17T12:30:30-07:00"
assert bpy.ops.sunshift.sun_from_time() == {"FINISHED"}
shines, _ = lamp_axes()
omega = -shines  # towards the sun; with +Y north and +Z up, east is +X
result["sun_from_time_zenith"] = float(np.degrees(np.arccos(omega[2])))
result["sun_from_time_azimuth"] = float(np.degrees(np.arctan2(omega[0], omega[1])) % 360.0)
settings.time = "2003-10-17T00:30:30-07:00"  # local midnight: below the horizon, lamp unchanged
result["sun_from_time"] = expect_error(bpy.ops.sunshift.sun_from_time, "below the horizon")
settings.time = "2003-10-17T12:30:30"  # no offset
result["sun_from_time_no_offset"] = expect_error(bpy.ops.sunshift.sun_from_time, "2003-10-17T12:30:30")
settings.time = "2003-10-17T12:30:30-07:00"
bpy.ops.sunshift.sun_from_time()
result["after_sun_from_time"] = float(np.abs(lamp_axes()[0] - shines).max())
assert len(bpy.data.lights) == lights_before + 1


# --- The panel: what it shows ------------------------------------------------------------------
class Recorder:
    """Stands in for UILayout (background mode draws no UI) and records what the panel puts in it."""

    def __init__(self, log):
        self.log, self.enabled = log, True

    def box(self):
        return Recorder(self.log)

    row = column = lambda self, align=False: Recorder(self.log)

    def label(self, text="", icon="NONE"):
        self.log.append(("label", text))

    def prop(self, data, name, text=None):
        assert hasattr(data, name), name
        self.log.append(("prop", name))

    def operator(self, idname, text=None, icon="NONE"):
        assert hasattr(getattr(bpy.ops, idname.split(".")[0]), idname.split(".")[1]), idname
        self.log.append(("operator", idname, text))
        return type("OperatorProperties", (), {})()


log = []
panels.SUNSHIFT_PT_main.draw(type("Panel", (), {"layout": Recorder(log)})(), context)
operators = [entry[1] for entry in log if entry[0] == "operator"]
props = [entry[1] for entry in log if entry[0] == "prop"]
assert operators == ["sunshift.check_scene", "sunshift.import_scene", "sunshift.use_view",
                     "sunshift.set_sun", "sunshift.store_cursor", "sunshift.store_cursor",
                     "sunshift.sun_from_points", "sunshift.sun_from_time",
                     "sunshift.decompose", "sunshift.load_layers"], operators
assert props == ["scene_path", "shadow_point", "caster_point", "latitude_deg", "longitude_deg", "time",
                 "output_path", "rays_per_vertex"], props
assert ("label", settings.status) in log and settings.status.startswith("Sun from place and time"), settings.status

addon_utils.disable("sunshift", default_set=True)
print("SUNSHIFT_RESULT " + json.dumps(result))
