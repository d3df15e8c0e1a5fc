#!/usr/bin/python3
"""Shadow-F1 error in the pergola's slat-lattice region of a generated courtyard (#5, session 6).

    /usr/bin/python3 bench/lattice_diag.py SCENE OUT [OUT2 ...]

The region is geometric, not taken from any output: pixels whose proxy point lies below the slats
and whose sun ray crosses the slat layer (z = 2.62 m) inside the slats' footprint ("ground"), and
proxy points at slat/beam height over that footprint ("body"). The footprint is the 1-99 % box, in
the generator's sun frame (rotated by 90 deg - sun azimuth), of the proxy vertices at 2.55-2.8 m
within 2.2 m of the pergola's nominal centre (2, 3) (samples/generate/scene_builder.py). Only
meaningful on scenes from that generator with a proxy that keeps the slats (levels 0-2).

Per view and OUT: F1 (eval's: valid pixels, v < 0.5), the wrong pixels (FP false shadow / FN false
light) in each region, and the mean F1 with the GT v put on each region (oracle).
"""
import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402

_native = bd._native
SLAT_Z = 2.62


def regions(scene_dir, scene, tracer):
    V = np.asarray(scene.proxy.vertices, np.float64)
    F = np.asarray(scene.proxy.triangles)
    omega = np.asarray(scene.sun_direction, np.float64)
    azimuth = math.degrees(math.atan2(omega[0], omega[1]))
    a = math.radians(90.0 - azimuth)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])  # local -> world
    local = V[:, :2] @ rot  # world -> local (row vectors)
    sel = (V[:, 2] > 2.55) & (V[:, 2] < 2.8) & (np.abs(local[:, 0] - 2) < 2.2) & (np.abs(local[:, 1] - 3) < 2.2)
    if sel.sum() < 10:
        raise SystemExit(f"{scene_dir}: no slat-level proxy vertices near the pergola (a proxy without slats?)")
    lo, hi = np.percentile(local[sel], 1, axis=0), np.percentile(local[sel], 99, axis=0)
    out = {}
    for view in scene.views:
        sky = next(iter(bd.channels(os.path.join(scene_dir, "gt", view.name, "sky_mask.exr")).values())) > 0.5
        maps = _native.render_view_maps(tracer, view.camera)
        tri, bary = maps["triangle_id"], maps["barycentric"]
        covered = tri >= 0
        valid = covered & ~sky & np.asarray(view.valid).astype(bool)
        P = (bary[..., :, None] * V[F[np.where(covered, tri, 0)]]).sum(-2)
        t = (SLAT_Z - P[..., 2]) / max(omega[2], 1e-6)
        cross = (P[..., :2] + t[..., None] * omega[:2]) @ rot
        inside = np.all((cross > lo) & (cross < hi), axis=-1)
        ground = valid & inside & (P[..., 2] < 2.3)
        body = valid & (P[..., 2] >= 2.3) & np.all(np.abs(P[..., :2] @ rot - (lo + hi) / 2) < (hi - lo) / 2 + 0.2, axis=-1)
        out[view.name] = (valid, ground, body)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("outs", nargs="+")
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    tracer = _native.RayTracer(scene.proxy)
    reg = regions(args.scene, scene, tracer)
    for out in args.outs:
        print(f"\n{out}")
        print(f"{'view':10s} {'F1':>7s} {'FP':>6s} {'FN':>6s} | ground px  FP  FN  oracle | body px  FP  FN  oracle")
        rows = []
        for view in scene.views:
            valid, ground, body = reg[view.name]
            gt_v = next(iter(bd.channels(os.path.join(args.scene, "gt", view.name, "visibility.exr")).values()))
            vis = bd.channels(os.path.join(out, "layers", view.name + ".exr"))["visibility.V"]
            est, gt = vis < 0.5, gt_v < 0.5

            def f1(s):
                tp, fp, fn = np.sum(s & gt & valid), np.sum(s & ~gt & valid), np.sum(~s & gt & valid)
                return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)
            r = [f1(est), np.sum(est & ~gt & valid), np.sum(~est & gt & valid)]
            for m in (ground, body):
                r += [m.sum(), np.sum(est & ~gt & m), np.sum(~est & gt & m), f1(np.where(m, gt, est))]
            r.append(f1(np.where(ground | body, gt, est)))
            rows.append(r)
            print(f"{view.name:10s} {r[0]:7.4f} {r[1]:6d} {r[2]:6d} | {r[3]:9d} {r[4]:4d} {r[5]:3d} {r[6]:7.4f} |"
                  f" {r[7]:7d} {r[8]:3d} {r[9]:3d} {r[10]:7.4f}")
        a = np.array(rows, dtype=np.float64)
        print(f"{'mean/sum':10s} {a[:, 0].mean():7.4f} {int(a[:, 1].sum()):6d} {int(a[:, 2].sum()):6d} | "
              f"{int(a[:, 3].sum()):9d} {int(a[:, 4].sum()):4d} {int(a[:, 5].sum()):3d} {a[:, 6].mean():7.4f} | "
              f"{int(a[:, 7].sum()):7d} {int(a[:, 8].sum()):3d} {int(a[:, 9].sum()):3d} {a[:, 10].mean():7.4f}; "
              f"both regions GT: {a[:, 11].mean():.4f}")


if __name__ == "__main__":
    main()
