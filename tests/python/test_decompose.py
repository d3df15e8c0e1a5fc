"""sunshift decompose (stages 1-4 and the proxy-only layers) on the fixture scene: every output
written, finite, in range; deterministic; errors are clear."""
import hashlib
import json
import os

import numpy as np
import pytest

from conftest import FIXTURE_SCENE

LAYER_CHANNELS = [f"{layer}.{c}" for layer in ("reflectance", "sun_shading", "sky_shading", "indirect_shading")
                  for c in "RGB"] + ["visibility.V", "shadow_label.V"]


def run(cli, scene, out, *extra):
    r = cli("-q", "decompose", scene, "-o", out, *extra)
    assert r.returncode == 0, r.stderr
    return json.loads((out / "lighting.json").read_text())


def test_outputs_exist_are_finite_and_in_range(cli, native, tmp_path):
    report = run(cli, FIXTURE_SCENE, tmp_path / "out")
    out = tmp_path / "out"
    for name in ("front", "side", "back"):
        data, names = native.read_channels(str(out / "layers" / f"{name}.exr"))
        assert sorted(names) == sorted(LAYER_CHANNELS)
        assert np.isfinite(data).all()
        layer = {n: data[..., i] for i, n in enumerate(names)}
        r = np.stack([layer[f"reflectance.{c}"] for c in "RGB"], -1)
        assert (r >= 0).all() and (r <= 1).all()
        v = layer["visibility.V"]
        assert ((v >= 0) & (v <= 1)).all()  # stage 6: matted penumbra between the binary labels
        assert np.isin(v, [0.0, 1.0]).mean() > 0.5  # fractional only in the band along boundaries
        assert (out / "baselines" / "proxy_only" / f"{name}.exr").exists()
    env, _ = native.read_channels(str(out / "envmap.exr"))
    assert env.shape == (128, 256, 3) and np.isfinite(env).all() and (env >= 0).all()
    mesh = native.read_mesh(str(out / "proxy_colored.ply"))
    assert mesh.colors.shape == (12, 3)
    assert report["main_plane"]["found"] and report["main_plane"]["normal"] == pytest.approx([0, 0, 1])
    assert report["sun"]["estimate"]["pairs"] >= 1
    kmeans = report["sun"]["estimate"]["kmeans"]  # stage 4's luminance clustering, one per view
    assert kmeans["clusters"] == 4 and kmeans["tolerance"] == 1e-7 and kmeans["max_iterations"] == 100
    assert len(kmeans["per_view"]) == 3
    for k in kmeans["per_view"]:
        assert k["converged"] is True and 1 <= k["iterations"] <= 100 and k["last_move"] < 1e-7
        assert k["values"] > 0 and 0 < k["rms_residual"] < 1  # luminances of an image in [0, 1]
    assert report["environment_map"]["diffusion_residual"] < 1e-4
    assert report["environment_map"]["diffusion_converged"] is True
    assert all(np.isfinite(report["sun"]["color"]))


def test_reflectance_is_input_over_shading(cli, native, tmp_path):
    """R = I / (v S_sun + S_sky + S_ind) wherever the reflectance is not clamped."""
    run(cli, FIXTURE_SCENE, tmp_path / "out")
    scene = native.load_scene(FIXTURE_SCENE)
    data, names = native.read_channels(str(tmp_path / "out" / "layers" / "front.exr"))
    get = lambda n: data[..., names.index(n)]
    image = scene.views[0].image
    for i, c in enumerate("RGB"):
        s = get("visibility.V") * get(f"sun_shading.{c}") + get(f"sky_shading.{c}") + get(f"indirect_shading.{c}")
        r = get(f"reflectance.{c}")
        ok = (s > 1e-3) & (r > 0) & (r < 1)
        assert ok.sum() > 100
        np.testing.assert_allclose(r[ok] * s[ok], image[..., i][ok], rtol=1e-5, atol=1e-6)


def test_same_input_same_bytes(cli, tmp_path):
    digests = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        run(cli, FIXTURE_SCENE, out)
        h = hashlib.sha256()
        for path in sorted(p for p in out.rglob("*") if p.is_file() and p.name != "lighting.json"):
            h.update(path.read_bytes())
        digests.append(h.hexdigest())
    assert digests[0] == digests[1]


def test_sun_colour_from_scene_json_skips_estimation(cli, fixture_scene, tmp_path):
    doc = json.loads((fixture_scene / "scene.json").read_text())
    doc["sun"]["color"] = [1.0, 0.95, 0.85]
    (fixture_scene / "scene.json").write_text(json.dumps(doc))
    report = run(cli, fixture_scene, tmp_path / "out")
    assert report["sun"]["color"] == [1.0, 0.95, 0.85]
    assert report["sun"]["estimate"]["source"] == "scene.json"


def test_inputs_are_not_modified(cli, fixture_scene, tmp_path):
    before = {p: p.read_bytes() for p in fixture_scene.rglob("*") if p.is_file()}
    run(cli, fixture_scene, tmp_path / "out")
    after = {p: p.read_bytes() for p in fixture_scene.rglob("*") if p.is_file()}
    assert before == after


def test_shadow_labels_run_by_default_and_stay_finite(cli, native, tmp_path):
    report = run(cli, FIXTURE_SCENE, tmp_path / "out")
    assert report["layers"]["model"].startswith("shadow labels")
    for entry in report["views"]:
        assert entry["shadow_labels"]["why"]  # what ran, or why it was skipped
    for name in ("front", "side", "back"):
        data, names = native.read_channels(str(tmp_path / "out" / "layers" / f"{name}.exr"))
        assert np.isfinite(data).all()
        labels = data[..., names.index("shadow_label.V")]
        assert set(np.unique(labels)) <= {0.0, 0.5, 1.0}
        v = data[..., names.index("visibility.V")]
        assert ((v >= 0) & (v <= 1)).all()


def test_no_label_shadows_reports_why_labelling_did_not_run(cli, tmp_path):
    report = run(cli, FIXTURE_SCENE, tmp_path / "out", "--no-label-shadows")
    assert report["layers"]["model"].startswith("proxy visibility")
    assert all("--no-label-shadows" in v["shadow_labels"]["why"] for v in report["views"])


def test_unseen_sky_model_option(cli, tmp_path):
    """The unseen sky is the fitted single-scattering atmosphere by default, Preetham on request;
    the Preetham fit (which relighting reads) is reported either way; a bad name is refused."""
    default = run(cli, FIXTURE_SCENE, tmp_path / "a")
    preetham = run(cli, FIXTURE_SCENE, tmp_path / "p", "--unseen-sky", "preetham")
    assert default["sky"]["model"] == preetham["sky"]["model"] == "perez-preetham"
    assert default["sky"]["turbidity"] == preetham["sky"]["turbidity"]
    unseen = default["sky"]["unseen_sky"]
    assert unseen["model"] == "single-scattering atmosphere", unseen
    assert 0.03 <= unseen["aerosol_density"] <= 30 and unseen["converged"]
    assert all(k > 0 for k in unseen["scale"]) and np.isfinite(unseen["rms_relative_residual"])
    assert preetham["sky"]["unseen_sky"] == {"model": "perez-preetham"}
    r = cli("-q", "decompose", FIXTURE_SCENE, "-o", tmp_path / "x", "--unseen-sky", "hosek")
    assert r.returncode != 0 and "unseen-sky" in r.stderr


def test_second_pass_runs_by_default_with_the_other_views_evidence(cli, native, tmp_path):
    """Stages 5-7 run twice by default, the second stage 5 with the other views' voted final v as
    prior evidence (docs/multiview_vote.md, session 7); --no-second-pass runs them once; the GT
    oracle of the evidence is reported as such; the layers stay finite and in range either way."""
    default = run(cli, FIXTURE_SCENE, tmp_path / "a")
    once = run(cli, FIXTURE_SCENE, tmp_path / "b", "--no-second-pass")
    oracle = run(cli, FIXTURE_SCENE, tmp_path / "c", "--second-pass-oracle-gt")
    assert default["second_pass"]["ran"] and not default["second_pass"]["oracle"]
    assert default["second_pass"]["evidence_pixels"] > 0
    assert default["timings"]["first_pass_s"] >= 0
    # Sub-stage times of each pass (docs/solvers.md, session 8): parts of the pass they time.
    first, late = default["timings"]["first_pass"], default["timings"]["late_stages"]
    assert set(first) == set(late) and all(t >= 0 for t in first.values())
    # The sequential sub-stages are parts of the pass's wall time; stages 6-7 run the views in
    # parallel and report thread-seconds summed over the views (decompose.cc), at most the pass's
    # wall time per worker thread.
    wall = default["timings"]["first_pass_s"]
    parallel = ("stage6_s", "band_env_s", "refine_s")
    assert sum(t for k, t in first.items() if k not in parallel) <= wall + 1e-3
    assert sum(first[k] for k in parallel) <= wall * max(os.cpu_count() or 1, 1) + 1e-3
    assert "second_pass" not in once
    assert oracle["second_pass"]["oracle"] and oracle["second_pass"]["evidence_pixels"] > 0
    for out in ("a", "b", "c"):
        for name in ("front", "side", "back"):
            data, names = native.read_channels(str(tmp_path / out / "layers" / f"{name}.exr"))
            assert np.isfinite(data).all()
            v = data[..., names.index("visibility.V")]
            assert ((v >= 0) & (v <= 1)).all()
