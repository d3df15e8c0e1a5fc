#!/usr/bin/env python3
"""Does the photo-consistency minimum along a vertex normal find the surface? (docs/labelling.md
"Session 8: proxy refinement")

    /usr/bin/python3 bench/photo_cost_diag.py SCENE MESH.ply [--oracle ORACLE.ply --min-offset 0.08]
        [--min-z 0.3] [--samples 300] [--seed 0]

For a random sample of MESH's vertices: the views that see the vertex (its projection in the image,
the first hit of the ray from the camera within 2 % of its distance, n . to_camera >= 0.1), then the
point-wise colour variance across those views, divided by |mean|^2 (the cost of
geometry/proxy_refine.h without its patch), at offsets -30 ... +10 cm along the normal in 1-cm
steps. Prints how far the cost's minimum lies from the target offset: 0 when MESH is exact geometry
(the level-0 proxy: a cost that can refine must have its minimum there), or the offset to ORACLE's
vertex (bench/proxy_refine_oracle.py's output for MESH) with --oracle, on the vertices it moves by
more than --min-offset. --min-z keeps vertices above that height (off the ground).
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "blender_addon"))
from sunshift import _native  # noqa: E402

OFFSETS = np.arange(-0.30, 0.101, 0.01)


def rotation(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def bilinear(img, u, v):
    x0, y0 = int(u), int(v)
    fx, fy = u - x0, v - y0
    return (img[y0, x0] * (1 - fx) * (1 - fy) + img[y0, x0 + 1] * fx * (1 - fy) +
            img[y0 + 1, x0] * (1 - fx) * fy + img[y0 + 1, x0 + 1] * fx * fy)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("mesh")
    ap.add_argument("--oracle")
    ap.add_argument("--min-offset", type=float, default=0.08)
    ap.add_argument("--min-z", type=float, default=-np.inf)
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    mesh = _native.read_mesh(args.mesh)
    verts = np.asarray(mesh.vertices, np.float64)
    normals = np.asarray(_native.proxy_vertex_normals(mesh, 0), np.float64)
    target = np.zeros(len(verts))
    pool = verts[:, 2] > args.min_z
    if args.oracle:
        oracle = np.asarray(_native.read_mesh(args.oracle).vertices, np.float64)
        if oracle.shape != verts.shape:
            sys.exit(f"bench/photo_cost_diag: {args.oracle} has {len(oracle)} vertices, {args.mesh} {len(verts)}")
        target = np.einsum("ij,ij->i", oracle - verts, normals)
        pool &= np.abs(target) > args.min_offset
    pool = np.flatnonzero(pool & (np.linalg.norm(normals, axis=1) > 0.5))
    if len(pool) == 0:
        sys.exit("bench/photo_cost_diag: no vertex to sample")
    tracer = _native.RayTracer(mesh)
    cams = []
    for v in scene.views:
        c = v.camera
        r, t = rotation(np.asarray(c.qvec)), np.asarray(c.tvec)
        cams.append((r, t, c.params[0], c.params[1], c.params[2], c.params[3], np.asarray(v.image), -r.T @ t))
    rng = np.random.default_rng(args.seed)
    found = []
    for i in rng.choice(pool, min(args.samples, len(pool)), replace=False):
        p, n = verts[i], normals[i]
        seeing = []
        for k, (r, t, fx, fy, cx, cy, img, centre) in enumerate(cams):
            xc = r @ p + t
            if xc[2] <= 0:
                continue
            u, w = fx * xc[0] / xc[2] + cx, fy * xc[1] / xc[2] + cy
            if not (1 <= u < img.shape[1] - 1 and 1 <= w < img.shape[0] - 1):
                continue
            ray = p - centre
            dist = np.linalg.norm(ray)
            hit = tracer.intersect(centre[None].astype(np.float32), (ray / dist)[None].astype(np.float32), 0.0, np.inf)
            if abs(hit["t"][0] - dist) > 0.02 * dist or np.dot(n, -ray / dist) < 0.1:
                continue
            seeing.append(k)
        if len(seeing) < 2:
            continue
        costs = []
        for d in OFFSETS:
            q = p + d * n
            cols = []
            for k in seeing:
                r, t, fx, fy, cx, cy, img, _ = cams[k]
                xc = r @ q + t
                u, w = fx * xc[0] / xc[2] + cx - 0.5, fy * xc[1] / xc[2] + cy - 0.5
                if xc[2] > 0 and 0 <= u < img.shape[1] - 1 and 0 <= w < img.shape[0] - 1:
                    cols.append(bilinear(img, u, w))
            cols = np.array(cols)
            costs.append(np.nan if len(cols) < 2 else cols.var(0).sum() / (np.sum(cols.mean(0) ** 2) + 1e-6))
        costs = np.array(costs)
        if np.all(np.isnan(costs)):
            continue
        found.append((target[i], OFFSETS[np.nanargmin(costs)], len(seeing)))
    if not found:
        sys.exit("bench/photo_cost_diag: no sampled vertex is seen by two views")
    f = np.array(found)
    miss = np.abs(f[:, 1] - f[:, 0])
    print(f"{len(f)} vertices seen by >= 2 views (median {np.median(f[:, 2]):.0f} views)")
    print(f"cost minimum within 1 cm of the target: {np.mean(miss <= 0.0105):.3f}, within 3 cm: {np.mean(miss <= 0.0305):.3f}")
    print(f"|minimum - target| median {np.median(miss):.3f} m; |0 - target| median {np.median(np.abs(f[:, 0])):.3f} m "
          "(staying put)")
    if args.oracle and np.std(f[:, 1]) > 0:
        print(f"correlation of the minimum's offset with the oracle's: {np.corrcoef(f[:, 0], f[:, 1])[0, 1]:.3f}")


if __name__ == "__main__":
    main()
