"""The proxy's normal filter (geometry/normal_filter.h, `decompose --normal-filter N`): decompose
records it in lighting.json and relight computes the same normals from it, so the relighter's sun
cosine at the photographed sun is the layers' S_sun / L_sun."""
import json
import shutil

import numpy as np
import pytest

from conftest import FIXTURE_SCENE


def subdivided_noisy_proxy(native, path, levels=3, sigma=0.01, seed=5):
    """The fixture's proxy split 4:1 `levels` times (welded midpoints), every vertex moved by
    N(0, sigma) m along its normal: a noisy proxy whose filtered normals differ from the raw ones."""
    mesh = native.read_mesh(str(path))
    V, F = [tuple(v) for v in np.asarray(mesh.vertices, np.float64)], np.asarray(mesh.triangles)
    for _ in range(levels):
        mid = {}

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                V.append(tuple((np.asarray(V[a]) + np.asarray(V[b])) / 2))
                mid[key] = len(V) - 1
            return mid[key]
        out = []
        for a, b, c in F:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            out += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        F = np.asarray(out)
    V = np.asarray(V, np.float32)
    N = np.asarray(native.proxy_vertex_normals(native.Mesh(V, F.astype(np.int32)), 0))
    V = V + np.random.default_rng(seed).normal(0, sigma, (len(V), 1)).astype(np.float32) * N
    native.write_ply(str(path), native.Mesh(V, F.astype(np.int32)))


@pytest.fixture(scope="module")
def noisy_scene(tmp_path_factory, native):
    dst = tmp_path_factory.mktemp("noisy") / "scene"
    shutil.copytree(FIXTURE_SCENE, dst)
    subdivided_noisy_proxy(native, dst / json.loads((dst / "scene.json").read_text())["proxy"])
    return dst


def test_filter_changes_the_noisy_proxys_normals(native, noisy_scene):
    mesh = native.load_scene(str(noisy_scene)).proxy
    raw, filtered = (np.asarray(native.proxy_vertex_normals(mesh, k), np.float64) for k in (0, 3))
    assert np.isfinite(filtered).all()
    angle = np.degrees(np.arccos(np.clip((raw * filtered).sum(1), -1, 1)))
    assert np.median(angle) > 1.0  # the test below would not see a mismatch otherwise


@pytest.mark.parametrize("iterations", [0, 3])
def test_relight_uses_the_normals_decompose_recorded(cli, native, noisy_scene, tmp_path, iterations):
    out = tmp_path / "out"
    r = cli("-q", "decompose", noisy_scene, "-o", out, "--rays", 16, "--normal-filter", iterations)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "lighting.json").read_text())
    normals = doc["proxy_normals"]
    assert normals["filter_iterations"] == iterations
    assert 0 <= normals["iterations_run"] <= iterations and np.isfinite(normals["last_change_deg"])
    sun, color = np.asarray(doc["sun"]["direction"]), np.asarray(doc["sun"]["color"])
    new_sun = np.array([sun[0] * np.cos(0.5) - sun[1] * np.sin(0.5), sun[0] * np.sin(0.5) + sun[1] * np.cos(0.5), sun[2]])
    scene = native.load_scene(str(noisy_scene))
    tracer, F = native.RayTracer(scene.proxy), np.asarray(scene.proxy.triangles)
    VN = np.asarray(native.proxy_vertex_normals(scene.proxy, iterations), np.float64)
    for view in scene.views:
        # The interpolated vertex normal decompose should have used, from the module's normals.
        maps = native.render_view_maps(tracer, view.camera)
        tri = maps["triangle_id"]
        n = (maps["barycentric"][..., :, None] * VN[F[np.where(tri >= 0, tri, 0)]]).sum(-2)
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
        data, names = native.read_channels(str(out / "layers" / f"{view.name}.exr"))
        layer = {k: data[..., i] for i, k in enumerate(names)}
        implied = np.stack([layer[f"sun_shading.{c}"] for c in "RGB"], -1).sum(-1) / color.sum()
        # The layers' S_sun = L_sun · n·ω with these normals wherever the proxy faces the sun (stage 6
        # replaces it only on lit facing-away pixels)...
        facing = (tri >= 0) & (n @ sun > 1e-2)
        same = facing & (np.abs(implied - n @ sun) < 1e-4)
        assert same.sum() > 0.9 * facing.sum() and facing.sum() > 100, view.name
        # ...and the relighter's cosine for a new sun (30° turned) is n·ω' with the same normals there.
        relighter = native.Relighter(str(out), view.name)
        cosine = relighter.sun_cosine(new_sun.tolist())
        assert np.abs(cosine[same] - np.maximum(n @ new_sun, 0)[same]).max() < 1e-3, view.name
        # The relighter reads the filter from lighting.json: recorded otherwise, its cosine moves.
        doc["proxy_normals"]["filter_iterations"] = 3 - iterations
        (out / "lighting.json").write_text(json.dumps(doc))
        moved = native.Relighter(str(out), view.name).sun_cosine(new_sun.tolist())
        assert np.abs(moved[same] - cosine[same]).max() > 3e-3, view.name  # 3x the tolerance above
        doc["proxy_normals"]["filter_iterations"] = iterations
        (out / "lighting.json").write_text(json.dumps(doc))


def test_bad_recorded_filter_is_a_clear_error(cli, native, noisy_scene, tmp_path):
    out = tmp_path / "out"
    assert cli("-q", "decompose", noisy_scene, "-o", out, "--rays", 16).returncode == 0
    doc = json.loads((out / "lighting.json").read_text())
    doc["proxy_normals"]["filter_iterations"] = -2
    (out / "lighting.json").write_text(json.dumps(doc))
    r = cli("-q", "relight", out, "--sun-dir", *doc["sun"]["direction"])
    assert r.returncode == 1 and "lighting.json" in r.stderr and "proxy_normals" in r.stderr, r.stderr
    assert cli("-q", "decompose", noisy_scene, "-o", tmp_path / "o2", "--normal-filter", -1).returncode != 0
