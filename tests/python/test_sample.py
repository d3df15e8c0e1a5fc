"""The bundled sample (samples/courtyard): its ground-truth layers reproduce the rendered images
(issue 3, item 3), and `sunshift eval` runs on it with its baselines (item 7)."""
import json
import os

import numpy as np

from conftest import SOURCE_DIR

SAMPLE = os.path.join(SOURCE_DIR, "samples", "courtyard")


def test_gt_layers_reproduce_the_images(native):
    scene = native.load_scene(SAMPLE)
    assert len(scene.views) == 12
    means, p95s = [], []
    for view in scene.views:
        gt = os.path.join(SAMPLE, "gt", view.name)
        read = lambda n: native.read_channels(os.path.join(gt, n + ".exr"))[0]
        r, s_sun, v = read("reflectance"), read("sun_shading"), read("visibility")
        s_sky, s_ind, sky = read("sky_shading"), read("indirect_shading"), read("sky_mask")[..., 0] > 0.5
        model = r * (v * s_sun + s_sky + s_ind)
        image = view.image
        rel = np.abs(model - image).max(-1)[~sky] / np.maximum(image.max(-1)[~sky], 1e-3)
        means.append(rel.mean())
        p95s.append(np.percentile(rel, 95))
        assert np.isfinite(model).all()
        assert ((v >= 0) & (v <= 1)).all()
    print(f"GT reconstruction: mean {np.mean(means):.4f}, p95 {np.mean(p95s):.4f}")
    assert np.mean(means) < 0.02  # DESIGN target; silhouettes mixing in sky explain the tail


def test_eval_runs_with_baselines(cli, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    r = cli("-q", "eval", SAMPLE, out, "--json", tmp_path / "report.json")
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert sorted(report["relit_tags"]) == ["az+10", "az+40", "el+15", "el-15"]
    for tag in report["relit_tags"]:
        figure = report["summary"]["relit"][tag]["psnr_linear"]
        assert 10 < figure["identity"] < 60
        assert figure["gt_layers"].startswith("pending")
