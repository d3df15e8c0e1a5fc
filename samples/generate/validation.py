"""Checks of the written ground truth, computed with numpy from the files themselves.

Owns gt/validation.json. Reads back what was written (half-float EXR), so the numbers include the
half quantisation and the visibility clipping, not just Cycles' own identity
Combined = DiffCol x (DiffDir + DiffInd).

  reconstruction  e = |R·(v·S_sun + S_sky + S_ind) - I| / max(|I|, 1e-3), per channel, non-sky pixels;
                  also on 'interior' pixels (no sky pixel in the 3x3 neighbourhood: the 1.5-px
                  Blackman-Harris filter mixes sky radiance into silhouette pixels, R·S cannot).
  shadow ratio    on upward-facing ground pixels: mean total shading in full shadow (v < 0.02) over
                  mean total shading in full light (v > 0.98); luminance = mean of R, G, B.
"""

import os

import numpy as np

import exr_io

LAYERS = ("reflectance", "sun_shading", "sky_shading", "indirect_shading")


def read_rgb(path):
    d = exr_io.read_exr(path)
    return np.stack([d["R"], d["G"], d["B"]], axis=-1)


def read_gt_view(gt_dir, name):
    view = {k: read_rgb(os.path.join(gt_dir, name, k + ".exr")) for k in LAYERS}
    view["visibility"] = exr_io.read_exr(os.path.join(gt_dir, name, "visibility.exr"))["V"]
    view["sky_mask"] = exr_io.read_exr(os.path.join(gt_dir, name, "sky_mask.exr"))["V"]
    return view


def _dilate(mask):
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= out[:, :-1].copy()
    out[:, :-1] |= out[:, 1:].copy()
    return out


def reconstruction_errors(image, gt):
    """Per-channel relative errors on all non-sky pixels and on interior (away from sky) pixels."""
    shading = gt["visibility"][..., None] * gt["sun_shading"] + gt["sky_shading"] + gt["indirect_shading"]
    err = np.abs(gt["reflectance"] * shading - image) / np.maximum(np.abs(image), 1e-3)
    sky = gt["sky_mask"] > 0.5
    return err[~sky].ravel(), err[~_dilate(sky)].ravel()


def shadow_ratio(gt, up_facing):
    """(luminance ratio, per-channel ratio, #shadow px, #lit px) of shadowed to lit ground shading."""
    v = gt["visibility"]
    total = v[..., None] * gt["sun_shading"] + gt["sky_shading"] + gt["indirect_shading"]
    shadow, lit = up_facing & (v < 0.02), up_facing & (v > 0.98)
    if shadow.sum() < 20 or lit.sum() < 20:
        return None
    s, l = total[shadow].mean(0), total[lit].mean(0)
    return float(s.mean() / l.mean()), (s / l).tolist(), int(shadow.sum()), int(lit.sum())


def _summary(err):
    return {"mean": float(err.mean()), "p95": float(np.percentile(err, 95)), "max": float(err.max()),
            "pixels": int(err.size // 3)}


def validate(scene_dir, names, up_facing_masks):
    """The gt/validation.json dictionary (without the generator-side extras added by make_scene)."""
    per_view, all_err, all_int, ratios = {}, [], [], []
    for name in names:
        image = read_rgb(os.path.join(scene_dir, "images", name + ".exr"))
        gt = read_gt_view(os.path.join(scene_dir, "gt"), name)
        err, interior = reconstruction_errors(image, gt)
        all_err.append(err)
        all_int.append(interior)
        sky = gt["sky_mask"] > 0.5
        ratio = shadow_ratio(gt, up_facing_masks[name] & ~sky)
        if ratio:
            ratios.append(ratio[0])
        v = gt["visibility"][~sky]
        lit_px = image[~sky][v > 0.98].mean(-1)
        per_view[name] = {
            "reconstruction": _summary(err), "reconstruction_interior": _summary(interior),
            "shadow_ratio_ground": None if ratio is None else
            {"luminance": ratio[0], "rgb": ratio[1], "shadow_pixels": ratio[2], "lit_pixels": ratio[3]},
            "sky_fraction": float(sky.mean()),
            "shadow_fraction": float((v < 0.5).mean()) if v.size else 0.0,
            "lit_radiance_p5_p50_p95": np.percentile(lit_px, [5, 50, 95]).tolist() if lit_px.size else None,
        }
    return {
        "reconstruction": _summary(np.concatenate(all_err)),
        "reconstruction_interior": _summary(np.concatenate(all_int)),
        "shadow_ratio_ground_luminance_mean": float(np.mean(ratios)) if ratios else None,
        "views": per_view,
    }


def read_relit_gt_view(scene_dir, tag, name):
    """The relit GT of one view for sun `tag`: image (relit Combined), sun_shading, visibility."""
    folder = os.path.join(scene_dir, "gt", "relit", tag)
    return {"image": read_rgb(os.path.join(folder, name + ".exr")),
            "sun_shading": read_rgb(os.path.join(folder, name, "sun_shading.exr")),
            "visibility": exr_io.read_exr(os.path.join(folder, name, "visibility.exr"))["V"]}


def relit_consistency(capture, relit, min_reflectance=0.05):
    """How well v' and S_sun' explain the relit render, on interior non-sky pixels with R >= 0.05.

    The relit image is I' = R·(v'·S_sun' + S_sky' + S_ind'); the sky and indirect light of the new sun
    are not rendered, so the check is on what v' leaves for them: rest' = I'/R - v'·S_sun' (mean of
    R, G, B). It must be >= 0 (light cannot be negative: v' too high would make it negative) and,
    where the pixel is in the new shadow, much smaller than where it is lit (v' too low leaves the
    sun in rest'). Returns the arrays used (for the tests) and the summary numbers."""
    sky = capture["sky_mask"] > 0.5
    ok = ~_dilate(sky) & (capture["reflectance"].min(-1) >= min_reflectance)
    r = capture["reflectance"][ok]
    v, s_sun = relit["visibility"][ok], relit["sun_shading"][ok].mean(-1)
    shading = (relit["image"][ok] / r).mean(-1)  # R >= 0.05: the division is guarded by the mask
    rest = shading - v * s_sun
    rest_capture = (capture["sky_shading"] + capture["indirect_shading"])[ok].mean(-1)
    lit_sun = s_sun > 0.2  # the sun term is large enough to be told apart from sky + indirect
    shadow, lit = lit_sun & (v < 0.02), lit_sun & (v > 0.98)
    summary = {
        "pixels": int(ok.sum()),
        "shadow_fraction": float((relit["visibility"][~sky] < 0.5).mean()) if (~sky).any() else 0.0,
        "rest_negative_fraction": float((rest < -0.02).mean()) if rest.size else 0.0,
        "rest_over_capture_median": float(np.median(rest / np.maximum(rest_capture, 1e-3))) if rest.size else None,
        "shadow_lit_shading_ratio": float(shading[shadow].mean() / shading[lit].mean())
        if shadow.sum() >= 20 and lit.sum() >= 20 else None,
    }
    return summary


def validate_relit(scene_dir, names, tags):
    """gt/relit/validation.json: relit_consistency per relit sun and view, and the worst of each."""
    gt = os.path.join(scene_dir, "gt")
    captures = {name: read_gt_view(gt, name) for name in names}
    out = {}
    for tag in tags:
        views = {name: relit_consistency(captures[name], read_relit_gt_view(scene_dir, tag, name)) for name in names}
        ratios = [v["shadow_lit_shading_ratio"] for v in views.values() if v["shadow_lit_shading_ratio"] is not None]
        out[tag] = {
            "rest_negative_fraction_max": max(v["rest_negative_fraction"] for v in views.values()),
            "shadow_lit_shading_ratio_max": max(ratios) if ratios else None,
            "views": views,
        }
    return {"relit": out}
