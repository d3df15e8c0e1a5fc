"""Files of the scene folder (DESIGN.md "Scene folder (input)") other than EXR images.

Owns the on-disk formats: COLMAP text model (cameras.txt, images.txt, empty points3D.txt), the
binary little-endian PLY proxy, and JSON files. Nothing here talks to Blender except through the
plain values passed in (cameras.py does the axis conversion). Every writer goes through a temporary
name and a rename, so an interrupted run never leaves a half-written file under the final name.
"""

import json
import os

import numpy as np


def _atomic_write(path, data: bytes):
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def write_json(path, obj):
    _atomic_write(path, (json.dumps(obj, indent=2) + "\n").encode())


def _num(x):
    """Shortest text that round-trips the float (COLMAP parses doubles)."""
    return repr(float(x))


def write_colmap(sparse_dir, width, height, intrinsics, poses):
    """COLMAP text model with one shared PINHOLE camera (id 1).

    intrinsics: (fx, fy, cx, cy). poses: [(name, (qw, qx, qy, qz), (tx, ty, tz))], world->camera.
    """
    os.makedirs(sparse_dir, exist_ok=True)
    cams = ["# Camera list with one line of data per camera:",
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
            "# Number of cameras: 1",
            " ".join(["1", "PINHOLE", str(width), str(height)] + [_num(p) for p in intrinsics])]
    imgs = ["# Image list with two lines of data per image:",
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
            "#   POINTS2D[] as (X, Y, POINT3D_ID)",
            f"# Number of images: {len(poses)}, mean observations per image: 0"]
    for k, (name, q, t) in enumerate(poses, start=1):
        imgs.append(" ".join([str(k)] + [_num(v) for v in (*q, *t)] + ["1", name]))
        imgs.append("")  # no 2-D points
    pts = ["# 3D point list with one line of data per point:",
           "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
           "# Number of points: 0, mean track length: 0"]
    for fname, lines in (("cameras.txt", cams), ("images.txt", imgs), ("points3D.txt", pts)):
        _atomic_write(os.path.join(sparse_dir, fname), ("\n".join(lines) + "\n").encode())


def write_ply(path, verts, tris, comment):
    """Binary little-endian PLY: float x, y, z per vertex; uchar-count int index list per face."""
    verts = np.ascontiguousarray(verts, "<f4")
    tris = np.asarray(tris, "<i4")
    header = "\n".join(["ply", "format binary_little_endian 1.0", f"comment {comment}",
                        f"element vertex {len(verts)}", "property float x", "property float y",
                        "property float z", f"element face {len(tris)}",
                        "property list uchar int vertex_indices", "end_header"]) + "\n"
    faces = np.empty(len(tris), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"], faces["v"] = 3, tris
    _atomic_write(path, header.encode("ascii") + verts.tobytes() + faces.tobytes())


def read_ply(path):
    """Read back what write_ply writes (used by the generator's own checks)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").split("\n")
    nv = int(next(l for l in head if l.startswith("element vertex")).split()[-1])
    nf = int(next(l for l in head if l.startswith("element face")).split()[-1])
    verts = np.frombuffer(data, "<f4", nv * 3, end).reshape(nv, 3)
    faces = np.frombuffer(data, [("n", "u1"), ("v", "<i4", (3,))], nf, end + nv * 12)
    return verts, faces["v"]
