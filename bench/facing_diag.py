#!/usr/bin/python3
"""Can geometric, multi-view or photometric evidence tell the lit facing-away pixels from the attached ones? (#5)

    /usr/bin/python3 bench/facing_diag.py SCENE OUT [--npz FEATURES.npz] [--photometric] [--json REPORT]
        [--overlay DIR]
    /usr/bin/python3 bench/facing_diag.py --combine L0.npz L1.npz L2.npz L3.npz [--train 2]

Population: the valid pixels (as `sunshift eval`: proxy-covered, non-sky, unclipped) whose proxy
normal (interpolated vertex normal, as stage 3 splats it) faces away from the sun, n·ω <=
kGrazingSunCosine = 1e-3, and that OUT's layers call shadow (v < 0.5): the pixels a decision could
turn lit. Per feature (higher = "more likely lit"): ROC AUC for GT lit (GT v >= 0.5) over the
population, per view and pooled, and the mean shadow F1 over the views (eval's figure) if the
population pixels at or above the best of 49 quantile thresholds were set lit, the rest of OUT's
visibility unchanged. Also the oracles: those pixels flipped exactly where the GT is lit, and the GT
v put on every facing-away pixel.

Features: the proxy's cosine (interpolated normal; the triangle's flat normal; the normal averaged
over 7, 13, 25 px windows); the distance in px to the proxy's terminator; the fraction of sun-facing
pixels called lit within 3 / 6 px; shadow rays from the pixel's 3-D point ignoring its normal (the
chord to the first hit, occlusion beyond that first exit, and from the point offset along its
normal); multi-view: the lit fraction of OUT's visibility at the pixel's triangle vertices in the
other views (and, as an oracle, the same vote of the GT visibility); with --photometric (slow) the sun
cosine the photo implies from lit sun-facing neighbours of similar chromaticity within 5 / 10 px
(stage 6's estimate_facing_away_sun, without its label condition).

--combine: a logistic regression on all the features (Newton, L2 1e-3, tolerance 1e-6 on the
gradient, cap 300), fitted on the --train file's views and scored on every file at thresholds 0.5
and 0.6, and leave-one-view-out inside the training file (threshold chosen on the training views):
"does a combination hold across the proxy levels".
"""
import argparse
import json
import os
import sys

import numpy as np

ADDON = os.environ.get("SUNSHIFT_ADDON",
                       os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "blender_addon"))
sys.path.insert(0, ADDON)
from sunshift import _native  # noqa: E402
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import boundary_diag as bd  # noqa: E402  (distance_to_edge)

GRAZING = 1e-3  # kGrazingSunCosine, intrinsic/layers.h


def channels(path):
    data, names = _native.read_channels(path)
    return {n: data[..., i] for i, n in enumerate(names)}


def vertex_normals(v, f):
    """Area-weighted vertex normals, as VertexNormals (lighting/gather.cc)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    fn = np.cross(b - a, c - a).astype(np.float64)
    s = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(s, f[:, k], fn)
    n = np.linalg.norm(s, axis=1, keepdims=True)
    return np.where(n > 1e-20, s / np.maximum(n, 1e-30), 0.0)


def load_proxy(scene_dir):
    """The scene, its proxy (V float64, F), area-weighted vertex normals VN, sun direction omega and
    a RayTracer: what view_geometry needs, loaded once per scene."""
    scene = _native.load_scene(scene_dir)
    V, F = np.asarray(scene.proxy.vertices, np.float64), np.asarray(scene.proxy.triangles)
    return dict(scene=scene, V=V, F=F, VN=vertex_normals(V, F),
                omega=np.asarray(scene.sun_direction, np.float64), tracer=_native.RayTracer(scene.proxy))


def view_geometry(scene_dir, proxy, view):
    """One view as `sunshift eval` scores it: GT v (gt_v) and sky mask (sky), the view maps (maps),
    proxy coverage (covered), valid = covered, non-sky and unclipped, the proxy vertices of each
    pixel's triangle (vid), the interpolated proxy normal (normal, unit) and its sun cosine (cos)."""
    gt_dir = os.path.join(scene_dir, "gt", view.name)
    gt_v = next(iter(bd.channels(os.path.join(gt_dir, "visibility.exr")).values()))
    sky = next(iter(bd.channels(os.path.join(gt_dir, "sky_mask.exr")).values())) > 0.5
    maps = _native.render_view_maps(proxy["tracer"], view.camera)
    tri, bary = maps["triangle_id"], maps["barycentric"]
    covered = tri >= 0
    valid = covered & ~sky & np.asarray(view.valid).astype(bool)
    vid = proxy["F"][np.where(covered, tri, 0)]
    normal = (bary[..., :, None] * proxy["VN"][vid]).sum(-2)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    return dict(gt_dir=gt_dir, gt_v=gt_v, sky=sky, maps=maps, covered=covered, valid=valid, vid=vid,
                normal=normal, cos=normal @ proxy["omega"])


def proxy_zones(valid, cos):
    """bench/f1_map.py's geometry zones: 0 FA (facing away, n.w <= GRAZING), 1 TERM (sun-facing,
    <= 9 px Chebyshev from a facing-away pixel), 2 SUN (farther), -1 not valid. Returns
    (zone, facing, sunward)."""
    facing = valid & (cos <= GRAZING)
    sunward = valid & (cos > GRAZING)
    to_term = distance_to(facing, 10)
    zone = np.full(valid.shape, -1, np.int8)
    zone[facing] = 0
    zone[sunward & (to_term <= 9)] = 1
    zone[sunward & (to_term >= 10)] = 2
    return zone, facing, sunward


def box_sum(a, r):
    """Sum of a (H,W[,C]) over the (2r+1)^2 window clipped to the image."""
    h, w = a.shape[:2]
    s = np.zeros((h + 1, w + 1) + a.shape[2:])
    s[1:, 1:] = a.cumsum(0).cumsum(1)
    y0, y1 = np.clip(np.arange(h) - r, 0, h), np.clip(np.arange(h) + r + 1, 0, h)
    x0, x1 = np.clip(np.arange(w) - r, 0, w), np.clip(np.arange(w) + r + 1, 0, w)
    Y0, X0 = np.meshgrid(y0, x0, indexing="ij")
    Y1, X1 = np.meshgrid(y1, x1, indexing="ij")
    return s[Y1, X1] - s[Y0, X1] - s[Y1, X0] + s[Y0, X0]


def distance_to(target, max_d=30):
    """Chebyshev distance (capped at max_d) of each pixel to the nearest True pixel of target."""
    return bd.distance_to_edge(target, max_d)


def auc(score, label):
    """ROC AUC of score for label True, ties counted half (Mann-Whitney); nan if one class is empty."""
    n1, n0 = int(label.sum()), int((~label).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    _, inverse, counts = np.unique(score, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    ranks = (ends - (counts - 1) / 2.0)[inverse]  # mean 1-based rank of each tie group
    return float((ranks[label].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def thresholds(values):
    """The 49 quantiles 2 %, 4 %, ... 98 % of values (none for an empty population)."""
    return np.unique(np.quantile(values, np.linspace(0.02, 0.98, 49))) if values.size else []


def f1_of(tp, fp, fn):
    """Shadow F1 as core/metrics.cc: 1 when there is nothing to detect and nothing detected."""
    return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)


def check_against_eval(eval_json, f1):
    """Prints whether `f1` is eval's shadow F1 in the report eval_json (to 1e-6)."""
    with open(eval_json) as fh:
        ev = json.load(fh)["summary"]["shadow"]["f1"]
    ev = ev["sunshift"] if isinstance(ev, dict) else ev
    print(f"check against eval: {ev:.8f} vs {f1:.8f} -> {'OK' if abs(ev - f1) <= 1e-6 else 'MISMATCH'}")


def f1_after_flip(counts, gt_lit, flip):
    """Shadow F1 of a view after setting the population pixels in `flip` lit. counts = (tp, fp, fn)."""
    tp, fp, fn = counts
    to_lit_right, to_lit_wrong = int((flip & gt_lit).sum()), int((flip & ~gt_lit).sum())
    return f1_of(tp - to_lit_wrong, fp - to_lit_right, fn + to_lit_wrong)


def f1_after_shadow(counts, gt_shadow, to_shadow):
    """Shadow F1 of a view after setting the called-lit pixels in `to_shadow` shadow."""
    tp, fp, fn = counts
    right, wrong = int((to_shadow & gt_shadow).sum()), int((to_shadow & ~gt_shadow).sum())
    return f1_of(tp + right, fp + wrong, fn - right)


def implied_cosine(img, reflectance, env, sun_color, lit_sunward, where, r, chroma=0.15):
    """Median over lit sun-facing q within r px with log-chromaticity L1 < chroma of
    median_c (I_p / R_q - S_env,p) / L_sun; -1 where there is no such q. On the `where` pixels only."""
    h, w = where.shape
    lc = np.log(np.maximum(img, 0) + 1e-4)
    lc -= lc.mean(-1, keepdims=True)
    samples = []
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            src = (slice(max(0, dy), h + min(0, dy)), slice(max(0, dx), w + min(0, dx)))
            dst = (slice(max(0, -dy), h + min(0, -dy)), slice(max(0, -dx), w + min(0, -dx)))
            ok = np.zeros((h, w), bool)
            ok[dst] = lit_sunward[src]
            rq = np.ones((h, w, 3))
            rq[dst] = reflectance[src]
            cq = np.zeros((h, w, 3))
            cq[dst] = lc[src]
            ok &= (np.abs(cq - lc).sum(-1) < chroma) & (rq.min(-1) > 1e-4)
            implied = np.median((img / np.maximum(rq, 1e-4) - env) / sun_color, axis=-1)
            samples.append(np.where(ok, implied, np.nan)[where])
    st = np.stack(samples, 0)
    out = np.full(st.shape[1], -1.0)
    has = np.isfinite(st).any(0)
    out[has] = np.nanmedian(st[:, has], axis=0)
    full = np.full((h, w), -1.0)
    full[where] = out
    return full


def analyse(args):
    scene = _native.load_scene(args.scene)
    V, F = np.asarray(scene.proxy.vertices, np.float64), np.asarray(scene.proxy.triangles)
    VN = vertex_normals(V, F)
    tracer = _native.RayTracer(scene.proxy)
    omega = np.asarray(scene.sun_direction, np.float64)
    diag = np.linalg.norm(V.max(0) - V.min(0))
    with open(os.path.join(args.out, "lighting.json")) as fh:
        sun_color = np.asarray(json.load(fh)["sun"]["color"])
    nviews = len(scene.views)
    with open(os.path.join(args.scene, "gt", "lighting.json")) as fh:
        gt_sun_color = np.asarray(json.load(fh)["sun_color"], np.float64)
    # Pass 1: maps, our visibility, GT; per vertex and view the votes of our (and the GT's) v >= 0.5
    # at the pixels whose dominant barycentric is that vertex.
    votes = {key: np.zeros((nviews, len(V))) for key in ("all", "ours", "gt")}
    views = []
    for k, view in enumerate(scene.views):
        maps = _native.render_view_maps(tracer, view.camera)
        tri, bary = maps["triangle_id"], maps["barycentric"]
        covered = tri >= 0
        vid = F[np.where(covered, tri, 0)]
        position = (bary[..., :, None] * V[vid]).sum(-2)
        normal = (bary[..., :, None] * VN[vid]).sum(-2)
        normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        gt_dir = os.path.join(args.scene, "gt", view.name)
        gt_v = next(iter(channels(os.path.join(gt_dir, "visibility.exr")).values()))
        sky = next(iter(channels(os.path.join(gt_dir, "sky_mask.exr")).values())) > 0.5
        valid = covered & ~sky & np.asarray(view.valid).astype(bool)
        layers = channels(os.path.join(args.out, "layers", view.name + ".exr"))
        vis = layers["visibility.V"]
        dominant = np.take_along_axis(vid, bary.argmax(-1)[..., None], -1)[..., 0][valid]
        np.add.at(votes["all"][k], dominant, 1.0)
        np.add.at(votes["ours"][k], dominant, (vis[valid] >= 0.5).astype(float))
        np.add.at(votes["gt"][k], dominant, (gt_v[valid] >= 0.5).astype(float))
        gt_sun = _native.read_channels(os.path.join(gt_dir, "sun_shading.exr"))[0][..., :3].sum(-1)
        views.append(dict(name=view.name, covered=covered, valid=valid, position=position, normal=normal,
                          flat_normal=maps["normal_world"], vid=vid, bary=bary, gt_v=gt_v, vis=vis, layers=layers,
                          gt_cosine=gt_sun / max(float(gt_sun_color.sum()), 1e-9),
                          rgb=np.where(np.isfinite(np.asarray(view.image)), np.asarray(view.image), 0.0)))
    # Pass 2: the features on each view's population.
    rows, pooled, dump = [], {}, {}
    pooled_lit, called_lit = {}, []  # the facing-away pixels called lit, and their GT shadow
    budget = {}  # zone -> (false shadow, false light) px over the views
    gt_cosines = []  # the GT sun cosine (GT S_sun / L_sun,gt) of the population's GT-lit pixels
    f1_now, f1_flip_oracle, f1_facing_oracle = [], [], []
    for k, d in enumerate(views):
        cos = d["normal"] @ omega
        facing = d["valid"] & (cos <= GRAZING)
        sunward = d["valid"] & (cos > GRAZING)
        pop = facing & (d["vis"] < 0.5)
        gt_lit, gt_shadow, ours = d["gt_v"] >= 0.5, d["gt_v"] < 0.5, d["vis"] < 0.5
        m = d["valid"]
        counts = (int((ours & gt_shadow & m).sum()), int((ours & ~gt_shadow & m).sum()),
                  int((~ours & gt_shadow & m).sum()))
        f1_now.append(f1_after_flip(counts, gt_lit[pop], np.zeros(int(pop.sum()), bool)))
        f1_flip_oracle.append(f1_after_flip(counts, gt_lit[pop], gt_lit[pop]))
        s = np.where(facing, gt_shadow, ours)
        tp, fp, fn = (s & gt_shadow & m).sum(), (s & ~gt_shadow & m).sum(), (~s & gt_shadow & m).sum()
        f1_facing_oracle.append(f1_of(tp, fp, fn))
        # Where the wrong pixels sit: facing away, or sun-facing at a distance from the terminator.
        to_terminator = distance_to(facing, 10)
        for zone, where in (("facing away", facing), ("sun-facing <= 2 px", sunward & (to_terminator <= 2)),
                            ("sun-facing 3-9 px", sunward & (to_terminator > 2) & (to_terminator < 10)),
                            ("sun-facing >= 10 px", sunward & (to_terminator >= 10))):
            z = budget.setdefault(zone, np.zeros(2, int))
            z += [int((ours & gt_lit & where).sum()), int((~ours & gt_shadow & where).sum())]
        if args.overlay:
            # The photo with: facing away, called shadow, GT lit green, GT shadow tinted red;
            # sun-facing false shadow yellow, false light cyan.
            marked = d["rgb"].copy()
            marked[pop & gt_shadow] = 0.5 * marked[pop & gt_shadow] + [0.5, 0.0, 0.0]
            for where, colour in ((pop & gt_lit, [0, 1, 0]), (sunward & ours & gt_lit, [1, 1, 0]),
                                  (sunward & ~ours & gt_shadow, [0, 1, 1])):
                marked[where] = colour
            os.makedirs(args.overlay, exist_ok=True)
            _native.write_image(os.path.join(args.overlay, d["name"] + ".exr"),
                                np.concatenate([d["rgb"], marked], 1).astype(np.float32))
        f = {"cos": cos, "cos_triangle": d["flat_normal"] @ omega}
        for r in (3, 6, 12):
            n = box_sum(d["normal"] * d["covered"][..., None], r)
            f[f"cos_smooth{r}"] = (n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)) @ omega
        f["neg_dist_terminator"] = -distance_to(sunward).astype(float)
        lit_sunward = sunward & ~ours
        for r in (3, 6):
            ns, nl = box_sum(sunward.astype(float), r), box_sum(lit_sunward.astype(float), r)
            f[f"lit_frac{r}"] = np.where(ns > 0, nl / np.maximum(ns, 1), 0.5)
        if args.photometric:
            lay = d["layers"]
            refl = np.stack([lay[f"reflectance.{c}"] for c in "RGB"], -1)
            env = sum(np.stack([lay[f"{n}.{c}"] for c in "RGB"], -1) for n in ("sky_shading", "indirect_shading"))
            for r in (5, 10):
                f[f"implied_cos{r}"] = implied_cosine(d["rgb"], refl, env, sun_color, lit_sunward, facing, r)
        # Shadow rays from the facing-away points along ω, ignoring the normal.
        idx = np.nonzero(facing)
        origins = d["position"][idx].astype(np.float32)
        dirs = np.tile(omega.astype(np.float32), (len(origins), 1))
        eps = np.float32(1e-4 * diag)
        t_first = np.asarray(tracer.intersect(origins, dirs, eps, np.inf)["t"])
        hit = np.isfinite(t_first)
        beyond = origins + dirs * (np.where(hit, t_first, 0.0)[:, None].astype(np.float32) + eps)
        occluded_beyond = np.asarray(tracer.occluded(beyond, dirs, eps, np.inf)) & hit
        lifted = origins + d["normal"][idx].astype(np.float32) * np.float32(5e-3 * diag)
        occluded_lifted = np.asarray(tracer.occluded(lifted, dirs, eps, np.inf))
        for name, values in (("neg_chord", -np.minimum(np.where(hit, t_first, np.inf), 10 * diag)),
                             ("not_occ_beyond", 1.0 - occluded_beyond),
                             ("not_occ_normal_offset", 1.0 - occluded_lifted)):
            full = np.zeros(pop.shape)
            full[idx] = values
            f[name] = full
        # Multi-view: the other views' votes at the pixel's triangle vertices, barycentric-weighted.
        others = [j for j in range(nviews) if j != k]
        weight = (d["bary"] * votes["all"][others].sum(0)[d["vid"]]).sum(-1)
        for name, key in (("mv_lit_frac", "ours"), ("oracle_mv_gt_frac", "gt")):
            lit = (d["bary"] * votes[key][others].sum(0)[d["vid"]]).sum(-1)
            f[name] = np.where(weight > 0, lit / np.maximum(weight, 1e-9), 0.5)
        f["mv_count"] = weight
        gt_cosines.append(d["gt_cosine"][pop & gt_lit])
        row = {"name": d["name"], "facing": int(facing.sum()), "population": int(pop.sum()),
               "population_gt_lit": int((pop & gt_lit).sum()),
               "facing_called_lit": int((facing & ~ours).sum()),
               "facing_called_lit_gt_shadow": int((facing & ~ours & gt_shadow).sum()),
               "auc": {name: auc(v[pop], gt_lit[pop]) for name, v in f.items()},
               # the other population: facing away, called lit; AUC of -feature for GT shadow
               "auc_called_lit": {name: auc(-v[facing & ~ours], gt_shadow[facing & ~ours]) for name, v in f.items()}}
        rows.append(row)
        dump[f"v{k}_counts"] = np.array(counts)
        dump[f"v{k}_gt_lit"] = gt_lit[pop]
        lit_pop = facing & ~ours
        called_lit.append((lit_pop, gt_shadow[lit_pop]))
        for name, v in f.items():
            pooled.setdefault(name, []).append(v[pop])
            pooled_lit.setdefault(name, []).append(v[lit_pop])
            dump[f"v{k}_{name}"] = v[pop]
    labels = [dump[f"v{k}_gt_lit"] for k in range(nviews)]
    counts = [dump[f"v{k}_counts"] for k in range(nviews)]
    print(f"{sum(r['population'] for r in rows)} facing-away px called shadow, "
          f"{sum(r['population_gt_lit'] for r in rows)} of them GT lit; "
          f"{sum(r['facing_called_lit'] for r in rows)} facing-away px called lit, "
          f"{sum(r['facing_called_lit_gt_shadow'] for r in rows)} of them GT shadow")
    print(f"mean shadow F1 now {np.mean(f1_now):.4f}; oracle flip of the population {np.mean(f1_flip_oracle):.4f}; "
          f"GT v on every facing-away px {np.mean(f1_facing_oracle):.4f}")
    lit_cos = np.concatenate(gt_cosines)
    if lit_cos.size:
        print(f"GT sun cosine of the GT-lit ones: quartiles {np.quantile(lit_cos, 0.25):.3f} / "
              f"{np.median(lit_cos):.3f} / {np.quantile(lit_cos, 0.75):.3f}")
    print("wrong px by zone (distance to the proxy's terminator): " + "; ".join(
        f"{zone} {z[0]} false shadow / {z[1]} false light" for zone, z in budget.items()))
    print("view       population  GT lit   called lit  (GT shadow)")
    for r in rows:
        print(f"{r['name']:10s} {r['population']:10d} {r['population_gt_lit']:7d} {r['facing_called_lit']:11d} "
              f"{r['facing_called_lit_gt_shadow']:8d}")
    features = {}
    for name, parts in pooled.items():
        values = np.concatenate(parts)
        best_f1, best_t = float(np.mean(f1_now)), None
        for t in thresholds(values):
            f1 = float(np.mean([f1_after_flip(counts[k], labels[k], pooled[name][k] >= t) for k in range(nviews)]))
            if f1 > best_f1 + 1e-12:
                best_f1, best_t = f1, float(t)
        # The other direction: called-lit facing-away pixels below a threshold set shadow.
        lit_values = np.concatenate(pooled_lit[name])
        best_f1_b, best_t_b = float(np.mean(f1_now)), None
        for t in thresholds(lit_values):
            f1 = float(np.mean([f1_after_shadow(counts[k], called_lit[k][1], pooled_lit[name][k] < t)
                                for k in range(nviews)]))
            if f1 > best_f1_b + 1e-12:
                best_f1_b, best_t_b = f1, float(t)
        features[name] = {"auc": auc(values, np.concatenate(labels)), "best_f1": best_f1, "threshold": best_t,
                          "auc_called_lit": auc(-lit_values, np.concatenate([c[1] for c in called_lit])),
                          "best_f1_called_lit": best_f1_b, "threshold_called_lit": best_t_b}
        per_view = " ".join(f"{r['auc'][name]:.2f}" for r in rows)
        print(f"{name:22s} AUC {features[name]['auc']:.3f}  best F1 {best_f1:.4f} (>= {best_t})  per view {per_view}")
        print(f"{'':22s} called lit: AUC(GT shadow) {features[name]['auc_called_lit']:.3f}  best F1 {best_f1_b:.4f} "
              f"(< {best_t_b})")
    if args.npz:
        np.savez(args.npz, **dump)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"views": rows, "features": features, "f1_now": float(np.mean(f1_now)),
                       "wrong_by_zone": {zone: z.tolist() for zone, z in budget.items()},
                       "f1_flip_oracle": float(np.mean(f1_flip_oracle)),
                       "f1_facing_oracle": float(np.mean(f1_facing_oracle))}, fh, indent=1)


def fit_logistic(x, y, lam=1e-3, tol=1e-6, max_iterations=300):
    """L2-regularised logistic regression by Newton's method; returns (predict, weights, gradient norm)."""
    mu, sd = x.mean(0), x.std(0) + 1e-9
    design = lambda z: np.c_[(z - mu) / sd, np.ones(len(z))]  # noqa: E731
    a, w = design(x), np.zeros(x.shape[1] + 1)
    g = np.zeros_like(w)
    for _ in range(max_iterations):
        p = 1 / (1 + np.exp(-a @ w))
        g = a.T @ (p - y) + lam * w
        if np.abs(g).max() < tol:
            break
        w -= np.linalg.solve((a * (p * (1 - p))[:, None]).T @ a + lam * np.eye(len(w)), g)
    return (lambda z: 1 / (1 + np.exp(-design(z) @ w))), w, float(np.abs(g).max())


def combine(args):
    files = [np.load(p) for p in args.combine]
    views = sorted({int(k[1:].split("_")[0]) for k in files[0].files})
    names = sorted({k.split("_", 1)[1] for k in files[0].files} - {"counts", "gt_lit", "oracle_mv_gt_frac"})

    def features(z, k):
        cols = []
        for n in names:
            v = z[f"v{k}_{n}"].astype(float)
            if n == "mv_count":
                v = np.log1p(v)
            if n == "neg_chord":
                v = np.clip(v, -1, 0)
            if n == "neg_dist_terminator":
                v = np.clip(v, -10, 0)
            cols.append(v)
        return np.stack(cols, 1)

    def mean_f1(z, flips):
        return float(np.mean([f1_after_flip(z[f"v{k}_counts"], z[f"v{k}_gt_lit"], flips[k]) for k in views]))

    train = files[args.train]
    xs = {k: features(train, k) for k in views}
    predict, w, grad = fit_logistic(np.concatenate([xs[k] for k in views]),
                                    np.concatenate([train[f"v{k}_gt_lit"] for k in views]).astype(float))
    print(f"features: {', '.join(names)}; fitted on {args.combine[args.train]} (gradient {grad:.1e})")
    for path, z in zip(args.combine, files):
        x = {k: features(z, k) for k in views}
        base = mean_f1(z, {k: np.zeros(len(z[f'v{k}_gt_lit']), bool) for k in views})
        scored = [mean_f1(z, {k: predict(x[k]) >= t for k in views}) for t in (0.5, 0.6)]
        oracle = mean_f1(z, {k: z[f"v{k}_oracle_mv_gt_frac"] >= 0.5 for k in views})
        print(f"{path}: F1 now {base:.4f}; combined >= 0.5 / 0.6 {scored[0]:.4f} / {scored[1]:.4f}; "
              f"GT multi-view vote >= 0.5 (oracle) {oracle:.4f}")
    # Leave one view out inside the training file.
    held = []
    for k in views:
        rest = [j for j in views if j != k]
        p, _, _ = fit_logistic(np.concatenate([xs[j] for j in rest]),
                               np.concatenate([train[f"v{j}_gt_lit"] for j in rest]).astype(float))
        best_t = max(np.linspace(0.3, 0.95, 14), key=lambda t: np.mean(
            [f1_after_flip(train[f"v{j}_counts"], train[f"v{j}_gt_lit"], p(xs[j]) >= t) for j in rest]))
        held.append(f1_after_flip(train[f"v{k}_counts"], train[f"v{k}_gt_lit"], p(xs[k]) >= best_t))
    print(f"leave-one-view-out on {args.combine[args.train]}: {np.mean(held):.4f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?")
    ap.add_argument("out", nargs="?")
    ap.add_argument("--npz", help="write the population's features (input of --combine)")
    ap.add_argument("--photometric", action="store_true", help="also the implied-cosine features (slow)")
    ap.add_argument("--json")
    ap.add_argument("--overlay", metavar="DIR", help="write DIR/<view>.exr: the photo beside the marked errors")
    ap.add_argument("--combine", nargs="+", metavar="NPZ", help="logistic combination across these feature files")
    ap.add_argument("--train", type=int, default=0, help="index in --combine of the file to fit on")
    a = ap.parse_args()
    if a.combine:
        if not 0 <= a.train < len(a.combine):
            ap.error(f"--train {a.train}: expected an index below {len(a.combine)}")
        combine(a)
    elif a.scene and a.out:
        analyse(a)
    else:
        ap.error("expected SCENE OUT, or --combine NPZ ...")
