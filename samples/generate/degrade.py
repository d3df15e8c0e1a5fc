"""The proxy mesh: the true scene mesh, degraded the way multi-view stereo degrades it.

Owns the degradation levels (table in README.md). Works on copies: the render scene is untouched.
Every level is deterministic from (seed, level): one `numpy.random.default_rng([seed, level])`.

  level 0  exact geometry (joined, world frame, triangulated, long edges split to <= 0.5 m so that
           per-vertex quantities have support); ground cropped to the reconstructed square.
  level>=1 thin structures dropped by level; tree crowns replaced by blobs (convex hull, then a
           sphere); solids inflated and voxel-remeshed together (closes gaps and recesses, fattens
           thin parts; adaptive, so flat parts get few triangles), long edges split; then holes
           (faces deleted inside random spheres) and vertex noise along the normal.
The ground (an infinite plane in the render) is a 1 m grid over +-GROUND_CROP_M at every level:
MVS only reconstructs the ground around the cameras.
"""

import bmesh
import bpy
import numpy as np
from mathutils import Matrix

GROUND_CROP_M = 25.0  # cameras stand at <= 17 m from the centre
GROUND_CELL_M = 1.0
HOLE_CENTRE_RADIUS_M = 12.0  # holes are cut where the cameras look, not in the unseen outskirts

# Per level: voxel size and inflation (m), noise sigma (m), holes (count, radius range m),
# crown blob kind, classes dropped. The remesh uses OpenVDB's adaptive meshing (adaptivity 1) to stay
# at tens of thousands of triangles: Blender's Decimate modifier is not deterministic (measured:
# 19967 vs 19968 triangles on identical input), the adaptive remesh is.
LEVELS = {
    1: {"voxel": 0.04, "inflate": 0.01, "sigma": 0.01, "holes": (2, 0.4, 0.8), "crown": "hull", "drop": ()},
    2: {"voxel": 0.08, "inflate": 0.03, "sigma": 0.02, "holes": (4, 0.5, 1.2), "crown": "sphere", "drop": ("pole",)},
    3: {"voxel": 0.15, "inflate": 0.05, "sigma": 0.04, "holes": (6, 0.8, 1.6), "crown": "sphere",
        "drop": ("pole", "slat")},
}
ADAPTIVITY = 1.0
MAX_EDGE_M = 0.5  # long edges are split at every level: per-vertex quantities need support everywhere


# ---------------------------------------------------------------- numpy <-> Blender meshes
def mesh_arrays(me):
    """Vertices (n, 3) float64 and triangles (m, 3) int64 of a Blender mesh, in its own frame."""
    me.calc_loop_triangles()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    tri = np.empty(len(me.loop_triangles) * 3, np.int64)
    me.loop_triangles.foreach_get("vertices", tri)
    return co.reshape(-1, 3), tri.reshape(-1, 3)


def object_arrays(obj):
    """World-space vertices and triangles of a mesh object (its transform applied)."""
    verts, tris = mesh_arrays(obj.data)
    m = np.array(obj.matrix_world)
    return verts @ m[:3, :3].T + m[:3, 3], tris


def _to_bmesh(verts, tris):
    bm = bmesh.new()
    bv = [bm.verts.new(v) for v in verts.tolist()]
    for t in tris.tolist():
        try:
            bm.faces.new([bv[i] for i in t])
        except ValueError:  # duplicate face (can happen after merging): skip it
            pass
    return bm


def _from_bmesh(bm):
    bmesh.ops.triangulate(bm, faces=bm.faces)
    bm.verts.index_update()
    verts = np.array([v.co[:] for v in bm.verts], np.float64)
    tris = np.array([[v.index for v in f.verts] for f in bm.faces], np.int64).reshape(-1, 3)
    bm.free()
    return verts, tris


def _concat(parts):
    verts, tris, offset = [], [], 0
    for v, t in parts:
        verts.append(v)
        tris.append(t + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(tris)


def _evaluate_with_modifier(verts, tris, kind, **settings):
    """Apply one Blender modifier (REMESH, DECIMATE) to a temporary object; returns arrays."""
    me = bpy.data.meshes.new("proxy_tmp")
    me.from_pydata(verts.tolist(), [], tris.tolist())
    obj = bpy.data.objects.new("proxy_tmp", me)
    bpy.context.scene.collection.objects.link(obj)
    mod = obj.modifiers.new(kind.lower(), kind)
    for k, v in settings.items():
        setattr(mod, k, v)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = bpy.data.meshes.new_from_object(obj.evaluated_get(depsgraph))
    out = mesh_arrays(evaluated)
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(me)
    bpy.data.meshes.remove(evaluated)
    return out


# ---------------------------------------------------------------- geometry operations
def ground_grid(half_size=GROUND_CROP_M, cell=GROUND_CELL_M):
    """Square grid on z = 0 (the render's ground plane), two triangles per cell."""
    n = int(round(2 * half_size / cell))
    xs = np.linspace(-half_size, half_size, n + 1)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    verts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return verts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def split_long_edges(verts, tris, max_len):
    """Split edges longer than `max_len` (conforming, geometry unchanged)."""
    bm = _to_bmesh(verts, tris)
    for _ in range(16):
        long_edges = [e for e in bm.edges if e.calc_length() > max_len]
        if not long_edges:
            break
        bmesh.ops.subdivide_edges(bm, edges=long_edges, cuts=1, use_grid_fill=False)
        bmesh.ops.triangulate(bm, faces=bm.faces)
    return _from_bmesh(bm)


def crown_blob(verts, kind):
    """Vegetation as MVS sees it: the convex hull of the crown, or a smooth bounding-ish sphere."""
    bm = bmesh.new()
    if kind == "hull":
        for v in verts.tolist():
            bm.verts.new(v)
        bmesh.ops.convex_hull(bm, input=bm.verts, use_existing_faces=False)
        # convex_hull leaves interior vertices behind: drop them
        bmesh.ops.delete(bm, geom=[v for v in bm.verts if not v.link_faces], context="VERTS")
    else:
        centre = verts.mean(axis=0)
        radius = 1.05 * np.sqrt(((verts - centre) ** 2).sum(1).mean())
        bmesh.ops.create_icosphere(bm, subdivisions=3, radius=radius,
                                   matrix=Matrix.Translation(centre.tolist()))
    return _from_bmesh(bm)


def vertex_normals(verts, tris):
    """Area-weighted vertex normals (unit; zero vectors stay zero)."""
    fn = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    vn = np.zeros_like(verts)
    for k in range(3):
        np.add.at(vn, tris[:, k], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def inflate(verts, tris, distance):
    """Push every vertex `distance` along its normal: a dilation for closed, outward-facing meshes."""
    return verts + distance * vertex_normals(verts, tris), tris


def remesh(verts, tris, voxel):
    """OpenVDB voxel remesh: the union of overlapping solids, gaps and recesses under ~voxel closed."""
    return _evaluate_with_modifier(verts, tris, "REMESH", mode="VOXEL", voxel_size=voxel,
                                   adaptivity=ADAPTIVITY)


def cut_holes(verts, tris, rng, count, r_min, r_max):
    """Delete the triangles whose centroid lies in `count` random spheres centred on the surface."""
    if count == 0:
        return verts, tris
    centroids = verts[tris].mean(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(verts[tris[:, 1]] - verts[tris[:, 0]],
                                         verts[tris[:, 2]] - verts[tris[:, 0]]), axis=1)
    area = np.where(np.linalg.norm(centroids[:, :2], axis=1) < HOLE_CENTRE_RADIUS_M, area, 0.0)
    centres = centroids[rng.choice(len(tris), size=count, p=area / area.sum())]
    radii = rng.uniform(r_min, r_max, size=count)
    keep = np.ones(len(tris), bool)
    for c, r in zip(centres, radii):
        keep &= np.linalg.norm(centroids - c, axis=1) > r
    return compact(verts, tris[keep])


def compact(verts, tris):
    """Drop unreferenced vertices and renumber."""
    used = np.unique(tris)
    remap = np.full(len(verts), -1, np.int64)
    remap[used] = np.arange(len(used))
    return verts[used], remap[tris]


def add_noise(verts, tris, rng, sigma):
    """MVS depth noise: Gaussian displacement along the vertex normal."""
    if sigma == 0:
        return verts
    return verts + rng.normal(0.0, sigma, size=(len(verts), 1)) * vertex_normals(verts, tris)


# ---------------------------------------------------------------- entry point
def build_proxy(objects, level, seed):
    """Vertices (n, 3) float32 and triangles (m, 3) int32 of the proxy at `level` (0..3)."""
    if level not in (0, *LEVELS):
        raise ValueError(f"degradation level must be 0, 1, 2 or 3, got {level}")
    rng = np.random.default_rng([seed, level])
    solids = [o for o in objects if o["sunshift_class"] != "ground"]
    if level == 0:
        parts = [split_long_edges(*object_arrays(o), MAX_EDGE_M) for o in solids]
        verts, tris = _concat([ground_grid()] + parts)
        return verts.astype(np.float32), tris.astype(np.int32)

    p = LEVELS[level]
    parts = []
    for o in solids:
        cls = o["sunshift_class"]
        if cls in p["drop"]:
            continue
        v, t = object_arrays(o)
        if cls == "crown":
            v, t = crown_blob(v, p["crown"])
        parts.append(inflate(v, t, p["inflate"]))
    verts, tris = split_long_edges(*remesh(*_concat(parts), p["voxel"]), MAX_EDGE_M)
    verts, tris = _concat([ground_grid(), (verts, tris)])
    verts, tris = cut_holes(verts, tris, rng, *p["holes"])
    verts = add_noise(verts, tris, rng, p["sigma"])
    return verts.astype(np.float32), tris.astype(np.int32)
