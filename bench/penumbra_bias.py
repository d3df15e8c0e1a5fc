#!/usr/bin/python3
"""Stage 7's penumbra re-solve against the stage-6 matte and the GT visibility (#5).

    /usr/bin/python3 bench/penumbra_bias.py SCENE OUT_NO_REFINE OUT_REFINE

OUT_NO_REFINE from `sunshift decompose --no-refine`, OUT_REFINE from the default. On the valid
pixels (as `sunshift eval`: proxy-covered, non-sky, unclipped) whose v stage 7 changed: mean and
mean absolute error of both v against GT v, per GT-v bin, and the pixels that changed side of
0.5 (new false / true shadow, new false / true light); then eval's mean-over-views shadow
precision, recall and F1 of both outputs.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402  (channels, the module import)

_native = bd._native


def scores(shadow, gt_shadow, valid):
    tp = np.sum(shadow & gt_shadow & valid)
    fp = np.sum(shadow & ~gt_shadow & valid)
    fn = np.sum(~shadow & gt_shadow & valid)
    if tp + fp + fn == 0:
        return 1.0, 1.0, 1.0  # as core/metrics.cc: nothing to detect, nothing detected
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("stage6")
    ap.add_argument("stage7")
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    tracer = _native.RayTracer(scene.proxy)
    rows, per_view, flips = [], {"stage6": [], "stage7": []}, np.zeros(4, dtype=np.int64)
    for view in scene.views:
        gt_dir = os.path.join(args.scene, "gt", view.name)
        gt_v = list(bd.channels(os.path.join(gt_dir, "visibility.exr")).values())[0]
        sky = list(bd.channels(os.path.join(gt_dir, "sky_mask.exr")).values())[0] > 0.5
        maps = _native.render_view_maps(tracer, view.camera)
        valid = (maps["triangle_id"] >= 0) & ~sky & np.asarray(view.valid).astype(bool)
        v6 = bd.channels(os.path.join(args.stage6, "layers", view.name + ".exr"))["visibility.V"]
        v7 = bd.channels(os.path.join(args.stage7, "layers", view.name + ".exr"))["visibility.V"]
        gt_shadow = gt_v < 0.5
        per_view["stage6"].append(scores(v6 < 0.5, gt_shadow, valid))
        per_view["stage7"].append(scores(v7 < 0.5, gt_shadow, valid))
        changed = (v6 != v7) & valid
        s6, s7 = v6 < 0.5, v7 < 0.5
        flips += [np.sum(changed & ~s6 & s7 & ~gt_shadow), np.sum(changed & ~s6 & s7 & gt_shadow),
                  np.sum(changed & s6 & ~s7 & gt_shadow), np.sum(changed & s6 & ~s7 & ~gt_shadow)]
        rows.append(np.stack([gt_v[changed], v6[changed], v7[changed]], 1))
    a = np.concatenate(rows)
    print(f"{len(a)} valid pixels changed by stage 7")
    print("GT v bin     pixels  mean GT  mean v6  mean v7  |v6-GT|  |v7-GT|")
    for lo, hi in [(0, 0.01), (0.01, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 0.99), (0.99, 1.01), (0, 1.01)]:
        m = (a[:, 0] >= lo) & (a[:, 0] < hi)
        if not m.any():
            continue
        g, x6, x7 = a[m, 0], a[m, 1], a[m, 2]
        print(f"[{lo:.2f},{min(hi, 1):.2f}) {m.sum():8d}  {g.mean():.3f}    {x6.mean():.3f}    {x7.mean():.3f}    "
              f"{np.abs(x6 - g).mean():.3f}    {np.abs(x7 - g).mean():.3f}")
    print(f"bias v6 {np.mean(a[:, 1] - a[:, 0]):+.3f}, v7 {np.mean(a[:, 2] - a[:, 0]):+.3f}")
    print(f"crossed 0.5: to shadow {flips[0]} false + {flips[1]} true; to light {flips[2]} false + {flips[3]} true")
    for k, v in per_view.items():
        p, r, f = np.mean(v, axis=0)
        print(f"{k}: shadow precision {p:.4f} recall {r:.4f} F1 {f:.4f} (mean over views)")
