"""Sun-ray carving of the proxy (geometry/proxy_carve.h, `decompose --carve-proxy`, session 9):
decompose writes out/proxy_carved.ply and records it in lighting.json's "proxy_carve"; relight uses
it; a carved file changed after decompose is a clear error; the scene's own proxy file is never
modified; the flag needs the second pass."""
import filecmp
import json
import shutil

import numpy as np


def test_carved_proxy_is_written_recorded_and_used(native, cli, fixture_scene, tmp_path):
    original = tmp_path / "proxy_before.ply"
    shutil.copyfile(fixture_scene / "proxy.ply", original)
    out = tmp_path / "out"
    r = cli("-q", "decompose", fixture_scene, "-o", out, "--carve-proxy")
    assert r.returncode == 0, r.stderr
    assert filecmp.cmp(fixture_scene / "proxy.ply", original, shallow=False)  # input untouched
    doc = json.loads((out / "lighting.json").read_text())
    record = doc["proxy_carve"]
    assert record["ran"] is True and record["file"] == "proxy_carved.ply"
    assert record["evidence_source"] == "first pass final v"
    assert record["cg_converged"] and record["cg_residual"] <= 1e-7
    assert record["free_segments"] > 0 and len(record["views"]) == len(doc["views"])
    for key in ("median_offset_m", "p95_offset_m", "max_offset_m", "mean_offset_m"):
        assert np.isfinite(record[key]) and record[key] >= 0
    assert record["max_offset_m"] <= record["options"]["max_offset_m"] + 1e-9
    carved = native.read_mesh(str(out / "proxy_carved.ply"))
    source = native.read_mesh(str(original))
    assert np.array_equal(np.asarray(carved.triangles), np.asarray(source.triangles))
    v = np.asarray(carved.vertices)
    assert np.all(np.isfinite(v))
    # Vertices move inward only, never further than the cap.
    assert np.linalg.norm(v - np.asarray(source.vertices), axis=1).max() <= record["options"]["max_offset_m"] + 1e-4

    r = cli("-q", "relight", out, "--sun-dir", 0.3, -0.4, 0.8, "--tag", "t")
    assert r.returncode == 0, r.stderr

    # The carved mesh changed after decompose: relight names the file and says why.
    v2 = v.copy()
    v2[0] += 0.01
    native.write_ply(str(out / "proxy_carved.ply"), native.Mesh(v2.astype(np.float32), np.asarray(source.triangles)))
    r = cli("-q", "relight", out, "--sun-dir", 0.3, -0.4, 0.8, "--tag", "t2")
    assert r.returncode != 0
    assert "proxy_carved.ply" in r.stderr and "proxy_carve" in r.stderr, r.stderr


def test_default_decompose_records_that_it_did_not_carve(decomposed_fixture):
    record = json.loads((decomposed_fixture / "lighting.json").read_text())["proxy_carve"]
    assert record == {"ran": False}
    assert not (decomposed_fixture / "proxy_carved.ply").exists()


def test_carving_needs_the_second_pass_and_the_oracle_needs_the_flag(cli, fixture_scene, tmp_path):
    r = cli("-q", "decompose", fixture_scene, "-o", tmp_path / "a", "--carve-proxy", "--no-second-pass")
    assert r.returncode == 1 and "second pass" in r.stderr, r.stderr
    r = cli("-q", "decompose", fixture_scene, "-o", tmp_path / "b", "--carve-evidence", "gt")
    assert r.returncode == 1 and "--carve-proxy" in r.stderr, r.stderr
