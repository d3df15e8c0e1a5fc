"""Hard inputs in real Blender: the add-on's Check Scene and Import Scene report each bad case of
tests/data/bad as an operator error naming the file and the problem, change nothing, and never
crash Blender; for photos whose header is fine but whose pixels are broken, Decompose does."""
import json
import os

from conftest import SOURCE_DIR, result_of

MANIFEST = os.path.join(SOURCE_DIR, "tests", "data", "bad", "cases.json")
with open(MANIFEST, encoding="utf-8") as _fh:
    CASES = json.load(_fh)["cases"]
# Every case that does not load: the same list the CLI and module tests (tests/python/test_bad_inputs.py) run.
ERRORS = [c["case"] for c in CASES if c["exit"] == 1 and not c["pixels_only"]]
# Header-level loads succeed; the broken pixels reach Blender's own image loader.
PIXELS_ONLY = [c["case"] for c in CASES if c["pixels_only"]]
VALID = ["valid_non_ascii_scène_日本", "valid_ply_zero_area_faces", "valid_view_sees_no_proxy", "no_view_sees_proxy"]


def test_operators_report_bad_inputs_without_crashing(run_blender):
    cases = {c["case"]: c for c in CASES}
    assert len(ERRORS) >= 30 and len(PIXELS_ONLY) >= 3, (ERRORS, PIXELS_ONLY)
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
    for name in PIXELS_ONLY:  # Decompose decodes the photos: the operator error carries the reason
        message = result[name]["decompose"]
        assert message.startswith("Error: Sunshift: ") and cases[name]["expect"] in message, (name, message)
    for name in VALID:  # a valid scene whose decomposition fails as documented: that reason, as an error
        expected = cases[name]["decompose"]
        assert ("decompose" in result[name]) == (expected["exit"] == 1), (name, result[name])
        if expected["exit"] == 1:
            assert result[name]["decompose"].startswith("Error: Sunshift: ") and \
                expected["expect"] in result[name]["decompose"], (name, result[name])
    # The valid scenes' photos decode at their camera's size, non-ASCII names included.
    for name in VALID:
        assert all(d["has_data"] and d["size"] == [64, 48] for d in result[name]["decoded"].values()), result[name]
