"""Proxy refinement (geometry/proxy_refine.h, `decompose --refine-proxy`): decompose writes
out/proxy_refined.ply and records it in lighting.json; relight uses it; a scene whose proxy changed
since is a clear error; the scene's own proxy file is never modified."""
import filecmp
import json
import shutil

import numpy as np


def test_refined_proxy_is_written_recorded_and_used(native, cli, fixture_scene, tmp_path):
    original = tmp_path / "proxy_before.ply"
    shutil.copyfile(fixture_scene / "proxy.ply", original)
    out = tmp_path / "out"
    r = cli("-q", "decompose", fixture_scene, "-o", out, "--refine-proxy")
    assert r.returncode == 0, r.stderr
    assert filecmp.cmp(fixture_scene / "proxy.ply", original, shallow=False)  # input untouched
    record = json.loads((out / "lighting.json").read_text())["proxy_refine"]
    assert record["ran"] is True and record["file"] == "proxy_refined.ply"
    assert len(record["rounds"]) == 3
    for q in record["rounds"]:
        assert q["cg_converged"] and q["cg_residual"] <= 1e-7
        assert np.isfinite(q["mean_abs_offset_m"]) and q["max_abs_offset_m"] <= record["options"]["max_offset_m"] + 1e-9
    refined = native.read_mesh(str(out / "proxy_refined.ply"))
    source = native.read_mesh(str(original))
    assert np.array_equal(np.asarray(refined.triangles), np.asarray(source.triangles))
    assert np.all(np.isfinite(np.asarray(refined.vertices)))

    r = cli("-q", "relight", out, "--sun-dir", 0.3, -0.4, 0.8, "--tag", "t")
    assert r.returncode == 0, r.stderr

    # The scene's proxy replaced after decompose: relight names lighting.json and says why.
    moved = np.asarray(source.vertices).copy()
    moved[0] += 0.01
    native.write_ply(str(fixture_scene / "proxy.ply"), native.Mesh(moved.astype(np.float32), np.asarray(source.triangles)))
    r = cli("-q", "relight", out, "--sun-dir", 0.3, -0.4, 0.8, "--tag", "t2")
    assert r.returncode != 0
    assert "lighting.json" in r.stderr and "another mesh" in r.stderr, r.stderr


def test_default_decompose_records_that_it_did_not_refine(decomposed_fixture):
    record = json.loads((decomposed_fixture / "lighting.json").read_text())["proxy_refine"]
    assert record == {"ran": False}
    assert not (decomposed_fixture / "proxy_refined.ply").exists()


def test_module_refine_proxy_keeps_the_triangles(native, fixture_scene):
    scene = native.load_scene(str(fixture_scene))
    r = native.refine_proxy(scene, rounds=2)
    assert len(r["rounds"]) == 2
    assert np.array_equal(np.asarray(r["mesh"].triangles), np.asarray(scene.proxy.triangles))
    offsets = np.asarray(r["offset_m"])
    assert offsets.shape == (np.asarray(scene.proxy.vertices).shape[0],)
    assert np.all(np.isfinite(offsets)) and np.all(np.abs(offsets) <= 0.1 + 1e-6)
