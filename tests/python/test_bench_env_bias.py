"""bench/env_bias.py on the fixture scene: the report is finite and its oracle layers do what they
claim (the colour oracle leaves no shadow-minus-lit bias per view and channel; both keep R * S_tot,
the photo, wherever S_env could absorb the change)."""
import json
import os
import subprocess
import sys

import numpy as np

from conftest import FIXTURE_SCENE, SOURCE_DIR

BENCH = os.path.join(SOURCE_DIR, "bench", "env_bias.py")


def layers(native, out, name):
    data, names = native.read_channels(os.path.join(out, "layers", name + ".exr"))
    return {n: data[..., i].astype(np.float64) for i, n in enumerate(names)}


def rgb(lay, prefix):
    return np.stack([lay[f"{prefix}.{c}"] for c in "RGB"], -1)


def run(*args):
    r = subprocess.run([sys.executable, BENCH, FIXTURE_SCENE, *map(str, args)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return r


def test_report_and_oracles(native, decomposed_fixture, tmp_path):
    run(decomposed_fixture, "--json", tmp_path / "bias.json")
    report = json.loads((tmp_path / "bias.json").read_text())[str(decomposed_fixture)]
    assert report["R_shadow"]["pixels"] > 100 and report["R_lit"]["pixels"] > 1000
    assert all(np.isfinite(report[k]["percent_rgb"]).all() for k in report)

    scene = native.load_scene(FIXTURE_SCENE)
    tracer = native.RayTracer(scene.proxy)
    for kind in ("colour", "full"):
        oracle = tmp_path / kind
        run(decomposed_fixture, "--oracle", kind, "--oracle-out", oracle)
        assert not (oracle / "casters" / "fused.json").exists()
        moved = 0
        for view in scene.views:
            before, after = layers(native, decomposed_fixture, view.name), layers(native, oracle, view.name)
            gt_dir = os.path.join(FIXTURE_SCENE, "gt", view.name)
            gt_r = native.read_channels(os.path.join(gt_dir, "reflectance.exr"))[0][..., :3].astype(np.float64)
            gt_v = native.read_channels(os.path.join(gt_dir, "visibility.exr"))[0][..., 0]
            sky = native.read_channels(os.path.join(gt_dir, "sky_mask.exr"))[0][..., 0] > 0.5
            valid = (native.render_view_maps(tracer, view.camera)["triangle_id"] >= 0) & ~sky & \
                np.asarray(view.valid).astype(bool)
            r0, r1 = rgb(before, "reflectance"), rgb(after, "reflectance")
            changed = (np.abs(r1 - r0) > 1e-6).any(-1)
            assert not (changed & (gt_v >= 0.5)).any()  # only GT-shadowed pixels move
            moved += changed.sum()
            if not changed.any():
                continue

            def photo(lay):
                return rgb(lay, "reflectance") * (lay["visibility.V"][..., None] * rgb(lay, "sun_shading") +
                                                  rgb(lay, "sky_shading") + rgb(lay, "indirect_shading"))
            # Where the new S_env stayed > 0 the photo is reproduced (float32 layers).
            kept = changed & (rgb(after, "sky_shading") + rgb(after, "indirect_shading") > 1e-4).all(-1)
            assert kept.sum() > 0.5 * changed.sum()
            np.testing.assert_allclose(photo(after)[kept], photo(before)[kept], rtol=1e-4, atol=1e-6)
            if kind == "colour":
                ok = changed & (gt_r > 1e-4).all(-1)
                lit = valid & (r0 > 1e-4).all(-1) & (gt_r > 1e-4).all(-1) & (gt_v >= 0.5)
                shadow_bias = np.log(r1[ok] / gt_r[ok]).mean(0)
                lit_bias = np.log(r0[lit] / gt_r[lit]).mean(0)
                assert np.abs(shadow_bias - lit_bias).max() < 1e-3, (shadow_bias, lit_bias)
                before_gap = np.abs(np.log(r0[ok] / gt_r[ok]).mean(0) - lit_bias).max()
                assert before_gap > 0.1  # the fixture's shadow does carry a colour bias to remove
        assert moved > 100
