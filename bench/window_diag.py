#!/usr/bin/python3
"""How much shadow F1 the window recesses hold, and what our labels do there (#5, session 7).

    /usr/bin/python3 bench/window_diag.py SCENE OUT [--eval-json E.json] [--json REPORT]

The courtyard's windows are real recesses (samples/generate/scene_builder.py): a dark back face
(albedo 0.05 / 0.06 / 0.07, no other material has it) inside wall-coloured reveals 20-30 cm deep.
The window regions are found from the GT: the back face's pixels (GT reflectance within 0.01 of
that albedo), each connected component's bounding box filled, then dilated by 0 / 2 / 4 px to take
in the reveals. Per view and region: valid px, GT shadow px, our false shadow (FP) and false light
(FN), split by the back face / the rest (reveals and wall); and the oracle, GT v put on the region,
scored as `sunshift eval` scores shadow F1 (mean over views; checked against --eval-json).
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402
import f1_map as fm  # noqa: E402

_native = bd._native
WINDOW_ALBEDO = np.array([0.05, 0.06, 0.07])
DILATIONS = (0, 2, 4)


def components(mask):
    """4-connected components: a list of (ys, xs) index arrays."""
    lab = np.zeros(mask.shape, np.int32)
    out = []
    for y, x in zip(*np.nonzero(mask)):
        if lab[y, x]:
            continue
        lab[y, x] = len(out) + 1
        stack, ys, xs = [(y, x)], [], []
        while stack:
            cy, cx = stack.pop()
            ys.append(cy)
            xs.append(cx)
            for ny, nx in ((cy + 1, cx), (cy - 1, cx), (cy, cx + 1), (cy, cx - 1)):
                if 0 <= ny < mask.shape[0] and 0 <= nx < mask.shape[1] and mask[ny, nx] and not lab[ny, nx]:
                    lab[ny, nx] = lab[y, x]
                    stack.append((ny, nx))
        out.append((np.array(ys), np.array(xs)))
    return out


def window_regions(gt_reflectance):
    """(back face mask, {dilation: region mask}) from the GT reflectance."""
    back = np.abs(gt_reflectance[..., :3] - WINDOW_ALBEDO).max(-1) < 0.01
    boxes = np.zeros_like(back)
    for ys, xs in components(back):
        if len(ys) >= 2:
            boxes[ys.min():ys.max() + 1, xs.min():xs.max() + 1] = True
    regions, cur = {}, boxes.copy()
    for k in range(max(DILATIONS) + 1):
        if k in DILATIONS:
            regions[k] = cur.copy()
        cur = fm.dilate3(cur)
    return back, regions


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--eval-json")
    ap.add_argument("--json")
    args = ap.parse_args()
    proxy = fd.load_proxy(args.scene)
    views = []
    for view in proxy["scene"].views:
        g = fd.view_geometry(args.scene, proxy, view)
        lay = bd.channels(os.path.join(args.out, "layers", view.name + ".exr"))
        refl = _native.read_channels(os.path.join(g["gt_dir"], "reflectance.exr"))[0]
        back, regions = window_regions(refl)
        views.append(dict(name=view.name, valid=g["valid"], est=lay["visibility.V"] < 0.5, gt=g["gt_v"] < 0.5,
                          gt_v=g["gt_v"], vis=lay["visibility.V"], label=lay["shadow_label.V"], back=back,
                          regions=regions, cos=g["cos"]))

    def score(fix=None):
        per = []
        for d in views:
            s = d["est"] if fix is None else np.where(fix(d), d["gt"], d["est"])
            m, g = d["valid"], d["gt"]
            per.append(fm.prf(np.sum(s & g & m), np.sum(s & ~g & m), np.sum(~s & g & m)))
        per = np.array(per)
        return per.mean(0), per[:, 2]

    (p0, r0, f0), per0 = score()
    report = {"f1": f0, "precision": p0, "recall": r0, "regions": {}}
    print(f"F1 (eval's) {f0:.6f}  precision {p0:.6f} recall {r0:.6f}")
    if args.eval_json:
        fd.check_against_eval(args.eval_json, f0)
    for k in DILATIONS:
        (p, r, f), per = score(lambda d: d["regions"][k])
        tot = np.zeros(7, np.int64)
        print(f"\nregion = back-face boxes dilated {k} px: oracle F1 {f:.4f} ({f - f0:+.4f}; P {p:.4f} R {r:.4f})")
        print("view       valid  GTsh |  FP back  FN back | FP rest  FN rest | F1 now -> oracle")
        rows = []
        for i, d in enumerate(views):
            reg = d["regions"][k] & d["valid"]
            fp, fn = reg & d["est"] & ~d["gt"], reg & ~d["est"] & d["gt"]
            c = [int(np.sum(reg)), int(np.sum(reg & d["gt"])), int(np.sum(fp & d["back"])),
                 int(np.sum(fn & d["back"])), int(np.sum(fp & ~d["back"])), int(np.sum(fn & ~d["back"]))]
            tot += c + [0]
            rows.append(dict(view=d["name"], counts=c, f1=per0[i], oracle=per[i]))
            print(f"{d['name']:9s} {c[0]:6d} {c[1]:5d} | {c[2]:7d} {c[3]:8d} | {c[4]:7d} {c[5]:8d} | "
                  f"{per0[i]:.4f} -> {per[i]:.4f}")
        print(f"{'total':9s} {tot[0]:6d} {tot[1]:5d} | {tot[2]:7d} {tot[3]:8d} | {tot[4]:7d} {tot[5]:8d}")
        report["regions"][k] = dict(oracle_f1=f, rows=rows)
    # what the back face is: GT v vs our v and label on the back-face pixels
    print("\nback-face px (valid): GT shadow / GT lit; ours called shadow among each; labels (0 / 0.5 / 1)")
    for d in views:
        b = d["back"] & d["valid"]
        gs, gl = b & d["gt"], b & ~d["gt"]
        lab = d["label"][b]
        print(f"{d['name']:9s} GT sh {int(gs.sum()):5d} (ours sh {int(np.sum(gs & d['est'])):5d})  GT lit "
              f"{int(gl.sum()):5d} (ours sh {int(np.sum(gl & d['est'])):5d})  labels "
              f"{int(np.sum(lab < 0.25))}/{int(np.sum(np.abs(lab - 0.5) < 0.25))}/{int(np.sum(lab > 0.75))}"
              f"  cos>0 {int(np.sum(b & (d['cos'] > 1e-3)))}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


if __name__ == "__main__":
    main()
