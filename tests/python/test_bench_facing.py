"""bench/facing_diag.py: its F1 is `sunshift eval`'s, its oracles only raise it, and its AUC and
flip arithmetic agree with brute force."""
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "facing_diag.py")


def load_bench():
    spec = importlib.util.spec_from_file_location("facing_diag", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_auc_and_flip_arithmetic_match_brute_force():
    diag = load_bench()
    rng = np.random.default_rng(5)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        score = rng.integers(0, 5, n).astype(float)  # many ties
        label = rng.random(n) < 0.4
        if label.all() or not label.any():
            assert np.isnan(diag.auc(score, label))
            continue
        pos, neg = score[label], score[~label]
        brute = np.mean([(p > q) + 0.5 * (p == q) for p in pos for q in neg])
        assert abs(diag.auc(score, label) - brute) < 1e-12
    # Flipping called-shadow pixels to lit, or called-lit pixels to shadow: F1 recomputed from scratch.
    gt_shadow = rng.random(200) < 0.3
    ours = gt_shadow ^ (rng.random(200) < 0.1)
    counts = ((ours & gt_shadow).sum(), (ours & ~gt_shadow).sum(), (~ours & gt_shadow).sum())

    def f1(s):
        tp, fp, fn = (s & gt_shadow).sum(), (s & ~gt_shadow).sum(), (~s & gt_shadow).sum()
        return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)
    flip = ours & (rng.random(200) < 0.5)
    assert abs(diag.f1_after_flip(counts, ~gt_shadow[ours], flip[ours]) - f1(ours & ~flip)) < 1e-12
    to_shadow = ~ours & (rng.random(200) < 0.5)
    assert abs(diag.f1_after_shadow(counts, gt_shadow[~ours], to_shadow[~ours]) - f1(ours | to_shadow)) < 1e-12


def test_f1_is_evals_and_oracles_only_raise_it(cli, decomposed_fixture, tmp_path):
    report = tmp_path / "facing.json"
    r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(decomposed_fixture), "--json", str(report),
                        "--npz", str(tmp_path / "f.npz")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert cli("-q", "eval", FIXTURE_SCENE, decomposed_fixture, "--json", tmp_path / "eval.json").returncode == 0
    shadow_f1 = json.loads((tmp_path / "eval.json").read_text())["summary"]["shadow"]["f1"]["sunshift"]
    d = json.loads(report.read_text())
    assert abs(d["f1_now"] - shadow_f1) < 1e-12
    assert d["f1_flip_oracle"] >= d["f1_now"] - 1e-12 and d["f1_facing_oracle"] >= d["f1_now"] - 1e-12
    assert [v["name"] for v in d["views"]] == ["front", "side", "back"]
    for feature in d["features"].values():  # no threshold can lose against "change nothing"
        assert feature["best_f1"] >= d["f1_now"] - 1e-12 and feature["best_f1_called_lit"] >= d["f1_now"] - 1e-12
    c = subprocess.run([sys.executable, BENCH, "--combine", str(tmp_path / "f.npz")], capture_output=True, text=True,
                       timeout=120)
    assert c.returncode == 0 and "leave-one-view-out" in c.stdout, c.stderr
    bad = subprocess.run([sys.executable, BENCH, "--combine", str(tmp_path / "f.npz"), "--train", "3"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "--train 3" in bad.stderr and "Traceback" not in bad.stderr
