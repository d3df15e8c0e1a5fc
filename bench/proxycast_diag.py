#!/usr/bin/python3
"""False shadow on sun-facing surfaces, split by what the proxy's ray-cast visibility says there (#5).

    /usr/bin/python3 bench/proxycast_diag.py SCENE OUT [--eval-json E.json] [--labels DIR] [--json REPORT]
        [--rule [--population cast|lit] [--radius R ...] [--normal-min C ...] [--v-max V] [--cosine-margin]]

Pixels: eval's valid ones (proxy-covered, non-sky, unclipped), shadow = v < 0.5, F1 = the mean of the
per-view F1s (checked against eval's with --eval-json). Proxy classes (interpolated vertex normal, as
bench/facing_diag.py; the proxy's ray-cast visibility v~ is OUT/baselines/proxy_only/<view>.exr's
visibility.V, i.e. the pipeline's PixelLighting::visibility):
  FA    facing away, n.w <= kGrazingSunCosine = 1e-3
  cast  sun-facing and v~ < 0.5: the proxy casts a shadow there ("proxy-cast", the population of
        the question "does the fattened proxy cast false shadow on lit surfaces")
  lit   sun-facing and v~ >= 0.5
Printed: per view the proxy-cast px, how many are GT-lit, how many of OUT's false-shadow px (FP) they
hold; FP per class and GT-boundary ring (bench/f1_map.py's: thin, r0 = touching the other GT class,
...); FP of the proxy-cast px by f1_map's zone x ring cell; oracles (GT v put on a set; or only the
GT-lit px OUT calls shadow flipped to lit: what a "this one is lit" decision can win).

--labels DIR: `<view>_segment.exr` (segment labels), `<view>_pixelcut.exr` (pixel-cut labels, before
the label vote) and optionally `<view>_segid.exr` (SLIC ids) from a build with a temporary dump (see
docs/labelling.md, "Session 7"): what each step calls the GT-lit px of each class, and the segment prior
of the FP in the lit class. OUT's shadow_label.V (after the vote) and visibility.V (final v) are read
in any case.

--rule: emulates, on OUT's v, "a px called shadow whose photo matches the lit px of the same proxy
surface nearby is lit": candidates = the population's px called shadow; references = valid px within
--radius (Chebyshev) that are sun-facing, proxy-lit (v~ >= 0.5), called lit, with proxy normal
n_q.n_p >= --normal-min; with >= --min-refs of them, R_ref = per-channel median of OUT's reflectance
over them and v_hat = sum_c (I_c / R_ref,c - S_env,c) S_sun,c / sum_c S_sun,c^2 (the visibility the
photo implies under p's own shadings); flipped to lit where 0.5 + margin <= v_hat <= --v-max.
--cosine-margin also demands v_hat - delta >= 0.5, delta = max |cos_q - cos_p| / cos_p over the
references (thin_shadows' margin). Prints flips, their GT-lit share (a flip pays above ~54 %) and F1.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import f1_map  # noqa: E402
import facing_diag as fd  # noqa: E402

GRAZING = fd.GRAZING
CLASSES = ("FA", "cast", "lit")
VHAT_EDGES = [-np.inf, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, np.inf]


def rings(gt, sky):
    """f1_map's GT-boundary class per pixel: 0 thin, 1 r0, 2 r1, 3 r23, 4 far."""
    ring_d = bd.boundary_distance_masked(gt, ~sky, max_d=6)
    thin = f1_map.thin_of(gt, ~sky) | f1_map.thin_of(~gt, ~sky)
    ring = np.full(gt.shape, 4, np.int8)
    ring[(ring_d == 2) | (ring_d == 3)] = 3
    ring[ring_d == 1] = 2
    ring[ring_d == 0] = 1
    ring[thin] = 0
    return ring


def load_views(scene_dir, out_dir, labels_dir=None):
    proxy = fd.load_proxy(scene_dir)
    views = []
    for view in proxy["scene"].views:
        g = fd.view_geometry(scene_dir, proxy, view)
        lay = bd.channels(os.path.join(out_dir, "layers", view.name + ".exr"))
        base = bd.channels(os.path.join(out_dir, "baselines", "proxy_only", view.name + ".exr"))
        valid, cos, ptv = g["valid"], g["cos"], base["visibility.V"]
        zone, _, _ = fd.proxy_zones(valid, cos)
        cls = np.full(valid.shape, -1, np.int8)
        cls[valid & (cos <= GRAZING)] = 0
        cls[valid & (cos > GRAZING) & (ptv < 0.5)] = 1
        cls[valid & (cos > GRAZING) & (ptv >= 0.5)] = 2
        rgb = np.asarray(view.image, np.float64)
        d = dict(name=view.name, valid=valid, est=lay["visibility.V"] < 0.5, gt=g["gt_v"] < 0.5, zone=zone,
                 ring=rings(g["gt_v"] < 0.5, g["sky"]), cls=cls, cos=cos, normal=g["normal"], ptv=ptv,
                 label=lay["shadow_label.V"], rgb=np.where(np.isfinite(rgb), rgb, np.nan),
                 refl=np.stack([lay[f"reflectance.{c}"] for c in "RGB"], -1),
                 env=sum(np.stack([lay[f"{n}.{c}"] for c in "RGB"], -1) for n in ("sky_shading", "indirect_shading")))
        if labels_dir:
            for step in ("segment", "pixelcut", "segid"):
                path = os.path.join(labels_dir, f"{view.name}_{step}.exr")
                if os.path.exists(path) or step != "segid":
                    d[step] = next(iter(bd.channels(path).values()))
        views.append(d)
    return views


def view_f1(d, shadow):
    m, g = d["valid"], d["gt"]
    return fd.f1_of(np.sum(shadow & g & m), np.sum(shadow & ~g & m), np.sum(~shadow & g & m))


def mean_f1_gt_on(views, fix):
    """eval's mean F1 with GT put on the pixels fix(d) selects."""
    per = [view_f1(d, np.where(fix(d), d["gt"], d["est"])) for d in views]
    return float(np.mean(per)), per


def mean_f1_lit_on(views, flips):
    """eval's mean F1 with the pixels of flips (one mask per view) set lit."""
    per = [view_f1(d, d["est"] & ~m) for d, m in zip(views, flips)]
    return float(np.mean(per)), per


def rule_fit(d, sun_color, population, radius, normal_min, min_refs, cosine_margin=False):
    """Candidates (population px called shadow) as (ys, xs) and their v_hat (nan without references)."""
    h, w = d["est"].shape
    cand = (d["cls"] == (1 if population == "cast" else 2)) & d["est"]
    ref_ok = (d["cls"] == 2) & ~d["est"] & np.isfinite(d["rgb"]).all(-1)
    ys, xs = np.nonzero(cand)
    refl, cosq = [], []
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            y, x = ys + dy, xs + dx
            inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)
            yc, xc = np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)
            ok = inside & ref_ok[yc, xc] & ((d["normal"][yc, xc] * d["normal"][ys, xs]).sum(-1) >= normal_min)
            refl.append(np.where(ok[:, None], d["refl"][yc, xc], np.nan))
            cosq.append(np.where(ok, d["cos"][yc, xc], np.nan))
    st, cq = np.stack(refl, 0), np.stack(cosq, 0)
    has = np.isfinite(st[..., 0]).sum(0) >= min_refs
    r_ref = np.full((len(ys), 3), np.nan)
    r_ref[has] = np.nanmedian(st[:, has], axis=0)
    sun = sun_color[None, :] * d["cos"][ys, xs][:, None]
    implied = d["rgb"][ys, xs] / np.maximum(r_ref, 1e-4) - d["env"][ys, xs]
    v_hat = (implied * sun).sum(-1) / np.maximum((sun * sun).sum(-1), 1e-12)
    v_hat[~has] = np.nan
    if cosine_margin:
        cp = d["cos"][ys, xs]
        delta = np.full(len(ys), np.inf)
        delta[has] = np.nanmax(np.abs(cq[:, has] - cp[has, None].T), axis=0) / np.maximum(cp[has], 1e-6)
        v_hat = np.where(v_hat - delta >= 0.5, v_hat, np.minimum(v_hat, 0.49))
    return ys, xs, v_hat


def emulate(views, sun_color, args, f0, report):
    print(f"\nrule emulated on OUT's v (population {args.population}): flip to lit where "
          f"0.5 + margin <= v_hat <= {args.v_max}{', with the cosine margin' if args.cosine_margin else ''}")
    report["rule"] = []
    for radius in args.radius:
        for nmin in args.normal_min:
            fits = [rule_fit(d, sun_color, args.population, radius, nmin, args.min_refs, args.cosine_margin)
                    for d in views]
            with_ref = sum(int(np.isfinite(f[2]).sum()) for f in fits)
            for margin in args.margin:
                flips = []
                for d, (ys, xs, v_hat) in zip(views, fits):
                    m = np.zeros_like(d["est"])
                    sel = np.isfinite(v_hat) & (v_hat >= 0.5 + margin) & (v_hat <= args.v_max)
                    m[ys[sel], xs[sel]] = True
                    flips.append(m & d["valid"])
                n = sum(int(m.sum()) for m in flips)
                right = sum(int((m & ~d["gt"]).sum()) for m, d in zip(flips, views))
                f, per = mean_f1_lit_on(views, flips)
                report["rule"].append(dict(radius=radius, normal_min=nmin, margin=margin, with_refs=with_ref,
                                           flips=n, gt_lit=right, f1=f, gain=f - f0))
                print(f"  r {radius:2d} n.n >= {nmin:.2f} margin {margin:.2f}: with refs {with_ref:6d}, flips {n:5d}, "
                      f"GT lit {right:5d} ({100 * right / max(n, 1):.0f} %), F1 {f:.6f} ({f - f0:+.6f}); "
                      "views 6-10 " + " ".join(f"{x:.3f}" for x in per[6:11]))
            # where the candidates' v_hat falls, GT lit vs GT shadow, per zone
            for zname, zi in (("TERM", 1), ("SUN", 2)):
                a = np.zeros((2, len(VHAT_EDGES) - 1), np.int64)
                for d, (ys, xs, v) in zip(views, fits):
                    ok = np.isfinite(v) & (d["zone"][ys, xs] == zi) & d["valid"][ys, xs]
                    lit = ~d["gt"][ys, xs]
                    a[0] += np.histogram(v[ok & lit], VHAT_EDGES)[0]
                    a[1] += np.histogram(v[ok & ~lit], VHAT_EDGES)[0]
                print(f"    {zname:4s} v_hat bins at {VHAT_EDGES[1:-1]}: GT lit {a[0].tolist()}  GT shadow {a[1].tolist()}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--eval-json")
    ap.add_argument("--labels")
    ap.add_argument("--json")
    ap.add_argument("--rule", action="store_true")
    ap.add_argument("--population", choices=("cast", "lit"), default="cast")
    ap.add_argument("--radius", type=int, nargs="+", default=[3])
    ap.add_argument("--normal-min", type=float, nargs="+", default=[0.9])
    ap.add_argument("--min-refs", type=int, default=3)
    ap.add_argument("--margin", type=float, nargs="+", default=[0.0])
    ap.add_argument("--v-max", type=float, default=np.inf)
    ap.add_argument("--cosine-margin", action="store_true")
    args = ap.parse_args()
    if min(args.radius) < 1 or args.min_refs < 1:
        sys.exit("proxycast_diag: --radius and --min-refs must be >= 1")
    with open(os.path.join(args.out, "lighting.json")) as fh:
        sun_color = np.asarray(json.load(fh)["sun"]["color"], np.float64)
    views = load_views(args.scene, args.out, args.labels)

    per0 = [view_f1(d, d["est"]) for d in views]
    f0 = float(np.mean(per0))
    report = {"f1_now": f0, "per_view_f1": per0, "views": []}
    print(f"F1 now {f0:.6f}")
    if args.eval_json:
        fd.check_against_eval(args.eval_json, f0)

    print("\nper view: valid px | proxy-cast px, GT lit among them, OUR FP among them | OUR FP in the lit class | view FP")
    for d in views:
        m, fp, c = d["valid"], d["est"] & ~d["gt"] & d["valid"], d["cls"]
        row = dict(name=d["name"], valid=int(m.sum()), cast=int((c == 1).sum()), cast_gt_lit=int(((c == 1) & ~d["gt"]).sum()),
                   cast_fp=int((fp & (c == 1)).sum()), lit_fp=int((fp & (c == 2)).sum()), fp=int(fp.sum()))
        report["views"].append(row)
        print(f"{row['name']:9s} {row['valid']:6d} | {row['cast']:6d} {row['cast_gt_lit']:5d} {row['cast_fp']:5d} | "
              f"{row['lit_fp']:5d} | {row['fp']:5d}")
    t = {k: sum(r[k] for r in report["views"]) for k in ("cast", "cast_gt_lit", "cast_fp", "lit_fp", "fp")}
    print(f"{'total':9s} {'':6s} | {t['cast']:6d} {t['cast_gt_lit']:5d} {t['cast_fp']:5d} | {t['lit_fp']:5d} | {t['fp']:5d}")

    print("\nOUR FP per proxy class: thin or r0 (within 1 px of a GT boundary) / ring >= 1; all views | views 6-10")
    report["fp_by_class"] = {}
    for ci, name in enumerate(CLASSES):
        a = np.zeros(4, np.int64)
        for k, d in enumerate(views):
            fp = d["est"] & ~d["gt"] & d["valid"] & (d["cls"] == ci)
            near, far = int((fp & (d["ring"] <= 1)).sum()), int((fp & (d["ring"] >= 2)).sum())
            a += [near, far] + ([near, far] if 6 <= k <= 10 else [0, 0])
        report["fp_by_class"][name] = a.tolist()
        print(f"  {name:5s} {a[0]:5d} / {a[1]:5d}   | {a[2]:5d} / {a[3]:5d}")

    print("\nOUR FP of the proxy-cast px by f1_map cell (zone x GT ring): inside / cell total")
    report["cast_fp_cells"] = {}
    for zi, z in enumerate(f1_map.ZONES):
        cells = []
        for ri, r in enumerate(f1_map.RINGS):
            a = np.zeros(2, np.int64)
            for d in views:
                fp = d["est"] & ~d["gt"] & d["valid"] & (d["zone"] == zi) & (d["ring"] == ri)
                a += [np.sum(fp & (d["cls"] == 1)), np.sum(fp)]
            report["cast_fp_cells"][f"{z}/{r}"] = a.tolist()
            cells.append(f"{r}:{a[0]:5d}/{a[1]:5d}")
        print(f"  {z:5s} " + "  ".join(cells))

    def fp_of(ci, extra=lambda d: True):
        return lambda d: (d["cls"] == ci) & d["est"] & ~d["gt"] & d["valid"] & extra(d)
    oracles = [
        ("GT v on the proxy-cast px", lambda d: d["cls"] == 1),
        ("proxy-cast: GT-lit px called shadow flipped", fp_of(1)),
        ("  ... TERM zone only", fp_of(1, lambda d: d["zone"] == 1)),
        ("  ... SUN zone only", fp_of(1, lambda d: d["zone"] == 2)),
        ("  ... GT ring >= 1 only (not within 1 px of a boundary)", fp_of(1, lambda d: d["ring"] >= 2)),
        ("GT v on the lit-class px", lambda d: d["cls"] == 2),
        ("lit class: GT-lit px called shadow flipped", fp_of(2)),
        ("  ... GT ring >= 1 only", fp_of(2, lambda d: d["ring"] >= 2)),
    ]
    print("\noracles (eval's mean F1):")
    report["oracles"] = {}
    for name, fix in oracles:
        f, per = mean_f1_gt_on(views, fix)
        report["oracles"][name.strip(" .")] = {"f1": f, "gain": f - f0}
        print(f"  {name:58s} {f:.6f} ({f - f0:+.6f}); views 6-10 " + " ".join(f"{x:.3f}" for x in per[6:11]))

    steps = (["segment", "pixelcut"] if args.labels else []) + ["label", "final"]
    print("\nwhat each step calls the GT-lit px of a class: shadow / light / unlabelled  (segment, pixel cut: before "
          "the label vote; label: OUT's shadow_label; final: OUT's v)")
    report["steps"] = {}
    for ci in (1, 2):
        for step in steps:
            a = np.zeros(3, np.int64)
            for d in views:
                p = (d["cls"] == ci) & ~d["gt"]
                if step == "final":
                    sh, li, un = d["est"], ~d["est"], np.zeros_like(p)
                else:
                    lab = d[step]
                    sh, li, un = lab < 0.25, lab > 0.75, (lab >= 0.25) & (lab <= 0.75)
                a += [np.sum(p & sh), np.sum(p & li), np.sum(p & un)]
            report["steps"][f"{CLASSES[ci]}/{step}"] = a.tolist()
            print(f"  {CLASSES[ci]:5s} {step:9s} {a[0]:6d} / {a[1]:6d} / {a[2]:5d}")
    if args.labels and all("segid" in d for d in views):
        edges = [0, 0.2, 0.4, 0.5, 0.6, 1.01]
        prior_h, gt_h, n = np.zeros(5, np.int64), np.zeros(5, np.int64), 0
        for d in views[6:11]:
            sid = d["segid"].astype(int)
            ok = sid >= 0
            cnt = np.bincount(sid[ok], minlength=sid.max() + 1)
            # the segment prior of shadow_labels.cc: facing away 0.8, proxy cast shadow 1, else 0
            ps = np.where(d["cos"] <= 0, 0.8, np.where(d["ptv"] < 0.5, 1.0, 0.0))
            prior = np.bincount(sid[ok], weights=ps[ok], minlength=len(cnt)) / np.maximum(cnt, 1)
            gts = np.bincount(sid[ok], weights=d["gt"][ok].astype(float), minlength=len(cnt)) / np.maximum(cnt, 1)
            fp = d["est"] & ~d["gt"] & d["valid"] & (d["cls"] == 2) & (d["segment"] < 0.25) & ok
            prior_h += np.histogram(prior[sid[fp]], edges)[0]
            gt_h += np.histogram(gts[sid[fp]], edges)[0]
            n += int(fp.sum())
        report["lit_fp_segments"] = {"px": n, "prior_hist": prior_h.tolist(), "gt_shadow_hist": gt_h.tolist()}
        print(f"\nviews 6-10, FP of the lit class that the segment labels call shadow: {n} px; their segment's proxy "
              f"prior in {edges[1:-1]} bins {prior_h.tolist()}, its GT-shadow fraction {gt_h.tolist()}")
    if args.rule:
        emulate(views, sun_color, args, f0, report)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
