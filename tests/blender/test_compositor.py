"""The "Sunshift Relight" compositor group in real Blender equals the relight formula computed in
numpy from the layers EXR, on the decompose output of the bundled sample; fed by the live relight
for a new sun, it equals the native relight; the live image follows the lamp and the time slider;
Bake Relit Plates writes every view."""
import os

import numpy as np
import pytest

from conftest import SOURCE_DIR, result_of

SAMPLE = os.path.join(SOURCE_DIR, "samples", "courtyard")
VIEW = "view_003"
W_SUN, W_SKY, W_IND = 0.7, (1.1, 0.9, 0.8), 1.3  # away from 1 so that a swapped input shows
NEW_SUN = (0.2, 0.6, 0.5)  # the photographed one is (0.54, -0.54, 0.64): shadows swing round
# float32 arithmetic in a different order: a few ulps of the largest values.
TOLERANCE_RELATIVE = 1e-5
# The compositor converts the v' colour to grey and multiplies in its own order: float32 rounding.
RELIGHT_TOLERANCE_RELATIVE = 1e-5


def test_compositor_group_equals_the_formula(run_blender, tmp_path):
    from sunshift import _native
    out, render, relit_render = tmp_path / "out", tmp_path / "recombined.exr", tmp_path / "relit.exr"
    result = result_of(run_blender("bl_compositor_check.py", SAMPLE, out, render, VIEW, W_SUN, *W_SKY, W_IND,
                                   relit_render, *NEW_SUN))
    assert result["first_view"] == "view_000" and result["shown_first"] == "Sunshift view_000 layers"
    assert result["resolution"] == [320, 240]
    assert result["nodes"] == ["Sunshift Composite", "Sunshift Layers", "Sunshift Relight", "Sunshift Viewer"]
    assert result["group_inputs"] == ["Reflectance", "Sun Shading", "Sky Shading", "Indirect Shading",
                                      "Visibility", "w_sun", "w_sky", "w_ind"]

    data, names = _native.read_channels(str(out / "layers" / f"{VIEW}.exr"))
    layer = lambda name, chans="RGB": np.stack([data[..., names.index(f"{name}.{c}")] for c in chans], -1)
    r, s_sun, s_sky, s_ind = (layer(n) for n in ("reflectance", "sun_shading", "sky_shading", "indirect_shading"))
    v = layer("visibility", "V")
    expected = r * (W_IND * s_ind + np.asarray(W_SKY, np.float32) * s_sky + W_SUN * v * s_sun)

    got, got_names = _native.read_channels(str(render))
    assert got_names[:3] == ["R", "G", "B"] and got.shape == (240, 320, len(got_names))
    got = got[..., :3]
    assert np.isfinite(got).all()
    scale = float(np.abs(expected).max())
    assert scale > 0.1  # a real image, not black
    max_abs = float(np.abs(got - expected).max())
    print(f"compositor vs numpy on {VIEW}: max abs {max_abs:.3g}, max |expected| {scale:.3g}, "
          f"relative {max_abs / scale:.3g}")
    assert max_abs <= TOLERANCE_RELATIVE * scale, (max_abs, scale)
    # The unweighted recombination differs from this one by far more than the tolerance.
    unweighted = r * (s_ind + s_sky + v * s_sun)
    print(f"unweighted recombination vs weighted: max abs {np.abs(unweighted - expected).max():.3g}")
    assert np.abs(unweighted - expected).max() > 100 * TOLERANCE_RELATIVE * scale

    # --- Relight ------------------------------------------------------------------------------------
    # The live image is the native Relighter's output, after the lamp turned and after a frame change
    # (through Blender's float image buffer: an ulp or so).
    assert result["native_max"] > 0.1
    for key in ("photographed_relit_vs_native", "live_vs_native", "frame_vs_native"):
        assert result[key] <= 1e-6 * result["native_max"], (key, result[key])
    assert result["lamp_vs_photographed_deg"] < 1e-3  # Set Sun from Scene points the lamp at the photographed sun
    assert 5.0 < result["halfway_angle_deg"] < 60.0
    assert result["group_w_sun"] == pytest.approx(result["new_sun_weights"]["sun"], rel=1e-6)
    assert result["status"].startswith("Live relight: 'view_003'")
    assert result["below_horizon_status"].startswith("Live relight stopped: ") and \
        "above the horizon" in result["below_horizon_status"] and not result["live_after_error"]
    # The compositor fed v', S_sun' and the native weights equals the native relight where the proxy
    # covers (elsewhere the native keeps the photo and recolours the sky).
    covered = np.load(tmp_path / "covered.npy")
    native = np.load(tmp_path / "native_relit.npy")
    got, _ = _native.read_channels(str(relit_render))
    assert 0.5 * covered.size < covered.sum() == result["covered_pixels"]
    diff = np.abs(got[..., :3] - native)[covered]
    scale = float(np.abs(native[covered]).max())
    print(f"compositor vs native relight on {VIEW} (covered pixels): max abs {diff.max():.3g}, "
          f"max |native| {scale:.3g}, relative {diff.max() / scale:.3g}")
    assert diff.max() <= RELIGHT_TOLERANCE_RELATIVE * scale
    # Not trivially equal: the new sun moved the shadows.
    print(f"native relight for the new sun vs the weighted photographed-sun recombination: max abs "
          f"{np.abs(native - expected)[covered].max():.3g}")
    assert np.abs(native - expected)[covered].max() > 0.1 * scale
    # Baked plates: every view's EXR and PNG, the active view's equal to the live relight.
    assert result["baked_files"] == sorted([f"view_{i:03d}.{e}" for i in range(12) for e in ("exr", "png")] +
                                           ["relight.json"])
    assert result["baked_vs_native"] <= 1e-3 * scale  # the EXR may store half floats
    assert len(result["baked_images"]) == 12
