"""Runs scripts inside real Blender (Debian's 3.4, background mode) with the add-on installed
in a private user-scripts folder, exactly as Preferences > Add-ons would place it."""
import os
import shutil
import subprocess

import pytest

SOURCE_DIR = os.environ.get("SUNSHIFT_SOURCE_DIR",
                            os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
HERE = os.path.dirname(os.path.abspath(__file__))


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
    blender = os.environ.get("BLENDER") or shutil.which("blender")
    assert blender, "Blender is not installed (scripts/install-deps.sh installs it)"

    def run(script, *args, timeout=300):
        env = dict(os.environ, BLENDER_USER_SCRIPTS=str(blender_user_scripts),
                   SUNSHIFT_SOURCE_DIR=SOURCE_DIR, PYTHONDONTWRITEBYTECODE="1")
        env.pop("PYTHONPATH", None)  # the add-on must work from its own folder alone
        cmd = [blender, "-b", "--factory-startup", "--python-exit-code", "1",
               "--python", os.path.join(HERE, script), "--", *map(str, args)]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    return run
