#!/usr/bin/python3
"""How much of the window-reveal ring a perfect recess model would recover (#5, session 8).

    /usr/bin/python3 bench/reveal_oracle.py SCENE OUT --true-mesh L0.ply [--eval-json E.json]
        [--samples 6] [--local-m 1.0] [--depth-errors=-0.05,0.05]
        [--pixel-shifts '0.5,0;0,0.5'] [--json REPORT]

The windows are bench/window_diag.py's GT regions (the back face's bounding boxes, dilated 0 / 2 /
4 px). The perfect model is the true geometry: --true-mesh is the level-0 proxy (degrade.py level 0
is the generator's solids with the recesses open: `make_scene.py --only-proxy --from-scene SCENE
--degradation 0`), so every window's true opening rectangle and true depth d are in it. Each region
pixel is rendered S x S times: camera ray -> first hit on the true mesh -> its face normal (turned
to the camera) -> one sun ray. The samples are weighted by a Blackman-Harris window over 1.5 px,
the GT's Cycles pixel filter (samples/generate/render_gt.py), or by a box over the pixel ("-box").
v follows the GT's convention (samples/generate/gt_layers.py): filtered direct sun over the cosine
of the filtered normal, clipped to [0, 1], 0 where that cosine <= 1e-3. Models:
  full     the sun ray sees the whole true mesh (every caster)
  recess   the sun ray stops at --local-m metres (only the casters that near), what a recess model
           alone would predict; "recess2m" stops at twice that
  -hard    one ray at the pixel centre (a hard rasterised edge)
  -albedo  a mixed pixel's direct sun weighted by each sample's albedo, as Cycles' DiffDir pass is
           (it is divided by the DiffCol pass); a true-mesh triangle's albedo is the median GT
           reflectance of the pixel centres that hit it
  depth±X  full-albedo with every back face pushed X deeper (negative: shallower), the reveals
           stretched with it: a recess depth estimated wrong (--depth-errors, metres)
  shift    full-albedo rendered dx, dy px off: the opening placed that far wrong on the image
           (--pixel-shifts)
Each model's v replaces ours on the region, scored as `sunshift eval` scores shadow F1 (mean over
views), beside the GT-v oracle on the same region; "recess-albedo*ours" / "|ours" put the recess
model on top of our v (product / union of the shadows).
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402
import facing_diag as fd  # noqa: E402
import f1_map as fm  # noqa: E402
import window_diag as wd  # noqa: E402

_native = bd._native
COS_MIN = 1e-3  # samples/generate/gt_layers.py


def blackman_harris(t):
    """Blackman-Harris window on t in [0, 1] (Cycles' pixel filter, over its filter width)."""
    return (0.35875 - 0.48829 * np.cos(2 * np.pi * t) + 0.14128 * np.cos(4 * np.pi * t)
            - 0.01168 * np.cos(6 * np.pi * t))


def triangle_albedo(tracer, n_tri, views):
    """Per true-mesh triangle, the median GT reflectance luminance over the pixel centres whose ray
    hits it (all views); NaN where no pixel centre does. One material per triangle, so the median
    over its pixels is its albedo (mixed pixels at its edges are a minority)."""
    tri_all, val_all = [], []
    for camera, refl in views:
        h, w = refl.shape[:2]
        ys, xs = np.mgrid[0:h, 0:w]
        dirs, ok = camera.unproject(np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], -1).astype(np.float64))
        origins = np.broadcast_to(np.asarray(camera.center, np.float32), dirs.shape)
        tri = np.asarray(tracer.intersect(np.ascontiguousarray(origins), dirs.astype(np.float32))["triangle"])
        keep = ok & (tri >= 0)
        tri_all.append(tri[keep])
        val_all.append(refl[..., :3].mean(-1).ravel()[keep])
    tri, val = np.concatenate(tri_all), np.concatenate(val_all)
    out = np.full(n_tri, np.nan)
    order = np.argsort(tri, kind="stable")
    tri, val = tri[order], val[order]
    starts = np.r_[0, np.nonzero(np.diff(tri))[0] + 1]
    for s, e in zip(starts, np.r_[starts[1:], len(tri)]):
        out[tri[s]] = np.median(val[s:e])
    return out


def deepened(V, F, albedo, depth_error_m, back_albedo=0.1):
    """The true mesh with every window's back face (triangles whose albedo is below back_albedo: the
    back face's 0.05-0.07, no other material is that dark) pushed depth_error_m deeper along its
    normal; the reveals, sharing its edge vertices, stretch with it: a recess depth estimated wrong."""
    back = np.nan_to_num(albedo, nan=1.0) < back_albedo
    a, b, c = (V[F[back][:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    shift = np.zeros_like(V)
    count = np.zeros(len(V))
    for k in range(3):
        np.add.at(shift, F[back][:, k], -depth_error_m * n)
        np.add.at(count, F[back][:, k], 1.0)
    return V + shift / np.maximum(count, 1.0)[:, None]


def model_visibility(tracer, V, F, camera, omega, ys, xs, samples, t_far, filter_width=0.0, albedo=None):
    """v of the pixels (ys, xs) rendered on the true mesh, the GT's mixed-pixel convention. filter_width
    0: a box over the pixel; > 0: Blackman-Harris over that width (px) around the pixel centre, as
    the GT renders (samples/generate/render_gt.py: Cycles, BLACKMAN_HARRIS, 1.5 px)."""
    n_px = len(ys)
    if filter_width > 0:
        u = (np.arange(samples) + 0.5) / samples
        offs, wts = 0.5 + (u - 0.5) * filter_width, blackman_harris(u)
    else:
        offs, wts = (np.arange(samples) + 0.5) / samples, np.ones(samples)
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    wt = np.outer(wts, wts).ravel()
    wt = wt / wt.sum()
    px = np.stack([xs[:, None] + ox.ravel()[None], ys[:, None] + oy.ravel()[None]], -1).reshape(-1, 2)
    dirs, ok = camera.unproject(px.astype(np.float64))
    center = np.asarray(camera.center, np.float64)
    origins = np.broadcast_to(center, dirs.shape).astype(np.float32)
    hits = tracer.intersect(origins, dirs.astype(np.float32))
    tri = np.asarray(hits["triangle"])
    hit = ok & (tri >= 0)
    t = np.where(hit, np.asarray(hits["t"]), 0.0)
    p = center + dirs * t[:, None]
    a, b, c = (V[F[np.where(hit, tri, 0)][:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    n = np.where(((n * dirs).sum(1) > 0)[:, None], -n, n)  # the face the camera sees
    cos = np.where(hit, n @ omega, 0.0)
    lit_side = hit & (cos > 0)
    occ = np.asarray(tracer.occluded((p + 1e-4 * n).astype(np.float32),
                                     np.broadcast_to(omega, p.shape).astype(np.float32), 0.0, t_far))
    # Cycles' DiffDir pass is divided by the DiffCol pass: a mixed pixel's direct light is weighted
    # by each sample's albedo (the Normal pass is not).
    a_w = np.ones(len(tri)) if albedo is None else np.nan_to_num(albedo[np.where(hit, tri, 0)], nan=1.0)
    a_w = np.where(hit, a_w, 0.0).reshape(n_px, -1) * wt
    direct = (np.where(lit_side & ~occ, cos, 0.0).reshape(n_px, -1) * a_w).sum(1) / np.maximum(a_w.sum(1), 1e-12)
    mean_n = (np.where(hit[:, None], n, 0.0).reshape(n_px, -1, 3) * wt[None, :, None]).sum(1)
    mean_n /= np.maximum(np.linalg.norm(mean_n, axis=1, keepdims=True), 1e-30)
    mean_cos = mean_n @ omega
    return np.where(mean_cos > COS_MIN, np.clip(direct / np.maximum(mean_cos, COS_MIN), 0.0, 1.0), 0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--true-mesh", required=True)
    ap.add_argument("--eval-json")
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--local-m", type=float, default=1.0)
    ap.add_argument("--depth-errors", default="", help="comma-separated recess depth errors (m) to score")
    ap.add_argument("--pixel-shifts", default="", help="'dx,dy;dx,dy': full-albedo rendered shifted (px)")
    ap.add_argument("--json")
    args = ap.parse_args()
    proxy = fd.load_proxy(args.scene)
    true_mesh = _native.read_mesh(args.true_mesh)
    tracer = _native.RayTracer(true_mesh)
    V, F = np.asarray(true_mesh.vertices, np.float64), np.asarray(true_mesh.triangles)
    omega = proxy["omega"]
    cams = [(view.camera, _native.read_channels(os.path.join(args.scene, "gt", view.name, "reflectance.exr"))[0])
            for view in proxy["scene"].views]
    albedo = triangle_albedo(tracer, len(F), cams)
    models = {"full-albedo": (args.samples, np.inf, 1.5, albedo), "recess-albedo": (args.samples, args.local_m, 1.5, albedo),
              "recess2m-albedo": (args.samples, 2 * args.local_m, 1.5, albedo),
              "full": (args.samples, np.inf, 1.5), "full-box": (args.samples, np.inf, 0.0),
              "full-hard": (1, np.inf, 0.0), "recess": (args.samples, args.local_m, 1.5),
              "recess-hard": (1, args.local_m, 0.0)}
    meshes = {name: (tracer, V) for name in models}
    for err in [float(e) for e in args.depth_errors.split(",") if e]:
        name = f"depth{err * 100:+.1f}cm"
        V_err = deepened(V, F, albedo, err)
        meshes[name] = (_native.RayTracer(_native.Mesh(V_err.astype(np.float32), F.astype(np.int32))), V_err)
        models[name] = (args.samples, np.inf, 1.5, albedo)
    shift = {}
    for pair in [p for p in args.pixel_shifts.split(";") if p]:
        dx, dy = (float(x) for x in pair.split(","))
        name = f"shift{dx:+.2f},{dy:+.2f}px"
        models[name], meshes[name], shift[name] = (args.samples, np.inf, 1.5, albedo), (tracer, V), (dx, dy)
    views = []
    for view in proxy["scene"].views:
        g = fd.view_geometry(args.scene, proxy, view)
        lay = bd.channels(os.path.join(args.out, "layers", view.name + ".exr"))
        refl = _native.read_channels(os.path.join(g["gt_dir"], "reflectance.exr"))[0]
        back, regions = wd.window_regions(refl)
        ys, xs = np.nonzero(regions[max(wd.DILATIONS)])
        model_v = {}
        for name, (s, t_far, fw, *alb) in models.items():
            v = np.ones(back.shape)
            if len(ys):
                mesh_tracer, mesh_V = meshes[name]
                dx, dy = shift.get(name, (0.0, 0.0))
                v[ys, xs] = model_visibility(mesh_tracer, mesh_V, F, view.camera, omega, ys + dy, xs + dx, s, t_far,
                                             fw, *alb)
            model_v[name] = v
        views.append(dict(name=view.name, valid=g["valid"], est=lay["visibility.V"] < 0.5, gt=g["gt_v"] < 0.5,
                          gt_v=g["gt_v"], vis=lay["visibility.V"], regions=regions, model_v=model_v))

    def score(pred=None, region=None):
        per = []
        for d in views:
            s = d["est"] if pred is None else np.where(d["regions"][region], pred(d), d["est"])
            m, g = d["valid"], d["gt"]
            per.append(fm.prf(np.sum(s & g & m), np.sum(s & ~g & m), np.sum(~s & g & m)))
        per = np.array(per)
        return per.mean(0), per[:, 2]

    (p0, r0, f0), per0 = score()
    print(f"F1 (eval's) {f0:.6f}  precision {p0:.6f} recall {r0:.6f}")
    if args.eval_json:
        fd.check_against_eval(args.eval_json, f0)
    report = {"f1": f0, "precision": p0, "recall": r0, "regions": {}}
    for k in wd.DILATIONS:
        rows = {"gt-v": score(lambda d: d["gt"], k)}
        for name in models:
            rows[name] = score(lambda d, name=name: d["model_v"][name] < 0.5, k)
        # the recess model on top of today's v: the far casters' shadow stays ours
        rows["recess-albedo*ours"] = score(lambda d: d["model_v"]["recess-albedo"] * d["vis"] < 0.5, k)
        rows["recess-albedo|ours"] = score(lambda d: (d["model_v"]["recess-albedo"] < 0.5) | d["est"], k)
        print(f"\nregion = back-face boxes dilated {k} px")
        print("v on the region   F1      dF1      P       R     | per-view F1 of views 6-10")
        for name, ((p, r, f), per) in rows.items():
            print(f"{name:14s} {f:.4f} {f - f0:+.4f}  {p:.4f} {r:.4f} | " + " ".join(f"{x:.3f}" for x in per[6:11]))
        # where the model and the GT disagree on the region (valid px): wrong shadow / wrong light
        for name in models:
            fp = sum(int(np.sum(d["regions"][k] & d["valid"] & (d["model_v"][name] < 0.5) & ~d["gt"])) for d in views)
            fn = sum(int(np.sum(d["regions"][k] & d["valid"] & (d["model_v"][name] >= 0.5) & d["gt"])) for d in views)
            err = np.concatenate([np.abs(d["model_v"][name] - d["gt_v"])[d["regions"][k] & d["valid"]] for d in views])
            print(f"  {name:12s} on the region: {fp} false shadow / {fn} false light; |v - GT v| mean {err.mean():.3f}")
        report["regions"][k] = {name: dict(f1=f, precision=p, recall=r, per_view=per)
                                for name, ((p, r, f), per) in rows.items()}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


if __name__ == "__main__":
    main()
