"""Procedural courtyard: geometry and diffuse materials (no lights, no cameras).

Owns the layout of the ground-truth scene. Everything is built from one `random.Random(seed)`
(no global randomness) in a *sun frame* — metres, origin at the courtyard centre, axis `a` pointing
horizontally towards the sun, axis `b` to its left, Z up — so that the casters keep their relation
to the shadows they must cast (pole shadow climbing the free-standing wall, pergola lattice on the
paving) whatever sun azimuth is chosen. The whole layout is then placed in the world by a rotation
about Z.

Every object carries `obj["sunshift_class"]`, read by degrade.py to decide how multi-view stereo
would damage it: ground, building, wall, pergola, slat, pole, trunk, crown.
All materials are a plain Diffuse BSDF with roughness 0 (Lambertian), so Cycles' DiffCol pass is the
albedo and Combined = DiffCol x (DiffDir + DiffInd) holds exactly.
"""

import math
import random

import bmesh
import bpy
from mathutils import Matrix, Vector

GROUND_HALF_SIZE_M = 500.0  # the band between the plane's edge and the horizon stays <= 2 px
SINK_M = 0.05  # objects start 5 cm below the ground so no face is coplanar with it (no z-fighting)


# ---------------------------------------------------------------- materials
def diffuse_material(name, rgb):
    """Lambertian material of constant albedo `rgb` (linear)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*rgb, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.0  # > 0 would switch to Oren-Nayar
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    mat.diffuse_color = (*rgb, 1.0)
    return mat


def _textured_material(name, build_color):
    """Lambertian material whose colour socket is produced by `build_color(nodes, links, coord)`."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    coord = nodes.new("ShaderNodeTexCoord").outputs["Object"]
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.0
    links.new(build_color(nodes, links, coord), bsdf.inputs["Color"])
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def grass_material(rng, dark, light):
    """Two greens mixed by a low-frequency noise (albedo variation, not geometry)."""
    offset = (rng.uniform(-100, 100), rng.uniform(-100, 100), 0.0)  # seeds the noise pattern

    def color(nodes, links, coord):
        shift = nodes.new("ShaderNodeVectorMath")
        shift.operation = "ADD"
        shift.inputs[1].default_value = offset
        links.new(coord, shift.inputs[0])
        noise = nodes.new("ShaderNodeTexNoise")
        noise.noise_dimensions = "3D"
        noise.inputs["Scale"].default_value = 0.35
        noise.inputs["Detail"].default_value = 2.0
        links.new(shift.outputs["Vector"], noise.inputs["Vector"])
        mix = nodes.new("ShaderNodeMixRGB")
        links.new(noise.outputs["Fac"], mix.inputs["Fac"])
        mix.inputs["Color1"].default_value = (*dark, 1.0)
        mix.inputs["Color2"].default_value = (*light, 1.0)
        return mix.outputs["Color"]
    return _textured_material("grass", color)


def paving_material(tone_a, tone_b, mortar):
    """Brick texture: 60 x 30 cm stones of two tones, 1.5 cm dark mortar joints."""
    def color(nodes, links, coord):
        brick = nodes.new("ShaderNodeTexBrick")
        brick.inputs["Color1"].default_value = (*tone_a, 1.0)
        brick.inputs["Color2"].default_value = (*tone_b, 1.0)
        brick.inputs["Mortar"].default_value = (*mortar, 1.0)
        brick.inputs["Scale"].default_value = 1.0
        brick.inputs["Mortar Size"].default_value = 0.015
        brick.inputs["Brick Width"].default_value = 0.60
        brick.inputs["Row Height"].default_value = 0.30
        brick.inputs["Bias"].default_value = 0.0
        links.new(coord, brick.inputs["Vector"])
        return brick.outputs["Color"]
    return _textured_material("paving", color)


# ---------------------------------------------------------------- mesh helpers
def _object(name, bm, materials, cls, frame):
    """Turn a bmesh (sun-frame coordinates) into an object placed by `frame` (layout rotation)."""
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-5)
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    for m in materials:
        mesh.materials.append(m)
    obj = bpy.data.objects.new(name, mesh)
    obj.matrix_world = frame
    obj["sunshift_class"] = cls
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _add_box(bm, lo, hi, mat_index=0):
    """Axis-aligned closed box from corner `lo` to corner `hi`."""
    lo, hi = Vector(lo), Vector(hi)
    m = Matrix.Translation((lo + hi) / 2) @ Matrix.Diagonal((*(hi - lo), 1.0))
    verts = bmesh.ops.create_cube(bm, size=1.0, matrix=m)["verts"]
    for f in {f for v in verts for f in v.link_faces}:
        f.material_index = mat_index


def _add_quad(bm, corners, mat_index):
    f = bm.faces.new([bm.verts.new(c) for c in corners])
    f.material_index = mat_index
    return f


def _breaks(length, n, size):
    """Positions along a facade of `n` openings of `size` with equal margins: [0, m, m+size, ...]."""
    gap = (length - n * size) / (n + 1)
    xs = [0.0]
    for _ in range(n):
        xs += [xs[-1] + gap, xs[-1] + gap + size]
    return xs + [length]


def _add_facade(bm, origin, u, width, height, windows, mats):
    """One wall of a building, outward normal = u x Z, with window recesses (real insets).

    The facade is a grid of quads whose breaks are the window edges; window cells are then
    extruded inwards by `windows['depth']` so the recess reveals catch light and cast small shadows.
    """
    origin, u, z = Vector(origin), Vector(u).normalized(), Vector((0, 0, 1))
    normal = u.cross(z)
    xs = _breaks(width, windows["cols"], windows["width"])
    zs = [-SINK_M] + [windows["sill"] + k * windows["pitch"] + d
                      for k in range(windows["rows"]) for d in (0.0, windows["height"])] + [height]
    grid = [[bm.verts.new(origin + u * x + z * zz) for zz in zs] for x in xs]
    recesses = []
    for i in range(len(xs) - 1):
        for j in range(len(zs) - 1):
            f = bm.faces.new([grid[i][j], grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]])
            f.material_index = mats["wall"]
            if i % 2 == 1 and j % 2 == 1:
                recesses.append(f)
    for f in recesses:
        f.material_index = mats["window"]
        new = bmesh.ops.extrude_discrete_faces(bm, faces=[f])["faces"][0]
        bmesh.ops.translate(bm, vec=-normal * windows["depth"], verts=list(new.verts))
        for edge in new.edges:  # the reveals (side faces) are wall, the back face is the window
            for side in edge.link_faces:
                if side is not new:
                    side.material_index = mats["wall"]


# ---------------------------------------------------------------- scene parts
def _building(rng, name, lo, hi, height, wall_colors, frame):
    """Closed box building: one albedo per facade, dark window recesses, grey flat roof."""
    mats = [diffuse_material(f"{name}_wall{k}", c) for k, c in enumerate(wall_colors)]
    mats += [diffuse_material(f"{name}_window", (0.05, 0.06, 0.07)),
             diffuse_material(f"{name}_roof", (0.30, 0.29, 0.28))]
    win_idx, roof_idx = len(wall_colors), len(wall_colors) + 1
    rows = 1 + int((height - 2.4) // 2.4)  # storeys whose window top stays >= 0.3 m below the roof
    windows = {"sill": 0.9, "height": 1.2, "pitch": 2.4, "rows": rows, "depth": rng.uniform(0.2, 0.3)}
    (x0, y0), (x1, y1) = lo, hi
    # Counter-clockwise walk seen from above: u x Z points outwards on every facade.
    sides = [((x0, y0), (1, 0), x1 - x0), ((x1, y0), (0, 1), y1 - y0),
             ((x1, y1), (-1, 0), x1 - x0), ((x0, y1), (0, -1), y1 - y0)]
    bm = bmesh.new()
    for k, (o, u, length) in enumerate(sides):
        w = dict(windows, width=1.0, cols=max(1, int(length // 2.6)))
        _add_facade(bm, (*o, 0.0), (*u, 0.0), length, height, w, {"wall": k % len(wall_colors), "window": win_idx})
    _add_quad(bm, [(x0, y0, height), (x1, y0, height), (x1, y1, height), (x0, y1, height)], roof_idx)
    _add_quad(bm, [(x0, y1, -SINK_M), (x1, y1, -SINK_M), (x1, y0, -SINK_M), (x0, y0, -SINK_M)], roof_idx)
    return _object(name, bm, mats, "building", frame)


def _pergola(rng, centre, size, height, frame):
    """Four posts and two beams (class 'pergola') plus thin slats (class 'slat': the lattice shadow)."""
    cx, cy = centre
    sx, sy = size
    post, beam_h = 0.10, 0.16
    wood = diffuse_material("pergola_wood", (0.42, 0.30, 0.20))
    bm = bmesh.new()
    for px in (cx - sx / 2, cx + sx / 2 - post):
        for py in (cy - sy / 2, cy + sy / 2 - post):
            _add_box(bm, (px, py, -SINK_M), (px + post, py + post, height))
    for py in (cy - sy / 2, cy + sy / 2 - post):
        _add_box(bm, (cx - sx / 2 - 0.2, py, height), (cx + sx / 2 + 0.2, py + post, height + beam_h))
    frame_obj = _object("pergola", bm, [wood], "pergola", frame)

    slat_w, pitch = rng.uniform(0.04, 0.06), rng.uniform(0.22, 0.30)
    bm = bmesh.new()
    n = int((sx + 0.3) // pitch)
    x = cx - (n - 1) * pitch / 2
    for _ in range(n):
        _add_box(bm, (x - slat_w / 2, cy - sy / 2 - 0.25, height + beam_h),
                 (x + slat_w / 2, cy + sy / 2 + 0.25, height + beam_h + 0.10))
        x += pitch
    slats = _object("pergola_slats", bm, [wood], "slat", frame)
    return [frame_obj, slats]


def _pole(centre, height, radius, frame):
    bm = bmesh.new()
    m = Matrix.Translation((*centre, (height - SINK_M) / 2))  # spans z in [-SINK_M, height]
    bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=radius, radius2=radius,
                          depth=height + SINK_M, matrix=m)
    return _object("pole", bm, [diffuse_material("pole_metal", (0.25, 0.26, 0.27))], "pole", frame)


def _displaced_icosphere(bm, rng, centre, radius):
    """Icosphere whose radius is modulated by a few random low-frequency bumps (a leafy crown)."""
    verts = bmesh.ops.create_icosphere(bm, subdivisions=3, radius=1.0)["verts"]
    bumps = [(Vector((rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1))).normalized(), rng.uniform(0.08, 0.18))
             for _ in range(6)]
    for v in verts:
        d = v.co.normalized()
        r = radius * (1.0 + sum(a * math.exp(-4.0 * (1.0 - d.dot(c))) for c, a in bumps))
        v.co = Vector(centre) + d * r


def _tree(rng, name, base, frame):
    """Cylinder trunk (class 'trunk') and a crown of 3 overlapping displaced icospheres ('crown')."""
    trunk_h, trunk_r = rng.uniform(2.2, 2.8), rng.uniform(0.12, 0.18)
    bm = bmesh.new()
    m = Matrix.Translation((*base, (trunk_h + 0.6 - SINK_M) / 2))  # reaches 0.6 m into the crown
    bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=trunk_r, radius2=trunk_r * 0.8,
                          depth=trunk_h + 0.6 + SINK_M, matrix=m)
    trunk = _object(f"{name}_trunk", bm, [diffuse_material(f"{name}_bark", (0.20, 0.14, 0.10))], "trunk", frame)
    bm = bmesh.new()
    top = trunk_h + rng.uniform(0.9, 1.2)
    for _ in range(3):
        c = (base[0] + rng.uniform(-0.6, 0.6), base[1] + rng.uniform(-0.6, 0.6), top + rng.uniform(-0.3, 0.4))
        _displaced_icosphere(bm, rng, c, rng.uniform(0.9, 1.3))
    green = (rng.uniform(0.05, 0.09), rng.uniform(0.16, 0.24), rng.uniform(0.04, 0.07))
    crown = _object(f"{name}_crown", bm, [diffuse_material(f"{name}_leaves", green)], "crown", frame)
    return [trunk, crown]


def _wall(centre, length, height, thickness, frame):
    """Free-standing wall facing the sun (its face normal is the frame's +a axis)."""
    cx, cy = centre
    bm = bmesh.new()
    _add_box(bm, (cx - thickness / 2, cy - length / 2, -SINK_M), (cx + thickness / 2, cy + length / 2, height))
    return _object("garden_wall", bm, [diffuse_material("wall_render", (0.62, 0.58, 0.52))], "wall", frame)


def _ground_cells(paving, paints):
    """Split the ground square into rectangles along every region edge; label each by region.

    Regions as geometry (one material per face) rather than shader masks: simple materials are
    cheaper per sample, and the albedo edges are exact polygon edges.
    Returns [(x0, x1, y0, y1, label)] with label 0 grass, 1 paving, 2 paint.
    """
    s = GROUND_HALF_SIZE_M

    def inside(r, x, y):
        return r[0] < x < r[1] and r[2] < y < r[3]
    xs = sorted({-s, s, paving[0], paving[1], *[v for r in paints for v in r[:2]]})
    ys = sorted({-s, s, paving[2], paving[3], *[v for r in paints for v in r[2:]]})
    cells = []
    for x0, x1 in zip(xs, xs[1:]):
        for y0, y1 in zip(ys, ys[1:]):
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            label = 2 if any(inside(r, cx, cy) for r in paints) else 1 if inside(paving, cx, cy) else 0
            cells.append((x0, x1, y0, y1, label))
    return cells


def _ground(rng, frame):
    """Ground plane z = 0: grass, a brick-paved courtyard, four 10 cm white painted lines."""
    paving = (-8.5 + rng.uniform(-0.5, 0.5), 8.0 + rng.uniform(-0.5, 0.5),
              -7.5 + rng.uniform(-0.5, 0.5), 8.0 + rng.uniform(-0.5, 0.5))
    # Three parallel lines across the open part of the paving, plus one perpendicular.
    y0 = rng.uniform(-6.5, -5.5)
    paints = [(-0.5 + 2.6 * k - 0.05, -0.5 + 2.6 * k + 0.05, y0, y0 + 4.5) for k in range(3)]
    paints.append((-0.55, 4.75, y0 - 0.10, y0))
    mats = [grass_material(rng, (0.12, 0.22, 0.06), (0.20, 0.33, 0.10)),
            paving_material((0.42, 0.40, 0.36), (0.50, 0.46, 0.40), (0.16, 0.15, 0.14)),
            diffuse_material("paint", (0.80, 0.80, 0.76))]
    bm = bmesh.new()
    for x0, x1, c0, c1, label in _ground_cells(paving, paints):
        _add_quad(bm, [(x0, c0, 0.0), (x1, c0, 0.0), (x1, c1, 0.0), (x0, c1, 0.0)], label)
    return _object("ground", bm, mats, "ground", frame)


def build_scene(rng: random.Random, sun_azimuth_deg: float):
    """Create all scene objects; returns them as a list. Layout in the sun frame, see module doc.

    The sun frame's +a axis (local X) is rotated to point at the sun's azimuth (degrees clockwise
    from world +Y, the same convention as lighting.sun_direction).
    """
    # Local +X must map to the horizontal sun direction (sin az, cos az, 0): rotate by 90° - az.
    frame = Matrix.Rotation(math.radians(90.0 - sun_azimuth_deg), 4, "Z")
    objs = [_ground(rng, frame)]
    # Building A stands on the far side (away from the sun): its sunlit facade faces the courtyard.
    h_a = rng.uniform(5.0, 6.0)
    objs.append(_building(rng, "building_a", (-8.0, -2.0 + rng.uniform(-0.5, 0.5)), (-4.0, 5.0), h_a,
                          [(0.70, 0.62, 0.48), (0.55, 0.30, 0.22), (0.66, 0.66, 0.63), (0.62, 0.50, 0.30)], frame))
    # Building B on the sun side: it casts a large shadow across the courtyard.
    if rng.random() < 0.8:
        h_b = rng.uniform(4.6, 5.4)
        objs.append(_building(rng, "building_b", (4.5, -7.5), (7.5, -4.0 + rng.uniform(-0.3, 0.3)), h_b,
                              [(0.45, 0.50, 0.55), (0.72, 0.70, 0.64)], frame))
    # Pergola on the sun side of the paving centre: its lattice shadow falls ~3 m further on.
    objs += _pergola(rng, (2.0 + rng.uniform(-0.3, 0.3), 3.0 + rng.uniform(-0.3, 0.3)), (3.0, 2.6),
                     rng.uniform(2.4, 2.7), frame)
    # Pole 3 m sunward of the free-standing wall: its shadow climbs the wall's sunlit face.
    wall_c = (-1.5, -3.5 + rng.uniform(-0.5, 0.5))
    objs.append(_wall(wall_c, rng.uniform(4.5, 5.5), rng.uniform(1.7, 2.0), 0.22, frame))
    objs.append(_pole((wall_c[0] + 3.0, wall_c[1] + rng.uniform(-0.8, 0.8)), 4.0, 0.05, frame))
    objs += _tree(rng, "tree_1", (5.0 + rng.uniform(-0.4, 0.4), 0.5 + rng.uniform(-0.4, 0.4)), frame)
    objs += _tree(rng, "tree_2", (-2.5 + rng.uniform(-0.4, 0.4), 7.0 + rng.uniform(-0.4, 0.4)), frame)
    return objs
