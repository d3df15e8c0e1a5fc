"""`decompose --lit-vote`: the fused caster's lit vote is recorded in lighting.json, stamped with the
fused caster, and relight/eval fuse as lighting.json says (docs/casters.md, sessions 8-9; the
default is the narrow vote since session 9)."""
import json
import shutil

from conftest import FIXTURE_SCENE


def _eval(cli, out, path):
    r = cli("-q", "eval", FIXTURE_SCENE, out, "--json", path)
    assert r.returncode == 0, r.stderr
    return json.loads(path.read_text())


def test_lit_vote_is_recorded_and_read_back(cli, decomposed_fixture, tmp_path):
    lighting = json.loads((decomposed_fixture / "lighting.json").read_text())
    assert lighting["casters"]["fused"]["lit_vote"] == "narrow"  # the default (session 9)
    continuous = tmp_path / "continuous"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", continuous, "--lit-vote", "continuous")
    assert r.returncode == 0, r.stderr
    assert json.loads((continuous / "lighting.json").read_text())["casters"]["fused"]["lit_vote"] == "continuous"
    # Its own stamp is loaded, not refused as stale.
    own = _eval(cli, continuous, tmp_path / "c.json")
    assert own["caster_fusion"]["source"] == "loaded casters/fused.ply"
    # The default's layers with lighting.json switched to continuous: the stamp is stale, eval fuses
    # again from the layers, the same caster the continuous decompose fused (the layers do not
    # depend on the vote); and switched back, the default's stamp loads again.
    edited = tmp_path / "edited"
    shutil.copytree(decomposed_fixture, edited)
    doc = json.loads((edited / "lighting.json").read_text())
    doc["casters"]["fused"]["lit_vote"] = "continuous"
    (edited / "lighting.json").write_text(json.dumps(doc))
    refused = _eval(cli, edited, tmp_path / "e.json")
    assert refused["caster_fusion"]["source"].startswith("fused from the layers")
    assert {k: v for k, v in refused["caster_fusion"].items() if k != "source"} == \
        {k: v for k, v in own["caster_fusion"].items() if k != "source"}
    base = _eval(cli, decomposed_fixture, tmp_path / "b.json")
    assert base["caster_fusion"]["source"] == "loaded casters/fused.ply"
    # A bad value is an error naming the file, not a crash.
    doc["casters"]["fused"]["lit_vote"] = "soft"
    (edited / "lighting.json").write_text(json.dumps(doc))
    r = cli("-q", "eval", FIXTURE_SCENE, edited, "--json", tmp_path / "x.json")
    assert r.returncode != 0 and "casters.fused.lit_vote" in r.stderr and "lighting.json" in r.stderr
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", tmp_path / "bad", "--lit-vote", "soft")
    assert r.returncode != 0 and "--lit-vote" in r.stderr


def test_narrow_vote_is_recorded_with_its_parameters(cli, decomposed_fixture, tmp_path):
    """`--lit-vote narrow` (session 9, the default): lighting.json records the vote and its
    parameters, eval loads its own stamp, and a threshold decompose's layers switched to narrow in
    lighting.json fuse again (a stale stamp) to the same caster; other parameters in lighting.json
    fuse another one. An output without the record (before session 8) fuses with the threshold vote."""
    narrow = tmp_path / "narrow"
    shutil.copytree(decomposed_fixture, narrow)
    threshold = tmp_path / "threshold"
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", threshold, "--lit-vote", "threshold")
    assert r.returncode == 0, r.stderr
    assert json.loads((threshold / "lighting.json").read_text())["casters"]["fused"]["lit_vote"] == "threshold"
    own_threshold = _eval(cli, threshold, tmp_path / "t.json")
    assert own_threshold["caster_fusion"]["source"] == "loaded casters/fused.ply"
    # Without the record, the threshold vote: the threshold decompose's stamp still loads.
    old = tmp_path / "old"
    shutil.copytree(threshold, old)
    old_doc = json.loads((old / "lighting.json").read_text())
    del old_doc["casters"]["fused"]["lit_vote"]
    (old / "lighting.json").write_text(json.dumps(old_doc))
    assert _eval(cli, old, tmp_path / "o.json")["caster_fusion"]["source"] == "loaded casters/fused.ply"
    fused = json.loads((narrow / "lighting.json").read_text())["casters"]["fused"]
    assert fused["lit_vote"] == "narrow"
    assert fused["narrow_vote"] == {"v_ramp": 0.0, "cluster_ramp": 0.25, "max_lit": 3.0}
    own = _eval(cli, narrow, tmp_path / "n.json")
    assert own["caster_fusion"]["source"] == "loaded casters/fused.ply"
    edited = tmp_path / "edited"
    shutil.copytree(threshold, edited)
    doc = json.loads((edited / "lighting.json").read_text())
    assert "narrow_vote" not in doc["casters"]["fused"]  # the threshold records none
    doc["casters"]["fused"]["lit_vote"] = "narrow"
    (edited / "lighting.json").write_text(json.dumps(doc))
    refused = _eval(cli, edited, tmp_path / "e.json")
    assert refused["caster_fusion"]["source"].startswith("fused from the layers")
    assert {k: v for k, v in refused["caster_fusion"].items() if k != "source"} == \
        {k: v for k, v in own["caster_fusion"].items() if k != "source"}
    # The parameters are in the stamp's fingerprint: the narrow decompose's own stamp with another
    # drop level is stale (fused again; a drop level of 0 removes at least as many triangles).
    narrow_doc = json.loads((narrow / "lighting.json").read_text())
    narrow_doc["casters"]["fused"]["narrow_vote"]["max_lit"] = 0
    (narrow / "lighting.json").write_text(json.dumps(narrow_doc))
    eager = _eval(cli, narrow, tmp_path / "z.json")
    assert eager["caster_fusion"]["source"].startswith("fused from the layers")
    assert eager["caster_fusion"]["triangles_removed"] >= own["caster_fusion"]["triangles_removed"]
    # Bad parameters: an error naming the file and the key, not a crash.
    doc["casters"]["fused"]["narrow_vote"] = {"v_ramp": -1}
    (edited / "lighting.json").write_text(json.dumps(doc))
    r = cli("-q", "eval", FIXTURE_SCENE, edited, "--json", tmp_path / "x.json")
    assert r.returncode != 0 and "casters.fused.narrow_vote" in r.stderr and "lighting.json" in r.stderr
