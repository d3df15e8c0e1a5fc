"""sunshift.import_scene in real Blender: cameras reproduce the native projection, failed imports
change nothing."""
from conftest import EXTRA_VIEWS, result_of


def test_import_scene_cameras_match_native_projection(run_blender, extended_scene, below_horizon_scene):
    result = result_of(run_blender("bl_import_check.py", extended_scene, below_horizon_scene))
    projection = result["projection"]
    print("max projection error (px):", {n: e["max_error_px"] for n, e in projection.items()},
          "distortion dropped (px):", projection["back"]["distortion_dropped_px"])
    assert sorted(projection) == sorted(["front", "side", "back"] + [v[0] for v in EXTRA_VIEWS])
    for name, entry in projection.items():
        assert entry["max_error_px"] < 0.5, (name, entry)
        assert entry["points"] >= 6, (name, entry)
    # The OPENCV view's distortion is real (so dropping it is worth the warning) and only it is flagged.
    assert projection["back"]["distortion_dropped_px"] > 0.01
    assert [n for n, e in projection.items() if e["distorted"]] == ["back"]
    assert "below the horizon" in result["errors"]["below_horizon"]
    assert "injected failure" in result["errors"]["mid_creation"]
    assert "internal error (InjectedFailure" in result["errors"]["mid_creation"]
