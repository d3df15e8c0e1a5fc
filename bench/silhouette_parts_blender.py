"""The parts of the courtyard's geometry for bench/silhouette_bench.cc (docs/labelling.md "Session 9:
camera-ray (silhouette) evidence"): the crown spheres every degraded proxy replaces the crowns by, and
the level-0 geometry of each object class.

    blender -b --factory-startup --python-exit-code 1 --python bench/silhouette_parts_blender.py -- \
        --from-scene samples/courtyard --out DIR

Rebuilds the scene's objects from the seed and sun azimuth the scene records (make_scene.py
--only-proxy's path), then writes DIR/crowns.json ({"crowns": [{"centre": [x, y, z], "radius": r}]}:
degrade.crown_blob's sphere, centre = mean of the crown's vertices, radius = 1.05 x their RMS
distance) and DIR/class_<name>.ply, the level-0 (exact) triangles of every object of that class.
"""
import argparse
import json
import os
import random
import sys

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "samples", "generate"))

import degrade  # noqa: E402
import make_scene  # noqa: E402
import scene_builder  # noqa: E402
import writers  # noqa: E402


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--from-scene", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    make_scene.geometry_from_scene(args)
    os.makedirs(args.out, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objects = scene_builder.build_scene(random.Random(args.seed), args.sun_azimuth)
    crowns, by_class = [], {}
    for o in objects:
        cls = o["sunshift_class"]
        if cls == "ground":
            continue
        v, t = degrade.object_arrays(o)
        if cls == "crown":
            centre = v.mean(axis=0)
            crowns.append({"name": o.name, "centre": centre.tolist(),
                           "radius": float(1.05 * np.sqrt(((v - centre) ** 2).sum(1).mean()))})
        by_class.setdefault(cls, []).append(degrade.split_long_edges(v, t, degrade.MAX_EDGE_M))
    with open(os.path.join(args.out, "crowns.json"), "w") as fh:
        json.dump({"seed": args.seed, "crowns": crowns}, fh, indent=2)
    for cls, parts in by_class.items():
        v, t = degrade._concat(parts)
        writers.write_ply(os.path.join(args.out, f"class_{cls}.ply"), v.astype(np.float32), t.astype(np.int32),
                          f"sunshift level-0 geometry of class {cls}, seed {args.seed}")
    print(f"silhouette_parts: {len(crowns)} crowns, classes {sorted(by_class)} -> {args.out}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
