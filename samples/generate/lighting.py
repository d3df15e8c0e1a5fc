"""Sun lamp + physical sky, and the one place where sun angles become a direction.

Convention (used by scene_builder, the relit suns and every JSON file): elevation above the ground
plane, azimuth in degrees clockwise from world +Y towards +X (a compass bearing if +Y is north), and
    sun_direction = (cos el · sin az, cos el · cos az, sin el)      unit vector TOWARDS the sun.
Measured in Blender 3.4.1: a Nishita sky with sun_elevation = el and sun_rotation = az puts its
sun disc in exactly that direction, so the lamp and the sky agree.

Shading units (DESIGN.md "Image model"): shading = irradiance / π. A Sun lamp of strength E (W/m²)
and colour c gives, on a lit surface of normal n, Cycles DiffDir = c·E·max(0, n·ω)/π, hence
    L_sun = c · E / π.
gt_layers.measured_sun_scale re-measures that ratio on every capture render (gt/validation.json).
"""

import math

import bpy
from mathutils import Vector

SUN_ANGLE_DEG = 0.5  # angular diameter of the real sun: penumbrae of a few cm at caster distances of metres


def sun_direction(elevation_deg, azimuth_deg):
    """Unit vector towards the sun, world frame (Z up), see module doc for the angle convention."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el))


def sun_color_shading(color, strength):
    """L_sun in shading units (irradiance/π) for a Sun lamp of linear `color` and `strength` W/m²."""
    return [c * strength / math.pi for c in color]


def add_sun(color, strength):
    """Create the Sun lamp (direction is set by `aim`)."""
    data = bpy.data.lights.new("sun", type="SUN")
    data.color = color
    data.energy = strength
    data.angle = math.radians(SUN_ANGLE_DEG)
    data.cycles.cast_shadow = True
    lamp = bpy.data.objects.new("sun", data)
    bpy.context.scene.collection.objects.link(lamp)
    return lamp


def add_sky(kind, strength, turbidity=None):
    """World = sky texture -> Background(strength). `kind` is 'nishita' or 'hosek'.

    The sun disc is off: the sun is the lamp only, so no radiance is counted twice and the
    sky pixels stay in a sane range.
    """
    world = bpy.data.worlds.new("sky")
    bpy.context.scene.world = world
    world.use_nodes = True
    nodes, links = world.node_tree.nodes, world.node_tree.links
    nodes.clear()
    sky = nodes.new("ShaderNodeTexSky")
    if kind == "nishita":
        sky.sky_type = "NISHITA"
        sky.sun_disc = False
        sky.altitude = 0.0
        sky.air_density, sky.dust_density, sky.ozone_density = 1.0, 1.0, 1.0
    elif kind == "hosek":
        sky.sky_type = "HOSEK_WILKIE"
        sky.turbidity = turbidity
        sky.ground_albedo = 0.3
    else:
        raise ValueError(f"unknown sky type {kind!r} (expected 'nishita' or 'hosek')")
    bg = nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = strength
    out = nodes.new("ShaderNodeOutputWorld")
    links.new(sky.outputs["Color"], bg.inputs["Color"])
    links.new(bg.outputs["Background"], out.inputs["Surface"])
    # The sky is not a next-event light: it is reached by cosine-sampled BSDF rays only (it is smooth,
    # the disc is off). Then the only light Cycles samples is the sun lamp, in render A as in the
    # sun-only render B, and with the same seed both draw the same sun samples: S_sky = DiffDir(A) -
    # DiffDir(B) has no sun noise at shadow edges. Measured at 64 spp, 320x240: S_sky noise on lit
    # ground 3.8 % (MANUAL importance map, 256: 7.3 %) and min S_sky >= 0 (MANUAL: down to -0.11).
    # It also skips the importance-map build (seconds of sync per image at the automatic size).
    world.cycles.sampling_method = "NONE"
    world.cycles.sample_map_resolution = 256  # unused with NONE; kept small should anyone switch back
    return world


def aim(lamp, world, elevation_deg, azimuth_deg):
    """Point the lamp and the sky at the same sun; returns the sun direction."""
    d = sun_direction(elevation_deg, azimuth_deg)
    # A Sun lamp shines along its local -Z: make -Z point from the sun into the scene.
    lamp.rotation_mode = "QUATERNION"
    lamp.rotation_quaternion = (-Vector(d)).to_track_quat("-Z", "Y")
    sky = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky")
    if sky.sky_type == "NISHITA":
        sky.sun_elevation = math.radians(elevation_deg)
        sky.sun_rotation = math.radians(azimuth_deg)
    else:
        sky.sun_direction = d
    return d


def sky_record(world):
    """The sky parameters as written to gt/lighting.json."""
    sky = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky")
    strength = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground").inputs["Strength"]
    if sky.sky_type == "NISHITA":
        return {"type": "nishita", "sun_elevation_deg": math.degrees(sky.sun_elevation),
                "sun_rotation_deg": math.degrees(sky.sun_rotation), "air_density": sky.air_density,
                "dust_density": sky.dust_density, "ozone_density": sky.ozone_density,
                "altitude_m": sky.altitude, "sun_disc": sky.sun_disc, "strength": strength.default_value}
    return {"type": "hosek_wilkie", "sun_direction": list(sky.sun_direction), "turbidity": sky.turbidity,
            "ground_albedo": sky.ground_albedo, "strength": strength.default_value}
