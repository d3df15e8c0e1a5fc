#!/usr/bin/env python3
"""How much of a labelling change's relit PSNR is the caster's (docs/casters.md).

    /usr/bin/python3 bench/caster_swap.py SCENE OUT_A OUT_B [--cli build/bin/sunshift] [--json R.json]

OUT_A and OUT_B are two decompositions of SCENE (e.g. the default and `--split-terminators`).
Runs `sunshift eval` four times: each folder's layers through its own casters and through the
other's (`eval --casters-from`: the other folder's fused caster and per-view caster masks), and
prints per GT sun the mean relit PSNR of the four, the layers' effect (B's layers against A's
through the same casters) and the casters' effect (B's casters against A's under the same layers),
and per view the casters' swing |PSNR(layers, casters A) - PSNR(layers, casters B)|: the
sensitivity of relit PSNR to the caster alone. Same for the relit shadow F1. Reports, never asserts.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def evaluate(cli, scene, out, casters, path):
    args = [cli, "-q", "eval", scene, out, "--json", path]
    if casters != out:
        args += ["--casters-from", casters]
    r = subprocess.run(args, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"bench/caster_swap: {' '.join(args)} failed (exit {r.returncode}): {r.stderr.strip()}")
    with open(path) as f:
        return json.load(f)


def per_view(report, tag, key):
    return {v["name"]: v["relit"][tag][key]["sunshift"] for v in report["views"] if "relit" in v and tag in v["relit"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("out_a")
    ap.add_argument("out_b")
    ap.add_argument("--cli", default=os.path.join(ROOT, "build", "bin", "sunshift"))
    ap.add_argument("--json", help="write the four reports' relit figures here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        result = swap(args.cli, args.scene, args.out_a, args.out_b, tmp)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


def swap(cli, scene, out_a, out_b, tmp):
    """The four evals (A's and B's layers through A's and B's casters; reports in `tmp`), printed;
    returns the figures."""
    outs = {"A": out_a, "B": out_b}
    reports = {}
    for layers in "AB":
        for casters in "AB":
            reports[layers + casters] = evaluate(cli, scene, outs[layers], outs[casters],
                                                 os.path.join(tmp, f"{layers}{casters}.json"))
    tags = reports["AA"]["relit_tags"]
    result = {}
    print("layers/casters: mean relit PSNR linear (dB) and relit shadow F1; swing = mean over views of "
          "|casters A - casters B| under the same layers")
    for key, name in (("psnr_linear", "PSNR"), ("shadow_f1", "F1")):
        for tag in tags:
            pv = {k: per_view(r, tag, key) for k, r in reports.items()}
            names = sorted(pv["AA"])
            mean = {k: sum(pv[k][n] for n in names) / len(names) for k in pv}
            swing = {layers: [abs(pv[layers + "A"][n] - pv[layers + "B"][n]) for n in names] for layers in "AB"}
            layer_effect = 0.5 * ((mean["BA"] - mean["AA"]) + (mean["BB"] - mean["AB"]))
            caster_effect = 0.5 * ((mean["AB"] - mean["AA"]) + (mean["BB"] - mean["BA"]))
            fmt = "%.2f" if key == "psnr_linear" else "%.4f"
            print(f"{name:4s} {tag:8s} AA {fmt % mean['AA']} AB {fmt % mean['AB']} BA {fmt % mean['BA']} "
                  f"BB {fmt % mean['BB']} | layers {layer_effect:+.4f} casters {caster_effect:+.4f} | swing "
                  f"A {sum(swing['A']) / len(names):.4f} (max {max(swing['A']):.3f}) "
                  f"B {sum(swing['B']) / len(names):.4f} (max {max(swing['B']):.3f})")
            result.setdefault(key, {})[tag] = {"mean": mean, "per_view": pv, "layer_effect": layer_effect,
                                               "caster_effect": caster_effect,
                                               "swing_mean": {k: sum(s) / len(s) for k, s in swing.items()},
                                               "swing_max": {k: max(s) for k, s in swing.items()}}
    return result


if __name__ == "__main__":
    main()
