"""Which relight weight is off: per GT sun, the per-channel weights that best explain the GT relit
render from the GT layers, against the weights Sunshift derives.

    /usr/bin/python3 bench/relight_weights.py SCENE OUT [--json R.json]

OUT is a `sunshift decompose` output of SCENE (its lighting.json gives the derived weights, as `eval`
uses them: fixed sun radiance when the GT lamp keeps its colour). On eval's valid pixels (proxy-covered,
non-sky, unclipped input), pooled over the views, per channel c:
    truth_c ≈ R_gt·(a_c S_ind + b_c S_sky + c_c v'_gt S_sun'_gt)          (GT capture layers, GT new v', S_sun')
"joint" fits (a, b, c) together by least squares; "alone" fits one weight with the other two at the
derived values. PSNR (linear, mean over views, as eval) of that GT-layer relight with each set: with the
derived weights it is eval's GT-layer bound. Global weights cannot exceed "joint"; what is left above
it is the per-pixel change of S_ind and S_sky that no global weight models.
"""
import argparse
import json
import os
import sys

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "blender_addon"))
from sunshift import _native as s  # noqa: E402


def rgb(path):
    return s.read_image(path, "linear")[0]


def first(path):
    a, _ = s.read_channels(path)
    return a[..., 0] if a.ndim == 3 else a


def psnr(estimate, truth, mask):
    mse = float(np.mean((estimate[mask] - truth[mask]) ** 2))
    return 10 * np.log10(1.0 / mse) if mse > 0 else 100.0


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scene")
    p.add_argument("out")
    p.add_argument("--json")
    args = p.parse_args()
    gt = os.path.join(args.scene, "gt")
    scene = s.load_scene(args.scene)
    tracer = s.RayTracer(scene.proxy)
    tags = sorted(t for t in os.listdir(os.path.join(gt, "relit")) if os.path.exists(os.path.join(gt, "relit", t, "sun.json")))
    capture_color = json.load(open(os.path.join(gt, "lighting.json")))["sun_color"]
    relighter = s.Relighter(args.out, scene.views[0].name, args.scene)
    views = []
    for v in scene.views:
        d = os.path.join(gt, v.name)
        layers = {k: rgb(os.path.join(d, k + ".exr")) for k in ("reflectance", "sky_shading", "indirect_shading")}
        sky = first(os.path.join(d, "sky_mask.exr")) > 0.5
        maps = s.render_view_maps(tracer, v.camera)
        valid = (maps["triangle_id"] >= 0) & ~sky & np.asarray(v.valid).astype(bool)
        views.append((v.name, layers, valid))
    report = {}
    for tag in tags:
        sun_json = json.load(open(os.path.join(gt, "relit", tag, "sun.json")))
        fixed = np.allclose(sun_json["sun_color"], capture_color, rtol=1e-6)
        w = relighter.weights(sun_json["sun_direction"], "fixed" if fixed else "atmosphere")
        derived = np.stack([np.array(w["indirect"]), np.array(w["sky"]), np.array(w["sun"])], 1)  # (channel, term)
        terms, truths, masks = [], [], []
        for name, layers, valid in views:
            r = layers["reflectance"]
            vn = first(os.path.join(gt, "relit", tag, name, "visibility.exr"))
            sn = rgb(os.path.join(gt, "relit", tag, name, "sun_shading.exr"))
            terms.append(np.stack([r * layers["indirect_shading"], r * layers["sky_shading"], r * vn[..., None] * sn], -1))
            truths.append(rgb(os.path.join(gt, "relit", tag, name + ".exr")))
            masks.append(valid)

        def bound(weights):  # weights (channel, term)
            return float(np.mean([psnr((t * weights[None, None]).sum(-1), y, m) for t, y, m in zip(terms, truths, masks)]))

        joint = np.zeros((3, 3))
        alone = derived.copy()
        for c in range(3):
            a = np.concatenate([t[..., c, :][m] for t, m in zip(terms, masks)]).astype(np.float64)
            y = np.concatenate([t[..., c][m] for t, m in zip(truths, masks)]).astype(np.float64)
            joint[c] = np.linalg.lstsq(a, y, rcond=None)[0]
            for k in range(3):  # one weight, the others derived
                rest = y - a @ np.where(np.arange(3) == k, 0.0, derived[c])
                denominator = float(a[:, k] @ a[:, k])
                alone[c, k] = float(a[:, k] @ rest) / denominator if denominator > 0 else derived[c, k]
        names = ("indirect", "sky", "sun")
        entry = {"derived": {n: derived[:, k].tolist() for k, n in enumerate(names)},
                 "joint_fit": {n: joint[:, k].tolist() for k, n in enumerate(names)},
                 "alone_fit": {n: alone[:, k].tolist() for k, n in enumerate(names)},
                 "psnr_derived": bound(derived), "psnr_joint_fit": bound(joint), "psnr_ones": bound(np.ones((3, 3)))}
        for k, n in enumerate(names):
            one = derived.copy()
            one[:, k] = alone[:, k]
            entry["psnr_" + n + "_alone_fit"] = bound(one)
        report[tag] = entry
        f = lambda x: "(" + ", ".join(f"{y:.3f}" for y in x) + ")"
        print(f"{tag}: GT-layer relight PSNR derived {entry['psnr_derived']:.2f}, all weights 1 {entry['psnr_ones']:.2f}, "
              f"joint fit {entry['psnr_joint_fit']:.2f}")
        for k, n in enumerate(names):
            print(f"  w_{n:8s} derived {f(derived[:, k])}  alone fit {f(alone[:, k])} -> {entry['psnr_' + n + '_alone_fit']:.2f}"
                  f"  joint fit {f(joint[:, k])}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
