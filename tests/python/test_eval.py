"""sunshift eval on the fixture scene, whose ground truth is exact: a perfect estimate must score
perfectly, the identity baseline must match numbers computed here with numpy."""
import json
import os

import numpy as np
import pytest

from conftest import FIXTURE_SCENE

GT = os.path.join(FIXTURE_SCENE, "gt")
VIEWS = ["front", "side", "back"]


def write_perfect_layers(native, out):
    for name in VIEWS:
        layers, names = [], []
        for layer in ("reflectance", "sun_shading", "sky_shading", "indirect_shading"):
            a, _ = native.read_channels(os.path.join(GT, name, layer + ".exr"))
            layers.append(a)
            names += [f"{layer}.{c}" for c in "RGB"]
        v, _ = native.read_channels(os.path.join(GT, name, "visibility.exr"))
        layers += [v, (v > 0.5).astype(np.float32)]
        names += ["visibility.V", "shadow_label.V"]
        native.write_image(str(out / "layers" / f"{name}.exr"), np.concatenate(layers, axis=2), names, half=False)
    gt = json.load(open(os.path.join(GT, "lighting.json")))
    with open(out / "lighting.json", "w") as fh:
        json.dump({"scene": FIXTURE_SCENE, "sun": {"direction": gt["sun_direction"], "color": gt["sun_color"]},
                   "main_plane": {"normal": [0, 0, 1]}, "sky": {"model": "constant (mean observed sky)"}}, fh)


def test_perfect_estimate_scores_perfectly(native, tmp_path):
    write_perfect_layers(native, tmp_path)
    scene = native.load_scene(FIXTURE_SCENE)
    report = native.evaluate(scene, str(tmp_path))
    s = report["summary"]
    assert s["reflectance"]["lmse"]["sunshift"] == pytest.approx(0, abs=1e-12)
    assert s["shading"]["lmse"]["sunshift"] == pytest.approx(0, abs=1e-12)
    assert s["shadow"]["f1"]["sunshift"] == 1.0
    # Eval relights the layers itself (stage 9, in memory). With the exact layers the remaining
    # error is the relight model's own: the fixture's box is shaded with face normals, the relight
    # uses the proxy's interpolated vertex normals for the new cosine (as decompose does).
    relit = s["relit"]["alt"]["psnr_linear"]
    assert relit["sunshift"] > relit["identity"] + 3, relit
    assert report["relit_sun_radiance"] == {"alt": "fixed (the GT lamp keeps its colour)"}
    # This lighting.json has a constant sky: the bound and the method were relit with unit weights.
    weights = report["relit_weights"]["alt"]
    assert weights["sun"] == weights["sky"] == weights["indirect"] == [1.0, 1.0, 1.0]
    assert "no sky model was fitted" in weights["why"]
    assert report["sun_color"]["relative_error"]["sunshift"] == pytest.approx(0, abs=1e-12)
    assert s["reflectance"]["lmse"]["proxy_only"].startswith("pending")


def test_identity_baseline_matches_numpy(native, tmp_path):
    scene = native.load_scene(FIXTURE_SCENE)
    report = native.evaluate(scene, str(tmp_path))
    tracer = native.RayTracer(scene.proxy)
    for view, entry in zip(scene.views, report["views"]):
        assert entry["name"] == view.name
        sky, _ = native.read_channels(os.path.join(GT, view.name, "sky_mask.exr"))
        tri = native.render_view_maps(tracer, view.camera)["triangle_id"]
        valid = (tri >= 0) & (sky[..., 0] < 0.5) & view.valid
        assert entry["valid_pixels"] == int(valid.sum())
        truth, _ = native.read_channels(os.path.join(GT, "relit", "alt", f"{view.name}.exr"))
        mse = np.mean((view.image[valid].astype(np.float64) - truth[valid]) ** 2)
        assert entry["relit"]["alt"]["psnr_linear"]["identity"] == pytest.approx(10 * np.log10(1 / mse), rel=1e-6)
        v, _ = native.read_channels(os.path.join(GT, view.name, "visibility.exr"))
        has_shadow = bool((v[..., 0][valid] < 0.5).any())
        assert entry["shadow"]["f1"]["identity"] == (0.0 if has_shadow else 1.0)
        assert entry["reflectance"]["lmse"]["sunshift"] == "missing"


def test_cli_eval_writes_report_and_table(cli, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    r = cli("-q", "eval", FIXTURE_SCENE, out, "--json", tmp_path / "report.json")
    assert r.returncode == 0, r.stderr
    assert "reflectance lmse" in r.stdout and "identity" in r.stdout
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["format"] == "sunshift-eval/1" and report["relit_tags"] == ["alt"]
    assert len(report["views"]) == 3


def test_eval_needs_ground_truth(cli, fixture_scene, tmp_path):
    doc = json.loads((fixture_scene / "scene.json").read_text())
    del doc["gt"]
    (fixture_scene / "scene.json").write_text(json.dumps(doc))
    r = cli("-q", "eval", fixture_scene, tmp_path)
    assert r.returncode == 1 and "no 'gt' folder" in r.stderr
    r = cli("-q", "eval", FIXTURE_SCENE, tmp_path / "missing")
    assert r.returncode == 1 and "output folder not found" in r.stderr


def _darken_lit_block(native, layers_path, size=6):
    """Sets the size × size block of fully lit pixels nearest the image centre to cast shadow."""
    data, names = native.read_channels(str(layers_path))
    v = data[..., names.index("visibility.V")]
    h, w = v.shape
    blocks = [(abs(y + size / 2 - h / 2) + abs(x + size / 2 - w / 2), y, x)
              for y in range(h - size + 1) for x in range(w - size + 1) if (v[y:y + size, x:x + size] >= 0.99).all()]
    assert blocks, f"{layers_path}: no fully lit {size}x{size} block"
    _, y, x = min(blocks)
    data[y:y + size, x:x + size, names.index("visibility.V")] = 0.0
    data[y:y + size, x:x + size, names.index("shadow_label.V")] = 0.0
    native.write_image(str(layers_path), data, names, half=False)


def test_eval_casters_from_swaps_only_the_casters(cli, native, decomposed_fixture, tmp_path):
    """`eval --casters-from` relights OUT's layers through another output's casters: the layer
    figures stay OUT's, the relit ones follow the casters (bench/caster_swap.py's measurement)."""
    import shutil
    changed = tmp_path / "changed"
    shutil.copytree(decomposed_fixture, changed)
    _darken_lit_block(native, changed / "layers" / "front.exr")

    def report(out, casters=None):
        args = ["-q", "eval", FIXTURE_SCENE, out, "--json", tmp_path / "r.json"]
        if casters is not None:
            args += ["--casters-from", casters]
        r = cli(*args)
        assert r.returncode == 0, r.stderr
        return json.loads((tmp_path / "r.json").read_text())

    def relit(rep):
        return [v["relit"]["alt"]["psnr_linear"]["sunshift"] for v in rep["views"]]

    own = report(decomposed_fixture)
    same = report(decomposed_fixture, decomposed_fixture)
    assert relit(same) == relit(own) and same["relit_casters_from"] == str(decomposed_fixture)
    assert "relit_casters_from" not in own
    # The front view's extra shadow cluster is a caster the original does not have: the fused
    # caster the relight used is the other folder's (the fixture's GT sun turns 60° or more in
    # azimuth, so v' is the proxy's alone there and the relit figures cannot show it).
    through_changed = report(decomposed_fixture, changed)
    changed_own = report(changed)
    assert changed_own["caster_fusion"]["triangles_in"] > own["caster_fusion"]["triangles_in"]
    assert through_changed["caster_fusion"]["triangles_in"] == changed_own["caster_fusion"]["triangles_in"]
    assert report(changed, decomposed_fixture)["caster_fusion"] == own["caster_fusion"]
    # The layers are OUT's: every layer figure is unchanged.
    for key in ("reflectance", "shading", "shadow"):
        assert through_changed["summary"][key] == own["summary"][key]
    assert all(np.isfinite(relit(through_changed)))

    r = cli("-q", "eval", FIXTURE_SCENE, decomposed_fixture, "--casters-from", tmp_path / "nowhere")
    assert r.returncode == 1 and "layers folder of the casters not found" in r.stderr
