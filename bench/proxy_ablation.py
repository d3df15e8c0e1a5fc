#!/usr/bin/env python3
"""Which part of the proxy's damage costs the shadow F1 (#5): one degradation component at a time.

    /usr/bin/python3 bench/proxy_ablation.py samples/courtyard [--variants L2,L2-crown-hull,...]
        [--keep DIR] [--proxy-cache DIR] [--json R.json] [--compact] [--cli build/bin/sunshift] [--list]
    /usr/bin/python3 bench/proxy_ablation.py SCENE --from-json R1.json,R2.json [--compact]

Each variant is a proxy level of samples/generate/degrade.py with entries of degrade.LEVELS replaced
(VARIANTS below: L2 with one component at its L1 value; L1 with one component at its L2 value; two
L2 combinations; and the controls, the same level with its holes and noise re-drawn by an rng salt).
The proxy is built by bench/proxy_ablation_blender.py, which patches degrade.LEVELS in its own
Blender process and runs `make_scene.py --only-proxy --from-scene SCENE --degradation N`'s code path
(samples/generate/ and the committed sample are not changed). The unpatched level of the scene's
own proxy is checked byte-for-byte against SCENE's proxy.ply (a mismatch is reported, not fatal).
Every variant is a scene folder built by bench/degradation.py's make_variant (images/ and gt/
symlinked, proxy.ply swapped), then `sunshift decompose` (CLI defaults) + `sunshift eval`, then
bench/f1_map.py --json for the FA / TERM / SUN false-shadow / false-light totals and its oracles.

Prints one markdown table, one column per variant: eval's shadow F1 (mean of per-view F1s),
precision, recall, per-view F1 of the views named by --views-of-interest (default the courtyard's
views 6-10, 0-based, where most of the gap is), reflectance LMSE (and proxy-only), relit linear
PSNR at every GT sun (sunshift), the FP / FN per f1_map zone, the FA / TERM / FA u TERM oracles and
the valid-pixel count (valid pixels follow the proxy's coverage: F1s of two variants are on
slightly different pixel sets). Caveat printed with the table: the degradation rng is seeded by
(seed, level); a patch that changes the hole count or the mesh's vertex count changes which noise
draw each vertex gets, so such a variant also re-draws the noise and the holes' places.

Too slow for CI: one Blender proxy build (seconds) and one decompose + eval (~12 s idle, several
times that under load) + f1_map (~5 s) per variant, run one after the other.
"""
import argparse
import filecmp
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
dg = None  # bench/degradation.py (make_variant, run_cli, read_json), imported in main: it needs the module

HELPER = os.path.join(HERE, "proxy_ablation_blender.py")
F1_MAP = os.path.join(HERE, "f1_map.py")
RINGS = ("thin", "r0", "r1", "r23", "far")  # bench/f1_map.py's GT-boundary classes
PYTHON = "/usr/bin/python3"  # the module is built for the system python (TOOLCHAIN.md)

# name -> (level, patch of degrade.LEVELS[level], rng salt or None, what it isolates); L1 / L2 values
# from degrade.py. The redraws are the control: L2 itself with other holes and another noise draw.
VARIANTS = {
    "L2": (2, {}, None, "the bundled level, unpatched"),
    "L2-redraw-1": (2, {}, 1, "L2, holes and noise re-drawn (rng salt 1)"),
    "L2-redraw-2": (2, {}, 2, "L2, holes and noise re-drawn (rng salt 2)"),
    "L2-redraw-3": (2, {}, 3, "L2, holes and noise re-drawn (rng salt 3)"),
    "L2-redraw-4": (2, {}, 4, "L2, holes and noise re-drawn (rng salt 4)"),
    "L2-crown-hull": (2, {"crown": "hull"}, None, "crown convex hull instead of one sphere"),
    "L2-voxel-0.04": (2, {"voxel": 0.04}, None, "remesh voxel 4 cm instead of 8"),
    "L2-inflate-0.01": (2, {"inflate": 0.01}, None, "inflation 1 cm instead of 3"),
    "L2-defat": (2, {"voxel": 0.04, "inflate": 0.01}, None, "voxel 4 cm and inflation 1 cm (thin parts de-fattened)"),
    "L2-sigma-0.01": (2, {"sigma": 0.01}, None, "normal noise 1 cm instead of 2"),
    "L2-sigma-0": (2, {"sigma": 0.0}, None, "no vertex noise"),
    "L2-sigma-0.01-redraw-1": (2, {"sigma": 0.01}, 1, "L2-sigma-0.01 on L2-redraw-1's draw (paired control)"),
    "L2-sigma-0.01-redraw-2": (2, {"sigma": 0.01}, 2, "L2-sigma-0.01 on L2-redraw-2's draw (paired control)"),
    "L2-hull-voxel-0.04": (2, {"crown": "hull", "voxel": 0.04}, None, "crown hull and 4 cm voxel together"),
    "L2-hull-defat": (2, {"crown": "hull", "voxel": 0.04, "inflate": 0.01}, None,
                      "crown hull, 4 cm voxel, 1 cm inflation (L1 but for noise, holes, poles)"),
    "L2-holes-L1": (2, {"holes": [2, 0.4, 0.8]}, None, "2 holes of 0.4-0.8 m instead of 4 of 0.5-1.2"),
    "L2-poles-kept": (2, {"drop": []}, None, "poles kept"),
    "L1": (1, {}, None, "level 1, unpatched"),
    "L1-redraw-1": (1, {}, 1, "L1, holes and noise re-drawn (rng salt 1)"),
    "L1-crown-sphere": (1, {"crown": "sphere"}, None, "level 1 with L2's crown sphere"),
    "L1-voxel-0.08": (1, {"voxel": 0.08}, None, "level 1 with L2's 8 cm voxel"),
    "L1-inflate-0.03": (1, {"inflate": 0.03}, None, "level 1 with L2's 3 cm inflation"),
    "L1-sigma-0.02": (1, {"sigma": 0.02}, None, "level 1 with L2's 2 cm noise"),
    "L1-holes-L2": (1, {"holes": [4, 0.5, 1.2]}, None, "level 1 with L2's 4 holes of 0.5-1.2 m"),
    "L1-poles-dropped": (1, {"drop": ["pole"]}, None, "level 1 with the poles dropped"),
    "L0": (0, {}, None, "exact geometry"),
}



def fail(msg):
    sys.exit(f"bench/proxy_ablation: {msg}")


def build_proxy(scene_dir, name, cache):
    """proxy.ply of variant `name` in cache/proxy_<name>/ (reused when present)."""
    level, patch, salt, _ = VARIANTS[name]
    out = os.path.join(cache, f"proxy_{name}")
    path = os.path.join(out, "proxy.ply")
    if os.path.exists(path):
        return path
    return dg.blender_proxy(HELPER, scene_dir, level, out, f"variant {name} (patch {patch})",
                            ["--patch", json.dumps(patch), *(["--rng-salt", str(salt)] if salt is not None else [])])


def ply_counts(path):
    """(vertices, faces) from a PLY header."""
    nv = nf = None
    with open(path, "rb") as fh:
        for raw in fh:
            line = raw.decode("ascii", "replace").strip()
            if line.startswith("element vertex"):
                nv = int(line.split()[-1])
            elif line.startswith("element face"):
                nf = int(line.split()[-1])
            elif line == "end_header":
                break
    return nv, nf


def f1_map(scene_dir, out):
    path = os.path.join(out, "f1_map.json")
    r = subprocess.run([PYTHON, F1_MAP, scene_dir, out, "--eval-json", os.path.join(out, "eval.json"),
                        "--json", path], capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"f1_map.py on {out} failed (exit {r.returncode}): {r.stderr.strip()[-800:]}")
    check = next((l for l in r.stdout.splitlines() if l.startswith("check against eval")), "")
    if "MISMATCH" in check:
        fail(f"f1_map.py on {out} disagrees with eval: {check}")
    return dg.read_json(path)


def run_one(cli, scene_dir, name, proxy, work):
    variant = os.path.join(work, name)
    out = variant + "_out"
    dg.make_variant(scene_dir, variant, proxy, 1)
    t = time.perf_counter()
    dg.run_cli(cli, "decompose", variant, "-o", out)
    wall = time.perf_counter() - t
    dg.run_cli(cli, "eval", variant, out, "--json", os.path.join(out, "eval.json"))
    report = dg.read_json(os.path.join(out, "eval.json"))
    fm = f1_map(variant, out)
    return {"proxy": proxy, "proxy_counts": ply_counts(proxy), "summary": report["summary"],
            "per_view": [{"name": v["name"], "f1": v["shadow"]["f1"]["sunshift"], "valid_pixels": v["valid_pixels"]}
                         for v in report["views"]],
            "relit_tags": report.get("relit_tags", []), "cells": fm["cells"], "oracles": fm["oracles"],
            # false light whose GT sun shading is 0 (attached in GT: facing away or exactly grazing) / cast
            "fn_attached_cast": [sum(fm[f"kind_{r}"][i] for r in RINGS) for i in (0, 1)],
            "decompose_wall_s": wall}


def zone_totals(cells):
    """{zone: (FP, FN)} summed over f1_map's GT-boundary classes."""
    out = {}
    for key, (fp, fn, _) in cells.items():
        z = key.split("/")[0]
        a = out.setdefault(z, [0, 0])
        a[0] += fp
        a[1] += fn
    return out


def oracle(r, name):
    """eval F1 of f1_map's oracle `name` (GT v put on that pixel set)."""
    if name not in r["oracles"]:
        fail(f"bench/f1_map.py reports no oracle {name!r} (renamed?)")
    return r["oracles"][name]["f1"]


def cell(v):
    return v if isinstance(v, str) else dg.cell(v)


def rows_of(r, views_of_interest):
    s = r["summary"]
    rows = [("shadow F1", s["shadow"]["f1"]["sunshift"]), ("precision", s["shadow"]["precision"]["sunshift"]),
            ("recall", s["shadow"]["recall"]["sunshift"]), ("proxy-only F1", s["shadow"]["f1"]["proxy_only"])]
    pv = r["per_view"]
    for i in views_of_interest:
        rows.append((f"F1 view {i} ({pv[i]['name']})", pv[i]["f1"]))
    rows.append((f"mean F1 views {','.join(map(str, views_of_interest))}",
                 sum(pv[i]["f1"] for i in views_of_interest) / len(views_of_interest)))
    rows += [("reflectance LMSE", s["reflectance"]["lmse"]["sunshift"]),
             ("reflectance LMSE proxy-only", s["reflectance"]["lmse"]["proxy_only"])]
    for tag in r["relit_tags"]:
        rows.append((f"relit PSNR {tag}", s["relit"][tag]["psnr_linear"]["sunshift"]))
    for tag in r["relit_tags"]:
        f = s["relit"][tag].get("shadow_f1")
        if f:
            rows.append((f"relit shadow F1 {tag} (proxy-only)", f"{f['sunshift']:.3f} ({f['proxy_only']:.3f})"))
    z = zone_totals(r["cells"])
    for zone in ("FA", "TERM", "SUN"):
        fp, fn = z.get(zone, (0, 0))
        rows.append((f"{zone} FP / FN", f"{fp} / {fn}"))
    tot = [sum(v[k] for v in z.values()) for k in (0, 1)]
    rows.append(("total FP / FN", f"{tot[0]} / {tot[1]}"))
    if "fn_attached_cast" in r:
        rows.append(("FN attached in GT / cast", "%d / %d" % tuple(r["fn_attached_cast"])))
    for label, name in (("oracle thin", "thin GT structures (< 3 px)"), ("oracle FA", "facing away (FA)"),
                        ("oracle TERM", "terminator, sun-facing <= 9 px (TERM)"), ("oracle FA u TERM", "FA u TERM")):
        rows.append((label, oracle(r, name)))
    rows.append(("valid px (sum over views)", sum(v["valid_pixels"] for v in pv)))
    rows.append(("proxy vertices / triangles", "%d / %d" % tuple(r["proxy_counts"])))
    rows.append(("decompose wall s", r["decompose_wall_s"]))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", help="the generated scene folder (not needed with --list / --from-json)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names (--list shows them)")
    ap.add_argument("--views-of-interest", default="6,7,8,9,10", help="0-based view indices shown one by one")
    ap.add_argument("--cli", default=os.environ.get("SUNSHIFT_CLI", os.path.join(ROOT, "build", "bin", "sunshift")))
    ap.add_argument("--json", help="write all results here")
    ap.add_argument("--keep", help="build proxies, variants and outputs in this (new) folder and keep them")
    ap.add_argument("--proxy-cache", help="build / reuse the variants' proxies in this folder (proxy_<name>/proxy.ply)")
    ap.add_argument("--compact", action="store_true", help="one row per variant (the headline figures) instead")
    ap.add_argument("--from-json", help="print the table of earlier --json reports (comma-separated) and exit")
    ap.add_argument("--list", action="store_true", help="print the variants and exit")
    args = ap.parse_args()
    global dg
    try:
        import degradation as dg
    except ImportError as e:
        fail(f"bench/degradation.py does not import ({e}): run with /usr/bin/python3 after bash scripts/build.sh")
    if args.list:
        for k, (level, patch, salt, what) in VARIANTS.items():
            print(f"{k:18s} level {level} patch {json.dumps(patch):34s} salt {salt}  {what}")
        return
    try:
        voi = [int(x) for x in args.views_of_interest.split(",") if x.strip()]
    except ValueError:
        fail(f"--views-of-interest {args.views_of_interest!r}: expected comma-separated integers")
    if args.from_json:
        results = {}
        for path in args.from_json.split(","):
            results.update(dg.read_json(path)["variants"])
        names = [n for n in VARIANTS if n in results] + [n for n in results if n not in VARIANTS]
        (print_compact if args.compact else print_table)(results, names, voi)
        return
    if not args.scene:
        fail("a SCENE folder is required (e.g. samples/courtyard)")
    scene_dir = os.path.abspath(args.scene)
    if not os.path.isfile(os.path.join(scene_dir, "scene.json")):
        fail(f"{args.scene}: no scene.json")
    names = [x.strip() for x in args.variants.split(",") if x.strip()]
    for n in names:
        if n not in VARIANTS:
            fail(f"--variants: unknown variant {n!r} (known: {', '.join(VARIANTS)})")
    if not names:
        fail("--variants: no variant given")
    if not os.path.exists(args.cli):
        fail(f"sunshift CLI not found at {args.cli} (build it: bash scripts/build.sh)")
    own = dg.scene_level(scene_dir)
    own_proxy = os.path.join(scene_dir, dg.read_json(os.path.join(scene_dir, "scene.json"))["proxy"])

    work = args.keep or tempfile.mkdtemp(prefix="sunshift_proxy_ablation_")
    if args.keep:
        os.makedirs(work)  # refuses an existing folder: nothing of the user's is overwritten
    results, notes = {}, []
    try:
        cache = args.proxy_cache or work
        os.makedirs(cache, exist_ok=True)
        proxies = {n: build_proxy(scene_dir, n, cache) for n in names}  # all Blender work first
        for n in names:
            level, patch, salt, _ = VARIANTS[n]
            if level == own and not patch and salt is None:
                same = filecmp.cmp(proxies[n], own_proxy, shallow=False)
                notes.append(f"{n}: rebuilt proxy {'is byte-identical to' if same else 'DIFFERS from'} {own_proxy}")
        for n in names:
            print(f"[proxy_ablation] {n}: level {VARIANTS[n][0]} patch {VARIANTS[n][1]}", file=sys.stderr, flush=True)
            results[n] = run_one(args.cli, scene_dir, n, proxies[n], work)
            for k in range(len(voi)):
                if voi[k] >= len(results[n]["per_view"]):
                    fail(f"--views-of-interest: view {voi[k]} out of range ({len(results[n]['per_view'])} views)")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)

    print(f"scene {args.scene} (its own proxy level: {own})\n")
    for line in notes:
        print(line)
    (print_compact if args.compact else print_table)(results, names, voi)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"scene": args.scene, "own_level": own, "notes": notes,
                       "variants": {n: dict(results[n], level=VARIANTS[n][0], patch=VARIANTS[n][1], rng_salt=VARIANTS[n][2])
                                    for n in names}}, fh, indent=1)


def print_compact(results, names, voi):
    """Markdown: one row per variant, its headline figures."""
    tags = results[names[0]]["relit_tags"]
    print(f"\n| variant | F1 | P | R | F1 v{voi[0]}-{voi[-1]} | proxy-only F1 | refl. LMSE | relit PSNR {' / '.join(tags)} "
          "| FP (FA/TERM/SUN) | FN (FA/TERM/SUN) | FN attached in GT / cast |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in names:
        r = results[n]
        s, sh = r["summary"], r["summary"]["shadow"]
        z = zone_totals(r["cells"])
        fp = [z.get(k, [0, 0])[0] for k in ("FA", "TERM", "SUN")]
        fn = [z.get(k, [0, 0])[1] for k in ("FA", "TERM", "SUN")]
        fa = "%d / %d" % tuple(r["fn_attached_cast"]) if "fn_attached_cast" in r else ""
        views = sum(r["per_view"][i]["f1"] for i in voi) / len(voi)
        print(f"| {n} | {sh['f1']['sunshift']:.4f} | {sh['precision']['sunshift']:.4f} | {sh['recall']['sunshift']:.4f} "
              f"| {views:.4f} | {sh['f1']['proxy_only']:.4f} | {s['reflectance']['lmse']['sunshift']:.4f} | "
              + " / ".join(f"{s['relit'][t]['psnr_linear']['sunshift']:.2f}" for t in tags)
              + f" | {sum(fp)} ({'/'.join(map(str, fp))}) | {sum(fn)} ({'/'.join(map(str, fn))}) | {fa} |")


def print_table(results, names, voi):
    """Markdown: one row per figure, one column per variant."""
    cols = [dict(rows_of(results[n], voi)) for n in names]
    labels = []
    for n in names:
        labels += [label for label, _ in rows_of(results[n], voi) if label not in labels]
    print("\n| figure | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for label in labels:
        print(f"| {label} | " + " | ".join(cell(c.get(label)) for c in cols) + " |")
    print("\nvariants: " + "; ".join(f"{n} = {VARIANTS[n][3] if n in VARIANTS else '?'}" for n in names))
    print("caveat: the rng is seeded by (seed, level); a patch that changes the hole count or the vertex count "
          "(voxel, inflate, crown, poles, holes) also re-draws the noise and the holes' places.")


if __name__ == "__main__":
    main()
