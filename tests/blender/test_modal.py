"""The Decompose operator's modal path in real Blender with a window (Xvfb from
scripts/install-deps.sh; Blender's --enable-event-simulate feeds it an Esc key press)."""
import json
import os
import shutil
import subprocess

from conftest import FIXTURE, HERE, SOURCE_DIR, blender_env, blender_executable

SAMPLE = os.path.join(SOURCE_DIR, "samples", "courtyard")


def test_modal_decompose_finishes_and_escape_cancels(blender_user_scripts, tmp_path):
    assert shutil.which("xvfb-run"), "xvfb-run is missing: run scripts/install-deps.sh"
    result_path = tmp_path / "result.json"
    cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", blender_executable(), "--factory-startup",
           "--enable-event-simulate", "--python-exit-code", "1", "--python", os.path.join(HERE, "bl_modal_check.py"),
           "--", FIXTURE, SAMPLE, tmp_path / "out", result_path]
    r = subprocess.run(list(map(str, cmd)), capture_output=True, text=True, timeout=300,
                       env=blender_env(blender_user_scripts))
    assert result_path.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    result = json.loads(result_path.read_text())
    assert "error" not in result, result["error"]
    # Modal: invoke returns at once, the job runs, a second decompose is refused meanwhile.
    assert result["invoke"] == ["RUNNING_MODAL"] and result["job_started"]
    assert result["poll_while_running"] is False
    assert result["short_status"].startswith("Decomposed 3 views")
    assert result["short_views"] == ["back", "front", "side"]
    assert result["short_images"] == ["Sunshift back layers", "Sunshift front layers", "Sunshift side layers"]
    # Esc: cancelled through the native progress callback; nothing of the long run is loaded.
    assert result["invoke_long"] == ["RUNNING_MODAL"] and result["long_running_at_escape"]
    assert result["long_status"] == "Decompose cancelled"
    assert result["long_views"] == result["short_views"] and not result["long_lighting_written"]
