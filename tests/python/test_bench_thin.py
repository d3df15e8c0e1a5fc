"""bench/thin_diag.py and `decompose --no-thin-shadows`: the bench scores F1 as `sunshift eval` does,
its detector rule flips the pixels intrinsic/thin_shadows.cc relabels, and the flag turns the stage off."""
import json
import os
import subprocess
import sys

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "thin_diag.py")
RULE = "best: colour + cosine margin, v + delta < 0.5, r_s < 0.5 r_n"


def test_bench_is_evals_f1_and_the_detectors_rule(cli, decomposed_fixture, tmp_path):
    off = tmp_path / "off"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", off, "--no-thin-shadows")
    assert r.returncode == 0, r.stderr
    views_off = json.loads((off / "lighting.json").read_text())["views"]
    assert [v["thin_shadows"]["ran"] for v in views_off] == [False] * 3
    assert all(v["thin_shadows"]["message"] == "skipped" and v["thin_shadows"]["found"] == 0 for v in views_off)
    views_on = json.loads((decomposed_fixture / "lighting.json").read_text())["views"]
    assert all(v["thin_shadows"]["ran"] and v["thin_shadows"]["candidates"] > 0 for v in views_on)

    report = tmp_path / "thin.json"
    b = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(off), "--json", str(report)], capture_output=True,
                       text=True, timeout=300)
    assert b.returncode == 0, b.stderr
    assert "warning" not in b.stderr
    assert cli("-q", "eval", FIXTURE_SCENE, off, "--json", tmp_path / "eval.json").returncode == 0
    shadow_f1 = json.loads((tmp_path / "eval.json").read_text())["summary"]["shadow"]["f1"]["sunshift"]
    d = json.loads(report.read_text())
    assert abs(d["f1"] - shadow_f1) < 1e-12
    # The bench's rule and the pipeline's detector relabel as many pixels (here the fixture box's
    # side face under its top, which the cosine margin keeps lit: none).
    assert d["rules"][RULE]["flips"] == sum(v["thin_shadows"]["found"] for v in views_on)
    # The colour rule is a subset of "darkness alone", the margin a subset of the colour rule.
    dark = d["rules"]["best: darkness alone, v < 0.5"]["flips"]
    colour = d["rules"]["best: colour, v < 0.5, r_s < 0.5 r_n"]["flips"]
    assert d["rules"][RULE]["flips"] <= colour <= dark and dark > 0

    # On a decompose output that already has the detector's flips, the bench warns; not an output: an error.
    w = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(decomposed_fixture)], capture_output=True,
                       text=True, timeout=300)
    assert w.returncode == 0 and "--no-thin-shadows" in w.stderr
    bad = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(tmp_path)], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode != 0 and "not a decompose output" in bad.stderr and "Traceback" not in bad.stderr
