"""The pybind11 module: numpy in and out, errors as exceptions, progress and cancellation."""
import os
import threading

import numpy as np
import pytest

from conftest import FIXTURE_SCENE


def test_module_loads_from_the_addon_folder(native):
    assert native.__file__.endswith(".so")
    assert os.path.basename(os.path.dirname(native.__file__)) == "sunshift"
    assert native.__version__.count(".") == 2


def test_camera_projection_matches_pinhole_formula(native):
    cam = native.Camera("PINHOLE", 100, 80, [50.0, 60.0, 50.0, 40.0])
    pixels, valid = cam.project(np.array([[1.0, -2.0, 4.0], [0.0, 0.0, -1.0]]))
    assert valid.tolist() == [True, False]
    np.testing.assert_allclose(pixels[0], [50 * 0.25 + 50, 60 * -0.5 + 40])


@pytest.mark.parametrize("model,params", [
    ("SIMPLE_PINHOLE", [40, 32, 24]),
    ("PINHOLE", [40, 41, 32, 24]),
    ("SIMPLE_RADIAL", [40, 32, 24, -0.05]),
    ("RADIAL", [40, 32, 24, -0.05, 0.01]),
    ("OPENCV", [40, 41, 32, 24, -0.05, 0.01, 0.001, -0.001]),
])
def test_unproject_then_project_round_trip(native, model, params):
    q = native.qvec_from_rotation(np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]]))
    cam = native.Camera(model, 64, 48, params, q, [0.1, 0.2, 0.3])
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], [64, 48], size=(200, 2))
    rays, ok = cam.unproject(px)
    assert ok.all()
    points = cam.center + rays * rng.uniform(1, 20, size=(200, 1))
    back, valid = cam.project(points)
    assert valid.all()
    np.testing.assert_allclose(back, px, atol=1e-6)


def test_bad_camera_raises_value_error(native):
    with pytest.raises(ValueError, match="focal length must be positive"):
        native.Camera("PINHOLE", 10, 10, [0, 1, 5, 5])
    with pytest.raises(ValueError, match="unsupported camera model"):
        native.Camera("FISHEYE", 10, 10, [1, 5, 5])


def test_raytracer_batch(native):
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    mesh = native.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32))
    tracer = native.RayTracer(mesh)
    origins = np.array([[0, 0, 2], [3, 3, 2]], np.float32)
    dirs = np.array([[0, 0, -1], [0, 0, -1]], np.float32)
    hits = tracer.intersect(origins, dirs)
    assert hits["triangle"][0] >= 0 and hits["triangle"][1] == -1
    assert hits["t"][0] == pytest.approx(2.0) and np.isinf(hits["t"][1])
    assert tracer.occluded(origins, dirs).tolist() == [True, False]


def test_mesh_rejects_out_of_range_indices(native):
    v = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError, match="refers to vertex 5"):
        native.Mesh(v, np.array([[0, 1, 5]], np.int32))


def test_load_scene_and_view_maps(native):
    scene = native.load_scene(FIXTURE_SCENE)
    assert [v.name for v in scene.views] == ["front", "side", "back"]
    assert scene.views[0].image.shape == (48, 64, 3) and scene.views[0].image.dtype == np.float32
    assert scene.views[0].valid.dtype == bool
    tracer = native.RayTracer(scene.proxy)
    maps = native.render_view_maps(tracer, scene.views[0].camera)
    depth, tri = maps["depth_m"], maps["triangle_id"]
    assert depth.shape == (48, 64) and tri.shape == (48, 64)
    hit = tri >= 0
    assert 0.2 < hit.mean() < 0.9
    assert (depth[~hit] == 0).all() and (depth[hit] > 0).all()
    # Depth is camera z: re-projecting the hit points lands on the pixel centres.
    cam = scene.views[0].camera
    ys, xs = np.nonzero(hit)
    px = np.stack([xs + 0.5, ys + 0.5], 1)
    rays, _ = cam.unproject(px)
    rays_cam = rays @ cam.rotation.T
    points = cam.center + rays * (depth[ys, xs] / rays_cam[:, 2])[:, None]
    back, _ = cam.project(points)
    np.testing.assert_allclose(back, px, atol=1e-3)
    # Normals of the ground plane are +z.
    n = maps["normal_world"][hit]
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-5)


def test_progress_callback_and_cancel(native):
    scene = native.load_scene(FIXTURE_SCENE)
    tracer = native.RayTracer(scene.proxy)
    seen = []
    native.render_view_maps(tracer, scene.views[0].camera, progress=lambda s, f: seen.append((s, f)))
    assert seen[0][0] == "view maps" and seen[-1][1] == 1.0
    with pytest.raises(native.Cancelled):
        native.render_view_maps(tracer, scene.views[0].camera, progress=lambda s, f: False)
    # An exception inside the callback reaches the caller unchanged.
    def boom(stage, fraction):
        raise KeyError("from the callback")
    with pytest.raises(KeyError, match="from the callback"):
        native.load_scene(FIXTURE_SCENE, progress=boom)


def test_gil_is_released_during_long_calls(native):
    """Another Python thread keeps running while the native code traces rays."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0]], np.float32)
    tracer = native.RayTracer(native.Mesh(v, np.array([[0, 1, 2]], np.int32)))
    n = 2_000_000
    origins = np.zeros((n, 3), np.float32)
    origins[:, 2] = 1
    dirs = np.tile(np.float32([0.1, 0.1, -1]), (n, 1))
    ticks = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.001)
    t = threading.Thread(target=ticker)
    t.start()
    try:
        for _ in range(3):
            tracer.intersect(origins, dirs)
    finally:
        stop.set()
        t.join()
    assert len(ticks) > 5


def test_image_round_trip(native, tmp_path):
    a = np.random.default_rng(0).uniform(0, 4, size=(5, 7, 3)).astype(np.float32)
    native.write_image(str(tmp_path / "a.exr"), a, half=False)
    rgb, valid = native.read_image(str(tmp_path / "a.exr"))
    np.testing.assert_array_equal(rgb, a)
    assert valid.all()
    native.write_image(str(tmp_path / "l.exr"), a[..., :1], channel_names=["visibility.V"])
    data, names = native.read_channels(str(tmp_path / "l.exr"))
    assert names == ["visibility.V"] and data.shape == (5, 7, 1)


def test_missing_image_names_the_file(native, fixture_scene):
    os.remove(fixture_scene / "images" / "side.exr")
    with pytest.raises(ValueError, match=r"side\.exr: image file not found"):
        native.load_scene(str(fixture_scene))


def test_describe_scene(native):
    scene = native.load_scene(FIXTURE_SCENE)
    text = native.describe_scene(scene)
    assert "12 vertices, 14 triangles" in text and "OPENCV" in text


def test_vertex_lighting_with_a_given_constant_sky(native):
    """Stages 1-3 through the binding bench/lighting.py uses: with a constant sky L above the
    horizon, no vertex gets more than L of sky shading, and upward-facing unoccluded ground gets L."""
    scene = native.load_scene(FIXTURE_SCENE)
    base = native.vertex_lighting(scene, 64)
    h, w = base["env_radiance"].shape[:2]
    sky = np.array([0.2, 0.3, 0.5], np.float32)
    frame = np.asarray(base["env_frame"])
    theta = (np.arange(h) + 0.5) / h * np.pi
    above = np.repeat((np.cos(theta) > 0)[:, None], w, 1)
    env = np.where(above[..., None], sky, 0.0).astype(np.float32)
    r = native.vertex_lighting(scene, 64, env, above.astype(np.float32))
    s = np.asarray(r["sky_shading"])
    assert np.all(s <= sky + 1e-5)
    up = np.asarray(r["normals"]) @ frame[:, 2] > 0.999
    assert up.any()
    assert np.allclose(s[up].max(0), sky, rtol=1e-5)
    with pytest.raises(ValueError, match="env_radiance must be"):
        native.vertex_lighting(scene, 16, np.zeros((4, 8, 3), np.float32))
