#!/usr/bin/python3
"""How wrong are the proxy's per-pixel normals, and what would the true ones buy? (#5, session 7)

    /usr/bin/python3 bench/normal_diag.py SCENE --true-proxy L0.ply [--out OUT] [--filter 0,3,10] [--json R]

Per view, the valid pixels as `sunshift eval` scores them (proxy-covered, non-sky, unclipped) where
the true geometry (--true-proxy, the level-0 proxy: exact geometry, from `make_scene.py --only-proxy
--degradation 0`) is seen at the same depth (within 3 %, so both see the same surface). The true
normal is that mesh's flat triangle normal turned to the camera; ours is the interpolated vertex
normal decompose uses (geometry/normal_filter.h, for each --filter iteration count). Printed per
class (walls |n_z| < 0.3, ground n_z > 0.9, everything): the angle between them (median, mean, 90th
and 99th percentile), the rate at which the sign of n·ω - 1e-3 (facing / facing away,
kGrazingSunCosine) disagrees with the truth's, and the mean |cos - cos_true| on truly sun-facing
pixels. The truth's facing sign also comes from the GT sun shading (cos = ΣS_sun / ΣL_sun, the
renderer's own normal), reported beside it as a check.

With --out (a decompose output of SCENE): the oracle "GT v where our normal's facing sign is
wrong" (eval's mean per-view shadow F1 with OUT's v replaced by the GT's on those pixels), i.e. what a
perfect normal fix could at most do to the labels through the sign of n·ω.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402
from facing_diag import _native  # noqa: E402

CLASSES = ("walls", "ground", "everything")


def face_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)


def stats(angles):
    if angles.size == 0:
        return dict(px=0)
    return dict(px=int(angles.size), median=float(np.median(angles)), mean=float(angles.mean()),
                p90=float(np.quantile(angles, 0.9)), p99=float(np.quantile(angles, 0.99)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--true-proxy", required=True)
    ap.add_argument("--out")
    ap.add_argument("--filter", default="0", help="comma-separated filter iteration counts")
    ap.add_argument("--json")
    args = ap.parse_args()
    proxy = fd.load_proxy(args.scene)
    scene, omega = proxy["scene"], proxy["omega"]
    true_mesh = _native.read_mesh(args.true_proxy)
    TV, TF = np.asarray(true_mesh.vertices, np.float64), np.asarray(true_mesh.triangles)
    TN = face_normals(TV, TF)
    true_tracer = _native.RayTracer(true_mesh)
    gt_color = None
    gl = os.path.join(args.scene, "gt", "lighting.json")
    if os.path.exists(gl):
        gt_color = float(np.sum(json.load(open(gl))["sun_color"]))
    # Per view: the true normal, the GT cosine and what the pixels need (independent of the filter).
    base = []
    for view in scene.views:
        g = fd.view_geometry(args.scene, proxy, view)
        tmaps = _native.render_view_maps(true_tracer, view.camera)
        ttri = tmaps["triangle_id"]
        d0, d2 = tmaps["depth_m"], g["maps"]["depth_m"]
        same = g["valid"] & (ttri >= 0) & (np.abs(d0 - d2) <= 0.03 * np.maximum(d2, 1e-6))
        tn = TN[np.where(ttri >= 0, ttri, 0)]
        point = (g["maps"]["barycentric"][..., :, None] * proxy["V"][g["vid"]]).sum(-2)
        to_cam = np.asarray(view.camera.center, np.float64) - point
        flip = (tn * to_cam).sum(-1) < 0
        tn[flip] *= -1
        gt_sun = _native.read_channels(os.path.join(g["gt_dir"], "sun_shading.exr"))[0][..., :3].sum(-1)
        cos_gt = gt_sun / gt_color if gt_color else np.full(d0.shape, np.nan)
        klass = {"walls": same & (np.abs(tn[..., 2]) < 0.3), "ground": same & (tn[..., 2] > 0.9),
                 "everything": same}
        base.append(dict(view=view, g=g, same=same, tn=tn, cos_true=tn @ omega, cos_gt=cos_gt, klass=klass))
    report = {}
    for iters in [int(x) for x in args.filter.split(",") if x.strip()]:
        VN = np.asarray(_native.proxy_vertex_normals(scene.proxy, iters), np.float64)
        per = {c: dict(angles=[], flips=0, flips_render=0, px=0, cos_err=[]) for c in CLASSES}
        oracle = []
        for b in base:
            g = b["g"]
            bary = g["maps"]["barycentric"]
            n = (bary[..., :, None] * VN[g["vid"]]).sum(-2)
            n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
            cos = n @ omega
            facing, true_facing = cos > fd.GRAZING, b["cos_true"] > fd.GRAZING
            render_facing = b["cos_gt"] > fd.GRAZING
            ang = np.degrees(np.arccos(np.clip((n * b["tn"]).sum(-1), -1, 1)))
            ang = np.where(b["same"], ang, np.inf)
            for c in CLASSES:
                m = b["klass"][c]
                per[c]["angles"].append(ang[m])
                per[c]["flips"] += int((m & (facing != true_facing)).sum())
                per[c]["flips_render"] += int((m & (facing != render_facing)).sum())
                per[c]["px"] += int(m.sum())
                tf = m & true_facing
                per[c]["cos_err"].append(np.abs(np.maximum(cos, 0) - b["cos_true"])[tf])
            if args.out:
                lay = bd.channels(os.path.join(args.out, "layers", b["view"].name + ".exr"))
                est, gt, valid = lay["visibility.V"] < 0.5, g["gt_v"] < 0.5, g["valid"]
                wrong_sign = valid & (facing != render_facing)
                # Why the sign is wrong: the true surface is edge-on to the sun (|cos| < 0.02, ~1°: no
                # normal estimate gets that sign right), the normal is off by a little (< 15°: noise a
                # filter can reduce) or by a lot (the proxy's shape differs: fattened posts, crowns).
                near = b["same"] & (ang < 15)
                parts = {"all": wrong_sign, "edge_on": wrong_sign & (np.abs(b["cos_gt"]) < 0.02),
                         "small_angle": wrong_sign & (np.abs(b["cos_gt"]) >= 0.02) & near,
                         "large_angle_or_other_surface": wrong_sign & (np.abs(b["cos_gt"]) >= 0.02) & ~near}
                o = dict(view=b["view"].name)
                for key, m in parts.items():
                    e2 = np.where(m, gt, est)
                    o[key] = dict(px=int(m.sum()), wrong_px=int((m & (est != gt)).sum()),
                                  f1=fd.f1_of(int((e2 & gt & valid).sum()), int((e2 & ~gt & valid).sum()),
                                              int((~e2 & gt & valid).sum())))
                o["f1"] = fd.f1_of(int((est & gt & valid).sum()), int((est & ~gt & valid).sum()),
                                   int((~est & gt & valid).sum()))
                oracle.append(o)
        r = {}
        print(f"\nfilter iterations {iters}")
        for c in CLASSES:
            s = stats(np.concatenate(per[c]["angles"]))
            ce = np.concatenate(per[c]["cos_err"])
            s.update(sign_flip_rate=per[c]["flips"] / max(per[c]["px"], 1),
                     sign_flip_rate_vs_render=per[c]["flips_render"] / max(per[c]["px"], 1),
                     mean_abs_cos_err_sunward=float(ce.mean()) if ce.size else None)
            r[c] = s
            print(f"  {c:10s} {s['px']:7d} px  angle median {s.get('median', 0):5.2f}  mean {s.get('mean', 0):5.2f}  "
                  f"p90 {s.get('p90', 0):5.2f}  p99 {s.get('p99', 0):6.2f} deg;  facing sign wrong "
                  f"{100 * s['sign_flip_rate']:.2f} % (vs render cos {100 * s['sign_flip_rate_vs_render']:.2f} %);  "
                  f"|dcos| sunward {s['mean_abs_cos_err_sunward'] or 0:.4f}")
        if oracle:
            r["oracle"] = dict(f1=float(np.mean([o["f1"] for o in oracle])), views=oracle)
            print(f"  oracle, GT v where our facing sign is wrong: F1 {r['oracle']['f1']:.4f} ->")
            for key in ("all", "edge_on", "small_angle", "large_angle_or_other_surface"):
                f1o = float(np.mean([o[key]["f1"] for o in oracle]))
                r["oracle"][key] = f1o
                print(f"    {key:30s} {f1o:.4f}  ({sum(o[key]['px'] for o in oracle)} px, "
                      f"{sum(o[key]['wrong_px'] for o in oracle)} of them wrong)")
        report[str(iters)] = r
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
