#!/usr/bin/python3
"""Can other views' visibility, reprojected at pixel density through the proxy, fix a view's shadow labels? (#5)

    /usr/bin/python3 bench/mview_oracle.py SCENE OUT [--json REPORT]

For every valid pixel p of view A (eval's valid: proxy-covered, non-sky, unclipped): its proxy
point X (the hit triangle's vertices weighted by the barycentrics of render_view_maps), projected
into every other view B. B votes if X projects inside B, is not occluded from B's centre by the
proxy (ray from the centre to X, stopping 0.5 % short of X) and the four pixels around the
projection are valid in B; its vote is B's visibility sampled bilinearly there. Three sources:
  GT     B's GT visibility (an oracle: what the views would say if their labels were right)
  OUR    B's visibility in OUT's layers (what a pipeline has)
  LABEL  B's shadow_label in OUT's layers (stage 5's labels, what decompose's vote uses)
Photo-consistency (optional per rule): B counts only where max over RGB |ln I_A(p) - ln I_B| <= t
(a diffuse point has one radiance in every view; where the proxy puts X off the true surface,
B sees another point and usually another radiance).
p takes the vote's verdict (mean < 0.5 = shadow) where the vote is confident: at least `n` voters
and |weighted mean - 0.5| > `margin`. Confidence weights for OUR votes (products):
  conf   |v_B - 0.5| * 2 (B's own certainty)
  bd     B's sample lies >= k px (Chebyshev) from B's own v < 0.5 boundary (else weight 0)
  angle  cosine between X's proxy normal and the direction to B's centre (grazing views blur)
  own    (labels only) the view's own label joins the voters with weight 1 (decompose's rule)
F1 is eval's (mean over views of per-view F1, v < 0.5 vs GT v < 0.5). Each rule is applied
everywhere, or only in one zone (FA: proxy normal faces away, n.w <= 1e-3; TERM: sun-facing
<= 9 px from a FA pixel; SUN: the rest, as bench/f1_map.py), and scored on all views and on
views 6-10 (the mean of their F1s). The vote replaces OUT's final v (decompose's vote replaces
the stage-5 labels before stage 6 instead, and tests visibility by the proxy's z-buffer: its F1
is lower, see docs/multiview_vote.md).
"""
import argparse
import itertools
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402

_native = bd._native
ZONES = ("FA", "TERM", "SUN")
HARD_VIEWS = {f"view_{k:03d}" for k in range(6, 11)}


f1 = fd.f1_of  # eval's shadow F1


def prf(tp, fp, fn):
    if tp + fp + fn == 0:
        return 1.0, 1.0, 1.0
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return p, r, f1(tp, fp, fn)


def load_views(scene_dir, out_dir):
    proxy = fd.load_proxy(scene_dir)
    scene, V, tracer = proxy["scene"], proxy["V"], proxy["tracer"]
    views = []
    for view in scene.views:
        g = fd.view_geometry(scene_dir, proxy, view)
        gt_v, valid, normal, cos = g["gt_v"], g["valid"], g["normal"], g["cos"]
        X = (g["maps"]["barycentric"][..., :, None] * V[g["vid"]]).sum(-2)
        zone, _, _ = fd.proxy_zones(valid, cos)
        our_v = bd.channels(os.path.join(out_dir, "layers", view.name + ".exr"))["visibility.V"]
        our_v = np.where(np.isfinite(our_v), our_v, 0.5)
        label = bd.channels(os.path.join(out_dir, "layers", view.name + ".exr"))["shadow_label.V"]
        label = np.where(np.isfinite(label), label, 0.5).astype(np.float64)
        # distance of each pixel to our own v < 0.5 boundary (0 = touching it), capped at 6
        our_d = bd.boundary_distance_masked(our_v < 0.5, valid, max_d=6)
        img = np.asarray(view.image, np.float64)
        log_img = np.log(np.where(np.isfinite(img), np.maximum(img, 0.0), 0.0) + 1e-3)
        views.append(dict(name=view.name, cam=view.camera, valid=valid, X=X, normal=normal, cos=cos, log_img=log_img,
                          zone=zone, gt_v=gt_v.astype(np.float64), our_v=our_v.astype(np.float64),
                          our_d=our_d, label=label, center=np.asarray(view.camera.center, np.float64)))
    scale = float(np.linalg.norm(V.max(0) - V.min(0)))
    return views, tracer, scale


def bilinear(maps, ok, uv):
    """Sample each (H,W) array of maps at COLMAP pixel coordinates uv (centre of pixel x at x + 0.5);
    ok[i] is False unless all four neighbours are inside and valid."""
    h, w = ok.shape
    x, y = uv[:, 0] - 0.5, uv[:, 1] - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 < w) & (y0 + 1 < h)
    x0c, y0c = np.clip(x0, 0, w - 2), np.clip(y0, 0, h - 2)
    fx, fy = x - x0c, y - y0c
    good = inside & ok[y0c, x0c] & ok[y0c, x0c + 1] & ok[y0c + 1, x0c] & ok[y0c + 1, x0c + 1]
    out = []
    for m in maps:
        a = m[y0c, x0c] * (1 - fx) * (1 - fy) + m[y0c, x0c + 1] * fx * (1 - fy) + \
            m[y0c + 1, x0c] * (1 - fx) * fy + m[y0c + 1, x0c + 1] * fx * fy
        out.append(a)
    nearest = (np.clip(np.rint(y).astype(np.int64), 0, h - 1), np.clip(np.rint(x).astype(np.int64), 0, w - 1))
    return good, out, nearest


def gather_votes(views, tracer, scale):
    """Per view A: arrays over its valid pixels of, per other view B, (ok, gt_v_B, our_v_B, our_d_B, cos_view)."""
    for a in views:
        idx = np.nonzero(a["valid"])
        X = a["X"][idx]
        n = a["normal"][idx]
        votes = []
        for b in views:
            if b is a:
                continue
            uv, front = b["cam"].project(X)
            d = X - b["center"]
            dist = np.linalg.norm(d, axis=1)
            dirs = d / np.maximum(dist, 1e-12)[:, None]
            # the ray from B's centre towards X, stopping 0.5 % short of X (X's own surface not counted):
            # the direction carries the length, so t in [0, 1] spans it
            t_far = dist * 0.995
            occ = tracer.occluded(np.repeat(b["center"][None], len(X), 0).astype(np.float32),
                                  (dirs * t_far[:, None]).astype(np.float32), 0.0, 1.0)
            good, (gv, ov, lv, *lb), (ny, nx) = bilinear([b["gt_v"], b["our_v"], b["label"]] + [b["log_img"][..., c] for c in range(3)],
                                                      b["valid"], np.asarray(uv))
            # photo-consistency: a diffuse point seen by both views has the same radiance in both
            photo = np.max(np.abs(np.stack(lb, 1) - a["log_img"][idx]), axis=1)
            good &= np.asarray(front) & ~np.asarray(occ)
            view_cos = -(n * dirs).sum(1)  # X's normal against the direction from X to B
            votes.append(dict(ok=good, gt=gv, our=ov, label=lv, photo=photo, bd=b["our_d"][ny, nx], vcos=view_cos, name=b["name"]))
        a["idx"] = idx
        a["votes"] = votes


def apply_rule(views, source, n_min, margin, zone=None, weight=None, bd_min=0, photo_max=None, self_weight=0.0):
    """Per view, est (v < 0.5) with the confident votes applied; returns per-view (tp, fp, fn)."""
    counts = []
    for a in views:
        est = a["our_v"] < 0.5
        gt = a["gt_v"] < 0.5
        m = a["valid"]
        num = np.zeros(len(a["idx"][0]))
        den = np.zeros_like(num)
        cnt = np.zeros_like(num)
        for vt in a["votes"]:
            val = vt[source]
            w = vt["ok"].astype(np.float64)
            if bd_min > 0:
                w *= vt["bd"] >= bd_min
            if photo_max is not None:
                w *= vt["photo"] <= photo_max
            if weight is not None:
                w *= weight(vt)
            w = np.where(np.isfinite(val), w, 0.0)
            num += w * np.where(np.isfinite(val), val, 0.0)
            den += w
            cnt += w > 0
        if self_weight > 0:  # the view's own label (or v) as one more voter
            own = a["label" if source == "label" else "our_v"][a["idx"]]
            num = num + self_weight * own * (cnt > 0)
            den = den + self_weight * (cnt > 0)
        mean = np.where(den > 0, num / np.maximum(den, 1e-12), 0.5)
        conf = (cnt >= n_min) & (np.abs(mean - 0.5) > margin)
        if zone is not None:
            conf &= a["zone"][a["idx"]] == ZONES.index(zone)
        new = est.copy()
        sel = tuple(i[conf] for i in a["idx"])
        new[sel] = mean[conf] < 0.5
        counts.append((np.sum(new & gt & m), np.sum(new & ~gt & m), np.sum(~new & gt & m),
                       int(conf.sum()), int(np.sum(new[sel] != est[sel]))))
    return counts


def summarise(views, counts):
    per = np.array([prf(*c[:3]) for c in counts])
    hard = [k for k, a in enumerate(views) if a["name"] in HARD_VIEWS]
    return dict(f1=float(per[:, 2].mean()), p=float(per[:, 0].mean()), r=float(per[:, 1].mean()),
                f1_hard=float(per[hard, 2].mean()) if hard else float("nan"),
                fp=int(sum(c[1] for c in counts)), fn=int(sum(c[2] for c in counts)),
                voted=int(sum(c[3] for c in counts)), changed=int(sum(c[4] for c in counts)),
                per_view=[round(float(x), 4) for x in per[:, 2]])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--json")
    args = ap.parse_args()
    views, tracer, scale = load_views(args.scene, args.out)
    gather_votes(views, tracer, scale)
    report = {}
    base = summarise(views, apply_rule(views, "our", 10 ** 9, 1.0))
    report["base"] = base
    print(f"now: F1 {base['f1']:.4f} (P {base['p']:.4f} R {base['r']:.4f}) views 6-10 {base['f1_hard']:.4f} "
          f"FP {base['fp']} FN {base['fn']}")
    print("per view now: " + " ".join(f"{x:.3f}" for x in base["per_view"]))
    nvotes = [np.sum([vt["ok"] for vt in a["votes"]], 0) for a in views]
    allv = np.concatenate(nvotes)
    print(f"voters per valid px: mean {allv.mean():.2f}, 0: {np.mean(allv == 0):.3f}, >=2: {np.mean(allv >= 2):.3f}")

    def row(label, r):
        print(f"{label:58s} F1 {r['f1']:.4f} P {r['p']:.4f} R {r['r']:.4f} | 6-10 {r['f1_hard']:.4f} | "
              f"FP {r['fp']:5d} FN {r['fn']:5d} voted {r['voted']:6d} changed {r['changed']:5d}")
        report[label] = r

    conf_w = lambda vt: np.abs(np.nan_to_num(vt["our"], nan=0.5) - 0.5) * 2  # noqa: E731
    angle_w = lambda vt: np.clip(vt["vcos"], 0, 1)  # noqa: E731
    for source in ("gt", "our"):
        print(f"\n--- votes from {source.upper()} v of the other views")
        for n_min, margin in itertools.product((1, 2, 3), (0.2, 0.3, 0.4)):
            row(f"{source} n>={n_min} margin {margin}", summarise(views, apply_rule(views, source, n_min, margin)))
        for z in ZONES:
            row(f"{source} n>=2 margin 0.3 zone {z}", summarise(views, apply_rule(views, source, 2, 0.3, zone=z)))
        for bd_min in (1, 2, 3):
            row(f"{source} n>=2 margin 0.3 voter >= {bd_min} px from its boundary",
                summarise(views, apply_rule(views, source, 2, 0.3, bd_min=bd_min)))
        row(f"{source} n>=2 margin 0.3 angle-weighted",
            summarise(views, apply_rule(views, source, 2, 0.3, weight=angle_w)))
        for pm in (0.05, 0.1, 0.2):
            row(f"{source} n>=1 margin 0.3 photo-consistent <= {pm}",
                summarise(views, apply_rule(views, source, 1, 0.3, photo_max=pm)))
            row(f"{source} n>=2 margin 0.3 photo-consistent <= {pm}",
                summarise(views, apply_rule(views, source, 2, 0.3, photo_max=pm)))
            for z in ZONES:
                row(f"{source} n>=1 margin 0.3 photo <= {pm} zone {z}",
                    summarise(views, apply_rule(views, source, 1, 0.3, zone=z, photo_max=pm)))
        if source == "our":
            row("our n>=2 margin 0.3 conf-weighted", summarise(views, apply_rule(views, source, 2, 0.3, weight=conf_w)))
            row("our n>=2 margin 0.3 conf*angle, voter >= 2 px",
                summarise(views, apply_rule(views, source, 2, 0.3, bd_min=2, weight=lambda vt: conf_w(vt) * angle_w(vt))))
            for z in ZONES:
                row(f"our n>=2 margin 0.3 voter >= 2 px zone {z}",
                    summarise(views, apply_rule(views, source, 2, 0.3, zone=z, bd_min=2)))
    print("\n--- votes from OUR stage-5 labels (what decompose's vote uses), photo-consistent (<= 0.2)")
    for sw, n_min, margin in ((0.0, 1, 0.3), (1.0, 1, 0.1)):
        row(f"label n>={n_min} margin {margin}" + (" own label votes" if sw else " leave-one-out"),
            summarise(views, apply_rule(views, "label", n_min, margin, photo_max=0.2, self_weight=sw)))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
