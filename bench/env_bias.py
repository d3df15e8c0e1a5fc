#!/usr/bin/python3
"""Per-channel colour bias of the reflectance and S_env under the photographed shadows (#5, #6).

    /usr/bin/python3 bench/env_bias.py SCENE OUT [OUT ...] [--json REPORT]

For every decompose output: the mean log ratio per channel (R / G / B, in %) of the reflectance
against the GT's, on GT-lit and GT-shadowed valid pixels (GT v >= 0.5 / < 0.5, valid as `sunshift
eval` defines it), their difference (shadow minus lit: the colour error a revealed pixel shows when
a new sun lights it), and the same for S_env = S_sky + S_ind against GT S_sky + S_ind on the GT
shadow, split by the distance to the GT shadow boundary (<= 3 px, 4-10 px, > 10 px). Pixel-weighted
over all views. GT is read here only, never by the pipeline.

    /usr/bin/python3 bench/env_bias.py SCENE OUT --oracle {full,colour} [--band {all,le3,gt3}] --oracle-out DIR

writes a copy of OUT whose reflectance on the GT-shadowed valid pixels (within the band) is an
oracle's, with S_sky and S_ind rescaled so that R * S_tot stays the photo: `full` is GT R times the
view's mean lit bias (a shadowed R as right as the lit one), `colour` is our R with the view's mean
shadow-minus-lit bias per channel removed (the best any per-view colour factor can do). Then
`sunshift eval SCENE DIR` gives the relit PSNR such a correction would reach.
"""
import shutil
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_addon"))
from sunshift import _native  # noqa: E402
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402  (distance_to_edge)


def channels(path):
    data, names = _native.read_channels(path)
    return {n: data[..., i] for i, n in enumerate(names)}


def rgb(layer, prefix):
    return np.stack([layer[f"{prefix}.{c}"] for c in "RGB"], axis=-1).astype(np.float64)


def gt_rgb(path):
    data, _ = _native.read_channels(path)
    return data[..., :3].astype(np.float64)


def boundary_distance(shadow, max_d=64):
    """Chebyshev distance of every pixel to the nearest pixel of the other class (0 on the boundary)."""
    edge = np.zeros_like(shadow)
    edge[1:, :] |= shadow[1:, :] != shadow[:-1, :]
    edge[:-1, :] |= shadow[1:, :] != shadow[:-1, :]
    edge[:, 1:] |= shadow[:, 1:] != shadow[:, :-1]
    edge[:, :-1] |= shadow[:, 1:] != shadow[:, :-1]
    return bd.distance_to_edge(edge, max_d)


def log_ratio(a, b):
    ok = (a > 1e-4).all(-1) & (b > 1e-4).all(-1)
    return np.log(np.where(a > 1e-4, a, 1.0) / np.where(b > 1e-4, b, 1.0)), ok


class Sums:
    """Pixel-weighted sums of a per-channel log ratio over the views."""

    def __init__(self):
        self.total, self.count = np.zeros(3), 0

    def add(self, values, mask):
        self.total += values[mask].sum(0)
        self.count += int(mask.sum())

    def percent(self):
        return [round(100.0 * t / max(1, self.count), 2) for t in self.total]


def report(scene_root, scene, tracer, view_image, out):
    keys = ["R_lit", "R_shadow", "Senv_shadow", "Senv_shadow_le3", "Senv_shadow_4to10", "Senv_shadow_gt10",
            "R_shadow_le3", "R_shadow_4to10", "R_shadow_gt10"]
    sums = {k: Sums() for k in keys}
    for view in scene.views:
        gt_dir = os.path.join(scene_root, "gt", view.name)
        gt_vis = list(channels(os.path.join(gt_dir, "visibility.exr")).values())[0]
        sky = list(channels(os.path.join(gt_dir, "sky_mask.exr")).values())[0] > 0.5
        gt_r = gt_rgb(os.path.join(gt_dir, "reflectance.exr"))
        gt_env = gt_rgb(os.path.join(gt_dir, "sky_shading.exr")) + gt_rgb(os.path.join(gt_dir, "indirect_shading.exr"))
        maps = _native.render_view_maps(tracer, view.camera)
        _, image_valid = view_image[view.name]
        valid = (maps["triangle_id"] >= 0) & ~sky & image_valid
        lay = channels(os.path.join(out, "layers", view.name + ".exr"))
        env = rgb(lay, "sky_shading") + rgb(lay, "indirect_shading")
        lr, ok_r = log_ratio(rgb(lay, "reflectance"), gt_r)
        le, ok_e = log_ratio(env, gt_env)
        shadow = gt_vis < 0.5
        dist = boundary_distance(shadow)
        sums["R_lit"].add(lr, valid & ok_r & ~shadow)
        base_r, base_e = valid & ok_r & shadow, valid & ok_e & shadow
        sums["R_shadow"].add(lr, base_r)
        sums["Senv_shadow"].add(le, base_e)
        for suffix, band in (("le3", dist <= 3), ("4to10", (dist > 3) & (dist <= 10)), ("gt10", dist > 10)):
            sums["Senv_shadow_" + suffix].add(le, base_e & band)
            sums["R_shadow_" + suffix].add(lr, base_r & band)
    result = {k: {"percent_rgb": s.percent(), "pixels": s.count} for k, s in sums.items()}
    lit, shad = result["R_lit"]["percent_rgb"], result["R_shadow"]["percent_rgb"]
    result["R_shadow_minus_lit"] = {"percent_rgb": [round(s - l, 2) for s, l in zip(shad, lit)]}
    return result


def write_oracle(scene_root, scene, tracer, view_image, src, dst, kind, band):
    shutil.copytree(src, dst)
    for stale in ("fused.ply", "fused.json"):  # the fused caster's stamp no longer matches: fuse again
        path = os.path.join(dst, "casters", stale)
        if os.path.exists(path):
            os.remove(path)
    for view in scene.views:
        path = os.path.join(dst, "layers", view.name + ".exr")
        data, names = _native.read_channels(path)
        data = data.astype(np.float32).copy()
        index = {n: i for i, n in enumerate(names)}
        gt_dir = os.path.join(scene_root, "gt", view.name)
        gt_vis = list(channels(os.path.join(gt_dir, "visibility.exr")).values())[0]
        sky = list(channels(os.path.join(gt_dir, "sky_mask.exr")).values())[0] > 0.5
        gt_r = gt_rgb(os.path.join(gt_dir, "reflectance.exr"))
        maps = _native.render_view_maps(tracer, view.camera)
        valid = (maps["triangle_id"] >= 0) & ~sky & view_image[view.name][1]
        refl = np.stack([data[..., index[f"reflectance.{c}"]] for c in "RGB"], -1).astype(np.float64)
        ok = valid & (refl > 1e-4).all(-1) & (gt_r > 1e-4).all(-1)
        shadow = gt_vis < 0.5
        lit_bias = np.log(refl[ok & ~shadow] / gt_r[ok & ~shadow]).mean(0)
        if kind == "full":
            target = gt_r * np.exp(lit_bias)
        else:
            shadow_bias = np.log(refl[ok & shadow] / gt_r[ok & shadow]).mean(0)
            target = refl * np.exp(lit_bias - shadow_bias)
        dist = boundary_distance(shadow)
        where = ok & shadow & {"all": True, "le3": dist <= 3, "gt3": dist > 3}[band]
        v = data[..., index["visibility.V"]].astype(np.float64)
        for ci, c in enumerate("RGB"):
            sun = data[..., index[f"sun_shading.{c}"]].astype(np.float64)
            sky_s = data[..., index[f"sky_shading.{c}"]].astype(np.float64)
            ind_s = data[..., index[f"indirect_shading.{c}"]].astype(np.float64)
            env = sky_s + ind_s
            new_r = np.where(where, target[..., ci], refl[..., ci])
            # R_new (v S_sun + f E) = R (v S_sun + E): the photo stays reproduced.
            new_env = refl[..., ci] / np.maximum(new_r, 1e-6) * (v * sun + env) - v * sun
            f = np.where(where & (env > 1e-6), np.maximum(new_env, 0.0) / np.maximum(env, 1e-6), 1.0)
            data[..., index[f"sky_shading.{c}"]] = (sky_s * f).astype(np.float32)
            data[..., index[f"indirect_shading.{c}"]] = (ind_s * f).astype(np.float32)
            data[..., index[f"reflectance.{c}"]] = new_r.astype(np.float32)
        _native.write_image(path, data, names, False)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("outs", nargs="+")
    parser.add_argument("--json")
    parser.add_argument("--oracle", choices=("full", "colour"))
    parser.add_argument("--band", choices=("all", "le3", "gt3"), default="all")
    parser.add_argument("--oracle-out")
    args = parser.parse_args()
    scene = _native.load_scene(args.scene)
    tracer = _native.RayTracer(scene.proxy)
    view_image = {v.name: (np.asarray(v.image), np.asarray(v.valid).astype(bool)) for v in scene.views}
    if args.oracle:
        if len(args.outs) != 1 or not args.oracle_out:
            sys.exit("--oracle needs one OUT and --oracle-out DIR")
        if os.path.exists(args.oracle_out):
            sys.exit(f"{args.oracle_out}: exists; the oracle writes a fresh copy")
        write_oracle(args.scene, scene, tracer, view_image, args.outs[0], args.oracle_out, args.oracle, args.band)
        sys.exit(0)
    full = {}
    for out in args.outs:
        full[out] = report(args.scene, scene, tracer, view_image, out)
        print(f"== {out}   (mean log ratio, % R / G / B; pixels)")
        for key, row in full[out].items():
            print(f"  {key:22s} {' / '.join(f'{p:+6.2f}' for p in row['percent_rgb'])}   {row.get('pixels', '')}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(full, f, indent=1)
