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


def test_relight_results_are_owned_arrays_and_timings_add_up(native, decomposed):
    """relight_with_visibility hands its buffers to numpy without a copy: the arrays must own
    valid memory after the call (and after the relighter is gone), and the reported phases must
    be consistent with the call: the same v', phases within the total."""
    r = native.Relighter(str(decomposed), "front")
    new_sun = (0.2, 0.6, 0.5)
    relit, v = r.relight_with_visibility(new_sun)
    again, v_again = r.relight_with_visibility(new_sun)
    assert relit.shape == (r.height, r.width, 3) and v.shape == (r.height, r.width)
    assert relit.dtype == np.float32 and relit.flags["C_CONTIGUOUS"] and relit.flags["WRITEABLE"]
    np.testing.assert_array_equal(relit, again)  # same input, same bytes
    np.testing.assert_array_equal(v, v_again)
    np.testing.assert_array_equal(v, r.visibility(new_sun))
    del r, again, v_again
    assert np.isfinite(relit).all() and ((v >= 0) & (v <= 1)).all()
    r = native.Relighter(str(decomposed), "front")
    # new_sun turns the sun 108 degrees in azimuth: the proxy blend's caster weight is 0, so only the
    # proxy is traced; 20 degrees: both; a move in elevation alone: the caster alone.
    x, y, z = r.sun_direction
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    turned = (x * c - y * s, x * s + y * c, z)
    raised = (0.5 * x, 0.5 * y, z)
    for sun, weight, caster, proxy in ((new_sun, 0.0, False, True), (turned, 1 - 20 / 60, True, True),
                                       (raised, 1.0, True, False)):
        t = r.relight_timings(sun)
        for phase in ("rays", "morphology", "blur", "proxy_blend", "visibility", "recombine", "sky", "total"):
            wall, cpu = t[phase]
            assert wall >= 0 and cpu >= 0, phase
        assert t["rays"][0] + t["morphology"][0] + t["blur"][0] + t["proxy_blend"][0] <= t["visibility"][0] + 1e-6
        assert t["visibility"][0] + t["recombine"][0] + t["sky"][0] <= t["total"][0] + 1e-6
        assert t["caster_weight"] == pytest.approx(weight, abs=1e-3)
        assert (t["rays_traced"] > 0) == caster and (t["proxy_rays_traced"] > 0) == proxy, sun
        assert max(t["rays_traced"], t["proxy_rays_traced"]) <= t["domain_pixels"] <= r.width * r.height


def test_blender_pixels_is_rgba_bottom_up():
    """The Blender hand-over: (H, W, 3) and (H, W) to flat RGBA with alpha 1, rows bottom-up, exactly
    what numpy's flipud/ones/repeat chain gave."""
    from sunshift import _native as native
    rng = np.random.default_rng(1)
    rgb = rng.random((5, 7, 3), dtype=np.float32)
    grey = rng.random((5, 7), dtype=np.float32)
    for image, colour in ((rgb, rgb), (grey, np.repeat(grey[..., None], 3, axis=2))):
        expected = np.ones((5, 7, 4), np.float32)
        expected[..., :3] = colour
        np.testing.assert_array_equal(native.blender_pixels(image), np.flipud(expected).ravel())
    np.testing.assert_array_equal(native.blender_pixels(rgb[::2].astype(np.float64))[:4], np.append(rgb[4, 0], 1.0))
    with pytest.raises(ValueError, match="blender_pixels"):
        native.blender_pixels(np.zeros((5, 7, 2), np.float32))


def test_blender_images_equal_the_numpy_hand_over(native, decomposed):
    """Relighter.blender_images (the live relight's one-call hand-over) gives, bit for bit, what the
    add-on built before from numpy: blender_pixels of relight_with_visibility's two images and of
    sun_cosine · L_sun; without the compositor no S_sun'; a sun below the horizon is a ValueError."""
    r = native.Relighter(str(decomposed), "back")  # the OPENCV view: sky, uncovered and shadow pixels
    sun_color = np.asarray(r.sun_color, np.float32)
    for sun in ((0.2, 0.6, 0.5), r.sun_direction):
        relit, v = r.relight_with_visibility(sun)
        got = r.blender_images(sun)
        assert len(got) == 3 and all(a.dtype == np.float32 and a.shape == (r.height * r.width * 4,) for a in got)
        np.testing.assert_array_equal(got[0], native.blender_pixels(relit))
        np.testing.assert_array_equal(got[1], native.blender_pixels(v))
        np.testing.assert_array_equal(got[2], native.blender_pixels(r.sun_cosine(sun)[..., None] * sun_color))
        assert got[2].reshape(-1, 4)[:, :3].max() > 0.5 * sun_color.max()  # lit pixels, not zeros
        without = r.blender_images(sun, sun_shading=False)
        assert without[2] is None
        np.testing.assert_array_equal(without[0], got[0])
    with pytest.raises(ValueError, match="horizon"):
        r.blender_images((0.3, 0.2, -0.5))
