"""bench/degradation.py on the fixture scene, one view subset (no Blender): the variant folders it
builds must be scenes that score exactly as the original does, and a subset must hold the views it
says it holds."""
import json
import os
import subprocess
import sys

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "degradation.py")


def test_subset_variant_is_a_faithful_scene(cli, decomposed_fixture, tmp_path):
    report = tmp_path / "bench.json"
    env = dict(os.environ)
    env.setdefault("SUNSHIFT_CLI", os.path.join(SOURCE_DIR, "build", "bin", "sunshift"))
    r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, "--levels", "", "--subsets", "half", "--rays", "256",
                        "--json", str(report), "--keep", str(tmp_path / "work")],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "| shadow F1, sunshift |" in r.stdout and "same views, all-view run" in r.stdout, r.stdout
    variants = json.loads(report.read_text())["variants"]
    assert sorted(variants) == ["Lown all", "Lown half"]
    # Every 2nd image of sparse/images.txt (front, side, back): front and back.
    assert variants["Lown half"]["views"] == ["front", "back"]
    assert [v["name"] for v in variants["Lown half"]["per_view"]] == ["front", "back"]
    assert variants["Lown all"]["views"] == ["front", "side", "back"]

    # The all-views variant (symlinked images/gt, copied sparse/proxy) scores exactly as the fixture
    # itself, decomposed at the same (default) ray count.
    assert cli("-q", "eval", FIXTURE_SCENE, decomposed_fixture, "--json", tmp_path / "direct.json").returncode == 0
    direct = json.loads((tmp_path / "direct.json").read_text())["summary"]
    assert variants["Lown all"]["summary"] == direct
    # Fewer views decompose differently; the subset's per-view scores are its own.
    half = variants["Lown half"]["per_view"]
    assert all(0.0 <= v["shadow"]["f1"]["sunshift"] <= 1.0 for v in half)
    # The fixture's box proxy has no vertex a view samples: no per-vertex figure, and no NaN for it.
    assert variants["Lown half"]["vertices"]["sky_shading"] == {"vertices": 0}
    assert "nan" not in r.stdout.lower()

    # Bad input: a clear one-line message, not a traceback.
    bad = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, "--levels", "0"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert bad.returncode != 0 and "records no proxy level" in bad.stderr and "Traceback" not in bad.stderr
