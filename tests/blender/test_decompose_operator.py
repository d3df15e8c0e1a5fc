"""The Decompose operator in real Blender: refusals change nothing, the worker job cancels through
the native progress callback, and the layers load as multilayer images the compositor can use."""
from conftest import FIXTURE, result_of

PASSES = ["indirect_shading", "reflectance", "shadow_label", "sky_shading", "sun_shading", "visibility"]


def test_decompose_operator_loads_layers_and_cancels(run_blender, tmp_path):
    out = tmp_path / "out"
    result = result_of(run_blender("bl_decompose_check.py", FIXTURE, out))
    assert "not saved yet" in result["unsaved_relative"]
    assert "scene folder does not exist" in result["missing_scene"]
    assert result["not_a_scene"].startswith("Error: Sunshift: ")
    # Cancelled at the first stage after loading: Cancelled raised, no lighting.json written.
    assert result["cancel_stages"][0] == "load scene" and result["cancel_stages"][-1] != "load scene"
    assert result["cancel_error"] and not result["cancel_lighting_written"]

    assert result["views"] == ["back", "front", "side"] and result["view"] == "back"
    assert result["decomposed_path"] == str(out)
    assert result["rays_per_vertex"] == 64  # the panel's setting reached the native call
    assert result["status"].startswith(f"Decomposed 3 views into {out}")
    for view, layer in result["layers"].items():
        assert layer["type"] == "MULTILAYER", (view, layer)
        assert layer["filepath"] == str(out / "layers" / f"{view}.exr")
        assert layer["resolution"] == [64, 48] and layer["native_shape"][:2] == [48, 64]
        assert layer["out"] == str(out)
    assert result["image_node_outputs"] == PASSES
    assert result["images_added_by_second_run"] == 0
    assert "zz_broken.exr: not a Sunshift layers file" in result["broken_layers"]
