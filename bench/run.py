#!/usr/bin/env python3
"""Sunshift bench: run the pipeline on a scene and print one table of accuracy beside the
baselines and per-stage timings (text to stdout, JSON to --json). With --sweep-rays, also the
error-vs-rays curve of the irradiance stage (JSON and a PNG plot).

    /usr/bin/python3 bench/run.py samples/courtyard [--json out.json] [--sweep-rays 16,64,256,1024]

Speed is reported, never asserted: this machine is shared and noisy, so timings are the minimum
of --repeat runs and are meant to be compared as ratios within one run.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
from sunshift import _native  # noqa: E402

CLI = os.path.join(ROOT, "build", "bin", "sunshift")


def run(*args):
    r = subprocess.run([CLI, "-q", *map(str, args)], capture_output=True, text=True)
    if r.returncode not in (0, 2):
        sys.exit(f"bench: sunshift {args[0]} failed: {r.stderr.strip()}")
    return r


def shading_errors(scene, out):
    """Per-pixel S_sky and S_ind of out/layers against GT on valid pixels: relative error of the
    mean luminance (bias) and the median per-pixel relative error."""
    rows = {"sky_shading": [], "indirect_shading": []}
    lum = np.array([0.2126, 0.7152, 0.0722])
    tracer = _native.RayTracer(scene.proxy)
    for view in scene.views:
        data, names = _native.read_channels(os.path.join(out, "layers", view.name + ".exr"))
        gt_dir = os.path.join(scene.gt_path, view.name)
        sky, _ = _native.read_channels(os.path.join(gt_dir, "sky_mask.exr"))
        covered = _native.render_view_maps(tracer, view.camera)["triangle_id"] >= 0
        valid = covered & (sky[..., 0] < 0.5) & view.valid
        for layer in rows:
            est = np.stack([data[..., names.index(f"{layer}.{c}")] for c in "RGB"], -1)[valid] @ lum
            gt, _ = _native.read_channels(os.path.join(gt_dir, layer + ".exr"))
            gt = gt[valid] @ lum
            rows[layer].append((est.mean(), gt.mean(), np.median(np.abs(est - gt) / np.maximum(gt, 1e-3))))
    out_rows = {}
    for layer, r in rows.items():
        r = np.array(r)
        out_rows[layer] = {"mean_est": float(r[:, 0].mean()), "mean_gt": float(r[:, 1].mean()),
                           "bias": float(r[:, 0].mean() / max(r[:, 1].mean(), 1e-9) - 1),
                           "median_rel_error": float(np.median(r[:, 2]))}
    return out_rows


def layer_difference(scene, out_a, out_b, layer):
    """Median per-pixel relative difference of one layer's luminance between two outputs."""
    lum = np.array([0.2126, 0.7152, 0.0722])
    errors = []
    for view in scene.views:
        a, names = _native.read_channels(os.path.join(out_a, "layers", view.name + ".exr"))
        b, _ = _native.read_channels(os.path.join(out_b, "layers", view.name + ".exr"))
        idx = [names.index(f"{layer}.{c}") for c in "RGB"]
        la, lb = a[..., idx] @ lum, b[..., idx] @ lum
        ok = lb > 1e-3
        errors.append(np.median(np.abs(la[ok] - lb[ok]) / lb[ok]))
    return float(np.median(errors))


def decompose_timed(scene_dir, out, rays, repeat):
    best = None
    for _ in range(repeat):
        t = time.perf_counter()
        run("decompose", scene_dir, "-o", out, "--rays", rays)
        elapsed = time.perf_counter() - t
        best = elapsed if best is None else min(best, elapsed)
    with open(os.path.join(out, "lighting.json")) as fh:
        return best, json.load(fh)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--rays", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=1, help="timing runs (minimum is reported)")
    ap.add_argument("--sweep-rays", help="comma-separated ray counts for the irradiance error curve")
    ap.add_argument("--plot", help="PNG path for the sweep plot (needs matplotlib)")
    args = ap.parse_args()
    scene = _native.load_scene(args.scene)
    results = {"scene": args.scene, "views": len(scene.views),
               "resolution": [scene.views[0].camera.width, scene.views[0].camera.height]}

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "out")
        wall, lighting = decompose_timed(args.scene, out, args.rays, args.repeat)
        results["decompose_wall_s"] = wall
        results["stage_s"] = lighting["timings"]
        results["sun"] = lighting["sun"]
        results["sky"] = lighting["sky"]
        t = time.perf_counter()
        relit = run("relight", out, "--sun-dir", "0.3", "-0.4", "0.866", "--tag", "bench")
        results["relight"] = "not implemented yet" if relit.returncode == 2 else {"wall_s": time.perf_counter() - t}
        t = time.perf_counter()
        run("eval", args.scene, out, "--json", os.path.join(tmp, "report.json"))
        results["eval_wall_s"] = time.perf_counter() - t
        with open(os.path.join(tmp, "report.json")) as fh:
            report = json.load(fh)
        results["summary"] = report["summary"]
        results["sun_color"] = report.get("sun_color")
        results["shading_vs_gt"] = shading_errors(scene, out)
        gt_lighting = os.path.join(scene.gt_path, "lighting.json")
        with open(gt_lighting) as fh:
            results["turbidity_gt"] = json.load(fh).get("turbidity")

        if args.sweep_rays:
            sweep = []
            for rays in [int(r) for r in args.sweep_rays.split(",")]:
                o = os.path.join(tmp, f"sweep{rays}")
                wall, lighting = decompose_timed(args.scene, o, rays, args.repeat)
                err = shading_errors(scene, o)
                sweep.append({"rays": rays, "irradiance_s": lighting["timings"]["irradiance_s"],
                              "sky_median_rel_error": err["sky_shading"]["median_rel_error"],
                              "indirect_median_rel_error": err["indirect_shading"]["median_rel_error"],
                              "sun_color": lighting["sun"]["color"]})
            # Sampling noise alone, against the densest run (the GT error above also holds the
            # model's bias, which more rays do not remove).
            ref_dir = os.path.join(tmp, f"sweep{sweep[-1]['rays']}")
            for s in sweep:
                s["sky_noise_vs_densest"] = layer_difference(scene, os.path.join(tmp, f"sweep{s['rays']}"), ref_dir, "sky_shading")
                s["indirect_noise_vs_densest"] = layer_difference(scene, os.path.join(tmp, f"sweep{s['rays']}"), ref_dir, "indirect_shading")
            results["sweep_rays"] = sweep
            if args.plot:
                import matplotlib
                matplotlib.use("Agg")
                import matplotlib.pyplot as plt
                fig, ax = plt.subplots(figsize=(5, 3.5))
                x = [s["rays"] for s in sweep]
                ax.semilogx(x, [s["sky_median_rel_error"] for s in sweep], "o-", label="S_sky vs GT")
                ax.semilogx(x, [s["indirect_median_rel_error"] for s in sweep], "s-", label="S_ind vs GT")
                ax.semilogx(x, [s["sky_noise_vs_densest"] for s in sweep], "o:", label="S_sky noise")
                ax.semilogx(x, [s["indirect_noise_vs_densest"] for s in sweep], "s:", label="S_ind noise")
                ax.set_xlabel("rays per vertex")
                ax.set_ylabel("median relative error")
                ax.legend()
                ax2 = ax.twinx()
                ax2.semilogx(x, [s["irradiance_s"] for s in sweep], "k--", label="time")
                ax2.set_ylabel("irradiance stage (s)")
                fig.tight_layout()
                fig.savefig(args.plot, dpi=120)

    print_table(results)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


def print_table(r):
    methods = ["sunshift", "identity", "proxy_only", "gt_layers"]
    print(f"scene {r['scene']}: {r['views']} views at {r['resolution'][0]}x{r['resolution'][1]}")
    print(f"{'figure (mean over views)':34}" + "".join(f"{m:>12}" for m in methods))

    def cell(v):
        if isinstance(v, (int, float)):
            return f"{v:12.4f}"
        return f"{('pending' if str(v).startswith('pending') else str(v)):>12}"

    def walk(node, prefix):
        for k, v in node.items():
            if not isinstance(v, dict):
                continue
            name = f"{prefix} {k}".strip()
            if "identity" in v:
                print(f"{name:34}" + "".join(cell(v.get(m, "-")) for m in methods))
            else:
                walk(v, name)
    walk(r["summary"], "")
    sc = r.get("sun_color") or {}
    if sc:
        print(f"{'sun colour relative error':34}{cell(sc['relative_error']['sunshift'])}")
        print(f"{'sun colour angle (deg)':34}{cell(sc['angle_deg']['sunshift'])}")
        print(f"  estimate {np.round(r['sun']['color'], 4).tolist()}  gt {np.round(sc['gt'], 4).tolist()}  "
              f"pairs {r['sun']['estimate'].get('pairs')}")
    for layer, e in r["shading_vs_gt"].items():
        print(f"{layer:18} mean est {e['mean_est']:.4f} gt {e['mean_gt']:.4f} bias {e['bias']:+.1%} "
              f"median rel err {e['median_rel_error']:.1%}")
    print(f"sky model {r['sky']['model']}, turbidity {r['sky']['turbidity']} (gt {r['turbidity_gt']})")
    print("timings (s): decompose " + f"{r['decompose_wall_s']:.2f} = " +
          ", ".join(f"{k[:-2]} {v:.2f}" for k, v in r["stage_s"].items()) + f"; eval {r['eval_wall_s']:.2f}; "
          f"relight {r['relight'] if isinstance(r['relight'], str) else round(r['relight']['wall_s'], 3)}")
    for s in r.get("sweep_rays", []):
        print(f"  rays {s['rays']:5d}: irradiance {s['irradiance_s']:.2f} s, vs GT: S_sky {s['sky_median_rel_error']:.2%}, "
              f"S_ind {s['indirect_median_rel_error']:.2%}; noise vs densest: S_sky {s['sky_noise_vs_densest']:.2%}, "
              f"S_ind {s['indirect_noise_vs_densest']:.2%}")


if __name__ == "__main__":
    main()
