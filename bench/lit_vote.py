#!/usr/bin/env python3
"""The fused caster's lit vote, threshold against continuous, on the same layers (docs/casters.md).

    /usr/bin/python3 bench/lit_vote.py SCENE OUT [OUT ...] [--cli build/bin/sunshift] [--json R.json]
        [--votes threshold,continuous,narrow,narrow:V:C:M] [--swap-with OUT_B [OUT_B ...]]

Each OUT is a decomposition of SCENE (`sunshift decompose`; the layers do not depend on the vote,
stage 8 runs after them). For each, two copies are made in a temporary folder with lighting.json's
casters.fused.lit_vote set to "threshold" and to "continuous"; `sunshift eval` relights each through
the caster it fuses (the stamp of a copy whose vote differs from decompose's is stale: eval fuses
again from the layers) and the script prints, per GT sun, the mean relit PSNR linear, relit shadow
F1 and the relit view disagreement of both and their difference. Reports, never asserts.
A SCENE per OUT can be given as OUT=SCENE (the degradation variants each have their own scene).
--votes: the votes compared, each against the first (default threshold,continuous); narrow:V:C:M
is the narrow vote with v_ramp V, cluster_ramp C and max_lit M (casters.fused.narrow_vote; plain
`narrow`: the defaults). --swap-with: one OUT_B per OUT (e.g. its `--split-terminators` run); for
each vote, bench/caster_swap.py's four evals on both under that vote (the stability measure).
"""
import argparse
import json
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from caster_swap import evaluate, swap  # noqa: E402  (eval of OUT through its own casters when casters == out)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VOTES = ("threshold", "continuous")


def with_vote(out, dst, vote):
    """A copy of `out` (layers, casters, baselines, lighting.json) whose lighting.json records `vote`
    ("threshold", "continuous", "narrow" or "narrow:V:C:M")."""
    shutil.copytree(out, dst, symlinks=True, ignore=shutil.ignore_patterns("relit"))
    path = os.path.join(dst, "lighting.json")
    with open(path) as f:
        doc = json.load(f)
    fused = doc.setdefault("casters", {}).setdefault("fused", {})
    name, *params = vote.split(":")
    fused["lit_vote"] = name
    fused.pop("narrow_vote", None)
    if params:
        if name != "narrow" or len(params) != 3:
            sys.exit(f"bench/lit_vote: vote {vote!r}: parameters only as narrow:V_RAMP:CLUSTER_RAMP:MAX_LIT")
        fused["narrow_vote"] = dict(zip(("v_ramp", "cluster_ramp", "max_lit"), map(float, params)))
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
    ap.add_argument("--votes", default=",".join(VOTES), help="comma-separated votes, each against the first")
    ap.add_argument("--swap-with", nargs="+", help="one OUT_B per OUT: the caster swap under each vote")
    args = ap.parse_args()
    votes = args.votes.split(",")
    if len(votes) < 2:
        sys.exit("bench/lit_vote: --votes needs at least two votes")
    if args.swap_with and len(args.swap_with) != len(args.outs):
        sys.exit("bench/lit_vote: --swap-with needs one OUT_B per OUT")
    result = {}
    with tempfile.TemporaryDirectory(prefix="sunshift_lit_vote_") as tmp:
        for n, item in enumerate(args.outs):
            out, scene = item.split("=", 1) if "=" in item else (item, args.scene)
            result[out] = {}
            for vote in votes:
                dst = os.path.join(tmp, f"{n}_{vote}")
                with_vote(out, dst, vote)
                report = evaluate(args.cli, scene, dst, dst, dst + ".json")
                result[out][vote] = figures(report)
                result[out][vote + "_fusion"] = report.get("caster_fusion")
            fused = {v: result[out][v + "_fusion"] or {} for v in votes}
            print(f"{out}: fused caster triangles removed / in, lit rays: " + ", ".join(
                f"{v} {fused[v].get('triangles_removed')} / {fused[v].get('triangles_in')}, {fused[v].get('lit_rays')}"
                for v in votes) + f" ({fused[votes[1]].get('source', '')})")
            for other in votes[1:]:
                print(f"{out}: relit PSNR linear / shadow F1 / view disagreement, {votes[0]} -> {other}")
                for tag, a in result[out][votes[0]].items():
                    b = result[out][other][tag]
                    dis = ("" if a["view_disagreement"] is None else
                           f" | dis {a['view_disagreement']:.4f} -> {b['view_disagreement']:.4f}")
                    print(f"  {tag:8s} PSNR {a['psnr_linear']:.3f} -> {b['psnr_linear']:.3f} "
                          f"({b['psnr_linear'] - a['psnr_linear']:+.3f}) | F1 {a['shadow_f1']:.4f} -> "
                          f"{b['shadow_f1']:.4f} ({b['shadow_f1'] - a['shadow_f1']:+.4f}){dis}", flush=True)
            if args.swap_with:
                out_b = args.swap_with[n]
                result[out]["swap"] = {}
                for vote in votes:
                    a, b = os.path.join(tmp, f"{n}_{vote}_A"), os.path.join(tmp, f"{n}_{vote}_B")
                    with_vote(out, a, vote)
                    with_vote(out_b, b, vote)
                    print(f"{out} vs {out_b}, vote {vote}: caster swap", flush=True)
                    result[out]["swap"][vote] = swap(args.cli, scene, a, b, tmp)
                    for d in (a, b):
                        shutil.rmtree(d)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
