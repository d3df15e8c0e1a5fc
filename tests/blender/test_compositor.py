"""The "Sunshift Relight" compositor group in real Blender equals the relight formula computed in
numpy from the layers EXR, on the decompose output of the bundled sample."""
import os

import numpy as np

from conftest import SOURCE_DIR, result_of

SAMPLE = os.path.join(SOURCE_DIR, "samples", "courtyard")
VIEW = "view_003"
W_SUN, W_SKY, W_IND = 0.7, (1.1, 0.9, 0.8), 1.3  # away from 1 so that a swapped input shows
# float32 arithmetic in a different order: a few ulps of the largest values.
TOLERANCE_RELATIVE = 1e-5


def test_compositor_group_equals_the_formula(run_blender, tmp_path):
    from sunshift import _native
    out, render = tmp_path / "out", tmp_path / "relit.exr"
    result = result_of(run_blender("bl_compositor_check.py", SAMPLE, out, render, VIEW, W_SUN, *W_SKY, W_IND))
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
    assert np.abs(unweighted - expected).max() > 100 * TOLERANCE_RELATIVE * scale
