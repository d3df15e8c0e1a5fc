# SPDX-License-Identifier: GPL-3.0-or-later
"""COLMAP camera <-> Blender camera, in one place (STYLE.md). Pure numpy: no bpy, so it is testable
outside Blender.

COLMAP: x_cam = R_cam_from_world @ x_world + t, the camera looks down +Z with image y down, pixel
(u, v) has the centre of the top-left pixel at (0.5, 0.5), u = fx * x/z + cx, v = fy * y/z + cy.
Blender: the camera looks down -Z with +Y up; the frame is defined by lens / sensor width, shift and
the render resolution with its pixel aspect (BKE_camera_params_compute_viewplane).
"""
import math
from typing import NamedTuple

import numpy as np

# COLMAP model -> (names of its params, index of the first distortion parameter).
CAMERA_MODELS = {
    "SIMPLE_PINHOLE": (("f", "cx", "cy"), 3),
    "PINHOLE": (("fx", "fy", "cx", "cy"), 4),
    "SIMPLE_RADIAL": (("f", "cx", "cy", "k"), 3),
    "RADIAL": (("f", "cx", "cy", "k1", "k2"), 3),
    "OPENCV": (("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"), 4),
}

# Blender's RNA limits for Camera.lens and Camera.sensor_width (mm).
_LENS_MIN_MM, _LENS_MAX_MM = 1.0, 5000.0
_SENSOR_MIN_MM, _SENSOR_DEFAULT_MM = 1.0, 36.0

# The one COLMAP <-> Blender axis change: Blender camera axes = COLMAP camera axes with y and z flipped.
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


def blender_world_from_colmap_camera(rotation_cam_from_world, translation_cam_from_world):
    """4x4 Blender `matrix_world` of a camera whose COLMAP pose is x_cam = R x_world + t.

    R_blender_cam_to_world = R^T @ diag(1, -1, -1); the camera centre is -R^T t."""
    r = np.asarray(rotation_cam_from_world, dtype=np.float64).reshape(3, 3)
    t = np.asarray(translation_cam_from_world, dtype=np.float64).reshape(3)
    world_from_camera = np.eye(4)
    world_from_camera[:3, :3] = r.T @ _FLIP_YZ
    world_from_camera[:3, 3] = -r.T @ t
    return world_from_camera


class PinholeIntrinsics(NamedTuple):
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple  # the model's distortion parameters (empty for pinhole models)


def pinhole_intrinsics(model, params):
    """Splits COLMAP params into the pinhole part a Blender camera can represent and the distortion."""
    if model not in CAMERA_MODELS:
        raise ValueError(f"camera model {model} is not supported (expected one of "
                         f"{', '.join(CAMERA_MODELS)})")
    names, first_distortion = CAMERA_MODELS[model]
    params = [float(p) for p in params]
    if len(params) != len(names):
        raise ValueError(f"camera model {model} takes {len(names)} parameters, got {len(params)}")
    if first_distortion == 3:  # one focal length
        f, cx, cy = params[:3]
        fx = fy = f
    else:
        fx, fy, cx, cy = params[:4]
    return PinholeIntrinsics(fx, fy, cx, cy, tuple(params[first_distortion:]))


class BlenderIntrinsics(NamedTuple):
    lens: float            # Camera.lens, mm
    sensor_width: float    # Camera.sensor_width, mm (sensor_fit is always 'HORIZONTAL')
    shift_x: float         # Camera.shift_x, in units of the image width
    shift_y: float         # Camera.shift_y, in units of the image width (HORIZONTAL fit)
    pixel_aspect_x: float  # RenderSettings.pixel_aspect_x (>= 1)
    pixel_aspect_y: float  # RenderSettings.pixel_aspect_y (>= 1)
    has_distortion: bool   # True when non-zero distortion had to be dropped


def blender_intrinsics(model, width, height, params):
    """Blender camera and render settings that reproduce a COLMAP camera's pinhole projection.

    With sensor_fit HORIZONTAL Blender maps the frame width W to sensor_width, so fx = lens * W /
    sensor_width, and the shift moves the frame by shift * W pixels in x and in y. Non-square pixels
    (fx != fy) become a pixel aspect: ycor = aspect_y / aspect_x = fx / fy. Working through
    Blender's view plane gives cx = W/2 - shift_x * W and cy = H/2 + shift_y * W / ycor.
    Distortion cannot be represented: it is dropped and reported through has_distortion."""
    if width <= 0 or height <= 0:
        raise ValueError(f"camera resolution {width}x{height} is not positive")
    k = pinhole_intrinsics(model, params)
    if not (k.fx > 0 and k.fy > 0 and all(math.isfinite(v) for v in k[:4])):
        raise ValueError(f"camera focal lengths fx={k.fx}, fy={k.fy} must be positive and finite")
    sensor_width = _SENSOR_DEFAULT_MM
    lens = k.fx * sensor_width / width
    # Keep lens inside Blender's range by scaling the sensor instead (only the ratio matters).
    if lens < _LENS_MIN_MM or lens > _LENS_MAX_MM:
        lens = min(max(lens, _LENS_MIN_MM), _LENS_MAX_MM)
        sensor_width = lens * width / k.fx
        if sensor_width < _SENSOR_MIN_MM:
            raise ValueError(f"focal length fx={k.fx} px for width {width} px is beyond what a "
                             "Blender camera can represent")
    ycor = k.fx / k.fy
    shift_x = (0.5 * width - k.cx) / width
    shift_y = ycor * (k.cy - 0.5 * height) / width
    if ycor >= 1.0:
        aspect_x, aspect_y = 1.0, ycor
    else:
        aspect_x, aspect_y = 1.0 / ycor, 1.0
    return BlenderIntrinsics(lens, sensor_width, shift_x, shift_y, aspect_x, aspect_y,
                             any(d != 0.0 for d in k.distortion))


def colmap_pixels_from_camera_view(camera_view_xy, width, height):
    """Blender normalised frame coordinates (bpy_extras.object_utils.world_to_camera_view: (0, 0)
    bottom-left corner, (1, 1) top-right) -> COLMAP pixel coordinates (y down, pixel centres at +0.5)."""
    xy = np.asarray(camera_view_xy, dtype=np.float64).reshape(-1, 2)
    return np.stack([xy[:, 0] * width, (1.0 - xy[:, 1]) * height], axis=1)
