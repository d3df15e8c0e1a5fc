"""The bundled sample's COLMAP cameras agree with the Blender cameras that rendered it (< 0.5 px)."""
import json
import os
import re

from conftest import SOURCE_DIR

SAMPLE = os.path.join(SOURCE_DIR, "samples", "courtyard")


def test_colmap_cameras_match_blender(run_blender):
    r = run_blender("bl_sample_cameras.py", SOURCE_DIR, SAMPLE, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    worst = json.loads(re.search(r"SAMPLE_CAMERAS_MAX_PX (.*)", r.stdout).group(1))
    assert len(worst) == 12 and max(worst.values()) < 0.5
