"""docs/examples/import_scene.py, run exactly as docs/blender.md shows, then its .blend reloaded."""
import os
import subprocess

import numpy as np
import pytest

from conftest import FIXTURE, SOURCE_DIR, blender_env, blender_executable, result_of

EXAMPLE = os.path.join(SOURCE_DIR, "docs", "examples", "import_scene.py")


def run_example(user_scripts, *args):
    cmd = [blender_executable(), "-b", "--factory-startup", "--python-exit-code", "1",
           "--python", EXAMPLE, "--", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=blender_env(user_scripts))


def test_documented_command_is_the_one_tested():
    with open(os.path.join(SOURCE_DIR, "docs", "blender.md"), encoding="utf-8") as f:
        doc = f.read()
    assert ("blender -b --factory-startup --python-exit-code 1 --python docs/examples/import_scene.py "
            "-- SCENE OUT.blend") in doc


def test_example_imports_sets_sun_and_saves(run_blender, blender_user_scripts, tmp_path):
    out = tmp_path / "scene.blend"
    r = run_example(blender_user_scripts, FIXTURE, out)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"import_scene.py: saved {out}" in r.stdout
    assert out.is_file() and not (tmp_path / "scene.blend@").exists()

    result = result_of(run_blender("bl_reload_check.py", out, blend=out))
    # Only Sunshift's objects: the example starts from an empty file.
    assert result["objects"] == sorted(["Sunshift Sun", "Sunshift fixture_scene proxy", "back", "front", "side"])
    assert sorted(result["cameras"]) == ["back", "front", "side"]
    assert result["scene_camera"] == "front" and result["resolution"] == [64, 48]
    assert result["proxy"] == [12, 14]
    assert all(result["photos_found"].values()), result["photos_found"]
    front = result["cameras"]["front"]
    assert front["resolution"] == [64, 48]
    assert front["lens"] == pytest.approx(56.0 * 36.0 / 64.0, rel=1e-6)  # fx * sensor width / W
    assert front["shift"] == pytest.approx([0.0, 0.0], abs=1e-7)  # cx, cy at the centre
    # The camera centre is -R^T t of the COLMAP pose.
    from sunshift import _native
    native_front = next(v for v in _native.load_scene(FIXTURE, load_images=False).views if v.name == "front")
    assert np.allclose(front["location"], native_front.camera.center, atol=1e-5)
    sun = _native.load_scene(FIXTURE, load_images=False).sun_direction
    assert result["lamp_type"] == "SUN"
    assert np.abs(np.asarray(result["lamp_shines_along"]) + sun).max() < 1e-6


def test_example_fails_with_one_line_reason(blender_user_scripts, tmp_path):
    out = tmp_path / "never.blend"
    r = run_example(blender_user_scripts, tmp_path / "no_such_scene", out)
    assert r.returncode == 1
    assert f"import_scene.py: error: Sunshift: {tmp_path / 'no_such_scene'}: scene folder does not exist" in r.stderr
    assert not out.exists()
