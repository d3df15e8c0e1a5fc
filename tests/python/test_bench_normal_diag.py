"""bench/normal_diag.py: its F1 is `sunshift eval`'s, its oracles only raise it, and it sees the
normal filter remove noise from a noisy proxy measured against the clean one."""
import json
import os
import shutil
import subprocess
import sys

from conftest import FIXTURE_SCENE, SOURCE_DIR
from test_normal_filter import subdivided_noisy_proxy

BENCH = os.path.join(SOURCE_DIR, "bench", "normal_diag.py")


def test_f1_is_evals_oracles_only_raise_it_and_the_filter_helps(cli, native, tmp_path):
    scene = tmp_path / "scene"
    shutil.copytree(FIXTURE_SCENE, scene)
    proxy = scene / json.loads((scene / "scene.json").read_text())["proxy"]
    clean = tmp_path / "clean.ply"
    shutil.copyfile(proxy, clean)
    subdivided_noisy_proxy(native, clean, sigma=0.0)  # the same subdivision without noise: the truth
    subdivided_noisy_proxy(native, proxy, sigma=0.05)  # 5 cm on 0.25-1.25 m triangles
    out = tmp_path / "out"
    assert cli("-q", "decompose", scene, "-o", out, "--rays", 16).returncode == 0
    assert cli("-q", "eval", scene, out, "--json", tmp_path / "eval.json").returncode == 0
    report = tmp_path / "diag.json"
    r = subprocess.run([sys.executable, BENCH, str(scene), "--true-proxy", str(clean), "--out", str(out),
                        "--filter", "0,3", "--json", str(report)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(report.read_text())
    f1 = json.loads((tmp_path / "eval.json").read_text())["summary"]["shadow"]["f1"]["sunshift"]
    for k in ("0", "3"):
        o = d[k]["oracle"]
        assert abs(o["f1"] - f1) < 1e-12
        for key in ("all", "edge_on", "small_angle", "large_angle_or_other_surface"):
            assert o[key] >= o["f1"] - 1e-12 and o["all"] >= o[key] - 1e-12
        assert d[k]["everything"]["px"] > 1000 and 0 <= d[k]["everything"]["sign_flip_rate"] <= 1
    # The boxes' sides (0.25 m triangles, 5 cm noise): median 8.4° -> 3.6° measured.
    assert d["3"]["walls"]["median"] < 0.7 * d["0"]["walls"]["median"]
