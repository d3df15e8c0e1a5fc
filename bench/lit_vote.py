#!/usr/bin/env python3
"""The fused caster's lit vote, threshold against continuous, on the same layers (docs/casters.md).

    /usr/bin/python3 bench/lit_vote.py SCENE OUT [OUT ...] [--cli build/bin/sunshift] [--json R.json]

Each OUT is a decomposition of SCENE (`sunshift decompose`; the layers do not depend on the vote,
stage 8 runs after them). For each, two copies are made in a temporary folder with lighting.json's
casters.fused.lit_vote set to "threshold" and to "continuous"; `sunshift eval` relights each through
the caster it fuses (the stamp of a copy whose vote differs from decompose's is stale: eval fuses
again from the layers) and the script prints, per GT sun, the mean relit PSNR linear, relit shadow
F1 and the relit view disagreement of both and their difference. Reports, never asserts.
A SCENE per OUT can be given as OUT=SCENE (the degradation variants each have their own scene).
"""
import argparse
import json
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from caster_swap import evaluate  # noqa: E402  (eval of OUT through its own casters when casters == out)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VOTES = ("threshold", "continuous")


def with_vote(out, dst, vote):
    """A copy of `out` (layers, casters, baselines, lighting.json) whose lighting.json records `vote`."""
    shutil.copytree(out, dst, symlinks=True, ignore=shutil.ignore_patterns("relit"))
    path = os.path.join(dst, "lighting.json")
    with open(path) as f:
        doc = json.load(f)
    doc.setdefault("casters", {}).setdefault("fused", {})["lit_vote"] = vote
    with open(path, "w") as f:
        json.dump(doc, f, indent=2)


def figures(report):
    s = report["summary"]["relit"]
    out = {}
    for tag in report["relit_tags"]:
        out[tag] = {"psnr_linear": s[tag]["psnr_linear"]["sunshift"], "shadow_f1": s[tag]["shadow_f1"]["sunshift"],
                    "view_disagreement": report.get("relit_view_disagreement", {}).get(tag, {}).get("sunshift")}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("outs", nargs="+")
    ap.add_argument("--cli", default=os.path.join(ROOT, "build", "bin", "sunshift"))
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    result = {}
    with tempfile.TemporaryDirectory(prefix="sunshift_lit_vote_") as tmp:
        for n, item in enumerate(args.outs):
            out, scene = item.split("=", 1) if "=" in item else (item, args.scene)
            result[out] = {}
            for vote in VOTES:
                dst = os.path.join(tmp, f"{n}_{vote}")
                with_vote(out, dst, vote)
                report = evaluate(args.cli, scene, dst, dst, dst + ".json")
                result[out][vote] = figures(report)
                result[out][vote + "_fusion"] = report.get("caster_fusion")
            fused = {v: result[out][v + "_fusion"] or {} for v in VOTES}
            print(f"{out}: fused caster triangles removed / in, lit rays: " + ", ".join(
                f"{v} {fused[v].get('triangles_removed')} / {fused[v].get('triangles_in')}, {fused[v].get('lit_rays')}"
                for v in VOTES) + f" ({fused['continuous'].get('source', '')})")
            print(f"{out}: relit PSNR linear / shadow F1 / view disagreement, threshold -> continuous")
            for tag, a in result[out]["threshold"].items():
                b = result[out]["continuous"][tag]
                dis = ("" if a["view_disagreement"] is None else
                       f" | dis {a['view_disagreement']:.4f} -> {b['view_disagreement']:.4f}")
                print(f"  {tag:8s} PSNR {a['psnr_linear']:.3f} -> {b['psnr_linear']:.3f} "
                      f"({b['psnr_linear'] - a['psnr_linear']:+.3f}) | F1 {a['shadow_f1']:.4f} -> "
                      f"{b['shadow_f1']:.4f} ({b['shadow_f1'] - a['shadow_f1']:+.4f}){dis}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
