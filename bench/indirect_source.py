#!/usr/bin/python3
"""Where stage 3's S_ind gets its colour, against the GT S_ind, on GT-shadowed vertices (#5).

    /usr/bin/python3 bench/indirect_source.py SCENE [--rays 256] [--json REPORT]

Runs stages 1-3 (`_native.vertex_lighting`), then repeats stage 3's hemisphere gather in numpy at
the vertices that the views see in GT shadow (median GT v < 0.5 over the views), splitting every
vertex's S_ind by what each ray hits: a proxy triangle with a seen vertex (radiance interpolated
from the vertex medians) nearer than --near of the bounding-box diagonal or farther, a triangle with no seen vertex (stage 3's fallback radiance), an
observed non-sky texel of the environment map, or a texel filled below the horizon. Prints per
source its share of S_ind and its mean colour (per-channel sums / the green sum), the total against
the GT S_ind (median over the views, as bench/lighting.py samples it), with --projected also the
total whose proxy hits take the photos' radiance at the hit point instead of the vertex medians
(where a view sees the point), and the same in the bin where
the GT S_ind is 20-50 % of the GT S_env (where session 5 saw S_ind +27-30 % blue).
GT is read here only, never by the pipeline.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_addon"))
from sunshift import _native  # noqa: E402
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lighting import gt_at_vertices  # noqa: E402  (bench/lighting.py)


def texel_index(directions, frame, w, h):
    """EnvironmentMap::TexelIndex: nearest texel of the lat-long map in `frame`."""
    d = directions @ np.asarray(frame)  # frame^T d, row vectors
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    theta = np.arccos(np.clip(d[:, 2], -1, 1))
    phi = np.arctan2(d[:, 1], d[:, 0])
    x = np.clip(((phi + np.pi) / (2 * np.pi) * w).astype(int), 0, w - 1)
    y = np.clip((theta / np.pi * h).astype(int), 0, h - 1)
    return y * w + x


def cosine_directions(normals, rays, rng):
    """Cosine-weighted directions around each normal (Malley), rays per point, (n * rays, 3)."""
    n = len(normals)
    u1, u2 = rng.random((n, rays)), rng.random((n, rays))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    helper = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0, 0, 1]], [[1, 0, 0]])
    t = np.cross(helper, normals)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(normals, t)
    d = (r * np.cos(phi))[..., None] * t[:, None] + (r * np.sin(phi))[..., None] * b[:, None] + \
        np.sqrt(np.maximum(0, 1 - u1))[..., None] * normals[:, None]
    return d.reshape(-1, 3)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--rays", type=int, default=256)
    ap.add_argument("--near", type=float, default=0.01, help="a proxy hit closer than this fraction of the bbox diagonal is 'near'")
    ap.add_argument("--projected", action="store_true",
                    help="also: proxy hits with the photos' radiance at the hit point (median over the views that see it)")
    ap.add_argument("--json")
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    vl = _native.vertex_lighting(scene, args.rays)
    mesh = scene.proxy
    tracer = _native.RayTracer(mesh)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    tris = np.asarray(mesh.triangles)
    n = len(verts)
    gt = gt_at_vertices(scene, vl["view_samples"], n, ["visibility", "sky_shading", "indirect_shading"])
    normals = np.asarray(vl["normals"], dtype=np.float64)
    shadowed = np.isfinite(gt["visibility"][:, 0]) & (gt["visibility"][:, 0] < 0.5) & \
        (np.linalg.norm(normals, axis=1) > 0.5) & np.isfinite(gt["indirect_shading"]).all(1)
    idx = np.nonzero(shadowed)[0]
    radiance = np.asarray(vl["median_radiance"], dtype=np.float64)
    seen = np.asarray(vl["view_count"]) > 0
    order = np.argsort(radiance[seen].sum(1))
    fallback = radiance[seen][order[len(order) // 2]]  # stage 3's median-luminance vertex
    env_rad = np.asarray(vl["env_radiance"], dtype=np.float64).reshape(-1, 3)
    env_h, env_w = np.asarray(vl["env_radiance"]).shape[:2]
    env_sky = np.asarray(vl["env_sky"]).reshape(-1).astype(bool)
    env_obs = np.asarray(vl["env_observed"]).reshape(-1).astype(bool)
    diag = np.linalg.norm(verts.max(0) - verts.min(0))
    view_data = []
    for view in scene.views:
        maps = _native.render_view_maps(tracer, view.camera)
        view_data.append((view.camera, np.asarray(maps["depth_m"])[..., 0] if np.asarray(maps["depth_m"]).ndim == 3
                          else np.asarray(maps["depth_m"]), np.asarray(view.image), np.asarray(view.valid).astype(bool)))

    def projected_radiance(points):
        """Median over the views that see each point (proxy depth within 1 %) of the photo's pixel."""
        samples = np.full((len(view_data), len(points), 3), np.nan)
        for k, (camera, depth, image, valid) in enumerate(view_data):
            pix, front = camera.project(points)
            z = (points @ np.asarray(camera.rotation).T + np.asarray(camera.tvec))[:, 2]
            x, y = np.floor(pix[:, 0]).astype(int), np.floor(pix[:, 1]).astype(int)
            h, w = depth.shape
            ok = front & (x >= 0) & (y >= 0) & (x < w) & (y < h)
            xs, ys = np.where(ok, x, 0), np.where(ok, y, 0)
            d = depth[ys, xs]
            ok &= (d > 0) & (np.abs(z - d) < 0.01 * np.maximum(d, 1e-9))
            v = valid[ys, xs]
            ok &= v[..., 0] if v.ndim == 2 else v
            samples[k][ok] = image[ys[ok], xs[ok], :3]
        return np.nanmedian(samples, axis=0)
    rng = np.random.default_rng(1)
    sources = ("proxy_seen_near", "proxy_seen_far", "proxy_fallback", "env_observed_nonsky", "env_filled_nonsky")
    per_vertex = {s: np.zeros((len(idx), 3)) for s in sources}
    projected = np.zeros((len(idx), 3))  # all proxy hits with the photo's radiance where a view sees the hit
    sky_sum = np.zeros((len(idx), 3))
    chunk = max(1, 200000 // args.rays)
    for start in range(0, len(idx), chunk):
        sel = idx[start:start + chunk]
        d = cosine_directions(normals[sel], args.rays, rng)
        o = np.repeat(verts[sel] + 1e-4 * diag * normals[sel], args.rays, axis=0)
        hits = tracer.intersect(o.astype(np.float32), d.astype(np.float32))
        tri = np.asarray(hits["triangle"])
        bary = np.asarray(hits["barycentric"], dtype=np.float64)
        owner = np.repeat(np.arange(len(sel)), args.rays)
        contrib = {s: np.zeros((len(d), 3)) for s in sources}
        hit = tri >= 0
        tv = tris[np.where(hit, tri, 0)]
        w = bary * seen[tv]
        wsum = w.sum(1, keepdims=True)
        interp = (w[..., None] * radiance[tv]).sum(1) / np.maximum(wsum, 1e-12)
        has_seen = hit & (wsum[:, 0] > 1e-6)
        # near: within 1 % of the bbox diagonal, where a noisy proxy shadows itself
        near = np.asarray(hits["t"]) < args.near * diag
        contrib["proxy_seen_near"][has_seen & near] = interp[has_seen & near]
        contrib["proxy_seen_far"][has_seen & ~near] = interp[has_seen & ~near]
        contrib["proxy_fallback"][hit & ~has_seen] = fallback
        hit_radiance = np.where(has_seen[:, None], interp, fallback)
        if args.projected and hit.any():
            points = o[hit] + np.asarray(hits["t"])[hit][:, None] * d[hit]
            with np.errstate(all="ignore"):
                photo = projected_radiance(points)
            hr = hit_radiance[hit]
            hit_radiance[hit] = np.where(np.isfinite(photo).all(1, keepdims=True), photo, hr)
        np.add.at(projected, owner + start, np.where(hit[:, None], hit_radiance, 0.0) / args.rays)
        tex = texel_index(d, vl["env_frame"], env_w, env_h)
        miss = ~hit
        contrib["env_observed_nonsky"][miss & ~env_sky[tex] & env_obs[tex]] = env_rad[tex[miss & ~env_sky[tex] & env_obs[tex]]]
        contrib["env_filled_nonsky"][miss & ~env_sky[tex] & ~env_obs[tex]] = env_rad[tex[miss & ~env_sky[tex] & ~env_obs[tex]]]
        sky_c = np.where((miss & env_sky[tex])[:, None], env_rad[tex], 0.0)
        for s in sources:
            np.add.at(per_vertex[s], owner + start, contrib[s] / args.rays)
        np.add.at(sky_sum, owner + start, sky_c / args.rays)
    ours = sum(per_vertex[s] for s in sources)
    gt_ind, gt_sky = gt["indirect_shading"][idx], gt["sky_shading"][idx]
    share = gt_ind.sum(1) / np.maximum((gt_ind + gt_sky).sum(1), 1e-9)
    report = {"vertices": int(len(idx)),
              "stage3_check": (np.asarray(vl["indirect_shading"])[idx].sum(0) / np.maximum(ours.sum(0), 1e-12)).tolist()}
    for name, m in (("all GT-shadowed", np.ones(len(idx), bool)), ("GT S_ind 20-50 % of S_env", (share >= 0.2) & (share <= 0.5))):
        rows = {}
        total = ours[m].sum(0)
        for s in sources:
            c = per_vertex[s][m].sum(0)
            rows[s] = {"share_of_ours": (c / np.maximum(total, 1e-12)).round(4).tolist(),
                       "colour_over_green": (c / max(c[1], 1e-12)).round(3).tolist()}
        g = gt_ind[m].sum(0)
        rows["ours_total"] = {"colour_over_green": (total / max(total[1], 1e-12)).round(3).tolist(),
                              "ours_over_gt": (total / np.maximum(g, 1e-12)).round(3).tolist()}
        if args.projected:
            env_part = sum(per_vertex[s][m].sum(0) for s in sources if s.startswith("env"))
            pt = projected[m].sum(0) + env_part
            rows["ours_projected_total"] = {"colour_over_green": (pt / max(pt[1], 1e-12)).round(3).tolist(),
                                            "ours_over_gt": (pt / np.maximum(g, 1e-12)).round(3).tolist()}
        rows["gt_total"] = {"colour_over_green": (g / max(g[1], 1e-12)).round(3).tolist()}
        sk, gs = sky_sum[m].sum(0), gt_sky[m].sum(0)
        rows["sky"] = {"ours_over_gt": (sk / np.maximum(gs, 1e-12)).round(3).tolist()}
        report[name] = {"vertices": int(m.sum()), **rows}
        print(f"== {name}: {int(m.sum())} vertices")
        for k, v in rows.items():
            print(f"  {k:22s} {v}")
    print("stage-3 S_ind / this gather (same estimator, other random directions):",
          np.round(report["stage3_check"], 3).tolist())
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
