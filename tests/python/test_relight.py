"""sunshift relight (stage 9) on the fixture scene: the photographed sun returns the photo, a new
sun writes finite relit views, previews and a report; bad suns and folders get clear errors; the
module's Relighter gives the CLI's pixels; outputs are deterministic and inputs untouched."""
import hashlib
import json
import os
import math
import pathlib

import numpy as np
import pytest

from conftest import FIXTURE_SCENE, SOURCE_DIR

VIEWS = ("front", "side", "back")


@pytest.fixture()
def decomposed(decomposed_fixture):
    return decomposed_fixture


def lighting(out):
    return json.loads((out / "lighting.json").read_text())


def layers(native, path):
    data, names = native.read_channels(str(path))
    return {n: data[..., i] for i, n in enumerate(names)}


def rgb(layer, name):
    return np.stack([layer[f"{name}.{c}"] for c in "RGB"], -1)


def digest(folder):
    folder = pathlib.Path(folder)
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def rotate_about_z(v, degrees):
    a = math.radians(degrees)
    return [v[0] * math.cos(a) - v[1] * math.sin(a), v[0] * math.sin(a) + v[1] * math.cos(a), v[2]]


def test_photographed_sun_returns_the_photo(cli, native, decomposed):
    """At the photographed sun the caster recasts the photographed shadow: v' equals the layers' v
    except in the blurred band along shadow edges, and there the relit image is the photo exactly."""
    sun = lighting(decomposed)["sun"]["direction"]
    r = cli("-q", "relight", decomposed, "--sun-dir", *sun, "--tag", "same", "--sun-radiance", "fixed")
    assert r.returncode == 0, r.stderr
    scene = native.load_scene(str(FIXTURE_SCENE))
    for view in scene.views:
        relit, _ = native.read_channels(str(decomposed / "relit" / "same" / f"{view.name}.exr"))
        photo = view.image
        layer = layers(native, decomposed / "layers" / f"{view.name}.exr")
        reflectance = rgb(layer, "reflectance")
        v_new = native.Relighter(str(decomposed), view.name).visibility(sun)
        v_old = layer["visibility.V"]
        covered = native.Relighter(str(decomposed), view.name).covered
        same_v = np.abs(v_new - v_old) < 1e-6
        # Shadow masks agree (IoU >= 0.85: the fixture's shadows are ~100 px, so the 3x3 opening shows)
        # and the blurred band is a small part of the covered pixels. Compared where the proxy's normal
        # faces the sun (S_sun > 0): elsewhere the relighter takes v' = 0 by convention while a label's
        # light may stand in the layers; cos = 0 there, so the image is the same.
        facing = (rgb(layer, "sun_shading") > 0).any(-1)
        a, b = (v_new < 0.5) & covered & facing, (v_old < 0.5) & covered & facing
        if b.sum():
            assert (a & b).sum() / (a | b).sum() >= 0.85, view.name
        assert same_v[covered].mean() > 0.8, view.name
        # Where R was clamped to [0, 1] the layers cannot reproduce the photo; elsewhere exactly.
        exact = ((reflectance > 0) & (reflectance < 1)).all(-1) & same_v
        assert exact.sum() > 0.2 * exact.size
        err = np.abs(relit - photo).max(-1) / np.maximum(photo.max(-1), 1e-3)
        assert err[exact].max() < 1e-4, view.name
    report = json.loads((decomposed / "relit" / "same" / "relight.json").read_text())
    for key in ("sun", "sky", "indirect"):
        assert report["weights"][key] == pytest.approx([1, 1, 1], abs=1e-9)


def test_per_view_casters_return_the_photo_at_the_photographed_sun(cli, native, decomposed):
    """Each view's own caster (--per-view-casters; the default is one fused caster) keeps the delta
    visibility's invariant: at the photographed sun v' = v, so the relit image is the photo
    wherever R was not clamped."""
    sun = lighting(decomposed)["sun"]["direction"]
    r = cli("-q", "relight", decomposed, "--sun-dir", *sun, "--tag", "same_per_view", "--sun-radiance", "fixed",
            "--per-view-casters", "--no-preview")
    assert r.returncode == 0, r.stderr
    report = json.loads((decomposed / "relit" / "same_per_view" / "relight.json").read_text())
    assert [v["visibility"].startswith("stage 8 caster") for v in report["views"]] == [True] * len(VIEWS)
    scene = native.load_scene(str(FIXTURE_SCENE))
    for view in scene.views:
        relit, _ = native.read_channels(str(decomposed / "relit" / "same_per_view" / f"{view.name}.exr"))
        reflectance = rgb(layers(native, decomposed / "layers" / f"{view.name}.exr"), "reflectance")
        covered = native.Relighter(str(decomposed), view.name).covered
        exact = ((reflectance > 0) & (reflectance < 1)).all(-1) & covered
        assert exact.sum() > 0.2 * exact.size, view.name
        err = np.abs(relit - view.image).max(-1) / np.maximum(view.image.max(-1), 1e-3)
        assert err[exact].max() < 1e-4, view.name


def test_decompose_writes_a_caster_per_shadowed_view(native, decomposed):
    report = lighting(decomposed)["casters"]["views"]
    assert [v["name"] for v in report] == list(VIEWS)
    for entry in report:
        path = decomposed / "casters" / f"{entry['name']}.ply"
        if entry["triangles"]:
            mesh = native.read_mesh(str(path))
            assert len(mesh.triangles) == entry["triangles"] and np.isfinite(mesh.vertices).all()
            assert entry["shadow_pixels"] > 0 and entry["file"] == f"casters/{entry['name']}.ply"
        else:
            assert not path.exists() and entry["file"] is None and "no cast-shadow" in entry["why"]


def test_fused_caster_is_written_once_and_loaded_unless_stale(cli, native, decomposed, tmp_path):
    """decompose writes the fused caster with its stamp; relight loads it (same pixels as fusing
    again), and fuses again from the layers when the stamp is missing, stale or its PLY replaced."""
    import shutil
    out = tmp_path / "out"
    shutil.copytree(decomposed, out)
    fused = lighting(out)["casters"]["fused"]
    stamp = json.loads((out / "casters" / "fused.json").read_text())
    assert stamp["format"] == "sunshift-fused-caster/1" and len(stamp["inputs"]) == 16
    assert fused["triangles"] == stamp["triangles"] > 0
    assert fused["triangles_in"] - fused["triangles_removed"] >= fused["triangles"] > 0
    mesh = native.read_mesh(str(out / "casters" / "fused.ply"))
    assert len(mesh.triangles) == fused["triangles"] and len(mesh.vertices) == fused["vertices"]

    sun = rotate_about_z(lighting(out)["sun"]["direction"], 20)

    def relight(tag):
        r = cli("-q", "relight", out, "--sun-dir", *sun, "--tag", tag, "--no-preview")
        assert r.returncode == 0, r.stderr
        report = json.loads((out / "relit" / tag / "relight.json").read_text())
        images = {v: (out / "relit" / tag / f"{v}.exr").read_bytes() for v in VIEWS}
        return report, images

    loaded, loaded_images = relight("loaded")
    assert "loaded casters/fused.ply" in loaded["views"][0]["visibility"]
    assert loaded["sun"]["caster_weight"] == pytest.approx(1 - 20 / 60, abs=1e-9)
    (out / "casters" / "fused.json").write_text(json.dumps(dict(stamp, inputs="0" * 16)))
    stale, stale_images = relight("stale")
    assert "is stale" in stale["views"][0]["visibility"]
    assert stale_images == loaded_images  # the stored caster is the one relight would fuse
    (out / "casters" / "fused.json").write_text(json.dumps(stamp))
    view_ply = next(out / "casters" / f"{v}.ply" for v in VIEWS if (out / "casters" / f"{v}.ply").exists())
    shutil.copy(view_ply, out / "casters" / "fused.ply")
    replaced, replaced_images = relight("replaced")
    assert "does not match its stamp" in replaced["views"][0]["visibility"]
    assert replaced_images == loaded_images
    (out / "casters" / "fused.json").unlink()
    missing, missing_images = relight("missing")
    assert "fused.json not found" in missing["views"][0]["visibility"]
    assert missing_images == loaded_images


def test_new_sun_writes_finite_views_previews_and_report(cli, native, decomposed):
    sun = rotate_about_z(lighting(decomposed)["sun"]["direction"], 25)
    r = cli("-q", "relight", decomposed, "--sun-dir", *sun)
    assert r.returncode == 0, r.stderr
    folders = [p for p in (decomposed / "relit").iterdir() if p.name.startswith("el")]
    assert len(folders) == 1, "default tag el<deg>_az<deg>"
    folder = folders[0]
    report = json.loads((folder / "relight.json").read_text())
    assert report["format"] == "sunshift-relight/1" and report["tag"] == folder.name
    assert report["sun"]["direction"] == pytest.approx(np.array(sun) / np.linalg.norm(sun))
    assert [v["name"] for v in report["views"]] == list(VIEWS)
    assert "w_sun" in report["weights"]["why"]
    for name in VIEWS:
        relit, _ = native.read_channels(str(folder / f"{name}.exr"))
        assert relit.shape[-1] == 3 and np.isfinite(relit).all() and (relit >= 0).all()
        assert (folder / f"{name}.png").stat().st_size > 0


def test_module_relighter_matches_cli(cli, native, decomposed):
    sun = rotate_about_z(lighting(decomposed)["sun"]["direction"], -15)
    r = cli("-q", "relight", decomposed, "--sun-dir", *sun, "--tag", "cli")
    assert r.returncode == 0, r.stderr
    relighter = native.Relighter(str(decomposed), "side")
    assert (relighter.name, relighter.width, relighter.height) == ("side", *native.load_scene(str(FIXTURE_SCENE)).views[1].image.shape[1::-1])
    ours = relighter.relight(sun)
    theirs, _ = native.read_channels(str(decomposed / "relit" / "cli" / "side.exr"))
    np.testing.assert_array_equal(ours, theirs)
    v = relighter.visibility(sun)
    assert v.shape == ours.shape[:2] and ((v >= 0) & (v <= 1)).all()  # blurred at the edges
    both_rgb, both_v = relighter.relight_with_visibility(sun)
    np.testing.assert_array_equal(both_rgb, ours)
    np.testing.assert_array_equal(both_v, v)
    w = relighter.weights(relighter.sun_direction)
    assert w["sun"] == pytest.approx((1, 1, 1)) and w["sky"] == pytest.approx((1, 1, 1))
    with pytest.raises(ValueError, match="sun_radiance"):
        relighter.relight(sun, "bright")
    with pytest.raises(ValueError, match="above the horizon"):
        relighter.relight((0.0, 1.0, -0.1))
    with pytest.raises(ValueError, match="no view named 'nope'"):
        native.Relighter(str(decomposed), "nope")
    assert native.relight_view_names(str(decomposed)) == sorted(VIEWS)


def test_deterministic_and_inputs_untouched(cli, decomposed):
    before_layers = digest(decomposed / "layers")
    before_scene = digest(FIXTURE_SCENE)
    sun = rotate_about_z(lighting(decomposed)["sun"]["direction"], 40)
    hashes = []
    for tag in ("det1", "det2"):
        r = cli("-q", "relight", decomposed, "--sun-dir", *sun, "--tag", tag)
        assert r.returncode == 0, r.stderr
        hashes.append({k: v for k, v in digest(decomposed / "relit" / tag).items() if k != "relight.json"})
    assert hashes[0] == hashes[1]
    assert digest(decomposed / "layers") == before_layers and digest(FIXTURE_SCENE) == before_scene


def test_grazing_sun_is_finite(cli, native, decomposed):
    r = cli("-q", "relight", decomposed, "--sun-dir", 1, 0, 0.01, "--tag", "grazing")
    assert r.returncode == 0, r.stderr
    for name in VIEWS:
        relit, _ = native.read_channels(str(decomposed / "relit" / "grazing" / f"{name}.exr"))
        assert np.isfinite(relit).all() and (relit >= 0).all()
    weights = json.loads((decomposed / "relit" / "grazing" / "relight.json").read_text())["weights"]
    assert max(weights["sun"]) < 0.5  # through ~35 air masses


@pytest.mark.parametrize("args, message", [
    (("--sun-dir", 0, 0, -1), "above the horizon"),
    (("--sun-dir", 1, 0, 0), "above the horizon"),
    (("--sun-dir", 0, 0, 0), "non-zero"),
    (("--sun-dir", 0, 0, 1, "--tag", "a/b"), "plain folder name"),
    (("--time", "2026-06-21T12:00:00+02:00"), "latitude/longitude"),
])
def test_bad_suns_are_clear_errors(cli, decomposed, args, message):
    before = sorted(p.name for p in (decomposed / "relit").iterdir()) if (decomposed / "relit").exists() else []
    r = cli("-q", "relight", decomposed, *args)
    assert r.returncode == 1 and message in r.stderr, r.stderr
    after = sorted(p.name for p in (decomposed / "relit").iterdir()) if (decomposed / "relit").exists() else []
    assert after == before  # nothing written


def test_missing_or_broken_out_folder(cli, tmp_path, decomposed):
    r = cli("-q", "relight", tmp_path / "nope", "--sun-dir", 0, 0, 1)
    assert r.returncode == 1 and "output folder not found" in r.stderr
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "lighting.json").write_text("{not json")
    r = cli("-q", "relight", broken, "--sun-dir", 0, 0, 1)
    assert r.returncode == 1 and "lighting.json" in r.stderr and "invalid JSON" in r.stderr
    r = cli("-q", "relight", decomposed)
    assert r.returncode == 1 and "--sun-dir" in r.stderr


def test_eval_on_the_sample_reports_the_gt_layer_bound(cli, tmp_path):
    """The bundled sample has GT layers for its relit suns: eval scores the GT-layer upper bound
    and the moved shadows; the bound is above the proxy-only relight for every sun."""
    sample = os.path.join(SOURCE_DIR, "samples", "courtyard")
    out = tmp_path / "out"
    r = cli("-q", "decompose", sample, "-o", out)
    assert r.returncode == 0, r.stderr
    r = cli("-q", "eval", sample, out, "--json", tmp_path / "report.json")
    assert r.returncode == 0, r.stderr
    casters = json.loads((out / "lighting.json").read_text())["casters"]["views"]
    assert sum(1 for c in casters if c["triangles"] > 0) >= 10  # the courtyard's views all see cast shadows
    report = json.loads((tmp_path / "report.json").read_text())
    relit = report["summary"]["relit"]
    assert sorted(relit) == ["az+10", "az+40", "el+15", "el-15"]
    for tag, figures in relit.items():
        psnr = figures["psnr_linear"]
        assert isinstance(psnr["gt_layers"], float) and psnr["gt_layers"] > psnr["proxy_only"] + 3, (tag, psnr)
        assert 0 < figures["shadow_f1"]["sunshift"] <= 1 and 0 < figures["shadow_f1"]["identity"] <= 1
    assert all(v == "fixed (the GT lamp keeps its colour)" for v in report["relit_sun_radiance"].values())
    # Agreement of the relit shadows between overlapping views, for the method, the proxy-only
    # baseline and the GT new visibility (the measure's floor on this proxy).
    assert report["relit_casters"] == "fused: one caster for all views"
    agreement = report["relit_view_disagreement"]
    assert sorted(agreement) == sorted(relit)
    for tag, a in agreement.items():
        assert a["vertex_view_pairs"] > 1000, tag
        for key in ("sunshift", "proxy_only", "gt_new_visibility"):
            assert 0 <= a[key] < 0.5, (tag, key, a)
    # The fusion removed part of the union of the per-view casters. With each view's own caster
    # only the method's figures change: the baselines and the GT-layer bound stay bit-identical.
    assert 0 < report["caster_fusion"]["triangles_removed"] < report["caster_fusion"]["triangles_in"]
    r = cli("-q", "eval", sample, out, "--per-view-casters", "--json", tmp_path / "per_view.json")
    assert r.returncode == 0, r.stderr
    per_view = json.loads((tmp_path / "per_view.json").read_text())
    assert per_view["relit_casters"] == "per view" and "caster_fusion" not in per_view
    for tag in relit:
        for metric in ("psnr_linear", "psnr_srgb"):
            for key in ("identity", "proxy_only", "gt_layers"):
                assert per_view["summary"]["relit"][tag][metric][key] == relit[tag][metric][key], (tag, metric, key)
        assert per_view["relit_view_disagreement"][tag]["gt_new_visibility"] == agreement[tag]["gt_new_visibility"]
