"""Cycles renders of one view -> ground-truth layers written to gt/<name>/ (DESIGN.md "Image model").

Owns the render settings and the two renders per view (same camera, same seed, same spp):
  A  full lighting (sun + sky, 4 diffuse bounces): Combined, DiffCol, DiffDir, DiffInd, Normal, Depth.
  B  sun only, direct light only (world strength 0, max bounces 0): DiffDir(B) = v_sun · S_sun.
The per-pixel formulas (R = DiffCol(A), S_sky = DiffDir(A) - DiffDir(B), ...) are in gt_layers.py,
the storage precision of each file is below (NOISY_BITS / RELIT_BITS).
"""

import os

import bpy
import numpy as np

import exr_io
from gt_layers import SKY_DEPTH_M, layers_from_passes


def configure_cycles(scene, width, height, samples, seed, threads):
    """Deterministic CPU path tracing, no denoiser (not built in the Debian package), linear EXR."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False  # adaptive stopping depends on noise estimates: keep spp fixed
    c.use_denoising = False
    c.seed = seed
    c.use_animated_seed = False
    c.sample_clamp_direct = c.sample_clamp_indirect = 0.0  # clamping would bias S_ind
    c.max_bounces = c.diffuse_bounces = 4
    c.glossy_bounces = c.transmission_bounces = c.volume_bounces = c.transparent_max_bounces = 0
    c.caustics_reflective = c.caustics_refractive = False
    if hasattr(c, "use_guiding"):  # path guiding (3.4+) learns from samples: not reproducible
        c.use_guiding = False
    c.pixel_filter_type = "BLACKMAN_HARRIS"
    c.filter_width = 1.5
    scene.render.threads_mode = "FIXED"
    scene.render.threads = threads
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    layer = scene.view_layers[0]
    for p in ("use_pass_combined", "use_pass_z", "use_pass_normal", "use_pass_diffuse_color",
              "use_pass_diffuse_direct", "use_pass_diffuse_indirect"):
        setattr(layer, p, True)


def render_passes(scene, camera, path):
    """Render `camera` to a multilayer EXR at `path`; returns {pass: (H, W[, C]) float32}."""
    scene.camera = camera
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    raw = exr_io.read_exr(path)
    os.remove(path)
    layer = scene.view_layers[0].name
    out = {}
    for name, chans in (("Combined", "RGB"), ("DiffCol", "RGB"), ("DiffDir", "RGB"), ("DiffInd", "RGB"),
                        ("Normal", "XYZ"), ("Depth", "Z")):
        keys = [f"{layer}.{name}.{c}" for c in chans]
        if all(k in raw for k in keys):
            out[name] = np.stack([raw[k] for k in keys], axis=-1) if len(keys) > 1 else raw[keys[0]]
    return out


class SunOnly:
    """Context manager: world dark and no bounces, so DiffDir = direct light of the sun lamp only."""

    def __init__(self, scene):
        self.scene = scene

    def __enter__(self):
        bg = next(n for n in self.scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
        self.strength = bg.inputs["Strength"]
        self.saved = (self.strength.default_value, self.scene.cycles.max_bounces)
        self.strength.default_value = 0.0
        self.scene.cycles.max_bounces = 0
        return self

    def __exit__(self, *exc):
        self.strength.default_value, self.scene.cycles.max_bounces = self.saved
        return False


# Mantissa bits kept in the files of Monte-Carlo estimates (see README "Storage precision"): the
# dropped bits are sampling noise (per-pixel noise >= 1 % at these sample counts, rounding <= 0.39 %
# / 0.78 %), and zeroed low bits are what keeps the bundled scene under its 15 MB budget.
NOISY_BITS = 7  # capture image, sky and indirect shading (they enter the I = R·S identity)
RELIT_BITS = 6  # relit renders: only compared to estimates, by PSNR
EXACT_LAYERS = ("reflectance", "sun_shading")  # no sampling noise inside surfaces: full half precision


def write_rgb(path, rgb, mantissa_bits=10):
    """RGB half-float ZIP EXR, channels R, G, B (alpha dropped: the scene folder is opaque)."""
    exr_io.write_exr(path, {c: exr_io.round_mantissa(rgb[..., k], mantissa_bits) for k, c in enumerate("RGB")})


def write_layers(view_dir, layers):
    """gt/<name>/*.exr: RGB layers with channels R,G,B; visibility and sky_mask as channel V."""
    os.makedirs(view_dir, exist_ok=True)
    for k in ("reflectance", "sun_shading", "sky_shading", "indirect_shading"):
        write_rgb(os.path.join(view_dir, k + ".exr"), layers[k], 10 if k in EXACT_LAYERS else NOISY_BITS)
    for k in ("visibility", "sky_mask"):
        exr_io.write_exr(os.path.join(view_dir, k + ".exr"), {"V": layers[k]})


def write_relit_gt_layers(view_dir, layers):
    """gt/relit/<tag>/<name>/: sun_shading (R, G, B) and visibility (V), full half precision like
    their capture counterparts (no sky or indirect light in them: see README "Relit ground truth")."""
    os.makedirs(view_dir, exist_ok=True)
    write_rgb(os.path.join(view_dir, "sun_shading.exr"), layers["sun_shading"])
    exr_io.write_exr(os.path.join(view_dir, "visibility.exr"), {"V": layers["visibility"]})


def render_sun_only(scene, camera, path, samples):
    """Render B for the lamp's current direction at `samples` spp (restored after); returns its passes."""
    saved = scene.cycles.samples
    scene.cycles.samples = samples
    try:
        with SunOnly(scene):
            return render_passes(scene, camera, path)
    finally:
        scene.cycles.samples = saved


def render_view_gt(scene, camera, tmp_dir, sun_dir, sun_color):
    """Renders A and B for one view; returns (Combined RGB, layers, up-facing mask, sun scale)."""
    a = render_passes(scene, camera, os.path.join(tmp_dir, camera.name + "_A.exr"))
    with SunOnly(scene):
        b = render_passes(scene, camera, os.path.join(tmp_dir, camera.name + "_B.exr"))
    layers = layers_from_passes(a, b, sun_dir, sun_color)
    up = (a["Normal"][..., 2] > 0.99) & (a["Depth"] < SKY_DEPTH_M)
    return a["Combined"][..., :3], layers, up, (a, b)
