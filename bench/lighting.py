#!/usr/bin/env python3
"""Stages 1-4 against the ground truth, per vertex and per environment-map region.

    /usr/bin/python3 bench/lighting.py samples/courtyard --gt-sky /tmp/gt_sky.exr [--json R.json]

--gt-sky is the scene's true sky as a lat-long in the world frame (Z up, X tangent), rendered by
    blender -b --factory-startup --python-exit-code 1 --python bench/render_sky_latlong.py -- \
        samples/courtyard/gt/lighting.json /tmp/gt_sky.exr

Prints:
  - the estimated environment map against the true sky, per region (near the sun, horizon band,
    zenith, the rest) and per kind of texel (observed and classified sky, observed but classified
    non-sky, unseen and filled by the model): solid-angle-weighted mean radiance ratio est/GT;
  - per-vertex S_sky and S_ind against the GT layers sampled at the vertices (median over the views
    that see the vertex): bias (Σ est / Σ GT − 1) per channel and the spread (median |est/GT − 1|),
    for (a) the estimated environment map, (b) the true sky above the horizon through our own
    irradiance code, which splits the S_sky error into environment map vs visibility from the proxy;
    and L_sun (eq. 3.5, stage 4) from each; (a') as (a) with the Preetham model for the unseen sky
    (the default before the single-scattering atmosphere), the baseline in the same run;
    (c) as (b) with the thesis' cosine attenuation of proxy bounces (off by default).
"""
import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
from sunshift import _native  # noqa: E402


def latlong_directions(h, w, frame):
    """World directions of the texel centres of an (h, w) lat-long map in `frame` (columns x, y, up)."""
    theta = (np.arange(h) + 0.5) / h * np.pi
    phi = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    local = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    return local @ np.asarray(frame).T


def sample_latlong(image, directions):
    """Bilinear lookup of a world-frame (Z up) lat-long image, wrapping in azimuth."""
    h, w = image.shape[:2]
    d = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
    theta = np.arccos(np.clip(d[..., 2], -1, 1))
    phi = np.arctan2(d[..., 1], d[..., 0])
    fx = (phi + np.pi) / (2 * np.pi) * w - 0.5
    fy = np.clip(theta / np.pi * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    y1 = np.minimum(y0 + 1, h - 1)
    x0w, x1w = x0 % w, (x0 + 1) % w
    return ((1 - ay) * ((1 - ax) * image[y0, x0w] + ax * image[y0, x1w]) +
            ay * ((1 - ax) * image[y1, x0w] + ax * image[y1, x1w]))


def gt_at_vertices(scene, view_samples, n, layers=("sky_shading", "indirect_shading")):
    """Per vertex, the median over the views that see it (non-sky pixels) of each GT layer (RGB;
    "visibility" one channel): by default the GT sky and indirect shading."""
    acc = {layer: [[] for _ in range(n)] for layer in layers}
    for view, (vertex, pixel) in zip(scene.views, view_samples):
        gt_dir = os.path.join(scene.gt_path, view.name)
        sky_mask, _ = _native.read_channels(os.path.join(gt_dir, "sky_mask.exr"))
        xy = np.floor(pixel).astype(int)
        ok = (xy[:, 0] >= 0) & (xy[:, 1] >= 0) & (xy[:, 0] < sky_mask.shape[1]) & (xy[:, 1] < sky_mask.shape[0])
        vertex, xy = vertex[ok], xy[ok]
        keep = sky_mask[xy[:, 1], xy[:, 0], 0] < 0.5
        vertex, xy = vertex[keep], xy[keep]
        for layer in layers:
            gt, _ = _native.read_channels(os.path.join(gt_dir, layer + ".exr"))
            values = gt[xy[:, 1], xy[:, 0], :3] if gt.shape[2] >= 3 else gt[xy[:, 1], xy[:, 0], :1]
            for v, value in zip(vertex, values):
                acc[layer][v].append(value)
    out = {}
    for layer, lists in acc.items():
        width = 3 if layer != "visibility" else 1
        arr = np.full((n, width), np.nan)
        for v, values in enumerate(lists):
            if values:
                arr[v] = np.median(np.array(values), axis=0)
        out[layer] = arr
    return out


def compare(est, gt, floor):
    """Bias Σest/ΣGT − 1 per channel and median |est/gt − 1| over vertices with gt > floor."""
    ok = np.all(np.isfinite(gt), 1) & np.all(gt > floor, 1)
    e, g = est[ok], gt[ok]
    ratio = e / g
    return {"vertices": int(ok.sum()),
            "bias": (e.sum(0) / g.sum(0) - 1).tolist(),
            "median_ratio": np.median(ratio, 0).tolist(),
            "spread": np.median(np.abs(ratio - 1), 0).tolist()}


def env_regions(est, gt, sky, observed, frame, sun):
    """Solid-angle-weighted mean radiance ratio est/GT per region of the upper hemisphere."""
    h, w = est.shape[:2]
    dirs = latlong_directions(h, w, frame)
    up = np.asarray(frame)[:, 2]
    elevation = np.degrees(np.arcsin(np.clip(dirs @ up, -1, 1)))
    to_sun = np.degrees(np.arccos(np.clip(dirs @ np.asarray(sun), -1, 1)))
    weight = np.sin((np.arange(h) + 0.5) / h * np.pi)[:, None] * np.ones((1, w))
    above = elevation > 0
    regions = {"near sun (<25 deg)": above & (to_sun < 25),
               "horizon band (0-10 deg)": above & (elevation < 10) & (to_sun >= 25),
               "zenith (>60 deg)": above & (elevation > 60) & (to_sun >= 25),
               "middle (10-60 deg)": above & (elevation >= 10) & (elevation <= 60) & (to_sun >= 25),
               "whole upper hemisphere": above}
    kinds = {"all": np.ones_like(above), "observed sky": observed & sky, "observed non-sky": observed & ~sky,
             "unseen (model)": ~observed & sky}
    out = {}
    for rname, rmask in regions.items():
        for kname, kmask in kinds.items():
            m = rmask & kmask
            if m.sum() == 0:
                continue
            wm = weight[m][:, None]
            out[f"{rname} / {kname}"] = {
                "texels": int(m.sum()), "solid_angle_fraction": float(weight[m].sum() / weight[above].sum()),
                "ratio": ((est[m] * wm).sum(0) / np.maximum((gt[m] * wm).sum(0), 1e-12)).tolist()}
    return out


def cosine_weighted_sky(env, frame):
    """(1/π)∫ L cos dω over the upper hemisphere of the env map: S_sky of an unoccluded horizontal
    surface."""
    h, w = env.shape[:2]
    dirs = latlong_directions(h, w, frame)
    cos = np.clip(dirs @ np.asarray(frame)[:, 2], 0, None)
    dw = (np.pi / h) * (2 * np.pi / w) * np.sin((np.arange(h) + 0.5) / h * np.pi)[:, None]
    return ((env * (cos * dw)[..., None]).sum((0, 1)) / np.pi).tolist()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--gt-sky", required=True, help="true sky, world-frame lat-long EXR (render_sky_latlong.py)")
    ap.add_argument("--rays", type=int, default=256)
    ap.add_argument("--json")
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    gt_sky_img, _ = _native.read_channels(args.gt_sky)
    gt_sky_img = gt_sky_img[..., :3].astype(np.float64)

    base = _native.vertex_lighting(scene, args.rays)
    preetham = _native.vertex_lighting(scene, args.rays, unseen_sky="preetham")
    frame = np.asarray(base["env_frame"])
    env = base["env_radiance"].astype(np.float64)
    h, w = env.shape[:2]
    dirs = latlong_directions(h, w, frame)
    above = dirs @ frame[:, 2] > 0
    gt_env = sample_latlong(gt_sky_img, dirs)
    sky = base["env_sky"] > 0
    observed = base["env_observed"] > 0
    n = base["normals"].shape[0]
    gt = gt_at_vertices(scene, base["view_samples"], n)

    results = {"scene": args.scene, "rays": args.rays,
               "sky_fit": {"turbidity": base["sky_turbidity"], "scale": np.asarray(base["sky_scale"]).tolist(),
                           "residual": base["sky_residual"], "atmosphere_used": base["atmosphere_used"],
                           "aerosol_density": base["atmosphere_aerosol"],
                           "atmosphere_scale": np.asarray(base["atmosphere_scale"]).tolist(),
                           "atmosphere_residual": base["atmosphere_residual"]},
               "env_vs_gt": env_regions(env, gt_env, sky, observed, frame, scene.sun_direction),
               "horizontal_unoccluded_sky_shading": {
                   "estimated_env": cosine_weighted_sky(np.where(sky[..., None] & above[..., None], env, 0), frame),
                   "gt_sky": cosine_weighted_sky(np.where(above[..., None], gt_env, 0), frame)}}

    # (a) as estimated; (b) the true sky above the horizon (all of it sky), the estimated map below.
    runs = {"estimated env": base, "estimated env, Preetham unseen sky": preetham}
    env_b = np.where(above[..., None], gt_env, env).astype(np.float32)
    runs["true sky above horizon"] = _native.vertex_lighting(scene, args.rays, env_b, above.astype(np.float32))
    runs["true sky, thesis' cos attenuation of S_ind"] = _native.vertex_lighting(
        scene, args.rays, env_b, above.astype(np.float32), attenuate_indirect=True)
    results["vertices"] = {}
    results["sun_color"] = {}
    with open(os.path.join(scene.gt_path, "lighting.json")) as fh:
        sun_gt = np.array(json.load(fh)["sun_color"])
    for name, r in runs.items():
        est = np.asarray(r["sun_color"])
        cos = est @ sun_gt / max(np.linalg.norm(est) * np.linalg.norm(sun_gt), 1e-12)
        results["sun_color"][name] = {"estimate": est.tolist(), "gt": sun_gt.tolist(), "pairs": r["sun_color_pairs"],
                                      "relative_error": float(np.linalg.norm(est - sun_gt) / np.linalg.norm(sun_gt)),
                                      "angle_deg": float(np.degrees(np.arccos(np.clip(cos, -1, 1))))}
    for name, r in runs.items():
        results["vertices"][name] = {
            "sky_shading": compare(np.asarray(r["sky_shading"], np.float64), gt["sky_shading"], 1e-3),
            "indirect_shading": compare(np.asarray(r["indirect_shading"], np.float64), gt["indirect_shading"], 1e-3),
            "env_total": compare(np.asarray(r["sky_shading"], np.float64) + np.asarray(r["indirect_shading"], np.float64),
                                 gt["sky_shading"] + gt["indirect_shading"], 1e-3)}
    print_report(results)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


def print_report(r):
    f = r["sky_fit"]
    print(f"sky fit: turbidity {f['turbidity']:.3f}, k {np.round(f['scale'], 5).tolist()}, residual {f['residual']:.4f}")
    if f["atmosphere_used"]:
        print(f"unseen sky: single-scattering atmosphere, aerosol density {f['aerosol_density']:.3f}, "
              f"k {np.round(f['atmosphere_scale'], 4).tolist()}, residual {f['atmosphere_residual']:.4f}")
    s = r["horizontal_unoccluded_sky_shading"]
    print(f"unoccluded horizontal S_sky: estimated env {np.round(s['estimated_env'], 4).tolist()}  "
          f"true sky {np.round(s['gt_sky'], 4).tolist()}")
    print(f"{'env map est/GT (solid-angle weighted)':52}{'texels':>7}{'dω %':>7}   ratio R G B")
    for k, v in r["env_vs_gt"].items():
        print(f"  {k:50}{v['texels']:7d}{100 * v['solid_angle_fraction']:7.1f}   "
              + " ".join(f"{x:5.3f}" for x in v["ratio"]))
    for name, c in r["sun_color"].items():
        print(f"L_sun, {name}: {np.round(c['estimate'], 4).tolist()} (gt {np.round(c['gt'], 4).tolist()}): "
              f"error {100 * c['relative_error']:.1f} %, angle {c['angle_deg']:.2f} deg, {c['pairs']} pairs")
    for name, layers in r["vertices"].items():
        print(f"per vertex, {name}:")
        for layer, c in layers.items():
            print(f"  {layer:17} n={c['vertices']:5d} bias " + " ".join(f"{100 * b:+6.1f}%" for b in c["bias"]) +
                  "   median est/gt " + " ".join(f"{x:5.3f}" for x in c["median_ratio"]) +
                  "   spread " + " ".join(f"{100 * x:4.1f}%" for x in c["spread"]))


if __name__ == "__main__":
    main()
