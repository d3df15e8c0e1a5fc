#!/usr/bin/python3
"""What a decompose variant changed in v against a baseline, scored with GT (session 8, the tri-map votes).

    /usr/bin/python3 bench/trimap_diag.py SCENE BASE_OUT VARIANT_OUT [--json REPORT]

On eval's valid pixels (proxy-covered, non-sky, unclipped; bench/facing_diag.py's view_geometry),
per proxy zone (bench/f1_map.py's FA / TERM / SUN): the pixels whose shadow (v < 0.5) flips
between BASE and VARIANT, how many of the flips are right by GT (moved to GT's side) and wrong, and
over the pixels whose v changed by more than 0.01, the mean |v - v_gt| before and after (the
continuous error that R = I / S_tot and the relit images see, which a flip count does not).

    /usr/bin/python3 bench/trimap_diag.py SCENE ONE_PASS_OUT --evidence

The quality of the evidence --vote-trimap uses: ONE_PASS_OUT from `decompose --no-second-pass`
(every view's v after the first pass and its votes, what the second pass's evidence is computed
from). The evidence is rebuilt with bench/final_vote_diag.py's replay of the vote's projection,
side, z-buffer and photo tests (leave-one-out voters' mean v, OtherViewsShadowEvidence); on eval's
valid sun-facing pixels with a voter, per zone: where the voters are confident (|v̂ - ½| > 0.1) and
dispute the pixel's own v, how often GT sides with the voters and how often with the pixel.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402

ZONES = ("FA", "TERM", "SUN")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("base")
    ap.add_argument("variant", nargs="?")
    ap.add_argument("--evidence", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args()
    if args.evidence:
        return evidence_quality(args.scene, args.base)
    proxy = fd.load_proxy(args.scene)
    tot = {z: dict(flips=0, right=0, wrong=0, moved=0, err_base=0.0, err_variant=0.0) for z in ZONES}
    per_view = []
    for view in proxy["scene"].views:
        g = fd.view_geometry(args.scene, proxy, view)
        zone, _, _ = fd.proxy_zones(g["valid"], g["cos"])
        gt_v = np.clip(g["gt_v"], 0, 1)
        v0 = bd.channels(os.path.join(args.base, "layers", view.name + ".exr"))["visibility.V"]
        v1 = bd.channels(os.path.join(args.variant, "layers", view.name + ".exr"))["visibility.V"]
        row = {"name": view.name}
        for zi, z in enumerate(ZONES):
            m = g["valid"] & (zone == zi)
            flip = m & ((v0 < 0.5) != (v1 < 0.5))
            right = flip & ((v1 < 0.5) == (gt_v < 0.5))
            moved = m & (np.abs(v1 - v0) > 0.01)
            t = tot[z]
            t["flips"] += int(flip.sum())
            t["right"] += int(right.sum())
            t["wrong"] += int((flip & ~right).sum())
            t["moved"] += int(moved.sum())
            t["err_base"] += float(np.abs(v0 - gt_v)[moved].sum())
            t["err_variant"] += float(np.abs(v1 - gt_v)[moved].sum())
            row[z] = [int(right.sum()), int((flip & ~right).sum())]
        per_view.append(row)
    print(f"{'zone':5} {'flips':>7} {'right':>7} {'wrong':>7} {'moved':>8} {'|v-gt| base':>12} {'variant':>8}")
    for z, t in tot.items():
        n = max(t["moved"], 1)
        print(f"{z:5} {t['flips']:7d} {t['right']:7d} {t['wrong']:7d} {t['moved']:8d} "
              f"{t['err_base'] / n:12.4f} {t['err_variant'] / n:8.4f}")
    print("per view right/wrong flips (FA, TERM, SUN): " +
          "  ".join(f"{r['name']} " + ",".join(f"{a}/{b}" for a, b in (r[z] for z in ZONES)) for r in per_view))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"zones": tot, "views": per_view}, fh, indent=2)


def evidence_quality(scene_dir, one_pass_out, margin=0.1):
    import final_vote_diag as fv  # noqa: E402  (the vote's replay)
    views, V, F, tri_n = fv.load(scene_dir, one_pass_out)
    fv.gather(views, V, F, tri_n)
    sources = [a["v"] for a in views]
    tot = {z: dict(evidence=0, disputes=0, gt_voters=0, gt_own=0) for z in ZONES[1:]}
    for a in views:
        s, c = fv.voter_sums(a, sources)
        has = c > 0
        idx = a["idx"][has]
        v_hat = s[has] / c[has]
        own = a["v"].ravel()[idx]
        gt = a["gt_v"].ravel()[idx] < 0.5
        zone = a["zone"].ravel()[idx]
        ok = a["eval_valid"].ravel()[idx]
        dispute = (np.abs(v_hat - 0.5) > margin) & ((v_hat < 0.5) != (own < 0.5))
        for zi, z in enumerate(ZONES[1:], start=1):
            m = ok & (zone == zi)
            d = m & dispute
            t = tot[z]
            t["evidence"] += int(m.sum())
            t["disputes"] += int(d.sum())
            t["gt_voters"] += int((d & ((v_hat < 0.5) == gt)).sum())
            t["gt_own"] += int((d & ((own < 0.5) == gt)).sum())
    print(f"{'zone':5} {'with voter':>10} {'disputes':>9} {'GT = voters':>12} {'GT = own':>9}")
    for z, t in tot.items():
        print(f"{z:5} {t['evidence']:10d} {t['disputes']:9d} {t['gt_voters']:12d} {t['gt_own']:9d}")


if __name__ == "__main__":
    main()
