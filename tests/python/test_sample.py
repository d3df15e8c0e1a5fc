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
        # No decomposition in out/: the GT-layer bound still exists (weights 1 without lighting.json).
        assert figure["gt_layers"] > figure["identity"] + 3


# Relit ground truth for the new suns (issue 6 item 4, issue 3): gt/relit/<tag>/<name>/sun_shading.exr
# (R, G, B, unshadowed L_sun·max(0, n·ω')) and visibility.exr (V, v' in [0, 1], 0 in attached shadow,
# 1 on sky), from a sun-only render B' (samples/generate/README.md "Relit ground truth").
RELIT_TAGS = ("az+10", "az+40", "el+15", "el-15")


def _relit_sun(tag):
    with open(os.path.join(SAMPLE, "gt", "relit", tag, "sun.json")) as f:
        sun = json.load(f)
    return np.asarray(sun["sun_direction"]), np.asarray(sun["sun_color"])


def _read(native, *parts):
    return native.read_channels(os.path.join(SAMPLE, "gt", *parts))


def test_relit_gt_layers_have_the_capture_conventions(native):
    names = [v.name for v in native.load_scene(SAMPLE, load_images=False).views]
    with open(os.path.join(SAMPLE, "gt", "lighting.json")) as f:
        capture_dir = np.asarray(json.load(f)["sun_direction"])
    for tag in RELIT_TAGS:
        omega, color = _relit_sun(tag)
        assert abs(omega @ capture_dir) < 0.9999  # another sun
        for name in names:
            s, s_names = _read(native, "relit", tag, name, "sun_shading.exr")
            v, v_names = _read(native, "relit", tag, name, "visibility.exr")
            assert s_names == ["R", "G", "B"] and v_names == ["V"]
            assert s.shape == (240, 320, 3) and v.shape == (240, 320, 1)
            assert np.isfinite(s).all() and np.isfinite(v).all()
            assert ((v >= 0) & (v <= 1)).all() and (s >= 0).all()
            # S_sun' = L_sun·cos: one cosine in [0, 1] behind the three channels (half precision).
            cos = s / color
            assert np.allclose(cos, cos[..., :1], atol=2e-3) and cos.max() <= 1 + 1e-3
            sky = _read(native, name, "sky_mask.exr")[0][..., 0] > 0.5
            assert (v[sky] == 1).all() and (s[sky] == 0).all()
            # Sky, attached shadow and unshadowed sun as in gt/<name>/: v' = 0 where the new sun is
            # behind the surface, and the upward ground (capture cosine = ω_z) gets cosine ω'_z.
            assert (v[..., 0][(cos[..., 0] == 0) & ~sky] == 0).all()
            capture_cos = _read(native, name, "sun_shading.exr")[0][..., 0] / color[0]
            ground = ~sky & (np.abs(capture_cos - capture_dir[2]) < 2e-4)
            assert ground.sum() > 1000
            assert abs(np.median(cos[..., 0][ground]) - omega[2]) < 2e-3


def _unexplained_sun(native, name, tag, visibility):
    """Fraction of sunlit pixels whose relit render contradicts `visibility`, and of pixels where it
    leaves negative light. With R the GT reflectance, the relit render gives the shading I'/R; what the
    sun term v'·S_sun' leaves, rest' = I'/R - v'·S_sun', is the new sky + indirect light, which must be
    >= 0 and close to the capture's S_sky + S_ind (the sky moves little; measured within a few %
    at the median), far closer than the sun term of a wrong v' (>= 0.3·S_sun' where v' is off by 0.3)."""
    r = _read(native, name, "reflectance.exr")[0]
    rest_capture = (_read(native, name, "sky_shading.exr")[0] + _read(native, name, "indirect_shading.exr")[0]).mean(-1)
    sky = _read(native, name, "sky_mask.exr")[0][..., 0] > 0.5
    image = _read(native, "relit", tag, name + ".exr")[0]
    s_sun = _read(native, "relit", tag, name, "sun_shading.exr")[0].mean(-1)
    near_sky = sky.copy()  # silhouette pixels mix in sky radiance: leave them out
    near_sky[1:] |= sky[:-1]
    near_sky[:-1] |= sky[1:]
    near_sky[:, 1:] |= near_sky[:, :-1].copy()
    near_sky[:, :-1] |= near_sky[:, 1:].copy()
    ok = ~near_sky & (r.min(-1) >= 0.05)
    rest = (image[ok] / r[ok]).mean(-1) - visibility[ok] * s_sun[ok]
    sunlit = s_sun[ok] > 0.2
    contradicted = np.abs(rest - rest_capture[ok])[sunlit] > 0.3 * s_sun[ok][sunlit]
    return contradicted.mean(), (rest < -0.02).mean(), int(sunlit.sum())


def test_relit_visibility_explains_the_relit_render(native):
    names = [v.name for v in native.load_scene(SAMPLE, load_images=False).views]
    for tag in RELIT_TAGS:
        good, wrong = [], []
        for name in names:
            v = _read(native, "relit", tag, name, "visibility.exr")[0][..., 0]
            contradicted, negative, pixels = _unexplained_sun(native, name, tag, v)
            assert pixels > 5000 and negative < 0.002, (tag, name, negative)
            good.append(contradicted)
            # Negative control: the capture sun's visibility, right everywhere the shadows did not move.
            wrong.append(_unexplained_sun(native, name, tag, _read(native, name, "visibility.exr")[0][..., 0])[0])
        print(f"{tag}: pixels contradicting v' mean {np.mean(good):.4f} max {np.max(good):.4f}; "
              f"with the capture v {np.mean(wrong):.4f}")
        assert max(good) < 0.01, (tag, good)
        assert np.mean(wrong) > 5 * np.mean(good) + 0.01, (tag, good, wrong)
