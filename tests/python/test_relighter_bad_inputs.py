"""The Python Relighter on bad input: a sun it cannot light with, or a layers file that is missing,
truncated or not a layers file, is a ValueError that names the problem (and the file), never a
crash, a hang or NaN pixels."""
import math
import re
import shutil

import numpy as np
import pytest


@pytest.fixture()
def out(decomposed_fixture, tmp_path):
    """A private copy of the decomposed fixture, so a test may break its layers."""
    dst = tmp_path / "out"
    shutil.copytree(decomposed_fixture, dst)
    return dst


@pytest.mark.parametrize("sun, message", [
    ((0.0, 0.0, 0.0), "non-zero, finite"),
    ((math.nan, 0.2, 0.9), "non-zero, finite"),
    ((0.1, math.inf, 0.9), "non-zero, finite"),
    ((0.3, 0.2, -0.5), "above the horizon"),
    ((1.0, 0.0, 0.0), "above the horizon"),  # on it: elevation 0
])
def test_a_bad_sun_is_a_value_error_in_every_call(native, decomposed_fixture, sun, message):
    r = native.Relighter(str(decomposed_fixture), "front")
    calls = {"relight": r.relight, "relight_with_visibility": r.relight_with_visibility,
             "visibility": r.visibility, "relight_timings": r.relight_timings, "blender_images": r.blender_images,
             "weights": r.weights}
    for name, call in calls.items():
        with pytest.raises(ValueError, match=message):
            call(sun)
            pytest.fail(f"{name}{sun} did not raise")
    relit = r.relight((0.2, 0.6, 0.5))  # the relighter is still usable after the errors
    assert np.isfinite(relit).all()


def test_missing_layers_file_is_named(native, out):
    layers = out / "layers" / "side.exr"
    layers.unlink()
    for view in ("side", "front"):  # its own view, and another: the fused caster reads every view's layers
        with pytest.raises(ValueError, match=re.escape(str(layers)) + ".*not found"):
            native.Relighter(str(out), view)


def test_truncated_layers_file_is_named(native, out):
    layers = out / "layers" / "front.exr"
    layers.write_bytes(layers.read_bytes()[:300])
    with pytest.raises(ValueError, match=re.escape(str(layers))):
        native.Relighter(str(out), "front")


def test_foreign_or_resized_layers_file_is_named(native, out):
    layers = out / "layers" / "back.exr"
    data, _ = native.read_channels(str(layers))
    native.write_image(str(layers), np.ascontiguousarray(data[..., :3]))  # an RGB image: no layer channels
    with pytest.raises(ValueError, match=re.escape(str(layers)) + ".*missing channel 'reflectance.R'"):
        native.Relighter(str(out), "back")
    native.write_image(str(layers), np.ascontiguousarray(data[:-2, :, :3]))
    with pytest.raises(ValueError, match=re.escape(str(layers)) + ".*expected"):
        native.Relighter(str(out), "back")
