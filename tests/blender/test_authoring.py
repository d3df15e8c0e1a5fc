"""Light Like Plates (sun colour -> lamp strength and colour, env map -> World) and the projection
material, in real Blender with tiny Cycles renders."""
import json
import math

import numpy as np
import pytest

from conftest import result_of

SUN_DIRECTION = (0.5, -0.3, 0.81)
SUN_COLOR = (1.2, 1.0, 0.7)  # L_sun, shading units (irradiance / π)


def tilted_frame():
    """A right-handed frame whose up is 20 degrees off Z (a sloping main plane), turned 30 degrees."""
    a, b = math.radians(20.0), math.radians(30.0)
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    rz = np.array([[math.cos(b), -math.sin(b), 0], [math.sin(b), math.cos(b), 0], [0, 0, 1]])
    return rz @ rx


@pytest.fixture()
def lighting_out(tmp_path):
    """An out folder with lighting.json and an envmap.exr whose texels hold their (x, y) index."""
    from sunshift import _native
    out = tmp_path / "out"
    out.mkdir()
    w, h = 256, 128
    ys, xs = np.mgrid[0:h, 0:w]
    env = np.stack([xs, ys, np.full_like(xs, 7)], -1).astype(np.float32)
    _native.write_image(str(out / "envmap.exr"), env, [], False)
    frame = tilted_frame()
    doc = {"format": "sunshift-lighting/1",
           "sun": {"direction": list(SUN_DIRECTION), "color": list(SUN_COLOR)},
           "environment_map": {"width": w, "height": h, "frame": frame.T.tolist()}}
    (out / "lighting.json").write_text(json.dumps(doc))
    return out


def test_light_like_plates_and_projection(run_blender, lighting_out, extended_scene, tmp_path):
    renders = tmp_path / "renders"
    renders.mkdir()
    result = result_of(run_blender("bl_authoring_check.py", lighting_out, extended_scene, renders))

    print("sun plane rendered", result["sun_plane_rendered"], "expected", result["sun_plane_expected"],
          "projection", result["projection"])
    # Lamp: E = π max(L_sun), colour L_sun / max; aimed along the sun.
    assert result["lamp_energy"] == pytest.approx(math.pi * 1.2, rel=1e-6)
    assert result["lamp_color"] == pytest.approx([1.0, 1.0 / 1.2, 0.7 / 1.2], rel=1e-6)
    assert result["lamp_direction_error"] < 1e-6
    # A white plane lit by that lamp alone shows L_sun · cos: the units map back.
    assert 0.3 < result["sun_plane_cos"] < 0.99
    assert result["sun_plane_rendered"] == pytest.approx(result["sun_plane_expected"], rel=2e-3)
    assert result["sun_plane_spread"] < 1e-3

    # World: each narrow camera sees exactly the texel it was aimed at, through the tilted frame.
    for (x, y), (seen_x, seen_y) in zip(result["texels"], result["texels_seen"]):
        assert seen_x == [x] * 16 and seen_y == [y] * 16, ((x, y), seen_x, seen_y)

    # Projection: rendered from its own camera, the projected photo is the photo.
    for view, p in result["projection"].items():
        assert p["interior_pixels"] > 100, (view, p)
        assert p["photo_max"] > 0.1
        assert p["max_abs"] < 1e-5, (view, p)
        assert p["exterior_pixels"] > 50 and p["exterior_max"] == 0.0
    assert result["nearest"] == "side"
    assert "environment_map.frame" in result["no_frame"]
