"""Ground-truth layers from Cycles passes: pure numpy, no Blender (so it can be tested anywhere).

Inputs: the passes of render A (full lighting) and B (sun only, direct only) of one view, as
{pass: (H, W[, C]) float32}, rows top to bottom (render_gt.py renders them). Shading = irradiance/π,
Cycles' own unit for DiffDir/DiffInd:
  R      = DiffCol(A)
  S_ind  = DiffInd(A)
  S_sky  = DiffDir(A) - DiffDir(B)                 (direct light from the sky alone)
  S_sun  = L_sun · max(0, n·ω_sun),  n = world Normal pass of A, renormalised   (unshadowed)
  v_sun  = clip(ΣDiffDir(B) / ΣS_sun, 0, 1) where n·ω_sun > COS_MIN, else 0   (Σ over R, G, B)
Sky pixels (Depth >= 1e9): R = S_* = 0, v = 1, sky_mask = 1.
For a relit sun ω' only S_sun' and v' are derived, from its sun-only render B' alone (its Normal and
Depth passes stand in for A's): sun_layers_from_sun_render.
Cycles' Combined(A) = DiffCol × (DiffDir + DiffInd) for diffuse-only materials, so the layers give
back the image except where a pixel mixes sky or several surfaces (README "Validation").
"""

import numpy as np

SKY_DEPTH_M = 1e9  # Cycles writes 1e10 to Depth.Z where a camera ray escapes
COS_MIN = 1e-3  # below this the sun grazes the surface: v is undefined, DESIGN says v = 0


def layers_from_passes(a, b, sun_dir, sun_color):
    """The GT layers of one view from render A (full) and B (sun only); see module doc."""
    sky = a["Depth"] >= SKY_DEPTH_M
    sun_shading, visibility = _sun_layers(a["Normal"], b["DiffDir"], sky, sun_dir, sun_color)
    layers = {
        "reflectance": a["DiffCol"],
        "sun_shading": sun_shading,
        "sky_shading": a["DiffDir"] - b["DiffDir"],
        "indirect_shading": a["DiffInd"],
        "visibility": visibility,
    }
    return _fill_sky(layers, sky)


def sun_layers_from_sun_render(b, sun_dir, sun_color):
    """{"sun_shading", "visibility"} of one view for another sun, from its sun-only render B' alone.

    Same formulas and sky convention as layers_from_passes, with n = Normal(B') and sky = Depth(B'):
    the Normal and Depth passes come from the camera rays, which do not depend on the lighting.
    Used for gt/relit/<tag>/<name>/ (make_scene.render_relit_gt_layers).
    """
    sky = b["Depth"] >= SKY_DEPTH_M
    sun_shading, visibility = _sun_layers(b["Normal"], b["DiffDir"], sky, sun_dir, sun_color)
    return _fill_sky({"sun_shading": sun_shading, "visibility": visibility}, sky)


def _sun_layers(n, direct_sun, sky, sun_dir, sun_color):
    """(S_sun unshadowed, v_sun) from a Normal pass and the sun-only DiffDir; sky not yet filled."""
    cos = n @ np.asarray(sun_dir, np.float32)
    # The Normal pass is pixel-filtered: renormalise so the cosine is that of a unit normal.
    cos = cos / np.maximum(np.linalg.norm(n, axis=-1), 1e-6)
    cos = np.where(sky, 0.0, np.maximum(cos, 0.0))
    sun_shading = cos[..., None] * np.asarray(sun_color, np.float32)
    lum = sun_shading.sum(-1)
    ratio = direct_sun.sum(-1) / np.maximum(lum, 1e-12)
    visibility = np.where(cos > COS_MIN, np.clip(ratio, 0.0, 1.0), 0.0)
    return sun_shading, visibility


def _fill_sky(layers, sky):
    """Sky pixels: every shading and reflectance 0, visibility 1; adds sky_mask; float32."""
    for k in layers:
        fill = 1.0 if k == "visibility" else 0.0
        mask = sky if layers[k].ndim == 2 else sky[..., None]
        layers[k] = np.where(mask, fill, layers[k]).astype(np.float32)
    layers["sky_mask"] = sky.astype(np.float32)
    return layers


def measured_sun_scale(b, a, sun_dir, lamp_color, lamp_strength):
    """median over well-lit pixels of DiffDir(B) / (cos · colour · strength), per channel.

    Equals 1/π if Cycles' sun lamp convention is E·cos/π in DiffDir (what lighting.py assumes).
    'Well lit' = cosine > 0.3, not sky, and B within 0.1 % of the brightest ratio (fully unshadowed).
    """
    sky = a["Depth"] >= SKY_DEPTH_M
    n = a["Normal"]
    cos = (n @ np.asarray(sun_dir, np.float32)) / np.maximum(np.linalg.norm(n, axis=-1), 1e-6)
    ok = (~sky) & (cos > 0.3)
    if ok.sum() < 10:
        return None
    ratios = b["DiffDir"][ok] / (cos[ok, None] * np.asarray(lamp_color, np.float32) * lamp_strength)
    lit = ratios.sum(-1) > 0.999 * np.percentile(ratios.sum(-1), 90)
    return [float(np.median(ratios[lit, c])) for c in range(3)]
