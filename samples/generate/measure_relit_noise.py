"""Check run once (not part of the generator): noise of the relit GT layers v', S_sun' against spp.

    blender -b --factory-startup --python-exit-code 1 --python samples/generate/measure_relit_noise.py -- \
        --out samples/courtyard [--views 0,3,6,9] [--tags az+40,el-15] [--spp 16,64,256,1024]

Rebuilds the scene in --out from its recorded settings (as --only-relit-gt-layers does), renders the
sun-only B' of the given views and relit suns at each spp, and prints, per spp, the difference of v'
and of S_sun' to the highest spp over non-sky pixels (RMS, p99, max, fraction above 0.05) and the time
per render. Writes nothing into --out (renders go to a temporary folder outside it).
"""

import argparse
import os
import shutil
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import gt_layers  # noqa: E402
import lighting  # noqa: E402
import make_scene  # noqa: E402
import render_gt  # noqa: E402


def main(argv):
    p = argparse.ArgumentParser()
    p.add_argument("--out", required=True)
    p.add_argument("--views", default="0,3,6,9")
    p.add_argument("--tags", default="az+40,el-15")
    p.add_argument("--spp", default="16,64,256,1024")
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    args = make_scene.parse_args(["--out", a.out, "--only-relit-gt-layers", "--threads", str(a.threads)])
    make_scene.settings_from_scene(args)
    scene, _, lamp, world, _, views = make_scene.build(args)
    spps = [int(s) for s in a.spp.split(",")]
    color = lighting.sun_color_shading(make_scene.SUN_COLOR, make_scene.SUN_STRENGTH)
    suns = {tag: (el, az) for tag, el, az in make_scene.relit_suns(args)}
    tmp = tempfile.mkdtemp(prefix="relit_noise_")
    stats = {s: {"v": [], "s": [], "t": []} for s in spps}
    try:
        for tag in a.tags.split(","):
            d = lighting.aim(lamp, world, *suns[tag])
            for k in (int(v) for v in a.views.split(",")):
                name, cam, _ = views[k]
                layers = {}
                for spp in spps:
                    t0 = time.time()
                    b = render_gt.render_sun_only(scene, cam, os.path.join(tmp, "b.exr"), spp)
                    stats[spp]["t"].append(time.time() - t0)
                    layers[spp] = gt_layers.sun_layers_from_sun_render(b, d, color)
                ref = layers[spps[-1]]
                sky = ref["sky_mask"] > 0.5
                for spp in spps[:-1]:
                    stats[spp]["v"].append((layers[spp]["visibility"] - ref["visibility"])[~sky])
                    stats[spp]["s"].append((layers[spp]["sun_shading"] - ref["sun_shading"]).sum(-1)[~sky] / sum(color))
                print(f"{tag} {name} done", file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"reference: {spps[-1]} spp; differences over non-sky pixels of {len(stats[spps[0]]['v'])} renders")
    for spp in spps:
        t = np.mean(stats[spp]["t"])
        if spp == spps[-1]:
            print(f"{spp:5d} spp: {t:.2f} s/render")
            continue
        v, s = np.abs(np.concatenate(stats[spp]["v"])), np.abs(np.concatenate(stats[spp]["s"]))
        print(f"{spp:5d} spp: v' RMS {np.sqrt(np.mean(v ** 2)):.4f} p99 {np.percentile(v, 99):.4f} max {v.max():.3f} "
              f">0.05 {np.mean(v > 0.05) * 100:.2f} %; S_sun'/|L_sun| RMS {np.sqrt(np.mean(s ** 2)):.4f} "
              f"p99 {np.percentile(s, 99):.4f}; {t:.2f} s/render")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
