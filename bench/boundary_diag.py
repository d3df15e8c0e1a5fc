#!/usr/bin/python3
"""Shadow-boundary and reflectance-LMSE diagnosis of decompose outputs against a scene's GT (#5).

    /usr/bin/python3 bench/boundary_diag.py SCENE OUT [OUT ...] [--json REPORT]

Per view and output folder: shadow F1 (v < 0.5, valid pixels as `sunshift eval` defines them),
reflectance and shading LMSE (Grosse et al., 20x20 windows, stride 10, as core/metrics.cc), where
the wrong shadow pixels lie (distance to the GT shadow boundary; false positives vs negatives),
how much of the reflectance LMSE sits in windows with wrong visibility, how many false shadows face
away from the sun by the proxy, and the F1 ceilings of fixing only our boundary band or only the
facing-away pixels (GT v put in there). The numbers agree
with `sunshift eval` (same definitions); this script exists for the breakdowns eval does not print.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_addon"))
from sunshift import _native  # noqa: E402


def channels(path):
    data, names = _native.read_channels(path)
    return {n: data[..., i] for i, n in enumerate(names)}


def rgb(layer, prefix):
    return np.stack([layer[f"{prefix}.{c}"] for c in "RGB"], axis=-1)


def gt_rgb(path):
    data, names = _native.read_channels(path)
    return data[..., :3]


def window_errors(estimate, truth, mask, window=20, stride=10):
    """Per-window scaled squared error and the all-zero estimate's, as core/metrics.cc Lmse."""
    h, w = mask.shape
    m = mask.astype(np.float64)[..., None]
    ge, ee, gg = truth * estimate * m, estimate * estimate * m, truth * truth * m

    def integral(a):
        s = np.zeros((h + 1, w + 1, a.shape[2]))
        s[1:, 1:] = a.cumsum(0).cumsum(1)
        return s

    sge, see, sgg = integral(ge), integral(ee), integral(gg)
    errors, zeros, boxes = [], [], []
    for y0 in range(0, max(1, h - window + stride), stride):
        for x0 in range(0, max(1, w - window + stride), stride):
            y1, x1 = min(h, y0 + window), min(w, x0 + window)

            def box(s):
                return s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]

            a, b, c = box(sge), box(see), box(sgg)
            err = np.where(b > 0, c - a * a / np.where(b > 0, b, 1), c)
            errors.append(np.maximum(err, 0).sum())
            zeros.append(c.sum())
            boxes.append((y0, y1, x0, x1))
    return np.array(errors), np.array(zeros), boxes


def distance_to_edge(edge, max_d=6):
    """Chebyshev distance of every pixel to the nearest `edge` pixel, capped at max_d: the edge
    grown by one 3x3 dilation per step."""
    dist = np.full(edge.shape, max_d, dtype=np.int32)
    cur = edge.copy()
    dist[cur] = 0
    for d in range(1, max_d):
        grown = cur.copy()
        grown[1:, :] |= cur[:-1, :]
        grown[:-1, :] |= cur[1:, :]
        grown2 = grown.copy()
        grown2[:, 1:] |= grown[:, :-1]
        grown2[:, :-1] |= grown[:, 1:]
        dist[grown2 & ~cur] = d
        cur = grown2
    return dist


def boundary_distance(shadow, max_d=6):
    """Chebyshev distance (capped) of every pixel to the nearest pixel of the other class."""
    edge = np.zeros_like(shadow)
    edge[:, :-1] |= shadow[:, :-1] != shadow[:, 1:]
    edge[:, 1:] |= shadow[:, :-1] != shadow[:, 1:]
    edge[:-1, :] |= shadow[:-1, :] != shadow[1:, :]
    edge[1:, :] |= shadow[:-1, :] != shadow[1:, :]
    return distance_to_edge(edge, max_d)


def boundary_distance_masked(shadow, mask, max_d=6):
    """As boundary_distance, from the class changes between 4-neighbours that are both in mask."""
    edge = np.zeros_like(shadow)
    h_pair = (shadow[:, :-1] != shadow[:, 1:]) & mask[:, :-1] & mask[:, 1:]
    v_pair = (shadow[:-1, :] != shadow[1:, :]) & mask[:-1, :] & mask[1:, :]
    edge[:, :-1] |= h_pair
    edge[:, 1:] |= h_pair
    edge[:-1, :] |= v_pair
    edge[1:, :] |= v_pair
    return distance_to_edge(edge, max_d)


def view_report(scene, tracer, view, out):
    name = view.name
    gt_dir = os.path.join(scene_root, "gt", name)
    gt_v = channels(os.path.join(gt_dir, "visibility.exr"))
    gt_vis = list(gt_v.values())[0]
    sky = list(channels(os.path.join(gt_dir, "sky_mask.exr")).values())[0] > 0.5
    gt_r = gt_rgb(os.path.join(gt_dir, "reflectance.exr"))
    gt_s = (gt_vis[..., None] * gt_rgb(os.path.join(gt_dir, "sun_shading.exr")) +
            gt_rgb(os.path.join(gt_dir, "sky_shading.exr")) + gt_rgb(os.path.join(gt_dir, "indirect_shading.exr")))
    maps = _native.render_view_maps(tracer, view.camera)
    image, image_valid = view_image[name]
    valid = (maps["triangle_id"] >= 0) & ~sky & image_valid
    lay = channels(os.path.join(out, "layers", name + ".exr"))
    vis = lay["visibility.V"]
    est_shadow, gt_shadow = vis < 0.5, gt_vis < 0.5
    tp = np.sum(est_shadow & gt_shadow & valid)
    fp = np.sum(est_shadow & ~gt_shadow & valid)
    fn = np.sum(~est_shadow & gt_shadow & valid)
    f1 = 2 * tp / max(1, 2 * tp + fp + fn)
    dist = boundary_distance(gt_shadow)
    wrong = (est_shadow != gt_shadow) & valid
    # Facing away by the proxy: the layers' S_sun is 0 there (v forced to 0 unless labelled light).
    sunward = rgb(lay, "sun_shading").sum(-1) > 0
    # Ceilings: F1 if v were the GT's on the sun-facing pixels within k px (Chebyshev) of our own
    # v < 0.5 boundary (k = 0: the 2-px band stage 6 mattes), or on the facing-away pixels.
    our_dist = boundary_distance_masked(est_shadow, sunward)

    def f1_of(v):
        s = v < 0.5
        t, p_, n_ = np.sum(s & gt_shadow & valid), np.sum(s & ~gt_shadow & valid), np.sum(~s & gt_shadow & valid)
        return float(2 * t / max(1, 2 * t + p_ + n_))
    refl = rgb(lay, "reflectance")
    shading = (vis[..., None] * rgb(lay, "sun_shading") + rgb(lay, "sky_shading") + rgb(lay, "indirect_shading"))
    e, z, boxes = window_errors(refl.astype(np.float64), gt_r.astype(np.float64), valid)
    es, zs, _ = window_errors(shading.astype(np.float64), gt_s.astype(np.float64), valid)
    # LMSE share of windows that contain a wrong-visibility pixel.
    wrong_window = np.array([wrong[y0:y1, x0:x1].any() for (y0, y1, x0, x1) in boxes])
    total = e.sum()
    return {
        "name": name,
        "f1": float(f1), "fp": int(fp), "fn": int(fn), "tp": int(tp),
        "wrong_within_1px": float(np.sum(wrong & (dist <= 1)) / max(1, wrong.sum())),
        "wrong_within_2px": float(np.sum(wrong & (dist <= 2)) / max(1, wrong.sum())),
        "lmse": float(total / max(1e-30, z.sum())),
        "shading_lmse": float(es.sum() / max(1e-30, zs.sum())),
        "lmse_share_in_wrong_windows": float(e[wrong_window].sum() / max(1e-30, total)),
        "window_fraction_wrong": float(wrong_window.mean()),
        "lmse_top10pct_windows_share": float(np.sort(e)[::-1][: max(1, len(e) // 10)].sum() / max(1e-30, total)),
        "fp_facing_away": int(np.sum(est_shadow & ~gt_shadow & valid & ~sunward)),
        "fn_facing_away": int(np.sum(~est_shadow & gt_shadow & valid & ~sunward)),
        "wrong_on_our_band": int(np.sum(wrong & sunward & (our_dist == 0))),
        "f1_if_band0_exact": f1_of(np.where(sunward & (our_dist <= 0), gt_vis, vis)),
        "f1_if_band1_exact": f1_of(np.where(sunward & (our_dist <= 1), gt_vis, vis)),
        "f1_if_facing_away_exact": f1_of(np.where(~sunward, gt_vis, vis)),
        "_lmse_num": float(total), "_lmse_den": float(z.sum()),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene")
    parser.add_argument("outs", nargs="+")
    parser.add_argument("--json")
    args = parser.parse_args()
    scene_root = args.scene
    scene = _native.load_scene(args.scene)
    tracer = _native.RayTracer(scene.proxy)
    view_image = {v.name: (np.asarray(v.image), np.asarray(v.valid).astype(bool)) for v in scene.views}
    report = {}
    for out in args.outs:
        rows = [view_report(scene, tracer, v, out) for v in scene.views]
        report[out] = rows
        print(f"== {out}")
        print("view        F1     FP     FN   wrong<=1px  LMSE    shLMSE  LMSE-in-wrong-windows")
        for r in rows:
            print(f"{r['name']:10s} {r['f1']:.4f} {r['fp']:6d} {r['fn']:6d}   {r['wrong_within_1px']:.2f}      "
                  f"{r['lmse']:.4f}  {r['shading_lmse']:.4f}  {r['lmse_share_in_wrong_windows']:.2f}")
        mean = lambda k: np.mean([r[k] for r in rows])  # noqa: E731
        print(f"{'mean':10s} {mean('f1'):.4f} {int(mean('fp')):6d} {int(mean('fn')):6d}   {mean('wrong_within_1px'):.2f}      "
              f"{mean('lmse'):.4f}  {mean('shading_lmse'):.4f}  {mean('lmse_share_in_wrong_windows'):.2f}")
        total = lambda k: int(sum(r[k] for r in rows))  # noqa: E731
        print(f"wrong px: {total('fp')} false shadow ({total('fp_facing_away')} facing away by the proxy), "
              f"{total('fn')} false light ({total('fn_facing_away')} facing away); "
              f"{total('wrong_on_our_band')} sun-facing wrong px on our 2-px boundary band")
        print(f"F1 ceilings (GT v put in): our 2-px band {mean('f1_if_band0_exact'):.4f}, our 4-px band "
              f"{mean('f1_if_band1_exact'):.4f}, facing-away px {mean('f1_if_facing_away_exact'):.4f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
