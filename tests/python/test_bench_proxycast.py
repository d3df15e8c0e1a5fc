"""bench/proxycast_diag.py: its F1 is `sunshift eval`'s, its classes partition the false shadow, its oracles
only raise F1, and its implied visibility is the image model's on a synthetic post."""
import importlib.util
import json
import os
import subprocess
import sys

import numpy as np

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "proxycast_diag.py")


def load_bench():
    sys.path.insert(0, os.path.dirname(BENCH))
    spec = importlib.util.spec_from_file_location("proxycast_diag", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def synthetic_post():
    """A 12x20 vertical post facing the sun (cos 0.8): R = (0.5, 0.4, 0.3), S_env = (0.2, 0.22, 0.3),
    L_sun = (1.2, 1.1, 1.0). Rows 0-9 are called shadow but lit in the photo (the proxy-cast false
    shadow), rows 10-19 are lit and called lit; row 4 is a true cast shadow (photo = R S_env) and
    row 6 a partial one (v = 0.3)."""
    h, w = 20, 12
    refl = np.array([0.5, 0.4, 0.3])
    env = np.array([0.2, 0.22, 0.3])
    sun_color = np.array([1.2, 1.1, 1.0])
    cos = np.full((h, w), 0.8)
    v_true = np.ones((h, w))
    v_true[4] = 0.0
    v_true[6] = 0.3
    rgb = refl * (v_true[..., None] * sun_color * cos[..., None] + env)
    called_shadow = np.zeros((h, w), bool)
    called_shadow[:10] = True
    refl_layer = np.where(called_shadow[..., None], np.minimum(rgb / env, 1.0), rgb / (sun_color * 0.8 + env))
    cls = np.where(called_shadow, 1, 2).astype(np.int8)  # rows 0-9 proxy-cast, 10-19 proxy-lit
    normal = np.zeros((h, w, 3))
    normal[..., 0] = 1.0
    d = dict(est=called_shadow, gt=v_true < 0.5, valid=np.ones((h, w), bool), cls=cls, cos=cos, normal=normal,
             rgb=rgb, refl=refl_layer, env=np.broadcast_to(env, (h, w, 3)).copy(), zone=np.full((h, w), 2, np.int8))
    return d, sun_color


def test_implied_visibility_on_a_synthetic_post():
    diag = load_bench()
    d, sun_color = synthetic_post()
    ys, xs, v_hat = diag.rule_fit(d, sun_color, "cast", radius=3, normal_min=0.9, min_refs=3)
    at = {(y, x): v for y, x, v in zip(ys, xs, v_hat)}
    # Lit rows within 3 px of the lit references imply v = 1; beyond them there is no reference.
    for y in (7, 8, 9):
        assert abs(at[(y, 5)] - 1.0) < 1e-9
    assert np.isnan(at[(2, 5)])
    # A true cast shadow and a partial one, with references in reach: their own visibility.
    d["est"][4], d["est"][6] = True, True
    d["est"][7:10] = False  # the rows between them called lit, as a correct labelling would
    d["cls"][7:10] = 2
    d["refl"][7:10] = d["rgb"][7:10] / (sun_color * 0.8 + d["env"][7:10])
    ys, xs, v_hat = diag.rule_fit(d, sun_color, "cast", radius=3, normal_min=0.9, min_refs=3)
    at = {(y, x): v for y, x, v in zip(ys, xs, v_hat)}
    assert abs(at[(4, 5)]) < 1e-9 and abs(at[(6, 5)] - 0.3) < 1e-9
    # References on another face (normal turned 90 degrees) do not count.
    d["normal"][7:] = [0.0, 1.0, 0.0]
    _, _, v_hat = diag.rule_fit(d, sun_color, "cast", radius=3, normal_min=0.9, min_refs=3)
    assert np.isnan(v_hat).all()


def test_f1_arithmetic_matches_brute_force():
    diag = load_bench()
    rng = np.random.default_rng(7)
    views = []
    for _ in range(3):
        gt = rng.random((9, 11)) < 0.3
        est = gt ^ (rng.random((9, 11)) < 0.15)
        views.append(dict(gt=gt, est=est, valid=rng.random((9, 11)) < 0.9))

    def f1(s, d):
        m = d["valid"]
        tp, fp, fn = (s & d["gt"] & m).sum(), (s & ~d["gt"] & m).sum(), (~s & d["gt"] & m).sum()
        return 1.0 if tp + fp + fn == 0 else 2 * tp / (2 * tp + fp + fn)
    flips = [rng.random((9, 11)) < 0.3 for _ in views]
    f, per = diag.mean_f1_lit_on(views, flips)
    assert abs(f - np.mean([f1(d["est"] & ~m, d) for d, m in zip(views, flips)])) < 1e-12
    fix = [rng.random((9, 11)) < 0.5 for _ in views]
    g, _ = diag.mean_f1_gt_on(views, lambda d: fix[[id(v) for v in views].index(id(d))])
    assert abs(g - np.mean([f1(np.where(m, d["gt"], d["est"]), d) for d, m in zip(views, fix)])) < 1e-12
    assert g >= np.mean([f1(d["est"], d) for d in views]) - 1e-12  # GT on a set never loses


def test_f1_is_evals_classes_partition_and_oracles_only_raise(cli, decomposed_fixture, tmp_path):
    assert cli("-q", "eval", FIXTURE_SCENE, decomposed_fixture, "--json", tmp_path / "eval.json").returncode == 0
    shadow_f1 = json.loads((tmp_path / "eval.json").read_text())["summary"]["shadow"]["f1"]["sunshift"]
    for population in ("cast", "lit"):
        report = tmp_path / f"{population}.json"
        r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(decomposed_fixture), "--eval-json",
                            str(tmp_path / "eval.json"), "--json", str(report), "--rule", "--population", population,
                            "--radius", "2", "3", "--v-max", "1"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert "-> OK" in r.stdout
        d = json.loads(report.read_text())
        assert abs(d["f1_now"] - shadow_f1) < 1e-12
        assert [v["name"] for v in d["views"]] == ["front", "side", "back"]
        # FA, cast and lit partition the valid pixels, so their FP add up to every view's FP.
        assert sum(sum(c[:2]) for c in d["fp_by_class"].values()) == sum(v["fp"] for v in d["views"])
        assert sum(v["cast_fp"] for v in d["views"]) == sum(c[0] for c in d["cast_fp_cells"].values())
        for o in d["oracles"].values():
            assert o["f1"] >= d["f1_now"] - 1e-12
        assert len(d["rule"]) == 2
        for row in d["rule"]:
            assert 0 <= row["gt_lit"] <= row["flips"] <= row["with_refs"]
            assert abs(row["gain"] - (row["f1"] - d["f1_now"])) < 1e-12
    bad = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, str(decomposed_fixture), "--radius", "0"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "--radius" in bad.stderr and "Traceback" not in bad.stderr
