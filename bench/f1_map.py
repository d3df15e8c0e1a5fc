#!/usr/bin/python3
"""Where the shadow-F1 error sits, and what oracles on combined pixel classes would reach (#5).

    /usr/bin/python3 bench/f1_map.py SCENE OUT [--eval-json E.json] [--json REPORT] [--overlay DIR]

Valid pixels, shadow and F1 exactly as `sunshift eval` (proxy-covered, non-sky, unclipped;
v < 0.5; F1 per view, averaged over the views; 1 when nothing to detect and nothing detected).
With --eval-json the per-view and mean F1 are checked against eval's to 1e-6.

Every wrong pixel (false shadow FP, false light FN) falls in one cell of a disjoint partition:
  geometry zone (interpolated proxy normal, as bench/facing_diag.py):
    FA    facing away, n.w <= 1e-3 (kGrazingSunCosine)
    TERM  sun-facing, <= 9 px (Chebyshev) from a facing-away pixel (the proxy's terminator)
    SUN   sun-facing, >= 10 px from it
  x GT-boundary class (GT v < 0.5, edges between non-sky 4-neighbours):
    thin  a GT shadow or GT lit structure narrower than 3 px (not covered by its 3x3 opening)
    r0    otherwise, ring 0: touching the other GT class (centre 0.5 px from the boundary: "within 1 px")
    r1    ring 1 ("within 2 px")
    r23   rings 2-3 ("within 4 px")
    far   ring >= 4
Oracles put GT v on a pixel set and rescore eval's F1 (mean over views) and the pooled F1.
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
ZONES = ("FA", "TERM", "SUN")
RINGS = ("thin", "r0", "r1", "r23", "far")


f1 = fd.f1_of  # eval's shadow F1


def prf(tp, fp, fn):
    if tp + fp + fn == 0:
        return 1.0, 1.0, 1.0
    p = tp / (tp + fp) if tp + fp else 0.0
    r = tp / (tp + fn) if tp + fn else 0.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


def erode3(m):
    """3x3 erosion, the image border replicated."""
    p = np.pad(m, 1, mode="edge")
    out = np.ones_like(m)
    h, w = m.shape
    for dy in range(3):
        for dx in range(3):
            out &= p[dy:dy + h, dx:dx + w]
    return out


def dilate3(m):
    p = np.pad(m, 1, mode="constant", constant_values=False)
    out = np.zeros_like(m)
    h, w = m.shape
    for dy in range(3):
        for dx in range(3):
            out |= p[dy:dy + h, dx:dx + w]
    return out


def thin_of(cls, domain):
    """Pixels of cls (within domain) not covered by the 3x3 opening of cls: structures < 3 px wide.
    Outside the domain (sky) counts as cls, so a region is not thinned by the skyline."""
    c = cls | ~domain
    return cls & domain & ~dilate3(erode3(c) & cls)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--eval-json")
    ap.add_argument("--json")
    ap.add_argument("--overlay")
    args = ap.parse_args()
    proxy = fd.load_proxy(args.scene)
    scene = proxy["scene"]
    views = []
    for view in scene.views:
        g = fd.view_geometry(args.scene, proxy, view)
        gt_dir, gt_v, sky, valid, cos = g["gt_dir"], g["gt_v"], g["sky"], g["valid"], g["cos"]
        lay = bd.channels(os.path.join(args.out, "layers", view.name + ".exr"))
        vis = lay["visibility.V"]
        est, gt = vis < 0.5, gt_v < 0.5
        zone, _, sunward = fd.proxy_zones(valid, cos)
        ring_d = bd.boundary_distance_masked(gt, ~sky, max_d=6)
        thin = thin_of(gt, ~sky) | thin_of(~gt, ~sky)
        ring = np.full(est.shape, 4, np.int8)
        ring[(ring_d == 2) | (ring_d == 3)] = 3
        ring[ring_d == 1] = 2
        ring[ring_d == 0] = 1
        ring[thin] = 0
        # our own boundary bands (actionable): sun-facing pixels beside our v < 0.5 boundary
        our_d = bd.boundary_distance_masked(est, sunward, max_d=6)
        img = np.asarray(view.image)
        gt_sun = _native.read_channels(os.path.join(gt_dir, "sun_shading.exr"))[0][..., :3].sum(-1)
        views.append(dict(name=view.name, valid=valid, est=est, gt=gt, gt_v=gt_v, vis=vis, zone=zone,
                          ring=ring, ring_d=ring_d, thin=thin, our_d=our_d, sunward=sunward, cos=cos,
                          label=lay["shadow_label.V"], gt_attached=gt_sun <= 0, img=np.where(np.isfinite(img), img, 0.0)))

    def score(fix=None):
        """eval's mean-over-views P, R, F1 and the pooled F1 with GT put on fix(view) pixels."""
        per, T = [], np.zeros(3, np.int64)
        for d in views:
            s = d["est"] if fix is None else np.where(fix(d), d["gt"], d["est"])
            m, g = d["valid"], d["gt"]
            c = np.array([np.sum(s & g & m), np.sum(s & ~g & m), np.sum(~s & g & m)])
            T += c
            per.append(prf(*c))
        per = np.array(per)
        return per.mean(0), f1(*T), per[:, 2]

    (p0, r0, f0), pooled0, per_f1 = score()
    report = {"mean_p": p0, "mean_r": r0, "mean_f1": f0, "pooled_f1": pooled0}
    print(f"F1 (eval's, mean over views) {f0:.6f}  precision {p0:.6f} recall {r0:.6f}; pooled F1 {pooled0:.6f}")
    if args.eval_json:
        with open(args.eval_json) as fh:
            ev = json.load(fh)
        ev_views = [v["shadow"]["f1"]["sunshift"] if isinstance(v["shadow"]["f1"], dict) else v["shadow"]["f1"]
                    for v in ev["views"]]
        ev_mean = ev["summary"]["shadow"]["f1"]
        ev_mean = ev_mean["sunshift"] if isinstance(ev_mean, dict) else ev_mean
        dmax = max(abs(a - b) for a, b in zip(ev_views, per_f1))
        print(f"check against eval: mean {ev_mean:.8f} vs {f0:.8f} (|d| {abs(ev_mean - f0):.2e}); "
              f"per-view max |d| {dmax:.2e} -> {'OK' if max(dmax, abs(ev_mean - f0)) <= 1e-6 else 'MISMATCH'}")
        report["eval_check"] = {"eval_mean": ev_mean, "ours": f0, "per_view_max_abs_diff": dmax}

    # (1) the partition
    cnt = {}
    for d in views:
        m = d["valid"]
        fp, fn = d["est"] & ~d["gt"] & m, ~d["est"] & d["gt"] & m
        for zi, z in enumerate(ZONES):
            for ri, r in enumerate(RINGS):
                cell = m & (d["zone"] == zi) & (d["ring"] == ri)
                c = cnt.setdefault((z, r), np.zeros(3, np.int64))
                c += [np.sum(fp & cell), np.sum(fn & cell), np.sum(cell)]
    tot_fp = sum(c[0] for c in cnt.values())
    tot_fn = sum(c[1] for c in cnt.values())
    print(f"\nwrong px pooled: {tot_fp} false shadow (FP), {tot_fn} false light (FN)")
    print("FP / FN / valid px per cell (zone x GT-boundary class)")
    print(f"{'':6s}" + "".join(f"{r:>22s}" for r in RINGS) + f"{'zone total':>22s}")
    for z in ZONES:
        row = [cnt[(z, r)] for r in RINGS]
        s = sum(row)
        print(f"{z:6s}" + "".join(f"{c[0]:>7d} /{c[1]:>5d} /{c[2]:>7d}" for c in row) +
              f"{s[0]:>7d} /{s[1]:>5d} /{s[2]:>7d}")
    col = [sum(cnt[(z, r)] for z in ZONES) for r in RINGS]
    print(f"{'total':6s}" + "".join(f"{c[0]:>7d} /{c[1]:>5d} /{c[2]:>7d}" for c in col))
    report["cells"] = {f"{z}/{r}": [int(x) for x in c] for (z, r), c in cnt.items()}

    # what the wrong px are: FN whose GT shadow is attached (GT S_sun = 0) vs cast; partial pixels
    print("\nper GT-boundary class: FN attached-in-GT / FN cast; wrong px with GT v in [.25,.75] / our v in [.25,.75]")
    for ri, r in enumerate(RINGS):
        a = np.zeros(5, np.int64)
        for d in views:
            m = d["valid"] & (d["ring"] == ri)
            w = m & (d["est"] != d["gt"])
            fn = w & ~d["est"]
            a += [np.sum(fn & d["gt_attached"]), np.sum(fn & ~d["gt_attached"]), np.sum(w),
                  np.sum(w & (np.abs(d["gt_v"] - 0.5) <= 0.25)), np.sum(w & (np.abs(d["vis"] - 0.5) <= 0.25))]
        print(f"  {r:5s} FN {a[0]:5d} attached / {a[1]:5d} cast;  of {a[2]:5d} wrong: GT partial {a[3]:5d}, "
              f"ours partial {a[4]:5d}")
        report[f"kind_{r}"] = [int(x) for x in a]
    a = np.zeros(4, np.int64)
    for d in views:
        fp = d["valid"] & d["est"] & ~d["gt"]
        a += [np.sum(fp & (d["zone"] == 0)), np.sum(fp & (d["zone"] == 0) & d["thin"]),
              np.sum(fp & d["thin"] & (d["zone"] != 0)), np.sum(fp & d["thin"])]
    print(f"  FP thin (GT-lit structure < 3 px): {a[3]} ({a[1]} facing away by the proxy, {a[2]} sun-facing)")

    x = np.zeros((2, 2), np.int64)
    for d in views:
        w = d["valid"] & (d["est"] != d["gt"])
        gp, op = np.abs(d["gt_v"] - 0.5) <= 0.25, np.abs(d["vis"] - 0.5) <= 0.25
        for i, a_ in enumerate((gp, ~gp)):
            for j, b_ in enumerate((op, ~op)):
                x[i, j] += np.sum(w & a_ & b_)
    print(f"  all wrong px: GT partial & ours partial {x[0, 0]}, GT partial & ours confident {x[0, 1]}, "
          f"GT confident & ours partial {x[1, 0]}, both confident {x[1, 1]}  (partial: v in [.25,.75])")
    report["partial_crosstab"] = x.tolist()

    # per view
    print("\nper view: F1, FP, FN, and wrong px in FA / TERM / SUN-near (thin..r23) / SUN-far")
    for k, d in enumerate(views):
        m = d["valid"]
        w = (d["est"] != d["gt"]) & m
        fa = np.sum(w & (d["zone"] == 0))
        te = np.sum(w & (d["zone"] == 1))
        sn = np.sum(w & (d["zone"] == 2) & (d["ring"] <= 3))
        sf = np.sum(w & (d["zone"] == 2) & (d["ring"] == 4))
        fp = np.sum(d["est"] & ~d["gt"] & m)
        fn = np.sum(~d["est"] & d["gt"] & m)
        print(f"{d['name']:9s} {per_f1[k]:.4f} {fp:6d} {fn:6d}   {fa:5d} {te:5d} {sn:5d} {sf:5d}")

    # (2) oracles
    def cells(*pairs):
        return lambda d: d["valid"] & np.logical_or.reduce(
            [(d["zone"] == ZONES.index(z)) & (d["ring"] == RINGS.index(r)) for z, r in pairs])

    def zone(*zs):
        return lambda d: d["valid"] & np.isin(d["zone"], [ZONES.index(z) for z in zs])

    def gtband(k):  # rings 0..k-1 including thin ("within k px": ring <= k-1)
        return lambda d: d["valid"] & (d["ring_d"] <= k - 1)

    def ourband(k):  # sun-facing px within ring k-1 of our own boundary (k=1: the 2-px matte band)
        return lambda d: d["sunward"] & (d["our_d"] <= k - 1)

    def thin():
        return lambda d: d["valid"] & d["thin"]

    def union(*fs):
        return lambda d: np.logical_or.reduce([f(d) for f in fs])

    oracles = [
        ("GT band within 1 px (ring 0, 2-px band)", gtband(1)),
        ("GT band within 2 px (rings 0-1, 4-px band)", gtband(2)),
        ("GT band within 4 px (rings 0-3, 8-px band)", gtband(4)),
        ("thin GT structures (< 3 px)", thin()),
        ("facing away (FA)", zone("FA")),
        ("terminator, sun-facing <= 9 px (TERM)", zone("TERM")),
        ("FA u TERM", zone("FA", "TERM")),
        ("rest: SUN zone, ring >= 4", cells(("SUN", "far"))),
        ("our 2-px band", ourband(1)),
        ("our 4-px band", ourband(2)),
        ("thin u FA", union(thin(), zone("FA"))),
        ("GT 1 px u FA", union(gtband(1), zone("FA"))),
        ("GT 2 px u FA", union(gtband(2), zone("FA"))),
        ("GT 4 px u FA", union(gtband(4), zone("FA"))),
        ("GT 1 px u FA u TERM", union(gtband(1), zone("FA", "TERM"))),
        ("GT 2 px u FA u TERM", union(gtband(2), zone("FA", "TERM"))),
        ("GT 4 px u FA u TERM", union(gtband(4), zone("FA", "TERM"))),
        ("our 2-px band u FA", union(ourband(1), zone("FA"))),
        ("our 4-px band u FA", union(ourband(2), zone("FA"))),
        ("our 4-px band u FA u TERM", union(ourband(2), zone("FA", "TERM"))),
        ("thin u our 2-px band u FA", union(thin(), ourband(1), zone("FA"))),
        ("GT 1 px in SUN zone only", lambda d: gtband(1)(d) & (d["zone"] == 2)),
        ("GT 2 px in SUN zone only", lambda d: gtband(2)(d) & (d["zone"] == 2)),
        ("GT 2 px in SUN zone u FA", lambda d: (gtband(2)(d) & (d["zone"] == 2)) | zone("FA")(d)),
        ("GT partial px, GT v in [.25,.75]", lambda d: d["valid"] & (np.abs(d["gt_v"] - 0.5) <= 0.25)),
        ("GT partial px, GT v in [.4,.6]", lambda d: d["valid"] & (np.abs(d["gt_v"] - 0.5) <= 0.1)),
        ("our partial px, our v in [.25,.75]", lambda d: d["valid"] & (np.abs(d["vis"] - 0.5) <= 0.25)),
        ("our partial px, our v in [.4,.6]", lambda d: d["valid"] & (np.abs(d["vis"] - 0.5) <= 0.1)),
        ("our partial px, our v in [.1,.9]", lambda d: d["valid"] & (np.abs(d["vis"] - 0.5) <= 0.4)),
        ("our partial [.25,.75] u FA", lambda d: (d["valid"] & (np.abs(d["vis"] - 0.5) <= 0.25)) | zone("FA")(d)),
        ("our partial [.25,.75] u our 2-px band",
         lambda d: (d["valid"] & (np.abs(d["vis"] - 0.5) <= 0.25)) | ourband(1)(d)),
        ("views 6-10 entirely", lambda d: d["valid"] & (d["name"] in {f"view_{k:03d}" for k in range(6, 11)})),
        ("thin u our 2-px band", union(thin(), ourband(1))),
        ("thin u GT 1 px", union(thin(), gtband(1))),
        ("thin u TERM", union(thin(), zone("TERM"))),
        ("thin u our 2-px band u TERM", union(thin(), ourband(1), zone("TERM"))),
        ("SUN/thin u TERM/r0", cells(("SUN", "thin"), ("TERM", "r0"))),
        ("thin u TERM/r0", union(thin(), cells(("TERM", "r0")))),
        ("thin u FA/r0 u TERM/r0", union(thin(), cells(("FA", "r0"), ("TERM", "r0")))),
        ("everything but rest (SUN/far)", lambda d: d["valid"] & ~((d["zone"] == 2) & (d["ring"] == 4))),
    ]
    print("\noracles (GT v put on the set): eval F1 (mean over views), pooled F1, px in set, wrong px fixed")
    report["oracles"] = {}
    for name, fix in oracles:
        (p, r, f), pooled, _ = score(fix)
        size = sum(int(np.sum(fix(d) & d["valid"])) for d in views)
        fixed = sum(int(np.sum(fix(d) & d["valid"] & (d["est"] != d["gt"]))) for d in views)
        print(f"{name:42s} {f:.4f}  {pooled:.4f}  {size:7d} {fixed:6d}  (P {p:.4f} R {r:.4f})")
        report["oracles"][name] = {"f1": f, "pooled_f1": pooled, "px": size, "wrong_fixed": fixed}

    # greedy over the 15 cells: add the cell with the highest F1 gain per px of the set
    keys = [(z, r) for z in ZONES for r in RINGS]
    chosen, cur = [], f0
    print("\ngreedy over cells (best F1 gain per valid px of the cell; and by raw gain)")
    for mode in ("per_px", "raw"):
        chosen, cur, size = [], f0, 0
        line = []
        while cur < 0.95 and len(chosen) < len(keys):
            best = None
            for key in keys:
                if key in chosen:
                    continue
                (_, _, f), _, _ = score(cells(*(chosen + [key])))
                px = int(cnt[key][2])
                val = (f - cur) / max(px, 1) if mode == "per_px" else f - cur
                if best is None or val > best[0]:
                    best = (val, key, f, px)
            chosen.append(best[1])
            cur, size = best[2], size + best[3]
            line.append(f"+{best[1][0]}/{best[1][1]} -> {cur:.4f} ({size} px)")
        print(f"{mode}: " + "; ".join(line))
        report[f"greedy_{mode}"] = line

    # per view: wrong px by GT-boundary class, GT shadow px, and the view's F1 under a few oracles
    per_or = {name: score(fix)[2] for name, fix in oracles
              if name in ("thin GT structures (< 3 px)", "facing away (FA)", "our 2-px band",
                          "GT band within 1 px (ring 0, 2-px band)", "terminator, sun-facing <= 9 px (TERM)")}
    print("\nper view: GT shadow px | wrong thin / r0 / r1 / r23 / far | F1 now, oracle thin, FA, TERM, our 2px, GT 1px")
    for k, d in enumerate(views):
        m = d["valid"]
        w = (d["est"] != d["gt"]) & m
        by = [int(np.sum(w & (d["ring"] == ri))) for ri in range(5)]
        o = [per_or[n][k] for n in ("thin GT structures (< 3 px)", "facing away (FA)",
                                    "terminator, sun-facing <= 9 px (TERM)", "our 2-px band",
                                    "GT band within 1 px (ring 0, 2-px band)")]
        print(f"{d['name']:9s} {int(np.sum(d['gt'] & m)):6d} | " + " ".join(f"{b:5d}" for b in by) +
              f" | {per_f1[k]:.4f} " + " ".join(f"{x:.4f}" for x in o))

    # the rest: connected components of wrong pixels in SUN/far
    print("\nrest (SUN zone, ring >= 4): wrong px per view, and largest connected blobs")
    blobs = []
    for d in views:
        w = (d["est"] != d["gt"]) & d["valid"] & (d["zone"] == 2) & (d["ring"] == 4)
        if not w.any():
            continue
        lab = np.zeros(w.shape, np.int32)
        n = 0
        for y, x in zip(*np.nonzero(w)):
            if lab[y, x]:
                continue
            n += 1
            stack = [(y, x)]
            lab[y, x] = n
            while stack:
                cy, cx = stack.pop()
                for ny, nx in ((cy + 1, cx), (cy - 1, cx), (cy, cx + 1), (cy, cx - 1)):
                    if 0 <= ny < w.shape[0] and 0 <= nx < w.shape[1] and w[ny, nx] and not lab[ny, nx]:
                        lab[ny, nx] = n
                        stack.append((ny, nx))
        for i in range(1, n + 1):
            ys, xs = np.nonzero(lab == i)
            # the blob's own extent grows to the GT boundary: count its size incl. all-ring wrong px
            kind = "FP" if d["est"][ys[0], xs[0]] else "FN"
            blobs.append((len(ys), d["name"], kind, int(ys.min()), int(ys.max()), int(xs.min()), int(xs.max()),
                          float(np.median(d["gt_v"][ys, xs])), float(np.median(d["vis"][ys, xs])),
                          float(np.median(d["label"][ys, xs]))))
        print(f"  {d['name']}: {int(w.sum())} px ({int(np.sum(w & d['est']))} FP, {int(np.sum(w & ~d['est']))} FN)")
    blobs.sort(reverse=True)
    for b in blobs[:15]:
        print(f"  {b[0]:5d} px {b[1]} {b[2]} rows {b[3]}-{b[4]} cols {b[5]}-{b[6]} "
              f"median GT v {b[7]:.2f} our v {b[8]:.2f} label {b[9]:.2f}")
    report["rest_blobs"] = blobs[:40]

    if args.overlay:
        os.makedirs(args.overlay, exist_ok=True)
        # colours: FA wrong magenta(FP)/blue(FN); TERM orange/cyan; SUN ring<=3 yellow/green; SUN far red/white
        cmap = {(0, True): [1, 0, 1], (0, False): [0, 0, 1], (1, True): [1, 0.5, 0], (1, False): [0, 1, 1]}
        for d in views:
            base = d["img"] / max(np.quantile(d["img"], 0.99), 1e-6)
            base = np.clip(base, 0, 1) ** (1 / 2.2)
            marked = 0.6 * base
            m = d["valid"]
            for is_fp in (True, False):
                wr = m & (d["est"] if is_fp else ~d["est"]) & (d["est"] != d["gt"])
                for z in (0, 1):
                    marked[wr & (d["zone"] == z)] = cmap[(z, is_fp)]
                near = wr & (d["zone"] == 2) & (d["ring"] <= 3)
                far = wr & (d["zone"] == 2) & (d["ring"] == 4)
                marked[near] = [1, 1, 0] if is_fp else [0, 1, 0]
                marked[far] = [1, 0, 0] if is_fp else [1, 1, 1]
            gtv = np.repeat(np.clip(d["gt_v"], 0, 1)[..., None], 3, -1)
            ourv = np.repeat(np.clip(d["vis"], 0, 1)[..., None], 3, -1)
            top = np.concatenate([base, marked], 1)
            bot = np.concatenate([gtv, ourv], 1)
            full = np.concatenate([top, bot], 0)
            full = np.repeat(np.repeat(full, 2, 0), 2, 1)
            write_png(os.path.join(args.overlay, d["name"] + ".png"), full)

    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def write_png(path, rgb):
    import struct
    import zlib
    a = (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)
    h, w = a.shape[:2]
    raw = b"".join(b"\x00" + a[y].tobytes() for y in range(h))

    def chunk(t, data):
        c = struct.pack(">I", len(data)) + t + data
        return c + struct.pack(">I", zlib.crc32(t + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as fh:
        fh.write(png)


if __name__ == "__main__":
    main()
