"""Shared fixtures for the Python tests of sunshift._native (run with /usr/bin/python3)."""
import os
import shutil
import subprocess

import pytest

SOURCE_DIR = os.environ.get("SUNSHIFT_SOURCE_DIR",
                            os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
FIXTURE_SCENE = os.path.join(SOURCE_DIR, "tests", "data", "fixture_scene")


@pytest.fixture(scope="session")
def native():
    from sunshift import _native  # built into blender_addon/sunshift by CMake
    return _native


@pytest.fixture()
def fixture_scene(tmp_path):
    """A private copy of the fixture scene, so a test may break it without touching the original."""
    dst = tmp_path / "scene"
    shutil.copytree(FIXTURE_SCENE, dst)
    return dst


@pytest.fixture(scope="session")
def cli():
    path = os.environ.get("SUNSHIFT_CLI", os.path.join(SOURCE_DIR, "build", "bin", "sunshift"))
    assert os.path.exists(path), f"sunshift CLI not built at {path}"

    def run(*args):
        return subprocess.run([path, *map(str, args)], capture_output=True, text=True, timeout=120)
    return run


@pytest.fixture(scope="session")
def decomposed_fixture(tmp_path_factory, cli):
    """`sunshift decompose` of the fixture scene, once per session (tests may add relit/ folders)."""
    out = tmp_path_factory.mktemp("decomposed") / "out"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", out)
    assert r.returncode == 0, r.stderr
    return out
