"""The add-on in real Blender: enables, imports the native module, reports errors as errors."""
import json
import os
import shutil

from conftest import SOURCE_DIR

FIXTURE = os.path.join(SOURCE_DIR, "tests", "data", "fixture_scene")


def test_addon_enables_and_calls_native(run_blender, tmp_path):
    bad = tmp_path / "bad_scene"
    shutil.copytree(FIXTURE, bad)
    doc = json.loads((bad / "scene.json").read_text())
    doc["sun"] = {"direction": [0.3, 0.2, -0.5]}
    (bad / "scene.json").write_text(json.dumps(doc))
    r = run_blender("bl_addon_check.py", FIXTURE, bad)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "SUNSHIFT_ADDON_CHECK_OK" in r.stdout
