"""bench/reveal_oracle.py: its recess rendering puts a window reveal's cast shadow where the geometry
says (d·tan of the sun's angle, projected), to within a pixel, and its caster range cuts it."""
import importlib.util
import math
import os
import sys

import numpy as np

from conftest import SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "reveal_oracle.py")
DEPTH_M = 0.25                          # the recess behind the wall plane x = 0
OPENING_Y, OPENING_Z = (-0.5, 0.5), (1.0, 2.0)
FOCAL, DIST_M = 400.0, 5.0              # camera on the wall's normal at (5, 0, 1.5), looking at -x


def load_bench():
    sys.path.insert(0, os.path.dirname(BENCH))
    spec = importlib.util.spec_from_file_location("reveal_oracle", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def quad(verts, tris, a, b, c, d):
    """Two triangles a-b-c, a-c-d (counter-clockwise seen from the side the normal points to)."""
    base = len(verts)
    verts += [a, b, c, d]
    tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]


def recessed_window():
    """A 4 x 3 m wall facing +x with a 1 x 1 m opening recessed DEPTH_M: back face and four reveals."""
    (y0, y1), (z0, z1), d = OPENING_Y, OPENING_Z, -DEPTH_M
    verts, tris = [], []
    for ya, yb, za, zb in ((-2, y0, 0, 3), (y1, 2, 0, 3), (y0, y1, 0, z0), (y0, y1, z1, 3)):  # wall around it
        quad(verts, tris, (0, ya, za), (0, yb, za), (0, yb, zb), (0, ya, zb))
    quad(verts, tris, (d, y0, z0), (d, y1, z0), (d, y1, z1), (d, y0, z1))  # back face, normal +x
    quad(verts, tris, (0, y0, z1), (0, y1, z1), (d, y1, z1), (d, y0, z1))  # soffit, normal -z
    quad(verts, tris, (0, y1, z0), (0, y0, z0), (d, y0, z0), (d, y1, z0))  # sill, normal +z
    quad(verts, tris, (0, y0, z0), (0, y0, z1), (d, y0, z1), (d, y0, z0))  # left reveal, normal +y
    quad(verts, tris, (0, y1, z1), (0, y1, z0), (d, y1, z0), (d, y1, z1))  # right reveal, normal -y
    return np.array(verts, np.float32), np.array(tris, np.int32)


def camera(native):
    # camera axes in world: x right = +y, y down = -z, z forward = -x (COLMAP: x_cam = R x_world + t)
    rot = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    center = np.array([DIST_M, 0.0, 1.5])
    return native.Camera("PINHOLE", 320, 240, [FOCAL, FOCAL, 160.0, 120.0], native.qvec_from_rotation(rot),
                         -rot @ center)


def crossing(v):
    """Where a 1-D profile of v (pixel i's centre at i + 0.5) crosses 0.5, linearly interpolated."""
    i = int(np.nonzero(np.diff(np.sign(v - 0.5)))[0][0])
    return i + 0.5 + (0.5 - v[i]) / (v[i + 1] - v[i])


def test_the_reveals_shadow_band_sits_where_the_geometry_puts_it(native):
    diag = load_bench()
    verts, tris = recessed_window()
    tracer = native.RayTracer(native.Mesh(verts, tris))
    cam = camera(native)
    elevation, azimuth = math.radians(45.0), math.radians(30.0)
    omega = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                      math.sin(elevation)])
    back_dist = DIST_M + DEPTH_M

    def render(ys, xs, t_far=np.inf):
        return diag.model_visibility(tracer, verts.astype(np.float64), tris, cam, omega, ys.astype(float),
                                     xs.astype(float), 6, t_far, 1.5)

    # The soffit's shadow on the back face: a back-face point at height z is shadowed where its sun
    # ray, crossing the depth, rises above the opening's top: z > z1 - d·ω_z/ω_x.
    z_edge = OPENING_Z[1] - DEPTH_M * omega[2] / omega[0]
    row_edge = 120.0 - FOCAL * (z_edge - 1.5) / back_dist
    rows = np.arange(85, 118)
    v = render(rows, np.full(rows.shape, 160))
    assert v[:5].max() < 0.05 and v[-5:].min() > 0.95
    assert abs(rows[0] + crossing(v) - row_edge) < 1.0
    # The right reveal's shadow on the back face: y > y1 - d·ω_y/ω_x, at a height below the soffit's band.
    y_edge = OPENING_Y[1] - DEPTH_M * omega[1] / omega[0]
    col_edge = 160.0 + FOCAL * y_edge / back_dist
    row = int(120.0 + FOCAL * 0.2 / back_dist)
    cols = np.arange(170, 196)
    v = render(np.full(cols.shape, row), cols)
    assert v[:5].min() > 0.95 and v[-4:].max() < 0.05
    assert abs(cols[0] + crossing(v) - col_edge) < 1.0
    # The wall outside the opening is lit. A caster range t_far shorter than the sun ray's path across
    # the recess (d / ω_x) keeps only the points whose ray meets the soffit within t_far: z > z1 - t_far·ω_z.
    assert render(np.array([40]), np.array([40]))[0] > 0.99
    short = DEPTH_M / omega[0] * 0.5
    row_short = 120.0 - FOCAL * (OPENING_Z[1] - short * omega[2] - 1.5) / back_dist
    assert abs(rows[0] + crossing(render(rows, np.full(rows.shape, 160), short)) - row_short) < 1.0
