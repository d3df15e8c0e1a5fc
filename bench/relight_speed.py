#!/usr/bin/env python3
"""Relight speed (issue 6: one 1-megapixel view relit for a new sun in <= 50 ms on 2 cores).

Builds a ~1 MP copy of two views of a scene (camera intrinsics scaled, photos upsampled), runs
`sunshift decompose` on it, then times, for a sweep of new suns in-process: the Python call the
Blender live relight makes (`Relighter.relight_with_visibility`, numpy out), its native phases
(`Relighter.relight_timings`: rays, morphology, blur, proxy blend, recombination, sky), what Python adds, and
the hand-over to Blender (`blender_pixels`), the live relight's whole native hand-over before and
after `Relighter.blender_images` (relit image, v' and S_sun' in Blender's pixel layout; before: numpy
arrays, S_sun' = sun_cosine * L_sun in numpy, blender_pixels per image), with two baselines measured
in the same run: a numpy
recombination R*(S_ind + S_sky + v*S_sun) of the same layers (what any implementation must at least
do) and a plain copy of the image (memory bandwidth). Wall and process-CPU times (all threads; on
a shared machine the CPU time says what a call costs when the cores are free) are medians;
compare them as ratios, and read the load average printed with them.

    /usr/bin/python3 bench/relight_speed.py [samples/courtyard] [--scale 3.6] [--suns 12] [--json out.json]
        [--work DIR] [--module DIR] [--moves az+70,el-15]

--module DIR imports the `sunshift` package from DIR (e.g. a copy of an older build, for a
before/after in one session; phases are skipped if that build has no relight_timings). --moves
times the given sun moves from the photographed sun instead of the sweep (az+70: azimuth turned
by 70 degrees, the proxy blend's weight alpha 0; el-15: elevation lowered by 15 degrees, alpha 1).
"""
import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_native = None  # imported in main(): --module chooses from where

CLI = os.path.join(ROOT, "build", "bin", "sunshift")
VIEWS = ("view_000", "view_003")


def scaled_scene(src, dst, scale):
    """A copy of `src` with VIEWS only, every camera's intrinsics and image scaled by `scale`."""
    os.makedirs(os.path.join(dst, "images"))
    os.makedirs(os.path.join(dst, "sparse"))
    shutil.copy(os.path.join(src, "proxy.ply"), dst)
    scene = json.load(open(os.path.join(src, "scene.json")))
    scene.pop("gt", None)
    gt_light = os.path.join(src, "gt", "lighting.json")
    if os.path.exists(gt_light):  # a speed bench: skip stage 4's search with the known colour
        scene["sun"]["color"] = json.load(open(gt_light))["sun_color"]
    json.dump(scene, open(os.path.join(dst, "scene.json"), "w"), indent=2)
    size = None
    with open(os.path.join(src, "sparse", "cameras.txt")) as f, open(os.path.join(dst, "sparse", "cameras.txt"), "w") as g:
        for line in f:
            if line.startswith("#") or not line.strip():
                g.write(line)
                continue
            cid, model, w, h, *params = line.split()
            if model not in ("PINHOLE", "SIMPLE_PINHOLE"):
                sys.exit(f"relight_speed: camera model {model} not supported by this bench")
            size = (round(int(w) * scale), round(int(h) * scale))
            sx, sy = size[0] / int(w), size[1] / int(h)
            p = [float(x) for x in params]
            p = [p[0] * sx, p[1] * sy, p[2] * sx, p[3] * sy] if model == "PINHOLE" else [p[0] * sx, p[1] * sx, p[2] * sy]
            g.write(" ".join([cid, model, str(size[0]), str(size[1])] + [repr(x) for x in p]) + "\n")
    with open(os.path.join(src, "sparse", "images.txt")) as f, open(os.path.join(dst, "sparse", "images.txt"), "w") as g:
        lines = [l for l in f if not l.startswith("#")]
        for i in range(0, len(lines) - 1, 2):
            if os.path.splitext(lines[i].split()[-1])[0] in VIEWS:
                g.write(lines[i])
                g.write("\n")
    for name in VIEWS:
        image, _ = _native.read_image(os.path.join(src, "images", name + ".exr"))
        h, w = image.shape[:2]
        ys = np.minimum((np.arange(size[1]) + 0.5) * h / size[1], h - 1).astype(int)
        xs = np.minimum((np.arange(size[0]) + 0.5) * w / size[0], w - 1).astype(int)
        _native.write_image(os.path.join(dst, "images", name + ".exr"), np.ascontiguousarray(image[ys][:, xs]))
    return size


def median_ms(fn, repeat, clock=time.perf_counter):
    """Median over `repeat` calls; clock=time.process_time gives CPU time of all threads, which
    says what a call costs when the shared machine's cores are free."""
    times = []
    for _ in range(repeat):
        t = clock()
        fn()
        times.append((clock() - t) * 1e3)
    return statistics.median(times)


PHASES = ("rays", "morphology", "blur", "proxy_blend", "visibility", "recombine", "sky", "total")


def timed(fn, clock_pairs):
    """Runs fn once; appends (wall ms, CPU ms) to clock_pairs; returns fn's result."""
    t, c = time.perf_counter(), time.process_time()
    result = fn()
    clock_pairs.append(((time.perf_counter() - t) * 1e3, (time.process_time() - c) * 1e3))
    return result


def medians(pairs):
    return statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)


def main():
    global _native
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default=os.path.join(ROOT, "samples", "courtyard"))
    ap.add_argument("--scale", type=float, default=3.6, help="image scale (3.6: 320x240 -> 1152x864, 1.0 MP)")
    ap.add_argument("--suns", type=int, default=12, help="new suns timed per view")
    ap.add_argument("--repeat", type=int, default=3, help="calls per sun and measurement")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--work", help="keep the scaled scene and its decomposition here and reuse them on the next "
                                   "run (default: a temporary folder, removed)")
    ap.add_argument("--module", default=os.path.join(ROOT, "blender_addon"),
                    help="folder holding the sunshift package to time (default: this tree's)")
    ap.add_argument("--moves", help="comma-separated sun moves from the photographed sun, each az<+-deg> or "
                                    "el<+-deg> (default: the sweep of --suns suns)")
    args = ap.parse_args()
    sys.path.insert(0, args.module)
    from sunshift import _native as native  # noqa: E402
    _native = native

    tmp = args.work or tempfile.mkdtemp(prefix="sunshift_relight_speed_")
    try:
        scene_dir, out = os.path.join(tmp, "scene"), os.path.join(tmp, "out")
        decompose_s = 0.0
        if args.work and os.path.exists(os.path.join(out, "lighting.json")):
            size = tuple(_native.read_image(os.path.join(scene_dir, "images", VIEWS[0] + ".exr"))[0].shape[1::-1])
        else:
            shutil.rmtree(scene_dir, ignore_errors=True)
            size = scaled_scene(args.scene, scene_dir, args.scale)
            t = time.perf_counter()
            r = subprocess.run([CLI, "-q", "decompose", scene_dir, "-o", out], capture_output=True, text=True)
            if r.returncode:
                sys.exit(f"relight_speed: decompose failed: {r.stderr.strip()}")
            decompose_s = time.perf_counter() - t
        megapixels = size[0] * size[1] / 1e6
        rows = []
        for name in VIEWS:
            relighter = _native.Relighter(out, name)
            base = np.array(relighter.sun_direction)
            el0 = math.asin(base[2])
            az0 = math.atan2(base[0], base[1])
            moves = []  # (d_azimuth, d_elevation) in degrees
            for move in (args.moves.split(",") if args.moves else []):
                kind, degrees = move.strip()[:2], move.strip()[2:]
                if kind not in ("az", "el"):
                    sys.exit(f"relight_speed: --moves {move!r}: expected az<degrees> or el<degrees>")
                moves.append((float(degrees), 0.0) if kind == "az" else (0.0, float(degrees)))
            for k in range(0 if moves else args.suns):  # azimuth -60..+60, elevation -10..+10 deg
                f = k / max(args.suns - 1, 1)
                moves.append((-60 + 120 * f, -10 + 20 * f))
            suns = []
            for d_az, d_el in moves:
                el = max(el0 + math.radians(d_el), math.radians(5))
                az = az0 + math.radians(d_az)
                suns.append((math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)))
            relighter.relight_with_visibility(suns[0])  # warm caches (first-touch pages, TBB threads)
            has_phases = hasattr(relighter, "relight_timings")
            has_pixels = hasattr(_native, "blender_pixels")
            has_images = hasattr(relighter, "blender_images")
            sun_color = np.asarray(relighter.sun_color, np.float32)

            def live_numpy(s):  # what the add-on's live relight did before blender_images
                relit, v = relighter.relight_with_visibility(s)
                return (_native.blender_pixels(relit), _native.blender_pixels(v),
                        _native.blender_pixels(relighter.sun_cosine(s)[..., None] * sun_color))
            calls, phases, handover, live_before, live_after = [], {k: [] for k in PHASES}, [], [], []
            for _ in range(args.repeat):
                for s in suns:  # interleaved, so that a burst of load hits every measurement alike
                    relit, v = timed(lambda: relighter.relight_with_visibility(s), calls)
                    if has_pixels:
                        timed(lambda: (_native.blender_pixels(relit), _native.blender_pixels(v)), handover)
                    if has_images:
                        before = timed(lambda: live_numpy(s), live_before)
                        after = timed(lambda: relighter.blender_images(s), live_after)
                        if not all(np.array_equal(a, b) for a, b in zip(before, after)):
                            sys.exit("relight_speed: blender_images differs from the numpy hand-over")
                    if has_phases:
                        t = relighter.relight_timings(s)
                        for k in PHASES:
                            if k in t:  # an older build may lack a phase
                                phases[k].append(t[k])
            data, names = _native.read_channels(os.path.join(out, "layers", name + ".exr"))
            layer = {n: data[..., i] for i, n in enumerate(names)}
            rgb = lambda k: np.stack([layer[f"{k}.{c}"] for c in "RGB"], -1)
            R, S_sun, S_sky, S_ind = rgb("reflectance"), rgb("sun_shading"), rgb("sky_shading"), rgb("indirect_shading")
            V = layer["visibility.V"][..., None]
            numpy_pairs, copy_pairs = [], []
            for _ in range(5 * args.repeat):
                timed(lambda: R * (S_ind + S_sky + V * S_sun), numpy_pairs)
                timed(lambda: R.copy(), copy_pairs)
            row = {"view": name, "width": size[0], "height": size[1], "megapixels": megapixels,
                   "load_average_1min": os.getloadavg()[0],
                   "python_call_ms": medians(calls), "blender_pixels_ms": medians(handover) if handover else None,
                   "baseline_numpy_recombine_ms": medians(numpy_pairs), "baseline_copy_ms": medians(copy_pairs),
                   "live_numpy_hand_over_ms": medians(live_before) if live_before else None,
                   "live_blender_images_ms": medians(live_after) if live_after else None}
            if has_phases:
                row["phases_ms"] = {k: medians(phases[k]) for k in PHASES if phases[k]}
                total = row["phases_ms"]["total"]
                row["python_overhead_ms"] = (row["python_call_ms"][0] - total[0], row["python_call_ms"][1] - total[1])
            row["call_over_numpy_recombine"] = row["python_call_ms"][0] / max(row["baseline_numpy_recombine_ms"][0], 1e-9)
            rows.append(row)
        result = {"scene": args.scene, "scale": args.scale, "decompose_s": decompose_s, "views": rows,
                  "moves": args.moves,
                  "module": args.module, "target_ms_per_mp": 50, "threads": os.cpu_count()}
        print(f"relight speed, {size[0]}x{size[1]} ({megapixels:.2f} MP), "
              f"{'moves ' + args.moves if args.moves else str(args.suns) + ' suns'} x {args.repeat} per view, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (decompose {decompose_s:.1f} s), "
              f"module {args.module}")
        print("wall / CPU ms (medians)")
        columns = (["python call"] + (list(rows[0]["phases_ms"]) + ["py overhead"] if rows[0].get("phases_ms") else [])
                   + ["to blender", "numpy R*S", "copy"] + (["live before", "live after"] if rows[0].get(
                       "live_blender_images_ms") else []))
        print(f"{'view':9}" + "".join(f"{c:>14}" for c in columns))
        for row in rows:
            cells = [row["python_call_ms"]]
            if row.get("phases_ms"):
                cells += list(row["phases_ms"].values()) + [row["python_overhead_ms"]]
            cells += [row["blender_pixels_ms"] or (float("nan"), float("nan")), row["baseline_numpy_recombine_ms"],
                      row["baseline_copy_ms"]]
            if row.get("live_blender_images_ms"):
                cells += [row["live_numpy_hand_over_ms"], row["live_blender_images_ms"]]
            print(f"{row['view']:9}" + "".join(f"{c[0]:7.1f}/{c[1]:<6.1f}" for c in cells))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(result, f, indent=2)
    finally:
        if not args.work:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
