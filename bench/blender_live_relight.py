"""Live relight inside Blender: what one turn of the Sun lamp costs the add-on, images included.

Runs in Blender (background mode) on a decomposition (e.g. bench/relight_speed.py's 1-MP one, kept
with --work): loads its layers, builds the compositor (so that v' and S_sun' are fed too, as in a
live session), then times for a sweep of suns, interleaved in one run, the add-on's
`relight.relight_active_view` (one `Relighter.blender_images` call, three `Image.pixels.foreach_set`)
against the hand-over it replaced (numpy arrays from `relight_with_visibility` and `sun_cosine`,
S_sun' multiplied in numpy, `blender_pixels` per image, the colour space set on every image, which
frees its pixel buffer, then the same foreach_set), and checks that both leave the same pixels in
Blender. Wall and process-CPU medians; compare them as ratios.

    blender -b --factory-startup --python-exit-code 1 --python bench/blender_live_relight.py -- \\
        OUT VIEW [--suns 12] [--repeat 3] [--json R.json]
"""
import argparse
import json
import math
import os
import sys

import addon_utils
import bpy
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "blender_addon"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from relight_speed import medians, timed  # noqa: E402  (wall and CPU ms, the same clocks)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("view")
    ap.add_argument("--suns", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args(sys.argv[sys.argv.index("--") + 1:])
    if addon_utils.enable("sunshift", default_set=True, handle_error=None) is None:
        sys.exit("blender_live_relight: cannot enable the sunshift add-on from " + os.path.join(ROOT, "blender_addon"))
    from sunshift import compositor, native, relight  # noqa: E402

    scene = bpy.context.scene
    settings = scene.sunshift
    settings.output_path = os.path.abspath(args.out)
    assert bpy.ops.sunshift.load_layers() == {"FINISHED"}, settings.status
    settings.view = args.view
    assert bpy.ops.sunshift.build_compositor() == {"FINISHED"}, settings.status
    r = relight.relighter(settings.decomposed_path, args.view)
    sun_color = np.asarray(r.sun_color, dtype=np.float32)
    r_native = native.load()

    def old_float_image(name, array):  # relight.float_image at c6822af: numpy in, the colour space set every time
        image = bpy.data.images.get(name)
        if image is not None:
            image.colorspace_settings.name = "Non-Color"  # frees the pixel buffer, as it did before
        return relight.float_image(name, array.shape[1], array.shape[0], r_native.blender_pixels(array))

    def old_relight(direction):  # relight.relight_active_view before blender_images (c6822af)
        view = args.view
        relit, visibility = r.relight_with_visibility(direction)
        weights = r.weights(direction)
        old_float_image(relight.relit_image_name(view), relit)
        sun_shading = r.sun_cosine(direction)[..., None] * sun_color
        compositor.use_new_sun(scene, old_float_image(f"Sunshift {view} new visibility", visibility),
                               old_float_image(f"Sunshift {view} new sun shading", sun_shading), weights)
        return weights

    names = (relight.relit_image_name(args.view), f"Sunshift {args.view} new visibility",
             f"Sunshift {args.view} new sun shading")

    def pixels():
        out = []
        for name in names:
            image = bpy.data.images[name]
            a = np.empty(image.size[0] * image.size[1] * 4, np.float32)
            image.pixels.foreach_get(a)
            out.append(a)
        return out

    base = np.array(r.sun_direction)
    el0, az0 = math.asin(base[2]), math.atan2(base[0], base[1])
    suns = []
    for k in range(args.suns):  # the sweep of bench/relight_speed.py
        f = k / max(args.suns - 1, 1)
        el = max(el0 + math.radians(-10 + 20 * f), math.radians(5))
        az = az0 + math.radians(-60 + 120 * f)
        suns.append((math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)))
    relight.relight_active_view(scene, suns[0])  # warm up: images created, caches touched
    old_relight(suns[0])
    before, after, foreach = [], [], []
    for _ in range(args.repeat):
        for k, s in enumerate(suns):
            # Alternate which goes first, so that neither always finds the other's buffers warm.
            runs = [(old_relight, before), (lambda d: relight.relight_active_view(scene, d), after)]
            got = []
            for fn, pairs in (runs if k % 2 == 0 else runs[::-1]):
                timed(lambda: fn(s), pairs)
                got.append(pixels())
            for a, b, name in zip(got[0], got[1], names):
                if not np.array_equal(a, b):
                    sys.exit(f"blender_live_relight: '{name}' differs between the old and the new hand-over")
            flat = got[0][0]
            timed(lambda: bpy.data.images[names[0]].pixels.foreach_set(flat), foreach)
    result = {"out": args.out, "view": args.view, "width": r.width, "height": r.height,
              "load_average_1min": os.getloadavg()[0], "suns": args.suns, "repeat": args.repeat,
              "live_relight_before_ms": medians(before), "live_relight_after_ms": medians(after),
              "one_foreach_set_ms": medians(foreach)}
    print(f"live relight in Blender, {r.width}x{r.height}, {args.suns} suns x {args.repeat}, "
          f"load average {result['load_average_1min']:.1f}: wall / CPU ms (medians)")
    print("  before (numpy arrays, blender_pixels x3): {:7.1f} / {:.1f}".format(*result["live_relight_before_ms"]))
    print("  after  (blender_images):                  {:7.1f} / {:.1f}".format(*result["live_relight_after_ms"]))
    print("  one Image.pixels.foreach_set:             {:7.1f} / {:.1f}".format(*result["one_foreach_set_ms"]))
    print("  the three images are bit-identical between the two")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


main()
