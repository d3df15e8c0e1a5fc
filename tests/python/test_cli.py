"""The sunshift command line: info on the fixture scene, errors, honest not-implemented codes."""
import json

from conftest import FIXTURE_SCENE


def test_info_text(cli):
    r = cli("info", FIXTURE_SCENE)
    assert r.returncode == 0, r.stderr
    assert "12 vertices, 14 triangles, 0 degenerate" in r.stdout
    assert "views  3" in r.stdout
    assert "elevation 60.00 deg" in r.stdout
    for name, model in [("front", "PINHOLE"), ("side", "SIMPLE_PINHOLE"), ("back", "OPENCV")]:
        line = next(l for l in r.stdout.splitlines() if l.strip().startswith(name))
        assert "64x48" in line and model in line


def test_info_json(cli):
    r = cli("-q", "info", FIXTURE_SCENE, "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["proxy"]["triangles"] == 14
    assert doc["proxy"]["bbox_max"] == [5.0, 5.0, 2.0]
    assert [v["model"] for v in doc["views"]] == ["PINHOLE", "SIMPLE_PINHOLE", "OPENCV"]
    assert all(0.2 < v["proxy_coverage"] < 0.9 for v in doc["views"])
    assert abs(doc["sun"]["elevation_deg"] - 60.0) < 0.01
    assert r.stderr == ""  # -q: no progress


def test_bad_input_exits_1_with_one_line_reason(cli, fixture_scene):
    (fixture_scene / "scene.json").write_text('{"format": "sunshift-scene/1", "proxy": "proxy.ply", '
                                              '"sun": {"direction": [0, 0, -1]}}')
    r = cli("-q", "info", fixture_scene)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "below the horizon" in r.stderr and "scene.json" in r.stderr


def test_missing_scene(cli, tmp_path):
    r = cli("-q", "info", tmp_path / "nope")
    assert r.returncode == 1 and "scene folder not found" in r.stderr


def test_relight_without_a_decomposition(cli, tmp_path):
    r = cli("relight", tmp_path / "out", "--sun-dir", "0", "0", "1")
    assert r.returncode == 1 and "output folder not found" in r.stderr
    assert not (tmp_path / "out").exists()


def test_help(cli):
    r = cli("--help")
    assert r.returncode == 0 and all(c in r.stdout for c in ("info", "decompose", "relight", "eval"))
