"""`sunshift decompose --vote-trimap` (session 8, on by default since session 9; docs/multiview_vote.md): it runs, reports what the
other views' evidence did to each view's tri-map, and bench/trimap_diag.py counts its flips the way
a direct comparison of the layers does."""
import json
import os
import subprocess
import sys

import numpy as np

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "trimap_diag.py")


def test_vote_trimap_reports_and_diag_counts_its_flips(cli, native, decomposed_fixture, tmp_path):
    # On by default since session 9: the comparison is against --no-vote-trimap.
    out = tmp_path / "voted"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", out, "--vote-trimap-weight", "0.05")
    assert r.returncode == 0, r.stderr
    off = tmp_path / "off"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", off, "--no-vote-trimap")
    assert r.returncode == 0, r.stderr
    lighting = json.loads((out / "lighting.json").read_text())
    default = json.loads((off / "lighting.json").read_text())
    # The fixture's second pass has voters in the band of two of its three views (18 and 27 px).
    assert any(v["layers"]["vote_soft"] > 0 for v in lighting["views"])
    for view, base in zip(lighting["views"], default["views"]):
        layers = view["layers"]
        assert isinstance(layers["vote_demoted"], int) and isinstance(layers["vote_soft"], int)
        assert base["layers"]["vote_demoted"] == 0 and base["layers"]["vote_soft"] == 0  # switched off
        if layers["vote_demoted"] or layers["vote_soft"]:
            assert "soft-constrained by the other views" in layers["message"]
    # Same layers against themselves: nothing flips, nothing moves.
    report = tmp_path / "same.json"
    r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(off), str(off),
                        "--json", str(report)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    zones = json.loads(report.read_text())["zones"]
    assert all(z["flips"] == 0 and z["moved"] == 0 for z in zones.values())
    # Against the voted layers: right + wrong = flips per zone, and the flips never exceed the
    # pixels whose side of 1/2 differs anywhere in the image.
    report = tmp_path / "voted.json"
    r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(off), str(out), "--json", str(report)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    zones = json.loads(report.read_text())["zones"]
    assert all(z["right"] + z["wrong"] == z["flips"] for z in zones.values())
    differ = 0
    for view in lighting["views"]:
        v0 = native.read_channels(str(off / "layers" / (view["name"] + ".exr")))
        v1 = native.read_channels(str(out / "layers" / (view["name"] + ".exr")))
        i0 = v0[1].index("visibility.V")
        differ += int(np.sum((v0[0][..., i0] < 0.5) != (v1[0][..., i0] < 0.5)))
    assert sum(z["flips"] for z in zones.values()) <= differ


def test_vote_trimap_bad_options_are_refused(cli, tmp_path):
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", tmp_path / "o", "--vote-trimap", "--vote-trimap-weight", "2")
    assert r.returncode != 0 and "vote-trimap-weight" in r.stderr, r.stderr
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", tmp_path / "o", "--vote-trimap-oracle", "everything")
    assert r.returncode != 0 and "vote-trimap-oracle" in r.stderr, r.stderr
