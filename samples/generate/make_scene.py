"""Entry point: build, render and write one ground-truth scene folder (DESIGN.md "Scene folder").

    blender -b --factory-startup --python-exit-code 1 --python samples/generate/make_scene.py -- \
        --seed 1 --views 12 --width 320 --height 240 --degradation 2 --out samples/courtyard

Owns the order of the steps and the command line; the work is in scene_builder (geometry),
lighting (sun + sky), cameras (path + COLMAP), render_gt (layers), degrade (proxy), writers (files)
and validation (gt/validation.json). See README.md for what every file contains.
"""

import argparse
import json
import math
import os
import random
import shutil
import sys
import tempfile
import time

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import cameras  # noqa: E402
import degrade  # noqa: E402
import gt_layers  # noqa: E402
import lighting  # noqa: E402
import render_gt  # noqa: E402
import scene_builder  # noqa: E402
import validation  # noqa: E402
import writers  # noqa: E402

SCENE_FORMAT = "sunshift-scene/1"
# Measured on this scene (README "Lighting"): shadowed ground gets ~20 % of the lit ground's shading.
SUN_COLOR = (1.0, 0.95, 0.88)
SUN_STRENGTH = 4.5  # W/m²; lit paving ~0.5, sunlit walls up to ~1
SKY_STRENGTH = {"nishita": 0.1, "hosek": 2.0}
# Sun-only renders B' of the relit GT layers. Measured (README "Relit ground truth"): v' noise
# RMS 0.013 at 64 spp (0.026 at 16), below that of the 128-spp relit renders it explains.
RELIT_GT_SAMPLES = 64
RELIT = {"az+10": (0.0, 10.0), "az+40": (0.0, 40.0), "el-15": (-15.0, 0.0), "el+15": (15.0, 0.0)}


def parse_args(argv):
    p = argparse.ArgumentParser(prog="make_scene.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="scene folder to write (created; a previous generated scene is replaced)")
    p.add_argument("--seed", type=int, default=1, help="seeds the layout, cameras, proxy damage and Cycles")
    p.add_argument("--views", type=int, default=12)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--degradation", type=int, default=2, choices=(0, 1, 2, 3), help="proxy damage level")
    p.add_argument("--samples", type=int, default=256, help="Cycles spp of the capture renders A and B")
    p.add_argument("--relit-samples", type=int, default=128, help="Cycles spp of the relit renders")
    p.add_argument("--no-relit", action="store_true", help="skip gt/relit (faster tiny scenes)")
    p.add_argument("--sun-elevation", type=float, default=40.0, help="degrees above the ground")
    p.add_argument("--sun-azimuth", type=float, default=135.0, help="degrees clockwise from +Y")
    p.add_argument("--sky", choices=("nishita", "hosek"), default="nishita")
    p.add_argument("--turbidity", type=float, default=3.0, help="Hosek-Wilkie turbidity (--sky hosek)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--relit-gt-samples", type=int, default=RELIT_GT_SAMPLES,
                   help="spp of the sun-only renders B' behind gt/relit/<tag>/<name>/ (README: measured noise)")
    p.add_argument("--only-relit-gt-layers", action="store_true",
                   help="add gt/relit/<tag>/<name>/ to the existing scene --out, rebuilt from the settings it "
                        "records; writes nothing else")
    p.add_argument("--only-proxy", action="store_true",
                   help="rebuild the geometry (no render) and write only --out/proxy.ply at --degradation; "
                        "--out must not be a scene folder")
    p.add_argument("--from-scene", metavar="SCENE",
                   help="with --only-proxy: the seed and sun azimuth of the generated scene SCENE (its gt/)")
    args = p.parse_args(argv)
    if args.only_proxy and args.only_relit_gt_layers:
        p.error("--only-proxy and --only-relit-gt-layers exclude each other")
    if args.from_scene and not args.only_proxy:
        p.error("--from-scene goes with --only-proxy")
    if args.from_scene:
        given = sorted({a.split("=")[0] for a in argv if a.split("=")[0] in ("--seed", "--sun-azimuth")})
        if given:
            p.error(f"--from-scene reads {', '.join(given)} from {args.from_scene}; do not pass them")
    if args.only_relit_gt_layers:
        given = sorted({a.split("=")[0] for a in argv if a.split("=")[0] in SCENE_DEFINING})
        if given:
            p.error(f"--only-relit-gt-layers reads {', '.join(given)} from the scene in --out; do not pass them")
    return args


# The options a scene records (gt/validation.json, gt/lighting.json): --only-relit-gt-layers reads them.
SCENE_DEFINING = ("--seed", "--views", "--width", "--height", "--degradation", "--samples", "--relit-samples",
                  "--no-relit", "--sun-elevation", "--sun-azimuth", "--sky", "--turbidity")


def settings_from_scene(args):
    """Fill `args` with the settings the existing scene in args.out was generated with.

    seed, size and spp from gt/validation.json `settings`, views from `views`, the level from `proxy`,
    the sky from gt/lighting.json, the capture sun from its direction (rounded to 1e-9 degree, which
    gives back the decimal typed on the command line). Checked against every gt/relit/<tag>/sun.json:
    the relit suns recomputed from these settings must equal the recorded ones exactly.
    """
    gt = os.path.join(args.out, "gt")
    try:
        with open(os.path.join(gt, "validation.json")) as f:
            val = json.load(f)
        with open(os.path.join(gt, "lighting.json")) as f:
            light = json.load(f)
        st = val["settings"]
        args.seed, args.width, args.height = int(st["seed"]), int(st["width"]), int(st["height"])
        args.samples, args.relit_samples = int(st["samples"]), int(st["relit_samples"])
        args.views, args.degradation = len(val["views"]), int(val["proxy"]["level"])
        x, y, z = (float(c) for c in light["sun_direction"])
        args.sky = {"nishita": "nishita", "hosek_wilkie": "hosek"}[light["sky"]["type"]]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"make_scene: {args.out} holds no complete generated scene ({type(e).__name__}: {e})")
    args.turbidity = float(light["turbidity"]) if light["turbidity"] is not None else 3.0
    args.sun_elevation = round(math.degrees(math.asin(max(-1.0, min(1.0, z)))), 9)
    args.sun_azimuth = round(math.degrees(math.atan2(x, y)) % 360.0, 9)
    args.no_relit = False
    for tag, el, az in relit_suns(args):
        path = os.path.join(gt, "relit", tag, "sun.json")
        try:
            with open(path) as f:
                sun = json.load(f)
        except (OSError, ValueError) as e:
            raise SystemExit(f"make_scene: {path}: {e}")
        if (sun.get("elevation_deg"), sun.get("azimuth_deg"), sun.get("tag")) != (el, az, tag):
            raise SystemExit(f"make_scene: {path} records elevation {sun.get('elevation_deg')}, azimuth "
                             f"{sun.get('azimuth_deg')}; the settings read from {gt} give {el}, {az}")
    return args


def prepare_out(out):
    """Create `out`, or clear a scene folder this generator wrote before; never touch anything else."""
    if os.path.isdir(out) and os.listdir(out):
        try:
            with open(os.path.join(out, "scene.json")) as f:
                ours = json.load(f).get("format") == SCENE_FORMAT
        except (OSError, ValueError):
            ours = False
        if not ours:
            raise SystemExit(f"make_scene: {out} is not empty and holds no generated scene.json; refusing to overwrite")
        for sub in ("images", "sparse", "gt"):
            shutil.rmtree(os.path.join(out, sub), ignore_errors=True)
        for f in ("proxy.ply", "scene.json"):
            if os.path.exists(os.path.join(out, f)):
                os.remove(os.path.join(out, f))
        for d in os.listdir(out):  # render scratch left by an interrupted run
            if d.startswith(".render_tmp_"):
                shutil.rmtree(os.path.join(out, d), ignore_errors=True)
    for sub in ("images", "sparse", "gt/relit"):
        os.makedirs(os.path.join(out, sub), exist_ok=True)


def log(msg, t0=[time.time()]):
    print(f"[make_scene {time.time() - t0[0]:7.1f}s] {msg}", file=sys.stderr, flush=True)


def build(args):
    """Fresh Blender scene with geometry, sun, sky, Cycles settings and cameras."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    rng = random.Random(args.seed)
    objects = scene_builder.build_scene(rng, args.sun_azimuth)
    lamp = lighting.add_sun(SUN_COLOR, SUN_STRENGTH)
    world = lighting.add_sky(args.sky, SKY_STRENGTH[args.sky], args.turbidity)
    sun_dir = lighting.aim(lamp, world, args.sun_elevation, args.sun_azimuth)
    render_gt.configure_cycles(scene, args.width, args.height, args.samples, args.seed, args.threads)
    views = cameras.make_cameras(scene, rng, args.views, sun_dir)
    return scene, objects, lamp, world, sun_dir, views


def write_cameras(scene, args, views, sparse_dir=None):
    """sparse/ COLMAP model (or into `sparse_dir`); returns the worst COLMAP-vs-Blender projection
    difference (px)."""
    poses = []
    for name, cam, _ in views:
        r, t = cameras.colmap_pose(cam)
        q = r.to_quaternion()
        q = q if q.w >= 0 else -q
        poses.append((name + ".exr", (q.w, q.x, q.y, q.z), tuple(t)))
    intr = cameras.colmap_intrinsics(views[0][1], args.width, args.height)
    writers.write_colmap(sparse_dir or os.path.join(args.out, "sparse"), args.width, args.height, intr, poses)
    check_rng = random.Random(args.seed + 1000)
    return max(cameras.projection_check(scene, cam, check_rng) for _, cam, _ in views)


def render_capture(scene, args, views, sun_dir, sun_color, tmp):
    """images/ and gt/<name>/ for every view; returns up-facing masks and measured L_sun scales."""
    up_masks, scales = {}, []
    for k, (name, cam, _) in enumerate(views):
        image, layers, up, (a, b) = render_gt.render_view_gt(scene, cam, tmp, sun_dir, sun_color)
        render_gt.write_rgb(os.path.join(args.out, "images", name + ".exr"), image, render_gt.NOISY_BITS)
        render_gt.write_layers(os.path.join(args.out, "gt", name), layers)
        up_masks[name] = up
        s = gt_layers.measured_sun_scale(b, a, sun_dir, SUN_COLOR, SUN_STRENGTH)
        if s:
            scales.append(s)
        log(f"view {k + 1}/{len(views)} {name}")
    return up_masks, scales


def relit_suns(args):
    """(tag, elevation, azimuth) of every relit sun, in degrees."""
    for tag, (d_el, d_az) in RELIT.items():
        yield tag, args.sun_elevation + d_el, (args.sun_azimuth + d_az) % 360.0


def render_relit_gt_layers(scene, args, name, cam, tmp, sun_dir, folder):
    """gt/relit/<tag>/<name>/{sun_shading,visibility}.exr from a sun-only render B' at --relit-gt-samples.

    The one code path of both a full run and --only-relit-gt-layers: same lamp, seed and spp."""
    b = render_gt.render_sun_only(scene, cam, os.path.join(tmp, name + "_relit_B.exr"), args.relit_gt_samples)
    layers = gt_layers.sun_layers_from_sun_render(b, sun_dir, lighting.sun_color_shading(SUN_COLOR, SUN_STRENGTH))
    render_gt.write_relit_gt_layers(os.path.join(folder, name), layers)


def render_relit(scene, args, views, lamp, world, tmp):
    """gt/relit/<tag>/: the same cameras under other suns (sky follows); restores the capture sun."""
    scene.cycles.samples = args.relit_samples
    for tag, el, az in relit_suns(args):
        d = lighting.aim(lamp, world, el, az)
        folder = os.path.join(args.out, "gt", "relit", tag)
        os.makedirs(folder, exist_ok=True)
        writers.write_json(os.path.join(folder, "sun.json"), {
            "sun_direction": list(d), "sun_color": lighting.sun_color_shading(SUN_COLOR, SUN_STRENGTH),
            "elevation_deg": el, "azimuth_deg": az, "tag": tag})
        for name, cam, _ in views:
            passes = render_gt.render_passes(scene, cam, os.path.join(tmp, name + "_relit.exr"))
            render_gt.write_rgb(os.path.join(folder, name + ".exr"), passes["Combined"][..., :3], render_gt.RELIT_BITS)
            render_relit_gt_layers(scene, args, name, cam, tmp, d, folder)
        log(f"relit {tag}")
    lighting.aim(lamp, world, args.sun_elevation, args.sun_azimuth)
    scene.cycles.samples = args.samples


def same_bytes(a, b):
    with open(a, "rb") as fa, open(b, "rb") as fb:
        return fa.read() == fb.read()


def add_relit_gt_layers(args):
    """--only-relit-gt-layers: rebuild the scene in args.out from its recorded settings, check that
    it is the same scene (COLMAP files byte-identical, one relit render byte-identical), then render
    only the sun-only B' of every relit sun and view through render_relit_gt_layers, the function a
    full run uses. Writes gt/relit/<tag>/<name>/ and gt/relit/validation.json, nothing else."""
    t_start = time.time()
    settings_from_scene(args)
    scene, _, lamp, world, _, views = build(args)
    log(f"scene rebuilt from {args.out}: seed {args.seed}, {len(views)} views, {args.width}x{args.height}")
    tmp = tempfile.mkdtemp(prefix=".render_tmp_", dir=args.out)
    try:
        write_cameras(scene, args, views, os.path.join(tmp, "sparse"))
        for f in ("cameras.txt", "images.txt", "points3D.txt"):
            if not same_bytes(os.path.join(tmp, "sparse", f), os.path.join(args.out, "sparse", f)):
                raise SystemExit(f"make_scene: rebuilt cameras differ from {args.out}/sparse/{f}: not the same scene")
        tags = [tag for tag, _, _ in relit_suns(args)]
        # One relit Combined render, compared byte for byte: same geometry, materials, sky and sampling.
        tag, el, az = next(relit_suns(args))
        lighting.aim(lamp, world, el, az)
        name, cam, _ = views[0]
        scene.cycles.samples = args.relit_samples
        passes = render_gt.render_passes(scene, cam, os.path.join(tmp, name + "_relit.exr"))
        render_gt.write_rgb(os.path.join(tmp, "check.exr"), passes["Combined"][..., :3], render_gt.RELIT_BITS)
        if not same_bytes(os.path.join(tmp, "check.exr"), os.path.join(args.out, "gt", "relit", tag, name + ".exr")):
            raise SystemExit(f"make_scene: re-rendered gt/relit/{tag}/{name}.exr differs from the file: not the same scene")
        log(f"same scene: sparse/ and gt/relit/{tag}/{name}.exr reproduced byte for byte")
        for tag, el, az in relit_suns(args):
            d = lighting.aim(lamp, world, el, az)
            folder = os.path.join(args.out, "gt", "relit", tag)
            for name, cam, _ in views:
                render_relit_gt_layers(scene, args, name, cam, tmp, d, folder)
            log(f"relit GT layers {tag}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    write_relit_validation(args, [name for name, _, _ in views], tags)
    log(f"done in {time.time() - t_start:.0f}s")


def geometry_from_scene(args):
    """--from-scene: the two settings the geometry depends on (seed, sun azimuth), read as
    settings_from_scene reads them (gt/validation.json `settings`, gt/lighting.json's direction)."""
    gt = os.path.join(args.from_scene, "gt")
    try:
        with open(os.path.join(gt, "validation.json")) as f:
            args.seed = int(json.load(f)["settings"]["seed"])
        with open(os.path.join(gt, "lighting.json")) as f:
            x, y, _ = (float(c) for c in json.load(f)["sun_direction"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SystemExit(f"make_scene: {args.from_scene} holds no generated scene with gt/validation.json and "
                         f"gt/lighting.json ({type(e).__name__}: {e})")
    args.sun_azimuth = round(math.degrees(math.atan2(x, y)) % 360.0, 9)
    return args


def write_proxy(args, objects, path):
    """proxy.ply at args.degradation; the one code path of a full run and of --only-proxy."""
    verts, tris = degrade.build_proxy(objects, args.degradation, args.seed)
    writers.write_ply(path, verts, tris,
                      f"sunshift proxy: degradation level {args.degradation}, seed {args.seed}, world frame, Z up, metres")
    return verts, tris


def only_proxy(args):
    """--only-proxy: the geometry alone (the proxy depends on the seed's layout, the sun azimuth that
    orients it and the level; not on cameras, sky or renders), then --out/proxy.ply."""
    t_start = time.time()
    if args.from_scene:
        geometry_from_scene(args)
    if os.path.exists(os.path.join(args.out, "scene.json")):
        raise SystemExit(f"make_scene: {args.out} is a scene folder; --only-proxy writes into an empty or "
                         "scratch folder and never replaces a scene's proxy")
    os.makedirs(args.out, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objects = scene_builder.build_scene(random.Random(args.seed), args.sun_azimuth)
    verts, tris = write_proxy(args, objects, os.path.join(args.out, "proxy.ply"))
    log(f"proxy level {args.degradation} (seed {args.seed}, sun azimuth {args.sun_azimuth}): {len(verts)} vertices, "
        f"{len(tris)} triangles, {time.time() - t_start:.0f}s")


def write_relit_validation(args, names, tags):
    report = validation.validate_relit(args.out, names, tags)
    report["settings"] = {"relit_gt_samples": args.relit_gt_samples, "seed": args.seed}
    writers.write_json(os.path.join(args.out, "gt", "relit", "validation.json"), report)


def main(argv):
    args = parse_args(argv)
    if args.only_relit_gt_layers:
        return add_relit_gt_layers(args)
    if args.only_proxy:
        return only_proxy(args)
    t_start = time.time()
    prepare_out(args.out)
    scene, objects, lamp, world, sun_dir, views = build(args)
    sun_color = lighting.sun_color_shading(SUN_COLOR, SUN_STRENGTH)
    log(f"scene built, {len(views)} cameras")
    worst_px = write_cameras(scene, args, views)
    log(f"COLMAP written; max |COLMAP - world_to_camera_view| = {worst_px:.2e} px")

    tmp = tempfile.mkdtemp(prefix=".render_tmp_", dir=args.out)  # multilayer renders, deleted below
    try:
        t0 = time.time()
        up_masks, scales = render_capture(scene, args, views, sun_dir, sun_color, tmp)
        t_capture = time.time() - t0
        t0 = time.time()
        if not args.no_relit:
            render_relit(scene, args, views, lamp, world, tmp)
        t_relit = time.time() - t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    t0 = time.time()
    verts, tris = write_proxy(args, objects, os.path.join(args.out, "proxy.ply"))
    t_proxy = time.time() - t0
    log(f"proxy level {args.degradation}: {len(verts)} vertices, {len(tris)} triangles")

    writers.write_json(os.path.join(args.out, "gt", "lighting.json"), {
        "sun_direction": list(sun_dir), "sun_color": sun_color,
        "turbidity": args.turbidity if args.sky == "hosek" else None,
        "sky": lighting.sky_record(world), "samples": args.samples, "seed": args.seed})
    names = [name for name, _, _ in views]
    report = validation.validate(args.out, names, up_masks)
    report.update({
        "projection_max_px": worst_px,
        "sun_scale_measured_rgb": [float(sum(s[c] for s in scales) / len(scales)) for c in range(3)] if scales else None,
        "sun_scale_expected": 1.0 / math.pi,
        "proxy": {"level": args.degradation, "vertices": int(len(verts)), "triangles": int(len(tris))},
        "camera_selection": {name: cov for name, _, cov in views},
        "timing_s": {"capture": t_capture, "relit": t_relit, "proxy": t_proxy, "total": time.time() - t_start},
        "settings": {"width": args.width, "height": args.height, "samples": args.samples,
                     "relit_samples": args.relit_samples, "seed": args.seed, "threads": args.threads},
    })
    writers.write_json(os.path.join(args.out, "gt", "validation.json"), report)
    if not args.no_relit:
        write_relit_validation(args, names, [tag for tag, _, _ in relit_suns(args)])
    writers.write_json(os.path.join(args.out, "scene.json"), {
        "format": SCENE_FORMAT, "images": "images", "colmap": "sparse", "proxy": "proxy.ply",
        "up": [0, 0, 1], "color_space": "linear", "sun": {"direction": list(sun_dir)}, "gt": "gt"})
    r = report["reconstruction"]
    log(f"done in {time.time() - t_start:.0f}s; reconstruction error mean {r['mean']:.2e} p95 {r['p95']:.2e}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
