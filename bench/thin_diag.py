#!/usr/bin/python3
"""Can a thin partial cast shadow be told from a darker albedo line? Classifier measurements (#5).

    /usr/bin/python3 bench/thin_diag.py SCENE OUT [--json REPORT]

OUT must be a `sunshift decompose --no-thin-shadows` output (the layers before the detector of
intrinsic/thin_shadows.h). Valid pixels, shadow and F1 exactly as `sunshift eval` (F1 per view,
averaged; checked against bench/f1_map.py's loader). Candidates: valid pixels whose interpolated
proxy normal faces the sun (n.w > 1e-3), called lit (v >= 0.5), with S_sun > 0, and two lit
sun-facing references at +-2 px across a line through the pixel (one of 4 directions). Per
candidate, against the mean reference I_ref: loss_c = 1 - I_c / I_ref,c; the shadow model
loss = a.s (s_c = S_sun / (S_sun + S_env), the layers' own), v = 1 - a, residual r_s; the neutral
albedo model loss = b.1, residual r_n. A flip (to shadow) pays only where more than ~54 % of the
flipped pixels are GT shadow (docs/labelling.md, "Session 5").

Prints, per rule, the flipped pixels, how many are GT shadow, and eval's F1 after the flip:
  darkness alone       fitted v < 0.5 (what a grey-line detector does: the mortar trap)
  colour               fitted v < 0.5 and r_s < ratio . r_n, ratio 0.4 / 0.5 / 0.6 / 1.0
  + cosine margin      v + delta < 0.5, delta = the references' relative sun-cosine change (the
                       detector's rule, at ratio 0.5)
  direction            the darkest of 4 directions ("best") or the image direction of a vertical
                       caster's shadow on the proxy's plane (d = (up x w) x n, "vertical caster")
  line aggregate       the loss averaged with the 2 neighbours along the line
  reverse              called-shadow px between two shadow references whose gain follows v.S/S_env
                       (thin lit gaps)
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
LUM = np.array([0.2126, 0.7152, 0.0722])
ACROSS = [(0, 1), (1, 1), (1, 0), (1, -1)]  # (dy, dx) steps across the line, as intrinsic/thin_shadows.cc


def shift(a, dy, dx, fill=0):
    """out[y, x] = a[y - dy, x - dx], `fill` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape[:2]
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = a[ys, xs]
    return out


def load_views(scene_dir, out_dir):
    proxy = fd.load_proxy(scene_dir)
    scene, omega = proxy["scene"], proxy["omega"]
    up = np.array(scene.up, np.float64)
    up = up / np.linalg.norm(up)
    views = []
    for view in scene.views:
        g = fd.view_geometry(scene_dir, proxy, view)
        gt_v, maps, valid, cosine = g["gt_v"], g["maps"], g["valid"], g["cos"]
        sunward = valid & (cosine > fd.GRAZING)
        lay = bd.channels(os.path.join(out_dir, "layers", view.name + ".exr"))
        img = np.asarray(view.image)
        # image direction of a vertical caster's shadow on the pixel's proxy plane
        h, w = gt_v.shape
        ys, xs = np.mgrid[0:h, 0:w]
        rays, _ = view.camera.unproject(np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], 1).astype(np.float64))
        axis = np.asarray(view.camera.rotation).T @ np.array([0, 0, 1.0])
        depth = maps["depth_m"].ravel()
        X = np.asarray(view.camera.center) + rays * (depth / np.maximum(rays @ axis, 1e-9))[:, None]
        d = np.cross(np.cross(up, omega)[None, :], maps["normal_world"].reshape(-1, 3).astype(np.float64))
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        p1, ok1 = view.camera.project(X + 0.02 * depth[:, None] * d)
        p0, ok0 = view.camera.project(X - 0.02 * depth[:, None] * d)
        dimg = np.where((ok0 & ok1)[:, None], p1 - p0, 0.0).reshape(h, w, 2)
        views.append(dict(name=view.name, valid=valid, sunward=sunward, gt=gt_v < 0.5, cosine=cosine,
                          img=np.where(np.isfinite(img), img, 0.0), vis=lay["visibility.V"],
                          S=bd.rgb(lay, "sun_shading"), E=bd.rgb(lay, "sky_shading") + bd.rgb(lay, "indirect_shading"),
                          dimg=dimg))
    return views


f1 = fd.f1_of  # eval's shadow F1


def eval_f1(views, flips, to_shadow=True):
    per = []
    for d, fl in zip(views, flips):
        est = (d["vis"] < 0.5) | fl if to_shadow else (d["vis"] < 0.5) & ~fl
        m, g = d["valid"], d["gt"]
        per.append(f1(np.sum(est & g & m), np.sum(est & ~g & m), np.sum(~est & g & m)))
    return float(np.mean(per))


def fits(d, mode="best", aggregate=False, reverse=False):
    """Per pixel: ok (a candidate), fitted v, r_s, r_n and the references' relative sun-cosine
    change delta for the chosen direction."""
    img, sunward, cosine = d["img"], d["sunward"], d["cosine"]
    ref_ok = sunward & ((d["vis"] < 0.5) if reverse else (d["vis"] >= 0.5))
    cand = ref_ok & (d["S"].min(-1) > 0)
    ratios, oks, deltas = [], [], []
    for dy, dx in ACROSS:
        a, b = shift(img, 2 * dy, 2 * dx), shift(img, -2 * dy, -2 * dx)
        ok = shift(ref_ok, 2 * dy, 2 * dx, False) & shift(ref_ok, -2 * dy, -2 * dx, False) & cand
        deltas.append(np.maximum(np.abs(shift(cosine, 2 * dy, 2 * dx) - cosine),
                                 np.abs(shift(cosine, -2 * dy, -2 * dx) - cosine)) / np.maximum(cosine, 1e-6))
        r = img / np.maximum(0.5 * (a + b), 1e-6)
        if aggregate:  # mean with the two neighbours along the line
            num, cnt = np.where(ok[..., None], r, 0), ok.astype(float)
            for sg in (1, -1):
                num = num + shift(np.where(ok[..., None], r, 0), sg * dx, -sg * dy)
                cnt = cnt + shift(ok.astype(float), sg * dx, -sg * dy)
            r = np.where(ok[..., None], num / np.maximum(cnt, 1)[..., None], r)
        ratios.append(r)
        oks.append(ok)
    ratios, oks, deltas = np.stack(ratios), np.stack(oks), np.stack(deltas)
    if mode == "best":
        lum = np.where(oks, (ratios * LUM).sum(-1), -9.0 if reverse else 9.0)
        o = lum.argmax(0) if reverse else lum.argmin(0)
    else:  # across the vertical caster's shadow direction
        e = np.stack([-d["dimg"][..., 1], d["dimg"][..., 0]], -1)
        o = np.round(np.arctan2(e[..., 1], e[..., 0]) / (np.pi / 4)).astype(int) % 4
    iy, ix = np.indices(o.shape)
    ratio, ok, delta = ratios[o, iy, ix], oks[o, iy, ix], deltas[o, iy, ix]
    if reverse:  # references in shadow: I_p / I_ref = 1 + v S / S_env
        q = d["S"] / np.maximum(d["E"], 1e-6)
        gain = ratio - 1
        a = (gain * q).sum(-1) / np.maximum((q * q).sum(-1), 1e-12)
        return ok, a, np.linalg.norm(gain - a[..., None] * q, axis=-1), \
            np.linalg.norm(gain - gain.mean(-1, keepdims=True), axis=-1), delta
    s = d["S"] / np.maximum(d["S"] + d["E"], 1e-6)
    loss = 1 - ratio
    a = (loss * s).sum(-1) / np.maximum((s * s).sum(-1), 1e-12)
    return ok, 1 - a, np.linalg.norm(loss - a[..., None] * s, axis=-1), \
        np.linalg.norm(loss - loss.mean(-1, keepdims=True), axis=-1), delta


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--json")
    args = ap.parse_args()
    if not os.path.isfile(os.path.join(args.out, "lighting.json")):
        sys.exit(f"bench/thin_diag: {args.out} has no lighting.json (not a decompose output)")
    with open(os.path.join(args.out, "lighting.json")) as fh:
        ran = any(v.get("thin_shadows", {}).get("ran") for v in json.load(fh)["views"])
    if ran:
        print("warning: OUT was decomposed with the thin-shadow detector on; its flips are already in the "
              "layers (use `sunshift decompose --no-thin-shadows`)", file=sys.stderr)
    views = load_views(args.scene, args.out)
    base = eval_f1(views, [np.zeros_like(d["valid"]) for d in views])
    print(f"F1 now (eval's) {base:.4f}")
    report = {"f1": base, "rules": {}}

    def show(name, flips, to_shadow=True):
        n = sum(int(f.sum()) for f in flips)
        right = sum(int((f & (d["gt"] if to_shadow else ~d["gt"])).sum()) for f, d in zip(flips, views))
        f = eval_f1(views, flips, to_shadow)
        print(f"{name:58s} flips {n:6d}  right {right:6d} ({right / max(n, 1):.3f})  F1 {f:.4f} ({f - base:+.4f})")
        report["rules"][name] = {"flips": n, "right": right, "f1": f}

    for mode in ("best", "vertical caster"):
        for aggregate in (False, True):
            fs = [fits(d, "best" if mode == "best" else "expected", aggregate) for d in views]
            tag = f"{mode}{', line aggregate' if aggregate else ''}"
            if not aggregate:
                print(f"\n{tag}: {sum(int(f[0].sum()) for f in fs)} candidates")
                show(f"{tag}: darkness alone, v < 0.5", [ok & (v < 0.5) for ok, v, _, _, _ in fs])
            for ratio in (0.4, 0.5, 0.6, 1.0):
                show(f"{tag}: colour, v < 0.5, r_s < {ratio} r_n",
                     [ok & (v < 0.5) & (rs < ratio * rn) for ok, v, rs, rn, _ in fs])
            for ratio in (0.4, 0.5, 0.6):  # intrinsic/thin_shadows.cc's rule at 0.5
                show(f"{tag}: colour + cosine margin, v + delta < 0.5, r_s < {ratio} r_n",
                     [ok & (v + dl < 0.5) & (rs < ratio * rn) for ok, v, rs, rn, dl in fs])
    print("\nreverse (thin lit gaps between shadow references)")
    fs = [fits(d, reverse=True) for d in views]
    for ratio in (0.3, 0.5, 0.7):
        show(f"reverse: colour, v > 0.5, r_s < {ratio} r_n", [ok & (v > 0.5) & (rs < ratio * rn) for ok, v, rs, rn, _ in fs],
             to_shadow=False)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
