"""Camera path around the courtyard, and the one place where Blender cameras become COLMAP cameras.

Blender cameras look down their local -Z with +Y up; COLMAP/OpenCV cameras look down +Z with image
y down. With shift 0 and sensor_fit HORIZONTAL the conversion is exact:
    R_cw = diag(1,-1,-1) · R_wc_blender^T,   t = -R_cw · C,
    fx = fy = lens / sensor_width · W,   cx = W/2,   cy = H/2  (pixel centres at +0.5, COLMAP's convention).
`projection_check` verifies it against bpy_extras.object_utils.world_to_camera_view.
"""

import math

import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Matrix, Vector

LENS_MM = 26.0
SENSOR_WIDTH_MM = 36.0
TARGET = Vector((0.0, 0.0, 1.0))  # the courtyard centre, 1 m up so the horizon (and sky) stays in frame


def _look_at(location, target):
    return (Vector(target) - Vector(location)).to_track_quat("-Z", "Y")


def _new_camera(name):
    data = bpy.data.cameras.new(name)
    data.lens = LENS_MM
    data.sensor_width = SENSOR_WIDTH_MM
    data.sensor_fit = "HORIZONTAL"
    data.shift_x = data.shift_y = 0.0
    data.clip_start, data.clip_end = 0.05, 5000.0
    cam = bpy.data.objects.new(name, data)
    cam.rotation_mode = "QUATERNION"
    bpy.context.scene.collection.objects.link(cam)
    return cam


def _place(cam, angle, radius, height):
    cam.location = (radius * math.cos(angle), radius * math.sin(angle), height)
    cam.rotation_quaternion = _look_at(cam.location, TARGET)


def _coverage(scene, cam, sun_dir, nx=40, ny=30):
    """Ray-cast a grid of pixels: (sky fraction, shadow fraction, is the courtyard centre visible).

    Shadow = cast or attached (the surface faces away from the sun), as v_sun = 0 in both cases.
    """
    depsgraph = bpy.context.evaluated_depsgraph_get()
    frame = [cam.matrix_world @ v for v in cam.data.view_frame(scene=scene)]  # tr, br, bl, tl
    origin = cam.matrix_world.translation
    sun = Vector(sun_dir)
    sky = shadow = 0
    for j in range(ny):
        for i in range(nx):
            u, v = (i + 0.5) / nx, (j + 0.5) / ny
            d = (frame[3].lerp(frame[0], u).lerp(frame[2].lerp(frame[1], u), v) - origin).normalized()
            hit, p, n, *_ = scene.ray_cast(depsgraph, origin, d)
            if not hit:
                sky += 1
                continue
            n = n if n.dot(d) < 0 else -n  # the side the camera sees
            if n.dot(sun) <= 0 or scene.ray_cast(depsgraph, p + n * 1e-3, sun)[0]:
                shadow += 1
    to_target = TARGET - origin
    hit, p, *_ = scene.ray_cast(depsgraph, origin, to_target.normalized())
    centre_visible = not hit or (p - origin).length > to_target.length - 4.0
    return sky / (nx * ny), shadow / (nx * ny), centre_visible


def make_cameras(scene, rng, n_views, sun_dir, min_sky=0.05, min_shadow=0.10, tries=30):
    """`n_views` cameras on a jittered ring (radius 13-17 m, height 1.6-4 m) looking at TARGET.

    Each slot draws positions from `rng` until the view sees the courtyard centre, at least
    `min_sky` sky and `min_shadow` shadow (ray-cast estimate); the best draw is kept if none qualifies.
    Returns [(name, camera object, {"sky": f, "shadow": f})].
    """
    start = rng.uniform(0.0, 2.0 * math.pi)
    views = []
    for k in range(n_views):
        cam = _new_camera(f"view_{k:03d}")
        best = None
        for _ in range(tries):
            angle = start + 2.0 * math.pi * (k + rng.uniform(-0.3, 0.3)) / n_views
            pose = (angle, rng.uniform(13.0, 17.0), rng.uniform(1.6, 4.0))
            _place(cam, *pose)
            bpy.context.view_layer.update()
            sky, shadow, centre_visible = _coverage(scene, cam, sun_dir)
            score = min(sky / min_sky, shadow / min_shadow) * (1.0 if centre_visible else 0.1)
            if best is None or score > best[0]:
                best = (score, pose, sky, shadow)
            if score >= 1.0:
                break
        _place(cam, *best[1])
        views.append((cam.name, cam, {"sky": best[2], "shadow": best[3]}))
    bpy.context.view_layer.update()
    return views


# ---------------------------------------------------------------- COLMAP conversion
def colmap_intrinsics(cam, width, height):
    """PINHOLE (fx, fy, cx, cy) in pixels."""
    if cam.data.sensor_fit != "HORIZONTAL" or cam.data.shift_x or cam.data.shift_y:
        raise ValueError(f"{cam.name}: only sensor_fit HORIZONTAL with zero shift converts exactly")
    fx = cam.data.lens / cam.data.sensor_width * width
    return fx, fx, width / 2.0, height / 2.0


def colmap_pose(cam):
    """World->camera rotation matrix (3x3 mathutils.Matrix) and translation (Vector), COLMAP axes."""
    m = cam.matrix_world
    r = Matrix.Diagonal((1.0, -1.0, -1.0)) @ m.to_3x3().normalized().transposed()
    return r, -(r @ m.translation)


def project_colmap(cam, width, height, point):
    """Pixel (x, y) of a world point, COLMAP convention (top-left pixel centre at (0.5, 0.5))."""
    fx, fy, cx, cy = colmap_intrinsics(cam, width, height)
    r, t = colmap_pose(cam)
    pc = r @ Vector(point) + t
    return fx * pc.x / pc.z + cx, fy * pc.y / pc.z + cy


def projection_check(scene, cam, rng, n_points=200):
    """Max pixel distance between COLMAP projection and Blender's world_to_camera_view."""
    width, height = scene.render.resolution_x, scene.render.resolution_y
    worst = 0.0
    for _ in range(n_points):
        p = Vector((rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(0, 6)))
        ndc = world_to_camera_view(scene, cam, p)
        if ndc.z <= 0:
            continue
        bx, by = ndc.x * width, (1.0 - ndc.y) * height  # Blender: origin bottom-left, in frame units
        x, y = project_colmap(cam, width, height, p)
        worst = max(worst, math.hypot(x - bx, y - by))
    return worst
