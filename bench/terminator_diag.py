#!/usr/bin/python3
"""Is there photometric evidence at the proxy's terminator for the pixels labelled shadow that are lit? (#5)

    /usr/bin/python3 bench/terminator_diag.py SCENE OUT [--radius 3] [--chroma 0.15] [--json REPORT]

Population: the valid pixels (eval's: proxy-covered, non-sky, unclipped) that OUT labels shadow
(shadow_label.V = 0) and that lie in bench/f1_map.py's FA or TERM zone (facing away by the proxy's
interpolated normal, or sun-facing within 9 px of such a pixel), with OUT's v < 0.5. For each, the
references of intrinsic/terminator_split.h: within --radius px, of log-chromaticity within --chroma
(L1) of the pixel's, the median luminance I_s of the labelled-shadow pixels and I_l of the labelled-
light sun-facing ones (both needed, I_l >= 1.05 I_s). The photo's position between them,
q = (I_p - I_s) / (I_l - I_s), is what a photo-placed split can use: q >= 1/2 is v >= 1/2 for a
pixel of the same material and surface (SplitAtPhotoTerminator's rule).

Prints the q histogram of GT-lit and GT-shadow pixels, split into green (canopy: G > 1.15 R and
G > 1.15 B in the photo) and the rest (posts, beams, walls), and eval's mean F1 after turning to
lit the population pixels at q >= 1/2, 1/4 (emulated on OUT's v: downstream stages not re-run).
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402

_native = bd._native
BINS = [-np.inf, 0.0, 0.1, 0.25, 0.5, 0.75, np.inf]


f1 = fd.f1_of  # eval's shadow F1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--radius", type=int, default=3)
    ap.add_argument("--chroma", type=float, default=0.15)
    ap.add_argument("--json")
    args = ap.parse_args()
    proxy = fd.load_proxy(args.scene)
    views, rows = [], []
    for k, view in enumerate(proxy["scene"].views):
        g = fd.view_geometry(args.scene, proxy, view)
        gt_v, valid, cos = g["gt_v"], g["valid"], g["cos"]
        lay = bd.channels(os.path.join(args.out, "layers", view.name + ".exr"))
        est, label = lay["visibility.V"] < 0.5, lay["shadow_label.V"]
        img = np.asarray(view.image)
        img = np.where(np.isfinite(img), img, 0.0)
        lum = img @ np.array([0.2126, 0.7152, 0.0722])
        logc = np.log(np.maximum(img, 0) + 1e-4)
        logc -= logc.mean(-1, keepdims=True)
        green = (img[..., 1] > 1.15 * img[..., 0]) & (img[..., 1] > 1.15 * img[..., 2])
        facing = valid & (cos <= fd.GRAZING)
        zone = facing | (valid & (fd.distance_to(facing, 10) <= 9))
        shadow_ref, lit_ref = valid & (label == 0), valid & (label == 1) & ~facing
        h, w = est.shape
        r = args.radius
        for y, x in zip(*np.nonzero(valid & zone & (label == 0) & est)):
            y0, y1, x0, x1 = max(0, y - r), min(h, y + r + 1), max(0, x - r), min(w, x + r + 1)
            same = np.abs(logc[y0:y1, x0:x1] - logc[y, x]).sum(-1) < args.chroma
            same[y - y0, x - x0] = False
            ms, ml = shadow_ref[y0:y1, x0:x1] & same, lit_ref[y0:y1, x0:x1] & same
            if not (ms.any() and ml.any()):
                continue
            i_s, i_l = np.median(lum[y0:y1, x0:x1][ms]), np.median(lum[y0:y1, x0:x1][ml])
            if not (i_l > i_s and i_l >= 1.05 * i_s):
                continue
            rows.append((k, y, x, (lum[y, x] - i_s) / (i_l - i_s), green[y, x], gt_v[y, x] >= 0.5))
        views.append(dict(valid=valid, est=est, gt=gt_v < 0.5))
    k, y, x = (np.array([r[i] for r in rows], int) for i in range(3))
    q, green, gt_lit = (np.array([r[i] for r in rows]) for i in (3, 4, 5))
    green, gt_lit = green.astype(bool), gt_lit.astype(bool)

    def mean_f1(flip=None):
        out = []
        for j, d in enumerate(views):
            s = d["est"].copy()
            if flip is not None:
                sel = flip & (k == j)
                s[y[sel], x[sel]] = False
            m, g = d["valid"], d["gt"]
            out.append(f1(np.sum(s & g & m), np.sum(s & ~g & m), np.sum(~s & g & m)))
        return float(np.mean(out))

    report = {"f1": mean_f1(), "population_with_references": len(rows), "histograms": {}, "flips": {}}
    print(f"F1 now {report['f1']:.4f}; labelled-shadow px in FA/TERM with both references: {len(rows)}")
    print("q = (I_p - I_s) / (I_l - I_s) bins: <0 | 0-.1 | .1-.25 | .25-.5 | .5-.75 | >=.75")
    for name, sel in (("not green", ~green), ("green", green)):
        lit = np.histogram(q[sel & gt_lit], BINS)[0]
        shadow = np.histogram(q[sel & ~gt_lit], BINS)[0]
        print(f"  {name:9s} GT lit    " + " ".join(f"{c:6d}" for c in lit))
        print(f"  {name:9s} GT shadow " + " ".join(f"{c:6d}" for c in shadow))
        report["histograms"][name] = {"gt_lit": lit.tolist(), "gt_shadow": shadow.tolist()}
    for t in (0.5, 0.25):
        for name, sel in (("all", np.ones_like(green)), ("not green", ~green)):
            flip = sel & (q >= t)
            f = mean_f1(flip)
            print(f"  to lit at q >= {t} ({name}): {int(flip.sum())} px, {int((flip & gt_lit).sum())} GT lit, F1 {f:.4f}")
            report["flips"][f"{t} {name}"] = {"px": int(flip.sum()), "gt_lit": int((flip & gt_lit).sum()), "f1": f}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
