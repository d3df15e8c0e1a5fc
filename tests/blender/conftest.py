"""Runs scripts inside real Blender (Debian's 3.4, background mode) with the add-on installed
in a private user-scripts folder, exactly as Preferences > Add-ons would place it."""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

SOURCE_DIR = os.environ.get("SUNSHIFT_SOURCE_DIR",
                            os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(SOURCE_DIR, "tests", "data", "fixture_scene")
RESULT_TAG = "SUNSHIFT_RESULT "  # bl_*.py scripts print one line "SUNSHIFT_RESULT {json}"

sys.path.insert(0, os.path.join(SOURCE_DIR, "blender_addon"))  # sunshift._native for the host side


def blender_executable():
    blender = os.environ.get("BLENDER") or shutil.which("blender")
    assert blender, "Blender is not installed (scripts/install-deps.sh installs it)"
    return blender


def blender_env(user_scripts):
    env = dict(os.environ, BLENDER_USER_SCRIPTS=str(user_scripts),
               SUNSHIFT_SOURCE_DIR=SOURCE_DIR, PYTHONDONTWRITEBYTECODE="1")
    env.pop("PYTHONPATH", None)  # the add-on must work from its own folder alone
    return env


def result_of(completed):
    """The JSON a bl_*.py script printed after RESULT_TAG (asserts the run succeeded)."""
    out = completed.stdout + completed.stderr
    assert completed.returncode == 0, out[-4000:]
    lines = [line for line in completed.stdout.splitlines() if line.startswith(RESULT_TAG)]
    assert len(lines) == 1, out[-4000:]
    return json.loads(lines[0][len(RESULT_TAG):])


@pytest.fixture(scope="session")
def blender_user_scripts(tmp_path_factory):
    root = tmp_path_factory.mktemp("blender_scripts")
    addons = root / "addons"
    addons.mkdir()
    shutil.copytree(os.path.join(SOURCE_DIR, "blender_addon", "sunshift"), addons / "sunshift",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return root


@pytest.fixture(scope="session")
def run_blender(blender_user_scripts):
    """run(script, *args, user_scripts=None, blend=None): `blender -b [blend] --factory-startup
    --python-exit-code 1 --python tests/blender/<script> -- args`."""
    def run(script, *args, user_scripts=None, blend=None, timeout=300):
        cmd = [blender_executable(), "-b", *([str(blend)] if blend else []), "--factory-startup",
               "--python-exit-code", "1", "--python", os.path.join(HERE, script), "--", *map(str, args)]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              env=blender_env(user_scripts or blender_user_scripts))
    return run


def _look_at(center, target):
    """COLMAP world->camera rotation for a camera at `center` looking at `target`, image y down."""
    forward = np.subtract(target, center, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


# Views added to the fixture to check the principal-point shift and pixel aspect signs:
# (name, W, H, fx, fy, cx, cy, camera centre). Off-centre principal points, fx > fy and fx < fy,
# landscape and portrait, resolutions unlike the fixture's 64x48.
EXTRA_VIEWS = (
    ("offcentre", 80, 40, 60.0, 45.0, 50.3, 14.2, (7.0, -9.0, 6.0)),
    ("portrait", 40, 70, 30.0, 38.0, 13.5, 41.0, (-8.0, -6.0, 5.0)),
)


@pytest.fixture(scope="session")
def extended_scene(tmp_path_factory):
    """The fixture scene plus EXTRA_VIEWS (PINHOLE, EXR photos), written with the native module."""
    from sunshift import _native
    root = tmp_path_factory.mktemp("scenes") / "extended_scene"
    shutil.copytree(FIXTURE, root)
    cameras = (root / "sparse" / "cameras.txt").read_text()
    # Every image line is followed by its POINTS2D line: end the last one with an empty one.
    images = (root / "sparse" / "images.txt").read_text().rstrip("\n") + "\n\n"
    for i, (name, w, h, fx, fy, cx, cy, center) in enumerate(EXTRA_VIEWS, start=4):
        rotation = _look_at(center, (0.0, 0.0, 1.0))
        q = _native.qvec_from_rotation(rotation)
        t = -rotation @ np.asarray(center)
        cameras += f"{i} PINHOLE {w} {h} {fx} {fy} {cx} {cy}\n"
        images += (f"{i} {' '.join(repr(float(v)) for v in q)} {' '.join(repr(float(v)) for v in t)} "
                   f"{i} {name}.exr\n\n")
        photo = np.full((h, w, 3), 0.25, dtype=np.float32)
        photo[: h // 2, :, 0] = 0.75  # something to look at: red top half
        _native.write_image(str(root / "images" / f"{name}.exr"), photo)
    (root / "sparse" / "cameras.txt").write_text(cameras)
    (root / "sparse" / "images.txt").write_text(images)
    return root


@pytest.fixture(scope="session")
def below_horizon_scene(tmp_path_factory):
    """The fixture scene with its sun below the horizon: the native loader rejects it."""
    root = tmp_path_factory.mktemp("scenes") / "bad_scene"
    shutil.copytree(FIXTURE, root)
    doc = json.loads((root / "scene.json").read_text())
    doc["sun"] = {"direction": [0.3, 0.2, -0.5]}
    (root / "scene.json").write_text(json.dumps(doc))
    return root
