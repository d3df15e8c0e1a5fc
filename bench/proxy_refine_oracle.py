#!/usr/bin/env python3
"""The ceiling of a vertex-only proxy refinement (docs/labelling.md "Session 8: proxy refinement").

    /usr/bin/python3 bench/proxy_refine_oracle.py PROXY.ply EXACT.ply D OUT.ply

Moves each vertex of PROXY along its own (area-weighted) normal to the nearest surface of EXACT
(the level-0 proxy, bench/degradation.py's make_proxy) hit within +-D metres, both directions
traced with Embree; vertices with no hit keep their place. Only vertices move: the topology of
PROXY (fused slats, closed recesses) stays, which is what a refinement that moves vertices can
reach at best. Swap OUT into a scene variant (bench/degradation.py make_variant) and decompose +
eval it against PROXY's run.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "blender_addon"))
from sunshift import _native  # noqa: E402


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    src, exact, out = sys.argv[1], sys.argv[2], sys.argv[4]
    try:
        reach = float(sys.argv[3])
    except ValueError:
        sys.exit(f"bench/proxy_refine_oracle: D {sys.argv[3]!r} is not a number")
    if not reach > 0:
        sys.exit("bench/proxy_refine_oracle: D must be > 0")
    mesh = _native.read_mesh(src)
    tracer = _native.RayTracer(_native.read_mesh(exact))
    verts = np.asarray(mesh.vertices, np.float32)
    normals = np.asarray(_native.proxy_vertex_normals(mesh, 0), np.float32)
    has_normal = np.linalg.norm(normals, axis=1) > 0.5
    best = np.full(len(verts), np.inf, np.float32)
    sign = np.zeros(len(verts), np.float32)
    for s in (1.0, -1.0):
        t = np.asarray(tracer.intersect(verts, s * normals, 0.0, reach)["t"])
        better = (t < best) & has_normal
        best[better] = t[better]
        sign[better] = s
    hit = np.isfinite(best)
    offset = np.where(hit, sign * np.where(hit, best, 0.0), 0.0).astype(np.float32)
    _native.write_ply(out, _native.Mesh(verts + offset[:, None] * normals, np.asarray(mesh.triangles)))
    print(f"D = {reach} m: {hit.sum()} / {len(verts)} vertices moved; |offset| mean {np.abs(offset[hit]).mean():.4f} m, "
          f"median {np.median(np.abs(offset[hit])):.4f} m; {np.sum(offset > 0)} outward, {np.sum(offset < 0)} inward")


if __name__ == "__main__":
    main()
