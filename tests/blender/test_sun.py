"""The Sun lamp operators and the sidebar panel in real Blender."""
from conftest import FIXTURE, result_of


def test_sun_lamp_from_scene_points_and_refusals(run_blender, below_horizon_scene):
    result = result_of(run_blender("bl_sun_check.py", FIXTURE, below_horizon_scene))
    # The lamp's -Z axis equals -omega to float precision for every way of setting it.
    for key in ("scene_sun_error", "cursor_points_error", "vertices_error", "after_refusals",
                "after_vertex_refusals", "after_sun_from_time", "after_bad_scene"):
        assert result[key] < 1e-6, (key, result[key])
    assert "below the horizon" in result["bad_scene"]
    assert "no shadow and caster point stored" in result["nothing_stored"]
    assert "coincide" in result["coincident"]
    assert "at or below the horizon" in result["below_horizon"]
    assert "at or below the horizon" in result["vertices_reversed"]
    assert "2 selected" not in result["three_selected"] and "3 selected" in result["three_selected"]
    assert "selection order" in result["no_order"]
    assert "below the horizon" in result["sun_from_time"]
    assert abs(result["sun_from_time_zenith"] - 50.11162) < 0.02  # SPA report test case
    assert abs(result["sun_from_time_azimuth"] - 194.34024) < 0.02
