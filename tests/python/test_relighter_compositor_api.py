"""Relighter.sun_cosine and .covered, which the Blender compositor group recombines with: for the
photographed sun, L_sun · sun_cosine is the layers' S_sun where the proxy covers, and the
recombination R · (S_ind + S_sky + v' · L_sun · cosine) with the native weights gives the native
relit pixels for a new sun."""
import json

import numpy as np
import pytest



@pytest.fixture()
def decomposed(decomposed_fixture):
    return decomposed_fixture


def rgb(data, names, layer):
    return np.stack([data[..., names.index(f"{layer}.{c}")] for c in "RGB"], -1)


def test_cosine_and_covered_recombine_to_the_native_relight(native, decomposed):
    lighting = json.loads((decomposed / "lighting.json").read_text())
    sun_color = np.asarray(lighting["sun"]["color"], np.float32)
    for view in ("front", "side", "back"):
        r = native.Relighter(str(decomposed), view)
        data, names = native.read_channels(str(decomposed / "layers" / f"{view}.exr"))
        covered = r.covered
        assert covered.dtype == bool and covered.shape == (r.height, r.width) and covered.sum() > 100
        cosine = r.sun_cosine(r.sun_direction)
        assert cosine.shape == covered.shape and (cosine >= 0).all() and (cosine[~covered] == 0).all()
        np.testing.assert_allclose((cosine[..., None] * sun_color)[covered], rgb(data, names, "sun_shading")[covered],
                                   rtol=1e-5, atol=1e-6)
        new_sun = (0.2, 0.6, 0.5)
        w = r.weights(new_sun)
        v = r.visibility(new_sun)
        s_sun = r.sun_cosine(np.asarray(new_sun) * 3.0)[..., None] * sun_color  # any length: normalised
        ours = rgb(data, names, "reflectance") * (
            np.asarray(w["indirect"], np.float32) * rgb(data, names, "indirect_shading") +
            np.asarray(w["sky"], np.float32) * rgb(data, names, "sky_shading") +
            np.asarray(w["sun"], np.float32) * v[..., None] * s_sun)
        relit = r.relight(new_sun)
        np.testing.assert_allclose(ours[covered], relit[covered], rtol=1e-5, atol=1e-6)
        assert np.abs(relit - r.relight(r.sun_direction))[covered].max() > 1e-3  # the sun did move
    with pytest.raises(ValueError, match="finite non-zero"):
        r.sun_cosine((0.0, 0.0, 0.0))
