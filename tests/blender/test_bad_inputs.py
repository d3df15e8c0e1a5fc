"""Hard inputs in real Blender: the add-on's Check Scene and Import Scene report each bad case as an
operator error naming the file and the problem, change nothing, and never crash Blender."""
import json
import os

from conftest import SOURCE_DIR, result_of

MANIFEST = os.path.join(SOURCE_DIR, "tests", "data", "bad", "cases.json")
# One of each family; the CLI and module tests (tests/python/test_bad_inputs.py) run all of them.
ERRORS = ["json_invalid", "json_missing_proxy", "sun_below_horizon", "sun_direction_overflow",
          "sun_time_without_offset", "ply_index_out_of_range", "ply_nan_vertex", "ply_huge_vertex_count",
          "obj_index_out_of_range", "camera_zero_focal", "camera_unknown_model", "image_zero_quaternion",
          "image_duplicate_name", "image_missing", "image_size_mismatch", "exr_header_100000x100000",
          "png_header_100000x100000", "jpeg_corrupt_header"]
# Header-level loads succeed; the broken pixels reach Blender's own image loader.
PIXELS_ONLY = ["exr_truncated", "png_truncated", "jpeg_truncated"]
VALID = ["valid_non_ascii_scène_日本", "valid_ply_zero_area_faces", "valid_view_sees_no_proxy"]


def test_operators_report_bad_inputs_without_crashing(run_blender):
    with open(MANIFEST, encoding="utf-8") as fh:
        cases = {c["case"]: c for c in json.load(fh)["cases"]}
    assert all(cases[n]["exit"] == 1 and not cases[n]["pixels_only"] for n in ERRORS)
    assert all(cases[n]["pixels_only"] for n in PIXELS_ONLY)
    assert all(cases[n]["exit"] == 0 for n in VALID)
    r = run_blender("bl_bad_inputs_check.py", MANIFEST, *ERRORS, *PIXELS_ONLY, *VALID)
    assert r.returncode >= 0, f"Blender killed by signal {-r.returncode}"
    everything = result_of(r)
    result = everything["cases"]
    assert sorted(result) == sorted(ERRORS + PIXELS_ONLY + VALID)
    # Under scripts/test-asan.sh (libasan preloaded into Blender) the add-on holds the ASan module.
    assert everything["module_has_asan"] == ("libasan" in os.environ.get("LD_PRELOAD", ""))
    for name in ERRORS:
        for op in ("check_scene", "import_scene"):
            message = result[name][op]
            assert message.startswith("Error: Sunshift: "), (name, op, message)
            assert cases[name]["expect"] in message, (name, op, message)
    for name in PIXELS_ONLY + VALID:
        assert len(result[name]["decoded"]) == 3, (name, result[name])
    # The valid scenes' photos decode at their camera's size, non-ASCII names included.
    for name in VALID:
        assert all(d["has_data"] and d["size"] == [64, 48] for d in result[name]["decoded"].values()), result[name]
