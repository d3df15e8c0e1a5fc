#!/usr/bin/env python3
"""Relight speed (issue 6: one 1-megapixel view relit for a new sun in <= 50 ms on 2 cores).

Builds a ~1 MP copy of two views of a scene (camera intrinsics scaled, photos upsampled), runs
`sunshift decompose` on it, then times `Relighter.relight` for a sweep of new suns in-process, with
its parts (v' and the weights) and two baselines measured in the same run: a numpy recombination
R*(S_ind + S_sky + v*S_sun) of the same layers (what any implementation must at least do) and a
plain copy of the image (memory bandwidth). Timings are medians; compare them as ratios.

    /usr/bin/python3 bench/relight_speed.py [samples/courtyard] [--scale 3.6] [--suns 12] [--json out.json]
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
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
from sunshift import _native  # noqa: E402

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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default=os.path.join(ROOT, "samples", "courtyard"))
    ap.add_argument("--scale", type=float, default=3.6, help="image scale (3.6: 320x240 -> 1152x864, 1.0 MP)")
    ap.add_argument("--suns", type=int, default=12, help="new suns timed per view")
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--work", help="keep the scaled scene and its decomposition here and reuse them on the next "
                                   "run (default: a temporary folder, removed)")
    args = ap.parse_args()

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
            suns = []
            for k in range(args.suns):  # azimuth -60..+60 deg, elevation -10..+10 deg around the photo's sun
                f = k / max(args.suns - 1, 1)
                el = max(el0 + math.radians(-10 + 20 * f), math.radians(5))
                az = az0 + math.radians(-60 + 120 * f)
                suns.append((math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)))
            relighter.relight(suns[0])  # warm caches (first-touch pages, TBB threads)
            relight = statistics.median(median_ms(lambda s=s: relighter.relight(s), 3) for s in suns)
            relight_cpu = statistics.median(median_ms(lambda s=s: relighter.relight(s), 3, time.process_time) for s in suns)
            visibility = statistics.median(median_ms(lambda s=s: relighter.visibility(s), 3) for s in suns)
            weights = statistics.median(median_ms(lambda s=s: relighter.weights(s), 3) for s in suns)
            data, names = _native.read_channels(os.path.join(out, "layers", name + ".exr"))
            layer = {n: data[..., i] for i, n in enumerate(names)}
            rgb = lambda k: np.stack([layer[f"{k}.{c}"] for c in "RGB"], -1)
            R, S_sun, S_sky, S_ind = rgb("reflectance"), rgb("sun_shading"), rgb("sky_shading"), rgb("indirect_shading")
            V = layer["visibility.V"][..., None]
            numpy_recombine = median_ms(lambda: R * (S_ind + S_sky + V * S_sun), 5)
            copy = median_ms(lambda: R.copy(), 5)
            rows.append({"view": name, "width": size[0], "height": size[1], "megapixels": megapixels,
                         "relight_ms": relight, "relight_ms_per_mp": relight / megapixels,
                         "relight_cpu_ms": relight_cpu, "load_average_1min": os.getloadavg()[0],
                         "visibility_ms": visibility, "weights_ms": weights,
                         "baseline_numpy_recombine_ms": numpy_recombine, "baseline_copy_ms": copy,
                         "relight_over_numpy_recombine": relight / numpy_recombine if numpy_recombine > 0 else None})
        result = {"scene": args.scene, "scale": args.scale, "decompose_s": decompose_s, "views": rows,
                  "target_ms_per_mp": 50, "threads": os.cpu_count()}
        print(f"relight speed, {size[0]}x{size[1]} ({megapixels:.2f} MP), {args.suns} suns per view, "
              f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (decompose {decompose_s:.1f} s)")
        print(f"{'view':10} {'relight ms':>11} {'ms/MP':>7} {'cpu ms':>7} {'v-prime ms':>10} {'weights ms':>10} "
              f"{'numpy R*S ms':>12} {'copy ms':>8} {'relight/numpy':>13}")
        for row in rows:
            print(f"{row['view']:10} {row['relight_ms']:11.1f} {row['relight_ms_per_mp']:7.1f} {row['relight_cpu_ms']:7.1f} "
                  f"{row['visibility_ms']:10.1f} "
                  f"{row['weights_ms']:10.1f} {row['baseline_numpy_recombine_ms']:12.1f} {row['baseline_copy_ms']:8.1f} "
                  f"{row['relight_over_numpy_recombine']:13.2f}")
        if args.json:
            with open(args.json, "w") as f:
                json.dump(result, f, indent=2)
    finally:
        if not args.work:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
