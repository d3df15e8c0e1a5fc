#!/usr/bin/env python3
"""Accuracy against the proxy's damage and the number of views (thesis 5.5), as markdown tables.

    /usr/bin/python3 bench/degradation.py samples/courtyard [--levels 0,1,2,3] [--subsets half,quarter]
        [--subset-level 2] [--rays 256] [--json R.json] [--keep DIR]

Builds one scene variant per row in a temporary folder (images/ and gt/ symlinked, scene.json and
sparse/cameras.txt, points3D.txt copied): proxy degradation levels 0-3 with all the views, then the
views of --subset-level thinned to every 2nd (half) and every 4th (quarter) image of
sparse/images.txt. A level other than the scene's own is rebuilt without rendering by
`make_scene.py --only-proxy --from-scene SCENE` (Blender, seconds); the scene's own level uses its
proxy.ply. Each variant gets `sunshift decompose` + `sunshift eval`, and stages 1-4 once more
through the module for the per-vertex S_sky / S_ind against the GT layers sampled at the vertices
(bench/lighting.py's `gt_at_vertices` / `compare`, estimated environment map).

Prints per variant: shadow F1, reflectance and shading LMSE, relit linear PSNR per GT sun (sunshift,
proxy-only and identity baselines, GT-layer bound) and the relit shadow F1 against the GT new
visibility (where the scene has gt/relit/<tag>/<view>/), sun colour error and angle, turbidity (and GT),
per-vertex S_sky / S_ind bias, decompose wall time. Fewer views score fewer views: a view subset is
also scored on the same views from the all-views run at its level ("same views, all-view run"),
which separates "fewer views to decompose from" from "other views to score". Valid pixels (eval's:
proxy-covered, non-sky, unclipped) change with the proxy, so their mean count is printed too.

Too slow for CI (one decompose per variant, ~1 min each on the bundled scene); times are wall
times on a shared machine: compare them as ratios within one run. `--levels ""` runs no level
variant (only the view subsets of the scene's own proxy; needs no Blender).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sunshift import _native  # noqa: E402
from lighting import compare, gt_at_vertices  # noqa: E402  (bench/lighting.py)

MAKE_SCENE = os.path.join(ROOT, "samples", "generate", "make_scene.py")
SUBSET_STEP = {"all": 1, "half": 2, "quarter": 4}


def fail(msg):
    sys.exit(f"bench/degradation: {msg}")


def run_cli(cli, *args):
    r = subprocess.run([cli, "-q", *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"sunshift {args[0]} {args[1]} failed (exit {r.returncode}): {r.stderr.strip()}")
    return r


def read_json(path):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")


def scene_level(scene_dir):
    """The proxy level recorded by the generator (gt/validation.json), or None."""
    path = os.path.join(scene_dir, "gt", "validation.json")
    if not os.path.exists(path):
        return None
    return int(read_json(path).get("proxy", {}).get("level"))


def colmap_images(path):
    """images.txt as (comment lines, [(pose line, points line)]); COLMAP text: two lines per image."""
    try:
        with open(path) as fh:
            lines = fh.read().split("\n")
    except OSError as e:
        fail(f"{path}: {e}")
    if lines and lines[-1] == "":
        lines.pop()
    head = [l for l in lines if l.startswith("#")]
    body = [l for l in lines if not l.startswith("#")]
    if len(body) % 2:
        body.append("")  # the last image may end without its (empty) POINTS2D line
    return head, [(body[i], body[i + 1]) for i in range(0, len(body), 2)]


def blender_proxy(script, scene_dir, level, out, what, extra=()):
    """Run `script` (make_scene.py or a patching wrapper of it) with `extra` arguments and
    `--only-proxy --from-scene scene_dir --degradation level --out out` in background Blender;
    return out/proxy.ply. `what` names the proxy in the error message."""
    path = os.path.join(out, "proxy.ply")
    blender = shutil.which("blender")
    if not blender:
        fail(f"{what} needs Blender to build its proxy and no `blender` is on PATH")
    r = subprocess.run([blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script, "--",
                        *extra, "--only-proxy", "--from-scene", scene_dir, "--degradation", str(level), "--out", out],
                       capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(path):
        fail(f"proxy of {what} ({os.path.basename(script)} --degradation {level}) failed: "
             f"{(r.stderr + r.stdout).strip()[-800:]}")
    return path


def make_proxy(scene_dir, level, cache):
    """proxy.ply of `scene_dir` at `level`: cached in `cache`, built by make_scene.py --only-proxy."""
    out = os.path.join(cache, f"proxy_level{level}")
    path = os.path.join(out, "proxy.ply")
    if os.path.exists(path):
        return path
    return blender_proxy(MAKE_SCENE, scene_dir, level, out, f"level {level}")


def make_variant(scene_dir, dst, proxy_path, step):
    """A scene folder at `dst` sharing images/ and gt/ with `scene_dir`, with `proxy_path` as its
    proxy and every `step`-th image of sparse/images.txt. Returns the view names kept."""
    doc = read_json(os.path.join(scene_dir, "scene.json"))
    os.makedirs(os.path.join(dst, "sparse"))
    for key in ("images", "gt"):
        os.symlink(os.path.abspath(os.path.join(scene_dir, doc[key])), os.path.join(dst, key))
    sparse = os.path.join(scene_dir, doc["colmap"])
    for f in ("cameras.txt", "points3D.txt"):
        if os.path.exists(os.path.join(sparse, f)):
            shutil.copyfile(os.path.join(sparse, f), os.path.join(dst, "sparse", f))
    head, images = colmap_images(os.path.join(sparse, "images.txt"))
    kept = images[::step]
    if not kept:
        fail(f"{sparse}/images.txt lists no image")
    with open(os.path.join(dst, "sparse", "images.txt"), "w") as fh:
        fh.write("\n".join([l for l in head if not l.startswith("# Number of images")] +
                           [line for pair in kept for line in pair]) + "\n")
    shutil.copyfile(proxy_path, os.path.join(dst, "proxy.ply"))
    doc.update({"images": "images", "gt": "gt", "colmap": "sparse", "proxy": "proxy.ply"})
    with open(os.path.join(dst, "scene.json"), "w") as fh:
        json.dump(doc, fh, indent=2)
    return [os.path.splitext(pose.split()[-1])[0] for pose, _ in kept]


def vertex_bias(variant, rays):
    """Per-vertex S_sky / S_ind of stages 1-4 (estimated env map) against the GT layers at the
    vertices: bias (Σest/ΣGT − 1) and spread per channel, as bench/lighting.py reports them."""
    scene = _native.load_scene(variant)
    r = _native.vertex_lighting(scene, rays)
    gt = gt_at_vertices(scene, r["view_samples"], r["normals"].shape[0])
    out = {}
    for layer in ("sky_shading", "indirect_shading"):
        ok = np.all(np.isfinite(gt[layer]), 1) & np.all(gt[layer] > 1e-3, 1)
        # No vertex seen with a GT value (e.g. a proxy whose vertices no view samples): no figure.
        out[layer] = compare(np.asarray(r[layer], np.float64), gt[layer], 1e-3) if ok.any() else {"vertices": 0}
    return out


def mean_over(views, names, path):
    """Mean of the per-view figure at `path` (keys) over the views in `names`; strings stay strings."""
    values = []
    for v in views:
        if v["name"] not in names:
            continue
        node = v
        for k in path:
            node = node[k]
        values.append(node)
    if not values or any(not isinstance(x, (int, float)) for x in values):
        return values[0] if values else None
    return float(np.mean(values))


def run_variant(cli, variant, out, rays, names):
    t = time.perf_counter()
    run_cli(cli, "decompose", variant, "-o", out, "--rays", rays)
    wall = time.perf_counter() - t
    run_cli(cli, "eval", variant, out, "--json", os.path.join(out, "eval.json"))
    report = read_json(os.path.join(out, "eval.json"))
    lighting = read_json(os.path.join(out, "lighting.json"))
    return {"views": names, "decompose_wall_s": wall, "stage_s": lighting.get("timings"),
            "sky": lighting.get("sky"), "sun": lighting.get("sun"), "summary": report["summary"],
            "sun_color": report.get("sun_color"), "per_view": report["views"],
            "relit_tags": report.get("relit_tags", []), "vertices": vertex_bias(variant, rays)}


FIGURES = [("shadow F1", ("shadow", "f1")), ("reflectance LMSE", ("reflectance", "lmse")),
           ("shading LMSE", ("shading", "lmse"))]
METHODS = [("sunshift", "sunshift"), ("proxy-only", "proxy_only"), ("identity", "identity")]


def rows_of(result, tags):
    """(label, value) rows of one variant, in table order."""
    s = result["summary"]
    rows = []
    for label, path in FIGURES:
        for mname, m in METHODS:
            node = s
            for k in path:
                node = node[k]
            rows.append((f"{label}, {mname}", node.get(m)))
    for tag in tags:
        node = s.get("relit", {}).get(tag, {}).get("psnr_linear", {})
        for mname, m in METHODS + [("GT-layer bound", "gt_layers")]:
            rows.append((f"relit PSNR {tag}, {mname}", node.get(m)))
    for tag in tags:  # the moved shadows against the GT new visibility; identity = unmoved GT shadows
        node = s.get("relit", {}).get(tag, {}).get("shadow_f1", {})
        for mname, m in METHODS:
            rows.append((f"relit shadow F1 {tag}, {mname}", node.get(m)))
    sc = result.get("sun_color") or {}
    rows.append(("sun colour error %", 100 * sc["relative_error"]["sunshift"] if sc else None))
    rows.append(("sun colour angle °", sc["angle_deg"]["sunshift"] if sc else None))
    sky = result.get("sky") or {}
    rows.append(("turbidity (GT " + str(result.get("turbidity_gt")) + ")", sky.get("turbidity")))
    for layer, short in (("sky_shading", "S_sky"), ("indirect_shading", "S_ind")):
        v = result["vertices"][layer]
        lum = [0.2126, 0.7152, 0.0722]
        rows.append((f"per-vertex {short} bias % (lum)", 100 * float(np.dot(v["bias"], lum)) if v["vertices"] else None))
        rows.append((f"per-vertex {short} spread % (lum)", 100 * float(np.dot(v["spread"], lum)) if v["vertices"] else None))
    rows.append(("valid pixels per view", mean_over(result["per_view"], set(result["views"]), ("valid_pixels",))))
    rows.append(("decompose wall s", result["decompose_wall_s"]))
    return rows


def restricted(result_all, names, tags):
    """The all-views run's per-view figures averaged over `names` (the subset's own views)."""
    pv = result_all["per_view"]
    rows = []
    for label, path in FIGURES:
        for mname, m in METHODS:
            rows.append((f"{label}, {mname}", mean_over(pv, names, path + (m,))))
    for tag in tags:
        for mname, m in METHODS + [("GT-layer bound", "gt_layers")]:
            rows.append((f"relit PSNR {tag}, {mname}", mean_over(pv, names, ("relit", tag, "psnr_linear", m))))
    for tag in tags:
        if all("shadow_f1" in v.get("relit", {}).get(tag, {}) for v in pv):
            for mname, m in METHODS:
                rows.append((f"relit shadow F1 {tag}, {mname}", mean_over(pv, names, ("relit", tag, "shadow_f1", m))))
    rows.append(("valid pixels per view", mean_over(pv, names, ("valid_pixels",))))
    return dict(rows)


def cell(v):
    if v is None:
        return ""
    if isinstance(v, str):
        return v.split(" ")[0]  # "pending (why)" / "missing": the word; the why is in --json
    if not math.isfinite(v):
        return str(v)
    a = abs(v)
    return f"{v:.0f}" if a >= 1000 else f"{v:.2f}" if a >= 10 else f"{v:.3f}" if a >= 0.1 else f"{v:.4f}"


def print_table(columns, tags):
    """Markdown: one row per figure, one column per variant."""
    labels = [label for label, _ in columns[0][1]]
    print("| figure | " + " | ".join(name for name, _ in columns) + " |")
    print("|---|" + "---|" * len(columns))
    for label in labels:
        values = [dict(rows).get(label) for _, rows in columns]
        if all(v is None for v in values):
            continue
        print(f"| {label} | " + " | ".join(cell(v) for v in values) + " |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--levels", default="0,1,2,3", help="proxy levels run with all views (comma-separated; '' none)")
    ap.add_argument("--subsets", default="half,quarter", help="view subsets run at --subset-level ('' none)")
    ap.add_argument("--subset-level", type=int, help="proxy level of the view subsets (default: the scene's own)")
    ap.add_argument("--rays", type=int, default=256)
    ap.add_argument("--cli", default=os.environ.get("SUNSHIFT_CLI", os.path.join(ROOT, "build", "bin", "sunshift")))
    ap.add_argument("--json", help="write all results here")
    ap.add_argument("--keep", help="build the variants and outputs in this (new) folder and keep them")
    args = ap.parse_args()
    scene_dir = os.path.abspath(args.scene)
    if not os.path.isfile(os.path.join(scene_dir, "scene.json")):
        fail(f"{args.scene}: no scene.json")
    if not os.path.exists(args.cli):
        fail(f"sunshift CLI not found at {args.cli} (build it: bash scripts/build.sh)")
    own = scene_level(scene_dir)
    try:
        levels = [int(x) for x in args.levels.split(",") if x.strip()]
    except ValueError:
        fail(f"--levels {args.levels!r}: expected comma-separated integers 0-3")
    subsets = [x.strip() for x in args.subsets.split(",") if x.strip()]
    for s in subsets:
        if s not in SUBSET_STEP:
            fail(f"--subsets: unknown subset {s!r} (all, half, quarter)")
    if any(l not in (0, 1, 2, 3) for l in levels):
        fail(f"--levels {args.levels!r}: levels are 0-3")
    subset_level = args.subset_level if args.subset_level is not None else own
    if (levels and levels != [own] or subset_level != own) and own is None:
        fail(f"{args.scene} records no proxy level (gt/validation.json): only its own proxy can be run "
             "(--levels '' --subsets ...)")
    # (level, subset) in run order; the subsets also need their level's all-views run for comparison.
    variants = [(l, "all") for l in levels]
    if subsets and (subset_level, "all") not in variants:
        variants.append((subset_level, "all"))
    variants += [(subset_level, s) for s in subsets if s != "all"]

    work = args.keep or tempfile.mkdtemp(prefix="sunshift_degradation_")
    if args.keep:
        os.makedirs(work)  # refuses an existing folder: nothing of the user's is overwritten
    gt_turbidity = read_json(os.path.join(scene_dir, "gt", "lighting.json")).get("turbidity") \
        if os.path.exists(os.path.join(scene_dir, "gt", "lighting.json")) else None
    results = {}
    try:
        for level, subset in variants:
            key = f"L{level if level is not None else 'own'} {subset}"
            proxy = (os.path.join(scene_dir, read_json(os.path.join(scene_dir, "scene.json"))["proxy"])
                     if level == own else make_proxy(scene_dir, level, work))
            variant = os.path.join(work, key.replace(" ", "_"))
            names = make_variant(scene_dir, variant, proxy, SUBSET_STEP[subset])
            print(f"[degradation] {key}: {len(names)} views, proxy {os.path.relpath(proxy, work) if proxy.startswith(work) else proxy}",
                  file=sys.stderr, flush=True)
            r = run_variant(args.cli, variant, variant + "_out", args.rays, names)
            r["turbidity_gt"] = gt_turbidity
            r["level"], r["subset"] = level, subset
            results[key] = r
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)

    tags = next(iter(results.values()))["relit_tags"]
    print(f"scene {args.scene} (its own proxy level: {own}), rays {args.rays}\n")
    level_cols = [(k, rows_of(r, tags)) for k, r in results.items() if r["subset"] == "all" and r["level"] in levels]
    if level_cols:
        print("Proxy degradation, all views:\n")
        print_table(level_cols, tags)
        print()
    if subsets:
        base = f"L{subset_level if subset_level is not None else 'own'} all"
        cols = [(base, rows_of(results[base], tags))]
        for s in subsets:
            if s == "all":
                continue
            k = f"L{subset_level if subset_level is not None else 'own'} {s}"
            cols.append((f"{k} ({len(results[k]['views'])} views)", rows_of(results[k], tags)))
            same = restricted(results[base], set(results[k]["views"]), tags)
            cols.append(("same views, all-view run", list(same.items())))
        print(f"Views at proxy level {subset_level if subset_level is not None else '(the scene own)'}:\n")
        print_table(cols, tags)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"scene": args.scene, "own_level": own, "rays": args.rays, "variants": results}, fh, indent=2)


if __name__ == "__main__":
    main()
