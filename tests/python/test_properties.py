"""Numerical properties of `sunshift decompose` over random generated scenes (issue 8, item 4).

Each scene (seeded: the same scenes on every run) is a ground plane with random boxes and a wall,
2-3 small cameras of random COLMAP models, a sun from grazing (0.5 deg) to near the zenith, and
images either ray-traced from the proxy (Lambert sun with cast shadows + sky + noise; some faces
at cos ~ 0 or facing away from the sun) or pure random values. Half the scenes give the sun colour in
scene.json; the others make decompose estimate it from cast-shadow boundaries, which may fail only
with the documented reason. Every run must give:
  - finite values in every layer, the environment map, the coloured proxy and lighting.json;
  - reflectance in the documented clamp [0, 1], visibility in [0, 1], shadings >= 0,
    shadow labels in {0, 0.5, 1};
  - every solver's residual reported in lighting.json (diffusion fill of the environment map with
    whether it converged, sky fit, penumbra matte; the shadow-label min cut's energy when stage 5
    runs);
  - the same bytes from two runs (lighting.json: the same apart from its timings);
and `sunshift relight` of each decomposition for a random sun and a grazing one (0.2-1 deg) gives
finite, non-negative relit views with the same bytes from both decompositions, while a sun below
the horizon gets exit 1 and the documented reason.
"""
import json
import math
import os
import sys

import numpy as np
import pytest

from conftest import SOURCE_DIR

sys.path.insert(0, os.path.join(SOURCE_DIR, "tests", "data"))
import make_fixture_scene as fixture_generator  # noqa: E402  (the fixture's ray-cast shading)

SEED = 20261213
SCENES = 8
OUTCOMES = {}  # scene index -> "decomposed" | "failed as documented", for the last test
LAYERS = ("reflectance", "sun_shading", "sky_shading", "indirect_shading")


def box(center, size, height, angle):
    """8 corners and 12 outward triangles of a box standing on z = 0, turned by angle about z."""
    c, s = math.cos(angle), math.sin(angle)
    corners = []
    for z in (0.0, height):
        for y in (-size[1] / 2, size[1] / 2):
            for x in (-size[0] / 2, size[0] / 2):
                corners.append([center[0] + c * x - s * y, center[1] + s * x + c * y, z])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    faces = [f for a, b, c_, d in quads for f in ([a, b, c_], [a, c_, d])]
    return corners, faces


def random_proxy(rng):
    half = rng.uniform(4, 8)
    vertices = [[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]]
    faces = [[0, 1, 2], [0, 2, 3]]
    parts = [box(rng.uniform(-2.5, 2.5, 2), rng.uniform(0.3, 2.5, 2), rng.uniform(0.3, 3), rng.uniform(0, math.pi))
             for _ in range(rng.integers(1, 4))]
    # A thin wall: a two-sided vertical quad, lit at grazing incidence for many suns.
    wall_x = rng.uniform(-3, 3)
    parts.append(([[wall_x, -2, 0], [wall_x, 2, 0], [wall_x, 2, 2.5], [wall_x, -2, 2.5]],
                  [[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]]))
    for corners, part_faces in parts:
        offset = len(vertices)
        vertices += corners
        faces += [[offset + i for i in f] for f in part_faces]
    return np.array(vertices, np.float32), np.array(faces, np.int32)


def random_sun(rng, kind):
    elevation = {"grazing": rng.uniform(0.5, 3), "low": rng.uniform(5, 20), "mid": rng.uniform(20, 70),
                 "zenith": rng.uniform(85, 89.5)}[kind]
    azimuth = rng.uniform(0, 2 * math.pi)
    e = math.radians(elevation)
    return np.array([math.cos(e) * math.cos(azimuth), math.cos(e) * math.sin(azimuth), math.sin(e)])


def random_camera(rng, native):
    width = int(rng.choice([24, 40, 64]))
    height = width * 3 // 4
    f = width * rng.uniform(0.7, 1.4)
    cx, cy = width / 2 + rng.uniform(-1, 1), height / 2 + rng.uniform(-1, 1)
    model, params = [
        ("PINHOLE", [f, f * rng.uniform(0.98, 1.02), cx, cy]),
        ("SIMPLE_PINHOLE", [f, cx, cy]),
        ("SIMPLE_RADIAL", [f, cx, cy, rng.uniform(-0.05, 0.05)]),
        ("OPENCV", [f, f, cx, cy, rng.uniform(-0.05, 0.05), rng.uniform(-0.01, 0.01), 1e-3, -1e-3]),
    ][rng.integers(0, 4)]
    azimuth = rng.uniform(0, 2 * math.pi)
    radius = rng.uniform(7, 12)
    center = np.array([radius * math.cos(azimuth), radius * math.sin(azimuth), rng.uniform(1.5, 7)])
    r, t = fixture_generator.look_at(center, np.array([*rng.uniform(-1, 1, 2), 0.5]))
    q = native.qvec_from_rotation(r)
    return native.Camera(model, width, height, params, q, t), model, params, q, t


def render(tracer, mesh, camera, sun, rng):
    """The fixture's Lambert sun with cast shadows + constant sky shading, with a random albedo per
    face, random sun colour and sky, and a little noise."""
    traced = fixture_generator.trace_sun(tracer, mesh, camera, sun)
    tri, hit = np.maximum(traced["triangle"], 0), traced["hit"]
    albedos = rng.uniform(0.05, 0.9, (len(mesh.triangles), 3))
    sun_color = rng.uniform(0.6, 1.4, 3)
    sky_shading = rng.uniform(0.05, 0.4, 3)
    radiance = albedos[tri] * (sun_color * (traced["cos"] * traced["visibility"])[:, None] + sky_shading)
    image = np.where(hit[:, None], radiance, rng.uniform(0.2, 1.0, 3))
    image *= 1 + rng.normal(0, 0.01, image.shape)
    return np.clip(image, 0, None).astype(np.float32).reshape(camera.height, camera.width, 3)


def make_scene(native, root, rng, index):
    """Writes one random scene folder; returns (scene folder, whether scene.json gives the sun colour)."""
    vertices, triangles = random_proxy(rng)
    mesh = native.Mesh(vertices, triangles)
    tracer = native.RayTracer(mesh)
    sun = random_sun(rng, ["mid", "grazing", "zenith", "grazing", "low", "zenith", "mid", "low"][index % 8])
    random_images = index % 3 == 2
    give_color = random_images or index % 2 == 1
    folder = root / f"scene{index}"
    os.makedirs(folder / "images")
    os.makedirs(folder / "sparse")
    native.write_ply(str(folder / "proxy.ply"), mesh)
    cameras, images = [], []
    for i in range(1, int(rng.integers(2, 4)) + 1):
        camera, model, params, q, t = random_camera(rng, native)
        if random_images:
            image = rng.uniform(0, 2, (camera.height, camera.width, 3)).astype(np.float32)
        else:
            image = render(tracer, mesh, camera, sun, rng)
        name = f"view{i}.exr"
        if i == 2:  # one 8-bit sRGB photo (clipped pixels get masked)
            name = f"view{i}.png"
            srgb = fixture_generator.to_srgb(image)
            native.write_image(str(folder / "images" / name), srgb.astype(np.float32), half=False)
        else:
            native.write_image(str(folder / "images" / name), image)
        cameras.append(f"{i} {model} {camera.width} {camera.height} " + " ".join(repr(float(p)) for p in params))
        images.append(f"{i} " + " ".join(repr(float(x)) for x in q) + " " +
                      " ".join(repr(float(x)) for x in t) + f" {i} {name}\n")
    (folder / "sparse" / "cameras.txt").write_text("\n".join(cameras) + "\n")
    (folder / "sparse" / "images.txt").write_text("\n".join(images))
    sun_spec = {"direction": sun.tolist()}
    if give_color:
        sun_spec["color"] = rng.uniform(0.5, 1.5, 3).tolist()
    doc = {"format": "sunshift-scene/1", "proxy": "proxy.ply", "up": [0, 0, 1],
           "color_space": "srgb", "sun": sun_spec}
    (folder / "scene.json").write_text(json.dumps(doc))
    return folder, give_color


def finite_numbers(value, where="lighting.json"):
    """Every number in a JSON document, with its path."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from finite_numbers(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from finite_numbers(v, f"{where}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield where, value


def relight(cli, native, out, rng_seed):
    """Relights out for a random and a grazing sun; returns {path: bytes} of out/relit/."""
    rng = np.random.default_rng(rng_seed)  # the same suns for both decompositions
    for tag, kind in (("random", "mid"), ("grazing", None)):
        if kind is None:
            a, e = rng.uniform(0, 2 * math.pi), math.radians(rng.uniform(0.2, 1))
            sun = [math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]
        else:
            sun = random_sun(rng, kind).tolist()
        r = cli("-q", "relight", out, "--sun-dir", *sun, "--tag", tag)
        assert r.returncode == 0, (tag, sun, r.stderr)
        report = json.loads((out / "relit" / tag / "relight.json").read_text())
        for where, number in finite_numbers(report, "relight.json"):
            assert math.isfinite(number), where
        for path in (out / "relit" / tag).glob("*.exr"):
            data, _ = native.read_channels(str(path))
            assert np.isfinite(data).all() and data.min() >= 0, path
            assert (path.with_suffix(".png")).exists()
    r = cli("-q", "relight", out, "--sun-dir", 0.3, 0.2, -0.05, "--tag", "night")
    assert r.returncode == 1 and "above the horizon" in r.stderr, r.stderr
    assert not (out / "relit" / "night").exists()
    files = {}
    for path in sorted(p for p in (out / "relit").rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.name == "relight.json":
            doc = json.loads(data)
            doc.pop("timings")
            data = json.dumps(doc, sort_keys=True).encode()
        files[str(path.relative_to(out))] = data
    return files


def output_bytes(out):
    """{relative path: bytes} of every output but lighting.json, and lighting.json without timings."""
    files = {}
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        files[str(path.relative_to(out))] = path.read_bytes()
    report = json.loads(files.pop("lighting.json"))
    report.pop("timings")
    return files, report


def check_outputs(native, out, report, label_shadows):
    for where, number in finite_numbers(report):
        assert math.isfinite(number), where
    assert min(report["sun"]["color"]) > 0
    env = report["environment_map"]
    # Gauss-Seidel hole fill: tolerance 1e-5, cap 4000 sweeps (lighting/envmap.h). The report says
    # whether it converged; at the cap (scenes that observe little or no sky) it did not, and the
    # last residual is what the report gives, finite and non-negative.
    assert 0 <= env["diffusion_iterations"] <= 4000 and env["diffusion_residual"] >= 0, env
    assert env["diffusion_converged"] == (env["diffusion_residual"] < 1e-5), env
    assert env["diffusion_converged"] or env["diffusion_iterations"] == 4000, env
    sky = report["sky"]
    assert {"converged", "iterations", "rms_relative_residual", "message"} <= sky.keys(), sky
    if sky["iterations"] == 0:  # too few sky samples: the fit did not run, and the report says why
        assert "skipped" in sky["message"] and sky["model"].startswith("constant"), sky
    else:
        assert sky["rms_relative_residual"] >= 0, sky
    for view in report["views"]:
        labels = view["shadow_labels"]
        assert labels["ran"] == label_shadows or "why" in labels, labels
        if labels["ran"]:
            assert labels["energy"] >= 0, labels  # the exact min cut's energy (a sum of costs in [0, 1])
        layers = view["layers"]
        assert layers["matte_iterations"] >= 0 and layers["matte_residual"] >= 0, layers
        if layers["band_pixels"] > 0:  # the penumbra matte ran: CG to a relative residual of 1e-8 (intrinsic/matting.h)
            assert layers["matte_iterations"] > 0 and layers["matte_residual"] <= 1e-8, layers

    names = sorted(p.stem for p in (out / "layers").glob("*.exr"))
    assert names == sorted(v["name"] for v in report["views"])
    for name in names:
        for folder in ("layers", os.path.join("baselines", "proxy_only")):
            path = out / folder / f"{name}.exr"
            data, channels = native.read_channels(str(path))
            assert np.isfinite(data).all(), path
            layer = {c: data[..., i] for i, c in enumerate(channels)}
            if folder != "layers":
                continue
            reflectance = np.stack([layer[f"reflectance.{c}"] for c in "RGB"], -1)
            assert reflectance.min() >= 0 and reflectance.max() <= 1, (path, reflectance.min(), reflectance.max())
            for shading in LAYERS[1:]:
                assert min(layer[f"{shading}.{c}"].min() for c in "RGB") >= 0, (path, shading)
            visibility = layer["visibility.V"]
            assert visibility.min() >= 0 and visibility.max() <= 1, path
            assert set(np.unique(layer["shadow_label.V"])) <= {0.0, 0.5, 1.0}, path
    env_map, _ = native.read_channels(str(out / "envmap.exr"))
    assert np.isfinite(env_map).all() and env_map.min() >= 0
    mesh = native.read_mesh(str(out / "proxy_colored.ply"))
    assert np.isfinite(mesh.vertices).all() and np.isfinite(mesh.colors).all()


@pytest.fixture(scope="module")
def scenes(native, tmp_path_factory):
    rng = np.random.default_rng(SEED)
    root = tmp_path_factory.mktemp("random_scenes")
    return [make_scene(native, root, rng, k) for k in range(SCENES)]


@pytest.mark.parametrize("index", range(SCENES))
def test_decompose_is_finite_clamped_reported_and_deterministic(cli, native, scenes, tmp_path, index):
    scene, give_color = scenes[index]
    label_shadows = index % 2 == 0  # stage 5 (max-flow labelling) on half of them
    extra = ["--rays", "32"] + (["--label-shadows"] if label_shadows else [])
    runs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        r = cli("-q", "decompose", scene, "-o", out, *extra)
        if not give_color and r.returncode == 1:
            # The documented fallback when shadow boundaries are too few to estimate L_sun.
            assert "cannot estimate the sun colour" in r.stderr, r.stderr
            assert not (out / "lighting.json").exists()
            runs.append(None)
            continue
        assert r.returncode == 0, (scene, r.stderr)
        report = json.loads((out / "lighting.json").read_text())
        check_outputs(native, out, report, label_shadows)
        runs.append(output_bytes(out))
        runs[-1][0].update(relight(cli, native, out, SEED + index))
    assert (runs[0] is None) == (runs[1] is None), "one run failed, the other did not"
    if runs[0] is not None:
        files, report = runs[0]
        assert sorted(files) == sorted(runs[1][0])
        for name in files:
            assert files[name] == runs[1][0][name], f"{name} differs between two runs"
        assert report == runs[1][1]
    OUTCOMES[index] = (give_color, "failed as documented" if runs[0] is None else "decomposed")
    print(f"scene {index}: colour {'given' if give_color else 'estimated'}, {OUTCOMES[index][1]}")


def test_the_sun_colour_was_estimated_on_some_scene():
    """The scenes above cover the estimation path too, not only its documented failure."""
    estimated = [outcome for give_color, outcome in OUTCOMES.values() if not give_color]
    assert len(OUTCOMES) == SCENES and "decomposed" in estimated, OUTCOMES
