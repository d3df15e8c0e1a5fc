"""docs/examples/import_scene.py and relight_scene.py, run exactly as docs/blender.md shows, then
their .blend reloaded; on the relit one, operators fed broken scenes change nothing."""
import json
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


RELIGHT_EXAMPLE = os.path.join(SOURCE_DIR, "docs", "examples", "relight_scene.py")
BAD_CORPUS = os.path.join(SOURCE_DIR, "tests", "data", "bad")


def run_relight_example(user_scripts, *args):
    cmd = [blender_executable(), "-b", "--factory-startup", "--python-exit-code", "1",
           "--python", RELIGHT_EXAMPLE, "--", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=blender_env(user_scripts))


def test_documented_relight_command_is_the_one_tested():
    with open(os.path.join(SOURCE_DIR, "docs", "blender.md"), encoding="utf-8") as f:
        doc = f.read()
    assert ("blender -b --factory-startup --python-exit-code 1 --python docs/examples/relight_scene.py "
            "-- SCENE OUT_DIR OUT.blend [X Y Z]") in doc


def test_relight_example_then_broken_scenes_change_nothing(run_blender, blender_user_scripts, tmp_path):
    out, blend = tmp_path / "out", tmp_path / "relit.blend"
    r = run_relight_example(blender_user_scripts, FIXTURE, out, blend)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert f"relight_scene.py: saved {blend}" in r.stdout
    assert "relight_scene.py: Decomposed 3 views" in r.stdout and "relight_scene.py: Baked 3 relit plates" in r.stdout
    # The default new sun: the photographed one turned 30 degrees about Z.
    from sunshift import _native
    photographed = np.asarray(_native.load_scene(FIXTURE, load_images=False).sun_direction)
    (tag,) = [p.name for p in (out / "relit").iterdir()]
    report = json.loads((out / "relit" / tag / "relight.json").read_text())
    new_sun = np.asarray(report["sun"]["direction"])
    turn = np.degrees(np.arctan2(new_sun[1], new_sun[0]) - np.arctan2(photographed[1], photographed[0]))
    assert turn % 360.0 == pytest.approx(30.0, abs=1e-4)
    assert new_sun[2] == pytest.approx(photographed[2], abs=1e-6)  # same elevation
    assert sorted(p.name for p in (out / "relit" / tag).iterdir()) == sorted(
        [f"{v}.{e}" for v in ("back", "front", "side") for e in ("exr", "png")] + ["relight.json"])

    result = result_of(run_blender("bl_relight_blend_check.py", blend, BAD_CORPUS, blend=blend))
    assert result["views"] == ["back", "front", "side"] and result["view"] == "back"
    assert result["layers_images"] == [f"Sunshift {v} layers" for v in ("back", "front", "side")]
    assert result["relit_images"] == [f"Sunshift {v} relit {tag}" for v in ("back", "front", "side")]
    assert result["relit_files_exist"]
    assert result["world"] == "Sunshift World"
    assert result["lamp_energy"] == pytest.approx(result["expected_energy"], rel=1e-6)
    assert np.allclose(result["lamp_up"], new_sun, atol=1e-6)
    assert "Sunshift Relight" in result["compositor_nodes"]
    # Broken scenes: an error report naming the file, nothing changed, the .blend untouched.
    errors = result["errors"]
    assert "images/front.exr: cannot decode image" in errors["exr_truncated SUNSHIFT_OT_decompose"]
    assert "images/front_missing.exr: image file not found" in errors["image_missing SUNSHIFT_OT_decompose"]
    assert "images/front_missing.exr: image file not found" in errors["image_missing SUNSHIFT_OT_import_scene"]
    assert "below the horizon" in errors["sun_below_horizon SUNSHIFT_OT_set_sun"]
    assert all(e.startswith("Error: Sunshift: ") for e in errors.values())
    assert result["blend_unchanged"] and result["after_errors"] == ["FINISHED"]


def test_relight_example_fails_with_one_line_reason(blender_user_scripts, tmp_path):
    blend = tmp_path / "never.blend"
    r = run_relight_example(blender_user_scripts, tmp_path / "no_such_scene", tmp_path / "out", blend)
    assert r.returncode == 1
    assert f"relight_scene.py: error: Sunshift: {tmp_path / 'no_such_scene'}: scene folder does not exist" in r.stderr
    assert not blend.exists() and not (tmp_path / "out").exists()
